//! The GAN bundle `assets/models/ict-gan/` (kind "gan": four factors, label presets, no
//! encoder) with the real ONNX Runtime, against the PyTorch reference
//! `training/tests/fixtures/gan_reference.json` written by
//! `python -m mien_training.export.gan_bundle`.
//!
//! Tolerance: the fixture holds PyTorch's float32 forward pass of the *same* fp16-rounded
//! weights that `decoder.onnx` stores (ONNX Runtime folds the fp16 → float32 casts), so the
//! only differences are float32 summation order and kernel choices (MLAS vs PyTorch's
//! GEMM), about 1e-5 mm on ~100 mm coordinates. `tolerance_mm` (1e-3 mm = 1 µm) leaves a
//! margin of ~30× over that and is still well below the effect of the fp16 rounding
//! itself (the fixture records it per case; the test checks it exceeds the tolerance), so
//! the test would catch a bundle exported from other weights or without the rounding.
//!
//! The GAN test skips with a message only while the bundle folder is absent; a bundle
//! without its fixture is an error.

mod common;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use mien_model::{Bundle, Codes};

const FACTORS: [(&str, usize); 4] = [
    ("identity", 65),
    ("expression", 20),
    ("viseme", 10),
    ("noise", 5),
];

fn gan_inputs() -> Option<(PathBuf, serde_json::Value)> {
    let bundle = common::repo_root().join("assets/models/ict-gan");
    if !bundle.join("manifest.json").is_file() {
        println!(
            "SKIPPED: {} does not exist (export it with `python -m mien_training.export.gan_bundle`)",
            bundle.display()
        );
        return None;
    }
    let fixture = common::repo_root().join("training/tests/fixtures/gan_reference.json");
    let text = std::fs::read_to_string(&fixture).unwrap_or_else(|e| {
        panic!(
            "{} is missing ({e}); the exporter writes it with the bundle",
            fixture.display()
        )
    });
    Some((bundle, serde_json::from_str(&text).unwrap()))
}

/// The codes of one fixture case, and a check that its named presets are the manifest's.
fn case_codes(b: &Bundle, case: &serde_json::Value) -> Codes {
    let space = b.code_space().clone();
    let values: Vec<Vec<f32>> = FACTORS
        .iter()
        .map(|(f, _)| common::floats(&case["codes"][*f]))
        .collect();
    let codes = space.codes(values).unwrap();
    // Applying the named presets at intensity 1 to the prior mean gives the same codes.
    let mut from_presets = b.mean_codes();
    if let Some(presets) = case["presets"].as_object() {
        for (factor, name) in presets {
            let p = b.preset(name.as_str().unwrap()).unwrap();
            assert_eq!(&p.factor, factor);
            from_presets.apply_preset(p, 1.0).unwrap();
        }
        for (f, _) in FACTORS {
            if presets.contains_key(f) {
                assert_eq!(
                    from_presets.factor(f).unwrap(),
                    codes.factor(f).unwrap(),
                    "{}: preset codes of {f} differ from the manifest",
                    case["name"]
                );
            }
        }
    }
    codes
}

