//! Shadow volumes on closed meshes with random lights: closed by construction, winding number
//! non-zero exactly where the segment to the light crosses the mesh, both layouts equal, the
//! clustered silhouette equal to the linear one, and invariance under triangle permutation.

use std::collections::HashMap;

use glam::{DVec3, Mat4, Vec3};
use proptest::prelude::*;
use shadow_volume::Light;
use shadow_volume::caster::{
    RangeCulling, ShadowCaster, SilhouetteMethod, VolumeBuildError, VolumeOptions, VolumeScratch,
};
use shadow_volume::mesh::{Mesh, shapes};
use shadow_volume::volume::{Caps, Extrusion, HVertex, VolumeBuffers, VolumeIndexBuffer};
use shadow_volume::{Casting, CastingRule};

fn build(caster: &ShadowCaster, light: &Light, options: VolumeOptions) -> VolumeBuffers {
    let mut volume = VolumeBuffers::new();
    caster.build(light, &options, &mut VolumeScratch::new(), &mut volume).unwrap();
    volume
}

/// Every directed edge is matched by its reverse, as a multiset.
fn assert_closed(volume: &VolumeBuffers) {
    let mut balance: HashMap<(u32, u32), i64> = HashMap::new();
    for t in volume.indices().chunks_exact(3) {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if a == b {
                continue;
            }
            *balance.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 };
        }
    }
    let open: Vec<_> = balance.iter().filter(|&(_, &n)| n != 0).collect();
    assert!(open.is_empty(), "unmatched directed edges: {:?}", &open[..open.len().min(5)]);
}

/// A finite stand-in for a homogeneous vertex: points at infinity go very far along their
/// direction from `origin`.
fn finite(v: HVertex, origin: DVec3, far: f64) -> DVec3 {
    let p = DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64);
    if v[3] == 0.0 { origin + p.normalize() * far } else { p }
}

/// Generalized winding number from signed solid angles (Van Oosterom and Strackee).
fn winding_number(triangles: impl Iterator<Item = [DVec3; 3]>, point: DVec3) -> f64 {
    let mut total = 0.0;
    for [a, b, c] in triangles {
        let (a, b, c) = (a - point, b - point, c - point);
        let (la, lb, lc) = (a.length(), b.length(), c.length());
        let numerator = a.dot(b.cross(c));
        let denominator = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
        total += 2.0 * numerator.atan2(denominator);
    }
    total / (4.0 * std::f64::consts::PI)
}

fn volume_winding(volume: &VolumeBuffers, light: &Light, point: DVec3) -> f64 {
    let origin = if light.is_directional() { DVec3::ZERO } else { light.homogeneous().truncate().as_dvec3() };
    winding_number(volume.triangles(volume.ranges().zfail()).map(|t| t.map(|v| finite(v, origin, 1e9))), point)
}

