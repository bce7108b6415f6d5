//! Mesh intake: fixtures load with the counts their sources state, world transforms match
//! hand-worked positions, and every kind of bad input gets its typed error (never a panic).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use shadow_volume::mesh::load::Format;
use shadow_volume::mesh::{Mesh, MeshError, load_path, off};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures").join(name)
}

/// Undirected edges used by exactly one triangle (counted independently of the crate).
fn boundary_edges(mesh: &Mesh) -> usize {
    let mut uses: HashMap<(u32, u32), u32> = HashMap::new();
    for t in mesh.triangles() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *uses.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    uses.values().filter(|&&n| n == 1).count()
}

// ---------------------------------------------------------------- OFF and dispatch

#[test]
fn cgal_elephants_load_with_their_header_counts() {
    // Counts from the files' headers; boundary counts computed by a separate script at import.
    let closed = load_path(fixture("elephant.off")).unwrap();
    assert_eq!((closed.positions().len(), closed.triangles().len()), (2775, 5558));
    assert_eq!(boundary_edges(&closed), 0);
    let holes = load_path(fixture("elephant-with-holes.off")).unwrap();
    assert_eq!((holes.positions().len(), holes.triangles().len()), (2798, 4463));
    assert_eq!(boundary_edges(&holes), 1353);
}

#[test]
fn extension_dispatch_ignores_case() {
    let dir = tempfile::tempdir().unwrap();
    let upper = dir.path().join("ELEPHANT.Off");
    std::fs::copy(fixture("elephant.off"), &upper).unwrap();
    assert_eq!(load_path(&upper).unwrap().triangles().len(), 5558);
}

#[test]
fn unknown_extensions_are_unsupported() {
    for name in ["mesh.stl", "mesh.ply", "mesh", "mesh.obj.bak", ".off"] {
        let err = load_path(name).unwrap_err();
        assert!(matches!(err.kind(), MeshError::UnsupportedFormat { .. }), "{name}: {err}");
    }
}

#[test]
fn unreadable_files_are_io_errors() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["missing.off", "missing.obj", "missing.gltf", "missing.glb"] {
        let path = dir.path().join(name);
        let err = load_path(&path).unwrap_err();
        // A format whose feature is off is refused before the file is opened, naming the feature.
        let format = Format::from_path(&path).unwrap();
        if format.is_enabled() {
            assert!(matches!(err.kind(), MeshError::Io { .. }), "{name}: {err}");
        } else {
            let feature = format.feature().unwrap();
            assert!(matches!(err.kind(), MeshError::FeatureDisabled { .. }), "{name}: {err}");
            assert!(err.to_string().contains(&format!("`{feature}` feature")), "{name}: {err}");
        }
    }
    // A directory opens on Linux but cannot be read.
    let as_dir = dir.path().join("folder.off");
    std::fs::create_dir(&as_dir).unwrap();
    assert!(matches!(load_path(&as_dir).unwrap_err().kind(), MeshError::Io { .. }));
}

#[test]
fn off_bad_inputs_name_the_line() {
    let err = off::parse_off("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 inf\n3 0 1 2\n", "x.off").unwrap_err();
    assert!(matches!(err.kind(), MeshError::NonFinite { vertex: 2, .. }));
    assert!(err.to_string().contains("x.off: line 5"), "{err}");
    let err = off::parse_off("OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n4 0 1 2 7\n", "x.off").unwrap_err();
    assert!(matches!(err.kind(), MeshError::IndexOutOfRange { triangle: 2, index: 7, vertex_count: 3 }), "{err}");
    // Truncated: fewer lines than the header promises.
    let text = std::fs::read_to_string(fixture("elephant.off")).unwrap();
    for cut in [10, text.len() / 3, text.len() - 20] {
        let cut = (0..=cut).rev().find(|&c| text.is_char_boundary(c)).unwrap();
        let err = off::parse_off(&text[..cut], "cut.off").unwrap_err();
        assert!(matches!(err.kind(), MeshError::Malformed { .. }), "cut at {cut}: {err}");
    }
}

