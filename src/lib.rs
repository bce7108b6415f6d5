//! # shadow-volume
//!
//! Stencil shadow volumes, exact and fast: silhouette edges from edge adjacency, extrusion to
//! homogeneous infinity (w = 0), caps for z-fail, offline bakes for static lights, and a CPU
//! stencil rasterizer that checks every volume against ray-traced ground truth.
//!
//! Data flows one way through one module per pipeline stage:
//! [`mesh`] (intake, welding) → [`topology`] → [`facing`] → [`silhouette`] → [`volume`] →
//! `scene` → `bake` → `verify`.
#![forbid(unsafe_code)]
#![warn(missing_debug_implementations)]

pub mod caster;
pub mod facing;
pub mod light;
pub mod mesh;
pub mod silhouette;
pub mod topology;
pub mod volume;

#[cfg(feature = "bake")]
pub mod bake;
pub mod verify;

pub use light::{Light, LightError};
pub use mesh::{Mesh, MeshError};

/// The README's examples, compiled and run as doc tests.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;
