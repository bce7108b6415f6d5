//! The checks every fuzz target runs, shared by the libFuzzer and AFL++ entry points and by the
//! crate's `tests/soak.rs` (which includes this file as a module).
//!
//! A loader may refuse any input, but must do so with a typed error whose message formats; what
//! it accepts must satisfy the loaded type's invariants. A panic anywhere is a finding.

use std::path::Path;

use shadow_volume::Mesh;
use shadow_volume::bake::svol::{EntryToWrite, SvolFile, write_svol};
use shadow_volume::mesh::gltf::parse_gltf;
use shadow_volume::mesh::obj::parse_obj;
use shadow_volume::mesh::off::parse_off;
use shadow_volume::volume::VolumeBuffers;
use xxhash_rust::xxh3::xxh3_64;

/// Raw bytes to [`SvolFile::from_bytes`]. Almost every mutation trips a checksum; see
/// [`svol_resealed`] for the structure behind them.
pub fn svol_reader(data: &[u8]) {
    check_svol(data);
}

/// Like [`svol_reader`], but first rewrites the file size and every checksum the bytes point at
/// ([`reseal`]), so mutations reach the field, layout and content checks.
pub fn svol_resealed(data: &[u8]) {
    let mut bytes = data.to_vec();
    reseal(&mut bytes);
    check_svol(&bytes);
}

/// Bytes to [`parse_obj`].
pub fn obj_intake(data: &[u8]) {
    check_mesh(parse_obj(data, "fuzz.obj"));
}

/// Bytes to [`parse_gltf`] with no base directory (external buffers are refused).
pub fn gltf_intake(data: &[u8]) {
    check_mesh(parse_gltf(data, None, "fuzz.glb"));
}

/// Lossy UTF-8 of the bytes to [`parse_off`].
pub fn off_intake(data: &[u8]) {
    check_mesh(parse_off(&String::from_utf8_lossy(data), "fuzz.off"));
}

fn check_mesh(result: Result<Mesh, shadow_volume::MeshError>) {
    let mesh = match result {
        Ok(mesh) => mesh,
        Err(e) => {
            let _ = e.to_string();
            let _ = e.kind().to_string();
            return;
        }
    };
    let positions = mesh.positions();
    assert!(!positions.is_empty() && !mesh.triangles().is_empty(), "accepted an empty mesh");
    assert!(positions.iter().all(|p| p.is_finite()), "accepted a non-finite position");
    assert!(
        mesh.triangles().iter().flatten().all(|&i| (i as usize) < positions.len()),
        "accepted an out-of-range index"
    );
    let b = mesh.bounds();
    assert!(positions.iter().all(|p| p.cmpge(b.min).all() && p.cmple(b.max).all()), "bounds miss a vertex");
}

