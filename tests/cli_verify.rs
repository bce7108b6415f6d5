//! The `verify` command as the built binary: several lights, the JSON's spelling, and the
//! messages for flags out of range.
#![cfg(feature = "cli")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures").join(name)
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_shadow-volume")).args(args).output().expect("the binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn bunny() -> String {
    fixture("bunny.obj").to_str().unwrap().to_owned()
}

#[test]
fn verify_reports_every_light() {
    let bunny = bunny();
    let lights = ["point:0,2,0", "dir:0.3,-1,0.2", "point:1.5,1,0"];
    let mut args = vec!["verify", &bunny, "--size", "64x48", "--json"];
    for light in &lights {
        args.extend(["--light", light]);
    }
    let out = run(&args);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let reports: Vec<serde_json::Value> =
        text(&out.stdout).lines().map(|line| serde_json::from_str(line).expect("one JSON object a line")).collect();
    assert_eq!(reports.len(), lights.len(), "{}", text(&out.stdout));
    let homogeneous: Vec<Vec<f64>> =
        reports.iter().map(|r| r["light"].as_array().unwrap().iter().map(|c| c.as_f64().unwrap()).collect()).collect();
    assert_eq!(homogeneous[0], [0.0, 2.0, 0.0, 1.0]);
    assert_eq!(homogeneous[1][3], 0.0, "the second light is directional");
    assert_eq!(homogeneous[2], [1.5, 1.0, 0.0, 1.0]);
    assert!(reports.iter().all(|r| r["figures"]["covered"].as_u64().unwrap() > 0));

    // The text report has one line per light, each naming its light.
    args.retain(|a| *a != "--json");
    let out = run(&args);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), lights.len(), "{stdout}");
    for (line, light) in lines.iter().zip(lights) {
        assert!(line.contains(light), "{line:?} should name {light}");
    }
}

#[test]
fn verify_json_spells_the_projection_flag() {
    let bunny = bunny();
    for kind in ["reverse-z", "gl-infinite", "depth-clamp", "finite"] {
        let out = run(&["verify", &bunny, "--light", "point:0,2,0", "--size", "32x24", "--projection", kind, "--json"]);
        assert_eq!(out.status.code(), Some(0), "{kind}: {}", text(&out.stderr));
        let report: serde_json::Value = serde_json::from_str(text(&out.stdout).trim()).unwrap();
        assert_eq!(report["projection_kind"], kind);
    }
}

#[test]
fn size_out_of_range_names_the_flag() {
    let bunny = bunny();
    // Each side is allowed alone, but the pixel count is not.
    for size in ["16384x16384", "0x10", "20000x10"] {
        let out = run(&["verify", &bunny, "--size", size]);
        assert_eq!(out.status.code(), Some(2), "{size}");
        let stderr = text(&out.stderr);
        assert!(stderr.contains("--size"), "{size}: {stderr}");
        assert!(!stderr.contains("bunny.obj"), "{size}: the mesh is not at fault: {stderr}");
    }
}

/// Runs and returns the output with its wall time.
fn run_timed(args: &[&str]) -> (Output, std::time::Duration) {
    let start = std::time::Instant::now();
    let out = run(args);
    (out, start.elapsed())
}

