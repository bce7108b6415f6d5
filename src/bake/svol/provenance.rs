//! Where a bake's entries come from: which shard of which bake, so that `merge` can refuse
//! files that do not belong together.

use std::fmt;
use std::ops::Range;

use xxhash_rust::xxh3::Xxh3Default;

use crate::caster::{Casting, RangeCulling, VolumeOptions};
use crate::light::Light;
use crate::volume::{Caps, Extrusion, FarCap};

/// Bytes in the provenance block, which follows the entry table.
pub const PROVENANCE_SIZE: usize = 64;

/// A bake's provenance: the shard it is (index and count), the lights of the whole bake (their
/// count and a digest of all of them) and the block of them this file holds, how many instances
/// (meshes placed in a scene; 1 for a mesh bake) each light was baked for, a digest of the
/// meshes and one of the options that shape the volumes.
///
/// A file holds `instances × lights.len()` entries, instance-major: entry `k` is instance
/// `k / lights.len()` lit by light `lights.start + k % lights.len()` of the whole bake
/// ([`Provenance::entry_origin`]). Shards of one bake agree on everything but the shard index
/// and the block of lights, and their blocks tile `0..light_count`.
///
/// ```
/// use glam::Vec3;
/// use shadow_volume::Light;
/// use shadow_volume::bake::svol::{Provenance, mesh_hash};
/// use shadow_volume::caster::VolumeOptions;
/// use shadow_volume::mesh::shapes;
///
/// let mesh = shapes::icosphere(Vec3::ZERO, 1.0, 2);
/// let lights: Vec<Light> = (0..5).map(|k| Light::point(Vec3::new(k as f32, 4.0, 0.0))).collect::<Result<_, _>>()?;
/// let whole = Provenance::new(mesh_hash(&mesh), &lights, Provenance::options_digest(&VolumeOptions::default()), 1);
/// let shard = whole.shard(1, 2)?;
/// assert_eq!((shard.shard_index, shard.shard_count), (1, 2));
/// assert_eq!(shard.lights(), 3..5); // the first 5 % 2 shards hold one light more
/// assert_eq!(shard.entry_count(), 2);
/// assert_eq!(shard.entry_origin(1), Some((0, 4)));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub struct Provenance {
    /// This file's shard, `0..shard_count`.
    pub shard_index: u32,
    /// Shards the whole bake was split into (1 for an unsharded bake or a merge).
    pub shard_count: u32,
    /// Instances each light was baked for: 1 for a mesh bake, the scene's instances for a scene.
    pub instances: u32,
    /// Lights in the whole bake.
    pub light_count: u32,
    /// The first light of the whole bake this file holds.
    pub first_light: u32,
    /// One past the last light this file holds.
    pub end_light: u32,
    /// A digest of the meshes: [`mesh_hash`](super::mesh_hash) for a mesh bake,
    /// [`Provenance::instances_digest`] for a scene.
    pub mesh_digest: u64,
    /// [`Provenance::lights_digest`] of every light of the whole bake, in order.
    pub lights_digest: u64,
    /// A digest of the options that shape the volumes ([`Provenance::options_digest`]).
    pub options_digest: u64,
}

/// A [`Provenance`] that cannot be.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ProvenanceError {
    #[error("shard {index} of {count}: needs 0 <= index < count")]
    Shard { index: u32, count: u32 },
    #[error("lights {start}..{end} are not a block of the bake's {count} lights")]
    Lights { start: u32, end: u32, count: u32 },
    #[error("{what} does not fit the .svol format's 32-bit counts")]
    TooLarge { what: &'static str },
}

impl Provenance {
    /// An unsharded bake (shard 0 of 1) of `lights` for `instances` instances.
    pub fn new(mesh_digest: u64, lights: &[Light], options_digest: u64, instances: u32) -> Provenance {
        let light_count = u32::try_from(lights.len()).unwrap_or(u32::MAX);
        Provenance {
            shard_index: 0,
            shard_count: 1,
            instances,
            light_count,
            first_light: 0,
            end_light: light_count,
            mesh_digest,
            lights_digest: Provenance::lights_digest(lights),
            options_digest,
        }
    }

    /// Shard `index` of `count` of this bake: the `index`-th of `count` contiguous blocks of the
    /// lights, the first `light_count % count` blocks one light longer.
    pub fn shard(self, index: u32, count: u32) -> Result<Provenance, ProvenanceError> {
        if count == 0 || index >= count {
            return Err(ProvenanceError::Shard { index, count });
        }
        let (lights, count64) = (u64::from(self.light_count), u64::from(count));
        let start = |i: u64| i * (lights / count64) + i.min(lights % count64);
        let block = start(index.into()) as u32..start(u64::from(index) + 1) as u32;
        self.part(index, count, block)
    }

    /// Shard `index` of `count` holding the block `lights` of this bake's lights, for a split
    /// other than [`Provenance::shard`]'s.
    pub fn part(self, index: u32, count: u32, lights: Range<u32>) -> Result<Provenance, ProvenanceError> {
        if count == 0 || index >= count {
            return Err(ProvenanceError::Shard { index, count });
        }
        if lights.start > lights.end || lights.end > self.light_count {
            return Err(ProvenanceError::Lights { start: lights.start, end: lights.end, count: self.light_count });
        }
        if u64::from(self.instances) * u64::from(lights.end - lights.start) > u64::from(u32::MAX / 2) {
            return Err(ProvenanceError::TooLarge { what: "instances × lights" });
        }
        Ok(Provenance {
            shard_index: index,
            shard_count: count,
            first_light: lights.start,
            end_light: lights.end,
            ..self
        })
    }

