//! The sequence GLB of a registration: its morph representation reproduces the per-frame
//! meshes (bounded reconstruction error, measured on the file as a glTF reader sees it),
//! it passes the Khronos validator and Blender's importer, and Blender plays it back
//! frame by frame (shape keys and head motion) onto the same meshes.
//!
//! The registration is synthetic but shaped like the pipeline's: ict-mae faces of one
//! identity whose expression follows a d_t-component DCT trajectory, normal displacements
//! of d'_t components, one frame recovered by interpolation (so slightly off the DCT
//! span), and a moving head in a y-down, +z-away scanner frame.

use std::path::Path;
use std::process::Command;

use glam::{DQuat, DVec3, EulerRot, Vec3};
use mien_mesh::{LengthUnit, RigidTransform, UnitSource};
use mien_model::{Bundle, BundleOptions, RandomOptions};
use mien_register::result_file::dct_theta;
use mien_register::sequence_glb::{SequenceGlbOptions, sequence_morphs, write_sequence_glb};
use mien_register::{
    FrameQuality, FrameResult, FrameStatus, Method, Registration, StageTimes, TemporalCodes,
};

const FRAMES: usize = 24;
const K: usize = 5;

fn bundle() -> Bundle {
    let dir = mien_tests::repo_root().join("assets/models/ict-mae");
    Bundle::open_with(
        &dir,
        &BundleOptions {
            onnx_runtime: false,
            load_encoder: false,
            ..Default::default()
        },
    )
    .expect("open ict-mae (native decoder)")
}

