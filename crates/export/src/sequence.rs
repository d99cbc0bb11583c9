//! OBJ and PLY mesh sequences: one file per frame (`00000.obj`, `00001.obj`, ...; the
//! number is zero-padded to 5 digits, more when the animation has more than 100000
//! frames), each holding the frame's final (posed) vertices in the template's vertex order
//! and the template's triangles.
//!
//! Everything that is the same in every frame (the OBJ `vt` and `f` lines, the PLY header
//! and face list) is encoded once; a frame costs formatting its vertices and one write.
//! Frames are written on several threads. Each file is written under a temporary name and
//! renamed into place, so a reader never sees a half-written frame; the data is not fsynced
//! per file unless [`SequenceOptions::sync_files`] asks for it (36000 fsyncs take minutes).
//!
//! OBJ files carry the template's texture coordinates (`vt`, `f v/vt`) when it has them;
//! normals are not written (they change every frame; every viewer recomputes them). PLY
//! files are binary little endian with `float x y z` and `list uchar int vertex_indices`,
//! as `hava_mesh::ply` writes them. Numbered files already in the folder beyond this
//! animation's length are left alone.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use crate::animation::Animation;
use crate::atomic::write_bytes_atomically;
use crate::error::{ExportError, Result};
use crate::frames::check_finite;
use crate::threads::thread_count;

/// How a sequence is written.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SequenceOptions {
    /// Flush every file to disk before renaming it (durable across a power cut, slow).
    pub sync_files: bool,
    /// Writer threads; 0 uses the machine's parallelism.
    pub threads: usize,
}

/// What a sequence writer wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SequenceReport {
    pub dir: PathBuf,
    pub files: usize,
    /// Digits in each file number.
    pub width: usize,
    pub first: PathBuf,
    pub last: PathBuf,
}

/// The file name of frame `index` in a sequence of `frame_count` frames, e.g.
/// `frame_file_name(7, 300, "obj") == "00007.obj"`. The width is 5 digits, or as many as
/// the largest frame number needs, so names sort in frame order.
pub fn frame_file_name(index: usize, frame_count: usize, extension: &str) -> String {
    let width = number_width(frame_count);
    format!("{index:0width$}.{extension}")
}

fn number_width(frame_count: usize) -> usize {
    let largest = frame_count.saturating_sub(1);
    largest
        .checked_ilog10()
        .map_or(1, |d| d as usize + 1)
        .max(5)
}

/// Writes the animation's posed frames as `dir/00000.obj`, ... (creating `dir`).
pub fn write_obj_sequence(
    animation: &Animation,
    dir: &Path,
    options: &SequenceOptions,
) -> Result<SequenceReport> {
    let static_block = obj_static_block(animation);
    let header = format!(
        "# written by hava-export\n# {} vertices, {} triangles\n",
        animation.vertex_count(),
        animation.template().num_faces()
    );
    write_sequence(animation, dir, "obj", options, |vertices, out| {
        out.extend_from_slice(header.as_bytes());
        let mut text = String::with_capacity(vertices.len() * 32);
        let mut digits = ryu::Buffer::new();
        for xyz in vertices {
            // Shortest round-trip formatting: reading the file gives back the same f32s.
            text.push('v');
            for &c in xyz {
                text.push(' ');
                text.push_str(digits.format(c));
            }
            text.push('\n');
        }
        out.extend_from_slice(text.as_bytes());
        out.extend_from_slice(&static_block);
    })
}

/// The `vt` and `f` lines, the same in every frame.
fn obj_static_block(animation: &Animation) -> Vec<u8> {
    let mesh = animation.template();
    let mut text = String::with_capacity(mesh.faces.len() * 40);
    if let Some(uvs) = &mesh.uvs {
        for [u, v] in &uvs.values {
            let _ = writeln!(text, "vt {u} {v}");
        }
    }
    for (f, face) in mesh.faces.iter().enumerate() {
        text.push('f');
        for (k, &index) in face.iter().enumerate() {
            let v = u64::from(index) + 1;
            match &mesh.uvs {
                Some(uvs) => {
                    let _ = write!(text, " {v}/{}", u64::from(uvs.faces[f][k]) + 1);
                }
                None => {
                    let _ = write!(text, " {v}");
                }
            }
        }
        text.push('\n');
    }
    text.into_bytes()
}

/// Writes the animation's posed frames as binary PLY files `dir/00000.ply`, ...
pub fn write_ply_sequence(
    animation: &Animation,
    dir: &Path,
    options: &SequenceOptions,
) -> Result<SequenceReport> {
    let mesh = animation.template();
    if mesh.num_vertices() > i32::MAX as usize {
        return Err(ExportError::output(
            dir,
            "too many vertices for PLY `int` vertex indices",
        ));
    }
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment written by hava-export\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.num_vertices(),
        mesh.num_faces()
    );
    let mut faces = Vec::with_capacity(mesh.num_faces() * 13);
    for face in &mesh.faces {
        faces.push(3u8);
        for &i in face {
            faces.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    write_sequence(animation, dir, "ply", options, |vertices, out| {
        out.extend_from_slice(header.as_bytes());
        for vertex in vertices {
            for c in vertex {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        out.extend_from_slice(&faces);
    })
}

/// Shared driver: frames are split into contiguous ranges, one per thread; each thread
/// encodes a frame into a reused buffer and writes it atomically. The first error stops
/// the others.
fn write_sequence(
    animation: &Animation,
    dir: &Path,
    extension: &str,
    options: &SequenceOptions,
    encode: impl Fn(&[[f32; 3]], &mut Vec<u8>) + Sync,
) -> Result<SequenceReport> {
    std::fs::create_dir_all(dir).map_err(|e| ExportError::io(dir, e))?;
    let frames = animation.frame_count();
    let path_of = |i: usize| dir.join(frame_file_name(i, frames, extension));
    let threads = thread_count(options.threads, frames);
    let failed = AtomicBool::new(false);
    let chunk = frames.div_ceil(threads);
    let results: Vec<Result<()>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let (encode, failed, path_of) = (&encode, &failed, &path_of);
                scope.spawn(move || {
                    let mut vertices = vec![[0f32; 3]; animation.vertex_count()];
                    let mut bytes = Vec::new();
                    for i in t * chunk..((t + 1) * chunk).min(frames) {
                        if failed.load(Ordering::Relaxed) {
                            break;
                        }
                        let path = path_of(i);
                        let result = (|| {
                            animation
                                .posed_frame(i, &mut vertices)
                                .map_err(|e| e.in_file(&path))?;
                            check_finite(&vertices, i, &path)?;
                            bytes.clear();
                            encode(&vertices, &mut bytes);
                            write_bytes_atomically(&path, &bytes, options.sync_files)
                        })();
                        if result.is_err() {
                            failed.store(true, Ordering::Relaxed);
                            return result;
                        }
                    }
                    Ok(())
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("sequence writer thread panicked"))
            .collect()
    });
    results.into_iter().collect::<Result<()>>()?;
    Ok(SequenceReport {
        dir: dir.to_path_buf(),
        files: frames,
        width: number_width(frames),
        first: path_of(0),
        last: path_of(frames - 1),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_names_are_five_digits_growing_with_length() {
        assert_eq!(frame_file_name(0, 1, "obj"), "00000.obj");
        assert_eq!(frame_file_name(99999, 100_000, "ply"), "99999.ply");
        assert_eq!(frame_file_name(7, 100_001, "obj"), "000007.obj");
        assert_eq!(frame_file_name(100_000, 100_001, "obj"), "100000.obj");
        assert_eq!(number_width(0), 5);
    }
}
