//! Golden-image tests on the headless GPU (lavapipe in CI): each scene is rendered at
//! 256×256 with 4× MSAA into `Rgba8UnormSrgb`, checked against invariants that do not
//! depend on the goldens, then compared with `tests/golden/<name>.png`.
//!
//! `MIEN_UPDATE_GOLDEN=1 cargo test -p mien-render --test golden` rewrites the goldens;
//! `MIEN_SKIP_GPU_TESTS=1` skips these tests where there is no Vulkan adapter.

mod common;

use common::*;
use image::RgbaImage;
use mien_mesh::TriangleMesh;
use mien_render::{
    MeshSlot, NormalMapStatus, Renderer, RendererOptions, ScalarRange, SceneStyle, colormap,
};

fn renderer(ctx: &mien_render::GpuContext) -> Renderer {
    Renderer::new(&ctx.device, &RendererOptions::default()).expect("renderer")
}

/// A renderer with `mesh` in the primary slot.
fn renderer_with(ctx: &mien_render::GpuContext, mesh: &TriangleMesh) -> Renderer {
    let mut r = renderer(ctx);
    r.set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(mesh))
        .expect("mesh");
    r
}

/// `r`'s scene with the default options, the camera framing `mesh` at `yaw_deg`.
fn shot(
    ctx: &mien_render::GpuContext,
    r: &mut Renderer,
    mesh: &TriangleMesh,
    yaw_deg: f32,
    style: &SceneStyle,
) -> RgbaImage {
    render_image(
        ctx,
        r,
        &RendererOptions::default(),
        &camera_for(mesh, yaw_deg),
        style,
    )
}

fn count(img: &RgbaImage, pred: impl Fn(&image::Rgba<u8>) -> bool) -> usize {
    img.pixels().filter(|p| pred(p)).count()
}

/// Mean luma of the pixels of `img` inside the rectangle, counting covered pixels only.
fn mean_luma(img: &RgbaImage, bg: [u8; 4], x0: u32, y0: u32, x1: u32, y1: u32) -> f32 {
    let mut sum = 0.0;
    let mut n = 0;
    for y in y0..y1 {
        for x in x0..x1 {
            let p = img.get_pixel(x, y);
            if covered(p, bg) {
                sum += luma(p);
                n += 1;
            }
        }
    }
    assert!(n > 0, "no covered pixels in the rectangle");
    sum / n as f32
}

/// Centre covered, corners exactly background.
fn assert_framed(img: &RgbaImage, style: &SceneStyle) {
    let bg = background_bytes(style);
    let c = SIZE / 2;
    assert!(
        covered(img.get_pixel(c, c), bg),
        "centre pixel shows the background"
    );
    for (x, y) in [(0, 0), (SIZE - 1, 0), (0, SIZE - 1), (SIZE - 1, SIZE - 1)] {
        let p = img.get_pixel(x, y).0;
        assert!(
            p.iter().zip(bg).all(|(a, b)| a.abs_diff(b) <= 1),
            "corner ({x},{y}) is {p:?}, background is {bg:?}"
        );
    }
}

fn lit_sphere(ctx: &mien_render::GpuContext, style: &SceneStyle) -> RgbaImage {
    let mesh = uv_sphere(80.0, 64, 32);
    shot(ctx, &mut renderer_with(ctx, &mesh), &mesh, 0.0, style)
}

#[test]
fn lit_sphere_golden() {
    let Some(ctx) = gpu() else { return };
    let style = SceneStyle::default();
    let img = lit_sphere(ctx, &style);
    assert_framed(&img, &style);
    let bg = background_bytes(&style);
    // Lit from the key light (upper left, front): brighter there than lower right. An
    // inside-out sphere or flipped normals would invert this.
    let upper_left = mean_luma(&img, bg, 80, 80, 110, 110);
    let lower_right = mean_luma(&img, bg, 146, 146, 176, 176);
    assert!(
        upper_left > lower_right + 0.1,
        "key side {upper_left} vs far side {lower_right}"
    );
    let centre = luma(img.get_pixel(SIZE / 2, SIZE / 2));
    assert!(centre > 0.35, "centre too dark: {centre}");
    check_golden("lit_sphere", &img);
}

#[test]
fn lit_face_golden() {
    let Some(ctx) = gpu() else { return };
    let mesh = face_cap(96);
    let style = SceneStyle::default();
    let mut r = renderer_with(ctx, &mesh);
    let img = shot(ctx, &mut r, &mesh, 25.0, &style);
    assert_framed(&img, &style);
    let bg = background_bytes(&style);
    let lit = mean_luma(&img, bg, 0, 0, SIZE, SIZE);
    assert!(lit > 0.3, "face too dark: mean luma {lit}");
    check_golden("lit_face", &img);
}

