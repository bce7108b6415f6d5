//! Sublinear silhouettes for smooth meshes: faces in fixed clusters with normal cones.
//!
//! Faces are numbered so that cluster `k` is faces `k·CLUSTER_FACES ..` (the caster sorts
//! them along a Morton curve first). A cluster whose faces provably all face the same way for
//! a light, outside the in-plane band (see [`crate::facing`]), has no silhouette among its
//! interior edges, so only edges on cluster borders and inside mixed clusters are tested. The
//! proof is conservative in f64 against the real geometry of the f32 vertices, with slack that
//! covers the band's edge, so it agrees with the per-face decision, and the output equals the
//! linear scan's, record for record.

use glam::{DVec3, Vec4};

use super::{CastingRule, SilhouetteEdge};
use crate::facing::{BAND_SLACK, FacePlanes, FaceSet, IN_PLANE_BAND, RangeCull, edge_products};
use crate::light::Light;
use crate::mesh::Mesh;
use crate::topology::{Edge, Topology};

/// Faces per cluster: a multiple of 64, so a uniform cluster fills whole bitset words.
pub const CLUSTER_FACES: usize = 128;

/// The facing of a whole cluster for one light.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClusterFacing {
    AllLit,
    AllUnlit,
    Mixed,
}

/// A bounding sphere and a cone holding every face normal of a cluster.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NormalCone {
    pub center: DVec3,
    pub radius: f64,
    pub axis: DVec3,
    /// cos and sin of the cone's half-angle; `cos_half_angle <= 0` means the cone is useless.
    pub cos_half_angle: f64,
    pub sin_half_angle: f64,
    /// An upper bound on `max_v |e₁(v)||e₂(v)| / |n|` over the cluster's faces: the band's
    /// scale `S` of a face is at most this times `|n|` times the light's greatest distance.
    pub band_factor: f64,
}

impl NormalCone {
    /// Decides a whole cluster if the geometry allows, else [`ClusterFacing::Mixed`].
    ///
    /// With `v` from the sphere's centre to the light (the light's direction when it is
    /// directional), `α` the half-angle and `β` the angle between the axis and `v`, every unit
    /// normal `n` in the cone has `n·v ∈ |v|·[cos(β + α), cos(β − α)]`, and a face's own vertex is
    /// within `r` of the centre, so the cluster is all lit when `|v| cos(β + α) > r` and all back
    /// when `|v| cos(β − α) < −r`. The terms come from `c = axis·v = |v| cos β` and
    /// `s = |axis × v| = |v| sin β`, both well-conditioned (no `√(1 − cos²)`): `|v| cos(β ± α) =
    /// c·cos α ∓ s·sin α`. When `β + α > π` that formula overstates the minimum, but it is then
    /// negative and so never claims "all lit"; when `β < α` the maximum formula is positive and
    /// so never claims "all back".
    ///
    /// Rounding, with `u = 2⁻⁵³` and `V = |v|`: `v = L − centre` errs by `≤ 2uV` (one
    /// subtraction a component), the unit axis by `3u` in length, `c` by `γ₃V + 3uV ≤ 7uV`,
    /// the cross product's norm by `≤ 2γ₂V + 3uV ≤ 8uV`, the stored `cos α` and `sin α` by one
    /// ulp each (`2u`, so `4uV` over both products), and the two products and their difference by
    /// `γ₂·2V`. The total is under `30uV`; the margin `64u(V + r) + r` covers it, and the radius's
    /// own rounding is inside the `1 + 10⁻¹²` it was widened by.
    ///
    /// The band: a face is lit by the rule only when `D = |n|·n̂·(L − a) > β·S`, and
    /// `S ≤ |n|·band_factor·(V + r)` (every corner is within `V + r` of the light), so the cluster
    /// is all lit when `n̂·(L − a)` exceeds `β·band_factor·(V + r)` as well; that term is widened
    /// by `2·BAND_SLACK`, more than the fast path's and the per-face rule's own slack, so that no
    /// face of a uniform cluster is near the band's edge.
    pub fn facing(&self, light: Vec4) -> ClusterFacing {
        if self.cos_half_angle <= 0.0 {
            return ClusterFacing::Mixed;
        }
        let l = light.as_dvec4();
        let (v, r) = if l.w == 0.0 { (l.truncate(), 0.0) } else { (l.truncate() - self.center, self.radius) };
        let length = v.length();
        if length == 0.0 || !length.is_finite() {
            return ClusterFacing::Mixed;
        }
        let (c, s) = (self.axis.dot(v), self.axis.cross(v).length());
        let (ca, sa) = (self.cos_half_angle, self.sin_half_angle);
        let band = IN_PLANE_BAND * (1.0 + 2.0 * BAND_SLACK) * self.band_factor * (length + r);
        let margin = 64.0 * U * (length + r) + r + band;
        if c * ca - s * sa > margin {
            ClusterFacing::AllLit
        } else if c * ca + s * sa < -margin {
            ClusterFacing::AllUnlit
        } else {
            ClusterFacing::Mixed
        }
    }
}

