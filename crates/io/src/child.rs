//! A child process's stderr, read on a thread of its own while the parent reads the child's
//! stdout or writes its stdin. Left in a pipe, a chatty child (ffmpeg decoding a corrupt
//! file prints a line per damaged macroblock) fills the pipe's 64 KiB, blocks on its next
//! write, and the parent, waiting for frames, waits forever. Only the end is kept: the
//! error is there, and a runaway log must not grow memory without bound.

use std::io::Read;
use std::process::ChildStderr;
use std::thread::JoinHandle;

/// The last `keep` bytes (at least) of a child's stderr, collected until the child closes it.
pub struct StderrTail {
    reader: Option<JoinHandle<Vec<u8>>>,
}

impl StderrTail {
    /// Starts draining `pipe` (none: nothing to drain, the tail stays empty).
    pub fn drain(pipe: Option<ChildStderr>, keep: usize) -> Self {
        let reader = pipe.map(|mut pipe| {
            std::thread::spawn(move || {
                let mut kept = Vec::new();
                let mut buffer = [0u8; 4096];
                loop {
                    match pipe.read(&mut buffer) {
                        Ok(0) => break,
                        Ok(n) => kept.extend_from_slice(&buffer[..n]),
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(_) => break,
                    }
                    if kept.len() > 2 * keep {
                        kept.drain(..kept.len() - keep);
                    }
                }
                kept
            })
        });
        Self { reader }
    }

    /// Waits for the child to close its stderr (it has exited, or been killed) and gives
    /// the last `lines` non-empty lines, trimmed and joined by "; " (empty when it printed
    /// nothing).
    pub fn last_lines(self, lines: usize) -> String {
        let bytes = self
            .reader
            .and_then(|reader| reader.join().ok())
            .unwrap_or_default();
        let text = String::from_utf8_lossy(&bytes);
        let all: Vec<&str> = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect();
        all[all.len().saturating_sub(lines)..].join("; ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::process::{Command, Stdio};

    #[test]
    fn a_child_that_floods_stderr_finishes_and_its_last_lines_are_kept() {
        // 1 MiB of stderr, far past a pipe's capacity, before anything on stdout.
        let mut child = Command::new("sh")
            .args([
                "-c",
                "i=0; while [ $i -lt 20000 ]; do echo \"line $i of noise padding padding padding\" >&2; i=$((i+1)); done; echo done",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let tail = StderrTail::drain(child.stderr.take(), 1024);
        let mut out = String::new();
        child
            .stdout
            .take()
            .unwrap()
            .read_to_string(&mut out)
            .unwrap();
        assert!(child.wait().unwrap().success());
        assert_eq!(out.trim(), "done");
        let last = tail.last_lines(2);
        assert!(
            last.ends_with("line 19998 of noise padding padding padding; line 19999 of noise padding padding padding"),
            "{last}"
        );
    }

    #[test]
    fn no_pipe_and_no_output_give_an_empty_tail() {
        assert_eq!(StderrTail::drain(None, 16).last_lines(3), "");
        let mut child = Command::new("true").stderr(Stdio::piped()).spawn().unwrap();
        let tail = StderrTail::drain(child.stderr.take(), 16);
        child.wait().unwrap();
        assert_eq!(tail.last_lines(3), "");
    }
}
