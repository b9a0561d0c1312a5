//! Command application (undo/redo, loading, units) and command-line parsing, without a
//! window or GPU.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use mien_app::cli::{CliAction, CliOptions, WindowSize, parse_args};
use mien_app::editor::commands::{Command, Editor, Effect};
use mien_app::editor::document::{Document, LengthUnit, MeshSource, Slot, UnitSetting};
use mien_app::editor::loader::{LoadOutcome, LoadRequest, run_request};
use mien_app::ui::status::{FrameTimer, format_count, format_size_mm};

// ------------------------------------------------------------------------------------
// Helpers

/// A unique scratch directory under the system temp dir.
fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "mien-app-test-{name}-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0)
    ));
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// A small tetrahedron-ish OBJ whose coordinates are `scale` times a ~20-unit object.
fn write_obj(path: &Path, scale: f32) {
    let v = [
        [0.0, 0.0, 0.0],
        [20.0, 0.0, 0.0],
        [0.0, 20.0, 0.0],
        [0.0, 0.0, 20.0],
    ];
    let mut s = String::new();
    for p in v {
        s.push_str(&format!(
            "v {} {} {}\n",
            p[0] * scale,
            p[1] * scale,
            p[2] * scale
        ));
    }
    s.push_str("f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n");
    std::fs::write(path, s).expect("write obj");
}

/// Runs the load effects synchronously and feeds their outcomes back.
fn run_effects(editor: &mut Editor, effects: Vec<Effect>) {
    let mut queue = effects;
    while let Some(effect) = queue.pop() {
        if let Effect::StartLoad(request) = effect {
            let result = run_request(&request);
            let more = editor.finish_load(LoadOutcome { request, result });
            queue.extend(more);
        }
    }
}

fn load_requests(effects: &[Effect]) -> Vec<&LoadRequest> {
    effects
        .iter()
        .filter_map(|e| match e {
            Effect::StartLoad(r) => Some(r),
            Effect::MeshChanged(_) | Effect::DecodeFace { .. } => None,
        })
        .collect()
}

// ------------------------------------------------------------------------------------
// Commands

#[test]
fn toggle_wireframe_undo_redo() {
    let mut editor = Editor::new(Document::with_default_face(), UnitSetting::Auto);
    assert!(!editor.view.wireframe);
    assert!(!editor.can_undo());

    editor.apply(Command::ToggleWireframe);
    assert!(editor.view.wireframe);
    assert!(editor.can_undo());

    editor.undo();
    assert!(!editor.view.wireframe);
    assert!(editor.can_redo());

    editor.redo();
    assert!(editor.view.wireframe);

    // Setting the current value is not a history step.
    editor.apply(Command::SetWireframe(true));
    editor.undo();
    assert!(!editor.view.wireframe);
    assert!(!editor.can_undo());
}

#[test]
fn toggle_overlay_is_recorded() {
    let mut editor = Editor::default();
    let before = editor.view.show_overlay;
    editor.apply(Command::ToggleOverlay);
    assert_eq!(editor.view.show_overlay, !before);
    editor.undo();
    assert_eq!(editor.view.show_overlay, before);
}

#[test]
fn default_document_has_a_face() {
    let doc = Document::with_default_face();
    let entry = doc.primary.as_ref().expect("default face");
    assert!(entry.mesh.triangle_count() > 1000);
    assert!(matches!(entry.source, MeshSource::Builtin(_)));
    let size = entry.bounds.expect("bounds").size();
    assert!(size.x > 50.0 && size.y > 50.0, "face-sized in mm: {size}");
}

