//! Edge topology and diagnostics: hand-counted shapes, a brute-force reference on random
//! triangle soups, invariance under relabelling, and property tests on closed meshes.

use std::collections::HashMap;

use glam::{Mat4, Vec3};
use proptest::prelude::*;
use shadow_volume::mesh::{Mesh, shapes};
use shadow_volume::topology::{EdgeCounts, MeshDiagnostics, NO_FACE, Topology, TopologyError, check_face_count};

fn diagnose(mesh: &Mesh) -> MeshDiagnostics {
    MeshDiagnostics::compute(mesh, &Topology::build(mesh), mesh.positions().len(), 0)
}

/// Reference counts from a plain hash map of undirected edges to their directed uses.
fn brute_force_counts(triangles: &[[u32; 3]]) -> EdgeCounts {
    let mut uses: HashMap<(u32, u32), Vec<bool>> = HashMap::new();
    for t in triangles.iter().filter(|t| t[0] != t[1] && t[1] != t[2] && t[2] != t[0]) {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            uses.entry((a.min(b), a.max(b))).or_default().push(a < b);
        }
    }
    let mut counts = EdgeCounts { edges: uses.len(), ..EdgeCounts::default() };
    for dirs in uses.values() {
        match dirs.len() {
            1 => counts.boundary += 1,
            2 if dirs[0] == dirs[1] => counts.inconsistent += 1,
            2 => {}
            _ => counts.non_manifold += 1,
        }
    }
    counts
}

/// Every directed half-edge of every non-degenerate face appears in exactly one record, with
/// the direction the record claims for it.
fn check_records(triangles: &[[u32; 3]], topology: &Topology) {
    let mut expected: HashMap<(u32, u32, u32), usize> = HashMap::new();
    for (f, t) in triangles.iter().enumerate().filter(|(_, t)| t[0] != t[1] && t[1] != t[2] && t[2] != t[0]) {
        for k in 0..3 {
            *expected.entry((f as u32, t[k], t[(k + 1) % 3])).or_default() += 1;
        }
    }
    let mut seen: HashMap<(u32, u32, u32), usize> = HashMap::new();
    let mut add = |face: u32, a: u32, b: u32| *seen.entry((face, a, b)).or_default() += 1;
    for e in topology.manifold_edges() {
        add(e.faces[0], e.v[0], e.v[1]);
        add(e.faces[1], e.v[1], e.v[0]);
    }
    for e in topology.inconsistent_edges() {
        add(e.faces[0], e.v[0], e.v[1]);
        add(e.faces[1], e.v[0], e.v[1]);
    }
    for e in topology.boundary_like_edges() {
        assert_eq!(e.faces[1], NO_FACE);
        add(e.faces[0], e.v[0], e.v[1]);
    }
    assert_eq!(seen, expected);
}

#[test]
fn cube_counts_by_hand() {
    let d = diagnose(&shapes::unit_cube());
    assert_eq!((d.welded_vertices, d.triangles, d.edges), (8, 12, 18));
    assert!(d.closed);
    assert_eq!((d.euler_characteristic, d.genus, d.components), (2, Some(0), 1));
    assert!((d.signed_volume - 1.0).abs() < 1e-9, "unit cube volume {}", d.signed_volume);
}

#[test]
fn icospheres_are_spheres() {
    for level in 0..5 {
        let mesh = shapes::icosphere(Vec3::new(1.0, -2.0, 3.0), 2.0, level);
        let d = diagnose(&mesh);
        assert_eq!(d.triangles, 20 << (2 * level));
        assert_eq!(d.edges, 30 << (2 * level));
        assert!(d.closed && d.genus == Some(0) && d.euler_characteristic == 2);
        assert!(d.signed_volume > 0.0);
    }
}

#[test]
fn torus_has_genus_one_and_uv_sphere_zero() {
    let d = diagnose(&shapes::torus(2.0, 0.5, 16, 8));
    assert_eq!((d.closed, d.euler_characteristic, d.genus), (true, 0, Some(1)));
    let d = diagnose(&shapes::uv_sphere(Vec3::ZERO, 1.0, 8, 12));
    assert_eq!((d.closed, d.euler_characteristic, d.genus), (true, 2, Some(0)));
    assert!(d.signed_volume > 0.0);
}

#[test]
fn disjoint_components_are_counted() {
    let d = diagnose(&shapes::disjoint_spheres(4));
    assert_eq!((d.components, d.euler_characteristic, d.genus), (4, 8, Some(0)));
}