/// The f64 unit roundoff.
const U: f64 = f64::EPSILON / 2.0;

/// Edge records in cluster order: each cluster's interior manifold records, then the border.
#[derive(Clone, Debug, PartialEq)]
pub struct ClusteredEdges {
    records: Vec<Edge>,
    /// `interior_ends[k]` is one past cluster k's last interior record.
    interior_ends: Vec<u32>,
    /// Border runs: manifold records between clusters (grouped by cluster pair, see
    /// `border_runs`), inconsistent, boundary-like.
    border_manifold_end: usize,
    /// The manifold border records between one pair of clusters end at `end`.
    border_runs: Vec<BorderRun>,
    inconsistent_end: usize,
    cones: Vec<NormalCone>,
    face_count: usize,
}

/// Border records between clusters `clusters[0]` and `clusters[1]` end at record `end`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct BorderRun {
    clusters: [u32; 2],
    end: u32,
}

/// Per-light cluster states and the list of mixed clusters, reused across lights.
#[derive(Clone, Debug, Default)]
pub struct ClusterScratch {
    states: Vec<ClusterState>,
    mixed: Vec<u32>,
}

/// What one light made of a cluster: every face decided alike (lit or not casting alike), or not.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ClusterState {
    Uniform(bool),
    Mixed,
}

impl ClusteredEdges {
    /// Regroups `topology`'s records by cluster and builds each cluster's normal cone.
    ///
    /// Record ends are stored in `u32`: there are at most three records per face (each takes at
    /// least one of its three half-edges), and a [`Mesh`] has at most [`Mesh::MAX_TRIANGLES`]
    /// `= ⌊(2³² − 1) / 3⌋` faces, so every end is at most `u32::MAX`.
    pub fn new(mesh: &Mesh, topology: &Topology) -> ClusteredEdges {
        let face_count = mesh.triangles().len();
        let cluster_count = face_count.div_ceil(CLUSTER_FACES);
        let cluster = |face: u32| face as usize / CLUSTER_FACES;
        let mut interior_ends = vec![0u32; cluster_count];
        let mut border = Vec::new();
        for e in topology.manifold_edges() {
            if cluster(e.faces[0]) == cluster(e.faces[1]) {
                interior_ends[cluster(e.faces[0])] += 1;
            } else {
                border.push(*e);
            }
        }
        let mut start = 0;
        let mut cursor = vec![0u32; cluster_count];
        for (k, end) in interior_ends.iter_mut().enumerate() {
            cursor[k] = start;
            start += *end;
            *end = start;
        }
        let mut records = vec![Edge { v: [0; 2], faces: [0; 2] }; start as usize];
        for e in topology.manifold_edges() {
            let k = cluster(e.faces[0]);
            if k == cluster(e.faces[1]) {
                records[cursor[k] as usize] = *e;
                cursor[k] += 1;
            }
        }
        // Border records grouped by cluster pair (stable, so the order within a pair is kept):
        // a pair of uniform clusters that agree can then be skipped as a whole.
        let pair = |e: &Edge| {
            let (a, b) = (cluster(e.faces[0]) as u32, cluster(e.faces[1]) as u32);
            [a.min(b), a.max(b)]
        };
        border.sort_by_key(pair);
        let mut border_runs: Vec<BorderRun> = Vec::new();
        for (i, e) in border.iter().enumerate() {
            let end = u32::try_from(records.len() + i + 1).expect("at most 3 × Mesh::MAX_TRIANGLES records");
            match border_runs.last_mut() {
                Some(run) if run.clusters == pair(e) => run.end = end,
                _ => border_runs.push(BorderRun { clusters: pair(e), end }),
            }
        }
        records.extend_from_slice(&border);
        let border_manifold_end = records.len();
        records.extend_from_slice(topology.inconsistent_edges());
        let inconsistent_end = records.len();
        records.extend_from_slice(topology.boundary_like_edges());
        let cones = (0..cluster_count)
            .map(|k| cone_of(mesh, k * CLUSTER_FACES..((k + 1) * CLUSTER_FACES).min(face_count)))
            .collect();
        ClusteredEdges { records, interior_ends, border_manifold_end, border_runs, inconsistent_end, cones, face_count }
    }

