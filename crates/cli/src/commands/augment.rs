//! `hava augment-pose`: the paper's pose attribute augmentation — attach head pose tracks
//! estimated from 2D talking-face videos to a pose-less 3D dataset.

use std::path::{Path, PathBuf};

#[cfg(feature = "track")]
use anyhow::Context;
use anyhow::{Result, bail};
use clap::Args;
use hava::augment::{AugmentOptions, PoseFormat};
use hava::pose::EulerConvention;
#[cfg(feature = "track")]
use hava::track::{FaceModels, output};

use crate::progress;

#[derive(Args)]
pub struct AugmentArgs {
    /// The dataset the tracks belong to.
    #[arg(long)]
    pub data: PathBuf,
    /// Folder of pose tracks, one per sequence (matched by name).
    #[arg(long, required_unless_present = "videos", conflicts_with = "videos")]
    pub poses: Option<PathBuf>,
    /// Track format: deca|emoca, openface, mediapipe, axis-angle, euler.
    #[arg(long, required_unless_present = "videos")]
    pub format: Option<PoseFormat>,
    /// Folder of talking-face videos, one per sequence (matched by file stem): hava tracks
    /// the head pose itself (MediaPipe's Face Landmarker, `hava track`); the tracks are
    /// kept in OUT/video_tracks/, their pose matrices in OUT/video_poses/.
    #[arg(long)]
    pub videos: Option<PathBuf>,
    /// Output folder; poses go to OUT/poses_npy (OUT may be the dataset itself).
    #[arg(long)]
    pub out: PathBuf,
    /// Frame rate of the tracks (OpenFace's is read from its timestamps).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Euler convention for `--format euler` (scipy notation: xyz extrinsic, XYZ intrinsic).
    #[arg(long)]
    pub euler: Option<EulerConvention>,
    /// Gaussian smoothing sigma, frames (paper: 1).
    #[arg(long, default_value_t = 1.0)]
    pub sigma: f64,
    /// Gaussian smoothing window, frames (paper: 29).
    #[arg(long, default_value_t = 29)]
    pub window: usize,
    /// List bad tracks in the report instead of stopping.
    #[arg(long)]
    pub keep_going: bool,
}

#[cfg(feature = "track")]
const VIDEO_EXTENSIONS: [&str; 6] = ["mp4", "mov", "mkv", "avi", "webm", "m4v"];

/// The video files in `dir`, sorted; an error when there are none.
#[cfg(feature = "track")]
pub fn videos_in(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut videos: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list the videos", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|e| {
                VIDEO_EXTENSIONS.contains(&e.to_string_lossy().to_ascii_lowercase().as_str())
            })
        })
        .collect();
    videos.sort();
    if videos.is_empty() {
        bail!(
            "{}: no videos ({})",
            dir.display(),
            VIDEO_EXTENSIONS.join(", ")
        );
    }
    Ok(videos)
}

/// Tracks every video in `dir` into `out/video_tracks/<stem>/` and copies the pose
/// matrices to `out/video_poses/<stem>.npy`; returns that folder and the videos' frame rate.
#[cfg(feature = "track")]
fn track_videos(dir: &Path, out: &Path) -> Result<(PathBuf, f64)> {
    let videos = videos_in(dir)?;
    let models = FaceModels::load(&super::track::default_models_dir()?)?;
    let poses = out.join("video_poses");
    std::fs::create_dir_all(&poses)
        .with_context(|| format!("{}: cannot create", poses.display()))?;
    let bar = progress::bar(videos.len() as u64, "track");
    let mut fps: Option<f64> = None;
    for video in &videos {
        let stem = video.file_stem().expect("a listed file has a name");
        bar.set_message(stem.to_string_lossy().into_owned());
        let (track, overlay) = output::track_file(&models, video)?;
        match fps {
            Some(f) if (f - track.info.fps).abs() > 1e-6 => bail!(
                "{}: {} frames/s, the videos before it {f}: track videos of one rate at a time",
                video.display(),
                track.info.fps
            ),
            _ => fps = Some(track.info.fps),
        }
        let folder = out.join("video_tracks").join(stem);
        output::write(&track, &folder, &overlay)?;
        let target = poses.join(stem).with_extension("npy");
        std::fs::copy(folder.join("transforms.npy"), &target)
            .with_context(|| format!("{}: cannot write", target.display()))?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok((poses, fps.expect("at least one video")))
}

#[cfg(not(feature = "track"))]
fn track_videos(dir: &Path, _out: &Path) -> Result<(PathBuf, f64)> {
    bail!(
        "{}: this hava was built without video tracking (cargo feature `track`); pass --poses, or rebuild with the default features",
        dir.display()
    )
}

pub fn run(args: &AugmentArgs) -> Result<()> {
    let (poses, format, fps) = match &args.videos {
        Some(dir) => {
            let (poses, fps) = track_videos(dir, &args.out)?;
            (poses, PoseFormat::MediaPipe, Some(fps))
        }
        None => (
            args.poses
                .clone()
                .expect("clap requires --poses without --videos"),
            args.format
                .expect("clap requires --format without --videos"),
            args.fps,
        ),
    };
    let mut options = AugmentOptions::new(args.data.clone(), poses, format, args.out.clone())
        .with_smoothing(args.sigma, args.window)?;
    options.import.fps = fps;
    options.import.euler = args.euler;
    options.keep_going = args.keep_going;
    let terminal = progress::Terminal::new("poses");
    let report = hava::augment::run(&options, &terminal)?;
    terminal.finish();
    println!("{report}");
    Ok(())
}
