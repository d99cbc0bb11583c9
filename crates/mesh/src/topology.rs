//! Mesh connectivity: undirected edges, CSR neighbour lists (the graph the GraphConv layers
//! sum over), a stable topology hash, and the "same topology" check a checkpoint's template
//! is verified with. Depends only on the face list, never on vertex positions.

use crate::error::{MeshError, Result};

/// Neighbour lists in compressed sparse row form: the neighbours of vertex `v` are
/// `indices[offsets[v]..offsets[v + 1]]`. Built from faces or edges, each row is sorted
/// ascending, without duplicates or `v` itself, and each undirected edge appears once in
/// each direction, so the structure is symmetric and `indices.len() == 2 * number of
/// edges`. [`Csr::from_parts`] takes any well-formed lists as they are (hava-engine's
/// kernels run on a checkpoint's lists and on their transpose).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Csr {
    /// `num_vertices + 1` entries, starting at 0, non-decreasing.
    pub offsets: Vec<u32>,
    pub indices: Vec<u32>,
}

impl Csr {
    /// Neighbour lists of the undirected edges of `faces` (see [`edges`]).
    /// Error if a face references a vertex `>= num_vertices`.
    pub fn from_faces(num_vertices: usize, faces: &[[u32; 3]]) -> Result<Self> {
        check_face_indices(num_vertices, faces)?;
        Self::from_edges(num_vertices, &edges(faces))
    }

    /// Neighbour lists of undirected `edges` (any order, duplicates and both orientations
    /// allowed, self-loops ignored). Error if an edge references a vertex `>= num_vertices`.
    pub fn from_edges(num_vertices: usize, edges: &[[u32; 2]]) -> Result<Self> {
        let mut unique: Vec<[u32; 2]> = edges
            .iter()
            .filter(|e| e[0] != e[1])
            .map(|&[a, b]| [a.min(b), a.max(b)])
            .collect();
        unique.sort_unstable();
        unique.dedup();
        if let Some(bad) = unique.iter().find(|e| e[1] as usize >= num_vertices) {
            return Err(MeshError::invalid(format!(
                "edge {bad:?} references a vertex beyond the {num_vertices} vertices"
            )));
        }
        let directed = unique.len() * 2;
        if directed > u32::MAX as usize {
            return Err(MeshError::invalid(format!(
                "{directed} directed edges do not fit 32-bit CSR offsets"
            )));
        }

        let mut offsets = vec![0u32; num_vertices + 1];
        for &[a, b] in &unique {
            offsets[a as usize + 1] += 1;
            offsets[b as usize + 1] += 1;
        }
        for v in 0..num_vertices {
            offsets[v + 1] += offsets[v];
        }
        let mut cursor: Vec<u32> = offsets[..num_vertices].to_vec();
        let mut indices = vec![0u32; directed];
        for &[a, b] in &unique {
            indices[cursor[a as usize] as usize] = b;
            cursor[a as usize] += 1;
            indices[cursor[b as usize] as usize] = a;
            cursor[b as usize] += 1;
        }
        let mut csr = Self { offsets, indices };
        for v in 0..num_vertices {
            let (start, end) = csr.row_range(v);
            csr.indices[start..end].sort_unstable();
        }
        Ok(csr)
    }

    /// Lists given as they are, after checking their shape: `offsets` has N + 1
    /// non-decreasing entries from 0 to `indices.len()`, N >= 1, and every index is below
    /// N. Rows need not be sorted or symmetric.
    pub fn from_parts(offsets: Vec<u32>, indices: Vec<u32>) -> Result<Self> {
        let Some(&first) = offsets.first() else {
            return Err(MeshError::invalid(
                "offsets is empty (needs vertex_count + 1 entries)",
            ));
        };
        let n = offsets.len() - 1;
        if n == 0 {
            return Err(MeshError::invalid("the mesh has no vertices"));
        }
        if first != 0 {
            return Err(MeshError::invalid(format!(
                "offsets[0] = {first}, must be 0"
            )));
        }
        if let Some(i) = offsets.windows(2).position(|w| w[1] < w[0]) {
            return Err(MeshError::invalid(format!(
                "offsets decrease at vertex {i}"
            )));
        }
        if offsets[n] as usize != indices.len() {
            return Err(MeshError::invalid(format!(
                "offsets end at {} but there are {} indices",
                offsets[n],
                indices.len()
            )));
        }
        if let Some(bad) = indices.iter().find(|&&j| j as usize >= n) {
            return Err(MeshError::invalid(format!(
                "neighbour index {bad} out of range for {n} vertices"
            )));
        }
        Ok(Self { offsets, indices })
    }

