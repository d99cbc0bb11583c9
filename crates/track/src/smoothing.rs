//! The landmark smoothing MediaPipe's Face Landmarker applies in video mode: a One Euro
//! filter (Casiez et al. 2012) per coordinate of every landmark, in pixels, with the speed
//! measured relative to the face's size (`LandmarksSmoothingCalculator`, min cutoff 0.05,
//! beta 80, derivative cutoff 1). Reset when the face is lost.

const MIN_CUTOFF: f64 = 0.05;
const BETA: f64 = 80.0;
const DERIVATIVE_CUTOFF: f64 = 1.0;
/// Rate assumed until two timestamps have been seen.
const DEFAULT_FREQUENCY: f64 = 30.0;

#[derive(Debug, Clone, Copy, Default)]
struct LowPass {
    raw: Option<f64>,
    stored: f64,
}

impl LowPass {
    fn apply(&mut self, value: f64, alpha: f64) -> f64 {
        self.stored = match self.raw {
            Some(_) => alpha * value + (1.0 - alpha) * self.stored,
            None => value,
        };
        self.raw = Some(value);
        self.stored
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct OneEuro {
    x: LowPass,
    dx: LowPass,
}

fn alpha(cutoff: f64, frequency: f64) -> f64 {
    let te = 1.0 / frequency;
    let tau = 1.0 / (2.0 * std::f64::consts::PI * cutoff);
    1.0 / (1.0 + tau / te)
}

impl OneEuro {
    fn apply(&mut self, value: f64, value_scale: f64, frequency: f64) -> f64 {
        let dvalue = self
            .x
            .raw
            .map_or(0.0, |last| (value - last) * value_scale * frequency);
        let edvalue = self.dx.apply(dvalue, alpha(DERIVATIVE_CUTOFF, frequency));
        let cutoff = MIN_CUTOFF + BETA * edvalue.abs();
        self.x.apply(value, alpha(cutoff, frequency))
    }
}

/// The filter state of one face.
#[derive(Debug, Clone, Default)]
pub struct LandmarkSmoother {
    filters: Vec<[OneEuro; 3]>,
    last_time_us: Option<i64>,
    frequency: Option<f64>,
}

impl LandmarkSmoother {
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Smooths `landmarks` (normalised coordinates of a `width x height` frame) seen at
    /// `time_us` microseconds, in place.
    pub fn apply(&mut self, landmarks: &mut [[f32; 3]], time_us: i64, width: u32, height: u32) {
        // A sample whose time does not advance passes through untouched.
        if let Some(last) = self.last_time_us {
            if last >= time_us {
                return;
            }
            self.frequency = Some(1e6 / (time_us - last) as f64);
        }
        self.last_time_us = Some(time_us);
        let frequency = self.frequency.unwrap_or(DEFAULT_FREQUENCY);
        if self.filters.len() != landmarks.len() {
            self.filters = vec![[OneEuro::default(); 3]; landmarks.len()];
        }
        let (w, h) = (width as f64, height as f64);
        let scales = [w, h, w];
        // The speed is relative to the face's size: the mean of its box's sides, pixels.
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in landmarks.iter() {
            x0 = x0.min(p[0] as f64 * w);
            x1 = x1.max(p[0] as f64 * w);
            y0 = y0.min(p[1] as f64 * h);
            y1 = y1.max(p[1] as f64 * h);
        }
        let object_scale = ((x1 - x0) + (y1 - y0)) / 2.0;
        if object_scale.is_nan() || object_scale < 1e-6 {
            return;
        }
        let value_scale = 1.0 / object_scale;
        for (p, filters) in landmarks.iter_mut().zip(&mut self.filters) {
            for k in 0..3 {
                let value = p[k] as f64 * scales[k];
                p[k] = (filters[k].apply(value, value_scale, frequency) / scales[k]) as f32;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_still_face_stays_and_a_step_is_followed_with_lag() {
        let mut s = LandmarkSmoother::default();
        let face = |dx: f32| vec![[0.4 + dx, 0.4, 0.0], [0.6 + dx, 0.6, 0.01]];
        for k in 0..5 {
            let mut f = face(0.0);
            s.apply(&mut f, k * 33_333, 640, 480);
            assert!((f[0][0] - 0.4).abs() < 1e-6);
        }
        let mut f = face(0.05);
        s.apply(&mut f, 5 * 33_333, 640, 480);
        assert!(f[0][0] > 0.4 && f[0][0] < 0.45, "{}", f[0][0]);
    }
}
