//! Skinned casters in GPU silhouettes (issue 19, item 2): once per frame, a compute pass skins
//! the caster's 2N base vertices with the joints and weights of `shadow_volume::pose::gpu` and
//! the frame's joint matrices, with the CPU's formula (`Skin::apply`: the blended matrix
//! `Σ w·M` over every influence of every set, in order, then times the position; the WGSL is
//! `SKINNING_WGSL`'s), and recomputes every face's plane and band products in f32 from the
//! skinned positions. The silhouette dispatches of every light then run over those buffers as
//! for a rigid caster, and the volume is drawn over the skinned vertex buffer, whose first N
//! vertices are the posed caster for the engine's own depth pre-pass and lighting.
//!
//! The skinning runs in the same compute pass as the silhouettes, its two dispatches first:
//! [`SkinningPipelines::encode_with_silhouette`] for one light,
//! [`encode_with_batch`](SkinningPipelines::encode_with_batch) for a batch of lights, and
//! [`encode_with_set`](SkinningPipelines::encode_with_set) for a [`GpuCasterSet`] beside other
//! casters, where each skinned member ([`SkinnedGpuCaster::set_member`]) skins straight into
//! its part of the set. Or in a pass of its own ([`SkinningPipelines::encode`]) before the
//! silhouette passes ([`SilhouettePipelines::encode`] with [`SkinnedGpuCaster::caster`], a batch
//! as for any [`GpuCaster`], and for a set [`GpuCasterSet::refresh`] after the skinning pass):
//! the same volumes.
//!
//! # The facing rule on the GPU, and how far it is from the CPU's
//!
//! The CPU's f64 planes are not available per frame, so the GPU evaluates the crate's rule
//! itself, in f32, on its skinned positions: `n = (b − a) × (c − a)`,
//! `D = n·(L.xyz − a·L.w)`, `S = max over the corners of |L − v·L.w|·|e₁(v)|·|e₂(v)|`, lit when
//! `D > β·S`, back when `D < −β·S`, else in-plane (`β = 2⁻¹⁸`). Against that rule in exact
//! arithmetic on the same positions, f32 rounding moves `D` by at most about
//! `16·2⁻²⁴·|n|·(|L.xyz| + |L.w|·|a|)`, far less than the band for a light a caster's size
//! away (`tests/skinned_silhouette.rs` checks that every disagreement is within this of the
//! band's edge). Against `ShadowCaster::classify` on the CPU-skinned positions, the positions
//! themselves also differ by the skinning's f32 rounding (fused multiply-adds); a face's bits
//! can then differ where `D/S` is within both of the band's edge, and nowhere else. Whatever
//! the bits, each face's facing is decided once and every edge reads it, so the volume is
//! closed.
//!
//! The light is scaled by the rest pose's reach (see [`GpuCaster`]): poses that move the caster
//! far from its rest pose lose nothing but the guarantee against f32 overflow for lights and
//! casters beyond `2⁶⁰` or so.
//!
//! ```
//! use shadow_volume::caster::DeformingCaster;
//! use shadow_volume::glam::{Mat4, Vec3};
//! use shadow_volume::mesh::{shapes, weld::Weld};
//! use shadow_volume::pose::{InfluenceSet, JointMatrices, Skin};
//! use shadow_volume::{Light, verify::compare::Method};
//! use shadow_volume_wgpu::Gpu;
//! use shadow_volume_wgpu::gpu_silhouette::{GpuSilhouetteOptions, SilhouettePipelines};
//! use shadow_volume_wgpu::skinned_silhouette::{FrameSkinning, SkinnedGpuCaster, SkinningPipelines};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let Ok(gpu) = Gpu::new() else { return Ok(()) }; // no adapter here: nothing to show
//! let rest = shapes::unwelded(&shapes::unit_cube());
//! let count = rest.positions().len();
//! let skin = Skin::new(count, vec![Mat4::IDENTITY], vec![InfluenceSet { joints: vec![[0; 4]; count], weights: vec![[1.0, 0.0, 0.0, 0.0]; count] }])?;
//! let caster = DeformingCaster::new(&rest, Weld::Exact)?;
//! let (skinning, silhouettes) = (SkinningPipelines::new(&gpu)?, SilhouettePipelines::new(&gpu)?);
//! let skinned = SkinnedGpuCaster::new(&gpu, &skinning, &caster, rest.positions(), &skin)?; // once
//! let output = silhouettes.output(&gpu, skinned.caster(), 1024)?; // once per light
//!
//! // Every frame: the joint matrices, then the skinning and the light's silhouette in one compute pass.
//! let (mut matrices, mut rows) = (JointMatrices::new(), Vec::new());
//! skin.update_joint_matrices(&[Mat4::from_translation(Vec3::X)], &mut matrices)?;
//! matrices.write_gpu(&mut rows);
//! let light = Light::point(Vec3::new(1.3, 4.0, 0.2))?;
//! let frame = FrameSkinning { caster: &skinned, joint_matrices: &rows };
//! let options = GpuSilhouetteOptions::for_method(Method::ZFail);
//! let mut encoder = gpu.device.create_command_encoder(&Default::default());
//! skinning.encode_with_silhouette(&gpu, &mut encoder, frame, &silhouettes, &output, &light, &options)?;
//! gpu.queue.submit([encoder.finish()]);
//! // The top face's outline: 4 quads of 6 indices; 10 casting faces, near and far cap each.
//! assert_eq!(output.read_status(&gpu)?.index_count, 4 * 6 + 10 * 6);
//! # Ok(())
//! # }
//! ```

