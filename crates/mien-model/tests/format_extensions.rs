//! The optional fields of format v1 (docs/bundle-format.md): `native.constant_terms`,
//! `dtype` of the native tensors, `component_names` of a factor. Each test rewrites a copy
//! of the tiny bundle; a bundle without the fields reads as before.

mod common;

use common::*;
use mien_model::{Bundle, BundleOptions, NativeMultilinear, NativeOptions};
use serde_json::json;

fn native_only() -> BundleOptions {
    BundleOptions {
        onnx_runtime: false,
        ..Default::default()
    }
}

fn refused(dir: &std::path::Path) -> String {
    let e = Bundle::open_with(dir, &native_only()).expect_err("the bundle must be refused");
    let msg = e.to_string();
    println!("refused: {msg}");
    let _ = std::fs::remove_dir_all(dir);
    msg
}

/// The tiny bundle's native tensors: mean `[150]`, basis `[150, 8]`, core `[8, 4, 3]`.
struct Tensors {
    mean: Vec<f32>,
    basis: Vec<f32>,
    core: Vec<f32>,
}

const RANK: usize = 8;
const DIMS: [usize; 2] = [4, 3];

fn tiny_tensors() -> Tensors {
    let bytes = std::fs::read(tiny_bundle().join("multilinear.bin")).unwrap();
    let f = |from: usize, count: usize| -> Vec<f32> {
        bytes[from..from + 4 * count]
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect()
    };
    Tensors {
        mean: f(0, 150),
        basis: f(600, 150 * RANK),
        core: f(5400, RANK * DIMS[0] * DIMS[1]),
    }
}

/// Writes `multilinear.bin` as mean (f32), basis (f32 or f16), core (f32) and points the
/// manifest's `native` section at it.
fn write_native(dir: &std::path::Path, t: &Tensors, basis_f16: bool, constant_terms: bool) {
    let mut bin: Vec<u8> = Vec::new();
    bin.extend(t.mean.iter().flat_map(|v| v.to_le_bytes()));
    let basis_at = bin.len();
    if basis_f16 {
        bin.extend(
            t.basis
                .iter()
                .flat_map(|&v| half::f16::from_f32(v).to_le_bytes()),
        );
    } else {
        bin.extend(t.basis.iter().flat_map(|v| v.to_le_bytes()));
    }
    let core_at = bin.len();
    bin.extend(t.core.iter().flat_map(|v| v.to_le_bytes()));
    std::fs::write(dir.join("multilinear.bin"), bin).unwrap();
    let c = usize::from(constant_terms);
    edit_manifest(dir, |m| {
        let n = &mut m["native"];
        n["tensors"]["basis"]["offset"] = json!(basis_at);
        n["tensors"]["core"]["offset"] = json!(core_at);
        n["tensors"]["core"]["shape"] = json!([RANK, DIMS[0] + c, DIMS[1] + c]);
        if basis_f16 {
            n["tensors"]["basis"]["dtype"] = json!("float16");
        }
        if constant_terms {
            n["constant_terms"] = json!(true);
        }
    });
}

/// `mean + U t` in f64.
fn reconstruct(t: &Tensors, coefficients: &[f64]) -> Vec<f64> {
    (0..t.mean.len())
        .map(|r| {
            t.mean[r] as f64
                + (0..RANK)
                    .map(|k| t.basis[r * RANK + k] as f64 * coefficients[k])
                    .sum::<f64>()
        })
        .collect()
}

