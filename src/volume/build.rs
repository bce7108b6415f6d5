//! Extrusion and caps: silhouette edges and casting faces into volume triangles.

use glam::{DVec3, Vec3};

use super::{HVertex, IndexSink, VolumeRanges};
use crate::facing::FaceSet;
use crate::light::Light;
use crate::mesh::Mesh;
use crate::silhouette::{CastingRule, SilhouetteEdge};

/// How far the volume reaches.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Extrusion {
    /// To homogeneous infinity (w = 0): needs an infinite far plane or depth clamp for z-fail.
    #[default]
    Infinite,
    /// Finite (w = 1), just past the light's range sphere: the lecture's far-plane remedy for
    /// attenuated lights. Every far vertex goes to one distance `D` from the light, chosen per
    /// light from the casting faces so that each far cap triangle (and so each side's far
    /// edge) lies wholly outside the range sphere: see [`finite_reach`]. CPU layout only: the
    /// GPU layout's light-independent far vertices can only go to infinity.
    ToRange,
}

/// The far distance for finite extrusion: the least `D` such that, for every casting face,
/// the flat triangle through its vertices pushed to distance `D` from the light lies outside
/// the sphere of `range`, and `D` is beyond every vertex, even once the far vertices are rounded
/// to f32. With `g` the distance from the light to the triangle through the face's unit
/// directions, that is about `D = range / min g`. `None` when some face's directions surround the
/// light (`g = 0`: the light touches the face), where no finite volume exists, or when `D` is
/// beyond f32.
pub fn finite_reach(light: Vec3, range: f32, faces: impl Iterator<Item = [Vec3; 3]>) -> Option<f32> {
    let reach = finite_reach_f64(light, range, faces)?;
    // Rounded up, so that the margins below survive the conversion.
    let rounded = reach as f32;
    let rounded = if (rounded as f64) < reach { rounded.next_up() } else { rounded };
    rounded.is_finite().then_some(rounded)
}

/// [`finite_reach`] in f64, unrounded and unbounded: `None` only when the light touches a face.
pub(crate) fn finite_reach_f64(light: Vec3, range: f32, faces: impl Iterator<Item = [Vec3; 3]>) -> Option<f64> {
    let light = light.as_dvec3();
    let mut least = 1.0f64;
    let mut farthest = 0.0f64;
    for face in faces {
        // In f64: the f32 difference overflows for coordinates past about 1.7e38.
        let offsets = face.map(|v| v.as_dvec3() - light);
        let lengths = offsets.map(|o| o.length());
        if lengths.contains(&0.0) {
            return None;
        }
        farthest = lengths.iter().fold(farthest, |m, &l| m.max(l));
        let directions = [0, 1, 2].map(|k| offsets[k] / lengths[k]);
        least = least.min(crate::geometry::triangle_distance(directions, glam::DVec3::ZERO));
    }
    if least < 1e-6 {
        return None;
    }
    // A far vertex L + u D (|u| = 1) is computed in f64 and rounded to f32, which moves each
    // coordinate by at most 2^-24 (|L_k| + |u_k| D), so the vertex, and any point of a far cap
    // triangle, by at most δ = c (|L| + D), c = 2^-24. Ask the clearances of the exact far cap
    // (slack 1e-4 of the range) and of the far vertices beyond their near copies (slack 1/1024)
    // after that move:
    //   D g - δ ≥ range (1 + 1e-4)       ⇔  D ≥ (range (1 + 1e-4) + c |L|) / (g - c),
    //   D - δ ≥ farthest (1 + 1/1024)    ⇔  D ≥ (farthest (1 + 1/1024) + c |L|) / (1 - c),
    // where g ≥ 1e-6 > c.
    let c = f32::EPSILON as f64 / 2.0;
    let drift = c * light.length();
    let clear_of_range = (range as f64 * (1.0 + 1e-4) + drift) / (least - c);
    let beyond_vertices = (farthest * (1.0 + 1.0 / 1024.0) + drift) / (1.0 - c);
    Some(clear_of_range.max(beyond_vertices))
}

/// Which parts a volume has.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Caps {
    /// Sides only, for z-pass (camera outside every volume).
    ZPass,
    /// Sides, far cap and near cap, for z-fail (Carmack's reverse): right wherever the camera is.
    #[default]
    ZFail,
}

