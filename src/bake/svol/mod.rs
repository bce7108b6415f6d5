//! The `.svol` file: baked shadow volumes, zero-copy loadable, never trusted on load.
//!
//! One file holds many entries; an entry is one (mesh, light) pair and its volume, a
//! [`VolumeBuffers`](crate::volume::VolumeBuffers): homogeneous `[f32; 4]` vertices and `u32`
//! indices laid out sides, far cap, near cap. Loading costs about as much as reading the bytes:
//! the vertex and index sections are viewed in place ([`Entry::vertices`], [`Entry::indices`]),
//! and every byte is validated eagerly on open, in cache-sized chunks right after they are read.
//!
//! ```
//! use shadow_volume::Light;
//! use shadow_volume::bake::svol::{BakeOptions, EntryToWrite, SvolFile, write_svol};
//! use shadow_volume::volume::{VolumeBuffers, VolumeRanges};
//!
//! let ranges = VolumeRanges { side_indices: 3, far_cap_indices: 0, near_cap_indices: 0 };
//! let vertices = vec![[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0], [0.0, -1.0, 0.0, 0.0]];
//! let volume = VolumeBuffers::from_parts(vertices, vec![0, 1, 2], ranges)?;
//! let light = Light::point(glam::Vec3::new(0.0, 5.0, 0.0))?;
//! let entry = EntryToWrite { mesh_hash: 42, light, options: BakeOptions::default(), volume: &volume };
//!
//! let mut bytes = Vec::new();
//! write_svol(&mut bytes, &[entry])?;
//! let file = SvolFile::from_bytes(&bytes)?;
//! let loaded = file.entry(0).unwrap();
//! assert_eq!(loaded.vertices(), volume.vertices());
//! assert_eq!(loaded.indices(), volume.indices());
//! assert!(loaded.check_fresh(42, &light).is_ok());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Format, version 4
//!
//! All integers and floats are little-endian. Offsets are bytes from the start of the file.
//! Checksums are XXH3-64 (seed 0). The spec is also in `docs/svol.md`.
//!
//! **Header** (64 bytes at offset 0):
//!
//! | offset | size | field | value |
//! |---|---|---|---|
//! | 0 | 8 | magic | `b"SVOL\r\n\x1a\n"` |
//! | 8 | 4 | version | 4 |
//! | 12 | 4 | byte-order mark | `0x01020304` (bytes `04 03 02 01`) |
//! | 16 | 4 | header size | 64 |
//! | 20 | 4 | flags | 0 (reserved) |
//! | 24 | 4 | section alignment | 64 |
//! | 28 | 4 | entry count *n* | |
//! | 32 | 4 | section count | 2 *n* |
//! | 36 | 4 | entry record size | 128 |
//! | 40 | 8 | file size | total bytes |
//! | 48 | 8 | table checksum | XXH3 of the entry table |
//! | 56 | 8 | header checksum | XXH3 of header bytes 0..56 |
//!
//! **Entry table** at offset 64: *n* records of 128 bytes.
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 8 | mesh hash ([`mesh_hash`]) |
//! | 8 | 16 | light, homogeneous `[f32; 4]` (w = 1 point, w = 0 directional) |
//! | 24 | 4 | light range `f32` (0 when absent) |
//! | 28 | 1 | has range (0/1) |
//! | 29 | 1 | caps: 0 z-pass, 1 z-fail |
//! | 30 | 1 | casting faces: 0 back-facing, 1 lit |
//! | 31 | 1 | two-sided (0/1) |
//! | 32 | 1 | extrusion: 0 to infinity, 1 finite to the light's range |
//! | 33 | 1 | has bounds (0/1) |
//! | 34 | 2 | reserved, 0 |
//! | 36 | 12 | bounds min `[f32; 3]` (0 when absent) |
//! | 48 | 12 | bounds max `[f32; 3]` (0 when absent) |
//! | 60 | 12 | side, far-cap, near-cap index counts (`u32` each) |
//! | 72 | 8 | reserved, 0 |
//! | 80 | 24 | vertex section: offset `u64`, length in bytes `u64`, XXH3 `u64` |
//! | 104 | 24 | index section: offset `u64`, length in bytes `u64`, XXH3 `u64` |
//!
//! **Provenance block** after the table, at 64 + 128 *n*: 64 bytes, [`Provenance`] (all zero
//! but its checksum when the writer recorded none).
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | shard index `u32` |
//! | 4 | 4 | shard count (0: no provenance) |
//! | 8 | 4 | instances (1 for a mesh bake) |
//! | 12 | 4 | lights in the whole bake |
//! | 16 | 4 | first light held |
//! | 20 | 4 | one past the last light held |
//! | 24 | 8 | mesh digest |
//! | 32 | 8 | lights digest ([`Provenance::lights_digest`]) |
//! | 40 | 8 | options digest ([`Provenance::options_digest`]) |
//! | 48 | 8 | reserved, 0 |
//! | 56 | 8 | XXH3 of the block's bytes 0..56 |
//!
//! With a provenance, the entry count is instances × lights held, instance-major.
//!
//! **Data**: after the provenance block, each entry's vertex section (`[f32; 4]` per vertex) then its index
//! section (`u32` per index), each starting at a multiple of 64 bytes, which a `&[[f32; 4]]` or
//! `&[u32]` view and SIMD or GPU upload need. Padding bytes between and after sections must be
//! zero. Every byte of the file is therefore either covered by a checksum or required to be zero,
//! so any single corrupted byte makes loading fail (padding is not checksummed, it is checked).
//!
//! **Bounds** are those of the vertices with w ≠ 0, as (x/w, y/w, z/w): the finite end of the
//! volume. Vertices at w = 0 lie at infinity and would make the box infinite, so a caller that
//! needs the true extent of an infinite volume must treat the box as open towards the light's
//! travel direction. An entry whose vertices all have w = 0 (or that has none) has no bounds.
//!
//! **Validation** on open, in order: magic, version, byte order, header size, header checksum,
//! header fields, file size, counts against the file size (before any allocation), table checksum,
//! provenance checksum and fields, each record's fields, section bounds, alignment and overlaps, padding, then per section its
//! checksum and content: vertices finite, indices below the vertex count. A section whose checksum
//! fails is reported as a checksum error even if its content is also bad.

