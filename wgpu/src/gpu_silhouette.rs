//! GPU silhouettes (issue 19): the caster's buffers are uploaded once ([`GpuCaster`]); per
//! light, three compute passes ([`SilhouettePipelines::encode`]) decide each face's facing with
//! the crate's in-plane band rule in f32, each edge record's multiplicity from its faces (the
//! CPU topology's records, non-manifold leftovers and inconsistent pairs included), and append
//! the volume's indices over the 2N-vertex layout through workgroup and global atomics into a
//! [`GpuVolumeOutput`]: `|m|` side quads wound by the sign of `m` (apex triangles for a
//! directional light), and for z-fail the near cap and (for a point light) the full far cap
//! from the casting faces. The output's header holds the arguments of `draw_indexed_indirect`,
//! so the CPU never reads the count ([`Renderer::render_gpu_silhouette`] draws it).
//!
//! One shader ([`SILHOUETTE_SHADER`]) holds these rules once, over *slots*: one light here is a
//! batch of one. Many lights of one caster go in one dispatch per pass with
//! [`crate::gpu_silhouette_batch`] (one slot, a header and an index range, per light in one
//! buffer), and several casters with [`crate::gpu_silhouette_set`].
//!
//! A skinned caster is skinned (and its face planes recomputed) by two dispatches before these,
//! in the same compute pass or one of its own ([`crate::skinned_silhouette`]); the dispatches
//! here then run over its buffers unchanged.
//!
//! An index buffer too small for the volume is detected on the GPU: the draw's index count is
//! then 0 (nothing is drawn, never a truncated volume) and [`GpuVolumeOutput::read_status`]
//! reports the overflow with the count that was needed.
//!
//! Facing is the fast path's formula, `D = plane·L` with the f32 plane of
//! `ShadowCaster::face_planes`, against the band `β·S` with `S` from the vertices in f32. It
//! differs from `ShadowCaster::classify` only where f32 rounding puts a face on the other side
//! of the band's edge. Unlike the CPU, the GPU path does not build the compact far cap: its far
//! cap is one triangle per casting face. Nor does it split far edges wider than 120° (which
//! only a point light close to the caster sees): the edge pass detects a side quad whose ends
//! are more than 120° apart seen from the light (in f32, so about 120°), and the volume is then
//! not drawn ([`IndexStatus::wide_far_edges`], [`GpuSilhouetteError::WideFarEdges`] from
//! [`IndexStatus::check`]); build such a light's volume on the CPU. A light whose far copies
//! could overflow f32 in the vertex shader (the CPU's `VolumeBuildError::GpuExtrusionOverflow`,
//! decided here from the caster's bounds, so conservatively) is refused by
//! [`SilhouettePipelines::encode`] with [`GpuSilhouetteError::ExtrusionOverflow`].
//!
//! ```
//! use shadow_volume::{Light, ShadowCaster, glam::Vec3, mesh::shapes, verify::compare::Method};
//! use shadow_volume_wgpu::Gpu;
//! use shadow_volume_wgpu::gpu_silhouette::{GpuCaster, GpuSilhouetteOptions, SilhouettePipelines};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let Ok(gpu) = Gpu::new() else { return Ok(()) }; // no adapter here: nothing to show
//! let caster = ShadowCaster::new(&shapes::unit_cube());
//! let pipelines = SilhouettePipelines::new(&gpu)?;
//! let on_gpu = GpuCaster::new(&gpu, &caster)?; // once per caster
//! let output = pipelines.output(&gpu, &on_gpu, 1024)?; // once per light, reused every frame
//! let light = Light::point(Vec3::new(0.3, 4.0, 0.2))?;
//! let options = GpuSilhouetteOptions::for_method(Method::ZFail);
//! pipelines.run(&gpu, &on_gpu, &output, &light, &options)?; // or `encode` into a frame's encoder
//! // Draw with `Renderer::render_gpu_silhouette` (or `draw_indexed_indirect(&output.buffer, 0)`);
//! // reading the count back is only for checks.
//! let status = output.read_status(&gpu)?;
//! // The top face's outline: 4 quads of 6 indices; 10 casting faces, near and far cap each.
//! assert_eq!(status.index_count, 4 * 6 + 10 * 6);
//! # Ok(())
//! # }
//! ```

