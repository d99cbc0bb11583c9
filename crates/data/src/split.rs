//! Train / validation / test splits: VOCASET's standard split, and custom split files.
//!
//! A split specification maps split names to patterns. A pattern is one of
//!
//! - `GLOB`: matches a sequence whose subject, or whose `<subject>_<sentence>` key, matches
//!   the glob (`*` any run of characters, `?` one character), e.g.
//!   `FaceTalk_170728_03272_TA` or `FaceTalk_1708*_sentence40`;
//! - `GLOB:RANGES`: matches sequences of subjects matching `GLOB` whose sentence number
//!   (the digits the sentence name ends with, `sentence21` -> 21) is in `RANGES`, a comma
//!   list of numbers and inclusive ranges, e.g. `FaceTalk_170811_03275_TA:21-40` or
//!   `M3:1-10,15`.
//!
//! Split files come in two formats. Text (any extension but `.json`): one split per line,
//! `name: pattern pattern ...`, `#` starts a comment, a name may repeat to continue its
//! list:
//!
//! ```text
//! # split name: patterns
//! train: FaceTalk_170728_03272_TA FaceTalk_170811_03275_TA:1-20
//! test:  FaceTalk_170809_00138_TA:21-40
//! ```
//!
//! JSON (`.json`): an object of split name -> list of patterns,
//! `{"train": ["FaceTalk_170728_03272_TA"], "test": ["FaceTalk_170809_00138_TA:21-40"]}`.

use std::ops::RangeInclusive;
use std::path::Path;

use crate::error::{DataError, Result};

/// VOCASET's standard training subjects (sentences 01-40).
pub const VOCASET_TRAIN_SUBJECTS: [&str; 8] = [
    "FaceTalk_170728_03272_TA",
    "FaceTalk_170904_00128_TA",
    "FaceTalk_170725_00137_TA",
    "FaceTalk_170915_00223_TA",
    "FaceTalk_170811_03274_TA",
    "FaceTalk_170913_03279_TA",
    "FaceTalk_170904_03276_TA",
    "FaceTalk_170912_03278_TA",
];
/// VOCASET's standard validation subjects (sentences 21-40).
pub const VOCASET_VAL_SUBJECTS: [&str; 2] =
    ["FaceTalk_170811_03275_TA", "FaceTalk_170908_03277_TA"];
/// VOCASET's standard test subjects (sentences 21-40).
pub const VOCASET_TEST_SUBJECTS: [&str; 2] =
    ["FaceTalk_170809_00138_TA", "FaceTalk_170731_00024_TA"];

/// One pattern of a split (see the module documentation).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitPattern {
    /// Glob over the subject (or, without sentence ranges, also over the sequence key).
    pub glob: String,
    /// Sentence numbers; `None`: all sentences.
    pub sentences: Option<Vec<RangeInclusive<u32>>>,
}

impl SplitPattern {
    /// Parses `GLOB` or `GLOB:RANGES`.
    pub fn parse(text: &str) -> std::result::Result<Self, String> {
        let text = text.trim();
        let (glob, ranges) = match text.rsplit_once(':') {
            Some((glob, ranges)) => (glob, Some(ranges)),
            None => (text, None),
        };
        if glob.is_empty() {
            return Err(format!("pattern {text:?} has no subject"));
        }
        let sentences = ranges.map(parse_ranges).transpose()?;
        Ok(Self {
            glob: glob.to_owned(),
            sentences,
        })
    }

    /// Whether the sequence `subject`, `sentence` belongs to this pattern.
    pub fn matches(&self, subject: &str, sentence: &str) -> bool {
        match &self.sentences {
            None => {
                glob_match(&self.glob, subject)
                    || glob_match(
                        &self.glob,
                        &crate::sequence::sequence_key(subject, sentence),
                    )
            }
            Some(ranges) => {
                glob_match(&self.glob, subject)
                    && sentence_number(sentence)
                        .is_some_and(|n| ranges.iter().any(|r| r.contains(&n)))
            }
        }
    }
}

