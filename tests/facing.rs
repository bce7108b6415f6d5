//! Facing decisions: the fast f32 path must never disagree with the facing rule (lit, back, or
//! in-plane within the band `β = 2⁻¹⁸` of a face's plane; see `shadow_volume::facing`), here
//! written from its definition with the exact orientation, checked on adversarial lights placed
//! within a few ulps of face planes.

use glam::{DVec3, Vec3, Vec4};
use proptest::prelude::*;
use shadow_volume::Casting;
use shadow_volume::caster::{ShadowCaster, SilhouetteMethod, VolumeOptions, VolumeScratch};
use shadow_volume::facing::{FaceSet, Facing, IN_PLANE_BAND, directional_facing_sign};
use shadow_volume::volume::VolumeBuffers;
use shadow_volume::{Light, Mesh, mesh::shapes};

fn exact_point_lit(a: Vec3, b: Vec3, c: Vec3, l: Vec3) -> bool {
    let k = |v: Vec3| robust::Coord3D { x: v.x as f64, y: v.y as f64, z: v.z as f64 };
    robust::orient3d(k(a), k(b), k(c), k(l)) < 0.0
}

/// The facing rule for triangle `a b c` and the homogeneous light `l`: `D` exact for point
/// lights (orient3d), in f64 for directional ones (within 2⁻⁵⁰·S); `None` within 2⁻²⁴
/// (relatively) of the band's edge, where either answer is right.
fn rule(a: Vec3, b: Vec3, c: Vec3, l: Vec4) -> Option<Facing> {
    let (a, b, c) = (a.as_dvec3(), b.as_dvec3(), c.as_dvec3());
    let k = |v: DVec3| robust::Coord3D { x: v.x, y: v.y, z: v.z };
    let q = l.truncate().as_dvec3();
    let d = if l.w == 0.0 { (b - a).cross(c - a).dot(q) } else { -robust::orient3d(k(a), k(b), k(c), k(q)) };
    let reach = |v: DVec3| if l.w == 0.0 { q.length() } else { (q - v).length() };
    let (ab, ac, bc) = ((b - a).length(), (c - a).length(), (c - b).length());
    let scale = (reach(a) * ab * ac).max(reach(b) * ab * bc).max(reach(c) * ac * bc);
    let band = IN_PLANE_BAND * scale;
    if (d.abs() - band).abs() <= band * 2f64.powi(-24) {
        None
    } else if d > band {
        Some(Facing::Lit)
    } else if d < -band {
        Some(Facing::Back)
    } else {
        Some(Facing::InPlane)
    }
}

/// Every face of `mesh` as the rule says (faces at the band's edge skipped).
fn assert_rule(mesh: &Mesh, lit: &FaceSet, l: Vec4) -> Result<(), TestCaseError> {
    for (f, t) in mesh.triangles().iter().enumerate() {
        let [a, b, c] = t.map(|i| mesh.positions()[i as usize]);
        if let Some(expected) = rule(a, b, c, l) {
            prop_assert_eq!(lit.facing(f as u32), expected, "face {} {:?}", f, l);
        }
    }
    Ok(())
}

/// Exact sign of ((b-a)x(c-a))·l for integer-valued input, in i128.
fn integer_sign(a: [i64; 3], b: [i64; 3], c: [i64; 3], l: [i64; 3]) -> i32 {
    let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]].map(i128::from);
    let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]].map(i128::from);
    let n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
    let s = n[0] * l[0] as i128 + n[1] * l[1] as i128 + n[2] * l[2] as i128;
    s.signum() as i32
}

