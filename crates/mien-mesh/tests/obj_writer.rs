//! OBJ export: units, UVs unchanged (OBJ convention), normals, face indexing.

mod common;

use glam::{Vec2, Vec3};
use mien_gltf::{GltfError, LengthUnit, ObjOptions, export_obj, write_obj};

fn floats(line: &str) -> Vec<f32> {
    line.split_whitespace()
        .skip(1)
        .map(|s| s.parse().unwrap())
        .collect()
}

#[test]
fn millimetres_by_default_with_uvs_and_normals() {
    let mesh = common::face(5);
    let text = String::from_utf8(export_obj(&mesh, &ObjOptions::default()).unwrap()).unwrap();
    assert!(
        text.lines().next().unwrap().ends_with("units: mm"),
        "{}",
        text.lines().next().unwrap()
    );
    let v: Vec<Vec3> = text
        .lines()
        .filter(|l| l.starts_with("v "))
        .map(|l| Vec3::from_slice(&floats(l)))
        .collect();
    assert_eq!(v, mesh.positions, "shortest round-trip formatting is exact");
    let vt: Vec<Vec2> = text
        .lines()
        .filter(|l| l.starts_with("vt "))
        .map(|l| Vec2::from_slice(&floats(l)))
        .collect();
    assert_eq!(
        &vt,
        mesh.uvs.as_ref().unwrap(),
        "UVs keep the OBJ convention"
    );
    let vn = text.lines().filter(|l| l.starts_with("vn ")).count();
    assert_eq!(vn, mesh.vertex_count());
    let faces: Vec<&str> = text.lines().filter(|l| l.starts_with("f ")).collect();
    assert_eq!(faces.len(), mesh.triangle_count());
    let [a, b, c] = mesh.triangles[0].map(|i| i + 1);
    assert_eq!(faces[0], format!("f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}"));
}

#[test]
fn given_normals_are_kept_and_uvs_can_be_left_out() {
    let mut mesh = common::face(5);
    mesh.normals = Some(vec![Vec3::new(0.0, 0.6, 0.8); mesh.vertex_count()]);
    let text = String::from_utf8(
        export_obj(
            &mesh,
            &ObjOptions {
                uvs: false,
                ..Default::default()
            },
        )
        .unwrap(),
    )
    .unwrap();
    assert!(
        text.lines()
            .filter(|l| l.starts_with("vn "))
            .all(|l| l == "vn 0 0.6 0.8")
    );
    assert!(!text.contains("\nvt "));
    assert!(text.contains("//"));
}

#[test]
fn metres_option_and_plain_faces() {
    let mut mesh = common::face(5);
    mesh.uvs = None;
    let options = ObjOptions {
        unit: LengthUnit::Metre,
        normals: false,
        ..Default::default()
    };
    let text = String::from_utf8(export_obj(&mesh, &options).unwrap()).unwrap();
    assert!(text.lines().next().unwrap().ends_with("units: m"));
    let v: Vec<Vec3> = text
        .lines()
        .filter(|l| l.starts_with("v "))
        .map(|l| Vec3::from_slice(&floats(l)))
        .collect();
    for (got, want) in v.iter().zip(&mesh.positions) {
        assert!((*got * 1000.0 - *want).abs().max_element() < 1e-4);
    }
    assert!(!text.contains("\nvt ") && !text.contains("\nvn "));
    let [a, b, c] = mesh.triangles[0].map(|i| i + 1);
    assert!(text.contains(&format!("\nf {a} {b} {c}\n")));
}

#[test]
fn write_obj_refuses_bad_meshes_without_writing() {
    let dir = common::scratch("obj");
    let mut mesh = common::face(5);
    write_obj(dir.join("ok.obj"), &mesh, &ObjOptions::default()).unwrap();
    mesh.positions[0].x = f32::NAN;
    let err = write_obj(dir.join("bad.obj"), &mesh, &ObjOptions::default()).unwrap_err();
    assert!(matches!(err, GltfError::NonFinite { .. }));
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("ok.obj")]);
}