    /// The whole bake this is a shard of: shard 0 of 1, every light.
    pub fn whole(self) -> Provenance {
        Provenance { shard_index: 0, shard_count: 1, first_light: 0, end_light: self.light_count, ..self }
    }

    /// The lights of the whole bake this file holds.
    pub fn lights(&self) -> Range<u32> {
        self.first_light..self.end_light
    }

    /// Entries in a file of this provenance: instances × lights held.
    pub fn entry_count(&self) -> usize {
        self.instances as usize * (self.end_light - self.first_light) as usize
    }

    /// (instance, light of the whole bake) of entry `k`, or `None` past the last entry.
    pub fn entry_origin(&self, k: usize) -> Option<(u32, u32)> {
        let per_instance = (self.end_light - self.first_light) as usize;
        (k < self.entry_count()).then(|| ((k / per_instance) as u32, self.first_light + (k % per_instance) as u32))
    }

    /// XXH3-64 of the lights in order: per light its homogeneous `[f32; 4]`, a has-range byte
    /// and the range `f32` (0 when absent), little-endian.
    pub fn lights_digest(lights: &[Light]) -> u64 {
        let mut hasher = Xxh3Default::new();
        hasher.update(&(lights.len() as u64).to_le_bytes());
        for light in lights {
            for c in light.homogeneous().to_array() {
                hasher.update(&c.to_le_bytes());
            }
            hasher.update(&[u8::from(light.range().is_some())]);
            hasher.update(&light.range().unwrap_or(0.0).to_le_bytes());
        }
        hasher.digest()
    }

    /// XXH3-64 of the options that change a volume's bytes: casting as requested, caps,
    /// extrusion, range culling and far cap, one byte each. The silhouette method and timings
    /// are left out: they never change the output.
    pub fn options_digest(options: &VolumeOptions) -> u64 {
        let casting = match options.casting {
            Casting::Auto => 0,
            Casting::BackFaces => 1,
            Casting::LitFaces => 2,
            Casting::TwoSided => 3,
        };
        let caps = match options.caps {
            Caps::ZPass => 0,
            Caps::ZFail => 1,
        };
        let extrusion = match options.extrusion {
            Extrusion::Infinite => 0,
            Extrusion::ToRange => 1,
        };
        let range_cull = match options.range_cull {
            RangeCulling::On => 0,
            RangeCulling::Off => 1,
        };
        let far_cap = match options.far_cap {
            FarCap::Compact => 0,
            FarCap::Full => 1,
        };
        xxhash_rust::xxh3::xxh3_64(&[b'o', 1, casting, caps, extrusion, range_cull, far_cap])
    }

    /// XXH3-64 of a scene's instances in order: the count as `u64`, then per instance its mesh's
    /// [`mesh_hash`](super::mesh_hash) and the 12 `f32` of its object-to-world transform
    /// (column-major 3×3, then the translation), little-endian.
    pub fn instances_digest(instances: impl IntoIterator<Item = (u64, glam::Affine3A)>) -> u64 {
        let mut hasher = Xxh3Default::new();
        let mut count = 0u64;
        for (hash, transform) in instances {
            hasher.update(&hash.to_le_bytes());
            for c in transform.to_cols_array() {
                hasher.update(&c.to_le_bytes());
            }
            count += 1;
        }
        hasher.update(&count.to_le_bytes());
        hasher.digest()
    }

    /// The block as stored, checksum last.
    pub(super) fn to_bytes(self) -> [u8; PROVENANCE_SIZE] {
        let mut b = [0u8; PROVENANCE_SIZE];
        let words =
            [self.shard_index, self.shard_count, self.instances, self.light_count, self.first_light, self.end_light];
        for (k, w) in words.iter().enumerate() {
            b[4 * k..4 * k + 4].copy_from_slice(&w.to_le_bytes());
        }
        for (k, d) in [self.mesh_digest, self.lights_digest, self.options_digest].iter().enumerate() {
            b[24 + 8 * k..32 + 8 * k].copy_from_slice(&d.to_le_bytes());
        }
        seal(&mut b);
        b
    }
}

/// The block of a file written without provenance: zeros but for the checksum.
pub(super) fn none_bytes() -> [u8; PROVENANCE_SIZE] {
    let mut b = [0u8; PROVENANCE_SIZE];
    seal(&mut b);
    b
}

fn seal(b: &mut [u8; PROVENANCE_SIZE]) {
    let checksum = xxhash_rust::xxh3::xxh3_64(&b[..56]);
    b[56..].copy_from_slice(&checksum.to_le_bytes());
}

impl fmt::Display for Provenance {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "shard {} of {}, lights {}..{} of {} (digest {:#018x}), {} instance{}, mesh digest {:#018x}, options digest {:#018x}",
            self.shard_index,
            self.shard_count,
            self.first_light,
            self.end_light,
            self.light_count,
            self.lights_digest,
            self.instances,
            if self.instances == 1 { "" } else { "s" },
            self.mesh_digest,
            self.options_digest
        )
    }
}
