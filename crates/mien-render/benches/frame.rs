//! Frame time of a ~10k-vertex face at 1280×800 with 4× MSAA on the headless adapter
//! (lavapipe in CI): render + submit + wait (`device.poll(wait)`), the same with a
//! slider update (`update_positions`) first, the same with readback to an image, plus
//! two reference points (no MSAA; an empty frame); and applying a photo's baked normal
//! map: uploading a 1024² map with its mip chain, and a normal-mapped frame.
//!
//! Run: `cargo bench -p mien-render --bench frame -- --warm-up-time 1 --measurement-time 5`

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{Criterion, criterion_group, criterion_main};
use mien_render::{
    GpuContext, MeshSlot, RenderTarget, Renderer, RendererOptions, SceneStyle, read_target_to_image,
};

const WIDTH: u32 = 1280;
const HEIGHT: u32 = 800;
/// 100 × 100 quads → 10 201 vertices, 20 000 triangles.
const RES: u32 = 100;

fn wait(ctx: &GpuContext, submission: wgpu::SubmissionIndex) {
    if let Err(e) = ctx.device.poll(wgpu::PollType::Wait {
        submission_index: Some(submission),
        timeout: None,
    }) {
        panic!("poll failed: {e}");
    }
}

fn frame(c: &mut Criterion) {
    let ctx = match GpuContext::new_headless() {
        Ok(ctx) => ctx,
        Err(e) => {
            eprintln!("no GPU adapter, skipping the frame benchmark: {e}");
            return;
        }
    };
    eprintln!(
        "adapter: {} ({:?}, {:?}, driver {} {})",
        ctx.adapter_info.name,
        ctx.adapter_info.backend,
        ctx.adapter_info.device_type,
        ctx.adapter_info.driver,
        ctx.adapter_info.driver_info
    );
    let mesh = common::face_cap(RES);
    let options = RendererOptions::default();
    let mut renderer = Renderer::new(&ctx.device, &options).expect("renderer");
    renderer
        .set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(&mesh))
        .expect("mesh");
    let target = RenderTarget::new(&ctx.device, WIDTH, HEIGHT, &options);
    let camera = common::camera_for(&mesh, 25.0);
    let style = SceneStyle::default();
    let wire = SceneStyle {
        wireframe: true,
        ..SceneStyle::default()
    };
    eprintln!(
        "mesh: {} vertices, {} triangles",
        mesh.vertex_count(),
        mesh.triangle_count()
    );

    let mut group = c.benchmark_group("frame_1280x800_msaa4_10k");
    group.bench_function("render_submit_wait", |b| {
        b.iter(|| {
            let s = renderer
                .try_render(&ctx.device, &ctx.queue, &target, &camera, &style)
                .expect("render");
            wait(&ctx, s);
        })
    });
    group.bench_function("render_wireframe_submit_wait", |b| {
        b.iter(|| {
            let s = renderer
                .try_render(&ctx.device, &ctx.queue, &target, &camera, &wire)
                .expect("render");
            wait(&ctx, s);
        })
    });
    // Slider move: new positions (normals recomputed on the CPU) then a frame.
    let mut moved = mesh.positions.clone();
    let mut phase = 0.0f32;
    group.bench_function("update_positions_render_submit_wait", |b| {
        b.iter(|| {
            phase += 0.1;
            for (p, q) in moved.iter_mut().zip(&mesh.positions) {
                *p = *q * (1.0 + 0.01 * phase.sin());
            }
            renderer
                .update_positions(&ctx.queue, MeshSlot::Primary, &moved, &[])
                .expect("update");
            let s = renderer
                .try_render(&ctx.device, &ctx.queue, &target, &camera, &style)
                .expect("render");
            wait(&ctx, s);
        })
    });
    group.bench_function("render_readback", |b| {
        b.iter(|| {
            renderer
                .try_render(&ctx.device, &ctx.queue, &target, &camera, &style)
                .expect("render");
            std::hint::black_box(
                read_target_to_image(&ctx.device, &ctx.queue, &target).expect("readback"),
            );
        })
    });
    // Reference points: the same frame without MSAA, and an empty frame (clear +
    // resolve only) to separate fixed per-frame cost from shading.
    let options_1x = RendererOptions {
        sample_count: 1,
        ..RendererOptions::default()
    };
    let mut renderer_1x = Renderer::new(&ctx.device, &options_1x).expect("renderer 1x");
    renderer_1x
        .set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(&mesh))
        .expect("mesh");
    let target_1x = RenderTarget::new(&ctx.device, WIDTH, HEIGHT, &options_1x);
    group.bench_function("render_submit_wait_msaa1", |b| {
        b.iter(|| {
            let s = renderer_1x
                .try_render(&ctx.device, &ctx.queue, &target_1x, &camera, &style)
                .expect("render");
            wait(&ctx, s);
        })
    });
    let mut empty = Renderer::new(&ctx.device, &options).expect("renderer");
    group.bench_function("empty_frame_submit_wait", |b| {
        b.iter(|| {
            let s = empty
                .try_render(&ctx.device, &ctx.queue, &target, &camera, &style)
                .expect("render");
            wait(&ctx, s);
        })
    });
    group.finish();

    // A photo's baked map is 1024² (mien-photo's `BakeOptions::size`).
    let map = common::bump_normal_map(1024, 16);
    let mut mapped = Renderer::new(&ctx.device, &options).expect("renderer");
    mapped
        .set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(&mesh))
        .expect("mesh");
    let mut group = c.benchmark_group("normal_map_1024");
    group.bench_function("set_normal_map_upload_wait", |b| {
        b.iter(|| {
            mapped
                .set_normal_map(&ctx.device, &ctx.queue, Some(&map))
                .expect("map");
            let s = ctx.queue.submit(std::iter::empty::<wgpu::CommandBuffer>());
            wait(&ctx, s);
        })
    });
    group.bench_function("render_normal_mapped_submit_wait", |b| {
        b.iter(|| {
            let s = mapped
                .try_render(&ctx.device, &ctx.queue, &target, &camera, &style)
                .expect("render");
            wait(&ctx, s);
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = frame
}
criterion_main!(benches);
