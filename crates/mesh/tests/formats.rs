//! OBJ and PLY readers against files written by others (plyfile; OBJ written line by line
//! by scripts/fixtures/mesh_formats.py), writers by round trip, and the FLAME template.

mod common;

use common::*;
use hava_mesh::ply::{self, PlyEncoding};
use hava_mesh::{Mesh, obj};

#[test]
fn ply_files_from_plyfile_in_every_encoding_read_exactly() {
    let expected = read_json("ply_expected.json");
    let cases = expected.as_array().unwrap();
    assert!(cases.len() >= 7);
    for case in cases {
        let name = case["file"].as_str().unwrap();
        let mesh = Mesh::load(fixture(name)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(mesh.vertices, f32_rows::<3>(&case["vertices"]), "{name}");
        assert_eq!(mesh.faces, u32_rows::<3>(&case["faces"]), "{name}");
        assert!(mesh.uvs.is_none() && mesh.normals.is_none());
    }
}

#[test]
fn obj_files_read_in_file_order_with_fan_triangulation() {
    let expected = read_json("obj_expected.json");
    for case in expected.as_array().unwrap() {
        let name = case["file"].as_str().unwrap();
        let mesh = Mesh::load(fixture(name)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(mesh.vertices, f32_rows::<3>(&case["vertices"]), "{name}");
        assert_eq!(mesh.faces, u32_rows::<3>(&case["faces"]), "{name}");
        match (&mesh.uvs, case.get("uvs")) {
            (Some(uvs), Some(values)) => {
                assert_eq!(uvs.values, f32_rows::<2>(values), "{name}");
                assert_eq!(uvs.faces, u32_rows::<3>(&case["uv_faces"]), "{name}");
            }
            (None, None) => {}
            (got, want) => panic!("{name}: uvs {got:?}, expected {want:?}"),
        }
        match (&mesh.normals, case.get("normals")) {
            (Some(normals), Some(values)) => {
                assert_eq!(normals.values, f32_rows::<3>(values), "{name}");
                assert_eq!(
                    normals.faces,
                    u32_rows::<3>(&case["normal_faces"]),
                    "{name}"
                );
            }
            (None, None) => {}
            (got, want) => panic!("{name}: normals {got:?}, expected {want:?}"),
        }
    }
}

/// A mesh with awkward floats (subnormal, tiny, huge, negative zero) and UV seams.
fn awkward_mesh() -> Mesh {
    let mut mesh = Mesh::load(fixture("obj_vt_vn.obj")).unwrap();
    mesh.vertices[0] = [1e-40, -0.0, 3.4e38];
    mesh.vertices[1] = [0.1, 1.0 / 3.0, -7.25e-12];
    mesh
}

#[test]
fn obj_round_trip_keeps_every_value_and_attribute() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = awkward_mesh();
    let path = dir.path().join("round.obj");
    mesh.save(&path).unwrap();
    let back = Mesh::load(&path).unwrap();
    assert_eq!(back, mesh);
    assert_eq!(back.vertices[0][1].to_bits(), (-0.0f32).to_bits());
    // Atomic write leaves no temporary file behind.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn ply_round_trip_in_every_encoding() {
    let dir = tempfile::tempdir().unwrap();
    let source = awkward_mesh();
    let mesh = Mesh::new(source.vertices.clone(), source.faces.clone()).unwrap();
    for encoding in [
        PlyEncoding::Ascii,
        PlyEncoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian,
    ] {
        let path = dir.path().join(format!("round_{encoding:?}.ply"));
        ply::write_ply(&mesh, &path, encoding).unwrap();
        let back = Mesh::load(&path).unwrap();
        assert_eq!(back, mesh, "{encoding:?}");
    }
    // Mesh::save writes binary little endian.
    let path = dir.path().join("default.PLY");
    mesh.save(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
    assert_eq!(Mesh::load(&path).unwrap(), mesh);
}

#[test]
fn plyfile_mesh_saved_as_obj_reads_back_identically() {
    let dir = tempfile::tempdir().unwrap();
    let original = Mesh::load(fixture("topology_mesh.ply")).unwrap();
    let obj_path = dir.path().join("a.obj");
    original.save(&obj_path).unwrap();
    let via_obj = obj::read_obj(&obj_path).unwrap();
    assert_eq!(via_obj, original);
}

#[test]
fn flame_template_loads_with_its_published_counts() {
    let Some(path) = flame_path() else { return };
    let mesh = Mesh::load(&path).unwrap();
    assert_eq!(mesh.num_vertices(), 5023);
    assert_eq!(mesh.num_faces(), 9976);
    let Some(expected) = flame_reference() else {
        return;
    };
    assert_eq!(
        mesh.num_vertices() as u64,
        expected["num_vertices"].as_u64().unwrap()
    );
    assert_eq!(
        mesh.num_faces() as u64,
        expected["num_faces"].as_u64().unwrap()
    );
    let bb = mesh.bounding_box().unwrap();
    let (min, max) = (
        f64_list(&expected["bbox_min"]),
        f64_list(&expected["bbox_max"]),
    );
    for k in 0..3 {
        assert_eq!(f64::from(bb.min[k]), min[k]);
        assert_eq!(f64::from(bb.max[k]), max[k]);
    }
    let sum = f64_list(&expected["coordinate_sum"]);
    for (k, &want) in sum.iter().enumerate() {
        let got: f64 = mesh.vertices.iter().map(|v| f64::from(v[k])).sum();
        assert!((got - want).abs() < 1e-9, "axis {k}: {got} vs {want}");
    }
    assert_eq!(mesh.likely_units(), hava_mesh::LikelyUnits::Metres);
}

/// plyfile's summary of FLAME; absent when the script ran without the asset.
pub fn flame_reference() -> Option<serde_json::Value> {
    let path = fixture("flame_expected.json");
    if !path.exists() {
        hava_testkit::skip_optional(&format!(
            "{} not found (fixture script ran without FLAME)",
            path.display()
        ));
        return None;
    }
    Some(read_json("flame_expected.json"))
}
