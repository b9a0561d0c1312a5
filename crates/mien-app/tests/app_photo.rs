//! The Photo tool as the app drives it, without a window: opening a face photo (a Yale B
//! crop) with the ict-mae model open runs the photo job off the UI thread, puts the fitted
//! codes and the baked normal map into the active face as one undo step, keeps the result
//! for the Photo section, and undo removes both. A file that is not a photo is an error in
//! the notices and the open work is kept. Skips with a note where the Yale B crops
//! (`../shared/data/yaleb-cropped`, `MIEN_YALEB_DIR`) or the MediaPipe models are missing.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use mien_app::editor::commands::{Command, Editor, Effect};
use mien_app::model::{ModelInfo, find_default_bundle};
use mien_app::ui::photo::PhotoTool;
use mien_model::{CodeSpace, Manifest};

mod common;
use common::{mediapipe_or_skip, yaleb_png};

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
