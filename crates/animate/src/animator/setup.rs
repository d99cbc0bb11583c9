//! Building an [`Animator`](super::Animator)'s parts from the options: the template, the
//! character, the checkpoint, PsM, stage 1 and its speech features.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use hava_arkit::ArkitSolver;
use hava_engine::{PsmEngine, Stage1Engine, Workspace};
use hava_features::SpeechFeatures;
use hava_mesh::{BlendshapeHead, Csr, Mesh};
use hava_model::{Checkpoint, Device, Expected, ModelConfig, ModelError, Stage1, Tensor};

use crate::error::{AnimateError, Result};
use crate::head::{IctHead, solver_for, template_fits};
use crate::options::{AnimateOptions, Format, HeadChoice, Stage1Path};
use crate::template::{default_head_path, default_model_path, default_template_path};

/// Stage 1 in one of its two implementations.
pub(super) enum Stage1Runner {
    Engine(Box<Stage1Engine>),
    Reference(Box<Stage1>, Tensor),
}

impl Stage1Runner {
    pub(super) fn forward(
        &self,
        workspace: &mut Workspace,
        windows: &[f32],
        template: &[f32],
        out: &mut [f32],
    ) -> Result<()> {
        match self {
            Stage1Runner::Engine(engine) => {
                engine.forward_into(workspace, windows, Some(template), out)?;
            }
            Stage1Runner::Reference(model, template) => {
                let cfg = model.config();
                let (w, d) = (cfg.features.window, cfg.features.dim);
                let frames = windows.len() / (w * d);
                let x = Tensor::from_slice(windows, (frames, w, d), &Device::Cpu)
                    .map_err(ModelError::from)?;
                let y = model.forward(&x, template)?;
                let values = y
                    .flatten_all()
                    .and_then(|t| t.to_vec1::<f32>())
                    .map_err(ModelError::from)?;
                out.copy_from_slice(&values);
            }
        }
        Ok(())
    }

    /// Bytes of scratch this runner keeps between chunks (only the engine has any).
    pub(super) fn buffer_bytes(&self, workspace: &Workspace) -> usize {
        match self {
            Stage1Runner::Engine(_) => workspace.allocated_bytes(),
            Stage1Runner::Reference(..) => 0,
        }
    }
}

/// The ARKit basis and the character the outputs show.
pub(super) struct Character {
    /// The ICT head, loaded when it is shown or the ARKit output was asked for.
    pub(super) arkit_head: Option<BlendshapeHead>,
    pub(super) solver: Option<ArkitSolver>,
    /// The ICT head's drawn mesh, when the ICT head is the character.
    pub(super) ict_mesh: Option<Mesh>,
}

impl Character {
    pub(super) fn ict(&self) -> Option<IctHead<'_>> {
        match (&self.arkit_head, &self.ict_mesh) {
            (Some(head), Some(mesh)) => Some(IctHead { head, mesh }),
            _ => None,
        }
    }
}

/// The template (default: the project's face), which must have faces.
pub(super) fn load_template(options: &AnimateOptions) -> Result<(PathBuf, Mesh)> {
    let path = match &options.template {
        Some(p) => p.clone(),
        None => default_template_path()?,
    };
    let template = Mesh::load(&path)?;
    if template.faces.is_empty() {
        return Err(AnimateError::Template {
            path,
            message: "has no faces: the graph network needs the mesh's edges".into(),
        });
    }
    Ok((path, template))
}

/// The ICT head (the default character, and the ARKit basis) works from the default face's
/// motion: other meshes skip ARKit under `all` (removed from `formats`, with a warning) and
/// fail when it or `--head ict` was asked for by name, before any work is done.
pub(super) fn load_character(
    options: &AnimateOptions,
    template: &Mesh,
    formats: &mut BTreeSet<Format>,
    warnings: &mut Vec<String>,
) -> Result<Character> {
    let show_ict = match options.head {
        HeadChoice::Auto => options.template.is_none(),
        HeadChoice::Ict => true,
        HeadChoice::Canonical => false,
    };
    let arkit_head = if show_ict || formats.contains(&Format::Arkit) {
        let head = BlendshapeHead::load(&default_head_path()?)?;
        match template_fits(&head, template) {
            Ok(()) => Some(head),
            Err(why) if !show_ict && options.skip_unavailable => {
                formats.remove(&Format::Arkit);
                warnings.push(format!("{why}: arkit skipped"));
                None
            }
            Err(why) => return Err(AnimateError::Option(why)),
        }
    } else {
        None
    };
    let solver = arkit_head
        .as_ref()
        .map(|head| solver_for(head, template))
        .transpose()?;
    let ict_mesh = arkit_head
        .as_ref()
        .filter(|_| show_ict)
        .map(BlendshapeHead::drawn_mesh);
    Ok(Character {
        arkit_head,
        solver,
        ict_mesh,
    })
}

