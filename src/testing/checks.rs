//! Checks on a built volume: closed, every vertex a point of projective space, every triangle
//! spanning a plane, and the winding that exact segment tests on the mesh predict.

use glam::{DVec3, Vec3};

use crate::caster::{Casting, CastingRule};
use crate::caster::{ShadowCaster, VolumeBuildError, VolumeOptions, VolumeScratch};
use crate::facing::IN_PLANE_BAND;
use crate::geometry::triangle_distance;
use crate::light::Light;
use crate::mesh::Bounds;
use crate::volume::{self, Caps, HVertex, OpenEdge, VolumeBuffers};

/// What is wrong with a volume.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VolumeDefect {
    #[error("the volume could not be built: {0}")]
    Build(#[from] VolumeBuildError),
    #[error("the edge between volume vertices {a} and {b} is unmatched (balance {balance})")]
    Open { a: u32, b: u32, balance: i64 },
    #[error("volume vertex {vertex} {value:?} is not finite")]
    NonFinite { vertex: usize, value: HVertex },
    #[error("volume vertex {vertex} is (0, 0, 0, 0), which is no point")]
    Zero { vertex: usize },
    #[error("volume triangle {triangle} {vertices:?} spans no plane")]
    Degenerate { triangle: usize, vertices: [HVertex; 3] },
    #[error("winding number {got} at {point}, the segment tests say {expected}")]
    Winding { point: DVec3, got: f64, expected: i32 },
    /// The stencil differs from ray-traced truth away from every shadow boundary.
    #[cfg(feature = "truth")]
    #[error("{} gross mismatches against truth: {figures:?}", figures.gross)]
    Gross { figures: crate::verify::compare::Figures },
    #[cfg(feature = "truth")]
    #[error(transparent)]
    Verify(#[from] crate::verify::run::VerifyError),
}

/// Every directed edge of the volume is matched by its reverse, as a multiset (edges from a
/// vertex to itself, which [`check_triangles`] rejects, are skipped): [`volume::check_closed`]
/// on the whole index buffer.
pub fn check_closed(volume: &VolumeBuffers) -> Result<(), VolumeDefect> {
    volume::check_closed(volume.indices()).map_err(|OpenEdge { a, b, balance }| VolumeDefect::Open { a, b, balance })
}

/// Every vertex is finite and not `(0, 0, 0, 0)`.
pub fn check_vertices(volume: &VolumeBuffers) -> Result<(), VolumeDefect> {
    for (vertex, &value) in volume.vertices().iter().enumerate() {
        if !value.iter().all(|c| c.is_finite()) {
            return Err(VolumeDefect::NonFinite { vertex, value });
        }
        if value == [0.0; 4] {
            return Err(VolumeDefect::Zero { vertex });
        }
    }
    Ok(())
}

/// Every triangle spans a plane of projective space: some 3×3 minor of its three homogeneous
/// vertices is non-zero. Exact: each minor is an orientation determinant of f64 copies of f32
/// values.
pub fn check_triangles(volume: &VolumeBuffers) -> Result<(), VolumeDefect> {
    for (triangle, vertices) in volume.triangles(volume.ranges().zfail()).enumerate() {
        if !spans_a_plane(vertices) {
            return Err(VolumeDefect::Degenerate { triangle, vertices });
        }
    }
    Ok(())
}

fn spans_a_plane(t: [HVertex; 3]) -> bool {
    let minor = |i: usize, j: usize, k: usize| {
        let row = |p: HVertex| DVec3::new(p[i] as f64, p[j] as f64, p[k] as f64);
        orient(row(t[0]), row(t[1]), row(t[2]), DVec3::ZERO)
    };
    [minor(0, 1, 2), minor(0, 1, 3), minor(0, 2, 3), minor(1, 2, 3)].iter().any(|&m| m != 0.0)
}

/// Exact orientation: positive when `d` is behind the counter-clockwise triangle `a b c`.
fn orient(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> f64 {
    let k = |v: DVec3| robust::Coord3D { x: v.x, y: v.y, z: v.z };
    robust::orient3d(k(a), k(b), k(c), k(d))
}

/// `orient(L, x, y, z)` for the light `L`, exact. A directional light stands at infinity, where
/// the sign is that of `det[l; x − z; y − z]` (exact when those differences of f32 values are
/// exact in f64, which holds unless the coordinates span more than 2^29 in magnitude).
fn orient_light(light: &Light, x: DVec3, y: DVec3, z: DVec3) -> f64 {
    let l = light.homogeneous();
    if light.is_directional() {
        orient(l.truncate().as_dvec3(), x - z, y - z, DVec3::ZERO)
    } else {
        orient(l.truncate().as_dvec3(), x, y, z)
    }
}

/// The relative distance from a side plane below which a point counts as on it: 64 f32
/// rounding steps (2⁻¹⁸).
const SIDE_TOLERANCE: f64 = 64.0 * f32::EPSILON as f64 / 2.0;

/// The bound `|L − v| |p − v| |u − v|` on `|orient(L, p, u, v)|` (with `l` for `L − v` for a
/// directional light): the determinant over it is a sine-like measure of how far `p` is from
/// the plane of `L`, `u` and `v`.
fn light_scale(light: &Light, u: DVec3, v: DVec3, p: DVec3) -> f64 {
    let l = light.homogeneous();
    let to_light = if light.is_directional() { l.truncate().as_dvec3() } else { l.truncate().as_dvec3() - v };
    to_light.length() * (p - v).length() * (u - v).length()
}

/// How the facing rule classifies triangle `a b c` for `light`, written independently of
/// [`crate::facing`] from its definition: with the exact `side = −orient(L, b, c, a)` (positive
/// when the light is behind) and `S` the largest product of the light's distance from a corner
/// and the two edges there (`|l|` for a directional light), the face is in-plane when
/// `|side| ≤ β·S` ([`IN_PLANE_BAND`]), else back (`1`) or lit (`−1`) by the sign. `None` within
/// `2⁻³⁰` (relatively) of the band's edge, where the facing code's f64 evaluation may go either
/// way.
fn rule_facing(light: &Light, a: DVec3, b: DVec3, c: DVec3) -> Option<i32> {
    let side = -orient_light(light, b, c, a);
    let l = light.homogeneous().truncate().as_dvec3();
    let edges =
        [(b - a).length() * (c - a).length(), (b - a).length() * (c - b).length(), (c - a).length() * (c - b).length()];
    let reach = |v: DVec3| if light.is_directional() { l.length() } else { (l - v).length() };
    let scale = [a, b, c].iter().zip(edges).map(|(&v, e)| reach(v) * e).fold(0.0, f64::max);
    let band = IN_PLANE_BAND * scale;
    if (side.abs() - band).abs() <= band * EDGE_OF_BAND {
        None
    } else if side.abs() <= band {
        Some(0)
    } else {
        Some(side.signum() as i32)
    }
}

/// The relative width about the band's edge within which [`rule_facing`] gives no answer.
const EDGE_OF_BAND: f64 = 1.0 / (1u64 << 30) as f64;

/// How many faces the facing rule takes as in-plane for `light` although their plane misses it
/// (the band's doing; faces exactly in a plane with the light are not counted).
pub fn snapped_faces(caster: &ShadowCaster, light: &Light) -> usize {
    let mesh = caster.mesh();
    mesh.triangles()
        .iter()
        .filter(|t| {
            let [a, b, c] = t.map(|i| mesh.positions()[i as usize].as_dvec3());
            rule_facing(light, a, b, c) == Some(0) && orient_light(light, b, c, a) != 0.0
        })
        .count()
}

/// Whether `light` lies in the band of a face whose prism is not thin: the band takes the face
/// as in-plane although its plane misses the light, and the face is so near the light that its
/// prism spreads wider than 2⁻¹⁰ rad seen from the light (its plane's distance from the light
/// above 2⁻¹⁰ of the face's). The volume then treats the light as on the surface there
/// (`docs/precision.md`), while ray-traced truth takes it exactly as given, on one side: the two
/// disagree wherever that face hides something from the light. Only a point light within
/// about 2⁻¹⁸ of a face's size from the face itself does this.
pub fn light_on_surface_by_the_band(caster: &ShadowCaster, light: &Light) -> bool {
    if light.is_directional() {
        return false;
    }
    let mesh = caster.mesh();
    let l = light.homogeneous().truncate().as_dvec3();
    mesh.triangles().iter().any(|t| {
        let [a, b, c] = t.map(|i| mesh.positions()[i as usize].as_dvec3());
        let normal = (b - a).cross(c - a);
        let side = orient_light(light, b, c, a);
        if rule_facing(light, a, b, c) != Some(0) || side == 0.0 || normal == DVec3::ZERO {
            return false;
        }
        let plane_distance = (l - a).dot(normal.normalize()).abs();
        plane_distance > triangle_distance([a, b, c], l) / 1024.0
    })
}

/// The winding number the casting rule gives at `point`: the number of casting faces that the
/// segment from `point` to the light crosses (a face casts when the facing rule of
/// [`crate::facing`] makes it back-facing, lit, or either, by `casting` resolved for the mesh;
/// in-plane faces, the light in or within the band of their plane, never cast). Decided with
/// exact predicates on the mesh alone, independently of the volume code. `None` when `point`
/// lies on the boundary of a face's shadow prism, where the winding is undefined, so near a
/// side plane (relative distance below 2⁻¹⁸) that the f32 rounding of far vertices decides it,
/// or in the prism of a face at the band's very edge.
pub fn expected_winding(caster: &ShadowCaster, light: &Light, point: Vec3, casting: Casting) -> Option<i32> {
    let casting = casting.resolve(caster.is_closed());
    let mesh = caster.mesh();
    let p = point.as_dvec3();
    if !light.is_directional() && light.homogeneous().truncate() == point {
        return None;
    }
    let mut count = 0;
    for t in mesh.triangles() {
        let [a, b, c] = t.map(|i| mesh.positions()[i as usize].as_dvec3());
        // orient(a, b, c, L) = −orient(L, b, c, a): positive when the light is behind the face.
        let side = -orient_light(light, b, c, a);
        let facing = rule_facing(light, a, b, c);
        let casts = |facing: i32| match casting {
            CastingRule::LitFaces => facing < 0,
            CastingRule::TwoSided => facing != 0,
            _ => facing > 0,
        };
        // At the band's edge the face may cast or not: points in its prism are undecided.
        let undecided = facing.is_none() && casts(side.signum() as i32);
        if !undecided && !casts(facing.unwrap_or(0)) {
            continue;
        }
        let beyond = orient(a, b, c, p);
        let (x, y, z) = (orient_light(light, p, a, b), orient_light(light, p, b, c), orient_light(light, p, c, a));
        // The far vertices are f32 (`v − L` rounded): a side plane may tilt by about 2⁻²⁴,
        // so points that close to one are not resolved by any f32 volume.
        let unresolved = |det: f64, u: DVec3, v: DVec3| det.abs() <= SIDE_TOLERANCE * light_scale(light, u, v, p);
        let mixed = |s: f64, t: f64| s * t < 0.0;
        let near_side = (unresolved(x, a, b) && !mixed(y, z))
            || (unresolved(y, b, c) && !mixed(z, x))
            || (unresolved(z, c, a) && !mixed(x, y));
        if near_side && side * beyond <= 0.0 {
            return None;
        }
        let inside = (x > 0.0 && y > 0.0 && z > 0.0) || (x < 0.0 && y < 0.0 && z < 0.0);
        let outside = (x.min(y).min(z) < 0.0 && x.max(y).max(z) > 0.0) || side * beyond > 0.0;
        if !inside && !outside || inside && beyond == 0.0 {
            return None;
        }
        let crosses = inside && side * beyond < 0.0;
        if crosses && undecided {
            return None;
        }
        count += crosses as i32;
    }
    Some(count)
}

/// The generalized winding number of a closed volume at `point`, from signed solid angles (Van
/// Oosterom and Strackee). The formula needs only the directions from `point` to the vertices,
/// and a vertex at infinity `(d, 0)` lies in direction `d` from every finite point, so triangles
/// reaching infinity are measured exactly, without finite stand-ins.
pub fn winding_number(volume: &VolumeBuffers, point: Vec3) -> f64 {
    let p = point.as_dvec3();
    let direction = |v: HVertex| {
        let q = DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64);
        if v[3] == 0.0 { q.normalize() } else { (q / v[3] as f64 - p).normalize() }
    };
    let mut total = 0.0;
    for t in volume.triangles(volume.ranges().zfail()) {
        let [a, b, c] = t.map(direction);
        let numerator = a.dot(b.cross(c));
        // A point in a triangle's plane (every point, for a degenerate triangle) sees no solid
        // angle; atan2(0, negative) would count a spurious half turn.
        if numerator == 0.0 || !numerator.is_finite() {
            continue;
        }
        total += 2.0 * numerator.atan2(1.0 + a.dot(b) + b.dot(c) + c.dot(a));
    }
    total / (4.0 * std::f64::consts::PI)
}

/// The volume winds as [`expected_winding`] says at every point of `points` off the prisms'
/// boundaries.
pub fn check_winding(
    caster: &ShadowCaster,
    light: &Light,
    casting: Casting,
    volume: &VolumeBuffers,
    points: &[Vec3],
) -> Result<(), VolumeDefect> {
    for &point in points {
        let Some(expected) = expected_winding(caster, light, point, casting) else { continue };
        let got = winding_number(volume, point);
        if (got - expected as f64).abs() > 1e-2 {
            return Err(VolumeDefect::Winding { point: point.as_dvec3(), got, expected });
        }
    }
    Ok(())
}

/// `count` points spread over `bounds` grown to three times its size, from `seed`
/// (deterministic).
pub fn sample_points(bounds: &Bounds, count: usize, seed: u64) -> Vec<Vec3> {
    let mut state = seed ^ 0x9e37_79b9_7f4a_7c15;
    let mut next = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let (lo, size) = (bounds.min.as_dvec3(), bounds.size().as_dvec3());
    (0..count).map(|_| (lo - size + DVec3::new(next(), next(), next()) * size * 3.0).as_vec3()).collect()
}

/// Builds the z-fail volume (sides and both caps) for `light` under `options` (its `caps` are
/// ignored) and checks that it is closed, that its vertices are points, and that it winds as
/// [`expected_winding`] says at `points`. Returns the volume.
///
/// [`check_triangles`] is left out: far from the mesh, the far copies of nearby vertices can
/// round to the same f32 point (a light 1e7 away from an edge of length 1), which gives side
/// triangles of zero area that draw nothing and leave the volume closed and right.
///
/// ```
/// use glam::Vec3;
/// use shadow_volume::{Light, caster::{ShadowCaster, VolumeOptions}, mesh::shapes, testing};
///
/// let caster = ShadowCaster::new(&shapes::unit_cube());
/// let light = Light::point(Vec3::new(0.5, 0.5, 0.5))?; // on a corner of the cube
/// let points = testing::sample_points(&caster.mesh().bounds(), 64, 1);
/// let volume = testing::check_volume(&caster, &light, &VolumeOptions::default(), &points)?;
/// assert!(!volume.indices().is_empty());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn check_volume(
    caster: &ShadowCaster,
    light: &Light,
    options: &VolumeOptions,
    points: &[Vec3],
) -> Result<VolumeBuffers, VolumeDefect> {
    let mut volume = VolumeBuffers::new();
    let options = VolumeOptions { caps: Caps::ZFail, ..*options };
    caster.build(light, &options, &mut VolumeScratch::new(), &mut volume)?;
    check_closed(&volume)?;
    check_vertices(&volume)?;
    check_winding(caster, light, options.casting, &volume, points)?;
    Ok(volume)
}
