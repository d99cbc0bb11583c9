//! An animated glTF 2.0 binary (`.glb`) that Blender and three.js play.
//!
//! Layout of the file:
//! - scene -> node `head_pivot` (translated to the pose pivot; its rotation is animated with
//!   the head pose) -> child node `head` (translated back by minus the pivot; holds the
//!   mesh), so the head turns about the pivot: `world = c + R(p_t) (local - c)`.
//! - one triangle primitive: `POSITION` (with min/max), `TEXCOORD_0` when the template has
//!   UVs (vertices are split at UV seams; the first N glTF vertices are the template's
//!   vertices in order, seam copies follow), `indices`; no normals (viewers compute them,
//!   and morphing would make template normals wrong).
//! - face motion as morph targets: a PCA basis ([`crate::pca`]) of the per-frame offsets
//!   from the template, with as many components as keep the maximum per-vertex error over
//!   all frames under [`GlbOptions::max_error_mm`] (capped at
//!   [`GlbOptions::max_components`]; the report says the achieved error, and warns when the
//!   cap stopped the target being met). Morph-target `POSITION` accessors carry min/max;
//!   `mesh.extras.targetNames` names them (`pca_00`, ...), which three.js and Blender use.
//! - one animation (`talking`): morph weights (LINEAR) on `head`, rotation quaternions
//!   (LINEAR, i.e. slerp; consecutive keys on the same hemisphere) on `head_pivot`, one key
//!   per frame at `t = i / fps`.
//! - `asset.extras` and `scene.extras`: `{"generator": "hava", "fps": .., "frames": ..,
//!   "audio": "speech.wav", "morph_targets": .., "max_error_mm": ..}` (`audio` only when
//!   the animation names one; glTF has no core audio, and three.js ignores
//!   KHR_audio_emitter, so a player plays the file itself).
//!
//! Morph weights lie in `[0, 1]`, because Blender's importer clamps negative shape-key
//! values to 0: each component is scaled and the base shifted so that its coefficient range
//! (widened to include 0) maps to `[0, 1]`. The base `POSITION` is therefore the template
//! plus a constant offset, and `mesh.weights` holds the weights that give back the template
//! exactly, so a viewer that does not play the animation shows the template.
//!
//! Per-vertex pose weights (neck falloff) cannot be expressed by a rigid node rotation. They
//! are kept exactly by baking: the morph targets encode each frame in the head node's frame,
//! `c + R(p_t)^T (posed_t - c)`, which equals the face motion where the weight is 1 and
//! also holds the neck's counter-rotation where it is less; the node rotation then puts every
//! vertex where the pose put it. The error bound covers this (a rotation preserves
//! distances). Without weights the morph targets hold pure face motion.
//!
//! Units: glTF is metres; positions are multiplied by [`GlbOptions::metres_per_unit`].
//! The JSON is built with `gltf-json`; the GLB container (12-byte header, JSON chunk padded
//! with spaces, BIN chunk padded with zeros) is written here.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use gltf_json as json;
use json::validation::{Checked, USize64};
use serde_json::{Value, json};

use crate::animation::Animation;
use crate::atomic::write_bytes_atomically;
use crate::error::{ExportError, Result};
use crate::frames::check_finite;
use crate::pca::{self, PcaBasis, PcaOptions};

/// Settings of [`write_glb`].
#[derive(Debug, Clone, PartialEq)]
pub struct GlbOptions {
    /// Length of one mesh unit in metres (1 for FLAME/VOCASET, 0.001 for millimetres).
    pub metres_per_unit: f64,
    /// Largest allowed per-vertex error of the morph-target reconstruction, over all frames,
    /// in millimetres.
    pub max_error_mm: f64,
    /// Most morph targets (three.js packs them into one uniform array: keep <= 64).
    pub max_components: usize,
    /// PCA tuning; see [`PcaOptions`].
    pub oversampling: usize,
    pub iterations: usize,
    pub max_fit_frames: usize,
    pub seed: u64,
    /// Worker threads; 0 uses the machine's parallelism.
    pub threads: usize,
}

