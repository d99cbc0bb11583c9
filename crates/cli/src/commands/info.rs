//! `hava info FILE...`: says what each file is and what it holds.
//!
//! The kind of a file comes from its extension, or from its first bytes when the
//! extension is unknown, so a misnamed file is still described. Large arrays are only
//! looked at through their headers (a memory map), never read whole.

use std::fmt::Write as _;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use hava::io::{NpyMmap, NpzReader, PyValue};

#[derive(Args)]
pub struct InfoArgs {
    /// Files to describe: audio (wav, flac, mp3, ogg), meshes (obj, ply), npy, npz, pickles.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
}

/// What a file holds, as far as `info` can tell before parsing it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Audio,
    Mesh,
    Npy,
    Npz,
    Pickle,
}

pub fn run(args: &InfoArgs) -> Result<()> {
    let mut failures = 0usize;
    for path in &args.files {
        match describe(path) {
            Ok(text) => print!("{}:\n{text}\n", path.display()),
            Err(err) => {
                failures += 1;
                eprintln!("error: {err:#}");
            }
        }
    }
    if failures > 0 {
        bail!("{failures} of {} files could not be read", args.files.len());
    }
    Ok(())
}

/// The description of one file, indented for printing under its name.
pub fn describe(path: &Path) -> Result<String> {
    let kind = kind_of(path)?;
    let body = match kind {
        Kind::Audio => {
            let info = hava::audio::decode::info(path)?;
            format!("audio: {info}\n")
        }
        Kind::Mesh => {
            let mesh = hava::mesh::Mesh::load(path)?;
            format!("mesh\n{}", mesh.info()?)
        }
        Kind::Npy => {
            let array = NpyMmap::open(path)?;
            format!(
                "npy array: {} {:?}{}\n",
                array.dtype(),
                array.shape(),
                if array.fortran_order() {
                    ", Fortran order"
                } else {
                    ""
                }
            )
        }
        Kind::Npz => describe_npz(path)?,
        Kind::Pickle => {
            let value = hava::io::pickle::read(path)?;
            let mut out = String::from("pickle:\n");
            describe_value(&value, 1, &mut out);
            out
        }
    };
    Ok(indent(&body))
}

fn describe_npz(path: &Path) -> Result<String> {
    let mut reader = NpzReader::open(path)?;
    let names = reader.names().to_vec();
    let mut out = format!("npz archive, {} arrays\n", names.len());
    for name in names {
        let array = reader.read(&name)?;
        writeln!(out, "  {name}: {} {:?}", array.dtype(), array.shape())?;
    }
    Ok(out)
}

/// At most this many entries of a dict or list are listed; the rest are counted.
const MAX_ENTRIES: usize = 12;
/// Nesting below this depth is summarised rather than listed.
const MAX_DEPTH: usize = 4;

fn describe_value(value: &PyValue, depth: usize, out: &mut String) {
    let pad = "  ".repeat(depth);
    match value {
        PyValue::Dict(entries) => {
            if depth > MAX_DEPTH {
                let _ = writeln!(out, "{pad}dict with {} entries", entries.len());
                return;
            }
            for (key, item) in entries.iter().take(MAX_ENTRIES) {
                let _ = write!(out, "{pad}{}: ", key_label(key));
                if is_container(item) {
                    let _ = writeln!(out, "{}", short_label(item));
                    describe_value(item, depth + 1, out);
                } else {
                    let _ = writeln!(out, "{}", short_label(item));
                }
            }
            if entries.len() > MAX_ENTRIES {
                let _ = writeln!(out, "{pad}... {} more entries", entries.len() - MAX_ENTRIES);
            }
        }
        PyValue::List(items) | PyValue::Tuple(items) => {
            if depth > MAX_DEPTH || items.iter().all(|item| !is_container(item)) {
                // Leaf lists are summarised by their first items.
                let shown: Vec<String> = items.iter().take(4).map(short_label).collect();
                let more = if items.len() > 4 { ", ..." } else { "" };
                let _ = writeln!(out, "{pad}[{}{more}]", shown.join(", "));
                return;
            }
            for (index, item) in items.iter().enumerate().take(MAX_ENTRIES) {
                let _ = writeln!(out, "{pad}[{index}]: {}", short_label(item));
                if is_container(item) {
                    describe_value(item, depth + 1, out);
                }
            }
            if items.len() > MAX_ENTRIES {
                let _ = writeln!(out, "{pad}... {} more items", items.len() - MAX_ENTRIES);
            }
        }
        other => {
            let _ = writeln!(out, "{pad}{}", short_label(other));
        }
    }
}

