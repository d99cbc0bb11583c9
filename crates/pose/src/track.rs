//! A head-pose track: one rotation vector (radians) per frame at a frame rate, with the
//! operations that make a pose "controllable" (relative to the first frame, scale, offset,
//! smoothing, resampling) and the pose metrics (error in degrees, smoothness).
//!
//! Frame `i` is at time `i / fps` seconds; a track of `T` frames lasts `T / fps` seconds.

use std::f64::consts::PI;

use crate::PoseError;
use crate::rotation::{EulerConvention, Matrix3, Rotation, check_finite};
use crate::smoothing::GaussianSmoothing;

/// Per-frame head rotations (rotation vectors, radians) at `fps` frames per second.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseTrack {
    rotvecs: Vec<[f64; 3]>,
    fps: f64,
}

/// Summary pose metrics of one track (radians; "per frame" values are per frame step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseStats {
    pub frames: usize,
    pub fps: f64,
    /// Mean over frames of |rotation vector|.
    pub mean_angle: f64,
    /// Max over frames of |rotation vector|.
    pub max_angle: f64,
    /// Mean over consecutive frame pairs of the angle between them (0 for < 2 frames).
    pub mean_abs_change: f64,
    /// Max over consecutive frame pairs of the angle between them (0 for < 2 frames).
    pub max_change: f64,
}

impl PoseTrack {
    /// A track from rotation vectors (radians). Errors: non-finite values, bad fps.
    pub fn new(rotvecs: Vec<[f64; 3]>, fps: f64) -> Result<PoseTrack, PoseError> {
        check_fps(fps)?;
        for (i, v) in rotvecs.iter().enumerate() {
            check_finite(v, &format!("rotation vector of frame {i}"))?;
        }
        Ok(PoseTrack { rotvecs, fps })
    }

    /// A track from f32 rotation vectors (as a model or an npy file produces them).
    pub fn from_rotvecs_f32(rotvecs: &[[f32; 3]], fps: f32) -> Result<PoseTrack, PoseError> {
        PoseTrack::new(
            rotvecs.iter().map(|v| v.map(f64::from)).collect(),
            f64::from(fps),
        )
    }

    /// `frames` identity rotations: "pose switched off".
    pub fn identity(frames: usize, fps: f64) -> Result<PoseTrack, PoseError> {
        PoseTrack::new(vec![[0.0; 3]; frames], fps)
    }

    /// A track from rotations.
    pub fn from_rotations(rotations: &[Rotation], fps: f64) -> Result<PoseTrack, PoseError> {
        PoseTrack::new(rotations.iter().map(Rotation::to_rotvec).collect(), fps)
    }

    /// A track from per-frame Euler angles in degrees in the given convention.
    pub fn from_euler_degrees(
        angles_deg: &[[f64; 3]],
        convention: EulerConvention,
        fps: f64,
    ) -> Result<PoseTrack, PoseError> {
        let radians: Vec<[f64; 3]> = angles_deg.iter().map(|a| a.map(f64::to_radians)).collect();
        PoseTrack::from_euler_radians(&radians, convention, fps)
    }

    /// A track from per-frame Euler angles in radians (e.g. OpenFace's pose_Rx/Ry/Rz with
    /// [`EulerConvention::OPENFACE`]).
    pub fn from_euler_radians(
        angles: &[[f64; 3]],
        convention: EulerConvention,
        fps: f64,
    ) -> Result<PoseTrack, PoseError> {
        check_fps(fps)?;
        let mut rotvecs = Vec::with_capacity(angles.len());
        for (i, a) in angles.iter().enumerate() {
            check_finite(a, &format!("Euler angles of frame {i}"))?;
            rotvecs.push(Rotation::from_euler(convention, *a).to_rotvec());
        }
        Ok(PoseTrack { rotvecs, fps })
    }

