//! Shared test (and bench) helpers: the headless GPU, deterministic procedural meshes
//! and maps, rendering to an image, and golden-image comparison.
//!
//! Conventions as in the crate: millimetres, +y up, +z toward the viewer in the front
//! view, counter-clockwise triangles seen from outside, UV origin bottom-left.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use glam::{Vec2, Vec3};
use image::{Rgba, RgbaImage};
use mien_mesh::TriangleMesh;
use mien_render::{
    GpuContext, OrbitCamera, RenderTarget, Renderer, RendererOptions, SceneStyle,
    read_target_to_image,
};

/// Side of the golden images, in pixels.
pub const SIZE: u32 = 256;

/// The shared headless GPU, or `None` (with a message) when there is none and
/// `MIEN_SKIP_GPU_TESTS=1`. Without that variable a missing GPU fails the test.
pub fn gpu() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Result<GpuContext, String>> = OnceLock::new();
    let ctx = CTX.get_or_init(|| {
        GpuContext::new_headless()
            .map_err(|e| e.to_string())
            .inspect(|c| {
                eprintln!(
                    "GPU adapter: {} ({:?}, {:?})",
                    c.adapter_info.name, c.adapter_info.backend, c.adapter_info.device_type
                )
            })
    });
    match ctx {
        Ok(c) => Some(c),
        Err(e) if std::env::var("MIEN_SKIP_GPU_TESTS").as_deref() == Ok("1") => {
            eprintln!("skipping GPU test (MIEN_SKIP_GPU_TESTS=1): {e}");
            None
        }
        Err(e) => panic!(
            "no GPU adapter for the render tests: {e}\n\
             Install Mesa lavapipe (apt-get install mesa-vulkan-drivers) or set \
             MIEN_SKIP_GPU_TESTS=1 to skip the GPU tests."
        ),
    }
}

/// A UV sphere around the origin with normals and UVs (no tangents): `segments`
/// longitude steps (seam at the back, u = 0.5 facing +z, u grows toward +x there) and
/// `rings` latitude steps (v = 1 at the north pole).
pub fn uv_sphere(radius: f32, segments: u32, rings: u32) -> TriangleMesh {
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut uvs = Vec::new();
    for i in 0..=rings {
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..=segments {
            // φ = 0 faces +z (the camera of the front view), grows toward +x.
            let phi = std::f32::consts::TAU * j as f32 / segments as f32 - std::f32::consts::PI;
            let d = Vec3::new(
                theta.sin() * phi.sin(),
                theta.cos(),
                theta.sin() * phi.cos(),
            );
            positions.push(radius * d);
            normals.push(d);
            uvs.push(Vec2::new(
                j as f32 / segments as f32,
                1.0 - i as f32 / rings as f32,
            ));
        }
    }
    let row = segments + 1;
    let mut triangles = Vec::new();
    for i in 0..rings {
        for j in 0..segments {
            let tl = i * row + j;
            let (tr, bl, br) = (tl + 1, tl + row, tl + row + 1);
            if i != 0 {
                triangles.push([tl, bl, br]);
            }
            if i != rings - 1 {
                triangles.push([tl, br, tr]);
            }
        }
    }
    TriangleMesh {
        positions,
        triangles,
        uvs: Some(uvs),
        normals: Some(normals),
        ..Default::default()
    }
}

/// Radial relief (mm) of the face cap at yaw `a` and pitch `b` (radians): nose, brow,
/// eye sockets, cheeks, lips, chin. Also the "error" scalar of the heatmap test.
pub fn face_relief(a: f32, b: f32) -> f32 {
    let g = |x: f32, y: f32, sx: f32, sy: f32| (-(x / sx).powi(2) - (y / sy).powi(2)).exp();
    let nose = 22.0 * g(a, b + 0.08, 0.13, 0.24);
    let brow = 6.0 * g(a, b - 0.33, 0.55, 0.08);
    let sockets = -9.0 * g(a.abs() - 0.33, b - 0.17, 0.14, 0.1);
    let cheeks = 5.0 * g(a.abs() - 0.45, b + 0.15, 0.2, 0.18);
    let lips = 5.0 * g(a, b + 0.43, 0.28, 0.06) - 3.0 * g(a, b + 0.43, 0.25, 0.02);
    let chin = 6.0 * g(a, b + 0.72, 0.25, 0.14);
    nose + brow + sockets + cheeks + lips + chin
}

