//! Issue 20: preparation's reorder and topology give exactly what their plain definitions
//! give, order included, so that a faster implementation (another sort, fused passes) is
//! checked record for record: the face and vertex orders of a stable sort by Morton code and
//! of first use, and the topology's records in (smaller vertex, larger vertex, face) order,
//! manifold, then inconsistent, then boundary-like. The other tests compare records as sets.
//! On random soups (boundaries, inconsistent and non-manifold edges, repeated indices, unused
//! vertices, stars of every size), double cones whose apex holds a large star, and scrambled
//! meshes.

use std::collections::BTreeMap;

use glam::Vec3;
use shadow_volume::mesh::{Mesh, reorder, shapes};
use shadow_volume::topology::{Edge, EdgeCounts, NO_FACE, Topology};

#[path = "common/scrambled.rs"]
mod scrambled;
use scrambled::{generator, scrambled};

/// A random triangle soup over `vertex_count` vertices at random positions.
fn soup(vertex_count: u32, faces: usize, seed: u64) -> Mesh {
    let mut next = generator(seed);
    let mut coordinate = || (next() >> 40) as f32 / (1u64 << 24) as f32;
    let positions = (0..vertex_count).map(|_| Vec3::new(coordinate(), coordinate(), coordinate())).collect();
    let mut next = generator(seed ^ 0xabcd);
    let triangles = (0..faces).map(|_| [(); 3].map(|_| (next() % u64::from(vertex_count)) as u32)).collect();
    Mesh::new(positions, triangles).unwrap()
}

/// `spokes` triangles around vertex 0, closed into a double cone (so the apex star holds
/// 2 · spokes half-edges), with its vertex ids reversed so the apex is the smallest id of both.
fn double_cone(spokes: u32) -> Mesh {
    let rim = |k: u32| {
        let angle = k as f32 / spokes as f32 * std::f32::consts::TAU;
        Vec3::new(angle.cos(), 0.0, angle.sin())
    };
    let mut positions = vec![Vec3::Y, -Vec3::Y];
    positions.extend((0..spokes).map(rim));
    let ring = |k: u32| 2 + k % spokes;
    let triangles = (0..spokes).flat_map(|k| [[0, ring(k + 1), ring(k)], [1, ring(k), ring(k + 1)]]).collect();
    Mesh::new(positions, triangles).unwrap()
}

fn meshes() -> Vec<Mesh> {
    let mut meshes = vec![double_cone(5), double_cone(12), double_cone(60), shapes::unit_cube()];
    for (seed, (vertices, faces)) in (1..).zip([(3, 1), (4, 6), (6, 30), (12, 60), (40, 400), (300, 2000)]) {
        meshes.push(soup(vertices, faces, seed));
    }
    let torus = shapes::torus(1.5, 0.5, 48, 24);
    let mut open = torus.triangles().to_vec();
    open.truncate(open.len() - 100); // boundary edges
    open.push(torus.triangles()[7]); // a non-manifold edge (a face twice)
    let open = Mesh::new(torus.positions().to_vec(), open).unwrap();
    meshes.extend([scrambled(&torus, 3), scrambled(&open, 4), scrambled(&shapes::large_torus(20_000), 5)]);
    meshes
}

/// The topology by definition: every half-edge of a face without a repeated index, grouped
/// by (smaller vertex, larger vertex) in increasing order, within an edge by (face,
/// direction); manifold records first, then inconsistent, then boundary-like.
fn reference_topology(triangles: &[[u32; 3]]) -> (Vec<Edge>, EdgeCounts) {
    let mut uses: BTreeMap<(u32, u32), Vec<(u32, bool)>> = BTreeMap::new();
    for (face, t) in (0u32..).zip(triangles) {
        if t[0] == t[1] || t[1] == t[2] || t[2] == t[0] {
            continue;
        }
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            uses.entry((a.min(b), a.max(b))).or_default().push((face, a > b));
        }
    }
    let (mut manifold, mut inconsistent, mut boundary) = (Vec::new(), Vec::new(), Vec::new());
    let mut counts = EdgeCounts { edges: uses.len(), ..EdgeCounts::default() };
    for (&(lo, hi), group) in uses.iter_mut() {
        group.sort_unstable();
        let record = |(face, reversed): (u32, bool), second: u32| Edge {
            v: if reversed { [hi, lo] } else { [lo, hi] },
            faces: [face, second],
        };
        match group[..] {
            [only] => {
                counts.boundary += 1;
                boundary.push(record(only, NO_FACE));
            }
            [x, y] if x.1 != y.1 => manifold.push(record(x, y.0)),
            [x, y] => {
                counts.inconsistent += 1;
                inconsistent.push(record(x, y.0));
            }
            _ => {
                counts.non_manifold += 1;
                let forward: Vec<_> = group.iter().filter(|u| !u.1).collect();
                let backward: Vec<_> = group.iter().filter(|u| u.1).collect();
                let pairs = forward.len().min(backward.len());
                manifold.extend(forward.iter().zip(&backward).map(|(&&f, &&b)| record(f, b.0)));
                boundary.extend(forward[pairs..].iter().chain(&backward[pairs..]).map(|&&u| record(u, NO_FACE)));
            }
        }
    }
    let runs = [manifold, inconsistent, boundary];
    (runs.concat(), counts)
}

