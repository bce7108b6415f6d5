//! Position welding: split meshes weld back, the tolerance rule matches a brute-force reference,
//! and welding is idempotent.

use glam::{DVec3, Vec3};
use proptest::prelude::*;
use shadow_volume::mesh::Mesh;
use shadow_volume::mesh::shapes;
use shadow_volume::mesh::weld::{Weld, WeldError, Welded, weld};

/// Checks that `welded` has the same triangles as `original`, corner by corner.
fn assert_same_shape(welded: &Welded, original: &Mesh, tolerance: f32) {
    assert_eq!(welded.mesh.positions().len(), original.positions().len());
    assert_eq!(welded.mesh.triangles().len(), original.triangles().len());
    for (w, o) in welded.mesh.triangles().iter().zip(original.triangles()) {
        for k in 0..3 {
            let d = welded.mesh.positions()[w[k] as usize] - original.positions()[o[k] as usize];
            assert!(d.length() <= tolerance, "corner moved by {d}");
        }
    }
}

fn split_shapes() -> Vec<(&'static str, Mesh)> {
    vec![
        ("cube", shapes::unit_cube()),
        ("icosphere", shapes::icosphere(Vec3::new(3.0, -1.0, 2.0), 2.0, 2)),
        ("torus", shapes::torus(2.0, 0.5, 24, 12)),
        ("grid", shapes::grid(8, 4.0, -1.0)),
        ("cylinder", shapes::open_cylinder(1.0, 2.0, 16)),
    ]
}

#[test]
fn unwelded_shapes_weld_back_exactly_and_with_tolerance() {
    for (name, original) in split_shapes() {
        let split = shapes::unwelded(&original);
        for mode in [Weld::Exact, Weld::Tolerance(1e-6), Weld::Tolerance(1e-3)] {
            let w = weld(&split, mode).unwrap();
            assert_eq!(w.collapsed_triangles, 0, "{name} {mode:?}");
            assert_eq!(w.remap.len(), split.positions().len());
            assert_same_shape(&w, &original, 0.0);
        }
    }
}

#[test]
fn output_is_in_first_occurrence_order() {
    // Vertices: A B A' C B' where primes are exact copies.
    let p = [Vec3::ZERO, Vec3::X, Vec3::ZERO, Vec3::Y, Vec3::X];
    let m = Mesh::new(p.to_vec(), vec![[0, 1, 3], [2, 3, 4]]).unwrap();
    let w = weld(&m, Weld::Exact).unwrap();
    assert_eq!(w.remap, vec![0, 1, 0, 2, 1]);
    assert_eq!(w.mesh.positions(), &[Vec3::ZERO, Vec3::X, Vec3::Y]);
    assert_eq!(w.mesh.triangles(), &[[0, 1, 2], [0, 2, 1]]);
}

#[test]
fn negative_zero_is_zero() {
    let p = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(-0.0, -0.0, -0.0), Vec3::new(1.0, -0.0, 0.0)];
    let m = Mesh::new(p, vec![[0, 1, 2], [3, 2, 4]]).unwrap();
    let w = weld(&m, Weld::Exact).unwrap();
    assert_eq!(w.remap, vec![0, 1, 2, 0, 1]);
    assert_eq!(w.mesh.positions().len(), 3);
    // ... but other nearby values are not equal in exact mode.
    let p = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(f32::from_bits(1), 0.0, 0.0)];
    let m = Mesh::new(p, vec![[0, 1, 2], [3, 1, 2]]).unwrap();
    assert_eq!(weld(&m, Weld::Exact).unwrap().mesh.positions().len(), 4);
    assert_eq!(weld(&m, Weld::Tolerance(1e-6)).unwrap().mesh.positions().len(), 3);
}

