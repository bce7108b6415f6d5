//! Stage 3, facing: how each face is turned to a light, decided once per face per light.
//!
//! Facing is three-valued ([`Facing`]): a face is *lit* when the light is clearly on its front
//! side, *back* when clearly behind, and *in-plane* when the light lies in its plane or within
//! a thin band about it (a zero-area face holds every light). Every later stage reads these
//! values, so every edge sees the same decision and the volume stays closed whatever the
//! numerics.
//!
//! # The rule
//!
//! For the face `a b c` with `n = (b − a) × (c − a)` and the light `L`, let `D = n·(L − a)`
//! (`D = n·l` for a directional light `(l, 0)`), and
//! `S = max over the corners v of |L − v|·|e₁(v)|·|e₂(v)|`, the product of the light's distance
//! from `v` and the two edges at `v` (`|l|` in place of `|L − v|` for a directional light).
//! `D / S` is at most the sine of the angle at which the face's plane passes the light, seen
//! from the face. The face is
//! - lit when `D > β·S`, back when `D < −β·S`, and in-plane otherwise, with `β = 2⁻¹⁸`
//!   ([`IN_PLANE_BAND`]).
//!
//! Why a band, and why `2⁻¹⁸`: a face whose plane passes within `β` (relatively) of the light
//! sweeps a prism whose far vertices `(v − L, 0)` lie within about `β` of one great circle.
//! They are rounded to f32 (`2⁻²⁴` relative), and the view transform rounds them again
//! (`γ₄ < 5·2⁻²⁴`), so each direction can turn by about `6·2⁻²⁴`, and the orientation of the
//! prism at infinity, a determinant of three of them, is unreliable once `D/S` is below about
//! `3·6·2⁻²⁴ ≈ 2⁻²⁰`. Its edges at infinity between nearly opposite directions can then take
//! any great circle. No f32 volume is reliable there, so the band, four times wider than that
//! error, takes such a face out of casting. `docs/precision.md` shows what that changes in the
//! shadow: only points inside the flat prisms of those faces.
//!
//! # In-plane faces cast nothing
//!
//! A face casts by sweeping a prism away from the light: the points `v + t(v − L)`, `t ≥ 0`, for
//! `v` in the face (for a directional light, `v + t·d`). When the face's plane `P` holds `L`
//! (or is parallel to `d`), every swept point is in `P`: the prism is flat, of zero volume, and
//! adds nothing to the winding of any point off `P`. Within the band the prism is not flat but
//! below what f32 resolves, and it is dropped the same way. So an in-plane face casts under
//! *no* casting rule (back faces, lit faces or two-sided). That keeps the volume non-degenerate:
//! - A silhouette edge has non-zero multiplicity, so some face on it casts, and that face's
//!   plane clearly misses the light. A light on the edge's line, or at one of its vertices, or
//!   within the band of them, lies in the band of every face on the edge, so the side quad
//!   `(a, b, b', a')` spans a true plane (positive area), and no vertex at the light is ever
//!   extruded (no `(0, 0, 0, 0)` far vertex).
//! - Caps are casting faces, so the light is never a vertex of one, and a far cap triangle
//!   `(a − L, b − L, c − L)` at infinity is well-conditioned.
//!
//! The winding stays right for the rule. For a point `p` off every in-plane face's prism, the
//! volume's winding at `p` is the signed number of casting faces that the segment `L → p`
//! crosses. With back-face casting on a closed mesh, that is the number of back faces crossed:
//! each exit from the solid along the segment crosses one, so `p` is shadowed exactly when the
//! segment leaves the solid. Two-sided casting counts every crossed face that casts; lit-face
//! casting casts only lit faces. `testing::expected_winding` checks this independently.
//!
//! # The fast path and its error bound
//!
//! The fast path evaluates a precomputed f32 plane, `s = n·L.xyz + d·L.w` (the plane scaled by
//! a power of two, so `s` is `D` scaled), and a per-face error bound `e`. Each run of 64 faces
//! also stores a bounding sphere and the range `[k_min, k_max]` of `2ᵐ·max_v |e₁(v)||e₂(v)|`
//! (the edge products in the plane's scale), which bound the face's `S` between `k_min·near`
//! and `k_max·far`, `near` and `far` the light's least and greatest distance to the sphere.
//! So a face is decided without touching its vertices when `|s| > e + β·k_max·far` (lit or
//! back) or `|s| ≤ β·k_min·near − e` (in-plane); otherwise (rarely: only faces whose plane
//! passes near the band's edge, or meshes whose f32 planes cannot resolve the band) the rule is
//! evaluated in f64 from the vertices. That evaluation errs by about `2⁻⁴⁹·S`, so it agrees
//! with the rule except within `2⁻³¹` (relatively) of the band's edge, where either answer is
//! right: the volume only needs every stage to read the same one. No allocation, no exact
//! arithmetic: f64's error is far inside the band.
//!
//! The bound `e`: planes are built in f64 from the f32 vertices and scaled by a power of two (an
//! exact step) so that the largest normal component lies in [1, 2). With `u = 2⁻⁵³`, each
//! f64 normal component is within `8u(|p|+|q|)` of the exact cross product (two rounded
//! differences, two products and a subtraction, for the component `p − q`), and `d = −n·a`
//! carries that error times `|a|` plus `4u Σ|nᵢaᵢ|`. Rounding to f32 adds `2⁻²⁴` relative per
//! value (plus `2⁻¹⁵⁰` absolute for an offset that lands in the subnormal range), and the f32
//! dot product of four terms adds at most `γ₄ Σ|terms|` (`γ₄ < 5·2⁻²⁴`). Folding the normal and
//! offset terms into one per-face scalar `t` with the mesh's reach `R = max |v|₁` gives
//! `|s − s_exact| ≤ t·S'` with `S' = |L.xyz|₁ + R·|L.w|`, and `t` is stored doubled to cover the
//! rounding of that product itself.
//!
//! That relative bound holds only without underflow and overflow. So the light is first scaled
//! by a power of two `2ᵏ` (computed in f64, exact, and `s` is linear in `L`, so its sign is
//! kept) that brings `S'` into [1, 2). Then no product overflows (`|s| < 4`), the bound `t·S' ≥
//! 2⁻²³` is a normal number, and what underflow remains is absolute: each of the four products
//! errs by at most `2⁻¹⁵⁰` when it lands below the normal range, and each scaled light
//! component by at most `2⁻¹⁵⁰` when scaling down makes it subnormal (times `|nᵢ| ≤ 2`; `w` is a
//! power of two no smaller than `2⁻¹³⁰` and stays exact). Sums of subnormals are exact. So
//! `|s − s_exact| ≤ t·S' + 10·2⁻¹⁵⁰`, and the fast path uses `e = t·S' + 2⁻¹⁴⁶`. The band terms
//! are rounded outwards (widened by `2⁻²⁰` relative, which also covers the f32 sums they enter).

use glam::{DVec3, Vec4};

/// How a face is turned to a light (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Facing {
    /// The light is on the face's front side, outside the band (see the module docs).
    Lit,
    /// The light is behind the face, outside the band.
    Back,
    /// The face's plane holds the light or passes within the band of it (always so for a
    /// zero-area face): its prism is flat or below what f32 resolves, and it casts under no rule.
    InPlane,
}

pub use crate::geometry::directional_facing_sign;
use crate::geometry::triangle_distance;
use crate::light::Light;
use crate::mesh::Mesh;

/// The relative band `β = 2⁻¹⁸` within which a face counts as holding the light (see the
/// module docs).
pub const IN_PLANE_BAND: f64 = 1.0 / (1u64 << 18) as f64;

/// A face plane `n·x + d = 0` with `n` the outward (counter-clockwise) normal, scaled.
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub(crate) struct FacePlane {
    pub normal: [f32; 3],
    pub offset: f32,
}

/// Face planes and their error bounds, built once per mesh. Stored as separate component
/// arrays so that the per-light test runs several faces per SIMD instruction.
///
/// Internal: classifying needs the mesh the planes came from, which
/// [`ShadowCaster::classify`](crate::caster::ShadowCaster::classify) guarantees.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct FacePlanes {
    /// Normal x, y, z and offset of every face.
    components: [Vec<f32>; 4],
    tolerances: Vec<f32>,
    /// One per 64 faces: what bounds their band (see the module docs).
    blocks: Vec<BandBlock>,
    /// `R = max |v|₁` over the vertices (at least the smallest normal f32), rounded up.
    reach: f64,
}

/// Bounds on the band's scale `S` for a run of 64 faces: a sphere holding their vertices and the
/// range of their edge products `k` (in the scale of their stored planes), exactly degenerate
/// faces left out (they are always in-plane).
#[derive(Clone, Copy, Debug, PartialEq)]
struct BandBlock {
    center: DVec3,
    radius: f64,
    k_min: f64,
    k_max: f64,
}

