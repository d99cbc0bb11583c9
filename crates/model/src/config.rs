//! The model configuration: every width, option and training default of both stages in
//! one TOML document (`configs/paper.toml`, the paper's, is the documented default).
//! Unknown keys are rejected and nonsense values are reported with the key that holds them.
//!
//! Missing keys take the defaults written here, which are the paper's values where it
//! states them and widths sized for a 2-core CPU where it does not (`configs/paper.toml`).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// Largest width (channels, hidden units, feature dims) a config may ask for. Anything
/// larger is a typo, and would only fail later with an enormous allocation.
pub const MAX_WIDTH: usize = 1 << 16;
/// Largest number of layers of any one kind.
pub const MAX_LAYERS: usize = 64;
/// Largest number of Fourier frequencies: 2^k * pi * x loses all precision beyond this
/// even in f64.
pub const MAX_FREQUENCIES: usize = 40;

/// The paper's ablations, all the same code with parts switched off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// Full model: local + global audio features, graph convolutions.
    #[default]
    LgGcn,
    /// No global audio feature: AGM absent.
    LGcn,
    /// No local audio feature: ALM absent.
    GGcn,
    /// No graph edges: each GraphConv loses its neighbour term `W1 * sum_j x_j`.
    LgMlp,
}

impl Variant {
    /// Whether the audio local module is part of the model.
    pub fn has_alm(self) -> bool {
        self != Variant::GGcn
    }
    /// Whether the audio global module is part of the model.
    pub fn has_agm(self) -> bool {
        self != Variant::LGcn
    }
    /// Whether GraphConv layers use the mesh edges.
    pub fn has_edges(self) -> bool {
        self != Variant::LgMlp
    }
    /// The name used in config files.
    pub fn name(self) -> &'static str {
        match self {
            Variant::LgGcn => "lg-gcn",
            Variant::LGcn => "l-gcn",
            Variant::GGcn => "g-gcn",
            Variant::LgMlp => "lg-mlp",
        }
    }
}

/// The whole model configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    pub variant: Variant,
    pub features: FeatureConfig,
    pub alm: AlmConfig,
    pub agm: AgmConfig,
    pub mlm: MlmConfig,
    pub fsm: FsmConfig,
    pub psm: PsmConfig,
    pub train: TrainConfig,
}

/// The `[features]` section; defined in hava-features beside the backends it selects.
pub use hava_features::FeatureConfig;

/// Audio local module: convolutions over time, then an MLP whose last layer gives one
/// `c_local` feature per vertex.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlmConfig {
    pub conv_layers: usize,
    pub conv_channels: usize,
    pub kernel: usize,
    pub stride: usize,
    /// Units of the hidden Linear layers.
    pub hidden: usize,
    /// Linear layers in total, including the last one (hidden -> N * c_local).
    pub linear_layers: usize,
    pub c_local: usize,
}

impl Default for AlmConfig {
    fn default() -> Self {
        Self {
            conv_layers: 5,
            conv_channels: 64,
            kernel: 4,
            stride: 1,
            hidden: 256,
            linear_layers: 4,
            c_local: 8,
        }
    }
}

/// Audio global module (VOCA's speech encoder): strided convolutions, FC + tanh, FC -> S.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgmConfig {
    /// Output channels of each convolution; its length is the number of convolutions.
    pub conv_filters: Vec<usize>,
    pub kernel: usize,
    pub stride: usize,
    /// Units of the tanh layer.
    pub hidden: usize,
    /// S: the size of the global feature broadcast to every vertex.
    pub out: usize,
}

impl Default for AgmConfig {
    fn default() -> Self {
        Self {
            conv_filters: vec![32, 32, 64, 64],
            kernel: 3,
            stride: 2,
            hidden: 128,
            out: 64,
        }
    }
}

/// Mesh local module: Fourier embedding of the normalised vertex index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MlmConfig {
    /// Frequencies 2^k * pi for k in 0..frequencies; the embedding has 2 * frequencies + 1
    /// dims (the index itself, then all sines, then all cosines).
    pub frequencies: usize,
}