#[test]
fn collapsed_triangles_are_dropped_and_counted() {
    // Two triangles sharing an edge, plus a sliver whose apex sits 1e-5 from a corner, and an
    // input triangle that already repeats an index.
    let p = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::ONE, Vec3::new(1.0, 1e-5, 0.0)];
    let m = Mesh::new(p, vec![[0, 1, 2], [1, 3, 2], [0, 1, 4], [0, 0, 3]]).unwrap();
    let exact = weld(&m, Weld::Exact).unwrap();
    assert_eq!((exact.collapsed_triangles, exact.mesh.triangles().len()), (1, 3));
    // diag = sqrt(3); 1e-5 / sqrt(3) ≈ 5.8e-6 < 1e-5 relative, so vertex 4 joins vertex 1.
    let tol = weld(&m, Weld::Tolerance(1e-5)).unwrap();
    assert_eq!(tol.remap, vec![0, 1, 2, 3, 1]);
    assert_eq!((tol.collapsed_triangles, tol.mesh.triangles().len()), (2, 2));
    // A tolerance below the gap keeps the sliver.
    let small = weld(&m, Weld::Tolerance(1e-6)).unwrap();
    assert_eq!(small.collapsed_triangles, 1);
    // Nothing left at all is an error, not an empty mesh.
    let all = weld(&m, Weld::Tolerance(1.5)).unwrap_err();
    assert!(matches!(all, WeldError::AllCollapsed { triangles: 4 }), "{all}");
}

#[test]
fn off_changes_nothing() {
    let m = shapes::unwelded(&shapes::icosphere(Vec3::ZERO, 1.0, 1));
    let w = weld(&m, Weld::Off).unwrap();
    assert_eq!(w.mesh, m);
    assert_eq!(w.remap, (0..m.positions().len() as u32).collect::<Vec<_>>());
}

#[test]
fn fixture_duplicates_weld_without_changing_the_boundary() {
    // Counts cross-checked at import by a separate script: the closed elephant stores each
    // position once; the one with holes repeats 65 positions, and welding them closes no hole.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
    for (name, unique, boundary) in [("elephant.off", 2775, 0), ("elephant-with-holes.off", 2733, 1353)] {
        let m = shadow_volume::mesh::load_path(dir.join(name)).unwrap();
        let w = weld(&m, Weld::Exact).unwrap();
        assert_eq!(w.mesh.positions().len(), unique, "{name}");
        assert_eq!(w.collapsed_triangles, 0, "{name}");
        assert_eq!(boundary_edges(&w.mesh), boundary, "{name}");
        let t = weld(&m, Weld::Tolerance(1e-7)).unwrap();
        assert_eq!(t.mesh.positions().len(), unique, "{name}: no two distinct positions are that close");
    }
}

/// Undirected edges used by exactly one triangle.
fn boundary_edges(mesh: &Mesh) -> usize {
    let mut uses = std::collections::HashMap::<(u32, u32), u32>::new();
    for t in mesh.triangles() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *uses.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    uses.values().filter(|&&n| n == 1).count()
}

