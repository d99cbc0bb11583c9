//! Non-lip motion driven by prosody and chance, all seeded: blinks, brow motion that follows
//! pitch and accents, and a head pose track that nods at energy peaks of stressed vowels
//! over a slow drift.

use hava_pose::{Boundary, GaussianSmoothing, PoseTrack};

use crate::error::Result;
use crate::viseme::Segment;
use hava_rng::SplitMix64;

/// Loudness per frame: RMS in dB (re full scale, floored at -80) over a 30 ms window
/// centred on each frame.
pub fn frame_energy_db(samples: &[i16], sample_rate: u32, fps: f64, frames: usize) -> Vec<f64> {
    let half = (0.015 * f64::from(sample_rate)) as isize;
    (0..frames)
        .map(|i| {
            let centre = (i as f64 / fps * f64::from(sample_rate)) as isize;
            let (a, b) = (
                (centre - half).max(0) as usize,
                ((centre + half).max(0) as usize).min(samples.len()),
            );
            if b <= a {
                return -80.0;
            }
            let ms: f64 = samples[a..b]
                .iter()
                .map(|&s| (f64::from(s) / 32768.0).powi(2))
                .sum::<f64>()
                / (b - a) as f64;
            (10.0 * ms.max(1e-8).log10()).max(-80.0)
        })
        .collect()
}

/// Fundamental frequency per frame (Hz) by normalised autocorrelation over 60-400 Hz on a
/// 40 ms window, `None` where unvoiced or silent.
pub fn frame_pitch_hz(
    samples: &[i16],
    sample_rate: u32,
    fps: f64,
    frames: usize,
) -> Vec<Option<f64>> {
    // Decimate by 2 (average pairs): pitch needs no more bandwidth, and it halves the cost.
    let x: Vec<f64> = samples
        .chunks(2)
        .map(|c| c.iter().map(|&s| f64::from(s)).sum::<f64>() / c.len() as f64)
        .collect();
    let sr = f64::from(sample_rate) / 2.0;
    let win = (0.04 * sr) as usize;
    let (min_lag, max_lag) = ((sr / 400.0) as usize, (sr / 60.0) as usize);
    (0..frames)
        .map(|i| {
            let start = ((i as f64 / fps) * sr) as isize - (win / 2) as isize;
            if start < 0 || start as usize + win + max_lag > x.len() {
                return None;
            }
            let seg = &x[start as usize..start as usize + win + max_lag];
            let e0: f64 = seg[..win].iter().map(|v| v * v).sum();
            if e0 < 1e5 * win as f64 {
                return None; // quieter than about -50 dBFS
            }
            let mut best = (0.0, 0usize);
            for lag in min_lag..=max_lag {
                let (mut c, mut e1) = (0.0, 0.0);
                for k in 0..win {
                    c += seg[k] * seg[k + lag];
                    e1 += seg[k + lag] * seg[k + lag];
                }
                let r = c / (e0 * e1).sqrt().max(1e-9);
                if r > best.0 {
                    best = (r, lag);
                }
            }
            (best.0 > 0.6).then(|| sr / best.1 as f64)
        })
        .collect()
}

/// Blink closure per frame: blinks at random intervals of 2-6 s, each ~150 ms (fast close,
/// slower open).
pub fn blinks(rng: &mut SplitMix64, fps: f64, frames: usize) -> Vec<f64> {
    let mut out = vec![0.0; frames];
    let duration = frames as f64 / fps;
    let mut t = rng.range(0.3, 3.0);
    while t < duration {
        let close = rng.range(0.05, 0.07);
        let hold = rng.range(0.0, 0.03);
        let open = rng.range(0.07, 0.10);
        let depth = rng.range(0.85, 1.0);
        for (i, o) in out.iter_mut().enumerate() {
            let dt = i as f64 / fps - t;
            let v = if dt < 0.0 || dt > close + hold + open {
                0.0
            } else if dt < close {
                (dt / close * std::f64::consts::FRAC_PI_2).sin()
            } else if dt < close + hold {
                1.0
            } else {
                0.5 * (1.0 + ((dt - close - hold) / open * std::f64::consts::PI).cos())
            };
            *o = f64::max(*o, depth * v);
        }
        t += close + hold + open + rng.range(2.0, 6.0);
    }
    out
}

