//! The `bake`, `merge` and `inspect FILE.svol` commands, run as the built binary on the fixtures.
//! Bakes are checked against fresh library builds bit for bit, not against stored outputs.
#![cfg(feature = "cli")]

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use glam::Vec3;
use shadow_volume::Light;
use shadow_volume::bake::svol::{CastingRule, EntryToWrite, SvolFile, SvolWriter, WriteOptions, mesh_hash};
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::load_path;
use shadow_volume::mesh::weld::{Weld, weld};
use shadow_volume::volume::{Caps, Extrusion, VolumeBuffers};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures").join(name)
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_shadow-volume")).args(args).output().expect("the binary runs")
}

fn ok(args: &[&str]) -> Output {
    let out = run(args);
    assert!(out.status.success(), "{args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    out
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// The volume as its raw bits, so that -0.0 and 0.0 (or two NaNs) are told apart.
fn bits(vertices: &[[f32; 4]], indices: &[u32]) -> (Vec<u32>, Vec<u32>) {
    (vertices.iter().flatten().map(|c| c.to_bits()).collect(), indices.to_vec())
}

/// Bakes `mesh` with `args` into a .svol, then rebuilds every entry with the library and checks
/// hash, options and buffers bit for bit.
fn check_round_trip(mesh: &Path, light_args: &[&str], expected_casting: CastingRule) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bake.svol");
    let mut args = vec!["bake", s(mesh), "-o", s(&out), "--quiet"];
    args.extend_from_slice(light_args);
    ok(&args);
    let file = SvolFile::open(&out).unwrap();

    let welded = weld(&load_path(mesh).unwrap(), Weld::Exact).unwrap().mesh;
    let caster = ShadowCaster::new(&welded);
    // The hash of the mesh a user holds after loading and welding it, not of the caster's copy.
    let hash = mesh_hash(&welded);
    assert!(!file.is_empty());
    let mut scratch = VolumeScratch::new();
    for entry in file.entries() {
        assert_eq!(entry.mesh_hash(), hash, "{}: the hash is of the welded mesh", mesh.display());
        let light = entry.light();
        assert_eq!(file.find(hash, &light).map(|e| e.index()), Some(entry.index()));
        let extrusion = if light.range().is_some() { Extrusion::ToRange } else { Extrusion::Infinite };
        let o = entry.options();
        assert_eq!((o.caps, o.casting, o.extrusion), (Caps::ZFail, expected_casting, extrusion));
        // `bake` draws compact far caps by default (the library's default is full).
        let options = VolumeOptions {
            casting: expected_casting.into(),
            caps: Caps::ZFail,
            extrusion,
            far_cap: shadow_volume::volume::FarCap::Compact,
            ..Default::default()
        };
        let mut fresh = VolumeBuffers::new();
        caster.build(&light, &options, &mut scratch, &mut fresh).unwrap();
        assert_eq!(bits(entry.vertices(), entry.indices()), bits(fresh.vertices(), fresh.indices()));
        assert_eq!(entry.ranges(), fresh.ranges());
    }
}

#[test]
fn bakes_round_trip_bit_for_bit() {
    let lights = ["--light", "point:0.1,0.4,0.05", "--light", "dir:0.2,-1,0.1", "--light", "point:-0.2,0.3,0.1"];
    check_round_trip(&fixture("bunny.obj"), &lights, CastingRule::BackFaces);
    // Open scan: cast two-sided.
    check_round_trip(&fixture("elephant-with-holes.off"), &["--light", "point:0,2,0.5"], CastingRule::TwoSided);
    // A whole glTF scene, nodes merged with their transforms (open triangles: two-sided).
    check_round_trip(
        &fixture("hierarchy.glb"),
        &["--light", "point:5,5,5", "--light", "dir:0,0,-1"],
        CastingRule::TwoSided,
    );
}

#[test]
fn ranged_lights_from_a_file_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let lights = dir.path().join("lights.json");
    std::fs::write(
        &lights,
        r#"[{"kind": "point", "position": [0.1, 0.4, 0.05], "range": 0.5}, {"kind": "dir", "direction": [0, -1, 0]}]"#,
    )
    .unwrap();
    check_round_trip(&fixture("bunny.obj"), &["--lights", s(&lights)], CastingRule::BackFaces);
}

/// Every entry as (hash, light bits, range bits, vertex bits, indices).
type EntryKey = (u64, [u32; 4], Option<u32>, Vec<u32>, Vec<u32>);

fn entry_set(path: &Path) -> Vec<EntryKey> {
    let file = SvolFile::open(path).unwrap();
    file.entries()
        .map(|e| {
            let l = e.light();
            let (v, i) = bits(e.vertices(), e.indices());
            (e.mesh_hash(), l.homogeneous().to_array().map(f32::to_bits), l.range().map(f32::to_bits), v, i)
        })
        .collect()
}

