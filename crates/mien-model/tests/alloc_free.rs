//! The hot paths allocate nothing (native decoder, heightmap) or almost nothing (ONNX
//! Runtime decoder: ort's per-run bookkeeping), counted with a global allocator.
//!
//! Only the measuring thread's allocations count: the test harness runs the other tests
//! of this binary on other threads at the same time, and their set-up (opening a bundle,
//! cloning a template) allocates. A process-wide flag let those in, and the count was
//! wrong whenever a set-up overlapped a measurement (CI stop 9: "native decode allocated
//! 6 times"). The native kernels and ort's Rust-side bookkeeping both run on the calling
//! thread, so a thread-local flag sees everything the measured code allocates.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static COUNT: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Const-initialised and without a destructor: reading it never allocates, so the
    // allocator may consult it.
    static ON: Cell<bool> = const { Cell::new(false) };
}

fn count_if_measuring() {
    if ON.try_with(Cell::get).unwrap_or(false) {
        COUNT.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_if_measuring();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_if_measuring();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Rust-heap allocations made by `f` on this thread. Measurements take a lock so that
/// two of them never share `COUNT`; other tests' work on other threads is not counted.
/// ONNX Runtime's own C++ allocations are not seen.
fn allocations(f: impl FnOnce()) -> usize {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _g = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    COUNT.store(0, Ordering::SeqCst);
    ON.with(|on| on.set(true));
    f();
    ON.with(|on| on.set(false));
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
fn native_decode_with_constant_terms_and_a_float16_basis_does_not_allocate() {
    // The ict-linear layout: core [r, 1 + I, 1 + J], U stored as float16.
    let (three_n, rank, di, dj) = (3 * 1000, 96, 65, 53);
    let det = |k: usize| ((k.wrapping_mul(2654435761) % 1000) as f32 / 1024.0) - 0.5;
    let parts = mien_model::NativeParts {
        mean: (0..three_n).map(det).collect(),
        basis: mien_model::BasisValues::F16(
            (0..three_n * rank)
                .map(|k| half::f16::from_f32(det(k + 7)))
                .collect(),
        ),
        core: (0..rank * (1 + di) * (1 + dj))
            .map(|k| det(k + 13))
            .collect(),
        rank,
        dims: [di, dj],
        constant_terms: true,
    };
    let mut m = mien_model::NativeMultilinear::from_parts(parts, &Default::default()).unwrap();
    let (w_id, w_exp) = (vec![0.1f32; di], vec![-0.2f32; dj]);
    let mut x = vec![0.0f32; three_n];
    m.decode_slices(&w_id, &w_exp, &mut x).unwrap();
    let n = allocations(|| m.decode_slices(&w_id, &w_exp, &mut x).unwrap());
    assert_eq!(
        n, 0,
        "native decode with constant terms allocated {n} times"
    );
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

#[test]
fn the_counter_sees_this_threads_allocations_and_not_other_threads() {
    let n = allocations(|| {
        std::hint::black_box(Box::new([0u8; 64]));
    });
    assert_eq!(n, 1, "one Box is one allocation");
    // A second thread allocates all through the measurement: the measured closure waits
    // until it has seen that thread make 100 more allocations.
    let rounds = std::sync::Arc::new(AtomicUsize::new(0));
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let busy = {
        let (rounds, stop) = (rounds.clone(), stop.clone());
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                std::hint::black_box(vec![0u8; 128]);
                rounds.fetch_add(1, Ordering::Relaxed);
            }
        })
    };
    let n = allocations(|| {
        let start = rounds.load(Ordering::Relaxed);
        while rounds.load(Ordering::Relaxed) < start + 100 {
            std::hint::spin_loop();
        }
    });
    stop.store(true, Ordering::Relaxed);
    busy.join().unwrap();
    assert_eq!(n, 0, "another thread's allocations were counted");
}
