//! A run folder's files: the resume state (`state.safetensors`: weights, Adam moments and,
//! in its metadata, where the run stands), the metrics log (`metrics.jsonl`) and the
//! loss curve (`loss.png`).
//!
//! The state is written atomically; floating-point sums in it are stored as their bit
//! patterns so a resumed run continues with exactly the numbers it stopped with.

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use safetensors::SafeTensors;
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError};

pub const STATE_FILE: &str = "state.safetensors";
pub const METRICS_FILE: &str = "metrics.jsonl";
pub const BEST_FILE: &str = "best.safetensors";
pub const LAST_FILE: &str = "last.safetensors";
pub const PLOT_FILE: &str = "loss.png";
const STATE_FORMAT: &str = "hava-train-state/1";
const STATE_KEY: &str = "hava.train_state";

/// A running sum of losses over batches, exact across save and load.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Accum {
    pub batches: u64,
    pub frames: u64,
    pub total: f64,
    pub parts: BTreeMap<String, f64>,
}

impl Accum {
    pub fn add(&mut self, total: f64, parts: &BTreeMap<String, f64>, frames: usize) {
        self.batches += 1;
        self.frames += frames as u64;
        self.total += total;
        for (k, v) in parts {
            *self.parts.entry(k.clone()).or_default() += v;
        }
    }

    /// Means over the batches added.
    pub fn mean(&self) -> crate::Losses {
        let n = self.batches.max(1) as f64;
        crate::Losses {
            total: self.total / n,
            parts: self.parts.iter().map(|(k, v)| (k.clone(), v / n)).collect(),
        }
    }
}

#[derive(Serialize, Deserialize)]
struct AccumBits {
    batches: u64,
    frames: u64,
    total: u64,
    parts: BTreeMap<String, u64>,
}

impl From<&Accum> for AccumBits {
    fn from(a: &Accum) -> Self {
        Self {
            batches: a.batches,
            frames: a.frames,
            total: a.total.to_bits(),
            parts: a
                .parts
                .iter()
                .map(|(k, v)| (k.clone(), v.to_bits()))
                .collect(),
        }
    }
}

impl From<AccumBits> for Accum {
    fn from(a: AccumBits) -> Self {
        Self {
            batches: a.batches,
            frames: a.frames,
            total: f64::from_bits(a.total),
            parts: a
                .parts
                .into_iter()
                .map(|(k, v)| (k, f64::from_bits(v)))
                .collect(),
        }
    }
}

/// Where a run stands, apart from its tensors.
#[derive(Debug, Clone, PartialEq)]
pub struct Position {
    pub stage: String,
    pub seed: u64,
    /// The effective config as TOML, with the epoch count zeroed (a resumed run may
    /// extend it).
    pub config: String,
    /// The epoch to run next and the batch of it to start with.
    pub epoch: u64,
    pub batch: u64,
    pub step: u64,
    pub adam_step: u64,
    pub best_val: Option<crate::Losses>,
    pub best_epoch: Option<u64>,
    pub last_val: Option<crate::Losses>,
    /// Training losses of the current epoch so far, and since the last metrics line.
    pub epoch_accum: Accum,
    pub log_accum: Accum,
    /// Seconds of training across earlier sessions.
    pub elapsed_s: f64,
    /// Lines of `metrics.jsonl` that belong to the run at this position.
    pub metrics_lines: u64,
}

#[derive(Serialize, Deserialize)]
struct PositionJson {
    format: String,
    stage: String,
    seed: u64,
    config: String,
    epoch: u64,
    batch: u64,
    step: u64,
    adam_step: u64,
    best_val: Option<LossesBits>,
    best_epoch: Option<u64>,
    last_val: Option<LossesBits>,
    epoch_accum: AccumBits,
    log_accum: AccumBits,
    elapsed_s: u64,
    metrics_lines: u64,
}

#[derive(Serialize, Deserialize)]
struct LossesBits {
    total: u64,
    parts: BTreeMap<String, u64>,
}

impl From<&crate::Losses> for LossesBits {
    fn from(l: &crate::Losses) -> Self {
        Self {
            total: l.total.to_bits(),
            parts: l
                .parts
                .iter()
                .map(|(k, v)| (k.clone(), v.to_bits()))
                .collect(),
        }
    }
}

