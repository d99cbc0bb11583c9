//! Whisper base (OpenAI, MIT) as a speech-content feature extractor: its encoder's 512-d
//! states at 50 fps, computed in 30-second windows that overlap and are cross-faded, so
//! audio of any length costs linear time and bounded memory.
//!
//! Weights come from `hava setup` ([`crate::setup`]), which converts the CTranslate2 file
//! ([`crate::ct2`], [`convert`]) to `model.safetensors` in the cache folder. The decoder is
//! kept for the transcription check ([`crate::transcribe`]) that proves the weights real.

pub mod convert;
pub mod model;
pub mod stitch;
pub mod tokenizer;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use hava_audio::FrameMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
pub use model::{AudioContext, Decoder, Encoder, WhisperNet};
pub use stitch::StitchConfig;
pub use tokenizer::{SpecialTokens, Vocabulary};

/// Samples per encoder frame at 16 kHz: the mel hop (160) times the second convolution's
/// stride (2).
pub const SAMPLES_PER_FRAME: usize = 320;
/// Encoder frames per second.
pub const ENCODER_FPS: f64 = 50.0;

/// File names inside a model folder.
pub const WEIGHTS_FILE: &str = "model.safetensors";
pub const VOCABULARY_FILE: &str = "vocabulary.txt";
pub const CONFIG_FILE: &str = "config.json";

/// Whisper's model dimensions, named as in OpenAI's `ModelDimensions`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct WhisperDims {
    pub n_mels: usize,
    pub n_audio_ctx: usize,
    pub n_audio_state: usize,
    pub n_audio_head: usize,
    pub n_audio_layer: usize,
    pub n_vocab: usize,
    pub n_text_ctx: usize,
    pub n_text_state: usize,
    pub n_text_head: usize,
    pub n_text_layer: usize,
}

impl WhisperDims {
    /// Whisper base: 80 mels, 1500 audio positions, width 512, 8 heads, 6 + 6 layers.
    pub fn base() -> Self {
        Self {
            n_mels: 80,
            n_audio_ctx: 1500,
            n_audio_state: 512,
            n_audio_head: 8,
            n_audio_layer: 6,
            n_vocab: 51865,
            n_text_ctx: 448,
            n_text_state: 512,
            n_text_head: 8,
            n_text_layer: 6,
        }
    }

    /// Rejects zero or inconsistent sizes (and absurd ones that would only fail later).
    pub fn validate(&self) -> std::result::Result<(), String> {
        const MAX: usize = 1 << 20;
        let all = [
            self.n_mels,
            self.n_audio_ctx,
            self.n_audio_state,
            self.n_audio_head,
            self.n_audio_layer,
            self.n_vocab,
            self.n_text_ctx,
            self.n_text_state,
            self.n_text_head,
            self.n_text_layer,
        ];
        if all.iter().any(|&v| v == 0 || v > MAX) {
            return Err(format!("model dimensions out of range: {self:?}"));
        }
        if !self.n_audio_state.is_multiple_of(self.n_audio_head)
            || !self.n_text_state.is_multiple_of(self.n_text_head)
        {
            return Err(format!("heads do not divide the widths: {self:?}"));
        }
        if self.n_audio_state != self.n_text_state {
            return Err(format!("audio and text widths differ: {self:?}"));
        }
        Ok(())
    }
}

/// Token ids the decoder must never produce (`suppress_ids` of CTranslate2's config.json),
/// and those it must not start with.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
pub struct DecodingConfig {
    #[serde(default)]
    pub suppress_ids: Vec<u32>,
    #[serde(default)]
    pub suppress_ids_begin: Vec<u32>,
}

/// A loaded Whisper model: network, vocabulary, decoding rules.
#[derive(Debug, Clone)]
pub struct WhisperModel {
    pub dims: WhisperDims,
    pub net: WhisperNet,
    pub vocabulary: Vocabulary,
    pub decoding: DecodingConfig,
    dir: PathBuf,
    device: Device,
}