/// The far copy of `p` under finite extrusion to distance `reach` from a point light at `light`,
/// computed in f64. A coordinate beyond f32 comes out infinite.
#[inline]
pub fn finite_far_vertex(p: Vec3, light: Vec3, reach: f32) -> HVertex {
    far_vertex_f64(p, light, reach as f64)
}

#[inline]
fn far_vertex_f64(p: Vec3, light: Vec3, reach: f64) -> HVertex {
    let light = light.as_dvec3();
    let offset = p.as_dvec3() - light;
    let length = offset.length();
    if length == 0.0 {
        return p.extend(1.0).to_array();
    }
    (light + offset * (reach / length)).as_vec3().extend(1.0).to_array()
}

/// Numbers the near and far copies of mesh vertices in an output layout.
pub(crate) trait VertexNumbering {
    fn near(&mut self, vertex: u32) -> u32;
    fn far(&mut self, vertex: u32) -> u32;
    /// Both copies at once (one lookup where the layout allows).
    #[inline]
    fn pair(&mut self, vertex: u32) -> (u32, u32) {
        (self.near(vertex), self.far(vertex))
    }
    /// The near copy of the vertex whose far copy is `far`; only called where every far copy
    /// has a near one (no directional apex).
    fn near_of_far(&self, far: u32) -> u32;
    /// Loads what numbering `vertex` will read, a few vertices ahead of its use: see
    /// [`LOOKAHEAD`].
    #[inline]
    fn warm(&self, _vertex: u32) {}
}

/// How many silhouette edges (or faces) ahead the vertex data is loaded. Scans number their
/// vertices in scan order, so each new vertex misses the cache twice (its map entry and its
/// position), and the branch on "seen before?" mispredicts on the missing load, which kept
/// the misses one at a time: extrusion took about 80 ns per side triangle. Loads issued
/// ahead overlap (safe code has no prefetch instruction; a plain load does the same).
const LOOKAHEAD: usize = 8;

/// Emits sides, then (for z-fail) the far cap, then the near cap, into `indices`. The far cap is
/// `compact_far_cap` (mesh-vertex triples sent to their far copies) when given and smaller than
/// the full cap (one far triangle per casting face); the flag says whether it was used.
#[allow(clippy::too_many_arguments)]
pub(crate) fn emit<N: VertexNumbering>(
    mesh: &Mesh,
    silhouette: &[SilhouetteEdge],
    lit: &FaceSet,
    casting: CastingRule,
    caps: Caps,
    directional: bool,
    compact_far_cap: Option<&[[u32; 3]]>,
    numbering: &mut N,
    indices: &mut impl IndexSink,
) -> Result<(VolumeRanges, bool), usize> {
    let positions = mesh.positions();
    let start = indices.len();
    // The whole volume is sized first, so a fixed sink either takes all of it or nothing.
    let per_edge = if directional { 3 } else { 6 };
    let sides: usize = silhouette.iter().map(|e| per_edge * e.multiplicity.unsigned_abs() as usize).sum();
    let triangles = mesh.triangles();
    let casting_mask = |w: usize, word: u64| casting_mask(lit, casting, triangles.len(), w, word);
    let count: usize = if caps == Caps::ZFail {
        lit.words().iter().enumerate().map(|(w, &word)| casting_mask(w, word).count_ones() as usize).sum()
    } else {
        0
    };
    let (compact_far_cap, far_len) = far_cap_len(compact_far_cap, count, caps, directional);
    let total = sides + far_len + 3 * count;
    if !indices.reserve(total) {
        return Err(total);
    }
    let mut staged = Staged::new(indices);
    for (k, edge) in silhouette.iter().enumerate() {
        if let Some(ahead) = silhouette.get(k + LOOKAHEAD) {
            numbering.warm(ahead.v[0]);
            numbering.warm(ahead.v[1]);
        }
        let [a, b] = oriented(edge);
        let ((na, fa), (nb, fb)) = (numbering.pair(a), numbering.pair(b));
        for _ in 0..edge.multiplicity.unsigned_abs() {
            if directional {
                staged.push(&[na, nb, fa]);
            } else {
                let less = canonical_less(positions[a as usize], positions[b as usize]);
                staged.push(&side_quad(less, (na, fa), (nb, fb)));
            }
        }
    }
    staged.flush();
    let side_indices = staged.sink.len() - start;
    let mut far_cap_indices = 0;
    let mut near_cap_indices = 0;
    let mut compact_used = false;
    if caps == Caps::ZFail {
        // Straight from the facing bitset, by whole words: back faces are the clear bits, lit
        // faces the set bits, two-sided casting takes every face with its own sign; in-plane
        // faces never cast. Each index is written once (no zero-filled region): the far cap
        // first, then the near cap, which for the full far cap is the far cap read back (the
        // same faces, the near copies, the other way round).
        compact_used = compact_far_cap.is_some() && !directional;
        let full_far_cap = !directional && compact_far_cap.is_none();
        if let (Some(cap), false) = (compact_far_cap, directional) {
            for triangle in cap {
                staged.push(&triangle.map(|v| numbering.far(v)));
            }
        }
        if full_far_cap {
            for_each_casting_face(lit, casting, triangles, 0..lit.words().len(), |[a, b, c], back| {
                // Both copies of each corner, in corner order, as the CPU layout numbers them on
                // first use; the near copies come back from the far ones below.
                let ((_, fa), (_, fb), (_, fc)) = (numbering.pair(a), numbering.pair(b), numbering.pair(c));
                staged.push(&cap_triangle(!back, [fa, fb, fc]));
            });
            staged.flush();
            let far_start = start + side_indices;
            let mut k = far_start;
            while k < far_start + far_len {
                let end = (k + STAGED / 3 * 3).min(far_start + far_len);
                staged.push_near_of_far(k..end, numbering);
                k = end;
            }
        } else {
            for_each_casting_face(lit, casting, triangles, 0..lit.words().len(), |[a, b, c], back| {
                let (na, nb, nc) = (numbering.near(a), numbering.near(b), numbering.near(c));
                staged.push(&cap_triangle(back, [na, nb, nc]));
            });
        }
        staged.flush();
        far_cap_indices = far_len;
        near_cap_indices = 3 * count;
    }
    let ranges = VolumeRanges {
        side_indices: side_indices as u32,
        far_cap_indices: far_cap_indices as u32,
        near_cap_indices: near_cap_indices as u32,
    };
    debug_assert_eq!(indices.len() - start, total);
    Ok((ranges, compact_used))
}

