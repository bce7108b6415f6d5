//! Several casters in one GPU-silhouette dispatch (issue 19, "many lights × casters in one
//! dispatch"): a [`GpuCasterSet`] concatenates the faces, edge records and 2N-vertex layouts of
//! several [`GpuCaster`]s (copied on the GPU, so skinned casters can join and be refreshed every
//! frame) with each caster's offsets in a uniform table, and a batch output names per slot a
//! caster, and per run a light and a method. Every slot of every caster is then one dispatch per
//! pass ([`BatchPipelines::run_set`]). The bound storage buffers stay four per stage, as for one
//! caster.
//!
//! The indices a slot writes are absolute in the set's vertex buffer ([`GpuCasterSet::vertices`]):
//! caster `c`'s local index `i` is written as `i + vertex_offset(c)`, so every slot draws over the
//! one vertex buffer with base vertex 0 ([`GpuCasterSet::indirect_draw`]). A slot's volume is the
//! single run's of its caster shifted by that offset; its facing and multiplicities are its
//! caster's, in its order.
//!
//! The dispatch covers the largest caster of the output's slots, so a set that mixes a large
//! caster with many small ones leaves idle workgroups for the small ones' slots.
//!
//! ```
//! use shadow_volume::{Light, ShadowCaster, glam::Vec3, mesh::shapes, verify::compare::Method};
//! use shadow_volume_wgpu::Gpu;
//! use shadow_volume_wgpu::gpu_silhouette::{GpuCaster, GpuSilhouetteOptions};
//! use shadow_volume_wgpu::gpu_silhouette_batch::BatchPipelines;
//! use shadow_volume_wgpu::gpu_silhouette_set::{GpuCasterSet, SetSlot, SlotRun};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let Ok(gpu) = Gpu::new() else { return Ok(()) }; // no adapter here: nothing to show
//! let pipelines = BatchPipelines::new(&gpu)?;
//! let cube = GpuCaster::new(&gpu, &ShadowCaster::new(&shapes::unit_cube()))?;
//! let sphere = GpuCaster::new(&gpu, &ShadowCaster::new(&shapes::icosphere(Vec3::ZERO, 0.5, 2)))?;
//! let set = GpuCasterSet::new(&gpu, &[&cube, &sphere])?; // once
//! // Slots: the cube twice, the sphere once.
//! let slots = [SetSlot { caster: 0, capacity: 1024 }, SetSlot { caster: 0, capacity: 1024 }, SetSlot { caster: 1, capacity: 4096 }];
//! let output = pipelines.set_output(&gpu, &set, &slots)?;
//! let above = Light::point(Vec3::new(0.3, 4.0, 0.2))?;
//! let sun = Light::directional(Vec3::new(0.2, -1.0, 0.1))?;
//! let (z_fail, z_pass) = (GpuSilhouetteOptions::for_method(Method::ZFail), GpuSilhouetteOptions::for_method(Method::ZPass));
//! let runs = [
//!     SlotRun { light: above, options: z_fail },
//!     SlotRun { light: sun, options: z_pass },
//!     SlotRun { light: above, options: z_fail },
//! ];
//! pipelines.run_set(&gpu, &set, &output, &runs)?;
//! // The cube under the point light: the top face's outline, 4 quads, and a near and far cap per casting face.
//! assert_eq!(output.read_status(&gpu, 0)?.index_count, 4 * 6 + 10 * 6);
//! // The sphere's indices lie in its own part of the set's vertex buffer.
//! let offset = set.vertex_offset(1)?;
//! assert!(output.read_indices(&gpu, 2)?.iter().all(|&i| i >= offset));
//! # Ok(())
//! # }
//! ```

use glam::{Mat4, Vec4};
use shadow_volume::Light;
use shadow_volume::verify::compare::Method;

use crate::Gpu;
use crate::compute::submit_validated;
use crate::gpu_silhouette::{
    CasterEntry, CasterInfo, FaceRecord, Fill, Geometry, GpuCaster, GpuSilhouetteError, GpuSilhouetteOptions,
    upload_geometry,
};
use crate::gpu_silhouette_batch::{BatchPipelines, BatchVolumeOutput};
use crate::passes::IndirectVolumeDraw;

/// The most casters one set holds: their offsets are a uniform array of this size (8 KiB).
pub const MAX_CASTERS: usize = 256;

/// Bytes of one vertex, face record and edge record in the bound buffers.
const VERTEX_BYTES: u64 = 16;
const FACE_BYTES: u64 = std::mem::size_of::<FaceRecord>() as u64;
const EDGE_BYTES: u64 = 16;

