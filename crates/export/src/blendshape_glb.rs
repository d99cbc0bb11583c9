//! A GLB of a blendshape head: the base mesh with one primitive per material (its colour as
//! the base colour), named morph targets (`mesh.extras.targetNames`, the names three.js and
//! Blender retarget by, e.g. the 52 ARKit names), their weights animated per frame, and the
//! head pose as rotation keyframes about a pivot: the same scene as [`crate::glb`]'s
//! (`head_pivot` -> `head`, animation `talking`).
//!
//! All primitives share the position accessor and the targets' accessors; targets are
//! sparse accessors holding only the vertices each shape moves (ICT's ARKit shapes move a
//! quarter of the head's vertices between them: 17 MB dense), an empty one no data.

use std::collections::BTreeMap;
use std::path::Path;

use gltf_json as json;
use json::validation::Checked;
use serde_json::{Value, json};

use crate::atomic::write_bytes_atomically;
use crate::error::{ExportError, Result};
use crate::glb::{Document, quaternion_keys, raw};

/// What [`write_blendshape_glb`] writes. Positions and deltas in metres.
pub struct BlendshapeGlb<'a> {
    pub vertices: &'a [[f32; 3]],
    pub triangles: &'a [[u32; 3]],
    /// Material index per triangle; triangles of a material with `colour: None` are left out
    /// (render-only overlays such as eye occlusion shells).
    pub triangle_material: &'a [u8],
    pub materials: &'a [(String, Option<[f32; 3]>)],
    /// Linear RGB per vertex (`COLOR_0`, which glTF multiplies into the base colour: give
    /// white materials to show these alone).
    pub vertex_colours: Option<&'a [[f32; 3]]>,
    /// Named targets, each a displacement of every vertex.
    pub targets: &'a [(String, Vec<[f32; 3]>)],
    /// Per frame, one weight per target.
    pub weights: &'a [Vec<f32>],
    pub fps: f64,
    /// Rotation pivot and one axis-angle rotation per frame.
    pub pose: Option<([f32; 3], &'a [[f64; 3]])>,
    pub audio: Option<&'a str>,
}

/// Writes the GLB atomically; returns its size in bytes.
pub fn write_blendshape_glb(glb: &BlendshapeGlb, path: &Path) -> Result<u64> {
    glb.check(path)?;
    let frames = glb.weights.len();
    let bad = |m: String| ExportError::output(path, m);
    let mut doc = Document::default();
    let position = doc.vec3_attribute(glb.vertices, "positions");
    let colours = glb.vertex_colours.map(|c| doc.colour_attribute(c));
    let targets: Vec<json::Index<json::Accessor>> = glb
        .targets
        .iter()
        .map(|(name, deltas)| doc.sparse_vec3_attribute(deltas, name))
        .collect();
    let primitives = glb.primitives(&mut doc, position, colours, &targets);
    if primitives.is_empty() {
        return Err(bad("no triangle has a drawn material".into()));
    }
    let names: Vec<&str> = glb.targets.iter().map(|(n, _)| n.as_str()).collect();
    let mesh = doc.root.push(json::Mesh {
        extensions: None,
        extras: raw(&json!({ "targetNames": names }))?,
        name: Some("head".to_string()),
        primitives,
        weights: (!glb.targets.is_empty()).then(|| vec![0.0; glb.targets.len()]),
    });
    let times: Vec<f32> = (0..frames).map(|i| (i as f64 / glb.fps) as f32).collect();
    let weights: Vec<f32> = glb.weights.iter().flatten().copied().collect();
    let rotations = glb.pose.map(|(_, r)| quaternion_keys(r));
    let mut extras = json!({
        "generator": "hava",
        "fps": glb.fps,
        "frames": frames,
        "morph_targets": glb.targets.len(),
    });
    if let (Some(audio), Value::Object(map)) = (glb.audio, &mut extras) {
        map.insert("audio".into(), Value::from(audio));
    }
    doc.head_scene(
        mesh,
        glb.pose.map(|(p, _)| p),
        &times,
        (!glb.targets.is_empty()).then_some(weights.as_slice()),
        rotations.as_deref(),
        &extras,
    )?;
    let bytes = doc.into_glb(path)?;
    write_bytes_atomically(path, &bytes, true)?;
    Ok(bytes.len() as u64)
}

