//! Refit (issue 18 item 1): a prepared caster posed anew builds the same volumes, silhouette for
//! silhouette and triangle for triangle by position, as a fresh preparation of the posed mesh;
//! over random deformations too, with faces collapsed to zero area and faces made coplanar with
//! the light; and a refused pose leaves the caster exactly as it was.

use glam::{Mat3, Vec3};
use proptest::prelude::*;
use shadow_volume::Light;
use shadow_volume::caster::{
    Caps, DeformingCaster, RefitError, ShadowCaster, SilhouetteMethod, VolumeOptions, VolumeScratch,
};
use shadow_volume::mesh::{Mesh, load_path, shapes, weld};
use shadow_volume::testing;
use shadow_volume::volume::{FarCap, VolumeBuffers, VolumeIndexBuffer};

#[path = "common/position_triangles.rs"]
mod position_triangles;
use position_triangles::position_triangles;

/// The silhouette by the bits of its end points, each edge directed from its lesser end (the
/// multiplicity negated when it was turned), sorted.
fn position_silhouette(caster: &ShadowCaster, scratch: &VolumeScratch) -> Vec<([u32; 3], [u32; 3], i32)> {
    let at = |v: u32| caster.mesh().positions()[v as usize].to_array().map(f32::to_bits);
    let mut out: Vec<_> = scratch
        .silhouette()
        .iter()
        .map(|e| {
            let (a, b) = (at(e.v[0]), at(e.v[1]));
            if a <= b { (a, b, e.multiplicity) } else { (b, a, -e.multiplicity) }
        })
        .collect();
    out.sort_unstable();
    out
}

/// Builds with both casters for every light and option set, and compares silhouettes and
/// every part of the volume by position. Returns how many volumes had a silhouette.
fn assert_same_volumes(name: &str, refit: &ShadowCaster, fresh: &ShadowCaster, lights: &[Light]) -> usize {
    let mut with_silhouette = 0;
    let (mut sa, mut sb) = (VolumeScratch::new(), VolumeScratch::new());
    let (mut va, mut vb) = (VolumeBuffers::new(), VolumeBuffers::new());
    for light in lights {
        for caps in [Caps::ZPass, Caps::ZFail] {
            for silhouette in [SilhouetteMethod::Auto, SilhouetteMethod::Linear, SilhouetteMethod::Clustered] {
                for casting in [shadow_volume::Casting::Auto, shadow_volume::Casting::TwoSided] {
                    let options =
                        VolumeOptions { caps, silhouette, casting, far_cap: FarCap::Full, ..VolumeOptions::default() };
                    let a = refit.build(light, &options, &mut sa, &mut va).unwrap();
                    let b = fresh.build(light, &options, &mut sb, &mut vb).unwrap();
                    let context = format!("{name}: {light:?} {options:?}");
                    assert_eq!(position_silhouette(refit, &sa), position_silhouette(fresh, &sb), "{context}");
                    for (part, ra, rb) in [
                        ("sides", va.ranges().sides(), vb.ranges().sides()),
                        ("far cap", va.ranges().far_cap(), vb.ranges().far_cap()),
                        ("near cap", va.ranges().near_cap(), vb.ranges().near_cap()),
                    ] {
                        assert_eq!(position_triangles(&va, ra), position_triangles(&vb, rb), "{context}: {part}");
                    }
                    assert_eq!((a.side_triangles, a.casting), (b.side_triangles, b.casting), "{context}");
                    with_silhouette += usize::from(a.silhouette_edges > 0);
                }
            }
        }
    }
    with_silhouette
}

/// A pose: the mesh twisted about y (up to `twist` radians over its height) and bent, with a
/// ripple along the radius: every vertex moves, each by a different amount.
fn pose(rest: &[Vec3], twist: f32) -> Vec<Vec3> {
    rest.iter()
        .map(|&p| {
            let rotation = Mat3::from_rotation_y(twist * p.y) * Mat3::from_rotation_z(0.3 * twist * p.x);
            rotation * p * (1.0 + 0.1 * (5.0 * p.x + 3.0 * p.z).sin())
        })
        .collect()
}

