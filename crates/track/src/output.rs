//! A tracked video on disk, one folder per video:
//!
//! | file | what |
//! |---|---|
//! | `landmarks.npy` | `[T, 478, 3]` f32, normalised image coordinates (x, y in 0..1, z in units of x) |
//! | `metric_landmarks.npy` | `[T, 468, 3]` f32, centimetres, canonical face frame (head pose removed) |
//! | `transforms.npy` | `[T, 4, 4]` f32, facial transformation matrices (canonical face -> camera), row-major |
//! | `blendshapes.npy` | `[T, 52]` f32, scores in [`crate::blendshapes::NAMES`] order |
//! | `present.npy`, `presence.npy` | `[T]` whether a face was found; the landmark model's presence score |
//! | `track.csv` | per frame: time, present, presence, rotation (degrees: pitch, yaw, roll), translation (cm), blendshapes |
//! | `track.json` | the video, its rate and size, face frames, how gaps were filled |
//! | `pose.png`, `overlay.png` | head rotation over time; landmarks drawn on frames spread over the video |
//!
//! Frames without a face are flagged in `present.npy` (and `track.csv`) and filled from the
//! nearest tracked frames (linear between two, held at the ends) so the arrays stay
//! regular; a video with no face at all is an error, not a file of invented faces.

use std::io::Write;
use std::path::{Path, PathBuf};

use hava_io::{ArrayData, NpyArray};
use hava_pose::{EulerConvention, Similarity};
use hava_render::{Chart, RgbaImage, Series};

use crate::blendshapes;
use crate::error::{Result, TrackError};
use crate::landmarks::LANDMARKS;
use crate::tracker::FaceFrame;
use crate::video::{RgbFrame, VideoInfo};

/// Frames kept for the overlay picture.
pub const OVERLAY_FRAMES: usize = 6;

/// A whole video's results, in frame order (`None`: no face in that frame).
#[derive(Debug, Clone)]
pub struct Track {
    pub video: PathBuf,
    pub info: VideoInfo,
    pub frames: Vec<Option<FaceFrame>>,
}

impl Track {
    pub fn face_frames(&self) -> usize {
        self.frames.iter().filter(|f| f.is_some()).count()
    }

    /// Each frame's value from the tracked frames: linear between the nearest two, held at
    /// the ends. `None` when no frame has a face.
    fn filled<T: Clone>(
        &self,
        value: impl Fn(&FaceFrame) -> Vec<T>,
        lerp: impl Fn(&T, &T, f32) -> T,
    ) -> Option<Vec<Vec<T>>> {
        let known: Vec<(usize, Vec<T>)> = self
            .frames
            .iter()
            .enumerate()
            .filter_map(|(i, f)| f.as_ref().map(|f| (i, value(f))))
            .collect();
        if known.is_empty() {
            return None;
        }
        let mut out = Vec::with_capacity(self.frames.len());
        let mut next = 0;
        for i in 0..self.frames.len() {
            while next < known.len() && known[next].0 < i {
                next += 1;
            }
            let v = match (next.checked_sub(1).map(|p| &known[p]), known.get(next)) {
                (_, Some((j, v))) if *j == i => v.clone(),
                (Some((a, va)), Some((b, vb))) => {
                    let t = (i - a) as f32 / (b - a) as f32;
                    va.iter().zip(vb).map(|(x, y)| lerp(x, y, t)).collect()
                }
                (Some((_, v)), None) | (None, Some((_, v))) => v.clone(),
                (None, None) => unreachable!("known is not empty"),
            };
            out.push(v);
        }
        Some(out)
    }
}

fn lerp_f32(a: &f32, b: &f32, t: f32) -> f32 {
    a + (b - a) * t
}

fn lerp3<T: Copy + Into<f64>>(a: &[T; 3], b: &[T; 3], t: f32) -> [f64; 3] {
    std::array::from_fn(|k| a[k].into() + (b[k].into() - a[k].into()) * t as f64)
}

fn write_npy(path: &Path, shape: Vec<usize>, data: ArrayData) -> Result<()> {
    NpyArray::new(shape, data, false)?.write(path)?;
    Ok(())
}

