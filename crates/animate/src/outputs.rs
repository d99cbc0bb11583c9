//! The file outputs as [`FrameSink`]s, all written inside the run's staging folder: the
//! streamed ones (the NPY arrays and the preview video, written frame by frame) and the
//! exports made once the clip is complete (pose.npy; OBJ, PLY and the template's GLB read
//! back from the streamed face motion; the ICT head's GLB and the ARKit files from the
//! collected weights).

use std::path::{Path, PathBuf};

use hava_arkit::{ARKIT_COUNT, ArkitSolver};
use hava_export::{
    Animation, GlbOptions, HeadPose, NpyFrames, NpyStreamWriter, SequenceOptions, write_glb,
    write_obj_sequence, write_ply_sequence, write_pose_npy,
};
use hava_mesh::{BlendshapeHead, Mesh};
use hava_render::{PreviewOutcome, PreviewSettings, PreviewWriter, RenderOptions, Renderer};

use crate::animator::Animator;
use crate::arkit::{ArkitJob, write_arkit, write_head_glb};
use crate::error::{AnimateError, Result};
use crate::options::{Format, speech_stem};
use crate::report::Output;
use crate::sink::{Clip, Finished, Frame, FrameSink};

/// A boxed sink borrowing from the animator.
pub(crate) type Sink<'a> = Box<dyn FrameSink + 'a>;

/// The file sinks for the animator's formats, writing into `dir`: those that stream frame
/// by frame, and the exports made when the clip is complete (each list in the order its
/// outputs are reported).
pub(crate) fn file_sinks<'a>(
    animator: &'a Animator,
    dir: &Path,
) -> Result<(Vec<Sink<'a>>, Vec<Sink<'a>>)> {
    let options = animator.options();
    let formats = animator.formats();
    let has = |f: Format| formats.contains(&f);
    let ict = animator.ict();
    let stem = speech_stem(&options.speech);
    let audio_name = options
        .speech
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let shown = animator.shown_mesh();
    // OBJ, PLY and the template's GLB read the face motion back when the whole sequence is
    // there; the ICT head's GLB and the ARKit files are made from the streamed weights.
    let needs_frames = has(Format::Obj) || has(Format::Ply) || (has(Format::Glb) && ict.is_none());
    let mut streams: Vec<Sink<'a>> = Vec::new();
    if has(Format::Npy) || needs_frames {
        streams.push(Box::new(StreamedArrays::new(
            dir,
            has(Format::Npy),
            ict.is_some(),
        )));
    }
    if has(Format::Mp4) {
        streams.push(Box::new(PreviewVideo::new(
            animator,
            dir.join(format!("{stem}.mp4")),
        )?));
    }
    let mut exports: Vec<Sink<'a>> = Vec::new();
    if has(Format::Npy) {
        exports.push(Box::new(PoseNpy {
            path: dir.join("pose.npy"),
        }));
    }
    for format in [Format::Obj, Format::Ply] {
        if has(format) {
            exports.push(Box::new(MeshSequence {
                format,
                dir: dir.join(format.name()),
                mesh: shown,
                fps: options.fps,
                audio_name: audio_name.clone(),
            }));
        }
    }
    let mut head_glb = None;
    if has(Format::Glb) {
        let path = dir.join(format!("{stem}.glb"));
        match ict {
            Some(ict) => {
                head_glb = Some(HeadGlb {
                    head: ict.head,
                    lips: animator.lips(),
                    fps: options.fps,
                    path,
                    audio_name: audio_name.clone(),
                })
            }
            None => exports.push(Box::new(TemplateGlb {
                mesh: shown,
                metres_per_unit: animator
                    .template()
                    .likely_units()
                    .metres_per_unit()
                    .unwrap_or(1.0),
                fps: options.fps,
                path,
                audio_name,
            })),
        }
    }
    let arkit_files = animator
        .arkit()
        .filter(|_| has(Format::Arkit))
        .map(|(head, solver)| ArkitFiles {
            head,
            solver,
            fps: options.fps,
            dir: dir.to_path_buf(),
        });
    if head_glb.is_some() || arkit_files.is_some() {
        exports.push(Box::new(ArkitExports {
            weights: Vec::new(),
            head_glb,
            arkit_files,
        }));
    }
    Ok((streams, exports))
}

/// `face_motion.npy` (the shown mesh without pose; also the read-back source of the
/// exports, removed afterwards when NPY was not asked for), `vertices.npy` (posed) and,
/// with the ICT head, `landmarks.npy` (the network's own motion).
struct StreamedArrays {
    dir: PathBuf,
    /// NPY was asked for (otherwise only the face motion is written, for the exports).
    npy: bool,
    landmarks: bool,
    shown_vertices: usize,
    template_vertices: usize,
    face_writer: Option<NpyStreamWriter>,
    vertices_writer: Option<NpyStreamWriter>,
    landmarks_writer: Option<NpyStreamWriter>,
}

