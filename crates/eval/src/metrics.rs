//! The paper's metrics (E_vl, E_ve, LVE, FDD, MVE; `scripts/fixtures/eval_metrics.py`
//! defines them for the reference tests) as streaming accumulators: sequences arrive one after another,
//! each in chunks of frames, so memory stays bounded by one chunk plus per-vertex state.
//!
//! Mesh metrics ([`MeshMetricsAccumulator`]), with `e = ||gt - pred||` per vertex:
//! - `E_vl`, `E_ve` (the paper): per frame the max of `e` over the lip / eye region, averaged
//!   over all frames of all sequences, in mm (`mm_per_unit` converts dataset units).
//! - `LVE` as CodeTalker and FaceDiffuser publish it: per frame the max over lip vertices of
//!   `e^2` (squared, no root), averaged over all frames, in dataset units squared (m² on
//!   VOCASET).
//! - `FDD` as the same code computes it: per sequence, the mean over upper-face vertices of
//!   the standard deviation over time (population, numpy's default `ddof = 0`) of
//!   `||gt - template||^2`, minus the same for the prediction; averaged over sequences.
//!   Signed: positive when the prediction moves the upper face less than the truth does.
//!   Dataset units squared.
//! - `MVE`: the mean of `e` over all vertices and frames, in mm.
//!
//! Pose metrics ([`PoseMetricsAccumulator`]), over rotation-vector tracks (radians): per-frame
//! `|r|`, the geodesic angle between consecutive frames (mean over all steps, max per
//! sentence averaged over sentences, overall max), and against a ground-truth track the mean
//! geodesic error and the mean error of `|r|` (the paper's "modulus error"). The track
//! arithmetic is hava-pose's.
//!
//! All sums are f64.

use hava_mesh::regions::{EYE_REGION, FOREHEAD, LIPS, Regions};
use hava_pose::PoseTrack;
use serde::{Deserialize, Serialize};

use crate::error::{EvalError, Result};

/// Region name that, when a region file defines it, is the upper face FDD uses.
pub const UPPER_FACE: &str = "upper_face";
/// FLAME region names whose union is the upper face when no `upper_face` region exists
/// (the choice of published FLAME FDD code: forehead, eye region, nose).
pub const UPPER_FACE_PARTS: [&str; 3] = [FOREHEAD, EYE_REGION, "nose"];

/// The vertex sets the mesh metrics use.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MetricRegions {
    /// `E_vl` and `LVE`.
    pub lips: Vec<u32>,
    /// `E_ve`.
    pub eyes: Vec<u32>,
    /// `FDD`.
    pub upper_face: Vec<u32>,
    /// Where they came from, for reports.
    pub source: String,
}

impl MetricRegions {
    /// `lips`, `eye_region` and the upper face (`upper_face`, else the union of forehead,
    /// eye region and nose) of `regions`. Error naming what is missing.
    pub fn from_regions(regions: &Regions, source: &str) -> Result<Self> {
        let need = |name: &str| {
            regions
                .require(name)
                .map(<[u32]>::to_vec)
                .map_err(|e| EvalError::Input(format!("regions from {source}: {e}")))
        };
        let lips = need(LIPS)?;
        let eyes = need(EYE_REGION)?;
        let upper_face = match regions.get(UPPER_FACE) {
            Some(upper) => upper.to_vec(),
            None => {
                let mut union = Vec::new();
                for part in UPPER_FACE_PARTS {
                    union.extend_from_slice(&need(part)?);
                }
                union.sort_unstable();
                union.dedup();
                union
            }
        };
        Self::new(lips, eyes, upper_face, source)
    }

    /// Regions from index lists (sorted and deduplicated here); none may be empty.
    pub fn new(
        mut lips: Vec<u32>,
        mut eyes: Vec<u32>,
        mut upper_face: Vec<u32>,
        source: &str,
    ) -> Result<Self> {
        for (name, list) in [
            ("lips", &mut lips),
            ("eyes", &mut eyes),
            ("upper face", &mut upper_face),
        ] {
            if list.is_empty() {
                return Err(EvalError::Input(format!(
                    "regions from {source}: the {name} region is empty"
                )));
            }
            list.sort_unstable();
            list.dedup();
        }
        Ok(Self {
            lips,
            eyes,
            upper_face,
            source: source.to_string(),
        })
    }

