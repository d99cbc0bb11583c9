//! Wavefront OBJ reader and writer that keep the file's vertex order exactly (vertex `k`
//! of the file is `Mesh::vertices[k]`), which registered topologies such as FLAME or
//! MediaPipe rely on. Hand-written because the common crates either renumber vertices
//! (tobj) or do more than a triangle mesh needs.
//!
//! Read: `v` (extra components such as `w` or vertex colours are ignored), `vt`, `vn`, and
//! `f` with `v`, `v/vt`, `v//vn`, `v/vt/vn` corners, 1-based or negative (relative)
//! indices; polygons are fan-triangulated (`a b c d` -> `a b c`, `a c d`). Grouping,
//! material, smoothing and free-form statements are ignored; any other statement is an
//! error, so a file that is not OBJ fails on its first line. UVs / normals are kept only
//! when every face has them. Lines may be continued with a trailing backslash.

use std::io::Write;
use std::path::Path;

use crate::error::{MeshError, Result};
use crate::{CornerAttribute, Mesh};
use hava_io::atomic::write_atomically;

/// Statements that do not affect a triangle mesh and are skipped.
const IGNORED_STATEMENTS: &[&str] = &[
    "o",
    "g",
    "s",
    "mg",
    "usemtl",
    "mtllib",
    "usemap",
    "maplib",
    "lod",
    "shadow_obj",
    "trace_obj",
    "bevel",
    "c_interp",
    "d_interp",
    "vp",
    "l",
    "p",
    "cstype",
    "deg",
    "bmat",
    "step",
    "curv",
    "curv2",
    "surf",
    "parm",
    "trim",
    "hole",
    "scrv",
    "sp",
    "end",
    "con",
    "ctech",
    "stech",
    "call",
    "csh",
];

/// Reads an OBJ file (see the module docs), validated.
pub fn read_obj(path: &Path) -> Result<Mesh> {
    let bytes = std::fs::read(path).map_err(|e| MeshError::io(path, e))?;
    parse_obj(&bytes, path)
}

/// Parses OBJ text; `path` only names the source in errors.
pub fn parse_obj(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let mut parser = Parser::default();
    let mut lines = bytes.split(|&b| b == b'\n').enumerate();
    while let Some((index, first)) = lines.next() {
        let line_number = index + 1;
        let mut joined;
        let mut line: &[u8] = trim_cr(first);
        // A trailing backslash continues the statement on the next line.
        if line.ends_with(b"\\") {
            joined = line[..line.len() - 1].to_vec();
            for (_, next) in lines.by_ref() {
                let next = trim_cr(next);
                match next.strip_suffix(b"\\") {
                    Some(rest) => {
                        joined.push(b' ');
                        joined.extend_from_slice(rest);
                    }
                    None => {
                        joined.push(b' ');
                        joined.extend_from_slice(next);
                        break;
                    }
                }
            }
            line = &joined;
        }
        parser
            .statement(line, line_number)
            .map_err(|message| MeshError::parse(path, line_number, message))?;
    }
    parser.finish(path)
}

fn trim_cr(line: &[u8]) -> &[u8] {
    line.strip_suffix(b"\r").unwrap_or(line)
}

/// One face corner as written: vertex, optional texture coordinate, optional normal
/// (already resolved to 0-based indices).
#[derive(Clone, Copy)]
struct Corner {
    v: u32,
    vt: Option<u32>,
    vn: Option<u32>,
}

#[derive(Default)]
struct Parser {
    vertices: Vec<[f32; 3]>,
    uvs: Vec<[f32; 2]>,
    normals: Vec<[f32; 3]>,
    faces: Vec<[u32; 3]>,
    uv_faces: Vec<[u32; 3]>,
    normal_faces: Vec<[u32; 3]>,
    /// Whether every face so far had texture coordinates / normals on every corner.
    all_faces_have_uvs: bool,
    all_faces_have_normals: bool,
    /// Positive indices may refer to vertices defined later, so they are checked at the
    /// end; this remembers the source line of each triangle for that error.
    face_lines: Vec<usize>,
    /// Largest texture-coordinate / normal index used and its line, checked at the end
    /// even when the attribute is dropped (some faces lack it): a bad index is a bad file.
    max_uv_index: Option<(u32, usize)>,
    max_normal_index: Option<(u32, usize)>,
    line: usize,
    corners: Vec<Corner>,
}