impl BandBlock {
    /// The scaled band's outer edge `β·k_max·far` (rounded up) and inner edge `β·k_min·near`
    /// (rounded down) for the light `l` (exact) scaled by `factor`.
    fn band(&self, l: glam::DVec4, factor: f64) -> (f32, f32) {
        let (near, far) = if l.w == 0.0 {
            let length = l.truncate().length();
            (length, length)
        } else {
            let distance = (l.truncate() - self.center).length();
            ((distance - self.radius).max(0.0), distance + self.radius)
        };
        let (widen, narrow) = (1.0 + BAND_SLACK, 1.0 - BAND_SLACK);
        let outer = round_up_f32(IN_PLANE_BAND * self.k_max * far * factor * widen);
        let inner = round_down_f32(IN_PLANE_BAND * self.k_min * near * factor * narrow);
        (outer, inner)
    }
}

/// The relative widening of the band's edges in the fast path and in the cluster cones: it
/// covers the f64 rounding of their terms, the f32 sums they enter, and the precise path's
/// `2⁻⁴⁹·S` error (see the module docs).
pub(crate) const BAND_SLACK: f64 = 1.0 / (1u64 << 20) as f64;

const U64: f64 = f64::EPSILON / 2.0;
const U32: f64 = f32::EPSILON as f64 / 2.0;

impl FacePlanes {
    /// Planes of every face of `mesh`, one run of faces at a time (see [`FacePlanesBuilder`]).
    /// The caster builds its planes together with the cluster cones, in `ClusteredEdges::new`.
    #[cfg(test)]
    pub fn new(mesh: &Mesh) -> FacePlanes {
        let mut builder = FacePlanesBuilder::new(mesh);
        let mut run = FaceRun::default();
        let faces = mesh.triangles().len();
        for start in (0..faces).step_by(RUN_FACES) {
            run.gather(mesh, start..(start + RUN_FACES).min(faces));
            builder.push_run(&run);
        }
        builder.finish()
    }

    /// Normal x, y, z and offset arrays, one entry per face.
    pub fn components(&self) -> [&[f32]; 4] {
        let [x, y, z, d] = &self.components;
        [x, y, z, d]
    }

    pub fn len(&self) -> usize {
        self.tolerances.len()
    }

    /// Every stored number's bits (planes, bounds, band blocks, reach), for tests that compare
    /// two builds bit for bit (`==` would let `-0.0` equal `0.0`).
    #[cfg(test)]
    pub fn bit_pattern(&self) -> Vec<u64> {
        let mut bits: Vec<u64> = self.components.iter().flatten().map(|x| u64::from(x.to_bits())).collect();
        bits.extend(self.tolerances.iter().map(|x| u64::from(x.to_bits())));
        for b in &self.blocks {
            bits.extend([b.center.x, b.center.y, b.center.z, b.radius, b.k_min, b.k_max].map(f64::to_bits));
        }
        bits.push(self.reach.to_bits());
        bits
    }

    /// Decides every face for `light` into `lit` (resized as needed, its storage reused) and
    /// returns how many faces the fast path left to the per-face f64 rule. `mesh` must be the
    /// mesh the planes came from.
    pub(crate) fn classify(&self, mesh: &Mesh, light: &Light, lit: &mut FaceSet) -> usize {
        self.classify_range(mesh, light, 0..self.len(), lit)
    }

    /// Like [`FacePlanes::classify`], deciding only faces in `faces` (the other bits keep their
    /// previous values; `lit` is resized to the face count).
    pub(crate) fn classify_range(
        &self,
        mesh: &Mesh,
        light: &Light,
        faces: std::ops::Range<usize>,
        lit: &mut FaceSet,
    ) -> usize {
        self.classify_range_with(FacingKernel::default(), mesh, light, faces, lit)
    }

    /// [`FacePlanes::classify_range`] with the fast path's bits assembled by `kernel`: every
    /// kernel makes the same decisions, bit for bit.
    pub(crate) fn classify_range_with(
        &self,
        kernel: FacingKernel,
        mesh: &Mesh,
        light: &Light,
        faces: std::ops::Range<usize>,
        lit: &mut FaceSet,
    ) -> usize {
        lit.resize(self.len());
        let exact_light = light.homogeneous().as_dvec4();
        let (l, scale, factor) = self.scaled_light(exact_light);
        let positions = mesh.positions();
        let mut fallbacks = 0;
        // Whole 64-face words at a time: each face sets its lit and in-plane bits and, when the
        // bounds cannot decide, its bit in an undecided mask, without branches; the rare
        // undecided faces then go to the per-face rule.
        let mut face = faces.start;
        while face < faces.end {
            let word_end = ((face / 64 + 1) * 64).min(faces.end);
            let (outer, inner) = self.blocks[face / 64].band(exact_light, factor);
            let [x, y, z, d] = self.components();
            let run = PlaneRun {
                planes: [&x[face..word_end], &y[face..word_end], &z[face..word_end], &d[face..word_end]],
                tolerances: &self.tolerances[face..word_end],
            };
            let band = Band { light: l, scale, outer, inner };
            let [lit_run, in_plane_run, decided_run] = match kernel {
                FacingKernel::Scalar => run.bits_scalar(&band),
                FacingKernel::Simd => run.bits_simd(&band),
            };
            let shift = face % 64;
            let (mut lit_bits, mut in_plane_bits) = (lit_run << shift, in_plane_run << shift);
            let range_bits =
                if word_end - face == 64 { u64::MAX } else { ((1u64 << (word_end - face)) - 1) << (face % 64) };
            let mut pending = range_bits & !(decided_run << shift);
            while pending != 0 {
                let bit = pending.trailing_zeros() as usize;
                pending &= pending - 1;
                fallbacks += 1;
                let corners = mesh.triangles()[face / 64 * 64 + bit].map(|i| positions[i as usize].as_dvec3());
                match precise_facing(corners, exact_light) {
                    Facing::Lit => lit_bits |= 1 << bit,
                    Facing::InPlane => in_plane_bits |= 1 << bit,
                    Facing::Back => {}
                }
            }
            lit.write_word(face / 64, range_bits, lit_bits, in_plane_bits);
            face = word_end;
        }
        fallbacks
    }

    /// The light scaled by a power of two so that the bound's scale `|L.xyz|₁ + R·|L.w|` lies
    /// in [1, 2), that scale rounded up, and the power of two (see the module docs).
    fn scaled_light(&self, l64: glam::DVec4) -> (Vec4, f32, f64) {
        let scale = (l64.truncate().abs().element_sum() + self.reach * l64.w.abs()) * (1.0 + 4.0 * U64);
        // A valid light is finite and non-zero, and R < 2¹³⁰, so the scale is a normal f64.
        let exponent = scale.log2().floor() as i32;
        let factor = 2f64.powi(-exponent);
        let scaled = (l64 * factor).as_vec4();
        (scaled, (round_up_f32(scale * factor) * (1.0 + 4.0 * f32::EPSILON)).max(1.0), factor)
    }
}

/// Faces per [`FaceRun`]: one cluster's worth (the caster's `CLUSTER_FACES`), two band blocks.
pub(crate) const RUN_FACES: usize = 128;

/// The geometry of up to [`RUN_FACES`] consecutive faces, computed once for their planes and
/// their cluster's cone, as structure of arrays in f64: the loops over it have fixed trip
/// counts and no per-face branches, so they run two faces per SIMD instruction. Lanes past
/// [`len`](Self::len) hold finite leftovers that no caller reads.
#[derive(Clone)]
pub(crate) struct FaceRun {
    len: usize,
    /// `corners[3·k + axis][face]`: coordinate `axis` of corner `k` (the triangle `a b c`).
    corners: [[f64; RUN_FACES]; 9],
    /// `(b − a) × (c − a)`, unscaled, one array per axis.
    pub normal: [[f64; RUN_FACES]; 3],
    /// The largest of [`edge_products`], as the root of the product of the two longest edges'
    /// squares: a few `u` (`2⁻⁵³`) off, which the band's slack (`BAND_SLACK`, `2⁻²⁰`) covers
    /// wherever it bounds the band.
    pub largest_edge_product: [f64; RUN_FACES],
    /// `|b − a|·|c − a|`, as the root of the squares' product (a few `u` off).
    pub first_edges_product: [f64; RUN_FACES],
}

impl Default for FaceRun {
    fn default() -> FaceRun {
        FaceRun {
            len: 0,
            corners: [[0.0; RUN_FACES]; 9],
            normal: [[0.0; RUN_FACES]; 3],
            largest_edge_product: [0.0; RUN_FACES],
            first_edges_product: [0.0; RUN_FACES],
        }
    }
}

impl FaceRun {
    /// How many faces the run holds.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Faces `faces` of `mesh` (at most [`RUN_FACES`]), with their normals and edge products.
    pub fn gather(&mut self, mesh: &Mesh, faces: std::ops::Range<usize>) {
        let positions = mesh.positions();
        let triangles = &mesh.triangles()[faces];
        assert!(triangles.len() <= RUN_FACES, "a run holds at most {RUN_FACES} faces");
        self.len = triangles.len();
        for (i, t) in triangles.iter().enumerate() {
            for (k, &v) in t.iter().enumerate() {
                let p = positions[v as usize];
                self.corners[3 * k][i] = f64::from(p.x);
                self.corners[3 * k + 1][i] = f64::from(p.y);
                self.corners[3 * k + 2][i] = f64::from(p.z);
            }
        }
        self.derive();
    }

