//! The MeshTalk / Multiface layout (6172-vertex MeshTalk topology, or any other; 30 fps,
//! millimetres). MeshTalk's public release does not fix a folder layout, so this reader
//! accepts the following and is lenient about names:
//!
//! ```text
//! <root>/
//!   [masks/|assets/]*mask*.txt|.npy    optional per-vertex region weights, one per vertex
//!                                      (MeshTalk's weighted_mouth_mask.txt, ...); region name
//!                                      = file stem without "weighted_" / "_mask"
//!   [template.obj|neutral.obj|face_template.obj]   optional template shared by all subjects
//!   <subject>/                         any folder with speech in it (e.g. m--2018...--GHS)
//!     <neutral>.obj                    the subject's neutral template: a .obj directly in the
//!                                      subject folder (one named *neutral* or *template*
//!                                      preferred, else the only one)
//!     [audio/|wav/]<sentence>.wav      speech, one file per sentence (also .flac/.ogg/.mp3)
//!     [tracked_mesh/|meshes/]<sentence>/  one mesh per frame, `.obj` or `.bin` (raw
//!                                      little-endian float32, N*3 values), sorted by name
//!                                      with numbers compared by value (frame_2 < frame_10)
//! ```
//!
//! A sentence is a wav and a frame folder with the same stem. The template's vertex count
//! is the count every frame must have. Frames of the wrong size, wavs without meshes (or
//! the reverse) and masks of the wrong length are reported as [`Problem`]s.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hava_mesh::Mesh;

use crate::arrays::non_finite_template;
use crate::error::{DataError, Result};
use crate::fsutil::{file_name, file_stem, has_extension, list_dir};
use crate::problem::{Problem, ProblemKind};
use crate::scan::{AudioStore, Entry, FrameStore, Scan};
use crate::sequence::{RegionMask, sequence_key};
use crate::wav;

const AUDIO_EXTENSIONS: &[&str] = &["wav", "flac", "ogg", "mp3"];
const AUDIO_SUBDIRS: &[&str] = &["audio", "wav"];
const MESH_SUBDIRS: &[&str] = &["tracked_mesh", "meshes"];
const MASK_DIRS: &[&str] = &["", "masks", "assets"];
const SHARED_TEMPLATES: &[&str] = &["template.obj", "neutral.obj", "face_template.obj"];

fn is_audio(path: &Path) -> bool {
    path.is_file() && AUDIO_EXTENSIONS.iter().any(|e| has_extension(path, e))
}

fn audio_files(subject_dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for sub in std::iter::once("").chain(AUDIO_SUBDIRS.iter().copied()) {
        files.extend(
            list_dir(&subject_dir.join(sub))?
                .into_iter()
                .filter(|p| is_audio(p)),
        );
    }
    Ok(files)
}

/// Whether some folder under `dir` holds speech files (cheap; used by layout detection).
pub(crate) fn looks_like(dir: &Path) -> Result<bool> {
    for sub in list_dir(dir)? {
        if sub.is_dir() && !audio_files(&sub)?.is_empty() {
            return Ok(true);
        }
    }
    Ok(false)
}

/// Frame folders of a subject: sub-folders (of the subject folder or its mesh folders)
/// holding `.obj` or `.bin` files, by name.
fn sequence_dirs(subject_dir: &Path) -> Result<BTreeMap<String, PathBuf>> {
    let mut dirs = BTreeMap::new();
    for sub in std::iter::once("").chain(MESH_SUBDIRS.iter().copied()) {
        for dir in list_dir(&subject_dir.join(sub))? {
            if !dir.is_dir() {
                continue;
            }
            let has_frames = list_dir(&dir)?
                .iter()
                .any(|p| p.is_file() && (has_extension(p, "obj") || has_extension(p, "bin")));
            if has_frames {
                dirs.entry(file_name(&dir)).or_insert(dir);
            }
        }
    }
    Ok(dirs)
}

