//! Wavefront OBJ intake (feature `obj`, tobj): all objects and groups, polygons fan-triangulated.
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
const LOAD_OPTIONS: tobj::LoadOptions =
    tobj::LoadOptions { single_index: false, triangulate: true, ignore_points: true, ignore_lines: true };

/// Reads and parses an OBJ file.
pub fn load_obj(path: impl AsRef<Path>) -> Result<Mesh, MeshError> {
    let path = path.as_ref();
    let bytes = super::load::read_file(path)?;
    parse_obj(&bytes, path)
}

/// Parses OBJ text; `name` is used in error messages.
///
/// Syntax errors are [`MeshError::Malformed`] naming the line (`"line 12: a face needs at least
/// 3 corners, this one has 2"`): `v` and `f` lines are checked first, by tobj's rules, so a
/// face cut short, a bad or out-of-range vertex index, or an unreadable coordinate is found
/// with its line. A bad object (for instance a non-finite coordinate) is wrapped with
/// [`MeshError::in_file`] naming it (`"object 'Cube'"`).
pub fn parse_obj(bytes: &[u8], name: impl AsRef<Path>) -> Result<Mesh, MeshError> {
    let path = name.as_ref();
    let malformed = |message: String| MeshError::Malformed { path: path.to_path_buf(), message };
    let positions_only = prepare(bytes).map_err(|(line, message)| malformed(format!("line {line}: {message}")))?;
    let mut reader = &positions_only[..];
    let no_materials = |_: &Path| Ok((Vec::new(), HashMap::new()));
    let (models, _materials) =
        tobj::load_obj_buf(&mut reader, &LOAD_OPTIONS, no_materials).map_err(|e| malformed(e.to_string()))?;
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

/// Checks the `v` and `f` lines as tobj will read them, so that each error names its line, and
/// returns the text tobj is given: `vt`, `vn` and `l` lines blank (none is read) and face
/// corners cut to their position index (`f 1/2/3` becomes `f 1`).
///
/// Only positions matter here, and tobj 4.0.5 computes `vt * 2` and `vn * 3` before checking
/// them, which overflows (a panic where overflow checks are on) for a relative index that points
/// before the first texture coordinate or normal. Bad UV or normal references are therefore
/// ignored rather than reported.
fn prepare(bytes: &[u8]) -> Result<Vec<u8>, (usize, String)> {
    let mut out = Vec::with_capacity(bytes.len());
    let mut vertices = 0usize;
    // Faces of the current object naming a vertex not defined yet: (line, largest index). tobj
    // resolves them when the object ends (at `o`, `g` or the end of the file).
    let mut forward: Vec<(usize, usize)> = Vec::new();
    let mut pending_faces = false;
    let check_forward = |forward: &[(usize, usize)], vertices: usize| match forward.iter().find(|f| f.1 >= vertices) {
        Some(&(line, index)) => Err((line, out_of_bounds(index as isize + 1, vertices))),
        None => Ok(()),
    };
    for (k, line) in bytes.split_inclusive(|&b| b == b'\n').enumerate() {
        let number = k + 1;
        let text = std::str::from_utf8(line).map_err(|_| (number, "read error: the line is not UTF-8".to_string()))?;
        let mut words = text.split_whitespace();
        match words.next() {
            Some("vt" | "vn" | "l") => out.push(b'\n'),
            Some("v") => {
                check_vertex(words).map_err(|m| (number, m))?;
                vertices += 1;
                out.extend_from_slice(line);
            }
            Some("f") => {
                out.push(b'f');
                let (mut corners, mut largest) = (0usize, 0usize);
                for corner in words {
                    let position = corner.split('/').next().unwrap_or_default();
                    let index: isize = position
                        .parse()
                        .map_err(|_| (number, format!("face parse error: corner {corner:?} has no vertex index")))?;
                    // As tobj resolves them: 1-based, or relative to the vertices so far.
                    let resolved = if index < 0 { vertices as isize + index } else { index - 1 };
                    if resolved < 0 {
                        return Err((number, out_of_bounds(index, vertices)));
                    }
                    largest = largest.max(resolved as usize);
                    corners += 1;
                    out.push(b' ');
                    out.extend_from_slice(position.as_bytes());
                }
                out.push(b'\n');
                if corners < 3 {
                    return Err((
                        number,
                        format!("invalid polygon: a face needs at least 3 corners, this one has {corners}"),
                    ));
                }
                if largest >= vertices {
                    forward.push((number, largest));
                }
                pending_faces = true;
            }
            Some("o" | "g") => {
                if std::mem::take(&mut pending_faces) {
                    check_forward(&forward, vertices)?;
                    forward.clear();
                }
                out.extend_from_slice(line);
            }
            _ => out.extend_from_slice(line),
        }
    }
    check_forward(&forward, vertices)?;
    Ok(out)
}

fn out_of_bounds(index: isize, vertices: usize) -> String {
    format!("face vertex index out of bounds: {index} with {vertices} vertices defined")
}

/// A `v` line after its keyword, by tobj's rules: three numbers, then nothing, a non-zero `w`,
/// or three color components.
fn check_vertex(mut words: std::str::SplitWhitespace<'_>) -> Result<(), String> {
    let number = |w: &str| w.parse::<f32>().map_err(|_| format!("position parse error: {w:?} is not a number"));
    for _ in 0..3 {
        number(words.next().ok_or("position parse error: a vertex needs three coordinates")?)?;
    }
    let rest: Vec<&str> = words.take(4).collect();
    match rest.as_slice() {
        [] | [_, _, _] => Ok(()),
        [w] if number(w)? == 0.0 => Err("scaling (w) by zero".into()),
        [_] => Ok(()),
        _ => Err("color parse error (too many or too few components)".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attributes_are_stripped() {
        let text = b"v 0 0 0\r\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2//1 3/1\nf 1 -1 1\n# f 1/1\nl 1/1 2/1";
        let want = b"v 0 0 0\r\nv 1 0 0\nv 0 1 0\n\n\nf 1 2 3\nf 1 -1 1\n# f 1/1\n\n";
        let got = prepare(text).map_err(|e| format!("{e:?}"));
        assert_eq!(got.map(|b| String::from_utf8_lossy(&b).into_owned()), Ok(String::from_utf8_lossy(want).into()));
    }

    #[test]
    fn lines_are_checked_as_tobj_reads_them() {
        let cases: [(&str, usize, &str); 10] = [
            ("v 0 0 0\nv 1 0 0\nf 1 2\n", 3, "at least 3 corners"),
            ("v 0 0 0\nf\n", 2, "has 0"),
            ("v 0 0 0\nf 1 -2 1\n", 2, "out of bounds"),
            ("v 0 0 0\nf 1 0 1\n", 2, "out of bounds"),
            ("v 0 0 0\nf 1 /2 1\n", 2, "face parse error"),
            ("v 0 0 0\nf 1 2 3\nv 1 0 0\ng next\nv 2 0 0\n", 2, "out of bounds"),
            ("v 0 0\n", 1, "three coordinates"),
            ("v 0 0 x\n", 1, "position parse error"),
            ("v 0 0 0 0\n", 1, "scaling (w) by zero"),
            ("\nv 0 0 0 1 1\n", 2, "color parse error"),
        ];
        for (text, line, needle) in cases {
            let (got, message) = prepare(text.as_bytes()).unwrap_err();
            assert_eq!(got, line, "{text:?}: {message}");
            assert!(message.contains(needle), "{text:?}: {message}");
        }
        // A face may name a vertex defined later in the same object.
        assert!(prepare(b"v 0 0 0\nf 1 2 3\nv 1 0 0\nv 2 0 0\ng next\n").is_ok());
        assert!(prepare(b"v 0 0 0 0.5\nv 0 0 0 1 1 1\n").is_ok());
    }
}