fn seven_lights(dir: &Path) -> PathBuf {
    let path = dir.join("lights.toml");
    let mut text = String::new();
    for k in 0..7 {
        let a = k as f32 * 0.9;
        if k % 3 == 2 {
            writeln!(text, "[[lights]]\nkind = \"dir\"\ndirection = [{}, -1, {}]\n", a.cos() * 0.3, a.sin() * 0.3)
                .unwrap();
        } else {
            writeln!(text, "[[lights]]\nkind = \"point\"\nposition = [{}, 0.4, {}]\n", a.cos() * 0.2, a.sin() * 0.2)
                .unwrap();
        }
    }
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn shards_merge_to_the_unsharded_bake() {
    let dir = tempfile::tempdir().unwrap();
    let lights = seven_lights(dir.path());
    let bunny = fixture("bunny.obj");
    let whole = dir.path().join("whole.svol");
    ok(&["bake", s(&bunny), "--lights", s(&lights), "-o", s(&whole), "--quiet"]);
    let mut shards = Vec::new();
    for i in 0..3 {
        let shard = dir.path().join(format!("shard{i}.svol"));
        ok(&["bake", s(&bunny), "--lights", s(&lights), "--shard", &format!("{i}/3"), "-o", s(&shard), "--quiet"]);
        // Contiguous blocks: 7 lights split 3, 2, 2.
        assert_eq!(SvolFile::open(&shard).unwrap().len(), [3, 2, 2][i]);
        shards.push(shard);
    }
    let merged = dir.path().join("merged.svol");
    ok(&["merge", s(&merged), s(&shards[0]), s(&shards[1]), s(&shards[2])]);
    let a: BTreeSet<_> = entry_set(&whole).into_iter().collect();
    let b = entry_set(&merged);
    assert_eq!(b.len(), 7);
    assert_eq!(a, b.into_iter().collect::<BTreeSet<_>>());
    // The shards merged in order are the unsharded bake, byte for byte.
    assert!(std::fs::read(&merged).unwrap() == std::fs::read(&whole).unwrap(), "merge differs from the whole bake");

    // The same shard twice is refused, naming both inputs, and writes nothing.
    let again = dir.path().join("again.svol");
    let out = run(&["merge", s(&again), s(&shards[1]), s(&shards[0]), s(&shards[1])]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("input 3") && stderr(&out).contains("duplicates input 1"), "{}", stderr(&out));
    assert!(!again.exists());

    // A corrupt input is named.
    let mut bytes = std::fs::read(&shards[2]).unwrap();
    let at = bytes.len() - 100;
    bytes[at] ^= 0x40;
    std::fs::write(&shards[2], bytes).unwrap();
    let out = run(&["merge", s(&again), s(&shards[0]), s(&shards[2])]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("shard2.svol: invalid"), "{}", stderr(&out));

    for bad in ["3/3", "0/0", "1", "a/2", "auto/0", "auto/x"] {
        let out = run(&["bake", s(&bunny), "--lights", s(&lights), "--shard", bad]);
        assert_eq!(out.status.code(), Some(2), "--shard {bad}");
    }
}

/// Bakes shard `shard` of `bunny.obj` under `lights` with `extra` flags into `dir/name`.
fn bake_shard(dir: &Path, name: &str, lights: &Path, shard: &str, extra: &[&str]) -> PathBuf {
    let path = dir.join(name);
    let mut args = vec!["bake", "", "--lights", s(lights), "--shard", shard, "-o", s(&path), "-q"];
    let bunny = fixture("bunny.obj");
    args[1] = s(&bunny);
    args.extend_from_slice(extra);
    ok(&args);
    path
}

/// `merge` refuses inputs whose provenance shows they are not the shards of one bake: exit 2,
/// a message naming the problem and the inputs, and no output written.
#[test]
fn merge_refuses_shards_that_do_not_belong_together() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let four = d.join("four.toml");
    let mut text = String::new();
    for k in 0..4 {
        writeln!(text, "[[lights]]\nkind = \"point\"\nposition = [{}, 0.4, 0.1]\n", k as f32 * 0.1 - 0.15).unwrap();
    }
    std::fs::write(&four, &text).unwrap();
    let other = d.join("other.toml");
    std::fs::write(&other, text.replace("0.4", "0.5")).unwrap();
    let half = |i: usize, extra: &[&str]| {
        bake_shard(d, &format!("half{i}{}.svol", extra.len()), &four, &format!("{i}/2"), extra)
    };
    let third = |i: usize| bake_shard(d, &format!("third{i}.svol"), &four, &format!("{i}/3"), &[]);
    let (h0, h1) = (half(0, &[]), half(1, &[]));
    let (t0, t1, t2) = (third(0), third(1), third(2));
    let zpass1 = half(1, &["--caps", "zpass"]);
    let other1 = bake_shard(d, "other1.svol", &other, "1/2", &[]);
    let welded1 = d.join("elephant1.svol");
    let elephant = fixture("elephant.off");
    ok(&["bake", s(&elephant), "--lights", s(&four), "--shard", "1/2", "-o", s(&welded1), "-q"]);

    let merged = d.join("merged.svol");
    let refused = |inputs: &[&Path], expect: &[&str]| {
        let mut args = vec!["merge", s(&merged)];
        args.extend(inputs.iter().map(|p| s(p)));
        let out = run(&args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{inputs:?}: {err}");
        for e in expect {
            assert!(err.contains(e), "{inputs:?}: expected {e:?} in {err}");
        }
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(!merged.exists(), "{inputs:?}: nothing is written");
    };
    // The issue's case: shard 0 of 2 and shard 2 of 3 of the same four lights.
    refused(&[&h0, &t2], &["shard count mismatch", "shard 2 of 3", "shard 0 of 2"]);
    // A missing shard: lights 2..3 (shard 1 of 3) are in no input.
    refused(&[&t0, &t2], &["gap", "lights 2..3", "shard 1 of 3"]);
    refused(&[&t0, &t1], &["gap", "lights 3..4", "shard 2 of 3"]);
    // The same shard twice.
    refused(&[&t0, &t1, &t1, &t2], &["input 3", "duplicates input 2", "shard 1 of 3"]);
    // A z-pass shard with a z-fail one.
    refused(&[&h0, &zpass1], &["options mismatch", "--caps"]);
    // Another mesh, or other lights.
    refused(&[&h0, &welded1], &["mesh mismatch", "elephant1.svol"]);
    refused(&[&h0, &other1], &["light count mismatch", "other1.svol"]);
    // A file that records no provenance (written by the library without one).
    let bare = d.join("bare.svol");
    let file = SvolFile::open(&h1).unwrap();
    let volumes: Vec<VolumeBuffers> = file.entries().map(|e| e.to_volume_buffers()).collect();
    let entries: Vec<EntryToWrite<'_>> = file
        .entries()
        .zip(&volumes)
        .map(|(e, volume)| EntryToWrite { mesh_hash: e.mesh_hash(), light: e.light(), options: e.options(), volume })
        .collect();
    shadow_volume::bake::svol::save_svol_atomic(&bare, &entries).unwrap();
    refused(&[&h0, &bare], &["input 2", "no provenance"]);
    // Blocks that overlap: lights 0..3 and 2..4 of a two-way split written through the library.
    let provenance = file.provenance().unwrap();
    let write_part = |name: &str, index: u32, lights: std::ops::Range<u32>| {
        let part = provenance.part(index, 2, lights.clone()).unwrap();
        let path = d.join(name);
        let options = WriteOptions::default().provenance(part);
        let mut writer = SvolWriter::create_with(&path, part.entry_count(), options).unwrap();
        for _ in lights {
            writer.push(&entries[0]).unwrap();
        }
        writer.commit().unwrap();
        path
    };
    let (low, high) = (write_part("low.svol", 0, 0..3), write_part("high.svol", 1, 2..4));
    refused(&[&high, &low], &["overlap", "lights 0..3", "lights 2..4", "lights 2..3 would be baked twice"]);

    // The shards of one bake merge in any order, to the unsharded bake.
    let whole = d.join("whole.svol");
    ok(&["bake", s(&fixture("bunny.obj")), "--lights", s(&four), "-o", s(&whole), "-q"]);
    ok(&["merge", s(&merged), s(&t2), s(&t0), s(&t1)]);
    assert!(std::fs::read(&merged).unwrap() == std::fs::read(&whole).unwrap(), "merge of 2, 0, 1 differs");
    assert_eq!(SvolFile::open(&merged).unwrap().provenance(), SvolFile::open(&whole).unwrap().provenance());
}

/// `inspect FILE.svol` prints the provenance, in text and JSON.
#[test]
fn inspect_prints_the_provenance() {
    let dir = tempfile::tempdir().unwrap();
    let lights = seven_lights(dir.path());
    let shard = bake_shard(dir.path(), "s.svol", &lights, "1/3", &[]);
    let text = String::from_utf8_lossy(&ok(&["inspect", s(&shard)]).stdout).into_owned();
    assert!(text.contains("provenance: shard 1 of 3, lights 3..5 of 7"), "{text}");
    assert!(text.contains("1 instance, mesh digest 0x"), "{text}");
    let value: serde_json::Value = serde_json::from_slice(&ok(&["inspect", s(&shard), "--json"]).stdout).unwrap();
    let p = &value["provenance"];
    assert_eq!((p["shard"]["index"].clone(), p["shard"]["count"].clone()), (1.into(), 3.into()), "{p}");
    assert_eq!(
        (p["lights"]["total"].clone(), p["lights"]["first"].clone(), p["lights"]["end"].clone()),
        (7.into(), 3.into(), 5.into())
    );
    assert_eq!(p["instances"], 1);
    let welded = weld(&load_path(fixture("bunny.obj")).unwrap(), Weld::Exact).unwrap().mesh;
    assert_eq!(p["mesh_digest"], format!("{:#018x}", mesh_hash(&welded)), "a mesh bake's digest is its mesh hash");
    assert!(p["options_digest"].as_str().is_some_and(|d| d.starts_with("0x")), "{p}");

    // A version 3 file (no provenance) is refused by inspect and merge, saying why.
    let mut bytes = std::fs::read(&shard).unwrap();
    bytes[8..12].copy_from_slice(&3u32.to_le_bytes());
    let old = dir.path().join("v3.svol");
    std::fs::write(&old, bytes).unwrap();
    let out = run(&["inspect", s(&old)]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("version 3") && stderr(&out).contains("no provenance"), "{}", stderr(&out));
    let out = run(&["merge", s(&dir.path().join("m.svol")), s(&old)]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("version 3") && stderr(&out).contains("re-bake"), "{}", stderr(&out));
}

/// `merge` given something that is not a `.svol` says what it is.
#[test]
fn merge_says_what_a_non_svol_input_is() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.svol");
    ok(&["bake", s(&fixture("bunny.obj")), "--light", "point:0,1,0", "-o", s(&good), "-q"]);
    let empty = dir.path().join("empty.svol");
    std::fs::write(&empty, b"").unwrap();
    let short = dir.path().join("short.svol");
    std::fs::write(&short, &std::fs::read(&good).unwrap()[..100]).unwrap();
    let png = dir.path().join("x.svol");
    std::fs::write(&png, b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR").unwrap();
    let cases: [(&Path, &str); 6] = [
        (&empty, "empty"),
        (&fixture("hierarchy.glb"), "GLB"),
        (&fixture("hierarchy.gltf"), "glTF JSON"),
        (&fixture("bunny.obj"), "OBJ mesh"),
        (&fixture("elephant.off"), "OFF mesh"),
        (&png, "89 50 4e 47"),
    ];
    let merged = dir.path().join("merged.svol");
    for (path, expect) in cases.iter().copied().chain([(short.as_path(), "truncated")]) {
        let out = run(&["merge", s(&merged), s(&good), s(path)]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(expect) && err.contains(s(path)), "{expect}: {err}");
        assert!(!err.contains("run `shadow-volume inspect"), "{err}");
    }
}

/// A job array (Slurm or Kubernetes) of more than one task with an output path that holds no
/// `{shard}` is refused before baking, `--quiet` or not: every task would write the same file.
#[test]
fn job_array_output_without_a_placeholder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let lights = seven_lights(dir.path());
    let bunny = fixture("bunny.obj");
    let shared = dir.path().join("shared.svol");
    let slurm: Vars = vec![
        ("SLURM_ARRAY_TASK_ID", "1".into()),
        ("SLURM_ARRAY_TASK_COUNT", "2".into()),
        ("SLURM_ARRAY_TASK_MIN", "0".into()),
        ("SLURM_ARRAY_TASK_MAX", "1".into()),
    ];
    let k8s: Vars = vec![("JOB_COMPLETION_INDEX", "0".into())];
    let glb = dir.path().join("shared.glb");
    let pattern = dir.path().join("p-{shard}.svol");
    let cases: [(&str, &Vars, Vec<&str>, &str); 3] = [
        ("auto", &slurm, vec!["-o", s(&shared), "--quiet"], "-o"),
        ("auto/3", &k8s, vec!["-o", s(&shared)], "-o"),
        ("auto", &slurm, vec!["-o", s(&pattern), "--glb", s(&glb), "-q"], "--glb"),
    ];
    for (shard, vars, outputs, flag) in cases {
        let mut args = vec!["bake", s(&bunny), "--lights", s(&lights), "--shard", shard];
        args.extend(outputs);
        let out = command(&args, vars).output().unwrap();
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(&format!("{flag} ")) && err.contains("{shard}") && err.contains("same file"), "{err}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "nothing but the lights file: {err}");
    }
    // One task, or a shard given on the command line, may write any path.
    let one: Vars = vec![("JOB_COMPLETION_INDEX", "0".into())];
    let out = command(&["bake", s(&bunny), "--lights", s(&lights), "--shard", "auto/1", "-o", s(&shared), "-q"], &one)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    ok(&["bake", s(&bunny), "--lights", s(&lights), "--shard", "1/2", "-o", s(&shared), "-q"]);
}

