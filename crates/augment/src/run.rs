//! [`run`]: every matched track read and checked, then written with its plot.

use std::path::Path;

use hava_data::{Dataset, SequenceInfo};
use hava_progress::Progress;
use hava_render::Chart;

use crate::error::{AugmentError, Result};
use crate::import::{ConformedTrack, ImportedTrack, read_track};
use crate::matching::{MatchKind, TrackFile, find_tracks, match_tracks};
use crate::options::AugmentOptions;
use crate::plot::{PlotMode, pose_chart, write_plots};
use crate::report::{AugmentReport, FailedTrack, WrittenTrack};

/// Where the poses go inside `OUT`.
pub const POSES_DIR: &str = hava_data::POSES_DIR;
/// Where the plots go inside `OUT`.
pub const PLOTS_DIR: &str = "pose_plots";

/// Whether two paths name the same existing folder.
fn same_folder(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

struct Prepared {
    info_index: usize,
    key: String,
    track: TrackFile,
    kind: MatchKind,
    imported: ImportedTrack,
    conformed: ConformedTrack,
}

/// Imports, conforms and writes every matched track (see the crate docs); `progress` gets a
/// step after each track is read (its item the sequence's key).
pub fn run(options: &AugmentOptions, progress: &dyn Progress) -> Result<AugmentReport> {
    options.import.validate()?;
    let data = Dataset::open(&options.data)?;
    let infos = data.sequences();
    let fps = data.native_fps();
    let sequences: Vec<(String, String)> = infos
        .iter()
        .map(|i| (i.subject.clone(), i.sentence.clone()))
        .collect();
    let subjects = data.subjects();
    let tracks = find_tracks(&options.poses, options.import.format, &subjects)?;
    let matching = match_tracks(tracks, &sequences);

    let total = matching.matched.len();
    let mut prepared = Vec::with_capacity(total);
    let mut failed = Vec::new();
    for (done, (i, (track, kind))) in matching.matched.into_iter().enumerate() {
        let info = &infos[i];
        let key = info.key();
        let outcome = read_track(&track.path, &options.import).and_then(|imported| {
            let conformed = imported.conform(fps, info.source_frames, &options.smoothing)?;
            Ok((imported, conformed))
        });
        match outcome {
            Ok((imported, conformed)) => prepared.push(Prepared {
                info_index: i,
                key: key.clone(),
                track,
                kind,
                imported,
                conformed,
            }),
            Err(e) if options.keep_going => failed.push(FailedTrack {
                key: key.clone(),
                path: track.path,
                error: e.to_string(),
            }),
            Err(e) => return Err(e),
        }
        progress.step(done as u64 + 1, total as u64, &key);
    }

    let out_root = if same_folder(&options.out, &options.data) {
        data.root().to_path_buf()
    } else {
        options.out.clone()
    };
    let poses_dir = out_root.join(POSES_DIR);
    let (written, charts) = write_tracks(&prepared, &poses_dir, infos, fps, options.plots)?;
    let plots = write_plots(&out_root.join(PLOTS_DIR), &charts, options.plots)?;

    let done: std::collections::BTreeSet<usize> = prepared.iter().map(|p| p.info_index).collect();
    let without_track = infos
        .iter()
        .enumerate()
        .filter(|(i, _)| !done.contains(i))
        .map(|(_, info)| info.key())
        .collect();
    Ok(AugmentReport {
        format: options.import.format,
        dataset: data.root().to_path_buf(),
        sequences: infos.len(),
        poses_dir,
        written,
        unmatched: matching.unmatched,
        without_track,
        failed,
        plots,
    })
}

/// Writes each prepared track's smoothed rotations to `poses_dir` (created when there is
/// one), with its record and, unless plots are off, its chart (keyed by the sequence).
#[allow(clippy::type_complexity)]
fn write_tracks(
    prepared: &[Prepared],
    poses_dir: &Path,
    infos: &[SequenceInfo],
    fps: f64,
    plots: PlotMode,
) -> Result<(Vec<WrittenTrack>, Vec<(String, Chart)>)> {
    if !prepared.is_empty() {
        std::fs::create_dir_all(poses_dir)
            .map_err(|e| AugmentError::io(poses_dir, "create the folder", e))?;
    }
    let mut written = Vec::with_capacity(prepared.len());
    let mut charts = Vec::with_capacity(prepared.len());
    for p in prepared {
        let output = poses_dir.join(format!("{}.npy", p.key));
        let smoothed = &p.conformed.smoothed;
        let values: Vec<f32> = smoothed.rotvecs_f32().into_iter().flatten().collect();
        hava_io::npy::write_f32(&output, &[smoothed.len(), 3], &values)?;
        let info = &infos[p.info_index];
        let source = &p.imported.track;
        written.push(WrittenTrack {
            key: p.key.clone(),
            source: p.track.path.clone(),
            output,
            matched: p.kind,
            source_frames: source.len(),
            source_fps: source.fps(),
            frames: smoothed.len(),
            fps,
            repaired: p.imported.repaired,
            duration_difference_s: source.duration_s() - info.source_frames as f64 / fps,
            max_angle_deg: smoothed.stats().max_angle.to_degrees(),
        });
        if plots != PlotMode::None {
            charts.push((
                p.key.clone(),
                pose_chart(&p.key, &p.conformed.raw, smoothed),
            ));
        }
    }
    Ok((written, charts))
}
