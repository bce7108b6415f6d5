//! GPU silhouettes of many slots in one dispatch per pass (issue 19): each *slot* names a light
//! and what to build (its [`GpuSilhouetteOptions`]) for one caster of the bound buffers, and the
//! dispatch's z workgroup id picks the slot, so the face pass, the edge pass and the finishing
//! pass are one dispatch each whatever the number of slots. This is the only GPU-silhouette
//! kernel: [`SilhouettePipelines`] runs a batch of one, [`BatchPipelines::run`] the K lights of
//! one [`GpuCaster`], and [`BatchPipelines::run_set`] any (caster, light, method) slots over a
//! [`GpuCasterSet`].
//!
//! Each slot writes into its own range of one [`BatchVolumeOutput`] buffer: a header of
//! [`HEADER_WORDS`] words, laid out as a [`GpuVolumeOutput`]'s (the five arguments of
//! `draw_indexed_indirect`, the count needed, the overflow and wide-far-edge flags), then room
//! for its indices. Slot `s` is drawn with `draw_indexed_indirect(&output.buffer,
//! output.indirect_offset(s))` over the caster's vertices
//! ([`BatchVolumeOutput::indirect_draw`] for [`ShadowPasses::volume_pass_indirect`]).
//!
//! A slot's volume equals the single-light path's index for index, up to the order in which
//! workgroups append. A slot whose range is too small is flagged in its own header and draws
//! nothing (never a truncated volume); the other slots are not affected.
//!
//! ```
//! use shadow_volume::{Light, ShadowCaster, glam::Vec3, mesh::shapes, verify::compare::Method};
//! use shadow_volume_wgpu::Gpu;
//! use shadow_volume_wgpu::gpu_silhouette::{GpuCaster, GpuSilhouetteOptions};
//! use shadow_volume_wgpu::gpu_silhouette_batch::BatchPipelines;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let Ok(gpu) = Gpu::new() else { return Ok(()) }; // no adapter here: nothing to show
//! let caster = ShadowCaster::new(&shapes::unit_cube());
//! let pipelines = BatchPipelines::new(&gpu)?;
//! let on_gpu = GpuCaster::new(&gpu, &caster)?;
//! let lights = [Light::point(Vec3::new(0.3, 4.0, 0.2))?, Light::directional(Vec3::new(0.2, -1.0, 0.1))?];
//! // One slot per light, each with room for its own indices.
//! let output = pipelines.output(&gpu, &on_gpu, &[1024, 1024])?;
//! pipelines.run(&gpu, &on_gpu, &output, &lights, &GpuSilhouetteOptions::for_method(Method::ZFail))?;
//! // The point light sees the top face's outline: 4 quads, and a near and far cap per casting face.
//! assert_eq!(output.read_status(&gpu, 0)?.index_count, 4 * 6 + 10 * 6);
//! output.read_status(&gpu, 1)?.check()?; // fitted, drawn
//! # Ok(())
//! # }
//! ```
//!
//! [`SilhouettePipelines`]: crate::gpu_silhouette::SilhouettePipelines
//! [`GpuVolumeOutput`]: crate::gpu_silhouette::GpuVolumeOutput
//! [`GpuCasterSet`]: crate::gpu_silhouette_set::GpuCasterSet
//! [`ShadowPasses::volume_pass_indirect`]: crate::passes::ShadowPasses::volume_pass_indirect

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec4};
use shadow_volume::Light;
use shadow_volume::caster::CastingRule;
use shadow_volume::facing::Facing;
use shadow_volume::verify::compare::Method;
use shadow_volume::volume::Caps;

use crate::compute::{compute_bind_group, compute_pipelines, dispatch_items, read_words, submit_validated};
use crate::gpu_silhouette::{
    Geometry, GpuCaster, GpuSilhouetteError, GpuSilhouetteOptions, GpuSilhouetteReadback, HEADER_WORDS, IndexStatus,
    SILHOUETTE_SHADER, storage_limit,
};
use crate::passes::IndirectVolumeDraw;
use crate::{Gpu, GpuError};

/// The most slots (lights, or (caster, light, method) triples) one batch holds: they are a
/// uniform array of this size (12 KiB) in the shader.
pub const MAX_LIGHTS: usize = 256;

