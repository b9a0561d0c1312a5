//! The hot paths allocate nothing (native decoder, heightmap) or almost nothing (ONNX
//! Runtime decoder: ort's per-run bookkeeping), counted with a global allocator.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

struct Counting;

static COUNT: AtomicUsize = AtomicUsize::new(0);
static ON: AtomicBool = AtomicBool::new(false);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ON.load(Ordering::Relaxed) {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if ON.load(Ordering::Relaxed) {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Rust-heap allocations made by `f` (this test binary runs one test at a time through a
/// lock, so other tests do not interfere). ONNX Runtime's own C++ allocations are not seen.
fn allocations(f: impl FnOnce()) -> usize {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _g = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    COUNT.store(0, Ordering::SeqCst);
    ON.store(true, Ordering::SeqCst);
    f();
    ON.store(false, Ordering::SeqCst);
    COUNT.load(Ordering::SeqCst)
}

#[test]
fn native_decode_and_heightmap_do_not_allocate() {
    let mut b = mien_model::Bundle::open_with(
        common::tiny_bundle(),
        &mien_model::BundleOptions {
            onnx_runtime: false,
            ..Default::default()
        },
    )
    .unwrap();
    let codes = b.mean_codes();
    let spec = b.heightmap_spec().unwrap();
    let triangles = b.template().triangles.clone();
    let positions = b.template().positions.clone();
    let mut x = vec![0.0f32; 150];
    let mut hm = vec![0.0f32; spec.pixel_count()];
    let native = b.native_mut().unwrap();
    native.decode_into(&codes, &mut x).unwrap();
    let n = allocations(|| {
        for _ in 0..10 {
            native.decode_into(&codes, &mut x).unwrap();
        }
    });
    assert_eq!(n, 0, "native decode allocated {n} times");
    let n = allocations(|| {
        mien_mesh::heightmap::render_heightmap(&positions, &triangles, &spec, &mut hm).unwrap()
    });
    assert_eq!(n, 0, "heightmap allocated {n} times");
}

#[test]
fn native_decode_at_ict_size_does_not_allocate() {
    // 9409 vertices, rank 256, 65 x 20: the product runs through faer's large-size path.
    let (three_n, rank, di, dj) = (3 * 9409, 256, 65, 20);
    let det = |k: usize| ((k.wrapping_mul(2654435761) % 1000) as f32 / 1024.0) - 0.5;
    let mean: Vec<f32> = (0..three_n).map(det).collect();
    let basis: Vec<f32> = (0..three_n * rank).map(|k| det(k + 7)).collect();
    let core: Vec<f32> = (0..rank * di * dj).map(|k| det(k + 13)).collect();
    let mut m = mien_model::NativeMultilinear::new(mean, basis, core, rank, [di, dj]).unwrap();
    println!(
        "ICT-size native decoder, float16 basis: {}",
        m.has_compact_basis()
    );
    let (w_id, w_exp) = (vec![0.1f32; di], vec![-0.2f32; dj]);
    let mut x = vec![0.0f32; three_n];
    m.decode_slices(&w_id, &w_exp, &mut x).unwrap();
    let n = allocations(|| m.decode_slices(&w_id, &w_exp, &mut x).unwrap());
    assert_eq!(n, 0, "native decode at ICT size allocated {n} times");
}

#[test]
fn ort_decode_and_encode_allocate_only_ort_bookkeeping() {
    let mut b = mien_model::Bundle::open(common::tiny_bundle()).unwrap();
    let codes = b.mean_codes();
    let mut x = vec![0.0f32; 150];
    let decoder = b.decoder_mut().unwrap();
    decoder.decode_into(&codes, &mut x).unwrap();
    let runs = 10;
    let n = allocations(|| {
        for _ in 0..runs {
            decoder.decode_into(&codes, &mut x).unwrap();
        }
    });
    let per_run = n as f64 / runs as f64;
    println!(
        "ort decode_into: {per_run} Rust allocations per run (ort's SessionOutputs bookkeeping)"
    );
    assert!(per_run <= 4.0, "{per_run} allocations per run");

    let heightmap = vec![0.5f32; 256];
    let mut codes = b.mean_codes();
    let encoder = b.encoder_mut().unwrap();
    encoder.encode_into(&heightmap, &mut codes).unwrap();
    let n = allocations(|| {
        for _ in 0..runs {
            encoder.encode_into(&heightmap, &mut codes).unwrap();
        }
    });
    let per_run = n as f64 / runs as f64;
    println!("ort encode_into: {per_run} Rust allocations per run");
    assert!(per_run <= 4.0, "{per_run} allocations per run");
}