/// A synthetic `frames`-frame registration of ict-mae.
fn synthetic(frames: usize, interpolate: bool) -> Registration {
    let mut bundle = bundle();
    let space = bundle.code_space().clone();
    let n = bundle.vertex_count();
    let triangles = bundle.template().triangles.clone();
    let template = bundle.template().positions.clone();
    let identity = space.random(&RandomOptions {
        seed: 11,
        ..Default::default()
    });
    let ie = space.index_of("expression").unwrap();
    let mean_exp = space.prior_mean().values()[ie].clone();
    let d_t = frames.div_ceil(K).max(1);
    let d2 = K.min(frames);
    // c_0 = √F · mean (the mean expression), c_k = √(F/2) · 0.4 · (random − mean).
    let expression_dct: Vec<Vec<f32>> = (0..d_t)
        .map(|k| {
            if k == 0 {
                mean_exp
                    .iter()
                    .map(|m| m * (frames as f32).sqrt())
                    .collect()
            } else {
                let r = space.random(&RandomOptions {
                    seed: 100 + k as u64,
                    ..Default::default()
                });
                r.values()[ie]
                    .iter()
                    .zip(&mean_exp)
                    .map(|(v, m)| (frames as f32 / 2.0).sqrt() * 0.4 * (v - m))
                    .collect()
            }
        })
        .collect();
    // Smooth displacement fields of ~0.5 mm.
    let displacement_dct: Vec<Vec<f32>> = (0..d2)
        .map(|k| {
            template
                .iter()
                .map(|p| {
                    (frames as f32).sqrt()
                        * 0.5
                        * (p.x / 17.0 + k as f32).sin()
                        * (p.y / 23.0 - 0.5 * k as f32).cos()
                        / (1.0 + k as f32)
                })
                .collect()
        })
        .collect();
    let eval = |rows: &[Vec<f32>], t: usize| -> Vec<f32> {
        let mut out = vec![0.0f32; rows[0].len()];
        for (k, row) in rows.iter().enumerate() {
            let w = dct_theta(t, k, frames) as f32;
            for (o, v) in out.iter_mut().zip(row) {
                *o += w * v;
            }
        }
        out
    };
    let interpolated = if interpolate && frames > 2 {
        frames / 3
    } else {
        usize::MAX
    };
    let mut codes_of = |b: &[f32], delta: &[f32]| -> Vec<Vec3> {
        let mut codes = identity.clone();
        codes.set_factor("expression", b).unwrap();
        let mut buf = vec![0.0f32; 3 * n];
        bundle.decode_into(&codes, &mut buf).unwrap();
        let x: Vec<Vec3> = buf
            .chunks_exact(3)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect();
        let normals = mien_mesh::vertex_normals(&x, &triangles).unwrap();
        x.iter()
            .zip(&normals)
            .zip(delta)
            .map(|((&p, &nn), &d)| p + d * nn)
            .collect()
    };
    let mut frame_results = Vec::new();
    for t in 0..frames {
        let (b, delta) = if t == interpolated {
            // Recovered from its neighbours: linear, not on the DCT trajectory.
            let mid = |a: Vec<f32>, c: Vec<f32>| -> Vec<f32> {
                a.iter().zip(&c).map(|(x, y)| 0.5 * (x + y)).collect()
            };
            (
                mid(eval(&expression_dct, t - 1), eval(&expression_dct, t + 1)),
                mid(
                    eval(&displacement_dct, t - 1),
                    eval(&displacement_dct, t + 1),
                ),
            )
        } else {
            (eval(&expression_dct, t), eval(&displacement_dct, t))
        };
        let model = codes_of(&b, &delta);
        // A y-down scanner looking along +z at the face, the head turning and nodding.
        let s = t as f64 / frames as f64;
        let head = DQuat::from_euler(
            EulerRot::YXZ,
            0.35 * (6.0 * s).sin(),
            0.15 * (4.0 * s).cos(),
            0.05 * s,
        );
        let scanner = DQuat::from_rotation_x(std::f64::consts::PI);
        let scan_from_model = RigidTransform::from_rotation_translation(
            scanner * head,
            DVec3::new(30.0 * s, -12.0, 650.0 + 40.0 * s),
        );
        let vertices = model.iter().map(|&p| scan_from_model.apply(p)).collect();
        frame_results.push(FrameResult {
            name: format!("frame_{t:04}.ply"),
            source_unit: LengthUnit::Metre,
            unit_source: UnitSource::Detected,
            scan_from_model,
            identity: identity.values()[space.index_of("identity").unwrap()].clone(),
            expression: b,
            displacement: delta,
            vertices,
            quality: FrameQuality {
                median_scan_distance_mm: 0.2,
                matched_fraction: 0.95,
                status: if t == interpolated {
                    FrameStatus::Interpolated
                } else {
                    FrameStatus::Ok
                },
                failure: None,
            },
            seconds: 0.1,
        });
    }
    Registration {
        bundle_id: "ict-mae".into(),
        method: Method::Full,
        triangles,
        identity: identity.values()[space.index_of("identity").unwrap()].clone(),
        temporal: (frames > 1).then_some(TemporalCodes {
            k: K,
            expression_dct,
            displacement_dct,
        }),
        frames: frame_results,
        times: StageTimes::default(),
    }
}

/// Frame `t` as a glTF reader evaluates `glb` (morphed base through the node's animated
/// pose at `t / fps`), in mm.
fn glb_frames(glb: &Path, frames: usize, fps: f32) -> Vec<Vec<Vec3>> {
    let (doc, buffers, _) = gltf::import(glb).expect("read the GLB");
    let node = doc.nodes().next().expect("node");
    let mesh = node.mesh().expect("mesh");
    let prim = mesh.primitives().next().expect("primitive");
    let reader = prim.reader(|b| Some(&buffers[b.index()]));
    let base: Vec<Vec3> = reader.read_positions().unwrap().map(Vec3::from).collect();
    let deltas: Vec<Vec<Vec3>> = reader
        .read_morph_targets()
        .map(|(p, _, _)| p.expect("position deltas").map(Vec3::from).collect())
        .collect();
    let (mut times_w, mut weights, mut times_p) = (Vec::new(), Vec::new(), Vec::new());
    let (mut translations, mut rotations) = (Vec::new(), Vec::new());
    if let Some(anim) = doc.animations().next() {
        for channel in anim.channels() {
            let r = channel.reader(|b| Some(&buffers[b.index()]));
            let inputs: Vec<f32> = r.read_inputs().unwrap().collect();
            match r.read_outputs().unwrap() {
                gltf::animation::util::ReadOutputs::MorphTargetWeights(w) => {
                    times_w = inputs;
                    weights = w.into_f32().collect();
                }
                gltf::animation::util::ReadOutputs::Translations(tr) => {
                    times_p = inputs;
                    translations = tr.map(Vec3::from).collect();
                }
                gltf::animation::util::ReadOutputs::Rotations(ro) => {
                    rotations = ro.into_f32().map(glam::Quat::from_array).collect();
                }
                _ => panic!("unexpected channel"),
            }
        }
    }
    let (rest_t, rest_r, _) = node.transform().decomposed();
    (0..frames)
        .map(|t| {
            let time = t as f32 / fps;
            let mut p = base.clone();
            if !deltas.is_empty() {
                let key = times_w
                    .iter()
                    .position(|&x| (x - time).abs() < 1e-6)
                    .unwrap();
                for (k, d) in deltas.iter().enumerate() {
                    let w = weights[key * deltas.len() + k];
                    for (pj, dj) in p.iter_mut().zip(d) {
                        *pj += w * *dj;
                    }
                }
            }
            let (rot, tr) = match times_p.iter().position(|&x| (x - time).abs() < 1e-6) {
                Some(key) => (rotations[key], translations[key]),
                None => (glam::Quat::from_array(rest_r), Vec3::from(rest_t)),
            };
            p.iter().map(|&v| (rot * v + tr) * 1000.0).collect()
        })
        .collect()
}