impl Default for GlbOptions {
    fn default() -> Self {
        let pca = PcaOptions::default();
        Self {
            metres_per_unit: 1.0,
            max_error_mm: 0.1,
            max_components: 64,
            oversampling: pca.oversampling,
            iterations: pca.iterations,
            max_fit_frames: pca.max_fit_frames,
            seed: pca.seed,
            threads: pca.threads,
        }
    }
}

/// What [`write_glb`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct GlbReport {
    pub path: PathBuf,
    pub bytes: u64,
    pub frames: usize,
    pub fps: f64,
    /// glTF vertices (the template's, plus copies at UV seams).
    pub vertices: usize,
    pub triangles: usize,
    /// Morph targets (PCA components) used.
    pub morph_targets: usize,
    /// Achieved maximum per-vertex error over all frames, millimetres.
    pub max_error_mm: f64,
    pub target_error_mm: f64,
    pub target_met: bool,
    /// Entry `k`: the maximum error with the first `k` components (0 up to the cap), mm.
    pub max_error_mm_by_count: Vec<f64>,
    /// Frames the PCA subspace was fitted on (all frames are checked).
    pub fit_frames: usize,
    /// Whether the head pose is animated on the pivot node.
    pub pose_animated: bool,
    /// Set when the cap stopped the error target being met; meant for the user.
    pub warning: Option<String>,
}

/// Writes `animation` as a GLB file at `path` (atomically). See the module docs.
pub fn write_glb(
    animation: &Animation,
    path: impl AsRef<Path>,
    options: &GlbOptions,
) -> Result<GlbReport> {
    let path = path.as_ref();
    check_options(options, path)?;
    let scale = options.metres_per_unit;
    let template = animation.template();
    let frames = animation.frame_count();

    let basis = fit_offsets(animation, path, options)?;
    let k = basis.count;
    let morphs = Morphs::new(template, &basis, frames, scale);
    let layout = VertexLayout::new(template);

    let pose = animation.pose();
    let pivot = pose.map(|p| p.pivot.map(|c| (f64::from(c) * scale) as f32));
    let rotations = pose.map(|p| quaternion_keys(p.track.rotvecs()));
    let times: Vec<f32> = (0..frames)
        .map(|i| (i as f64 / animation.fps()) as f32)
        .collect();

    let max_error_mm = basis.max_error * 1e3;
    let warning = (!basis.target_met).then(|| {
        format!(
            "{}: {k} morph targets (the cap) leave a maximum vertex error of {max_error_mm:.4} mm \
             over {frames} frames, above the {} mm target; raise the component cap \
             (three.js handles at most 64 morph targets) or accept the error",
            path.display(),
            options.max_error_mm
        )
    });
    let extras = scene_extras(animation, k, max_error_mm);

    let mut doc = Document::default();
    let mesh = doc.morph_mesh(&layout, &morphs)?;
    doc.head_scene(
        mesh,
        pivot,
        &times,
        (k > 0).then_some(morphs.weights.as_slice()),
        rotations.as_deref(),
        &extras,
    )?;
    let bytes = doc.into_glb(path)?;
    write_bytes_atomically(path, &bytes, true)?;

    Ok(GlbReport {
        path: path.to_path_buf(),
        bytes: bytes.len() as u64,
        frames,
        fps: animation.fps(),
        vertices: layout.source.len(),
        triangles: template.num_faces(),
        morph_targets: k,
        max_error_mm,
        target_error_mm: options.max_error_mm,
        target_met: basis.target_met,
        max_error_mm_by_count: basis.max_error_by_count.iter().map(|e| e * 1e3).collect(),
        fit_frames: basis.fit_frames,
        pose_animated: pose.is_some(),
        warning,
    })
}

/// PCA over the per-frame offsets from the template, in metres, in the head node's frame.
fn fit_offsets(animation: &Animation, path: &Path, options: &GlbOptions) -> Result<PcaBasis> {
    let scale = options.metres_per_unit;
    let template = animation.template();
    let n = animation.vertex_count();
    let read = |t: usize, out: &mut [f32]| -> Result<()> {
        let mut vertices = vec![[0f32; 3]; n];
        animation
            .head_frame(t, &mut vertices)
            .map_err(|e| e.in_file(path))?;
        check_finite(&vertices, t, path)?;
        for ((o, p), rest) in out
            .chunks_exact_mut(3)
            .zip(&vertices)
            .zip(&template.vertices)
        {
            for a in 0..3 {
                o[a] = (f64::from(p[a] - rest[a]) * scale) as f32;
            }
        }
        Ok(())
    };
    let pca_options = PcaOptions {
        max_error: options.max_error_mm * 1e-3,
        max_components: options.max_components,
        oversampling: options.oversampling,
        iterations: options.iterations,
        max_fit_frames: options.max_fit_frames,
        seed: options.seed,
        threads: options.threads,
    };
    pca::fit(animation.frame_count(), n * 3, &read, &pca_options).map_err(|e| e.in_file(path))
}