mod error;
mod provenance;
mod read;
mod write;

#[cfg(test)]
mod tests;

pub use error::{SectionKind, Stale, SvolError, WriteError};
pub use provenance::{PROVENANCE_SIZE, Provenance, ProvenanceError};
pub use read::{AlignedBytes, Entry, EntryReport, Report, SectionReport, SvolFile};
pub use write::{EntryToWrite, SvolWriter, WriteOptions, save_svol_atomic, write_svol};

use crate::mesh::Mesh;

/// The 8 bytes every `.svol` file starts with. The CR LF, ^Z and LF catch text-mode transfers.
pub const MAGIC: [u8; 8] = *b"SVOL\r\n\x1a\n";
/// The format version this build reads and writes. Versions 1 to 3 had no provenance block;
/// 1 and 2 also had other mesh hashes (v1: of the caster's renumbered mesh, matching no mesh;
/// v2: of the vertex numbering, which the caster now changes). Their files are refused, saying why.
pub const VERSION: u32 = 4;
/// Stored little-endian; reads back as this value only with the right byte order.
pub const BYTE_ORDER_MARK: u32 = 0x0102_0304;
/// Bytes in the header.
pub const HEADER_SIZE: usize = 64;
/// Bytes in one entry record.
pub const ENTRY_SIZE: usize = 128;
/// Every data section starts at a multiple of this many bytes.
pub const ALIGNMENT: usize = 64;

pub use crate::silhouette::CastingRule;
pub use crate::volume::{Caps, Extrusion};

/// The options a volume was baked with, stored so a loader can tell how to draw it. The
/// casting rule is the resolved one ([`VolumeStats::casting`](crate::caster::VolumeStats)): a
/// file cannot hold [`Casting::Auto`](crate::caster::Casting).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct BakeOptions {
    pub caps: Caps,
    pub casting: CastingRule,
    pub extrusion: Extrusion,
}

