//! Stage 5, volume: extrusion of silhouettes to homogeneous infinity, caps for z-fail, and the
//! two output layouts (CPU-extruded vertices, or light-independent vertices plus per-light
//! indices for GPU extrusion).
//!
//! Index layout, shared by every output: sides first, then the far cap, then the near cap. A
//! z-pass draw takes [`VolumeRanges::zpass`], a z-fail draw takes [`VolumeRanges::zfail`].

use std::ops::Range;

/// A homogeneous vertex as uploaded to the GPU: (x, y, z, w), w = 0 at infinity.
pub type HVertex = [f32; 4];

/// The index counts of each part of a volume's index buffer, in layout order.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct VolumeRanges {
    pub side_indices: u32,
    pub far_cap_indices: u32,
    pub near_cap_indices: u32,
}

impl VolumeRanges {
    pub fn sides(&self) -> Range<usize> {
        0..self.side_indices as usize
    }
    pub fn far_cap(&self) -> Range<usize> {
        let start = self.side_indices as usize;
        start..start + self.far_cap_indices as usize
    }
    pub fn near_cap(&self) -> Range<usize> {
        let start = self.far_cap().end;
        start..start + self.near_cap_indices as usize
    }
    /// What a z-pass draw needs: the sides alone.
    pub fn zpass(&self) -> Range<usize> {
        self.sides()
    }
    /// What a z-fail draw needs: everything.
    pub fn zfail(&self) -> Range<usize> {
        0..self.total_indices()
    }
    pub fn total_indices(&self) -> usize {
        self.near_cap().end
    }
}

/// A volume's parts are inconsistent with each other.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum VolumeError {
    #[error("index {index} at position {at} is out of range for {vertex_count} vertices")]
    IndexOutOfRange { at: usize, index: u32, vertex_count: usize },
    #[error("the ranges cover {ranges} indices but the buffer holds {indices}")]
    RangeMismatch { ranges: usize, indices: usize },
    #[error("a part of {count} indices is not made of whole triangles")]
    PartialTriangle { count: u32 },
    #[error("vertex {vertex} is not finite")]
    NonFiniteVertex { vertex: usize },
}

/// A CPU-extruded shadow volume: homogeneous vertices and `u32` triangle indices, ready to upload
/// as is. Owned by the caller and reused across frames: rebuilding into it does not reallocate
/// once it has grown to the largest volume seen.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VolumeBuffers {
    pub(crate) vertices: Vec<HVertex>,
    pub(crate) indices: Vec<u32>,
    pub(crate) ranges: VolumeRanges,
}

impl VolumeBuffers {
    pub fn new() -> VolumeBuffers {
        VolumeBuffers::default()
    }

    /// Checks and assembles a volume from its parts (as a loader does).
    pub fn from_parts(
        vertices: Vec<HVertex>,
        indices: Vec<u32>,
        ranges: VolumeRanges,
    ) -> Result<VolumeBuffers, VolumeError> {
        validate(vertices.len(), &indices, ranges)?;
        if let Some(vertex) = vertices.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
            return Err(VolumeError::NonFiniteVertex { vertex });
        }
        Ok(VolumeBuffers { vertices, indices, ranges })
    }

    pub fn vertices(&self) -> &[HVertex] {
        &self.vertices
    }
    pub fn indices(&self) -> &[u32] {
        &self.indices
    }
    pub fn ranges(&self) -> VolumeRanges {
        self.ranges
    }
    /// Empties the buffers, keeping their capacity.
    pub fn clear(&mut self) {
        self.vertices.clear();
        self.indices.clear();
        self.ranges = VolumeRanges::default();
    }
    /// Writes the indices as `u16` into `out` (cleared first, its storage reused) when every
    /// vertex is addressable in 16 bits (at most 65 536 vertices), for half the index bandwidth;
    /// returns whether it did. When the volume does not fit, `out` is left empty.
    #[must_use = "when it returns false, `out` holds no indices"]
    pub fn write_indices_u16(&self, out: &mut Vec<u16>) -> bool {
        narrow_indices(&self.indices, out)
    }
    /// The triangles of one index range, as vertex triples.
    pub fn triangles(&self, range: Range<usize>) -> impl Iterator<Item = [HVertex; 3]> + '_ {
        self.indices[range].chunks_exact(3).map(|t| [0, 1, 2].map(|k| self.vertices[t[k] as usize]))
    }
}

/// `indices` as `u16` into `out` if all fit, else `out` empty; whether they fit.
fn narrow_indices(indices: &[u32], out: &mut Vec<u16>) -> bool {
    out.clear();
    if indices.iter().any(|&i| i > u32::from(u16::MAX)) {
        return false;
    }
    out.extend(indices.iter().map(|&i| i as u16));
    true
}

