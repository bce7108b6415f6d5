//! The `shadow-volume-wgpu` binary (issue 19 item 1): its help lists every file it writes, and a
//! successful run prints no driver noise as errors, writing exactly the files the help lists.
//!
//! Without an adapter the run is skipped with a notice on a developer's machine, but FAILS under
//! CI (`CI` set): run `bash .ci/install-vulkan` first.

use std::process::{Command, Stdio};

const EXE: &str = env!("CARGO_BIN_EXE_shadow-volume-wgpu");

fn names_in(dir: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    names
}

#[test]
fn help_lists_every_file_written_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    for flag in ["--help", "-h"] {
        let out = Command::new(EXE).arg(flag).current_dir(dir.path()).output().unwrap();
        assert!(out.status.success(), "{flag}: {out:?}");
        let help = String::from_utf8(out.stdout).unwrap();
        for documented in
            ["usage: shadow-volume-wgpu [OUT.png]", "OUT.png", "shadow-wgpu.png", "OUT.svol", "shadow-wgpu.svol"]
        {
            assert!(help.contains(documented), "{flag}: the help mentions {documented}:\n{help}");
        }
        // What it draws: the engine passes, in their order.
        let passes = ["depth pre-pass", "volume pass", "stencil is 0"].map(|step| help.find(step));
        assert!(
            passes.iter().all(Option::is_some) && passes.is_sorted(),
            "{flag}: the help names the passes in order:\n{help}"
        );
        assert!(out.stderr.is_empty(), "{flag}: {}", String::from_utf8_lossy(&out.stderr));
    }
    assert_eq!(names_in(dir.path()), Vec::<String>::new(), "the help writes nothing");
}

#[test]
fn a_successful_run_without_xdg_runtime_dir_prints_no_errors() {
    let dir = tempfile::tempdir().unwrap();
    let child = Command::new(EXE)
        .arg(dir.path().join("frame.png"))
        .env_remove("XDG_RUNTIME_DIR")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let out = child.wait_with_output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    if !out.status.success() && stderr.contains("no wgpu adapter") {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set but wgpu finds no adapter; run `bash .ci/install-vulkan`.\n{stderr}"
        );
        eprintln!("SKIPPED: no wgpu adapter (run `bash .ci/install-vulkan` as root to enable): {stderr}");
        return;
    }
    assert!(out.status.success(), "the run fails:\n{stdout}\n{stderr}");
    assert!(!stderr.to_lowercase().contains("error"), "a successful run prints errors:\n{stderr}");
    assert!(stdout.contains("stencil identical to the CPU rasterizer"), "{stdout}");
    // Exactly the files the help lists, and the private runtime directory is gone.
    assert_eq!(names_in(dir.path()), ["frame.png", "frame.svol"]);
    let runtime = std::env::temp_dir().join(format!("shadow-volume-wgpu-runtime-{pid}"));
    assert!(!runtime.exists(), "{} is left behind", runtime.display());
}