/// One slot's light and range (`Slot` in the shader).
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
#[repr(C)]
struct SlotParams {
    light: [f32; 4],
    base: u32,
    capacity: u32,
    casting: u32,
    flags: u32,
    caster: u32,
    scratch_base: u32,
    pad: [u32; 2],
}

/// Where one slot lives in an output, fixed when the output is made.
#[derive(Clone, Copy, Debug)]
struct SlotLayout {
    /// The word of its header.
    base: u32,
    capacity: u32,
    /// Its caster, an index into the geometry's casters.
    caster: u32,
    /// Its facing and multiplicities in the scratch: `face_count + edge_count` words.
    scratch_base: u32,
    face_count: u32,
    edge_count: u32,
}

/// The three compute pipelines of the silhouette shader.
#[derive(Debug)]
pub struct BatchPipelines {
    face_pass: wgpu::ComputePipeline,
    edge_pass: wgpu::ComputePipeline,
    finish: wgpu::ComputePipeline,
}

/// The volumes of K slots in one buffer, each with its own header and index range, and the
/// facing and multiplicities of each slot in a scratch buffer; reused across frames.
#[derive(Debug)]
pub struct BatchVolumeOutput {
    /// Every slot's header and indices: slot `s` starts at word [`base`](Self::base)`(s)`.
    pub buffer: wgpu::Buffer,
    slot_params: wgpu::Buffer,
    scratch: wgpu::Buffer,
    slots: Vec<SlotLayout>,
    /// The caster table of the geometry it was made for: encoding it with another is refused.
    table: wgpu::Buffer,
    /// The invocations of the face and edge passes: the most faces and edge records of any slot's caster.
    face_items: u32,
    edge_items: u32,
    face_bind_group: wgpu::BindGroup,
    edge_bind_group: wgpu::BindGroup,
    finish_bind_group: wgpu::BindGroup,
}

/// The `casting` word of a slot (`CastingRule` as the shader reads it).
fn casting_code(casting: CastingRule) -> u32 {
    match casting {
        CastingRule::BackFaces => 0,
        CastingRule::LitFaces => 1,
        _ => 2,
    }
}

impl BatchPipelines {
    /// Compiles the shader; fails where the device has no compute shaders.
    pub fn new(gpu: &Gpu) -> Result<BatchPipelines, GpuSilhouetteError> {
        let [face_pass, edge_pass, finish] =
            compute_pipelines(gpu, "the silhouette shader", SILHOUETTE_SHADER, ["face_pass", "edge_pass", "finish"])?;
        Ok(BatchPipelines { face_pass, edge_pass, finish })
    }

    /// An output for `caster` with one slot per entry of `capacities`, each with room for that
    /// many indices. Refuses no slots or more than [`MAX_LIGHTS`] (or than a dispatch's z dimension allows)
    /// ([`GpuSilhouetteError::TooManyLights`]) and buffers beyond the device's limits.
    pub fn output(
        &self,
        gpu: &Gpu,
        caster: &GpuCaster,
        capacities: &[u32],
    ) -> Result<BatchVolumeOutput, GpuSilhouetteError> {
        let slots: Vec<(usize, u32)> = capacities.iter().map(|&capacity| (0, capacity)).collect();
        self.slot_output(gpu, caster.geometry(), &slots)
    }

