//! Drawing `shadow-volume`'s volumes with wgpu, offscreen: a depth pre-pass with a reverse-Z
//! infinite projection, the volume pass with two-sided stencil (z-pass or z-fail), and a
//! lighting pass where the stencil is 0. The stencil is read back so that it can be compared
//! with the crate's CPU rasterizer (see `tests/stencil.rs`).
//!
//! Volumes come in two layouts, both drawn as they are:
//! - [`Volume::GpuExtruded`]: the light-independent 2N vertices of
//!   `ShadowCaster::write_extrusion_vertices` (w = 1 copies, then w = 0 copies), the light's
//!   extra far vertices after them (`VolumeIndexBuffer::extra_vertices`, usually none), and
//!   per-light indices from `ShadowCaster::build_indices`; the vertex shader extrudes.
//! - [`Volume::Extruded`]: vertices already extruded on the CPU (`VolumeBuffers`, or a `.svol`
//!   entry's zero-copy views).
//!
//! An engine calls the passes of [`passes`] inside its own frame instead: depth pre-pass, volume
//! pass (per draw: z-pass or z-fail, mirrored, scissored) and lighting mask, for either stencil
//! format, reverse-Z or GL depth, and whole `scene::FramePlan`s.
//!
//! A skinned caster ([`skinned`]) is drawn with [`Renderer::render_skinned`]: the 2N vertices in
//! the base pose with their joints and weights (`shadow_volume::pose::gpu`), skinned in the
//! vertex shader, over indices from CPU facing on CPU-skinned positions.
#![forbid(unsafe_code)]

use std::fmt;

use glam::{Mat4, Vec3};
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, VolumeBuildError, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::Mesh;
use shadow_volume::verify::compare::{Method, ProjectionKind, View, depth_pass, draw_volume};
use shadow_volume::verify::raster::{Framebuffer, RasterError};
use shadow_volume::verify::run::{default_ground_y, ground_quad};
use shadow_volume::volume::{Caps, ExtrusionVertices, HVertex, VolumeIndexBuffer};
use wgpu::util::DeviceExt;

mod compute;
pub mod gpu_silhouette;
pub mod gpu_silhouette_batch;
pub mod gpu_silhouette_set;
pub mod skinned_silhouette;

/// The shader: scene, extrusion and lighting entry points.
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

/// Pipelines for one colour and depth-stencil format.
#[derive(Debug)]
pub struct Renderer {
    layout: wgpu::BindGroupLayout,
    depth_format: wgpu::TextureFormat,
    depth_pre_pass: wgpu::RenderPipeline,
    /// Indexed by [`volume_pipeline_index`].
    volume_passes: [wgpu::RenderPipeline; 4],
    lighting: wgpu::RenderPipeline,
    stencil_value: wgpu::RenderPipeline,
}

fn volume_pipeline_index(method: Method, gpu_extruded: bool) -> usize {
    usize::from(method == Method::ZFail) * 2 + usize::from(gpu_extruded)
}

/// Depth state of every pass: reverse-Z, so nearer is greater.
fn depth_state(format: wgpu::TextureFormat, write: bool, compare: wgpu::CompareFunction) -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format,
        depth_write_enabled: Some(write),
        depth_compare: Some(compare),
        stencil: wgpu::StencilState::default(),
        bias: wgpu::DepthBiasState::default(),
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

/// The lighting pass's stencil: draw only where the stencil equals the reference, 0.
pub fn lit_stencil() -> wgpu::StencilState {
    let face = wgpu::StencilFaceState { compare: wgpu::CompareFunction::Equal, ..wgpu::StencilFaceState::IGNORE };
    wgpu::StencilState { front: face, back: face, read_mask: 0xff, write_mask: 0 }
}

