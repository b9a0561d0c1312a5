//! The model side of the editor: set-code commands with undo/redo (no bundle needed) and
//! the model worker decoding the shipped default bundle (needs ONNX Runtime).

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use mien_app::editor::commands::{Command, Editor, Effect};
use mien_app::model::{ModelEvent, ModelInfo, ModelOptions, ModelWorker, find_default_bundle};
use mien_model::{CodeSpace, FactorPrior};

fn small_model() -> Arc<ModelInfo> {
    let space = CodeSpace::new(vec![
        FactorPrior {
            name: "identity".into(),
            mean: vec![0.0; 4],
            std: vec![1.0; 4],
        },
        FactorPrior {
            name: "expression".into(),
            mean: vec![0.5; 3],
            std: vec![2.0; 3],
        },
    ])
    .expect("code space");
    Arc::new(ModelInfo {
        id: "test".into(),
        display_name: "test".into(),
        kind: "test".into(),
        name: "test".into(),
        dir: PathBuf::from("/nowhere"),
        space,
        component_names: Vec::new(),
        presets: Vec::new(),
        backend: "none".into(),
        vertex_count: 0,
    })
}

fn editor_with_model() -> Editor {
    let info = small_model();
    let codes = info.space.prior_mean();
    let mut editor = Editor::default();
    editor.set_model(info, codes, 0);
    editor
}

fn codes_of(editor: &Editor) -> mien_model::Codes {
    editor.model.as_ref().expect("model").active_codes().clone()
}

#[test]
fn set_codes_then_undo_restores_the_codes() {
    let mut editor = editor_with_model();
    let original = codes_of(&editor);
    let mut changed = original.clone();
    changed.set_component("expression", 1, 3.25).expect("set");

    let effects = editor.apply(Command::SetCodes {
        codes: changed.clone(),
        label: "expression 1".into(),
        merge: None,
    });
    assert!(matches!(&effects[..], [Effect::DecodeFace { codes: c, .. }] if *c == changed));
    assert_eq!(codes_of(&editor), changed);
    assert!(editor.can_undo());

    let effects = editor.undo();
    assert!(matches!(&effects[..], [Effect::DecodeFace { codes: c, .. }] if *c == original));
    assert_eq!(codes_of(&editor), original);

    editor.redo();
    assert_eq!(codes_of(&editor), changed);
}

#[test]
fn one_slider_drag_is_one_undo_step() {
    let mut editor = editor_with_model();
    let original = codes_of(&editor);
    for v in [0.1_f32, 0.2, 0.3] {
        let mut c = codes_of(&editor);
        c.set_component("identity", 0, v).expect("set");
        editor.apply(Command::SetCodes {
            codes: c,
            label: "identity 0".into(),
            merge: Some("identity/0".into()),
        });
    }
    editor.end_merge();
    assert_eq!(codes_of(&editor).values()[0][0], 0.3);
    editor.undo();
    assert_eq!(codes_of(&editor), original);
    assert!(!editor.can_undo());
}

#[test]
fn unchanged_codes_record_nothing() {
    let mut editor = editor_with_model();
    let same = codes_of(&editor);
    let effects = editor.apply(Command::SetCodes {
        codes: same,
        label: "noop".into(),
        merge: None,
    });
    assert!(effects.is_empty());
    assert!(!editor.can_undo());
}

#[test]
fn set_codes_without_a_model_reports_an_error() {
    let info = small_model();
    let mut editor = Editor::default();
    let effects = editor.apply(Command::SetCodes {
        codes: info.space.prior_mean(),
        label: "x".into(),
        merge: None,
    });
    assert!(effects.is_empty());
    assert_eq!(editor.errors.len(), 1);
}

