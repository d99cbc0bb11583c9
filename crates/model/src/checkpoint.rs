//! The model checkpoint: one safetensors file holding the weights (named by where they
//! live: `alm.conv0.weight`, `fsm.gcn3.w1.bias`, `psm.lstm.weight_hh_l1`, ...) and, in its
//! string metadata, everything needed to use them safely:
//!
//! | key                  | value                                                   |
//! |----------------------|---------------------------------------------------------|
//! | `hava.format`        | `hava-model/1`                                          |
//! | `hava.config`        | the full [`ModelConfig`] as TOML                        |
//! | `hava.feature`       | JSON `{backend, dim, window, [window_lead,] settings}` (copy of config) |
//! | `hava.vertex_count`  | template vertex count, decimal                          |
//! | `hava.topology_hash` | caller's topology hash, 16 hex digits                   |
//! | `hava.provenance`    | free-form JSON (command, data, epochs, git rev, ...)    |
//!
//! Weights are stored as f32 or f16 ([`StoredDType`]) and always loaded as f32. Writes go
//! to a temporary file in the same directory, then rename. Loads read the file
//! once (allocation bounded by its length), check it, and report what differs from what
//! the caller expects.

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use safetensors::SafeTensors;

use crate::config::ModelConfig;
use crate::error::{ModelError, Result};
use crate::face_network::Stage1;
use crate::psm::Psm;

/// Format tag written to and required from every checkpoint.
pub const FORMAT: &str = "hava-model/1";

/// What a checkpoint says about itself.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckpointMeta {
    pub config: ModelConfig,
    pub vertex_count: usize,
    pub topology_hash: u64,
    pub provenance: serde_json::Value,
}

/// What the caller is about to use a checkpoint with; `None` fields are not checked.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Expected {
    pub vertex_count: Option<usize>,
    pub topology_hash: Option<u64>,
    /// Feature backend name (`features.backend`).
    pub feature_backend: Option<String>,
    /// Values per feature frame (`features.dim`).
    pub feature_dim: Option<usize>,
}

/// A loaded checkpoint: its metadata and weights.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    pub path: PathBuf,
    pub meta: CheckpointMeta,
    pub tensors: HashMap<String, Tensor>,
}

/// The named tensors of a VarMap (what training holds), for [`save`].
pub fn varmap_tensors(varmap: &VarMap) -> BTreeMap<String, Tensor> {
    let data = varmap
        .data()
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    data.iter()
        .map(|(name, var)| (name.clone(), var.as_tensor().clone()))
        .collect()
}

fn feature_json(cfg: &ModelConfig) -> String {
    let mut json = serde_json::json!({
        "backend": cfg.features.backend,
        "dim": cfg.features.dim,
        "window": cfg.features.window,
        "settings": cfg.features.settings,
    });
    // Only where set, so checkpoints written before the field existed still agree.
    if cfg.features.window_lead != 0 {
        json["window_lead"] = cfg.features.window_lead.into();
    }
    json.to_string()
}

/// How a checkpoint stores its weights. Loading always yields f32; f16 halves the file
/// (what the committed default model uses) at ~1e-3 relative rounding per weight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StoredDType {
    #[default]
    F32,
    F16,
}

impl StoredDType {
    fn dtype(self) -> DType {
        match self {
            Self::F32 => DType::F32,
            Self::F16 => DType::F16,
        }
    }
}

/// Writes weights (as f32) and metadata atomically to `path`.
pub fn save(path: &Path, meta: &CheckpointMeta, tensors: &BTreeMap<String, Tensor>) -> Result<()> {
    save_as(path, meta, tensors, StoredDType::F32)
}

/// [`save`] with the weights stored as `stored`.
pub fn save_as(
    path: &Path,
    meta: &CheckpointMeta,
    tensors: &BTreeMap<String, Tensor>,
    stored: StoredDType,
) -> Result<()> {
    let ck_err = |message: String| ModelError::Checkpoint {
        path: path.to_path_buf(),
        message,
    };
    let mut info = HashMap::new();
    info.insert("hava.format".to_string(), FORMAT.to_string());
    info.insert("hava.config".to_string(), meta.config.to_toml_string());
    info.insert("hava.feature".to_string(), feature_json(&meta.config));
    info.insert(
        "hava.vertex_count".to_string(),
        meta.vertex_count.to_string(),
    );
    info.insert(
        "hava.topology_hash".to_string(),
        format!("{:016x}", meta.topology_hash),
    );
    info.insert("hava.provenance".to_string(), meta.provenance.to_string());
    // Input statistics stay f32: a feature whose mean is many standard deviations from zero
    // would lose most of its normalised precision to f16's rounding of the mean.
    let tensors = tensors
        .iter()
        .map(|(name, t)| {
            let dtype = if name.contains(crate::norm::INPUT_NORM_PATH) {
                DType::F32
            } else {
                stored.dtype()
            };
            Ok((name.as_str(), t.to_dtype(dtype)?.contiguous()?))
        })
        .collect::<Result<Vec<_>>>()?;
    let bytes = safetensors::serialize(tensors, Some(info))
        .map_err(|e| ck_err(format!("cannot serialise: {e}")))?;
    hava_io::atomic::write_atomically(path, |w| w.write_all(&bytes)).map_err(|err| ModelError::Io {
        path: path.to_path_buf(),
        what: "cannot write checkpoint",
        err,
    })
}

