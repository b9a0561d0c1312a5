//! `mien register` through the real binary: usage errors (exit 2), unreadable inputs
//! (exit 1, a clear message, nothing written to DIR), and end-to-end registrations of
//! scans the test makes itself: an ict-mae face moved by a rigid transform and written
//! in centimetres, registered back to within a few millimetres of the truth; a short
//! sequence with a damaged frame (interpolated) and its GLB; a batch that resumes.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

mod common;

use glam::{DQuat, DVec3, Vec3};
use mien_mesh::{LengthUnit, PlyEncoding, PlyWriteOptions, RigidTransform, TriangleMesh};

fn scratch(name: &str) -> PathBuf {
    mien_tests::scratch!(format!("register-{name}"))
}

fn mien(args: &[&dyn AsRef<std::ffi::OsStr>]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_mien"));
    for a in args {
        cmd.arg(a);
    }
    let out = cmd.output().expect("run mien");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "mien panicked:\n{stderr}");
    out
}

fn text(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Fails with `code` and returns stderr's error line(s).
fn fails(out: &Output, code: i32) -> String {
    let (stdout, stderr) = text(out);
    assert_eq!(
        out.status.code(),
        Some(code),
        "stdout:\n{stdout}\nstderr:\n{stderr}"
    );
    let last = stderr.lines().last().unwrap_or_default().to_owned();
    assert!(last.starts_with("mien: error: "), "{stderr}");
    last
}

fn ok(out: &Output) -> String {
    let (stdout, stderr) = text(out);
    assert!(
        out.status.success(),
        "mien failed ({}):\n{stdout}\n{stderr}",
        out.status
    );
    stdout
}

fn is_empty_or_absent(dir: &Path) -> bool {
    std::fs::read_dir(dir).map_or(true, |mut d| d.next().is_none())
}

#[test]
fn usage_errors_exit_2() {
    let dir = scratch("usage");
    let a = dir.join("a.ply");
    let b = dir.join("b.ply");
    std::fs::write(&a, b"x").unwrap();
    std::fs::write(&b, b"x").unwrap();
    let out = dir.join("out");
    let cases: Vec<(Vec<&dyn AsRef<std::ffi::OsStr>>, &str)> = vec![
        (vec![&"register", &"--out", &out], "INPUT"),
        (vec![&"register", &a], "--out DIR"),
        (
            vec![&"register", &a, &"--out", &out, &"--units", &"furlong"],
            "--units",
        ),
        (
            vec![&"register", &a, &"--out", &out, &"--method", &"magic"],
            "--method",
        ),
        (
            vec![&"register", &a, &"--out", &out, &"--fps", &"0"],
            "--fps",
        ),
        (
            vec![&"register", &a, &"--out", &out, &"--glb", &"x.obj"],
            ".glb",
        ),
        (
            vec![&"register", &dir, &"--out", &out, &"--batch", &"--sequence"],
            "--sequence",
        ),
        (vec![&"register", &a, &"--out", &out, &"--bogus"], "--bogus"),
        (
            vec![&"register", &a, &b, &"--out", &out, &"--glb", &"s.glb"],
            "--glb",
        ),
        (vec![&"register", &dir, &a, &"--out", &out], "folder"),
        (
            vec![&"register", &a, &b, &"--out", &out, &"--batch"],
            "--batch",
        ),
    ];
    for (args, needle) in cases {
        let err = fails(&mien(&args), 2);
        assert!(err.contains(needle), "{needle:?} not in {err:?}");
    }
    assert!(!out.exists());
}

#[test]
fn unreadable_inputs_exit_1_and_write_nothing() {
    let dir = scratch("unreadable");
    let empty = dir.join("empty.ply");
    std::fs::write(&empty, b"").unwrap();
    let damaged = dir.join("damaged.obj");
    std::fs::write(&damaged, b"v 1 2\nf 1 2 9\n\x00\x01garbage").unwrap();
    let damaged_ply = dir.join("damaged.ply");
    std::fs::write(
        &damaged_ply,
        b"ply\nformat binary_little_endian 1.0\nelement vertex 1000\nproperty float x\nend_header\n\x01\x02",
    )
    .unwrap();
    let empty_folder = dir.join("no-frames");
    std::fs::create_dir_all(&empty_folder).unwrap();
    std::fs::write(empty_folder.join("notes.txt"), b"not a scan").unwrap();
    let out = dir.join("out");
    for (input, needle) in [
        (empty.clone(), "empty.ply"),
        (damaged.clone(), "damaged.obj"),
        (damaged_ply.clone(), "damaged.ply"),
        (dir.join("missing.ply"), "no such file"),
        (empty_folder.clone(), "no scan files"),
    ] {
        let err = fails(&mien(&[&"register", &input, &"--out", &out]), 1);
        assert!(err.contains(needle), "{needle:?} not in {err:?}");
        assert!(is_empty_or_absent(&out), "{input:?} left files in {out:?}");
    }
    // Several independent scans, one unreadable: nothing is registered before all read.
    let err = fails(&mien(&[&"register", &damaged, &empty, &"--out", &out]), 1);
    assert!(err.contains("damaged.obj"), "{err}");
    assert!(is_empty_or_absent(&out));
}

// ------------------------------------------------------------------------------------
// End to end

fn ict_mae() -> Option<PathBuf> {
    let dir = mien_tests::repo_root().join("assets/models/ict-mae");
    if dir.join("manifest.json").is_file() {
        Some(dir)
    } else {
        println!("SKIPPED: {} is absent", dir.display());
        None
    }
}

/// An ict-mae face (mm, model frame) for `seed`, with expression scaled by `smile`.
fn face(seed: u64, expression_seed: u64, smile: f32) -> TriangleMesh {
    let dir = ict_mae().unwrap();
    let mut bundle = mien_model::Bundle::open_with(
        &dir,
        &mien_model::BundleOptions {
            onnx_runtime: false,
            load_encoder: false,
            ..Default::default()
        },
    )
    .unwrap();
    let space = bundle.code_space().clone();
    let mut codes = space.random(&mien_model::RandomOptions {
        seed,
        sigma_scale: 0.7,
        ..Default::default()
    });
    let expr = space.random(&mien_model::RandomOptions {
        seed: expression_seed,
        sigma_scale: smile,
        ..Default::default()
    });
    codes.replace_factor("expression", &expr).unwrap();
    let mut buf = vec![0.0f32; 3 * bundle.vertex_count()];
    bundle.decode_into(&codes, &mut buf).unwrap();
    let mut mesh = bundle.template().clone();
    mesh.positions = buf
        .chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect();
    mesh.tangents = None;
    mesh.uvs = None;
    mesh.recompute_normals().unwrap();
    mesh
}

/// The scanner's frame: the face turned and tilted, y down, 0.6 m away.
fn scan_from_model(t: f64) -> RigidTransform {
    RigidTransform::from_rotation_translation(
        DQuat::from_rotation_x(std::f64::consts::PI)
            * DQuat::from_euler(glam::EulerRot::YXZ, 0.4 + 0.05 * t, -0.2, 0.1),
        DVec3::new(25.0 + t, -40.0, 600.0),
    )
}

/// Writes `mesh` moved into the scanner frame as a binary PLY in centimetres; returns the
/// true positions in the scan frame, mm.
fn write_scan(mesh: &TriangleMesh, pose: &RigidTransform, path: &Path) -> Vec<Vec3> {
    let mut scan = mesh.clone();
    pose.apply_in_place(&mut scan.positions);
    scan.recompute_normals().unwrap();
    mien_mesh::save_ply(
        path,
        &scan,
        &PlyWriteOptions {
            encoding: PlyEncoding::BinaryLittleEndian,
            units: LengthUnit::Centimetre,
        },
    )
    .unwrap();
    scan.positions
}

fn read_ply(path: &Path) -> Vec<Vec3> {
    mien_mesh::load_mesh(
        path,
        &mien_mesh::LoadOptions {
            units: mien_mesh::UnitChoice::Fixed(LengthUnit::Millimetre),
            ..Default::default()
        },
    )
    .unwrap()
    .mesh
    .positions
}

/// Median and 90th percentile of the per-vertex distances, over the template's
/// evaluation region (the face: where a scan constrains the registration).
fn distances(got: &[Vec3], truth: &[Vec3]) -> (f32, f32) {
    let dir = ict_mae().unwrap();
    let manifest =
        mien_model::Manifest::parse(&std::fs::read_to_string(dir.join("manifest.json")).unwrap())
            .unwrap();
    let region = manifest
        .template
        .evaluation_region
        .as_ref()
        .map_or(got.len(), |r| r.vertex_count);
    let mut d: Vec<f32> = got[..region]
        .iter()
        .zip(&truth[..region])
        .map(|(a, b)| a.distance(*b))
        .collect();
    d.sort_by(f32::total_cmp);
    (d[d.len() / 2], d[d.len() * 9 / 10])
}

fn register(args: &[&dyn AsRef<std::ffi::OsStr>]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_mien"));
    cmd.arg("register");
    for a in args {
        cmd.arg(a);
    }
    mien_tests::ort_env(&mut cmd);
    let t0 = std::time::Instant::now();
    let out = cmd.output().expect("run mien register");
    eprintln!(
        "mien register {:?}: {:.1} s\n{}",
        args.iter().map(|a| a.as_ref()).collect::<Vec<_>>(),
        t0.elapsed().as_secs_f64(),
        String::from_utf8_lossy(&out.stdout)
    );
    out
}

#[test]
fn a_scan_in_centimetres_is_registered_in_its_own_frame() {
    if ict_mae().is_none() {
        return;
    }
    let dir = scratch("e2e-scan");
    let truth_mesh = face(3, 5, 0.6);
    let scan_path = dir.join("person_01.ply");
    let truth = write_scan(&truth_mesh, &scan_from_model(0.0), &scan_path);
    let out = dir.join("out");
    let glb = dir.join("person_01.glb");
    let stdout = ok(&register(&[&scan_path, &"--out", &out, &"--glb", &glb]));
    assert!(
        stdout.contains("detected cm"),
        "the unit note is missing:\n{stdout}"
    );
    assert!(stdout.contains("median dist mm"), "no summary:\n{stdout}");
    let got = read_ply(&out.join("person_01.ply"));
    assert_eq!(got.len(), 9409);
    let (median, p90) = distances(&got, &truth);
    eprintln!("registered scan vs truth: median {median:.3} mm, 90th percentile {p90:.3} mm");
    assert!(
        median < 2.0 && p90 < 5.0,
        "median {median} mm, p90 {p90} mm"
    );

    let result = mien_register::read_result(&out.join("registration.json")).unwrap();
    assert_eq!(result.file.frame_count, 1);
    assert_eq!(result.file.frames[0].source_unit, "cm");
    assert!(result.file.frames[0].unit_detected);
    let source = std::path::absolute(&scan_path).unwrap();
    assert_eq!(
        result.file.frames[0].source.as_deref(),
        Some(source.as_path())
    );
    assert!(glb.is_file());
    // The editor opens the output folder (`mien OUT`) and shows it over the scan the
    // result file records.
    registration_view_shows_the_heatmap(&dir, &[out.as_os_str()], "folder");
    if mien_tests::khronos_report(&glb).is_some() {
        let expected = serde_json::json!({"vertex_count": 9409, "target_names": []});
        mien_tests::blender_check(&glb, &expected);
    }
}

/// `mien ARGS --screenshot` shows a registration over its scan, coloured by the distance
/// to it (viridis: dark purple near 0, yellow at 2 mm and beyond).
fn registration_view_shows_the_heatmap(dir: &Path, args: &[&std::ffi::OsStr], what: &str) {
    let Some(xvfb) = common::xvfb_or_skip("registration view") else {
        return;
    };
    let server = common::start_xvfb(&xvfb);
    let png = dir.join(format!("registration_view_{what}.png"));
    let (w, h) = (1000, 680);
    let mut command = common::screenshot_command(&server.display, args, &png, (w, h));
    command.env("MIEN_REGISTRATIONS_DIR", dir.join("editor-registrations"));
    mien_tests::ort_env(&mut command);
    let run = common::run_to_end(command, Duration::from_secs(180));
    assert!(
        run.status.success(),
        "mien {what} --screenshot failed:\n{}\n{}",
        run.stdout,
        run.stderr
    );
    let img = image::open(&png).expect("screenshot").to_rgba8();
    let side = mien_app::ui::SIDE_PANEL_WIDTH as u32 * img.width() / w;
    let (mut purple, mut yellow, mut viewport) = (0u32, 0u32, 0u32);
    for (x, y, p) in img.enumerate_pixels() {
        if x < side + 10 || y < 80 || y + 60 > img.height() {
            continue;
        }
        viewport += 1;
        let (r, g, b) = (i32::from(p[0]), i32::from(p[1]), i32::from(p[2]));
        // The low end of the map (near the scan), seen through the translucent scan.
        if b > g + 30 && r > g && b > 70 {
            purple += 1;
        }
        if r > 150 && g > 150 && b < 90 {
            yellow += 1;
        }
    }
    let (purple, yellow) = (
        purple as f32 / viewport as f32,
        yellow as f32 / viewport as f32,
    );
    eprintln!(
        "registration view ({what}): {:.1} % near-scan purple, {:.1} % far yellow",
        100.0 * purple,
        100.0 * yellow
    );
    assert!(
        purple > 0.03,
        "the face should be coloured near 0 mm: {purple}"
    );
    assert!(
        purple > yellow,
        "most of the face lies on its scan: {purple} vs {yellow}"
    );
}

#[test]
fn the_window_registers_a_scan_with_register() {
    if ict_mae().is_none() {
        return;
    }
    let dir = scratch("window-register");
    let scan_path = dir.join("person_02.ply");
    write_scan(&face(4, 6, 0.4), &scan_from_model(0.3), &scan_path);
    // `mien SCAN --register`: the editor's Register tool runs and shows its result.
    registration_view_shows_the_heatmap(
        &dir,
        &[scan_path.as_os_str(), std::ffi::OsStr::new("--register")],
        "register",
    );
    let written: Vec<PathBuf> = std::fs::read_dir(dir.join("editor-registrations"))
        .map(|d| d.filter_map(Result::ok).map(|e| e.path()).collect())
        .unwrap_or_default();
    if common::which("Xvfb").is_some() {
        assert_eq!(written.len(), 1, "one output folder: {written:?}");
        assert!(mien_register::result_file::is_complete(&written[0]));
        assert!(written[0].join("person_02.ply").is_file());
    }
}

/// Writes a 3-frame sequence (one frame damaged) into `dir`; returns the truths.
fn write_sequence(dir: &Path, seed: u64) -> Vec<Option<Vec<Vec3>>> {
    std::fs::create_dir_all(dir).unwrap();
    (0..3)
        .map(|t| {
            let path = dir.join(format!("frame_{t:04}.ply"));
            if t == 1 {
                std::fs::write(
                    &path,
                    b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2",
                )
                .unwrap();
                return None;
            }
            let mesh = face(seed, 40 + t as u64, 0.3 + 0.2 * t as f32);
            Some(write_scan(&mesh, &scan_from_model(t as f64), &path))
        })
        .collect()
}

#[test]
fn a_sequence_with_a_damaged_frame_is_interpolated_and_exported() {
    if ict_mae().is_none() {
        return;
    }
    let dir = scratch("e2e-seq");
    let frames = dir.join("take_01");
    let truths = write_sequence(&frames, 8);
    let out = dir.join("out");
    let glb = dir.join("take.glb");
    let stdout = ok(&register(&[
        &frames, &"--out", &out, &"--glb", &glb, &"--fps", &"25",
    ]));
    assert!(stdout.contains("reconstruction error"), "{stdout}");
    let result = mien_register::read_result(&out.join("registration.json")).unwrap();
    assert_eq!(result.file.frame_count, 3);
    assert_eq!(
        result.file.frames[1].quality.status,
        mien_register::FrameStatus::Interpolated
    );
    for (t, truth) in truths.iter().enumerate() {
        let got = read_ply(&out.join(format!("frame_{t:04}.ply")));
        assert_eq!(got.len(), 9409);
        if let Some(truth) = truth {
            let (median, p90) = distances(&got, truth);
            eprintln!("frame {t}: median {median:.3} mm, p90 {p90:.3} mm");
            assert!(median < 2.5 && p90 < 6.0, "frame {t}: {median} / {p90} mm");
        }
    }
    if mien_tests::khronos_report(&glb).is_some() {
        let names: Vec<String> = (1..result
            .file
            .temporal
            .as_ref()
            .map_or(3, |t| t.d_t.max(t.displacement_d_t)))
            .map(|k| format!("dct_{k:02}"))
            .collect();
        let expected = serde_json::json!({
            "vertex_count": 9409,
            "target_names": names,
            "animated_targets": names.len(),
        });
        mien_tests::blender_check(&glb, &expected);
    }
}

#[test]
fn a_batch_resumes_by_skipping_finished_sequences() {
    if ict_mae().is_none() {
        return;
    }
    let dir = scratch("e2e-batch");
    let data = dir.join("dataset");
    for (i, name) in ["a", "b"].iter().enumerate() {
        let seq = data.join(name);
        std::fs::create_dir_all(&seq).unwrap();
        for t in 0..2 {
            let mesh = face(20 + i as u64, 60 + t, 0.4);
            write_scan(
                &mesh,
                &scan_from_model(t as f64),
                &seq.join(format!("f{t}.ply")),
            );
        }
    }
    let out = dir.join("out");
    let stdout = ok(&register(&[&data, &"--out", &out, &"--batch"]));
    assert!(stdout.contains("total"), "{stdout}");
    for name in ["a", "b"] {
        assert!(mien_register::result_file::is_complete(&out.join(name)));
        assert!(out.join(name).join("f1.ply").is_file());
    }
    // An interrupted run: b's result file is gone (its PLYs are still there).
    std::fs::remove_file(out.join("b/registration.json")).unwrap();
    let before = std::fs::metadata(out.join("a/registration.json"))
        .unwrap()
        .modified()
        .unwrap();
    let stdout = ok(&register(&[&data, &"--out", &out, &"--batch"]));
    assert!(
        stdout.contains("1 of 2 sequences already registered"),
        "{stdout}"
    );
    assert!(mien_register::result_file::is_complete(&out.join("b")));
    let after = std::fs::metadata(out.join("a/registration.json"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(before, after, "a finished sequence was registered again");
}