/// Accents: (time s, prominence 0..1) at the loudest vowels that stand out from their
/// sentence, at least 350 ms apart.
pub fn accents(segments: &[Segment], energy_db: &[f64], fps: f64) -> Vec<(f64, f64)> {
    let voiced: Vec<f64> = energy_db.iter().copied().filter(|&e| e > -50.0).collect();
    if voiced.is_empty() {
        return Vec::new();
    }
    let mean = voiced.iter().sum::<f64>() / voiced.len() as f64;
    let sd = (voiced.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / voiced.len() as f64)
        .sqrt()
        .max(1.0);
    let mut peaks: Vec<(f64, f64)> = segments
        .iter()
        .filter(|s| s.class.is_vowel())
        .filter_map(|s| {
            let (a, b) = (
                (s.start_s * fps) as usize,
                ((s.end_s * fps).ceil() as usize).min(energy_db.len()),
            );
            let (k, e) = (a..b)
                .map(|k| (k, energy_db[k]))
                .max_by(|x, y| x.1.total_cmp(&y.1))?;
            let z = (e - mean) / sd;
            // Longer vowels are more likely stressed: weight by duration.
            let prominence = (z * 0.6 + (s.end_s - s.start_s) * 4.0 - 0.4).clamp(0.0, 1.0);
            (prominence > 0.25).then_some((k as f64 / fps, prominence))
        })
        .collect();
    peaks.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut chosen: Vec<(f64, f64)> = Vec::new();
    for p in peaks {
        if chosen.iter().all(|c| (c.0 - p.0).abs() >= 0.35) {
            chosen.push(p);
        }
    }
    chosen.sort_by(|a, b| a.0.total_cmp(&b.0));
    chosen
}

fn bump(t: f64, centre: f64, sigma: f64) -> f64 {
    (-0.5 * ((t - centre) / sigma).powi(2)).exp()
}

/// Seconds from an accent to the top of its nod.
const NOD_PEAK_S: f64 = 0.25;

/// A nod's course `since` seconds after its onset: 0 before, rising smoothly (zero slope at
/// the onset) to 1 at [`NOD_PEAK_S`], back to 10% by about 0.7 s (a gamma-shaped impulse
/// response, `x^2 e^{2(1-x)}` with `x = since / NOD_PEAK_S`).
fn nod_response(since: f64) -> f64 {
    if since <= 0.0 {
        return 0.0;
    }
    let x = since / NOD_PEAK_S;
    x * x * (2.0 * (1.0 - x)).exp()
}

/// Brow raise per frame: follows pitch above the speaker's median (smoothed) plus a raise
/// on some accents; small, in about -0.2..1.
pub fn brows(
    rng: &mut SplitMix64,
    pitch: &[Option<f64>],
    accents: &[(f64, f64)],
    fps: f64,
) -> Vec<f64> {
    let mut voiced: Vec<f64> = pitch.iter().flatten().copied().collect();
    voiced.sort_by(f64::total_cmp);
    let median = voiced.get(voiced.len() / 2).copied().unwrap_or(120.0);
    let gain = rng.range(0.6, 1.2);
    let raw: Vec<f64> = pitch
        .iter()
        .map(|p| p.map_or(0.0, |f| (gain * (f / median).log2() * 2.0).clamp(-0.3, 0.7)))
        .collect();
    let mut accent_raise: Vec<(f64, f64)> = Vec::new();
    for &(t, p) in accents {
        let (raise, amount) = (rng.uniform() < 0.5, rng.range(0.3, 0.6));
        if raise {
            accent_raise.push((t, p * amount));
        }
    }
    let smoothing = GaussianSmoothing::new(4.0, 25, Boundary::Nearest).expect("valid constants");
    let smoothed =
        smoothing.smooth_vectors(&raw.iter().map(|&r| [r, 0.0, 0.0]).collect::<Vec<_>>());
    smoothed
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let t = i as f64 / fps;
            let accent: f64 = accent_raise
                .iter()
                .map(|&(c, a)| a * bump(t, c, 0.12))
                .sum();
            (s[0] + accent).clamp(-0.3, 1.0)
        })
        .collect()
}

