//! ARKit-52 weights from the default face's landmark motion: bounded least squares on a
//! blendshape head's expression basis sampled at the 468 landmarks, with temporal
//! regularisation.
//!
//! The head's basis lives in its own frame and on its own face; the animated template
//! (the default face, or any identity on its topology) lives in another. So
//! [`ArkitSolver::fit`] fits the head's identity modes (ridge) and a similarity to the
//! template, alternating, and carries the basis into the template's frame through them.
//! The template's own shape stays the reference: zero weights are the template minus its
//! rest expression, which is jawOpen alone, fitted on the inner lips (the default face
//! rests with its lips 5.5 mm apart; ICT's neutral closes them). Each frame `x_t` is then
//!
//! `min_w |B w - (x_t - rest)|_W^2 + l2 |w|^2 + temporal |w - w_(t-1)|^2,  0 <= w <= 1`
//!
//! where `W` weighs the lip contours' and the chin's landmarks `lip_weight` times the rest
//!
//! by projected coordinate descent on the normal equations (a convex box QP; the warm
//! start from the previous frame makes a few sweeps enough). Millimetres throughout, so
//! the regularisers read as "mm^2 per unit weight^2".

use hava_mesh::BlendshapeHead;
use hava_pose::fit_similarity;

use crate::error::{ArkitError, Result};
use crate::names::{ARKIT_COUNT, ARKIT_NAMES, head_shapes_for};

/// The solver's regularisation and iteration limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverOptions {
    /// Ridge on the expression weights (mm^2 per unit weight^2).
    pub l2: f64,
    /// Pull toward the previous frame's weights (mm^2 per unit weight^2).
    pub temporal: f64,
    /// Ridge on the identity coefficients when fitting the rest shape (they are ~N(0, 1)).
    pub identity_l2: f64,
    /// Coordinate-descent sweeps per frame (at most; it stops when the weights settle).
    pub max_sweeps: usize,
    /// How much more the lip contours' and the chin's landmarks count in each frame's fit
    /// than the rest of the face: the mouth's shapes are what a viewer reads, and a plain
    /// fit over all 468 landmarks trades them against the broad face.
    pub lip_weight: f64,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            l2: 0.05,
            temporal: 0.5,
            identity_l2: 10.0,
            max_sweeps: 200,
            // Measured (README "ARKit out"): from 1 to 10 the ICT head's mouth width follows
            // the network's at r 0.91 -> 0.97 with 0.36 -> 0.46 of its range, and on real
            // video pucker, smile, stretch and mouthClose agree better with MediaPipe's
            // scores. Without the chin in the weighting jawOpen gave way to the lips' shapes.
            lip_weight: 10.0,
        }
    }
}

/// A box-constrained quadratic: `min 0.5 w^T H w - g^T w`, `lo <= w <= hi`.
struct BoxQp {
    n: usize,
    /// Row-major n x n, positive definite (the regularisers see to it).
    hessian: Vec<f64>,
}

impl BoxQp {
    /// Projected coordinate descent from `w` (updated in place).
    fn solve(&self, g: &[f64], lo: &[f64], hi: &[f64], w: &mut [f64], max_sweeps: usize) {
        let n = self.n;
        // hw = H w, kept current as coordinates change.
        let mut hw = vec![0.0; n];
        for (i, out) in hw.iter_mut().enumerate() {
            *out = (0..n).map(|j| self.hessian[i * n + j] * w[j]).sum();
        }
        for _ in 0..max_sweeps {
            let mut largest = 0.0f64;
            for i in 0..n {
                let hii = self.hessian[i * n + i];
                let target = w[i] + (g[i] - hw[i]) / hii;
                let next = target.clamp(lo[i], hi[i]);
                let delta = next - w[i];
                if delta != 0.0 {
                    w[i] = next;
                    let column = &self.hessian[i * n..(i + 1) * n];
                    for (h, &c) in hw.iter_mut().zip(column) {
                        *h += delta * c;
                    }
                    largest = largest.max(delta.abs());
                }
            }
            if largest < 1e-7 {
                break;
            }
        }
    }
}

