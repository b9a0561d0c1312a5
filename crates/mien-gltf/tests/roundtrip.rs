//! Round trips through the `gltf` crate's importer (which also runs gltf-json's
//! validation): units, indices, UV flip, normals, tangents, morph targets and their
//! names, material, normal texture, animation, GLB layout.

mod common;

use glam::{Vec2, Vec3};
use gltf::mesh::util::ReadIndices;
use mien_gltf::{GltfExport, GltfOptions, MorphStorage, export_glb, write_glb};

fn import(
    glb: &[u8],
) -> (
    gltf::Document,
    Vec<gltf::buffer::Data>,
    Vec<gltf::image::Data>,
) {
    gltf::import_slice(glb).expect("the gltf crate imports the export")
}

fn positions_mm(prim: &gltf::Primitive<'_>, buffers: &[gltf::buffer::Data]) -> Vec<Vec3> {
    let reader = prim.reader(|b| Some(&buffers[b.index()]));
    reader
        .read_positions()
        .expect("POSITION")
        .map(|p| Vec3::from(p) * 1000.0)
        .collect()
}

fn assert_close(a: &[Vec3], b: &[Vec3], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (*x - *y).abs().max_element() <= tol,
            "{what} {i}: {x} vs {y}"
        );
    }
}

#[test]
fn positions_come_back_in_metres_indices_and_flipped_uvs() {
    let mesh = common::face_with_tangents(9);
    let glb = export_glb(&GltfExport::new("face", &mesh), &GltfOptions::default()).unwrap();
    let (doc, buffers, _) = import(&glb);
    assert_eq!(doc.meshes().len(), 1);
    let gmesh = doc.meshes().next().unwrap();
    assert_eq!(gmesh.name(), Some("face"));
    let prim = gmesh.primitives().next().unwrap();
    assert_eq!(prim.mode(), gltf::mesh::Mode::Triangles);

    assert_close(
        &positions_mm(&prim, &buffers),
        &mesh.positions,
        1e-4,
        "position",
    );

    let reader = prim.reader(|b| Some(&buffers[b.index()]));
    let indices = reader.read_indices().expect("indices");
    assert!(
        matches!(indices, ReadIndices::U16(_)),
        "a small mesh uses u16 indices"
    );
    let indices: Vec<u32> = indices.into_u32().collect();
    let expected: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
    assert_eq!(indices, expected);

    let uvs: Vec<Vec2> = reader
        .read_tex_coords(0)
        .expect("TEXCOORD_0")
        .into_f32()
        .map(Vec2::from)
        .collect();
    for (got, want) in uvs.iter().zip(mesh.uvs.as_ref().unwrap()) {
        assert!(
            (got.x - want.x).abs() < 1e-6 && (got.y - (1.0 - want.y)).abs() < 1e-6,
            "{got} vs flipped {want}"
        );
    }

    let normals: Vec<Vec3> = reader
        .read_normals()
        .expect("NORMAL")
        .map(Vec3::from)
        .collect();
    assert_eq!(normals.len(), mesh.positions.len());
    assert!(normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-5));
    // The cap bulges towards +z: its centre normal points out of the face.
    assert!(normals[4 * 9 + 4].z > 0.99);

    let tangents: Vec<[f32; 4]> = reader.read_tangents().expect("TANGENT").collect();
    assert_eq!(tangents.len(), mesh.positions.len());
    assert!(tangents.iter().all(|t| t[3] == 1.0));

    let acc = prim.get(&gltf::Semantic::Positions).unwrap();
    let (min, max) = match (acc.min(), acc.max()) {
        (Some(a), Some(b)) => (a, b),
        _ => panic!("POSITION min/max missing"),
    };
    let b = mesh.bounds().unwrap();
    for k in 0..3 {
        assert!((min[k].as_f64().unwrap() * 1000.0 - b.min[k] as f64).abs() < 1e-4);
        assert!((max[k].as_f64().unwrap() * 1000.0 - b.max[k] as f64).abs() < 1e-4);
    }
    assert!(
        gmesh.weights().is_none() && gmesh.extras().is_none(),
        "no targets, no weights or names"
    );
}