/// One checkpoint holding both stages: `face`'s stage-1 weights, metadata and config, with
/// `pose`'s PsM weights and `[psm]` config (what `hava animate` loads without
/// `--pose-model`). Any PsM weights in `face` are replaced.
pub fn combine(
    face: &Checkpoint,
    pose: &Checkpoint,
) -> Result<(CheckpointMeta, BTreeMap<String, Tensor>)> {
    if !pose.has_psm() {
        return Err(ModelError::Checkpoint {
            path: pose.path.clone(),
            message: "holds no pose-module (psm.*) weights".into(),
        });
    }
    if face.tensors.keys().all(|k| k.starts_with("psm.")) {
        return Err(ModelError::Checkpoint {
            path: face.path.clone(),
            message: "holds no stage-1 weights".into(),
        });
    }
    let mut tensors: BTreeMap<String, Tensor> = face
        .tensors
        .iter()
        .filter(|(k, _)| !k.starts_with("psm."))
        .map(|(k, t)| (k.clone(), t.clone()))
        .collect();
    tensors.extend(
        pose.tensors
            .iter()
            .filter(|(k, _)| k.starts_with("psm."))
            .map(|(k, t)| (k.clone(), t.clone())),
    );
    let mut config = face.meta.config.clone();
    config.psm = pose.meta.config.psm.clone();
    config.train.stage2 = pose.meta.config.train.stage2.clone();
    let meta = CheckpointMeta {
        config,
        vertex_count: face.meta.vertex_count,
        topology_hash: face.meta.topology_hash,
        // Stage 1's provenance stays at the top (readers look for its mesh rate there);
        // where the PsM came from is added under `pose_module`.
        provenance: {
            let mut p = match &face.meta.provenance {
                serde_json::Value::Object(m) => m.clone(),
                other => serde_json::Map::from_iter([("stage1".to_string(), other.clone())]),
            };
            p.insert(
                "pose_module".into(),
                serde_json::json!({
                    "file": pose.path.display().to_string(),
                    "provenance": pose.meta.provenance,
                }),
            );
            serde_json::Value::Object(p)
        },
    };
    Ok((meta, tensors))
}