/// Loads `bytes`; if accepted, checks every view and that writing the entries back gives a file
/// that loads to the same volumes.
fn check_svol(bytes: &[u8]) {
    let file = match SvolFile::from_bytes(bytes) {
        Ok(file) => file,
        Err(e) => {
            let _ = e.to_string();
            let _ = (e.offset(), e.entry());
            return;
        }
    };
    assert_eq!(file.as_bytes(), bytes);
    let mut volumes = Vec::with_capacity(file.len());
    for entry in file.entries() {
        let vertices = entry.vertices();
        assert!(vertices.iter().flatten().all(|c| c.is_finite()), "accepted a non-finite vertex");
        assert!(entry.indices().iter().all(|&i| (i as usize) < vertices.len()), "accepted an index out of range");
        assert_eq!(entry.ranges().total_indices(), entry.indices().len());
        let copy = entry.to_volume_buffers();
        let rebuilt = VolumeBuffers::from_parts(copy.vertices().to_vec(), copy.indices().to_vec(), copy.ranges());
        assert_eq!(rebuilt.as_ref(), Ok(&copy), "a loaded volume fails VolumeBuffers::from_parts");
        if let Some(b) = entry.bounds() {
            assert!(b.min.is_finite() && b.max.is_finite() && b.min.cmple(b.max).all());
        }
        assert!(entry.check_fresh(entry.mesh_hash(), &entry.light()).is_ok());
        assert!(file.find(entry.mesh_hash(), &entry.light()).is_some_and(|e| e.index() <= entry.index()));
        volumes.push(copy);
    }
    assert!(file.entry(file.len()).is_none());
    let _ = file.describe().to_string();

    // Whatever the reader accepts, the writer must accept and the reader must load back.
    let entries: Vec<EntryToWrite<'_>> = file
        .entries()
        .zip(&volumes)
        .map(|(e, volume)| EntryToWrite { mesh_hash: e.mesh_hash(), light: e.light(), options: e.options(), volume })
        .collect();
    let mut written = Vec::new();
    write_svol(&mut written, &entries).expect("the writer refuses a volume the reader accepted");
    let again = SvolFile::from_bytes(&written).expect("a rewritten file does not load");
    assert_eq!(again.len(), file.len());
    for (a, b) in file.entries().zip(again.entries()) {
        assert_eq!(a.vertices(), b.vertices());
        assert_eq!(a.indices(), b.indices());
        assert_eq!(a.ranges(), b.ranges());
        assert_eq!(a.options(), b.options());
        assert_eq!(a.mesh_hash(), b.mesh_hash());
        assert!(b.check_fresh(a.mesh_hash(), &a.light()).is_ok(), "the light changed on a round trip");
    }
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

fn put_u64(b: &mut [u8], at: usize, value: u64) {
    if let Some(slot) = b.get_mut(at..at + 8) {
        slot.copy_from_slice(&value.to_le_bytes());
    }
}

/// Makes the integrity fields of a `.svol` image agree with its bytes, so that only the
/// structural checks can refuse it: each section checksum whose section lies inside the bytes,
/// the file size, the table checksum (over the records present), the header checksum and the
/// provenance block's checksum.
/// Inputs shorter than a header are left alone.
pub fn reseal(bytes: &mut [u8]) {
    const HEADER: usize = 64;
    const RECORD: usize = 128;
    if bytes.len() < HEADER {
        return;
    }
    let count = u32::from_le_bytes(bytes[28..32].try_into().unwrap()) as usize;
    let table_end = count.saturating_mul(RECORD).saturating_add(HEADER).min(bytes.len());
    let records = (table_end - HEADER) / RECORD;
    for k in 0..records {
        let base = HEADER + k * RECORD;
        for at in [base + 80, base + 104] {
            let (Some(start), Some(len)) = (u64_at(bytes, at), u64_at(bytes, at + 8)) else { continue };
            let end = start.checked_add(len).filter(|&end| end <= bytes.len() as u64);
            if let Some(end) = end {
                let sum = xxh3_64(&bytes[start as usize..end as usize]);
                put_u64(bytes, at + 16, sum);
            }
        }
    }
    let len = bytes.len() as u64;
    put_u64(bytes, 40, len);
    let table = xxh3_64(&bytes[HEADER..table_end]);
    put_u64(bytes, 48, table);
    let header = xxh3_64(&bytes[..56]);
    put_u64(bytes, 56, header);
    // The provenance block (format 4) follows the whole table, with its own checksum.
    if records == count && bytes.len() >= table_end + 64 {
        let sum = xxh3_64(&bytes[table_end..table_end + 56]);
        put_u64(bytes, table_end + 56, sum);
    }
}

/// Seed inputs for every target, named `(target, file name, bytes)`. `fixtures` is the crate's
/// `fixtures/` directory.
pub fn seeds(fixtures: &Path) -> Vec<(&'static str, String, Vec<u8>)> {
    let read = |name: &str| std::fs::read(fixtures.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    let mut out = Vec::new();
    let mut add = |target: &'static str, name: &str, bytes: Vec<u8>| out.push((target, name.to_string(), bytes));

    for (name, bytes) in svol_seeds() {
        add("svol_reader", &name, bytes.clone());
        add("svol_resealed", &name, bytes);
    }

    let bunny = read("bunny.obj");
    add("obj_intake", "bunny_head.obj", obj_head(&bunny, 40));
    add("obj_intake", "cube.obj", CUBE_OBJ.as_bytes().to_vec());
    add("obj_intake", "bunny.obj", bunny);

    let glb = read("hierarchy.glb");
    add("gltf_intake", "hierarchy.glb", glb);
    let gltf = String::from_utf8(read("hierarchy.gltf")).expect("hierarchy.gltf is UTF-8");
    let bin = read("hierarchy.bin");
    let embedded =
        gltf.replace("\"hierarchy.bin\"", &format!("\"data:application/octet-stream;base64,{}\"", base64(&bin)));
    add("gltf_intake", "hierarchy_embedded.gltf", embedded.into_bytes());
    add("gltf_intake", "hierarchy.gltf", gltf.into_bytes());
    add("gltf_intake", "bomb_primitives.gltf", gltf_bomb(100, 1, 16 * 1024));
    add("gltf_intake", "bomb_nodes.gltf", gltf_bomb(1, 300, 16 * 1024));

    let elephant = read("elephant.off");
    add("off_intake", "tetra.off", TETRA_OFF.as_bytes().to_vec());
    add("off_intake", "elephant_head.off", off_head(&elephant, 40));
    add("off_intake", "elephant.off", elephant);
    out
}

/// The glTF decompression bomb of issue 8: one accessor without a buffer view (zeros and a
/// 1-element `sparse` block) claiming as many vertices as `size` bytes can describe, used by
/// `primitives` primitives of one mesh that `nodes` nodes instance, padded with spaces to
/// `size` bytes. Before the budget was checked ahead of decoding, 1000 primitives in 120 KB made
/// `inspect` reach 1.9 GB; it must now be refused with `MeshError::OverBudget` at once.
pub fn gltf_bomb(primitives: usize, nodes: usize, size: usize) -> Vec<u8> {
    let count = size / 12 / 3 * 3;
    // Sparse index 0 (u8) and the value (0, 1, 0), 16 bytes in base64.
    let data = "AAAAAAAAAAAAAIA/AAAAAA==";
    let prims = vec![r#"{"attributes":{"POSITION":0}}"#; primitives].join(",");
    let node_list: Vec<String> = (0..nodes).map(|i| i.to_string()).collect();
    let mut json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[{}]}}],"nodes":[{}],"meshes":[{{"primitives":[{prims}]}}],"accessors":[{{"componentType":5126,"count":{count},"type":"VEC3","min":[0,0,0],"max":[0,1,0],"sparse":{{"count":1,"indices":{{"bufferView":0,"componentType":5121}},"values":{{"bufferView":1}}}}}}],"bufferViews":[{{"buffer":0,"byteLength":1}},{{"buffer":0,"byteOffset":4,"byteLength":12}}],"buffers":[{{"byteLength":16,"uri":"data:application/octet-stream;base64,{data}"}}]}}"#,
        node_list.join(","),
        vec![r#"{"mesh":0}"#; nodes].join(","),
    );
    let padding = size.saturating_sub(json.len());
    json.extend(std::iter::repeat_n(' ', padding));
    json.into_bytes()
}