#[test]
fn face_from_behind_is_shaded_not_black() {
    let Some(ctx) = gpu() else { return };
    let mesh = face_cap(96);
    let style = SceneStyle::default();
    let mut r = renderer_with(ctx, &mesh);
    let front = shot(ctx, &mut r, &mesh, 0.0, &style);
    let back = shot(ctx, &mut r, &mesh, 180.0, &style);
    assert_framed(&back, &style);
    let bg = background_bytes(&style);
    let (lf, lb) = (
        mean_luma(&front, bg, 0, 0, SIZE, SIZE),
        mean_luma(&back, bg, 0, 0, SIZE, SIZE),
    );
    assert!(lb > 0.12, "back faces are (nearly) black: {lb}");
    assert!(
        lb < lf,
        "back faces ({lb}) should be darker than front faces ({lf})"
    );
    check_golden("face_back", &back);
}

#[test]
fn wireframe_golden() {
    let Some(ctx) = gpu() else { return };
    let mesh = uv_sphere(80.0, 24, 12);
    let plain_style = SceneStyle::default();
    let wire_style = SceneStyle {
        wireframe: true,
        ..SceneStyle::default()
    };
    let mut r = renderer_with(ctx, &mesh);
    let cam = camera_for(&mesh, 20.0);
    let plain = render_image(ctx, &mut r, &RendererOptions::default(), &cam, &plain_style);
    let wire = render_image(ctx, &mut r, &RendererOptions::default(), &cam, &wire_style);
    assert_framed(&wire, &wire_style);
    let bg = background_bytes(&plain_style);
    let dark = |img: &RgbaImage| {
        img.enumerate_pixels()
            .filter(|(x, y, p)| covered(plain.get_pixel(*x, *y), bg) && luma(p) < 0.2)
            .count()
    };
    let area = count(&plain, |p| covered(p, bg));
    let (d_plain, d_wire) = (dark(&plain), dark(&wire));
    assert!(
        d_wire > d_plain + area / 20,
        "wireframe adds too few dark pixels: {d_wire} vs {d_plain} (area {area})"
    );
    check_golden("wireframe_sphere", &wire);
}

#[test]
fn heatmap_golden() {
    let Some(ctx) = gpu() else { return };
    let res = 96;
    let mesh = face_cap(res);
    let style = SceneStyle::default();
    let mut r = renderer_with(ctx, &mesh);
    let scalars = face_cap_scalars(res);
    let range = ScalarRange {
        min: -4.0,
        max: 12.0,
        label: "error (mm)".into(),
    };
    r.set_scalars(&ctx.queue, MeshSlot::Primary, Some((&scalars, range)))
        .expect("scalars");
    let img = shot(ctx, &mut r, &mesh, 0.0, &style);
    assert_framed(&img, &style);
    // Both ends of the colour map appear (the nose clamps to 1, the eye sockets to 0);
    // shading only scales brightness, so match the colour direction and a bright enough
    // level.
    let bg = background_bytes(&style);
    for t in [0.0, 1.0] {
        let c = colormap(t).map(f32::from);
        let cn = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
        let hits = count(&img, |p| {
            if !covered(p, bg) {
                return false;
            }
            let q = [p.0[0] as f32, p.0[1] as f32, p.0[2] as f32];
            let qn = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
            let cos = (q[0] * c[0] + q[1] * c[1] + q[2] * c[2]) / (qn * cn).max(1e-6);
            cos > 0.995 && qn > 0.75 * cn && qn < 1.03 * cn
        });
        assert!(
            hits > 50,
            "colour map end t={t} ({c:?}) found in only {hits} pixels"
        );
    }
    // Switching scalars off in the style restores the plain look.
    let plain = shot(
        ctx,
        &mut r,
        &mesh,
        0.0,
        &SceneStyle {
            show_scalars: false,
            ..SceneStyle::default()
        },
    );
    assert!(diff_stats(&plain, &img).0 > 0.02);
    check_golden("heatmap_face", &img);
}