    /// A track from per-frame 3x3 matrices; non-orthonormal ones (scaled, noisy) are replaced
    /// by their nearest rotation ([`crate::nearest_rotation`]).
    pub fn from_matrices(matrices: &[Matrix3], fps: f64) -> Result<PoseTrack, PoseError> {
        check_fps(fps)?;
        let mut rotvecs = Vec::with_capacity(matrices.len());
        for (i, m) in matrices.iter().enumerate() {
            let r = Rotation::from_matrix(*m).map_err(|e| match e {
                PoseError::NotARotation { det, matrix } => PoseError::NotARotation {
                    det,
                    matrix: format!("frame {i}: {matrix}"),
                },
                PoseError::NonFinite(what) => PoseError::NonFinite(format!("frame {i}: {what}")),
                other => other,
            })?;
            rotvecs.push(r.to_rotvec());
        }
        Ok(PoseTrack { rotvecs, fps })
    }

    pub fn len(&self) -> usize {
        self.rotvecs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rotvecs.is_empty()
    }

    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// `len / fps` seconds.
    pub fn duration_s(&self) -> f64 {
        self.len() as f64 / self.fps
    }

    /// The rotation vectors (radians), one per frame.
    pub fn rotvecs(&self) -> &[[f64; 3]] {
        &self.rotvecs
    }

    /// The rotation vectors as f32, for export.
    pub fn rotvecs_f32(&self) -> Vec<[f32; 3]> {
        self.rotvecs.iter().map(|v| v.map(|c| c as f32)).collect()
    }

    /// The rotation of frame `i`; panics if `i >= len`, like slice indexing.
    pub fn rotation(&self, i: usize) -> Rotation {
        Rotation::from_rotvec(self.rotvecs[i])
    }

    /// All frames as rotations.
    pub fn rotations(&self) -> Vec<Rotation> {
        self.rotvecs
            .iter()
            .map(|v| Rotation::from_rotvec(*v))
            .collect()
    }

    fn map_rotations(&self, f: impl Fn(Rotation) -> Rotation) -> PoseTrack {
        PoseTrack {
            rotvecs: self
                .rotvecs
                .iter()
                .map(|v| f(Rotation::from_rotvec(*v)).to_rotvec())
                .collect(),
            fps: self.fps,
        }
    }

    /// Each frame relative to the first: `p_i' = p_0^-1 p_i`, so frame 0 becomes the
    /// identity (the paper's PsM target). An empty track stays empty.
    pub fn relative_to_first(&self) -> PoseTrack {
        let Some(first) = self.rotvecs.first() else {
            return self.clone();
        };
        let inv_first = Rotation::from_rotvec(*first).inverse();
        let mut relative = self.map_rotations(|r| inv_first.compose(&r));
        // Exactly the identity, not p0^-1 p0 with rounding noise.
        relative.rotvecs[0] = [0.0; 3];
        relative
    }

    /// Scales the motion: each frame's rotation relative to the first frame is scaled,
    /// `p_i' = p_0 (p_0^-1 p_i)^factor`, so frame 0 is kept; for a track relative to its
    /// first frame this is simply `factor * rotvec`. `factor` 0 freezes the head at frame 0.
    pub fn scaled(&self, factor: f64) -> Result<PoseTrack, PoseError> {
        check_finite(&[factor], "pose scale factor")?;
        let Some(first) = self.rotvecs.first() else {
            return Ok(self.clone());
        };
        // p_0 (p_0^-1 p_i)^factor is the slerp from p_0 to p_i, at any factor.
        let p0 = Rotation::from_rotvec(*first);
        Ok(self.map_rotations(|r| p0.slerp(&r, factor)))
    }

    /// Composes a constant rotation after every frame's pose: `p_i' = offset * p_i` (the
    /// offset acts in the mesh frame, e.g. "look 10 degrees down" throughout).
    pub fn with_offset(&self, offset: Rotation) -> PoseTrack {
        self.map_rotations(|r| offset.compose(&r))
    }

    /// The pose at time `t` seconds: slerp between the two neighbouring frames; times before
    /// the first frame or after the last hold that frame. Errors on an empty track or a
    /// non-finite time.
    pub fn sample_at(&self, t: f64) -> Result<Rotation, PoseError> {
        check_finite(&[t], "sample time")?;
        if self.is_empty() {
            return Err(PoseError::Empty("pose track"));
        }
        Ok(self.sample_unchecked(t))
    }

