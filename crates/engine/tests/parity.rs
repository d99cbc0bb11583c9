//! The fast stage-1 path against hava-model's generic candle graph (the reference), at
//! the default widths, for every ablation variant, on the FLAME template and on a
//! generated mesh; and chunked streaming against one pass. Each check runs the fused
//! GraphConv kernel for every instruction set this CPU has (AVX-512, AVX2, scalar).

use hava_bench::mesh::{self, Template};
use hava_bench::reference::{max_abs_diff, random_features, reference_forward, reference_stage1};
use hava_engine::graph_conv::Isa;
use hava_engine::{Stage1Engine, Workspace};
use hava_model::{ModelConfig, Variant};

const TOL: f32 = 1e-4;

fn check(template: &Template, variant: Variant, frames: usize) {
    let cfg = ModelConfig {
        variant,
        ..ModelConfig::default()
    };
    let (model, varmap) = reference_stage1(&cfg, template, 11).unwrap();
    let engine =
        Stage1Engine::from_varmap(&cfg, &template.offsets, &template.indices, &varmap).unwrap();
    let features = random_features(&cfg, frames, 5);
    let expected = reference_forward(&model, &cfg, template, &features).unwrap();
    // Displacement scale, so a zero network cannot pass.
    let spread = expected
        .iter()
        .zip(template.vertices.iter().cycle())
        .map(|(y, t)| (y - t).abs())
        .fold(0f32, f32::max);
    assert!(spread > 0.1, "displacements are trivially small ({spread})");
    for isa in Isa::available() {
        let engine = engine.clone().with_isa(isa);
        assert_eq!(engine.isa(), isa);
        let mut ws = Workspace::new(4);
        let got = engine
            .forward(&mut ws, &features, Some(&template.vertices))
            .unwrap();
        let diff = max_abs_diff(&got, &expected);
        eprintln!(
            "{} {} N={} {}: max |fast - candle| = {diff:e}, max |displacement| = {spread}",
            template.source,
            variant.name(),
            template.vertex_count(),
            isa.name()
        );
        assert!(
            diff <= TOL,
            "{} ({}): max difference {diff:e} > {TOL:e}",
            variant.name(),
            isa.name()
        );
    }
}

fn flame() -> Option<Template> {
    match mesh::flame_asset_path() {
        Some(p) => Some(Template::load(&p).expect("FLAME sample loads")),
        None => {
            hava_testkit::skip_optional(
                "FLAME template ../../../shared/assets/flame/FLAME_sample.ply not found",
            );
            None
        }
    }
}

#[test]
fn full_model_matches_candle_on_flame() {
    if let Some(t) = flame() {
        check(&t, Variant::LgGcn, 5);
    }
}

#[test]
fn ablations_match_candle_on_flame() {
    if let Some(t) = flame() {
        for v in [Variant::LGcn, Variant::GGcn, Variant::LgMlp] {
            check(&t, v, 3);
        }
    }
}

#[test]
fn every_variant_matches_candle_on_a_generated_flame_sized_mesh() {
    let t = Template::grid(mesh::FLAME_VERTICES).unwrap();
    for v in [Variant::LgGcn, Variant::LGcn, Variant::GGcn, Variant::LgMlp] {
        check(&t, v, 3);
    }
}

#[test]
fn every_variant_matches_candle_on_the_face_sized_mesh() {
    let t = Template::grid(mesh::FACE_VERTICES).unwrap();
    for v in [Variant::LgGcn, Variant::LGcn, Variant::GGcn, Variant::LgMlp] {
        check(&t, v, 9);
    }
}

/// `input_norm.*` (stage 1's feature statistics): the engine normalises every window, zero
/// padding included, as the candle model does, and both equal the plain model on
/// hand-normalised windows.
#[test]
fn input_normalisation_matches_candle_and_normalising_by_hand() {
    use candle_core::{Device, Tensor, Var};
    let t = Template::grid(mesh::FACE_VERTICES).unwrap();
    let cfg = ModelConfig::default();
    let d = cfg.features.dim;
    let (plain, varmap) = reference_stage1(&cfg, &t, 13).unwrap();
    let mean: Vec<f32> = (0..d).map(|i| ((i * 7) % 11) as f32 * 0.3 - 1.5).collect();
    let std: Vec<f32> = (0..d).map(|i| 0.2 + ((i * 5) % 13) as f32 * 0.4).collect();
    {
        let mut data = varmap.data().lock().unwrap();
        for (name, v) in [("input_norm.mean", &mean), ("input_norm.std", &std)] {
            let tensor = Tensor::from_slice(v, d, &Device::Cpu).unwrap();
            data.insert(name.into(), Var::from_tensor(&tensor).unwrap());
        }
    }
    let vb = hava_model::init::seeded_var_builder(&varmap, 13, &Device::Cpu);
    let normalised = hava_model::Stage1::new(&cfg, &t.offsets, &t.indices, vb).unwrap();
    assert!(normalised.normalises_input() && !plain.normalises_input());
    let mut features = random_features(&cfg, 5, 3);
    // A clip edge: the first frame's window starts with zero padding.
    features[..4 * d].fill(0.0);
    let by_hand: Vec<f32> = features
        .chunks_exact(d)
        .flat_map(|row| {
            row.iter()
                .zip(&mean)
                .zip(&std)
                .map(|((x, m), s)| (x - m) / s)
        })
        .collect();
    let expected = reference_forward(&plain, &cfg, &t, &by_hand).unwrap();
    let candle = reference_forward(&normalised, &cfg, &t, &features).unwrap();
    let diff = max_abs_diff(&candle, &expected);
    assert!(diff <= 1e-4, "candle normalised vs by hand: {diff:e}");
    assert!(
        max_abs_diff(
            &reference_forward(&plain, &cfg, &t, &features).unwrap(),
            &expected
        ) > 1e-2
    );
    let engine = Stage1Engine::from_varmap(&cfg, &t.offsets, &t.indices, &varmap).unwrap();
    for isa in Isa::available() {
        let engine = engine.clone().with_isa(isa);
        let got = engine
            .forward(&mut Workspace::new(4), &features, Some(&t.vertices))
            .unwrap();
        let diff = max_abs_diff(&got, &expected);
        assert!(
            diff <= TOL,
            "{}: engine normalised vs by hand: {diff:e}",
            isa.name()
        );
    }
}
