//! Lights at awkward places on closed meshes with exactly representable coordinates: on an edge,
//! at a vertex, inside a face, in a face's plane outside the face, and at the vertices of a voxel
//! staircase. Faces whose plane holds the light sweep flat prisms and cast under no rule, so the
//! volume stays closed, never extrudes a vertex at the light (no `(0, 0, 0, 0)`), has side
//! triangles of positive area, and winds exactly as the segment tests say.

use std::collections::HashMap;

use glam::{DVec3, DVec4, Vec3};
use shadow_volume::Casting;
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::{Mesh, shapes};
use shadow_volume::volume::{Caps, HVertex, VolumeBuffers};

fn build(caster: &ShadowCaster, light: &Light, casting: Casting, caps: Caps) -> VolumeBuffers {
    let mut volume = VolumeBuffers::new();
    let options = VolumeOptions { casting, caps, ..VolumeOptions::default() };
    caster.build(light, &options, &mut VolumeScratch::new(), &mut volume).unwrap();
    volume
}

/// Every directed edge is matched by its reverse, as a multiset.
fn assert_closed(volume: &VolumeBuffers, what: &str) {
    let mut balance: HashMap<(u32, u32), i64> = HashMap::new();
    for t in volume.indices().chunks_exact(3) {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *balance.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 };
        }
    }
    assert!(balance.values().all(|&n| n == 0), "{what}: the volume is not closed");
}

/// Three homogeneous points span a plane of projective space (a triangle of positive area)
/// exactly when some 3×3 minor of their 4×3 matrix is non-zero. Exact for small integers.
fn spans_a_plane(t: [HVertex; 3]) -> bool {
    let v = t.map(|p| DVec4::from_array(p.map(f64::from)));
    let minor = |i: usize, j: usize, k: usize| {
        let row = |p: DVec4| DVec3::new(p[i], p[j], p[k]);
        row(v[0]).dot(row(v[1]).cross(row(v[2])))
    };
    [minor(0, 1, 2), minor(0, 1, 3), minor(0, 2, 3), minor(1, 2, 3)].iter().any(|&m| m != 0.0)
}

fn orient(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> f64 {
    let k = |v: DVec3| robust::Coord3D { x: v.x, y: v.y, z: v.z };
    robust::orient3d(k(a), k(b), k(c), k(d))
}

/// Generalized winding number from signed solid angles (Van Oosterom and Strackee); points at
/// infinity stand in far along their direction from the light.
fn volume_winding(volume: &VolumeBuffers, light: DVec3, point: DVec3) -> f64 {
    let finite = |v: HVertex| {
        let p = DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64);
        if v[3] == 0.0 { light + p.normalize() * 1e9 } else { p }
    };
    let mut total = 0.0;
    for t in volume.triangles(volume.ranges().zfail()) {
        let [a, b, c] = t.map(|v| finite(v) - point);
        let (la, lb, lc) = (a.length(), b.length(), c.length());
        let denominator = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
        total += 2.0 * a.dot(b.cross(c)).atan2(denominator);
    }
    total / (4.0 * std::f64::consts::PI)
}

/// The winding the casting rule should give at `p`: the number of casting faces (strictly back,
/// strictly lit, or either for two-sided casting) that the segment from the light to `p`
/// crosses, decided with exact predicates.
fn expected_winding(mesh: &Mesh, light: DVec3, p: DVec3, casting: Casting) -> i32 {
    let mut count = 0;
    for t in mesh.triangles() {
        let [a, b, c] = t.map(|i| mesh.positions()[i as usize].as_dvec3());
        // robust: positive when the point is behind a counter-clockwise face.
        let side = orient(a, b, c, light);
        let casts = match casting {
            Casting::BackFaces => side > 0.0,
            Casting::LitFaces => side < 0.0,
            _ => side != 0.0,
        };
        let (x, y, z) = (orient(light, p, a, b), orient(light, p, b, c), orient(light, p, c, a));
        let through = (x > 0.0 && y > 0.0 && z > 0.0) || (x < 0.0 && y < 0.0 && z < 0.0);
        if casts && side * orient(a, b, c, p) < 0.0 && through {
            count += 1;
        }
    }
    count
}