/// A bake that would write more than `--max-output-mb` stops with exit 2, names the budget and
/// the flag, and leaves the old output as it was (and no temporary file); raising it bakes.
#[test]
fn a_bake_over_its_output_budget_is_refused_before_it_writes() {
    let dir = tempfile::tempdir().unwrap();
    let bunny = fixture("bunny.obj");
    let target = dir.path().join("big.svol");
    std::fs::write(&target, b"old").unwrap();
    let positions: Vec<String> =
        (0..24).map(|k| format!("point:{},0.5,{}", (k as f32).cos() * 0.3, (k as f32).sin() * 0.3)).collect();
    let mut args = vec!["bake", s(&bunny), "-o", s(&target), "-q", "--far-cap", "full"];
    for p in &positions {
        args.extend(["--light", p.as_str()]);
    }
    let mut small = args.clone();
    small.extend(["--max-output-mb", "1"]);
    let out = run(&small);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("output budget of 1048576 bytes (1 MiB)") && err.contains("--max-output-mb"), "{err}");
    assert_eq!(std::fs::read(&target).unwrap(), b"old");
    assert!(shadow_volume::bake::atomic::stray_temp_files(&target).unwrap().is_empty());
    // The same bake fits the default budget, and is bigger than the small one.
    ok(&args);
    assert!(std::fs::metadata(&target).unwrap().len() > 1 << 20, "the bake must exceed 1 MiB for this test");
    // --glb gathers the volumes in memory: the budget bounds it too.
    let glb = dir.path().join("big.glb");
    let mut gathered = small.clone();
    gathered.splice(2..4, ["--glb", s(&glb)]);
    let out = run(&gathered);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--max-output-mb") && !glb.exists(), "{}", stderr(&out));
    // A budget of 0 MiB is not a budget.
    assert_eq!(run(&["bake", s(&bunny), "--light", "point:0,1,0", "--max-output-mb", "0"]).status.code(), Some(2));
}

