//! A training dataset from talking-head videos (`hava data from-video`), in the FaceFormer
//! layout hava's training and evaluation read unchanged:
//!
//! ```text
//! wav/<speaker>_<sentence>.wav            the soundtrack, 16 kHz mono
//! vertices_npy/<speaker>_<sentence>.npy   T x 468*3 f32, metres: the tracked face with the
//!                                         head pose removed, at the canonical face's scale
//!                                         (the default face's topology and frame)
//! poses_npy/<speaker>_<sentence>.npy      T x 3 rotation vectors (radians), the tracked head
//!                                         rotation relative to the sequence's first frame
//! templates.pkl                           {speaker: (468, 3)}: the median face over the
//!                                         speaker's quietest frames (the neutral template)
//! dataset.json                            the frame rate, sources, what was filled
//! ```
//!
//! Videos are named `<speaker>_<sentence>.<ext>` (the speaker is the part before the last
//! `_`; a name without one is its own speaker). Frames without a face are filled from their
//! neighbours and counted; a video with fewer than half of its frames tracked is refused.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hava_io::{ArrayData, NpyArray};
use hava_pose::Similarity;

use crate::error::{Result, TrackError};
use crate::geometry::CANONICAL_VERTICES;
use crate::models::FaceModels;
use crate::output::{self, Track};
use crate::tracker::TrackerOptions;

/// Centimetres (MediaPipe's metric space) to metres (the default face's units).
const CM: f32 = 0.01;
/// The share of a speaker's frames, quietest first, whose median face is the template.
const QUIET_SHARE: f64 = 0.2;

/// Where the tools are and how to track.
#[derive(Debug, Clone)]
pub struct FromVideoOptions {
    pub ffmpeg: PathBuf,
    pub ffprobe: PathBuf,
    pub tracker: TrackerOptions,
}

impl Default for FromVideoOptions {
    fn default() -> Self {
        Self {
            ffmpeg: PathBuf::from("ffmpeg"),
            ffprobe: PathBuf::from("ffprobe"),
            tracker: TrackerOptions::default(),
        }
    }
}

/// What was written.
#[derive(Debug, Clone, PartialEq)]
pub struct FromVideoSummary {
    pub sequences: usize,
    pub speakers: Vec<String>,
    pub frames: usize,
    pub filled_frames: usize,
    pub fps: f64,
}

fn speaker_of(stem: &str) -> String {
    match stem.rsplit_once('_') {
        Some((speaker, _)) if !speaker.is_empty() => speaker.to_string(),
        _ => stem.to_string(),
    }
}

fn write_npy(path: &Path, shape: Vec<usize>, values: Vec<f32>) -> Result<()> {
    NpyArray::new(shape, ArrayData::Float32(values), false)?.write(path)?;
    Ok(())
}

/// Frame loudness: RMS of the soundtrack over each video frame's span.
fn frame_rms(samples: &[f32], rate: u32, fps: f64, frames: usize) -> Vec<f64> {
    (0..frames)
        .map(|k| {
            let a = ((k as f64 / fps) * rate as f64) as usize;
            let b = (((k + 1) as f64 / fps) * rate as f64) as usize;
            let span = &samples[a.min(samples.len())..b.min(samples.len())];
            if span.is_empty() {
                return 0.0;
            }
            (span.iter().map(|&s| (s as f64).powi(2)).sum::<f64>() / span.len() as f64).sqrt()
        })
        .collect()
}

/// For each frame, the nearest frame with a face (the earlier one on a tie), in one pass;
/// gaps are filled from it. At least one frame must have a face.
fn nearest_present(present: &[bool]) -> Vec<usize> {
    let known: Vec<usize> = (0..present.len()).filter(|&i| present[i]).collect();
    let mut next = 0;
    (0..present.len())
        .map(|i| {
            while next < known.len() && known[next] < i {
                next += 1;
            }
            let after = known.get(next).copied();
            let before = next.checked_sub(1).map(|k| known[k]);
            match (before, after) {
                (Some(b), Some(a)) if i - b <= a - i => b,
                (_, Some(a)) => a,
                (Some(b), None) => b,
                (None, None) => unreachable!("at least one frame has a face"),
            }
        })
        .collect()
}