/// Several casters' buffers concatenated for one dispatch, with each caster's offsets.
#[derive(Debug)]
pub struct GpuCasterSet {
    /// Every caster's 2N-vertex layout, one after another (caster `c`'s from
    /// [`vertex_offset`](Self::vertex_offset)`(c)`): the vertex buffer of every slot's draw.
    pub vertices: wgpu::Buffer,
    pub(crate) faces: wgpu::Buffer,
    edges: wgpu::Buffer,
    pub(crate) table: wgpu::Buffer,
    casters: Vec<CasterInfo>,
}

/// One slot of a set's output: which caster, and room for how many indices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SetSlot {
    /// An index into the set's casters.
    pub caster: usize,
    pub capacity: u32,
}

/// One slot's run: the light (in its caster's object space) and what to build.
#[derive(Clone, Copy, Debug)]
pub struct SlotRun {
    pub light: Light,
    pub options: GpuSilhouetteOptions,
}

impl GpuCasterSet {
    /// Concatenates `casters` (copied on the GPU; a skinned caster's current pose, see
    /// [`refresh`](Self::refresh)). Refuses no casters or more than [`MAX_CASTERS`]
    /// ([`GpuSilhouetteError::TooManyCasters`]), more vertices than u32 indices reach, and
    /// buffers beyond the device's limits.
    pub fn new(gpu: &Gpu, casters: &[&GpuCaster]) -> Result<GpuCasterSet, GpuSilhouetteError> {
        if casters.is_empty() || casters.len() > MAX_CASTERS {
            return Err(GpuSilhouetteError::TooManyCasters { casters: casters.len(), limit: MAX_CASTERS });
        }
        let (mut faces, mut edges, mut vertices) = (0u64, 0u64, 0u64);
        let mut infos = Vec::with_capacity(casters.len());
        for caster in casters {
            let entry = caster.info.entry;
            let mut info = caster.info.clone();
            info.entry = CasterEntry {
                face_offset: faces as u32,
                edge_offset: edges as u32,
                vertex_offset: vertices as u32,
                ..entry
            };
            infos.push(info);
            faces += u64::from(entry.face_count);
            edges += u64::from(entry.edge_count);
            vertices += 2 * u64::from(entry.vertex_count);
            // Absolute indices, and the record offsets, are u32.
            if vertices + 1 > u64::from(u32::MAX) || faces > u64::from(u32::MAX) || edges > u64::from(u32::MAX) {
                return Err(GpuSilhouetteError::TooManyVertices(vertices as usize));
            }
        }
        let table: Vec<CasterEntry> = infos.iter().map(|info| info.entry).collect();
        // Buffers of the concatenated sizes, filled by copies from each caster.
        let fills =
            [Fill::Zeroed(vertices * VERTEX_BYTES), Fill::Zeroed(faces * FACE_BYTES), Fill::Zeroed(edges * EDGE_BYTES)];
        let [vertex_buffer, face_buffer, edge_buffer, table_buffer] = upload_geometry(gpu, fills, &table)?;
        let set = GpuCasterSet {
            vertices: vertex_buffer,
            faces: face_buffer,
            edges: edge_buffer,
            table: table_buffer,
            casters: infos,
        };
        submit_validated(gpu, |encoder| {
            for (index, caster) in casters.iter().enumerate() {
                set.copy(encoder, index, caster, true);
            }
            Ok::<(), GpuSilhouetteError>(())
        })?;
        Ok(set)
    }

    /// Copies `caster`'s vertices and faces (and its edge records when `edges`) into its part.
    fn copy(&self, encoder: &mut wgpu::CommandEncoder, index: usize, caster: &GpuCaster, edges: bool) {
        let entry = self.casters[index].entry;
        let mut copies = vec![
            (
                &caster.vertices,
                &self.vertices,
                u64::from(entry.vertex_offset) * VERTEX_BYTES,
                2 * u64::from(entry.vertex_count) * VERTEX_BYTES,
            ),
            (
                &caster.faces,
                &self.faces,
                u64::from(entry.face_offset) * FACE_BYTES,
                u64::from(entry.face_count) * FACE_BYTES,
            ),
        ];
        if edges {
            copies.push((
                &caster.edges,
                &self.edges,
                u64::from(entry.edge_offset) * EDGE_BYTES,
                u64::from(entry.edge_count) * EDGE_BYTES,
            ));
        }
        for (from, to, offset, bytes) in copies {
            if bytes > 0 {
                encoder.copy_buffer_to_buffer(from, 0, to, offset, bytes);
            }
        }
    }

