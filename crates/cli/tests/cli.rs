//! The `hava` binary end to end: what a user sees on stdout/stderr and the exit status.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn hava(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hava"))
        .args(args)
        .output()
        .expect("run hava")
}

/// `hava ARGS`, which must succeed (its stderr is the failure message).
fn hava_ok(args: &[&str]) -> Output {
    let run = hava(args);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    run
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn shared_assets() -> Option<PathBuf> {
    let dir = repo().join("../shared/assets");
    if dir.is_dir() {
        Some(dir)
    } else {
        hava_testkit::skip_optional(&format!("{} not found", dir.display()));
        None
    }
}

fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            files.extend(files_under(&path));
        } else if path.extension().is_some_and(|e| e != "md") {
            files.push(path);
        }
    }
    files.sort();
    files
}

#[test]
fn info_describes_every_shared_asset() {
    let Some(assets) = shared_assets() else {
        return;
    };
    // The formats hava reads: speech and FLAME. shared/ also holds video, the ICT-FaceKit
    // archive and MediaPipe's models, which `hava info` rightly refuses.
    let files: Vec<PathBuf> = ["speech", "flame"]
        .iter()
        .map(|d| assets.join(d))
        .filter(|d| d.is_dir())
        .flat_map(|d| files_under(&d))
        .collect();
    assert!(files.len() >= 8, "expected the speech and FLAME assets");
    let args: Vec<&str> = files.iter().map(|p| p.to_str().unwrap()).collect();
    let out = hava(&[&["info"], args.as_slice()].concat());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for file in &files {
        assert!(stdout.contains(file.to_str().unwrap()), "{file:?} missing");
    }
    assert!(stdout.contains("vertices:        5023"), "{stdout}");
    assert!(stdout.contains("triangles:       9976"), "{stdout}");
    assert!(stdout.contains("lips: array int64 [254]"), "{stdout}");
    assert!(stdout.contains("48000 Hz"), "{stdout}");
    assert!(stdout.contains("2 channels"), "{stdout}");
    assert!(stdout.contains("24-bit"), "{stdout}");
}

