//! Ray-traced shadow ground truth on obvhs (feature `truth`), with a watertight ray-triangle test.
//!
//! This module shares no code with the rasterizer or the shadow-volume builder: it answers "is
//! this pixel's visible surface point lit by the light?" by tracing one primary ray and one
//! occlusion ray per pixel, so shadow volumes can be checked against it pixel by pixel.
//!
//! * [`RayScene`] holds a triangle soup in an obvhs compressed wide BVH (CWBVH). Triangles are
//!   intersected with the watertight test of Woop, Benthin and Wald (2013, "Watertight
//!   Ray/Triangle Intersection", JCGT 2(1)), and every bounding box is padded by a small
//!   relative epsilon, so a ray through a shared vertex or edge of a closed mesh never leaks.
//! * [`shadow_truth`] renders a [`TruthImage`] from an inverse view-projection matrix and a
//!   homogeneous light.
//!
//! ```
//! use glam::{Mat4, Vec3, Vec4};
//! use shadow_volume::mesh::shapes;
//! use shadow_volume::verify::truth::{DepthRange, RayScene, TruthParams, shadow_truth};
//!
//! let mesh = shapes::unit_cube();
//! let scene = RayScene::new(mesh.positions(), mesh.triangles())?;
//! let hit = scene.first_hit(Vec3::new(0.0, 0.0, 5.0), Vec3::NEG_Z, f32::INFINITY).unwrap();
//! assert!((hit.t - 4.5).abs() < 1e-6);
//! assert!(scene.occluded(Vec3::new(0.0, 0.0, 5.0), Vec3::NEG_Z, 0.0, 10.0));
//!
//! // An orthographic camera looking down -z at the cube, lit from behind the camera.
//! let proj = glam::camera::rh::proj::directx::orthographic(-1.0, 1.0, -1.0, 1.0, 0.1, 10.0);
//! let view = glam::camera::rh::view::look_at_mat4(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y);
//! let params = TruthParams {
//!     inverse_view_projection: (proj * view).inverse(),
//!     depth_range: DepthRange::ZeroToOne,
//!     width: 4,
//!     height: 4,
//!     light: Vec4::new(0.0, 0.0, 1.0, 0.0), // directional, travelling along -z
//! };
//! let image = shadow_truth(&scene, &params)?;
//! let centre = image.pixel(1, 1).unwrap();
//! assert!(centre.covered && !centre.shadowed);
//! # Ok::<(), shadow_volume::verify::truth::TruthError>(())
//! ```

use std::sync::Mutex;
use std::time::Duration;

use glam::{DMat4, DVec3, DVec4, Mat4, Vec3, Vec3A, Vec4};
use obvhs::BvhBuildParams;
use obvhs::aabb::Aabb;
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::builder::build_cwbvh;
use obvhs::ray::{Ray, RayHit};

use super::light_side::{SeenSide, orient, seen_side};
use crate::light::{Light, LightError};
use crate::mesh::Mesh;

/// Occlusion rays start this far off the surface, relative to the scene diagonal.
pub const OFFSET_RELATIVE_TO_SIZE: f32 = 1e-7;
/// Added to the offset and the box padding, relative to the largest coordinate magnitude, to
/// stay above f32 rounding of positions far from the origin (about 8 ulps).
pub const OFFSET_RELATIVE_TO_MAGNITUDE: f32 = 1e-6;
/// Bounding boxes are padded by this much relative to the scene diagonal.
pub const PADDING_RELATIVE_TO_SIZE: f32 = 1e-6;

/// The traversal ray starts this far (world units along the unit direction) behind the real
/// origin: obvhs culls boxes entered before t = 1e-4, which must not cull hits near t = 0.
const TRAVERSAL_SHIFT: f32 = 2e-4;

/// The power of two that brings `magnitude` to at most 1 (1 if it already is). Computed in f64:
/// the factor may be as small as 2^-128, a subnormal f32 that is still exact.
fn scale_for_magnitude(magnitude: f32) -> f32 {
    if magnitude.is_nan() || magnitude <= 1.0 {
        return 1.0;
    }
    scale_for_magnitude_pow2(magnitude)
}

/// The power of two that brings a positive finite `magnitude` into (0.5, 1] (as an f32, which
/// is exact for the factors 2^-128..=2^149 this needs; a factor of 2^128 or more, which only
/// subnormal magnitudes need, saturates at f32::MAX's power of two).
fn scale_for_magnitude_pow2(magnitude: f32) -> f32 {
    let exponent = f64::from(magnitude).log2().ceil() as i32;
    let mut scale = 2f64.powi(-exponent);
    // `log2` may round: settle the exponent exactly.
    while f64::from(magnitude) * scale > 1.0 {
        scale *= 0.5;
    }
    while f64::from(magnitude) * scale <= 0.5 {
        scale *= 2.0;
    }
    (scale as f32).min(2f32.powi(127))
}

/// The scene or the render parameters are invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TruthError {
    #[error("vertex {vertex} has a non-finite coordinate")]
    NonFinitePosition { vertex: usize },
    #[error("triangle {triangle} uses vertex index {index} but there are only {vertices} vertices")]
    IndexOutOfRange { triangle: usize, index: u32, vertices: usize },
    #[error("{0} triangles do not fit u32 ids")]
    TooManyTriangles(usize),
    #[error("the inverse view-projection matrix has a non-finite element")]
    NonFiniteMatrix,
    #[error("image {width}x{height} is too large")]
    ImageTooLarge { width: u32, height: u32 },
    #[error("invalid light: {0}")]
    Light(#[from] LightError),
}

