//! Gaussian smoothing over time, as the paper's pose attribute augmentation uses it
//! ("a Gaussian filter with standard deviation 1 and window size 29", §3.3).
//!
//! The kernel is `exp(-k^2 / (2 sigma^2))` for `k = -r..=r`, `window = 2r + 1`, normalised to
//! sum 1 and truncated at the window; this is the kernel of
//! `scipy.ndimage.gaussian_filter1d(sigma, radius=r)` and of OpenCV's `getGaussianKernel`.
//! Samples outside the sequence come from a [`Boundary`] rule. How a pose track is mapped to
//! values this filter can average is [`crate::PoseTrack::smoothed`]'s business.

use crate::PoseError;

/// How samples beyond either end of a sequence are made up (names as in scipy.ndimage).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Boundary {
    /// `d c b a | a b c d | d c b a`: half-sample symmetric; scipy.ndimage's default. The
    /// default here too, because the paper's filter was most likely scipy's.
    #[default]
    Reflect,
    /// `a a a a | a b c d | d d d d`: edge replication.
    Nearest,
    /// `d c b | a b c d | c b a`: whole-sample symmetric; OpenCV's default border
    /// (BORDER_REFLECT_101).
    Mirror,
}

/// Gaussian smoothing parameters: standard deviation (in frames), odd window length (taps)
/// and boundary rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussianSmoothing {
    sigma: f64,
    window: usize,
    boundary: Boundary,
}

/// Windows beyond this many taps are refused: far longer than any pose track's useful
/// support, and a bound on what a typo can allocate.
const MAX_WINDOW: usize = 100_001;

impl GaussianSmoothing {
    /// The paper's filter: sigma 1 frame, 29 taps, reflect boundary.
    pub fn paper() -> GaussianSmoothing {
        GaussianSmoothing {
            sigma: 1.0,
            window: 29,
            boundary: Boundary::Reflect,
        }
    }

    /// Errors unless `sigma` is finite and > 0 and `window` is odd (so the kernel has a
    /// centre tap) and at most 100001.
    pub fn new(sigma: f64, window: usize, boundary: Boundary) -> Result<Self, PoseError> {
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(PoseError::InvalidSmoothing(format!(
                "sigma {sigma} must be finite and > 0"
            )));
        }
        if window.is_multiple_of(2) || window > MAX_WINDOW {
            return Err(PoseError::InvalidSmoothing(format!(
                "window {window} must be odd and at most {MAX_WINDOW}"
            )));
        }
        Ok(GaussianSmoothing {
            sigma,
            window,
            boundary,
        })
    }

    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    pub fn window(&self) -> usize {
        self.window
    }

    pub fn boundary(&self) -> Boundary {
        self.boundary
    }

    /// The normalised kernel, `window` taps, centre at `window / 2`.
    pub fn kernel(&self) -> Vec<f64> {
        let radius = (self.window / 2) as f64;
        let taps: Vec<f64> = (0..self.window)
            .map(|i| {
                let k = i as f64 - radius;
                (-0.5 * k * k / (self.sigma * self.sigma)).exp()
            })
            .collect();
        let sum: f64 = taps.iter().sum();
        taps.into_iter().map(|t| t / sum).collect()
    }

    /// Smooths each of the three components of `values` over the sequence.
    pub fn smooth_vectors(&self, values: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let n = values.len();
        if n == 0 {
            return Vec::new();
        }
        let kernel = self.kernel();
        let radius = (self.window / 2) as i64;
        (0..n as i64)
            .map(|i| {
                let mut acc = [0.0; 3];
                for (tap, weight) in kernel.iter().enumerate() {
                    let src = boundary_index(i + tap as i64 - radius, n, self.boundary);
                    for c in 0..3 {
                        acc[c] += weight * values[src][c];
                    }
                }
                acc
            })
            .collect()
    }
}

/// Maps any (possibly out-of-range) index into `0..n` by the boundary rule, repeating the
/// reflection as often as needed when the window is longer than the sequence.
fn boundary_index(j: i64, n: usize, boundary: Boundary) -> usize {
    let n = n as i64;
    if (0..n).contains(&j) {
        return j as usize;
    }
    let mapped = match boundary {
        Boundary::Nearest => j.clamp(0, n - 1),
        Boundary::Reflect => {
            let m = j.rem_euclid(2 * n);
            if m < n { m } else { 2 * n - 1 - m }
        }
        Boundary::Mirror => {
            if n == 1 {
                0
            } else {
                let m = j.rem_euclid(2 * n - 2);
                if m < n { m } else { 2 * n - 2 - m }
            }
        }
    };
    mapped as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boundary_rules_match_their_pictures() {
        // n = 4: a b c d at 0..4; look at -3..7.
        let pick = |b| (-3..7).map(|j| boundary_index(j, 4, b)).collect::<Vec<_>>();
        assert_eq!(pick(Boundary::Reflect), [2, 1, 0, 0, 1, 2, 3, 3, 2, 1]);
        assert_eq!(pick(Boundary::Nearest), [0, 0, 0, 0, 1, 2, 3, 3, 3, 3]);
        assert_eq!(pick(Boundary::Mirror), [3, 2, 1, 0, 1, 2, 3, 2, 1, 0]);
    }

    #[test]
    fn invalid_parameters_are_errors() {
        assert!(GaussianSmoothing::new(0.0, 29, Boundary::Reflect).is_err());
        assert!(GaussianSmoothing::new(f64::NAN, 29, Boundary::Reflect).is_err());
        assert!(GaussianSmoothing::new(1.0, 28, Boundary::Reflect).is_err());
        assert!(GaussianSmoothing::new(1.0, 0, Boundary::Reflect).is_err());
        assert!(GaussianSmoothing::new(1.0, 1, Boundary::Reflect).is_ok());
    }

    #[test]
    fn kernel_is_normalised_symmetric_and_peaked() {
        let k = GaussianSmoothing::paper().kernel();
        assert_eq!(k.len(), 29);
        assert!((k.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        for i in 0..29 {
            assert_eq!(k[i], k[28 - i]);
        }
        assert!(k[14] > k[13] && k[13] > k[12]);
        // sigma 1: neighbour / centre = exp(-1/2).
        assert!((k[13] / k[14] - (-0.5f64).exp()).abs() < 1e-15);
    }
}
