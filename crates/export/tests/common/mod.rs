//! Shared test material: a small procedural "head" (a UV sphere with a texture seam, in
//! metres) animated by smooth face-like deformations plus a little per-vertex detail, a head
//! pose with a neck falloff, and a minimal GLB reader used to check what the exporter wrote
//! independently of the code that wrote it.

#![allow(dead_code)]

use std::path::Path;

use hava_export::{HeadPose, InMemoryFrames};
use hava_mesh::{CornerAttribute, Mesh};
use hava_pose::{HeightFalloff, PoseTrack, default_pivot};

/// A latitude-longitude sphere of radius 0.1 m: `rings` x `segments` vertices plus poles,
/// with a UV seam where the longitude wraps (the seam's vertices get two UVs).
pub fn sphere(rings: usize, segments: usize, with_uvs: bool) -> Mesh {
    let mut vertices = vec![[0.0f32, 0.1, 0.0]];
    for r in 1..=rings {
        let theta = std::f64::consts::PI * r as f64 / (rings + 1) as f64;
        for s in 0..segments {
            let phi = 2.0 * std::f64::consts::PI * s as f64 / segments as f64;
            vertices.push([
                (0.1 * theta.sin() * phi.cos()) as f32,
                (0.1 * theta.cos()) as f32,
                (0.1 * theta.sin() * phi.sin()) as f32,
            ]);
        }
    }
    vertices.push([0.0, -0.1, 0.0]);
    let south = (vertices.len() - 1) as u32;
    let ring = |r: usize, s: usize| (1 + (r - 1) * segments + s % segments) as u32;
    // UV grid: (segments + 1) columns so the seam column is duplicated; poles get one UV each.
    let uv_index = |r: usize, s: usize| (1 + (r - 1) * (segments + 1) + s) as u32;
    let mut uv_values = vec![[0.5f32, 1.0]];
    for r in 1..=rings {
        for s in 0..=segments {
            uv_values.push([
                s as f32 / segments as f32,
                1.0 - r as f32 / (rings + 1) as f32,
            ]);
        }
    }
    uv_values.push([0.5, 0.0]);
    let south_uv = (uv_values.len() - 1) as u32;
    let mut faces = Vec::new();
    let mut uv_faces = Vec::new();
    for s in 0..segments {
        faces.push([0, ring(1, s + 1), ring(1, s)]);
        uv_faces.push([0, uv_index(1, s + 1), uv_index(1, s)]);
        faces.push([south, ring(rings, s), ring(rings, s + 1)]);
        uv_faces.push([south_uv, uv_index(rings, s), uv_index(rings, s + 1)]);
    }
    for r in 1..rings {
        for s in 0..segments {
            let (a, b, c, d) = (
                ring(r, s),
                ring(r, s + 1),
                ring(r + 1, s),
                ring(r + 1, s + 1),
            );
            faces.push([a, b, d]);
            faces.push([a, d, c]);
            let (ta, tb, tc, td) = (
                uv_index(r, s),
                uv_index(r, s + 1),
                uv_index(r + 1, s),
                uv_index(r + 1, s + 1),
            );
            uv_faces.push([ta, tb, td]);
            uv_faces.push([ta, td, tc]);
        }
    }
    let mut mesh = Mesh::new(vertices, faces).unwrap();
    if with_uvs {
        mesh.uvs = Some(CornerAttribute {
            values: uv_values,
            faces: uv_faces,
        });
        mesh.validate().unwrap();
    }
    mesh
}