#[test]
fn overlay_golden() {
    let Some(ctx) = gpu() else { return };
    let primary = face_cap(64);
    // The "scan": the same surface pushed 4 mm outward and shifted 25 mm to +x.
    let mut overlay = face_cap(48);
    for p in &mut overlay.positions {
        *p += p.normalize() * 4.0 + glam::Vec3::new(25.0, 0.0, 0.0);
    }
    let style = SceneStyle::default();
    let mut r = renderer(ctx);
    r.set_mesh(&ctx.device, &ctx.queue, MeshSlot::Primary, Some(&primary))
        .expect("primary");
    let cam = camera_for(&primary, 0.0);
    let opts = RendererOptions::default();
    let plain = render_image(ctx, &mut r, &opts, &cam, &style);
    r.set_mesh(&ctx.device, &ctx.queue, MeshSlot::Overlay, Some(&overlay))
        .expect("overlay");
    let img = render_image(ctx, &mut r, &opts, &cam, &style);
    let hidden = render_image(
        ctx,
        &mut r,
        &opts,
        &cam,
        &SceneStyle {
            show_overlay: false,
            ..style.clone()
        },
    );
    assert_framed(&img, &style);
    assert_eq!(
        hidden, plain,
        "show_overlay = false must give the plain image"
    );
    let bg = background_bytes(&style);
    // Overlay-only pixels (right of the primary): a blend of background and blue.
    let only_overlay = img
        .enumerate_pixels()
        .filter(|(x, y, p)| !covered(plain.get_pixel(*x, *y), bg) && covered(p, bg))
        .count();
    assert!(
        only_overlay > 500,
        "overlay-only region too small: {only_overlay}"
    );
    // Where the overlay is in front of the primary it tints it toward blue but lets it
    // show through (the primary's shading still varies underneath).
    let blueness = |p: &image::Rgba<u8>| i32::from(p.0[2]) - i32::from(p.0[0]);
    let tinted = img
        .enumerate_pixels()
        .filter(|(x, y, p)| {
            let q = plain.get_pixel(*x, *y);
            covered(q, bg) && blueness(p) > blueness(q) + 20 && luma(p) > 0.25
        })
        .count();
    assert!(
        tinted > 3000,
        "overlay tints too few primary pixels: {tinted}"
    );
    check_golden("overlay_face", &img);
}

#[test]
fn normal_map_golden() {
    let Some(ctx) = gpu() else { return };
    let mesh = uv_sphere(80.0, 64, 32);
    let style = SceneStyle::default();
    let mut r = renderer_with(ctx, &mesh);
    let cam = camera_for(&mesh, 0.0);
    let opts = RendererOptions::default();
    let plain = render_image(ctx, &mut r, &opts, &cam, &style);
    assert_eq!(r.normal_map_status(), NormalMapStatus::NoMap);
    r.set_normal_map(&ctx.device, &ctx.queue, Some(&bump_normal_map(256, 8)))
        .expect("map");
    assert_eq!(
        r.normal_map_status(),
        NormalMapStatus::Active {
            computed_tangents: true
        }
    );
    let img = render_image(ctx, &mut r, &opts, &cam, &style);
    assert_framed(&img, &style);
    let bg = background_bytes(&style);
    // Same silhouette, different shading inside.
    let silhouette_changes = img
        .enumerate_pixels()
        .filter(|(x, y, p)| covered(plain.get_pixel(*x, *y), bg) != covered(p, bg))
        .count();
    assert!(
        silhouette_changes < 50,
        "normal map changed the silhouette ({silhouette_changes} px)"
    );
    let (mean, _) = diff_stats(&plain, &img);
    assert!(
        mean > 3.0 / 255.0,
        "normal map had little effect: mean diff {}",
        mean * 255.0
    );
    // use_normal_map = false restores the plain look.
    let off = render_image(
        ctx,
        &mut r,
        &opts,
        &cam,
        &SceneStyle {
            use_normal_map: false,
            ..style.clone()
        },
    );
    assert_eq!(off, plain);
    check_golden("normal_map_sphere", &img);
}

#[test]
fn normal_map_strength_scales_the_map() {
    let Some(ctx) = gpu() else { return };
    let mesh = uv_sphere(80.0, 64, 32);
    let style = SceneStyle::default();
    let mut r = renderer_with(ctx, &mesh);
    let cam = camera_for(&mesh, 0.0);
    let opts = RendererOptions::default();
    let plain = render_image(ctx, &mut r, &opts, &cam, &style);
    r.set_normal_map(&ctx.device, &ctx.queue, Some(&bump_normal_map(256, 8)))
        .expect("map");
    let at = |r: &mut Renderer, strength: f32| {
        render_image(
            ctx,
            r,
            &opts,
            &cam,
            &SceneStyle {
                normal_map_strength: strength,
                ..style.clone()
            },
        )
    };
    // Strength 0 (and nonsense strengths) render exactly like no map.
    assert_eq!(at(&mut r, 0.0), plain);
    assert_eq!(at(&mut r, -1.0), plain);
    assert_eq!(at(&mut r, f32::NAN), plain);
    // Strength 1 is the default look; half and double strength move away from it in order.
    let full = at(&mut r, 1.0);
    assert_eq!(full, render_image(ctx, &mut r, &opts, &cam, &style));
    let (d_full, _) = diff_stats(&plain, &full);
    let (d_half, _) = diff_stats(&plain, &at(&mut r, 0.5));
    let (d_double, _) = diff_stats(&plain, &at(&mut r, 2.0));
    assert!(
        d_full > 3.0 / 255.0,
        "strength 1: mean diff {}",
        d_full * 255.0
    );
    assert!(
        d_half > 0.0 && d_half < d_full && d_full < d_double,
        "mean diffs from the plain render not increasing with strength: \
         0.5 → {d_half}, 1 → {d_full}, 2 → {d_double}"
    );
}
