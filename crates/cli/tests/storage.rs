//! `hava animate` when a write fails for lack of room, under a file-size limit (bash's
//! `ulimit -f`, with SIGXFSZ ignored so writes fail with EFBIG as on a full disk; no
//! privileges needed): a non-zero exit, one error line naming the file and the problem, no
//! staging folder or partial file, and the outputs of the run before it untouched.
//! (crates/animate/tests/storage.rs fills a real tmpfs and makes one read-only.)

mod common;

use std::process::Command;

use hava_testkit::{folder_contents, repo};

#[test]
fn animate_that_runs_out_of_room_fails_in_one_line_and_keeps_earlier_outputs() {
    if !common::whisper_installed() {
        return;
    }
    let speech = repo().join("assets/speech/arctic_a0007.wav");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let hava = env!("CARGO_BIN_EXE_hava");
    let first = Command::new(hava)
        .arg("animate")
        .arg(&speech)
        .args(["--formats", "arkit", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(first.status.success(), "{first:?}");
    let before = folder_contents(&out);
    assert!(!before.is_empty());

    // 512 KiB per file: the ARKit weights fit, one frame of the full head's OBJ does not.
    let limited = Command::new("bash")
        .arg("-c")
        .arg("trap '' XFSZ; ulimit -f 512; exec \"$@\"")
        .arg("bash")
        .arg(hava)
        .arg("animate")
        .arg(&speech)
        .args(["--formats", "arkit,obj", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&limited.stderr);
    println!("{stderr}");
    assert!(
        limited.status.code().is_some_and(|c| c != 0),
        "expected a failing exit, not {:?}",
        limited.status
    );
    let errors: Vec<&str> = stderr.lines().filter(|l| l.contains("rror")).collect();
    assert_eq!(errors.len(), 1, "one error line: {stderr}");
    assert!(errors[0].contains("File too large"), "{stderr}");
    assert!(
        errors[0].contains(&out.display().to_string()),
        "names the file: {stderr}"
    );
    assert_eq!(
        folder_contents(&out),
        before,
        "the failed run changed or left files in the output folder"
    );
}