#[test]
fn ict_gan_factors_presets_and_no_encoder() {
    let Some((dir, doc)) = gan_inputs() else {
        return;
    };
    let mut b = Bundle::open(&dir).unwrap();
    let m = b.manifest();
    assert_eq!(m.id, "ict-gan");
    assert_eq!(m.kind, "gan");
    assert!(m.graphs.encoder.is_none() && m.heightmap.is_none() && m.native.is_none());
    assert_eq!(
        b.vertex_count(),
        doc["vertex_count"].as_u64().unwrap() as usize
    );
    assert_eq!(b.template().vertex_count(), b.vertex_count());
    let factors: Vec<(&str, usize)> = b
        .code_space()
        .factors()
        .iter()
        .map(|f| (f.name.as_str(), f.dim()))
        .collect();
    assert_eq!(factors, FACTORS);
    for f in b.code_space().factors() {
        assert!(f.mean.iter().all(|&v| v == 0.0), "{}: prior mean 0", f.name);
        assert!(f.std.iter().all(|&v| v > 0.0), "{}: prior std > 0", f.name);
    }
    let mut groups: BTreeMap<&str, Vec<(&str, &str)>> = BTreeMap::new();
    for p in b.presets() {
        groups
            .entry(p.group.as_str())
            .or_default()
            .push((p.name.as_str(), p.factor.as_str()));
    }
    let emotions = &groups["emotion"];
    assert_eq!(emotions.len(), 7, "{emotions:?}");
    assert!(emotions.iter().all(|(_, f)| *f == "expression"));
    for e in [
        "neutral",
        "anger",
        "disgust",
        "fear",
        "happiness",
        "sadness",
        "surprise",
    ] {
        assert!(
            emotions.iter().any(|(n, _)| *n == e),
            "no emotion preset {e}"
        );
    }
    let visemes = &groups["viseme"];
    assert_eq!(visemes.len(), 15, "{visemes:?}");
    assert!(
        visemes
            .iter()
            .all(|(n, f)| *f == "viseme" && n.starts_with("viseme_"))
    );
    assert!(visemes.iter().any(|(n, _)| *n == "viseme_sil"));
    println!(
        "ict-gan presets: {:?}",
        groups
            .iter()
            .map(|(g, v)| (*g, v.len()))
            .collect::<Vec<_>>()
    );
    assert!(b.encoder_mut().is_none());

    // Every preset decodes to a finite face inside a 1 m box; emotions move the face.
    let n = b.vertex_count();
    let mut neutral = vec![0.0f32; 3 * n];
    let mut codes = b.mean_codes();
    codes
        .apply_preset(b.preset("neutral").unwrap(), 1.0)
        .unwrap();
    b.decode_into(&codes, &mut neutral).unwrap();
    let mut x = vec![0.0f32; 3 * n];
    let presets = b.presets().to_vec();
    for p in &presets {
        let mut codes = b.mean_codes();
        codes.apply_preset(p, 1.0).unwrap();
        b.decode_into(&codes, &mut x).unwrap();
        assert!(
            x.iter().all(|v| v.is_finite() && v.abs() < 500.0),
            "{}: vertices out of range",
            p.name
        );
        if p.group == "emotion" && p.name != "neutral" {
            let moved = common::max_abs_diff(&x, &neutral);
            println!("{}: max |Δ| vs neutral {moved:.2} mm", p.name);
            assert!(
                moved > 0.1,
                "{} does not move the face ({moved} mm)",
                p.name
            );
        }
    }
}

