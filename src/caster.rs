//! A mesh prepared for shadow volumes: topology, face planes and clusters, built once; then a
//! volume per light into caller-owned buffers; [`ShadowCaster::refit`] and [`DeformingCaster`]
//! pose a prepared caster anew for a deforming mesh.

#[cfg(feature = "parallel")]
mod parallel;
mod refit;

use std::time::{Duration, Instant};

use glam::Vec3;

use crate::facing::{FacePlanes, FaceSet, FacingKernel, RangeCull};
use crate::light::Light;
use crate::mesh::reorder::{self, Reordered};
use crate::mesh::{Bounds, Mesh};
pub use crate::silhouette::CastingRule;
use crate::silhouette::clusters::{CLUSTER_FACES, ClusterFacing, ClusterScratch, ClusteredEdges};
use crate::silhouette::{LocalFaces, SilhouetteEdge};
use crate::topology::{EdgeCounts, Topology};
pub use crate::volume::{Caps, Extrusion};
use crate::volume::{
    CpuNumbering, ExtrusionVertices, FarCap, FarCapFallback, FarCapScratch, GpuFarVertices, GpuNumbering, HVertex,
    IndexSink, VertexMap, VolumeBuffers, VolumeIndexBuffer, VolumeRanges, compact_far_cap, direction_of_points,
    direction_past_bounds, emit, finite_reach_f64, may_see_wide_far_edges, split_long_far_edges, split_wide_far_edges,
};
pub use refit::{DeformingCaster, RefitError, RefitStats};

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

/// Which faces should cast: the request in [`VolumeOptions`]. A build resolves it to the
/// [`CastingRule`] it used, reported in [`VolumeStats::casting`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Casting {
    /// Back faces on closed meshes, two-sided on anything else (never silently wrong).
    #[default]
    Auto,
    /// Faces turned away from the light (requires a closed mesh).
    BackFaces,
    /// Faces turned towards the light (requires a closed mesh; wrong for a light inside it).
    LitFaces,
    /// Every face, for open, non-manifold or inconsistently wound meshes.
    TwoSided,
}

impl Casting {
    /// The casting rule used for a mesh that is (or is not) closed.
    ///
    /// ```
    /// use shadow_volume::{Casting, CastingRule};
    ///
    /// assert_eq!(Casting::Auto.resolve(true), CastingRule::BackFaces);
    /// assert_eq!(Casting::Auto.resolve(false), CastingRule::TwoSided);
    /// assert_eq!(Casting::LitFaces.resolve(false), CastingRule::LitFaces); // the build then refuses
    /// ```
    pub fn resolve(self, closed: bool) -> CastingRule {
        match self {
            Casting::Auto if closed => CastingRule::BackFaces,
            Casting::Auto => CastingRule::TwoSided,
            Casting::BackFaces => CastingRule::BackFaces,
            Casting::LitFaces => CastingRule::LitFaces,
            Casting::TwoSided => CastingRule::TwoSided,
        }
    }
}

/// Asks for exactly that rule (to rebuild a volume with the rule a bake stored, say).
impl From<CastingRule> for Casting {
    fn from(rule: CastingRule) -> Casting {
        match rule {
            CastingRule::BackFaces => Casting::BackFaces,
            CastingRule::LitFaces => Casting::LitFaces,
            CastingRule::TwoSided => Casting::TwoSided,
        }
    }
}

/// Options for one volume. Every type they take is re-exported here and at the crate root;
/// the presets name the usual choices.
///
/// ```
/// use shadow_volume::prelude::*;
/// use shadow_volume::{CastingRule, glam::Vec3, mesh::shapes};
///
/// let caster = ShadowCaster::new(&shapes::unit_cube());
/// let (mut scratch, mut volume) = (VolumeScratch::new(), VolumeBuffers::new());
/// let light = Light::point(Vec3::new(0.3, 4.0, 0.2))?;
/// let zpass = caster.build(&light, &VolumeOptions::zpass(), &mut scratch, &mut volume)?;
/// assert_eq!((zpass.far_cap_triangles, zpass.near_cap_triangles), (0, 0));
/// let zfail = caster.build(&light, &VolumeOptions::zfail(), &mut scratch, &mut volume)?;
/// assert_eq!((zfail.far_cap_triangles, zfail.near_cap_triangles), (10, 10)); // 12 faces, 2 lit
/// let two_sided = caster.build(&light, &VolumeOptions::two_sided(), &mut scratch, &mut volume)?;
/// assert_eq!(two_sided.casting, CastingRule::TwoSided);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct VolumeOptions {
    /// Which faces cast; [`Casting::Auto`] (the default) decides by whether the mesh is closed.
    pub casting: Casting,
    /// Sides only (z-pass) or with both caps (z-fail, the default).
    pub caps: Caps,
    /// To infinity (w = 0, the default) or to the light's range.
    pub extrusion: Extrusion,
    /// How the silhouette is found (the output is the same).
    pub silhouette: SilhouetteMethod,
    /// For lights with a range, faces wholly outside the range sphere do not cast (their
    /// prisms lie where the light does not reach); the cut becomes silhouette edges. Ignored
    /// for two-sided casting.
    pub range_cull: RangeCulling,
    /// The far cap of z-fail volumes for point lights: compact (the silhouette loops
    /// triangulated) where that is exact, else full. [`VolumeStats::far_cap`] says which.
    pub far_cap: FarCap,
    /// Time the stages into [`VolumeStats::timings`] (off by default: three clock reads per
    /// build that an engine's frame loop need not pay for).
    pub timings: bool,
}

impl VolumeOptions {
    /// Sides only, for z-pass stencil shadows (right while the camera is outside every volume).
    pub fn zpass() -> VolumeOptions {
        VolumeOptions { caps: Caps::ZPass, ..VolumeOptions::default() }
    }

