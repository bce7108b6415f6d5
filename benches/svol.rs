//! Loading a ~100 MB bake (open + validate + view) against reading the same file's bytes.
//! Target: load within 1.5× of `std::fs::read`.

use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group};
use shadow_volume::Light;
use shadow_volume::bake::svol::{BakeOptions, Caps, EntryToWrite, SvolFile, save_svol_atomic};
use shadow_volume::volume::{VolumeBuffers, VolumeRanges};

/// A synthetic volume of about `mb` megabytes: a quad strip of side triangles plus caps.
fn synthetic(mb: usize, seed: u32) -> VolumeBuffers {
    // Per vertex: 16 bytes, plus about 3.75 indices of 4 bytes (sides and caps).
    let vertex_count = mb * (1 << 20) / 31;
    let vertices: Vec<[f32; 4]> = (0..vertex_count)
        .map(|i| {
            let t = (i as u32 ^ seed) as f32 * 1e-3;
            [t.sin(), t.cos(), t, (i % 2) as f32]
        })
        .collect();
    let tri = |i: u32| [i, i + 1, i + 2];
    let n = vertex_count as u32 - 2;
    let sides: Vec<u32> = (0..n).flat_map(tri).collect();
    let caps: Vec<u32> = (0..n / 4).flat_map(|i| tri(4 * i)).collect();
    let half = (caps.len() / 6 * 3) as u32;
    let ranges = VolumeRanges {
        side_indices: sides.len() as u32,
        far_cap_indices: half,
        near_cap_indices: caps.len() as u32 - half,
    };
    let indices = [sides, caps].concat();
    VolumeBuffers::from_parts(vertices, indices, ranges).unwrap()
}

fn write_bake(path: &Path) -> u64 {
    let volumes: Vec<VolumeBuffers> = (0..4).map(|k| synthetic(25, k)).collect();
    let light = Light::point(glam::Vec3::new(1.0, 3.0, 1.0)).unwrap();
    let options = BakeOptions { caps: Caps::ZFail, ..BakeOptions::default() };
    let entries: Vec<EntryToWrite<'_>> = volumes
        .iter()
        .enumerate()
        .map(|(k, volume)| EntryToWrite { mesh_hash: k as u64, light, options, volume })
        .collect();
    save_svol_atomic(path, &entries).unwrap();
    std::fs::metadata(path).unwrap().len()
}

fn load(path: &Path) -> usize {
    let file = SvolFile::open(path).unwrap();
    file.entries().map(|e| e.vertices().len() + e.indices().len() + e.ranges().zpass().len()).sum()
}

fn read(path: &Path) -> usize {
    std::fs::read(path).unwrap().len()
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.svol");
    let size = write_bake(&path);
    eprintln!("bake: {:.1} MB", size as f64 / 1e6);

    let mut group = c.benchmark_group("svol_100mb");
    group.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(3));
    group.bench_function("fs_read", |b| b.iter(|| black_box(read(&path))));
    group.bench_function("open_validate_view", |b| b.iter(|| black_box(load(&path))));
    group.finish();

    // Interleaved pairs in the same run, so drift on this noisy machine hits both alike.
    let (mut raw, mut loaded) = (Vec::new(), Vec::new());
    for _ in 0..15 {
        let t = Instant::now();
        black_box(read(&path));
        raw.push(t.elapsed());
        let t = Instant::now();
        black_box(load(&path));
        loaded.push(t.elapsed());
    }
    raw.sort();
    loaded.sort();
    let (r, l) = (raw[raw.len() / 2], loaded[loaded.len() / 2]);
    eprintln!(
        "interleaved medians: fs::read {:.2} ms ({:.2} GB/s), load {:.2} ms, ratio {:.3} (target <= 1.5)",
        r.as_secs_f64() * 1e3,
        size as f64 / r.as_secs_f64() / 1e9,
        l.as_secs_f64() * 1e3,
        l.as_secs_f64() / r.as_secs_f64()
    );
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