    /// The largest vertex index used, for checking against a mesh.
    fn max_index(&self) -> u32 {
        [&self.lips, &self.eyes, &self.upper_face]
            .iter()
            .filter_map(|l| l.last().copied())
            .max()
            .unwrap_or(0)
    }
}

/// A short name of the dataset unit, from millimetres per unit (1000: `m`, 1: `mm`).
pub fn unit_name(mm_per_unit: f64) -> String {
    if mm_per_unit == 1000.0 {
        "m".into()
    } else if mm_per_unit == 10.0 {
        "cm".into()
    } else if mm_per_unit == 1.0 {
        "mm".into()
    } else {
        format!("unit of {mm_per_unit} mm")
    }
}

/// Mesh metrics over a set of sequences.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshMetrics {
    pub sequences: usize,
    pub frames: usize,
    /// The paper's lip error, mm.
    pub e_vl_mm: f64,
    /// The paper's eye error, mm.
    pub e_ve_mm: f64,
    /// CodeTalker's lip vertex error, dataset units squared (see [`Self::dataset_unit`]).
    pub lve: f64,
    /// CodeTalker's upper-face dynamics deviation, dataset units squared.
    pub fdd: f64,
    /// Mean vertex error, mm.
    pub mve_mm: f64,
    /// The dataset unit `lve` and `fdd` are squared in (`m` on VOCASET).
    pub dataset_unit: String,
}

impl MeshMetrics {
    /// "LVE (CodeTalker, m^2)" for metres, and so on.
    pub fn lve_label(&self) -> String {
        format!("LVE (CodeTalker, {}^2)", self.dataset_unit)
    }

    /// "FDD (CodeTalker, m^2)" for metres, and so on.
    pub fn fdd_label(&self) -> String {
        format!("FDD (CodeTalker, {}^2)", self.dataset_unit)
    }
}

/// Mesh metrics of one sequence (its own frame averages; `fdd` is its FDD term).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceMeshMetrics {
    pub key: String,
    pub frames: usize,
    pub e_vl_mm: f64,
    pub e_ve_mm: f64,
    pub lve: f64,
    pub mve_mm: f64,
    pub fdd: f64,
}

/// Running mean and sum of squared deviations (Welford), for a population std over time.
#[derive(Debug, Clone, Copy, Default)]
struct Welford {
    count: f64,
    mean: f64,
    m2: f64,
}

impl Welford {
    fn push(&mut self, x: f64) {
        self.count += 1.0;
        let delta = x - self.mean;
        self.mean += delta / self.count;
        self.m2 += delta * (x - self.mean);
    }

    fn population_std(&self) -> f64 {
        if self.count == 0.0 {
            0.0
        } else {
            (self.m2 / self.count).max(0.0).sqrt()
        }
    }
}

#[derive(Debug)]
struct SequenceState {
    key: String,
    /// Template coordinates of the upper-face vertices, in `upper` order.
    upper_template: Vec<[f64; 3]>,
    frames: usize,
    lip_max: f64,
    eye_max: f64,
    lip_sq_max: f64,
    error: f64,
    gt_motion: Vec<Welford>,
    pred_motion: Vec<Welford>,
}

/// Accumulates [`MeshMetrics`]: `begin_sequence`, any number of `add_frames`, `end_sequence`,
/// for each sequence; then `finish`.
#[derive(Debug)]
pub struct MeshMetricsAccumulator {
    num_vertices: usize,
    mm_per_unit: f64,
    lips: Vec<usize>,
    eyes: Vec<usize>,
    upper: Vec<usize>,
    frames: usize,
    sequences: usize,
    lip_max: f64,
    eye_max: f64,
    lip_sq_max: f64,
    error: f64,
    fdd: f64,
    per_vertex: Vec<f64>,
    current: Option<SequenceState>,
}