    /// An output over `geometry` with one slot per `(caster, capacity)`.
    pub(crate) fn slot_output(
        &self,
        gpu: &Gpu,
        geometry: Geometry<'_>,
        slots: &[(usize, u32)],
    ) -> Result<BatchVolumeOutput, GpuSilhouetteError> {
        let device = &gpu.device;
        let limit = MAX_LIGHTS.min(device.limits().max_compute_workgroups_per_dimension as usize);
        if slots.is_empty() || slots.len() > limit {
            return Err(GpuSilhouetteError::TooManyLights { lights: slots.len(), limit });
        }
        let mut layouts = Vec::with_capacity(slots.len());
        let (mut words, mut scratch_words) = (0u64, 0u64);
        for &(caster, capacity) in slots {
            let info = geometry
                .casters
                .get(caster)
                .ok_or(GpuSilhouetteError::NoSuchCaster { caster, casters: geometry.casters.len() })?;
            let (face_count, edge_count) = (info.entry.face_count, info.entry.edge_count);
            layouts.push((words, scratch_words, caster as u32, capacity, face_count, edge_count));
            words += u64::from(HEADER_WORDS) + u64::from(capacity);
            scratch_words += u64::from(face_count) + u64::from(edge_count);
        }
        // One word more: the binding must not be empty past the last header.
        let bytes = 4 * (words + 1);
        // Slots' first indices and scratch bases are u32 word offsets.
        for (what, words) in [("batched index", words + 1), ("batched scratch", scratch_words)] {
            if words > u64::from(u32::MAX) {
                return Err(GpuSilhouetteError::BufferTooLarge {
                    what,
                    bytes: 4 * words,
                    limit: 4 * u64::from(u32::MAX),
                });
            }
        }
        storage_limit(gpu, "batched index", bytes)?;
        let scratch_bytes = (4 * scratch_words).max(16);
        storage_limit(gpu, "batched scratch", scratch_bytes)?;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("batched gpu volume indices"),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::INDEX
                | wgpu::BufferUsages::INDIRECT
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let scratch = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("gpu silhouette scratch"),
            size: scratch_bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let slot_params = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("gpu silhouette slots"),
            size: (std::mem::size_of::<SlotParams>() * MAX_LIGHTS) as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind = |pipeline: &wgpu::ComputePipeline, entries: &[(u32, &wgpu::Buffer)]| {
            compute_bind_group(device, "gpu silhouette", pipeline, entries)
        };
        let face_bind_group = bind(
            &self.face_pass,
            &[
                (0, geometry.table),
                (1, geometry.faces),
                (2, geometry.vertices),
                (3, &scratch),
                (4, &buffer),
                (6, &slot_params),
            ],
        );
        let edge_bind_group = bind(
            &self.edge_pass,
            &[
                (0, geometry.table),
                (2, geometry.vertices),
                (3, &scratch),
                (4, &buffer),
                (5, geometry.edges),
                (6, &slot_params),
            ],
        );
        let finish_bind_group = bind(&self.finish, &[(4, &buffer), (6, &slot_params)]);
        let slots: Vec<SlotLayout> = layouts
            .into_iter()
            .map(|(base, scratch_base, caster, capacity, face_count, edge_count)| SlotLayout {
                base: base as u32,
                capacity,
                caster,
                scratch_base: scratch_base as u32,
                face_count,
                edge_count,
            })
            .collect();
        Ok(BatchVolumeOutput {
            buffer,
            slot_params,
            scratch,
            face_items: slots.iter().map(|s| s.face_count).max().unwrap_or(0),
            edge_items: slots.iter().map(|s| s.edge_count).max().unwrap_or(0),
            slots,
            table: geometry.table.clone(),
            face_bind_group,
            edge_bind_group,
            finish_bind_group,
        })
    }

    /// Records the volumes of `lights` (one per slot, in order) into `output` (made for
    /// `caster`) with one dispatch per pass. The lights are written through the queue, so encode
    /// one batch per output per submission. Refuses a light count other than the slot count
    /// ([`GpuSilhouetteError::LightCountMismatch`]), an output made for another caster
    /// ([`GpuSilhouetteError::ForeignOutput`]) and, for any light, what
    /// [`SilhouettePipelines::encode`](crate::gpu_silhouette::SilhouettePipelines::encode)
    /// refuses, before anything is encoded.
    pub fn encode(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        caster: &GpuCaster,
        output: &BatchVolumeOutput,
        lights: &[Light],
        options: &GpuSilhouetteOptions,
    ) -> Result<(), GpuSilhouetteError> {
        let runs = lights.iter().map(|light| (light, options));
        self.record(gpu, encoder, caster.geometry(), output, runs, None)
    }

    /// [`encode`](Self::encode) and submit.
    pub fn run(
        &self,
        gpu: &Gpu,
        caster: &GpuCaster,
        output: &BatchVolumeOutput,
        lights: &[Light],
        options: &GpuSilhouetteOptions,
    ) -> Result<(), GpuSilhouetteError> {
        submit_validated(gpu, |encoder| self.encode(gpu, encoder, caster, output, lights, options))
    }

