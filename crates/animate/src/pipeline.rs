//! The run: decode, pose track, stage 1 chunk by chunk with streamed outputs, exports from
//! the streamed face motion, and an all-or-nothing move of the results into place.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use hava_arkit::ArkitSolver;
use hava_engine::{PsmEngine, Stage1Engine, Workspace};
use hava_export::{
    Animation, GlbOptions, HeadPose, NpyFrames, NpyStreamWriter, SequenceOptions, write_glb,
    write_obj_sequence, write_ply_sequence, write_pose_npy,
};
use hava_features::backends::LogMel;
use hava_mesh::{BlendshapeHead, Mesh};
use hava_model::{Checkpoint, Device, Expected, ModelError, Stage1, Tensor};
use hava_pose::{Boundary, GaussianSmoothing, PoseRig, PoseTrack};
use hava_render::{PreviewSettings, PreviewWriter, RenderOptions, Renderer};

use crate::arkit::{ArkitJob, write_arkit, write_head_glb};
use crate::error::{AnimateError, Result};
use crate::head::{IctHead, in_metres, metres_per_unit, solver_for, template_fits};
use crate::options::{
    AnimateOptions, Format, HeadChoice, PoseSource, PoseWeights, Stage1Path, speech_stem,
};
use crate::report::{AnimateReport, Output, PoseSummary, Timings};
use crate::stream::{
    FeatureStream, SAMPLE_RATE, SegmentPlan, Timeline, frame_rows, stage1_windows,
};
use crate::template::{
    default_head_path, default_model_path, default_template_path, find_rig, head_rig, lip_vertices,
};

/// What a progress callback is told.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    pub stage: Stage,
    /// Units done and in total (frames for the model stages, 1 for one-shot steps).
    pub done: u64,
    pub total: u64,
}

/// The steps of a run, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Reading the template, checkpoint and speech.
    Loading,
    /// PsM over the speech (model-rate frames).
    Pose,
    /// Stage 1, pose and streamed outputs (output frames).
    Animate,
    /// Writing one format from the streamed face motion.
    Export(Format),
}

impl Stage {
    pub fn label(self) -> String {
        match self {
            Stage::Loading => "loading".into(),
            Stage::Pose => "head pose".into(),
            Stage::Animate => "animating".into(),
            Stage::Export(f) => format!("writing {f}"),
        }
    }
}

/// Removes the staging folder unless the run got to the end.
struct Staging {
    dir: PathBuf,
    committed: bool,
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// Stage 1 in one of its two implementations.
enum Stage1Runner {
    Engine(Box<Stage1Engine>, Workspace),
    Reference(Box<Stage1>, Tensor),
}

impl Stage1Runner {
    fn forward(&mut self, windows: &[f32], template: &[f32], out: &mut [f32]) -> Result<()> {
        match self {
            Stage1Runner::Engine(engine, ws) => {
                engine.forward_into(ws, windows, Some(template), out)?;
            }
            Stage1Runner::Reference(model, template) => {
                let cfg = model.config();
                let (w, d) = (cfg.features.window, cfg.features.dim);
                let frames = windows.len() / (w * d);
                let x = Tensor::from_slice(windows, (frames, w, d), &Device::Cpu)
                    .map_err(ModelError::from)?;
                let y = model.forward(&x, template)?;
                let values = y
                    .flatten_all()
                    .and_then(|t| t.to_vec1::<f32>())
                    .map_err(ModelError::from)?;
                out.copy_from_slice(&values);
            }
        }
        Ok(())
    }