/// The PCA basis as glTF morph data: each component's coefficient range (widened to
/// include 0) is mapped onto weights in `[0, 1]`, its low end folded into the base mesh.
struct Morphs {
    /// Base positions per template vertex, metres.
    base: Vec<[f32; 3]>,
    /// One displacement per template vertex for each morph target.
    targets: Vec<Vec<[f32; 3]>>,
    /// `frames x k` weights, frame after frame.
    weights: Vec<f32>,
    /// The weights that give the template back.
    rest_weights: Vec<f32>,
}

impl Morphs {
    fn new(template: &hava_mesh::Mesh, basis: &PcaBasis, frames: usize, scale: f64) -> Self {
        let k = basis.count;
        let n = template.num_vertices();
        let dim = n * 3;
        let mut low = vec![0f64; k];
        let mut range = vec![1f64; k];
        for j in 0..k {
            let (mut lo, mut hi) = (0f64, 0f64);
            for t in 0..frames {
                let c = f64::from(basis.coefficients[t * k + j]);
                lo = lo.min(c);
                hi = hi.max(c);
            }
            low[j] = lo;
            if hi > lo {
                range[j] = hi - lo;
            }
        }
        let base = (0..n)
            .map(|v| {
                [0, 1, 2].map(|a| {
                    let shift: f64 = (0..k)
                        .map(|j| low[j] * f64::from(basis.components[j * dim + v * 3 + a]))
                        .sum();
                    (f64::from(template.vertices[v][a]) * scale + shift) as f32
                })
            })
            .collect();
        let targets = (0..k)
            .map(|j| {
                let row = &basis.components[j * dim..(j + 1) * dim];
                row.chunks_exact(3)
                    .map(|d| [0, 1, 2].map(|a| (f64::from(d[a]) * range[j]) as f32))
                    .collect()
            })
            .collect();
        let weights = (0..frames * k)
            .map(|i| {
                let j = i % k;
                ((f64::from(basis.coefficients[i]) - low[j]) / range[j]).clamp(0.0, 1.0) as f32
            })
            .collect();
        let rest_weights = (0..k).map(|j| (-low[j] / range[j]) as f32).collect();
        Self {
            base,
            targets,
            weights,
            rest_weights,
        }
    }
}

/// The scene's extras: generator, timing, audio (when named), morph count and error.
fn scene_extras(animation: &Animation, morph_targets: usize, max_error_mm: f64) -> Value {
    let extras = json!({
        "generator": "hava",
        "fps": animation.fps(),
        "frames": animation.frame_count(),
        "audio": animation.audio(),
        "morph_targets": morph_targets,
        "max_error_mm": max_error_mm,
    });
    let mut extras_map = extras.as_object().cloned().unwrap_or_default();
    if animation.audio().is_none() {
        extras_map.remove("audio");
    }
    Value::Object(extras_map)
}

fn check_options(options: &GlbOptions, path: &Path) -> Result<()> {
    let positive = |x: f64| x.is_finite() && x > 0.0;
    if !positive(options.metres_per_unit) {
        return Err(ExportError::output(
            path,
            format!(
                "metres per unit {} must be finite and > 0",
                options.metres_per_unit
            ),
        ));
    }
    if !(options.max_error_mm.is_finite() && options.max_error_mm >= 0.0) {
        return Err(ExportError::output(
            path,
            format!(
                "error target {} mm must be finite and >= 0",
                options.max_error_mm
            ),
        ));
    }
    Ok(())
}

