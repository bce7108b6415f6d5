//! OFF (Object File Format) intake, as used by CGAL and Princeton shape data.
//!
//! ASCII only. The header is `OFF` (optionally with the counts on the same line); the variants
//! `COFF`, `NOFF`, `CNOFF`, `STOFF` etc. are accepted because only the first three numbers of each
//! vertex line are read. `4OFF`, `nOFF` and `OFF BINARY` are rejected with a message saying so.
//! `#` starts a comment that runs to the end of the line. Each vertex and each face is one line;
//! anything after a face's indices (such as a colour) is ignored. Polygons are fan-triangulated
//! from their first corner, so the winding is kept.
//!
//! ```
//! use shadow_volume::mesh::off::parse_off;
//! let text = "OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
//! let mesh = parse_off(text, "square.off")?;
//! assert_eq!(mesh.triangles(), &[[0, 1, 2], [0, 2, 3]]);
//! # Ok::<(), shadow_volume::mesh::MeshError>(())
//! ```

use std::path::Path;

use glam::Vec3;

use super::{Mesh, MeshError};

/// Reads and parses an ASCII OFF file.
pub fn load_off(path: impl AsRef<Path>) -> Result<Mesh, MeshError> {
    let path = path.as_ref();
    let bytes = super::load::read_file(path)?;
    let text = std::str::from_utf8(&bytes).map_err(|e| MeshError::Malformed {
        path: path.to_path_buf(),
        message: format!("not an ASCII OFF file (invalid UTF-8 at byte {})", e.valid_up_to()),
    })?;
    parse_off(text, path)
}

/// Parses ASCII OFF text; `name` is used in error messages. Validation errors are wrapped with
/// [`MeshError::in_file`] naming the line (`"line 17"`); syntax errors are
/// [`MeshError::Malformed`] with the line in the message.
pub fn parse_off(text: &str, name: impl AsRef<Path>) -> Result<Mesh, MeshError> {
    let path = name.as_ref();
    let malformed = |line: usize, message: String| MeshError::Malformed {
        path: path.to_path_buf(),
        message: if line == 0 { message } else { format!("line {line}: {message}") },
    };
    // Significant lines with their 1-based numbers, comments and blank lines dropped.
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.split('#').next().unwrap_or("").trim()))
        .filter(|(_, l)| !l.is_empty());

    let (header_line, header) = lines.next().ok_or_else(|| malformed(0, "the file is empty".into()))?;
    let mut words = header.split_whitespace();
    let magic = words.next().unwrap_or("");
    check_magic(magic).map_err(|m| malformed(header_line, m))?;
    if words.clone().next() == Some("BINARY") {
        return Err(malformed(header_line, "binary OFF is not supported; convert it to ASCII".into()));
    }
    // The counts follow the magic word, on the same line or the next one.
    let mut counts: Vec<&str> = words.collect();
    let mut counts_line = header_line;
    if counts.is_empty() {
        let (n, l) =
            lines.next().ok_or_else(|| malformed(header_line, "the vertex and face counts are missing".into()))?;
        counts = l.split_whitespace().collect();
        counts_line = n;
    }
    if counts.len() < 2 {
        return Err(malformed(counts_line, "expected the vertex, face and edge counts".into()));
    }
    let count = |s: &str, what: &str| {
        s.parse::<usize>().map_err(|_| malformed(counts_line, format!("the {what} count {s:?} is not a whole number")))
    };
    let vertex_count = count(counts[0], "vertex")?;
    let face_count = count(counts[1], "face")?;

    // Every vertex and face needs a line of its own: check before allocating anything.
    let rest: Vec<(usize, &str)> = lines.collect();
    let needed = vertex_count.saturating_add(face_count);
    if needed > rest.len() {
        return Err(malformed(
            counts_line,
            format!(
                "the header promises {vertex_count} vertices and {face_count} faces, but only {} lines follow",
                rest.len()
            ),
        ));
    }
    if vertex_count > u32::MAX as usize {
        return Err(MeshError::TooManyVertices { count: vertex_count }.in_file(path, format!("line {counts_line}")));
    }

    let mut positions = Vec::with_capacity(vertex_count);
    for &(line, text) in &rest[..vertex_count] {
        let mut xyz = [0f32; 3];
        let mut words = text.split_whitespace();
        for c in &mut xyz {
            let w = words.next().ok_or_else(|| malformed(line, "a vertex needs three coordinates".into()))?;
            *c = w.parse().map_err(|_| malformed(line, format!("{w:?} is not a number")))?;
        }
        let p = Vec3::from_array(xyz);
        if !p.is_finite() {
            let err = MeshError::NonFinite { vertex: positions.len(), position: xyz };
            return Err(err.in_file(path, format!("line {line}")));
        }
        positions.push(p);
    }

    let mut triangles: Vec<[u32; 3]> = Vec::with_capacity(face_count);
    for &(line, text) in &rest[vertex_count..needed] {
        let mut words = text.split_whitespace();
        let k = words.next().unwrap_or("");
        let k: usize =
            k.parse().map_err(|_| malformed(line, format!("the corner count {k:?} is not a whole number")))?;
        if k < 3 {
            return Err(malformed(line, format!("a face needs at least 3 corners, this one has {k}")));
        }
        let corner = |words: &mut std::str::SplitWhitespace, triangle: usize| -> Result<u32, MeshError> {
            let w = words.next().ok_or_else(|| malformed(line, format!("the face promises {k} corners")))?;
            let index: u64 = w.parse().map_err(|_| malformed(line, format!("{w:?} is not a vertex index")))?;
            if index >= vertex_count as u64 {
                let err = MeshError::IndexOutOfRange { triangle, index, vertex_count };
                return Err(err.in_file(path, format!("line {line}")));
            }
            Ok(index as u32)
        };
        let first = corner(&mut words, triangles.len())?;
        let mut prev = corner(&mut words, triangles.len())?;
        for _ in 2..k {
            let next = corner(&mut words, triangles.len())?;
            triangles.push([first, prev, next]);
            prev = next;
        }
    }
    Mesh::new(positions, triangles).map_err(|e| e.in_file(path, "whole file"))
}

