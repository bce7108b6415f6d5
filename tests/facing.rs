//! Facing decisions: the fast f32 path must never disagree with the exact predicate, checked
//! on adversarial lights placed within a few ulps of face planes.

use glam::{DVec3, Vec3};
use proptest::prelude::*;
use shadow_volume::facing::{FacePlanes, FaceSet, directional_facing_sign};
use shadow_volume::{Light, Mesh, mesh::shapes};

fn exact_point_lit(a: Vec3, b: Vec3, c: Vec3, l: Vec3) -> bool {
    let k = |v: Vec3| robust::Coord3D { x: v.x as f64, y: v.y as f64, z: v.z as f64 };
    robust::orient3d(k(a), k(b), k(c), k(l)) < 0.0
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
    let planes = FacePlanes::new(&mesh);
    let mut lit = FaceSet::new();
    for (light, expected) in [
        (Light::point(Vec3::new(0.2, 0.2, 1.0)).unwrap(), true),
        (Light::point(Vec3::new(0.2, 0.2, -1.0)).unwrap(), false),
        (Light::point(Vec3::new(5.0, -3.0, 0.0)).unwrap(), false), // in the plane: not lit
        (Light::directional(-Vec3::Z).unwrap(), true),             // travels down onto the face
        (Light::directional(Vec3::Z).unwrap(), false),
        (Light::directional(Vec3::X).unwrap(), false), // grazing: not lit
    ] {
        planes.classify(&mesh, &light, &mut lit);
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
    fn fast_path_agrees_with_exact_near_planes(
        level in 0u32..3,
        scale in prop_oneof![Just(1e-3f32), Just(1.0f32), Just(1e4f32)],
        offset in prop_oneof![Just(Vec3::ZERO), Just(Vec3::new(1e3, -2e3, 5e2)), Just(Vec3::splat(1e6))],
        face_seed in any::<u32>(), u in -3.0f32..3.0, v in -3.0f32..3.0, ulps in -4i32..4, far in 0.5f32..50.0,
    ) {
        let sphere = shapes::icosphere(offset, scale, level);
        let face = face_seed as usize % sphere.triangles().len();
        let planes = FacePlanes::new(&sphere);
        let mut lit = FaceSet::new();
        let l = near_plane_light(&sphere, face, u, v, ulps, far);
        prop_assume!(l.is_finite());
        let light = Light::point(l).unwrap();
        planes.classify(&sphere, &light, &mut lit);
        for (f, t) in sphere.triangles().iter().enumerate() {
            let [a, b, c] = t.map(|i| sphere.positions()[i as usize]);
            prop_assert_eq!(lit.contains(f as u32), exact_point_lit(a, b, c, l), "face {}", f);
        }
        // The same face against directions nearly in its plane.
        let [a, b, c] = sphere.triangles()[face].map(|i| sphere.positions()[i as usize]);
        let dir = ((b - a) * u + (c - a) * v).as_dvec3() + DVec3::splat(ulps as f64 * 1e-12);
        if let Ok(light) = Light::directional(-dir.as_vec3()) {
            planes.classify(&sphere, &light, &mut lit);
            for (f, t) in sphere.triangles().iter().enumerate() {
                let [a, b, c] = t.map(|i| sphere.positions()[i as usize].to_array());
                let exact = directional_facing_sign(a, b, c, light.homogeneous().truncate().to_array()) > 0;
                prop_assert_eq!(lit.contains(f as u32), exact, "face {}", f);
            }
        }
    }
}

#[test]
fn exact_fallbacks_are_rare_for_generic_lights_and_counted_for_coplanar_ones() {
    let mesh = shapes::icosphere(Vec3::ZERO, 1.0, 4);
    let planes = FacePlanes::new(&mesh);
    let mut lit = FaceSet::new();
    let generic = planes.classify(&mesh, &Light::point(Vec3::new(3.1, 2.7, -1.3)).unwrap(), &mut lit);
    assert!(generic <= mesh.triangles().len() / 1000, "{generic} fallbacks");
    // A light in the plane of a face of a cube must go to the exact path for that face.
    let cube = shapes::unit_cube();
    let planes = FacePlanes::new(&cube);
    let fallbacks = planes.classify(&cube, &Light::point(Vec3::new(0.5, 3.0, 2.0)).unwrap(), &mut lit);
    assert!(fallbacks >= 2, "the +x face's two triangles are coplanar with the light");
}
