//! A first, light read of a glTF file's JSON for the scene budget: only what counts the
//! triangles the default scene places (nodes' meshes and children, primitives' accessors and
//! modes, accessor counts, light nodes), so that an over-budget scene is refused before the full
//! document, which costs a few hundred bytes per node, is built.

use serde::Deserialize;

#[derive(Deserialize)]
struct Outline {
    scene: Option<usize>,
    #[serde(default)]
    scenes: Vec<OutlineScene>,
    #[serde(default)]
    nodes: Vec<OutlineNode>,
    #[serde(default)]
    meshes: Vec<OutlineMesh>,
    #[serde(default)]
    accessors: Vec<OutlineAccessor>,
}

#[derive(Deserialize)]
struct OutlineScene {
    #[serde(default)]
    nodes: Vec<usize>,
}

#[derive(Deserialize)]
struct OutlineNode {
    mesh: Option<usize>,
    #[serde(default)]
    children: Vec<usize>,
    #[serde(default)]
    extensions: Option<NodeExtensions>,
}

#[derive(Deserialize)]
struct NodeExtensions {
    #[serde(rename = "KHR_lights_punctual")]
    light: Option<serde::de::IgnoredAny>,
}

#[derive(Deserialize)]
struct OutlineMesh {
    #[serde(default)]
    primitives: Vec<OutlinePrimitive>,
}

#[derive(Deserialize)]
struct OutlinePrimitive {
    attributes: OutlineAttributes,
    indices: Option<usize>,
    mode: Option<u32>,
}

#[derive(Deserialize)]
struct OutlineAttributes {
    #[serde(rename = "POSITION")]
    position: Option<usize>,
}

#[derive(Deserialize)]
struct OutlineAccessor {
    count: u64,
}

/// What the scenes [`super::collect_nodes`] reads place.
pub(super) struct Placed {
    /// Nodes placing a mesh.
    pub(super) instances: usize,
    /// Their meshes' triangles, a mesh counted once per node placing it.
    pub(super) triangles: u64,
    /// Nodes carrying a `KHR_lights_punctual` light.
    pub(super) lights: usize,
}

/// Counts what the file's scenes place, as the full read would; `None` for anything the full
/// read refuses (bad JSON, an index out of range, a node reached twice), which it then reports.
pub(super) fn placed(json: &[u8]) -> Option<Placed> {
    let outline: Outline = gltf::json::deserialize::from_slice(json).ok()?;
    let triangles_of = |mesh: &OutlineMesh| -> Option<u64> {
        let mut total = 0u64;
        for prim in &mesh.primitives {
            let corners = match prim.indices {
                Some(a) => outline.accessors.get(a)?.count,
                None => outline.accessors.get(prim.attributes.position?)?.count,
            };
            total = total.saturating_add(match prim.mode.unwrap_or(4) {
                4 => corners / 3,
                5 | 6 => corners.saturating_sub(2),
                _ => 0, // refused by the full read
            });
        }
        Some(total)
    };
    let mesh_triangles: Vec<u64> = outline.meshes.iter().map(triangles_of).collect::<Option<_>>()?;
    // The same roots as the full read: the default scene, else every scene, else every node that
    // is nobody's child.
    let roots: Vec<Vec<usize>> = match outline.scene {
        Some(s) => vec![outline.scenes.get(s)?.nodes.clone()],
        None if !outline.scenes.is_empty() => outline.scenes.iter().map(|s| s.nodes.clone()).collect(),
        None => {
            let mut is_child = vec![false; outline.nodes.len()];
            for &c in outline.nodes.iter().flat_map(|n| &n.children) {
                *is_child.get_mut(c)? = true;
            }
            vec![(0..outline.nodes.len()).filter(|&n| !is_child[n]).collect()]
        }
    };
    let mut placed = Placed { instances: 0, triangles: 0, lights: 0 };
    for roots in roots {
        let mut seen = vec![false; outline.nodes.len()];
        let mut stack = roots;
        while let Some(index) = stack.pop() {
            if std::mem::replace(seen.get_mut(index)?, true) {
                return None;
            }
            let node = &outline.nodes[index];
            if let Some(mesh) = node.mesh {
                placed.instances += 1;
                placed.triangles = placed.triangles.saturating_add(*mesh_triangles.get(mesh)?);
            }
            if node.extensions.as_ref().is_some_and(|e| e.light.is_some()) {
                placed.lights += 1;
            }
            stack.extend_from_slice(&node.children);
        }
    }
    Some(placed)
}
