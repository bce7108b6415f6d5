//! Every command exits quietly when its stdout is a pipe nobody reads (`... | head -1` once
//! `head` has gone): the same exit code as with a reader, and no panic message.
#![cfg(feature = "cli")]

use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};

fn fixture(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures").join(name).to_str().unwrap().to_owned()
}

fn binary() -> Command {
    Command::new(env!("CARGO_BIN_EXE_shadow-volume"))
}

/// Runs with stdout a pipe whose read end is already closed, so the first write fails with
/// `EPIPE` (Rust ignores `SIGPIPE`): no race with the reader.
fn run_into_closed_pipe(args: &[String]) -> (ExitStatus, String) {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = binary().args(args).stdout(writer).stderr(Stdio::piped()).output().unwrap();
    (out.status, String::from_utf8_lossy(&out.stderr).into_owned())
}

fn commands(dir: &Path) -> Vec<Vec<String>> {
    let p = |name: &str| dir.join(name).to_str().unwrap().to_owned();
    let bunny = fixture("bunny.obj");
    let light = "point:0,2,0".to_string();
    let v = |items: &[&str]| items.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    vec![
        v(&["--help"]),
        v(&["--version"]),
        v(&["inspect", &bunny]),
        v(&["inspect", &bunny, "--json"]),
        v(&["bake", &bunny, "--light", &light, "-o", &p("a.svol")]),
        v(&["bake", &bunny, "--light", &light, "-o", &p("b.svol"), "--json"]),
        v(&["inspect", &p("a.svol")]),
        v(&["inspect", &p("a.svol"), "--json"]),
        v(&["merge", &p("a.svol"), &p("b.svol"), "-o", &p("merged.svol")]),
        v(&["verify", &bunny, "--light", &light, "--size", "64x48"]),
        v(&["verify", &bunny, "--light", &light, "--size", "64x48", "--json"]),
        v(&["demo", "--out", &p("demo.png"), "--width", "48", "--height", "36"]),
        // An error exit too: the code is kept.
        v(&["inspect", &fixture("missing.obj")]),
    ]
}

#[test]
fn every_command_exits_quietly_into_a_closed_pipe() {
    let dir = tempfile::tempdir().unwrap();
    for args in commands(dir.path()) {
        // With a reader, for the expected exit code (and the files later commands need).
        let normal = binary().args(&args).output().unwrap();
        let (status, stderr) = run_into_closed_pipe(&args);
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert_eq!(status.code(), normal.status.code(), "{args:?}: {stderr}");
    }
}

/// A reader that takes one line and leaves, as `head -1` does, on output longer than a line.
#[test]
fn head_one_line_of_an_svol_report() {
    let dir = tempfile::tempdir().unwrap();
    let svol: PathBuf = dir.path().join("x.svol");
    let bunny = fixture("bunny.obj");
    let bake = binary().args(["bake", &bunny, "--light", "point:0,2,0", "-o", svol.to_str().unwrap()]).output();
    assert!(bake.unwrap().status.success());
    let (reader, writer) = std::io::pipe().unwrap();
    let child =
        binary().args(["inspect", svol.to_str().unwrap()]).stdout(writer).stderr(Stdio::piped()).spawn().unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(reader), &mut line).unwrap();
    assert!(line.contains("x.svol"), "{line}");
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.code(), Some(0), "{stderr}");
}

/// Any other stdout error (here a full disk) is still a failure, reported on stderr.
#[test]
fn a_full_disk_on_stdout_is_an_error() {
    let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else { return };
    let out = binary().args(["inspect", &fixture("bunny.obj")]).stdout(full).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("cannot write to stdout"), "{stderr}");
}