#[test]
fn mutated_off_never_panics() {
    let text = "OFF\n# c\n4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n4 0 1 2 3 255 0 0\n";
    for i in 0..text.len() {
        for c in ["-", "#", "0", " ", "9", "\n", "", "99999999999999999999", "nan", "1e99"] {
            let bad = format!("{}{c}{}", &text[..i], &text[i + 1..]);
            if let Err(e) = off::parse_off(&bad, "m.off") {
                assert!(
                    matches!(
                        e.kind(),
                        MeshError::Malformed { .. }
                            | MeshError::Empty { .. }
                            | MeshError::NonFinite { .. }
                            | MeshError::IndexOutOfRange { .. }
                    ),
                    "{bad:?}: {e}"
                );
            }
        }
    }
}

// ---------------------------------------------------------------- OBJ

#[cfg(feature = "obj")]
mod obj {
    use super::*;
    use glam::Vec3;
    use shadow_volume::mesh::obj::parse_obj;

    fn parse(text: &str) -> Result<Mesh, MeshError> {
        parse_obj(text.as_bytes(), "t.obj")
    }

    #[test]
    fn bunny_loads_closed() {
        let bunny = load_path(fixture("bunny.obj")).unwrap();
        assert_eq!((bunny.positions().len(), bunny.triangles().len()), (1839, 3674));
        // This decimated copy of the scan has no boundary (the npm package's mesh is closed).
        assert_eq!(boundary_edges(&bunny), 0);
    }