/// Every variable `--shard auto` reads, cleared in the children so the test's own environment
/// (a CI job inside a scheduler) cannot leak in.
const SCHEDULER_VARS: [&str; 7] = [
    "JOB_COMPLETION_INDEX",
    "SHADOW_VOLUME_SHARD_COUNT",
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_COUNT",
    "SLURM_ARRAY_TASK_MIN",
    "SLURM_ARRAY_TASK_MAX",
    "SLURM_ARRAY_TASK_STEP",
];

/// Environment variables for a child.
type Vars = Vec<(&'static str, String)>;

fn command(args: &[&str], vars: &[(&str, String)]) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_shadow-volume"));
    command.args(args);
    for var in SCHEDULER_VARS {
        command.env_remove(var);
    }
    command.envs(vars.iter().map(|(k, v)| (k, v)));
    command
}

/// A job array run locally: N bakes side by side, each with only its scheduler's variables and
/// the same command line, writing `-o shard-{shard}.svol`; merged in index order, the shards
/// are the unsharded bake byte for byte.
#[test]
fn job_array_shards_merge_to_the_unsharded_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let lights = seven_lights(dir.path());
    let bunny = fixture("bunny.obj");
    let whole = dir.path().join("whole.svol");
    ok(&["bake", s(&bunny), "--lights", s(&lights), "-o", s(&whole), "--quiet"]);
    let whole = std::fs::read(&whole).unwrap();
    const N: usize = 3;
    // Kubernetes: JOB_COMPLETION_INDEX 0..N, the count given; Slurm: --array=5-7 (ids from MIN).
    type Scheduler = (&'static str, &'static str, fn(usize) -> Vars);
    let schedulers: [Scheduler; 3] = [
        ("k8s", "auto/3", |i| vec![("JOB_COMPLETION_INDEX", i.to_string())]),
        ("k8s-env", "auto", |i| {
            vec![("JOB_COMPLETION_INDEX", i.to_string()), ("SHADOW_VOLUME_SHARD_COUNT", N.to_string())]
        }),
        ("slurm", "auto", |i| {
            vec![
                ("SLURM_ARRAY_TASK_ID", (5 + i).to_string()),
                ("SLURM_ARRAY_TASK_COUNT", N.to_string()),
                ("SLURM_ARRAY_TASK_MIN", "5".into()),
                ("SLURM_ARRAY_TASK_MAX", "7".into()),
            ]
        }),
    ];
    for (name, shard, vars) in schedulers {
        let pattern = dir.path().join(format!("{name}-{{shard}}.svol"));
        let args = ["bake", s(&bunny), "--lights", s(&lights), "--shard", shard, "-o", s(&pattern), "--json"];
        let children: Vec<_> =
            (0..N).map(|i| command(&args, &vars(i)).stdout(Stdio::piped()).spawn().unwrap()).collect();
        let mut shards = Vec::new();
        for (i, child) in children.into_iter().enumerate() {
            let out = child.wait_with_output().unwrap();
            assert!(out.status.success(), "{name} task {i}: {}", stderr(&out));
            let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            assert_eq!(summary["shard"]["index"], i, "{name}");
            assert_eq!(summary["shard"]["count"], N, "{name}");
            shards.push(dir.path().join(format!("{name}-{i}.svol")));
        }
        let merged = dir.path().join(format!("{name}-merged.svol"));
        let mut merge = vec!["merge", s(&merged)];
        merge.extend(shards.iter().map(|p| s(p)));
        ok(&merge);
        assert!(std::fs::read(&merged).unwrap() == whole, "{name}: the merge differs from the unsharded bake");
    }

    // Missing or invalid variables: exit 2, one line naming the variable, nothing written.
    let out = dir.path().join("x-{shard}.svol");
    let cases: [(&str, Vars, &str); 6] = [
        ("auto/3", vec![], "JOB_COMPLETION_INDEX"),
        ("auto", vec![("JOB_COMPLETION_INDEX", "1".into())], "SHADOW_VOLUME_SHARD_COUNT"),
        ("auto/3", vec![("JOB_COMPLETION_INDEX", "one".into())], "\"one\""),
        ("auto/3", vec![("JOB_COMPLETION_INDEX", "3".into())], "shard 3 of 3"),
        (
            "auto",
            vec![("SLURM_ARRAY_TASK_ID", "2".into()), ("SLURM_ARRAY_TASK_MIN", "1".into())],
            "SLURM_ARRAY_TASK_COUNT",
        ),
        ("auto", vec![("SLURM_ARRAY_TASK_ID", "0".into()), ("JOB_COMPLETION_INDEX", "0".into())], "both"),
    ];
    for (shard, vars, expect) in cases {
        let result = command(&["bake", s(&bunny), "--lights", s(&lights), "--shard", shard, "-o", s(&out)], &vars)
            .output()
            .unwrap();
        assert_eq!(result.status.code(), Some(2), "{shard} {vars:?}");
        let err = stderr(&result);
        assert!(err.contains(expect) && err.lines().count() == 1, "{shard} {vars:?}: {err}");
    }
    // {shard} without --shard is refused rather than written literally.
    let result = command(&["bake", s(&bunny), "--lights", s(&lights), "-o", s(&out)], &[]).output().unwrap();
    assert_eq!(result.status.code(), Some(2));
    assert!(stderr(&result).contains("{shard}"), "{}", stderr(&result));
    assert_eq!(
        std::fs::read_dir(dir.path())
            .unwrap()
            .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().starts_with("x-"))
            .count(),
        0
    );
}