    fn buffer_bytes(&self) -> usize {
        match self {
            Stage1Runner::Engine(_, ws) => ws.allocated_bytes(),
            Stage1Runner::Reference(..) => 0,
        }
    }
}

fn as_vertices(flat: &mut [f32]) -> &mut [[f32; 3]] {
    let (chunks, rest) = flat.as_chunks_mut::<3>();
    debug_assert!(rest.is_empty());
    chunks
}

/// The checkpoint's training frame rate: provenance `mesh_fps` (top level or under
/// `extra`), else VOCASET's 60.
fn provenance_fps(ck: &Checkpoint) -> Option<f64> {
    let p = &ck.meta.provenance;
    ["/mesh_fps", "/extra/mesh_fps", "/fps", "/extra/fps"]
        .iter()
        .find_map(|ptr| p.pointer(ptr).and_then(serde_json::Value::as_f64))
        .filter(|f| f.is_finite() && *f > 0.0 && *f <= 240.0)
}

/// A Gaussian filter of `sigma` frames with taps out to 4 sigma (at least the paper's 29).
fn smoothing(sigma: f64) -> Result<GaussianSmoothing> {
    let half = ((4.0 * sigma).ceil() as usize).max(14);
    Ok(GaussianSmoothing::new(
        sigma,
        2 * half + 1,
        Boundary::Reflect,
    )?)
}

/// Runs the whole pipeline; `progress` is called as work completes.
pub fn run(options: &AnimateOptions, progress: &mut dyn FnMut(Progress)) -> Result<AnimateReport> {
    options.validate()?;
    let started = Instant::now();
    let mut timings = Timings::default();
    let mut warnings = Vec::new();
    progress(Progress {
        stage: Stage::Loading,
        done: 0,
        total: 1,
    });

    // Template and checkpoint.
    let template_path = match &options.template {
        Some(p) => p.clone(),
        None => default_template_path()?,
    };
    let template = Mesh::load(&template_path)?;
    if template.faces.is_empty() {
        return Err(AnimateError::Template {
            path: template_path,
            message: "has no faces: the graph network needs the mesh's edges".into(),
        });
    }
    let n = template.num_vertices();
    let csr = template.neighbours()?;
    // The ICT head (the default character, and the ARKit basis) works from the default
    // face's motion: other meshes skip ARKit under `all` and fail when it or `--head ict`
    // was asked for by name, before any work is done.
    let mut formats = options.formats.clone();
    let show_ict = match options.head {
        HeadChoice::Auto => options.template.is_none(),
        HeadChoice::Ict => true,
        HeadChoice::Canonical => false,
    };
    let arkit_head = if show_ict || formats.contains(&Format::Arkit) {
        let head = BlendshapeHead::load(&default_head_path()?)?;
        match template_fits(&head, &template) {
            Ok(()) => Some(head),
            Err(why) if !show_ict && options.skip_unavailable => {
                formats.remove(&Format::Arkit);
                warnings.push(format!("{why}: arkit skipped"));
                None
            }
            Err(why) => return Err(AnimateError::Option(why)),
        }
    } else {
        None
    };
    let solver = arkit_head
        .as_ref()
        .map(|head| solver_for(head, &template))
        .transpose()?;
    let ict = if show_ict {
        arkit_head.as_ref().map(IctHead::new)
    } else {
        None
    };
    let metres = metres_per_unit(&template);
    let model_path = match &options.model {
        Some(p) => p.clone(),
        None => default_model_path()?,
    };
    if !model_path.is_file() {
        return Err(AnimateError::io(
            &model_path,
            "cannot read checkpoint",
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
        ));
    }
    let expected = Expected {
        vertex_count: Some(n),
        topology_hash: Some(template.topology_hash()),
        ..Expected::default()
    };
    let ck = Checkpoint::load(&model_path, &expected, &Device::Cpu).map_err(|e| match e {
        ModelError::Mismatch { path, message } => AnimateError::WrongTopology {
            template: template_path.clone(),
            checkpoint: path,
            message,
        },
        other => other.into(),
    })?;
    let cfg = ck.meta.config.clone();
    let model_fps = options
        .model_fps
        .or_else(|| provenance_fps(&ck))
        .unwrap_or(60.0);

    // PsM, when the pose comes from the speech.
    let (psm, pose_model_path) = match &options.pose {
        PoseSource::Auto => {
            let (pose_ck, path) = match &options.pose_model {
                Some(p) => (
                    Checkpoint::load(p, &Expected::default(), &Device::Cpu)?,
                    p.clone(),
                ),
                None => (ck.clone(), model_path.clone()),
            };
            if !pose_ck.has_psm() {
                return Err(AnimateError::NoPoseModel { path });
            }
            // hava-engine's pose module (tested against hava-model's candle `Psm`).
            let engine =
                PsmEngine::from_checkpoint(&pose_ck).map_err(|e| ModelError::Checkpoint {
                    path: path.clone(),
                    message: e.to_string(),
                })?;
            (Some(engine), Some(path))
        }
        _ => (None, None),
    };

    // Speech.
    let t = Instant::now();
    let audio = hava_audio::load_mono(&options.speech, Some(SAMPLE_RATE))?;
    let samples = audio.samples;
    if samples.is_empty() {
        return Err(hava_audio::Error::NoSamples {
            path: options.speech.clone(),
        }
        .into());
    }
    let audio_seconds = samples.len() as f64 / f64::from(SAMPLE_RATE);
    let out_tl = Timeline::new(samples.len(), options.fps);
    let model_tl = Timeline::new(samples.len(), model_fps);
    timings.decode = t.elapsed();
    progress(Progress {
        stage: Stage::Loading,
        done: 1,
        total: 1,
    });

    let plan = SegmentPlan {
        segment_s: options.feature_segment_s,
        context_s: options.feature_context_s,
    };
    let chunk = options.chunk_frames;
    let mut peak_bytes = 0usize;

    // Pose track at the output rate.
    let t = Instant::now();
    let (track, pose_source) = match &options.pose {
        PoseSource::None => (None, "none (still head)".to_string()),
        PoseSource::Auto => {
            let psm = psm.as_ref().expect("loaded above");
            let (rotvecs, bytes) = run_psm(
                psm,
                &samples,
                &options.speech,
                model_tl,
                chunk,
                plan,
                progress,
            )
            .map_err(|e| match e {
                AnimateError::NonFinite { what, frame, .. } => AnimateError::NonFinite {
                    checkpoint: pose_model_path.clone().unwrap_or_default(),
                    what,
                    frame,
                },
                other => other,
            })?;
            peak_bytes = peak_bytes.max(bytes);
            let track =
                PoseTrack::new(rotvecs, model_fps)?.resample_to(options.fps, out_tl.frames)?;
            (Some(track), "auto (PsM)".to_string())
        }
        PoseSource::File(path) => {
            let read =
                crate::posefile::read_pose_file(path, 1.0, options.pose_file.euler.as_deref())?;
            let file_fps = options
                .pose_file
                .fps
                .unwrap_or(read.len() as f64 / audio_seconds);
            let track = PoseTrack::new(read.rotvecs().to_vec(), file_fps).map_err(|e| {
                AnimateError::PoseFile {
                    path: path.clone(),
                    message: e.to_string(),
                }
            })?;
            if track.duration_s() + 1.0 / file_fps < audio_seconds - 1e-6 {
                warnings.push(format!(
                    "{}: the pose track lasts {:.2} s, the speech {:.2} s: its last pose is held",
                    path.display(),
                    track.duration_s() + 1.0 / file_fps,
                    audio_seconds
                ));
            }
            let track = track.resample_to(options.fps, out_tl.frames)?;
            (
                Some(track),
                format!("file {} at {file_fps:.3} fps", path.display()),
            )
        }
    };
    let track = match track {
        Some(mut track) => {
            if options.pose_scale != 1.0 {
                track = track.scaled(options.pose_scale)?;
            }
            if let Some(sigma) = options.pose_smooth {
                track = track.smoothed(&smoothing(sigma)?);
            }
            Some(track)
        }
        None => None,
    };
    timings.pose = t.elapsed();

    let rig = find_rig(&template_path, n, options.rig.as_deref())?;
    // Where the ICT head's preview and GLB tint the lips.
    let lips = if ict.is_some() {
        lip_vertices(&template, rig.as_ref())?
    } else {
        Vec::new()
    };
    let head = match (&track, &ict, &solver) {
        (Some(_), Some(ict), Some(solver)) => {
            // Only the pivot is taken from the template; the weights are the ICT head's.
            let template_rig = head_rig(&template, rig.as_ref(), &PoseWeights::Rigid)?;
            Some(ict.head_rig(solver, &template_rig, metres, &options.pose_weights)?)
        }
        (Some(_), ..) => Some(head_rig(&template, rig.as_ref(), &options.pose_weights)?),
        (None, ..) => None,
    };
    let pose_rig: Option<PoseRig> = head.as_ref().map(|h| h.pose_rig()).transpose()?;

    // Stage 1.
    let t = Instant::now();
    let template_flat: Vec<f32> = template.vertices.as_flattened().to_vec();
    let mut runner =
        match options.stage1 {
            Stage1Path::Engine => {
                let engine = Stage1Engine::from_checkpoint(&ck, &csr.offsets, &csr.indices)
                    .map_err(|e| ModelError::Checkpoint {
                        path: model_path.clone(),
                        message: e.to_string(),
                    })?;
                Stage1Runner::Engine(Box::new(engine), Workspace::new(chunk))
            }
            Stage1Path::Reference => {
                let model = ck.stage1(&csr.offsets, &csr.indices)?;
                let t = Tensor::from_slice(&template_flat, (n, 3), &Device::Cpu)
                    .map_err(ModelError::from)?;
                Stage1Runner::Reference(Box::new(model), t)
            }
        };
    // The engine path also encodes speech with the engine (Whisper's fast encoder); the
    // reference path keeps every stage on candle, so the two can be compared end to end.
    let cache_dir = options.cache_dir.as_deref();
    let backend = match options.stage1 {
        Stage1Path::Engine => hava_engine::whisper::open_from_config(&cfg.features, cache_dir),
        Stage1Path::Reference => hava_features::open_from_config(&cfg.features, cache_dir),
    }
    .map_err(|e| AnimateError::Features {
        audio: options.speech.clone(),
        backend: cfg.features.backend.clone(),
        message: e.to_string(),
    })?;
    let mut stream = FeatureStream::new(backend.as_ref(), &samples, &options.speech, plan)?;
    let setup_time = t.elapsed();

    // Outputs are staged in a hidden folder inside OUT and moved into place at the end.
    std::fs::create_dir_all(&options.out)
        .map_err(|e| AnimateError::io(&options.out, "cannot create output folder", e))?;
    let stem = speech_stem(&options.speech);
    let mut staging = Staging {
        dir: options.out.join(format!(
            ".hava-animate-{}-{stem}.partial",
            std::process::id()
        )),
        committed: false,
    };
    let _ = std::fs::remove_dir_all(&staging.dir);
    std::fs::create_dir_all(&staging.dir)
        .map_err(|e| AnimateError::io(&staging.dir, "cannot create staging folder", e))?;
    let formats = &formats;
    let frames = out_tl.frames;
    // The mesh the outputs show: the ICT head, or the template itself.
    let shown_mesh = ict.as_ref().map_or(&template, |ict| &ict.mesh);
    let shown_n = shown_mesh.num_vertices();
    // OBJ, PLY and the template's GLB read the face motion back when the whole sequence is
    // there; the ICT head's GLB and the ARKit files are made from the streamed weights.
    let needs_frames = formats.contains(&Format::Obj)
        || formats.contains(&Format::Ply)
        || (formats.contains(&Format::Glb) && ict.is_none());
    let npy = formats.contains(&Format::Npy);
    let stream_to = |wanted: bool, name: &str, vertices: usize| {
        wanted
            .then(|| NpyStreamWriter::create(staging.dir.join(name), &[frames, vertices, 3]))
            .transpose()
    };
    let mut face_writer = stream_to(needs_frames || npy, "face_motion.npy", shown_n)?;
    let mut vertices_writer = stream_to(npy, "vertices.npy", shown_n)?;
    let mut landmarks_writer = stream_to(ict.is_some() && npy, "landmarks.npy", n)?;
    let video_path = staging.dir.join(format!("{stem}.mp4"));
    let mut video = if formats.contains(&Format::Mp4) {
        let render_options = RenderOptions {
            width: options.video.size,
            height: options.video.size,
            supersample: options.video.supersample,
            ..RenderOptions::default()
        };
        let renderer = match &ict {
            Some(ict) => ict.renderer(render_options, &lips)?,
            None => Renderer::new(&template, render_options)?,
        };
        let mut settings = PreviewSettings::new(options.fps).with_audio(&options.speech);
        settings.force_png_frames = options.video.force_png_frames;
        settings.ffmpeg = options.video.ffmpeg.clone();
        let writer = PreviewWriter::create(
            &video_path,
            options.video.size,
            options.video.size,
            &settings,
        )?;
        Some((renderer, writer))
    } else {
        None
    };

    let mut windows = Vec::new();
    let mut face = Vec::new();
    let mut shown = Vec::new();
    let mut posed = Vec::new();
    // ARKit weights, solved frame by frame as the chunks come (each depends on the last).
    let mut solve = solver.as_ref().map(ArkitSolver::stream);
    let mut arkit_weights = Vec::with_capacity(if solve.is_some() { frames } else { 0 });
    let (mut model_time, mut write_time) = (Duration::ZERO, Duration::ZERO);
    let features_window = cfg.features.window;
    let mut chunks = 0usize;
    let stage1_started = Instant::now();
    for start in (0..frames).step_by(chunk) {
        let range = start..(start + chunk).min(frames);
        let len = range.len();
        stage1_windows(
            &mut stream,
            range.clone(),
            out_tl,
            model_tl,
            features_window,
            &mut windows,
        )?;
        let tm = Instant::now();
        face.resize(len * n * 3, 0.0);
        runner.forward(&windows, &template_flat, &mut face)?;
        model_time += tm.elapsed();
        if let Some(i) = face.iter().position(|v| !v.is_finite()) {
            return Err(AnimateError::NonFinite {
                checkpoint: model_path.clone(),
                what: "stage 1",
                frame: start + i / (n * 3),
            });
        }
        let tw = Instant::now();
        if let Some(solve) = solve.as_mut() {
            for f in face.chunks_exact(n * 3) {
                let weights = solve.next_frame(&in_metres(f.as_chunks::<3>().0, metres))?;
                arkit_weights.push(weights);
            }
        }
        shown.clear();
        match &ict {
            Some(ict) => {
                for weights in &arkit_weights[start..] {
                    ict.push_frame(weights, &mut shown)?;
                }
                if let Some(w) = landmarks_writer.as_mut() {
                    for f in face.chunks_exact(n * 3) {
                        w.write_frame(f)?;
                    }
                }
            }
            None => shown.extend_from_slice(&face),
        }
        if let Some(w) = face_writer.as_mut() {
            for f in shown.chunks_exact(shown_n * 3) {
                w.write_frame(f)?;
            }
        }
        posed.clear();
        posed.extend_from_slice(&shown);
        if let (Some(track), Some(rig)) = (&track, &pose_rig) {
            for (k, frame) in posed.chunks_exact_mut(shown_n * 3).enumerate() {
                rig.apply_in_place(as_vertices(frame), track.rotvecs()[start + k])?;
            }
        }
        for frame in posed.chunks_exact_mut(shown_n * 3) {
            if let Some(w) = vertices_writer.as_mut() {
                w.write_frame(frame)?;
            }
            if let Some((renderer, writer)) = video.as_mut() {
                writer.push_frame(&renderer.render(as_vertices(frame))?)?;
            }
        }
        write_time += tw.elapsed();
        chunks += 1;
        peak_bytes = peak_bytes.max(
            4 * (windows.capacity() + face.capacity() + shown.capacity() + posed.capacity())
                + stream.peak_bytes()
                + runner.buffer_bytes(),
        );
        progress(Progress {
            stage: Stage::Animate,
            done: range.end as u64,
            total: frames as u64,
        });
    }
    timings.stage1 = model_time + setup_time;
    timings.features_and_windows = stage1_started.elapsed() - model_time - write_time;
    let mut outputs = Vec::new();
    let face_path = face_writer.map(NpyStreamWriter::finish).transpose()?;
    let tw = Instant::now();
    let shape = format!("T x {shown_n} x 3 float32");
    if let (Some(w), Some(face_path)) = (vertices_writer, &face_path) {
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
    if let Some(w) = landmarks_writer {
        outputs.push(Output::new(
            Format::Npy,
            w.finish()?,
            &format!("the network's face motion, without head pose (T x {n} x 3 float32)"),
        ));
    }
    if let Some((_, writer)) = video {
        let outcome = writer.finish()?;
        let (path, note) = match &outcome {
            hava_render::PreviewOutcome::Video { path, .. } => {
                (path.clone(), "preview video".to_string())
            }
            hava_render::PreviewOutcome::PngFrames { dir, .. } => {
                (dir.clone(), outcome.to_string())
            }
        };
        if let hava_render::PreviewOutcome::PngFrames { .. } = outcome {
            warnings.push(outcome.to_string());
        }
        outputs.push(Output::new(Format::Mp4, path, &note));
    }
    write_time += tw.elapsed();
    timings.streamed_writes = write_time;

    // Formats that need the whole sequence read it back from the streamed face motion.
    let te = Instant::now();
    let head_pose = match (&track, &head) {
        (Some(track), Some(head)) => Some(HeadPose {
            track: track.clone(),
            pivot: head.pivot,
            weights: head.weights.clone(),
        }),
        _ => None,
    };
    if let Some(track) = &track
        && npy
    {
        let path = write_pose_npy(track, staging.dir.join("pose.npy"))?;
        outputs.push(Output::new(
            Format::Npy,
            path,
            "head pose (T x 3 axis-angle radians)",
        ));
    }
    let audio_name = options
        .speech
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let face_frames = match &face_path {
        Some(path) if needs_frames => Some(NpyFrames::open(path)?),
        _ => None,
    };
    let animation = match &face_frames {
        Some(face_frames) => {
            let mut animation = Animation::new(shown_mesh, face_frames, options.fps)?;
            if let Some(pose) = &head_pose {
                animation = animation.with_pose(pose)?;
            }
            Some(animation.with_audio(audio_name.clone()))
        }
        None => None,
    };
    for format in [Format::Obj, Format::Ply, Format::Glb] {
        if !formats.contains(&format) {
            continue;
        }
        progress(Progress {
            stage: Stage::Export(format),
            done: 0,
            total: 1,
        });
        match (format, &animation) {
            (Format::Glb, _) if ict.is_some() => {
                let head = ict.as_ref().map(|i| i.head).expect("checked by the guard");
                let path = staging.dir.join(format!("{stem}.glb"));
                let audio = Some(audio_name.as_str()).filter(|a| !a.is_empty());
                let bytes = write_head_glb(
                    head,
                    &lips,
                    &arkit_weights,
                    options.fps,
                    head_pose.as_ref(),
                    audio,
                    &path,
                )?;
                outputs.push(Output::new(
                    format,
                    path,
                    &format!(
                        "the ICT head with the 52 ARKit-named morph targets, animated ({:.1} MB)",
                        bytes as f64 / 1e6
                    ),
                ));
            }
            (Format::Obj | Format::Ply, Some(animation)) => {
                let dir = staging.dir.join(format.name());
                let report = if format == Format::Obj {
                    write_obj_sequence(animation, &dir, &SequenceOptions::default())?
                } else {
                    write_ply_sequence(animation, &dir, &SequenceOptions::default())?
                };
                outputs.push(Output::new(format, dir, &format!("{} files", report.files)));
            }
            (Format::Glb, Some(animation)) => {
                let glb_options = GlbOptions {
                    metres_per_unit: template.likely_units().metres_per_unit().unwrap_or(1.0),
                    ..GlbOptions::default()
                };
                let path = staging.dir.join(format!("{stem}.glb"));
                let report = write_glb(animation, &path, &glb_options)?;
                if let Some(w) = &report.warning {
                    warnings.push(w.clone());
                }
                outputs.push(Output::new(
                    format,
                    path,
                    &format!(
                        "{} morph targets, max error {:.4} mm",
                        report.morph_targets, report.max_error_mm
                    ),
                ));
            }
            _ => unreachable!("the face motion is streamed for these formats"),
        }
        progress(Progress {
            stage: Stage::Export(format),
            done: 1,
            total: 1,
        });
    }
    if let (Some(head), Some(solver)) = (&arkit_head, &solver)
        && formats.contains(&Format::Arkit)
    {
        progress(Progress {
            stage: Stage::Export(Format::Arkit),
            done: 0,
            total: 1,
        });
        outputs.extend(write_arkit(ArkitJob {
            head,
            solver,
            weights: std::mem::take(&mut arkit_weights),
            pose: head_pose.as_ref(),
            fps: options.fps,
            dir: &staging.dir,
        })?);
        progress(Progress {
            stage: Stage::Export(Format::Arkit),
            done: 1,
            total: 1,
        });
    }
    if let Some(face_path) = face_path.filter(|_| !npy) {
        drop(face_frames);
        std::fs::remove_file(&face_path)
            .map_err(|e| AnimateError::io(&face_path, "cannot remove temporary file", e))?;
    }
    timings.exports = te.elapsed();

    // Everything is complete: move it into place.
    for output in &mut outputs {
        let name = output
            .path
            .file_name()
            .expect("staged outputs have names")
            .to_owned();
        let target = options.out.join(&name);
        commit(&output.path, &target)?;
        output.path = target;
    }
    staging.committed = true;
    std::fs::remove_dir_all(&staging.dir)
        .map_err(|e| AnimateError::io(&staging.dir, "cannot remove staging folder", e))?;
    timings.total = started.elapsed();

    Ok(AnimateReport {
        speech: options.speech.clone(),
        template: template_path,
        model: model_path,
        pose_model: pose_model_path,
        audio_seconds,
        frames,
        fps: options.fps,
        model_fps,
        vertices: shown_n,
        head: ict.as_ref().map(|ict| {
            format!(
                "{}, driven by ARKit-52 weights solved from the template's motion",
                ict.head.name
            )
        }),
        stage1: options.stage1,
        pose: PoseSummary {
            source: pose_source,
            stats: track.as_ref().map(PoseTrack::stats),
            rig: head.as_ref().map(|h| h.description.clone()),
            pivot: head.as_ref().map(|h| h.pivot),
            rigid: head.as_ref().is_some_and(|h| h.weights.is_none()),
        },
        outputs,
        warnings,
        timings,
        chunks,
        feature_segments: stream.segments_computed(),
        peak_chunk_bytes: peak_bytes,
    })
}

/// Replaces `target` (file or folder) with `staged`.
fn commit(staged: &Path, target: &Path) -> Result<()> {
    if let Ok(meta) = std::fs::symlink_metadata(target) {
        let removed = if meta.is_dir() {
            std::fs::remove_dir_all(target)
        } else {
            std::fs::remove_file(target)
        };
        removed.map_err(|e| AnimateError::io(target, "cannot replace the previous output", e))?;
    }
    std::fs::rename(staged, target)
        .map_err(|e| AnimateError::io(target, "cannot move output into place", e))
}

/// PsM over the whole clip, `chunk` model frames at a time, its state carried across.
/// Returns the rotation vectors and the peak bytes of its buffers.
fn run_psm(
    psm: &PsmEngine,
    samples: &[f32],
    speech: &Path,
    model: Timeline,
    chunk: usize,
    plan: SegmentPlan,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Vec<[f64; 3]>, usize)> {
    // PsM's input as training defines it, interpolated to one row per model frame.
    let backend = LogMel::pose_input(psm.mels()).map_err(|e| AnimateError::Features {
        audio: speech.to_path_buf(),
        backend: "log-mel (pose module input)".into(),
        message: e.to_string(),
    })?;
    let mut stream = FeatureStream::new(&backend, samples, speech, plan)?;
    let mut state = psm.new_stream();
    let mut rows = Vec::new();
    let mut values = Vec::new();
    let mut rotvecs = Vec::with_capacity(model.frames);
    let mut peak = 0;
    for start in (0..model.frames).step_by(chunk) {
        let range = start..(start + chunk).min(model.frames);
        let len = range.len();
        frame_rows(&mut stream, range.clone(), model, &mut rows)?;
        values.resize(len * 3, 0.0);
        psm.forward_chunk(&mut state, &rows, &mut values)
            .map_err(|e| ModelError::Input(format!("pose module: {e}")))?;
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(AnimateError::NonFinite {
                checkpoint: PathBuf::new(),
                what: "the pose module",
                frame: start + i / 3,
            });
        }
        rotvecs.extend(
            values
                .chunks_exact(3)
                .map(|r| [f64::from(r[0]), f64::from(r[1]), f64::from(r[2])]),
        );
        peak = peak.max(
            4 * (rows.capacity() + values.capacity())
                + state.allocated_bytes()
                + stream.peak_bytes(),
        );
        progress(Progress {
            stage: Stage::Pose,
            done: range.end as u64,
            total: model.frames as u64,
        });
    }
    Ok((rotvecs, peak))
}
