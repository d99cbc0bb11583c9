//! Renders a mesh (default: the shared FLAME sample) and a chart into a folder and times
//! the rasteriser: `cargo run --release -p hava-render --example render_demo -- [mesh] [out_dir]`.

use std::path::PathBuf;
use std::time::Instant;

use hava_mesh::Mesh;
use hava_render::{
    Chart, Colormap, ColourScale, HeatmapOptions, RenderOptions, Renderer, Series, save_heatmap,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mesh_path = args.next().map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../../shared/assets/flame/FLAME_sample.ply")
    });
    let out_dir = args
        .next()
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp/hava_render_demo"));
    std::fs::create_dir_all(&out_dir)?;
    let mesh = Mesh::load(&mesh_path)?;
    println!(
        "{}: {} vertices, {} faces",
        mesh_path.display(),
        mesh.num_vertices(),
        mesh.num_faces()
    );

    for supersample in [1, 2] {
        let renderer = Renderer::new(
            &mesh,
            RenderOptions {
                supersample,
                ..RenderOptions::default()
            },
        )?;
        let _ = renderer.render(&mesh.vertices)?;
        let runs = 20;
        let cpu_start = cpu_seconds();
        let start = Instant::now();
        let mut image = None;
        for _ in 0..runs {
            image = Some(renderer.render(&mesh.vertices)?);
        }
        let ms = start.elapsed().as_secs_f64() * 1000.0 / runs as f64;
        let cpu_ms = (cpu_seconds() - cpu_start) * 1000.0 / runs as f64;
        println!(
            "512x512 supersample {supersample}: {ms:.1} ms wall, {cpu_ms:.1} ms CPU per frame ({} threads)",
            rayon::current_num_threads()
        );
        image
            .unwrap()
            .save_png(out_dir.join(format!("flame_front_ss{supersample}.png")))?;
    }
    let side = Renderer::new(
        &mesh,
        RenderOptions {
            camera: hava_render::CameraOptions {
                yaw_deg: 60.0,
                pitch_deg: 10.0,
                ..Default::default()
            },
            ..RenderOptions::default()
        },
    )?;
    side.render(&mesh.vertices)?
        .save_png(out_dir.join("flame_yaw60.png"))?;

    // A synthetic "error" growing towards the chin, to exercise the heatmap.
    let bbox = mesh.bounding_box().unwrap();
    let values: Vec<f32> = mesh
        .vertices
        .iter()
        .map(|p| 8.0 * (bbox.max[1] - p[1]) / bbox.size()[1])
        .collect();
    let scale = ColourScale::new(Colormap::Turbo, 0.0, 8.0)?;
    save_heatmap(
        out_dir.join("heatmap.png"),
        &mesh,
        &values,
        &HeatmapOptions::new(scale, "synthetic error (demo)", "mm"),
    )?;

    let epochs: Vec<f64> = (1..=50).map(f64::from).collect();
    let train: Vec<f64> = epochs
        .iter()
        .map(|e| 0.02 * (-e / 12.0).exp() + 1e-3)
        .collect();
    let val: Vec<f64> = epochs
        .iter()
        .map(|e| 0.022 * (-e / 14.0).exp() + 1.4e-3)
        .collect();
    Chart::new("stage 1 loss")
        .x_label("epoch")
        .y_label("L1 + velocity loss")
        .log_y()
        .with_series(Series::from_xy("train", &epochs, &train)?)
        .with_series(Series::from_xy("val", &epochs, &val)?)
        .save_png(out_dir.join("loss_chart.png"))?;
    let t: Vec<f64> = (0..300).map(|i| f64::from(i) / 60.0).collect();
    let pred: Vec<f64> = t
        .iter()
        .map(|s| 0.08 * (1.3 * s).sin() + 0.02 * (4.0 * s).sin())
        .collect();
    let gt: Vec<f64> = t.iter().map(|s| 0.085 * (1.3 * s + 0.2).sin()).collect();
    Chart::new("head pitch")
        .x_label("time (s)")
        .y_label("rotation (rad)")
        .with_series(Series::from_xy("predicted", &t, &pred)?)
        .with_series(Series::from_xy("ground truth", &t, &gt)?.dashed())
        .save_png(out_dir.join("pose_chart.png"))?;
    println!("wrote pictures to {}", out_dir.display());
    Ok(())
}

/// This process's user + system CPU time (Linux /proc), to tell rendering cost from the
/// waiting a busy machine adds to wall time.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after_name = stat.rsplit_once(')').map_or("", |(_, rest)| rest);
    let fields: Vec<&str> = after_name.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    // utime and stime are fields 14 and 15 of the full line (11 and 12 after the name);
    // the kernel's USER_HZ is 100 on Linux.
    (ticks(11) + ticks(12)) / 100.0
}
