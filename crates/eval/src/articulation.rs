//! Articulation metrics: does the mouth do what the truth's does?
//!
//! Two distances are followed over time on the predicted and the true meshes:
//! - the inner-lip gap, `(v_upper_lip - v_lower_lip) . up` (the default face: vertices
//!   13/14; `up` the rig's axis), signed: lips that press past each other read below 0;
//! - the mouth width, `|v_left_corner - v_right_corner|` (outer lip corners 291/61).
//!
//! The gap is the vertical component rather than the distance `|v13 - v14|` because closed
//! lips interpenetrate in the synthetic corpus (a bilabial presses each lip past the seam,
//! a labiodental tucks the lower lip under the upper): there `|v13 - v14|` never falls below
//! ~1.6 mm on most heads (1 mm in 0.05% of frames), while the signed gap is below 1 mm in a
//! fifth of them. For open lips the two agree within the lips' small depth offset.
//!
//! Both are in mm and are also reported divided by the template's inter-ocular distance
//! (`|v_left_eye - v_right_eye|`, outer eye corners 263/33), the scale that makes faces of
//! different sizes (and tracked video) comparable. Per sequence and pooled over sequences:
//! - the Pearson correlation of prediction and truth (`None` when either is constant);
//! - the amplitude ratio, `(p95 - p5)` of the prediction over that of the truth (numpy's
//!   default linear percentiles);
//! - closure recall: of the frames where the truth's lips are closed (gap < 1 mm), the share
//!   where the prediction's gap < 1.5 mm; closure precision the converse (of the frames where
//!   the prediction's gap < 1 mm, the share where the truth's < 1.5 mm).
//!
//! Pooled values use every frame of every sequence, each distance taken relative to its
//! sequence's template (so different head shapes do not correlate by themselves) and divided
//! by that template's inter-ocular distance. `scripts/fixtures/articulation.py` computes the
//! same in numpy; `tests/articulation.rs` compares.

use serde::{Deserialize, Serialize};

use crate::error::{EvalError, Result};

/// A truth frame counts as closed below this lip gap (mm).
pub const CLOSED_MM: f64 = 1.0;
/// A frame of the other side counts as matching a closure below this gap (mm).
pub const CLOSED_TOLERANCE_MM: f64 = 1.5;

/// Names of the rig's `[landmarks]` the metrics need.
pub const LANDMARK_NAMES: [&str; 6] = [
    "upper_lip",
    "lower_lip",
    "left_corner",
    "right_corner",
    "left_eye",
    "right_eye",
];

/// The tracked vertices of one topology.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Landmarks {
    /// Unit vector the lip gap is measured along (the rig's `up`).
    pub up: [f64; 3],
    pub upper_lip: u32,
    pub lower_lip: u32,
    pub left_corner: u32,
    pub right_corner: u32,
    pub left_eye: u32,
    pub right_eye: u32,
}

impl Landmarks {
    /// From a resolved rig's `[landmarks]`; the error names the missing ones.
    pub fn from_rig(rig: &hava_rig::ResolvedRig, origin: &str) -> Result<Self> {
        let missing: Vec<&str> = LANDMARK_NAMES
            .iter()
            .copied()
            .filter(|n| !rig.landmarks.contains_key(*n))
            .collect();
        if !missing.is_empty() {
            return Err(EvalError::Input(format!(
                "{origin}: the rig's [landmarks] lacks {} (articulation metrics need {})",
                missing.join(", "),
                LANDMARK_NAMES.join(", ")
            )));
        }
        let v = |n: &str| rig.landmarks[n];
        Ok(Self {
            up: rig.up,
            upper_lip: v("upper_lip"),
            lower_lip: v("lower_lip"),
            left_corner: v("left_corner"),
            right_corner: v("right_corner"),
            left_eye: v("left_eye"),
            right_eye: v("right_eye"),
        })
    }

    fn max_index(&self) -> u32 {
        [
            self.upper_lip,
            self.lower_lip,
            self.left_corner,
            self.right_corner,
            self.left_eye,
            self.right_eye,
        ]
        .into_iter()
        .max()
        .unwrap_or(0)
    }

