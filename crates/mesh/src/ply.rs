//! Stanford PLY reader and writer (ascii, binary little endian, binary big endian) that
//! keeps the file's vertex order.
//!
//! Read: the `vertex` element's `x`, `y`, `z` (any scalar type; float or double in
//! practice) and the `face` element's `vertex_indices` (or `vertex_index`) list with any
//! integer count and index types; every other property and element is skipped by its
//! declared type. Polygons are fan-triangulated. Hand-written so that nothing is allocated
//! from a header's counts before the file's length confirms them: a header claiming 10^12
//! vertices fails at once with a clear message.
//!
//! Write: positions and triangles only (`float x y z`, `list uchar int vertex_indices`);
//! UVs and normals are not written.

use std::io::Write;
use std::path::Path;

use crate::Mesh;
use crate::error::{MeshError, Result};
use hava_io::atomic::write_atomically;

/// PLY body encodings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyEncoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

impl PlyEncoding {
    fn header_name(self) -> &'static str {
        match self {
            Self::Ascii => "ascii",
            Self::BinaryLittleEndian => "binary_little_endian",
            Self::BinaryBigEndian => "binary_big_endian",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ScalarType {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl ScalarType {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Self::F32 | Self::F64)
    }
}

#[derive(Debug, Clone)]
enum PropertyKind {
    Scalar(ScalarType),
    List { count: ScalarType, item: ScalarType },
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    kind: PropertyKind,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: u64,
    properties: Vec<Property>,
    /// Header line that declared it, for errors.
    line: usize,
}

impl Element {
    /// Fewest bytes one entry can take in a binary body (lists with zero items).
    fn min_binary_size(&self) -> u64 {
        self.properties
            .iter()
            .map(|p| match p.kind {
                PropertyKind::Scalar(t) => t.size() as u64,
                PropertyKind::List { count, .. } => count.size() as u64,
            })
            .sum()
    }
}

struct Header {
    encoding: PlyEncoding,
    elements: Vec<Element>,
    /// Byte offset of the body.
    body_start: usize,
    /// Number of header lines (ascii body line numbers continue from here).
    lines: usize,
}

/// Reads a PLY file (see the module docs), validated.
pub fn read_ply(path: &Path) -> Result<Mesh> {
    let bytes = std::fs::read(path).map_err(|e| MeshError::io(path, e))?;
    parse_ply(&bytes, path)
}

/// Parses PLY bytes; `path` only names the source in errors.
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let header = parse_header(bytes, path)?;
    let body = &bytes[header.body_start..];
    check_counts_fit(&header, body.len() as u64, path)?;
    let mut source: Box<dyn ValueSource> = match header.encoding {
        PlyEncoding::Ascii => Box::new(AsciiSource::new(body, header.lines)),
        PlyEncoding::BinaryLittleEndian => Box::new(BinarySource::new(body, false)),
        PlyEncoding::BinaryBigEndian => Box::new(BinarySource::new(body, true)),
    };
    let vertex_element = header.elements.iter().find(|e| e.name == "vertex");
    let Some(vertex_element) = vertex_element else {
        return Err(MeshError::format(path, "no `vertex` element in the header"));
    };
    let num_vertices = vertex_element.count;
    let Some(face_element) = header.elements.iter().find(|e| e.name == "face") else {
        return Err(MeshError::format(
            path,
            "no `face` element in the header (a mesh needs triangles)",
        ));
    };
    let coordinate_slots = coordinate_slots(vertex_element, path)?;
    let index_slot = index_slot(face_element, path)?;

    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    let mut polygon = Vec::new();
    let mut seen_vertex = false;
    let mut seen_face = false;
    for element in &header.elements {
        let is_vertex = element.name == "vertex" && !seen_vertex;
        let is_face = element.name == "face" && !seen_face;
        seen_vertex |= is_vertex;
        seen_face |= is_face;
        let context = |k: u64, message: String| {
            MeshError::format(
                path,
                format!("{} {k} of {}: {message}", element.name, element.count),
            )
        };
        if is_vertex {
            // Bounded by check_counts_fit: at most one vertex per byte of body.
            vertices.reserve_exact(element.count as usize);
        }
        for k in 0..element.count {
            let mut position = [0f32; 3];
            for (p, property) in element.properties.iter().enumerate() {
                match property.kind {
                    PropertyKind::Scalar(t) if is_vertex => {
                        let value = source.real(t).map_err(|m| context(k, m))?;
                        if let Some(axis) = coordinate_slots.iter().position(|&s| s == p) {
                            position[axis] = value as f32;
                        }
                    }
                    PropertyKind::Scalar(t) => source.skip(t, 1).map_err(|m| context(k, m))?,
                    PropertyKind::List { count, item } => {
                        let n = source.integer(count).map_err(|m| context(k, m))?;
                        if n < 0 {
                            return Err(context(k, format!("negative list length {n}")));
                        }
                        let n = n as u64;
                        if is_face && p == index_slot {
                            polygon.clear();
                            for _ in 0..n {
                                let index = source.integer(item).map_err(|m| context(k, m))?;
                                if index < 0 || index as u64 >= num_vertices {
                                    return Err(context(
                                        k,
                                        format!(
                                            "references vertex {index}, but the file has \
                                             {num_vertices} vertices"
                                        ),
                                    ));
                                }
                                polygon.push(index as u32);
                            }
                            if polygon.len() < 3 {
                                return Err(context(
                                    k,
                                    format!("has {n} vertices; a face needs at least 3"),
                                ));
                            }
                            for j in 1..polygon.len() - 1 {
                                faces.push([polygon[0], polygon[j], polygon[j + 1]]);
                            }
                        } else {
                            source.skip(item, n).map_err(|m| context(k, m))?;
                        }
                    }
                }
            }
            if is_vertex {
                if let Some(axis) = position.iter().position(|c| !c.is_finite()) {
                    return Err(context(
                        k,
                        format!(
                            "coordinate {} is not a finite 32-bit float ({:?})",
                            ["x", "y", "z"][axis],
                            position
                        ),
                    ));
                }
                vertices.push(position);
            }
        }
    }
    if vertices.is_empty() {
        return Err(MeshError::format(path, "no vertices"));
    }
    if faces.is_empty() {
        return Err(MeshError::format(path, "no faces (a mesh needs triangles)"));
    }
    let mesh = Mesh {
        vertices,
        faces,
        uvs: None,
        normals: None,
    };
    mesh.validate().map_err(|e| e.in_file(path))?;
    Ok(mesh)
}

