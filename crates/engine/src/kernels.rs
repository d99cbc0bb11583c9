//! The few kernels the fast paths are made of: a row-major f32 matrix product on the
//! `gemm` crate (runtime CPU dispatch: AVX-512 where the CPU has it, AVX2/FMA otherwise),
//! the CSR neighbour sum, and the GraphConv epilogue (per-vertex bias + LeakyReLU in
//! place). All work on caller-owned slices so buffers are reused across layers and chunks.

use gemm::Parallelism;
use hava_mesh::Csr;

/// A row-major matrix view: element (r, c) at `data[r * row_stride + c]`.
#[derive(Debug, Clone, Copy)]
pub struct MatRef<'a> {
    pub data: &'a [f32],
    pub rows: usize,
    pub cols: usize,
    pub row_stride: usize,
}

impl<'a> MatRef<'a> {
    /// A dense `rows x cols` matrix.
    pub fn dense(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self::strided(data, rows, cols, cols)
    }

    /// Rows `row_stride` apart (rows may overlap, e.g. an unfolded convolution window).
    pub fn strided(data: &'a [f32], rows: usize, cols: usize, row_stride: usize) -> Self {
        if rows > 0 && cols > 0 {
            assert!(
                (rows - 1) * row_stride + cols <= data.len(),
                "matrix view exceeds its buffer"
            );
        }
        Self {
            data,
            rows,
            cols,
            row_stride,
        }
    }
}

/// `dst[r, c] (+)= sum_k lhs[r, k] * rhs[k, c]`, `dst` rows `dst_stride` apart.
/// With `accumulate` the product is added to what `dst` holds; otherwise it replaces it.
/// `threads > 1` lets the gemm crate split the product over rayon's pool.
pub fn matmul(
    dst: &mut [f32],
    dst_stride: usize,
    lhs: MatRef<'_>,
    rhs: MatRef<'_>,
    accumulate: bool,
    threads: usize,
) {
    product(dst, dst_stride, lhs, false, rhs, accumulate, threads);
}

/// [`matmul`] with `lhs (k, m)` read transposed: `dst[r, c] (+)= sum_k lhs[k, r] * rhs[k, c]`
/// (weight gradients `x^T dz` without materialising `x^T`).
pub fn matmul_transposed_lhs(
    dst: &mut [f32],
    dst_stride: usize,
    lhs: MatRef<'_>,
    rhs: MatRef<'_>,
    accumulate: bool,
    threads: usize,
) {
    product(dst, dst_stride, lhs, true, rhs, accumulate, threads);
}

