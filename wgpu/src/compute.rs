//! Host-side plumbing shared by the compute passes (GPU silhouettes, skinning): compiling a
//! module's entry points, binding whole buffers, dispatching over items, submitting under a
//! validation scope and reading a buffer back.

use crate::{Gpu, GpuError};

/// Invocations per workgroup of every compute entry point (`@workgroup_size(64)`).
pub(crate) const GROUP: u32 = 64;
/// The most workgroups in one dimension of a dispatch (WebGPU's default limit).
pub(crate) const MAX_GROUPS: u32 = 65535;

/// Compiles `source` and one compute pipeline per entry point of `entries` (with the layout
/// derived from the shader), or the validation error, named after `label`.
pub(crate) fn compute_pipelines<const N: usize>(
    gpu: &Gpu,
    label: &str,
    source: &str,
    entries: [&str; N],
) -> Result<[wgpu::ComputePipeline; N], GpuError> {
    let device = &gpu.device;
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let pipelines = entries.map(|entry| {
        device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        })
    });
    match pollster::block_on(scope.pop()) {
        Some(error) => Err(GpuError(format!("{label}: {error}"))),
        None => Ok(pipelines),
    }
}

/// Bind group 0 of a compute pipeline: each `(binding, buffer)` bound whole.
pub(crate) fn compute_bind_group(
    device: &wgpu::Device,
    label: &str,
    pipeline: &wgpu::ComputePipeline,
    entries: &[(u32, &wgpu::Buffer)],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry<'_>> = entries
        .iter()
        .map(|&(binding, buffer)| wgpu::BindGroupEntry { binding, resource: buffer.as_entire_binding() })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &entries,
    })
}

/// Dispatches `pipeline` over `items` invocations (x and y workgroups, see `item` in the
/// shaders) times `layers` in z; nothing when there are no items.
pub(crate) fn dispatch_items(
    pass: &mut wgpu::ComputePass<'_>,
    pipeline: &wgpu::ComputePipeline,
    bind_group: &wgpu::BindGroup,
    items: u32,
    layers: u32,
) {
    let groups = items.div_ceil(GROUP);
    if groups == 0 || layers == 0 {
        return;
    }
    let (x, y) = if groups <= MAX_GROUPS { (groups, 1) } else { (MAX_GROUPS, groups.div_ceil(MAX_GROUPS)) };
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, bind_group, &[]);
    pass.dispatch_workgroups(x, y, layers);
}

/// Records with `record` into a fresh encoder and submits it, turning a validation error into
/// [`GpuError`]; `record`'s own error is returned before anything is submitted.
pub(crate) fn submit_validated<E: From<GpuError>>(
    gpu: &Gpu,
    record: impl FnOnce(&mut wgpu::CommandEncoder) -> Result<(), E>,
) -> Result<(), E> {
    let scope = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    let recorded = record(&mut encoder);
    if recorded.is_ok() {
        gpu.queue.submit([encoder.finish()]);
    }
    let error = pollster::block_on(scope.pop());
    recorded?;
    match error {
        Some(error) => Err(GpuError(format!("wgpu validation: {error}")).into()),
        None => Ok(()),
    }
}

/// Copies `size` bytes of `buffer` from `offset` into a mappable buffer and reads them.
pub(crate) fn read_buffer(gpu: &Gpu, buffer: &wgpu::Buffer, offset: u64, size: u64) -> Result<Vec<u8>, GpuError> {
    if size == 0 {
        return Ok(Vec::new());
    }
    let staging = gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("compute readback"),
        size,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    encoder.copy_buffer_to_buffer(buffer, offset, &staging, 0, size);
    gpu.queue.submit([encoder.finish()]);
    Ok(wait_mapped(gpu, &staging)?.to_vec())
}

/// Maps a `MAP_READ` buffer whose copies are submitted, waiting for the GPU, and returns its
/// contents (for every readback of the package: buffers here, textures in `Readback`).
pub(crate) fn wait_mapped(gpu: &Gpu, staging: &wgpu::Buffer) -> Result<wgpu::BufferView, GpuError> {
    let (sender, receiver) = std::sync::mpsc::channel();
    staging.map_async(wgpu::MapMode::Read, .., move |result| {
        let _ = sender.send(result);
    });
    gpu.device
        .poll(wgpu::PollType::Wait { submission_index: None, timeout: None })
        .map_err(|e| GpuError(format!("waiting for the GPU: {e}")))?;
    receiver
        .recv()
        .map_err(|_| GpuError("the readback never completed".into()))?
        .map_err(|e| GpuError(format!("mapping the readback: {e}")))?;
    staging.get_mapped_range(..).map_err(|e| GpuError(format!("mapping the readback: {e:?}")))
}

/// [`read_buffer`] as `u32` words: `words` of them from word `first`.
pub(crate) fn read_words(gpu: &Gpu, buffer: &wgpu::Buffer, first: u64, words: u64) -> Result<Vec<u32>, GpuError> {
    Ok(bytemuck::pod_collect_to_vec(&read_buffer(gpu, buffer, 4 * first, 4 * words)?))
}
