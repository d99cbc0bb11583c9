//! The template mesh, its rig, the default asset paths, and the head-pose rig (pivot and
//! per-vertex weights) built from them.
//!
//! Default files are found at run time, not embedded: the default face needs its rig next
//! to it, and the default checkpoint is tens of megabytes. [`asset_path`] looks, in order,
//! in `$HAVA_ASSETS`, in `assets/` next to the executable and one and two folders up
//! (`target/release/hava` in a checkout, `bin/hava` beside `share/hava/assets`), and in the
//! source tree this crate was built from.

use std::path::{Path, PathBuf};

use hava_mesh::Mesh;
use hava_mesh::regions::Regions;
use hava_pose::{HeightFalloff, PoseRig, default_pivot};
use hava_rig::Rig;

use crate::error::{AnimateError, Result};
use crate::options::PoseWeights;

/// The default template, relative to the assets folder.
pub const DEFAULT_TEMPLATE: &str = "face/canonical_face.obj";
/// The default checkpoint (stage 1 and PsM), relative to the assets folder.
pub const DEFAULT_MODEL: &str = "models/default.safetensors";

/// The ICT blendshape head (ARKit basis and landmark correspondence), relative to the assets.
pub const DEFAULT_HEAD: &str = "ict/ict_head.npz";

/// Candidate assets folders, in search order.
pub fn asset_dirs() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Some(dir) = std::env::var_os("HAVA_ASSETS") {
        dirs.push(PathBuf::from(dir));
    }
    if let Ok(exe) = std::env::current_exe()
        && let Some(bin) = exe.parent()
    {
        dirs.push(bin.join("assets"));
        if let Some(up) = bin.parent() {
            dirs.push(up.join("assets"));
            dirs.push(up.join("share/hava/assets"));
            if let Some(up2) = up.parent() {
                dirs.push(up2.join("assets"));
            }
        }
    }
    dirs.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets"));
    dirs
}