/// The mesh that a fresh preparation of the pose starts from: the same faces, moved.
fn posed_mesh(rest: &Mesh, positions: &[Vec3]) -> Mesh {
    Mesh::new(positions.to_vec(), rest.triangles().to_vec()).unwrap()
}

fn elephant() -> Mesh {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/elephant.off");
    weld::weld(&load_path(path).unwrap(), weld::Weld::Exact).unwrap().mesh
}

fn lights() -> [Light; 4] {
    [
        Light::point(Vec3::new(0.4, 3.0, 0.25)).unwrap(),
        Light::point(Vec3::new(-2.5, 0.3, 1.7)).unwrap(),
        Light::directional(Vec3::new(0.3, -1.0, 0.1)).unwrap(),
        Light::point(Vec3::new(1.2, 0.2, -0.4)).unwrap().with_range(1.5).unwrap(),
    ]
}

#[test]
fn refit_equals_a_fresh_prepare_of_the_posed_mesh() {
    let meshes = [
        ("icosphere", shapes::icosphere(Vec3::new(0.1, 0.2, -0.3), 1.0, 4)),
        ("torus", shapes::torus(1.5, 0.5, 96, 48)),
        ("elephant scan", elephant()),
    ];
    for (name, rest) in meshes {
        let mut caster = ShadowCaster::new(&rest);
        for twist in [0.4f32, -1.1, 2.0] {
            let positions = pose(rest.positions(), twist);
            let stats = caster.refit(&positions).unwrap();
            assert_eq!(stats.faces, rest.triangles().len());
            let fresh = ShadowCaster::new(&posed_mesh(&rest, &positions));
            assert!(caster.is_closed() && fresh.is_closed(), "{name}");
            assert_eq!(caster.mesh().bounds(), fresh.mesh().bounds(), "{name}");
            let with_silhouette = assert_same_volumes(&format!("{name} twist {twist}"), &caster, &fresh, &lights());
            assert!(with_silhouette > 0, "{name}: the test needs silhouettes");
        }
    }
}

/// Refit is exact: posed and posed back, a caster equals one freshly prepared from the rest
/// mesh, field for field (planes, cones, bounds and the cost model included).
#[test]
fn posing_back_to_rest_restores_the_prepared_caster_exactly() {
    for rest in [shapes::icosphere(Vec3::ZERO, 1.0, 5), elephant()] {
        let prepared = ShadowCaster::new(&rest);
        let mut caster = prepared.clone();
        caster.refit(&pose(rest.positions(), 1.3)).unwrap();
        assert_ne!(caster, prepared, "the pose moved something");
        caster.refit(rest.positions()).unwrap();
        assert_eq!(caster, prepared);
    }
}

/// The GPU layout follows the pose: its vertices are the refit mesh's, and its indices resolve
/// to the CPU layout's triangles.
#[test]
fn the_gpu_layout_of_a_refit_caster_draws_the_posed_volume() {
    let rest = elephant();
    let mut caster = ShadowCaster::new(&rest);
    let positions = pose(rest.positions(), 0.8);
    caster.refit(&positions).unwrap();
    let extrusion = caster.to_extrusion_vertices();
    for (j, &source) in caster.vertex_order().iter().enumerate() {
        let p = positions[source as usize];
        assert_eq!(extrusion.vertices()[j], [p.x, p.y, p.z, 1.0]);
    }
    for light in lights() {
        let options = VolumeOptions { far_cap: FarCap::Full, ..VolumeOptions::zfail() };
        let (mut cpu, mut gpu) = (VolumeBuffers::new(), VolumeIndexBuffer::new());
        caster.build(&light, &options, &mut VolumeScratch::new(), &mut cpu).unwrap();
        caster.build_indices(&light, &options, &mut VolumeScratch::new(), &mut gpu).unwrap();
        let vertices: Vec<_> = gpu.indices().iter().map(|&i| extrusion.shade(i, &light)).collect();
        let resolved =
            VolumeBuffers::from_parts(vertices, (0..gpu.indices().len() as u32).collect(), gpu.ranges()).unwrap();
        let whole = 0..cpu.indices().len();
        assert_eq!(position_triangles(&resolved, whole.clone()), position_triangles(&cpu, whole));
    }
}

