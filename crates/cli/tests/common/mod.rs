//! What the CLI tests that run `hava animate` on real speech share.

/// Whether `hava setup` installed the Whisper base weights (the default model's features);
/// a loud skip when not (a failure under HAVA_REQUIRE_TOOLS).
pub fn whisper_installed() -> bool {
    let cache = hava::features::setup::resolve_cache_dir(None).unwrap();
    let whisper =
        hava::features::setup::installed(&hava::features::setup::whisper_base_dir(&cache));
    hava_testkit::require(
        whisper.is_some(),
        "Whisper base weights not installed: run `hava setup`",
    )
}