    #[test]
    fn objects_and_groups_merge_and_polygons_fan() {
        let text = "\
mtllib missing.mtl
o Quad
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
vt 0 0
vt 1 0
vn 0 0 1
usemtl nothing
f 1/1/1 2/2/1 3/1/1 4/2/1
g Pentagon
v 0 0 1
f 1 2 3 4 -1
l 1 2
p 3
";
        let m = parse(text).unwrap();
        // 2 triangles from the quad, 3 from the pentagon; each object keeps its own vertices.
        assert_eq!(m.triangles().len(), 5);
        assert_eq!(m.positions().len(), 4 + 5);
        let corner = |t: usize, k: usize| m.positions()[m.triangles()[t][k] as usize];
        assert_eq!([corner(0, 0), corner(0, 1), corner(0, 2)], [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0)]);
        assert_eq!([corner(1, 0), corner(1, 1), corner(1, 2)], [Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0), Vec3::Y]);
        assert_eq!([corner(4, 0), corner(4, 1), corner(4, 2)], [Vec3::ZERO, Vec3::Y, Vec3::Z]);
    }

    #[test]
    fn malformed_obj_carries_tobjs_message() {
        for (text, needle) in [
            ("v 1 2\nf 1 1 1\n", "position parse error"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "out of bounds"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "out of bounds"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "face parse error"),
        ] {
            let err = parse(text).unwrap_err();
            let MeshError::Malformed { message, .. } = err.kind() else { panic!("{text:?}: {err}") };
            assert!(message.contains(needle), "{text:?}: {message}");
        }
        assert!(matches!(parse_obj(b"v 0 0 \xff\n", "t.obj").unwrap_err().kind(), MeshError::Malformed { .. }));
    }

    /// Issue 8: a file cut off inside its last face (`f 1 4`) was loaded without it, and the
    /// mesh silently turned open. Every syntax error names its line, as OFF errors do.
    #[test]
    fn a_face_cut_short_is_an_error_naming_its_line() {
        let err = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4\n").unwrap_err();
        let MeshError::Malformed { message, .. } = err.kind() else { panic!("{err}") };
        assert!(message.starts_with("line 7: invalid polygon"), "{message}");
        assert!(err.to_string().starts_with("t.obj is malformed: line 7"), "{err}");
        for (text, line) in [
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "line 4: face vertex index out of bounds"),
            ("v 0 0 0\nv 1 0 0\n\nv 0 1 0\nf 1 2 x\n", "line 5: face parse error"),
            ("v 0 0 0\nv 1 0 0\nv 0 1\nf 1 2 3\n", "line 3: position parse error"),
            ("v 0 0 0\nf 1 2 3\no B\nv 1 0 0\nv 0 1 0\n", "line 2: face vertex index out of bounds"),
        ] {
            let err = parse(text).unwrap_err();
            assert!(err.to_string().contains(line), "{text:?}: {err}");
        }
    }

    #[test]
    fn truncated_bunny_never_panics() {
        let bytes = std::fs::read(fixture("bunny.obj")).unwrap();
        let first_vertex = bytes.windows(2).position(|w| w == b"v ").unwrap();
        // Inside the first vertex line, after two coordinates: too few numbers.
        let cut = first_vertex + "v 1.301895 0.122622".len();
        assert!(matches!(parse_obj(&bytes[..cut], "t.obj").unwrap_err().kind(), MeshError::Malformed { .. }));
        for cut in (0..bytes.len()).step_by(997) {
            match parse_obj(&bytes[..cut], "t.obj") {
                Ok(m) => assert!(m.triangles().len() < 3674),
                Err(e) => assert!(matches!(e.kind(), MeshError::Malformed { .. } | MeshError::Empty { .. }), "{e}"),
            }
        }
    }

    #[test]
    fn bad_uv_and_normal_references_are_ignored() {
        // Relative indices before the first vt / vn made tobj 4.0.5 overflow; only positions
        // are read, so these load.
        for text in [
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/-5/1 2/-5/1 3/-5/1\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/-7 2/1/-7 3/1/-7\n",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/9/9 2/9/9 3/9/9\n",
        ] {
            assert_eq!(parse(text).unwrap().triangles(), &[[0, 1, 2]], "{text:?}");
        }
        // A missing position index is still an error.
        assert!(matches!(
            parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf /1/ 2 3\n").unwrap_err().kind(),
            MeshError::Malformed { .. }
        ));
    }

    #[test]
    fn mutated_obj_never_panics() {
        let text = "o A\nv 0 0 0\nv 1 0 0 1\nv 0 1 0 0.5 0.5 0.5\nvt 0 0\nvn 0 0 1\ng B\nf 1/1/1 2/1/1 -1/1/1\nf 1 2 3 1\nl 1 2\n";
        for i in 0..text.len() {
            for c in ["-", "/", "0", " ", "9", "f", "\n", "", "-9999999999999999999", "e99"] {
                let bad = format!("{}{c}{}", &text[..i], &text[i + 1..]);
                if let Err(e) = parse(&bad) {
                    assert!(
                        matches!(
                            e.kind(),
                            MeshError::Malformed { .. } | MeshError::Empty { .. } | MeshError::NonFinite { .. }
                        ),
                        "{bad:?}: {e}"
                    );
                }
            }
        }
    }

    #[test]
    fn validation_errors_name_the_object() {
        let err = parse("o Cube\nv 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n").unwrap_err();
        assert!(matches!(err.kind(), MeshError::NonFinite { .. }), "{err}");
        assert!(err.to_string().contains("object 'Cube'"), "{err}");
        let err = parse("v 1e39 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap_err();
        assert!(matches!(err.kind(), MeshError::NonFinite { .. }), "an f32 overflow is infinite: {err}");
    }

    #[test]
    fn empty_obj() {
        for text in ["", "# nothing\n", "v 0 0 0\nv 1 0 0\n", "v 0 0 0\nv 1 0 0\nl 1 2\n"] {
            let err = parse(text).unwrap_err();
            assert!(matches!(err.kind(), MeshError::Empty { .. }), "{text:?}: {err}");
        }
    }
}

// ---------------------------------------------------------------- glTF

#[cfg(feature = "gltf")]
mod gltf {
    use super::*;
    use glam::Vec3;
    use shadow_volume::mesh::gltf::{load_gltf, parse_gltf};

