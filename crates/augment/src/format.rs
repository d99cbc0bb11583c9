//! The pose track formats and how to read them ([`PoseFormat`], [`ImportOptions`]): what the
//! readers, the track finder and the importer all take.

use std::fmt;
use std::str::FromStr;

use hava_pose::{EulerConvention, Matrix3, Rotation};

use crate::error::{AugmentError, Result};

/// The pose track formats `hava augment-pose` reads (details in each reader's module).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PoseFormat {
    /// DECA/EMOCA FLAME pose parameters: the first 3 values are the global rotation
    /// (axis-angle, radians, FLAME's frame), the next 3 the jaw (ignored). See [`crate::deca`].
    Deca,
    /// OpenFace 2 FeatureExtraction CSV (`pose_Rx/Ry/Rz`, radians, camera frame). See
    /// [`crate::openface`].
    OpenFace,
    /// MediaPipe facial transformation matrices (4 x 4, with scale). See [`crate::mediapipe`].
    MediaPipe,
    /// Plain rotation vectors (axis-angle, radians), CSV or npy. See [`crate::plain`].
    AxisAngle,
    /// Plain Euler angles in degrees in a stated convention, CSV or npy. See [`crate::plain`].
    EulerDegrees,
}

impl PoseFormat {
    pub const ALL: [PoseFormat; 5] = [
        PoseFormat::Deca,
        PoseFormat::OpenFace,
        PoseFormat::MediaPipe,
        PoseFormat::AxisAngle,
        PoseFormat::EulerDegrees,
    ];

    /// The name the CLI accepts (`--format`).
    pub fn name(self) -> &'static str {
        match self {
            PoseFormat::Deca => "deca",
            PoseFormat::OpenFace => "openface",
            PoseFormat::MediaPipe => "mediapipe",
            PoseFormat::AxisAngle => "axis-angle",
            PoseFormat::EulerDegrees => "euler",
        }
    }

    /// File extensions (lowercase) that hold tracks of this format.
    pub fn extensions(self) -> &'static [&'static str] {
        match self {
            PoseFormat::OpenFace => &["csv"],
            PoseFormat::Deca => &["npy", "npz"],
            PoseFormat::MediaPipe | PoseFormat::AxisAngle | PoseFormat::EulerDegrees => {
                &["npy", "csv", "txt"]
            }
        }
    }

    /// Whether a folder can be one track (DECA's per-frame files).
    pub fn folder_is_track(self) -> bool {
        self == PoseFormat::Deca
    }

    /// The change of basis from the tracker's frame to the mesh frame (x right, y up, z
    /// towards the viewer) applied when [`ImportOptions::basis`] is `None`: OpenFace's camera
    /// frame has y down and z forward, so `diag(1, -1, -1)`; FLAME (DECA) and MediaPipe's
    /// canonical face already use the mesh frame; plain tracks are taken as given.
    pub fn default_basis(self) -> Option<Matrix3> {
        match self {
            PoseFormat::OpenFace => Some(CAMERA_TO_MESH),
            _ => None,
        }
    }
}

/// A camera frame (x right, y down, z forward) to the mesh frame (y up, z towards the
/// viewer).
pub const CAMERA_TO_MESH: Matrix3 = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];

impl fmt::Display for PoseFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for PoseFormat {
    type Err = AugmentError;

    /// Accepts the names of [`PoseFormat::name`] and the aliases `emoca`, `rotvec`,
    /// `axisangle`, `euler-degrees` (case-insensitive).
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "deca" | "emoca" => Ok(PoseFormat::Deca),
            "openface" => Ok(PoseFormat::OpenFace),
            "mediapipe" => Ok(PoseFormat::MediaPipe),
            "axis-angle" | "axisangle" | "rotvec" => Ok(PoseFormat::AxisAngle),
            "euler" | "euler-degrees" => Ok(PoseFormat::EulerDegrees),
            _ => Err(AugmentError::InvalidOption(format!(
                "unknown pose format {s:?}: expected one of deca, openface, mediapipe, axis-angle, euler"
            ))),
        }
    }
}

/// How to read tracks.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportOptions {
    pub format: PoseFormat,
    /// The tracks' frame rate. Required for every format but OpenFace, whose rate is
    /// estimated from its `frame` and `timestamp` columns when this is `None`.
    pub fps: Option<f64>,
    /// The Euler convention of [`PoseFormat::EulerDegrees`] tracks (scipy notation via
    /// [`EulerConvention::parse`]: `"xyz"` extrinsic, `"XYZ"` intrinsic). Required there,
    /// ignored elsewhere.
    pub euler: Option<EulerConvention>,
    /// OpenFace rows whose `confidence` is below this are treated as dropped (0.8 by
    /// default, the usual cut for OpenFace's landmark confidence).
    pub min_confidence: f64,
    /// The change of basis to the mesh frame (`R -> B R B^T`); `None`: the format's
    /// [`PoseFormat::default_basis`].
    pub basis: Option<Matrix3>,
}

impl ImportOptions {
    /// Defaults for `format`: no fps, no Euler convention, confidence 0.8, default basis.
    pub fn new(format: PoseFormat) -> Self {
        ImportOptions {
            format,
            fps: None,
            euler: None,
            min_confidence: DEFAULT_MIN_CONFIDENCE,
            basis: None,
        }
    }

    pub(crate) fn validate(&self) -> Result<()> {
        if let Some(fps) = self.fps
            && !(fps.is_finite() && fps > 0.0)
        {
            return Err(AugmentError::InvalidOption(format!(
                "track fps must be finite and > 0 (got {fps})"
            )));
        }
        if self.fps.is_none() && self.format != PoseFormat::OpenFace {
            return Err(AugmentError::InvalidOption(format!(
                "the {} format needs the tracks' frame rate (--fps)",
                self.format
            )));
        }
        if self.format == PoseFormat::EulerDegrees && self.euler.is_none() {
            return Err(AugmentError::InvalidOption(
                "the euler format needs the Euler convention (--euler, e.g. xyz or ZYX)".into(),
            ));
        }
        if !self.min_confidence.is_finite() {
            return Err(AugmentError::InvalidOption(format!(
                "minimum confidence must be finite (got {})",
                self.min_confidence
            )));
        }
        if let Some(b) = self.basis
            && Rotation::IDENTITY.change_basis(b).is_err()
        {
            return Err(AugmentError::InvalidOption(format!(
                "basis {b:?} is not an orthonormal matrix"
            )));
        }
        Ok(())
    }

    pub(crate) fn fps_or_err(&self) -> Result<f64> {
        self.fps.ok_or_else(|| {
            AugmentError::InvalidOption(format!(
                "the {} format needs the tracks' frame rate (--fps)",
                self.format
            ))
        })
    }
}

pub const DEFAULT_MIN_CONFIDENCE: f64 = 0.8;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_parse_by_name_and_alias() {
        for f in PoseFormat::ALL {
            assert_eq!(f.name().parse::<PoseFormat>().unwrap(), f);
        }
        assert_eq!("EMOCA".parse::<PoseFormat>().unwrap(), PoseFormat::Deca);
        assert_eq!(
            "rotvec".parse::<PoseFormat>().unwrap(),
            PoseFormat::AxisAngle
        );
        assert!("openpose".parse::<PoseFormat>().is_err());
    }
}
