//! Drawing `shadow-volume`'s volumes with wgpu. An engine calls the passes of [`passes`]
//! inside its own frame: depth pre-pass, volume pass (per draw: z-pass or z-fail, mirrored,
//! scissored; CPU-built, GPU-layout or GPU-built volumes, the latter drawn indirectly) and
//! lighting mask, for either stencil format, reverse-Z or GL depth, and whole
//! `scene::FramePlan`s. GPU silhouettes are built by [`gpu_silhouette`] (many lights:
//! [`gpu_silhouette_batch`]; skinned casters: [`skinned_silhouette`]).
//!
//! The offscreen demo, [`Renderer`], is one user of those passes: it draws a scene into depth
//! and its volume into the stencil with them (reverse-Z infinite projection, depth clipped),
//! then shades in colour with [`ShadowPasses::lit_stencil_state`] (ambient everywhere, the light
//! added where the stencil is 0), and reads colour, stencil and depth back so that they can be
//! compared with the crate's CPU rasterizer (see `tests/stencil.rs`).
//!
//! Volumes come in two layouts, both drawn as they are:
//! - [`Volume::GpuExtruded`]: the light-independent 2N vertices of
//!   `ShadowCaster::write_extrusion_vertices` (w = 1 copies, then w = 0 copies), the light's
//!   extra far vertices after them (`VolumeIndexBuffer::extra_vertices`, usually none), and
//!   per-light indices from `ShadowCaster::build_indices`; the vertex shader extrudes.
//! - [`Volume::Extruded`]: vertices already extruded on the CPU (`VolumeBuffers`, or a `.svol`
//!   entry's zero-copy views).
//!
//! A skinned caster ([`skinned`]) is drawn with [`Renderer::render_skinned`]: the 2N vertices in
//! the base pose with every influence set of their joints and weights
//! (`shadow_volume::pose::gpu`), skinned in the vertex shader as `Skin::apply` skins, over
//! indices from CPU facing on CPU-skinned positions.
#![forbid(unsafe_code)]

use std::fmt;

use glam::{Mat4, Vec3};
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, VolumeBuildError, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::Mesh;
use shadow_volume::verify::compare::{Method, ProjectionKind, View, depth_pass, draw_volume};
use shadow_volume::verify::raster::{Framebuffer, RasterError};
use shadow_volume::verify::run::{default_ground_y, ground_quad};
use shadow_volume::volume::{Caps, ExtrusionVertices, HVertex, VolumeIndexBuffer, VolumeRanges};
use wgpu::util::DeviceExt;

mod compute;
use passes::{
    ColorOutput, DepthConvention, DepthDraw, DrawUniforms, GpuMesh, PASSES_SHADER, PassConfig, PassError, ShadowPasses,
    UploadedVolume, VertexStage, VolumeDraw, VolumeLayout, pass_pipeline,
};
pub use passes::{lit_stencil, volume_stencil};

pub mod gpu_silhouette;
pub mod gpu_silhouette_batch;
pub mod gpu_silhouette_set;
pub mod skinned_silhouette;

/// The demo's shading (ambient, lighting, the stencil readback where it cannot be copied), to
/// follow [`passes::PASSES_SHADER`] ([`shader_source`]).
pub const SHADER: &str = include_str!("shadow.wgsl");

pub mod passes;
pub mod skinned;
pub use skinned::{SkinnedCaster, SkinnedPipelines, SkinnedVolume};

/// Why nothing could be drawn.
#[derive(Debug)]
pub struct GpuError(pub String);

impl fmt::Display for GpuError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for GpuError {}

impl From<PassError> for GpuError {
    fn from(error: PassError) -> GpuError {
        GpuError(error.to_string())
    }
}

/// A device and queue on the first adapter found: Vulkan (lavapipe on a machine without a
/// GPU), then OpenGL ES (llvmpipe through EGL).
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    /// `Depth32FloatStencil8` where the adapter has it (f32 depth, as the CPU rasterizer
    /// keeps), else `Depth24PlusStencil8`.
    pub depth_format: wgpu::TextureFormat,
    /// Whether the stencil can be copied to a buffer (not on wgpu's GL backend); if not, it is
    /// read back through a colour target, one draw per stencil value.
    pub stencil_copies: bool,
}

