//! OBJ writing: units, UVs unchanged (OBJ convention), normals, face indexing, and the
//! refusal of invalid meshes (moved here with the export options from mien-gltf).

mod common;

use glam::{Vec2, Vec3};
use mien_mesh::{
    LengthUnit, MeshError, ObjNormals, ObjWriteOptions, TriangleMesh, save_obj, write_obj,
};

/// The face-like test surface with UVs and without normals.
fn face() -> TriangleMesh {
    let mut mesh = mien_mesh::procedural::face_like(4);
    mesh.normals = None;
    mesh
}

/// What an export writes: the mesh's normals or computed ones.
fn export_options() -> ObjWriteOptions {
    ObjWriteOptions {
        normals: ObjNormals::ComputeMissing,
        ..Default::default()
    }
}

fn export_obj(mesh: &TriangleMesh, options: &ObjWriteOptions) -> Result<Vec<u8>, MeshError> {
    let mut out = Vec::new();
    write_obj(&mut out, mesh, options)?;
    Ok(out)
}

fn floats(line: &str) -> Vec<f32> {
    line.split_whitespace()
        .skip(1)
        .map(|s| s.parse().unwrap())
        .collect()
}

#[test]
fn millimetres_by_default_with_uvs_and_computed_normals() {
    let mesh = face();
    let text = String::from_utf8(export_obj(&mesh, &export_options()).unwrap()).unwrap();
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
    let mut mesh = face();
    mesh.normals = Some(vec![Vec3::new(0.0, 0.6, 0.8); mesh.vertex_count()]);
    let text = String::from_utf8(
        export_obj(
            &mesh,
            &ObjWriteOptions {
                uvs: false,
                ..export_options()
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
    let mut mesh = face();
    mesh.uvs = None;
    let options = ObjWriteOptions {
        units: LengthUnit::Metre,
        normals: ObjNormals::Omit,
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
fn save_obj_refuses_bad_meshes_without_writing() {
    let dir = common::temp_dir("obj_refuses");
    let mut mesh = face();
    save_obj(dir.join("ok.obj"), &mesh, &export_options()).unwrap();
    mesh.positions[0].x = f32::NAN;
    let err = save_obj(dir.join("bad.obj"), &mesh, &export_options()).unwrap_err();
    assert!(matches!(err, MeshError::NonFinite { .. }));
    assert!(matches!(
        export_obj(&TriangleMesh::default(), &export_options()),
        Err(MeshError::Empty)
    ));
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("ok.obj")]);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn the_default_writes_the_normals_the_mesh_has() {
    let mesh = face();
    let text = String::from_utf8(export_obj(&mesh, &ObjWriteOptions::default()).unwrap()).unwrap();
    assert!(!text.contains("\nvn "), "no normals in, none out");
    let with = mien_mesh::procedural::face_like(4);
    let text = String::from_utf8(export_obj(&with, &ObjWriteOptions::default()).unwrap()).unwrap();
    let vn: Vec<Vec3> = text
        .lines()
        .filter(|l| l.starts_with("vn "))
        .map(|l| Vec3::from_slice(&floats(l)))
        .collect();
    assert_eq!(&vn, with.normals.as_ref().unwrap());
}
