//! Integration tests of the loaders and writers: round trips, units, bad input, limits,
//! large files and (when present) the ICT FaceKit mesh.

mod common;

use std::time::Instant;

use glam::{Mat4, Quat, Vec3};
use mien_mesh::{
    LengthUnit, LoadOptions, MeshError, MeshFormat, ObjWriteOptions, PlyEncoding, PlyWriteOptions,
    TriangleMesh, UnitChoice, UnitSource, load_mesh, load_mesh_from_bytes, write_obj, write_ply,
};
use rand::Rng;

fn obj_bytes(mesh: &TriangleMesh) -> Vec<u8> {
    let mut out = Vec::new();
    write_obj(&mut out, mesh, &ObjWriteOptions::default()).unwrap();
    out
}

fn ply_bytes(mesh: &TriangleMesh, encoding: PlyEncoding) -> Vec<u8> {
    let mut out = Vec::new();
    write_ply(
        &mut out,
        mesh,
        &PlyWriteOptions {
            encoding,
            ..Default::default()
        },
    )
    .unwrap();
    out
}

fn load(bytes: &[u8], format: MeshFormat) -> Result<mien_mesh::LoadedMesh, MeshError> {
    load_mesh_from_bytes(bytes, format, &LoadOptions::default())
}

fn assert_same_mesh(a: &TriangleMesh, b: &TriangleMesh, pos_tol: f32) {
    assert_eq!(a.positions.len(), b.positions.len());
    assert_eq!(a.triangles, b.triangles);
    assert!(common::max_distance(&a.positions, &b.positions) <= pos_tol);
    if let (Some(x), Some(y)) = (&a.normals, &b.normals) {
        assert!(common::max_distance(x, y) < 1e-5);
    }
    assert_eq!(a.uvs.is_some(), b.uvs.is_some());
    if let (Some(x), Some(y)) = (&a.uvs, &b.uvs) {
        assert!(x.iter().zip(y).all(|(p, q)| (*p - *q).length() < 1e-6));
    }
    assert_eq!(a.colors.is_some(), b.colors.is_some());
    if let (Some(x), Some(y)) = (&a.colors, &b.colors) {
        assert!(
            x.iter().zip(y).all(|(p, q)| (*p - *q).length() < 1e-6),
            "colours differ"
        );
    }
}

// ---------------------------------------------------------------- round trips

#[test]
fn obj_round_trip() {
    let mesh = common::small_mesh_with_attributes();
    let loaded = load(&obj_bytes(&mesh), MeshFormat::Obj).unwrap();
    assert_eq!(loaded.format, MeshFormat::Obj);
    assert_eq!(loaded.source_units, LengthUnit::Millimetre);
    assert_eq!(loaded.source_vertex_count, mesh.vertex_count());
    assert_same_mesh(&mesh, &loaded.mesh, 0.0);
}

#[test]
fn ply_ascii_round_trip() {
    let mesh = common::small_mesh_with_attributes();
    let loaded = load(&ply_bytes(&mesh, PlyEncoding::Ascii), MeshFormat::Ply).unwrap();
    assert_same_mesh(&mesh, &loaded.mesh, 0.0);
}

#[test]
fn ply_binary_little_endian_round_trip() {
    let mesh = common::small_mesh_with_attributes();
    let loaded = load(
        &ply_bytes(&mesh, PlyEncoding::BinaryLittleEndian),
        MeshFormat::Ply,
    )
    .unwrap();
    assert_same_mesh(&mesh, &loaded.mesh, 0.0);
}

#[test]
fn ply_binary_big_endian_round_trip() {
    let mesh = common::small_mesh_with_attributes();
    let loaded = load(
        &ply_bytes(&mesh, PlyEncoding::BinaryBigEndian),
        MeshFormat::Ply,
    )
    .unwrap();
    assert_same_mesh(&mesh, &loaded.mesh, 0.0);
}

#[test]
fn glb_round_trip_in_metres() {
    let mut mesh = common::small_mesh_with_attributes();
    let mut in_metres = mesh.clone();
    in_metres.scale(0.001);
    let loaded = load(
        &common::write_glb(&in_metres, Mat4::IDENTITY),
        MeshFormat::Glb,
    )
    .unwrap();
    assert_eq!(loaded.source_units, LengthUnit::Metre);
    assert_eq!(loaded.unit_source, UnitSource::FormatSpecification);
    mesh.colors = loaded
        .mesh
        .colors
        .clone()
        .map(|_| mesh.colors.clone().unwrap());
    assert_same_mesh(&mesh, &loaded.mesh, 1e-3);
}

