//! Cross-crate: a shipped bundle (mien-model) baked into a rig (mien-rig), written as GLB
//! (mien-gltf) and OBJ (mien-mesh's writer), read back by `mien_mesh::load_mesh`, and
//! rendered headless (mien-render).
//!
//! What only the whole chain shows: the loader reads the exporter's file in the same
//! vertex order, units (glTF metres → mm) and UV convention (glTF top-left → OBJ
//! bottom-left) as the baked face, and the face loaded from the file renders like the
//! face that was baked.
//!
//! Bundles: every folder under `assets/models/` (none: the tests skip with a note).
//! GPU: the render test needs an adapter (Mesa lavapipe is enough); without one it fails
//! unless `MIEN_SKIP_GPU_TESTS=1`, like mien-render's own tests.

use std::path::Path;

use glam::Vec3;
use image::RgbaImage;
use mien_mesh::{LengthUnit, LoadedMesh, MeshFormat, TriangleMesh, UnitSource};
use mien_model::{Bundle, RandomOptions};
use mien_render::{
    GpuContext, MeshSlot, OrbitCamera, RenderTarget, Renderer, RendererOptions, SceneStyle,
    read_target_to_image,
};
use mien_rig::{
    BakeOptions, BakedRig, RigGlbOptions, RigObjOptions, bake_rig, write_rig_glb, write_rig_obj,
};

/// The rig of a random face (seed 5) of the bundle, emotion presets only.
fn bake(dir: &Path) -> (Bundle, BakedRig) {
    let mut bundle = Bundle::open(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let codes = bundle.code_space().random(&RandomOptions {
        seed: 5,
        ..Default::default()
    });
    let options = BakeOptions {
        groups: vec!["emotion".into()],
        ..Default::default()
    };
    let rig = bake_rig(&mut bundle, &codes, &options).unwrap();
    (bundle, rig)
}

fn max_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x - *y).length())
        .fold(0.0, f32::max)
}