#[test]
fn topology_records_come_in_the_definitions_order() {
    let mut non_manifold = 0;
    for mesh in meshes() {
        let topology = Topology::build(&mesh);
        let (records, counts) = reference_topology(mesh.triangles());
        assert_eq!(topology.edges(), records, "{} faces", mesh.triangles().len());
        assert_eq!(topology.counts(), counts);
        let manifold = records.len() - counts.inconsistent - topology.boundary_like_edges().len();
        assert_eq!(topology.manifold_edges().len(), manifold);
        non_manifold += counts.non_manifold;
    }
    assert!(non_manifold > 10, "the soups hold non-manifold edges");
}

/// The Morton key of every face, by the definition the reorder documents: each corner's cell
/// on a 1024³ grid over the bounds, the mean of the corners' cells per axis, interleaved.
fn reference_morton_keys(mesh: &Mesh) -> Vec<u32> {
    let bounds = mesh.bounds();
    let scale = 1023.0f32;
    let half_extent = (bounds.max * 0.5 - bounds.min * 0.5).max_element().max(f32::MIN_POSITIVE);
    let to_cell = scale / half_extent;
    let cell = |p: Vec3| {
        ((p * 0.5 - bounds.min * 0.5) * to_cell).clamp(Vec3::ZERO, Vec3::splat(scale)).to_array().map(|c| c as u32)
    };
    let spread = |x: u32| (0..10).fold(0, |acc, bit| acc | ((x >> bit) & 1) << (3 * bit));
    mesh.triangles()
        .iter()
        .map(|t| {
            let cells = t.map(|i| cell(mesh.positions()[i as usize]));
            let mean = |axis: usize| cells.iter().map(|c| c[axis]).sum::<u32>() / 3;
            spread(mean(0)) | spread(mean(1)) << 1 | spread(mean(2)) << 2
        })
        .collect()
}

#[test]
fn the_reorder_is_a_stable_morton_sort_then_first_use() {
    for mesh in meshes() {
        let keys = reference_morton_keys(&mesh);
        let mut faces: Vec<u32> = (0..mesh.triangles().len() as u32).collect();
        faces.sort_by_key(|&f| keys[f as usize]); // stable: ties keep the input order
        assert_eq!(reorder::morton_face_order(&mesh), faces);
        let out = reorder::for_locality(&mesh);
        assert_eq!(out.face_order, faces);
        // First use, then the unused vertices in input order.
        let mut vertex_order: Vec<u32> = Vec::new();
        let mut new_id = vec![None; mesh.positions().len()];
        let mut triangles = Vec::new();
        for &f in &faces {
            triangles.push(mesh.triangles()[f as usize].map(|old| {
                *new_id[old as usize].get_or_insert_with(|| {
                    vertex_order.push(old);
                    vertex_order.len() as u32 - 1
                })
            }));
        }
        vertex_order.extend((0..mesh.positions().len() as u32).filter(|&v| new_id[v as usize].is_none()));
        assert_eq!(out.vertex_order, vertex_order);
        assert_eq!(out.mesh.triangles(), triangles);
        let positions: Vec<Vec3> = vertex_order.iter().map(|&v| mesh.positions()[v as usize]).collect();
        assert_eq!(out.mesh.positions(), positions);
    }
}
