//! A static-light bake: 16 point lights on a 1M-triangle closed torus, `build_many` on 2 threads
//! against 16 sequential `build` calls in the same run, then writing the `.svol` (atomically).
//! Target: `build_many` on 2 idle cores at most ~0.6x the sequential time (it shares nothing but
//! the caster, so only memory bandwidth and other load stand in the way).

mod common;

use std::hint::black_box;

use criterion::{Criterion, criterion_group};
use glam::Vec3;
use shadow_volume::Light;
use shadow_volume::bake::svol::{BakeOptions, EntryToWrite, mesh_hash, save_svol_atomic};
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch, VolumeScratchPool};
use shadow_volume::mesh::shapes;
use shadow_volume::volume::VolumeBuffers;

fn lights() -> Vec<Light> {
    (0..16)
        .map(|k| {
            let a = k as f32 * std::f32::consts::TAU / 16.0;
            Light::point(Vec3::new(4.0 * a.cos(), 3.0 + (k % 4) as f32, 4.0 * a.sin())).unwrap()
        })
        .collect()
}

fn bake(c: &mut Criterion) {
    let mesh = shapes::large_torus(1_000_000);
    let caster = ShadowCaster::new(&mesh);
    let hash = mesh_hash(caster.mesh());
    let lights = lights();
    let options = VolumeOptions::default();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bake.svol");

    let mut scratch = VolumeScratch::new();
    let mut sequential: Vec<VolumeBuffers> = (0..lights.len()).map(|_| VolumeBuffers::new()).collect();
    let mut parallel: Vec<VolumeBuffers> = Vec::new();
    let mut scratch_pool = VolumeScratchPool::new();
    let write = |volumes: &[VolumeBuffers]| {
        let entries: Vec<EntryToWrite<'_>> = lights
            .iter()
            .zip(volumes)
            .map(|(light, volume)| EntryToWrite {
                mesh_hash: hash,
                light: *light,
                options: BakeOptions::default(),
                volume,
            })
            .collect();
        save_svol_atomic(&path, &entries).unwrap();
    };
    pool.install(|| caster.build_many(&lights, &options, &mut scratch_pool, &mut parallel).len());
    write(&parallel);
    let bytes = std::fs::metadata(&path).unwrap().len();
    let written = parallel.clone();

    let mut group = c.benchmark_group("bake_1m_16_lights");
    group.sample_size(10);
    group.bench_function("build_many, 2 threads", |b| {
        b.iter(|| {
            black_box(pool.install(|| caster.build_many(&lights, &options, &mut scratch_pool, &mut parallel).len()))
        })
    });
    group.finish();

    common::print_ratios(
        &format!(
            "16 point lights, {} triangles, z-fail, .svol of {:.0} MB",
            mesh.triangles().len(),
            bytes as f64 / 1e6
        ),
        5,
        &mut [
            ("16 sequential build calls, 1 thread", &mut || {
                for (light, out) in lights.iter().zip(&mut sequential) {
                    black_box(caster.build(light, &options, &mut scratch, out).unwrap());
                }
            }),
            ("build_many, 2 threads", &mut || {
                black_box(
                    pool.install(|| caster.build_many(&lights, &options, &mut scratch_pool, &mut parallel).len()),
                );
            }),
            ("save_svol_atomic (fsync)", &mut || write(&written)),
        ],
    );
}

criterion_group!(benches, bake);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
