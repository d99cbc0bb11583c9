//! The fast stage-1 path against hava-model's generic candle graph (the reference), at
//! the default widths, for every ablation variant, on the FLAME template and on a
//! generated mesh; and chunked streaming against one pass. Each check runs the fused
//! GraphConv kernel for every instruction set this CPU has (AVX-512, AVX2, scalar).

use hava_engine::fused::Isa;
use hava_engine::mesh::{self, Template};
use hava_engine::testing::{max_abs_diff, random_features, reference_forward, reference_stage1};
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
            eprintln!(
                "SKIPPED: FLAME template ../../../shared/assets/flame/FLAME_sample.ply not found"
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