/// The first existing `dir/relative` over [`asset_dirs`]; `Err` lists where it looked.
pub fn asset_path(relative: &str) -> std::result::Result<PathBuf, String> {
    let dirs = asset_dirs();
    dirs.iter()
        .map(|d| d.join(relative))
        .find(|p| p.is_file())
        .ok_or_else(|| {
            dirs.iter()
                .map(|d| d.join(relative).display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        })
}

/// The default face's path.
pub fn default_template_path() -> Result<PathBuf> {
    asset_path(DEFAULT_TEMPLATE).map_err(|tried| AnimateError::NoTemplate { tried })
}

/// The ICT head asset's path.
pub fn default_head_path() -> Result<PathBuf> {
    asset_path(DEFAULT_HEAD).map_err(|tried| AnimateError::NoHead { tried })
}

/// The default checkpoint's path, or the error telling how to get one.
pub fn default_model_path() -> Result<PathBuf> {
    asset_path(DEFAULT_MODEL).map_err(|_| AnimateError::NoModel {
        path: PathBuf::from("assets").join(DEFAULT_MODEL),
    })
}

/// The rig for `template`: `explicit`, else `rig.toml` / `<stem>.rig.toml` beside it whose
/// vertex count (when it states one) matches.
pub fn find_rig(
    template: &Path,
    vertex_count: usize,
    explicit: Option<&Path>,
) -> Result<Option<Rig>> {
    if let Some(path) = explicit {
        return Ok(Some(Rig::load(path)?));
    }
    let dir = template.parent().unwrap_or(Path::new("."));
    let stem = template
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    for candidate in [dir.join(format!("{stem}.rig.toml")), dir.join("rig.toml")] {
        if candidate.is_file() {
            let rig = Rig::load(&candidate)?;
            if rig.spec.vertices.is_none_or(|n| n == vertex_count) {
                return Ok(Some(rig));
            }
        }
    }
    Ok(None)
}

/// How the head pose moves the template, and where that came from.
#[derive(Debug, Clone)]
pub struct HeadRig {
    pub pivot: [f32; 3],
    /// `None`: every vertex follows the head rigidly.
    pub weights: Option<Vec<f32>>,
    /// Where the pivot and weights came from, for the report.
    pub description: String,
}

impl HeadRig {
    pub fn pose_rig(&self) -> Result<PoseRig> {
        Ok(PoseRig::new(self.pivot, self.weights.as_deref())?)
    }
}

/// Pivot from the rig's `[pose] pivot` point (else hava-pose's default pivot), weights per
/// [`PoseWeights`].
pub fn head_rig(template: &Mesh, rig: Option<&Rig>, weights: &PoseWeights) -> Result<HeadRig> {
    let n = template.num_vertices();
    let (pivot, pivot_from, resolved, regions) = match rig {
        Some(rig) => {
            let regions = rig.load_regions(None, n)?;
            let resolved = rig.resolve(&template.vertices, &regions)?;
            match rig.spec.pose.as_ref().and_then(|p| p.pivot.as_ref()) {
                Some(name) => (
                    resolved.point(name).map(|c| c as f32),
                    format!("rig {} point {name:?}", rig.path.display()),
                    Some(resolved),
                    regions,
                ),
                None => (
                    default_pivot(&template.vertices)?,
                    "default pivot (below the centroid)".to_string(),
                    Some(resolved),
                    regions,
                ),
            }
        }
        None => (
            default_pivot(&template.vertices)?,
            "default pivot (below the centroid)".to_string(),
            None,
            Regions::new(n),
        ),
    };
    let falloff = || -> Result<Vec<f32>> {
        Ok(HeightFalloff::for_mesh(&template.vertices, pivot)?.weights(&template.vertices)?)
    };
    let (weights, weights_from) = match weights {
        PoseWeights::Rigid => (None, "rigid (all 1)".to_string()),
        PoseWeights::File(path) => (
            Some(read_pose_weights(path, n)?),
            format!("weights from {}", path.display()),
        ),
        PoseWeights::Auto => match (&resolved, rig) {
            (Some(resolved), Some(rig)) if resolved.groups.contains_key("pose") => (
                Some(resolved.group("pose").dense(n)),
                format!("rig {} group \"pose\"", rig.path.display()),
            ),
            (Some(_), Some(_)) if regions.get("neck").is_none() => (
                None,
                "rigid (all 1: the rig's template has no neck region)".to_string(),
            ),
            _ => (
                Some(falloff()?),
                "height falloff (1 above the pivot, 0.2 at the lowest vertex)".to_string(),
            ),
        },
    };
    Ok(HeadRig {
        pivot,
        weights,
        description: format!("pivot: {pivot_from}; weights: {weights_from}"),
    })
}

/// One head-pose weight in `[0, 1]` per vertex of a mesh of `n` vertices, from a `.npy` or
/// text file.
pub fn read_pose_weights(path: &Path, n: usize) -> Result<Vec<f32>> {
    let w = hava_mesh::regions::read_weights(path)?;
    if w.len() != n {
        return Err(AnimateError::PoseFile {
            path: path.to_path_buf(),
            message: format!("{} pose weights for a mesh of {n} vertices", w.len()),
        });
    }
    if let Some(i) = w.iter().position(|x| !(0.0..=1.0).contains(x)) {
        return Err(AnimateError::PoseFile {
            path: path.to_path_buf(),
            message: format!("pose weight {} of vertex {i} is not in [0, 1]", w[i]),
        });
    }
    Ok(w.into_iter().map(|x| x as f32).collect())
}

/// The template's lip vertices (its rig's upper and lower lip groups; none without a
/// rig): where previews tint the lips.
pub fn lip_vertices(template: &Mesh, rig: Option<&Rig>) -> Result<Vec<usize>> {
    let Some(rig) = rig else {
        return Ok(Vec::new());
    };
    let lips = &rig.spec.lips;
    let n = template.num_vertices();
    let regions = rig.load_regions(None, n)?;
    let resolved = rig.resolve(&template.vertices, &regions)?;
    let mut out: Vec<usize> = [&lips.upper, &lips.lower]
        .into_iter()
        .filter(|name| resolved.groups.contains_key(name.as_str()))
        .flat_map(|name| resolved.group(name).vertices.iter().map(|&v| v as usize))
        .collect();
    out.sort_unstable();
    out.dedup();
    Ok(out)
}