/// Reads the dims stored in a converted safetensors file's metadata (`path` names the file
/// in errors).
pub fn dims_from_safetensors(bytes: &[u8], path: &Path) -> Result<WhisperDims> {
    let (_, metadata) = safetensors::SafeTensors::read_metadata(bytes)
        .map_err(|e| Error::model_file(path, format!("not a safetensors file: {e}")))?;
    let json = metadata
        .metadata()
        .as_ref()
        .and_then(|m| m.get(convert::DIMS_METADATA_KEY))
        .ok_or_else(|| {
            Error::model_file(
                path,
                format!(
                    "no '{}' metadata: not converted by hava setup",
                    convert::DIMS_METADATA_KEY
                ),
            )
        })?;
    let dims: WhisperDims = serde_json::from_str(json).map_err(|e| {
        Error::model_file(
            path,
            format!("bad '{}' metadata: {e}", convert::DIMS_METADATA_KEY),
        )
    })?;
    dims.validate().map_err(|m| Error::model_file(path, m))?;
    Ok(dims)
}

impl WhisperModel {
    /// Loads a model folder (`model.safetensors`, `vocabulary.txt`, optional `config.json`),
    /// as `hava setup` writes it. A folder without weights gives [`Error::WeightsMissing`].
    pub fn load(dir: &Path, device: &Device) -> Result<Self> {
        let weights = dir.join(WEIGHTS_FILE);
        if !weights.is_file() {
            return Err(Error::WeightsMissing {
                dir: dir.to_path_buf(),
            });
        }
        let bytes =
            std::fs::read(&weights).map_err(|e| Error::io(&weights, "cannot read weights", e))?;
        let dims = dims_from_safetensors(&bytes, &weights)?;
        let vb = VarBuilder::from_buffered_safetensors(bytes, DType::F32, device)
            .map_err(|e| Error::model_file(&weights, e.to_string()))?;
        let net =
            WhisperNet::new(&dims, vb).map_err(|e| Error::model_file(&weights, e.to_string()))?;
        let vocabulary = Vocabulary::open(&dir.join(VOCABULARY_FILE))?;
        if vocabulary.len() != dims.n_vocab {
            return Err(Error::model_file(
                dir.join(VOCABULARY_FILE),
                format!(
                    "{} tokens, the model has {}",
                    vocabulary.len(),
                    dims.n_vocab
                ),
            ));
        }
        let config_path = dir.join(CONFIG_FILE);
        let decoding = if config_path.is_file() {
            let text = std::fs::read_to_string(&config_path)
                .map_err(|e| Error::io(&config_path, "cannot read decoding config", e))?;
            serde_json::from_str(&text)
                .map_err(|e| Error::model_file(&config_path, e.to_string()))?
        } else {
            DecodingConfig::default()
        };
        Ok(Self {
            dims,
            net,
            vocabulary,
            decoding,
            dir: dir.to_path_buf(),
            device: device.clone(),
        })
    }

    /// A model from named tensors with OpenAI's names (e.g. random test weights), without a
    /// folder: [`WhisperModel::dir`] is empty.
    pub fn from_tensors(
        dims: WhisperDims,
        tensors: HashMap<String, Tensor>,
        vocabulary: Vocabulary,
        device: &Device,
    ) -> Result<Self> {
        dims.validate().map_err(Error::Input)?;
        let vb = VarBuilder::from_tensors(tensors, DType::F32, device);
        let net = WhisperNet::new(&dims, vb)?;
        Ok(Self {
            dims,
            net,
            vocabulary,
            decoding: DecodingConfig::default(),
            dir: PathBuf::new(),
            device: device.clone(),
        })
    }

    /// The folder the model was loaded from.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The device it runs on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Encoder states of one window of 16 kHz audio, at most `n_audio_ctx` frames long:
    /// the samples are zero-padded to `window_frames` encoder frames (Whisper always sees
    /// full windows), and the states of the whole padded window are returned,
    /// `window_frames x n_audio_state`.
    pub fn encode_window(&self, samples_16k: &[f32], window_frames: usize) -> Result<FrameMatrix> {
        let mel = window_log_mel(&self.dims, samples_16k, window_frames)?;
        let (frames, mels) = mel.shape();
        let mel = Tensor::from_vec(mel.into_vec(), (1, frames, mels), &self.device)?
            .transpose(1, 2)?
            .contiguous()?;
        let states = self.net.encoder.forward(&mel)?.squeeze(0)?;
        let (t, d) = states.dims2()?;
        Ok(FrameMatrix::from_vec(
            t,
            d,
            states.flatten_all()?.to_vec1::<f32>()?,
        )?)
    }

