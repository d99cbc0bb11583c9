//! Parameter counts and per-frame FLOPs of every module, from a config and a mesh size
//! alone (no weights needed); `hava model summary CFG` prints its Display table.
//!
//! FLOPs count 2 per multiply-add of every matrix product and convolution (bias adds are
//! counted as 1 each), plus 1 per addition of the neighbour sums and residuals.
//! Activations, concatenations and the constant MLM are not counted. PsM's figure is per
//! input frame, which equals per mesh frame when the caller aligns mel frames to the mesh.

use std::fmt;

use crate::config::ModelConfig;

/// One module's size and cost.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModuleSummary {
    pub name: &'static str,
    /// False where the variant leaves the module out.
    pub present: bool,
    pub params: u64,
    pub flops_per_frame: u64,
}

/// Size and cost of both stages for one config and mesh.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelSummary {
    pub variant: &'static str,
    pub vertex_count: usize,
    pub directed_edges: usize,
    /// ALM, AGM, MLM, FsM (stage 1), then PsM (stage 2).
    pub modules: Vec<ModuleSummary>,
}

fn linear(params: &mut u64, flops: &mut u64, rows: u64, inp: u64, out: u64) {
    *params += inp * out + out;
    *flops += rows * (2 * inp * out + out);
}

fn conv(params: &mut u64, flops: &mut u64, len_out: u64, inp: u64, out: u64, kernel: u64) {
    *params += inp * out * kernel + out;
    *flops += len_out * (2 * inp * out * kernel + out);
}

/// Parameters and FLOPs per frame of the ALM on `n` vertices.
fn alm_cost(cfg: &ModelConfig, n: u64) -> (u64, u64) {
    let (mut p, mut f) = (0, 0);
    let a = &cfg.alm;
    let (mut len, mut ch) = (cfg.features.window as u64, cfg.features.dim as u64);
    for _ in 0..a.conv_layers {
        len = crate::config::conv_out_len(len as usize, a.kernel, a.stride, 0).unwrap_or(0) as u64;
        conv(
            &mut p,
            &mut f,
            len,
            ch,
            a.conv_channels as u64,
            a.kernel as u64,
        );
        ch = a.conv_channels as u64;
    }
    let mut width = ch * len;
    for k in 0..a.linear_layers {
        let out = if k + 1 == a.linear_layers {
            n * a.c_local as u64
        } else {
            a.hidden as u64
        };
        linear(&mut p, &mut f, 1, width, out);
        width = out;
    }
    (p, f)
}

/// Parameters and FLOPs per frame of the AGM.
fn agm_cost(cfg: &ModelConfig) -> (u64, u64) {
    let (mut p, mut f) = (0, 0);
    let g = &cfg.agm;
    let (mut len, mut ch) = (cfg.features.window as u64, cfg.features.dim as u64);
    for &filters in &g.conv_filters {
        len = crate::config::conv_out_len(len as usize, g.kernel, g.stride, cfg.agm_padding())
            .unwrap_or(0) as u64;
        conv(&mut p, &mut f, len, ch, filters as u64, g.kernel as u64);
        ch = filters as u64;
    }
    linear(&mut p, &mut f, 1, ch * len, g.hidden as u64);
    linear(&mut p, &mut f, 1, g.hidden as u64, g.out as u64);
    (p, f)
}

/// Parameters and FLOPs per frame of the FsM on `n` vertices and `directed_edges`.
fn fsm_cost(cfg: &ModelConfig, n: u64, directed_edges: u64) -> (u64, u64) {
    let (mut p, mut f) = (0, 0);
    let s = &cfg.fsm;
    let hidden = s.hidden as u64;
    let mut width = cfg.fsm_in_dim() as u64;
    for k in 0..s.layers {
        linear(&mut p, &mut f, n, width, hidden);
        if cfg.variant.has_edges() {
            linear(&mut p, &mut f, n, width, hidden);
            f += directed_edges * hidden + n * hidden;
        }
        if k > 0 {
            f += n * hidden;
        }
        width = hidden;
    }
    linear(&mut p, &mut f, n, hidden, 3);
    (p, f)
}

