//! Extrusion and caps: silhouette edges and casting faces into volume triangles.

use glam::Vec3;

use super::{HVertex, VolumeRanges};
use crate::facing::FaceSet;
use crate::light::Light;
use crate::mesh::Mesh;
use crate::silhouette::{Casting, SilhouetteEdge};

/// How far the volume reaches.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Extrusion {
    /// To homogeneous infinity (w = 0): needs an infinite far plane or depth clamp for z-fail.
    #[default]
    Infinite,
    /// Finite (w = 1), just past the light's range sphere: the lecture's far-plane remedy for
    /// attenuated lights. Far vertices go to `FINITE_REACH × range` from the light (or stay a
    /// hair past the vertex when it already lies beyond that), which covers every face that
    /// subtends less than 60° seen from the light.
    ToRange,
}

/// Far vertices of finite extrusion sit this many light ranges from the light.
pub const FINITE_REACH: f32 = 2.0;

/// Which parts a volume has.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Caps {
    /// Sides only, for z-pass (camera outside every volume).
    ZPass,
    /// Sides, far cap and near cap, for z-fail (Carmack's reverse): right wherever the camera is.
    #[default]
    ZFail,
}

/// The far copy of `p`: the single formula both layouts use (the GPU layout's vertex shader
/// applies the same one). Infinite: `(p·L.w − L.xyz, 0)`, so a point light gives `(p − L, 0)`
/// and a directional light the apex `(d, 0)`.
#[inline]
pub fn far_vertex(p: Vec3, light: &Light, extrusion: Extrusion) -> HVertex {
    let l = light.homogeneous();
    match (extrusion, light.range()) {
        (Extrusion::ToRange, Some(range)) => {
            let from_light = p - l.truncate();
            let distance = from_light.length();
            if distance == 0.0 {
                return p.extend(1.0).to_array();
            }
            let stretch = (FINITE_REACH * range / distance).max(1.0 + 1.0 / 1024.0);
            (l.truncate() + from_light * stretch).extend(1.0).to_array()
        }
        // Adding +0.0 turns -0.0 into 0.0, so equal inputs give bit-identical outputs.
        _ => (p * l.w - l.truncate() + Vec3::ZERO).extend(0.0).to_array(),
    }
}

/// Numbers the near and far copies of mesh vertices in an output layout.
pub(crate) trait VertexNumbering {
    fn near(&mut self, vertex: u32) -> u32;
    fn far(&mut self, vertex: u32) -> u32;
}

/// Emits sides, then (for z-fail) the far cap, then the near cap, into `indices`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn emit<N: VertexNumbering>(
    mesh: &Mesh,
    silhouette: &[SilhouetteEdge],
    lit: &FaceSet,
    casting: Casting,
    caps: Caps,
    directional: bool,
    numbering: &mut N,
    indices: &mut Vec<u32>,
) -> VolumeRanges {
    let positions = mesh.positions();
    let start = indices.len();
    for edge in silhouette {
        let [a, b] = if edge.multiplicity > 0 { edge.v } else { [edge.v[1], edge.v[0]] };
        let (na, nb) = (numbering.near(a), numbering.near(b));
        let (fa, fb) = (numbering.far(a), numbering.far(b));
        for _ in 0..edge.multiplicity.unsigned_abs() {
            if directional {
                indices.extend_from_slice(&[na, nb, fa]);
            } else if canonical_less(positions[a as usize], positions[b as usize]) {
                // The diagonal joins the canonically smaller endpoint's near copy to the other's
                // far copy, so coincident edges of different meshes split the same way.
                indices.extend_from_slice(&[na, nb, fb, na, fb, fa]);
            } else {
                indices.extend_from_slice(&[na, nb, fa, nb, fb, fa]);
            }
        }
    }
    let side_indices = indices.len() - start;
    let mut far_cap_indices = 0;
    let mut near_cap_indices = 0;
    if caps == Caps::ZFail {
        let casting_faces = || {
            mesh.triangles().iter().enumerate().filter_map(|(f, t)| {
                let sign = casting.sign(lit.contains(f as u32));
                (sign != 0).then_some((sign, *t))
            })
        };
        if !directional {
            for (sign, [a, b, c]) in casting_faces() {
                let [fa, fb, fc] = [a, b, c].map(|v| numbering.far(v));
                indices.extend_from_slice(&if sign > 0 { [fa, fb, fc] } else { [fa, fc, fb] });
            }
            far_cap_indices = indices.len() - start - side_indices;
        }
        for (sign, [a, b, c]) in casting_faces() {
            let [na, nb, nc] = [a, b, c].map(|v| numbering.near(v));
            indices.extend_from_slice(&if sign > 0 { [na, nc, nb] } else { [na, nb, nc] });
        }
        near_cap_indices = indices.len() - start - side_indices - far_cap_indices;
    }
    VolumeRanges {
        side_indices: side_indices as u32,
        far_cap_indices: far_cap_indices as u32,
        near_cap_indices: near_cap_indices as u32,
    }
}

