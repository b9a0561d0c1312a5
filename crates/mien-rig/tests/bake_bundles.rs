//! Baking the shipped bundles (every folder under `assets/models/`, ONNX Runtime
//! decoder): targets are the presets, base + target reproduces the model, the GLB is
//! clean for the Khronos validator, reads back with the same deltas, and Blender sees the
//! shape keys by name, each moving the face as far as its target does. The ARKit targets
//! of every bundle match those of `ict-linear`, the ICT Face Model's own ARKit rig.

use std::path::{Path, PathBuf};

use glam::Vec3;
use mien_model::{Bundle, Codes, RandomOptions};
use mien_rig::{
    AnimationOptions, BakeOptions, BakedRig, RigError, RigGlbOptions, RigObjOptions, bake_rig,
    write_rig_glb, write_rig_obj,
};

/// A random face (seed 11) of the bundle, with the baked rig of its default bake.
fn bake(dir: &Path, options: &BakeOptions) -> (Bundle, Codes, BakedRig) {
    let mut bundle = Bundle::open(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let codes = bundle.code_space().random(&RandomOptions {
        seed: 11,
        ..Default::default()
    });
    let rig = bake_rig(&mut bundle, &codes, options).unwrap();
    (bundle, codes, rig)
}

/// The default bake with an animation, written as `<scratch>/<id>.glb`: the bundle, the
/// rig, the bundle id and the GLB path.
fn animated_glb(dir: &Path, tag: &str) -> (Bundle, BakedRig, String, PathBuf) {
    let options = BakeOptions {
        animation: Some(AnimationOptions::default()),
        ..Default::default()
    };
    let (bundle, _, rig) = bake(dir, &options);
    let id = bundle.manifest().id.clone();
    let out = mien_tests::scratch!(tag).join(format!("{id}.glb"));
    write_rig_glb(&rig, &out, &RigGlbOptions::default()).unwrap();
    (bundle, rig, id, out)
}

fn decode(bundle: &mut Bundle, codes: &Codes) -> Vec<Vec3> {
    let mut buf = vec![0.0; 3 * bundle.vertex_count()];
    bundle.decode_into(codes, &mut buf).unwrap();
    buf.chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect()
}

fn max_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x - *y).length())
        .fold(0.0, f32::max)
}

/// The presets a default bake must produce, from the manifest alone.
fn expected_names(bundle: &Bundle) -> Vec<String> {
    let mut groups: Vec<&str> = Vec::new();
    for p in bundle.presets() {
        if p.group != "identity" && !groups.contains(&p.group.as_str()) {
            groups.push(&p.group);
        }
    }
    groups
        .iter()
        .flat_map(|g| bundle.presets().iter().filter(move |p| p.group == *g))
        .filter(|p| !["neutral", "sil", "viseme_sil"].contains(&p.name.to_lowercase().as_str()))
        .map(|p| p.name.clone())
        .collect()
}

