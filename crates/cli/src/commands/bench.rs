//! `hava bench`: the fast stage-1, stage-2 and Whisper-encoder engines beside the generic
//! candle graphs, the machine's GEMM rate, (when PyTorch is installed) the PyTorch eager
//! twin, and every other stage of `hava animate` per second of audio with the end-to-end
//! sum, then the main job as a user runs it (`hava animate` on the shipped sample with the
//! default formats and with all of them, phase by phase), then one stage-1 training step
//! with the fused FsM op, the composite candle layers and PyTorch, in one run.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Args;
use hava::animate::{AnimateOptions, Format, Timings};

#[derive(Args)]
pub struct BenchArgs {
    /// Skip the PyTorch twin.
    #[arg(long)]
    pub no_torch: bool,
    /// Only 1 s of audio in the scaling table, one timed Whisper window (candle; the fast
    /// encoder gets one more, the first warming up).
    #[arg(long)]
    pub quick: bool,
    /// Where `hava setup` put the Whisper weights (default: $HAVA_CACHE_DIR, else the
    /// XDG cache folder). Without them the encoder is reported as skipped.
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
    /// Skip the training-step comparison (fused FsM op, composite candle layers, PyTorch).
    #[arg(long, conflicts_with = "train_only")]
    pub no_train: bool,
    /// Only the training-step comparison.
    #[arg(long)]
    pub train_only: bool,
    /// Skip the main job (`hava animate` of the shipped sample, default and all formats).
    #[arg(long)]
    pub no_main_job: bool,
    /// Only `hava serve`'s latency: a loopback client streams the shipped sample in real
    /// time (20-100 ms chunks) on concurrent sessions of an in-process server.
    #[arg(long)]
    pub serve: bool,
    /// Concurrent sessions for --serve (at most 64).
    #[arg(long, default_value_t = 8, requires = "serve")]
    pub serve_sessions: usize,
    /// Seconds of the sample each --serve session streams (at most 120).
    #[arg(long, default_value_t = 10.0, requires = "serve")]
    pub serve_seconds: f64,
    /// --serve: the server's Whisper feature window (as `hava serve --feature-window`; 0:
    /// the model's own).
    #[arg(long, default_value_t = 100)]
    pub feature_window: usize,
    /// --serve: the checkpoint (default: the shipped model).
    #[arg(long, requires = "serve")]
    pub model: Option<PathBuf>,
    /// Run the comparisons this many times and end with the spread (min / median / max) of
    /// the deciding ratios; the main job runs once, after the first.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=20))]
    pub repeat: u32,
}

pub fn run(args: &BenchArgs) -> Result<()> {
    if args.serve {
        return serve(args);
    }
    let mut options = hava_bench::inference::BenchOptions::standard()?;
    options.torch = !args.no_torch;
    if let Some(dir) = &args.cache_dir {
        options.whisper_cache_dir = Some(dir.clone());
    }
    if args.quick {
        options.seconds = vec![1.0];
        options.whisper_runs = 1;
    }
    let runs = args.repeat as usize;
    let mut inference = Vec::new();
    if !args.train_only {
        for run in 1..=runs {
            if runs > 1 {
                println!("run {run} of {runs}");
            }
            let report = hava_bench::inference::run(&options).context("benchmark failed")?;
            println!("{report}");
            inference.push(report);
            if run == 1 && !args.no_main_job {
                preview_render()?;
                main_job(options.whisper_cache_dir.as_deref())?;
            }
        }
    }
    let mut train_steps = Vec::new();
    if !args.no_train {
        let mut train = hava_bench::train_step::TrainStepOptions::standard()?;
        train.torch = !args.no_torch;
        for run in 1..=runs {
            if runs > 1 {
                println!("training step, run {run} of {runs}");
            }
            let report =
                hava_bench::train_step::run(&train).context("training-step benchmark failed")?;
            println!("{report}");
            train_steps.push(report);
        }
    }
    if runs > 1 {
        print!(
            "{}",
            hava_bench::spread::RepeatSummary::new(&inference, &train_steps)
        );
    }
    Ok(())
}

/// `hava serve`'s per-frame latency and whether concurrent real-time sessions keep up.
fn serve(args: &BenchArgs) -> Result<()> {
    if !(args.serve_seconds.is_finite()
        && args.serve_seconds > 0.0
        && args.serve_seconds <= hava_serve::bench::MAX_SECONDS)
    {
        anyhow::bail!(
            "--serve-seconds {}: must be in (0, {}]",
            args.serve_seconds,
            hava_serve::bench::MAX_SECONDS
        );
    }
    let speech =
        hava::animate::template::asset_path("speech/arctic_a0007.wav").map_err(|tried| {
            anyhow::anyhow!("the sample speech is not installed (looked in {tried})")
        })?;
    let mut samples =
        hava::audio::load_mono(&speech, Some(hava::audio::SPEECH_SAMPLE_RATE))?.samples;
    // The sample repeated up to the asked length.
    let want = (args.serve_seconds * f64::from(hava::audio::SPEECH_SAMPLE_RATE)) as usize;
    let one = samples.clone();
    while samples.len() < want {
        samples.extend_from_slice(&one);
    }
    samples.truncate(want);
    let mut options = hava_serve::serve_options();
    options.model = args.model.clone();
    options.feature_window = (args.feature_window > 0).then_some(args.feature_window);
    options.cache_dir = args.cache_dir.clone();
    let engine =
        hava_serve::AnimatorEngine::new(options).context("cannot start the live animation")?;
    let report =
        hava_serve::bench::run_bench(std::sync::Arc::new(engine), &samples, args.serve_sessions)
            .context("serve benchmark failed")?;
    println!("{report}");
    Ok(())
}