/// Solves ARKit-52 weights for animations of one template (see the module docs).
#[derive(Debug, Clone)]
pub struct ArkitSolver {
    options: SolverOptions,
    /// ARKit index of each solved column (tongueOut and any shape the head lacks are absent).
    columns: Vec<usize>,
    /// Column-major basis in the template's frame, millimetres: `basis[c][3 * v + k]`.
    basis: Vec<Vec<f64>>,
    /// The basis with each landmark's rows scaled by its fit weight (the lips'
    /// `lip_weight`): `W B`, whose products with a frame give `B^T W y`.
    weighted_basis: Vec<Vec<f64>>,
    /// B^T W B + (l2 + temporal) I for the per-frame solve.
    frame_qp_hessian: Vec<f64>,
    /// The template minus its rest expression (mm): what zero weights look like.
    rest: Vec<f64>,
    /// The rest expression's weights, per column.
    rest_weights: Vec<f64>,
    /// How far the head's best identity stays from the template (mm, RMS).
    rest_rms_mm: f64,
    /// Head frame -> template frame (row-major 4 x 4, metres).
    head_to_template: [[f64; 4]; 4],
}

fn flatten_mm(points: &[[f32; 3]]) -> Vec<f64> {
    points
        .iter()
        .flat_map(|p| p.iter().map(|&x| f64::from(x) * 1000.0))
        .collect()
}

fn to_f64(points: &[[f32; 3]]) -> Vec<[f64; 3]> {
    points.iter().map(|p| p.map(f64::from)).collect()
}

fn rms_mm(a: &[f64], b: &[f64]) -> f64 {
    let sum: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    (sum / (a.len() / 3).max(1) as f64).sqrt()
}

/// The default face's inner-lip contour (MediaPipe canonical face vertices), where the
/// template's resting mouth opening is measured.
const UPPER_LIP: usize = 13;
const LOWER_LIP: usize = 14;
const INNER_LIPS: [usize; 20] = [
    78, 191, 80, 81, 82, 13, 312, 311, 310, 415, 308, 95, 88, 178, 87, 14, 317, 402, 318, 324,
];
/// The chin and the jaw's lower contour (MediaPipe's face oval below the mouth corners and
/// the chin's midline): weighed with the lips, so an opening is still told apart as the
/// jaw's (the chin drops) or the lips' own.
const CHIN: [usize; 21] = [
    132, 58, 172, 136, 150, 149, 176, 148, 152, 377, 400, 378, 379, 365, 397, 288, 361, 175, 199,
    200, 18,
];
/// The outer lip contour (MediaPipe's lipsUpperOuter and lipsLowerOuter).
const OUTER_LIPS: [usize; 20] = [
    61, 185, 40, 39, 37, 0, 267, 269, 270, 409, 291, 375, 321, 405, 314, 17, 84, 181, 91, 146,
];

fn gram(columns: &[Vec<f64>]) -> Vec<f64> {
    let n = columns.len();
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        for j in i..n {
            let d: f64 = columns[i].iter().zip(&columns[j]).map(|(a, b)| a * b).sum();
            h[i * n + j] = d;
            h[j * n + i] = d;
        }
    }
    h
}

fn project(columns: &[Vec<f64>], y: &[f64]) -> Vec<f64> {
    columns
        .iter()
        .map(|c| c.iter().zip(y).map(|(a, b)| a * b).sum())
        .collect()
}