    /// A run of the triangles `faces` given by their corners (for tests).
    #[cfg(test)]
    pub fn of_corners(faces: &[[DVec3; 3]]) -> FaceRun {
        let mut run = FaceRun { len: faces.len(), ..FaceRun::default() };
        for (i, face) in faces.iter().enumerate() {
            for (k, q) in face.iter().enumerate() {
                for (axis, &x) in q.as_ref().iter().enumerate() {
                    run.corners[3 * k + axis][i] = x;
                }
            }
        }
        run.derive();
        run
    }

    /// Normals and edge products of every lane, in the operation order of glam's `DVec3` (the
    /// cross product, and dot products summed left to right).
    fn derive(&mut self) {
        let [ax, ay, az, bx, by, bz, cx, cy, cz] = &self.corners;
        let [nx, ny, nz] = &mut self.normal;
        for i in 0..RUN_FACES {
            let (e1x, e1y, e1z) = (bx[i] - ax[i], by[i] - ay[i], bz[i] - az[i]);
            let (e2x, e2y, e2z) = (cx[i] - ax[i], cy[i] - ay[i], cz[i] - az[i]);
            let (e3x, e3y, e3z) = (cx[i] - bx[i], cy[i] - by[i], cz[i] - bz[i]);
            let ab = e1x * e1x + e1y * e1y + e1z * e1z;
            let ac = e2x * e2x + e2y * e2y + e2z * e2z;
            let bc = e3x * e3x + e3y * e3y + e3z * e3z;
            nx[i] = e1y * e2z - e2y * e1z;
            ny[i] = e1z * e2x - e2z * e1x;
            nz[i] = e1x * e2y - e2x * e1y;
            self.largest_edge_product[i] = larger(larger(ab * ac, ab * bc), ac * bc).sqrt();
            self.first_edges_product[i] = (ab * ac).sqrt();
        }
    }

    /// [`sphere_in_box`](Self::sphere_in_box) of faces `faces`, their box computed here.
    #[cfg(test)]
    pub fn bounding_sphere(&self, faces: std::ops::Range<usize>) -> (DVec3, f64) {
        self.sphere_in_box(faces.clone(), self.corner_box(faces))
    }

    /// A sphere holding every corner of faces `faces` (a sub-range of the run), given their
    /// [`corner_box`](Self::corner_box) `(lo, hi)`: the centre of the box, and the largest
    /// distance to it widened for rounding. sqrt is monotone and correctly rounded, so one
    /// root of the largest square is the largest distance.
    fn sphere_in_box(&self, faces: std::ops::Range<usize>, (lo, hi): (DVec3, DVec3)) -> (DVec3, f64) {
        let center = (lo + hi) * 0.5;
        let mut farthest = 0.0f64;
        for k in 0..3 {
            let [x, y, z] = [0, 1, 2].map(|axis| &self.corners[3 * k + axis][faces.clone()]);
            farthest = larger(farthest, farthest_squared([x, y, z], center));
        }
        (center, farthest.sqrt() * (1.0 + 1e-12))
    }

    /// The box of every corner of faces `faces`.
    fn corner_box(&self, faces: std::ops::Range<usize>) -> (DVec3, DVec3) {
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for (axis, (lo, hi)) in lo.iter_mut().zip(&mut hi).enumerate() {
            for k in 0..3 {
                extremes(&self.corners[3 * k + axis][faces.clone()], lo, hi);
            }
        }
        (DVec3::from_array(lo), DVec3::from_array(hi))
    }
}

/// Lowers `lo` and raises `hi` to the extremes of `values`, by plain comparisons (every value
/// is finite, so there are no NaN rules to pay for), four independent lanes at a time.
fn extremes(values: &[f64], lo: &mut f64, hi: &mut f64) {
    let (mut l, mut h) = ([*lo; 4], [*hi; 4]);
    let mut chunks = values.chunks_exact(4);
    for chunk in &mut chunks {
        for k in 0..4 {
            l[k] = if chunk[k] < l[k] { chunk[k] } else { l[k] };
            h[k] = if chunk[k] > h[k] { chunk[k] } else { h[k] };
        }
    }
    for &x in chunks.remainder() {
        l[0] = if x < l[0] { x } else { l[0] };
        h[0] = if x > h[0] { x } else { h[0] };
    }
    let smaller = |a: f64, b: f64| if a < b { a } else { b };
    *lo = smaller(smaller(l[0], l[1]), smaller(l[2], l[3]));
    *hi = larger(larger(h[0], h[1]), larger(h[2], h[3]));
}

/// The largest squared distance from `center` to the points `(x[i], y[i], z[i])`.
fn farthest_squared([x, y, z]: [&[f64]; 3], center: DVec3) -> f64 {
    let mut far = [0.0f64; 4];
    let n = x.len().min(y.len()).min(z.len());
    let (x, y, z) = (&x[..n], &y[..n], &z[..n]);
    let squared = |i: usize| {
        let (dx, dy, dz) = (x[i] - center.x, y[i] - center.y, z[i] - center.z);
        dx * dx + dy * dy + dz * dz
    };
    let whole = n / 4 * 4;
    for i in (0..whole).step_by(4) {
        for (k, far) in far.iter_mut().enumerate() {
            *far = larger(*far, squared(i + k));
        }
    }
    for i in whole..n {
        far[0] = larger(far[0], squared(i));
    }
    larger(larger(far[0], far[1]), larger(far[2], far[3]))
}

/// Builds [`FacePlanes`] block by block (64 faces, the last one possibly shorter), from
/// [`FaceRun`]s, so that a caller that also needs the faces' geometry (the cluster cones)
/// computes it once.
pub(crate) struct FacePlanesBuilder {
    components: [Vec<f32>; 4],
    tolerances: Vec<f32>,
    blocks: Vec<BandBlock>,
    reach: f64,
    inverse_reach: f64,
    /// Every block's lanes, reused: [`PlaneBlock::fill`] writes all of them, so a fresh block
    /// per 64 faces would only be zeroed (6.5 KB) for nothing.
    block: PlaneBlock,
}

impl FacePlanesBuilder {
    pub fn new(mesh: &Mesh) -> FacePlanesBuilder {
        FacePlanesBuilder::reusing(mesh, FacePlanes::default())
    }

    /// A builder that writes into the storage of `planes` (its contents dropped): a refit of
    /// the same mesh's faces then allocates nothing.
    pub fn reusing(mesh: &Mesh, planes: FacePlanes) -> FacePlanesBuilder {
        FacePlanesBuilder::reusing_with_reach(mesh.triangles().len(), reach_of(mesh.positions()), planes)
    }

    /// Like [`reusing`](Self::reusing), with the mesh's reach `max |v|₁` ([`reach_of`])
    /// computed by the caller, for `faces` faces.
    pub fn reusing_with_reach(faces: usize, reach: f64, planes: FacePlanes) -> FacePlanesBuilder {
        let FacePlanes { mut components, mut tolerances, mut blocks, .. } = planes;
        for component in &mut components {
            component.clear();
            component.reserve_exact(faces);
        }
        tolerances.clear();
        tolerances.reserve_exact(faces);
        blocks.clear();
        blocks.reserve_exact(faces.div_ceil(64));
        let reach = reach.max(f32::MIN_POSITIVE as f64);
        let inverse_reach = inverse_rounded_up(reach);
        FacePlanesBuilder { components, tolerances, blocks, reach, inverse_reach, block: PlaneBlock::new() }
    }

    /// The planes and the band block of every face of `run`, in face order: its first 64
    /// faces form one block, the rest the next. Returns a sphere holding the run's corners:
    /// its one block's sphere, or the sphere about the centre of both blocks' boxes that holds
    /// both blocks' spheres (a bound no smaller than the run's own, without another pass over
    /// its corners).
    pub fn push_run(&mut self, run: &FaceRun) -> (DVec3, f64) {
        debug_assert!(self.tolerances.len().is_multiple_of(64));
        let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        let mut spheres = [(DVec3::ZERO, 0.0f64); RUN_FACES / 64];
        for (start, sphere) in (0..run.len()).step_by(64).zip(&mut spheres) {
            let faces = start..(start + 64).min(run.len());
            let (block_lo, block_hi) = run.corner_box(faces.clone());
            (lo, hi) = (lo.min(block_lo), hi.max(block_hi));
            *sphere = self.push_block(run, faces, (block_lo, block_hi));
        }
        let blocks = run.len().div_ceil(64);
        if blocks <= 1 {
            return spheres[0];
        }
        // Every corner is within |c_b − c| + r_b of the centre c; the computed sum errs by a
        // few u, far inside the widening.
        let center = (lo + hi) * 0.5;
        let reach = spheres[..blocks].iter().map(|&(c, r)| (c - center).length() + r).fold(0.0, larger);
        (center, reach * (1.0 + 1e-12))
    }

