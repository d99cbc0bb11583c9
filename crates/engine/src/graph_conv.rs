//! The fused GraphConv layer: for every vertex `i`
//!
//! `y_i = leaky(x_i W_self + (sum_{j in N(i)} x_j) W_nbr + c_i + b0 + deg_i b1)`
//!
//! in one pass over the vertices, instead of a neighbour-sum pass, a GEMM (which packs
//! the whole `N x 2K` left-hand side every call) and an epilogue pass. Vertices go in
//! blocks of a few rows: the block's neighbour sums land in a small buffer that stays in
//! L1, the block's rows of `x` are read in place, the weights (`2K x H`, 32 KiB at
//! K = H = 64) stay in L1 across blocks, and the bias, degree term and LeakyReLU are
//! applied to the accumulators before the one store. `x` therefore needs only its own `K`
//! columns (no `[x | S x]` buffer), which halves the activation memory a layer streams.
//!
//! The microkernels are `std::arch` intrinsics for AVX-512F (6 rows x 64 columns of
//! accumulators) and AVX2 + FMA (6 rows x 16 columns), chosen at run time ([`Isa::detect`]);
//! a portable scalar version serves every other CPU. Any `K` and `H` work (the last
//! column vector is masked).

use crate::kernels::Graph;

/// The instruction set a kernel runs with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Isa {
    Avx512,
    Avx2Fma,
    Scalar,
}

impl Isa {
    /// The best the CPU this runs on has.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Isa::Avx2Fma;
            }
        }
        Isa::Scalar
    }

    /// Whether this CPU can run kernels compiled for `self`.
    pub fn is_available(self) -> bool {
        match self {
            Isa::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2Fma => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// Every instruction set this CPU can run, best first (for tests and benchmarks).
    pub fn available() -> Vec<Self> {
        [Isa::Avx512, Isa::Avx2Fma, Isa::Scalar]
            .into_iter()
            .filter(|i| i.is_available())
            .collect()
    }

    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512f",
            Isa::Avx2Fma => "avx2+fma",
            Isa::Scalar => "scalar",
        }
    }
}

/// One GraphConv layer's parameters for [`graph_conv_layer`].
#[derive(Debug, Clone, Copy)]
pub struct GraphConvParams<'a> {
    /// Row-major `(K, H)` `W_self`, followed with `edges` by `(K, H)` `W_nbr`.
    pub w: &'a [f32],
    /// Input width `K`.
    pub k: usize,
    /// Output width `H`.
    pub h: usize,
    /// Whether the neighbour term exists (false: the no-edges ablation).
    pub edges: bool,
    /// Optional `(N, H)` dense per-vertex addend `c`.
    pub row_const: Option<&'a [f32]>,
    /// `(H)`, added to every vertex.
    pub b0: &'a [f32],
    /// `(H)`, added `deg_i` times to vertex `i` (pytorch3d sums the neighbour Linear's
    /// bias once per neighbour).
    pub b1: Option<&'a [f32]>,
    /// LeakyReLU's negative slope.
    pub slope: f32,
}

/// Rows per microkernel block (both SIMD kernels).
const MR: usize = 6;

