//! Ray-traced ground truth: watertightness, agreement with brute force, and shadow images of
//! configurations whose shadows are worked out by hand.
#![cfg(feature = "truth")]

use std::collections::HashSet;

use glam::camera::rh::{proj, view};
use glam::{DVec3, Mat4, Vec3, Vec4};
use shadow_volume::Mesh;
use shadow_volume::mesh::shapes;
use shadow_volume::verify::truth::{
    DepthRange, RayScene, TruthError, TruthImage, TruthParams, shadow_truth, shadow_truth_with_threads,
};

/// SplitMix64: a tiny deterministic generator, so failures reproduce.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
    fn in_ball(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(self.range(-1.0, 1.0), self.range(-1.0, 1.0), self.range(-1.0, 1.0));
            if v.length_squared() <= 1.0 && v.length_squared() > 1e-6 {
                return v;
            }
        }
    }
}

fn scene_of(mesh: &Mesh) -> RayScene {
    RayScene::new(mesh.positions(), mesh.triangles()).expect("valid mesh")
}

fn edges(mesh: &Mesh) -> Vec<(u32, u32)> {
    let mut set = HashSet::new();
    for t in mesh.triangles() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            set.insert((a.min(b), a.max(b)));
        }
    }
    let mut edges: Vec<_> = set.into_iter().collect();
    edges.sort_unstable();
    edges
}

// ---------------------------------------------------------------------------------------------
// Watertightness

/// Points on vertices and edges of a closed icosphere, each targeted from outside (random
/// origins in the visible cone, exact and slightly jittered aim) and from the centre.
#[test]
fn rays_at_vertices_and_edges_of_a_closed_icosphere_never_leak() {
    let centre = Vec3::new(0.3, -0.2, 0.1);
    let radius = 1.5;
    let mesh = shapes::icosphere(centre, radius, 3);
    let scene = scene_of(&mesh);
    let p = mesh.positions();
    let mut rng = Rng(7);
    let mut targets: Vec<Vec3> = p.to_vec();
    for (a, b) in edges(&mesh) {
        let (a, b) = (p[a as usize], p[b as usize]);
        targets.push(a.lerp(b, 0.5));
        targets.push(a.lerp(b, rng.unit()));
    }
    let mut rays = 0;
    for &target in &targets {
        let outward = (target - centre).normalize();
        for jitter_aim in [false, true] {
            let aim = if jitter_aim { target + rng.in_ball() * 1e-6 * radius } else { target };
            // An origin outside, within 60 degrees of the outward normal.
            let side = (outward + rng.in_ball() * 0.8).normalize();
            let side = if side.dot(outward) > 0.5 { side } else { outward };
            let origin = target + side * rng.range(0.5, 4.0);
            let dir = aim - origin;
            let hit = scene.first_hit(origin, dir, f32::INFINITY);
            let hit = hit.unwrap_or_else(|| panic!("leak: from {origin} at {aim}"));
            assert!((origin + dir * hit.t).distance(target) < 1e-3, "hit far from the target");
            assert!(scene.occluded(origin, dir, 0.0, 2.0), "occlusion leak: from {origin} at {aim}");
            rays += 2;
        }
        // From the centre outward, exactly through the point and with a jittered origin.
        for origin in [centre, centre + rng.in_ball() * 1e-3] {
            let dir = target - origin;
            let hit = scene.first_hit(origin, dir, f32::INFINITY);
            let hit = hit.unwrap_or_else(|| panic!("leak from inside towards {target}"));
            assert!((hit.t - 1.0).abs() < 2e-2, "inside hit at t = {}", hit.t);
            assert!(scene.occluded(origin, dir, 0.0, f32::INFINITY));
            rays += 2;
        }
    }
    assert!(rays > 10_000, "only {rays} rays");
}