fn product(
    dst: &mut [f32],
    dst_stride: usize,
    lhs: MatRef<'_>,
    lhs_transposed: bool,
    rhs: MatRef<'_>,
    accumulate: bool,
    threads: usize,
) {
    let (m, k) = if lhs_transposed {
        (lhs.cols, lhs.rows)
    } else {
        (lhs.rows, lhs.cols)
    };
    let n = rhs.cols;
    assert_eq!(rhs.rows, k, "inner dimensions differ");
    if m == 0 || n == 0 {
        return;
    }
    assert!(
        n <= dst_stride,
        "destination rows are narrower than the product"
    );
    assert!(
        (m - 1) * dst_stride + n <= dst.len(),
        "destination buffer too small"
    );
    if k == 0 {
        if !accumulate {
            for r in 0..m {
                dst[r * dst_stride..r * dst_stride + n].fill(0.0);
            }
        }
        return;
    }
    let parallelism = if threads > 1 {
        Parallelism::Rayon(threads)
    } else {
        Parallelism::None
    };
    // (column stride, row stride) of the left operand as the product reads it.
    let (lhs_cs, lhs_rs) = if lhs_transposed {
        (lhs.row_stride, 1)
    } else {
        (1, lhs.row_stride)
    };
    // SAFETY: the asserts above (and in MatRef's constructors) keep every element the
    // product reads or writes inside its slice (a transposed lhs reads the same elements
    // of the same view); `dst` is borrowed mutably, so it cannot alias `lhs` or `rhs`.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            dst_stride as isize,
            accumulate,
            lhs.data.as_ptr(),
            lhs_cs as isize,
            lhs_rs as isize,
            rhs.data.as_ptr(),
            1,
            rhs.row_stride as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

/// Adds `bias` to every row of a strided `rows x bias.len()` block.
pub fn add_row_bias(dst: &mut [f32], rows: usize, stride: usize, bias: &[f32]) {
    let width = bias.len();
    for r in 0..rows {
        for (y, b) in dst[r * stride..r * stride + width].iter_mut().zip(bias) {
            *y += b;
        }
    }
}

/// In place `max(x, 0)` on a strided `rows x width` block.
pub fn relu_rows(dst: &mut [f32], rows: usize, width: usize, stride: usize) {
    for r in 0..rows {
        for y in &mut dst[r * stride..r * stride + width] {
            *y = y.max(0.0);
        }
    }
}

/// In place `tanh` on a strided `rows x width` block.
pub fn tanh_rows(dst: &mut [f32], rows: usize, width: usize, stride: usize) {
    for r in 0..rows {
        for y in &mut dst[r * stride..r * stride + width] {
            *y = y.tanh();
        }
    }
}

/// GraphConv epilogue on vertex rows: `y_i = leaky(y_i + b0 + deg_i * b1)` in place,
/// where `b1` is the neighbour Linear's bias (pytorch3d sums it once per neighbour).
/// `b1 = None` is the no-edges ablation. `y` holds `degrees.len()` rows `stride` apart.
pub fn graph_conv_epilogue(
    y: &mut [f32],
    stride: usize,
    degrees: &[f32],
    b0: &[f32],
    b1: Option<&[f32]>,
    slope: f32,
) {
    let width = b0.len();
    for (i, &deg) in degrees.iter().enumerate() {
        let row = &mut y[i * stride..i * stride + width];
        match b1 {
            Some(b1) => {
                for ((v, &a), &b) in row.iter_mut().zip(b0).zip(b1) {
                    let t = *v + a + deg * b;
                    *v = if t >= 0.0 { t } else { slope * t };
                }
            }
            None => {
                for (v, &a) in row.iter_mut().zip(b0) {
                    let t = *v + a;
                    *v = if t >= 0.0 { t } else { slope * t };
                }
            }
        }
    }
}

/// In place LeakyReLU on a strided `rows x width` block.
pub fn leaky_rows(dst: &mut [f32], rows: usize, width: usize, stride: usize, slope: f32) {
    for r in 0..rows {
        for v in &mut dst[r * stride..r * stride + width] {
            *v = if *v >= 0.0 { *v } else { slope * *v };
        }
    }
}

/// The mesh graph the kernels sum over: hava-mesh's CSR neighbour lists (each undirected
/// edge once per direction), checked once, with the vertex degrees as f32 for the
/// epilogue.
#[derive(Debug, Clone)]
pub struct Graph {
    csr: Csr,
    degrees: Vec<f32>,
}

impl Graph {
    /// Checks the slices ([`Csr::from_parts`]): `offsets` has N + 1 non-decreasing entries
    /// from 0 to `indices.len()`, every index is below N.
    pub fn new(offsets: &[u32], indices: &[u32]) -> crate::Result<Self> {
        let csr = Csr::from_parts(offsets.to_vec(), indices.to_vec()).map_err(|e| match e {
            hava_mesh::MeshError::Invalid { message } => crate::EngineError::Graph(message),
            other => other.into(),
        })?;
        let degrees = csr
            .offsets
            .windows(2)
            .map(|w| (w[1] - w[0]) as f32)
            .collect();
        Ok(Self { csr, degrees })
    }

    /// The neighbour lists.
    pub fn csr(&self) -> &Csr {
        &self.csr
    }

    pub fn vertex_count(&self) -> usize {
        self.degrees.len()
    }

    pub fn directed_edges(&self) -> usize {
        self.csr.num_directed_edges()
    }

    /// Degree of every vertex, as f32.
    pub fn degrees(&self) -> &[f32] {
        &self.degrees
    }

    /// The neighbours of vertex `i` (each below [`Graph::vertex_count`]).
    #[inline]
    pub fn neighbours(&self, i: usize) -> &[u32] {
        self.csr.neighbours(i)
    }

    /// `dst[i, dst_col..dst_col + width] = sum_{j in N(i)} src[j, src_col..src_col + width]`
    /// over vertex rows (`src` and `dst` may be the same buffer's two column halves: pass
    /// the buffer once through [`Graph::neighbour_sum_in_place`]).
    pub fn neighbour_sum(
        &self,
        src: &[f32],
        src_stride: usize,
        dst: &mut [f32],
        dst_stride: usize,
        width: usize,
    ) {
        for i in 0..self.vertex_count() {
            let out = &mut dst[i * dst_stride..i * dst_stride + width];
            out.fill(0.0);
            for &j in self.csr.neighbours(i) {
                let j = j as usize;
                let row = &src[j * src_stride..j * src_stride + width];
                for (o, v) in out.iter_mut().zip(row) {
                    *o += v;
                }
            }
        }
    }

    /// Within one buffer of vertex rows `stride` apart: columns `[width, 2 width)` of row i
    /// become the sum over i's neighbours of columns `[0, width)`. This is the `[x | S x]`
    /// layout the fused GraphConv multiplies by the stacked `[W0; W1]` in one product.
    pub fn neighbour_sum_in_place(&self, buf: &mut [f32], stride: usize, width: usize) {
        assert!(2 * width <= stride, "no room for the neighbour half");
        // The left halves read and the right half written never overlap, but they share
        // one slice: summing into a row accumulator keeps this safe Rust.
        let mut acc = vec![0f32; width];
        for i in 0..self.vertex_count() {
            acc.fill(0.0);
            for &j in self.csr.neighbours(i) {
                let j = j as usize;
                let row = &buf[j * stride..j * stride + width];
                for (o, v) in acc.iter_mut().zip(row) {
                    *o += v;
                }
            }
            buf[i * stride + width..i * stride + 2 * width].copy_from_slice(&acc);
        }
    }
}

/// Whether the CPU this runs on has the AVX-512 (F) instructions gemm's fastest kernels use.
pub fn cpu_features() -> &'static str {
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "avx512f";
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return "avx2+fma";
        }
        "sse"
    }
    #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
    {
        "generic"
    }
}
