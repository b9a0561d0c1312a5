//! The real `mien` window under Xvfb with a face photo on the command line
//! (`mien portrait.png --screenshot …`): the default model opens, the photo job fits face A
//! to the photo and puts its normal map on it before the screenshot is taken, so face A
//! differs from the plain default model's face A while face B (untouched) stays the same.
//!
//! Skips with a message without Xvfb, the Yale B crops or the MediaPipe models.
//! Screenshots are kept in `target/tmp/app_window_photo/`.

use std::path::PathBuf;
use std::time::Duration;

mod common;
use common::{
    color_distance, mediapipe_or_skip, run_to_end, screenshot_command, start_xvfb, xvfb_or_skip,
    yaleb_png,
};

const WIDTH: u32 = 1000;
const HEIGHT: u32 = 680;

/// Left edge of the first pane: the first pixel of the active pane's accent-coloured frame
/// on the middle row (the side panel's width depends on its content).
fn first_pane_left(img: &image::RgbaImage) -> u32 {
    let accent = image::Rgba([86, 156, 214, 255]);
    (150..img.width() / 2)
        .find(|&x| color_distance(img.get_pixel(x, HEIGHT / 2), &accent) < 60)
        .unwrap_or_else(|| panic!("no active-pane frame on the middle row"))
}

/// The centres of the two panes (face A, face B) of a side-by-side screenshot.
fn pane_centres(img: &image::RgbaImage) -> [u32; 2] {
    let left = first_pane_left(img);
    let half = (WIDTH - left) / 2;
    [left + half / 2, left + half + half / 2]
}

/// Mean absolute RGB difference of the `SIZE`-wide middle strip around `ca` in `a` and
/// around `cb` in `b`.
fn face_difference(a: &image::RgbaImage, ca: u32, b: &image::RgbaImage, cb: u32) -> f64 {
    const HALF: u32 = 70;
    let (y0, y1) = (HEIGHT / 4, 3 * HEIGHT / 4);
    let mut sum = 0u64;
    let mut n = 0u64;
    for y in y0..y1 {
        for dx in 0..2 * HALF {
            let (p, q) = (
                a.get_pixel(ca - HALF + dx, y),
                b.get_pixel(cb - HALF + dx, y),
            );
            sum += (0..3)
                .map(|c| u64::from(p.0[c].abs_diff(q.0[c])))
                .sum::<u64>();
            n += 3;
        }
    }
    sum as f64 / n.max(1) as f64
}

#[test]
fn a_photo_on_the_command_line_fits_face_a() {
    let Some(xvfb) = xvfb_or_skip("a_photo_on_the_command_line_fits_face_a") else {
        return;
    };
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("app_window_photo");
    std::fs::create_dir_all(&dir).expect("dir");
    let Some(photo) = yaleb_png(&dir) else { return };
    if !mediapipe_or_skip() {
        return;
    }
    let server = start_xvfb(&xvfb);
    let run = |args: &[&std::ffi::OsStr], png: &std::path::Path| {
        let mut command = screenshot_command(&server.display, args, png, (WIDTH, HEIGHT));
        command
            .env("XDG_STATE_HOME", dir.join("state"))
            .env_remove("MIEN_AUTOSAVE");
        let r = run_to_end(command, Duration::from_secs(240));
        assert!(
            r.status.success(),
            "mien failed\nstdout:\n{}\nstderr:\n{}",
            r.stdout,
            r.stderr
        );
        image::open(png).expect("screenshot").to_rgba8()
    };
    let plain = run(&[], &dir.join("plain.png"));
    let fitted = run(&[photo.as_os_str()], &dir.join("photo.png"));
    assert_eq!(plain.dimensions(), fitted.dimensions());
    let [pa, pb] = pane_centres(&plain);
    let [fa, fb] = pane_centres(&fitted);
    let a = face_difference(&plain, pa, &fitted, fa);
    let b = face_difference(&plain, pb, &fitted, fb);
    eprintln!("mean difference: face A {a:.2}, face B {b:.2}");
    assert!(
        a > 1.0,
        "face A looks like the default face (difference {a:.2})"
    );
    assert!(b < a / 3.0, "face B changed too (A {a:.2}, B {b:.2})");
}

