//! The real `mien` window under Xvfb with two face slots: a session file
//! (`mien faces.mien.json --screenshot …`) opens the default model with face A at the
//! prior mean and face B smiling, side by side with the difference heatmap; the
//! screenshot must show both faces, viridis colours on them and the legend. A session of
//! a model that does not exist keeps the default face and the run still succeeds. An
//! autosave left by a crash is moved aside and offered in a bar under the menu.
//!
//! Skips with a message when `Xvfb` is not installed, unless `MIEN_REQUIRE_XVFB=1`.
//! Screenshots are kept in `target/tmp/app_window_*/`.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

mod common;
use common::{
    Run, color_distance, run_to_end, screenshot_command, start_xvfb, wait_with_timeout,
    xvfb_or_skip,
};

/// Window size passed with `--size` (logical pixels; the test forces scale factor 1).
const WIDTH: u32 = 1000;
const HEIGHT: u32 = 680;
/// Default side-panel width of the app, in points (the viewport starts right of it).
const SIDE_PANEL: u32 = mien_app::ui::SIDE_PANEL_WIDTH as u32;

/// A scratch directory for one test (kept under target/tmp so the screenshots can be
/// looked at).
fn test_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("app_window_{name}"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Runs `mien ARGS… --screenshot PNG --size WxH` on the given X display, with its
/// state (autosave) in `state_dir`.
fn run_mien_args(
    display: &str,
    args: &[&std::ffi::OsStr],
    png: &Path,
    state_dir: &Path,
    timeout: Duration,
) -> Run {
    let mut command = screenshot_command(display, args, png, (WIDTH, HEIGHT));
    command
        .env("XDG_STATE_HOME", state_dir)
        .env_remove("MIEN_AUTOSAVE");
    run_to_end(command, timeout)
}

/// Writes a session: face A at the prior mean, face B with `preset`, heatmap on.
fn write_session(path: &Path, preset: &str, model_id: Option<&str>) {
    let dir = mien_app::model::find_default_bundle().expect("assets/models/ict-mae");
    let text = std::fs::read_to_string(dir.join("manifest.json")).expect("manifest");
    let m = mien_model::Manifest::parse(&text).expect("manifest parses");
    let info = std::sync::Arc::new(mien_app::model::ModelInfo {
        id: model_id.unwrap_or(&m.id).to_owned(),
        display_name: m.display_name.clone(),
        kind: m.kind.clone(),
        name: m.id.clone(),
        dir: dir.clone(),
        space: mien_model::CodeSpace::from_manifest(&m).expect("space"),
        component_names: mien_app::model::ModelInfo::component_names_of(&m),
        presets: m.presets.clone(),
        backend: "none".into(),
        vertex_count: m.template.vertex_count,
    });
    let mut editor = mien_app::editor::commands::Editor::default();
    editor.set_model(std::sync::Arc::clone(&info), info.space.prior_mean(), 1);
    editor.apply(mien_app::editor::commands::Command::ApplyPreset {
        face: 1,
        preset: preset.into(),
        intensity: 1.0,
        merge: None,
    });
    editor.apply(mien_app::editor::commands::Command::SetShowDifference(true));
    assert!(editor.errors.is_empty(), "{:?}", editor.errors);
    let session =
        mien_app::editor::session::SessionFile::from_editor(&editor, None).expect("session");
    mien_app::editor::session::write_session(path, &session).expect("write session");
}

/// Fraction of pixels in the square of half-size `r` around `(cx, cy)` that are coloured
/// (viridis), not grey.
fn coloured_fraction(img: &image::RgbaImage, cx: u32, cy: u32, r: u32) -> f32 {
    let mut coloured = 0;
    let mut total = 0;
    for y in cy - r..=cy + r {
        for x in cx - r..=cx + r {
            let p = img.get_pixel(x, y);
            let max = p[0].max(p[1]).max(p[2]);
            let min = p[0].min(p[1]).min(p[2]);
            total += 1;
            if i32::from(max) - i32::from(min) > 35 {
                coloured += 1;
            }
        }
    }
    coloured as f32 / total as f32
}

/// Fraction of lit (mesh) pixels around `(cx, cy)`: brighter than the background.
fn lit_fraction(img: &image::RgbaImage, cx: u32, cy: u32, r: u32, bg: &image::Rgba<u8>) -> f32 {
    let mut lit = 0;
    let mut total = 0;
    for y in cy - r..=cy + r {
        for x in cx - r..=cx + r {
            total += 1;
            if color_distance(img.get_pixel(x, y), bg) > 30 {
                lit += 1;
            }
        }
    }
    lit as f32 / total as f32
}

/// Runs `mien SESSION --screenshot` for a session written by [`write_session`] (face B
/// with `preset`, for model `model_id` or the default one) and returns the screenshot,
/// its path and where the two side-by-side panes are.
fn session_screenshot(
    xvfb: &Path,
    name: &str,
    preset: &str,
    model_id: Option<&str>,
) -> (image::RgbaImage, PathBuf, Panes) {
    let dir = test_dir(name);
    let session = dir.join(format!("{name}.mien.json"));
    write_session(&session, preset, model_id);
    let png = dir.join(format!("{name}.png"));
    let _ = std::fs::remove_file(&png);
    let server = start_xvfb(xvfb);
    let run = run_mien_args(
        &server.display,
        &[session.as_os_str()],
        &png,
        &dir.join("state"),
        Duration::from_secs(180),
    );
    drop(server);
    assert!(
        run.status.success(),
        "mien --screenshot failed with {}\nstdout:\n{}\nstderr:\n{}",
        run.status,
        run.stdout,
        run.stderr
    );
    let img = image::open(&png)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", png.display()))
        .to_rgba8();
    let panes = Panes::of(&img);
    (img, png, panes)
}

/// Where the side-by-side panes are in a screenshot (physical pixels).
#[derive(Clone, Copy)]
struct Panes {
    scale: f32,
    /// Left edge of the views (right of the side panel).
    side: u32,
    /// Width of one pane.
    half: u32,
    /// Vertical centre of the views.
    cy: u32,
    /// A background pixel (between the faces, near the top of pane A).
    bg: image::Rgba<u8>,
}

impl Panes {
    fn of(img: &image::RgbaImage) -> Self {
        let (w, h) = img.dimensions();
        let scale = w as f32 / WIDTH as f32;
        let side = (SIDE_PANEL as f32 * scale) as u32;
        let top = (40.0 * scale) as u32;
        let bottom = h - (40.0 * scale) as u32;
        let half = (w - side) / 2;
        let bg = *img.get_pixel(
            side + half - (4.0 * scale) as u32,
            top + (60.0 * scale) as u32,
        );
        Self {
            scale,
            side,
            half,
            cy: (top + bottom) / 2,
            bg,
        }
    }

    /// Horizontal centres of panes A and B.
    fn centres(&self) -> [u32; 2] {
        [
            self.side + self.half / 2,
            self.side + self.half + self.half / 2,
        ]
    }
}

#[test]
fn session_with_two_faces_and_the_heatmap_draws_both_faces() {
    let Some(xvfb) = xvfb_or_skip("session_with_two_faces_and_the_heatmap_draws_both_faces") else {
        return;
    };
    let (img, png, panes) = session_screenshot(&xvfb, "two_faces_heatmap", "surprise", None);
    let (w, h) = img.dimensions();
    let Panes {
        scale,
        side,
        half,
        cy,
        bg,
    } = panes;
    for (i, cx) in panes.centres().into_iter().enumerate() {
        let lit = lit_fraction(&img, cx, cy, 20, &bg);
        assert!(
            lit > 0.9,
            "pane {i} should show a face at its centre ({lit:.2} lit, pixel {:?}, bg {bg:?}); {}",
            img.get_pixel(cx, cy),
            png.display()
        );
        let coloured = coloured_fraction(&img, cx, cy, 30);
        assert!(
            coloured > 0.6,
            "pane {i} should be coloured by the heatmap ({coloured:.2} coloured, pixel {:?}); {}",
            img.get_pixel(cx, cy),
            png.display()
        );
    }
    // The legend's colour bar (bottom right): dark purple on the left, yellow on the
    // right. The view ends above the 26-point status bar.
    let view_bottom = h as f32 - 26.0 * scale;
    let bar_top = view_bottom - (14.0 + 62.0 - 26.0) * scale;
    let bar_y = (bar_top + 6.0 * scale) as u32;
    let bar_x0 = w - ((14.0 + 224.0 - 12.0 - 3.0) * scale) as u32;
    let bar_x1 = w - ((14.0 + 12.0 + 3.0) * scale) as u32;
    let left = img.get_pixel(bar_x0, bar_y);
    let right = img.get_pixel(bar_x1, bar_y);
    assert!(
        left[2] > left[1] && right[0] > right[2] + 80 && right[1] > right[2] + 80,
        "legend bar runs purple → yellow: {left:?} … {right:?}; {}",
        png.display()
    );
    // Nothing covers either view's axis gizmo (bottom left of each view, 34 points in
    // from the corner): its red x and green y arrows are visible in both.
    let gizmo_y = (view_bottom - 34.0 * scale) as u32;
    for (i, left_edge) in [side, side + half].into_iter().enumerate() {
        let gizmo_x = left_edge + (34.0 * scale) as u32;
        let r = (30.0 * scale) as u32;
        let near = |target: [u8; 3]| {
            let mut n = 0;
            for y in gizmo_y - r..=gizmo_y + r {
                for x in gizmo_x - r..=gizmo_x + r {
                    let t = image::Rgba([target[0], target[1], target[2], 255]);
                    if color_distance(img.get_pixel(x, y), &t) < 70 {
                        n += 1;
                    }
                }
            }
            n
        };
        let (red, green) = (near([230, 90, 80]), near([120, 200, 90]));
        assert!(
            red >= 8 && green >= 8,
            "the axis gizmo of pane {i} at ({gizmo_x}, {gizmo_y}) is hidden: {red} red and \
             {green} green arrow pixels; {}",
            png.display()
        );
    }
}

/// A session for a model that is not installed: the error is shown in the window, the
/// default model stays, and the screenshot run still succeeds.
#[test]
fn a_session_of_a_missing_model_keeps_the_default_face() {
    let Some(xvfb) = xvfb_or_skip("a_session_of_a_missing_model_keeps_the_default_face") else {
        return;
    };
    // The default model's two faces are shown (the session was refused).
    let (img, png, panes) =
        session_screenshot(&xvfb, "missing_model", "happiness", Some("no-such-model"));
    let (cy, bg) = (panes.cy, panes.bg);
    for cx in panes.centres() {
        let lit = lit_fraction(&img, cx, cy, 20, &bg);
        assert!(lit > 0.9, "a face at {cx}: {lit:.2} lit; {}", png.display());
        let coloured = coloured_fraction(&img, cx, cy, 30);
        assert!(
            coloured < 0.2,
            "no heatmap: {coloured:.2}; {}",
            png.display()
        );
    }
}

/// An autosave left by a run that did not exit cleanly is offered at the next start.
#[test]
fn an_autosave_left_by_a_crash_is_offered_for_restore() {
    let Some(xvfb) = xvfb_or_skip("an_autosave_left_by_a_crash_is_offered_for_restore") else {
        return;
    };
    let dir = test_dir("restore");
    let state = dir.join("state");
    let _ = std::fs::remove_dir_all(&state);
    std::fs::create_dir_all(&state).expect("state dir");
    let autosave = state.join("autosave.mien.json");
    write_session(&autosave, "happiness", None);
    let png = dir.join("restore_offer.png");
    let _ = std::fs::remove_file(&png);
    let server = start_xvfb(&xvfb);
    let mut child = screenshot_command(&server.display, &[], &png, (WIDTH, HEIGHT))
        .env("MIEN_AUTOSAVE", &autosave)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start mien");
    let status = wait_with_timeout(&mut child, Duration::from_secs(180)).expect("mien exits");
    drop(server);
    assert!(status.success(), "mien --screenshot failed with {status}");
    let previous = state.join("autosave.previous.mien.json");
    assert!(
        previous.is_file(),
        "the autosave was moved aside to be offered"
    );
    assert!(!autosave.exists(), "a clean exit leaves no autosave");
    // The restore bar under the menu bar (olive background).
    let img = image::open(&png).expect("screenshot").to_rgba8();
    let scale = img.width() as f32 / WIDTH as f32;
    let p = *img.get_pixel(img.width() - (20.0 * scale) as u32, (44.0 * scale) as u32);
    assert!(
        color_distance(&p, &image::Rgba([40, 44, 30, 255])) < 12,
        "restore bar under the menu: {p:?}; {}",
        png.display()
    );
}