impl Default for MlmConfig {
    fn default() -> Self {
        Self { frequencies: 20 }
    }
}

/// Fusion module: GraphConv layers (pytorch3d's definition), then Linear -> 3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FsmConfig {
    pub layers: usize,
    pub hidden: usize,
    /// Negative slope of the LeakyReLU after every GraphConv layer.
    pub leaky_slope: f64,
    /// The displacement is the output Linear's result times this: the unit the network
    /// predicts in, in mesh units (0.001 on a metre mesh: millimetres). Adam moves weights
    /// by about the learning rate per step whatever the loss's scale, so an output layer
    /// working in metres overshoots sub-millimetre motion (FLAME's); 1 keeps mesh units
    /// (checkpoints written before this key existed).
    pub output_scale: f64,
}

impl Default for FsmConfig {
    fn default() -> Self {
        Self {
            layers: 8,
            hidden: 64,
            leaky_slope: 0.2,
            output_scale: 1.0,
        }
    }
}

/// Pose module: causal Conv1d stack over log-mel frames, stacked LSTM, Linear -> 3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PsmConfig {
    /// Mel bands per input frame.
    pub mels: usize,
    pub conv_layers: usize,
    pub conv_channels: usize,
    /// Kernel of every convolution; each is causal (kernel - 1 frames of left context).
    pub kernel: usize,
    pub lstm_layers: usize,
    pub lstm_hidden: usize,
}

impl Default for PsmConfig {
    fn default() -> Self {
        Self {
            mels: 80,
            conv_layers: 7,
            conv_channels: 128,
            kernel: 3,
            lstm_layers: 2,
            lstm_hidden: 256,
        }
    }
}

/// Training defaults of both stages (the paper's values).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    pub stage1: Stage1TrainConfig,
    pub stage2: Stage2TrainConfig,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Stage1TrainConfig {
    /// Adam learning rate.
    pub lr: f64,
    /// Frames per batch.
    pub batch: usize,
    pub epochs: usize,
    /// lambda in L1 + lambda * L1(velocity).
    pub velocity_weight: f64,
    /// hava's option, off (1) in the paper: vertices of the rig's `mouth_group` count this
    /// many times in both loss terms (scaled by the group's weights, normalised so the mean
    /// vertex weight stays 1). The lips are a few percent of a face's vertices, and the
    /// brief bilabial closures are the motion a plain mean blurs first.
    pub mouth_weight: f64,
    /// The rig group `mouth_weight` applies to.
    pub mouth_group: String,
    /// Normalise the speech features per dimension by the training frames' mean and std
    /// (stored as `input_norm.*` in the checkpoint; see `hava_model::face_network`).
    pub normalise_input: bool,
    /// Learning-rate schedule over the run: `constant` (the paper) or `cosine` (from `lr`
    /// down to `lr * lr_final_ratio` at the last step).
    pub lr_schedule: LrSchedule,
    pub lr_final_ratio: f64,
    /// hava's option, off (0) in the paper: Gaussian noise added to every speech-feature
    /// row of a training batch, its std this many times the dimension's std over the
    /// training frames. Held-out voices' features differ from the training voices' by more
    /// than the network, fitting 34 voices closely, has seen.
    pub input_noise: f64,
    /// hava's option, off (0): one Gaussian offset per batch added to all its rows (std this
    /// many times each dimension's std), as a voice's shift of the whole utterance would be.
    pub input_shift: f64,
}

impl Default for Stage1TrainConfig {
    fn default() -> Self {
        Self {
            lr: 1e-4,
            batch: 64,
            epochs: 50,
            velocity_weight: 10.0,
            mouth_weight: 1.0,
            mouth_group: "lip_area".into(),
            normalise_input: false,
            lr_schedule: LrSchedule::Constant,
            lr_final_ratio: 0.05,
            input_noise: 0.0,
            input_shift: 0.0,
        }
    }
}