use std::fmt;

use bytemuck::{Pod, Zeroable};
use glam::DVec3;
use shadow_volume::Light;
use shadow_volume::caster::{Casting, ShadowCaster};
use shadow_volume::facing::Facing;
use shadow_volume::topology::{Edge, EdgeCounts};
use shadow_volume::verify::compare::Method;
use shadow_volume::volume::{Caps, ExtrusionVertices, HVertex};
use wgpu::util::DeviceExt;

use crate::compute::{read_buffer, submit_validated};
use crate::gpu_silhouette_batch::{BatchPipelines, BatchVolumeOutput};
use crate::gpu_silhouette_set::MAX_CASTERS;
use crate::passes::IndirectVolumeDraw;
use crate::{Frame, FrameVolume, Gpu, GpuError, Renderer, Scene};

/// The compute shader of every GPU silhouette (one light, a batch, a caster set): `face_pass`,
/// `edge_pass` and `finish`, each over every slot of a dispatch.
pub const SILHOUETTE_SHADER: &str = include_str!("silhouette.wgsl");

/// Words of a [`GpuVolumeOutput`] buffer before its indices: the five arguments of
/// `draw_indexed_indirect`, the count asked for, the overflow flag and the wide-far-edge flag.
pub const HEADER_WORDS: u32 = 8;

/// Why a GPU silhouette cannot be set up or run.
#[derive(Debug)]
#[non_exhaustive]
pub enum GpuSilhouetteError {
    /// One-sided casting needs a closed mesh (as `VolumeBuildError::NotClosed`).
    NotClosed(EdgeCounts),
    /// The 2N vertices (and their far copies' indices) do not fit u32.
    TooManyVertices(usize),
    /// A buffer exceeds the device's storage binding limit.
    BufferTooLarge { what: &'static str, bytes: u64, limit: u64 },
    /// The device refused something (no compute shaders, say).
    Gpu(GpuError),
    /// The vertex shader's far copies `v·L.w − L.xyz` could overflow f32 for this light (as the
    /// CPU's `VolumeBuildError::GpuExtrusionOverflow`): refused before anything is encoded.
    ExtrusionOverflow,
    /// The read-back status says the volume did not fit its index buffer ([`IndexStatus::check`]).
    IndexOverflow { needed: u32, capacity: u32 },
    /// The read-back status says a side quad's far edge spans more than 120° seen from the
    /// light, which the GPU path does not split: nothing was drawn ([`IndexStatus::check`]).
    WideFarEdges,
    /// A batch needs between 1 and `limit` slots (lights) ([`crate::gpu_silhouette_batch::MAX_LIGHTS`],
    /// or the device's `max_compute_workgroups_per_dimension` if lower).
    TooManyLights { lights: usize, limit: usize },
    /// A batch was given a different number of lights (runs) than its output has slots.
    LightCountMismatch { lights: usize, slots: usize },
    /// A caster set needs between 1 and `limit` casters ([`crate::gpu_silhouette_set::MAX_CASTERS`]).
    TooManyCasters { casters: usize, limit: usize },
    /// A slot names caster `caster` of a set of `casters`.
    NoSuchCaster { caster: usize, casters: usize },
    /// Slot `slot` of an output of `slots`.
    NoSuchSlot { slot: usize, slots: usize },
    /// An output is encoded with another caster (or set) than the one it was made for.
    ForeignOutput,
    /// A caster given to refresh caster `caster` of a set has other counts than the one it holds.
    MismatchedCaster { caster: usize },
}

impl fmt::Display for GpuSilhouetteError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GpuSilhouetteError::NotClosed(counts) => write!(
                f,
                "one-sided casting needs a closed mesh ({} boundary, {} non-manifold, {} inconsistent edges); cast two-sided",
                counts.boundary, counts.non_manifold, counts.inconsistent
            ),
            GpuSilhouetteError::TooManyVertices(n) => write!(f, "{n} volume vertices do not fit u32 indices"),
            GpuSilhouetteError::BufferTooLarge { what, bytes, limit } => {
                write!(f, "the {what} buffer needs {bytes} bytes, beyond the device's storage binding limit of {limit}")
            }
            GpuSilhouetteError::Gpu(e) => write!(f, "{e}"),
            GpuSilhouetteError::ExtrusionOverflow => write!(
                f,
                "the GPU layout's extrusion v - L could overflow f32 for this light; use the CPU layout (ShadowCaster::build)"
            ),
            GpuSilhouetteError::IndexOverflow { needed, capacity } => {
                write!(f, "the GPU volume needs {needed} indices, beyond its buffer's {capacity}: nothing was drawn")
            }
            GpuSilhouetteError::WideFarEdges => write!(
                f,
                "a far edge spans more than 120° from this light, which GPU silhouettes do not split: nothing was drawn; build this light's volume on the CPU (ShadowCaster::build_indices)"
            ),
            GpuSilhouetteError::TooManyLights { lights, limit } => {
                write!(f, "a batch of {lights} lights: it needs between 1 and {limit}")
            }
            GpuSilhouetteError::LightCountMismatch { lights, slots } => {
                write!(f, "{lights} lights for a batched output of {slots} slots: give one light per slot")
            }
            GpuSilhouetteError::TooManyCasters { casters, limit } => {
                write!(f, "a caster set of {casters} casters: it needs between 1 and {limit}")
            }
            GpuSilhouetteError::NoSuchCaster { caster, casters } => {
                write!(f, "no caster {caster} in a set of {casters}")
            }
            GpuSilhouetteError::NoSuchSlot { slot, slots } => write!(f, "no slot {slot} in an output of {slots}"),
            GpuSilhouetteError::ForeignOutput => {
                write!(f, "the output was made for another caster or caster set than the one given")
            }
            GpuSilhouetteError::MismatchedCaster { caster } => write!(
                f,
                "caster {caster} of the set has other face, edge or vertex counts than the caster given to refresh it"
            ),
        }
    }
}

