//! Memory stays flat in the audio's length: the per-chunk buffers peak at the same size
//! for 4 s and 20 s of speech, and the process's anonymous memory grows by far less than
//! the 20 s animation's vertices would take. Alone in its own test binary so no other test
//! shares the process while RSS is read.

mod common;

use common::*;
use hava_animate::{Format, run};
use hava_mesh::Mesh;

/// A triangulated grid of FLAME's size (5023 vertices), so a 20 s animation is 72 MB.
fn grid_mesh(vertices: usize) -> Mesh {
    let width = (vertices as f64).sqrt().ceil() as usize;
    let v: Vec<[f32; 3]> = (0..vertices)
        .map(|i| {
            let (r, c) = (i / width, i % width);
            [
                c as f32 * 0.002,
                r as f32 * 0.002,
                0.001 * ((r + c) as f32 * 0.3).sin(),
            ]
        })
        .collect();
    let mut faces = Vec::new();
    for r in 0..vertices.div_ceil(width) {
        for c in 0..width - 1 {
            let (a, b, d, e) = (
                r * width + c,
                r * width + c + 1,
                (r + 1) * width + c,
                (r + 1) * width + c + 1,
            );
            if e < vertices {
                faces.push([a as u32, b as u32, e as u32]);
                faces.push([a as u32, e as u32, d as u32]);
            }
        }
    }
    Mesh::new(v, faces).unwrap()
}

/// A `/proc/self/status` entry in bytes.
fn status_bytes(key: &str) -> Option<usize> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(key))?;
    let kb: usize = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Resets the peak-RSS mark (VmHWM) to the current RSS; false where the kernel refuses.
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

#[test]
fn chunk_buffers_and_rss_do_not_grow_with_duration() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = grid_mesh(5023);
    let template = dir.path().join("grid.obj");
    mesh.save(&template).unwrap();
    let model = dir.path().join("m.safetensors");
    make_checkpoint(&model, &mesh, &tiny_config(), 23, true);
    let mut peaks = Vec::new();
    let mut growth = Vec::new();
    for seconds in [4.0, 20.0] {
        let speech = speech_file(dir.path(), &format!("s{seconds}.wav"), seconds, 9);
        let out = dir.path().join(format!("out{seconds}"));
        let mut o = quick_options(&speech, &model, &out);
        o.template = Some(template.clone());
        o.formats = Format::parse_list("npy").unwrap();
        o.chunk_frames = 32;
        o.feature_segment_s = 1.0;
        let before = reset_peak_rss().then(|| status_bytes("VmRSS:")).flatten();
        let report = run(&o, &()).unwrap();
        let after = status_bytes("VmHWM:");
        assert_eq!(report.frames, (seconds * 60.0) as usize);
        peaks.push(report.peak_chunk_bytes);
        if let (Some(a), Some(b)) = (before, after) {
            growth.push(b.saturating_sub(a));
        }
        println!("{report}");
    }
    assert_eq!(
        peaks[0], peaks[1],
        "per-chunk buffers peak the same for 4 s and 20 s"
    );
    let animation_bytes = 1200 * 5023 * 3 * 4;
    // Two 32-frame vertex buffers and the engine workspace: a few MB, not the 72 MB.
    assert!(
        peaks[1] < animation_bytes / 4,
        "chunk buffers {} B",
        peaks[1]
    );
    if growth.len() == 2 {
        // Peak RSS during the 20 s run may exceed the 4 s run's by a fraction of the 72 MB
        // its vertices take, not by all of it.
        println!("peak RSS growth: 4 s {} B, 20 s {} B", growth[0], growth[1]);
        assert!(
            growth[1] < growth[0] + animation_bytes / 4,
            "peak RSS grew by {} B over a 20 s run, {} B over 4 s",
            growth[1],
            growth[0]
        );
    } else {
        hava_testkit::skip_optional("peak-RSS check, /proc/self/clear_refs or VmHWM unavailable");
    }
}