/// The compact far cap if it is smaller than the full one (one far triangle per each of the
/// `casting` faces), and the far cap's index count.
pub(super) fn far_cap_len(
    compact: Option<&[[u32; 3]]>,
    casting: usize,
    caps: Caps,
    directional: bool,
) -> (Option<&[[u32; 3]]>, usize) {
    let compact = compact.filter(|cap| cap.len() < casting.max(1));
    let far_len = match compact {
        _ if directional || caps != Caps::ZFail => 0,
        Some(cap) => 3 * cap.len(),
        None => 3 * casting,
    };
    (compact, far_len)
}

/// The faces of word `w` of `lit` that cast caps: real faces (the last word is partial), not
/// in-plane, of the casting sign.
#[inline]
pub(super) fn casting_mask(lit: &FaceSet, casting: CastingRule, faces: usize, w: usize, lit_word: u64) -> u64 {
    let valid = if (w + 1) * 64 <= faces { u64::MAX } else { (1u64 << (faces % 64)) - 1 };
    valid
        & !lit.in_plane_words()[w]
        & match casting {
            CastingRule::LitFaces => lit_word,
            CastingRule::TwoSided => u64::MAX,
            _ => !lit_word,
        }
}

/// A silhouette edge's endpoints in the order its side quad winds.
#[inline(always)]
pub(super) fn oriented(edge: &SilhouetteEdge) -> [u32; 2] {
    // Selects, not branches: the sign goes either way at random.
    let forward = edge.multiplicity > 0;
    [select(forward, edge.v[0], edge.v[1]), select(forward, edge.v[1], edge.v[0])]
}

/// The two side triangles of an edge's quad. The diagonal joins the canonically smaller
/// endpoint's near copy to the other's far copy, so coincident edges of different meshes split
/// the same way: (na, nb, fb, na, fb, fa) when a is smaller, else (na, nb, fa, nb, fb, fa).
#[inline(always)]
pub(super) fn side_quad(a_is_less: bool, (na, fa): (u32, u32), (nb, fb): (u32, u32)) -> [u32; 6] {
    [na, nb, select(a_is_less, fb, fa), select(a_is_less, na, nb), fb, fa]
}

/// A cap triangle over corners `t`, reversed when `reverse`.
#[inline(always)]
pub(super) fn cap_triangle(reverse: bool, [a, b, c]: [u32; 3]) -> [u32; 3] {
    [a, select(reverse, c, b), select(reverse, b, c)]
}