#[test]
fn open_file_loads_and_can_be_undone() {
    let dir = scratch_dir("open");
    let path = dir.join("small.obj");
    write_obj(&path, 1.0); // ~20 units → detected as centimetres

    let mut editor = Editor::new(Document::with_default_face(), UnitSetting::Auto);
    let default_id = editor.document.primary.as_ref().map(|e| e.id);

    let effects = editor.apply(Command::OpenFile {
        path: path.clone(),
        slot: Slot::Primary,
    });
    assert_eq!(load_requests(&effects).len(), 1);
    assert!(editor.is_loading());
    run_effects(&mut editor, effects);
    assert!(!editor.is_loading());
    assert!(editor.errors.is_empty(), "{:?}", editor.errors);

    let entry = editor.document.primary.clone().expect("loaded");
    assert_eq!(entry.path(), Some(path.as_path()));
    assert_eq!(entry.mesh.triangle_count(), 4);
    assert_eq!(entry.units.applied, LengthUnit::Centimetre);
    assert_eq!(entry.units.detected, Some(LengthUnit::Centimetre));
    assert_eq!(entry.units.describe(), "detected: cm → converted to mm");
    let size = entry.bounds.expect("bounds").size();
    assert!((size.x - 200.0).abs() < 1e-3, "20 cm = 200 mm, got {size}");

    // Undo brings the default face back, redo the file.
    editor.undo();
    assert_eq!(editor.document.primary.as_ref().map(|e| e.id), default_id);
    editor.redo();
    assert_eq!(
        editor.document.primary.as_ref().map(|e| e.id),
        Some(entry.id)
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn set_units_rescales_and_undo_restores() {
    let dir = scratch_dir("units");
    let path = dir.join("small.obj");
    write_obj(&path, 1.0);

    let mut editor = Editor::new(Document::default(), UnitSetting::Auto);
    let effects = editor.apply(Command::OpenFile {
        path,
        slot: Slot::Primary,
    });
    run_effects(&mut editor, effects);
    let width = |e: &Editor| {
        e.document
            .primary
            .as_ref()
            .and_then(|m| m.bounds)
            .map(|b| b.size().x)
            .unwrap_or(f32::NAN)
    };
    assert!((width(&editor) - 200.0).abs() < 1e-3);

    // Override: millimetres → 20 mm wide.
    let effects = editor.apply(Command::SetUnits(UnitSetting::Fixed(
        LengthUnit::Millimetre,
    )));
    assert_eq!(editor.units, UnitSetting::Fixed(LengthUnit::Millimetre));
    assert_eq!(load_requests(&effects).len(), 1);
    run_effects(&mut editor, effects);
    assert!((width(&editor) - 20.0).abs() < 1e-4, "{}", width(&editor));
    let units = editor
        .document
        .primary
        .as_ref()
        .map(|e| e.units)
        .expect("units");
    assert_eq!(units.applied, LengthUnit::Millimetre);
    assert!(
        units.describe().starts_with("override: mm"),
        "{}",
        units.describe()
    );

    // Metres → 20 m.
    let effects = editor.apply(Command::SetUnits(UnitSetting::Fixed(LengthUnit::Metre)));
    run_effects(&mut editor, effects);
    assert!((width(&editor) - 20_000.0).abs() < 1e-1);

    // Undo twice: back to mm, then Auto (cm).
    let effects = editor.undo();
    run_effects(&mut editor, effects);
    assert!((width(&editor) - 20.0).abs() < 1e-4);
    let effects = editor.undo();
    run_effects(&mut editor, effects);
    assert_eq!(editor.units, UnitSetting::Auto);
    assert!((width(&editor) - 200.0).abs() < 1e-3);

    // Loading with a fixed unit from the start.
    let mut fixed = Editor::new(Document::default(), UnitSetting::Fixed(LengthUnit::Metre));
    let dir2 = scratch_dir("units-fixed");
    let p2 = dir2.join("m.obj");
    write_obj(&p2, 1.0);
    let effects = fixed.apply(Command::OpenFile {
        path: p2,
        slot: Slot::Primary,
    });
    run_effects(&mut fixed, effects);
    assert!((width(&fixed) - 20_000.0).abs() < 1e-1);
    let _ = std::fs::remove_dir_all(dir);
    let _ = std::fs::remove_dir_all(dir2);
}

#[test]
fn garbage_file_reports_error_and_keeps_previous_mesh() {
    let dir = scratch_dir("garbage");
    let garbage = dir.join("scan.ply");
    std::fs::write(
        &garbage,
        b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999999\n\x00\x01garbage",
    )
    .expect("write");
    let not_a_mesh = dir.join("notes.obj");
    std::fs::write(&not_a_mesh, "this is not an obj file\nf 1 2 3\n").expect("write");
    let missing = dir.join("does-not-exist.glb");

    let mut editor = Editor::new(Document::with_default_face(), UnitSetting::Auto);
    let previous = editor.document.primary.clone().expect("default face");

    for (i, path) in [garbage, not_a_mesh, missing].into_iter().enumerate() {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let effects = editor.apply(Command::OpenFile {
            path,
            slot: Slot::Primary,
        });
        run_effects(&mut editor, effects);
        assert_eq!(editor.errors.len(), i + 1, "one error per failed open");
        let report = editor.errors.last().expect("error");
        let message = report.message();
        assert!(
            message.starts_with(&format!("Could not open {name}: ")),
            "message names the file: {message}"
        );
        assert!(
            report.chain.len() >= 2,
            "the full context chain is kept: {:?}",
            report.chain
        );
        let current = editor.document.primary.as_ref().expect("still a mesh");
        assert!(
            Arc::ptr_eq(current, &previous),
            "previous mesh stays loaded"
        );
        assert!(!editor.is_loading());
    }
    assert!(!editor.can_undo(), "failed opens are not history steps");

    let first = editor.errors.first().map(|e| e.id).expect("id");
    editor.dismiss_error(first);
    assert_eq!(editor.errors.len(), 2);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn newer_request_supersedes_older_one() {
    let dir = scratch_dir("stale");
    let a = dir.join("a.obj");
    let b = dir.join("b.obj");
    write_obj(&a, 1.0);
    write_obj(&b, 2.0);
    let mut editor = Editor::new(Document::default(), UnitSetting::Auto);
    let first = editor.apply(Command::OpenFile {
        path: a,
        slot: Slot::Primary,
    });
    let second = editor.apply(Command::OpenFile {
        path: b.clone(),
        slot: Slot::Primary,
    });
    // The second finishes first, then the stale first one arrives.
    run_effects(&mut editor, second);
    run_effects(&mut editor, first);
    let entry = editor.document.primary.as_ref().expect("loaded");
    assert_eq!(entry.path(), Some(b.as_path()));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn overlay_slot_and_close() {
    let dir = scratch_dir("overlay");
    let a = dir.join("overlay.obj");
    write_obj(&a, 1.0);
    let mut editor = Editor::new(Document::with_default_face(), UnitSetting::Auto);
    let effects = editor.apply(Command::OpenFile {
        path: a,
        slot: Slot::Overlay,
    });
    run_effects(&mut editor, effects);
    assert!(editor.document.overlay.is_some());
    assert!(editor.document.primary.is_some());
    editor.apply(Command::ReplaceMesh {
        slot: Slot::Overlay,
        entry: None,
    });
    assert!(editor.document.overlay.is_none());
    editor.undo();
    assert!(editor.document.overlay.is_some());
    let _ = std::fs::remove_dir_all(dir);
}

// ------------------------------------------------------------------------------------
// CLI

fn run_options(args: &[&str]) -> CliOptions {
    match parse_args(args.iter().copied()) {
        Ok(CliAction::Run(o)) => o,
        other => panic!("expected Run for {args:?}, got {other:?}"),
    }
}

#[test]
fn cli_defaults() {
    let o = run_options(&[]);
    assert_eq!(o, CliOptions::default());
    assert_eq!(o.units, UnitSetting::Auto);
    assert!(o.path.is_none() && o.screenshot.is_none() && o.size.is_none());
}

#[test]
fn cli_all_flags() {
    let o = run_options(&[
        "scan.ply",
        "--units",
        "cm",
        "--screenshot",
        "out/shot.png",
        "--size",
        "1280x800",
    ]);
    assert_eq!(o.path, Some(PathBuf::from("scan.ply")));
    assert_eq!(o.units, UnitSetting::Fixed(LengthUnit::Centimetre));
    assert_eq!(o.screenshot, Some(PathBuf::from("out/shot.png")));
    assert_eq!(
        o.size,
        Some(WindowSize {
            width: 1280,
            height: 800
        })
    );

    let o = run_options(&["--units=MM", "--size=640X480", "face.obj"]);
    assert_eq!(o.units, UnitSetting::Fixed(LengthUnit::Millimetre));
    assert_eq!(o.path, Some(PathBuf::from("face.obj")));
    assert_eq!(
        o.size,
        Some(WindowSize {
            width: 640,
            height: 480
        })
    );
    assert_eq!(
        run_options(&["--units", "m"]).units,
        UnitSetting::Fixed(LengthUnit::Metre)
    );
    assert_eq!(run_options(&["--units", "auto"]).units, UnitSetting::Auto);
    assert_eq!(
        run_options(&["--", "--weird-name.obj"]).path,
        Some(PathBuf::from("--weird-name.obj"))
    );
}

#[test]
fn cli_help_and_version() {
    assert_eq!(parse_args(["--help"]).ok(), Some(CliAction::PrintHelp));
    assert_eq!(parse_args(["-h"]).ok(), Some(CliAction::PrintHelp));
    assert_eq!(parse_args(["-V"]).ok(), Some(CliAction::PrintVersion));
    assert_eq!(
        parse_args(["--version"]).ok(),
        Some(CliAction::PrintVersion)
    );
    assert_eq!(parse_args(["help"]).ok(), Some(CliAction::PrintHelp));
    for args in [&["help", "bake"][..], &["bake", "--help"], &["bake", "-h"]] {
        match parse_args(args.iter().copied()) {
            Ok(CliAction::PrintToolHelp(text)) => {
                assert!(text.contains("--intensity"), "{args:?}: {text}")
            }
            other => panic!("{args:?}: {other:?}"),
        }
    }
    let help = mien_app::cli::help();
    for name in mien_app::cli::subcommands() {
        assert!(help.contains(&name), "{name}: {help}");
    }
}

#[test]
fn cli_errors() {
    let err = |args: &[&str]| {
        parse_args(args.iter().copied())
            .err()
            .map(|e| format!("{e:#}"))
            .unwrap_or_else(|| panic!("expected an error for {args:?}"))
    };
    assert!(err(&["--units", "inch"]).contains("unknown unit"));
    assert!(err(&["--units"]).contains("needs a value"));
    assert!(err(&["--size", "big"]).contains("WIDTHxHEIGHT"));
    assert!(err(&["--size", "10x10"]).contains("between"));
    assert!(err(&["--size", "800xabc"]).contains("invalid height"));
    assert!(err(&["--frobnicate"]).contains("unknown option"));
    assert!(err(&["a.obj", "b.obj"]).contains("only one mesh path"));
    assert!(err(&["--size", "800xabc"]).starts_with("--size: "));
}

#[test]
fn cli_a_word_that_is_no_file_is_an_unknown_subcommand() {
    let err = |args: &[&str]| {
        parse_args(args.iter().copied())
            .err()
            .map(|e| format!("{e:#}"))
            .unwrap_or_else(|| panic!("expected an error for {args:?}"))
    };
    let e = err(&["frobnicate"]);
    assert!(e.starts_with("unknown subcommand \"frobnicate\""), "{e}");
    assert!(!e.contains("did you mean"), "{e}");
    assert!(err(&["lsit"]).contains("did you mean \"list\""));
    assert!(err(&["random-code", "x"]).contains("did you mean \"random-codes\""));
    assert!(err(&["--units", "cm", "list"]).contains("give it first"));
    // A path with an extension, or one that exists, still opens the window (a missing
    // mesh is reported there, as before); so does anything after `--`.
    for path in ["missing-scan.ply", "missing/scan", "./frobnicate"] {
        assert_eq!(run_options(&[path]).path, Some(PathBuf::from(path)));
    }
    assert_eq!(
        run_options(&["--", "frobnicate"]).path,
        Some(PathBuf::from("frobnicate"))
    );
    let dir = scratch_dir("cli-word");
    let file = dir.join("scan");
    std::fs::write(&file, "not a mesh").unwrap();
    let o = run_options(&[file.to_str().unwrap()]);
    assert_eq!(o.path, Some(file));
    let _ = std::fs::remove_dir_all(dir);
}

// ------------------------------------------------------------------------------------
// Status formatting

#[test]
fn status_formatting() {
    assert_eq!(format_count(0), "0");
    assert_eq!(format_count(999), "999");
    assert_eq!(format_count(1000), "1,000");
    assert_eq!(format_count(2_000_000), "2,000,000");
    assert_eq!(
        format_size_mm(glam::Vec3::new(152.34, 210.0, 1500.0)),
        "152.3 × 210.0 × 1500 mm"
    );
    let mut t = FrameTimer::default();
    assert_eq!(t.smoothed_ms(), None);
    t.add_sample(10.0);
    t.add_sample(20.0);
    let s = t.smoothed_ms().expect("sample");
    assert!(s > 10.0 && s < 20.0);
    t.add_sample(f32::NAN);
    assert_eq!(t.smoothed_ms(), Some(s));
}

#[test]
fn unit_setting_parse_and_labels() {
    for s in UnitSetting::ALL {
        assert_eq!(UnitSetting::parse(s.label()), Some(s));
    }
    assert_eq!(
        UnitSetting::parse("Centimetres"),
        Some(UnitSetting::Fixed(LengthUnit::Centimetre))
    );
    assert_eq!(UnitSetting::parse("ft"), None);
}

#[test]
fn set_units_while_loading_reloads_with_new_units() {
    let dir = scratch_dir("units-pending");
    let path = dir.join("pending.obj");
    write_obj(&path, 1.0);
    let mut editor = Editor::new(Document::with_default_face(), UnitSetting::Auto);
    let open = editor.apply(Command::OpenFile {
        path: path.clone(),
        slot: Slot::Primary,
    });
    // Change the unit before the load finishes: the file is requested again.
    let again = editor.apply(Command::SetUnits(UnitSetting::Fixed(
        LengthUnit::Millimetre,
    )));
    let requests = load_requests(&again);
    assert_eq!(requests.len(), 1);
    assert_eq!(
        requests[0].units,
        UnitSetting::Fixed(LengthUnit::Millimetre)
    );
    run_effects(&mut editor, open); // stale: dropped
    run_effects(&mut editor, again);
    let entry = editor.document.primary.as_ref().expect("loaded");
    assert_eq!(entry.path(), Some(path.as_path()));
    assert_eq!(entry.units.applied, LengthUnit::Millimetre);
    // Opening the file is one history step, the unit change another.
    assert!(editor.can_undo());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn cli_preset() {
    use mien_app::cli::PresetArg;
    let o = run_options(&["--preset", "happiness"]);
    assert_eq!(
        o.preset,
        Some(PresetArg {
            name: "happiness".into(),
            intensity: 1.0
        })
    );
    let o = run_options(&["--preset=surprise:0.5"]);
    assert_eq!(
        o.preset,
        Some(PresetArg {
            name: "surprise".into(),
            intensity: 0.5
        })
    );
    for bad in [
        &["--preset", "x:abc"][..],
        &["--preset", ":1"],
        &["--preset", "x:NaN"],
    ] {
        assert!(parse_args(bad.iter().copied()).is_err(), "{bad:?}");
    }
}
