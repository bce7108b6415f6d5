//! Edge adjacency on a 1M-triangle closed mesh, side by side with meshoptimizer's
//! `generate_adjacency_indices` and parry3d's half-edge topology, one thread.

mod common;

use criterion::{Criterion, criterion_group};
use shadow_volume::mesh::shapes;
use shadow_volume::mesh::weld::{Weld, weld};
use shadow_volume::topology::Topology;

fn adjacency(c: &mut Criterion) {
    let mesh = shapes::large_torus(1_000_000);
    let flat: Vec<u32> = mesh.triangles().iter().flatten().copied().collect();
    let bytes: &[u8] = bytemuck::cast_slice(mesh.positions());
    let adapter = meshopt::VertexDataAdapter::new(bytes, 12, 0).unwrap();

    let mut group = c.benchmark_group("adjacency_1m");
    group.sample_size(10);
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
    common::print_ratios(
        &format!("adjacency, {} triangles, 1 thread", mesh.triangles().len()),
        7,
        &mut [
            ("shadow_volume Topology::build", &mut ours),
            ("meshopt generate_adjacency_indices", &mut meshopt),
            ("parry3d TriMesh HALF_EDGE_TOPOLOGY (with BVH)", &mut parry),
        ],
    );
}

/// Tolerance weld of a mesh split into per-triangle vertex copies, against meshoptimizer's
/// position remap of the same vertices.
fn welding(_: &mut Criterion) {
    let mesh = shapes::unwelded(&shapes::large_torus(1_000_000));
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

criterion_group!(benches, adjacency, welding);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
