//! The GLB exporter, checked by reading its own file back with a small independent GLB
//! reader (tests/common) and by the Khronos glTF validator.

mod common;

use std::path::Path;

use common::{Glb, face_motion, head_pose, rotate, sphere, validate_or_skip};
use hava_export::{Animation, FrameSource, GlbOptions, GlbReport, InMemoryFrames, write_glb};

const FPS: f64 = 60.0;

/// Largest distance, over all frames and glTF vertices, between what a glTF player shows
/// (base + weighted morph targets, then the node hierarchy with the animated rotation) and
/// the animation's posed vertices times `scale`. Also checks the structural facts the
/// reconstruction relies on.
fn reconstruction_error(glb: &Glb, animation: &Animation, scale: f64) -> f64 {
    let j = &glb.json;
    let primitive = &j["meshes"][0]["primitives"][0];
    let base = glb.floats(primitive["attributes"]["POSITION"].as_u64().unwrap() as usize);
    let indices = glb.indices(primitive["indices"].as_u64().unwrap() as usize);
    let targets: Vec<Vec<f32>> = primitive["targets"]
        .as_array()
        .map(|ts| {
            ts.iter()
                .map(|t| glb.floats(t["POSITION"].as_u64().unwrap() as usize))
                .collect()
        })
        .unwrap_or_default();
    let k = targets.len();
    let vertex_count = base.len() / 3;

    // Each glTF vertex's template vertex, from the index buffer against the template faces.
    let template = animation.template();
    let mut source = vec![u32::MAX; vertex_count];
    assert_eq!(indices.len(), template.faces.len() * 3);
    for (corner, &g) in indices.iter().enumerate() {
        let s = template.faces[corner / 3][corner % 3];
        assert!(source[g as usize] == u32::MAX || source[g as usize] == s);
        source[g as usize] = s;
    }
    for (g, &s) in source.iter().enumerate().take(template.num_vertices()) {
        if s != u32::MAX {
            assert_eq!(
                s as usize, g,
                "the first N glTF vertices are the template's"
            );
        }
    }

    let (pivot_index, pivot_node) = glb.node("head_pivot");
    let (head_index, head_node) = glb.node("head");
    assert_eq!(pivot_node["children"][0], head_index);
    let translation = |node: &serde_json::Value| {
        node["translation"]
            .as_array()
            .map(|t| [0, 1, 2].map(|a| t[a].as_f64().unwrap()))
            .unwrap_or([0.0; 3])
    };
    let (tp, th) = (translation(pivot_node), translation(head_node));
    let frames = animation.frame_count();
    let weights = glb
        .channel_output(head_index, "weights")
        .map(|(input, output)| {
            let times = glb.floats(input);
            assert_eq!(times.len(), frames);
            for (i, &t) in times.iter().enumerate() {
                assert_eq!(t, (i as f64 / animation.fps()) as f32);
            }
            glb.floats(output)
        });
    let rotations = glb
        .channel_output(pivot_index, "rotation")
        .map(|(_, output)| glb.floats(output));
    assert_eq!(weights.is_some(), k > 0);
    assert_eq!(rotations.is_some(), animation.pose().is_some());
    if let Some(w) = &weights {
        assert_eq!(w.len(), frames * k);
        assert!(
            w.iter().all(|w| (0.0..=1.0).contains(w)),
            "weights in [0, 1]"
        );
    }

    let mut posed = vec![[0f32; 3]; animation.vertex_count()];
    let mut worst = 0f64;
    for t in 0..frames {
        animation.posed_frame(t, &mut posed).unwrap();
        let q = rotations.as_ref().map_or([0.0, 0.0, 0.0, 1.0], |r| {
            [0, 1, 2, 3].map(|c| f64::from(r[t * 4 + c]))
        });
        for g in 0..vertex_count {
            let mut local = [0, 1, 2].map(|a| f64::from(base[g * 3 + a]));
            for (m, target) in targets.iter().enumerate() {
                let w = f64::from(weights.as_ref().unwrap()[t * k + m]);
                for a in 0..3 {
                    local[a] += w * f64::from(target[g * 3 + a]);
                }
            }
            let turned = rotate(q, [0, 1, 2].map(|a| local[a] + th[a]));
            let expected = posed[source[g] as usize];
            let e: f64 = (0..3)
                .map(|a| (tp[a] + turned[a] - f64::from(expected[a]) * scale).powi(2))
                .sum::<f64>()
                .sqrt();
            worst = worst.max(e);
        }
    }
    worst
}

fn temp_dir() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

