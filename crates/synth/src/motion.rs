//! Per-frame controls (visemes, blink, brow) to vertex positions through a resolved rig.
//!
//! Order of operations per frame, all on the subject's rest template:
//! 1. lip shapes as displacements: rounding protrudes the lip area and pulls the corners
//!    toward the mouth centre, spreading pulls them outward, a labiodental lifts the lower
//!    lip up and back to the upper teeth, closure presses the lips together;
//! 2. the jaw rotates about its pivot by `jaw * max_deg`, each vertex by its jaw weight;
//!    on the lower lip that weight is reduced by closure / labiodental contact, so the lips
//!    meet whatever the jaw does (as in /abi/);
//! 3. the eyelids rotate about the eyeball centres (blink), the brows translate up.

use crate::rig::{ResolvedRig, dot};
use crate::viseme::Viseme;

/// Everything that drives one frame of face motion.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaceControls {
    pub viseme: Viseme,
    /// 0 open eyes, 1 closed.
    pub blink: f64,
    /// Brow raise, about -0.3..1.
    pub brow: f64,
}

/// Rotates `p` about the axis through `pivot` along unit `axis` by `angle` radians.
fn rotate_about(p: [f64; 3], pivot: [f64; 3], axis: [f64; 3], angle: f64) -> [f64; 3] {
    let v = [p[0] - pivot[0], p[1] - pivot[1], p[2] - pivot[2]];
    let (s, c) = angle.sin_cos();
    let k = axis;
    let kxv = [
        k[1] * v[2] - k[2] * v[1],
        k[2] * v[0] - k[0] * v[2],
        k[0] * v[1] - k[1] * v[0],
    ];
    let kv = dot(k, v);
    std::array::from_fn(|i| pivot[i] + v[i] * c + kxv[i] * s + k[i] * kv * (1.0 - c))
}

/// Precomputed dense weights for fast per-frame deformation.
#[derive(Debug, Clone)]
pub struct Deformer {
    rig: ResolvedRig,
    jaw: Vec<f32>,
    upper: Vec<f32>,
    lower: Vec<f32>,
    area: Vec<f32>,
    corners: Vec<f32>,
    lids: Vec<(Vec<f32>, Vec<f32>, [f64; 3])>,
    brows: Vec<f32>,
    /// Vertices any control can move (others are copied).
    active: Vec<u32>,
}

impl Deformer {
    pub fn new(rig: ResolvedRig) -> Deformer {
        let n = rig.num_vertices;
        let s = &rig.spec;
        let dense = |name: &str| rig.group(name).dense(n);
        let jaw = dense(&s.jaw.group);
        let upper = dense(&s.lips.upper);
        let lower = dense(&s.lips.lower);
        let area = dense(&s.lips.area);
        let mut corners = vec![0.0f32; n];
        for g in &s.lips.corners {
            for (c, w) in corners.iter_mut().zip(dense(g)) {
                *c = c.max(w);
            }
        }
        let lids: Vec<_> = s
            .eyes
            .iter()
            .map(|e| {
                (
                    dense(&e.upper_lid),
                    dense(&e.lower_lid),
                    rig.point(&e.centre),
                )
            })
            .collect();
        let brows = s
            .brows
            .as_ref()
            .map_or_else(|| vec![0.0; n], |b| dense(&b.group));
        let active = (0..n)
            .filter(|&v| {
                jaw[v] > 0.0
                    || upper[v] > 0.0
                    || lower[v] > 0.0
                    || area[v] > 0.0
                    || corners[v] > 0.0
                    || brows[v] > 0.0
                    || lids.iter().any(|l| l.0[v] > 0.0 || l.1[v] > 0.0)
            })
            .map(|v| v as u32)
            .collect();
        Deformer {
            rig,
            jaw,
            upper,
            lower,
            area,
            corners,
            lids,
            brows,
            active,
        }
    }

    pub fn rig(&self) -> &ResolvedRig {
        &self.rig
    }