/// Checks that `indices` are in range and that `ranges` tile the buffer in whole triangles.
pub(crate) fn validate(vertex_count: usize, indices: &[u32], ranges: VolumeRanges) -> Result<(), VolumeError> {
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

#[cfg(feature = "parallel")]
mod blocks;
mod build;
mod closure;
mod far_cap;
mod sink;

#[cfg(feature = "parallel")]
pub(crate) use blocks::{GpuEmit, emit_gpu_in_blocks};
pub use build::{Caps, Extrusion, finite_far_vertex, finite_reach};
pub(crate) use build::{
    CpuNumbering, GpuFarVertices, GpuNumbering, VertexMap, emit, finite_reach_f64, may_see_wide_far_edges,
    split_long_far_edges, split_wide_far_edges,
};
pub use closure::{EdgeBalance, OpenEdge, check_closed};
pub use far_cap::{FarCap, FarCapFallback};
pub(crate) use far_cap::{FarCapScratch, compact_far_cap, direction_of_points, direction_past_bounds};
pub use sink::{IndexSink, SliceSink};

use crate::light::Light;
use crate::mesh::Mesh;

/// The light-independent half of the GPU-extrusion layout (Doom 3's shadow cache): `2N`
/// vertices, `(x, y, z, 1)` for every mesh vertex, then `(x, y, z, 0)` for every mesh vertex.
/// Built once per mesh. A vertex shader makes the far copies per light with the same formula
/// as [`Light::extrude`], written in GLSL as:
///
/// ```glsl
/// vec4 p = v.w == 1.0 ? v : vec4(v.xyz * light.w - light.xyz, 0.0);
/// ```
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExtrusionVertices {
    vertices: Vec<HVertex>,
}

impl ExtrusionVertices {
    pub fn new(mesh: &Mesh) -> ExtrusionVertices {
        let mut vertices = Vec::new();
        write_extrusion_vertices(mesh, &mut vertices);
        ExtrusionVertices { vertices }
    }

    pub fn vertices(&self) -> &[HVertex] {
        &self.vertices
    }

    /// What the vertex shader outputs for vertex `index` (below `2N`) under `light` (a CPU
    /// reference, exact for every volume
    /// [`build_indices`](crate::caster::ShadowCaster::build_indices) accepts). A volume's
    /// indices from `2N` on refer to its extra vertices: use
    /// [`shade_with_extra`](Self::shade_with_extra) for those.
    ///
    /// # Panics
    /// If `index` is `2N` or more.
    pub fn shade(&self, index: u32, light: &Light) -> HVertex {
        self.shade_with_extra(index, &[], light)
    }

    /// What the vertex shader outputs for vertex `index` of the buffer made of these `2N`
    /// vertices followed by `extra` (a volume's [`VolumeIndexBuffer::extra_vertices`]).
    ///
    /// ```
    /// use shadow_volume::{Light, ShadowCaster, VolumeOptions, VolumeScratch, glam::Vec3, mesh::shapes};
    /// use shadow_volume::volume::{VolumeBuffers, VolumeIndexBuffer};
    ///
    /// let caster = ShadowCaster::new(&shapes::cuboid(Vec3::ZERO, Vec3::new(4.0, 0.01, 0.01)));
    /// let light = Light::point(Vec3::new(2.0, 0.0, 0.005))?; // on the bottom face
    /// let (mut gpu, mut cpu, options) = (VolumeIndexBuffer::new(), VolumeBuffers::new(), VolumeOptions::zfail());
    /// caster.build_indices(&light, &options, &mut VolumeScratch::new(), &mut gpu)?;
    /// caster.build(&light, &options, &mut VolumeScratch::new(), &mut cpu)?;
    /// let shared = caster.to_extrusion_vertices();
    /// let shaded: Vec<_> = gpu.indices().iter().map(|&i| shared.shade_with_extra(i, gpu.extra_vertices(), &light)).collect();
    /// let extruded: Vec<_> = cpu.indices().iter().map(|&i| cpu.vertices()[i as usize]).collect();
    /// assert_eq!(shaded, extruded); // the same triangles, bit for bit
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    ///
    /// # Panics
    /// If `index` is `2N + extra.len()` or more.
    pub fn shade_with_extra(&self, index: u32, extra: &[HVertex], light: &Light) -> HVertex {
        let index = index as usize;
        let v = match self.vertices.get(index) {
            Some(&v) => v,
            None => extra[index - self.vertices.len()],
        };
        if v[3] == 1.0 { v } else { light.extrude(glam::Vec3::new(v[0], v[1], v[2])).to_array() }
    }
}

/// The `2N` vertices of [`ExtrusionVertices`] into `out`, cleared first and its storage reused.
pub(crate) fn write_extrusion_vertices(mesh: &Mesh, out: &mut Vec<HVertex>) {
    out.clear();
    out.extend(mesh.positions().iter().map(|p| p.extend(1.0).to_array()));
    out.extend(mesh.positions().iter().map(|p| p.extend(0.0).to_array()));
}

/// The per-light half of the GPU-extrusion layout: indices into [`ExtrusionVertices`] followed
/// by [`extra_vertices`](Self::extra_vertices), in the same order as [`VolumeBuffers`] (sides,
/// far cap, near cap). Reused across frames.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VolumeIndexBuffer {
    pub(crate) indices: Vec<u32>,
    pub(crate) extra_vertices: Vec<HVertex>,
    pub(crate) ranges: VolumeRanges,
}

impl VolumeIndexBuffer {
    pub fn new() -> VolumeIndexBuffer {
        VolumeIndexBuffer::default()
    }
    pub fn indices(&self) -> &[u32] {
        &self.indices
    }
    /// This light's far vertices, vertex `2N + k` for `k` from 0: one `(L + D, 0)` per edge at
    /// infinity split at its bisector `D` (see
    /// [`build_indices`](crate::caster::ShadowCaster::build_indices)). Empty for most lights;
    /// when not, upload them after the `2N` shared vertices before drawing these indices.
    pub fn extra_vertices(&self) -> &[HVertex] {
        &self.extra_vertices
    }
    /// Writes the indices as `u16` into `out`, as [`VolumeBuffers::write_indices_u16`] does: the
    /// `2N` extrusion vertices and the extra ones must number at most 65 536.
    #[must_use = "when it returns false, `out` holds no indices"]
    pub fn write_indices_u16(&self, out: &mut Vec<u16>) -> bool {
        narrow_indices(&self.indices, out)
    }
    pub fn ranges(&self) -> VolumeRanges {
        self.ranges
    }
}