    /// Sides, far cap and near cap, for z-fail: right wherever the camera is. The default.
    pub fn zfail() -> VolumeOptions {
        VolumeOptions { caps: Caps::ZFail, ..VolumeOptions::default() }
    }

    /// Every face casts, with both caps (z-fail): for open, non-manifold or inconsistently
    /// wound meshes, and right on closed ones too.
    pub fn two_sided() -> VolumeOptions {
        VolumeOptions { casting: Casting::TwoSided, caps: Caps::ZFail, ..VolumeOptions::default() }
    }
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
    /// The sink given to [`ShadowCaster::build_indices_into`] has no room for the volume's
    /// `needed` indices; nothing was written.
    #[error("the index sink has no room for the volume's {needed} indices")]
    IndexSinkFull { needed: usize },
}

/// Per-stage wall times of one build, when [`VolumeOptions::timings`] asks for them.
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
    /// The casting rule used (after resolving [`Casting::Auto`]).
    pub casting: CastingRule,
    /// Whether the clustered silhouette was used.
    pub clustered: bool,
    /// The far cap built; `None` when the volume has none (z-pass, directional lights).
    pub far_cap: Option<FarCap>,
    /// Why the far cap is not the constrained triangulation [`VolumeOptions::far_cap`] asked
    /// for: the full cap was built, or a fan (see [`FarCapFallback`]).
    pub far_cap_fallback: Option<FarCapFallback>,
    /// The stages' wall times, if [`VolumeOptions::timings`] asked for them.
    pub timings: Option<StageTimings>,
    /// Edges at infinity wider than 120° split at their bisector (each adds one far vertex and
    /// one triangle on either side of the edge), in either layout: the GPU layout's bisectors
    /// are its extra vertices ([`VolumeIndexBuffer::extra_vertices`]). See `docs/precision.md`.
    pub far_edges_split: usize,
}

/// Scratch storage reused across builds (no allocation once warm).
#[derive(Clone, Debug, Default)]
pub struct VolumeScratch {
    lit: FaceSet,
    clusters: ClusterScratch,
    silhouette: Vec<SilhouetteEdge>,
    vertex_map: VertexMap,
    far_cap: FarCapScratch,
    cap_triangles: Vec<[u32; 3]>,
    /// The GPU layout's indices for a light that may need wide far edges split.
    staged: Vec<u32>,
    #[cfg(feature = "parallel")]
    parallel: parallel::ParallelScratch,
}

impl VolumeScratch {
    pub fn new() -> VolumeScratch {
        VolumeScratch::default()
    }
    /// Scratch whose builds spread one light over the threads of rayon's current pool (feature
    /// `parallel`): see [`set_parallel`](Self::set_parallel).
    ///
    /// ```
    /// use shadow_volume::{Light, ShadowCaster, VolumeOptions, VolumeScratch, glam::Vec3, mesh::shapes};
    /// use shadow_volume::volume::VolumeBuffers;
    ///
    /// let caster = ShadowCaster::new(&shapes::large_torus(300_000));
    /// let light = Light::point(Vec3::new(0.5, 3.0, 0.2))?;
    /// let (mut one, mut several) = (VolumeBuffers::new(), VolumeBuffers::new());
    /// let options = VolumeOptions::zfail();
    /// let stats = caster.build(&light, &options, &mut VolumeScratch::new(), &mut one)?;
    /// assert_eq!(caster.build(&light, &options, &mut VolumeScratch::parallel(), &mut several)?, stats);
    /// assert_eq!((one.vertices(), one.indices()), (several.vertices(), several.indices()));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[cfg(feature = "parallel")]
    pub fn parallel() -> VolumeScratch {
        let mut scratch = VolumeScratch::new();
        scratch.set_parallel(true);
        scratch
    }

    /// Whether builds with this scratch may spread one light over several threads (feature
    /// `parallel`; off by default). When on, a cost model decides per build: the linear
    /// silhouette path ([`SilhouetteMethod::Clustered`] and a settled
    /// [`SilhouetteMethod::Auto`] stay on one thread), a mesh of at least 200k faces, and more
    /// than one thread in rayon's current pool. The faces are then decided in blocks, one per
    /// thread, and the edge records scanned in blocks merged in block order: vertices, indices,
    /// ranges and stats are byte for byte those of one thread. Leave it off for scratch used
    /// inside [`ShadowCaster::build_many`], whose lights already fill the pool.
    #[cfg(feature = "parallel")]
    pub fn set_parallel(&mut self, enabled: bool) {
        self.parallel.enabled = enabled;
    }

    /// Whether [`set_parallel`](Self::set_parallel) is on.
    #[cfg(feature = "parallel")]
    pub fn is_parallel(&self) -> bool {
        self.parallel.enabled
    }

    /// The silhouette of the last build, in caster vertex numbers (as in
    /// [`ShadowCaster::mesh`]; [`ShadowCaster::vertex_order`] maps them to input vertices).
    pub fn silhouette(&self) -> &[SilhouetteEdge] {
        &self.silhouette
    }
    /// The lit faces of the last build, in caster face order (as in [`ShadowCaster::mesh`];
    /// [`ShadowCaster::face_order`] maps them to input faces).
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
///
/// Two casters are equal when every prepared part is: the mesh in caster order, both orders,
/// the topology, planes, clusters and bounds.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadowCaster {
    mesh: Mesh,
    /// Caster face `i` is input face `face_order[i]`.
    face_order: Vec<u32>,
    /// Caster vertex `j` is input vertex `vertex_order[j]`.
    vertex_order: Vec<u32>,
    topology: Topology,
    planes: FacePlanes,
    edges: ClusteredEdges,
    /// The interior records' faces as offsets in their clusters, for the scan.
    local_faces: LocalFaces,
    clusters_pay: bool,
    bounds: Bounds,
}

