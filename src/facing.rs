//! Stage 3, facing: how each face is turned to a light, decided once per face per light.
//!
//! Facing is three-valued ([`Facing`]): a face is *lit* when the light is strictly on its front
//! side, *back* when strictly behind, and *in-plane* when its plane holds the light exactly
//! (a zero-area face holds every light). Every later stage reads these values, so every edge
//! sees the same decision and the volume stays closed whatever the numerics.
//!
//! # In-plane faces cast nothing
//!
//! A face casts by sweeping a prism away from the light: the points `v + t(v − L)`, `t ≥ 0`, for
//! `v` in the face (for a directional light, `v + t·d`). When the face's plane `P` holds `L`
//! (or is parallel to `d`), `v` and `L` are in `P`, so every swept point is in `P`: the prism is
//! flat, of zero volume, and adds nothing to the winding of any point off `P`. So an in-plane
//! face casts under *no* casting rule (back faces, lit faces or two-sided), and leaving it out
//! changes the volume nowhere but on a null set. That choice is what keeps the volume
//! non-degenerate:
//! - A silhouette edge has non-zero multiplicity, so some face on it casts, and that face's
//!   plane misses the light. A light on the edge's line, or at one of its vertices, would lie in
//!   the plane of every face on the edge: so it is on neither, the side quad `(a, b, b', a')`
//!   spans a true plane (positive area), and no vertex at the light is ever extruded (no
//!   `(0, 0, 0, 0)` far vertex).
//! - Caps are casting faces, so the light is never a vertex of one, and a far cap triangle
//!   `(a − L, b − L, c − L)` at infinity is non-degenerate, since those directions are
//!   independent exactly when `L` is off the face's plane.
//!
//! The winding stays right. For a point `p` off every in-plane face's plane, `p` is in the prism
//! of face `f` (with `L` off its plane) exactly when the segment `L → p` crosses `f`, so the
//! volume's winding at `p` is the signed number of casting faces that segment crosses. With
//! back-face casting on a closed mesh, that is the number of strictly-back faces crossed: each
//! exit from the solid along the segment crosses one, whether `L` is outside, inside or on the
//! surface, so `p` is shadowed exactly when the segment leaves the solid, that is, when it
//! crosses the surface after `L`. Two-sided casting counts every crossed face that casts, which
//! again misses only the null set of segments that lie in an in-plane face's plane. Lit-face
//! casting already cast only strictly lit faces.
//!
//! In-plane comes only from the exact path: the fast path decides a face only when its value is
//! provably non-zero.
//!
//! # The fast path and its error bound
//!
//! The fast path evaluates a precomputed f32 plane, `s = n·L.xyz + d·L.w`, and trusts its sign
//! only when `|s|` exceeds a per-face error bound. Otherwise the exact path decides: Shewchuk's
//! `orient3d` (the `robust` crate) for point lights, and an exact expansion sum of the triple
//! product for directional lights. Both are exact for the f32 input, so the decision is the
//! exact one for every face.
//!
//! The bound: planes are built in f64 from the f32 vertices and scaled by a power of two (an
//! exact step) so that the largest normal component lies in [1, 2). With `u = 2⁻⁵³`, each
//! f64 normal component is within `8u(|p|+|q|)` of the exact cross product (two rounded
//! differences, two products and a subtraction, for the component `p − q`), and `d = −n·a`
//! carries that error times `|a|` plus `4u Σ|nᵢaᵢ|`. Rounding to f32 adds `2⁻²⁴` relative per
//! value (plus `2⁻¹⁵⁰` absolute for an offset that lands in the subnormal range), and the f32
//! dot product of four terms adds at most `γ₄ Σ|terms|` (`γ₄ < 5·2⁻²⁴`). Folding the normal and
//! offset terms into one per-face scalar `t` with the mesh's reach `R = max |v|₁` gives
//! `|s − s_exact| ≤ t·S` with `S = |L.xyz|₁ + R·|L.w|`, and `t` is stored doubled to cover the
//! rounding of that product itself.
//!
//! That relative bound holds only without underflow and overflow. So the light is first scaled
//! by a power of two `2ᵏ` (computed in f64, exact, and `s` is linear in `L`, so its sign is
//! kept) that brings `S` into [1, 2). Then no product overflows (`|s| < 4`), the bound `t·S ≥
//! 2⁻²³` is a normal number, and what underflow remains is absolute: each of the four products
//! errs by at most `2⁻¹⁵⁰` when it lands below the normal range, and each scaled light
//! component by at most `2⁻¹⁵⁰` when scaling down makes it subnormal (times `|nᵢ| ≤ 2`; `w` is a
//! power of two no smaller than `2⁻¹³⁰` and stays exact). Sums of subnormals are exact. So
//! `|s − s_exact| ≤ t·S + 10·2⁻¹⁵⁰`, and the fast path uses `t·S + 2⁻¹⁴⁶`. The exact path always
//! sees the light as given.

