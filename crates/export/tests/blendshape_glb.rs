//! The blendshape GLB: named morph targets holding the given deltas, their weights animated
//! per frame, one primitive per drawn material, the head rotation about the pivot, and the
//! Khronos validator's approval; bad inputs refused with the file's name.

mod common;

use common::{Glb, sphere};
use hava_export::{BlendshapeGlb, write_blendshape_glb};

/// Named targets, per-frame weights, a material per triangle.
type Scene = (Vec<(String, Vec<[f32; 3]>)>, Vec<Vec<f32>>, Vec<u8>);

fn scene(mesh: &hava_mesh::Mesh) -> Scene {
    let n = mesh.num_vertices();
    let targets = vec![
        (
            "jawOpen".to_string(),
            (0..n)
                .map(|v| [0.0, -0.001 * (v % 7) as f32, 0.0])
                .collect(),
        ),
        (
            "mouthSmileLeft".to_string(),
            (0..n)
                .map(|v| [0.0005 * (v % 3) as f32, 0.0, 0.0])
                .collect(),
        ),
        ("tongueOut".to_string(), vec![[0.0; 3]; n]),
    ];
    let weights = (0..20).map(|t| vec![t as f32 / 19.0, 0.5, 0.0]).collect();
    let materials = (0..mesh.faces.len()).map(|f| (f % 3) as u8).collect();
    (targets, weights, materials)
}

#[test]
fn targets_weights_materials_and_pose_are_written_as_given() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = sphere(8, 12, false);
    let (targets, weights, triangle_material) = scene(&mesh);
    let materials = vec![
        ("skin".to_string(), Some([0.8, 0.6, 0.5])),
        ("teeth".to_string(), Some([0.9, 0.9, 0.9])),
        ("overlay".to_string(), None),
    ];
    let rotvecs: Vec<[f64; 3]> = (0..20).map(|t| [0.0, 0.01 * t as f64, 0.0]).collect();
    let vertex_colours: Vec<[f32; 3]> = (0..mesh.num_vertices())
        .map(|v| [0.5, (v % 5) as f32 / 5.0, 1.0])
        .collect();
    let path = dir.path().join("head.glb");
    let glb = BlendshapeGlb {
        vertex_colours: Some(&vertex_colours),
        vertices: &mesh.vertices,
        triangles: &mesh.faces,
        triangle_material: &triangle_material,
        materials: &materials,
        targets: &targets,
        weights: &weights,
        fps: 30.0,
        pose: Some(([0.0, -0.05, -0.02], &rotvecs)),
        audio: Some("speech.wav"),
    };
    write_blendshape_glb(&glb, &path).unwrap();
    let file = Glb::read(&path);
    let mesh_json = &file.json["meshes"][0];
    assert_eq!(
        mesh_json["extras"]["targetNames"],
        serde_json::json!(["jawOpen", "mouthSmileLeft", "tongueOut"])
    );
    let primitives = mesh_json["primitives"].as_array().unwrap();
    assert_eq!(primitives.len(), 2, "the overlay material is not drawn");
    let drawn: usize = primitives
        .iter()
        .map(|p| file.indices(p["indices"].as_u64().unwrap() as usize).len() / 3)
        .sum();
    assert_eq!(drawn, triangle_material.iter().filter(|&&m| m < 2).count());
    // Both primitives share the targets, and the targets hold the deltas: dense where a
    // shape moves most vertices, sparse where it moves few, no data where it moves none.
    let mut storage = Vec::new();
    for (k, (_, delta)) in targets.iter().enumerate() {
        let a = primitives[0]["targets"][k]["POSITION"].as_u64().unwrap();
        assert_eq!(primitives[1]["targets"][k]["POSITION"].as_u64().unwrap(), a);
        assert_eq!(file.floats(a as usize), delta.as_flattened());
        let accessor = &file.json["accessors"][a as usize];
        storage.push((
            accessor["bufferView"].is_u64(),
            accessor["sparse"]["count"].as_u64(),
        ));
    }
    let moved = |k: usize| targets[k].1.iter().filter(|d| **d != [0.0; 3]).count() as u64;
    assert_eq!(
        storage,
        [(true, None), (false, Some(moved(1))), (false, None)],
        "jawOpen moves 6 in 7 vertices, mouthSmileLeft 2 in 3, tongueOut none"
    );
    // Vertex colours, when given, are every primitive's COLOR_0.
    let colours = &primitives[0]["attributes"]["COLOR_0"];
    assert!(colours.is_u64());
    assert_eq!(primitives[1]["attributes"]["COLOR_0"], *colours);
    let expected: Vec<f32> = vertex_colours.iter().flatten().copied().collect();
    assert_eq!(file.floats(colours.as_u64().unwrap() as usize), expected);
    let (head, _) = file.node("head");
    let (_, out) = file.channel_output(head, "weights").unwrap();
    assert_eq!(file.floats(out), weights.concat());
    let (pivot, node) = file.node("head_pivot");
    let t: Vec<f64> = node["translation"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(
        (t[1] + 0.05).abs() < 1e-6 && (t[2] + 0.02).abs() < 1e-6,
        "{t:?}"
    );
    let (_, rot) = file.channel_output(pivot, "rotation").unwrap();
    assert_eq!(file.floats(rot).len(), 20 * 4);
    assert_eq!(file.json["asset"]["extras"]["audio"], "speech.wav");
    assert_eq!(file.json["materials"][1]["name"], "teeth");
    common::validate_or_skip(&path);
}

#[test]
fn bad_inputs_are_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = sphere(6, 8, false);
    let (targets, mut weights, triangle_material) = scene(&mesh);
    let materials = vec![
        ("a".to_string(), Some([1.0; 3])),
        ("b".to_string(), None),
        ("c".to_string(), None),
    ];
    weights[3].pop();
    let path = dir.path().join("bad.glb");
    let glb = BlendshapeGlb {
        vertex_colours: None,
        vertices: &mesh.vertices,
        triangles: &mesh.faces,
        triangle_material: &triangle_material,
        materials: &materials,
        targets: &targets,
        weights: &weights,
        fps: 30.0,
        pose: None,
        audio: None,
    };
    let err = write_blendshape_glb(&glb, &path).unwrap_err().to_string();
    assert!(err.contains("bad.glb") && err.contains("frame 3"), "{err}");
    let mut whole = weights.clone();
    whole[3].push(0.0);
    let too_few = vec![[0.5f32; 3]; 4];
    let glb = BlendshapeGlb {
        vertex_colours: Some(&too_few),
        weights: &whole,
        ..glb
    };
    let err = write_blendshape_glb(&glb, &path).unwrap_err().to_string();
    assert!(
        err.contains("bad.glb") && err.contains("4 vertex colours"),
        "{err}"
    );
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}