/// Small valid `.svol` files: one entry, several entries with caps and ranges, and none.
pub fn svol_seeds() -> Vec<(String, Vec<u8>)> {
    use glam::Vec3;
    use shadow_volume::Light;
    use shadow_volume::bake::svol::{BakeOptions, Caps, CastingRule, Extrusion};
    use shadow_volume::volume::VolumeRanges;

    let fan = |n: u32, caps: bool| {
        let vertices: Vec<[f32; 4]> = (0..n + 2)
            .map(|i| {
                let t = i as f32 * 0.5;
                [t.sin(), t.cos(), -t, if i % 3 == 2 { 0.0 } else { 1.0 }]
            })
            .collect();
        let mut indices: Vec<u32> = (0..n).flat_map(|i| [0, i + 1, i + 2]).collect();
        let cap = if caps { 3 } else { 0 };
        if caps {
            indices.extend([2, 1, 0, 0, 1, n + 1]);
        }
        let ranges = VolumeRanges { side_indices: 3 * n, far_cap_indices: cap, near_cap_indices: cap };
        VolumeBuffers::from_parts(vertices, indices, ranges).expect("a valid fan")
    };
    let point = Light::point(Vec3::new(0.0, 5.0, 0.0)).unwrap();
    let ranged = Light::point(Vec3::new(1.0, 2.0, 3.0)).unwrap().with_range(9.0).unwrap();
    let sun = Light::directional(Vec3::new(0.3, -1.0, 0.2)).unwrap();
    let small = fan(1, false);
    let capped = fan(3, true);
    let empty = VolumeBuffers::new();
    let zpass = BakeOptions { caps: Caps::ZPass, casting: CastingRule::LitFaces, extrusion: Extrusion::Infinite };
    let to_range = BakeOptions { caps: Caps::ZFail, casting: CastingRule::TwoSided, extrusion: Extrusion::ToRange };
    let entry = |mesh_hash, light, options, volume| EntryToWrite { mesh_hash, light, options, volume };
    let files: Vec<(&str, Vec<EntryToWrite<'_>>)> = vec![
        ("one.svol", vec![entry(42, point, zpass, &small)]),
        (
            "three.svol",
            vec![
                entry(1, point, BakeOptions::default(), &capped),
                entry(2, ranged, to_range, &small),
                entry(3, sun, zpass, &empty),
            ],
        ),
        ("empty.svol", vec![]),
    ];
    files
        .into_iter()
        .map(|(name, entries)| {
            let mut bytes = Vec::new();
            write_svol(&mut bytes, &entries).expect("seed bakes are valid");
            (name.to_string(), bytes)
        })
        .collect()
}