impl StreamedArrays {
    fn new(dir: &Path, npy: bool, ict: bool) -> Self {
        Self {
            dir: dir.to_path_buf(),
            npy,
            landmarks: ict && npy,
            shown_vertices: 0,
            template_vertices: 0,
            face_writer: None,
            vertices_writer: None,
            landmarks_writer: None,
        }
    }
}

impl FrameSink for StreamedArrays {
    fn begin(&mut self, clip: &Clip) -> Result<()> {
        self.shown_vertices = clip.mesh.num_vertices();
        self.template_vertices = clip.template_vertices;
        let frames = clip.frames;
        let create = |wanted: bool, name: &str, vertices: usize| {
            wanted
                .then(|| NpyStreamWriter::create(self.dir.join(name), &[frames, vertices, 3]))
                .transpose()
        };
        self.face_writer = create(true, "face_motion.npy", self.shown_vertices)?;
        self.vertices_writer = create(self.npy, "vertices.npy", self.shown_vertices)?;
        self.landmarks_writer = create(self.landmarks, "landmarks.npy", self.template_vertices)?;
        Ok(())
    }

    fn frame(&mut self, frame: &Frame) -> Result<()> {
        if let Some(w) = self.landmarks_writer.as_mut() {
            w.write_frame(frame.face)?;
        }
        if let Some(w) = self.face_writer.as_mut() {
            w.write_frame(frame.shown)?;
        }
        if let Some(w) = self.vertices_writer.as_mut() {
            w.write_frame(frame.posed)?;
        }
        Ok(())
    }

    fn finish(self: Box<Self>, finished: &mut Finished) -> Result<Vec<Output>> {
        let mut outputs = Vec::new();
        let face_path = self.face_writer.map(NpyStreamWriter::finish).transpose()?;
        let shape = format!("T x {} x 3 float32", self.shown_vertices);
        if let (Some(w), Some(face_path)) = (self.vertices_writer, &face_path) {
            outputs.push(Output::new(
                Format::Npy,
                w.finish()?,
                &format!("posed vertices ({shape})"),
            ));
            outputs.push(Output::new(
                Format::Npy,
                face_path.clone(),
                &format!("face motion without head pose ({shape})"),
            ));
        }
        if let Some(w) = self.landmarks_writer {
            outputs.push(Output::new(
                Format::Npy,
                w.finish()?,
                &format!(
                    "the network's face motion, without head pose (T x {} x 3 float32)",
                    self.template_vertices
                ),
            ));
        }
        finished.face_motion = face_path;
        Ok(outputs)
    }
}

/// `<stem>.mp4` with the speech as soundtrack (PNG frames without ffmpeg): every `step`-th
/// posed frame, drawn and encoded on a thread of its own ([`PreviewThread`]) so that the
/// next frames are animated meanwhile (drawn in the caller's thread, they left a core of
/// two idle while it animated).
struct PreviewVideo {
    /// Until [`FrameSink::begin`] hands it to the thread.
    renderer: Option<Renderer>,
    settings: PreviewSettings,
    /// The video shows every `step`-th frame ([`crate::VideoOptions::frame_step`]).
    step: usize,
    size: u32,
    path: PathBuf,
    thread: Option<PreviewThread>,
}

/// Frames queued for the drawing thread: enough to keep it busy while a frame is animated,
/// few enough that memory stays flat (a posed ICT head is 320 KB).
const PREVIEW_QUEUE: usize = 3;

/// The thread drawing and encoding the preview: it takes posed frames from `frames` and
/// returns its writer, still to finish, once they stop coming (or its first error).
struct PreviewThread {
    frames: std::sync::mpsc::SyncSender<Vec<[f32; 3]>>,
    handle: std::thread::JoinHandle<Result<PreviewWriter>>,
}

impl PreviewThread {
    fn spawn(renderer: Renderer, mut writer: PreviewWriter, path: &Path) -> Result<Self> {
        let (frames, queue) = std::sync::mpsc::sync_channel::<Vec<[f32; 3]>>(PREVIEW_QUEUE);
        let handle = std::thread::Builder::new()
            .name("hava-preview".into())
            .spawn(move || {
                for vertices in queue {
                    writer.push_frame(renderer.render(&vertices)?)?;
                }
                Ok(writer)
            })
            .map_err(|e| AnimateError::io(path, "cannot start the preview video's thread", e))?;
        Ok(Self { frames, handle })
    }

    /// Queues one frame; `false` when the thread has stopped (on an error, which
    /// [`PreviewThread::join`] returns).
    fn send(&self, vertices: Vec<[f32; 3]>) -> bool {
        self.frames.send(vertices).is_ok()
    }