fn parse_ranges(text: &str) -> std::result::Result<Vec<RangeInclusive<u32>>, String> {
    let number = |s: &str| {
        s.trim()
            .parse::<u32>()
            .map_err(|_| format!("{s:?} is not a sentence number"))
    };
    text.split(',')
        .map(|part| match part.split_once('-') {
            Some((lo, hi)) => {
                let (lo, hi) = (number(lo)?, number(hi)?);
                if lo > hi {
                    return Err(format!("range {lo}-{hi} is empty"));
                }
                Ok(lo..=hi)
            }
            None => number(part).map(|n| n..=n),
        })
        .collect()
}

/// The number a sentence name ends with (`sentence07` -> 7, `40` -> 40).
pub fn sentence_number(sentence: &str) -> Option<u32> {
    let digits = sentence.len()
        - sentence
            .trim_end_matches(|c: char| c.is_ascii_digit())
            .len();
    sentence[sentence.len() - digits..].parse().ok()
}

/// `*` and `?` glob matching over characters.
fn glob_match(pattern: &str, text: &str) -> bool {
    let p: Vec<char> = pattern.chars().collect();
    let t: Vec<char> = text.chars().collect();
    let (mut pi, mut ti) = (0, 0);
    // Where the last `*` was and which text position it is currently matched up to.
    let mut star: Option<(usize, usize)> = None;
    while ti < t.len() {
        if pi < p.len() && (p[pi] == '?' || p[pi] == t[ti]) {
            pi += 1;
            ti += 1;
        } else if pi < p.len() && p[pi] == '*' {
            star = Some((pi, ti));
            pi += 1;
        } else if let Some((sp, st)) = star {
            pi = sp + 1;
            ti = st + 1;
            star = Some((sp, st + 1));
        } else {
            return false;
        }
    }
    p[pi..].iter().all(|&c| c == '*')
}

/// Named splits, each a list of patterns, in definition order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitSpec {
    splits: Vec<(String, Vec<SplitPattern>)>,
}

impl SplitSpec {
    /// VOCASET's standard split (VOCA, FaceFormer, the paper): `train` = 8 subjects,
    /// sentences 01-40; `val` and `test` = 2 subjects each, sentences 21-40.
    pub fn vocaset_standard() -> Self {
        let of = |subjects: &[&str], lo: u32, hi: u32| {
            subjects
                .iter()
                .map(|s| SplitPattern {
                    glob: (*s).to_owned(),
                    sentences: Some(vec![lo..=hi]),
                })
                .collect()
        };
        Self {
            splits: vec![
                ("train".into(), of(&VOCASET_TRAIN_SUBJECTS, 1, 40)),
                ("val".into(), of(&VOCASET_VAL_SUBJECTS, 21, 40)),
                ("test".into(), of(&VOCASET_TEST_SUBJECTS, 21, 40)),
            ],
        }
    }

    /// Builds a specification from (name, patterns) pairs.
    pub fn from_patterns<S: AsRef<str>>(
        splits: impl IntoIterator<Item = (String, Vec<S>)>,
    ) -> std::result::Result<Self, String> {
        let mut spec = Self { splits: Vec::new() };
        for (name, patterns) in splits {
            let parsed = patterns
                .iter()
                .map(|p| SplitPattern::parse(p.as_ref()))
                .collect::<std::result::Result<Vec<_>, _>>()?;
            spec.extend(&name, parsed);
        }
        Ok(spec)
    }

    fn extend(&mut self, name: &str, patterns: Vec<SplitPattern>) {
        match self.splits.iter_mut().find(|(n, _)| n == name) {
            Some((_, existing)) => existing.extend(patterns),
            None => self.splits.push((name.to_owned(), patterns)),
        }
    }