    /// The fixture's world-space triangles, worked by hand (see examples/make_gltf_fixture.rs).
    /// parent: T(10,0,0) · Rz(90°) · S(2): (x,y,z) -> (10 - 2y, 2x, 2z).
    /// child: T(1,0,0) · S(1,1,3) under parent; mirror: S(-1,1,1) under parent; matrix: T(0,0,-5).
    fn expected() -> Vec<[[f32; 3]; 3]> {
        vec![
            // parent, mesh 1: a=(0,0,0) b=(1,0,0) c=(0,1,0)
            [[10.0, 0.0, 0.0], [10.0, 2.0, 0.0], [8.0, 0.0, 0.0]],
            // child, mesh 0 primitive 0: (0,0,1) (1,0,1) (0,1,1) -> (1,0,3) (2,0,3) (1,1,3) -> parent
            [[10.0, 2.0, 6.0], [10.0, 4.0, 6.0], [8.0, 2.0, 6.0]],
            // child, mesh 0 primitive 1 (not indexed): (0,0,0) (1,0,0) (0,0,1) -> (1,0,0) (2,0,0) (1,0,3)
            [[10.0, 2.0, 0.0], [10.0, 4.0, 0.0], [10.0, 2.0, 6.0]],
            // mirror, mesh 1: a b c -> (0,0,0) (-1,0,0) (0,1,0) -> parent; winding flipped to a c b
            [[10.0, 0.0, 0.0], [8.0, 0.0, 0.0], [10.0, -2.0, 0.0]],
            // matrix, mesh 1
            [[0.0, 0.0, -5.0], [1.0, 0.0, -5.0], [0.0, 1.0, -5.0]],
        ]
    }

    fn world_triangles(m: &Mesh) -> Vec<[[f32; 3]; 3]> {
        m.triangles().iter().map(|t| t.map(|i| m.positions()[i as usize].to_array())).collect()
    }

    fn assert_triangles(got: &[[[f32; 3]; 3]], want: &[[[f32; 3]; 3]]) {
        assert_eq!(got.len(), want.len(), "{got:?}");
        for (g, w) in got.iter().zip(want) {
            for k in 0..3 {
                let d = Vec3::from(g[k]) - Vec3::from(w[k]);
                assert!(d.length() < 1e-5, "got {g:?}, want {w:?}");
            }
        }
    }

    #[test]
    fn hierarchy_fixture_world_positions_gltf_and_glb() {
        for name in ["hierarchy.gltf", "hierarchy.glb"] {
            let m = load_path(fixture(name)).unwrap();
            assert_eq!(m.positions().len(), 15, "{name}");
            assert_triangles(&world_triangles(&m), &expected());
        }
    }

    #[test]
    fn mirrored_instance_still_faces_up() {
        // Independent of the table above: mesh 1 faces +z, and neither the parent (det 8) nor
        // the mirror (after the winding flip) may turn it over.
        let m = load_gltf(fixture("hierarchy.glb")).unwrap();
        for (i, t) in world_triangles(&m).iter().enumerate() {
            let [a, b, c] = t.map(Vec3::from);
            let n = (b - a).cross(c - a);
            if i != 2 {
                assert!(n.z > 0.0, "triangle {i} normal {n}");
            }
        }
    }

    fn fixture_json() -> String {
        std::fs::read_to_string(fixture("hierarchy.gltf")).unwrap()
    }

    fn base64(bytes: &[u8]) -> String {
        const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
        let mut out = String::new();
        for chunk in bytes.chunks(3) {
            let n = chunk.iter().enumerate().fold(0u32, |n, (i, &b)| n | u32::from(b) << (16 - 8 * i));
            for k in 0..4 {
                out.push(if k <= chunk.len() { A[(n >> (18 - 6 * k) & 63) as usize] as char } else { '=' });
            }
        }
        out
    }

    fn parse(json: &str) -> Result<Mesh, MeshError> {
        parse_gltf(json.as_bytes(), None, "t.gltf")
    }

