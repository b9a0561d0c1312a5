//! Every bad input is refused with the error naming it, and nothing is written.

mod common;

use glam::{Vec2, Vec3, Vec4};
use mien_gltf::{
    GltfError, GltfExport, GltfOptions, MorphTarget, NormalMap, export_glb, write_glb,
};
use mien_mesh::TriangleMesh;

/// Exports with `write_glb` into a fresh folder and checks the error and that no file
/// (final or temporary) appeared.
fn refused(export: &GltfExport<'_>, options: &GltfOptions) -> GltfError {
    let dir = mien_tests::scratch!("bad");
    let path = dir.join("face.glb");
    let err = write_glb(&path, export, options).expect_err("must be refused");
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        0,
        "nothing written for: {err}"
    );
    assert!(export_glb(export, options).is_err());
    err
}

/// A way to break one input.
type Breaker<T> = Box<dyn Fn(&mut T)>;

fn with_targets<'a>(mesh: &'a TriangleMesh, targets: Vec<MorphTarget>) -> GltfExport<'a> {
    let mut e = GltfExport::new("face", mesh);
    e.morph_targets = targets;
    e
}

#[test]
fn non_finite_values_anywhere() {
    let base = common::face_with_tangents(5);
    let cases: Vec<(&str, Breaker<TriangleMesh>)> = vec![
        ("position", Box::new(|m| m.positions[7].y = f32::NAN)),
        ("position", Box::new(|m| m.positions[0].z = f32::INFINITY)),
        (
            "uv",
            Box::new(|m| m.uvs.as_mut().unwrap()[3] = Vec2::new(f32::NAN, 0.0)),
        ),
        (
            "normal",
            Box::new(|m| m.normals = Some(vec![Vec3::new(0.0, 0.0, f32::NEG_INFINITY); 25])),
        ),
        (
            "tangent",
            Box::new(|m| m.tangents.as_mut().unwrap()[1].w = f32::NAN),
        ),
        (
            "color",
            Box::new(|m| m.colors = Some(vec![Vec4::new(f32::NAN, 0.0, 0.0, 1.0); 25])),
        ),
    ];
    for (what, break_it) in cases {
        let mut mesh = base.clone();
        break_it(&mut mesh);
        let err = refused(&GltfExport::new("face", &mesh), &GltfOptions::default());
        assert!(
            matches!(&err, GltfError::NonFinite { what: w, .. } if w == what),
            "{what}: {err}"
        );
        assert!(err.to_string().contains("not a finite number"));
    }
}

#[test]
fn non_finite_target_position_names_the_target() {
    let mesh = common::face(5);
    let mut targets = common::local_targets(&mesh, 2, 30.0);
    targets[1].positions[4].x = f32::NAN;
    let err = refused(&with_targets(&mesh, targets), &GltfOptions::default());
    assert!(
        matches!(&err, GltfError::NonFinite { what, index: 4 } if what.contains("shape_01")),
        "{err}"
    );
}

#[test]
fn wrong_morph_vertex_count() {
    let mesh = common::face(5);
    let mut targets = common::local_targets(&mesh, 2, 30.0);
    targets[0].positions.pop();
    let err = refused(&with_targets(&mesh, targets), &GltfOptions::default());
    assert!(
        matches!(&err, GltfError::MorphVertexCount { target, len: 24, vertex_count: 25 } if target == "shape_00"),
        "{err}"
    );
}

#[test]
fn empty_meshes() {
    let no_triangles = TriangleMesh {
        positions: vec![Vec3::ZERO; 3],
        ..Default::default()
    };
    let nothing = TriangleMesh::default();
    for mesh in [no_triangles, nothing] {
        let err = refused(&GltfExport::new("face", &mesh), &GltfOptions::default());
        assert!(matches!(err, GltfError::EmptyMesh { .. }), "{err}");
    }
}

#[test]
fn structural_mesh_errors() {
    let mut mesh = common::face(5);
    mesh.triangles[2] = [0, 1, 99];
    let err = refused(&GltfExport::new("face", &mesh), &GltfOptions::default());
    assert!(matches!(err, GltfError::Mesh(_)), "{err}");
    assert!(err.to_string().contains("99"), "{err}");

    let mut mesh = common::face(5);
    mesh.uvs.as_mut().unwrap().pop();
    let err = refused(&GltfExport::new("face", &mesh), &GltfOptions::default());
    assert!(matches!(err, GltfError::Mesh(_)), "{err}");
}