    /// Waits for the queued frames; the writer to finish, or the thread's error.
    fn join(self) -> Result<PreviewWriter> {
        drop(self.frames);
        match self.handle.join() {
            Ok(result) => result,
            Err(panic) => std::panic::resume_unwind(panic),
        }
    }
}

impl PreviewVideo {
    fn new(animator: &Animator, path: PathBuf) -> Result<Self> {
        let options = animator.options();
        let render_options = RenderOptions {
            width: options.video.size,
            height: options.video.size,
            supersample: options.video.supersample,
            ..RenderOptions::default()
        };
        let renderer = match animator.ict() {
            Some(ict) => ict.renderer(render_options, animator.lips())?,
            None => Renderer::new(animator.template(), render_options)?,
        };
        let step = options.video.frame_step(options.fps)?;
        let mut settings =
            PreviewSettings::new(options.fps / step as f64).with_audio(&options.speech);
        settings.force_png_frames = options.video.force_png_frames;
        settings.ffmpeg = options.video.ffmpeg.clone();
        Ok(Self {
            renderer: Some(renderer),
            settings,
            step,
            size: options.video.size,
            path,
            thread: None,
        })
    }
}

impl FrameSink for PreviewVideo {
    fn begin(&mut self, _clip: &Clip) -> Result<()> {
        let writer = PreviewWriter::create(&self.path, self.size, self.size, &self.settings)?;
        if let Some(renderer) = self.renderer.take() {
            self.thread = Some(PreviewThread::spawn(renderer, writer, &self.path)?);
        }
        Ok(())
    }

    fn frame(&mut self, frame: &Frame) -> Result<()> {
        if !frame.index.is_multiple_of(self.step) {
            return Ok(());
        }
        let Some(thread) = &self.thread else {
            return Ok(());
        };
        if thread.send(frame.posed.as_chunks::<3>().0.to_vec()) {
            return Ok(());
        }
        // The thread stopped: its error (dropping its writer removed the partial video).
        match self.thread.take() {
            Some(thread) => thread.join().map(drop),
            None => Ok(()),
        }
    }

    fn finish(mut self: Box<Self>, finished: &mut Finished) -> Result<Vec<Output>> {
        let Some(thread) = self.thread.take() else {
            return Ok(Vec::new());
        };
        let outcome = thread.join()?.finish()?;
        let (path, note) = match &outcome {
            PreviewOutcome::Video { path, .. } => (
                path.clone(),
                format!("preview video, {} fps", self.settings.fps),
            ),
            PreviewOutcome::PngFrames { dir, .. } => {
                finished.warnings.push(outcome.to_string());
                (dir.clone(), outcome.to_string())
            }
        };
        Ok(vec![Output::new(Format::Mp4, path, &note)])
    }
}

impl Drop for PreviewVideo {
    /// A run that fails elsewhere stops the thread here, before the staging folder goes:
    /// its writer, dropped unfinished, stops ffmpeg and removes the partial video.
    fn drop(&mut self) {
        if let Some(PreviewThread { frames, handle }) = self.thread.take() {
            drop(frames);
            // Its outcome is moot: the run is failing already.
            let _ = handle.join();
        }
    }
}

/// `pose.npy`: the applied head pose track (nothing without a pose).
struct PoseNpy {
    path: PathBuf,
}

impl FrameSink for PoseNpy {
    fn frame(&mut self, _frame: &Frame) -> Result<()> {
        Ok(())
    }

    fn finish(self: Box<Self>, finished: &mut Finished) -> Result<Vec<Output>> {
        let Some(track) = finished.track else {
            return Ok(Vec::new());
        };
        let path = write_pose_npy(track, &self.path)?;
        Ok(vec![Output::new(
            Format::Npy,
            path,
            "head pose (T x 3 axis-angle radians)",
        )])
    }
}

/// The streamed face motion read back through a memory map, with the head pose and the
/// audio's name, for the formats that make several passes.
fn read_back<'f>(
    mesh: &'f Mesh,
    frames: &'f NpyFrames,
    fps: f64,
    pose: Option<&'f HeadPose>,
    audio_name: &str,
) -> Result<Animation<'f>> {
    let mut animation = Animation::new(mesh, frames, fps)?;
    if let Some(pose) = pose {
        animation = animation.with_pose(pose)?;
    }
    Ok(animation.with_audio(audio_name.to_string()))
}

/// The streamed face motion's file; its sink comes first in the streamed outputs.
fn face_motion<'f>(finished: &'f Finished) -> &'f Path {
    finished
        .face_motion
        .as_deref()
        .expect("the face motion is streamed for these formats")
}

/// `obj/00000.obj, ...` or `ply/00000.ply, ...`: the posed shown mesh per frame.
struct MeshSequence<'a> {
    format: Format,
    dir: PathBuf,
    mesh: &'a Mesh,
    fps: f64,
    audio_name: String,
}