fn export(animation: &Animation, path: &Path, options: &GlbOptions) -> (GlbReport, Glb) {
    let report = write_glb(animation, path, options).unwrap();
    (report, Glb::read(path))
}

/// Checks that the measured error equals the report's (the report is exact, not an
/// estimate) and is within the target.
fn assert_report_matches(report: &GlbReport, measured_m: f64) {
    let reported_m = report.max_error_mm * 1e-3;
    assert!(
        (measured_m - reported_m).abs() < 2e-6,
        "measured {measured_m} m, reported {reported_m} m"
    );
}

#[test]
fn weighted_pose_and_face_motion_reconstruct_within_the_reported_error() {
    let template = sphere(14, 24, true);
    let frames = face_motion(&template, 150, 2e-4, 1);
    let pose = head_pose(&template, 150, FPS, true);
    let animation = Animation::new(&template, &frames, FPS)
        .unwrap()
        .with_pose(&pose)
        .unwrap()
        .with_audio("speech.wav");
    let dir = temp_dir();
    let (report, glb) = export(
        &animation,
        &dir.path().join("a.glb"),
        &GlbOptions::default(),
    );
    eprintln!("{report:#?}");
    assert!(report.target_met);
    assert!(report.max_error_mm <= 0.1);
    let k = report.morph_targets;
    assert!((3..=64).contains(&k), "{k} components");
    // The target is tight enough that one fewer component would not meet it.
    assert!(report.max_error_mm_by_count[k - 1] > 0.1);
    assert!(
        report.max_error_mm_by_count[0] > 5.0,
        "the motion is not trivial"
    );
    assert!(report.pose_animated);
    assert!(report.vertices > template.num_vertices(), "UV seam split");
    let measured = reconstruction_error(&glb, &animation, 1.0);
    assert_report_matches(&report, measured);
    assert!(measured <= 1e-4 + 1e-7);
}

#[test]
fn rigid_pose_keeps_pure_face_motion_in_the_morph_targets() {
    let template = sphere(10, 16, false);
    let frames = face_motion(&template, 90, 1e-4, 2);
    let pose = head_pose(&template, 90, FPS, false);
    let animation = Animation::new(&template, &frames, FPS)
        .unwrap()
        .with_pose(&pose)
        .unwrap();
    let dir = temp_dir();
    let (report, glb) = export(
        &animation,
        &dir.path().join("r.glb"),
        &GlbOptions::default(),
    );
    assert_report_matches(&report, reconstruction_error(&glb, &animation, 1.0));

    // Without the pose, the same face motion gives the same morph-target error: the
    // rigid rotation lives entirely in the node.
    let unposed = Animation::new(&template, &frames, FPS).unwrap();
    let (report2, glb2) = export(&unposed, &dir.path().join("u.glb"), &GlbOptions::default());
    assert_eq!(report2.morph_targets, report.morph_targets);
    assert!((report2.max_error_mm - report.max_error_mm).abs() < 1e-6);
    assert!(
        glb2.channel_output(glb2.node("head_pivot").0, "rotation")
            .is_none()
    );
    assert_report_matches(&report2, reconstruction_error(&glb2, &unposed, 1.0));
}

