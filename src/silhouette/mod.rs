//! Stage 4, silhouette: edges whose casting faces do not cancel, with their multiplicity.
//!
//! The volume is the sum of the prisms that the casting faces sweep away from the light. Each
//! casting face contributes ±1 to each of its edges, by the direction in which it traverses the
//! edge and the orientation its prism needs; interior contributions cancel and what remains is
//! the silhouette. A record with multiplicity `m` yields `|m|` side quads, oriented by its sign.
//!
//! Casting faces (see [`CastingRule`]):
//! - [`CastingRule::BackFaces`] (Doom 3): faces turned away from the light, each sweeping a prism
//!   that starts on the unlit surface, so caps never lie on lit surface and cannot make acne
//!   there. On a closed mesh it stays right with the light inside the mesh.
//! - [`CastingRule::LitFaces`]: faces turned towards the light. The same silhouette on a closed
//!   mesh; the near cap lies on the lit surface. Wrong for a light inside a closed mesh, where
//!   no face is lit and so nothing casts.
//! - [`CastingRule::TwoSided`]: every face casts, flipped as needed. A point is then in shadow
//!   exactly when its segment to the light crosses any triangle, on any mesh, open or not
//!   (GPU Gems 3, chapter 11).
//!
//! Under every rule, a face whose plane holds the light ([`Facing::InPlane`]) casts nothing: its
//! prism is flat. That keeps the light off every silhouette edge and every cap, so no vertex at
//! the light is extruded (see [`crate::facing`] for the proof).

pub(crate) mod clusters;

use crate::facing::{FaceSet, Facing};
use crate::topology::Edge;

/// The casting rule a volume is built with: which faces sweep prisms away from the light.
///
/// This is the resolved rule, as [`ShadowCaster`](crate::caster::ShadowCaster) used it and a
/// `.svol` file stores it; the request in
/// [`VolumeOptions`](crate::caster::VolumeOptions) is [`Casting`](crate::caster::Casting), which
/// may also say "decide by the mesh".
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum CastingRule {
    /// Faces turned away from the light (requires a closed mesh).
    #[default]
    BackFaces,
    /// Faces turned towards the light (requires a closed mesh; wrong for a light inside it).
    LitFaces,
    /// Every face, for open, non-manifold or inconsistently wound meshes.
    TwoSided,
}

impl CastingRule {
    /// The prism orientation of a face: +1 swept as a back face, −1 as a lit face, 0 if it does
    /// not cast (in-plane faces never do). Edge contributions are this sign for the face's own
    /// traversal direction.
    #[inline]
    pub(crate) fn sign(self, facing: Facing) -> i32 {
        match (self, facing) {
            (CastingRule::BackFaces | CastingRule::TwoSided, Facing::Back) => 1,
            (CastingRule::LitFaces | CastingRule::TwoSided, Facing::Lit) => -1,
            _ => 0,
        }
    }
}

/// A silhouette edge: `multiplicity > 0` gives that many quads `(v0, v1, v1', v0')`, a negative
/// one gives `|m|` quads the other way round.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SilhouetteEdge {
    pub v: [u32; 2],
    pub multiplicity: i32,
}

/// Each cluster's interior records' two faces as offsets within the cluster, one byte each
/// (a cluster is [`CLUSTER_FACES`](clusters::CLUSTER_FACES) = 128 faces, and an interior record's
/// faces are both in it), built once per caster. Record `i` of the interior is `pairs[i]`.
///
/// The interior scan then reads 2 bytes per record where the record itself is 16, and looks
/// each face up in a 128-byte table of its cluster's facing bits: a byte load at an index below
/// 128 (no bounds check, no variable shift) in place of a word load, a shift and a mask.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct LocalFaces {
    pairs: Vec<[u8; 2]>,
}

const _: () = assert!(clusters::CLUSTER_FACES == 128, "a face's offset in its cluster is 7 bits");

impl LocalFaces {
    pub fn new(edges: &clusters::ClusteredEdges) -> LocalFaces {
        let mut pairs = Vec::with_capacity(edges.interior_record_count());
        for k in 0..edges.cluster_count() {
            let base = (k * clusters::CLUSTER_FACES) as u32;
            for e in &edges.records()[edges.interior_range(k)] {
                debug_assert!(
                    e.faces.iter().all(|&f| f.wrapping_sub(base) < 128),
                    "interior record outside its cluster"
                );
                pairs.push(e.faces.map(|f| (f.wrapping_sub(base) & 127) as u8));
            }
        }
        LocalFaces { pairs }
    }

