//! Ray-traced shadow ground truth on obvhs, with a watertight ray-triangle test.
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

use glam::{Mat4, Vec3, Vec3A, Vec4};
use obvhs::BvhBuildParams;
use obvhs::aabb::Aabb;
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::builder::build_cwbvh;
use obvhs::ray::{Ray, RayHit};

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
/// Rays with a non-finite origin, direction or range, or a zero direction (or one too short
/// for its length to be representable, below about 1e-19), hit nothing: a
/// ground truth must not invent occluders from garbage input, and callers can check their
/// rays. Degenerate (zero-area) triangles are kept but are never hit.
#[derive(Debug)]
pub struct RayScene {
    bvh: CwBvh,
    /// Triangle vertices in BVH leaf order (`slot`), so leaves read contiguous memory.
    slots: Vec<[Vec3A; 3]>,
    /// Original triangle id of each slot (`bvh.primitive_indices`).
    slot_ids: Vec<u32>,
    /// Triangle vertices by original id.
    by_id: Vec<[Vec3; 3]>,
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
struct Query {
    sheared: Sheared,
    traversal: Ray,
    /// Length of the caller's direction: traversal t = shift + caller t * len.
    len: f32,
}

impl Query {
    fn new(origin: Vec3, dir: Vec3, t_max: f32) -> Option<Query> {
        if !origin.is_finite() || !dir.is_finite() || t_max.is_nan() {
            return None;
        }
        let len = dir.length();
        if !(len > 0.0 && len.is_finite()) {
            return None;
        }
        // +0.0 turns -0.0 into +0.0: obvhs picks slab sides by `d < 0`, the inverse by sign.
        let unit = Vec3A::from(dir / len) + Vec3A::ZERO;
        let inv = unit.to_array().map(|c| if c.abs() > 1e-20 { 1.0 / c } else { 1e20f32.copysign(c) });
        let tmax = (t_max * len + TRAVERSAL_SHIFT) * (1.0 + 1e-5);
        let traversal = Ray {
            origin: Vec3A::from(origin) - unit * TRAVERSAL_SHIFT,
            direction: unit,
            inv_direction: Vec3A::from_array(inv),
            tmin: 0.0,
            tmax: if tmax.is_finite() { tmax } else { f32::INFINITY },
        };
        Some(Query { sheared: Sheared::new(Vec3A::from(origin), Vec3A::from(dir)), traversal, len })
    }

