//! The crate's error type: one variant per distinct problem, each naming the file (if any).

use std::path::PathBuf;

/// Result alias for this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in the audio front end.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file could not be opened or read at the operating-system level.
    #[error("{}: cannot read audio file: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file is empty (0 bytes).
    #[error("{}: file is empty (0 bytes)", path.display())]
    EmptyFile { path: PathBuf },
    /// No supported container format was recognised (random bytes, unsupported format).
    #[error("{}: not a supported audio file (wav, flac, mp3, ogg/vorbis): {reason}", path.display())]
    UnsupportedFormat { path: PathBuf, reason: String },
    /// The container holds no audio track that can be decoded.
    #[error("{}: no decodable audio track: {reason}", path.display())]
    NoAudioTrack { path: PathBuf, reason: String },
    /// The stream is malformed or ends before the data its header announces.
    #[error("{}: corrupt or truncated audio: {reason}", path.display())]
    Corrupt { path: PathBuf, reason: String },
    /// The file's sample rate is so awkward a ratio to the rate asked for that an exact
    /// resampling filter would be far larger than the audio (found by fuzzing: a 63-byte
    /// WAV at 136,447 Hz made the resampler to 16 kHz hold 46 MB).
    #[error(
        "{}: sample rate {from} Hz cannot be resampled to {to} Hz exactly with a filter of at most {} frames (their ratio reduces to {ratio}); convert the file to a common rate first (e.g. ffmpeg -i IN -ar {to} OUT.wav)",
        path.display(),
        crate::resample::MAX_FILTER_FRAMES
    )]
    UnsupportedRate {
        path: PathBuf,
        from: u32,
        to: u32,
        ratio: String,
    },
    /// The file decodes to zero samples.
    #[error("{}: contains no audio samples (zero-length audio)", path.display())]
    NoSamples { path: PathBuf },
    /// A decoded sample is NaN or infinite (only possible in float formats).
    #[error("{}: sample {frame} of channel {channel} is not finite ({value})", path.display())]
    NonFiniteSample {
        path: PathBuf,
        frame: usize,
        channel: usize,
        value: f32,
    },
    /// An argument or configuration value is out of range (rates, sizes, SNR, ...).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// The rates' ratio needs a resampling filter over
    /// [`crate::resample::MAX_FILTER_FRAMES`] (a file's loader reports it as
    /// [`Error::UnsupportedRate`], naming the file).
    #[error(
        "{from} Hz -> {to} Hz: the ratio {ratio} needs a resampling filter of {frames} frames, more than {}",
        crate::resample::MAX_FILTER_FRAMES
    )]
    FilterTooLarge {
        from: u32,
        to: u32,
        ratio: String,
        frames: usize,
    },
    /// The resampler reported an error (should not happen for valid arguments).
    #[error("resampling {from} Hz -> {to} Hz failed: {reason}")]
    Resample { from: u32, to: u32, reason: String },
}
