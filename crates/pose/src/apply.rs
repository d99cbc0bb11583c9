//! Applying a head pose to mesh vertices: for frame `i` with rotation vector `p_i`, pivot
//! `c` and per-vertex weight `w_v` in `[0, 1]`, `v' = c + R(w_v p_i) (v - c)` (the
//! head turns rigidly on the neck: full weight on the head, falling to a fraction on the neck and shoulders).
//!
//! Speed: a [`PoseRig`] groups the vertices by their (bit-identical) weight once; each frame
//! then builds one rotation matrix per distinct weight and does one 3x3 matrix-vector
//! product per vertex. With no weights (or all equal) that is a single matrix per frame; a
//! continuous falloff at worst costs one small sin/cos per vertex per frame. Arithmetic is
//! f64, vertices are f32 in and out; a weight-0 vertex, the pivot itself and the identity
//! pose reproduce their input bit for bit.

use crate::PoseError;
use crate::rotation::{Axis, Matrix3, Rotation, check_finite};
use crate::track::PoseTrack;

/// A pivot and optional per-vertex weights, ready to pose frames of one mesh topology.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseRig {
    pivot: [f64; 3],
    weights: Option<WeightGroups>,
}

#[derive(Debug, Clone, PartialEq)]
struct WeightGroups {
    /// The distinct weights.
    values: Vec<f64>,
    /// For each vertex, its index into `values`.
    group_of: Vec<u32>,
}

impl PoseRig {
    /// A rig rotating about `pivot`; `weights` (one per vertex, each in `[0, 1]`) scale the
    /// rotation per vertex, `None` moves every vertex rigidly.
    pub fn new(pivot: [f32; 3], weights: Option<&[f32]>) -> Result<PoseRig, PoseError> {
        let pivot = pivot.map(f64::from);
        check_finite(&pivot, "pose pivot")?;
        let weights = match weights {
            None => None,
            Some(w) => Some(group_weights(w)?),
        };
        Ok(PoseRig { pivot, weights })
    }

    /// The pivot.
    pub fn pivot(&self) -> [f32; 3] {
        self.pivot.map(|c| c as f32)
    }

    /// The number of vertices the weights were given for (`None`: any count).
    pub fn vertex_count(&self) -> Option<usize> {
        self.weights.as_ref().map(|w| w.group_of.len())
    }

    /// Poses one frame: `out[v] = c + R(w_v p) (vertices[v] - c)`.
    pub fn apply(
        &self,
        vertices: &[[f32; 3]],
        rotvec: [f64; 3],
        out: &mut [[f32; 3]],
    ) -> Result<(), PoseError> {
        if out.len() != vertices.len() {
            return Err(PoseError::LengthMismatch {
                what: "vertices in the output buffer",
                expected: vertices.len(),
                actual: out.len(),
            });
        }
        let mut matrices = Vec::new();
        self.prepare(rotvec, vertices.len(), &mut matrices)?;
        for (v, (src, dst)) in vertices.iter().zip(out.iter_mut()).enumerate() {
            *dst = self.transform(&matrices, v, *src);
        }
        Ok(())
    }

    /// Poses one frame in place.
    pub fn apply_in_place(
        &self,
        vertices: &mut [[f32; 3]],
        rotvec: [f64; 3],
    ) -> Result<(), PoseError> {
        let mut matrices = Vec::new();
        self.prepare(rotvec, vertices.len(), &mut matrices)?;
        self.transform_in_place(&matrices, vertices);
        Ok(())
    }

    /// Poses a whole sequence in place: `frames` holds `track.len()` frames of
    /// `vertices_per_frame` vertices each, frame after frame (the layout of a (T, N, 3)
    /// array); frame `i` gets `track`'s rotation `i`.
    pub fn apply_sequence(
        &self,
        frames: &mut [[f32; 3]],
        vertices_per_frame: usize,
        track: &PoseTrack,
    ) -> Result<(), PoseError> {
        let expected = track
            .len()
            .checked_mul(vertices_per_frame)
            .ok_or(PoseError::Degenerate(format!(
                "{} frames of {vertices_per_frame} vertices overflow",
                track.len()
            )))?;
        if frames.len() != expected {
            return Err(PoseError::LengthMismatch {
                what: "vertices in the mesh sequence (pose frames x vertices per frame)",
                expected,
                actual: frames.len(),
            });
        }
        if vertices_per_frame == 0 {
            return Ok(());
        }
        let mut matrices = Vec::new();
        for (frame, rotvec) in frames
            .chunks_exact_mut(vertices_per_frame)
            .zip(track.rotvecs())
        {
            self.prepare(*rotvec, vertices_per_frame, &mut matrices)?;
            self.transform_in_place(&matrices, frame);
        }
        Ok(())
    }

