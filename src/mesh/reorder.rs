//! Preparation for locality: faces sorted along a Morton curve, then vertices renumbered by
//! first use in that face order (meshoptimizer's `optimizeVertexFetch` idea).
//!
//! The face sort makes fixed-size runs of faces compact clusters. The vertex renumbering makes
//! the vertices that neighbouring faces read sit next to each other in memory, whatever order
//! the input kept them in (a scanner's order is scattered), so the per-light stages read
//! positions and write extruded copies nearly sequentially.
//!
//! Neither changes the geometry: the same triangles, by position and winding, come out.

use glam::Vec3;

use super::Mesh;

/// A mesh renumbered for locality, and the permutations that map it back to the input.
#[derive(Clone, Debug, PartialEq)]
pub struct Reordered {
    /// The renumbered mesh: face `i` is input face `face_order[i]`, with its vertex indices
    /// renumbered; vertex `j` is input vertex `vertex_order[j]`.
    pub mesh: Mesh,
    /// Output face `i` is input face `face_order[i]`.
    pub face_order: Vec<u32>,
    /// Output vertex `j` is input vertex `vertex_order[j]`. Vertices no face uses come last, in
    /// their input order, so this is always a permutation of every input vertex.
    pub vertex_order: Vec<u32>,
}

/// Sorts the faces of `mesh` by the Morton code of their centroids, then numbers the vertices
/// in the order the sorted faces first use them.
///
/// ```
/// use shadow_volume::mesh::{reorder, shapes};
///
/// let input = shapes::icosphere(glam::Vec3::ZERO, 1.0, 2);
/// let out = reorder::for_locality(&input);
/// for (face, &original) in out.face_order.iter().enumerate() {
///     // The same corners, in the same winding, under the new numbers.
///     let new = out.mesh.triangles()[face].map(|j| out.vertex_order[j as usize]);
///     assert_eq!(new, input.triangles()[original as usize]);
/// }
/// assert_eq!(out.mesh.triangles()[0], [0, 1, 2]); // first use numbers the first face's corners
/// ```
pub fn for_locality(mesh: &Mesh) -> Reordered {
    for_locality_in(mesh, &mut Vec::new())
}

/// [`for_locality`] with the sort's working memory in `scratch` (its contents are overwritten),
/// so that the next preparation stages reuse pages that are already touched: a fresh page
/// costs more than the writes that fill it.
pub(crate) fn for_locality_in(mesh: &Mesh, scratch: &mut Vec<u64>) -> Reordered {
    let triangles = mesh.triangles();
    let vertex_count = mesh.positions().len();
    // The faces in their new order, written by the sort's last pass as it places each face
    // (a gather whose reads, scattered in a scanned mesh, overlap the sort's writes), then
    // renumbered in place. Zeroed vectors come from the allocator as untouched pages.
    let mut face_order = vec![0u32; triangles.len()];
    let mut renumbered = vec![[0u32; 3]; triangles.len()];
    sort_faces_by_morton_code(mesh, scratch, |slot, face| {
        face_order[slot] = face;
        renumbered[slot] = triangles[face as usize];
    });
    // new_id[old] = 1 + new number, 0 until first used. The first use is decided without a
    // branch: every step writes the next slot of vertex_order, and only a first use moves on.
    let mut new_id = vec![0u32; vertex_count];
    let mut vertex_order = vec![0u32; vertex_count + 1];
    let mut used = 0u32;
    for old in renumbered.as_flattened_mut() {
        let stored = new_id[*old as usize];
        let first_use = stored == 0;
        let stored = if first_use { used + 1 } else { stored };
        new_id[*old as usize] = stored;
        vertex_order[used as usize] = *old;
        used += u32::from(first_use);
        *old = stored - 1;
    }
    vertex_order.truncate(used as usize);
    if vertex_order.len() < vertex_count {
        let unused = (0..vertex_count as u32).filter(|&v| new_id[v as usize] == 0);
        vertex_order.extend(unused);
    }
    let positions = mesh.positions();
    let positions = vertex_order.iter().map(|&old| positions[old as usize]).collect();
    // Valid without a check: the same positions, and every index below the same count.
    let mesh = Mesh { positions, triangles: renumbered };
    Reordered { mesh, face_order, vertex_order }
}

/// Bits per axis of the Morton code: 2³⁰ cells, finer than the faces of any mesh that locality
/// matters for; faces that share a cell keep their input order.
const MORTON_BITS: u32 = 10;

/// The faces of `mesh` in the order of the Morton codes of their centroids (stable).
pub fn morton_face_order(mesh: &Mesh) -> Vec<u32> {
    let mut order = vec![0u32; mesh.triangles().len()];
    sort_faces_by_morton_code(mesh, &mut Vec::new(), |slot, face| order[slot] = face);
    order
}

