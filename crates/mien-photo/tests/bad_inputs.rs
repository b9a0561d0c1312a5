//! Every kind of file a person may drag in that is not a clean 8-bit RGB photo: each one
//! either decodes to the expected upright RGB image or fails with the expected typed
//! error (no panic). No model needed.

mod support;

use image::{DynamicImage, GrayImage, ImageBuffer, ImageFormat, Luma, Rgb, Rgba};
use mien_photo::{InputOptions, PhotoError, decode_image, load_image};
use support::{encode, fixture, pattern};

fn decode(bytes: &[u8]) -> Result<mien_photo::PhotoImage, PhotoError> {
    decode_image(bytes, "test.img", &InputOptions::default())
}

#[test]
fn a_text_file_is_not_an_image() {
    let dir = mien_tests::scratch!("text");
    let path = dir.join("notes.png");
    std::fs::write(&path, "these are my notes, not a photo\n").unwrap();
    let err = load_image(&path, &InputOptions::default()).unwrap_err();
    assert!(matches!(err, PhotoError::NotAnImage { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(
        msg.contains("notes.png") && msg.contains("PNG or JPEG"),
        "{msg}"
    );
}

#[test]
fn an_empty_file_is_not_an_image() {
    let err = decode(&[]).unwrap_err();
    assert!(matches!(err, PhotoError::NotAnImage { .. }), "{err:?}");
    assert!(err.to_string().contains("empty"), "{err}");
}

#[test]
fn a_missing_file_is_an_io_error() {
    let err = load_image(
        std::path::Path::new("/nonexistent/face.jpg"),
        &InputOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(err, PhotoError::Io { .. }), "{err:?}");
}

#[test]
fn truncated_png_is_corrupt() {
    let png = encode(
        &DynamicImage::ImageRgb8(pattern(200, 150)),
        ImageFormat::Png,
    );
    for keep in [png.len() / 2, 40] {
        let err = decode(&png[..keep]).unwrap_err();
        assert!(
            matches!(err, PhotoError::Corrupt { .. }),
            "{keep} bytes: {err:?}"
        );
        assert!(err.to_string().contains("truncated or corrupt"), "{err}");
    }
}

#[test]
fn truncated_jpeg_is_corrupt() {
    let jpg = encode(
        &DynamicImage::ImageRgb8(pattern(200, 150)),
        ImageFormat::Jpeg,
    );
    // Cut inside the header (the decoder cannot know the size) and inside the scan data.
    for keep in [30, jpg.len() / 2] {
        match decode(&jpg[..keep]) {
            Err(PhotoError::Corrupt { .. }) => {}
            Err(other) => panic!(
                "{keep} of {} bytes: expected Corrupt, got {other:?}",
                jpg.len()
            ),
            Ok(p) => panic!(
                "{keep} of {} bytes: expected Corrupt, got a {}×{} image",
                jpg.len(),
                p.width(),
                p.height()
            ),
        }
    }
}

#[test]
fn a_jpeg_with_bytes_after_its_end_is_accepted() {
    let mut jpg = encode(&DynamicImage::ImageRgb8(pattern(64, 64)), ImageFormat::Jpeg);
    jpg.extend_from_slice(b"trailing junk some cameras append");
    assert_eq!(decode(&jpg).unwrap().width(), 64);
}

#[test]
fn one_pixel_and_tiny_images_are_too_small() {
    for (w, h) in [(1, 1), (31, 200), (200, 20)] {
        let png = encode(&DynamicImage::ImageRgb8(pattern(w, h)), ImageFormat::Png);
        let err = decode(&png).unwrap_err();
        match &err {
            PhotoError::TooSmall {
                width, height, min, ..
            } => assert_eq!((*width, *height, *min), (w, h, 32)),
            other => panic!("{w}×{h}: {other:?}"),
        }
        assert!(err.to_string().contains("at least 32 pixels"), "{err}");
    }
    // 32 × 32 is accepted.
    let png = encode(&DynamicImage::ImageRgb8(pattern(32, 32)), ImageFormat::Png);
    assert_eq!(decode(&png).unwrap().width(), 32);
}

#[test]
fn sixteen_bit_png_scales_to_eight_bits() {
    let img: ImageBuffer<Rgb<u16>, Vec<u16>> =
        ImageBuffer::from_fn(64, 48, |x, _| Rgb([65535, (x * 1000) as u16, 0]));
    let png = encode(&DynamicImage::ImageRgb16(img), ImageFormat::Png);
    let photo = decode(&png).unwrap();
    assert_eq!(photo.color, "Rgb16");
    assert_eq!((photo.width(), photo.height()), (64, 48));
    let p = photo.rgb.get_pixel(60, 10);
    assert_eq!(p[0], 255);
    assert_eq!(
        p[1],
        ((60u32 * 1000) as f32 / 65535.0 * 255.0).round() as u8
    );
    assert_eq!(p[2], 0);
}

#[test]
fn grey_images_become_rgb() {
    let grey = GrayImage::from_fn(40, 40, |x, _| Luma([(x * 6) as u8]));
    let png = encode(&DynamicImage::ImageLuma8(grey), ImageFormat::Png);
    let photo = decode(&png).unwrap();
    assert_eq!(photo.color, "L8");
    assert_eq!(photo.rgb.get_pixel(10, 5).0, [60, 60, 60]);
    let g16: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_pixel(40, 40, Luma([65535]));
    let png = encode(&DynamicImage::ImageLuma16(g16), ImageFormat::Png);
    assert_eq!(decode(&png).unwrap().rgb.get_pixel(3, 3).0, [255, 255, 255]);
}

#[test]
fn rgba_png_is_composited_on_grey() {
    let img: ImageBuffer<Rgba<u8>, Vec<u8>> = ImageBuffer::from_fn(40, 40, |x, _| {
        if x < 20 {
            Rgba([255, 0, 0, 255]) // opaque red
        } else {
            Rgba([255, 0, 0, 0]) // fully transparent
        }
    });
    let png = encode(&DynamicImage::ImageRgba8(img), ImageFormat::Png);
    let photo = decode(&png).unwrap();
    assert!(photo.had_alpha);
    assert_eq!(photo.rgb.get_pixel(5, 5).0, [255, 0, 0]);
    assert_eq!(photo.rgb.get_pixel(30, 5).0, [128, 128, 128]);
    // Half transparent: halfway to grey.
    let half: ImageBuffer<Rgba<u16>, Vec<u16>> =
        ImageBuffer::from_pixel(40, 40, Rgba([65535, 65535, 65535, 32896]));
    let png = encode(&DynamicImage::ImageRgba16(half), ImageFormat::Png);
    let p = decode(&png).unwrap().rgb.get_pixel(1, 1).0;
    assert!(p.iter().all(|&v| (190..=193).contains(&v)), "{p:?}");
}

#[test]
fn cmyk_jpeg_decodes_to_rgb() {
    // Written by Pillow 13 as an Adobe (inverted) CMYK JPEG: left half C0 M255 Y255 K0
    // (red), right half C255 M255 Y0 K0 (blue). See tests/fixtures/README.md.
    let photo = load_image(
        &fixture("cmyk_red_blue_64x48.jpg"),
        &InputOptions::default(),
    )
    .unwrap();
    assert_eq!((photo.width(), photo.height()), (64, 48));
    let left = photo.rgb.get_pixel(8, 24).0;
    let right = photo.rgb.get_pixel(56, 24).0;
    assert!(
        left[0] > 200 && left[1] < 60 && left[2] < 60,
        "left {left:?}"
    );
    assert!(
        right[2] > 200 && right[0] < 60 && right[1] < 60,
        "right {right:?}"
    );
}

#[test]
fn exif_orientation_6_is_applied() {
    // Stored 64 × 40, left half red, right half blue, EXIF orientation 6 ("rotate 90°
    // clockwise to display"): upright it is 40 × 64, red on top, blue below.
    let photo = load_image(
        &fixture("exif_orientation6_64x40.jpg"),
        &InputOptions::default(),
    )
    .unwrap();
    assert_eq!(photo.stored_size, (64, 40));
    assert_eq!((photo.width(), photo.height()), (40, 64));
    assert_eq!(photo.orientation, image::metadata::Orientation::Rotate90);
    let top = photo.rgb.get_pixel(20, 8).0;
    let bottom = photo.rgb.get_pixel(20, 56).0;
    assert!(top[0] > 180 && top[2] < 80, "top {top:?}");
    assert!(bottom[2] > 180 && bottom[0] < 80, "bottom {bottom:?}");
}

#[test]
fn a_plain_jpeg_keeps_its_size_and_colour() {
    let jpg = encode(
        &DynamicImage::ImageRgb8(pattern(120, 80)),
        ImageFormat::Jpeg,
    );
    let photo = decode(&jpg).unwrap();
    assert_eq!(photo.format, "Jpeg");
    assert_eq!((photo.width(), photo.height()), (120, 80));
    assert_eq!(
        photo.orientation,
        image::metadata::Orientation::NoTransforms
    );
    let p = photo.rgb.get_pixel(60, 40).0;
    assert!(
        (i32::from(p[0]) - 127).abs() < 8 && (i32::from(p[1]) - 127).abs() < 8,
        "{p:?}"
    );
}