/// The subject's neutral template file, or why there is none.
fn subject_template(subject_dir: &Path) -> Result<std::result::Result<PathBuf, String>> {
    let objs: Vec<PathBuf> = list_dir(subject_dir)?
        .into_iter()
        .filter(|p| p.is_file() && has_extension(p, "obj"))
        .collect();
    let named: Vec<&PathBuf> = objs
        .iter()
        .filter(|p| {
            let name = file_name(p).to_ascii_lowercase();
            name.contains("neutral") || name.contains("template")
        })
        .collect();
    Ok(match (named.as_slice(), objs.as_slice()) {
        ([one], _) => Ok((*one).clone()),
        ([], [one]) => Ok(one.clone()),
        ([], []) => Err("no template .obj".into()),
        _ => Err(format!(
            "{} .obj files and none singled out as the template (name it *neutral*.obj)",
            objs.len()
        )),
    })
}

pub(crate) fn scan(root: &Path) -> Result<Scan> {
    let mut problems = Vec::new();
    let mut templates = BTreeMap::new();
    let mut faces = None;
    let mut entries = Vec::new();
    let shared_template = SHARED_TEMPLATES
        .iter()
        .map(|n| root.join(n))
        .find(|p| p.is_file());

    for subject_dir in list_dir(root)? {
        if !subject_dir.is_dir() || MASK_DIRS.contains(&file_name(&subject_dir).as_str()) {
            continue;
        }
        let wavs = audio_files(&subject_dir)?;
        let seq_dirs = sequence_dirs(&subject_dir)?;
        if wavs.is_empty() && seq_dirs.is_empty() {
            continue;
        }
        let subject = file_name(&subject_dir);
        let template_path = match subject_template(&subject_dir)? {
            Ok(path) => Some(path),
            Err(reason) => match &shared_template {
                Some(shared) => Some(shared.clone()),
                None => {
                    problems.push(
                        Problem::new(
                            ProblemKind::MissingTemplate,
                            format!(
                                "{}: {reason}; the subject's sequences are skipped",
                                subject_dir.display()
                            ),
                        )
                        .subject(&subject)
                        .path(&subject_dir),
                    );
                    None
                }
            },
        };
        let template = template_path
            .and_then(|path| read_template(&path, &subject, &mut faces, &mut problems));
        if let Some(points) = &template {
            templates.insert(subject.clone(), points.clone());
        }
        let sequences = Sequences {
            subject: &subject,
            template: template.as_deref(),
        };
        sequences.read(wavs, seq_dirs, &mut entries, &mut problems);
    }

    let vertices = templates.values().next().map(Vec::len);
    let masks = read_masks(root, vertices, &mut problems)?;
    Ok(Scan {
        entries,
        templates,
        faces,
        masks,
        problems,
        ..Scan::default()
    })
}

/// The points of `subject`'s template at `path`, or `None` (the problem reported) when it
/// cannot be used. Positions come from the file's `v` lines, so a template without faces
/// (or with a NaN, which the mesh reader rejects) still reads; the first valid triangles
/// met become the layout's `faces`.
fn read_template(
    path: &Path,
    subject: &str,
    faces: &mut Option<Vec<[u32; 3]>>,
    problems: &mut Vec<Problem>,
) -> Option<Vec<[f32; 3]>> {
    let points = match obj_points(path) {
        Ok(points) => points,
        Err(e) => {
            problems.push(
                Problem::new(
                    ProblemKind::Unreadable,
                    format!("{e}; the subject's sequences are skipped"),
                )
                .subject(subject)
                .path(path),
            );
            return None;
        }
    };
    if faces.is_none()
        && let Ok(mesh) = Mesh::load(path)
        && !mesh.faces.is_empty()
    {
        *faces = Some(mesh.faces);
    }
    if let Some(problem) = non_finite_template(&points, path, subject) {
        problems.push(problem);
        return None;
    }
    if points.is_empty() {
        problems.push(
            Problem::new(
                ProblemKind::Unreadable,
                format!(
                    "{}: template has no vertices; the subject's sequences are skipped",
                    path.display()
                ),
            )
            .subject(subject)
            .path(path),
        );
        return None;
    }
    Some(points)
}