impl ShadowCaster {
    /// Prepares `mesh`: faces are renumbered along a Morton curve and vertices by first use in
    /// that order ([`reorder::for_locality`]: the set of triangles, by position and winding, is
    /// unchanged; [`face_order`](Self::face_order) and [`vertex_order`](Self::vertex_order) map
    /// the new numbers back), then topology, planes and clusters are built. The mesh should be
    /// welded (see [`crate::mesh::weld`]) so that seams do not open it.
    pub fn new(mesh: &Mesh) -> ShadowCaster {
        // One buffer for the stages' temporaries (sort keys, vertex stars, border records):
        // its pages are touched once, not once per stage.
        let mut scratch = Vec::new();
        let Reordered { mesh, face_order, vertex_order } = reorder::for_locality_in(mesh, &mut scratch);
        let topology = Topology::build_in(&mesh, &mut scratch);
        let (edges, planes) = ClusteredEdges::new(&mesh, &topology, &mut scratch);
        drop(scratch);
        let (clusters_pay, _) = refit::clusters_pay(mesh.triangles().len(), &edges);
        let bounds = mesh.bounds();
        let local_faces = LocalFaces::new(&edges);
        ShadowCaster { mesh, face_order, vertex_order, topology, planes, edges, local_faces, clusters_pay, bounds }
    }

    /// The mesh as renumbered for casting: its faces in caster order (see
    /// [`face_order`](Self::face_order)) and its vertices in caster order (see
    /// [`vertex_order`](Self::vertex_order)). Every output uses these numbers: face numbers in
    /// [`VolumeScratch::lit_faces`] and [`topology`](Self::topology), and mesh vertex numbers in
    /// [`VolumeScratch::silhouette`], the topology and the GPU layout
    /// ([`write_extrusion_vertices`](Self::write_extrusion_vertices) copies these positions, and
    /// [`build_indices`](Self::build_indices) indexes them). For the GPU layout, upload this
    /// mesh's positions (or the extrusion vertices), not the input's. The CPU layout
    /// ([`build`](Self::build)) numbers its own vertices.
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// The face permutation: caster face `i` (as in [`mesh`](Self::mesh),
    /// [`VolumeScratch::lit_faces`] and the topology) is input face `face_order()[i]`. Its
    /// corners are caster vertices: [`vertex_order`](Self::vertex_order) maps them back.
    ///
    /// ```
    /// use shadow_volume::{ShadowCaster, mesh::shapes};
    ///
    /// let input = shapes::unit_cube();
    /// let caster = ShadowCaster::new(&input);
    /// for (face, &original) in caster.face_order().iter().enumerate() {
    ///     let corners = caster.mesh().triangles()[face].map(|j| caster.mesh().positions()[j as usize]);
    ///     assert_eq!(corners, input.triangles()[original as usize].map(|i| input.positions()[i as usize]));
    /// }
    /// ```
    pub fn face_order(&self) -> &[u32] {
        &self.face_order
    }

    /// The vertex permutation: caster vertex `j` (as in [`mesh`](Self::mesh), the silhouette
    /// and the GPU layout) is input vertex `vertex_order()[j]`. Vertices are numbered in the
    /// order the caster's faces first use them, so that neighbouring faces read neighbouring
    /// vertices; vertices no face uses come last.
    ///
    /// ```
    /// use shadow_volume::{ShadowCaster, mesh::shapes};
    ///
    /// let input = shapes::icosphere(glam::Vec3::ZERO, 1.0, 2);
    /// let caster = ShadowCaster::new(&input);
    /// for (vertex, &original) in caster.vertex_order().iter().enumerate() {
    ///     assert_eq!(caster.mesh().positions()[vertex], input.positions()[original as usize]);
    /// }
    /// for (face, &original) in caster.face_order().iter().enumerate() {
    ///     let corners = caster.mesh().triangles()[face].map(|j| caster.vertex_order()[j as usize]);
    ///     assert_eq!(corners, input.triangles()[original as usize]);
    /// }
    /// ```
    pub fn vertex_order(&self) -> &[u32] {
        &self.vertex_order
    }
    /// Decides how every face (in caster order) is turned to `light`, into `out` (resized as
    /// needed, its storage reused), exactly; returns how many faces needed the exact predicate
    /// (the same count as [`VolumeStats::exact_facing_fallbacks`] of a linear build). A build
    /// does this itself: this is for engines that want the facing alone (and for tests).
    ///
    /// ```
    /// use shadow_volume::{Light, ShadowCaster, facing::{FaceSet, Facing}, glam::Vec3, mesh::shapes};
    ///
    /// let caster = ShadowCaster::new(&shapes::cuboid(Vec3::ZERO, Vec3::ONE));
    /// let mut facing = FaceSet::new();
    /// // On the edge between the top (y = 1) and front (z = 1) faces: four triangles hold it.
    /// caster.classify(&Light::point(Vec3::new(0.5, 1.0, 1.0))?, &mut facing);
    /// assert_eq!(facing.count(), 0); // nothing strictly lit
    /// assert_eq!(facing.in_plane_count(), 4);
    /// assert_eq!((0..12).filter(|&f| facing.facing(f) == Facing::Back).count(), 8);
    /// # Ok::<(), shadow_volume::LightError>(())
    /// ```
    pub fn classify(&self, light: &Light, out: &mut FaceSet) -> usize {
        self.planes.classify(&self.mesh, light, out)
    }

    /// [`classify`](Self::classify) with the fast path's bits assembled by `kernel`: the same
    /// decisions, bit for bit, whichever kernel (see [`FacingKernel`]). For comparing kernels.
    pub fn classify_with(&self, kernel: FacingKernel, light: &Light, out: &mut FaceSet) -> usize {
        self.planes.classify_range_with(kernel, &self.mesh, light, 0..self.mesh.triangles().len(), out)
    }
    pub fn topology(&self) -> &Topology {
        &self.topology
    }
    pub fn is_closed(&self) -> bool {
        self.topology.is_closed()
    }