/// The closest intersection of a ray with the scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter: the hit point is `origin + t * dir` in the units of the caller's `dir`.
    pub t: f32,
    /// Index of the triangle in the input slice.
    pub triangle: u32,
    /// Weights of the triangle's vertices a, b, c (they sum to 1); the hit point is
    /// `w.x * a + w.y * b + w.z * c`.
    pub barycentrics: Vec3,
}

/// Triangles in a BVH for closest-hit and occlusion queries.
///
/// Rays with a non-finite origin, direction or range, or a zero direction, hit nothing: a
/// ground truth must not invent occluders from garbage input, and callers can check their
/// rays. Degenerate (zero-area) triangles are kept but are never hit.
///
/// Queries run on the scene scaled by an exact power of two (largest coordinate at most 1), and
/// each direction is normalised by another, so any finite f32 scene and any nonzero direction
/// work without overflow; `t` stays in the caller's units.
#[derive(Debug)]
pub struct RayScene {
    bvh: CwBvh,
    /// Triangle vertices in BVH leaf order (`slot`), so leaves read contiguous memory.
    slots: Vec<[Vec3A; 3]>,
    /// Original triangle id of each slot (`bvh.primitive_indices`).
    slot_ids: Vec<u32>,
    /// Triangle vertices by original id, in the caller's units.
    by_id: Vec<[Vec3; 3]>,
    /// The power of two (at most 1) that every coordinate is multiplied by before it meets the
    /// BVH or the intersection test, so that a scene of any finite size behaves as one whose
    /// largest coordinate is at most 1: exact, so every sign and barycentric is unchanged.
    scale: f32,
    /// Diagonal and largest coordinate magnitude of the scaled scene.
    diagonal: f32,
    magnitude: f32,
}

/// A ray prepared for the watertight test: the shear that maps it to +z (Woop et al. §3).
///
/// The permute-and-shear of a vertex offset `a` is written as three dot products,
/// `ax = a · mx` with `mx = e_kx − sx e_kz` and so on: the other products are exact zeros and
/// ones, so each result is bit-identical to `a[kx] − sx · a[kz]`, without indexed loads.
struct Sheared {
    origin: Vec3A,
    mx: Vec3A,
    my: Vec3A,
    mz: Vec3A,
}

impl Sheared {
    fn new(origin: Vec3A, dir: Vec3A) -> Sheared {
        let abs = dir.abs();
        let kz = if abs.x >= abs.y && abs.x >= abs.z {
            0
        } else if abs.y >= abs.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        // Keep the winding of the sheared triangle when the dominant axis points down.
        if dir[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let (sx, sy, sz) = (dir[kx] / dir[kz], dir[ky] / dir[kz], 1.0 / dir[kz]);
        let (mut mx, mut my, mut mz) = (Vec3A::ZERO, Vec3A::ZERO, Vec3A::ZERO);
        mx[kx] = 1.0;
        mx[kz] = -sx;
        my[ky] = 1.0;
        my[kz] = -sy;
        mz[kz] = sz;
        Sheared { origin, mx, my, mz }
    }

    /// The hit parameter and barycentrics, if the ray meets the triangle with t in [lo, hi].
    #[inline(always)]
    fn intersect(&self, tri: &[Vec3A; 3], lo: f32, hi: f32) -> Option<(f32, Vec3)> {
        let a = tri[0] - self.origin;
        let b = tri[1] - self.origin;
        let c = tri[2] - self.origin;
        let (ax, ay) = (a.dot(self.mx), a.dot(self.my));
        let (bx, by) = (b.dot(self.mx), b.dot(self.my));
        let (cx, cy) = (c.dot(self.mx), c.dot(self.my));
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        // A zero edge function may be a rounding artefact: redo it exactly (f32 products are
        // exact in f64), so the sign two neighbours see for their shared edge is consistent.
        if u == 0.0 || v == 0.0 || w == 0.0 {
            let (ax, ay, bx, by, cx, cy) = (ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64);
            u = (cx * by - cy * bx) as f32;
            v = (ax * cy - ay * cx) as f32;
            w = (bx * ay - by * ax) as f32;
        }
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 {
            return None;
        }
        let t = (u * a.dot(self.mz) + v * b.dot(self.mz) + w * c.dot(self.mz)) / det;
        if !(t >= lo && t <= hi) {
            return None;
        }
        Some((t, Vec3::new(u, v, w) / det))
    }
}

/// The pair of rays a query needs: the sheared one for triangles, and a conservative one for
/// the BVH boxes (unit direction, started [`TRAVERSAL_SHIFT`] early).
///
/// The caller's ray is `origin + t · scale · dir` (origin already in the scene's scaled space).
/// The direction is brought to a largest component in [0.5, 1] by a power of two `m`, so no
/// direction is too short or too long to use, and the query runs on `t' = t · scale / m`:
/// exact, as both factors are powers of two.
struct Query {
    sheared: Sheared,
    traversal: Ray,
    /// Length of the normalised direction: traversal t = shift + t' · len.
    len: f32,
    /// `scale / m`, converting the caller's t to the query's t'.
    to_query: f64,
}

impl Query {
    fn new(origin: Vec3, dir: Vec3, scale: f32, t_max: f32) -> Option<Query> {
        if !origin.is_finite() || !dir.is_finite() || t_max.is_nan() || dir == Vec3::ZERO {
            return None;
        }
        let m = f64::from(scale_for_magnitude_pow2(dir.abs().max_element()));
        let dir = (dir.as_dvec3() * m).as_vec3();
        let to_query = f64::from(scale) / m;
        let len = dir.length();
        // +0.0 turns -0.0 into +0.0: obvhs picks slab sides by `d < 0`, the inverse by sign.
        let unit = Vec3A::from(dir / len) + Vec3A::ZERO;
        let inv = unit.to_array().map(|c| if c.abs() > 1e-20 { 1.0 / c } else { 1e20f32.copysign(c) });
        let query = Query {
            sheared: Sheared::new(Vec3A::from(origin), Vec3A::from(dir)),
            traversal: Ray {
                origin: Vec3A::from(origin) - unit * TRAVERSAL_SHIFT,
                direction: unit,
                inv_direction: Vec3A::from_array(inv),
                tmin: 0.0,
                tmax: 0.0,
            },
            len,
            to_query,
        };
        let tmax = query.traversal_t(query.to_query(t_max));
        Some(Query {
            traversal: Ray { tmax: if tmax.is_finite() { tmax } else { f32::INFINITY }, ..query.traversal },
            ..query
        })
    }

