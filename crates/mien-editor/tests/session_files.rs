//! Session files and autosave, without a window: save → load round trip (codes, locks,
//! active slot, stored codes, camera, layout), bad input (another model, a wrong length, NaN, a
//! truncated file, another format) gives a typed error and leaves the editor as it was,
//! and the autosave is written after an edit and offered again at the next start.

use std::path::PathBuf;
use std::sync::Arc;

use mien_editor::autosave::{Autosave, AutosaveOptions, previous_path, take_recovered};
use mien_editor::commands::{Command, Editor};
use mien_editor::faces::ModelInfo;
use mien_editor::faces::{FaceLayout, FacesState};
use mien_editor::session::{
    SessionError, SessionFile, is_session_path, restore_into, write_session,
};
use mien_model::{CodeFileErrorKind, CodeSpace, FactorPrior};
use mien_render::OrbitCamera;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "mien-session-test-{name}-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0)
    ));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn model(id: &str, expression_dim: usize) -> Arc<ModelInfo> {
    let space = CodeSpace::new(vec![
        FactorPrior {
            name: "identity".into(),
            mean: vec![0.0; 5],
            std: vec![1.0; 5],
        },
        FactorPrior {
            name: "expression".into(),
            mean: vec![0.25; expression_dim],
            std: vec![0.5; expression_dim],
        },
    ])
    .expect("space");
    Arc::new(ModelInfo {
        id: id.into(),
        display_name: id.into(),
        kind: "test".into(),
        name: id.into(),
        dir: PathBuf::from(format!("/nowhere/{id}")),
        space,
        component_names: Vec::new(),
        presets: Vec::new(),
        backend: "none".into(),
        vertex_count: 0,
    })
}

/// An editor on model "m1" whose two faces differ, with a lock and face B active.
fn edited_editor() -> Editor {
    let info = model("m1", 3);
    let mut editor = Editor::default();
    editor.set_model(Arc::clone(&info), info.space.prior_mean(), 1);
    let mut a = info.space.prior_mean();
    a.set_factor("identity", &[0.1, -0.2, 0.3, 1e-7, -2.5])
        .expect("set");
    a.set_factor("expression", &[1.0 / 3.0, 0.5, -0.125])
        .expect("set");
    editor.apply(Command::SetFaceCodes {
        face: 0,
        codes: a,
        label: "a".into(),
        merge: None,
    });
    editor.apply(Command::Randomize {
        face: 1,
        factor: None,
        seed: 42,
    });
    editor.apply(Command::SetLock {
        face: 1,
        factor: "identity".into(),
        locked: true,
    });
    let stored = editor.model.as_ref().expect("model").faces[0].codes.clone();
    editor.apply(Command::StoreCode {
        name: "stored 1 (A)".into(),
        codes: stored,
    });
    editor.apply(Command::SetLayout(FaceLayout::Overlay));
    editor.apply(Command::SetShowDifference(true));
    editor.apply(Command::SetActiveFace(1));
    assert!(editor.errors.is_empty(), "{:?}", editor.errors);
    editor
}

fn state(editor: &Editor) -> FacesState {
    editor.model.as_ref().expect("model").state()
}

fn camera() -> OrbitCamera {
    OrbitCamera {
        target: glam::Vec3::new(1.5, -20.25, 3.0),
        distance: 432.5,
        yaw: 0.3,
        pitch: -0.2,
        fov_y: 35f32.to_radians(),
    }
}

