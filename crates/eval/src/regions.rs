//! Where the metric regions (lips, eye region, upper face) and the faces used for the graph
//! and heatmaps come from.
//!
//! Regions: a file given by the caller (`FLAME_masks.pkl`, read by hava-mesh, or a
//! `regions.json` like the default face's), else, for meshes of the default face's 468
//! vertices, the project's `assets/face/regions.json` (built into this crate). FLAME-sized
//! meshes have no built-in regions: FLAME's masks are not redistributable, so the caller
//! passes `FLAME_masks.pkl`. Lip error uses `lips`, eye error `eye_region` (as in the
//! assets README and published VOCASET work).

use std::path::Path;

use hava_mesh::Mesh;
use hava_mesh::regions::Regions;

use crate::error::{EvalError, Result};
use crate::metrics::MetricRegions;

/// The default face's region file (`assets/face/regions.json`).
pub const DEFAULT_FACE_REGIONS_JSON: &str = include_str!("../../../assets/face/regions.json");
/// The default face's mesh (`assets/face/canonical_face.obj`): its faces give the graph and
/// the heatmaps of 468-vertex datasets.
pub const DEFAULT_FACE_OBJ: &str = include_str!("../../../assets/face/canonical_face.obj");
/// Vertices of the default face.
pub const DEFAULT_FACE_VERTICES: usize = hava_rig::DEFAULT_FACE_VERTICES;
/// Vertices of FLAME (VOCASET).
pub const FLAME_VERTICES: usize = 5023;

/// Parses a region JSON file: an object with `"regions": {name: [indices]}` (optionally
/// `"num_vertices"`, checked), or directly `{name: [indices]}`. `origin` names it in errors.
pub fn parse_regions_json(text: &str, origin: &Path, num_vertices: usize) -> Result<Regions> {
    let value: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| EvalError::format(origin, format!("not JSON: {e}")))?;
    let object = value
        .as_object()
        .ok_or_else(|| EvalError::format(origin, "expected a JSON object of regions"))?;
    if let Some(n) = object.get("num_vertices") {
        let n = n
            .as_u64()
            .ok_or_else(|| EvalError::format(origin, "num_vertices is not a count"))?;
        if n as usize != num_vertices {
            return Err(EvalError::format(
                origin,
                format!("regions are for {n}-vertex meshes, the dataset's have {num_vertices}"),
            ));
        }
    }
    let map = match object.get("regions") {
        Some(regions) => regions
            .as_object()
            .ok_or_else(|| EvalError::format(origin, "\"regions\" is not an object"))?,
        None => object,
    };
    let mut regions = Regions::new(num_vertices);
    for (name, list) in map {
        let items = list.as_array().ok_or_else(|| {
            EvalError::format(origin, format!("region {name:?} is not a list of indices"))
        })?;
        let indices = items
            .iter()
            .map(|v| {
                v.as_u64()
                    .and_then(|i| u32::try_from(i).ok())
                    .ok_or_else(|| {
                        EvalError::format(
                            origin,
                            format!("region {name:?}: {v} is not a vertex index"),
                        )
                    })
            })
            .collect::<Result<Vec<u32>>>()?;
        regions
            .insert(name.clone(), &indices)
            .map_err(|e| EvalError::format(origin, e.to_string()))?;
    }
    Ok(regions)
}

/// Reads a region file by extension: `.pkl` (FLAME_masks.pkl) or `.json`.
pub fn read_regions_file(path: &Path, num_vertices: usize) -> Result<Regions> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("pkl") | Some("pickle") => Ok(Regions::from_pickle(path, num_vertices)?),
        Some("json") => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| EvalError::io(path, "cannot read region file", e))?;
            parse_regions_json(&text, path, num_vertices)
        }
        _ => Err(EvalError::format(
            path,
            "unknown region file type (expected FLAME_masks.pkl-style .pkl or regions.json-style .json)",
        )),
    }
}

/// The metric regions for meshes of `num_vertices` vertices: from `file` when given, else
/// the default face's built-in regions when the count matches it.
pub fn metric_regions(file: Option<&Path>, num_vertices: usize) -> Result<MetricRegions> {
    if let Some(path) = file {
        let regions = read_regions_file(path, num_vertices)?;
        return MetricRegions::from_regions(&regions, &path.display().to_string());
    }
    if num_vertices == DEFAULT_FACE_VERTICES {
        let origin = Path::new("assets/face/regions.json");
        let regions = parse_regions_json(DEFAULT_FACE_REGIONS_JSON, origin, num_vertices)?;
        return MetricRegions::from_regions(&regions, "assets/face/regions.json (built in)");
    }
    let hint = if num_vertices == FLAME_VERTICES {
        "FLAME meshes: pass FLAME's FLAME_masks.pkl"
    } else {
        "pass a FLAME_masks.pkl-style pickle or a regions.json with lips, eye_region and upper_face (or forehead + nose)"
    };
    Err(EvalError::Options(format!(
        "no built-in metric regions for {num_vertices}-vertex meshes ({hint}) as the regions file"
    )))
}

/// The default face mesh (468 vertices, metres).
pub fn default_face_mesh() -> Result<Mesh> {
    Ok(hava_mesh::obj::parse_obj(
        DEFAULT_FACE_OBJ.as_bytes(),
        Path::new("assets/face/canonical_face.obj"),
    )?)
}
