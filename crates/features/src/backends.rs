//! The one trait stage 1's input comes through ([`SpeechFeatures`]) and its backends:
//!
//! | backend | what | dim | fps |
//! | --- | --- | --- | --- |
//! | `precomputed` (alias `deepspeech`) | per-sequence `<dir>/<name>.npy` (`T x D` float), e.g. DeepSpeech logits from VOCA's pipeline, wav2vec2 states | any | `fps` setting (`deepspeech`: 50) |
//! | `log-mel` | librosa-exact log-mel of the 16 kHz audio | `n_mels` | `16000 / hop_length` |
//! | `whisper-base` | Whisper base encoder states | 512 | 50 |
//!
//! Settings come from the model config's `[features.settings]` table. A computing backend
//! may name `features_dir`: a folder filled by [`crate::precompute`], read instead of
//! recomputing (its `features.json` must match the backend and settings).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use candle_core::Device;
use hava_audio::FrameMatrix;
use hava_audio::mel::{MelConfig, MelExtractor, PadMode};
use serde_json::json;

use crate::error::{Error, Result};
use crate::live::{LiveFeatures, MarginLive};
use crate::manifest::{FeatureManifest, MANIFEST_FILE};
pub use crate::speech::{SAMPLE_RATE, SpeechFeatures};
use crate::whisper::stitch::LiveStitch;
use crate::whisper::{self, StitchConfig, WhisperModel};

/// Typed view of a settings table, reporting the key at fault.
struct Settings<'a> {
    backend: &'a str,
    table: &'a toml::Table,
}

impl Settings<'_> {
    fn bad(&self, key: &str, what: &str) -> Error {
        Error::Config(format!(
            "features.settings.{key} of backend '{}': {what}",
            self.backend
        ))
    }

    fn check_keys(&self, allowed: &[&str]) -> Result<()> {
        match self.table.keys().find(|k| !allowed.contains(&k.as_str())) {
            Some(k) => Err(self.bad(
                k,
                &format!("unknown setting (known: {})", allowed.join(", ")),
            )),
            None => Ok(()),
        }
    }

    fn usize(&self, key: &str, default: usize) -> Result<usize> {
        match self.table.get(key) {
            None => Ok(default),
            Some(toml::Value::Integer(v)) => {
                usize::try_from(*v).map_err(|_| self.bad(key, "must be >= 0"))
            }
            Some(_) => Err(self.bad(key, "must be an integer")),
        }
    }

    fn f64(&self, key: &str) -> Result<Option<f64>> {
        match self.table.get(key) {
            None => Ok(None),
            Some(toml::Value::Float(v)) if v.is_finite() => Ok(Some(*v)),
            Some(toml::Value::Integer(v)) => Ok(Some(*v as f64)),
            Some(_) => Err(self.bad(key, "must be a finite number")),
        }
    }

    fn str(&self, key: &str) -> Result<Option<&str>> {
        match self.table.get(key) {
            None => Ok(None),
            Some(toml::Value::String(s)) => Ok(Some(s)),
            Some(_) => Err(self.bad(key, "must be a string")),
        }
    }

    fn bool(&self, key: &str, default: bool) -> Result<bool> {
        match self.table.get(key) {
            None => Ok(default),
            Some(toml::Value::Boolean(b)) => Ok(*b),
            Some(_) => Err(self.bad(key, "must be true or false")),
        }
    }
}

/// Features read from `<dir>/<name>.npy`, `T x D` float32/float64, at a stated rate.
#[derive(Debug, Clone)]
pub struct Precomputed {
    name: String,
    dir: PathBuf,
    dim: usize,
    fps: f64,
}

impl Precomputed {
    /// Features of dimension `dim` at `fps` in `dir`; `backend` is the name reported.
    pub fn new(backend: &str, dir: PathBuf, dim: usize, fps: f64) -> Result<Self> {
        if !(fps.is_finite() && fps > 0.0) || dim == 0 {
            return Err(Error::Config(format!(
                "precomputed features need fps > 0 and dim > 0, got {fps}, {dim}"
            )));
        }
        Ok(Self {
            name: backend.into(),
            dir,
            dim,
            fps,
        })
    }

    /// The folder read from.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// Reads a `T x dim` feature array, checking shape and values.
pub fn read_feature_file(path: &Path, dim: usize) -> Result<FrameMatrix> {
    let bad = |message: String| Error::FeatureFile {
        path: path.to_path_buf(),
        message,
    };
    if !path.is_file() {
        return Err(bad(
            "precomputed feature file not found (run `hava features` for this dataset)".into(),
        ));
    }
    let array = hava_io::NpyArray::read(path)?;
    let (frames, cols) = match array.shape() {
        &[t, d] => (t, d),
        other => {
            return Err(bad(format!(
                "expected a 2-D (frames, {dim}) array, got shape {other:?}"
            )));
        }
    };
    if cols != dim {
        return Err(bad(format!(
            "features have {cols} values per frame, the config says dim = {dim}"
        )));
    }
    if frames == 0 {
        return Err(bad("feature array has no frames".into()));
    }
    let values = array.to_f32_vec().map_err(|e| bad(e.to_string()))?;
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(bad(format!("value {i} (frame {}) is not finite", i / dim)));
    }
    Ok(FrameMatrix::from_vec(frames, dim, values)?)
}

