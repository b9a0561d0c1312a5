//! Time of one eq. 4.8 solve ([`NormalRefinement::solve`]: numeric sparse Cholesky and
//! two triangular solves, one core) on the shipped template (9409 vertices, 18 461
//! triangles) and on the procedural `face_like(96)` (9409 vertices, 18 432 triangles).
//! Target: ≤ 15 ms per solve in release. Also times the constructor (Laplacian, AMD
//! ordering, symbolic factorisation), paid once per template.
//!
//! Two measurements: `normal_refinement/…` is criterion's wall time;
//! `normal_refinement_cpu/…` is the benchmark thread's own CPU time (Linux
//! `/proc/thread-self/schedstat`, skipped elsewhere), which stays meaningful on a shared,
//! overloaded machine where the wall time mostly measures the queue.
//!
//! Run: `cargo bench -p mien-register --bench normal_refinement`.

use std::hint::black_box;
use std::path::Path;

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec3;
use mien_mesh::{LoadOptions, load_mesh, procedural::face_like};
use mien_register::normal_refinement::NormalRefinement;

fn template() -> Option<(String, Vec<Vec3>, Vec<[u32; 3]>)> {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/models/ict-mae/template.obj");
    let loaded = load_mesh(&path, &LoadOptions::default()).ok()?;
    Some((
        "template".into(),
        loaded.mesh.positions,
        loaded.mesh.triangles,
    ))
}

fn procedural() -> (String, Vec<Vec3>, Vec<[u32; 3]>) {
    let m = face_like(96);
    ("face_like_96".into(), m.positions, m.triangles)
}

/// Plausible inputs: a smooth offset with noise, a fifth of the vertices rejected.
fn inputs(positions: &[Vec3]) -> (Vec<f32>, Vec<f32>) {
    let mut s = 0x2545_F491_4F6C_DD1D_u64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f32 / (1u64 << 53) as f32
    };
    let mut r = Vec::with_capacity(positions.len());
    let mut w = Vec::with_capacity(positions.len());
    for p in positions {
        r.push((p.x / 30.0).sin() + 0.5 * (p.y / 25.0).cos() + 0.3 * (next() - 0.5));
        w.push(if next() < 0.2 { 0.0 } else { next() });
    }
    (r, w)
}

/// Nanoseconds this thread has run on a CPU (`None` where the kernel does not say).
fn thread_cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// Criterion measurement of the thread's CPU time, in ns.
struct ThreadCpu;

impl Measurement for ThreadCpu {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        thread_cpu_ns().unwrap_or(0)
    }
    fn end(&self, start: u64) -> u64 {
        thread_cpu_ns().unwrap_or(0).saturating_sub(start)
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, value: &u64) -> f64 {
        *value as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &CpuFormatter
    }
}

struct CpuFormatter;

impl ValueFormatter for CpuFormatter {
    fn scale_values(&self, typical_ns: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if typical_ns < 1e3 {
            (1.0, "ns cpu")
        } else if typical_ns < 1e6 {
            (1e-3, "µs cpu")
        } else if typical_ns < 1e9 {
            (1e-6, "ms cpu")
        } else {
            (1e-9, "s cpu")
        };
        for v in values {
            *v *= factor;
        }
        unit
    }
    fn scale_throughputs(&self, _: f64, t: &Throughput, values: &mut [f64]) -> &'static str {
        let n = match *t {
            Throughput::Elements(e) | Throughput::ElementsAndBytes { elements: e, .. } => e,
            Throughput::Bytes(b) | Throughput::BytesDecimal(b) => b,
            Throughput::Bits(b) => b,
        } as f64;
        for v in values {
            *v = n * 1e9 / *v;
        }
        "per cpu s"
    }
    fn scale_for_machines(&self, _: &mut [f64]) -> &'static str {
        "ns"
    }
}

fn bench_wall(c: &mut Criterion) {
    bench(c, "normal_refinement");
}

fn bench_cpu(c: &mut Criterion<ThreadCpu>) {
    if thread_cpu_ns().is_none() {
        eprintln!("no /proc/thread-self/schedstat: skipping the CPU-time group");
        return;
    }
    bench(c, "normal_refinement_cpu");
}

fn bench<M: Measurement>(c: &mut Criterion<M>, group_name: &str) {
    let mut meshes = vec![procedural()];
    match template() {
        Some(t) => meshes.insert(0, t),
        None => eprintln!("template.obj not found: benchmarking the procedural mesh only"),
    }
    let mut group = c.benchmark_group(group_name);
    for (name, positions, triangles) in &meshes {
        let Ok(mut nr) = NormalRefinement::new(positions, triangles) else {
            eprintln!("{name}: cannot build the refinement");
            continue;
        };
        eprintln!(
            "{name}: {} vertices, {} triangles, Cholesky factor {} non-zeros",
            positions.len(),
            triangles.len(),
            nr.factor_nnz()
        );
        let (r, w) = inputs(positions);
        let mut out = vec![0.0_f32; positions.len()];
        group.bench_function(format!("solve/{name}"), |b| {
            b.iter(|| {
                let _ = nr.solve(black_box(&r), black_box(&w), 0.9, 1.0, &mut out);
                black_box(&out);
            })
        });
    }
    group.sample_size(10);
    for (name, positions, triangles) in &meshes {
        group.bench_function(format!("new/{name}"), |b| {
            b.iter(|| black_box(NormalRefinement::new(black_box(positions), triangles).ok()))
        });
    }
    group.finish();
}

criterion_group!(wall, bench_wall);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(ThreadCpu);
    targets = bench_cpu
}
criterion_main!(wall, cpu);
