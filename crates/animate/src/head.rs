//! The ICT head as the character (the default, `--head ict`): the network moves the
//! default face's 468 vertices; each frame of that motion is solved into ARKit-52 weights
//! (hava-arkit, frame by frame as the chunks come), and the weights drive ICT-FaceKit's full
//! head, eyes, teeth and tongue included. The head pose turns it about the template's pivot
//! carried onto the head. Everything downstream (NPY, OBJ, PLY, the preview) sees the head
//! as just another mesh, so it shares the template's export paths.

use hava_arkit::{ARKIT_COUNT, ArkitSolver, SolverOptions, head_weights};
use hava_mesh::{BlendshapeHead, BoundingBox, Mesh};
use hava_pose::HeightFalloff;
use hava_render::{FrontFaces, RenderOptions, Renderer, head_colours};

use crate::error::{AnimateError, Result};
use crate::options::PoseWeights;
use crate::template::{HeadRig, read_pose_weights};

/// Metres per unit of `template` (the solver and the ICT head work in metres).
pub(crate) fn metres_per_unit(template: &Mesh) -> f32 {
    template.likely_units().metres_per_unit().unwrap_or(1.0) as f32
}

/// `points` in metres.
pub(crate) fn in_metres(points: &[[f32; 3]], metres: f32) -> Vec<[f32; 3]> {
    points.iter().map(|p| p.map(|x| x * metres)).collect()
}

/// The ARKit solver for animations of `template` on `head`'s basis.
pub(crate) fn solver_for(head: &BlendshapeHead, template: &Mesh) -> Result<ArkitSolver> {
    let metres = metres_per_unit(template);
    Ok(ArkitSolver::fit(
        head,
        &in_metres(&template.vertices, metres),
        SolverOptions::default(),
    )?)
}

/// Whether `template` has the head's landmark topology (checked before any work).
pub(crate) fn template_fits(
    head: &BlendshapeHead,
    template: &Mesh,
) -> std::result::Result<(), String> {
    let want = head.landmarks.triangles.len();
    if template.num_vertices() == want {
        Ok(())
    } else {
        Err(format!(
            "the ICT head and ARKit output need a template of the default face's topology ({want} vertices); this one has {}",
            template.num_vertices()
        ))
    }
}

/// The renderer `hava animate`'s preview draws `head` with (framing, palette, winding),
/// for callers that draw it outside a run, such as `hava bench`.
pub fn ict_preview_renderer(
    head: &BlendshapeHead,
    options: RenderOptions,
    lips: &[usize],
) -> Result<Renderer> {
    let mesh = head.drawn_mesh();
    IctHead { head, mesh: &mesh }.renderer(options, lips)
}

/// How much wider and taller than the default face's landmarks the preview frames.
const FRAME_GROWTH: f32 = 1.3;

/// The ICT head as the outputs show it.
#[derive(Clone, Copy)]
pub(crate) struct IctHead<'a> {
    pub head: &'a BlendshapeHead,
    /// The neutral head with the overlay triangles left out (every vertex kept): the
    /// head's [`BlendshapeHead::drawn_mesh`].
    pub mesh: &'a Mesh,
}

impl IctHead<'_> {
    /// Appends the head's vertices (metres, flattened) for one frame's ARKit weights.
    pub fn push_frame(&self, weights: &[f32; ARKIT_COUNT], out: &mut Vec<f32>) -> Result<()> {
        let mut frame = self.head.mesh.vertices.clone();
        self.head
            .add_expression(&mut frame, &head_weights(self.head, weights))?;
        out.extend_from_slice(frame.as_flattened());
        Ok(())
    }

    /// The head pose on the head: the template rig's pivot carried into the head's frame;
    /// weights per `weights` (auto: the height falloff below the pivot, so the neck turns
    /// less than the head).
    pub fn head_rig(
        &self,
        solver: &ArkitSolver,
        template_rig: &HeadRig,
        metres: f32,
        weights: &PoseWeights,
    ) -> Result<HeadRig> {
        let pivot = solver.template_to_head(template_rig.pivot.map(|x| x * metres));
        let vertices = &self.mesh.vertices;
        let (weights, from) = match weights {
            PoseWeights::Rigid => (None, "rigid (all 1)".to_string()),
            PoseWeights::File(path) => (
                Some(read_pose_weights(path, vertices.len())?),
                format!("weights from {}", path.display()),
            ),
            PoseWeights::Auto => (
                Some(HeightFalloff::for_mesh(vertices, pivot)?.weights(vertices)?),
                "height falloff (1 above the pivot, 0.2 at the neck's lowest vertex)".to_string(),
            ),
        };
        Ok(HeadRig {
            pivot,
            weights,
            description: format!(
                "ICT head; pivot: the template's ({}) carried onto the head; weights: {from}",
                template_rig.description
            ),
        })
    }

    /// A preview renderer framed on the face, painted by hava-render's head palette
    /// (`lips`: the default face's lip vertices, tinted), without the eyelashes.
    pub fn renderer(&self, options: RenderOptions, lips: &[usize]) -> Result<Renderer> {
        // The default face's extent on the head, widened to take in the ears and brow.
        let landmarks = self.head.landmarks(&self.mesh.vertices);
        let face = BoundingBox::of(&landmarks)
            .ok_or_else(|| AnimateError::Option("the head has no landmarks".into()))?;
        let (centre, size) = (face.centre(), face.size());
        let half = [0, 1, 2].map(|k| 0.5 * size[k] * FRAME_GROWTH);
        let bbox = BoundingBox {
            min: [0, 1, 2].map(|k| centre[k] - half[k]),
            max: [0, 1, 2].map(|k| centre[k] + half[k]),
        };
        let options = RenderOptions {
            // ICT's triangles wind counter-clockwise seen from outside (OBJ's convention).
            front_faces: FrontFaces::CounterClockwise,
            ..options
        };
        Ok(
            Renderer::framed_on(&self.head.preview_mesh(), options, &bbox)?
                .with_vertex_colours(head_colours(self.head, lips))?,
        )
    }
}
