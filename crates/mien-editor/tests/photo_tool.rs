//! The Photo tool's editor side (issue 26), without a window: per-face normal-map layers
//! as undoable commands, "Apply to face" (`Editor::use_photo_fit`) as one undo step,
//! the normal-map view settings, sessions keeping the maps (round trip; a corrupt PNG is
//! a typed error and changes nothing), the rig GLB carrying the map, and the photo job on
//! a Yale B crop (skipped with a note where the crops or the MediaPipe models are missing).

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mien_editor::commands::{Command, Editor, MAX_NORMAL_MAP_STRENGTH};
use mien_editor::export::{ExportKind, ExportRequest, run_export};
use mien_editor::faces::ModelInfo;
use mien_editor::normal_map_layer::NormalMapLayer;
use mien_editor::photo_job::{
    PhotoFit, PhotoJob, PhotoProgress, PhotoRequest, is_photo_path, run_photo,
};
use mien_editor::session::{SessionError, SessionFile, restore_into, write_session};
use mien_model::{CodeSpace, FactorPrior};
use mien_photo::UvNormalMap;

fn model(id: &str) -> Arc<ModelInfo> {
    let space = CodeSpace::new(vec![
        FactorPrior {
            name: "identity".into(),
            mean: vec![0.0; 5],
            std: vec![1.0; 5],
        },
        FactorPrior {
            name: "expression".into(),
            mean: vec![0.0; 3],
            std: vec![0.5; 3],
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

fn editor() -> Editor {
    let info = model("m1");
    let mut editor = Editor::default();
    editor.set_model(Arc::clone(&info), info.space.prior_mean(), 1);
    editor
}

/// A map with a slanted patch (covered) in flat surroundings.
fn bumpy_map(width: u32, height: u32) -> UvNormalMap {
    let mut map = UvNormalMap::flat(width, height);
    for y in height / 4..height / 2 {
        for x in width / 4..width / 2 {
            map.set(x, y, glam::Vec3::new(0.3, -0.2, 0.93).normalize(), true);
        }
    }
    map
}

fn layer(name: &str) -> Arc<NormalMapLayer> {
    Arc::new(NormalMapLayer::new(
        name.into(),
        Arc::new(bumpy_map(32, 16)),
    ))
}

fn fit(name: &str, model_id: &str) -> PhotoFit {
    PhotoFit {
        name: name.into(),
        model_id: model_id.into(),
        identity: vec![0.5, -0.25, 0.125, 1.0, -1.0],
        expression: vec![0.2, 0.0, 0.7],
        layer: layer(name),
        rms_px: 1.5,
    }
}

fn normal_map_of(editor: &Editor, face: usize) -> Option<Arc<NormalMapLayer>> {
    editor.model.as_ref().expect("model").faces[face]
        .normal_map
        .clone()
}

fn scratch(name: &str) -> PathBuf {
    mien_tests::scratch!(name)
}

#[test]
fn setting_a_normal_map_is_undoable() {
    let mut editor = editor();
    let a = layer("a.jpg");
    editor.apply(Command::SetFaceNormalMap {
        face: 1,
        layer: Some(Arc::clone(&a)),
    });
    assert!(Arc::ptr_eq(&normal_map_of(&editor, 1).expect("set"), &a));
    assert!(normal_map_of(&editor, 0).is_none(), "only face B");
    assert_eq!(
        editor.undo_label().as_deref(),
        Some("remove the normal map of face B")
    );
    // The same layer again is no step.
    editor.apply(Command::SetFaceNormalMap {
        face: 1,
        layer: Some(Arc::clone(&a)),
    });
    editor.undo();
    assert!(normal_map_of(&editor, 1).is_none());
    assert!(!editor.can_undo());
    editor.redo();
    assert!(Arc::ptr_eq(&normal_map_of(&editor, 1).expect("redone"), &a));
    // A slot that does not exist: an error, nothing recorded.
    editor.apply(Command::SetFaceNormalMap {
        face: 7,
        layer: Some(a),
    });
    assert_eq!(editor.errors.len(), 1, "{:?}", editor.errors);
    assert_eq!(
        editor.undo_label().as_deref(),
        Some("remove the normal map of face B")
    );
}

#[test]
fn applying_a_photo_fit_sets_codes_and_map_in_one_undo_step() {
    let mut editor = editor();
    let before = editor.model.as_ref().expect("m").faces[0].codes.clone();
    let photo = fit("portrait.jpg", "m1");
    let command = editor.use_photo_fit(0, &photo).expect("command");
    assert_eq!(command.describe(), "fit face A to portrait.jpg");
    editor.apply(command);
    let face = &editor.model.as_ref().expect("m").faces[0];
    assert_eq!(
        face.codes.factor("identity").expect("id"),
        &photo.identity[..]
    );
    assert_eq!(
        face.codes.factor("expression").expect("exp"),
        &photo.expression[..]
    );
    assert!(Arc::ptr_eq(
        face.normal_map.as_ref().expect("map"),
        &photo.layer
    ));
    assert_eq!(
        editor.undo_label().as_deref(),
        Some("fit face A to portrait.jpg")
    );

    editor.undo();
    let face = &editor.model.as_ref().expect("m").faces[0];
    assert_eq!(face.codes, before, "one undo restores the codes");
    assert!(face.normal_map.is_none(), "and removes the map");
    assert!(!editor.can_undo());
    editor.redo();
    assert!(normal_map_of(&editor, 0).is_some());

    // Another model's fit, or codes of the wrong length, are refused.
    let err = editor
        .use_photo_fit(0, &fit("x.jpg", "m2"))
        .expect_err("other model");
    assert!(format!("{err:#}").contains("m2"), "{err:#}");
    let mut short = fit("x.jpg", "m1");
    short.expression.pop();
    let err = editor.use_photo_fit(0, &short).expect_err("wrong length");
    assert!(format!("{err:#}").contains("do not fit"), "{err:#}");
    assert!(editor.use_photo_fit(5, &fit("x.jpg", "m1")).is_err());
    assert!(
        Editor::default().use_photo_fit(0, &photo).is_err(),
        "no model"
    );
}

#[test]
fn normal_map_view_settings_merge_clamp_and_gate_the_export() {
    let mut editor = editor();
    assert!(editor.view.normal_map);
    assert_eq!(editor.view.normal_map_strength, 1.0);
    assert!(editor.export_normal_map().is_none(), "no map on the face");
    let a = layer("a.jpg");
    editor.apply(Command::SetFaceNormalMap {
        face: 0,
        layer: Some(Arc::clone(&a)),
    });
    // One slider drag is one undo step.
    for s in [1.2, 1.5, 1.8] {
        editor.apply(Command::SetNormalMapView {
            enabled: true,
            strength: s,
            merge: Some("strength".into()),
        });
    }
    editor.end_merge();
    assert_eq!(editor.view.normal_map_strength, 1.8);
    let (exported, scale) = editor.export_normal_map().expect("map exported");
    assert!(Arc::ptr_eq(&exported, &a));
    assert_eq!(scale, 1.8);
    editor.undo();
    assert_eq!(
        editor.view.normal_map_strength, 1.0,
        "the drag undone at once"
    );
    // Clamped; NaN ignored.
    editor.apply(Command::SetNormalMapView {
        enabled: true,
        strength: 9.0,
        merge: None,
    });
    assert_eq!(editor.view.normal_map_strength, MAX_NORMAL_MAP_STRENGTH);
    editor.apply(Command::SetNormalMapView {
        enabled: true,
        strength: f32::NAN,
        merge: None,
    });
    assert_eq!(editor.view.normal_map_strength, MAX_NORMAL_MAP_STRENGTH);
    // Off: drawn flat and not exported.
    editor.apply(Command::ToggleNormalMap);
    assert!(!editor.view.normal_map);
    assert!(editor.export_normal_map().is_none());
    editor.undo();
    assert!(editor.view.normal_map);
}

#[test]
fn sessions_keep_normal_maps_and_their_view() {
    let dir = scratch("session-normal-map");
    let path = dir.join("photo.mien.json");
    let mut editor = editor();
    editor.apply(
        editor
            .use_photo_fit(1, &fit("portrait.jpg", "m1"))
            .expect("fit"),
    );
    editor.apply(Command::SetNormalMapView {
        enabled: false,
        strength: 0.75,
        merge: None,
    });
    let session = SessionFile::from_editor(&editor, None).expect("session");
    write_session(&path, &session).expect("write");
    let text = std::fs::read_to_string(&path).expect("text");
    assert!(text.contains("png_base64"), "the map is inside the session");
    assert_eq!(
        std::fs::read_dir(&dir).expect("dir").count(),
        1,
        "one file, no sidecar"
    );

    let mut other = Editor::default();
    let info = editor.model.as_ref().expect("m").info.clone();
    other.set_model(Arc::clone(&info), info.space.prior_mean(), 1);
    let read = SessionFile::read(&path).expect("read");
    restore_into(&mut other, &read, "open photo.mien.json").expect("restore");
    let saved = normal_map_of(&editor, 1).expect("saved map");
    let restored = normal_map_of(&other, 1).expect("restored map");
    assert_eq!(*restored, *saved, "name and every texel");
    assert!(normal_map_of(&other, 0).is_none());
    assert_eq!(
        other.model.as_ref().expect("m").faces[1].codes,
        editor.model.as_ref().expect("m").faces[1].codes
    );
    assert!(!other.view.normal_map);
    assert_eq!(other.view.normal_map_strength, 0.75);
    // Undoing the restore removes the map again.
    other.undo();
    assert!(normal_map_of(&other, 1).is_none());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_corrupt_normal_map_in_a_session_is_a_clear_error() {
    let mut editor = editor();
    editor.apply(Command::SetFaceNormalMap {
        face: 0,
        layer: Some(layer("scan.png")),
    });
    let session = SessionFile::from_editor(&editor, None).expect("session");
    let good = session.faces[0].normal_map.clone().expect("map");
    let png = base64_decode(&good.png_base64);
    let cases = [
        ("truncated PNG", base64_encode(&png[..png.len() / 2])),
        ("not a PNG", base64_encode(b"GIF89a not a normal map")),
        ("not base64", "@@@ not base64 @@@".to_owned()),
    ];
    let mut target = self::editor();
    for (what, png_base64) in cases {
        let mut bad = session.clone();
        bad.faces[0].normal_map.as_mut().expect("map").png_base64 = png_base64;
        let text = bad.to_json().expect("json");
        let parsed = SessionFile::parse(&text).expect("still a session");
        let before = target.revision;
        let err = restore_into(&mut target, &parsed, "open bad.mien.json").expect_err(what);
        assert!(
            matches!(&err, SessionError::NormalMap { face, name, .. } if face == "A" && name == "scan.png"),
            "{what}: {err}"
        );
        assert!(err.to_string().contains("normal map"), "{what}: {err}");
        assert_eq!(target.revision, before, "{what}: nothing changed");
        assert!(normal_map_of(&target, 0).is_none());
    }
    // A normal map without its PNG is not a session.
    let mut text = session.to_json().expect("json");
    let start = text.find("\"png_base64\"").expect("field");
    let end = start + text[start..].find('\n').expect("line end");
    text.replace_range(start..end, "\"png\": null");
    let err = SessionFile::parse(&text).expect_err("missing PNG");
    assert!(
        matches!(&err, SessionError::Syntax(m) if m.contains("png_base64")),
        "{err}"
    );
}

fn base64_decode(text: &str) -> Vec<u8> {
    // The session's alphabet (standard, padded), decoded here without the crate to keep
    // the test independent of the implementation.
    let value = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("not base64: {c}"),
    };
    let bytes: Vec<u8> = text.bytes().filter(|&c| c != b'=').map(value).collect();
    let mut out = Vec::new();
    for chunk in bytes.chunks(4) {
        let mut n = 0u32;
        for (i, &v) in chunk.iter().enumerate() {
            n |= u32::from(v) << (18 - 6 * i);
        }
        out.extend_from_slice(&n.to_be_bytes()[1..chunk.len()]);
    }
    out
}

fn base64_encode(bytes: &[u8]) -> String {
    const ABC: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for chunk in bytes.chunks(3) {
        let mut n = 0u32;
        for (i, &b) in chunk.iter().enumerate() {
            n |= u32::from(b) << (16 - 8 * i);
        }
        for i in 0..4 {
            if i <= chunk.len() {
                out.push(ABC[(n >> (18 - 6 * i) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

#[test]
fn the_test_base64_matches_the_sessions() {
    let editor = {
        let mut e = editor();
        e.apply(Command::SetFaceNormalMap {
            face: 0,
            layer: Some(layer("a")),
        });
        e
    };
    let session = SessionFile::from_editor(&editor, None).expect("session");
    let stored = &session.faces[0]
        .normal_map
        .as_ref()
        .expect("map")
        .png_base64;
    let png = base64_decode(stored);
    assert_eq!(&base64_encode(&png), stored);
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(png[24], 16, "16 bits per channel");
}

fn ict_mae() -> PathBuf {
    mien_tests::repo_root().join("assets/models/ict-mae")
}

fn prior_mean_of(dir: &Path) -> mien_model::Codes {
    let text = std::fs::read_to_string(dir.join("manifest.json")).expect("manifest");
    let m = mien_model::Manifest::parse(&text).expect("parse");
    CodeSpace::from_manifest(&m).expect("space").prior_mean()
}

#[test]
fn the_rig_glb_carries_the_normal_map_at_the_view_strength() {
    let dir = scratch("glb-normal-map");
    let glb = dir.join("face.glb");
    let map = bumpy_map(64, 32);
    let request = ExportRequest {
        kind: ExportKind::Glb,
        path: glb.clone(),
        bundle_dir: ict_mae(),
        codes: prior_mean_of(&ict_mae()),
        onnx_runtime: false,
        bake: mien_rig::BakeOptions::default(),
        detail: None,
        normal_map: Some((
            Arc::new(NormalMapLayer::new(
                "photo.jpg".into(),
                Arc::new(map.clone()),
            )),
            0.6,
        )),
    };
    run_export(&request).expect("export");
    let bytes = std::fs::read(&glb).expect("glb");
    let gltf = gltf::Gltf::from_slice(&bytes).expect("glTF");
    let material = gltf.materials().next().expect("a material");
    let normal = material.normal_texture().expect("a normalTexture");
    assert!(
        (normal.scale() - 0.6).abs() < 1e-6,
        "scale {}",
        normal.scale()
    );
    let image = normal.texture().source();
    let gltf::image::Source::View { view, mime_type } = image.source() else {
        panic!("the image is not embedded in the GLB");
    };
    assert_eq!(mime_type, "image/png");
    let blob = gltf.blob.as_deref().expect("GLB binary chunk");
    let png = &blob[view.offset()..view.offset() + view.length()];
    let decoded = image::load_from_memory(png).expect("decodes").to_rgb8();
    assert_eq!(decoded.dimensions(), (64, 32));
    assert_eq!(
        decoded.into_raw(),
        map.to_rgba8()
            .pixels()
            .flat_map(|p| [p.0[0], p.0[1], p.0[2]])
            .collect::<Vec<u8>>(),
        "the map's texels"
    );
    mien_tests::khronos_report(&glb);

    // Without a map: no normalTexture.
    let plain = dir.join("plain.glb");
    run_export(&ExportRequest {
        path: plain.clone(),
        normal_map: None,
        ..request
    })
    .expect("export");
    let gltf = gltf::Gltf::from_slice(&std::fs::read(&plain).expect("glb")).expect("glTF");
    assert!(gltf.materials().all(|m| m.normal_texture().is_none()));
    let _ = std::fs::remove_dir_all(dir);
}

/// A Yale B crop written as PNG into `dir`, or `None` with a SKIPPED note.
fn yaleb_png(dir: &Path) -> Option<PathBuf> {
    let (w, h, grey) = mien_tests::yaleb01_grey()?;
    let path = dir.join("yaleB01.png");
    image::GrayImage::from_raw(w, h, grey)
        .expect("the crop's pixels")
        .save(&path)
        .expect("png");
    Some(path)
}

fn mediapipe_or_skip() -> bool {
    match mien_photo::find_models() {
        Ok(_) => true,
        Err(e) => {
            if std::env::var("MIEN_REQUIRE_MEDIAPIPE").as_deref() == Ok("1") {
                panic!("MIEN_REQUIRE_MEDIAPIPE=1 but the models are missing: {e}");
            }
            eprintln!("SKIPPED: {e}");
            false
        }
    }
}

#[test]
fn the_photo_job_fits_a_yale_b_crop_and_keeps_its_estimator() {
    let dir = scratch("photo-job");
    let Some(photo) = yaleb_png(&dir) else { return };
    if !mediapipe_or_skip() {
        return;
    }
    assert!(is_photo_path(&photo));
    let request = PhotoRequest {
        photo: photo.clone(),
        bundle_dir: ict_mae(),
        options: Default::default(),
    };
    let job = PhotoJob::spawn(request.clone(), None, || {}).expect("spawn");
    let (result, cached) = job.wait(Duration::from_secs(300)).expect("finishes");
    let done = result.expect("a face is fitted");
    let cached = cached.expect("the estimator is kept");
    assert_eq!(done.face.normals.face.landmarks.points.len(), 468);
    assert_eq!(done.fit.name, "yaleB01.png");
    assert_eq!(done.fit.model_id, "ict-mae");
    assert!(
        done.fit.rms_px.is_finite() && done.fit.rms_px < 20.0,
        "rms {}",
        done.fit.rms_px
    );
    let coverage = done.fit.layer.coverage();
    assert!(coverage > 0.02 && coverage < 1.0, "coverage {coverage}");
    assert!(done.fit.layer.png16().is_ok());
    eprintln!(
        "photo job: {:.0} ms, rms {:.2} px, coverage {:.1} %",
        done.elapsed.as_secs_f64() * 1000.0,
        done.fit.rms_px,
        coverage * 100.0
    );

    // Into an editor on ict-mae: codes and map on face A, one undo removes both.
    let text = std::fs::read_to_string(ict_mae().join("manifest.json")).expect("manifest");
    let m = mien_model::Manifest::parse(&text).expect("manifest");
    let space = CodeSpace::from_manifest(&m).expect("space");
    let mut editor = Editor::default();
    editor.set_model(
        Arc::new(ModelInfo {
            id: m.id.clone(),
            display_name: m.display_name.clone(),
            kind: m.kind.clone(),
            name: m.id.clone(),
            dir: ict_mae(),
            space: Arc::clone(&space),
            component_names: ModelInfo::component_names_of(&m),
            presets: Vec::new(),
            backend: "native multilinear".into(),
            vertex_count: m.template.vertex_count,
        }),
        space.prior_mean(),
        1,
    );
    editor.apply(editor.use_photo_fit(0, &done.fit).expect("fits the model"));
    assert!(normal_map_of(&editor, 0).is_some());
    // What autosave does after every edit (taking the session on the UI thread, writing
    // its JSON on the writer thread), with the map on a face.
    for _ in 0..2 {
        let started = std::time::Instant::now();
        let session = SessionFile::from_editor(&editor, None).expect("session");
        let built = started.elapsed();
        let text = session.to_json().expect("json");
        eprintln!(
            "session with the photo's normal map: {:.1} MB, from_editor {:.1} ms, to_json {:.1} ms",
            text.len() as f64 / 1e6,
            built.as_secs_f64() * 1000.0,
            (started.elapsed() - built).as_secs_f64() * 1000.0
        );
    }
    editor.undo();
    assert!(normal_map_of(&editor, 0).is_none());
    assert_eq!(
        editor.model.as_ref().expect("m").faces[0].codes,
        space.prior_mean()
    );

    // A cancelled run and a missing file are errors; the estimator stays open.
    let mut cached = Some(cached);
    let progress = Mutex::new(PhotoProgress::default());
    let err = run_photo(
        &request,
        &mut cached,
        &AtomicBool::new(true),
        &progress,
        &|| {},
    )
    .expect_err("cancelled");
    assert!(format!("{err:#}").contains("cancelled"), "{err:#}");
    let missing = PhotoRequest {
        photo: dir.join("missing.jpg"),
        ..request
    };
    let err = run_photo(
        &missing,
        &mut cached,
        &AtomicBool::new(false),
        &progress,
        &|| {},
    )
    .expect_err("missing");
    assert!(format!("{err:#}").contains("missing.jpg"), "{err:#}");
    assert!(cached.is_some());
    let _ = std::fs::remove_dir_all(dir);
}