/// Unit quaternions `[x, y, z, w]` per frame, each on the same hemisphere as the previous
/// one so that slerp between keys takes the short way.
pub(crate) fn quaternion_keys(rotvecs: &[[f64; 3]]) -> Vec<[f32; 4]> {
    let mut previous = [0.0, 0.0, 0.0, 1.0];
    rotvecs
        .iter()
        .map(|&r| {
            let mut q = hava_pose::Rotation::from_rotvec(r).to_quat_xyzw();
            let dot: f64 = q.iter().zip(&previous).map(|(a, b)| a * b).sum();
            if dot < 0.0 {
                q = q.map(|c| -c);
            }
            previous = q;
            let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
            q.map(|c| (c / norm) as f32)
        })
        .collect()
}

pub(crate) fn raw(value: &Value) -> Result<json::Extras> {
    let text = serde_json::to_string(value).map_err(|e| {
        ExportError::InvalidAnimation(format!("cannot encode the glTF extras: {e}"))
    })?;
    serde_json::value::RawValue::from_string(text)
        .map(Some)
        .map_err(|e| ExportError::InvalidAnimation(format!("cannot encode the glTF extras: {e}")))
}

/// glTF vertices: per-vertex attributes need one value per vertex, so a template vertex that
/// has different texture coordinates on different faces (a UV seam) is split. The first N
/// glTF vertices are the template's, in order (with the UV of their first corner); copies
/// for other UVs follow.
struct VertexLayout {
    /// Template vertex of each glTF vertex.
    source: Vec<u32>,
    /// glTF texture coordinates (origin top-left: `v` flipped from OBJ's bottom-left).
    uvs: Option<Vec<[f32; 2]>>,
    indices: Vec<u32>,
}

impl VertexLayout {
    fn new(mesh: &hava_mesh::Mesh) -> Self {
        let n = mesh.num_vertices();
        let Some(uv) = &mesh.uvs else {
            return Self {
                source: (0..n as u32).collect(),
                uvs: None,
                indices: mesh.faces.iter().flatten().copied().collect(),
            };
        };
        let flip = |t: [f32; 2]| [t[0], 1.0 - t[1]];
        let mut first: Vec<Option<[f32; 2]>> = vec![None; n];
        let mut source: Vec<u32> = (0..n as u32).collect();
        let mut uvs = vec![[0f32, 1.0]; n];
        let mut copies: HashMap<(u32, [u32; 2]), u32> = HashMap::new();
        let mut indices = Vec::with_capacity(mesh.faces.len() * 3);
        for (face, uv_face) in mesh.faces.iter().zip(&uv.faces) {
            for (&v, &t) in face.iter().zip(uv_face) {
                let texcoord = flip(uv.values[t as usize]);
                let index = match first[v as usize] {
                    None => {
                        first[v as usize] = Some(texcoord);
                        uvs[v as usize] = texcoord;
                        v
                    }
                    Some(existing) if existing == texcoord => v,
                    Some(_) => *copies
                        .entry((v, texcoord.map(f32::to_bits)))
                        .or_insert_with(|| {
                            source.push(v);
                            uvs.push(texcoord);
                            source.len() as u32 - 1
                        }),
                };
                indices.push(index);
            }
        }
        Self {
            source,
            uvs: Some(uvs),
            indices,
        }
    }
}

/// The glTF JSON being built and its binary buffer.
#[derive(Default)]
pub(crate) struct Document {
    pub(crate) root: json::Root,
    bin: Vec<u8>,
}