    pub fn cones(&self) -> &[NormalCone] {
        &self.cones
    }

    pub fn cluster_count(&self) -> usize {
        self.cones.len()
    }

    /// The faces of cluster `k`.
    fn faces(&self, k: usize) -> std::ops::Range<usize> {
        k * CLUSTER_FACES..((k + 1) * CLUSTER_FACES).min(self.face_count)
    }

    fn interior(&self, k: usize) -> &[Edge] {
        let start = if k == 0 { 0 } else { self.interior_ends[k - 1] as usize };
        &self.records[start..self.interior_ends[k] as usize]
    }

    /// Scans the border; with `states`, runs between two uniform clusters that agree are
    /// skipped (no record there can be a silhouette).
    fn scan_border(
        &self,
        states: Option<&[ClusterState]>,
        lit: &FaceSet,
        casting: CastingRule,
        out: &mut Vec<SilhouetteEdge>,
    ) {
        let interior_end = self.interior_ends.last().copied().unwrap_or(0) as usize;
        match states {
            None => scan_manifold(&self.records[interior_end..self.border_manifold_end], lit, casting, out),
            Some(states) => {
                let mut start = interior_end;
                for run in &self.border_runs {
                    let [a, b] = run.clusters.map(|k| states[k as usize]);
                    if a == ClusterState::Mixed || a != b {
                        scan_manifold(&self.records[start..run.end as usize], lit, casting, out);
                    }
                    start = run.end as usize;
                }
            }
        }
        scan_paired(&self.records[self.border_manifold_end..self.inconsistent_end], lit, casting, out);
        scan_single(&self.records[self.inconsistent_end..], lit, casting, out);
    }

    /// Linear facing: classifies every face into `lit`, then culls by range. Returns how many
    /// faces the fast path left to the per-face rule.
    pub(crate) fn classify_linear(
        &self,
        planes: &FacePlanes,
        mesh: &Mesh,
        light: &Light,
        cull: Option<RangeCull>,
        lit: &mut FaceSet,
    ) -> usize {
        let fallbacks = planes.classify(mesh, light, lit);
        if let Some(cull) = cull {
            // Cluster spheres settle most clusters; only those straddling the range go face by face.
            for (k, cone) in self.cones.iter().enumerate() {
                match cull.sphere(cone.center, cone.radius) {
                    Some(true) => lit.fill_range(self.faces(k), cull.mark_as_lit),
                    Some(false) => {}
                    None => cull.apply(mesh, self.faces(k), lit),
                }
            }
        }
        fallbacks
    }

    /// Linear scan in cluster order after [`classify_linear`](Self::classify_linear): tests
    /// every record into `out` (cleared first).
    pub(crate) fn scan_linear(&self, lit: &FaceSet, casting: CastingRule, out: &mut Vec<SilhouetteEdge>) {
        out.clear();
        // Every cluster's interior in one run: the same records, in the same order.
        let interior_end = self.interior_ends.last().copied().unwrap_or(0) as usize;
        scan_manifold(&self.records[..interior_end], lit, casting, out);
        self.scan_border(None, lit, casting, out);
    }

