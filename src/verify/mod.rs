//! Stage 8, verify: a CPU stencil rasterizer with OpenGL semantics, and ray-traced ground truth
//! that is independent of it and of the volume code.

pub mod raster;
#[cfg(feature = "truth")]
pub mod truth;
