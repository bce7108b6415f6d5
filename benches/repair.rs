//! A repaired scan cast one-sided against the original cast two-sided, side by side in one run:
//! side + cap triangles (the fill proxy) and z-fail build time, for one light.
//!
//! Scans: `fixtures/elephant-with-holes.off`, and the open scans of Debian's `libcgal-demo` when
//! `SHADOW_VOLUME_CGAL_MESHES` names its `data/meshes` folder (`apt-get download libcgal-demo`,
//! `dpkg -x`, then unpack `usr/share/doc/libcgal-dev/data.tar.gz`; they are not in the repository).
//! A scan whose repair leaves a hole open stays two-sided (the caster never guesses), and the
//! table says so.

mod common;

use std::path::PathBuf;

use criterion::{Criterion, criterion_group};
use shadow_volume::Casting;
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::repair::{RepairOptions, repair};
use shadow_volume::mesh::{Mesh, load_path, weld};
use shadow_volume::verify::run::default_light;
use shadow_volume::volume::{Caps, VolumeBuffers};

/// Open scans from libcgal-demo whose holes are all simple, and the one with refused loops.
const CGAL_SCANS: [&str; 5] = ["ChineseDragon-10kv", "lion-head", "mannequin-devil", "blade", "lion"];

fn scans() -> Vec<(String, Mesh)> {
    let mut paths = vec![(
        "elephant-with-holes".to_string(),
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/elephant-with-holes.off"),
    )];
    if let Some(dir) = std::env::var_os("SHADOW_VOLUME_CGAL_MESHES") {
        for name in CGAL_SCANS {
            paths.push((name.to_string(), PathBuf::from(&dir).join(format!("{name}.off"))));
        }
    }
    paths
        .into_iter()
        .filter_map(|(name, path)| {
            let raw = load_path(&path).map_err(|e| eprintln!("skipping {name}: {e}")).ok()?;
            Some((name, weld::weld(&raw, weld::Weld::Exact).unwrap().mesh))
        })
        .collect()
}

fn repaired_against_two_sided(c: &mut Criterion) {
    for (name, original) in scans() {
        let (repaired, report) = repair(&original, &RepairOptions::default());
        let light = default_light(&original.bounds()).unwrap();
        let two_sided = VolumeOptions { casting: Casting::TwoSided, caps: Caps::ZFail, ..Default::default() };
        let auto = VolumeOptions { casting: Casting::Auto, ..two_sided };
        let (before, after) = (ShadowCaster::new(&original), ShadowCaster::new(&repaired));
        let (mut scratch, mut volume) = (VolumeScratch::new(), VolumeBuffers::new());
        let before_stats = before.build(&light, &two_sided, &mut scratch, &mut volume).unwrap();
        let after_stats = after.build(&light, &auto, &mut scratch, &mut volume).unwrap();
        let total =
            |s: &shadow_volume::caster::VolumeStats| s.side_triangles + s.far_cap_triangles + s.near_cap_triangles;
        println!(
            "\n{name}: {} triangles, repair filled {} holes (+{} triangles), refused {}, flipped {}",
            original.triangles().len(),
            report.holes_filled,
            report.triangles_added,
            report.holes_refused.len(),
            report.faces_flipped
        );
        for (label, s) in [("original, two-sided", &before_stats), ("repaired, auto", &after_stats)] {
            println!(
                "  {label:<22} {:?}: {} side + {} far cap + {} near cap = {} triangles ({:.3}x of two-sided)",
                s.casting,
                s.side_triangles,
                s.far_cap_triangles,
                s.near_cap_triangles,
                total(s),
                total(s) as f64 / total(&before_stats) as f64
            );
        }
        let (mut scratch_a, mut volume_a) = (VolumeScratch::new(), VolumeBuffers::new());
        let (mut scratch_b, mut volume_b) = (VolumeScratch::new(), VolumeBuffers::new());
        common::print_ratios(
            &format!("{name}: z-fail build"),
            200,
            &mut [
                ("original, two-sided", &mut || {
                    before.build(&light, &two_sided, &mut scratch_a, &mut volume_a).unwrap();
                }),
                ("repaired, auto", &mut || {
                    after.build(&light, &auto, &mut scratch_b, &mut volume_b).unwrap();
                }),
            ],
        );

        let mut group = c.benchmark_group(format!("repair/{name}"));
        group.sample_size(30);
        group.bench_function("z-fail build, original two-sided", |b| {
            b.iter(|| before.build(&light, &two_sided, &mut scratch, &mut volume).unwrap())
        });
        group.bench_function("z-fail build, repaired auto", |b| {
            b.iter(|| after.build(&light, &auto, &mut scratch, &mut volume).unwrap())
        });
        group.bench_function("repair (orient, fill, orient)", |b| {
            b.iter(|| repair(&original, &RepairOptions::default()))
        });
        group.finish();
    }
}

criterion_group!(benches, repaired_against_two_sided);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