    /// The query's t' of the caller's t.
    fn to_query(&self, t: f32) -> f32 {
        (f64::from(t) * self.to_query) as f32
    }

    /// The caller's t of the query's t'.
    fn to_caller(&self, t: f32) -> f32 {
        (f64::from(t) / self.to_query) as f32
    }

    /// A traversal-ray t at or beyond a hit at query-t `t`, to prune boxes behind it.
    fn traversal_t(&self, t: f32) -> f32 {
        (t * self.len + TRAVERSAL_SHIFT) * (1.0 + 1e-5)
    }
}

impl RayScene {
    /// Builds the BVH over `triangles` (indices into `positions`). Empty input gives an empty
    /// scene that nothing hits.
    ///
    /// # Errors
    /// A non-finite position, an index out of range, or more than `u32::MAX` triangles.
    pub fn new(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<RayScene, TruthError> {
        if let Some(vertex) = positions.iter().position(|p| !p.is_finite()) {
            return Err(TruthError::NonFinitePosition { vertex });
        }
        if u32::try_from(triangles.len()).is_err() {
            return Err(TruthError::TooManyTriangles(triangles.len()));
        }
        let mut by_id = Vec::with_capacity(triangles.len());
        for (triangle, tri) in triangles.iter().enumerate() {
            let mut v = [Vec3::ZERO; 3];
            for (slot, &index) in v.iter_mut().zip(tri) {
                *slot = *positions.get(index as usize).ok_or(TruthError::IndexOutOfRange {
                    triangle,
                    index,
                    vertices: positions.len(),
                })?;
            }
            by_id.push(v);
        }
        // Only referenced vertices count towards the scene size.
        let (mut min, mut max) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for v in by_id.iter().flatten() {
            min = min.min(*v);
            max = max.max(*v);
        }
        let magnitude = if by_id.is_empty() { 0.0 } else { min.abs().max(max.abs()).max_element() };
        let scale = scale_for_magnitude(magnitude);
        let (min, max, magnitude) = (min * scale, max * scale, magnitude * scale);
        let diagonal = if by_id.is_empty() { 0.0 } else { (max - min).length() };
        let pad = PADDING_RELATIVE_TO_SIZE * diagonal + OFFSET_RELATIVE_TO_MAGNITUDE * magnitude + 1e-30;
        let aabbs: Vec<Aabb> = by_id
            .iter()
            .map(|t| {
                let t = t.map(|v| v * scale);
                let lo = t[0].min(t[1]).min(t[2]) - pad;
                let hi = t[0].max(t[1]).max(t[2]) + pad;
                Aabb::new(lo.into(), hi.into())
            })
            .collect();
        let bvh = if aabbs.is_empty() {
            CwBvh::default()
        } else {
            let mut core_build_time = Duration::ZERO;
            build_cwbvh(&aabbs, BvhBuildParams::medium_build(), &mut core_build_time)
        };
        let slot_ids = bvh.primitive_indices.clone();
        let slots = slot_ids.iter().map(|&id| by_id[id as usize].map(|v| Vec3A::from(v * scale))).collect();
        Ok(RayScene { bvh, slots, slot_ids, by_id, scale, diagonal, magnitude })
    }

    /// A scene of a validated mesh (cannot fail).
    pub fn from_mesh(mesh: &Mesh) -> RayScene {
        // A Mesh has finite positions, indices in range and at most u32::MAX vertices; its
        // triangle count could in principle exceed u32, so degrade to an empty scene then.
        RayScene::new(mesh.positions(), mesh.triangles()).unwrap_or_else(|_| RayScene::empty())
    }

    fn empty() -> RayScene {
        RayScene {
            bvh: CwBvh::default(),
            slots: Vec::new(),
            slot_ids: Vec::new(),
            by_id: Vec::new(),
            scale: 1.0,
            diagonal: 0.0,
            magnitude: 0.0,
        }
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.by_id.len()
    }

    /// The three vertices of triangle `id`, if it exists.
    pub fn triangle(&self, id: u32) -> Option<[Vec3; 3]> {
        self.by_id.get(id as usize).copied()
    }

    /// Unit geometric normal of triangle `id`, wound counter-clockwise (outward on a closed
    /// mesh); `None` for a missing or degenerate triangle.
    ///
    /// Computed in f64, where the squared cross product of f32 edges cannot overflow or
    /// underflow, so triangles of any size have one.
    pub fn normal(&self, id: u32) -> Option<Vec3> {
        let [a, b, c] = self.triangle(id)?.map(|v| v.as_dvec3());
        let n = (b - a).cross(c - a).normalize_or_zero().as_vec3();
        (n != Vec3::ZERO && n.is_finite()).then_some(n)
    }

    /// The distance occlusion rays start off the surface in [`shadow_truth`]:
    /// `1e-7 · diagonal + 1e-6 · largest |coordinate|` of the scene.
    pub fn offset(&self) -> f32 {
        (f64::from(self.scaled_offset()) / f64::from(self.scale)) as f32
    }

    fn scaled_offset(&self) -> f32 {
        OFFSET_RELATIVE_TO_SIZE * self.diagonal + OFFSET_RELATIVE_TO_MAGNITUDE * self.magnitude
    }

    /// Length of the diagonal of the scene's bounding box (infinite if that overflows f32).
    pub fn diagonal(&self) -> f32 {
        (f64::from(self.diagonal) / f64::from(self.scale)) as f32
    }

    /// The closest hit with `0 <= t <= t_max` on the ray `origin + t * dir` (`dir` need not be
    /// unit length; `t` is in its units). Both faces of every triangle are hit.
    pub fn first_hit(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<Hit> {
        self.first_hit_skipping(origin * self.scale, dir, self.scale, 0.0, t_max, u32::MAX)
    }

    /// [`RayScene::triangle`] in the scaled space the queries run in.
    fn scaled_triangle(&self, id: u32) -> Option<[Vec3; 3]> {
        Some(self.triangle(id)?.map(|v| v * self.scale))
    }

    /// The closest hit on `origin + t · scale · dir`, `origin` already scaled.
    fn first_hit_skipping(
        &self,
        origin: Vec3,
        dir: Vec3,
        scale: f32,
        t_min: f32,
        t_max: f32,
        skip: u32,
    ) -> Option<Hit> {
        if self.slots.is_empty() || t_min.is_nan() {
            return None;
        }
        let query = Query::new(origin, dir, scale, t_max)?;
        let t_min = query.to_query(t_min);
        let mut best: Option<(f32, Vec3, usize)> = None;
        let mut best_t = query.to_query(t_max);
        self.bvh.ray_traverse(query.traversal, &mut RayHit::none(), |_, slot| {
            match query.sheared.intersect(&self.slots[slot], t_min, best_t) {
                Some((t, bary)) if self.slot_ids[slot] != skip => {
                    best = Some((t, bary, slot));
                    best_t = t;
                    query.traversal_t(t)
                }
                _ => f32::INFINITY,
            }
        });
        best.map(|(t, barycentrics, slot)| Hit { t: query.to_caller(t), triangle: self.slot_ids[slot], barycentrics })
    }

    /// Every triangle whose padded box the segment `origin + t · dir`, `0 <= t <= 1`, `origin`
    /// already scaled, may pass through (a superset of those it meets, rounding included).
    fn collect_along(&self, origin: Vec3, dir: Vec3, out: &mut Vec<u32>) {
        let Some(query) = Query::new(origin, dir, 1.0, 1.0) else { return };
        if self.slots.is_empty() {
            return;
        }
        self.bvh.ray_traverse_miss(query.traversal, |_, slot| {
            out.push(self.slot_ids[slot]);
            f32::INFINITY
        });
    }

    /// Whether any triangle meets the ray `origin + t * dir` with `t_min <= t <= t_max`. Stops
    /// at the first hit found.
    pub fn occluded(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool {
        self.occluded_skipping(origin * self.scale, dir, self.scale, t_min, t_max, u32::MAX)
    }

    /// Occlusion of `origin + t · scale · dir`, `origin` already scaled.
    fn occluded_skipping(&self, origin: Vec3, dir: Vec3, scale: f32, t_min: f32, t_max: f32, skip: u32) -> bool {
        if self.slots.is_empty() || t_min.is_nan() || t_min > t_max {
            return false;
        }
        let Some(query) = Query::new(origin, dir, scale, t_max) else { return false };
        let (t_min, t_max) = (query.to_query(t_min), query.to_query(t_max));
        !self.bvh.ray_traverse_miss(query.traversal, |_, slot| {
            match query.sheared.intersect(&self.slots[slot], t_min, t_max) {
                Some(_) if self.slot_ids[slot] != skip => 0.0,
                _ => f32::INFINITY,
            }
        })
    }
}

/// The clip-space depth range of the projection (the `glClipControl` depth mode).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum DepthRange {
    /// NDC depth in [0, 1] (Direct3D, Vulkan, wgpu; glam's `directx` and `vulkan` modules).
    #[default]
    ZeroToOne,
    /// NDC depth in [-1, 1] (OpenGL default; glam's `opengl` module).
    NegOneToOne,
}

impl DepthRange {
    fn ends(self) -> (f32, f32) {
        match self {
            DepthRange::ZeroToOne => (0.0, 1.0),
            DepthRange::NegOneToOne => (-1.0, 1.0),
        }
    }
}

/// What [`shadow_truth`] renders.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthParams {
    /// Inverse of `projection * view` (world → clip).
    pub inverse_view_projection: Mat4,
    /// The depth convention of the projection.
    pub depth_range: DepthRange,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Homogeneous light: point (x, y, z, 1) or directional (-d, 0). Ranges are not modelled.
    pub light: Vec4,
}

/// The primary ray of one pixel: `origin + t * direction`, `0 <= t <= t_max`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelRay {
    /// The pixel centre on the near plane.
    pub origin: Vec3,
    /// Unit direction away from the near plane.
    pub direction: Vec3,
    /// Distance to the far plane, or infinity for an infinite projection.
    pub t_max: f32,
}

impl TruthParams {
    /// The primary ray through the centre of pixel (`x`, `y`), row 0 at the top:
    /// ndc = (2(x + 0.5)/W − 1, 1 − 2(y + 0.5)/H).
    ///
    /// Three depths are unprojected (homogeneous, divided only when finite): both ends of the
    /// depth range and its middle. The near plane is the end whose unprojected w is larger in
    /// magnitude (w there is 1 / clip w, i.e. 1 / eye distance for a perspective), so standard,
    /// reverse-Z and infinite projections all start at their near plane; ties (orthographic)
    /// take the low end. The direction runs from the near point to the mid-depth point, which
    /// is finite even when the far plane is at infinity (far w = 0, then `t_max` = ∞).
    /// `None` if the matrix is singular or does not yield a ray for this pixel.
    pub fn pixel_ray(&self, x: u32, y: u32) -> Option<PixelRay> {
        self.pixel_ray_at(x as f32 + 0.5, y as f32 + 0.5)
    }