/// Refuses solver options and templates the fit cannot use.
fn check_fit_inputs(
    head: &BlendshapeHead,
    template: &[[f32; 3]],
    options: &SolverOptions,
) -> Result<()> {
    for (name, value) in [
        ("l2", options.l2),
        ("temporal", options.temporal),
        ("identity_l2", options.identity_l2),
        ("lip_weight", options.lip_weight),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(ArkitError::Invalid(format!(
                "solver option {name} {value}: must be a finite number >= 0"
            )));
        }
    }
    let m = head.landmarks.triangles.len();
    if template.len() != m {
        return Err(ArkitError::Invalid(format!(
            "the template has {} vertices; the head's landmarks are {m}",
            template.len()
        )));
    }
    if let Some(i) = template
        .iter()
        .position(|p| p.iter().any(|x| !x.is_finite()))
    {
        return Err(ArkitError::Invalid(format!(
            "template vertex {i} is not finite"
        )));
    }
    Ok(())
}

/// The head laid onto the template: the similarity and identity coefficients that bring
/// its landmarks closest, and what follows from them in the template's frame (mm).
struct IdentityFit {
    head_to_template: [[f64; 4]; 4],
    /// Each ARKit shape's displacement of the landmarks, flattened.
    basis: Vec<Vec<f64>>,
    /// The head's up axis.
    up_axis: [f64; 3],
    /// The head's bare neutral landmarks.
    neutral: Vec<f64>,
    /// The neutral with the fitted identity.
    rest: Vec<f64>,
}

impl IdentityFit {
    /// Alternates: the similarity from the head's current identity shape to the template,
    /// then the identity coefficients (ridge) that bring it closest. The similarity fitted
    /// to the bare neutral would be biased by the identity. Expressions take no part: they
    /// would soak up whatever the 40 modes cannot express (wide eyes, jaw sideways).
    /// The lips' opening is expression, not identity: the inner lips sit the fit out.
    fn new(
        head: &BlendshapeHead,
        template: &[[f32; 3]],
        head_basis: &[Vec<[f64; 3]>],
        template_mm: &[f64],
        options: &SolverOptions,
    ) -> Result<IdentityFit> {
        let m = template.len();
        let neutral = to_f64(&head.landmarks(&head.mesh.vertices));
        let identity_basis: Vec<Vec<[f64; 3]>> = head
            .identities
            .iter()
            .map(|mode| to_f64(&head.landmarks(mode)))
            .collect();
        let template_m = to_f64(template);
        let n_id = identity_basis.len();
        let mut fit_weight = vec![1.0; m];
        for &v in &INNER_LIPS {
            fit_weight[v] = 0.0;
        }
        let weigh = |x: &[f64]| -> Vec<f64> {
            x.iter()
                .enumerate()
                .map(|(i, v)| v * fit_weight[i / 3])
                .collect()
        };
        let mut id = vec![0.0; n_id];
        let mut shape = neutral.clone();
        let mut fit = IdentityFit {
            head_to_template: [[0.0; 4]; 4],
            basis: Vec::new(),
            up_axis: [0.0; 3],
            neutral: Vec::new(),
            rest: Vec::new(),
        };
        for _ in 0..4 {
            let similarity = fit_similarity(&shape, &template_m, &fit_weight).map_err(|e| {
                ArkitError::Invalid(format!("cannot align the head to the template: {e}"))
            })?;
            fit.head_to_template = similarity;
            let linear = |d: &[[f64; 3]]| -> Vec<f64> {
                d.iter()
                    .flat_map(|p| {
                        (0..3).map(move |r| {
                            1000.0 * (0..3).map(|c| similarity[r][c] * p[c]).sum::<f64>()
                        })
                    })
                    .collect()
            };
            let neutral_mm: Vec<f64> = linear(&neutral)
                .iter()
                .enumerate()
                .map(|(i, x)| x + 1000.0 * similarity[i % 3][3])
                .collect();
            fit.basis = head_basis.iter().map(|d| linear(d)).collect::<Vec<_>>();
            let up = linear(&[[0.0, 1.0, 0.0]]);
            let norm = up.iter().map(|x| x * x).sum::<f64>().sqrt();
            fit.up_axis = [up[0] / norm, up[1] / norm, up[2] / norm];
            fit.neutral = neutral_mm.clone();
            let identity_mm: Vec<Vec<f64>> = identity_basis.iter().map(|d| linear(d)).collect();
            let residual: Vec<f64> = template_mm
                .iter()
                .zip(&neutral_mm)
                .map(|(t, x)| t - x)
                .collect();
            let weighted: Vec<Vec<f64>> = identity_mm.iter().map(|c| weigh(c)).collect();
            let mut hessian = gram(&weighted);
            for i in 0..n_id {
                hessian[i * n_id + i] += options.identity_l2;
            }
            let g = project(&weighted, &weigh(&residual));
            BoxQp { n: n_id, hessian }.solve(
                &g,
                &vec![-3.0; n_id],
                &vec![3.0; n_id],
                &mut id,
                options.max_sweeps * 10,
            );
            fit.rest = neutral_mm;
            for (c, &wi) in identity_mm.iter().zip(&id) {
                for (r, x) in fit.rest.iter_mut().zip(c) {
                    *r += wi * x;
                }
            }
            shape = neutral.clone();
            for (mode, &wi) in identity_basis.iter().zip(&id) {
                for (p, d) in shape.iter_mut().zip(mode) {
                    for k in 0..3 {
                        p[k] += wi * d[k];
                    }
                }
            }
        }
        Ok(fit)
    }
}