#[test]
fn bundles_without_the_new_fields_read_as_before() {
    let text = std::fs::read_to_string(tiny_bundle().join("manifest.json")).unwrap();
    assert!(!text.contains("constant_terms") && !text.contains("component_names"));
    let m = mien_model::Manifest::parse(&text).unwrap();
    let native = m.native.as_ref().unwrap();
    assert!(!native.constant_terms);
    for loc in [
        &native.tensors.mean,
        &native.tensors.basis,
        &native.tensors.core,
    ] {
        assert_eq!(loc.dtype, None);
        assert_eq!(
            loc.element_type(),
            Some(mien_model::manifest::TensorDtype::Float32)
        );
    }
    assert!(m.factors.iter().all(|f| f.component_names.is_none()));
    assert_eq!(m.factors[1].component_name(0), None);
    // Written back, the manifest has no key it did not have.
    let back = serde_json::to_string(&m).unwrap();
    for key in ["constant_terms", "component_names", "\"dtype\":null"] {
        assert!(!back.contains(key), "{key} in {back}");
    }
    let b = Bundle::open_with(tiny_bundle(), &native_only()).unwrap();
    assert!(!b.native().unwrap().constant_terms());

    // The decode is the plain multilinear one: mean + U (C ×2 w_id ×3 w_exp).
    let t = tiny_tensors();
    let (w, v) = ([0.5f32, -1.0, 0.25, 2.0], [1.5f32, -0.5, 0.75]);
    let coefficients: Vec<f64> = (0..RANK)
        .map(|k| {
            let mut s = 0.0;
            for (i, &wi) in w.iter().enumerate() {
                for (j, &vj) in v.iter().enumerate() {
                    s += t.core[(k * DIMS[0] + i) * DIMS[1] + j] as f64 * wi as f64 * vj as f64;
                }
            }
            s
        })
        .collect();
    let want = reconstruct(&t, &coefficients);
    let mut b = b;
    let mut x = vec![0.0f32; 150];
    b.native_mut()
        .unwrap()
        .decode_slices(&w, &v, &mut x)
        .unwrap();
    let worst = x
        .iter()
        .zip(&want)
        .map(|(a, b)| (*a as f64 - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-4, "plain multilinear decode off by {worst} mm");
}

#[test]
fn constant_terms_make_the_core_an_additive_model() {
    // Core [8, 5, 4]: C[:, 0, 0] = offset o, C[:, 1 + i, 0] = identity basis B,
    // C[:, 0, 1 + j] = expression units E, no interactions. The bundle must decode
    // x = mean + U (o + B w_id + E w_exp).
    let tiny = tiny_tensors();
    let (mi, mj) = (DIMS[0] + 1, DIMS[1] + 1);
    let offset = |k: usize| 0.25 * (k as f32 - 3.0);
    let id_basis = |k: usize, i: usize| ((k * 5 + i * 3) % 7) as f32 / 4.0 - 0.75;
    let exp_basis = |k: usize, j: usize| ((k * 3 + j * 5) % 11) as f32 / 8.0 - 0.5;
    let mut core = vec![0.0f32; RANK * mi * mj];
    for k in 0..RANK {
        let at = |i: usize, j: usize| (k * mi + i) * mj + j;
        core[at(0, 0)] = offset(k);
        for i in 0..DIMS[0] {
            core[at(1 + i, 0)] = id_basis(k, i);
        }
        for j in 0..DIMS[1] {
            core[at(0, 1 + j)] = exp_basis(k, j);
        }
    }
    let t = Tensors { core, ..tiny };
    let dir = copy_tiny_bundle("constant-terms");
    write_native(&dir, &t, false, true);
    let mut b = Bundle::open_with(&dir, &native_only()).unwrap();
    let native = b.native_mut().unwrap();
    assert!(native.constant_terms());
    assert_eq!(native.dims(), DIMS, "the codes keep the factor dims");

    let mut x = vec![0.0f32; 150];
    for (w, v) in [
        ([0.0f32; 4], [0.0f32; 3]),
        ([0.5, -1.0, 0.25, 2.0], [0.0; 3]),
        ([0.0; 4], [1.5, -0.5, 0.75]),
        ([0.5, -1.0, 0.25, 2.0], [1.5, -0.5, 0.75]),
    ] {
        let coefficients: Vec<f64> = (0..RANK)
            .map(|k| {
                offset(k) as f64
                    + (0..4)
                        .map(|i| id_basis(k, i) as f64 * w[i] as f64)
                        .sum::<f64>()
                    + (0..3)
                        .map(|j| exp_basis(k, j) as f64 * v[j] as f64)
                        .sum::<f64>()
            })
            .collect();
        let want = reconstruct(&t, &coefficients);
        native.decode_slices(&w, &v, &mut x).unwrap();
        let worst = x
            .iter()
            .zip(&want)
            .map(|(a, b)| (*a as f64 - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-4, "w {w:?} v {v:?}: off by {worst} mm");
    }
    // Additive: the expression's displacement does not depend on the identity.
    let mut d = |w: [f32; 4], v: [f32; 3]| {
        native.decode_slices(&w, &v, &mut x).unwrap();
        x.clone()
    };
    let (a0, a1) = (d([0.0; 4], [0.0; 3]), d([0.0; 4], [1.0, 0.0, -1.0]));
    let (b0, b1) = (
        d([2.0, 1.0, -1.0, 0.5], [0.0; 3]),
        d([2.0, 1.0, -1.0, 0.5], [1.0, 0.0, -1.0]),
    );
    let moved = a1
        .iter()
        .zip(&a0)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f32::max);
    assert!(
        moved > 0.1,
        "the expression units barely move the face ({moved} mm)"
    );
    for r in 0..150 {
        let (da, db) = (a1[r] - a0[r], b1[r] - b0[r]);
        assert!((da - db).abs() < 1e-4, "coordinate {r}: {da} vs {db}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn constant_terms_with_a_core_of_the_plain_shape_are_refused() {
    let dir = copy_tiny_bundle("constant-terms-shape");
    edit_manifest(&dir, |m| m["native"]["constant_terms"] = json!(true));
    let msg = refused(&dir);
    assert!(
        msg.contains(
            "manifest.json: native.tensors.core.shape: is [8, 4, 3], expected [8, 5, 4] \
             (rank, 1 + identity dim, 1 + expression dim: native.constant_terms is true)"
        ),
        "{msg}"
    );
    // And the reverse: a [8, 5, 4] core without the flag.
    let dir = copy_tiny_bundle("constant-terms-missing");
    write_native(&dir, &tiny_tensors(), false, false);
    edit_manifest(&dir, |m| {
        m["native"]["tensors"]["core"]["shape"] = json!([8, 5, 4])
    });
    let msg = refused(&dir);
    assert!(
        msg.contains("native.tensors.core.shape: is [8, 5, 4], expected [8, 4, 3]"),
        "{msg}"
    );
}

#[test]
fn a_float16_basis_is_read_and_decodes_as_its_float32_values() {
    let t = tiny_tensors();
    let dir = copy_tiny_bundle("float16-basis");
    write_native(&dir, &t, true, false);
    let size = std::fs::metadata(dir.join("multilinear.bin"))
        .unwrap()
        .len();
    assert_eq!(size, 4 * 150 + 2 * 150 * 8 + 4 * 8 * 4 * 3);
    let mut b = Bundle::open_with(&dir, &native_only()).unwrap();

    let rounded: Vec<f32> = t
        .basis
        .iter()
        .map(|&v| half::f16::from_f32(v).to_f32())
        .collect();
    let mut reference =
        NativeMultilinear::new(t.mean.clone(), rounded, t.core.clone(), RANK, DIMS).unwrap();
    let native = b.native_mut().unwrap();
    assert_eq!(native.has_compact_basis(), reference.has_compact_basis());
    let (w, v) = ([0.5f32, -1.0, 0.25, 2.0], [1.5f32, -0.5, 0.75]);
    let (mut x, mut want, mut plain) = (vec![0.0; 150], vec![0.0; 150], vec![0.0; 150]);
    native.decode_slices(&w, &v, &mut x).unwrap();
    reference.decode_slices(&w, &v, &mut want).unwrap();
    assert_eq!(x, want, "float16 file vs float32 of the same values");
    // Close to the float32 original (float16 keeps ~3 decimal digits).
    NativeMultilinear::new_with(
        t.mean.clone(),
        t.basis.clone(),
        t.core.clone(),
        RANK,
        DIMS,
        &NativeOptions {
            compact_basis: false,
        },
    )
    .unwrap()
    .decode_slices(&w, &v, &mut plain)
    .unwrap();
    let worst = max_abs_diff(&x, &plain);
    assert!(
        worst > 0.0 && worst < 0.05,
        "float16 vs float32 basis: {worst} mm"
    );
    let _ = std::fs::remove_dir_all(&dir);

    // float16 with constant terms: both extensions together.
    let dir = copy_tiny_bundle("float16-constant");
    let (mi, mj) = (5, 4);
    let mut core = vec![0.0f32; RANK * mi * mj];
    for k in 0..RANK {
        core[k * mi * mj] = 1.0; // C[k, 0, 0]: offset U · 1
    }
    let t1 = Tensors {
        core,
        mean: t.mean.clone(),
        basis: t.basis.clone(),
    };
    write_native(&dir, &t1, true, true);
    let mut b = Bundle::open_with(&dir, &native_only()).unwrap();
    b.native_mut()
        .unwrap()
        .decode_slices(&w, &v, &mut x)
        .unwrap();
    let row_sums: Vec<f32> = (0..150)
        .map(|r| {
            t.mean[r]
                + (0..RANK)
                    .map(|k| half::f16::from_f32(t.basis[r * RANK + k]).to_f32())
                    .sum::<f32>()
        })
        .collect();
    let worst = max_abs_diff(&x, &row_sums);
    assert!(worst < 1e-4, "mean + U·1: {worst} mm");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn native_tensor_types_are_checked() {
    let dir = copy_tiny_bundle("dtype-unknown");
    edit_manifest(&dir, |m| {
        m["native"]["tensors"]["basis"]["dtype"] = json!("bfloat16")
    });
    let msg = refused(&dir);
    assert!(
        msg.contains(
            "manifest.json: native.tensors.basis.dtype: is \"bfloat16\"; native tensors are \
             \"float32\" or \"float16\""
        ),
        "{msg}"
    );

    // Declared float32 explicitly: the same bundle as without the key.
    let dir = copy_tiny_bundle("dtype-float32");
    edit_manifest(&dir, |m| {
        for t in ["mean", "basis", "core"] {
            m["native"]["tensors"][t]["dtype"] = json!("float32");
        }
    });
    let mut a = Bundle::open_with(&dir, &native_only()).unwrap();
    let mut b = Bundle::open_with(tiny_bundle(), &native_only()).unwrap();
    let codes = b.mean_codes();
    let (mut x, mut y) = (vec![0.0; 150], vec![0.0; 150]);
    a.decode_into(&codes, &mut x).unwrap();
    b.decode_into(&codes, &mut y).unwrap();
    assert_eq!(x, y);
    let _ = std::fs::remove_dir_all(&dir);

    // The extent check counts bytes per element: the float16 basis read as float32 runs
    // past the end of the file.
    let dir = copy_tiny_bundle("dtype-extent");
    write_native(&dir, &tiny_tensors(), true, false);
    edit_manifest(&dir, |m| {
        m["native"]["tensors"]["basis"]["dtype"] = json!("float32")
    });
    let msg = refused(&dir);
    assert!(
        msg.contains("native.tensors.basis: offset 600 + 1200 float32 values")
            && msg.contains("lies outside"),
        "{msg}"
    );

    // A float16 NaN in the basis is refused naming the value.
    let dir = copy_tiny_bundle("dtype-nan");
    write_native(&dir, &tiny_tensors(), true, false);
    let mut bytes = std::fs::read(dir.join("multilinear.bin")).unwrap();
    bytes[600 + 2 * 5..600 + 2 * 6].copy_from_slice(&half::f16::NAN.to_le_bytes());
    std::fs::write(dir.join("multilinear.bin"), bytes).unwrap();
    let msg = refused(&dir);
    assert!(
        msg.contains("multilinear.bin: native.tensors.basis[5]: is NaN"),
        "{msg}"
    );
}

#[test]
fn component_names_are_read() {
    let dir = copy_tiny_bundle("component-names");
    edit_manifest(&dir, |m| {
        m["factors"][1]["component_names"] = json!(["jawOpen", "mouthSmileLeft", "eyeBlinkRight"])
    });
    let b = Bundle::open_with(&dir, &native_only()).unwrap();
    let f = &b.manifest().factors[1];
    assert_eq!(f.component_name(1), Some("mouthSmileLeft"));
    assert_eq!(f.component_name(3), None);
    assert_eq!(b.manifest().factors[0].component_names, None);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_component_names_are_refused_naming_the_factor() {
    for (tag, names, expect) in [
        (
            "short",
            json!(["a", "b"]),
            "factors[1].component_names: has 2 names, but factor \"expression\" has dim 3",
        ),
        (
            "long",
            json!(["a", "b", "c", "d"]),
            "factors[1].component_names: has 4 names, but factor \"expression\" has dim 3",
        ),
        (
            "duplicate",
            json!(["jawOpen", "b", "jawOpen"]),
            "factors[1].component_names[2]: \"jawOpen\" is also component 0; factor \
             \"expression\" names each component once",
        ),
        (
            "empty",
            json!(["a", "", "c"]),
            "factors[1].component_names[1]: is \"\"; factor \"expression\" has an empty \
             component name",
        ),
        (
            "blank",
            json!(["a", "b", "  "]),
            "factors[1].component_names[2]: is \"  \"; factor \"expression\" has an empty",
        ),
    ] {
        let dir = copy_tiny_bundle(&format!("component-names-{tag}"));
        edit_manifest(&dir, |m| m["factors"][1]["component_names"] = names);
        let msg = refused(&dir);
        assert!(
            msg.contains(&format!("manifest.json: {expect}")),
            "{tag}: {msg}"
        );
    }
    // Not a list of strings: a syntax error, not a panic.
    let dir = copy_tiny_bundle("component-names-type");
    edit_manifest(&dir, |m| {
        m["factors"][0]["component_names"] = json!([1, 2, 3, 4])
    });
    let msg = refused(&dir);
    assert!(msg.contains("not a valid bundle manifest"), "{msg}");
}
