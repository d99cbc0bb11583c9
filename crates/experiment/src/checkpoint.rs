//! The checkpoints an experiment evaluates, assembled from its trainings.

use std::collections::BTreeMap;
use std::path::Path;

use hava_model::{Checkpoint, CheckpointMeta, Device, Expected};

use crate::error::{ExperimentError, Result};

/// Writes the checkpoint evaluated for a variant: its stage-1 weights and, with
/// `pose`, the PsM weights of that stage-2 checkpoint (the full model, one file).
/// `mesh_fps` is recorded in the provenance, where `hava animate` looks for the rate.
pub fn assemble_checkpoint(
    stage1: &Path,
    pose: Option<&Path>,
    mesh_fps: f64,
    out: &Path,
) -> Result<()> {
    let device = Device::Cpu;
    let s1 = Checkpoint::load(stage1, &Expected::default(), &device)?;
    let mut tensors: BTreeMap<_, _> = s1
        .tensors
        .into_iter()
        .filter(|(k, _)| !k.starts_with("psm."))
        .collect();
    let mut meta: CheckpointMeta = s1.meta;
    if let Some(pose) = pose {
        let s2 = Checkpoint::load(pose, &Expected::default(), &device)?;
        let psm: Vec<_> = s2
            .tensors
            .into_iter()
            .filter(|(k, _)| k.starts_with("psm."))
            .collect();
        if psm.is_empty() {
            return Err(ExperimentError::Options(format!(
                "{}: the stage-2 checkpoint holds no PsM weights",
                pose.display()
            )));
        }
        tensors.extend(psm);
        meta.config.psm = s2.meta.config.psm.clone();
        meta.config.train.stage2 = s2.meta.config.train.stage2.clone();
        meta.provenance = serde_json::json!({
            "assembled_by": "hava experiment synth",
            "stage1": meta.provenance,
            "stage2": s2.meta.provenance,
        });
    }
    if let Some(p) = meta.provenance.as_object_mut() {
        p.insert("mesh_fps".into(), serde_json::json!(mesh_fps));
    }
    hava_model::checkpoint::save(out, &meta, &tensors)?;
    Ok(())
}