#[test]
fn save_then_load_gives_the_same_faces_camera_and_view() {
    let dir = scratch("roundtrip");
    let path = dir.join("work.mien.json");
    assert!(is_session_path(&path));
    let editor = edited_editor();
    let session = SessionFile::from_editor(&editor, Some(&camera())).expect("session");
    write_session(&path, &session).expect("write");

    let read = SessionFile::read(&path).expect("read");
    assert_eq!(read.model, "m1");
    let info = editor.model.as_ref().expect("m").info.clone();
    let valid = read.validate(&info, 2).expect("valid");
    assert_eq!(
        valid.faces,
        state(&editor),
        "codes (bit-exact), locks, active slot, stored codes"
    );
    assert_eq!(valid.faces.stored.len(), 1);
    assert_eq!(valid.faces.stored[0].name, "stored 1 (A)");
    let cam = valid.camera.expect("camera");
    assert_eq!(cam.target, camera().target);
    assert_eq!(cam.distance, camera().distance);
    assert_eq!((cam.yaw, cam.pitch), (camera().yaw, camera().pitch));
    assert!((cam.fov_y - camera().fov_y).abs() < 1e-6);
    assert_eq!(valid.layout, Some(FaceLayout::Overlay));
    assert_eq!(valid.show_difference, Some(true));

    // Into a fresh editor on the same model: one undoable step.
    let mut fresh = Editor::default();
    fresh.set_model(Arc::clone(&info), info.space.prior_mean(), 7);
    let before = state(&fresh);
    let (_, effects) = restore_into(&mut fresh, &read, "open session").expect("restore");
    assert_eq!(effects.len(), 2, "both faces are decoded");
    assert_eq!(state(&fresh), state(&editor));
    assert_eq!(fresh.view.layout, FaceLayout::Overlay);
    fresh.undo();
    assert_eq!(state(&fresh), before);
    let _ = std::fs::remove_dir_all(dir);
}

/// Applies session text to an edited editor; checks the error and that nothing changed.
fn refused(text: &str) -> SessionError {
    let mut editor = edited_editor();
    let before = state(&editor);
    let view = editor.view.clone();
    let can_undo = editor.undo_label();
    let err = SessionFile::parse(text)
        .and_then(|file| restore_into(&mut editor, &file, "open session").map(|_| ()))
        .expect_err("must be refused");
    assert_eq!(state(&editor), before, "the current faces are kept");
    assert_eq!(editor.view, view);
    assert_eq!(editor.undo_label(), can_undo);
    err
}

fn good_text() -> String {
    let editor = edited_editor();
    SessionFile::from_editor(&editor, Some(&camera()))
        .expect("session")
        .to_json()
        .expect("json")
}

#[test]
fn a_session_of_another_model_is_refused() {
    let other = model("m2", 3);
    let mut e = Editor::default();
    e.set_model(Arc::clone(&other), other.space.prior_mean(), 3);
    let text = SessionFile::from_editor(&e, None)
        .expect("s")
        .to_json()
        .expect("json");
    let err = refused(&text);
    assert!(
        matches!(&err, SessionError::OtherModel { session_model, open_model }
            if session_model == "m2" && open_model == "m1"),
        "{err:?}"
    );
    assert!(err.to_string().contains("m2"), "{err}");
}

#[test]
fn a_code_of_the_wrong_length_is_refused() {
    // Same id, but the saving model had 4 expression dimensions.
    let wide = model("m1", 4);
    let mut e = Editor::default();
    e.set_model(Arc::clone(&wide), wide.space.prior_mean(), 3);
    let text = SessionFile::from_editor(&e, None)
        .expect("s")
        .to_json()
        .expect("json");
    let err = refused(&text);
    match &err {
        SessionError::Codes { face, source } => {
            assert_eq!(face, "A");
            let kind: &CodeFileErrorKind = &source.kind;
            assert!(
                matches!(kind, CodeFileErrorKind::Length { factor, expected: 3, got: 4 }
                    if factor == "expression"),
                "{source:?}"
            );
        }
        other => panic!("expected a length error, got {other:?}"),
    }
}

