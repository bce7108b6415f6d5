//! One light over several threads (feature `parallel`): the faces decided in blocks of whole
//! 64-face words, each block into a [`FaceSet`] of its own and merged word by word, then the
//! clusters' interior edge records scanned in blocks of whole clusters and concatenated in
//! block order, the border last. The GPU layout's indices are written in blocks too (see
//! [`emit_gpu_in_blocks`]).
//! Every face and record is decided by the same rule as on one thread, so the output is
//! byte-identical.

use rayon::prelude::*;

use crate::facing::{FacePlanes, FaceSet, RangeCull};
use crate::light::Light;
use crate::mesh::Mesh;
use crate::silhouette::clusters::ClusteredEdges;
use crate::silhouette::{CastingRule, LocalFaces, SilhouetteEdge};
use crate::volume::{GpuEmit, IndexSink, VolumeRanges, emit_gpu_in_blocks};

/// Below this many faces one thread is as fast: the facing and scan of 200k faces take about
/// 0.3 ms on one thread, where rayon's fork and join and the merge cost tens of microseconds.
pub(super) const PARALLEL_MIN_FACES: usize = 200_000;

/// The GPU layout's emit takes this many blocks per thread, so that a thread whose blocks hold
/// few casting faces steals another's (casting faces cluster in index order).
const EMIT_BLOCKS_PER_THREAD: usize = 4;

/// Per-thread storage of the parallel path, kept in [`VolumeScratch`](super::VolumeScratch).
#[derive(Clone, Debug, Default)]
pub(super) struct ParallelScratch {
    pub enabled: bool,
    blocks: Vec<Block>,
    emit_starts: Vec<[usize; 2]>,
    /// GPU-layout builds whose indices were written over several threads.
    block_emits: u64,
}

#[derive(Clone, Debug, Default)]
struct Block {
    lit: FaceSet,
    silhouette: Vec<SilhouetteEdge>,
    fallbacks: usize,
}

impl ParallelScratch {
    /// The cost model: several threads only when asked, when the pool has more than one
    /// thread, and for meshes large enough to pay for the fork and the merge.
    pub fn pays(&self, faces: usize) -> bool {
        self.enabled && faces >= PARALLEL_MIN_FACES && rayon::current_num_threads() > 1
    }

    /// The GPU layout's emit in blocks over the current pool.
    pub fn emit_gpu(&mut self, job: &GpuEmit<'_>, sink: &mut impl IndexSink) -> Result<(VolumeRanges, bool), usize> {
        self.block_emits += 1;
        emit_gpu_in_blocks(
            job,
            EMIT_BLOCKS_PER_THREAD * rayon::current_num_threads().max(1),
            &mut self.emit_starts,
            sink,
        )
    }

    /// Linear facing with the range cull, then the linear silhouette scan, as
    /// `classify_linear` and `scan_linear` do on one thread. Returns the faces left to the
    /// per-face rule, and when `timed` the instant the facing was done.
    #[allow(clippy::too_many_arguments)]
    pub fn classify_and_scan(
        &mut self,
        planes: &FacePlanes,
        edges: &ClusteredEdges,
        local: &LocalFaces,
        mesh: &Mesh,
        light: &Light,
        cull: Option<RangeCull>,
        casting: CastingRule,
        lit: &mut FaceSet,
        out: &mut Vec<SilhouetteEdge>,
        timed: bool,
    ) -> (usize, Option<std::time::Instant>) {
        let faces = mesh.triangles().len();
        let threads = rayon::current_num_threads().max(1);
        self.blocks.resize_with(threads, Block::default);
        let words = faces.div_ceil(64);
        let words_per_block = words.div_ceil(threads).max(1);
        let word_range = |k: usize| (k * words_per_block).min(words)..((k + 1) * words_per_block).min(words);
        self.blocks.par_iter_mut().enumerate().for_each(|(k, block)| {
            let w = word_range(k);
            let face_range = (w.start * 64)..(w.end * 64).min(faces);
            block.fallbacks =
                if face_range.is_empty() { 0 } else { planes.classify_range(mesh, light, face_range, &mut block.lit) };
        });
        lit.resize(faces);
        let mut fallbacks = 0;
        for (k, block) in self.blocks.iter().enumerate() {
            let w = word_range(k);
            if !w.is_empty() {
                lit.copy_words_from(&block.lit, w);
            }
            fallbacks += block.fallbacks;
        }
        edges.cull_linear(mesh, cull, lit);
        let facing_done = timed.then(std::time::Instant::now);

        // Blocks of whole clusters, each scanned as the one-thread scan scans it.
        let clusters = edges.cluster_count();
        let clusters_per_block = clusters.div_ceil(threads).max(1);
        let cluster_range =
            |k: usize| (k * clusters_per_block).min(clusters)..((k + 1) * clusters_per_block).min(clusters);
        let lit = &*lit;
        self.blocks.par_iter_mut().enumerate().for_each(|(k, block)| {
            block.silhouette.clear();
            local.scan(edges, cluster_range(k), lit, casting, &mut block.silhouette);
        });
        out.clear();
        out.reserve(self.blocks.iter().map(|b| b.silhouette.len()).sum());
        for block in &self.blocks {
            out.extend_from_slice(&block.silhouette);
        }
        edges.scan_linear_border(lit, casting, out);
        (fallbacks, facing_done)
    }
}

impl super::VolumeScratch {
    /// How many GPU-layout builds ([`build_indices`](super::ShadowCaster::build_indices)) with
    /// this scratch wrote their indices over several threads, as the cost model chose: the
    /// linear path on a parallel scratch, a pool of more than one thread and a mesh of at least
    /// 200k faces.
    ///
    /// ```
    /// use shadow_volume::{Light, ShadowCaster, VolumeOptions, VolumeScratch, glam::Vec3, mesh::shapes};
    /// use shadow_volume::volume::VolumeIndexBuffer;
    ///
    /// let caster = ShadowCaster::new(&shapes::unit_cube());
    /// let light = Light::point(Vec3::new(0.3, 4.0, 0.2))?;
    /// let mut scratch = VolumeScratch::parallel();
    /// caster.build_indices(&light, &VolumeOptions::zfail(), &mut scratch, &mut VolumeIndexBuffer::new())?;
    /// assert_eq!(scratch.parallel_index_builds(), 0); // 12 faces: one thread is faster
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn parallel_index_builds(&self) -> u64 {
        self.parallel.block_emits
    }
}
