//! One closure check for every user: `volume::check_closed` in the library, the `testing`
//! checks built on it, and `inspect FILE.svol`, which refuses a z-fail volume with a hole.

use glam::Vec3;
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::shapes;
use shadow_volume::volume::{OpenEdge, VolumeBuffers, VolumeRanges, check_closed};

/// `volume` without the last triangle of its near cap.
fn without_last_triangle(volume: &VolumeBuffers) -> (VolumeBuffers, [u32; 3]) {
    let r = volume.ranges();
    assert!(r.near_cap_indices >= 3, "a z-fail volume has a near cap");
    let mut indices = volume.indices().to_vec();
    let removed: [u32; 3] = indices.split_off(indices.len() - 3).try_into().unwrap();
    let ranges = VolumeRanges { near_cap_indices: r.near_cap_indices - 3, ..r };
    (VolumeBuffers::from_parts(volume.vertices().to_vec(), indices, ranges).unwrap(), removed)
}

/// The open edge a hole of exactly `removed` leaves, if nothing else is open: the smallest of
/// its edges, in excess the other way round.
fn expected_open_edge(removed: [u32; 3]) -> OpenEdge {
    let edges = [0, 1, 2].map(|k| (removed[k], removed[(k + 1) % 3]));
    let (from, to) = edges.into_iter().min_by_key(|&(a, b)| (a.min(b), a.max(b))).unwrap();
    OpenEdge { a: from.min(to), b: from.max(to), balance: if from < to { -1 } else { 1 } }
}

fn torus_volume() -> VolumeBuffers {
    let caster = ShadowCaster::new(&shapes::torus(1.0, 0.3, 24, 12));
    let light = Light::point(Vec3::new(0.4, 2.5, 0.3)).unwrap();
    let mut volume = VolumeBuffers::new();
    caster.build(&light, &VolumeOptions::zfail(), &mut VolumeScratch::new(), &mut volume).unwrap();
    volume
}

#[test]
fn a_missing_triangle_is_reported_by_the_library() {
    let volume = torus_volume();
    assert_eq!(check_closed(volume.indices()), Ok(()));
    let (holed, removed) = without_last_triangle(&volume);
    let open = check_closed(holed.indices()).unwrap_err();
    assert_eq!(open, expected_open_edge(removed));
    assert!(open.to_string().contains(&format!("between volume vertices {} and {}", open.a, open.b)), "{open}");
}

#[cfg(feature = "proptest")]
#[test]
fn the_testing_checks_report_the_same_edge() {
    use shadow_volume::testing::{VolumeDefect, check_closed};
    let volume = torus_volume();
    assert!(check_closed(&volume).is_ok());
    let (holed, removed) = without_last_triangle(&volume);
    let expected = expected_open_edge(removed);
    match check_closed(&holed) {
        Err(VolumeDefect::Open { a, b, balance }) => assert_eq!(OpenEdge { a, b, balance }, expected),
        other => panic!("expected an open edge, got {other:?}"),
    }
}

#[cfg(feature = "cli")]
mod cli {
    use std::path::{Path, PathBuf};
    use std::process::{Command, Output};

    use shadow_volume::bake::svol::{EntryToWrite, SvolFile, write_svol};

    use super::*;

    fn inspect(path: &Path) -> Output {
        Command::new(env!("CARGO_BIN_EXE_shadow-volume")).arg("inspect").arg(path).output().expect("the binary runs")
    }

    #[test]
    fn inspect_refuses_a_bake_whose_z_fail_volume_has_a_hole() {
        let dir = tempfile::tempdir().unwrap();
        let fixture = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/bunny.obj");
        let baked = dir.path().join("bunny.svol");
        let out = Command::new(env!("CARGO_BIN_EXE_shadow-volume"))
            .args(["bake", fixture.to_str().unwrap(), "--light", "point:0.2,1.5,0.1", "-q", "-o"])
            .arg(&baked)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let file = SvolFile::open(&baked).unwrap();
        let entry = file.entry(0).unwrap();
        let options = entry.options();
        let (holed, removed) = without_last_triangle(&entry.to_volume_buffers());
        let write = |name: &str, volume: &VolumeBuffers| {
            let path = dir.path().join(name);
            let entries = [EntryToWrite { mesh_hash: entry.mesh_hash(), light: entry.light(), options, volume }];
            write_svol(std::fs::File::create(&path).unwrap(), &entries).unwrap();
            path
        };

        // The same entry written back is valid; with one triangle less it is not.
        let intact = write("intact.svol", &entry.to_volume_buffers());
        assert_eq!(inspect(&intact).status.code(), Some(0));
        let out = inspect(&write("holed.svol", &holed));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        let open = expected_open_edge(removed);
        let expected = format!(
            "holed.svol: invalid: entry 0: the z-fail volume is not closed: the edge between volume vertices {} and {} is unmatched (balance {})",
            open.a, open.b, open.balance
        );
        assert!(stderr.contains(&expected), "{stderr}");
        let out = Command::new(env!("CARGO_BIN_EXE_shadow-volume"))
            .args(["inspect", "--json"])
            .arg(dir.path().join("holed.svol"))
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1));
        let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(
            (&value["valid"], &value["readable"], &value["entry"]),
            (&false.into(), &true.into(), &0.into()),
            "{value}"
        );
    }
}