/// A face-like open cap (an ellipsoid patch with relief), `res × res` quads, with UVs
/// and **without** normals (the renderer computes them). Spans ±80° yaw, ±63° pitch.
pub fn face_cap(res: u32) -> TriangleMesh {
    let mut positions = Vec::new();
    let mut uvs = Vec::new();
    for i in 0..=res {
        let t = 1.0 - 2.0 * i as f32 / res as f32; // +1 at the top row
        for j in 0..=res {
            let s = -1.0 + 2.0 * j as f32 / res as f32; // -1 at the left (-x)
            let (a, b) = (1.4 * s, 1.1 * t);
            let d = Vec3::new(a.sin() * b.cos(), b.sin(), a.cos() * b.cos());
            let base = Vec3::new(72.0, 95.0, 85.0) * d;
            positions.push(base + face_relief(a, b) * d);
            uvs.push(Vec2::new(0.5 * (s + 1.0), 0.5 * (t + 1.0)));
        }
    }
    let row = res + 1;
    let mut triangles = Vec::new();
    for i in 0..res {
        for j in 0..res {
            let tl = i * row + j;
            let (tr, bl, br) = (tl + 1, tl + row, tl + row + 1);
            triangles.push([tl, bl, br]);
            triangles.push([tl, br, tr]);
        }
    }
    TriangleMesh {
        positions,
        triangles,
        uvs: Some(uvs),
        ..Default::default()
    }
}

/// The per-vertex "error" of the heatmap test: the relief of each face-cap vertex.
pub fn face_cap_scalars(res: u32) -> Vec<f32> {
    let mut out = Vec::new();
    for i in 0..=res {
        let t = 1.0 - 2.0 * i as f32 / res as f32;
        for j in 0..=res {
            let s = -1.0 + 2.0 * j as f32 / res as f32;
            out.push(face_relief(1.4 * s, 1.1 * t));
        }
    }
    out
}

/// A tangent-space bump map: a `cells × cells` grid of round bumps, as an 8-bit normal
/// map (green = +v, row 0 = v = 1).
pub fn bump_normal_map(size: u32, cells: u32) -> RgbaImage {
    let f = std::f32::consts::TAU * cells as f32;
    let strength = 0.06;
    RgbaImage::from_fn(size, size, |x, y| {
        let u = (x as f32 + 0.5) / size as f32;
        let v = 1.0 - (y as f32 + 0.5) / size as f32;
        // Height h = strength · sin²(π·cells·u) · sin²(π·cells·v); n from its gradient.
        let dh_du = strength * f * (f * u).sin() * (0.5 - 0.5 * (f * v).cos()) * 0.5;
        let dh_dv = strength * f * (f * v).sin() * (0.5 - 0.5 * (f * u).cos()) * 0.5;
        let n = Vec3::new(-dh_du, -dh_dv, 1.0).normalize();
        let enc = |c: f32| ((c * 0.5 + 0.5) * 255.0).round() as u8;
        Rgba([enc(n.x), enc(n.y), enc(n.z), 255])
    })
}

/// The camera the tests use: framing `mesh`, at `yaw` degrees.
pub fn camera_for(mesh: &TriangleMesh, yaw_deg: f32) -> OrbitCamera {
    let mut cam = OrbitCamera::default();
    if let Some(b) = mesh.bounds() {
        cam.frame(&b);
    }
    cam.yaw = yaw_deg.to_radians();
    cam
}

/// Renders with `renderer` into a fresh `SIZE²` target and reads it back.
pub fn render_image(
    ctx: &GpuContext,
    renderer: &mut Renderer,
    options: &RendererOptions,
    camera: &OrbitCamera,
    style: &SceneStyle,
) -> RgbaImage {
    let target = RenderTarget::new(&ctx.device, SIZE, SIZE, options);
    renderer
        .try_render(&ctx.device, &ctx.queue, &target, camera, style)
        .expect("render");
    read_target_to_image(&ctx.device, &ctx.queue, &target).expect("readback")
}

/// The background colour as stored bytes (sRGB-encoded) for an 8-bit target.
pub fn background_bytes(style: &SceneStyle) -> [u8; 4] {
    let b = style.background;
    let e = |c: f32| (mien_render::linear_to_srgb(c) * 255.0).round() as u8;
    [e(b[0]), e(b[1]), e(b[2]), (b[3] * 255.0).round() as u8]
}