/// `y (N, H)`, rows `y_stride` apart, = the layer applied to `x (N, K)`, rows `x_stride`
/// apart, on the graph `csr` (N vertices), computed with `isa` (or the scalar kernel when
/// this CPU lacks it). Panics when a buffer is too small for the shapes it is given.
pub fn graph_conv_layer(
    isa: Isa,
    csr: &Graph,
    p: &GraphConvParams<'_>,
    x: &[f32],
    x_stride: usize,
    y: &mut [f32],
    y_stride: usize,
) {
    let n = csr.vertex_count();
    let (k, h) = (p.k, p.h);
    let parts = if p.edges { 2 } else { 1 };
    assert_eq!(p.w.len(), parts * k * h, "weights are not (parts * K, H)");
    assert_eq!(p.b0.len(), h, "b0 is not H wide");
    if let Some(b1) = p.b1 {
        assert_eq!(b1.len(), h, "b1 is not H wide");
    }
    if let Some(c) = p.row_const {
        assert!(c.len() >= n * h, "per-vertex addend is not (N, H)");
    }
    assert!(k <= x_stride || n <= 1, "input rows overlap");
    assert!(h <= y_stride || n <= 1, "output rows overlap");
    if k > 0 {
        assert!((n - 1) * x_stride + k <= x.len(), "input buffer too small");
    }
    if h == 0 {
        return;
    }
    assert!((n - 1) * y_stride + h <= y.len(), "output buffer too small");
    let isa = if isa.is_available() { isa } else { Isa::Scalar };
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX-512F (checked above); the asserts keep every access
        // inside its slice.
        Isa::Avx512 => unsafe { avx512::layer(csr, p, x, x_stride, y, y_stride) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX2 and FMA (checked above); as above for the bounds.
        Isa::Avx2Fma => unsafe { avx2::layer(csr, p, x, x_stride, y, y_stride) },
        _ => scalar_layer(csr, p, x, x_stride, y, y_stride),
    }
}

/// `nb[r] = sum_{j in N(i0 + r)} x_j` for `rows` rows, `k` wide. Inlined into each
/// kernel so it is compiled for that kernel's instruction set.
#[inline(always)]
fn neighbour_rows(
    csr: &Graph,
    x: &[f32],
    x_stride: usize,
    k: usize,
    i0: usize,
    rows: usize,
    nb: &mut [f32],
) {
    for r in 0..rows {
        let out = &mut nb[r * k..(r + 1) * k];
        out.fill(0.0);
        for &j in csr.neighbours(i0 + r) {
            let j = j as usize;
            for (o, v) in out.iter_mut().zip(&x[j * x_stride..j * x_stride + k]) {
                *o += v;
            }
        }
    }
}

/// The portable kernel, one vertex at a time (its inner loops vectorise for the baseline
/// instruction set).
fn scalar_layer(
    csr: &Graph,
    p: &GraphConvParams<'_>,
    x: &[f32],
    x_stride: usize,
    y: &mut [f32],
    y_stride: usize,
) {
    let (k, h) = (p.k, p.h);
    let mut nb = vec![0f32; k];
    let mut acc = vec![0f32; h];
    for i in 0..csr.vertex_count() {
        acc.fill(0.0);
        let xi = &x[i * x_stride..i * x_stride + k];
        for (kk, &a) in xi.iter().enumerate() {
            for (o, &w) in acc.iter_mut().zip(&p.w[kk * h..(kk + 1) * h]) {
                *o += a * w;
            }
        }
        if p.edges {
            neighbour_rows(csr, x, x_stride, k, i, 1, &mut nb);
            let w_nbr = &p.w[k * h..];
            for (kk, &a) in nb.iter().enumerate() {
                for (o, &w) in acc.iter_mut().zip(&w_nbr[kk * h..(kk + 1) * h]) {
                    *o += a * w;
                }
            }
        }
        let deg = csr.degrees()[i];
        let out = &mut y[i * y_stride..i * y_stride + h];
        for c in 0..h {
            let mut t = acc[c];
            if let Some(rc) = p.row_const {
                t += rc[i * h + c];
            }
            t += p.b0[c];
            if let Some(b1) = p.b1 {
                t += deg * b1[c];
            }
            out[c] = if t >= 0.0 { t } else { p.slope * t };
        }
    }
}

/// Calls `$f::<ROWS>(args)` for a runtime row count `1..=MR`.
#[cfg(target_arch = "x86_64")]
macro_rules! by_rows {
    ($rows:expr, $f:ident :: <$($g:tt),*> ($($arg:expr),*)) => {
        match $rows {
            6 => $f::<6, $($g),*>($($arg),*),
            5 => $f::<5, $($g),*>($($arg),*),
            4 => $f::<4, $($g),*>($($arg),*),
            3 => $f::<3, $($g),*>($($arg),*),
            2 => $f::<2, $($g),*>($($arg),*),
            _ => $f::<1, $($g),*>($($arg),*),
        }
    };
}