#[test]
fn storing_a_code_is_undoable_and_a_bad_stored_code_is_refused() {
    let mut editor = edited_editor();
    let n = state(&editor).stored.len();
    let codes = state(&editor).codes[1].clone();
    editor.apply(Command::StoreCode {
        name: "extra".into(),
        codes,
    });
    assert_eq!(state(&editor).stored.len(), n + 1);
    editor.undo();
    assert_eq!(
        state(&editor).stored.len(),
        n,
        "undo removes the stored code"
    );

    // A stored code of the wrong length in an otherwise good session.
    let mut json: serde_json::Value = serde_json::from_str(&good_text()).expect("json");
    json["stored"][0]["codes"]["codes"]["expression"] = serde_json::json!([0.0, 0.0]);
    let err = refused(&json.to_string());
    match &err {
        SessionError::StoredCode { name, source } => {
            assert_eq!(name, "stored 1 (A)");
            assert!(
                matches!(&source.kind, CodeFileErrorKind::Length { factor, expected: 3, got: 2 }
                    if factor == "expression"),
                "{source:?}"
            );
        }
        other => panic!("expected a stored-code error, got {other:?}"),
    }
    assert!(err.to_string().contains("stored code"), "{err}");

    // Sessions written before stored codes existed still open.
    let mut old: serde_json::Value = serde_json::from_str(&good_text()).expect("json");
    old.as_object_mut().expect("object").remove("stored");
    let file = SessionFile::parse(&old.to_string()).expect("old session parses");
    let info = editor.model.as_ref().expect("m").info.clone();
    assert!(
        file.validate(&info, 2)
            .expect("valid")
            .faces
            .stored
            .is_empty()
    );
}

#[test]
fn nan_values_are_refused_with_factor_and_index() {
    let text = good_text();
    let mut json: serde_json::Value = serde_json::from_str(&text).expect("json");
    // What serde writes for a NaN (null), and the string form.
    for (face, value) in [(0usize, serde_json::Value::Null), (1, "NaN".into())] {
        let mut bad = json.clone();
        bad["faces"][face]["codes"]["codes"]["expression"][2] = value;
        let err = refused(&bad.to_string());
        match &err {
            SessionError::Codes { source, .. } => {
                let kind: &CodeFileErrorKind = &source.kind;
                assert!(
                    matches!(kind, CodeFileErrorKind::NonFinite { factor, index: 2, .. }
                        if factor == "expression"),
                    "{source:?}"
                );
            }
            other => panic!("expected a NaN error, got {other:?}"),
        }
    }
    // A bare NaN (not JSON) is a syntax error that says so.
    json["faces"][0]["codes"]["codes"]["expression"][0] = 12345.5.into();
    let bare = json.to_string().replace("12345.5", "NaN");
    let err = refused(&bare);
    assert!(matches!(err, SessionError::Syntax(_)), "{err:?}");
    assert!(err.to_string().contains("NaN"), "{err}");
}