/// One subject's sequences: a wav and a frame folder of the same name each.
struct Sequences<'a> {
    subject: &'a str,
    /// The subject's template points; `None` when it cannot be used (every sequence is
    /// then skipped, the template's problem already reported).
    template: Option<&'a [[f32; 3]]>,
}

impl Sequences<'_> {
    /// Pairs each wav with its frame folder into an entry; the unpaired and the
    /// unreadable become problems.
    fn read(
        &self,
        wavs: Vec<PathBuf>,
        mut seq_dirs: BTreeMap<String, PathBuf>,
        entries: &mut Vec<Entry>,
        problems: &mut Vec<Problem>,
    ) {
        let subject = self.subject;
        for wav_path in wavs {
            let sentence = file_stem(&wav_path);
            let key = sequence_key(subject, &sentence);
            let Some(dir) = seq_dirs.remove(&sentence) else {
                problems.push(
                    Problem::new(
                        ProblemKind::MissingVertices,
                        format!(
                            "{} has no frame folder {sentence}/; skipped",
                            wav_path.display()
                        ),
                    )
                    .sequence(&key)
                    .subject(subject)
                    .path(&wav_path),
                );
                continue;
            };
            let Some(points) = self.template else {
                continue;
            };
            let vertices = points.len();
            let found = frame_files(&dir, vertices)
                .and_then(|files| wav::probe(&wav_path).map(|length| (files, length)));
            match found {
                Ok((files, length)) => entries.push(Entry {
                    subject: subject.to_owned(),
                    sentence,
                    source_frames: files.len(),
                    vertices,
                    audio_frames: length.frames,
                    audio_sample_rate: length.sample_rate,
                    frames: FrameStore::FrameFiles(files),
                    audio: AudioStore::File(wav_path),
                    pose: None,
                }),
                Err(e) => problems.push(
                    Problem::new(ProblemKind::Unreadable, format!("{e}; skipped"))
                        .sequence(&key)
                        .subject(subject),
                ),
            }
        }
        for (sentence, dir) in seq_dirs {
            problems.push(
                Problem::new(
                    ProblemKind::MissingAudio,
                    format!(
                        "{} has no audio file {sentence}.wav; skipped",
                        dir.display()
                    ),
                )
                .sequence(sequence_key(subject, &sentence))
                .subject(subject)
                .path(&dir),
            );
        }
    }
}

/// A sequence's frame files in order; `.bin` sizes are checked against `vertices`.
fn frame_files(dir: &Path, vertices: usize) -> Result<Vec<PathBuf>> {
    let files = list_dir(dir)?;
    let bins: Vec<PathBuf> = files
        .iter()
        .filter(|p| p.is_file() && has_extension(p, "bin"))
        .cloned()
        .collect();
    let objs: Vec<PathBuf> = files
        .into_iter()
        .filter(|p| p.is_file() && has_extension(p, "obj"))
        .collect();
    if !bins.is_empty() && !objs.is_empty() {
        return Err(DataError::format(
            dir,
            format!(
                "mixes {} .bin and {} .obj frame files; keep one kind",
                bins.len(),
                objs.len()
            ),
        ));
    }
    let expected = (vertices * 3 * 4) as u64;
    for bin in &bins {
        let len = std::fs::metadata(bin)
            .map_err(|e| DataError::io(bin, e))?
            .len();
        if len != expected {
            return Err(DataError::format(
                bin,
                format!("{len} bytes, a frame of {vertices} vertices is {expected} (N*3 float32)"),
            ));
        }
    }
    Ok(if bins.is_empty() { objs } else { bins })
}

/// Reads one frame file (`.bin` or `.obj`) of `vertices` vertices into `out`.
pub(crate) fn read_frame_file(path: &Path, vertices: usize, out: &mut [f32]) -> Result<()> {
    if has_extension(path, "bin") {
        let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
        if bytes.len() != vertices * 12 {
            return Err(DataError::format(
                path,
                format!(
                    "{} bytes, a frame of {vertices} vertices is {} (N*3 float32)",
                    bytes.len(),
                    vertices * 12
                ),
            ));
        }
        for (dst, src) in out.iter_mut().zip(bytes.chunks_exact(4)) {
            *dst = f32::from_le_bytes(src.try_into().expect("4 bytes"));
        }
        return Ok(());
    }
    read_obj_vertices(path, vertices, out)
}

