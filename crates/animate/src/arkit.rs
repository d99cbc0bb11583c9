//! The ARKit output (`arkit.json`, `arkit.csv`): the animation's face motion solved into
//! ARKit-52 weights on the ICT head's basis (hava-arkit), with the head pose as yaw, pitch
//! and roll. Only for templates of the default face's topology, the head's landmarks.

use std::path::Path;

use hava_arkit::{ArkitSolver, ArkitTrack, SolverOptions, arkit_index};
use hava_export::{FrameSource, NpyFrames};
use hava_mesh::{BlendshapeHead, Mesh};
use hava_pose::{Axis, EulerConvention, EulerFrame, PoseTrack, Rotation};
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

/// Solves and writes `arkit.json` and `arkit.csv` into `dir`.
pub(crate) fn write_arkit(
    head_path: &Path,
    template: &Mesh,
    face_motion: &Path,
    pose: Option<&PoseTrack>,
    fps: f64,
    dir: &Path,
) -> Result<Vec<Output>> {
    let head = BlendshapeHead::load(head_path)?;
    let metres = template.likely_units().metres_per_unit().unwrap_or(1.0) as f32;
    let in_metres =
        |v: &[[f32; 3]]| -> Vec<[f32; 3]> { v.iter().map(|p| p.map(|x| x * metres)).collect() };
    let solver = ArkitSolver::fit(
        &head,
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
    let head_rotation = pose.map(|track| {
        track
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
    Ok(vec![
        Output::new(Format::Arkit, json, &note),
        Output::new(
            Format::Arkit,
            csv,
            "the same weights in Live Link Face's CSV layout",
        ),
        Output::new(Format::Arkit, picture, "the mouth's weights over time"),
    ])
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
    head_path: &Path,
    template: &Mesh,
) -> Result<std::result::Result<(), String>> {
    let head = BlendshapeHead::load(head_path)?;
    let want = head.landmarks.triangles.len();
    Ok(if template.num_vertices() == want {
        Ok(())
    } else {
        Err(format!(
            "arkit output needs a template of the default face's topology ({want} vertices); this one has {}",
            template.num_vertices()
        ))
    })
}
