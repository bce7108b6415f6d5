//! A mesh prepared for shadow volumes: topology, face planes and clusters, built once; then a
//! volume per light into caller-owned buffers.

use std::time::{Duration, Instant};

use glam::Vec3;

use crate::facing::{FacePlanes, FaceSet, RangeCull};
use crate::light::Light;
use crate::mesh::{Bounds, Mesh};
use crate::silhouette::clusters::{CLUSTER_FACES, ClusterScratch, ClusteredEdges};
use crate::silhouette::{Casting, SilhouetteEdge};
use crate::topology::{EdgeCounts, Topology};
use crate::volume::{
    Caps, CpuNumbering, Extrusion, ExtrusionVertices, GpuNumbering, VertexMap, VolumeBuffers, VolumeIndexBuffer,
    VolumeRanges, emit, finite_reach_f64,
};

/// How the silhouette is found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum SilhouetteMethod {
    /// Clustered when the mesh is large and smooth enough for cones to pay, else linear.
    #[default]
    Auto,
    /// Every face and edge tested.
    Linear,
    /// Uniform clusters skipped (same output as linear).
    Clustered,
}

/// Options for one volume.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct VolumeOptions {
    pub casting: Casting,
    pub caps: Caps,
    pub extrusion: Extrusion,
    pub silhouette: SilhouetteMethod,
    /// For lights with a range, faces wholly outside the range sphere do not cast (their
    /// prisms lie where the light does not reach); the cut becomes silhouette edges. Ignored
    /// for two-sided casting.
    pub range_cull: RangeCulling,
}

/// Whether ranged lights skip faces beyond their range.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum RangeCulling {
    /// Skip faces wholly outside the range sphere.
    #[default]
    On,
    Off,
}

/// Why no volume could be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum VolumeBuildError {
    #[error(
        "one-sided casting needs a closed mesh, but this one has {} boundary, {} non-manifold and {} inconsistent edges; use two-sided casting (or Casting::Auto)",
        .0.boundary, .0.non_manifold, .0.inconsistent
    )]
    NotClosed(EdgeCounts),
    #[error("finite extrusion needs a point light with a range")]
    ExtrusionNeedsRange,
    #[error(
        "finite extrusion is impossible: the light touches a casting face, so no finite far cap clears its range; extrude to infinity instead"
    )]
    FiniteExtrusionImpossible,
    #[error("the volume would need {0} vertices or indices, more than u32 can count; split the mesh")]
    TooLarge(usize),
    /// The GPU layout extrudes to infinity only: its far vertices are light-independent, so a
    /// per-light distance cannot be expressed. Returned by [`ShadowCaster::build_indices`] for
    /// [`Extrusion::ToRange`], whatever the light.
    #[error(
        "finite extrusion needs the CPU layout (ShadowCaster::build): the GPU layout's light-independent vertices only extrude to infinity"
    )]
    FiniteExtrusionNeedsCpuLayout,
    /// Finite extrusion would put mesh vertex `vertex`'s far copy beyond the range of f32.
    #[error(
        "finite extrusion puts vertex {vertex}'s far copy beyond the range of f32 (about 3.4e38); extrude to infinity or bring the light and mesh nearer the origin"
    )]
    FiniteFarVertexOverflow { vertex: u32 },
    /// In the GPU layout, the shader's `v - L` overflows f32 at mesh vertex `vertex` and would
    /// output infinity. The CPU layout ([`ShadowCaster::build`]) rescales such far vertices exactly.
    #[error(
        "the GPU layout's extrusion v - L overflows f32 at vertex {vertex}, so a shader would output infinity; use the CPU layout (ShadowCaster::build), which rescales it exactly"
    )]
    GpuExtrusionOverflow { vertex: u32 },
}

/// Per-stage wall times of one build.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StageTimings {
    pub facing: Duration,
    pub silhouette: Duration,
    pub extrude: Duration,
}

/// What one build produced.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct VolumeStats {
    /// Silhouette records with non-zero multiplicity.
    pub silhouette_edges: usize,
    pub side_triangles: usize,
    pub far_cap_triangles: usize,
    pub near_cap_triangles: usize,
    /// Faces that needed the exact facing predicate.
    pub exact_facing_fallbacks: usize,
    /// The casting rule used after resolving [`Casting::Auto`].
    pub casting: Casting,
    /// Whether the clustered silhouette was used.
    pub clustered: bool,
    pub timings: StageTimings,
}

/// Scratch storage reused across builds (no allocation once warm).
#[derive(Clone, Debug, Default)]
pub struct VolumeScratch {
    lit: FaceSet,
    clusters: ClusterScratch,
    silhouette: Vec<SilhouetteEdge>,
    vertex_map: VertexMap,
}