#[test]
fn robust_sign_convention_and_light_in_plane() {
    let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y); // counter-clockwise seen from +z
    assert!(exact_point_lit(a, b, c, Vec3::Z));
    assert!(!exact_point_lit(a, b, c, -Vec3::Z));
    let mesh = Mesh::new(vec![a, b, c], vec![[0, 1, 2]]).unwrap();
    let caster = ShadowCaster::new(&mesh);
    let mut lit = FaceSet::new();
    for (light, expected) in [
        (Light::point(Vec3::new(0.2, 0.2, 1.0)).unwrap(), true),
        (Light::point(Vec3::new(0.2, 0.2, -1.0)).unwrap(), false),
        (Light::point(Vec3::new(5.0, -3.0, 0.0)).unwrap(), false), // in the plane: not lit
        (Light::directional(-Vec3::Z).unwrap(), true),             // travels down onto the face
        (Light::directional(Vec3::Z).unwrap(), false),
        (Light::directional(Vec3::X).unwrap(), false), // grazing: not lit
    ] {
        caster.classify(&light, &mut lit);
        assert_eq!(lit.contains(0), expected, "{light:?}");
    }
}

#[test]
fn directional_sign_matches_integer_arithmetic() {
    let mut state = 0x9e3779b97f4a7c15u64;
    let mut next = |range: i64| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % (2 * range as u64 + 1)) as i64 - range
    };
    for i in 0..20_000 {
        let range = if i % 2 == 0 { 8 } else { 1 << 20 };
        let [a, b, c] = [0; 3].map(|_| [next(range), next(range), next(range)]);
        // Half the time, a direction exactly in the plane: l = (b - a) * k.
        let l =
            if i % 4 == 1 { [b[0] - a[0], b[1] - a[1], b[2] - a[2]] } else { [next(range), next(range), next(range)] };
        let f = |v: [i64; 3]| v.map(|x| x as f32);
        assert_eq!(
            directional_facing_sign(f(a), f(b), f(c), f(l)),
            integer_sign(a, b, c, l),
            "{a:?} {b:?} {c:?} {l:?}"
        );
    }
}

/// A light a few ulps off a face's plane, on a random side.
fn near_plane_light(mesh: &Mesh, face: usize, u: f32, v: f32, ulps: i32, far: f32) -> Vec3 {
    let [a, b, c] = mesh.triangles()[face].map(|i| mesh.positions()[i as usize]);
    let n = (b - a).cross(c - a).normalize_or_zero();
    let in_plane = a + (b - a) * u * far + (c - a) * v * far;
    let nudge = |x: f32, k: i32| {
        let bits = x.to_bits() as i32;
        f32::from_bits((bits + k) as u32)
    };
    Vec3::new(nudge(in_plane.x, ulps * n.x.signum() as i32), nudge(in_plane.y, ulps * n.y.signum() as i32), in_plane.z)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn fast_path_agrees_with_the_rule_near_planes(
        level in 0u32..3,
        scale in prop_oneof![Just(1e-3f32), Just(1.0f32), Just(1e4f32)],
        offset in prop_oneof![Just(Vec3::ZERO), Just(Vec3::new(1e3, -2e3, 5e2)), Just(Vec3::splat(1e6))],
        face_seed in any::<u32>(), u in -3.0f32..3.0, v in -3.0f32..3.0, ulps in -4i32..4, far in 0.5f32..50.0,
    ) {
        let sphere = shapes::icosphere(offset, scale, level);
        let face = face_seed as usize % sphere.triangles().len();
        let caster = ShadowCaster::new(&sphere);
        let sphere = caster.mesh();
        let mut lit = FaceSet::new();
        let l = near_plane_light(sphere, face, u, v, ulps, far);
        prop_assume!(l.is_finite());
        let light = Light::point(l).unwrap();
        caster.classify(&light, &mut lit);
        assert_rule(sphere, &lit, light.homogeneous())?;
        // The same face against directions nearly in its plane.
        let [a, b, c] = sphere.triangles()[face].map(|i| sphere.positions()[i as usize]);
        let dir = ((b - a) * u + (c - a) * v).as_dvec3() + DVec3::splat(ulps as f64 * 1e-12);
        if let Ok(light) = Light::directional(-dir.as_vec3()) {
            caster.classify(&light, &mut lit);
            assert_rule(sphere, &lit, light.homogeneous())?;
        }
    }
}