impl std::error::Error for GpuSilhouetteError {}

impl From<GpuError> for GpuSilhouetteError {
    fn from(e: GpuError) -> GpuSilhouetteError {
        GpuSilhouetteError::Gpu(e)
    }
}

/// One face as the shader reads it.
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
#[repr(C)]
pub(crate) struct FaceRecord {
    plane: [f32; 4],
    band: [f32; 4],
    corners: [u32; 4],
}

/// One caster's row of the shader's caster table (`Caster` in the shader): where its faces,
/// edge records and 2N vertices start in the bound buffers, and how many there are.
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
#[repr(C)]
pub(crate) struct CasterEntry {
    pub(crate) face_offset: u32,
    pub(crate) face_count: u32,
    pub(crate) edge_offset: u32,
    pub(crate) edge_count: u32,
    pub(crate) manifold_end: u32,
    pub(crate) inconsistent_end: u32,
    pub(crate) vertex_offset: u32,
    pub(crate) vertex_count: u32,
}

/// What the host needs of one caster to encode its slots.
#[derive(Clone, Debug)]
pub(crate) struct CasterInfo {
    pub(crate) entry: CasterEntry,
    pub(crate) closed: bool,
    pub(crate) counts: EdgeCounts,
    /// The face planes are recomputed on the GPU (a skinned caster's): the face pass takes
    /// `D = n·(L − a)` from corner `a`, as the CPU's rule states it.
    pub(crate) relative_planes: bool,
    /// `R = max |v|₁` over the vertices, for scaling the light.
    reach: f64,
    /// `max |v|∞` over the vertices, for the extrusion's overflow check.
    reach_max: f64,
}

/// A caster's light-independent buffers on the GPU, uploaded once: the 2N-vertex layout
/// (also the volume's vertex buffer), the faces with their planes and band products, and the
/// topology's edge records.
#[derive(Debug)]
pub struct GpuCaster {
    /// `ShadowCaster::write_extrusion_vertices`: usable as a vertex and a storage buffer.
    pub vertices: wgpu::Buffer,
    pub(crate) faces: wgpu::Buffer,
    pub(crate) edges: wgpu::Buffer,
    /// The caster table of one row (offsets 0).
    table: wgpu::Buffer,
    pub(crate) info: CasterInfo,
}

