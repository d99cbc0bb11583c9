//! Shared test helpers: synthetic meshes and the path of the shared FLAME asset.
#![allow(dead_code)]

use hava_mesh::Mesh;

/// A UV sphere of `radius` at `centre`, faces counter-clockwise seen from outside.
/// With `keep` the faces whose centroid fails the predicate are dropped (open shapes).
pub fn uv_sphere(
    radius: f32,
    centre: [f32; 3],
    stacks: u32,
    slices: u32,
    keep: impl Fn([f32; 3]) -> bool,
) -> Mesh {
    let mut vertices = Vec::new();
    for i in 0..=stacks {
        let theta = std::f32::consts::PI * i as f32 / stacks as f32; // from +y down
        for j in 0..slices {
            let phi = 2.0 * std::f32::consts::PI * j as f32 / slices as f32;
            vertices.push([
                centre[0] + radius * theta.sin() * phi.sin(),
                centre[1] + radius * theta.cos(),
                centre[2] + radius * theta.sin() * phi.cos(),
            ]);
        }
    }
    let index = |i: u32, j: u32| i * slices + j % slices;
    let mut faces = Vec::new();
    for i in 0..stacks {
        for j in 0..slices {
            let (a, b, c, d) = (
                index(i, j),
                index(i + 1, j),
                index(i + 1, j + 1),
                index(i, j + 1),
            );
            // Outward (counter-clockwise from outside): a -> b -> c and a -> c -> d.
            for face in [[a, b, c], [a, c, d]] {
                let ps = face.map(|v| vertices[v as usize]);
                let centroid = [0, 1, 2].map(|k| (ps[0][k] + ps[1][k] + ps[2][k]) / 3.0);
                if keep(centroid) {
                    faces.push(face);
                }
            }
        }
    }
    Mesh::new(vertices, faces).unwrap()
}

pub fn sphere() -> Mesh {
    uv_sphere(1.0, [0.0; 3], 48, 96, |_| true)
}

/// The shared FLAME sample, or `None` (after a loud message) when it is absent.
pub fn flame(test: &str) -> Option<Mesh> {
    let path = hava_testkit::shared_asset_or_skip("flame/FLAME_sample.ply", test)?;
    Some(Mesh::load(&path).expect("FLAME sample loads"))
}

pub fn is_background(pixel: [u8; 4], background: [u8; 4]) -> bool {
    pixel == background
}