impl fmt::Debug for Gpu {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Gpu").field("info", &self.info).field("depth_format", &self.depth_format).finish()
    }
}

impl Gpu {
    pub fn new() -> Result<Gpu, GpuError> {
        let mut tried = Vec::new();
        for backends in [wgpu::Backends::VULKAN, wgpu::Backends::GL] {
            match pollster::block_on(Gpu::on(backends)) {
                Ok(gpu) => return Ok(gpu),
                Err(why) => tried.push(format!("{backends:?}: {why}")),
            }
        }
        Err(GpuError(format!("no wgpu adapter ({})", tried.join("; "))))
    }

    /// A device on `backends` only.
    pub async fn on(backends: wgpu::Backends) -> Result<Gpu, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions::default())
            .await
            .map_err(|e| GpuError(e.to_string()))?;
        let wanted = wgpu::Features::DEPTH32FLOAT_STENCIL8 | wgpu::Features::DEPTH_CLIP_CONTROL;
        let features = adapter.features() & wanted;
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("shadow-volume"),
                required_features: features,
                required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
                ..Default::default()
            })
            .await
            .map_err(|e| GpuError(e.to_string()))?;
        let depth_format = if features.contains(wgpu::Features::DEPTH32FLOAT_STENCIL8) {
            wgpu::TextureFormat::Depth32FloatStencil8
        } else {
            wgpu::TextureFormat::Depth24PlusStencil8
        };
        let stencil_copies =
            adapter.get_downlevel_capabilities().flags.contains(wgpu::DownlevelFlags::DEPTH_TEXTURE_AND_BUFFER_COPIES);
        Ok(Gpu { device, queue, info: adapter.get_info(), depth_format, stencil_copies })
    }
}

/// The scene drawn into depth and lit: positions and triangle indices (casters and receivers).
#[derive(Clone, Copy, Debug)]
pub struct Scene<'a> {
    pub positions: &'a [Vec3],
    pub indices: &'a [u32],
    /// A reverse-Z projection (depth 1 at the near plane, 0 at infinity) times the view.
    pub view_projection: Mat4,
    pub light: Light,
}

/// A shadow volume's triangles, drawn as they are given.
#[derive(Clone, Copy, Debug)]
pub enum Volume<'a> {
    /// The 2N-vertex layout and the light's extra far vertices (drawn as vertices 2N and on),
    /// extruded by the vertex shader.
    GpuExtruded { vertices: &'a [HVertex], extra_vertices: &'a [HVertex], indices: &'a [u32] },
    /// Vertices already extruded (w = 0 at infinity).
    Extruded { vertices: &'a [HVertex], indices: &'a [u32] },
}

/// What a frame left behind, row 0 at the top: RGBA8 colour, the 8-bit stencil, and the depth
/// when it is f32 (`Depth24PlusStencil8` depth cannot be copied out).
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub color: Vec<u8>,
    pub stencil: Vec<u8>,
    pub depth: Option<Vec<f32>>,
}

impl Frame {
    /// Writes the colour as a PNG.
    pub fn write_png(&self, path: impl AsRef<std::path::Path>) -> Result<(), Box<dyn std::error::Error>> {
        let mut encoder = png::Encoder::new(std::fs::File::create(path)?, self.width, self.height);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.write_header()?.write_image_data(&self.color)?;
        Ok(())
    }
}

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const STENCIL_VALUE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;

/// The offscreen demo's pipelines: the engine passes of [`passes`] (reverse-Z, depth clipped)
/// and the demo's colour shading on top of them.
///
/// A frame is two render passes, as an engine's would be: the depth pre-pass and the volume pass
/// ([`ShadowPasses`], depth-stencil only), then colour, which loads that depth and stencil:
/// ambient on every surface (depth `Equal`), then the light added where the stencil is 0
/// ([`ShadowPasses::lit_stencil_state`]).
#[derive(Debug)]
pub struct Renderer {
    pub(crate) passes: ShadowPasses,
    shading: Shading,
    stencil_value: wgpu::RenderPipeline,
}