impl VolumeScratch {
    pub fn new() -> VolumeScratch {
        VolumeScratch::default()
    }
    /// The silhouette of the last build.
    pub fn silhouette(&self) -> &[SilhouetteEdge] {
        &self.silhouette
    }
    /// The lit faces of the last build (faces numbered as in [`ShadowCaster::mesh`]).
    pub fn lit_faces(&self) -> &FaceSet {
        &self.lit
    }
}

/// A mesh prepared once for any number of lights.
///
/// ```
/// use glam::Vec3;
/// use shadow_volume::{Light, caster::{ShadowCaster, VolumeOptions, VolumeScratch}, mesh::shapes, volume::VolumeBuffers};
///
/// let caster = ShadowCaster::new(&shapes::unit_cube());
/// let (mut scratch, mut volume) = (VolumeScratch::new(), VolumeBuffers::new());
/// let light = Light::point(Vec3::new(0.3, 4.0, 0.2))?;
/// let stats = caster.build(&light, &VolumeOptions::default(), &mut scratch, &mut volume)?;
/// assert_eq!(stats.silhouette_edges, 4); // the top face's outline
/// assert_eq!(volume.ranges().side_indices, 4 * 6);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug)]
pub struct ShadowCaster {
    mesh: Mesh,
    topology: Topology,
    planes: FacePlanes,
    edges: ClusteredEdges,
    clusters_pay: bool,
    bounds: Bounds,
}

impl ShadowCaster {
    /// Prepares `mesh`: faces are renumbered along a Morton curve (the set of triangles is
    /// unchanged), then topology, planes and clusters are built. The mesh should be welded
    /// (see [`crate::mesh::weld`]) so that seams do not open it.
    pub fn new(mesh: &Mesh) -> ShadowCaster {
        let mesh = morton_ordered(mesh);
        let topology = Topology::build(&mesh);
        let planes = FacePlanes::new(&mesh);
        let edges = ClusteredEdges::new(&mesh, &topology);
        let useful = edges.cones().iter().filter(|c| c.cos_half_angle > 0.0).count();
        let clusters_pay = mesh.triangles().len() >= 16 * CLUSTER_FACES && 2 * useful >= edges.cluster_count();
        let bounds = mesh.bounds();
        ShadowCaster { mesh, topology, planes, edges, clusters_pay, bounds }
    }