use glam::{DVec3, Vec4};

/// How a face is turned to a light (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Facing {
    /// The light is strictly on the face's front side.
    Lit,
    /// The light is strictly behind the face.
    Back,
    /// The face's plane holds the light (always so for a zero-area face): its prism is flat and
    /// it casts under no rule.
    InPlane,
}

pub use crate::geometry::directional_facing_sign;
use crate::geometry::triangle_distance;
use crate::light::Light;
use crate::mesh::Mesh;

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
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct FacePlanes {
    /// Normal x, y, z and offset of every face.
    components: [Vec<f32>; 4],
    tolerances: Vec<f32>,
    /// `R = max |v|₁` over the vertices (at least the smallest normal f32), rounded up.
    reach: f64,
}

const U64: f64 = f64::EPSILON / 2.0;
const U32: f64 = f32::EPSILON as f64 / 2.0;

impl FacePlanes {
    /// Planes of every face of `mesh`.
    pub fn new(mesh: &Mesh) -> FacePlanes {
        let positions = mesh.positions();
        let reach64 =
            positions.iter().map(|p| p.abs().element_sum() as f64).fold(0.0, f64::max).max(f32::MIN_POSITIVE as f64);
        let (planes, tolerances): (Vec<FacePlane>, Vec<f32>) = mesh
            .triangles()
            .iter()
            .map(|t| plane_with_tolerance(t.map(|i| positions[i as usize].as_dvec3()), reach64))
            .unzip();
        let component = |k: usize| planes.iter().map(|p| if k < 3 { p.normal[k] } else { p.offset }).collect();
        FacePlanes {
            components: [component(0), component(1), component(2), component(3)],
            tolerances,
            reach: reach64 * (1.0 + 4.0 * U64),
        }
    }

    /// Normal x, y, z and offset arrays, one entry per face.
    pub fn components(&self) -> [&[f32]; 4] {
        let [x, y, z, d] = &self.components;
        [x, y, z, d]
    }

    pub fn len(&self) -> usize {
        self.tolerances.len()
    }

    /// Decides every face for `light` into `lit` (resized as needed, its storage reused) and
    /// returns how many faces needed the exact path. `mesh` must be the mesh the planes came from.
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
        lit.resize(self.len());
        let exact_light = light.homogeneous();
        let (l, scale) = self.scaled_light(exact_light);
        let mut fallbacks = 0;
        // Whole 64-face words at a time: each face sets its lit bit and, when the bound cannot
        // decide, its bit in an undecided mask, without branches; the rare undecided faces then
        // go to the exact path.
        let mut face = faces.start;
        while face < faces.end {
            let word_end = ((face / 64 + 1) * 64).min(faces.end);
            let (mut lit_bits, mut in_plane_bits, mut undecided) = (0u64, 0u64, 0u64);
            let [x, y, z, d] = self.components();
            let (x, y, z, d) = (&x[face..word_end], &y[face..word_end], &z[face..word_end], &d[face..word_end]);
            let tolerances = &self.tolerances[face..word_end];
            // Values first (vectorizes over faces), then bits.
            let (mut values, mut bounds) = ([0f32; 64], [0f32; 64]);
            for k in 0..x.len() {
                values[k] = x[k] * l.x + y[k] * l.y + z[k] * l.z + d[k] * l.w;
                bounds[k] = tolerances[k] * scale + UNDERFLOW_SLACK;
            }
            let shift = face % 64;
            for k in 0..x.len() {
                lit_bits |= u64::from(values[k] > bounds[k]) << (shift + k);
                // NaN (impossible for finite input) would be undecided too, so exact decides.
                undecided |= u64::from(values[k].abs() <= bounds[k] || values[k].is_nan()) << (shift + k);
            }
            let mut pending = undecided;
            while pending != 0 {
                let bit = pending.trailing_zeros() as usize;
                pending &= pending - 1;
                fallbacks += 1;
                match exact_facing(mesh, face / 64 * 64 + bit, exact_light) {
                    Facing::Lit => lit_bits |= 1 << bit,
                    Facing::InPlane => in_plane_bits |= 1 << bit,
                    Facing::Back => {}
                }
            }
            let range_bits =
                if word_end - face == 64 { u64::MAX } else { ((1u64 << (word_end - face)) - 1) << (face % 64) };
            lit.write_word(face / 64, range_bits, lit_bits, in_plane_bits);
            face = word_end;
        }
        fallbacks
    }

    /// The light scaled by a power of two so that the bound's scale `|L.xyz|₁ + R·|L.w|` lies
    /// in [1, 2), and that scale rounded up (see the module docs).
    fn scaled_light(&self, l: Vec4) -> (Vec4, f32) {
        let l64 = l.as_dvec4();
        let scale = (l64.truncate().abs().element_sum() + self.reach * l64.w.abs()) * (1.0 + 4.0 * U64);
        // A valid light is finite and non-zero, and R < 2¹³⁰, so the scale is a normal f64.
        let exponent = scale.log2().floor() as i32;
        let factor = 2f64.powi(-exponent);
        let scaled = (l64 * factor).as_vec4();
        (scaled, (round_up_f32(scale * factor) * (1.0 + 4.0 * f32::EPSILON)).max(1.0))
    }
}

