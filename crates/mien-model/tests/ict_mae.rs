//! The real bundle `assets/models/ict-mae/` against the Python reference
//! `training/tests/fixtures/mae_reference.json` (float64 evaluation of the exported
//! weights): Rust and Python give the same vertices for the same codes, ort and native
//! agree. Skipped with a message while either file is absent.

mod common;

use std::path::PathBuf;

use mien_mesh::heightmap::render_heightmap;
use mien_model::Bundle;

fn inputs() -> Option<(PathBuf, serde_json::Value)> {
    let bundle = common::repo_root().join("assets/models/ict-mae");
    let fixture = common::repo_root().join("training/tests/fixtures/mae_reference.json");
    if !bundle.join("manifest.json").is_file() {
        println!("SKIPPED: {} does not exist yet", bundle.display());
        return None;
    }
    if !fixture.is_file() {
        println!("SKIPPED: {} does not exist yet", fixture.display());
        return None;
    }
    let doc = serde_json::from_str(&std::fs::read_to_string(&fixture).unwrap()).unwrap();
    Some((bundle, doc))
}

#[test]
fn rust_and_python_give_the_same_vertices() {
    let Some((dir, doc)) = inputs() else { return };
    let mut b = Bundle::open(&dir).unwrap();
    let n = b.vertex_count();
    assert_eq!(doc["vertex_count"].as_u64().unwrap() as usize, n);
    let tolerance = doc["tolerance_mm"].as_f64().unwrap_or(1e-3);
    let indices: Vec<usize> = doc["vertex_indices"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i.as_u64().unwrap() as usize)
        .collect();
    let space = b.code_space().clone();
    println!(
        "ict-mae native basis stored as float16: {}",
        b.native().unwrap().has_compact_basis()
    );
    let mut ort_x = vec![0.0f32; 3 * n];
    let mut nat_x = vec![0.0f32; 3 * n];
    let (mut worst_ort, mut worst_native, mut worst_pair) = (0.0f64, 0.0f64, 0.0f32);
    for case in doc["cases"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap_or("?");
        let codes = space
            .codes(vec![
                common::floats(&case["identity"]),
                common::floats(&case["expression"]),
            ])
            .unwrap();
        common::decode_both(&mut b, &codes, &mut ort_x, &mut nat_x);
        worst_pair = worst_pair.max(common::max_abs_diff(&ort_x, &nat_x));
        let (mut e_ort, mut e_nat) = (0.0f64, 0.0f64);
        for (k, &v) in indices.iter().enumerate() {
            let p = &case["vertices"][k];
            for c in 0..3 {
                let want = p[c].as_f64().unwrap();
                e_ort = e_ort.max((ort_x[3 * v + c] as f64 - want).abs());
                e_nat = e_nat.max((nat_x[3 * v + c] as f64 - want).abs());
            }
        }
        // Whole-mesh checksums (float64 sums of float32 values vs float64 reference).
        let (sum, weighted) = common::checksums(&ort_x);
        let d_sum = (sum - case["checksum_sum"].as_f64().unwrap()).abs();
        let d_w = (weighted - case["checksum_weighted"].as_f64().unwrap()).abs();
        println!(
            "{name}: ort {e_ort:.2e} mm, native {e_nat:.2e} mm at {} vertices; checksum sum Δ {d_sum:.2e}, weighted Δ {d_w:.2e}",
            indices.len()
        );
        // A sum over 3n values: allow the per-value tolerance times sqrt(3n).
        let sum_tol = tolerance * (3.0 * n as f64).sqrt();
        assert!(
            d_sum < sum_tol && d_w < sum_tol,
            "{name}: checksums differ ({d_sum}, {d_w})"
        );
        worst_ort = worst_ort.max(e_ort);
        worst_native = worst_native.max(e_nat);
    }
    println!(
        "ict-mae: max |ort − python| {worst_ort:.3e} mm, |native − python| {worst_native:.3e} mm, |ort − native| {worst_pair:.3e} mm"
    );
    assert!(worst_ort < tolerance, "ort vs python {worst_ort} mm");
    assert!(
        worst_native < tolerance,
        "native vs python {worst_native} mm"
    );
    assert!(
        (worst_pair as f64) < tolerance,
        "ort vs native {worst_pair} mm"
    );
}

#[test]
fn ict_mae_presets_and_encoder_run() {
    let Some((dir, _)) = inputs() else { return };
    let mut b = Bundle::open(&dir).unwrap();
    let n = b.vertex_count();
    let spec = b.heightmap_spec().expect("ict-mae has a heightmap spec");
    let space = b.code_space().clone();
    let mut codes = b.mean_codes();
    if let Some(p) = b
        .presets()
        .iter()
        .find(|p| p.factor == "expression")
        .cloned()
    {
        codes.apply_preset(&p, 1.0).unwrap();
    }
    let mut x = vec![0.0f32; 3 * n];
    b.decode_into(&codes, &mut x).unwrap();
    let positions = common::points(&x);
    let mut hm = vec![0.0f32; spec.pixel_count()];
    render_heightmap(&positions, &b.template().triangles, &spec, &mut hm).unwrap();
    let covered = hm.iter().filter(|&&v| v > 0.0).count() as f64 / hm.len() as f64;
    let Some(encoder) = b.encoder_mut() else {
        println!(
            "ict-mae has no encoder; heightmap covered {:.1}%",
            100.0 * covered
        );
        return;
    };
    let encoded = encoder.encode(&hm, &space).unwrap();
    let mut y = vec![0.0f32; 3 * n];
    b.decode_into(&encoded, &mut y).unwrap();
    let err: Vec<f32> = x
        .chunks_exact(3)
        .zip(y.chunks_exact(3))
        .map(|(a, b)| {
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        })
        .collect();
    let mut sorted = err.clone();
    sorted.sort_by(f32::total_cmp);
    println!(
        "ict-mae encode(heightmap(decode(c))): covered {:.1}%, vertex error median {:.2} mm, max {:.2} mm",
        100.0 * covered,
        sorted[sorted.len() / 2],
        sorted[sorted.len() - 1]
    );
    assert!(covered > 0.1);
    assert!(
        sorted[sorted.len() / 2] < 10.0,
        "the encoder should land near the face"
    );
}