#[test]
fn targets_are_the_presets_and_base_plus_target_is_the_model() {
    for dir in mien_tests::bundles() {
        let (mut bundle, codes, rig) = bake(&dir, &BakeOptions::default());
        let id = bundle.manifest().id.clone();
        let names: Vec<String> = rig.targets.iter().map(|t| t.name.clone()).collect();
        assert_eq!(names, expected_names(&bundle), "{id}");
        assert!(!names.is_empty(), "{id}: no targets");
        println!(
            "{id}: {} targets, max delta {:.2} mm, neutrals {:?}",
            names.len(),
            rig.max_delta_mm,
            rig.neutrals
        );
        assert!(rig.warnings.is_empty(), "{id}: {:?}", rig.warnings);
        assert!(rig.base.tangents.is_some(), "{id}: base has no tangents");

        // Factors no preset sets keep the caller's codes (the current identity).
        let set: Vec<&str> = rig.neutrals.iter().map(|n| n.factor.as_str()).collect();
        for f in bundle.code_space().factors() {
            if !set.contains(&f.name.as_str()) {
                assert_eq!(
                    rig.base_codes.factor(&f.name).unwrap(),
                    codes.factor(&f.name).unwrap(),
                    "{id}: factor {} changed in the base",
                    f.name
                );
            }
        }
        // The base is the model at the neutral (independently rebuilt here).
        let mut neutral = codes.clone();
        for n in &rig.neutrals {
            match &n.preset {
                Some(p) => neutral
                    .apply_preset(bundle.preset(p).unwrap(), 1.0)
                    .unwrap(),
                None => {
                    let i = bundle.code_space().index_of(&n.factor).unwrap();
                    let mean = bundle.code_space().factors()[i].mean.clone();
                    neutral.set_factor(&n.factor, &mean).unwrap();
                }
            }
        }
        assert_eq!(neutral, rig.base_codes, "{id}");
        let base = decode(&mut bundle, &neutral);
        assert!(max_distance(&base, &rig.base.positions) <= 1e-4, "{id}");

        // base + target == decode(preset) for the emotion "happiness" (or the first
        // target when the bundle has no such preset), within 1e-4 mm.
        let name = if rig.target("happiness").is_some() {
            "happiness".to_owned()
        } else {
            names[0].clone()
        };
        let k = names.iter().position(|n| *n == name).unwrap();
        let mut c = neutral.clone();
        c.apply_preset(bundle.preset(&name).unwrap(), 1.0).unwrap();
        let expected = decode(&mut bundle, &c);
        let got = rig.target_positions(k).unwrap();
        let err = max_distance(&expected, &got);
        println!("{id}: base + {name} vs decode({name}): {err:.2e} mm");
        assert!(err <= 1e-4, "{id}: {name}: {err} mm");
        assert!(
            rig.targets[k].max_delta_mm > 0.5,
            "{id}: {name} barely moves the face ({} mm)",
            rig.targets[k].max_delta_mm
        );
        for t in &rig.targets {
            assert_eq!(t.position_deltas.len(), bundle.vertex_count());
            assert_eq!(t.normal_deltas.len(), bundle.vertex_count());
            assert!(t.max_delta_mm.is_finite());
        }
    }
}

#[test]
fn intensity_scales_the_preset_code() {
    for dir in mien_tests::bundles() {
        let (mut bundle, _, rig) = bake(
            &dir,
            &BakeOptions {
                intensity: 0.5,
                ..Default::default()
            },
        );
        let t = &rig.targets[0];
        let mut c = rig.base_codes.clone();
        c.apply_preset(bundle.preset(&t.name).unwrap(), 0.5)
            .unwrap();
        let expected = decode(&mut bundle, &c);
        assert!(max_distance(&expected, &rig.target_positions(0).unwrap()) <= 1e-4);
    }
}