fn target_names(mesh: &gltf::Mesh<'_>) -> Vec<String> {
    let extras = mesh.extras().as_ref().expect("mesh.extras");
    let value: serde_json::Value = serde_json::from_str(extras.get()).unwrap();
    value["targetNames"]
        .as_array()
        .expect("targetNames")
        .iter()
        .map(|v| v.as_str().unwrap().to_owned())
        .collect()
}

fn check_morphs(storage: MorphStorage) {
    let mesh = common::face(17);
    let mut export = GltfExport::new("face", &mesh);
    export.morph_targets = common::local_targets(&mesh, 5, 40.0);
    export
        .morph_targets
        .extend(common::global_targets(&mesh, 1));
    let options = GltfOptions {
        morph_storage: storage,
        ..Default::default()
    };
    let glb = export_glb(&export, &options).unwrap();
    let (doc, buffers, _) = import(&glb);
    let gmesh = doc.meshes().next().unwrap();
    let names = target_names(&gmesh);
    let want: Vec<String> = export
        .morph_targets
        .iter()
        .map(|t| t.name.clone())
        .collect();
    assert_eq!(names, want);
    assert_eq!(gmesh.weights(), Some(&[0.0; 6][..]));

    let prim = gmesh.primitives().next().unwrap();
    assert_eq!(prim.morph_targets().len(), 6);
    let base = positions_mm(&prim, &buffers);
    let reader = prim.reader(|b| Some(&buffers[b.index()]));
    for ((pos, nrm, tan), target) in reader.read_morph_targets().zip(&export.morph_targets) {
        let deltas: Vec<Vec3> = pos.expect("POSITION deltas").map(Vec3::from).collect();
        let morphed: Vec<Vec3> = base
            .iter()
            .zip(&deltas)
            .map(|(b, d)| *b + *d * 1000.0)
            .collect();
        assert_close(
            &morphed,
            &target.positions,
            1e-4,
            &format!("target {}", target.name),
        );
        assert_eq!(nrm.expect("NORMAL deltas").count(), mesh.positions.len());
        assert!(tan.is_none());
    }
    for (t, morph) in prim.morph_targets().enumerate() {
        for acc in [morph.positions().unwrap(), morph.normals().unwrap()] {
            let sparse = acc.sparse().is_some();
            match storage {
                MorphStorage::Dense => assert!(!sparse),
                MorphStorage::Sparse => assert!(sparse),
                MorphStorage::Auto => {}
            }
            assert!(
                acc.min().is_some() && acc.max().is_some(),
                "target {t}: delta min/max"
            );
        }
        if storage == MorphStorage::Auto {
            // Local bumps are sparse, the global target is dense.
            assert_eq!(
                morph.positions().unwrap().sparse().is_some(),
                t < 5,
                "target {t}"
            );
        }
    }
}

#[test]
fn morph_targets_dense() {
    check_morphs(MorphStorage::Dense);
}

#[test]
fn morph_targets_sparse() {
    check_morphs(MorphStorage::Sparse);
}

#[test]
fn morph_targets_auto() {
    check_morphs(MorphStorage::Auto);
}

#[test]
fn unmoved_target_is_a_valid_one_entry_sparse_accessor() {
    let mesh = common::face(5);
    let mut export = GltfExport::new("face", &mesh);
    export.morph_targets.push(mien_gltf::MorphTarget {
        name: "same".into(),
        positions: mesh.positions.clone(),
    });
    let glb = export_glb(&export, &GltfOptions::default()).unwrap();
    let (doc, buffers, _) = import(&glb);
    let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
    let reader = prim.reader(|b| Some(&buffers[b.index()]));
    let (pos, _, _) = reader.read_morph_targets().next().unwrap();
    assert!(pos.unwrap().all(|d| d == [0.0; 3]));
}