    /// `(gap, width, inter-ocular distance)` of one frame of points, in their units.
    pub fn mouth(&self, points: &[[f32; 3]]) -> (f64, f64, f64) {
        let at = |i: u32| points[i as usize].map(f64::from);
        let (gap, width) = self.measure(&at);
        (gap, width, distance(at(self.left_eye), at(self.right_eye)))
    }

    /// `(gap, width)` of one frame (`N x 3` values or points), in its units.
    fn measure(&self, frame: &dyn Fn(u32) -> [f64; 3]) -> (f64, f64) {
        let (u, l) = (frame(self.upper_lip), frame(self.lower_lip));
        let gap = (0..3).map(|k| (u[k] - l[k]) * self.up[k]).sum();
        (
            gap,
            distance(frame(self.left_corner), frame(self.right_corner)),
        )
    }
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Correlation, amplitude ratio and range of one distance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DistanceAgreement {
    /// Pearson correlation of prediction and truth; `None` when either is constant.
    pub correlation: Option<f64>,
    /// `(p95 - p5)` of the prediction over that of the truth; `None` when the truth's is 0.
    pub amplitude_ratio: Option<f64>,
    /// The truth's and the prediction's p5 and p95, in mm.
    pub truth_p5_mm: f64,
    pub truth_p95_mm: f64,
    pub predicted_p5_mm: f64,
    pub predicted_p95_mm: f64,
}

/// Closure agreement; `None` where no frame is closed on the side counted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Closure {
    pub recall: Option<f64>,
    pub precision: Option<f64>,
    /// Frames whose true gap is below [`CLOSED_MM`].
    pub truth_closed_frames: usize,
    /// Frames whose predicted gap is below [`CLOSED_MM`].
    pub predicted_closed_frames: usize,
}

/// Mean distances over the frames of one phoneme class (a synthetic corpus's
/// `phonemes/KEY.json`), relative to the template's, in mm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassArticulation {
    pub class: String,
    pub frames: usize,
    pub truth_gap_mm: f64,
    pub predicted_gap_mm: f64,
    pub truth_width_mm: f64,
    pub predicted_width_mm: f64,
    /// Closure recall over this class's frames (`None`: the truth never closes in them).
    pub closure_recall: Option<f64>,
}

/// The articulation metrics of one sequence, or of all pooled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Articulation {
    pub frames: usize,
    pub lip_gap: DistanceAgreement,
    pub mouth_width: DistanceAgreement,
    pub closure: Closure,
    /// The template's inter-ocular distance (mm; the mean over sequences when pooled).
    pub inter_ocular_mm: f64,
    /// Per phoneme class, when the frames' classes are known (pooled results only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub per_class: Vec<ClassArticulation>,
}

/// Per-class sums: frames, truth gap, predicted gap, truth width, predicted width (relative
/// mm), truth-closed frames, of them predicted closed.
#[derive(Debug, Clone, Default)]
struct ClassSums {
    frames: usize,
    sums: [f64; 4],
    closed: usize,
    hit: usize,
}

/// Per-frame series of one sequence, in mm.
#[derive(Debug, Clone, Default)]
struct Series {
    truth_gap: Vec<f64>,
    pred_gap: Vec<f64>,
    truth_width: Vec<f64>,
    pred_width: Vec<f64>,
}

/// Collects the distances sequence by sequence (a few values per frame, so whole series
/// stay in memory).
#[derive(Debug, Clone)]
pub struct ArticulationAccumulator {
    landmarks: Landmarks,
    num_vertices: usize,
    mm_per_unit: f64,
    current: Option<(Series, f64, f64, f64)>,
    /// The current sequence's phoneme class per frame, when known.
    classes: Option<Vec<String>>,
    per_class: std::collections::BTreeMap<String, ClassSums>,
    /// Pooled relative, IOD-normalised series and the closure counts of every sequence.
    pooled: Series,
    pooled_closure: [usize; 4],
    pooled_mm: Series,
    iod_sum: f64,
    sequences: usize,
}

