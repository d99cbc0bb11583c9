//! Seeded weight initialisation. candle 0.11 cannot seed its CPU random generator
//! (`Device::set_seed` fails on the CPU), so fresh models would differ run to run. This
//! VarBuilder backend creates every variable of a [`VarMap`] from its own generator, seeded
//! by the run's seed and the variable's name: the same seed gives the same weights,
//! whatever order modules are built in. It follows candle-nn's `Init` distributions.

use candle_core::{DType, Device, Result, Shape, Tensor, Var};
use candle_nn::init::NormalOrUniform;
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder, VarMap};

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

/// splitmix64: small, fast, and good enough for weight initialisation.
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Standard normal (Box-Muller).
    fn normal(&mut self) -> f64 {
        let u = 1.0 - self.unit();
        let v = self.unit();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

fn name_hash(name: &str) -> u64 {
    // FNV-1a: stable across runs and platforms, unlike std's RandomState.
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

fn seeded_values(shape: &Shape, init: Init, rng: &mut SplitMix) -> Vec<f64> {
    let n = shape.elem_count();
    let uniform = |lo: f64, up: f64, rng: &mut SplitMix| {
        (0..n).map(|_| lo + (up - lo) * rng.unit()).collect()
    };
    let normal = |mean: f64, std: f64, rng: &mut SplitMix| {
        (0..n).map(|_| mean + std * rng.normal()).collect()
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
                let mut rng = SplitMix(self.seed ^ name_hash(name));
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