/// Parameters and FLOPs per frame of the PsM.
fn psm_cost(cfg: &ModelConfig) -> (u64, u64) {
    let (mut p, mut f) = (0, 0);
    let ps = &cfg.psm;
    let mut width = ps.mels as u64;
    for _ in 0..ps.conv_layers {
        conv(
            &mut p,
            &mut f,
            1,
            width,
            ps.conv_channels as u64,
            ps.kernel as u64,
        );
        width = ps.conv_channels as u64;
    }
    let h = ps.lstm_hidden as u64;
    for _ in 0..ps.lstm_layers {
        // Both biases are parameters; they are added once as their sum.
        p += 4 * h * (width + h) + 8 * h;
        f += 2 * 4 * h * (width + h) + 2 * 4 * h;
        width = h;
    }
    linear(&mut p, &mut f, 1, width, 3);
    (p, f)
}

impl ModelSummary {
    /// `directed_edges` is the CSR index count (twice the undirected edges).
    pub fn new(cfg: &ModelConfig, vertex_count: usize, directed_edges: usize) -> Self {
        let n = vertex_count as u64;
        let module = |name, present, (params, flops_per_frame): (u64, u64)| ModuleSummary {
            name,
            present,
            params,
            flops_per_frame,
        };
        let modules = vec![
            module("alm", cfg.variant.has_alm(), alm_cost(cfg, n)),
            module("agm", cfg.variant.has_agm(), agm_cost(cfg)),
            module("mlm", true, (0, 0)),
            module("fsm", true, fsm_cost(cfg, n, directed_edges as u64)),
            module("psm", true, psm_cost(cfg)),
        ];
        Self {
            variant: cfg.variant.name(),
            vertex_count,
            directed_edges,
            modules,
        }
    }

    fn total(&self, stage2: bool, field: impl Fn(&ModuleSummary) -> u64) -> u64 {
        self.modules
            .iter()
            .filter(|m| m.present && ((m.name == "psm") == stage2))
            .map(field)
            .sum()
    }

    /// Parameters of the modules stage 1 uses.
    pub fn stage1_params(&self) -> u64 {
        self.total(false, |m| m.params)
    }
    /// FLOPs of stage 1 for one mesh frame.
    pub fn stage1_flops_per_frame(&self) -> u64 {
        self.total(false, |m| m.flops_per_frame)
    }
    /// Parameters of PsM.
    pub fn stage2_params(&self) -> u64 {
        self.total(true, |m| m.params)
    }
    /// FLOPs of PsM for one frame.
    pub fn stage2_flops_per_frame(&self) -> u64 {
        self.total(true, |m| m.flops_per_frame)
    }
}

fn human(v: u64) -> String {
    match v {
        v if v >= 1_000_000_000 => format!("{:.2} G", v as f64 / 1e9),
        v if v >= 1_000_000 => format!("{:.2} M", v as f64 / 1e6),
        v if v >= 1_000 => format!("{:.1} k", v as f64 / 1e3),
        v => v.to_string(),
    }
}

impl fmt::Display for ModelSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "variant {}, {} vertices, {} directed edges",
            self.variant, self.vertex_count, self.directed_edges
        )?;
        writeln!(
            f,
            "{:<8} {:>14} {:>18}",
            "module", "parameters", "FLOPs / frame"
        )?;
        for m in &self.modules {
            if m.present {
                writeln!(
                    f,
                    "{:<8} {:>14} {:>18}",
                    m.name,
                    human(m.params),
                    human(m.flops_per_frame)
                )?;
            } else {
                writeln!(f, "{:<8} {:>14} {:>18}", m.name, "(absent)", "-")?;
            }
        }
        writeln!(
            f,
            "{:<8} {:>14} {:>18}",
            "stage 1",
            human(self.stage1_params()),
            human(self.stage1_flops_per_frame())
        )?;
        write!(
            f,
            "{:<8} {:>14} {:>18}",
            "stage 2",
            human(self.stage2_params()),
            human(self.stage2_flops_per_frame())
        )
    }
}