#[test]
fn output_paths_are_checked_before_the_work() {
    let bunny = bunny();
    let dir = tempfile::tempdir().unwrap();
    let svol = dir.path().join("b.svol");
    let out = run(&["bake", &bunny, "--light", "point:0,2,0", "-o", svol.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let svol = svol.to_str().unwrap();
    let stencil = "/nonexistent/dir/out.bin";
    let cases: Vec<(Vec<&str>, String)> = vec![
        // compare with its defaults runs for minutes: the path must be refused first.
        (vec!["compare", &bunny, "--plot", "/nonexistent/dir/p.svg"], "--plot /nonexistent/dir/p.svg".into()),
        (vec!["verify", &bunny, "--png", "/nonexistent/dir/v.png"], "--png /nonexistent/dir/v.png".into()),
        (vec!["verify", &bunny, "--stencil-out", stencil], format!("--stencil-out {stencil}")),
        (vec!["repair", &bunny, "-o", "/nonexistent/dir/r.obj"], "-o /nonexistent/dir/r.obj".into()),
        (
            vec!["bake", &bunny, "--light", "point:0,2,0", "-o", "/nonexistent/dir/b.svol"],
            "-o /nonexistent/dir/b.svol".into(),
        ),
        (
            vec!["bake", &bunny, "--light", "point:0,2,0", "--glb", "/nonexistent/dir/b.glb"],
            "--glb /nonexistent/dir/b.glb".into(),
        ),
        (
            vec!["bake", &bunny, "--light", "point:0,2,0", "--obj", "/nonexistent/dir/b.obj"],
            "--obj /nonexistent/dir/b.obj".into(),
        ),
        (vec!["merge", "/nonexistent/dir/m.svol", svol, svol], "/nonexistent/dir/m.svol".into()),
        // A directory is no file name.
        (vec!["verify", &bunny, "--png", dir.path().to_str().unwrap()], "is a directory".into()),
    ];
    for (args, named) in cases {
        let (out, elapsed) = run_timed(&args);
        let stderr = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(&named), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(out.stdout.is_empty(), "{args:?}");
        assert!(elapsed < std::time::Duration::from_millis(500), "{args:?} took {elapsed:?}");
    }
}

#[test]
fn results_are_printed_before_a_failed_write() {
    let bunny = bunny();
    // /proc is a directory, so the early check passes, but no file can be made in it.
    let png = "/proc/shadow-volume-test.png";
    let lights = ["--light", "point:0,2,0", "--light", "dir:0,-1,0.2"];
    let out = run(&[&["verify", &bunny, "--size", "32x24", "--json", "--png", png][..], &lights].concat());
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    // Every light's figures, although the first light's image could not be written.
    let reports: Vec<serde_json::Value> =
        text(&out.stdout).lines().map(|line| serde_json::from_str(line).expect("the results came first")).collect();
    assert_eq!(reports.len(), 2, "{}", text(&out.stdout));
    assert!(reports.iter().all(|r| r["figures"]["covered"].as_u64().unwrap() > 0));
    assert!(text(&out.stderr).contains("/proc/shadow-volume-test-0.png"), "{}", text(&out.stderr));
    assert_eq!(text(&out.stderr).trim_end().lines().count(), 1, "one error: {}", text(&out.stderr));
    let out = run(&["compare", &bunny, "--size", "32x24", "--resolutions", "16", "--json", "--plot", "/proc/p.svg"]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    let report: serde_json::Value = serde_json::from_str(text(&out.stdout).trim()).expect("the results came first");
    assert!(!report["rows"].as_array().unwrap().is_empty());
    assert!(text(&out.stderr).contains("/proc/p.svg"), "{}", text(&out.stderr));
}

#[test]
fn negative_values_get_the_commands_own_errors() {
    let bunny = bunny();
    let cases: [(&[&str], &str); 10] = [
        (&["inspect", &bunny, "--weld", "-1"], "weld tolerance -1 must be"),
        (&["verify", &bunny, "--range", "-1"], "\"-1\" is not a positive finite number"),
        (&["verify", &bunny, "--far", "-1"], "\"-1\" is not a positive finite number"),
        (&["verify", &bunny, "--max-gross", "-1"], "\"-1\" is not a count"),
        (&["verify", &bunny, "--weld", "-1"], "weld tolerance -1 must be a finite number >= 0"),
        (&["verify", &bunny, "--weld", "-1e-6"], "weld tolerance -0.000001 must be a finite number >= 0"),
        (&["verify", &bunny, "--size", "-5x5"], "the width \"-5\" is not a whole number of pixels"),
        (&["compare", &bunny, "--size", "-5x5"], "the width \"-5\" is not a whole number of pixels"),
        (&["repair", &bunny, "-o", "r.obj", "--weld", "-1"], "weld tolerance -1 must be"),
        (&["bake", &bunny, "--light", "point:0,2,0", "--range", "-1"], "--range"),
    ];
    for (args, problem) in cases {
        let out = run(args);
        let stderr = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(problem), "{args:?}: {stderr}");
        assert!(!stderr.contains("unexpected argument") && !stderr.contains("-- -1"), "{args:?}: {stderr}");
    }
    // A negative number where one is allowed: a ground below zero.
    let out = run(&["verify", &bunny, "--size", "32x24", "--ground", "-0.5"]);
    assert_eq!(out.status.code(), Some(2), "a mesh is no scene: {}", text(&out.stderr));
    assert!(text(&out.stderr).contains("--ground"), "{}", text(&out.stderr));
}

#[test]
fn no_progress_bar_off_a_terminal_and_json_stays_clean() {
    let bunny = bunny();
    // Enough lights for the bar (more than two), and compare's several runs: stderr is a pipe here.
    let mut args = vec!["verify", &bunny, "--size", "32x24", "--json"];
    for light in ["point:0,2,0", "point:1,2,0", "point:0,2,1", "dir:0,-1,0.2"] {
        args.extend(["--light", light]);
    }
    let out = run(&args);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(out.stderr.is_empty(), "{:?}", text(&out.stderr));
    for line in text(&out.stdout).lines() {
        serde_json::from_str::<serde_json::Value>(line).expect("every line is JSON");
    }
    let out = run(&["compare", &bunny, "--size", "32x24", "--resolutions", "16,32", "--json"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(out.stderr.is_empty(), "{:?}", text(&out.stderr));
    serde_json::from_str::<serde_json::Value>(text(&out.stdout).trim()).expect("one JSON object");
}

/// Runs `command` (a shell line) with stdout sent to `stdout` and stderr on a pseudo-terminal
/// (util-linux `script`), and returns what the terminal received; `None` without `script`.
fn on_a_terminal(command: &str) -> Option<String> {
    let script = Path::new("/usr/bin/script");
    if !script.exists() {
        return None;
    }
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("tty.log");
    let out = Command::new(script).args(["-qec", command, log.to_str().unwrap()]).output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{command}: {}", text(&out.stderr));
    Some(text(&std::fs::read(&log).unwrap()))
}

#[test]
fn the_bar_is_drawn_on_a_terminal_and_stays_out_of_json() {
    let bunny = bunny();
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("out.json");
    let binary = env!("CARGO_BIN_EXE_shadow-volume");
    // 13 runs: the truth, three volume rows, the planar row, six bias candidates, two map rows.
    let compare = format!("{binary} compare {bunny} --size 48x32 --resolutions 64 --json > {}", json.display());
    let Some(terminal) = on_a_terminal(&compare) else {
        eprintln!("no /usr/bin/script: the terminal case is not checked here");
        return;
    };
    assert!(terminal.contains("compare ") && terminal.contains("/13 runs"), "{terminal:?}");
    serde_json::from_str::<serde_json::Value>(text(&std::fs::read(&json).unwrap()).trim()).expect("clean JSON");
    let quiet = on_a_terminal(&format!("{compare} --quiet")).unwrap();
    assert!(!quiet.contains("runs"), "{quiet:?}");
    // verify with several lights, and repair, draw theirs the same way.
    let lights = "--light point:0,2,0 --light point:1,2,0 --light point:0,2,1";
    let verify = format!("{binary} verify {bunny} --size 48x32 {lights} --json > {}", json.display());
    let terminal = on_a_terminal(&verify).unwrap();
    assert!(terminal.contains("/3 lights"), "{terminal:?}");
    for line in text(&std::fs::read(&json).unwrap()).lines() {
        serde_json::from_str::<serde_json::Value>(line).expect("clean JSON lines");
    }
}