/// `if choose { a } else { b }`, as a select: the choice is data that goes either way at random.
#[inline(always)]
fn select(choose: bool, a: u32, b: u32) -> u32 {
    let mask = 0u32.wrapping_sub(u32::from(choose));
    (a & mask) | (b & !mask)
}

/// Indices gathered in a small buffer and handed to the sink in runs, so that each index is
/// written to the sink once, with one room check per run rather than per triangle.
const STAGED: usize = 768;

struct Staged<'a, S: IndexSink> {
    sink: &'a mut S,
    buffer: [u32; STAGED],
    len: usize,
}

impl<'a, S: IndexSink> Staged<'a, S> {
    fn new(sink: &'a mut S) -> Self {
        Staged { sink, buffer: [0; STAGED], len: 0 }
    }

    /// Appends up to six indices.
    #[inline(always)]
    fn push(&mut self, indices: &[u32]) {
        if self.len + 6 > STAGED {
            self.flush();
        }
        self.buffer[self.len..self.len + indices.len()].copy_from_slice(indices);
        self.len += indices.len();
    }

    fn flush(&mut self) {
        self.sink.extend_from_slice(&self.buffer[..self.len]);
        self.len = 0;
    }

    /// The near cap triangles of the far cap triangles at `range` of what the sink holds (at
    /// most a buffer's worth, flushed): the near copies, the other way round.
    fn push_near_of_far<N: VertexNumbering>(&mut self, range: std::ops::Range<usize>, numbering: &N) {
        self.flush();
        let far = &self.sink.written()[range];
        for (slot, t) in self.buffer.chunks_exact_mut(3).zip(far.chunks_exact(3)) {
            slot.copy_from_slice(&[
                numbering.near_of_far(t[0]),
                numbering.near_of_far(t[2]),
                numbering.near_of_far(t[1]),
            ]);
        }
        self.len = far.len();
        self.flush();
    }
}

/// Calls `visit` with each casting face of the 64-face words `words` of `lit` (its triangle, and
/// whether it casts as a back face), in face order: the cap loops of both layouts, one thread or
/// blocks.
#[inline]
pub(super) fn for_each_casting_face(
    lit: &FaceSet,
    casting: CastingRule,
    triangles: &[[u32; 3]],
    words: std::ops::Range<usize>,
    mut visit: impl FnMut([u32; 3], bool),
) {
    let lit_words = lit.words();
    for w in words {
        let mut mask = casting_mask(lit, casting, triangles.len(), w, lit_words[w]);
        let back = back_bits(casting, lit_words[w]);
        let faces = &triangles[w * 64..(w * 64 + 64).min(triangles.len())];
        while mask != 0 {
            let bit = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            visit(faces[bit], back >> bit & 1 == 1);
        }
    }
}

/// The faces of a word of 64 that are swept as back faces (near cap as is, far cap reversed),
/// whichever of them cast: the clear bits for two-sided casting, all or none for one-sided.
#[inline]
pub(super) fn back_bits(casting: CastingRule, lit_word: u64) -> u64 {
    match casting {
        CastingRule::BackFaces => u64::MAX,
        CastingRule::LitFaces => 0,
        CastingRule::TwoSided => !lit_word,
    }
}

/// A total order on positions with −0.0 equal to 0.0, for canonical quad diagonals: `f32`'s
/// total order, coordinate by coordinate, computed without branches (the order of two random
/// vertices goes either way).
#[inline]
pub(super) fn canonical_less(p: Vec3, q: Vec3) -> bool {
    // The total order's key: the sign bit flipped for positive values, every bit for negative.
    let key = |x: f32| {
        let bits = (x + 0.0).to_bits();
        bits ^ ((((bits as i32) >> 31) as u32) | 0x8000_0000)
    };
    let wide = |v: Vec3| (key(v.x) as u128) << 64 | (key(v.y) as u128) << 32 | key(v.z) as u128;
    wide(p) < wide(q)
}

/// CPU layout: output vertices made on first use, near and far copies side by side. A
/// generation stamp per mesh vertex avoids clearing the map between lights.
#[derive(Clone, Debug, Default)]
pub(crate) struct VertexMap {
    /// Per mesh vertex: (generation stamp, output slot), side by side so a lookup touches one
    /// cache line.
    entries: Vec<[u32; 2]>,
    generation: u32,
    /// The bisector vertex of each split far edge (see [`split_long_far_edges`]).
    bisectors: std::collections::HashMap<[u32; 2], u32>,
    /// The index buffer rebuilt with split far edges, copied back (storage reused).
    rebuilt: Vec<u32>,
}