impl Document {
    /// Appends `bytes` as a new buffer view (4-byte aligned).
    fn view(
        &mut self,
        bytes: &[u8],
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::buffer::View> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64(bytes.len() as u64),
            byte_offset: Some(USize64(offset as u64)),
            byte_stride: None,
            name: None,
            target: target.map(Checked::Valid),
            extensions: None,
            extras: None,
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn accessor(
        &mut self,
        bytes: &[u8],
        target: Option<json::buffer::Target>,
        count: usize,
        component: json::accessor::ComponentType,
        kind: json::accessor::Type,
        bounds: Option<(Value, Value)>,
        name: &str,
    ) -> json::Index<json::Accessor> {
        let view = self.view(bytes, target);
        let (min, max) = bounds.unzip();
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64(count as u64),
            component_type: Checked::Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: None,
            type_: Checked::Valid(kind),
            min,
            max,
            name: Some(name.to_string()),
            normalized: false,
            sparse: None,
        })
    }

    pub(crate) fn vec3_attribute(
        &mut self,
        values: &[[f32; 3]],
        name: &str,
    ) -> json::Index<json::Accessor> {
        let bounds = component_bounds(values.iter().map(|v| v.as_slice()), 3);
        self.accessor(
            &f32_bytes(values.as_flattened()),
            Some(json::buffer::Target::ArrayBuffer),
            values.len(),
            json::accessor::ComponentType::F32,
            json::accessor::Type::Vec3,
            Some(bounds),
            name,
        )
    }

    /// A VEC3 morph-target attribute stored sparse: only the vertices it moves (the rest
    /// read as zero), or no data at all when it moves none. Dense when sparse would not
    /// be smaller. min/max cover the zeros too, as glTF defines them on the whole array.
    pub(crate) fn sparse_vec3_attribute(
        &mut self,
        values: &[[f32; 3]],
        name: &str,
    ) -> json::Index<json::Accessor> {
        let moved: Vec<u32> = (0..values.len() as u32)
            .filter(|&i| values[i as usize] != [0.0; 3])
            .collect();
        let entry = 12 + if small_indices(values.len()) { 2 } else { 4 };
        if moved.len() * entry >= values.len() * 12 {
            return self.vec3_attribute(values, name);
        }
        let (mut min, mut max) = ([0.0f32; 3], [0.0f32; 3]);
        for &i in &moved {
            for k in 0..3 {
                min[k] = min[k].min(values[i as usize][k]);
                max[k] = max[k].max(values[i as usize][k]);
            }
        }
        let sparse = (!moved.is_empty()).then(|| {
            let (index_data, component) = index_bytes(&moved, values.len());
            let picked: Vec<f32> = moved.iter().flat_map(|&i| values[i as usize]).collect();
            // Sparse data views carry no buffer target (glTF 2.0, 3.6.2.4).
            let indices = self.view(&index_data, None);
            let data = self.view(&f32_bytes(&picked), None);
            json::accessor::sparse::Sparse {
                count: USize64(moved.len() as u64),
                indices: json::accessor::sparse::Indices {
                    buffer_view: indices,
                    byte_offset: USize64(0),
                    component_type: Checked::Valid(json::accessor::IndexComponentType(component)),
                    extensions: None,
                    extras: Default::default(),
                },
                values: json::accessor::sparse::Values {
                    buffer_view: data,
                    byte_offset: USize64(0),
                    extensions: None,
                    extras: Default::default(),
                },
                extensions: None,
                extras: Default::default(),
            }
        });
        let to_json = |v: [f32; 3]| Value::from(v.map(f64::from).to_vec());
        self.root.push(json::Accessor {
            buffer_view: None,
            byte_offset: None,
            count: USize64(values.len() as u64),
            component_type: Checked::Valid(json::accessor::GenericComponentType(
                json::accessor::ComponentType::F32,
            )),
            extensions: None,
            extras: Default::default(),
            type_: Checked::Valid(json::accessor::Type::Vec3),
            min: Some(to_json(min)),
            max: Some(to_json(max)),
            name: Some(name.to_string()),
            normalized: false,
            sparse,
        })
    }

    /// Linear RGB per vertex (`COLOR_0`).
    pub(crate) fn colour_attribute(&mut self, values: &[[f32; 3]]) -> json::Index<json::Accessor> {
        self.accessor(
            &f32_bytes(values.as_flattened()),
            Some(json::buffer::Target::ArrayBuffer),
            values.len(),
            json::accessor::ComponentType::F32,
            json::accessor::Type::Vec3,
            None,
            "colours",
        )
    }

    fn vec2_attribute(&mut self, values: &[[f32; 2]]) -> json::Index<json::Accessor> {
        self.accessor(
            &f32_bytes(values.as_flattened()),
            Some(json::buffer::Target::ArrayBuffer),
            values.len(),
            json::accessor::ComponentType::F32,
            json::accessor::Type::Vec2,
            None,
            "texcoords",
        )
    }

    pub(crate) fn indices(
        &mut self,
        indices: &[u32],
        vertex_count: usize,
    ) -> json::Index<json::Accessor> {
        let (bytes, component) = index_bytes(indices, vertex_count);
        self.accessor(
            &bytes,
            Some(json::buffer::Target::ElementArrayBuffer),
            indices.len(),
            component,
            json::accessor::Type::Scalar,
            None,
            "indices",
        )
    }

    /// Animation data (no buffer-view target); `bounds` adds min/max (required for
    /// sampler inputs).
    pub(crate) fn scalar_accessor(
        &mut self,
        values: &[f32],
        bounds: bool,
        name: &str,
    ) -> json::Index<json::Accessor> {
        let bounds = bounds.then(|| component_bounds(values.chunks(1), 1));
        self.accessor(
            &f32_bytes(values),
            None,
            values.len(),
            json::accessor::ComponentType::F32,
            json::accessor::Type::Scalar,
            bounds,
            name,
        )
    }

    pub(crate) fn vec4_accessor(
        &mut self,
        values: &[[f32; 4]],
        name: &str,
    ) -> json::Index<json::Accessor> {
        self.accessor(
            &f32_bytes(values.as_flattened()),
            None,
            values.len(),
            json::accessor::ComponentType::F32,
            json::accessor::Type::Vec4,
            None,
            name,
        )
    }

    /// The head mesh: base positions, UVs, indices and one morph target per component,
    /// expanded to the glTF vertices of `layout`.
    fn morph_mesh(
        &mut self,
        layout: &VertexLayout,
        morphs: &Morphs,
    ) -> Result<json::Index<json::Mesh>> {
        let k = morphs.targets.len();
        let gltf_vertices: Vec<[f32; 3]> = layout
            .source
            .iter()
            .map(|&s| morphs.base[s as usize])
            .collect();
        let position = self.vec3_attribute(&gltf_vertices, "positions");
        let mut attributes = BTreeMap::new();
        attributes.insert(Checked::Valid(json::mesh::Semantic::Positions), position);
        if let Some(uvs) = &layout.uvs {
            let texcoord = self.vec2_attribute(uvs);
            attributes.insert(Checked::Valid(json::mesh::Semantic::TexCoords(0)), texcoord);
        }
        let indices = self.indices(&layout.indices, layout.source.len());
        let morph_targets: Vec<json::mesh::MorphTarget> = morphs
            .targets
            .iter()
            .enumerate()
            .map(|(j, deltas)| {
                let expanded: Vec<[f32; 3]> =
                    layout.source.iter().map(|&s| deltas[s as usize]).collect();
                json::mesh::MorphTarget {
                    positions: Some(self.vec3_attribute(&expanded, &format!("pca_{j:02}"))),
                    normals: None,
                    tangents: None,
                }
            })
            .collect();
        let target_names: Vec<String> = (0..k).map(|j| format!("pca_{j:02}")).collect();
        Ok(self.root.push(json::Mesh {
            extensions: None,
            extras: raw(&json!({ "targetNames": target_names }))?,
            name: Some("head".to_string()),
            primitives: vec![json::mesh::Primitive {
                attributes,
                extensions: None,
                extras: None,
                indices: Some(indices),
                material: None,
                mode: Checked::Valid(json::mesh::Mode::Triangles),
                targets: (k > 0).then_some(morph_targets),
            }],
            weights: (k > 0).then_some(morphs.rest_weights.clone()),
        }))
    }

    /// The scene every hava GLB shares: node `head_pivot` (at the pose pivot, its rotation
    /// animated) -> node `head` (translated back, holding `mesh`, its morph weights
    /// animated), one animation `talking` with a key per frame, and `extras` on the asset
    /// and the scene.
    pub(crate) fn head_scene(
        &mut self,
        mesh: json::Index<json::Mesh>,
        pivot: Option<[f32; 3]>,
        times: &[f32],
        weights: Option<&[f32]>,
        rotations: Option<&[[f32; 4]]>,
        extras: &Value,
    ) -> Result<()> {
        let head = json::Index::<json::Node>::new(self.root.nodes.len() as u32 + 1);
        let pivot_node = self.root.push(json::Node {
            children: Some(vec![head]),
            name: Some("head_pivot".to_string()),
            translation: pivot,
            ..Default::default()
        });
        let head_node = self.root.push(json::Node {
            mesh: Some(mesh),
            name: Some("head".to_string()),
            translation: pivot.map(|c| c.map(|x| -x)),
            ..Default::default()
        });
        debug_assert_eq!(head_node, head);

        let mut samplers = Vec::new();
        let mut channels = Vec::new();
        if weights.is_some() || rotations.is_some() {
            let input = self.scalar_accessor(times, true, "time");
            let mut channel = |output: json::Index<json::Accessor>, node, property| {
                samplers.push(json::animation::Sampler {
                    extensions: None,
                    extras: None,
                    input,
                    interpolation: Checked::Valid(json::animation::Interpolation::Linear),
                    output,
                });
                channels.push(json::animation::Channel {
                    sampler: json::Index::new(samplers.len() as u32 - 1),
                    target: json::animation::Target {
                        extensions: None,
                        extras: None,
                        node,
                        path: Checked::Valid(property),
                    },
                    extensions: None,
                    extras: None,
                });
            };
            if let Some(weights) = weights {
                let output = self.scalar_accessor(weights, false, "morph_weights");
                channel(
                    output,
                    head_node,
                    json::animation::Property::MorphTargetWeights,
                );
            }
            if let Some(rotations) = rotations {
                let output = self.vec4_accessor(rotations, "head_rotation");
                channel(output, pivot_node, json::animation::Property::Rotation);
            }
            self.root.animations.push(json::Animation {
                extensions: None,
                extras: None,
                channels,
                name: Some("talking".to_string()),
                samplers,
            });
        }
        let scene = self.root.push(json::Scene {
            extensions: None,
            extras: raw(extras)?,
            name: Some("hava".to_string()),
            nodes: vec![pivot_node],
        });
        self.root.scene = Some(scene);
        self.root.asset = json::Asset {
            generator: Some(format!("hava-export {}", env!("CARGO_PKG_VERSION"))),
            extras: raw(extras)?,
            ..Default::default()
        };
        Ok(())
    }

    /// The GLB container: header, JSON chunk (padded with spaces), BIN chunk (padded with
    /// zeros).
    pub(crate) fn into_glb(mut self, path: &Path) -> Result<Vec<u8>> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.root.buffers = vec![json::Buffer {
            byte_length: USize64(self.bin.len() as u64),
            name: None,
            uri: None,
            extensions: None,
            extras: None,
        }];
        let mut text = self
            .root
            .to_vec()
            .map_err(|e| ExportError::output(path, format!("cannot encode the glTF JSON: {e}")))?;
        while !text.len().is_multiple_of(4) {
            text.push(b' ');
        }
        let total = 12 + 8 + text.len() + 8 + self.bin.len();
        let total32 = u32::try_from(total).map_err(|_| {
            ExportError::output(
                path,
                format!("{total} bytes exceed the GLB format's 4 GiB limit"),
            )
        })?;
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&total32.to_le_bytes());
        out.extend_from_slice(&(text.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&text);
        out.extend_from_slice(&(self.bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&self.bin);
        Ok(out)
    }
}

