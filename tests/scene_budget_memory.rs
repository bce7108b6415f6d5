//! A scene over the triangle budget costs little memory: it is refused from a light read of its
//! JSON, before the full document (hundreds of bytes per node) is built. Its own test binary,
//! with one test, so no other test's allocations move the process's peak RSS.
#![cfg(all(target_os = "linux", feature = "gltf"))]

use std::fmt::Write;

use shadow_volume::mesh::MeshError;
use shadow_volume::mesh::gltf::parse_gltf_scene;

/// The process's peak resident set (`VmHWM`) in bytes.
fn peak_rss() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).expect("VmHWM in /proc/self/status");
    line.split_whitespace().nth(1).unwrap().parse::<u64>().unwrap() * 1024
}

/// glTF JSON of `count` nodes placing one 192-triangle mesh (its accessors claim the
/// triangles; no buffer is ever read), and a light: written as text, to keep the test small.
fn crowd(count: usize) -> String {
    let mut json = String::from(
        r#"{"asset":{"version":"2.0"},"extensionsUsed":["KHR_lights_punctual"],
"extensions":{"KHR_lights_punctual":{"lights":[{"type":"directional"}]}},
"buffers":[{"byteLength":3840}],
"bufferViews":[{"buffer":0,"byteLength":1536},{"buffer":0,"byteOffset":1536,"byteLength":2304}],
"accessors":[{"bufferView":0,"componentType":5126,"count":128,"type":"VEC3","min":[0,0,0],"max":[1,1,1]},
{"bufferView":1,"componentType":5125,"count":576,"type":"SCALAR"}],
"meshes":[{"primitives":[{"attributes":{"POSITION":0},"indices":1}]}],"nodes":["#,
    );
    for i in 0..count {
        write!(json, r#"{{"mesh":0,"translation":[{},1,{}]}},"#, i % 500, i / 500).unwrap();
    }
    json.push_str(r#"{"extensions":{"KHR_lights_punctual":{"light":0}}}],"scenes":[{"nodes":["#);
    for i in 0..=count {
        write!(json, "{i}{}", if i < count { "," } else { "" }).unwrap();
    }
    json.push_str("]}],\"scene\":0}");
    json
}

#[test]
fn two_hundred_thousand_instances_are_refused_within_a_few_megabytes() {
    let json = crowd(200_000);
    // Writing 5 resets the peak to the current resident set (Linux 4.0 and later).
    let reset = std::fs::write("/proc/self/clear_refs", "5").is_ok();
    let before = peak_rss();
    let start = std::time::Instant::now();
    let result = parse_gltf_scene(json.as_bytes(), None, "crowd.gltf");
    let (elapsed, grown) = (start.elapsed(), peak_rss().saturating_sub(before));
    let error = result.unwrap_err();
    assert!(
        matches!(error, MeshError::SceneOverBudget { instances: 200_000, triangles: 38_400_000, lights: 1, .. }),
        "{error}"
    );
    // Read in full, the document of 200,000 nodes grew the peak by 84 MB; the light read, 13 MB.
    assert!(grown < 24 << 20, "peak RSS grew by {grown} bytes (peak reset: {reset}) for {} bytes of JSON", json.len());
    // Against a hang only; the memory bound above is the test.
    assert!(elapsed < std::time::Duration::from_secs(10), "{elapsed:?}");
}