#[test]
fn inspect_exit_codes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b.svol");
    ok(&["bake", s(&fixture("bunny.obj")), "--light", "point:0,1,0", "--light", "dir:0,-1,0", "-o", s(&path), "-q"]);
    let out = run(&["inspect", s(&path)]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("entry 1") && text.contains("checksum"), "{text}");
    let out = run(&["inspect", s(&path), "--json"]);
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(value["valid"], true);
    assert_eq!(value["entry_count"], 2);
    assert_eq!(value["entries"][1]["light"], serde_json::json!([0.0, 1.0, 0.0, 0.0]));

    // Any single flipped byte makes the file invalid: header, table, data, padding, last byte.
    let good = std::fs::read(&path).unwrap();
    for at in [0, 9, 30, 60, 64 + 5, 64 + 128 + 90, good.len() / 2, good.len() - 1] {
        let mut bytes = good.clone();
        bytes[at] ^= 0x01;
        let bad = dir.path().join(format!("bad{at}.svol"));
        std::fs::write(&bad, bytes).unwrap();
        let out = run(&["inspect", s(&bad)]);
        assert_eq!(out.status.code(), Some(1), "byte {at}: {}", stderr(&out));
        assert!(stderr(&out).contains(&format!("bad{at}.svol: invalid: byte ")), "{}", stderr(&out));
    }
    let truncated = dir.path().join("short.svol");
    std::fs::write(&truncated, &good[..good.len() - 64]).unwrap();
    assert_eq!(run(&["inspect", s(&truncated)]).status.code(), Some(1));
    let out = run(&["inspect", s(&truncated), "--json"]);
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((value["valid"].clone(), value["readable"].clone()), (false.into(), true.into()));

    // Unreadable: missing, or a directory.
    let out = run(&["inspect", s(&dir.path().join("missing.svol"))]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("missing.svol"), "{}", stderr(&out));
    let folder = dir.path().join("folder.svol");
    std::fs::create_dir(&folder).unwrap();
    assert_eq!(run(&["inspect", s(&folder)]).status.code(), Some(2));

    // A .svol under another name is recognised by its magic; meshes still inspect as before.
    let renamed = dir.path().join("bake.bin");
    std::fs::copy(&path, &renamed).unwrap();
    assert!(String::from_utf8_lossy(&ok(&["inspect", s(&renamed)]).stdout).contains("svol version 4"));
    let out = ok(&["inspect", s(&fixture("bunny.obj")), "--json"]);
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((value["triangles"].clone(), value["closed"].clone()), (3674.into(), true.into()));
}