/// Face A fitted to the photo in-process, saved as sessions that differ only in the normal
/// map: none, strength 0 and strength 2. Strength 0 draws exactly like no map; strength 2
/// changes face A's shading and leaves face B alone; so the viewport draws the face's map
/// at the view's strength, and sessions bring both back.
#[test]
fn a_session_draws_the_normal_map_at_its_strength() {
    use mien_app::editor::commands::{Command, Editor};
    use mien_app::editor::session::{SessionFile, write_session};
    let Some(xvfb) = xvfb_or_skip("a_session_draws_the_normal_map_at_its_strength") else {
        return;
    };
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("app_window_photo_strength");
    std::fs::create_dir_all(&dir).expect("dir");
    let Some(photo) = yaleb_png(&dir) else { return };
    if !mediapipe_or_skip() {
        return;
    }
    // The editor of the app_photo test: ict-mae, the photo applied to face A.
    let bundle = mien_app::model::find_default_bundle().expect("ict-mae");
    let text = std::fs::read_to_string(bundle.join("manifest.json")).expect("manifest");
    let m = mien_model::Manifest::parse(&text).expect("manifest");
    let info = std::sync::Arc::new(mien_app::model::ModelInfo {
        id: m.id.clone(),
        display_name: m.display_name.clone(),
        kind: m.kind.clone(),
        name: m.id.clone(),
        dir: bundle,
        space: mien_model::CodeSpace::from_manifest(&m).expect("space"),
        component_names: mien_app::model::ModelInfo::component_names_of(&m),
        presets: m.presets.clone(),
        backend: "none".into(),
        vertex_count: m.template.vertex_count,
    });
    let mut editor = Editor::default();
    editor.set_model(std::sync::Arc::clone(&info), info.space.prior_mean(), 1);
    let mut tool = mien_app::ui::photo::PhotoTool::default();
    tool.start(&editor, photo, || {}).expect("start");
    tool.wait(&mut editor, Duration::from_secs(240))
        .expect("photo");
    assert!(editor.errors.is_empty(), "{:?}", editor.errors);
    let session_at = |strength: Option<f32>| {
        let mut e = Editor::default();
        e.set_model(std::sync::Arc::clone(&info), info.space.prior_mean(), 1);
        let face = &editor.model.as_ref().expect("m").faces[0];
        e.apply(Command::SetFaceCodes {
            face: 0,
            codes: face.codes.clone(),
            label: "codes".into(),
            merge: None,
        });
        if let Some(s) = strength {
            e.apply(Command::SetFaceNormalMap {
                face: 0,
                layer: face.normal_map.clone(),
            });
            e.apply(Command::SetNormalMapView {
                enabled: true,
                strength: s,
                merge: None,
            });
        }
        let name = match strength {
            None => "none".to_owned(),
            Some(s) => format!("strength{s}"),
        };
        let path = dir.join(format!("{name}.mien.json"));
        write_session(&path, &SessionFile::from_editor(&e, None).expect("session")).expect("write");
        (path, dir.join(format!("{name}.png")))
    };
    let server = start_xvfb(&xvfb);
    let shot = |(session, png): (PathBuf, PathBuf)| {
        let mut command = screenshot_command(
            &server.display,
            &[session.as_os_str()],
            &png,
            (WIDTH, HEIGHT),
        );
        command
            .env("XDG_STATE_HOME", dir.join("state"))
            .env_remove("MIEN_AUTOSAVE");
        let r = run_to_end(command, Duration::from_secs(240));
        assert!(
            r.status.success(),
            "mien failed\nstdout:\n{}\nstderr:\n{}",
            r.stdout,
            r.stderr
        );
        image::open(&png).expect("screenshot").to_rgba8()
    };
    let none = shot(session_at(None));
    let flat = shot(session_at(Some(0.0)));
    let strong = shot(session_at(Some(2.0)));
    let [na, nb] = pane_centres(&none);
    let [fa, _] = pane_centres(&flat);
    let [sa, sb] = pane_centres(&strong);
    let flat_vs_none = face_difference(&none, na, &flat, fa);
    let strong_vs_none = face_difference(&none, na, &strong, sa);
    let b = face_difference(&none, nb, &strong, sb);
    eprintln!(
        "face A: strength 0 vs no map {flat_vs_none:.2}, strength 2 vs no map {strong_vs_none:.2}; face B {b:.2}"
    );
    assert!(
        flat_vs_none < 0.2,
        "strength 0 is not flat ({flat_vs_none:.2})"
    );
    assert!(
        strong_vs_none > 1.0,
        "strength 2 barely shows the map ({strong_vs_none:.2})"
    );
    assert!(b < 0.2, "face B changed ({b:.2})");
}