    /// Builds a new buffer of the light-independent vertices of the GPU layout, in caster vertex
    /// order (see [`mesh`](Self::mesh)). It allocates `2N` vertices on every call; to refill a
    /// buffer you keep, use [`write_extrusion_vertices`](Self::write_extrusion_vertices).
    ///
    /// ```
    /// use shadow_volume::{ShadowCaster, glam::Vec3, mesh::shapes};
    ///
    /// let caster = ShadowCaster::new(&shapes::cuboid(Vec3::ZERO, Vec3::ONE));
    /// let built = caster.to_extrusion_vertices();
    /// let mut kept = Vec::new();
    /// caster.write_extrusion_vertices(&mut kept);
    /// assert_eq!(built.vertices(), &kept[..]);
    /// assert_eq!(kept.len(), 2 * caster.mesh().positions().len());
    /// ```
    pub fn to_extrusion_vertices(&self) -> ExtrusionVertices {
        ExtrusionVertices::new(&self.mesh)
    }

    /// Facing and silhouette for `light` into `scratch`.
    fn silhouette(
        &self,
        light: &Light,
        options: &VolumeOptions,
        scratch: &mut VolumeScratch,
    ) -> Result<SilhouettePass, VolumeBuildError> {
        let start = options.timings.then(Instant::now);
        let casting = options.casting.resolve(self.is_closed());
        if casting != CastingRule::TwoSided && !self.is_closed() {
            return Err(VolumeBuildError::NotClosed(self.topology.counts()));
        }
        if options.extrusion == Extrusion::ToRange && light.range().is_none() {
            return Err(VolumeBuildError::ExtrusionNeedsRange);
        }
        let cull = match (light.range(), options.range_cull, casting) {
            (Some(radius), RangeCulling::On, CastingRule::BackFaces | CastingRule::LitFaces) => Some(RangeCull {
                center: light.homogeneous().truncate(),
                radius,
                mark_as_lit: casting == CastingRule::BackFaces,
            }),
            _ => None,
        };
        let clustered = match options.silhouette {
            SilhouetteMethod::Auto => self.clusters_pay && self.clusters_pay_for(light, cull),
            SilhouetteMethod::Linear => false,
            SilhouetteMethod::Clustered => true,
        };
        #[cfg(feature = "parallel")]
        if !clustered && scratch.parallel.pays(self.mesh.triangles().len()) {
            let (lit, out) = (&mut scratch.lit, &mut scratch.silhouette);
            let timed = start.is_some();
            let (fallbacks, facing_done) = scratch.parallel.classify_and_scan(
                &self.planes,
                &self.edges,
                &self.local_faces,
                &self.mesh,
                light,
                cull,
                casting,
                lit,
                out,
                timed,
            );
            let clock = start.zip(facing_done).map(|(start, facing_done)| [start, facing_done, Instant::now()]);
            return Ok(SilhouettePass { casting, fallbacks, clustered, clock });
        }
        let (lit, out) = (&mut scratch.lit, &mut scratch.silhouette);
        let fallbacks = if clustered {
            self.edges.classify_clustered(&self.planes, &self.mesh, light, cull, &mut scratch.clusters, lit)
        } else {
            self.edges.classify_linear(&self.planes, &self.mesh, light, cull, lit)
        };
        let facing_done = start.map(|_| Instant::now());
        if clustered {
            self.edges.scan_clustered(&self.local_faces, &scratch.clusters, lit, casting, out);
        } else {
            self.edges.scan_linear(&self.local_faces, lit, casting, out);
        }
        let clock = start.zip(facing_done).map(|(start, facing_done)| [start, facing_done, Instant::now()]);
        Ok(SilhouettePass { casting, fallbacks, clustered, clock })
    }

    /// The per-light half of the cost model: whether enough clusters are settled whole (by their
    /// normal cone, or by lying beyond the range) for the clustered path to beat the linear one.
    /// A mixed cluster costs what the linear path pays for its faces and edges, plus its cone
    /// test and its border runs; a settled one costs its cone test alone. So the clustered path
    /// pays once the settled share passes a fixed break-even, which an even sample of the
    /// clusters estimates for a few microseconds.
    fn clusters_pay_for(&self, light: &Light, cull: Option<RangeCull>) -> bool {
        let cones = self.edges.cones();
        let step = cones.len().div_ceil(CLUSTER_SAMPLE).max(1);
        let l = light.homogeneous();
        let (mut sampled, mut settled) = (0usize, 0usize);
        for cone in cones.iter().step_by(step) {
            sampled += 1;
            let beyond_range = cull.is_some_and(|c| c.sphere(cone.center, cone.radius) == Some(true));
            settled += usize::from(beyond_range || cone.facing(l) != ClusterFacing::Mixed);
        }
        settled as f64 >= CLUSTERS_BREAK_EVEN * sampled as f64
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
        let far_cap = self.plan_far_cap(light, options, casting, scratch);
        let mut numbering = CpuNumbering {
            map: &mut scratch.vertex_map,
            vertices: &mut out.vertices,
            positions: self.mesh.positions(),
            light,
            finite_reach,
            apex,
            overflow: None,
        };
        let (ranges, compact_used) = emit(
            &self.mesh,
            &scratch.silhouette,
            &scratch.lit,
            casting,
            options.caps,
            directional,
            far_cap.compact.then_some(&scratch.cap_triangles[..]),
            &mut numbering,
            &mut out.indices,
        )
        .map_err(|needed| VolumeBuildError::IndexSinkFull { needed })?;
        out.ranges = ranges;
        let far_cap = far_cap.settled(compact_used);
        let overflow = numbering.overflow.map(|vertex| VolumeBuildError::FiniteFarVertexOverflow { vertex });
        let far_edges_split = match finite_reach {
            None => split_long_far_edges(out, light, &self.bounds, &mut scratch.vertex_map),
            Some(_) => 0,
        };
        if let Some(error) = overflow.or(check_index_count(out.indices.len()).err()) {
            out.clear();
            return Err(error);
        }
        Ok(VolumeStats { far_edges_split, ..pass.stats(&scratch.silhouette, out.ranges, far_cap) })
    }