#[test]
fn json_and_toml_lights_files_bake_the_same_file() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("l.json");
    let toml = dir.path().join("l.toml");
    std::fs::write(
        &json,
        r#"{"lights": [{"kind": "point", "position": [0, 1, 0], "range": 2.5}, {"kind": "dir", "direction": [1, -2, 0]}]}"#,
    )
    .unwrap();
    std::fs::write(
        &toml,
        "[[lights]]\nkind = \"point\"\nposition = [0, 1, 0]\nrange = 2.5\n\n[[lights]]\nkind = \"dir\"\ndirection = [1, -2, 0]\n",
    )
    .unwrap();
    let (a, b, c) = (dir.path().join("a.svol"), dir.path().join("b.svol"), dir.path().join("c.svol"));
    let bunny = fixture("bunny.obj");
    ok(&["bake", s(&bunny), "--lights", s(&json), "-o", s(&a), "-q"]);
    ok(&["bake", s(&bunny), "--lights", s(&toml), "-o", s(&b), "-q"]);
    // The same lights on the command line (range via --range: it applies to point lights only).
    ok(&["bake", s(&bunny), "--light", "point:0,1,0", "--light", "dir:1,-2,0", "--range", "2.5", "-o", s(&c), "-q"]);
    let bytes = std::fs::read(&a).unwrap();
    assert_eq!(bytes, std::fs::read(&b).unwrap());
    assert_eq!(bytes, std::fs::read(&c).unwrap());
    let file = SvolFile::open(&a).unwrap();
    let expected = [
        Light::point(Vec3::Y).unwrap().with_range(2.5).unwrap(),
        Light::directional(Vec3::new(1.0, -2.0, 0.0)).unwrap(),
    ];
    assert_eq!(file.entries().map(|e| e.light()).collect::<Vec<_>>(), expected);
}

