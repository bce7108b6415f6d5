//! Wavefront OBJ intake (tobj): all objects and groups, polygons fan-triangulated.
//!
//! Every object and group is merged into one mesh. Points and lines are ignored, materials are
//! not read (`mtllib` is skipped), and vertices are kept per position (not split at UV or
//! normal seams), although each object gets its own copy of the vertices it uses: weld the
//! result (see [`super::weld`]) to join objects that share positions.
//!
//! ```
//! use shadow_volume::mesh::obj::parse_obj;
//! let text = b"o Quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";
//! let mesh = parse_obj(&text[..], "quad.obj")?;
//! assert_eq!(mesh.triangles().len(), 2);
//! # Ok::<(), shadow_volume::mesh::MeshError>(())
//! ```

use std::collections::HashMap;
use std::path::Path;

use super::{Mesh, MeshError};

/// The tobj options this crate relies on: triangulate, skip points and lines, and keep one
/// index per position (`single_index` would split vertices at every UV/normal seam).
pub const LOAD_OPTIONS: tobj::LoadOptions =
    tobj::LoadOptions { single_index: false, triangulate: true, ignore_points: true, ignore_lines: true };

/// Reads and parses an OBJ file.
pub fn load_obj(path: impl AsRef<Path>) -> Result<Mesh, MeshError> {
    let path = path.as_ref();
    let bytes = super::load::read_file(path)?;
    parse_obj(&bytes, path)
}

/// Parses OBJ text; `name` is used in error messages. A syntax error is
/// [`MeshError::Malformed`] carrying tobj's message; a bad object (for instance a non-finite
/// coordinate) is wrapped with [`MeshError::in_file`] naming it (`"object 'Cube'"`).
pub fn parse_obj(bytes: &[u8], name: impl AsRef<Path>) -> Result<Mesh, MeshError> {
    let path = name.as_ref();
    let mut reader = bytes;
    let no_materials = |_: &Path| Ok((Vec::new(), HashMap::new()));
    let (models, _materials) = tobj::load_obj_buf(&mut reader, &LOAD_OPTIONS, no_materials)
        .map_err(|e| MeshError::Malformed { path: path.to_path_buf(), message: e.to_string() })?;
    let mut parts = Vec::with_capacity(models.len());
    for (i, model) in models.iter().enumerate() {
        let m = &model.mesh;
        if m.indices.is_empty() {
            continue; // a group with no faces, or the empty tail tobj emits
        }
        let element = if model.name.is_empty() { format!("object {i}") } else { format!("object '{}'", model.name) };
        let positions: Vec<[f32; 3]> = m.positions.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        // The flat index list is whole triangles because `triangulate` is on.
        let part = Mesh::from_slices(&positions, &m.indices).map_err(|e| e.in_file(path, element.as_str()))?;
        parts.push(part);
    }
    if parts.is_empty() {
        let err = MeshError::Empty { vertices: models.iter().map(|m| m.mesh.positions.len() / 3).sum(), triangles: 0 };
        return Err(err.in_file(path, "all objects"));
    }
    Mesh::merge(&parts).map_err(|e| e.in_file(path, "all objects"))
}
