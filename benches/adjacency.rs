//! Preparation (`ShadowCaster::new`: reorder, topology, planes, clusters) and its stages, on the
//! real scans and the procedural meshes of `scans::all()`, side by side with meshoptimizer's
//! `generate_adjacency_indices` on the same mesh, one thread, ns per triangle. Also parry3d's
//! half-edge topology on the smooth torus, and welding.
//!
//! `previous reorder` is the face-only Morton reorder that preparation used before vertices
//! were renumbered (a comparison sort of 63-bit codes), kept here for the before/after figure.
//! Face planes and clusters have no public entry point: their share is `ShadowCaster::new`
//! minus the reorder and the topology.

mod common;

use std::time::Duration;

use common::scans::{self, Kind};
use criterion::{Criterion, criterion_group};
use shadow_volume::ShadowCaster;
use shadow_volume::glam::Vec3;
use shadow_volume::mesh::weld::{Weld, weld};
use shadow_volume::mesh::{Mesh, reorder, shapes};
use shadow_volume::topology::Topology;

/// Prints each contender's median, its ns per triangle and its ratio to the first (the peer).
fn print_table(title: &str, triangles: usize, rounds: usize, contenders: &mut [(&str, &mut dyn FnMut())]) {
    let medians = common::interleaved_medians(rounds, contenders);
    println!("\n{title}, {triangles} triangles, 1 thread (medians of {rounds} interleaved rounds)");
    for ((name, _), median) in contenders.iter().zip(&medians) {
        let ns_per_triangle = median.as_secs_f64() * 1e9 / triangles as f64;
        let ratio = median.as_secs_f64() / medians[0].as_secs_f64();
        println!(
            "  {name:<48} {:>9.3} ms {ns_per_triangle:>8.1} ns/tri {ratio:>7.3}x of {}",
            median.as_secs_f64() * 1e3,
            contenders[0].0
        );
    }
}

/// Rounds that keep a mesh's table to a few seconds.
fn rounds_for(triangles: usize) -> usize {
    if triangles > 300_000 { 7 } else { 15 }
}

/// Each stage once per mesh and no table when `SHADOW_VOLUME_PREPARE_ONCE` is set: for a
/// profiler (`valgrind --tool=callgrind`), whose inclusive costs per function then split
/// preparation into its stages beside meshoptimizer's.
fn once_for_profiler() -> bool {
    std::env::var_os("SHADOW_VOLUME_PREPARE_ONCE").is_some()
}

fn preparation(_: &mut Criterion) {
    for bench in scans::all() {
        let mesh = &bench.mesh;
        let triangles = mesh.triangles().len();
        let flat: Vec<u32> = mesh.triangles().iter().flatten().copied().collect();
        let bytes: &[u8] = bytemuck::cast_slice(mesh.positions());
        let adapter = meshopt::VertexDataAdapter::new(bytes, 12, 0).unwrap();
        let reordered = reorder::for_locality(mesh).mesh;
        let previous = previous_reorder(mesh);
        let mut meshopt = || drop(std::hint::black_box(meshopt::generate_adjacency_indices(&flat, &adapter)));
        let mut prepare = || drop(std::hint::black_box(ShadowCaster::new(mesh)));
        let mut reorder_now = || drop(std::hint::black_box(reorder::for_locality(mesh)));
        let mut reorder_before = || drop(std::hint::black_box(previous_reorder(mesh)));
        let mut topology = || drop(std::hint::black_box(Topology::build(&reordered)));
        let mut topology_before = || drop(std::hint::black_box(Topology::build(&previous)));
        if once_for_profiler() {
            for run in [&mut meshopt as &mut dyn FnMut(), &mut prepare, &mut reorder_now, &mut topology] {
                run();
            }
            continue;
        }
        let kind = match bench.kind {
            Kind::RealScan => "real scan",
            Kind::Smooth => "smooth procedural",
            Kind::ScanLike => "scan-like procedural",
        };
        print_table(
            &format!("preparation of {} ({kind})", bench.name),
            triangles,
            rounds_for(triangles),
            &mut [
                ("meshopt generate_adjacency_indices", &mut meshopt),
                ("ShadowCaster::new (all of preparation)", &mut prepare),
                ("  reorder::for_locality", &mut reorder_now),
                ("  Topology::build (reordered mesh)", &mut topology),
                ("  previous reorder (faces only, comparison sort)", &mut reorder_before),
                ("  Topology::build (previous order)", &mut topology_before),
            ],
        );
    }
}

