//! Ray-traced ground truth throughput on a ~1M-triangle closed torus: BVH build time,
//! occlusion rays per second (shadow rays from surface points to a point light), closest-hit
//! rays per second, and a small single-threaded shadow image.
//!
//! `cargo bench --bench truth -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::camera::rh::{proj, view};
use glam::{Vec3, Vec3A};
use obvhs::BvhBuildParams;
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::ray::Ray;
use obvhs::triangle::Triangle;
use shadow_volume::mesh::shapes;
use shadow_volume::verify::truth::{DepthRange, RayScene, TruthParams, shadow_truth_with_threads};

const RAYS: usize = 20_000;

/// Deterministic pseudo-random sequence (SplitMix64) for picking triangles.
fn picks(count: usize, bound: usize) -> Vec<usize> {
    let mut state = 0x1234_5678_u64;
    (0..count)
        .map(|_| {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) % bound as u64) as usize
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let mesh = shapes::large_torus(1_000_000);
    let (positions, triangles) = (mesh.positions(), mesh.triangles());

    let mut group = c.benchmark_group("truth_build");
    group.sample_size(10);
    group.throughput(Throughput::Elements(triangles.len() as u64));
    group.bench_function("bvh_build_1m", |b| b.iter(|| RayScene::new(black_box(positions), black_box(triangles))));
    group.finish();

    let scene = RayScene::new(positions, triangles).expect("valid mesh");
    let eps = scene.offset();
    // Shadow rays as `shadow_truth` casts them: from just off random triangle centroids,
    // on the outer side, to a point light above the torus. About half are blocked.
    let light = Vec3::new(0.5, 4.0, 0.3);
    let shadow_rays: Vec<(Vec3, Vec3)> = picks(RAYS, triangles.len())
        .into_iter()
        .map(|t| {
            let [a, b, c] = scene.triangle(t as u32).unwrap();
            let n = scene.normal(t as u32).unwrap_or(Vec3::Y);
            let start = (a + b + c) / 3.0 + n * eps;
            (start, light - start)
        })
        .collect();
    let blocked = shadow_rays.iter().filter(|(o, d)| scene.occluded(*o, *d, 0.0, 1.0)).count();
    eprintln!("{} triangles; {blocked} of {RAYS} random shadow rays blocked", triangles.len());

    // Shadow rays in scanline order from the visible points of a 320x240 view: the coherent
    // workload `shadow_truth` produces.
    let eye = Vec3::new(6.0, 5.0, 7.0);
    let projection = proj::directx::perspective_infinite_reverse(0.9, 4.0 / 3.0, 0.1);
    let camera = |width, height| TruthParams {
        inverse_view_projection: (projection * view::look_at_mat4(eye, Vec3::ZERO, Vec3::Y)).inverse(),
        depth_range: DepthRange::ZeroToOne,
        width,
        height,
        light: light.extend(1.0),
    };
    let view_image = shadow_truth_with_threads(&scene, &camera(320, 240), 2).expect("valid params");
    let coherent: Vec<(Vec3, Vec3)> = view_image
        .pixels()
        .iter()
        .filter(|p| p.covered && !p.back_facing_light)
        .map(|p| {
            let start = p.position + p.normal * eps;
            (start, light - start)
        })
        .collect();

    let mut group = c.benchmark_group("truth_rays");
    group.throughput(Throughput::Elements(coherent.len() as u64));
    group.bench_function("occlusion_coherent_1m", |b| {
        b.iter(|| coherent.iter().filter(|(o, d)| scene.occluded(*o, *d, 0.0, 1.0)).count())
    });
    group.throughput(Throughput::Elements(RAYS as u64));
    group.bench_function("occlusion_1m", |b| {
        b.iter(|| shadow_rays.iter().filter(|(o, d)| scene.occluded(*o, *d, 0.0, 1.0)).count())
    });
    // Closest hit from outside towards the same points (primary-ray-like).
    let primary: Vec<Vec3> = shadow_rays.iter().map(|(o, _)| *o - eye).collect();
    group.bench_function("first_hit_1m", |b| {
        b.iter(|| primary.iter().filter(|d| scene.first_hit(eye, **d, 2.0).is_some()).count())
    });
    // Peer: obvhs's own (non-watertight) triangle test on its own unpadded BVH, same rays.
    let tris: Vec<Triangle> = triangles
        .iter()
        .map(|t| {
            let [v0, v1, v2] = t.map(|i| Vec3A::from(positions[i as usize]));
            Triangle { v0, v1, v2 }
        })
        .collect();
    let peer = build_cwbvh_from_tris(&tris, BvhBuildParams::medium_build(), &mut Duration::default());
    let peer_rays: Vec<Ray> =
        shadow_rays.iter().map(|(o, d)| Ray::new(Vec3A::from(*o), Vec3A::from(*d), 0.0, 1.0)).collect();
    group.bench_function("obvhs_builtin_occlusion_1m", |b| {
        b.iter(|| {
            peer_rays
                .iter()
                .filter(|r| {
                    !peer.ray_traverse_miss(**r, |ray, id| tris[peer.primitive_indices[id] as usize].intersect(ray))
                })
                .count()
        })
    });
    group.finish();

    let (width, height) = (160, 120);
    let params = camera(width, height);
    let mut group = c.benchmark_group("truth_image");
    group.throughput(Throughput::Elements(u64::from(width * height)));
    group.bench_function("shadow_truth_160x120_1thread", |b| {
        b.iter(|| shadow_truth_with_threads(&scene, black_box(&params), 1).expect("valid params"))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