fn load(path: &Path) -> LoadedMesh {
    mien_mesh::load_mesh(path, &Default::default())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The loaded file is the baked face: same vertices in the same order (within the
/// rounding of the file's unit), same triangles, UVs and normals.
fn assert_same_face(id: &str, what: &str, loaded: &TriangleMesh, baked: &TriangleMesh) {
    assert_eq!(loaded.vertex_count(), baked.vertex_count(), "{id} {what}");
    assert_eq!(loaded.triangles, baked.triangles, "{id} {what}: triangles");
    let err = max_distance(&loaded.positions, &baked.positions);
    assert!(err < 1e-3, "{id} {what}: positions off by {err} mm");
    let (Some(lu), Some(bu)) = (&loaded.uvs, &baked.uvs) else {
        panic!("{id} {what}: UVs lost");
    };
    let uv_err = lu
        .iter()
        .zip(bu)
        .map(|(a, b)| (*a - *b).abs().max_element())
        .fold(0.0, f32::max);
    assert!(uv_err < 1e-6, "{id} {what}: UVs off by {uv_err}");
    let (Some(ln), Some(bn)) = (&loaded.normals, &baked.normals) else {
        panic!("{id} {what}: normals lost");
    };
    let n_err = max_distance(ln, bn);
    assert!(n_err < 1e-5, "{id} {what}: normals off by {n_err}");
}

#[test]
fn a_baked_rig_reads_back_from_glb_and_obj_as_the_baked_face() {
    for dir in mien_tests::bundles() {
        let (bundle, rig) = bake(&dir);
        let id = bundle.manifest().id.clone();
        let scratch = mien_tests::scratch!("bake-load");

        let glb = scratch.join(format!("{id}.glb"));
        write_rig_glb(&rig, &glb, &RigGlbOptions::default()).unwrap();
        let loaded = load(&glb);
        assert_eq!(loaded.format, MeshFormat::Glb, "{id}");
        assert_eq!(loaded.source_units, LengthUnit::Metre, "{id}");
        assert_eq!(loaded.unit_source, UnitSource::FormatSpecification, "{id}");
        assert_eq!(loaded.source_vertex_count, bundle.vertex_count(), "{id}");
        assert!(loaded.warnings.is_empty(), "{id}: {:?}", loaded.warnings);
        assert_same_face(&id, "GLB", &loaded.mesh, &rig.base);

        let obj = scratch.join(format!("{id}.obj"));
        let written = write_rig_obj(&rig, &obj, &RigObjOptions::default()).unwrap();
        assert_eq!(written, vec![obj.clone()], "{id}: base only by default");
        let loaded = load(&obj);
        assert_eq!(loaded.format, MeshFormat::Obj, "{id}");
        // OBJ has no seams here (one UV and normal per vertex): no vertex is added.
        assert_eq!(loaded.source_vertex_count, bundle.vertex_count(), "{id}");
        assert_same_face(&id, "OBJ", &loaded.mesh, &rig.base);
    }
}

/// The shared headless GPU, or `None` when there is none and `MIEN_SKIP_GPU_TESTS=1`.
fn gpu() -> Option<GpuContext> {
    match GpuContext::new_headless() {
        Ok(c) => Some(c),
        Err(e) if std::env::var("MIEN_SKIP_GPU_TESTS").as_deref() == Ok("1") => {
            eprintln!("skipping GPU test (MIEN_SKIP_GPU_TESTS=1): {e}");
            None
        }
        Err(e) => panic!(
            "no GPU adapter: {e}\nInstall Mesa lavapipe (apt-get install mesa-vulkan-drivers) \
             or set MIEN_SKIP_GPU_TESTS=1 to skip the GPU tests."
        ),
    }
}

fn render(ctx: &GpuContext, mesh: &TriangleMesh, camera: &OrbitCamera) -> RgbaImage {
    let options = RendererOptions::default();
    let mut renderer = Renderer::new(&ctx.device, &options).expect("renderer");
    renderer
        .set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(mesh))
        .expect("upload");
    let target = RenderTarget::new(&ctx.device, 192, 192, &options);
    renderer
        .try_render(
            &ctx.device,
            &ctx.queue,
            &target,
            camera,
            &SceneStyle::default(),
        )
        .expect("render");
    read_target_to_image(&ctx.device, &ctx.queue, &target).expect("readback")
}

#[test]
fn the_face_loaded_from_the_glb_renders_like_the_baked_face() {
    let Some(dir) = mien_tests::bundles().into_iter().next() else {
        return;
    };
    let Some(ctx) = gpu() else {
        return;
    };
    let (bundle, rig) = bake(&dir);
    let id = bundle.manifest().id.clone();
    let glb = mien_tests::scratch!("bake-render").join(format!("{id}.glb"));
    write_rig_glb(&rig, &glb, &RigGlbOptions::default()).unwrap();
    let loaded = load(&glb);

    let mut camera = OrbitCamera::default();
    camera.frame(&rig.base.bounds().expect("bounds"));
    let baked = render(&ctx, &rig.base, &camera);
    let from_file = render(&ctx, &loaded.mesh, &camera);

    // The face is in the picture: the centre pixel and a good part of the frame differ
    // from the background (the corner pixel).
    let bg = baked.get_pixel(0, 0).0;
    let covered = |img: &RgbaImage| {
        img.pixels()
            .filter(|p| p.0.iter().zip(bg).take(3).any(|(a, b)| a.abs_diff(b) > 2))
            .count() as f64
            / f64::from(img.width() * img.height())
    };
    let c = covered(&baked);
    assert!(
        (0.15..0.95).contains(&c),
        "{id}: the face covers {c:.3} of the frame"
    );
    assert_ne!(baked.get_pixel(96, 96).0, bg, "{id}: nothing at the centre");

    // And the file's face looks the same (positions within 1e-3 mm: at most a few
    // pixels may round differently).
    let differing = baked
        .pixels()
        .zip(from_file.pixels())
        .filter(|(a, b)| a.0.iter().zip(b.0).any(|(x, y)| x.abs_diff(y) > 8))
        .count();
    assert!(
        differing <= 20,
        "{id}: {differing} pixels differ between the baked face and the face read back"
    );
}