#[test]
fn info_on_the_default_face() {
    let face = repo().join("assets/face/canonical_face.obj");
    let out = hava(&["info", face.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(stdout.contains("vertices:        468"), "{stdout}");
    assert!(stdout.contains("boundary loops:  4"), "{stdout}");
}

#[test]
fn bad_files_give_one_error_line_naming_the_file_and_fail() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("empty.wav", &b""[..]),
        ("garbage.ply", &b"ply\nformat nonsense\n"[..]),
        (
            "truncated.npy",
            &b"\x93NUMPY\x01\x00\x76\x00{'descr': '<f4'"[..],
        ),
        ("mystery.bin", &b"hello world"[..]),
    ];
    for (name, bytes) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let out = hava(&["info", path.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{name}: should fail");
        let first = stderr.lines().next().unwrap_or_default();
        assert!(
            first.starts_with("error: ") && first.contains(name),
            "{name}: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
    }
    let missing = dir.path().join("missing.obj");
    let out = hava(&["info", missing.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.obj"));
}

#[test]
fn model_summary_counts_both_stages() {
    let face = repo().join("assets/face/canonical_face.obj");
    let out = hava(&["model", "summary", "--template", face.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    for module in ["alm", "agm", "mlm", "fsm", "psm", "stage 1", "stage 2"] {
        assert!(stdout.contains(module), "{module}: {stdout}");
    }
    assert!(stdout.contains("468 vertices"), "{stdout}");
}

#[test]
fn data_check_passes_clean_and_fails_broken_datasets() {
    let fixtures = repo().join("crates/data/tests/fixtures/datasets");
    let clean = hava(&[
        "data",
        "check",
        fixtures.join("faceformer").to_str().unwrap(),
    ]);
    assert!(clean.status.success());
    assert!(String::from_utf8_lossy(&clean.stdout).contains("verdict: PASS"));
    let broken = hava(&[
        "data",
        "check",
        "--json",
        fixtures.join("faceformer_broken").to_str().unwrap(),
    ]);
    assert!(!broken.status.success());
    let json: serde_json::Value = serde_json::from_slice(&broken.stdout).expect("JSON report");
    assert!(json["errors"].as_u64().unwrap() > 0, "{json}");
}

#[test]
fn data_merge_refuses_a_subject_twice_in_one_line() {
    let fixture = repo().join("crates/data/tests/fixtures/datasets/faceformer");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("merged");
    let f = fixture.to_str().unwrap();
    let run = hava(&["data", "merge", f, f, "--out", out.to_str().unwrap()]);
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("is also in"), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(!out.exists());
}

#[test]
fn track_writes_every_output_of_a_real_clip_and_refuses_a_missing_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("track");
    let missing = dir.path().join("missing.mp4");
    let run = hava(&[
        "track",
        missing.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("missing.mp4: no such file"), "{stderr}");

    let Some(assets) = shared_assets() else {
        return;
    };
    let video = assets.join("video/obama/clip06.mp4");
    if !video.is_file() || Command::new("ffmpeg").arg("-version").output().is_err() {
        hava_testkit::skip_optional(&format!("{} or ffmpeg missing", video.display()));
        return;
    }
    hava_ok(&[
        "track",
        video.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let clip = out.join("clip06");
    for file in [
        "landmarks.npy",
        "metric_landmarks.npy",
        "transforms.npy",
        "blendshapes.npy",
        "present.npy",
        "presence.npy",
        "track.csv",
        "track.json",
        "pose.png",
        "overlay.png",
    ] {
        assert!(clip.join(file).is_file(), "{file}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(clip.join("track.json")).unwrap()).unwrap();
    assert_eq!(summary["frames"], 61);
    assert_eq!(summary["face_frames"], 61);
    let csv = std::fs::read_to_string(clip.join("track.csv")).unwrap();
    assert_eq!(csv.lines().count(), 62);
    assert!(csv.lines().next().unwrap().contains("jawOpen"));

    // The tracked face's motion as ARKit weights, against MediaPipe's own scores.
    let arkit_out = dir.path().join("arkit");
    hava_ok(&[
        "arkit",
        clip.to_str().unwrap(),
        "--out",
        arkit_out.to_str().unwrap(),
    ]);
    let track = hava::arkit::ArkitTrack::read_json(&arkit_out.join("clip06/arkit.json")).unwrap();
    assert_eq!(track.weights.len(), 61);
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(arkit_out.join("agreement.json")).unwrap())
            .unwrap();
    let jaw = rows
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["name"] == "jawOpen")
        .unwrap();
    let r = jaw["correlation"].as_f64().unwrap();
    eprintln!("clip06 jawOpen: hava vs MediaPipe r {r:.3}");
    // Measured 0.53 here (pooled over the eight clips 0.58; README "ARKit out").
    assert!(r > 0.4, "jawOpen agrees with MediaPipe's at r {r:.3}");
}

/// `hava arkit` on an npy of face motion: a mouth that opens gives jawOpen; a file of the
/// wrong topology is one error line naming it.
#[test]
fn arkit_solves_face_motion_and_refuses_other_topologies() {
    let dir = tempfile::tempdir().unwrap();
    let face = hava::mesh::Mesh::load(repo().join("assets/face/canonical_face.obj")).unwrap();
    let rig = hava::synth::Rig::default_face().unwrap();
    let resolved = rig.resolve_with_regions(&face.vertices, None).unwrap();
    let jaw = resolved.group("jaw").dense(face.vertices.len());
    // 20 frames at rest, 20 with everything below the mouth's seam 8 mm lower.
    let mut values = Vec::new();
    for t in 0..40 {
        for (v, p) in face.vertices.iter().enumerate() {
            let drop = if t >= 20 { 0.008 * jaw[v] } else { 0.0 };
            values.extend_from_slice(&[p[0], p[1] - drop, p[2]]);
        }
    }
    let npy = dir.path().join("motion.npy");
    hava::io::npy::write_f32(&npy, &[40, 468, 3], &values).unwrap();
    let out = dir.path().join("out");
    hava_ok(&[
        "arkit",
        npy.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--fps",
        "30",
    ]);
    let track = hava::arkit::ArkitTrack::read_json(&out.join("motion/arkit.json")).unwrap();
    let a = hava::arkit::arkit_index("jawOpen").unwrap();
    let (rest, open) = (track.weights[5][a], track.weights[39][a]);
    assert!(open > rest + 0.1, "jawOpen {rest} at rest, {open} opened");

    let wrong = dir.path().join("wrong.npy");
    hava::io::npy::write_f32(&wrong, &[2, 100, 3], &vec![0.0; 600]).unwrap();
    let run = hava(&[
        "arkit",
        wrong.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("wrong.npy") && stderr.contains("468"),
        "{stderr}"
    );
    // A missing file: named, and its cause said once.
    let run = hava(&["arkit", dir.path().join("none.npy").to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        !run.status.success() && stderr.contains("none.npy"),
        "{stderr}"
    );
    assert_eq!(stderr.matches("os error 2").count(), 1, "{stderr}");
}

#[test]
fn data_from_video_makes_a_dataset_that_data_check_passes() {
    let Some(assets) = shared_assets() else {
        return;
    };
    let clips = assets.join("video/obama");
    if !clips.join("clip06.mp4").is_file()
        || Command::new("ffmpeg").arg("-version").output().is_err()
    {
        hava_testkit::skip_optional("the Obama clips or ffmpeg missing");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let videos = dir.path().join("videos");
    std::fs::create_dir_all(&videos).unwrap();
    for (clip, name) in [("clip06", "obama_s1"), ("clip07", "obama_s2")] {
        std::os::unix::fs::symlink(
            clips.join(format!("{clip}.mp4")),
            videos.join(format!("{name}.mp4")),
        )
        .unwrap();
    }
    let out = dir.path().join("ds");
    let run = hava_ok(&[
        "data",
        "from-video",
        videos.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        stdout.contains("2 sequences of 1 speaker(s) (obama), 135 frames"),
        "{stdout}"
    );
    let check = hava_ok(&["data", "check", out.to_str().unwrap(), "--json"]);
    let report: serde_json::Value = serde_json::from_slice(&check.stdout).unwrap();
    assert_eq!(report["verdict"], "pass", "{report}");
    assert_eq!(report["fps"], 29.97, "{report}");
    assert_eq!(report["frames"], 135, "{report}");
    // The faces are the default face's topology at its scale: an inter-ocular distance of
    // about the canonical face's (9 cm), in metres.
    let faces = hava::io::NpyArray::read(out.join("vertices_npy/obama_s1.npy")).unwrap();
    assert_eq!(faces.shape(), &[61, 468 * 3]);
    let v = faces.to_f32_vec().unwrap();
    let p = |i: usize| [v[3 * i], v[3 * i + 1], v[3 * i + 2]];
    let (a, b) = (p(33), p(263));
    let iod = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    assert!((0.07..0.11).contains(&iod), "{iod}");
    let poses = hava::io::NpyArray::read(out.join("poses_npy/obama_s1.npy")).unwrap();
    assert_eq!(poses.shape(), &[61, 3]);
    assert_eq!(&poses.to_f32_vec().unwrap()[..3], &[0.0, 0.0, 0.0]);

    // The paper's pose augmentation from the same videos, tracked by hava itself.
    let augmented = dir.path().join("augmented");
    hava_ok(&[
        "augment-pose",
        "--data",
        out.to_str().unwrap(),
        "--videos",
        videos.to_str().unwrap(),
        "--out",
        augmented.to_str().unwrap(),
    ]);
    for name in ["obama_s1", "obama_s2"] {
        assert!(
            augmented.join(format!("video_poses/{name}.npy")).is_file(),
            "{name}"
        );
        assert!(
            augmented
                .join(format!("video_tracks/{name}/track.csv"))
                .is_file(),
            "{name}"
        );
    }
    let smoothed = hava::io::NpyArray::read(augmented.join("poses_npy/obama_s1.npy")).unwrap();
    assert_eq!(smoothed.shape(), &[61, 3]);
    // clip06's head turns by several degrees over its two seconds.
    let largest = smoothed
        .to_f32_vec()
        .unwrap()
        .chunks_exact(3)
        .map(|r| (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt())
        .fold(0f32, f32::max);
    assert!(largest.to_degrees() > 3.0, "{}", largest.to_degrees());
}