/// The per-frame problem's weighted basis (lips and chin counting `lip_weight` times) and
/// its Hessian with the ridge and temporal terms on the diagonal.
fn frame_system(
    basis: &[Vec<f64>],
    landmarks: usize,
    options: &SolverOptions,
) -> (Vec<Vec<f64>>, Vec<f64>) {
    let n_ex = basis.len();
    let mut frame_weight = vec![1.0; landmarks];
    for &v in INNER_LIPS.iter().chain(&OUTER_LIPS).chain(&CHIN) {
        frame_weight[v] = options.lip_weight;
    }
    let weighted_basis: Vec<Vec<f64>> = basis
        .iter()
        .map(|c| {
            c.iter()
                .enumerate()
                .map(|(i, x)| x * frame_weight[i / 3])
                .collect()
        })
        .collect();
    let mut hessian = vec![0.0; n_ex * n_ex];
    for i in 0..n_ex {
        for j in i..n_ex {
            let d: f64 = weighted_basis[i]
                .iter()
                .zip(&basis[j])
                .map(|(a, b)| a * b)
                .sum();
            hessian[i * n_ex + j] = d;
            hessian[j * n_ex + i] = d;
        }
    }
    for i in 0..n_ex {
        hessian[i * n_ex + i] += options.l2 + options.temporal;
    }
    (weighted_basis, hessian)
}

impl ArkitSolver {
    /// Prepares the solver for animations of `template` (the head's landmark topology,
    /// 468 vertices, metres) with the blendshape `head`'s expression basis.
    pub fn fit(
        head: &BlendshapeHead,
        template: &[[f32; 3]],
        options: SolverOptions,
    ) -> Result<Self> {
        check_fit_inputs(head, template, &options)?;
        // In the head's frame: each ARKit shape's displacement of the landmarks (metres).
        let mut columns = Vec::new();
        let mut head_basis = Vec::new();
        for (a, delta) in arkit_deltas(head).iter().enumerate() {
            if let Some(delta) = delta {
                columns.push(a);
                head_basis.push(to_f64(&head.landmarks(delta)));
            }
        }
        let template_mm = flatten_mm(template);
        let identity = IdentityFit::new(head, template, &head_basis, &template_mm, &options)?;
        let rest_rms_mm = rms_mm(&identity.rest, &template_mm);
        let basis = identity.basis;

        // The template's mouth at rest: ICT's neutral closes the lips (its identity modes are
        // scans of closed mouths), the default face parts them. The difference in the
        // midline opening (vertices 13 and 14, along the head's up axis carried into the
        // template's frame) is the rest's jawOpen.
        let mut rest_weights = vec![0.0; basis.len()];
        if let Some(jaw) = columns.iter().position(|&a| ARKIT_NAMES[a] == "jawOpen") {
            let up = &identity.up_axis;
            let gap = |x: &[f64]| -> f64 {
                (0..3)
                    .map(|k| (x[3 * UPPER_LIP + k] - x[3 * LOWER_LIP + k]) * up[k])
                    .sum()
            };
            let gain = gap(&basis[jaw]);
            if gain > 0.0 {
                rest_weights[jaw] =
                    ((gap(&template_mm) - gap(&identity.neutral)) / gain).clamp(0.0, 1.0);
            }
        }
        // Frames are solved against the template itself (not the fitted identity, whose
        // residual is shape, not motion), offset by the rest expression.
        let mut rest = template_mm;
        for (c, &wi) in basis.iter().zip(&rest_weights) {
            for (r, x) in rest.iter_mut().zip(c) {
                *r -= wi * x;
            }
        }
        let (weighted_basis, frame_qp_hessian) = frame_system(&basis, template.len(), &options);
        Ok(Self {
            options,
            columns,
            basis,
            weighted_basis,
            frame_qp_hessian,
            rest,
            rest_weights,
            rest_rms_mm,
            head_to_template: identity.head_to_template,
        })
    }

