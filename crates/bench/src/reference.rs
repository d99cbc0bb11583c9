//! Seeded reference models and inputs for the benchmarks and the engine's parity tests: a
//! hava-model Stage 1 (or PsM) whose weights come from hava-model's seeded initialiser and
//! are then redrawn at a scale where every weight matters (fresh output layers are zero
//! and GraphConv weights tiny, which would make any two implementations agree trivially).

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use hava_model::{ModelConfig, Psm, PsmState, Stage1};

use crate::error::Result;
use crate::mesh::Template;

/// xorshift values in [-1, 1), deterministic in `seed` (hava-rng's).
pub use hava_rng::xorshift_symmetric as pseudo_random;

/// Saves at `path` a checkpoint of `cfg` for `template` (stage 1, and PsM with `with_psm`)
/// whose weights come from the seeded initialiser and are then redrawn
/// ([`redraw_weights`]), so PsM's zero-initialised output layer moves the head: the seeded
/// models tests animate with.
pub fn save_seeded_checkpoint(
    path: &std::path::Path,
    template: &hava_mesh::Mesh,
    cfg: &ModelConfig,
    seed: u64,
    with_psm: bool,
    provenance: serde_json::Value,
) -> Result<()> {
    let csr = template.neighbours()?;
    let varmap = VarMap::new();
    let vb = hava_model::init::seeded_var_builder(&varmap, seed, &Device::Cpu);
    Stage1::new(cfg, &csr.offsets, &csr.indices, vb.clone())?;
    if with_psm {
        Psm::new(cfg, vb.pp("psm"))?;
    }
    redraw_weights(&varmap, seed)?;
    let meta = hava_model::checkpoint::CheckpointMeta {
        config: cfg.clone(),
        vertex_count: template.num_vertices(),
        topology_hash: template.topology_hash(),
        provenance,
    };
    hava_model::checkpoint::save(
        path,
        &meta,
        &hava_model::checkpoint::varmap_tensors(&varmap),
    )?;
    Ok(())
}

/// Redraws every variable uniformly with a fan-in scale (`sqrt(3 / fan_in)`, so unit
/// gain), biases at 0.1, and GraphConv layers scaled so 8 residual layers stay O(1).
pub fn redraw_weights(varmap: &VarMap, seed: u64) -> Result<()> {
    let data = varmap.data().lock().unwrap_or_else(|p| p.into_inner());
    let mut names: Vec<_> = data.keys().cloned().collect();
    names.sort();
    for (i, name) in names.iter().enumerate() {
        let var = &data[name];
        let dims = var.dims();
        let fan_in: usize = dims.iter().skip(1).product::<usize>().max(1);
        let mut scale = if dims.len() == 1 {
            0.1
        } else {
            (3.0 / fan_in as f32).sqrt()
        };
        if name.starts_with("fsm.gcn") && dims.len() == 2 {
            // Residual layers: keep each layer's update smaller than its input; the
            // neighbour term sums about six vertices.
            scale *= if name.contains(".w1.") { 0.08 } else { 0.5 };
        }
        let values: Vec<f32> = pseudo_random(var.elem_count(), seed.wrapping_add(i as u64 * 7919))
            .into_iter()
            .map(|v| v * scale)
            .collect();
        var.set(&Tensor::from_vec(values, dims, var.device())?)?;
    }
    Ok(())
}

/// The reference model with seeded, redrawn weights, and the VarMap holding them.
pub fn reference_stage1(
    cfg: &ModelConfig,
    template: &Template,
    seed: u64,
) -> Result<(Stage1, VarMap)> {
    let varmap = VarMap::new();
    let vb = hava_model::init::seeded_var_builder(&varmap, seed, &Device::Cpu);
    let model = Stage1::new(cfg, &template.offsets, &template.indices, vb)?;
    redraw_weights(&varmap, seed)?;
    Ok((model, varmap))
}

/// Speech-feature windows `(frames, window, dim)` in [-1, 1).
pub fn random_features(cfg: &ModelConfig, frames: usize, seed: u64) -> Vec<f32> {
    pseudo_random(frames * cfg.features.window * cfg.features.dim, seed)
}

/// The reference's vertices for `features`, flattened `(frames, N, 3)`.
pub fn reference_forward(
    model: &Stage1,
    cfg: &ModelConfig,
    template: &Template,
    features: &[f32],
) -> Result<Vec<f32>> {
    let (w, d) = (cfg.features.window, cfg.features.dim);
    let frames = features.len() / (w * d);
    let x = Tensor::from_slice(features, (frames, w, d), &Device::Cpu)?;
    let t = Tensor::from_slice(
        &template.vertices,
        (template.vertex_count(), 3),
        &Device::Cpu,
    )?;
    Ok(model.forward(&x, &t)?.flatten_all()?.to_vec1::<f32>()?)
}

/// Largest absolute difference of two equally long slices.
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "compared outputs differ in length");
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// The reference pose module with seeded, redrawn weights (its fresh output layer is zero,
/// which would make any implementation agree), and the VarMap holding them.
pub fn reference_psm(cfg: &ModelConfig, seed: u64) -> Result<(Psm, VarMap)> {
    let varmap = VarMap::new();
    let vb = hava_model::init::seeded_var_builder(&varmap, seed, &Device::Cpu);
    let model = Psm::new(cfg, vb.pp("psm"))?;
    redraw_weights(&varmap, seed)?;
    Ok((model, varmap))
}

/// [`reference_psm`]'s weights plus input statistics `psm.input_norm.{mean,std}`; returns
/// the normalising model, the same weights without normalisation, and the VarMap.
pub fn reference_psm_normalized(
    cfg: &ModelConfig,
    seed: u64,
    mean: &[f32],
    std: &[f32],
) -> Result<(Psm, Psm, VarMap)> {
    let (plain, varmap) = reference_psm(cfg, seed)?;
    {
        let mut data = varmap.data().lock().unwrap_or_else(|p| p.into_inner());
        for (name, v) in [
            (hava_model::psm::INPUT_MEAN, mean),
            (hava_model::psm::INPUT_STD, std),
        ] {
            let t = Tensor::from_slice(v, v.len(), &Device::Cpu)?;
            data.insert(format!("psm.{name}"), candle_core::Var::from_tensor(&t)?);
        }
    }
    let vb = hava_model::init::seeded_var_builder(&varmap, seed, &Device::Cpu);
    let normalized = Psm::new(cfg, vb.pp("psm"))?;
    Ok((normalized, plain, varmap))
}

/// Log-mel-like frames `(frames, mels)`: values in [-4, 0), seeded.
pub fn random_mels(mels: usize, frames: usize, seed: u64) -> Vec<f32> {
    pseudo_random(frames * mels, seed)
        .into_iter()
        .map(|v| 2.0 * v - 2.0)
        .collect()
}

/// The reference's next chunk for one clip: `mels (T, M)` -> `(T, 3)` flattened.
pub fn reference_psm_chunk(
    psm: &Psm,
    state: &mut PsmState,
    mels: &[f32],
    m: usize,
) -> Result<Vec<f32>> {
    let x = Tensor::from_slice(mels, (1, mels.len() / m, m), &Device::Cpu)?;
    Ok(psm
        .forward_chunk(&x, state)?
        .flatten_all()?
        .to_vec1::<f32>()?)
}
