//! A summary of a mesh for people (`hava info`): counts, connectivity, size, units guess
//! and topology hash.

use std::fmt;

use crate::Mesh;
use crate::error::Result;
use crate::geometry::{BoundingBox, LikelyUnits};
use crate::topology::{self, Csr};

#[derive(Debug, Clone, PartialEq)]
pub struct MeshInfo {
    pub num_vertices: usize,
    pub num_faces: usize,
    /// Undirected, deduplicated edges.
    pub num_edges: usize,
    /// Connected pieces (isolated vertices count as pieces). FLAME: head and two eyes.
    pub num_components: usize,
    /// Connected groups of boundary edges (edges used by one face): the holes, such as
    /// the neck and mouth openings of a head.
    pub num_boundary_loops: usize,
    /// Faces with a repeated vertex index.
    pub degenerate_faces: usize,
    /// `V - E + F`.
    pub euler_characteristic: i64,
    pub bounding_box: Option<BoundingBox>,
    /// Bounding-box diagonal, 0 for an empty mesh.
    pub diagonal: f64,
    pub likely_units: LikelyUnits,
    pub topology_hash: u64,
    pub has_uvs: bool,
    pub has_normals: bool,
}

impl MeshInfo {
    /// Summarises `mesh`; error only if a face references a missing vertex.
    pub fn of(mesh: &Mesh) -> Result<Self> {
        let csr = mesh.neighbours()?;
        let (num_components, _) = topology::connected_components(&csr);
        let boundary = topology::boundary_edges(&mesh.faces);
        let boundary_graph = Csr::from_edges(mesh.num_vertices(), &boundary)?;
        let (boundary_components, _) = topology::connected_components(&boundary_graph);
        let off_boundary = (0..mesh.num_vertices())
            .filter(|&v| boundary_graph.degree(v) == 0)
            .count();
        let bounding_box = mesh.bounding_box();
        let diagonal = bounding_box.map_or(0.0, |b| b.diagonal());
        Ok(Self {
            num_vertices: mesh.num_vertices(),
            num_faces: mesh.num_faces(),
            num_edges: csr.num_directed_edges() / 2,
            num_components,
            num_boundary_loops: boundary_components - off_boundary,
            degenerate_faces: mesh.degenerate_faces(),
            euler_characteristic: mesh.num_vertices() as i64
                - (csr.num_directed_edges() / 2) as i64
                + mesh.num_faces() as i64,
            bounding_box,
            diagonal,
            likely_units: LikelyUnits::from_diagonal(diagonal),
            topology_hash: mesh.topology_hash(),
            has_uvs: mesh.uvs.is_some(),
            has_normals: mesh.normals.is_some(),
        })
    }
}

impl fmt::Display for MeshInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "vertices:        {}", self.num_vertices)?;
        writeln!(f, "triangles:       {}", self.num_faces)?;
        writeln!(f, "edges:           {}", self.num_edges)?;
        writeln!(f, "components:      {}", self.num_components)?;
        writeln!(f, "boundary loops:  {}", self.num_boundary_loops)?;
        writeln!(f, "euler (V-E+F):   {}", self.euler_characteristic)?;
        if self.degenerate_faces > 0 {
            writeln!(f, "degenerate faces: {}", self.degenerate_faces)?;
        }
        if let Some(bb) = &self.bounding_box {
            writeln!(f, "bounding box:    {:?} .. {:?}", bb.min, bb.max)?;
        }
        writeln!(
            f,
            "diagonal:        {:.6} (likely units: {})",
            self.diagonal, self.likely_units
        )?;
        writeln!(
            f,
            "uvs / normals:   {} / {}",
            yes_no(self.has_uvs),
            yes_no(self.has_normals)
        )?;
        write!(f, "topology hash:   {:016x}", self.topology_hash)
    }
}

fn yes_no(value: bool) -> &'static str {
    if value { "yes" } else { "no" }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two separate squares (each two triangles, one boundary loop of 4 edges) and an
    /// unused vertex: 3 components, 2 loops, V - E + F = 9 - 10 + 4 = 3.
    #[test]
    fn info_of_two_squares_and_a_stray_vertex() {
        let mut vertices = Vec::new();
        for offset in [0.0, 5.0] {
            vertices.extend([
                [offset, 0., 0.],
                [offset + 1., 0., 0.],
                [offset + 1., 1., 0.],
                [offset, 1., 0.],
            ]);
        }
        vertices.push([0.0, 0.0, 0.3]);
        let faces = vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]];
        let info = MeshInfo::of(&Mesh::new(vertices, faces).unwrap()).unwrap();
        assert_eq!(info.num_edges, 10);
        assert_eq!(info.num_components, 3);
        assert_eq!(info.num_boundary_loops, 2);
        assert_eq!(info.euler_characteristic, 3);
        assert_eq!(info.degenerate_faces, 0);
        assert!(info.to_string().contains("components:      3"));
    }
}