/// Deterministic pseudo-random numbers in [-1, 1).
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// `frames` frames of face motion on `template`: a jaw-like opening of the lower half, a
/// lip-like pucker in front, a brow raise, and per-vertex detail of `detail_m` metres that
/// follows its own slow random walk (so the motion is not exactly low rank).
pub fn face_motion(template: &Mesh, frames: usize, detail_m: f64, seed: u64) -> InMemoryFrames {
    let mut rng = Rng(seed);
    let n = template.num_vertices();
    let detail_dirs: Vec<[f64; 3]> = (0..n)
        .map(|_| [rng.next(), rng.next(), rng.next()])
        .collect();
    let mut out = Vec::with_capacity(frames * n);
    for t in 0..frames {
        let time = t as f64 / 60.0;
        let jaw = 0.5 + 0.5 * (7.0 * time).sin();
        let pucker = (3.1 * time).sin();
        let brow = (1.3 * time + 0.5).sin().max(0.0);
        let detail = detail_m * (0.9 * time + 0.3).sin();
        let detail2 = detail_m * (2.3 * time).cos();
        for (v, p) in template.vertices.iter().enumerate() {
            let [x, y, z] = p.map(f64::from);
            let lower = (-y / 0.1).max(0.0);
            let front = (z / 0.1).max(0.0);
            let upper = (y / 0.1).max(0.0);
            let d = detail_dirs[v];
            let q = [
                x - 0.01 * pucker * front * x / 0.1 + detail * d[0],
                y - 0.012 * jaw * lower + 0.004 * brow * upper * front + detail * d[1],
                z + 0.006 * pucker * front + detail2 * d[2],
            ];
            out.push(q.map(|c| c as f32));
        }
    }
    InMemoryFrames::new(out, n).unwrap()
}

/// A nodding and turning head pose at `fps` about the default pivot, with the default
/// neck falloff (or rigid when `weighted` is false).
pub fn head_pose(template: &Mesh, frames: usize, fps: f64, weighted: bool) -> HeadPose {
    let rotvecs: Vec<[f64; 3]> = (0..frames)
        .map(|t| {
            let time = t as f64 / fps;
            [
                0.15 * (1.7 * time).sin(),
                0.25 * (0.8 * time).sin(),
                0.05 * (2.9 * time).cos(),
            ]
        })
        .collect();
    let pivot = default_pivot(&template.vertices).unwrap();
    let weights = weighted.then(|| {
        HeightFalloff::for_mesh(&template.vertices, pivot)
            .unwrap()
            .weights(&template.vertices)
            .unwrap()
    });
    HeadPose {
        track: PoseTrack::new(rotvecs, fps).unwrap(),
        pivot,
        weights,
    }
}

/// A GLB file split into its JSON and binary chunk, read without any glTF library.
pub struct Glb {
    pub json: serde_json::Value,
    pub bin: Vec<u8>,
}

