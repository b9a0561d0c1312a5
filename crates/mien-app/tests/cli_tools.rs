//! The headless subcommands of the real `mien` binary: `list`, `generate`, `bake`,
//! `random-codes`, and their refusals (wrong code length, NaN, a bundle missing a file,
//! bad options): clear messages on stderr, a non-zero exit status, never a panic.
//!
//! The bake GLB is checked with the Khronos validator (`tools/gltf-validator`, installed
//! by `scripts/setup.sh --dev`); a missing validator fails the test unless
//! `MIEN_SKIP_EXTERNAL_TOOLS=1`, where that check is skipped.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use mien_tests::{bundles, repo_root};

fn ict_mae() -> Option<PathBuf> {
    let dir = repo_root().join("assets/models/ict-mae");
    if dir.join("manifest.json").is_file() {
        Some(dir)
    } else {
        println!("SKIPPED: {} is absent", dir.display());
        None
    }
}

/// `(name, dim)` of every factor of the bundle in `dir`, from its manifest.
fn factor_dims(dir: &Path) -> Vec<(String, usize)> {
    let text = std::fs::read_to_string(dir.join("manifest.json")).unwrap();
    let m = mien_model::Manifest::parse(&text).unwrap();
    m.factors.iter().map(|f| (f.name.clone(), f.dim)).collect()
}

fn scratch(name: &str) -> PathBuf {
    mien_tests::scratch!(format!("cli-{name}"))
}

fn mien(args: &[&dyn AsRef<std::ffi::OsStr>]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_mien"));
    for a in args {
        cmd.arg(a);
    }
    let out = cmd.output().expect("run mien");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !stderr.contains("panicked"),
        "mien panicked on {:?}:\n{stderr}",
        args.iter().map(|a| a.as_ref()).collect::<Vec<_>>()
    );
    out
}

