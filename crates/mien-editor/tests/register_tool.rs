//! The editor's Register tool without a window: a registration job on scans made from
//! the model (a face of known codes, in a scanner frame, written as PLY), its view (scan
//! distances, output folder read back with its recorded scans), "Use as face" as one
//! undoable step that carries the refinement as a detail layer, the session round trip
//! of that detail and of the registration, a sequence with an unreadable frame, cancel,
//! and a scan without a face (an error; the editor untouched).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use glam::{Quat, Vec3};
use mien_editor::commands::{Command, Editor};
use mien_editor::document::{Document, UnitSetting};
use mien_editor::faces::ModelInfo;
use mien_editor::registration::RegistrationView;
use mien_editor::registration_job::{RegistrationJob, RegistrationRequest};
use mien_editor::session::{SessionFile, restore_into};
use mien_mesh::{LengthUnit, PlyEncoding, PlyWriteOptions, TriangleMesh};
use mien_model::{Bundle, BundleOptions, CodeSpace};
use mien_register::{FrameStatus, Method};

const TIMEOUT: Duration = Duration::from_secs(300);

fn bundle_dir() -> PathBuf {
    mien_tests::repo_root().join("assets/models/ict-mae")
}

fn open_bundle() -> Bundle {
    Bundle::open_with(
        bundle_dir(),
        &BundleOptions {
            onnx_runtime: false,
            load_encoder: false,
            ..BundleOptions::default()
        },
    )
    .expect("ict-mae opens with its native decoder")
}

fn info(bundle: &Bundle) -> Arc<ModelInfo> {
    let m = bundle.manifest();
    Arc::new(ModelInfo {
        id: m.id.clone(),
        display_name: m.display_name.clone(),
        kind: m.kind.clone(),
        name: m.id.clone(),
        dir: bundle_dir(),
        space: CodeSpace::from_manifest(m).expect("space"),
        component_names: ModelInfo::component_names_of(m),
        presets: bundle.presets().to_vec(),
        backend: "native multilinear".into(),
        vertex_count: bundle.vertex_count(),
    })
}

/// A face of the model (identity moved off the mean, jaw open by `jaw`), in a scanner
/// frame (y down, looking along −z), written as a binary PLY in mm. Returns the face's
/// positions in that frame and the index of `jawOpen` in the expression code.
fn write_model_scan(bundle: &mut Bundle, jaw: f32, path: &Path) -> (Vec<Vec3>, usize) {
    let space = Arc::clone(bundle.code_space());
    let mut codes = space.prior_mean();
    let id_std = space.factors()[0].std.clone();
    for (k, s) in id_std.iter().enumerate().take(8) {
        let v = if k % 2 == 0 { 1.0 } else { -0.8 } * s;
        codes.set_component("identity", k, v).expect("identity");
    }
    let jaw_index = bundle.manifest().factors[1]
        .component_names
        .as_ref()
        .and_then(|n| n.iter().position(|c| c == "jawOpen"))
        .expect("jawOpen");
    codes
        .set_component("expression", jaw_index, jaw)
        .expect("jaw");
    let mut buf = vec![0.0f32; 3 * bundle.vertex_count()];
    bundle.decode_into(&codes, &mut buf).expect("decode");
    let pose = Quat::from_rotation_z(std::f32::consts::PI) * Quat::from_rotation_x(0.2);
    let positions: Vec<Vec3> = buf
        .chunks_exact(3)
        .map(|c| pose * Vec3::new(c[0], c[1], c[2]) + Vec3::new(20.0, -400.0, 700.0))
        .collect();
    let mesh = TriangleMesh {
        positions: positions.clone(),
        triangles: bundle.template().triangles.clone(),
        ..TriangleMesh::default()
    };
    mien_mesh::save_ply(
        path,
        &mesh,
        &PlyWriteOptions {
            encoding: PlyEncoding::BinaryLittleEndian,
            units: LengthUnit::Millimetre,
        },
    )
    .expect("write scan");
    (positions, jaw_index)
}

fn run(scans: Vec<PathBuf>, out: PathBuf) -> anyhow::Result<RegistrationView> {
    let job = RegistrationJob::spawn(
        RegistrationRequest {
            bundle_dir: bundle_dir(),
            scans,
            units: UnitSetting::Auto,
            method: Method::Full,
            out,
        },
        None,
        || {},
    )
    .expect("job starts");
    let (result, cached) = job.wait(TIMEOUT).expect("job ends");
    assert!(cached.is_some(), "the registrar is handed back for reuse");
    result.map(|done| done.view)
}

fn ort_or_skip() -> bool {
    if mien_model::init_onnx_runtime().is_err() {
        println!("SKIPPED: ONNX Runtime is not available (run scripts/setup.sh)");
        return false;
    }
    true
}