/// How the learning rate moves over a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum LrSchedule {
    #[default]
    Constant,
    /// Half a cosine from the base rate to `base * final_ratio` over every planned step.
    Cosine,
}

impl LrSchedule {
    /// The rate at `step` of `total` steps.
    pub fn at(self, base: f64, final_ratio: f64, step: u64, total: u64) -> f64 {
        match self {
            LrSchedule::Constant => base,
            LrSchedule::Cosine => {
                let t = (step as f64 / total.max(1) as f64).clamp(0.0, 1.0);
                let lo = base * final_ratio;
                lo + 0.5 * (base - lo) * (1.0 + (std::f64::consts::PI * t).cos())
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Stage2TrainConfig {
    /// Adam learning rate.
    pub lr: f64,
    /// Sequences per batch.
    pub batch: usize,
    /// Frames per training sequence (LSTM time steps).
    pub seq_len: usize,
    pub epochs: usize,
}

impl Default for Stage2TrainConfig {
    fn default() -> Self {
        Self {
            lr: 1e-4,
            batch: 8,
            seq_len: 30,
            epochs: 1,
        }
    }
}

/// Output length of a 1-D convolution, or None when the input is too short.
pub(crate) fn conv_out_len(
    len: usize,
    kernel: usize,
    stride: usize,
    padding: usize,
) -> Option<usize> {
    let padded = len + 2 * padding;
    (padded >= kernel).then(|| (padded - kernel) / stride + 1)
}

impl ModelConfig {
    /// Parses and validates TOML text; `source` names where it came from in errors.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Self> {
        let cfg: ModelConfig = toml::from_str(text).map_err(|e| ModelError::Config {
            origin: source.to_string(),
            message: e.message().to_string() + &span_hint(text, e.span()),
        })?;
        cfg.validate().map_err(|message| ModelError::Config {
            origin: source.to_string(),
            message,
        })?;
        Ok(cfg)
    }

    /// Reads, parses and validates a TOML config file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|err| ModelError::Io {
            path: path.to_path_buf(),
            what: "cannot read model config",
            err,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// The config as TOML text (what checkpoints store).
    pub fn to_toml_string(&self) -> String {
        // Serialising plain structs of numbers, strings and a TOML table cannot fail.
        toml::to_string(self).expect("model config serialises to TOML")
    }

    /// Length of the ALM's conv output for the configured window.
    pub fn alm_conv_out_len(&self) -> Option<usize> {
        (0..self.alm.conv_layers).try_fold(self.features.window, |len, _| {
            conv_out_len(len, self.alm.kernel, self.alm.stride, 0)
        })
    }

    /// AGM convolutions pad kernel / 2 frames each side (VOCA's "same"-style padding).
    pub fn agm_padding(&self) -> usize {
        self.agm.kernel / 2
    }

    /// Length of the AGM's conv output for the configured window.
    pub fn agm_conv_out_len(&self) -> Option<usize> {
        self.agm
            .conv_filters
            .iter()
            .try_fold(self.features.window, |len, _| {
                conv_out_len(len, self.agm.kernel, self.agm.stride, self.agm_padding())
            })
    }

    /// Width of the MLM embedding: the index plus a sine and a cosine per frequency.
    pub fn mlm_dim(&self) -> usize {
        2 * self.mlm.frequencies + 1
    }

    /// Width of the per-vertex feature entering the first GraphConv layer.
    pub fn fsm_in_dim(&self) -> usize {
        let local = if self.variant.has_alm() {
            self.alm.c_local
        } else {
            0
        };
        let global = if self.variant.has_agm() {
            self.agm.out
        } else {
            0
        };
        local + global + self.mlm_dim()
    }

    /// Checks every value; the message names the offending key.
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.validate_audio_modules()?;
        self.validate_fsm_and_psm()?;
        self.validate_training()
    }

    /// The features and the audio modules that read them (ALM, AGM, MLM).
    fn validate_audio_modules(&self) -> std::result::Result<(), String> {
        let f = &self.features;
        if f.backend.trim().is_empty() {
            return Err("features.backend is empty: name the feature extractor".into());
        }
        check_width("features.dim", f.dim)?;
        check_width("features.window", f.window)?;
        if f.window_lead > f.window / 2 {
            return Err(format!(
                "features.window_lead = {} would leave frame outside its own window of {}: at most {}",
                f.window_lead,
                f.window,
                f.window / 2
            ));
        }

        let a = &self.alm;
        check_layers("alm.conv_layers", a.conv_layers, 1)?;
        check_width("alm.conv_channels", a.conv_channels)?;
        check_width("alm.kernel", a.kernel)?;
        check_width("alm.stride", a.stride)?;
        check_width("alm.hidden", a.hidden)?;
        check_layers("alm.linear_layers", a.linear_layers, 1)?;
        check_width("alm.c_local", a.c_local)?;
        if self.variant.has_alm() && self.alm_conv_out_len().is_none() {
            return Err(format!(
                "alm: {} convolutions of kernel {} stride {} need a longer window than \
                 features.window = {}",
                a.conv_layers, a.kernel, a.stride, f.window
            ));
        }

        let g = &self.agm;
        check_layers("agm.conv_filters (count)", g.conv_filters.len(), 1)?;
        for (i, &c) in g.conv_filters.iter().enumerate() {
            check_width(&format!("agm.conv_filters[{i}]"), c)?;
        }
        check_width("agm.kernel", g.kernel)?;
        check_width("agm.stride", g.stride)?;
        check_width("agm.hidden", g.hidden)?;
        check_width("agm.out", g.out)?;
        if self.variant.has_agm() && self.agm_conv_out_len().is_none() {
            return Err(format!(
                "agm: {} convolutions of kernel {} stride {} need a longer window than \
                 features.window = {}",
                g.conv_filters.len(),
                g.kernel,
                g.stride,
                f.window
            ));
        }

        if self.mlm.frequencies > MAX_FREQUENCIES {
            return Err(format!(
                "mlm.frequencies = {}: at most {MAX_FREQUENCIES} (2^k * pi * x has no precision left beyond)",
                self.mlm.frequencies
            ));
        }

        Ok(())
    }

    /// The fusion network (FsM) and the pose network (PsM).
    fn validate_fsm_and_psm(&self) -> std::result::Result<(), String> {
        let s = &self.fsm;
        check_layers("fsm.layers", s.layers, 1)?;
        check_width("fsm.hidden", s.hidden)?;
        if !(s.leaky_slope.is_finite() && (0.0..1.0).contains(&s.leaky_slope)) {
            return Err(format!(
                "fsm.leaky_slope = {}: must be in [0, 1)",
                s.leaky_slope
            ));
        }
        if !(s.output_scale.is_finite() && s.output_scale > 0.0) {
            return Err(format!(
                "fsm.output_scale = {}: must be a positive number",
                s.output_scale
            ));
        }

        let p = &self.psm;
        check_width("psm.mels", p.mels)?;
        check_layers("psm.conv_layers", p.conv_layers, 0)?;
        check_width("psm.conv_channels", p.conv_channels)?;
        check_width("psm.kernel", p.kernel)?;
        check_layers("psm.lstm_layers", p.lstm_layers, 1)?;
        check_width("psm.lstm_hidden", p.lstm_hidden)?;

        Ok(())
    }

    /// Both stages' training settings.
    fn validate_training(&self) -> std::result::Result<(), String> {
        let t1 = &self.train.stage1;
        check_rate("train.stage1.lr", t1.lr)?;
        check_width("train.stage1.batch", t1.batch)?;
        check_width("train.stage1.epochs", t1.epochs)?;
        if !(t1.velocity_weight.is_finite() && t1.velocity_weight >= 0.0) {
            return Err(format!(
                "train.stage1.velocity_weight = {}: must be finite and >= 0",
                t1.velocity_weight
            ));
        }
        if !(t1.mouth_weight.is_finite() && t1.mouth_weight > 0.0) {
            return Err(format!(
                "train.stage1.mouth_weight = {}: must be finite and > 0 (1: off)",
                t1.mouth_weight
            ));
        }
        for (name, v) in [
            ("input_noise", t1.input_noise),
            ("input_shift", t1.input_shift),
        ] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return Err(format!(
                    "train.stage1.{name} = {v}: must be in 0..=10 (0: off)"
                ));
            }
        }
        if !(t1.lr_final_ratio.is_finite() && t1.lr_final_ratio > 0.0 && t1.lr_final_ratio <= 1.0) {
            return Err(format!(
                "train.stage1.lr_final_ratio = {}: must be in (0, 1]",
                t1.lr_final_ratio
            ));
        }
        let t2 = &self.train.stage2;
        check_rate("train.stage2.lr", t2.lr)?;
        check_width("train.stage2.batch", t2.batch)?;
        check_width("train.stage2.seq_len", t2.seq_len)?;
        check_width("train.stage2.epochs", t2.epochs)?;
        Ok(())
    }
}