    /// Records one run per slot of `output` (made over `geometry`) in a compute pass of its own:
    /// each slot's light and options.
    pub(crate) fn record<'r>(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        geometry: Geometry<'_>,
        output: &BatchVolumeOutput,
        runs: impl ExactSizeIterator<Item = (&'r Light, &'r GpuSilhouetteOptions)>,
        timestamp_writes: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) -> Result<(), GpuSilhouetteError> {
        self.prepare(gpu, encoder, geometry, output, runs)?;
        let mut pass = encoder
            .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("gpu silhouette"), timestamp_writes });
        self.dispatch(&mut pass, output);
        Ok(())
    }

    /// What [`record`](Self::record) does before its compute pass: the refusals, the slots'
    /// uniforms (through the queue) and the headers' clearing (in `encoder`).
    pub(crate) fn prepare<'r>(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        geometry: Geometry<'_>,
        output: &BatchVolumeOutput,
        runs: impl ExactSizeIterator<Item = (&'r Light, &'r GpuSilhouetteOptions)>,
    ) -> Result<(), GpuSilhouetteError> {
        if runs.len() != output.slots.len() {
            return Err(GpuSilhouetteError::LightCountMismatch { lights: runs.len(), slots: output.slots.len() });
        }
        if output.table != *geometry.table {
            return Err(GpuSilhouetteError::ForeignOutput);
        }
        let mut params = Vec::with_capacity(output.slots.len());
        for (slot, (light, options)) in output.slots.iter().zip(runs) {
            let caster = &geometry.casters[slot.caster as usize];
            let casting = options.casting.resolve(caster.closed);
            if casting != CastingRule::TwoSided && !caster.closed {
                return Err(GpuSilhouetteError::NotClosed(caster.counts));
            }
            if caster.extrusion_may_overflow(light) {
                return Err(GpuSilhouetteError::ExtrusionOverflow);
            }
            params.push(SlotParams {
                light: caster.scaled_light(light),
                base: slot.base,
                capacity: slot.capacity,
                casting: casting_code(casting),
                flags: u32::from(options.caps == Caps::ZFail)
                    | (u32::from(light.is_directional()) << 1)
                    | (u32::from(caster.relative_planes) << 2),
                caster: slot.caster,
                scratch_base: slot.scratch_base,
                pad: [0; 2],
            });
        }
        gpu.queue.write_buffer(&output.slot_params, 0, bytemuck::cast_slice(&params));
        for slot in &output.slots {
            encoder.clear_buffer(&output.buffer, 4 * u64::from(slot.base), Some(4 * u64::from(HEADER_WORDS)));
        }
        Ok(())
    }

    /// The face, edge and finishing dispatches of every slot of `output` (prepared), in order.
    pub(crate) fn dispatch(&self, pass: &mut wgpu::ComputePass<'_>, output: &BatchVolumeOutput) {
        let k = output.slots.len() as u32;
        dispatch_items(pass, &self.face_pass, &output.face_bind_group, output.face_items, k);
        dispatch_items(pass, &self.edge_pass, &output.edge_bind_group, output.edge_items, k);
        dispatch_items(pass, &self.finish, &output.finish_bind_group, 1, k);
    }
}

impl BatchVolumeOutput {
    /// Slots, one per light.
    pub fn slot_count(&self) -> usize {
        self.slots.len()
    }

    /// The word where `slot`'s header starts (its indices follow the header).
    ///
    /// # Panics
    /// If `slot` is not below [`slot_count`](Self::slot_count).
    pub fn base(&self, slot: usize) -> u32 {
        self.slots[slot].base
    }

    /// Room for `slot`'s indices.
    ///
    /// # Panics
    /// If `slot` is not below [`slot_count`](Self::slot_count).
    pub fn capacity(&self, slot: usize) -> u32 {
        self.slots[slot].capacity
    }

    /// The byte offset of `slot`'s `draw_indexed_indirect` arguments in [`buffer`](Self::buffer)
    /// (their first index is absolute, so bind the whole buffer as the index buffer).
    ///
    /// # Panics
    /// If `slot` is not below [`slot_count`](Self::slot_count).
    pub fn indirect_offset(&self, slot: usize) -> u64 {
        4 * u64::from(self.slots[slot].base)
    }