    /// The mesh as renumbered for casting.
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }
    pub fn planes(&self) -> &FacePlanes {
        &self.planes
    }
    /// Edge records in the order the silhouette scans them.
    pub fn edges(&self) -> &ClusteredEdges {
        &self.edges
    }
    pub fn topology(&self) -> &Topology {
        &self.topology
    }
    pub fn is_closed(&self) -> bool {
        self.topology.is_closed()
    }

    /// The light-independent vertices of the GPU layout.
    pub fn extrusion_vertices(&self) -> ExtrusionVertices {
        ExtrusionVertices::new(&self.mesh)
    }

    /// Facing and silhouette for `light` into `scratch`.
    fn silhouette(
        &self,
        light: &Light,
        options: &VolumeOptions,
        scratch: &mut VolumeScratch,
    ) -> Result<SilhouettePass, VolumeBuildError> {
        let start = Instant::now();
        let casting = options.casting.resolve(self.is_closed());
        if casting != Casting::TwoSided && !self.is_closed() {
            return Err(VolumeBuildError::NotClosed(self.topology.counts()));
        }
        if options.extrusion == Extrusion::ToRange && light.range().is_none() {
            return Err(VolumeBuildError::ExtrusionNeedsRange);
        }
        let clustered = match options.silhouette {
            SilhouetteMethod::Auto => self.clusters_pay,
            SilhouetteMethod::Linear => false,
            SilhouetteMethod::Clustered => true,
        };
        let cull = match (light.range(), options.range_cull, casting) {
            (Some(radius), RangeCulling::On, Casting::BackFaces | Casting::LitFaces) => Some(RangeCull {
                center: light.homogeneous().truncate(),
                radius,
                mark_as_lit: casting == Casting::BackFaces,
            }),
            _ => None,
        };
        let (lit, out) = (&mut scratch.lit, &mut scratch.silhouette);
        let (fallbacks, facing_done) = if clustered {
            self.edges.clustered(&self.planes, &self.mesh, light, casting, cull, &mut scratch.clusters, lit, out)
        } else {
            self.edges.linear(&self.planes, &self.mesh, light, casting, cull, lit, out)
        };
        Ok(SilhouettePass { casting, fallbacks, clustered, start, facing_done, silhouette_done: Instant::now() })
    }

    /// Builds the CPU-extruded volume for `light` into `out` (cleared first, storage reused).
    pub fn build(
        &self,
        light: &Light,
        options: &VolumeOptions,
        scratch: &mut VolumeScratch,
        out: &mut VolumeBuffers,
    ) -> Result<VolumeStats, VolumeBuildError> {
        self.check_vertex_count()?;
        let pass = self.silhouette(light, options, scratch)?;
        let casting = pass.casting;
        out.clear();
        let directional = light.is_directional();
        let apex = directional.then(|| {
            out.vertices.push(light.extrude(Vec3::ZERO).to_array());
            0
        });
        scratch.vertex_map.begin(self.mesh.positions().len());
        let finite_reach = match (options.extrusion, light.range()) {
            (Extrusion::ToRange, Some(range)) => {
                let positions = self.mesh.positions();
                let lit = &scratch.lit;
                let casting_faces =
                    self.mesh.triangles().iter().enumerate().filter(|&(f, _)| casting.sign(lit.facing(f as u32)) != 0);
                let faces = casting_faces.map(|(_, t)| t.map(|i| positions[i as usize]));
                Some(
                    finite_reach_f64(light.homogeneous().truncate(), range, faces)
                        .ok_or(VolumeBuildError::FiniteExtrusionImpossible)?,
                )
            }
            _ => None,
        };
        let mut numbering = CpuNumbering {
            map: &mut scratch.vertex_map,
            vertices: &mut out.vertices,
            positions: self.mesh.positions(),
            light,
            finite_reach,
            apex,
            overflow: None,
        };
        out.ranges = emit(
            &self.mesh,
            &scratch.silhouette,
            &scratch.lit,
            casting,
            options.caps,
            directional,
            &mut numbering,
            &mut out.indices,
        );
        let overflow = numbering.overflow.map(|vertex| VolumeBuildError::FiniteFarVertexOverflow { vertex });
        if let Some(error) = overflow.or(check_index_count(out.indices.len()).err()) {
            out.clear();
            return Err(error);
        }
        Ok(pass.stats(&scratch.silhouette, out.ranges))
    }

    /// Builds the per-light indices of the GPU layout into `out` (cleared first, storage
    /// reused).
    ///
    /// Infinite extrusion only: [`Extrusion::ToRange`] gives
    /// [`VolumeBuildError::FiniteExtrusionNeedsCpuLayout`] whatever the light, since the shared
    /// far vertices cannot carry a per-light distance (an infinite volume would be clipped by
    /// the finite far plane that finite extrusion is for). A light for which the shader's f32
    /// `v - L` overflows at a vertex the volume uses gives
    /// [`VolumeBuildError::GpuExtrusionOverflow`]; [`build`](Self::build) handles it.
    pub fn build_indices(
        &self,
        light: &Light,
        options: &VolumeOptions,
        scratch: &mut VolumeScratch,
        out: &mut VolumeIndexBuffer,
    ) -> Result<VolumeStats, VolumeBuildError> {
        if options.extrusion == Extrusion::ToRange {
            return Err(VolumeBuildError::FiniteExtrusionNeedsCpuLayout);
        }
        self.check_vertex_count()?;
        let pass = self.silhouette(light, options, scratch)?;
        out.indices.clear();
        let mut numbering = GpuNumbering { vertex_count: self.mesh.positions().len() as u32 };
        out.ranges = emit(
            &self.mesh,
            &scratch.silhouette,
            &scratch.lit,
            pass.casting,
            options.caps,
            light.is_directional(),
            &mut numbering,
            &mut out.indices,
        );
        let overflow =
            self.shader_overflow(light, &out.indices).map(|vertex| VolumeBuildError::GpuExtrusionOverflow { vertex });
        if let Some(error) = overflow.or(check_index_count(out.indices.len()).err()) {
            out.indices.clear();
            out.ranges = VolumeRanges::default();
            return Err(error);
        }
        Ok(pass.stats(&scratch.silhouette, out.ranges))
    }

    /// The first mesh vertex whose far copy in `indices` (GPU layout) a shader cannot extrude
    /// from a point light in f32. None overflows when the bounds' corners do not: f32
    /// subtraction is monotonic.
    fn shader_overflow(&self, light: &Light, indices: &[u32]) -> Option<u32> {
        let l = light.homogeneous().truncate();
        if light.is_directional() || ((self.bounds.min - l).is_finite() && (self.bounds.max - l).is_finite()) {
            return None;
        }
        let positions = self.mesh.positions();
        let n = positions.len() as u32;
        indices.iter().filter(|&&i| i >= n).map(|&i| i - n).find(|&v| !(positions[v as usize] - l).is_finite())
    }

    /// Both layouts number up to 2N + 1 vertices (near and far copies, and an apex) in u32.
    fn check_vertex_count(&self) -> Result<(), VolumeBuildError> {
        let needed = 2 * self.mesh.positions().len() + 1;
        if needed > u32::MAX as usize { Err(VolumeBuildError::TooLarge(needed)) } else { Ok(()) }
    }

    /// Builds one volume per light in parallel (rayon), into `outputs` (resized to the light
    /// count; each buffer's storage reused). Results come back in light order.
    #[cfg(feature = "parallel")]
    pub fn build_many(
        &self,
        lights: &[Light],
        options: &VolumeOptions,
        outputs: &mut Vec<VolumeBuffers>,
    ) -> Vec<Result<VolumeStats, VolumeBuildError>> {
        use rayon::prelude::*;
        outputs.resize_with(lights.len(), VolumeBuffers::new);
        lights
            .par_iter()
            .zip(outputs.par_iter_mut())
            .map_init(VolumeScratch::new, |scratch, (light, out)| self.build(light, options, scratch, out))
            .collect()
    }
}

