//! Finding the tracks in a pose folder and matching them to a dataset's sequences by name.
//!
//! Tracks: every file in the folder with one of the format's extensions
//! ([`crate::PoseFormat::extensions`]; hidden files are ignored) and, for DECA, every folder
//! of per-frame files. A sub-folder named after one of the dataset's subjects holds that
//! subject's tracks, named by sentence (`FaceTalk_170725_00137_TA/sentence01.csv`).
//!
//! A track named `<subject>_<sentence>` (the dataset's key, FaceFormer's file stem) matches
//! exactly. Otherwise names are compared tolerantly:
//! - case, and any run of characters other than letters and digits (`-`, `.`, spaces), are
//!   ignored (`facetalk-170725-00137-ta.sentence01`);
//! - a trailing tracker suffix is dropped: `_pose`, `_poses`, `_params`, `_transforms`,
//!   `_matrices`, `_openface`, `_deca`, `_emoca`, `_mediapipe`, `_rotvec`, `_euler`;
//! - after the longest subject name that starts the name, the sentence may be written
//!   `sentence01`, `sentence1`, `sent1`, `s01`, `01` or `1`: the number is compared.
//!
//! Two tracks that match the same sequence: an exact match wins; otherwise neither is used,
//! and both are reported.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::{AugmentError, Result};
use crate::format::PoseFormat;

/// A track found in the pose folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrackFile {
    pub path: PathBuf,
    /// The name matched against sequence keys (file stem, or `<subject>_<stem>` inside a
    /// subject folder).
    pub name: String,
}

/// How a track's name matched its sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MatchKind {
    /// The name is the sequence key.
    Exact,
    /// The name matched under the tolerant rules (see the module docs).
    Tolerant,
}

/// A track that is not used, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnmatchedTrack {
    pub path: PathBuf,
    pub reason: String,
}

/// The outcome of matching.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Matching {
    /// Sequence index -> (track, how it matched).
    pub matched: BTreeMap<usize, (TrackFile, MatchKind)>,
    pub unmatched: Vec<UnmatchedTrack>,
}

const SUFFIXES: [&str; 12] = [
    "pose",
    "poses",
    "params",
    "pose_params",
    "transforms",
    "matrices",
    "openface",
    "deca",
    "emoca",
    "mediapipe",
    "rotvec",
    "euler",
];

/// Lowercase, every run of non-alphanumeric characters turned into one `_`, trimmed.
pub fn normalise(name: &str) -> String {
    let mut out = String::with_capacity(name.len());
    for c in name.chars() {
        if c.is_alphanumeric() {
            out.extend(c.to_lowercase());
        } else if !out.is_empty() && !out.ends_with('_') {
            out.push('_');
        }
    }
    while out.ends_with('_') {
        out.pop();
    }
    out
}

fn strip_suffixes(mut name: String) -> String {
    loop {
        let before = name.len();
        for s in SUFFIXES {
            if let Some(stem) = name.strip_suffix(&format!("_{s}"))
                && !stem.is_empty()
            {
                name.truncate(stem.len());
            }
        }
        if name.len() == before {
            return name;
        }
    }
}

/// A sentence's identity for tolerant matching: its number when it is one
/// (`sentence01`, `sent1`, `s01`, `01`), else its normalised text.
fn sentence_id(sentence: &str) -> String {
    let s = normalise(sentence);
    let mut rest = s.as_str();
    for prefix in ["sentence", "sent", "sen", "s"] {
        if let Some(r) = rest.strip_prefix(prefix) {
            rest = r;
            break;
        }
    }
    let rest = rest.trim_start_matches('_');
    if !rest.is_empty() && rest.chars().all(|c| c.is_ascii_digit()) {
        let digits = rest.trim_start_matches('0');
        format!("#{}", if digits.is_empty() { "0" } else { digits })
    } else {
        s
    }
}

