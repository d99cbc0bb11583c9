//! The tiny model config the pipeline tests train and run (feature `model`).

use hava_model::ModelConfig;

/// Tiny widths, log-mel features (16 bands) for stage 1, 16 mels for PsM: fast enough to
/// train and run in a test.
const TINY: &str = r#"
[features]
backend = "log-mel"
dim = 16
window = 16
[features.settings]
n_mels = 16
[alm]
conv_channels = 8
hidden = 16
linear_layers = 2
c_local = 4
[agm]
conv_filters = [8, 8]
hidden = 16
out = 8
[mlm]
frequencies = 4
[fsm]
layers = 2
hidden = 8
[psm]
mels = 16
conv_layers = 2
conv_channels = 8
lstm_layers = 2
lstm_hidden = 8
"#;

/// The tiny config with `overrides` (TOML) laid over it: tables merge key by key, any
/// other value replaces the tiny one. `tiny_config("")` is the tiny config itself.
pub fn tiny_config(overrides: &str) -> ModelConfig {
    let mut config: toml::Table = TINY.parse().expect("the tiny config parses");
    let overrides: toml::Table = overrides
        .parse()
        .unwrap_or_else(|e| panic!("tiny config overrides: {e}"));
    merge(&mut config, overrides);
    ModelConfig::from_toml_str(&config.to_string(), "tiny test config")
        .unwrap_or_else(|e| panic!("tiny test config: {e}"))
}

fn merge(base: &mut toml::Table, overrides: toml::Table) {
    for (key, value) in overrides {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(inner)), toml::Value::Table(value)) => merge(inner, value),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}