impl SpeechFeatures for Precomputed {
    fn backend(&self) -> &str {
        &self.name
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn fps(&self) -> f64 {
        self.fps
    }
    fn settings(&self) -> serde_json::Value {
        json!({ "fps": self.fps })
    }
    fn extract(&self, _samples_16k: &[f32]) -> Result<FrameMatrix> {
        Err(Error::Config(format!(
            "backend '{}' reads precomputed files per sequence and cannot compute features from audio",
            self.name
        )))
    }
    fn sequence(
        &self,
        name: &str,
        _audio: &mut dyn FnMut() -> Result<Vec<f32>>,
    ) -> Result<FrameMatrix> {
        read_feature_file(&self.dir.join(format!("{name}.npy")), self.dim)
    }
}

/// librosa-exact log-mel (`ln(max(S, 1e-10))`) of 16 kHz audio.
#[derive(Debug)]
pub struct LogMel {
    extractor: MelExtractor,
}

impl LogMel {
    /// The pose module's (stage 2's) input, defined once for training, evaluation and
    /// inference: librosa-exact log-mel (`ln(max(S, 1e-10))`, 16 kHz, n_fft 512, hop 160,
    /// window 400: [`MelConfig`]'s defaults) with `mels` bands.
    pub fn pose_input(mels: usize) -> Result<Self> {
        Self::new(MelConfig {
            n_mels: mels,
            ..MelConfig::default()
        })
    }

    /// A log-mel backend for `config` (its `sample_rate` must be 16000).
    pub fn new(config: MelConfig) -> Result<Self> {
        if config.sample_rate != SAMPLE_RATE {
            return Err(Error::Config(format!(
                "log-mel features take {SAMPLE_RATE} Hz audio, got sample_rate {}",
                config.sample_rate
            )));
        }
        Ok(Self {
            extractor: MelExtractor::new(config)?,
        })
    }
}

impl SpeechFeatures for LogMel {
    fn backend(&self) -> &str {
        "log-mel"
    }
    fn dim(&self) -> usize {
        self.extractor.config().n_mels
    }
    fn fps(&self) -> f64 {
        f64::from(SAMPLE_RATE) / self.extractor.config().hop_length as f64
    }
    fn settings(&self) -> serde_json::Value {
        let c = self.extractor.config();
        json!({
            "n_fft": c.n_fft, "hop_length": c.hop_length, "win_length": c.win_length,
            "n_mels": c.n_mels, "fmin": c.fmin, "fmax": c.fmax_hz(), "center": c.center,
            "pad_mode": match c.pad_mode { PadMode::Zeros => "zeros", PadMode::Reflect => "reflect" },
            "power": c.power,
        })
    }
    fn extract(&self, samples_16k: &[f32]) -> Result<FrameMatrix> {
        whisper::check_samples(samples_16k)?;
        Ok(self.extractor.log_mel(samples_16k)?)
    }
    fn live(&self) -> Result<Option<Box<dyn LiveFeatures + '_>>> {
        let c = self.extractor.config();
        if !c.center {
            return Ok(None);
        }
        // 100 ms of rows per extraction.
        let margin = crate::live::fft_margin_rows(c.n_fft, c.hop_length);
        let segment = (SAMPLE_RATE as usize / 10).div_ceil(c.hop_length);
        Ok(Some(Box::new(MarginLive::new(
            self,
            c.hop_length,
            margin,
            segment,
        ))))
    }
}

/// Whisper base's encoder states (512-d, 50 fps). The weights load on first use, so a
/// configuration that only reads cached features works without them.
#[derive(Debug)]
pub struct WhisperBase {
    model_dir: PathBuf,
    stitch: StitchConfig,
    model: OnceLock<WhisperModel>,
    device: Device,
}

impl WhisperBase {
    /// Backend over the model folder `model_dir` (as `hava setup` fills it).
    pub fn new(model_dir: PathBuf, stitch: StitchConfig) -> Result<Self> {
        stitch.validate(whisper::WhisperDims::base().n_audio_ctx)?;
        Ok(Self {
            model_dir,
            stitch,
            model: OnceLock::new(),
            device: Device::Cpu,
        })
    }