#[test]
fn glb_applies_node_transform() {
    let mesh = mien_mesh::procedural::face_like(6);
    let mut in_metres = mesh.clone();
    in_metres.scale(0.001);
    let node = Mat4::from_scale_rotation_translation(
        Vec3::splat(2.0),
        Quat::from_rotation_y(0.5),
        Vec3::new(0.1, 0.0, -0.05),
    );
    let loaded = load(&common::write_glb(&in_metres, node), MeshFormat::Glb).unwrap();
    let expected: Vec<Vec3> = in_metres
        .positions
        .iter()
        .map(|&p| node.transform_point3(p) * 1000.0)
        .collect();
    assert!(common::max_distance(&expected, &loaded.mesh.positions) < 1e-3);
    let n0 = loaded.mesh.normals.as_ref().unwrap()[0];
    let expected_n = Quat::from_rotation_y(0.5) * mesh.normals.as_ref().unwrap()[0];
    assert!((n0 - expected_n).length() < 1e-5);
    // A mirroring node flips the winding so that normals stay outward.
    let mirror = Mat4::from_scale(Vec3::new(-1.0, 1.0, 1.0));
    let mirrored = load(&common::write_glb(&in_metres, mirror), MeshFormat::Glb).unwrap();
    assert_ne!(mirrored.mesh.triangles[0], loaded.mesh.triangles[0]);
    let face = mien_mesh::face_normals(&mirrored.mesh.positions, &mirrored.mesh.triangles).unwrap();
    assert!(face[face.len() / 2].z > 0.0);
}

