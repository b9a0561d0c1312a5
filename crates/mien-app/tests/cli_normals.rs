//! `mien normals` through the real binary: usage errors (exit 2), the help's description
//! of the outputs, and on a Yale B crop (converted to PNG here; the crops are read from
//! the shared data folder, never committed) the two output files: the input's size,
//! 16-bit RGB, a non-empty mask, unit normals inside it and exactly (0, 0, 0) outside; a
//! bad file among good ones fails (exit 1) naming it while the good one is written.
//!
//! The network-dependent tests skip with a note when the face-normal bundle
//! (`assets/models/face-normals/manifest.json`), the MediaPipe models or the Yale B
//! crops are absent. The development network is untrained: nothing here checks the
//! normals' accuracy, only their format.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scratch(name: &str) -> PathBuf {
    mien_tests::scratch!(format!("normals-{name}"))
}

fn mien(args: &[&dyn AsRef<std::ffi::OsStr>]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_mien"));
    for a in args {
        cmd.arg(a);
    }
    mien_tests::ort_env(&mut cmd);
    let t0 = std::time::Instant::now();
    let out = cmd.output().expect("run mien");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "mien panicked:\n{stderr}");
    eprintln!(
        "mien {:?}: {:.1} s\n{}{stderr}",
        args.iter().map(|a| a.as_ref()).collect::<Vec<_>>(),
        t0.elapsed().as_secs_f64(),
        String::from_utf8_lossy(&out.stdout)
    );
    out
}

fn text(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn code(out: &Output) -> Option<i32> {
    out.status.code()
}

#[test]
fn usage_errors_exit_2_and_the_help_describes_the_outputs() {
    let out = mien(&[&"normals"]);
    assert_eq!(code(&out), Some(2), "{:?}", text(&out));
    let (_, stderr) = text(&out);
    assert!(stderr.starts_with("mien: error: "), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");

    let out = mien(&[&"normals", &"a.png"]);
    assert_eq!(code(&out), Some(2), "{:?}", text(&out));
    assert!(text(&out).1.contains("--out"), "{:?}", text(&out));

    let out = mien(&[&"normals", &"a.png", &"--out", &"x", &"--uv", &"--bundle"]);
    assert_eq!(code(&out), Some(2), "{:?}", text(&out));

    let out = mien(&[&"normals", &"--help"]);
    assert_eq!(code(&out), Some(0), "{:?}", text(&out));
    let (help, _) = text(&out);
    for needle in [
        "16 bits",
        "_mask.png",
        "x to the image's right",
        "y up",
        "toward the viewer",
    ] {
        assert!(help.contains(needle), "help lacks {needle:?}:\n{help}");
    }
    let (top, _) = text(&mien(&[&"--help"]));
    assert!(top.contains("normals"), "{top}");
}

/// The bundle, the MediaPipe models and the Yale B crop, or `None` with a note.
fn prerequisites() -> Option<(PathBuf, PathBuf)> {
    let root = mien_tests::repo_root();
    let bundle = root.join("assets/models/face-normals");
    if !bundle.join("manifest.json").is_file() {
        eprintln!(
            "SKIPPED: no face-normal network at {} (it ships with the trained model)",
            bundle.join("manifest.json").display()
        );
        return None;
    }
    if let Err(e) = mien_photo::find_models() {
        eprintln!("SKIPPED: {e}");
        return None;
    }
    let (w, h, grey) = mien_tests::yaleb01_grey()?;
    let img = image::GrayImage::from_raw(w, h, grey).expect("the crop's pixels");
    let dir = scratch("yaleb-input");
    let png = dir.join("yaleB01_P00A+000E+00.png");
    img.save(&png).expect("write the PNG");
    Some((bundle, png))
}

/// Checks the two files of `stem` in `out` against an input of `size`.
fn check_outputs(out: &Path, stem: &str, size: (u32, u32)) {
    let normal_path = out.join(format!("{stem}.png"));
    let mask_path = out.join(format!("{stem}_mask.png"));
    let normals = image::open(&normal_path).expect("the normal map opens");
    let color = normals.color();
    let image::DynamicImage::ImageRgb16(normals) = normals else {
        panic!("{} is {color:?}, not 16-bit RGB", normal_path.display());
    };
    assert_eq!(normals.dimensions(), size);
    let mask = image::open(&mask_path).expect("the mask opens");
    let color = mask.color();
    let image::DynamicImage::ImageLuma8(mask) = mask else {
        panic!("{} is {color:?}, not 8-bit grey", mask_path.display());
    };
    assert_eq!(mask.dimensions(), size);
    let decoded = mien_photo::read_normal_png(&normal_path).expect("decode");
    let mut inside = 0;
    for ((code, &m), n) in normals
        .as_raw()
        .chunks_exact(3)
        .zip(mask.as_raw())
        .zip(&decoded.normals)
    {
        match m {
            255 => {
                inside += 1;
                let v: Vec<f32> = code
                    .iter()
                    .map(|&c| f32::from(c) / 65535.0 * 2.0 - 1.0)
                    .collect();
                let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                assert!((len - 1.0).abs() < 1e-3, "|n| = {len} for {code:?}");
                assert!((glam::Vec3::from_array(*n).length() - 1.0).abs() < 1e-5);
            }
            0 => assert_eq!(code, [0, 0, 0], "a pixel outside the mask is not (0, 0, 0)"),
            other => panic!("mask value {other} is neither 0 nor 255"),
        }
    }
    assert!(inside > 0, "the mask is empty");
    eprintln!("{stem}: {inside} of {} pixels on the face", size.0 * size.1);
}

#[test]
fn a_yale_b_crop_gives_a_16_bit_normal_map_and_its_mask() {
    let Some((bundle, png)) = prerequisites() else {
        return;
    };
    let size = image::image_dimensions(&png).expect("size");
    let out = scratch("yaleb");
    let run = mien(&[&"normals", &png, &"--out", &out, &"--model", &bundle]);
    let (stdout, stderr) = text(&run);
    assert_eq!(code(&run), Some(0), "stdout:\n{stdout}\nstderr:\n{stderr}");
    assert!(
        stdout.contains("1 images: 1 with a face, 0 failed"),
        "{stdout}"
    );
    assert!(stdout.contains("mean per image"), "{stdout}");
    check_outputs(&out, "yaleB01_P00A+000E+00", size);
    // Nothing else (no temporary files) in the output folder.
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .expect("out")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["yaleB01_P00A+000E+00.png", "yaleB01_P00A+000E+00_mask.png"]
    );
}

#[test]
fn a_bad_file_among_good_ones_fails_naming_it_and_the_good_one_is_written() {
    let Some((_bundle, png)) = prerequisites() else {
        return;
    };
    let size = image::image_dimensions(&png).expect("size");
    let dir = scratch("mixed-input");
    let bad = dir.join("not-a-photo.png");
    std::fs::write(&bad, "this is text, not a PNG\n").expect("write");
    let truncated = dir.join("cut-off.png");
    let bytes = std::fs::read(&png).expect("read");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).expect("write");
    let out = scratch("mixed");
    // No --model: the bundle is found by the search (CARGO_MANIFEST_DIR, the current
    // folder's ancestors).
    let run = mien(&[&"normals", &bad, &png, &truncated, &"--out", &out]);
    let (stdout, stderr) = text(&run);
    assert_eq!(code(&run), Some(1), "stdout:\n{stdout}\nstderr:\n{stderr}");
    let bad_lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("mien: error: ") && l.contains("not-a-photo.png"))
        .collect();
    assert!(!bad_lines.is_empty(), "{stderr}");
    assert!(stderr.contains("cut-off.png"), "{stderr}");
    let last = stderr.lines().last().unwrap_or_default();
    assert!(last.contains("2 of 3 images failed"), "{last}");
    assert!(
        stdout.contains("3 images: 1 with a face, 2 failed"),
        "{stdout}"
    );
    check_outputs(&out, "yaleB01_P00A+000E+00", size);
    assert!(!out.join("not-a-photo.png").exists());
    assert!(!out.join("cut-off.png").exists());
}

