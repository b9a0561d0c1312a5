//! Face-slot commands without a window or GPU: transfer (replace / add), locks against
//! randomize / presets / transfer / interpolation, interpolation and extrapolation,
//! exact undo, and genericity over the manifest's factors (a GAN-like 4-factor space).
//! The ICT tests read the shipped assets/models/ict-mae manifest (no ONNX Runtime
//! needed).

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::Arc;

use mien_app::editor::commands::{Command, Editor, Effect};
use mien_app::editor::faces::FACE_COUNT;
use mien_app::editor::interpolation::Endpoints;
use mien_app::editor::transfer::{
    AddReference, TransferMode, TransferOptions, default_transfer_factors,
};
use mien_app::model::{ModelInfo, find_default_bundle};
use mien_model::{CodeSpace, Codes, FactorPrior, Manifest, Preset};

/// The ict-mae model as the editor sees it (manifest only).
fn ict_mae() -> Arc<ModelInfo> {
    let dir = find_default_bundle().expect("assets/models/ict-mae");
    let text = std::fs::read_to_string(dir.join("manifest.json")).expect("manifest");
    let m = Manifest::parse(&text).expect("parse");
    Arc::new(ModelInfo {
        id: m.id.clone(),
        display_name: m.display_name.clone(),
        kind: m.kind.clone(),
        name: m.id.clone(),
        dir,
        space: CodeSpace::from_manifest(&m).expect("space"),
        component_names: ModelInfo::component_names_of(&m),
        presets: m.presets.clone(),
        backend: "none".into(),
        vertex_count: m.template.vertex_count,
    })
}

/// A GAN-like model: identity 6, expression 4, viseme 3, noise 2; presets per group.
fn gan_like() -> Arc<ModelInfo> {
    let factor = |name: &str, dim: usize, mean: f32| FactorPrior {
        name: name.into(),
        mean: vec![mean; dim],
        std: vec![0.5; dim],
    };
    let space = CodeSpace::new(vec![
        factor("identity", 6, 0.1),
        factor("expression", 4, -0.2),
        factor("viseme", 3, 0.3),
        factor("noise", 2, 0.0),
    ])
    .expect("space");
    let preset = |name: &str, group: &str, factor: &str, code: Vec<f32>| Preset {
        name: name.into(),
        group: group.into(),
        factor: factor.into(),
        code,
        description: String::new(),
    };
    Arc::new(ModelInfo {
        id: "ict-gan".into(),
        display_name: "GAN-like test model".into(),
        kind: "gan".into(),
        name: "ict-gan".into(),
        dir: PathBuf::from("/nowhere/ict-gan"),
        space,
        component_names: Vec::new(),
        presets: vec![
            preset("neutral", "emotion", "expression", vec![-0.1; 4]),
            preset(
                "happiness",
                "emotion",
                "expression",
                vec![1.0, 0.5, -0.5, 0.25],
            ),
            preset("viseme_aa", "viseme", "viseme", vec![0.9, -0.4, 0.2]),
        ],
        backend: "none".into(),
        vertex_count: 0,
    })
}

fn editor_with(info: Arc<ModelInfo>) -> Editor {
    let codes = info.space.prior_mean();
    let mut editor = Editor::default();
    editor.set_model(info, codes, 1);
    editor
}

fn codes(editor: &Editor, face: usize) -> Codes {
    editor.model.as_ref().expect("model").faces[face]
        .codes
        .clone()
}

fn locked(editor: &Editor, face: usize) -> BTreeSet<String> {
    editor.model.as_ref().expect("model").faces[face]
        .locked
        .clone()
}

/// Gives face `face` a random identity and a preset expression.
fn make_distinct(editor: &mut Editor, face: usize, seed: u64, preset: &str, t: f32) {
    editor.apply(Command::Randomize {
        face,
        factor: Some("identity".into()),
        seed,
    });
    editor.apply(Command::ApplyPreset {
        face,
        preset: preset.into(),
        intensity: t,
        merge: None,
    });
    assert!(editor.errors.is_empty(), "{:?}", editor.errors);
}

#[test]
fn a_model_opens_with_two_face_slots_at_the_prior_mean() {
    let info = ict_mae();
    let editor = editor_with(Arc::clone(&info));
    let model = editor.model.as_ref().expect("model");
    assert_eq!(model.faces.len(), FACE_COUNT);
    const { assert!(FACE_COUNT >= 2) };
    assert_ne!(model.faces[0].entry.id, model.faces[1].entry.id);
    for f in &model.faces {
        assert_eq!(f.codes, info.space.prior_mean());
    }
}

