//! VOCASET as VOCA ships it (`training_data/`):
//!
//! ```text
//! data_verts.npy        R x N x 3 float (VOCASET: 123341 x 5023 x 3, metres), memory-mapped
//! raw_audio_fixed.pkl   {subject: {"sentenceNN": {"audio": int16 1-D, "sample_rate": 22000}}}
//! templates.pkl         {subject: (N, 3) float array}
//! subj_seq_to_idx.pkl   {subject: {"sentenceNN": {frame: row of data_verts}}}
//! ```
//!
//! The pickles are Python 2 protocol-2 pickles (read as latin1). Frames are ordered by
//! their frame number. A sequence in the index without audio (or the reverse), without a
//! template, with a row past the end of `data_verts.npy`, or whose subject's template has
//! the wrong vertex count or non-finite values is skipped with a [`Problem`].

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use hava_io::{NpyArray, NpyMmap, PyValue};

use crate::arrays::{non_finite_template, template_points};
use crate::error::{DataError, Result};
use crate::problem::{Problem, ProblemKind};
use crate::scan::{AudioStore, Entry, FrameStore, Scan};
use crate::sequence::sequence_key;

pub const VERTS_FILE: &str = "data_verts.npy";
pub const AUDIO_FILE: &str = "raw_audio_fixed.pkl";
pub const TEMPLATES_FILE: &str = "templates.pkl";
pub const INDEX_FILE: &str = "subj_seq_to_idx.pkl";

/// The folder holding VOCA's files: `dir` itself or `dir/training_data`.
pub fn find_root(dir: &Path) -> Option<PathBuf> {
    [dir.to_path_buf(), dir.join("training_data")]
        .into_iter()
        .find(|d| d.join(VERTS_FILE).is_file() && d.join(INDEX_FILE).is_file())
}

pub(crate) fn scan(root: &Path) -> Result<Scan> {
    let verts_path = root.join(VERTS_FILE);
    let verts = NpyMmap::open(&verts_path)?;
    let vertices = vertex_count(&verts, &verts_path)?;
    let mut problems = Vec::new();
    let templates_path = root.join(TEMPLATES_FILE);
    let (templates, bad_subjects) = read_templates(&templates_path, vertices, &mut problems)?;

    let audio_path = root.join(AUDIO_FILE);
    let audio_value = hava_io::pickle::read(&audio_path)?;
    let index_path = root.join(INDEX_FILE);
    let index_value = hava_io::pickle::read(&index_path)?;
    let mut audio = BTreeMap::new();
    for (subject, sentences) in dict_items(&audio_value, &audio_path, "audio")? {
        for (sentence, clip) in dict_items(sentences, &audio_path, subject)? {
            audio.insert((subject.to_owned(), sentence.to_owned()), clip);
        }
    }

    let files = Files {
        rows: verts.len(),
        vertices,
        index: &index_path,
        audio: &audio_path,
    };
    let mut entries = Vec::new();
    for (subject, sentences) in dict_items(&index_value, &index_path, "index")? {
        for (sentence, frames) in dict_items(sentences, &index_path, subject)? {
            let key = sequence_key(subject, sentence);
            let skipped =
                |kind, message: String| Problem::new(kind, message).sequence(&key).subject(subject);
            let Some(clip) = audio.remove(&(subject.to_owned(), sentence.to_owned())) else {
                problems.push(skipped(
                    ProblemKind::MissingAudio,
                    format!("in {INDEX_FILE} but not in {AUDIO_FILE}; skipped"),
                ));
                continue;
            };
            if bad_subjects.contains(subject) {
                continue;
            }
            if !templates.contains_key(subject) {
                problems.push(skipped(
                    ProblemKind::MissingTemplate,
                    format!("subject {subject} has no template in {TEMPLATES_FILE}; skipped"),
                ));
                continue;
            }
            let sequence = Sequence {
                subject,
                sentence,
                key: &key,
            };
            entries.extend(files.entry(&sequence, frames, clip, &mut problems));
        }
    }
    for (subject, sentence) in audio.keys() {
        problems.push(
            Problem::new(
                ProblemKind::MissingVertices,
                format!("in {AUDIO_FILE} but not in {INDEX_FILE}; skipped"),
            )
            .sequence(sequence_key(subject, sentence))
            .subject(subject),
        );
    }
    Ok(Scan {
        entries,
        templates,
        verts: Some(verts),
        problems,
        ..Scan::default()
    })
}