/// Sorts the faces of `mesh` by the Morton codes of their centroids (stably), in `scratch`
/// (its contents overwritten), and hands each face to `place` with its slot in that order.
fn sort_faces_by_morton_code(mesh: &Mesh, scratch: &mut Vec<u64>, mut place: impl FnMut(usize, u32)) {
    let bounds = mesh.bounds();
    let scale = (1u32 << MORTON_BITS) as f32 - 1.0;
    // Halves so that an extent near f32::MAX does not overflow to infinity.
    let half_extent = (bounds.max * 0.5 - bounds.min * 0.5).max_element().max(f32::MIN_POSITIVE);
    let to_cell = scale / half_extent;
    // Each vertex's cell, once, its three coordinates packed in one u32 (a third of the bytes
    // that the per-face reads gather): a face's centroid cell is then the mean of its corners'
    // cells (integer arithmetic, no float work per face).
    const FIELD: u32 = (1 << MORTON_BITS) - 1;
    let cells: Vec<u32> = mesh
        .positions()
        .iter()
        .map(|&p| {
            let [x, y, z] = ((p * 0.5 - bounds.min * 0.5) * to_cell)
                .clamp(Vec3::ZERO, Vec3::splat(scale))
                .to_array()
                .map(|c| c as u32);
            x | y << MORTON_BITS | z << (2 * MORTON_BITS)
        })
        .collect();
    let spread = spread_table();
    let faces = mesh.triangles().len();
    // The keys, with every pass's histogram counted as they are made (no pass to count them).
    let mut histograms = RadixHistograms::default();
    scratch.clear();
    scratch.extend(mesh.triangles().iter().zip(0u32..).map(|(t, face)| {
        let [a, b, c] = t.map(|i| cells[i as usize]);
        let axis = |shift: u32| {
            let field = |cell: u32| (cell >> shift) & FIELD;
            spread[((field(a) + field(b) + field(c)) / 3) as usize]
        };
        let key = axis(0) | axis(MORTON_BITS) << 1 | axis(2 * MORTON_BITS) << 2;
        let entry = u64::from(key) << 32 | u64::from(face);
        histograms.count(entry);
        entry
    }));
    scratch.resize(2 * faces, 0);
    let (keyed, spare) = scratch.split_at_mut(faces);
    radix_sort_high_keys(keyed, spare, &mut histograms, |slot, entry| place(slot, entry as u32));
}

/// `morton3` of every cell coordinate.
fn spread_table() -> Vec<u32> {
    (0..1u32 << MORTON_BITS).map(morton3).collect()
}

/// Spreads the low 10 bits of `x` three bits apart.
fn morton3(mut x: u32) -> u32 {
    x &= 0x3ff;
    x = (x | x << 16) & 0x0300_00ff;
    x = (x | x << 8) & 0x0300_f00f;
    x = (x | x << 4) & 0x030c_30c3;
    (x | x << 2) & 0x0924_9249
}

/// Digit width of the radix sort: three passes cover the 30-bit keys.
const DIGIT_BITS: u32 = 10;
const PASSES: u32 = (3 * MORTON_BITS).div_ceil(DIGIT_BITS);
const BUCKETS: usize = 1 << DIGIT_BITS;

/// Digit `pass` of an entry's key (its upper 32 bits).
#[inline]
fn digit(entry: u64, pass: u32) -> usize {
    ((entry >> (32 + pass * DIGIT_BITS)) as usize) & (BUCKETS - 1)
}

/// Every pass's digit counts, filled as the entries are made.
struct RadixHistograms(Box<[[u32; BUCKETS]; PASSES as usize]>);

impl Default for RadixHistograms {
    fn default() -> RadixHistograms {
        RadixHistograms(Box::new([[0; BUCKETS]; PASSES as usize]))
    }
}

impl RadixHistograms {
    #[inline]
    fn count(&mut self, entry: u64) {
        for (pass, histogram) in (0..PASSES).zip(self.0.iter_mut()) {
            histogram[digit(entry, pass)] += 1;
        }
    }
}

