//! The passes an engine calls inside its own frame, on its own device, textures and render
//! passes: [`ShadowPasses`].
//!
//! Per light, in this order:
//! 1. **Depth pre-pass** ([`ShadowPasses::depth_pre_pass`], or the engine's own): every
//!    receiver and caster into depth, with [`ShadowPasses::depth_pre_pass_state`] (depth write
//!    on, compare [`DepthConvention::compare`]; stencil untouched), in a render pass whose
//!    depth-stencil attachment is cleared to [`DepthConvention::clear_value`] and whose stencil
//!    is cleared to 0 ([`ShadowPasses::depth_stencil_ops`]). It can be shared by every light.
//! 2. **Volume pass** ([`ShadowPasses::volume_pass`]): each [`VolumeDraw`] into the stencil,
//!    two-sided in one draw (z-pass: front faces increment and back faces decrement where the
//!    depth test passes; z-fail: back faces increment and front faces decrement where it
//!    fails), wrapping; no depth or colour writes. A mirrored draw flips the front face, and a
//!    draw with a scissor rectangle is drawn inside it. Clear the stencil to 0 before each light
//!    (a render pass that loads depth and clears stencil).
//! 3. **Lighting mask**: light where the stencil is 0. Either the engine's lighting pipelines
//!    take [`ShadowPasses::lit_stencil_state`] (stencil `Equal` to reference 0, no writes;
//!    depth `Equal`, no writes: the pre-pass's surfaces, drawn again with the same invariant
//!    positions), or [`ShadowPasses::lighting_mask`] writes 1 into a colour target
//!    ([`PassConfig::mask_format`], cleared to 0 by the caller) wherever the stencil is 0.
//!
//! The depth pre-pass and the volume pipelines have no colour targets: draw them in render
//! passes with only the depth-stencil attachment (single-sampled). The lighting mask has one
//! colour target, [`PassConfig::mask_format`], beside the depth-stencil attachment (which it
//! only reads).
//!
//! Depth follows the camera ([`DepthConvention::of_camera`]): reverse-Z (compare `Greater`,
//! clear 0) or not (`Less`, clear 1), and a GL-style clip space (`ClipDepth::NegOneToOne`,
//! z in [−w, w]) is remapped in the vertex shader to wgpu's [0, w] as OpenGL maps it to
//! window depth. Volumes reach infinity (w = 0), so the far plane must not clip them:
//! - with [`PassConfig::unclipped_depth`] (where the device has
//!   [`wgpu::Features::DEPTH_CLIP_CONTROL`]) the pipelines neither clip nor keep depth in
//!   [0, 1] but clamp it, so a finite far plane works (depth clamp);
//! - without it (the documented fallback) the projection must put points at infinity inside
//!   the depth range: an infinite reverse-Z projection (w = 0 lands exactly on depth 0, and
//!   clipping is inclusive), or a GL infinite projection nudged by ε (Everitt and Kilgard;
//!   `ProjectionKind::GlInfinite`).
//!
//! [`ShadowPasses::check_camera`] refuses a camera the passes would draw wrongly (another depth
//! convention, or a far plane that clips volumes while depth is clipped).
//!
//! wgpu has no depth-bounds test: a [`DrawPlan`]'s depth bounds only save fill, so they are
//! not applied.
//!
//! Volumes come in both layouts ([`UploadedVolume`]): extruded on the CPU
//! ([`VolumeBuffers`], `.svol` entries, a [`FramePlan`]'s volumes) or the GPU layout (the 2N
//! light-independent vertices, then the light's extra far vertices, and per-light indices),
//! extruded in the vertex shader with the draw's object-space light. A whole [`FramePlan`] is
//! drawn as it is by [`PlanVolumes`]: each draw's method, mirroring, scissor and volume.
//! Volumes built on the GPU ([`crate::gpu_silhouette`]) are drawn indirectly, their index count
//! never read by the CPU: [`ShadowPasses::volume_pass_indirect`] with
//! [`IndirectVolumeDraw::from_gpu_silhouette`].
//!
//! An engine's frame for one light of a planned scene (`tests/passes.rs` runs this on lavapipe
//! and compares the stencil with the CPU rasterizer's):
//!
//! ```no_run
//! use shadow_volume::glam::Mat4;
//! use shadow_volume::scene::{Camera, FramePlan, LightId, Savings, Scene};
//! use shadow_volume_wgpu::passes::{DepthConvention, DepthDraw, DrawUniforms, GpuMesh, PassConfig, PlanVolumes, ShadowPasses};
//!
//! fn frame(
//!     device: &wgpu::Device,
//!     queue: &wgpu::Queue,
//!     scene: &Scene,
//!     camera: &Camera,
//!     meshes: &[(GpuMesh, Mat4)], // every receiver and caster, with its model-view-projection
//!     depth_stencil: &wgpu::TextureView, // Depth24PlusStencil8, camera.width() × camera.height()
//! ) -> Result<(), Box<dyn std::error::Error>> {
//!     let config = PassConfig::for_device(device, wgpu::TextureFormat::Depth24PlusStencil8, DepthConvention::of_camera(camera));
//!     let passes = ShadowPasses::new(device, config)?; // once, not every frame
//!     passes.check_camera(camera)?;
//!     let mut uniforms = DrawUniforms::new(device, &passes, 64);
//!     let mut plan = FramePlan::new();
//!     scene.plan(camera, Savings::ALL, &mut plan)?;
//!     let mut volumes = PlanVolumes::new();
//!     volumes.upload(device, scene, &plan, LightId(0), camera.view_projection().as_mat4())?;
//!     let depth: Vec<DepthDraw<'_>> =
//!         meshes.iter().map(|(mesh, mvp)| DepthDraw { mesh, model_view_projection: *mvp }).collect();
//!     let mut encoder = device.create_command_encoder(&Default::default());
//!     {
//!         let (depth_ops, stencil_ops) = passes.depth_stencil_ops();
//!         let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
//!             label: Some("shadow volumes"),
//!             color_attachments: &[],
//!             depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
//!                 view: depth_stencil,
//!                 depth_ops: Some(depth_ops),
//!                 stencil_ops: Some(stencil_ops),
//!             }),
//!             timestamp_writes: None,
//!             occlusion_query_set: None,
//!             multiview_mask: None,
//!         });
//!         passes.depth_pre_pass(device, queue, &mut uniforms, &mut pass, &depth);
//!         let target = (camera.width(), camera.height());
//!         passes.volume_pass(device, queue, &mut uniforms, &mut pass, target, &volumes.draws())?;
//!     }
//!     // Then light with `passes.lit_stencil_state()` in the engine's pipelines, or draw
//!     // `passes.lighting_mask` into an R8Unorm target.
//!     queue.submit([encoder.finish()]);
//!     uniforms.clear();
//!     Ok(())
//! }
//! ```