/// The demo's colour pipelines for one vertex layout: ambient, then the light added.
#[derive(Debug)]
pub(crate) struct Shading {
    pub(crate) ambient: wgpu::RenderPipeline,
    pub(crate) lit: wgpu::RenderPipeline,
}

impl Shading {
    /// `vertex` (an entry point returning `SceneOut` of `shadow.wgsl`, its pipeline layout's
    /// group 0 the passes' draw uniforms), with the passes' states.
    pub(crate) fn new(device: &wgpu::Device, passes: &ShadowPasses, vertex: VertexStage<'_>) -> Shading {
        let pipeline = |label: &str, entry, blend, depth_stencil| {
            let color = ColorOutput { entry, format: COLOR_FORMAT, blend };
            // The pre-pass's surfaces again, wound and clipped as the pre-pass.
            pass_pipeline(device, passes.config(), label, vertex, wgpu::FrontFace::Ccw, depth_stencil, Some(color))
        };
        // Ambient everywhere the pre-pass drew: its depth, stencil ignored.
        let ambient_state =
            wgpu::DepthStencilState { stencil: wgpu::StencilState::default(), ..passes.lit_stencil_state() };
        let add = wgpu::BlendState {
            color: wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::One,
                dst_factor: wgpu::BlendFactor::One,
                operation: wgpu::BlendOperation::Add,
            },
            alpha: wgpu::BlendComponent::REPLACE,
        };
        Shading {
            ambient: pipeline("ambient", "fs_ambient", None, ambient_state),
            lit: pipeline("lighting", "fs_lit", Some(add), passes.lit_stencil_state()),
        }
    }
}

/// Where [`Renderer::render_frame`] lets a caller draw its own parts of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Stage {
    /// In the depth pre-pass, after the scene.
    Depth,
    /// The volume pass.
    Volume,
    /// The colour pass's ambient, after the scene's.
    Ambient,
    /// The colour pass's lighting, after the scene's.
    Lit,
}

/// The one volume of a frame of [`Renderer::render_volume`].
pub(crate) enum FrameVolume<'a> {
    Direct(VolumeDraw<'a>),
    /// Built on the GPU, its index count never read by the CPU.
    Indirect(passes::IndirectVolumeDraw<'a>),
}

/// The WGSL module of the demo's pipelines: the passes' shader, then the demo's shading.
pub fn shader_source() -> String {
    format!("{PASSES_SHADER}\n{SHADER}")
}

/// Vertex buffer 0 of the scene: `Vec3` positions.
pub(crate) const POSITIONS: wgpu::VertexBufferLayout<'static> = wgpu::VertexBufferLayout {
    array_stride: 12,
    step_mode: wgpu::VertexStepMode::Vertex,
    attributes: &wgpu::vertex_attr_array![0 => Float32x3],
};