/// The buffers the silhouette passes bind and the casters they hold: a [`GpuCaster`], or a
/// [`GpuCasterSet`](crate::gpu_silhouette_set::GpuCasterSet).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Geometry<'a> {
    pub(crate) vertices: &'a wgpu::Buffer,
    pub(crate) faces: &'a wgpu::Buffer,
    pub(crate) edges: &'a wgpu::Buffer,
    pub(crate) table: &'a wgpu::Buffer,
    pub(crate) casters: &'a [CasterInfo],
}

/// The band products of one face: `|e₁(v)|·|e₂(v)|` at each corner in the scale of its stored
/// plane. The scale is the power of two that took the exact normal to the stored one; a face
/// whose stored plane is zero gets zero (in-plane for every light, as on the CPU).
fn band_products(corners: [DVec3; 3], plane: [f32; 3]) -> [f32; 3] {
    let [a, b, c] = corners;
    let normal = (b - a).cross(c - a);
    let stored = DVec3::from_array(plane.map(f64::from));
    let j = (0..3).max_by(|&i, &k| stored[i].abs().total_cmp(&stored[k].abs())).unwrap_or(0);
    if stored[j] == 0.0 {
        return [0.0; 3];
    }
    let ratio = (stored[j] / normal[j]).abs();
    if !(ratio.is_finite() && ratio > 0.0) {
        // The stored plane is not the rounded exact normal (its rounding error dominated): an
        // unbounded band, so the face is in-plane, as its f64 rule says of so thin a face.
        return [f32::MAX; 3];
    }
    let scale = 2f64.powi(ratio.log2().round() as i32);
    let (ab, ac, bc) = ((b - a).length(), (c - a).length(), (c - b).length());
    [ab * ac, ab * bc, ac * bc].map(|k| ((k * scale) as f32).min(f32::MAX))
}

pub(crate) fn storage_limit(gpu: &Gpu, what: &'static str, bytes: u64) -> Result<(), GpuSilhouetteError> {
    let limit = gpu.device.limits().max_storage_buffer_binding_size;
    if bytes > limit { Err(GpuSilhouetteError::BufferTooLarge { what, bytes, limit }) } else { Ok(()) }
}

/// One caster's records as the shader reads them, before upload, with its table row at
/// offset 0 (a set moves the offsets as it concatenates).
struct CasterRecords {
    faces: Vec<FaceRecord>,
    edges: Vec<Edge>,
    vertices: Vec<HVertex>,
    info: CasterInfo,
}

impl CasterRecords {
    fn new(caster: &ShadowCaster) -> Result<CasterRecords, GpuSilhouetteError> {
        let mesh = caster.mesh();
        let positions = mesh.positions();
        let n = positions.len();
        if 2 * n + 1 > u32::MAX as usize {
            return Err(GpuSilhouetteError::TooManyVertices(2 * n));
        }
        let [x, y, z, d] = caster.face_planes();
        let faces: Vec<FaceRecord> = mesh
            .triangles()
            .iter()
            .enumerate()
            .map(|(f, t)| {
                let plane = [x[f], y[f], z[f]];
                let [ka, kb, kc] = band_products(t.map(|i| positions[i as usize].as_dvec3()), plane);
                FaceRecord { plane: [x[f], y[f], z[f], d[f]], band: [ka, kb, kc, 0.0], corners: [t[0], t[1], t[2], 0] }
            })
            .collect();
        let topology = caster.topology();
        let mut vertices = Vec::new();
        caster.write_extrusion_vertices(&mut vertices);
        let manifold_end = topology.manifold_edges().len();
        let entry = CasterEntry {
            face_count: faces.len() as u32,
            edge_count: topology.edges().len() as u32,
            manifold_end: manifold_end as u32,
            inconsistent_end: (manifold_end + topology.inconsistent_edges().len()) as u32,
            vertex_count: n as u32,
            ..CasterEntry::default()
        };
        let info = CasterInfo {
            entry,
            closed: topology.is_closed(),
            counts: topology.counts(),
            relative_planes: false,
            reach: positions.iter().map(|p| p.abs().element_sum() as f64).fold(f64::MIN_POSITIVE, f64::max),
            reach_max: positions.iter().map(|p| f64::from(p.abs().max_element())).fold(0.0, f64::max),
        };
        Ok(CasterRecords { faces, edges: topology.edges().to_vec(), vertices, info })
    }
}

