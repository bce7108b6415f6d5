//! Wavefront OBJ intake (tobj): all objects and groups, polygons fan-triangulated.
//!
//! Every object and group is merged into one mesh. Points and lines are ignored, materials are
//! not read (`mtllib` is skipped), texture coordinates and normals are dropped before parsing
//! (so bad references to them are not errors), and vertices are kept per position (not split at UV or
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
    let positions_only = strip_attributes(bytes);
    let mut reader = &positions_only[..];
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

/// The OBJ text with texture-coordinate and normal data removed: `vt` and `vn` lines become
/// blank and face corners keep only their position index (`f 1/2/3` becomes `f 1`).
///
/// Only positions matter here, and tobj 4.0.5 computes `vt * 2` and `vn * 3` before checking
/// them, which overflows (a panic where overflow checks are on) for a relative index that points
/// before the first texture coordinate or normal. Bad UV or normal references are therefore
/// ignored rather than reported.
fn strip_attributes(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len());
    for line in bytes.split_inclusive(|&b| b == b'\n') {
        let mut words = line.split(|b| b.is_ascii_whitespace()).filter(|w| !w.is_empty());
        match words.next() {
            Some(b"vt" | b"vn") => out.push(b'\n'),
            Some(b"f") if line.contains(&b'/') => {
                out.push(b'f');
                for corner in words {
                    out.push(b' ');
                    match corner.split(|&b| b == b'/').next() {
                        // An empty position index stays invalid for tobj to report.
                        Some(v) if !v.is_empty() => out.extend_from_slice(v),
                        _ => out.push(b'0'),
                    }
                }
                out.push(b'\n');
            }
            _ => out.extend_from_slice(line),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attributes_are_stripped() {
        let text = b"v 0 0 0\r\nvt 0 0\nvn 0 0 1\nf 1/1/1 2//1 3/1 /4/\nf 1 2 3\n# f 1/1\nl 1/1 2/1";
        let want = b"v 0 0 0\r\n\n\nf 1 2 3 0\nf 1 2 3\n# f 1/1\nl 1/1 2/1";
        assert_eq!(String::from_utf8_lossy(&strip_attributes(text)), String::from_utf8_lossy(want));
    }
}
