//! The trait every backend implements and the rate its input is at: kept below the
//! backends and the precompute code, which both use them.

use hava_audio::FrameMatrix;

use crate::error::Result;
use crate::live::LiveFeatures;

/// Sample rate every backend's audio input is at (hava-audio's, the one home of it).
pub use hava_audio::SPEECH_SAMPLE_RATE as SAMPLE_RATE;

/// A speech-content feature extractor: audio in, `frames x dim` features at `fps` out.
pub trait SpeechFeatures: Send + Sync {
    /// Backend name, as in the config and checkpoints.
    fn backend(&self) -> &str;
    /// Values per feature frame.
    fn dim(&self) -> usize;
    /// Feature frames per second of audio.
    fn fps(&self) -> f64;
    /// The settings that determine the features (defaults filled in; no local paths), to
    /// store beside a checkpoint or a feature folder.
    fn settings(&self) -> serde_json::Value;
    /// Loads what extraction needs (a model's weights) now instead of on the first call,
    /// for a caller that overlaps it with other work; a no-op for backends with nothing
    /// to load.
    fn prepare(&self) -> Result<()> {
        Ok(())
    }
    /// Features of mono 16 kHz samples.
    fn extract(&self, samples_16k: &[f32]) -> Result<FrameMatrix>;
    /// Features of the dataset sequence `name`; `audio` yields its 16 kHz samples when they
    /// are needed (a precomputed backend never calls it).
    fn sequence(
        &self,
        name: &str,
        audio: &mut dyn FnMut() -> Result<Vec<f32>>,
    ) -> Result<FrameMatrix> {
        let _ = name;
        self.extract(&audio()?)
    }

    /// The same features over audio that is still arriving ([`crate::live`]); `None` for
    /// a backend that cannot (precomputed files).
    fn live(&self) -> Result<Option<Box<dyn LiveFeatures + '_>>> {
        Ok(None)
    }
}