    pub fn num_vertices(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// Number of directed entries (twice the number of undirected edges).
    pub fn num_directed_edges(&self) -> usize {
        self.indices.len()
    }

    // Inlined across crates: hava-engine's GraphConv kernels call `neighbours` per vertex.
    #[inline]
    fn row_range(&self, v: usize) -> (usize, usize) {
        (self.offsets[v] as usize, self.offsets[v + 1] as usize)
    }

    /// Neighbours of vertex `v` (sorted, unless given unsorted to [`Csr::from_parts`]).
    /// Panics if `v >= num_vertices()`.
    #[inline]
    pub fn neighbours(&self, v: usize) -> &[u32] {
        let (start, end) = self.row_range(v);
        &self.indices[start..end]
    }

    /// Number of neighbours of vertex `v`. Panics if `v >= num_vertices()`.
    pub fn degree(&self, v: usize) -> usize {
        let (start, end) = self.row_range(v);
        end - start
    }

    /// Degree of every vertex.
    pub fn degrees(&self) -> Vec<u32> {
        self.offsets.windows(2).map(|w| w[1] - w[0]).collect()
    }

    /// True if `u` lists `v` exactly when `v` lists `u` (always true for a `Csr` built from
    /// faces or edges; useful to check one read from elsewhere). Needs sorted rows.
    pub fn is_symmetric(&self) -> bool {
        (0..self.num_vertices()).all(|u| {
            self.neighbours(u).iter().all(|&v| {
                (v as usize) < self.num_vertices()
                    && self
                        .neighbours(v as usize)
                        .binary_search(&(u as u32))
                        .is_ok()
            })
        })
    }
}

/// Undirected, deduplicated edges of triangle `faces`, each as `[a, b]` with `a < b`,
/// sorted ascending. Self-loops from degenerate faces (a repeated index) are left out.
pub fn edges(faces: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let mut all: Vec<[u32; 2]> = Vec::with_capacity(faces.len() * 3);
    for &[a, b, c] in faces {
        for (p, q) in [(a, b), (b, c), (c, a)] {
            if p != q {
                all.push([p.min(q), p.max(q)]);
            }
        }
    }
    all.sort_unstable();
    all.dedup();
    all
}

/// Edges used by exactly one face (the mesh's open borders), as `[a, b]` with `a < b`,
/// sorted. Edges used by three or more faces (non-manifold) are not boundary edges.
pub fn boundary_edges(faces: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let mut all: Vec<[u32; 2]> = Vec::with_capacity(faces.len() * 3);
    for &[a, b, c] in faces {
        for (p, q) in [(a, b), (b, c), (c, a)] {
            if p != q {
                all.push([p.min(q), p.max(q)]);
            }
        }
    }
    all.sort_unstable();
    let mut boundary = Vec::new();
    let mut i = 0;
    while i < all.len() {
        let run = all[i..].iter().take_while(|e| **e == all[i]).count();
        if run == 1 {
            boundary.push(all[i]);
        }
        i += run;
    }
    boundary
}

/// Connected components of the graph: `(count, label of each vertex)`, labels numbered
/// from 0 in order of each component's lowest vertex. Isolated vertices are components.
pub fn connected_components(csr: &Csr) -> (usize, Vec<u32>) {
    const UNSEEN: u32 = u32::MAX;
    let mut labels = vec![UNSEEN; csr.num_vertices()];
    let mut count = 0u32;
    let mut stack = Vec::new();
    for start in 0..labels.len() {
        if labels[start] != UNSEEN {
            continue;
        }
        labels[start] = count;
        stack.push(start);
        while let Some(u) = stack.pop() {
            for &v in csr.neighbours(u) {
                if labels[v as usize] == UNSEEN {
                    labels[v as usize] = count;
                    stack.push(v as usize);
                }
            }
        }
        count += 1;
    }
    (count as usize, labels)
}

/// Euler characteristic `V - E + F` (2 for a closed sphere-like surface; each boundary
/// loop and handle lowers it). `E` counts the undirected edges of [`edges`].
pub fn euler_characteristic(num_vertices: usize, faces: &[[u32; 3]]) -> i64 {
    num_vertices as i64 - edges(faces).len() as i64 + faces.len() as i64
}

/// A stable 64-bit hash of a mesh's topology: FNV-1a over the bytes of the tag
/// `hava-topology-v1`, the vertex count and face count (u64 little endian), then every face
/// index in order (u32 little endian). It covers the vertex count, the face order and each
/// face's winding; it ignores vertex positions, UVs and normals. Same value on every
/// platform and version of this crate; a changed definition gets a new tag.
pub fn topology_hash(num_vertices: usize, faces: &[[u32; 3]]) -> u64 {
    const OFFSET_BASIS: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    let mut hash = OFFSET_BASIS;
    let mut feed = |bytes: &[u8]| {
        for &byte in bytes {
            hash ^= u64::from(byte);
            hash = hash.wrapping_mul(PRIME);
        }
    };
    feed(b"hava-topology-v1");
    feed(&(num_vertices as u64).to_le_bytes());
    feed(&(faces.len() as u64).to_le_bytes());
    for face in faces {
        for index in face {
            feed(&index.to_le_bytes());
        }
    }
    hash
}

/// Checks that a mesh (`actual_*`) has the topology of a template (`expected_*`): the same
/// vertex count and identical faces in the same order and winding. The error names the
/// first difference.
pub fn validate_same_topology(
    expected_vertices: usize,
    expected_faces: &[[u32; 3]],
    actual_vertices: usize,
    actual_faces: &[[u32; 3]],
) -> Result<()> {
    let mismatch = |message: String| Err(MeshError::TopologyMismatch { message });
    if expected_vertices != actual_vertices {
        return mismatch(format!(
            "expected {expected_vertices} vertices, got {actual_vertices}"
        ));
    }
    if expected_faces.len() != actual_faces.len() {
        return mismatch(format!(
            "expected {} faces, got {}",
            expected_faces.len(),
            actual_faces.len()
        ));
    }
    if let Some(f) = (0..expected_faces.len()).find(|&f| expected_faces[f] != actual_faces[f]) {
        return mismatch(format!(
            "face {f} is {:?}, expected {:?}",
            actual_faces[f], expected_faces[f]
        ));
    }
    Ok(())
}

fn check_face_indices(num_vertices: usize, faces: &[[u32; 3]]) -> Result<()> {
    for (f, face) in faces.iter().enumerate() {
        if let Some(&bad) = face.iter().find(|&&i| i as usize >= num_vertices) {
            return Err(MeshError::invalid(format!(
                "face {f} references vertex {bad}, but there are only {num_vertices} vertices"
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Tetrahedron: every pair of its 4 vertices is an edge, so each vertex has the other
    /// three as neighbours.
    #[test]
    fn tetrahedron_neighbours_are_all_other_vertices() {
        let faces = [[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]];
        let csr = Csr::from_faces(4, &faces).unwrap();
        assert_eq!(csr.offsets, vec![0, 3, 6, 9, 12]);
        for v in 0..4u32 {
            let expected: Vec<u32> = (0..4).filter(|&u| u != v).collect();
            assert_eq!(csr.neighbours(v as usize), expected.as_slice());
        }
        assert_eq!(edges(&faces).len(), 6);
        assert_eq!(euler_characteristic(4, &faces), 2);
    }

    /// A 3x3-vertex grid split into 8 triangles by diagonals from (r, c) to (r+1, c+1):
    ///   0 - 1 - 2
    ///   | \ | \ |
    ///   3 - 4 - 5
    ///   | \ | \ |
    ///   6 - 7 - 8
    /// Hand-counted: 12 axis edges + 4 diagonals = 16 edges.
    #[test]
    fn grid_neighbours_match_hand_count() {
        let faces = [
            [0, 4, 1],
            [0, 3, 4],
            [1, 5, 2],
            [1, 4, 5],
            [3, 7, 4],
            [3, 6, 7],
            [4, 8, 5],
            [4, 7, 8],
        ];
        let csr = Csr::from_faces(9, &faces).unwrap();
        assert_eq!(edges(&faces).len(), 16);
        assert_eq!(csr.num_directed_edges(), 32);
        assert_eq!(csr.neighbours(0), &[1, 3, 4]);
        assert_eq!(csr.neighbours(2), &[1, 5]);
        assert_eq!(csr.neighbours(4), &[0, 1, 3, 5, 7, 8]);
        assert_eq!(csr.neighbours(6), &[3, 7]);
        assert_eq!(csr.neighbours(8), &[4, 5, 7]);
        assert_eq!(csr.degrees(), vec![3, 4, 2, 4, 6, 4, 2, 4, 3]);
        // The 8 outer edges of the square, each used by one triangle.
        let boundary = boundary_edges(&faces);
        let outer = [
            [0, 1],
            [1, 2],
            [2, 5],
            [5, 8],
            [7, 8],
            [6, 7],
            [3, 6],
            [0, 3],
        ];
        let mut outer = outer.to_vec();
        outer.sort_unstable();
        assert_eq!(boundary, outer);
        assert!(csr.is_symmetric());
        // A disc: V - E + F = 9 - 16 + 8 = 1.
        assert_eq!(euler_characteristic(9, &faces), 1);
    }

    #[test]
    fn degenerate_face_adds_no_self_loop() {
        let csr = Csr::from_faces(3, &[[0, 0, 1], [1, 2, 2]]).unwrap();
        assert_eq!(csr.neighbours(0), &[1]);
        assert_eq!(csr.neighbours(1), &[0, 2]);
        assert_eq!(csr.neighbours(2), &[1]);
    }

    #[test]
    fn components_of_two_triangles_and_an_isolated_vertex() {
        let csr = Csr::from_faces(7, &[[4, 5, 6], [0, 2, 1]]).unwrap();
        let (count, labels) = connected_components(&csr);
        assert_eq!(count, 3);
        assert_eq!(labels, vec![0, 0, 0, 1, 2, 2, 2]);
    }

    #[test]
    fn closed_tetrahedron_has_no_boundary() {
        assert!(boundary_edges(&[[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]]).is_empty());
    }

    #[test]
    fn isolated_vertices_have_empty_rows() {
        let csr = Csr::from_faces(5, &[[0, 1, 2]]).unwrap();
        assert_eq!(csr.offsets, vec![0, 2, 4, 6, 6, 6]);
        assert!(csr.neighbours(4).is_empty());
    }

    #[test]
    fn from_parts_keeps_well_formed_lists_and_names_what_is_wrong() {
        let csr = Csr::from_parts(vec![0, 2, 3, 3], vec![2, 1, 0]).unwrap();
        assert_eq!(csr.neighbours(0), &[2, 1]);
        assert!(csr.neighbours(2).is_empty());
        for (offsets, indices, says) in [
            (vec![], vec![], "offsets is empty"),
            (vec![0], vec![], "no vertices"),
            (vec![1, 1, 2], vec![0], "offsets[0] = 1"),
            (vec![0, 2, 1], vec![1], "decrease at vertex 1"),
            (vec![0, 1, 2], vec![1], "end at 2 but there are 1"),
            (vec![0, 1, 2], vec![1, 5], "index 5 out of range for 2"),
        ] {
            let err = Csr::from_parts(offsets, indices).unwrap_err();
            assert!(err.to_string().contains(says), "{err}");
        }
    }

    #[test]
    fn out_of_range_face_is_an_error() {
        let err = Csr::from_faces(3, &[[0, 1, 3]]).unwrap_err();
        assert!(err.to_string().contains("vertex 3"), "{err}");
    }

    #[test]
    fn topology_hash_sees_order_winding_and_vertex_count() {
        let faces = [[0, 1, 2], [2, 1, 3]];
        let base = topology_hash(4, &faces);
        assert_eq!(base, topology_hash(4, &faces));
        assert_ne!(base, topology_hash(5, &faces));
        assert_ne!(base, topology_hash(4, &[[2, 1, 3], [0, 1, 2]]));
        assert_ne!(base, topology_hash(4, &[[0, 2, 1], [2, 1, 3]]));
    }

    #[test]
    fn same_topology_check_names_the_difference() {
        let faces = [[0, 1, 2], [2, 1, 3]];
        assert!(validate_same_topology(4, &faces, 4, &faces).is_ok());
        let err = validate_same_topology(4, &faces, 5, &faces).unwrap_err();
        assert!(
            err.to_string().contains("expected 4 vertices, got 5"),
            "{err}"
        );
        let err = validate_same_topology(4, &faces, 4, &faces[..1]).unwrap_err();
        assert!(err.to_string().contains("expected 2 faces, got 1"), "{err}");
        let err = validate_same_topology(4, &faces, 4, &[[0, 1, 2], [2, 3, 1]]).unwrap_err();
        assert!(err.to_string().contains("face 1"), "{err}");
        assert!(
            err.to_string().starts_with("mesh of the wrong topology"),
            "{err}"
        );
    }
}
