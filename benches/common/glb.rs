//! A glTF scene written as GLB bytes at bench time (no fixture on disk): meshes placed by
//! `matrix` nodes, `KHR_lights_punctual` lights and cameras, each on a node of its own.
#![allow(dead_code)]

use shadow_volume::glam::{Mat4, Vec3};
use shadow_volume::mesh::Mesh;

/// A node placing mesh `mesh` with `world`.
pub struct MeshNode {
    pub mesh: usize,
    pub world: Mat4,
}

/// A light or camera: its glTF JSON object and the node that places it.
pub struct Placed {
    pub json: String,
    pub world: Mat4,
}

/// The node transform of something at `eye` looking down its −Z at `target`, +Y towards `up`.
pub fn looking_at(eye: Vec3, target: Vec3, up: Vec3) -> Mat4 {
    shadow_volume::glam::camera::rh::view::look_at_mat4(eye, target, up).inverse()
}

fn matrix_json(m: &Mat4) -> String {
    let cols: Vec<String> = m.to_cols_array().iter().map(|c| format!("{c:?}")).collect();
    format!("[{}]", cols.join(","))
}

fn vec_json(v: Vec3) -> String {
    format!("[{:?},{:?},{:?}]", v.x, v.y, v.z)
}

/// The GLB: one buffer, the BIN chunk, with each mesh's positions (f32) and indices (u32).
pub fn glb(meshes: &[Mesh], nodes: &[MeshNode], lights: &[Placed], cameras: &[Placed]) -> Vec<u8> {
    let mut bin = Vec::new();
    let (mut views, mut accessors, mut gltf_meshes) = (Vec::new(), Vec::new(), Vec::new());
    for mesh in meshes {
        let start = bin.len();
        bin.extend(mesh.positions().iter().flat_map(|p| p.to_array()).flat_map(f32::to_le_bytes));
        views.push(format!(r#"{{"buffer":0,"byteOffset":{start},"byteLength":{}}}"#, bin.len() - start));
        let b = mesh.bounds();
        accessors.push(format!(
            r#"{{"bufferView":{},"componentType":5126,"count":{},"type":"VEC3","min":{},"max":{}}}"#,
            views.len() - 1,
            mesh.positions().len(),
            vec_json(b.min),
            vec_json(b.max)
        ));
        let start = bin.len();
        bin.extend(mesh.triangles().iter().flatten().flat_map(|i| i.to_le_bytes()));
        views.push(format!(r#"{{"buffer":0,"byteOffset":{start},"byteLength":{}}}"#, bin.len() - start));
        accessors.push(format!(
            r#"{{"bufferView":{},"componentType":5125,"count":{},"type":"SCALAR"}}"#,
            views.len() - 1,
            mesh.triangles().len() * 3
        ));
        gltf_meshes.push(format!(
            r#"{{"primitives":[{{"attributes":{{"POSITION":{}}},"indices":{}}}]}}"#,
            accessors.len() - 2,
            accessors.len() - 1
        ));
    }
    let mut node_json: Vec<String> =
        nodes.iter().map(|n| format!(r#"{{"mesh":{},"matrix":{}}}"#, n.mesh, matrix_json(&n.world))).collect();
    for (k, light) in lights.iter().enumerate() {
        node_json.push(format!(
            r#"{{"matrix":{},"extensions":{{"KHR_lights_punctual":{{"light":{k}}}}}}}"#,
            matrix_json(&light.world)
        ));
    }
    for (k, camera) in cameras.iter().enumerate() {
        node_json.push(format!(r#"{{"camera":{k},"matrix":{}}}"#, matrix_json(&camera.world)));
    }
    let roots: Vec<String> = (0..node_json.len()).map(|i| i.to_string()).collect();
    let join = |parts: &[String]| parts.join(",");
    let light_json: Vec<String> = lights.iter().map(|l| l.json.clone()).collect();
    let camera_json: Vec<String> = cameras.iter().map(|c| c.json.clone()).collect();
    let root = format!(
        r#"{{"asset":{{"version":"2.0"}},"extensionsUsed":["KHR_lights_punctual"],"extensions":{{"KHR_lights_punctual":{{"lights":[{}]}}}},"buffers":[{{"byteLength":{}}}],"bufferViews":[{}],"accessors":[{}],"meshes":[{}],"nodes":[{}],"cameras":[{}],"scenes":[{{"nodes":[{}]}}],"scene":0}}"#,
        join(&light_json),
        bin.len(),
        join(&views),
        join(&accessors),
        join(&gltf_meshes),
        join(&node_json),
        join(&camera_json),
        join(&roots)
    );
    // The gltf crate frames the chunks (header, JSON padded with spaces, BIN with zeros).
    let header = gltf::binary::Header { magic: *b"glTF", version: 2, length: 0 };
    let file = gltf::binary::Glb { header, json: root.into_bytes().into(), bin: Some(bin.into()) };
    file.to_vec().expect("writes to memory")
}