    /// Cluster-accelerated facing: the same `lit` as [`classify_linear`](Self::classify_linear).
    /// Faces of uniform clusters get their bits without a per-face test; `scratch` records
    /// which clusters are mixed for [`scan_clustered`](Self::scan_clustered). Returns how many
    /// faces the fast path left to the per-face rule.
    pub(crate) fn classify_clustered(
        &self,
        planes: &FacePlanes,
        mesh: &Mesh,
        light: &Light,
        cull: Option<RangeCull>,
        scratch: &mut ClusterScratch,
        lit: &mut FaceSet,
    ) -> usize {
        lit.resize(self.face_count);
        let l = light.homogeneous();
        let mut fallbacks = 0;
        let ClusterScratch { states, mixed } = scratch;
        states.clear();
        mixed.clear();
        for (k, cone) in self.cones.iter().enumerate() {
            let faces = self.faces(k);
            // A cluster wholly beyond the range casts nothing; one straddling it is culled per
            // face and may then hold silhouettes in its interior.
            let range = cull.map(|c| (c, c.sphere(cone.center, cone.radius)));
            if let Some((c, Some(true))) = range {
                lit.fill_range(faces, c.mark_as_lit);
                states.push(ClusterState::Uniform(c.mark_as_lit));
                continue;
            }
            let facing = cone.facing(l);
            match facing {
                ClusterFacing::AllLit => lit.fill_range(faces.clone(), true),
                ClusterFacing::AllUnlit => lit.fill_range(faces.clone(), false),
                ClusterFacing::Mixed => fallbacks += planes.classify_range(mesh, light, faces.clone(), lit),
            }
            let straddles = matches!(range, Some((_, None)));
            if let Some((c, None)) = range {
                c.apply(mesh, faces, lit);
            }
            if straddles || facing == ClusterFacing::Mixed {
                mixed.push(k as u32);
                states.push(ClusterState::Mixed);
            } else {
                states.push(ClusterState::Uniform(facing == ClusterFacing::AllLit));
            }
        }
        fallbacks
    }

    /// Cluster-accelerated scan after [`classify_clustered`](Self::classify_clustered), into
    /// `out` (cleared first), with the same output as [`scan_linear`](Self::scan_linear): only
    /// mixed clusters' interiors and the border runs next to a mixed cluster or between
    /// clusters that disagree are scanned.
    pub(crate) fn scan_clustered(
        &self,
        scratch: &ClusterScratch,
        lit: &FaceSet,
        casting: CastingRule,
        out: &mut Vec<SilhouetteEdge>,
    ) {
        out.clear();
        for &k in scratch.mixed.iter() {
            scan_manifold(self.interior(k as usize), lit, casting, out);
        }
        self.scan_border(Some(&scratch.states), lit, casting, out);
    }
}

/// Manifold records: `m = sign(f0) − sign(f1)`, since `f1` traverses the edge backwards. With no
/// in-plane face that is `lit(f1) − lit(f0)` for one-sided casting and twice that for two-sided.
#[inline]
fn scan_manifold(records: &[Edge], lit: &FaceSet, casting: CastingRule, out: &mut Vec<SilhouetteEdge>) {
    let words = lit.words();
    let in_plane = lit.in_plane_words();
    let bit = |face: u32| (words[face as usize >> 6] >> (face & 63)) & 1;
    match casting {
        // One-sided casting is one bit per face, `m = c(f1) − c(f0)` with c the bit of the
        // faces that do not cast: for lit-face casting the lit bit (in-plane faces cast no more
        // than back ones), for back-face casting the lit or in-plane bit. Most records are not
        // silhouettes: one XOR decides, the rare hit does the rest.
        CastingRule::LitFaces | CastingRule::BackFaces => {
            let with_in_plane = casting == CastingRule::BackFaces && lit.in_plane_count() != 0;
            let mask = |w: usize| if with_in_plane { words[w] | in_plane[w] } else { words[w] };
            let c = |face: u32| (mask(face as usize >> 6) >> (face & 63)) & 1;
            for e in records {
                let (c0, c1) = (c(e.faces[0]), c(e.faces[1]));
                if c0 ^ c1 != 0 {
                    out.push(SilhouetteEdge { v: e.v, multiplicity: c1 as i32 - c0 as i32 });
                }
            }
        }
        // Two-sided without in-plane faces: sign 1 − 2·lit, so m = 2 (lit(f1) − lit(f0)).
        CastingRule::TwoSided if lit.in_plane_count() == 0 => {
            for e in records {
                let (l0, l1) = (bit(e.faces[0]), bit(e.faces[1]));
                if l0 ^ l1 != 0 {
                    out.push(SilhouetteEdge { v: e.v, multiplicity: 2 * (l1 as i32 - l0 as i32) });
                }
            }
        }
        // Faces with the same lit and in-plane bits face alike; the rest take the per-face rule.
        CastingRule::TwoSided => {
            let in_plane_bit = |face: u32| (in_plane[face as usize >> 6] >> (face & 63)) & 1;
            for e in records {
                let [f0, f1] = e.faces;
                if (bit(f0) ^ bit(f1)) | (in_plane_bit(f0) ^ in_plane_bit(f1)) != 0 {
                    let m = casting.sign(lit.facing(f0)) - casting.sign(lit.facing(f1));
                    if m != 0 {
                        out.push(SilhouetteEdge { v: e.v, multiplicity: m });
                    }
                }
            }
        }
    }
}