/// Rays grazing past the sphere's silhouette miss: the vertex test above is not passing just
/// because every ray hits.
#[test]
fn rays_beside_the_icosphere_miss() {
    let scene = scene_of(&shapes::icosphere(Vec3::ZERO, 1.0, 2));
    let mut rng = Rng(11);
    for _ in 0..500 {
        let dir = rng.in_ball().normalize();
        let perpendicular = dir.any_orthonormal_vector();
        let origin = perpendicular * rng.range(1.01, 3.0) - dir * 5.0;
        assert!(scene.first_hit(origin, dir, f32::INFINITY).is_none());
        assert!(!scene.occluded(origin, dir, 0.0, f32::INFINITY));
    }
}

// ---------------------------------------------------------------------------------------------
// Agreement with an independent brute-force intersector

/// Möller–Trumbore in f64: (t, smallest barycentric) of a hit with t >= 0.
fn brute_triangle(o: DVec3, d: DVec3, [a, b, c]: [DVec3; 3]) -> Option<(f64, f64)> {
    let (e1, e2) = (b - a, c - a);
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det.abs() < 1e-300 {
        return None;
    }
    let s = o - a;
    let u = s.dot(pv) / det;
    let q = s.cross(e1);
    let v = d.dot(q) / det;
    let t = e2.dot(q) / det;
    let margin = u.min(v).min(1.0 - u - v);
    Some((t, margin))
}

struct Brute {
    tris: Vec<[DVec3; 3]>,
}

impl Brute {
    fn new(mesh: &Mesh) -> Brute {
        let p = mesh.positions();
        Brute { tris: mesh.triangles().iter().map(|t| t.map(|i| p[i as usize].as_dvec3())).collect() }
    }
    /// All (t, margin) of hits with margin > -tol and t in [lo - tol, hi + tol].
    fn hits(&self, o: Vec3, d: Vec3, lo: f32, hi: f32, tol: f64) -> Vec<(f64, f64, usize)> {
        let (o, d) = (o.as_dvec3(), d.as_dvec3());
        self.tris
            .iter()
            .enumerate()
            .filter_map(|(i, &t)| brute_triangle(o, d, t).map(|(t, m)| (t, m, i)))
            .filter(|&(t, m, _)| m > -tol && t >= lo as f64 - tol && t <= hi as f64 + tol)
            .collect()
    }
}

fn mixed_scene() -> Mesh {
    Mesh::merge(&[
        shapes::icosphere(Vec3::new(0.5, 0.0, 0.0), 1.0, 2),
        shapes::grid(8, 6.0, -1.5),
        shapes::cuboid(Vec3::new(-2.0, -1.0, -1.0), Vec3::new(-1.0, 1.5, 0.5)),
    ])
    .unwrap()
}

#[test]
fn first_hit_and_occluded_agree_with_brute_force() {
    let mesh = mixed_scene();
    let scene = scene_of(&mesh);
    let brute = Brute::new(&mesh);
    let mut rng = Rng(3);
    let tol = 1e-4;
    let (mut hits, mut misses) = (0, 0);
    for i in 0..3000 {
        let origin = Vec3::new(rng.range(-4.0, 4.0), rng.range(-3.0, 3.0), rng.range(-4.0, 4.0));
        // Aim at the scene half the time, so hits are common; lengths vary.
        let dir = if i % 2 == 0 { rng.in_ball() * 3.0 - origin } else { rng.in_ball() * rng.range(0.1, 10.0) };
        let t_max = if i % 3 == 0 { f32::INFINITY } else { rng.range(0.0, 2.0) };
        let candidates = brute.hits(origin, dir, 0.0, t_max, tol);
        // Clear hits: inside the triangle and the t range by more than the tolerance.
        let clear: Vec<_> =
            candidates.iter().filter(|&&(t, m, _)| m > tol && t > tol && t < t_max as f64 - tol * (1.0 + t)).collect();
        let got = scene.first_hit(origin, dir, t_max);
        match got {
            Some(hit) => {
                hits += 1;
                assert!(hit.t >= 0.0 && hit.t <= t_max);
                let nearest = candidates.iter().map(|c| c.0).fold(f64::INFINITY, f64::min);
                assert!(
                    (hit.t as f64 - nearest).abs() <= tol * (1.0 + nearest),
                    "ray {i}: bvh t {} brute t {nearest}",
                    hit.t
                );
                // Barycentrics reproduce the hit point.
                let [a, b, c] = scene.triangle(hit.triangle).unwrap();
                let w = hit.barycentrics;
                assert!((w.x + w.y + w.z - 1.0).abs() < 1e-4);
                let from_bary = w.x * a + w.y * b + w.z * c;
                assert!(from_bary.distance(origin + dir * hit.t) < 1e-3 * (1.0 + dir.length() * hit.t));
                assert!(candidates.iter().any(|c| c.2 == hit.triangle as usize), "ray {i}: phantom triangle");
            }
            None => {
                misses += 1;
                assert!(clear.is_empty(), "ray {i}: bvh missed a clear hit {:?}", clear[0]);
            }
        }
        assert_eq!(scene.occluded(origin, dir, 0.0, t_max), got.is_some(), "ray {i}");
        // An interval that starts past the first hit.
        let t_min = rng.range(0.0, 1.5);
        let later: Vec<_> = candidates.iter().filter(|c| c.0 >= t_min as f64 - tol).collect();
        let clear_later = clear.iter().any(|c| c.0 > t_min as f64 + tol);
        let occluded = scene.occluded(origin, dir, t_min, t_max);
        if clear_later {
            assert!(occluded, "ray {i}: missed a clear hit after t_min");
        }
        if later.is_empty() {
            assert!(!occluded, "ray {i}: occluded by nothing after t_min");
        }
    }
    assert!(hits > 500 && misses > 500, "hits {hits} misses {misses}");
}

