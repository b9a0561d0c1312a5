//! Time per frame of a registration on a ~37k-vertex scan, by stage.
//!
//! The scan is a face of the ict-mae model in a scanner's frame, resampled by midpoint
//! subdivision (37k vertices, 74k triangles) with a ±0.1 mm ripple; the sequence is eight
//! such frames with a changing jaw. Criterion times a whole static registration and a
//! whole 8-frame sequence (per frame = total / 8); the stage breakdown of one run of each
//! is printed from the registration's own `StageTimes`.
//!
//! `ORT_DYLIB_PATH` must point at ONNX Runtime (scripts/setup.sh provides it).
//! Run: `cargo bench -p mien-register --bench register_frame`.

use std::collections::HashMap;
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use glam::{DQuat, DVec3, Vec3};
use mien_mesh::{LengthUnit, RigidTransform, TriangleMesh, UnitSource};
use mien_model::Bundle;
use mien_register::{FrameInput, RegisterOptions, Registrar, Registration, Scan, silent};

fn subdivide(positions: &[Vec3], triangles: &[[u32; 3]]) -> TriangleMesh {
    let mut p = positions.to_vec();
    let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
    let mut out = Vec::with_capacity(triangles.len() * 4);
    let mut midpoint = |a: u32, b: u32, p: &mut Vec<Vec3>| -> u32 {
        *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
            let m = 0.5 * (p[a as usize] + p[b as usize]);
            p.push(m + Vec3::new(0.0, 0.0, 0.1 * (m.x * 1.3 + m.y * 0.7).sin()));
            (p.len() - 1) as u32
        })
    };
    for &[a, b, c] in triangles {
        let (ab, bc, ca) = (
            midpoint(a, b, &mut p),
            midpoint(b, c, &mut p),
            midpoint(c, a, &mut p),
        );
        out.extend_from_slice(&[[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    TriangleMesh {
        positions: p,
        triangles: out,
        ..TriangleMesh::default()
    }
}

fn scan(reg: &Registrar, jaw: f64, t: f64) -> FrameInput {
    let m = reg.model();
    let mut exp = m.exp_mean.clone();
    if let Some(v) = exp.get_mut(26) {
        *v = jaw;
    }
    let x = m.decode(&m.id_mean, &exp);
    let pose = RigidTransform::from_rotation_translation(
        DQuat::from_rotation_z(std::f64::consts::PI) * DQuat::from_rotation_y(0.2 + 0.01 * t),
        DVec3::new(20.0 + t, -400.0, 700.0),
    );
    let moved: Vec<Vec3> = x.iter().map(|p| pose.apply(*p)).collect();
    let mesh = subdivide(&moved, &m.triangles);
    let s = Scan::new(
        format!("frame_{t:04}.ply"),
        mesh,
        LengthUnit::Millimetre,
        UnitSource::Detected,
        vec![],
    )
    .expect("a valid scan");
    FrameInput::Scan(Box::new(s))
}

fn print_stages(what: &str, r: &Registration) {
    let f = r.frames.len() as f64;
    let t = &r.times;
    eprintln!(
        "{what}: per frame {:.1} ms = localize {:.1} + initialize {:.1} + fit {:.1} + refine {:.1} + output {:.1} (stage CPU sums / {} frames)",
        1e3 * t.total() / f,
        1e3 * t.localize / f,
        1e3 * t.initialize / f,
        1e3 * t.fit / f,
        1e3 * t.refine / f,
        1e3 * t.output / f,
        r.frames.len()
    );
}

fn bench(c: &mut Criterion) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/models/ict-mae");
    let bundle = match Bundle::open(&dir) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("register_frame: skipped, ict-mae cannot be opened: {e}");
            return;
        }
    };
    let reg = Registrar::new(bundle).expect("ict-mae registers");
    let single = [scan(&reg, 0.3, 0.0)];
    let sequence: Vec<FrameInput> = (0..8)
        .map(|t| scan(&reg, 0.05 * t as f64, t as f64))
        .collect();
    if let FrameInput::Scan(s) = &single[0] {
        eprintln!(
            "scan: {} vertices, {} triangles",
            s.mesh.positions.len(),
            s.mesh.triangles.len()
        );
    }
    let options = RegisterOptions::default();
    let one = silent(|p| reg.register(&single, &options, p)).expect("registers");
    print_stages("static scan", &one);
    let seq = silent(|p| reg.register(&sequence, &options, p)).expect("registers");
    print_stages("8-frame sequence", &seq);
    let mut g = c.benchmark_group("register");
    g.sample_size(10);
    g.bench_function("static scan (37k vertices)", |b| {
        b.iter(|| silent(|p| reg.register(black_box(&single), &options, p)).expect("registers"))
    });
    g.bench_function("8-frame sequence (37k vertices each)", |b| {
        b.iter(|| silent(|p| reg.register(black_box(&sequence), &options, p)).expect("registers"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