/// Inconsistent records: both faces traverse v0 → v1.
fn scan_paired(records: &[Edge], lit: &FaceSet, casting: CastingRule, out: &mut Vec<SilhouetteEdge>) {
    for e in records {
        let m = casting.sign(lit.facing(e.faces[0])) + casting.sign(lit.facing(e.faces[1]));
        if m != 0 {
            out.push(SilhouetteEdge { v: e.v, multiplicity: m });
        }
    }
}

/// Boundary-like records: one face.
fn scan_single(records: &[Edge], lit: &FaceSet, casting: CastingRule, out: &mut Vec<SilhouetteEdge>) {
    for e in records {
        let m = casting.sign(lit.facing(e.faces[0]));
        if m != 0 {
            out.push(SilhouetteEdge { v: e.v, multiplicity: m });
        }
    }
}

/// The bounding sphere and normal cone of faces `faces`, widened for rounding so that every
/// face's exact normal lies inside it.
fn cone_of(mesh: &Mesh, faces: std::ops::Range<usize>) -> NormalCone {
    let positions = mesh.positions();
    let triangles = &mesh.triangles()[faces];
    let corners = || triangles.iter().flat_map(|t| t.iter().map(|&i| positions[i as usize].as_dvec3()));
    let (lo, hi) = corners().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), p| (lo.min(p), hi.max(p)));
    let center = (lo + hi) * 0.5;
    let radius = corners().map(|p| (p - center).length()).fold(0.0, f64::max) * (1.0 + 1e-12);
    let useless =
        NormalCone { center, radius, axis: DVec3::Z, cos_half_angle: -1.0, sin_half_angle: 0.0, band_factor: 0.0 };

    // Unit normals with their direction error: for a sliver the rounded cross product is
    // imprecise relative to its length, so such faces widen the cone (or disable it). The f64
    // edges of f32 vertices err by u|e| each and the cross product adds γ₂ per component, so
    // |n − N| ≤ 8u|e1||e2| ≤ `error`; with |N| ≥ length − error ≥ 0.999·length, N's direction
    // is within arcsin(error / |N|) < 2·error/length of n's.
    // The band factor: the edge products over the normal's length, which is within 0.1% of
    // the exact one here, so doubling covers every rounding.
    let mut normals = Vec::with_capacity(triangles.len());
    let mut band_factor: f64 = 0.0;
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize].as_dvec3());
        let (e1, e2) = (b - a, c - a);
        let n = e1.cross(e2);
        let length = n.length();
        let error = 16.0 * f64::EPSILON * e1.length() * e2.length();
        if length <= 1e3 * error || !length.is_finite() {
            return useless;
        }
        normals.push((n / length, error / length));
        band_factor = band_factor.max(2.0 * edge_products([a, b, c]).into_iter().fold(0.0, f64::max) / length);
    }
    let axis = normals.iter().fold(DVec3::ZERO, |s, (n, _)| s + *n).normalize_or_zero();
    if axis == DVec3::ZERO {
        return useless;
    }
    // The angle from the axis by atan2(|n × axis|, n·axis), well-conditioned everywhere (acos
    // near 1 loses half the digits: a 1e-8 rad tilt came out as 0). Both arguments are within
    // about 4u of their exact values for the stored unit vectors (lengths within 3u of 1), which
    // moves the angle by at most √2·4u/(1 − 8u); atan2 adds an ulp of a value below π (2πu), and
    // normalizing n turns it by at most 2u: under 12u in all, and the slack is 32u. The face's
    // true normal is then within 2·err more (err: its direction error, bounded above), and the
    // maximum is widened by 4u for the additions themselves.
    let half_angle = normals
        .iter()
        .map(|(n, err)| n.cross(axis).length().atan2(n.dot(axis)) + err * 2.0 + 32.0 * U)
        .fold(0.0, f64::max)
        * (1.0 + 4.0 * U);
    if half_angle >= std::f64::consts::FRAC_PI_2 {
        return useless;
    }
    NormalCone { center, radius, axis, cos_half_angle: half_angle.cos(), sin_half_angle: half_angle.sin(), band_factor }
}
