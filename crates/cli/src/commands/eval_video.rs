//! `hava eval-video VIDEO...`: a model's lips against real people's. Each clip is tracked
//! (hava-track: MediaPipe's landmarks, head pose removed), its soundtrack animated with the
//! model (no head pose), and the lip gap and mouth width compared over time (hava-eval's
//! `tracked` module): correlation at zero lag and the best within +-100 ms, amplitude ratio.

use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use hava::animate::{AnimateOptions, Format, HeadChoice, PoseSource};
use hava::eval::Landmarks;
use hava::eval::tracked::{self, MouthSeries, VideoArticulation, VideoPool};
use hava::render::{Chart, Series};
use hava::track::{FaceModels, output};

use crate::progress;

#[derive(Args)]
pub struct EvalVideoArgs {
    /// Talking-head videos with their speech (anything ffmpeg decodes).
    #[arg(required = true)]
    pub videos: Vec<PathBuf>,
    /// Checkpoint (default: assets/models/default.safetensors).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Output folder: tracks, soundtracks, animations, report.md, report.json, curves.
    #[arg(long, default_value = "eval-video")]
    pub out: PathBuf,
    /// Largest audio-picture offset searched, milliseconds.
    #[arg(long, default_value_t = 100.0)]
    pub max_lag_ms: f64,
    /// Cache folder holding the speech model (see `hava setup`).
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
}

