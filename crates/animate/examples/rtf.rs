//! Real-time factor of `hava animate` with seeded random models (tiny and the documented
//! default widths) on the default face and, when the shared assets are there, on FLAME.
//!
//! `cargo run --release -p hava-animate --example rtf -- [SECONDS] [FORMATS]`
//! (default 10 s of synthetic speech, formats `npy`).

#[path = "../tests/common/mod.rs"]
mod common;

use common::*;
use hava_animate::{Format, PoseSource, Stage1Path, run};
use hava_mesh::Mesh;

fn main() {
    let mut args = std::env::args().skip(1);
    let seconds: f64 = args
        .next()
        .map_or(10.0, |s| s.parse().expect("SECONDS is a number"));
    let formats = Format::parse_list(&args.next().unwrap_or_else(|| "npy".into())).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let speech = speech_file(dir.path(), "speech.wav", seconds, 1);
    let mut templates = vec![("default face", default_face())];
    if flame_sample().exists() {
        templates.push(("FLAME", flame_sample()));
    } else {
        eprintln!("SKIPPED: FLAME: {} not found", flame_sample().display());
    }
    println!(
        "{seconds} s of synthetic speech, formats {formats:?}, {} rayon threads",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    for (name, path) in &templates {
        let mesh = Mesh::load(path).unwrap();
        for (width, cfg) in [
            ("tiny", tiny_config()),
            ("default-width", default_width_config()),
        ] {
            let model = dir.path().join(format!("{name}-{width}.safetensors"));
            make_checkpoint(&model, &mesh, &cfg, 1, true);
            for stage1 in [Stage1Path::Engine, Stage1Path::Reference] {
                if stage1 == Stage1Path::Reference && (width != "tiny" || seconds > 20.0) {
                    continue;
                }
                let mut o = hava_animate::AnimateOptions::new(&speech);
                o.template = Some(path.clone());
                o.model = Some(model.clone());
                o.out = dir.path().join("out");
                o.formats = formats.clone();
                o.stage1 = stage1;
                o.pose = PoseSource::Auto;
                let r = run(&o, &()).unwrap();
                let t = &r.timings;
                println!(
                    "{name:12} ({} v) {width:13} {stage1:?}: RTF {:.3} (total {:.2} s: pose {:.2}, features {:.2}, stage 1 {:.2}, streamed writes {:.2}, exports {:.2}), peak chunk buffers {:.1} MB",
                    r.vertices,
                    r.real_time_factor(),
                    t.total.as_secs_f64(),
                    t.pose.as_secs_f64(),
                    t.features_and_windows.as_secs_f64(),
                    t.stage1.as_secs_f64(),
                    t.streamed_writes.as_secs_f64(),
                    t.exports.as_secs_f64(),
                    r.peak_chunk_bytes as f64 / 1e6
                );
            }
        }
    }
}