/// One video's faces and poses.
struct Tracked {
    /// Per frame the 468 points, metres, canonical frame (gaps filled).
    faces: Vec<Vec<[f32; 3]>>,
    /// Rotation vectors relative to the first frame.
    poses: Vec<[f64; 3]>,
    /// Frames without a face, filled from the nearest tracked one.
    filled: usize,
}

/// Per speaker, every frame's loudness and face (for the neutral template).
type QuietFrames = BTreeMap<String, Vec<(f64, Vec<[f32; 3]>)>>;

/// The tracked faces of `track` (filled), in metres in the canonical frame, and the
/// rotation vectors relative to the first frame.
fn faces_and_poses(track: &Track) -> Result<Tracked> {
    let present: Vec<bool> = track.frames.iter().map(Option::is_some).collect();
    let source = nearest_present(&present);
    let mut faces = Vec::with_capacity(track.frames.len());
    let mut rotations = Vec::with_capacity(track.frames.len());
    for (i, &from) in source.iter().enumerate() {
        let f = track.frames[from].as_ref().expect("a tracked frame");
        faces.push(
            f.pose
                .metric
                .iter()
                .map(|p| p.map(|v| v as f32 * CM))
                .collect::<Vec<_>>(),
        );
        let s = Similarity::from_matrix4(f.pose.transform).map_err(|e| {
            TrackError::Invalid(format!("{}: frame {i}: {e}", track.video.display()))
        })?;
        rotations.push(s.rotation);
    }
    // Relative to the first frame, that frame exactly the identity (hava-pose's rule).
    let poses = hava_pose::PoseTrack::from_rotations(&rotations, track.info.fps)
        .map_err(|e| TrackError::Invalid(format!("{}: {e}", track.video.display())))?
        .relative_to_first()
        .rotvecs()
        .to_vec();
    Ok(Tracked {
        faces,
        poses,
        filled: present.iter().filter(|&&p| !p).count(),
    })
}

/// Tracks every video in `videos` and writes the dataset into `out` (created; files are
/// written whole, then renamed). `progress` gets (done, total, current file).
pub fn from_videos(
    models: &FaceModels,
    videos: &[PathBuf],
    out: &Path,
    options: &FromVideoOptions,
    mut progress: impl FnMut(usize, usize, &Path),
) -> Result<FromVideoSummary> {
    if videos.is_empty() {
        return Err(TrackError::Invalid(
            "no videos to build a dataset from".into(),
        ));
    }
    for dir in ["wav", "vertices_npy", "poses_npy"] {
        let d = out.join(dir);
        std::fs::create_dir_all(&d).map_err(|e| TrackError::io(&d, "cannot create", e))?;
    }
    let mut fps: Option<f64> = None;
    // Per speaker: (loudness, face) of every frame, for the template.
    let mut quiet = QuietFrames::new();
    let (mut frames_total, mut filled_total) = (0, 0);
    let mut sources = Vec::new();
    for (k, video) in videos.iter().enumerate() {
        progress(k, videos.len(), video);
        let stem = video
            .file_stem()
            .ok_or_else(|| TrackError::video(video, "no file name"))?
            .to_string_lossy()
            .into_owned();
        let (track, _) = output::track_video(
            models,
            options.tracker,
            video,
            &options.ffmpeg,
            &options.ffprobe,
            |_, _| {},
        )?;
        let n = track.frames.len();
        check_track(&track, video, &mut fps)?;
        let Tracked {
            faces,
            poses,
            filled,
        } = faces_and_poses(&track)?;
        let wav = out.join("wav").join(format!("{stem}.wav"));
        crate::video::extract_soundtrack(&options.ffmpeg, video, &wav)?;
        let audio = hava_audio::load_mono(&wav, None)
            .map_err(|e| TrackError::video(&wav, format!("unreadable soundtrack: {e}")))?;
        let rms = frame_rms(&audio.samples, audio.sample_rate, track.info.fps, n);
        write_npy(
            &out.join("vertices_npy").join(format!("{stem}.npy")),
            vec![n, CANONICAL_VERTICES * 3],
            faces.iter().flatten().flatten().copied().collect(),
        )?;
        write_npy(
            &out.join("poses_npy").join(format!("{stem}.npy")),
            vec![n, 3],
            poses.iter().flatten().map(|&v| v as f32).collect(),
        )?;
        quiet
            .entry(speaker_of(&stem))
            .or_default()
            .extend(rms.into_iter().zip(faces));
        frames_total += n;
        filled_total += filled;
        sources.push(
            serde_json::json!({"video": video.display().to_string(), "sequence": stem,
            "frames": n, "filled_frames": filled}),
        );
    }
    progress(videos.len(), videos.len(), Path::new(""));
    let templates = quiet_templates(quiet);
    let speakers: Vec<String> = templates.iter().map(|t| t.0.clone()).collect();
    hava_io::pickle_writer::write(
        out.join("templates.pkl"),
        &hava_io::pickle_writer::points_dict(templates)?,
    )?;
    let fps = fps.expect("at least one video");
    write_manifest(&out.join("dataset.json"), fps, sources)?;
    Ok(FromVideoSummary {
        sequences: videos.len(),
        speakers,
        frames: frames_total,
        filled_frames: filled_total,
        fps,
    })
}

