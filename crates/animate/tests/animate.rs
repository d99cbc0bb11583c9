//! End-to-end tests of `hava_animate::run` on the default face with tiny seeded models.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::*;
use hava_animate::{
    AnimateError, AnimateOptions, Format, HeadChoice, PoseFileOptions, PoseSource, Stage1Path, run,
};
use hava_mesh::Mesh;
use hava_pose::{PoseRig, Rotation};

struct Fixture {
    dir: tempfile::TempDir,
    template: Mesh,
    model: PathBuf,
}

fn fixture(seed: u64) -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let template = Mesh::load(default_face()).unwrap();
    let model = dir.path().join("tiny.safetensors");
    make_checkpoint(&model, &template, &tiny_config(), seed, true);
    Fixture {
        dir,
        template,
        model,
    }
}

/// Frame `i` of a `(T, N, 3)` array.
fn frame(values: &[f32], n: usize, i: usize) -> &[f32] {
    &values[i * n * 3..(i + 1) * n * 3]
}

/// Poses `face` (flat `(T, N, 3)`) rigidly with rotation vectors `pose` (flat `(T, 3)`).
fn posed(face: &[f32], pose: &[f32], n: usize, pivot: [f32; 3]) -> Vec<f32> {
    let rig = PoseRig::new(pivot, None).unwrap();
    let mut out = face.to_vec();
    for (i, f) in out.chunks_exact_mut(n * 3).enumerate() {
        let p = [pose[3 * i], pose[3 * i + 1], pose[3 * i + 2]].map(f64::from);
        rig.apply_in_place(f.as_chunks_mut::<3>().0, p).unwrap();
    }
    out
}

#[test]
fn chunked_run_equals_one_pass_for_both_stage1_paths() {
    let fx = fixture(7);
    let speech = speech_file(fx.dir.path(), "clip.wav", 1.6, 1);
    let (face_ref, pose_ref) = one_pass(&fx.model, &fx.template, &speech);
    let n = fx.template.num_vertices();
    for path in [Stage1Path::Reference, Stage1Path::Engine] {
        let out = fx.dir.path().join(format!("out-{path:?}"));
        let mut o = quick_options(&speech, &fx.model, &out);
        // Small chunks and feature segments: many seams inside one clip.
        o.chunk_frames = 7;
        o.feature_segment_s = 0.25;
        o.stage1 = path;
        let report = run(&o, &()).unwrap();
        assert_eq!(report.frames, 96);
        assert!(
            report.chunks > 10 && report.feature_segments > 3,
            "{report:?}"
        );
        let (shape, face) = read_npy(&out.join("face_motion.npy"));
        assert_eq!(shape, [96, n, 3]);
        let d = max_abs_diff(&face, &face_ref);
        println!("{path:?}: face motion max |chunked - one pass| = {d:e}");
        assert!(
            d < 1e-4,
            "{path:?}: chunked face motion differs from one pass by {d}"
        );
        // The model moves the face (otherwise the comparison would prove nothing).
        assert!(max_abs_diff(&face, &vec![0.0; face.len()]) > 0.0);
        let spread = max_abs_diff(frame(&face, n, 0), frame(&face, n, 50));
        assert!(spread > 1e-4, "frames differ over time: {spread}");
        let (pshape, pose) = read_npy(&out.join("pose.npy"));
        assert_eq!(pshape, [96, 3]);
        let d = max_abs_diff(&pose, &pose_ref);
        assert!(d < 1e-4, "chunked PsM differs from one pass by {d}");
        assert!(pose.iter().any(|v| v.abs() > 1e-3), "the pose moves");
        assert!(
            report.pose.rigid,
            "the default face's rig rotates it rigidly"
        );
        let (_, vertices) = read_npy(&out.join("vertices.npy"));
        let expected = posed(&face_ref, &pose_ref, n, report.pose.pivot.unwrap());
        let d = max_abs_diff(&vertices, &expected);
        assert!(d < 1e-4, "posed vertices differ by {d}");
    }
}

