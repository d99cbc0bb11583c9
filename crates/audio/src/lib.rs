//! hava's audio front end: everything between a speech file on disk and the per-mesh-frame
//! feature windows the models consume.
//!
//! - [`decode`]: wav / flac / mp3 / ogg-vorbis to `f32` samples ([`Audio`]), mono downmix,
//!   loudness summary ([`AudioInfo`]) for `hava info`.
//! - [`resample`]: band-limited sample-rate conversion (rubato's FFT resampler), length and
//!   timing matched to soxr.
//! - [`mel`]: log-mel spectrograms matching `librosa.feature.melspectrogram`, and Whisper's
//!   log-mel front end.
//! - [`align`]: VOCA's linear interpolation of feature frames to the mesh frame rate and its
//!   zero-padded windows centred on each mesh frame.
//! - [`noise`]: seeded white Gaussian noise at a requested SNR (the paper's noisy-audio test).
//!
//! This crate knows nothing of models, meshes or terminals; every error that concerns a file
//! names the file.

pub mod align;
pub mod decode;
mod error;
mod matrix;
pub mod mel;
pub mod noise;
pub mod resample;

pub use decode::{Audio, AudioInfo, load, load_mono};

/// The rate, in Hz, that every speech model here reads (Whisper's encoder and stage 2's
/// log-mel): speech is resampled to it once, on loading.
pub const SPEECH_SAMPLE_RATE: u32 = 16_000;
pub use error::{Error, Result};
pub use matrix::FrameMatrix;