/// The contents of one geometry buffer: bytes, or that many zeroed bytes (to be filled on the GPU).
#[derive(Clone, Copy)]
pub(crate) enum Fill<'a> {
    Bytes(&'a [u8]),
    Zeroed(u64),
}

/// Creates the vertex, face, edge and caster-table buffers, in that order, checking the
/// storage binding limit. Each can be copied from and into (a set is filled from casters).
pub(crate) fn upload_geometry(
    gpu: &Gpu,
    [vertices, faces, edges]: [Fill<'_>; 3],
    table: &[CasterEntry],
) -> Result<[wgpu::Buffer; 4], GpuSilhouetteError> {
    let copies = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
    let buffer = |what: &'static str,
                  fill: Fill<'_>,
                  usage: wgpu::BufferUsages|
     -> Result<wgpu::Buffer, GpuSilhouetteError> {
        let label = Some(what);
        match fill {
            // Bindings may not be empty: pad an empty mesh's buffers.
            Fill::Bytes([]) | Fill::Zeroed(0) => Ok(gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label,
                size: 48,
                usage,
                mapped_at_creation: false,
            })),
            Fill::Bytes(contents) => {
                storage_limit(gpu, what, contents.len() as u64)?;
                Ok(gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label, contents, usage }))
            }
            Fill::Zeroed(size) => {
                storage_limit(gpu, what, size)?;
                // wgpu zeroes new buffers.
                Ok(gpu.device.create_buffer(&wgpu::BufferDescriptor { label, size, usage, mapped_at_creation: false }))
            }
        }
    };
    // The table is a fixed-size uniform array (MAX_CASTERS rows in the shader).
    let mut rows = vec![CasterEntry::default(); MAX_CASTERS];
    rows[..table.len()].copy_from_slice(table);
    Ok([
        buffer("caster vertices", vertices, copies | wgpu::BufferUsages::VERTEX)?,
        buffer("caster faces", faces, copies)?,
        buffer("caster edges", edges, copies)?,
        gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("caster table"),
            contents: bytemuck::cast_slice(&rows),
            usage: wgpu::BufferUsages::UNIFORM,
        }),
    ])
}

impl GpuCaster {
    /// Uploads `caster`'s buffers.
    pub fn new(gpu: &Gpu, caster: &ShadowCaster) -> Result<GpuCaster, GpuSilhouetteError> {
        let records = CasterRecords::new(caster)?;
        let fills = [
            Fill::Bytes(bytemuck::cast_slice(&records.vertices)),
            Fill::Bytes(bytemuck::cast_slice(&records.faces)),
            Fill::Bytes(bytemuck::cast_slice(&records.edges)),
        ];
        let [vertices, faces, edges, table] = upload_geometry(gpu, fills, &[records.info.entry])?;
        Ok(GpuCaster { vertices, faces, edges, table, info: records.info })
    }

    pub fn face_count(&self) -> usize {
        self.info.entry.face_count as usize
    }

    /// Edge records, as in `Topology::edges`.
    pub fn edge_count(&self) -> usize {
        self.info.entry.edge_count as usize
    }

    /// The most indices any light's volume can need: a near and a far cap triangle per face,
    /// and two quads per edge record (`|m| ≤ 2`). An output this large never overflows.
    pub fn max_indices(&self) -> u64 {
        self.info.max_indices()
    }

    pub(crate) fn geometry(&self) -> Geometry<'_> {
        Geometry {
            vertices: &self.vertices,
            faces: &self.faces,
            edges: &self.edges,
            table: &self.table,
            casters: std::slice::from_ref(&self.info),
        }
    }
}

impl CasterInfo {
    /// See [`GpuCaster::max_indices`].
    pub(crate) fn max_indices(&self) -> u64 {
        6 * u64::from(self.entry.face_count) + 12 * u64::from(self.entry.edge_count)
    }

    /// Whether the vertex shader's f32 `v·L.w − L.xyz` could overflow at some vertex: each
    /// component is at most `max |v|∞·|L.w| + |L.xyz|∞` (conservative: the CPU checks only the
    /// vertices a volume uses).
    pub(crate) fn extrusion_may_overflow(&self, light: &Light) -> bool {
        let l = light.homogeneous().as_dvec4();
        let bound = self.reach_max * l.w.abs() + l.truncate().abs().max_element();
        // A NaN bound (none here: lights and positions are finite) would refuse too.
        bound.is_nan() || bound >= f64::from(f32::MAX)
    }