#[test]
fn uv_writes_the_baked_map_the_codes_and_the_fitted_face() {
    let Some((bundle, png)) = prerequisites() else {
        return;
    };
    let out = scratch("uv");
    let run = mien(&[
        &"normals",
        &png,
        &"--out",
        &out,
        &"--model",
        &bundle,
        &"--uv",
        &"--bundle",
        &"ict-mae",
    ]);
    let (stdout, stderr) = text(&run);
    assert_eq!(code(&run), Some(0), "stdout:\n{stdout}\nstderr:\n{stderr}");
    assert!(stdout.contains("UV coverage"), "{stdout}");
    let stem = "yaleB01_P00A+000E+00";
    // The UV map: 16-bit RGB, square, flat (0.5, 0.5, 1) off the face, unit normals
    // with z > 0 on it, and a real share of the texels carrying detail.
    let uv = image::open(out.join(format!("{stem}_uv.png"))).expect("uv map decodes");
    let image::DynamicImage::ImageRgb16(uv) = uv else {
        panic!("the UV map is not 16-bit RGB");
    };
    assert_eq!(uv.width(), uv.height());
    let flat = [32768u16, 32768, 65535];
    let mut detail = 0usize;
    for p in uv.pixels() {
        let n = glam::Vec3::from_array(p.0.map(|c| f32::from(c) / 65535.0 * 2.0 - 1.0));
        assert!((n.length() - 1.0).abs() < 0.01 && n.z >= 0.09, "{n}");
        if p.0 != flat {
            detail += 1;
        }
    }
    let share = detail as f64 / f64::from(uv.width() * uv.height());
    assert!(share > 0.05 && share < 0.8, "{share}");
    // The codes load as a code file of ict-mae; the face is the template's topology.
    let codes = mien_model::CodeFile::load(out.join(format!("{stem}_codes.json"))).expect("codes");
    assert_eq!(codes.model, "ict-mae");
    let face = mien_mesh::load_mesh(
        out.join(format!("{stem}_face.obj")),
        &mien_mesh::LoadOptions::default(),
    )
    .expect("fitted face loads");
    let template = mien_mesh::load_mesh(
        mien_tests::repo_root().join("assets/models/ict-mae/template.obj"),
        &mien_mesh::LoadOptions::default(),
    )
    .expect("template loads");
    assert_eq!(face.mesh.positions.len(), template.mesh.positions.len());
    assert!(face.mesh.uvs.is_some());
}
