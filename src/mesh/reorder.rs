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
    let face_order = morton_face_order_in(mesh, scratch);
    let triangles = mesh.triangles();
    let vertex_count = mesh.positions().len();
    // new_id[old] = new number, u32::MAX until first used.
    let mut new_id = vec![u32::MAX; vertex_count];
    let mut vertex_order = Vec::with_capacity(vertex_count);
    // The faces in their new order first (a pure gather: its reads, scattered in a scanned
    // mesh, overlap), then renumbered in place.
    let mut renumbered: Vec<[u32; 3]> = face_order.iter().map(|&face| triangles[face as usize]).collect();
    for old in renumbered.as_flattened_mut() {
        let id = &mut new_id[*old as usize];
        if *id == u32::MAX {
            *id = vertex_order.len() as u32;
            vertex_order.push(*old);
        }
        *old = *id;
    }
    if vertex_order.len() < vertex_count {
        let unused = (0..vertex_count as u32).filter(|&v| new_id[v as usize] == u32::MAX);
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
    morton_face_order_in(mesh, &mut Vec::new())
}

/// [`morton_face_order`], sorting in `scratch` (resized, its contents overwritten).
fn morton_face_order_in(mesh: &Mesh, scratch: &mut Vec<u64>) -> Vec<u32> {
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
    scratch.resize(2 * faces, 0);
    let (keyed, spare) = scratch.split_at_mut(faces);
    for ((t, face), entry) in mesh.triangles().iter().zip(0u32..).zip(keyed.iter_mut()) {
        let [a, b, c] = t.map(|i| cells[i as usize]);
        let axis = |shift: u32| {
            let field = |cell: u32| (cell >> shift) & FIELD;
            spread[((field(a) + field(b) + field(c)) / 3) as usize]
        };
        let key = axis(0) | axis(MORTON_BITS) << 1 | axis(2 * MORTON_BITS) << 2;
        *entry = u64::from(key) << 32 | u64::from(face);
    }
    radix_sort_high_keys(keyed, spare).iter().map(|&entry| entry as u32).collect()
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

/// Sorts entries by their upper 32 bits (the key), stably: a least-significant-digit radix sort,
/// linear where a comparison sort is O(n log n), with every pass's histogram counted at once.
/// The passes alternate between `entries` and `scratch` (as long): the sorted entries end in
/// one of them, returned.
fn radix_sort_high_keys<'a>(entries: &'a mut [u64], scratch: &'a mut [u64]) -> &'a [u64] {
    const BUCKETS: usize = 1 << DIGIT_BITS;
    let digit = |entry: u64, pass: u32| ((entry >> (32 + pass * DIGIT_BITS)) as usize) & (BUCKETS - 1);
    let mut counts = vec![[0u32; BUCKETS]; PASSES as usize];
    for &entry in entries.iter() {
        for (pass, histogram) in (0..PASSES).zip(counts.iter_mut()) {
            histogram[digit(entry, pass)] += 1;
        }
    }
    let (mut from, mut to) = (entries, scratch);
    for (pass, histogram) in (0..PASSES).zip(counts.iter_mut()) {
        if histogram.iter().any(|&n| n as usize == from.len()) {
            continue; // one bucket holds everything: this digit is already in order
        }
        let mut start = 0;
        for n in histogram.iter_mut() {
            start += std::mem::replace(n, start);
        }
        for &entry in from.iter() {
            let slot = &mut histogram[digit(entry, pass)];
            to[*slot as usize] = entry;
            *slot += 1;
        }
        std::mem::swap(&mut from, &mut to);
    }
    from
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
            assert_eq!(radix_sort_high_keys(&mut entries, &mut [0; 5000]), expected);
        }
        assert_eq!(radix_sort_high_keys(&mut [], &mut []), Vec::<u64>::new());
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