impl MeshMetricsAccumulator {
    /// An accumulator for meshes of `num_vertices` vertices in units of `mm_per_unit` mm.
    pub fn new(regions: &MetricRegions, num_vertices: usize, mm_per_unit: f64) -> Result<Self> {
        if num_vertices == 0 {
            return Err(EvalError::Input("meshes with no vertices".into()));
        }
        if regions.max_index() as usize >= num_vertices {
            return Err(EvalError::Input(format!(
                "regions from {} use vertex {}, but the meshes have {num_vertices} vertices",
                regions.source,
                regions.max_index()
            )));
        }
        if !(mm_per_unit.is_finite() && mm_per_unit > 0.0) {
            return Err(EvalError::Input(format!(
                "millimetres per unit must be finite and > 0, got {mm_per_unit}"
            )));
        }
        let to_usize = |l: &[u32]| l.iter().map(|&i| i as usize).collect::<Vec<_>>();
        Ok(Self {
            num_vertices,
            mm_per_unit,
            lips: to_usize(&regions.lips),
            eyes: to_usize(&regions.eyes),
            upper: to_usize(&regions.upper_face),
            frames: 0,
            sequences: 0,
            lip_max: 0.0,
            eye_max: 0.0,
            lip_sq_max: 0.0,
            error: 0.0,
            fdd: 0.0,
            per_vertex: vec![0.0; num_vertices],
            current: None,
        })
    }

    /// Starts sequence `key`, whose subject's neutral template is `template` (FDD's motion
    /// is measured from it).
    pub fn begin_sequence(&mut self, key: &str, template: &[[f32; 3]]) -> Result<()> {
        if let Some(open) = &self.current {
            return Err(EvalError::Input(format!(
                "sequence {key} started before sequence {} ended",
                open.key
            )));
        }
        if template.len() != self.num_vertices {
            return Err(EvalError::Input(format!(
                "{key}: template has {} vertices, the metrics were set up for {}",
                template.len(),
                self.num_vertices
            )));
        }
        let upper_template = self
            .upper
            .iter()
            .map(|&v| template[v].map(f64::from))
            .collect();
        self.current = Some(SequenceState {
            key: key.to_string(),
            upper_template,
            frames: 0,
            lip_max: 0.0,
            eye_max: 0.0,
            lip_sq_max: 0.0,
            error: 0.0,
            gt_motion: vec![Welford::default(); self.upper.len()],
            pred_motion: vec![Welford::default(); self.upper.len()],
        });
        Ok(())
    }

    /// Adds frames of the open sequence: `truth` and `predicted` hold the same number of
    /// whole frames, `vertices x 3` values each, frame after frame.
    pub fn add_frames(&mut self, truth: &[f32], predicted: &[f32]) -> Result<()> {
        let n = self.num_vertices;
        let state = self.current.as_mut().ok_or_else(|| {
            EvalError::Input("frames added outside a sequence (call begin_sequence)".into())
        })?;
        let frame_len = n * 3;
        if truth.len() != predicted.len() || !truth.len().is_multiple_of(frame_len) {
            return Err(EvalError::Input(format!(
                "{}: {} ground-truth and {} predicted values; both must be the same whole number of {n}-vertex frames",
                state.key,
                truth.len(),
                predicted.len()
            )));
        }
        let mut errors = vec![0.0f64; n];
        for (f, (gt, pred)) in truth
            .chunks_exact(frame_len)
            .zip(predicted.chunks_exact(frame_len))
            .enumerate()
        {
            let frame = state.frames + f;
            for v in 0..n {
                let mut sq = 0.0;
                for c in 0..3 {
                    let (g, p) = (gt[3 * v + c], pred[3 * v + c]);
                    if !(g.is_finite() && p.is_finite()) {
                        let which = if g.is_finite() {
                            "predicted"
                        } else {
                            "ground-truth"
                        };
                        return Err(EvalError::Input(format!(
                            "{}: {which} vertex {v} of frame {frame} is not finite",
                            state.key
                        )));
                    }
                    let d = f64::from(g) - f64::from(p);
                    sq += d * d;
                }
                errors[v] = sq;
            }
            let region_max =
                |region: &[usize]| region.iter().map(|&v| errors[v]).fold(0.0, f64::max);
            let lip_sq = region_max(&self.lips);
            state.lip_sq_max += lip_sq;
            state.lip_max += lip_sq.sqrt();
            state.eye_max += region_max(&self.eyes).sqrt();
            for (v, e) in errors.iter().enumerate() {
                let e = e.sqrt();
                state.error += e;
                self.per_vertex[v] += e;
            }
            for (k, &v) in self.upper.iter().enumerate() {
                let t = state.upper_template[k];
                let motion_sq = |x: &[f32]| {
                    (0..3)
                        .map(|c| (f64::from(x[3 * v + c]) - t[c]).powi(2))
                        .sum::<f64>()
                };
                state.gt_motion[k].push(motion_sq(gt));
                state.pred_motion[k].push(motion_sq(pred));
            }
        }
        state.frames += truth.len() / frame_len;
        Ok(())
    }