    fn sample_unchecked(&self, t: f64) -> Rotation {
        let last = self.len() - 1;
        let pos = (t * self.fps).clamp(0.0, last as f64);
        let i = (pos.floor() as usize).min(last);
        let frac = pos - i as f64;
        if i == last || frac == 0.0 {
            return self.rotation(i);
        }
        self.rotation(i).slerp(&self.rotation(i + 1), frac)
    }

    /// Resamples to `fps`, keeping the duration: `round(len * fps / self.fps)` frames (at
    /// least 1 for a non-empty track), frame `j` at time `j / fps`, slerped between the
    /// neighbouring input frames (see [`PoseTrack::sample_at`]).
    pub fn resample(&self, fps: f64) -> Result<PoseTrack, PoseError> {
        check_fps(fps)?;
        let frames = if self.is_empty() {
            0
        } else {
            ((self.len() as f64 * fps / self.fps).round() as usize).max(1)
        };
        self.resample_to(fps, frames)
    }

    /// Resamples to exactly `frames` frames at `fps` (to line up with a mesh sequence of
    /// known length); frames past the end of this track hold its last frame.
    pub fn resample_to(&self, fps: f64, frames: usize) -> Result<PoseTrack, PoseError> {
        check_fps(fps)?;
        if self.is_empty() && frames > 0 {
            return Err(PoseError::Empty("pose track to resample"));
        }
        let rotvecs = (0..frames)
            .map(|j| self.sample_unchecked(j as f64 / fps).to_rotvec())
            .collect();
        Ok(PoseTrack { rotvecs, fps })
    }

    /// Gaussian smoothing over time (the paper uses [`GaussianSmoothing::paper`]).
    ///
    /// The filter averages rotation vectors in the tangent space at the first frame:
    /// `u_i = log(p_0^-1 p_i)` is smoothed component-wise and mapped back as
    /// `p_0 exp(u_i')`. For a track already relative to its first frame (PsM's output, and the
    /// paper's augmented VOCASET poses) this is exactly the paper's filter applied to the
    /// rotation-vector components, so it can be checked against scipy's convolution; for head
    /// motion (a few tens of degrees) the tangent space is close to linear, so averaging there
    /// is a faithful rotation average, whereas filtering raw quaternions would need sign
    /// fixing and renormalising and would not reproduce the paper. Near 180 degrees from the
    /// first frame, `u_i` is unwrapped (by whole turns along its axis) to stay continuous from
    /// frame to frame, so the filter never averages across the pi discontinuity.
    pub fn smoothed(&self, smoothing: &GaussianSmoothing) -> PoseTrack {
        let Some(first) = self.rotvecs.first() else {
            return self.clone();
        };
        let p0 = Rotation::from_rotvec(*first);
        let inv_p0 = p0.inverse();
        let mut tangent: Vec<[f64; 3]> = self
            .rotvecs
            .iter()
            .map(|v| inv_p0.compose(&Rotation::from_rotvec(*v)).to_rotvec())
            .collect();
        unwrap_rotvecs(&mut tangent);
        let smooth = smoothing.smooth_vectors(&tangent);
        PoseTrack {
            rotvecs: smooth
                .into_iter()
                .map(|u| p0.compose(&Rotation::from_rotvec(u)).to_rotvec())
                .collect(),
            fps: self.fps,
        }
    }

    /// Appends a frame (a track growing as a live session computes it).
    pub fn push(&mut self, rotvec: [f64; 3]) -> Result<(), PoseError> {
        check_finite(&rotvec, "rotation vector")?;
        self.rotvecs.push(rotvec);
        Ok(())
    }

    /// Per-frame |rotation vector| (radians): the paper's pose plots.
    pub fn magnitudes(&self) -> Vec<f64> {
        self.rotvecs
            .iter()
            .map(|v| Rotation::from_rotvec(*v).angle())
            .collect()
    }

