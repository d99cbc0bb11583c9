//! A PCA basis for morph targets: orthonormal directions in vertex space (3N values) such
//! that every frame, projected on the first `k` of them, is within a given distance of the
//! original at EVERY vertex, with `k` as small as possible (capped).
//!
//! The frames are offsets from the template, T x 3N with T up to ~36000 and N up to ~23000:
//! far too large to hold, and the Gram (T x T) and covariance (3N x 3N) matrices are too large
//! as well. So the basis comes from randomized subspace iteration over streamed frames
//! (Halko, Martinsson & Tropp 2011, algorithm 4.4 in vertex space): start from `l = cap +
//! oversampling` random orthonormal directions `V`, and each pass accumulates
//! `Z = sum_t x_t (x_t . V)` (that is `X^T X V`, one frame at a time) and re-orthonormalises;
//! the last pass's `V^T X^T X V` gives the Rayleigh-Ritz rotation to principal directions in
//! order of captured energy. Memory is `O(l * 3N)` per thread, independent of T. For long
//! animations the passes run over at most `max_fit_frames` evenly spaced frames; the
//! subspace of face motion is well sampled by a few thousand frames.
//!
//! The error is then measured, not estimated: one pass over ALL frames projects each frame
//! on the basis (orthogonal projection) and records, for every `k` from 0 to the cap, the largest per-vertex
//! Euclidean distance between the frame and its `k`-component reconstruction. `k` is the
//! smallest count meeting the target; the reported error is exact for the returned basis
//! and coefficients (up to float32 rounding).

use hava_rng::SplitMix64;

use crate::error::{ExportError, Result};
use crate::threads::thread_count;

/// Tuning of [`fit`]. `max_error` is in the data's units.
#[derive(Debug, Clone, PartialEq)]
pub struct PcaOptions {
    /// Largest allowed per-vertex distance between a frame and its reconstruction.
    pub max_error: f64,
    /// Most components to use (three.js packs morph targets into one uniform array: keep it
    /// at 64 or below for the web).
    pub max_components: usize,
    /// Extra directions carried through the iteration beyond the cap; they make the leading
    /// directions converge faster.
    pub oversampling: usize,
    /// Passes of subspace iteration over the fitting frames (at least 1).
    pub iterations: usize,
    /// At most this many evenly spaced frames are used for the iteration (all frames are used
    /// for the error check).
    pub max_fit_frames: usize,
    /// Seed of the random starting directions (the result is deterministic for a given seed
    /// and thread count).
    pub seed: u64,
    /// Worker threads; 0 uses the machine's parallelism.
    pub threads: usize,
}

impl Default for PcaOptions {
    fn default() -> Self {
        Self {
            max_error: 1e-4,
            max_components: 64,
            oversampling: 16,
            iterations: 5,
            max_fit_frames: 4096,
            seed: 0x6861_7661,
            threads: 0,
        }
    }
}

/// A fitted basis and every frame's coefficients on it.
#[derive(Debug, Clone, PartialEq)]
pub struct PcaBasis {
    /// Values per frame (3 per vertex).
    pub dim: usize,
    /// Number of components `k`.
    pub count: usize,
    /// `k` orthonormal rows of `dim` values, in order of captured energy.
    pub components: Vec<f32>,
    /// `frames x k` coefficients, row-major: frame `t` is approximated by
    /// `sum_j coefficients[t * k + j] * components[j]`.
    pub coefficients: Vec<f32>,
    /// Largest per-vertex distance over all frames with `k` components.
    pub max_error: f64,
    /// Entry `j`: the largest per-vertex distance with the first `j` components, for `j`
    /// from 0 (no components: the largest offset) to the cap.
    pub max_error_by_count: Vec<f64>,
    /// Whether `max_error <= options.max_error`; false when the cap stopped it.
    pub target_met: bool,
    /// Frames the subspace iteration ran over.
    pub fit_frames: usize,
}

/// A frame reader: fills the slice (`dim` values) with frame `t`.
pub type ReadFrame<'a> = dyn Fn(usize, &mut [f32]) -> Result<()> + Sync + 'a;