/// Head pose (rotation vectors, radians, relative to the first frame): a nod at each accent
/// (down then back, ~1-2.5 degrees with prominence), slow random drift of about a degree
/// per axis, a small lift with loudness; smoothed.
///
/// Each nod *follows* its accent ([`nod_response`]: it starts at the stressed vowel's energy
/// peak and peaks 0.25 s later), as listeners' heads do, so a causal pose network that has
/// heard the accent can predict the nod; the drift, which nothing in the audio predicts, is
/// kept smaller than the nods.
pub fn head_pose(
    rng: &mut SplitMix64,
    accents: &[(f64, f64)],
    energy_db: &[f64],
    fps: f64,
) -> Result<PoseTrack> {
    let frames = energy_db.len().max(1);
    let deg = std::f64::consts::PI / 180.0;
    let drift: Vec<[(f64, f64, f64); 3]> = [0.5, 0.8, 0.35]
        .iter()
        .map(|&amp| {
            std::array::from_fn(|_| {
                (
                    amp * rng.range(0.3, 1.0) * deg,
                    rng.range(0.05, 0.35),
                    rng.range(0.0, std::f64::consts::TAU),
                )
            })
        })
        .collect();
    let nod_gain = rng.range(1.0, 2.5) * deg;
    let lift_gain = rng.range(0.02, 0.05) * deg;
    let nods: Vec<(f64, f64, f64)> = accents
        .iter()
        .map(|&(t, p)| (t + rng.range(0.0, 0.08), p * nod_gain, rng.range(-0.4, 0.4)))
        .collect();
    let raw: Vec<[f64; 3]> = (0..frames)
        .map(|i| {
            let t = i as f64 / fps;
            let mut r = [0.0; 3];
            for (axis, comps) in drift.iter().enumerate() {
                r[axis] = comps
                    .iter()
                    .map(|&(a, f, ph)| a * (std::f64::consts::TAU * f * t + ph).sin())
                    .sum::<f64>()
                    / 3.0_f64.sqrt();
            }
            for &(c, a, yaw_share) in &nods {
                let b = nod_response(t - c);
                r[0] += a * b; // +x pitches the face down (nod)
                r[1] += a * yaw_share * b;
            }
            r[0] -= lift_gain * (energy_db[i.min(energy_db.len() - 1)] + 40.0).max(0.0);
            r
        })
        .collect();
    let track = PoseTrack::new(raw, fps)?;
    let smoothing = GaussianSmoothing::new(2.0, 13, Boundary::Nearest)?;
    Ok(track.smoothed(&smoothing).relative_to_first())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_nod_follows_its_accent_and_never_anticipates_it() {
        let fps = 60.0;
        let energy = vec![-30.0; 180];
        // Same seed: the drift and lift are identical, so the difference is the nod alone.
        let still = head_pose(&mut SplitMix64::seeded(7), &[], &energy, fps).unwrap();
        let nodding = head_pose(&mut SplitMix64::seeded(7), &[(1.0, 1.0)], &energy, fps).unwrap();
        let pitch: Vec<f64> = still
            .rotvecs()
            .iter()
            .zip(nodding.rotvecs())
            .map(|(a, b)| b[0] - a[0])
            .collect();
        // The smoothing window (13 frames) lets the nod's onset spread 6 frames earlier, not
        // more; the nod's delay after the accent (up to 80 ms) only moves it later.
        let before = &pitch[..60 - 6];
        assert!(before.iter().all(|d| d.abs() < 1e-12), "{before:?}");
        let (peak, top) = pitch
            .iter()
            .enumerate()
            .fold((0, 0.0f64), |m, (i, &d)| if d > m.1 { (i, d) } else { m });
        let peak_s = peak as f64 / fps;
        assert!(
            (1.0 + NOD_PEAK_S - 0.02..=1.0 + NOD_PEAK_S + 0.1).contains(&peak_s),
            "peak at {peak_s} s"
        );
        assert!(
            (0.9f64.to_radians()..2.6f64.to_radians()).contains(&top),
            "nod of {} deg",
            top.to_degrees()
        );
        // Mostly gone 0.8 s after the peak.
        assert!(pitch[peak + 48] < 0.15 * top, "{}", pitch[peak + 48]);
    }
}