    /// The similarity from the head's frame to the template's (row-major `[s R | t]`,
    /// metres): how the head's landmarks were laid onto the template.
    pub fn head_to_template(&self) -> [[f64; 4]; 4] {
        self.head_to_template
    }

    /// A point of the template's frame (metres) in the head's frame: where, for example,
    /// the template's head-pose pivot lies on the head.
    pub fn template_to_head(&self, p: [f32; 3]) -> [f32; 3] {
        let m = &self.head_to_template;
        // m = [s R | t]: the inverse is R^T (p - t) / s, with s^2 the squared column norm.
        let s2: f64 = (0..3).map(|r| m[r][0] * m[r][0]).sum();
        let d: [f64; 3] = std::array::from_fn(|r| f64::from(p[r]) - m[r][3]);
        std::array::from_fn(|c| ((0..3).map(|r| m[r][c] * d[r]).sum::<f64>() / s2) as f32)
    }

    /// The ARKit indices the solver can move (the others stay 0).
    pub fn solved_shapes(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.columns.iter().map(|&a| ARKIT_NAMES[a])
    }

    /// How closely the head's identity modes reproduce the template (mm, root mean square
    /// over the landmarks): shape the expression basis was carried across.
    pub fn rest_rms_mm(&self) -> f64 {
        self.rest_rms_mm
    }

    /// The template's rest expression as ARKit weights.
    pub fn rest_weights(&self) -> [f32; ARKIT_COUNT] {
        self.to_arkit(&self.rest_weights)
    }

    fn to_arkit(&self, w: &[f64]) -> [f32; ARKIT_COUNT] {
        let mut out = [0.0f32; ARKIT_COUNT];
        for (&a, &x) in self.columns.iter().zip(w) {
            out[a] = x as f32;
        }
        out
    }

    /// Weights for each frame of an animation of the template (each frame 468 vertices,
    /// metres, head pose not applied), solved in order with the temporal pull.
    pub fn solve(&self, frames: &[Vec<[f32; 3]>]) -> Result<Vec<[f32; ARKIT_COUNT]>> {
        let mut stream = self.stream();
        frames.iter().map(|f| stream.next_frame(f)).collect()
    }

