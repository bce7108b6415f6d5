//! Skinned casters in GPU silhouettes (issue 19, item 2): once per frame, a compute pass skins
//! the caster's 2N base vertices with the joints and weights of `shadow_volume::pose::gpu` and
//! the frame's joint matrices, with the CPU's formula (`Skin::apply`: the blended matrix
//! `Σ w·M` over every influence of every set, in order, then times the position; the WGSL is
//! `SKINNING_WGSL`'s), and recomputes every face's plane and band products in f32 from the
//! skinned positions. The silhouette passes of every light then run over those buffers as for a
//! rigid caster ([`SilhouettePipelines::encode`](crate::gpu_silhouette::SilhouettePipelines::encode) with [`SkinnedGpuCaster::caster`]), and the
//! volume is drawn over the skinned vertex buffer, whose first N vertices are the posed caster
//! for the engine's own depth pre-pass and lighting.
//!
//! A skinned caster joins a batch of lights as any [`GpuCaster`] does, and a
//! [`GpuCasterSet`](crate::gpu_silhouette_set::GpuCasterSet) beside other casters: the set holds
//! a copy, so encode [`GpuCasterSet::refresh`](crate::gpu_silhouette_set::GpuCasterSet::refresh)
//! after each frame's skinning pass.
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
//! use shadow_volume_wgpu::skinned_silhouette::{SkinnedGpuCaster, SkinningPipelines};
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
//! // Every frame: the joint matrices, the skinning pass, then each light's silhouette.
//! let (mut matrices, mut rows) = (JointMatrices::new(), Vec::new());
//! skin.update_joint_matrices(&[Mat4::from_translation(Vec3::X)], &mut matrices)?;
//! matrices.write_gpu(&mut rows);
//! let light = Light::point(Vec3::new(1.3, 4.0, 0.2))?;
//! let mut encoder = gpu.device.create_command_encoder(&Default::default());
//! skinning.encode(&gpu, &mut encoder, &skinned, &rows)?;
//! silhouettes.encode(&gpu, &mut encoder, skinned.caster(), &output, &light, &GpuSilhouetteOptions::for_method(Method::ZFail))?;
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

use crate::compute::{compute_bind_group, compute_pipelines, dispatch_items, read_buffer, submit_validated};
use crate::gpu_silhouette::{GpuCaster, GpuSilhouetteError, storage_limit};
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
    pad: u32,
}

/// The two compute pipelines: `skin_pass` and `plane_pass`.
#[derive(Debug)]
pub struct SkinningPipelines {
    skin_pass: wgpu::ComputePipeline,
    plane_pass: wgpu::ComputePipeline,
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
    /// (`JointMatrices::write_gpu`, one per joint), then its face planes, into `encoder`: encode
    /// it before the silhouette passes of the frame's lights, once per frame.
    pub fn encode(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        caster: &SkinnedGpuCaster,
        joint_matrices: &[GpuJointMatrix],
    ) -> Result<(), SkinnedSilhouetteError> {
        if joint_matrices.len() != caster.joint_count {
            return Err(SkinnedSilhouetteError::JointCount { expected: caster.joint_count, got: joint_matrices.len() });
        }
        if !joint_matrices.is_empty() {
            gpu.queue.write_buffer(&caster.joint_matrices, 0, bytemuck::cast_slice(joint_matrices));
        }
        let mut pass = encoder
            .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("skinned caster"), timestamp_writes: None });
        let entry = caster.caster.info.entry;
        dispatch_items(&mut pass, &self.skin_pass, &caster.skin_bind_group, entry.vertex_count, 1);
        dispatch_items(&mut pass, &self.plane_pass, &caster.plane_bind_group, entry.face_count, 1);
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
}

/// A skinned caster on the GPU: the rigid [`GpuCaster`] (topology, faces, and the vertex buffer
/// that the skinning pass overwrites every frame), the 2N base vertices and their influences,
/// uploaded once, and room for the joint matrices.
#[derive(Debug)]
pub struct SkinnedGpuCaster {
    caster: GpuCaster,
    joint_matrices: wgpu::Buffer,
    joint_count: usize,
    skin_bind_group: wgpu::BindGroup,
    plane_bind_group: wgpu::BindGroup,
    // Held for the bind groups.
    _base: wgpu::Buffer,
    _influences: wgpu::Buffer,
    _params: wgpu::Buffer,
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
        let buffer = |label: &str, contents: &[u8], usage: wgpu::BufferUsages| {
            // Bindings may not be empty.
            let padded = [0u8; 48];
            let contents = if contents.is_empty() { &padded[..] } else { contents };
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
        };
        let storage = wgpu::BufferUsages::STORAGE;
        let base_buffer = buffer("skinned base vertices", bytemuck::cast_slice(&base), storage);
        let influence_buffer = buffer("skinned influences", bytemuck::cast_slice(&influences), storage);
        let joint_matrices = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("skinned joint matrices"),
            size: joint_bytes,
            usage: storage | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let params = SkinParams {
            vertex_count: on_gpu.info.entry.vertex_count,
            face_count: on_gpu.info.entry.face_count,
            sets: sets as u32,
            pad: 0,
        };
        let params = buffer("skinning params", bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM);
        let bind = |pipeline: &wgpu::ComputePipeline, entries: &[(u32, &wgpu::Buffer)]| {
            compute_bind_group(device, "skinned caster", pipeline, entries)
        };
        let skin_bind_group = bind(
            &pipelines.skin_pass,
            &[(0, &params), (1, &base_buffer), (2, &influence_buffer), (3, &joint_matrices), (4, &on_gpu.vertices)],
        );
        let plane_bind_group = bind(&pipelines.plane_pass, &[(0, &params), (4, &on_gpu.vertices), (5, &on_gpu.faces)]);
        Ok(SkinnedGpuCaster {
            caster: on_gpu,
            joint_matrices,
            joint_count,
            skin_bind_group,
            plane_bind_group,
            _base: base_buffer,
            _influences: influence_buffer,
            _params: params,
        })
    }

    /// The caster the silhouette passes and the draws take: its `vertices` are the skinned 2N.
    pub fn caster(&self) -> &GpuCaster {
        &self.caster
    }

    /// Reads the skinned 2N vertices back (for tests and checks; an engine draws from
    /// [`GpuCaster::vertices`]).
    pub fn read_vertices(&self, gpu: &Gpu) -> Result<Vec<HVertex>, GpuError> {
        let bytes = 2 * 16 * u64::from(self.caster.info.entry.vertex_count);
        Ok(bytemuck::pod_collect_to_vec(&read_buffer(gpu, &self.caster.vertices, 0, bytes)?))
    }
}