    /// Builds the per-light indices of the GPU layout into `out` (cleared first, storage
    /// reused), with the light's extra far vertices in [`VolumeIndexBuffer::extra_vertices`].
    ///
    /// The indices refer to the `2N` light-independent vertices of
    /// [`write_extrusion_vertices`](Self::write_extrusion_vertices) followed by
    /// `out.extra_vertices()`: for a point light near the mesh (within `2/√3` of its bounding
    /// radius from its centre), every edge at infinity wider than 120° is split at its bisector
    /// as the CPU layout splits it (see `docs/precision.md`), and each bisector is one extra
    /// vertex `(L + D, 0)`, which the same vertex shader extrudes to its direction `D`. Upload
    /// them after the `2N` (they change with the light; most lights have none). The volume is
    /// then the CPU layout's, triangle for triangle, once shaded
    /// ([`ExtrusionVertices::shade_with_extra`]).
    ///
    /// Infinite extrusion only: [`Extrusion::ToRange`] gives
    /// [`VolumeBuildError::FiniteExtrusionNeedsCpuLayout`] whatever the light, since the shared
    /// far vertices cannot carry a per-light distance (an infinite volume would be clipped by
    /// the finite far plane that finite extrusion is for). A light for which the shader's f32
    /// `v - L` overflows at a vertex the volume uses (or an extra vertex's `L + D`) gives
    /// [`VolumeBuildError::GpuExtrusionOverflow`]; [`build`](Self::build) handles it.
    ///
    /// ```
    /// use shadow_volume::{Light, ShadowCaster, VolumeOptions, VolumeScratch, glam::Vec3, mesh::shapes};
    /// use shadow_volume::volume::VolumeIndexBuffer;
    ///
    /// // A light on a thin box's bottom face sees its long edges' ends nearly opposite ways.
    /// let caster = ShadowCaster::new(&shapes::cuboid(Vec3::ZERO, Vec3::new(4.0, 0.01, 0.01)));
    /// let light = Light::point(Vec3::new(2.0, 0.0, 0.005))?;
    /// let mut gpu = VolumeIndexBuffer::new();
    /// let stats = caster.build_indices(&light, &VolumeOptions::zfail(), &mut VolumeScratch::new(), &mut gpu)?;
    /// assert!(stats.far_edges_split > 0);
    /// assert_eq!(gpu.extra_vertices().len(), stats.far_edges_split);
    /// let vertex_count = 2 * caster.mesh().positions().len() + gpu.extra_vertices().len();
    /// assert!(gpu.indices().iter().all(|&i| (i as usize) < vertex_count));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn build_indices(
        &self,
        light: &Light,
        options: &VolumeOptions,
        scratch: &mut VolumeScratch,
        out: &mut VolumeIndexBuffer,
    ) -> Result<VolumeStats, VolumeBuildError> {
        out.indices.clear();
        out.extra_vertices.clear();
        out.ranges = VolumeRanges::default();
        let (stats, ranges) =
            self.build_indices_into(light, options, scratch, &mut out.indices, &mut out.extra_vertices)?;
        out.ranges = ranges;
        Ok(stats)
    }

    /// Builds the per-light indices of the GPU layout straight into `sink`, after what it
    /// already holds: a mapped GPU index buffer through [`SliceSink`](crate::volume::SliceSink),
    /// say, or several volumes one after another in one buffer. Returns the stats and the
    /// volume's ranges, counted from where it starts (`sink.len()` before the call).
    ///
    /// The light's extra far vertices (see [`build_indices`](Self::build_indices)) are appended
    /// to `extra_vertices`, and index `2N + k` means `extra_vertices[k]`: the vertex buffer
    /// these indices are drawn with is the `2N` vertices followed by `extra_vertices` as it is
    /// after the call. Pack several lights of one caster over one such buffer by passing the
    /// same `Vec`; clear it for a new buffer (another caster's, say).
    ///
    /// The rules of [`build_indices`](Self::build_indices) apply. The volume is sized before
    /// anything is written: a sink without room for all of it gets nothing and
    /// [`VolumeBuildError::IndexSinkFull`]. On any error the sink and `extra_vertices` are left
    /// as they were.
    pub fn build_indices_into<S: IndexSink>(
        &self,
        light: &Light,
        options: &VolumeOptions,
        scratch: &mut VolumeScratch,
        sink: &mut S,
        extra_vertices: &mut Vec<HVertex>,
    ) -> Result<(VolumeStats, VolumeRanges), VolumeBuildError> {
        if options.extrusion == Extrusion::ToRange {
            return Err(VolumeBuildError::FiniteExtrusionNeedsCpuLayout);
        }
        self.check_vertex_count()?;
        let pass = self.silhouette(light, options, scratch)?;
        let far_cap = self.plan_far_cap(light, options, pass.casting, scratch);
        let mut numbering = GpuNumbering { vertex_count: self.mesh.positions().len() as u32 };
        let (start, extra_start) = (sink.len(), extra_vertices.len());
        // A light that may see a far edge wider than 120° gets its volume staged, so that the
        // sink is sized once for the split volume.
        let staged = may_see_wide_far_edges(light, &self.bounds);
        let compact = far_cap.compact.then_some(&scratch.cap_triangles[..]);
        let (silhouette, lit) = (&scratch.silhouette[..], &scratch.lit);
        let emitted = match staged {
            #[cfg(feature = "parallel")]
            _ if !pass.clustered && scratch.parallel.pays(self.mesh.triangles().len()) => {
                let directional = !staged && light.is_directional();
                let (mesh, casting, caps) = (&self.mesh, pass.casting, options.caps);
                let job = crate::volume::GpuEmit {
                    mesh,
                    silhouette,
                    lit,
                    casting,
                    caps,
                    directional,
                    compact_far_cap: compact,
                    numbering,
                };
                if staged {
                    scratch.staged.clear();
                    scratch.parallel.emit_gpu(&job, &mut scratch.staged)
                } else {
                    scratch.parallel.emit_gpu(&job, sink)
                }
            }
            true => {
                scratch.staged.clear();
                let staging = &mut scratch.staged;
                emit(&self.mesh, silhouette, lit, pass.casting, options.caps, false, compact, &mut numbering, staging)
            }
            false => {
                let directional = light.is_directional();
                emit(
                    &self.mesh,
                    silhouette,
                    lit,
                    pass.casting,
                    options.caps,
                    directional,
                    compact,
                    &mut numbering,
                    sink,
                )
            }
        };
        let (mut ranges, compact_used) = emitted.map_err(|needed| VolumeBuildError::IndexSinkFull { needed })?;
        let far_cap = far_cap.settled(compact_used);
        let mut far_edges_split = 0;
        let error = if staged {
            self.split_staged(light, scratch, &mut ranges, extra_vertices).and_then(|split| {
                far_edges_split = split;
                let indices = if split > 0 { scratch.vertex_map.rebuilt() } else { &scratch.staged[..] };
                check_index_count(indices.len())?;
                if !sink.reserve(indices.len()) {
                    return Err(VolumeBuildError::IndexSinkFull { needed: indices.len() });
                }
                sink.extend_from_slice(indices);
                Ok(())
            })
        } else {
            match self.shader_overflow(light, &sink.written()[start..]) {
                Some(vertex) => Err(VolumeBuildError::GpuExtrusionOverflow { vertex }),
                None => check_index_count(sink.len() - start),
            }
        };
        if let Err(error) = error {
            sink.truncate(start);
            extra_vertices.truncate(extra_start);
            return Err(error);
        }
        Ok((VolumeStats { far_edges_split, ..pass.stats(&scratch.silhouette, ranges, far_cap) }, ranges))
    }

    /// The GPU layout's split of wide far edges, on the volume staged in `scratch.staged`: the
    /// bisectors appended to `extra`, the split indices in the vertex map's rebuilt list and
    /// `ranges` updated; how many edges were split (0: the staged volume stands).
    fn split_staged(
        &self,
        light: &Light,
        scratch: &mut VolumeScratch,
        ranges: &mut VolumeRanges,
        extra: &mut Vec<HVertex>,
    ) -> Result<usize, VolumeBuildError> {
        if let Some(vertex) = self.shader_overflow(light, &scratch.staged) {
            return Err(VolumeBuildError::GpuExtrusionOverflow { vertex });
        }
        let positions = self.mesh.positions();
        let mut far = GpuFarVertices { positions, light, extra, overflow: None };
        let split = split_wide_far_edges(&scratch.staged, *ranges, &mut far, &mut scratch.vertex_map);
        if let Some(vertex) = far.overflow {
            return Err(VolumeBuildError::GpuExtrusionOverflow { vertex });
        }
        let Some(split) = split else { return Ok(0) };
        if 2 * positions.len() + far.extra.len() > u32::MAX as usize {
            return Err(VolumeBuildError::TooLarge(2 * positions.len() + far.extra.len()));
        }
        *ranges = split;
        Ok(scratch.vertex_map.splits())
    }

    /// Decides the far cap, and builds the compact one into `scratch.cap_triangles`.
    fn plan_far_cap(
        &self,
        light: &Light,
        options: &VolumeOptions,
        casting: CastingRule,
        scratch: &mut VolumeScratch,
    ) -> FarCapPlan {
        let full = |fallback| FarCapPlan { used: Some(FarCap::Full), fallback, compact: false };
        if options.caps != Caps::ZFail || light.is_directional() {
            return FarCapPlan { used: None, fallback: None, compact: false };
        }
        if options.far_cap == FarCap::Full {
            return full(None);
        }
        if options.extrusion == Extrusion::ToRange {
            return full(Some(FarCapFallback::FiniteExtrusion));
        }
        let l = light.homogeneous().truncate();
        let normal = direction_past_bounds(l, &self.bounds).or_else(|| {
            let (positions, lit) = (self.mesh.positions(), &scratch.lit);
            let casting_faces =
                self.mesh.triangles().iter().enumerate().filter(move |&(f, _)| casting.sign(lit.facing(f as u32)) != 0);
            direction_of_points(l, casting_faces.flat_map(move |(_, t)| t.iter().map(move |&i| positions[i as usize])))
        });
        let Some(normal) = normal else {
            return full(Some(FarCapFallback::NotOneSided));
        };
        let (cap, triangles) = (&mut scratch.far_cap, &mut scratch.cap_triangles);
        match compact_far_cap(self.mesh.positions(), l, normal, &scratch.silhouette, cap, triangles) {
            Ok(fallback) => FarCapPlan { used: Some(FarCap::Compact), fallback, compact: true },
            Err(reason) => full(Some(reason)),
        }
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
        let far_copies = indices.iter().filter(|&&i| (n..2 * n).contains(&i));
        far_copies.map(|&i| i - n).find(|&v| !(positions[v as usize] - l).is_finite())
    }

    /// Both layouts number up to 2N + 1 vertices (near and far copies, and an apex) in u32.
    fn check_vertex_count(&self) -> Result<(), VolumeBuildError> {
        let needed = 2 * self.mesh.positions().len() + 1;
        if needed > u32::MAX as usize { Err(VolumeBuildError::TooLarge(needed)) } else { Ok(()) }
    }

    /// Builds one volume per light in parallel (rayon), into `outputs` (resized to the light
    /// count; each buffer's storage reused), with one [`VolumeScratch`] per run of lights from
    /// `pool`. Returns each light's result, in light order, from storage in `pool`. Keep `pool`
    /// and `outputs` across frames: once warm, a rebuild allocates nothing.
    ///
    /// ```
    /// use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratchPool};
    /// use shadow_volume::{Light, glam::Vec3, mesh::shapes};
    ///
    /// let caster = ShadowCaster::new(&shapes::unit_cube());
    /// let lights = [Light::point(Vec3::new(0.3, 4.0, 0.2))?, Light::directional(Vec3::new(0.1, -1.0, 0.2))?];
    /// let (mut pool, mut volumes) = (VolumeScratchPool::new(), Vec::new());
    /// for _frame in 0..2 {
    ///     let results = caster.build_many(&lights, &VolumeOptions::zfail(), &mut pool, &mut volumes);
    ///     assert_eq!(results.len(), 2);
    ///     assert_eq!(results[0].as_ref().unwrap().silhouette_edges, 4);
    /// }
    /// assert_eq!(volumes.len(), 2);
    /// # Ok::<(), shadow_volume::LightError>(())
    /// ```
    #[cfg(feature = "parallel")]
    pub fn build_many<'pool>(
        &self,
        lights: &[Light],
        options: &VolumeOptions,
        pool: &'pool mut VolumeScratchPool,
        outputs: &mut Vec<VolumeBuffers>,
    ) -> &'pool [Result<VolumeStats, VolumeBuildError>] {
        use rayon::prelude::*;
        outputs.resize_with(lights.len(), VolumeBuffers::new);
        let VolumeScratchPool { per_chunk, results } = pool;
        results.resize_with(lights.len(), || Ok(VolumeStats::default()));
        if lights.is_empty() {
            return results;
        }
        // Fixed runs of lights, each with its own scratch: the same light always meets the same
        // scratch, so after one frame with these lights no scratch grows again (a scratch per
        // worker thread would meet whichever lights work stealing hands it, and could grow on
        // any later frame). Four runs per thread keep the work balanced.
        let runs = (4 * rayon::current_num_threads()).min(lights.len());
        let run_length = lights.len().div_ceil(runs);
        per_chunk.resize_with(lights.len().div_ceil(run_length), VolumeScratch::new);
        lights
            .par_chunks(run_length)
            .zip(outputs.par_chunks_mut(run_length))
            .zip(results.par_chunks_mut(run_length))
            .zip(per_chunk.par_iter_mut())
            .for_each(|(((lights, outs), results), scratch)| {
                for ((light, out), result) in lights.iter().zip(outs).zip(results) {
                    *result = self.build(light, options, scratch, out);
                }
            });
        results
    }
}

