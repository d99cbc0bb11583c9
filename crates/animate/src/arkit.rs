//! The ARKit output (`arkit.json`, `arkit.csv`, `arkit.png`): the ARKit-52 weights solved
//! from the face motion ([`crate::head`]), with the head pose as yaw, pitch and roll; and
//! the ICT head's GLB, its 52 ARKit-named morph targets driven by those weights.

use std::path::Path;

use hava_arkit::{ARKIT_COUNT, ARKIT_NAMES, ArkitSolver, ArkitTrack, arkit_deltas, arkit_index};
use hava_export::{BlendshapeGlb, HeadPose, write_blendshape_glb};
use hava_mesh::BlendshapeHead;
use hava_pose::{Axis, EulerConvention, EulerFrame, Rotation};
use hava_render::{Chart, Series, head_colours};

use crate::error::Result;
use crate::options::Format;
use crate::report::Output;

/// Yaw about +y, then pitch about the turned +x, then roll about +z (intrinsic Y-X-Z): the
/// order head trackers and Live Link Face read yaw, pitch and roll in.
const YAW_PITCH_ROLL: EulerConvention = EulerConvention {
    axes: [Axis::Y, Axis::X, Axis::Z],
    frame: EulerFrame::Intrinsic,
};

/// What [`write_arkit`] writes.
pub(crate) struct ArkitJob<'a> {
    pub head: &'a BlendshapeHead,
    pub solver: &'a ArkitSolver,
    /// One set of weights per output frame (solved as the chunks came).
    pub weights: Vec<[f32; ARKIT_COUNT]>,
    pub pose: Option<&'a HeadPose>,
    pub fps: f64,
    pub dir: &'a Path,
}

/// Writes `arkit.json`, `arkit.csv` and `arkit.png` (the mouth's weights over time).
pub(crate) fn write_arkit(job: ArkitJob) -> Result<Vec<Output>> {
    let ArkitJob {
        head,
        solver,
        weights,
        pose,
        fps,
        dir,
    } = job;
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

/// The ICT head driven by the solved weights, as a GLB with ARKit-named targets, painted
/// as the preview is (`lips`: the default face's lip vertices); the head pose (`pose`, its
/// pivot in the head's frame) turns the head's node.
#[allow(clippy::too_many_arguments)]
pub(crate) fn write_head_glb(
    head: &BlendshapeHead,
    lips: &[usize],
    weights: &[[f32; ARKIT_COUNT]],
    fps: f64,
    pose: Option<&HeadPose>,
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
        .enumerate()
        .map(|(i, m)| (m.name.clone(), (!head.is_overlay(i)).then_some([1.0; 3])))
        .collect();
    // The preview's palette as vertex colours (glTF's are linear, the palette sRGB), on
    // white materials.
    let colours: Vec<[f32; 3]> = head_colours(head, lips)
        .into_iter()
        .map(|c| c.map(srgb_to_linear))
        .collect();
    let weights: Vec<Vec<f32>> = weights.iter().map(|w| w.to_vec()).collect();
    let glb = BlendshapeGlb {
        vertices: &head.mesh.vertices,
        triangles: &head.mesh.faces,
        triangle_material: &head.triangle_material,
        materials: &materials,
        vertex_colours: Some(&colours),
        targets: &targets,
        weights: &weights,
        fps,
        pose: pose.map(|p| (p.pivot, p.track.rotvecs())),
        audio,
    };
    Ok(write_blendshape_glb(&glb, path)?)
}

/// An sRGB byte as a linear value in [0, 1] (IEC 61966-2-1).
fn srgb_to_linear(c: u8) -> f32 {
    let c = f32::from(c) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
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