    /// Closes the open sequence and returns its own metrics.
    pub fn end_sequence(&mut self) -> Result<SequenceMeshMetrics> {
        let state = self
            .current
            .take()
            .ok_or_else(|| EvalError::Input("end_sequence without begin_sequence".into()))?;
        if state.frames == 0 {
            return Err(EvalError::Input(format!("{}: no frames", state.key)));
        }
        let mean_std =
            |w: &[Welford]| w.iter().map(Welford::population_std).sum::<f64>() / w.len() as f64;
        let fdd = mean_std(&state.gt_motion) - mean_std(&state.pred_motion);
        let t = state.frames as f64;
        let mm = self.mm_per_unit;
        self.frames += state.frames;
        self.sequences += 1;
        self.lip_max += state.lip_max;
        self.eye_max += state.eye_max;
        self.lip_sq_max += state.lip_sq_max;
        self.error += state.error;
        self.fdd += fdd;
        Ok(SequenceMeshMetrics {
            key: state.key,
            frames: state.frames,
            e_vl_mm: state.lip_max / t * mm,
            e_ve_mm: state.eye_max / t * mm,
            lve: state.lip_sq_max / t,
            mve_mm: state.error / (t * self.num_vertices as f64) * mm,
            fdd,
        })
    }

    /// Frames accumulated so far (closed sequences only).
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Per vertex, the mean error in mm over all frames added so far (the heatmap values).
    pub fn per_vertex_mean_error_mm(&self) -> Vec<f64> {
        let frames = self.frames + self.current.as_ref().map_or(0, |s| s.frames);
        let scale = if frames == 0 {
            0.0
        } else {
            self.mm_per_unit / frames as f64
        };
        self.per_vertex.iter().map(|s| s * scale).collect()
    }

    /// The metrics over all closed sequences. Error if none was added or one is still open.
    pub fn finish(&self) -> Result<MeshMetrics> {
        if let Some(open) = &self.current {
            return Err(EvalError::Input(format!(
                "sequence {} was not ended",
                open.key
            )));
        }
        if self.frames == 0 {
            return Err(EvalError::Input("no frames were evaluated".into()));
        }
        let t = self.frames as f64;
        let mm = self.mm_per_unit;
        Ok(MeshMetrics {
            sequences: self.sequences,
            frames: self.frames,
            e_vl_mm: self.lip_max / t * mm,
            e_ve_mm: self.eye_max / t * mm,
            lve: self.lip_sq_max / t,
            fdd: self.fdd / self.sequences as f64,
            mve_mm: self.error / (t * self.num_vertices as f64) * mm,
            dataset_unit: unit_name(mm),
        })
    }
}

/// Pose metrics over a set of sequences (radians).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseMetrics {
    pub sequences: usize,
    pub frames: usize,
    /// Mean over all frames of |rotation vector|.
    pub mean_angle_rad: f64,
    /// Max over all frames of |rotation vector|.
    pub max_angle_rad: f64,
    /// Mean over all consecutive-frame steps of the angle between them.
    pub mean_abs_change_rad: f64,
    /// Mean over sentences of each sentence's largest frame-to-frame change.
    pub mean_max_change_rad: f64,
    /// Largest frame-to-frame change of any sentence.
    pub max_change_rad: f64,
    /// Sequences that had a ground-truth track.
    pub sequences_with_truth: usize,
    /// Mean over their frames of the geodesic angle to the truth.
    pub mean_error_rad: Option<f64>,
    /// Mean over their frames of `| |pred| - |truth| |` (the paper's modulus error).
    pub mean_magnitude_error_rad: Option<f64>,
}