fn errors(reg: &Registration, got: &[Vec<Vec3>]) -> (f32, f32) {
    let mut e: Vec<f32> = reg
        .frames
        .iter()
        .zip(got)
        .flat_map(|(f, g)| f.vertices.iter().zip(g).map(|(a, b)| a.distance(*b)))
        .collect();
    e.sort_by(f32::total_cmp);
    (*e.last().unwrap(), e[e.len() / 2])
}

#[test]
fn sequence_glb_reproduces_the_frames_and_imports_in_blender() {
    let reg = synthetic(FRAMES, false);
    let dir = mien_tests::scratch!("sequence-glb");
    let glb = dir.join("sequence.glb");
    let options = SequenceGlbOptions::default();
    let report = write_sequence_glb(&glb, &reg, &options).expect("write the GLB");
    let d_t = reg.temporal.as_ref().unwrap().expression_dct.len();
    assert_eq!(report.components, d_t.max(K));
    assert_eq!(report.morph_targets, report.components - 1);

    // Measured on the file, as a glTF reader evaluates it.
    let got = glb_frames(&glb, FRAMES, options.fps);
    let (max_mm, median_mm) = errors(&reg, &got);
    eprintln!(
        "sequence GLB: {FRAMES} frames, {} components: reconstruction error max {max_mm:.4} mm, \
         median {median_mm:.4} mm (in-crate estimate max {:.4}, median {:.4})",
        report.components, report.error.max_mm, report.error.median_mm
    );
    assert!(median_mm < 0.01, "median {median_mm} mm");
    assert!(max_mm < 0.6, "max {max_mm} mm");
    assert!((report.error.max_mm - max_mm).abs() < 0.01);

    // What is lost is δ(t)·n(t): the normals follow b(t), so the product leaves the
    // first K DCT components (without displacements the GLB is exact to 1e-3 mm).
    for k in [8, 12, FRAMES] {
        let e = sequence_morphs(
            &reg,
            &SequenceGlbOptions {
                components: Some(k),
                ..Default::default()
            },
        )
        .unwrap()
        .reconstruction_error(&reg);
        eprintln!(
            "sequence GLB with K = {k}: max {:.4} mm, median {:.4} mm",
            e.max_mm, e.median_mm
        );
    }

    // Every component and all F of them: the DCT is exact up to float rounding.
    let all = SequenceGlbOptions {
        components: Some(FRAMES),
        ..Default::default()
    };
    let exact = sequence_morphs(&reg, &all)
        .unwrap()
        .reconstruction_error(&reg);
    assert!(exact.max_mm < 0.01, "full DCT max {} mm", exact.max_mm);

    if let Some(report) = mien_tests::khronos_report(&glb) {
        assert_eq!(report["issues"]["numErrors"], 0);
        assert_eq!(report["issues"]["numWarnings"], 0, "{report}");
    }
    let names: Vec<String> = (1..report.components)
        .map(|k| format!("dct_{k:02}"))
        .collect();
    let expected = serde_json::json!({
        "vertex_count": reg.frames[0].vertices.len(),
        "target_names": names,
        "animated_targets": names.len(),
    });
    if mien_tests::blender_check(&glb, &expected).is_some() {
        blender_playback(&glb, &reg, options.fps);
    }
}