    /// The primary ray through image point (`fx`, `fy`) in pixel units, row 0 at the top:
    /// pixel (x, y)'s centre is (x + 0.5, y + 0.5).
    pub fn pixel_ray_at(&self, fx: f32, fy: f32) -> Option<PixelRay> {
        pixel_ray(&self.inverse_view_projection.as_dmat4(), self, fx, fy)
    }
}

/// [`TruthParams::pixel_ray_at`] with the inverse matrix in f64. The points are unprojected in
/// f64: the near and mid-depth points lie a near-plane distance apart, so in f32 their
/// difference kept no digits at near = 1e-5 (striped truth). The direction is the Plücker
/// direction `P.w · Q.xyz − Q.w · P.xyz` of the homogeneous near point `P` and mid-depth point
/// `Q`; it cancels like the difference of the divided points would (f64 keeps about 16 − log10
/// (eye distance / near) digits), so it is the f64 unprojection that matters.
fn pixel_ray(inverse: &DMat4, params: &TruthParams, fx: f32, fy: f32) -> Option<PixelRay> {
    pixel_ray_f64(inverse, params, fx, fy).map(|(ray, _, _)| ray)
}

/// [`pixel_ray`] with its origin and unit direction in f64 as well.
fn pixel_ray_f64(inverse: &DMat4, params: &TruthParams, fx: f32, fy: f32) -> Option<(PixelRay, DVec3, DVec3)> {
    let nx = 2.0 * f64::from(fx) / f64::from(params.width) - 1.0;
    let ny = 1.0 - 2.0 * f64::from(fy) / f64::from(params.height);
    let (lo, hi) = params.depth_range.ends();
    let unproject = |z: f32| *inverse * DVec4::new(nx, ny, f64::from(z), 1.0);
    let (h_lo, h_hi, h_mid) = (unproject(lo), unproject(hi), unproject(0.5 * (lo + hi)));
    let (near, far) = if h_lo.w.abs() >= h_hi.w.abs() { (h_lo, h_hi) } else { (h_hi, h_lo) };
    // The mid point must be in front of the near one, on the same side of infinity.
    if (near.w * h_mid.w).partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let origin = near.truncate() / near.w;
    let plucker = near.w * h_mid.truncate() - h_mid.w * near.truncate();
    let direction = (plucker * near.w.signum() * h_mid.w.signum()).normalize_or_zero();
    if !origin.is_finite() || !direction.is_finite() || direction == DVec3::ZERO {
        return None;
    }
    // A far plane at (or numerically near) infinity, or past it, leaves the ray unbounded.
    let t_far = (far.truncate() / far.w - origin).dot(direction) as f32;
    let same_side = far.w != 0.0 && far.w.signum() == near.w.signum();
    let t_max = if same_side && t_far.is_finite() && t_far > 0.0 { t_far } else { f32::INFINITY };
    let (origin_f64, direction_f64) = (origin, direction);
    let (origin, direction) = (origin.as_vec3(), direction.as_vec3());
    (origin.is_finite() && direction != Vec3::ZERO).then_some((
        PixelRay { origin, direction, t_max },
        origin_f64,
        direction_f64,
    ))
}

/// One pixel of a [`TruthImage`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthPixel {
    /// The primary ray hit a triangle between the near and far planes.
    pub covered: bool,
    /// The visible point receives no light: it faces away from the light, or something lies
    /// between it and the light. Always false when not covered.
    pub shadowed: bool,
    /// The visible side of the surface faces away from the light (see [`shadow_truth`]), so the
    /// point is unlit whatever occlusion says. Implies `shadowed`.
    pub back_facing_light: bool,
    /// The triangle hit by the primary ray.
    pub triangle: Option<u32>,
    /// Distance from the near-plane point of the pixel to the hit (∞ if not covered).
    pub t: f32,
    /// The hit point (zero if not covered).
    pub position: Vec3,
    /// Unit geometric normal of the hit triangle, flipped to face the camera (zero if not
    /// covered).
    pub normal: Vec3,
}

