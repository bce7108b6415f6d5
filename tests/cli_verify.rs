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
        // No figures on stdout shows the work was not done; the bound (compare with its defaults
        // runs for minutes) only catches a check made after it, not a speed target.
        assert!(elapsed < std::time::Duration::from_secs(10), "{args:?} took {elapsed:?}");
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

/// A closed box 2 × 1.5 × 2 standing on y = 0, written as an OBJ in `dir`.
fn box_obj(dir: &Path) -> String {
    let cube = shadow_volume::mesh::shapes::cuboid(glam::Vec3::new(-1.0, 0.0, -1.0), glam::Vec3::new(1.0, 1.5, 1.0));
    let mut obj = String::new();
    for v in cube.positions() {
        obj += &format!("v {} {} {}\n", v.x, v.y, v.z);
    }
    for t in cube.triangles() {
        obj += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    let path = dir.join("box.obj");
    std::fs::write(&path, obj).unwrap();
    path.to_str().unwrap().to_owned()
}

/// The eye 0.2 above the box's top face, looking down past its edge at the ground.
fn over_the_top(near: &str) -> String {
    format!("eye=0.8,1.7,0,target=2.5,0,0,near={near}")
}

#[test]
fn verify_says_when_the_near_plane_cuts_a_caster_and_keeps_those_pixels_out_of_the_verdict() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = box_obj(dir.path());
    let base = ["verify", &mesh, "--size", "128x96", "--light", "point:-1.5,5,0.8", "--max-gross", "0"];
    // A near plane at 0.3 clips the top face away: the view rays through it see the inside of
    // the box, which no volume cast by its back faces encloses (before: gross pixels, exit 1).
    let camera = over_the_top("0.3");
    let out = run(&[&base[..], &["--camera", &camera]].concat());
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", text(&out.stderr));
    assert!(stdout.contains("gross 0, near-clipped "), "{stdout}");
    assert!(
        stdout.contains("the near plane (at 0.3") && stdout.contains("cuts into the caster (2 triangles"),
        "{stdout}"
    );
    assert!(stdout.contains("--two-sided"), "the note names a fix: {stdout}");
    let out = run(&[&base[..], &["--camera", &camera, "--json"]].concat());
    assert!(out.status.success(), "{}", text(&out.stderr));
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (figures, clip) = (&value["figures"], &value["near_clip"]);
    let near_clipped = figures["near_clipped"].as_u64().unwrap();
    assert!(near_clipped > 1000 && figures["covered"].as_u64().unwrap() > 1000, "{value}");
    assert_eq!(figures["gross"], 0, "{value}");
    assert_eq!(clip["pixels"].as_u64(), Some(near_clipped));
    assert_eq!(clip["casters"], serde_json::json!([{"caster": 0, "triangles": 2, "eye_inside": false}]));
    // Two-sided casting is right from inside too: nothing is left out.
    let out = run(&[&base[..], &["--camera", &camera, "--json", "--two-sided"]].concat());
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(out.status.success() && value["figures"]["near_clipped"] == 0 && value["figures"]["gross"] == 0);

    // With the near plane at 0.05 nothing is clipped, and nothing is said.
    let camera = over_the_top("0.05");
    let out = run(&[&base[..], &["--camera", &camera]].concat());
    let stdout = text(&out.stdout);
    assert!(out.status.success() && !stdout.contains("near"), "{stdout}");
    let out = run(&[&base[..], &["--camera", &camera, "--json"]].concat());
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(value["figures"]["near_clipped"], 0);
    assert_eq!(value["near_clip"]["casters"], serde_json::json!([]));
}

