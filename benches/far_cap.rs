//! Compact far caps against full ones, side by side in one run: far-cap triangles against the
//! silhouette's edge count, and z-fail build time in both layouts, on the fixtures and on any
//! extra meshes named in `SHADOW_VOLUME_SCANS` (paths separated by `:`, e.g. CGAL's scans).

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
        let (mut s1, mut s2, mut s3, mut s4) =
            (VolumeScratch::new(), VolumeScratch::new(), VolumeScratch::new(), VolumeScratch::new());
        let (mut v1, mut v2) = (VolumeBuffers::new(), VolumeBuffers::new());
        let (mut i1, mut i2) = (VolumeIndexBuffer::new(), VolumeIndexBuffer::new());
        let a = caster.build(&light, &compact, &mut s1, &mut v1).unwrap();
        let b = caster.build(&light, &full, &mut s2, &mut v2).unwrap();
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
        common::print_ratios(
            &format!("{name}: z-fail build, one point light, 1 thread"),
            21,
            &mut [
                ("CPU layout, full far cap", &mut || {
                    black_box(caster.build(&light, &full, &mut s2, &mut v2).unwrap());
                }),
                ("CPU layout, compact far cap", &mut || {
                    black_box(caster.build(&light, &compact, &mut s1, &mut v1).unwrap());
                }),
                ("GPU indices, full far cap", &mut || {
                    black_box(caster.build_indices(&light, &full, &mut s4, &mut i2).unwrap());
                }),
                ("GPU indices, compact far cap", &mut || {
                    black_box(caster.build_indices(&light, &compact, &mut s3, &mut i1).unwrap());
                }),
            ],
        );
        c.bench_function(&format!("{name}/zfail compact"), |bench| {
            bench.iter(|| black_box(caster.build(&light, &compact, &mut s1, &mut v1).unwrap()))
        });
        c.bench_function(&format!("{name}/zfail full"), |bench| {
            bench.iter(|| black_box(caster.build(&light, &full, &mut s2, &mut v2).unwrap()))
        });
    }
}

criterion_group!(benches, far_cap);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
