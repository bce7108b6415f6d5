//! # shadow-volume
//!
//! Stencil shadow volumes, exact and fast: silhouette edges from edge adjacency, extrusion to
//! homogeneous infinity (w = 0), caps for z-fail, offline bakes for static lights, and a CPU
//! stencil rasterizer that checks every volume against ray-traced ground truth.
//!
//! ```
//! use shadow_volume::prelude::*;
//! use shadow_volume::{glam::Vec3, mesh::shapes};
//!
//! // Once per mesh.
//! let caster = ShadowCaster::new(&shapes::icosphere(Vec3::ZERO, 1.0, 3));
//! // Once per frame and light, into buffers the caller keeps.
//! let (mut scratch, mut volume) = (VolumeScratch::new(), VolumeBuffers::new());
//! let light = Light::point(Vec3::new(2.0, 4.0, 1.0))?;
//! caster.build(&light, &VolumeOptions::default(), &mut scratch, &mut volume)?;
//! let zfail_draw = &volume.indices()[volume.ranges().zfail()]; // sides, far cap, near cap
//! assert!(!zfail_draw.is_empty());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Data flows one way through one module per pipeline stage:
//! [`mesh`] (intake, welding) → [`topology`] → [`facing`] → [`silhouette`] → [`volume`] →
//! [`caster`] (the stages tied together per mesh) → `scene` (many instances and lights per
//! frame) → `bake` (the `.svol` file) → [`verify`].
#![forbid(unsafe_code)]
// docs.rs (nightly) labels every feature-gated item with its feature.
#![cfg_attr(docsrs, feature(doc_cfg))]
#![warn(missing_debug_implementations)]

pub mod caster;
pub mod facing;
pub(crate) mod geometry;
pub mod light;
pub mod mesh;
pub mod pose;
pub mod silhouette;
pub mod topology;
pub mod volume;

#[cfg(feature = "bake")]
pub mod bake;
#[cfg(feature = "scene")]
#[cfg_attr(docsrs, doc(cfg(feature = "scene")))]
pub mod scene;
#[cfg(feature = "proptest")]
pub mod testing;
pub mod verify;

/// The bytemuck this crate's `Pod` output uses, for casting buffers to bytes.
pub use bytemuck;
/// The glam this crate's API uses (positions, lights), so that users need not pin its version.
pub use glam;

pub use caster::{
    Caps, Casting, CastingRule, Extrusion, RangeCulling, ShadowCaster, SilhouetteMethod, VolumeBuildError,
    VolumeOptions, VolumeScratch, VolumeStats,
};
pub use light::{Light, LightError};
pub use mesh::{Mesh, MeshError};
pub use volume::{VolumeBuffers, VolumeIndexBuffer};

/// The driver and what it takes: `use shadow_volume::prelude::*;`.
pub mod prelude {
    pub use crate::{Light, Mesh, ShadowCaster, VolumeBuffers, VolumeIndexBuffer, VolumeOptions, VolumeScratch};
}

/// The README's examples, compiled and run as doc tests.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;

/// Stage internals stay private: the driver ([`ShadowCaster`]) is the way in.
///
/// Face planes need the mesh they came from ([`ShadowCaster::classify`] guarantees it):
/// ```compile_fail,E0603
/// use shadow_volume::facing::FacePlanes;
/// ```
/// The clustered silhouette and its cones:
/// ```compile_fail,E0603
/// use shadow_volume::silhouette::clusters::ClusteredEdges;
/// ```
/// The range cull:
/// ```compile_fail,E0603
/// use shadow_volume::facing::RangeCull;
/// ```
/// The CPU layout's vertex map:
/// ```compile_fail,E0603
/// use shadow_volume::volume::VertexMap;
/// ```
#[cfg(doctest)]
pub struct InternalsArePrivate;
