//! Subjects driven through a blendshape head (ICT-FaceKit, `assets/ict`) instead of the
//! rig: each subject is one of the head's identities (its identity modes drawn from
//! N(0, 1)), each frame the head wearing ARKit-52 weights made from the frame's controls
//! ([`arkit_weights`]), seen at the template's landmarks (the default face's 468 vertices
//! as points on the head's surface) and carried into the template's frame.
//!
//! What that buys: the corpus's motion is exactly what the head's shapes can express, so
//! the ARKit solver gives back the weights that made it (they are saved per frame as
//! truth), and a model trained on it moves the ICT head as a sculptor's shapes do; the
//! subjects are real head shapes (scans), not smooth deformations of one template.
//!
//! Every subject rests with the template's own rest expression (for the default face,
//! lips 5.5 mm apart: jawOpen 0.13), so the network learns motion relative to a resting
//! mouth as it meets it at inference.

use hava_arkit::{ARKIT_COUNT, ArkitSolver, SolverOptions, arkit_deltas, arkit_index};
use hava_mesh::BlendshapeHead;

use crate::error::{Result, SynthError};
use crate::motion::FaceControls;
use hava_rng::SplitMix64;

/// How far each identity mode is drawn (its coefficients are ~N(0, 1) over ICT's scans),
/// and where the draw is cut.
const IDENTITY_CLAMP: f64 = 2.5;

/// A subject's speaking style: how far it moves its jaw, rounds and spreads its lips
/// relative to the table in [`arkit_weights`] (people differ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    pub jaw: f64,
    pub round: f64,
    pub spread: f64,
}

impl Default for Style {
    fn default() -> Self {
        Self {
            jaw: 1.0,
            round: 1.0,
            spread: 1.0,
        }
    }
}

/// ARKit-52 weights for one frame's controls. The table (module `viseme`'s parameters to
/// ARKit's shapes): the jaw opens from the rest by `0.35 * jaw` (0.9, an open vowel, is
/// 13 mm on ICT's head, as the rig's corpus opens); closure and labiodental contact close
/// the lips over whatever the jaw does (`mouthClose = contact * jawOpen`, as ARKit defines
/// it) and a bilabial presses them (`mouthPress 0.4`); a labiodental rolls the lower lip in
/// (`mouthRollLower 0.5`) and lifts the upper a little (`mouthUpperUp 0.2`); rounding is
/// `mouthPucker 0.9` plus `mouthFunnel` as the jaw opens (an open /o/ funnels, a close /u/
/// purses); spreading is `mouthStretch 0.45` and `mouthSmile 0.25`; the blink closes both
/// eyes; a brow raise lifts the inner (0.7) and outer (0.5) brows, a negative one lowers them.
pub fn arkit_weights(c: &FaceControls, rest_jaw: f64, style: Style) -> [f32; ARKIT_COUNT] {
    let v = c.viseme;
    let mut w = [0.0f64; ARKIT_COUNT];
    let mut set = |name: &str, value: f64| {
        let a = arkit_index(name).expect("an ARKit name");
        w[a] = value.clamp(0.0, 1.0);
    };
    let jaw = (rest_jaw + 0.35 * v.jaw.clamp(0.0, 1.0) * style.jaw).clamp(0.0, 1.0);
    let contact = v.close.max(0.85 * v.bite).clamp(0.0, 1.0);
    set("jawOpen", jaw);
    set("mouthClose", contact * jaw);
    for side in ["Left", "Right"] {
        set(&format!("mouthPress{side}"), 0.4 * v.close);
        set(&format!("mouthUpperUp{side}"), 0.2 * v.bite);
        set(
            &format!("mouthStretch{side}"),
            0.45 * v.spread * style.spread,
        );
        set(&format!("mouthSmile{side}"), 0.25 * v.spread * style.spread);
        set(&format!("eyeBlink{side}"), c.blink);
        set(&format!("browOuterUp{side}"), 0.5 * c.brow.max(0.0));
        set(&format!("browDown{side}"), (-c.brow).max(0.0));
    }
    set("mouthRollLower", 0.5 * v.bite);
    set("mouthPucker", 0.9 * v.round * style.round);
    set(
        "mouthFunnel",
        0.5 * v.round * style.round * (2.0 * v.jaw).min(1.0),
    );
    set("browInnerUp", 0.7 * c.brow.max(0.0));
    w.map(|x| x as f32)
}

