//! Slider-move → new-frame latency and frame time of the model face, for every bundle
//! under `assets/models/`, on the headless wgpu adapter (lavapipe on the dev VM).
//!
//! (a) **Latency**: one slider move (one component of the `expression` factor, else the
//! first factor, moves by up to 2σ) → the model worker's path — `Bundle::decode_into`
//! (ONNX Runtime when it loads, else the native decoder, exactly as
//! `mien_app::model::ModelWorker` opens it), finiteness check, positions into a reused
//! `Vec<Vec3>`, area-weighted normals (`mien_mesh::compute_vertex_normals`) — then the UI
//! side: `Renderer::update_positions` and one frame (`try_render`, MSAA as configured)
//! with `device.poll(Wait)` until the GPU is done. The thread hand-off between worker and
//! UI (two channel sends, a few µs) is not included.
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
//! `MIEN_BENCH_SIZE` (default 1280x800), with MSAA 4× (the editor's setting) and 1×.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use egui_wgpu::wgpu;
use glam::Vec3;
use mien_model::{Bundle, BundleOptions, Codes};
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
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/models");
    let mut out: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|it| {
            it.filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.join("manifest.json").is_file())
                .collect()
        })
        .unwrap_or_default();
    out.sort();
    out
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
    let ort = mien_model::init_onnx_runtime();
    match &ort {
        Ok(p) => println!("ONNX Runtime: {}", p.display()),
        Err(e) => println!("ONNX Runtime not available ({e}); native decoder where possible"),
    }
    let bundles = bundles();
    if bundles.is_empty() {
        println!("SKIPPED: no bundle under assets/models/");
    }
    println!("viewport {width}x{height}, {iters} iterations after 5 warm-up ones");
    for dir in bundles {
        let options = BundleOptions {
            onnx_runtime: ort.is_ok(),
            load_encoder: false,
            ..Default::default()
        };
        let mut bundle =
            Bundle::open_with(&dir, &options).map_err(|e| format!("{}: {e}", dir.display()))?;
        let id = bundle.manifest().id.clone();
        let backend = if bundle.decoder_mut().is_some() {
            "ONNX Runtime"
        } else {
            "native"
        };
        let mesh = bundle.template().clone();
        println!(
            "\n{id}: {} vertices, {} triangles, decoder {backend}",
            mesh.vertex_count(),
            mesh.triangle_count()
        );
        for sample_count in [4, 1] {
            measure(&ctx, &mut bundle, iters, (width, height), sample_count)?;
        }
    }
    Ok(())
}

fn measure(
    ctx: &GpuContext,
    bundle: &mut Bundle,
    iters: usize,
    (width, height): (u32, u32),
    sample_count: u32,
) -> Result<(), String> {
    let space = bundle.code_space().clone();
    let factor = space
        .index_of("expression")
        .unwrap_or(0)
        .min(space.factors().len() - 1);
    let prior = space.factors()[factor].clone();
    let mut codes: Codes = bundle.mean_codes();
    let n = bundle.vertex_count();
    let mut buffer = vec![0.0_f32; 3 * n];
    let mut mesh = bundle.template().clone();
    bundle
        .decode_into(&codes, &mut buffer)
        .map_err(|e| e.to_string())?;
    mesh.positions = buffer
        .chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect();
    mesh.recompute_normals().map_err(|e| e.to_string())?;

    let options = RendererOptions {
        sample_count,
        ..Default::default()
    };
    let mut renderer = Renderer::new(&ctx.device, &options).map_err(|e| e.to_string())?;
    renderer
        .set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(&mesh))
        .map_err(|e| e.to_string())?;
    let target = RenderTarget::new(&ctx.device, width, height, &options);
    let mut camera = OrbitCamera::default();
    if let Some(b) = mesh.bounds() {
        camera.frame(&b);
    }
    camera.front_view();
    let style = SceneStyle::default();

    let mut positions: Vec<Vec3> = Vec::with_capacity(n);
    let mut normals: Vec<Vec3> = vec![Vec3::ZERO; n];
    let (mut total, mut decode, mut normal_t, mut upload, mut frame) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..iters + 5 {
        // A slider move: component i mod dim, somewhere within ±2σ.
        let k = i % prior.dim();
        let value = prior.mean[k] + 2.0 * prior.std[k] * ((i as f32) * 0.7).sin();
        let t0 = Instant::now();
        codes
            .set_component(&prior.name, k, value)
            .map_err(|e| e.to_string())?;
        bundle
            .decode_into(&codes, &mut buffer)
            .map_err(|e| e.to_string())?;
        if buffer.iter().any(|v| !v.is_finite()) {
            return Err("the model produced a non-finite vertex".into());
        }
        let t1 = Instant::now();
        positions.clear();
        positions.extend(buffer.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])));
        mien_mesh::compute_vertex_normals(&positions, &mesh.triangles, &mut normals)
            .map_err(|e| e.to_string())?;
        let t2 = Instant::now();
        renderer
            .update_positions(&ctx.queue, MeshSlot::Primary, &positions, &normals)
            .map_err(|e| e.to_string())?;
        let t3 = Instant::now();
        let s = renderer
            .try_render(&ctx.device, &ctx.queue, &target, &camera, &style)
            .map_err(|e| e.to_string())?;
        wait(ctx, s)?;
        let t4 = Instant::now();
        if i >= 5 {
            total.push(ms(t4 - t0));
            decode.push(ms(t1 - t0));
            normal_t.push(ms(t2 - t1));
            upload.push(ms(t3 - t2));
            frame.push(ms(t4 - t3));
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
    println!("  MSAA {sample_count}x:");
    println!("    slider -> frame (total)       {}", Stats(total).line());
    println!("      decode                      {}", Stats(decode).line());
    println!(
        "      normals                     {}",
        Stats(normal_t).line()
    );
    println!("      update_positions            {}", Stats(upload).line());
    println!("      render + GPU wait           {}", Stats(frame).line());
    println!(
        "    frame time (face alone)       {}",
        Stats(face_frame).line()
    );
    Ok(())
}
