//! The TOML config: the committed default, strictness, and clear messages for nonsense.

use std::path::PathBuf;

use hava_model::{ModelConfig, Variant};

fn paper_toml() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("configs/paper.toml")
}

#[test]
fn committed_default_file_equals_built_in_defaults() {
    let cfg = ModelConfig::load(&paper_toml()).unwrap();
    let mut expected = ModelConfig::default();
    // The file also documents the DeepSpeech frame rate as a backend setting.
    expected
        .features
        .settings
        .insert("fps".into(), toml::Value::Integer(50));
    assert_eq!(cfg, expected);
    assert_eq!(cfg.mlm_dim(), 41, "paper: 20 frequencies -> 41 dims");
    assert_eq!(cfg.alm_conv_out_len(), Some(1));
    assert_eq!(cfg.agm_conv_out_len(), Some(1));
}

#[test]
fn config_survives_toml_round_trip() {
    let cfg = ModelConfig::load(&paper_toml()).unwrap();
    let again = ModelConfig::from_toml_str(&cfg.to_toml_string(), "round trip").unwrap();
    assert_eq!(cfg, again);
}

#[test]
fn variants_parse_and_switch_modules() {
    for (name, variant, alm, agm, edges) in [
        ("lg-gcn", Variant::LgGcn, true, true, true),
        ("l-gcn", Variant::LGcn, true, false, true),
        ("g-gcn", Variant::GGcn, false, true, true),
        ("lg-mlp", Variant::LgMlp, true, true, false),
    ] {
        let cfg = ModelConfig::from_toml_str(&format!("variant = \"{name}\""), "test").unwrap();
        assert_eq!(cfg.variant, variant);
        assert_eq!(
            (variant.has_alm(), variant.has_agm(), variant.has_edges()),
            (alm, agm, edges)
        );
    }
}

#[test]
fn unknown_keys_are_rejected_with_their_name() {
    let err = ModelConfig::from_toml_str("[alm]\nconv_chanels = 64\n", "cfg.toml")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("cfg.toml") && err.contains("conv_chanels"),
        "{err}"
    );
    let err = ModelConfig::from_toml_str("varient = \"lg-gcn\"\n", "cfg.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("varient"), "{err}");
    let err = ModelConfig::from_toml_str("variant = \"lg-gnn\"\n", "cfg.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("lg-gnn") || err.contains("variant"), "{err}");
}

#[test]
fn nonsense_values_are_rejected_naming_the_key() {
    for (text, key) in [
        ("[fsm]\nhidden = 0\n", "fsm.hidden"),
        ("[alm]\nconv_channels = 100000000\n", "alm.conv_channels"),
        ("[features]\nwindow = 8\n", "alm"),
        ("[features]\nwindow_lead = 9\n", "features.window_lead"),
        ("[agm]\nconv_filters = []\n", "agm.conv_filters"),
        ("[fsm]\nleaky_slope = -1.0\n", "fsm.leaky_slope"),
        ("[fsm]\nleaky_slope = nan\n", "fsm.leaky_slope"),
        ("[mlm]\nfrequencies = 1000\n", "mlm.frequencies"),
        ("[train.stage1]\nlr = 0.0\n", "train.stage1.lr"),
        ("[features]\nbackend = \"\"\n", "features.backend"),
        ("[psm]\nlstm_layers = 0\n", "psm.lstm_layers"),
    ] {
        let err = ModelConfig::from_toml_str(text, "bad.toml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(key) && err.contains("bad.toml"),
            "{text:?}: {err}"
        );
    }
}

#[test]
fn short_window_is_fine_when_the_module_needing_it_is_absent() {
    // g-gcn has no ALM, whose 5 valid kernel-4 convolutions need 16 frames.
    let cfg =
        ModelConfig::from_toml_str("variant = \"g-gcn\"\n[features]\nwindow = 8\n", "t").unwrap();
    assert_eq!(cfg.agm_conv_out_len(), Some(1));
}

#[test]
fn missing_file_error_names_it() {
    let err = ModelConfig::load(&PathBuf::from("/nonexistent/model.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("/nonexistent/model.toml"), "{err}");
}