    /// The planes of faces `faces` (at most 64, starting at 0 or 64) of `run`, whose corners
    /// span the box `corner_box`, and their band block; returns the block's sphere.
    fn push_block(&mut self, run: &FaceRun, faces: std::ops::Range<usize>, corner_box: (DVec3, DVec3)) -> (DVec3, f64) {
        let count = faces.len();
        let block = &mut self.block;
        block.fill(run, faces.start, count, self.inverse_reach);
        for (component, values) in self.components.iter_mut().zip(&block.components) {
            component.extend_from_slice(&values[..count]);
        }
        self.tolerances.extend_from_slice(&block.tolerances[..count]);
        let (k_min, k_max) = block.product_range();
        let (center, radius) = run.sphere_in_box(faces, corner_box);
        self.blocks.push(BandBlock { center, radius, k_min, k_max });
        (center, radius)
    }

    pub fn finish(self) -> FacePlanes {
        let FacePlanesBuilder { components, tolerances, blocks, reach, .. } = self;
        FacePlanes { components, tolerances, blocks, reach: reach * (1.0 + 4.0 * U64) }
    }
}

/// The planes of one block of 64 faces, computed lane by lane (see [`PlaneBlock::fill`]),
/// and the kernel's scratch lanes. Every fill overwrites every lane, so one block serves a
/// whole build.
struct PlaneBlock {
    components: [[f32; 64]; 4],
    tolerances: [f32; 64],
    /// Each face's largest edge product in its plane's scale, or `+∞` (for the minimum) and
    /// `0` (for the maximum) for faces past the block's end and faces with no usable plane.
    products_min: [f64; 64],
    products_max: [f64; 64],
    scaled: ScaledLanes,
    /// Stage 3 of [`PlaneBlock::fill`]: the error bound before rounding to f32.
    bound: [f64; 64],
}

/// Stage 1 of [`PlaneBlock::fill`]: per lane, the plane scaled into [1, 2) in f64, the terms
/// of its bound that come before rounding, and the scaled largest edge product.
struct ScaledLanes {
    plane: [[f64; 64]; 4],
    /// `max_i (err(nᵢ) + u₃₂|nᵢ|)`.
    normal_error: [f64; 64],
    /// `err(d) + u₃₂|d|`.
    offset_error: [f64; 64],
    product: [f64; 64],
    degenerate: [bool; 64],
}

impl PlaneBlock {
    /// A block to [`fill`](Self::fill); its lanes' values before the first fill are never read.
    fn new() -> PlaneBlock {
        PlaneBlock {
            components: [[0.0; 64]; 4],
            tolerances: [0.0; 64],
            products_min: [0.0; 64],
            products_max: [0.0; 64],
            scaled: ScaledLanes {
                plane: [[0.0; 64]; 4],
                normal_error: [0.0; 64],
                offset_error: [0.0; 64],
                product: [0.0; 64],
                degenerate: [false; 64],
            },
            bound: [0.0; 64],
        }
    }

    /// The plane, its error-bound scalar and its largest edge product in the plane's scale for
    /// faces `start ..` of `run`, all 64 lanes alike, then the rare cases chosen per lane by
    /// selects, in stages, each a plain loop over the lanes that vectorises (see the module
    /// docs for the bound); only the first `count` lanes count for the products.
    fn fill(&mut self, run: &FaceRun, start: usize, count: usize, inverse_reach: f64) {
        let lanes = start..start + 64;
        let corner = |k: usize| -> &[f64] { &run.corners[k][lanes.clone()] };
        let [ax, ay, az, bx, by, bz, cx, cy, cz] = std::array::from_fn(corner);
        let [nx, ny, nz] = [0, 1, 2].map(|k| &run.normal[k][lanes.clone()]);
        let largest = &run.largest_edge_product[lanes.clone()];
        let PlaneBlock { components, tolerances, products_min, products_max, scaled, bound } = self;
        // Stage 1, f64: the scale, the scaled normal and its error, the offset and its error.
        for i in 0..64 {
            let (e1x, e1y, e1z) = (bx[i] - ax[i], by[i] - ay[i], bz[i] - az[i]);
            let (e2x, e2y, e2z) = (cx[i] - ax[i], cy[i] - ay[i], cz[i] - az[i]);
            let ex = 8.0 * U64 * ((e1y * e2z).abs() + (e1z * e2y).abs());
            let ey = 8.0 * U64 * ((e1z * e2x).abs() + (e1x * e2z).abs());
            let ez = 8.0 * U64 * ((e1x * e2y).abs() + (e1y * e2x).abs());
            let magnitude = larger(largest3([nx[i].abs(), ny[i].abs(), nz[i].abs()]), largest3([ex, ey, ez]));
            scaled.degenerate[i] = magnitude == 0.0;
            let scale = inverse_binade_bits(magnitude);
            scaled.product[i] = scale * largest[i];
            let (sx, sy, sz) = (nx[i] * scale, ny[i] * scale, nz[i] * scale);
            let (tx, ty, tz) = (ex * scale, ey * scale, ez * scale);
            let offset = -(sx * ax[i] + sy * ay[i] + sz * az[i]);
            let offset_error = (tx * ax[i].abs() + ty * ay[i].abs() + tz * az[i].abs())
                + 4.0 * U64 * ((sx * ax[i]).abs() + (sy * ay[i]).abs() + (sz * az[i]).abs());
            scaled.plane[0][i] = sx;
            scaled.plane[1][i] = sy;
            scaled.plane[2][i] = sz;
            scaled.plane[3][i] = offset;
            scaled.normal_error[i] = largest3([tx + U32 * sx.abs(), ty + U32 * sy.abs(), tz + U32 * sz.abs()]);
            scaled.offset_error[i] = offset_error + U32 * offset.abs();
        }
        // Stage 2: rounding to f32.
        for (stored, exact) in components.iter_mut().zip(&scaled.plane) {
            for i in 0..64 {
                stored[i] = exact[i] as f32;
            }
        }
        // Stage 3, f64: the bound, from the rounded values.
        let [px, py, pz, pd] = &*components;
        for i in 0..64 {
            let rounded = [px[i], py[i], pz[i], pd[i]].map(|x| f64::from(x).abs());
            let normal_total = scaled.normal_error[i] + 5.0 * U32 * largest3([rounded[0], rounded[1], rounded[2]]);
            // 2⁻¹⁵⁰: an offset rounded into the subnormal range errs absolutely, not relatively.
            let offset_total = scaled.offset_error[i] + 5.0 * U32 * rounded[3] + f64::from(f32::from_bits(1)) / 2.0;
            bound[i] = 2.0 * larger(normal_total, offset_total * inverse_reach);
        }
        // Stage 4: the rare cases, by selects.
        for i in 0..64 {
            let finite = px[i].is_finite() && py[i].is_finite() && pz[i].is_finite() && pd[i].is_finite();
            let degenerate = scaled.degenerate[i];
            let tolerance = if finite { round_up_f32(bound[i]) } else { f32::INFINITY };
            tolerances[i] = if degenerate { 0.0 } else { tolerance };
            let counted = finite && !degenerate && i < count;
            products_min[i] = if counted { scaled.product[i] } else { f64::INFINITY };
            products_max[i] = if counted { scaled.product[i] } else { 0.0 };
        }
        for component in components.iter_mut() {
            for (value, &degenerate) in component.iter_mut().zip(&scaled.degenerate) {
                *value = if degenerate { 0.0 } else { *value };
            }
        }
    }

    /// `[k_min, k_max]` over the block's usable faces (`[0, 0]` when there are none).
    fn product_range(&self) -> (f64, f64) {
        let (mut low, mut high) = ([f64::INFINITY; 4], [0.0f64; 4]);
        for (lows, highs) in self.products_min.chunks_exact(4).zip(self.products_max.chunks_exact(4)) {
            for k in 0..4 {
                low[k] = if lows[k] < low[k] { lows[k] } else { low[k] };
                high[k] = larger(high[k], highs[k]);
            }
        }
        let smaller = |a: f64, b: f64| if a < b { a } else { b };
        let k_min = smaller(smaller(low[0], low[1]), smaller(low[2], low[3]));
        let k_max = larger(larger(high[0], high[1]), larger(high[2], high[3]));
        (if k_min.is_finite() { k_min } else { 0.0 }, k_max)
    }
}

/// The largest of three numbers that are not NaN (see [`larger`]).
#[inline]
fn largest3(v: [f64; 3]) -> f64 {
    larger(larger(v[0], v[1]), v[2])
}

/// `inverse_binade` for any non-negative finite `x` without checks: `2^−⌊log₂ x⌋` for a
/// normal `x`, and a finite power of two for zero (whose lane the caller then discards).
#[inline(always)]
fn inverse_binade_bits(x: f64) -> f64 {
    let exponent = (x.to_bits() >> 52) as i64 - 1023;
    f64::from_bits(((1023 - exponent) as u64) << 52)
}

/// `R = max |v|₁` over `positions`, summed in f32 as the planes' bound takes it: infinite when
/// some vertex's `|x| + |y| + |z|` overflows f32, and the planes' error bound is then unusable
/// (see [`first_beyond_reach`]).
fn reach_of(positions: &[glam::Vec3]) -> f64 {
    positions.iter().map(|p| p.abs().element_sum() as f64).fold(0.0, f64::max)
}

