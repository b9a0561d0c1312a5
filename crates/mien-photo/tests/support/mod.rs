//! Shared helpers of mien-photo's integration tests: encoding test images, the Yale B
//! crops (read from the shared data folder, never committed) and the model skip policy.
#![allow(dead_code)]

use std::io::Cursor;
use std::path::PathBuf;

use image::{DynamicImage, ImageFormat, RgbImage};
use mien_photo::ModelPaths;

/// `img` encoded in `format`.
pub fn encode(img: &DynamicImage, format: ImageFormat) -> Vec<u8> {
    let mut out = Cursor::new(Vec::new());
    img.write_to(&mut out, format).expect("encode test image");
    out.into_inner()
}

/// A smooth colour test pattern.
pub fn pattern(w: u32, h: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([(x * 255 / w.max(1)) as u8, (y * 255 / h.max(1)) as u8, 90])
    })
}

/// The fixture folder of this crate.
pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// The converted MediaPipe models, or `None` with a SKIPPED note (a panic with
/// `MIEN_REQUIRE_MEDIAPIPE=1`, which `scripts/test.sh` sets: CI must run these tests).
pub fn models_or_skip() -> Option<ModelPaths> {
    match mien_photo::find_models() {
        Ok(p) => Some(p),
        Err(e) => {
            if std::env::var("MIEN_REQUIRE_MEDIAPIPE").as_deref() == Ok("1") {
                panic!("MIEN_REQUIRE_MEDIAPIPE=1 but the models are missing: {e}");
            }
            eprintln!("SKIPPED: {e}");
            None
        }
    }
}

/// The Yale B cropped folder (see [`mien_tests::yaleb_dir`]).
pub fn yaleb_dir() -> Option<PathBuf> {
    mien_tests::yaleb_dir()
}

/// A Yale B crop as RGB, or `None` with a SKIPPED note.
pub fn yaleb(subject: &str, file: &str) -> Option<RgbImage> {
    let (w, h, grey) = mien_tests::yaleb_grey(subject, file)?;
    Some(RgbImage::from_fn(w, h, |x, y| {
        let v = grey[(y * w + x) as usize];
        image::Rgb([v, v, v])
    }))
}

/// The frontal, evenly lit crop of subject 01.
pub fn yaleb01() -> Option<RgbImage> {
    yaleb("yaleB01", "yaleB01_P00A+000E+00.pgm")
}

/// A `w × h` canvas of flat grey.
pub fn canvas(w: u32, h: u32, grey: u8) -> RgbImage {
    RgbImage::from_pixel(w, h, image::Rgb([grey, grey, grey]))
}

/// `src` scaled by `scale` (Catmull-Rom) and pasted with its top-left corner at (x, y).
pub fn paste_scaled(dst: &mut RgbImage, src: &RgbImage, scale: f32, x: i64, y: i64) {
    let w = ((src.width() as f32) * scale).round() as u32;
    let h = ((src.height() as f32) * scale).round() as u32;
    let scaled = image::imageops::resize(src, w, h, image::imageops::FilterType::CatmullRom);
    image::imageops::replace(dst, &scaled, x, y);
}