    /// Wraps an already loaded model (e.g. a small test model).
    pub fn from_model(model: WhisperModel, stitch: StitchConfig) -> Result<Self> {
        stitch.validate(model.dims.n_audio_ctx)?;
        let this = Self {
            model_dir: model.dir().to_path_buf(),
            stitch,
            model: OnceLock::new(),
            device: model.device().clone(),
        };
        let _ = this.model.set(model);
        Ok(this)
    }

    /// The model, loading it now if needed.
    pub fn model(&self) -> Result<&WhisperModel> {
        if let Some(m) = self.model.get() {
            return Ok(m);
        }
        let loaded = WhisperModel::load(&self.model_dir, &self.device)?;
        Ok(self.model.get_or_init(|| loaded))
    }
}

impl SpeechFeatures for WhisperBase {
    fn backend(&self) -> &str {
        "whisper-base"
    }
    fn dim(&self) -> usize {
        self.model
            .get()
            .map_or(whisper::WhisperDims::base().n_audio_state, |m| {
                m.dims.n_audio_state
            })
    }
    fn fps(&self) -> f64 {
        whisper::ENCODER_FPS
    }
    fn settings(&self) -> serde_json::Value {
        let mut settings = json!({
            "weights": format!("whisper-base ct2 sha256 {}", crate::setup::MODEL_BIN_SHA256),
        });
        self.stitch.write_settings(&mut settings);
        settings
    }
    fn prepare(&self) -> Result<()> {
        self.model().map(drop)
    }
    fn extract(&self, samples_16k: &[f32]) -> Result<FrameMatrix> {
        self.model()?.encode(samples_16k, &self.stitch)
    }
    fn live(&self) -> Result<Option<Box<dyn LiveFeatures + '_>>> {
        let model = self.model()?;
        Ok(Some(Box::new(LiveStitch::new(
            self.stitch,
            model.dims.n_audio_state,
            move |samples, frames| model.encode_window(samples, frames),
        ))))
    }
}

/// Any computing backend, reading `<dir>/<name>.npy` written by [`crate::precompute`] when
/// present and computing otherwise.
pub struct Cached {
    inner: Box<dyn SpeechFeatures>,
    dir: PathBuf,
}

impl Cached {
    /// Checks `dir`'s manifest (if the folder exists) matches `inner`.
    pub fn new(inner: Box<dyn SpeechFeatures>, dir: PathBuf) -> Result<Self> {
        let manifest_path = dir.join(MANIFEST_FILE);
        if manifest_path.is_file() {
            FeatureManifest::read(&manifest_path)?.check_matches(inner.as_ref(), &manifest_path)?;
        }
        Ok(Self { inner, dir })
    }
}

impl SpeechFeatures for Cached {
    fn backend(&self) -> &str {
        self.inner.backend()
    }
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn fps(&self) -> f64 {
        self.inner.fps()
    }
    fn settings(&self) -> serde_json::Value {
        self.inner.settings()
    }
    fn prepare(&self) -> Result<()> {
        self.inner.prepare()
    }
    fn extract(&self, samples_16k: &[f32]) -> Result<FrameMatrix> {
        self.inner.extract(samples_16k)
    }
    fn live(&self) -> Result<Option<Box<dyn LiveFeatures + '_>>> {
        self.inner.live()
    }
    fn sequence(
        &self,
        name: &str,
        audio: &mut dyn FnMut() -> Result<Vec<f32>>,
    ) -> Result<FrameMatrix> {
        let path = self.dir.join(format!("{name}.npy"));
        if path.is_file() {
            read_feature_file(&path, self.inner.dim())
        } else {
            self.inner.sequence(name, audio)
        }
    }
}

fn mel_config(s: &Settings) -> Result<MelConfig> {
    let d = MelConfig::default();
    let pad_mode = match s.str("pad_mode")? {
        None | Some("zeros") => PadMode::Zeros,
        Some("reflect") => PadMode::Reflect,
        Some(other) => {
            return Err(s.bad(
                "pad_mode",
                &format!("'{other}' is neither \"zeros\" nor \"reflect\""),
            ));
        }
    };
    Ok(MelConfig {
        sample_rate: SAMPLE_RATE,
        n_fft: s.usize("n_fft", d.n_fft)?,
        hop_length: s.usize("hop_length", d.hop_length)?,
        win_length: s.usize("win_length", d.win_length)?,
        n_mels: s.usize("n_mels", d.n_mels)?,
        fmin: s.f64("fmin")?.unwrap_or(d.fmin),
        fmax: s.f64("fmax")?,
        center: s.bool("center", d.center)?,
        pad_mode,
        power: s.f64("power")?.unwrap_or(d.power),
    })
}

