//! Broken bundles are refused with messages that name the file and the field.
//! Each test copies the tiny bundle to a temporary folder and breaks one thing.

mod common;

use common::*;
use mien_model::{Bundle, ModelError};
use serde_json::json;

fn refused(dir: &std::path::Path) -> String {
    let e = Bundle::open(dir).expect_err("the broken bundle must be refused");
    let msg = e.to_string();
    println!("refused: {msg}");
    let _ = std::fs::remove_dir_all(dir);
    msg
}

#[test]
fn corrupted_onnx_is_refused_naming_the_file() {
    let dir = copy_tiny_bundle("corrupt-onnx");
    std::fs::write(
        dir.join("decoder.onnx"),
        b"this is not a protobuf \x00\x01\x02 garbage",
    )
    .unwrap();
    let path = dir.join("decoder.onnx");
    let e = Bundle::open(&dir).unwrap_err();
    assert!(matches!(e, ModelError::InvalidOnnx { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.starts_with(&format!("{}: not a valid ONNX model: ", path.display())),
        "{msg}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn truncated_encoder_is_refused_naming_the_file() {
    let dir = copy_tiny_bundle("truncated-encoder");
    let bytes = std::fs::read(dir.join("encoder.onnx")).unwrap();
    std::fs::write(dir.join("encoder.onnx"), &bytes[..bytes.len() / 2]).unwrap();
    let msg = refused(&dir);
    assert!(
        msg.contains("encoder.onnx: not a valid ONNX model"),
        "{msg}"
    );
}

#[test]
fn missing_files_are_refused() {
    for file in [
        "decoder.onnx",
        "template.obj",
        "multilinear.bin",
        "encoder.onnx",
        "MODEL_CARD.md",
    ] {
        let dir = copy_tiny_bundle(&format!("missing-{file}"));
        std::fs::remove_file(dir.join(file)).unwrap();
        let path = dir.join(file);
        let msg = refused(&dir);
        assert!(
            msg.starts_with(&format!("{}: file is missing", path.display())),
            "{msg}"
        );
    }
    let msg = refused(&std::env::temp_dir().join("mien-model-test-no-such-bundle"));
    assert!(
        msg.contains("manifest.json: file is missing") && msg.contains("does not exist"),
        "{msg}"
    );
}

#[test]
fn wrong_shape_in_manifest_is_refused() {
    let dir = copy_tiny_bundle("wrong-shape");
    edit_manifest(&dir, |m| {
        m["graphs"]["decoder"]["inputs"][1]["shape"] = json!([-1, 5])
    });
    let msg = refused(&dir);
    assert!(
        msg.contains("manifest.json: graphs.decoder.inputs[1].shape"),
        "{msg}"
    );

    let dir = copy_tiny_bundle("wrong-output-shape");
    edit_manifest(&dir, |m| {
        m["graphs"]["decoder"]["outputs"][0]["shape"] = json!([-1, 51, 3])
    });
    let msg = refused(&dir);
    assert!(
        msg.contains("graphs.decoder.outputs[0].shape") && msg.contains("[-1, 50, 3]"),
        "{msg}"
    );
}

#[test]
fn manifest_that_disagrees_with_the_graph_is_refused() {
    // Consistent manifest (dims, priors, presets all say identity has 5 components), but the
    // ONNX graph takes 4: the graph check must catch it.
    let dir = copy_tiny_bundle("graph-mismatch");
    edit_manifest(&dir, |m| {
        m["factors"][0]["dim"] = json!(5);
        m["factors"][0]["prior"]["mean"]
            .as_array_mut()
            .unwrap()
            .push(json!(0.0));
        m["factors"][0]["prior"]["std"]
            .as_array_mut()
            .unwrap()
            .push(json!(1.0));
        m["presets"][1]["code"]
            .as_array_mut()
            .unwrap()
            .push(json!(0.0));
        m["graphs"]["decoder"]["inputs"][0]["shape"] = json!([-1, 5]);
        m["graphs"]["encoder"]["outputs"][0]["shape"] = json!([-1, 5]);
        m.as_object_mut().unwrap().remove("native");
    });
    let path = dir.join("decoder.onnx");
    let msg = refused(&dir);
    assert!(
        msg.starts_with(&format!(
            "{}: graph does not match graphs.decoder.inputs",
            path.display()
        )),
        "{msg}"
    );
    assert!(msg.contains("[-1, 4]"), "{msg}");

    let dir = copy_tiny_bundle("renamed-output");
    edit_manifest(&dir, |m| {
        m["graphs"]["decoder"]["outputs"][0]["name"] = json!("positions")
    });
    let msg = refused(&dir);
    assert!(
        msg.contains("decoder.onnx: graph does not match graphs.decoder.outputs")
            && msg.contains("positions"),
        "{msg}"
    );
}

#[test]
fn nan_prior_is_refused() {
    // Python's json.dump writes a bare NaN.
    let dir = copy_tiny_bundle("nan-prior");
    edit_manifest(&dir, |m| {
        m["factors"][0]["prior"]["std"][2] = json!(12345.5)
    });
    patch_manifest_text(&dir, "12345.5", "NaN");
    let msg = refused(&dir);
    assert!(
        msg.contains("manifest.json: factors[0].prior.std[2]: is NaN"),
        "{msg}"
    );

    let dir = copy_tiny_bundle("inf-preset");
    edit_manifest(&dir, |m| m["presets"][1]["code"][0] = json!(12345.5));
    patch_manifest_text(&dir, "12345.5", "-Infinity");
    let msg = refused(&dir);
    assert!(msg.contains("presets[1].code[0]: is -inf"), "{msg}");

    let dir = copy_tiny_bundle("null-mean");
    edit_manifest(&dir, |m| {
        m["factors"][1]["prior"]["mean"][2] = serde_json::Value::Null
    });
    let msg = refused(&dir);
    assert!(msg.contains("factors[1].prior.mean[2]: is NaN"), "{msg}");

    let dir = copy_tiny_bundle("zero-std");
    edit_manifest(&dir, |m| m["factors"][1]["prior"]["std"][0] = json!(0.0));
    let msg = refused(&dir);
    assert!(
        msg.contains("factors[1].prior.std[0]") && msg.contains("> 0"),
        "{msg}"
    );

    let dir = copy_tiny_bundle("short-mean");
    edit_manifest(&dir, |m| {
        m["factors"][0]["prior"]["mean"]
            .as_array_mut()
            .unwrap()
            .pop();
    });
    let msg = refused(&dir);
    assert!(
        msg.contains("factors[0].prior.mean: has 3 values") && msg.contains("dim 4"),
        "{msg}"
    );
}

#[test]
fn unknown_factor_in_preset_is_refused() {
    let dir = copy_tiny_bundle("preset-factor");
    edit_manifest(&dir, |m| m["presets"][0]["factor"] = json!("emotion"));
    let msg = refused(&dir);
    assert!(
        msg.contains(
            "manifest.json: presets[0].factor: preset \"smile\" names unknown factor \"emotion\""
        ),
        "{msg}"
    );
    assert!(msg.contains("identity, expression"), "{msg}");

    let dir = copy_tiny_bundle("preset-len");
    edit_manifest(&dir, |m| m["presets"][0]["code"] = json!([1.0]));
    let msg = refused(&dir);
    assert!(msg.contains("presets[0].code"), "{msg}");
}

#[test]
fn format_rules_are_enforced() {
    for (field, value, expect) in [
        ("format", json!("other"), "format: expected \"mien-bundle\""),
        ("format_version", json!(2), "format_version"),
        ("units", json!("cm"), "units: expected \"mm\""),
    ] {
        let dir = copy_tiny_bundle(&format!("rule-{field}"));
        edit_manifest(&dir, |m| m[field] = value);
        let msg = refused(&dir);
        assert!(msg.contains(expect), "{msg}");
    }
    let dir = copy_tiny_bundle("landmark");
    edit_manifest(&dir, |m| m["template"]["landmarks"][3] = json!(50));
    let msg = refused(&dir);
    assert!(
        msg.contains("template.landmarks[3]") && msg.contains("out of range"),
        "{msg}"
    );

    let dir = copy_tiny_bundle("vertex-count");
    edit_manifest(&dir, |m| {
        m["template"]["vertex_count"] = json!(49);
        m["template"]["landmarks"] = json!([0, 1]);
        m["graphs"]["decoder"]["outputs"][0]["shape"] = json!([-1, 49, 3]);
        m.as_object_mut().unwrap().remove("native");
    });
    let msg = refused(&dir);
    assert!(
        msg.contains("template.obj: invalid template mesh: has 50 vertices") && msg.contains("49"),
        "{msg}"
    );

    let dir = copy_tiny_bundle("seam");
    let obj = std::fs::read_to_string(dir.join("template.obj")).unwrap();
    let obj = obj.replacen("f 1/1 2/2 12/12", "f 1/1 2/3 12/12", 1);
    std::fs::write(dir.join("template.obj"), obj).unwrap();
    let msg = refused(&dir);
    assert!(
        msg.contains("template.obj: invalid template mesh: has UV or normal seams"),
        "{msg}"
    );

    let dir = copy_tiny_bundle("garbage-obj");
    std::fs::write(dir.join("template.obj"), "v 1 2 three\n").unwrap();
    let msg = refused(&dir);
    assert!(
        msg.contains("template.obj: invalid template mesh:"),
        "{msg}"
    );

    let dir = copy_tiny_bundle("escape");
    edit_manifest(&dir, |m| {
        m["graphs"]["decoder"]["file"] = json!("../decoder.onnx")
    });
    let msg = refused(&dir);
    assert!(
        msg.contains("graphs.decoder.file") && msg.contains("inside the bundle folder"),
        "{msg}"
    );

    let dir = copy_tiny_bundle("syntax");
    std::fs::write(dir.join("manifest.json"), "{ \"format\": ").unwrap();
    let msg = refused(&dir);
    assert!(
        msg.contains("manifest.json: not a valid bundle manifest"),
        "{msg}"
    );
}

#[test]
fn native_tensors_are_checked() {
    let dir = copy_tiny_bundle("native-offset");
    edit_manifest(&dir, |m| {
        m["native"]["tensors"]["core"]["offset"] = json!(5600)
    });
    let msg = refused(&dir);
    assert!(
        msg.contains("native.tensors.core") && msg.contains("outside"),
        "{msg}"
    );

    let dir = copy_tiny_bundle("native-shape");
    edit_manifest(&dir, |m| {
        m["native"]["tensors"]["core"]["shape"] = json!([8, 3, 4])
    });
    let msg = refused(&dir);
    assert!(
        msg.contains("native.tensors.core.shape") && msg.contains("[8, 4, 3]"),
        "{msg}"
    );

    let dir = copy_tiny_bundle("native-nan");
    let mut bytes = std::fs::read(dir.join("multilinear.bin")).unwrap();
    bytes[600..604].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(dir.join("multilinear.bin"), bytes).unwrap();
    let msg = refused(&dir);
    assert!(
        msg.contains("multilinear.bin: native.tensors.basis[0]: is NaN"),
        "{msg}"
    );
}

#[test]
fn nan_code_is_refused() {
    let b = Bundle::open_with(
        tiny_bundle(),
        &mien_model::BundleOptions {
            onnx_runtime: false,
            ..Default::default()
        },
    )
    .unwrap();
    let space = b.code_space();
    let e = space
        .codes(vec![vec![0.0, f32::NAN, 0.0, 0.0], vec![0.0; 3]])
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "code identity[1] is not a finite number (NaN)"
    );
    let mut c = b.mean_codes();
    let e = c.set_component("expression", 2, f32::INFINITY).unwrap_err();
    assert_eq!(
        e.to_string(),
        "code expression[2] is not a finite number (inf)"
    );
    assert!(c.set_factor("expression", &[0.0, f32::NAN, 0.0]).is_err());
    assert_eq!(c, b.mean_codes(), "a refused edit changes nothing");
    let e = space.codes(vec![vec![0.0; 4], vec![0.0; 2]]).unwrap_err();
    assert!(e.to_string().contains("expected 3 values, got 2"), "{e}");
}