// ---------------------------------------------------------------------------------------------
// Shadow images

/// An orthographic camera looking straight down from y = 10, image up = -z, right = +x, so
/// pixel (x, y) sees world (-h + 2h(x + 0.5)/W, ·, -h + 2h(y + 0.5)/H).
fn top_down(half: f32, width: u32, height: u32, light: Vec4) -> TruthParams {
    let projection = proj::directx::orthographic(-half, half, -half, half, 0.1, 20.0);
    let v = view::look_at_mat4(Vec3::new(0.0, 10.0, 0.0), Vec3::ZERO, Vec3::NEG_Z);
    TruthParams {
        inverse_view_projection: (projection * v).inverse(),
        depth_range: DepthRange::ZeroToOne,
        width,
        height,
        light,
    }
}

fn pixel_world_xz(params: &TruthParams, half: f32, x: u32, y: u32) -> (f32, f32) {
    let wx = -half + 2.0 * half * (x as f32 + 0.5) / params.width as f32;
    let wz = -half + 2.0 * half * (y as f32 + 0.5) / params.height as f32;
    (wx, wz)
}

/// A cube spanning y in [1, 2] over a ground grid at y = 0.
fn cube_over_ground(ground: f32) -> Mesh {
    Mesh::merge(&[shapes::cuboid(Vec3::new(-0.5, 1.0, -0.5), Vec3::new(0.5, 2.0, 0.5)), shapes::grid(24, ground, 0.0)])
        .unwrap()
}

/// Counts of (ground lit, ground shadowed, cube) pixels, checking each ground pixel against
/// `in_shadow` (with `margin` around the boundary left unchecked via `near_edge`).
fn check_ground(
    image: &TruthImage,
    params: &TruthParams,
    half: f32,
    in_shadow: impl Fn(f32, f32) -> bool,
    near_edge: impl Fn(f32, f32) -> bool,
) -> (usize, usize, usize) {
    let (mut lit, mut shadowed, mut cube) = (0, 0, 0);
    for y in 0..params.height {
        for x in 0..params.width {
            let px = image.pixel(x, y).unwrap();
            let (wx, wz) = pixel_world_xz(params, half, x, y);
            assert!(px.covered, "pixel ({x}, {y}) uncovered");
            if wx.abs() < 0.5 && wz.abs() < 0.5 {
                // The cube's top face, facing the light with nothing above it.
                assert!((px.position.y - 2.0).abs() < 1e-4 && !px.shadowed, "cube top at ({x}, {y})");
                cube += 1;
                continue;
            }
            if (wx.abs() - 0.5).abs() < 0.05 || (wz.abs() - 0.5).abs() < 0.05 {
                continue; // the cube's outline
            }
            // The primary ray really lands where the pixel convention says.
            assert!(px.position.distance(Vec3::new(wx, 0.0, wz)) < 1e-4, "pixel ({x}, {y}) at {}", px.position);
            assert!(px.normal.distance(Vec3::Y) < 1e-6, "{}", px.normal);
            if near_edge(wx, wz) {
                continue;
            }
            assert_eq!(px.shadowed, in_shadow(wx, wz), "ground ({wx}, {wz}) pixel ({x}, {y})");
            assert!(!px.back_facing_light);
            if px.shadowed { shadowed += 1 } else { lit += 1 }
        }
    }
    (lit, shadowed, cube)
}

