//! Behaviour of the public API on the headless GPU: errors, the slider fast path,
//! formats and sample counts, clearing slots, buffer reuse.
//! `MIEN_SKIP_GPU_TESTS=1` skips these where there is no Vulkan adapter.

mod common;

use common::*;
use mien_mesh::TriangleMesh;
use mien_render::{
    MeshSlot, RenderError, RenderTarget, Renderer, RendererOptions, ScalarRange, SceneStyle,
};

fn setup(ctx: &mien_render::GpuContext, mesh: &TriangleMesh) -> Renderer {
    let mut r = Renderer::new(&ctx.device, &RendererOptions::default()).expect("renderer");
    r.set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(mesh))
        .expect("mesh");
    r
}

#[test]
fn update_positions_checks_counts_and_moves_the_mesh() {
    let Some(ctx) = gpu() else { return };
    let mesh = uv_sphere(60.0, 32, 16);
    let mut r = setup(ctx, &mesh);
    let cam = camera_for(&uv_sphere(80.0, 8, 4), 0.0);
    let opts = RendererOptions::default();
    let style = SceneStyle::default();
    let before = render_image(ctx, &mut r, &opts, &cam, &style);

    let err = r.update_positions(&ctx.queue, MeshSlot::Overlay, &mesh.positions, &[]);
    assert!(
        matches!(err, Err(RenderError::EmptySlot(MeshSlot::Overlay))),
        "{err:?}"
    );
    let err = r.update_positions(&ctx.queue, MeshSlot::Primary, &mesh.positions[1..], &[]);
    assert!(
        matches!(
            err,
            Err(RenderError::VertexCountMismatch {
                what: "positions",
                ..
            })
        ),
        "{err:?}"
    );
    let normals = mesh.normals.clone().expect("normals");
    let err = r.update_positions(
        &ctx.queue,
        MeshSlot::Primary,
        &mesh.positions,
        &normals[2..],
    );
    assert!(
        matches!(
            err,
            Err(RenderError::VertexCountMismatch {
                what: "normals",
                ..
            })
        ),
        "{err:?}"
    );

    // Move the sphere 30 mm to the right, recomputing normals on the CPU.
    let moved: Vec<_> = mesh
        .positions
        .iter()
        .map(|p| *p + glam::Vec3::new(30.0, 0.0, 0.0))
        .collect();
    r.update_positions(&ctx.queue, MeshSlot::Primary, &moved, &[])
        .expect("update");
    let after = render_image(ctx, &mut r, &opts, &cam, &style);
    let bg = background_bytes(&style);
    let centroid_x = |img: &image::RgbaImage| {
        let (mut sx, mut n) = (0.0, 0.0);
        for (x, _, p) in img.enumerate_pixels() {
            if covered(p, bg) {
                sx += x as f64;
                n += 1.0;
            }
        }
        sx / n
    };
    assert!(centroid_x(&after) > centroid_x(&before) + 10.0);

    // Moving back with the original normals reproduces the first image.
    r.update_positions(&ctx.queue, MeshSlot::Primary, &mesh.positions, &normals)
        .expect("update");
    let back = render_image(ctx, &mut r, &opts, &cam, &style);
    assert_eq!(back, before);
}

#[test]
fn scalar_errors() {
    let Some(ctx) = gpu() else { return };
    let mesh = uv_sphere(60.0, 16, 8);
    let mut r = setup(ctx, &mesh);
    let range = ScalarRange {
        min: 0.0,
        max: 1.0,
        label: "error (mm)".into(),
    };
    let err = r.set_scalars(
        &ctx.queue,
        MeshSlot::Primary,
        Some((&[0.0; 3], range.clone())),
    );
    assert!(
        matches!(
            err,
            Err(RenderError::VertexCountMismatch {
                what: "scalars",
                ..
            })
        ),
        "{err:?}"
    );
    let err = r.set_scalars(&ctx.queue, MeshSlot::Overlay, None);
    assert!(matches!(err, Err(RenderError::EmptySlot(_))), "{err:?}");
    let values = vec![0.5; mesh.vertex_count()];
    r.set_scalars(&ctx.queue, MeshSlot::Primary, Some((&values, range)))
        .expect("scalars");
    r.set_scalars(&ctx.queue, MeshSlot::Primary, None)
        .expect("clear");
}

#[test]
fn invalid_mesh_is_rejected() {
    let Some(ctx) = gpu() else { return };
    let mut r = Renderer::new(&ctx.device, &RendererOptions::default()).expect("renderer");
    let bad = TriangleMesh {
        positions: vec![glam::Vec3::ZERO; 3],
        triangles: vec![[0, 1, 7]],
        ..Default::default()
    };
    let err = r.set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(&bad));
    assert!(matches!(err, Err(RenderError::InvalidMesh(_))), "{err:?}");
    let empty = TriangleMesh::default();
    assert!(
        r.set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(&empty))
            .is_err()
    );
}