/// A total order on positions with −0.0 equal to 0.0, for canonical quad diagonals.
#[inline]
fn canonical_less(p: Vec3, q: Vec3) -> bool {
    let key = |v: Vec3| [v.x + 0.0, v.y + 0.0, v.z + 0.0];
    let (p, q) = (key(p), key(q));
    for k in 0..3 {
        match p[k].total_cmp(&q[k]) {
            std::cmp::Ordering::Less => return true,
            std::cmp::Ordering::Greater => return false,
            std::cmp::Ordering::Equal => {}
        }
    }
    false
}

/// CPU layout: output vertices made on first use, near and far copies side by side. A
/// generation stamp per mesh vertex avoids clearing the map between lights.
#[derive(Clone, Debug, Default)]
pub struct VertexMap {
    stamp: Vec<u32>,
    slot: Vec<u32>,
    generation: u32,
}

impl VertexMap {
    pub(crate) fn begin(&mut self, vertex_count: usize) {
        if self.stamp.len() != vertex_count || self.generation == u32::MAX {
            self.stamp.clear();
            self.stamp.resize(vertex_count, 0);
            self.slot.resize(vertex_count, 0);
            self.generation = 0;
        }
        self.generation += 1;
    }
}

pub(crate) struct CpuNumbering<'a> {
    pub map: &'a mut VertexMap,
    pub vertices: &'a mut Vec<HVertex>,
    pub positions: &'a [Vec3],
    pub light: &'a Light,
    pub extrusion: Extrusion,
    /// Index of the shared apex of a directional light.
    pub apex: Option<u32>,
}

impl CpuNumbering<'_> {
    #[inline]
    fn slot(&mut self, vertex: u32) -> u32 {
        let v = vertex as usize;
        if self.map.stamp[v] != self.map.generation {
            self.map.stamp[v] = self.map.generation;
            self.map.slot[v] = self.vertices.len() as u32;
            let p = self.positions[v];
            self.vertices.push(p.extend(1.0).to_array());
            if self.apex.is_none() {
                self.vertices.push(far_vertex(p, self.light, self.extrusion));
            }
        }
        self.map.slot[v]
    }
}

impl VertexNumbering for CpuNumbering<'_> {
    #[inline]
    fn near(&mut self, vertex: u32) -> u32 {
        self.slot(vertex)
    }
    #[inline]
    fn far(&mut self, vertex: u32) -> u32 {
        match self.apex {
            Some(apex) => apex,
            None => self.slot(vertex) + 1,
        }
    }
}

/// GPU layout: vertex `i` is near, `i + n` is far.
pub(crate) struct GpuNumbering {
    pub vertex_count: u32,
}

impl VertexNumbering for GpuNumbering {
    #[inline]
    fn near(&mut self, vertex: u32) -> u32 {
        vertex
    }
    #[inline]
    fn far(&mut self, vertex: u32) -> u32 {
        vertex + self.vertex_count
    }
}
