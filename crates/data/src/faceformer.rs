//! The FaceFormer / CodeTalker layout:
//!
//! ```text
//! wav/<subject>_<sentence>.wav           speech (any rate; VOCASET's are 22 kHz)
//! vertices_npy/<subject>_<sentence>.npy  T x N*3 (or T x N x 3) float; VOCASET 60 fps
//!                                        (N = 5023), BIWI 25 fps (N = 23370)
//! templates.pkl                          {subject: (N, 3) float array}
//! poses_npy/<subject>_<sentence>.npy     optional, ours: T x 3 rotation vectors (radians)
//! ```
//!
//! Subjects contain underscores (`FaceTalk_170728_03272_TA`), so a file stem is split at
//! the longest subject name in `templates.pkl` that prefixes it; stems that match none are
//! reported ([`ProblemKind::MissingTemplate`]) with the part before the last `_` as the
//! subject. A wav without vertices, vertices without a wav, an unreadable file or a
//! vertex count that disagrees with the template skips the sequence with a [`Problem`].

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use hava_io::NpyMmap;

use crate::arrays::{non_finite_template, template_points, vertex_count_of_shape};
use crate::error::{DataError, Result};
use crate::fsutil::{file_stem, has_extension, list_dir};
use crate::problem::{Problem, ProblemKind};
use crate::scan::{AudioStore, Entry, FrameStore, Scan};
use crate::wav;

pub const WAV_DIR: &str = "wav";
pub const VERTICES_DIR: &str = "vertices_npy";
pub const TEMPLATES_FILE: &str = "templates.pkl";

/// Manifests hava writes beside the layout, each stating its `fps`: hava-synth's corpus and
/// `hava data from-video`'s datasets.
pub const MANIFEST_FILES: [&str; 2] = ["synth.json", "dataset.json"];

/// The frame rate a manifest ([`MANIFEST_FILES`]) states, when there is a readable one with
/// a positive `fps`.
pub(crate) fn manifest_fps(root: &Path) -> Option<f64> {
    MANIFEST_FILES.iter().find_map(|name| {
        let text = std::fs::read_to_string(root.join(name)).ok()?;
        let manifest: serde_json::Value = serde_json::from_str(&text).ok()?;
        manifest["fps"]
            .as_f64()
            .filter(|fps| fps.is_finite() && *fps > 0.0)
    })
}

pub(crate) fn scan(root: &Path) -> Result<Scan> {
    let templates_path = root.join(TEMPLATES_FILE);
    let templates = read_templates(&templates_path)?;
    let mut problems = Vec::new();
    let mut bad_subjects = BTreeSet::new();
    for (subject, points) in &templates {
        if let Some(problem) = non_finite_template(points, &templates_path, subject) {
            problems.push(problem);
            bad_subjects.insert(subject.clone());
        }
    }

    let wavs: BTreeMap<String, _> = list_dir(&root.join(WAV_DIR))?
        .into_iter()
        .filter(|p| p.is_file() && has_extension(p, "wav"))
        .map(|p| (file_stem(&p), p))
        .collect();
    let mut npys: BTreeMap<String, _> = list_dir(&root.join(VERTICES_DIR))?
        .into_iter()
        .filter(|p| p.is_file() && has_extension(p, "npy"))
        .map(|p| (file_stem(&p), p))
        .collect();

    let mut entries = Vec::new();
    for (stem, wav_path) in &wavs {
        let (subject, sentence, known) = split_stem(stem, &templates);
        let Some(npy_path) = npys.remove(stem) else {
            problems.push(
                Problem::new(
                    ProblemKind::MissingVertices,
                    format!(
                        "{} has no {VERTICES_DIR}/{stem}.npy; skipped",
                        wav_path.display()
                    ),
                )
                .sequence(stem)
                .subject(&subject)
                .path(wav_path),
            );
            continue;
        };
        if bad_subjects.contains(&subject) {
            continue;
        }
        if !known {
            problems.push(
                Problem::new(
                    ProblemKind::MissingTemplate,
                    format!("no subject in {TEMPLATES_FILE} prefixes {stem:?}; skipped"),
                )
                .sequence(stem)
                .subject(&subject)
                .path(&npy_path),
            );
            continue;
        }
        let template_len = templates[&subject].len();
        let sequence = Sequence {
            stem,
            subject,
            sentence,
        };
        match sequence.entry(&npy_path, wav_path, template_len) {
            Ok(entry) => entries.push(entry),
            Err(problem) => problems.push(problem),
        }
    }
    for (stem, npy_path) in npys {
        let (subject, _, _) = split_stem(&stem, &templates);
        problems.push(
            Problem::new(
                ProblemKind::MissingAudio,
                format!(
                    "{} has no {WAV_DIR}/{stem}.wav; skipped",
                    npy_path.display()
                ),
            )
            .sequence(&stem)
            .subject(subject)
            .path(&npy_path),
        );
    }
    Ok(Scan {
        entries,
        templates,
        problems,
        ..Scan::default()
    })
}