/// Whether a pixel differs from the background (by more than rounding).
pub fn covered(p: &Rgba<u8>, bg: [u8; 4]) -> bool {
    p.0.iter().zip(bg).take(3).any(|(a, b)| a.abs_diff(b) > 2)
}

/// Rec. 709 luma of the stored bytes, 0..1.
pub fn luma(p: &Rgba<u8>) -> f32 {
    (0.2126 * p.0[0] as f32 + 0.7152 * p.0[1] as f32 + 0.0722 * p.0[2] as f32) / 255.0
}

fn target_dir() -> PathBuf {
    // CARGO_TARGET_TMPDIR is <target>/tmp for integration tests and benches.
    Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("target"))
}

/// Image difference statistics: (mean abs diff over all RGBA channels in 0..1, fraction
/// of pixels whose largest channel difference exceeds 16/255).
pub fn diff_stats(a: &RgbaImage, b: &RgbaImage) -> (f64, f64) {
    let mut sum = 0u64;
    let mut bad = 0usize;
    for (p, q) in a.pixels().zip(b.pixels()) {
        let mut max = 0u8;
        for c in 0..4 {
            let d = p.0[c].abs_diff(q.0[c]);
            sum += u64::from(d);
            max = max.max(d);
        }
        if max > 16 {
            bad += 1;
        }
    }
    let n = (a.width() * a.height()) as f64;
    (sum as f64 / (4.0 * n * 255.0), bad as f64 / n)
}

/// Compares `actual` with `tests/golden/<name>.png` (mean abs diff < 2/255 and < 1 % of
/// pixels off by > 16/255). `MIEN_UPDATE_GOLDEN=1` writes the golden instead. On a
/// mismatch, the actual image and an amplified diff go to `target/golden-failures/`.
pub fn check_golden(name: &str, actual: &RgbaImage) {
    let golden_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    let path = golden_dir.join(format!("{name}.png"));
    let failures = target_dir().join("golden-failures");
    if std::env::var("MIEN_UPDATE_GOLDEN").as_deref() == Ok("1") {
        std::fs::create_dir_all(&golden_dir).expect("create tests/golden");
        actual.save(&path).expect("write golden");
        eprintln!("wrote golden {}", path.display());
        return;
    }
    if !path.exists() {
        std::fs::create_dir_all(&failures).expect("create target/golden-failures");
        let out = failures.join(format!("{name}-actual.png"));
        actual.save(&out).expect("write actual");
        panic!(
            "golden image {} is missing (actual written to {}).\n\
             Create it with `MIEN_UPDATE_GOLDEN=1 cargo test -p mien-render --test golden`, \
             look at the PNG, and commit it.",
            path.display(),
            out.display()
        );
    }
    let expected = image::open(&path).expect("read golden").to_rgba8();
    assert_eq!(
        expected.dimensions(),
        actual.dimensions(),
        "golden {name} has another size; regenerate with MIEN_UPDATE_GOLDEN=1"
    );
    let (mean, frac) = diff_stats(&expected, actual);
    if mean >= 2.0 / 255.0 || frac >= 0.01 {
        std::fs::create_dir_all(&failures).expect("create target/golden-failures");
        let actual_path = failures.join(format!("{name}-actual.png"));
        let diff_path = failures.join(format!("{name}-diff.png"));
        actual.save(&actual_path).expect("write actual");
        let diff = RgbaImage::from_fn(actual.width(), actual.height(), |x, y| {
            let (p, q) = (expected.get_pixel(x, y), actual.get_pixel(x, y));
            let d = |c: usize| (p.0[c].abs_diff(q.0[c]) as u32 * 4).min(255) as u8;
            Rgba([d(0), d(1), d(2), 255])
        });
        diff.save(&diff_path).expect("write diff");
        panic!(
            "{name} differs from its golden: mean abs diff {:.3}/255 (limit 2), {:.2} % pixels off by > 16/255 (limit 1 %).\n\
             actual: {}\ndiff (×4): {}\nIf the change is intended, regenerate with MIEN_UPDATE_GOLDEN=1.",
            mean * 255.0,
            frac * 100.0,
            actual_path.display(),
            diff_path.display()
        );
    }
}