/// The head, laid onto a template: its shapes at the template's landmarks, in the
/// template's frame and units.
#[derive(Debug, Clone)]
pub struct IctFaces {
    head: BlendshapeHead,
    /// Head frame (metres) to template frame (template units): `[s R | t]`.
    to_template: [[f64; 4]; 4],
    /// Each ARKit shape at the landmarks, in the template's frame (`None`: the head has none).
    deltas: Vec<Option<Vec<[f32; 3]>>>,
    /// The template's rest expression (the solver's: jawOpen for parted lips).
    rest: [f32; ARKIT_COUNT],
}

impl IctFaces {
    /// Lays `head` onto `template` (the head's landmark topology) of `units_per_mm`.
    pub fn new(head: BlendshapeHead, template: &[[f32; 3]], units_per_mm: f64) -> Result<Self> {
        if !(units_per_mm.is_finite() && units_per_mm > 0.0) {
            return Err(SynthError::InvalidOptions(format!(
                "units per mm {units_per_mm} must be > 0"
            )));
        }
        let metres_per_unit = 1e-3 / units_per_mm;
        let in_metres: Vec<[f32; 3]> = template
            .iter()
            .map(|p| p.map(|x| (f64::from(x) * metres_per_unit) as f32))
            .collect();
        let solver = ArkitSolver::fit(&head, &in_metres, SolverOptions::default())?;
        let mut to_template = solver.head_to_template();
        for row in &mut to_template[..3] {
            for x in row.iter_mut() {
                *x /= metres_per_unit;
            }
        }
        let linear = |p: [f32; 3]| -> [f32; 3] {
            std::array::from_fn(|r| {
                (0..3)
                    .map(|c| to_template[r][c] * f64::from(p[c]))
                    .sum::<f64>() as f32
            })
        };
        let deltas = arkit_deltas(&head)
            .into_iter()
            .map(|d| d.map(|d| head.landmarks(&d).into_iter().map(linear).collect()))
            .collect();
        Ok(Self {
            rest: solver.rest_weights(),
            head,
            to_template,
            deltas,
        })
    }

    /// The rest expression's weights (what a pause looks like).
    pub fn rest(&self) -> &[f32; ARKIT_COUNT] {
        &self.rest
    }

    /// The rest's jawOpen.
    pub fn rest_jaw(&self) -> f64 {
        f64::from(self.rest[arkit_index("jawOpen").expect("an ARKit name")])
    }

    /// Subject `index`'s template: identity coefficients drawn (seeded) from N(0, 1), cut
    /// at 2.5, the head wearing the rest expression, at the landmarks; with its style.
    pub fn subject(&self, seed: u64, index: usize) -> Result<(Vec<[f32; 3]>, Style)> {
        let mut rng = SplitMix64::derive(seed, "ict-identity", index as u64);
        let identity: Vec<f32> = (0..self.head.identities.len())
            .map(|_| rng.normal().clamp(-IDENTITY_CLAMP, IDENTITY_CLAMP) as f32)
            .collect();
        let shape = self.head.identity_shape(&identity)?;
        let template: Vec<[f32; 3]> = self
            .head
            .landmarks(&shape)
            .into_iter()
            .map(|p| {
                std::array::from_fn(|r| {
                    ((0..3)
                        .map(|c| self.to_template[r][c] * f64::from(p[c]))
                        .sum::<f64>()
                        + self.to_template[r][3]) as f32
                })
            })
            .collect();
        let mut template = template;
        self.add(&mut template, &self.rest);
        let style = Style {
            jaw: rng.range(0.85, 1.15),
            round: rng.range(0.85, 1.15),
            spread: rng.range(0.8, 1.2),
        };
        Ok((template, style))
    }

    /// Writes `rest` wearing `weights` (relative to the rest expression) into `out`.
    pub fn deform(&self, rest: &[[f32; 3]], weights: &[f32; ARKIT_COUNT], out: &mut [[f32; 3]]) {
        out.copy_from_slice(rest);
        let mut relative = *weights;
        for (r, w) in relative.iter_mut().zip(&self.rest) {
            *r -= w;
        }
        self.add(out, &relative);
    }

    fn add(&self, points: &mut [[f32; 3]], weights: &[f32; ARKIT_COUNT]) {
        for (delta, &w) in self.deltas.iter().zip(weights) {
            let (Some(delta), true) = (delta, w != 0.0) else {
                continue;
            };
            for (p, d) in points.iter_mut().zip(delta) {
                for k in 0..3 {
                    p[k] += w * d[k];
                }
            }
        }
    }

    pub fn num_vertices(&self) -> usize {
        self.head.landmarks.triangles.len()
    }
}