impl Renderer {
    pub fn new(gpu: &Gpu) -> Renderer {
        let device = &gpu.device;
        let config = |depth_format| PassConfig {
            depth_format,
            depth: DepthConvention::REVERSE_Z,
            // Clipped, as the CPU rasterizer (and OpenGL) clips: the infinite reverse-Z
            // projection keeps points at infinity in range.
            unclipped_depth: false,
            mask_format: wgpu::TextureFormat::R8Unorm,
        };
        // `Gpu::new` only picks a format its device has; a hand-made `Gpu` with another falls
        // back to `Depth24PlusStencil8`, which every device has.
        let passes = ShadowPasses::new(device, config(gpu.depth_format)).unwrap_or_else(|_| {
            ShadowPasses::new(device, config(wgpu::TextureFormat::Depth24PlusStencil8))
                .unwrap_or_else(|e| unreachable!("Depth24PlusStencil8, clipped depth: {e}"))
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("shadow.wgsl"),
            source: wgpu::ShaderSource::Wgsl(shader_source().into()),
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("shading"),
            bind_group_layouts: &[Some(passes.draw_layout())],
            immediate_size: 0,
        });
        let positions = [Some(POSITIONS)];
        let shading = Shading::new(
            device,
            &passes,
            VertexStage { module: &module, layout: &layout, entry: "vs_shade", buffers: &positions },
        );
        let no_bindings = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("stencil value"),
            bind_group_layouts: &[],
            immediate_size: 0,
        });
        let levels = [Some(wgpu::VertexBufferLayout {
            array_stride: 4,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &wgpu::vertex_attr_array![0 => Float32],
        })];
        let stencil_value = pass_pipeline(
            device,
            passes.config(),
            "stencil value",
            VertexStage { module: &module, layout: &no_bindings, entry: "vs_stencil_value", buffers: &levels },
            wgpu::FrontFace::Ccw,
            passes::stencil_equal_state(passes.config().depth_format),
            Some(ColorOutput { entry: "fs_stencil_value", format: STENCIL_VALUE_FORMAT, blend: None }),
        );
        Renderer { passes, shading, stencil_value }
    }

    /// The engine passes the frames are drawn with.
    pub fn passes(&self) -> &ShadowPasses {
        &self.passes
    }

    /// Draws `scene` with `volume` (its z-pass or z-fail index range, as `method` needs) and
    /// reads back colour and stencil. Fails on an empty frame, or a volume with an index out of
    /// range, a partial triangle or a non-finite vertex.
    pub fn render(
        &self,
        gpu: &Gpu,
        width: u32,
        height: u32,
        scene: &Scene<'_>,
        volume: Volume<'_>,
        method: Method,
    ) -> Result<Frame, GpuError> {
        let (layout, vertices, extra_vertices, indices) = match volume {
            Volume::GpuExtruded { vertices, extra_vertices, indices } => {
                (VolumeLayout::GpuExtruded, vertices, extra_vertices, indices)
            }
            Volume::Extruded { vertices, indices } => (VolumeLayout::Extruded, vertices, &[][..], indices),
        };
        let index_count = u32::try_from(indices.len()).map_err(|_| PassError::TooManyIndices(indices.len()))?;
        // Drawn whole: the caller gave the range `method` draws.
        let ranges = VolumeRanges { side_indices: index_count, ..VolumeRanges::default() };
        let uploaded = UploadedVolume::from_parts(&gpu.device, layout, vertices, extra_vertices, indices, ranges)?;
        let draw = VolumeDraw {
            volume: &uploaded,
            indices: 0..index_count,
            method,
            mirrored: false,
            scissor: None,
            model_view_projection: scene.view_projection,
            light: scene.light.homogeneous(),
        };
        self.render_volume(gpu, width, height, scene, FrameVolume::Direct(draw))
    }

    /// One frame whose volume pass draws `volume` alone.
    pub(crate) fn render_volume(
        &self,
        gpu: &Gpu,
        width: u32,
        height: u32,
        scene: &Scene<'_>,
        volume: FrameVolume<'_>,
    ) -> Result<Frame, GpuError> {
        let (device, queue, target) = (&gpu.device, &gpu.queue, (width, height));
        self.render_frame(gpu, width, height, scene, |stage, pass, uniforms| match (stage, &volume) {
            (Stage::Volume, FrameVolume::Direct(draw)) => {
                self.passes.volume_pass(device, queue, uniforms, pass, target, std::slice::from_ref(draw))
            }
            (Stage::Volume, FrameVolume::Indirect(draw)) => {
                self.passes.volume_pass_indirect(device, queue, uniforms, pass, target, std::slice::from_ref(draw))
            }
            _ => Ok(()),
        })
    }

    /// One offscreen frame of `scene`, read back: the depth pre-pass and the volume pass
    /// ([`ShadowPasses`]), then the colour pass (ambient, then light where the stencil is 0).
    /// `draw` adds the caller's parts at each [`Stage`]; the volume is all its own.
    pub(crate) fn render_frame(
        &self,
        gpu: &Gpu,
        width: u32,
        height: u32,
        scene: &Scene<'_>,
        mut draw: impl FnMut(Stage, &mut wgpu::RenderPass<'_>, &mut DrawUniforms) -> Result<(), PassError>,
    ) -> Result<Frame, GpuError> {
        if width == 0 || height == 0 {
            return Err(GpuError(format!("empty frame {width}×{height}")));
        }
        let (device, queue) = (&gpu.device, &gpu.queue);
        let depth_format = self.passes.config().depth_format;
        let error_scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mesh = GpuMesh::new(device, scene.positions, scene.indices)?;
        let mut uniforms = DrawUniforms::new(device, &self.passes, 16);
        let color = frame_texture(device, width, height, "colour", COLOR_FORMAT);
        let depth_stencil = frame_texture(device, width, height, "depth-stencil", depth_format);
        let (color_view, depth_view) =
            (color.create_view(&Default::default()), depth_stencil.create_view(&Default::default()));
        let mut encoder = device.create_command_encoder(&Default::default());
        {
            let clears = Some(self.passes.depth_stencil_ops());
            let mut pass = begin_pass(&mut encoder, "depth and volumes", None, &depth_view, clears);
            let depth_draw = DepthDraw { mesh: &mesh, model_view_projection: scene.view_projection };
            self.passes.depth_pre_pass(device, queue, &mut uniforms, &mut pass, &[depth_draw]);
            draw(Stage::Depth, &mut pass, &mut uniforms)?;
            draw(Stage::Volume, &mut pass, &mut uniforms)?;
        }
        {
            let background = wgpu::Color { r: 0.05, g: 0.06, b: 0.08, a: 1.0 };
            let mut pass = begin_pass(&mut encoder, "shading", Some((&color_view, background)), &depth_view, None);
            pass.set_stencil_reference(0);
            let light = scene.light.homogeneous();
            for (pipeline, stage) in [(&self.shading.ambient, Stage::Ambient), (&self.shading.lit, Stage::Lit)] {
                if mesh.index_count > 0 {
                    pass.set_pipeline(pipeline);
                    uniforms.bind_one(device, queue, &self.passes, &mut pass, scene.view_projection, light);
                    pass.set_vertex_buffer(0, mesh.vertices.slice(..));
                    pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..mesh.index_count, 0, 0..1);
                }
                draw(stage, &mut pass, &mut uniforms)?;
            }
        }
        let color_readback = Readback::copy(device, &mut encoder, &color, wgpu::TextureAspect::All, 4);
        let stencil_readback = if gpu.stencil_copies {
            Readback::copy(device, &mut encoder, &depth_stencil, wgpu::TextureAspect::StencilOnly, 1)
        } else {
            // One full-screen draw per stencil value k, stencil test `Equal` k, writing k / 255.
            let values = frame_texture(device, width, height, "stencil values", STENCIL_VALUE_FORMAT);
            let values_view = values.create_view(&Default::default());
            let levels: Vec<f32> = (0..=255u8).map(|k| f32::from(k) / 255.0).collect();
            let levels = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("stencil levels"),
                contents: bytemuck::cast_slice(&levels),
                usage: wgpu::BufferUsages::VERTEX,
            });
            {
                let mut pass = begin_pass(
                    &mut encoder,
                    "stencil values",
                    Some((&values_view, wgpu::Color::BLACK)),
                    &depth_view,
                    None,
                );
                pass.set_pipeline(&self.stencil_value);
                for k in 0..=255u32 {
                    pass.set_stencil_reference(k);
                    pass.set_vertex_buffer(0, levels.slice(u64::from(k) * 4..));
                    pass.draw(0..3, 0..1);
                }
            }
            Readback::copy(device, &mut encoder, &values, wgpu::TextureAspect::All, 1)
        };
        let depth_readback = (gpu.stencil_copies && depth_format == wgpu::TextureFormat::Depth32FloatStencil8)
            .then(|| Readback::copy(device, &mut encoder, &depth_stencil, wgpu::TextureAspect::DepthOnly, 4));
        queue.submit([encoder.finish()]);
        if let Some(error) = pollster::block_on(error_scope.pop()) {
            return Err(GpuError(format!("wgpu validation: {error}")));
        }
        let depth = match depth_readback {
            Some(readback) => Some(bytemuck::pod_collect_to_vec(&readback.read(gpu)?)),
            None => None,
        };
        Ok(Frame { width, height, color: color_readback.read(gpu)?, stencil: stencil_readback.read(gpu)?, depth })
    }
}