    /// A traversal-ray t at or beyond a hit at caller-t `t`, to prune boxes behind it.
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
        let (diagonal, magnitude) =
            if by_id.is_empty() { (0.0, 0.0) } else { ((max - min).length(), min.abs().max(max.abs()).max_element()) };
        let pad = PADDING_RELATIVE_TO_SIZE * diagonal + OFFSET_RELATIVE_TO_MAGNITUDE * magnitude + 1e-30;
        let aabbs: Vec<Aabb> = by_id
            .iter()
            .map(|t| {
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
        let slots = slot_ids.iter().map(|&id| by_id[id as usize].map(Vec3A::from)).collect();
        Ok(RayScene { bvh, slots, slot_ids, by_id, diagonal, magnitude })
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
    pub fn normal(&self, id: u32) -> Option<Vec3> {
        let [a, b, c] = self.triangle(id)?;
        let n = (b - a).cross(c - a).normalize_or_zero();
        (n != Vec3::ZERO).then_some(n)
    }

    /// The distance occlusion rays start off the surface in [`shadow_truth`]:
    /// `1e-5 · diagonal + 1e-6 · largest |coordinate|` of the scene.
    pub fn offset(&self) -> f32 {
        OFFSET_RELATIVE_TO_SIZE * self.diagonal + OFFSET_RELATIVE_TO_MAGNITUDE * self.magnitude
    }

    /// Length of the diagonal of the scene's bounding box.
    pub fn diagonal(&self) -> f32 {
        self.diagonal
    }

    /// The closest hit with `0 <= t <= t_max` on the ray `origin + t * dir` (`dir` need not be
    /// unit length; `t` is in its units). Both faces of every triangle are hit.
    pub fn first_hit(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<Hit> {
        self.first_hit_skipping(origin, dir, 0.0, t_max, u32::MAX)
    }

    fn first_hit_skipping(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32, skip: u32) -> Option<Hit> {
        if self.slots.is_empty() || t_min.is_nan() {
            return None;
        }
        let query = Query::new(origin, dir, t_max)?;
        let mut best: Option<(f32, Vec3, usize)> = None;
        let mut best_t = t_max;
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
        best.map(|(t, barycentrics, slot)| Hit { t, triangle: self.slot_ids[slot], barycentrics })
    }

    /// Whether any triangle meets the ray `origin + t * dir` with `t_min <= t <= t_max`. Stops
    /// at the first hit found.
    pub fn occluded(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool {
        self.occluded_skipping(origin, dir, t_min, t_max, u32::MAX)
    }

    fn occluded_skipping(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32, skip: u32) -> bool {
        if self.slots.is_empty() || t_min.is_nan() || t_min > t_max {
            return false;
        }
        let Some(query) = Query::new(origin, dir, t_max) else { return false };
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
        let nx = 2.0 * fx / self.width as f32 - 1.0;
        let ny = 1.0 - 2.0 * fy / self.height as f32;
        let (lo, hi) = self.depth_range.ends();
        let unproject = |z: f32| self.inverse_view_projection * Vec4::new(nx, ny, z, 1.0);
        let (h_lo, h_hi, h_mid) = (unproject(lo), unproject(hi), unproject(0.5 * (lo + hi)));
        let (near, far) = if h_lo.w.abs() >= h_hi.w.abs() { (h_lo, h_hi) } else { (h_hi, h_lo) };
        let origin = near.truncate() / near.w;
        let mid = h_mid.truncate() / h_mid.w;
        let direction = (mid - origin).normalize_or_zero();
        if !origin.is_finite() || !direction.is_finite() || direction == Vec3::ZERO {
            return None;
        }
        // A far plane at (or numerically near) infinity, or past it, leaves the ray unbounded.
        let far_point = far.truncate() / far.w;
        let t_far = (far_point - origin).dot(direction);
        let same_side = far.w != 0.0 && far.w.signum() == near.w.signum();
        let t_max = if same_side && t_far.is_finite() && t_far > 0.0 { t_far } else { f32::INFINITY };
        Some(PixelRay { origin, direction, t_max })
    }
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
/// 2. The normal is the hit triangle's geometric normal flipped to the camera's side (a closed
///    mesh is seen from outside, but a single sheet such as a ground plane may be seen from
///    either side). A degenerate triangle takes the reversed view direction.
/// 3. With `to_light = L.xyz − p · L.w` (towards a point light, or along L.xyz for a
///    directional one), the point is **back-facing the light** when `normal · to_light <= 0`:
///    it is then shadowed, with no occlusion ray. Grazing light counts as back-facing.
/// 4. Otherwise the **offset rule**: the occlusion ray starts at `p + normal · ε`, with
///    ε = [`RayScene::offset`] (1e-5 of the scene diagonal plus 1e-6 of its largest coordinate
///    magnitude), i.e. just off the surface on the side that both the camera and the light
///    are on, and it ignores the primary triangle (which, being planar, cannot occlude its
///    own point). The offset absorbs the rounding of the hit point, so neighbouring triangles
///    at a crease are still tested. For a point light the ray is the segment from there to
///    the light, ending ε short of it (a light lying on a surface is not blocked by that
///    surface); a light closer than ε to the start is unoccluded. For a directional light the
///    ray runs along L.xyz to infinity. Any hit on it marks the pixel shadowed.
pub fn shadow_truth_with_threads(
    scene: &RayScene,
    params: &TruthParams,
    threads: usize,
) -> Result<TruthImage, TruthError> {
    if !params.inverse_view_projection.is_finite() {
        return Err(TruthError::NonFiniteMatrix);
    }
    let light = Light::from_homogeneous(params.light)?.homogeneous();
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
                    *out = shade_pixel(scene, params, light, x as u32, y as u32);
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

fn shade_pixel(scene: &RayScene, params: &TruthParams, light: Vec4, x: u32, y: u32) -> TruthPixel {
    shade_ray(scene, params.pixel_ray(x, y), light)
}

/// The truth at any image point (`fx`, `fy`) in pixel units (see [`TruthParams::pixel_ray_at`]),
/// by the same rules as [`shadow_truth`].
pub fn shade_sample(scene: &RayScene, params: &TruthParams, fx: f32, fy: f32) -> TruthPixel {
    shade_ray(scene, params.pixel_ray_at(fx, fy), params.light)
}

fn shade_ray(scene: &RayScene, ray: Option<PixelRay>, light: Vec4) -> TruthPixel {
    let Some(ray) = ray else { return TruthPixel::EMPTY };
    let Some(hit) = scene.first_hit(ray.origin, ray.direction, ray.t_max) else { return TruthPixel::EMPTY };
    let Some([a, b, c]) = scene.triangle(hit.triangle) else { return TruthPixel::EMPTY };
    let w = hit.barycentrics;
    let position = w.x * a + w.y * b + w.z * c;
    let mut normal = scene.normal(hit.triangle).unwrap_or(-ray.direction);
    if normal.dot(ray.direction) > 0.0 {
        normal = -normal;
    }
    let to_light = light.truncate() - position * light.w;
    let light_side = normal.dot(to_light) > 0.0;
    let back_facing_light = !light_side;
    let shadowed = back_facing_light || {
        let eps = scene.offset();
        let start = position + normal * eps;
        if light.w == 0.0 {
            scene.occluded_skipping(start, to_light, 0.0, f32::INFINITY, hit.triangle)
        } else {
            let segment = light.truncate() - start;
            let length = segment.length();
            length > eps && scene.occluded_skipping(start, segment, 0.0, 1.0 - eps / length, hit.triangle)
        }
    };
    TruthPixel { covered: true, shadowed, back_facing_light, triangle: Some(hit.triangle), t: hit.t, position, normal }
}