impl From<LossesBits> for crate::Losses {
    fn from(l: LossesBits) -> Self {
        Self {
            total: f64::from_bits(l.total),
            parts: l
                .parts
                .into_iter()
                .map(|(k, v)| (k, f64::from_bits(v)))
                .collect(),
        }
    }
}

/// Writes the resume state: `weights` as `w.<name>`, `optimizer` (already prefixed
/// `m.` / `v.`) and the position.
pub fn save_state(
    path: &Path,
    position: &Position,
    weights: &BTreeMap<String, Tensor>,
    optimizer: &BTreeMap<String, Tensor>,
) -> Result<()> {
    let json = PositionJson {
        format: STATE_FORMAT.into(),
        stage: position.stage.clone(),
        seed: position.seed,
        config: position.config.clone(),
        epoch: position.epoch,
        batch: position.batch,
        step: position.step,
        adam_step: position.adam_step,
        best_val: position.best_val.as_ref().map(Into::into),
        best_epoch: position.best_epoch,
        last_val: position.last_val.as_ref().map(Into::into),
        epoch_accum: (&position.epoch_accum).into(),
        log_accum: (&position.log_accum).into(),
        elapsed_s: position.elapsed_s.to_bits(),
        metrics_lines: position.metrics_lines,
    };
    let mut info = HashMap::new();
    info.insert(
        STATE_KEY.to_string(),
        serde_json::to_string(&json).expect("state serialises"),
    );
    let mut named: Vec<(String, Tensor)> = Vec::new();
    for (name, t) in weights {
        named.push((format!("w.{name}"), t.contiguous()?));
    }
    for (name, t) in optimizer {
        named.push((name.clone(), t.contiguous()?));
    }
    let bytes = safetensors::serialize(named.iter().map(|(n, t)| (n.as_str(), t)), Some(info))
        .map_err(|e| TrainError::Resume {
            path: path.to_path_buf(),
            message: format!("cannot serialise state: {e}"),
        })?;
    hava_io::atomic::write_atomically(path, |w| w.write_all(&bytes))
        .map_err(|e| TrainError::io(path, "cannot write resume state", e))
}

/// A loaded resume state.
pub struct SavedState {
    pub position: Position,
    /// Weights by variable name (the `w.` prefix removed).
    pub weights: HashMap<String, Tensor>,
    /// Adam moments, keys `m.<name>` / `v.<name>`.
    pub optimizer: HashMap<String, Tensor>,
}

pub fn load_state(path: &Path, device: &Device) -> Result<SavedState> {
    let err = |message: String| TrainError::Resume {
        path: path.to_path_buf(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => {
            err("no resume state here (the run never saved one: start it without --resume)".into())
        }
        _ => TrainError::io(path, "cannot read resume state", e),
    })?;
    let st = SafeTensors::deserialize(&bytes)
        .map_err(|e| err(format!("not a readable state file (truncated?): {e:?}")))?;
    let (_, header) =
        SafeTensors::read_metadata(&bytes).map_err(|e| err(format!("unreadable header: {e:?}")))?;
    let text = header
        .metadata()
        .as_ref()
        .and_then(|m| m.get(STATE_KEY))
        .ok_or_else(|| err(format!("metadata lacks '{STATE_KEY}'")))?;
    let json: PositionJson =
        serde_json::from_str(text).map_err(|e| err(format!("bad '{STATE_KEY}': {e}")))?;
    if json.format != STATE_FORMAT {
        return Err(err(format!(
            "format '{}', this build reads '{STATE_FORMAT}'",
            json.format
        )));
    }
    let position = Position {
        stage: json.stage,
        seed: json.seed,
        config: json.config,
        epoch: json.epoch,
        batch: json.batch,
        step: json.step,
        adam_step: json.adam_step,
        best_val: json.best_val.map(Into::into),
        best_epoch: json.best_epoch,
        last_val: json.last_val.map(Into::into),
        epoch_accum: json.epoch_accum.into(),
        log_accum: json.log_accum.into(),
        elapsed_s: f64::from_bits(json.elapsed_s),
        metrics_lines: json.metrics_lines,
    };
    let mut weights = HashMap::new();
    let mut optimizer = HashMap::new();
    for (name, view) in st.tensors() {
        let t = candle_core::safetensors::Load::load(&view, device)
            .map_err(|e| err(format!("tensor '{name}': {e}")))?;
        if let Some(w) = name.strip_prefix("w.") {
            weights.insert(w.to_string(), t);
        } else {
            optimizer.insert(name, t);
        }
    }
    Ok(SavedState {
        position,
        weights,
        optimizer,
    })
}