#[test]
fn a_deforming_caster_takes_positions_in_the_source_numbering() {
    // As a loader gives a mesh: one vertex per triangle corner, in its own order.
    let source = shapes::unwelded(&shapes::icosphere(Vec3::ZERO, 1.0, 3));
    let mut deforming = DeformingCaster::new(&source, weld::Weld::Exact).unwrap();
    let welded = weld::weld(&source, weld::Weld::Exact).unwrap();
    assert_eq!(deforming.remap(), &welded.remap[..]);
    for twist in [0.7f32, -1.4] {
        let positions = pose(source.positions(), twist);
        deforming.refit(&positions).unwrap();
        // The welded mesh posed alike (pose() moves each position as a function of itself).
        let fresh = ShadowCaster::new(&posed_mesh(&welded.mesh, &pose(welded.mesh.positions(), twist)));
        assert!(deforming.caster().is_closed());
        assert_same_volumes(&format!("unwelded icosphere twist {twist}"), deforming.caster(), &fresh, &lights());
    }
}

#[test]
fn refused_poses_leave_the_caster_exactly_as_it_was() {
    let rest = shapes::torus(1.5, 0.5, 48, 24);
    let mut caster = ShadowCaster::new(&rest);
    let good = pose(rest.positions(), 0.5);
    caster.refit(&good).unwrap();
    let before = caster.clone();
    let n = good.len();
    let with = |vertex: usize, p: Vec3| {
        let mut positions = good.clone();
        positions[vertex] = p;
        positions
    };
    let huge = f32::MAX / 2.0;
    let cases: Vec<(Vec<Vec3>, RefitError)> = vec![
        (good[..n - 1].to_vec(), RefitError::WrongLength { expected: n, got: n - 1 }),
        ([&good[..], &good[..1]].concat(), RefitError::WrongLength { expected: n, got: n + 1 }),
        (Vec::new(), RefitError::WrongLength { expected: n, got: 0 }),
        // The bad vertex last: every other vertex is valid, and would have been written first.
        (
            with(n - 1, Vec3::new(0.0, f32::NAN, 0.0)),
            RefitError::NonFinite { vertex: n - 1, position: [0.0, f32::NAN, 0.0] },
        ),
        (
            with(n - 1, Vec3::new(f32::INFINITY, 0.0, 0.0)),
            RefitError::NonFinite { vertex: n - 1, position: [f32::INFINITY, 0.0, 0.0] },
        ),
        (with(n - 1, Vec3::splat(huge)), RefitError::PlaneOverflow { vertex: n - 1, position: [huge; 3] }),
    ];
    for (positions, expected) in cases {
        let error = caster.refit(&positions).unwrap_err();
        // NaN != NaN: compare the NaN case by its message.
        assert_eq!(error.to_string(), expected.to_string());
        assert_eq!(caster, before, "{expected}");
    }
    // Still usable: the same pose again is accepted and changes nothing.
    caster.refit(&good).unwrap();
    assert_eq!(caster, before);
}