fn text(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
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

/// Fails with `code` and returns stderr.
fn fails(out: &Output, code: i32) -> String {
    let (stdout, stderr) = text(out);
    assert_eq!(
        out.status.code(),
        Some(code),
        "stdout:\n{stdout}\nstderr:\n{stderr}"
    );
    assert!(stderr.starts_with("mien: error: "), "{stderr}");
    stderr
}

fn vertex_count(bundle: &Path) -> usize {
    let text = std::fs::read_to_string(bundle.join("manifest.json")).unwrap();
    let key = "\"vertex_count\":";
    let at = text.find(key).expect("vertex_count in manifest") + key.len();
    text[at..]
        .trim_start()
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

#[test]
fn list_shows_factors_and_presets_by_group() {
    let Some(dir) = ict_mae() else { return };
    let stdout = ok(&mien(&[&"list", &dir]));
    println!("{stdout}");
    assert!(stdout.contains("model ict-mae"), "{stdout}");
    for (name, dim) in factor_dims(&dir) {
        let line = format!("{name:<12} dim {dim:>4}");
        assert!(stdout.contains(&line), "no {line:?} in {stdout}");
    }
    for group in ["emotion (7", "viseme (14", "arkit ("] {
        assert!(stdout.contains(group), "{group}: {stdout}");
    }
    assert!(stdout.contains("happiness"), "{stdout}");
    // A bundle id works as well as a folder (resolved under assets/models/).
    let by_id = Command::new(env!("CARGO_BIN_EXE_mien"))
        .args(["list", "ict-mae"])
        .current_dir(repo_root())
        .output()
        .unwrap();
    let by_id = ok(&by_id);
    let body = |t: &str| {
        t.lines()
            .filter(|l| !l.starts_with("folder "))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(body(&by_id), body(&stdout));
}

#[test]
fn every_bundle_lists() {
    for dir in bundles() {
        let stdout = ok(&mien(&[&"list", &dir]));
        assert!(stdout.contains("factors ("), "{}: {stdout}", dir.display());
    }
}

#[test]
fn random_codes_then_generate_obj_ply_glb() {
    for dir in bundles() {
        let tmp = scratch("generate");
        let codes = tmp.join("codes.json");
        ok(&mien(&[
            &"random-codes",
            &dir,
            &"--seed",
            &"5",
            &"--out",
            &codes,
        ]));
        let text = std::fs::read_to_string(&codes).unwrap();
        assert!(text.contains("\"format\": \"mien-codes\""), "{text}");

        let n = vertex_count(&dir);
        let obj = tmp.join("face.obj");
        let stdout = ok(&mien(&[
            &"generate",
            &dir,
            &"--codes",
            &codes,
            &"--preset",
            &"happiness:0.8",
            &"--out",
            &obj,
        ]));
        assert!(stdout.contains("happiness:0.8"), "{stdout}");
        let loaded = mien_mesh::load_mesh(&obj, &Default::default()).unwrap();
        assert_eq!(loaded.mesh.vertex_count(), n, "{}", dir.display());
        assert!(loaded.mesh.uvs.is_some());

        // Different codes give a different face; the same seed gives the same one.
        let obj_mean = tmp.join("mean.obj");
        ok(&mien(&[&"generate", &dir, &"--out", &obj_mean]));
        let mean = mien_mesh::load_mesh(&obj_mean, &Default::default()).unwrap();
        let moved = mean
            .mesh
            .positions
            .iter()
            .zip(&loaded.mesh.positions)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0f32, f32::max);
        assert!(
            moved > 0.5,
            "{}: codes changed the face by {moved} mm",
            dir.display()
        );

        for ext in ["ply", "glb"] {
            let out = tmp.join(format!("face.{ext}"));
            ok(&mien(&[
                &"generate",
                &dir,
                &"--codes",
                &codes,
                &"--out",
                &out,
            ]));
            let loaded = mien_mesh::load_mesh(&out, &Default::default()).unwrap();
            assert_eq!(loaded.mesh.vertex_count(), n, "{ext}");
        }
    }
}

/// The names in `mesh.extras.targetNames` of a GLB's JSON chunk.
fn target_names(glb: &Path) -> Vec<String> {
    let bytes = std::fs::read(glb).unwrap();
    assert_eq!(&bytes[..4], b"glTF");
    let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let json = std::str::from_utf8(&bytes[20..20 + len]).unwrap();
    let key = "\"targetNames\":[";
    let at = json.find(key).expect("targetNames in the GLB") + key.len();
    let end = at + json[at..].find(']').unwrap();
    json[at..end]
        .split(',')
        .map(|s| s.trim().trim_matches('"').to_owned())
        .collect()
}

#[test]
fn bake_writes_a_validator_clean_glb_and_an_obj_rig() {
    for dir in bundles() {
        let tmp = scratch("bake");
        let glb = tmp.join("rig.glb");
        let stdout = ok(&mien(&[&"bake", &dir, &"--animation", &"--out", &glb]));
        println!("{stdout}");
        assert!(stdout.contains("baked "), "{stdout}");
        assert!(stdout.contains("with a weight animation"), "{stdout}");
        if let Some(report) = mien_tests::khronos_report(&glb) {
            assert_eq!(report["info"]["hasMorphTargets"], true, "{report}");
            assert_eq!(report["info"]["animationCount"], 1, "{report}");
        }
        let targets = target_names(&glb).len();
        assert!(targets > 0);
        assert!(
            stdout.contains(&format!("baked {targets} targets")),
            "{stdout}"
        );

        let codes = tmp.join("codes.json");
        ok(&mien(&[
            &"random-codes",
            &dir,
            &"--seed",
            &"3",
            &"--out",
            &codes,
        ]));
        let obj = tmp.join("rig.obj");
        let stdout = ok(&mien(&[
            &"bake",
            &dir,
            &"--codes",
            &codes,
            &"--groups",
            &"emotion",
            &"--out",
            &obj,
        ]));
        assert!(stdout.contains("target OBJ files"), "{stdout}");
        assert!(tmp.join("rig_happiness.obj").is_file(), "{stdout}");
    }
}

fn code_file(dir: &Path, edit: impl FnOnce(&mut String)) -> PathBuf {
    let tmp = scratch("codes");
    let path = tmp.join("codes.json");
    ok(&mien(&[&"random-codes", &dir, &"--out", &path]));
    let mut text = std::fs::read_to_string(&path).unwrap();
    edit(&mut text);
    std::fs::write(&path, text).unwrap();
    path
}

/// A code file sampled from `dir`'s prior whose `identity[2]` is the JSON text `value`.
fn code_file_with_identity_2(dir: &Path, value: &str) -> PathBuf {
    code_file(dir, |t| {
        let at = t.find("\"identity\": [").unwrap() + "\"identity\": [".len();
        let mut i = at;
        for _ in 0..2 {
            i += t[i..].find(',').unwrap() + 1;
        }
        let end = i + t[i..].find(',').unwrap();
        t.replace_range(i..end, &format!(" {value}"));
    })
}

#[test]
fn a_code_of_the_wrong_length_is_refused_clearly() {
    let Some(dir) = ict_mae() else { return };
    // Drop the first value of "expression".
    let codes = code_file(&dir, |t| {
        let at = t.find("\"expression\": [").unwrap() + "\"expression\": [".len();
        let end = at + t[at..].find(',').unwrap() + 1;
        t.replace_range(at..end, "");
    });
    let (_, dim) = factor_dims(&dir)
        .into_iter()
        .find(|(name, _)| name == "expression")
        .expect("ict-mae has an expression factor");
    generate_and_bake_refuse(
        &dir,
        &codes,
        &[&format!(
            "factor \"expression\" has {} values, expected {dim}",
            dim - 1
        )],
    );
}

/// `generate` and `bake` with the code file `codes` both exit 1 with a message naming
/// the file and holding every one of `needles`, and write no output file.
fn generate_and_bake_refuse(dir: &Path, codes: &Path, needles: &[&str]) {
    for cmd in ["generate", "bake"] {
        let out_file = codes.with_file_name(if cmd == "bake" { "r.glb" } else { "f.obj" });
        let stderr = fails(
            &mien(&[&cmd, &dir, &"--codes", &codes, &"--out", &out_file]),
            1,
        );
        assert!(stderr.contains("codes.json"), "{stderr}");
        for needle in needles {
            assert!(stderr.contains(needle), "{cmd}: no {needle:?} in {stderr}");
        }
        assert!(!out_file.exists(), "{cmd} wrote a file despite the error");
    }
}

#[test]
fn nan_in_a_code_file_is_refused_clearly() {
    let Some(dir) = ict_mae() else { return };
    for word in ["NaN", "null", "Infinity"] {
        let codes = code_file_with_identity_2(&dir, word);
        let out_file = codes.with_file_name("f.obj");
        let stderr = fails(
            &mien(&[&"generate", &dir, &"--codes", &codes, &"--out", &out_file]),
            1,
        );
        assert!(
            stderr.contains("identity[2] is not a finite number"),
            "{word}: {stderr}"
        );
    }
}

#[test]
fn codes_of_another_model_are_refused() {
    let Some(dir) = ict_mae() else { return };
    let codes = code_file(&dir, |t| {
        *t = t.replace("\"model\": \"ict-mae\"", "\"model\": \"ict-gan\"")
    });
    let stderr = fails(
        &mien(&[
            &"generate",
            &dir,
            &"--codes",
            &codes,
            &"--out",
            &codes.with_file_name("f.obj"),
        ]),
        1,
    );
    assert!(
        stderr.contains("the codes are for model \"ict-gan\""),
        "{stderr}"
    );
}

#[test]
fn a_bundle_missing_a_file_is_named() {
    let Some(dir) = ict_mae() else { return };
    let tmp = scratch("broken").join("ict-mae");
    std::fs::create_dir_all(&tmp).unwrap();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let entry = entry.unwrap();
        if entry.file_name() == "decoder.onnx" {
            continue;
        }
        let to = tmp.join(entry.file_name());
        if std::fs::hard_link(entry.path(), &to).is_err() {
            std::fs::copy(entry.path(), &to).unwrap();
        }
    }
    for args in [
        vec!["list"],
        vec!["bake", "--out"],
        vec!["generate", "--out"],
    ] {
        let out_file = tmp.with_file_name("x.glb");
        let mut full: Vec<&dyn AsRef<std::ffi::OsStr>> = vec![&args[0], &tmp];
        if args.len() > 1 {
            full.push(&args[1]);
            full.push(&out_file);
        }
        let stderr = fails(&mien(&full), 1);
        assert!(stderr.contains("decoder.onnx: file is missing"), "{stderr}");
    }
    let stderr = fails(&mien(&[&"list", &tmp.with_file_name("no-such-bundle")]), 1);
    assert!(stderr.contains("does not exist"), "{stderr}");
}

#[test]
fn usage_errors_exit_2_with_the_reason() {
    let Some(dir) = ict_mae() else { return };
    let cases: [(&[&str], &str); 6] = [
        (&["bake"], "missing the model bundle"),
        (&["bake", "X"], "missing --out"),
        (
            &["generate", "X", "--out", "face.stl"],
            "unsupported file type",
        ),
        (
            &["bake", "X", "--out", "r.glb", "--intensity", "lots"],
            "--intensity",
        ),
        (
            &["random-codes", "X", "--seed", "-1", "--out", "c.json"],
            "--seed",
        ),
        (
            &["list", "X", "--codes", "c.json"],
            "unknown option \"--codes\"",
        ),
    ];
    for (args, message) in cases {
        let args: Vec<String> = args
            .iter()
            .map(|a| a.replace('X', &dir.display().to_string()))
            .collect();
        let refs: Vec<&dyn AsRef<std::ffi::OsStr>> = args.iter().map(|a| a as _).collect();
        let stderr = fails(&mien(&refs), 2);
        assert!(stderr.contains(message), "{args:?}: {stderr}");
    }
    // A preset or group name the bundle does not have is a usage error too (exit 2),
    // found once the bundle is open; the message lists the names it has.
    let tmp = scratch("usage");
    let stderr = fails(
        &mien(&[
            &"bake",
            &dir,
            &"--groups",
            &"emotions",
            &"--out",
            &tmp.join("r.glb"),
        ]),
        2,
    );
    assert!(stderr.contains("no preset group \"emotions\""), "{stderr}");
    assert!(stderr.contains("emotion, viseme"), "{stderr}");
    let stderr = fails(
        &mien(&[
            &"generate",
            &dir,
            &"--preset",
            &"smile",
            &"--out",
            &tmp.join("f.obj"),
        ]),
        2,
    );
    assert!(stderr.contains("unknown preset \"smile\""), "{stderr}");
    assert!(stderr.contains("happiness"), "{stderr}");
    assert!(!tmp.join("f.obj").exists() && !tmp.join("r.glb").exists());
    // Help of a subcommand.
    let stdout = ok(&mien(&[&"help", &"bake"]));
    assert!(stdout.contains("--groups"), "{stdout}");
    let stdout = ok(&mien(&[&"generate", &"--help"]));
    assert!(stdout.contains("--preset"), "{stdout}");
}

#[test]
fn help_lists_every_subcommand_and_describes_each_flag() {
    let stdout = ok(&mien(&[&"--help"]));
    println!("{stdout}");
    for word in [
        "list",
        "generate",
        "bake",
        "random-codes",
        "help",
        "--units",
        "--preset",
        "--screenshot",
        "--size",
        "--version",
        "MIEN_DEFAULT_MODEL",
        "ORT_DYLIB_PATH",
        "Exit status",
    ] {
        assert!(stdout.contains(word), "{word}: {stdout}");
    }
    assert_eq!(ok(&mien(&[&"help"])), stdout);
    // `mien help bake` and `mien bake --help`: every flag with a description.
    for args in [&["help", "bake"][..], &["bake", "--help"]] {
        let refs: Vec<&dyn AsRef<std::ffi::OsStr>> = args.iter().map(|a| a as _).collect();
        let stdout = ok(&mien(&refs));
        for (flag, words) in [
            ("--codes", "Code file"),
            ("--groups", "Preset groups"),
            ("--intensity", "intensity"),
            ("--animation", "weight animation"),
            ("--out", "RIG.glb"),
        ] {
            let line = stdout
                .lines()
                .find(|l| l.trim_start().starts_with(flag))
                .unwrap_or_else(|| panic!("{args:?}: no {flag} line in\n{stdout}"));
            assert!(
                stdout.contains(words),
                "{args:?}: {flag} ({line}) undescribed:\n{stdout}"
            );
        }
    }
    for tool in ["list", "generate", "random-codes"] {
        let stdout = ok(&mien(&[&"help", &tool]));
        assert!(stdout.contains("BUNDLE"), "{tool}: {stdout}");
    }
    let version = ok(&mien(&[&"--version"]));
    assert_eq!(
        version.trim(),
        format!("mien {}", env!("CARGO_PKG_VERSION"))
    );
}

#[test]
fn a_mistyped_subcommand_is_refused_with_a_suggestion() {
    let tmp = scratch("typo");
    let run_in = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_mien"))
            .args(args)
            .current_dir(&tmp)
            // Would it try to open a window, fail fast instead of waiting for one.
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .output()
            .expect("run mien");
        let (stdout, stderr) = text(&out);
        assert!(!stderr.contains("panicked"), "{stderr}");
        (out.status.code(), stdout, stderr)
    };
    for (args, word, suggestion) in [
        (&["frobnicate"][..], "frobnicate", None),
        (&["lsit", "ict-mae"], "lsit", Some("list")),
        (&["bak", "ict-mae", "--out", "r.glb"], "bak", Some("bake")),
        (&["generat"], "generat", Some("generate")),
        (&["help", "bkae"], "bkae", Some("bake")),
    ] {
        let (code, stdout, stderr) = run_in(args);
        assert_eq!(code, Some(2), "{args:?}:\n{stdout}\n{stderr}");
        assert!(
            stderr.starts_with("mien: error: unknown subcommand"),
            "{args:?}: {stderr}"
        );
        assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
        assert!(stderr.contains(&format!("\"{word}\"")), "{stderr}");
        if let Some(s) = suggestion {
            assert!(
                stderr.contains(&format!("did you mean \"{s}\"")),
                "{args:?}: {stderr}"
            );
        }
        assert!(
            stderr.contains("list, generate, bake, random-codes"),
            "{stderr}"
        );
    }
}