    /// One matrix per weight group (a single one without weights) for this frame, or
    /// `None` entries for groups whose rotation is the identity.
    fn prepare(
        &self,
        rotvec: [f64; 3],
        vertex_count: usize,
        matrices: &mut Vec<Option<Matrix3>>,
    ) -> Result<(), PoseError> {
        check_finite(&rotvec, "pose rotation vector")?;
        matrices.clear();
        let matrix_for = |w: f64| {
            let scaled = rotvec.map(|c| c * w);
            (scaled != [0.0; 3]).then(|| Rotation::from_rotvec(scaled).to_matrix())
        };
        match &self.weights {
            None => matrices.push(matrix_for(1.0)),
            Some(groups) => {
                if groups.group_of.len() != vertex_count {
                    return Err(PoseError::LengthMismatch {
                        what: "vertices (the pose weights were given for another count)",
                        expected: groups.group_of.len(),
                        actual: vertex_count,
                    });
                }
                matrices.extend(groups.values.iter().map(|w| matrix_for(*w)));
            }
        }
        Ok(())
    }

    fn group(&self, v: usize) -> usize {
        self.weights.as_ref().map_or(0, |g| g.group_of[v] as usize)
    }

    fn transform(&self, matrices: &[Option<Matrix3>], v: usize, p: [f32; 3]) -> [f32; 3] {
        match &matrices[self.group(v)] {
            None => p,
            Some(m) => {
                let c = self.pivot;
                let d = [
                    f64::from(p[0]) - c[0],
                    f64::from(p[1]) - c[1],
                    f64::from(p[2]) - c[2],
                ];
                std::array::from_fn(|r| {
                    (c[r] + m[r][0] * d[0] + m[r][1] * d[1] + m[r][2] * d[2]) as f32
                })
            }
        }
    }

    fn transform_in_place(&self, matrices: &[Option<Matrix3>], vertices: &mut [[f32; 3]]) {
        if self.weights.is_none() && matrices[0].is_none() {
            return;
        }
        for (v, p) in vertices.iter_mut().enumerate() {
            *p = self.transform(matrices, v, *p);
        }
    }
}

fn group_weights(weights: &[f32]) -> Result<WeightGroups, PoseError> {
    for (index, &value) in weights.iter().enumerate() {
        if !(0.0..=1.0).contains(&value) {
            return Err(PoseError::InvalidWeight { index, value });
        }
    }
    // Distinct weights by bit pattern (-0.0 folded into 0.0), sorted for binary search.
    let key = |w: f32| (w + 0.0).to_bits();
    let mut distinct: Vec<u32> = weights.iter().map(|w| key(*w)).collect();
    distinct.sort_unstable();
    distinct.dedup();
    let group_of = weights
        .iter()
        .map(|w| {
            distinct
                .binary_search(&key(*w))
                .expect("weight was collected") as u32
        })
        .collect();
    Ok(WeightGroups {
        values: distinct
            .iter()
            .map(|b| f64::from(f32::from_bits(*b)))
            .collect(),
        group_of,
    })
}

/// Poses one frame: `out[v] = pivot + R(w_v rotvec) (vertices[v] - pivot)`, `w_v = 1` when
/// `weights` is `None`. For many frames of one mesh build a [`PoseRig`] once instead.
pub fn apply_pose(
    vertices: &[[f32; 3]],
    rotvec: [f64; 3],
    pivot: [f32; 3],
    weights: Option<&[f32]>,
    out: &mut [[f32; 3]],
) -> Result<(), PoseError> {
    PoseRig::new(pivot, weights)?.apply(vertices, rotvec, out)
}

/// [`apply_pose`] in place.
pub fn apply_pose_in_place(
    vertices: &mut [[f32; 3]],
    rotvec: [f64; 3],
    pivot: [f32; 3],
    weights: Option<&[f32]>,
) -> Result<(), PoseError> {
    PoseRig::new(pivot, weights)?.apply_in_place(vertices, rotvec)
}

/// Poses a sequence in place (see [`PoseRig::apply_sequence`] for the layout).
pub fn apply_pose_sequence(
    frames: &mut [[f32; 3]],
    vertices_per_frame: usize,
    track: &PoseTrack,
    pivot: [f32; 3],
    weights: Option<&[f32]>,
) -> Result<(), PoseError> {
    PoseRig::new(pivot, weights)?.apply_sequence(frames, vertices_per_frame, track)
}