/// A render pass of the offscreen frame: `color` (cleared to its colour) if any, and the
/// depth-stencil attachment with `clears` (depth, stencil), or loaded.
fn begin_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    color: Option<(&wgpu::TextureView, wgpu::Color)>,
    depth_view: &wgpu::TextureView,
    clears: Option<(wgpu::Operations<f32>, wgpu::Operations<u32>)>,
) -> wgpu::RenderPass<'e> {
    let (depth_ops, stencil_ops) = clears.unwrap_or((
        wgpu::Operations { load: wgpu::LoadOp::Load, store: wgpu::StoreOp::Store },
        wgpu::Operations { load: wgpu::LoadOp::Load, store: wgpu::StoreOp::Store },
    ));
    let color_attachment = color.map(|(view, clear)| wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target: None,
        ops: wgpu::Operations { load: wgpu::LoadOp::Clear(clear), store: wgpu::StoreOp::Store },
    });
    // No colour: no attachment slot at all, as the depth-only pipelines have none.
    let color_attachments: Vec<_> = color_attachment.into_iter().map(Some).collect();
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &color_attachments,
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: depth_view,
            depth_ops: Some(depth_ops),
            stencil_ops: Some(stencil_ops),
        }),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// A `width × height` texture that a frame renders into and reads back.
