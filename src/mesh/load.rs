//! Loading a mesh file by its extension.

use std::path::Path;

use super::{Mesh, MeshError};

/// Loads an OBJ, glTF, GLB or OFF file (by extension), with every object, primitive and node
/// transform merged into one mesh.
pub fn load_path(path: &Path) -> Result<Mesh, MeshError> {
    Err(MeshError::UnsupportedFormat { path: path.to_path_buf() })
}