use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use shadow_volume::caster::DeformingCaster;
use shadow_volume::pose::gpu::{GpuInfluences, GpuJointMatrix, SKINNING_WGSL, write_base_extrusion_vertices};
use shadow_volume::pose::{PoseError, Skin};
use shadow_volume::volume::HVertex;
use wgpu::util::DeviceExt;

use shadow_volume::Light;

use crate::compute::{compute_bind_group, compute_pipelines, dispatch_items, read_buffer, submit_validated};
use crate::gpu_silhouette::{
    CasterEntry, Geometry, GpuCaster, GpuSilhouetteError, GpuSilhouetteOptions, GpuVolumeOutput, SilhouettePipelines,
    storage_limit,
};
use crate::gpu_silhouette_batch::{BatchPipelines, BatchVolumeOutput};
use crate::gpu_silhouette_set::{GpuCasterSet, SlotRun};
use crate::{Gpu, GpuError};

/// The skinning and plane passes, after `SKINNING_WGSL`.
pub const SKINNED_SILHOUETTE_SHADER: &str = include_str!("skinned_silhouette.wgsl");

/// The whole WGSL module of [`SkinningPipelines`].
pub fn skinned_silhouette_shader_source() -> String {
    format!("{SKINNING_WGSL}\n{SKINNED_SILHOUETTE_SHADER}")
}

/// Why a skinned caster cannot be uploaded or posed.
#[derive(Debug)]
#[non_exhaustive]
pub enum SkinnedSilhouetteError {
    /// The skin or the base positions do not fit the caster (`PoseError::WrongLength`).
    Pose(PoseError),
    /// A frame's joint matrices are not one per joint of the skin.
    JointCount { expected: usize, got: usize },
    /// The rigid part: the caster's buffers, or the device.
    Silhouette(GpuSilhouetteError),
}