    /// Appends the silhouette records of clusters `clusters`' interiors to `out`, cluster by
    /// cluster in the given order and record by record within each: what the word scan of
    /// those records gives (`clusters::scan_manifold`).
    pub fn scan(
        &self,
        edges: &clusters::ClusteredEdges,
        clusters: impl IntoIterator<Item = usize>,
        lit: &FaceSet,
        casting: CastingRule,
        out: &mut Vec<SilhouetteEdge>,
    ) {
        let one_bit = match casting {
            // As in `scan_manifold`: one bit per face, the faces that do not cast.
            CastingRule::BackFaces if lit.in_plane_count() != 0 => Some((lit.lit_or_in_plane_words(), 1)),
            CastingRule::BackFaces | CastingRule::LitFaces => Some((lit.words(), 1)),
            CastingRule::TwoSided if lit.in_plane_count() == 0 => Some((lit.words(), 2)),
            // Lit and in-plane bits both count: the rare case keeps the two-bit scan.
            CastingRule::TwoSided => None,
        };
        let records = edges.records();
        for k in clusters {
            let range = edges.interior_range(k);
            match one_bit {
                Some((words, weight)) => {
                    let table = cluster_bytes([words[2 * k], words.get(2 * k + 1).copied().unwrap_or(0)]);
                    scan_local(&records[range.clone()], &self.pairs[range], &table, weight, out);
                }
                None => clusters::scan_manifold(&records[range], lit, casting, out),
            }
        }
    }
}

/// `SPREAD[b]` has bit `i` of `b` as byte `i` (0 or 1), least significant byte first.
const SPREAD: [u64; 256] = {
    let mut table = [0u64; 256];
    let mut b = 0;
    while b < 256 {
        let mut i = 0;
        while i < 8 {
            table[b] |= ((b as u64 >> i) & 1) << (8 * i);
            i += 1;
        }
        b += 1;
    }
    table
};

/// A cluster's 128 bits (two words, face `k` at bit `k % 64` of word `k / 64`) as one byte per
/// face, 0 or 1.
#[inline]
fn cluster_bytes(words: [u64; 2]) -> [u8; 128] {
    let mut spread = [0u64; 16];
    for (k, bytes) in spread.iter_mut().enumerate() {
        // Little-endian bytes, so that byte `i` of the array is face `i` on any target.
        *bytes = SPREAD[(words[k / 8] >> (8 * (k % 8)) & 0xff) as usize].to_le();
    }
    bytemuck::cast(spread)
}

/// `scan_one_bit` over one cluster's interior: `m = weight·(c(f1) − c(f0))` with `c` the face's
/// byte in `table`, 64 records per word of hits, only the hits visited.
#[inline]
fn scan_local(records: &[Edge], pairs: &[[u8; 2]], table: &[u8; 128], weight: i32, out: &mut Vec<SilhouetteEdge>) {
    let mut visit = |records: &[Edge], (mut hits, rising): (u64, u64)| {
        while hits != 0 {
            let k = hits.trailing_zeros() as usize;
            hits &= hits - 1;
            let sign = 2 * (rising >> k & 1) as i32 - 1;
            out.push(SilhouetteEdge { v: records[k].v, multiplicity: weight * sign });
        }
    };
    // Whole chunks as fixed-size arrays, so that the loop over their records has a known trip
    // count and no bounds checks, then the short last chunk.
    let (whole, tail) = pairs.as_chunks::<64>();
    for (pairs, records) in whole.iter().zip(records.chunks_exact(64)) {
        visit(records, chunk_bits(pairs, table));
    }
    visit(&records[whole.len() * 64..], chunk_bits(tail, table));
}

