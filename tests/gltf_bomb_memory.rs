//! The glTF bomb costs no memory: the budget refuses it before anything is decoded. Its own
//! test binary, with one test, so no other test's allocations move the process's peak RSS.
#![cfg(all(target_os = "linux", feature = "bake", feature = "obj", feature = "gltf"))]

#[allow(dead_code)]
#[path = "../fuzz/src/lib.rs"]
mod checks;

/// The process's peak resident set (`VmHWM`) in bytes.
fn peak_rss() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).expect("VmHWM in /proc/self/status");
    line.split_whitespace().nth(1).unwrap().parse::<u64>().unwrap() * 1024
}

#[test]
fn a_120_kb_bomb_is_refused_within_a_few_megabytes() {
    let bomb = checks::gltf_bomb(1000, 1, 120_000);
    // Writing 5 resets the peak to the current resident set (Linux 4.0 and later).
    let reset = std::fs::write("/proc/self/clear_refs", "5").is_ok();
    let before = peak_rss();
    let result = shadow_volume::mesh::gltf::parse_gltf(&bomb, None, "bomb.gltf");
    let grown = peak_rss().saturating_sub(before);
    // The file describes 10M vertices (460 MB resident before the fix); a few MB of JSON
    // structures are all the refusal may cost.
    assert!(grown < 32 << 20, "peak RSS grew by {grown} bytes (peak reset: {reset})");
    let err = result.unwrap_err();
    assert!(matches!(err.kind(), shadow_volume::MeshError::OverBudget { .. }), "{err}");
}