impl Parser {
    fn statement(&mut self, line: &[u8], line_number: usize) -> Result<(), String> {
        self.line = line_number;
        let content = match line.iter().position(|&b| b == b'#') {
            Some(hash) => &line[..hash],
            None => line,
        };
        let mut words = content
            .split(|b| b.is_ascii_whitespace())
            .filter(|w| !w.is_empty());
        let Some(keyword) = words.next() else {
            return Ok(());
        };
        match keyword {
            b"v" => {
                let [x, y, z] = numbers::<3>(&mut words, "vertex", 3)?;
                self.vertices.push([x, y, z]);
            }
            b"vt" => {
                let [u, v] = numbers::<2>(&mut words, "texture coordinate", 1)?;
                self.uvs.push([u, v]);
            }
            b"vn" => {
                let n = numbers::<3>(&mut words, "normal", 3)?;
                self.normals.push(n);
            }
            b"f" => self.face(words)?,
            other => {
                let keyword = String::from_utf8_lossy(other);
                if !IGNORED_STATEMENTS.contains(&keyword.as_ref()) {
                    return Err(format!("unknown OBJ statement `{}`", shorten(&keyword)));
                }
            }
        }
        Ok(())
    }

    fn face<'a>(&mut self, words: impl Iterator<Item = &'a [u8]>) -> Result<(), String> {
        self.corners.clear();
        for word in words {
            let corner = self.corner(word)?;
            self.corners.push(corner);
        }
        if self.corners.len() < 3 {
            return Err(format!(
                "face has {} corners; a face needs at least 3",
                self.corners.len()
            ));
        }
        let first_face = self.faces.is_empty();
        let has_uvs = self.corners.iter().all(|c| c.vt.is_some());
        let has_normals = self.corners.iter().all(|c| c.vn.is_some());
        self.all_faces_have_uvs = has_uvs && (first_face || self.all_faces_have_uvs);
        self.all_faces_have_normals = has_normals && (first_face || self.all_faces_have_normals);
        for corner in &self.corners {
            let line = self.line;
            let bump = |max: &mut Option<(u32, usize)>, index: Option<u32>| {
                if let Some(i) = index
                    && max.is_none_or(|(m, _)| i > m)
                {
                    *max = Some((i, line));
                }
            };
            bump(&mut self.max_uv_index, corner.vt);
            bump(&mut self.max_normal_index, corner.vn);
        }
        let c = &self.corners;
        for k in 1..c.len() - 1 {
            let tri = [c[0], c[k], c[k + 1]];
            self.faces.push(tri.map(|c| c.v));
            if self.all_faces_have_uvs {
                self.uv_faces.push(tri.map(|c| c.vt.unwrap_or(0)));
            }
            if self.all_faces_have_normals {
                self.normal_faces.push(tri.map(|c| c.vn.unwrap_or(0)));
            }
            self.face_lines.push(self.line);
        }
        Ok(())
    }

    fn corner(&self, word: &[u8]) -> Result<Corner, String> {
        let text = std::str::from_utf8(word)
            .map_err(|_| format!("face corner `{}` is not text", lossy(word)))?;
        let mut parts = text.split('/');
        let v = parts.next().unwrap_or("");
        let vt = parts.next().filter(|s| !s.is_empty());
        let vn = parts.next().filter(|s| !s.is_empty());
        if parts.next().is_some() || v.is_empty() {
            return Err(format!(
                "face corner `{}` is not one of v, v/vt, v//vn, v/vt/vn",
                shorten(text)
            ));
        }
        Ok(Corner {
            v: resolve(v, self.vertices.len(), "vertex")?,
            vt: vt
                .map(|s| resolve(s, self.uvs.len(), "texture coordinate"))
                .transpose()?,
            vn: vn
                .map(|s| resolve(s, self.normals.len(), "normal"))
                .transpose()?,
        })
    }

    fn finish(self, path: &Path) -> Result<Mesh> {
        if self.vertices.is_empty() {
            return Err(MeshError::format(
                path,
                "no vertices (empty or not an OBJ file)",
            ));
        }
        if self.faces.is_empty() {
            return Err(MeshError::format(path, "no faces (a mesh needs triangles)"));
        }
        for (f, face) in self.faces.iter().enumerate() {
            if let Some(&bad) = face.iter().find(|&&i| i as usize >= self.vertices.len()) {
                return Err(out_of_range(
                    path,
                    self.face_lines[f],
                    "vertex",
                    bad,
                    self.vertices.len(),
                ));
            }
        }
        let attribute_limits = [
            (self.max_uv_index, self.uvs.len(), "texture coordinate"),
            (self.max_normal_index, self.normals.len(), "normal"),
        ];
        for (max, count, what) in attribute_limits {
            if let Some((index, line)) = max
                && index as usize >= count
            {
                return Err(out_of_range(path, line, what, index, count));
            }
        }
        let mesh = Mesh {
            vertices: self.vertices,
            faces: self.faces,
            uvs: self.all_faces_have_uvs.then_some(CornerAttribute {
                values: self.uvs,
                faces: self.uv_faces,
            }),
            normals: self.all_faces_have_normals.then_some(CornerAttribute {
                values: self.normals,
                faces: self.normal_faces,
            }),
        };
        mesh.validate().map_err(|e| e.in_file(path))?;
        Ok(mesh)
    }
}