/// The smooth 1M torus under criterion, and parry3d's half-edge topology beside ours.
fn adjacency(c: &mut Criterion) {
    let mesh = shapes::large_torus(scans::procedural_size());
    let flat: Vec<u32> = mesh.triangles().iter().flatten().copied().collect();
    let bytes: &[u8] = bytemuck::cast_slice(mesh.positions());
    let adapter = meshopt::VertexDataAdapter::new(bytes, 12, 0).unwrap();

    let mut group = c.benchmark_group("adjacency_torus");
    group.sample_size(10).measurement_time(Duration::from_secs(5));
    group.bench_function("shadow_volume ShadowCaster::new", |b| b.iter(|| ShadowCaster::new(&mesh)));
    group.bench_function("shadow_volume Topology::build", |b| b.iter(|| Topology::build(&mesh)));
    group.bench_function("meshopt generate_adjacency_indices", |b| {
        b.iter(|| meshopt::generate_adjacency_indices(&flat, &adapter))
    });
    group.finish();

    let parry_vertices: Vec<parry3d::math::Vector> =
        mesh.positions().iter().map(|p| parry3d::math::Vector::new(p.x, p.y, p.z)).collect();
    let mut ours = || drop(std::hint::black_box(Topology::build(&mesh)));
    let mut meshopt = || drop(std::hint::black_box(meshopt::generate_adjacency_indices(&flat, &adapter)));
    let mut parry = || {
        let trimesh = parry3d::shape::TriMesh::with_flags(
            parry_vertices.clone(),
            mesh.triangles().to_vec(),
            parry3d::shape::TriMeshFlags::HALF_EDGE_TOPOLOGY,
        );
        drop(std::hint::black_box(trimesh));
    };
    print_table(
        "adjacency of the smooth torus",
        mesh.triangles().len(),
        5,
        &mut [
            ("meshopt generate_adjacency_indices", &mut meshopt),
            ("shadow_volume Topology::build", &mut ours),
            ("parry3d TriMesh HALF_EDGE_TOPOLOGY (with BVH)", &mut parry),
        ],
    );
}

/// Tolerance weld of a mesh split into per-triangle vertex copies, against meshoptimizer's
/// position remap of the same vertices.
fn welding(_: &mut Criterion) {
    let mesh = shapes::unwelded(&shapes::large_torus(scans::procedural_size()));
    let positions: &[[f32; 3]] = bytemuck::cast_slice(mesh.positions());
    let flat: Vec<u32> = mesh.triangles().iter().flatten().copied().collect();
    let mut ours = || drop(std::hint::black_box(weld(&mesh, Weld::Tolerance(1e-6)).unwrap()));
    let mut exact = || drop(std::hint::black_box(weld(&mesh, Weld::Exact).unwrap()));
    let mut meshopt = || drop(std::hint::black_box(meshopt::generate_vertex_remap(positions, Some(&flat))));
    common::print_ratios(
        &format!("welding {} vertices (per-triangle copies), 1 thread", positions.len()),
        7,
        &mut [
            ("meshopt generate_vertex_remap (positions)", &mut meshopt),
            ("shadow_volume weld Tolerance(1e-6)", &mut ours),
            ("shadow_volume weld Exact", &mut exact),
        ],
    );
}

/// The reorder preparation used before this bench's change, for the before/after figures:
/// faces sorted by 63-bit Morton codes of their centroids with a comparison sort; vertices
/// keep the input's numbering.
fn previous_reorder(mesh: &Mesh) -> Mesh {
    let bounds = mesh.bounds();
    let extent = bounds.size().max_element().max(f32::MIN_POSITIVE);
    let positions = mesh.positions();
    let spread = |mut x: u64| {
        x &= 0x1f_ffff;
        x = (x | x << 32) & 0x1f00000000ffff;
        x = (x | x << 16) & 0x1f0000ff0000ff;
        x = (x | x << 8) & 0x100f00f00f00f00f;
        x = (x | x << 4) & 0x10c30c30c30c30c3;
        (x | x << 2) & 0x1249249249249249
    };
    let mut keyed: Vec<(u64, u32)> = mesh
        .triangles()
        .iter()
        .zip(0u32..)
        .map(|(t, face)| {
            let centroid = t.iter().map(|&i| positions[i as usize]).sum::<Vec3>() / 3.0;
            let q = ((centroid - bounds.min) / extent * 2_097_151.0).clamp(Vec3::ZERO, Vec3::splat(2_097_151.0));
            (spread(q.x as u64) | spread(q.y as u64) << 1 | spread(q.z as u64) << 2, face)
        })
        .collect();
    keyed.sort_by_key(|&(key, _)| key);
    let triangles = keyed.iter().map(|&(_, face)| mesh.triangles()[face as usize]).collect();
    Mesh::new(positions.to_vec(), triangles).unwrap()
}

criterion_group!(benches, preparation, adjacency, welding);

fn main() {
    if once_for_profiler() {
        preparation(&mut Criterion::default());
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