/// The rotation of a facial transformation matrix as (pitch, yaw, roll) in degrees
/// (intrinsic x-y-z about the camera axes; y up, z towards the viewer).
pub fn rotation_degrees(transform: &[[f64; 4]; 4]) -> Result<[f64; 3]> {
    let s = Similarity::from_matrix4(*transform)
        .map_err(|e| TrackError::Invalid(format!("not a similarity: {e}")))?;
    let convention = EulerConvention::parse("XYZ").expect("a valid convention");
    Ok(s.rotation.to_euler_degrees(convention))
}

/// Writes `track` into `dir` (created); `overlay` holds up to [`OVERLAY_FRAMES`] decoded
/// frames with their index, for the overlay picture.
pub fn write(track: &Track, dir: &Path, overlay: &[(usize, RgbFrame)]) -> Result<()> {
    let filled = Filled::of(track)?;
    std::fs::create_dir_all(dir)
        .map_err(|e| TrackError::io(dir, "cannot create output folder", e))?;
    filled.write_arrays(dir)?;
    let angles = filled
        .transforms
        .iter()
        .map(|t| {
            rotation_degrees(&std::array::from_fn(|r| {
                std::array::from_fn(|c| t[4 * r + c])
            }))
        })
        .collect::<Result<Vec<_>>>()?;
    filled.write_csv(&dir.join("track.csv"), &angles, track.info.fps)?;
    write_summary(track, &dir.join("track.json"))?;

    // Pictures: the head's rotation over time; landmarks on a few frames.
    let time: Vec<f64> = (0..filled.frames())
        .map(|i| i as f64 / track.info.fps)
        .collect();
    let mut chart = Chart::new(&format!("head rotation: {}", file_name(&track.video)))
        .x_label("time (s)")
        .y_label("degrees");
    for (k, label) in ["pitch", "yaw", "roll"].iter().enumerate() {
        let ys: Vec<f64> = angles.iter().map(|a| a[k]).collect();
        chart = chart.with_series(Series::from_xy(label, &time, &ys)?);
    }
    chart.save_png(dir.join("pose.png"))?;
    if !overlay.is_empty() {
        overlay_picture(track, overlay)?.save_png(dir.join("overlay.png"))?;
    }
    Ok(())
}

/// A track's per-frame values with the frames without a face filled in (see
/// `Track::filled`), as the files store them.
struct Filled {
    landmarks: Vec<Vec<[f32; 3]>>,
    metric: Vec<Vec<[f64; 3]>>,
    /// Row-major 4 x 4 face transforms.
    transforms: Vec<Vec<f64>>,
    shapes: Vec<Vec<f32>>,
    present: Vec<bool>,
    presence: Vec<f32>,
}

impl Filled {
    fn of(track: &Track) -> Result<Self> {
        let landmarks = track
            .filled(
                |f| f.landmarks.clone(),
                |a, b, t| lerp3(a, b, t).map(|v| v as f32),
            )
            .ok_or_else(|| TrackError::video(&track.video, "no face found in any frame"))?;
        let metric = track
            .filled(|f| f.pose.metric.clone(), lerp3)
            .expect("faces exist");
        let transforms = track
            .filled(
                |f| f.pose.transform.iter().flatten().copied().collect(),
                |a, b, t| a + (b - a) * t as f64,
            )
            .expect("faces exist");
        let shapes = track
            .filled(|f| f.blendshapes.clone(), lerp_f32)
            .expect("faces exist");
        Ok(Self {
            landmarks,
            metric,
            transforms,
            shapes,
            present: track.frames.iter().map(|f| f.is_some()).collect(),
            presence: track
                .frames
                .iter()
                .map(|f| f.as_ref().map_or(0.0, |f| f.presence))
                .collect(),
        })
    }

    fn frames(&self) -> usize {
        self.present.len()
    }

