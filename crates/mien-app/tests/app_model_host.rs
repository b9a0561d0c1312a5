//! The model host on the shipped ict-mae bundle (native decoder, no window, no ONNX
//! Runtime needed): both face slots decode, the difference heatmap follows the codes,
//! switching to a broken bundle keeps the current model and faces, and the in-app
//! export writes a GLB rig and an OBJ (or a clear error, writing nothing).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mien_app::editor::commands::{Command, Editor, Effect};
use mien_app::editor::export::{ExportKind, ExportRequest, run_export};
use mien_app::model::host::{AfterOpen, HostEvent, ModelHost};
use mien_app::model::{ModelOptions, find_default_bundle};

const TIMEOUT: Duration = Duration::from_secs(120);

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mien-host-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn native() -> ModelOptions {
    ModelOptions {
        onnx_runtime: false,
        ..ModelOptions::default()
    }
}

fn run(host: &mut ModelHost, effects: Vec<Effect>) {
    for e in effects {
        if let Effect::DecodeFace { face, codes } = e {
            host.request(face, codes).expect("request");
        }
    }
}

/// Polls until `done` holds, running the effects of opened models; returns the events.
fn poll_until(
    host: &mut ModelHost,
    editor: &mut Editor,
    done: impl Fn(&ModelHost, &Editor, &[HostEvent]) -> bool,
) -> Vec<HostEvent> {
    let start = Instant::now();
    let mut all = Vec::new();
    loop {
        for event in host.poll(editor) {
            if let HostEvent::Opened { effects, .. } = &event {
                run(host, effects.clone());
            }
            all.push(event);
        }
        if done(host, editor, &all) {
            return all;
        }
        assert!(start.elapsed() < TIMEOUT, "timed out; events: {all:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn open_ict_mae() -> (ModelHost, Editor, PathBuf) {
    let dir = find_default_bundle().expect("assets/models/ict-mae");
    let mut host = ModelHost::new(native(), || {});
    let mut editor = Editor::default();
    host.open(&dir, AfterOpen::Nothing).expect("spawn");
    poll_until(&mut host, &mut editor, |h, e, _| {
        e.model.is_some() && h.settled() && h.frame(1).is_some()
    });
    (host, editor, dir)
}

/// A copy of the bundle (hard links, or copies) without `missing`.
fn broken_copy(bundle: &Path, missing: &str, into: &Path) -> PathBuf {
    let dir = into.join("broken-bundle");
    std::fs::create_dir_all(&dir).expect("dir");
    for entry in std::fs::read_dir(bundle).expect("read bundle") {
        let entry = entry.expect("entry");
        let name = entry.file_name();
        if name.to_string_lossy() == missing {
            continue;
        }
        let to = dir.join(&name);
        if std::fs::hard_link(entry.path(), &to).is_err() {
            std::fs::copy(entry.path(), &to).expect("copy");
        }
    }
    dir
}

#[test]
fn both_faces_decode_and_the_difference_follows_the_codes() {
    let (mut host, mut editor, _) = open_ict_mae();
    let n = editor.model.as_ref().expect("m").info.vertex_count;
    assert_eq!(host.frame(0).map(|f| f.positions.len()), Some(n));
    host.update_difference();
    let d = host.current_difference().expect("difference").clone();
    assert_eq!(d.values.len(), n);
    assert!(d.max_mm < 1e-4, "two mean faces are equal: {}", d.max_mm);

    let effects = editor.apply(Command::ApplyPreset {
        face: 1,
        preset: "surprise".into(),
        intensity: 1.0,
        merge: None,
    });
    run(&mut host, effects);
    let before = d.version;
    poll_until(&mut host, &mut editor, |h, _, _| {
        h.settled() && h.frame(1).is_some_and(|f| f.generation > 2)
    });
    host.update_difference();
    let d = host.current_difference().expect("difference");
    assert_ne!(d.version, before);
    assert!(
        d.max_mm > 2.0,
        "a surprised face differs by mm: {}",
        d.max_mm
    );
    assert!(d.mean_mm < d.max_mm);
    assert!(d.values.iter().all(|v| v.is_finite() && *v >= 0.0));
    assert_eq!(d.range.min, 0.0);
    assert!((d.range.max - d.max_mm).abs() < 1e-6);
}

#[test]
fn a_bundle_missing_a_file_keeps_the_current_model_and_faces() {
    let (mut host, mut editor, dir) = open_ict_mae();
    let effects = editor.apply(Command::ApplyPreset {
        face: 0,
        preset: "happiness".into(),
        intensity: 0.5,
        merge: None,
    });
    run(&mut host, effects);
    let before = editor.model.as_ref().expect("m").state();
    let model_dir = editor.model.as_ref().expect("m").info.dir.clone();
    let tmp = scratch("broken");
    let broken = broken_copy(&dir, "template.obj", &tmp);
    host.open(&broken, AfterOpen::Nothing).expect("spawn");
    let events = poll_until(&mut host, &mut editor, |_, _, ev| {
        ev.iter().any(|e| matches!(e, HostEvent::OpenFailed { .. }))
    });
    let message = events
        .iter()
        .find_map(|e| match e {
            HostEvent::OpenFailed { error, .. } => Some(format!("{error:#}")),
            _ => None,
        })
        .expect("failure");
    assert!(
        message.contains("template.obj"),
        "names the file: {message}"
    );
    let model = editor.model.as_ref().expect("still a model");
    assert_eq!(model.info.dir, model_dir);
    assert_eq!(model.state(), before);
    assert!(host.opening().is_none());
    // The current model still evaluates.
    let effects = editor.apply(Command::Randomize {
        face: 1,
        factor: Some("identity".into()),
        seed: 9,
    });
    run(&mut host, effects);
    poll_until(&mut host, &mut editor, |h, _, _| h.settled());
    let _ = std::fs::remove_dir_all(tmp);
}

#[test]
fn switching_bundles_installs_the_new_model_and_restores_a_session() {
    let (mut host, mut editor, dir) = open_ict_mae();
    let effects = editor.apply(Command::ApplyPreset {
        face: 0,
        preset: "anger".into(),
        intensity: 1.0,
        merge: None,
    });
    run(&mut host, effects);
    editor.apply(Command::ToggleWireframe);
    // A second bundle: the same files under another id.
    let tmp = scratch("switch");
    let other = broken_copy(&dir, "manifest.json", &tmp);
    let text = std::fs::read_to_string(dir.join("manifest.json")).expect("manifest");
    std::fs::write(
        other.join("manifest.json"),
        text.replacen("\"id\": \"ict-mae\"", "\"id\": \"ict-mae-copy\"", 1),
    )
    .expect("write manifest");
    // Faces of the session to restore once it has opened.
    let mut state = editor.model.as_ref().expect("m").state();
    state.active = 1;
    host.open(
        &other,
        AfterOpen::Restore {
            faces: Box::new(state.clone()),
            label: "open session".into(),
        },
    )
    .expect("spawn");
    assert_eq!(host.opening(), Some(other.as_path()));
    let events = poll_until(&mut host, &mut editor, |h, e, _| {
        e.model
            .as_ref()
            .is_some_and(|m| m.info.id == "ict-mae-copy")
            && h.settled()
    });
    assert!(
        events
            .iter()
            .any(|e| matches!(e, HostEvent::Opened { restored: true, .. }))
    );
    let model = editor.model.as_ref().expect("m");
    assert_eq!(model.info.dir, other);
    assert_eq!(model.active, 1);
    assert_eq!(model.faces[0].codes.values(), state.codes[0].values());
    // The primary mesh shows the new model.
    assert!(editor.primary_is_model());
    // Undo: the session step, then the wireframe step; the old model's steps are gone.
    editor.undo();
    assert_eq!(
        editor.model.as_ref().expect("m").faces[0].codes,
        editor.model.as_ref().expect("m").info.space.prior_mean()
    );
    editor.undo();
    assert!(!editor.view.wireframe);
    assert!(!editor.can_undo());
    let _ = std::fs::remove_dir_all(tmp);
}

#[test]
fn export_writes_a_glb_rig_and_an_obj_or_a_clear_error() {
    let dir = find_default_bundle().expect("bundle");
    let text = std::fs::read_to_string(dir.join("manifest.json")).expect("manifest");
    let m = mien_model::Manifest::parse(&text).expect("parse");
    let space = mien_model::CodeSpace::from_manifest(&m).expect("space");
    let tmp = scratch("export");
    let mut codes = space.prior_mean();
    codes
        .set_component("identity", 0, space.factors()[0].std[0])
        .expect("set");
    let request = |kind: ExportKind, path: PathBuf, bundle_dir: PathBuf| ExportRequest {
        kind,
        path,
        bundle_dir,
        codes: codes.clone(),
        onnx_runtime: false,
        bake: mien_rig::BakeOptions::default(),
        detail: None,
        normal_map: None,
    };
    let glb = tmp.join("face.glb");
    let summary = run_export(&request(ExportKind::Glb, glb.clone(), dir.clone())).expect("glb");
    assert_eq!(summary.paths, vec![glb.clone()]);
    assert!(
        summary.targets > 10,
        "one target per preset: {}",
        summary.targets
    );
    let bytes = std::fs::read(&glb).expect("read glb");
    assert_eq!(&bytes[..4], b"glTF");
    assert!(summary.describe().contains("face.glb"));

    let obj = tmp.join("face.obj");
    let summary = run_export(&request(ExportKind::Obj, obj.clone(), dir.clone())).expect("obj");
    assert_eq!(summary.paths.first(), Some(&obj));
    let text = std::fs::read_to_string(&obj).expect("read obj");
    assert!(text.lines().filter(|l| l.starts_with("v ")).count() > 9000);

    // A broken bundle: a clear error and no file.
    let broken = broken_copy(&dir, "multilinear.bin", &tmp);
    let out = tmp.join("broken.glb");
    let err = run_export(&request(ExportKind::Glb, out.clone(), broken)).expect_err("broken");
    let message = format!("{err:#}");
    assert!(message.contains("multilinear.bin"), "{message}");
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(tmp);
}

/// Runs decode effects with each face's detail layer, as the app does.
fn run_with_details(host: &mut ModelHost, editor: &Editor, effects: Vec<Effect>) {
    for e in effects {
        if let Effect::DecodeFace { face, codes } = e {
            let detail = editor
                .model
                .as_ref()
                .and_then(|m| m.face(face))
                .and_then(|f| f.detail.clone());
            host.request_with_detail(face, codes, detail)
                .expect("request");
        }
    }
}

/// Face A minus face B, projected on B's normals, against the detail layer: max error, mm.
fn detail_error(host: &ModelHost, displacement: &[f32]) -> f32 {
    let (a, b) = (host.frame(0).expect("A"), host.frame(1).expect("B"));
    a.positions
        .iter()
        .zip(&b.positions)
        .zip(&b.normals)
        .zip(displacement)
        .map(|(((pa, pb), n), d)| ((*pa - *pb) - *n * *d).length())
        .fold(0.0f32, f32::max)
}

#[test]
fn a_detail_layer_rides_on_every_expression_edit() {
    let (mut host, mut editor, _) = open_ict_mae();
    let n = editor.model.as_ref().expect("m").info.vertex_count;
    // A smooth bump pattern of up to 0.8 mm, like a registration's refinement.
    let displacement: Vec<f32> = (0..n).map(|i| 0.8 * ((i as f32) * 0.01).sin()).collect();
    let layer =
        mien_app::editor::detail_layer::DetailLayer::new("test".into(), displacement.clone())
            .expect("layer");
    let effects = editor.apply(Command::SetFaceDetail {
        face: 0,
        detail: Some(std::sync::Arc::new(layer)),
    });
    run_with_details(&mut host, &editor, effects);
    poll_until(&mut host, &mut editor, |h, _, _| h.settled());
    let err = detail_error(&host, &displacement);
    assert!(
        err < 0.05,
        "A = B + detail along the normals: off by {err} mm"
    );

    // Both faces surprised: the detail follows the new shape.
    for face in [0, 1] {
        let effects = editor.apply(Command::ApplyPreset {
            face,
            preset: "surprise".into(),
            intensity: 1.0,
            merge: None,
        });
        run_with_details(&mut host, &editor, effects);
    }
    poll_until(&mut host, &mut editor, |h, _, _| h.settled());
    let err = detail_error(&host, &displacement);
    assert!(err < 0.05, "after the preset: off by {err} mm");

    // Undo the two presets and the layer: A equals B again.
    for _ in 0..3 {
        let effects = editor.undo();
        run_with_details(&mut host, &editor, effects);
    }
    assert!(editor.model.as_ref().expect("m").faces[0].detail.is_none());
    poll_until(&mut host, &mut editor, |h, _, _| h.settled());
    let zero = vec![0.0; n];
    let err = detail_error(&host, &zero);
    assert!(err < 1e-4, "no detail: A = B, off by {err} mm");
}