/// The tracks in `dir` for `format`; `subjects` are the dataset's subjects (sub-folders
/// named after one hold that subject's tracks). A file given instead of a folder is one
/// track.
pub fn find_tracks(dir: &Path, format: PoseFormat, subjects: &[&str]) -> Result<Vec<TrackFile>> {
    if dir.is_file() {
        return Ok(vec![TrackFile {
            path: dir.to_path_buf(),
            name: stem(dir),
        }]);
    }
    if !dir.is_dir() {
        return Err(AugmentError::track(dir, "no such pose folder"));
    }
    let subject_of: BTreeMap<String, &str> = subjects.iter().map(|s| (normalise(s), *s)).collect();
    let mut out = Vec::new();
    for path in sorted_entries(dir)? {
        if path.is_dir()
            && let Some(subject) = subject_of.get(&normalise(&file_name(&path)))
        {
            for inner in sorted_entries(&path)? {
                if is_track(&inner, format) {
                    out.push(TrackFile {
                        name: format!("{subject}_{}", stem(&inner)),
                        path: inner,
                    });
                }
            }
        } else if is_track(&path, format) {
            out.push(TrackFile {
                name: stem(&path),
                path,
            });
        }
    }
    Ok(out)
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>> {
    let read = std::fs::read_dir(dir).map_err(|e| AugmentError::io(dir, "list the folder", e))?;
    let mut paths = Vec::new();
    for entry in read {
        let path = entry
            .map_err(|e| AugmentError::io(dir, "list the folder", e))?
            .path();
        if !file_name(&path).starts_with('.') {
            paths.push(path);
        }
    }
    paths.sort();
    Ok(paths)
}

fn is_track(path: &Path, format: PoseFormat) -> bool {
    if path.is_dir() {
        return format.folder_is_track();
    }
    path.is_file()
        && path.extension().is_some_and(|e| {
            let e = e.to_string_lossy().to_ascii_lowercase();
            format.extensions().contains(&e.as_str())
        })
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn stem(path: &Path) -> String {
    if path.is_dir() {
        file_name(path)
    } else {
        path.file_stem()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    }
}

/// Matches `tracks` to sequences given as `(subject, sentence)` pairs (index = sequence
/// index).
pub fn match_tracks(tracks: Vec<TrackFile>, sequences: &[(String, String)]) -> Matching {
    let exact: BTreeMap<String, usize> = sequences
        .iter()
        .enumerate()
        .map(|(i, (subj, sent))| (format!("{subj}_{sent}"), i))
        .collect();
    // Normalised subjects, longest first, so `..._TA` is never cut at a shorter prefix.
    let mut subjects: Vec<String> = sequences.iter().map(|(s, _)| normalise(s)).collect();
    subjects.sort_by(|a, b| b.len().cmp(&a.len()).then(a.cmp(b)));
    subjects.dedup();
    let tolerant: BTreeMap<(String, String), usize> = sequences
        .iter()
        .enumerate()
        .map(|(i, (subj, sent))| ((normalise(subj), sentence_id(sent)), i))
        .collect();

    let mut candidates: BTreeMap<usize, Vec<(TrackFile, MatchKind)>> = BTreeMap::new();
    let mut unmatched = Vec::new();
    for track in tracks {
        let found = exact
            .get(&track.name)
            .map(|&i| (i, MatchKind::Exact))
            .or_else(|| {
                let name = strip_suffixes(normalise(&track.name));
                let subject = subjects.iter().find(|s| {
                    name.strip_prefix(s.as_str())
                        .is_some_and(|r| r.starts_with('_'))
                })?;
                let sentence = &name[subject.len() + 1..];
                tolerant
                    .get(&(subject.clone(), sentence_id(sentence)))
                    .map(|&i| (i, MatchKind::Tolerant))
            });
        match found {
            Some((i, kind)) => candidates.entry(i).or_default().push((track, kind)),
            None => unmatched.push(UnmatchedTrack {
                reason: format!(
                    "no sequence in the dataset matches the name {:?}",
                    track.name
                ),
                path: track.path,
            }),
        }
    }

    let mut matched = BTreeMap::new();
    for (i, mut list) in candidates {
        let key = format!("{}_{}", sequences[i].0, sequences[i].1);
        if list.len() == 1 {
            matched.insert(i, list.pop().expect("one element"));
            continue;
        }
        let exact_count = list.iter().filter(|(_, k)| *k == MatchKind::Exact).count();
        if exact_count == 1 {
            let winner = list
                .iter()
                .position(|(_, k)| *k == MatchKind::Exact)
                .expect("counted");
            let (track, kind) = list.remove(winner);
            for (other, _) in list {
                unmatched.push(UnmatchedTrack {
                    path: other.path,
                    reason: format!(
                        "{key} already has the exactly named {}",
                        track.path.display()
                    ),
                });
            }
            matched.insert(i, (track, kind));
        } else {
            let names: Vec<String> = list
                .iter()
                .map(|(t, _)| t.path.display().to_string())
                .collect();
            for (other, _) in list {
                unmatched.push(UnmatchedTrack {
                    path: other.path,
                    reason: format!(
                        "ambiguous: {} tracks match {key} ({})",
                        names.len(),
                        names.join(", ")
                    ),
                });
            }
        }
    }
    Matching { matched, unmatched }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seqs() -> Vec<(String, String)> {
        [
            ("FaceTalk_170725_00137_TA", "sentence01"),
            ("FaceTalk_170725_00137_TA", "sentence02"),
            ("FaceTalk_170731_00024_TA", "sentence01"),
            ("F2", "40"),
        ]
        .iter()
        .map(|(a, b)| (a.to_string(), b.to_string()))
        .collect()
    }

    fn track(name: &str) -> TrackFile {
        TrackFile {
            path: PathBuf::from(format!("{name}.csv")),
            name: name.to_string(),
        }
    }

    fn matched_index(name: &str) -> Option<(usize, MatchKind)> {
        let m = match_tracks(vec![track(name)], &seqs());
        m.matched.into_iter().next().map(|(i, (_, k))| (i, k))
    }

    #[test]
    fn exact_and_tolerant_names_match() {
        use MatchKind::*;
        assert_eq!(
            matched_index("FaceTalk_170725_00137_TA_sentence02"),
            Some((1, Exact))
        );
        for name in [
            "facetalk_170725_00137_ta_sentence02",
            "FaceTalk-170725-00137-TA.sentence02",
            "FaceTalk_170725_00137_TA_sentence2_pose",
            "FaceTalk_170725_00137_TA_sent2",
            "FaceTalk_170725_00137_TA_s02_openface",
            "FaceTalk_170725_00137_TA_02",
            "FaceTalk_170725_00137_TA_2",
        ] {
            assert_eq!(matched_index(name), Some((1, Tolerant)), "{name}");
        }
        assert_eq!(matched_index("F2_40_deca"), Some((3, Tolerant)));
        assert_eq!(
            matched_index("FaceTalk_170731_00024_TA_sentence1"),
            Some((2, Tolerant))
        );
    }

    #[test]
    fn other_names_do_not_match() {
        for name in [
            "FaceTalk_170725_00137_TA_sentence03",
            "FaceTalk_170725_00137_TA",
            "FaceTalk_170725_00137_TAX_sentence01",
            "sentence01",
            "FaceTalk_170725_00137_TA_sentence012",
        ] {
            assert_eq!(matched_index(name), None, "{name}");
        }
    }

    #[test]
    fn duplicates_prefer_the_exact_name_or_are_all_refused() {
        let m = match_tracks(
            vec![
                track("FaceTalk_170725_00137_TA_sentence01"),
                track("facetalk_170725_00137_ta_s1"),
            ],
            &seqs(),
        );
        assert_eq!(m.matched[&0].1, MatchKind::Exact);
        assert_eq!(m.unmatched.len(), 1);
        let m = match_tracks(
            vec![
                track("facetalk_170725_00137_ta_s1"),
                track("FaceTalk_170725_00137_TA_sent01"),
            ],
            &seqs(),
        );
        assert!(m.matched.is_empty());
        assert_eq!(m.unmatched.len(), 2);
        assert!(
            m.unmatched[0]
                .reason
                .starts_with("ambiguous: 2 tracks match")
        );
    }
}
