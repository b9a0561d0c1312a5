//! Slider-move → new-frame latency and frame time of the model face, for every bundle
//! under `assets/models/`, on the headless wgpu adapter (lavapipe on the dev VM).
//!
//! (a) **Latency**: one slider move (one component of the `expression` factor, else the
//! first factor, moves by up to 2σ) goes through the editor's own model worker
//! ([`mien_app::model::ModelWorker`]: `request` → on its thread `Bundle::decode_into`
//! with ONNX Runtime (native decoder if ORT cannot load), finiteness check, positions
//! and area-weighted normals into recycled vectors → `Decoded` event back), then the UI
//! side: `Renderer::update_positions` and one frame (`try_render`, MSAA as configured)
//! with `device.poll(Wait)` until the GPU is done, then `recycle` as the app does.
//!
//! (b) **Frame time**: the same frame of the face alone (render + submit + wait), which
//! is what each display refresh costs while nothing changes.
//!
//! Run (release build, `harness = false`):
//!
//! ```sh
//! cargo bench -p mien-app --bench slider_latency
//! MIEN_BENCH_ITERS=50 MIEN_BENCH_SIZE=1920x1080 cargo bench -p mien-app --bench slider_latency
//! ```
//!
//! Prints one line per measurement: min / median / p90 / mean in ms over
//! `MIEN_BENCH_ITERS` (default 30) iterations after 5 warm-up ones, at
//! `MIEN_BENCH_SIZE` (default 1280x800), for three frames:
//! - **full**: MSAA 4× at the full size (what the editor shows when nothing moves);
//! - **preview**: what the editor draws while a slider is dragged — the same 4× renderer
//!   drawing into a single-sample target at `PreviewOptions::default().resolution_scale`
//!   of the size per axis (override with `MIEN_BENCH_PREVIEW_SCALE`);
//! - **1× full size**: single-sample at the full size, for comparison.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use egui_wgpu::wgpu;
use glam::Vec3;
use mien_app::model::{ModelEvent, ModelOptions, ModelWorker};
use mien_app::ui::preview::PreviewOptions;
use mien_model::Codes;
use mien_render::{
    GpuContext, MeshSlot, OrbitCamera, RenderTarget, Renderer, RendererOptions, SceneStyle,
};

/// Timings of one measurement, in ms.
struct Stats(Vec<f64>);