/// Vertices per row of `data_verts.npy` (`rows x N x 3`, or `rows x 3N`).
fn vertex_count(verts: &NpyMmap, path: &Path) -> Result<usize> {
    match verts.shape() {
        [_, n, 3] => Ok(*n),
        [_, cols] if cols % 3 == 0 => Ok(cols / 3),
        other => Err(DataError::format(
            path,
            format!("shape {other:?}: expected rows x vertices x 3"),
        )),
    }
}

/// Every subject's template, and the subjects whose template cannot be used (the
/// problem reported).
fn read_templates(
    path: &Path,
    vertices: usize,
    problems: &mut Vec<Problem>,
) -> Result<(Templates, BTreeSet<String>)> {
    let value = hava_io::pickle::read(path)?;
    let mut templates = BTreeMap::new();
    let mut bad_subjects = BTreeSet::new();
    for (subject, value) in dict_items(&value, path, "templates")? {
        let array = value.as_array().ok_or_else(|| {
            DataError::format(
                path,
                format!(
                    "template of {subject} is a {}, expected an array",
                    value.type_name()
                ),
            )
        })?;
        let points = template_points(array, path, subject)?;
        let problem = if points.len() != vertices {
            Some(
                Problem::new(
                    ProblemKind::VertexCountMismatch,
                    format!(
                        "{}: template has {} vertices, {VERTS_FILE} {vertices}; the subject's sequences are skipped",
                        path.display(),
                        points.len()
                    ),
                )
                .subject(subject)
                .path(path),
            )
        } else {
            non_finite_template(&points, path, subject)
        };
        if let Some(problem) = problem {
            problems.push(problem);
            bad_subjects.insert(subject.to_owned());
        }
        templates.insert(subject.to_owned(), points);
    }
    Ok((templates, bad_subjects))
}

/// Each subject's template points.
type Templates = BTreeMap<String, Vec<[f32; 3]>>;

/// The files a sequence's rows and audio come from.
struct Files<'a> {
    /// Rows of `data_verts.npy`.
    rows: usize,
    vertices: usize,
    index: &'a Path,
    audio: &'a Path,
}

/// Which sequence is being read.
struct Sequence<'a> {
    subject: &'a str,
    sentence: &'a str,
    key: &'a str,
}

impl Files<'_> {
    /// The entry of one sequence from its frame map and audio clip, or `None` (the
    /// problem reported) when either is unreadable.
    fn entry(
        &self,
        sequence: &Sequence,
        frames: &PyValue,
        clip: &PyValue,
        problems: &mut Vec<Problem>,
    ) -> Option<Entry> {
        let problem = |kind, message: String, path: &Path| {
            Problem::new(kind, message)
                .sequence(sequence.key)
                .subject(sequence.subject)
                .path(path)
        };
        let frame_rows = match frame_rows(frames, self.rows) {
            Ok((frame_rows, gap)) => {
                if let Some(gap) = gap {
                    problems.push(
                        Problem::new(ProblemKind::FrameGap, gap)
                            .sequence(sequence.key)
                            .subject(sequence.subject),
                    );
                }
                frame_rows
            }
            Err(message) => {
                problems.push(problem(
                    ProblemKind::Unreadable,
                    format!("{}: {message}; skipped", self.index.display()),
                    self.index,
                ));
                return None;
            }
        };
        let (samples, sample_rate) = match audio_clip(clip) {
            Ok(found) => found,
            Err(message) => {
                problems.push(problem(
                    ProblemKind::Unreadable,
                    format!("{}: {message}; skipped", self.audio.display()),
                    self.audio,
                ));
                return None;
            }
        };
        Some(Entry {
            subject: sequence.subject.to_owned(),
            sentence: sequence.sentence.to_owned(),
            source_frames: frame_rows.len(),
            vertices: self.vertices,
            audio_frames: samples.len(),
            audio_sample_rate: sample_rate,
            frames: FrameStore::Rows(frame_rows),
            audio: AudioStore::InMemory {
                samples,
                sample_rate,
                origin: self.audio.to_path_buf(),
            },
            pose: None,
        })
    }
}