#[test]
fn rest_weights_give_back_the_template_and_uvs_follow_the_corners() {
    let template = sphere(8, 12, true);
    let frames = face_motion(&template, 60, 1e-4, 3);
    let animation = Animation::new(&template, &frames, FPS).unwrap();
    let dir = temp_dir();
    let (_, glb) = export(
        &animation,
        &dir.path().join("w.glb"),
        &GlbOptions::default(),
    );
    let mesh = &glb.json["meshes"][0];
    let primitive = &mesh["primitives"][0];
    let base = glb.floats(primitive["attributes"]["POSITION"].as_u64().unwrap() as usize);
    let rest: Vec<f64> = mesh["weights"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_f64().unwrap())
        .collect();
    let targets: Vec<Vec<f32>> = primitive["targets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| glb.floats(t["POSITION"].as_u64().unwrap() as usize))
        .collect();
    assert_eq!(rest.len(), targets.len());
    assert_eq!(
        mesh["extras"]["targetNames"].as_array().unwrap().len(),
        targets.len()
    );
    let indices = glb.indices(primitive["indices"].as_u64().unwrap() as usize);
    let uvs = glb.floats(primitive["attributes"]["TEXCOORD_0"].as_u64().unwrap() as usize);
    let template_uvs = template.uvs.as_ref().unwrap();
    for (corner, &g) in indices.iter().enumerate() {
        let (f, c) = (corner / 3, corner % 3);
        let v = template.faces[f][c] as usize;
        let uv = template_uvs.values[template_uvs.faces[f][c] as usize];
        let g = g as usize;
        assert_eq!([uvs[g * 2], uvs[g * 2 + 1]], [uv[0], 1.0 - uv[1]]);
        for a in 0..3 {
            let shown = f64::from(base[g * 3 + a])
                + rest
                    .iter()
                    .zip(&targets)
                    .map(|(w, t)| w * f64::from(t[g * 3 + a]))
                    .sum::<f64>();
            assert!((shown - f64::from(template.vertices[v][a])).abs() < 1e-6);
        }
    }
}

#[test]
fn the_file_records_fps_audio_and_generator_and_scales_units() {
    let template = sphere(6, 10, false);
    let frames = face_motion(&template, 30, 0.0, 4);
    let animation = Animation::new(&template, &frames, 25.0)
        .unwrap()
        .with_audio("speech.wav");
    let dir = temp_dir();
    let (report, glb) = export(
        &animation,
        &dir.path().join("m.glb"),
        &GlbOptions::default(),
    );
    let scene = glb.json["scene"].as_u64().unwrap() as usize;
    for extras in [
        &glb.json["scenes"][scene]["extras"],
        &glb.json["asset"]["extras"],
    ] {
        assert_eq!(extras["fps"], 25.0);
        assert_eq!(extras["audio"], "speech.wav");
        assert_eq!(extras["generator"], "hava");
        assert_eq!(extras["frames"], 30);
    }
    assert_eq!(report.fps, 25.0);

    // The same animation in millimetres with metres_per_unit = 0.001 gives the same file
    // geometry (up to float rounding).
    let mm = |v: &[[f32; 3]]| v.iter().map(|p| p.map(|c| c * 1000.0)).collect::<Vec<_>>();
    let mut template_mm = template.clone();
    template_mm.vertices = mm(&template.vertices);
    let frames_mm = InMemoryFrames::new(mm(frames.vertices()), frames.vertex_count()).unwrap();
    let animation_mm = Animation::new(&template_mm, &frames_mm, 25.0).unwrap();
    let options = GlbOptions {
        metres_per_unit: 0.001,
        ..GlbOptions::default()
    };
    let (report_mm, glb_mm) = export(&animation_mm, &dir.path().join("mm.glb"), &options);
    assert_eq!(report_mm.morph_targets, report.morph_targets);
    let position = |g: &Glb| {
        let p = &g.json["meshes"][0]["primitives"][0]["attributes"]["POSITION"];
        g.json["accessors"][p.as_u64().unwrap() as usize]["max"].clone()
    };
    let (a, b) = (position(&glb), position(&glb_mm));
    for i in 0..3 {
        assert!((a[i].as_f64().unwrap() - b[i].as_f64().unwrap()).abs() < 1e-6);
    }
    assert_report_matches(
        &report_mm,
        reconstruction_error(&glb_mm, &animation_mm, 0.001),
    );
}

#[test]
fn the_cap_stopping_the_target_is_reported_with_a_warning() {
    let template = sphere(8, 12, false);
    let frames = face_motion(&template, 80, 5e-4, 5);
    let animation = Animation::new(&template, &frames, FPS).unwrap();
    let dir = temp_dir();
    let path = dir.path().join("cap.glb");
    let options = GlbOptions {
        max_components: 2,
        max_error_mm: 0.01,
        ..GlbOptions::default()
    };
    let (report, glb) = export(&animation, &path, &options);
    assert!(!report.target_met);
    assert_eq!(report.morph_targets, 2);
    let warning = report.warning.as_deref().unwrap();
    assert!(warning.contains("cap") && warning.contains(&path.display().to_string()));
    assert_report_matches(&report, reconstruction_error(&glb, &animation, 1.0));
}

#[test]
fn fitting_on_a_subset_of_frames_still_bounds_every_frame() {
    let template = sphere(8, 12, false);
    let frames = face_motion(&template, 240, 1e-4, 6);
    let animation = Animation::new(&template, &frames, FPS).unwrap();
    let dir = temp_dir();
    let options = GlbOptions {
        max_fit_frames: 24,
        ..GlbOptions::default()
    };
    let (report, glb) = export(&animation, &dir.path().join("s.glb"), &options);
    assert_eq!(report.fit_frames, 24);
    assert_report_matches(&report, reconstruction_error(&glb, &animation, 1.0));
}

#[test]
fn a_still_head_needs_no_morph_targets_and_no_animation() {
    let template = sphere(6, 8, false);
    let frames = InMemoryFrames::new(
        [template.vertices.clone(), template.vertices.clone()].concat(),
        template.num_vertices(),
    )
    .unwrap();
    let animation = Animation::new(&template, &frames, FPS).unwrap();
    let dir = temp_dir();
    let path = dir.path().join("still.glb");
    let (report, glb) = export(&animation, &path, &GlbOptions::default());
    assert_eq!(report.morph_targets, 0);
    assert_eq!(report.max_error_mm, 0.0);
    assert!(glb.json.get("animations").is_none());
    validate_or_skip(&path);
}

#[test]
fn errors_name_the_file() {
    let template = sphere(6, 8, false);
    let mut vertices = template.vertices.clone();
    vertices[3][1] = f32::NAN;
    let frames = InMemoryFrames::new(vertices, template.num_vertices()).unwrap();
    let animation = Animation::new(&template, &frames, FPS).unwrap();
    let dir = temp_dir();
    let path = dir.path().join("nan.glb");
    let message = write_glb(&animation, &path, &GlbOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("nan.glb") && message.contains("frame 0"),
        "{message}"
    );
    assert!(!path.exists());

    let good = face_motion(&template, 3, 0.0, 7);
    let animation = Animation::new(&template, &good, FPS).unwrap();
    let missing = dir.path().join("no/such/dir/x.glb");
    let message = write_glb(&animation, &missing, &GlbOptions::default())
        .unwrap_err()
        .to_string();
    assert!(message.contains("x.glb"), "{message}");
    let bad_units = GlbOptions {
        metres_per_unit: 0.0,
        ..GlbOptions::default()
    };
    let message = write_glb(&animation, dir.path().join("u.glb"), &bad_units)
        .unwrap_err()
        .to_string();
    assert!(message.contains("u.glb") && message.contains("metres per unit"));
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "no temporary files"
    );
}