#[test]
fn transfer_replace_gives_the_target_the_source_expression_and_undo_restores_it() {
    let mut editor = editor_with(ict_mae());
    make_distinct(&mut editor, 0, 11, "happiness", 1.0);
    make_distinct(&mut editor, 1, 22, "surprise", 0.7);
    let a = codes(&editor, 0);
    let b_before = codes(&editor, 1);

    let effects = editor.apply(Command::Transfer {
        from: 0,
        to: 1,
        options: TransferOptions {
            factors: vec!["expression".into()],
            mode: TransferMode::Replace,
            ..TransferOptions::default()
        },
    });
    assert!(editor.errors.is_empty(), "{:?}", editor.errors);
    let b = codes(&editor, 1);
    assert_eq!(b.factor("expression").ok(), a.factor("expression").ok());
    assert_eq!(b.factor("identity").ok(), b_before.factor("identity").ok());
    assert_eq!(codes(&editor, 0), a, "the source is untouched");
    assert!(
        matches!(&effects[..], [Effect::DecodeFace { face: 1, codes }] if *codes == b),
        "only face B is decoded again"
    );

    // Undo restores B bit for bit; redo does the transfer again.
    editor.undo();
    let restored = codes(&editor, 1);
    for (x, y) in restored
        .values()
        .iter()
        .flatten()
        .zip(b_before.values().iter().flatten())
    {
        assert_eq!(x.to_bits(), y.to_bits());
    }
    editor.redo();
    assert_eq!(codes(&editor, 1), b);
}

/// Transfer "add" of the expression from face A to face B.
fn add_expression_a_to_b(weight: f32, reference: AddReference) -> Command {
    Command::Transfer {
        from: 0,
        to: 1,
        options: TransferOptions {
            factors: vec!["expression".into()],
            mode: TransferMode::Add,
            weight,
            reference,
        },
    }
}

#[test]
fn transfer_add_adds_the_source_offset_from_its_reference() {
    let info = ict_mae();
    let mut editor = editor_with(Arc::clone(&info));
    make_distinct(&mut editor, 0, 3, "happiness", 0.8);
    make_distinct(&mut editor, 1, 4, "anger", 0.5);
    let a = codes(&editor, 0);
    let b = codes(&editor, 1);
    let mean = info.space.factors()[1].mean.clone();
    editor.apply(add_expression_a_to_b(0.5, AddReference::PriorMean));
    let got = codes(&editor, 1);
    let ae = a.factor("expression").expect("a");
    let be = b.factor("expression").expect("b");
    for (k, g) in got.factor("expression").expect("got").iter().enumerate() {
        let want = be[k] + 0.5 * (ae[k] - mean[k]);
        assert!((g - want).abs() < 1e-6, "component {k}: {g} vs {want}");
    }
    assert_eq!(got.factor("identity").ok(), b.factor("identity").ok());

    // Relative to the neutral preset: adding a neutral source changes nothing.
    editor.undo();
    editor.apply(Command::ApplyPreset {
        face: 0,
        preset: "neutral".into(),
        intensity: 1.0,
        merge: None,
    });
    editor.apply(add_expression_a_to_b(1.0, AddReference::NeutralPreset));
    let same = codes(&editor, 1);
    for (x, y) in same
        .factor("expression")
        .expect("x")
        .iter()
        .zip(b.factor("expression").expect("y"))
    {
        assert!((x - y).abs() <= 1e-5 * (1.0 + y.abs()), "{x} vs {y}");
    }
}

