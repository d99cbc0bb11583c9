//! Articulation against real people: a model's lip motion for a clip's soundtrack compared
//! with the lips tracked on the clip's video (hava-track's metric landmarks: the head pose
//! removed, on the default face's topology). The two faces differ in size and in how far
//! the mouth opens at rest, so each side's gap and width are taken relative to its own
//! median and divided by its own inter-ocular distance; the prediction is resampled
//! (linearly) to the video's frame times. Reported per clip and pooled over clips: the
//! Pearson correlation at zero lag and the best within a few frames either way (audio and
//! picture of a recording can be offset), and the amplitude ratio (p95 - p5, prediction
//! over video).

use serde::{Deserialize, Serialize};

use crate::articulation::{Landmarks, best_lag_correlation, pearson, percentile};
use crate::error::{EvalError, Result};

/// A face's lip gap and mouth width over time, relative to their medians, in inter-ocular
/// distances.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MouthSeries {
    pub gap: Vec<f64>,
    pub width: Vec<f64>,
}

impl MouthSeries {
    /// From frames of points (any units) measured with `landmarks`; `iod` the face's
    /// inter-ocular distance in those units, `None`: the median over the frames.
    pub fn from_frames(
        frames: &[Vec<[f32; 3]>],
        landmarks: &Landmarks,
        iod: Option<f64>,
    ) -> Result<Self> {
        if frames.is_empty() {
            return Err(EvalError::Input("no frames to measure the mouth on".into()));
        }
        let measured: Vec<(f64, f64, f64)> = frames.iter().map(|f| landmarks.mouth(f)).collect();
        let iods: Vec<f64> = measured.iter().map(|m| m.2).collect();
        let iod = iod.unwrap_or_else(|| percentile(&iods, 50.0));
        if !(iod.is_finite() && iod > 0.0) {
            return Err(EvalError::Input(format!(
                "inter-ocular distance {iod} is not positive"
            )));
        }
        let relative = |v: Vec<f64>| {
            let median = percentile(&v, 50.0);
            v.into_iter().map(|x| (x - median) / iod).collect()
        };
        Ok(Self {
            gap: relative(measured.iter().map(|m| m.0).collect()),
            width: relative(measured.iter().map(|m| m.1).collect()),
        })
    }

    /// The series at `fps` resampled (linearly, ends held) to `frames` frames at `to_fps`.
    pub fn resampled(&self, fps: f64, frames: usize, to_fps: f64) -> Self {
        let at = |v: &[f64], t: f64| -> f64 {
            let x = (t * fps).clamp(0.0, (v.len() - 1) as f64);
            let i = (x.floor() as usize).min(v.len() - 1);
            let j = (i + 1).min(v.len() - 1);
            v[i] + (v[j] - v[i]) * (x - i as f64)
        };
        let times = (0..frames).map(|k| k as f64 / to_fps);
        Self {
            gap: times.clone().map(|t| at(&self.gap, t)).collect(),
            width: times.map(|t| at(&self.width, t)).collect(),
        }
    }

    fn extend(&mut self, other: &Self) {
        self.gap.extend_from_slice(&other.gap);
        self.width.extend_from_slice(&other.width);
    }
}

/// How one distance of the prediction follows the video's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LagAgreement {
    /// Pearson r at zero lag.
    pub correlation: Option<f64>,
    /// The best r within the allowed lag, and that lag in video frames (positive: the
    /// prediction is later than the video).
    pub best_correlation: Option<f64>,
    pub best_lag_frames: Option<i64>,
    /// `(p95 - p5)` of the prediction over that of the video.
    pub amplitude_ratio: Option<f64>,
    /// The video's `p95 - p5`, inter-ocular distances.
    pub video_range_iod: f64,
}

fn agreement(video: &[f64], predicted: &[f64], max_lag: usize) -> LagAgreement {
    let range = |v: &[f64]| percentile(v, 95.0) - percentile(v, 5.0);
    let video_range = range(video);
    let best = best_lag_correlation(video, predicted, max_lag);
    LagAgreement {
        correlation: pearson(video, predicted),
        best_correlation: best.map(|b| b.0),
        best_lag_frames: best.map(|b| b.1),
        amplitude_ratio: (video_range > 0.0).then(|| range(predicted) / video_range),
        video_range_iod: video_range,
    }
}

