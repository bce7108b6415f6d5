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

use super::{CastingRule, LocalFaces, SilhouetteEdge};
use crate::facing::{
    BAND_SLACK, FacePlanes, FacePlanesBuilder, FaceRun, FaceSet, IN_PLANE_BAND, RUN_FACES, RangeCull, larger,
};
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
    ///
    /// The face planes are built in the same pass (see [`FacePlanesBuilder`]): each cluster's
    /// faces are gathered once, for their planes and for the cone.
    ///
    /// `scratch` holds the border records while they are sorted (resized, its contents
    /// overwritten): preparation passes one buffer through its stages, so that their
    /// temporaries reuse pages already touched.
    pub fn new(mesh: &Mesh, topology: &Topology, scratch: &mut Vec<u64>) -> (ClusteredEdges, FacePlanes) {
        let face_count = mesh.triangles().len();
        let mut planes = FacePlanesBuilder::new(mesh);
        let mut run = Box::<FaceRun>::default();
        let cones =
            (0..face_count.div_ceil(CLUSTER_FACES)).map(|k| fit_cluster(mesh, k, &mut run, &mut planes)).collect();
        (ClusteredEdges::regroup(face_count, topology, cones, scratch), planes.finish())
    }

    /// Recomputes every cluster's cone and bounding sphere, and every face plane (into the
    /// storage of `planes`, which it returns), for `mesh`: the mesh these records were built
    /// from, with its vertices moved. Membership (faces `k·CLUSTER_FACES ..`) and the records
    /// depend on connectivity alone and stay. Allocates nothing.
    pub(crate) fn refit(&mut self, mesh: &Mesh, planes: FacePlanes) -> FacePlanes {
        debug_assert_eq!(mesh.triangles().len(), self.face_count);
        let mut planes = FacePlanesBuilder::reusing(mesh, planes);
        let mut run = FaceRun::default();
        for (k, cone) in self.cones.iter_mut().enumerate() {
            *cone = fit_cluster(mesh, k, &mut run, &mut planes);
        }
        planes.finish()
    }

    /// `topology`'s records regrouped by cluster, with the clusters' cones.
    fn regroup(
        face_count: usize,
        topology: &Topology,
        cones: Vec<NormalCone>,
        scratch: &mut Vec<u64>,
    ) -> ClusteredEdges {
        let cluster_count = face_count.div_ceil(CLUSTER_FACES);
        let cluster = |face: u32| face as usize / CLUSTER_FACES;
        // Border records grouped by cluster pair, ordered by (smaller, larger) cluster and
        // stably within a pair: a pair of uniform clusters that agree can then be skipped as a
        // whole. Two counting sorts, least significant key first, linear in the records.
        let pair = |e: &Edge| {
            let (a, b) = (cluster(e.faces[0]) as u32, cluster(e.faces[1]) as u32);
            [a.min(b), a.max(b)]
        };
        // Per cluster: interior records, border records by larger and by smaller cluster.
        let mut interior_ends = vec![0u32; cluster_count];
        let mut by_larger = vec![0u32; cluster_count + 1];
        let mut by_smaller = vec![0u32; cluster_count + 1];
        for e in topology.manifold_edges() {
            let [a, b] = pair(e);
            if a == b {
                interior_ends[a as usize] += 1;
            } else {
                by_larger[b as usize + 1] += 1;
                by_smaller[a as usize + 1] += 1;
            }
        }
        let mut start = 0;
        let mut cursor = vec![0u32; cluster_count];
        for (k, end) in interior_ends.iter_mut().enumerate() {
            cursor[k] = start;
            start += *end;
            *end = start;
        }
        for k in 0..cluster_count {
            by_larger[k + 1] += by_larger[k];
            by_smaller[k + 1] += by_smaller[k];
        }
        let interior_end = start as usize;
        let unset = Edge { v: [0; 2], faces: [0; 2] };
        // Every record once, with no reallocation as the runs are appended.
        let mut records = Vec::with_capacity(topology.edges().len());
        records.resize(topology.manifold_edges().len(), unset);
        // Two u64 per record: an `Edge` is 16 bytes, aligned to 4.
        let border = topology.manifold_edges().len() - interior_end;
        scratch.resize(scratch.len().max(2 * border), 0);
        let border_by_larger: &mut [Edge] = bytemuck::cast_slice_mut(&mut scratch[..2 * border]);
        for e in topology.manifold_edges() {
            let [a, b] = pair(e).map(|k| k as usize);
            if a == b {
                records[cursor[a] as usize] = *e;
                cursor[a] += 1;
            } else {
                border_by_larger[by_larger[b] as usize] = *e;
                by_larger[b] += 1;
            }
        }
        for e in border_by_larger.iter() {
            let slot = &mut by_smaller[pair(e)[0] as usize];
            records[interior_end + *slot as usize] = *e;
            *slot += 1;
        }
        let mut border_runs: Vec<BorderRun> = Vec::new();
        for (i, e) in records.iter().enumerate().skip(interior_end) {
            let end = u32::try_from(i + 1).expect("at most 3 × Mesh::MAX_TRIANGLES records");
            match border_runs.last_mut() {
                Some(run) if run.clusters == pair(e) => run.end = end,
                _ => border_runs.push(BorderRun { clusters: pair(e), end }),
            }
        }
        let border_manifold_end = records.len();
        records.extend_from_slice(topology.inconsistent_edges());
        let inconsistent_end = records.len();
        records.extend_from_slice(topology.boundary_like_edges());
        ClusteredEdges { records, interior_ends, border_manifold_end, border_runs, inconsistent_end, cones, face_count }
    }

    pub fn cones(&self) -> &[NormalCone] {
        &self.cones
    }

    /// Every cone's numbers as bits, for tests that compare two builds bit for bit.
    #[cfg(test)]
    pub fn cone_bits(&self) -> Vec<u64> {
        let fields = |c: &NormalCone| {
            [c.center.x, c.center.y, c.center.z, c.radius, c.axis.x, c.axis.y, c.axis.z]
                .into_iter()
                .chain([c.cos_half_angle, c.sin_half_angle, c.band_factor])
                .map(f64::to_bits)
        };
        self.cones.iter().flat_map(fields).collect()
    }

    pub fn cluster_count(&self) -> usize {
        self.cones.len()
    }

    /// The faces of cluster `k`.
    fn faces(&self, k: usize) -> std::ops::Range<usize> {
        k * CLUSTER_FACES..((k + 1) * CLUSTER_FACES).min(self.face_count)
    }

    /// Where cluster `k`'s interior records lie in [`records`](Self::records).
    pub(crate) fn interior_range(&self, k: usize) -> std::ops::Range<usize> {
        let start = if k == 0 { 0 } else { self.interior_ends[k - 1] as usize };
        start..self.interior_ends[k] as usize
    }

    /// Every record: the clusters' interiors in cluster order, then the border.
    pub(crate) fn records(&self) -> &[Edge] {
        &self.records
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
        self.cull_linear(mesh, cull, lit);
        fallbacks
    }

    /// The range cull of [`classify_linear`](Self::classify_linear), on faces already decided.
    pub(crate) fn cull_linear(&self, mesh: &Mesh, cull: Option<RangeCull>, lit: &mut FaceSet) {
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
    }

    /// How many interior records [`scan_linear`](Self::scan_linear) scans before the border.
    pub(crate) fn interior_record_count(&self) -> usize {
        self.interior_ends.last().copied().unwrap_or(0) as usize
    }

    /// The rest of [`scan_linear`](Self::scan_linear) after its interior: the border, appended.
    #[cfg(feature = "parallel")]
    pub(crate) fn scan_linear_border(&self, lit: &FaceSet, casting: CastingRule, out: &mut Vec<SilhouetteEdge>) {
        self.scan_border(None, lit, casting, out);
    }

    /// Linear scan in cluster order after [`classify_linear`](Self::classify_linear): tests
    /// every record into `out` (cleared first). `local` is this caster's (see [`LocalFaces`]).
    pub(crate) fn scan_linear(
        &self,
        local: &LocalFaces,
        lit: &FaceSet,
        casting: CastingRule,
        out: &mut Vec<SilhouetteEdge>,
    ) {
        out.clear();
        local.scan(self, 0..self.cluster_count(), lit, casting, out);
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
        local: &LocalFaces,
        scratch: &ClusterScratch,
        lit: &FaceSet,
        casting: CastingRule,
        out: &mut Vec<SilhouetteEdge>,
    ) {
        out.clear();
        local.scan(self, scratch.mixed.iter().map(|&k| k as usize), lit, casting, out);
        self.scan_border(Some(&scratch.states), lit, casting, out);
    }
}