#[test]
fn a_window_lead_hears_later_speech_on_every_path() {
    // The same weights with the window centred 3 frames ahead: frame i reads what the
    // centred model reads at frame i + 3, in the one-pass reference and both chunked paths.
    let fx = fixture(7);
    let lead_model = fx.dir.path().join("lead.safetensors");
    make_checkpoint(
        &lead_model,
        &fx.template,
        &hava_testkit::tiny_config("[features]\nwindow_lead = 3"),
        7,
        true,
    );
    let speech = speech_file(fx.dir.path(), "clip.wav", 1.6, 1);
    let (centred, _) = one_pass(&fx.model, &fx.template, &speech);
    let (lead_ref, _) = one_pass(&lead_model, &fx.template, &speech);
    let n = fx.template.num_vertices();
    let frames = centred.len() / (n * 3);
    // Interior frames, whose windows touch no padding either way (back 5, ahead 11).
    for i in 5..frames - 14 {
        let d = max_abs_diff(frame(&lead_ref, n, i), frame(&centred, n, i + 3));
        assert!(
            d < 1e-5,
            "frame {i}: lead 3 differs from centred frame {} by {d}",
            i + 3
        );
    }
    assert!(
        max_abs_diff(&lead_ref, &centred) > 1e-4,
        "the lead changes the motion"
    );
    for path in [Stage1Path::Reference, Stage1Path::Engine] {
        let out = fx.dir.path().join(format!("lead-{path:?}"));
        let mut o = quick_options(&speech, &lead_model, &out);
        o.chunk_frames = 7;
        o.feature_segment_s = 0.25;
        o.stage1 = path;
        run(&o, &()).unwrap();
        let (_, face) = read_npy(&out.join("face_motion.npy"));
        let d = max_abs_diff(&face, &lead_ref);
        assert!(
            d < 1e-4,
            "{path:?}: chunked face motion with a lead differs by {d}"
        );
    }
}

#[test]
fn pose_none_keeps_the_face_motion_of_auto_and_a_still_head() {
    let fx = fixture(11);
    let speech = speech_file(fx.dir.path(), "s.wav", 1.0, 2);
    let auto_out = fx.dir.path().join("auto");
    let none_out = fx.dir.path().join("none");
    let auto = run(&quick_options(&speech, &fx.model, &auto_out), &()).unwrap();
    let mut o = quick_options(&speech, &fx.model, &none_out);
    o.pose = PoseSource::None;
    let none = run(&o, &()).unwrap();
    let (_, face_auto) = read_npy(&auto_out.join("face_motion.npy"));
    let (_, face_none) = read_npy(&none_out.join("face_motion.npy"));
    assert_eq!(
        face_auto, face_none,
        "face motion does not depend on the pose"
    );
    let (_, v_none) = read_npy(&none_out.join("vertices.npy"));
    assert_eq!(
        v_none, face_none,
        "no pose: the vertices are the face motion"
    );
    let (_, v_auto) = read_npy(&auto_out.join("vertices.npy"));
    assert!(
        max_abs_diff(&v_auto, &face_auto) > 1e-4,
        "auto moves the head"
    );
    assert!(!none_out.join("pose.npy").exists());
    assert!(auto.pose.stats.is_some() && none.pose.stats.is_none());
}

/// A smooth test motion (radians) at time `t` seconds.
fn yaw(t: f64) -> f64 {
    0.2 * (2.0 * std::f64::consts::PI * 0.8 * t).sin() + 0.05 * t
}