#[test]
fn large_meshes_use_u32_indices() {
    let mesh = common::face(257); // 66049 vertices
    let glb = export_glb(&GltfExport::new("face", &mesh), &GltfOptions::default()).unwrap();
    let (doc, buffers, _) = import(&glb);
    let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
    let reader = prim.reader(|b| Some(&buffers[b.index()]));
    let indices = reader.read_indices().unwrap();
    assert!(matches!(indices, ReadIndices::U32(_)));
    let expected: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
    assert_eq!(indices.into_u32().collect::<Vec<_>>(), expected);
}

#[test]
fn material_normal_texture_and_animation() {
    let mesh = common::face_with_tangents(9);
    let mut export = GltfExport::new("face", &mesh);
    export.morph_targets = common::local_targets(&mesh, 3, 50.0);
    export.normal_map = Some(common::normal_map_png());
    export.base_color = [0.9, 0.7, 0.6, 1.0];
    export.animation = Some(common::animation(3));
    let glb = export_glb(&export, &GltfOptions::default()).unwrap();
    let (doc, buffers, images) = import(&glb);

    let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
    let mat = prim.material();
    assert_eq!(mat.name(), Some("face_skin"));
    let pbr = mat.pbr_metallic_roughness();
    assert_eq!(pbr.metallic_factor(), 0.0);
    assert!((pbr.roughness_factor() - 0.6).abs() < 1e-6);
    assert_eq!(pbr.base_color_factor(), [0.9, 0.7, 0.6, 1.0]);
    let normal = mat.normal_texture().expect("normalTexture");
    assert_eq!(normal.tex_coord(), 0);
    let image = normal.texture().source();
    assert!(matches!(
        image.source(),
        gltf::image::Source::View {
            mime_type: "image/png",
            ..
        }
    ));
    assert_eq!(
        (images[image.index()].width, images[image.index()].height),
        (64, 64)
    );
    assert!(normal.texture().sampler().index().is_some());

    let anim = doc.animations().next().expect("animation");
    assert_eq!(anim.name(), Some("demo"));
    let channel = anim.channels().next().unwrap();
    assert_eq!(
        channel.target().property(),
        gltf::animation::Property::MorphTargetWeights
    );
    assert_eq!(channel.target().node().index(), 0);
    assert_eq!(
        channel.sampler().interpolation(),
        gltf::animation::Interpolation::Linear
    );
    let reader = channel.reader(|b| Some(&buffers[b.index()]));
    let times: Vec<f32> = reader.read_inputs().unwrap().collect();
    assert_eq!(times, vec![0.0, 0.5, 1.0]);
    let weights: Vec<f32> = match reader.read_outputs().unwrap() {
        gltf::animation::util::ReadOutputs::MorphTargetWeights(w) => w.into_f32().collect(),
        _ => panic!("weights output expected"),
    };
    let want: Vec<f32> = export
        .animation
        .as_ref()
        .unwrap()
        .weights
        .iter()
        .flatten()
        .copied()
        .collect();
    assert_eq!(weights, want);
}