pub fn run(args: &EvalVideoArgs) -> Result<()> {
    let setup = Setup::new()?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the output folder", args.out.display()))?;

    let mut rows: Vec<(String, VideoArticulation)> = Vec::new();
    let mut pool = VideoPool::default();
    let bar = progress::bar(args.videos.len() as u64, "eval-video");
    for video in &args.videos {
        let stem = video
            .file_stem()
            .with_context(|| format!("{}: no file name", video.display()))?
            .to_string_lossy()
            .into_owned();
        bar.set_message(stem.clone());
        let (video_series, fps) = setup.tracked_lips(video, &args.out.join("track").join(&stem))?;
        let wav = args.out.join(format!("{stem}.wav"));
        hava::track::video::extract_soundtrack(Path::new("ffmpeg"), video, &wav)?;
        let (predicted, model_fps) =
            setup.model_lips(args, &wav, &args.out.join("animation").join(&stem))?;
        let predicted = predicted.resampled(model_fps, video_series.gap.len(), fps);
        let max_lag = (args.max_lag_ms / 1000.0 * fps).round() as usize;
        let result = tracked::compare(&video_series, &predicted, max_lag)?;
        pool.add(&video_series, &predicted);
        gap_chart(&stem, &video_series, &predicted, fps)?
            .save_png(args.out.join(format!("{stem}_gap.png")))?;
        rows.push((stem, result));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let pooled = pool.finish()?;
    let md = tracked::markdown_table(&rows, &pooled);
    print!("{md}");
    write_reports(args, &md, &rows, &pooled)
}

/// The tracker's models and the default face whose landmarks both sides are read at.
struct Setup {
    models: FaceModels,
    template: hava::mesh::Mesh,
    predicted_landmarks: Landmarks,
    video_landmarks: Landmarks,
    /// The template's inter-ocular distance, the model's lips' unit.
    template_iod: f64,
}

impl Setup {
    fn new() -> Result<Self> {
        let models = FaceModels::load(&super::track::default_models_dir()?)?;
        let template_path = hava::animate::template::default_template_path()?;
        let template = hava::mesh::Mesh::load(&template_path)?;
        let rig = hava::synth::Rig::default_face()?;
        let resolved = rig.resolve_with_regions(&template.vertices, None)?;
        let predicted_landmarks = Landmarks::from_rig(&resolved, &rig.path.display().to_string())?;
        // hava-track's metric landmarks share the topology; their frame has y up.
        let video_landmarks = Landmarks {
            up: [0.0, 1.0, 0.0],
            ..predicted_landmarks
        };
        let (_, _, template_iod) = predicted_landmarks.mouth(&template.vertices);
        Ok(Self {
            models,
            template,
            predicted_landmarks,
            video_landmarks,
            template_iod,
        })
    }

    /// The tracked person's lips (the track written to `track_dir`), and the video's fps.
    fn tracked_lips(&self, video: &Path, track_dir: &Path) -> Result<(MouthSeries, f64)> {
        let (track, overlay) = output::track_file(&self.models, video)?;
        output::write(&track, track_dir, &overlay)?;
        let faces: Vec<Vec<[f32; 3]>> = track
            .frames
            .iter()
            .flatten()
            .map(|f| f.pose.metric.iter().map(|p| p.map(|v| v as f32)).collect())
            .collect();
        if faces.len() != track.frames.len() {
            bail!(
                "{}: a face in {} of {} frames; the comparison needs every frame",
                video.display(),
                faces.len(),
                track.frames.len()
            );
        }
        let series = MouthSeries::from_frames(&faces, &self.video_landmarks, None)?;
        Ok((series, track.info.fps))
    }

    /// The model's lips for the soundtrack `wav` (animated into `out`), and its fps.
    fn model_lips(
        &self,
        args: &EvalVideoArgs,
        wav: &Path,
        out: &Path,
    ) -> Result<(MouthSeries, f64)> {
        let mut options = AnimateOptions::new(wav);
        options.model = args.model.clone();
        options.pose = PoseSource::None;
        options.formats = BTreeSet::from([Format::Npy]);
        // The network's own motion of the default face is what meets the tracked lips.
        options.head = HeadChoice::Canonical;
        options.out = out.to_path_buf();
        options.cache_dir = args.cache_dir.clone();
        let report = hava::animate::run(&options, &())?;
        let array = hava::io::NpyArray::read(options.out.join("vertices.npy"))?;
        let values = array.to_f32_vec()?;
        let n = self.template.vertices.len();
        let frames: Vec<Vec<[f32; 3]>> = values
            .chunks_exact(n * 3)
            .map(|f| f.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect())
            .collect();
        let series =
            MouthSeries::from_frames(&frames, &self.predicted_landmarks, Some(self.template_iod))?;
        Ok((series, report.fps))
    }
}

/// The lip-gap curves of one clip, so a person can see what the numbers say.
fn gap_chart(stem: &str, video: &MouthSeries, model: &MouthSeries, fps: f64) -> Result<Chart> {
    let time: Vec<f64> = (0..video.gap.len()).map(|k| k as f64 / fps).collect();
    Ok(Chart::new(&format!("lip gap: {stem} (video vs model)"))
        .x_label("time (s)")
        .y_label("gap - median (inter-ocular distances)")
        .with_series(Series::from_xy("video", &time, &video.gap)?)
        .with_series(Series::from_xy("model", &time, &model.gap)?.dashed()))
}

/// report.md (`md`) and report.json in the output folder.
fn write_reports(
    args: &EvalVideoArgs,
    md: &str,
    rows: &[(String, VideoArticulation)],
    pooled: &VideoArticulation,
) -> Result<()> {
    let report_md = args.out.join("report.md");
    hava::io::atomic::write_atomically(&report_md, |w| w.write_all(md.as_bytes()))
        .with_context(|| format!("{}: cannot write", report_md.display()))?;
    let json = serde_json::json!({
        "model": args.model.as_ref().map_or("default".into(), |p| p.display().to_string()),
        "max_lag_ms": args.max_lag_ms,
        "clips": rows.iter().map(|(n, a)| serde_json::json!({"clip": n, "articulation": a})).collect::<Vec<_>>(),
        "pooled": pooled,
    });
    let report_json = args.out.join("report.json");
    hava::io::atomic::write_atomically(&report_json, |w| {
        serde_json::to_writer_pretty(&mut *w, &json)?;
        writeln!(w)
    })
    .with_context(|| format!("{}: cannot write", report_json.display()))
}