    /// `slot`'s volume over `caster`'s vertices, for
    /// [`ShadowPasses::volume_pass_indirect`](crate::passes::ShadowPasses::volume_pass_indirect).
    ///
    /// # Panics
    /// If `slot` is not below [`slot_count`](Self::slot_count).
    pub fn indirect_draw<'a>(
        &'a self,
        caster: &'a GpuCaster,
        slot: usize,
        method: Method,
        model_view_projection: Mat4,
        light: Vec4,
    ) -> IndirectVolumeDraw<'a> {
        self.draw_over(&caster.vertices, slot, method, model_view_projection, light)
    }

    pub(crate) fn draw_over<'a>(
        &'a self,
        vertices: &'a wgpu::Buffer,
        slot: usize,
        method: Method,
        model_view_projection: Mat4,
        light: Vec4,
    ) -> IndirectVolumeDraw<'a> {
        IndirectVolumeDraw {
            vertices,
            indices: &self.buffer,
            indirect: &self.buffer,
            indirect_offset: self.indirect_offset(slot),
            method,
            mirrored: false,
            scissor: None,
            model_view_projection,
            light,
        }
    }

    pub(crate) fn slot(&self, slot: usize) -> Result<usize, GpuSilhouetteError> {
        if slot < self.slots.len() {
            Ok(slot)
        } else {
            Err(GpuSilhouetteError::NoSuchSlot { slot, slots: self.slots.len() })
        }
    }

    /// `slot`'s whole header as the GPU left it (the five indirect arguments, the count needed,
    /// the overflow and the wide-far-edge flags); [`GpuSilhouetteError::NoSuchSlot`] past the slots.
    pub fn read_header(&self, gpu: &Gpu, slot: usize) -> Result<[u32; HEADER_WORDS as usize], GpuSilhouetteError> {
        Ok(self.header(gpu, self.slot(slot)?)?)
    }

    fn header(&self, gpu: &Gpu, slot: usize) -> Result<[u32; HEADER_WORDS as usize], GpuError> {
        let words = read_words(gpu, &self.buffer, u64::from(self.slots[slot].base), u64::from(HEADER_WORDS))?;
        let mut header = [0; HEADER_WORDS as usize];
        header.copy_from_slice(&words);
        Ok(header)
    }

    /// `slot`'s status, as [`GpuVolumeOutput::read_status`](crate::gpu_silhouette::GpuVolumeOutput::read_status).
    pub fn read_status(&self, gpu: &Gpu, slot: usize) -> Result<IndexStatus, GpuSilhouetteError> {
        Ok(self.status(gpu, self.slot(slot)?)?)
    }

    pub(crate) fn status(&self, gpu: &Gpu, slot: usize) -> Result<IndexStatus, GpuError> {
        let header = self.header(gpu, slot)?;
        Ok(IndexStatus {
            needed: header[5],
            capacity: self.slots[slot].capacity,
            overflowed: header[6] != 0,
            index_count: header[0],
            wide_far_edges: header[7] != 0,
        })
    }

    /// The indices `slot`'s indirect draw draws (none on overflow), in no fixed order.
    pub fn read_indices(&self, gpu: &Gpu, slot: usize) -> Result<Vec<u32>, GpuSilhouetteError> {
        let slot = self.slot(slot)?;
        let status = self.status(gpu, slot)?;
        Ok(self.indices(gpu, slot, &status)?)
    }

    fn indices(&self, gpu: &Gpu, slot: usize, status: &IndexStatus) -> Result<Vec<u32>, GpuError> {
        let first = u64::from(self.slots[slot].base) + u64::from(HEADER_WORDS);
        read_words(gpu, &self.buffer, first, u64::from(status.index_count))
    }

    /// Everything `slot` left: its status, each face's facing and each edge record's
    /// multiplicity (of the slot's caster, in its order), and the drawn indices.
    pub fn read_back(&self, gpu: &Gpu, slot: usize) -> Result<GpuSilhouetteReadback, GpuSilhouetteError> {
        Ok(self.readback(gpu, self.slot(slot)?)?)
    }

    pub(crate) fn readback(&self, gpu: &Gpu, slot: usize) -> Result<GpuSilhouetteReadback, GpuError> {
        let status = self.status(gpu, slot)?;
        let layout = self.slots[slot];
        let words = u64::from(layout.face_count) + u64::from(layout.edge_count);
        let scratch = read_words(gpu, &self.scratch, u64::from(layout.scratch_base), words)?;
        let (facing, multiplicities) = scratch.split_at(layout.face_count as usize);
        let facing = facing
            .iter()
            .map(|&code| match code {
                0 => Facing::Back,
                1 => Facing::Lit,
                _ => Facing::InPlane,
            })
            .collect();
        let multiplicities = multiplicities.iter().map(|&m| m as i32).collect();
        let indices = self.indices(gpu, slot, &status)?;
        Ok(GpuSilhouetteReadback { status, facing, multiplicities, indices })
    }
}