#[test]
fn two_tori_have_total_genus_two() {
    let a = shapes::torus(2.0, 0.5, 12, 6);
    let b = shapes::moved(&a, Mat4::from_translation(Vec3::new(10.0, 0.0, 0.0)));
    let d = diagnose(&Mesh::merge(&[a, b]).unwrap());
    assert_eq!((d.components, d.genus), (2, Some(2)));
}

#[test]
fn open_cylinder_has_two_boundary_rims() {
    let d = diagnose(&shapes::open_cylinder(1.0, 2.0, 10));
    assert_eq!(d.boundary_edges, 20);
    assert!(!d.closed);
    assert_eq!(d.genus, None);
    assert_eq!(d.euler_characteristic, 0);
}

#[test]
fn book_spine_is_non_manifold() {
    let mesh = shapes::book();
    let topology = Topology::build(&mesh);
    assert_eq!(topology.counts().non_manifold, 1);
    // Spine: two faces traverse 0->1, one traverses 1->0: one pair, one leftover.
    let spine = |e: &&shadow_volume::topology::Edge| (e.v[0].min(e.v[1]), e.v[0].max(e.v[1])) == (0, 1);
    assert_eq!(topology.manifold_edges().iter().filter(spine).count(), 1);
    assert_eq!(topology.boundary_like_edges().iter().filter(spine).count(), 1);
    assert_eq!(topology.counts().boundary, 6);
    check_records(mesh.triangles(), &topology);
}

#[test]
fn inward_sphere_has_negative_volume() {
    let d = diagnose(&shapes::inward_sphere(2));
    assert!(d.closed);
    assert!(d.signed_volume < -3.0, "{}", d.signed_volume);
}

#[test]
fn flipping_one_triangle_makes_exactly_its_edges_inconsistent() {
    let (positions, mut triangles) = shapes::icosphere(Vec3::ZERO, 1.0, 2).into_parts();
    triangles[17].swap(0, 1);
    let flipped = triangles[17];
    let mesh = Mesh::new(positions, triangles).unwrap();
    let topology = Topology::build(&mesh);
    assert_eq!(topology.counts().inconsistent, 3);
    let mut got: Vec<_> =
        topology.inconsistent_edges().iter().map(|e| (e.v[0].min(e.v[1]), e.v[0].max(e.v[1]))).collect();
    let mut want: Vec<_> =
        (0..3).map(|k| (flipped[k].min(flipped[(k + 1) % 3]), flipped[k].max(flipped[(k + 1) % 3]))).collect();
    got.sort();
    want.sort();
    assert_eq!(got, want);
    assert!(!diagnose(&mesh).closed);
}

#[test]
fn zero_area_and_repeated_index_triangles() {
    // A collinear triangle is zero-area but has three real edges; a repeated index has none.
    let positions = vec![Vec3::ZERO, Vec3::X, Vec3::X * 2.0, Vec3::Y];
    let mesh = Mesh::new(positions, vec![[0, 1, 2], [0, 1, 3], [1, 1, 3]]).unwrap();
    let d = diagnose(&mesh);
    assert_eq!(d.degenerate_triangles, 2, "both the collinear and the repeated-index triangle have zero area");
    let topology = Topology::build(&mesh);
    assert_eq!(topology.index_degenerate_faces(), 1);
    assert_eq!(topology.counts(), brute_force_counts(mesh.triangles()));
}

#[test]
fn topology_stays_within_32_bytes_per_triangle() {
    let mesh = shapes::large_torus(100_000);
    let topology = Topology::build(&mesh);
    assert!(topology.heap_bytes() <= 32 * mesh.triangles().len(), "{} bytes", topology.heap_bytes());
}

fn shuffled<T: Clone>(items: &[T], seed: u64) -> Vec<T> {
    let mut out = items.to_vec();
    let mut state = seed | 1;
    for i in (1..out.len()).rev() {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        out.swap(i, (state % (i as u64 + 1)) as usize);
    }
    out
}

