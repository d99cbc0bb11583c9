//! Face detection as MediaPipe's Face Detector graph does it (BlazeFace short range):
//! the frame letterboxed into 128 x 128, the model's 896 SSD boxes decoded against fixed
//! anchors, scores thresholded and overlapping boxes merged by weighted non-maximum
//! suppression, then mapped back to the frame.

use crate::rect::{Border, NormRect};
use crate::video::RgbFrame;

/// The detector's input side.
pub const INPUT_SIZE: usize = 128;
const KEYPOINTS: usize = 6;
const COORDS: usize = 4 + 2 * KEYPOINTS;

/// A detected face in normalised frame coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    pub score: f32,
    /// `[xmin, ymin, width, height]`.
    pub bbox: [f32; 4],
    /// Right eye, left eye, nose tip, mouth, right ear tragion, left ear tragion (the
    /// subject's right and left).
    pub keypoints: [[f32; 2]; KEYPOINTS],
}

impl Detection {
    /// The landmark model's region: turned so the eyes are level, enlarged 1.5 times
    /// (the Face Detector's `expanded_face_rects`).
    pub fn roi(&self, image: (u32, u32)) -> NormRect {
        NormRect::from_box(self.bbox, self.keypoints[0], self.keypoints[1], image)
            .transformed(1.5, false, image)
    }
}

/// SSD anchor centres (width and height fixed to 1): 4 layers with strides 8, 16, 16, 16
/// and two anchors per layer and cell, layers of equal stride sharing cells (MediaPipe's
/// `SsdAnchorsCalculator` with the Face Detector's options).
pub fn anchors() -> Vec<[f32; 2]> {
    let strides = [8usize, 16, 16, 16];
    let mut out = Vec::with_capacity(896);
    let mut layer = 0;
    while layer < strides.len() {
        let mut last = layer;
        while last < strides.len() && strides[last] == strides[layer] {
            last += 1;
        }
        let per_cell = 2 * (last - layer);
        let cells = INPUT_SIZE.div_ceil(strides[layer]);
        for y in 0..cells {
            for x in 0..cells {
                let centre = [
                    (x as f32 + 0.5) / cells as f32,
                    (y as f32 + 0.5) / cells as f32,
                ];
                out.extend(std::iter::repeat_n(centre, per_cell));
            }
        }
        layer = last;
    }
    out
}

/// The region the detector sees: the whole frame, padded to a square (letterbox).
pub fn letterbox(image: (u32, u32)) -> NormRect {
    let (w, h) = (image.0 as f32, image.1 as f32);
    let side = w.max(h);
    NormRect {
        x_center: 0.5,
        y_center: 0.5,
        width: side / w,
        height: side / h,
        rotation: 0.0,
    }
}

/// The detector's input tensor for `frame` (HWC, values in -1..1).
pub fn input(frame: &RgbFrame) -> Vec<f32> {
    letterbox((frame.width, frame.height)).crop(frame, INPUT_SIZE, (-1.0, 1.0), Border::Zero)
}

fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let x0 = a[0].max(b[0]);
    let y0 = a[1].max(b[1]);
    let x1 = (a[0] + a[2]).min(b[0] + b[2]);
    let y1 = (a[1] + a[3]).min(b[1] + b[3]);
    let inter = (x1 - x0).max(0.0) * (y1 - y0).max(0.0);
    let union = a[2] * a[3] + b[2] * b[3] - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// Decodes the model's outputs (`regressors` [896 x 16], `classificators` [896]) into the
