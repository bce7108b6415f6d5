//! Writing a mesh as Wavefront OBJ: `v x y z` lines, then `f a b c` with 1-based indices, in
//! the mesh's order and winding, so that reading it back gives the same mesh.

use std::io::{self, Write};

use super::Mesh;

/// Writes `mesh` as OBJ. Positions are printed in Rust's shortest round-trip form, so the file
/// reads back to the same `f32` values.
///
/// ```
/// use shadow_volume::mesh::{shapes, write::write_obj};
///
/// let mut text = Vec::new();
/// write_obj(&mut text, &shapes::unit_cube())?;
/// let text = String::from_utf8(text).unwrap();
/// assert_eq!(text.lines().filter(|l| l.starts_with("f ")).count(), 12);
/// # Ok::<(), std::io::Error>(())
/// ```
pub fn write_obj(out: &mut dyn Write, mesh: &Mesh) -> io::Result<()> {
    writeln!(
        out,
        "# shadow-volume {}: {} vertices, {} triangles",
        env!("CARGO_PKG_VERSION"),
        mesh.positions().len(),
        mesh.triangles().len()
    )?;
    for p in mesh.positions() {
        writeln!(out, "v {} {} {}", p.x, p.y, p.z)?;
    }
    for t in mesh.triangles() {
        writeln!(out, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1)?;
    }
    Ok(())
}

#[cfg(all(test, feature = "obj"))]
mod tests {
    use super::*;
    use crate::mesh::{obj::parse_obj, shapes};

    #[test]
    fn obj_reads_back_to_the_same_mesh() {
        let mesh = shapes::icosphere(glam::Vec3::new(0.1, -2.0, 3.3), 0.7, 2);
        let mut bytes = Vec::new();
        write_obj(&mut bytes, &mesh).unwrap();
        // The reader may renumber vertices: compare each triangle's corners.
        let corners = |m: &Mesh| -> Vec<[glam::Vec3; 3]> {
            m.triangles().iter().map(|t| t.map(|i| m.positions()[i as usize])).collect()
        };
        let back = parse_obj(&bytes, "sphere.obj").unwrap();
        assert!(corners(&back) == corners(&mesh), "the OBJ reads back to other triangles");
    }
}
