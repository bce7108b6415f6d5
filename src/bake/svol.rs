//! The `.svol` file: baked shadow volumes, zero-copy loadable, never trusted on load.