impl ArticulationAccumulator {
    pub fn new(landmarks: Landmarks, num_vertices: usize, mm_per_unit: f64) -> Result<Self> {
        if landmarks.max_index() as usize >= num_vertices {
            return Err(EvalError::Input(format!(
                "articulation landmark vertex {} is out of range for meshes of {num_vertices} vertices",
                landmarks.max_index()
            )));
        }
        let up_norm = landmarks.up.iter().map(|c| c * c).sum::<f64>().sqrt();
        if (up_norm - 1.0).abs() >= 1e-6 || up_norm.is_nan() {
            return Err(EvalError::Input(format!(
                "articulation: the up axis {:?} is not a unit vector",
                landmarks.up
            )));
        }
        if !(mm_per_unit.is_finite() && mm_per_unit > 0.0) {
            return Err(EvalError::Input(format!(
                "millimetres per unit must be positive, got {mm_per_unit}"
            )));
        }
        Ok(Self {
            landmarks,
            num_vertices,
            mm_per_unit,
            current: None,
            classes: None,
            per_class: Default::default(),
            pooled: Series::default(),
            pooled_closure: [0; 4],
            pooled_mm: Series::default(),
            iod_sum: 0.0,
            sequences: 0,
        })
    }

    /// Starts a sequence on `template` (its rest gap, width and inter-ocular distance).
    pub fn begin_sequence(&mut self, template: &[[f32; 3]]) -> Result<()> {
        if template.len() != self.num_vertices {
            return Err(EvalError::Input(format!(
                "template has {} vertices, expected {}",
                template.len(),
                self.num_vertices
            )));
        }
        let at = |v: u32| template[v as usize].map(f64::from);
        let (gap, width) = self.landmarks.measure(&at);
        let iod = distance(at(self.landmarks.left_eye), at(self.landmarks.right_eye));
        if !(iod.is_finite() && iod > 0.0) {
            return Err(EvalError::Input(
                "the template's eye landmarks coincide: no inter-ocular scale".into(),
            ));
        }
        let m = self.mm_per_unit;
        self.current = Some((Series::default(), gap * m, width * m, iod * m));
        self.classes = None;
        Ok(())
    }

    /// The phoneme class of every frame of the current sequence (after
    /// [`Self::begin_sequence`]); frames beyond the list count under no class.
    pub fn set_frame_classes(&mut self, classes: Vec<String>) {
        self.classes = Some(classes);
    }

    /// Adds frames: `truth` and `predicted` hold whole frames of `N x 3` values.
    pub fn add_frames(&mut self, truth: &[f32], predicted: &[f32]) -> Result<()> {
        let n3 = self.num_vertices * 3;
        if truth.len() != predicted.len() || !truth.len().is_multiple_of(n3) {
            return Err(EvalError::Input(format!(
                "articulation: truth ({}) and prediction ({}) must hold the same whole frames of {n3} values",
                truth.len(),
                predicted.len()
            )));
        }
        let (landmarks, m) = (self.landmarks, self.mm_per_unit);
        let series = &mut self
            .current
            .as_mut()
            .ok_or_else(|| {
                EvalError::Input("articulation: add_frames before begin_sequence".into())
            })?
            .0;
        fn at(frame: &[f32], v: u32) -> [f64; 3] {
            let i = v as usize * 3;
            [frame[i], frame[i + 1], frame[i + 2]].map(f64::from)
        }
        for (t, p) in truth.chunks_exact(n3).zip(predicted.chunks_exact(n3)) {
            let (tg, tw) = landmarks.measure(&|v| at(t, v));
            let (pg, pw) = landmarks.measure(&|v| at(p, v));
            series.truth_gap.push(tg * m);
            series.truth_width.push(tw * m);
            series.pred_gap.push(pg * m);
            series.pred_width.push(pw * m);
        }
        Ok(())
    }