#[test]
fn pose_files_override_in_any_rate_and_convention() {
    let fx = fixture(3);
    let seconds = 1.5;
    let speech = speech_file(fx.dir.path(), "p.wav", seconds, 3);
    let n = fx.template.num_vertices();
    // CSV of rotation vectors about y at 30 fps with a header and a frame column.
    let csv = fx.dir.path().join("pose.csv");
    let mut text = String::from("# head pose\nframe,rx,ry,rz\n");
    for i in 0..(seconds * 30.0) as usize {
        text += &format!("{i},0,{},0\n", yaw(i as f64 / 30.0));
    }
    std::fs::write(&csv, text).unwrap();
    // NPY of Euler xyz degrees at 100 fps: a rotation about y only is (0, angle, 0).
    let npy = fx.dir.path().join("pose.npy");
    let rows: Vec<f64> = (0..(seconds * 100.0) as usize)
        .flat_map(|i| [0.0, yaw(i as f64 / 100.0).to_degrees(), 0.0])
        .collect();
    hava_io::npy::write_f64(&npy, &[rows.len() / 3, 3], &rows).unwrap();
    for (file, options) in [
        (
            &csv,
            PoseFileOptions {
                fps: Some(30.0),
                euler: None,
            },
        ),
        (
            &csv,
            PoseFileOptions {
                fps: None,
                euler: None,
            },
        ),
        (
            &npy,
            PoseFileOptions {
                fps: Some(100.0),
                euler: Some("xyz".into()),
            },
        ),
    ] {
        let out = fx.dir.path().join("out");
        let mut o = quick_options(&speech, &fx.model, &out);
        o.pose = PoseSource::File(file.clone());
        o.pose_file = options.clone();
        let report = run(&o, &()).unwrap();
        let (shape, pose) = read_npy(&out.join("pose.npy"));
        assert_eq!(shape, [90, 3]);
        let last_file_time = if file == &csv {
            44.0 / 30.0
        } else {
            149.0 / 100.0
        };
        for j in 0..90 {
            let t = (j as f64 / 60.0).min(last_file_time);
            let got = [pose[3 * j], pose[3 * j + 1], pose[3 * j + 2]];
            assert!(
                got[0].abs() < 1e-5 && got[2].abs() < 1e-5,
                "{file:?} {options:?} frame {j}: {got:?}"
            );
            assert!(
                (f64::from(got[1]) - yaw(t)).abs() < 2e-3,
                "{file:?} {options:?} frame {j}: {} vs {}",
                got[1],
                yaw(t)
            );
        }
        // The vertices are the face motion rotated about the pivot by the file's pose.
        let (_, face) = read_npy(&out.join("face_motion.npy"));
        let (_, vertices) = read_npy(&out.join("vertices.npy"));
        let pivot = report.pose.pivot.unwrap();
        let j = 60;
        let r = Rotation::from_rotvec([0.0, f64::from(pose[3 * j + 1]), 0.0]);
        for v in 0..n {
            let p = &face[(j * n + v) * 3..(j * n + v) * 3 + 3];
            let d = [0, 1, 2].map(|a| f64::from(p[a]) - f64::from(pivot[a]));
            let q = r.apply(d);
            for a in 0..3 {
                let expected = q[a] + f64::from(pivot[a]);
                assert!((f64::from(vertices[(j * n + v) * 3 + a]) - expected).abs() < 1e-5);
            }
        }
    }
}

#[test]
fn scale_and_smoothing_apply_to_a_file_pose() {
    let fx = fixture(5);
    let speech = speech_file(fx.dir.path(), "q.wav", 1.0, 4);
    // A step about x at 60 fps: 0 for 30 frames, then 0.2 rad.
    let csv = fx.dir.path().join("step.csv");
    let step: Vec<f64> = (0..60).map(|i| if i < 30 { 0.0 } else { 0.2 }).collect();
    std::fs::write(
        &csv,
        step.iter()
            .map(|v| format!("{v} 0 0\n"))
            .collect::<String>(),
    )
    .unwrap();
    let pose_with = |scale: f64, smooth: Option<f64>| {
        let out = fx.dir.path().join(format!("o{scale}{smooth:?}"));
        let mut o = quick_options(&speech, &fx.model, &out);
        o.pose = PoseSource::File(csv.clone());
        o.pose_file.fps = Some(60.0);
        o.pose_scale = scale;
        o.pose_smooth = smooth;
        run(&o, &()).unwrap();
        read_npy(&out.join("pose.npy")).1
    };
    let plain = pose_with(1.0, None);
    for (i, &v) in step.iter().enumerate() {
        assert!((f64::from(plain[3 * i]) - v).abs() < 1e-6);
    }
    let half = pose_with(0.5, None);
    for i in 0..60 {
        assert!((half[3 * i] - 0.5 * plain[3 * i]).abs() < 1e-6, "frame {i}");
    }
    // Gaussian of sigma 2 frames; away from the ends the reflect boundary plays no part.
    let sigma = 2.0f64;
    let smooth = pose_with(1.0, Some(sigma));
    for i in 16..44 {
        let (mut sum, mut weight) = (0.0, 0.0);
        for k in -14i64..=14 {
            let w = (-(k * k) as f64 / (2.0 * sigma * sigma)).exp();
            sum += w * step[(i as i64 + k) as usize];
            weight += w;
        }
        let expected = sum / weight;
        assert!(
            (f64::from(smooth[3 * i]) - expected).abs() < 1e-5,
            "frame {i}: {} vs {expected}",
            smooth[3 * i]
        );
    }
    assert!(
        (smooth[3 * 29] - smooth[3 * 30]).abs() < 0.1,
        "the step is softened"
    );
}

