//! Compact far caps against full ones, side by side in one run, on the fixtures and on any
//! extra meshes named in `SHADOW_VOLUME_SCANS` (paths separated by `:`, e.g. CGAL's scans):
//! far-cap triangles against the silhouette's edge count, the fragments the z-fail volume pass
//! rasterizes (CPU rasterizer, 512 × 384, the default camera), and z-fail build time in both
//! layouts, with a z-pass build (no caps at all) as the floor that no far cap can go under.
//!
//! `cargo bench --bench far_cap -- nomatch` prints the README's table (`nomatch` skips criterion's
//! own loops).

mod common;

use std::hint::black_box;

use criterion::{Criterion, criterion_group};
use glam::Vec3;
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::{Mesh, load_path, weld};
use shadow_volume::volume::{Caps, FarCap, VolumeBuffers, VolumeIndexBuffer};

fn load(path: &str) -> Mesh {
    weld::weld(&load_path(path).unwrap(), weld::Weld::Exact).unwrap().mesh
}

/// Fragments tested (the fill a GPU pays for) by the whole z-fail volume pass and by its far
/// cap alone, over the caster's and a ground's depth, from the default camera.
#[cfg(feature = "raster")]
fn fragments(caster: &ShadowCaster, volume: &VolumeBuffers) -> (u64, u64) {
    use shadow_volume::verify::compare::{Method, ProjectionKind, View, depth_pass, draw_volume, volume_pass};
    use shadow_volume::verify::raster::Framebuffer;
    use shadow_volume::verify::run::{bounds_radius, default_camera, default_ground_y, ground_quad};
    let bounds = caster.mesh().bounds();
    let radius = bounds_radius(&bounds) as f32;
    let ground = ground_quad(bounds.center(), radius * 60.0, default_ground_y(&bounds)).unwrap();
    let scene = Mesh::merge(&[caster.mesh().clone(), ground]).unwrap();
    let indices: Vec<u32> = scene.triangles().iter().flatten().copied().collect();
    let (eye, target) = default_camera(&bounds);
    let view =
        View::look_at(eye, target, Vec3::Y, 0.8, radius * 0.05, radius * 1000.0, ProjectionKind::ReverseZ, 512, 384);
    let mut fb = Framebuffer::new(view.width, view.height).unwrap();
    depth_pass(&mut fb, &view, scene.positions(), &indices).unwrap();
    let all = volume_pass(&mut fb, &view, volume, Method::ZFail).unwrap();
    let far = &volume.indices()[volume.ranges().far_cap()];
    let far = draw_volume(&mut fb, &view, volume.vertices(), far, Method::ZFail).unwrap();
    (all.fragments_tested, far.fragments_tested)
}

#[cfg(not(feature = "raster"))]
fn fragments(_: &ShadowCaster, _: &VolumeBuffers) -> (u64, u64) {
    (0, 0)
}