    #[test]
    fn data_uri_buffers_need_no_directory() {
        let bin = std::fs::read(fixture("hierarchy.bin")).unwrap();
        let uri = format!("data:application/octet-stream;base64,{}", base64(&bin));
        let m = parse(&fixture_json().replace("hierarchy.bin", &uri)).unwrap();
        assert_triangles(&world_triangles(&m), &expected());
        // The external file is refused without a directory, and missing files are Io errors.
        assert!(matches!(parse(&fixture_json()).unwrap_err().kind(), MeshError::Malformed { .. }));
        let dir = tempfile::tempdir().unwrap();
        std::fs::copy(fixture("hierarchy.gltf"), dir.path().join("lonely.gltf")).unwrap();
        let err = load_path(dir.path().join("lonely.gltf")).unwrap_err();
        assert!(matches!(err.kind(), MeshError::Io { .. }), "{err}");
        assert!(err.to_string().contains("buffer 0"), "{err}");
    }

    #[test]
    fn without_a_default_scene_every_scene_is_read() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
        let json = fixture_json().replace("\"scene\": 0,", "");
        let m = parse_gltf(json.as_bytes(), Some(&dir), "t.gltf").unwrap();
        let mut want = expected();
        want.push([[100.0, 100.0, 100.0], [101.0, 100.0, 100.0], [100.0, 101.0, 100.0]]);
        assert_triangles(&world_triangles(&m), &want);
        // With no scenes at all, the root nodes (0, 3 and 4) are read, in node order.
        let json = json.replace(r#""scenes": [{"nodes": [0, 3]}, {"nodes": [4]}],"#, "");
        let m = parse_gltf(json.as_bytes(), Some(&dir), "t.gltf").unwrap();
        assert_triangles(&world_triangles(&m), &want);
    }

    #[test]
    fn lines_and_points_are_unsupported_strips_and_fans_convert() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
        for mode in [0, 1, 2, 3] {
            let json = fixture_json().replace(r#""mode": 4"#, &format!(r#""mode": {mode}"#));
            let err = parse_gltf(json.as_bytes(), Some(&dir), "t.gltf").unwrap_err();
            let MeshError::UnsupportedPrimitive { mesh, primitive, .. } = err.kind() else { panic!("{mode}: {err}") };
            assert_eq!((mesh.as_str(), *primitive), ("mesh 0", 0));
        }
        // Three vertices make one triangle in every triangle mode; a fan starts at vertex 1.
        let strip = fixture_json().replace(r#""mode": 4"#, r#""mode": 5"#);
        let m = parse_gltf(strip.as_bytes(), Some(&dir), "t.gltf").unwrap();
        assert_triangles(&world_triangles(&m), &expected());
        let fan = fixture_json().replace(r#""mode": 4"#, r#""mode": 6"#);
        let m = parse_gltf(fan.as_bytes(), Some(&dir), "t.gltf").unwrap();
        let mut want = expected();
        want[1] = [want[1][1], want[1][2], want[1][0]];
        assert_triangles(&world_triangles(&m), &want);
    }

    /// A one-node document around a 72-byte buffer: a unit quad's 4 positions (48 bytes) then 6
    /// u32 indices. `edit` rewrites the JSON text to make it lie.
    fn quad(bin_edit: impl Fn(&mut Vec<u8>), edit: impl Fn(String) -> String) -> Result<Mesh, MeshError> {
        let mut bin = Vec::new();
        for p in [[0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]] {
            p.iter().for_each(|v| bin.extend_from_slice(&v.to_le_bytes()));
        }
        for i in [0u32, 1, 2, 0, 2, 3] {
            bin.extend_from_slice(&i.to_le_bytes());
        }
        bin_edit(&mut bin);
        let json = format!(
            r#"{{"asset": {{"version": "2.0"}}, "scene": 0, "scenes": [{{"nodes": [0]}}], "nodes": [{{"mesh": 0}}],
"meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1, "mode": 4}}]}}],
"accessors": [{{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}},
 {{"bufferView": 1, "componentType": 5125, "count": 6, "type": "SCALAR"}}],
"bufferViews": [{{"buffer": 0, "byteOffset": 0, "byteLength": 48}}, {{"buffer": 0, "byteOffset": 48, "byteLength": 24}}],
"buffers": [{{"byteLength": 72, "uri": "data:application/octet-stream;base64,{}"}}]}}"#,
            base64(&bin)
        );
        parse(&edit(json))
    }

    fn same(s: String) -> String {
        s
    }