#[test]
fn worker_decodes_the_mean_face_of_the_default_bundle() {
    if let Err(e) = mien_model::init_onnx_runtime() {
        eprintln!("SKIPPED: ONNX Runtime not found (run scripts/setup.sh): {e}");
        return;
    }
    let Some(dir) = find_default_bundle() else {
        panic!("assets/models/ict-mae not found from the test's directories");
    };
    let mut worker = ModelWorker::spawn(dir, ModelOptions::default(), || {}).expect("spawn");
    let timeout = Duration::from_secs(120);
    let (info, entry, codes) = match worker.wait(timeout).expect("open event") {
        ModelEvent::Opened { info, entry, codes } => (info, entry, codes),
        ModelEvent::OpenFailed(e) => panic!("bundle failed to open: {e:#}"),
        other => panic!("unexpected event {other:?}"),
    };
    assert_eq!(info.vertex_count, 9409);
    assert_eq!(info.backend, "ONNX Runtime");
    assert_eq!(entry.mesh.vertex_count(), 9409);
    assert!(entry.mesh.uvs.is_some(), "template UVs kept");
    assert!(entry.mesh.normals.is_some(), "normals recomputed");

    // Two requests in a row: the answer for the newest must come.
    let mut shifted = codes.clone();
    shifted.set_component("expression", 0, 1.0).expect("set");
    worker.request(shifted).expect("request");
    let newest = worker.request(codes).expect("request");
    let (positions, normals) = loop {
        match worker.wait(timeout).expect("decode event") {
            ModelEvent::Decoded {
                generation,
                positions,
                normals,
                ..
            } if generation == newest => break (positions, normals),
            ModelEvent::Decoded { .. } => continue,
            ModelEvent::DecodeFailed { error, .. } => panic!("decode failed: {error:#}"),
            other => panic!("unexpected event {other:?}"),
        }
    };
    assert_eq!(positions.len(), 9409);
    assert_eq!(normals.len(), 9409);
    assert!(positions.iter().all(|p| p.is_finite()));
    let (lo, hi) = positions.iter().fold(
        (glam::Vec3::splat(f32::MAX), glam::Vec3::splat(f32::MIN)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let diagonal = (hi - lo).length();
    assert!(
        (150.0..=400.0).contains(&diagonal),
        "bounding-box diagonal {diagonal} mm is not face-sized"
    );
    // The mean face decoded at open matches a later decode of the same codes.
    let max_diff = positions
        .iter()
        .zip(&entry.mesh.positions)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0_f32, f32::max);
    assert!(max_diff < 1e-3, "mean face differs by {max_diff} mm");

    // Handed-back vectors are reused for the next result.
    let capacity_ptr = positions.as_ptr();
    worker.recycle(positions, normals);
    let mut smile = info.space.prior_mean();
    let happy = info
        .presets
        .iter()
        .find(|p| p.name == "happiness")
        .expect("happiness preset");
    smile.apply_preset(happy, 1.0).expect("preset");
    let generation = worker.request(smile).expect("request");
    match worker.wait(timeout).expect("decode event") {
        ModelEvent::Decoded {
            generation: g,
            positions: p,
            ..
        } => {
            assert_eq!(g, generation);
            assert_eq!(p.as_ptr(), capacity_ptr, "recycled buffer reused");
            let moved = p
                .iter()
                .zip(&entry.mesh.positions)
                .map(|(a, b)| (*a - *b).length())
                .fold(0.0_f32, f32::max);
            assert!(moved > 1.0, "a smile moves vertices (max {moved} mm)");
        }
        other => panic!("unexpected event {other:?}"),
    }
}

#[test]
fn worker_reports_a_broken_bundle() {
    let dir = std::env::temp_dir().join(format!("mien-app-broken-bundle-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    std::fs::write(dir.join("manifest.json"), "{ not json").expect("write");
    let options = ModelOptions {
        onnx_runtime: false,
        ..ModelOptions::default()
    };
    let worker = ModelWorker::spawn(dir.clone(), options, || {}).expect("spawn");
    match worker.wait(Duration::from_secs(60)).expect("event") {
        ModelEvent::OpenFailed(e) => {
            let text = format!("{e:#}");
            assert!(text.contains("manifest.json"), "names the file: {text}");
        }
        other => panic!("expected OpenFailed, got {other:?}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}
