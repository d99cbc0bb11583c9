//! Aligning per-audio-frame features with mesh frames, as VOCA does it: linear
//! interpolation from the feature rate (DeepSpeech: 50 fps, mel: 100 fps) to the mesh rate
//! (VOCASET 60 fps, BIWI 25 fps, ...), then one zero-padded window of `W` feature rows
//! centred on every mesh frame (VOCA/paper: `W = 16`).

use crate::{Error, FrameMatrix, Result};

/// VOCA's `interpolate_features`: input frame `i` sits at time `i / input_rate`, output frame
/// `j` at `j / output_rate`; each feature column is linearly interpolated (`np.interp`, which
/// holds the first/last value beyond the ends).
///
/// The output has `output_len` frames if given (e.g. the number of mesh frames of a
/// sequence), otherwise VOCA's `int(n / input_rate * output_rate)`.
pub fn interpolate_features(
    features: &FrameMatrix,
    input_rate: f64,
    output_rate: f64,
    output_len: Option<usize>,
) -> Result<FrameMatrix> {
    if !(input_rate.is_finite() && input_rate > 0.0 && output_rate.is_finite() && output_rate > 0.0)
    {
        return Err(Error::InvalidArgument(format!(
            "frame rates must be positive, got {input_rate} -> {output_rate}"
        )));
    }
    let (input_len, dim) = features.shape();
    // Same operation order as VOCA (seq_len = n / rate; int(seq_len * out_rate)).
    let output_len =
        output_len.unwrap_or_else(|| (input_len as f64 / input_rate * output_rate) as usize);
    if input_len == 0 {
        return if output_len == 0 {
            Ok(FrameMatrix::zeros(0, dim))
        } else {
            Err(Error::InvalidArgument(format!(
                "cannot interpolate {output_len} frames from an empty feature sequence"
            )))
        };
    }
    let input_times: Vec<f64> = (0..input_len).map(|i| i as f64 / input_rate).collect();
    let mut out = FrameMatrix::zeros(output_len, dim);
    // Output times increase, so the bracketing input interval only moves forward.
    let mut left = 0usize;
    for j in 0..output_len {
        let t = j as f64 / output_rate;
        let row = out.row_mut(j);
        if t <= input_times[0] {
            row.copy_from_slice(features.row(0));
            continue;
        }
        if t >= input_times[input_len - 1] {
            row.copy_from_slice(features.row(input_len - 1));
            continue;
        }
        while input_times[left + 1] <= t {
            left += 1;
        }
        let (t0, t1) = (input_times[left], input_times[left + 1]);
        let (a, b) = (features.row(left), features.row(left + 1));
        for (k, value) in row.iter_mut().enumerate() {
            let (fa, fb) = (f64::from(a[k]), f64::from(b[k]));
            // np.interp's formula: slope * (x - xp[j]) + fp[j].
            *value = ((fb - fa) / (t1 - t0) * (t - t0) + fa) as f32;
        }
    }
    Ok(out)
}

/// Default window length of VOCA and the paper (16 feature rows per mesh frame).
pub const VOCA_WINDOW: usize = 16;

/// Where each frame's window sits: `window` rows of which the first `back` come before the
/// frame. VOCA centres it (`back = window / 2`); a model whose mouth moves ahead of its sound
/// looks further ahead (a smaller `back`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WindowPlacement {
    pub window: usize,
    pub back: usize,
}

impl WindowPlacement {
    /// VOCA's window: centred, `window / 2` rows before the frame.
    pub fn centred(window: usize) -> Self {
        Self {
            window,
            back: window / 2,
        }
    }

    /// Rows from the frame itself to the window's end (the frame included).
    pub fn ahead(&self) -> usize {
        self.window - self.back
    }
}

/// A bare length is VOCA's centred window of that length.
impl From<usize> for WindowPlacement {
    fn from(window: usize) -> Self {
        Self::centred(window)
    }
}

