//! Vertex regions from the formats datasets ship, checked against the regions numpy
//! computes from the same files (scripts/fixtures/mesh_regions.py).

use std::path::{Path, PathBuf};

use hava_mesh::regions::{self, Regions};
use serde_json::Value;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/mesh_regions")
}

fn expected() -> Value {
    serde_json::from_str(&std::fs::read_to_string(fixtures().join("expected.json")).unwrap())
        .unwrap()
}

fn indices(v: &Value) -> Vec<u32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|i| i.as_u64().unwrap() as u32)
        .collect()
}

fn num_vertices() -> usize {
    expected()["num_vertices"].as_u64().unwrap() as usize
}

#[test]
fn regions_from_a_pickle_match_numpy_unique() {
    let e = expected();
    let regions = Regions::from_pickle(fixtures().join("masks.pkl"), num_vertices()).unwrap();
    let want = e["pickle"].as_object().unwrap();
    assert_eq!(regions.len(), want.len());
    for (name, idx) in want {
        assert_eq!(
            regions.get(name).unwrap(),
            indices(idx).as_slice(),
            "{name}"
        );
    }
    assert_eq!(regions.lips().unwrap(), indices(&want["lips"]).as_slice());
    assert_eq!(
        regions.eye_region().unwrap(),
        indices(&want["eye_region"]).as_slice()
    );
    assert_eq!(
        regions.forehead().unwrap(),
        indices(&want["forehead"]).as_slice()
    );
    let mask = regions.mask("nose").unwrap();
    assert_eq!(
        mask.iter().filter(|&&m| m).count(),
        want["nose"].as_array().unwrap().len()
    );
    let err = regions.require("ears").unwrap_err().to_string();
    assert!(err.contains("\"ears\"") && err.contains("lips"), "{err}");
}

#[test]
fn index_list_with_mixed_and_trailing_separators() {
    let e = expected();
    let got = regions::read_index_list(fixtures().join("lve.txt"), num_vertices()).unwrap();
    assert_eq!(got, indices(&e["index_list"]));
    let mut regions = Regions::new(num_vertices());
    regions
        .insert_index_file("lips", fixtures().join("lve.txt"))
        .unwrap();
    assert_eq!(regions.lips().unwrap(), got.as_slice());
}

#[test]
fn weight_masks_threshold_inclusively() {
    let e = expected();
    let t = e["threshold"].as_f64().unwrap();
    let from_text =
        regions::read_weight_mask(fixtures().join("weights.txt"), num_vertices(), t).unwrap();
    assert_eq!(from_text, indices(&e["weights_txt"]));
    assert!(
        from_text.contains(&3),
        "a weight equal to the threshold is inside"
    );
    let from_npy =
        regions::read_weight_mask(fixtures().join("weights.npy"), num_vertices(), t).unwrap();
    assert_eq!(from_npy, indices(&e["weights_npy"]));
    let mut regions = Regions::new(num_vertices());
    regions
        .insert_weight_file("mouth", fixtures().join("weights.npy"), t)
        .unwrap();
    assert_eq!(regions.get("mouth").unwrap(), from_npy.as_slice());
}

#[test]
fn bad_region_files_are_errors_naming_file_and_problem() {
    let e = expected();
    let n = num_vertices();
    let t = e["threshold"].as_f64().unwrap();
    for (name, problem) in e["bad"].as_object().unwrap() {
        let path = fixtures().join(name);
        let err = if name.ends_with(".pkl") {
            Regions::from_pickle(&path, n).map(|_| ()).unwrap_err()
        } else if name.contains("weights") {
            regions::read_weight_mask(&path, n, t)
                .map(|_| ())
                .unwrap_err()
        } else {
            regions::read_index_list(&path, n).map(|_| ()).unwrap_err()
        };
        let text = err.to_string();
        let problem = problem.as_str().unwrap();
        assert!(
            text.contains(name.as_str()),
            "{name}: does not name the file: {text}"
        );
        assert!(
            text.contains(problem),
            "{name}: does not say {problem:?}: {text}"
        );
        assert_eq!(
            text.matches(name.as_str()).count(),
            1,
            "{name}: names the file once: {text}"
        );
    }
}

#[test]
fn insert_validates_against_the_vertex_count() {
    let mut regions = Regions::new(10);
    regions.insert("a", &[3, 1, 3, 9]).unwrap();
    assert_eq!(regions.get("a").unwrap(), &[1, 3, 9]);
    let err = regions.insert("b", &[10]).unwrap_err().to_string();
    assert!(
        err.contains("\"b\"") && err.contains("10 vertices"),
        "{err}"
    );
    assert!(regions.get("b").is_none());
}

/// FLAME's real masks, if the asset is present: sizes as shared/assets/README.md lists
/// them, counted as distinct vertices.
#[test]
fn real_flame_masks_load_against_the_flame_vertex_count() {
    let path = hava_testkit::shared_asset("flame/FLAME_masks.pkl");
    if !path.exists() {
        hava_testkit::skip_optional(&format!("{} not found", path.display()));
        return;
    }
    let regions = Regions::from_pickle(&path, 5023).unwrap();
    assert_eq!(regions.len(), 14);
    assert_eq!(regions.lips().unwrap().len(), 250);
    assert_eq!(regions.eye_region().unwrap().len(), 751);
    assert_eq!(regions.forehead().unwrap().len(), 133);
    assert!(
        Regions::from_pickle(&path, 4000).is_err(),
        "indices beyond a smaller mesh"
    );
}
