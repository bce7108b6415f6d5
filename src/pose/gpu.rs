//! The GPU layout of a skinned caster: the `2N` extrusion vertices of
//! [`ShadowCaster::write_extrusion_vertices`] gain the joints and weights of their source vertex,
//! so that a vertex shader skins the extrusion with the weights the CPU used for facing.
//!
//! Per caster, once:
//! - [`write_base_extrusion_vertices`]: the `2N` vertices in the base pose (the rest positions,
//!   or this frame's morphed ones), `(x, y, z, 1)` then `(x, y, z, 0)`, in caster order;
//! - [`Skin::write_gpu_influences`]: one [`GpuInfluences`] (`[u16; 4]` joints, `[f32; 4]`
//!   weights, 24 bytes) per vertex of those `2N`, for every JOINTS_n / WEIGHTS_n set: set `s` is
//!   `out[s * 2N..(s + 1) * 2N]`, one vertex buffer per set. Vertices `k` and `N + k` both carry
//!   the influences of the source vertex caster vertex `k` takes its position from
//!   ([`DeformingCaster::source_of`]).
//!
//! Per frame: [`JointMatrices::write_gpu`] (one [`GpuJointMatrix`], three rows, per joint, for a
//! storage or uniform buffer), and the indices from CPU facing on CPU-skinned positions:
//! [`Skin::apply`], [`DeformingCaster::refit`], then
//! [`ShadowCaster::build_indices`](crate::ShadowCaster::build_indices). A light's extra far
//! vertices ([`VolumeIndexBuffer::extra_vertices`](crate::volume::VolumeIndexBuffer::extra_vertices))
//! come from the posed caster, so they are drawn as they are: give them
//! [`GpuInfluences::POSED`] after each set's `2N` (all weights 0 in every set, which no skinned
//! vertex has, since [`Skin::new`] wants its weights to sum to 1).
//!
//! The shader blends the matrices first, `Σ w · M` over the sets and influences in order, and
//! then multiplies the position, as [`Skin::apply`] does; then it extrudes the `w = 0` copies as
//! [`Light::extrude`](crate::Light::extrude) does. It differs from the CPU only where f32
//! rounding does (fused multiply-adds). The functions, in WGSL ([`SKINNING_WGSL`]):
//!
//! ```wgsl
#![doc = include_str!("skinning.wgsl")]
//! ```
//!
//! and vertex shaders for one influence set over them, with the joint matrices in a storage
//! buffer (the `shadow-volume-wgpu` package reads every set from storage buffers and sums them,
//! as `Skin::apply` does). Draw the caster itself
//! (depth pre-pass, lighting) with the same skinning, its triangles over the `w = 1` copies: a
//! z-fail near cap is the caster's own faces again, and it ties the pre-pass depth only if both
//! are skinned alike (`@invariant`).
//!
//! ```wgsl
//! struct Uniforms {
//!     view_projection: mat4x4<f32>,
//!     light: vec4<f32>, // (x, y, z, 1) for a point light, (-d, 0) for a directional one
//! }
//! @group(0) @binding(0) var<uniform> u: Uniforms;
//! @group(0) @binding(1) var<storage, read> joint_matrices: array<JointMatrix>;
//!
//! // JOINTS_0 / WEIGHTS_0; more sets: another vertex buffer each (the next 2N), their influences
//! // added to `blend` after these, and the test below over every set. All weights 0
//! // (GpuInfluences::POSED): a light's extra far vertex, already posed.
//! fn skinned_position(position: vec3<f32>, joints: vec4<u32>, weights: vec4<f32>) -> vec3<f32> {
//!     if all(weights == vec4(0.0)) {
//!         return position;
//!     }
//!     var blend = JointMatrix();
//!     for (var i = 0u; i < 4u; i++) {
//!         blend = add_influence(blend, joint_matrices[joints[i]], weights[i]);
//!     }
//!     return skin_position(blend, position);
//! }
//!
//! @vertex
//! fn vs_skinned_volume(
//!     @location(0) v: vec4<f32>,       // the 2N base vertices, Float32x4
//!     @location(1) joints: vec4<u32>,  // GpuInfluences::joints, Uint16x4 at offset 0
//!     @location(2) weights: vec4<f32>, // GpuInfluences::weights, Float32x4 at offset 8
//! ) -> @builtin(position) @invariant vec4<f32> {
//!     return u.view_projection * extrude_skinned(skinned_position(v.xyz, joints, weights), v.w, u.light);
//! }
//!
//! @vertex
//! fn vs_skinned_depth(
//!     @location(0) v: vec4<f32>,
//!     @location(1) joints: vec4<u32>,
//!     @location(2) weights: vec4<f32>,
//! ) -> @builtin(position) @invariant vec4<f32> {
//!     return u.view_projection * vec4(skinned_position(v.xyz, joints, weights), 1.0);
//! }
//! ```
//!
//! The buffers, for a skinned box:
//!
//! ```
//! use shadow_volume::caster::{DeformingCaster, VolumeOptions, VolumeScratch};
//! use shadow_volume::glam::{Mat4, Vec3, Vec4};
//! use shadow_volume::mesh::{shapes, weld::Weld};
//! use shadow_volume::pose::gpu::{GpuInfluences, GpuJointMatrix, write_base_extrusion_vertices};
//! use shadow_volume::pose::{InfluenceSet, JointMatrices, Skin};
//! use shadow_volume::{Light, VolumeIndexBuffer, bytemuck};
//!
//! // A post standing on y = 0, as a loader gives it (36 vertices, one per triangle corner), its
//! // top following a second joint at y = 1.
//! let rest = shapes::unwelded(&shapes::cuboid(Vec3::new(-0.3, 0.0, -0.3), Vec3::new(0.3, 2.0, 0.3)));
//! let weights = rest.positions().iter().map(|p| if p.y > 1.0 { [0.0, 1.0, 0.0, 0.0] } else { [1.0, 0.0, 0.0, 0.0] }).collect();
//! let joints = vec![[0, 1, 0, 0]; rest.positions().len()];
//! let elbow = Mat4::from_translation(Vec3::Y);
//! let skin = Skin::new(rest.positions().len(), vec![Mat4::IDENTITY, elbow.inverse()], vec![InfluenceSet { joints, weights }])?;
//! let mut caster = DeformingCaster::new(&rest, Weld::Exact)?;
//!
//! // Uploaded once: the 2N base vertices and their influences.
//! let (mut base, mut influences) = (Vec::new(), Vec::new());
//! write_base_extrusion_vertices(&caster, rest.positions(), &mut base)?;
//! skin.write_gpu_influences(&caster, &mut influences)?;
//! let n = caster.caster().mesh().positions().len();
//! assert_eq!(n, 8); // welded
//! assert_eq!((base.len(), influences.len()), (2 * n, 2 * n));
//! let vertex_bytes: &[u8] = bytemuck::cast_slice(&influences); // stride 24
//! assert_eq!(vertex_bytes.len(), 24 * 2 * n);
//!
//! // Every frame: the joint matrices for the shader, and the indices from CPU facing.
//! let (mut matrices, mut gpu_matrices, mut posed) = (JointMatrices::new(), Vec::new(), Vec::new());
//! skin.update_joint_matrices(&[Mat4::IDENTITY, elbow * Mat4::from_rotation_z(0.8)], &mut matrices)?;
//! matrices.write_gpu(&mut gpu_matrices);
//! assert_eq!(gpu_matrices.len(), 2);
//! skin.apply(&matrices, rest.positions(), &mut posed)?;
//! caster.refit(&posed)?;
//! let light = Light::point(Vec3::new(2.0, 4.0, 1.0))?;
//! let mut indices = VolumeIndexBuffer::new();
//! caster.caster().build_indices(&light, &VolumeOptions::zfail(), &mut VolumeScratch::new(), &mut indices)?;
//! // Extra far vertices, if any, follow the 2N with GpuInfluences::POSED.
//! influences.truncate(2 * n);
//! influences.extend(indices.extra_vertices().iter().map(|_| GpuInfluences::POSED));
//!
//! // What the shader computes for caster vertex 5 is the position the CPU faced with.
//! let (v, inf) = (base[5], influences[5]);
//! let mut blend = [Vec4::ZERO; 3];
//! for (&joint, &weight) in inf.joints.iter().zip(&inf.weights) {
//!     let GpuJointMatrix { rows } = gpu_matrices[usize::from(joint)];
//!     for (b, row) in blend.iter_mut().zip(rows) {
//!         *b += weight * Vec4::from_array(row);
//!     }
//! }
//! let p = Vec4::new(v[0], v[1], v[2], 1.0);
//! let skinned = Vec3::new(blend[0].dot(p), blend[1].dot(p), blend[2].dot(p));
//! assert_eq!(skinned, caster.caster().mesh().positions()[5]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use glam::Vec3;

