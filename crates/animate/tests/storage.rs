//! A full disk and a read-only output folder (each a tmpfs of its own, mounted for the test):
//! `hava_animate::run` fails with one error line naming the file and the problem, leaves no
//! staging folder or partial file, and the outputs of the run before it stay as they were.
//!
//! Mounting needs root (or CAP_SYS_ADMIN); where this process may not mount, the tests say
//! so and pass. The CLI's file-size-limit test (crates/cli/tests/storage.rs) needs no
//! privileges and always runs.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use common::*;
use hava_animate::{Format, run};
use hava_mesh::Mesh;
use hava_testkit::folder_contents;

/// A tmpfs on a fresh folder, unmounted when dropped.
struct Tmpfs {
    dir: tempfile::TempDir,
}

impl Tmpfs {
    fn mount(options: &str) -> Option<Tmpfs> {
        let dir = tempfile::tempdir().unwrap();
        let mounted = Command::new("mount")
            .args(["-t", "tmpfs", "-o", options, "tmpfs"])
            .arg(dir.path())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !mounted {
            hava_testkit::skip_optional(
                "cannot mount a tmpfs here (needs root or CAP_SYS_ADMIN); \
                 the CLI's file-size-limit test covers full disks without it",
            );
        }
        mounted.then_some(Tmpfs { dir })
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }

    fn remount(&self, options: &str) {
        let status = Command::new("mount")
            .args(["-o", &format!("remount,{options}")])
            .arg(self.path())
            .status()
            .unwrap();
        assert!(status.success(), "remount {options}");
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.dir.path()).status();
    }
}

/// The tiny model and two clips (short, long) outside the tmpfs.
struct Inputs {
    _dir: tempfile::TempDir,
    model: PathBuf,
    short: PathBuf,
    long: PathBuf,
}

fn inputs() -> Inputs {
    let dir = tempfile::tempdir().unwrap();
    let template = Mesh::load(default_face()).unwrap();
    let model = dir.path().join("tiny.safetensors");
    make_checkpoint(&model, &template, &tiny_config(), 3, true);
    let short = speech_file(dir.path(), "short.wav", 0.5, 1);
    let long = speech_file(dir.path(), "long.wav", 3.0, 2);
    Inputs {
        _dir: dir,
        model,
        short,
        long,
    }
}

fn assert_one_line_naming(err: &dyn std::fmt::Display, folder: &Path, problem: &str) {
    let message = err.to_string();
    println!("error: {message}");
    assert!(!message.contains('\n'), "not one line: {message}");
    assert!(
        message.contains(&folder.display().to_string()),
        "does not name the file: {message}"
    );
    assert!(
        message.contains(problem),
        "does not say {problem:?}: {message}"
    );
}

#[test]
fn a_full_disk_fails_cleanly_and_keeps_the_earlier_outputs() {
    // 4 MiB: the short clip's outputs fit (about 1.7 MB), the long clip's OBJ sequence does not.
    let Some(disk) = Tmpfs::mount("size=4m") else {
        return;
    };
    let inputs = inputs();
    let mut options = quick_options(&inputs.short, &inputs.model, disk.path());
    options.formats = Format::parse_list("npy,obj").unwrap();
    run(&options, &()).unwrap();
    let before = folder_contents(disk.path());
    assert!(before.keys().any(|p| p.starts_with("obj")), "{before:?}");

    options.speech = inputs.long.clone();
    let err = run(&options, &()).unwrap_err();
    assert_one_line_naming(&err, disk.path(), "No space left on device");
    assert_eq!(
        folder_contents(disk.path()),
        before,
        "the failed run changed or left files in the output folder"
    );
}

#[test]
fn a_read_only_output_folder_fails_cleanly_and_keeps_the_earlier_outputs() {
    let Some(disk) = Tmpfs::mount("size=4m") else {
        return;
    };
    let inputs = inputs();
    let options = quick_options(&inputs.short, &inputs.model, disk.path());
    run(&options, &()).unwrap();
    let before = folder_contents(disk.path());
    assert!(!before.is_empty());

    disk.remount("ro");
    let err = run(&options, &()).unwrap_err();
    disk.remount("rw");
    assert_one_line_naming(&err, disk.path(), "Read-only file system");
    assert_eq!(folder_contents(disk.path()), before);
}
