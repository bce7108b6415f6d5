//! Property tests for closed meshes, for engines' own assets as much as for this crate:
//! [proptest] strategies for closed meshes, adversarial lights and cameras, and checks that a
//! volume is closed, winds as exact segment tests on the mesh say, and (with the `truth`
//! feature) draws the stencil that ray-traced truth gives.
//!
//! A game's test suite can assert that every caster of its own asset casts a right shadow:
//!
//! ```
//! use proptest::prelude::*;
//! use shadow_volume::caster::{ShadowCaster, VolumeOptions};
//! use shadow_volume::{mesh::shapes, testing};
//!
//! let asset = shapes::torus(1.0, 0.3, 12, 8); // an engine would load its own mesh here
//! let caster = ShadowCaster::new(&asset);
//! let points = testing::sample_points(&asset.bounds(), 32, 7);
//! proptest!(ProptestConfig::with_cases(16), |(light in testing::adversarial_light(&asset))| {
//!     let checked = testing::check_volume(&caster, &light, &VolumeOptions::default(), &points);
//!     prop_assert!(checked.is_ok(), "{light:?}: {}", checked.unwrap_err());
//! });
//! ```
//!
//! Behind the `proptest` feature; the stencil check also needs `truth`.

mod checks;
#[cfg(feature = "truth")]
mod stencil;
mod strategies;

pub use checks::{
    VolumeDefect, check_closed, check_triangles, check_vertices, check_volume, check_winding, expected_winding,
    light_on_surface_by_the_band, sample_points, snapped_faces, winding_number,
};
#[cfg(feature = "truth")]
pub use stencil::check_stencil;
pub use strategies::{
    CameraPlace, Defect, adversarial_camera, adversarial_light, closed_mesh, closed_shape, defective_mesh, placement,
    staircase, tetrahedron, with_noise,
};
