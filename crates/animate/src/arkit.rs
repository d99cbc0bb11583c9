//! The ARKit output (`arkit.json`, `arkit.csv`): the animation's face motion solved into
//! ARKit-52 weights on the ICT head's basis (hava-arkit), with the head pose as yaw, pitch
//! and roll. Only for templates of the default face's topology, the head's landmarks.

use std::path::Path;

use hava_arkit::{ARKIT_NAMES, ArkitSolver, ArkitTrack, SolverOptions, arkit_deltas, arkit_index};
use hava_export::{BlendshapeGlb, FrameSource, HeadPose, NpyFrames, write_blendshape_glb};
use hava_mesh::{BlendshapeHead, Mesh};
use hava_pose::{Axis, EulerConvention, EulerFrame, Rotation};
use hava_render::{Chart, Series};

use crate::error::Result;
use crate::options::Format;
use crate::report::Output;

/// Yaw about +y, then pitch about the turned +x, then roll about +z (intrinsic Y-X-Z): the
/// order head trackers and Live Link Face read yaw, pitch and roll in.
const YAW_PITCH_ROLL: EulerConvention = EulerConvention {
    axes: [Axis::Y, Axis::X, Axis::Z],
    frame: EulerFrame::Intrinsic,
};

/// Where [`write_arkit`] reads and writes.
pub(crate) struct ArkitJob<'a> {
    pub head: &'a BlendshapeHead,
    pub template: &'a Mesh,
    pub face_motion: &'a Path,
    pub pose: Option<&'a HeadPose>,
    pub fps: f64,
    pub dir: &'a Path,
    /// The speech file's stem (the GLB's name) and file name (its extras).
    pub stem: &'a str,
    pub audio: Option<&'a str>,
}

/// Solves and writes `arkit.json`, `arkit.csv`, `arkit.png` and the ICT head driven by the
/// weights, `<stem>_ict.glb` (the 52 ARKit-named morph targets, the head pose).
pub(crate) fn write_arkit(job: &ArkitJob) -> Result<Vec<Output>> {
    let ArkitJob {
        head,
        template,
        face_motion,
        pose,
        fps,
        dir,
        ..
    } = *job;
    let metres = template.likely_units().metres_per_unit().unwrap_or(1.0) as f32;
    let in_metres =
        |v: &[[f32; 3]]| -> Vec<[f32; 3]> { v.iter().map(|p| p.map(|x| x * metres)).collect() };
    let solver = ArkitSolver::fit(
        head,
        &in_metres(&template.vertices),
        SolverOptions::default(),
    )?;
    let frames_source = NpyFrames::open(face_motion)?;
    let mut frame = vec![[0.0f32; 3]; frames_source.vertex_count()];
    let mut frames = Vec::with_capacity(frames_source.frame_count());
    for t in 0..frames_source.frame_count() {
        frames_source.read_frame(t, &mut frame)?;
        frames.push(in_metres(&frame));
    }
    let weights = solver.solve(&frames)?;
    let head_rotation = pose.map(|pose| {
        pose.track
            .rotvecs()
            .iter()
            .map(|&r| {
                Rotation::from_rotvec(r)
                    .to_euler(YAW_PITCH_ROLL)
                    .map(|a| a as f32)
            })
            .collect()
    });
    let track = ArkitTrack {
        fps,
        weights,
        head_rotation,
    };
    let json = dir.join("arkit.json");
    let csv = dir.join("arkit.csv");
    track.write_json(&json)?;
    track.write_live_link_csv(&csv)?;
    let picture = dir.join("arkit.png");
    mouth_chart(&track)?.save_png(&picture)?;
    let jaw = arkit_index("jawOpen").expect("jawOpen is an ARKit name");
    let peak_jaw = track.weights.iter().map(|w| w[jaw]).fold(0.0f32, f32::max);
    let note = format!(
        "ARKit-52 weights, {} frames (on {}: rest fit {:.2} mm rms, peak jawOpen {:.2})",
        track.weights.len(),
        head.name,
        solver.rest_rms_mm(),
        peak_jaw
    );
    let glb_path = dir.join(format!("{}_ict.glb", job.stem));
    let bytes = write_head_glb(head, &solver, &track, pose, metres, job.audio, &glb_path)?;
    Ok(vec![
        Output::new(Format::Arkit, json, &note),
        Output::new(
            Format::Arkit,
            glb_path,
            &format!(
                "the ICT head with the 52 ARKit-named morph targets, animated ({:.1} MB)",
                bytes as f64 / 1e6
            ),
        ),
        Output::new(
            Format::Arkit,
            csv,
            "the same weights in Live Link Face's CSV layout",
        ),
        Output::new(Format::Arkit, picture, "the mouth's weights over time"),
    ])
}