    /// `light` scaled by a power of two so that `|L.xyz|₁ + R·|L.w|` lies near [1, 2), as the
    /// CPU fast path scales it: no f32 product in the shader overflows, and every facing value
    /// keeps its sign exactly.
    pub(crate) fn scaled_light(&self, light: &Light) -> [f32; 4] {
        let l = light.homogeneous().as_dvec4();
        let size = l.truncate().abs().element_sum() + self.reach * l.w.abs();
        let factor = 2f64.powi(-(size.log2().floor() as i32));
        (l * factor).as_vec4().to_array()
    }
}

/// What a GPU silhouette builds: the casting request (resolved by the mesh, as the CPU does)
/// and the caps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GpuSilhouetteOptions {
    pub casting: Casting,
    /// z-pass: sides only; z-fail: sides and both caps.
    pub caps: Caps,
}

impl GpuSilhouetteOptions {
    /// The caps `method` draws, casting by the mesh.
    pub fn for_method(method: Method) -> GpuSilhouetteOptions {
        let caps = if method == Method::ZPass { Caps::ZPass } else { Caps::ZFail };
        GpuSilhouetteOptions { casting: Casting::Auto, caps }
    }
}

/// The index buffer of one light's GPU volume, with its indirect-draw header, and the scratch
/// that holds each face's facing and each edge record's multiplicity: a batch output of one
/// slot. Reused across frames.
#[derive(Debug)]
pub struct GpuVolumeOutput {
    /// [`HEADER_WORDS`] header words (the first five are the arguments of
    /// `draw_indexed_indirect`, whose first index skips the header), then the indices.
    pub buffer: wgpu::Buffer,
    pub(crate) slot: BatchVolumeOutput,
}

/// What the GPU reported about one output's index buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IndexStatus {
    /// Indices the volume needs.
    pub needed: u32,
    /// Room in the buffer.
    pub capacity: u32,
    /// The volume did not fit: the indirect draw draws nothing.
    pub overflowed: bool,
    /// What the indirect draw draws: `needed`, or 0 on overflow or wide far edges.
    pub index_count: u32,
    /// A side quad's far edge spans more than 120° from the point light (decided in f32 on the
    /// GPU): the GPU path does not split such edges as the CPU does, so it draws nothing.
    pub wide_far_edges: bool,
}

impl IndexStatus {
    /// The status as a result: [`GpuSilhouetteError::IndexOverflow`] or
    /// [`GpuSilhouetteError::WideFarEdges`] when nothing was drawn for either reason.
    pub fn check(&self) -> Result<(), GpuSilhouetteError> {
        if self.overflowed {
            return Err(GpuSilhouetteError::IndexOverflow { needed: self.needed, capacity: self.capacity });
        }
        if self.wide_far_edges {
            return Err(GpuSilhouetteError::WideFarEdges);
        }
        Ok(())
    }
}

/// Everything a GPU silhouette left in its output, read back (for tests and `check`).
#[derive(Clone, Debug, PartialEq)]
pub struct GpuSilhouetteReadback {
    pub status: IndexStatus,
    /// Per face, in caster order.
    pub facing: Vec<Facing>,
    /// Per edge record of `ShadowCaster::topology`, in its order.
    pub multiplicities: Vec<i32>,
    /// The drawn indices (empty on overflow), over the 2N vertices, in no fixed order.
    pub indices: Vec<u32>,
}

/// The compute pipelines of one light's volume: [`BatchPipelines`] running a batch of one.
#[derive(Debug)]
pub struct SilhouettePipelines {
    pub(crate) batch: BatchPipelines,
}

impl SilhouettePipelines {
    /// Compiles the shader; fails where the device has no compute shaders.
    pub fn new(gpu: &Gpu) -> Result<SilhouettePipelines, GpuSilhouetteError> {
        Ok(SilhouettePipelines { batch: BatchPipelines::new(gpu)? })
    }

