//! `hava setup --viewer`: the viewer's three.js from npm into the cache, where
//! [`crate::default_three_dir`] looks for it. The only network step of the viewer, explicit.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::error::{Result, ServeError};
use crate::server::THREE_VERSION;

/// Where npm puts the package under its prefix.
const THREE_IN_PREFIX: &str = "node_modules/three";

/// How three.js is installed.
#[derive(Debug, Clone)]
pub struct ViewerSetup {
    /// The npm prefix: three.js lands in `prefix/node_modules/three`.
    pub prefix: PathBuf,
    /// The npm program (`npm` on PATH by default).
    pub npm: PathBuf,
    /// Install again even when the right version is there.
    pub force: bool,
}

impl ViewerSetup {
    /// Under the hava cache folder: `<cache>/viewer`, the folder the server reads without
    /// `--three` (and without `HAVA_BROWSER_TOOLS`).
    pub fn in_cache(cache_dir: &Path) -> Self {
        ViewerSetup {
            prefix: cache_dir.join("viewer"),
            npm: PathBuf::from("npm"),
            force: false,
        }
    }

    /// The `node_modules/three` folder the install gives (what `--three` names).
    pub fn three_dir(&self) -> PathBuf {
        self.prefix.join(THREE_IN_PREFIX)
    }
}

/// What [`install_three`] found or did; the path is the `node_modules/three` folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ThreeInstall {
    AlreadyInstalled(PathBuf),
    Installed(PathBuf),
}

/// The files the viewer imports (`viewer/index.html`'s import map).
const VIEWER_IMPORTS: [&str; 2] = [
    "build/three.module.js",
    "examples/jsm/loaders/GLTFLoader.js",
];

/// The three.js version installed under `prefix`, if its package is complete.
fn installed_version(prefix: &Path) -> Option<String> {
    let dir = prefix.join(THREE_IN_PREFIX);
    if !VIEWER_IMPORTS.iter().all(|f| dir.join(f).is_file()) {
        return None;
    }
    let text = std::fs::read_to_string(dir.join("package.json")).ok()?;
    let package: serde_json::Value = serde_json::from_str(&text).ok()?;
    Some(package.get("version")?.as_str()?.to_string())
}