/// The `v` lines of an OBJ frame, in file order, into `out`.
fn read_obj_vertices(path: &Path, vertices: usize, out: &mut [f32]) -> Result<()> {
    let points = obj_points(path)?;
    if points.len() != vertices {
        return Err(DataError::format(
            path,
            format!("{} vertices, the template has {vertices}", points.len()),
        ));
    }
    for (dst, p) in out.chunks_exact_mut(3).zip(&points) {
        dst.copy_from_slice(p);
    }
    Ok(())
}

/// Vertex positions of an OBJ file (its `v` lines in order; extra components such as `w`
/// or colours ignored). Frames need positions only, and tracked-mesh OBJs may or may not
/// repeat the faces, so every other statement is skipped.
fn obj_points(path: &Path) -> Result<Vec<[f32; 3]>> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    let mut points = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let mut tokens = line.split_whitespace();
        if tokens.next() != Some("v") {
            continue;
        }
        let bad = |message: String| DataError::Format {
            path: path.to_path_buf(),
            message: format!("line {}: {message}", line_no + 1),
        };
        let mut p = [0.0f32; 3];
        for c in &mut p {
            let token = tokens
                .next()
                .ok_or_else(|| bad("a vertex needs three coordinates".into()))?;
            *c = token
                .parse()
                .map_err(|_| bad(format!("{token:?} is not a number")))?;
        }
        points.push(p);
    }
    Ok(points)
}

/// Region masks (`*mask*.txt` / `*mask*.npy`) in the root, `masks/` or `assets/`.
fn read_masks(
    root: &Path,
    vertices: Option<usize>,
    problems: &mut Vec<Problem>,
) -> Result<Vec<RegionMask>> {
    let mut masks = Vec::new();
    for sub in MASK_DIRS {
        for path in list_dir(&root.join(sub))? {
            let name = file_name(&path).to_ascii_lowercase();
            if !path.is_file()
                || !name.contains("mask")
                || !(has_extension(&path, "txt") || has_extension(&path, "npy"))
            {
                continue;
            }
            let weights = match hava_mesh::regions::read_weights(&path) {
                Ok(w) => w.into_iter().map(|w| w as f32).collect::<Vec<f32>>(),
                Err(e) => {
                    problems.push(
                        Problem::new(ProblemKind::Unreadable, format!("{e}; mask ignored"))
                            .path(&path),
                    );
                    continue;
                }
            };
            if let Some(n) = vertices
                && weights.len() != n
            {
                problems.push(
                    Problem::new(
                        ProblemKind::VertexCountMismatch,
                        format!(
                            "{}: {} weights, the template has {n} vertices; mask ignored",
                            path.display(),
                            weights.len()
                        ),
                    )
                    .path(&path),
                );
                continue;
            }
            if let Some(i) = weights.iter().position(|w| !w.is_finite()) {
                problems.push(
                    Problem::new(
                        ProblemKind::NonFinite,
                        format!("{}: weight {i} is not finite; mask ignored", path.display()),
                    )
                    .path(&path),
                );
                continue;
            }
            masks.push(RegionMask {
                name: region_name(&file_stem(&path)),
                path,
                weights,
            });
        }
    }
    Ok(masks)
}

fn region_name(stem: &str) -> String {
    let lower = stem.to_ascii_lowercase();
    let name = lower.strip_prefix("weighted_").unwrap_or(&lower);
    let name = name.strip_suffix("_mask").unwrap_or(name);
    let name = name.strip_prefix("mask_").unwrap_or(name);
    name.to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn region_names_drop_meshtalk_affixes() {
        assert_eq!(region_name("weighted_mouth_mask"), "mouth");
        assert_eq!(region_name("forehead_mask"), "forehead");
        assert_eq!(region_name("Mask_Eye"), "eye");
    }
}