use std::fmt;
use std::ops::Range;

use glam::{Mat4, Vec3, Vec4};
use shadow_volume::bake::svol::Entry;
use shadow_volume::scene::{Camera, ClipDepth, DrawPlan, FramePlan, Layout, LightId, Scene, SceneError, ScreenRect};
use shadow_volume::verify::compare::Method;
use shadow_volume::volume::{HVertex, VolumeBuffers, VolumeError, VolumeIndexBuffer, VolumeRanges};
use wgpu::util::DeviceExt;

use crate::{Gpu, GpuError, Readback};

/// The shader of the passes.
pub const PASSES_SHADER: &str = include_str!("passes.wgsl");

/// Why passes could not be made or a draw could not be made ready.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum PassError {
    /// The depth-stencil format has no 8-bit stencil next to its depth: use
    /// `Depth24PlusStencil8` or `Depth32FloatStencil8`.
    NoStencil(wgpu::TextureFormat),
    /// The device lacks a feature the configuration asks for.
    MissingFeature { feature: wgpu::Features, needed_for: &'static str },
    /// A volume's or mesh's parts are inconsistent (an index out of range, ranges that do not
    /// tile the indices in whole triangles, a non-finite vertex).
    Volume(VolumeError),
    /// A draw's index range is not within its volume's indices.
    DrawOutOfRange { indices: Range<u32>, index_count: u32 },
    /// A frame plan names an instance the scene does not have (it was planned for another).
    Scene(SceneError),
    /// More indices than a `u32` draw can address.
    TooManyIndices(usize),
    /// An indirect draw's five arguments are not at a multiple of 4 bytes within its buffer.
    IndirectOutOfRange { offset: u64, buffer_size: u64 },
    /// The camera's depth convention is not the one the passes were made for.
    DepthConventionMismatch { camera: DepthConvention, passes: DepthConvention },
    /// Points at infinity fall outside the camera's depth range (a finite far plane, or an
    /// orthographic projection) and the passes clip depth, so z-fail's far caps and the sides'
    /// far ends would be clipped: use unclipped depth ([`PassConfig::unclipped_depth`]) or an
    /// infinite projection.
    FarPlaneClipsVolumes,
}

impl fmt::Display for PassError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PassError::NoStencil(format) => write!(
                f,
                "{format:?} has no 8-bit stencil: shadow volumes need Depth24PlusStencil8 or Depth32FloatStencil8"
            ),
            PassError::MissingFeature { feature, needed_for } => {
                write!(f, "the device lacks {feature:?}, needed for {needed_for}")
            }
            PassError::Volume(error) => write!(f, "the volume: {error}"),
            PassError::DrawOutOfRange { indices, index_count } => {
                write!(f, "draw of indices {indices:?} from a volume of {index_count} indices")
            }
            PassError::Scene(error) => write!(f, "the frame plan: {error}"),
            PassError::TooManyIndices(count) => write!(f, "{count} indices do not fit a u32 draw"),
            PassError::IndirectOutOfRange { offset, buffer_size } => write!(
                f,
                "indirect arguments at byte {offset} of a {buffer_size}-byte buffer: they need 20 bytes at a multiple of 4"
            ),
            PassError::DepthConventionMismatch { camera, passes } => {
                write!(f, "the camera's depth convention {camera:?} is not the passes' {passes:?}")
            }
            PassError::FarPlaneClipsVolumes => f.write_str(
                "the camera's far plane clips points at infinity and the passes clip depth: volumes would be cut at the far plane; use unclipped depth (DEPTH_CLIP_CONTROL) or an infinite projection",
            ),
        }
    }
}

impl std::error::Error for PassError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            PassError::Volume(error) => Some(error),
            PassError::Scene(error) => Some(error),
            _ => None,
        }
    }
}

impl From<VolumeError> for PassError {
    fn from(error: VolumeError) -> PassError {
        PassError::Volume(error)
    }
}

impl From<SceneError> for PassError {
    fn from(error: SceneError) -> PassError {
        PassError::Scene(error)
    }
}

/// How clip-space depth maps to the depth buffer, and so the depth compare and clear.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct DepthConvention {
    /// The clip space's depth range: `ZeroToOne` as wgpu has it, or `NegOneToOne` (classic
    /// OpenGL), remapped in the vertex shader.
    pub clip_depth: ClipDepth,
    /// The near plane at window depth 1 and the far end at 0 (reverse-Z).
    pub reversed: bool,
}

impl DepthConvention {
    /// Infinite reverse-Z: depth 1 at the near plane, 0 at infinity.
    pub const REVERSE_Z: DepthConvention = DepthConvention { clip_depth: ClipDepth::ZeroToOne, reversed: true };
    /// Classic OpenGL: clip z in [−w, w], window depth 0 at the near plane.
    pub const GL: DepthConvention = DepthConvention { clip_depth: ClipDepth::NegOneToOne, reversed: false };
    /// Direct3D, Vulkan and wgpu without reversal: clip z in [0, w], depth 0 at the near plane.
    pub const ZERO_TO_ONE: DepthConvention = DepthConvention { clip_depth: ClipDepth::ZeroToOne, reversed: false };

    /// The convention of `camera`: its clip depth, and reversed when its near plane lies at the
    /// top of the depth range.
    ///
    /// ```
    /// use shadow_volume::glam::{Vec3, camera::rh};
    /// use shadow_volume::scene::{Camera, ClipDepth};
    /// use shadow_volume_wgpu::passes::DepthConvention;
    ///
    /// let view = rh::view::look_at_mat4(Vec3::new(0.0, 2.0, 6.0), Vec3::ZERO, Vec3::Y);
    /// let reverse = rh::proj::directx::perspective_infinite_reverse(1.0, 1.5, 0.1);
    /// let camera = Camera::new(view, reverse, ClipDepth::ZeroToOne, 64, 48)?;
    /// let convention = DepthConvention::of_camera(&camera);
    /// assert_eq!(convention, DepthConvention::REVERSE_Z);
    /// assert_eq!((convention.compare(), convention.clear_value()), (wgpu::CompareFunction::Greater, 0.0));
    /// # Ok::<(), shadow_volume::scene::SceneError>(())
    /// ```
    pub fn of_camera(camera: &Camera) -> DepthConvention {
        let corner = camera.near_corners()[0];
        let clip = camera.view_projection() * corner.extend(1.0);
        let ndc = clip.z / clip.w;
        // The near plane's NDC depth is 1 when reversed, else 0 or −1.
        DepthConvention { clip_depth: camera.clip_depth(), reversed: ndc > 0.5 }
    }