/// A track is usable when a face shows in at least half its frames and its rate is the
/// rate of the videos before it (`fps`, set by the first).
fn check_track(track: &Track, video: &Path, fps: &mut Option<f64>) -> Result<()> {
    let n = track.frames.len();
    if track.face_frames() * 2 < n {
        return Err(TrackError::video(
            video,
            format!(
                "a face in only {} of {n} frames: too few to learn from",
                track.face_frames()
            ),
        ));
    }
    match *fps {
        Some(f) if (f - track.info.fps).abs() > 1e-6 => Err(TrackError::video(
            video,
            format!(
                "{} frames/s, the videos before it {f}: one dataset has one rate",
                track.info.fps
            ),
        )),
        _ => {
            *fps = Some(track.info.fps);
            Ok(())
        }
    }
}

/// Each speaker's neutral template: per vertex and axis, the median over the quietest
/// [`QUIET_SHARE`] of its frames.
fn quiet_templates(quiet: QuietFrames) -> Vec<(String, Vec<[f32; 3]>)> {
    let mut templates = Vec::new();
    for (speaker, mut frames) in quiet {
        frames.sort_by(|a, b| a.0.total_cmp(&b.0));
        let keep = ((frames.len() as f64 * QUIET_SHARE).ceil() as usize).clamp(1, frames.len());
        let mut template = vec![[0f32; 3]; CANONICAL_VERTICES];
        let mut column = Vec::with_capacity(keep);
        for (v, slot) in template.as_flattened_mut().iter_mut().enumerate() {
            column.clear();
            column.extend(frames[..keep].iter().map(|f| f.1[v / 3][v % 3]));
            column.sort_by(f32::total_cmp);
            *slot = column[column.len() / 2];
        }
        templates.push((speaker, template));
    }
    templates
}

/// `dataset.json`: how the dataset was made, and its sequences (`sources`).
fn write_manifest(path: &Path, fps: f64, sources: Vec<serde_json::Value>) -> Result<()> {
    let manifest = serde_json::json!({
        "format": "hava data from-video (FaceFormer layout)",
        "tool": format!("hava-track {}", env!("CARGO_PKG_VERSION")),
        "fps": fps,
        "vertices": "MediaPipe Face Landmarker metric landmarks 0..467 (head pose removed, canonical face scale), metres",
        "poses": "rotation vectors relative to each sequence's first frame (facial transformation matrices)",
        "templates": format!("per speaker, the median face over the quietest {:.0}% of its frames", QUIET_SHARE * 100.0),
        "filled": "frames without a face take the nearest tracked frame",
        "sequences": sources,
    });
    hava_io::atomic::write_atomically(path, |w| {
        serde_json::to_writer_pretty(&mut *w, &manifest)?;
        std::io::Write::write_all(w, b"\n")
    })
    .map_err(|e| TrackError::io(path, "cannot write", e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_take_the_nearest_tracked_frame() {
        let present = [false, true, false, false, false, true, false];
        // Frame 3 is as far from 1 as from 5: the earlier one.
        assert_eq!(nearest_present(&present), vec![1, 1, 1, 1, 5, 5, 5]);
        assert_eq!(nearest_present(&[true, true]), vec![0, 1]);
    }
}