#[test]
fn bad_lights_files_are_named_with_the_entry() {
    let dir = tempfile::tempdir().unwrap();
    let bunny = fixture("bunny.obj");
    let good = r#"{"kind": "point", "position": [0, 1, 0]}"#;
    let cases: [(&str, String, &str); 7] = [
        ("a.json", format!(r#"[{good}, {{"kind": "point", "position": [0, 1]}}]"#), "light 1"),
        ("b.json", format!(r#"[{good}, {good}, {{"kind": "lamp", "position": [0, 1, 0]}}]"#), "light 2"),
        ("c.json", format!(r#"[{good}, {{"kind": "dir", "direction": [0, -1, 0], "range": 1}}]"#), "light 1"),
        ("d.json", "[{\"kind\": ".into(), "line 1"),
        ("e.toml", "[[lights]]\nkind = \"point\"\nposition = [0, nan, 0]\n".into(), "light 0"),
        ("f.toml", "[[lights]]\nkind = \"point\"\nposition = [0, 1, 0]\nrange = 0\n".into(), "light 0"),
        ("g.yaml", "- kind: point".into(), ".json or .toml"),
    ];
    for (name, text, expect) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let out = run(&["bake", s(&bunny), "--lights", s(&path)]);
        assert_eq!(out.status.code(), Some(2), "{name}");
        let err = stderr(&out);
        assert!(err.contains(name) && err.contains(expect), "{name}: {err}");
        assert_eq!(err.lines().count(), 1, "{name}: one line: {err}");
    }
    let out = run(&["bake", s(&bunny), "--lights", s(&dir.path().join("none.json"))]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("none.json"));
    // No light at all.
    assert_eq!(run(&["bake", s(&bunny)]).status.code(), Some(2));
}

#[test]
fn glb_has_one_finite_mesh_per_light() {
    let dir = tempfile::tempdir().unwrap();
    let glb = dir.path().join("v.glb");
    let out = ok(&[
        "bake",
        s(&fixture("bunny.obj")),
        "--light",
        "point:0.1,0.4,0.05",
        "--light",
        "dir:0.2,-1,0.1",
        "--light",
        "point:0,0.3,0.3",
        "--range",
        "1",
        "--glb",
        s(&glb),
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["output"]["glb"]["nodes"], 3);
    assert_eq!(summary["lights"].as_array().unwrap().len(), 3);
    let bytes = std::fs::read(&glb).unwrap();
    let gltf = gltf::Gltf::from_slice(&bytes).unwrap();
    assert_eq!(gltf.meshes().count(), 3);
    assert_eq!(gltf.nodes().filter(|n| n.mesh().is_some()).count(), 3);
    let blob = gltf.blob.as_deref().unwrap();
    for mesh in gltf.meshes() {
        for primitive in mesh.primitives() {
            let reader = primitive.reader(|_| Some(blob));
            let positions: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
            assert!(!positions.is_empty());
            assert!(positions.iter().flatten().all(|c| c.is_finite()));
            let indices: Vec<u32> = reader.read_indices().unwrap().into_u32().collect();
            assert!(indices.len().is_multiple_of(3) && indices.iter().all(|&i| (i as usize) < positions.len()));
        }
    }
}

/// A big closed torus as OBJ text.
fn write_torus_obj(path: &Path, triangles: usize) {
    let mesh = shadow_volume::mesh::shapes::large_torus(triangles);
    let mut text = String::with_capacity(mesh.triangles().len() * 40);
    for p in mesh.positions() {
        writeln!(text, "v {} {} {}", p.x, p.y, p.z).unwrap();
    }
    for t in mesh.triangles() {
        writeln!(text, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1).unwrap();
    }
    std::fs::write(path, text).unwrap();
}

#[test]
fn killed_bakes_leave_the_old_file_or_the_new_one() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("torus.obj");
    write_torus_obj(&mesh, 300_000);
    let target = dir.path().join("big.svol");
    // The old file: a valid small bake.
    ok(&["bake", s(&fixture("bunny.obj")), "--light", "point:0,1,0", "-o", s(&target), "-q"]);
    let old = std::fs::read(&target).unwrap();
    let lights: Vec<String> =
        (0..12).map(|k| format!("point:{},5,{}", (k as f32).cos() * 3.0, (k as f32).sin())).collect();
    let mut args = vec!["bake", s(&mesh), "-o", s(&target), "-q"];
    for light in &lights {
        args.extend(["--light", light.as_str()]);
    }
    // One complete run into another file gives the new content (the writer is deterministic).
    let reference = dir.path().join("reference.svol");
    let mut reference_args = args.clone();
    reference_args[3] = s(&reference);
    let start = Instant::now();
    ok(&reference_args);
    let full = start.elapsed();
    let new = std::fs::read(&reference).unwrap();
    assert_ne!(old, new);

    let mut seed = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64 | 1;
    println!("seed {seed}, full run {full:?}");
    let mut killed_early = 0;
    for _ in 0..6 {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        // Aim at the later part of the run, where the file is written.
        let fraction = 0.3 + 0.75 * (seed % 1000) as f64 / 1000.0;
        let mut child = Command::new(env!("CARGO_BIN_EXE_shadow-volume"))
            .args(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_secs_f64(full.as_secs_f64() * fraction));
        let finished = child.try_wait().unwrap().is_some();
        child.kill().unwrap_or(()); // SIGKILL on Unix
        child.wait().unwrap();
        killed_early += usize::from(!finished);
        let now = std::fs::read(&target).unwrap();
        assert!(now == old || now == new, "torn file of {} bytes after a kill at {fraction:.2} of the run", now.len());
        SvolFile::open(&target).unwrap();
        // Start each run from the old content again, and clear what the killed writer left.
        std::fs::write(&target, &old).unwrap();
        for stray in shadow_volume::bake::atomic::stray_temp_files(&target).unwrap() {
            std::fs::remove_file(stray).unwrap();
        }
    }
    println!("{killed_early} of 6 runs were killed before they finished");
}

/// Stage timings are opt-in in the library; `bake --json` opts in and reports them per light.
#[test]
fn bake_json_reports_per_light_stage_timings() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bunny.svol");
    let bunny = fixture("bunny.obj");
    let out = ok(&["bake", s(&bunny), "--light", "point:0.3,4,0.2", "-o", s(&path), "--json"]);
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let timings = &value["lights"][0]["timings_ms"];
    for stage in ["facing", "silhouette", "extrude"] {
        assert!(timings[stage].as_f64().is_some_and(|ms| ms >= 0.0), "{stage}: {timings}");
    }
}

/// `--threads N` sets the bake's worker threads, and `RAYON_NUM_THREADS` does when it is absent
/// (`--threads` wins); `--json` reports the count with the per-light timings, so a one-thread
/// figure can be taken from the command line. The file does not depend on the thread count.
#[test]
fn bake_threads_are_honoured_and_reported() {
    let dir = tempfile::tempdir().unwrap();
    let bunny = fixture("bunny.obj");
    let lights = ["--light", "point:0.3,4,0.2", "--light", "point:-2,3,1", "--light", "dir:0.2,-1,0.1"];
    let bake = |name: &str, threads: Option<&str>, env: Option<&str>| {
        let path = dir.path().join(name);
        let mut args = vec!["bake", s(&bunny), "-o", s(&path), "--json"];
        args.extend_from_slice(&lights);
        if let Some(n) = threads {
            args.extend_from_slice(&["--threads", n]);
        }
        let mut command = command(&args, &[]);
        command.env_remove("RAYON_NUM_THREADS");
        if let Some(n) = env {
            command.env("RAYON_NUM_THREADS", n);
        }
        let out = command.output().unwrap();
        assert!(out.status.success(), "{args:?}: {}", stderr(&out));
        let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        for light in value["lights"].as_array().unwrap() {
            assert!(light["timings_ms"]["extrude"].as_f64().is_some(), "{light}");
        }
        (value["threads"].as_u64(), std::fs::read(&path).unwrap())
    };
    let (one, one_bytes) = bake("one.svol", Some("1"), None);
    let (three, three_bytes) = bake("three.svol", Some("3"), Some("1"));
    let (from_env, env_bytes) = bake("env.svol", None, Some("1"));
    let (env_two, _) = bake("env2.svol", None, Some("2"));
    assert_eq!((one, three, from_env, env_two), (Some(1), Some(3), Some(1), Some(2)));
    assert!(one_bytes == three_bytes && one_bytes == env_bytes, "the bake depends on the thread count");
    let zero = run(&["bake", s(&bunny), "--light", "point:0,4,0", "--threads", "0"]);
    assert!(!zero.status.success() && stderr(&zero).contains("--threads"), "{}", stderr(&zero));
}

/// SIGTERM, SIGINT or SIGHUP in the middle of a bake removes its temporary file: the old output
/// is intact, nothing is left next to it, and the exit status is 128 + the signal's number.
#[cfg(unix)]
#[test]
fn sigterm_and_sigint_during_a_bake_remove_the_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("torus.obj");
    write_torus_obj(&mesh, 200_000);
    let target = dir.path().join("big.svol");
    std::fs::write(&target, b"old bake").unwrap();
    // Many lights on one thread, z-pass (sides only): seconds of work but a small output.
    let lights: Vec<String> =
        (0..600).map(|k| format!("point:{},5,{}", (k as f32).cos() * 3.0, (k as f32).sin())).collect();
    let mut args = vec!["bake", s(&mesh), "-o", s(&target), "-q", "--threads", "1", "--caps", "zpass"];
    for light in &lights {
        args.extend(["--light", light.as_str()]);
    }
    for (signal, status) in [("TERM", 143), ("INT", 130), ("HUP", 129)] {
        let mut child = command(&args, &[]).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
        // The temporary file exists from before the first volume until the commit.
        let start = Instant::now();
        while shadow_volume::bake::atomic::stray_temp_files(&target).unwrap().is_empty() {
            assert!(child.try_wait().unwrap().is_none(), "the bake ended before it started writing");
            assert!(start.elapsed() < Duration::from_secs(120), "no temporary file after 2 minutes");
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(Duration::from_millis(50));
        assert!(child.try_wait().unwrap().is_none(), "the bake finished before the signal: make it longer");
        let sent = Command::new("kill").args([&format!("-{signal}"), &child.id().to_string()]).status().unwrap();
        assert!(sent.success());
        let out = child.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(status), "SIG{signal}: {:?} {}", out.status, stderr(&out));
        assert!(stderr(&out).contains("interrupted"), "{}", stderr(&out));
        assert_eq!(std::fs::read(&target).unwrap(), b"old bake", "SIG{signal}: the old output is intact");
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left.len(), 2, "SIG{signal}: only the mesh and the old bake remain: {left:?}");
    }
}

/// A bake clears the temporary files of its target left by writers that are gone (Linux, by
/// their pid), and keeps those of live ones.
#[cfg(target_os = "linux")]
#[test]
fn a_later_bake_clears_stale_temporary_files() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("x.svol");
    let mut gone = Command::new("true").spawn().unwrap();
    let dead_pid = gone.id();
    gone.wait().unwrap();
    let stale = dir.path().join(format!(".x.svol.tmp.{dead_pid}.0"));
    let live = dir.path().join(format!(".x.svol.tmp.{}.0", std::process::id()));
    let other = dir.path().join(format!(".y.svol.tmp.{dead_pid}.0"));
    for path in [&stale, &live, &other] {
        std::fs::write(path, b"partial").unwrap();
    }
    ok(&["bake", s(&fixture("bunny.obj")), "--light", "point:0,1,0", "-o", s(&target), "-q"]);
    SvolFile::open(&target).unwrap();
    assert!(!stale.exists(), "the dead writer's temporary file is cleared");
    assert!(live.exists(), "a live writer's temporary file is kept");
    assert!(other.exists(), "another target's temporary file is not this bake's to clear");
}
