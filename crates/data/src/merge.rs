//! `hava data merge`: several FaceFormer-layout datasets as one, so corpora made apart (a
//! synthetic corpus and more voices for it, a corpus and a dataset from video) train and
//! evaluate together without being regenerated.
//!
//! Every file under the inputs' folders (`wav/`, `vertices_npy/`, `poses_npy/`,
//! `arkit_npy/`, `features/<backend>/`, ...) is hard-linked into the output (copied where
//! the inputs sit on another file system); `templates.pkl` is the union of the inputs'
//! templates; `dataset.json` states the common frame rate and where each part came from.
//! Subjects must be disjoint, the frame rates equal, and a file that two inputs both hold
//! (`features/<backend>/features.json`) the same in both. The output is built in a temporary
//! sibling folder and renamed into place, so a failed merge leaves nothing behind.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::dataset::Dataset;
use crate::error::{DataError, Result};
use crate::faceformer::{MANIFEST_FILES, TEMPLATES_FILE};
use crate::layout::{Layout, detect_layout};

/// What [`merge`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct MergeSummary {
    pub subjects: usize,
    pub sequences: usize,
    /// Files linked or copied (templates and manifest not counted).
    pub files: usize,
    pub fps: f64,
}

/// Merges the FaceFormer-layout datasets `inputs` into the new folder `out` (which must not
/// exist, or be empty).
pub fn merge(inputs: &[PathBuf], out: &Path) -> Result<MergeSummary> {
    if inputs.len() < 2 {
        return Err(DataError::InvalidOption(
            "merge needs at least two datasets".into(),
        ));
    }
    if out.exists() && !is_empty_dir(out)? {
        return Err(DataError::format(
            out,
            "already exists and is not empty; merge writes a new folder",
        ));
    }
    let mut templates: BTreeMap<String, (Vec<[f32; 3]>, &Path)> = BTreeMap::new();
    let mut fps: Option<(f64, &Path)> = None;
    let mut sequences = 0;
    for input in inputs {
        let layout = detect_layout(input)?;
        if layout != Layout::FaceFormer {
            return Err(DataError::format(
                input,
                format!("is a {layout} dataset; merge joins FaceFormer-layout folders"),
            ));
        }
        let data = Dataset::open(input)?;
        match fps {
            Some((rate, first)) if rate != data.fps() => {
                return Err(DataError::format(
                    input,
                    format!(
                        "is at {} fps but {} is at {rate} fps",
                        data.fps(),
                        first.display()
                    ),
                ));
            }
            Some(_) => {}
            None => fps = Some((data.fps(), input)),
        }
        for (subject, template) in data.templates() {
            if let Some((_, first)) = templates.get(subject) {
                return Err(DataError::format(
                    input,
                    format!("subject {subject} is also in {}", first.display()),
                ));
            }
            templates.insert(subject.clone(), (template.clone(), input));
        }
        sequences += data.len();
    }
    let fps = fps.map(|f| f.0).expect("two inputs were opened");

    let staging = staging_dir(out)?;
    let result = (|| {
        let mut files = 0;
        for input in inputs {
            files += link_tree(input, input, &staging)?;
        }
        write_templates(&staging.join(TEMPLATES_FILE), &templates)?;
        let manifest = serde_json::json!({
            "format": "hava data merge (FaceFormer layout)",
            "fps": fps,
            "merged_from": inputs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            "subjects": templates.iter().map(|(s, (_, from))| {
                serde_json::json!({"subject": s, "from": from.display().to_string()})
            }).collect::<Vec<_>>(),
        });
        let path = staging.join("dataset.json");
        let text = serde_json::to_string_pretty(&manifest).expect("a JSON value serialises");
        std::fs::write(&path, text + "\n").map_err(|e| DataError::io(&path, e))?;
        if out.exists() {
            std::fs::remove_dir(out).map_err(|e| DataError::io(out, e))?;
        }
        std::fs::rename(&staging, out).map_err(|e| DataError::io(out, e))?;
        Ok(files)
    })();
    match result {
        Ok(files) => Ok(MergeSummary {
            subjects: templates.len(),
            sequences,
            files,
            fps,
        }),
        Err(e) => {
            let _ = std::fs::remove_dir_all(&staging);
            Err(e)
        }
    }
}

fn is_empty_dir(path: &Path) -> Result<bool> {
    if !path.is_dir() {
        return Ok(false);
    }
    let mut entries = std::fs::read_dir(path).map_err(|e| DataError::io(path, e))?;
    Ok(entries.next().is_none())
}

/// A fresh folder beside `out` (same file system, so the final rename is atomic).
fn staging_dir(out: &Path) -> Result<PathBuf> {
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).map_err(|e| DataError::io(&parent, e))?;
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "merged".into());
    let staging = parent.join(format!(".{name}.merging-{}", std::process::id()));
    if staging.exists() {
        std::fs::remove_dir_all(&staging).map_err(|e| DataError::io(&staging, e))?;
    }
    std::fs::create_dir(&staging).map_err(|e| DataError::io(&staging, e))?;
    Ok(staging)
}

/// Links every file under `dir` (a folder of the dataset `root`) to the same relative path
/// under `dest`, except the root's templates and manifests; returns the count.
fn link_tree(root: &Path, dir: &Path, dest: &Path) -> Result<usize> {
    let mut count = 0;
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| DataError::io(dir, e))?
        .map(|e| e.map(|e| e.path()).map_err(|e| DataError::io(dir, e)))
        .collect::<Result<_>>()?;
    entries.sort();
    for path in entries {
        let relative = path.strip_prefix(root).expect("under the root");
        if dir == root {
            let name = relative.to_string_lossy();
            if name == TEMPLATES_FILE || MANIFEST_FILES.contains(&name.as_ref()) {
                continue;
            }
        }
        let target = dest.join(relative);
        if path.is_dir() {
            std::fs::create_dir_all(&target).map_err(|e| DataError::io(&target, e))?;
            count += link_tree(root, &path, dest)?;
        } else if target.exists() {
            // A file both datasets hold (`features/<backend>/features.json`): fine when it
            // says the same, a conflict otherwise.
            let same = std::fs::read(&path).map_err(|e| DataError::io(&path, e))?
                == std::fs::read(&target).map_err(|e| DataError::io(&target, e))?;
            if !same {
                return Err(DataError::format(
                    &path,
                    format!(
                        "another dataset has a different {} (features or files made differently)",
                        relative.display()
                    ),
                ));
            }
        } else {
            if std::fs::hard_link(&path, &target).is_err() {
                std::fs::copy(&path, &target).map_err(|e| DataError::io(&path, e))?;
            }
            count += 1;
        }
    }
    Ok(count)
}

fn write_templates(
    path: &Path,
    templates: &BTreeMap<String, (Vec<[f32; 3]>, &Path)>,
) -> Result<()> {
    let dict = hava_io::pickle_writer::points_dict(
        templates
            .iter()
            .map(|(subject, (points, _))| (subject.clone(), points)),
    )?;
    hava_io::pickle_writer::write(path, &dict)?;
    Ok(())
}
