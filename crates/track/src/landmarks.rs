//! The face landmark model (MediaPipe's Face Mesh V2 with attention): a 256 x 256 crop of
//! the face region in, 478 landmarks (468 face mesh vertices, then 10 iris points) and a
//! face-presence logit out; the landmarks are projected back into the frame, and the next
//! frame's region is derived from them.

use crate::rect::{Border, NormRect};
use crate::video::RgbFrame;

pub const INPUT_SIZE: usize = 256;
pub const LANDMARKS: usize = 478;
/// Outer eye corners, the subject's right then left: the line that is turned level.
const EYE_LINE: (usize, usize) = (33, 263);

/// The model's input tensor for the region `roi` of `frame` (HWC, values in 0..1).
pub fn input(frame: &RgbFrame, roi: &NormRect) -> Vec<f32> {
    roi.crop(frame, INPUT_SIZE, (0.0, 1.0), Border::Replicate)
}

/// The model's raw output (`[478 * 3]` in crop pixels) in normalised coordinates of a
/// frame of size `image`: x, y as fractions of the frame, z in the units of x (MediaPipe's
/// `NormalizedLandmark`).
pub fn project(raw: &[f32], roi: &NormRect, image: (u32, u32)) -> Vec<[f32; 3]> {
    let size = INPUT_SIZE as f32;
    // z scales as the crop's x axis does in the frame: the length, in normalised frame
    // units, of the crop's unit x step, which a turned region on a non-square frame
    // stretches (MediaPipe's LandmarkProjectionCalculator with the image size).
    let (s, c) = roi.rotation.sin_cos();
    let aspect = image.0 as f32 / image.1 as f32;
    let z_scale = roi.width * (c * c + s * s * aspect * aspect).sqrt();
    raw.chunks_exact(3)
        .take(LANDMARKS)
        .map(|p| {
            let [x, y] = roi.project(p[0] / size, p[1] / size);
            [x, y, p[2] / size * z_scale]
        })
        .collect()
}

/// The region for the next frame: the landmarks' bounding box turned level along the eye
/// line, squared and enlarged 1.5 times.
pub fn next_roi(landmarks: &[[f32; 3]], image: (u32, u32)) -> NormRect {
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for p in landmarks {
        x0 = x0.min(p[0]);
        y0 = y0.min(p[1]);
        x1 = x1.max(p[0]);
        y1 = y1.max(p[1]);
    }
    let a = landmarks[EYE_LINE.0];
    let b = landmarks[EYE_LINE.1];
    NormRect::from_box(
        [x0, y0, x1 - x0, y1 - y0],
        [a[0], a[1]],
        [b[0], b[1]],
        image,
    )
    .transformed(1.5, true, image)
}