fn out_of_range(path: &Path, line: usize, what: &str, index: u32, count: usize) -> MeshError {
    MeshError::parse(
        path,
        line,
        format!(
            "face references {what} {} but the file has only {count}",
            u64::from(index) + 1
        ),
    )
}

/// Reads up to `N` numbers (at least `required`), ignoring further ones; missing optional
/// components are 0. Non-finite values are rejected here so the error has a line number.
fn numbers<'a, const N: usize>(
    words: &mut impl Iterator<Item = &'a [u8]>,
    what: &str,
    required: usize,
) -> Result<[f32; N], String> {
    let mut out = [0f32; N];
    let mut count = 0;
    for word in words {
        let text = std::str::from_utf8(word).ok();
        let value: f32 = text
            .and_then(|t| t.parse().ok())
            .ok_or_else(|| format!("{what} component `{}` is not a number", lossy(word)))?;
        if !value.is_finite() {
            return Err(format!(
                "{what} component `{}` is not a finite number",
                lossy(word)
            ));
        }
        if count < N {
            out[count] = value;
        }
        count += 1;
    }
    if count < required {
        return Err(format!(
            "{what} has {count} components; expected {required}"
        ));
    }
    Ok(out)
}

/// Resolves a 1-based or negative (relative to the `defined` elements so far) index to a
/// 0-based one. Positive indices are range-checked later, negative ones here.
fn resolve(text: &str, defined: usize, what: &str) -> Result<u32, String> {
    let index: i64 = text
        .parse()
        .map_err(|_| format!("{what} index `{}` is not an integer", shorten(text)))?;
    if index > 0 {
        u32::try_from(index - 1).map_err(|_| format!("{what} index {index} is too large"))
    } else if index < 0 {
        let resolved = defined as i64 + index;
        if resolved < 0 {
            return Err(format!(
                "relative {what} index {index} reaches before the first {what} \
                 ({defined} defined so far)"
            ));
        }
        Ok(resolved as u32)
    } else {
        Err(format!(
            "{what} index 0 is invalid (OBJ indices start at 1)"
        ))
    }
}

fn lossy(bytes: &[u8]) -> String {
    shorten(&String::from_utf8_lossy(bytes)).to_string()
}

/// Keeps error lines short when the input is binary garbage.
fn shorten(text: &str) -> String {
    const MAX: usize = 40;
    let clean: String = text
        .chars()
        .map(|c| if c.is_control() { '?' } else { c })
        .collect();
    if clean.chars().count() > MAX {
        format!("{}...", clean.chars().take(MAX).collect::<String>())
    } else {
        clean
    }
}

/// Writes `mesh` as OBJ, atomically. Vertices keep their order; UVs and normals are
/// written when present. Coordinates use Rust's shortest round-trip formatting, so a read
/// gives back the same f32 values.
pub fn write_obj(mesh: &Mesh, path: &Path) -> Result<()> {
    mesh.validate().map_err(|e| e.in_file(path))?;
    write_atomically(path, |w| write_obj_to(mesh, w)).map_err(|source| MeshError::io(path, source))
}

/// Writes `mesh` as OBJ text to `w` (no validation; see [`write_obj`]).
pub fn write_obj_to(mesh: &Mesh, w: &mut impl Write) -> std::io::Result<()> {
    writeln!(w, "# written by hava-mesh")?;
    writeln!(
        w,
        "# {} vertices, {} triangles",
        mesh.vertices.len(),
        mesh.faces.len()
    )?;
    for [x, y, z] in &mesh.vertices {
        writeln!(w, "v {x} {y} {z}")?;
    }
    if let Some(uvs) = &mesh.uvs {
        for [u, v] in &uvs.values {
            writeln!(w, "vt {u} {v}")?;
        }
    }
    if let Some(normals) = &mesh.normals {
        for [x, y, z] in &normals.values {
            writeln!(w, "vn {x} {y} {z}")?;
        }
    }
    for (f, face) in mesh.faces.iter().enumerate() {
        w.write_all(b"f")?;
        for (k, &index) in face.iter().enumerate() {
            let v = u64::from(index) + 1;
            let vt = mesh.uvs.as_ref().map(|a| a.faces[f][k] as u64 + 1);
            let vn = mesh.normals.as_ref().map(|a| a.faces[f][k] as u64 + 1);
            match (vt, vn) {
                (None, None) => write!(w, " {v}")?,
                (Some(t), None) => write!(w, " {v}/{t}")?,
                (None, Some(n)) => write!(w, " {v}//{n}")?,
                (Some(t), Some(n)) => write!(w, " {v}/{t}/{n}")?,
            }
        }
        w.write_all(b"\n")?;
    }
    Ok(())
}