#[test]
fn locked_factors_are_untouched_by_randomize_presets_transfer_and_interpolation() {
    let mut editor = editor_with(ict_mae());
    make_distinct(&mut editor, 0, 5, "happiness", 1.0);
    editor.apply(Command::SetLock {
        face: 1,
        factor: "expression".into(),
        locked: true,
    });
    assert!(locked(&editor, 1).contains("expression"));
    let b = codes(&editor, 1);

    // Randomize every unlocked factor: identity changes, expression does not.
    editor.apply(Command::Randomize {
        face: 1,
        factor: None,
        seed: 99,
    });
    let r = codes(&editor, 1);
    assert_ne!(r.factor("identity").ok(), b.factor("identity").ok());
    assert_eq!(r.factor("expression").ok(), b.factor("expression").ok());

    // Randomize only the locked factor: nothing happens, no history step.
    let steps_before = editor.undo_label();
    editor.apply(Command::Randomize {
        face: 1,
        factor: Some("expression".into()),
        seed: 7,
    });
    assert_eq!(codes(&editor, 1), r);
    assert_eq!(editor.undo_label(), steps_before);

    // A preset of the locked factor is refused with a message.
    editor.apply(Command::ApplyPreset {
        face: 1,
        preset: "surprise".into(),
        intensity: 1.0,
        merge: None,
    });
    assert_eq!(codes(&editor, 1), r);
    assert_eq!(editor.errors.len(), 1);
    assert!(
        editor.errors[0].message().contains("locked"),
        "{:?}",
        editor.errors
    );

    // Transfer into the locked factor leaves it, and says so.
    editor.apply(Command::Transfer {
        from: 0,
        to: 1,
        options: TransferOptions::default(),
    });
    assert_eq!(codes(&editor, 1), r);
    assert!(
        editor
            .notice
            .as_deref()
            .is_some_and(|n| n.contains("locked")),
        "{:?}",
        editor.notice
    );

    // Interpolation writes the unlocked factors only.
    let endpoints = Endpoints {
        a: codes(&editor, 0),
        b: editor.model.as_ref().expect("m").info.space.prior_mean(),
    };
    editor.apply(Command::Interpolate {
        face: 1,
        endpoints: Box::new(endpoints.clone()),
        t: 0.25,
        merge: None,
    });
    let i = codes(&editor, 1);
    assert_eq!(i.factor("expression").ok(), r.factor("expression").ok());
    let want = Codes::interpolate(&endpoints.a, &endpoints.b, 0.25).expect("lerp");
    assert_eq!(i.factor("identity").ok(), want.factor("identity").ok());

    // Unlock is a command too, and undoable.
    editor.apply(Command::SetLock {
        face: 1,
        factor: "expression".into(),
        locked: false,
    });
    assert!(locked(&editor, 1).is_empty());
    editor.undo();
    assert!(locked(&editor, 1).contains("expression"));
}

#[test]
fn interpolation_hits_both_end_points_and_extrapolates() {
    let info = ict_mae();
    let mut editor = editor_with(Arc::clone(&info));
    make_distinct(&mut editor, 0, 1, "happiness", 1.0);
    make_distinct(&mut editor, 1, 2, "sadness", 1.0);
    let endpoints = Endpoints {
        a: codes(&editor, 0),
        b: codes(&editor, 1),
    };
    for (t, expect) in [(0.0_f32, &endpoints.a), (1.0, &endpoints.b)] {
        editor.apply(Command::Interpolate {
            face: 0,
            endpoints: Box::new(endpoints.clone()),
            t,
            merge: Some("interp".into()),
        });
        assert_eq!(&codes(&editor, 0), expect, "t = {t}");
    }
    // t = 2: 2b − a; t = −1: 2a − b.
    for t in [2.0_f32, -1.0] {
        editor.apply(Command::Interpolate {
            face: 0,
            endpoints: Box::new(endpoints.clone()),
            t,
            merge: Some("interp".into()),
        });
        let got = codes(&editor, 0);
        for ((g, a), b) in got
            .values()
            .iter()
            .flatten()
            .zip(endpoints.a.values().iter().flatten())
            .zip(endpoints.b.values().iter().flatten())
        {
            let want = (1.0 - t) * a + t * b;
            assert!((g - want).abs() < 1e-5, "t = {t}: {g} vs {want}");
        }
    }
    // One drag = one undo step back to the start.
    editor.end_merge();
    editor.undo();
    assert_eq!(codes(&editor, 0), endpoints.a);
}

#[test]
fn restore_faces_is_one_undoable_step() {
    let info = ict_mae();
    let mut editor = editor_with(Arc::clone(&info));
    let before = editor.model.as_ref().expect("m").state();
    let mut state = before.clone();
    let mut c = info.space.prior_mean();
    c.set_component("expression", 3, 0.75).expect("set");
    state.codes[1] = c.clone();
    state.locked[0].insert("identity".into());
    state.active = 1;
    let effects = editor.apply(Command::RestoreFaces {
        state: Box::new(state.clone()),
        label: "open session".into(),
    });
    assert_eq!(effects.len(), 1, "only the changed face is decoded");
    assert_eq!(editor.model.as_ref().expect("m").state(), state);
    editor.undo();
    assert_eq!(editor.model.as_ref().expect("m").state(), before);
}