/// Manifold records: `m = sign(f0) − sign(f1)`, since `f1` traverses the edge backwards. With no
/// in-plane face that is `lit(f1) − lit(f0)` for one-sided casting and twice that for two-sided.
///
/// Records go 64 at a time: each reads its two faces' bits and sets its bit in a word of hits
/// without a branch, and only the hits (a few percent of the records) are then visited.
#[inline]
pub(crate) fn scan_manifold(records: &[Edge], lit: &FaceSet, casting: CastingRule, out: &mut Vec<SilhouetteEdge>) {
    match casting {
        // One-sided casting is one bit per face, `m = c(f1) − c(f0)` with c the bit of the
        // faces that do not cast: for lit-face casting the lit bit (in-plane faces cast no more
        // than back ones), for back-face casting the lit or in-plane bit.
        CastingRule::LitFaces | CastingRule::BackFaces => {
            let with_in_plane = casting == CastingRule::BackFaces && lit.in_plane_count() != 0;
            let words = if with_in_plane { lit.lit_or_in_plane_words() } else { lit.words() };
            scan_one_bit(records, words, 1, out);
        }
        // Two-sided without in-plane faces: sign 1 − 2·lit, so m = 2 (lit(f1) − lit(f0)).
        CastingRule::TwoSided if lit.in_plane_count() == 0 => scan_one_bit(records, lit.words(), 2, out),
        // Faces with the same lit and in-plane bits face alike; the rest take the per-face rule.
        CastingRule::TwoSided => {
            let (words, in_plane) = (lit.words(), lit.in_plane_words());
            let bits = |face: u32| {
                let (w, shift) = (face as usize >> 6, face & 63);
                (words[w] >> shift & 1) | (in_plane[w] >> shift & 1) << 1
            };
            for (base, chunk) in (0..).step_by(64).zip(records.chunks(64)) {
                // Records in ascending order, as in `scan_one_bit`.
                let mut differ = 0u64;
                for (k, e) in chunk.iter().enumerate() {
                    differ |= u64::from(bits(e.faces[0]) != bits(e.faces[1])) << k;
                }
                while differ != 0 {
                    let e = &records[base + differ.trailing_zeros() as usize];
                    differ &= differ - 1;
                    let m = casting.sign(lit.facing(e.faces[0])) - casting.sign(lit.facing(e.faces[1]));
                    if m != 0 {
                        out.push(SilhouetteEdge { v: e.v, multiplicity: m });
                    }
                }
            }
        }
    }
}

