//! MediaPipe's regions of interest: a rotated rectangle in normalised image coordinates
//! (`NormalizedRect`), made from a detection or from landmarks and enlarged for the next
//! step, and the crop that turns one into a model's input tensor (`ImageToTensor`).

use crate::video::RgbFrame;

/// A rotated rectangle; centre and size are fractions of the image's width and height,
/// `rotation` is in radians, clockwise on screen (y points down).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormRect {
    pub x_center: f32,
    pub y_center: f32,
    pub width: f32,
    pub height: f32,
    pub rotation: f32,
}

/// How samples outside the image are filled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Border {
    /// Black (the detector's letterbox).
    Zero,
    /// The nearest edge pixel (the landmark model's crops).
    Replicate,
}

/// Wraps an angle into [-pi, pi).
pub fn normalize_radians(angle: f32) -> f32 {
    use std::f32::consts::PI;
    angle - 2.0 * PI * ((angle + PI) / (2.0 * PI)).floor()
}

impl NormRect {
    /// The axis-aligned box `[xmin, ymin, width, height]` (normalised) turned by the line
    /// from point `start` to point `end` (normalised), so that line becomes horizontal
    /// (MediaPipe's `DetectionsToRectsCalculator`, target angle 0).
    pub fn from_box(bbox: [f32; 4], start: [f32; 2], end: [f32; 2], image: (u32, u32)) -> NormRect {
        let (w, h) = (image.0 as f32, image.1 as f32);
        let rotation =
            normalize_radians(-(-(end[1] - start[1]) * h).atan2((end[0] - start[0]) * w));
        NormRect {
            x_center: bbox[0] + bbox[2] / 2.0,
            y_center: bbox[1] + bbox[3] / 2.0,
            width: bbox[2],
            height: bbox[3],
            rotation,
        }
    }

    /// Enlarged by `scale` about its centre, first made square on its longer side in
    /// pixels when `square_long` (MediaPipe's `RectTransformationCalculator`, no shift).
    pub fn transformed(self, scale: f32, square_long: bool, image: (u32, u32)) -> NormRect {
        let (w, h) = (image.0 as f32, image.1 as f32);
        let (mut width, mut height) = (self.width, self.height);
        if square_long {
            let long = (width * w).max(height * h);
            width = long / w;
            height = long / h;
        }
        NormRect {
            width: width * scale,
            height: height * scale,
            ..self
        }
    }

    /// A point given in the rectangle's own unit square (0..1, as a model's output
    /// tensor) mapped to normalised image coordinates (`LandmarkProjectionCalculator`).
    pub fn project(&self, x: f32, y: f32) -> [f32; 2] {
        let (s, c) = self.rotation.sin_cos();
        let (dx, dy) = (x - 0.5, y - 0.5);
        [
            (c * dx - s * dy) * self.width + self.x_center,
            (s * dx + c * dy) * self.height + self.y_center,
        ]
    }

    /// The rectangle's pixels resampled (bilinear) into a `size x size` RGB tensor, HWC,
    /// values mapped linearly from 0..255 to `range` (`ImageToTensorCalculator`).
    pub fn crop(
        &self,
        frame: &RgbFrame,
        size: usize,
        range: (f32, f32),
        border: Border,
    ) -> Vec<f32> {
        let (w, h) = (frame.width as f32, frame.height as f32);
        let (s, c) = self.rotation.sin_cos();
        let (cx, cy) = (self.x_center * w, self.y_center * h);
        let (rw, rh) = (self.width * w, self.height * h);
        let scale = (range.1 - range.0) / 255.0;
        let mut out = vec![0f32; size * size * 3];
        for v in 0..size {
            let dy = (v as f32 / size as f32 - 0.5) * rh;
            for u in 0..size {
                let dx = (u as f32 / size as f32 - 0.5) * rw;
                let sx = cx + c * dx - s * dy;
                let sy = cy + s * dx + c * dy;
                let rgb = frame.sample_bilinear(sx, sy, border);
                let o = (v * size + u) * 3;
                for k in 0..3 {
                    out[o + k] = rgb[k] * scale + range.0;
                }
            }
        }
        out
    }
}