/// The cube [0, 1]³ of issue 10: 12 outward triangles.
fn unit_cube() -> Mesh {
    shapes::cuboid(Vec3::ZERO, Vec3::ONE)
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Everything the brief asks of a volume for one light, under every casting rule that applies.
fn check_light(mesh: &Mesh, light: Vec3, what: &str) {
    let caster = ShadowCaster::new(mesh);
    let light = Light::point(light).unwrap();
    let l = light.homogeneous().truncate().as_dvec3();
    let bounds = mesh.bounds();
    let (lo, size) = (bounds.min.as_dvec3(), bounds.size().as_dvec3());
    for casting in [Casting::BackFaces, Casting::LitFaces, Casting::TwoSided] {
        let what = format!("{what}, {casting:?}");
        let volume = build(&caster, &light, casting, Caps::ZFail);
        assert_closed(&volume, &what);
        for (i, v) in volume.vertices().iter().enumerate() {
            assert!(v.iter().all(|c| c.is_finite()), "{what}: vertex {i} {v:?} is not finite");
            assert_ne!(*v, [0.0; 4], "{what}: vertex {i} is (0, 0, 0, 0)");
        }
        for t in volume.triangles(0..volume.ranges().side_indices as usize) {
            assert!(spans_a_plane(t), "{what}: side triangle {t:?} has zero area");
        }
        for t in volume.triangles(volume.ranges().zfail()) {
            assert!(spans_a_plane(t), "{what}: cap triangle {t:?} is degenerate");
        }
        let mut rng = Rng(7);
        for _ in 0..300 {
            let p = lo + DVec3::new(rng.next(), rng.next(), rng.next()) * size * 3.0 - size;
            let got = volume_winding(&volume, l, p);
            let want = expected_winding(mesh, l, p, casting);
            assert!((got - want as f64).abs() < 1e-3, "{what}: winding {got} at {p}, segment tests say {want}");
        }
    }
}

#[test]
fn cube_light_on_an_edge() {
    check_light(&unit_cube(), Vec3::new(0.5, 1.0, 1.0), "light on an edge");
}

#[test]
fn cube_light_at_a_vertex() {
    check_light(&unit_cube(), Vec3::new(1.0, 1.0, 1.0), "light at a vertex");
}

#[test]
fn cube_light_inside_a_face_and_in_a_face_plane() {
    check_light(&unit_cube(), Vec3::new(0.25, 1.0, 0.5), "light inside a face");
    check_light(&unit_cube(), Vec3::new(2.5, 1.0, 0.5), "light in a face's plane, outside it");
    check_light(&unit_cube(), Vec3::new(2.0, 1.0, 3.0), "light in two faces' planes");
}

/// A closed voxel staircase (columns of height 1, 2 and 3, two voxels deep): only boundary
/// squares, each two triangles, on an integer grid (full edges shared, no T-junctions).
pub fn staircase() -> Mesh {
    let filled = |x: i32, y: i32, z: i32| (0..3).contains(&x) && (0..2).contains(&z) && y >= 0 && y <= x;
    let mut positions: Vec<Vec3> = Vec::new();
    let mut index: HashMap<[i32; 3], u32> = HashMap::new();
    let mut vertex = |p: [i32; 3]| {
        *index.entry(p).or_insert_with(|| {
            positions.push(Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32));
            positions.len() as u32 - 1
        })
    };
    let mut triangles = Vec::new();
    for x in 0..3 {
        for y in 0..3 {
            for z in 0..2 {
                if !filled(x, y, z) {
                    continue;
                }
                for axis in 0..3 {
                    for side in [0, 1] {
                        let mut n = [x, y, z];
                        n[axis] += 2 * side - 1;
                        if filled(n[0], n[1], n[2]) {
                            continue;
                        }
                        // The square at offset `side` along `axis`, spanned by the other two axes
                        // in the order that winds counter-clockwise seen from outside.
                        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                        let (u, v) = if side == 1 { (u, v) } else { (v, u) };
                        let corner = |du: i32, dv: i32| {
                            let mut p = [x, y, z];
                            p[axis] += side;
                            p[u] += du;
                            p[v] += dv;
                            p
                        };
                        let q = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)].map(&mut vertex);
                        triangles.push([q[0], q[1], q[2]]);
                        triangles.push([q[0], q[2], q[3]]);
                    }
                }
            }
        }
    }
    Mesh::new(positions, triangles).unwrap()
}

#[test]
fn staircase_lights_at_integer_vertices() {
    let mesh = staircase();
    assert!(ShadowCaster::new(&mesh).is_closed());
    for light in [[2, 2, 1], [1, 1, 0], [2, 3, 2], [3, 3, 1], [1, 2, 1], [0, 1, 2], [3, 0, 0]] {
        let l = Vec3::new(light[0] as f32, light[1] as f32, light[2] as f32);
        check_light(&mesh, l, &format!("staircase, light at {light:?}"));
    }
}

#[cfg(all(feature = "truth", feature = "obj"))]
mod against_truth {
    use super::*;
    use shadow_volume::verify::compare::{Method, ProjectionKind, View};
    use shadow_volume::verify::run::{default_camera, default_ground_y, ground_quad, verify};

    fn no_gross(mesh: &Mesh, light: Vec3) {
        let caster = ShadowCaster::new(mesh);
        let bounds = mesh.bounds();
        let ground = ground_quad(bounds.center(), 60.0, default_ground_y(&bounds)).unwrap();
        let light = Light::point(light).unwrap();
        let (eye, target) = default_camera(&bounds);
        for kind in [ProjectionKind::ReverseZ, ProjectionKind::GlInfinite, ProjectionKind::DepthClamp] {
            let view = View::look_at(eye, target, Vec3::Y, 0.8, 0.05, 400.0, kind, 128, 96);
            for method in [Method::ZFail, Method::ZPass] {
                for casting in [Casting::Auto, Casting::TwoSided] {
                    let outcome = verify(&caster, Some(&ground), &light, &view, method, casting).unwrap();
                    assert!(outcome.figures.covered > 1000, "the view sees the scene");
                    assert_eq!(
                        outcome.figures.gross, 0,
                        "{light:?} {kind:?} {method:?} {casting:?}: {:?}",
                        outcome.figures
                    );
                }
            }
        }
    }

    #[test]
    fn cube_light_on_an_edge_matches_truth() {
        no_gross(&unit_cube(), Vec3::new(0.5, 1.0, 1.0));
    }

    #[test]
    fn cube_light_at_a_vertex_matches_truth() {
        no_gross(&unit_cube(), Vec3::new(1.0, 1.0, 1.0));
    }

    #[test]
    fn staircase_light_at_a_vertex_matches_truth() {
        no_gross(&staircase(), Vec3::new(2.0, 3.0, 2.0));
    }
}
