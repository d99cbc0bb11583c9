//! A blendshape head: a neutral mesh, named expression shapes (sparse deltas), identity
//! modes (dense deltas), and the default face's 468 vertices as points on its surface.
//!
//! The one head of this kind today is ICT-FaceKit's Face Model Light (`assets/ict/`,
//! derived by `scripts/assets/convert_ict.py`; its 53 expression shapes carry ARKit names).
//! A shape is `neutral + sum_i id_i * identity_i + sum_k w_k * expression_k`, as ICT's own
//! face model evaluates it. Through the landmark correspondence every shape also gives the
//! 468 positions of the default face's topology, the hub the rest of hava works on.

use std::path::{Path, PathBuf};

use hava_io::{NpyArray, NpzReader};
use serde::Deserialize;

use crate::Mesh;
use crate::error::{MeshError, Result};

/// File name of the arrays; the metadata is the `.json` beside it.
pub const HEAD_NPZ: &str = "ict_head.npz";
pub const HEAD_JSON: &str = "ict_head.json";

/// Render-only overlay materials of ICT-FaceKit's eyes ([`BlendshapeHead::is_overlay`]).
pub const OVERLAY_MATERIALS: [&str; 3] = ["M_EyeOcclusion", "M_EyeBlend", "M_LacrimalFluid"];

/// One expression shape: the vertices it moves and their displacement (metres).
#[derive(Debug, Clone, PartialEq)]
pub struct SparseShape {
    pub name: String,
    pub vertices: Vec<u32>,
    pub deltas: Vec<[f32; 3]>,
}

/// A render material: a name and a diffuse colour (linear RGB in 0..1).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Material {
    pub name: String,
    pub colour: [f32; 3],
}

/// A named range of vertices (inclusive), as ICT's README tables list the head's parts.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Part {
    pub name: String,
    pub first: u32,
    pub last: u32,
}

/// Points on a mesh's surface: triangle `triangles[i]` of the head's faces at barycentric
/// coordinates `barycentric[i]`.
#[derive(Debug, Clone, PartialEq)]
pub struct SurfacePoints {
    pub triangles: Vec<u32>,
    pub barycentric: Vec<[f32; 3]>,
}

/// A loaded blendshape head (see the module documentation).
#[derive(Debug, Clone)]
pub struct BlendshapeHead {
    pub name: String,
    /// The neutral head (metres); `mesh.faces` are its triangles.
    pub mesh: Mesh,
    /// One material index per triangle of `mesh.faces`.
    pub triangle_material: Vec<u8>,
    pub materials: Vec<Material>,
    pub parts: Vec<Part>,
    pub expressions: Vec<SparseShape>,
    /// Identity modes, each a displacement of every vertex (metres); weights ~ N(0, 1).
    pub identities: Vec<Vec<[f32; 3]>>,
    /// The default face's vertices (468) on this head's surface.
    pub landmarks: SurfacePoints,
    /// The head's own Multi-PIE 68-point landmark vertices.
    pub multipie68: Vec<u32>,
    /// The default face's 68-point subset: each point the mean of two of its vertices.
    pub mediapipe68: Vec<[u32; 2]>,
}

#[derive(Deserialize)]
struct Meta {
    name: String,
    vertices: usize,
    expressions: Vec<String>,
    materials: Vec<Material>,
    parts: Vec<Part>,
}

fn bad(path: &Path, message: impl Into<String>) -> MeshError {
    MeshError::format(path, message)
}

/// Reads array `name` with the given rank-`shape` check (`None` = any length there).
fn read_array(
    npz: &mut NpzReader,
    path: &Path,
    name: &str,
    shape: &[Option<usize>],
) -> Result<NpyArray> {
    let array = npz.read(name)?;
    let ok = array.shape().len() == shape.len()
        && array
            .shape()
            .iter()
            .zip(shape)
            .all(|(&got, want)| want.is_none_or(|w| w == got));
    if !ok {
        return Err(bad(
            path,
            format!(
                "array {name} has shape {:?}, expected {shape:?}",
                array.shape()
            ),
        ));
    }
    Ok(array)
}

