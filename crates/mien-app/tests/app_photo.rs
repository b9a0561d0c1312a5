//! The Photo tool as the app drives it, without a window: opening a face photo (a Yale B
//! crop) with the ict-mae model open runs the photo job off the UI thread, puts the fitted
//! codes and the baked normal map into the active face as one undo step, keeps the result
//! for the Photo section, and undo removes both. A file that is not a photo is an error in
//! the notices and the open work is kept. Skips with a note where the Yale B crops
//! (`../shared/data/yaleb-cropped`, `MIEN_YALEB_DIR`) or the MediaPipe models are missing.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use mien_app::editor::commands::{Command, Editor, Effect};
use mien_app::model::{ModelInfo, find_default_bundle};
use mien_app::ui::photo::PhotoTool;
use mien_model::{CodeSpace, Manifest};

const TIMEOUT: Duration = Duration::from_secs(300);

fn ict_mae_editor() -> Editor {
    let dir = find_default_bundle().expect("assets/models/ict-mae");
    let text = std::fs::read_to_string(dir.join("manifest.json")).expect("manifest");
    let m = Manifest::parse(&text).expect("parse");
    let info = Arc::new(ModelInfo {
        id: m.id.clone(),
        display_name: m.display_name.clone(),
        kind: m.kind.clone(),
        name: m.id.clone(),
        dir,
        space: CodeSpace::from_manifest(&m).expect("space"),
        component_names: ModelInfo::component_names_of(&m),
        presets: m.presets.clone(),
        backend: "none".into(),
        vertex_count: m.template.vertex_count,
    });
    let mut editor = Editor::default();
    editor.set_model(Arc::clone(&info), info.space.prior_mean(), 1);
    editor
}

/// The frontal Yale B crop of subject 01 as a PNG in `dir`, or `None` with a note.
fn yaleb_png(dir: &Path) -> Option<PathBuf> {
    let root = std::env::var_os("MIEN_YALEB_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| mien_tests::repo_root().join("../shared/data/yaleb-cropped"));
    let pgm = root.join("yaleB01/yaleB01_P00A+000E+00.pgm");
    let Ok(bytes) = std::fs::read(&pgm) else {
        eprintln!(
            "SKIPPED: no Yale B crop at {} (set MIEN_YALEB_DIR)",
            pgm.display()
        );
        return None;
    };
    // Binary PGM: "P5 <w> <h> 255", one whitespace, then the pixels.
    let mut fields = Vec::new();
    let mut i = 0;
    while fields.len() < 4 {
        while bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        let start = i;
        while !bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        fields.push(String::from_utf8_lossy(&bytes[start..i]).into_owned());
    }
    assert_eq!(fields[0], "P5");
    let (w, h): (u32, u32) = (fields[1].parse().expect("w"), fields[2].parse().expect("h"));
    let pixels = bytes[i + 1..i + 1 + (w * h) as usize].to_vec();
    let path = dir.join("portrait.png");
    image::GrayImage::from_raw(w, h, pixels)
        .expect("pixels")
        .save(&path)
        .expect("png");
    Some(path)
}

fn mediapipe_or_skip() -> bool {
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

#[test]
fn opening_a_photo_fits_the_active_face_and_undo_removes_codes_and_map() {
    let dir = mien_tests::scratch!("photo");
    let Some(photo) = yaleb_png(&dir) else { return };
    if !mediapipe_or_skip() {
        return;
    }
    let mut editor = ict_mae_editor();
    editor.apply(Command::SetActiveFace(1));
    let before = editor.model.as_ref().expect("m").faces[1].codes.clone();
    let mut tool = PhotoTool::default();
    tool.start(&editor, photo.clone(), || {}).expect("starts");
    assert!(
        tool.busy_label()
            .is_some_and(|l| l.contains("portrait.png"))
    );
    // A second photo while one runs is refused.
    assert!(tool.start(&editor, photo.clone(), || {}).is_err());
    let effects = tool.wait(&mut editor, TIMEOUT).expect("finishes");
    assert!(editor.errors.is_empty(), "{:?}", editor.errors);
    assert!(
        effects
            .iter()
            .any(|e| matches!(e, Effect::DecodeFace { face: 1, .. })),
        "face B is decoded again: {effects:?}"
    );
    let face = &editor.model.as_ref().expect("m").faces[1];
    assert_ne!(face.codes, before, "the fitted codes");
    let layer = face.normal_map.clone().expect("a normal map on face B");
    assert!(layer.coverage() > 0.02, "coverage {}", layer.coverage());
    assert!(
        editor.model.as_ref().expect("m").faces[0]
            .normal_map
            .is_none(),
        "face A untouched"
    );
    assert_eq!(
        editor.undo_label().as_deref(),
        Some("fit face B to portrait.png")
    );
    let notice = editor.notice.clone().unwrap_or_default();
    assert!(
        notice.contains("portrait.png") && notice.contains("RMS"),
        "{notice}"
    );
    let last = tool.last.as_ref().expect("kept for the Photo section");
    assert_eq!(last.face.normals.face.landmarks.points.len(), 468);
    // An edit is exported with the map while the view draws it.
    let (exported, scale) = editor.export_normal_map().expect("exported");
    assert!(Arc::ptr_eq(&exported, &layer));
    assert_eq!(scale, 1.0);

    // One undo removes codes and map.
    editor.undo();
    let face = &editor.model.as_ref().expect("m").faces[1];
    assert_eq!(face.codes, before);
    assert!(face.normal_map.is_none());
    assert!(editor.export_normal_map().is_none());

    // A second photo reuses the estimator; a file that is not an image is a notice and
    // the work is kept.
    let not_a_photo = dir.join("notes.png");
    std::fs::write(&not_a_photo, b"not an image").expect("write");
    let revision = editor.revision;
    tool.start(&editor, not_a_photo, || {}).expect("starts");
    tool.wait(&mut editor, TIMEOUT).expect("finishes");
    assert_eq!(editor.errors.len(), 1, "{:?}", editor.errors);
    let message = editor.errors[0].message();
    assert!(
        message.contains("notes.png") && message.contains("open work is kept"),
        "{message}"
    );
    assert_eq!(editor.revision, revision, "nothing changed");
    assert!(tool.last.is_some(), "the previous result stays");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_photo_without_a_model_is_refused() {
    let mut tool = PhotoTool::default();
    let err = tool
        .start(&Editor::default(), PathBuf::from("face.jpg"), || {})
        .expect_err("no model");
    assert!(format!("{err:#}").contains("no model is open"), "{err:#}");
    assert!(tool.job.is_none());
}
