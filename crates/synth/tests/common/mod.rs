//! Shared test helpers.

use hava_synth::espeak;

/// Whether espeak-ng can be loaded; without it the caller skips (loudly), except under
/// HAVA_REQUIRE_TOOLS (`.ci/run` sets it: in CI a missing tool is a failure, not a skip).
pub fn espeak_ok() -> bool {
    if espeak::is_available() {
        true
    } else {
        hava_testkit::skip(&format!(
            "espeak-ng not available ({}); install the Debian package espeak-ng",
            espeak::sample_rate().unwrap_err()
        ));
        false
    }
}