/// Positions of x, y, z among the vertex element's properties.
fn coordinate_slots(vertex: &Element, path: &Path) -> Result<[usize; 3]> {
    let mut slots = [0; 3];
    for (axis, name) in ["x", "y", "z"].into_iter().enumerate() {
        let slot = vertex.properties.iter().position(|p| p.name == name);
        match slot.map(|s| (s, &vertex.properties[s].kind)) {
            Some((s, PropertyKind::Scalar(_))) => slots[axis] = s,
            Some(_) => {
                return Err(MeshError::parse(
                    path,
                    vertex.line,
                    format!("vertex property `{name}` is a list; expected a number"),
                ));
            }
            None => {
                return Err(MeshError::parse(
                    path,
                    vertex.line,
                    format!("element `vertex` has no property `{name}`"),
                ));
            }
        }
    }
    Ok(slots)
}

/// Position of the vertex index list among the face element's properties.
fn index_slot(face: &Element, path: &Path) -> Result<usize> {
    let slot = face
        .properties
        .iter()
        .position(|p| p.name == "vertex_indices" || p.name == "vertex_index");
    match slot.map(|s| (s, &face.properties[s].kind)) {
        Some((s, PropertyKind::List { item, count }))
            if item.is_integer() && count.is_integer() =>
        {
            Ok(s)
        }
        Some(_) => Err(MeshError::parse(
            path,
            face.line,
            "face property `vertex_indices` must be a list of integers",
        )),
        None => Err(MeshError::parse(
            path,
            face.line,
            "element `face` has no list property `vertex_indices` or `vertex_index`",
        )),
    }
}