    /// Per frame step, the angle (radians) of the relative rotation `p_i^-1 p_{i+1}`: the
    /// angular speed in radians per frame (multiply by fps for radians per second). `len - 1`
    /// values.
    pub fn frame_to_frame_changes(&self) -> Vec<f64> {
        let rotations = self.rotations();
        rotations.windows(2).map(|w| w[0].angle_to(&w[1])).collect()
    }

    /// Mean absolute frame-to-frame change: the mean of [`PoseTrack::frame_to_frame_changes`]
    /// (0 for fewer than 2 frames).
    pub fn mean_abs_change(&self) -> f64 {
        mean(&self.frame_to_frame_changes())
    }

    /// The largest frame-to-frame change (0 for fewer than 2 frames).
    pub fn max_change(&self) -> f64 {
        self.frame_to_frame_changes()
            .into_iter()
            .fold(0.0, f64::max)
    }

    /// Per component (x, y, z of the rotation vector), the mean absolute difference between
    /// consecutive frames: the paper's ablation plots' "change in pose in each direction".
    pub fn mean_abs_component_change(&self) -> [f64; 3] {
        let steps = self.rotvecs.len().saturating_sub(1);
        if steps == 0 {
            return [0.0; 3];
        }
        let mut acc = [0.0; 3];
        for w in self.rotvecs.windows(2) {
            for c in 0..3 {
                acc[c] += (w[1][c] - w[0][c]).abs();
            }
        }
        acc.map(|a| a / steps as f64)
    }

    /// Per-frame geodesic angle (radians) between this track and `truth`.
    pub fn errors_to(&self, truth: &PoseTrack) -> Result<Vec<f64>, PoseError> {
        if self.len() != truth.len() {
            return Err(PoseError::LengthMismatch {
                what: "frames in the ground-truth pose track",
                expected: self.len(),
                actual: truth.len(),
            });
        }
        Ok(self
            .rotvecs
            .iter()
            .zip(&truth.rotvecs)
            .map(|(a, b)| Rotation::from_rotvec(*a).angle_to(&Rotation::from_rotvec(*b)))
            .collect())
    }

    /// Mean geodesic angle (radians) to a ground-truth track of the same length. Both tracks
    /// are compared as given: make both relative to their first frame first if only relative
    /// motion matters.
    pub fn mean_error_to(&self, truth: &PoseTrack) -> Result<f64, PoseError> {
        let errors = self.errors_to(truth)?;
        if errors.is_empty() {
            return Err(PoseError::Empty("pose track"));
        }
        Ok(mean(&errors))
    }

    /// The summary metrics.
    pub fn stats(&self) -> PoseStats {
        let magnitudes = self.magnitudes();
        PoseStats {
            frames: self.len(),
            fps: self.fps,
            mean_angle: mean(&magnitudes),
            max_angle: magnitudes.iter().copied().fold(0.0, f64::max),
            mean_abs_change: self.mean_abs_change(),
            max_change: self.max_change(),
        }
    }
}

/// Makes consecutive rotation vectors continuous: each is replaced by the equivalent vector
/// (the same axis, the angle changed by whole turns) nearest its predecessor.
fn unwrap_rotvecs(v: &mut [[f64; 3]]) {
    for i in 1..v.len() {
        let cur = v[i];
        let angle = (cur[0] * cur[0] + cur[1] * cur[1] + cur[2] * cur[2]).sqrt();
        if angle < 1e-6 {
            continue;
        }
        let axis = cur.map(|c| c / angle);
        let prev = v[i - 1];
        let along: f64 = (0..3).map(|c| (prev[c] - cur[c]) * axis[c]).sum();
        let turns = (along / (2.0 * PI)).round();
        if turns != 0.0 {
            v[i] = std::array::from_fn(|c| cur[c] + 2.0 * PI * turns * axis[c]);
        }
    }
}

fn check_fps(fps: f64) -> Result<(), PoseError> {
    if fps.is_finite() && fps > 0.0 {
        Ok(())
    } else {
        Err(PoseError::InvalidFps(fps))
    }
}

fn mean(values: &[f64]) -> f64 {
    if values.is_empty() {
        0.0
    } else {
        values.iter().sum::<f64>() / values.len() as f64
    }
}