    fn kind_of(r: Result<Mesh, MeshError>) -> MeshError {
        r.unwrap_err()
    }

    #[test]
    fn the_quad_helper_is_valid() {
        let m = quad(|_| {}, same).unwrap();
        assert_eq!(m.triangles(), &[[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn lying_counts_lengths_and_strides_are_malformed() {
        type Edit = Box<dyn Fn(String) -> String>;
        let cases: Vec<(&str, Edit)> = vec![
            ("count past view", Box::new(|s| s.replace(r#""count": 4"#, r#""count": 5"#))),
            ("huge count", Box::new(|s| s.replace(r#""count": 4"#, r#""count": 4000000000"#))),
            (
                "view past buffer",
                Box::new(|s| {
                    s.replace(r#""byteOffset": 48, "byteLength": 24"#, r#""byteOffset": 60, "byteLength": 24"#)
                }),
            ),
            ("buffer longer than data", Box::new(|s| s.replace(r#""byteLength": 72"#, r#""byteLength": 80"#))),
            (
                "stride too small",
                Box::new(|s| s.replace(r#""byteLength": 48}"#, r#""byteLength": 48, "byteStride": 8}"#)),
            ),
            (
                "stride too big",
                Box::new(|s| s.replace(r#""byteLength": 48}"#, r#""byteLength": 48, "byteStride": 16}"#)),
            ),
            (
                "accessor offset",
                Box::new(|s| s.replacen(r#""bufferView": 0, "#, r#""bufferView": 0, "byteOffset": 4, "#, 1)),
            ),
            ("quantized positions", Box::new(|s| s.replace(r#""componentType": 5126"#, r#""componentType": 5123"#))),
            ("float indices", Box::new(|s| s.replace(r#""componentType": 5125"#, r#""componentType": 5126"#))),
            (
                "vec2 indices",
                Box::new(|s| s.replace(r#""count": 6, "type": "SCALAR""#, r#""count": 3, "type": "VEC2""#)),
            ),
            ("no position", Box::new(|s| s.replace(r#""POSITION": 0"#, r#""NORMAL": 0"#))),
            ("bad accessor index", Box::new(|s| s.replace(r#""POSITION": 0"#, r#""POSITION": 9"#))),
            ("bad mode", Box::new(|s| s.replace(r#""mode": 4"#, r#""mode": 9"#))),
            ("not base64", Box::new(|s| s.replace("base64,", "base64,*"))),
            (
                "unsupported extension",
                Box::new(|s| {
                    s.replace(r#""asset""#, r#""extensionsRequired": ["KHR_draco_mesh_compression"], "asset""#)
                }),
            ),
            (
                "node cycle",
                Box::new(|s| {
                    s.replace(
                        r#""nodes": [{"mesh": 0}]"#,
                        r#""nodes": [{"mesh": 0, "children": [1]}, {"children": [0]}]"#,
                    )
                }),
            ),
            ("not json", Box::new(|s| s[..s.len() / 2].to_owned())),
        ];
        for (what, edit) in cases {
            let err = kind_of(quad(|_| {}, edit));
            assert!(matches!(err.kind(), MeshError::Malformed { .. }), "{what}: {err}");
        }
    }

    /// The bomb of issue 8: one accessor without a buffer view (zeros and a 1-element sparse
    /// block), used by many primitives of one mesh or by many nodes. Each is refused by a budget
    /// check that runs before any accessor is decoded.
    #[test]
    fn decompression_bombs_are_refused_before_decoding() {
        let zeros = |count: u64| {
            move |s: String| {
                s.replacen(
                    r#""bufferView": 0, "componentType": 5126, "count": 4"#,
                    &format!(
                        r#""componentType": 5126, "count": {count}, "sparse": {{"count": 1, "indices": {{"bufferView": 1, "componentType": 5125}}, "values": {{"bufferView": 0}}}}"#
                    ),
                    1,
                )
            }
        };
        let m = quad(|_| {}, zeros(4)).unwrap();
        assert_eq!(m.positions(), &[Vec3::ZERO; 4], "zeros, and the sparse value for vertex 0 is (0, 0, 0)");
        // More zeros than the input has bytes to describe them: refused whatever the count.
        for count in [3000, 3_000_000_000] {
            let err = kind_of(quad(|_| {}, zeros(count)));
            assert!(matches!(err.kind(), MeshError::OverBudget { .. }), "{count}: {err}");
        }
        let err = kind_of(quad(|_| {}, zeros(u64::from(u32::MAX) * 3)));
        assert!(matches!(err.kind(), MeshError::TooManyVertices { .. }), "{err}");
        // The same accessor shared by primitives: a few are fine; but 200 primitives using 300
        // zeros (what 7 KB of input can claim) would decode to 200 copies, 960 KB.
        let prim = r#"{"attributes": {"POSITION": 0}, "indices": 1, "mode": 4}"#;
        let primitives = |n: usize, p: &'static str| move |s: String| s.replace(prim, &vec![p; n].join(", "));
        let m = quad(|_| {}, primitives(3, prim)).unwrap();
        assert_eq!(m.triangles().len(), 6, "three primitives sharing two accessors");
        let unindexed = r#"{"attributes": {"POSITION": 0}}"#;
        let err = kind_of(quad(|_| {}, |s| primitives(200, unindexed)(zeros(300)(s))));
        let MeshError::OverBudget { needed, budget, .. } = err.kind() else { panic!("{err}") };
        assert!(needed > budget && *budget < 64 * 8000, "{err}");
        // And 400 nodes instancing that mesh once each.
        let nodes = |s: String| {
            let list: Vec<String> = (0..400).map(|i| i.to_string()).collect();
            s.replace(r#""nodes": [0]"#, &format!(r#""nodes": [{}]"#, list.join(","))).replace(
                r#""nodes": [{"mesh": 0}]"#,
                &format!(r#""nodes": [{}]"#, vec![r#"{"mesh": 0}"#; 400].join(",")),
            )
        };
        let err = kind_of(quad(|_| {}, |s| nodes(primitives(1, unindexed)(zeros(300)(s)))));
        assert!(matches!(err.kind(), MeshError::OverBudget { .. }), "{err}");
    }

    #[test]
    fn bad_geometry_gets_validation_errors() {
        let err = kind_of(quad(|b| b[48..52].copy_from_slice(&7u32.to_le_bytes()), same));
        assert!(matches!(err.kind(), MeshError::IndexOutOfRange { index: 7, vertex_count: 4, .. }), "{err}");
        assert!(err.to_string().contains("mesh 0 primitive 0"), "{err}");
        let err = kind_of(quad(|b| b[4..8].copy_from_slice(&f32::NAN.to_le_bytes()), same));
        assert!(matches!(err.kind(), MeshError::NonFinite { vertex: 0, .. }), "{err}");
        let err = kind_of(quad(|_| {}, |s| s.replace(r#""count": 6"#, r#""count": 5"#)));
        assert!(matches!(err.kind(), MeshError::PartialTriangle { len: 5 }), "{err}");
        let err = kind_of(quad(|_| {}, |s| s.replace(r#""nodes": [0]"#, r#""nodes": []"#)));
        assert!(matches!(err.kind(), MeshError::Empty { .. }), "{err}");
        // A transform that overflows f32 makes the world positions infinite.
        let err = kind_of(quad(
            |_| {},
            |s| s.replace(r#"{"mesh": 0}"#, r#"{"mesh": 0, "scale": [3e38, 3e38, 3e38], "translation": [3e38, 0, 0]}"#),
        ));
        assert!(matches!(err.kind(), MeshError::NonFinite { .. }), "{err}");
        let err = kind_of(quad(|_| {}, |s| s.replace(r#"{"mesh": 0}"#, r#"{"mesh": 0, "rotation": [0, 0, 0, 0]}"#)));
        assert!(matches!(err.kind(), MeshError::Malformed { .. }), "{err}");
    }

    #[test]
    fn sparse_accessors_substitute_and_are_bounds_checked() {
        // Sparse: replace vertex 2 by (5, 5, 0), index (u8) at byte 72, value at 76.
        let sparse = |count: u32| {
            move |s: String| {
                s.replace(
                    r#""count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}"#,
                    &format!(
                        r#""count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0], "sparse": {{"count": {count}, "indices": {{"bufferView": 2, "componentType": 5121}}, "values": {{"bufferView": 3}}}}}}"#
                    ),
                )
                .replace(
                    r#"{"buffer": 0, "byteOffset": 48, "byteLength": 24}]"#,
                    r#"{"buffer": 0, "byteOffset": 48, "byteLength": 24}, {"buffer": 0, "byteOffset": 72, "byteLength": 1}, {"buffer": 0, "byteOffset": 76, "byteLength": 12}]"#,
                )
                .replace(r#""byteLength": 72,"#, r#""byteLength": 88,"#)
            }
        };
        let extend = |index: u8| {
            move |b: &mut Vec<u8>| {
                b.extend_from_slice(&[index, 0, 0, 0]);
                [5f32, 5.0, 0.0].iter().for_each(|v| b.extend_from_slice(&v.to_le_bytes()));
            }
        };
        let m = quad(extend(2), sparse(1)).unwrap();
        assert_eq!(m.positions()[2], Vec3::new(5.0, 5.0, 0.0));
        assert_eq!(m.positions()[1], Vec3::X);
        let err = kind_of(quad(extend(4), sparse(1)));
        assert!(matches!(err.kind(), MeshError::Malformed { .. }), "sparse index past the end: {err}");
        let err = kind_of(quad(extend(2), sparse(2)));
        assert!(matches!(err.kind(), MeshError::Malformed { .. }), "sparse count past its views: {err}");
        let err = kind_of(quad(extend(2), sparse(5)));
        assert!(matches!(err.kind(), MeshError::Malformed { .. }), "more substitutions than elements: {err}");
    }

    #[test]
    fn truncated_glb_is_malformed_at_every_offset() {
        let glb = std::fs::read(fixture("hierarchy.glb")).unwrap();
        for cut in 0..glb.len() {
            let err = parse_gltf(&glb[..cut], None, "t.glb").unwrap_err();
            assert!(matches!(err.kind(), MeshError::Malformed { .. }), "cut at {cut}: {err}");
        }
    }

    #[test]
    fn flipped_glb_bytes_never_panic() {
        let glb = std::fs::read(fixture("hierarchy.glb")).unwrap();
        let mut errors = 0;
        for i in 0..glb.len() {
            for mask in [0x01u8, 0x80, 0xff] {
                let mut bad = glb.clone();
                bad[i] ^= mask;
                match parse_gltf(&bad, None, "t.glb") {
                    // One flip can add at most one triangle (drop `"scene"`, or point a node at
                    // the two-primitive mesh).
                    Ok(m) => assert!(m.triangles().len() <= 6),
                    Err(e) => {
                        errors += 1;
                        assert!(
                            matches!(
                                e.kind(),
                                MeshError::Malformed { .. }
                                    | MeshError::NonFinite { .. }
                                    | MeshError::IndexOutOfRange { .. }
                                    | MeshError::UnsupportedPrimitive { .. }
                                    | MeshError::PartialTriangle { .. }
                                    | MeshError::Empty { .. }
                            ),
                            "byte {i} ^ {mask:#x}: {e}"
                        );
                    }
                }
            }
        }
        // Most single-byte changes in the headers and the JSON must be caught.
        assert!(errors > glb.len(), "only {errors} of {} corruptions were rejected", 3 * glb.len());
    }

    #[test]
    fn glb_with_wrong_header_fields() {
        let glb = std::fs::read(fixture("hierarchy.glb")).unwrap();
        for (at, value) in [(4usize, 1u32), (8, 0), (8, 12), (8, u32::MAX), (12, u32::MAX), (12, 0)] {
            let mut bad = glb.clone();
            bad[at..at + 4].copy_from_slice(&value.to_le_bytes());
            let err = parse_gltf(&bad, None, "t.glb").unwrap_err();
            assert!(matches!(err.kind(), MeshError::Malformed { .. }), "field {at} = {value}: {err}");
        }
    }
}