    /// Ends the sequence; its metrics.
    pub fn end_sequence(&mut self) -> Result<Articulation> {
        let (s, rest_gap, rest_width, iod) = self
            .current
            .take()
            .ok_or_else(|| EvalError::Input("articulation: end_sequence before begin".into()))?;
        if let Some(classes) = self.classes.take() {
            for (i, class) in classes.iter().enumerate().take(s.truth_gap.len()) {
                let e = self.per_class.entry(class.clone()).or_default();
                e.frames += 1;
                e.sums[0] += s.truth_gap[i] - rest_gap;
                e.sums[1] += s.pred_gap[i] - rest_gap;
                e.sums[2] += s.truth_width[i] - rest_width;
                e.sums[3] += s.pred_width[i] - rest_width;
                if s.truth_gap[i] < CLOSED_MM {
                    e.closed += 1;
                    e.hit += usize::from(s.pred_gap[i] < CLOSED_TOLERANCE_MM);
                }
            }
        }
        let closure = closure_counts(&s.truth_gap, &s.pred_gap);
        for (k, c) in closure.iter().enumerate() {
            self.pooled_closure[k] += c;
        }
        let rel = |v: &[f64], rest: f64| v.iter().map(|x| (x - rest) / iod).collect::<Vec<_>>();
        self.pooled.truth_gap.extend(rel(&s.truth_gap, rest_gap));
        self.pooled.pred_gap.extend(rel(&s.pred_gap, rest_gap));
        self.pooled
            .truth_width
            .extend(rel(&s.truth_width, rest_width));
        self.pooled
            .pred_width
            .extend(rel(&s.pred_width, rest_width));
        self.pooled_mm.truth_gap.extend_from_slice(&s.truth_gap);
        self.pooled_mm.pred_gap.extend_from_slice(&s.pred_gap);
        self.pooled_mm.truth_width.extend_from_slice(&s.truth_width);
        self.pooled_mm.pred_width.extend_from_slice(&s.pred_width);
        self.iod_sum += iod;
        self.sequences += 1;
        Ok(Articulation {
            frames: s.truth_gap.len(),
            lip_gap: agreement(&s.truth_gap, &s.pred_gap, &s.truth_gap, &s.pred_gap),
            mouth_width: agreement(&s.truth_width, &s.pred_width, &s.truth_width, &s.pred_width),
            closure: closure_from_counts(closure),
            inter_ocular_mm: iod,
            per_class: Vec::new(),
        })
    }

    /// Every sequence pooled; `None` before any sequence ended.
    pub fn finish(&self) -> Option<Articulation> {
        if self.sequences == 0 {
            return None;
        }
        let (p, mm) = (&self.pooled, &self.pooled_mm);
        Some(Articulation {
            frames: p.truth_gap.len(),
            lip_gap: agreement(&p.truth_gap, &p.pred_gap, &mm.truth_gap, &mm.pred_gap),
            mouth_width: agreement(
                &p.truth_width,
                &p.pred_width,
                &mm.truth_width,
                &mm.pred_width,
            ),
            closure: closure_from_counts(self.pooled_closure),
            inter_ocular_mm: self.iod_sum / self.sequences as f64,
            per_class: self
                .per_class
                .iter()
                .map(|(class, e)| {
                    let n = e.frames.max(1) as f64;
                    ClassArticulation {
                        class: class.clone(),
                        frames: e.frames,
                        truth_gap_mm: e.sums[0] / n,
                        predicted_gap_mm: e.sums[1] / n,
                        truth_width_mm: e.sums[2] / n,
                        predicted_width_mm: e.sums[3] / n,
                        closure_recall: (e.closed > 0).then(|| e.hit as f64 / e.closed as f64),
                    }
                })
                .collect(),
        })
    }
}

/// `[truth closed, both (of truth closed), predicted closed, both (of predicted closed)]`.
fn closure_counts(truth_gap: &[f64], pred_gap: &[f64]) -> [usize; 4] {
    let mut c = [0usize; 4];
    for (&t, &p) in truth_gap.iter().zip(pred_gap) {
        if t < CLOSED_MM {
            c[0] += 1;
            c[1] += usize::from(p < CLOSED_TOLERANCE_MM);
        }
        if p < CLOSED_MM {
            c[2] += 1;
            c[3] += usize::from(t < CLOSED_TOLERANCE_MM);
        }
    }
    c
}

