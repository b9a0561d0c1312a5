//! The real `mien` window under Xvfb: open a face-like OBJ, take a `--screenshot`, and
//! check that the viewport shows a lit mesh on the background; a broken file makes the
//! screenshot run fail with the loader's error; (ignored by default) a 2M-triangle scan
//! loads and draws.
//!
//! Skips with a message when `Xvfb` is not installed, unless `MIEN_REQUIRE_XVFB=1`.

use std::path::{Path, PathBuf};
use std::time::Duration;

mod common;
use common::{Run, color_distance, run_to_end, screenshot_command, start_xvfb, xvfb_or_skip};

/// Window size passed with `--size` (logical pixels; the test forces scale factor 1).
const WIDTH: u32 = 1000;
const HEIGHT: u32 = 680;
/// Default side-panel width of the app, in points (the viewport starts right of it).
const SIDE_PANEL: u32 = mien_app::ui::SIDE_PANEL_WIDTH as u32;

/// A face-like OBJ in centimetres (so unit detection converts it).
fn write_face_obj(path: &Path) {
    let mesh = mien_mesh::procedural::face_like(60);
    let mut s = String::from("# face-like test mesh, centimetres\n");
    for p in &mesh.positions {
        s.push_str(&format!("v {} {} {}\n", p.x / 10.0, p.y / 10.0, p.z / 10.0));
    }
    for t in &mesh.triangles {
        s.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
    }
    std::fs::write(path, s).expect("write OBJ");
}

fn luma(p: &image::Rgba<u8>) -> f32 {
    0.2126 * f32::from(p[0]) + 0.7152 * f32::from(p[1]) + 0.0722 * f32::from(p[2])
}

/// A scratch directory for one test.
fn test_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-window-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Runs `mien MESH --screenshot PNG --size WxH` on the given X display.
fn run_mien(display: &str, mesh: &Path, png: &Path, timeout: Duration) -> Run {
    run_mien_args(display, &[mesh.as_os_str()], png, timeout)
}

/// Runs `mien ARGS… --screenshot PNG --size WxH` on the given X display.
fn run_mien_args(display: &str, args: &[&std::ffi::OsStr], png: &Path, timeout: Duration) -> Run {
    run_to_end(
        screenshot_command(display, args, png, (WIDTH, HEIGHT)),
        timeout,
    )
}

/// Runs the binary and checks the screenshot shows a lit mesh in the viewport.
fn screenshot_shows_mesh(display: &str, mesh: &Path, png: &Path, timeout: Duration) {
    screenshot_shows_mesh_args(display, &[mesh.as_os_str()], png, 1, timeout);
}

/// [`screenshot_shows_mesh`] with any arguments before `--screenshot`.
/// `panes` views side by side (2 for the model's face slots A and B) must each show
/// the mesh at their centre.
fn screenshot_shows_mesh_args(
    display: &str,
    args: &[&std::ffi::OsStr],
    png: &Path,
    panes: u32,
    timeout: Duration,
) {
    let _ = std::fs::remove_file(png);
    let Run {
        status,
        stdout,
        stderr,
    } = run_mien_args(display, args, png, timeout);
    assert!(
        status.success(),
        "mien --screenshot failed with {status}\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );

    let img = image::open(png)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}\nstderr:\n{stderr}", png.display()))
        .to_rgba8();
    let (w, h) = img.dimensions();
    assert!(
        w >= WIDTH / 2 && h >= HEIGHT / 2,
        "screenshot is {w}×{h}, expected about {WIDTH}×{HEIGHT}"
    );
    // Physical pixels per logical pixel (1 with WINIT_X11_SCALE_FACTOR=1).
    let scale = w as f32 / WIDTH as f32;
    let side = (SIDE_PANEL as f32 * scale) as u32;

    // Viewport: right of the side panel, between the menu bar and the status bar.
    let vx0 = side + (8.0 * scale) as u32;
    let vx1 = w - 1;
    let vy0 = (40.0 * scale) as u32;
    let vy1 = h - (40.0 * scale) as u32;
    let cx = (vx0 + vx1) / 2;
    let cy = (vy0 + vy1) / 2;

    // Background: the viewport's right edge (a vertical gradient, so per row), away
    // from the centred mesh.
    let edge_x = vx1 - (6.0 * scale) as u32;
    let bg_at = |y: u32| *img.get_pixel(edge_x, y);
    let top = bg_at(vy0 + (10.0 * scale) as u32);
    let bottom = bg_at(vy1 - (10.0 * scale) as u32);
    assert!(
        luma(&top) < 110.0 && luma(&bottom) < 110.0,
        "viewport corners should show the dark background: {top:?} / {bottom:?}"
    );
    assert!(
        luma(&top) + 2.0 >= luma(&bottom),
        "background gradient runs light (top) to dark (bottom): {top:?} / {bottom:?}"
    );

    // Centre of each pane: the lit mesh, clearly different from and brighter than the
    // background.
    let pane_width = (w - side) / panes;
    for pane in 0..panes {
        let cx = if panes == 1 {
            cx
        } else {
            side + pane * pane_width + pane_width / 2
        };
        let mut lit = 0;
        let mut total = 0;
        for y in (cy - 20)..=(cy + 20) {
            let bg = bg_at(y);
            for x in (cx - 20)..=(cx + 20) {
                let p = img.get_pixel(x, y);
                total += 1;
                if color_distance(p, &bg) > 40 && luma(p) > luma(&bg) + 25.0 {
                    lit += 1;
                }
            }
        }
        assert!(
            lit * 10 >= total * 9,
            "centre of pane {pane} should show the lit mesh: {lit}/{total} lit pixels, \
             centre pixel {:?}, background there {:?}",
            img.get_pixel(cx, cy),
            bg_at(cy)
        );
    }

    // The mesh covers a good part of the viewport (it was framed), not all of it.
    let mut covered = 0u64;
    let mut samples = 0u64;
    for y in (vy0..vy1).step_by(4) {
        let bg = bg_at(y);
        for x in (vx0..vx1).step_by(4) {
            samples += 1;
            if color_distance(img.get_pixel(x, y), &bg) > 40 {
                covered += 1;
            }
        }
    }
    let fraction = covered as f64 / samples as f64;
    assert!(
        (0.05..0.95).contains(&fraction),
        "mesh should cover part of the viewport, covers {:.1} %",
        fraction * 100.0
    );
}