#[test]
fn duplicate_and_empty_target_names() {
    let mesh = common::face(5);
    let mut targets = common::local_targets(&mesh, 3, 30.0);
    targets[2].name = targets[0].name.clone();
    let err = refused(&with_targets(&mesh, targets), &GltfOptions::default());
    assert!(
        matches!(&err, GltfError::DuplicateTargetName { name, first: 0, second: 2 } if name == "shape_00")
    );

    for name in ["", "  "] {
        let mut targets = common::local_targets(&mesh, 2, 30.0);
        targets[1].name = name.into();
        let err = refused(&with_targets(&mesh, targets), &GltfOptions::default());
        assert!(
            matches!(err, GltfError::EmptyTargetName { index: 1 }),
            "{err}"
        );
    }
}

#[test]
fn bad_normal_maps() {
    let mesh = common::face(5);
    let mut e = GltfExport::new("face", &mesh);
    e.normal_map = Some(NormalMap::from_png(
        b"\xff\xd8\xff\xe0 this is a JPEG, not a PNG.....".to_vec(),
    ));
    assert!(matches!(
        refused(&e, &GltfOptions::default()),
        GltfError::NormalMapNotPng { .. }
    ));
    e.normal_map = Some(NormalMap::from_png(vec![0x89, b'P', b'N', b'G']));
    assert!(matches!(
        refused(&e, &GltfOptions::default()),
        GltfError::NormalMapNotPng { .. }
    ));

    let mut no_uvs = mesh.clone();
    no_uvs.uvs = None;
    let mut e = GltfExport::new("face", &no_uvs);
    e.normal_map = Some(common::normal_map_png());
    assert!(matches!(
        refused(&e, &GltfOptions::default()),
        GltfError::NormalMapWithoutUvs
    ));
}

#[test]
fn material_out_of_range() {
    let mesh = common::face(5);
    let mut e = GltfExport::new("face", &mesh);
    e.base_color = [1.2, 0.5, 0.5, 1.0];
    assert!(matches!(
        refused(&e, &GltfOptions::default()),
        GltfError::MaterialOutOfRange { .. }
    ));
    e.base_color = [0.5, f32::NAN, 0.5, 1.0];
    assert!(matches!(
        refused(&e, &GltfOptions::default()),
        GltfError::MaterialOutOfRange { .. }
    ));
    let e = GltfExport::new("face", &mesh);
    let options = GltfOptions {
        roughness: -0.1,
        ..Default::default()
    };
    assert!(matches!(
        refused(&e, &options),
        GltfError::MaterialOutOfRange {
            what: "roughness",
            ..
        }
    ));
}

#[test]
fn bad_animations() {
    let mesh = common::face(5);
    let targets = common::local_targets(&mesh, 3, 30.0);
    let cases: Vec<(&str, Breaker<mien_gltf::WeightAnimation>)> = vec![
        (
            "weights for 3 morph targets",
            Box::new(|a| a.weights[1].pop().map(|_| ()).unwrap_or(())),
        ),
        ("key times but", Box::new(|a| a.times_s.push(2.0))),
        ("is not after", Box::new(|a| a.times_s[2] = 0.5)),
        ("negative time", Box::new(|a| a.times_s[0] = -1.0)),
        (
            "no keys",
            Box::new(|a| {
                a.times_s.clear();
                a.weights.clear();
            }),
        ),
        (
            "not a finite number",
            Box::new(|a| a.weights[0][2] = f32::NAN),
        ),
        ("not a finite number", Box::new(|a| a.times_s[1] = f32::NAN)),
    ];
    for (needle, break_it) in cases {
        let mut e = with_targets(&mesh, targets.clone());
        let mut anim = common::animation(3);
        break_it(&mut anim);
        e.animation = Some(anim);
        let err = refused(&e, &GltfOptions::default());
        assert!(
            err.to_string().contains(needle),
            "expected '{needle}' in: {err}"
        );
    }

    let mut e = GltfExport::new("face", &mesh);
    e.animation = Some(common::animation(0));
    let err = refused(&e, &GltfOptions::default());
    assert!(err.to_string().contains("no morph targets"), "{err}");
}