impl std::fmt::Display for SkinnedSilhouetteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SkinnedSilhouetteError::Pose(e) => write!(f, "{e}"),
            SkinnedSilhouetteError::JointCount { expected, got } => {
                write!(f, "{got} joint matrices for a skin of {expected} joints")
            }
            SkinnedSilhouetteError::Silhouette(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for SkinnedSilhouetteError {}

impl From<PoseError> for SkinnedSilhouetteError {
    fn from(e: PoseError) -> Self {
        SkinnedSilhouetteError::Pose(e)
    }
}

impl From<GpuSilhouetteError> for SkinnedSilhouetteError {
    fn from(e: GpuSilhouetteError) -> Self {
        SkinnedSilhouetteError::Silhouette(e)
    }
}

impl From<GpuError> for SkinnedSilhouetteError {
    fn from(e: GpuError) -> Self {
        SkinnedSilhouetteError::Silhouette(e.into())
    }
}

#[derive(Clone, Copy, Debug, Pod, Zeroable)]
#[repr(C)]
struct SkinParams {
    vertex_count: u32,
    face_count: u32,
    sets: u32,
    vertex_offset: u32,
    face_offset: u32,
    pad: [u32; 3],
}

/// The two compute pipelines: `skin_pass` and `plane_pass`.
#[derive(Debug)]
pub struct SkinningPipelines {
    skin_pass: wgpu::ComputePipeline,
    plane_pass: wgpu::ComputePipeline,
}

/// One skinned caster's frame: the caster and this frame's joint matrices
/// (`JointMatrices::write_gpu`, one per joint).
#[derive(Clone, Copy, Debug)]
pub struct FrameSkinning<'a> {
    pub caster: &'a SkinnedGpuCaster,
    pub joint_matrices: &'a [GpuJointMatrix],
}

/// One skinned member of a caster set and this frame's joint matrices, for
/// [`SkinningPipelines::encode_with_set`].
#[derive(Clone, Copy, Debug)]
pub struct SetSkinning<'a> {
    pub member: &'a SkinnedSetMember,
    pub joint_matrices: &'a [GpuJointMatrix],
}

impl SkinningPipelines {
    /// Compiles the shader; fails where the device has no compute shaders.
    pub fn new(gpu: &Gpu) -> Result<SkinningPipelines, GpuSilhouetteError> {
        let source = skinned_silhouette_shader_source();
        let [skin_pass, plane_pass] =
            compute_pipelines(gpu, "the skinning shader", &source, ["skin_pass", "plane_pass"])?;
        Ok(SkinningPipelines { skin_pass, plane_pass })
    }