/// The `whisper-base` backend's windows from its settings (`window_frames`,
/// `overlap_frames`, `fit_frames`; defaults: [`StitchConfig::default`]).
pub fn whisper_stitch(settings: &toml::Table) -> Result<StitchConfig> {
    let s = Settings {
        backend: "whisper-base",
        table: settings,
    };
    let default = StitchConfig::default();
    Ok(StitchConfig {
        window_frames: s.usize("window_frames", default.window_frames)?,
        overlap_frames: s.usize("overlap_frames", default.overlap_frames)?,
        fit_frames: s.usize("fit_frames", default.fit_frames)?,
    })
}

/// Builds the backend `backend` with `settings` (the config's `[features.settings]`) and
/// checks it produces `dim` values per frame. `cache_dir` overrides where `hava setup` put
/// the Whisper weights (see [`crate::setup::resolve_cache_dir`]).
pub fn open_backend(
    backend: &str,
    dim: usize,
    settings: &toml::Table,
    cache_dir: Option<&Path>,
) -> Result<Box<dyn SpeechFeatures>> {
    let s = Settings {
        backend,
        table: settings,
    };
    let features_dir = s.str("features_dir")?.map(PathBuf::from);
    let opened: Box<dyn SpeechFeatures> = match backend {
        "precomputed" | "deepspeech" => {
            s.check_keys(&["dir", "fps"])?;
            let dir = s
                .str("dir")?
                .ok_or_else(|| s.bad("dir", "required: the folder holding <sequence>.npy files"))?;
            let fps = match (s.f64("fps")?, backend) {
                (Some(fps), _) => fps,
                (None, "deepspeech") => 50.0,
                (None, _) => return Err(s.bad("fps", "required: feature frames per second")),
            };
            Box::new(Precomputed::new(backend, PathBuf::from(dir), dim, fps)?)
        }
        "log-mel" => {
            s.check_keys(&[
                "n_fft",
                "hop_length",
                "win_length",
                "n_mels",
                "fmin",
                "fmax",
                "center",
                "pad_mode",
                "power",
                "features_dir",
            ])?;
            Box::new(LogMel::new(mel_config(&s)?)?)
        }
        "whisper-base" => {
            s.check_keys(&[
                "model_dir",
                "window_frames",
                "overlap_frames",
                "fit_frames",
                "features_dir",
            ])?;
            let stitch = whisper_stitch(settings)?;
            let model_dir = match s.str("model_dir")? {
                Some(dir) => PathBuf::from(dir),
                None => {
                    crate::setup::whisper_base_dir(&crate::setup::resolve_cache_dir(cache_dir)?)
                }
            };
            Box::new(WhisperBase::new(model_dir, stitch)?)
        }
        other => {
            return Err(Error::Config(format!(
                "unknown feature backend '{other}' (known: precomputed, deepspeech, log-mel, whisper-base)"
            )));
        }
    };
    if opened.dim() != dim {
        return Err(Error::Config(format!(
            "features.dim = {dim}, but backend '{backend}' with these settings gives {} values per frame",
            opened.dim()
        )));
    }
    match features_dir {
        Some(dir) => Ok(Box::new(Cached::new(opened, dir)?)),
        None => Ok(opened),
    }
}

/// The values per frame a computing backend gives with its default settings (`None` for
/// the precomputed backends, whose width is whatever their files hold).
pub fn default_dim(backend: &str) -> Option<usize> {
    match backend {
        "log-mel" => Some(MelConfig::default().n_mels),
        "whisper-base" => Some(whisper::WhisperDims::base().n_audio_state),
        _ => None,
    }
}

/// [`open_backend`] for a model config's `[features]` section.
pub fn open_from_config(
    config: &crate::config::FeatureConfig,
    cache_dir: Option<&Path>,
) -> Result<Box<dyn SpeechFeatures>> {
    open_backend(&config.backend, config.dim, &config.settings, cache_dir)
}

/// Where a dataset keeps features `hava features` precomputed for `backend`.
pub fn dataset_feature_dir(data: &Path, backend: &str) -> std::path::PathBuf {
    data.join("features").join(backend)
}

/// [`open_from_config`] for a dataset: when `data` has `features/<backend>/` and the
/// settings name no folder of their own, that folder is read (precomputed backends) or used
/// as a cache (computing backends). Training and evaluation open stage 1's features this
/// way; the folder is not written into checkpoints (it belongs to this machine).
pub fn open_for_dataset(
    config: &crate::config::FeatureConfig,
    data: &Path,
    cache_dir: Option<&Path>,
) -> Result<Box<dyn SpeechFeatures>> {
    let mut config = config.clone();
    let dir = dataset_feature_dir(data, &config.backend);
    let settings = &mut config.settings;
    if dir.is_dir() && !settings.contains_key("dir") && !settings.contains_key("features_dir") {
        let key = match config.backend.as_str() {
            "precomputed" | "deepspeech" => "dir",
            _ => "features_dir",
        };
        settings.insert(
            key.into(),
            toml::Value::String(dir.to_string_lossy().into_owned()),
        );
    }
    open_from_config(&config, cache_dir)
}
