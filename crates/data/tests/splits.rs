//! The standard VOCASET split on a fixture with the real subject names, and custom split
//! files in both formats, against the memberships the fixture script computed (fnmatch).

mod common;

use common::{fixture, manifest, strings};
use hava_data::split::{VOCASET_TEST_SUBJECTS, VOCASET_TRAIN_SUBJECTS, VOCASET_VAL_SUBJECTS};
use hava_data::{Dataset, SplitSpec};

fn keys(dataset: &Dataset, indices: &[usize]) -> Vec<String> {
    let mut keys: Vec<String> = indices
        .iter()
        .map(|&i| dataset.sequences()[i].key())
        .collect();
    keys.sort();
    keys
}

#[test]
fn standard_vocaset_split_membership() {
    let m = &manifest()["faceformer_splits"];
    let dataset = Dataset::open(fixture("faceformer_splits")).unwrap();
    assert_eq!(dataset.len() as u64, m["sequences_total"].as_u64().unwrap());
    let spec = SplitSpec::vocaset_standard();
    assert_eq!(spec.names(), ["train", "val", "test"]);
    let mut seen = std::collections::BTreeSet::new();
    for name in ["train", "val", "test"] {
        let members = keys(&dataset, &dataset.split(&spec, name).unwrap());
        assert_eq!(members, strings(&m["standard"][name]), "{name}");
        for key in members {
            assert!(seen.insert(key.clone()), "{key} is in two splits");
        }
    }
    // 8 subjects x 4 sentences + 2 x 2 sentences (21-40) twice.
    assert_eq!(seen.len(), 8 * 4 + 2 * 2 + 2 * 2);
    assert_eq!(
        VOCASET_TRAIN_SUBJECTS.len() + VOCASET_VAL_SUBJECTS.len() + VOCASET_TEST_SUBJECTS.len(),
        12
    );
    assert!(
        spec.contains("val", VOCASET_VAL_SUBJECTS[0], "sentence21")
            .unwrap()
    );
    assert!(
        !spec
            .contains("val", VOCASET_VAL_SUBJECTS[0], "sentence20")
            .unwrap()
    );
    assert!(
        spec.contains("train", VOCASET_TRAIN_SUBJECTS[7], "sentence01")
            .unwrap()
    );
    assert!(
        !spec
            .contains("test", VOCASET_TRAIN_SUBJECTS[7], "sentence40")
            .unwrap()
    );
    assert!(dataset.split(&spec, "dev").is_err());
}

#[test]
fn custom_split_files_in_text_and_json() {
    let m = &manifest()["faceformer_splits"];
    let dataset = Dataset::open(fixture("faceformer_splits")).unwrap();
    for file in ["custom_split.txt", "custom_split.json"] {
        let spec = SplitSpec::from_file(fixture("faceformer_splits").join(file)).unwrap();
        let mut names = spec.names();
        names.sort();
        assert_eq!(names, ["holdout", "train"], "{file}");
        for name in ["train", "holdout"] {
            let members = keys(&dataset, &dataset.split(&spec, name).unwrap());
            assert_eq!(members, strings(&m["custom"][name]), "{file} {name}");
        }
    }
}

#[test]
fn malformed_split_files_are_errors_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    for (name, text) in [
        ("a.txt", "train FaceTalk_170728_03272_TA\n"),
        ("b.txt", "train: X:5-1\n"),
        ("c.txt", "# nothing\n"),
        ("d.json", "{\"train\": \"X\"}"),
        ("e.json", "[1, 2"),
    ] {
        let path = tmp.path().join(name);
        std::fs::write(&path, text).unwrap();
        let err = SplitSpec::from_file(&path).unwrap_err();
        assert!(err.to_string().contains(name), "{name}: {err}");
    }
}