#[test]
fn truncated_or_foreign_files_are_refused() {
    let text = good_text();
    for cut in [0, 1, text.len() / 3, text.len() - 2] {
        let err = refused(&text[..cut]);
        assert!(matches!(err, SessionError::Syntax(_)), "cut {cut}: {err:?}");
    }
    assert!(
        refused(&text[..text.len() / 2])
            .to_string()
            .contains("truncated")
    );
    let err = refused(&text.replace("mien-session", "mien-other"));
    assert!(matches!(err, SessionError::Format(_)), "{err:?}");
    let err = refused(r#"{"format": "mien-codes"}"#);
    assert!(matches!(err, SessionError::Syntax(_)), "{err:?}");
    // A locked factor the model does not have.
    let err = refused(&text.replace("\"identity\"\n", "\"jaw\"\n"));
    assert!(
        matches!(
            err,
            SessionError::Factors { .. } | SessionError::Codes { .. }
        ),
        "{err:?}"
    );
    // Missing file.
    let err = SessionFile::read(&std::env::temp_dir().join("mien-no-such.mien.json"))
        .expect_err("missing");
    assert!(matches!(err, SessionError::Io { .. }), "{err:?}");
}

#[test]
fn autosave_is_written_after_an_edit_and_offered_at_the_next_start() {
    let dir = scratch("autosave");
    let path = dir.join("state").join("autosave.mien.json");
    let mut editor = edited_editor();
    {
        let mut autosave = Autosave::new(&AutosaveOptions {
            path: Some(path.clone()),
        });
        autosave.mark_saved(&editor);
        assert!(!autosave.update(&editor, None), "nothing changed yet");
        autosave.flush();
        assert!(!path.exists());

        // One edit → one write.
        editor.apply(Command::SetLock {
            face: 0,
            factor: "expression".into(),
            locked: true,
        });
        assert!(autosave.update(&editor, Some(&camera())));
        autosave.flush();
        let saved = SessionFile::read(&path).expect("autosave parses");
        let info = editor.model.as_ref().expect("m").info.clone();
        assert_eq!(
            saved.validate(&info, 2).expect("valid").faces,
            state(&editor)
        );

        // Every further edit replaces it (the latest state wins).
        editor.apply(Command::Randomize {
            face: 0,
            factor: Some("identity".into()),
            seed: 5,
        });
        autosave.update(&editor, None);
        autosave.flush();
        let saved = SessionFile::read(&path).expect("autosave parses");
        assert_eq!(
            saved.validate(&info, 2).expect("valid").faces,
            state(&editor)
        );
        assert!(autosave.poll_errors().is_empty());
        // No temporary files are left next to it.
        let names: Vec<String> = std::fs::read_dir(path.parent().expect("parent"))
            .expect("dir")
            .filter_map(Result::ok)
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec!["autosave.mien.json".to_owned()]);
        // The app is "killed" here: the autosave is dropped without `remove`.
    }

    // Next start: the file is moved aside and offered.
    let recovered = take_recovered(&path).expect("take").expect("offered");
    assert_eq!(recovered.path, previous_path(&path));
    assert!(!path.exists());
    let info = editor.model.as_ref().expect("m").info.clone();
    assert_eq!(
        recovered.session.validate(&info, 2).expect("valid").faces,
        state(&editor)
    );

    // A clean exit removes the autosave: nothing is offered next time.
    let mut autosave = Autosave::new(&AutosaveOptions {
        path: Some(path.clone()),
    });
    editor.apply(Command::ToggleWireframe);
    autosave.update(&editor, None);
    autosave.remove();
    assert!(!path.exists());
    std::fs::remove_file(previous_path(&path)).expect("discard");
    assert!(take_recovered(&path).expect("take").is_none());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn codes_far_from_the_prior_are_refused_like_a_nan() {
    // 1e30 in a session (hand-edited or corrupt) would put vertices at 1e30 mm.
    let text = good_text();
    let json: serde_json::Value = serde_json::from_str(&text).expect("json");
    for value in [1e30, -1e30, 0.25 + 0.5 * 1000.5] {
        let mut bad = json.clone();
        bad["faces"][1]["codes"]["codes"]["expression"][1] = value.into();
        let err = refused(&bad.to_string());
        match &err {
            SessionError::Codes { source, .. } => assert!(
                matches!(&source.kind, CodeFileErrorKind::FarFromPrior { factor, index: 1, .. }
                    if factor == "expression"),
                "{source:?}"
            ),
            other => panic!("expected a far-from-prior error, got {other:?}"),
        }
        assert!(err.to_string().contains("expression[1]"), "{err}");
        assert!(err.to_string().contains("standard deviations"), "{err}");
    }
    // Far out but inside the bound (999σ) is kept.
    let mut far = json.clone();
    far["faces"][1]["codes"]["codes"]["expression"][1] = (0.25 + 0.5 * 999.0).into();
    let mut editor = edited_editor();
    let file = SessionFile::parse(&far.to_string()).expect("parses");
    restore_into(&mut editor, &file, "open session").expect("999 sigma is accepted");
}