fn orient(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> f64 {
    let k = |v: DVec3| robust::Coord3D { x: v.x, y: v.y, z: v.z };
    robust::orient3d(k(a), k(b), k(c), k(d))
}

/// Whether segment p–q crosses any triangle of `mesh` (exact predicates; touching counts).
fn segment_crosses(mesh: &Mesh, p: DVec3, q: DVec3) -> bool {
    mesh.triangles().iter().any(|t| {
        let [a, b, c] = t.map(|i| mesh.positions()[i as usize].as_dvec3());
        let (sp, sq) = (orient(a, b, c, p), orient(a, b, c, q));
        if sp * sq > 0.0 || (sp == 0.0 && sq == 0.0) {
            return false;
        }
        let (x, y, z) = (orient(p, q, a, b), orient(p, q, b, c), orient(p, q, c, a));
        (x >= 0.0 && y >= 0.0 && z >= 0.0) || (x <= 0.0 && y <= 0.0 && z <= 0.0)
    })
}

fn light_point(light: &Light, point: DVec3) -> DVec3 {
    let l = light.homogeneous().as_dvec4();
    if l.w == 0.0 { point + l.truncate().normalize() * 1e6 } else { l.truncate() }
}

fn meshes() -> Vec<Mesh> {
    vec![
        shapes::icosphere(Vec3::ZERO, 1.0, 2),
        shapes::torus(1.5, 0.5, 14, 9),
        shapes::moved(&shapes::unit_cube(), Mat4::from_rotation_y(0.3) * Mat4::from_scale(Vec3::new(2.0, 1.0, 1.5))),
        Mesh::merge(&[
            shapes::icosphere(Vec3::new(-1.5, 0.0, 0.0), 1.0, 1),
            shapes::unit_cube().transformed(Mat4::from_translation(Vec3::new(1.5, 0.3, 0.0))).unwrap(),
        ])
        .unwrap(),
    ]
}

fn random_light() -> impl Strategy<Value = Light> {
    prop_oneof![
        (-4.0f32..4.0, -4.0f32..4.0, -4.0f32..4.0).prop_map(|(x, y, z)| Light::point(Vec3::new(x, y, z)).unwrap()),
        (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0)
            .prop_filter("non-zero", |(x, y, z)| x.abs() + y.abs() + z.abs() > 0.1)
            .prop_map(|(x, y, z)| Light::directional(Vec3::new(x, y, z)).unwrap()),
        // Inside the meshes (near the origin and inside the torus tube).
        (-0.2f32..0.2, -0.2f32..0.2, -0.2f32..0.2).prop_map(|(x, y, z)| Light::point(Vec3::new(x, y, z)).unwrap()),
        (-0.2f32..0.2, -0.2f32..0.2).prop_map(|(y, z)| Light::point(Vec3::new(1.5, y, z)).unwrap()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn volumes_are_closed_and_shadow_exactly_what_the_mesh_occludes(
        mesh_index in 0usize..4, light in random_light(), two_sided in any::<bool>(),
        points in prop::collection::vec((-3.5f64..3.5, -3.5f64..3.5, -3.5f64..3.5), 24),
    ) {
        let mesh = &meshes()[mesh_index];
        let caster = ShadowCaster::new(mesh);
        let casting = if two_sided { Casting::TwoSided } else { Casting::BackFaces };
        let volume = build(&caster, &light, VolumeOptions { casting, caps: Caps::ZFail, ..Default::default() });
        assert_closed(&volume);
        let mesh_triangles = || mesh.triangles().iter().map(|t| t.map(|i| mesh.positions()[i as usize].as_dvec3()));
        for (x, y, z) in points {
            let p = DVec3::new(x, y, z);
            let inside_mesh = winding_number(mesh_triangles(), p).abs() > 0.5;
            if inside_mesh && !two_sided {
                continue;
            }
            let w = volume_winding(&volume, &light, p);
            prop_assert!((w - w.round()).abs() < 1e-3, "winding {} is not an integer", w);
            let crosses = segment_crosses(mesh, p, light_point(&light, p));
            prop_assert_eq!(w.round() != 0.0, crosses, "point {:?}: winding {}, crosses {}", p, w, crosses);
        }
    }

    #[test]
    fn silhouettes_are_cycles(mesh_index in 0usize..4, light in random_light()) {
        let caster = ShadowCaster::new(&meshes()[mesh_index]);
        let mut scratch = VolumeScratch::new();
        caster.build(&light, &VolumeOptions::default(), &mut scratch, &mut VolumeBuffers::new()).unwrap();
        let mut degree: HashMap<u32, (u32, i64)> = HashMap::new();
        for e in scratch.silhouette() {
            let m = e.multiplicity as i64;
            let d0 = degree.entry(e.v[0]).or_default();
            d0.0 += m.unsigned_abs() as u32;
            d0.1 += m;
            let d1 = degree.entry(e.v[1]).or_default();
            d1.0 += m.unsigned_abs() as u32;
            d1.1 -= m;
        }
        for (v, (count, net)) in degree {
            prop_assert!(count % 2 == 0 && net == 0, "vertex {} has degree {} and net flow {}", v, count, net);
        }
    }

    #[test]
    fn both_layouts_describe_the_same_triangles(mesh_index in 0usize..4, light in random_light(), zfail in any::<bool>()) {
        let caster = ShadowCaster::new(&meshes()[mesh_index]);
        let options = VolumeOptions { caps: if zfail { Caps::ZFail } else { Caps::ZPass }, ..Default::default() };
        let mut cpu = VolumeBuffers::new();
        let stats = caster.build(&light, &options, &mut VolumeScratch::new(), &mut cpu).unwrap();
        let mut gpu = VolumeIndexBuffer::new();
        caster.build_indices(&light, &options, &mut VolumeScratch::new(), &mut gpu).unwrap();
        let shared = caster.to_extrusion_vertices();
        let gpu_triangles: Vec<[HVertex; 3]> = gpu
            .indices()
            .chunks_exact(3)
            .map(|t| [0, 1, 2].map(|k| shared.shade_with_extra(t[k], gpu.extra_vertices(), &light)))
            .collect();
        let cpu_triangles: Vec<[HVertex; 3]> = cpu.triangles(cpu.ranges().zfail()).collect();
        // Far edges wider than 120° are split in both layouts (the GPU layout's bisectors are
        // its extra vertices), so the triangles are the same, bit for bit, split or not.
        prop_assert_eq!(gpu.extra_vertices().len(), stats.far_edges_split);
        prop_assert_eq!(cpu.ranges(), gpu.ranges());
        prop_assert_eq!(cpu_triangles, gpu_triangles);
    }
}

#[test]
fn clustered_silhouette_equals_linear_on_many_lights() {
    for mesh in [
        shapes::icosphere(Vec3::ZERO, 1.0, 5),
        shapes::large_torus(60_000),
        shapes::uv_sphere(Vec3::ZERO, 2.0, 90, 120),
    ] {
        let caster = ShadowCaster::new(&mesh);
        let (mut a, mut b) = (VolumeScratch::new(), VolumeScratch::new());
        let (mut va, mut vb) = (VolumeBuffers::new(), VolumeBuffers::new());
        let mut state = 12345u64;
        let mut rand = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        let mut skipped_work = false;
        for i in 0..200 {
            let v = Vec3::new(rand(), rand(), rand());
            let light = match i % 4 {
                0 => Light::directional(v).unwrap(),
                1 => Light::point(v * 10.0).unwrap(),
                2 => Light::point(v * 0.5).unwrap(),              // inside
                _ => Light::point(v.normalize() * 2.05).unwrap(), // just outside the surface
            };
            for caps in [Caps::ZPass, Caps::ZFail] {
                let linear = VolumeOptions { caps, silhouette: SilhouetteMethod::Linear, ..Default::default() };
                let clustered = VolumeOptions { silhouette: SilhouetteMethod::Clustered, ..linear };
                let sa = caster.build(&light, &linear, &mut a, &mut va).unwrap();
                let sb = caster.build(&light, &clustered, &mut b, &mut vb).unwrap();
                assert_eq!(a.silhouette(), b.silhouette(), "light {light:?}");
                assert_eq!(a.lit_faces(), b.lit_faces());
                assert_eq!(va, vb);
                skipped_work |= sb.exact_facing_fallbacks <= sa.exact_facing_fallbacks && sb.clustered;
            }
        }
        assert!(skipped_work);
    }
}

/// A triangle's vertices as bits, rotated to start at the smallest (same orientation).
fn canonical(t: [[u32; 4]; 3]) -> [[u32; 4]; 3] {
    let first = (0..3).min_by_key(|&k| t[k]).unwrap();
    [t[first], t[(first + 1) % 3], t[(first + 2) % 3]]
}

fn canonical_bits(t: [HVertex; 3]) -> [[u32; 4]; 3] {
    canonical(t.map(|v| v.map(f32::to_bits)))
}

fn normalized_triangles(volume: &VolumeBuffers) -> Vec<[[u32; 4]; 3]> {
    let mut out: Vec<[[u32; 4]; 3]> = volume.triangles(volume.ranges().zfail()).map(canonical_bits).collect();
    out.sort();
    out
}

#[test]
fn permuting_input_triangles_keeps_the_set_of_output_triangles() {
    let mesh = shapes::torus(1.5, 0.5, 20, 10);
    let (positions, triangles) = mesh.clone().into_parts();
    let mut permuted = triangles.clone();
    permuted.reverse();
    permuted.rotate_left(37);
    let other = Mesh::new(positions, permuted).unwrap();
    for light in
        [Light::point(Vec3::new(0.5, 3.0, 0.2)).unwrap(), Light::directional(Vec3::new(0.3, -1.0, 0.1)).unwrap()]
    {
        let a = build(&ShadowCaster::new(&mesh), &light, VolumeOptions::default());
        let b = build(&ShadowCaster::new(&other), &light, VolumeOptions::default());
        assert_eq!(normalized_triangles(&a), normalized_triangles(&b));
    }
}

#[test]
fn equal_inputs_give_bit_identical_outputs_and_buffers_are_reused() {
    let caster = ShadowCaster::new(&shapes::icosphere(Vec3::ZERO, 1.0, 4));
    let lights = [Light::point(Vec3::new(2.0, 3.0, 1.0)).unwrap(), Light::point(Vec3::new(-2.0, 1.0, 1.0)).unwrap()];
    let (mut scratch, mut volume) = (VolumeScratch::new(), VolumeBuffers::new());
    // Warm: the buffers have seen the largest volume of the loop.
    for light in &lights {
        caster.build(light, &VolumeOptions::default(), &mut scratch, &mut volume).unwrap();
    }
    caster.build(&lights[0], &VolumeOptions::default(), &mut scratch, &mut volume).unwrap();
    let first = volume.clone();
    let storage = (volume.vertices().as_ptr(), volume.indices().as_ptr());
    for _ in 0..3 {
        for light in &lights {
            caster.build(light, &VolumeOptions::default(), &mut scratch, &mut volume).unwrap();
            assert_eq!(
                (volume.vertices().as_ptr(), volume.indices().as_ptr()),
                storage,
                "warm buffers were reallocated"
            );
        }
    }
    caster.build(&lights[0], &VolumeOptions::default(), &mut scratch, &mut volume).unwrap();
    assert_eq!(volume, first);
}

#[test]
fn open_meshes_refuse_one_sided_casting_and_auto_goes_two_sided() {
    let caster = ShadowCaster::new(&shapes::open_cylinder(1.0, 2.0, 12));
    let light = Light::point(Vec3::new(0.0, 5.0, 3.0)).unwrap();
    let options = VolumeOptions { casting: Casting::BackFaces, ..Default::default() };
    let err = caster.build(&light, &options, &mut VolumeScratch::new(), &mut VolumeBuffers::new()).unwrap_err();
    assert!(matches!(err, VolumeBuildError::NotClosed(counts) if counts.boundary == 24));
    let stats =
        caster.build(&light, &VolumeOptions::default(), &mut VolumeScratch::new(), &mut VolumeBuffers::new()).unwrap();
    assert_eq!(stats.casting, CastingRule::TwoSided);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Two-sided casting on open and non-manifold meshes: shadowed exactly where the segment to
    /// the light crosses any triangle, for every point.
    #[test]
    fn two_sided_volumes_are_exact_on_open_meshes(
        which in 0usize..3, light in random_light(),
        points in prop::collection::vec((-3.0f64..3.0, -3.0f64..3.0, -3.0f64..3.0), 24),
    ) {
        let mesh = [shapes::open_cylinder(1.0, 1.5, 10), shapes::book(), shapes::grid(3, 2.0, 0.3)][which].clone();
        let caster = ShadowCaster::new(&mesh);
        let volume = build(&caster, &light, VolumeOptions::default());
        assert_closed(&volume);
        for (x, y, z) in points {
            let p = DVec3::new(x, y, z);
            let w = volume_winding(&volume, &light, p);
            let crosses = segment_crosses(&mesh, p, light_point(&light, p));
            prop_assert_eq!(w.round() != 0.0, crosses, "point {:?}: winding {}", p, w);
        }
    }
}

#[test]
fn lecture_example_extrusion() {
    // The lecture's light at (1,3,1) sends (-3,-1,1) to (-4,-4,0) and (2,-2,1) to (1,-5,0).
    let light = Light::point(Vec3::new(1.0, 3.0, 1.0)).unwrap();
    let p = light.extrude(Vec3::new(-3.0, -1.0, 1.0)).to_array();
    assert_eq!(p, [-4.0, -4.0, 0.0, 0.0]);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Ranged lights: culling faces beyond the range, finite extrusion to the range, and
    /// lit-face casting all keep the volume closed and exact for every point within range.
    #[test]
    fn ranged_lights_are_exact_within_range(
        mesh_index in 0usize..4, light in random_light(), range in 0.5f32..6.0,
        casting_choice in 0usize..3, finite in any::<bool>(), cull in any::<bool>(),
        points in prop::collection::vec((-3.5f64..3.5, -3.5f64..3.5, -3.5f64..3.5), 24),
    ) {
        prop_assume!(!light.is_directional());
        let light = light.with_range(range).unwrap();
        let mesh = &meshes()[mesh_index];
        let caster = ShadowCaster::new(mesh);
        let casting = [Casting::BackFaces, Casting::LitFaces, Casting::TwoSided][casting_choice];
        let options = VolumeOptions {
            casting,
            extrusion: if finite { Extrusion::ToRange } else { Extrusion::Infinite },
            range_cull: if cull { RangeCulling::On } else { RangeCulling::Off },
            ..Default::default()
        };
        let mut volume = VolumeBuffers::new();
        match caster.build(&light, &options, &mut VolumeScratch::new(), &mut volume) {
            Err(VolumeBuildError::FiniteExtrusionImpossible) => {
                prop_assume!(false, "the light touches a casting face");
            }
            other => { other.unwrap(); }
        }
        assert_closed(&volume);
        if finite {
            prop_assert!(volume.vertices().iter().all(|v| v[3] == 1.0), "finite extrusion keeps w = 1");
        }
        let mesh_triangles = || mesh.triangles().iter().map(|t| t.map(|i| mesh.positions()[i as usize].as_dvec3()));
        let l = light.homogeneous().truncate().as_dvec3();
        // Lit-face casting is documented to fail for a light inside a closed mesh: no face is lit.
        prop_assume!(casting != Casting::LitFaces || winding_number(mesh_triangles(), l).abs() < 0.5);
        for (x, y, z) in points {
            let p = DVec3::new(x, y, z);
            if (p - l).length() >= range as f64 * 0.999 || (casting != Casting::TwoSided && winding_number(mesh_triangles(), p).abs() > 0.5) {
                continue;
            }
            let w = volume_winding(&volume, &light, p);
            let crosses = segment_crosses(mesh, p, l);
            prop_assert_eq!(w.round() != 0.0, crosses, "point {:?}: winding {}", p, w);
        }
    }
}

#[test]
fn range_culling_skips_far_faces_and_matches_in_both_scan_orders() {
    let parts: Vec<Mesh> = (0..25)
        .map(|i| shapes::icosphere(Vec3::new((i % 5) as f32 * 3.0, 0.0, (i / 5) as f32 * 3.0), 1.0, 3))
        .collect();
    let caster = ShadowCaster::new(&Mesh::merge(&parts).unwrap());
    let light = Light::point(Vec3::new(1.5, 1.5, 1.5)).unwrap().with_range(3.0).unwrap();
    let (mut a, mut b) = (VolumeScratch::new(), VolumeScratch::new());
    let (mut va, mut vb) = (VolumeBuffers::new(), VolumeBuffers::new());
    let off =
        VolumeOptions { range_cull: RangeCulling::Off, silhouette: SilhouetteMethod::Linear, ..Default::default() };
    let uncut = caster.build(&light, &off, &mut a, &mut va).unwrap();
    let linear = VolumeOptions { range_cull: RangeCulling::On, ..off };
    let cut = caster.build(&light, &linear, &mut a, &mut va).unwrap();
    assert!(cut.near_cap_triangles * 4 < uncut.near_cap_triangles, "{cut:?} vs {uncut:?}");
    let clustered = VolumeOptions { silhouette: SilhouetteMethod::Clustered, ..linear };
    caster.build(&light, &clustered, &mut b, &mut vb).unwrap();
    assert_eq!(a.silhouette(), b.silhouette());
    assert_eq!(va, vb);
}

#[test]
fn coincident_silhouette_edges_of_different_meshes_split_the_same_way() {
    // Two boxes touching along the edge (1,1,0)-(1,1,1): under a light above and towards -x,
    // both outlines contain it (a's top lit and +x side back, b's -x side lit and bottom back),
    // traversed in opposite directions. Their side quads on it must be split by the same
    // diagonal, so each mesh's triangles there are exactly the other's, reversed. (Boxes sharing
    // the face x = 1 would need the light in that plane, where those faces cast nothing.)
    let a = shapes::cuboid(Vec3::ZERO, Vec3::ONE);
    let b = shapes::cuboid(Vec3::new(1.0, 1.0, 0.0), Vec3::new(2.0, 2.0, 1.0));
    for light in [Light::point(Vec3::new(0.4, 4.0, 0.4)).unwrap(), Light::point(Vec3::new(0.2, 3.0, 0.8)).unwrap()] {
        let ends = [Vec3::new(1.0, 1.0, 0.0), Vec3::new(1.0, 1.0, 1.0)];
        let quad: Vec<HVertex> =
            ends.iter().flat_map(|&p| [p.extend(1.0).to_array(), light.extrude(p).to_array()]).collect();
        let on_shared_edge = |volume: &VolumeBuffers| -> Vec<[[u32; 4]; 3]> {
            let mut out: Vec<[[u32; 4]; 3]> = volume
                .triangles(volume.ranges().sides())
                .filter(|t| t.iter().all(|v| quad.contains(v)))
                .map(canonical_bits)
                .collect();
            out.sort();
            out
        };
        let reversed = |t: &[[u32; 4]; 3]| canonical([t[0], t[2], t[1]]);
        let ta = on_shared_edge(&build(&ShadowCaster::new(&a), &light, VolumeOptions::default()));
        let tb = on_shared_edge(&build(&ShadowCaster::new(&b), &light, VolumeOptions::default()));
        assert_eq!(ta.len(), 2, "one quad on the shared edge");
        let mut tb_reversed: Vec<_> = tb.iter().map(reversed).collect();
        tb_reversed.sort();
        assert_eq!(ta, tb_reversed);
    }
}

/// Far vertices of a finite extrusion, with the mesh vertex each one extrudes: in the CPU layout
/// every near copy `(p, 1)` is followed by its far copy.
fn finite_far_vertices(volume: &VolumeBuffers) -> Vec<(DVec3, DVec3)> {
    let as_point = |v: HVertex| DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64);
    volume.vertices().chunks_exact(2).map(|pair| (as_point(pair[0]), as_point(pair[1]))).collect()
}

#[test]
fn finite_extrusion_far_from_the_light_keeps_far_vertices_beyond_the_range() {
    // A face at x = 2e19: |p - L| overflows f32 when squared, which once sent every far vertex
    // onto the light and turned the volume around.
    let face = Mesh::new(
        vec![Vec3::new(2e19, 0.0, 0.0), Vec3::new(2e19, 1e19, 0.0), Vec3::new(2e19, 0.0, 1e19)],
        vec![[0, 1, 2]],
    )
    .unwrap();
    let caster = ShadowCaster::new(&face);
    let light = Light::point(Vec3::ZERO).unwrap().with_range(1.0).unwrap();
    let options = VolumeOptions { casting: Casting::TwoSided, extrusion: Extrusion::ToRange, ..Default::default() };
    let volume = build(&caster, &light, options);
    assert_closed(&volume);
    let pairs = finite_far_vertices(&volume);
    assert_eq!(pairs.len(), 3);
    for (near, far) in pairs {
        // On the ray from the light through the near vertex, and beyond it.
        assert!(far.length() > near.length() && far.length() > 1.0, "far {far:?} for near {near:?}");
        assert!(near.normalize().dot(far.normalize()) > 1.0 - 1e-6, "far {far:?} off the ray through {near:?}");
    }
    // Nothing within the range is shadowed: the face is far beyond it.
    for p in [DVec3::new(0.5, 0.0, 0.0), DVec3::new(0.9, 0.1, 0.1), DVec3::new(-0.5, 0.2, 0.0)] {
        assert_eq!(volume_winding(&volume, &light, p).round(), 0.0, "point {p:?}");
    }
}

/// A closed box whose far corner is near 3e38, and a point light at z = -1e38: v - L overflows
/// f32 (4e38) for every vertex.
fn box_near_f32_max() -> (Mesh, Light) {
    let mesh = shapes::cuboid(Vec3::new(0.0, 0.0, 2e38), Vec3::new(1e37, 1e37, 3e38));
    (mesh, Light::point(Vec3::new(1.0, 1.0, -1e38)).unwrap())
}

#[test]
fn infinite_extrusion_past_f32_max_is_rescaled_exactly() {
    let (mesh, light) = box_near_f32_max();
    let caster = ShadowCaster::new(&mesh);
    for caps in [Caps::ZPass, Caps::ZFail] {
        let volume = build(&caster, &light, VolumeOptions { caps, ..Default::default() });
        assert!(volume.ranges().side_indices > 0);
        if caps == Caps::ZFail {
            assert_closed(&volume);
        }
        let l = light.homogeneous().truncate().as_dvec3();
        for pair in volume.vertices().chunks_exact(2) {
            let [near, far] = [pair[0], pair[1]];
            assert!(far.iter().all(|c| c.is_finite()), "non-finite far vertex {far:?}");
            assert_eq!((near[3], far[3]), (1.0, 0.0));
            // The far copy is the point at infinity in the direction v - L (any positive scale).
            let v = DVec3::new(near[0] as f64, near[1] as f64, near[2] as f64);
            let direction = DVec3::new(far[0] as f64, far[1] as f64, far[2] as f64);
            let expected = (v - l).normalize();
            assert!(direction.normalize().dot(expected) > 1.0 - 1e-12, "{far:?} is not along {expected:?}");
        }
    }
}

#[test]
fn finite_extrusion_past_f32_max_is_a_typed_error_naming_the_vertex() {
    // Light at -3.4e38, faces up to 3.4e38: every far copy lies beyond f32::MAX.
    let mesh = shapes::cuboid(Vec3::new(0.0, 0.0, 3.3e38), Vec3::new(1e37, 1e37, 3.4e38));
    let caster = ShadowCaster::new(&mesh);
    let light = Light::point(Vec3::new(0.0, 0.0, -3.4e38)).unwrap().with_range(1.0).unwrap();
    let options = VolumeOptions { casting: Casting::TwoSided, extrusion: Extrusion::ToRange, ..Default::default() };
    let mut volume = VolumeBuffers::new();
    let err = caster.build(&light, &options, &mut VolumeScratch::new(), &mut volume).unwrap_err();
    let VolumeBuildError::FiniteFarVertexOverflow { vertex } = err else { panic!("{err:?}") };
    assert!((vertex as usize) < mesh.positions().len());
    assert!(volume.vertices().is_empty(), "no partial volume is left behind");
}

#[test]
fn gpu_layout_refuses_extrusions_its_f32_shader_would_overflow() {
    let (mesh, light) = box_near_f32_max();
    let caster = ShadowCaster::new(&mesh);
    let mut indices = VolumeIndexBuffer::new();
    // The full far cap uses every casting face's far copies, the overflowing one among them.
    let full = VolumeOptions { far_cap: shadow_volume::volume::FarCap::Full, ..Default::default() };
    let err = caster.build_indices(&light, &full, &mut VolumeScratch::new(), &mut indices).unwrap_err();
    let VolumeBuildError::GpuExtrusionOverflow { vertex } = err else { panic!("{err:?}") };
    let p = mesh.positions()[vertex as usize];
    assert!(!(p - light.homogeneous().truncate()).is_finite(), "vertex {vertex} at {p:?} does not overflow");
    assert!(indices.indices().is_empty());
    // The same mesh under a light the shader can extrude is accepted.
    let near = Light::point(Vec3::new(1.0, 1.0, 1e38)).unwrap();
    caster.build_indices(&near, &VolumeOptions::default(), &mut VolumeScratch::new(), &mut indices).unwrap();
}

#[test]
fn finite_extrusion_errors_are_typed_in_both_layouts() {
    let caster = ShadowCaster::new(&shapes::cuboid(Vec3::ZERO, Vec3::ONE));
    let unranged = Light::point(Vec3::new(0.5, 3.0, 0.5)).unwrap();
    let ranged = unranged.with_range(5.0).unwrap();
    // Inside, 2^-24 below the top face: no finite far cap of that face could clear the range,
    // but the in-plane band (2^-18, see `facing`) takes the face as in-plane, so it casts
    // nothing and the volume builds.
    let touching = Light::point(Vec3::new(0.5, 0.4, 1.0 - f32::EPSILON / 2.0)).unwrap().with_range(5.0).unwrap();
    let finite = VolumeOptions { extrusion: Extrusion::ToRange, ..Default::default() };
    let cpu = |light: &Light| caster.build(light, &finite, &mut VolumeScratch::new(), &mut VolumeBuffers::new());
    let gpu =
        |light: &Light| caster.build_indices(light, &finite, &mut VolumeScratch::new(), &mut VolumeIndexBuffer::new());
    assert_eq!(cpu(&unranged).unwrap_err(), VolumeBuildError::ExtrusionNeedsRange);
    cpu(&touching).unwrap();
    cpu(&ranged).unwrap();
    // The GPU layout's far vertices are light-independent and extrude to infinity: it never
    // returns a volume for finite extrusion, whatever the light.
    for light in [unranged, ranged, touching] {
        assert_eq!(gpu(&light).unwrap_err(), VolumeBuildError::FiniteExtrusionNeedsCpuLayout, "{light:?}");
    }
    let infinite = VolumeOptions::default();
    caster.build_indices(&ranged, &infinite, &mut VolumeScratch::new(), &mut VolumeIndexBuffer::new()).unwrap();
}

/// `bake` on the box near f32::MAX writes finite vertices in every format.
#[cfg(feature = "cli")]
#[test]
fn bake_writes_no_non_finite_vertex() {
    use std::fmt::Write as _;
    let (mesh, light) = box_near_f32_max();
    let dir = std::env::temp_dir().join(format!("shadow-volume-h3-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut obj = String::new();
    for p in mesh.positions() {
        writeln!(obj, "v {:e} {:e} {:e}", p.x, p.y, p.z).unwrap();
    }
    for t in mesh.triangles() {
        writeln!(obj, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1).unwrap();
    }
    let (input, svol, out_obj) = (dir.join("box.obj"), dir.join("box.svol"), dir.join("volume.obj"));
    std::fs::write(&input, obj).unwrap();
    let l = light.homogeneous();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_shadow-volume"))
        .args(["bake", input.to_str().unwrap(), "--quiet", "--light", &format!("point:{},{},{}", l.x, l.y, l.z)])
        .args(["-o", svol.to_str().unwrap(), "--obj", out_obj.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "bake failed: {}", String::from_utf8_lossy(&out.stderr));
    let written = std::fs::read_to_string(&out_obj).unwrap();
    let vertex_lines: Vec<&str> = written.lines().filter(|l| l.starts_with("v ")).collect();
    assert!(!vertex_lines.is_empty());
    for line in vertex_lines {
        assert!(line.split_whitespace().skip(1).all(|c| c.parse::<f32>().unwrap().is_finite()), "{line}");
    }
    let file = shadow_volume::bake::svol::SvolFile::open(&svol).unwrap();
    assert_eq!(file.len(), 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Distance from `q` to the closed triangle `t`.
fn distance_to_triangle(t: [DVec3; 3], q: DVec3) -> f64 {
    let n = (t[1] - t[0]).cross(t[2] - t[0]);
    let over_face = (0..3).all(|k| (t[(k + 1) % 3] - t[k]).cross(q - t[k]).dot(n) >= 0.0);
    if over_face && n.length_squared() > 0.0 {
        return (q - t[0]).dot(n).abs() / n.length();
    }
    (0..3)
        .map(|k| {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let s = ((q - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
            (q - (a + (b - a) * s)).length()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn finite_far_caps_clear_the_range_after_rounding_to_f32() {
    // Far from the origin, the f32 rounding of far vertices (about 2^-24 of their coordinates)
    // dwarfs a slack relative to the range: the reach must cover it. Offsets stop where f32
    // still resolves the unit sphere (spacing 0.25 at 2e6; at 3e7 it is 2, the sphere collapses
    // onto a coarse grid and its faces hold the light in their planes, so nothing casts).
    for offset in [1e3f32, 1e5, 1e6, 2e6] {
        let light = Light::point(Vec3::new(offset, -offset, 0.5 * offset)).unwrap().with_range(4.0).unwrap();
        let l = light.homogeneous().truncate();
        let sphere = shapes::icosphere(l + Vec3::new(2.5, 0.3, -0.2), 1.0, 2);
        let caster = ShadowCaster::new(&sphere);
        let options =
            VolumeOptions { extrusion: Extrusion::ToRange, range_cull: RangeCulling::Off, ..Default::default() };
        let volume = build(&caster, &light, options);
        assert!(volume.ranges().far_cap_indices > 0, "offset {offset}: no far cap");
        for t in volume.triangles(volume.ranges().far_cap()) {
            let t = t.map(|v| DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64));
            let d = distance_to_triangle(t, l.as_dvec3());
            assert!(d > 4.0, "offset {offset}: a far cap triangle is {d} from the light, inside its range 4");
        }
    }
}

/// On real scans too, where few fixed clusters come out uniform, the clustered silhouette and
/// the default (auto) one equal the linear one, record for record, and so do the volumes.
#[cfg(feature = "obj")]
#[test]
fn clustered_and_auto_equal_linear_on_scans() {
    use shadow_volume::mesh::{load_path, weld};
    for name in ["bunny.obj", "elephant.off"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures").join(name);
        let mesh = weld::weld(&load_path(&path).unwrap(), weld::Weld::Exact).unwrap().mesh;
        let caster = ShadowCaster::new(&mesh);
        let bounds = mesh.bounds();
        let (center, size) = ((bounds.min + bounds.max) * 0.5, bounds.size().length());
        let mut state = 777u64;
        let mut rand = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        let (mut a, mut b) = (VolumeScratch::new(), VolumeScratch::new());
        let (mut va, mut vb) = (VolumeBuffers::new(), VolumeBuffers::new());
        for i in 0..24 {
            let v = Vec3::new(rand(), rand(), rand());
            let light = match i % 3 {
                0 => Light::directional(v).unwrap(),
                1 => Light::point(center + v * 2.0 * size).unwrap(),
                _ => Light::point(center + v * 0.6 * size).unwrap(), // among the folds
            };
            for caps in [Caps::ZPass, Caps::ZFail] {
                let linear = VolumeOptions { caps, silhouette: SilhouetteMethod::Linear, ..Default::default() };
                caster.build(&light, &linear, &mut a, &mut va).unwrap();
                for silhouette in [SilhouetteMethod::Clustered, SilhouetteMethod::Auto] {
                    caster.build(&light, &VolumeOptions { silhouette, ..linear }, &mut b, &mut vb).unwrap();
                    assert_eq!(a.silhouette(), b.silhouette(), "{name}, {light:?}, {silhouette:?}");
                    assert_eq!(a.lit_faces(), b.lit_faces());
                    assert_eq!(va, vb);
                }
            }
        }
    }
}