#[test]
fn gltf_with_adjacent_buffer_file_loads_from_path() {
    let mut mesh = mien_mesh::procedural::face_like(5);
    mesh.scale(0.001);
    let dir = common::temp_dir("gltf_adjacent");
    let (json, bin) = common::gltf_parts(&mesh, Mat4::IDENTITY, Some("mesh_buffer.bin"));
    std::fs::write(dir.join("mesh_buffer.bin"), bin).unwrap();
    std::fs::write(dir.join("head.gltf"), &json).unwrap();
    let loaded = load_mesh(dir.join("head.gltf"), &LoadOptions::default()).unwrap();
    assert_eq!(loaded.format, MeshFormat::Gltf);
    assert_eq!(loaded.mesh.vertex_count(), mesh.vertex_count());
    // From bytes, an external buffer cannot be resolved: a clean error.
    assert!(load(json.as_bytes(), MeshFormat::Gltf).is_err());
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn save_obj_and_save_ply_files_load_back_through_load_mesh() {
    let mesh = common::small_mesh_with_attributes();
    let dir = common::temp_dir("save_files");
    mien_mesh::save_obj(
        dir.join("a.obj"),
        &mesh,
        &ObjWriteOptions {
            units: LengthUnit::Centimetre,
            ..Default::default()
        },
    )
    .unwrap();
    mien_mesh::save_ply(dir.join("a.ply"), &mesh, &PlyWriteOptions::default()).unwrap();
    let obj = load_mesh(dir.join("a.obj"), &LoadOptions::default()).unwrap();
    assert_eq!(obj.source_units, LengthUnit::Centimetre);
    assert!(common::max_distance(&obj.mesh.positions, &mesh.positions) < 1e-3);
    let ply = load_mesh(dir.join("a.ply"), &LoadOptions::default()).unwrap();
    assert_same_mesh(&mesh, &ply.mesh, 0.0);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn obj_quads_polygons_seams_and_multiple_objects() {
    let text = "\
o first
v 0 0 0
v 100 0 0
v 100 100 0
v 0 100 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vt 0.5 0.5
f 1/1 2/2 3/3 4/4
o second
v 200 0 0
v 250 50 0
v 200 100 0
v 150 100 0
v 150 0 0
g part
f 5/5 6/1 7/2 8/3 9/4
f -9/5 -8/2 -7/3
l 1 2
";
    let loaded = load(text.as_bytes(), MeshFormat::Obj).unwrap();
    let m = &loaded.mesh;
    assert_eq!(m.triangle_count(), 2 + 3 + 1);
    assert_eq!(loaded.source_vertex_count, 9);
    // Vertex 1 (index 0) is used with uv 1 and with uv 5: one seam copy is appended.
    assert_eq!(m.vertex_count(), 10);
    assert_eq!(loaded.source_vertex[9], 0);
    assert_eq!(m.positions[9], m.positions[0]);
    assert_eq!(m.uvs.as_ref().unwrap()[9], glam::Vec2::new(0.5, 0.5));
    assert_eq!(&loaded.source_vertex[..9], &[0, 1, 2, 3, 4, 5, 6, 7, 8]);
    assert!(loaded.warnings.iter().any(|w| w.contains("point/line")));
}

// ---------------------------------------------------------------- units

fn scaled_obj(factor: f32) -> Vec<u8> {
    let mut mesh = mien_mesh::procedural::face_like(10);
    mesh.scale(factor);
    obj_bytes(&mesh)
}

#[test]
fn units_are_detected_for_m_cm_and_mm_versions_of_the_same_mesh() {
    let reference = mien_mesh::procedural::face_like(10);
    for (factor, unit) in [
        (0.001, LengthUnit::Metre),
        (0.1, LengthUnit::Centimetre),
        (1.0, LengthUnit::Millimetre),
    ] {
        let loaded = load(&scaled_obj(factor), MeshFormat::Obj).unwrap();
        assert_eq!(loaded.detected_units, unit, "factor {factor}");
        assert_eq!(loaded.source_units, unit);
        assert!(loaded.unit_was_detected());
        let err = common::max_distance(&loaded.mesh.positions, &reference.positions);
        assert!(err < 1e-3, "factor {factor}: error {err} mm");
        assert!(loaded.warnings.is_empty(), "{:?}", loaded.warnings);
    }
}

#[test]
fn unit_override_wins_over_detection() {
    let options = LoadOptions {
        units: UnitChoice::Fixed(LengthUnit::Millimetre),
        ..Default::default()
    };
    let loaded = load_mesh_from_bytes(&scaled_obj(0.1), MeshFormat::Obj, &options).unwrap();
    assert_eq!(loaded.detected_units, LengthUnit::Centimetre);
    assert_eq!(loaded.source_units, LengthUnit::Millimetre);
    assert_eq!(loaded.unit_source, UnitSource::Override);
    let diag = loaded.mesh.bounds().unwrap().diagonal();
    assert!(diag < 40.0, "not rescaled: {diag}");
    assert!(loaded.warnings.iter().any(|w| w.contains("unusual")));
    // Re-interpreting afterwards rescales.
    let mut loaded = loaded;
    loaded.reinterpret_units(LengthUnit::Centimetre);
    assert!((loaded.mesh.bounds().unwrap().diagonal() - 10.0 * diag).abs() < 1e-2);
}

#[test]
fn gltf_defaults_to_metres_unless_overridden() {
    let mesh = mien_mesh::procedural::face_like(6); // in mm, but glTF says metres
    let glb = common::write_glb(&mesh, Mat4::IDENTITY);
    let auto = load(&glb, MeshFormat::Glb).unwrap();
    assert_eq!(auto.source_units, LengthUnit::Metre);
    assert_eq!(auto.detected_units, LengthUnit::Millimetre);
    assert!(auto.warnings.iter().any(|w| w.contains("by specification")));
    let options = LoadOptions {
        units: UnitChoice::Fixed(LengthUnit::Millimetre),
        ..Default::default()
    };
    let fixed = load_mesh_from_bytes(&glb, MeshFormat::Glb, &options).unwrap();
    assert!(common::max_distance(&fixed.mesh.positions, &mesh.positions) < 1e-4);
}

// ---------------------------------------------------------------- bad input, one case per test

fn never_panics(format: MeshFormat, inputs: impl Iterator<Item = Vec<u8>>) {
    let options = LoadOptions {
        max_triangles: 1 << 20,
        max_vertices: 1 << 20,
        ..Default::default()
    };
    for bytes in inputs {
        if let Ok(loaded) = load_mesh_from_bytes(&bytes, format, &options) {
            loaded.mesh.validate().unwrap();
        }
    }
}

fn random_buffers(seed: u64, prefix: &'static [u8]) -> impl Iterator<Item = Vec<u8>> {
    let mut r = common::rng(seed);
    (0..300).map(move |_| {
        let len = r.random_range(0..600);
        let mut v = prefix.to_vec();
        v.extend((0..len).map(|_| r.random::<u8>()));
        v
    })
}

fn truncations(bytes: Vec<u8>) -> impl Iterator<Item = Vec<u8>> {
    let n = bytes.len();
    let mut cuts: Vec<usize> = (0..n.min(64)).collect();
    cuts.extend((1..40).map(|k| k * n / 40));
    cuts.into_iter().map(move |c| bytes[..c].to_vec())
}

fn mutations(bytes: Vec<u8>, seed: u64) -> impl Iterator<Item = Vec<u8>> {
    let mut r = common::rng(seed);
    (0..300).map(move |_| {
        let mut v = bytes.clone();
        for _ in 0..r.random_range(1..8) {
            let i = r.random_range(0..v.len());
            v[i] = r.random();
        }
        v
    })
}

#[test]
fn obj_random_bytes_never_panic() {
    never_panics(MeshFormat::Obj, random_buffers(1, b""));
    never_panics(
        MeshFormat::Obj,
        random_buffers(2, b"v 1 2 3\nv 4 5 6\nv 7 8 9\nf "),
    );
}

#[test]
fn obj_truncated_and_mutated_never_panic() {
    let bytes = obj_bytes(&common::small_mesh_with_attributes());
    never_panics(MeshFormat::Obj, truncations(bytes.clone()));
    never_panics(MeshFormat::Obj, mutations(bytes, 3));
}

#[test]
fn obj_huge_relative_and_zero_indices_are_errors() {
    for face in [
        "f 1/-1000000000000000000 2 3",
        "f 0 1 2",
        "f 1 2 99999999999999999999",
        "f -4 1 2",
        "f 1/1/1/1 2 3",
    ] {
        let text = format!("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\n{face}\n");
        assert!(load(text.as_bytes(), MeshFormat::Obj).is_err(), "{face}");
    }
}

#[test]
fn obj_garbage_numbers_are_parse_errors() {
    let err = load(b"v 1 2 x\nf 1 1 1\n", MeshFormat::Obj).unwrap_err();
    assert!(matches!(err, MeshError::Parse { .. }), "{err}");
    assert!(err.to_string().contains("line 1"));
}

#[test]
fn ply_random_bytes_never_panic() {
    never_panics(MeshFormat::Ply, random_buffers(4, b""));
    never_panics(MeshFormat::Ply, random_buffers(5, b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"));
    never_panics(MeshFormat::Ply, random_buffers(6, b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"));
}

#[test]
fn ply_truncated_ascii_never_panics() {
    let bytes = ply_bytes(&common::small_mesh_with_attributes(), PlyEncoding::Ascii);
    never_panics(MeshFormat::Ply, truncations(bytes.clone()));
    never_panics(MeshFormat::Ply, mutations(bytes, 7));
}

#[test]
fn ply_truncated_binary_is_an_error() {
    for encoding in [
        PlyEncoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian,
    ] {
        let bytes = ply_bytes(&common::small_mesh_with_attributes(), encoding);
        let header_end = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        for cut in [
            0,
            3,
            header_end - 5,
            header_end,
            header_end + 1,
            bytes.len() / 2,
            bytes.len() - 1,
        ] {
            assert!(
                load(&bytes[..cut], MeshFormat::Ply).is_err(),
                "cut at {cut} of {}",
                bytes.len()
            );
        }
        never_panics(MeshFormat::Ply, truncations(bytes.clone()));
        never_panics(MeshFormat::Ply, mutations(bytes, 8));
    }
}

#[test]
fn ply_header_claiming_10e12_vertices_fails_fast_without_allocating() {
    let text = "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\0\0\0\0";
    let start = Instant::now();
    let err = load(text.as_bytes(), MeshFormat::Ply).unwrap_err();
    assert!(
        start.elapsed().as_millis() < 100,
        "took {:?}",
        start.elapsed()
    );
    assert!(err.to_string().contains("1000000000000"), "{err}");
    // Same in ASCII, and with an absurd face count.
    let ascii = text.replace("binary_little_endian", "ascii");
    assert!(load(ascii.as_bytes(), MeshFormat::Ply).is_err());
    let faces = "ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 1000000000000\nproperty list uchar int vertex_indices\nend_header\n";
    assert!(load(faces.as_bytes(), MeshFormat::Ply).is_err());
}

#[test]
fn ply_list_length_larger_than_file_is_an_error() {
    let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list int int vertex_indices\nend_header\n".to_vec();
    for v in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
        for c in v {
            bytes.extend_from_slice(&c.to_le_bytes());
        }
    }
    bytes.extend_from_slice(&i32::MAX.to_le_bytes());
    bytes.extend_from_slice(&[0; 12]);
    let start = Instant::now();
    assert!(load(&bytes, MeshFormat::Ply).is_err());
    assert!(start.elapsed().as_millis() < 100);
}

#[test]
fn ply_bad_headers_are_errors() {
    let cases: &[&[u8]] = &[
        b"",
        b"ply",
        b"ply\n",
        b"plyx\nformat ascii 1.0\nend_header\n",
        b"ply\nformat ascii 1.0\n",
        b"ply\nformat nonsense 1.0\nend_header\n",
        b"ply\nend_header\n",
        b"ply\nformat ascii 1.0\nproperty float x\nend_header\n",
        b"ply\nformat ascii 1.0\nelement vertex -3\nend_header\n",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quux x\nend_header\n0\n",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty list float int x\nend_header\n0\n",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n",
        b"ply\nformat ascii 1.0\nbogus line\nend_header\n",
        b"ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n3 0 1 2\n",
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty uchar flags\nend_header\n0 0 0\n1 0 0\n0 1 0\n1\n",
    ];
    for (i, c) in cases.iter().enumerate() {
        assert!(load(c, MeshFormat::Ply).is_err(), "case {i} loaded");
    }
}

#[test]
fn ply_skips_unknown_elements_and_list_properties() {
    let text = "ply\nformat ascii 1.0\ncomment hello\nobj_info scanner\nelement camera 2\nproperty float fov\nproperty list uchar float tags\nelement vertex 4\nproperty double x\nproperty int y\nproperty float z\nproperty list uchar int neighbours\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty float confidence\nelement face 1\nproperty uchar flags\nproperty list uchar uint vertex_index\nproperty list uchar float texcoord\nelement edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n\
60 2 1 2\n45 0\n\
0 0 0 2 1 2 255 0 0 0.5\n100 0 0 0 0 255 0 0.5\n100 100 0 1 3 0 0 255 0.5\n0 100 5 0 255 255 255 1\n\
7 4 0 1 2 3 6 0 0 1 0 1 1\n\
0 1\n";
    let loaded = load(text.as_bytes(), MeshFormat::Ply).unwrap();
    let m = &loaded.mesh;
    assert_eq!(m.vertex_count(), 4);
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(m.positions[3], Vec3::new(0.0, 100.0, 5.0));
    assert_eq!(
        m.colors.as_ref().unwrap()[1],
        glam::Vec4::new(0.0, 1.0, 0.0, 1.0)
    );
}

#[test]
fn glb_random_bytes_never_panic() {
    never_panics(MeshFormat::Glb, random_buffers(9, b""));
    never_panics(MeshFormat::Glb, random_buffers(10, b"glTF\x02\0\0\0"));
    never_panics(
        MeshFormat::Gltf,
        random_buffers(11, b"{\"asset\":{\"version\":\"2.0\"},"),
    );
}

#[test]
fn glb_truncated_and_mutated_never_panic() {
    let mut mesh = common::small_mesh_with_attributes();
    mesh.scale(0.001);
    let bytes = common::write_glb(&mesh, Mat4::IDENTITY);
    for cut in [0, 4, 11, 12, 19, 20, bytes.len() / 2, bytes.len() - 1] {
        assert!(
            load(&bytes[..cut], MeshFormat::Glb).is_err(),
            "cut at {cut}"
        );
    }
    never_panics(MeshFormat::Glb, truncations(bytes.clone()));
    never_panics(MeshFormat::Glb, mutations(bytes, 12));
}

#[test]
fn glb_header_with_tiny_declared_length_is_an_error() {
    // A declared length below the header size would underflow in naive readers.
    let mut bytes = b"glTF".to_vec();
    bytes.extend_from_slice(&2u32.to_le_bytes());
    bytes.extend_from_slice(&0u32.to_le_bytes());
    bytes.extend_from_slice(&[0u8; 40]);
    assert!(load(&bytes, MeshFormat::Glb).is_err());
}

#[test]
fn glb_accessor_out_of_bounds_is_an_error() {
    let mut mesh = mien_mesh::procedural::face_like(4);
    mesh.scale(0.001);
    let (json, bin) = common::gltf_parts(&mesh, Mat4::IDENTITY, None);
    // Claim more positions than the buffer view holds.
    let n = mesh.vertex_count();
    let bad = json.replacen(
        &format!("\"count\":{n},"),
        &format!("\"count\":{},", n * 1000),
        1,
    );
    assert_ne!(bad, json);
    let mut glb_json = bad.into_bytes();
    while glb_json.len() % 4 != 0 {
        glb_json.push(b' ');
    }
    let total = 12 + 8 + glb_json.len() + 8 + bin.len();
    let mut out = b"glTF".to_vec();
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(glb_json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&glb_json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    assert!(load(&out, MeshFormat::Glb).is_err());
}

#[test]
fn nan_coordinates_are_an_error_naming_the_vertex() {
    let err = load(b"v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", MeshFormat::Obj).unwrap_err();
    assert!(
        matches!(
            err,
            MeshError::NonFinite {
                what: "position",
                index: 2
            }
        ),
        "{err}"
    );
}

#[test]
fn infinite_coordinates_are_an_error_naming_the_vertex() {
    let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 inf 0\n0 1 0\n3 0 1 2\n";
    let err = load(text.as_bytes(), MeshFormat::Ply).unwrap_err();
    assert!(
        matches!(
            err,
            MeshError::NonFinite {
                what: "position",
                index: 1
            }
        ),
        "{err}"
    );
    // 1e39 overflows f32 to infinity.
    let err = load(b"v 0 0 0\nv 1e39 0 0\nv 0 1 0\nf 1 2 3\n", MeshFormat::Obj).unwrap_err();
    assert!(
        matches!(err, MeshError::NonFinite { index: 1, .. }),
        "{err}"
    );
}

#[test]
fn empty_meshes_are_an_error() {
    assert!(matches!(load(b"", MeshFormat::Obj), Err(MeshError::Empty)));
    assert!(matches!(
        load(b"# only a comment\nv 1 2 3\n", MeshFormat::Obj),
        Err(MeshError::Empty)
    ));
    let ply = "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n";
    assert!(matches!(
        load(ply.as_bytes(), MeshFormat::Ply),
        Err(MeshError::Empty)
    ));
    let json = r#"{"asset":{"version":"2.0"}}"#;
    assert!(matches!(
        load(json.as_bytes(), MeshFormat::Gltf),
        Err(MeshError::Empty)
    ));
}

#[test]
fn out_of_range_indices_are_an_error_naming_the_triangle() {
    let err = load(
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n",
        MeshFormat::Obj,
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            MeshError::IndexOutOfRange {
                triangle: 1,
                index: 3,
                vertex_count: 3
            }
        ),
        "{err}"
    );
    let ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 7\n";
    let err = load(ply.as_bytes(), MeshFormat::Ply).unwrap_err();
    assert!(
        matches!(
            err,
            MeshError::IndexOutOfRange {
                triangle: 1,
                index: 7,
                vertex_count: 3
            }
        ),
        "{err}"
    );
    let negative = ply.replace("3 0 1 7", "3 0 -1 2");
    assert!(load(negative.as_bytes(), MeshFormat::Ply).is_err());
}

#[test]
fn degenerate_triangles_are_kept_and_counted() {
    let loaded = load(
        b"v 0 0 0\nv 100 0 0\nv 0 100 0\nv 200 0 0\nf 1 2 3\nf 1 1 2\nf 1 2 4\n",
        MeshFormat::Obj,
    )
    .unwrap();
    assert_eq!(loaded.mesh.triangle_count(), 3);
    assert_eq!(loaded.degenerate_triangles, 2);
    assert!(loaded.warnings.iter().any(|w| w.contains("degenerate")));
}

#[test]
fn triangle_limit_is_enforced() {
    let bytes = ply_bytes(
        &mien_mesh::procedural::face_like(20),
        PlyEncoding::BinaryLittleEndian,
    );
    let options = LoadOptions {
        max_triangles: 100,
        ..Default::default()
    };
    let err = load_mesh_from_bytes(&bytes, MeshFormat::Ply, &options).unwrap_err();
    assert!(matches!(err, MeshError::TooLarge { .. }), "{err}");
    let obj = obj_bytes(&mien_mesh::procedural::face_like(20));
    assert!(matches!(
        load_mesh_from_bytes(&obj, MeshFormat::Obj, &options),
        Err(MeshError::TooLarge { .. })
    ));
}

#[test]
fn unknown_extension_and_missing_file_are_errors() {
    let dir = common::temp_dir("unknown_ext");
    std::fs::write(dir.join("mesh.stl"), b"solid x\nendsolid x\n").unwrap();
    assert!(matches!(
        load_mesh(dir.join("mesh.stl"), &LoadOptions::default()),
        Err(MeshError::UnsupportedFormat(_))
    ));
    assert!(matches!(
        load_mesh(dir.join("missing.obj"), &LoadOptions::default()),
        Err(MeshError::Io { .. })
    ));
    // Content wins over a wrong extension.
    std::fs::write(
        dir.join("really_ply.obj"),
        ply_bytes(&mien_mesh::procedural::face_like(4), PlyEncoding::Ascii),
    )
    .unwrap();
    let loaded = load_mesh(dir.join("really_ply.obj"), &LoadOptions::default()).unwrap();
    assert_eq!(loaded.format, MeshFormat::Ply);
    assert!(!loaded.warnings.is_empty());
    std::fs::remove_dir_all(dir).ok();
}

// ---------------------------------------------------------------- large files

#[test]
fn multi_million_triangle_binary_ply_loads() {
    let dir = common::temp_dir("large_ply");
    let path = dir.join("big.ply");
    let side = 1001u32; // 1 002 001 vertices, 2 000 000 triangles
    let mut mesh = TriangleMesh {
        positions: (0..side * side)
            .map(|i| Vec3::new((i % side) as f32 * 0.3, (i / side) as f32 * 0.3, 0.0))
            .collect(),
        ..TriangleMesh::default()
    };
    for j in 0..side - 1 {
        for i in 0..side - 1 {
            let a = j * side + i;
            mesh.triangles.push([a, a + 1, a + side + 1]);
            mesh.triangles.push([a, a + side + 1, a + side]);
        }
    }
    mien_mesh::save_ply(&path, &mesh, &PlyWriteOptions::default()).unwrap();
    drop(mesh);
    let size = std::fs::metadata(&path).unwrap().len();
    let start = Instant::now();
    let loaded = load_mesh(&path, &LoadOptions::default()).unwrap();
    println!(
        "loaded {} triangles ({size} bytes) in {:?} (debug build)",
        loaded.mesh.triangle_count(),
        start.elapsed()
    );
    assert_eq!(loaded.mesh.triangle_count(), 2_000_000);
    assert_eq!(loaded.mesh.vertex_count(), (side * side) as usize);
    let options = LoadOptions {
        max_triangles: 1_000_000,
        ..Default::default()
    };
    assert!(matches!(
        load_mesh(&path, &options),
        Err(MeshError::TooLarge { .. })
    ));
    std::fs::remove_dir_all(dir).ok();
}

// ---------------------------------------------------------------- real data (optional)

#[test]
fn ict_facekit_generic_neutral_mesh_is_detected_as_centimetres() {
    let Some(path) = common::shared_data("ict-facekit/generic_neutral_mesh.obj") else {
        println!("SKIPPED: shared/data/ict-facekit/generic_neutral_mesh.obj is not present");
        return;
    };
    let loaded = load_mesh(&path, &LoadOptions::default()).unwrap();
    println!(
        "ICT: {} file vertices, {} vertices after seam splitting, {} triangles, raw diagonal {} ({}), warnings {:?}",
        loaded.source_vertex_count,
        loaded.mesh.vertex_count(),
        loaded.mesh.triangle_count(),
        loaded.raw_diagonal,
        loaded.detected_units,
        loaded.warnings
    );
    assert_eq!(loaded.detected_units, LengthUnit::Centimetre);
    assert_eq!(loaded.source_units, LengthUnit::Centimetre);
    assert_eq!(loaded.source_vertex_count, 26719);
    assert!(loaded.mesh.vertex_count() >= 26719);
    assert_eq!(loaded.mesh.triangle_count(), 548 + 2 * 25836);
    assert!(loaded.mesh.uvs.is_some());
    assert!(
        loaded.source_vertex[..26719]
            .iter()
            .enumerate()
            .all(|(i, &s)| s as usize == i)
    );
    let diag_mm = loaded.mesh.bounds().unwrap().diagonal();
    assert!((150.0..700.0).contains(&diag_mm), "{diag_mm} mm");
}