use super::{JointMatrices, PoseError, Skin};
use crate::ShadowCaster;
use crate::caster::DeformingCaster;
use crate::volume::HVertex;

/// The WGSL functions of the module docs: `JointMatrix`, `add_influence`, `skin_position` and
/// `extrude_skinned`, to prepend to an engine's vertex shader.
pub const SKINNING_WGSL: &str = include_str!("skinning.wgsl");

/// The joints and weights of one vertex of the GPU layout in one influence set: a vertex
/// attribute pair, `Uint16x4` at offset [`JOINTS_OFFSET`](Self::JOINTS_OFFSET) and `Float32x4` at
/// [`WEIGHTS_OFFSET`](Self::WEIGHTS_OFFSET), stride 24 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuInfluences {
    /// Indices into the skin's joints (and so into [`JointMatrices::write_gpu`]'s output).
    pub joints: [u16; 4],
    pub weights: [f32; 4],
}

impl GpuInfluences {
    /// Byte offset of [`joints`](Self::joints).
    pub const JOINTS_OFFSET: u64 = 0;
    /// Byte offset of [`weights`](Self::weights).
    pub const WEIGHTS_OFFSET: u64 = 8;
    /// A vertex already posed, drawn as it is: every weight 0. For a light's extra far vertices,
    /// which the CPU computes from the posed caster.
    pub const POSED: GpuInfluences = GpuInfluences { joints: [0; 4], weights: [0.0; 4] };
}