    /// The depth test of the pre-pass and the volume pass: nearer passes.
    pub fn compare(&self) -> wgpu::CompareFunction {
        if self.reversed { wgpu::CompareFunction::Greater } else { wgpu::CompareFunction::Less }
    }

    /// The depth buffer's clear value: the far end.
    pub fn clear_value(&self) -> f32 {
        if self.reversed { 0.0 } else { 1.0 }
    }
}

/// What the pipelines are made for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PassConfig {
    /// `Depth24PlusStencil8` or `Depth32FloatStencil8` (the latter needs
    /// [`wgpu::Features::DEPTH32FLOAT_STENCIL8`]).
    pub depth_format: wgpu::TextureFormat,
    pub depth: DepthConvention,
    /// Depth clamp instead of depth clipping in the depth pre-pass and the volume pass: needs
    /// [`wgpu::Features::DEPTH_CLIP_CONTROL`]. See the [module docs](self) for the fallback.
    pub unclipped_depth: bool,
    /// The lighting mask's colour target (1 where lit, written by
    /// [`ShadowPasses::lighting_mask`]).
    pub mask_format: wgpu::TextureFormat,
}

impl PassConfig {
    /// `depth_format` and `depth`, with unclipped depth wherever `device` has it, and an
    /// `R8Unorm` mask.
    pub fn for_device(device: &wgpu::Device, depth_format: wgpu::TextureFormat, depth: DepthConvention) -> PassConfig {
        PassConfig {
            depth_format,
            depth,
            unclipped_depth: device.features().contains(wgpu::Features::DEPTH_CLIP_CONTROL),
            mask_format: wgpu::TextureFormat::R8Unorm,
        }
    }
}

/// Which vertices a volume holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum VolumeLayout {
    /// Already extruded (w = 0 at infinity): `VolumeBuffers`, `.svol` entries.
    Extruded,
    /// The 2N light-independent vertices and the light's extra far vertices, extruded by the
    /// vertex shader with the draw's [`VolumeDraw::light`].
    GpuExtruded,
}

/// A mesh for the depth pre-pass: positions and triangle indices on the GPU.
#[derive(Debug)]
pub struct GpuMesh {
    pub(crate) vertices: wgpu::Buffer,
    pub(crate) indices: wgpu::Buffer,
    pub(crate) index_count: u32,
}

impl GpuMesh {
    /// Uploads `positions` and `indices` (whole triangles, each index below
    /// `positions.len()`).
    pub fn new(device: &wgpu::Device, positions: &[Vec3], indices: &[u32]) -> Result<GpuMesh, PassError> {
        let index_count = u32::try_from(indices.len()).map_err(|_| PassError::TooManyIndices(indices.len()))?;
        let ranges = VolumeRanges { side_indices: index_count, ..VolumeRanges::default() };
        check_volume(positions.len(), indices, ranges)?;
        Ok(GpuMesh {
            vertices: init_buffer(
                device,
                "depth mesh vertices",
                bytemuck::cast_slice(positions),
                wgpu::BufferUsages::VERTEX,
            ),
            indices: init_buffer(
                device,
                "depth mesh indices",
                bytemuck::cast_slice(indices),
                wgpu::BufferUsages::INDEX,
            ),
            index_count,
        })
    }
}

/// A shadow volume on the GPU: vertices, indices and their ranges (sides, far cap, near cap).
#[derive(Debug)]
pub struct UploadedVolume {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    layout: VolumeLayout,
    ranges: VolumeRanges,
}

impl UploadedVolume {
    /// A CPU-extruded volume.
    pub fn from_volume_buffers(device: &wgpu::Device, volume: &VolumeBuffers) -> Result<UploadedVolume, PassError> {
        UploadedVolume::from_parts(
            device,
            VolumeLayout::Extruded,
            volume.vertices(),
            &[],
            volume.indices(),
            volume.ranges(),
        )
    }

    /// A `.svol` entry, straight from its zero-copy views.
    pub fn from_svol_entry(device: &wgpu::Device, entry: &Entry<'_>) -> Result<UploadedVolume, PassError> {
        UploadedVolume::from_parts(
            device,
            VolumeLayout::Extruded,
            entry.vertices(),
            &[],
            entry.indices(),
            entry.ranges(),
        )
    }

    /// The GPU layout: `shared` are the caster's 2N vertices
    /// (`ExtrusionVertices::vertices`), `light` its per-light indices and extra far vertices
    /// (`ShadowCaster::build_indices`). Draw it with the light in the caster's object space.
    pub fn from_gpu_layout(
        device: &wgpu::Device,
        shared: &[HVertex],
        light: &VolumeIndexBuffer,
    ) -> Result<UploadedVolume, PassError> {
        UploadedVolume::from_parts(
            device,
            VolumeLayout::GpuExtruded,
            shared,
            light.extra_vertices(),
            light.indices(),
            light.ranges(),
        )
    }

    /// A volume from its parts, checked: `vertices` then `extra_vertices` in one buffer, every
    /// index below their total, `ranges` tiling `indices` in whole triangles, every vertex
    /// finite.
    pub fn from_parts(
        device: &wgpu::Device,
        layout: VolumeLayout,
        vertices: &[HVertex],
        extra_vertices: &[HVertex],
        indices: &[u32],
        ranges: VolumeRanges,
    ) -> Result<UploadedVolume, PassError> {
        let count = vertices.len() + extra_vertices.len();
        check_volume(count, indices, ranges)?;
        if let Some(vertex) = vertices.iter().chain(extra_vertices).position(|v| !v.iter().all(|c| c.is_finite())) {
            return Err(VolumeError::NonFiniteVertex { vertex }.into());
        }
        // Straight from the caller's slices; the light's extra far vertices (rare) are
        // appended to a copy.
        let usage = wgpu::BufferUsages::VERTEX;
        let buffer = if extra_vertices.is_empty() {
            init_buffer(device, "volume vertices", bytemuck::cast_slice(vertices), usage)
        } else {
            let joined: Vec<HVertex> = vertices.iter().chain(extra_vertices).copied().collect();
            init_buffer(device, "volume vertices", bytemuck::cast_slice(&joined), usage)
        };
        Ok(UploadedVolume {
            vertices: buffer,
            indices: init_buffer(device, "volume indices", bytemuck::cast_slice(indices), wgpu::BufferUsages::INDEX),
            layout,
            ranges,
        })
    }

    pub fn layout(&self) -> VolumeLayout {
        self.layout
    }

    pub fn ranges(&self) -> VolumeRanges {
        self.ranges
    }