/// faces above `min_score`, merged where they overlap by more than `min_suppression`
/// (IoU), best first, in normalised frame coordinates.
pub fn decode(
    regressors: &[f32],
    scores: &[f32],
    image: (u32, u32),
    min_score: f32,
    min_suppression: f32,
) -> Vec<Detection> {
    let anchors = anchors();
    let scale = INPUT_SIZE as f32;
    let mut raw: Vec<Detection> = Vec::new();
    for (i, anchor) in anchors.iter().enumerate() {
        let Some(&logit) = scores.get(i) else { break };
        let score = 1.0 / (1.0 + (-logit.clamp(-100.0, 100.0)).exp());
        if score.is_nan() || score < min_score {
            continue;
        }
        let r = &regressors[i * COORDS..(i + 1) * COORDS];
        let (xc, yc) = (r[0] / scale + anchor[0], r[1] / scale + anchor[1]);
        let (w, h) = (r[2] / scale, r[3] / scale);
        let keypoints = std::array::from_fn(|k| {
            [
                r[4 + 2 * k] / scale + anchor[0],
                r[5 + 2 * k] / scale + anchor[1],
            ]
        });
        raw.push(Detection {
            score,
            bbox: [xc - w / 2.0, yc - h / 2.0, w, h],
            keypoints,
        });
    }
    // Weighted NMS: each kept box is the score-weighted mean of the boxes it absorbs.
    raw.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept = Vec::new();
    while !raw.is_empty() {
        let top = raw[0].clone();
        let (group, rest): (Vec<Detection>, Vec<Detection>) = raw
            .into_iter()
            .partition(|d| iou(&top.bbox, &d.bbox) > min_suppression);
        raw = rest;
        let total: f32 = group.iter().map(|d| d.score).sum();
        let mut merged = top.clone();
        if group.len() > 1 && total > 0.0 {
            merged.bbox = std::array::from_fn(|k| {
                // Corners are averaged, as MediaPipe does, then turned back into a size.
                let corner = |d: &Detection| match k {
                    0 => d.bbox[0],
                    1 => d.bbox[1],
                    2 => d.bbox[0] + d.bbox[2],
                    _ => d.bbox[1] + d.bbox[3],
                };
                group.iter().map(|d| corner(d) * d.score).sum::<f32>() / total
            });
            merged.bbox[2] -= merged.bbox[0];
            merged.bbox[3] -= merged.bbox[1];
            merged.keypoints = std::array::from_fn(|k| {
                std::array::from_fn(|c| {
                    group
                        .iter()
                        .map(|d| d.keypoints[k][c] * d.score)
                        .sum::<f32>()
                        / total
                })
            });
        }
        kept.push(merged);
    }
    // From the letterboxed square back to the frame.
    let lb = letterbox(image);
    let to_frame = |p: [f32; 2]| lb.project(p[0], p[1]);
    for d in &mut kept {
        let [x0, y0] = to_frame([d.bbox[0], d.bbox[1]]);
        let [x1, y1] = to_frame([d.bbox[0] + d.bbox[2], d.bbox[1] + d.bbox[3]]);
        d.bbox = [x0, y0, x1 - x0, y1 - y0];
        for k in &mut d.keypoints {
            *k = to_frame(*k);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anchors_are_the_face_detectors_896() {
        let a = anchors();
        assert_eq!(a.len(), 896);
        assert_eq!(a[0], [0.5 / 16.0, 0.5 / 16.0]);
        assert_eq!(a[1], a[0]);
        // The 8x8 grid starts after 16 * 16 * 2 anchors, 6 to a cell.
        assert_eq!(a[512], [0.5 / 8.0, 0.5 / 8.0]);
        assert_eq!(a[517], a[512]);
        assert_eq!(a[518], [1.5 / 8.0, 0.5 / 8.0]);
    }

    #[test]
    fn overlapping_boxes_merge_by_score() {
        // Two anchors at the same cell predicting boxes 2 px apart, one far away box.
        let mut reg = vec![0f32; 896 * COORDS];
        let mut scores = vec![-10f32; 896];
        for (i, dx) in [(0usize, 0.0f32), (1, 2.0)] {
            reg[i * COORDS] = dx;
            reg[i * COORDS + 2] = 20.0;
            reg[i * COORDS + 3] = 20.0;
            scores[i] = 3.0;
        }
        reg[700 * COORDS + 2] = 10.0;
        reg[700 * COORDS + 3] = 10.0;
        scores[700] = 1.0;
        let found = decode(&reg, &scores, (128, 128), 0.5, 0.3);
        assert_eq!(found.len(), 2);
        // Equal scores: the merged centre is halfway, 1 px right of the anchor.
        let centre = found[0].bbox[0] + found[0].bbox[2] / 2.0;
        assert!(
            (centre - (0.5 / 16.0 + 1.0 / 128.0)).abs() < 1e-6,
            "{centre}"
        );
        assert!(found[1].score < found[0].score);
    }
}