/// Rejects headers whose counts cannot fit the body, before anything is allocated from
/// them (binary: the fewest bytes each entry can take; ascii: at least two bytes, a digit
/// and a separator, per value).
fn check_counts_fit(header: &Header, body_len: u64, path: &Path) -> Result<()> {
    let mut needed: u64 = 0;
    for element in &header.elements {
        let per_entry = match header.encoding {
            PlyEncoding::Ascii => element.properties.len() as u64 * 2,
            _ => element.min_binary_size(),
        };
        if per_entry == 0 && element.count > 0 {
            return Err(MeshError::parse(
                path,
                element.line,
                format!("element `{}` has no properties", element.name),
            ));
        }
        needed = element
            .count
            .checked_mul(per_entry)
            .and_then(|n| n.checked_add(needed))
            .unwrap_or(u64::MAX);
        // The last ascii value needs no separator.
        let allowance = u64::from(header.encoding == PlyEncoding::Ascii);
        if needed > body_len + allowance {
            return Err(MeshError::format(
                path,
                format!(
                    "header declares {} `{}` entries (line {}), which need at least {} bytes, \
                     but only {body_len} bytes follow the header (truncated or corrupt file)",
                    element.count,
                    element.name,
                    element.line,
                    if needed == u64::MAX {
                        "2^64".to_string()
                    } else {
                        needed.to_string()
                    }
                ),
            ));
        }
    }
    Ok(())
}

fn parse_header(bytes: &[u8], path: &Path) -> Result<Header> {
    if bytes.is_empty() {
        return Err(MeshError::format(path, "empty file"));
    }
    let mut offset = 0;
    let mut line_number = 0;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some(len) = bytes[offset..].iter().position(|&b| b == b'\n') else {
            return Err(if line_number == 0 {
                MeshError::format(path, "not a PLY file (does not start with a `ply` line)")
            } else {
                MeshError::format(
                    path,
                    "header has no `end_header` line (truncated or corrupt)",
                )
            });
        };
        let raw = &bytes[offset..offset + len];
        offset += len + 1;
        line_number += 1;
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        let err = |message: String| MeshError::parse(path, line_number, message);
        let Ok(line) = std::str::from_utf8(raw) else {
            return Err(if line_number == 1 {
                MeshError::format(path, "not a PLY file (does not start with a `ply` line)")
            } else {
                err("header line is not text".to_string())
            });
        };
        if line_number == 1 {
            if line.trim() != "ply" {
                return Err(MeshError::format(
                    path,
                    "not a PLY file (does not start with a `ply` line)",
                ));
            }
            continue;
        }
        let mut words = line.split_ascii_whitespace();
        match words.next() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                let name = words.next().unwrap_or("");
                encoding = Some(match name {
                    "ascii" => PlyEncoding::Ascii,
                    "binary_little_endian" => PlyEncoding::BinaryLittleEndian,
                    "binary_big_endian" => PlyEncoding::BinaryBigEndian,
                    _ => return Err(err(format!("unknown PLY format `{}`", short(name)))),
                });
                let version = words.next().unwrap_or("");
                if version != "1.0" {
                    return Err(err(format!(
                        "unsupported PLY version `{}` (expected 1.0)",
                        short(version)
                    )));
                }
            }
            Some("element") => {
                let (Some(name), Some(count), None) = (words.next(), words.next(), words.next())
                else {
                    return Err(err("expected `element <name> <count>`".to_string()));
                };
                let count: u64 = count.parse().map_err(|_| {
                    err(format!(
                        "element count `{}` is not a non-negative integer",
                        short(count)
                    ))
                })?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                    line: line_number,
                });
            }
            Some("property") => {
                let Some(element) = elements.last_mut() else {
                    return Err(err("`property` before any `element`".to_string()));
                };
                let words: Vec<&str> = words.collect();
                let scalar = |name: &str| {
                    ScalarType::parse(name)
                        .ok_or_else(|| err(format!("unknown property type `{}`", short(name))))
                };
                let property = match words.as_slice() {
                    ["list", count, item, name] => {
                        let count = scalar(count)?;
                        if !count.is_integer() {
                            return Err(err("list length type must be an integer".to_string()));
                        }
                        Property {
                            name: name.to_string(),
                            kind: PropertyKind::List {
                                count,
                                item: scalar(item)?,
                            },
                        }
                    }
                    [kind, name] => Property {
                        name: name.to_string(),
                        kind: PropertyKind::Scalar(scalar(kind)?),
                    },
                    _ => {
                        return Err(err("expected `property <type> <name>` or \
                             `property list <count type> <item type> <name>`"
                            .to_string()));
                    }
                };
                element.properties.push(property);
            }
            Some("end_header") => break,
            Some(other) => {
                return Err(err(format!("unknown header keyword `{}`", short(other))));
            }
        }
    }
    let Some(encoding) = encoding else {
        return Err(MeshError::format(path, "header has no `format` line"));
    };
    Ok(Header {
        encoding,
        elements,
        body_start: offset,
        lines: line_number,
    })
}