#[test]
fn everything_is_generic_over_the_factor_list() {
    let info = gan_like();
    let mut editor = editor_with(Arc::clone(&info));
    let defaults = default_transfer_factors(&info.space.prior_mean());
    assert_eq!(defaults, vec!["expression".to_owned(), "viseme".to_owned()]);

    editor.apply(Command::ApplyPreset {
        face: 0,
        preset: "viseme_aa".into(),
        intensity: 1.0,
        merge: None,
    });
    editor.apply(Command::ApplyPreset {
        face: 0,
        preset: "happiness".into(),
        intensity: 1.0,
        merge: None,
    });
    editor.apply(Command::Randomize {
        face: 1,
        factor: Some("noise".into()),
        seed: 3,
    });
    assert!(editor.errors.is_empty(), "{:?}", editor.errors);
    let a = codes(&editor, 0);
    let b = codes(&editor, 1);
    editor.apply(Command::Transfer {
        from: 0,
        to: 1,
        options: TransferOptions {
            factors: defaults,
            ..TransferOptions::default()
        },
    });
    let got = codes(&editor, 1);
    for f in ["expression", "viseme"] {
        assert_eq!(got.factor(f).ok(), a.factor(f).ok(), "{f} transferred");
    }
    for f in ["identity", "noise"] {
        assert_eq!(got.factor(f).ok(), b.factor(f).ok(), "{f} kept");
    }
    // An unknown factor is an error, not a panic, and changes nothing.
    editor.apply(Command::Transfer {
        from: 0,
        to: 1,
        options: TransferOptions {
            factors: vec!["jaw".into()],
            ..TransferOptions::default()
        },
    });
    assert_eq!(codes(&editor, 1), got);
    assert!(
        editor
            .errors
            .last()
            .is_some_and(|e| e.message().contains("jaw"))
    );
}

#[test]
fn codes_of_another_model_are_refused() {
    let mut editor = editor_with(ict_mae());
    let other = gan_like().space.prior_mean();
    let before = codes(&editor, 0);
    editor.apply(Command::SetFaceCodes {
        face: 0,
        codes: other,
        label: "paste".into(),
        merge: None,
    });
    assert_eq!(codes(&editor, 0), before);
    assert_eq!(editor.errors.len(), 1);
}

#[test]
fn switching_to_another_model_drops_its_code_steps_from_the_history() {
    let mut editor = editor_with(ict_mae());
    make_distinct(&mut editor, 0, 1, "happiness", 1.0);
    editor.apply(Command::ToggleWireframe);
    assert!(editor.can_undo());
    let info = gan_like();
    let codes = info.space.prior_mean();
    editor.set_model(info, codes, 2);
    // Only the wireframe step is left.
    editor.undo();
    assert!(!editor.view.wireframe);
    assert!(!editor.can_undo());
}

#[test]
fn interpolation_end_points_are_taken_again_when_a_face_was_edited_meanwhile() {
    use mien_app::ui::panels::faces_panel::FacesPanelState;
    let mut editor = editor_with(ict_mae());
    make_distinct(&mut editor, 0, 1, "happiness", 1.0);
    make_distinct(&mut editor, 1, 2, "sadness", 1.0);
    let mut panel = FacesPanelState::default();
    let model = |e: &Editor| e.model.clone().expect("model");
    assert!(panel.stale(&model(&editor)), "nothing captured yet");
    assert!(panel.capture(&model(&editor)));
    assert!(!panel.stale(&model(&editor)));

    // Writing into face A (end point a) by interpolating keeps the end points.
    let endpoints = panel.captured.clone().expect("captured");
    editor.apply(Command::Interpolate {
        face: 0,
        endpoints: Box::new(endpoints.clone()),
        t: 0.5,
        merge: Some("i".into()),
    });
    panel.last_written = Some((0, codes(&editor, 0)));
    assert!(
        !panel.stale(&model(&editor)),
        "continuing the same interpolation"
    );

    // Editing face B meanwhile makes them stale; so does editing A by other means.
    editor.apply(Command::Randomize {
        face: 1,
        factor: Some("expression".into()),
        seed: 77,
    });
    assert!(panel.stale(&model(&editor)));
    panel.capture(&model(&editor));
    assert!(!panel.stale(&model(&editor)));
    editor.apply(Command::ApplyPreset {
        face: 0,
        preset: "fear".into(),
        intensity: 1.0,
        merge: None,
    });
    assert!(panel.stale(&model(&editor)));
}