/// Windows of `window` rows centred on each frame, as VOCA builds them: `window / 2` zero rows
/// are added before and after the sequence, and window `i` is rows `i .. i + window` of the
/// padded sequence. VOCA takes every start `0 .. padded_len - window`, which for an even
/// `window` is exactly one window per input frame (for odd `window`, one fewer).
///
/// Returned as `windows[i]`, each a `window x dim` matrix.
pub fn centred_windows(features: &FrameMatrix, window: usize) -> Result<Vec<FrameMatrix>> {
    placed_windows(features, WindowPlacement::centred(window))
}

/// [`centred_windows`] with the window placed as `placement` says: window `i` holds rows
/// `i - back .. i - back + window`, zeros beyond the sequence; as many windows as the
/// centred ones.
pub fn placed_windows(
    features: &FrameMatrix,
    placement: WindowPlacement,
) -> Result<Vec<FrameMatrix>> {
    let WindowPlacement { window, back } = placement;
    if window == 0 {
        return Err(Error::InvalidArgument(
            "window length must be positive".into(),
        ));
    }
    if back > window {
        return Err(Error::InvalidArgument(format!(
            "a window of {window} rows cannot start {back} rows before its frame"
        )));
    }
    let (frames, dim) = features.shape();
    let count = (frames + 2 * (window / 2)).saturating_sub(window);
    Ok((0..count)
        .map(|i| {
            let mut w = FrameMatrix::zeros(window, dim);
            for r in 0..window {
                if let Some(src) = (i + r).checked_sub(back).filter(|&s| s < frames) {
                    w.row_mut(r).copy_from_slice(features.row(src));
                }
            }
            w
        })
        .collect())
}

/// The usual pipeline step: interpolate features to the mesh rate (forcing `mesh_frames`
/// rows when given) and cut one window per mesh frame, placed as `placement` says (a bare
/// length: centred).
pub fn mesh_frame_windows(
    features: &FrameMatrix,
    feature_rate: f64,
    mesh_rate: f64,
    mesh_frames: Option<usize>,
    placement: impl Into<WindowPlacement>,
) -> Result<Vec<FrameMatrix>> {
    let aligned = interpolate_features(features, feature_rate, mesh_rate, mesh_frames)?;
    placed_windows(&aligned, placement.into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_ramp_interpolates_exactly() {
        // A ramp f(t) = t sampled at 50 fps stays f(t) = t at 60 fps inside the range.
        let input =
            FrameMatrix::from_vec(50, 1, (0..50).map(|i| i as f32 / 50.0).collect()).unwrap();
        let out = interpolate_features(&input, 50.0, 60.0, None).unwrap();
        assert_eq!(out.frames(), 60);
        let last_input_time = 49.0 / 50.0;
        for j in 0..60 {
            let t = j as f64 / 60.0;
            let expected = t.min(last_input_time);
            assert!((f64::from(out.get(j, 0)) - expected).abs() < 1e-6);
        }
    }

    #[test]
    fn one_window_per_frame_for_even_width() {
        let input = FrameMatrix::from_vec(5, 2, (0..10).map(|v| v as f32 + 1.0).collect()).unwrap();
        let windows = centred_windows(&input, 4).unwrap();
        assert_eq!(windows.len(), 5);
        // Window 0 = two zero rows, then frames 0 and 1.
        assert_eq!(
            windows[0].as_slice(),
            &[0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0]
        );
        assert_eq!(windows[4].row(3), &[0.0, 0.0]);
    }

    #[test]
    fn a_window_placed_ahead_is_the_centred_window_of_a_later_frame() {
        let input = FrameMatrix::from_vec(9, 1, (0..9).map(|v| v as f32 + 1.0).collect()).unwrap();
        let centred = centred_windows(&input, 6).unwrap();
        let ahead = placed_windows(&input, WindowPlacement { window: 6, back: 1 }).unwrap();
        assert_eq!(ahead.len(), centred.len());
        for i in 0..7 {
            assert_eq!(ahead[i], centred[i + 2], "window {i}");
        }
        // The last frames' windows run past the end into zeros.
        assert_eq!(ahead[8].as_slice(), &[8.0, 9.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(placed_windows(&input, WindowPlacement { window: 4, back: 5 }).is_err());
    }
}
