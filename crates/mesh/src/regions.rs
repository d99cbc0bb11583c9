//! Named vertex regions of a registered topology (lips, eye region, forehead, ...), as the
//! metrics and the pose weights use them.
//!
//! Sources, as published datasets ship them:
//! - FLAME's `FLAME_masks.pkl`: a pickle of a dict name -> integer index array
//!   ([`Regions::from_pickle`]);
//! - index lists in text files, comma / whitespace / newline separated, like BIWI's
//!   `lve.txt` ([`read_index_list`]);
//! - per-vertex weights, one float per vertex per line or a `.npy` of N floats, like
//!   MeshTalk's masks, thresholded ([`read_weight_mask`]).
//!
//! Indices are zero-based, validated against the vertex count, and stored sorted without
//! duplicates (FLAME's `lips` lists 254 indices of 250 distinct vertices; a region is a
//! set).

use std::collections::BTreeMap;
use std::path::Path;

use hava_io::PyValue;

use crate::error::{MeshError, Result};

/// Region names used by FLAME's masks, which published VOCASET metrics use.
pub const LIPS: &str = "lips";
/// FLAME's eye region (superset of the left and right eye regions, eyeballs excluded).
pub const EYE_REGION: &str = "eye_region";
/// FLAME's forehead region.
pub const FOREHEAD: &str = "forehead";

/// Named vertex regions of one topology with `num_vertices` vertices.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Regions {
    num_vertices: usize,
    regions: BTreeMap<String, Vec<u32>>,
}

/// Converts a hava-io error into this crate's error, naming the file once.
fn io_error(path: &Path, error: hava_io::Error) -> MeshError {
    match error {
        hava_io::Error::Io { source, .. } => MeshError::io(path, source),
        other => {
            let text = other.to_string();
            let prefix = format!("{}: ", path.display());
            let message = text.strip_prefix(&prefix).unwrap_or(&text).to_string();
            MeshError::format(path, message)
        }
    }
}