fn ffmpeg_installed() -> bool {
    Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn every_format_is_written_and_reads_back() {
    let fx = fixture(13);
    let speech = speech_file(fx.dir.path(), "talk.wav", 0.5, 5);
    let out = fx.dir.path().join("all");
    let mut o = quick_options(&speech, &fx.model, &out);
    o.formats = Format::ALL.into_iter().collect();
    o.video.size = 128;
    o.video.supersample = 1;
    o.fps = 30.0;
    let progress = hava_progress::Recorder::new();
    let report = run(&o, &progress).unwrap();
    println!("{report}");
    let phases = progress.phases();
    assert!(
        phases.iter().any(|p| p == "animating") && phases.iter().any(|p| p == "writing glb"),
        "{phases:?}"
    );
    assert_eq!(
        progress
            .steps()
            .last()
            .map(|(done, total, _)| (*done, *total)),
        Some((15, 15)),
        "the last step is the last frame"
    );
    let n = fx.template.num_vertices();
    assert_eq!(report.frames, 15);
    let (shape, vertices) = read_npy(&out.join("vertices.npy"));
    assert_eq!(shape, [15, n, 3]);
    for (dir, ext) in [("obj", "obj"), ("ply", "ply")] {
        let files: Vec<_> = std::fs::read_dir(out.join(dir)).unwrap().collect();
        assert_eq!(files.len(), 15, "{dir}");
        for i in [0, 14] {
            let mesh = Mesh::load(out.join(dir).join(format!("{i:05}.{ext}"))).unwrap();
            assert_eq!(mesh.faces, fx.template.faces);
            let d = max_abs_diff(mesh.vertices.as_flattened(), frame(&vertices, n, i));
            assert!(d < 1e-6, "{dir} frame {i} differs from vertices.npy by {d}");
        }
    }
    // ARKit weights: one row per frame, in [0, 1], with the head pose's angles.
    let arkit = hava_arkit::ArkitTrack::read_json(&out.join("arkit.json")).unwrap();
    assert_eq!((arkit.weights.len(), arkit.fps), (15, 30.0));
    assert!(
        arkit
            .weights
            .iter()
            .flatten()
            .all(|w| (0.0..=1.0).contains(w))
    );
    assert_eq!(arkit.head_rotation.as_ref().map(Vec::len), Some(15));
    let csv = std::fs::read_to_string(out.join("arkit.csv")).unwrap();
    assert_eq!(csv.lines().count(), 16);
    // With the template named, the outputs show it, not the ICT head.
    assert!(report.head.is_none() && !out.join("landmarks.npy").exists());
    let glb = out.join("talk.glb");
    let bytes = std::fs::read(&glb).unwrap();
    assert_eq!(&bytes[..4], b"glTF");
    hava_testkit::validate_gltf(&glb);
    let mp4 = out.join("talk.mp4");
    if ffmpeg_installed() {
        assert!(std::fs::metadata(&mp4).unwrap().len() > 0);
        let probe = Command::new("ffprobe")
            .args([
                "-v",
                "error",
                "-show_entries",
                "stream=codec_type",
                "-of",
                "csv=p=0",
            ])
            .arg(&mp4)
            .output();
        if let Ok(probe) = probe {
            let text = String::from_utf8_lossy(&probe.stdout);
            assert!(text.contains("video") && text.contains("audio"), "{text}");
        }
    } else {
        hava_testkit::skip("mp4 check, ffmpeg not installed (PNG frames checked below)");
    }
    // Without ffmpeg (here: forced) the preview is PNG frames, and the report says so.
    let png_out = fx.dir.path().join("png");
    let mut o = quick_options(&speech, &fx.model, &png_out);
    o.formats = Format::parse_list("mp4").unwrap();
    o.video.size = 64;
    o.video.force_png_frames = true;
    let report = run(&o, &()).unwrap();
    let dir = png_out.join("talk_frames");
    let pngs = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "png")
        })
        .count();
    // At 60 fps output the preview shows every second frame (30 fps).
    assert_eq!(o.fps, 60.0);
    assert_eq!(pngs, report.frames.div_ceil(2));
    assert!(report.to_string().contains("PNG"), "{report}");
    let leftovers: Vec<_> = std::fs::read_dir(&png_out)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers.len(), 1, "only the frames folder: {leftovers:?}");
}