    /// landmarks, metric_landmarks, transforms, blendshapes, present and presence (.npy).
    fn write_arrays(&self, dir: &Path) -> Result<()> {
        let n = self.frames();
        write_npy(
            &dir.join("landmarks.npy"),
            vec![n, LANDMARKS, 3],
            ArrayData::Float32(self.landmarks.iter().flatten().flatten().copied().collect()),
        )?;
        write_npy(
            &dir.join("metric_landmarks.npy"),
            vec![n, self.metric[0].len(), 3],
            ArrayData::Float32(
                self.metric
                    .iter()
                    .flatten()
                    .flatten()
                    .map(|&v| v as f32)
                    .collect(),
            ),
        )?;
        write_npy(
            &dir.join("transforms.npy"),
            vec![n, 4, 4],
            ArrayData::Float32(
                self.transforms
                    .iter()
                    .flatten()
                    .map(|&v| v as f32)
                    .collect(),
            ),
        )?;
        write_npy(
            &dir.join("blendshapes.npy"),
            vec![n, blendshapes::NAMES.len()],
            ArrayData::Float32(self.shapes.iter().flatten().copied().collect()),
        )?;
        write_npy(
            &dir.join("present.npy"),
            vec![n],
            ArrayData::Bool(self.present.clone()),
        )?;
        write_npy(
            &dir.join("presence.npy"),
            vec![n],
            ArrayData::Float32(self.presence.clone()),
        )
    }

    /// One row a frame: time, presence, head rotation (`angles`, degrees) and
    /// translation, and the blendshape scores.
    fn write_csv(&self, path: &Path, angles: &[[f64; 3]], fps: f64) -> Result<()> {
        hava_io::atomic::write_atomically(path, |w| {
            write!(
                w,
                "frame,time_s,present,presence,pitch_deg,yaw_deg,roll_deg,tx_cm,ty_cm,tz_cm"
            )?;
            for name in blendshapes::NAMES {
                write!(w, ",{name}")?;
            }
            writeln!(w)?;
            for (i, (t, a)) in self.transforms.iter().zip(angles).enumerate() {
                write!(
                    w,
                    "{i},{:.4},{},{:.4},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3}",
                    i as f64 / fps,
                    u8::from(self.present[i]),
                    self.presence[i],
                    a[0],
                    a[1],
                    a[2],
                    t[3],
                    t[7],
                    t[11]
                )?;
                for s in &self.shapes[i] {
                    write!(w, ",{s:.5}")?;
                }
                writeln!(w)?;
            }
            Ok(())
        })
        .map_err(|e| TrackError::io(path, "cannot write", e))
    }
}

/// `track.json`: what was tracked, with what, and the blendshape names.
fn write_summary(track: &Track, path: &Path) -> Result<()> {
    let summary = serde_json::json!({
        "tool": format!("hava-track {}", env!("CARGO_PKG_VERSION")),
        "video": track.video.display().to_string(),
        "width": track.info.width,
        "height": track.info.height,
        "fps": track.info.fps,
        "frames": track.frames.len(),
        "face_frames": track.face_frames(),
        "detections": track.frames.iter().flatten().filter(|f| f.detected).count(),
        "gaps": "frames without a face (present = false) are filled: linear between the nearest tracked frames, held at the ends",
        "landmarks": "MediaPipe Face Landmarker (face_landmarker.task, Apache-2.0) converted to ONNX, run by tract",
        "blendshape_names": blendshapes::NAMES.to_vec(),
    });
    hava_io::atomic::write_atomically(path, |w| {
        serde_json::to_writer_pretty(&mut *w, &summary)?;
        writeln!(w)
    })
    .map_err(|e| TrackError::io(path, "cannot write", e))
}

fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// The frames side by side, each cropped to its face and scaled to 256 px, landmarks as
/// dots (green: tracked; red frame border: no face).
fn overlay_picture(track: &Track, frames: &[(usize, RgbFrame)]) -> Result<RgbaImage> {
    const SIDE: u32 = 256;
    let mut strip = RgbaImage::new(SIDE * frames.len() as u32, SIDE, [0, 0, 0, 255])?;
    for (slot, (index, frame)) in frames.iter().enumerate() {
        let face = track.frames.get(*index).and_then(|f| f.as_ref());
        let (w, h) = (frame.width as f32, frame.height as f32);
        // The crop: the face's region when there is one, else the middle of the frame.
        let (cx, cy, side) = match face {
            Some(f) => (f.roi.x_center * w, f.roi.y_center * h, f.roi.width * w),
            None => (w / 2.0, h / 2.0, w.min(h)),
        };
        let scale = side / SIDE as f32;
        let x0 = slot as i64 * SIDE as i64;
        for v in 0..SIDE {
            for u in 0..SIDE {
                let sx = cx + (u as f32 - SIDE as f32 / 2.0) * scale;
                let sy = cy + (v as f32 - SIDE as f32 / 2.0) * scale;
                let p = frame.sample_bilinear(sx, sy, crate::rect::Border::Zero);
                strip.set_pixel(
                    x0 + u as i64,
                    v as i64,
                    [p[0] as u8, p[1] as u8, p[2] as u8, 255],
                );
            }
        }
        match face {
            Some(f) => {
                for p in &f.landmarks {
                    let u = (p[0] * w - cx) / scale + SIDE as f32 / 2.0;
                    let v = (p[1] * h - cy) / scale + SIDE as f32 / 2.0;
                    strip.fill_rect(x0 + u as i64, v as i64, 2, 2, [40, 255, 80, 255]);
                }
            }
            None => strip.stroke_rect(x0, 0, SIDE as i64, SIDE as i64, [255, 40, 40, 255]),
        }
    }
    Ok(strip)
}

/// Which frame indices of a video of `frames` frames the overlay shows.
pub fn overlay_indices(frames: usize) -> Vec<usize> {
    if frames == 0 {
        return Vec::new();
    }
    let k = OVERLAY_FRAMES.min(frames);
    (0..k)
        .map(|i| (i * (frames - 1)) / (k - 1).max(1))
        .collect()
}

/// [`track_video`] with the default options, ffmpeg and ffprobe from PATH, no progress.
pub fn track_file(
    models: &crate::FaceModels,
    video: &Path,
) -> Result<(Track, Vec<(usize, RgbFrame)>)> {
    track_video(
        models,
        crate::TrackerOptions::default(),
        video,
        Path::new("ffmpeg"),
        Path::new("ffprobe"),
        |_, _| {},
    )
}

/// Tracks one video from start to end: `progress` is called after each frame with the
/// frames done and the container's estimate of the total.
pub fn track_video(
    models: &crate::FaceModels,
    options: crate::TrackerOptions,
    video: &Path,
    ffmpeg: &Path,
    ffprobe: &Path,
    mut progress: impl FnMut(u64, Option<u64>),
) -> Result<(Track, Vec<(usize, RgbFrame)>)> {
    let mut decoder = crate::Decoder::open(video, ffmpeg, ffprobe)?;
    let info = decoder.info().clone();
    // Frame count is not known up front for every container; keep every ~N-th frame for the
    // overlay and thin the set at the end.
    let mut tracker = crate::Tracker::new(models, options);
    let mut frames = Vec::new();
    let mut kept: Vec<(usize, RgbFrame)> = Vec::new();
    let mut index = 0usize;
    while let Some(frame) = decoder.next_frame()? {
        // Millisecond timestamps, as MediaPipe's video mode is normally fed.
        let time_us = (index as f64 * 1000.0 / info.fps).round() as i64 * 1000;
        frames.push(tracker.process(&frame, time_us)?);
        // Every 15th frame is a candidate for the overlay (at most ~2 GB of 720p frames
        // would be absurd, so candidates are thinned as they accumulate).
        if index.is_multiple_of(15) {
            kept.push((index, frame));
            if kept.len() > 4 * OVERLAY_FRAMES {
                kept = kept.into_iter().step_by(2).collect();
            }
        }
        index += 1;
        progress(index as u64, info.estimated_frames);
    }
    if frames.is_empty() {
        return Err(TrackError::video(video, "no frames decoded"));
    }
    let want = overlay_indices(kept.len());
    let overlay = want.into_iter().map(|i| kept[i].clone()).collect();
    Ok((
        Track {
            video: video.to_path_buf(),
            info,
            frames,
        },
        overlay,
    ))
}
