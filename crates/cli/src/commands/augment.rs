//! `hava augment-pose`: the paper's pose attribute augmentation — attach head pose tracks
//! estimated from 2D talking-face videos to a pose-less 3D dataset.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use hava::augment::{AugmentOptions, PoseFormat};
use hava::pose::EulerConvention;

use crate::progress;

#[derive(Args)]
pub struct AugmentArgs {
    /// The dataset the tracks belong to.
    #[arg(long)]
    pub data: PathBuf,
    /// Folder of pose tracks, one per sequence (matched by name).
    #[arg(long)]
    pub poses: PathBuf,
    /// Track format: deca|emoca, openface, mediapipe, axis-angle, euler.
    #[arg(long)]
    pub format: PoseFormat,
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

pub fn run(args: &AugmentArgs) -> Result<()> {
    let mut options = AugmentOptions::new(
        args.data.clone(),
        args.poses.clone(),
        args.format,
        args.out.clone(),
    )
    .with_smoothing(args.sigma, args.window)?;
    options.import.fps = args.fps;
    options.import.euler = args.euler;
    options.keep_going = args.keep_going;
    let bar = progress::bar(0, "poses");
    let report = hava::augment::run(&options, &mut |p| {
        bar.set_length(p.total as u64);
        bar.set_position(p.done as u64);
        bar.set_message(p.item.to_string());
    })?;
    bar.finish_and_clear();
    println!("{report}");
    Ok(())
}
