//! Topology against numpy (scripts/fixtures/mesh_formats.py: np.unique of sorted face
//! edges, np.bincount degrees, np.cross normals) on a shuffled generated mesh, and the
//! structural invariants of the CSR on the FLAME template.

mod common;

use std::collections::HashSet;

use common::*;
use hava_mesh::{Mesh, topology};

#[test]
fn edges_degrees_euler_and_hash_match_numpy() {
    let expected = read_json("topology_expected.json");
    let mesh = Mesh::load(fixture(expected["file"].as_str().unwrap())).unwrap();
    assert_eq!(
        mesh.num_vertices() as u64,
        expected["num_vertices"].as_u64().unwrap()
    );
    assert_eq!(mesh.faces, u32_rows::<3>(&expected["faces"]));
    assert_eq!(mesh.edges(), u32_rows::<2>(&expected["edges"]));

    let csr = mesh.neighbours().unwrap();
    let degrees: Vec<u32> = expected["degrees"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d.as_u64().unwrap() as u32)
        .collect();
    assert_eq!(csr.degrees(), degrees);
    assert_eq!(
        topology::euler_characteristic(mesh.num_vertices(), &mesh.faces),
        expected["euler_characteristic"].as_i64().unwrap()
    );
    assert_eq!(
        format!("{:016x}", mesh.topology_hash()),
        expected["topology_hash"].as_str().unwrap()
    );
}

#[test]
fn csr_lists_exactly_the_numpy_edges_in_both_directions() {
    let expected = read_json("topology_expected.json");
    let mesh = Mesh::load(fixture(expected["file"].as_str().unwrap())).unwrap();
    let csr = mesh.neighbours().unwrap();
    let mut from_csr = Vec::new();
    for u in 0..csr.num_vertices() {
        for &v in csr.neighbours(u) {
            from_csr.push([u as u32, v]);
        }
    }
    let mut from_numpy = Vec::new();
    for [a, b] in u32_rows::<2>(&expected["edges"]) {
        from_numpy.push([a, b]);
        from_numpy.push([b, a]);
    }
    from_numpy.sort_unstable();
    // CSR rows are in vertex order with sorted neighbours, i.e. lexicographic order.
    assert_eq!(from_csr, from_numpy);
}

#[test]
fn vertex_normals_match_numpy_area_weighted_normals() {
    let expected = read_json("topology_expected.json");
    let mesh = Mesh::load(fixture(expected["file"].as_str().unwrap())).unwrap();
    let want = f32_rows::<3>(&expected["vertex_normals"]);
    let got = mesh.vertex_normals();
    assert_eq!(got.len(), want.len());
    for (v, (g, w)) in got.iter().zip(&want).enumerate() {
        for k in 0..3 {
            assert!((g[k] - w[k]).abs() < 1e-6, "vertex {v}: {g:?} vs {w:?}");
        }
    }
}