/// Fits a basis to `frame_count` frames of `dim` values each (a multiple of 3) read by
/// `read`. See the module docs.
pub fn fit(
    frame_count: usize,
    dim: usize,
    read: &ReadFrame,
    options: &PcaOptions,
) -> Result<PcaBasis> {
    if frame_count == 0 || dim == 0 || !dim.is_multiple_of(3) {
        return Err(ExportError::InvalidAnimation(format!(
            "PCA needs at least one frame of whole vertices, got {frame_count} frames of {dim} values"
        )));
    }
    if !(options.max_error.is_finite() && options.max_error >= 0.0) {
        return Err(ExportError::InvalidAnimation(format!(
            "PCA error target {} must be finite and >= 0",
            options.max_error
        )));
    }
    let cap = options.max_components.min(dim);
    let fit_indices = fit_frame_indices(frame_count, options.max_fit_frames.max(1));
    let basis = if cap == 0 {
        Vec::new()
    } else {
        let width = (cap + options.oversampling).min(dim);
        subspace_iteration(&fit_indices, dim, width, read, options)?
    };
    let (by_count, coefficients) = measure(frame_count, dim, cap, &basis, read, options)?;
    let target_sq = options.max_error * options.max_error;
    let (count, target_met) = match by_count.iter().position(|&e| e <= target_sq) {
        Some(k) => (k, true),
        None => {
            let best = (0..by_count.len())
                .min_by(|&a, &b| by_count[a].total_cmp(&by_count[b]))
                .unwrap_or(0);
            (best, false)
        }
    };
    let coefficients = coefficients
        .chunks_exact(cap.max(1))
        .take(frame_count)
        .flat_map(|c| c[..count.min(c.len())].to_vec())
        .collect::<Vec<f32>>();
    let coefficients = if count == 0 { Vec::new() } else { coefficients };
    Ok(PcaBasis {
        dim,
        count,
        components: basis[..count * dim].to_vec(),
        coefficients,
        max_error: by_count[count].sqrt(),
        max_error_by_count: by_count.iter().map(|e| e.sqrt()).collect(),
        target_met,
        fit_frames: fit_indices.len(),
    })
}

/// All frames, or `limit` evenly spaced ones.
fn fit_frame_indices(frames: usize, limit: usize) -> Vec<usize> {
    if frames <= limit {
        (0..frames).collect()
    } else {
        (0..limit).map(|j| j * frames / limit).collect()
    }
}

/// `width` orthonormal directions (rows of `dim` f32 values) spanning the data's leading
/// subspace, rotated to Ritz vectors in decreasing order of energy.
fn subspace_iteration(
    indices: &[usize],
    dim: usize,
    width: usize,
    read: &ReadFrame,
    options: &PcaOptions,
) -> Result<Vec<f32>> {
    let mut rng = SplitMix64::new(options.seed);
    let mut v: Vec<f64> = (0..width * dim).map(|_| rng.range(-1.0, 1.0)).collect();
    orthonormalise_rows(&mut v, width, dim, &mut rng);
    let passes = options.iterations.max(1);
    for pass in 0..passes {
        let v32: Vec<f32> = v.iter().map(|&x| x as f32).collect();
        let z = accumulate_gram_product(indices, dim, width, &v32, read, options.threads)?;
        if pass + 1 < passes {
            v = z;
            orthonormalise_rows(&mut v, width, dim, &mut rng);
            continue;
        }
        // Rayleigh-Ritz: M = V^T X^T X V = V . Z (symmetric up to rounding).
        let mut m = vec![0f64; width * width];
        for i in 0..width {
            for j in 0..width {
                m[i * width + j] = dot64(&v[i * dim..(i + 1) * dim], &z[j * dim..(j + 1) * dim]);
            }
        }
        for i in 0..width {
            for j in 0..i {
                let s = 0.5 * (m[i * width + j] + m[j * width + i]);
                m[i * width + j] = s;
                m[j * width + i] = s;
            }
        }
        let (values, vectors) = symmetric_eigen(m, width);
        let mut order: Vec<usize> = (0..width).collect();
        order.sort_by(|&a, &b| values[b].total_cmp(&values[a]));
        let mut ritz = vec![0f64; width * dim];
        for (r, &e) in order.iter().enumerate() {
            let row = &mut ritz[r * dim..(r + 1) * dim];
            for j in 0..width {
                let u = vectors[j * width + e];
                for (o, x) in row.iter_mut().zip(&v[j * dim..(j + 1) * dim]) {
                    *o += u * x;
                }
            }
        }
        // Re-orthonormalise against rounding; the order (by energy) is kept.
        orthonormalise_rows(&mut ritz, width, dim, &mut rng);
        v = ritz;
    }
    Ok(v.iter().map(|&x| x as f32).collect())
}