impl VertexMap {
    /// The index list of the last [`split_wide_far_edges`] that split something.
    pub(crate) fn rebuilt(&self) -> &[u32] {
        &self.rebuilt
    }

    /// How many edges the last [`split_wide_far_edges`] that split something split.
    pub(crate) fn splits(&self) -> usize {
        self.bisectors.len()
    }

    pub(crate) fn begin(&mut self, vertex_count: usize) {
        if self.entries.len() != vertex_count || self.generation == u32::MAX {
            self.entries.clear();
            self.entries.resize(vertex_count, [0, 0]);
            self.generation = 0;
        }
        self.generation += 1;
    }
}

pub(crate) struct CpuNumbering<'a> {
    pub map: &'a mut VertexMap,
    pub vertices: &'a mut Vec<HVertex>,
    pub positions: &'a [Vec3],
    pub light: &'a Light,
    /// `Some(reach)` for finite extrusion (see [`finite_reach`]).
    pub finite_reach: Option<f64>,
    /// Index of the shared apex of a directional light.
    pub apex: Option<u32>,
    /// The first mesh vertex whose finite far copy is beyond f32: the volume is then unusable.
    pub overflow: Option<u32>,
}

impl CpuNumbering<'_> {
    /// The vertex's output slot; most lookups hit, so only the hit is inlined.
    #[inline(always)]
    fn slot(&mut self, vertex: u32) -> u32 {
        let entry = self.map.entries[vertex as usize];
        if entry[0] == self.map.generation { entry[1] } else { self.first_use(vertex) }
    }

    /// Makes the near (and far) copies of a vertex seen for the first time.
    #[inline(never)]
    fn first_use(&mut self, vertex: u32) -> u32 {
        let v = vertex as usize;
        let slot = self.vertices.len() as u32;
        self.map.entries[v] = [self.map.generation, slot];
        let p = self.positions[v];
        let near = p.extend(1.0).to_array();
        if self.apex.is_some() {
            self.vertices.push(near);
        } else {
            let far = match self.finite_reach {
                Some(reach) => {
                    let far = far_vertex_f64(p, self.light.homogeneous().truncate(), reach);
                    if !far.iter().all(|c| c.is_finite()) {
                        self.overflow.get_or_insert(vertex);
                    }
                    far
                }
                None => self.light.extrude(p).to_array(),
            };
            self.vertices.extend_from_slice(&[near, far]);
        }
        slot
    }
}

impl VertexNumbering for CpuNumbering<'_> {
    #[inline]
    fn warm(&self, vertex: u32) {
        let v = vertex as usize;
        // black_box makes the loads happen; their values are not needed.
        if let (Some(entry), Some(p)) = (self.map.entries.get(v), self.positions.get(v)) {
            std::hint::black_box((entry[0], p.x));
        }
    }
    #[inline]
    fn pair(&mut self, vertex: u32) -> (u32, u32) {
        let near = self.slot(vertex);
        (near, self.apex.unwrap_or(near + 1))
    }
    #[inline]
    fn near(&mut self, vertex: u32) -> u32 {
        self.slot(vertex)
    }
    #[inline]
    fn near_of_far(&self, far: u32) -> u32 {
        far - 1
    }
    #[inline]
    fn far(&mut self, vertex: u32) -> u32 {
        match self.apex {
            Some(apex) => apex,
            None => self.slot(vertex) + 1,
        }
    }
}

/// GPU layout: vertex `i` is near, `i + n` is far.
pub(crate) struct GpuNumbering {
    pub vertex_count: u32,
}

impl VertexNumbering for GpuNumbering {
    #[inline]
    fn near(&mut self, vertex: u32) -> u32 {
        vertex
    }
    #[inline]
    fn far(&mut self, vertex: u32) -> u32 {
        vertex + self.vertex_count
    }
    #[inline]
    fn near_of_far(&self, far: u32) -> u32 {
        far - self.vertex_count
    }
}