/// Sorts entries by their upper 32 bits (the key), stably, and hands each entry to `place`
/// with its slot in the sorted order: a least-significant-digit radix sort, linear where a
/// comparison sort is O(n log n), over `histograms` of `entries`. The passes before the last
/// alternate between `entries` and `scratch` (as long); the last places the entries instead of
/// writing them, so the caller's output is written in the same pass. A digit that one bucket
/// holds entirely is already in order, and its pass is skipped.
fn radix_sort_high_keys(
    entries: &mut [u64],
    scratch: &mut [u64],
    histograms: &mut RadixHistograms,
    mut place: impl FnMut(usize, u64),
) {
    let len = entries.len();
    let mut passes = (0..PASSES).zip(histograms.0.iter_mut()).filter(|(_, h)| !h.iter().any(|&n| n as usize == len));
    let mut last = passes.next();
    let (mut from, mut to) = (entries, scratch);
    while let Some((pass, histogram)) = last {
        let mut start = 0;
        for n in histogram.iter_mut() {
            start += std::mem::replace(n, start);
        }
        last = passes.next();
        if last.is_none() {
            for &entry in from.iter() {
                let slot = &mut histogram[digit(entry, pass)];
                place(*slot as usize, entry);
                *slot += 1;
            }
            return;
        }
        for &entry in from.iter() {
            let slot = &mut histogram[digit(entry, pass)];
            to[*slot as usize] = entry;
            *slot += 1;
        }
        std::mem::swap(&mut from, &mut to);
    }
    // No pass needed: every key is the same.
    for (slot, &entry) in from.iter().enumerate() {
        place(slot, entry);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes;

    #[test]
    fn morton3_spreads_bits_three_apart() {
        assert_eq!(morton3(0b1), 0b1);
        assert_eq!(morton3(0b11), 0b1001);
        assert_eq!(morton3(0x3ff), 0x0924_9249);
        assert_eq!(morton3(0x7ff), morton3(0x3ff), "only 10 bits are kept");
        for x in 0..1024u32 {
            let spread = morton3(x);
            let back = (0..10).fold(0, |acc, bit| acc | ((spread >> (3 * bit)) & 1) << bit);
            assert_eq!(back, x);
        }
    }

    /// `entries` as `radix_sort_high_keys` places them.
    fn sorted(entries: &mut [u64]) -> Vec<u64> {
        let mut histograms = RadixHistograms::default();
        entries.iter().for_each(|&e| histograms.count(e));
        let mut out = vec![u64::MAX; entries.len()];
        radix_sort_high_keys(entries, &mut vec![0; entries.len()], &mut histograms, |slot, e| out[slot] = e);
        out
    }

    #[test]
    fn radix_sort_matches_a_stable_comparison_sort() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        // Few distinct keys (ties must keep their order) and keys of all 30 bits.
        for key_mask in [0x7u64, 0x3fff_ffff] {
            let mut entries: Vec<u64> = (0..5000u64).map(|i| ((next() & key_mask) << 32) | i).collect();
            let mut expected = entries.clone();
            expected.sort_by_key(|&e| e >> 32);
            assert_eq!(sorted(&mut entries), expected);
        }
        assert_eq!(sorted(&mut []), Vec::<u64>::new());
        // One key for all (every pass skipped), and keys that differ in the lowest digit only.
        let same: Vec<u64> = (0..100u64).map(|i| (5 << 32) | (99 - i)).collect();
        assert_eq!(sorted(&mut same.clone()), same);
        let mut low: Vec<u64> = (0..100u64).map(|i| ((i % 7) << 32) | i).collect();
        let mut expected = low.clone();
        expected.sort_by_key(|&e| e >> 32);
        assert_eq!(sorted(&mut low), expected);
    }

    #[test]
    fn faces_follow_the_morton_curve() {
        let mesh = shapes::icosphere(Vec3::ZERO, 1.0, 3);
        let order = morton_face_order(&mesh);
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..mesh.triangles().len() as u32).collect::<Vec<_>>(), "a permutation");
        // Consecutive faces are near each other: far nearer than faces taken in input order.
        let centroid =
            |f: u32| mesh.triangles()[f as usize].iter().map(|&i| mesh.positions()[i as usize]).sum::<Vec3>();
        let walk = |faces: &[u32]| faces.windows(2).map(|w| centroid(w[0]).distance(centroid(w[1]))).sum::<f32>();
        let mut shuffled: Vec<u32> = (0..mesh.triangles().len() as u32).collect();
        shuffled.sort_by_key(|&f| f.wrapping_mul(2_654_435_761)); // a scattered order
        assert!(walk(&order) * 4.0 < walk(&shuffled), "{} vs {}", walk(&order), walk(&shuffled));
    }

    #[test]
    fn unused_vertices_come_last_in_input_order() {
        let p = |x: f32, y: f32| Vec3::new(x, y, 0.0);
        let positions = vec![p(9.0, 9.0), p(0.0, 0.0), p(8.0, 8.0), p(1.0, 0.0), p(0.0, 1.0)];
        let mesh = Mesh::new(positions, vec![[1, 3, 4]]).unwrap();
        let out = for_locality(&mesh);
        assert_eq!(out.vertex_order, [1, 3, 4, 0, 2]);
        assert_eq!(out.mesh.triangles(), [[0, 1, 2]]);
        assert_eq!(out.mesh.positions()[3], p(9.0, 9.0));
    }

    #[test]
    fn huge_extents_do_not_overflow() {
        let big = f32::MAX;
        let positions = vec![Vec3::splat(-big), Vec3::splat(big), Vec3::new(big, -big, big), Vec3::ZERO];
        let mesh = Mesh::new(positions, vec![[0, 1, 2], [1, 2, 3], [3, 0, 1]]).unwrap();
        let out = for_locality(&mesh);
        let mut faces = out.face_order.clone();
        faces.sort_unstable();
        assert_eq!(faces, [0, 1, 2]);
    }
}