impl Checkpoint {
    /// Reads and checks a checkpoint; `expected` lists what it must match.
    pub fn load(path: &Path, expected: &Expected, device: &Device) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|err| ModelError::Io {
            path: path.to_path_buf(),
            what: "cannot read checkpoint",
            err,
        })?;
        Self::from_bytes(path, &bytes, expected, device)
    }

    /// As [`Checkpoint::load`], from bytes already read from `path`.
    pub fn from_bytes(
        path: &Path,
        bytes: &[u8],
        expected: &Expected,
        device: &Device,
    ) -> Result<Self> {
        let ck_err = |message: String| ModelError::Checkpoint {
            path: path.to_path_buf(),
            message,
        };
        let st = SafeTensors::deserialize(bytes).map_err(|e| {
            ck_err(format!(
                "not a readable safetensors file (truncated or corrupt?): {e:?}"
            ))
        })?;
        let (_, header) = SafeTensors::read_metadata(bytes)
            .map_err(|e| ck_err(format!("unreadable safetensors header: {e:?}")))?;
        let info = header.metadata().clone().unwrap_or_default();
        let get = |key: &str| {
            info.get(key).ok_or_else(|| {
                ck_err(format!(
                    "metadata lacks '{key}' (not a hava model checkpoint?)"
                ))
            })
        };
        let format = get("hava.format")?;
        if format != FORMAT {
            return Err(ck_err(format!(
                "format '{format}', this build reads '{FORMAT}'"
            )));
        }
        let config = ModelConfig::from_toml_str(
            get("hava.config")?,
            &format!("{} [hava.config]", path.display()),
        )?;
        let vertex_count: usize = get("hava.vertex_count")?
            .parse()
            .map_err(|e| ck_err(format!("hava.vertex_count is not a count: {e}")))?;
        let topology_hash = u64::from_str_radix(get("hava.topology_hash")?, 16)
            .map_err(|e| ck_err(format!("hava.topology_hash is not hex: {e}")))?;
        let provenance: serde_json::Value = serde_json::from_str(get("hava.provenance")?)
            .map_err(|e| ck_err(format!("hava.provenance is not JSON: {e}")))?;
        if get("hava.feature")? != &feature_json(&config) {
            return Err(ck_err(
                "hava.feature disagrees with the [features] of hava.config".into(),
            ));
        }

        let mismatch = |message: String| ModelError::Mismatch {
            path: path.to_path_buf(),
            message,
        };
        if let Some(n) = expected.vertex_count
            && n != vertex_count
        {
            return Err(mismatch(format!(
                "trained for {vertex_count} vertices, the template has {n}"
            )));
        }
        if let Some(h) = expected.topology_hash
            && h != topology_hash
        {
            return Err(mismatch(format!(
                "trained on topology {topology_hash:016x}, the template's is {h:016x} (same vertex count, other connectivity?)"
            )));
        }
        if let Some(b) = &expected.feature_backend
            && *b != config.features.backend
        {
            return Err(mismatch(format!(
                "trained on '{}' features, the caller supplies '{b}'",
                config.features.backend
            )));
        }
        if let Some(d) = expected.feature_dim
            && d != config.features.dim
        {
            return Err(mismatch(format!(
                "trained on {}-dim features, the caller supplies {d}-dim",
                config.features.dim
            )));
        }

        let mut tensors = HashMap::new();
        for (name, view) in st.tensors() {
            if !matches!(
                view.dtype(),
                safetensors::Dtype::F32 | safetensors::Dtype::F16 | safetensors::Dtype::BF16
            ) {
                return Err(ck_err(format!(
                    "tensor '{name}' is {:?}, expected F32, F16 or BF16",
                    view.dtype()
                )));
            }
            let t = candle_core::safetensors::Load::load(&view, device)
                .and_then(|t| t.to_dtype(DType::F32))
                .map_err(|e| ck_err(format!("tensor '{name}': {e}")))?;
            let finite = t
                .flatten_all()?
                .to_vec1::<f32>()?
                .iter()
                .all(|v| v.is_finite());
            if !finite {
                return Err(ck_err(format!(
                    "tensor '{name}' holds NaN or infinite values"
                )));
            }
            tensors.insert(name, t);
        }
        Ok(Self {
            path: path.to_path_buf(),
            meta: CheckpointMeta {
                config,
                vertex_count,
                topology_hash,
                provenance,
            },
            tensors,
        })
    }

    /// Whether the pose module's weights are present.
    pub fn has_psm(&self) -> bool {
        self.tensors.keys().any(|k| k.starts_with("psm."))
    }

    /// A VarBuilder over the weights (read-only).
    pub fn var_builder(&self) -> VarBuilder<'static> {
        let device = self
            .tensors
            .values()
            .next()
            .map(|t| t.device().clone())
            .unwrap_or(Device::Cpu);
        VarBuilder::from_tensors(self.tensors.clone(), DType::F32, &device)
    }

    /// Stage 1 with these weights for the mesh given as CSR (see [`Stage1::new`]).
    pub fn stage1(&self, offsets: &[u32], indices: &[u32]) -> Result<Stage1> {
        let n = offsets.len().saturating_sub(1);
        if n != self.meta.vertex_count {
            return Err(ModelError::Mismatch {
                path: self.path.clone(),
                message: format!(
                    "trained for {} vertices, the neighbour graph has {n}",
                    self.meta.vertex_count
                ),
            });
        }
        Stage1::new(&self.meta.config, offsets, indices, self.var_builder())
            .map_err(|e| self.wrap(e))
    }

    /// The pose module with these weights.
    pub fn psm(&self) -> Result<Psm> {
        Psm::new(&self.meta.config, self.var_builder().pp("psm")).map_err(|e| self.wrap(e))
    }

    /// Missing or misshapen weights surface as candle errors; name the file.
    fn wrap(&self, e: ModelError) -> ModelError {
        match e {
            ModelError::Candle(e) => {
                // candle appends a backtrace when RUST_BACKTRACE is set; keep the one-line cause.
                let text = e.to_string();
                let message = text.lines().next().unwrap_or_default().to_string();
                ModelError::Checkpoint {
                    path: self.path.clone(),
                    message,
                }
            }
            other => other,
        }
    }
}