/// The first of `positions` whose `|x| + |y| + |z|` overflows f32: the planes' error bound
/// scales the light by the mesh's reach `R` (see the module docs), which must be finite.
pub(crate) fn first_beyond_reach(positions: &[glam::Vec3]) -> Option<usize> {
    positions.iter().position(|p| !p.abs().element_sum().is_finite())
}

/// The absolute part of the fast path's bound, `2⁻¹⁴⁶ ≥ 10·2⁻¹⁵⁰` (see the module docs).
const UNDERFLOW_SLACK: f32 = f32::from_bits(8);

/// How the fast path of facing turns face planes into bits. Every kernel makes the same
/// decisions, bit for bit (the same f32 operations in the same order, no fused multiply-add);
/// they differ in speed only.
///
/// ```
/// use shadow_volume::{Light, ShadowCaster, facing::{FaceSet, FacingKernel}, glam::Vec3, mesh::shapes};
///
/// let caster = ShadowCaster::new(&shapes::icosphere(Vec3::ZERO, 1.0, 3));
/// let light = Light::point(Vec3::new(0.3, 2.0, 0.1))?;
/// let (mut simd, mut scalar) = (FaceSet::new(), FaceSet::new());
/// caster.classify_with(FacingKernel::Simd, &light, &mut simd);
/// caster.classify_with(FacingKernel::Scalar, &light, &mut scalar);
/// assert_eq!(simd, scalar);
/// # Ok::<(), shadow_volume::LightError>(())
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum FacingKernel {
    /// One face at a time.
    Scalar,
    /// Eight faces per step, their bits assembled in registers (the `wide` crate: SSE2, the
    /// x86-64 baseline, as two 4-lane registers; AVX when the build enables it; NEON on
    /// aarch64; plain arrays elsewhere).
    #[default]
    Simd,
}

/// The scaled light and one block's band edges, as the fast path compares them.
struct Band {
    light: Vec4,
    scale: f32,
    outer: f32,
    inner: f32,
}

/// Up to 64 consecutive faces' planes (x, y, z, offset) and error bounds.
struct PlaneRun<'a> {
    planes: [&'a [f32]; 4],
    tolerances: &'a [f32],
}

impl PlaneRun<'_> {
    /// The lit, in-plane and decided bits of the run's faces (face `k` at bit `k`), one face
    /// at a time: the fast path of the module docs.
    fn bits_scalar(&self, band: &Band) -> [u64; 3] {
        self.bits_scalar_from(0, band)
    }

    /// [`FaceRun::bits_scalar`] for the faces from `start` on (the others' bits clear).
    fn bits_scalar_from(&self, start: usize, band: &Band) -> [u64; 3] {
        let [x, y, z, d] = self.planes;
        let l = band.light;
        let (mut lit, mut in_plane, mut decided) = (0u64, 0u64, 0u64);
        for k in start..x.len() {
            let value = x[k] * l.x + y[k] * l.y + z[k] * l.z + d[k] * l.w;
            let bound = self.tolerances[k] * band.scale + UNDERFLOW_SLACK;
            let (clear, within) = (value.abs() > bound + band.outer, value.abs() <= band.inner - bound);
            lit |= u64::from(clear && value > 0.0) << k;
            in_plane |= u64::from(within) << k;
            // NaN (impossible for finite input) is neither, so the per-face rule decides.
            decided |= u64::from(clear || within) << k;
        }
        [lit, in_plane, decided]
    }

    /// [`FaceRun::bits_scalar`], eight faces per step in SIMD registers (`wide::f32x8`: two
    /// SSE2 registers on x86-64, one AVX register when the build enables AVX, NEON on aarch64):
    /// the same operations in the same order, IEEE single precision either way, and each
    /// comparison's eight lanes taken as eight bits at once. The last few faces go one at a time.
    fn bits_simd(&self, band: &Band) -> [u64; 3] {
        use wide::f32x8;
        let [x, y, z, d] = self.planes;
        let l = band.light;
        let (lx, ly, lz, lw) = (f32x8::splat(l.x), f32x8::splat(l.y), f32x8::splat(l.z), f32x8::splat(l.w));
        let (scale, slack) = (f32x8::splat(band.scale), f32x8::splat(UNDERFLOW_SLACK));
        let (outer, inner, zero) = (f32x8::splat(band.outer), f32x8::splat(band.inner), f32x8::ZERO);
        let load = |v: &[f32], k: usize| f32x8::from(<[f32; 8]>::try_from(&v[k..k + 8]).expect("eight faces from k"));
        let (mut lit, mut in_plane, mut decided) = (0u64, 0u64, 0u64);
        let whole = x.len() / 8 * 8;
        for k in (0..whole).step_by(8) {
            let value = load(x, k) * lx + load(y, k) * ly + load(z, k) * lz + load(d, k) * lw;
            let bound = load(self.tolerances, k) * scale + slack;
            let size = value.abs();
            let clear = size.simd_gt(bound + outer);
            let within = size.simd_le(inner - bound);
            lit |= u64::from((clear & value.simd_gt(zero)).to_bitmask()) << k;
            in_plane |= u64::from(within.to_bitmask()) << k;
            decided |= u64::from((clear | within).to_bitmask()) << k;
        }
        let [tail_lit, tail_in_plane, tail_decided] = self.bits_scalar_from(whole, band);
        [lit | tail_lit, in_plane | tail_in_plane, decided | tail_decided]
    }
}

