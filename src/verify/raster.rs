//! A CPU depth and stencil rasterizer with OpenGL semantics.