/// Scratch for [`ShadowCaster::build_many`]: a [`VolumeScratch`] per run of lights and the
/// per-light results, kept by the caller across frames so that a warm rebuild allocates nothing.
#[cfg(feature = "parallel")]
#[derive(Debug, Default)]
pub struct VolumeScratchPool {
    per_chunk: Vec<VolumeScratch>,
    results: Vec<Result<VolumeStats, VolumeBuildError>>,
}

#[cfg(feature = "parallel")]
impl VolumeScratchPool {
    pub fn new() -> VolumeScratchPool {
        VolumeScratchPool::default()
    }
}

/// Clusters whose cones the per-light cost model tests, evenly spaced.
const CLUSTER_SAMPLE: usize = 256;

/// The share of clusters settled whole above which the clustered path is faster than the
/// linear one (measured by `benches/volume.rs` on scans and tori, with a margin towards linear).
const CLUSTERS_BREAK_EVEN: f64 = 0.5;

/// Index counts (and the ranges over them) are stored as u32.
fn check_index_count(indices: usize) -> Result<(), VolumeBuildError> {
    if indices > u32::MAX as usize { Err(VolumeBuildError::TooLarge(indices)) } else { Ok(()) }
}

/// The far cap chosen for one build.
#[derive(Clone, Copy)]
struct FarCapPlan {
    used: Option<FarCap>,
    fallback: Option<FarCapFallback>,
    /// Whether the compact triangles in the scratch are the far cap.
    compact: bool,
}

