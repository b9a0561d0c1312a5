//! Benchmarks of mien-mesh: PLY loading, BVH build + closest-point queries, one ICP
//! iteration. All inputs are generated (procedural face-like surface), no data needed.
//!
//! Run: `cargo bench -p mien-mesh --bench mesh -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use glam::{DQuat, DVec3, Vec3};
use mien_mesh::procedural::face_like;
use mien_mesh::{
    Bvh, IcpOptions, IcpTarget, IcpWorkspace, LoadOptions, PlyWriteOptions, RigidTransform,
    icp_point_to_plane, load_mesh,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn load_ply(c: &mut Criterion) {
    // 224² = 50 176 vertices, 99 458 triangles, binary little-endian with normals + UVs.
    let mesh = face_like(223);
    let dir = std::env::temp_dir().join(format!("mien_mesh_bench_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("mesh_50k.ply");
    mien_mesh::save_ply(&path, &mesh, &PlyWriteOptions::default()).unwrap();
    c.bench_function("load_ply_binary_50k_vertices", |b| {
        b.iter(|| black_box(load_mesh(&path, &LoadOptions::default()).unwrap()))
    });
    std::fs::remove_dir_all(dir).ok();
}

fn bvh_and_queries(c: &mut Criterion) {
    // 2 · 158² = 49 928 triangles.
    let mesh = face_like(158);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let b = mesh.bounds().unwrap();
    let queries: Vec<Vec3> = (0..10_000)
        .map(|_| {
            let t = Vec3::new(rng.random(), rng.random(), rng.random());
            b.min - Vec3::splat(10.0) + t * (b.size() + Vec3::splat(20.0))
        })
        .collect();
    c.bench_function("bvh_build_50k_triangles", |bench| {
        bench.iter(|| black_box(Bvh::build(&mesh.positions, &mesh.triangles).unwrap()))
    });
    let bvh = Bvh::from_mesh(&mesh).unwrap();
    c.bench_function("closest_point_10k_queries_50k_triangles", |bench| {
        bench.iter(|| {
            let mut acc = 0.0f32;
            for &q in &queries {
                acc += bvh.closest_point(q).map_or(0.0, |h| h.distance_sq);
            }
            black_box(acc)
        })
    });
    // Scan-like queries: 10 201 points within ±5 mm of the surface along its normals.
    let near_mesh = face_like(100);
    let near: Vec<Vec3> = near_mesh
        .positions
        .iter()
        .zip(near_mesh.normals.as_ref().unwrap())
        .map(|(&p, &n)| p + n * rng.random_range(-5.0..5.0))
        .collect();
    c.bench_function(
        "closest_point_10k_near_surface_queries_50k_triangles",
        |bench| {
            bench.iter(|| {
                let mut acc = 0.0f32;
                for &q in &near {
                    acc += bvh.closest_point(q).map_or(0.0, |h| h.distance_sq);
                }
                black_box(acc)
            })
        },
    );
    c.bench_function("bvh_build_plus_10k_queries_50k_triangles", |bench| {
        bench.iter(|| {
            let bvh = Bvh::build(&mesh.positions, &mesh.triangles).unwrap();
            let mut acc = 0.0f32;
            for &q in &queries {
                acc += bvh.closest_point(q).map_or(0.0, |h| h.distance_sq);
            }
            black_box(acc)
        })
    });
}

fn icp_iteration(c: &mut Criterion) {
    let target = face_like(158);
    let icp_target = IcpTarget::from_mesh(&target).unwrap();
    // 174² = 30 276 scan points, displaced by 2° and 1.5 mm.
    let motion = RigidTransform::from_rotation_translation(
        DQuat::from_axis_angle(DVec3::new(0.2, 1.0, 0.1).normalize(), 2f64.to_radians()),
        DVec3::new(1.5, 0.0, 0.5),
    );
    let source: Vec<Vec3> = face_like(173)
        .positions
        .iter()
        .map(|&p| motion.apply(p))
        .collect();
    let options = IcpOptions {
        max_iterations: 1,
        point_to_point_iterations: 0,
        ..IcpOptions::default()
    };
    let mut ws = IcpWorkspace::with_capacity(source.len());
    c.bench_function("icp_one_point_to_plane_iteration_30k_points", |bench| {
        bench.iter(|| {
            black_box(
                icp_point_to_plane(
                    &icp_target,
                    &source,
                    None,
                    &RigidTransform::IDENTITY,
                    &options,
                    &mut ws,
                )
                .unwrap(),
            )
        })
    });
}

criterion_group!(benches, load_ply, bvh_and_queries, icp_iteration);
criterion_main!(benches);
