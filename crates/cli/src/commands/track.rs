//! `hava track VIDEO...`: MediaPipe's Face Landmarker run in-process on talking-head
//! video: per frame 478 landmarks, head pose, 52 blendshape scores (hava-track).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use hava::track::{FaceModels, TrackerOptions, output};

use crate::progress;

#[derive(Args)]
pub struct TrackArgs {
    /// Video files (anything ffmpeg decodes).
    #[arg(required = true)]
    pub videos: Vec<PathBuf>,
    /// Output folder: one subfolder per video, named by its file stem.
    #[arg(long, default_value = "track")]
    pub out: PathBuf,
    /// Folder of the converted MediaPipe models (default: assets/mediapipe).
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// Detect the face in every frame instead of following it (MediaPipe's image mode).
    #[arg(long)]
    pub no_tracking: bool,
    /// Detector score for a face to count.
    #[arg(long, default_value_t = 0.5)]
    pub min_detection: f32,
    /// Landmark presence score below which the face counts as lost.
    #[arg(long, default_value_t = 0.5)]
    pub min_presence: f32,
    /// The ffmpeg program.
    #[arg(long, default_value = "ffmpeg")]
    pub ffmpeg: PathBuf,
    /// The ffprobe program.
    #[arg(long, default_value = "ffprobe")]
    pub ffprobe: PathBuf,
}

/// `assets/mediapipe/`, found where the other assets are.
pub fn default_models_dir() -> Result<PathBuf> {
    let file = format!("mediapipe/{}", hava::track::models::LANDMARKS_FILE);
    let path = hava::animate::template::asset_path(&file)
        .map_err(|tried| anyhow::anyhow!("the MediaPipe models are missing (looked at {tried})"))?;
    Ok(path.parent().expect("a file has a folder").to_path_buf())
}

pub fn run(args: &TrackArgs) -> Result<()> {
    let dir = match &args.models {
        Some(dir) => dir.clone(),
        None => default_models_dir()?,
    };
    let models = FaceModels::load(&dir)?;
    let options = TrackerOptions {
        min_detection: args.min_detection,
        min_presence: args.min_presence,
        tracking: !args.no_tracking,
        ..TrackerOptions::default()
    };
    for video in &args.videos {
        let stem = video
            .file_stem()
            .with_context(|| format!("{}: no file name", video.display()))?;
        let out = args.out.join(stem);
        let bar = progress::bar(0, "track");
        bar.set_message(video.display().to_string());
        let started = std::time::Instant::now();
        let (track, overlay) = output::track_video(
            &models,
            options,
            video,
            &args.ffmpeg,
            &args.ffprobe,
            |n, total| {
                bar.set_length(total.unwrap_or(n).max(n));
                bar.set_position(n);
            },
        )?;
        bar.finish_and_clear();
        output::write(&track, &out, &overlay)?;
        let seconds = track.frames.len() as f64 / track.info.fps;
        println!(
            "{}: {} frames ({:.1} s), face in {}, tracked in {:.1} s ({:.1} frames/s) -> {}",
            video.display(),
            track.frames.len(),
            seconds,
            track.face_frames(),
            started.elapsed().as_secs_f64(),
            track.frames.len() as f64 / started.elapsed().as_secs_f64(),
            out.display()
        );
    }
    Ok(())
}
