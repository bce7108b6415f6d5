//! Skinned casters (issue 18): the vertex shader skins the caster's 2N base vertices with every
//! influence set of `shadow_volume::pose::gpu` and the frame's joint matrices, then extrudes
//! them; the indices come from CPU facing on CPU-skinned positions (`Skin::apply`,
//! `DeformingCaster::refit`, `ShadowCaster::build_indices`), so the GPU draws the silhouette the
//! CPU found with the weights it used.
//!
//! The caster itself is drawn skinned by the same function in the depth pre-pass and the colour
//! pass (its triangles over the w = 1 copies), as an engine draws a skinned mesh: a z-fail near
//! cap, the caster's own faces again, then ties the pre-pass depth bit for bit, as it does for a
//! rigid caster. (Depth from CPU-skinned positions would differ from the GPU's skinning by
//! rounding, and the ties would break either way.)
//!
//! The pipelines are the engine passes' ([`crate::passes`]: the same depth and stencil states,
//! group 0 the per-draw uniforms) with a skinning vertex stage; the shader is `passes.wgsl`,
//! `shadow_volume::pose::gpu::SKINNING_WGSL`, `shadow.wgsl`, then `skinned.wgsl`
//! ([`skinned_shader_source`]). Group 1 holds the skin: its size (2N, the number of sets), the
//! joint matrices and the influences, set-major as `Skin::write_gpu_influences` writes them, in
//! storage buffers read by the vertex stage.

use shadow_volume::pose::gpu::{GpuInfluences, GpuJointMatrix, SKINNING_WGSL};
use shadow_volume::verify::compare::Method;
use shadow_volume::volume::HVertex;

use crate::passes::{PASSES_SHADER, VertexStage, init_buffer, pass_pipeline};
use crate::{Frame, Gpu, GpuError, Renderer, SHADER, Scene, Shading, Stage};

/// The skinned entry points, `vs_skinned_depth`, `vs_skinned_shade` and `vs_skinned_volume`.
pub const SKINNED_SHADER: &str = include_str!("skinned.wgsl");

/// The whole WGSL module the skinned pipelines are made from.
pub fn skinned_shader_source() -> String {
    format!("{PASSES_SHADER}\n{SKINNING_WGSL}\n{SHADER}\n{SKINNED_SHADER}")
}

/// A skinned caster in its GPU layout, for one frame.
#[derive(Clone, Copy, Debug)]
pub struct SkinnedCaster<'a> {
    /// The 2N base vertices (`pose::gpu::write_base_extrusion_vertices`).
    pub vertices: &'a [HVertex],
    /// Every influence set (`Skin::write_gpu_influences`): set `s` is
    /// `influences[s * 2N..(s + 1) * 2N]`, one per vertex of `vertices`. The shader sums them
    /// all, as `Skin::apply` does. No entries for the light's extra far vertices: every vertex
    /// past the 2N is drawn as it is.
    pub influences: &'a [GpuInfluences],
    /// This frame's joint matrices (`JointMatrices::write_gpu`).
    pub joint_matrices: &'a [GpuJointMatrix],
    /// The caster's triangles (`ShadowCaster::mesh`'s, flattened), over the first N vertices.
    pub triangles: &'a [u32],
}