/// The append-only metrics log, one JSON object per line.
pub struct MetricsLog {
    path: PathBuf,
    lines: u64,
}

impl MetricsLog {
    /// Starts an empty log at `path`, replacing any.
    pub fn create(path: &Path) -> Result<Self> {
        std::fs::write(path, b"")
            .map_err(|e| TrainError::io(path, "cannot create metrics log", e))?;
        Ok(Self {
            path: path.to_path_buf(),
            lines: 0,
        })
    }

    /// Reopens a log, keeping its first `lines` lines: anything a killed session wrote
    /// after its last saved state is dropped, since the resumed run writes it again.
    pub fn reopen(path: &Path, lines: u64) -> Result<Self> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound && lines == 0 => String::new(),
            Err(e) => return Err(TrainError::io(path, "cannot read metrics log", e)),
        };
        let kept: Vec<&str> = text.lines().take(lines as usize).collect();
        if (kept.len() as u64) < lines {
            return Err(TrainError::Resume {
                path: path.to_path_buf(),
                message: format!(
                    "the metrics log has {} lines, the resume state expects at least {lines}",
                    kept.len()
                ),
            });
        }
        let mut out = kept.join("\n");
        if !out.is_empty() {
            out.push('\n');
        }
        hava_io::atomic::write_atomically(path, |w| w.write_all(out.as_bytes()))
            .map_err(|e| TrainError::io(path, "cannot rewrite metrics log", e))?;
        Ok(Self {
            path: path.to_path_buf(),
            lines,
        })
    }

    pub fn lines(&self) -> u64 {
        self.lines
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one record (flushed at once, so a kill loses nothing written).
    pub fn append(&mut self, record: &serde_json::Value) -> Result<()> {
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&self.path)
            .map_err(|e| TrainError::io(&self.path, "cannot open metrics log", e))?;
        let mut line = record.to_string();
        line.push('\n');
        f.write_all(line.as_bytes())
            .map_err(|e| TrainError::io(&self.path, "cannot append to metrics log", e))?;
        self.lines += 1;
        Ok(())
    }

    /// Every record, parsed.
    pub fn records(&self) -> Result<Vec<serde_json::Value>> {
        read_metrics(&self.path)
    }
}

/// Parses a `metrics.jsonl`; a malformed line is an error naming its number.
pub fn read_metrics(path: &Path) -> Result<Vec<serde_json::Value>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| TrainError::io(path, "cannot read metrics log", e))?;
    text.lines()
        .enumerate()
        .map(|(i, line)| {
            serde_json::from_str(line).map_err(|e| TrainError::Resume {
                path: path.to_path_buf(),
                message: format!("line {} is not JSON: {e}", i + 1),
            })
        })
        .collect()
}

/// Draws train and validation loss per epoch (log y axis) into `path` with hava-render.
pub fn plot_losses(path: &Path, records: &[serde_json::Value], title: &str) -> Result<()> {
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for r in records.iter().filter(|r| r["kind"] == "epoch") {
        let epoch = r["epoch"].as_f64().unwrap_or_default() + 1.0;
        if let Some(v) = r["train"]["total"].as_f64() {
            train.push([epoch, v]);
        }
        if let Some(v) = r["val"]["total"].as_f64() {
            val.push([epoch, v]);
        }
    }
    let chart = hava_render::Chart::new(title)
        .x_label("epoch")
        .y_label("loss")
        .log_y()
        .with_series(hava_render::Series::new("train", train))
        .with_series(hava_render::Series::new("validation", val));
    chart.save_png(path).map_err(|e| TrainError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}