/// Accepts `OFF` with optional `ST`, `C` and `N` prefixes; explains the rest.
fn check_magic(magic: &str) -> Result<(), String> {
    let Some(prefix) = magic.strip_suffix("OFF") else {
        return Err(format!("expected an OFF header, found {magic:?}"));
    };
    let rest = prefix.strip_prefix("ST").unwrap_or(prefix);
    let rest = rest.strip_prefix('C').unwrap_or(rest);
    let rest = rest.strip_prefix('N').unwrap_or(rest);
    match rest {
        "" => Ok(()),
        r if r.contains('4') || r.contains('n') => {
            Err(format!("{magic}: OFF with other than three dimensions is not supported"))
        }
        _ => Err(format!("{magic}: unknown OFF header variant")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kind_of(text: &str) -> MeshError {
        parse_off(text, "t.off").unwrap_err()
    }

    #[test]
    fn triangle_with_counts_on_header_line_and_comments() {
        let m = parse_off("# a comment\nOFF 3 1 0\n0 0 0 # origin\n1 0 0\n0 1 0\n\n3 0 1 2 255 0 0\n", "t").unwrap();
        assert_eq!(m.positions(), &[Vec3::ZERO, Vec3::X, Vec3::Y]);
        assert_eq!(m.triangles(), &[[0, 1, 2]]);
    }

    #[test]
    fn pentagon_is_fan_triangulated() {
        let text = "COFF\n5 1 0\n0 0 0 1 1 1\n1 0 0\n2 1 0\n1 2 0\n0 1 0\n5 0 1 2 3 4\n";
        let m = parse_off(text, "t").unwrap();
        assert_eq!(m.triangles(), &[[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
    }

    #[test]
    fn header_variants() {
        for bad in ["4OFF", "nOFF", "PLY", "OFF BINARY", "XOFF"] {
            let err = kind_of(&format!("{bad}\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"));
            assert!(matches!(err, MeshError::Malformed { .. }), "{bad}: {err}");
        }
        for good in ["NOFF", "CNOFF", "STCOFF"] {
            parse_off(&format!("{good}\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"), "t").unwrap();
        }
    }

    #[test]
    fn counts_are_checked_before_allocating() {
        let err = kind_of("OFF\n4000000000 4000000000 0\n0 0 0\n");
        let MeshError::Malformed { message, .. } = err else { panic!("{err}") };
        assert!(message.contains("only 1 lines follow"), "{message}");
        assert!(matches!(kind_of(&format!("OFF\n{} 1 0\n", u64::MAX)), MeshError::Malformed { .. }));
        assert!(matches!(kind_of("OFF\n-3 1 0\n"), MeshError::Malformed { .. }));
    }

    #[test]
    fn bad_faces() {
        let head = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n";
        let err = kind_of(&format!("{head}3 0 1 3\n"));
        assert!(matches!(err.kind(), MeshError::IndexOutOfRange { index: 3, vertex_count: 3, .. }), "{err}");
        assert!(err.to_string().contains("line 6"), "{err}");
        for face in ["2 0 1", "3 0 1", "3 0 -1 2", "x 0 1 2", "3 0 1 2.5"] {
            let err = kind_of(&format!("{head}{face}\n"));
            assert!(matches!(err, MeshError::Malformed { .. }), "{face}: {err}");
        }
    }

    #[test]
    fn bad_vertices() {
        let err = kind_of("OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n");
        assert!(matches!(err.kind(), MeshError::NonFinite { vertex: 1, .. }), "{err}");
        assert!(err.to_string().contains("line 4"), "{err}");
        let err = kind_of("OFF\n3 1 0\n0 0 0\n1 0\n0 1 0\n3 0 1 2\n");
        assert!(matches!(err, MeshError::Malformed { .. }), "{err}");
    }

    #[test]
    fn empty_inputs() {
        assert!(matches!(kind_of(""), MeshError::Malformed { .. }));
        assert!(matches!(kind_of("OFF\n"), MeshError::Malformed { .. }));
        assert!(matches!(kind_of("OFF\n0 0 0\n").kind(), MeshError::Empty { .. }));
    }
}