    /// Records the skinning of `caster` with this frame's `joint_matrices`
    /// (`JointMatrices::write_gpu`, one per joint), then its face planes, into `encoder` in a
    /// compute pass of its own: encode it before the silhouette passes of the frame's lights,
    /// once per frame. To record the skinning in the silhouettes' own compute pass, see
    /// [`encode_with_silhouette`](Self::encode_with_silhouette),
    /// [`encode_with_batch`](Self::encode_with_batch) and [`encode_with_set`](Self::encode_with_set).
    pub fn encode(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        caster: &SkinnedGpuCaster,
        joint_matrices: &[GpuJointMatrix],
    ) -> Result<(), SkinnedSilhouetteError> {
        caster.own.check_joints(joint_matrices)?;
        caster.own.write_joints(gpu, joint_matrices);
        let mut pass = encoder
            .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("skinned caster"), timestamp_writes: None });
        self.dispatch(&mut pass, &caster.own);
        Ok(())
    }

    /// [`encode`](Self::encode) and submit.
    pub fn run(
        &self,
        gpu: &Gpu,
        caster: &SkinnedGpuCaster,
        joint_matrices: &[GpuJointMatrix],
    ) -> Result<(), SkinnedSilhouetteError> {
        submit_validated(gpu, |encoder| self.encode(gpu, encoder, caster, joint_matrices))
    }

    /// Records `skinning`, then the volume of `light` into `output` (made for
    /// `skinning.caster`'s [`caster`](SkinnedGpuCaster::caster)), in one compute pass: the
    /// skinning and plane dispatches, then the face, edge and finishing dispatches, which read
    /// what the first two wrote. The same volume as [`encode`](Self::encode) followed by
    /// [`SilhouettePipelines::encode`], with its refusals, each before anything is encoded.
    #[allow(clippy::too_many_arguments)]
    pub fn encode_with_silhouette(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        skinning: FrameSkinning<'_>,
        silhouettes: &SilhouettePipelines,
        output: &GpuVolumeOutput,
        light: &Light,
        options: &GpuSilhouetteOptions,
    ) -> Result<(), SkinnedSilhouetteError> {
        let runs = std::iter::once((light, options));
        let skins = [(&skinning.caster.own, skinning.joint_matrices)];
        self.encode_in_one_pass(
            gpu,
            encoder,
            &skins,
            &silhouettes.batch,
            skinning.caster.caster.geometry(),
            &output.slot,
            runs,
        )
    }

    /// Records `skinning`, then the volumes of `lights` (one per slot) into `output` (made for
    /// `skinning.caster`'s [`caster`](SkinnedGpuCaster::caster)), in one compute pass, as
    /// [`encode_with_silhouette`](Self::encode_with_silhouette) does for one light; the same
    /// volumes as [`encode`](Self::encode) followed by [`BatchPipelines::encode`].
    #[allow(clippy::too_many_arguments)]
    pub fn encode_with_batch(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        skinning: FrameSkinning<'_>,
        batch: &BatchPipelines,
        output: &BatchVolumeOutput,
        lights: &[Light],
        options: &GpuSilhouetteOptions,
    ) -> Result<(), SkinnedSilhouetteError> {
        let runs = lights.iter().map(|light| (light, options));
        let skins = [(&skinning.caster.own, skinning.joint_matrices)];
        self.encode_in_one_pass(gpu, encoder, &skins, batch, skinning.caster.caster.geometry(), output, runs)
    }

    /// Records the skinning of each of `skinnings` straight into its part of `set`, then one run
    /// per slot of `output` (made for `set`), in one compute pass: no
    /// [`GpuCasterSet::refresh`] is needed (nor wanted: it would copy the caster's own, unskinned
    /// buffers over the set's part). The same volumes as [`encode`](Self::encode) and `refresh`
    /// for each skinned member, followed by [`BatchPipelines::encode_set`]. Refuses a member made
    /// for another set ([`GpuSilhouetteError::ForeignOutput`]) and what those refuse, before
    /// anything is encoded.
    #[allow(clippy::too_many_arguments)]
    pub fn encode_with_set(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        skinnings: &[SetSkinning<'_>],
        batch: &BatchPipelines,
        set: &GpuCasterSet,
        output: &BatchVolumeOutput,
        runs: &[SlotRun],
    ) -> Result<(), SkinnedSilhouetteError> {
        if skinnings.iter().any(|s| s.member.set_table != set.table) {
            return Err(GpuSilhouetteError::ForeignOutput.into());
        }
        let skins: Vec<(&SkinBindings, &[GpuJointMatrix])> =
            skinnings.iter().map(|s| (&s.member.bindings, s.joint_matrices)).collect();
        let runs = runs.iter().map(|r| (&r.light, &r.options));
        self.encode_in_one_pass(gpu, encoder, &skins, batch, set.geometry(), output, runs)
    }

    /// Every skinning, then every slot of `output`, in one compute pass; everything refused is
    /// refused before anything is written or encoded.
    #[allow(clippy::too_many_arguments)]
    fn encode_in_one_pass<'r>(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        skins: &[(&SkinBindings, &[GpuJointMatrix])],
        batch: &BatchPipelines,
        geometry: Geometry<'_>,
        output: &BatchVolumeOutput,
        runs: impl ExactSizeIterator<Item = (&'r Light, &'r GpuSilhouetteOptions)>,
    ) -> Result<(), SkinnedSilhouetteError> {
        for (bindings, joint_matrices) in skins {
            bindings.check_joints(joint_matrices)?;
        }
        batch.prepare(gpu, encoder, geometry, output, runs)?;
        for (bindings, joint_matrices) in skins {
            bindings.write_joints(gpu, joint_matrices);
        }
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("skinned gpu silhouette"),
            timestamp_writes: None,
        });
        // Skinning and planes first: the silhouette dispatches read them.
        for (bindings, _) in skins {
            self.dispatch(&mut pass, bindings);
        }
        batch.dispatch(&mut pass, output);
        Ok(())
    }

    fn dispatch(&self, pass: &mut wgpu::ComputePass<'_>, bindings: &SkinBindings) {
        dispatch_items(pass, &self.skin_pass, &bindings.skin_bind_group, bindings.vertex_count, 1);
        dispatch_items(pass, &self.plane_pass, &bindings.plane_bind_group, bindings.face_count, 1);
    }
}

