//! Head pose from landmarks as MediaPipe's face geometry pipeline computes it: the
//! landmarks are lifted from the screen into a metric 3-D space under a perspective camera
//! (vertical field of view 63 degrees, near plane 1), the scale found in two passes, and the
//! canonical face fitted to them by a weighted orthogonal Procrustes solve (33 weighted
//! landmarks around the eyes, nose and forehead, the parts that do not move with speech).
//! The result is the facial transformation matrix: canonical face (cm) -> camera space.

use std::path::Path;

use hava_pose::fit_similarity;

use crate::error::{Result, TrackError};

/// The canonical face's vertex count: the landmarks the geometry uses.
pub const CANONICAL_VERTICES: usize = 468;
const VERTICAL_FOV_DEGREES: f64 = 63.0;
const NEAR: f64 = 1.0;

/// The geometry pipeline's data (`assets/mediapipe/geometry.json`).
#[derive(Debug, Clone)]
pub struct Geometry {
    /// Canonical face vertices, centimetres, y up.
    pub canonical: Vec<[f64; 3]>,
    /// Procrustes weight per canonical vertex (zero for most).
    pub weights: Vec<f64>,
    pub triangles: Vec<[u32; 3]>,
}

#[derive(serde::Deserialize)]
struct GeometryFile {
    canonical_vertices: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    procrustes_weights: Vec<(usize, f64)>,
}

impl Geometry {
    pub fn load(path: &Path) -> Result<Self> {
        let bad = |message: String| TrackError::Model {
            path: path.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(path)
            .map_err(|e| TrackError::io(path, "cannot read face geometry", e))?;
        let file: GeometryFile =
            serde_json::from_str(&text).map_err(|e| bad(format!("not face geometry JSON: {e}")))?;
        if file.canonical_vertices.len() != CANONICAL_VERTICES {
            return Err(bad(format!(
                "{} canonical vertices, expected {CANONICAL_VERTICES}",
                file.canonical_vertices.len()
            )));
        }
        let mut weights = vec![0.0; CANONICAL_VERTICES];
        for (i, w) in file.procrustes_weights {
            if i >= CANONICAL_VERTICES || !(w.is_finite() && w >= 0.0) {
                return Err(bad(format!("bad Procrustes weight {w} for landmark {i}")));
            }
            weights[i] = w;
        }
        if weights.iter().sum::<f64>() <= 0.0 {
            return Err(bad("no Procrustes weights".into()));
        }
        Ok(Self {
            canonical: file.canonical_vertices,
            weights,
            triangles: file.triangles,
        })
    }

    /// The facial transformation matrix (row-major, column-vector convention: translation
    /// in the last column) for landmarks in normalised image coordinates (x, y in 0..1, z
    /// in MediaPipe's units: width-relative) of an image `width x height`.
    pub fn pose(&self, landmarks: &[[f32; 3]], width: u32, height: u32) -> Result<FacePose> {
        if landmarks.len() < CANONICAL_VERTICES {
            return Err(TrackError::Invalid(format!(
                "{} landmarks, the face geometry needs {CANONICAL_VERTICES}",
                landmarks.len()
            )));
        }
        let frustum = Frustum::new(width, height);
        // Screen space: x, y on the near plane, z scaled like x.
        let screen: Vec<[f64; 3]> = landmarks[..CANONICAL_VERTICES]
            .iter()
            .map(|p| {
                let x = p[0] as f64 * (frustum.right - frustum.left) + frustum.left;
                let y = (1.0 - p[1] as f64) * (frustum.top - frustum.bottom) + frustum.bottom;
                [x, y, p[2] as f64 * (frustum.right - frustum.left)]
            })
            .collect();
        let depth_offset = screen.iter().map(|p| p[2]).sum::<f64>() / screen.len() as f64;
        // First pass: the scale of the projected points, z flipped to the camera's handedness.
        let flipped: Vec<[f64; 3]> = screen.iter().map(|p| [p[0], p[1], -p[2]]).collect();
        let first = self.scale_of(&flipped)?;
        // Second pass: unprojected with the first scale.
        let second = self.scale_of(&unproject(&screen, depth_offset, first))?;
        let metric = unproject(&screen, depth_offset, first * second);
        let transform = head_similarity(&self.canonical, &metric, &self.weights)?;
        // The landmarks in the canonical face's frame: the inverse similarity applied.
        let (linear, t) = (
            &transform,
            [transform[0][3], transform[1][3], transform[2][3]],
        );
        let s2: f64 = (0..3).map(|r| linear[r][0] * linear[r][0]).sum();
        let canonical_space = metric
            .iter()
            .map(|p| {
                let d: [f64; 3] = std::array::from_fn(|k| p[k] - t[k]);
                // (sR)^-1 = R^T / s = (sR)^T / s^2.
                std::array::from_fn(|c| (0..3).map(|r| linear[r][c] * d[r]).sum::<f64>() / s2)
            })
            .collect();
        Ok(FacePose {
            transform,
            metric: canonical_space,
        })
    }

    fn scale_of(&self, target: &[[f64; 3]]) -> Result<f64> {
        let m = head_similarity(&self.canonical, target, &self.weights)?;
        Ok((m[0][0] * m[0][0] + m[1][0] * m[1][0] + m[2][0] * m[2][0]).sqrt())
    }
}

/// A face's pose and its landmarks in metric space.
#[derive(Debug, Clone, PartialEq)]
pub struct FacePose {
    /// Canonical face (cm) -> camera space, row-major, translation in the last column
    /// (MediaPipe's facial transformation matrix).
    pub transform: [[f64; 4]; 4],
    /// The 468 landmarks in centimetres in the canonical face's frame (head pose removed).
    pub metric: Vec<[f64; 3]>,
}

struct Frustum {
    left: f64,
    right: f64,
    bottom: f64,
    top: f64,
}

impl Frustum {
    fn new(width: u32, height: u32) -> Self {
        let height_at_near = 2.0 * NEAR * (0.5 * VERTICAL_FOV_DEGREES.to_radians()).tan();
        let width_at_near = width as f64 * height_at_near / height as f64;
        Self {
            left: -0.5 * width_at_near,
            right: 0.5 * width_at_near,
            bottom: -0.5 * height_at_near,
            top: 0.5 * height_at_near,
        }
    }
}

/// Depth moved to the near plane and divided by `scale`, x and y scaled by depth (from the
/// near plane out into the scene), z flipped into the camera's handedness.
fn unproject(screen: &[[f64; 3]], depth_offset: f64, scale: f64) -> Vec<[f64; 3]> {
    screen
        .iter()
        .map(|p| {
            let z = (p[2] - depth_offset + NEAR) / scale;
            [p[0] * z / NEAR, p[1] * z / NEAR, -z]
        })
        .collect()
}

/// The canonical face's similarity onto measured landmarks ([`fit_similarity`]).
fn head_similarity(
    canonical: &[[f64; 3]],
    target: &[[f64; 3]],
    weights: &[f64],
) -> Result<[[f64; 4]; 4]> {
    fit_similarity(canonical, target, weights)
        .map_err(|e| TrackError::Invalid(format!("landmarks give no head pose: {e}")))
}
