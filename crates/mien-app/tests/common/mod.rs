//! Helpers shared by the window tests: a private Xvfb server per test, timeouts, pixel
//! comparisons. Tests skip with a message when Xvfb is not installed, unless
//! `MIEN_REQUIRE_XVFB=1`.
#![allow(dead_code)] // each test binary uses a different subset

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Kills Xvfb when dropped, whatever happens in the test.
pub struct Xvfb {
    child: Child,
    pub display: String,
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn which(program: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|dir| dir.join(program))
        .find(|p| p.is_file())
}

/// Starts Xvfb on a free display (it picks one itself with `-displayfd`).
pub fn start_xvfb(xvfb: &Path) -> Xvfb {
    let mut child = Command::new(xvfb)
        .args([
            "-displayfd",
            "1",
            "-screen",
            "0",
            "1280x800x24",
            "-nolisten",
            "tcp",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start Xvfb");
    let stdout = child.stdout.take().expect("Xvfb stdout");
    // Read the display number on a thread so a silent Xvfb cannot hang the test.
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let _ = BufReader::new(stdout).read_line(&mut line);
        let _ = tx.send(line);
    });
    let mut guard = Xvfb {
        child,
        display: String::new(),
    };
    let line = rx
        .recv_timeout(Duration::from_secs(20))
        .expect("Xvfb did not report a display number within 20 s");
    let number = line.trim();
    assert!(
        !number.is_empty() && number.chars().all(|c| c.is_ascii_digit()),
        "Xvfb reported {line:?}"
    );
    guard.display = format!(":{number}");
    guard
}

pub fn wait_with_timeout(child: &mut Child, timeout: Duration) -> Option<std::process::ExitStatus> {
    let start = Instant::now();
    loop {
        if let Ok(Some(status)) = child.try_wait() {
            return Some(status);
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

pub fn color_distance(a: &image::Rgba<u8>, b: &image::Rgba<u8>) -> i32 {
    (0..3)
        .map(|i| (i32::from(a[i]) - i32::from(b[i])).abs())
        .sum()
}

/// The Xvfb binary, or `None` after printing a skip message (a failure instead when
/// `MIEN_REQUIRE_XVFB=1`).
pub fn xvfb_or_skip(test: &str) -> Option<PathBuf> {
    let require = std::env::var("MIEN_REQUIRE_XVFB").is_ok_and(|v| v == "1");
    let found = which("Xvfb");
    if found.is_none() {
        assert!(
            !require,
            "MIEN_REQUIRE_XVFB=1 but Xvfb is not installed (scripts/setup.sh --dev installs it)"
        );
        eprintln!(
            "SKIPPED {test}: Xvfb not found \
             (install it with scripts/setup.sh --dev; set MIEN_REQUIRE_XVFB=1 to fail instead)"
        );
    }
    found
}