fn short(text: &str) -> String {
    const MAX: usize = 40;
    let clean: String = text
        .chars()
        .take(MAX)
        .map(|c| if c.is_control() { '?' } else { c })
        .collect();
    if text.chars().count() > MAX {
        format!("{clean}...")
    } else {
        clean
    }
}

/// Typed values from a PLY body; errors are messages the caller puts in context.
trait ValueSource {
    /// Any scalar as f64.
    fn real(&mut self, t: ScalarType) -> Result<f64, String>;
    /// An integer-typed scalar (list lengths and indices).
    fn integer(&mut self, t: ScalarType) -> Result<i64, String>;
    /// Skips `n` values of type `t`.
    fn skip(&mut self, t: ScalarType, n: u64) -> Result<(), String>;
}

struct BinarySource<'a> {
    body: &'a [u8],
    position: usize,
    big_endian: bool,
}

impl<'a> BinarySource<'a> {
    fn new(body: &'a [u8], big_endian: bool) -> Self {
        Self {
            body,
            position: 0,
            big_endian,
        }
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], String> {
        let end = self.position + N;
        let Some(slice) = self.body.get(self.position..end) else {
            return Err(self.truncated());
        };
        self.position = end;
        let mut out = [0; N];
        out.copy_from_slice(slice);
        if self.big_endian {
            out.reverse();
        }
        Ok(out)
    }

    fn truncated(&self) -> String {
        format!(
            "file ends {} bytes into the body (truncated)",
            self.body.len()
        )
    }
}

impl ValueSource for BinarySource<'_> {
    fn real(&mut self, t: ScalarType) -> Result<f64, String> {
        // Bytes were reversed to little endian in `take` for big-endian files.
        Ok(match t {
            ScalarType::I8 => f64::from(i8::from_le_bytes(self.take()?)),
            ScalarType::U8 => f64::from(u8::from_le_bytes(self.take()?)),
            ScalarType::I16 => f64::from(i16::from_le_bytes(self.take()?)),
            ScalarType::U16 => f64::from(u16::from_le_bytes(self.take()?)),
            ScalarType::I32 => f64::from(i32::from_le_bytes(self.take()?)),
            ScalarType::U32 => f64::from(u32::from_le_bytes(self.take()?)),
            ScalarType::F32 => f64::from(f32::from_le_bytes(self.take()?)),
            ScalarType::F64 => f64::from_le_bytes(self.take()?),
        })
    }

    fn integer(&mut self, t: ScalarType) -> Result<i64, String> {
        Ok(match t {
            ScalarType::I8 => i64::from(i8::from_le_bytes(self.take()?)),
            ScalarType::U8 => i64::from(u8::from_le_bytes(self.take()?)),
            ScalarType::I16 => i64::from(i16::from_le_bytes(self.take()?)),
            ScalarType::U16 => i64::from(u16::from_le_bytes(self.take()?)),
            ScalarType::I32 => i64::from(i32::from_le_bytes(self.take()?)),
            ScalarType::U32 => i64::from(u32::from_le_bytes(self.take()?)),
            ScalarType::F32 | ScalarType::F64 => {
                return Err("expected an integer type".to_string());
            }
        })
    }

    fn skip(&mut self, t: ScalarType, n: u64) -> Result<(), String> {
        let remaining = (self.body.len() - self.position) as u64;
        match n.checked_mul(t.size() as u64) {
            Some(bytes) if bytes <= remaining => {
                self.position += bytes as usize;
                Ok(())
            }
            _ => Err(self.truncated()),
        }
    }
}