impl TruthPixel {
    const EMPTY: TruthPixel = TruthPixel {
        covered: false,
        shadowed: false,
        back_facing_light: false,
        triangle: None,
        t: f32::INFINITY,
        position: Vec3::ZERO,
        normal: Vec3::ZERO,
    };
}

/// A rendered ground-truth image, row-major with row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct TruthImage {
    width: u32,
    height: u32,
    pixels: Vec<TruthPixel>,
}

impl TruthImage {
    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// All pixels, row-major, row 0 at the top.
    pub fn pixels(&self) -> &[TruthPixel] {
        &self.pixels
    }

    /// Pixel (`x`, `y`), `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<&TruthPixel> {
        if x >= self.width || y >= self.height {
            return None;
        }
        self.pixels.get(y as usize * self.width as usize + x as usize)
    }

    /// `shadowed` per pixel, row-major.
    pub fn shadow_mask(&self) -> Vec<bool> {
        self.pixels.iter().map(|p| p.shadowed).collect()
    }
}

/// Renders shadow ground truth on all available cores (see [`shadow_truth_with_threads`]).
///
/// # Errors
/// A non-finite matrix, an invalid light, or an image whose pixel count overflows `usize`.
pub fn shadow_truth(scene: &RayScene, params: &TruthParams) -> Result<TruthImage, TruthError> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    shadow_truth_with_threads(scene, params, threads)
}