#[test]
fn point_light_shadow_of_a_cube_on_the_ground_matches_hand_geometry() {
    // Light at height 5: the top corners (y = 2, |x| = 0.5) project to 0.5 · 5 / 3 = 5/6 on the
    // ground and the bottom ones to 0.625, so the shadow is the square max(|x|, |z|) < 5/6.
    let half = 2.0;
    let scene = scene_of(&cube_over_ground(2.0 * half));
    let params = top_down(half, 48, 40, Vec4::new(0.0, 5.0, 0.0, 1.0));
    let image = shadow_truth(&scene, &params).unwrap();
    let edge = 5.0 / 6.0;
    let (lit, shadowed, cube) = check_ground(
        &image,
        &params,
        half,
        |x, z| x.abs().max(z.abs()) < edge,
        |x, z| (x.abs().max(z.abs()) - edge).abs() < 0.03,
    );
    assert!(lit > 500 && shadowed > 50 && cube > 50, "{lit} {shadowed} {cube}");
}

#[test]
fn oblique_directional_light_shadow_matches_hand_geometry() {
    // Light travelling along (1, -1, 0): a cube point (x, y, z) lands at (x + y, 0, z), so the
    // shadow is 0.5 < x < 2.5, |z| < 0.5.
    let half = 3.0;
    let scene = scene_of(&cube_over_ground(2.0 * half));
    let params = top_down(half, 60, 60, Vec4::new(-1.0, 1.0, 0.0, 0.0));
    let image = shadow_truth(&scene, &params).unwrap();
    let (lit, shadowed, cube) = check_ground(
        &image,
        &params,
        half,
        |x, z| x > 0.5 && x < 2.5 && z.abs() < 0.5,
        |x, z| (x - 2.5).abs() < 0.05 || (z.abs() - 0.5).abs() < 0.05,
    );
    assert!(lit > 500 && shadowed > 50 && cube > 50, "{lit} {shadowed} {cube}");
}

#[test]
fn light_between_occluder_and_ground_casts_no_shadow() {
    // The segment to the light ends at the light: a cube above it must not shadow the ground.
    let half = 2.0;
    let scene = scene_of(&cube_over_ground(2.0 * half));
    let params = top_down(half, 32, 32, Vec4::new(0.0, 0.5, 0.0, 1.0));
    let image = shadow_truth(&scene, &params).unwrap();
    // Seen from above, the cube's top faces away from a light below it.
    let (lit, shadowed) = check_ground_allowing_dark_cube(&image, &params, half);
    assert!(lit > 500 && shadowed == 0);
}

fn check_ground_allowing_dark_cube(image: &TruthImage, params: &TruthParams, half: f32) -> (usize, usize) {
    let (mut lit, mut shadowed) = (0, 0);
    for y in 0..params.height {
        for x in 0..params.width {
            let px = image.pixel(x, y).unwrap();
            let (wx, wz) = pixel_world_xz(params, half, x, y);
            if wx.abs() < 0.55 && wz.abs() < 0.55 {
                if wx.abs() < 0.45 && wz.abs() < 0.45 {
                    assert!(px.back_facing_light && px.shadowed, "cube top lit from below at ({x}, {y})");
                }
                continue;
            }
            if px.shadowed { shadowed += 1 } else { lit += 1 }
        }
    }
    (lit, shadowed)
}

