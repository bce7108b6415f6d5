//! The frame an engine draws with `ShadowPasses`, for the tests that compare its stencil: a
//! depth-stencil-only pass, then the lighting mask.
#![allow(dead_code)]

use shadow_volume_wgpu::Gpu;
use shadow_volume_wgpu::passes::{DepthDraw, DrawUniforms, IndirectVolumeDraw, ShadowPasses, VolumeDraw, read_texture};

/// What the passes leave: the stencil, the lighting mask (255 where lit) and the depth when it
/// is f32 (`Depth24PlusStencil8` depth cannot be copied out), row 0 at the top.
pub struct Output {
    pub stencil: Vec<u8>,
    pub mask: Vec<u8>,
    pub depth: Option<Vec<f32>>,
}

/// An engine's frame of `size`: a depth-stencil-only render pass (depth pre-pass, the volume
/// pass of `volumes`, then of the GPU-built `indirect` ones), then the lighting mask into an
/// `R8Unorm` target.
pub fn render(
    gpu: &Gpu,
    passes: &ShadowPasses,
    (width, height): (u32, u32),
    depth: &[DepthDraw<'_>],
    volumes: &[VolumeDraw<'_>],
    indirect: &[IndirectVolumeDraw<'_>],
) -> Output {
    let device = &gpu.device;
    let error_scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let target = |label: &str, format| {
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
    };
    let depth_stencil = target("depth-stencil", passes.config().depth_format);
    let mask = target("lighting mask", passes.config().mask_format);
    let (depth_view, mask_view) =
        (depth_stencil.create_view(&Default::default()), mask.create_view(&Default::default()));
    let mut uniforms = DrawUniforms::new(device, passes, 4);
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let (depth_ops, stencil_ops) = passes.depth_stencil_ops();
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("depth and volumes"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &depth_view,
                depth_ops: Some(depth_ops),
                stencil_ops: Some(stencil_ops),
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        passes.depth_pre_pass(device, &gpu.queue, &mut uniforms, &mut pass, depth);
        passes.volume_pass(device, &gpu.queue, &mut uniforms, &mut pass, (width, height), volumes).unwrap();
        passes.volume_pass_indirect(device, &gpu.queue, &mut uniforms, &mut pass, (width, height), indirect).unwrap();
    }
    {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("lighting mask"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &mask_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::BLACK), store: wgpu::StoreOp::Store },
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
        passes.lighting_mask(&mut pass);
    }
    gpu.queue.submit([encoder.finish()]);
    if let Some(error) = pollster::block_on(error_scope.pop()) {
        panic!("wgpu validation: {error}");
    }
    let depth = (passes.config().depth_format == wgpu::TextureFormat::Depth32FloatStencil8).then(|| {
        bytemuck::pod_collect_to_vec(&read_texture(gpu, &depth_stencil, wgpu::TextureAspect::DepthOnly, 4).unwrap())
    });
    Output {
        stencil: read_texture(gpu, &depth_stencil, wgpu::TextureAspect::StencilOnly, 1).unwrap(),
        mask: read_texture(gpu, &mask, wgpu::TextureAspect::All, 1).unwrap(),
        depth,
    }
}
