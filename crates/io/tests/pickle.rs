//! The safe pickle reader, checked against what Python's own unpickler decodes from the
//! same files (scripts/fixtures/python_files.py writes both), and against files it must
//! refuse.

use std::path::{Path, PathBuf};

use hava_io::pickle::{self, PyValue};
use hava_io::{ArrayData, Error};
use serde_json::Value;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/python_files")
}

fn manifest() -> Value {
    serde_json::from_str(&std::fs::read_to_string(fixtures().join("manifest.json")).unwrap())
        .unwrap()
}

fn parse_float(text: &str) -> f64 {
    text.parse()
        .unwrap_or_else(|_| panic!("manifest float {text:?}"))
}

fn same_float(got: f64, want: f64) -> bool {
    got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan())
}

/// Asserts that `got` is the value Python decoded, described by `want` (tagged JSON).
fn assert_same(at: &str, got: &PyValue, want: &Value) {
    let tag = want["t"].as_str().unwrap();
    let v = &want["v"];
    match (tag, got) {
        ("none", PyValue::None) => {}
        ("bool", PyValue::Bool(b)) => assert_eq!(*b, v.as_bool().unwrap(), "{at}"),
        ("int", PyValue::Int(i)) => assert_eq!(*i, v.as_i64().unwrap(), "{at}"),
        ("float", PyValue::Float(f)) => {
            let w = parse_float(v.as_str().unwrap());
            assert!(same_float(*f, w), "{at}: {f} vs {w}");
        }
        ("str", PyValue::Str(s)) => assert_eq!(s, v.as_str().unwrap(), "{at}"),
        ("bytes", PyValue::Bytes(b)) => {
            let hex: String = b.iter().map(|x| format!("{x:02x}")).collect();
            assert_eq!(hex, v.as_str().unwrap(), "{at}");
        }
        ("list", PyValue::List(items)) | ("tuple", PyValue::Tuple(items)) => {
            let want_items = v.as_array().unwrap();
            assert_eq!(items.len(), want_items.len(), "{at}: length");
            for (i, (g, w)) in items.iter().zip(want_items).enumerate() {
                assert_same(&format!("{at}[{i}]"), g, w);
            }
        }
        ("dict", PyValue::Dict(items)) => {
            let want_items = v.as_array().unwrap();
            assert_eq!(items.len(), want_items.len(), "{at}: dict size");
            for ((gk, gv), w) in items.iter().zip(want_items) {
                let key_label = format!("{at}[{gk:?}]");
                assert_same(&format!("{key_label} key"), gk, &w[0]);
                assert_same(&key_label, gv, &w[1]);
            }
        }
        ("array", PyValue::Array(a)) => {
            assert_eq!(
                a.dtype().name(),
                want["dtype"].as_str().unwrap(),
                "{at}: dtype"
            );
            let shape: Vec<usize> = want["shape"]
                .as_array()
                .unwrap()
                .iter()
                .map(|d| d.as_u64().unwrap() as usize)
                .collect();
            assert_eq!(a.shape(), shape.as_slice(), "{at}: shape");
            let values = v.as_array().unwrap();
            let c = a.clone().into_c_order();
            match c.data() {
                ArrayData::Float32(x) => {
                    for (i, (g, w)) in x.iter().zip(values).enumerate() {
                        let w = parse_float(w.as_str().unwrap());
                        assert!(same_float(*g as f64, w), "{at}[{i}]: {g} vs {w}");
                    }
                }
                ArrayData::Float64(x) => {
                    for (i, (g, w)) in x.iter().zip(values).enumerate() {
                        let w = parse_float(w.as_str().unwrap());
                        assert!(same_float(*g, w), "{at}[{i}]: {g} vs {w}");
                    }
                }
                ArrayData::UInt64(x) => {
                    let w: Vec<u64> = values.iter().map(|w| w.as_u64().unwrap()).collect();
                    assert_eq!(x, &w, "{at}");
                }
                _ => {
                    let w: Vec<i64> = values.iter().map(|w| w.as_i64().unwrap()).collect();
                    assert_eq!(c.to_i64_vec().unwrap(), w, "{at}");
                }
            }
            assert_eq!(values.len(), a.len(), "{at}: element count");
        }
        _ => panic!(
            "{at}: Python decoded a {tag}, we decoded {}",
            got.type_name()
        ),
    }
}