#[test]
fn mismatched_target_is_an_error() {
    let Some(ctx) = gpu() else { return };
    let mesh = uv_sphere(60.0, 16, 8);
    let cam = camera_for(&mesh, 0.0);
    // Another colour format.
    let mut r = setup(ctx, &mesh);
    let other_format = RendererOptions {
        color_format: wgpu::TextureFormat::Bgra8Unorm,
        ..RendererOptions::default()
    };
    let target = RenderTarget::new(&ctx.device, 32, 32, &other_format);
    let err = r.try_render(
        &ctx.device,
        &ctx.queue,
        &target,
        &cam,
        &SceneStyle::default(),
    );
    assert!(
        matches!(err, Err(RenderError::TargetMismatch { .. })),
        "{err:?}"
    );
    // A 1× renderer has no 4× pipelines.
    let single = RendererOptions {
        sample_count: 1,
        ..RendererOptions::default()
    };
    let mut r1 = Renderer::new(&ctx.device, &single).expect("renderer");
    r1.set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(&mesh))
        .expect("mesh");
    let msaa_target = RenderTarget::new(&ctx.device, 32, 32, &RendererOptions::default());
    let err = r1.try_render(
        &ctx.device,
        &ctx.queue,
        &msaa_target,
        &cam,
        &SceneStyle::default(),
    );
    match err {
        Err(RenderError::TargetMismatch {
            target_samples: 4,
            renderer_samples,
            ..
        }) => assert_eq!(renderer_samples, vec![1]),
        other => panic!("expected a sample-count mismatch, got {other:?}"),
    }
}

#[test]
fn msaa_renderer_draws_single_sample_previews() {
    // The app's interactive preview: a 4× renderer drawing into a 1× target gives the
    // same picture as a 1× renderer (same shader, same rasterisation), byte for byte.
    let Some(ctx) = gpu() else { return };
    let mesh = face_cap(64);
    let cam = camera_for(&mesh, 25.0);
    let style = SceneStyle::default();
    let single = RendererOptions {
        sample_count: 1,
        ..RendererOptions::default()
    };
    let mut r4 = Renderer::new(&ctx.device, &RendererOptions::default()).expect("renderer");
    r4.set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(&mesh))
        .expect("mesh");
    let mut r1 = Renderer::new(&ctx.device, &single).expect("renderer");
    r1.set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(&mesh))
        .expect("mesh");
    let preview = render_image(ctx, &mut r4, &single, &cam, &style);
    let reference = render_image(ctx, &mut r1, &single, &cam, &style);
    assert_eq!(preview.dimensions(), reference.dimensions());
    let (mean, frac) = diff_stats(&reference, &preview);
    assert!(
        mean == 0.0 && frac == 0.0,
        "preview differs from a 1× renderer: mean {} /255, {} % off",
        mean * 255.0,
        frac * 100.0
    );
    // And the 4× target of the same renderer still works after the 1× frame.
    let full = render_image(ctx, &mut r4, &RendererOptions::default(), &cam, &style);
    assert_eq!(full.dimensions(), reference.dimensions());
}

#[test]
fn formats_and_sample_counts_agree() {
    let Some(ctx) = gpu() else { return };
    let mesh = face_cap(64);
    let cam = camera_for(&mesh, 25.0);
    let style = SceneStyle {
        wireframe: true,
        ..SceneStyle::default()
    };
    let render_with = |opts: RendererOptions| {
        let mut r = Renderer::new(&ctx.device, &opts).expect("renderer");
        r.set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(&mesh))
            .expect("mesh");
        render_image(ctx, &mut r, &opts, &cam, &style)
    };
    let reference = render_with(RendererOptions::default());
    for opts in [
        RendererOptions {
            color_format: wgpu::TextureFormat::Bgra8Unorm,
            sample_count: 4,
        },
        RendererOptions {
            color_format: wgpu::TextureFormat::Rgba8Unorm,
            sample_count: 4,
        },
        RendererOptions {
            color_format: wgpu::TextureFormat::Bgra8UnormSrgb,
            sample_count: 4,
        },
    ] {
        let img = render_with(opts);
        let (mean, frac) = diff_stats(&reference, &img);
        assert!(
            mean < 2.0 / 255.0 && frac < 0.01,
            "{opts:?}: mean {} /255, {} % off",
            mean * 255.0,
            frac * 100.0
        );
    }
    // Without MSAA the interior matches; only edges differ.
    let single = render_with(RendererOptions {
        sample_count: 1,
        ..RendererOptions::default()
    });
    let (mean, _) = diff_stats(&reference, &single);
    assert!(mean < 4.0 / 255.0, "1× vs 4×: mean {} /255", mean * 255.0);
}