    /// Encoder states of audio of any length, `ceil(len / 320) x n_audio_state` at 50 fps,
    /// processed window by window per `stitch`.
    pub fn encode(&self, samples_16k: &[f32], stitch: &StitchConfig) -> Result<FrameMatrix> {
        encode_stitched(self, samples_16k, stitch)
    }
}

/// Anything that turns one window of audio into encoder states the way
/// [`WhisperModel::encode_window`] does (another implementation of the same encoder), so
/// [`encode_stitched`] cuts and blends its windows exactly as the candle model's.
pub trait WindowEncoder {
    /// The model's dimensions.
    fn dims(&self) -> &WhisperDims;
    /// States of one window, `window_frames x n_audio_state` (see
    /// [`WhisperModel::encode_window`]).
    fn encode_window(&self, samples_16k: &[f32], window_frames: usize) -> Result<FrameMatrix>;
}

impl WindowEncoder for WhisperModel {
    fn dims(&self) -> &WhisperDims {
        &self.dims
    }
    fn encode_window(&self, samples_16k: &[f32], window_frames: usize) -> Result<FrameMatrix> {
        WhisperModel::encode_window(self, samples_16k, window_frames)
    }
}

/// Encoder states of audio of any length, `ceil(len / 320) x n_audio_state` at 50 fps,
/// `encoder` run window by window per `stitch` ([`WhisperModel::encode`]).
pub fn encode_stitched<E: WindowEncoder + ?Sized>(
    encoder: &E,
    samples_16k: &[f32],
    stitch: &StitchConfig,
) -> Result<FrameMatrix> {
    let dims = encoder.dims();
    stitch.validate(dims.n_audio_ctx)?;
    check_samples(samples_16k)?;
    stitch::stitch_windows(
        samples_16k.len(),
        dims.n_audio_state,
        stitch,
        |start_frame, end_frame| {
            let start = start_frame * SAMPLES_PER_FRAME;
            let end = (end_frame * SAMPLES_PER_FRAME).min(samples_16k.len());
            encoder.encode_window(&samples_16k[start..end], end_frame - start_frame)
        },
    )
}

/// The encoder's input for one window: checks the window fits the model, zero-pads the
/// samples to `window_frames` encoder frames and returns Whisper's log-mel,
/// `2 window_frames x n_mels`.
pub fn window_log_mel(
    dims: &WhisperDims,
    samples_16k: &[f32],
    window_frames: usize,
) -> Result<FrameMatrix> {
    let window_samples = window_frames * SAMPLES_PER_FRAME;
    if samples_16k.len() > window_samples || window_frames == 0 || window_frames > dims.n_audio_ctx
    {
        return Err(Error::Input(format!(
            "a window holds 1..={} frames and at most {window_samples} samples, got {window_frames} frames, {} samples",
            dims.n_audio_ctx,
            samples_16k.len()
        )));
    }
    let mel = hava_audio::mel::whisper_log_mel(samples_16k, window_samples - samples_16k.len())?;
    if mel.dim() != dims.n_mels {
        return Err(Error::Input(format!(
            "the model wants {} mels, the front end gives {}",
            dims.n_mels,
            mel.dim()
        )));
    }
    Ok(mel)
}

/// Rejects empty or non-finite audio.
pub(crate) fn check_samples(samples: &[f32]) -> Result<()> {
    if samples.is_empty() {
        return Err(Error::Input("no audio samples".into()));
    }
    if let Some(i) = samples.iter().position(|s| !s.is_finite()) {
        return Err(Error::Input(format!(
            "audio sample {i} is not finite ({})",
            samples[i]
        )));
    }
    Ok(())
}