#[test]
fn the_preview_shows_every_kth_frame_at_the_rate_asked() {
    let fx = fixture(23);
    let speech = speech_file(fx.dir.path(), "k.wav", 0.4, 5);
    let count_pngs = |dir: &Path| {
        std::fs::read_dir(dir)
            .unwrap()
            .filter(|e| {
                let path = e.as_ref().unwrap().path();
                path.extension().is_some_and(|x| x == "png")
            })
            .count()
    };
    let mut frames_by_rate = Vec::new();
    for (name, preview_fps) in [
        ("all", Some(60.0)),
        ("third", Some(20.0)),
        ("default", None),
    ] {
        let out = fx.dir.path().join(name);
        let mut o = quick_options(&speech, &fx.model, &out);
        o.formats = Format::parse_list("mp4").unwrap();
        o.video.size = 32;
        o.video.force_png_frames = true;
        o.video.fps = preview_fps;
        let report = run(&o, &()).unwrap();
        frames_by_rate.push((report.frames, count_pngs(&out.join("k_frames"))));
    }
    let frames = frames_by_rate[0].0;
    assert!(frames >= 20, "{frames} frames");
    assert_eq!(frames_by_rate[0].1, frames);
    assert_eq!(frames_by_rate[1].1, frames.div_ceil(3));
    assert_eq!(frames_by_rate[2].1, frames.div_ceil(2));
    // A rate the output's does not divide into is refused, naming the option.
    for bad in [45.0, 0.0, -30.0, 120.0, f64::NAN] {
        let mut o = quick_options(&speech, &fx.model, &fx.dir.path().join("bad"));
        o.video.fps = Some(bad);
        let e = run(&o, &()).unwrap_err().to_string();
        assert!(e.contains("--preview-fps"), "{bad}: {e}");
    }
    // At 25 fps output the default preview keeps every frame.
    let mut o = hava_animate::VideoOptions::default();
    assert_eq!(o.frame_step(25.0).unwrap(), 1);
    assert_eq!(o.frame_step(60.0).unwrap(), 2);
    assert_eq!(o.frame_step(120.0).unwrap(), 4);
    o.fps = Some(60.0);
    assert_eq!(o.frame_step(60.0).unwrap(), 1);
}

#[test]
fn wrong_topology_is_refused_naming_both_files() {
    let fx = fixture(17);
    let speech = speech_file(fx.dir.path(), "w.wav", 0.5, 6);
    // Same vertex count, other connectivity: drop one triangle.
    let mut other = fx.template.clone();
    other.faces.pop();
    other.uvs = None;
    other.normals = None;
    let other_path = fx.dir.path().join("other_face.obj");
    other.save(&other_path).unwrap();
    let mut o = quick_options(&speech, &fx.model, &fx.dir.path().join("o"));
    o.template = Some(other_path.clone());
    let e = run(&o, &()).unwrap_err();
    let text = e.to_string();
    assert!(matches!(e, AnimateError::WrongTopology { .. }), "{text}");
    assert!(
        text.contains("wrong topology")
            && text.contains("other_face.obj")
            && text.contains("tiny.safetensors"),
        "{text}"
    );
    // Another vertex count (FLAME when the shared assets are there).
    let flame = flame_sample();
    if flame.exists() {
        o.template = Some(flame);
        let text = run(&o, &()).unwrap_err().to_string();
        assert!(
            text.contains("wrong topology") && text.contains("5023") && text.contains("468"),
            "{text}"
        );
    } else {
        hava_testkit::skip_optional(&format!(
            "FLAME vertex-count mismatch: {} not found",
            flame.display()
        ));
    }
}

/// Files and folders left in `dir`.
fn entries(dir: &Path) -> Vec<String> {
    match std::fs::read_dir(dir) {
        Ok(rd) => rd
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect(),
        Err(_) => Vec::new(),
    }
}