fn floats(array: &NpyArray, path: &Path, name: &str) -> Result<Vec<f32>> {
    let values = array.to_f32_vec()?;
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(bad(
            path,
            format!("array {name} holds a non-finite value at {i}"),
        ));
    }
    Ok(values)
}

fn indices(array: &NpyArray, path: &Path, name: &str, below: usize) -> Result<Vec<u32>> {
    let values = array.to_i64_vec()?;
    values
        .iter()
        .map(|&v| {
            if v < 0 || v as u64 >= below as u64 {
                Err(bad(
                    path,
                    format!("array {name} holds index {v}, not below {below}"),
                ))
            } else {
                Ok(v as u32)
            }
        })
        .collect()
}

/// `ict_head.npz` as [`BlendshapeHead::load`] reads it: each array checked as it comes.
struct HeadFile<'a> {
    npz: NpzReader,
    path: &'a Path,
}

impl HeadFile<'_> {
    fn floats(&mut self, name: &str, shape: &[Option<usize>]) -> Result<Vec<f32>> {
        let array = read_array(&mut self.npz, self.path, name, shape)?;
        floats(&array, self.path, name)
    }

    fn indices(&mut self, name: &str, shape: &[Option<usize>], below: usize) -> Result<Vec<u32>> {
        let array = read_array(&mut self.npz, self.path, name, shape)?;
        indices(&array, self.path, name, below)
    }

    /// The expression shapes named `names`, stored sparse (CSR over the shapes, deltas
    /// quantised with one scale a shape), on a head of `v` vertices.
    fn expressions(&mut self, names: &[String], v: usize) -> Result<Vec<SparseShape>> {
        let n_expr = names.len();
        let offsets = self.indices("expression_offsets", &[Some(n_expr + 1)], usize::MAX)?;
        let ex_vertices = self.indices("expression_vertices", &[None], v)?;
        let nnz = ex_vertices.len();
        let ex_deltas = self.floats("expression_deltas", &[Some(nnz), Some(3)])?;
        let ex_scale = self.floats("expression_scale", &[Some(n_expr)])?;
        if offsets.first() != Some(&0)
            || offsets.last().map(|&o| o as usize) != Some(nnz)
            || offsets.windows(2).any(|w| w[0] > w[1])
        {
            return Err(bad(
                self.path,
                format!("expression_offsets must rise from 0 to {nnz} (the sparse entries)"),
            ));
        }
        Ok(names
            .iter()
            .enumerate()
            .map(|(k, name)| {
                let (a, b) = (offsets[k] as usize, offsets[k + 1] as usize);
                SparseShape {
                    name: name.clone(),
                    vertices: ex_vertices[a..b].to_vec(),
                    deltas: ex_deltas[3 * a..3 * b]
                        .chunks_exact(3)
                        .map(|c| [c[0] * ex_scale[k], c[1] * ex_scale[k], c[2] * ex_scale[k]])
                        .collect(),
                }
            })
            .collect())
    }

    /// The identity modes, each a displacement of all `v` vertices (one scale a mode).
    fn identities(&mut self, v: usize) -> Result<Vec<Vec<[f32; 3]>>> {
        let id_array = read_array(
            &mut self.npz,
            self.path,
            "identity_deltas",
            &[None, Some(v), Some(3)],
        )?;
        let n_id = id_array.shape()[0];
        let id_values = floats(&id_array, self.path, "identity_deltas")?;
        let id_scale = self.floats("identity_scale", &[Some(n_id)])?;
        Ok(id_values
            .chunks_exact(3 * v.max(1))
            .zip(&id_scale)
            .map(|(mode, &s)| {
                mode.chunks_exact(3)
                    .map(|c| [c[0] * s, c[1] * s, c[2] * s])
                    .collect()
            })
            .collect())
    }

    /// The default face's landmarks on the head's `triangles`, the head's Multi-PIE 68
    /// vertices and the default face's 68-point subset.
    #[allow(clippy::type_complexity)]
    fn landmarks(
        &mut self,
        v: usize,
        triangles: usize,
    ) -> Result<(SurfacePoints, Vec<u32>, Vec<[u32; 2]>)> {
        let lm_tri = self.indices("landmark_triangle", &[None], triangles)?;
        let lm_bary =
            triples(&self.floats("landmark_barycentric", &[Some(lm_tri.len()), Some(3)])?);
        if let Some(i) = lm_bary
            .iter()
            .position(|b| (b[0] + b[1] + b[2] - 1.0).abs() > 1e-3 || b.iter().any(|&x| x < -1e-4))
        {
            return Err(bad(
                self.path,
                format!("landmark {i}'s barycentric coordinates are not a point on its triangle"),
            ));
        }
        let multipie68 = self.indices("multipie68_vertices", &[Some(68)], v)?;
        let mp68 = self.indices("mediapipe68", &[Some(68), Some(2)], lm_tri.len())?;
        let mediapipe68 = mp68.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
        let landmarks = SurfacePoints {
            triangles: lm_tri,
            barycentric: lm_bary,
        };
        Ok((landmarks, multipie68, mediapipe68))
    }
}

