//! glTF scenes read as scenes: meshes once, instances, `KHR_lights_punctual` lights and cameras.
#![cfg(feature = "gltf")]

use std::collections::BTreeSet;
use std::path::PathBuf;

use glam::{Mat4, Vec3};
use shadow_volume::mesh::MeshError;
use shadow_volume::mesh::gltf::{
    GltfLightKind, GltfProjection, GltfScene, load_gltf, load_gltf_scene, parse_gltf_scene,
};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures").join(name)
}

/// One triangle (0,0,0) (1,0,0) (0,1,0) as a data URI, and `extra` spliced into the top level.
fn scene_json(nodes: &str, extra: &str) -> String {
    format!(
        r#"{{
  "asset": {{"version": "2.0"}},
  "buffers": [{{"byteLength": 36,
    "uri": "data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA"}}],
  "bufferViews": [{{"buffer": 0, "byteLength": 36}}],
  "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
    "min": [0, 0, 0], "max": [1, 1, 0]}}],
  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}}}]}}],
  "nodes": [{nodes}]{extra}
}}"#
    )
}

const LIGHTS: &str = r#",
  "extensionsUsed": ["KHR_lights_punctual"],
  "extensions": {"KHR_lights_punctual": {"lights": [
    {"type": "point", "range": 5, "intensity": 2, "color": [1, 0.5, 0.25]},
    {"type": "spot", "spot": {"innerConeAngle": 0.1, "outerConeAngle": 0.4}},
    {"type": "directional"}]}}"#;

fn parse(json: &str) -> Result<GltfScene, MeshError> {
    parse_gltf_scene(json.as_bytes(), None, "scene.gltf")
}