#[test]
fn bad_inputs_give_one_line_errors_naming_the_file_and_leave_nothing() {
    let fx = fixture(19);
    let dir = fx.dir.path();
    let speech = speech_file(dir, "ok.wav", 0.5, 7);
    let out = dir.join("out");
    let check = |o: &AnimateOptions, needle: &str| {
        let text = run(o, &()).unwrap_err().to_string();
        assert!(
            text.contains(needle) && !text.contains('\n'),
            "{needle}: {text}"
        );
        assert!(
            entries(&o.out).is_empty(),
            "nothing written for {needle}: {:?}",
            entries(&o.out)
        );
    };
    // Speech: missing, empty, corrupt.
    check(
        &quick_options(&dir.join("missing.wav"), &fx.model, &out),
        "missing.wav",
    );
    std::fs::write(dir.join("empty.wav"), b"").unwrap();
    check(
        &quick_options(&dir.join("empty.wav"), &fx.model, &out),
        "empty.wav",
    );
    std::fs::write(
        dir.join("noise.wav"),
        (0..4000u32)
            .map(|i| (i * 7919 % 251) as u8)
            .collect::<Vec<_>>(),
    )
    .unwrap();
    check(
        &quick_options(&dir.join("noise.wav"), &fx.model, &out),
        "noise.wav",
    );
    // Checkpoint: missing, truncated.
    check(
        &quick_options(&speech, &dir.join("nope.safetensors"), &out),
        "nope.safetensors",
    );
    let bytes = std::fs::read(&fx.model).unwrap();
    std::fs::write(dir.join("cut.safetensors"), &bytes[..bytes.len() / 2]).unwrap();
    check(
        &quick_options(&speech, &dir.join("cut.safetensors"), &out),
        "cut.safetensors",
    );
    // Pose file: missing and malformed.
    let mut o = quick_options(&speech, &fx.model, &out);
    o.pose = PoseSource::File(dir.join("pose-missing.csv"));
    check(&o, "pose-missing.csv");
    std::fs::write(dir.join("bad.csv"), "1,2,3\n1,x,3\n").unwrap();
    o.pose = PoseSource::File(dir.join("bad.csv"));
    check(&o, "bad.csv");
    std::fs::write(dir.join("bad-pose.npy"), b"not an array").unwrap();
    o.pose = PoseSource::File(dir.join("bad-pose.npy"));
    check(&o, "bad-pose.npy: pose file: invalid npy file");
    let text = run(&o, &()).unwrap_err().to_string();
    assert_eq!(
        text.matches("bad-pose.npy").count(),
        1,
        "named once: {text}"
    );
    // A checkpoint without PsM weights cannot give pose `auto`.
    let no_psm = dir.join("stage1-only.safetensors");
    make_checkpoint(&no_psm, &fx.template, &tiny_config(), 1, false);
    check(
        &quick_options(&speech, &no_psm, &out),
        "stage1-only.safetensors",
    );
    // A failure after frames were streamed (ffmpeg that exits at once) leaves nothing.
    let mut o = quick_options(&speech, &fx.model, &out);
    o.formats = Format::parse_list("npy,mp4").unwrap();
    o.video.size = 32;
    // Answers `-version` like ffmpeg, then fails on the first frames.
    let fake = dir.join("fake-ffmpeg");
    std::fs::write(
        &fake,
        "#!/bin/sh\n[ \"$1\" = -version ] && exit 0\nexit 1\n",
    )
    .unwrap();
    std::fs::set_permissions(&fake, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    o.video.ffmpeg = fake;
    // The preview's drawing thread meets the broken pipe; its error is the run's.
    let text = run(&o, &()).unwrap_err().to_string();
    assert!(text.contains("ffmpeg failed"), "{text}");
    assert!(entries(&out).is_empty(), "{:?}", entries(&out));
}

#[test]
fn missing_default_model_says_how_to_get_one() {
    let mut o = AnimateOptions::new("whatever.wav");
    o.template = Some(default_face());
    let default_model = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets")
        .join(hava_animate::template::DEFAULT_MODEL);
    if default_model.exists() {
        hava_testkit::skip_optional("the default checkpoint exists, its absence cannot be tested");
        return;
    }
    let text = run(&o, &()).unwrap_err().to_string();
    assert!(
        text.contains("--model")
            && text.contains("hava train")
            && text.contains("default.safetensors"),
        "{text}"
    );
    // The default template is found in the source tree.
    assert!(
        hava_animate::template::default_template_path()
            .unwrap()
            .ends_with("canonical_face.obj")
    );
}

#[test]
fn head_rigs_come_from_the_template_rig_or_the_default_pivot() {
    use hava_animate::PoseWeights;
    use hava_animate::template::{find_rig, head_rig};
    // Default face: rig.toml beside it puts neck_pivot at (0, 0.006731, -0.024359) moved
    // by (0, -50, -20) mm, and the face is a mask without a neck, so it turns rigidly.
    let face = Mesh::load(default_face()).unwrap();
    let rig = find_rig(&default_face(), face.num_vertices(), None)
        .unwrap()
        .expect("rig.toml beside the face");
    let head = head_rig(&face, Some(&rig), &PoseWeights::Auto).unwrap();
    let expected = [0.0f32, 0.006731 - 0.050, -0.024359 - 0.020];
    for a in 0..3 {
        assert!(
            (head.pivot[a] - expected[a]).abs() < 1e-5,
            "{:?} vs {expected:?}",
            head.pivot
        );
    }
    assert!(head.weights.is_none(), "{}", head.description);
    // No rig: hava-pose's default pivot and the height falloff.
    let bare = head_rig(&face, None, &PoseWeights::Auto).unwrap();
    assert_eq!(
        bare.pivot,
        hava_pose::default_pivot(&face.vertices).unwrap()
    );
    let w = bare.weights.unwrap();
    assert!(w.contains(&1.0) && w.iter().fold(1.0f32, |a, &b| a.min(b)) < 0.25);
    // FLAME with hava-synth's rig: the neck region gets reduced weights.
    let flame = flame_sample();
    let flame_rig = Path::new(env!("CARGO_MANIFEST_DIR")).join("../synth/rigs/flame.toml");
    if !flame.exists() || !flame_rig.exists() {
        hava_testkit::skip_optional(&format!(
            "FLAME head rig: {} or {} not found",
            flame.display(),
            flame_rig.display()
        ));
        return;
    }
    let mesh = Mesh::load(&flame).unwrap();
    let rig = find_rig(&flame, mesh.num_vertices(), Some(&flame_rig))
        .unwrap()
        .unwrap();
    let head = head_rig(&mesh, Some(&rig), &PoseWeights::Auto).unwrap();
    let w = head.weights.expect("FLAME has a neck: weights fall off");
    let lowest = (0..w.len())
        .min_by(|&a, &b| mesh.vertices[a][1].total_cmp(&mesh.vertices[b][1]))
        .unwrap();
    assert!(
        (w[lowest] - 0.2).abs() < 1e-6,
        "lowest vertex weight {}",
        w[lowest]
    );
    let top = (0..w.len())
        .max_by(|&a, &b| mesh.vertices[a][1].total_cmp(&mesh.vertices[b][1]))
        .unwrap();
    assert_eq!(w[top], 1.0);
    assert!(head.pivot[1] < mesh.vertices[top][1] && head.pivot[1] > mesh.vertices[lowest][1]);
}

/// ARKit weights and the ICT head need the default face's topology: `all` skips ARKit for
/// another mesh (with a warning), naming `arkit` or `--head ict` fails before any work.
#[test]
fn arkit_needs_the_default_faces_topology() {
    let dir = tempfile::tempdir().unwrap();
    let mut grid = Mesh::default();
    for y in 0..8 {
        for x in 0..8 {
            grid.vertices.push([x as f32 * 0.01, y as f32 * 0.01, 0.0]);
        }
    }
    for y in 0..7u32 {
        for x in 0..7u32 {
            let i = y * 8 + x;
            grid.faces.push([i, i + 1, i + 8]);
            grid.faces.push([i + 1, i + 9, i + 8]);
        }
    }
    let template = dir.path().join("grid.obj");
    grid.save(&template).unwrap();
    let model = dir.path().join("grid.safetensors");
    make_checkpoint(&model, &grid, &tiny_config(), 3, true);
    let speech = speech_file(dir.path(), "g.wav", 0.4, 2);
    let out = dir.path().join("out");
    let mut o = quick_options(&speech, &model, &out);
    o.template = Some(template);
    o.formats = Format::parse_list("npy,arkit").unwrap();
    let err = run(&o, &()).unwrap_err().to_string();
    assert!(err.contains("468 vertices") && err.contains("64"), "{err}");
    assert!(!out.join("vertices.npy").exists());
    o.formats = Format::parse_list("npy").unwrap();
    o.head = HeadChoice::Ict;
    let err = run(&o, &()).unwrap_err().to_string();
    assert!(err.contains("ICT head") && err.contains("64"), "{err}");
    o.head = HeadChoice::Auto;
    o.formats = Format::ALL.into_iter().collect();
    o.skip_unavailable = true;
    o.video.size = 64;
    o.video.supersample = 1;
    let report = run(&o, &()).unwrap();
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("arkit") && w.contains("skipped")),
        "{:?}",
        report.warnings
    );
    assert!(out.join("vertices.npy").exists() && !out.join("arkit.json").exists());
}

