//! Batch-1 evaluation speed: codes → vertices (ONNX Runtime and native) and heightmap →
//! codes, plus the heightmap rasterizer that feeds the encoder.
//!
//! ```text
//! cargo bench -p mien-model --bench decode
//! MIEN_BENCH_BUNDLE=/tmp/mien-ict-size cargo bench -p mien-model --bench decode
//! ```
//!
//! Bundle: `MIEN_BENCH_BUNDLE` if set, else `assets/models/ict-mae` if present, else the
//! tiny test bundle (printed at start; tiny-bundle numbers say nothing about real models).

use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use mien_mesh::heightmap::render_heightmap;
use mien_model::{Bundle, BundleOptions, RandomOptions, SessionOptions};

fn bundle_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("MIEN_BENCH_BUNDLE") {
        return PathBuf::from(dir);
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let ict = root.join("../../assets/models/ict-mae");
    if ict.join("manifest.json").is_file() {
        return ict;
    }
    eprintln!(
        "NOTE: assets/models/ict-mae is absent; benchmarking the tiny test bundle (50 vertices)"
    );
    root.join("tests/fixtures/tiny-bundle")
}

fn open(dir: &PathBuf, intra_threads: usize) -> Bundle {
    let options = BundleOptions {
        session: SessionOptions {
            intra_threads,
            ..Default::default()
        },
        ..Default::default()
    };
    match Bundle::open_with(dir, &options) {
        Ok(b) => b,
        Err(e) => panic!("cannot open {}: {e}", dir.display()),
    }
}

/// Times `calls` single calls of `f` and prints min / median / p90 per call. Criterion
/// reports means over batches, which on a shared, loaded machine include every
/// preemption; the per-call median is the figure that says what one call costs.
fn per_call(name: &str, calls: usize, mut f: impl FnMut()) {
    for _ in 0..calls / 10 {
        f();
    }
    let mut t: Vec<f64> = (0..calls)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    eprintln!(
        "per-call {name:<32} min {:.3} ms  median {:.3} ms  p90 {:.3} ms  ({calls} calls)",
        t[0],
        t[calls / 2],
        t[calls * 9 / 10]
    );
}

fn benches(c: &mut Criterion) {
    let dir = bundle_dir();
    let mut bundle = open(&dir, 1);
    let n = bundle.vertex_count();
    let native = bundle.native().map(|m| {
        (
            m.rank(),
            m.dims(),
            if m.has_compact_basis() {
                "f16 basis"
            } else {
                "f32 basis"
            },
        )
    });
    eprintln!(
        "bundle {} ({}): {n} vertices, factors {:?}, native {:?}",
        bundle.manifest().id,
        dir.display(),
        bundle
            .code_space()
            .factors()
            .iter()
            .map(|f| (f.name.clone(), f.dim()))
            .collect::<Vec<_>>(),
        native
    );
    let space = bundle.code_space().clone();
    let codes: Vec<_> = (0..16)
        .map(|seed| {
            space.random(&RandomOptions {
                seed,
                ..Default::default()
            })
        })
        .collect();
    let mut out = vec![0.0f32; 3 * n];

    let calls = 2000;
    let mut k = 0usize;
    if let Some(decoder) = bundle.decoder_mut() {
        per_call("codes_to_vertices/ort_intra1", calls, || {
            k = (k + 1) % codes.len();
            decoder
                .decode_into(&codes[k], &mut out)
                .unwrap_or_else(|e| panic!("{e}"));
        });
    }
    if let Some(native) = bundle.native_mut() {
        per_call("codes_to_vertices/native", calls, || {
            k = (k + 1) % codes.len();
            native
                .decode_into(&codes[k], &mut out)
                .unwrap_or_else(|e| panic!("{e}"));
        });
    }

    let mut group = c.benchmark_group("codes_to_vertices");
    if let Some(decoder) = bundle.decoder_mut() {
        group.bench_function("ort_intra1", |b| {
            b.iter(|| {
                k = (k + 1) % codes.len();
                decoder
                    .decode_into(black_box(&codes[k]), &mut out)
                    .unwrap_or_else(|e| panic!("{e}"));
                black_box(&out);
            })
        });
    }
    if let Some(native) = bundle.native_mut() {
        group.bench_function("native", |b| {
            b.iter(|| {
                k = (k + 1) % codes.len();
                native
                    .decode_into(black_box(&codes[k]), &mut out)
                    .unwrap_or_else(|e| panic!("{e}"));
                black_box(&out);
            })
        });
    }
    group.finish();

    if let Some(spec) = bundle.heightmap_spec() {
        bundle
            .decode_into(&space.prior_mean(), &mut out)
            .unwrap_or_else(|e| panic!("{e}"));
        let positions: Vec<glam::Vec3> = out
            .chunks_exact(3)
            .map(|p| glam::Vec3::new(p[0], p[1], p[2]))
            .collect();
        let triangles = bundle.template().triangles.clone();
        let mut hm = vec![0.0f32; spec.pixel_count()];
        per_call(
            &format!("heightmap/render_{0}x{0}", spec.resolution),
            500,
            || {
                render_heightmap(&positions, &triangles, &spec, &mut hm)
                    .unwrap_or_else(|e| panic!("{e}"));
            },
        );
        if let Some(encoder) = bundle.encoder_mut() {
            let mut codes = space.prior_mean();
            per_call("heightmap/ort_encode", 1000, || {
                encoder
                    .encode_into(&hm, &mut codes)
                    .unwrap_or_else(|e| panic!("{e}"));
            });
        }
        let mut group = c.benchmark_group("heightmap");
        group.bench_function(format!("render_{0}x{0}", spec.resolution), |b| {
            b.iter(|| {
                render_heightmap(black_box(&positions), &triangles, &spec, &mut hm)
                    .unwrap_or_else(|e| panic!("{e}"));
                black_box(&hm);
            })
        });
        if let Some(encoder) = bundle.encoder_mut() {
            let mut codes = space.prior_mean();
            group.bench_function("ort_encode", |b| {
                b.iter(|| {
                    encoder
                        .encode_into(black_box(&hm), &mut codes)
                        .unwrap_or_else(|e| panic!("{e}"));
                    black_box(&codes);
                })
            });
        }
        group.finish();
    }
    // Multi-threaded sessions last: their thread pools must not disturb the figures above.
    let mut group = c.benchmark_group("codes_to_vertices");
    let mut k = 0usize;
    for threads in [2usize, 0] {
        let mut other = open(&dir, threads);
        if let Some(decoder) = other.decoder_mut() {
            let name = if threads == 0 {
                "ort_intra_default".to_string()
            } else {
                format!("ort_intra{threads}")
            };
            per_call(&format!("codes_to_vertices/{name}"), calls, || {
                k = (k + 1) % codes.len();
                decoder
                    .decode_into(&codes[k], &mut out)
                    .unwrap_or_else(|e| panic!("{e}"));
            });
            group.bench_function(name, |b| {
                b.iter(|| {
                    k = (k + 1) % codes.len();
                    decoder
                        .decode_into(black_box(&codes[k]), &mut out)
                        .unwrap_or_else(|e| panic!("{e}"));
                    black_box(&out);
                })
            });
        }
    }
    group.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4))
        .sample_size(40)
}

criterion_group! { name = decode; config = config(); targets = benches }
criterion_main!(decode);