    /// Reads a split file: JSON if its extension is `.json`, else the text format.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
        if crate::fsutil::has_extension(path, "json") {
            Self::parse_json(&text, path)
        } else {
            Self::parse_text(&text, path)
        }
    }

    /// Parses the text format; `origin` names the source in errors.
    pub fn parse_text(text: &str, origin: &Path) -> Result<Self> {
        let mut spec = Self { splits: Vec::new() };
        for (i, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let error = |message: String| DataError::SplitSyntax {
                path: origin.to_path_buf(),
                line: i + 1,
                message,
            };
            let (name, rest) = line
                .split_once(':')
                .ok_or_else(|| error("expected `name: pattern ...`".into()))?;
            let name = name.trim();
            if name.is_empty() || name.contains(char::is_whitespace) {
                return Err(error(format!("{name:?} is not a split name")));
            }
            let patterns = rest
                .split_whitespace()
                .map(SplitPattern::parse)
                .collect::<std::result::Result<Vec<_>, _>>()
                .map_err(error)?;
            spec.extend(name, patterns);
        }
        if spec.splits.is_empty() {
            return Err(DataError::format(origin, "the split file defines no split"));
        }
        Ok(spec)
    }

    /// Parses the JSON format; `origin` names the source in errors.
    pub fn parse_json(text: &str, origin: &Path) -> Result<Self> {
        let value: serde_json::Value = serde_json::from_str(text)
            .map_err(|e| DataError::format(origin, format!("invalid JSON: {e}")))?;
        let object = value.as_object().ok_or_else(|| {
            DataError::format(
                origin,
                "expected an object of split name -> list of patterns",
            )
        })?;
        let mut pairs = Vec::new();
        for (name, list) in object {
            let items = list.as_array().ok_or_else(|| {
                DataError::format(
                    origin,
                    format!("split {name:?}: expected a list of patterns"),
                )
            })?;
            let patterns = items
                .iter()
                .map(|p| {
                    p.as_str().map(str::to_owned).ok_or_else(|| {
                        DataError::format(origin, format!("split {name:?}: {p} is not a string"))
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            pairs.push((name.clone(), patterns));
        }
        if pairs.is_empty() {
            return Err(DataError::format(origin, "the split file defines no split"));
        }
        Self::from_patterns(pairs).map_err(|m| DataError::format(origin, m))
    }

    /// Split names in definition order.
    pub fn names(&self) -> Vec<&str> {
        self.splits.iter().map(|(n, _)| n.as_str()).collect()
    }

    /// The patterns of split `name`.
    pub fn patterns(&self, name: &str) -> Result<&[SplitPattern]> {
        self.splits
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, p)| p.as_slice())
            .ok_or_else(|| DataError::UnknownSplit {
                name: name.to_owned(),
                defined: self.names().iter().map(|s| s.to_string()).collect(),
            })
    }

    /// Whether a sequence belongs to split `name`.
    pub fn contains(&self, name: &str, subject: &str, sentence: &str) -> Result<bool> {
        Ok(self
            .patterns(name)?
            .iter()
            .any(|p| p.matches(subject, sentence)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn globs_match_like_fnmatch() {
        assert!(glob_match(
            "FaceTalk_1708*_sentence40",
            "FaceTalk_170811_03275_TA_sentence40"
        ));
        assert!(!glob_match(
            "FaceTalk_1708*_sentence40",
            "FaceTalk_170811_03275_TA_sentence04"
        ));
        assert!(glob_match("a?c", "abc"));
        assert!(!glob_match("a?c", "ac"));
        assert!(glob_match("*", ""));
        assert!(glob_match("*a*b", "xxaxxb"));
        assert!(!glob_match("*a*b", "xxaxxbc"));
    }

    #[test]
    fn sentence_numbers_come_from_trailing_digits() {
        assert_eq!(sentence_number("sentence07"), Some(7));
        assert_eq!(sentence_number("40"), Some(40));
        assert_eq!(sentence_number("e01"), Some(1));
        assert_eq!(sentence_number("SEN_approach"), None);
    }

    #[test]
    fn patterns_with_ranges_select_sentence_numbers() {
        let p = SplitPattern::parse("M3:1-10,15").unwrap();
        assert!(p.matches("M3", "sentence15"));
        assert!(p.matches("M3", "e10"));
        assert!(!p.matches("M3", "sentence11"));
        assert!(!p.matches("M30", "sentence01"));
        assert!(SplitPattern::parse("M3:10-1").is_err());
        assert!(SplitPattern::parse("M3:x").is_err());
        assert!(SplitPattern::parse(":1-2").is_err());
    }

    #[test]
    fn text_split_errors_name_the_line() {
        let err = SplitSpec::parse_text("train: A\nbad line\n", Path::new("s.txt")).unwrap_err();
        assert_eq!(err.to_string(), "s.txt:2: expected `name: pattern ...`");
        let err = SplitSpec::vocaset_standard().patterns("dev").unwrap_err();
        assert!(err.to_string().contains("train, val, test"), "{err}");
    }
}