impl FarCapPlan {
    /// The plan once `emit` has kept (or, not being smaller, refused) the compact cap.
    fn settled(self, compact_used: bool) -> FarCapPlan {
        if self.compact && !compact_used {
            FarCapPlan { used: Some(FarCap::Full), fallback: Some(FarCapFallback::NotSmaller), compact: false }
        } else {
            self
        }
    }
}

/// What the facing and silhouette stages decided, and (if timed) when they began and ended.
struct SilhouettePass {
    casting: CastingRule,
    fallbacks: usize,
    clustered: bool,
    /// Start, facing done, silhouette done.
    clock: Option<[Instant; 3]>,
}

impl SilhouettePass {
    /// The build's statistics, with extrusion timed up to now.
    fn stats(&self, silhouette: &[SilhouetteEdge], ranges: VolumeRanges, far_cap: FarCapPlan) -> VolumeStats {
        VolumeStats {
            silhouette_edges: silhouette.len(),
            side_triangles: ranges.side_indices as usize / 3,
            far_cap_triangles: ranges.far_cap_indices as usize / 3,
            near_cap_triangles: ranges.near_cap_indices as usize / 3,
            exact_facing_fallbacks: self.fallbacks,
            casting: self.casting,
            clustered: self.clustered,
            far_cap: far_cap.used,
            far_cap_fallback: far_cap.fallback,
            timings: self.clock.map(|[start, facing_done, silhouette_done]| StageTimings {
                facing: facing_done - start,
                silhouette: silhouette_done - facing_done,
                extrude: silhouette_done.elapsed(),
            }),
            far_edges_split: 0,
        }
    }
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

/// What a GPU needs to decide facing with the facing fast path's formula (issue 19).
impl ShadowCaster {
    /// The face planes of the facing fast path (see [`crate::facing`]), one entry per face in
    /// caster order, as four arrays: normal x, y, z and offset `d`, in f32. Each plane is the
    /// exact `n = (b − a) × (c − a)`, `d = −n·a` scaled by a power of two (so that its largest
    /// normal component lies in [1, 2)) and rounded to f32; an exactly degenerate face has the
    /// zero plane. `n·L.xyz + d·L.w` then has the sign of the facing value `D` wherever it is
    /// clear of its rounding error; a shader decides facing from it (and the band from the
    /// vertices) without the CPU.
    ///
    /// ```
    /// use shadow_volume::{ShadowCaster, glam::Vec3, mesh::shapes};
    ///
    /// let caster = ShadowCaster::new(&shapes::cuboid(Vec3::ZERO, Vec3::ONE));
    /// let [x, y, z, d] = caster.face_planes();
    /// assert_eq!(x.len(), caster.mesh().triangles().len());
    /// for face in 0..x.len() {
    ///     let largest = x[face].abs().max(y[face].abs()).max(z[face].abs());
    ///     assert!((1.0..=2.0).contains(&largest));
    ///     // The cube's corner (0, 0, 0) lies on or behind every face plane.
    ///     assert!(d[face] <= 0.0);
    /// }
    /// ```
    pub fn face_planes(&self) -> [&[f32]; 4] {
        self.planes.components()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes;

    #[test]
    fn stage_timings_only_when_asked() {
        let caster = ShadowCaster::new(&shapes::icosphere(Vec3::ZERO, 1.0, 5));
        let light = Light::point(Vec3::new(2.0, 3.0, 1.0)).unwrap();
        let (mut scratch, mut volume, mut indices) =
            (VolumeScratch::new(), VolumeBuffers::new(), VolumeIndexBuffer::new());
        for silhouette in [SilhouetteMethod::Linear, SilhouetteMethod::Clustered] {
            let untimed = VolumeOptions { silhouette, ..VolumeOptions::default() };
            let timed = VolumeOptions { timings: true, ..untimed };
            assert_eq!(caster.build(&light, &untimed, &mut scratch, &mut volume).unwrap().timings, None);
            assert_eq!(caster.build_indices(&light, &untimed, &mut scratch, &mut indices).unwrap().timings, None);
            let stats = caster.build(&light, &timed, &mut scratch, &mut volume).unwrap();
            let t = stats.timings.expect("asked for");
            assert!(t.facing + t.silhouette + t.extrude > Duration::ZERO, "{t:?}");
            assert!(caster.build_indices(&light, &timed, &mut scratch, &mut indices).unwrap().timings.is_some());
        }
    }

    #[test]
    fn face_order_maps_caster_faces_to_input_faces() {
        let input = shapes::icosphere(Vec3::new(0.5, -0.25, 2.0), 1.0, 3);
        let caster = ShadowCaster::new(&input);
        let order = caster.face_order();
        assert_eq!(order.len(), input.triangles().len());
        let mut seen = vec![false; order.len()];
        let vertices = caster.vertex_order();
        for (face, &original) in order.iter().enumerate() {
            assert!(!std::mem::replace(&mut seen[original as usize], true), "input face {original} twice");
            let corners = caster.mesh().triangles()[face].map(|j| vertices[j as usize]);
            assert_eq!(corners, input.triangles()[original as usize]);
        }
        assert!(order.iter().enumerate().any(|(face, &original)| face as u32 != original), "renumbered");
    }

    /// A square grid of `n` × `n` cells, rippled so that every cluster's normals tilt up to
    /// about 50° from +z: cones that settle a cluster for a light above, and none for a grazing
    /// one.
    fn rippled_grid(n: u32) -> Mesh {
        let positions = (0..=n)
            .flat_map(|j| (0..=n).map(move |i| (i as f32 * 0.1, j as f32 * 0.1)))
            .map(|(x, y)| {
                Vec3::new(x, y, 0.1 * (x * 4.0 * std::f32::consts::PI).sin() * (y * 4.0 * std::f32::consts::PI).sin())
            })
            .collect();
        let at = |i: u32, j: u32| j * (n + 1) + i;
        let triangles = (0..n)
            .flat_map(|j| {
                (0..n).flat_map(move |i| {
                    [[at(i, j), at(i + 1, j), at(i + 1, j + 1)], [at(i, j), at(i + 1, j + 1), at(i, j + 1)]]
                })
            })
            .collect();
        Mesh::new(positions, triangles).unwrap()
    }

    #[test]
    fn auto_falls_back_to_linear_per_light_when_clusters_cannot_pay() {
        let caster = ShadowCaster::new(&rippled_grid(160));
        assert!(caster.clusters_pay, "the mesh's cones are useful");
        let overhead = Light::point(Vec3::new(8.0, 8.0, 50.0)).unwrap();
        let grazing = Light::directional(Vec3::new(1.0, 0.3, -0.05)).unwrap();
        let (mut scratch, mut linear_scratch) = (VolumeScratch::new(), VolumeScratch::new());
        let (mut volume, mut linear_volume) = (VolumeBuffers::new(), VolumeBuffers::new());
        let auto = VolumeOptions::default();
        let linear = VolumeOptions { silhouette: SilhouetteMethod::Linear, ..auto };
        for (light, clustered) in [(overhead, true), (grazing, false)] {
            let stats = caster.build(&light, &auto, &mut scratch, &mut volume).unwrap();
            assert_eq!(stats.clustered, clustered, "{light:?}");
            caster.build(&light, &linear, &mut linear_scratch, &mut linear_volume).unwrap();
            assert_eq!(scratch.silhouette(), linear_scratch.silhouette());
            assert_eq!(volume, linear_volume);
        }
    }

    #[test]
    fn index_counts_beyond_u32_are_refused() {
        assert!(check_index_count(u32::MAX as usize).is_ok());
        assert_eq!(check_index_count(u32::MAX as usize + 1), Err(VolumeBuildError::TooLarge(u32::MAX as usize + 1)));
    }
}