/// Render-only overlays of ICT's eyes (Unreal's eye shading), left out of the GLB.
const OVERLAY_MATERIALS: [&str; 3] = ["M_EyeOcclusion", "M_EyeBlend", "M_LacrimalFluid"];

/// The ICT head driven by the solved weights, as a GLB with ARKit-named targets.
fn write_head_glb(
    head: &BlendshapeHead,
    solver: &ArkitSolver,
    track: &ArkitTrack,
    pose: Option<&HeadPose>,
    metres: f32,
    audio: Option<&str>,
    path: &Path,
) -> Result<u64> {
    // Every ARKit name, so retargeting by name finds all 52 (the head's missing ones empty).
    let targets: Vec<(String, Vec<[f32; 3]>)> = ARKIT_NAMES
        .iter()
        .zip(arkit_deltas(head))
        .map(|(name, delta)| {
            let delta = delta.unwrap_or_else(|| vec![[0.0f32; 3]; head.vertex_count()]);
            (name.to_string(), delta)
        })
        .collect();
    let materials: Vec<(String, Option<[f32; 3]>)> = head
        .materials
        .iter()
        .map(|m| {
            let drawn = !OVERLAY_MATERIALS.contains(&m.name.as_str());
            (m.name.clone(), drawn.then_some(m.colour))
        })
        .collect();
    let weights: Vec<Vec<f32>> = track.weights.iter().map(|w| w.to_vec()).collect();
    let pivot = pose.map(|p| solver.template_to_head(p.pivot.map(|x| x * metres)));
    let glb = BlendshapeGlb {
        vertices: &head.mesh.vertices,
        triangles: &head.mesh.faces,
        triangle_material: &head.triangle_material,
        materials: &materials,
        targets: &targets,
        weights: &weights,
        fps: track.fps,
        pose: pose.zip(pivot).map(|(p, c)| (c, p.track.rotvecs())),
        audio,
    };
    Ok(write_blendshape_glb(&glb, path)?)
}

/// The mouth's weights over time (left/right pairs averaged).
fn mouth_chart(track: &ArkitTrack) -> Result<Chart> {
    let mut chart = Chart::new("ARKit mouth weights")
        .x_label("time (s)")
        .y_label("weight");
    let dt = 1.0 / track.fps;
    for names in [
        &["jawOpen"][..],
        &["mouthClose"],
        &["mouthFunnel"],
        &["mouthPucker"],
        &["mouthStretchLeft", "mouthStretchRight"],
        &["mouthSmileLeft", "mouthSmileRight"],
        &["mouthPressLeft", "mouthPressRight"],
        &["mouthRollLower"],
    ] {
        let index: Vec<usize> = names.iter().filter_map(|n| arkit_index(n)).collect();
        let values: Vec<f64> = track
            .weights
            .iter()
            .map(|w| index.iter().map(|&a| f64::from(w[a])).sum::<f64>() / index.len() as f64)
            .collect();
        let label = names[0].trim_end_matches("Left");
        chart = chart.with_series(Series::from_values(label, &values, 0.0, dt));
    }
    Ok(chart)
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
            "arkit output needs a template of the default face's topology ({want} vertices); this one has {}",
            template.num_vertices()
        ))
    }
}