/// The checkpoint (default: the shipped one), which must match the template's vertex count
/// and topology.
pub(super) fn load_checkpoint(
    options: &AnimateOptions,
    template_path: &Path,
    template: &Mesh,
) -> Result<(PathBuf, Checkpoint)> {
    let model_path = match &options.model {
        Some(p) => p.clone(),
        None => default_model_path()?,
    };
    if !model_path.is_file() {
        return Err(AnimateError::io(
            &model_path,
            "cannot read checkpoint",
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
        ));
    }
    let expected = Expected {
        vertex_count: Some(template.num_vertices()),
        topology_hash: Some(template.topology_hash()),
        ..Expected::default()
    };
    let checkpoint =
        Checkpoint::load(&model_path, &expected, &Device::Cpu).map_err(|e| match e {
            ModelError::Mismatch { path, message } => AnimateError::WrongTopology {
                template: template_path.to_path_buf(),
                checkpoint: path,
                message,
            },
            other => other.into(),
        })?;
    Ok((model_path, checkpoint))
}

/// PsM from `--pose-model`, else from the stage-1 checkpoint, as hava-engine's pose module
/// (tested against hava-model's candle `Psm`).
pub(super) fn load_psm(
    options: &AnimateOptions,
    checkpoint: &Checkpoint,
    model_path: &Path,
) -> Result<(PsmEngine, PathBuf)> {
    let loaded;
    let (pose_checkpoint, path) = match &options.pose_model {
        Some(p) => {
            loaded = Checkpoint::load(p, &Expected::default(), &Device::Cpu)?;
            (&loaded, p.clone())
        }
        None => (checkpoint, model_path.to_path_buf()),
    };
    if !pose_checkpoint.has_psm() {
        return Err(AnimateError::NoPoseModel { path });
    }
    let engine =
        PsmEngine::from_checkpoint(pose_checkpoint).map_err(|e| ModelError::Checkpoint {
            path: path.clone(),
            message: e.to_string(),
        })?;
    Ok((engine, path))
}

pub(super) fn build_stage1(
    options: &AnimateOptions,
    checkpoint: &Checkpoint,
    model_path: &Path,
    csr: &Csr,
    template_flat: &[f32],
) -> Result<Stage1Runner> {
    Ok(match options.stage1 {
        Stage1Path::Engine => {
            let engine = Stage1Engine::from_checkpoint(checkpoint, &csr.offsets, &csr.indices)
                .map_err(|e| ModelError::Checkpoint {
                    path: model_path.to_path_buf(),
                    message: e.to_string(),
                })?;
            Stage1Runner::Engine(Box::new(engine))
        }
        Stage1Path::Reference => {
            let model = checkpoint.stage1(&csr.offsets, &csr.indices)?;
            let t = Tensor::from_slice(template_flat, (template_flat.len() / 3, 3), &Device::Cpu)
                .map_err(ModelError::from)?;
            Stage1Runner::Reference(Box::new(model), t)
        }
    })
}

/// Stage 1's speech features, their model loaded. The engine path also encodes speech with
/// the engine (Whisper's fast encoder); the reference path keeps every stage on candle, so
/// the two can be compared end to end.
pub(super) fn open_features(
    options: &AnimateOptions,
    config: &ModelConfig,
) -> Result<Box<dyn SpeechFeatures>> {
    let cache_dir = options.cache_dir.as_deref();
    let mut features = config.features.clone();
    if let Some(window) = options.feature_window {
        if features.backend != "whisper-base" {
            return Err(AnimateError::Option(format!(
                "--feature-window sets Whisper's encoder windows; this model reads {} features",
                features.backend
            )));
        }
        // Overlapping by half: each row is cross-faded between two windows, away from both
        // windows' edges.
        features
            .settings
            .insert("window_frames".into(), toml::Value::Integer(window as i64));
        features.settings.insert(
            "overlap_frames".into(),
            toml::Value::Integer((window / 2) as i64),
        );
    }
    match options.stage1 {
        Stage1Path::Engine => hava_engine::whisper::open_from_config(&features, cache_dir),
        Stage1Path::Reference => hava_features::open_from_config(&features, cache_dir),
    }
    .and_then(|opened| opened.prepare().map(|()| opened))
    .map_err(|e| AnimateError::Features {
        audio: options.speech.clone(),
        backend: config.features.backend.clone(),
        message: e.to_string(),
    })
}

/// The checkpoint's training frame rate: provenance `mesh_fps` (top level or under
/// `extra`), else VOCASET's 60.
pub(super) fn provenance_fps(ck: &Checkpoint) -> Option<f64> {
    let p = &ck.meta.provenance;
    ["/mesh_fps", "/extra/mesh_fps", "/fps", "/extra/fps"]
        .iter()
        .find_map(|ptr| p.pointer(ptr).and_then(serde_json::Value::as_f64))
        .filter(|f| f.is_finite() && *f > 0.0 && *f <= 240.0)
}
