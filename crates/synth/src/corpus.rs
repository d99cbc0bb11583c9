//! The sentence corpora the synthetic speakers read: one text file per language
//! (`corpus/<lang>.txt`, one sentence a line, `#` comments), written for this project and
//! compiled in; a directory of such files can replace them.

use std::path::Path;

use crate::error::{Result, SynthError};

/// The built-in corpora: (language code, text).
const BUILTIN: [(&str, &str); 5] = [
    ("en", include_str!("../corpus/en.txt")),
    ("fr", include_str!("../corpus/fr.txt")),
    ("de", include_str!("../corpus/de.txt")),
    ("es", include_str!("../corpus/es.txt")),
    ("ja", include_str!("../corpus/ja.txt")),
];

fn parse(text: &str) -> Vec<String> {
    text.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(str::to_string)
        .collect()
}

/// Languages with a built-in corpus.
pub fn builtin_languages() -> Vec<&'static str> {
    BUILTIN.iter().map(|(l, _)| *l).collect()
}

/// The built-in sentences of `language`, `None` if there is no corpus for it.
pub fn builtin(language: &str) -> Option<Vec<String>> {
    BUILTIN
        .iter()
        .find(|(l, _)| *l == language)
        .map(|(_, text)| parse(text))
}

/// Sentences of `language`: from `dir/<language>.txt` when `dir` is given, else built in.
pub fn sentences(language: &str, dir: Option<&Path>) -> Result<Vec<String>> {
    let sentences = match dir {
        Some(dir) => {
            let path = dir.join(format!("{language}.txt"));
            let text = std::fs::read_to_string(&path).map_err(|e| SynthError::io(&path, e))?;
            let s = parse(&text);
            if s.is_empty() {
                return Err(SynthError::Corpus {
                    path,
                    message: "no sentences (one per line; # starts a comment)".into(),
                });
            }
            s
        }
        None => builtin(language).ok_or_else(|| {
            SynthError::InvalidOptions(format!(
                "no built-in corpus for language {language:?} (built in: {}); pass a corpus directory with {language}.txt",
                builtin_languages().join(", ")
            ))
        })?,
    };
    Ok(sentences)
}

/// The corpus language of an espeak-ng voice name: its language code before any region or
/// variant (`en-gb-x-rp+f2` -> `en`, `es-419` -> `es`).
pub fn language_of_voice(voice: &str) -> String {
    let base = voice.rsplit('/').next().unwrap_or(voice);
    base.split(['-', '+', '_'])
        .next()
        .unwrap_or(base)
        .to_ascii_lowercase()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_corpora_are_large_and_unique() {
        let en = builtin("en").unwrap();
        assert!(en.len() >= 300, "{}", en.len());
        for lang in builtin_languages() {
            let s = builtin(lang).unwrap();
            assert!(s.len() >= 30, "{lang}: {}", s.len());
            let mut sorted = s.clone();
            sorted.sort();
            sorted.dedup();
            assert_eq!(sorted.len(), s.len(), "{lang} has duplicate sentences");
        }
        assert_eq!(language_of_voice("en-gb-x-rp+f2"), "en");
        assert_eq!(language_of_voice("es-419"), "es");
        assert_eq!(language_of_voice("gmw/en-US"), "en");
    }
}
