//! Stage 8, verify: a CPU stencil rasterizer with OpenGL semantics, ray-traced ground truth
//! that is independent of it and of the volume code, and the passes that compare the two.
//!
//! The rasterizer and what draws with it (`compare`, `shadow_map`) need the `raster`
//! feature; ground truth and the verification runs need `truth`. The planar and projective
//! matrices are plain math and always present.

#[cfg(feature = "raster")]
#[cfg_attr(docsrs, doc(cfg(feature = "raster")))]
pub mod compare;
pub mod light_side;
#[cfg(feature = "truth")]
#[cfg_attr(docsrs, doc(cfg(feature = "truth")))]
pub mod near_clip;
pub mod planar;
pub mod projective;
#[cfg(feature = "raster")]
#[cfg_attr(docsrs, doc(cfg(feature = "raster")))]
pub mod raster;
#[cfg(feature = "truth")]
#[cfg_attr(docsrs, doc(cfg(feature = "truth")))]
pub mod run;
#[cfg(feature = "raster")]
#[cfg_attr(docsrs, doc(cfg(feature = "raster")))]
pub mod shadow_map;
#[cfg(feature = "truth")]
#[cfg_attr(docsrs, doc(cfg(feature = "truth")))]
pub mod truth;
