//! The PyTorch twins' plumbing, shared by both benchmarks: whether the twin can run, its
//! input files (weights under hava-model's names, features, template, graph, widths), and
//! the one JSON object it prints.

use std::path::Path;
use std::process::Command;

use candle_core::{Device, Tensor};
use hava_model::ModelConfig;

use crate::error::{BenchError, Result};
use crate::mesh::Template;

/// `Ok` when `python` imports torch and the twin `script` exists; otherwise why not.
pub(crate) fn torch_available(python: &str, script: &Path) -> std::result::Result<(), String> {
    match Command::new(python).args(["-c", "import torch"]).output() {
        Ok(o) if o.status.success() => {}
        Ok(_) => return Err(format!("skipped: `{python} -c \"import torch\"` fails")),
        Err(e) => return Err(format!("skipped: cannot run {python}: {e}")),
    }
    if !script.exists() {
        return Err(format!("skipped: {} not found", script.display()));
    }
    Ok(())
}

/// Runs a twin script on `dir` and parses the one JSON object it prints.
pub(crate) fn run_twin_script(
    python: &str,
    script: &Path,
    dir: &Path,
) -> std::result::Result<serde_json::Value, String> {
    let out = Command::new(python)
        .arg(script)
        .arg(dir)
        .output()
        .map_err(|e| format!("cannot run {}: {e}", script.display()))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().last().unwrap_or("").to_string();
        return Err(format!("{} failed: {last}", script.display()));
    }
    serde_json::from_slice(&out.stdout)
        .map_err(|e| format!("{} printed no JSON: {e}", script.display()))
}

/// The twins' inputs: weights (hava-model names), features, template, graph and the fast
/// path's output, and the widths as JSON.
pub(crate) fn write_twin_inputs(
    dir: &Path,
    cfg: &ModelConfig,
    template: &Template,
    weights: &std::collections::BTreeMap<String, Tensor>,
    features: &[f32],
    fast_out: &[f32],
) -> Result<()> {
    let dev = Device::Cpu;
    let wpath = dir.join("weights.safetensors");
    let weights: std::collections::HashMap<_, _> = weights.clone().into_iter().collect();
    candle_core::safetensors::save(&weights, &wpath)?;
    let (w, d) = (cfg.features.window, cfg.features.dim);
    let frames = features.len() / (w * d);
    let n = template.vertex_count();
    let as_i64 = |v: &[u32]| v.iter().map(|&x| x as i64).collect::<Vec<i64>>();
    let io: std::collections::HashMap<String, Tensor> = [
        (
            "features",
            Tensor::from_slice(features, (frames, w, d), &dev)?,
        ),
        (
            "template",
            Tensor::from_slice(&template.vertices, (n, 3), &dev)?,
        ),
        (
            "offsets",
            Tensor::new(as_i64(&template.offsets).as_slice(), &dev)?,
        ),
        (
            "indices",
            Tensor::new(as_i64(&template.indices).as_slice(), &dev)?,
        ),
        (
            "reference",
            Tensor::from_slice(fast_out, (frames, n, 3), &dev)?,
        ),
    ]
    .into_iter()
    .map(|(k, t)| (k.to_string(), t))
    .collect();
    candle_core::safetensors::save(&io, dir.join("io.safetensors"))?;
    std::fs::write(dir.join("config.json"), twin_config_json(cfg)).map_err(|err| BenchError::Io {
        path: dir.join("config.json"),
        what: "cannot write the twin's config",
        err,
    })
}

/// The widths the twin needs, as JSON.
fn twin_config_json(cfg: &ModelConfig) -> String {
    serde_json::json!({
        "variant": cfg.variant.name(),
        "alm_conv_layers": cfg.alm.conv_layers,
        "alm_linear_layers": cfg.alm.linear_layers,
        "alm_c_local": cfg.alm.c_local,
        "agm_convs": cfg.agm.conv_filters.len(),
        "agm_stride": cfg.agm.stride,
        "agm_padding": cfg.agm_padding(),
        "mlm_frequencies": cfg.mlm.frequencies,
        "fsm_layers": cfg.fsm.layers,
        "leaky_slope": cfg.fsm.leaky_slope,
        "output_scale": cfg.fsm.output_scale,
    })
    .to_string()
}
