//! Helpers shared by the window tests: a private Xvfb server per test, timeouts, pixel
//! comparisons; and for the Photo tool's tests a Yale B crop as PNG and the MediaPipe
//! skip policy. Tests skip with a message when Xvfb is not installed, unless
//! `MIEN_REQUIRE_XVFB=1`.
#![allow(dead_code)] // each test binary uses a different subset

use std::io::{BufRead, BufReader, Read as _};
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

/// `mien` with the environment of a window on the X display `display`: X11 only (no
/// Wayland), scale factor 1, Vulkan (lavapipe under Xvfb).
pub fn mien_on_display(display: &str) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_mien"));
    command
        .env("DISPLAY", display)
        .env_remove("WAYLAND_DISPLAY")
        .env("WINIT_X11_SCALE_FACTOR", "1")
        .env("WGPU_BACKEND", "vulkan")
        .stdin(Stdio::null());
    command
}

/// `mien ARGS… --screenshot PNG --size WxH` on the X display `display`.
pub fn screenshot_command(
    display: &str,
    args: &[&std::ffi::OsStr],
    png: &Path,
    (width, height): (u32, u32),
) -> Command {
    let mut command = mien_on_display(display);
    command
        .args(args)
        .arg("--screenshot")
        .arg(png)
        .arg("--size")
        .arg(format!("{width}x{height}"));
    command
}

/// What a run of the binary produced.
pub struct Run {
    pub status: std::process::ExitStatus,
    pub stdout: String,
    pub stderr: String,
}

/// Runs `command` to its end with its output captured (drained on threads so a chatty
/// child cannot block); panics with the output when it has not exited after `timeout`.
pub fn run_to_end(mut command: Command, timeout: Duration) -> Run {
    let mut child = command
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start mien");
    let mut out = child.stdout.take().expect("stdout");
    let mut err = child.stderr.take().expect("stderr");
    let out_thread = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = out.read_to_string(&mut s);
        s
    });
    let err_thread = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err.read_to_string(&mut s);
        s
    });
    let status = wait_with_timeout(&mut child, timeout);
    let stdout = out_thread.join().unwrap_or_default();
    let stderr = err_thread.join().unwrap_or_default();
    let status = status.unwrap_or_else(|| {
        panic!(
            "mien did not exit within {} s\nstdout:\n{stdout}\nstderr:\n{stderr}",
            timeout.as_secs()
        )
    });
    Run {
        status,
        stdout,
        stderr,
    }
}

/// Whether the helper program `program` (e.g. `xdotool`) is installed; prints a skip
/// message when not (a failure instead when `MIEN_REQUIRE_XVFB=1`).
pub fn tool_or_skip(program: &str, test: &str) -> bool {
    if which(program).is_some() {
        return true;
    }
    let require = std::env::var("MIEN_REQUIRE_XVFB").is_ok_and(|v| v == "1");
    assert!(
        !require,
        "MIEN_REQUIRE_XVFB=1 but {program} is not installed (scripts/setup.sh --dev installs it)"
    );
    eprintln!("SKIPPED {test}: {program} not found (install it with scripts/setup.sh --dev)");
    false
}

/// The frontal Yale B crop of subject 01 as a PNG in `dir`, or `None` with a note.
pub fn yaleb_png(dir: &Path) -> Option<PathBuf> {
    let (w, h, grey) = mien_tests::yaleb01_grey()?;
    let path = dir.join("portrait.png");
    image::GrayImage::from_raw(w, h, grey)
        .expect("the crop's pixels")
        .save(&path)
        .expect("png");
    Some(path)
}

/// Whether the MediaPipe models are there (a note when not; a panic with
/// `MIEN_REQUIRE_MEDIAPIPE=1`).
pub fn mediapipe_or_skip() -> bool {
    match mien_photo::find_models() {
        Ok(_) => true,
        Err(e) if std::env::var("MIEN_REQUIRE_MEDIAPIPE").as_deref() == Ok("1") => {
            panic!("MIEN_REQUIRE_MEDIAPIPE=1 but the models are missing: {e}")
        }
        Err(e) => {
            eprintln!("SKIPPED: {e}");
            false
        }
    }
}