#[test]
fn segment_stops_short_of_a_point_on_a_surface() {
    let scene = scene_of(&shapes::grid(4, 2.0, 0.0));
    let origin = Vec3::new(0.1, 1.0, 0.2);
    let on_grid = Vec3::new(0.3, 0.0, -0.1);
    assert!(scene.occluded(origin, on_grid - origin, 0.0, 1.0));
    assert!(!scene.occluded(origin, on_grid - origin, 0.0, 1.0 - 1e-4));
    assert!(!scene.occluded(origin, on_grid - origin, 1.0 + 1e-4, 2.0));
}

/// Perspective cameras with three projection conventions see the same scene; every ground
/// pixel is checked against the hand-computed shadow square, and every cube pixel against the
/// back-facing rule (only the top face faces the light above).
#[test]
fn perspective_cameras_in_all_depth_conventions_agree_with_hand_geometry() {
    let scene = scene_of(&cube_over_ground(8.0));
    let eye = Vec3::new(3.0, 4.0, 5.0);
    let v = view::look_at_mat4(eye, Vec3::new(0.0, 0.5, 0.0), Vec3::Y);
    let (fov, aspect) = (0.9, 4.0 / 3.0);
    let cases = [
        (proj::directx::perspective(fov, aspect, 0.5, 50.0), DepthRange::ZeroToOne),
        (proj::directx::perspective_infinite(fov, aspect, 0.5), DepthRange::ZeroToOne),
        (proj::directx::perspective_infinite_reverse(fov, aspect, 0.5), DepthRange::ZeroToOne),
        (proj::opengl::perspective(fov, aspect, 0.5, 50.0), DepthRange::NegOneToOne),
    ];
    let edge = 5.0 / 6.0;
    let mut images = Vec::new();
    for (projection, depth_range) in cases {
        let params = TruthParams {
            inverse_view_projection: (projection * v).inverse(),
            depth_range,
            width: 64,
            height: 48,
            light: Vec4::new(0.0, 5.0, 0.0, 1.0),
        };
        let image = shadow_truth(&scene, &params).unwrap();
        let (mut ground_lit, mut ground_dark, mut faces) = (0, 0, 0);
        for px in image.pixels().iter().filter(|p| p.covered) {
            assert!(px.normal.dot(eye - px.position) > 0.0, "normal not towards the viewer");
            if px.position.y.abs() < 1e-4 {
                let r = px.position.x.abs().max(px.position.z.abs());
                if (r - edge).abs() > 0.03 {
                    assert_eq!(px.shadowed, r < edge, "ground {}", px.position);
                    if px.shadowed { ground_dark += 1 } else { ground_lit += 1 }
                }
            } else {
                // A cube face: the light at (0, 5, 0) is above the top face and on the inner
                // side of every side face.
                assert_eq!(px.back_facing_light, px.normal.dot(Vec3::Y) < 0.999, "face {}", px.normal);
                assert_eq!(px.shadowed, px.back_facing_light);
                faces += 1;
            }
        }
        assert!(ground_lit > 500 && ground_dark > 20 && faces > 50, "{ground_lit} {ground_dark} {faces}");
        images.push(image);
    }
    // The same pixels are covered, shadowed and hit the same triangles in every convention.
    for other in &images[1..] {
        let differing = images[0]
            .pixels()
            .iter()
            .zip(other.pixels())
            .filter(|(a, b)| a.covered != b.covered || a.shadowed != b.shadowed || a.triangle != b.triangle)
            .count();
        assert!(differing <= 3, "{differing} pixels differ between conventions");
    }
}