fn closure_from_counts(c: [usize; 4]) -> Closure {
    let share = |hit: usize, of: usize| (of > 0).then(|| hit as f64 / of as f64);
    Closure {
        recall: share(c[1], c[0]),
        precision: share(c[3], c[2]),
        truth_closed_frames: c[0],
        predicted_closed_frames: c[2],
    }
}

/// Correlation and amplitude ratio of `pred` against `truth`; percentiles in mm from the
/// `_mm` series.
fn agreement(truth: &[f64], pred: &[f64], truth_mm: &[f64], pred_mm: &[f64]) -> DistanceAgreement {
    let range = |v: &[f64]| percentile(v, 95.0) - percentile(v, 5.0);
    let truth_range = range(truth);
    DistanceAgreement {
        correlation: pearson(truth, pred),
        amplitude_ratio: (truth_range > 0.0).then(|| range(pred) / truth_range),
        truth_p5_mm: percentile(truth_mm, 5.0),
        truth_p95_mm: percentile(truth_mm, 95.0),
        predicted_p5_mm: percentile(pred_mm, 5.0),
        predicted_p95_mm: percentile(pred_mm, 95.0),
    }
}

/// Pearson's r; `None` for fewer than 2 values or a constant side.
pub fn pearson(a: &[f64], b: &[f64]) -> Option<f64> {
    let n = a.len().min(b.len());
    if n < 2 {
        return None;
    }
    let (ma, mb) = (
        a[..n].iter().sum::<f64>() / n as f64,
        b[..n].iter().sum::<f64>() / n as f64,
    );
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a[..n].iter().zip(&b[..n]) {
        let (dx, dy) = (x - ma, y - mb);
        sab += dx * dy;
        saa += dx * dx;
        sbb += dy * dy;
    }
    // Relative to the values' size, so float noise on a constant series reads as constant.
    let scale = (ma * ma + mb * mb).max(1e-300) * n as f64;
    if saa <= 1e-24 * scale || sbb <= 1e-24 * scale {
        return None;
    }
    Some(sab / (saa * sbb).sqrt())
}

/// numpy's default (linear) percentile; NaN for no values.
pub fn percentile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let pos = q / 100.0 * (v.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
}

/// The best Pearson correlation of `a` against `b` shifted by up to `max_lag` frames either
/// way (tracked video against audio-driven meshes), with the lag that gives it (positive:
/// `b` lags `a`).
pub fn best_lag_correlation(a: &[f64], b: &[f64], max_lag: usize) -> Option<(f64, i64)> {
    let mut best: Option<(f64, i64)> = None;
    let n = a.len().min(b.len());
    for lag in -(max_lag as i64)..=(max_lag as i64) {
        let shift = lag.unsigned_abs() as usize;
        if shift >= n {
            continue;
        }
        let (x, y) = if lag >= 0 {
            (&a[..n - shift], &b[shift..n])
        } else {
            (&a[shift..n], &b[..n - shift])
        };
        if let Some(r) = pearson(x, y)
            && best.is_none_or(|(r0, _)| r > r0)
        {
            best = Some((r, lag));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_matches_numpy_linear() {
        // np.percentile([1, 2, 3, 4], [5, 50, 95]) = [1.15, 2.5, 3.85]
        let v = [4.0, 1.0, 3.0, 2.0];
        assert!((percentile(&v, 5.0) - 1.15).abs() < 1e-12);
        assert!((percentile(&v, 50.0) - 2.5).abs() < 1e-12);
        assert!((percentile(&v, 95.0) - 3.85).abs() < 1e-12);
    }

    #[test]
    fn pearson_of_constant_is_none_and_lag_is_found() {
        assert_eq!(pearson(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]), None);
        let a: Vec<f64> = (0..50).map(|i| (i as f64 * 0.3).sin()).collect();
        let b: Vec<f64> = (0..50).map(|i| ((i as f64 - 2.0) * 0.3).sin()).collect();
        let (r, lag) = best_lag_correlation(&a, &b, 3).unwrap();
        assert_eq!(lag, 2);
        assert!(r > 0.999, "{r}");
    }
}