fn frame_texture(
    device: &wgpu::Device,
    width: u32,
    height: u32,
    label: &str,
    format: wgpu::TextureFormat,
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
        texture_binding_view_dimension: None,
    })
}

/// A texture copied into a mappable buffer with rows padded to 256 bytes.
struct Readback {
    buffer: wgpu::Buffer,
    row_bytes: u32,
    padded_row_bytes: u32,
    rows: u32,
}

impl Readback {
    fn copy(
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        texture: &wgpu::Texture,
        aspect: wgpu::TextureAspect,
        bytes_per_texel: u32,
    ) -> Readback {
        let row_bytes = texture.width() * bytes_per_texel;
        let padded_row_bytes = row_bytes.next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let rows = texture.height();
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: u64::from(padded_row_bytes) * u64::from(rows),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo { texture, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect },
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded_row_bytes),
                    rows_per_image: Some(rows),
                },
            },
            texture.size(),
        );
        Readback { buffer, row_bytes, padded_row_bytes, rows }
    }

    /// Waits for the copy and strips the row padding.
    fn read(self, gpu: &Gpu) -> Result<Vec<u8>, GpuError> {
        let mapped = compute::wait_mapped(gpu, &self.buffer)?;
        let mut out = Vec::with_capacity((self.row_bytes * self.rows) as usize);
        for row in mapped.chunks_exact(self.padded_row_bytes as usize) {
            out.extend_from_slice(&row[..self.row_bytes as usize]);
        }
        Ok(out)
    }
}

/// One light's volume in the GPU layout: indices over the 2N shared vertices followed by
/// `extra_vertices` (far vertices `(L + D, 0)` for edges at infinity split at their bisector `D`;
/// empty for most lights).
#[derive(Clone, Debug, PartialEq)]
pub struct GpuVolume {
    pub indices: Vec<u32>,
    pub extra_vertices: Vec<HVertex>,
}

/// A caster on a ground quad, as `shadow-volume verify` draws it, with everything both the GPU
/// and the CPU rasterizer need for one light.
#[derive(Debug)]
pub struct ShadowScene {
    pub caster: ShadowCaster,
    /// The caster's mesh (as renumbered for casting) followed by the ground.
    pub positions: Vec<Vec3>,
    pub indices: Vec<u32>,
    /// The 2N-vertex GPU layout of the caster.
    pub extrusion: ExtrusionVertices,
}