/// Index counts (and the ranges over them) are stored as u32.
fn check_index_count(indices: usize) -> Result<(), VolumeBuildError> {
    if indices > u32::MAX as usize { Err(VolumeBuildError::TooLarge(indices)) } else { Ok(()) }
}

/// What the facing and silhouette stages decided, and when they ended.
struct SilhouettePass {
    casting: Casting,
    fallbacks: usize,
    clustered: bool,
    start: Instant,
    facing_done: Instant,
    silhouette_done: Instant,
}

impl SilhouettePass {
    /// The build's statistics, with extrusion timed up to now.
    fn stats(&self, silhouette: &[SilhouetteEdge], ranges: VolumeRanges) -> VolumeStats {
        VolumeStats {
            silhouette_edges: silhouette.len(),
            side_triangles: ranges.side_indices as usize / 3,
            far_cap_triangles: ranges.far_cap_indices as usize / 3,
            near_cap_triangles: ranges.near_cap_indices as usize / 3,
            exact_facing_fallbacks: self.fallbacks,
            casting: self.casting,
            clustered: self.clustered,
            timings: StageTimings {
                facing: self.facing_done - self.start,
                silhouette: self.silhouette_done - self.facing_done,
                extrude: self.silhouette_done.elapsed(),
            },
        }
    }
}

/// The mesh with its faces sorted by the Morton code of their centroids, so that fixed-size
/// runs of faces are compact clusters.
fn morton_ordered(mesh: &Mesh) -> Mesh {
    let bounds = mesh.bounds();
    let extent = bounds.size().max_element().max(f32::MIN_POSITIVE);
    let positions = mesh.positions();
    let mut keyed: Vec<(u64, [u32; 3])> = mesh
        .triangles()
        .iter()
        .map(|t| {
            let centroid = t.iter().map(|&i| positions[i as usize]).sum::<Vec3>() / 3.0;
            let q = ((centroid - bounds.min) / extent * 2_097_151.0).clamp(Vec3::ZERO, Vec3::splat(2_097_151.0));
            (morton3(q.x as u64) | morton3(q.y as u64) << 1 | morton3(q.z as u64) << 2, *t)
        })
        .collect();
    keyed.sort_by_key(|&(key, _)| key);
    let triangles = keyed.into_iter().map(|(_, t)| t).collect();
    Mesh::new(positions.to_vec(), triangles).expect("a renumbering of a valid mesh is valid")
}

/// Spreads the low 21 bits of `x` three bits apart.
fn morton3(mut x: u64) -> u64 {
    x &= 0x1f_ffff;
    x = (x | x << 32) & 0x1f00000000ffff;
    x = (x | x << 16) & 0x1f0000ff0000ff;
    x = (x | x << 8) & 0x100f00f00f00f00f;
    x = (x | x << 4) & 0x10c30c30c30c30c3;
    (x | x << 2) & 0x1249249249249249
}

/// Output forms for engines (issue 9 item 5).
impl ShadowCaster {
    /// Writes the light-independent `2N` vertices of the GPU-extrusion layout (see
    /// [`ExtrusionVertices`]) into `out`, cleared first and its
    /// storage reused: `(x, y, z, 1)` for every vertex of [`mesh`](Self::mesh), then
    /// `(x, y, z, 0)`. Upload it once per mesh; [`build_indices`](Self::build_indices) then
    /// indexes it for every light.
    pub fn write_extrusion_vertices(&self, out: &mut Vec<crate::volume::HVertex>) {
        crate::volume::write_extrusion_vertices(&self.mesh, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_counts_beyond_u32_are_refused() {
        assert!(check_index_count(u32::MAX as usize).is_ok());
        assert_eq!(check_index_count(u32::MAX as usize + 1), Err(VolumeBuildError::TooLarge(u32::MAX as usize + 1)));
    }
}