/// The absolute part of the fast path's bound, `2⁻¹⁴⁶ ≥ 10·2⁻¹⁵⁰` (see the module docs).
const UNDERFLOW_SLACK: f32 = f32::from_bits(8);

/// The plane of triangle `p` and its error-bound scalar (see the module docs).
fn plane_with_tolerance(p: [DVec3; 3], reach: f64) -> (FacePlane, f32) {
    let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
    let normal = e1.cross(e2);
    let terms = DVec3::new(
        (e1.y * e2.z).abs() + (e1.z * e2.y).abs(),
        (e1.z * e2.x).abs() + (e1.x * e2.z).abs(),
        (e1.x * e2.y).abs() + (e1.y * e2.x).abs(),
    );
    let normal_error = 8.0 * U64 * terms;
    let magnitude = normal.abs().max_element().max(normal_error.max_element());
    if magnitude == 0.0 {
        // Exactly degenerate: the exact path will find the light in the plane.
        return (FacePlane::default(), 0.0);
    }
    let scale = 2f64.powi(-magnitude.log2().floor() as i32);
    let (normal, normal_error) = (normal * scale, normal_error * scale);
    let offset = -normal.dot(p[0]);
    let offset_error = normal_error.dot(p[0].abs()) + 4.0 * U64 * (normal * p[0]).abs().element_sum();

    let plane = FacePlane { normal: normal.as_vec3().to_array(), offset: offset as f32 };
    if !plane.offset.is_finite() || !normal.as_vec3().is_finite() {
        return (plane, f32::INFINITY);
    }
    let normal_f = normal.as_vec3().as_dvec3();
    let normal_total = (normal_error + U32 * normal.abs()).max_element() + 5.0 * U32 * normal_f.abs().max_element();
    // 2⁻¹⁵⁰: an offset rounded into the subnormal range errs absolutely, not relatively.
    let offset_total = offset_error
        + U32 * offset.abs()
        + 5.0 * U32 * (plane.offset as f64).abs()
        + f64::from(f32::from_bits(1)) / 2.0;
    (plane, round_up_f32(2.0 * normal_total.max(offset_total / reach)))
}

/// The smallest f32 not below `x` (for non-negative `x`), or infinity.
fn round_up_f32(x: f64) -> f32 {
    let y = x as f32;
    if (y as f64) < x { f32::from_bits(y.to_bits() + 1) } else { y }
}

/// The exact facing of face `f` for light `l`.
fn exact_facing(mesh: &Mesh, f: usize, l: Vec4) -> Facing {
    let [a, b, c] = mesh.triangles()[f].map(|i| mesh.positions()[i as usize]);
    let sign = if l.w != 0.0 {
        let coord = |v: glam::Vec3| robust::Coord3D { x: v.x, y: v.y, z: v.z };
        // robust: positive when the fourth point is below, i.e. behind a counter-clockwise face.
        -robust::orient3d(coord(a), coord(b), coord(c), robust::Coord3D { x: l.x, y: l.y, z: l.z })
    } else {
        directional_facing_sign(a.to_array(), b.to_array(), c.to_array(), l.truncate().to_array()) as f64
    };
    if sign > 0.0 {
        Facing::Lit
    } else if sign < 0.0 {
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
        for bits in [&mut self.words, &mut self.in_plane] {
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