/// The hit and rising words of up to 64 records: bit `k` of `hits` is `c(f0) ≠ c(f1)` for record
/// `k`, of `rising` its `c(f1)`. Last record first, each shifting the words by one, so record
/// `k` ends at bit `k` with constant shifts only.
#[inline(always)]
fn chunk_bits(pairs: &[[u8; 2]], table: &[u8; 128]) -> (u64, u64) {
    let c = |offset: u8| u64::from(table[usize::from(offset) & 127]);
    let (mut hits, mut rising) = (0u64, 0u64);
    for &[f0, f1] in pairs.iter().rev() {
        let (c0, c1) = (c(f0), c(f1));
        hits = hits << 1 | (c0 ^ c1);
        rising = rising << 1 | c1;
    }
    (hits, rising)
}

#[cfg(test)]
mod tests {
    use super::clusters::{ClusteredEdges, scan_manifold};
    use super::*;
    use crate::facing::FacePlanes;
    use crate::light::Light;
    use crate::mesh::{Mesh, shapes};
    use crate::topology::Topology;
    use glam::Vec3;

    /// Issue 20: the byte-table scan of every cluster's interior gives exactly the word scan's
    /// records, in the same order, under every casting rule, with and without in-plane faces,
    /// on clusters of every size (the last one short) and on meshes whose clusters hold few
    /// interior records (faces in shuffled order).
    #[test]
    fn the_byte_table_scan_gives_the_word_scans_records_in_order() {
        let shuffled = |mesh: Mesh| {
            let mut triangles = mesh.triangles().to_vec();
            let n = triangles.len();
            for i in 0..n {
                triangles.swap(i, (i * 7919 + 13) % n);
            }
            Mesh::new(mesh.positions().to_vec(), triangles).unwrap()
        };
        let meshes = [
            shapes::large_torus(5_000),
            shapes::grid(30, 4.0, 0.0),
            shuffled(shapes::large_torus(3_000)),
            shapes::icosphere(Vec3::ZERO, 1.0, 1),
        ];
        // The grid lies in y = 0: lights in that plane make every one of its faces in-plane.
        let lights = [
            Light::point(Vec3::new(0.3, 4.0, 0.2)).unwrap(),
            Light::point(Vec3::new(0.3, 0.0, 0.2)).unwrap(),
            Light::directional(Vec3::new(0.2, -1.0, 0.1)).unwrap(),
            Light::directional(Vec3::new(1.0, 0.0, 0.3)).unwrap(),
        ];
        let (mut in_plane_lights, mut hits) = (0, 0);
        for mesh in &meshes {
            let topology = Topology::build(mesh);
            let (edges, _) = ClusteredEdges::new(mesh, &topology, &mut Vec::new());
            let local = LocalFaces::new(&edges);
            let planes = FacePlanes::new(mesh);
            let mut lit = FaceSet::new();
            for light in &lights {
                planes.classify(mesh, light, &mut lit);
                in_plane_lights += usize::from(lit.in_plane_count() > 0);
                for casting in [CastingRule::BackFaces, CastingRule::LitFaces, CastingRule::TwoSided] {
                    let (mut ours, mut expected) = (Vec::new(), Vec::new());
                    let clusters = 0..edges.cluster_count();
                    local.scan(&edges, clusters, &lit, casting, &mut ours);
                    scan_manifold(&edges.records()[..edges.interior_record_count()], &lit, casting, &mut expected);
                    assert_eq!(ours, expected, "{light:?}, {casting:?}");
                    hits += ours.len();
                    // A subset of clusters, out of order, as the clustered scan visits them.
                    let some: Vec<usize> = (0..edges.cluster_count()).rev().step_by(3).collect();
                    ours.clear();
                    expected.clear();
                    local.scan(&edges, some.iter().copied(), &lit, casting, &mut ours);
                    for &k in &some {
                        scan_manifold(&edges.records()[edges.interior_range(k)], &lit, casting, &mut expected);
                    }
                    assert_eq!(ours, expected, "{light:?}, {casting:?}, some clusters");
                }
            }
        }
        assert!(in_plane_lights >= 2 && hits > 1000, "{in_plane_lights} in-plane lights, {hits} records");
    }

    #[test]
    fn cluster_bytes_put_face_k_at_byte_k() {
        let words = [0x8000_0000_0000_0001u64 | 1 << 9, 1 << 3 | 1 << 63];
        let bytes = cluster_bytes(words);
        let ones: Vec<usize> = (0..128).filter(|&k| bytes[k] == 1).collect();
        assert_eq!(ones, [0, 9, 63, 64 + 3, 127]);
        assert!(bytes.iter().all(|&b| b <= 1));
    }
}