impl SkinnedCaster<'_> {
    /// The number of influence sets, after checking that the influences are whole sets and that
    /// every weighted joint has a matrix (the GPU would read another joint's, or none).
    ///
    /// ```
    /// use shadow_volume::caster::DeformingCaster;
    /// use shadow_volume::glam::{Mat4, Vec3};
    /// use shadow_volume::mesh::{shapes, weld::Weld};
    /// use shadow_volume::pose::gpu::write_base_extrusion_vertices;
    /// use shadow_volume::pose::{InfluenceSet, JointMatrices, Skin};
    /// use shadow_volume_wgpu::SkinnedCaster;
    ///
    /// // A post whose top follows joint 1: JOINTS_0 / WEIGHTS_0 hold the root's share,
    /// // JOINTS_1 / WEIGHTS_1 the top's.
    /// let rest = shapes::unwelded(&shapes::cuboid(Vec3::new(-0.3, 0.0, -0.3), Vec3::new(0.3, 2.0, 0.3)));
    /// let top = |p: &Vec3| if p.y > 1.0 { 1.0 } else { 0.0 };
    /// let n = rest.positions().len();
    /// let sets = vec![
    ///     InfluenceSet { joints: vec![[0; 4]; n], weights: rest.positions().iter().map(|p| [1.0 - top(p), 0.0, 0.0, 0.0]).collect() },
    ///     InfluenceSet { joints: vec![[1, 0, 0, 0]; n], weights: rest.positions().iter().map(|p| [top(p), 0.0, 0.0, 0.0]).collect() },
    /// ];
    /// let skin = Skin::new(n, vec![Mat4::IDENTITY; 2], sets)?;
    /// let caster = DeformingCaster::new(&rest, Weld::Exact)?;
    /// let (mut vertices, mut influences, mut matrices, mut joint_matrices) = (Vec::new(), Vec::new(), JointMatrices::new(), Vec::new());
    /// write_base_extrusion_vertices(&caster, rest.positions(), &mut vertices)?;
    /// skin.write_gpu_influences(&caster, &mut influences)?;
    /// skin.update_joint_matrices(&[Mat4::IDENTITY, Mat4::from_rotation_z(0.3)], &mut matrices)?;
    /// matrices.write_gpu(&mut joint_matrices);
    ///
    /// let skinned = SkinnedCaster { vertices: &vertices, influences: &influences, joint_matrices: &joint_matrices, triangles: &[] };
    /// assert_eq!(skinned.influence_sets()?, 2);
    /// // Half a set, or a weighted joint without its matrix, is refused.
    /// let partial = SkinnedCaster { influences: &influences[..3 * vertices.len() / 2], ..skinned };
    /// assert!(partial.influence_sets().is_err());
    /// let one_matrix = SkinnedCaster { joint_matrices: &joint_matrices[..1], ..skinned };
    /// assert!(one_matrix.influence_sets().unwrap_err().to_string().contains("joint 1"));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn influence_sets(&self) -> Result<usize, GpuError> {
        let (count, vertices) = (self.influences.len(), self.vertices.len());
        if vertices == 0 || count == 0 || !count.is_multiple_of(vertices) {
            return Err(GpuError(format!(
                "{count} influences for {vertices} vertices: the skinned draw takes whole influence sets, \
                 one influence per vertex in each (Skin::write_gpu_influences)"
            )));
        }
        let joints = self.joint_matrices.len();
        let weighted = |inf: &GpuInfluences| inf.joints.into_iter().zip(inf.weights).filter(|&(_, w)| w != 0.0);
        if let Some((joint, _)) =
            self.influences.iter().flat_map(weighted).find(|&(joint, _)| usize::from(joint) >= joints)
        {
            return Err(GpuError(format!("an influence names joint {joint}, but there are {joints} joint matrices")));
        }
        Ok(count / vertices)
    }
}

/// A skinned caster's volume for one light, drawn as it is given.
#[derive(Clone, Copy, Debug)]
pub struct SkinnedVolume<'a> {
    /// The light's extra far vertices, from the posed caster (`VolumeIndexBuffer::extra_vertices`),
    /// drawn as vertices 2N and on, unskinned.
    pub extra_vertices: &'a [HVertex],
    /// Indices over the caster's 2N vertices then `extra_vertices`: the range `method` draws.
    pub indices: &'a [u32],
}

/// The pipelines that draw a skinned caster (depth pre-pass, z-pass and z-fail volume, colour),
/// beside a [`Renderer`]'s for the rest of the scene, with its passes' states.
#[derive(Debug)]
pub struct SkinnedPipelines {
    skin_layout: wgpu::BindGroupLayout,
    depth_pre_pass: wgpu::RenderPipeline,
    /// z-pass, then z-fail.
    volume_passes: [wgpu::RenderPipeline; 2],
    shading: Shading,
}

/// The skin's uniform block (`Skin` in `skinned.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct SkinParams {
    vertex_count: u32,
    sets: u32,
    pad: [u32; 2],
}

impl SkinnedPipelines {
    /// Fails on an adapter whose vertex stage cannot read two storage buffers (some GL
    /// drivers), or on which the stencil cannot be copied out.
    pub fn new(gpu: &Gpu, renderer: &Renderer) -> Result<SkinnedPipelines, GpuError> {
        let device = &gpu.device;
        if device.limits().max_storage_buffers_in_vertex_stage < 2 {
            return Err(GpuError(format!(
                "{} cannot read two storage buffers in vertex shaders, where the joint matrices and influences are",
                gpu.info.name
            )));
        }
        if !gpu.stencil_copies {
            return Err(GpuError(format!("{} cannot copy the stencil out for skinned volumes", gpu.info.name)));
        }
        let passes = &renderer.passes;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("skinned.wgsl"),
            source: wgpu::ShaderSource::Wgsl(skinned_shader_source().into()),
        });
        let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::VERTEX,
            ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
            count: None,
        };
        let storage = wgpu::BufferBindingType::Storage { read_only: true };
        let skin_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("skin"),
            entries: &[entry(0, wgpu::BufferBindingType::Uniform), entry(1, storage), entry(2, storage)],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("skinned"),
            bind_group_layouts: &[Some(passes.draw_layout()), Some(&skin_layout)],
            immediate_size: 0,
        });
        let buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<HVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x4],
        })];
        let stage = |entry| VertexStage { module: &module, layout: &layout, entry, buffers: &buffers };
        let pipeline = |label, entry, state| {
            pass_pipeline(device, passes.config(), label, stage(entry), wgpu::FrontFace::Ccw, state, None)
        };
        let depth_pre_pass = pipeline("skinned depth pre-pass", "vs_skinned_depth", passes.depth_pre_pass_state());
        let volume = |method| pipeline("skinned volume", "vs_skinned_volume", passes.volume_state(method));
        Ok(SkinnedPipelines {
            skin_layout,
            depth_pre_pass,
            volume_passes: [volume(Method::ZPass), volume(Method::ZFail)],
            shading: Shading::new(device, passes, stage("vs_skinned_shade")),
        })
    }
}