/// The skinning's bind groups over one target (a caster's own buffers, or its part of a caster
/// set), with the joint matrices they read.
#[derive(Debug)]
struct SkinBindings {
    skin_bind_group: wgpu::BindGroup,
    plane_bind_group: wgpu::BindGroup,
    joint_matrices: wgpu::Buffer,
    joint_count: usize,
    vertex_count: u32,
    face_count: u32,
    // Held for the bind groups.
    _params: wgpu::Buffer,
}

impl SkinBindings {
    fn check_joints(&self, joint_matrices: &[GpuJointMatrix]) -> Result<(), SkinnedSilhouetteError> {
        if joint_matrices.len() != self.joint_count {
            return Err(SkinnedSilhouetteError::JointCount { expected: self.joint_count, got: joint_matrices.len() });
        }
        Ok(())
    }

    fn write_joints(&self, gpu: &Gpu, joint_matrices: &[GpuJointMatrix]) {
        if !joint_matrices.is_empty() {
            gpu.queue.write_buffer(&self.joint_matrices, 0, bytemuck::cast_slice(joint_matrices));
        }
    }
}

/// A skinned caster on the GPU: the rigid [`GpuCaster`] (topology, faces, and the vertex buffer
/// that the skinning pass overwrites every frame), the 2N base vertices and their influences,
/// uploaded once, and room for the joint matrices.
#[derive(Debug)]
pub struct SkinnedGpuCaster {
    caster: GpuCaster,
    inputs: SkinInputs,
    /// The skinning into the caster's own buffers.
    own: SkinBindings,
}

/// A [`SkinnedGpuCaster`] bound to its part of a [`GpuCasterSet`]: its skinning writes the set's
/// vertices and faces ([`SkinningPipelines::encode_with_set`]). Made once
/// ([`SkinnedGpuCaster::set_member`]); it shares the caster's joint-matrix buffer.
#[derive(Debug)]
pub struct SkinnedSetMember {
    bindings: SkinBindings,
    /// The caster table of the set it was made for.
    set_table: wgpu::Buffer,
}

/// What the skinning reads, whatever it writes: the base vertices, the influences (`sets` of
/// them per vertex) and the joint matrices.
#[derive(Debug)]
struct SkinInputs {
    base: wgpu::Buffer,
    influences: wgpu::Buffer,
    sets: u32,
    joint_matrices: wgpu::Buffer,
    joint_count: usize,
}

impl SkinnedGpuCaster {
    /// Uploads `caster` (its topology is the pose's, whatever the pose) with `base_positions`
    /// in the source numbering (the rest pose, or morphed positions) and `skin`'s influences,
    /// every set. Until the first [`SkinningPipelines::encode`] the vertices are the caster's
    /// current pose.
    pub fn new(
        gpu: &Gpu,
        pipelines: &SkinningPipelines,
        caster: &DeformingCaster,
        base_positions: &[Vec3],
        skin: &Skin,
    ) -> Result<SkinnedGpuCaster, SkinnedSilhouetteError> {
        let mut on_gpu = GpuCaster::new(gpu, caster.caster())?;
        on_gpu.info.relative_planes = true;
        let (mut base, mut influences): (Vec<HVertex>, Vec<GpuInfluences>) = (Vec::new(), Vec::new());
        write_base_extrusion_vertices(caster, base_positions, &mut base)?;
        skin.write_gpu_influences(caster, &mut influences)?;
        let sets = influences.len().checked_div(base.len()).unwrap_or(0);
        storage_limit(gpu, "base vertices", std::mem::size_of_val(&base[..]) as u64)?;
        storage_limit(gpu, "influences", std::mem::size_of_val(&influences[..]) as u64)?;
        let joint_count = skin.joint_count();
        let joint_bytes = (std::mem::size_of::<GpuJointMatrix>() * joint_count.max(1)) as u64;
        storage_limit(gpu, "joint matrices", joint_bytes)?;
        let device = &gpu.device;
        let storage = wgpu::BufferUsages::STORAGE;
        let inputs = SkinInputs {
            base: padded_buffer(device, "skinned base vertices", bytemuck::cast_slice(&base), storage),
            influences: padded_buffer(device, "skinned influences", bytemuck::cast_slice(&influences), storage),
            sets: sets as u32,
            joint_matrices: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("skinned joint matrices"),
                size: joint_bytes,
                usage: storage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            joint_count,
        };
        let own = inputs.bind(gpu, pipelines, &on_gpu.info.entry, [0, 0], &on_gpu.vertices, &on_gpu.faces);
        Ok(SkinnedGpuCaster { caster: on_gpu, inputs, own })
    }