fn ict_head() -> hava_mesh::BlendshapeHead {
    let path = hava_animate::template::default_head_path().unwrap();
    hava_mesh::BlendshapeHead::load(&path).unwrap()
}

/// Without a template the outputs show the ICT head: every mesh output is the full head
/// (NPY, OBJ, PLY, the GLB's 52 ARKit-named targets, the preview), each frame the head
/// driven by that frame's weights in arkit.json, and the network's own 468-vertex motion
/// kept in landmarks.npy. `--head canonical` brings the mask back.
#[test]
fn the_ict_head_is_the_default_character() {
    let fx = fixture(17);
    let speech = speech_file(fx.dir.path(), "talk.wav", 0.5, 9);
    let out = fx.dir.path().join("ict");
    let mut o = quick_options(&speech, &fx.model, &out);
    o.template = None;
    o.formats = Format::ALL.into_iter().collect();
    o.video.size = 128;
    o.video.supersample = 1;
    o.fps = 30.0;
    let report = run(&o, &()).unwrap();
    println!("{report}");
    let head = ict_head();
    let drawn = head.drawn_mesh();
    let n = head.vertex_count();
    assert_eq!(report.vertices, n);
    assert!(report.head.as_deref().is_some_and(|h| h.contains("ARKit")));
    let (shape, vertices) = read_npy(&out.join("vertices.npy"));
    assert_eq!(shape, [15, n, 3]);
    let (shape, unposed) = read_npy(&out.join("face_motion.npy"));
    assert_eq!(shape, [15, n, 3]);
    let (shape, _) = read_npy(&out.join("landmarks.npy"));
    assert_eq!(shape, [15, fx.template.num_vertices(), 3]);
    // Each frame is the neutral head wearing that frame's ARKit weights.
    let arkit = hava_arkit::ArkitTrack::read_json(&out.join("arkit.json")).unwrap();
    assert_eq!(arkit.weights.len(), 15);
    for t in [0, 7, 14] {
        let mut expected = head.mesh.vertices.clone();
        head.add_expression(
            &mut expected,
            &hava_arkit::head_weights(&head, &arkit.weights[t]),
        )
        .unwrap();
        let d = max_abs_diff(expected.as_flattened(), frame(&unposed, n, t));
        assert!(
            d < 2e-5,
            "frame {t}: the head differs from its weights by {d} m"
        );
    }
    assert!(
        max_abs_diff(frame(&unposed, n, 0), frame(&unposed, n, 14)) > 1e-4,
        "the head moves"
    );
    for (dir, ext) in [("obj", "obj"), ("ply", "ply")] {
        let mesh = Mesh::load(out.join(dir).join(format!("00014.{ext}"))).unwrap();
        assert_eq!(mesh.faces, drawn.faces, "{dir}: the head's drawn triangles");
        let d = max_abs_diff(mesh.vertices.as_flattened(), frame(&vertices, n, 14));
        assert!(d < 1e-6, "{dir} differs from vertices.npy by {d}");
    }
    let glb = out.join("talk.glb");
    let bytes = std::fs::read(&glb).unwrap();
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let gltf: serde_json::Value = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
    let names = gltf["meshes"][0]["extras"]["targetNames"]
        .as_array()
        .unwrap()
        .clone();
    assert_eq!(names.len(), 52);
    assert_eq!(names[17], "jawOpen");
    hava_testkit::validate_gltf(&glb);
    if ffmpeg_installed() {
        assert!(std::fs::metadata(out.join("talk.mp4")).unwrap().len() > 0);
    }

    let canonical = fx.dir.path().join("canonical");
    let mut o = quick_options(&speech, &fx.model, &canonical);
    o.template = None;
    o.head = HeadChoice::Canonical;
    let report = run(&o, &()).unwrap();
    assert_eq!(report.vertices, fx.template.num_vertices());
    let (shape, _) = read_npy(&canonical.join("vertices.npy"));
    assert_eq!(shape, [30, fx.template.num_vertices(), 3]);
}