/// Issue 11: coplanar lights no longer leave faces to a slow path; the band's inner edge
/// decides them in the fast path.
#[test]
fn fast_path_decides_generic_and_coplanar_lights() {
    let mesh = shapes::icosphere(Vec3::ZERO, 1.0, 4);
    let caster = ShadowCaster::new(&mesh);
    let mesh = caster.mesh();
    let mut lit = FaceSet::new();
    let generic = caster.classify(&Light::point(Vec3::new(3.1, 2.7, -1.3)).unwrap(), &mut lit);
    assert!(generic <= mesh.triangles().len() / 1000, "{generic} fallbacks");
    // A light in the plane of a face of a cube: that face's two triangles are in-plane, decided
    // without the per-face rule.
    let cube = shapes::unit_cube();
    let caster = ShadowCaster::new(&cube);
    let fallbacks = caster.classify(&Light::point(Vec3::new(0.5, 3.0, 2.0)).unwrap(), &mut lit);
    assert_eq!(lit.in_plane_count(), 2, "the +x face's two triangles are coplanar with the light");
    assert_eq!(fallbacks, 0);
}

/// Issue 8, item 4: with L = (ε, ε, ε, 0), ε = 2⁻¹⁴⁹, every product of the f32 dot product
/// underflows to a multiple of ε and the old bound `t·scale` rounded to 0, so the fast path said
/// lit (0 fallbacks) while the exact sign is −1. The normal is about (0.561, 0.561, −1.21).
#[test]
fn tiny_directional_light_gets_the_exact_sign() {
    let (a, b, c) = (Vec3::ZERO, Vec3::new(1.21, 0.0, 0.561), Vec3::new(1.0, -1.0, 0.0));
    let n = (b - a).cross(c - a);
    assert!((n - Vec3::new(0.561, 0.561, -1.21)).length() < 1e-6, "{n}");
    let mesh = Mesh::new(vec![a, b, c], vec![[0, 1, 2]]).unwrap();
    let caster = ShadowCaster::new(&mesh);
    let mut lit = FaceSet::new();
    let epsilon = f32::from_bits(1);
    let l = Vec3::splat(epsilon);
    assert_eq!(directional_facing_sign(a.to_array(), b.to_array(), c.to_array(), l.to_array()), -1);
    caster.classify(&Light::directional(-l).unwrap(), &mut lit);
    assert!(!lit.contains(0), "the exact sign is -1");
    // The same light scaled up by any power of two that f32 holds has the same sign.
    for k in [1, 20, 100, 149, 200, 276] {
        let l = Vec3::splat(2f64.powi(k - 149) as f32);
        caster.classify(&Light::directional(-l).unwrap(), &mut lit);
        assert!(!lit.contains(0), "2^{} scale", k - 149);
    }
}