    /// The caster the silhouette passes and the draws take: its `vertices` are the skinned 2N.
    pub fn caster(&self) -> &GpuCaster {
        &self.caster
    }

    /// Binds this caster's skinning to its part of `set` (caster `index`, which must hold this
    /// caster: [`GpuSilhouetteError::MismatchedCaster`] otherwise, and
    /// [`GpuSilhouetteError::NoSuchCaster`] past the set's casters), for
    /// [`SkinningPipelines::encode_with_set`]. Once per set.
    pub fn set_member(
        &self,
        gpu: &Gpu,
        pipelines: &SkinningPipelines,
        set: &GpuCasterSet,
        index: usize,
    ) -> Result<SkinnedSetMember, SkinnedSilhouetteError> {
        let entry = set.matching(index, &self.caster)?.entry;
        let offsets = [entry.vertex_offset, entry.face_offset];
        let bindings = self.inputs.bind(gpu, pipelines, &entry, offsets, &set.vertices, &set.faces);
        Ok(SkinnedSetMember { bindings, set_table: set.table.clone() })
    }

    /// Reads the skinned 2N vertices back (for tests and checks; an engine draws from
    /// [`GpuCaster::vertices`]).
    pub fn read_vertices(&self, gpu: &Gpu) -> Result<Vec<HVertex>, GpuError> {
        let bytes = 2 * 16 * u64::from(self.caster.info.entry.vertex_count);
        Ok(bytemuck::pod_collect_to_vec(&read_buffer(gpu, &self.caster.vertices, 0, bytes)?))
    }
}

impl SkinInputs {
    /// Bind groups that skin into `vertices` and `faces` from `[vertex, face]` offsets.
    fn bind(
        &self,
        gpu: &Gpu,
        pipelines: &SkinningPipelines,
        entry: &CasterEntry,
        [vertex_offset, face_offset]: [u32; 2],
        vertices: &wgpu::Buffer,
        faces: &wgpu::Buffer,
    ) -> SkinBindings {
        let device = &gpu.device;
        let params = SkinParams {
            vertex_count: entry.vertex_count,
            face_count: entry.face_count,
            sets: self.sets,
            vertex_offset,
            face_offset,
            pad: [0; 3],
        };
        let params = padded_buffer(device, "skinning params", bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM);
        let bind = |pipeline: &wgpu::ComputePipeline, entries: &[(u32, &wgpu::Buffer)]| {
            compute_bind_group(device, "skinned caster", pipeline, entries)
        };
        let skin_bind_group = bind(
            &pipelines.skin_pass,
            &[(0, &params), (1, &self.base), (2, &self.influences), (3, &self.joint_matrices), (4, vertices)],
        );
        let plane_bind_group = bind(&pipelines.plane_pass, &[(0, &params), (4, vertices), (5, faces)]);
        SkinBindings {
            skin_bind_group,
            plane_bind_group,
            joint_matrices: self.joint_matrices.clone(),
            joint_count: self.joint_count,
            vertex_count: entry.vertex_count,
            face_count: entry.face_count,
            _params: params,
        }
    }
}

/// A buffer holding `contents`, or 48 zero bytes for none (bindings may not be empty).
fn padded_buffer(device: &wgpu::Device, label: &str, contents: &[u8], usage: wgpu::BufferUsages) -> wgpu::Buffer {
    let padded = [0u8; 48];
    let contents = if contents.is_empty() { &padded[..] } else { contents };
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
}
