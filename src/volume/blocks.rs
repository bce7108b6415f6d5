//! The GPU layout's emit over rayon's pool (feature `parallel`). Its numbering is stateless
//! (vertex `i` near, `i + N` far), so blocks of silhouette records and of 64-face words are
//! counted first, the counts prefix-summed, and each block written into its own disjoint
//! sub-slice of the output: byte for byte what [`emit`](super::emit) writes on one thread.

use std::ops::Range;

use super::build::{
    canonical_less, cap_triangle, casting_mask, far_cap_len, for_each_casting_face, oriented, side_quad,
};
use super::{Caps, GpuNumbering, IndexSink, VolumeRanges};
use crate::facing::FaceSet;
use crate::mesh::Mesh;
use crate::silhouette::{CastingRule, SilhouetteEdge};

/// What one GPU-layout volume is emitted from.
pub(crate) struct GpuEmit<'a> {
    pub mesh: &'a Mesh,
    pub silhouette: &'a [SilhouetteEdge],
    pub lit: &'a FaceSet,
    pub casting: CastingRule,
    pub caps: Caps,
    pub directional: bool,
    pub compact_far_cap: Option<&'a [[u32; 3]]>,
    pub numbering: GpuNumbering,
}

/// The layout of one emit in `blocks` blocks: which records, words and compact far-cap
/// triangles each block takes, and (in `starts`, after the count) where its indices begin.
struct Layout<'a> {
    job: &'a GpuEmit<'a>,
    blocks: usize,
    edges_per_block: usize,
    words_per_block: usize,
    /// The compact far cap when it is the one used.
    compact: Option<&'a [[u32; 3]]>,
    compact_per_block: usize,
    /// The full far cap (one far triangle per casting face) is written.
    full_far_cap: bool,
    /// Per block boundary `k`, the side indices and the casting faces of blocks `0..k`.
    starts: &'a [[usize; 2]],
}

fn part(k: usize, per_block: usize, len: usize) -> Range<usize> {
    (k * per_block).min(len)..((k + 1) * per_block).min(len)
}

impl GpuEmit<'_> {
    fn per_edge(&self) -> usize {
        if self.directional { 3 } else { 6 }
    }

    /// Block `k`'s side indices and casting faces.
    fn count(&self, edges: Range<usize>, words: Range<usize>) -> [usize; 2] {
        let per_edge = self.per_edge();
        let sides = self.silhouette[edges].iter().map(|e| per_edge * e.multiplicity.unsigned_abs() as usize).sum();
        let faces = if self.caps == Caps::ZFail {
            let (lit_words, faces) = (self.lit.words(), self.mesh.triangles().len());
            words.map(|w| casting_mask(self.lit, self.casting, faces, w, lit_words[w]).count_ones() as usize).sum()
        } else {
            0
        };
        [sides, faces]
    }
}