#[test]
fn pixel_rays_follow_the_documented_convention() {
    let half = 2.0;
    let params = top_down(half, 8, 4, Vec4::new(0.0, 1.0, 0.0, 0.0));
    let ray = params.pixel_ray(0, 0).unwrap();
    // Row 0 at the top (-z here), pixel centres, near plane at 10 - 0.1.
    assert!(ray.origin.distance(Vec3::new(-2.0 + 0.25, 9.9, -2.0 + 0.5)) < 1e-5, "{}", ray.origin);
    assert!(ray.direction.distance(Vec3::NEG_Y) < 1e-6);
    assert!((ray.t_max - 19.9).abs() < 1e-3);
    let ray = params.pixel_ray(7, 3).unwrap();
    assert!(ray.origin.distance(Vec3::new(2.0 - 0.25, 9.9, 2.0 - 0.5)) < 1e-5, "{}", ray.origin);

    // Perspective, odd size: the centre pixel looks straight down the axis.
    let eye = Vec3::new(1.0, 2.0, 3.0);
    let forward = Vec3::new(0.0, 0.0, -1.0);
    let v = view::look_at_mat4(eye, eye + forward, Vec3::Y);
    for (projection, depth_range, far) in [
        (proj::directx::perspective(1.0, 1.0, 0.5, 40.0), DepthRange::ZeroToOne, Some(40.0)),
        (proj::opengl::perspective(1.0, 1.0, 0.5, 40.0), DepthRange::NegOneToOne, Some(40.0)),
        (proj::directx::perspective_infinite(1.0, 1.0, 0.5), DepthRange::ZeroToOne, None),
        (proj::directx::perspective_infinite_reverse(1.0, 1.0, 0.5), DepthRange::ZeroToOne, None),
    ] {
        let params = TruthParams {
            inverse_view_projection: (projection * v).inverse(),
            depth_range,
            width: 5,
            height: 5,
            light: Vec4::new(0.0, 1.0, 0.0, 0.0),
        };
        let ray = params.pixel_ray(2, 2).unwrap();
        assert!(ray.origin.distance(eye + forward * 0.5) < 1e-4, "{:?}: {}", depth_range, ray.origin);
        assert!(ray.direction.distance(forward) < 1e-5);
        match far {
            Some(far) => assert!((ray.t_max - (far - 0.5)).abs() < 0.05 * far, "t_max {}", ray.t_max),
            None => assert!(ray.t_max > 1e5, "t_max {}", ray.t_max),
        }
        // Row 0 is the top: the ray of the top-centre pixel points up.
        assert!(params.pixel_ray(2, 0).unwrap().direction.y > 0.1);
        assert!(params.pixel_ray(4, 2).unwrap().direction.x > 0.1);
    }
}

// ---------------------------------------------------------------------------------------------
// The back-facing-light rule

#[test]
fn ground_seen_from_below_is_back_facing_a_light_above_and_lit_by_one_below() {
    let half = 2.0;
    let scene = scene_of(&shapes::grid(6, 2.0 * half + 1.0, 0.0));
    let projection = proj::directx::orthographic(-half, half, -half, half, 0.1, 20.0);
    let v = view::look_at_mat4(Vec3::new(0.0, -10.0, 0.0), Vec3::ZERO, Vec3::Z);
    for (light, dark) in [(Vec4::new(0.0, 5.0, 0.0, 1.0), true), (Vec4::new(0.3, -5.0, 0.0, 1.0), false)] {
        let params = TruthParams {
            inverse_view_projection: (projection * v).inverse(),
            depth_range: DepthRange::ZeroToOne,
            width: 16,
            height: 16,
            light,
        };
        let image = shadow_truth(&scene, &params).unwrap();
        for px in image.pixels() {
            assert!(px.covered);
            assert!(px.normal.distance(Vec3::NEG_Y) < 1e-6, "normal not flipped towards the viewer below");
            assert_eq!(px.back_facing_light, dark);
            assert_eq!(px.shadowed, dark);
        }
    }
}