#[test]
fn glb_layout_is_aligned_and_padded() {
    let mesh = common::face(7); // 49 vertices: odd u16 index count, odd sparse counts
    let mut export = GltfExport::new("face", &mesh);
    export.morph_targets = common::local_targets(&mesh, 3, 25.0);
    export.normal_map = Some(common::normal_map_png());
    let glb = export_glb(&export, &GltfOptions::default()).unwrap();
    let u32_at =
        |at: usize| u32::from_le_bytes([glb[at], glb[at + 1], glb[at + 2], glb[at + 3]]) as usize;
    assert_eq!(&glb[..4], b"glTF");
    assert_eq!(u32_at(4), 2);
    assert_eq!(u32_at(8), glb.len());
    let json_len = u32_at(12);
    assert_eq!(&glb[16..20], b"JSON");
    assert_eq!(json_len % 4, 0);
    let json = &glb[20..20 + json_len];
    let text = std::str::from_utf8(json).unwrap();
    assert!(text.trim_end().ends_with('}'));
    assert!(
        json[text.trim_end().len()..].iter().all(|&b| b == b' '),
        "JSON padded with spaces"
    );
    let bin_at = 20 + json_len;
    let bin_len = u32_at(bin_at);
    assert_eq!(&glb[bin_at + 4..bin_at + 8], b"BIN\0");
    assert_eq!(bin_len % 4, 0);
    assert_eq!(bin_at + 8 + bin_len, glb.len());

    let root: serde_json::Value = serde_json::from_str(text).unwrap();
    assert_eq!(
        root["buffers"][0]["byteLength"].as_u64().unwrap() as usize,
        bin_len
    );
    for view in root["bufferViews"].as_array().unwrap() {
        assert_eq!(
            view["byteOffset"].as_u64().unwrap_or(0) % 4,
            0,
            "view {view}"
        );
        let end = view["byteOffset"].as_u64().unwrap_or(0) + view["byteLength"].as_u64().unwrap();
        assert!(end as usize <= bin_len);
    }
    assert_eq!(root["asset"]["version"], "2.0");
}

#[test]
fn write_glb_writes_the_file_and_a_refused_export_leaves_it_alone() {
    let dir = mien_tests::scratch!("write");
    let path = dir.join("face.glb");
    let mesh = common::face(5);
    write_glb(
        &path,
        &GltfExport::new("face", &mesh),
        &GltfOptions::default(),
    )
    .unwrap();
    let first = std::fs::read(&path).unwrap();
    assert_eq!(&first[..4], b"glTF");

    let mut bad = mesh.clone();
    bad.positions[3].x = f32::NAN;
    assert!(
        write_glb(
            &path,
            &GltfExport::new("face", &bad),
            &GltfOptions::default()
        )
        .is_err()
    );
    assert_eq!(
        std::fs::read(&path).unwrap(),
        first,
        "the previous file is untouched"
    );
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        1,
        "no temporary file left"
    );
}

#[test]
fn normal_mapped_mesh_without_tangents_gets_mikktspace_tangents() {
    let mesh = common::face(9);
    assert!(mesh.tangents.is_none());
    let mut export = GltfExport::new("face", &mesh);
    let plain = export_glb(&export, &GltfOptions::default()).unwrap();
    let (doc, _, _) = import(&plain);
    let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
    assert!(
        prim.get(&gltf::Semantic::Tangents).is_none(),
        "no normal map, no tangents"
    );

    export.normal_map = Some(common::normal_map_png());
    let glb = export_glb(&export, &GltfOptions::default()).unwrap();
    let (doc, buffers, _) = import(&glb);
    let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
    let reader = prim.reader(|b| Some(&buffers[b.index()]));
    let normals: Vec<Vec3> = reader.read_normals().unwrap().map(Vec3::from).collect();
    let tangents: Vec<[f32; 4]> = reader.read_tangents().expect("computed TANGENT").collect();
    for (t, n) in tangents.iter().zip(&normals) {
        let xyz = Vec3::new(t[0], t[1], t[2]);
        assert!((xyz.length() - 1.0).abs() < 1e-4 && xyz.dot(*n).abs() < 1e-3 && t[3].abs() == 1.0);
        // u runs along +x on the grid: the tangent follows it; v runs along +y (OBJ
        // convention) with a front-facing normal, so the frame is right-handed (w = +1).
        assert!(xyz.x > 0.5, "tangent {t:?}");
        assert_eq!(t[3], 1.0);
    }

    let off = GltfOptions {
        compute_tangents: false,
        ..Default::default()
    };
    let (doc, _, _) = import(&export_glb(&export, &off).unwrap());
    let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
    assert!(prim.get(&gltf::Semantic::Tangents).is_none());
}
