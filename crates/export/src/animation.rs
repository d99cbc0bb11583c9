//! [`Animation`]: what every exporter writes (template, face motion, optional head pose,
//! frame rate, audio name).

use hava_mesh::Mesh;
use hava_pose::{PoseRig, PoseTrack, Rotation};

use crate::error::{ExportError, Result};
use crate::frames::FrameSource;

/// A head-pose track and how it moves the mesh: vertex `v` of frame `i` is rotated by
/// `R(w_v p_i)` about `pivot` (see `hava_pose::apply`). `weights` (one per vertex, in
/// `[0, 1]`) give the neck falloff; `None` rotates every vertex rigidly.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadPose {
    pub track: PoseTrack,
    pub pivot: [f32; 3],
    pub weights: Option<Vec<f32>>,
}

/// An animation ready to export: the template mesh (topology, UVs, rest positions), face
/// motion per frame (vertices in the template's units, before head pose), an optional head
/// pose applied on top, the frame rate and the audio file it was made from.
///
/// Without a pose the frames are taken as final. With a pose, mesh sequences and
/// `vertices.npy` get the posed vertices, and the GLB gets the pose as node rotation
/// keyframes (see [`crate::glb`] for how per-vertex weights are kept).
pub struct Animation<'a> {
    template: &'a Mesh,
    frames: &'a dyn FrameSource,
    pose: Option<(&'a HeadPose, PoseRig)>,
    fps: f64,
    audio: Option<String>,
}

impl<'a> Animation<'a> {
    pub fn new(template: &'a Mesh, frames: &'a dyn FrameSource, fps: f64) -> Result<Self> {
        template.validate()?;
        if template.faces.is_empty() {
            return Err(ExportError::InvalidAnimation(
                "the template mesh has no faces".to_string(),
            ));
        }
        if frames.vertex_count() != template.num_vertices() {
            return Err(ExportError::InvalidAnimation(format!(
                "frames have {} vertices, the template has {}",
                frames.vertex_count(),
                template.num_vertices()
            )));
        }
        if frames.frame_count() == 0 {
            return Err(ExportError::InvalidAnimation(
                "the animation has no frames".to_string(),
            ));
        }
        if !(fps.is_finite() && fps > 0.0) {
            return Err(ExportError::InvalidAnimation(format!(
                "frame rate {fps} must be finite and > 0"
            )));
        }
        Ok(Self {
            template,
            frames,
            pose: None,
            fps,
            audio: None,
        })
    }

    /// Adds a head pose; its track must have one rotation per frame at this frame rate.
    pub fn with_pose(mut self, pose: &'a HeadPose) -> Result<Self> {
        if pose.track.len() != self.frame_count() {
            return Err(ExportError::InvalidAnimation(format!(
                "the pose track has {} frames, the animation {}",
                pose.track.len(),
                self.frame_count()
            )));
        }
        if (pose.track.fps() - self.fps).abs() > 1e-6 * self.fps {
            return Err(ExportError::InvalidAnimation(format!(
                "the pose track runs at {} fps, the animation at {} fps",
                pose.track.fps(),
                self.fps
            )));
        }
        if let Some(w) = &pose.weights
            && w.len() != self.vertex_count()
        {
            return Err(ExportError::InvalidAnimation(format!(
                "{} pose weights for {} vertices",
                w.len(),
                self.vertex_count()
            )));
        }
        let rig = PoseRig::new(pose.pivot, pose.weights.as_deref())?;
        self.pose = Some((pose, rig));
        Ok(self)
    }

    /// Names the audio the animation belongs to (recorded in the GLB's extras; a file name
    /// such as `speech.wav`, relative to the exported files).
    pub fn with_audio(mut self, name: impl Into<String>) -> Self {
        self.audio = Some(name.into());
        self
    }

    pub fn template(&self) -> &Mesh {
        self.template
    }

    pub fn frame_count(&self) -> usize {
        self.frames.frame_count()
    }

    pub fn vertex_count(&self) -> usize {
        self.template.num_vertices()
    }

    pub fn fps(&self) -> f64 {
        self.fps
    }

    pub fn pose(&self) -> Option<&HeadPose> {
        self.pose.as_ref().map(|(p, _)| *p)
    }

    pub fn audio(&self) -> Option<&str> {
        self.audio.as_deref()
    }

    /// The final vertices of frame `index`: face motion, then head pose.
    pub fn posed_frame(&self, index: usize, out: &mut [[f32; 3]]) -> Result<()> {
        self.check_frame_args(index, out.len())?;
        self.frames.read_frame(index, out)?;
        if let Some((pose, rig)) = &self.pose {
            rig.apply_in_place(out, pose.track.rotvecs()[index])?;
        }
        Ok(())
    }

    /// Frame `index` in the GLB head node's frame: the posed vertices with the rigid head
    /// rotation about the pivot undone, `c + R(p)^T (posed - c)`, so that the node rotation
    /// puts them back exactly. Equal to the face motion when the pose has no weights;
    /// otherwise it also holds the neck's counter-rotation.
    pub fn head_frame(&self, index: usize, out: &mut [[f32; 3]]) -> Result<()> {
        match &self.pose {
            Some((pose, _)) if pose.weights.is_some() => {
                self.posed_frame(index, out)?;
                let inverse = Rotation::from_rotvec(pose.track.rotvecs()[index])
                    .inverse()
                    .to_matrix();
                let c = pose.pivot.map(f64::from);
                for v in out.iter_mut() {
                    let d = [0, 1, 2].map(|a| f64::from(v[a]) - c[a]);
                    *v = [0, 1, 2].map(|r| {
                        (c[r] + inverse[r][0] * d[0] + inverse[r][1] * d[1] + inverse[r][2] * d[2])
                            as f32
                    });
                }
                Ok(())
            }
            _ => {
                self.check_frame_args(index, out.len())?;
                self.frames.read_frame(index, out)
            }
        }
    }

    fn check_frame_args(&self, index: usize, len: usize) -> Result<()> {
        if index >= self.frame_count() || len != self.vertex_count() {
            return Err(ExportError::InvalidAnimation(format!(
                "frame {index} of {} with a buffer of {len} vertices (expected {})",
                self.frame_count(),
                self.vertex_count()
            )));
        }
        Ok(())
    }
}
