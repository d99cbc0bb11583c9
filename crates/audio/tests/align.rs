//! Feature-to-mesh-frame alignment against VOCA's own numpy code
//! (scripts/fixtures/voca_align.py).

mod common;

use common::{crate_dir, manifest};
use hava_audio::FrameMatrix;
use hava_audio::align;
use hava_io::npy::NpyArray;

fn load(name: &str) -> (Vec<usize>, Vec<f64>) {
    let array = NpyArray::read(crate_dir().join("tests/fixtures/voca_align").join(name)).unwrap();
    (array.shape().to_vec(), array.to_f64_vec().unwrap())
}

#[test]
fn matches_voca_interpolation_and_windows() {
    let cases = manifest(&crate_dir().join("tests/fixtures/voca_align"));
    let cases = cases.as_array().unwrap();
    assert!(cases.len() >= 5);
    for case in cases {
        let name = case["case"].as_str().unwrap();
        let (shape, values) = load(&format!("features_{name}.npy"));
        let features = FrameMatrix::from_vec(
            shape[0],
            shape[1],
            values.iter().map(|&v| v as f32).collect(),
        )
        .unwrap();
        let input_rate = case["input_rate"].as_f64().unwrap();
        let output_rate = case["output_rate"].as_f64().unwrap();
        let output_len = case["output_len"].as_u64().map(|v| v as usize);
        let window = case["window"].as_u64().unwrap() as usize;

        let interp =
            align::interpolate_features(&features, input_rate, output_rate, output_len).unwrap();
        let (shape, expected) = load(&format!("interp_{name}.npy"));
        assert_eq!(
            vec![interp.frames(), interp.dim()],
            shape,
            "{name}: interpolated shape"
        );
        for (i, (&a, &b)) in interp.as_slice().iter().zip(&expected).enumerate() {
            assert!(
                (f64::from(a) - b).abs() < 1e-6,
                "{name}: value {i}: {a} vs {b}"
            );
        }

        let windows =
            align::mesh_frame_windows(&features, input_rate, output_rate, output_len, window)
                .unwrap();
        let (shape, expected) = load(&format!("windows_{name}.npy"));
        assert_eq!(windows.len(), shape[0], "{name}: window count");
        for (w, win) in windows.iter().enumerate() {
            assert_eq!(win.shape(), (shape[1], shape[2]), "{name}: window shape");
            let offset = w * shape[1] * shape[2];
            for (i, &v) in win.as_slice().iter().enumerate() {
                let e = expected[offset + i];
                assert!(
                    (f64::from(v) - e).abs() < 1e-6,
                    "{name}: window {w} value {i}"
                );
            }
        }
    }
}

#[test]
fn rejects_bad_rates_and_windows() {
    let features = FrameMatrix::zeros(10, 3);
    assert!(align::interpolate_features(&features, 0.0, 60.0, None).is_err());
    assert!(align::interpolate_features(&features, 50.0, f64::NAN, None).is_err());
    assert!(align::centred_windows(&features, 0).is_err());
    assert!(align::interpolate_features(&FrameMatrix::zeros(0, 3), 50.0, 60.0, Some(4)).is_err());
}