/// Installs three.js [`THREE_VERSION`] under `setup.prefix` unless it is there. npm works
/// in a sibling folder that replaces the prefix only once the package is complete, so a
/// failed or killed install leaves the earlier one as it was.
pub fn install_three(setup: &ViewerSetup) -> Result<ThreeInstall> {
    let dir = setup.three_dir();
    if !setup.force && installed_version(&setup.prefix).as_deref() == Some(THREE_VERSION) {
        return Ok(ThreeInstall::AlreadyInstalled(dir));
    }
    let file_error = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ServeError::File { path, source }
    };
    let parent = setup.prefix.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(file_error(parent))?;
    let name = setup
        .prefix
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "viewer".into());
    let work = parent.join(format!(".{name}.installing-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).map_err(file_error(&work))?;
    let result = run_npm(setup, &work).and_then(|()| match installed_version(&work) {
        Some(v) if v == THREE_VERSION => Ok(()),
        found => Err(ServeError::Setup(format!(
            "{} install three@{THREE_VERSION} left {} (needs {})",
            setup.npm.display(),
            found.map_or("no complete package".to_string(), |v| format!(
                "version {v}"
            )),
            VIEWER_IMPORTS.join(", ")
        ))),
    });
    if let Err(e) = result {
        let _ = std::fs::remove_dir_all(&work);
        return Err(e);
    }
    // The old install moves aside before the new one takes its name, so no moment leaves
    // the prefix half-deleted.
    let old = parent.join(format!(".{name}.old-{}", std::process::id()));
    if setup.prefix.exists() {
        std::fs::rename(&setup.prefix, &old).map_err(file_error(&setup.prefix))?;
    }
    std::fs::rename(&work, &setup.prefix).map_err(file_error(&setup.prefix))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(ThreeInstall::Installed(dir))
}

fn run_npm(setup: &ViewerSetup, prefix: &Path) -> Result<()> {
    let output = Command::new(&setup.npm)
        .args([
            "install",
            "--no-audit",
            "--no-fund",
            "--no-save",
            "--prefix",
        ])
        .arg(prefix)
        .arg(format!("three@{THREE_VERSION}"))
        .output()
        .map_err(|source| ServeError::Io {
            what: format!(
                "running {} (the viewer's three.js comes from npm; install Node.js/npm)",
                setup.npm.display()
            ),
            source,
        })?;
    if output.status.success() {
        return Ok(());
    }
    let stderr = String::from_utf8_lossy(&output.stderr);
    let last = stderr
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("");
    Err(ServeError::Setup(format!(
        "{} install three@{THREE_VERSION} failed ({}): {}",
        setup.npm.display(),
        output.status,
        last.trim()
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in npm: writes the package npm would (version `$1` of the script's body),
    /// or fails with a message.
    fn fake_npm(dir: &Path, version: Option<&str>) -> PathBuf {
        use std::os::unix::fs::PermissionsExt;
        let path = dir.join(format!("npm-{}", version.unwrap_or("failing")));
        let body = match version {
            Some(v) => format!(
                "#!/bin/sh\nwhile [ \"$1\" != --prefix ]; do shift; done\nd=\"$2/node_modules/three\"\n\
                 mkdir -p \"$d/build\" \"$d/examples/jsm/loaders\"\n\
                 echo '{{\"name\":\"three\",\"version\":\"{v}\"}}' > \"$d/package.json\"\n\
                 touch \"$d/build/three.module.js\" \"$d/examples/jsm/loaders/GLTFLoader.js\"\n"
            ),
            None => "#!/bin/sh\necho 'npm error network request failed' >&2\nexit 1\n".into(),
        };
        std::fs::write(&path, body).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        path
    }

    #[test]
    fn installs_once_replaces_a_wrong_version_and_keeps_the_old_install_on_failure() {
        let tmp = tempfile::tempdir().unwrap();
        let mut setup = ViewerSetup::in_cache(tmp.path());
        setup.npm = fake_npm(tmp.path(), Some(THREE_VERSION));
        let dir = tmp.path().join("viewer/node_modules/three");
        assert_eq!(
            install_three(&setup).unwrap(),
            ThreeInstall::Installed(dir.clone())
        );
        assert_eq!(
            install_three(&setup).unwrap(),
            ThreeInstall::AlreadyInstalled(dir.clone())
        );

        // A failing npm (forced): one line naming npm's last words; the install stays.
        setup.npm = fake_npm(tmp.path(), None);
        setup.force = true;
        let err = install_three(&setup).unwrap_err().to_string();
        assert!(err.contains("network request failed"), "{err}");
        assert_eq!(
            installed_version(&setup.prefix).as_deref(),
            Some(THREE_VERSION)
        );

        // npm installing another version is refused, the earlier install kept.
        setup.npm = fake_npm(tmp.path(), Some("0.1.0"));
        let err = install_three(&setup).unwrap_err().to_string();
        assert!(err.contains("version 0.1.0"), "{err}");
        assert_eq!(
            installed_version(&setup.prefix).as_deref(),
            Some(THREE_VERSION)
        );

        // A wrong version in place is replaced without --force.
        std::fs::write(dir.join("package.json"), r#"{"version":"0.150.0"}"#).unwrap();
        setup.npm = fake_npm(tmp.path(), Some(THREE_VERSION));
        setup.force = false;
        assert_eq!(install_three(&setup).unwrap(), ThreeInstall::Installed(dir));
        // No working folders are left beside it.
        let left: Vec<_> = std::fs::read_dir(tmp.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                name.contains("installing") || name.contains(".old-")
            })
            .collect();
        assert!(left.is_empty());
    }

    #[test]
    fn a_missing_npm_is_one_clear_error() {
        let tmp = tempfile::tempdir().unwrap();
        let mut setup = ViewerSetup::in_cache(tmp.path());
        setup.npm = tmp.path().join("no-such-npm");
        let err = install_three(&setup).unwrap_err().to_string();
        assert!(err.contains("no-such-npm") && err.contains("npm"), "{err}");
    }
}