/// Whether a point light at `l` may see two vertices within `bounds` more than 120° apart: a
/// light farther than `2/√3` times the bounding sphere's radius from its centre sees the mesh
/// within a cone of half-angle below 60°, so no edge at infinity can be split.
pub(crate) fn may_see_wide_far_edges(light: &Light, bounds: &crate::mesh::Bounds) -> bool {
    let l = light.homogeneous();
    if l.w == 0.0 {
        return false;
    }
    let (centre, radius) = (bounds.center().as_dvec3(), bounds.size().as_dvec3().length() / 2.0);
    (l.truncate().as_dvec3() - centre).length() <= radius * 2.0 / 3f64.sqrt() * (1.0 + 1e-6)
}

/// The far vertices of one output layout, as the split of wide far edges reads and extends them.
pub(crate) trait FarVertices {
    /// The direction vertex `i` denotes when it is at infinity (w = 0), as drawn: for the GPU
    /// layout, what the vertex shader outputs.
    fn far_direction(&self, i: u32) -> Option<DVec3>;
    /// Adds the bisector vertex of the edge at infinity from vertex `i` (direction `p`) to
    /// direction `q`; its index.
    fn push_bisector(&mut self, i: u32, p: DVec3, q: DVec3) -> u32;
}

/// The bisector of the edge at infinity from `p` to `q`, for a point light at `light`: `D` on
/// the arc between them (at the mean of their lengths, or `|L|` if that is longer), as the pair
/// (`S`, `S − L`) with `S = L + D` rounded once to f32 and `S − L` computed in f32 exactly as the
/// GPU layout's vertex shader extrudes `(S, 0)`. Both layouts draw `S − L`, so they agree bit for
/// bit. With `|D| ≥ |L|` the two roundings turn `D` by at most about `3·2⁻²⁴`, as f32 rounding of
/// `D` itself would. `None` when `S` or `S − L` is beyond f32.
pub(crate) fn far_bisector(p: DVec3, q: DVec3, light: &Light) -> Option<(Vec3, Vec3)> {
    let l = light.homogeneous().truncate();
    let length = ((p.length() + q.length()) / 2.0).max(l.as_dvec3().length());
    let d = (p.normalize() + q.normalize()).normalize() * length;
    let stored = (l.as_dvec3() + d).as_vec3();
    let shaded = light.extrude(stored).truncate();
    // `extrude` halves a difference that overflows; a shader cannot.
    let exact = (stored - l).is_finite();
    (stored.is_finite() && exact && shaded.is_finite()).then_some((stored, shaded))
}

/// CPU layout: the far vertices are the volume's own, and a bisector is one more of them.
struct CpuFarVertices<'a> {
    vertices: &'a mut Vec<HVertex>,
    light: &'a Light,
}

impl FarVertices for CpuFarVertices<'_> {
    fn far_direction(&self, i: u32) -> Option<DVec3> {
        let v = self.vertices[i as usize];
        (v[3] == 0.0).then(|| far_direction(v))
    }
    fn push_bisector(&mut self, _: u32, p: DVec3, q: DVec3) -> u32 {
        let m = match far_bisector(p, q, self.light) {
            Some((_, shaded)) => shaded,
            // Near f32's limit: the direction alone, rounded once.
            None => ((p.normalize() + q.normalize()).normalize() * ((p.length() + q.length()) / 2.0)).as_vec3(),
        };
        self.vertices.push(m.extend(0.0).to_array());
        (self.vertices.len() - 1) as u32
    }
}

/// GPU layout: vertex `i < n` is mesh vertex `i`, `n + i` its far copy (shaded to `v − L`), and
/// `2n + k` is `extra[k]`, a per-light far vertex `(L + D, 0)` that the shader extrudes to `D`.
pub(crate) struct GpuFarVertices<'a> {
    pub positions: &'a [Vec3],
    pub light: &'a Light,
    pub extra: &'a mut Vec<HVertex>,
    /// Set when a bisector cannot be expressed in f32: the mesh vertex of the edge's start.
    pub overflow: Option<u32>,
}

impl FarVertices for GpuFarVertices<'_> {
    fn far_direction(&self, i: u32) -> Option<DVec3> {
        let n = self.positions.len() as u32;
        (n..2 * n).contains(&i).then(|| self.light.extrude(self.positions[(i - n) as usize]).truncate().as_dvec3())
    }
    fn push_bisector(&mut self, i: u32, p: DVec3, q: DVec3) -> u32 {
        let n = self.positions.len() as u32;
        let stored = far_bisector(p, q, self.light).map(|(stored, _)| stored).unwrap_or_else(|| {
            self.overflow.get_or_insert(i - n);
            Vec3::ZERO
        });
        self.extra.push(stored.extend(0.0).to_array());
        (2 * self.positions.len() + self.extra.len() - 1) as u32
    }
}