fn far_cap(c: &mut Criterion) {
    let mut paths: Vec<String> =
        ["bunny.obj", "elephant.off"].iter().map(|f| format!("{}/fixtures/{f}", env!("CARGO_MANIFEST_DIR"))).collect();
    if let Ok(extra) = std::env::var("SHADOW_VOLUME_SCANS") {
        paths.extend(extra.split(':').filter(|p| !p.is_empty()).map(String::from));
    }
    for path in paths {
        let name = path.rsplit('/').next().unwrap_or(&path).to_string();
        let caster = ShadowCaster::new(&load(&path));
        let bounds = caster.mesh().bounds();
        let (center, radius) = (bounds.center(), bounds.size().length() * 0.5);
        let light = Light::point(center + Vec3::new(0.4, 2.0, 0.3) * radius).unwrap();
        let options = |far_cap| VolumeOptions { caps: Caps::ZFail, far_cap, ..VolumeOptions::default() };
        let (compact, full) = (options(FarCap::Compact), options(FarCap::Full));
        let zpass = VolumeOptions { caps: Caps::ZPass, ..VolumeOptions::default() };
        let (mut s1, mut s2, mut s3, mut s4, mut s5) = (
            VolumeScratch::new(),
            VolumeScratch::new(),
            VolumeScratch::new(),
            VolumeScratch::new(),
            VolumeScratch::new(),
        );
        let (mut v1, mut v2, mut v5) = (VolumeBuffers::new(), VolumeBuffers::new(), VolumeBuffers::new());
        let (mut i1, mut i2) = (VolumeIndexBuffer::new(), VolumeIndexBuffer::new());
        let a = caster.build(&light, &compact, &mut s1, &mut v1).unwrap();
        let b = caster.build(&light, &full, &mut s2, &mut v2).unwrap();
        let (compact_fragments, full_fragments) = (fragments(&caster, &v1), fragments(&caster, &v2));
        println!(
            "\n{name}: {} triangles, {} silhouette edges; far cap {} (compact, {:?}) against {} (full): {:.2} per silhouette edge, {:.1}x fewer; near cap {}",
            caster.mesh().triangles().len(),
            a.silhouette_edges,
            a.far_cap_triangles,
            a.far_cap_fallback,
            b.far_cap_triangles,
            a.far_cap_triangles as f64 / a.silhouette_edges as f64,
            b.far_cap_triangles as f64 / a.far_cap_triangles.max(1) as f64,
            a.near_cap_triangles,
        );
        println!(
            "{name}: z-fail volume pass fragments (512x384): compact {} (far cap {}), full {} (far cap {}); far cap {:.2}x of full",
            compact_fragments.0,
            compact_fragments.1,
            full_fragments.0,
            full_fragments.1,
            compact_fragments.1 as f64 / full_fragments.1.max(1) as f64,
        );
        let medians = common::print_ratios(
            &format!("{name}: z-fail build, one point light, 1 thread"),
            21,
            &mut [
                ("CPU layout, full far cap", &mut || {
                    black_box(caster.build(&light, &full, &mut s2, &mut v2).unwrap());
                }),
                ("CPU layout, compact far cap", &mut || {
                    black_box(caster.build(&light, &compact, &mut s1, &mut v1).unwrap());
                }),
                ("CPU layout, z-pass (no caps: the floor)", &mut || {
                    black_box(caster.build(&light, &zpass, &mut s5, &mut v5).unwrap());
                }),
                ("GPU indices, full far cap", &mut || {
                    black_box(caster.build_indices(&light, &full, &mut s4, &mut i2).unwrap());
                }),
                ("GPU indices, compact far cap", &mut || {
                    black_box(caster.build_indices(&light, &compact, &mut s3, &mut i1).unwrap());
                }),
            ],
        );
        let ratio = |compact: usize, full: usize| medians[compact].as_secs_f64() / medians[full].as_secs_f64();
        println!(
            "{name}: compact / full far cap, same run: index layout {:.2}x ({:.3} / {:.3} ms), CPU layout {:.2}x",
            ratio(4, 3),
            medians[4].as_secs_f64() * 1e3,
            medians[3].as_secs_f64() * 1e3,
            ratio(1, 0),
        );
        cpu_layout_rows(&name, &caster, &light, &compact, &full);
        c.bench_function(&format!("{name}/zfail compact"), |bench| {
            bench.iter(|| black_box(caster.build(&light, &compact, &mut s1, &mut v1).unwrap()))
        });
        c.bench_function(&format!("{name}/zfail full"), |bench| {
            bench.iter(|| black_box(caster.build(&light, &full, &mut s2, &mut v2).unwrap()))
        });
    }
}

/// The CPU-layout build three ways, for the medians that once jumped from about 1 ms to
/// 25–57 ms on armadillo and bunny00 (README, "Far caps and repair, measured"): with reused
/// scratch and buffers as in the table; with fresh ones every round (allocation and first-touch
/// page faults included); and warm, timed right after an untimed build of the same light, so
/// its scratch, map and output are in cache. A gap between the first and the third rows that
/// the instruction counts do not have (callgrind gives compact/full 1.25–1.31x) is cache
/// misses, not work.
fn cpu_layout_rows(name: &str, caster: &ShadowCaster, light: &Light, compact: &VolumeOptions, full: &VolumeOptions) {
    use std::time::{Duration, Instant};
    let rounds = 21;
    let median = |mut samples: Vec<Duration>| {
        samples.sort();
        samples[samples.len() / 2].as_secs_f64() * 1e3
    };
    println!("\n{name}: CPU-layout z-fail build, reused vs fresh vs warm (medians of {rounds} rounds, ms)");
    for (label, options) in [("compact", compact), ("full", full)] {
        let (mut scratch, mut volume) = (VolumeScratch::new(), VolumeBuffers::new());
        let (mut reused, mut fresh, mut warm) = (Vec::new(), Vec::new(), Vec::new());
        caster.build(light, options, &mut scratch, &mut volume).unwrap();
        for _ in 0..rounds {
            let (mut new_scratch, mut new_volume) = (VolumeScratch::new(), VolumeBuffers::new());
            let start = Instant::now();
            black_box(caster.build(light, options, &mut new_scratch, &mut new_volume).unwrap());
            fresh.push(start.elapsed());
            drop((new_scratch, new_volume));
            // Reused storage, but the fresh build just went through the caches in between.
            let start = Instant::now();
            black_box(caster.build(light, options, &mut scratch, &mut volume).unwrap());
            reused.push(start.elapsed());
            caster.build(light, options, &mut scratch, &mut volume).unwrap();
            let start = Instant::now();
            black_box(caster.build(light, options, &mut scratch, &mut volume).unwrap());
            warm.push(start.elapsed());
        }
        let (reused, fresh, warm) = (median(reused), median(fresh), median(warm));
        println!(
            "  {label:<8} reused (after a fresh build) {reused:>8.3}   fresh buffers {fresh:>8.3} ({:.2}x)   warm, back to back {warm:>8.3} ({:.2}x)",
            fresh / reused,
            warm / reused
        );
    }
}

criterion_group!(benches, far_cap);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