#[test]
fn register_use_as_face_undo_and_session() {
    if !ort_or_skip() {
        return;
    }
    let dir = mien_tests::scratch!("register-tool");
    let mut bundle = open_bundle();
    let scan = dir.join("scan_0001.ply");
    let (truth, jaw_index) = write_model_scan(&mut bundle, 0.5, &scan);
    let view = run(vec![scan.clone()], dir.join("out")).expect("registers");

    // The view: one good frame, close to its scan, with per-vertex distances.
    assert_eq!(view.frames.len(), 1);
    let f = view.frames[0].clone();
    let r = view.result(0).expect("frame 0").clone();
    assert_eq!(r.quality.status, FrameStatus::Ok);
    assert_eq!(f.positions.len(), bundle.vertex_count());
    assert_eq!(f.scan_distance_mm.len(), bundle.vertex_count());
    let median = view.median_scan_distance_mm().expect("measured");
    assert!(median < 0.5, "median scan distance {median} mm");
    assert!(f.scan.is_some(), "the scan is kept for display");
    let folder = view.folder.clone().expect("output folder");
    assert!(folder.join("registration.json").is_file());
    assert!(folder.join("scan_0001.ply").is_file());

    // Read back: the same frames, and the scan found through the recorded source.
    let back = RegistrationView::read_folder(&folder, &[], UnitSetting::Auto).expect("reads");
    assert_eq!(back.scan_paths.len(), 1);
    assert!(back.frames[0].scan.is_some());
    let max_diff = back.frames[0]
        .positions
        .iter()
        .zip(&f.positions)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    assert!(max_diff < 1e-3, "read back differs by {max_diff} mm");
    assert_eq!(back.result(0).unwrap().expression, r.expression);

    // The registered face lies on the truth (over the whole head, the back and neck
    // included: the pipeline's own accuracy is tested in mien-register), and its
    // expression opens the jaw.
    let in_scan_frame = &view.source.frames[0].vertices;
    let mut errors: Vec<f32> = in_scan_frame
        .iter()
        .zip(&truth)
        .map(|(a, b)| a.distance(*b))
        .collect();
    errors.sort_by(f32::total_cmp);
    let median_error = errors[errors.len() / 2];
    assert!(median_error < 2.5, "median vertex error {median_error} mm");
    let jaw = r.expression[jaw_index];
    // The view shows it in the face frame: upright, looking along +z.
    for (shown, scanned) in f.positions.iter().zip(in_scan_frame).step_by(97) {
        assert!((view.display_from_scan.apply(*scanned) - *shown).length() < 1e-3);
    }
    let up: Vec3 = f.normals.iter().copied().sum::<Vec3>().normalize();
    assert!(
        up.z > 0.5,
        "the face looks along +z in the view: mean normal {up}"
    );
    assert!((jaw - 0.5).abs() < 0.25, "jawOpen {jaw}, truth 0.5");

    // Use as face B: one undo step with codes, detail and the model faces in view.
    let info = info(&bundle);
    let mut editor = Editor::new(Document::with_default_face(), UnitSetting::Auto);
    editor.set_model(Arc::clone(&info), info.space.prior_mean(), 77);
    editor.apply(Command::SetRegistration(Some(Arc::new(view))));
    assert!(editor.showing_registration());
    let before = editor.model.as_ref().unwrap().state();
    let command = editor.use_registration(1, true).expect("fits the model");
    editor.apply(command);
    assert!(editor.errors.is_empty(), "{:?}", editor.errors);
    assert!(editor.primary_is_model(), "the model faces are shown");
    assert!(!editor.showing_registration());
    let face = &editor.model.as_ref().unwrap().faces[1];
    assert_eq!(
        face.codes.factor("identity").unwrap(),
        &r.identity[..],
        "the registered identity"
    );
    let detail = face.detail.clone().expect("detail layer");
    assert_eq!(detail.vertex_count(), bundle.vertex_count());
    assert_eq!(detail.displacement_mm(), &r.displacement[..]);
    assert!(editor.model.as_ref().unwrap().faces[0].detail.is_none());

    // The session keeps the detail and the registration.
    let session = SessionFile::from_editor(&editor, None).expect("session");
    let text = session.to_json().expect("json");
    let parsed = SessionFile::parse(&text).expect("parses");
    assert_eq!(
        parsed.registration.as_ref().map(|r| r.folder.clone()),
        Some(folder.clone())
    );
    let mut other = Editor::new(Document::with_default_face(), UnitSetting::Auto);
    other.set_model(Arc::clone(&info), info.space.prior_mean(), 78);
    let (valid, _) = restore_into(&mut other, &parsed, "open session").expect("restores");
    assert_eq!(
        valid.registration.map(|r| r.scans),
        Some(vec![scan.clone()])
    );
    let restored = other.model.as_ref().unwrap().faces[1].detail.clone();
    assert_eq!(restored.as_deref(), Some(detail.as_ref()));

    // Undo puts back codes, detail and the registration view; redo again.
    editor.undo();
    assert_eq!(editor.model.as_ref().unwrap().state(), before);
    assert!(editor.showing_registration());
    editor.redo();
    assert!(editor.model.as_ref().unwrap().faces[1].detail.is_some());

    // A session whose detail does not fit the model is refused, the editor untouched.
    let mut broken = parsed.clone();
    broken.faces[1].detail.as_mut().unwrap().displacement_mm[3] = f32::NAN;
    let mut third = Editor::new(Document::with_default_face(), UnitSetting::Auto);
    third.set_model(Arc::clone(&info), info.space.prior_mean(), 79);
    let state = third.model.as_ref().unwrap().state();
    assert!(restore_into(&mut third, &broken, "open session").is_err());
    assert_eq!(third.model.as_ref().unwrap().state(), state);
}

