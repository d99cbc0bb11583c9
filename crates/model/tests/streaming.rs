//! PsM streaming: chunked inference with carried state equals one pass over the clip.

mod common;

use candle_nn::{VarBuilder, VarMap};
use common::{assert_close, pseudo_random, randomise, tiny_config};
use hava_model::{DType, Device, Psm, Tensor, Variant};

fn psm_and_clip(frames: usize) -> (Psm, Tensor) {
    let cfg = tiny_config(Variant::LgGcn);
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let psm = Psm::new(&cfg, vb.pp("psm")).unwrap();
    randomise(&varmap, 3, 0.5);
    let mels = Tensor::from_vec(
        pseudo_random(2 * frames * cfg.psm.mels, 42),
        (2, frames, cfg.psm.mels),
        &Device::Cpu,
    )
    .unwrap();
    (psm, mels)
}

#[test]
fn chunked_inference_equals_one_pass() {
    let frames = 37;
    let (psm, mels) = psm_and_clip(frames);
    let whole = psm.forward(&mels).unwrap();
    // Chunks shorter than the conv context (1), uneven, and one empty.
    for sizes in [vec![1; frames], vec![5, 0, 1, 13, 2, 16], vec![36, 1]] {
        let mut state = psm.zero_state(2).unwrap();
        let mut outs = Vec::new();
        let mut start = 0;
        for &len in &sizes {
            outs.push(
                psm.forward_chunk(&mels.narrow(1, start, len).unwrap(), &mut state)
                    .unwrap(),
            );
            start += len;
        }
        assert_eq!(start, frames);
        let joined = Tensor::cat(&outs, 1).unwrap();
        assert_close(&format!("chunks {sizes:?}"), &joined, &whole, 1e-5);
    }
}

#[test]
fn state_carries_history_so_restarting_differs() {
    // Guards the test above: without carried state the second chunk would come out different.
    let (psm, mels) = psm_and_clip(20);
    let whole = psm.forward(&mels).unwrap();
    let restarted = psm.forward(&mels.narrow(1, 10, 10).unwrap()).unwrap();
    let tail = whole.narrow(1, 10, 10).unwrap();
    let diff = (restarted - tail)
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert!(
        diff > 1e-4,
        "fresh state gave the same output ({diff:e}); state is not used"
    );
}

#[test]
fn batch_mismatch_and_wrong_mel_count_are_errors() {
    let (psm, mels) = psm_and_clip(4);
    let mut state = psm.zero_state(3).unwrap();
    let err = psm
        .forward_chunk(&mels, &mut state)
        .unwrap_err()
        .to_string();
    assert!(err.contains("3"), "{err}");
    let wrong = Tensor::zeros((2, 4, 3), DType::F32, &Device::Cpu).unwrap();
    let err = psm.forward(&wrong).unwrap_err().to_string();
    assert!(err.contains("log-mel"), "{err}");
}