/// A joint matrix for the shader: its affine part as three rows of four (`JointMatrix` in
/// [`SKINNING_WGSL`]: three `vec4<f32>`, 48 bytes, a valid storage and uniform array stride).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuJointMatrix {
    pub rows: [[f32; 4]; 3],
}

impl JointMatrices {
    /// Writes the matrices for the shader into `out` (cleared first, storage reused), joint by
    /// joint: the rows [`Skin::apply`] blends, bit for bit.
    pub fn write_gpu(&self, out: &mut Vec<GpuJointMatrix>) {
        out.clear();
        out.extend(
            (0..self.len())
                .filter_map(|joint| self.get(joint))
                .map(|m| GpuJointMatrix { rows: [m.row(0).to_array(), m.row(1).to_array(), m.row(2).to_array()] }),
        );
    }
}

impl Skin {
    /// Writes the influences of the `2N` vertices of `caster`'s GPU layout into `out` (cleared
    /// first, storage reused): every set in order, `2N` entries each, vertices `k` and `N + k`
    /// with the influences of [`DeformingCaster::source_of`]`(k)`. See the [module docs](self).
    ///
    /// Errors: [`PoseError::WrongLength`] unless the skin has one vertex per source vertex of
    /// `caster` (`out` is then empty).
    pub fn write_gpu_influences(
        &self,
        caster: &DeformingCaster,
        out: &mut Vec<GpuInfluences>,
    ) -> Result<(), PoseError> {
        let vertices = caster.caster().mesh().positions().len();
        self.write_layout(caster.remap().len(), vertices, |k| caster.source_of(k), out)
    }

    /// [`write_gpu_influences`](Self::write_gpu_influences) for a caster prepared straight from
    /// the skinned mesh ([`ShadowCaster::new`], posed with [`ShadowCaster::refit`]): caster
    /// vertex `k` is skin vertex [`ShadowCaster::vertex_order`]`()[k]`.
    ///
    /// Errors: [`PoseError::WrongLength`] unless the skin has one vertex per vertex of the mesh
    /// `caster` was prepared from (`out` is then empty).
    pub fn write_gpu_influences_for_welded(
        &self,
        caster: &ShadowCaster,
        out: &mut Vec<GpuInfluences>,
    ) -> Result<(), PoseError> {
        let order = caster.vertex_order();
        self.write_layout(order.len(), order.len(), |k| order.get(k).map(|&s| s as usize), out)
    }

    fn write_layout(
        &self,
        sources: usize,
        vertices: usize,
        source_of: impl Fn(usize) -> Option<usize>,
        out: &mut Vec<GpuInfluences>,
    ) -> Result<(), PoseError> {
        out.clear();
        if self.vertex_count() != sources {
            return Err(PoseError::WrongLength {
                what: "the skin's vertices (one per source vertex of the caster)",
                expected: sources,
                got: self.vertex_count(),
            });
        }
        for (joints, weights) in self.influence_sets() {
            let per_vertex = (0..vertices).map(|k| {
                // Every caster vertex has a source, and every source index is below `sources`.
                let s = source_of(k).unwrap_or_default();
                GpuInfluences { joints: joints[s], weights: weights[s] }
            });
            let start = out.len();
            out.extend(per_vertex);
            out.extend_from_within(start..);
        }
        Ok(())
    }
}

/// Writes the `2N` vertices of `caster`'s GPU layout in a base pose into `out` (cleared first,
/// storage reused): `positions` in the source numbering (the rest pose, or this frame's morphed
/// positions from [`MorphTargets::apply`](super::MorphTargets::apply)), `(x, y, z, 1)` for every
/// caster vertex, then `(x, y, z, 0)`. The shader skins these; upload them once, or every frame
/// that the morphs change.
///
/// Errors: [`PoseError::WrongLength`] unless there is one position per source vertex (`out` is
/// then empty).
pub fn write_base_extrusion_vertices(
    caster: &DeformingCaster,
    positions: &[Vec3],
    out: &mut Vec<HVertex>,
) -> Result<(), PoseError> {
    out.clear();
    if positions.len() != caster.remap().len() {
        return Err(PoseError::WrongLength {
            what: "the base positions (one per source vertex of the caster)",
            expected: caster.remap().len(),
            got: positions.len(),
        });
    }
    let vertices = caster.caster().mesh().positions().len();
    let base = (0..vertices).map(|k| positions[caster.source_of(k).unwrap_or_default()]);
    out.extend(base.clone().map(|p| p.extend(1.0).to_array()));
    out.extend(base.map(|p| p.extend(0.0).to_array()));
    Ok(())
}