#[test]
fn welded_copies_moved_apart_are_refused_naming_both() {
    let source = shapes::unwelded(&shapes::cuboid(Vec3::ZERO, Vec3::ONE));
    let mut deforming = DeformingCaster::new(&source, weld::Weld::Exact).unwrap();
    let good = pose(source.positions(), 0.3);
    deforming.refit(&good).unwrap();
    let before = deforming.caster().clone();
    let n = good.len();
    // The last copy of vertex 0's corner moved: the first copy is vertex 0.
    let other = (1..n).rev().find(|&i| source.positions()[i] == source.positions()[0]).unwrap();
    let mut torn = good.clone();
    torn[other].y += 1e-3;
    assert_eq!(
        deforming.refit(&torn),
        Err(RefitError::WeldedApart {
            first: 0,
            other,
            first_position: good[0].to_array(),
            other_position: torn[other].to_array()
        })
    );
    assert_eq!(deforming.caster(), &before);
    // -0.0 and 0.0 are one position.
    let mut signed = source.positions().to_vec();
    let zero_copies: Vec<usize> = (0..n).filter(|&i| signed[i].x == 0.0).collect();
    assert!(zero_copies.len() > 1);
    signed[zero_copies[1]].x = -0.0;
    deforming.refit(&signed).unwrap();
    let mut wrong_length = good.clone();
    wrong_length.pop();
    assert_eq!(deforming.refit(&wrong_length), Err(RefitError::WrongLength { expected: n, got: n - 1 }));
    let mut nan = good.clone();
    nan[n - 1].z = f32::NAN;
    assert!(matches!(deforming.refit(&nan), Err(RefitError::NonFinite { vertex, .. }) if vertex == n - 1));
}

/// A random pose of `rest`: twisted (see [`pose`]), every vertex jittered by up to `jitter` of the mesh's size, then
/// the faces in `collapse` flattened to zero area (a corner moved to the middle of the
/// opposite edge, mid-animation as a skinned fold does).
fn random_pose(rest: &Mesh, twist: f32, seed: u64, jitter: f32, collapse: &[usize]) -> Vec<Vec3> {
    let twisted = posed_mesh(rest, &pose(rest.positions(), twist));
    let mut positions = testing::with_noise(&twisted, jitter, seed).positions().to_vec();
    for &face in collapse {
        let [a, b, c] = rest.triangles()[face % rest.triangles().len()].map(|i| i as usize);
        positions[c] = (positions[a] + positions[b]) * 0.5;
    }
    positions
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Random deformations of random closed shapes: refit equals a fresh prepare, by position,
    /// for lights placed anywhere, in the plane of a posed face (coplanar with it) and on one of
    /// its corners, and the refit volume is closed and winds as segment tests on the mesh say.
    #[test]
    fn random_deformations_refit_as_a_fresh_prepare(
        // Small shapes of every kind, and smooth meshes whose clusters' cones settle clusters
        // (so a stale cone would show).
        rest in prop_oneof![
            3 => testing::closed_shape(),
            1 => Just(shapes::icosphere(Vec3::ZERO, 1.0, 4)),
            1 => Just(shapes::torus(1.5, 0.5, 64, 32)),
        ],
        twist in -2.0f32..2.0,
        seed in any::<u64>(),
        jitter in prop_oneof![Just(0.0f32), 1e-6f32..1e-3, 1e-2f32..0.2],
        collapse in proptest::collection::vec(any::<usize>(), 0..4),
        plane_face in any::<usize>(),
        (s, t) in (-3.0f32..3.0, -3.0f32..3.0),
        free in (-4.0f32..4.0, -4.0f32..4.0, -4.0f32..4.0),
    ) {
        let mut caster = ShadowCaster::new(&rest);
        let positions = random_pose(&rest, twist, seed, jitter, &collapse);
        caster.refit(&positions).unwrap();
        let fresh = ShadowCaster::new(&posed_mesh(&rest, &positions));
        let [a, b, c] = rest.triangles()[plane_face % rest.triangles().len()].map(|i| positions[i as usize]);
        let mut lights = vec![Light::directional(Vec3::new(0.2, -1.0, 0.3)).unwrap()];
        // Coplanar with a posed face: a point in its plane, and a direction along it.
        lights.extend(Light::point(a + s * (b - a) + t * (c - a)).ok());
        lights.extend(Light::directional(b - a).ok());
        lights.extend(Light::point(a).ok());
        lights.extend(Light::point(Vec3::new(free.0, free.1, free.2)).ok());
        assert_same_volumes("random pose", &caster, &fresh, &lights);
        let points = testing::sample_points(&caster.mesh().bounds(), 24, seed);
        for light in &lights {
            let checked = testing::check_volume(&caster, light, &VolumeOptions::default(), &points);
            prop_assert!(checked.is_ok(), "{light:?}: {}", checked.unwrap_err());
        }
    }
}
