//! hava's mesh core: one triangle-mesh type ([`Mesh`]), OBJ and PLY readers and writers
//! that keep the file's vertex order exactly (registered topologies such as FLAME depend
//! on it), and the topology the graph network needs ([`topology::Csr`] neighbour lists,
//! edges, a topology hash), plus normals, bounding box and a units guess.
//!
//! This crate knows nothing of models, audio or terminals. Every error that concerns a
//! file names the file ([`MeshError`]).

pub mod blendshape;
mod error;
pub mod geometry;
pub mod info;
pub mod obj;
pub mod ply;
pub mod regions;
pub mod topology;

use std::path::Path;

pub use blendshape::BlendshapeHead;
pub use error::{MeshError, Result};
pub use geometry::{BoundingBox, LikelyUnits};
pub use info::MeshInfo;
pub use topology::Csr;

/// A per-corner attribute with its own index buffer, as OBJ stores texture coordinates and
/// normals: `faces[f][k]` indexes `values` for corner `k` of mesh face `f`. Keeping a
/// separate index buffer preserves UV seams without duplicating (renumbering) vertices.
#[derive(Debug, Clone, PartialEq)]
pub struct CornerAttribute<T> {
    pub values: Vec<T>,
    /// One entry per mesh face, same order and triangulation as [`Mesh::faces`].
    pub faces: Vec<[u32; 3]>,
}

/// A triangle mesh. Vertex order is the file's order; faces are triangles (polygons are
/// fan-triangulated on read) with indices into `vertices`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    pub vertices: Vec<[f32; 3]>,
    pub faces: Vec<[u32; 3]>,
    /// Texture coordinates, when the file has them for every face (OBJ `vt`).
    pub uvs: Option<CornerAttribute<[f32; 2]>>,
    /// Normals, when the file has them for every face (OBJ `vn`).
    pub normals: Option<CornerAttribute<[f32; 3]>>,
}

/// Mesh file formats, chosen by file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshFormat {
    Obj,
    Ply,
}

impl MeshFormat {
    /// The format of `path` from its extension (case-insensitive `.obj` / `.ply`).
    pub fn from_path(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("obj") => Ok(Self::Obj),
            Some("ply") => Ok(Self::Ply),
            _ => Err(MeshError::UnsupportedExtension {
                path: path.to_path_buf(),
            }),
        }
    }
}

impl Mesh {
    /// A mesh without UVs or normals, validated (see [`Mesh::validate`]).
    pub fn new(vertices: Vec<[f32; 3]>, faces: Vec<[u32; 3]>) -> Result<Self> {
        let mesh = Self {
            vertices,
            faces,
            uvs: None,
            normals: None,
        };
        mesh.validate()?;
        Ok(mesh)
    }

    /// Reads an `.obj` or `.ply` file (by extension, case-insensitive), validated.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        match MeshFormat::from_path(path)? {
            MeshFormat::Obj => obj::read_obj(path),
            MeshFormat::Ply => ply::read_ply(path),
        }
    }

    /// Writes an `.obj` or `.ply` file (by extension; PLY as binary little endian),
    /// atomically (temporary file in the same directory, then rename).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        match MeshFormat::from_path(path)? {
            MeshFormat::Obj => obj::write_obj(self, path),
            MeshFormat::Ply => ply::write_ply(self, path, ply::PlyEncoding::BinaryLittleEndian),
        }
    }

    pub fn num_vertices(&self) -> usize {
        self.vertices.len()
    }

    pub fn num_faces(&self) -> usize {
        self.faces.len()
    }

    /// Checks that every coordinate is finite, every face index is in range, and the
    /// optional attributes have one index triple per face with in-range indices.
    ///
    /// Degenerate faces (a repeated vertex index) are accepted: they add no self-edges to
    /// the topology and no weight to vertex normals. [`Mesh::degenerate_faces`] counts them.
    pub fn validate(&self) -> Result<()> {
        check_finite("vertex", &self.vertices)?;
        check_indices("vertex", &self.faces, self.vertices.len())?;
        if let Some(uvs) = &self.uvs {
            check_finite("texture coordinate", &uvs.values)?;
            check_attribute("texture coordinate", uvs, self.faces.len())?;
        }
        if let Some(normals) = &self.normals {
            check_finite("normal", &normals.values)?;
            check_attribute("normal", normals, self.faces.len())?;
        }
        Ok(())
    }

    /// Number of faces with a repeated vertex index.
    pub fn degenerate_faces(&self) -> usize {
        self.faces
            .iter()
            .filter(|f| f[0] == f[1] || f[1] == f[2] || f[0] == f[2])
            .count()
    }

    /// Undirected, deduplicated edges `[a, b]` with `a < b`, sorted.
    pub fn edges(&self) -> Vec<[u32; 2]> {
        topology::edges(&self.faces)
    }

    /// Neighbour lists of every vertex (each undirected edge once per direction).
    /// Error only if a face references a missing vertex.
    pub fn neighbours(&self) -> Result<Csr> {
        Csr::from_faces(self.vertices.len(), &self.faces)
    }

    /// Stable hash of the vertex count and the face list; see [`topology::topology_hash`].
    pub fn topology_hash(&self) -> u64 {
        topology::topology_hash(self.vertices.len(), &self.faces)
    }

    /// Area-weighted, normalised vertex normals; see [`geometry::vertex_normals`].
    pub fn vertex_normals(&self) -> Vec<[f32; 3]> {
        geometry::vertex_normals(&self.vertices, &self.faces)
    }

    /// Axis-aligned bounding box, `None` for a mesh without vertices.
    pub fn bounding_box(&self) -> Option<BoundingBox> {
        BoundingBox::of(&self.vertices)
    }

    /// A guess of the length unit from the bounding-box diagonal; see [`LikelyUnits`].
    pub fn likely_units(&self) -> LikelyUnits {
        self.bounding_box().map_or(LikelyUnits::Unknown, |b| {
            LikelyUnits::from_diagonal(b.diagonal())
        })
    }

    /// A human-readable summary (counts, components, holes, size, units, hash).
    pub fn info(&self) -> Result<MeshInfo> {
        MeshInfo::of(self)
    }

    /// Checks that `other` has this mesh's (the template's) topology: same vertex count and identical faces
    /// (same order, same winding). Error: [`MeshError::TopologyMismatch`].
    pub fn validate_same_topology(&self, other: &Mesh) -> Result<()> {
        topology::validate_same_topology(
            self.vertices.len(),
            &self.faces,
            other.vertices.len(),
            &other.faces,
        )
    }
}

fn check_indices(what: &str, faces: &[[u32; 3]], count: usize) -> Result<()> {
    for (f, face) in faces.iter().enumerate() {
        if let Some(&bad) = face.iter().find(|&&i| i as usize >= count) {
            return Err(MeshError::invalid(format!(
                "face {f} references {what} {bad}, but there are only {count} {what}s"
            )));
        }
    }
    Ok(())
}

fn check_attribute<T>(what: &str, attr: &CornerAttribute<T>, num_faces: usize) -> Result<()> {
    if attr.faces.len() != num_faces {
        return Err(MeshError::invalid(format!(
            "{what} indices cover {} faces, but the mesh has {num_faces}",
            attr.faces.len()
        )));
    }
    check_indices(what, &attr.faces, attr.values.len())
}

fn check_finite<const N: usize>(what: &str, values: &[[f32; N]]) -> Result<()> {
    match values.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        Some(i) => Err(MeshError::invalid(format!(
            "{what} {i} has a non-finite component {:?}",
            values[i]
        ))),
        None => Ok(()),
    }
}
