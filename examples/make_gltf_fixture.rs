//! Writes `fixtures/hierarchy.gltf` (+ `hierarchy.bin`) and `fixtures/hierarchy.glb`: a small
//! node hierarchy whose world-space triangles are worked out by hand in `tests/intake.rs`.
//!
//! Run from the crate root: `cargo run --example make_gltf_fixture`. Only std is used, so the
//! bytes are easy to audit: every buffer view, accessor and node is listed below.

use std::fs;
use std::path::Path;

fn push_f32s(buf: &mut Vec<u8>, values: &[f32]) {
    for v in values {
        buf.extend_from_slice(&v.to_le_bytes());
    }
}

fn pad4(buf: &mut Vec<u8>, byte: u8) {
    while !buf.len().is_multiple_of(4) {
        buf.push(byte);
    }
}

fn main() -> std::io::Result<()> {
    let mut bin = Vec::new();
    // bufferView 0 (offset 0, 36 bytes): mesh 1's triangle a=(0,0,0) b=(1,0,0) c=(0,1,0).
    push_f32s(&mut bin, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    // bufferView 1 (offset 36, 3 bytes): its u8 indices.
    bin.extend_from_slice(&[0, 1, 2]);
    pad4(&mut bin, 0);
    // bufferView 2 (offset 40, 36 bytes): mesh 0 primitive 0, the triangle (0,0,1) (1,0,1) (0,1,1).
    push_f32s(&mut bin, &[0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0]);
    // bufferView 3 (offset 76, 6 bytes): its u16 indices.
    for i in [0u16, 1, 2] {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    pad4(&mut bin, 0);
    // bufferView 4 (offset 84, 72 bytes, stride 24): mesh 0 primitive 1, not indexed, position
    // interleaved with a normal: (0,0,0) (1,0,0) (0,0,1), normals (0,-1,0).
    for p in [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]] {
        push_f32s(&mut bin, &p);
        push_f32s(&mut bin, &[0.0, -1.0, 0.0]);
    }
    assert_eq!(bin.len(), 156);

    let json = |buffer: &str| {
        format!(
            r#"{{
  "asset": {{"version": "2.0", "generator": "shadow-volume examples/make_gltf_fixture.rs"}},
  "scene": 0,
  "scenes": [{{"nodes": [0, 3]}}, {{"nodes": [4]}}],
  "nodes": [
    {{"name": "parent", "mesh": 1, "children": [1, 2], "translation": [10, 0, 0],
      "rotation": [0, 0, 0.70710677, 0.70710677], "scale": [2, 2, 2]}},
    {{"name": "child", "mesh": 0, "translation": [1, 0, 0], "scale": [1, 1, 3]}},
    {{"name": "mirror", "mesh": 1, "scale": [-1, 1, 1]}},
    {{"name": "matrix", "mesh": 1, "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, -5, 1]}},
    {{"name": "other scene", "mesh": 1, "translation": [100, 100, 100]}}
  ],
  "meshes": [
    {{"name": "two primitives", "primitives": [
      {{"attributes": {{"POSITION": 2}}, "indices": 3, "mode": 4}},
      {{"attributes": {{"POSITION": 4}}}}
    ]}},
    {{"name": "triangle", "primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1}}]}}
  ],
  "accessors": [
    {{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}},
    {{"bufferView": 1, "componentType": 5121, "count": 3, "type": "SCALAR"}},
    {{"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 1], "max": [1, 1, 1]}},
    {{"bufferView": 3, "componentType": 5123, "count": 3, "type": "SCALAR"}},
    {{"bufferView": 4, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 0, 1]}}
  ],
  "bufferViews": [
    {{"buffer": 0, "byteOffset": 0, "byteLength": 36}},
    {{"buffer": 0, "byteOffset": 36, "byteLength": 3}},
    {{"buffer": 0, "byteOffset": 40, "byteLength": 36}},
    {{"buffer": 0, "byteOffset": 76, "byteLength": 6}},
    {{"buffer": 0, "byteOffset": 84, "byteLength": 72, "byteStride": 24}}
  ],
  "buffers": [{buffer}]
}}
"#
        )
    };

    let dir = Path::new("fixtures");
    fs::create_dir_all(dir)?;
    fs::write(dir.join("hierarchy.bin"), &bin)?;
    fs::write(dir.join("hierarchy.gltf"), json(r#"{"byteLength": 156, "uri": "hierarchy.bin"}"#))?;

    // GLB: 12-byte header, JSON chunk padded with spaces, BIN chunk padded with zeros.
    let mut json_chunk = json(r#"{"byteLength": 156}"#).into_bytes();
    pad4(&mut json_chunk, b' ');
    let mut bin_chunk = bin.clone();
    pad4(&mut bin_chunk, 0);
    let total = 12 + 8 + json_chunk.len() + 8 + bin_chunk.len();
    let mut glb = Vec::with_capacity(total);
    glb.extend_from_slice(b"glTF");
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&(total as u32).to_le_bytes());
    glb.extend_from_slice(&(json_chunk.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"JSON");
    glb.extend_from_slice(&json_chunk);
    glb.extend_from_slice(&(bin_chunk.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"BIN\0");
    glb.extend_from_slice(&bin_chunk);
    assert_eq!(glb.len(), total);
    fs::write(dir.join("hierarchy.glb"), &glb)?;
    println!("wrote fixtures/hierarchy.gltf, hierarchy.bin and hierarchy.glb ({} bytes)", glb.len());
    Ok(())
}