fn light_node(light: usize, transform: &str) -> String {
    format!(r#"{{{transform} "extensions": {{"KHR_lights_punctual": {{"light": {light}}}}}}}"#)
}

/// The scene's instances, flattened by hand, give the triangles (by position) that the flat
/// intake gives.
#[test]
fn instances_flatten_to_what_the_flat_intake_reads() {
    for name in ["hierarchy.gltf", "hierarchy.glb"] {
        let scene = load_gltf_scene(fixture(name)).unwrap();
        let flat = load_gltf(fixture(name)).unwrap();
        assert!(scene.meshes.len() < scene.instances.len(), "{name}: the fixture shares a mesh between nodes");
        let key = |t: [Vec3; 3]| t.map(|p| p.to_array().map(f32::to_bits));
        let mut by_hand = BTreeSet::new();
        for inst in &scene.instances {
            let mesh = &scene.meshes[inst.mesh].mesh;
            let mirror = inst.world.determinant() < 0.0;
            for t in mesh.triangles() {
                let [a, b, c] = t.map(|i| inst.world.transform_point3(mesh.positions()[i as usize]));
                by_hand.insert(key(if mirror { [a, c, b] } else { [a, b, c] }));
            }
        }
        let read: BTreeSet<_> = flat.triangles().iter().map(|t| key(t.map(|i| flat.positions()[i as usize]))).collect();
        assert_eq!(by_hand, read, "{name}");
    }
}

#[test]
fn lights_take_position_and_direction_from_their_nodes() {
    // A parent turned 90° about +Y (−Z goes to −X) and scaled by 3, moved to (1, 2, 3).
    let parent = r#"{"children": [1, 2, 3], "translation": [1, 2, 3], "scale": [3, 3, 3],
        "rotation": [0, 0.70710677, 0, 0.70710677]}"#;
    let nodes = format!(
        "{parent}, {}, {}, {}",
        light_node(0, r#""translation": [0, 0, -1],"#),
        light_node(1, ""),
        light_node(2, r#""rotation": [-0.70710677, 0, 0, 0.70710677],"#)
    );
    let scene = parse(&scene_json(&nodes, &format!(r#"{LIGHTS}, "scenes": [{{"nodes": [0]}}], "scene": 0"#))).unwrap();
    assert_eq!(scene.lights.len(), 3);
    let [point, spot, sun] = [0, 1, 2].map(|i| scene.lights[i]);
    let near = |a: Vec3, b: Vec3| (a - b).length() < 1e-5;
    // Local (0, 0, −1) → scaled (0, 0, −3) → turned (−3, 0, 0) → moved (−2, 2, 3).
    assert!(near(point.position, Vec3::new(-2.0, 2.0, 3.0)), "{:?}", point.position);
    assert_eq!(point.kind, GltfLightKind::Point);
    assert_eq!((point.range, point.intensity, point.color), (Some(5.0), 2.0, Vec3::new(1.0, 0.5, 0.25)));
    assert!(near(spot.direction, Vec3::NEG_X), "unit length despite the scale: {:?}", spot.direction);
    assert_eq!(spot.kind, GltfLightKind::Spot { inner_cone_angle: 0.1, outer_cone_angle: 0.4 });
    assert_eq!(spot.range, None);
    // Turned −90° about X, the sun's −Z points down; the parent's turn keeps it down.
    assert!(near(sun.direction, Vec3::NEG_Y), "{:?}", sun.direction);
    assert_eq!(sun.kind, GltfLightKind::Directional);
}

#[test]
fn cameras_keep_their_projection_and_an_orthonormal_frame() {
    let cameras = r#", "cameras": [
        {"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1}},
        {"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1, "zfar": 50, "aspectRatio": 1.5}},
        {"type": "orthographic", "orthographic": {"xmag": 2, "ymag": 1, "znear": 0, "zfar": 10}}]"#;
    let nodes = r#"{"mesh": 0}, {"camera": 0, "translation": [0, 1, 5], "scale": [2, 2, 2]},
        {"camera": 1, "rotation": [0, 0.70710677, 0, 0.70710677]}, {"camera": 2}"#;
    let scene = parse(&scene_json(nodes, cameras)).unwrap();
    assert_eq!(scene.cameras.len(), 3);
    let [infinite, finite, ortho] = [0, 1, 2].map(|i| scene.cameras[i]);
    assert_eq!(
        infinite.projection,
        GltfProjection::Perspective { yfov: 0.8, znear: 0.1, zfar: None, aspect_ratio: None }
    );
    assert_eq!(infinite.eye, Vec3::new(0.0, 1.0, 5.0));
    assert_eq!((infinite.forward, infinite.up), (Vec3::NEG_Z, Vec3::Y));
    // The view undoes the node's transform but not its scale: the eye maps to the origin.
    assert!(infinite.view().transform_point3(infinite.eye).length() < 1e-6);
    assert!((infinite.view().transform_point3(Vec3::new(0.0, 1.0, 2.0)) - Vec3::new(0.0, 0.0, -3.0)).length() < 1e-5);
    assert!((finite.forward - Vec3::NEG_X).length() < 1e-6);
    assert_eq!(
        finite.projection,
        GltfProjection::Perspective { yfov: 0.8, znear: 0.1, zfar: Some(50.0), aspect_ratio: Some(1.5) }
    );
    assert_eq!(ortho.projection, GltfProjection::Orthographic { xmag: 2.0, ymag: 1.0, znear: 0.0, zfar: 10.0 });
}

fn malformed_message(result: Result<GltfScene, MeshError>) -> String {
    match result {
        Err(MeshError::Malformed { message, .. }) => message,
        other => panic!("expected a Malformed error, got {other:?}"),
    }
}

#[test]
fn bad_lights_and_cameras_are_malformed_not_panics() {
    let mesh = r#"{"mesh": 0}"#;
    // A node naming a light that does not exist (the gltf crate would panic on it).
    let dangling = format!("{mesh}, {}", light_node(7, ""));
    let message = malformed_message(parse(&scene_json(&dangling, LIGHTS)));
    assert!(message.contains("light"), "{message}");
    let no_lights = malformed_message(parse(&scene_json(&dangling, "")));
    assert!(no_lights.contains("light"), "{no_lights}");
    let lights = |json: &str| format!(r#", "extensions": {{"KHR_lights_punctual": {{"lights": [{json}]}}}}"#);
    let one = format!("{mesh}, {}", light_node(0, ""));
    for (light, needle) in [
        (r#"{"type": "point", "range": 0}"#, "range"),
        (r#"{"type": "point", "range": -1}"#, "range"),
        (r#"{"type": "spot", "spot": {"innerConeAngle": 0.5, "outerConeAngle": 0.4}}"#, "cone"),
        (r#"{"type": "spot", "spot": {"outerConeAngle": 2.0}}"#, "cone"),
    ] {
        let message = malformed_message(parse(&scene_json(&one, &lights(light))));
        assert!(message.contains(needle), "{light}: {message}");
    }
    // A light whose node's scale collapses its −Z has no direction.
    let flat = format!("{mesh}, {}", light_node(0, r#""scale": [1, 1, 0],"#));
    let message = malformed_message(parse(&scene_json(&flat, &lights(r#"{"type": "directional"}"#))));
    assert!(message.contains("direction"), "{message}");
    let camera = |c: &str| format!(r#", "cameras": [{{"type": "perspective", "perspective": {c}}}]"#);
    for c in
        [r#"{"yfov": 0.8, "znear": 0}"#, r#"{"yfov": 0, "znear": 0.1}"#, r#"{"yfov": 0.8, "znear": 1, "zfar": 0.5}"#]
    {
        let message = malformed_message(parse(&scene_json(r#"{"mesh": 0}, {"camera": 0}"#, &camera(c))));
        assert!(message.contains("camera 0"), "{c}: {message}");
    }
}

/// A mesh placed many times is decoded and kept once: the scene intake fits a budget that the
/// flat intake, which builds every instance, exceeds.
#[test]
fn instances_share_one_mesh_under_the_budget() {
    let (triangles, n) = (1000usize, 4000usize);
    let mut bin = Vec::new();
    for i in 0..triangles {
        for p in [[i as f32, 0.0, 0.0], [i as f32 + 1.0, 0.0, 0.0], [i as f32, 1.0, 0.0]] {
            p.iter().for_each(|c| bin.extend_from_slice(&c.to_le_bytes()));
        }
    }
    let nodes: Vec<String> = (0..n).map(|i| format!(r#"{{"mesh": 0, "translation": [0, {i}, 0]}}"#)).collect();
    let json = format!(
        r#"{{"asset": {{"version": "2.0"}},
  "buffers": [{{"byteLength": {len}, "uri": "strip.bin"}}],
  "bufferViews": [{{"buffer": 0, "byteLength": {len}}}],
  "accessors": [{{"bufferView": 0, "componentType": 5126, "count": {count}, "type": "VEC3",
    "min": [0, 0, 0], "max": [{triangles}, 1, 0]}}],
  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}}}]}}],
  "nodes": [{nodes}]}}"#,
        len = bin.len(),
        count = 3 * triangles,
        nodes = nodes.join(",")
    );
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("strip.bin"), &bin).unwrap();
    let path = dir.path().join("many.gltf");
    std::fs::write(&path, json).unwrap();
    let scene = load_gltf_scene(&path).unwrap();
    assert_eq!((scene.meshes.len(), scene.instances.len()), (1, n));
    assert_eq!(scene.meshes[0].mesh.triangles().len(), triangles);
    assert_eq!(scene.instances[n - 1].world, Mat4::from_translation(Vec3::new(0.0, (n - 1) as f32, 0.0)));
    let flat = load_gltf(&path);
    assert!(matches!(flat, Err(MeshError::OverBudget { .. })), "{flat:?}");
}

/// `count` nodes placing the one-triangle mesh, in a hierarchy: node 0 is the root and the
/// parent of every other node, and the last node also carries light 0.
fn crowd(count: usize) -> String {
    let children: Vec<String> = (1..count).map(|i| i.to_string()).collect();
    let mut nodes = vec![format!(r#"{{"mesh": 0, "children": [{}]}}"#, children.join(","))];
    for i in 1..count {
        let light = if i + 1 == count { r#", "extensions": {"KHR_lights_punctual": {"light": 0}}"# } else { "" };
        nodes.push(format!(r#"{{"mesh": 0, "translation": [{i}, 0, 0]{light}}}"#));
    }
    scene_json(&nodes.join(","), &format!(r#"{LIGHTS}, "scenes": [{{"nodes": [0]}}], "scene": 0"#))
}

#[test]
fn the_scene_budget_counts_every_instance_and_names_itself() {
    use shadow_volume::mesh::gltf::{MAX_SCENE_TRIANGLES, SceneBudget, parse_gltf_scene_within};
    let json = crowd(10);
    let within = |n: u64| {
        parse_gltf_scene_within(json.as_bytes(), None, "crowd.gltf", SceneBudget::with_max_instanced_triangles(n))
    };
    assert_eq!(within(10).unwrap().instances.len(), 10, "ten triangles fit a budget of ten");
    let error = within(9).unwrap_err();
    assert!(
        matches!(error, MeshError::SceneOverBudget { instances: 10, triangles: 10, lights: 1, budget: 9, .. }),
        "{error:?}"
    );
    let message = error.to_string();
    assert!(message.contains("crowd.gltf") && message.contains("scene budget of 9 instanced triangles"), "{message}");
    // The default budget, and the flat intake's own rule (which counts instances against the
    // file's size) are separate: a file small enough for both reads is read by both.
    assert_eq!(SceneBudget::default().max_instanced_triangles(), MAX_SCENE_TRIANGLES);
    assert_eq!(parse(&json).unwrap().instances.len(), 10);
    let unlimited = parse_gltf_scene_within(json.as_bytes(), None, "crowd.gltf", SceneBudget::UNLIMITED).unwrap();
    assert_eq!(unlimited.lights.len(), 1);
}

/// The budget's first, light read counts as the full read does (roots without a scene, strips),
/// and gives up where the full read has an error to report (a node reached twice).
#[test]
fn the_scene_budget_holds_however_the_nodes_are_laid_out() {
    use shadow_volume::mesh::gltf::{SceneBudget, parse_gltf_scene_within};
    let two = SceneBudget::with_max_instanced_triangles(2);
    // No scene: every node that is nobody's child is a root.
    let roots = scene_json(r#"{"mesh": 0}, {"mesh": 0}, {"mesh": 0, "children": [3]}, {"mesh": 0}"#, "");
    let error = parse_gltf_scene_within(roots.as_bytes(), None, "roots.gltf", two).unwrap_err();
    assert!(matches!(error, MeshError::SceneOverBudget { instances: 4, triangles: 4, lights: 0, .. }), "{error:?}");
    // A shared child: the full read's error, not a count.
    let shared = scene_json(
        r#"{"children": [2]}, {"children": [2]}, {"mesh": 0}"#,
        r#", "scenes": [{"nodes": [0, 1]}], "scene": 0"#,
    );
    let error = parse_gltf_scene_within(shared.as_bytes(), None, "shared.gltf", two).unwrap_err();
    assert!(error.to_string().contains("not a tree"), "{error}");
    // Strips count as the full read counts them: n - 2 triangles.
    let strip = scene_json(r#"{"mesh": 0}, {"mesh": 0}, {"mesh": 0}"#, "")
        .replace(r#""attributes": {"POSITION": 0}"#, r#""attributes": {"POSITION": 0}, "mode": 5"#);
    let error = parse_gltf_scene_within(strip.as_bytes(), None, "strip.gltf", two).unwrap_err();
    assert!(matches!(error, MeshError::SceneOverBudget { triangles: 3, .. }), "{error:?}");
}