impl Stats {
    fn line(&self) -> String {
        let mut v = self.0.clone();
        v.sort_by(f64::total_cmp);
        if v.is_empty() {
            return "no samples".to_owned();
        }
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        format!(
            "min {:7.2}  median {:7.2}  p90 {:7.2}  mean {:7.2} ms  (n = {})",
            v[0],
            q(0.5),
            q(0.9),
            mean,
            v.len()
        )
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn bundles() -> Vec<PathBuf> {
    let Some(dir) = mien_app::model::bundles::models_dir() else {
        return Vec::new();
    };
    mien_app::model::bundles::list_bundles(&dir)
        .into_iter()
        .map(|b| b.dir)
        .collect()
}

fn size() -> (u32, u32) {
    std::env::var("MIEN_BENCH_SIZE")
        .ok()
        .and_then(|s| {
            let (w, h) = s.split_once('x')?;
            Some((w.parse().ok()?, h.parse().ok()?))
        })
        .unwrap_or((1280, 800))
}

fn wait(ctx: &GpuContext, submission: wgpu::SubmissionIndex) -> Result<(), String> {
    ctx.device
        .poll(wgpu::PollType::Wait {
            submission_index: Some(submission),
            timeout: None,
        })
        .map(|_| ())
        .map_err(|e| format!("device poll failed: {e}"))
}

fn main() {
    if let Err(e) = run() {
        eprintln!("slider_latency: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let iters: usize = std::env::var("MIEN_BENCH_ITERS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(30);
    let (width, height) = size();
    let ctx = match GpuContext::new_headless() {
        Ok(c) => c,
        Err(e) => {
            println!("SKIPPED: no GPU adapter ({e})");
            return Ok(());
        }
    };
    let info = &ctx.adapter_info;
    println!(
        "adapter: {} ({:?}, {:?}, driver {} {})",
        info.name, info.backend, info.device_type, info.driver, info.driver_info
    );
    match &mien_model::init_onnx_runtime() {
        Ok(p) => println!("ONNX Runtime: {}", p.display()),
        Err(e) => println!("ONNX Runtime not available ({e}); native decoder where possible"),
    }
    let bundles = bundles();
    if bundles.is_empty() {
        println!("SKIPPED: no bundle under assets/models/");
    }
    let mut preview = PreviewOptions::default();
    if let Some(s) = std::env::var("MIEN_BENCH_PREVIEW_SCALE")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        preview.resolution_scale = s;
    }
    let preview_size = preview.preview_size((width, height));
    println!("viewport {width}x{height}, {iters} iterations after 5 warm-up ones");
    let frames = [
        FrameSetup {
            label: format!("full: MSAA 4x, {width}x{height}"),
            renderer_samples: 4,
            target_samples: 4,
            size: (width, height),
        },
        FrameSetup {
            label: format!(
                "preview: 1x, {}x{} (scale {})",
                preview_size.0, preview_size.1, preview.resolution_scale
            ),
            renderer_samples: 4,
            target_samples: 1,
            size: preview_size,
        },
        FrameSetup {
            label: format!("1x, {width}x{height}"),
            renderer_samples: 4,
            target_samples: 1,
            size: (width, height),
        },
    ];
    for dir in bundles {
        println!("\n{}:", dir.display());
        for setup in &frames {
            measure(&ctx, &dir, iters, setup)?;
        }
    }
    Ok(())
}

/// Sends `codes` to the worker and waits for its positions and normals.
fn decode_on_worker(
    worker: &mut ModelWorker,
    codes: Codes,
) -> Result<(Vec<Vec3>, Vec<Vec3>), String> {
    let generation = worker.request(codes).map_err(|e| e.to_string())?;
    loop {
        match worker
            .wait(Duration::from_secs(30))
            .map_err(|e| e.to_string())?
        {
            ModelEvent::Decoded {
                generation: g,
                positions,
                normals,
                ..
            } if g == generation => return Ok((positions, normals)),
            ModelEvent::DecodeFailed { error, .. } => return Err(format!("{error:#}")),
            ModelEvent::OpenFailed(e) => return Err(format!("{e:#}")),
            _ => {}
        }
    }
}

/// One kind of frame: the renderer's MSAA, the target's, and the target size.
struct FrameSetup {
    label: String,
    renderer_samples: u32,
    target_samples: u32,
    size: (u32, u32),
}

fn measure(ctx: &GpuContext, dir: &Path, iters: usize, setup: &FrameSetup) -> Result<(), String> {
    let (width, height) = setup.size;
    let mut worker = ModelWorker::spawn(dir.to_path_buf(), ModelOptions::default(), || {})
        .map_err(|e| format!("{e:#}"))?;
    let (info, entry, mut codes) = loop {
        match worker
            .wait(Duration::from_secs(120))
            .map_err(|e| format!("{e:#}"))?
        {
            ModelEvent::Opened { info, entry, codes } => break (info, entry, codes),
            ModelEvent::OpenFailed(e) => return Err(format!("{}: {e:#}", dir.display())),
            _ => {}
        }
    };
    let space = info.space.clone();
    let factor = space.index_of("expression").unwrap_or(0);
    let prior = space.factors()[factor].clone();
    let mesh = entry.mesh;

    let options = RendererOptions {
        sample_count: setup.renderer_samples,
        ..Default::default()
    };
    let mut renderer = Renderer::new(&ctx.device, &options).map_err(|e| e.to_string())?;
    renderer
        .set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(&mesh))
        .map_err(|e| e.to_string())?;
    let target_options = RendererOptions {
        sample_count: setup.target_samples,
        ..options
    };
    let target = RenderTarget::new(&ctx.device, width, height, &target_options);
    let mut camera = OrbitCamera::default();
    if let Some(b) = mesh.bounds() {
        camera.frame(&b);
    }
    camera.front_view();
    let style = SceneStyle::default();

    let (mut total, mut evaluate, mut upload, mut frame) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..iters + 5 {
        // A slider move: component i mod dim, somewhere within ±2σ.
        let k = i % prior.dim();
        let value = prior.mean[k] + 2.0 * prior.std[k] * ((i as f32) * 0.7).sin();
        let t0 = Instant::now();
        codes
            .set_component(&prior.name, k, value)
            .map_err(|e| e.to_string())?;
        let (positions, normals) = decode_on_worker(&mut worker, codes.clone())?;
        let t1 = Instant::now();
        renderer
            .update_positions(&ctx.queue, MeshSlot::Primary, &positions, &normals)
            .map_err(|e| e.to_string())?;
        let t2 = Instant::now();
        let s = renderer
            .try_render(&ctx.device, &ctx.queue, &target, &camera, &style)
            .map_err(|e| e.to_string())?;
        wait(ctx, s)?;
        let t3 = Instant::now();
        worker.recycle(positions, normals);
        if i >= 5 {
            total.push(ms(t3 - t0));
            evaluate.push(ms(t1 - t0));
            upload.push(ms(t2 - t1));
            frame.push(ms(t3 - t2));
        }
    }
    let mut face_frame = Vec::new();
    for i in 0..iters + 5 {
        let t0 = Instant::now();
        let s = renderer
            .try_render(&ctx.device, &ctx.queue, &target, &camera, &style)
            .map_err(|e| e.to_string())?;
        wait(ctx, s)?;
        if i >= 5 {
            face_frame.push(ms(t0.elapsed()));
        }
    }
    println!(
        "  {} ({}, decoder {}):",
        setup.label, info.name, info.backend
    );
    println!("    slider -> frame (total)       {}", Stats(total).line());
    println!(
        "      worker: decode + normals    {}",
        Stats(evaluate).line()
    );
    println!("      update_positions            {}", Stats(upload).line());
    println!("      render + GPU wait           {}", Stats(frame).line());
    println!(
        "    frame time (face alone)       {}",
        Stats(face_frame).line()
    );
    Ok(())
}
