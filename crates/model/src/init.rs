//! Seeded weight initialisation. candle 0.11 cannot seed its CPU random generator
//! (`Device::set_seed` fails on the CPU), so fresh models would differ run to run. This
//! VarBuilder backend creates every variable of a [`VarMap`] from its own generator, seeded
//! by the run's seed and the variable's name: the same seed gives the same weights,
//! whatever order modules are built in. It follows candle-nn's `Init` distributions.

use candle_core::{DType, Device, Result, Shape, Tensor, Var};
use candle_nn::init::NormalOrUniform;
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder, VarMap};
use hava_rng::{SplitMix64, fnv1a};

/// A VarBuilder that fills `varmap` with seeded fresh weights (existing ones are kept).
pub fn seeded_var_builder(varmap: &VarMap, seed: u64, device: &Device) -> VarBuilder<'static> {
    let backend = SeededBackend {
        varmap: varmap.clone(),
        seed,
    };
    VarBuilder::from_backend(Box::new(backend), DType::F32, device.clone())
}

struct SeededBackend {
    varmap: VarMap,
    seed: u64,
}

/// Standard normal by Box-Muller on `rng`'s uniforms. Not `SplitMix64::normal`: that one
/// guards `ln(0)` with `max(MIN_POSITIVE)` where this takes `1 - u`, and fresh weights must
/// stay bit-identical so checkpoints and tests remain reproducible from their seeds.
fn box_muller(rng: &mut SplitMix64) -> f64 {
    let u = 1.0 - rng.uniform();
    let v = rng.uniform();
    (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
}

fn seeded_values(shape: &Shape, init: Init, rng: &mut SplitMix64) -> Vec<f64> {
    let n = shape.elem_count();
    let uniform =
        |lo: f64, up: f64, rng: &mut SplitMix64| (0..n).map(|_| rng.range(lo, up)).collect();
    let normal = |mean: f64, std: f64, rng: &mut SplitMix64| {
        (0..n).map(|_| mean + std * box_muller(rng)).collect()
    };
    match init {
        Init::Const(v) => vec![v; n],
        Init::Uniform { lo, up } => uniform(lo, up, rng),
        Init::Randn { mean, stdev } => normal(mean, stdev, rng),
        Init::Kaiming {
            dist,
            fan,
            non_linearity,
        } => {
            let std = non_linearity.gain() / (fan.for_shape(shape) as f64).sqrt();
            match dist {
                NormalOrUniform::Uniform => uniform(-(3f64.sqrt()) * std, 3f64.sqrt() * std, rng),
                NormalOrUniform::Normal => normal(0.0, std, rng),
            }
        }
    }
}

impl SimpleBackend for SeededBackend {
    fn get(&self, s: Shape, name: &str, h: Init, dtype: DType, dev: &Device) -> Result<Tensor> {
        {
            let mut data = self.varmap.data().lock().unwrap_or_else(|p| p.into_inner());
            if !data.contains_key(name) {
                let mut rng = SplitMix64::new(self.seed ^ fnv1a(name));
                let values = seeded_values(&s, h, &mut rng);
                let t = Tensor::from_vec(values, s.clone(), dev)?.to_dtype(dtype)?;
                data.insert(name.to_string(), Var::from_tensor(&t)?);
            }
        }
        self.varmap.get(s, name, h, dtype, dev)
    }

    fn get_unchecked(&self, name: &str, _dtype: DType, _dev: &Device) -> Result<Tensor> {
        let data = self.varmap.data().lock().unwrap_or_else(|p| p.into_inner());
        match data.get(name) {
            Some(v) => Ok(v.as_tensor().clone()),
            None => candle_core::bail!("no variable named {name}"),
        }
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.varmap
            .data()
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .contains_key(name)
    }
}
