//! hava-track against MediaPipe's own Face Landmarker (the Python wheel, run by
//! scripts/reference/mediapipe_track.py on the same ffmpeg-decoded frames) on real
//! talking-head video from ../shared/assets/video/obama: landmarks, head pose and
//! blendshapes, in video mode (tracking and smoothing) and image mode (detection per frame).
//!
//! Needs ../shared (test-only video, never committed) and a Python with mediapipe 0.10.21
//! (`HAVA_MEDIAPIPE_PYTHON`, else `python3`); skips loudly without them. Missing video
//! fails under `HAVA_REQUIRE_SHARED`, missing mediapipe under `HAVA_REQUIRE_MEDIAPIPE` (set by
//! .ci/run once its install succeeded).

use std::path::{Path, PathBuf};
use std::process::Command;

use hava_io::NpzReader;
use hava_track::{FaceModels, TrackerOptions, output};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn skip(why: &str, required_by: &str) {
    eprintln!("SKIPPED: {why}");
    assert!(
        std::env::var_os(required_by).is_none(),
        "{required_by} is set but {why}"
    );
}

fn python() -> PathBuf {
    std::env::var_os("HAVA_MEDIAPIPE_PYTHON")
        .map_or_else(|| PathBuf::from("python3"), PathBuf::from)
}

fn has_mediapipe(python: &Path) -> bool {
    Command::new(python)
        .args(["-c", "import mediapipe"])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn percentile(values: &mut [f64], q: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * q).round() as usize]
}

/// Rotation angle between the rotation parts of two similarity transforms, degrees.
fn angle_between(a: &[f64], b: &[f64]) -> f64 {
    let rot = |m: &[f64]| {
        let r: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| m[4 * i + j]));
        hava_pose::nearest_rotation(r).unwrap()
    };
    let (ra, rb) = (rot(a), rot(b));
    let trace: f64 = (0..3)
        .map(|i| (0..3).map(|k| ra[k][i] * rb[k][i]).sum::<f64>())
        .sum();
    ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees()
}

fn compare(clip: &str, tracking: bool) {
    let shared = repo().join("../shared/assets");
    let video = shared.join("video/obama").join(clip);
    let task = shared.join("mediapipe/face_landmarker.task");
    if !video.is_file() || !task.is_file() {
        return skip(
            &format!("{} or the MediaPipe task is absent", video.display()),
            "HAVA_REQUIRE_SHARED",
        );
    }
    let python = python();
    if !has_mediapipe(&python) {
        return skip(
            &format!(
                "{} cannot import mediapipe (pip install -r scripts/reference/requirements-mediapipe.txt; set HAVA_MEDIAPIPE_PYTHON)",
                python.display()
            ),
            "HAVA_REQUIRE_MEDIAPIPE",
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("reference.npz");
    let mode = if tracking { "video" } else { "image" };
    let status = Command::new(&python)
        .arg(repo().join("scripts/reference/mediapipe_track.py"))
        .args([&task, &video, &reference])
        .arg(mode)
        .status()
        .unwrap();
    assert!(status.success(), "the MediaPipe reference failed");
    let mut npz = NpzReader::open(&reference).unwrap();
    let ref_landmarks = npz.read("landmarks").unwrap().to_f64_vec().unwrap();
    let ref_transforms = npz.read("transforms").unwrap().to_f64_vec().unwrap();
    let ref_shapes = npz.read("blendshapes").unwrap().to_f64_vec().unwrap();

    let models = FaceModels::load(&repo().join("assets/mediapipe")).unwrap();
    let options = TrackerOptions {
        tracking,
        ..TrackerOptions::default()
    };
    let (track, _) = output::track_video(
        &models,
        options,
        &video,
        Path::new("ffmpeg"),
        Path::new("ffprobe"),
        |_, _| {},
    )
    .unwrap();
    let n = track.frames.len();
    assert_eq!(n * 478 * 3, ref_landmarks.len(), "frame counts differ");
    let (w, h) = (track.info.width as f64, track.info.height as f64);
    let (mut lm_err, mut pose_err, mut shape_err) = (Vec::new(), Vec::new(), Vec::new());
    for (i, frame) in track.frames.iter().enumerate() {
        let frame = frame
            .as_ref()
            .unwrap_or_else(|| panic!("{clip}: no face in frame {i}"));
        let r = |k: usize, c: usize| ref_landmarks[(i * 478 + k) * 3 + c];
        let iod = ((r(33, 0) - r(263, 0)) * w).hypot((r(33, 1) - r(263, 1)) * h);
        for (k, p) in frame.landmarks.iter().enumerate() {
            let d = ((p[0] as f64 - r(k, 0)) * w).hypot((p[1] as f64 - r(k, 1)) * h);
            lm_err.push(d / iod);
        }
        let ours: Vec<f64> = frame.pose.transform.iter().flatten().copied().collect();
        pose_err.push(angle_between(&ours, &ref_transforms[i * 16..(i + 1) * 16]));
        for (k, s) in frame.blendshapes.iter().enumerate() {
            shape_err.push((*s as f64 - ref_shapes[i * 52 + k]).abs());
        }
    }
    let lm_median = percentile(&mut lm_err, 0.5);
    let lm_p95 = percentile(&mut lm_err, 0.95);
    let pose_median = percentile(&mut pose_err, 0.5);
    let pose_max = percentile(&mut pose_err, 1.0);
    let shape_median = percentile(&mut shape_err, 0.5);
    let shape_p99 = percentile(&mut shape_err, 0.99);
    eprintln!(
        "{clip} ({mode} mode, {n} frames): landmarks median {lm_median:.4} p95 {lm_p95:.4} IOD; \
         pose median {pose_median:.3} max {pose_max:.3} deg; blendshapes median {shape_median:.5} p99 {shape_p99:.4}"
    );
    // The aims are 0.02 IOD, 1 degree and 0.05; the measured agreement is ~50x tighter.
    assert!(lm_median < 0.002 && lm_p95 < 0.01, "landmarks");
    assert!(pose_median < 0.2 && pose_max < 1.0, "pose");
    assert!(shape_median < 0.005 && shape_p99 < 0.05, "blendshapes");
}

#[test]
fn video_mode_matches_mediapipe() {
    compare("clip06.mp4", true);
}

#[test]
fn image_mode_matches_mediapipe() {
    compare("clip07.mp4", false);
}