/// What a microkernel call needs besides its row count: raw pointers, because the
/// accumulators must live in registers across the whole `K` loop and bounds checks in
/// it would cost as much as the arithmetic. Built by `layer` from slices it checked.
#[cfg(target_arch = "x86_64")]
struct Tile {
    /// Row `r` of `x` for the block (`rows` used).
    x: [*const f32; MR],
    /// Row `r` of the block's neighbour sums.
    nb: [*const f32; MR],
    /// Row `r` of `c` (or null), at the panel's first column.
    c: [*const f32; MR],
    /// Row `r` of `y`, at the panel's first column.
    y: [*mut f32; MR],
    deg: [f32; MR],
    /// `W_self` and `W_nbr` at the panel's first column (rows `h` apart).
    w_self: *const f32,
    w_nbr: *const f32,
    b0: *const f32,
    /// Null without the degree term.
    b1: *const f32,
    k: usize,
    h: usize,
    edges: bool,
    /// Columns of the panel's last vector that are real (1..=lanes).
    last_lanes: usize,
    slope: f32,
}

/// Builds the [`Tile`] of rows `i0..i0 + rows`, panel columns from `c0`.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn tile_for(
    csr: &Graph,
    p: &GraphConvParams<'_>,
    x: &[f32],
    x_stride: usize,
    nb: &[f32],
    y: &mut [f32],
    y_stride: usize,
    i0: usize,
    rows: usize,
    c0: usize,
    last_lanes: usize,
) -> Tile {
    let (k, h) = (p.k, p.h);
    // Offsets, not sub-slices: with K = 0 the weights are empty and never read.
    let mut t = Tile {
        x: [std::ptr::null(); MR],
        nb: [std::ptr::null(); MR],
        c: [std::ptr::null(); MR],
        y: [std::ptr::null_mut(); MR],
        deg: [0.0; MR],
        w_self: p.w.as_ptr().wrapping_add(c0),
        w_nbr: if p.edges {
            p.w.as_ptr().wrapping_add(k * h + c0)
        } else {
            std::ptr::null()
        },
        b0: p.b0.as_ptr().wrapping_add(c0),
        b1: p
            .b1
            .map_or(std::ptr::null(), |b| b.as_ptr().wrapping_add(c0)),
        k,
        h,
        edges: p.edges,
        last_lanes,
        slope: p.slope,
    };
    let y = y.as_mut_ptr();
    for r in 0..rows {
        let i = i0 + r;
        t.x[r] = x.as_ptr().wrapping_add(i * x_stride);
        t.nb[r] = nb.as_ptr().wrapping_add(r * k);
        t.c[r] = p
            .row_const
            .map_or(std::ptr::null(), |c| c.as_ptr().wrapping_add(i * h + c0));
        t.y[r] = y.wrapping_add(i * y_stride + c0);
        t.deg[r] = csr.degrees()[i];
    }
    t
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    use super::{GraphConvParams, MR, Tile, tile_for};
    use crate::kernels::Graph;

    /// 16-lane vectors per panel: 6 x 4 accumulators + 4 weight vectors fit the 32
    /// registers, and H = 64 is one panel.
    const NV: usize = 4;
    const LANES: usize = 16;

    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn layer(
        csr: &Graph,
        p: &GraphConvParams<'_>,
        x: &[f32],
        x_stride: usize,
        y: &mut [f32],
        y_stride: usize,
    ) {
        let n = csr.vertex_count();
        let mut nb = vec![0f32; MR * p.k.max(1)];
        let mut i0 = 0;
        while i0 < n {
            let rows = MR.min(n - i0);
            if p.edges {
                // SAFETY: the CSR's indices are below N and `x` holds N rows of `k`.
                unsafe { neighbour_sums(csr, x.as_ptr(), x_stride, p.k, i0, rows, &mut nb) };
            }
            let mut c0 = 0;
            while c0 < p.h {
                let cols = (p.h - c0).min(NV * LANES);
                let vectors = cols.div_ceil(LANES);
                let last_lanes = cols - (vectors - 1) * LANES;
                let t = tile_for(
                    csr, p, x, x_stride, &nb, y, y_stride, i0, rows, c0, last_lanes,
                );
                // SAFETY: `t` points into slices whose sizes `graph_conv_layer` checked;
                // the kernel reads `k` values per input row and `cols` per output row.
                unsafe {
                    match vectors {
                        4 => by_rows!(rows, kernel::<4>(&t)),
                        3 => by_rows!(rows, kernel::<3>(&t)),
                        2 => by_rows!(rows, kernel::<2>(&t)),
                        _ => by_rows!(rows, kernel::<1>(&t)),
                    }
                }
                c0 += cols;
            }
            i0 += rows;
        }
    }

    /// `nb[r] = sum_{j in N(i0 + r)} x_j` with the sums in registers, 64 columns at a
    /// time: a sum through memory would wait on a store-to-load forward per neighbour,
    /// which cost a quarter of the layer's time.
    #[target_feature(enable = "avx512f")]
    unsafe fn neighbour_sums(
        csr: &Graph,
        x: *const f32,
        x_stride: usize,
        k: usize,
        i0: usize,
        rows: usize,
        nb: &mut [f32],
    ) {
        let full = |c0: usize, v: usize| -> __mmask16 {
            let lanes = k.saturating_sub(c0 + v * LANES).min(LANES);
            ((1u32 << lanes) - 1) as __mmask16
        };
        for r in 0..rows {
            let neighbours = csr.neighbours(i0 + r);
            let out = nb[r * k..(r + 1) * k].as_mut_ptr();
            let mut c0 = 0;
            while c0 < k {
                let m: [__mmask16; 4] = std::array::from_fn(|v| full(c0, v));
                let mut acc = [_mm512_setzero_ps(); 4];
                for &j in neighbours {
                    // SAFETY: row j < N of `x`; lanes past `k` are masked off.
                    let row = unsafe { x.add(j as usize * x_stride + c0) };
                    for v in 0..4 {
                        acc[v] = _mm512_add_ps(acc[v], unsafe {
                            _mm512_maskz_loadu_ps(m[v], row.add(v * LANES))
                        });
                    }
                }
                for v in 0..4 {
                    // SAFETY: within row r of `nb` (k wide); lanes past `k` are masked.
                    unsafe { _mm512_mask_storeu_ps(out.add(c0 + v * LANES), m[v], acc[v]) };
                }
                c0 += 4 * LANES;
            }
        }
    }

    #[inline(always)]
    fn mask(v: usize, nv: usize, last_lanes: usize) -> __mmask16 {
        if v + 1 == nv && last_lanes < LANES {
            ((1u32 << last_lanes) - 1) as __mmask16
        } else {
            0xFFFF
        }
    }

    /// `ROWS x (V * 16)` accumulators over the whole `K` (twice with edges), then the
    /// epilogue and the store.
    // Index loops over the accumulator tile read like the tile they compute.
    #[allow(clippy::needless_range_loop)]
    #[target_feature(enable = "avx512f")]
    unsafe fn kernel<const ROWS: usize, const V: usize>(t: &Tile) {
        unsafe {
            let mut acc = [[_mm512_setzero_ps(); V]; ROWS];
            let masks: [__mmask16; V] = std::array::from_fn(|v| mask(v, V, t.last_lanes));
            let halves: [(&[*const f32; MR], *const f32); 2] = [(&t.x, t.w_self), (&t.nb, t.w_nbr)];
            let parts = if t.edges { 2 } else { 1 };
            for &(a, w) in &halves[..parts] {
                for kk in 0..t.k {
                    let wr = w.add(kk * t.h);
                    let mut b = [_mm512_setzero_ps(); V];
                    for v in 0..V {
                        b[v] = _mm512_maskz_loadu_ps(masks[v], wr.add(v * LANES));
                    }
                    for r in 0..ROWS {
                        let s = _mm512_set1_ps(*a[r].add(kk));
                        for v in 0..V {
                            acc[r][v] = _mm512_fmadd_ps(s, b[v], acc[r][v]);
                        }
                    }
                }
            }
            let zero = _mm512_setzero_ps();
            let slope = _mm512_set1_ps(t.slope);
            for v in 0..V {
                let m = masks[v];
                let b0 = _mm512_maskz_loadu_ps(m, t.b0.add(v * LANES));
                let b1 = if t.b1.is_null() {
                    zero
                } else {
                    _mm512_maskz_loadu_ps(m, t.b1.add(v * LANES))
                };
                for r in 0..ROWS {
                    let mut s = acc[r][v];
                    if !t.c[r].is_null() {
                        s = _mm512_add_ps(s, _mm512_maskz_loadu_ps(m, t.c[r].add(v * LANES)));
                    }
                    s = _mm512_add_ps(s, b0);
                    if !t.b1.is_null() {
                        s = _mm512_add_ps(s, _mm512_mul_ps(_mm512_set1_ps(t.deg[r]), b1));
                    }
                    let keep = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(s, zero);
                    let s = _mm512_mask_blend_ps(keep, _mm512_mul_ps(slope, s), s);
                    _mm512_mask_storeu_ps(t.y[r].add(v * LANES), m, s);
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::{GraphConvParams, MR, Tile, tile_for};
    use crate::kernels::Graph;

    /// 8-lane vectors per panel: 6 x 2 accumulators, 2 weight vectors and a broadcast
    /// fit the 16 registers.
    const NV: usize = 2;
    const LANES: usize = 8;

    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn layer(
        csr: &Graph,
        p: &GraphConvParams<'_>,
        x: &[f32],
        x_stride: usize,
        y: &mut [f32],
        y_stride: usize,
    ) {
        let n = csr.vertex_count();
        let mut nb = vec![0f32; MR * p.k.max(1)];
        let mut i0 = 0;
        while i0 < n {
            let rows = MR.min(n - i0);
            if p.edges {
                // SAFETY: the CSR's indices are below N and `x` holds N rows of `k`.
                unsafe { neighbour_sums(csr, x.as_ptr(), x_stride, p.k, i0, rows, &mut nb) };
            }
            let mut c0 = 0;
            while c0 < p.h {
                let cols = (p.h - c0).min(NV * LANES);
                let vectors = cols.div_ceil(LANES);
                let last_lanes = cols - (vectors - 1) * LANES;
                let t = tile_for(
                    csr, p, x, x_stride, &nb, y, y_stride, i0, rows, c0, last_lanes,
                );
                // SAFETY: as in the AVX-512 kernel.
                unsafe {
                    match vectors {
                        2 => by_rows!(rows, kernel::<2>(&t)),
                        _ => by_rows!(rows, kernel::<1>(&t)),
                    }
                }
                c0 += cols;
            }
            i0 += rows;
        }
    }

    /// As the AVX-512 `neighbour_sums`, 32 columns at a time.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn neighbour_sums(
        csr: &Graph,
        x: *const f32,
        x_stride: usize,
        k: usize,
        i0: usize,
        rows: usize,
        nb: &mut [f32],
    ) {
        for r in 0..rows {
            let neighbours = csr.neighbours(i0 + r);
            let out = nb[r * k..(r + 1) * k].as_mut_ptr();
            let mut c0 = 0;
            while c0 < k {
                let lanes = |v: usize| k.saturating_sub(c0 + v * LANES).min(LANES);
                let m: [Option<__m256i>; 4] = std::array::from_fn(|v| mask(0, 1, lanes(v)));
                let mut acc = [_mm256_setzero_ps(); 4];
                for &j in neighbours {
                    // SAFETY: row j < N of `x`; lanes past `k` are masked off.
                    let row = unsafe { x.add(j as usize * x_stride + c0) };
                    for v in 0..4 {
                        if lanes(v) > 0 {
                            acc[v] =
                                _mm256_add_ps(acc[v], unsafe { load(row.add(v * LANES), m[v]) });
                        }
                    }
                }
                for v in 0..4 {
                    if lanes(v) > 0 {
                        let dst = unsafe { out.add(c0 + v * LANES) };
                        // SAFETY: within row r of `nb`; lanes past `k` are masked.
                        unsafe {
                            match m[v] {
                                None => _mm256_storeu_ps(dst, acc[v]),
                                Some(m) => _mm256_maskstore_ps(dst, m, acc[v]),
                            }
                        }
                    }
                }
                c0 += 4 * LANES;
            }
        }
    }

    /// Lane mask of vector `v`: all lanes, or the real ones of a partial last vector.
    #[inline(always)]
    fn mask(v: usize, nv: usize, last_lanes: usize) -> Option<__m256i> {
        if v + 1 == nv && last_lanes < LANES {
            let lanes: [i32; LANES] = std::array::from_fn(|l| if l < last_lanes { -1 } else { 0 });
            // SAFETY: reads the 8 lanes of a local array.
            Some(unsafe { _mm256_loadu_si256(lanes.as_ptr().cast()) })
        } else {
            None
        }
    }

    #[inline(always)]
    unsafe fn load(p: *const f32, m: Option<__m256i>) -> __m256 {
        unsafe {
            match m {
                None => _mm256_loadu_ps(p),
                Some(m) => _mm256_maskload_ps(p, m),
            }
        }
    }

    // Index loops over the accumulator tile read like the tile they compute.
    #[allow(clippy::needless_range_loop)]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn kernel<const ROWS: usize, const V: usize>(t: &Tile) {
        unsafe {
            let mut acc = [[_mm256_setzero_ps(); V]; ROWS];
            let masks: [Option<__m256i>; V] = std::array::from_fn(|v| mask(v, V, t.last_lanes));
            let halves: [(&[*const f32; MR], *const f32); 2] = [(&t.x, t.w_self), (&t.nb, t.w_nbr)];
            let parts = if t.edges { 2 } else { 1 };
            for &(a, w) in &halves[..parts] {
                for kk in 0..t.k {
                    let wr = w.add(kk * t.h);
                    let mut b = [_mm256_setzero_ps(); V];
                    for v in 0..V {
                        b[v] = load(wr.add(v * LANES), masks[v]);
                    }
                    for r in 0..ROWS {
                        let s = _mm256_set1_ps(*a[r].add(kk));
                        for v in 0..V {
                            acc[r][v] = _mm256_fmadd_ps(s, b[v], acc[r][v]);
                        }
                    }
                }
            }
            let zero = _mm256_setzero_ps();
            let slope = _mm256_set1_ps(t.slope);
            for v in 0..V {
                let m = masks[v];
                let b0 = load(t.b0.add(v * LANES), m);
                let b1 = if t.b1.is_null() {
                    zero
                } else {
                    load(t.b1.add(v * LANES), m)
                };
                for r in 0..ROWS {
                    let mut s = acc[r][v];
                    if !t.c[r].is_null() {
                        s = _mm256_add_ps(s, load(t.c[r].add(v * LANES), m));
                    }
                    s = _mm256_add_ps(s, b0);
                    if !t.b1.is_null() {
                        s = _mm256_add_ps(s, _mm256_mul_ps(_mm256_set1_ps(t.deg[r]), b1));
                    }
                    let keep = _mm256_cmp_ps::<_CMP_GE_OQ>(s, zero);
                    let s = _mm256_blendv_ps(_mm256_mul_ps(slope, s), s, keep);
                    let dst = t.y[r].add(v * LANES);
                    match m {
                        None => _mm256_storeu_ps(dst, s),
                        Some(m) => _mm256_maskstore_ps(dst, m, s),
                    }
                }
            }
        }
    }
}