fn triples(values: &[f32]) -> Vec<[f32; 3]> {
    values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

impl BlendshapeHead {
    /// Loads `ict_head.npz` and the `ict_head.json` beside it (`path` may name the npz or
    /// its folder). Every array is checked: shapes, index ranges, finite values.
    pub fn load(path: &Path) -> Result<Self> {
        let npz_path: PathBuf = if path.is_dir() {
            path.join(HEAD_NPZ)
        } else {
            path.to_path_buf()
        };
        let json_path = npz_path.with_extension("json");
        let text = std::fs::read_to_string(&json_path).map_err(|e| MeshError::io(&json_path, e))?;
        let meta: Meta = serde_json::from_str(&text)
            .map_err(|e| bad(&json_path, format!("invalid head metadata: {e}")))?;
        let mut file = HeadFile {
            npz: NpzReader::open(&npz_path)?,
            path: &npz_path,
        };
        let v = meta.vertices;
        let neutral = triples(&file.floats("neutral", &[Some(v), Some(3)])?);
        let tri = file.indices("triangles", &[None, Some(3)], v)?;
        let faces: Vec<[u32; 3]> = tri.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let triangle_material = file
            .indices(
                "triangle_material",
                &[Some(faces.len())],
                meta.materials.len(),
            )?
            .into_iter()
            .map(|m| m as u8)
            .collect();
        let expressions = file.expressions(&meta.expressions, v)?;
        let identities = file.identities(v)?;
        let (landmarks, multipie68, mediapipe68) = file.landmarks(v, faces.len())?;
        for part in &meta.parts {
            if part.first > part.last || part.last as usize >= v {
                return Err(bad(
                    &json_path,
                    format!(
                        "part {} spans {}..={}, outside the {v} vertices",
                        part.name, part.first, part.last
                    ),
                ));
            }
        }
        Ok(Self {
            name: meta.name,
            mesh: Mesh {
                vertices: neutral,
                faces,
                ..Mesh::default()
            },
            triangle_material,
            materials: meta.materials,
            parts: meta.parts,
            expressions,
            identities,
            landmarks,
            multipie68,
            mediapipe68,
        })
    }

    pub fn vertex_count(&self) -> usize {
        self.mesh.vertices.len()
    }

    /// The index of the expression called `name`.
    pub fn expression_index(&self, name: &str) -> Option<usize> {
        self.expressions.iter().position(|e| e.name == name)
    }

    /// `neutral + sum identity[i] * identity_i` (missing weights are 0, extra ones an error).
    pub fn identity_shape(&self, identity: &[f32]) -> Result<Vec<[f32; 3]>> {
        if identity.len() > self.identities.len() {
            return Err(MeshError::invalid(format!(
                "{} identity weights given; the head has {} identity modes",
                identity.len(),
                self.identities.len()
            )));
        }
        let mut out = self.mesh.vertices.clone();
        for (mode, &w) in self.identities.iter().zip(identity) {
            if w == 0.0 {
                continue;
            }
            for (o, d) in out.iter_mut().zip(mode) {
                for k in 0..3 {
                    o[k] += w * d[k];
                }
            }
        }
        Ok(out)
    }

    /// Adds `sum weights[k] * expression_k` to `base` (one weight per expression).
    pub fn add_expression(&self, base: &mut [[f32; 3]], weights: &[f32]) -> Result<()> {
        if weights.len() != self.expressions.len() || base.len() != self.vertex_count() {
            return Err(MeshError::invalid(format!(
                "{} expression weights for {} vertices; the head has {} expressions and {} vertices",
                weights.len(),
                base.len(),
                self.expressions.len(),
                self.vertex_count()
            )));
        }
        for (shape, &w) in self.expressions.iter().zip(weights) {
            if w == 0.0 {
                continue;
            }
            for (&v, d) in shape.vertices.iter().zip(&shape.deltas) {
                let o = &mut base[v as usize];
                for k in 0..3 {
                    o[k] += w * d[k];
                }
            }
        }
        Ok(())
    }

    /// The default face's 468 vertex positions on the head shape `vertices`.
    pub fn landmarks(&self, vertices: &[[f32; 3]]) -> Vec<[f32; 3]> {
        self.sample(vertices, &self.landmarks)
    }

    /// Points on the surface of the head shape `vertices`.
    pub fn sample(&self, vertices: &[[f32; 3]], points: &SurfacePoints) -> Vec<[f32; 3]> {
        points
            .triangles
            .iter()
            .zip(&points.barycentric)
            .map(|(&t, b)| {
                let f = self.mesh.faces[t as usize];
                let mut p = [0.0f32; 3];
                for (corner, &bw) in f.iter().zip(b) {
                    let v = vertices[*corner as usize];
                    for k in 0..3 {
                        p[k] += bw * v[k];
                    }
                }
                p
            })
            .collect()
    }

    /// Whether material `index` is one of the head's render overlays: ICT's eye occlusion,
    /// eye blend and lacrimal fluid are transparent layers in its Unreal shading, and
    /// drawn opaque they would hide the eyes.
    pub fn is_overlay(&self, index: usize) -> bool {
        self.materials
            .get(index)
            .is_some_and(|m| OVERLAY_MATERIALS.contains(&m.name.as_str()))
    }

    /// The neutral head with the overlay triangles left out ([`BlendshapeHead::is_overlay`]):
    /// what exporters and the renderer draw. Every vertex is kept, so vertex indices stay
    /// the head's.
    pub fn drawn_mesh(&self) -> Mesh {
        let faces = self
            .mesh
            .faces
            .iter()
            .zip(&self.triangle_material)
            .filter(|(_, m)| !self.is_overlay(usize::from(**m)))
            .map(|(f, _)| *f)
            .collect();
        Mesh {
            vertices: self.mesh.vertices.clone(),
            faces,
            uvs: None,
            normals: None,
        }
    }

    /// [`BlendshapeHead::drawn_mesh`] without the eyelashes, as the preview draws it: the
    /// lashes are cards cut out by an alpha texture, and drawn opaque they read as thick dark
    /// bands around the eyes. Every vertex is kept.
    pub fn preview_mesh(&self) -> Mesh {
        let lashes: Vec<_> = ["eyelashes_left", "eyelashes_right"]
            .iter()
            .filter_map(|p| self.part(p))
            .collect();
        let mut mesh = self.drawn_mesh();
        mesh.faces
            .retain(|f| !lashes.iter().any(|r| r.contains(&f[0])));
        mesh
    }

    /// The vertex range of the part called `name`.
    pub fn part(&self, name: &str) -> Option<std::ops::RangeInclusive<u32>> {
        self.parts
            .iter()
            .find(|p| p.name == name)
            .map(|p| p.first..=p.last)
    }
}
