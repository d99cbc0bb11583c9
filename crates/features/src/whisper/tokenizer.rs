//! Whisper's byte-level BPE vocabulary, for decoding only: `vocabulary.txt` holds one token
//! per line (line number = id) in GPT-2's byte-to-printable-character mapping; special
//! tokens are written `<|...|>`.

use std::collections::HashMap;
use std::path::Path;

use crate::error::{Error, Result};

/// Token ids by role, looked up by name in the vocabulary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SpecialTokens {
    pub end_of_text: u32,
    pub start_of_transcript: u32,
    pub english: u32,
    pub transcribe: u32,
    pub no_timestamps: u32,
}

/// Decoder from token ids to text.
#[derive(Debug, Clone)]
pub struct Vocabulary {
    tokens: Vec<String>,
    special: SpecialTokens,
    byte_of_char: HashMap<char, u8>,
}

/// GPT-2's `bytes_to_unicode`: printable bytes map to themselves, the others to 256 + n.
fn byte_of_char_table() -> HashMap<char, u8> {
    let printable = |b: u32| {
        (0x21..=0x7e).contains(&b) || (0xa1..=0xac).contains(&b) || (0xae..=0xff).contains(&b)
    };
    let mut table = HashMap::with_capacity(256);
    let mut next = 0u32;
    for b in 0..=255u32 {
        let c = if printable(b) {
            b
        } else {
            next += 1;
            255 + next
        };
        table.insert(char::from_u32(c).expect("valid code point"), b as u8);
    }
    table
}

impl Vocabulary {
    /// Reads `vocabulary.txt`.
    pub fn open(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::io(path, "cannot read vocabulary", e))?;
        Self::from_lines(text.lines().map(str::to_owned).collect(), path)
    }

    /// Builds the vocabulary from its lines; `origin` names the source in errors.
    pub fn from_lines(tokens: Vec<String>, origin: &Path) -> Result<Self> {
        let find = |name: &str| -> Result<u32> {
            tokens
                .iter()
                .position(|t| t == name)
                .map(|i| i as u32)
                .ok_or_else(|| Error::model_file(origin, format!("vocabulary has no {name} token")))
        };
        let special = SpecialTokens {
            end_of_text: find("<|endoftext|>")?,
            start_of_transcript: find("<|startoftranscript|>")?,
            english: find("<|en|>")?,
            transcribe: find("<|transcribe|>")?,
            no_timestamps: find("<|notimestamps|>")?,
        };
        Ok(Self {
            tokens,
            special,
            byte_of_char: byte_of_char_table(),
        })
    }

    /// Number of tokens.
    pub fn len(&self) -> usize {
        self.tokens.len()
    }

    /// Whether the vocabulary is empty (never, once constructed).
    pub fn is_empty(&self) -> bool {
        self.tokens.is_empty()
    }

    /// Ids of the special tokens.
    pub fn special(&self) -> SpecialTokens {
        self.special
    }

    /// Whether `id` is a special `<|...|>` token (or out of range).
    pub fn is_special(&self, id: u32) -> bool {
        self.tokens
            .get(id as usize)
            .is_none_or(|t| t.starts_with("<|") && t.ends_with("|>"))
    }

    /// Text of `ids`, special tokens left out; invalid UTF-8 is replaced, as Whisper does.
    pub fn decode(&self, ids: &[u32]) -> String {
        let mut bytes = Vec::new();
        for &id in ids {
            if self.is_special(id) {
                continue;
            }
            for c in self.tokens[id as usize].chars() {
                match self.byte_of_char.get(&c) {
                    Some(&b) => bytes.push(b),
                    None => bytes.extend_from_slice(c.to_string().as_bytes()),
                }
            }
        }
        String::from_utf8_lossy(&bytes).into_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn byte_table_is_a_bijection_with_gpt2_offsets() {
        let table = byte_of_char_table();
        assert_eq!(table.len(), 256);
        // GPT-2 maps the space (0x20, the 33rd non-printable byte) to U+0120 'Ġ'.
        assert_eq!(table[&'Ġ'], b' ');
        assert_eq!(table[&'Ċ'], b'\n');
        assert_eq!(table[&'a'], b'a');
    }
}
