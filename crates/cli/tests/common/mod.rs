//! What the CLI tests that run `hava animate` on real speech share.

/// Whether `hava setup` installed the Whisper base weights (the default model's features);
/// a loud skip when not (a failure under HAVA_REQUIRE_TOOLS).
pub fn whisper_installed() -> bool {
    hava_testkit::require(
        hava::features::setup::whisper_base_installed(),
        "Whisper base weights not installed: run `hava setup`",
    )
}