#[test]
fn the_glb_is_clean_for_the_khronos_validator_and_reads_back() {
    for dir in mien_tests::bundles() {
        let (bundle, rig, id, out) = animated_glb(&dir, "glb");

        // Independent reader: names, counts and deltas (metres on disk).
        let (doc, buffers, _) = gltf::import(&out).unwrap();
        let mesh = doc.meshes().next().unwrap();
        let extras: serde_json::Value =
            serde_json::from_str(mesh.extras().as_ref().unwrap().get()).unwrap();
        let names: Vec<&str> = extras["targetNames"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        let want: Vec<&str> = rig.targets.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(names, want, "{id}");
        let prim = mesh.primitives().next().unwrap();
        let reader = prim.reader(|b| Some(&buffers[b.index()]));
        let base: Vec<Vec3> = reader
            .read_positions()
            .unwrap()
            .map(|p| Vec3::from(p) * 1000.0)
            .collect();
        assert!(reader.read_tangents().is_some(), "{id}: no TANGENT");
        assert!(reader.read_tex_coords(0).is_some(), "{id}: no TEXCOORD_0");
        assert!(reader.read_normals().is_some(), "{id}: no NORMAL");
        let morphs: Vec<_> = reader.read_morph_targets().collect();
        assert_eq!(morphs.len(), rig.targets.len());
        let k = rig.targets.len() / 2;
        let (deltas, _, _) = &morphs[k];
        let got: Vec<Vec3> = deltas
            .clone()
            .unwrap()
            .zip(&base)
            .map(|(d, b)| *b + Vec3::from(d) * 1000.0)
            .collect();
        let err = max_distance(&got, &rig.target_positions(k).unwrap());
        assert!(err <= 1e-4, "{id}: target {k} read back off by {err} mm");

        let Some(report) = mien_tests::khronos_report(&out) else {
            return;
        };
        assert_eq!(report["issues"]["numErrors"], 0, "{id}: {report}");
        let info = &report["info"];
        assert_eq!(info["hasMorphTargets"], true, "{id}");
        assert_eq!(info["animationCount"], 1, "{id}");
        assert_eq!(info["totalVertexCount"], bundle.vertex_count(), "{id}");
    }
}

/// Each shape key's largest vertex displacement in Blender must be at least this
/// fraction of its target's in the baked rig (and at most its inverse): the importer
/// keeps the deltas, not only the names.
const BLENDER_DISPLACEMENT_RATIO: f64 = 0.9;

#[test]
fn blender_imports_the_shape_keys_by_name() {
    for dir in mien_tests::bundles() {
        let (bundle, rig, id, out) = animated_glb(&dir, "blender");
        let expected = serde_json::json!({
            "vertex_count": bundle.vertex_count(),
            "target_names": rig.targets.iter().map(|t| t.name.as_str()).collect::<Vec<_>>(),
            "animated_targets": rig.targets.len(),
        });
        let Some(report) = mien_tests::blender_check(&out, &expected) else {
            return;
        };
        assert!(
            report.contains("RESULT: PASS"),
            "{id}: Blender check failed:\n{report}"
        );
        let keys = mien_tests::shape_key_displacements(&report);
        assert_eq!(keys.len(), rig.targets.len(), "{id}:\n{report}");
        let too_small = displacement_mismatches(&rig, &keys);
        println!(
            "{id}: {} shape keys, Blender's largest displacement / the rig's within \
             {BLENDER_DISPLACEMENT_RATIO}..{:.3}",
            keys.len(),
            1.0 / BLENDER_DISPLACEMENT_RATIO
        );
        assert!(
            too_small.is_empty(),
            "{id}: shape keys whose largest displacement in Blender is not within \
             {BLENDER_DISPLACEMENT_RATIO}..{:.3} of the rig's (Blender mm vs rig mm):\n{}",
            1.0 / BLENDER_DISPLACEMENT_RATIO,
            too_small.join("\n")
        );
    }
}

/// `"name: Blender x mm, rig y mm (ratio r)"` for every shape key whose largest
/// displacement is outside [`BLENDER_DISPLACEMENT_RATIO`]`..1/`that of its target.
fn displacement_mismatches(
    rig: &BakedRig,
    keys: &[mien_tests::ShapeKeyDisplacement],
) -> Vec<String> {
    rig.targets
        .iter()
        .zip(keys)
        .filter_map(|(t, k)| {
            let (blender_mm, rig_mm) = (k.max_m * 1000.0, f64::from(t.max_delta_mm));
            let ratio = blender_mm / rig_mm;
            let ok = if rig_mm == 0.0 {
                blender_mm == 0.0
            } else {
                (BLENDER_DISPLACEMENT_RATIO..=1.0 / BLENDER_DISPLACEMENT_RATIO).contains(&ratio)
            };
            (!ok).then(|| {
                format!(
                    "  {} (Blender {:?}): Blender {blender_mm:.3} mm, rig {rig_mm:.3} mm \
                     (ratio {ratio:.3})",
                    t.name, k.name
                )
            })
        })
        .collect()
}

#[test]
fn the_displacement_comparison_names_every_offending_key() {
    let Some(dir) = mien_tests::bundles().into_iter().next() else {
        return;
    };
    let (_, _, rig) = bake(
        &dir,
        &BakeOptions {
            groups: vec!["emotion".into()],
            ..Default::default()
        },
    );
    let mut keys: Vec<mien_tests::ShapeKeyDisplacement> = rig
        .targets
        .iter()
        .map(|t| mien_tests::ShapeKeyDisplacement {
            name: t.name.clone(),
            max_m: f64::from(t.max_delta_mm) / 1000.0,
        })
        .collect();
    assert!(displacement_mismatches(&rig, &keys).is_empty());
    keys[0].max_m *= 0.5; // an importer that lost half the delta
    let last = keys.len() - 1;
    keys[last].max_m = 0.0; // or all of it
    let bad = displacement_mismatches(&rig, &keys);
    assert_eq!(bad.len(), 2, "{bad:?}");
    assert!(bad[0].contains(&rig.targets[0].name) && bad[0].contains("ratio 0.500"));
    assert!(bad[1].contains(&rig.targets[last].name) && bad[1].contains("ratio 0.000"));
}

#[test]
fn obj_export_writes_the_base_and_one_file_per_target() {
    let Some(dir) = mien_tests::bundles().into_iter().next() else {
        return;
    };
    let (bundle, _, rig) = bake(
        &dir,
        &BakeOptions {
            groups: vec!["emotion".into()],
            ..Default::default()
        },
    );
    let out = mien_tests::scratch!("obj").join("face.obj");
    let written = write_rig_obj(
        &rig,
        &out,
        &RigObjOptions {
            targets: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(written.len(), 1 + rig.targets.len());
    assert_eq!(written[0], out);
    for (path, k) in written.iter().skip(1).zip(0..) {
        let loaded = mien_mesh::load_mesh(path, &Default::default()).unwrap();
        assert_eq!(loaded.mesh.vertex_count(), bundle.vertex_count());
        let err = max_distance(&loaded.mesh.positions, &rig.target_positions(k).unwrap());
        assert!(err < 1e-3, "{}: {err} mm", path.display());
    }
}

#[test]
fn bad_requests_are_refused_with_a_clear_message() {
    let Some(dir) = mien_tests::bundles().into_iter().next() else {
        return;
    };
    let mut bundle = Bundle::open(&dir).unwrap();
    let codes = bundle.mean_codes();
    let e = bake_rig(
        &mut bundle,
        &codes,
        &BakeOptions {
            groups: vec!["emotions".into()],
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, RigError::UnknownGroup { .. }), "{e}");
    assert!(e.to_string().contains("emotion"), "{e}");

    let e = bake_rig(
        &mut bundle,
        &codes,
        &BakeOptions {
            intensity: f32::NAN,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, RigError::Options(_)), "{e}");

    let other = mien_model::CodeSpace::new(vec![mien_model::FactorPrior {
        name: "identity".into(),
        mean: vec![0.0; 2],
        std: vec![1.0; 2],
    }])
    .unwrap()
    .prior_mean();
    let e = bake_rig(&mut bundle, &other, &BakeOptions::default()).unwrap_err();
    assert!(matches!(e, RigError::CodesMismatch(_)), "{e}");

    // Export to a folder that does not exist: typed error naming the file.
    let rig = bake_rig(
        &mut bundle,
        &codes,
        &BakeOptions {
            groups: vec!["emotion".into()],
            ..Default::default()
        },
    )
    .unwrap();
    let bad = Path::new("/nonexistent-mien-dir/rig.glb");
    let e = write_rig_glb(&rig, bad, &RigGlbOptions::default()).unwrap_err();
    assert!(e.to_string().contains("rig.glb"), "{e}");
}

/// The bundle that is the ICT Face Model's own ARKit rig (identity PCA + the 53 ICT
/// expression units): the reference of every bundle's ARKit targets.
const ICT_RIG: &str = "ict-linear";
/// Smallest cosine between a target's displacement field and the ICT rig's.
const ARKIT_MIN_COSINE: f64 = 0.95;
/// Range of a target's largest displacement over the ICT rig's.
const ARKIT_RATIO: std::ops::RangeInclusive<f64> = 0.9..=1.1;

/// The ARKit targets (group `"arkit"`) of the bundle in `dir` baked at the prior-mean
/// codes, or `None` when it has no such preset.
fn arkit_rig(dir: &Path) -> Option<(Bundle, BakedRig)> {
    let mut bundle = Bundle::open(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    if !bundle.presets().iter().any(|p| p.group == "arkit") {
        return None;
    }
    let codes = bundle.mean_codes();
    let options = BakeOptions {
        groups: vec!["arkit".into()],
        ..Default::default()
    };
    let rig = bake_rig(&mut bundle, &codes, &options)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    Some((bundle, rig))
}

/// The ICT rig's ARKit targets, baked as [`arkit_rig`] does.
fn ict_rig() -> (Bundle, BakedRig) {
    let dir = mien_tests::repo_root().join("assets/models").join(ICT_RIG);
    assert!(
        dir.join("manifest.json").is_file(),
        "{}: the ICT ARKit rig bundle is missing",
        dir.display()
    );
    arkit_rig(&dir).unwrap_or_else(|| panic!("{ICT_RIG} has no preset of group \"arkit\""))
}

/// The comparison of one target's displacement field with the reference's over the
/// first `region` vertices.
struct FieldComparison {
    cosine: f64,
    /// Largest displacement, mm: the target's, the reference's.
    largest_mm: (f64, f64),
}

fn compare_fields(target: &[Vec3], reference: &[Vec3], region: usize) -> FieldComparison {
    let (mut dot, mut tt, mut rr) = (0.0f64, 0.0f64, 0.0f64);
    let (mut lt, mut lr) = (0.0f64, 0.0f64);
    for (t, r) in target[..region].iter().zip(&reference[..region]) {
        let (t, r) = (t.as_dvec3(), r.as_dvec3());
        dot += t.dot(r);
        tt += t.length_squared();
        rr += r.length_squared();
        lt = lt.max(t.length());
        lr = lr.max(r.length());
    }
    let cosine = if tt > 0.0 && rr > 0.0 {
        dot / (tt.sqrt() * rr.sqrt())
    } else {
        0.0
    };
    FieldComparison {
        cosine,
        largest_mm: (lt, lr),
    }
}

/// One line per ARKit target of the bundle in `dir` that does not match the ICT rig's
/// target of the same name over the evaluation region (cosine, largest-displacement
/// ratio), or that the ICT rig lacks; empty when all match. Prints every target's
/// numbers.
fn arkit_mismatches(dir: &Path, (ict, ict_rig): &(Bundle, BakedRig)) -> Vec<String> {
    let Some((bundle, rig)) = arkit_rig(dir) else {
        println!(
            "{}: no preset of group \"arkit\", not compared",
            dir.display()
        );
        return Vec::new();
    };
    let id = bundle.manifest().id.clone();
    assert_eq!(
        bundle.vertex_count(),
        ict.vertex_count(),
        "{id} and {ICT_RIG} have different templates"
    );
    let region = bundle
        .manifest()
        .template
        .evaluation_region
        .as_ref()
        .map_or(bundle.vertex_count(), |r| r.vertex_count);
    let mut bad = Vec::new();
    for t in &rig.targets {
        let Some(reference) = ict_rig.target(&t.name) else {
            bad.push(format!(
                "  {}: {ICT_RIG} has no target of that name",
                t.name
            ));
            continue;
        };
        let c = compare_fields(&t.position_deltas, &reference.position_deltas, region);
        let (mine, theirs) = c.largest_mm;
        let ratio = if theirs > 0.0 {
            mine / theirs
        } else {
            f64::INFINITY
        };
        let line = format!(
            "  {}: cosine {:.3}, largest displacement {mine:.2} mm vs {theirs:.2} mm \
             (ratio {ratio:.3})",
            t.name, c.cosine
        );
        println!("{id}{line}");
        if !(c.cosine >= ARKIT_MIN_COSINE && ARKIT_RATIO.contains(&ratio)) {
            bad.push(line);
        }
    }
    println!(
        "{id}: {} ARKit targets over the first {region} vertices, {} outside cosine >= \
         {ARKIT_MIN_COSINE}, ratio {ARKIT_RATIO:?}",
        rig.targets.len(),
        bad.len()
    );
    bad
}

fn assert_arkit_targets_match(dirs: &[PathBuf]) {
    let ict = ict_rig();
    let mut failures = Vec::new();
    for dir in dirs {
        let bad = arkit_mismatches(dir, &ict);
        if !bad.is_empty() {
            failures.push(format!(
                "{} ({} targets off the ICT rig's: cosine >= {ARKIT_MIN_COSINE} and \
                 largest-displacement ratio within {ARKIT_RATIO:?} required):\n{}",
                dir.display(),
                bad.len(),
                bad.join("\n")
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn arkit_targets_match_the_ict_rig() {
    let dirs: Vec<PathBuf> = mien_tests::bundles()
        .into_iter()
        .filter(|d| d.file_name().and_then(|n| n.to_str()) != Some(ICT_RIG))
        .collect();
    assert_arkit_targets_match(&dirs);
}

#[test]
fn the_ict_rig_compared_with_itself_matches_and_a_wrong_field_does_not() {
    let (ict, rig) = ict_rig();
    let region = ict
        .manifest()
        .template
        .evaluation_region
        .as_ref()
        .map_or(ict.vertex_count(), |r| r.vertex_count);
    let t = &rig.targets[0].position_deltas;
    let c = compare_fields(t, t, region);
    assert!((c.cosine - 1.0).abs() < 1e-9 && c.largest_mm.0 == c.largest_mm.1);
    // A tenth of the displacement (the first ict-mae was about that): the ratio catches it.
    let small: Vec<Vec3> = t.iter().map(|d| *d * 0.1).collect();
    let c = compare_fields(&small, t, region);
    assert!((c.cosine - 1.0).abs() < 1e-9);
    assert!((c.largest_mm.0 / c.largest_mm.1 - 0.1).abs() < 1e-6);
    // Another target's field: the cosine catches it (jawOpen vs eyeBlink_L).
    if let (Some(a), Some(b)) = (rig.target("jawOpen"), rig.target("eyeBlink_L")) {
        let c = compare_fields(&a.position_deltas, &b.position_deltas, region);
        assert!(c.cosine < ARKIT_MIN_COSINE, "cosine {}", c.cosine);
    }
}