    /// An output for `caster` with room for `capacity` indices.
    pub fn output(&self, gpu: &Gpu, caster: &GpuCaster, capacity: u32) -> Result<GpuVolumeOutput, GpuSilhouetteError> {
        let slot = self.batch.output(gpu, caster, &[capacity])?;
        Ok(GpuVolumeOutput { buffer: slot.buffer.clone(), slot })
    }

    /// Records the volume of `light` into `output` (made for `caster`). The light's uniforms are
    /// written through the queue, so encode one light per output per submission.
    pub fn encode(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        caster: &GpuCaster,
        output: &GpuVolumeOutput,
        light: &Light,
        options: &GpuSilhouetteOptions,
    ) -> Result<(), GpuSilhouetteError> {
        self.batch.record(gpu, encoder, caster.geometry(), &output.slot, std::iter::once((light, options)), None)
    }

    /// [`encode`](Self::encode), with the compute pass's start and end written to `timestamps`
    /// at `indices` (the device needs `Features::TIMESTAMP_QUERY`).
    #[allow(clippy::too_many_arguments)]
    pub fn encode_timed(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        caster: &GpuCaster,
        output: &GpuVolumeOutput,
        light: &Light,
        options: &GpuSilhouetteOptions,
        timestamps: &wgpu::QuerySet,
        indices: [u32; 2],
    ) -> Result<(), GpuSilhouetteError> {
        let writes = wgpu::ComputePassTimestampWrites {
            query_set: timestamps,
            beginning_of_pass_write_index: Some(indices[0]),
            end_of_pass_write_index: Some(indices[1]),
        };
        self.batch.record(
            gpu,
            encoder,
            caster.geometry(),
            &output.slot,
            std::iter::once((light, options)),
            Some(writes),
        )
    }

    /// Runs the volume of `light` once with timestamp queries around its compute pass and
    /// returns the GPU time in milliseconds; `None` when the device has no
    /// `Features::TIMESTAMP_QUERY` (see [`Gpu::with_features`]).
    pub fn time(
        &self,
        gpu: &Gpu,
        caster: &GpuCaster,
        output: &GpuVolumeOutput,
        light: &Light,
        options: &GpuSilhouetteOptions,
    ) -> Result<Option<f64>, GpuSilhouetteError> {
        if !gpu.device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return Ok(None);
        }
        let device = &gpu.device;
        let timestamps = device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("gpu silhouette timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: 2,
        });
        let resolved = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("gpu silhouette timestamps"),
            size: 16,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        submit_validated(gpu, |encoder| {
            self.encode_timed(gpu, encoder, caster, output, light, options, &timestamps, [0, 1])?;
            encoder.resolve_query_set(&timestamps, 0..2, &resolved, 0);
            Ok::<(), GpuSilhouetteError>(())
        })?;
        let ticks: Vec<u64> = bytemuck::pod_collect_to_vec(&read_buffer(gpu, &resolved, 0, 16)?);
        let nanoseconds = ticks[1].saturating_sub(ticks[0]) as f64 * f64::from(gpu.queue.get_timestamp_period());
        Ok(Some(nanoseconds * 1e-6))
    }

    /// [`encode`](Self::encode) and submit.
    pub fn run(
        &self,
        gpu: &Gpu,
        caster: &GpuCaster,
        output: &GpuVolumeOutput,
        light: &Light,
        options: &GpuSilhouetteOptions,
    ) -> Result<(), GpuSilhouetteError> {
        submit_validated(gpu, |encoder| self.encode(gpu, encoder, caster, output, light, options))
    }
}

impl GpuVolumeOutput {
    /// Room for indices.
    pub fn capacity(&self) -> u32 {
        self.slot.capacity(0)
    }

    /// Reads the header back: how many indices were needed and whether they overflowed.
    pub fn read_status(&self, gpu: &Gpu) -> Result<IndexStatus, GpuError> {
        self.slot.status(gpu, 0)
    }

    /// Reads back the facing, the multiplicities and the drawn indices.
    pub fn read_back(&self, gpu: &Gpu) -> Result<GpuSilhouetteReadback, GpuError> {
        self.slot.readback(gpu, 0)
    }
}

