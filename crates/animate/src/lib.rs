//! `hava animate`: speech in, an animated talking head with head motion out, in every
//! format people open.
//!
//! [`run`] takes [`AnimateOptions`] and a [`hava_progress::Progress`] and returns an
//! [`AnimateReport`] (whose `Display` is the summary to print). It builds an [`Animator`]
//! from the options, plays the clip's frames to the file outputs (each a [`FrameSink`];
//! another consumer of frames, such as a live viewer, is one more sink) and commits them:
//!
//! 1. the template (default: the project's face, [`template`]) and the checkpoint, which
//!    must match it (vertex count and topology hash; otherwise "mesh of the wrong
//!    topology" naming both files);
//! 2. the speech, decoded and resampled to 16 kHz (hava-audio);
//! 3. the head pose at the output rate: PsM over the speech in chunks with its streaming
//!    state (`auto`), none, or a pose file ([`posefile`]), then scaled and smoothed;
//! 4. stage 1 chunk by chunk (hava-engine, or hava-model's reference graph): speech
//!    features come segment by segment with context margins ([`stream`]) and each frame's
//!    window is cut from them, so the result equals one pass over the whole clip;
//! 5. each chunk's face motion goes to a temporary `.npy`, and, posed about the rig's
//!    pivot, to `vertices.npy` and the preview video as it is computed;
//! 6. OBJ, PLY and GLB (which make several passes) are exported from the streamed face
//!    motion through a memory map;
//! 7. everything is written inside a hidden staging folder in OUT and moved into place
//!    only when all of it succeeded.
//!
//! Memory is bounded by the chunk size: what grows with the audio's length is the decoded
//! samples (64 KB per second) and the pose track (24 bytes per frame).
//!
//! ```no_run
//! let mut options = hava_animate::AnimateOptions::new("speech.wav");
//! options.formats = hava_animate::Format::parse_list("npy,glb")?;
//! let report = hava_animate::run(&options, &())?;
//! println!("{report}");
//! # Ok::<(), hava_animate::AnimateError>(())
//! ```

mod animator;
mod arkit;
mod error;
mod head;
pub mod live;
pub mod options;
mod outputs;
mod pipeline;
pub mod posefile;
mod report;
pub mod sink;
pub mod stream;
pub mod template;

pub use animator::{Animator, Played, Speech, Take};
pub use error::{AnimateError, Result};
pub use head::ict_preview_renderer;
pub use live::Live;
pub use options::{
    AnimateOptions, DEFAULT_PREVIEW_FPS, Format, HeadChoice, PoseFileOptions, PoseSource,
    PoseWeights, Stage1Path, VideoOptions,
};
pub use pipeline::run;
pub use report::{AnimateReport, Output, PoseSummary, Timings};
pub use sink::{Clip, Finished, Frame, FrameSink};
