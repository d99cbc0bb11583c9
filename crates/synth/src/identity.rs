//! Subject identities: each synthetic subject's template is the base template under a
//! smooth, seeded deformation (a few low-frequency displacement fields of a few mm plus a
//! small anisotropic scale), so that models can be tested on templates they never saw.

use hava_rng::SplitMix64;

/// A smooth deformation of `base`: `amplitude_mm` is the typical (RMS) displacement.
/// `units_per_mm` converts to mesh units. Same seed and subject, same shape.
pub fn identity_template(
    base: &[[f32; 3]],
    amplitude_mm: f64,
    units_per_mm: f64,
    seed: u64,
    subject: usize,
) -> Vec<[f32; 3]> {
    if base.is_empty() || amplitude_mm == 0.0 {
        return base.to_vec();
    }
    let mut rng = SplitMix64::derive(seed, "identity", subject as u64);
    let n = base.len() as f64;
    let mut centre = [0.0f64; 3];
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in base {
        for c in 0..3 {
            let x = f64::from(p[c]);
            centre[c] += x / n;
            lo[c] = lo[c].min(x);
            hi[c] = hi[c].max(x);
        }
    }
    let size = (0..3).map(|c| hi[c] - lo[c]).fold(0.0, f64::max).max(1e-9);
    // Plane waves of 0.3-1.2 cycles across the head: smooth at the scale of a lip or eyelid.
    let fields: Vec<([f64; 3], [f64; 3], f64)> = (0..6)
        .map(|_| {
            let dir = [rng.normal(), rng.normal(), rng.normal()];
            let norm = (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2])
                .sqrt()
                .max(1e-9);
            let cycles = rng.range(0.3, 1.2);
            let k = dir.map(|d| d / norm * std::f64::consts::TAU * cycles / size);
            let disp = [rng.normal(), rng.normal(), rng.normal()]
                .map(|d| d * amplitude_mm * units_per_mm / 6f64.sqrt());
            (k, disp, rng.range(0.0, std::f64::consts::TAU))
        })
        .collect();
    let scale: [f64; 3] = std::array::from_fn(|_| 1.0 + 0.02 * rng.normal().clamp(-2.0, 2.0));
    base.iter()
        .map(|p| {
            let q: [f64; 3] = std::array::from_fn(|c| f64::from(p[c]) - centre[c]);
            let mut out: [f64; 3] = std::array::from_fn(|c| centre[c] + q[c] * scale[c]);
            for (k, disp, phase) in &fields {
                let s = (k[0] * q[0] + k[1] * q[1] + k[2] * q[2] + phase).sin()
                    * std::f64::consts::SQRT_2;
                for c in 0..3 {
                    out[c] += disp[c] * s;
                }
            }
            out.map(|x| x as f32)
        })
        .collect()
}