#[test]
fn sequence_with_an_unreadable_frame_is_interpolated() {
    if !ort_or_skip() {
        return;
    }
    let dir = mien_tests::scratch!("register-sequence");
    let mut bundle = open_bundle();
    let frames: Vec<PathBuf> = (0..4).map(|t| dir.join(format!("f_{t:02}.ply"))).collect();
    for (t, path) in frames.iter().enumerate() {
        if t == 2 {
            std::fs::write(path, b"ply\nformat ascii 1.0\nelement vertex 9\n").expect("write");
        } else {
            write_model_scan(&mut bundle, 0.1 * t as f32, path);
        }
    }
    let view = run(frames, dir.join("out")).expect("registers");
    assert_eq!(view.frames.len(), 4);
    assert_eq!(view.interpolated_count(), 1);
    assert_eq!(
        view.result(2).unwrap().quality.status,
        FrameStatus::Interpolated
    );
    assert!(view.frames[2].scan.is_none());
    assert!(view.frames[2].scan_distance_mm.is_empty());
    let mut editor = Editor::new(Document::with_default_face(), UnitSetting::Auto);
    editor.apply(Command::SetRegistration(Some(Arc::new(view))));
    editor.apply(Command::SetRegistrationFrame(9));
    assert_eq!(editor.registration_frame, 3, "clamped to the last frame");
    editor.apply(Command::SetRegistrationFrame(1));
    assert_eq!(editor.registration_frame, 1);
    assert!(!editor.can_redo());
    editor.undo();
    assert!(
        editor.registration.is_none(),
        "undo closes the registration"
    );
}

#[test]
fn a_scan_without_a_face_and_a_cancelled_job_change_nothing() {
    if !ort_or_skip() {
        return;
    }
    let dir = mien_tests::scratch!("register-noface");
    // A bumpy plate of 200 × 200 mm: no face in it.
    let n = 60;
    let mut positions = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let (x, y) = (i as f32 * 200.0 / n as f32, j as f32 * 200.0 / n as f32);
            positions.push(Vec3::new(x, y, 3.0 * (x * 0.05).sin() * (y * 0.07).cos()));
        }
    }
    let mut triangles = Vec::new();
    for i in 0..n - 1 {
        for j in 0..n - 1 {
            let a = (i * n + j) as u32;
            let (b, c, d) = (a + 1, a + n as u32, a + n as u32 + 1);
            triangles.push([a, c, b]);
            triangles.push([b, c, d]);
        }
    }
    let plate = dir.join("plate.ply");
    mien_mesh::save_ply(
        &plate,
        &TriangleMesh {
            positions,
            triangles,
            ..TriangleMesh::default()
        },
        &PlyWriteOptions::default(),
    )
    .expect("write plate");
    let out = dir.join("out");
    let error = run(vec![plate], out.clone()).expect_err("no face");
    let message = format!("{error:#}");
    assert!(message.contains("no face"), "{message}");
    assert!(!out.exists(), "nothing is written");

    let mut bundle = open_bundle();
    let scan = dir.join("scan.ply");
    write_model_scan(&mut bundle, 0.0, &scan);
    let job = RegistrationJob::spawn(
        RegistrationRequest {
            bundle_dir: bundle_dir(),
            scans: vec![scan],
            units: UnitSetting::Auto,
            method: Method::Full,
            out: dir.join("cancelled"),
        },
        None,
        || {},
    )
    .expect("starts");
    job.cancel();
    let (result, _) = job.wait(TIMEOUT).expect("ends");
    let message = format!("{:#}", result.expect_err("cancelled"));
    assert!(message.contains("cancelled"), "{message}");
    assert!(!dir.join("cancelled").join("registration.json").exists());
}