impl Glb {
    pub fn read(path: &std::path::Path) -> Glb {
        let bytes = std::fs::read(path).unwrap();
        assert_eq!(&bytes[0..4], b"glTF", "GLB magic");
        let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap()) as usize;
        assert_eq!(u32_at(4), 2, "GLB version");
        assert_eq!(u32_at(8), bytes.len(), "GLB total length");
        let json_len = u32_at(12);
        assert_eq!(&bytes[16..20], b"JSON");
        assert_eq!(json_len % 4, 0, "JSON chunk padded to 4 bytes");
        let json = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
        let bin_start = 20 + json_len;
        let bin_len = u32_at(bin_start);
        assert_eq!(&bytes[bin_start + 4..bin_start + 8], b"BIN\0");
        assert_eq!(bin_len % 4, 0, "BIN chunk padded to 4 bytes");
        let bin = bytes[bin_start + 8..bin_start + 8 + bin_len].to_vec();
        assert_eq!(bin_start + 8 + bin_len, bytes.len());
        Glb { json, bin }
    }

    fn accessor_bytes(&self, index: usize) -> (&serde_json::Value, &[u8]) {
        let accessor = &self.json["accessors"][index];
        let view = &self.json["bufferViews"][accessor["bufferView"].as_u64().unwrap() as usize];
        let start = view["byteOffset"].as_u64().unwrap_or(0) as usize
            + accessor["byteOffset"].as_u64().unwrap_or(0) as usize;
        let len = view["byteLength"].as_u64().unwrap() as usize;
        (accessor, &self.bin[start..start + len])
    }

    /// The bytes of buffer view `view` from `offset`.
    fn view_bytes(&self, view: u64, offset: u64) -> &[u8] {
        let view = &self.json["bufferViews"][view as usize];
        let start = (view["byteOffset"].as_u64().unwrap_or(0) + offset) as usize;
        let end = view["byteOffset"].as_u64().unwrap_or(0) as usize
            + view["byteLength"].as_u64().unwrap() as usize;
        &self.bin[start..end]
    }

    /// Float accessor values, flattened, as glTF defines them: the buffer view's data (zeros
    /// without one), then a sparse accessor's entries substituted at their indices.
    pub fn floats(&self, index: usize) -> Vec<f32> {
        let accessor = &self.json["accessors"][index];
        assert_eq!(accessor["componentType"], 5126);
        let width = match accessor["type"].as_str().unwrap() {
            "SCALAR" => 1,
            "VEC2" => 2,
            "VEC3" => 3,
            "VEC4" => 4,
            other => panic!("unexpected accessor type {other}"),
        };
        let count = accessor["count"].as_u64().unwrap() as usize * width;
        let floats = |bytes: &[u8], n: usize| -> Vec<f32> {
            bytes[..n * 4]
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
                .collect()
        };
        let mut values = match accessor["bufferView"].as_u64() {
            Some(_) => floats(self.accessor_bytes(index).1, count),
            None => vec![0.0; count],
        };
        let sparse = &accessor["sparse"];
        if !sparse.is_null() {
            let n = sparse["count"].as_u64().unwrap() as usize;
            let at = |v: &serde_json::Value| {
                self.view_bytes(
                    v["bufferView"].as_u64().unwrap(),
                    v["byteOffset"].as_u64().unwrap_or(0),
                )
            };
            let index_bytes = at(&sparse["indices"]);
            let indices: Vec<usize> = match sparse["indices"]["componentType"].as_u64().unwrap() {
                5123 => index_bytes[..n * 2]
                    .chunks_exact(2)
                    .map(|b| usize::from(u16::from_le_bytes([b[0], b[1]])))
                    .collect(),
                5125 => index_bytes[..n * 4]
                    .chunks_exact(4)
                    .map(|b| u32::from_le_bytes(b.try_into().unwrap()) as usize)
                    .collect(),
                other => panic!("unexpected sparse index type {other}"),
            };
            let entries = floats(at(&sparse["values"]), n * width);
            for (k, &i) in indices.iter().enumerate() {
                values[i * width..(i + 1) * width]
                    .copy_from_slice(&entries[k * width..(k + 1) * width]);
            }
        }
        values
    }

    /// Index accessor values (u16 or u32).
    pub fn indices(&self, index: usize) -> Vec<u32> {
        let (accessor, bytes) = self.accessor_bytes(index);
        let count = accessor["count"].as_u64().unwrap() as usize;
        match accessor["componentType"].as_u64().unwrap() {
            5123 => bytes[..count * 2]
                .chunks_exact(2)
                .map(|b| u32::from(u16::from_le_bytes([b[0], b[1]])))
                .collect(),
            5125 => bytes[..count * 4]
                .chunks_exact(4)
                .map(|b| u32::from_le_bytes(b.try_into().unwrap()))
                .collect(),
            other => panic!("unexpected index component type {other}"),
        }
    }

    /// The node whose `name` is `name`, with its index.
    pub fn node(&self, name: &str) -> (usize, &serde_json::Value) {
        self.json["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .enumerate()
            .find(|(_, n)| n["name"] == name)
            .unwrap_or_else(|| panic!("no node named {name}"))
    }

    /// Output accessor of the animation channel targeting `node` / `path`, if any.
    pub fn channel_output(&self, node: usize, path: &str) -> Option<(usize, usize)> {
        let animation = &self.json["animations"][0];
        let channel = animation["channels"]
            .as_array()?
            .iter()
            .find(|c| c["target"]["node"] == node && c["target"]["path"] == path)?;
        let sampler = &animation["samplers"][channel["sampler"].as_u64()? as usize];
        assert_eq!(sampler["interpolation"], "LINEAR");
        Some((
            sampler["input"].as_u64()? as usize,
            sampler["output"].as_u64()? as usize,
        ))
    }
}

/// Rotates `v` by the unit quaternion `q = [x, y, z, w]`.
pub fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [x, y, z, w] = q;
    // v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z).
    let u = [x, y, z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let uv = cross(u, v);
    let uuv = cross(u, uv);
    [0, 1, 2].map(|i| v[i] + 2.0 * (w * uv[i] + uuv[i]))
}

/// Runs the Khronos validator on `path` (0 errors, 0 warnings); skips loudly when it is not
/// installed.
pub fn validate_or_skip(path: &Path) {
    hava_testkit::validate_gltf(path);
}