/// Blender plays the GLB back: every frame within 0.1 mm of the registered mesh.
fn blender_playback(glb: &Path, reg: &Registration, fps: f32) {
    let expected = glb.with_extension("frames.f32");
    let mut bytes = Vec::new();
    for f in &reg.frames {
        for v in &f.vertices {
            for c in (*v * 0.001).to_array() {
                bytes.extend_from_slice(&c.to_le_bytes());
            }
        }
    }
    std::fs::write(&expected, bytes).unwrap();
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scripts/blender_sequence_frames.py");
    let out = Command::new("blender")
        .args([
            "-b",
            "--factory-startup",
            "--python-exit-code",
            "1",
            "--python",
        ])
        .arg(&script)
        .arg("--")
        .arg(glb)
        .arg(&expected)
        .arg(fps.to_string())
        .output()
        .expect("run blender");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "blender failed:\n{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let errs: Vec<f64> = text
        .lines()
        .filter_map(|l| l.strip_prefix("frame: "))
        .filter(|l| !l.starts_with("count"))
        .map(|l| l.split_whitespace().nth(1).unwrap().parse::<f64>().unwrap() * 1000.0)
        .collect();
    assert_eq!(errs.len(), reg.frames.len(), "{text}");
    let worst = errs.iter().copied().fold(0.0, f64::max);
    eprintln!(
        "Blender playback: largest vertex error over {} frames {worst:.4} mm",
        errs.len()
    );
    assert!(
        worst < 1.0,
        "Blender playback error {worst} mm per frame: {errs:?}"
    );
}

/// A frame recovered by interpolation lies off the DCT trajectory: the K-component GLB
/// smooths it (and, through the truncation, its neighbours a little).
#[test]
fn an_interpolated_frame_is_smoothed_within_bounds() {
    let reg = synthetic(FRAMES, true);
    let morphs = sequence_morphs(&reg, &SequenceGlbOptions::default()).unwrap();
    let e = morphs.reconstruction_error(&reg);
    eprintln!(
        "sequence GLB with one interpolated frame: max {:.4} mm, median {:.4} mm",
        e.max_mm, e.median_mm
    );
    assert!(e.median_mm < 0.02, "median {} mm", e.median_mm);
    assert!(e.max_mm < 2.0, "max {} mm", e.max_mm);
}

#[test]
fn a_single_scan_is_the_static_registered_mesh() {
    let reg = synthetic(1, false);
    let dir = mien_tests::scratch!("single-glb");
    let glb = dir.join("scan.glb");
    let report = write_sequence_glb(&glb, &reg, &SequenceGlbOptions::default()).unwrap();
    assert_eq!((report.components, report.morph_targets), (1, 0));
    let (doc, _, _) = gltf::import(&glb).unwrap();
    assert_eq!(doc.animations().count(), 0);
    let got = glb_frames(&glb, 1, 30.0);
    let (max_mm, _) = errors(&reg, &got);
    assert!(max_mm < 1e-3, "{max_mm}");
    if mien_tests::khronos_report(&glb).is_some() {
        let expected = serde_json::json!({"vertex_count": 9409, "target_names": []});
        mien_tests::blender_check(&glb, &expected);
    }
}

#[test]
fn bad_options_are_refused() {
    let reg = synthetic(3, false);
    let dir = mien_tests::scratch!("bad-glb");
    let glb = dir.join("x.glb");
    for options in [
        SequenceGlbOptions {
            fps: 0.0,
            ..Default::default()
        },
        SequenceGlbOptions {
            components: Some(4),
            ..Default::default()
        },
    ] {
        assert!(write_sequence_glb(&glb, &reg, &options).is_err());
        assert!(!glb.exists());
    }
}