/// `hava animate` of the shipped sample as a user runs it, once with the default formats
/// and once with all of them, in a temporary folder: wall time against the audio's length
/// and where it went.
fn main_job(cache_dir: Option<&std::path::Path>) -> Result<()> {
    println!(
        "main job: hava animate as a user runs it (default face -> ICT head, 60 fps, preview \
         video {} fps unless named)",
        hava::animate::DEFAULT_PREVIEW_FPS
    );
    let speech = match hava::animate::template::asset_path("speech/arctic_a0007.wav") {
        Ok(path) => path,
        Err(tried) => {
            println!("  skipped: the sample speech is not installed (looked in {tried})");
            return Ok(());
        }
    };
    let scratch = std::env::temp_dir().join(format!("hava-bench-{}", std::process::id()));
    let mut rows = Vec::new();
    // The preview at the output's 60 fps too: what the default 30 fps saves.
    let runs = [
        ("glb,mp4,arkit (default)", Format::DEFAULT.to_vec(), None),
        (
            "default, preview 60 fps",
            Format::DEFAULT.to_vec(),
            Some(60.0),
        ),
        ("all", Format::ALL.to_vec(), None),
    ];
    for (k, (label, formats, preview_fps)) in runs.into_iter().enumerate() {
        let mut options = AnimateOptions::new(&speech);
        options.out = scratch.join(format!("run{k}"));
        options.formats = formats.into_iter().collect();
        options.video.fps = preview_fps;
        options.cache_dir = cache_dir.map(PathBuf::from);
        let result = hava::animate::run(&options, &());
        let _ = std::fs::remove_dir_all(&options.out);
        match result {
            Ok(report) => rows.push((label, report.audio_seconds, report.timings)),
            Err(e) => {
                println!("  {label}: skipped ({e})");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
    if rows.is_empty() {
        return Ok(());
    }
    println!(
        "  {:<24} {:>8} {:>9} {:>9} {:>8} {:>6} {:>8} {:>8}",
        "formats", "wall (s)", "x realtime", "features", "stage 1", "pose", "streamed", "exports"
    );
    let s = |d: Duration| format!("{:.2}", d.as_secs_f64());
    for (label, audio_seconds, t) in &rows {
        let Timings {
            pose,
            stage1,
            features_and_windows,
            streamed_writes,
            exports,
            total,
            ..
        } = t;
        println!(
            "  {:<24} {:>8} {:>9.3} {:>9} {:>8} {:>6} {:>8} {:>8}",
            label,
            s(*total),
            total.as_secs_f64() / audio_seconds,
            s(*features_and_windows),
            s(*stage1),
            s(*pose),
            s(*streamed_writes),
            s(*exports),
        );
    }
    println!(
        "  (streamed: the ICT head per frame, head pose, vertices.npy and the preview video \
         rendered and encoded; exports: OBJ/PLY/GLB/pose files; the sample is {:.2} s)",
        rows[0].1
    );
    Ok(())
}

/// The preview renderer per frame (512 px, 2 x 2 samples, as `hava animate` draws it) on
/// the ICT head and the default face, with its automatic lighting beside per-pixel
/// lighting in the same run.
fn preview_render() -> Result<()> {
    use hava::render::{Coverage, Lighting, RenderOptions, Renderer};
    println!("preview renderer: ms per 512 x 512 frame (2 x 2 samples), best of 3 x 10 frames");
    let best_ms = |renderer: &Renderer, vertices: &[[f32; 3]]| -> Result<f64> {
        renderer.render(vertices)?;
        let mut best = f64::MAX;
        for _ in 0..3 {
            let t = Instant::now();
            for _ in 0..10 {
                std::hint::black_box(renderer.render(vertices)?);
            }
            best = best.min(t.elapsed().as_secs_f64() * 100.0);
        }
        Ok(best)
    };
    let mut meshes = Vec::new();
    if let Ok(path) = hava::animate::template::default_head_path() {
        let head = hava::mesh::blendshape::BlendshapeHead::load(&path)?;
        meshes.push(("ICT head", head.preview_mesh(), Some(head)));
    }
    if let Ok(path) = hava::animate::template::default_template_path() {
        meshes.push(("default face", hava::mesh::Mesh::load(&path)?, None));
    }
    for (name, mesh, head) in &meshes {
        // The ICT head as `hava animate` frames and paints it (lip tint aside).
        let renderer = |lighting| -> Result<Renderer> {
            let options = RenderOptions {
                lighting,
                ..RenderOptions::default()
            };
            Ok(match head {
                Some(head) => hava::animate::ict_preview_renderer(head, options, &[])?,
                None => Renderer::new(mesh, options)?,
            })
        };
        let chosen = renderer(Lighting::Auto)?;
        let auto_ms = best_ms(&chosen, &mesh.vertices)?;
        let per_pixel_ms = best_ms(&renderer(Lighting::PerPixel)?, &mesh.vertices)?;
        let scalar = if chosen.coverage() == Coverage::Scalar {
            String::new()
        } else {
            let scalar_ms = best_ms(
                &renderer(Lighting::Auto)?.with_coverage(Coverage::Scalar)?,
                &mesh.vertices,
            )?;
            format!(
                "; scalar coverage {scalar_ms:.1} ms ({:.2}x)",
                scalar_ms / auto_ms
            )
        };
        println!(
            "  {name:<13} {:>6} triangles: {auto_ms:.1} ms ({} lighting, {} coverage), \
             per-pixel lighting {per_pixel_ms:.1} ms ({:.2}x){scalar}",
            mesh.faces.len(),
            if chosen.lights_vertices() {
                "per-vertex"
            } else {
                "per-pixel"
            },
            chosen.coverage().name(),
            per_pixel_ms / auto_ms,
        );
    }
    Ok(())
}
