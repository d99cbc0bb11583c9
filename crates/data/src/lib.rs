//! hava's datasets: one [`Dataset`] type over every layout training and evaluation read
//! (VOCASET as VOCA ships it, the FaceFormer/CodeTalker layout, a MeshTalk/Multiface
//! layout), the standard and custom splits ([`split`]), `hava data merge` ([`merge()`]),
//! and `hava data check` ([`check()`]).
//!
//! A dataset is a list of sequences (subject, sentence, audio, vertices `T x N x 3`, the
//! subject's template, an optional head pose track `T x 3`, fps). Opening one builds only a
//! cheap index ([`SequenceInfo`]: subject, sentence, frame count, fps, audio duration);
//! vertex frames are read on demand ([`Dataset::read_frames`]) from memory-mapped arrays or
//! per-frame files, so a VOCASET-sized dataset is never held in memory. Audio is decoded on
//! demand ([`Dataset::audio`], [`Dataset::audio_16k`]).
//!
//! Sequences that cannot be used (audio without vertices, a truncated file, a vertex count
//! that disagrees with the template, ...) are skipped with a `tracing` warning and listed in
//! [`Dataset::problems`]; [`check()`] reads everything and reports all it finds.
//!
//! Layouts accepted (see each module for the details):
//! - [`vocaset`]: `data_verts.npy`, `raw_audio_fixed.pkl`, `templates.pkl`,
//!   `subj_seq_to_idx.pkl` (the folder itself or its `training_data/`). 60 fps, metres.
//! - [`faceformer`]: `wav/<subj>_<sent>.wav`, `vertices_npy/<subj>_<sent>.npy`,
//!   `templates.pkl`, optional `poses_npy/<subj>_<sent>.npy`. 60 fps (25 fps for BIWI's
//!   23370-vertex meshes; the rate in `synth.json` for corpora `hava data synth` wrote),
//!   metres.
//! - [`meshtalk`]: a folder per subject with a wav per sentence and a folder of per-frame
//!   meshes (OBJ or raw float32 `.bin`), a neutral template OBJ, weighted region masks.
//!   30 fps, millimetres.
//!
//! Vertices are returned in the dataset's units; [`Dataset::mm_per_unit`] converts them,
//! so metrics report millimetres on every dataset.
//!
//! This crate knows nothing of models or terminals (the check report's `Display` is plain
//! text).
//!
//! ```no_run
//! use hava_data::{Dataset, OpenOptions, SplitSpec};
//!
//! let data = Dataset::open_with("vocaset/training_data", &OpenOptions::downsampled_60_to_30())?;
//! let train = data.split(&SplitSpec::vocaset_standard(), "train")?;
//! for &seq in &train {
//!     let info = data.info(seq)?;
//!     let audio = data.audio_16k(seq)?; // mono f32 at 16 kHz
//!     let mut window = vec![0.0f32; 8 * info.vertices * 3];
//!     data.read_frames(seq, 0..8.min(info.frames), &mut window[..8.min(info.frames) * info.vertices * 3])?;
//!     let template = data.template(&info.subject).expect("every indexed subject has one");
//!     let _ = (audio, template, data.mm_per_unit());
//! }
//! println!("{}", hava_data::check("vocaset/training_data"));
//! # Ok::<(), hava_data::DataError>(())
//! ```

mod arrays;
pub mod check;
mod dataset;
mod error;
pub mod faceformer;
mod fsutil;
mod layout;
pub mod merge;
pub mod meshtalk;
mod options;
mod problem;
mod scan;
mod sequence;
pub mod split;
pub mod vocaset;
mod wav;

pub use check::{CheckOptions, CheckReport, SubjectSummary, Verdict, check, check_with};
pub use dataset::{BIWI_VERTICES, Dataset, POSES_DIR};
pub use error::{DataError, Result};
pub use layout::{Layout, detect_layout};
pub use merge::{MergeSummary, merge};
pub use options::OpenOptions;
pub use problem::{Problem, ProblemKind, Severity};
pub use sequence::{RegionMask, Sequence, SequenceInfo};
pub use split::{SplitPattern, SplitSpec};

/// The sample rate the speech feature extractors expect (hava-audio's, the one home of it).
pub use hava_audio::SPEECH_SAMPLE_RATE as FEATURE_SAMPLE_RATE;
