//! Stage 7, bake: offline volumes for static lights and the `.svol` file that stores them.

pub mod atomic;
pub mod svol;
