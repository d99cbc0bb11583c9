//! Pictures of imported tracks: |rotation| (degrees) over time, raw and smoothed, one chart
//! per sequence, saved one PNG each or tiled into contact sheets.

use std::path::{Path, PathBuf};

use hava_pose::PoseTrack;
use hava_render::{Chart, RgbaImage, Series};

use crate::error::{AugmentError, Result};

/// Which pictures [`crate::run`] draws (into `OUT/pose_plots/`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum PlotMode {
    None,
    /// `pose_plots/<key>.png` per sequence.
    PerSequence,
    /// `pose_plots/contact_sheet_NNN.png`, up to [`SHEET_COLUMNS`] x [`SHEET_ROWS`] charts each.
    #[default]
    ContactSheet,
}

pub const SHEET_COLUMNS: usize = 4;
pub const SHEET_ROWS: usize = 6;
const TILE: (u32, u32) = (480, 270);

/// The chart of one sequence: `raw` and `smoothed` |rotation| in degrees against seconds.
pub fn pose_chart(key: &str, raw: &PoseTrack, smoothed: &PoseTrack) -> Chart {
    let degrees =
        |t: &PoseTrack| -> Vec<f64> { t.magnitudes().iter().map(|a| a.to_degrees()).collect() };
    Chart::new(key)
        .x_label("time (s)")
        .y_label("|rotation| (deg)")
        .with_series(Series::from_values(
            "raw",
            &degrees(raw),
            0.0,
            1.0 / raw.fps(),
        ))
        .with_series(Series::from_values(
            "smoothed",
            &degrees(smoothed),
            0.0,
            1.0 / smoothed.fps(),
        ))
}

/// Writes `charts` (key, chart) as PNGs into `dir` in `mode`; returns the files written.
pub fn write_plots(dir: &Path, charts: &[(String, Chart)], mode: PlotMode) -> Result<Vec<PathBuf>> {
    if mode == PlotMode::None || charts.is_empty() {
        return Ok(Vec::new());
    }
    std::fs::create_dir_all(dir).map_err(|e| AugmentError::io(dir, "create the folder", e))?;
    let mut written = Vec::new();
    match mode {
        PlotMode::None => {}
        PlotMode::PerSequence => {
            for (key, chart) in charts {
                let path = dir.join(format!("{key}.png"));
                chart.save_png(&path).map_err(|source| AugmentError::Plot {
                    path: path.clone(),
                    source,
                })?;
                written.push(path);
            }
        }
        PlotMode::ContactSheet => {
            for (n, page) in charts.chunks(SHEET_COLUMNS * SHEET_ROWS).enumerate() {
                let path = dir.join(format!("contact_sheet_{:03}.png", n + 1));
                let plot_err = |source| AugmentError::Plot {
                    path: path.clone(),
                    source,
                };
                let columns = page.len().min(SHEET_COLUMNS) as u32;
                let rows = page.len().div_ceil(SHEET_COLUMNS) as u32;
                let mut sheet =
                    RgbaImage::new(columns * TILE.0, rows * TILE.1, [255, 255, 255, 255])
                        .map_err(plot_err)?;
                for (i, (_, chart)) in page.iter().enumerate() {
                    let tile = chart
                        .clone()
                        .size(TILE.0, TILE.1)
                        .render()
                        .map_err(plot_err)?;
                    let (c, r) = ((i % SHEET_COLUMNS) as u32, (i / SHEET_COLUMNS) as u32);
                    sheet.blit(&tile, i64::from(c * TILE.0), i64::from(r * TILE.1));
                }
                sheet.save_png(&path).map_err(plot_err)?;
                written.push(path);
            }
        }
    }
    Ok(written)
}