/// Renders shadow ground truth with `threads` worker threads (0 is taken as 1). The result
/// does not depend on the thread count: every pixel is computed independently.
///
/// Per pixel:
/// 1. The primary ray is [`TruthParams::pixel_ray`]; its closest hit within the near and far
///    planes is the visible point (uncovered if none).
/// 2. (Steps 2 and 3 are [`seen_side`], the rule every verification row uses.) The normal is
///    the hit triangle's geometric normal flipped to the camera's side (a closed
///    mesh is seen from outside, but a single sheet such as a ground plane may be seen from
///    either side). A degenerate triangle takes the reversed view direction.
/// 3. The point is **back-facing the light** when the light is not strictly on the camera's
///    side of the triangle's plane: for a point light decided exactly (orient3d of the
///    triangle and the light), for a directional one by `normal · L.xyz <= 0`. It is then
///    shadowed, with no occlusion ray. Grazing light counts as back-facing.
/// 4. Otherwise the **offset rule**: the occlusion ray starts at `p + normal · ε`, with
///    ε = [`RayScene::offset`] (1e-7 of the scene diagonal plus 1e-6 of its largest coordinate
///    magnitude), i.e. just off the surface on the side that both the camera and the light
///    are on, and it ignores the primary triangle (which, being planar, cannot occlude its
///    own point). The offset absorbs the rounding of the hit point, so neighbouring triangles
///    at a crease are still tested. For a directional light the ray runs along L.xyz to
///    infinity. For a point light the ray is the segment from there to the light, traced up to
///    ε short of it; the triangles within 2ε of the light are instead tested **exactly**
///    against the whole segment (orient3d): it is blocked only where it crosses a triangle's
///    plane strictly between its ends, so a light lying on a surface is not blocked by that
///    surface, while one just below it is. Any hit marks the pixel shadowed.
///
/// All of it runs on the scene scaled by an exact power of two (see [`RayScene::new`]), so
/// coordinates up to `f32::MAX` neither overflow nor lose any sign.
pub fn shadow_truth_with_threads(
    scene: &RayScene,
    params: &TruthParams,
    threads: usize,
) -> Result<TruthImage, TruthError> {
    let sampler = TruthSampler::new(scene, params)?;
    let (width, height) = (params.width as usize, params.height as usize);
    let count = width
        .checked_mul(height)
        .filter(|n| n.checked_mul(size_of::<TruthPixel>()).is_some_and(|b| b <= isize::MAX as usize))
        .ok_or(TruthError::ImageTooLarge { width: params.width, height: params.height })?;
    let mut pixels = vec![TruthPixel::EMPTY; count];
    if count > 0 {
        let rows = Mutex::new(pixels.chunks_mut(width).enumerate());
        let work = || {
            loop {
                // Take the next row; a poisoned lock means another worker panicked, so stop.
                let next = match rows.lock() {
                    Ok(mut rows) => rows.next(),
                    Err(_) => None,
                };
                let Some((y, row)) = next else { break };
                for (x, out) in row.iter_mut().enumerate() {
                    *out = sampler.pixel(x as u32, y as u32);
                }
            }
        };
        let threads = threads.clamp(1, height);
        if threads == 1 {
            work();
        } else {
            std::thread::scope(|s| {
                for _ in 1..threads {
                    s.spawn(work);
                }
                work();
            });
        }
    }
    Ok(TruthImage { width: params.width, height: params.height, pixels })
}

