//! hava's head-pose core: rotations and their representations ([`rotation`]), per-frame
//! pose tracks with resampling, scaling, offsets and the pose metrics ([`track`]), the
//! paper's Gaussian smoothing of pose tracks ([`smoothing`]), and applying a pose to mesh
//! vertices about a pivot with per-vertex weights ([`apply`]).
//!
//! A pose is a rotation vector (axis-angle, radians) per frame, as the paper's PsM outputs
//! it: the head's rotation relative to the first frame. Everything here works on plain arrays
//! (`&[[f32; 3]]` vertices, `[f64; 3]` rotation vectors) and reads no files; importers build
//! tracks with [`PoseTrack::from_euler_degrees`], [`PoseTrack::from_matrices`] or
//! [`PoseTrack::new`], and parse pose tables (CSV, text) by the one set of rules of [`file`]. Arithmetic is f64 throughout; vertex
//! positions are f32 in and out.
//!
//! ```
//! use hava_pose::{GaussianSmoothing, HeightFalloff, PoseRig, PoseTrack, default_pivot};
//!
//! // Two frames of a 3-vertex "mesh", and a pose track (e.g. PsM output at 60 fps).
//! let template = vec![[0.0f32, 0.1, 0.0], [0.0, -0.05, 0.02], [0.0, -0.15, 0.0]];
//! let track = PoseTrack::new(vec![[0.0, 0.0, 0.0], [0.05, 0.1, 0.0]], 60.0)?
//!     .relative_to_first()
//!     .scaled(0.8)?
//!     .smoothed(&GaussianSmoothing::paper());
//! let pivot = default_pivot(&template)?;
//! let weights = HeightFalloff::for_mesh(&template, pivot)?.weights(&template)?;
//! let rig = PoseRig::new(pivot, Some(&weights))?;
//! let mut frames: Vec<[f32; 3]> = [template.clone(), template.clone()].concat();
//! rig.apply_sequence(&mut frames, template.len(), &track)?;
//! println!("mean angular speed {} rad/frame", track.mean_abs_change());
//! # Ok::<(), hava_pose::PoseError>(())
//! ```

pub mod apply;
pub mod file;
pub mod procrustes;
pub mod rotation;
pub mod smoothing;
pub mod track;

pub use apply::{
    HeightFalloff, PoseRig, apply_pose, apply_pose_in_place, apply_pose_sequence, default_pivot,
    default_pivot_along,
};
pub use procrustes::fit_similarity;
pub use rotation::{
    Axis, EulerConvention, EulerFrame, Matrix3, Matrix4, Rotation, Similarity, nearest_rotation,
};
pub use smoothing::{Boundary, GaussianSmoothing};
pub use track::{PoseStats, PoseTrack};

/// Everything that can go wrong with pose data. None of these concern files (this crate reads
/// none); importers add the path.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    #[error("non-finite value in {0}")]
    NonFinite(String),
    #[error("not a rotation matrix (determinant {det:.3e}, must be > 0 and not near 0): {matrix}")]
    NotARotation { det: f64, matrix: String },
    #[error("degenerate input: {0}")]
    Degenerate(String),
    #[error(
        "unknown Euler sequence {0:?}: expected three of x,y,z (extrinsic) or of X,Y,Z (intrinsic), no two consecutive axes equal"
    )]
    BadEulerSequence(String),
    #[error("invalid frame rate {0}: must be finite and > 0")]
    InvalidFps(f64),
    #[error("invalid smoothing parameters: {0}")]
    InvalidSmoothing(String),
    #[error("weight {value} of vertex {index} is not in [0, 1]")]
    InvalidWeight { index: usize, value: f32 },
    #[error("invalid weight falloff: {0}")]
    InvalidFalloff(String),
    #[error("{what}: expected {expected}, got {actual}")]
    LengthMismatch {
        what: &'static str,
        expected: usize,
        actual: usize,
    },
    #[error("{0} is empty")]
    Empty(&'static str),
}