impl BlendshapeGlb<'_> {
    /// Every count and index consistent, every number finite.
    fn check(&self, path: &Path) -> Result<()> {
        let n = self.vertices.len();
        let frames = self.weights.len();
        let bad = |m: String| ExportError::output(path, m);
        if frames == 0 || !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(bad(format!(
                "{frames} frames at {} fps: nothing to animate",
                self.fps
            )));
        }
        if self.triangle_material.len() != self.triangles.len() {
            return Err(bad("one material per triangle expected".into()));
        }
        if let Some((name, _)) = self.targets.iter().find(|(_, d)| d.len() != n) {
            return Err(bad(format!("target {name} does not move all {n} vertices")));
        }
        if let Some(t) = self
            .weights
            .iter()
            .position(|w| w.len() != self.targets.len())
        {
            return Err(bad(format!(
                "frame {t} has no weight for each of the {} targets",
                self.targets.len()
            )));
        }
        if let Some((_, rotvecs)) = self.pose
            && rotvecs.len() != frames
        {
            return Err(bad(format!(
                "{} head rotations for {frames} frames",
                rotvecs.len()
            )));
        }
        if self.triangles.iter().flatten().any(|&v| v as usize >= n)
            || self
                .triangle_material
                .iter()
                .any(|&m| usize::from(m) >= self.materials.len())
        {
            return Err(bad(
                "a triangle names a vertex or material that does not exist".into(),
            ));
        }
        if let Some(colours) = self.vertex_colours
            && (colours.len() != n || !colours.iter().flatten().all(|c| (0.0..=1.0).contains(c)))
        {
            return Err(bad(format!(
                "{} vertex colours for {n} vertices, or one outside [0, 1]",
                colours.len()
            )));
        }
        let finite = |v: &[[f32; 3]]| v.iter().flatten().all(|x| x.is_finite());
        if !finite(self.vertices)
            || !self.targets.iter().all(|(_, d)| finite(d))
            || !self.weights.iter().flatten().all(|w| w.is_finite())
        {
            return Err(bad("a position, delta or weight is not finite".into()));
        }
        Ok(())
    }

    /// One primitive per drawn material, all sharing the positions, colours and targets.
    fn primitives(
        &self,
        doc: &mut Document,
        position: json::Index<json::Accessor>,
        colours: Option<json::Index<json::Accessor>>,
        targets: &[json::Index<json::Accessor>],
    ) -> Vec<json::mesh::Primitive> {
        let n = self.vertices.len();
        let mut primitives = Vec::new();
        for (m, (name, colour)) in self.materials.iter().enumerate() {
            let Some(colour) = colour else { continue };
            let indices: Vec<u32> = self
                .triangles
                .iter()
                .zip(self.triangle_material)
                .filter(|(_, tm)| usize::from(**tm) == m)
                .flat_map(|(t, _)| *t)
                .collect();
            if indices.is_empty() {
                continue;
            }
            let material = doc.root.push(json::Material {
                name: Some(name.clone()),
                pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                    base_color_factor: json::material::PbrBaseColorFactor([
                        colour[0], colour[1], colour[2], 1.0,
                    ]),
                    metallic_factor: json::material::StrengthFactor(0.0),
                    roughness_factor: json::material::StrengthFactor(0.6),
                    ..Default::default()
                },
                ..Default::default()
            });
            let index_accessor = doc.indices(&indices, n);
            let mut attributes = BTreeMap::new();
            attributes.insert(Checked::Valid(json::mesh::Semantic::Positions), position);
            if let Some(colours) = colours {
                attributes.insert(Checked::Valid(json::mesh::Semantic::Colors(0)), colours);
            }
            primitives.push(json::mesh::Primitive {
                attributes,
                extensions: None,
                extras: None,
                indices: Some(index_accessor),
                material: Some(material),
                mode: Checked::Valid(json::mesh::Mode::Triangles),
                targets: (!targets.is_empty()).then(|| {
                    targets
                        .iter()
                        .map(|&t| json::mesh::MorphTarget {
                            positions: Some(t),
                            normals: None,
                            tangents: None,
                        })
                        .collect()
                }),
            });
        }
        primitives
    }
}