impl Renderer {
    /// [`render`](Renderer::render) with a skinned caster: `scene` (the rigid rest, a ground
    /// say) and `caster`, skinned by the vertex shader with all its influence sets, into depth;
    /// `volume` skinned and extruded into the stencil; then the colour pass and the read-back.
    ///
    /// Fails unless the influences are whole sets (one per vertex in each) whose weighted joints
    /// all have matrices ([`SkinnedCaster::influence_sets`]), or on an inconsistent frame.
    #[allow(clippy::too_many_arguments)] // the frame's size, its two parts, its volume and method
    pub fn render_skinned(
        &self,
        gpu: &Gpu,
        pipelines: &SkinnedPipelines,
        width: u32,
        height: u32,
        scene: &Scene<'_>,
        caster: SkinnedCaster<'_>,
        volume: SkinnedVolume<'_>,
        method: Method,
    ) -> Result<Frame, GpuError> {
        let sets = caster.influence_sets()?;
        let vertex_count = caster.vertices.len() + volume.extra_vertices.len();
        if let Some(&index) = volume.indices.iter().chain(caster.triangles).find(|&&i| i as usize >= vertex_count) {
            return Err(GpuError(format!("index {index} of the skinned caster's {vertex_count} vertices")));
        }
        let (device, queue) = (&gpu.device, &gpu.queue);
        let buffer = |label: &str, contents: &[u8], usage| init_buffer(device, label, contents, usage);
        let params = SkinParams { vertex_count: caster.vertices.len() as u32, sets: sets as u32, pad: [0; 2] };
        // A storage binding may not be empty.
        let no_joints = [GpuJointMatrix::default()];
        let joints = if caster.joint_matrices.is_empty() { &no_joints[..] } else { caster.joint_matrices };
        let skin = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("skin"),
            layout: &pipelines.skin_layout,
            entries: &[
                (0, buffer("skin", bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM)),
                (1, buffer("joint matrices", bytemuck::cast_slice(joints), wgpu::BufferUsages::STORAGE)),
                (2, buffer("influences", bytemuck::cast_slice(caster.influences), wgpu::BufferUsages::STORAGE)),
            ]
            .iter()
            .map(|(binding, buffer)| wgpu::BindGroupEntry { binding: *binding, resource: buffer.as_entire_binding() })
            .collect::<Vec<_>>(),
        });
        // The 2N base vertices, then the light's extra far vertices, which are already posed.
        let mut vertices = caster.vertices.to_vec();
        vertices.extend_from_slice(volume.extra_vertices);
        let vertices = buffer("skinned vertices", bytemuck::cast_slice(&vertices), wgpu::BufferUsages::VERTEX);
        let index_buffer = |label, indices: &[u32]| {
            (!indices.is_empty()).then(|| {
                (buffer(label, bytemuck::cast_slice(indices), wgpu::BufferUsages::INDEX), indices.len() as u32)
            })
        };
        let volume_indices = index_buffer("volume indices", volume.indices);
        let triangles = index_buffer("caster triangles", caster.triangles);
        let light = scene.light.homogeneous();
        self.render_frame(gpu, width, height, scene, |stage, pass, uniforms| {
            let (pipeline, indices) = match stage {
                Stage::Depth => (&pipelines.depth_pre_pass, &triangles),
                Stage::Volume => (&pipelines.volume_passes[usize::from(method == Method::ZFail)], &volume_indices),
                Stage::Ambient => (&pipelines.shading.ambient, &triangles),
                Stage::Lit => (&pipelines.shading.lit, &triangles),
            };
            if let Some((indices, count)) = indices {
                pass.set_pipeline(pipeline);
                uniforms.bind_one(device, queue, &self.passes, pass, scene.view_projection, light);
                pass.set_bind_group(1, &skin, &[]);
                pass.set_vertex_buffer(0, vertices.slice(..));
                pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..*count, 0, 0..1);
            }
            Ok(())
        })
    }
}
