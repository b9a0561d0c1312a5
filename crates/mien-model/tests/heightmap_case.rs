//! `mien_mesh::heightmap` against its Python twin: `training/tests/fixtures/heightmap_case.json`
//! (written by `python -m mien_training.heightmap --write-fixture ...`). Lives here because
//! mien-model has the JSON reader; skipped with a message while the fixture is absent.

mod common;

use mien_mesh::heightmap::{HeightmapSpec, render_heightmap, render_heightmap_f64};

#[test]
fn rust_heightmap_equals_python_fixture() {
    let path = common::repo_root().join("training/tests/fixtures/heightmap_case.json");
    if !path.is_file() {
        println!(
            "SKIPPED rust_heightmap_equals_python_fixture: {} does not exist yet",
            path.display()
        );
        return;
    }
    let case: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let s = &case["spec"];
    let spec = HeightmapSpec {
        resolution: s["resolution"].as_u64().unwrap() as usize,
        center_mm: [
            s["center_mm"][0].as_f64().unwrap(),
            s["center_mm"][1].as_f64().unwrap(),
        ],
        extent_mm: s["extent_mm"].as_f64().unwrap(),
        z_near_mm: s["z_near_mm"].as_f64().unwrap(),
        z_far_mm: s["z_far_mm"].as_f64().unwrap(),
    };
    let vertices: Vec<[f64; 3]> = case["vertices"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| {
            [
                v[0].as_f64().unwrap(),
                v[1].as_f64().unwrap(),
                v[2].as_f64().unwrap(),
            ]
        })
        .collect();
    let triangles: Vec<[u32; 3]> = case["triangles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| [0, 1, 2].map(|k| t[k].as_u64().unwrap() as u32))
        .collect();
    let expected: Vec<f32> = case["expected"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|row| {
            row.as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap() as f32)
        })
        .collect();
    let covered: Vec<bool> = case["covered"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|row| row.as_array().unwrap().iter().map(|v| v.as_bool().unwrap()))
        .collect();
    let tolerance = case["tolerance"].as_f64().unwrap_or(1e-6) as f32;
    assert_eq!(expected.len(), spec.pixel_count());

    // float64 input: the same arithmetic as numpy, so the same image.
    let mut img = vec![0.0f32; spec.pixel_count()];
    render_heightmap_f64(&vertices, &triangles, &spec, &mut img).unwrap();
    let worst = common::max_abs_diff(&img, &expected);
    let differing = img.iter().zip(&expected).filter(|(a, b)| a != b).count();
    println!(
        "heightmap fixture: {} px, {} covered, max |rust − python| = {worst:.3e}, {differing} px not bit-identical",
        img.len(),
        covered.iter().filter(|c| **c).count()
    );
    assert!(worst <= tolerance, "max diff {worst} > {tolerance}");
    for (k, (&v, &c)) in img.iter().zip(&covered).enumerate() {
        if !c {
            assert_eq!(
                v, 0.0,
                "pixel {k} is uncovered in Python and must be exactly 0"
            );
        }
    }

    // float32 input (the app's meshes): within float32 rounding of the positions.
    let v32: Vec<glam::Vec3> = vertices
        .iter()
        .map(|p| glam::Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32))
        .collect();
    render_heightmap(&v32, &triangles, &spec, &mut img).unwrap();
    let worst32 = common::max_abs_diff(&img, &expected);
    println!("heightmap fixture, float32 positions: max diff {worst32:.3e}");
    assert!(worst32 < 1e-5);
}