/// Frames processed together, so each pass streams the basis through the cache once per
/// batch rather than once per frame (the passes are memory-bound otherwise).
const BATCH: usize = 16;
/// Values (a multiple of 3: whole vertices) per cache tile of a row.
const TILE: usize = 768;

/// `Z = X^T X V` over the frames `indices`, as `width` rows of `dim` values: row `j` is
/// `sum_t (v_j . x_t) x_t`. Frames are split across threads, each with its own accumulator.
fn accumulate_gram_product(
    indices: &[usize],
    dim: usize,
    width: usize,
    v: &[f32],
    read: &ReadFrame,
    threads: usize,
) -> Result<Vec<f64>> {
    let threads = thread_count(threads, indices.len());
    let chunk = indices.len().div_ceil(threads);
    let partials: Vec<Result<Vec<f32>>> = std::thread::scope(|scope| {
        let handles: Vec<_> = indices
            .chunks(chunk)
            .map(|mine| {
                scope.spawn(move || {
                    let mut z = vec![0f32; width * dim];
                    let mut xs = vec![0f32; BATCH * dim];
                    let mut r = vec![0f32; width * BATCH];
                    for batch in mine.chunks(BATCH) {
                        for (b, &t) in batch.iter().enumerate() {
                            read(t, &mut xs[b * dim..(b + 1) * dim])?;
                        }
                        let xs = &xs[..batch.len() * dim];
                        project_batch(v, width, xs, dim, &mut r);
                        accumulate_batch(&mut z, width, xs, dim, &r);
                    }
                    Ok(z)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("PCA worker panicked"))
            .collect()
    });
    let mut total = vec![0f64; width * dim];
    for partial in partials {
        for (t, p) in total.iter_mut().zip(partial?) {
            *t += f64::from(p);
        }
    }
    Ok(total)
}

/// `out[j * B + b] = rows_j . xs_b` for `count` rows and the `B = xs.len() / dim` frames in
/// `xs`, tile by tile.
fn project_batch(rows: &[f32], count: usize, xs: &[f32], dim: usize, out: &mut [f32]) {
    let frames = xs.len() / dim;
    out[..count * frames].fill(0.0);
    for start in (0..dim).step_by(TILE) {
        let end = (start + TILE).min(dim);
        for j in 0..count {
            let row = &rows[j * dim + start..j * dim + end];
            for b in 0..frames {
                out[j * frames + b] += dot(row, &xs[b * dim + start..b * dim + end]);
            }
        }
    }
}

/// `z_j += sum_b coefficients[j * B + b] xs_b`, tile by tile.
fn accumulate_batch(z: &mut [f32], count: usize, xs: &[f32], dim: usize, coefficients: &[f32]) {
    let frames = xs.len() / dim;
    for start in (0..dim).step_by(TILE) {
        let end = (start + TILE).min(dim);
        for j in 0..count {
            let row = &mut z[j * dim + start..j * dim + end];
            for b in 0..frames {
                axpy(
                    row,
                    coefficients[j * frames + b],
                    &xs[b * dim + start..b * dim + end],
                );
            }
        }
    }
}

/// One pass over all frames: coefficients on the first `cap` rows of `basis` (frames x
/// cap, orthogonal projections) and, for each count `k` in `0..=cap`, the largest squared
/// per-vertex residual of `x - sum_{j<k} c_j b_j`. The per-vertex maximum splits over
/// vertex tiles, so each batch of frames is measured tile by tile with the basis tile in
/// cache.
fn measure(
    frames: usize,
    dim: usize,
    cap: usize,
    basis: &[f32],
    read: &ReadFrame,
    options: &PcaOptions,
) -> Result<(Vec<f64>, Vec<f32>)> {
    let threads = thread_count(options.threads, frames);
    let chunk = frames.div_ceil(threads);
    let mut coefficients = vec![0f32; frames * cap];
    let mut dummy = vec![0f32; frames];
    let coefficient_chunks: Vec<&mut [f32]> = if cap == 0 {
        dummy.chunks_mut(chunk).collect()
    } else {
        coefficients.chunks_mut(chunk * cap).collect()
    };
    let partials: Vec<Result<Vec<f64>>> = std::thread::scope(|scope| {
        let handles: Vec<_> = coefficient_chunks
            .into_iter()
            .enumerate()
            .map(|(c, out)| {
                scope.spawn(move || {
                    let mut worst = vec![0f32; cap + 1];
                    let mut xs = vec![0f32; BATCH * dim];
                    let mut projections = vec![0f32; cap * BATCH];
                    let mut residual = [0f32; TILE];
                    let mine = c * chunk..((c + 1) * chunk).min(frames);
                    for first in mine.clone().step_by(BATCH) {
                        let count = BATCH.min(mine.end - first);
                        for b in 0..count {
                            read(first + b, &mut xs[b * dim..(b + 1) * dim])?;
                        }
                        let xs = &xs[..count * dim];
                        project_batch(basis, cap, xs, dim, &mut projections);
                        for b in 0..count {
                            let row = (first - mine.start + b) * cap;
                            for j in 0..cap {
                                out[row + j] = projections[j * count + b];
                            }
                        }
                        for start in (0..dim).step_by(TILE) {
                            let end = (start + TILE).min(dim);
                            let residual = &mut residual[..end - start];
                            for b in 0..count {
                                residual.copy_from_slice(&xs[b * dim + start..b * dim + end]);
                                worst[0] = worst[0].max(max_vertex_norm_sq(residual));
                                for j in 0..cap {
                                    let coefficient = projections[j * count + b];
                                    axpy(
                                        residual,
                                        -coefficient,
                                        &basis[j * dim + start..j * dim + end],
                                    );
                                    worst[j + 1] = worst[j + 1].max(max_vertex_norm_sq(residual));
                                }
                            }
                        }
                    }
                    Ok(worst.into_iter().map(f64::from).collect())
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("PCA worker panicked"))
            .collect()
    });
    let mut worst = vec![0f64; cap + 1];
    for partial in partials {
        for (w, p) in worst.iter_mut().zip(partial?) {
            *w = w.max(p);
        }
    }
    Ok((worst, coefficients))
}

/// Eight independent sums so the compiler vectorises the loop.
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut sums = [0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            sums[k] += x[k] * y[k];
        }
    }
    sums.iter().sum::<f32>() + tail
}

fn dot64(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `y += a x`.
fn axpy(y: &mut [f32], a: f32, x: &[f32]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

fn max_vertex_norm_sq(values: &[f32]) -> f32 {
    values
        .chunks_exact(3)
        .map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        .fold(0.0, f32::max)
}

/// Gram-Schmidt with re-orthogonalisation on the rows, in order; a row that is (numerically)
/// in the span of the previous ones is replaced by a random direction.
fn orthonormalise_rows(rows: &mut [f64], count: usize, dim: usize, rng: &mut SplitMix64) {
    for i in 0..count {
        let (done, rest) = rows.split_at_mut(i * dim);
        let row = &mut rest[..dim];
        for _attempt in 0..8 {
            let before = dot64(row, row).sqrt();
            for _ in 0..2 {
                for j in 0..i {
                    let previous = &done[j * dim..(j + 1) * dim];
                    let p = dot64(previous, row);
                    for (r, q) in row.iter_mut().zip(previous) {
                        *r -= p * q;
                    }
                }
            }
            let after = dot64(row, row).sqrt();
            if after > 1e-12 * before && after > f64::MIN_POSITIVE {
                row.iter_mut().for_each(|r| *r /= after);
                break;
            }
            row.iter_mut().for_each(|r| *r = rng.range(-1.0, 1.0));
        }
    }
}

/// Eigenvalues and eigenvectors of a symmetric `n x n` matrix (row-major) by cyclic Jacobi
/// rotations: accurate and simple for the small matrices here (n <= ~100). Returns the
/// eigenvalues and the eigenvectors as the columns of a row-major matrix.
fn symmetric_eigen(mut a: Vec<f64>, n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut v = vec![0f64; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    let total: f64 = a.iter().map(|x| x * x).sum();
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * n + j] * a[i * n + j])
            .sum();
        if off <= 1e-30 * total || off == 0.0 {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p * n + q];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[k * n + p], a[k * n + q]);
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p * n + k], a[q * n + k]);
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k * n + p], v[k * n + q]);
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    ((0..n).map(|i| a[i * n + i]).collect(), v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobi_diagonalises_a_symmetric_matrix() {
        let n = 6;
        let mut rng = SplitMix64::new(3);
        let b: Vec<f64> = (0..n * n).map(|_| rng.range(-1.0, 1.0)).collect();
        // A = B B^T is symmetric positive semi-definite.
        let mut a = vec![0f64; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..n).map(|k| b[i * n + k] * b[j * n + k]).sum();
            }
        }
        let (values, vectors) = symmetric_eigen(a.clone(), n);
        for e in 0..n {
            for i in 0..n {
                let av: f64 = (0..n).map(|k| a[i * n + k] * vectors[k * n + e]).sum();
                assert!((av - values[e] * vectors[i * n + e]).abs() < 1e-10);
            }
        }
    }

    /// Frames that are exact combinations of `rank` fixed directions need exactly `rank`
    /// components for a zero error target, and the reconstruction from the returned basis and
    /// coefficients is within the reported error.
    #[test]
    fn low_rank_frames_need_exactly_their_rank() {
        let (frames, dim, rank) = (90, 60, 4);
        let mut rng = SplitMix64::new(11);
        let directions: Vec<f64> = (0..rank * dim).map(|_| rng.range(-1.0, 1.0)).collect();
        let weights: Vec<f64> = (0..frames * rank).map(|_| rng.range(-1.0, 1.0)).collect();
        let data: Vec<f32> = (0..frames)
            .flat_map(|t| {
                let (directions, weights) = (&directions, &weights);
                (0..dim).map(move |d| {
                    (0..rank)
                        .map(|r| weights[t * rank + r] * directions[r * dim + d])
                        .sum::<f64>() as f32
                })
            })
            .collect();
        let read = |t: usize, out: &mut [f32]| {
            out.copy_from_slice(&data[t * dim..(t + 1) * dim]);
            Ok(())
        };
        let options = PcaOptions {
            max_error: 1e-5,
            max_components: 10,
            ..PcaOptions::default()
        };
        let basis = fit(frames, dim, &read, &options).unwrap();
        assert_eq!(basis.count, rank);
        assert!(basis.target_met);
        assert!(basis.max_error_by_count[rank - 1] > 1e-3);
        let mut worst = 0f64;
        for t in 0..frames {
            for v in 0..dim / 3 {
                let mut e = 0f64;
                for a in 0..3 {
                    let d = v * 3 + a;
                    let r: f64 = (0..rank)
                        .map(|j| {
                            f64::from(basis.coefficients[t * rank + j])
                                * f64::from(basis.components[j * dim + d])
                        })
                        .sum();
                    e += (r - f64::from(data[t * dim + d])).powi(2);
                }
                worst = worst.max(e.sqrt());
            }
        }
        assert!(
            worst <= basis.max_error + 1e-6,
            "{worst} vs {}",
            basis.max_error
        );
    }

    #[test]
    fn the_cap_is_reported_when_it_stops_the_target() {
        let (frames, dim) = (40, 30);
        let mut rng = SplitMix64::new(5);
        let data: Vec<f32> = (0..frames * dim)
            .map(|_| rng.range(-1.0, 1.0) as f32)
            .collect();
        let read = |t: usize, out: &mut [f32]| {
            out.copy_from_slice(&data[t * dim..(t + 1) * dim]);
            Ok(())
        };
        let options = PcaOptions {
            max_error: 1e-6,
            max_components: 3,
            ..PcaOptions::default()
        };
        let basis = fit(frames, dim, &read, &options).unwrap();
        assert!(!basis.target_met);
        // Short of the target, the count with the smallest error wins (the per-vertex
        // maximum need not fall with every component).
        assert_eq!(basis.max_error_by_count.len(), 4);
        let best = basis
            .max_error_by_count
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        assert_eq!(basis.max_error, best);
        assert_eq!(basis.max_error_by_count[basis.count], best);
        assert!(basis.count >= 1 && best > 1e-6);
    }
}