#[test]
fn flame_csr_is_symmetric_and_covers_every_face_edge() {
    let Some(path) = flame_path() else { return };
    let mesh = Mesh::load(&path).unwrap();
    let csr = mesh.neighbours().unwrap();
    let edges = mesh.edges();
    assert!(csr.is_symmetric());
    assert_eq!(csr.num_directed_edges(), 2 * edges.len());
    assert_eq!(csr.offsets.len(), mesh.num_vertices() + 1);
    for face in &mesh.faces {
        for (a, b) in [(face[0], face[1]), (face[1], face[2]), (face[2], face[0])] {
            assert!(csr.neighbours(a as usize).binary_search(&b).is_ok());
            assert!(csr.neighbours(b as usize).binary_search(&a).is_ok());
        }
    }
    for v in 0..csr.num_vertices() {
        let row = csr.neighbours(v);
        assert!(
            row.windows(2).all(|w| w[0] < w[1]),
            "row {v} not sorted/unique"
        );
        assert!(!row.contains(&(v as u32)), "self-loop at {v}");
    }
    // Every CSR entry comes from a face edge.
    let face_edges: HashSet<[u32; 2]> = edges.iter().copied().collect();
    for u in 0..csr.num_vertices() {
        for &v in csr.neighbours(u) {
            let key = [(u as u32).min(v), (u as u32).max(v)];
            assert!(face_edges.contains(&key));
        }
    }
    // Each component is a sphere with holes (genus 0): V - E + F = sum of (2 - holes)
    // = 2 * components - boundary loops. FLAME: head with open neck and mouth, two eyes.
    let euler = topology::euler_characteristic(mesh.num_vertices(), &mesh.faces);
    let (components, _) = topology::connected_components(&csr);
    let boundary = topology::boundary_edges(&mesh.faces);
    let boundary_csr = hava_mesh::Csr::from_edges(mesh.num_vertices(), &boundary).unwrap();
    let on_boundary = (0..mesh.num_vertices()).filter(|&v| boundary_csr.degree(v) > 0);
    assert!(
        on_boundary.clone().all(|v| boundary_csr.degree(v) == 2),
        "boundary not loops"
    );
    let (boundary_components, labels) = topology::connected_components(&boundary_csr);
    let isolated = (0..mesh.num_vertices())
        .filter(|&v| boundary_csr.degree(v) == 0)
        .count();
    let loops: HashSet<u32> = on_boundary.map(|v| labels[v]).collect();
    assert_eq!(loops.len(), boundary_components - isolated);
    assert!(
        components > 1 && !loops.is_empty(),
        "{components} components, {} loops",
        loops.len()
    );
    assert_eq!(euler, 2 * components as i64 - loops.len() as i64);

    let Some(text) = std::fs::read_to_string(fixture("flame_expected.json")).ok() else {
        hava_testkit::skip_optional(
            "flame_expected.json not found (fixture script ran without FLAME)",
        );
        return;
    };
    let expected: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(edges.len() as u64, expected["num_edges"].as_u64().unwrap());
    assert_eq!(euler, expected["euler_characteristic"].as_i64().unwrap());
    let mut histogram = vec![0u64; 1 + *csr.degrees().iter().max().unwrap() as usize];
    for d in csr.degrees() {
        histogram[d as usize] += 1;
    }
    let want: Vec<u64> = expected["degree_histogram"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect();
    assert_eq!(histogram, want);
    assert_eq!(
        format!("{:016x}", mesh.topology_hash()),
        expected["topology_hash"].as_str().unwrap()
    );
}

#[test]
fn wrong_topology_is_reported_against_a_real_template() {
    let expected = read_json("topology_expected.json");
    let template = Mesh::load(fixture(expected["file"].as_str().unwrap())).unwrap();
    let mut moved = template.clone();
    for v in &mut moved.vertices {
        v[2] += 0.5;
    }
    template.validate_same_topology(&moved).unwrap();
    assert_eq!(template.topology_hash(), moved.topology_hash());

    let other = Mesh::load(fixture("obj_quads_ngons.obj")).unwrap();
    let err = template.validate_same_topology(&other).unwrap_err();
    let prefix = format!(
        "mesh of the wrong topology: expected {} vertices, got {}",
        template.num_vertices(),
        other.num_vertices()
    );
    assert!(err.to_string().starts_with(&prefix), "{err}");
}

fn assert_info_matches(mesh: &Mesh, expected: &serde_json::Value) {
    let info = mesh.info().unwrap();
    let reference = expected["components_and_boundary_loops"]
        .as_array()
        .unwrap();
    assert_eq!(info.num_components as u64, reference[0].as_u64().unwrap());
    assert_eq!(
        info.num_boundary_loops as u64,
        reference[1].as_u64().unwrap()
    );
    assert_eq!(
        info.euler_characteristic,
        expected["euler_characteristic"].as_i64().unwrap()
    );
    assert_eq!(
        format!("{:016x}", info.topology_hash),
        expected["topology_hash"].as_str().unwrap()
    );
}

#[test]
fn info_matches_scipy_components_and_boundary_loops() {
    let expected = read_json("topology_expected.json");
    let mesh = Mesh::load(fixture(expected["file"].as_str().unwrap())).unwrap();
    assert_info_matches(&mesh, &expected);
    let edges = expected["edges"].as_array().unwrap().len();
    assert_eq!(mesh.info().unwrap().num_edges, edges);

    let Some(path) = flame_path() else { return };
    if !fixture("flame_expected.json").exists() {
        hava_testkit::skip_optional(
            "flame_expected.json not found (fixture script ran without FLAME)",
        );
        return;
    }
    let flame = Mesh::load(path).unwrap();
    assert_info_matches(&flame, &read_json("flame_expected.json"));
}