fn f32_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Whether indices into `vertex_count` vertices are stored as u16 (else u32).
fn small_indices(vertex_count: usize) -> bool {
    vertex_count <= usize::from(u16::MAX)
}

/// Vertex indices as glTF stores them: u16 when every vertex of `vertex_count` fits, else
/// u32 (little-endian).
fn index_bytes(indices: &[u32], vertex_count: usize) -> (Vec<u8>, json::accessor::ComponentType) {
    if small_indices(vertex_count) {
        let bytes = indices
            .iter()
            .flat_map(|&i| (i as u16).to_le_bytes())
            .collect();
        (bytes, json::accessor::ComponentType::U16)
    } else {
        let bytes = indices.iter().flat_map(|i| i.to_le_bytes()).collect();
        (bytes, json::accessor::ComponentType::U32)
    }
}

/// Per-component min and max as JSON arrays (the exact f32 values, as the validator checks).
fn component_bounds<'a>(values: impl Iterator<Item = &'a [f32]>, width: usize) -> (Value, Value) {
    let mut min = vec![f32::INFINITY; width];
    let mut max = vec![f32::NEG_INFINITY; width];
    for v in values {
        for a in 0..width {
            min[a] = min[a].min(v[a]);
            max[a] = max[a].max(v[a]);
        }
    }
    let to_json = |v: Vec<f32>| Value::from(v.into_iter().map(f64::from).collect::<Vec<f64>>());
    (to_json(min), to_json(max))
}