#[test]
fn an_unknown_window_preset_exits_2_before_any_window() {
    let Some(_) = ict_mae() else { return };
    let tmp = scratch("window-preset");
    let shot = tmp.join("s.png");
    let out = Command::new(env!("CARGO_BIN_EXE_mien"))
        .args(["--preset", "smile:0.5", "--screenshot"])
        .arg(&shot)
        .env_remove("MIEN_DEFAULT_MODEL")
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("run mien");
    let stderr = fails(&out, 2);
    assert!(stderr.contains("unknown preset \"smile\""), "{stderr}");
    assert!(stderr.contains("happiness"), "{stderr}");
    assert!(!shot.exists());
}

#[test]
fn a_code_of_1e30_is_refused_with_file_factor_and_index() {
    let Some(dir) = ict_mae() else { return };
    for value in ["1e30", "-3.0e38", "1e7"] {
        let codes = code_file_with_identity_2(&dir, value);
        generate_and_bake_refuse(
            &dir,
            &codes,
            &["identity[2] = ", "standard deviations from the prior mean"],
        );
    }
}

/// A binary installed with `cargo install --path crates/mien-app` lives outside the
/// checkout and runs from anywhere: it still finds the bundles and ONNX Runtime (the
/// source tree it was built from).
#[test]
fn an_installed_binary_run_from_elsewhere_finds_bundles_and_onnx_runtime() {
    let Some(_) = ict_mae() else { return };
    // Outside the checkout (the scratch folders are under target/, inside it), so that
    // nothing is found by walking up from the executable or the current folder.
    let tmp = std::env::temp_dir().join(format!("mien-installed-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let bin_dir = tmp.join("bin");
    std::fs::create_dir_all(&bin_dir).unwrap();
    let bin = bin_dir.join("mien");
    if std::fs::hard_link(env!("CARGO_BIN_EXE_mien"), &bin).is_err() {
        std::fs::copy(env!("CARGO_BIN_EXE_mien"), &bin).unwrap();
    }
    let work = tmp.join("work");
    std::fs::create_dir_all(&work).unwrap();
    let run = |args: &[&str]| {
        Command::new(&bin)
            .args(args)
            .current_dir(&work)
            .env_remove("CARGO_MANIFEST_DIR")
            .env_remove("ORT_DYLIB_PATH")
            .env_remove("MIEN_DEFAULT_MODEL")
            .output()
            .expect("run the installed mien")
    };
    let stdout = ok(&run(&["list", "ict-mae"]));
    assert!(stdout.contains("model ict-mae"), "{stdout}");
    ok(&run(&[
        "random-codes",
        "ict-mae",
        "--seed",
        "7",
        "--out",
        "face.json",
    ]));
    ok(&run(&[
        "generate",
        "ict-mae",
        "--codes",
        "face.json",
        "--preset",
        "happiness:0.8",
        "--out",
        "face.obj",
    ]));
    assert!(work.join("face.obj").is_file());
    // The GAN has no native decoder: generating needs ONNX Runtime, found in the
    // checkout's third_party/ (when scripts/setup.sh has put it there).
    let repo_ort = repo_root().join(format!(
        "third_party/onnxruntime/lib/{}",
        mien_model::runtime::ONNX_RUNTIME_LIBRARY
    ));
    if repo_root()
        .join("assets/models/ict-gan/manifest.json")
        .is_file()
        && repo_ort.is_file()
    {
        let stdout = ok(&run(&["generate", "ict-gan", "--out", "gan.obj"]));
        assert!(stdout.contains("model ict-gan"), "{stdout}");
    } else {
        println!(
            "SKIPPED the ONNX Runtime part: no ict-gan bundle or no {}",
            repo_ort.display()
        );
    }
    let _ = std::fs::remove_dir_all(&tmp);
}