struct AsciiSource<'a> {
    body: &'a [u8],
    position: usize,
    line: usize,
}

impl<'a> AsciiSource<'a> {
    fn new(body: &'a [u8], header_lines: usize) -> Self {
        Self {
            body,
            position: 0,
            line: header_lines + 1,
        }
    }

    fn token(&mut self) -> Result<&'a str, String> {
        while let Some(&b) = self.body.get(self.position) {
            if !b.is_ascii_whitespace() {
                break;
            }
            if b == b'\n' {
                self.line += 1;
            }
            self.position += 1;
        }
        let start = self.position;
        while self
            .body
            .get(self.position)
            .is_some_and(|b| !b.is_ascii_whitespace())
        {
            self.position += 1;
        }
        if start == self.position {
            return Err(format!("file ends at line {} (truncated)", self.line));
        }
        let bytes = &self.body[start..self.position];
        std::str::from_utf8(bytes).map_err(|_| format!("line {}: value is not text", self.line))
    }
}

impl ValueSource for AsciiSource<'_> {
    fn real(&mut self, _t: ScalarType) -> Result<f64, String> {
        let token = self.token()?;
        token
            .parse()
            .map_err(|_| format!("line {}: `{}` is not a number", self.line, short(token)))
    }

    fn integer(&mut self, t: ScalarType) -> Result<i64, String> {
        if !t.is_integer() {
            return Err("expected an integer type".to_string());
        }
        let token = self.token()?;
        token
            .parse()
            .map_err(|_| format!("line {}: `{}` is not an integer", self.line, short(token)))
    }

    fn skip(&mut self, _t: ScalarType, n: u64) -> Result<(), String> {
        for _ in 0..n {
            self.token()?;
        }
        Ok(())
    }
}

/// Writes `mesh` as PLY in `encoding`, atomically.
pub fn write_ply(mesh: &Mesh, path: &Path, encoding: PlyEncoding) -> Result<()> {
    mesh.validate().map_err(|e| e.in_file(path))?;
    if mesh.vertices.len() > i32::MAX as usize {
        return Err(MeshError::format(
            path,
            "too many vertices for PLY `int` vertex indices",
        ));
    }
    write_atomically(path, |w| write_ply_to(mesh, w, encoding))
        .map_err(|source| MeshError::io(path, source))
}

/// Writes `mesh` as PLY to `w` (no validation; see [`write_ply`]).
pub fn write_ply_to(mesh: &Mesh, w: &mut impl Write, encoding: PlyEncoding) -> std::io::Result<()> {
    write!(
        w,
        "ply\nformat {} 1.0\ncomment written by hava-mesh\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        encoding.header_name(),
        mesh.vertices.len(),
        mesh.faces.len()
    )?;
    match encoding {
        PlyEncoding::Ascii => {
            for [x, y, z] in &mesh.vertices {
                writeln!(w, "{x} {y} {z}")?;
            }
            for [a, b, c] in &mesh.faces {
                writeln!(w, "3 {a} {b} {c}")?;
            }
        }
        PlyEncoding::BinaryLittleEndian | PlyEncoding::BinaryBigEndian => {
            let big = encoding == PlyEncoding::BinaryBigEndian;
            let mut buffer = Vec::with_capacity(16);
            for vertex in &mesh.vertices {
                buffer.clear();
                for c in vertex {
                    buffer.extend(if big {
                        c.to_be_bytes()
                    } else {
                        c.to_le_bytes()
                    });
                }
                w.write_all(&buffer)?;
            }
            for face in &mesh.faces {
                buffer.clear();
                buffer.push(3u8);
                for &i in face {
                    let i = i as i32;
                    buffer.extend(if big {
                        i.to_be_bytes()
                    } else {
                        i.to_le_bytes()
                    });
                }
                w.write_all(&buffer)?;
            }
        }
    }
    Ok(())
}