/// Sorts, deduplicates and range-checks indices read from `path` for region `name`.
fn checked_indices(
    path: &Path,
    name: &str,
    indices: impl IntoIterator<Item = i64>,
    num_vertices: usize,
) -> Result<Vec<u32>> {
    let mut out = Vec::new();
    for index in indices {
        match u32::try_from(index) {
            Ok(i) if (i as usize) < num_vertices => out.push(i),
            _ => {
                return Err(MeshError::format(
                    path,
                    format!(
                        "region {name:?}: vertex index {index} is out of range for a mesh of {num_vertices} vertices"
                    ),
                ));
            }
        }
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

impl Regions {
    /// No regions yet, for a topology of `num_vertices` vertices.
    pub fn new(num_vertices: usize) -> Self {
        Self {
            num_vertices,
            regions: BTreeMap::new(),
        }
    }

    /// Reads a pickled dict name -> integer index array (or list of ints), as FLAME's
    /// `FLAME_masks.pkl`; every index must be below `num_vertices`.
    pub fn from_pickle(path: impl AsRef<Path>, num_vertices: usize) -> Result<Self> {
        let path = path.as_ref();
        let value = hava_io::pickle::read(path).map_err(|e| io_error(path, e))?;
        let items = value.as_dict().ok_or_else(|| {
            MeshError::format(
                path,
                format!(
                    "expected a dict of region name -> vertex indices, found a {}",
                    value.type_name()
                ),
            )
        })?;
        let mut regions = Self::new(num_vertices);
        for (key, indices) in items {
            let name = key.as_str().ok_or_else(|| {
                MeshError::format(
                    path,
                    format!("region names must be strings, found a {}", key.type_name()),
                )
            })?;
            let values = pickle_indices(path, name, indices)?;
            let indices = checked_indices(path, name, values, num_vertices)?;
            regions.regions.insert(name.to_string(), indices);
        }
        Ok(regions)
    }

    /// Adds (or replaces) region `name`; indices are sorted and deduplicated. Error if one
    /// is out of range.
    pub fn insert(&mut self, name: impl Into<String>, indices: &[u32]) -> Result<()> {
        let name = name.into();
        if let Some(&bad) = indices.iter().find(|&&i| i as usize >= self.num_vertices) {
            return Err(MeshError::invalid(format!(
                "region {name:?}: vertex index {bad} is out of range for a mesh of {} vertices",
                self.num_vertices
            )));
        }
        let mut sorted = indices.to_vec();
        sorted.sort_unstable();
        sorted.dedup();
        self.regions.insert(name, sorted);
        Ok(())
    }

    /// Adds region `name` from an index list file (see [`read_index_list`]).
    pub fn insert_index_file(
        &mut self,
        name: impl Into<String>,
        path: impl AsRef<Path>,
    ) -> Result<()> {
        let indices = read_index_list(path, self.num_vertices)?;
        self.regions.insert(name.into(), indices);
        Ok(())
    }

    /// Adds region `name` from a per-vertex weight file (see [`read_weight_mask`]).
    pub fn insert_weight_file(
        &mut self,
        name: impl Into<String>,
        path: impl AsRef<Path>,
        threshold: f64,
    ) -> Result<()> {
        let indices = read_weight_mask(path, self.num_vertices, threshold)?;
        self.regions.insert(name.into(), indices);
        Ok(())
    }

    /// The vertex count the regions were validated against.
    pub fn num_vertices(&self) -> usize {
        self.num_vertices
    }

    /// Region names, sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.regions.keys().map(String::as_str)
    }

    /// Number of regions.
    pub fn len(&self) -> usize {
        self.regions.len()
    }

    /// Whether there are no regions.
    pub fn is_empty(&self) -> bool {
        self.regions.is_empty()
    }

    /// The sorted, distinct vertex indices of region `name`.
    pub fn get(&self, name: &str) -> Option<&[u32]> {
        self.regions.get(name).map(Vec::as_slice)
    }

    /// Like [`get`](Self::get), but a missing region is an error listing the available
    /// ones.
    pub fn require(&self, name: &str) -> Result<&[u32]> {
        self.get(name).ok_or_else(|| {
            MeshError::invalid(format!(
                "no vertex region named {name:?} (available: {})",
                self.names().collect::<Vec<_>>().join(", ")
            ))
        })
    }

    /// The lip region (FLAME's `lips`).
    pub fn lips(&self) -> Option<&[u32]> {
        self.get(LIPS)
    }

    /// The eye region (FLAME's `eye_region`).
    pub fn eye_region(&self) -> Option<&[u32]> {
        self.get(EYE_REGION)
    }

    /// The forehead region (FLAME's `forehead`).
    pub fn forehead(&self) -> Option<&[u32]> {
        self.get(FOREHEAD)
    }

    /// A per-vertex membership mask of region `name` (`true` inside).
    pub fn mask(&self, name: &str) -> Option<Vec<bool>> {
        let indices = self.get(name)?;
        let mut mask = vec![false; self.num_vertices];
        for &i in indices {
            mask[i as usize] = true;
        }
        Some(mask)
    }
}

/// Integer indices of one pickled region (numpy integer array or list of ints).
fn pickle_indices(path: &Path, name: &str, value: &PyValue) -> Result<Vec<i64>> {
    let wrong = |found: &str| {
        MeshError::format(
            path,
            format!("region {name:?}: expected integer vertex indices, found {found}"),
        )
    };
    match value {
        PyValue::Array(array) => {
            use hava_io::DType::*;
            if matches!(array.dtype(), Float32 | Float64 | Bool) || array.shape().len() > 1 {
                return Err(wrong(&format!(
                    "a {} array of shape {:?}",
                    array.dtype(),
                    array.shape()
                )));
            }
            array.to_i64_vec().map_err(|e| io_error(path, e))
        }
        PyValue::List(items) | PyValue::Tuple(items) => items
            .iter()
            .map(|item| match item {
                PyValue::Int(i) => Ok(*i),
                other => Err(wrong(&format!("a {}", other.type_name()))),
            })
            .collect(),
        other => Err(wrong(&format!("a {}", other.type_name()))),
    }
}

/// Reads zero-based vertex indices from a text file: integers separated by commas and/or
/// whitespace (newlines included); trailing separators and blank lines are fine. Anything
/// that is not a non-negative integer is an error naming the line; indices must be below
/// `num_vertices`. Returns them sorted, without duplicates.
pub fn read_index_list(path: impl AsRef<Path>, num_vertices: usize) -> Result<Vec<u32>> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| MeshError::io(path, e))?;
    let mut indices = Vec::new();
    for (line_index, line) in text.lines().enumerate() {
        let line_number = line_index + 1;
        for token in line
            .split(|c: char| c == ',' || c == ';' || c.is_whitespace())
            .filter(|t| !t.is_empty())
        {
            let index: u32 = token.parse().map_err(|_| {
                MeshError::parse(
                    path,
                    line_number,
                    format!("{token:?} is not a vertex index (a non-negative integer)"),
                )
            })?;
            if index as usize >= num_vertices {
                return Err(MeshError::parse(
                    path,
                    line_number,
                    format!(
                        "vertex index {index} is out of range for a mesh of {num_vertices} vertices"
                    ),
                ));
            }
            indices.push(index);
        }
    }
    if indices.is_empty() {
        return Err(MeshError::format(path, "no vertex indices in the file"));
    }
    indices.sort_unstable();
    indices.dedup();
    Ok(indices)
}