impl Layout<'_> {
    fn far_start(&self, k: usize) -> usize {
        match self.compact {
            Some(cap) => 3 * (k * self.compact_per_block).min(cap.len()),
            None if self.full_far_cap => 3 * self.starts[k][1],
            None => 0,
        }
    }

    /// Writes blocks `blocks` into `sides`, `far` and `near`, which hold exactly their indices:
    /// split in halves at the middle block's offsets, the halves on two threads.
    fn write(&self, blocks: Range<usize>, sides: &mut [u32], far: &mut [u32], near: &mut [u32]) {
        if blocks.len() == 1 {
            self.write_block(blocks.start, sides, far, near);
            return;
        }
        let (first, mid) = (blocks.start, blocks.start + blocks.len() / 2);
        let (sides_left, sides_right) = sides.split_at_mut(self.starts[mid][0] - self.starts[first][0]);
        let (far_left, far_right) = far.split_at_mut(self.far_start(mid) - self.far_start(first));
        let (near_left, near_right) = near.split_at_mut(3 * (self.starts[mid][1] - self.starts[first][1]));
        rayon::join(
            || self.write(first..mid, sides_left, far_left, near_left),
            || self.write(mid..blocks.end, sides_right, far_right, near_right),
        );
    }

    /// One block, as [`emit`](super::emit) writes its records and faces.
    fn write_block(&self, k: usize, sides: &mut [u32], far: &mut [u32], near: &mut [u32]) {
        let job = self.job;
        let (positions, triangles) = (job.mesh.positions(), job.mesh.triangles());
        let n = job.numbering.vertex_count;
        let mut at = 0;
        for edge in &job.silhouette[part(k, self.edges_per_block, job.silhouette.len())] {
            let [a, b] = oriented(edge);
            let (na, nb, fa, fb) = (a, b, a + n, b + n);
            for _ in 0..edge.multiplicity.unsigned_abs() {
                if job.directional {
                    sides[at..at + 3].copy_from_slice(&[na, nb, fa]);
                    at += 3;
                } else {
                    let less = canonical_less(positions[a as usize], positions[b as usize]);
                    sides[at..at + 6].copy_from_slice(&side_quad(less, (na, fa), (nb, fb)));
                    at += 6;
                }
            }
        }
        if job.caps != Caps::ZFail {
            return;
        }
        if let Some(cap) = self.compact {
            let triangles = &cap[part(k, self.compact_per_block, cap.len())];
            for (slot, t) in far.chunks_exact_mut(3).zip(triangles) {
                slot.copy_from_slice(&t.map(|v| v + n));
            }
        }
        let (mut far_at, mut near_at) = (0, 0);
        let words = part(k, self.words_per_block, job.lit.words().len());
        for_each_casting_face(job.lit, job.casting, triangles, words, |t, back| {
            if self.full_far_cap {
                far[far_at..far_at + 3].copy_from_slice(&cap_triangle(!back, t.map(|v| v + n)));
                far_at += 3;
            }
            near[near_at..near_at + 3].copy_from_slice(&cap_triangle(back, t));
            near_at += 3;
        });
    }
}

/// [`emit`](super::emit) for the GPU layout in `blocks` blocks over rayon's pool, with the same
/// sizing, output and result. `starts` is kept storage for the per-block counts.
pub(crate) fn emit_gpu_in_blocks(
    job: &GpuEmit<'_>,
    blocks: usize,
    starts: &mut Vec<[usize; 2]>,
    indices: &mut impl IndexSink,
) -> Result<(VolumeRanges, bool), usize> {
    use rayon::prelude::*;
    let blocks = blocks.max(1);
    let edges_per_block = job.silhouette.len().div_ceil(blocks).max(1);
    let words = job.lit.words().len();
    let words_per_block = words.div_ceil(blocks).max(1);
    starts.clear();
    starts.resize(blocks + 1, [0, 0]);
    starts[1..].par_iter_mut().enumerate().for_each(|(k, count)| {
        *count = job.count(part(k, edges_per_block, job.silhouette.len()), part(k, words_per_block, words));
    });
    for k in 1..=blocks {
        let [sides, faces] = starts[k - 1];
        starts[k][0] += sides;
        starts[k][1] += faces;
    }
    let [side_len, count] = starts[blocks];
    let zfail = job.caps == Caps::ZFail;
    let (compact, far_len) = far_cap_len(job.compact_far_cap, count, job.caps, job.directional);
    let near_len = 3 * count;
    let total = side_len + far_len + near_len;
    if !indices.reserve(total) {
        return Err(total);
    }
    let compact = compact.filter(|_| zfail && !job.directional);
    let layout = Layout {
        job,
        blocks,
        edges_per_block,
        words_per_block,
        compact,
        compact_per_block: compact.map_or(1, |cap| cap.len().div_ceil(blocks).max(1)),
        full_far_cap: zfail && !job.directional && compact.is_none(),
        starts,
    };
    let out = indices.grow(total);
    let (sides, caps) = out.split_at_mut(side_len);
    let (far, near) = caps.split_at_mut(far_len);
    layout.write(0..layout.blocks, sides, far, near);
    let ranges = VolumeRanges {
        side_indices: side_len as u32,
        far_cap_indices: if zfail { far_len as u32 } else { 0 },
        near_cap_indices: near_len as u32,
    };
    Ok((ranges, compact.is_some()))
}