    /// A frame-by-frame solve (each frame's weights depend on the frames before it only),
    /// for animations produced in chunks: the same weights as [`ArkitSolver::solve`].
    pub fn stream(&self) -> SolveStream<'_> {
        SolveStream {
            solver: self,
            qp: BoxQp {
                n: self.basis.len(),
                hessian: self.frame_qp_hessian.clone(),
            },
            previous: self.rest_weights.clone(),
            frames: 0,
        }
    }

    /// The landmark positions (metres) the weights give on the fitted rest: what the
    /// solver's answer reconstructs, to compare with the frame it was solved from.
    pub fn reconstruct(&self, weights: &[f32; ARKIT_COUNT]) -> Vec<[f32; 3]> {
        let mut x = self.rest.clone();
        for (c, &a) in self.basis.iter().zip(&self.columns) {
            let w = f64::from(weights[a]);
            if w != 0.0 {
                for (xi, ci) in x.iter_mut().zip(c) {
                    *xi += w * ci;
                }
            }
        }
        x.chunks_exact(3)
            .map(|p| {
                [
                    (p[0] / 1000.0) as f32,
                    (p[1] / 1000.0) as f32,
                    (p[2] / 1000.0) as f32,
                ]
            })
            .collect()
    }
}

/// [`ArkitSolver`]'s solve in progress: the previous frame's weights.
pub struct SolveStream<'a> {
    solver: &'a ArkitSolver,
    qp: BoxQp,
    previous: Vec<f64>,
    frames: usize,
}

impl SolveStream<'_> {
    /// The weights of the next frame (468 vertices, metres, head pose not applied).
    pub fn next_frame(&mut self, frame: &[[f32; 3]]) -> Result<[f32; ARKIT_COUNT]> {
        let solver = self.solver;
        let t = self.frames;
        if frame.len() * 3 != solver.rest.len() {
            return Err(ArkitError::Invalid(format!(
                "frame {t} has {} vertices; the template has {}",
                frame.len(),
                solver.rest.len() / 3
            )));
        }
        if frame.iter().any(|p| p.iter().any(|x| !x.is_finite())) {
            return Err(ArkitError::Invalid(format!(
                "frame {t} holds a non-finite vertex"
            )));
        }
        let target: Vec<f64> = flatten_mm(frame)
            .iter()
            .zip(&solver.rest)
            .map(|(x, r)| x - r)
            .collect();
        let mut g = project(&solver.weighted_basis, &target);
        for (gi, &p) in g.iter_mut().zip(&self.previous) {
            *gi += solver.options.temporal * p;
        }
        let n = self.qp.n;
        let (lo, hi) = (vec![0.0; n], vec![1.0; n]);
        let mut w = self.previous.clone();
        self.qp
            .solve(&g, &lo, &hi, &mut w, solver.options.max_sweeps);
        let out = solver.to_arkit(&w);
        self.previous = w;
        self.frames += 1;
        Ok(out)
    }
}

/// Each ARKit shape as a displacement of every head vertex (metres): the sum of the head
/// shapes it is made of ([`head_shapes_for`]); `None` where the head has none (ICT: tongueOut).
pub fn arkit_deltas(head: &BlendshapeHead) -> Vec<Option<Vec<[f32; 3]>>> {
    let names: Vec<&str> = head.expressions.iter().map(|e| e.name.as_str()).collect();
    ARKIT_NAMES
        .iter()
        .map(|name| {
            let shapes = head_shapes_for(name, &names);
            (!shapes.is_empty()).then(|| {
                let mut delta = vec![[0.0f32; 3]; head.vertex_count()];
                for s in shapes {
                    let shape = &head.expressions[s];
                    for (&v, d) in shape.vertices.iter().zip(&shape.deltas) {
                        for k in 0..3 {
                            delta[v as usize][k] += d[k];
                        }
                    }
                }
                delta
            })
        })
        .collect()
}

/// The head's expression weights (one per head shape) for ARKit weights: each head shape
/// takes the weight of the ARKit shape it belongs to (both halves of a split shape alike).
pub fn head_weights(head: &BlendshapeHead, arkit: &[f32; ARKIT_COUNT]) -> Vec<f32> {
    let names: Vec<&str> = head.expressions.iter().map(|e| e.name.as_str()).collect();
    let mut out = vec![0.0f32; names.len()];
    for (a, name) in ARKIT_NAMES.iter().enumerate() {
        for s in head_shapes_for(name, &names) {
            out[s] = arkit[a];
        }
    }
    out
}