/// A random f32 with a random exponent over the whole range (subnormals included).
fn wide_f32() -> impl Strategy<Value = f32> {
    (any::<bool>(), 1u32..(254 << 23)).prop_map(|(negative, bits)| {
        let x = f32::from_bits(bits);
        if negative { -x } else { x }
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    /// Directional lights of any magnitude, from subnormal to near f32::MAX, and point lights at
    /// huge or tiny coordinates: the fast path never disagrees with the rule.
    #[test]
    fn tiny_and_huge_lights_agree_with_exact(
        corners in prop::collection::vec(-4i32..5, 9),
        jitter in -1.0f32..1.0,
        direction in (-8i32..9, -8i32..9, -8i32..9),
        exponent in -160i32..128,
        point in (wide_f32(), wide_f32(), wide_f32()),
        mesh_scale in prop_oneof![Just(1.0f32), Just(1e-30), Just(1e30), Just(1e-38)],
        near_plane in any::<bool>(),
    ) {
        let v = |k: usize| Vec3::new(corners[k] as f32, corners[k + 1] as f32 + jitter, corners[k + 2] as f32) * mesh_scale;
        let (a, b, c) = (v(0), v(3), v(6));
        let mesh = Mesh::new(vec![a, b, c, -a], vec![[0, 1, 2], [3, 2, 1]]).unwrap();
        let caster = ShadowCaster::new(&mesh);
        let mesh = caster.mesh();
        let mut lit = FaceSet::new();
        // Half the time nearly in the face's plane, where the sign rests on the last bits.
        let scale = 2f64.powi(exponent);
        let (e1, e2) = ((b - a).as_dvec3(), (c - a).as_dvec3());
        let integer = DVec3::new(direction.0 as f64, direction.1 as f64, direction.2 as f64);
        let raw = if near_plane { (e1 * integer.x + e2 * integer.y) / mesh_scale as f64 + integer * 1e-7 } else { integer };
        let d = (raw * scale).as_vec3();
        if let Ok(light) = Light::from_homogeneous(d.extend(0.0)) {
            caster.classify(&light, &mut lit);
            assert_rule(mesh, &lit, light.homogeneous())?;
        }
        let l = Vec3::new(point.0, point.1, point.2);
        let light = Light::point(l).unwrap();
        caster.classify(&light, &mut lit);
        assert_rule(mesh, &lit, light.homogeneous())?;
    }
}

fn clustered_and_linear(mesh: &Mesh, light: &Light) -> [(shadow_volume::facing::FaceSet, VolumeBuffers); 2] {
    let caster = ShadowCaster::new(mesh);
    [SilhouetteMethod::Linear, SilhouetteMethod::Clustered].map(|silhouette| {
        let options = VolumeOptions { casting: Casting::TwoSided, silhouette, ..VolumeOptions::default() };
        let (mut scratch, mut volume) = (VolumeScratch::new(), VolumeBuffers::new());
        caster.build(light, &options, &mut scratch, &mut volume).unwrap();
        (scratch.lit_faces().clone(), volume)
    })
}

/// Issue 8, item 3: two faces, one tilted 1e-8 rad, and a sun grazing both. `acos` near 1 made
/// the tilt vanish, the cone said "all lit", and clustered and linear volumes differed. With the
/// in-plane band (2⁻¹⁸ ≈ 3.8e-6) both faces are now in-plane; the same scene scaled up to a
/// 1e-4 tilt (outside the band) again has one face lit and one not.
#[test]
fn grazing_sun_two_faces_clustered_equals_linear() {
    for (tilt, expected) in [(1e-8f32, (0, 2)), (1e-4, (1, 0))] {
        let positions = vec![
            Vec3::ZERO,
            Vec3::X,
            Vec3::Z,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(3.0, tilt, 0.0),
            Vec3::new(2.0, 0.0, 1.0),
        ];
        let mesh = Mesh::new(positions, vec![[0, 1, 2], [3, 4, 5]]).unwrap();
        let sun = Light::from_homogeneous(glam::Vec4::new(-1.0, -0.8 * tilt, 0.0, 0.0)).unwrap();
        let [(linear_lit, linear), (clustered_lit, clustered)] = clustered_and_linear(&mesh, &sun);
        assert_eq!((linear_lit.count(), linear_lit.in_plane_count()), expected, "tilt {tilt}");
        assert_eq!(clustered_lit, linear_lit);
        assert_eq!(clustered, linear);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Nearly flat sheets (normals within ~1e-8 rad of +y) under suns within ~1e-7 rad of
    /// grazing: the cluster cones must never claim a uniform facing that a face contradicts.
    #[test]
    fn grazing_suns_clustered_equals_linear(
        seed in any::<u64>(), bumps in prop_oneof![Just(1e-9f32), Just(1e-8), Just(1e-7)],
        azimuth in 0.0f32..6.3, elevation in -3e-8f32..3e-8,
    ) {
        let (mut positions, triangles) = shapes::grid(24, 2.0, 0.0).into_parts();
        let mut state = seed | 1;
        for p in &mut positions {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            p.y = bumps * ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5);
        }
        let mesh = Mesh::new(positions, triangles).unwrap();
        let sun = Light::from_homogeneous(glam::Vec4::new(azimuth.cos(), elevation, azimuth.sin(), 0.0)).unwrap();
        let [(linear_lit, linear), (clustered_lit, clustered)] = clustered_and_linear(&mesh, &sun);
        prop_assert_eq!(clustered_lit, linear_lit);
        prop_assert_eq!(clustered, linear);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// A flat grid (every cluster's cone has a near-zero half-angle) under lights whose height
    /// over it is about the in-plane band (`t·β` of their distance, `t` from 1/8 to 8): the
    /// cones must leave a cluster mixed whenever the band takes some of its faces, so the
    /// clustered facing and volume equal the linear ones.
    #[test]
    fn lights_at_the_bands_edge_clustered_equals_linear(
        x in -3.0f64..3.0, z in -3.0f64..3.0, t in -3.0f64..3.0, directional in any::<bool>(),
    ) {
        let mesh = shapes::grid(32, 2.0, 0.0);
        let relative = IN_PLANE_BAND * 2f64.powf(t);
        let light = if directional {
            let towards = DVec3::new(x, 0.0, z).normalize_or(DVec3::X) + DVec3::Y * relative * 1.5;
            Light::from_homogeneous(towards.as_vec3().extend(0.0)).unwrap()
        } else {
            Light::point(DVec3::new(x, relative * DVec3::new(x, 0.0, z).length().max(0.5), z).as_vec3()).unwrap()
        };
        let [(linear_lit, linear), (clustered_lit, clustered)] = clustered_and_linear(&mesh, &light);
        prop_assert_eq!(&clustered_lit, &linear_lit);
        prop_assert_eq!(clustered, linear);
    }
}

/// The meshes the kernels are compared on: every fixture (those whose format is compiled in),
/// the shapes of `mesh::shapes`, and the scans named in `SHADOW_VOLUME_SCANS` (paths separated
/// by `:`; `scripts/fetch-scans` prints CGAL's), each as the caster orders it.
fn kernel_meshes() -> Vec<(String, ShadowCaster)> {
    use glam::Mat4;
    let mut meshes: Vec<(String, Mesh)> = vec![
        ("cuboid".into(), shapes::cuboid(Vec3::new(-1.0, 0.5, 2.0), Vec3::new(3.0, 1.5, 2.25))),
        ("unit cube".into(), shapes::unit_cube()),
        ("icosphere".into(), shapes::icosphere(Vec3::new(3.0, -1.0, 2.0), 1.5, 4)),
        ("uv sphere".into(), shapes::uv_sphere(Vec3::ZERO, 2.0, 17, 23)),
        ("torus".into(), shapes::torus(2.0, 0.5, 37, 19)),
        ("large torus".into(), shapes::large_torus(20_000)),
        ("disjoint spheres".into(), shapes::disjoint_spheres(5)),
        ("open cylinder".into(), shapes::open_cylinder(1.0, 3.0, 29)),
        ("book".into(), shapes::book()),
        ("inward sphere".into(), shapes::inward_sphere(3)),
        ("grid".into(), shapes::grid(13, 4.0, 0.5)),
        ("fence".into(), shapes::fence(7, 0.3, 0.1, 2.0)),
        ("unwelded cube".into(), shapes::unwelded(&shapes::unit_cube())),
        ("moved torus".into(), shapes::moved(&shapes::torus(2.0, 0.5, 24, 12), Mat4::from_rotation_x(0.7))),
    ];
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures");
    let mut fixtures = vec!["elephant.off", "elephant-with-holes.off"];
    if cfg!(feature = "obj") {
        fixtures.push("bunny.obj");
    }
    if cfg!(feature = "gltf") {
        fixtures.extend(["hierarchy.glb", "hierarchy.gltf"]);
    }
    let scans = std::env::var("SHADOW_VOLUME_SCANS").unwrap_or_default();
    let paths = fixtures
        .iter()
        .map(|f| format!("{dir}/{f}"))
        .chain(scans.split(':').filter(|p| !p.is_empty()).map(String::from));
    for path in paths {
        let mesh = shadow_volume::mesh::load_path(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
        meshes.push((path.rsplit('/').next().unwrap_or(&path).to_string(), mesh));
    }
    meshes.into_iter().map(|(name, mesh)| (name, ShadowCaster::new(&mesh))).collect()
}

/// Lights for `mesh`: random points about it and random directions, and lights on the band's
/// edges: for random faces, a point in the face's plane and then moved off it by `t·β·S/|n|`
/// with `t` just inside, at and just outside ±1 (so that the face's plane passes within about
/// `2⁻¹⁸` of the light), plus lights exactly in a face's plane.
fn kernel_lights(mesh: &Mesh, seed: u64) -> Vec<Light> {
    let mut state = seed | 1;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let bounds = mesh.bounds();
    let (center, size) = (bounds.center().as_dvec3(), (bounds.size().length() as f64).max(1e-3));
    let mut lights = Vec::new();
    for _ in 0..8 {
        let direction = DVec3::new(next() - 0.5, next() - 0.5, next() - 0.5);
        let distance = size * 10f64.powf(next() * 2.0 - 1.0);
        lights.extend(Light::point((center + direction * distance).as_vec3()).ok());
        lights.extend(Light::directional(direction.as_vec3()).ok());
    }
    let positions = mesh.positions();
    for _ in 0..24 {
        let face = (next() * mesh.triangles().len() as f64) as usize % mesh.triangles().len();
        let [a, b, c] = mesh.triangles()[face].map(|i| positions[i as usize].as_dvec3());
        let n = (b - a).cross(c - a);
        if n.length() == 0.0 {
            continue;
        }
        let p = a + (b - a) * (next() * 4.0 - 1.5) + (c - a) * (next() * 4.0 - 1.5);
        let (ab, ac, bc) = ((b - a).length(), (c - a).length(), (c - b).length());
        let s = ((p - a).length() * ab * ac).max((p - b).length() * ab * bc).max((p - c).length() * ac * bc);
        for t in [0.0, 1.0, -1.0, 1.0 - 1e-6, -(1.0 - 1e-6), 1.0 + 1e-6, -(1.0 + 1e-6), 0.5, 2.0] {
            let height = t * IN_PLANE_BAND * s / n.length();
            lights.extend(Light::point((p + n.normalize() * height).as_vec3()).ok());
        }
        // Directions along the plane, tilted to the band's edges (S = |l|·max edge product).
        let along = ((b - a) * (next() - 0.5) + (c - a) * (next() - 0.5)).normalize();
        let largest = (ab * ac).max(ab * bc).max(ac * bc);
        for t in [0.0, 1.0, -1.0, 1.0 + 1e-6, -(1.0 - 1e-6)] {
            let tilt = t * IN_PLANE_BAND * largest / n.length();
            lights.extend(Light::directional((-(along + n.normalize() * tilt)).as_vec3()).ok());
        }
    }
    lights
}

/// Issue 20: the SIMD facing kernel decides every face exactly as the scalar one, lit, back or
/// in-plane, and leaves the same faces to the per-face rule, on every fixture, every shape,
/// random lights and lights on the band's edges.
#[test]
fn simd_and_scalar_facing_kernels_agree_bit_for_bit() {
    use shadow_volume::facing::FacingKernel;
    let (mut simd, mut scalar) = (FaceSet::new(), FaceSet::new());
    let (mut lights_tried, mut in_plane_seen, mut fallbacks_seen) = (0, 0, 0);
    for (k, (name, caster)) in kernel_meshes().into_iter().enumerate() {
        for light in kernel_lights(caster.mesh(), 0x9e37_79b9 + k as u64) {
            let simd_fallbacks = caster.classify_with(FacingKernel::Simd, &light, &mut simd);
            let scalar_fallbacks = caster.classify_with(FacingKernel::Scalar, &light, &mut scalar);
            assert_eq!(simd_fallbacks, scalar_fallbacks, "{name}, {light:?}: faces left to the per-face rule");
            if simd != scalar {
                let face = (0..caster.mesh().triangles().len() as u32).find(|&f| simd.facing(f) != scalar.facing(f));
                panic!("{name}, {light:?}: first differing face {face:?}");
            }
            lights_tried += 1;
            in_plane_seen += simd.in_plane_count();
            fallbacks_seen += simd_fallbacks;
        }
    }
    assert!(lights_tried > 500, "{lights_tried} lights");
    assert!(
        in_plane_seen > 100 && fallbacks_seen > 10,
        "band edges reached: {in_plane_seen} in-plane, {fallbacks_seen} per-face"
    );
}

/// Issue 20: the silhouette that a build finds (linear and clustered) is exactly the records
/// of the definition, every record of the topology with a non-zero multiplicity, on every
/// kernel mesh, under every casting rule the mesh allows, with lights on the band's edges.
#[test]
fn built_silhouettes_are_the_definitions_records_on_every_kernel_mesh() {
    use shadow_volume::silhouette::{CastingRule, SilhouetteEdge};
    let sign = |casting: CastingRule, facing: Facing| match (casting, facing) {
        (CastingRule::BackFaces | CastingRule::TwoSided, Facing::Back) => 1,
        (CastingRule::LitFaces | CastingRule::TwoSided, Facing::Lit) => -1,
        _ => 0,
    };
    let mut scratch = VolumeScratch::new();
    let mut volume = VolumeBuffers::new();
    let (mut builds, mut edges_seen, mut in_plane_seen) = (0, 0, 0);
    for (k, (name, caster)) in kernel_meshes().into_iter().enumerate() {
        let castings: &[(Casting, CastingRule)] = if caster.is_closed() {
            &[
                (Casting::BackFaces, CastingRule::BackFaces),
                (Casting::LitFaces, CastingRule::LitFaces),
                (Casting::TwoSided, CastingRule::TwoSided),
            ]
        } else {
            &[(Casting::TwoSided, CastingRule::TwoSided)]
        };
        for light in kernel_lights(caster.mesh(), 0x51ed_270b + k as u64).into_iter().step_by(7) {
            for &(casting, rule) in castings {
                for silhouette in [SilhouetteMethod::Linear, SilhouetteMethod::Clustered] {
                    let options = VolumeOptions { casting, silhouette, ..VolumeOptions::zpass() };
                    caster.build(&light, &options, &mut scratch, &mut volume).unwrap();
                    let lit = scratch.lit_faces();
                    let s = |f: u32| sign(rule, lit.facing(f));
                    let topology = caster.topology();
                    let manifold = topology.manifold_edges().iter().map(|e| (e, s(e.faces[0]) - s(e.faces[1])));
                    let paired = topology.inconsistent_edges().iter().map(|e| (e, s(e.faces[0]) + s(e.faces[1])));
                    let single = topology.boundary_like_edges().iter().map(|e| (e, s(e.faces[0])));
                    let mut expected: Vec<SilhouetteEdge> = manifold
                        .chain(paired)
                        .chain(single)
                        .filter(|&(_, m)| m != 0)
                        .map(|(e, m)| SilhouetteEdge { v: e.v, multiplicity: m })
                        .collect();
                    let mut found = scratch.silhouette().to_vec();
                    expected.sort_unstable();
                    found.sort_unstable();
                    assert_eq!(found, expected, "{name}, {light:?}, {rule:?}, {silhouette:?}");
                    builds += 1;
                    edges_seen += found.len();
                    in_plane_seen += lit.in_plane_count();
                }
            }
        }
    }
    assert!(builds > 500 && edges_seen > 10_000 && in_plane_seen > 10, "{builds} builds, {edges_seen} edges");
}