#[test]
fn convex_sphere_is_dark_exactly_where_its_facets_face_away_from_the_light() {
    // On a convex body an occlusion ray from a lit-side facet never re-enters the body, so
    // the only darkness is the back-facing rule, computed here from the facet vertices.
    let mesh = shapes::icosphere(Vec3::ZERO, 1.0, 2);
    let scene = scene_of(&mesh);
    let to_light = Vec3::new(1.0, 0.3, 0.2);
    let projection = proj::directx::perspective(0.8, 1.0, 0.5, 20.0);
    let v = view::look_at_mat4(Vec3::new(0.5, 0.5, 4.0), Vec3::ZERO, Vec3::Y);
    let params = TruthParams {
        inverse_view_projection: (projection * v).inverse(),
        depth_range: DepthRange::ZeroToOne,
        width: 48,
        height: 48,
        light: to_light.extend(0.0),
    };
    let image = shadow_truth(&scene, &params).unwrap();
    let (mut dark, mut lit) = (0, 0);
    for px in image.pixels().iter().filter(|p| p.covered) {
        let [a, b, c] = mesh.triangles()[px.triangle.unwrap() as usize].map(|i| mesh.positions()[i as usize]);
        let outward = (b - a).cross(c - a);
        assert!(outward.dot(px.normal) > 0.0, "a closed mesh is seen from outside");
        let faces_away = outward.dot(to_light) <= 0.0;
        assert_eq!(px.back_facing_light, faces_away);
        assert_eq!(px.shadowed, faces_away);
        if faces_away { dark += 1 } else { lit += 1 }
    }
    assert!(dark > 100 && lit > 100, "{dark} {lit}");
}

// ---------------------------------------------------------------------------------------------
// Threads, bad input

#[test]
fn thread_count_does_not_change_the_image() {
    let scene =
        scene_of(&Mesh::merge(&[cube_over_ground(8.0), shapes::icosphere(Vec3::new(2.0, 1.0, 1.0), 0.7, 2)]).unwrap());
    let projection = proj::directx::perspective_infinite_reverse(0.9, 1.5, 0.3);
    let v = view::look_at_mat4(Vec3::new(3.0, 4.0, 5.0), Vec3::ZERO, Vec3::Y);
    let params = TruthParams {
        inverse_view_projection: (projection * v).inverse(),
        depth_range: DepthRange::ZeroToOne,
        width: 45,
        height: 30,
        light: Vec4::new(1.0, 6.0, -0.5, 1.0),
    };
    let one = shadow_truth_with_threads(&scene, &params, 1).unwrap();
    assert!(one.pixels().iter().any(|p| p.shadowed) && one.pixels().iter().any(|p| p.covered && !p.shadowed));
    for threads in [0, 2, 3, 7, 100] {
        assert_eq!(shadow_truth_with_threads(&scene, &params, threads).unwrap(), one, "{threads} threads");
    }
}

#[test]
fn empty_scene_hits_nothing_and_renders_uncovered() {
    let scene = RayScene::new(&[], &[]).unwrap();
    assert_eq!(scene.triangle_count(), 0);
    assert!(scene.first_hit(Vec3::ZERO, Vec3::X, f32::INFINITY).is_none());
    assert!(!scene.occluded(Vec3::ZERO, Vec3::X, 0.0, f32::INFINITY));
    let image = shadow_truth(&scene, &top_down(1.0, 7, 5, Vec4::new(0.0, 1.0, 0.0, 1.0))).unwrap();
    assert_eq!(image.pixels().len(), 35);
    assert!(image.pixels().iter().all(|p| !p.covered && !p.shadowed && p.triangle.is_none()));
    // Vertices but no triangles.
    let scene = RayScene::new(&[Vec3::ONE], &[]).unwrap();
    assert!(scene.first_hit(Vec3::ZERO, Vec3::ONE, f32::INFINITY).is_none());
}