/// Lip gap and mouth width agreement of one clip or a pool of clips.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VideoArticulation {
    pub frames: usize,
    pub gap: LagAgreement,
    pub width: LagAgreement,
}

/// Compares `predicted` with `video` (same length, video frames); lags up to `max_lag`.
pub fn compare(
    video: &MouthSeries,
    predicted: &MouthSeries,
    max_lag: usize,
) -> Result<VideoArticulation> {
    if video.gap.len() != predicted.gap.len() || video.gap.len() < 3 {
        return Err(EvalError::Input(format!(
            "{} video frames against {} predicted: need the same number, at least 3",
            video.gap.len(),
            predicted.gap.len()
        )));
    }
    Ok(VideoArticulation {
        frames: video.gap.len(),
        gap: agreement(&video.gap, &predicted.gap, max_lag),
        width: agreement(&video.width, &predicted.width, max_lag),
    })
}

/// Clips pooled: every frame of every clip (each already relative to its clip's median).
#[derive(Debug, Clone, Default)]
pub struct VideoPool {
    video: MouthSeries,
    predicted: MouthSeries,
}

impl VideoPool {
    pub fn add(&mut self, video: &MouthSeries, predicted: &MouthSeries) {
        self.video.extend(video);
        self.predicted.extend(predicted);
    }

    /// Zero-lag only: a lag found on the concatenation would straddle clips.
    pub fn finish(&self) -> Result<VideoArticulation> {
        compare(&self.video, &self.predicted, 0)
    }
}

/// The per-clip and pooled results as a Markdown table (`report.md` of `hava eval-video`).
pub fn markdown_table(clips: &[(String, VideoArticulation)], pooled: &VideoArticulation) -> String {
    use crate::report::opt;
    let mut md = String::from(
        "| clip | frames | gap r | gap r best (lag) | gap amp | width r | width r best (lag) | width amp |\n|---|---|---|---|---|---|---|---|\n",
    );
    let lag = |l: Option<i64>| l.map_or("-".into(), |l| l.to_string());
    let row = |name: &str, a: &VideoArticulation| {
        format!(
            "| {name} | {} | {} | {} ({}) | {} | {} | {} ({}) | {} |\n",
            a.frames,
            opt(a.gap.correlation, 3),
            opt(a.gap.best_correlation, 3),
            lag(a.gap.best_lag_frames),
            opt(a.gap.amplitude_ratio, 3),
            opt(a.width.correlation, 3),
            opt(a.width.best_correlation, 3),
            lag(a.width.best_lag_frames),
            opt(a.width.amplitude_ratio, 3),
        )
    };
    for (name, a) in clips {
        md.push_str(&row(name, a));
    }
    md.push_str(&row("**pooled**", pooled));
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_delayed_scaled_copy_is_found_with_its_lag_and_amplitude() {
        let video: Vec<f64> = (0..120)
            .map(|i| (i as f64 * 0.3).sin() + (i as f64 * 0.11).cos())
            .collect();
        // Predicted = half the amplitude, two frames late.
        let predicted: Vec<f64> = (0..120).map(|i| 0.5 * video[i.max(2) - 2]).collect();
        let v = MouthSeries {
            gap: video.clone(),
            width: video.clone(),
        };
        let p = MouthSeries {
            gap: predicted.clone(),
            width: predicted,
        };
        let a = compare(&v, &p, 4).unwrap();
        assert_eq!(a.gap.best_lag_frames, Some(2));
        assert!(a.gap.best_correlation.unwrap() > 0.999);
        assert!(a.gap.correlation.unwrap() < a.gap.best_correlation.unwrap());
        assert!((a.gap.amplitude_ratio.unwrap() - 0.5).abs() < 0.02);
    }

    #[test]
    fn resampling_keeps_a_linear_ramp() {
        let s = MouthSeries {
            gap: (0..61).map(f64::from).collect(),
            width: vec![0.0; 61],
        };
        let r = s.resampled(60.0, 31, 30.0);
        assert_eq!(r.gap.len(), 31);
        assert!((r.gap[10] - 20.0).abs() < 1e-12);
    }
}