/// Reads one weight per vertex, from a `.npy` (any shape; its elements in C order) or a
/// text file of numbers separated by whitespace, commas or newlines (numpy.savetxt,
/// MeshTalk's masks). NaN weights are an error naming the line (text) or the vertex
/// (npy); the count is not checked here, callers compare it with their mesh.
pub fn read_weights(path: impl AsRef<Path>) -> Result<Vec<f64>> {
    let path = path.as_ref();
    let is_npy = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npy"));
    if is_npy {
        let array = hava_io::NpyArray::read(path).map_err(|e| io_error(path, e))?;
        let weights = array.to_f64_vec().map_err(|e| io_error(path, e))?;
        if let Some(i) = weights.iter().position(|w| w.is_nan()) {
            return Err(MeshError::format(
                path,
                format!("weight of vertex {i} is NaN"),
            ));
        }
        return Ok(weights);
    }
    let text = std::fs::read_to_string(path).map_err(|e| MeshError::io(path, e))?;
    let mut weights = Vec::new();
    for (line_index, line) in text.lines().enumerate() {
        for token in line.split(|c: char| c == ',' || c.is_whitespace()) {
            if token.is_empty() {
                continue;
            }
            let weight: f64 = token.parse().map_err(|_| {
                MeshError::parse(path, line_index + 1, format!("{token:?} is not a number"))
            })?;
            if weight.is_nan() {
                return Err(MeshError::parse(path, line_index + 1, "weight is NaN"));
            }
            weights.push(weight);
        }
    }
    if weights.is_empty() {
        return Err(MeshError::format(path, "no weights in the file"));
    }
    Ok(weights)
}

/// Reads one weight per vertex ([`read_weights`]) and returns the vertices whose weight
/// is `>= threshold`, sorted. The count must match `num_vertices`.
pub fn read_weight_mask(
    path: impl AsRef<Path>,
    num_vertices: usize,
    threshold: f64,
) -> Result<Vec<u32>> {
    let path = path.as_ref();
    let weights = read_weights(path)?;
    if weights.len() != num_vertices {
        return Err(MeshError::format(
            path,
            format!(
                "holds {} weights but the mesh has {num_vertices} vertices",
                weights.len()
            ),
        ));
    }
    Ok(weights
        .iter()
        .enumerate()
        .filter(|&(_, &w)| w >= threshold)
        .map(|(i, _)| i as u32)
        .collect())
}