    /// Records copying `caster`'s current vertices and face planes into caster `index` of the
    /// set: for a skinned caster, encode it after the frame's skinning pass and before the
    /// set's silhouette passes. Refuses an index past the casters
    /// ([`GpuSilhouetteError::NoSuchCaster`]) and a caster whose counts or plane rule differ
    /// from the one the set holds there ([`GpuSilhouetteError::MismatchedCaster`]).
    pub fn refresh(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        index: usize,
        caster: &GpuCaster,
    ) -> Result<(), GpuSilhouetteError> {
        self.matching(index, caster)?;
        self.copy(encoder, index, caster, false);
        Ok(())
    }

    /// Caster `index`'s part of the set, if `caster` has its counts and plane rule.
    pub(crate) fn matching(&self, index: usize, caster: &GpuCaster) -> Result<&CasterInfo, GpuSilhouetteError> {
        let held = self.info(index)?;
        let given = &caster.info;
        let same = |e: &CasterEntry| (e.face_count, e.edge_count, e.vertex_count, e.manifold_end, e.inconsistent_end);
        if same(&held.entry) != same(&given.entry) || held.relative_planes != given.relative_planes {
            return Err(GpuSilhouetteError::MismatchedCaster { caster: index });
        }
        Ok(held)
    }

    fn info(&self, caster: usize) -> Result<&CasterInfo, GpuSilhouetteError> {
        self.casters.get(caster).ok_or(GpuSilhouetteError::NoSuchCaster { caster, casters: self.casters.len() })
    }

    pub fn caster_count(&self) -> usize {
        self.casters.len()
    }

    /// Where caster `caster`'s 2N vertices start in [`vertices`](Self::vertices): its slots'
    /// indices are its local ones plus this.
    pub fn vertex_offset(&self, caster: usize) -> Result<u32, GpuSilhouetteError> {
        Ok(self.info(caster)?.entry.vertex_offset)
    }

    /// [`GpuCaster::max_indices`] of caster `caster`: a slot of that capacity never overflows.
    pub fn max_indices(&self, caster: usize) -> Result<u64, GpuSilhouetteError> {
        Ok(self.info(caster)?.max_indices())
    }

    /// Slot `slot` of `output` (made for this set) over the set's vertices, for
    /// [`ShadowPasses::volume_pass_indirect`](crate::passes::ShadowPasses::volume_pass_indirect),
    /// with the model-view-projection and the light of that slot's caster.
    pub fn indirect_draw<'a>(
        &'a self,
        output: &'a BatchVolumeOutput,
        slot: usize,
        method: Method,
        model_view_projection: Mat4,
        light: Vec4,
    ) -> Result<IndirectVolumeDraw<'a>, GpuSilhouetteError> {
        let slot = output.slot(slot)?;
        Ok(output.draw_over(&self.vertices, slot, method, model_view_projection, light))
    }

    pub(crate) fn geometry(&self) -> Geometry<'_> {
        Geometry {
            vertices: &self.vertices,
            faces: &self.faces,
            edges: &self.edges,
            table: &self.table,
            casters: &self.casters,
        }
    }
}

impl BatchPipelines {
    /// An output over `set` with one slot per entry of `slots`. Refuses a caster index past the
    /// set's ([`GpuSilhouetteError::NoSuchCaster`]), no slots or more than
    /// [`MAX_LIGHTS`](crate::gpu_silhouette_batch::MAX_LIGHTS) ([`GpuSilhouetteError::TooManyLights`]),
    /// and buffers beyond the device's limits.
    pub fn set_output(
        &self,
        gpu: &Gpu,
        set: &GpuCasterSet,
        slots: &[SetSlot],
    ) -> Result<BatchVolumeOutput, GpuSilhouetteError> {
        let slots: Vec<(usize, u32)> = slots.iter().map(|s| (s.caster, s.capacity)).collect();
        self.slot_output(gpu, set.geometry(), &slots)
    }

    /// Records one run per slot of `output` (made for `set`) with one dispatch per pass, as
    /// [`encode`](Self::encode) does for one caster's lights, with its refusals.
    pub fn encode_set(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        set: &GpuCasterSet,
        output: &BatchVolumeOutput,
        runs: &[SlotRun],
    ) -> Result<(), GpuSilhouetteError> {
        self.record(gpu, encoder, set.geometry(), output, runs.iter().map(|r| (&r.light, &r.options)), None)
    }

    /// [`encode_set`](Self::encode_set) and submit.
    pub fn run_set(
        &self,
        gpu: &Gpu,
        set: &GpuCasterSet,
        output: &BatchVolumeOutput,
        runs: &[SlotRun],
    ) -> Result<(), GpuSilhouetteError> {
        submit_validated(gpu, |encoder| self.encode_set(gpu, encoder, set, output, runs))
    }
}