/// The default pivot for a mesh with +Y up; see [`default_pivot_along`].
pub fn default_pivot(vertices: &[[f32; 3]]) -> Result<[f32; 3], PoseError> {
    default_pivot_along(vertices, Axis::Y)
}

/// A pivot "below the centroid" for an arbitrary head mesh: the centroid, moved along the
/// up axis to halfway between the centroid's height and the lowest vertex. For the FLAME
/// template (head and neck, centred at the origin) this lands at chin height in the middle
/// of the skull's depth, close to where the neck joint turns the head; meshes with shoulders
/// get a lower pivot. Use the model's joint instead when one is known.
pub fn default_pivot_along(vertices: &[[f32; 3]], up: Axis) -> Result<[f32; 3], PoseError> {
    if vertices.is_empty() {
        return Err(PoseError::Empty("mesh (no vertices for a pivot)"));
    }
    let mut sum = [0.0f64; 3];
    let mut lowest = f64::INFINITY;
    for (i, v) in vertices.iter().enumerate() {
        let v = v.map(f64::from);
        check_finite(&v, &format!("vertex {i}"))?;
        for c in 0..3 {
            sum[c] += v[c];
        }
        lowest = lowest.min(v[up.index()]);
    }
    let mut pivot = sum.map(|s| s / vertices.len() as f64);
    pivot[up.index()] = 0.5 * (pivot[up.index()] + lowest);
    Ok(pivot.map(|c| c as f32))
}

/// Per-vertex weights from height along an up axis: 1 at and above `full_weight_at`,
/// `floor_weight` at and below `floor_at`, linear in between.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeightFalloff {
    pub up_axis: Axis,
    pub full_weight_at: f32,
    pub floor_at: f32,
    pub floor_weight: f32,
}

impl HeightFalloff {
    /// The weight [`HeightFalloff::for_mesh`] leaves at the lowest vertex: the bottom of the
    /// neck still follows a fifth of the head's rotation, so a bust turns a little rather
    /// than the neck shearing against a fixed cut.
    pub const DEFAULT_FLOOR_WEIGHT: f32 = 0.2;

    /// The default for a +Y-up mesh posed about `pivot`: full weight at and above the
    /// pivot's height, falling linearly to [`HeightFalloff::DEFAULT_FLOOR_WEIGHT`] at the
    /// lowest vertex.
    pub fn for_mesh(vertices: &[[f32; 3]], pivot: [f32; 3]) -> Result<HeightFalloff, PoseError> {
        if vertices.is_empty() {
            return Err(PoseError::Empty("mesh (no vertices for a weight falloff)"));
        }
        let up = Axis::Y;
        let mut lowest = f32::INFINITY;
        for (i, v) in vertices.iter().enumerate() {
            check_finite(&v.map(f64::from), &format!("vertex {i}"))?;
            lowest = lowest.min(v[up.index()]);
        }
        let full = pivot[up.index()];
        check_finite(&[f64::from(full)], "pose pivot")?;
        Ok(HeightFalloff {
            up_axis: up,
            full_weight_at: full,
            floor_at: lowest.min(full),
            floor_weight: HeightFalloff::DEFAULT_FLOOR_WEIGHT,
        })
    }

    /// The weight of every vertex. Errors: non-finite parameters or vertices,
    /// `floor_at > full_weight_at`, `floor_weight` outside `[0, 1]`.
    pub fn weights(&self, vertices: &[[f32; 3]]) -> Result<Vec<f32>, PoseError> {
        let (full, floor, floor_weight) = (
            f64::from(self.full_weight_at),
            f64::from(self.floor_at),
            f64::from(self.floor_weight),
        );
        check_finite(&[full, floor, floor_weight], "weight falloff parameters")?;
        if floor > full {
            return Err(PoseError::InvalidFalloff(format!(
                "floor height {floor} is above the full-weight height {full}"
            )));
        }
        if !(0.0..=1.0).contains(&floor_weight) {
            return Err(PoseError::InvalidFalloff(format!(
                "floor weight {floor_weight} is not in [0, 1]"
            )));
        }
        let axis = self.up_axis.index();
        vertices
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let h = f64::from(v[axis]);
                check_finite(&[h], &format!("vertex {i} height"))?;
                let w = if h >= full {
                    1.0
                } else if h <= floor {
                    floor_weight
                } else {
                    floor_weight + (1.0 - floor_weight) * (h - floor) / (full - floor)
                };
                Ok(w as f32)
            })
            .collect()
    }
}