/// Directed edges of a volume in the GPU layout (the 2N vertices, then `extra` far vertices),
/// by the positions the vertex shader gives its vertices under `light` (far copies of a
/// directional light are all one point), that no reverse edge matches: 0 for a closed volume.
/// Indices past the vertices count as unmatched.
pub fn unmatched_edges(extrusion: &ExtrusionVertices, extra: &[HVertex], light: &Light, indices: &[u32]) -> usize {
    let count = extrusion.vertices().len() + extra.len();
    let mut out_of_range = 0;
    let key = |i: u32| extrusion.shade_with_extra(i, extra, light).map(|c| (c + 0.0).to_bits());
    let mut balance: std::collections::HashMap<([u32; 4], [u32; 4]), i64> = std::collections::HashMap::new();
    for t in indices.chunks_exact(3) {
        if t.iter().any(|&i| i as usize >= count) {
            out_of_range += 3;
            continue;
        }
        for k in 0..3 {
            let (a, b) = (key(t[k]), key(t[(k + 1) % 3]));
            if a != b {
                *balance.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 };
            }
        }
    }
    out_of_range + balance.values().map(|n| n.unsigned_abs() as usize).sum::<usize>()
}

/// The CPU's copy of a GPU volume's vertices: what the vertex shader makes of the 2N vertices.
pub fn shade_all(extrusion: &ExtrusionVertices, light: &Light) -> Vec<HVertex> {
    (0..extrusion.vertices().len() as u32).map(|i| extrusion.shade(i, light)).collect()
}

impl Gpu {
    /// Like [`Gpu::new`], also asking for those of `wanted` that the adapter has
    /// (`Features::TIMESTAMP_QUERY` for [`SilhouettePipelines::time`], say); the device's
    /// `features()` says which it got.
    pub fn with_features(wanted: wgpu::Features) -> Result<Gpu, GpuError> {
        let mut tried = Vec::new();
        for backends in [wgpu::Backends::VULKAN, wgpu::Backends::GL] {
            match pollster::block_on(Gpu::on_with_features(backends, wanted)) {
                Ok(gpu) => return Ok(gpu),
                Err(why) => tried.push(format!("{backends:?}: {why}")),
            }
        }
        Err(GpuError(format!("no wgpu adapter ({})", tried.join("; "))))
    }

    async fn on_with_features(backends: wgpu::Backends, wanted: wgpu::Features) -> Result<Gpu, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions::default())
            .await
            .map_err(|e| GpuError(e.to_string()))?;
        let depth32 = wgpu::Features::DEPTH32FLOAT_STENCIL8;
        let features = adapter.features() & (wanted | depth32);
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("shadow-volume"),
                required_features: features,
                required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
                ..Default::default()
            })
            .await
            .map_err(|e| GpuError(e.to_string()))?;
        let depth_format = if features.contains(depth32) {
            wgpu::TextureFormat::Depth32FloatStencil8
        } else {
            wgpu::TextureFormat::Depth24PlusStencil8
        };
        let stencil_copies =
            adapter.get_downlevel_capabilities().flags.contains(wgpu::DownlevelFlags::DEPTH_TEXTURE_AND_BUFFER_COPIES);
        Ok(Gpu { device, queue, info: adapter.get_info(), depth_format, stencil_copies })
    }
}

impl Renderer {
    /// Draws `scene` with the GPU-built volume in `output` (over `caster`'s vertices), by
    /// `draw_indexed_indirect`, and reads back colour and stencil. Needs stencil copies (not on
    /// wgpu's GL backend).
    #[allow(clippy::too_many_arguments)]
    pub fn render_gpu_silhouette(
        &self,
        gpu: &Gpu,
        width: u32,
        height: u32,
        scene: &Scene<'_>,
        caster: &GpuCaster,
        output: &GpuVolumeOutput,
        method: Method,
    ) -> Result<Frame, GpuError> {
        if !gpu.stencil_copies {
            return Err(GpuError("GPU silhouettes are drawn only where the stencil can be copied out".into()));
        }
        // The volume: as many indices as the GPU wrote (none on overflow), never read here.
        let draw = IndirectVolumeDraw::from_gpu_silhouette(
            caster,
            output,
            method,
            scene.view_projection,
            scene.light.homogeneous(),
        );
        self.render_volume(gpu, width, height, scene, FrameVolume::Indirect(draw))
    }
}
