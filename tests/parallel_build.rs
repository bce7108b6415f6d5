//! One light over several threads (`VolumeScratch::parallel`): byte for byte the volume of one
//! thread, in both layouts, on a 1M-face torus and a scan-like mesh of the same size. The GPU
//! layout's indices are written in blocks over the pool (`parallel_index_builds` counts it).
#![cfg(feature = "parallel")]

#[path = "../benches/common/scans.rs"]
mod scans;

use shadow_volume::Light;
use shadow_volume::caster::{Casting, RangeCulling, ShadowCaster, SilhouetteMethod, VolumeOptions, VolumeScratch};
use shadow_volume::glam::Vec3;
use shadow_volume::mesh::{Mesh, shapes};
use shadow_volume::volume::{VolumeBuffers, VolumeIndexBuffer};

fn bits(vertices: &[[f32; 4]]) -> Vec<[u32; 4]> {
    vertices.iter().map(|v| v.map(f32::to_bits)).collect()
}

/// Lights around, inside the hole of, and on the surface of `caster`'s mesh (on a vertex, so
/// the faces around it hold the light in their planes), a directional one and a ranged one.
fn lights(caster: &ShadowCaster) -> Vec<(&'static str, Light)> {
    let on_surface = caster.mesh().positions()[caster.mesh().positions().len() / 3];
    vec![
        ("point above", Light::point(Vec3::new(0.4, 3.0, 0.3)).unwrap()),
        ("point in the hole", Light::point(Vec3::new(0.05, 0.1, -0.02)).unwrap()),
        ("point on a vertex", Light::point(on_surface).unwrap()),
        ("directional", Light::directional(Vec3::new(-0.3, -1.0, 0.2)).unwrap()),
        ("ranged", Light::point(Vec3::new(1.0, 0.2, 0.0)).unwrap().with_range(0.6).unwrap()),
    ]
}

fn assert_parallel_matches_one_thread(mesh: &Mesh) {
    let caster = ShadowCaster::new(mesh);
    let zfail =
        VolumeOptions { silhouette: SilhouetteMethod::Linear, range_cull: RangeCulling::On, ..VolumeOptions::zfail() };
    let options = [
        ("z-fail", zfail),
        ("z-pass", VolumeOptions { silhouette: SilhouetteMethod::Linear, ..VolumeOptions::zpass() }),
        ("two-sided", VolumeOptions { casting: Casting::TwoSided, ..zfail }),
        ("auto", VolumeOptions::zfail()),
    ];
    let mut one = VolumeScratch::new();
    let mut several = VolumeScratch::parallel();
    let (mut cpu_one, mut cpu_several) = (VolumeBuffers::new(), VolumeBuffers::new());
    let (mut gpu_one, mut gpu_several) = (VolumeIndexBuffer::new(), VolumeIndexBuffer::new());
    let mut saw_in_plane = false;
    let mut block_emits_seen = 0;
    for threads in [2, 3] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        for (light_name, light) in lights(&caster) {
            for (option_name, options) in options {
                let case = format!("{light_name}, {option_name}, {threads} threads");
                let expected = caster.build(&light, &options, &mut one, &mut cpu_one).unwrap();
                let got = pool.install(|| caster.build(&light, &options, &mut several, &mut cpu_several)).unwrap();
                assert_eq!(got, expected, "{case}: stats");
                assert_eq!(several.lit_faces(), one.lit_faces(), "{case}: facing");
                assert_eq!(several.silhouette(), one.silhouette(), "{case}: silhouette");
                assert_eq!(cpu_several.ranges(), cpu_one.ranges(), "{case}: ranges");
                assert_eq!(cpu_several.indices(), cpu_one.indices(), "{case}: indices");
                assert_eq!(bits(cpu_several.vertices()), bits(cpu_one.vertices()), "{case}: vertices");
                saw_in_plane |= one.lit_faces().in_plane_count() > 0;

                let expected = caster.build_indices(&light, &options, &mut one, &mut gpu_one).unwrap();
                let block_builds = several.parallel_index_builds();
                let got =
                    pool.install(|| caster.build_indices(&light, &options, &mut several, &mut gpu_several)).unwrap();
                assert_eq!(got, expected, "{case}: GPU stats");
                // The linear path writes its indices in blocks over the pool; one thread never does.
                let in_blocks = several.parallel_index_builds() - block_builds;
                assert_eq!(in_blocks, u64::from(!got.clustered), "{case}: indices written in blocks");
                assert_eq!(one.parallel_index_builds(), 0);
                block_emits_seen += in_blocks;
                assert_eq!(gpu_several.ranges(), gpu_one.ranges(), "{case}: GPU ranges");
                assert_eq!(gpu_several.indices(), gpu_one.indices(), "{case}: GPU indices");
                assert_eq!(bits(gpu_several.extra_vertices()), bits(gpu_one.extra_vertices()), "{case}: GPU extra");
            }
        }
    }
    assert!(saw_in_plane, "a light on a vertex leaves faces in-plane");
    assert!(block_emits_seen >= 2 * 5 * 3, "every linear case of both pools wrote its indices in blocks");
}

#[test]
fn parallel_build_matches_one_thread_on_a_1m_torus() {
    assert_parallel_matches_one_thread(&shapes::large_torus(1_000_000));
}

#[test]
fn parallel_build_matches_one_thread_on_a_scan_like_mesh() {
    assert_parallel_matches_one_thread(&scans::scan_like(&shapes::large_torus(1_000_000), 0x5eed));
}

#[test]
fn parallel_is_off_by_default_and_can_be_switched() {
    let mut scratch = VolumeScratch::new();
    assert!(!scratch.is_parallel());
    scratch.set_parallel(true);
    assert!(scratch.is_parallel());
    assert!(VolumeScratch::parallel().is_parallel());
}

#[test]
fn parallel_build_times_its_stages_when_asked() {
    let caster = ShadowCaster::new(&shapes::large_torus(300_000));
    let light = Light::point(Vec3::new(0.4, 3.0, 0.3)).unwrap();
    let options = VolumeOptions { silhouette: SilhouetteMethod::Linear, timings: true, ..VolumeOptions::zpass() };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let mut volume = VolumeBuffers::new();
    let stats = pool.install(|| caster.build(&light, &options, &mut VolumeScratch::parallel(), &mut volume)).unwrap();
    let timings = stats.timings.expect("timings were asked for");
    assert!(timings.facing > std::time::Duration::ZERO, "300k faces take measurable time to decide");
    assert!(stats.silhouette_edges > 0);
}