#[test]
fn verify_refuses_a_camera_inside_a_closed_caster_and_names_the_fix() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = box_obj(dir.path());
    let out = run(&["verify", &mesh, "--size", "64x48", "--camera", "eye=0.3,1,0.2,target=0.3,0,-0.6,near=0.05"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = text(&out.stderr);
    assert!(stderr.contains("eye is inside caster 0") && stderr.contains("--two-sided"), "{stderr}");
    // Cast two-sided, the same view is checked.
    let out = run(&["verify", &mesh, "--size", "64x48", "--two-sided", "--camera", "eye=0.3,1,0.2,target=0.3,0,-0.6"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
}

/// An RGB PNG as (width, height, bytes).
fn read_png(path: &Path) -> (usize, usize, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut rgb = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut rgb).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    rgb.truncate(info.buffer_size());
    (info.width as usize, info.height as usize, rgb)
}

#[test]
fn demo_labels_its_panels_and_rings_the_mismatches() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demo.png");
    let out = run(&["demo", "--out", path.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let (w, h, rgb) = read_png(&path);
    assert_eq!((w, h), (2 * 384, 2 * 288), "two panels a row, a row per light");
    let at = |x: usize, y: usize| [rgb[(y * w + x) * 3], rgb[(y * w + x) * 3 + 1], rgb[(y * w + x) * 3 + 2]];
    let (white, background) = ([255; 3], [20, 22, 28]);
    // Each panel's title starts at (4, 4) of the panel, at twice the 5x7 font: "POINT LIGHT" and
    // "DIRECTIONAL LIGHT" on the left, "DIFF" on the right, all starting with a full left stem.
    for (x0, y0) in [(4, 4), (384 + 4, 4), (4, 288 + 4), (384 + 4, 288 + 4)] {
        assert!((0..14).all(|dy| at(x0, y0 + dy) == white), "a stem at ({x0}, {y0})");
    }
    // 'P' (top left): its bowl closes at font row 3, and the inside of it is background.
    assert!((0..8).all(|dx| at(4 + dx, 4 + 6) == white));
    assert_eq!(at(4 + 4, 4 + 2), background);
    // 'D' (top right) is open inside.
    assert_eq!(at(384 + 4 + 4, 4 + 6), background);
    // The z-fail rows of the table: a mismatch means a ring somewhere in its row's panels,
    // away from the labels.
    let stdout = text(&out.stdout);
    for (row, name) in ["point ", "directional "].iter().enumerate() {
        let line = stdout.lines().find(|l| l.starts_with(name) && l.contains("zfail")).unwrap();
        let fields: Vec<&str> = line.split_whitespace().collect();
        let mismatch: f64 = fields[5].parse::<f64>().unwrap() + fields[6].parse::<f64>().unwrap();
        let ring_pixels = (row * 288 + 40..row * 288 + 288 - 16)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| at(x, y) == [255, 220, 0])
            .count();
        assert_eq!(mismatch > 0.0, ring_pixels > 0, "{line}: {ring_pixels} ring pixels");
    }
}

/// A glTF scene in `dir`: the box of [`box_obj`] as one node, a ground quad at y = −0.01 as
/// another, and a point light above (node 2).
fn box_scene(dir: &Path) -> String {
    let cube = shadow_volume::mesh::shapes::cuboid(glam::Vec3::new(-1.0, 0.0, -1.0), glam::Vec3::new(1.0, 1.5, 1.0));
    let ground = [[-20.0f32, -0.01, -20.0], [-20.0, -0.01, 20.0], [20.0, -0.01, 20.0], [20.0, -0.01, -20.0]];
    let mut bin = Vec::new();
    let positions: Vec<[f32; 3]> = cube.positions().iter().map(|v| v.to_array()).collect();
    for p in positions.iter().chain(&ground) {
        bin.extend(p.iter().flat_map(|c| c.to_le_bytes()));
    }
    let indices: Vec<u32> = cube.triangles().iter().flatten().copied().chain([0, 1, 2, 0, 2, 3]).collect();
    bin.extend(indices.iter().flat_map(|i| i.to_le_bytes()));
    std::fs::write(dir.join("scene.bin"), &bin).unwrap();
    let (nv, ni) = (positions.len(), cube.triangles().len() * 3);
    let bounds = |ps: &[[f32; 3]]| {
        let min = (0..3).map(|k| ps.iter().map(|p| p[k]).fold(f32::INFINITY, f32::min)).collect::<Vec<_>>();
        let max = (0..3).map(|k| ps.iter().map(|p| p[k]).fold(f32::NEG_INFINITY, f32::max)).collect::<Vec<_>>();
        (min, max)
    };
    let ((cmin, cmax), (gmin, gmax)) = (bounds(&positions), bounds(&ground));
    let gltf = serde_json::json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [{"type": "point", "intensity": 10.0}]}},
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 2]}],
        "nodes": [
            {"mesh": 0},
            {"mesh": 1},
            {"translation": [-1.5, 5.0, 0.8], "extensions": {"KHR_lights_punctual": {"light": 0}}},
        ],
        "meshes": [
            {"primitives": [{"attributes": {"POSITION": 0}, "indices": 2}]},
            {"primitives": [{"attributes": {"POSITION": 1}, "indices": 3}]},
        ],
        "buffers": [{"uri": "scene.bin", "byteLength": bin.len()}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": nv * 12},
            {"buffer": 0, "byteOffset": nv * 12, "byteLength": 48},
            {"buffer": 0, "byteOffset": nv * 12 + 48, "byteLength": ni * 4},
            {"buffer": 0, "byteOffset": nv * 12 + 48 + ni * 4, "byteLength": 24},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": nv, "type": "VEC3", "min": cmin, "max": cmax},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3", "min": gmin, "max": gmax},
            {"bufferView": 2, "componentType": 5125, "count": ni, "type": "SCALAR"},
            {"bufferView": 3, "componentType": 5125, "count": 6, "type": "SCALAR"},
        ],
    });
    let path = dir.join("scene.gltf");
    std::fs::write(&path, gltf.to_string()).unwrap();
    path.to_str().unwrap().to_owned()
}

#[test]
fn verify_scene_says_when_the_near_plane_cuts_a_caster_per_light() {
    let dir = tempfile::tempdir().unwrap();
    let scene = box_scene(dir.path());
    let base = ["verify", &scene, "--size", "128x96", "--max-gross", "0"];
    let camera = over_the_top("0.3");
    let out = run(&[&base[..], &["--camera", &camera]].concat());
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", text(&out.stderr));
    assert!(stdout.contains("gross 0, near-clipped "), "{stdout}");
    assert!(stdout.contains("light 0: the near plane (at 0.3) cuts into node 0 (2 triangles"), "{stdout}");
    let out = run(&[&base[..], &["--camera", &camera, "--json"]].concat());
    assert!(out.status.success(), "{}", text(&out.stderr));
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let light = &value["lights"][0];
    let near_clipped = light["figures"]["near_clipped"].as_u64().unwrap();
    assert!(near_clipped > 1000 && light["figures"]["gross"] == 0, "{light}");
    assert_eq!(light["near_clip"]["pixels"].as_u64(), Some(near_clipped));
    // The ground is open, so it casts two-sided and is right from anywhere: only the box is named.
    assert_eq!(light["near_clip"]["casters"], serde_json::json!([{"caster": 0, "triangles": 2, "eye_inside": false}]));
    // A nearer near plane: nothing said, nothing left out.
    let out = run(&[&base[..], &["--camera", &over_the_top("0.05"), "--json"]].concat());
    assert!(out.status.success(), "{}", text(&out.stderr));
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(value["lights"][0]["figures"]["near_clipped"], 0);
    assert_eq!(value["lights"][0]["near_clip"]["casters"], serde_json::json!([]));
}
