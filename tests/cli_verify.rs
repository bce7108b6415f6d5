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
