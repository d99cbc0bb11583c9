//! hava's test support, used only as a dev-dependency: where the repository and the
//! read-only `../shared/assets` are, skipping a test loudly when a tool or asset is missing
//! (a failure instead under `HAVA_REQUIRE_TOOLS`, which `.ci/run` sets, so CI cannot pass
//! by skipping), the Khronos glTF validator every GLB test runs, array comparison
//! ([`max_abs_diff`]), 16-bit PCM wav files ([`write_wav`]) and, with the `model` feature,
//! the tiny model config of the pipeline tests ([`tiny_config`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

mod compare;
#[cfg(feature = "model")]
mod model;
mod wav;

pub use compare::{Float, max_abs_diff, max_abs_diff_f64};
#[cfg(feature = "model")]
pub use model::tiny_config;
pub use wav::{synthetic_speech, write_wav, write_wav_i16};

/// The workspace root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `../shared/assets` beside the repository (research and test-only data, never
/// committed), or `None` when it is absent.
pub fn shared_assets() -> Option<PathBuf> {
    let dir = repo().join("../shared/assets");
    dir.is_dir().then_some(dir)
}

/// The path of `relative` (e.g. `flame/FLAME_sample.ply`) under `../shared/assets`, whether
/// or not it is there.
pub fn shared_asset(relative: &str) -> PathBuf {
    repo().join("../shared/assets").join(relative)
}

/// `../shared/assets/<relative>` when it exists; otherwise says `SKIPPED: <what>: <path>
/// not found` and gives `None`. Never a failure, even under `HAVA_REQUIRE_TOOLS`: the
/// assets are not part of the repository (tools are, for CI).
pub fn shared_asset_or_skip(relative: &str, what: &str) -> Option<PathBuf> {
    let path = shared_asset(relative);
    if path.exists() {
        return Some(path);
    }
    skip_optional(&format!("{what}: {} not found", path.display()));
    None
}

/// Whether `HAVA_REQUIRE_TOOLS` is set: every tool and asset must be there (CI).
pub fn tools_required() -> bool {
    std::env::var_os("HAVA_REQUIRE_TOOLS").is_some()
}

/// Says `SKIPPED: why` (the caller then returns); under `HAVA_REQUIRE_TOOLS` it fails the
/// test instead.
pub fn skip(why: &str) {
    assert!(
        !tools_required(),
        "HAVA_REQUIRE_TOOLS is set but a required tool is missing ({why})"
    );
    eprintln!("SKIPPED: {why}");
}

/// Says `SKIPPED: why` for something a test may go without anywhere, CI included (research
/// assets beside the repository, fixtures made only where those are, machine features such
/// as a tmpfs mount); the caller then returns.
pub fn skip_optional(why: &str) {
    eprintln!("SKIPPED: {why}");
}

/// `ok`, after [`skip`]ping with `why` when it is false.
pub fn require(ok: bool, why: &str) -> bool {
    if !ok {
        skip(why);
    }
    ok
}

/// Whether `cmd arg` runs and succeeds (`node --version`, `ffmpeg -version`).
pub fn runs(cmd: &str, arg: &str) -> bool {
    Command::new(cmd)
        .arg(arg)
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Why the Khronos glTF validator cannot run (node or the npm package missing), if so. The
/// package is looked for in `$HAVA_GLTF_VALIDATOR` (default `/opt/hava-tools`), itself or
/// its `node_modules/gltf-validator`.
pub fn gltf_validator_missing() -> Option<String> {
    let base = PathBuf::from(
        std::env::var("HAVA_GLTF_VALIDATOR").unwrap_or_else(|_| "/opt/hava-tools".into()),
    );
    let found = [base.clone(), base.join("node_modules/gltf-validator")]
        .iter()
        .any(|d| d.join("package.json").exists());
    if !found {
        return Some(format!(
            "gltf-validator not found under {} (install: npm install --prefix /opt/hava-tools gltf-validator; or set HAVA_GLTF_VALIDATOR)",
            base.display()
        ));
    }
    (!runs("node", "--version")).then(|| "node is not installed".to_string())
}

/// Runs the Khronos validator (`scripts/validate_gltf.mjs`) on `path` and requires 0
/// errors and 0 warnings; `false` after [`skip`]ping when it is not installed.
pub fn validate_gltf(path: &Path) -> bool {
    if let Some(why) = gltf_validator_missing() {
        skip(&format!(
            "Khronos glTF validation of {}: {why}",
            path.display()
        ));
        return false;
    }
    let output = Command::new("node")
        .arg(repo().join("scripts/validate_gltf.mjs"))
        .arg("--no-warnings")
        .arg(path)
        .output()
        .expect("run node");
    let text = String::from_utf8_lossy(&output.stdout).into_owned()
        + &String::from_utf8_lossy(&output.stderr);
    eprintln!("{text}");
    assert!(
        output.status.success() && text.contains(" 0 errors, 0 warnings"),
        "the validator rejected {}: {text}",
        path.display()
    );
    true
}

/// Every file under `dir` (hidden ones too), by its path relative to `dir`, with its bytes:
/// what a test compares to show that a failed run left a folder as it was.
pub fn folder_contents(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut files = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let entries = std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
        for entry in entries {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let bytes =
                    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                let relative = path.strip_prefix(dir).expect("under dir").to_path_buf();
                files.insert(relative, bytes);
            }
        }
    }
    files
}