    /// The index range `method` draws: the sides for z-pass, everything for z-fail.
    pub fn indices_for(&self, method: Method) -> Range<u32> {
        let range = if method == Method::ZPass { self.ranges.zpass() } else { self.ranges.zfail() };
        range.start as u32..range.end as u32
    }
}

/// Checks what `VolumeBuffers::from_parts` checks, on borrowed parts.
fn check_volume(vertex_count: usize, indices: &[u32], ranges: VolumeRanges) -> Result<(), VolumeError> {
    for count in [ranges.side_indices, ranges.far_cap_indices, ranges.near_cap_indices] {
        if !count.is_multiple_of(3) {
            return Err(VolumeError::PartialTriangle { count });
        }
    }
    if ranges.total_indices() != indices.len() {
        return Err(VolumeError::RangeMismatch { ranges: ranges.total_indices(), indices: indices.len() });
    }
    if let Some((at, &index)) = indices.iter().enumerate().find(|&(_, &i)| i as usize >= vertex_count) {
        return Err(VolumeError::IndexOutOfRange { at, index, vertex_count });
    }
    Ok(())
}

pub(crate) fn init_buffer(
    device: &wgpu::Device,
    label: &str,
    contents: &[u8],
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    // A zero-sized vertex or index buffer cannot be bound.
    let padding = [0u8; 16];
    let contents = if contents.is_empty() { &padding[..] } else { contents };
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
}

/// A mesh drawn into depth.
#[derive(Clone, Copy, Debug)]
pub struct DepthDraw<'a> {
    pub mesh: &'a GpuMesh,
    /// Object to clip space (the camera's view-projection times the mesh's transform).
    pub model_view_projection: Mat4,
}

/// One volume drawn into the stencil.
#[derive(Clone, Debug)]
pub struct VolumeDraw<'a> {
    pub volume: &'a UploadedVolume,
    /// The range of the volume's indices to draw (e.g. [`UploadedVolume::indices_for`]).
    pub indices: Range<u32>,
    pub method: Method,
    /// The transform mirrors (negative determinant), so the volume's triangles wind
    /// clockwise seen from outside: the front face is flipped for this draw.
    pub mirrored: bool,
    /// Pixels to draw in, rows from the top (`None`: the whole target). Clamped to the target.
    pub scissor: Option<ScreenRect>,
    /// Object to clip space.
    pub model_view_projection: Mat4,
    /// The light in the volume's object space (homogeneous), for [`VolumeLayout::GpuExtruded`];
    /// ignored by CPU-extruded volumes.
    pub light: Vec4,
}

/// One GPU-built volume drawn into the stencil by `draw_indexed_indirect`, so the CPU never
/// reads its index count: the 2N-vertex layout, extruded by the vertex shader with
/// [`light`](Self::light).
#[derive(Clone, Debug)]
pub struct IndirectVolumeDraw<'a> {
    /// The 2N-vertex layout (`ExtrusionVertices`, e.g. `GpuCaster::vertices`).
    pub vertices: &'a wgpu::Buffer,
    /// `u32` indices over `vertices`.
    pub indices: &'a wgpu::Buffer,
    /// The five `u32` arguments of `draw_indexed_indirect` at `indirect_offset` (index count,
    /// instance count, first index, base vertex, first instance).
    pub indirect: &'a wgpu::Buffer,
    pub indirect_offset: u64,
    pub method: Method,
    pub mirrored: bool,
    pub scissor: Option<ScreenRect>,
    pub model_view_projection: Mat4,
    /// The light in the volume's object space (homogeneous).
    pub light: Vec4,
}

impl<'a> IndirectVolumeDraw<'a> {
    /// The volume a GPU silhouette pass left in `output` over `caster`'s vertices (its header
    /// holds the indirect arguments; on overflow they draw nothing), unmirrored and unscissored.
    pub fn from_gpu_silhouette(
        caster: &'a crate::gpu_silhouette::GpuCaster,
        output: &'a crate::gpu_silhouette::GpuVolumeOutput,
        method: Method,
        model_view_projection: Mat4,
        light: Vec4,
    ) -> IndirectVolumeDraw<'a> {
        IndirectVolumeDraw {
            vertices: &caster.vertices,
            indices: &output.buffer,
            indirect: &output.buffer,
            indirect_offset: 0,
            method,
            mirrored: false,
            scissor: None,
            model_view_projection,
            light,
        }
    }
}

/// One uniform block per draw (`Draw` in `passes.wgsl`).
const DRAW_UNIFORM_BYTES: u64 = 80;

/// The per-draw uniforms of one frame, at dynamic offsets in one buffer that grows as needed.
/// Every pass call appends its draws, so one `DrawUniforms` serves all the passes of a
/// submission; call [`clear`](Self::clear) once the frame is submitted to reuse the space.
#[derive(Debug)]
pub struct DrawUniforms {
    buffer: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    stride: u64,
    capacity: u64,
    used: u64,
    staging: Vec<u8>,
}

impl DrawUniforms {
    /// Room for `draws` draws to start with.
    pub fn new(device: &wgpu::Device, passes: &ShadowPasses, draws: u64) -> DrawUniforms {
        let stride =
            DRAW_UNIFORM_BYTES.next_multiple_of(u64::from(device.limits().min_uniform_buffer_offset_alignment));
        let capacity = draws.max(16);
        let (buffer, bind_group) = DrawUniforms::allocate(device, &passes.layout, stride, capacity);
        DrawUniforms { buffer, bind_group, stride, capacity, used: 0, staging: Vec::new() }
    }

    fn allocate(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        stride: u64,
        capacity: u64,
    ) -> (wgpu::Buffer, wgpu::BindGroup) {
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("shadow draw uniforms"),
            size: stride * capacity,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow draw uniforms"),
            layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &buffer,
                    offset: 0,
                    size: wgpu::BufferSize::new(DRAW_UNIFORM_BYTES),
                }),
            }],
        });
        (buffer, bind_group)
    }

    /// Forgets this frame's draws (call after submitting the frame).
    pub fn clear(&mut self) {
        self.used = 0;
    }

    /// Writes `blocks` (model-view-projection, light) after the draws already written, and
    /// returns the first block's slot. When the buffer is full, a larger one replaces it: draws
    /// encoded earlier keep the old one.
    fn push(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        passes: &ShadowPasses,
        blocks: impl Iterator<Item = (Mat4, Vec4)>,
    ) -> u64 {
        self.staging.clear();
        let mut count = 0;
        for (mvp, light) in blocks {
            let start = self.staging.len();
            self.staging.extend_from_slice(bytemuck::cast_slice(&mvp.to_cols_array()));
            self.staging.extend_from_slice(bytemuck::cast_slice(&light.to_array()));
            self.staging.resize(start + self.stride as usize, 0);
            count += 1;
        }
        if self.used + count > self.capacity {
            self.capacity = self.capacity.max(count.next_power_of_two()) * 2;
            (self.buffer, self.bind_group) = DrawUniforms::allocate(device, &passes.layout, self.stride, self.capacity);
            self.used = 0;
        }
        let first = self.used;
        if !self.staging.is_empty() {
            queue.write_buffer(&self.buffer, first * self.stride, &self.staging);
        }
        self.used += count;
        first
    }

    fn offset(&self, slot: u64) -> u32 {
        (slot * self.stride) as u32
    }

    /// Writes one block and binds it as group 0 of `pass`, for a pipeline made on
    /// [`ShadowPasses::draw_layout`] (the package's own colour and skinned draws).
    pub(crate) fn bind_one(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        passes: &ShadowPasses,
        pass: &mut wgpu::RenderPass<'_>,
        model_view_projection: Mat4,
        light: Vec4,
    ) {
        let slot = self.push(device, queue, passes, std::iter::once((model_view_projection, light)));
        pass.set_bind_group(0, &self.bind_group, &[self.offset(slot)]);
    }
}