#[test]
fn relabelling_leaves_diagnostics_unchanged() {
    for mesh in [
        shapes::torus(2.0, 0.5, 16, 8),
        shapes::open_cylinder(1.0, 1.0, 9),
        shapes::book(),
        shapes::disjoint_spheres(3),
    ] {
        let reference = diagnose(&mesh);
        let (positions, triangles) = mesh.clone().into_parts();
        let permuted = Mesh::new(positions.clone(), shuffled(&triangles, 7)).unwrap();
        let rotated = Mesh::new(
            positions.clone(),
            triangles
                .iter()
                .enumerate()
                .map(|(i, t)| match i % 3 {
                    0 => *t,
                    1 => [t[1], t[2], t[0]],
                    _ => [t[2], t[0], t[1]],
                })
                .collect(),
        )
        .unwrap();
        // Vertex relabelling: reverse the vertex order.
        let n = positions.len() as u32;
        let relabelled = Mesh::new(
            positions.iter().rev().copied().collect(),
            triangles.iter().map(|t| t.map(|i| n - 1 - i)).collect(),
        )
        .unwrap();
        for other in [permuted, rotated, relabelled] {
            let d = diagnose(&other);
            assert_eq!(
                (
                    d.edges,
                    d.boundary_edges,
                    d.non_manifold_edges,
                    d.inconsistent_edges,
                    d.components,
                    d.closed,
                    d.euler_characteristic,
                    d.genus
                ),
                (
                    reference.edges,
                    reference.boundary_edges,
                    reference.non_manifold_edges,
                    reference.inconsistent_edges,
                    reference.components,
                    reference.closed,
                    reference.euler_characteristic,
                    reference.genus
                ),
            );
            assert!((d.signed_volume - reference.signed_volume).abs() <= 1e-9 * reference.signed_volume.abs().max(1.0));
        }
    }
}

/// A random closed mesh: perturbed icospheres, tori and unions of them.
fn closed_mesh() -> impl Strategy<Value = (Mesh, i64)> {
    let sphere = (0u32..4, 0.01f32..0.3, any::<u64>()).prop_map(|(level, jitter, seed)| {
        let (mut positions, triangles) = shapes::icosphere(Vec3::ZERO, 1.0, level).into_parts();
        let mut state = seed | 1;
        for p in &mut positions {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            *p *= 1.0 + jitter * ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5);
        }
        (Mesh::new(positions, triangles).unwrap(), 2)
    });
    let torus = (3u32..20, 3u32..12).prop_map(|(rings, sides)| (shapes::torus(2.0, 0.7, rings, sides), 0));
    let part = prop_oneof![sphere, torus];
    prop::collection::vec(part, 1..4).prop_map(|parts| {
        let chi = parts.iter().map(|(_, chi)| chi).sum();
        let moved: Vec<Mesh> = parts
            .iter()
            .enumerate()
            .map(|(i, (m, _))| shapes::moved(m, Mat4::from_translation(Vec3::X * 8.0 * i as f32)))
            .collect();
        (Mesh::merge(&moved).unwrap(), chi)
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn closed_meshes_are_manifold_with_the_right_euler_characteristic((mesh, chi) in closed_mesh()) {
        let topology = Topology::build(&mesh);
        prop_assert!(topology.is_closed());
        prop_assert_eq!(topology.manifold_edges().len(), topology.edges().len());
        let d = MeshDiagnostics::compute(&mesh, &topology, mesh.positions().len(), 0);
        prop_assert_eq!(d.euler_characteristic, chi);
        prop_assert!(d.signed_volume > 0.0);
    }

    #[test]
    fn random_soups_match_the_brute_force_reference(
        vertex_count in 3u32..12,
        raw in prop::collection::vec((0u32..12, 0u32..12, 0u32..12), 1..60),
    ) {
        let triangles: Vec<[u32; 3]> = raw.iter().map(|&(a, b, c)| [a % vertex_count, b % vertex_count, c % vertex_count]).collect();
        let topology = Topology::from_triangles(vertex_count as usize, &triangles).unwrap();
        prop_assert_eq!(topology.counts(), brute_force_counts(&triangles));
        check_records(&triangles, &topology);
    }
}

/// Issue 8, item 10: star offsets are u32 and hold three half-edges per face, so they wrapped
/// from about 1.43e9 faces while the assert allowed 2³¹. The real limit is the largest face count
/// whose half-edges (and so edge records) fit in u32; past it the error is typed.
#[test]
fn face_count_limit_is_the_u32_half_edge_limit() {
    let max = Mesh::MAX_TRIANGLES;
    assert!(3 * max as u64 <= u32::MAX as u64, "every half-edge offset fits in u32");
    assert!(3 * (max as u64 + 1) > u32::MAX as u64, "one more face would not fit");
    assert!((max as u64) < 1 << 31, "face ids fit in the 31 bits a star entry keeps");
    assert_eq!(check_face_count(max), Ok(()));
    assert_eq!(check_face_count(max + 1), Err(TopologyError::TooLarge { faces: max + 1 }));
    assert_eq!(check_face_count(1 << 31), Err(TopologyError::TooLarge { faces: 1 << 31 }));
    assert!(Topology::from_triangles(3, &[[0, 1, 2]]).is_ok());
}