/// The string-keyed items of a dict, or an error naming what was expected.
fn dict_items<'a>(
    value: &'a PyValue,
    path: &Path,
    what: &str,
) -> Result<Vec<(&'a str, &'a PyValue)>> {
    let items = value.as_dict().ok_or_else(|| {
        DataError::format(
            path,
            format!("{what}: expected a dict, found a {}", value.type_name()),
        )
    })?;
    items
        .iter()
        .map(|(k, v)| match k.as_str() {
            Some(k) => Ok((k, v)),
            None => Err(DataError::format(
                path,
                format!(
                    "{what}: expected string keys, found a {} key",
                    k.type_name()
                ),
            )),
        })
        .collect()
}

/// Rows of `data_verts` in frame order, and a note if frame numbers have gaps.
fn frame_rows(
    frames: &PyValue,
    rows: usize,
) -> std::result::Result<(Vec<usize>, Option<String>), String> {
    let items = frames
        .as_dict()
        .ok_or_else(|| format!("frame map is a {}, expected a dict", frames.type_name()))?;
    let mut pairs = Vec::with_capacity(items.len());
    for (frame, row) in items {
        let frame = frame
            .as_i64()
            .ok_or_else(|| format!("frame number is a {}", frame.type_name()))?;
        let row = row
            .as_i64()
            .ok_or_else(|| format!("row of frame {frame} is a {}", row.type_name()))?;
        if row < 0 || row as u64 >= rows as u64 {
            return Err(format!(
                "frame {frame} maps to row {row}, but {VERTS_FILE} has {rows} rows"
            ));
        }
        pairs.push((frame, row as usize));
    }
    if pairs.is_empty() {
        return Err("no frames".into());
    }
    pairs.sort_unstable();
    let contiguous = pairs.windows(2).all(|w| w[1].0 == w[0].0 + 1);
    let gap = (!contiguous).then(|| {
        format!(
            "frame numbers {}..={} have gaps ({} frames present)",
            pairs[0].0,
            pairs[pairs.len() - 1].0,
            pairs.len()
        )
    });
    Ok((pairs.into_iter().map(|(_, row)| row).collect(), gap))
}

/// The samples array and rate of one `{"audio": ..., "sample_rate": ...}` entry.
fn audio_clip(clip: &PyValue) -> std::result::Result<(NpyArray, u32), String> {
    let samples = clip
        .get("audio")
        .and_then(PyValue::as_array)
        .ok_or("entry has no 'audio' array")?;
    if samples.shape().len() != 1 || samples.is_empty() {
        return Err(format!(
            "audio array of shape {:?}, expected non-empty 1-D",
            samples.shape()
        ));
    }
    let rate = clip
        .get("sample_rate")
        .and_then(PyValue::as_i64)
        .ok_or("entry has no integer 'sample_rate'")?;
    let rate = u32::try_from(rate)
        .ok()
        .filter(|&r| r > 0)
        .ok_or_else(|| format!("sample rate {rate} is not a positive integer"))?;
    Ok((samples.clone(), rate))
}

/// Audio samples as f32 in [-1, 1]: integer PCM scaled by 1 / 2^(bits-1) (as soundfile
/// reads wavs), floats as they are.
pub(crate) fn audio_samples(array: &NpyArray, origin: &Path) -> Result<Vec<f32>> {
    use hava_io::DType;
    let scale = match array.dtype() {
        DType::Int16 => 1.0 / 32768.0,
        DType::Int32 => 1.0 / 2_147_483_648.0,
        DType::Int8 => 1.0 / 128.0,
        DType::Float32 | DType::Float64 => 1.0,
        other => {
            return Err(DataError::format(
                origin,
                format!(
                    "audio samples of dtype {}, expected int16 or float",
                    other.name()
                ),
            ));
        }
    };
    let values = array.to_f64_vec()?;
    let samples: Vec<f32> = values.iter().map(|&v| (v * scale) as f32).collect();
    if let Some(i) = samples.iter().position(|s| !s.is_finite()) {
        return Err(DataError::format(
            origin,
            format!("audio sample {i} is not finite"),
        ));
    }
    Ok(samples)
}