/// `key = v` is a layer width (or count of something) in 1..=[`MAX_WIDTH`].
fn check_width(key: &str, v: usize) -> std::result::Result<(), String> {
    if v == 0 || v > MAX_WIDTH {
        Err(format!("{key} = {v}: must be between 1 and {MAX_WIDTH}"))
    } else {
        Ok(())
    }
}

/// `key = v` is a layer count in `min`..=[`MAX_LAYERS`].
fn check_layers(key: &str, v: usize, min: usize) -> std::result::Result<(), String> {
    if v < min || v > MAX_LAYERS {
        Err(format!(
            "{key} = {v}: must be between {min} and {MAX_LAYERS}"
        ))
    } else {
        Ok(())
    }
}

/// `key = v` is a learning rate in (0, 1].
fn check_rate(key: &str, v: f64) -> std::result::Result<(), String> {
    if v.is_finite() && v > 0.0 && v <= 1.0 {
        Ok(())
    } else {
        Err(format!("{key} = {v}: must be a learning rate in (0, 1]"))
    }
}

/// " (line L)" for a TOML error span, so messages point into the file.
fn span_hint(text: &str, span: Option<std::ops::Range<usize>>) -> String {
    match span {
        Some(r) if r.start <= text.len() => {
            let line = text[..r.start].bytes().filter(|&b| b == b'\n').count() + 1;
            format!(" (line {line})")
        }
        _ => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cosine_schedule_runs_from_the_base_rate_to_its_final_share() {
        let at = |step| LrSchedule::Cosine.at(1e-3, 0.05, step, 100);
        assert!((at(0) - 1e-3).abs() < 1e-15);
        assert!((at(50) - 0.5 * (1e-3 + 5e-5)).abs() < 1e-12);
        assert!((at(100) - 5e-5).abs() < 1e-15);
        assert!((1..100).all(|s| at(s) < at(s - 1)), "monotone");
        assert_eq!(LrSchedule::Constant.at(1e-3, 0.05, 70, 100), 1e-3);
    }

    #[test]
    fn hava_training_options_parse_and_are_checked() {
        let cfg = ModelConfig::from_toml_str(
            "[train.stage1]\nmouth_weight = 6.0\nlr_schedule = \"cosine\"\nnormalise_input = true\n",
            "test",
        )
        .unwrap();
        let t1 = &cfg.train.stage1;
        assert_eq!(
            (t1.mouth_weight, t1.lr_schedule, t1.normalise_input),
            (6.0, LrSchedule::Cosine, true)
        );
        assert_eq!(t1.mouth_group, "lip_area");
        for bad in [
            "mouth_weight = 0.0",
            "lr_final_ratio = 1.5",
            "lr_schedule = \"step\"",
        ] {
            let text = format!("[train.stage1]\n{bad}\n");
            assert!(ModelConfig::from_toml_str(&text, "test").is_err(), "{bad}");
        }
    }
}