    /// Writes the deformed `rest` into `out` (same length).
    pub fn deform(&self, rest: &[[f32; 3]], c: &FaceControls, out: &mut [[f32; 3]]) {
        out.copy_from_slice(rest);
        let rig = &self.rig;
        let s = &rig.spec;
        let mm = s.units_per_mm;
        let (up, fwd, right) = (rig.up, rig.forward, rig.right);
        let centre = rig.point(&s.lips.centre);
        let jaw_pivot = rig.point(&s.jaw.pivot);
        let jaw_axis = crate::rig::normalize(s.jaw.axis).unwrap_or([1.0, 0.0, 0.0]);
        let jaw_angle = c.viseme.jaw.clamp(0.0, 1.0) * s.jaw.max_deg.to_radians();
        let v = c.viseme;
        let contact = v.close.max(0.85 * v.bite).clamp(0.0, 1.0);
        let lids_upper = s.blink.as_ref().map_or(0.0, |b| b.upper_deg.to_radians()) * c.blink;
        let lids_lower = s.blink.as_ref().map_or(0.0, |b| b.lower_deg.to_radians()) * c.blink;
        let brow_mm = s.brows.as_ref().map_or(0.0, |b| b.raise_mm) * c.brow;
        for &vi in &self.active {
            let i = vi as usize;
            let mut p = rest[i].map(f64::from);
            let lateral = dot(
                [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]],
                right,
            )
            .signum();
            let mut d = [0.0f64; 3];
            let mut add = |dir: [f64; 3], amount_mm: f64| {
                for k in 0..3 {
                    d[k] += dir[k] * amount_mm * mm;
                }
            };
            let (ul, ll, area, corner) = (
                f64::from(self.upper[i]),
                f64::from(self.lower[i]),
                f64::from(self.area[i]),
                f64::from(self.corners[i]),
            );
            add(fwd, v.round * s.lips.protrude_mm * area);
            add(right, -lateral * v.round * s.lips.narrow_mm * corner);
            add(right, lateral * v.spread * s.lips.spread_mm * corner);
            add(fwd, -0.3 * v.spread * s.lips.spread_mm * corner);
            add(up, v.bite * s.lips.bite_up_mm * ll);
            add(fwd, -v.bite * s.lips.bite_back_mm * ll);
            add(up, -v.close * s.lips.press_mm * ul);
            add(up, v.close * s.lips.press_mm * ll);
            for k in 0..3 {
                p[k] += d[k];
            }
            let jaw_weight = f64::from(self.jaw[i]) * (1.0 - contact * ll);
            if jaw_weight > 0.0 && jaw_angle != 0.0 {
                p = rotate_about(p, jaw_pivot, jaw_axis, jaw_angle * jaw_weight);
            }
            for (upper, lower, eye) in &self.lids {
                let (wu, wl) = (f64::from(upper[i]), f64::from(lower[i]));
                if wu > 0.0 {
                    p = rotate_about(p, *eye, right, lids_upper * wu);
                }
                if wl > 0.0 {
                    p = rotate_about(p, *eye, right, -lids_lower * wl);
                }
            }
            let wb = f64::from(self.brows[i]);
            if wb > 0.0 {
                for k in 0..3 {
                    p[k] += up[k] * brow_mm * mm * wb;
                }
            }
            out[i] = p.map(|x| x as f32);
        }
    }

    /// Vertical lip gap (mesh units) of a deformed frame: the distance along `up` between
    /// the centres of the upper and lower lip near the mouth's midline, as tests and
    /// diagnostics measure opening.
    pub fn lip_gap(&self, frame: &[[f32; 3]]) -> f64 {
        let rig = &self.rig;
        let centre = rig.point(&rig.spec.lips.centre);
        let band = 6.0 * rig.spec.units_per_mm;
        let mean_height = |weights: &[f32]| {
            let (mut sum, mut total) = (0.0f64, 0.0f64);
            for (i, &w) in weights.iter().enumerate() {
                let p = frame[i].map(f64::from);
                let lateral = dot(
                    [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]],
                    rig.right,
                );
                if w > 0.9 && lateral.abs() < band {
                    sum += dot(p, rig.up);
                    total += 1.0;
                }
            }
            sum / total.max(1.0)
        };
        mean_height(&self.upper) - mean_height(&self.lower)
    }
}