impl Renderer {
    pub fn new(gpu: &Gpu) -> Renderer {
        let device = &gpu.device;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("shadow.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("uniforms"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("shadow"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let scene_vertex = wgpu::VertexBufferLayout {
            array_stride: 12,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3],
        };
        let volume_vertex = wgpu::VertexBufferLayout {
            array_stride: 16,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x4],
        };
        let pipeline = |label: &str,
                        vertex_entry: &str,
                        vertex: &wgpu::VertexBufferLayout<'_>,
                        fragment_entry: &str,
                        blend: Option<wgpu::BlendState>,
                        write_mask: wgpu::ColorWrites,
                        depth_stencil: wgpu::DepthStencilState,
                        color_format: wgpu::TextureFormat| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some(vertex_entry),
                    compilation_options: Default::default(),
                    buffers: &[Some(vertex.clone())],
                },
                // Counter-clockwise is front, as the crate winds; nothing culled (the volume
                // pass needs both windings, and the scene is small).
                primitive: wgpu::PrimitiveState {
                    front_face: wgpu::FrontFace::Ccw,
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(depth_stencil),
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(fragment_entry),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState { format: color_format, blend, write_mask })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let format = gpu.depth_format;
        let depth_pre_pass = pipeline(
            "depth pre-pass",
            "vs_scene",
            &scene_vertex,
            "fs_ambient",
            None,
            wgpu::ColorWrites::ALL,
            depth_state(format, true, wgpu::CompareFunction::Greater),
            COLOR_FORMAT,
        );
        let volume = |method: Method, gpu_extruded: bool| {
            let entry = if gpu_extruded { "vs_extrude" } else { "vs_baked" };
            let state = wgpu::DepthStencilState {
                stencil: volume_stencil(method),
                ..depth_state(format, false, wgpu::CompareFunction::Greater)
            };
            pipeline(
                "volume",
                entry,
                &volume_vertex,
                "fs_volume",
                None,
                wgpu::ColorWrites::empty(),
                state,
                COLOR_FORMAT,
            )
        };
        let volume_passes =
            [(Method::ZPass, false), (Method::ZPass, true), (Method::ZFail, false), (Method::ZFail, true)].map(
                |(method, gpu_extruded)| {
                    debug_assert!(volume_pipeline_index(method, gpu_extruded) < 4);
                    volume(method, gpu_extruded)
                },
            );
        let lighting = pipeline(
            "lighting",
            "vs_scene",
            &scene_vertex,
            "fs_lit",
            Some(wgpu::BlendState {
                color: wgpu::BlendComponent {
                    src_factor: wgpu::BlendFactor::One,
                    dst_factor: wgpu::BlendFactor::One,
                    operation: wgpu::BlendOperation::Add,
                },
                alpha: wgpu::BlendComponent::REPLACE,
            }),
            wgpu::ColorWrites::ALL,
            wgpu::DepthStencilState {
                stencil: lit_stencil(),
                ..depth_state(format, false, wgpu::CompareFunction::Equal)
            },
            COLOR_FORMAT,
        );
        let stencil_value = pipeline(
            "stencil value",
            "vs_stencil_value",
            &wgpu::VertexBufferLayout {
                array_stride: 4,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &wgpu::vertex_attr_array![0 => Float32],
            },
            "fs_stencil_value",
            None,
            wgpu::ColorWrites::ALL,
            wgpu::DepthStencilState {
                stencil: lit_stencil(),
                ..depth_state(format, false, wgpu::CompareFunction::Always)
            },
            STENCIL_VALUE_FORMAT,
        );
        Renderer { layout, depth_format: format, depth_pre_pass, volume_passes, lighting, stencil_value }
    }

    /// Draws `scene` with `volume` (its z-pass or z-fail index range, as `method` needs) and
    /// reads back colour and stencil.
    pub fn render(
        &self,
        gpu: &Gpu,
        width: u32,
        height: u32,
        scene: &Scene<'_>,
        volume: Volume<'_>,
        method: Method,
    ) -> Result<Frame, GpuError> {
        if width == 0 || height == 0 {
            return Err(GpuError(format!("empty frame {width}×{height}")));
        }
        let device = &gpu.device;
        let error_scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let buffer = |label: &str, contents: &[u8], usage: wgpu::BufferUsages| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
        };
        let mut uniforms = [0f32; 20];
        uniforms[..16].copy_from_slice(&scene.view_projection.to_cols_array());
        uniforms[16..].copy_from_slice(&scene.light.homogeneous().to_array());
        let uniform_buffer = buffer("uniforms", bytemuck::cast_slice(&uniforms), wgpu::BufferUsages::UNIFORM);
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("uniforms"),
            layout: &self.layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniform_buffer.as_entire_binding() }],
        });
        let scene_vertices =
            buffer("scene vertices", bytemuck::cast_slice(scene.positions), wgpu::BufferUsages::VERTEX);
        let scene_indices = buffer("scene indices", bytemuck::cast_slice(scene.indices), wgpu::BufferUsages::INDEX);
        let (volume_vertices, extra_vertices, volume_indices, gpu_extruded) = match volume {
            Volume::GpuExtruded { vertices, extra_vertices, indices } => (vertices, extra_vertices, indices, true),
            Volume::Extruded { vertices, indices } => (vertices, &[][..], indices, false),
        };
        // Straight from the caller's slices (a `.svol` entry's views included) into GPU buffers;
        // the light's extra far vertices, if any, right after the shared ones.
        let vertex_bytes = std::mem::size_of_val(volume_vertices) as u64;
        let volume_vertex_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("volume vertices"),
            size: (vertex_bytes + std::mem::size_of_val(extra_vertices) as u64).max(16),
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        gpu.queue.write_buffer(&volume_vertex_buffer, 0, bytemuck::cast_slice(volume_vertices));
        gpu.queue.write_buffer(&volume_vertex_buffer, vertex_bytes, bytemuck::cast_slice(extra_vertices));
        let volume_index_buffer =
            buffer("volume indices", bytemuck::cast_slice(volume_indices), wgpu::BufferUsages::INDEX);

        let FrameTargets { color, depth_stencil, color_view, depth_view } =
            FrameTargets::new(device, width, height, self.depth_format);
        let target = |label: &str, format| frame_texture(device, width, height, label, format);

        let mut encoder = device.create_command_encoder(&Default::default());
        {
            let mut pass = begin_shadow_pass(&mut encoder, "shadow", &color_view, &depth_view);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.set_stencil_reference(0);
            // 1. Depth pre-pass (and ambient light).
            pass.set_pipeline(&self.depth_pre_pass);
            pass.set_vertex_buffer(0, scene_vertices.slice(..));
            pass.set_index_buffer(scene_indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..scene.indices.len() as u32, 0, 0..1);
            // 2. The volume into the stencil, both windings in one draw.
            if !volume_indices.is_empty() {
                pass.set_pipeline(&self.volume_passes[volume_pipeline_index(method, gpu_extruded)]);
                pass.set_vertex_buffer(0, volume_vertex_buffer.slice(..));
                pass.set_index_buffer(volume_index_buffer.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..volume_indices.len() as u32, 0, 0..1);
            }
            // 3. Light where the stencil is 0.
            pass.set_pipeline(&self.lighting);
            pass.set_vertex_buffer(0, scene_vertices.slice(..));
            pass.set_index_buffer(scene_indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..scene.indices.len() as u32, 0, 0..1);
        }
        let color_readback = Readback::copy(device, &mut encoder, &color, wgpu::TextureAspect::All, 4);
        let stencil_readback = if gpu.stencil_copies {
            Readback::copy(device, &mut encoder, &depth_stencil, wgpu::TextureAspect::StencilOnly, 1)
        } else {
            let values = target("stencil values", STENCIL_VALUE_FORMAT);
            let values_view = values.create_view(&Default::default());
            let levels: Vec<f32> = (0..=255u8).map(|k| f32::from(k) / 255.0).collect();
            let levels = buffer("stencil levels", bytemuck::cast_slice(&levels), wgpu::BufferUsages::VERTEX);
            {
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("stencil values"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: &values_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                            store: wgpu::StoreOp::Store,
                        },
                    })],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &depth_view,
                        depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Load, store: wgpu::StoreOp::Store }),
                        stencil_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Load, store: wgpu::StoreOp::Store }),
                    }),
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_pipeline(&self.stencil_value);
                pass.set_bind_group(0, &bind_group, &[]);
                for k in 0..=255u32 {
                    pass.set_stencil_reference(k);
                    pass.set_vertex_buffer(0, levels.slice(u64::from(k) * 4..));
                    pass.draw(0..3, 0..1);
                }
            }
            Readback::copy(device, &mut encoder, &values, wgpu::TextureAspect::All, 1)
        };
        let depth_readback = (gpu.stencil_copies && self.depth_format == wgpu::TextureFormat::Depth32FloatStencil8)
            .then(|| Readback::copy(device, &mut encoder, &depth_stencil, wgpu::TextureAspect::DepthOnly, 4));
        gpu.queue.submit([encoder.finish()]);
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

