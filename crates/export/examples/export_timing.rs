//! Times every exporter on a FLAME-sized animation (the FLAME template when the shared
//! assets are present, else a 5023-vertex grid) with synthetic face motion and head pose.
//!
//!   cargo run --release -p hava-export --example export_timing -- [FRAMES] [OUT_DIR] [glb]
//!
//! With `glb` as the third argument only the GLB is written (a 36000-frame OBJ sequence is
//! 14 GB).

use std::time::Instant;

use hava_export::{
    Animation, GlbOptions, HeadPose, InMemoryFrames, SequenceOptions, write_glb, write_npy_arrays,
    write_obj_sequence, write_ply_sequence,
};
use hava_mesh::Mesh;
use hava_pose::{HeightFalloff, PoseTrack, default_pivot};

fn template() -> Mesh {
    let asset = hava_testkit::shared_asset("flame/FLAME_sample.ply");
    if let Ok(mesh) = Mesh::load(&asset) {
        return mesh;
    }
    eprintln!(
        "FLAME template not found at {}; using a 5023-vertex grid",
        asset.display()
    );
    let (w, h) = (81usize, 62usize);
    let mut vertices: Vec<[f32; 3]> = (0..w * h)
        .map(|i| [(i % w) as f32 * 0.002, (i / w) as f32 * 0.002, 0.0])
        .collect();
    vertices.truncate(5023);
    let mut faces = Vec::new();
    for y in 0..h - 1 {
        for x in 0..w - 1 {
            let a = (y * w + x) as u32;
            let (b, c, d) = (a + 1, a + w as u32, a + w as u32 + 1);
            if (d as usize) < vertices.len() {
                faces.push([a, b, d]);
                faces.push([a, d, c]);
            }
        }
    }
    Mesh::new(vertices, faces).unwrap()
}

fn main() {
    let mut args = std::env::args().skip(1);
    let frames: usize = args.next().map_or(3600, |a| a.parse().unwrap());
    let out = std::path::PathBuf::from(
        args.next()
            .unwrap_or_else(|| "/tmp/hava-export-timing".into()),
    );
    let template = template();
    let n = template.num_vertices();
    // Smooth motion with many independent modes plus small per-vertex detail, built from
    // per-vertex mode shapes and per-frame mode coefficients.
    let modes = 24;
    let shapes: Vec<f64> = (0..n * modes)
        .map(|i| {
            let (v, m) = (i / modes, i % modes);
            0.004 / (1.0 + m as f64) * (m as f64 * 1.7 + v as f64 * 1e-3 * (m + 1) as f64).sin()
        })
        .collect();
    let detail: Vec<f64> = (0..n)
        .map(|v| 2e-5 * ((v * 7919) % 101) as f64 / 101.0)
        .collect();
    let mut vertices = Vec::with_capacity(frames * n);
    for t in 0..frames {
        let time = t as f64 / 60.0;
        let coefficients: Vec<f64> = (0..modes)
            .map(|m| (time * (0.7 + 0.37 * m as f64) + m as f64).sin())
            .collect();
        let wobble = (time * 3.3).sin();
        for (v, p) in template.vertices.iter().enumerate() {
            let mut q = p.map(f64::from);
            for m in 0..modes {
                q[m % 3] += coefficients[m] * shapes[v * modes + m];
            }
            q[1] += detail[v] * wobble;
            vertices.push(q.map(|c| c as f32));
        }
    }
    let frames_src = InMemoryFrames::new(vertices, n).unwrap();
    let pivot = default_pivot(&template.vertices).unwrap();
    let weights = HeightFalloff::for_mesh(&template.vertices, pivot)
        .unwrap()
        .weights(&template.vertices)
        .unwrap();
    let rotvecs = (0..frames)
        .map(|t| {
            let s = t as f64 / 60.0;
            [0.1 * (1.1 * s).sin(), 0.2 * (0.5 * s).sin(), 0.03 * s.cos()]
        })
        .collect();
    let pose = HeadPose {
        track: PoseTrack::new(rotvecs, 60.0).unwrap(),
        pivot,
        weights: Some(weights),
    };
    let animation = Animation::new(&template, &frames_src, 60.0)
        .unwrap()
        .with_pose(&pose)
        .unwrap()
        .with_audio("speech.wav");
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    println!("{frames} frames x {n} vertices");
    if args.next().as_deref() != Some("glb") {
        sequences_and_arrays(&animation, &out);
    }
    let t0 = Instant::now();
    let report = write_glb(&animation, out.join("anim.glb"), &GlbOptions::default()).unwrap();
    println!(
        "glb: {:.2} s, {} morph targets, max error {:.4} mm (target {} mm, met {}), fit on {} frames, {} bytes",
        t0.elapsed().as_secs_f64(),
        report.morph_targets,
        report.max_error_mm,
        report.target_error_mm,
        report.target_met,
        report.fit_frames,
        report.bytes
    );
    if let Some(w) = report.warning {
        println!("warning: {w}");
    }
}

fn sequences_and_arrays(animation: &Animation, out: &std::path::Path) {
    let t0 = Instant::now();
    write_obj_sequence(animation, &out.join("obj"), &SequenceOptions::default()).unwrap();
    println!("obj sequence: {:.2} s", t0.elapsed().as_secs_f64());
    let t0 = Instant::now();
    write_ply_sequence(animation, &out.join("ply"), &SequenceOptions::default()).unwrap();
    println!("ply sequence: {:.2} s", t0.elapsed().as_secs_f64());
    let t0 = Instant::now();
    write_npy_arrays(animation, out).unwrap();
    println!("npy arrays: {:.2} s", t0.elapsed().as_secs_f64());
    let t0 = Instant::now();
    let mut buffer = vec![[0f32; 3]; animation.vertex_count()];
    for t in 0..animation.frame_count() {
        animation.head_frame(t, &mut buffer).unwrap();
    }
    println!(
        "one pass of head-frame reads: {:.2} s",
        t0.elapsed().as_secs_f64()
    );
}