fn is_container(value: &PyValue) -> bool {
    match value {
        PyValue::Dict(entries) => !entries.is_empty(),
        PyValue::List(items) | PyValue::Tuple(items) => items.iter().any(is_container),
        _ => false,
    }
}

fn key_label(key: &PyValue) -> String {
    match key {
        PyValue::Str(s) => s.clone(),
        other => short_label(other),
    }
}

/// A one-line label: arrays as dtype and shape, scalars by value, containers by size.
fn short_label(value: &PyValue) -> String {
    match value {
        PyValue::Array(array) => format!("array {} {:?}", array.dtype(), array.shape()),
        PyValue::Dict(entries) => format!("dict ({} entries)", entries.len()),
        PyValue::List(items) => format!("list ({} items)", items.len()),
        PyValue::Tuple(items) => format!("tuple ({} items)", items.len()),
        PyValue::Str(s) if s.chars().count() > 40 => {
            format!("str ({} chars)", s.chars().count())
        }
        PyValue::Str(s) => format!("{s:?}"),
        PyValue::Bytes(b) => format!("bytes ({} bytes)", b.len()),
        PyValue::None => "None".to_string(),
        PyValue::Bool(b) => if *b { "True" } else { "False" }.to_string(),
        PyValue::Int(i) => i.to_string(),
        PyValue::Float(x) => x.to_string(),
    }
}

fn indent(text: &str) -> String {
    text.lines().map(|line| format!("  {line}\n")).collect()
}

const AUDIO_EXTENSIONS: &[&str] = &["wav", "wave", "flac", "mp3", "ogg", "oga"];

fn kind_of(path: &Path) -> Result<Kind> {
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    let by_extension = match extension.as_str() {
        e if AUDIO_EXTENSIONS.contains(&e) => Some(Kind::Audio),
        "obj" | "ply" => Some(Kind::Mesh),
        "npy" => Some(Kind::Npy),
        "npz" => Some(Kind::Npz),
        "pkl" | "pickle" | "p" => Some(Kind::Pickle),
        _ => None,
    };
    if let Some(kind) = by_extension {
        return Ok(kind);
    }
    let mut head = [0u8; 12];
    let read = File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .with_context(|| format!("{}: cannot read", path.display()))?;
    sniff(&head[..read]).with_context(|| {
        format!(
            "{}: unknown file type (not audio, OBJ/PLY mesh, npy, npz or pickle)",
            path.display()
        )
    })
}

/// Recognises a file by its magic bytes.
fn sniff(head: &[u8]) -> Option<Kind> {
    let starts = |magic: &[u8]| head.starts_with(magic);
    // MPEG audio may start with a bare frame sync (11 set bits) instead of an ID3 tag.
    let mpeg_sync = head.len() >= 2 && head[0] == 0xFF && head[1] & 0xE0 == 0xE0;
    if starts(b"RIFF") || starts(b"fLaC") || starts(b"OggS") || starts(b"ID3") || mpeg_sync {
        Some(Kind::Audio)
    } else if starts(b"\x93NUMPY") {
        Some(Kind::Npy)
    } else if starts(b"PK\x03\x04") || starts(b"PK\x05\x06") {
        Some(Kind::Npz)
    } else if starts(b"ply") {
        Some(Kind::Mesh)
    } else if head.first() == Some(&0x80) {
        Some(Kind::Pickle) // PROTO opcode: pickle protocol 2 and later
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sniffs_magic_bytes() {
        assert_eq!(sniff(b"RIFF\0\0\0\0WAVE"), Some(Kind::Audio));
        assert_eq!(sniff(b"fLaC"), Some(Kind::Audio));
        assert_eq!(sniff(b"\x93NUMPY\x01\x00"), Some(Kind::Npy));
        assert_eq!(sniff(b"PK\x03\x04"), Some(Kind::Npz));
        assert_eq!(sniff(b"ply\nformat"), Some(Kind::Mesh));
        assert_eq!(sniff(b"\x80\x02}q\x00"), Some(Kind::Pickle));
        assert_eq!(sniff(b"hello"), None);
        assert_eq!(sniff(b""), None);
    }

    #[test]
    fn pickle_summary_lists_keys_and_array_shapes() {
        let array = hava::io::NpyArray::new(
            vec![2, 3],
            hava::io::ArrayData::Float32(vec![0.0; 6]),
            false,
        )
        .unwrap();
        let value = PyValue::Dict(vec![
            (PyValue::Str("lips".into()), PyValue::Array(array)),
            (PyValue::Str("rate".into()), PyValue::Int(22000)),
        ]);
        let mut out = String::new();
        describe_value(&value, 0, &mut out);
        assert!(out.contains("lips: array float32 [2, 3]"), "{out}");
        assert!(out.contains("rate: 22000"), "{out}");
    }
}
