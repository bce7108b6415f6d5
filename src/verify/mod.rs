//! Stage 8, verify: a CPU stencil rasterizer with OpenGL semantics, ray-traced ground truth
//! that is independent of it and of the volume code, and the passes that compare the two.

pub mod compare;
pub mod planar;
pub mod projective;
pub mod raster;
#[cfg(feature = "truth")]
pub mod run;
pub mod shadow_map;
#[cfg(feature = "truth")]
pub mod truth;