impl Default for BakeOptions {
    fn default() -> BakeOptions {
        BakeOptions { caps: Caps::ZFail, casting: CastingRule::BackFaces, extrusion: Extrusion::Infinite }
    }
}

/// The content hash a bake records for its mesh, to detect stale bakes: the hash of the mesh
/// you hold, the one given to [`ShadowCaster::new`](crate::caster::ShadowCaster::new) (after
/// loading and welding). It depends on the geometry only, not on the numbering: reordering
/// the triangles or renumbering the vertices leaves it unchanged, so the caster's renumbered
/// copy ([`ShadowCaster::mesh`](crate::caster::ShadowCaster::mesh)) hashes the same, and no
/// change to the caster's face or vertex order can make a bake read as stale.
///
/// XXH3-64 (seed 0) over, in order: the vertex count and triangle count as `u64`, the vertex
/// digest and the triangle digest as `u128`, all little-endian. The vertex digest is the
/// wrapping sum, over the vertices, of XXH3-128 (seed 0) of the position's three `f32`; the
/// triangle digest is the wrapping sum, over the triangles, of XXH3-128 (seed 0) of the nine
/// `f32` of the triangle's three corner positions, in the triangle's order. Any change to a
/// position bit, to a triangle's corners or winding, or to the counts changes the hash (with
/// overwhelming odds); another numbering of the same triangles does not (nor does a triangle
/// switching between two vertices at the very same position: the volume is the same).
///
/// ```
/// use glam::Vec3;
/// use shadow_volume::Mesh;
/// use shadow_volume::bake::svol::mesh_hash;
/// use shadow_volume::caster::ShadowCaster;
/// use shadow_volume::mesh::shapes;
///
/// let a = Mesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]])?;
/// let b = Mesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 2, 1]])?;
/// let renumbered = Mesh::new(vec![Vec3::Y, Vec3::ZERO, Vec3::X], vec![[1, 2, 0]])?;
/// assert_eq!(mesh_hash(&a), mesh_hash(&renumbered));
/// assert_ne!(mesh_hash(&a), mesh_hash(&b));
///
/// let sphere = shapes::icosphere(Vec3::ZERO, 1.0, 3);
/// assert_eq!(mesh_hash(ShadowCaster::new(&sphere).mesh()), mesh_hash(&sphere));
/// # Ok::<(), shadow_volume::MeshError>(())
/// ```
pub fn mesh_hash(mesh: &Mesh) -> u64 {
    let positions = mesh.positions();
    let bytes_of = |p: &glam::Vec3| p.to_array().map(f32::to_le_bytes);
    let vertex_digest = positions
        .iter()
        .fold(0u128, |sum, p| sum.wrapping_add(xxhash_rust::xxh3::xxh3_128(bytes_of(p).as_flattened())));
    let triangle_digest = mesh.triangles().iter().fold(0u128, |sum, t| {
        let corners = t.map(|i| bytes_of(&positions[i as usize]));
        sum.wrapping_add(xxhash_rust::xxh3::xxh3_128(corners.as_flattened().as_flattened()))
    });
    let mut hasher = xxhash_rust::xxh3::Xxh3Default::new();
    hasher.update(&(positions.len() as u64).to_le_bytes());
    hasher.update(&(mesh.triangles().len() as u64).to_le_bytes());
    hasher.update(&vertex_digest.to_le_bytes());
    hasher.update(&triangle_digest.to_le_bytes());
    hasher.digest()
}

/// Feeds 32-bit words to `hasher` as little-endian bytes.
fn hash_words(hasher: &mut xxhash_rust::xxh3::Xxh3Default, words: &[u32]) {
    if cfg!(target_endian = "little") {
        hasher.update(bytemuck::cast_slice(words));
    } else {
        for chunk in words.chunks(4096) {
            let le: Vec<u8> = chunk.iter().flat_map(|w| w.to_le_bytes()).collect();
            hasher.update(&le);
        }
    }
}