/// The documented rule, run in O(n²) with the same f64 arithmetic: each vertex in order joins
/// the lowest-numbered representative within `eps × diagonal`, or becomes one.
fn reference_remap(positions: &[Vec3], eps: f32) -> Vec<u32> {
    let (min, max) = positions.iter().fold((positions[0], positions[0]), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    let radius = f64::from(eps) * (max.as_dvec3() - min.as_dvec3()).length();
    let mut reps: Vec<DVec3> = Vec::new();
    let mut remap = Vec::new();
    for p in positions.iter().map(|p| p.as_dvec3()) {
        let r = reps.iter().position(|&q| q.distance_squared(p) <= radius * radius);
        remap.push(r.unwrap_or_else(|| {
            reps.push(p);
            reps.len() - 1
        }) as u32);
    }
    remap
}

fn cloud(points: &[(i8, i8, i8)], jitter: &[(f32, f32, f32)], spacing: f32) -> Mesh {
    let positions: Vec<Vec3> = points
        .iter()
        .zip(jitter.iter().cycle())
        .map(|(&(x, y, z), &(a, b, c))| Vec3::new(x.into(), y.into(), z.into()) * spacing + Vec3::new(a, b, c))
        .collect();
    let n = positions.len() as u32;
    let triangles = (0..n).map(|i| [i, (i + 1) % n, (i + 2) % n]).collect();
    Mesh::new(positions, triangles).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Jitter every corner copy of a split icosphere by less than eps·d/2: each group of copies
    /// lies within eps·d of its first member, and distinct vertices are far apart, so the
    /// original connectivity comes back.
    #[test]
    fn jittered_copies_weld_back(
        level in 0u32..2,
        eps_exp in -6i32..-2,
        jitter in prop::collection::vec((-1f32..1.0, -1f32..1.0, -1f32..1.0), 1..64),
    ) {
        let original = shapes::icosphere(Vec3::ZERO, 1.0, level);
        let split = shapes::unwelded(&original);
        let eps = 10f32.powi(eps_exp);
        let diag = original.bounds().size().length();
        let amount = 0.4 * eps * diag / 3f32.sqrt();
        let positions: Vec<Vec3> = split.positions().iter().zip(jitter.iter().cycle())
            .map(|(&p, &(a, b, c))| p + Vec3::new(a, b, c) * amount).collect();
        let jittered = Mesh::new(positions, split.triangles().to_vec()).unwrap();
        let w = weld(&jittered, Weld::Tolerance(eps)).unwrap();
        prop_assert_eq!(w.collapsed_triangles, 0);
        // Each output is one of the jittered copies, so it is off by at most the jitter.
        assert_same_shape(&w, &original, amount * 3f32.sqrt() * 1.01);
    }

    /// On clustered random points the fast weld gives exactly the brute-force remap, every
    /// vertex stays within eps·d of its output, outputs are more than eps·d apart, and vertices
    /// more than 2·eps·d apart never share an output.
    #[test]
    fn tolerance_matches_the_reference_rule(
        points in prop::collection::vec((-3i8..3, -3i8..3, -3i8..3), 3..120),
        jitter in prop::collection::vec((-1f32..1.0, -1f32..1.0, -1f32..1.0), 1..40),
        eps in 0.001f32..0.2,
        spread in 0.1f32..3.0,
    ) {
        // Lattice spacing 1 with jitter up to `spread · eps · d`: some clusters merge, some
        // chain, some stay apart.
        let mut m = cloud(&points, &[(0.0, 0.0, 0.0)], 1.0);
        let d = m.bounds().size().length();
        let scale = spread * eps * d.max(1.0);
        let jitter: Vec<(f32, f32, f32)> = jitter.iter().map(|&(a, b, c)| (a * scale, b * scale, c * scale)).collect();
        m = cloud(&points, &jitter, 1.0);
        let positions = m.positions().to_vec();
        let want = reference_remap(&positions, eps);
        match weld(&m, Weld::Tolerance(eps)) {
            Ok(w) => {
                prop_assert_eq!(&w.remap, &want);
                let b = m.bounds();
                let radius = f64::from(eps) * (b.max.as_dvec3() - b.min.as_dvec3()).length();
                let out = w.mesh.positions();
                for (i, &p) in positions.iter().enumerate() {
                    let q = out[w.remap[i] as usize];
                    prop_assert!(p.as_dvec3().distance(q.as_dvec3()) <= radius * (1.0 + 1e-12));
                }
                for i in 0..out.len() {
                    for j in 0..i {
                        prop_assert!(out[i].as_dvec3().distance(out[j].as_dvec3()) > radius);
                    }
                }
                for i in 0..positions.len() {
                    for j in 0..i {
                        if positions[i].as_dvec3().distance(positions[j].as_dvec3()) > 2.0 * radius {
                            prop_assert_ne!(w.remap[i], w.remap[j]);
                        }
                    }
                }
                // Idempotent: welding again merges and drops nothing.
                let again = weld(&w.mesh, Weld::Tolerance(eps)).unwrap();
                prop_assert_eq!(&again.mesh, &w.mesh);
                prop_assert_eq!(again.collapsed_triangles, 0);
                let again = weld(&w.mesh, Weld::Exact).unwrap();
                prop_assert_eq!(&again.mesh, &w.mesh);
            }
            Err(WeldError::AllCollapsed { .. }) => {
                let all_collapse = m.triangles().iter().all(|t| {
                    let [a, b, c] = t.map(|i| want[i as usize]);
                    a == b || b == c || a == c
                });
                prop_assert!(all_collapse);
            }
            Err(e) => prop_assert!(false, "unexpected error {e}"),
        }
    }

    /// Exact welding of any mesh is idempotent and only merges equal positions.
    #[test]
    fn exact_weld_is_idempotent(points in prop::collection::vec((-2i8..2, -2i8..2, -2i8..2), 3..80)) {
        let m = cloud(&points, &[(0.0, 0.0, 0.0)], 0.5);
        if let Ok(w) = weld(&m, Weld::Exact) {
            for (i, &p) in m.positions().iter().enumerate() {
                prop_assert_eq!(w.mesh.positions()[w.remap[i] as usize], p);
            }
            let again = weld(&w.mesh, Weld::Exact).unwrap();
            prop_assert_eq!(&again.mesh, &w.mesh);
            prop_assert_eq!(again.remap, (0..w.mesh.positions().len() as u32).collect::<Vec<_>>());
        }
    }
}