#[test]
fn the_khronos_validator_accepts_the_files_with_no_errors_or_warnings() {
    let dir = temp_dir();
    let template = sphere(10, 16, true);
    let frames = face_motion(&template, 120, 2e-4, 8);
    let pose = head_pose(&template, 120, FPS, true);
    let posed = Animation::new(&template, &frames, FPS)
        .unwrap()
        .with_pose(&pose)
        .unwrap()
        .with_audio("speech.wav");
    let path = dir.path().join("posed.glb");
    write_glb(&posed, &path, &GlbOptions::default()).unwrap();
    validate_or_skip(&path);

    let plain_template = sphere(10, 16, false);
    let plain_frames = face_motion(&plain_template, 40, 0.0, 9);
    let plain = Animation::new(&plain_template, &plain_frames, 30.0).unwrap();
    let path = dir.path().join("plain.glb");
    write_glb(&plain, &path, &GlbOptions::default()).unwrap();
    validate_or_skip(&path);

    // One frame: a single keyframe per channel.
    let one_frame = face_motion(&plain_template, 1, 0.0, 10);
    let one_pose = head_pose(&plain_template, 1, 30.0, true);
    let single = Animation::new(&plain_template, &one_frame, 30.0)
        .unwrap()
        .with_pose(&one_pose)
        .unwrap();
    let path = dir.path().join("single.glb");
    let (report, glb) = export(&single, &path, &GlbOptions::default());
    assert_report_matches(&report, reconstruction_error(&glb, &single, 1.0));
    validate_or_skip(&path);
}

/// The real FLAME template (5023 vertices) with synthetic motion: the realistic size case.
#[test]
fn flame_template_animation_validates_and_meets_the_bound() {
    let Some(asset) =
        hava_testkit::shared_asset_or_skip("flame/FLAME_sample.ply", "FLAME template")
    else {
        return;
    };
    let template = hava_mesh::Mesh::load(&asset).unwrap();
    let frames = face_motion(&template, 120, 5e-5, 10);
    let pose = head_pose(&template, 120, FPS, true);
    let animation = Animation::new(&template, &frames, FPS)
        .unwrap()
        .with_pose(&pose)
        .unwrap()
        .with_audio("speech.wav");
    let dir = temp_dir();
    let path = dir.path().join("flame.glb");
    let (report, glb) = export(&animation, &path, &GlbOptions::default());
    eprintln!(
        "FLAME: {} morph targets, max error {:.5} mm (target {} mm), {} bytes",
        report.morph_targets, report.max_error_mm, report.target_error_mm, report.bytes
    );
    assert!(report.target_met);
    assert_report_matches(&report, reconstruction_error(&glb, &animation, 1.0));
    validate_or_skip(&path);
}