/// The larger of two numbers that are not NaN, by one comparison (`f64::max`'s NaN rules cost
/// several instructions, in loops that run for every face on every refit).
#[inline]
pub(crate) fn larger(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// An upper bound on `1/x` for a positive normal `x`, such that `y·bound`, rounded, is still at
/// least the exact `y/x`: `fl(1/x)` is within `u` of it, and the factor `1 + 8u` lifts both
/// roundings (of the bound and of the product) above it.
fn inverse_rounded_up(x: f64) -> f64 {
    (1.0 / x) * (1.0 + 8.0 * U64)
}

#[cfg(test)]
/// `2^−⌊log₂ x⌋`, read from the bits of `x`, so that `x` times it lies in [1, 2) exactly: no
/// rounding of a logarithm near a power of two. `x` must be a normal f64 below `2¹⁰²³`, as every
/// plane magnitude is (products of f32 differences lie in `[2⁻²⁹⁸, 2²⁵⁹]`).
fn inverse_binade(x: f64) -> f64 {
    debug_assert!(x.is_normal() && x > 0.0 && x < 2f64.powi(1023));
    let exponent = (x.to_bits() >> 52) as i64 - 1023;
    f64::from_bits(((1023 - exponent) as u64) << 52)
}

#[cfg(test)]
mod plane_scale_tests {
    use super::*;

    /// The per-face code that the block kernel ([`PlaneBlock::fill`]) replaced, kept as its reference:
    /// one face at a time, with early returns for the rare cases.
    mod reference {
        use super::super::*;

        pub struct FaceGeometry {
            pub corners: [DVec3; 3],
            pub normal: DVec3,
            pub largest_edge_product: f64,
        }

        impl FaceGeometry {
            pub fn new(corners: [DVec3; 3]) -> FaceGeometry {
                let [a, b, c] = corners;
                let (e1, e2) = (b - a, c - a);
                let (ab, ac, bc) = (e1.length_squared(), e2.length_squared(), (c - b).length_squared());
                FaceGeometry {
                    corners,
                    normal: e1.cross(e2),
                    largest_edge_product: larger(larger(ab * ac, ab * bc), ac * bc).sqrt(),
                }
            }
        }

        fn largest(v: DVec3) -> f64 {
            larger(larger(v.x, v.y), v.z)
        }

        pub fn bounding_sphere(faces: &[[DVec3; 3]]) -> (DVec3, f64) {
            let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
            for q in faces.iter().flatten() {
                (lo, hi) = (lo.min(*q), hi.max(*q));
            }
            let center = (lo + hi) * 0.5;
            let farthest = faces.iter().flatten().map(|q| (*q - center).length_squared()).fold(0.0, f64::max);
            (center, farthest.sqrt() * (1.0 + 1e-12))
        }

        /// The plane of triangle `p`, its error-bound scalar, and its largest edge product
        /// `max_v |e₁(v)||e₂(v)|` in the plane's scale (`None` for an exactly degenerate face) (see the
        /// module docs).
        /// `inverse_reach` is `1/R` rounded up ([`inverse_rounded_up`]): a product where a quotient
        /// would stall every face on a division.
        pub fn plane_with_tolerance(face: &FaceGeometry, inverse_reach: f64) -> (FacePlane, f32, Option<f64>) {
            let p = face.corners;
            let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
            let normal = face.normal;
            let terms = DVec3::new(
                (e1.y * e2.z).abs() + (e1.z * e2.y).abs(),
                (e1.z * e2.x).abs() + (e1.x * e2.z).abs(),
                (e1.x * e2.y).abs() + (e1.y * e2.x).abs(),
            );
            let normal_error = 8.0 * U64 * terms;
            let magnitude = larger(largest(normal.abs()), largest(normal_error));
            if magnitude == 0.0 {
                // Exactly degenerate: the zero plane and bound make it in-plane for every light.
                return (FacePlane::default(), 0.0, None);
            }
            let scale = inverse_binade(magnitude);
            let product = scale * face.largest_edge_product;
            let (normal, normal_error) = (normal * scale, normal_error * scale);
            let offset = -normal.dot(p[0]);
            let offset_error = normal_error.dot(p[0].abs()) + 4.0 * U64 * (normal * p[0]).abs().element_sum();

            let plane = FacePlane { normal: normal.as_vec3().to_array(), offset: offset as f32 };
            if !plane.offset.is_finite() || !normal.as_vec3().is_finite() {
                return (plane, f32::INFINITY, None);
            }
            let normal_f = normal.as_vec3().as_dvec3();
            let normal_total = largest(normal_error + U32 * normal.abs()) + 5.0 * U32 * largest(normal_f.abs());
            // 2⁻¹⁵⁰: an offset rounded into the subnormal range errs absolutely, not relatively.
            let offset_total = offset_error
                + U32 * offset.abs()
                + 5.0 * U32 * (plane.offset as f64).abs()
                + f64::from(f32::from_bits(1)) / 2.0;
            (plane, round_up_f32(2.0 * normal_total.max(offset_total * inverse_reach)), Some(product))
        }
    }

    /// The block kernel's plane, bound and product for one triangle.
    fn lane_plane(p: [DVec3; 3], inverse_reach: f64) -> (FacePlane, f32, Option<f64>) {
        let mut block = PlaneBlock::new();
        block.fill(&FaceRun::of_corners(&[p]), 0, 1, inverse_reach);
        let [x, y, z, offset] = block.components.map(|c| c[0]);
        let product = block.products_min[0];
        (FacePlane { normal: [x, y, z], offset }, block.tolerances[0], product.is_finite().then_some(product))
    }

    #[test]
    fn the_binade_scale_brings_every_magnitude_into_one_two() {
        let below_two = 2.0 - f64::EPSILON; // log2 rounds this to exactly 1
        for x in [1.0, 1.5, below_two, 2.0, 3.0, 1e-90, 2f64.powi(-298), 2f64.powi(259), 7.5e77, 0.75] {
            for binade in [-200, -1, 0, 1, 200] {
                let x = x * 2f64.powi(binade);
                let scaled = x * inverse_binade(x);
                assert!((1.0..2.0).contains(&scaled), "{x:e} scaled to {scaled}");
                assert_eq!(scaled / inverse_binade(x), x, "a power of two: exact");
                assert_eq!(inverse_binade_bits(x), inverse_binade(x), "the lane kernel's copy");
            }
        }
    }

    /// Subnormal and huge f32 coordinates: the stored normal's largest component is in [1, 2).
    #[test]
    fn planes_of_subnormal_and_huge_triangles_are_scaled_exactly() {
        let tiny = f32::from_bits(1); // the smallest subnormal
        let huge = f32::MAX / 2.0;
        let near_two = 1.0 - f32::EPSILON / 2.0; // cross products just below a power of two
        for (a, b, c) in [
            (0.0, tiny, tiny),
            (0.0, 3.0 * tiny, 5.0 * tiny),
            (-huge, huge, huge),
            (0.0, 1.0, near_two),
            (0.0, f32::MIN_POSITIVE, 1e-20),
        ] {
            let p = [DVec3::new(a as f64, 0.0, 0.0), DVec3::new(b as f64, 0.0, 0.0), DVec3::new(0.0, c as f64, 0.0)];
            let reach = p.iter().map(|v| v.abs().element_sum()).fold(f32::MIN_POSITIVE as f64, f64::max);
            let (plane, tolerance, product) = lane_plane(p, inverse_rounded_up(reach));
            // The f64 normal is scaled into [1, 2); rounding to f32 may reach 2.
            let largest = plane.normal.map(f32::abs).into_iter().fold(0.0, f32::max);
            assert!((1.0..=2.0).contains(&largest), "{a:e} {b:e} {c:e}: {:?}", plane.normal);
            assert!(tolerance.is_finite() && product.is_some_and(f64::is_finite));
        }
    }

    /// Random f32 triangles at every scale, slivers, exactly degenerate faces, subnormal and
    /// huge coordinates, and planes that overflow f32: the lane kernel gives the per-face
    /// reference's plane, bound and product bit for bit, and its blocks the same band bounds.
    #[test]
    fn the_lane_planes_equal_the_scalar_reference_bit_for_bit() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut triangles = Vec::new();
        for _ in 0..2000 {
            let binade = (next() % 250) as i32 - 125;
            let mut coordinate = || ((next() >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 2f32.powi(binade);
            let [a, b, c] = std::array::from_fn(|_| glam::Vec3::new(coordinate(), coordinate(), coordinate()));
            triangles.push(match next() % 6 {
                0 => [a, b, a],                 // exactly degenerate
                1 => [a, b, a + (b - a) * 0.5], // collinear, up to rounding
                2 => [a, b, b + glam::Vec3::splat(f32::from_bits(1 + (next() % 5) as u32))],
                _ => [a, b, c],
            });
        }
        let (tiny, huge) = (f32::from_bits(1), f32::MAX / 2.0);
        for (a, b, c) in [(0.0, tiny, tiny), (-huge, huge, huge), (0.0, 1.0, 1.0 - f32::EPSILON / 2.0)] {
            triangles.push([glam::Vec3::new(a, 0.0, 0.0), glam::Vec3::new(b, 0.0, 0.0), glam::Vec3::new(0.0, c, 0.0)]);
        }
        // A plane that overflows f32: x + y + z = f32::MAX, its normal scaled to nearly 2.
        let far = f32::MAX;
        triangles.push([
            glam::Vec3::new(far, 0.0, 0.0),
            glam::Vec3::new(0.0, far, 0.0),
            glam::Vec3::new(0.0, 0.0, far),
        ]);
        let mut overflowing = 0;
        // One block for every run, as a build uses it: no lane may keep a previous fill's value.
        let mut block = PlaneBlock::new();
        for (i, faces) in triangles.chunks(RUN_FACES).enumerate() {
            let corners: Vec<[DVec3; 3]> = faces.iter().map(|t| t.map(glam::Vec3::as_dvec3)).collect();
            let reach =
                faces.iter().flatten().map(|v| v.abs().element_sum() as f64).fold(f32::MIN_POSITIVE as f64, f64::max);
            let inverse_reach = inverse_rounded_up(reach);
            let run = FaceRun::of_corners(&corners);
            for start in (0..faces.len()).step_by(64) {
                let count = (faces.len() - start).min(64);
                block.fill(&run, start, count, inverse_reach);
                let (mut k_min, mut k_max) = (f64::INFINITY, 0.0f64);
                for lane in 0..count {
                    let face = &corners[start + lane];
                    let (plane, tolerance, product) =
                        reference::plane_with_tolerance(&reference::FaceGeometry::new(*face), inverse_reach);
                    let ours = [0, 1, 2, 3].map(|k| block.components[k][lane].to_bits());
                    let theirs = [plane.normal[0], plane.normal[1], plane.normal[2], plane.offset].map(f32::to_bits);
                    assert_eq!(ours, theirs, "run {i} face {}: {face:?}", start + lane);
                    assert_eq!(block.tolerances[lane].to_bits(), tolerance.to_bits(), "run {i} face {}", start + lane);
                    overflowing += usize::from(tolerance == f32::INFINITY);
                    if let Some(k) = product {
                        assert_eq!(block.products_min[lane].to_bits(), k.to_bits());
                        (k_min, k_max) = (k_min.min(k), k_max.max(k));
                    }
                }
                let k_min = if k_min.is_finite() { k_min } else { 0.0 };
                assert_eq!(block.product_range(), (k_min, k_max), "run {i} block at {start}");
                let sphere = run.bounding_sphere(start..start + count);
                assert_eq!(sphere, reference::bounding_sphere(&corners[start..start + count]), "run {i}");
            }
            // The run's sphere (from its blocks' spheres) holds every corner.
            let mut builder = FacePlanesBuilder::reusing_with_reach(faces.len(), reach, FacePlanes::default());
            let (center, radius) = builder.push_run(&run);
            let (_, own) = reference::bounding_sphere(&corners);
            assert!(radius >= own && corners.iter().flatten().all(|q| (*q - center).length() <= radius), "run {i}");
        }
        assert!(overflowing >= 1, "the overflowing plane is covered");
    }
}

/// `|e₁(v)|·|e₂(v)|` at each corner `v` of triangle `p`: the lengths of the two edges there.
pub(crate) fn edge_products(p: [DVec3; 3]) -> [f64; 3] {
    let [a, b, c] = p;
    let (ab, ac, bc) = ((b - a).length(), (c - a).length(), (c - b).length());
    [ab * ac, ab * bc, ac * bc]
}

/// The smallest f32 not below `x` (for non-negative `x`), or infinity.
fn round_up_f32(x: f64) -> f32 {
    let y = x as f32;
    // Branchless: the comparison goes either way at random, face after face.
    f32::from_bits(y.to_bits() + u32::from((y as f64) < x))
}

/// The largest finite f32 not above `x` (for non-negative `x`).
fn round_down_f32(x: f64) -> f32 {
    let y = (x as f32).min(f32::MAX);
    if (y as f64) > x { f32::from_bits(y.to_bits() - 1) } else { y }
}

/// The rule of the module docs for triangle `p` and the homogeneous light `l`, in f64 (within
/// `2⁻⁴⁹·S` of exact, far inside the band).
pub(crate) fn precise_facing(p: [DVec3; 3], l: glam::DVec4) -> Facing {
    let [a, b, c] = p;
    let n = (b - a).cross(c - a);
    let products = edge_products(p);
    let (value, scale) = if l.w == 0.0 {
        let towards = l.truncate();
        (n.dot(towards), towards.length() * products.into_iter().fold(0.0, f64::max))
    } else {
        let q = l.truncate();
        let reach = [(q - a).length(), (q - b).length(), (q - c).length()];
        (n.dot(q - a), (0..3).map(|k| reach[k] * products[k]).fold(0.0, f64::max))
    };
    let band = IN_PLANE_BAND * scale;
    if value > band {
        Facing::Lit
    } else if value < -band {
        Facing::Back
    } else {
        Facing::InPlane
    }
}

/// The facing of every face for one light, reused across lights: the set of lit faces as a
/// bitset, plus a second bitset of in-plane faces (usually empty); a face in neither is back.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FaceSet {
    words: Vec<u64>,
    in_plane: Vec<u64>,
    /// `words | in_plane`, kept with them: the faces that back-face casting does not cast, one
    /// load per face for the edge scan.
    lit_or_in_plane: Vec<u64>,
    in_plane_count: usize,
    len: usize,
}

impl FaceSet {
    pub fn new() -> FaceSet {
        FaceSet::default()
    }

    /// Resizes to `len` faces; new faces are back faces.
    pub fn resize(&mut self, len: usize) {
        if len == self.len {
            return;
        }
        for bits in [&mut self.words, &mut self.in_plane, &mut self.lit_or_in_plane] {
            bits.resize(len.div_ceil(64), 0);
            if !len.is_multiple_of(64) {
                // Drop stale bits past the end, left by a longer set.
                bits[len / 64] &= (1u64 << (len % 64)) - 1;
            }
        }
        self.in_plane_count = self.in_plane.iter().map(|w| w.count_ones() as usize).sum();
        self.len = len;
    }

    /// Makes `face` lit (`true`) or back (`false`).
    #[inline]
    pub fn set(&mut self, face: usize, value: bool) {
        let bit = 1u64 << (face % 64);
        self.write_word(face / 64, bit, if value { bit } else { 0 }, 0);
    }

    /// Whether `face` is lit.
    #[inline]
    pub fn contains(&self, face: u32) -> bool {
        self.words[face as usize / 64] >> (face % 64) & 1 == 1
    }

    /// The facing of `face`.
    #[inline]
    pub fn facing(&self, face: u32) -> Facing {
        let (word, bit) = (face as usize / 64, face % 64);
        if self.words[word] >> bit & 1 == 1 {
            Facing::Lit
        } else if self.in_plane[word] >> bit & 1 == 1 {
            Facing::InPlane
        } else {
            Facing::Back
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Makes every face in `faces` lit (`true`) or back (`false`). Whole words are written
    /// directly, so a range aligned to 64 faces costs one store per word.
    pub fn fill_range(&mut self, faces: std::ops::Range<usize>, value: bool) {
        let mut face = faces.start;
        while face < faces.end {
            let word_end = ((face / 64 + 1) * 64).min(faces.end);
            let bits = if word_end - face == 64 { u64::MAX } else { ((1u64 << (word_end - face)) - 1) << (face % 64) };
            self.write_word(face / 64, bits, if value { bits } else { 0 }, 0);
            face = word_end;
        }
    }

    /// Sets the bits of word `w` under `mask` to `lit` and `in_plane` (disjoint).
    #[inline]
    fn write_word(&mut self, w: usize, mask: u64, lit: u64, in_plane: u64) {
        self.words[w] = (self.words[w] & !mask) | (lit & mask);
        let old = self.in_plane[w];
        if old & mask != 0 || in_plane != 0 {
            let new = (old & !mask) | (in_plane & mask);
            self.in_plane_count = self.in_plane_count + new.count_ones() as usize - old.count_ones() as usize;
            self.in_plane[w] = new;
        }
        self.lit_or_in_plane[w] = self.words[w] | self.in_plane[w];
    }

    /// Copies words `words` of every bitset from `other` (a set of the same length), for a set
    /// decided in blocks of whole words, each block into a set of its own.
    #[cfg(feature = "parallel")]
    pub(crate) fn copy_words_from(&mut self, other: &FaceSet, words: std::ops::Range<usize>) {
        let ones = |bits: &[u64]| bits.iter().map(|w| w.count_ones() as usize).sum::<usize>();
        let old = ones(&self.in_plane[words.clone()]);
        let new = ones(&other.in_plane[words.clone()]);
        self.words[words.clone()].copy_from_slice(&other.words[words.clone()]);
        self.in_plane[words.clone()].copy_from_slice(&other.in_plane[words.clone()]);
        self.lit_or_in_plane[words.clone()].copy_from_slice(&other.lit_or_in_plane[words]);
        self.in_plane_count = self.in_plane_count + new - old;
    }

    /// How many faces are lit.
    pub fn count(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// How many faces are in-plane.
    pub fn in_plane_count(&self) -> usize {
        self.in_plane_count
    }

    /// The lit bits, 64 faces per word.
    pub fn words(&self) -> &[u64] {
        &self.words
    }

    /// The in-plane bits, 64 faces per word.
    pub fn in_plane_words(&self) -> &[u64] {
        &self.in_plane
    }

    /// The lit or in-plane bits (faces that back-face casting does not cast), 64 per word.
    pub(crate) fn lit_or_in_plane_words(&self) -> &[u64] {
        &self.lit_or_in_plane
    }
}

/// Faces wholly outside a light's range sphere cast nothing: their prisms lie beyond the range,
/// where the light does not reach. Marking them non-casting (lit or back, never in-plane) lets the edge multiplicities turn
/// the cut into silhouette edges, as in Doom 3's offline path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct RangeCull {
    pub center: glam::Vec3,
    pub radius: f32,
    /// The value culled faces get in the [`FaceSet`] so that they do not cast: lit for
    /// back-face casting, back for lit-face casting.
    pub mark_as_lit: bool,
}

impl RangeCull {
    /// Whether triangle `p` lies wholly outside the sphere (decided in f64, with a margin that
    /// keeps any face touching the sphere).
    pub fn is_outside(&self, p: [glam::Vec3; 3]) -> bool {
        let distance = triangle_distance(p.map(|v| v.as_dvec3()), self.center.as_dvec3());
        distance > self.radius as f64 * (1.0 + 1e-6) + 1e-30
    }

    /// Whether a sphere of `radius` about `center` lies wholly outside (`Some(true)`), wholly
    /// inside (`Some(false)`), or straddles the range (`None`).
    pub fn sphere(&self, center: DVec3, radius: f64) -> Option<bool> {
        let d = (center - self.center.as_dvec3()).length();
        let r = self.radius as f64;
        if d - radius > r * (1.0 + 1e-6) + 1e-30 {
            Some(true)
        } else if d + radius < r * (1.0 - 1e-6) {
            Some(false)
        } else {
            None
        }
    }

    /// Applies the cull to faces `faces` of `mesh` in `lit`.
    pub fn apply(&self, mesh: &Mesh, faces: std::ops::Range<usize>, lit: &mut FaceSet) {
        let positions = mesh.positions();
        for f in faces {
            if self.is_outside(mesh.triangles()[f].map(|i| positions[i as usize])) {
                lit.set(f, self.mark_as_lit);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DVec4, Vec3};

    /// The triangle (0, 0, 0), (1, 0, 0), (0, 1, 0) scaled by `scale`, and its planes.
    fn triangle(scale: f32) -> (Mesh, FacePlanes) {
        let mesh = Mesh::new(vec![Vec3::ZERO, Vec3::X * scale, Vec3::Y * scale], vec![[0, 1, 2]]).unwrap();
        let planes = FacePlanes::new(&mesh);
        (mesh, planes)
    }

    fn classify_one(mesh: &Mesh, planes: &FacePlanes, light: &Light) -> (Facing, usize) {
        let mut set = FaceSet::new();
        let fallbacks = planes.classify(mesh, light, &mut set);
        (set.facing(0), fallbacks)
    }

    /// Lights at relative heights `t·β` over the triangle's plane (beside it, at (2, 3)), for
    /// scales from the subnormal range to near f32::MAX: in the band (`|t| < 1`) in-plane,
    /// outside it lit or back, exactly as the rule says and whichever path decides.
    #[test]
    fn lights_in_on_and_outside_the_band() {
        for k in [-120, -100, -60, -10, 0, 10, 60, 100, 120] {
            let scale = 2f32.powi(k);
            let (mesh, planes) = triangle(scale);
            // S / scale³ for the light at (2, 3, h): the corners see it from |L − v|, and the
            // edge products there are 1, √2 and √2.
            let reach = (Vec3::new(2.0, 3.0, 0.0).length() as f64)
                .max(Vec3::new(1.0, 3.0, 0.0).length() as f64 * 2f64.sqrt())
                .max(Vec3::new(2.0, 2.0, 0.0).length() as f64 * 2f64.sqrt());
            for t in [0.0, 0.25, -0.25, 0.5, -0.9, 1.1, -1.1, 2.0, -4.0, 64.0, -1e6] {
                let h = t * IN_PLANE_BAND * reach;
                let light = Light::point(Vec3::new(2.0 * scale, 3.0 * scale, (h * scale as f64) as f32)).unwrap();
                let expected = if t.abs() < 1.0 {
                    Facing::InPlane
                } else if t > 0.0 {
                    Facing::Lit
                } else {
                    Facing::Back
                };
                let corners = mesh.triangles()[0].map(|i| mesh.positions()[i as usize].as_dvec3());
                assert_eq!(precise_facing(corners, light.homogeneous().as_dvec4()), expected, "2^{k}, t = {t}");
                assert_eq!(classify_one(&mesh, &planes, &light).0, expected, "2^{k}, t = {t}");
            }
        }
    }

    /// The same for directional lights, with components down to subnormal: the direction
    /// `(2, 3, h)` makes the relative measure `h / (|l|·√2)`.
    #[test]
    fn directions_in_on_and_outside_the_band() {
        let (mesh, planes) = triangle(1.0);
        for k in [-140, -126, -60, 0, 60, 120] {
            for t in [0.0, 0.5, -0.5, 1.5, -1.5, 8.0, -300.0] {
                let h = t * IN_PLANE_BAND * 13f64.sqrt() * 2f64.sqrt();
                let towards = (glam::DVec3::new(2.0, 3.0, h) * 2f64.powi(k)).as_vec3();
                let light = Light::from_homogeneous(towards.extend(0.0)).unwrap();
                // Subnormal components round: judge by the direction as stored.
                let stored = towards.as_dvec3();
                let relative = stored.z / (stored.length() * 2f64.sqrt()) / IN_PLANE_BAND;
                let expected = if relative.abs() <= 1.0 {
                    Facing::InPlane
                } else if relative > 0.0 {
                    Facing::Lit
                } else {
                    Facing::Back
                };
                if k > -126 {
                    assert_eq!(relative.abs() < 1.0, t.abs() < 1.0, "2^{k}, t = {t}");
                }
                assert_eq!(classify_one(&mesh, &planes, &light).0, expected, "2^{k}, t = {t}, {relative}");
            }
        }
    }

    /// Exactly in the plane, and a zero-area face, at any scale: in-plane, and no per-face work
    /// for a light well away from the face.
    #[test]
    fn lights_exactly_in_the_plane_need_no_per_face_rule() {
        for k in [-100, 0, 100] {
            let scale = 2f32.powi(k);
            let (mesh, planes) = triangle(scale);
            let light = Light::point(Vec3::new(7.0, -5.0, 0.0) * scale).unwrap();
            assert_eq!(classify_one(&mesh, &planes, &light), (Facing::InPlane, 0), "2^{k}");
            let sun = Light::directional(Vec3::new(1.0, 2.0, 0.0)).unwrap();
            assert_eq!(classify_one(&mesh, &planes, &sun), (Facing::InPlane, 0), "2^{k}");
        }
        let flat = Mesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::X * 2.0], vec![[0, 1, 2]]).unwrap();
        let planes = FacePlanes::new(&flat);
        for light in [Light::point(Vec3::new(0.3, 5.0, 1.0)).unwrap(), Light::directional(Vec3::Y).unwrap()] {
            assert_eq!(classify_one(&flat, &planes, &light).0, Facing::InPlane);
        }
    }

    /// Issue 11: a vertical sun over a row of boxes (walls parallel to it, tops and bottoms
    /// facing it) is decided wholly in the fast path, as is a generic sun.
    #[test]
    fn an_axis_aligned_sun_over_boxes_needs_no_per_face_rule() {
        let (mut positions, mut triangles) = (Vec::new(), Vec::new());
        for i in 0..40 {
            let min = Vec3::new(i as f32 * 3.1, 0.0, (i % 7) as f32 * 1.3);
            let (p, t) = crate::mesh::shapes::cuboid(min, min + Vec3::new(2.3, 1.0 + i as f32 * 0.7, 1.7)).into_parts();
            let base = positions.len() as u32;
            positions.extend(p);
            triangles.extend(t.into_iter().map(|t| t.map(|k| k + base)));
        }
        let mesh = Mesh::new(positions, triangles).unwrap();
        let planes = FacePlanes::new(&mesh);
        let mut set = FaceSet::new();
        for sun in [Vec3::NEG_Y, Vec3::new(0.3, -1.0, 0.2), Vec3::NEG_X] {
            let fallbacks = planes.classify(&mesh, &Light::directional(sun).unwrap(), &mut set);
            assert_eq!(fallbacks, 0, "{sun}");
        }
        planes.classify(&mesh, &Light::directional(Vec3::NEG_Y).unwrap(), &mut set);
        assert_eq!((set.count(), set.in_plane_count()), (80, 320), "tops lit, walls in-plane");
    }

    /// The fast path's decisions against the per-face rule on every face of a sphere, for
    /// lights placed near face planes at many relative distances: they never differ.
    #[test]
    fn the_fast_path_agrees_with_the_per_face_rule() {
        let mesh = crate::mesh::shapes::icosphere(Vec3::new(3.0, -1.0, 2.0), 1.5, 3);
        let planes = FacePlanes::new(&mesh);
        let mut set = FaceSet::new();
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let positions = mesh.positions();
        let mut in_plane = 0;
        for _ in 0..300 {
            let f = (next() * mesh.triangles().len() as f64) as usize;
            let [a, b, c] = mesh.triangles()[f].map(|i| positions[i as usize].as_dvec3());
            let n = (b - a).cross(c - a).normalize();
            let along = a + (b - a) * (next() * 6.0 - 3.0) + (c - a) * (next() * 6.0 - 3.0);
            let height = (next() * 2.0 - 1.0) * IN_PLANE_BAND * 2f64.powf(next() * 8.0 - 4.0) * 4.0;
            let l = (along + n * height).as_vec3();
            let light = Light::point(l).unwrap();
            planes.classify(&mesh, &light, &mut set);
            for (g, t) in mesh.triangles().iter().enumerate() {
                let corners = t.map(|i| positions[i as usize].as_dvec3());
                let expected = precise_facing(corners, DVec4::from((l.as_dvec3(), 1.0)));
                assert_eq!(set.facing(g as u32), expected, "face {g}, light {l}");
            }
            in_plane += set.in_plane_count();
        }
        assert!(in_plane > 100, "the lights fall in the band of some faces: {in_plane}");
    }

    /// Issue 20: the SIMD kernel's bits against the scalar kernel's on random runs of every
    /// length, with plane values of mixed magnitudes and signs (so that the order of the sums
    /// matters to their rounding), zeros, and band edges set exactly at some faces' thresholds
    /// (`|s| = bound + outer`, `|s| = inner − bound`), where `>` and `≥` part.
    #[test]
    fn simd_and_scalar_runs_agree_at_the_thresholds() {
        let mut state = 0x853c_49e6_748f_ea9bu64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let value = |next: &mut dyn FnMut() -> u64| {
            let r = next();
            let magnitude = 2f32.powi((r % 40) as i32 - 20);
            let mantissa = (r >> 8) as u32 as f32 / u32::MAX as f32;
            if r >> 60 == 0 {
                0.0
            } else if r >> 63 == 1 {
                -magnitude * mantissa
            } else {
                magnitude * mantissa
            }
        };
        for round in 0..3000 {
            let len = 1 + round % 64;
            let columns: Vec<Vec<f32>> = (0..5).map(|_| (0..len).map(|_| value(&mut next)).collect()).collect();
            let tolerances: Vec<f32> = columns[4].iter().map(|t| t.abs() * 1e-3).collect();
            let run =
                PlaneRun { planes: [&columns[0], &columns[1], &columns[2], &columns[3]], tolerances: &tolerances };
            let light = Vec4::new(value(&mut next), value(&mut next), value(&mut next), value(&mut next));
            let scale = 1.0 + (next() % 8) as f32;
            let mut band = Band { light, scale, outer: value(&mut next).abs(), inner: value(&mut next).abs() };
            // Band edges through some face's own value, exactly.
            let face = next() as usize % len;
            let l = light;
            let s = columns[0][face] * l.x + columns[1][face] * l.y + columns[2][face] * l.z + columns[3][face] * l.w;
            let bound = tolerances[face] * scale + UNDERFLOW_SLACK;
            match round % 3 {
                0 => band.outer = s.abs() - bound,
                1 => band.inner = s.abs() + bound,
                _ => {}
            }
            assert_eq!(run.bits_simd(&band), run.bits_scalar(&band), "round {round}, {len} faces");
        }
    }
}
