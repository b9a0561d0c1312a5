//! `mien-tests`: what the tests of several mien crates share, and (in `tests/tests/`)
//! the tests that cross crates.
//!
//! The library is test support only: the repository root, the shipped bundles, scratch
//! folders, and the external tools with the project's policy (a missing tool fails the
//! test with the install instruction, unless `MIEN_SKIP_EXTERNAL_TOOLS=1`, where the test
//! skips): the Khronos glTF validator (`tools/gltf-validator/validate.mjs`) and Blender's
//! glTF importer (`scripts/blender_check_glb.py`, followed by this crate's
//! `scripts/blender_shape_key_displacements.py`, which measures every shape key); and the
//! cropped Extended Yale B photos in `../shared/data` (never committed), read from their
//! binary PGM files.
//!
//! Must not depend on any mien crate (only on `serde_json`), so that every crate can take
//! it as a dev-dependency without a cycle; the cross-crate tests in `tests/tests/` take
//! the mien crates as dev-dependencies of their own.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The `format` field of a manifest file, if it can be read.
fn manifest_format(path: &Path) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    let json: serde_json::Value = serde_json::from_str(&text).ok()?;
    json.get("format")?.as_str().map(str::to_owned)
}

/// The repository root (the parent of this crate's folder).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .canonicalize()
        .expect("repo root")
}

/// Every face-model bundle folder under `assets/models/` (those whose `manifest.json` has
/// `"format": "mien-bundle"`; networks such as `face-normals` are `"mien-network"`),
/// sorted; prints a skip note when there is none.
pub fn bundles() -> Vec<PathBuf> {
    let dir = repo_root().join("assets/models");
    let mut out: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|it| {
            it.filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| {
                    manifest_format(&p.join("manifest.json")).as_deref() == Some("mien-bundle")
                })
                .collect()
        })
        .unwrap_or_default();
    out.sort();
    if out.is_empty() {
        println!("SKIPPED: no bundle under {}", dir.display());
    }
    out
}