/// Splits every edge at infinity wider than 120° at its bisector, in a CPU-extruded volume
/// for a point light, so that no far edge joins nearly opposite directions; returns how many.
/// The GPU layout does the same through [`split_wide_far_edges`] with [`GpuFarVertices`].
///
/// Why: a far edge `(u₁, 0) → (u₂, 0)` is the great-circle arc of the directions `αu₁ + βu₂`
/// (α, β ≥ 0). When `u₁` and `u₂` point nearly opposite ways (a light close to an edge's line
/// compared with its length: on or near a face, beside a long edge), the clip-space vectors
/// along that segment pass close to zero where the arc crosses the camera's `w = 0` plane. A
/// finite far plane with depth clamp maps every far point to one depth `z/w = (f + n)/(f − n)`
/// only up to the f32 rounding of the clip transform, and the clipper's new vertex there
/// divides that rounding by a clip vector of nearly zero size: its depth is noise, and the
/// depth plane of a side reaching from its near edge to infinity tilts with it, by far more
/// than the gap to a receiver just beyond. GL clips the same way. An edge of at most 120° keeps
/// the clip vectors along it at least `cos 60° = ½` of its ends' size; the halves of a split
/// edge keep `cos 45°`. (Reverse-Z puts far points at `z = 0` exactly, so there the noise is
/// zero whatever the angle; the ε-nudged GL infinite projection has it, against a margin ε.)
///
/// Each split edge gets one bisector vertex, shared by the two triangles on it (a side and a
/// far cap triangle, or two far cap triangles), so the volume stays closed, and each triangle
/// covers what it covered (the bisector lies on its arc).
///
/// Nothing happens when no two far directions can be more than 120° apart (see
/// [`may_see_wide_far_edges`]).
pub(crate) fn split_long_far_edges(
    volume: &mut super::VolumeBuffers,
    light: &Light,
    bounds: &crate::mesh::Bounds,
    scratch: &mut VertexMap,
) -> usize {
    if !may_see_wide_far_edges(light, bounds) {
        return 0;
    }
    let mut far = CpuFarVertices { vertices: &mut volume.vertices, light };
    let Some(ranges) = split_wide_far_edges(&volume.indices, volume.ranges, &mut far, scratch) else {
        return 0;
    };
    // Copied back rather than swapped, so each buffer keeps its own storage across builds.
    volume.indices.clear();
    volume.indices.extend_from_slice(&scratch.rebuilt);
    volume.ranges = ranges;
    scratch.splits()
}

/// The split of [`split_long_far_edges`] on the index list `indices` (sides, far cap, near cap
/// as `ranges` say) of any layout: `None` when no edge at infinity is wider than 120°, else the
/// new ranges, with the new index list in [`VertexMap::rebuilt`] and one bisector (added through
/// `far`) per entry of [`VertexMap::bisectors`].
pub(crate) fn split_wide_far_edges<F: FarVertices>(
    indices: &[u32],
    ranges: VolumeRanges,
    far: &mut F,
    scratch: &mut VertexMap,
) -> Option<VolumeRanges> {
    let cast = ranges.far_cap().end;
    if !indices[..cast].chunks_exact(3).any(|t| (0..3).any(|e| wide(far, t[e], t[(e + 1) % 3]).is_some())) {
        return None;
    }
    let VertexMap { bisectors, rebuilt, .. } = scratch;
    bisectors.clear();
    rebuilt.clear();
    let mut side_indices = 0;
    for (part, range) in [ranges.sides(), ranges.far_cap()].into_iter().enumerate() {
        let start = rebuilt.len();
        for k in range.step_by(3) {
            let t = [indices[k], indices[k + 1], indices[k + 2]];
            let m = [0, 1, 2].map(|e| {
                let (i, j) = (t[e], t[(e + 1) % 3]);
                let (p, q) = wide(far, i, j)?;
                Some(*bisectors.entry([i.min(j), i.max(j)]).or_insert_with(|| far.push_bisector(i, p, q)))
            });
            fan_split(t, m, rebuilt);
        }
        if part == 0 {
            side_indices = rebuilt.len() - start;
        }
    }
    let far_cap_indices = rebuilt.len() - side_indices;
    rebuilt.extend_from_slice(&indices[ranges.near_cap()]);
    Some(VolumeRanges {
        side_indices: side_indices as u32,
        far_cap_indices: far_cap_indices as u32,
        near_cap_indices: ranges.near_cap_indices,
    })
}