#[test]
fn decodes_every_pickle_exactly_as_python_does() {
    let m = manifest();
    let entries = m["pickle"].as_object().unwrap();
    assert!(entries.len() >= 14);
    for (name, want) in entries {
        let path = fixtures().join("pickle").join(format!("{name}.pkl"));
        let got = pickle::read(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_same(name, &got, want);
    }
}

#[test]
fn accessors_navigate_dataset_like_pickles() {
    let audio = pickle::read(fixtures().join("pickle/raw_audio_like_py2_p2.pkl")).unwrap();
    let subjects = audio.str_keys();
    assert_eq!(
        subjects,
        ["FaceTalk_170728_03272_TA", "FaceTalk_170811_03275_TA"]
    );
    let sentence = audio.get(subjects[0]).unwrap().get("sentence02").unwrap();
    assert_eq!(sentence.get("sample_rate").unwrap().as_i64(), Some(22000));
    let samples = sentence.get("audio").unwrap().as_array().unwrap();
    assert_eq!(samples.dtype(), hava_io::DType::Int16);
    assert_eq!(samples.shape().len(), 1);
    assert!(audio.get("missing").is_none());

    let index = pickle::read(fixtures().join("pickle/subj_seq_to_idx_like_py2_p0.pkl")).unwrap();
    let frames = index
        .get("FaceTalk_170728_03272_TA")
        .unwrap()
        .get("sentence01")
        .unwrap();
    assert_eq!(frames.get_int(0).unwrap().as_i64(), Some(0));
    assert!(frames.get_int(1000).is_none());

    let data = pickle::read(fixtures().join("pickle/data_p4.pkl")).unwrap();
    let scalars = data.get("scalars").unwrap().as_list().unwrap();
    assert_eq!(scalars[0].as_f64(), Some(1.5));
    assert_eq!(scalars[0].type_name(), "numpy scalar");
    assert_eq!(scalars[2].as_i64(), Some(7));
    assert_eq!(scalars[4].as_bool(), Some(true));
    assert!(
        data.get("f64_fortran")
            .unwrap()
            .as_array()
            .unwrap()
            .fortran_order()
    );
}

#[test]
fn arrays_from_pickles_name_their_file_in_conversion_errors() {
    let path = fixtures().join("pickle/data_p2.pkl");
    let data = pickle::read(&path).unwrap();
    let floats = data.get("f32_c").unwrap().as_array().unwrap();
    assert_eq!(floats.origin(), Some(path.as_path()));
    let err = floats.to_i64_vec().unwrap_err().to_string();
    assert!(err.contains("data_p2.pkl"), "{err}");
}

#[test]
fn refuses_forbidden_globals_and_malformed_pickles() {
    let m = manifest();
    let bad = m["bad_pickle"].as_object().unwrap();
    assert!(bad.len() >= 12);
    for (name, problem) in bad {
        let path = fixtures().join("bad_pickle").join(format!("{name}.pkl"));
        let err = pickle::read(&path).expect_err(name);
        let text = err.to_string();
        assert!(
            text.contains(&format!("{name}.pkl")),
            "{name}: does not name the file: {text}"
        );
        assert!(
            text.contains(problem.as_str().unwrap()),
            "{name}: does not say {problem}: {text}"
        );
        assert!(!text.contains('\n'), "{name}: one line: {text}");
    }
    let err = pickle::read(fixtures().join("bad_pickle/os_system_p0.pkl")).unwrap_err();
    assert!(
        matches!(&err, Error::ForbiddenGlobal { module, name, .. } if module == "os" && name == "system"),
        "{err:?}"
    );
}

#[test]
fn every_truncation_of_a_valid_pickle_is_an_error_not_a_panic() {
    let bytes = std::fs::read(fixtures().join("pickle/masks_like_py2_p2.pkl")).unwrap();
    for len in 0..bytes.len() {
        assert!(
            pickle::from_bytes(&bytes[..len], Path::new("cut.pkl")).is_err(),
            "len {len}"
        );
    }
}

/// FLAME's real region masks (a Python 2 protocol-0 pickle), if the asset is present.
#[test]
fn reads_real_flame_masks() {
    let Some(path) = hava_testkit::shared_asset_or_skip("flame/FLAME_masks.pkl", "FLAME masks")
    else {
        return;
    };
    let masks = pickle::read(&path).unwrap();
    // Sizes as listed in shared/assets/README.md.
    let expected = [
        ("lips", 254),
        ("eye_region", 751),
        ("left_eye_region", 287),
        ("right_eye_region", 287),
        ("forehead", 133),
        ("nose", 379),
        ("face", 1787),
        ("neck", 253),
        ("scalp", 489),
        ("boundary", 114),
        ("left_ear", 588),
        ("right_ear", 588),
        ("left_eyeball", 546),
        ("right_eyeball", 546),
    ];
    assert_eq!(masks.as_dict().unwrap().len(), expected.len());
    for (name, size) in expected {
        let array = masks
            .get(name)
            .unwrap_or_else(|| panic!("no {name}"))
            .as_array()
            .unwrap();
        assert_eq!(array.dtype(), hava_io::DType::Int64, "{name}");
        assert_eq!(array.shape(), &[size], "{name}");
        let indices = array.to_i64_vec().unwrap();
        assert!(
            indices.iter().all(|&i| (0..5023).contains(&i)),
            "{name}: indices in range"
        );
    }
    let mut lips = masks
        .get("lips")
        .unwrap()
        .as_array()
        .unwrap()
        .to_i64_vec()
        .unwrap();
    lips.sort_unstable();
    lips.dedup();
    assert_eq!(lips.len(), 250, "lips has 250 unique vertices");
}

/// Dict keys are compared by value, so a tuple key is expanded: one built from shared
/// references (TUPLE2 of a DUP of the last tuple, 40 times: 2^40 parts from 90 bytes) is
/// refused at once rather than expanded until memory runs out (a fuzzing finding).
#[test]
fn a_dict_key_of_shared_tuples_is_refused_not_expanded() {
    let mut bytes = b"\x80\x02}(K\x01K\x02\x86".to_vec();
    for _ in 0..40 {
        bytes.extend_from_slice(b"2\x86");
    }
    bytes.extend_from_slice(b"K\x00u.");
    let started = std::time::Instant::now();
    let e = pickle::from_bytes(&bytes, Path::new("keys.pkl"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("keys.pkl") && e.contains("dict keys expand"),
        "{e}"
    );
    assert!(started.elapsed().as_secs() < 5);
    // The same key without sharing (a depth-3 tuple written out) loads.
    let honest = b"\x80\x02}(K\x01K\x02\x86K\x03K\x04\x86\x86K\x00u.";
    let value = pickle::from_bytes(honest, Path::new("keys.pkl")).unwrap();
    assert!(
        matches!(value, PyValue::Dict(ref d) if d.len() == 1),
        "{value:?}"
    );
}
