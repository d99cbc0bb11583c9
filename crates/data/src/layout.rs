//! The folder layouts a dataset may use and their detection.

use std::fmt;
use std::path::Path;

use serde::Serialize;

use crate::error::{DataError, Result};
use crate::{faceformer, meshtalk, vocaset};

/// A dataset's folder layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Layout {
    /// VOCA's `training_data`.
    #[serde(rename = "vocaset")]
    Vocaset,
    /// FaceFormer / CodeTalker's `wav/`, `vertices_npy/`, `templates.pkl`.
    #[serde(rename = "faceformer")]
    FaceFormer,
    /// Subject folders with wavs and per-frame meshes (MeshTalk / Multiface).
    #[serde(rename = "meshtalk")]
    MeshTalk,
}

impl Layout {
    /// Short name (`vocaset`, `faceformer`, `meshtalk`), as in JSON reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Vocaset => "vocaset",
            Self::FaceFormer => "faceformer",
            Self::MeshTalk => "meshtalk",
        }
    }

    /// Millimetres per stored unit when the dataset does not say otherwise.
    pub fn default_mm_per_unit(self) -> f64 {
        match self {
            Self::Vocaset | Self::FaceFormer => 1000.0,
            Self::MeshTalk => 1.0,
        }
    }
}

impl fmt::Display for Layout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Vocaset => "VOCASET (VOCA's training_data)",
            Self::FaceFormer => "FaceFormer/CodeTalker",
            Self::MeshTalk => "MeshTalk (subject folders, per-frame meshes)",
        })
    }
}

/// Which layout `dir` holds, from the files present (nothing is parsed).
pub fn detect_layout(dir: impl AsRef<Path>) -> Result<Layout> {
    let dir = dir.as_ref();
    if !dir.is_dir() {
        return Err(DataError::UnknownLayout {
            path: dir.to_path_buf(),
            reason: if dir.exists() {
                "not a folder".into()
            } else {
                "no such folder".into()
            },
        });
    }
    if vocaset::find_root(dir).is_some() {
        return Ok(Layout::Vocaset);
    }
    if dir.join(faceformer::VERTICES_DIR).is_dir() || dir.join(faceformer::WAV_DIR).is_dir() {
        return Ok(Layout::FaceFormer);
    }
    if meshtalk::looks_like(dir)? {
        return Ok(Layout::MeshTalk);
    }
    Err(DataError::UnknownLayout {
        path: dir.to_path_buf(),
        reason: "expected VOCASET's data_verts.npy + subj_seq_to_idx.pkl, FaceFormer's \
                 vertices_npy/ and wav/, or MeshTalk subject folders with wavs and mesh folders"
            .into(),
    })
}