/// With `MIEN_PHOTO_OVERLAY_DIR` set, writes `<dir>/<name>.png`: the image scaled up 3×
/// with every landmark as a red dot, the seven named ones in green, and the face box in
/// yellow, to look at what the models found.
pub fn save_overlay(img: &RgbImage, found: &mien_photo::FoundFace, name: &str) {
    let Some(dir) = std::env::var_os("MIEN_PHOTO_OVERLAY_DIR") else {
        return;
    };
    let k = 3u32;
    let mut out = image::imageops::resize(
        img,
        img.width() * k,
        img.height() * k,
        image::imageops::FilterType::Nearest,
    );
    let mut dot = |p: glam::Vec2, c: [u8; 3], r: i64| {
        let (cx, cy) = ((p.x * k as f32) as i64, (p.y * k as f32) as i64);
        for dy in -r..=r {
            for dx in -r..=r {
                let (x, y) = (cx + dx, cy + dy);
                if x >= 0 && y >= 0 && (x as u32) < out.width() && (y as u32) < out.height() {
                    out.put_pixel(x as u32, y as u32, image::Rgb(c));
                }
            }
        }
    };
    let b = found.face_box;
    for t in 0..200 {
        let f = t as f32 / 199.0;
        for p in [
            glam::Vec2::new(b.min.x + f * b.width(), b.min.y),
            glam::Vec2::new(b.min.x + f * b.width(), b.max.y),
            glam::Vec2::new(b.min.x, b.min.y + f * b.height()),
            glam::Vec2::new(b.max.x, b.min.y + f * b.height()),
        ] {
            dot(p, [255, 220, 0], 0);
        }
    }
    for p in &found.landmarks.points {
        dot(p.truncate(), [255, 0, 0], 1);
    }
    use mien_photo::landmarks::index as ix;
    for i in [
        ix::EYE_OUTER_IMAGE_LEFT,
        ix::EYE_OUTER_IMAGE_RIGHT,
        ix::NOSE_TIP,
        ix::MOUTH_CORNER_IMAGE_LEFT,
        ix::MOUTH_CORNER_IMAGE_RIGHT,
        ix::CHIN,
        ix::FOREHEAD,
    ] {
        dot(found.landmarks.points[i].truncate(), [0, 255, 0], 3);
    }
    let dir = PathBuf::from(dir);
    let _ = std::fs::create_dir_all(&dir);
    out.save(dir.join(format!("{name}.png")))
        .expect("write overlay");
}

/// `p` turned by `angle` radians about `centre` (y down: positive is clockwise on screen).
pub fn turn(p: glam::Vec2, centre: glam::Vec2, angle: f32) -> glam::Vec2 {
    let (c, s) = (angle.cos(), angle.sin());
    let d = p - centre;
    centre + glam::Vec2::new(c * d.x - s * d.y, s * d.x + c * d.y)
}

/// `img` turned by `angle` about its centre (bilinear, `fill` outside): the pixel at `p`
/// moves to `turn(p, centre, angle)`.
pub fn rotated(img: &RgbImage, angle: f32, fill: u8) -> RgbImage {
    let (w, h) = img.dimensions();
    let centre = glam::Vec2::new(w as f32, h as f32) * 0.5;
    RgbImage::from_fn(w, h, |x, y| {
        let q = glam::Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
        let p = turn(q, centre, -angle) - glam::Vec2::splat(0.5);
        if p.x < 0.0 || p.y < 0.0 || p.x > (w - 1) as f32 || p.y > (h - 1) as f32 {
            return image::Rgb([fill; 3]);
        }
        let (x0, y0) = (p.x.floor() as u32, p.y.floor() as u32);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = (p.x - x0 as f32, p.y - y0 as f32);
        let mut out = [0u8; 3];
        for (c, o) in out.iter_mut().enumerate() {
            let v = |x: u32, y: u32| f32::from(img.get_pixel(x, y)[c]);
            let top = v(x0, y0) * (1.0 - fx) + v(x1, y0) * fx;
            let bottom = v(x0, y1) * (1.0 - fx) + v(x1, y1) * fx;
            *o = (top * (1.0 - fy) + bottom * fy).round() as u8;
        }
        image::Rgb(out)
    })
}

/// The shipped `ict-mae` bundle with its native multilinear decoder (no ONNX Runtime).
pub fn ict_mae_native() -> mien_model::Bundle {
    let dir = mien_tests::repo_root().join("assets/models/ict-mae");
    mien_model::Bundle::open_with(
        &dir,
        &mien_model::BundleOptions {
            onnx_runtime: false,
            load_encoder: false,
            ..Default::default()
        },
    )
    .expect("open ict-mae (native decoder)")
}