/// One wav with its vertex npy.
struct Sequence<'a> {
    stem: &'a str,
    subject: String,
    sentence: String,
}

impl Sequence<'_> {
    /// The entry, or the problem that skips it: the npy unreadable, of another vertex
    /// count than the subject's template (`template_len`) or empty; the wav unreadable.
    fn entry(
        self,
        npy_path: &Path,
        wav_path: &Path,
        template_len: usize,
    ) -> Result<Entry, Problem> {
        let skip = |kind, message: String, path: &Path| {
            Problem::new(kind, format!("{message}; skipped"))
                .sequence(self.stem)
                .subject(&self.subject)
                .path(path)
        };
        let array = NpyMmap::open(npy_path)
            .map_err(|e| skip(ProblemKind::Unreadable, e.to_string(), npy_path))?;
        let vertices = vertex_count_of_shape(array.shape()).map_err(|message| {
            skip(
                ProblemKind::Unreadable,
                format!("{}: {message}", npy_path.display()),
                npy_path,
            )
        })?;
        let frames = array.len();
        if vertices != template_len {
            return Err(skip(
                ProblemKind::VertexCountMismatch,
                format!(
                    "{}: {vertices} vertices per frame, the template has {template_len}",
                    npy_path.display()
                ),
                npy_path,
            ));
        }
        if frames == 0 {
            return Err(skip(
                ProblemKind::Unreadable,
                format!("{}: no frames", npy_path.display()),
                npy_path,
            ));
        }
        let length = wav::probe(wav_path)
            .map_err(|e| skip(ProblemKind::Unreadable, e.to_string(), wav_path))?;
        Ok(Entry {
            subject: self.subject,
            sentence: self.sentence,
            source_frames: frames,
            vertices,
            audio_frames: length.frames,
            audio_sample_rate: length.sample_rate,
            frames: FrameStore::Npy(npy_path.to_path_buf()),
            audio: AudioStore::File(wav_path.to_path_buf()),
            pose: None,
        })
    }
}

/// `templates.pkl`: a dict of subject -> `(N, 3)` array.
pub(crate) fn read_templates(path: &Path) -> Result<BTreeMap<String, Vec<[f32; 3]>>> {
    let value = hava_io::pickle::read(path)?;
    let items = value.as_dict().ok_or_else(|| {
        DataError::format(
            path,
            format!(
                "expected a dict of subject -> template, found a {}",
                value.type_name()
            ),
        )
    })?;
    let mut templates = BTreeMap::new();
    for (key, template) in items {
        let subject = key.as_str().ok_or_else(|| {
            DataError::format(path, format!("subject key is a {}", key.type_name()))
        })?;
        let array = template.as_array().ok_or_else(|| {
            DataError::format(
                path,
                format!(
                    "template of {subject} is a {}, expected an array",
                    template.type_name()
                ),
            )
        })?;
        templates.insert(subject.to_owned(), template_points(array, path, subject)?);
    }
    Ok(templates)
}

/// Splits `<subject>_<sentence>` at the longest known subject; `known` is false when no
/// subject matches (then the split is at the last underscore).
fn split_stem(stem: &str, templates: &BTreeMap<String, Vec<[f32; 3]>>) -> (String, String, bool) {
    let best = templates
        .keys()
        .filter(|s| stem.len() > s.len() + 1 && stem.starts_with(s.as_str()))
        .filter(|s| stem.as_bytes()[s.len()] == b'_')
        .max_by_key(|s| s.len());
    match best {
        Some(subject) => (subject.clone(), stem[subject.len() + 1..].to_owned(), true),
        None => match stem.rsplit_once('_') {
            Some((subject, sentence)) => (subject.to_owned(), sentence.to_owned(), false),
            None => (stem.to_owned(), String::new(), false),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stems_split_at_the_longest_known_subject() {
        let templates: BTreeMap<String, Vec<[f32; 3]>> =
            ["F1", "FaceTalk_170728_03272_TA", "FaceTalk_170728"]
                .iter()
                .map(|s| (s.to_string(), Vec::new()))
                .collect();
        assert_eq!(
            split_stem("FaceTalk_170728_03272_TA_sentence01", &templates),
            ("FaceTalk_170728_03272_TA".into(), "sentence01".into(), true)
        );
        assert_eq!(
            split_stem("F1_e01", &templates),
            ("F1".into(), "e01".into(), true)
        );
        assert_eq!(
            split_stem("M3_40", &templates),
            ("M3".into(), "40".into(), false)
        );
    }
}