/// The truth at any image point (`fx`, `fy`) in pixel units (see [`TruthParams::pixel_ray_at`]),
/// by the same rules as [`shadow_truth`]. It prepares a [`TruthSampler`] per call: use one
/// directly for many samples. Invalid parameters give an uncovered pixel.
pub fn shade_sample(scene: &RayScene, params: &TruthParams, fx: f32, fy: f32) -> TruthPixel {
    TruthSampler::new(scene, params).map_or(TruthPixel::EMPTY, |sampler| sampler.sample(fx, fy))
}

/// [`shadow_truth`]'s per-pixel rule, prepared once for a scene and its parameters (the f64
/// inverse matrix, the scaled light and the triangles next to it) so that any image point can
/// be sampled cheaply, from any number of threads.
#[derive(Debug)]
pub struct TruthSampler<'a> {
    scene: &'a RayScene,
    params: TruthParams,
    inverse: DMat4,
    /// The light in the scene's scaled space.
    light: Vec4,
    /// Triangles within 2ε of a point light, tested exactly.
    near_light: Vec<u32>,
}

impl<'a> TruthSampler<'a> {
    /// # Errors
    /// A non-finite matrix or an invalid light.
    pub fn new(scene: &'a RayScene, params: &TruthParams) -> Result<TruthSampler<'a>, TruthError> {
        if !params.inverse_view_projection.is_finite() {
            return Err(TruthError::NonFiniteMatrix);
        }
        let light = Light::from_homogeneous(params.light)?.homogeneous();
        let light = if light.w == 0.0 { light } else { (light.truncate() * scene.scale).extend(1.0) };
        let near_light = if light.w == 0.0 {
            Vec::new()
        } else {
            // A triangle the traced part can miss is crossed within ε of the light; the box
            // padding of the BVH and 2ε more cover every rounding of the segment's end.
            let reach = 2.0 * scene.scaled_offset()
                + PADDING_RELATIVE_TO_SIZE * scene.diagonal
                + OFFSET_RELATIVE_TO_MAGNITUDE * scene.magnitude;
            let (lo, hi) = (light.truncate() - reach, light.truncate() + reach);
            (0..scene.triangle_count() as u32)
                .filter(|&id| {
                    scene.scaled_triangle(id).is_some_and(|t| {
                        let (t_lo, t_hi) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
                        t_lo.cmple(hi).all() && t_hi.cmpge(lo).all()
                    })
                })
                .collect()
        };
        Ok(TruthSampler {
            scene,
            params: *params,
            inverse: params.inverse_view_projection.as_dmat4(),
            light,
            near_light,
        })
    }

    /// The truth of pixel (`x`, `y`), sampled at its centre.
    pub fn pixel(&self, x: u32, y: u32) -> TruthPixel {
        self.sample(x as f32 + 0.5, y as f32 + 0.5)
    }

    /// The truth at image point (`fx`, `fy`) in pixel units.
    pub fn sample(&self, fx: f32, fy: f32) -> TruthPixel {
        self.shade(pixel_ray(&self.inverse, &self.params, fx, fy))
    }

    /// [`TruthSampler::sample`] with the occlusion of a lit-side point re-decided by
    /// [`TruthSampler::exact_occlusion`] wherever that is decided. Slower (a second traversal
    /// and f64 tests), so only the refinement of gross candidates uses it.
    pub fn sample_exact(&self, fx: f32, fy: f32) -> TruthPixel {
        let Some((ray, origin, direction)) = pixel_ray_f64(&self.inverse, &self.params, fx, fy) else {
            return TruthPixel::EMPTY;
        };
        let mut pixel = self.shade(Some(ray));
        if let Some(triangle) = pixel.triangle.filter(|_| !pixel.back_facing_light)
            && let Some(shadowed) = self.exact_occlusion(origin, direction, triangle)
        {
            pixel.shadowed = shadowed;
        }
        pixel
    }

    /// Whether the segment from the exact surface point of the ray `origin + t · direction`
    /// (world space, f64) on `triangle` to the light crosses another triangle, decided in f64
    /// with an error bound: `Some` when every nearby triangle is clearly crossed or clearly
    /// missed, `None` when one is within the bound.
    ///
    /// The offset rule of [`shadow_truth`] starts occlusion rays ε off the surface. When the
    /// light grazes the surface, the segment from the surface point can pass through a sliver
    /// of the mesh thinner than ε (a fold a few pixels long on the bunny at 6000²) that the
    /// offset ray passes over: the volume is right there and the offset truth is not.
    pub fn exact_occlusion(&self, origin: DVec3, direction: DVec3, triangle: u32) -> Option<bool> {
        let scene = self.scene;
        let origin = origin * f64::from(scene.scale);
        let [a, b, c] = scene.scaled_triangle(triangle)?.map(Vec3::as_dvec3);
        let normal = (b - a).cross(c - a);
        let denominator = normal.dot(direction);
        if denominator == 0.0 {
            return None;
        }
        let point = origin + direction * (normal.dot(a - origin) / denominator);
        // The rounding of the intersection, generously: it grows as the view ray grazes.
        let point_error =
            1e-14 * (origin.length() + point.length() + normal.length() * (a - origin).length() / denominator.abs());
        let light = self.light.truncate().as_dvec3();
        let end = if self.light.w == 0.0 {
            // Beyond every triangle of the scene.
            point + light.normalize() * 4.0 * f64::from(scene.diagonal + scene.magnitude)
        } else {
            light
        };
        if !point.is_finite() || !end.is_finite() || point_error.is_nan() {
            return None;
        }
        let mut nearby = Vec::new();
        scene.collect_along(point.as_vec3(), (end - point).as_vec3(), &mut nearby);
        let mut verdict = Some(false);
        for id in nearby.into_iter().filter(|&id| id != triangle) {
            let t = scene.scaled_triangle(id)?.map(Vec3::as_dvec3);
            match crosses_f64(point, end, t, point_error) {
                Some(true) => return Some(true),
                Some(false) => {}
                None => verdict = None,
            }
        }
        verdict
    }

    fn shade(&self, ray: Option<PixelRay>) -> TruthPixel {
        let scene = self.scene;
        let Some(ray) = ray else { return TruthPixel::EMPTY };
        let Some(hit) = scene.first_hit(ray.origin, ray.direction, ray.t_max) else { return TruthPixel::EMPTY };
        let Some([a, b, c]) = scene.scaled_triangle(hit.triangle) else { return TruthPixel::EMPTY };
        let w = hit.barycentrics;
        let position = w.x * a + w.y * b + w.z * c;
        let light = self.light;
        let to_light = light.truncate() - position * light.w;
        // The rule every row is judged by (the scaled triangle keeps orient3d in range).
        let SeenSide { normal, back_facing_light } = seen_side([a, b, c], ray.direction, light);
        let shadowed = back_facing_light || {
            let eps = scene.scaled_offset();
            let start = position + normal * eps;
            if light.w == 0.0 {
                scene.occluded_skipping(start, to_light, 1.0, 0.0, f32::INFINITY, hit.triangle)
            } else {
                let segment = light.truncate() - start;
                let length = segment.length();
                (length > eps && scene.occluded_skipping(start, segment, 1.0, 0.0, 1.0 - eps / length, hit.triangle))
                    || self.near_light.iter().any(|&id| {
                        id != hit.triangle
                            && scene.scaled_triangle(id).is_some_and(|t| crosses(start, light.truncate(), t))
                    })
            }
        };
        TruthPixel {
            covered: true,
            shadowed,
            back_facing_light,
            triangle: Some(hit.triangle),
            t: hit.t,
            position: position / scene.scale,
            normal,
        }
    }
}

/// Whether the segment `s`–`l` crosses triangle `t` exactly: its ends strictly on opposite
/// sides of the plane, and the crossing inside the triangle or on its boundary.
fn crosses(s: Vec3, l: Vec3, [a, b, c]: [Vec3; 3]) -> bool {
    let sign = |p: Vec3, q: Vec3, r: Vec3, t: Vec3| {
        let o = orient(p, q, r, t);
        (o > 0.0) as i8 - (o < 0.0) as i8
    };
    if sign(a, b, c, s) * sign(a, b, c, l) >= 0 {
        return false;
    }
    let edges = [sign(s, l, a, b), sign(s, l, b, c), sign(s, l, c, a)];
    edges.iter().all(|&e| e >= 0) || edges.iter().all(|&e| e <= 0)
}

/// [`crosses`] in f64 for a segment start `s` known within `s_error`: `None` when a sign is
/// within its error bound.
fn crosses_f64(s: DVec3, l: DVec3, [a, b, c]: [DVec3; 3], s_error: f64) -> Option<bool> {
    // The signed volume of (p, q, r, t) and its sign, if it is clear of the rounding (a
    // relative 1e-13 of the product of the edge lengths) and of moving `s` by `s_error`.
    let sign = |p: DVec3, q: DVec3, r: DVec3, t: DVec3| -> Option<i8> {
        let (u, v, w) = (p - t, q - t, r - t);
        let volume = u.dot(v.cross(w));
        let (lu, lv, lw) = (u.length(), v.length(), w.length());
        let bound = 1e-13 * lu * lv * lw + 4.0 * s_error * (lu * lv + lv * lw + lw * lu);
        (volume.abs() > bound).then_some(if volume > 0.0 { 1 } else { -1 })
    };
    let (at_s, at_l) = (sign(a, b, c, s)?, sign(a, b, c, l)?);
    if at_s == at_l {
        return Some(false);
    }
    let edges = [sign(s, l, a, b), sign(s, l, b, c), sign(s, l, c, a)];
    let clear: Vec<i8> = edges.iter().flatten().copied().collect();
    if clear.iter().any(|&e| e > 0) && clear.iter().any(|&e| e < 0) {
        return Some(false);
    }
    (clear.len() == 3).then_some(true)
}