/// A fresh, empty folder `<base>/<name>-<pid>-<n>`, unique per call (tests run in
/// parallel). Use [`scratch!`], which takes the calling test's `CARGO_TARGET_TMPDIR`.
pub fn scratch_in(base: &Path, name: &str) -> PathBuf {
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let dir = base.join(format!("{name}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// `scratch!("glb")`: a fresh folder `<package>-glb-…` under the calling test's
/// `CARGO_TARGET_TMPDIR` (see [`scratch_in`]).
#[macro_export]
macro_rules! scratch {
    ($name:expr) => {
        $crate::scratch_in(
            ::std::path::Path::new(env!("CARGO_TARGET_TMPDIR")),
            &format!("{}-{}", env!("CARGO_PKG_NAME"), $name),
        )
    };
}

/// The external-tool policy: `true` when the caller should skip (with
/// `MIEN_SKIP_EXTERNAL_TOOLS=1`); panics with the install instruction otherwise.
pub fn missing_tool(what: &str) -> bool {
    if std::env::var("MIEN_SKIP_EXTERNAL_TOOLS").as_deref() == Ok("1") {
        eprintln!("SKIPPED: {what} is not installed (MIEN_SKIP_EXTERNAL_TOOLS=1)");
        return true;
    }
    panic!(
        "{what} is not installed: run `scripts/setup.sh --dev` (or set MIEN_SKIP_EXTERNAL_TOOLS=1 to skip this test)"
    );
}

/// Whether `cmd arg` runs and exits successfully.
pub fn tool_works(cmd: &str, arg: &str) -> bool {
    Command::new(cmd)
        .arg(arg)
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// `None` when the Khronos validator is missing and skipping is allowed (see
/// [`missing_tool`]); `Some(())` when it is installed.
pub fn khronos_validator() -> Option<()> {
    let installed =
        repo_root().join("tools/gltf-validator/node_modules/gltf-validator/package.json");
    if (!tool_works("node", "--version") || !installed.exists())
        && missing_tool("node or the npm gltf-validator (tools/gltf-validator/node_modules)")
    {
        return None;
    }
    Some(())
}

/// Runs the Khronos validator on `glb` and returns its JSON report (messages printed),
/// or `None` when the tool is missing and skipping is allowed. Panics when the
/// validator's output is not JSON or it exits with a failure.
pub fn khronos_report(glb: &Path) -> Option<serde_json::Value> {
    khronos_validator()?;
    let out = Command::new("node")
        .arg(repo_root().join("tools/gltf-validator/validate.mjs"))
        .arg(glb)
        .output()
        .expect("run node");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let report: serde_json::Value = serde_json::from_str(&stdout)
        .unwrap_or_else(|e| panic!("validator output is not JSON ({e}):\n{stdout}\n{stderr}"));
    eprintln!("{}: {}", glb.display(), stderr.trim());
    for m in report["issues"]["messages"]
        .as_array()
        .into_iter()
        .flatten()
    {
        eprintln!(
            "  [severity {}] {} {} {}",
            m["severity"], m["code"], m["pointer"], m["message"]
        );
    }
    assert_eq!(
        report["issues"]["numErrors"],
        0,
        "{}: validator errors:\n{stdout}",
        glb.display()
    );
    assert!(
        out.status.success(),
        "{}: validate.mjs exited with {}",
        glb.display(),
        out.status
    );
    Some(report)
}

/// Imports `glb` into Blender headless through `scripts/blender_check_glb.py` with the
/// expectation `expected` (written next to it as `<stem>.expected.json`), then measures
/// every imported shape key (`tests/scripts/blender_shape_key_displacements.py`); returns
/// the report lines (the check's, then one `displacement:` line per shape key, read with
/// [`shape_key_displacements`]), or `None` when Blender is missing and skipping is
/// allowed. Panics when Blender fails or the check does not pass.
pub fn blender_check(glb: &Path, expected: &serde_json::Value) -> Option<String> {
    if !tool_works("blender", "--version") && missing_tool("blender (Debian package `blender`)") {
        return None;
    }
    let expected_path = glb.with_extension("expected.json");
    std::fs::write(
        &expected_path,
        serde_json::to_vec_pretty(expected).expect("expectation JSON"),
    )
    .expect("write the expectation");
    let out = Command::new("blender")
        .args([
            "-b",
            "--factory-startup",
            "--python-exit-code",
            "1",
            "--python",
        ])
        .arg(repo_root().join("scripts/blender_check_glb.py"))
        .arg("--python")
        .arg(repo_root().join("tests/scripts/blender_shape_key_displacements.py"))
        .arg("--")
        .arg(glb)
        .arg(&expected_path)
        .output()
        .expect("run blender");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let report: String = text
        .lines()
        .filter(|l| {
            l.starts_with("check:")
                || l.starts_with("RESULT")
                || l.starts_with("blender_check_glb")
                || l.starts_with("displacement:")
        })
        .collect::<Vec<_>>()
        .join("\n");
    eprintln!("{report}");
    assert!(
        out.status.success(),
        "blender exited with {}:\n{text}",
        out.status
    );
    assert!(
        report.contains("RESULT: PASS"),
        "Blender check failed:\n{report}"
    );
    assert!(
        report.contains("displacement: keys "),
        "the shape-key measurement did not run:\n{text}"
    );
    Some(report)
}

/// One imported shape key as Blender sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeKeyDisplacement {
    /// The key's name in Blender (the importer may have renamed it, see
    /// `scripts/blender_check_glb.py`).
    pub name: String,
    /// Largest distance of a vertex from its place in the basis, metres.
    pub max_m: f64,
}

/// The shape keys of a [`blender_check`] report, in order (the GLB's morph target order;
/// the "Basis" key not included). Panics on a malformed `displacement:` line or when the
/// count line disagrees with the lines.
pub fn shape_key_displacements(report: &str) -> Vec<ShapeKeyDisplacement> {
    let mut keys = Vec::new();
    let mut count = None;
    for line in report.lines() {
        let Some(rest) = line.strip_prefix("displacement: ") else {
            continue;
        };
        if let Some(n) = rest.strip_prefix("keys ") {
            count = Some(
                n.trim()
                    .parse::<usize>()
                    .expect("displacement: keys <count>"),
            );
            continue;
        }
        let mut parts = rest.splitn(3, ' ');
        let (Some(index), Some(max), Some(name)) = (parts.next(), parts.next(), parts.next())
        else {
            panic!("malformed line {line:?}");
        };
        assert_eq!(
            index.parse::<usize>().ok(),
            Some(keys.len()),
            "shape keys out of order: {line:?}"
        );
        let max_m: f64 = max
            .parse()
            .unwrap_or_else(|e| panic!("{line:?}: displacement {max:?}: {e}"));
        keys.push(ShapeKeyDisplacement {
            name: name.to_owned(),
            max_m,
        });
    }
    assert_eq!(
        count,
        Some(keys.len()),
        "displacement lines and their count disagree:\n{report}"
    );
    keys
}

/// Points a `mien` child process at the project's ONNX Runtime library
/// (`third_party/onnxruntime/lib`, provisioned by `scripts/setup.sh`) unless
/// `ORT_DYLIB_PATH` is already set.
pub fn ort_env(cmd: &mut Command) {
    if std::env::var_os("ORT_DYLIB_PATH").is_none() {
        let lib = repo_root().join("third_party/onnxruntime/lib");
        if let Some(so) = std::fs::read_dir(&lib).ok().and_then(|d| {
            d.filter_map(Result::ok)
                .map(|e| e.path())
                .find(|p| p.to_string_lossy().contains("libonnxruntime.so."))
        }) {
            cmd.env("ORT_DYLIB_PATH", so);
        }
    }
}

/// The cropped Extended Yale B folder: `$MIEN_YALEB_DIR`, else
/// `<repo>/../shared/data/yaleb-cropped`; `None`, with a SKIPPED note, when it is absent.
pub fn yaleb_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("MIEN_YALEB_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("../shared/data/yaleb-cropped"));
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "SKIPPED: no Yale B crops at {} (set MIEN_YALEB_DIR)",
            dir.display()
        );
        None
    }
}

/// A binary 8-bit PGM (`P5`, maxval 255, `#` comments in the header) as width, height
/// and row-major grey pixels; `None` for anything else.
pub fn read_pgm(bytes: &[u8]) -> Option<(u32, u32, Vec<u8>)> {
    let mut fields = Vec::new();
    let mut i = 0;
    while fields.len() < 4 && i < bytes.len() {
        while i < bytes.len() && bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        if i < bytes.len() && bytes[i] == b'#' {
            while i < bytes.len() && bytes[i] != b'\n' {
                i += 1;
            }
            continue;
        }
        let start = i;
        while i < bytes.len() && !bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        fields.push(std::str::from_utf8(&bytes[start..i]).ok()?.to_string());
    }
    if fields.len() < 4 || fields[0] != "P5" || fields[3] != "255" {
        return None;
    }
    let w: u32 = fields[1].parse().ok()?;
    let h: u32 = fields[2].parse().ok()?;
    let data = bytes.get(i + 1..i + 1 + (w as usize) * (h as usize))?;
    Some((w, h, data.to_vec()))
}

/// The grey pixels of Yale B crop `subject/file` (width, height, pixels), or `None` with a
/// SKIPPED note when the data is absent. Panics on a file that is not a binary PGM (the
/// test data is broken).
pub fn yaleb_grey(subject: &str, file: &str) -> Option<(u32, u32, Vec<u8>)> {
    let path = yaleb_dir()?.join(subject).join(file);
    let Ok(bytes) = std::fs::read(&path) else {
        eprintln!("SKIPPED: cannot read {}", path.display());
        return None;
    };
    Some(read_pgm(&bytes).unwrap_or_else(|| panic!("{} is not a binary PGM", path.display())))
}

/// The frontal, evenly lit crop of subject 01 (see [`yaleb_grey`]).
pub fn yaleb01_grey() -> Option<(u32, u32, Vec<u8>)> {
    yaleb_grey("yaleB01", "yaleB01_P00A+000E+00.pgm")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pgm_headers_with_comments_parse_and_other_files_do_not() {
        let mut pgm = b"P5\n# a comment\n3 2\n255\n".to_vec();
        pgm.extend([1, 2, 3, 4, 5, 6]);
        assert_eq!(read_pgm(&pgm), Some((3, 2, vec![1, 2, 3, 4, 5, 6])));
        assert_eq!(read_pgm(&pgm[..pgm.len() - 1]), None);
        assert_eq!(read_pgm(b"P2\n3 2\n255\n123456"), None);
        assert_eq!(read_pgm(b""), None);
    }

    #[test]
    fn shape_key_displacements_are_read_in_order_with_spaces_in_names() {
        let report = "check: import ok\nRESULT: PASS\n\
            displacement: 0 1.250000000e-02 jawOpen\n\
            displacement: 1 0.000000000e+00 Basis.001\n\
            displacement: 2 3.5e-03 a name with spaces\n\
            displacement: keys 3";
        let keys = shape_key_displacements(report);
        assert_eq!(keys.len(), 3);
        assert_eq!(keys[0].name, "jawOpen");
        assert_eq!(keys[0].max_m, 0.0125);
        assert_eq!(keys[2].name, "a name with spaces");
        assert_eq!(keys[2].max_m, 0.0035);
    }

    #[test]
    #[should_panic(expected = "disagree")]
    fn a_missing_shape_key_line_is_noticed() {
        shape_key_displacements("displacement: 0 1e-3 a\ndisplacement: keys 2");
    }
}