#[test]
fn ict_gan_matches_pytorch() {
    let Some((dir, doc)) = gan_inputs() else {
        return;
    };
    let mut b = Bundle::open(&dir).unwrap();
    let n = b.vertex_count();
    let tolerance = doc["tolerance_mm"].as_f64().unwrap();
    assert!(
        tolerance <= 1e-3,
        "fixture tolerance {tolerance} mm is looser than justified"
    );
    let indices: Vec<usize> = doc["vertex_indices"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i.as_u64().unwrap() as usize)
        .collect();
    assert!(indices.iter().all(|&i| i < n) && indices.len() > 100);
    let cases = doc["cases"].as_array().unwrap();
    assert!(cases.len() >= 8);
    let mut x = vec![0.0f32; 3 * n];
    let (mut worst, mut fp16_effect) = (0.0f64, 0.0f64);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let codes = case_codes(&b, case);
        b.decoder_mut()
            .unwrap()
            .decode_into(&codes, &mut x)
            .unwrap();
        let mut err = 0.0f64;
        for (k, &v) in indices.iter().enumerate() {
            let p = &case["vertices"][k];
            for c in 0..3 {
                let want = p[c].as_f64().unwrap();
                err = err.max((x[3 * v + c] as f64 - want).abs());
            }
        }
        let (sum, weighted) = common::checksums(&x);
        let abs_sum: f64 = x.iter().map(|&v| (v as f64).abs()).sum();
        let d_sum = (sum - case["checksum_sum"].as_f64().unwrap()).abs();
        let d_abs = (abs_sum - case["checksum_abs_sum"].as_f64().unwrap()).abs();
        let d_w = (weighted - case["checksum_weighted"].as_f64().unwrap()).abs();
        let effect = case["fp16_vs_fp32_weights_max_abs_mm"].as_f64().unwrap();
        println!(
            "{name}: |ort − torch| {err:.2e} mm at {} vertices; checksums Δ {d_sum:.2e} / {d_abs:.2e} / {d_w:.2e}; fp16-vs-fp32 weights {effect:.3} mm",
            indices.len()
        );
        // A sum over 3n values: the per-value tolerance times sqrt(3n).
        let sum_tol = tolerance * (3.0 * n as f64).sqrt();
        assert!(
            d_sum < sum_tol && d_abs < sum_tol && d_w < sum_tol,
            "{name}: whole-mesh checksums differ ({d_sum}, {d_abs}, {d_w})"
        );
        assert!(err < tolerance, "{name}: ort vs PyTorch {err} mm");
        worst = worst.max(err);
        fp16_effect = fp16_effect.max(effect);
    }
    println!(
        "ict-gan: max |ort − PyTorch (fp16 weights)| {worst:.3e} mm over {} cases; fp16 rounding moves vertices up to {fp16_effect:.3} mm",
        cases.len()
    );
    assert!(
        fp16_effect > tolerance,
        "the tolerance must separate the fp16 model from the fp32 one"
    );

    // Batch-1 decode time through the runtime (1 intra-op thread by default).
    let codes = b.mean_codes();
    let d = b.decoder_mut().unwrap();
    for _ in 0..5 {
        d.decode_into(&codes, &mut x).unwrap();
    }
    let mut ms: Vec<f64> = (0..50)
        .map(|_| {
            let t = Instant::now();
            d.decode_into(&codes, &mut x).unwrap();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    println!(
        "ict-gan ORT decode (batch 1): median {:.3} ms, min {:.3} ms over 50 calls",
        ms[25], ms[0]
    );
}

/// Format v1 makes the encoder optional: a bundle with only a decoder (no encoder, no
/// heightmap, no native tensors), like a GAN's, opens and decodes with ONNX Runtime.
#[test]
fn decoder_only_bundle_opens() {
    let dir = common::copy_tiny_bundle("decoder-only");
    common::edit_manifest(&dir, |m| {
        let o = m.as_object_mut().unwrap();
        o["graphs"].as_object_mut().unwrap().remove("encoder");
        o.remove("heightmap");
        o.remove("native");
        o["kind"] = "gan".into();
    });
    std::fs::remove_file(dir.join("encoder.onnx")).unwrap();
    let mut b = Bundle::open(&dir).unwrap();
    assert_eq!(b.manifest().kind, "gan");
    assert!(b.heightmap_spec().is_none() && b.native().is_none() && b.encoder_mut().is_none());
    let reference = common::tiny_reference();
    let case = &reference["decoder_cases"][0];
    let codes = b
        .code_space()
        .clone()
        .codes(vec![
            common::floats(&case["identity"]),
            common::floats(&case["expression"]),
        ])
        .unwrap();
    let mut x = vec![0.0f32; 3 * b.vertex_count()];
    b.decode_into(&codes, &mut x).unwrap();
    let want = common::floats(&case["vertices"]);
    let err = common::max_abs_diff(&x, &want);
    assert!(err < 1e-3, "decoder-only bundle decodes {err} mm off");
    let _ = std::fs::remove_dir_all(&dir);
}
