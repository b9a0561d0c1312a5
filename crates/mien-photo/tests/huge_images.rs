//! Images whose header promises more pixels than the limits allow must fail at once
//! with `TooLarge`, before any pixel buffer is allocated. A counting global allocator
//! records the largest single allocation made while decoding.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use mien_photo::{InputOptions, PhotoError, decode_image};

struct Counting;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// The tests of this file measure one global peak: run them one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let crc = crc32(&out[start..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

/// A PNG whose IHDR says `w × h` (8-bit, colour type `color`) with a tiny valid zlib
/// body (one stored block of a few zero bytes): a few dozen bytes in all.
fn png_header_only(w: u32, h: u32, bit_depth: u8, color: u8) -> Vec<u8> {
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[bit_depth, color, 0, 0, 0]);
    chunk(&mut out, b"IHDR", &ihdr);
    // zlib: header 78 01, stored final block of 5 zero bytes, Adler-32 of them.
    let body = [
        0x78, 0x01, 0x01, 0x05, 0x00, 0xFA, 0xFF, 0, 0, 0, 0, 0, 0x00, 0x05, 0x00, 0x01,
    ];
    chunk(&mut out, b"IDAT", &body);
    chunk(&mut out, b"IEND", &[]);
    out
}

fn check_too_large(bytes: &[u8], w: u32, h: u32) {
    let _guard = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    LARGEST.store(0, Ordering::Relaxed);
    let t = Instant::now();
    let err = decode_image(bytes, "huge.png", &InputOptions::default()).unwrap_err();
    let elapsed = t.elapsed();
    let largest = LARGEST.load(Ordering::Relaxed);
    match &err {
        PhotoError::TooLarge {
            width,
            height,
            limit,
            ..
        } => assert_eq!((*width, *height, *limit), (w, h, 16384), "{err}"),
        other => panic!("expected TooLarge, got {other:?}"),
    }
    assert!(err.to_string().contains(&format!("{w} × {h}")), "{err}");
    assert!(elapsed.as_millis() < 500, "took {elapsed:?}");
    assert!(largest < 8 << 20, "largest allocation {largest} bytes");
}

#[test]
fn a_20000_square_png_fails_fast_without_allocating() {
    let png = png_header_only(20000, 20000, 8, 2);
    assert!(png.len() < 100);
    check_too_large(&png, 20000, 20000);
}

#[test]
fn one_long_side_is_enough_to_refuse() {
    check_too_large(&png_header_only(100, 40000, 8, 0), 100, 40000);
}

#[test]
fn within_the_side_limit_but_over_the_memory_limit() {
    // 16000 × 16000 RGBA, 16 bits: 2 GB decoded, over the 512 MiB limit.
    check_too_large(&png_header_only(16000, 16000, 16, 6), 16000, 16000);
}