const CUBE_OBJ: &str = "# a unit cube, quads, groups and negative indices
o Cube
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 0 1
v 1 0 1
v 1 1 1
v 0 1 1
vt 0 0
vn 0 0 1
g bottom
f 1 4 3 2
f 5/1 6/1 7/1 8/1
f -8//1 -7//1 -3//1 -4//1
g sides
f 2 3 7 6
f 3 4 8 7
f 4 1 5 8
l 1 2
p 3
";

const TETRA_OFF: &str = "OFF
# a tetrahedron, one quad-free face list
4 4 6
0 0 0
1 0 0
0 1 0
0 0 1
3 0 2 1
3 0 1 3
3 0 3 2
3 1 2 3
";

/// The first `faces` faces of an OBJ (`f` lines with plain positive indices) as a small OBJ of
/// just the vertices they use, renumbered.
fn obj_head(text: &[u8], faces: usize) -> Vec<u8> {
    let text = String::from_utf8_lossy(text);
    let vertices: Vec<&str> = text.lines().filter(|l| l.starts_with("v ")).collect();
    let faces: Vec<Vec<usize>> = text
        .lines()
        .filter_map(|l| l.strip_prefix("f "))
        .map(|f| f.split_whitespace().map(|i| i.split('/').next().unwrap_or("").parse::<usize>()).collect())
        .filter_map(|f: Vec<Result<usize, _>>| f.into_iter().map(|i| i.ok().filter(|&i| i >= 1)).collect())
        .take(faces)
        .collect();
    let (used, faces) = renumber(&faces);
    let mut out = String::from("# the first faces of the bunny\n");
    for v in used {
        out += vertices.get(v - 1).copied().unwrap_or("v 0 0 0");
        out += "\n";
    }
    for f in faces {
        let f: Vec<String> = f.iter().map(|i| (i + 1).to_string()).collect();
        out += &format!("f {}\n", f.join(" "));
    }
    out.into_bytes()
}

/// The first `faces` faces of an OFF file as a small OFF of just the vertices they use.
fn off_head(text: &[u8], faces: usize) -> Vec<u8> {
    let text = String::from_utf8_lossy(text);
    let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#'));
    let _magic = lines.next();
    let counts: Vec<usize> = lines.next().unwrap_or("").split_whitespace().filter_map(|w| w.parse().ok()).collect();
    let total = counts.first().copied().unwrap_or(0);
    let all: Vec<&str> = lines.collect();
    let (vertices, rest) = all.split_at(total.min(all.len()));
    let faces: Vec<Vec<usize>> = rest
        .iter()
        .filter_map(|f| f.split_whitespace().skip(1).map(|i| i.parse().ok()).collect())
        .take(faces)
        .collect();
    let (used, faces) = renumber(&faces);
    let mut out = format!("OFF\n{} {} 0\n", used.len(), faces.len());
    for v in used {
        out += vertices.get(v).copied().unwrap_or("0 0 0");
        out += "\n";
    }
    for f in faces {
        let f: Vec<String> = f.iter().map(usize::to_string).collect();
        out += &format!("{} {}\n", f.len(), f.join(" "));
    }
    out.into_bytes()
}

/// The distinct vertices `faces` use (in first-use order) and the faces renumbered to 0-based
/// positions in that list.
fn renumber(faces: &[Vec<usize>]) -> (Vec<usize>, Vec<Vec<usize>>) {
    let mut used: Vec<usize> = Vec::new();
    let faces = faces
        .iter()
        .map(|f| {
            f.iter()
                .map(|&v| match used.iter().position(|&u| u == v) {
                    Some(k) => k,
                    None => {
                        used.push(v);
                        used.len() - 1
                    }
                })
                .collect()
        })
        .collect();
    (used, faces)
}

fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for chunk in bytes.chunks(3) {
        let b = [chunk[0], *chunk.get(1).unwrap_or(&0), *chunk.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ALPHABET[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}