impl ShadowScene {
    /// `mesh` on its ground. Fails if the ground does not fit f32, or the merged mesh is too
    /// large.
    pub fn new(mesh: &Mesh) -> Result<ShadowScene, GpuError> {
        let caster = ShadowCaster::new(mesh);
        let bounds = caster.mesh().bounds();
        let ground = ground_quad(bounds.center(), bounds.size().length() * 30.0, default_ground_y(&bounds))
            .map_err(|e| GpuError(format!("the ground: {e}")))?;
        let merged = Mesh::merge(&[caster.mesh().clone(), ground]).map_err(|e| GpuError(format!("the scene: {e}")))?;
        let indices = merged.triangles().iter().flatten().copied().collect();
        let extrusion = caster.to_extrusion_vertices();
        Ok(ShadowScene { positions: merged.positions().to_vec(), indices, caster, extrusion })
    }

    /// The scene for the GPU under `view` and `light`.
    pub fn scene<'a>(&'a self, view: &View, light: Light) -> Scene<'a> {
        Scene { positions: &self.positions, indices: &self.indices, view_projection: view.view_projection(), light }
    }

    /// Per-light indices over [`ShadowScene::extrusion`] and the light's extra far vertices,
    /// only the range `method` draws.
    pub fn volume_indices(&self, light: &Light, method: Method) -> Result<GpuVolume, VolumeBuildError> {
        let caps = if method == Method::ZPass { Caps::ZPass } else { Caps::ZFail };
        let mut out = VolumeIndexBuffer::new();
        self.caster.build_indices(
            light,
            &VolumeOptions { caps, ..Default::default() },
            &mut VolumeScratch::new(),
            &mut out,
        )?;
        let range = if method == Method::ZPass { out.ranges().zpass() } else { out.ranges().zfail() };
        Ok(GpuVolume { indices: out.indices()[range].to_vec(), extra_vertices: out.extra_vertices().to_vec() })
    }

    /// What the vertex shader makes of the 2N vertices and `volume`'s extra ones under `light`
    /// (`ExtrusionVertices::shade_with_extra`): the CPU's copy of the GPU's input, before the
    /// view-projection.
    pub fn shaded(&self, light: &Light, volume: &GpuVolume) -> Vec<HVertex> {
        let count = (self.extrusion.vertices().len() + volume.extra_vertices.len()) as u32;
        (0..count).map(|i| self.extrusion.shade_with_extra(i, &volume.extra_vertices, light)).collect()
    }

    /// `volume` over [`ShadowScene::extrusion`], for [`Renderer::render`].
    pub fn gpu_extruded<'a>(&'a self, volume: &'a GpuVolume) -> Volume<'a> {
        Volume::GpuExtruded {
            vertices: self.extrusion.vertices(),
            extra_vertices: &volume.extra_vertices,
            indices: &volume.indices,
        }
    }

    /// The crate's CPU rasterizer on the same input: the depth pass, then the volume.
    pub fn cpu_stencil(
        &self,
        view: &View,
        volume_vertices: &[HVertex],
        indices: &[u32],
        method: Method,
    ) -> Result<Vec<u8>, RasterError> {
        let mut fb = Framebuffer::new(view.width, view.height)?;
        depth_pass(&mut fb, view, &self.positions, &self.indices)?;
        draw_volume(&mut fb, view, volume_vertices, indices, method)?;
        Ok(fb.stencil().to_vec())
    }
}

/// A reverse-Z infinite view (the only projection this renderer's depth states are for).
pub fn reverse_z_view(eye: Vec3, target: Vec3, fov_y: f32, near: f32, width: u32, height: u32) -> View {
    View::look_at(eye, target, Vec3::Y, fov_y, near, f32::INFINITY, ProjectionKind::ReverseZ, width, height)
}