impl FrameSink for MeshSequence<'_> {
    fn frame(&mut self, _frame: &Frame) -> Result<()> {
        Ok(())
    }

    fn finish(self: Box<Self>, finished: &mut Finished) -> Result<Vec<Output>> {
        finished.progress.phase(&format!("writing {}", self.format));
        let frames = NpyFrames::open(face_motion(finished))?;
        let animation = read_back(
            self.mesh,
            &frames,
            self.fps,
            finished.head_pose,
            &self.audio_name,
        )?;
        let report = if self.format == Format::Obj {
            write_obj_sequence(&animation, &self.dir, &SequenceOptions::default())?
        } else {
            write_ply_sequence(&animation, &self.dir, &SequenceOptions::default())?
        };
        Ok(vec![Output::new(
            self.format,
            self.dir,
            &format!("{} files", report.files),
        )])
    }
}

/// `<stem>.glb` of the template: its face motion as morph targets, a rotating head node.
struct TemplateGlb<'a> {
    mesh: &'a Mesh,
    metres_per_unit: f64,
    fps: f64,
    path: PathBuf,
    audio_name: String,
}

impl FrameSink for TemplateGlb<'_> {
    fn frame(&mut self, _frame: &Frame) -> Result<()> {
        Ok(())
    }

    fn finish(self: Box<Self>, finished: &mut Finished) -> Result<Vec<Output>> {
        finished.progress.phase("writing glb");
        let frames = NpyFrames::open(face_motion(finished))?;
        let animation = read_back(
            self.mesh,
            &frames,
            self.fps,
            finished.head_pose,
            &self.audio_name,
        )?;
        let glb_options = GlbOptions {
            metres_per_unit: self.metres_per_unit,
            ..GlbOptions::default()
        };
        let report = write_glb(&animation, &self.path, &glb_options)?;
        if let Some(w) = &report.warning {
            finished.warnings.push(w.clone());
        }
        Ok(vec![Output::new(
            Format::Glb,
            self.path,
            &format!(
                "{} morph targets, max error {:.4} mm",
                report.morph_targets, report.max_error_mm
            ),
        )])
    }
}

/// The exports made from the whole sequence of ARKit weights (the ICT head's GLB, the
/// ARKit files): the frames' weights collected once for both.
struct ArkitExports<'a> {
    weights: Vec<[f32; ARKIT_COUNT]>,
    head_glb: Option<HeadGlb<'a>>,
    arkit_files: Option<ArkitFiles<'a>>,
}

impl FrameSink for ArkitExports<'_> {
    fn frame(&mut self, frame: &Frame) -> Result<()> {
        if let Some(w) = frame.arkit {
            self.weights.push(*w);
        }
        Ok(())
    }

    fn finish(self: Box<Self>, finished: &mut Finished) -> Result<Vec<Output>> {
        let mut outputs = Vec::new();
        if let Some(glb) = self.head_glb {
            outputs.push(glb.write(&self.weights, finished)?);
        }
        if let Some(files) = self.arkit_files {
            outputs.extend(files.write(self.weights, finished)?);
        }
        Ok(outputs)
    }
}

/// `<stem>.glb` of the ICT head: its 52 ARKit-named morph targets driven by the weights.
struct HeadGlb<'a> {
    head: &'a BlendshapeHead,
    lips: &'a [usize],
    fps: f64,
    path: PathBuf,
    audio_name: String,
}

impl HeadGlb<'_> {
    fn write(self, weights: &[[f32; ARKIT_COUNT]], finished: &mut Finished) -> Result<Output> {
        finished.progress.phase("writing glb");
        let audio = Some(self.audio_name.as_str()).filter(|a| !a.is_empty());
        let bytes = write_head_glb(
            self.head,
            self.lips,
            weights,
            self.fps,
            finished.head_pose,
            audio,
            &self.path,
        )?;
        Ok(Output::new(
            Format::Glb,
            self.path,
            &format!(
                "the ICT head with the 52 ARKit-named morph targets, animated ({:.1} MB)",
                bytes as f64 / 1e6
            ),
        ))
    }
}

/// `arkit.json`, `arkit.csv` and `arkit.png` from the weights.
struct ArkitFiles<'a> {
    head: &'a BlendshapeHead,
    solver: &'a ArkitSolver,
    fps: f64,
    dir: PathBuf,
}

impl ArkitFiles<'_> {
    fn write(
        self,
        weights: Vec<[f32; ARKIT_COUNT]>,
        finished: &mut Finished,
    ) -> Result<Vec<Output>> {
        finished.progress.phase("writing arkit");
        write_arkit(ArkitJob {
            head: self.head,
            solver: self.solver,
            weights,
            pose: finished.head_pose,
            fps: self.fps,
            dir: &self.dir,
        })
    }
}