/// The directions of `i → j` if it is an edge at infinity spanning more than 120°.
#[inline]
fn wide<F: FarVertices>(far: &F, i: u32, j: u32) -> Option<(DVec3, DVec3)> {
    let p = far.far_direction(i)?;
    let q = far.far_direction(j)?;
    // cos < −½, without square roots: most far edges join nearby directions (dot > 0).
    let dot = p.dot(q);
    (dot < 0.0 && 4.0 * dot * dot > p.length_squared() * q.length_squared()).then_some((p, q))
}

/// The direction of a far vertex `(x, y, z, 0)`, in f64.
#[inline]
fn far_direction(v: HVertex) -> DVec3 {
    DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

/// Triangle `t` with bisector `m[e]` on those of its edges `t[e] → t[e + 1]` that are split,
/// as triangles of the same orientation into `out`, none with three corners on one arc.
fn fan_split(t: [u32; 3], m: [Option<u32>; 3], out: &mut Vec<u32>) {
    match m {
        [None, None, None] => out.extend_from_slice(&t),
        [Some(a), Some(b), Some(c)] => {
            out.extend_from_slice(&[a, t[1], b, b, t[2], c, c, t[0], a, a, b, c]);
        }
        _ => {
            // Rotate so that the split edges come first: edge 0, or edges 0 and 1.
            let first = (0..3).find(|&e| m[e].is_some() && m[(e + 2) % 3].is_none()).unwrap_or(0);
            let [v0, v1, v2] = [0, 1, 2].map(|k| t[(first + k) % 3]);
            let [m0, m1] = [0, 1].map(|k| m[(first + k) % 3]);
            let m0 = m0.expect("edge `first` is split");
            match m1 {
                None => out.extend_from_slice(&[m0, v1, v2, m0, v2, v0]),
                Some(m1) => out.extend_from_slice(&[m0, v1, m1, m0, m1, v2, m0, v2, v0]),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The directed edges that do not cancel among `triangles` (a flat list of index triples).
    fn boundary(triangles: &[u32]) -> Vec<[u32; 2]> {
        let mut count = std::collections::HashMap::<[u32; 2], i32>::new();
        for t in triangles.chunks_exact(3) {
            for e in 0..3 {
                let (p, q) = (t[e], t[(e + 1) % 3]);
                *count.entry([p.min(q), p.max(q)]).or_default() += if p < q { 1 } else { -1 };
            }
        }
        let mut edges: Vec<[u32; 2]> = count
            .into_iter()
            .flat_map(|([p, q], n)| std::iter::repeat_n(if n > 0 { [p, q] } else { [q, p] }, n.unsigned_abs() as usize))
            .collect();
        edges.sort();
        edges
    }

    /// Every choice of split edges of a triangle gives triangles whose outline is the triangle's
    /// with the bisectors inserted, in the same direction, and none with three corners on one
    /// split edge.
    #[test]
    fn a_split_triangle_keeps_its_outline_and_orientation() {
        let t = [0, 1, 2];
        for mask in 0..8u32 {
            let m = [0, 1, 2].map(|e| (mask >> e & 1 == 1).then_some(10 + e as u32));
            let mut out = Vec::new();
            fan_split(t, m, &mut out);
            let mut expected = Vec::new();
            for e in 0..3 {
                let (p, q) = (t[e], t[(e + 1) % 3]);
                match m[e] {
                    Some(b) => expected.extend([[p, b], [b, q]]),
                    None => expected.push([p, q]),
                }
            }
            expected.sort();
            assert_eq!(boundary(&out), expected, "splits {mask:03b}");
            assert_eq!(out.len() / 3, 1 + mask.count_ones() as usize, "splits {mask:03b}");
            for tri in out.chunks_exact(3) {
                for e in 0..3 {
                    let on_edge = |v: u32| v == t[e] || v == t[(e + 1) % 3] || Some(v) == m[e];
                    assert!(!(m[e].is_some() && tri.iter().all(|&v| on_edge(v))), "{tri:?} lies on edge {e}");
                }
            }
        }
    }
}