/// Pose metrics of one sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequencePoseMetrics {
    pub key: String,
    pub frames: usize,
    pub mean_angle_rad: f64,
    pub max_angle_rad: f64,
    pub mean_abs_change_rad: f64,
    pub max_change_rad: f64,
    pub mean_error_rad: Option<f64>,
    pub mean_magnitude_error_rad: Option<f64>,
}

/// Accumulates [`PoseMetrics`] one sequence at a time.
#[derive(Debug, Default)]
pub struct PoseMetricsAccumulator {
    sequences: usize,
    frames: usize,
    angle_sum: f64,
    angle_max: f64,
    steps: usize,
    change_sum: f64,
    change_max: f64,
    sequences_with_steps: usize,
    max_change_sum: f64,
    truth_sequences: usize,
    truth_frames: usize,
    error_sum: f64,
    magnitude_error_sum: f64,
}

impl PoseMetricsAccumulator {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds sequence `key`'s predicted track and, where one exists, its ground truth (same
    /// length; compared as given).
    pub fn add_sequence(
        &mut self,
        key: &str,
        predicted: &PoseTrack,
        truth: Option<&PoseTrack>,
    ) -> Result<SequencePoseMetrics> {
        if predicted.is_empty() {
            return Err(EvalError::Input(format!("{key}: empty pose track")));
        }
        let magnitudes = predicted.magnitudes();
        let changes = predicted.frame_to_frame_changes();
        let frames = magnitudes.len();
        let angle_sum: f64 = magnitudes.iter().sum();
        let angle_max = magnitudes.iter().copied().fold(0.0, f64::max);
        let change_sum: f64 = changes.iter().sum();
        let change_max = changes.iter().copied().fold(0.0, f64::max);
        let (mean_error, mean_magnitude_error) = match truth {
            None => (None, None),
            Some(truth) => {
                let errors = predicted
                    .errors_to(truth)
                    .map_err(|e| EvalError::pose(format!("{key}: pose against the truth"), e))?;
                let magnitude_errors: f64 = magnitudes
                    .iter()
                    .zip(truth.magnitudes())
                    .map(|(p, t)| (p - t).abs())
                    .sum();
                let error_sum: f64 = errors.iter().sum();
                self.truth_sequences += 1;
                self.truth_frames += frames;
                self.error_sum += error_sum;
                self.magnitude_error_sum += magnitude_errors;
                (
                    Some(error_sum / frames as f64),
                    Some(magnitude_errors / frames as f64),
                )
            }
        };
        self.sequences += 1;
        self.frames += frames;
        self.angle_sum += angle_sum;
        self.angle_max = self.angle_max.max(angle_max);
        self.steps += changes.len();
        self.change_sum += change_sum;
        self.change_max = self.change_max.max(change_max);
        if !changes.is_empty() {
            self.sequences_with_steps += 1;
            self.max_change_sum += change_max;
        }
        Ok(SequencePoseMetrics {
            key: key.to_string(),
            frames,
            mean_angle_rad: angle_sum / frames as f64,
            max_angle_rad: angle_max,
            mean_abs_change_rad: if changes.is_empty() {
                0.0
            } else {
                change_sum / changes.len() as f64
            },
            max_change_rad: change_max,
            mean_error_rad: mean_error,
            mean_magnitude_error_rad: mean_magnitude_error,
        })
    }

    /// The metrics so far; `None` if no sequence was added.
    pub fn finish(&self) -> Option<PoseMetrics> {
        if self.sequences == 0 {
            return None;
        }
        let per = |sum: f64, count: usize| if count == 0 { 0.0 } else { sum / count as f64 };
        let with_truth = |sum: f64| (self.truth_frames > 0).then(|| sum / self.truth_frames as f64);
        Some(PoseMetrics {
            sequences: self.sequences,
            frames: self.frames,
            mean_angle_rad: per(self.angle_sum, self.frames),
            max_angle_rad: self.angle_max,
            mean_abs_change_rad: per(self.change_sum, self.steps),
            mean_max_change_rad: per(self.max_change_sum, self.sequences_with_steps),
            max_change_rad: self.change_max,
            sequences_with_truth: self.truth_sequences,
            mean_error_rad: with_truth(self.error_sum),
            mean_magnitude_error_rad: with_truth(self.magnitude_error_sum),
        })
    }
}
