//! Meshes for the benchmarks and the engine's tests: the FLAME template from the shared
//! assets when it is there, otherwise a generated triangulated grid with the same vertex
//! count.

use std::path::{Path, PathBuf};

use crate::error::Result;

/// Vertex count of FLAME (and VOCASET) meshes.
pub const FLAME_VERTICES: usize = 5023;
/// Vertex count of MediaPipe's canonical face mesh, the project's default face.
pub const FACE_VERTICES: usize = 468;

/// A template for the engine: vertices `(N, 3)` row-major and CSR neighbour lists (the
/// parts of [`hava_mesh::Csr`] the engine's constructors take).
#[derive(Debug, Clone)]
pub struct Template {
    /// Where it came from: a file path or `generated grid`.
    pub source: String,
    pub vertices: Vec<f32>,
    pub offsets: Vec<u32>,
    pub indices: Vec<u32>,
}

impl Template {
    pub fn vertex_count(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Reads an OBJ or PLY mesh and builds its neighbour lists.
    pub fn load(path: &Path) -> Result<Self> {
        let mesh = hava_mesh::Mesh::load(path)?;
        Self::from_mesh(&mesh, path.display().to_string())
    }

    pub fn from_mesh(mesh: &hava_mesh::Mesh, source: String) -> Result<Self> {
        let csr = mesh.neighbours()?;
        Ok(Self {
            source,
            vertices: mesh.vertices.iter().flatten().copied().collect(),
            offsets: csr.offsets,
            indices: csr.indices,
        })
    }

    /// A triangulated grid of `vertex_count` vertices in rows of about sqrt(N) (the last
    /// row may be partial): every vertex has mesh-like degree (up to 6).
    pub fn grid(vertex_count: usize) -> Result<Self> {
        let width = ((vertex_count as f64).sqrt().ceil() as usize).max(2);
        let mut vertices = Vec::with_capacity(vertex_count);
        for i in 0..vertex_count {
            let (r, c) = (i / width, i % width);
            let z = 0.01 * ((r as f32 * 0.3).sin() + (c as f32 * 0.2).cos());
            vertices.push([c as f32 * 0.01, r as f32 * 0.01, z]);
        }
        let mut faces = Vec::new();
        let at = |r: usize, c: usize| r * width + c;
        for r in 0..vertex_count.div_ceil(width) {
            for c in 0..width - 1 {
                let (a, b, d, e) = (at(r, c), at(r, c + 1), at(r + 1, c), at(r + 1, c + 1));
                if e < vertex_count {
                    faces.push([a as u32, b as u32, e as u32]);
                    faces.push([a as u32, e as u32, d as u32]);
                } else if d < vertex_count && b < vertex_count {
                    faces.push([a as u32, b as u32, d as u32]);
                }
            }
        }
        let mesh = hava_mesh::Mesh::new(vertices, faces)?;
        Self::from_mesh(&mesh, "generated grid".into())
    }
}

/// The FLAME sample template in the shared assets (`/work/shared/assets/flame`), found
/// relative to this crate; None when absent.
pub fn flame_asset_path() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/assets/flame/FLAME_sample.ply");
    p.exists().then_some(p)
}

/// The FLAME template if the asset is there, else a generated grid of 5023 vertices.
pub fn flame_or_grid() -> Result<Template> {
    match flame_asset_path() {
        Some(p) => Template::load(&p),
        None => Template::grid(FLAME_VERTICES),
    }
}
