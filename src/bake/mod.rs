//! Stage 7, bake: offline volumes for static lights and the `.svol` file that stores them.

pub mod atomic;
#[cfg(feature = "gltf")]
pub mod glb;
#[cfg(feature = "lights")]
pub mod lights;
pub mod svol;