/// The pipelines of the depth pre-pass, the volume pass and the lighting mask for one
/// [`PassConfig`]. See the [module docs](self) for how a frame uses them.
#[derive(Debug)]
pub struct ShadowPasses {
    config: PassConfig,
    layout: wgpu::BindGroupLayout,
    depth_pre_pass: wgpu::RenderPipeline,
    /// Indexed by [`volume_pipeline`].
    volume: [wgpu::RenderPipeline; 8],
    lighting_mask: wgpu::RenderPipeline,
}

fn volume_pipeline(method: Method, layout: VolumeLayout, mirrored: bool) -> usize {
    usize::from(method == Method::ZFail) * 4
        + usize::from(layout == VolumeLayout::GpuExtruded) * 2
        + usize::from(mirrored)
}

impl ShadowPasses {
    /// The pipelines for `config` on `device`.
    ///
    /// # Errors
    /// [`PassError::NoStencil`] for a depth format without stencil;
    /// [`PassError::MissingFeature`] for `Depth32FloatStencil8` without
    /// `DEPTH32FLOAT_STENCIL8`, or unclipped depth without `DEPTH_CLIP_CONTROL`.
    pub fn new(device: &wgpu::Device, config: PassConfig) -> Result<ShadowPasses, PassError> {
        let features = device.features();
        match config.depth_format {
            wgpu::TextureFormat::Depth24PlusStencil8 => {}
            wgpu::TextureFormat::Depth32FloatStencil8 => {
                if !features.contains(wgpu::Features::DEPTH32FLOAT_STENCIL8) {
                    return Err(PassError::MissingFeature {
                        feature: wgpu::Features::DEPTH32FLOAT_STENCIL8,
                        needed_for: "a Depth32FloatStencil8 target",
                    });
                }
            }
            other => return Err(PassError::NoStencil(other)),
        }
        if config.unclipped_depth && !features.contains(wgpu::Features::DEPTH_CLIP_CONTROL) {
            return Err(PassError::MissingFeature {
                feature: wgpu::Features::DEPTH_CLIP_CONTROL,
                needed_for: "unclipped depth",
            });
        }
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("passes.wgsl"),
            source: wgpu::ShaderSource::Wgsl(PASSES_SHADER.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow draw"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: wgpu::BufferSize::new(DRAW_UNIFORM_BYTES),
                },
                count: None,
            }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("shadow passes"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let position = [Some(wgpu::VertexBufferLayout {
            array_stride: 12,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3],
        })];
        let homogeneous = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<HVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x4],
        })];
        let states = ShadowPassStates { config };
        let stage = |entry, buffers| VertexStage { module: &module, layout: &pipeline_layout, entry, buffers };
        let depth_pre_pass = pass_pipeline(
            device,
            &config,
            "shadow depth pre-pass",
            stage("vs_depth", &position),
            wgpu::FrontFace::Ccw,
            states.depth_pre_pass_state(),
            None,
        );
        let volume = [
            (Method::ZPass, VolumeLayout::Extruded, false),
            (Method::ZPass, VolumeLayout::Extruded, true),
            (Method::ZPass, VolumeLayout::GpuExtruded, false),
            (Method::ZPass, VolumeLayout::GpuExtruded, true),
            (Method::ZFail, VolumeLayout::Extruded, false),
            (Method::ZFail, VolumeLayout::Extruded, true),
            (Method::ZFail, VolumeLayout::GpuExtruded, false),
            (Method::ZFail, VolumeLayout::GpuExtruded, true),
        ]
        .map(|(method, layout, mirrored)| {
            let entry = if layout == VolumeLayout::GpuExtruded { "vs_volume_gpu" } else { "vs_volume_extruded" };
            // Counter-clockwise seen from outside is front, as the crate winds; a mirroring
            // transform turns that clockwise on screen.
            let front_face = if mirrored { wgpu::FrontFace::Cw } else { wgpu::FrontFace::Ccw };
            let state = states.volume_state(method);
            pass_pipeline(device, &config, "shadow volume pass", stage(entry, &homogeneous), front_face, state, None)
        });
        // The mask reads no uniforms, so an engine needs no bind group for it.
        let mask_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("shadow lighting mask"),
            bind_group_layouts: &[],
            immediate_size: 0,
        });
        let lighting_mask = pass_pipeline(
            device,
            &config,
            "shadow lighting mask",
            VertexStage { module: &module, layout: &mask_layout, entry: "vs_full_screen", buffers: &[] },
            wgpu::FrontFace::Ccw,
            stencil_equal_state(config.depth_format),
            Some(ColorOutput { entry: "fs_lit_mask", format: config.mask_format, blend: None }),
        );
        Ok(ShadowPasses { config, layout, depth_pre_pass, volume, lighting_mask })
    }

    pub fn config(&self) -> &PassConfig {
        &self.config
    }

    /// Group 0 of every pipeline of the passes: the per-draw uniform block at a dynamic offset.
    pub(crate) fn draw_layout(&self) -> &wgpu::BindGroupLayout {
        &self.layout
    }

    /// Checks that `camera` can be drawn with these passes: its depth convention is theirs, and
    /// points at infinity lie within its depth range unless depth is unclipped.
    ///
    /// # Errors
    /// [`PassError::DepthConventionMismatch`], [`PassError::FarPlaneClipsVolumes`].
    pub fn check_camera(&self, camera: &Camera) -> Result<(), PassError> {
        let convention = DepthConvention::of_camera(camera);
        if convention != self.config.depth {
            return Err(PassError::DepthConventionMismatch { camera: convention, passes: self.config.depth });
        }
        if self.config.unclipped_depth {
            return Ok(());
        }
        // Every direction in front of the eye lands on the same depth at infinity.
        let clip = camera.view_projection() * camera.view_direction().extend(0.0);
        let ndc = clip.z / clip.w;
        let window = if convention.clip_depth == ClipDepth::NegOneToOne { (ndc + 1.0) * 0.5 } else { ndc };
        if clip.w > 0.0 && (0.0..=1.0).contains(&window) { Ok(()) } else { Err(PassError::FarPlaneClipsVolumes) }
    }

    /// The depth-stencil state of a depth pre-pass the volume pass can follow: depth write on,
    /// compare [`DepthConvention::compare`], stencil untouched.
    pub fn depth_pre_pass_state(&self) -> wgpu::DepthStencilState {
        ShadowPassStates { config: self.config }.depth_pre_pass_state()
    }

    /// The volume pass's depth-stencil state for `method` (front faces counter-clockwise).
    pub fn volume_state(&self, method: Method) -> wgpu::DepthStencilState {
        ShadowPassStates { config: self.config }.volume_state(method)
    }

    /// The depth-stencil state for an engine's lighting pipelines: only where the stencil is 0
    /// (set the stencil reference to 0), on the pre-pass's surfaces (depth `Equal`), writing
    /// neither.
    pub fn lit_stencil_state(&self) -> wgpu::DepthStencilState {
        wgpu::DepthStencilState {
            format: self.config.depth_format,
            depth_write_enabled: Some(false),
            depth_compare: Some(wgpu::CompareFunction::Equal),
            stencil: lit_stencil(),
            bias: wgpu::DepthBiasState::default(),
        }
    }

    /// The clears of the render pass that starts a frame: depth to the far end, stencil to 0.
    pub fn depth_stencil_ops(&self) -> (wgpu::Operations<f32>, wgpu::Operations<u32>) {
        (
            wgpu::Operations {
                load: wgpu::LoadOp::Clear(self.config.depth.clear_value()),
                store: wgpu::StoreOp::Store,
            },
            wgpu::Operations { load: wgpu::LoadOp::Clear(0), store: wgpu::StoreOp::Store },
        )
    }

    /// Draws `draws` into depth (in a render pass with only the depth-stencil attachment).
    pub fn depth_pre_pass(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        uniforms: &mut DrawUniforms,
        pass: &mut wgpu::RenderPass<'_>,
        draws: &[DepthDraw<'_>],
    ) {
        let first = uniforms.push(device, queue, self, draws.iter().map(|d| (d.model_view_projection, Vec4::ZERO)));
        pass.set_pipeline(&self.depth_pre_pass);
        for (k, draw) in draws.iter().enumerate() {
            if draw.mesh.index_count == 0 {
                continue;
            }
            pass.set_bind_group(0, &uniforms.bind_group, &[uniforms.offset(first + k as u64)]);
            pass.set_vertex_buffer(0, draw.mesh.vertices.slice(..));
            pass.set_index_buffer(draw.mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..draw.mesh.index_count, 0, 0..1);
        }
    }

    /// Draws `draws` into the stencil, after the depth pre-pass, in a render pass with only the
    /// depth-stencil attachment of `target` pixels (width, height); scissor rectangles are
    /// clamped to it, and the scissor is the whole target again afterwards.
    ///
    /// # Errors
    /// [`PassError::DrawOutOfRange`] if a draw's range is not within its volume's indices
    /// (checked before anything is encoded).
    pub fn volume_pass(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        uniforms: &mut DrawUniforms,
        pass: &mut wgpu::RenderPass<'_>,
        target: (u32, u32),
        draws: &[VolumeDraw<'_>],
    ) -> Result<(), PassError> {
        for draw in draws {
            let index_count = draw.volume.ranges.total_indices() as u32;
            if draw.indices.start > draw.indices.end || draw.indices.end > index_count {
                return Err(PassError::DrawOutOfRange { indices: draw.indices.clone(), index_count });
            }
        }
        let first = uniforms.push(device, queue, self, draws.iter().map(|d| (d.model_view_projection, d.light)));
        let full = ScreenRect { x: 0, y: 0, width: target.0, height: target.1 };
        for (k, draw) in draws.iter().enumerate() {
            let scissor = draw.scissor.map_or(full, |s| s.intersect(&full));
            if draw.indices.is_empty() || scissor.is_empty() {
                continue;
            }
            pass.set_pipeline(&self.volume[volume_pipeline(draw.method, draw.volume.layout, draw.mirrored)]);
            pass.set_bind_group(0, &uniforms.bind_group, &[uniforms.offset(first + k as u64)]);
            pass.set_scissor_rect(scissor.x, scissor.y, scissor.width, scissor.height);
            pass.set_vertex_buffer(0, draw.volume.vertices.slice(..));
            pass.set_index_buffer(draw.volume.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(draw.indices.clone(), 0, 0..1);
        }
        if !full.is_empty() {
            pass.set_scissor_rect(0, 0, full.width, full.height);
        }
        Ok(())
    }

    /// [`volume_pass`](Self::volume_pass) for GPU-built volumes, drawn indirectly.
    ///
    /// # Errors
    /// [`PassError::IndirectOutOfRange`] if an indirect offset is not a multiple of 4 or its five
    /// arguments do not fit the buffer (checked before anything is encoded).
    #[allow(clippy::too_many_arguments)] // the device, queue, uniforms, pass, target and draws
    pub fn volume_pass_indirect(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        uniforms: &mut DrawUniforms,
        pass: &mut wgpu::RenderPass<'_>,
        target: (u32, u32),
        draws: &[IndirectVolumeDraw<'_>],
    ) -> Result<(), PassError> {
        for draw in draws {
            let end = draw.indirect_offset.checked_add(20);
            if !draw.indirect_offset.is_multiple_of(4) || end.is_none_or(|end| end > draw.indirect.size()) {
                return Err(PassError::IndirectOutOfRange {
                    offset: draw.indirect_offset,
                    buffer_size: draw.indirect.size(),
                });
            }
        }
        let first = uniforms.push(device, queue, self, draws.iter().map(|d| (d.model_view_projection, d.light)));
        let full = ScreenRect { x: 0, y: 0, width: target.0, height: target.1 };
        for (k, draw) in draws.iter().enumerate() {
            let scissor = draw.scissor.map_or(full, |s| s.intersect(&full));
            if scissor.is_empty() {
                continue;
            }
            pass.set_pipeline(&self.volume[volume_pipeline(draw.method, VolumeLayout::GpuExtruded, draw.mirrored)]);
            pass.set_bind_group(0, &uniforms.bind_group, &[uniforms.offset(first + k as u64)]);
            pass.set_scissor_rect(scissor.x, scissor.y, scissor.width, scissor.height);
            pass.set_vertex_buffer(0, draw.vertices.slice(..));
            pass.set_index_buffer(draw.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed_indirect(draw.indirect, draw.indirect_offset);
        }
        if !full.is_empty() {
            pass.set_scissor_rect(0, 0, full.width, full.height);
        }
        Ok(())
    }

    /// Writes 1 into the mask target wherever the stencil is 0 (lit), nothing elsewhere, in a
    /// render pass with the [`PassConfig::mask_format`] colour target and the depth-stencil
    /// attachment.
    pub fn lighting_mask(&self, pass: &mut wgpu::RenderPass<'_>) {
        pass.set_pipeline(&self.lighting_mask);
        pass.set_stencil_reference(0);
        pass.draw(0..3, 0..1);
    }
}

/// The depth-stencil states, for a configuration.
struct ShadowPassStates {
    config: PassConfig,
}

impl ShadowPassStates {
    fn depth_pre_pass_state(&self) -> wgpu::DepthStencilState {
        wgpu::DepthStencilState {
            format: self.config.depth_format,
            depth_write_enabled: Some(true),
            depth_compare: Some(self.config.depth.compare()),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        }
    }

    fn volume_state(&self, method: Method) -> wgpu::DepthStencilState {
        wgpu::DepthStencilState {
            format: self.config.depth_format,
            depth_write_enabled: Some(false),
            depth_compare: Some(self.config.depth.compare()),
            stencil: volume_stencil(method),
            bias: wgpu::DepthBiasState::default(),
        }
    }
}

/// The volume pass's two-sided stencil: one draw, both windings, wrapping.
/// z-pass: front faces increment and back faces decrement where the depth test passes.
/// z-fail: back faces increment and front faces decrement where it fails.
pub fn volume_stencil(method: Method) -> wgpu::StencilState {
    use wgpu::StencilOperation::{DecrementWrap, IncrementWrap, Keep};
    let face = |pass_op, depth_fail_op| wgpu::StencilFaceState {
        compare: wgpu::CompareFunction::Always,
        fail_op: Keep,
        depth_fail_op,
        pass_op,
    };
    let (front, back) = match method {
        Method::ZPass => (face(IncrementWrap, Keep), face(DecrementWrap, Keep)),
        Method::ZFail => (face(Keep, DecrementWrap), face(Keep, IncrementWrap)),
    };
    wgpu::StencilState { front, back, read_mask: 0xff, write_mask: 0xff }
}

/// The lighting's stencil: draw only where the stencil equals the reference, 0.
pub fn lit_stencil() -> wgpu::StencilState {
    let face = wgpu::StencilFaceState { compare: wgpu::CompareFunction::Equal, ..wgpu::StencilFaceState::IGNORE };
    wgpu::StencilState { front: face, back: face, read_mask: 0xff, write_mask: 0 }
}

/// The `GL_DEPTH` override of `passes.wgsl` for `config`: every pipeline that must tie the
/// pre-pass depth compiles its vertex stage with it.
pub(crate) fn gl_depth_constant(config: &PassConfig) -> [(&'static str, f64); 1] {
    [("GL_DEPTH", if config.depth.clip_depth == ClipDepth::NegOneToOne { 1.0 } else { 0.0 })]
}

/// The vertex stage of a pipeline drawn with the passes: a module starting with
/// [`PASSES_SHADER`], its pipeline layout, the entry point and its vertex buffers.
#[derive(Clone, Copy)]
pub(crate) struct VertexStage<'a> {
    pub(crate) module: &'a wgpu::ShaderModule,
    pub(crate) layout: &'a wgpu::PipelineLayout,
    pub(crate) entry: &'a str,
    pub(crate) buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
}

/// A pipeline's one colour target: `entry` of the vertex stage's module writes `format`,
/// blended by `blend`.
#[derive(Clone, Copy)]
pub(crate) struct ColorOutput<'a> {
    pub(crate) entry: &'a str,
    pub(crate) format: wgpu::TextureFormat,
    pub(crate) blend: Option<wgpu::BlendState>,
}

/// A pipeline of the passes, or one of the package's own drawn beside them (skinned casters,
/// the demo's shading): nothing culled (the volume pass needs both windings in one draw), depth
/// clipped or clamped and clip depth remapped as `config` says, and no colour target unless
/// `color` names one.
pub(crate) fn pass_pipeline(
    device: &wgpu::Device,
    config: &PassConfig,
    label: &str,
    vertex: VertexStage<'_>,
    front_face: wgpu::FrontFace,
    depth_stencil: wgpu::DepthStencilState,
    color: Option<ColorOutput<'_>>,
) -> wgpu::RenderPipeline {
    let gl_depth = gl_depth_constant(config);
    let targets = color.map(|c| {
        [Some(wgpu::ColorTargetState { format: c.format, blend: c.blend, write_mask: wgpu::ColorWrites::ALL })]
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: Some(vertex.layout),
        vertex: wgpu::VertexState {
            module: vertex.module,
            entry_point: Some(vertex.entry),
            compilation_options: wgpu::PipelineCompilationOptions { constants: &gl_depth, ..Default::default() },
            buffers: vertex.buffers,
        },
        primitive: wgpu::PrimitiveState {
            front_face,
            cull_mode: None,
            unclipped_depth: config.unclipped_depth,
            ..Default::default()
        },
        depth_stencil: Some(depth_stencil),
        multisample: wgpu::MultisampleState::default(),
        fragment: color.zip(targets.as_ref()).map(|(c, targets)| wgpu::FragmentState {
            module: vertex.module,
            entry_point: Some(c.entry),
            compilation_options: Default::default(),
            targets,
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// A full-screen draw where the stencil equals the reference: depth neither tested nor written.
pub(crate) fn stencil_equal_state(depth_format: wgpu::TextureFormat) -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format: depth_format,
        depth_write_enabled: Some(false),
        depth_compare: Some(wgpu::CompareFunction::Always),
        stencil: lit_stencil(),
        bias: wgpu::DepthBiasState::default(),
    }
}

/// A [`FramePlan`]'s volumes on the GPU, with each draw's method, mirroring, scissor,
/// transform and object-space light: [`PlanVolumes::draws`] goes to
/// [`ShadowPasses::volume_pass`]. Both of the plan's layouts:
/// - `Layout::Cpu`: each draw's CPU-extruded volume (object space);
/// - `Layout::Gpu`: one buffer of `2N` vertices per caster, shared by its draws, and per draw
///   its indices (a draw whose light has extra far vertices gets its own copy of the `2N`
///   vertices followed by them); the vertex shader extrudes with the draw's object-space light.
///
/// Buffers are kept per caster and per (instance, light) pair and uploaded again only when the
/// plan's change flags (`DrawPlan::vertices_changed`, `DrawPlan::indices_changed`) say so, so
/// call [`upload`](Self::upload) for every light of every planned frame.
#[derive(Debug, Default)]
pub struct PlanVolumes {
    /// Per caster (GPU layout): its `2N` vertices.
    casters: Vec<Option<CasterBuffer>>,
    /// Per (instance, light) pair drawn so far.
    volumes: std::collections::HashMap<(u32, u32), UploadedVolume>,
    draws: Vec<PlannedDraw>,
    uploads: usize,
    /// Counts calls to `upload`.
    call: u64,
}

#[derive(Debug)]
struct CasterBuffer {
    buffer: wgpu::Buffer,
    count: usize,
    /// The `upload` call that wrote it.
    call: u64,
}

#[derive(Clone, Debug)]
struct PlannedDraw {
    pair: (u32, u32),
    indices: Range<u32>,
    method: Method,
    mirrored: bool,
    scissor: Option<ScreenRect>,
    model_view_projection: Mat4,
    light: Vec4,
}

impl PlanVolumes {
    pub fn new() -> PlanVolumes {
        PlanVolumes::default()
    }

    /// Makes `light`'s draws in `plan` (planned for `scene`) ready, uploading what changed, for
    /// a camera whose view-projection is `view_projection` (the matrix the depth pre-pass
    /// uses).
    ///
    /// # Errors
    /// [`PassError::Scene`] if a draw names an instance or light `scene` does not have (a plan
    /// made for another scene); [`PassError::Volume`] for an inconsistent volume.
    pub fn upload(
        &mut self,
        device: &wgpu::Device,
        scene: &Scene,
        plan: &FramePlan,
        light: LightId,
        view_projection: Mat4,
    ) -> Result<(), PassError> {
        self.draws.clear();
        self.uploads = 0;
        self.call += 1;
        let gpu_layout = plan.layout() == Layout::Gpu;
        for draw in plan.draws(light) {
            let (_, transform) = scene.instance(draw.instance).ok_or(SceneError::UnknownInstance(draw.instance.0))?;
            let pair = (draw.instance.0, draw.light.0);
            let object_light = if gpu_layout {
                scene.object_space_light(draw.instance, draw.light)?.homogeneous()
            } else {
                Vec4::ZERO
            };
            let stale = draw.vertices_changed || draw.indices_changed || !self.volumes.contains_key(&pair);
            if stale {
                let volume = if gpu_layout {
                    self.gpu_layout_volume(device, plan, draw)?
                } else {
                    UploadedVolume::from_volume_buffers(device, plan.volume(draw))?
                };
                self.volumes.insert(pair, volume);
                self.uploads += 1;
            }
            self.draws.push(PlannedDraw {
                pair,
                indices: draw.indices.start as u32..draw.indices.end as u32,
                method: method_of(draw),
                mirrored: draw.mirrored,
                scissor: draw.scissor,
                model_view_projection: view_projection * Mat4::from(transform),
                light: object_light,
            });
        }
        Ok(())
    }

    /// A GPU-layout draw's volume over its caster's shared `2N` vertices (uploaded when they
    /// changed).
    fn gpu_layout_volume(
        &mut self,
        device: &wgpu::Device,
        plan: &FramePlan,
        draw: &DrawPlan,
    ) -> Result<UploadedVolume, PassError> {
        let shared = plan.caster_vertices(draw.caster);
        let per_light = plan.volume_indices(draw);
        let caster = draw.caster.0 as usize;
        if self.casters.len() <= caster {
            self.casters.resize_with(caster + 1, || None);
        }
        // Once per caster and call, whichever of its draws comes first.
        let vertices = match &self.casters[caster] {
            Some(c) if c.count == shared.len() && (c.call == self.call || !draw.vertices_changed) => c.buffer.clone(),
            _ => {
                if let Some(vertex) = shared.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
                    return Err(VolumeError::NonFiniteVertex { vertex }.into());
                }
                let usage = wgpu::BufferUsages::VERTEX;
                let buffer = init_buffer(device, "caster 2N vertices", bytemuck::cast_slice(shared), usage);
                self.casters[caster] =
                    Some(CasterBuffer { buffer: buffer.clone(), count: shared.len(), call: self.call });
                self.uploads += 1;
                buffer
            }
        };
        if !per_light.extra_vertices().is_empty() {
            return UploadedVolume::from_gpu_layout(device, shared, per_light);
        }
        check_volume(shared.len(), per_light.indices(), per_light.ranges())?;
        Ok(UploadedVolume {
            vertices,
            indices: init_buffer(
                device,
                "volume indices",
                bytemuck::cast_slice(per_light.indices()),
                wgpu::BufferUsages::INDEX,
            ),
            layout: VolumeLayout::GpuExtruded,
            ranges: per_light.ranges(),
        })
    }

    /// Buffers the last [`upload`](Self::upload) created (0 for a frame where nothing changed).
    pub fn uploads(&self) -> usize {
        self.uploads
    }

    /// Frees every buffer (they are uploaded again as needed).
    pub fn clear(&mut self) {
        self.casters.clear();
        self.volumes.clear();
        self.draws.clear();
    }

    /// The draws of the last [`upload`](Self::upload), in the plan's order.
    pub fn draws(&self) -> Vec<VolumeDraw<'_>> {
        self.draws
            .iter()
            .map(|d| VolumeDraw {
                volume: &self.volumes[&d.pair],
                indices: d.indices.clone(),
                method: d.method,
                mirrored: d.mirrored,
                scissor: d.scissor,
                model_view_projection: d.model_view_projection,
                light: d.light,
            })
            .collect()
    }
}

/// The stencil method of a planned draw.
pub fn method_of(draw: &DrawPlan) -> Method {
    if draw.method == shadow_volume::volume::Caps::ZPass { Method::ZPass } else { Method::ZFail }
}

/// Reads a texture back (row 0 at the top, rows unpadded): `aspect` of `texture`, which must
/// have `COPY_SRC` usage, at `bytes_per_texel` (1 for a stencil aspect or an `R8Unorm` mask, 4
/// for `Depth32Float` depth). Not on wgpu's GL backend for depth-stencil textures
/// ([`Gpu::stencil_copies`]).
pub fn read_texture(
    gpu: &Gpu,
    texture: &wgpu::Texture,
    aspect: wgpu::TextureAspect,
    bytes_per_texel: u32,
) -> Result<Vec<u8>, GpuError> {
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    let readback = Readback::copy(&gpu.device, &mut encoder, texture, aspect, bytes_per_texel);
    gpu.queue.submit([encoder.finish()]);
    readback.read(gpu)
}
