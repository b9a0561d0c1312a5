//! The real `mien` window under Xvfb, driven with the X pointer (xdotool): dragging a
//! slider of the Model panel moves face A through the model worker, the viewport shows
//! the interactive preview while the pointer is held, and once the drag has settled it
//! shows the last face at full quality. Read from the app's `MIEN_FRAME_LOG` frame log
//! (`src/ui/frame_log.rs`); nothing here is timed, only the sequence of frames is checked.
//! Then Ctrl+Q quits: the process exits with status 0 and removes its autosave (a clean
//! exit leaves nothing to restore).
//!
//! Skips with a message when `Xvfb` or `xdotool` is not installed, unless
//! `MIEN_REQUIRE_XVFB=1` (`scripts/setup.sh --dev` installs both).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{mien_on_display, start_xvfb, tool_or_skip, wait_with_timeout, xvfb_or_skip};

const WIDTH: u32 = 1000;
const HEIGHT: u32 = 680;

fn frames(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

fn xdotool(display: &str, args: &[&str]) -> String {
    let out = Command::new("xdotool")
        .args(args)
        .env("DISPLAY", display)
        .output()
        .expect("run xdotool");
    assert!(
        out.status.success(),
        "xdotool {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Kills the app when dropped.
struct App(std::process::Child);

impl Drop for App {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn dragging_a_slider_previews_then_settles_to_full_quality() {
    let Some(xvfb) = xvfb_or_skip("dragging_a_slider_previews_then_settles_to_full_quality") else {
        return;
    };
    if !tool_or_skip(
        "xdotool",
        "dragging_a_slider_previews_then_settles_to_full_quality",
    ) {
        return;
    }
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("window_drag_preview");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let log = dir.join("frames.jsonl");
    let server = start_xvfb(&xvfb);
    let display = server.display.clone();
    let app = App(mien_on_display(&display)
        .args(["--size", &format!("{WIDTH}x{HEIGHT}")])
        .env("MIEN_FRAME_LOG", &log)
        .env("MIEN_AUTOSAVE", dir.join("autosave.mien.json"))
        .env("XDG_STATE_HOME", dir.join("state"))
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(dir.join("mien.log")).expect("log file"))
        .spawn()
        .expect("start mien"));

    // The default model's face, settled, and where its expression slider 0 is.
    let start = Instant::now();
    let slider = loop {
        let rows = frames(&log);
        if let Some(last) = rows.last()
            && last["shown"].as_u64() > Some(0)
            && last["shown"] == last["requested"]
            && last["quality"] == "full"
            && let Some(s) = last["sliders"].as_array().and_then(|a| {
                a.iter()
                    .find(|s| s["face"] == 0 && s["factor"] == "expression")
                    .cloned()
            })
        {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(180),
            "the window never showed the model and its sliders; see {}",
            dir.display()
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    let rect: Vec<f64> = slider["rect"]
        .as_array()
        .expect("rect")
        .iter()
        .map(|v| v.as_f64().expect("number"))
        .collect();
    let window = xdotool(
        &display,
        &["search", "--sync", "--onlyvisible", "--name", "mien"],
    );
    let window = window.split_whitespace().next().expect("a mien window");
    let geometry = xdotool(&display, &["getwindowgeometry", "--shell", window]);
    let field = |name: &str| -> f64 {
        geometry
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{name}=")))
            .and_then(|v| v.parse().ok())
            .expect("window geometry")
    };
    let (wx, wy) = (field("X"), field("Y"));
    let y = (wy + (rect[1] + rect[3]) / 2.0).round().to_string();
    let x_at = |t: f64| (wx + rect[0] + t * (rect[2] - rect[0])).round().to_string();

    let before = frames(&log).last().expect("frames")["requested"]
        .as_u64()
        .expect("requested");
    xdotool(&display, &["mousemove", &x_at(0.3), &y]);
    std::thread::sleep(Duration::from_millis(100));
    xdotool(&display, &["mousedown", "1"]);
    for i in 0..40 {
        let t = 0.3 + 0.4 * (i as f64 / 39.0);
        xdotool(&display, &["mousemove", &x_at(t), &y]);
        std::thread::sleep(Duration::from_millis(40));
    }
    xdotool(&display, &["mouseup", "1"]);

    // After the release: the last face at full quality (the preview settles in 200 ms;
    // a software-rendered frame can take a few hundred ms more).
    let released = Instant::now();
    let rows = loop {
        std::thread::sleep(Duration::from_millis(300));
        let rows = frames(&log);
        let last = rows.last().expect("frames");
        if !last["pointer_down"].as_bool().unwrap_or(true)
            && last["quality"] == "full"
            && last["shown"] == last["requested"]
            && last["requested"].as_u64() > Some(before)
        {
            break rows;
        }
        assert!(
            released.elapsed() < Duration::from_secs(30),
            "no settled full-quality frame after the drag; last frame {last}; see {}",
            dir.display()
        );
    };
    // The drag was autosaved; Ctrl+Q is a clean exit that removes the autosave.
    let autosave = dir.join("autosave.mien.json");
    assert!(autosave.is_file(), "the edits were not autosaved");
    // No window manager under Xvfb: give the window the keyboard focus directly, then
    // type through XTEST like a real keyboard.
    xdotool(&display, &["windowfocus", "--sync", window]);
    xdotool(&display, &["key", "ctrl+q"]);
    let mut app = app;
    let status = wait_with_timeout(&mut app.0, Duration::from_secs(30)).unwrap_or_else(|| {
        panic!(
            "mien did not exit within 30 s of Ctrl+Q; see {}",
            dir.display()
        )
    });
    assert!(status.success(), "mien exited with {status} after Ctrl+Q");
    assert!(
        !autosave.exists(),
        "a clean exit must remove the autosave {}",
        autosave.display()
    );

    let dragging: Vec<&serde_json::Value> = rows
        .iter()
        .filter(|r| r["pointer_down"].as_bool() == Some(true))
        .collect();
    assert!(!dragging.is_empty(), "no frame saw the pointer held");
    let requested_during: Vec<u64> = dragging
        .iter()
        .filter_map(|r| r["requested"].as_u64())
        .collect();
    let after = rows.last().expect("frames")["requested"]
        .as_u64()
        .expect("requested");
    assert!(
        after >= before + 2,
        "the drag made {} decode requests (before {before}, after {after})",
        after - before
    );
    assert!(
        requested_during.windows(2).all(|w| w[0] <= w[1]),
        "generations must grow"
    );
    let previews = dragging
        .iter()
        .filter(|r| r["quality"] == "preview")
        .count();
    assert!(
        previews > 0,
        "no preview frame among {} drag frames",
        dragging.len()
    );
    // A face shown during the drag came from a request made during the drag.
    assert!(
        dragging
            .iter()
            .any(|r| r["shown"].as_u64() > Some(before) && r["quality"] == "preview"),
        "no new face was shown as a preview while dragging"
    );
}