#[test]
fn clearing_and_regrowing_slots() {
    let Some(ctx) = gpu() else { return };
    let small = uv_sphere(60.0, 8, 4);
    let big = uv_sphere(60.0, 64, 32);
    let mut r = setup(ctx, &small);
    let opts = RendererOptions::default();
    let cam = camera_for(&big, 0.0);
    let style = SceneStyle::default();
    // Reusing the slot for a larger mesh grows its buffers; the result equals a fresh upload.
    r.set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(&big))
        .expect("big");
    assert_eq!(r.vertex_count(MeshSlot::Primary), big.vertex_count());
    let regrown = render_image(ctx, &mut r, &opts, &cam, &style);
    let mut fresh = setup(ctx, &big);
    assert_eq!(regrown, render_image(ctx, &mut fresh, &opts, &cam, &style));
    // And a smaller mesh into the big buffers.
    r.set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(&small))
        .expect("small");
    let mut fresh_small = setup(ctx, &small);
    assert_eq!(
        render_image(ctx, &mut r, &opts, &cam, &style),
        render_image(ctx, &mut fresh_small, &opts, &cam, &style)
    );
    // Clearing leaves only the background.
    r.set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, None)
        .expect("clear");
    assert_eq!(r.vertex_count(MeshSlot::Primary), 0);
    let empty = render_image(ctx, &mut r, &opts, &cam, &style);
    let bg = background_bytes(&style);
    assert!(empty.pixels().all(|p| !covered(p, bg)));
}

#[test]
fn mesh_without_uvs_skips_the_normal_map() {
    let Some(ctx) = gpu() else { return };
    let mut mesh = uv_sphere(60.0, 16, 8);
    mesh.uvs = None;
    let mut r = setup(ctx, &mesh);
    r.set_normal_map(&ctx.device, &ctx.queue, Some(&bump_normal_map(64, 4)))
        .expect("map");
    assert_eq!(
        r.normal_map_status(),
        mien_render::NormalMapStatus::MissingUvs
    );
    let empty = image::RgbaImage::new(0, 0);
    assert!(matches!(
        r.set_normal_map(&ctx.device, &ctx.queue, Some(&empty)),
        Err(RenderError::InvalidNormalMap(_))
    ));
    r.set_normal_map(&ctx.device, &ctx.queue, None)
        .expect("clear");
    assert_eq!(r.normal_map_status(), mien_render::NormalMapStatus::NoMap);
}

#[test]
fn background_gradient_runs_from_top_to_bottom_colour() {
    // No mesh: the frame is the gradient alone, for 4× and 1× targets.
    let Some(ctx) = gpu() else { return };
    let top = [0.6, 0.1, 0.05, 1.0];
    let bottom = [0.02, 0.05, 0.4, 1.0];
    let style = SceneStyle {
        background: top,
        background_bottom: Some(bottom),
        ..SceneStyle::default()
    };
    let mut r = Renderer::new(&ctx.device, &RendererOptions::default()).expect("renderer");
    let cam = camera_for(&uv_sphere(60.0, 8, 4), 0.0);
    for samples in [4, 1] {
        let opts = RendererOptions {
            sample_count: samples,
            ..RendererOptions::default()
        };
        let img = render_image(ctx, &mut r, &opts, &cam, &style);
        let enc = |c: f32| (mien_render::linear_to_srgb(c) * 255.0).round() as i32;
        let row = |y: u32| img.get_pixel(SIZE / 2, y).0;
        let (first, last) = (row(0), row(SIZE - 1));
        for c in 0..3 {
            assert!(
                (first[c] as i32 - enc(top[c])).abs() <= 3,
                "{samples}×: top {first:?}"
            );
            assert!(
                (last[c] as i32 - enc(bottom[c])).abs() <= 3,
                "{samples}×: bottom {last:?}"
            );
        }
        // Monotone in between (red falls, blue rises), constant along a row.
        let reds: Vec<u8> = (0..SIZE).step_by(16).map(|y| row(y)[0]).collect();
        assert!(
            reds.windows(2).all(|w| w[0] >= w[1]),
            "{samples}×: red not falling {reds:?}"
        );
        let mid = SIZE / 2;
        assert_eq!(img.get_pixel(0, mid).0, img.get_pixel(SIZE - 1, mid).0);
        assert_eq!(first[3], 255, "opaque");
    }
}