/// Manifold records where one bit per face decides, `m = weight·(c(f1) − c(f0))` with `c` the
/// face's bit in `words` (the lit bits, or the lit or in-plane bits): the hits are the records
/// whose bits differ, and `c(f1)` of a hit gives its sign.
#[inline]
fn scan_one_bit(records: &[Edge], words: &[u64], weight: i32, out: &mut Vec<SilhouetteEdge>) {
    let c = |face: u32| words[face as usize >> 6] >> (face & 63) & 1;
    for (base, chunk) in (0..).step_by(64).zip(records.chunks(64)) {
        // Record k to bit k, reading the records in ascending address order: walking each
        // chunk backwards (for constant shifts) defeats the hardware prefetcher, and the scan
        // then took 2.5 times as long for as many instructions (issue 20).
        let (mut hits, mut rising) = (0u64, 0u64);
        for (k, e) in chunk.iter().enumerate() {
            let (c0, c1) = (c(e.faces[0]), c(e.faces[1]));
            hits |= (c0 ^ c1) << k;
            rising |= c1 << k;
        }
        while hits != 0 {
            let k = hits.trailing_zeros() as usize;
            hits &= hits - 1;
            let sign = 2 * (rising >> k & 1) as i32 - 1;
            out.push(SilhouetteEdge { v: records[base + k].v, multiplicity: weight * sign });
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

/// Cluster `k`'s face planes (pushed to `planes`) and its cone: each face's geometry is
/// gathered once, into `run`, for both.
fn fit_cluster(mesh: &Mesh, k: usize, run: &mut FaceRun, planes: &mut FacePlanesBuilder) -> NormalCone {
    let faces = k * CLUSTER_FACES..((k + 1) * CLUSTER_FACES).min(mesh.triangles().len());
    run.gather(mesh, faces);
    let sphere = planes.push_run(run);
    cone_of(run, sphere)
}

// A cluster is one run of face geometry.
const _: () = assert!(CLUSTER_FACES == RUN_FACES);

/// The normal cone of a cluster's faces, widened for rounding so that every face's exact
/// normal lies inside it, with `sphere`, a sphere holding the faces.
fn cone_of(run: &FaceRun, (center, radius): (DVec3, f64)) -> NormalCone {
    let useless =
        NormalCone { center, radius, axis: DVec3::Z, cos_half_angle: -1.0, sin_half_angle: 0.0, band_factor: 0.0 };
    let Some(units) = UnitNormals::of(run) else {
        return useless;
    };
    let Some((axis, widest_angle)) = units.widest_from_mean() else {
        return useless;
    };
    // Its angle by atan2(|n × axis|, n·axis), well-conditioned everywhere (acos near 1 loses
    // half the digits: a 1e-8 rad tilt came out as 0). Both arguments are within about 4u of
    // their exact values for the stored unit vectors (lengths within 3u of 1), which moves the
    // angle by at most √2·4u/(1 − 8u); atan2 adds an ulp of a value below π (2πu), and
    // normalizing n (by a reciprocal) turns it by at most 3u: under 13u in all, and the slack is 32u. The
    // comparison above rounds each side by under 3u, so every other normal's squared tangent
    // (from the same computed floats) is within 6u of the widest's, its angle within 1.5u,
    // and with the root and both atan2 ulps its computed angle is within 9u: 16u covers it. Every
    // face's true normal is then within 2·err more (err: its direction error, bounded above,
    // taken at its largest over the cluster), and the maximum is widened by 4u for the
    // additions themselves.
    let half_angle = (widest_angle + units.widest_error * 2.0 + 48.0 * U) * (1.0 + 4.0 * U);
    if half_angle >= std::f64::consts::FRAC_PI_2 {
        return useless;
    }
    NormalCone {
        center,
        radius,
        axis,
        cos_half_angle: half_angle.cos(),
        sin_half_angle: half_angle.sin(),
        band_factor: units.band_factor,
    }
}

/// A cluster's unit normals, structure of arrays, with their largest direction error and the
/// cone's band factor.
struct UnitNormals {
    len: usize,
    unit: [[f64; RUN_FACES]; 3],
    widest_error: f64,
    band_factor: f64,
}

impl UnitNormals {
    /// Unit normals with their direction error: for a sliver the rounded cross product is
    /// imprecise relative to its length, so such faces widen the cone (or disable it: `None`).
    /// The f64 edges of f32 vertices err by u|e| each and the cross product adds γ₂ per
    /// component, so |n − N| ≤ 8u|e1||e2| ≤ `error`; with |N| ≥ length − error ≥
    /// 0.999·length, N's direction is within arcsin(error / |N|) < 2·error/length of n's.
    /// The band factor: the edge products over the normal's length, which is within 0.1% of
    /// the exact one here, so doubling covers every rounding. Every lane is computed (no
    /// per-face branch); lanes past the run's end count for nothing.
    fn of(run: &FaceRun) -> Option<UnitNormals> {
        let mut units =
            UnitNormals { len: run.len(), unit: [[0.0; RUN_FACES]; 3], widest_error: 0.0, band_factor: 0.0 };
        let [nx, ny, nz] = &run.normal;
        let (mut widest_error, mut band_factor, mut unusable) = ([0.0f64; 4], [0.0f64; 4], [false; 4]);
        for i in 0..RUN_FACES {
            let (x, y, z) = (nx[i], ny[i], nz[i]);
            let length = (x * x + y * y + z * z).sqrt();
            // |e1||e2| as one root of the squares' product (a few u off: `error` has a factor
            // 4 to spare, and the band factor 2).
            let error = 16.0 * f64::EPSILON * run.first_edges_product[i];
            let counted = i < units.len;
            unusable[i % 4] |= counted && (length <= 1e3 * error || !length.is_finite());
            // One division: normalizing by the reciprocal turns n by 3u at most, inside the slack.
            let inverse = 1.0 / length;
            units.unit[0][i] = x * inverse;
            units.unit[1][i] = y * inverse;
            units.unit[2][i] = z * inverse;
            let (error, factor) = (error * inverse, 2.0 * run.largest_edge_product[i] * inverse);
            widest_error[i % 4] = larger(widest_error[i % 4], if counted { error } else { 0.0 });
            band_factor[i % 4] = larger(band_factor[i % 4], if counted { factor } else { 0.0 });
        }
        if unusable.iter().any(|&u| u) {
            return None;
        }
        units.widest_error = larger(larger(widest_error[0], widest_error[1]), larger(widest_error[2], widest_error[3]));
        units.band_factor = larger(larger(band_factor[0], band_factor[1]), larger(band_factor[2], band_factor[3]));
        Some(units)
    }

    /// The normalised mean of the unit normals, and the angle from it of the widest normal,
    /// found by the tangent of its angle from the axis: `|n × axis| / (n·axis)`, compared
    /// squared and cross-multiplied (no root, division or atan2 per face). A normal at or
    /// beyond a right angle (`n·axis ≤ 0`) makes the cone useless (`None`), as its angle would.
    fn widest_from_mean(&self) -> Option<(DVec3, f64)> {
        let [ux, uy, uz] = &self.unit;
        let n = self.len;
        let mut sum = DVec3::ZERO;
        for i in 0..n {
            sum += DVec3::new(ux[i], uy[i], uz[i]);
        }
        let axis = sum.normalize_or_zero();
        if axis == DVec3::ZERO {
            return None;
        }
        let (mut sine_squared, mut cosine) = ([0.0f64; RUN_FACES], [0.0f64; RUN_FACES]);
        let mut beyond = false;
        for i in 0..RUN_FACES {
            let unit = DVec3::new(ux[i], uy[i], uz[i]);
            sine_squared[i] = unit.cross(axis).length_squared();
            cosine[i] = unit.dot(axis);
            beyond |= i < n && cosine[i] <= 0.0;
        }
        if beyond {
            return None;
        }
        let mut widest = (0.0f64, 1.0f64); // (|n × axis|², n·axis) of the widest so far
        for (&s, &c) in sine_squared[..n].iter().zip(&cosine[..n]) {
            if s * (widest.1 * widest.1) > widest.0 * (c * c) {
                widest = (s, c);
            }
        }
        Some((axis, widest.0.sqrt().atan2(widest.1)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 128-face patch of a height field over an 8 × 8 grid, with heights from `height`.
    fn patch(height: impl Fn(u32, u32) -> f32) -> FaceRun {
        let p = |x: u32, y: u32| DVec3::new(x as f64 * 0.25, height(x, y) as f64, y as f64 * 0.25);
        let corners = |x: u32, y: u32| [p(x, y), p(x, y + 1), p(x + 1, y + 1), p(x + 1, y)];
        let faces: Vec<[DVec3; 3]> = (0..64)
            .flat_map(|cell| {
                let [a, b, c, d] = corners(cell % 8, cell / 8);
                [[a, b, c], [a, c, d]]
            })
            .collect();
        FaceRun::of_corners(&faces)
    }

    /// The cone's half-angle is at least what every face asks for on its own: the angle of its
    /// normal from the axis by atan2, plus its own rounding terms (the per-face formula that the
    /// single widest-face atan2 replaced).
    #[test]
    fn the_cone_holds_every_face_normal() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f32 / (1u64 << 53) as f32
        };
        let rough: Vec<f32> = (0..81).map(|_| next()).collect();
        let patches = [
            patch(|x, y| 0.1 * rough[(x * 9 + y) as usize]),  // bumpy
            patch(|x, y| 1e-7 * rough[(x * 9 + y) as usize]), // nearly flat: tiny angles
            patch(|x, y| (x * x) as f32 * 0.05 + 1e-3 * rough[(y * 9 + x) as usize]), // curved
        ];
        let mut checked = 0;
        for faces in &patches {
            let cone = cone_of(faces, faces.bounding_sphere(0..faces.len()));
            assert!(cone.cos_half_angle > 0.0, "these patches have useful cones");
            let mut asked: f64 = 0.0;
            for i in 0..faces.len() {
                let normal = DVec3::new(faces.normal[0][i], faces.normal[1][i], faces.normal[2][i]);
                let length = normal.length();
                let err = 16.0 * f64::EPSILON * faces.first_edges_product[i] / length;
                let n = normal / length;
                let angle = n.cross(cone.axis).length().atan2(n.dot(cone.axis));
                asked = asked.max(angle + err * 2.0 + 32.0 * U);
            }
            let asked = asked * (1.0 + 4.0 * U);
            assert!(cone.cos_half_angle <= asked.cos(), "{} > {}", cone.cos_half_angle, asked.cos());
            assert!(cone.sin_half_angle >= asked.sin());
            checked += 1;
        }
        assert_eq!(checked, 3);
    }

    /// The regrouping keeps every record once; border runs come in increasing cluster pairs,
    /// each pair once, and keep the topology's order within a pair.
    #[test]
    fn border_runs_group_records_by_cluster_pair() {
        let mesh = crate::mesh::reorder::for_locality(&crate::mesh::shapes::large_torus(20_000)).mesh;
        let topology = Topology::build(&mesh);
        let (edges, _) = ClusteredEdges::new(&mesh, &topology, &mut vec![7; 3]);
        let mut ours = edges.records.clone();
        let mut theirs = topology.edges().to_vec();
        ours.sort_by_key(|e| (e.v, e.faces));
        theirs.sort_by_key(|e| (e.v, e.faces));
        assert_eq!(ours, theirs);
        let cluster = |face: u32| face / CLUSTER_FACES as u32;
        let index: std::collections::HashMap<Edge, usize> =
            topology.manifold_edges().iter().enumerate().map(|(i, e)| (*e, i)).collect();
        let position = |e: &Edge| index[e];
        let mut start = edges.interior_ends.last().copied().unwrap() as usize;
        assert!(edges.border_runs.len() > 10);
        for pair in edges.border_runs.windows(2) {
            assert!(pair[0].clusters < pair[1].clusters);
        }
        for run in &edges.border_runs {
            let records = &edges.records[start..run.end as usize];
            for e in records {
                let mut clusters = e.faces.map(cluster);
                clusters.sort_unstable();
                assert_eq!(clusters, run.clusters);
            }
            let order: Vec<usize> = records.iter().map(position).collect();
            assert!(order.windows(2).all(|w| w[0] < w[1]), "stable within a pair");
            start = run.end as usize;
        }
        assert_eq!(start, edges.border_manifold_end);
    }

    /// Issue 20: the branch-free manifold scan (64 records per word of hits) gives the records
    /// of the definition `m = sign(f0) − sign(f1)`, in record order, under every casting rule,
    /// with and without in-plane faces, on record runs of every length modulo 64.
    #[test]
    fn the_word_scan_gives_the_definitions_records() {
        // The grid lies in y = 0: lights in that plane make every one of its faces in-plane.
        let lights = [
            Light::point(glam::Vec3::new(0.3, 4.0, 0.2)).unwrap(),
            Light::point(glam::Vec3::new(0.3, 0.0, 0.2)).unwrap(),
            Light::directional(glam::Vec3::new(0.2, -1.0, 0.1)).unwrap(),
            Light::directional(glam::Vec3::new(1.0, 0.0, 0.3)).unwrap(),
        ];
        let mut in_plane_lights = 0;
        for (mesh, light) in [crate::mesh::shapes::large_torus(5_000), crate::mesh::shapes::grid(30, 4.0, 0.0)]
            .iter()
            .flat_map(|mesh| lights.iter().map(move |light| (mesh, light)))
        {
            let topology = Topology::build(mesh);
            let planes = FacePlanes::new(mesh);
            let mut lit = FaceSet::new();
            planes.classify(mesh, light, &mut lit);
            in_plane_lights += usize::from(lit.in_plane_count() > 0);
            for casting in [CastingRule::BackFaces, CastingRule::LitFaces, CastingRule::TwoSided] {
                for len in [0, 1, 63, 64, 65, 200, topology.manifold_edges().len()] {
                    let records = &topology.manifold_edges()[..len];
                    let mut ours = Vec::new();
                    scan_manifold(records, &lit, casting, &mut ours);
                    let expected: Vec<SilhouetteEdge> = records
                        .iter()
                        .map(|e| (e, casting.sign(lit.facing(e.faces[0])) - casting.sign(lit.facing(e.faces[1]))))
                        .filter(|&(_, m)| m != 0)
                        .map(|(e, m)| SilhouetteEdge { v: e.v, multiplicity: m })
                        .collect();
                    assert_eq!(ours, expected, "{light:?}, {casting:?}, {len} records");
                }
            }
        }
        assert!(in_plane_lights >= 2, "some lights hold face planes");
    }
}
