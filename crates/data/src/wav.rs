//! Audio length without decoding: the sequence index needs every clip's duration, and
//! reading a RIFF header is thousands of times cheaper than decoding the samples. Files
//! that are not plain RIFF/WAVE (flac, ogg, RF64, ...) fall back to a full decode.

use std::io::Read;
use std::path::Path;

use crate::error::{DataError, Result};

/// Sample count and rate of an audio file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct AudioLength {
    pub frames: usize,
    pub sample_rate: u32,
}

/// Length of an audio file: from the WAVE header when there is one, else by decoding.
pub(crate) fn probe(path: &Path) -> Result<AudioLength> {
    match probe_riff(path) {
        Ok(Some(length)) => Ok(length),
        Ok(None) => {
            let audio = hava_audio::load(path)?;
            Ok(AudioLength {
                frames: audio.frames(),
                sample_rate: audio.sample_rate,
            })
        }
        Err(e) => Err(e),
    }
}

/// `Ok(None)` when the file is not RIFF/WAVE (let the decoder try); an error when it is
/// RIFF/WAVE but broken.
fn probe_riff(path: &Path) -> Result<Option<AudioLength>> {
    let mut file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    let file_len = file.metadata().map_err(|e| DataError::io(path, e))?.len();
    // Headers precede the data chunk; 64 KiB covers any metadata chunks seen in practice.
    let mut head = Vec::new();
    file.by_ref()
        .take(65536)
        .read_to_end(&mut head)
        .map_err(|e| DataError::io(path, e))?;
    if head.len() < 12 || &head[0..4] != b"RIFF" || &head[8..12] != b"WAVE" {
        return Ok(None);
    }
    let bad = |message: &str| DataError::format(path, format!("invalid wav file: {message}"));
    let mut pos = 12usize;
    let mut format: Option<(u32, u16)> = None;
    while pos + 8 <= head.len() {
        let id = &head[pos..pos + 4];
        let size = u32::from_le_bytes(head[pos + 4..pos + 8].try_into().expect("4 bytes")) as u64;
        let body = pos + 8;
        if id == b"fmt " {
            if size < 16 || body + 16 > head.len() {
                return Err(bad("fmt chunk is too short"));
            }
            let rate = u32::from_le_bytes(head[body + 4..body + 8].try_into().expect("4 bytes"));
            let block_align = u16::from_le_bytes([head[body + 12], head[body + 13]]);
            if rate == 0 || block_align == 0 {
                return Err(bad("sample rate or block size is zero"));
            }
            format = Some((rate, block_align));
        } else if id == b"data" {
            let (rate, block_align) = format.ok_or_else(|| bad("data chunk before fmt chunk"))?;
            // Streamed wavs announce 0 or 0xFFFFFFFF; trust the bytes actually present.
            let available = file_len.saturating_sub(body as u64);
            let size = if size == 0 || size == u64::from(u32::MAX) {
                available
            } else {
                size.min(available)
            };
            let frames = (size / u64::from(block_align)) as usize;
            if frames == 0 {
                return Err(bad("no audio samples in the data chunk"));
            }
            return Ok(Some(AudioLength {
                frames,
                sample_rate: rate,
            }));
        }
        // Chunks are padded to even sizes.
        pos = body.saturating_add((size + (size & 1)) as usize);
    }
    // No data chunk in the first 64 KiB: unusual, let the decoder decide.
    Ok(None)
}