#[test]
fn non_finite_or_degenerate_rays_hit_nothing() {
    let scene = scene_of(&shapes::unit_cube());
    let o = Vec3::new(0.0, 0.0, 3.0);
    assert!(scene.first_hit(o, Vec3::NEG_Z, f32::INFINITY).is_some(), "control");
    for (origin, dir, t_max) in [
        (Vec3::NAN, Vec3::NEG_Z, f32::INFINITY),
        (o, Vec3::new(f32::NAN, 0.0, -1.0), f32::INFINITY),
        (o, Vec3::new(0.0, 0.0, f32::NEG_INFINITY), f32::INFINITY),
        (Vec3::new(0.0, 0.0, f32::INFINITY), Vec3::NEG_Z, f32::INFINITY),
        (o, Vec3::ZERO, f32::INFINITY),
        (o, Vec3::NEG_Z, f32::NAN),
        (o, Vec3::NEG_Z, -1.0),
    ] {
        assert!(scene.first_hit(origin, dir, t_max).is_none(), "{origin} {dir} {t_max}");
        assert!(!scene.occluded(origin, dir, 0.0, t_max), "{origin} {dir} {t_max}");
    }
    assert!(!scene.occluded(o, Vec3::NEG_Z, f32::NAN, 10.0));
    assert!(!scene.occluded(o, Vec3::NEG_Z, 5.0, 4.0), "empty interval");
    // Axis-aligned rays (zero and negative-zero components) through the cube.
    for dir in [Vec3::new(-0.0, 0.0, -1.0), Vec3::new(0.0, -0.0, -1.0), Vec3::new(-0.0, -0.0, -1.0)] {
        assert!(scene.first_hit(Vec3::new(0.2, -0.3, 3.0), dir, f32::INFINITY).is_some(), "{dir:?}");
    }
    // Tiny and huge direction lengths.
    for scale in [1e-12, 1e12] {
        let hit = scene.first_hit(o, Vec3::NEG_Z * scale, f32::INFINITY).unwrap();
        assert!((hit.t * scale - 2.5).abs() < 1e-5, "{scale}: t {}", hit.t);
    }
}

#[test]
fn invalid_scenes_and_parameters_are_typed_errors() {
    assert!(matches!(
        RayScene::new(&[Vec3::ZERO, Vec3::X], &[[0, 1, 2]]),
        Err(TruthError::IndexOutOfRange { triangle: 0, index: 2, vertices: 2 })
    ));
    assert!(matches!(
        RayScene::new(&[Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 0.0), Vec3::Y], &[[0, 1, 2]]),
        Err(TruthError::NonFinitePosition { vertex: 1 })
    ));
    let scene = scene_of(&shapes::unit_cube());
    let mut params = top_down(1.0, 4, 4, Vec4::new(0.0, 1.0, 0.0, 0.5));
    assert!(matches!(shadow_truth(&scene, &params), Err(TruthError::Light(_))));
    params.light = Vec4::ZERO;
    assert!(matches!(shadow_truth(&scene, &params), Err(TruthError::Light(_))));
    params.light = Vec4::new(0.0, 1.0, 0.0, 0.0);
    params.inverse_view_projection.x_axis.x = f32::NAN;
    assert!(matches!(shadow_truth(&scene, &params), Err(TruthError::NonFiniteMatrix)));
    // A singular matrix yields no rays rather than a panic; a zero-size image is empty.
    params.inverse_view_projection = Mat4::ZERO;
    assert!(shadow_truth(&scene, &params).unwrap().pixels().iter().all(|p| !p.covered));
    params = top_down(1.0, 0, 9, Vec4::new(0.0, 1.0, 0.0, 0.0));
    assert!(shadow_truth(&scene, &params).unwrap().pixels().is_empty());
}

#[test]
fn degenerate_triangles_do_not_panic_and_are_not_hit() {
    let positions = [Vec3::ZERO, Vec3::X, Vec3::new(2.0, 0.0, 0.0), Vec3::Y, Vec3::Z];
    // Collinear, repeated-vertex, and one real triangle.
    let scene = RayScene::new(&positions, &[[0, 1, 2], [3, 3, 3], [0, 1, 3]]).unwrap();
    let hit = scene.first_hit(Vec3::new(0.2, 0.2, 1.0), Vec3::NEG_Z, f32::INFINITY).unwrap();
    assert_eq!(hit.triangle, 2);
    assert!(scene.first_hit(Vec3::new(1.5, 0.0, 1.0), Vec3::NEG_Z, f32::INFINITY).is_none());
    assert!(scene.first_hit(Vec3::new(0.0, 1.0, 1.0), Vec3::NEG_Z, f32::INFINITY).is_some_and(|h| h.triangle == 2));
    assert_eq!(scene.normal(0), None);
    assert_eq!(scene.normal(1), None);
    assert_eq!(scene.normal(2), Some(Vec3::Z));
    // A scene of only degenerate triangles at one point.
    let scene = RayScene::new(&[Vec3::ONE], &[[0, 0, 0]]).unwrap();
    assert!(scene.first_hit(Vec3::ZERO, Vec3::ONE, f32::INFINITY).is_none());
}