#[test]
fn window_draws_mesh_and_saves_screenshot() {
    let Some(xvfb) = xvfb_or_skip("window_draws_mesh_and_saves_screenshot") else {
        return;
    };
    let dir = test_dir("face");
    let obj = dir.join("face.obj");
    write_face_obj(&obj);
    let server = start_xvfb(&xvfb);
    screenshot_shows_mesh(
        &server.display,
        &obj,
        &dir.join("shot.png"),
        Duration::from_secs(120),
    );
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Without a PATH the default model (assets/models/ict-mae) opens; `--preset` goes
/// through the model worker and the in-place position update before the screenshot.
#[test]
fn default_model_with_a_preset_draws() {
    let Some(xvfb) = xvfb_or_skip("default_model_with_a_preset_draws") else {
        return;
    };
    let dir = test_dir("model");
    let server = start_xvfb(&xvfb);
    let args = [
        std::ffi::OsStr::new("--preset"),
        std::ffi::OsStr::new("surprise"),
    ];
    // The model opens with its two face slots side by side.
    screenshot_shows_mesh_args(
        &server.display,
        &args,
        &dir.join("shot.png"),
        2,
        Duration::from_secs(120),
    );
    // An unknown preset fails the run and names the preset.
    let png = dir.join("bad.png");
    let bad = [
        std::ffi::OsStr::new("--preset"),
        std::ffi::OsStr::new("no_such_preset"),
    ];
    let run = run_mien_args(&server.display, &bad, &png, Duration::from_secs(120));
    drop(server);
    assert!(!run.status.success(), "an unknown preset must fail the run");
    assert!(
        run.stderr.contains("unknown preset \"no_such_preset\""),
        "stderr names the preset:\n{}",
        run.stderr
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn screenshot_of_a_broken_file_fails_with_the_error() {
    let Some(xvfb) = xvfb_or_skip("screenshot_of_a_broken_file_fails_with_the_error") else {
        return;
    };
    let dir = test_dir("broken");
    let ply = dir.join("scan.ply");
    std::fs::write(
        &ply,
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
         property float z\nelement face 1\nproperty list uchar int vertex_indices\n\
         end_header\n0 0 0\n1 banana 0\n",
    )
    .expect("write PLY");
    let png = dir.join("shot.png");
    let server = start_xvfb(&xvfb);
    let run = run_mien(&server.display, &ply, &png, Duration::from_secs(120));
    drop(server);
    assert!(
        !run.status.success(),
        "a broken file must fail the screenshot run"
    );
    assert!(
        run.stderr
            .contains("Could not open scan.ply: PLY parse error"),
        "stderr names the file and the cause:\n{}",
        run.stderr
    );
    assert!(!png.exists(), "no screenshot is written on failure");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A 2-million-triangle scan loads off the UI thread and draws (slow on a software
/// rasterizer in debug builds, hence ignored by default: `cargo test -p mien-app --
/// --ignored`).
#[test]
#[ignore = "large: writes a 38 MB PLY and renders 2M triangles"]
fn large_scan_loads_and_draws() {
    let Some(xvfb) = xvfb_or_skip("large_scan_loads_and_draws") else {
        return;
    };
    let dir = test_dir("large");
    let ply = dir.join("large.ply");
    write_large_ply(&ply);
    let server = start_xvfb(&xvfb);
    screenshot_shows_mesh(
        &server.display,
        &ply,
        &dir.join("shot.png"),
        Duration::from_secs(300),
    );
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `face_like(1000)`: 1,002,001 vertices and 2,000,000 triangles, binary PLY in mm.
fn write_large_ply(path: &Path) {
    let mesh = mien_mesh::procedural::face_like(1000);
    assert_eq!(mesh.triangles.len(), 2_000_000);
    let mut bytes = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\n\
         property float y\nproperty float z\nelement face {}\n\
         property list uchar uint vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    )
    .into_bytes();
    for p in &mesh.positions {
        for c in [p.x, p.y, p.z] {
            bytes.extend_from_slice(&c.to_le_bytes());
        }
    }
    for t in &mesh.triangles {
        bytes.push(3);
        for i in t {
            bytes.extend_from_slice(&i.to_le_bytes());
        }
    }
    std::fs::write(path, bytes).expect("write PLY");
}