/// The colour and depth-stencil targets of one offscreen frame, with their views.
pub(crate) struct FrameTargets {
    pub(crate) color: wgpu::Texture,
    pub(crate) depth_stencil: wgpu::Texture,
    pub(crate) color_view: wgpu::TextureView,
    pub(crate) depth_view: wgpu::TextureView,
}

impl FrameTargets {
    pub(crate) fn new(
        device: &wgpu::Device,
        width: u32,
        height: u32,
        depth_format: wgpu::TextureFormat,
    ) -> FrameTargets {
        let color = frame_texture(device, width, height, "colour", COLOR_FORMAT);
        let depth_stencil = frame_texture(device, width, height, "depth-stencil", depth_format);
        let (color_view, depth_view) =
            (color.create_view(&Default::default()), depth_stencil.create_view(&Default::default()));
        FrameTargets { color, depth_stencil, color_view, depth_view }
    }
}

/// The offscreen frame's one render pass: colour cleared to the background, depth to the far
/// end of reverse-Z (0) and stencil to 0.
pub(crate) fn begin_shadow_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    color_view: &wgpu::TextureView,
    depth_view: &wgpu::TextureView,
) -> wgpu::RenderPass<'e> {
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: color_view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color { r: 0.05, g: 0.06, b: 0.08, a: 1.0 }),
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: depth_view,
            depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(0.0), store: wgpu::StoreOp::Store }),
            stencil_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(0), store: wgpu::StoreOp::Store }),
        }),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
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
        let (sender, receiver) = std::sync::mpsc::channel();
        self.buffer.map_async(wgpu::MapMode::Read, .., move |result| {
            let _ = sender.send(result);
        });
        gpu.device
            .poll(wgpu::PollType::Wait { submission_index: None, timeout: None })
            .map_err(|e| GpuError(format!("waiting for the GPU: {e}")))?;
        receiver
            .recv()
            .map_err(|_| GpuError("the readback never completed".into()))?
            .map_err(|e| GpuError(format!("mapping the readback: {e}")))?;
        let mapped = self.buffer.get_mapped_range(..).map_err(|e| GpuError(format!("mapping the readback: {e:?}")))?;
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
