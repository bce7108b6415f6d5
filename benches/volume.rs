//! The per-light path on every bench mesh (real scans, the smooth torus and its noisy shuffled
//! twin; see `common::scans`), one light, warm, side by side in one run against streaming
//! passes over the same bytes:
//! - sides (facing + silhouette + extrusion, z-pass) against a read of what the linear path
//!   reads: face planes with their error bounds (20 B per face, as the caster stores them) and
//!   edge records (16 B per edge). Target ≤ 2×.
//! - z-fail (sides and both caps) against a pass that reads those bytes plus the triangles and
//!   positions the caps read, and writes as many bytes as the volume holds. Target ≤ 2×.
//! - the GPU layout (`build_indices`, indices only), z-pass and z-fail, against a read of 16 B per
//!   face plane and per edge record (issue 20: targets ≤ 1.5× and ≤ 2.5×).
//! - clustered and auto against linear; and the silhouette's own size as the floor for any
//!   sublinear method: a read of its edge records and a write of its side triangles' indices
//!   and vertices.
//!
//! Then 16 moving lights with `build_many`. `-- one_light_threads` (feature `parallel`) runs
//! only one light over 1 and 2 threads instead. Run with `RAYON_NUM_THREADS=1` for one thread;
//! `SHADOW_VOLUME_BENCH_TRIANGLES` sizes the procedural meshes, `SHADOW_VOLUME_SCANS` adds scans.

mod common;

use std::hint::black_box;

use common::scans::{self, BenchMesh};
use criterion::{Criterion, criterion_group};
use glam::Vec3;
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, SilhouetteMethod, VolumeOptions, VolumeScratch};
#[cfg(feature = "parallel")]
use shadow_volume::mesh::shapes;
use shadow_volume::volume::{Caps, VolumeBuffers, VolumeIndexBuffer};

/// Per face a plane (x, y, z, offset) and an error bound, as the caster stores them: the same
/// bytes that a linear facing pass reads.
struct FaceBytes {
    components: [Vec<f32>; 4],
    tolerances: Vec<f32>,
}

impl FaceBytes {
    fn new(caster: &ShadowCaster) -> FaceBytes {
        let positions = caster.mesh().positions();
        let planes: Vec<glam::Vec4> = caster
            .mesh()
            .triangles()
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| positions[i as usize]);
                let n = (b - a).cross(c - a);
                n.extend(-n.dot(a))
            })
            .collect();
        let component = |k: usize| planes.iter().map(|p| p[k]).collect();
        let tolerances = planes.iter().map(|p| p.abs().element_sum() * 1e-6).collect();
        FaceBytes { components: [component(0), component(1), component(2), component(3)], tolerances }
    }
}

/// Reads every face plane, bound and edge record once, as a linear silhouette pass must, with
/// independent SIMD lanes so that it runs at memory speed.
fn streaming_sides(faces: &FaceBytes, caster: &ShadowCaster) -> f32 {
    let mut sum = glam::Vec4::ZERO;
    let [x, y, z, d] = &faces.components;
    for k in 0..x.len() {
        sum += glam::Vec4::new(x[k], y[k], z[k], d[k]);
    }
    let mut tolerance_sum = [0.0f32; 8];
    for chunk in faces.tolerances.chunks_exact(8) {
        for k in 0..8 {
            tolerance_sum[k] += chunk[k];
        }
    }
    sum.element_sum() + tolerance_sum.iter().sum::<f32>() + xor_fold(bytemuck::cast_slice(caster.topology().edges()))
}

/// Reads every face plane (16 B: the normal and offset, without the bound) and edge record
/// (16 B) once: the baseline for the GPU layout, whose output is indices alone.
fn streaming_planes_and_records(faces: &FaceBytes, caster: &ShadowCaster) -> f32 {
    let mut sum = glam::Vec4::ZERO;
    let [x, y, z, d] = &faces.components;
    for k in 0..x.len() {
        sum += glam::Vec4::new(x[k], y[k], z[k], d[k]);
    }
    sum.element_sum() + xor_fold(bytemuck::cast_slice(caster.topology().edges()))
}

fn xor_fold(words: &[u64]) -> f32 {
    let bits =
        words.chunks_exact(4).fold([0u64; 4], |acc, x| [acc[0] ^ x[0], acc[1] ^ x[1], acc[2] ^ x[2], acc[3] ^ x[3]]);
    (bits[0] ^ bits[1] ^ bits[2] ^ bits[3]) as f32
}

/// Writes `out` at memory speed (plain vector stores, not a memset the library could not use).
fn streaming_write(out: &mut [u32], seed: u32) {
    for (k, slot) in out.iter_mut().enumerate() {
        *slot = k as u32 ^ seed;
    }
}

/// What the z-fail build reads besides the sides' bytes (the casting faces' triangles and the
/// positions of their vertices), and as many bytes as it writes (indices and vertices).
struct ZFailBytes {
    read: Vec<u64>,
    write: Vec<u32>,
}

impl ZFailBytes {
    fn new(casting_faces: usize, volume: &VolumeBuffers) -> ZFailBytes {
        let mesh_vertices_read = volume.vertices().len() / 2;
        let read_bytes = casting_faces * 12 + mesh_vertices_read * 12;
        let write_words = volume.indices().len() + volume.vertices().len() * 4;
        ZFailBytes { read: vec![1; read_bytes.div_ceil(8)], write: vec![0; write_words] }
    }
}

/// The silhouette's own size, the floor of any method that finds it without scanning the mesh:
/// its records read once, its side triangles (indices and vertices) written once.
struct SilhouetteBytes {
    records: Vec<u64>,
    write: Vec<u32>,
}

impl SilhouetteBytes {
    fn new(silhouette_edges: usize, volume: &VolumeBuffers) -> SilhouetteBytes {
        let sides = volume.ranges().side_indices as usize;
        SilhouetteBytes { records: vec![1; silhouette_edges * 2], write: vec![0; sides + volume.vertices().len() * 4] }
    }
}

/// A point light above the mesh and off its axes, as in the dragon runs.
fn light_above(bench: &BenchMesh) -> Light {
    let bounds = bench.mesh.bounds();
    let size = bounds.size().length();
    Light::point((bounds.min + bounds.max) * 0.5 + Vec3::new(0.2, 1.5, 0.1) * size).unwrap()
}

fn one_mesh(bench: &BenchMesh) {
    let triangles = bench.mesh.triangles().len();
    let caster = ShadowCaster::new(&bench.mesh);
    let face_bytes = FaceBytes::new(&caster);
    let light = light_above(bench);
    let linear_zpass = VolumeOptions { caps: Caps::ZPass, silhouette: SilhouetteMethod::Linear, ..Default::default() };
    let clustered_zpass = VolumeOptions { silhouette: SilhouetteMethod::Clustered, ..linear_zpass };
    let auto_zpass = VolumeOptions { silhouette: SilhouetteMethod::Auto, ..linear_zpass };
    let linear_zfail = VolumeOptions { caps: Caps::ZFail, ..linear_zpass };

    let mut scratch: Vec<VolumeScratch> = (0..7).map(|_| VolumeScratch::new()).collect();
    let (mut gpu_zpass, mut gpu_zfail) = (VolumeIndexBuffer::new(), VolumeIndexBuffer::new());
    let mut volumes: Vec<VolumeBuffers> = (0..5).map(|_| VolumeBuffers::new()).collect();
    let zpass_stats = caster.build(&light, &linear_zpass, &mut scratch[0], &mut volumes[0]).unwrap();
    let zfail_stats = caster.build(&light, &linear_zfail, &mut scratch[1], &mut volumes[1]).unwrap();
    let auto_stats = caster.build(&light, &auto_zpass, &mut scratch[2], &mut volumes[2]).unwrap();
    let mut zfail_bytes = ZFailBytes::new(zfail_stats.near_cap_triangles, &volumes[1]);
    let mut silhouette_bytes = SilhouetteBytes::new(zpass_stats.silhouette_edges, &volumes[0]);
    let timed = VolumeOptions { timings: true, ..linear_zpass };

    let [s0, s1, s2, s3, s4, s5, s6] = &mut scratch[..] else { unreachable!() };
    let [v0, v1, v2, v3, v4] = &mut volumes[..] else { unreachable!() };
    let mut extrude_ns = Vec::new();
    let title = format!(
        "{} ({:?}): {triangles} triangles, {} silhouette edges ({:.2}% of edges), {} casting faces, auto chose {}",
        bench.name,
        bench.kind,
        zpass_stats.silhouette_edges,
        100.0 * zpass_stats.silhouette_edges as f64 / caster.topology().edges().len() as f64,
        zfail_stats.near_cap_triangles,
        if auto_stats.clustered { "clustered" } else { "linear" }
    );
    let medians = common::print_ratios(
        &title,
        15,
        &mut [
            ("streaming read, sides' bytes", &mut || {
                black_box(streaming_sides(&face_bytes, &caster));
            }),
            ("linear sides (z-pass)", &mut || {
                black_box(caster.build(&light, &linear_zpass, s0, v0).unwrap());
            }),
            ("clustered sides (z-pass)", &mut || {
                black_box(caster.build(&light, &clustered_zpass, s3, v3).unwrap());
            }),
            ("auto sides (z-pass)", &mut || {
                black_box(caster.build(&light, &auto_zpass, s2, v2).unwrap());
            }),
            ("streaming, z-fail's bytes read and written", &mut || {
                black_box(streaming_sides(&face_bytes, &caster) + xor_fold(&zfail_bytes.read));
                streaming_write(&mut zfail_bytes.write, 7);
                black_box(&zfail_bytes.write);
            }),
            ("linear z-fail (sides and caps)", &mut || {
                black_box(caster.build(&light, &linear_zfail, s1, v1).unwrap());
            }),
            ("silhouette's own bytes (sublinear floor)", &mut || {
                black_box(xor_fold(&silhouette_bytes.records));
                streaming_write(&mut silhouette_bytes.write, 3);
                black_box(&silhouette_bytes.write);
            }),
            ("streaming read, 16 B per face plane and record", &mut || {
                black_box(streaming_planes_and_records(&face_bytes, &caster));
            }),
            ("GPU layout z-pass (build_indices, linear)", &mut || {
                black_box(caster.build_indices(&light, &linear_zpass, s5, &mut gpu_zpass).unwrap());
            }),
            ("GPU layout z-fail (build_indices, linear)", &mut || {
                black_box(caster.build_indices(&light, &linear_zfail, s6, &mut gpu_zfail).unwrap());
            }),
            ("linear sides, timed stages", &mut || {
                let stats = caster.build(&light, &timed, s4, v4).unwrap();
                let t = stats.timings.unwrap();
                extrude_ns.push(t.extrude.as_secs_f64() * 1e9);
            }),
        ],
    );
    let ms = |k: usize| medians[k].as_secs_f64() * 1e3;
    let ns_per_triangle = |k: usize| medians[k].as_secs_f64() * 1e9 / triangles as f64;
    extrude_ns.sort_by(f64::total_cmp);
    let extrude = extrude_ns[extrude_ns.len() / 2];
    println!(
        "  ns/triangle: streaming {:.2}, linear {:.2}, clustered {:.2}, auto {:.2}, z-fail streaming {:.2}, z-fail {:.2}",
        ns_per_triangle(0),
        ns_per_triangle(1),
        ns_per_triangle(2),
        ns_per_triangle(3),
        ns_per_triangle(4),
        ns_per_triangle(5)
    );
    println!(
        "  linear sides {:.2}x their streaming read (target <= 2); z-fail {:.2}x its streaming pass (target <= 2)",
        ms(1) / ms(0),
        ms(5) / ms(4)
    );
    println!(
        "  clustered {:.2}x faster than linear, auto {:.2}x; floor for a sublinear method {:.3} ms ({:.0}x under linear; clustered is {:.1}x the floor)",
        ms(1) / ms(2),
        ms(1) / ms(3),
        ms(6),
        ms(1) / ms(6),
        ms(2) / ms(6)
    );
    println!(
        "  GPU layout: z-pass {:.2}x and z-fail {:.2}x a streaming read of 16 B per face plane and record (targets <= 1.5, <= 2.5)",
        ms(8) / ms(7),
        ms(9) / ms(7)
    );
    println!(
        "  extrusion {:.3} ms for {} side triangles: {:.1} ns per side triangle",
        extrude / 1e6,
        zpass_stats.side_triangles,
        extrude / zpass_stats.side_triangles.max(1) as f64
    );
}

fn volume(_c: &mut Criterion) {
    let meshes = scans::all();
    println!("volume bench: {} threads", rayon::current_num_threads());
    for bench in &meshes {
        one_mesh(bench);
    }

    #[cfg(feature = "parallel")]
    if let Some(bench) = meshes.last() {
        let caster = ShadowCaster::new(&bench.mesh);
        let center = light_above(bench).homogeneous().truncate();
        let size = bench.mesh.bounds().size().length();
        let lights: Vec<Light> = (0..16)
            .map(|i| {
                let a = i as f32 * 0.4;
                Light::point(center + size * Vec3::new(0.5 * a.cos(), (i % 3) as f32 * 0.2, 0.5 * a.sin())).unwrap()
            })
            .collect();
        let options = VolumeOptions::default();
        let (mut pool, mut outputs) = (shadow_volume::caster::VolumeScratchPool::new(), Vec::new());
        let mut sequential: Vec<VolumeBuffers> = (0..16).map(|_| VolumeBuffers::new()).collect();
        let mut scratch = VolumeScratch::new();
        common::print_ratios(
            &format!("{}: 16 moving point lights, z-fail, {} threads", bench.name, rayon::current_num_threads()),
            7,
            &mut [
                ("16 sequential builds", &mut || {
                    for (light, out) in lights.iter().zip(&mut sequential) {
                        caster.build(light, &options, &mut scratch, out).unwrap();
                    }
                }),
                ("build_many (rayon)", &mut || {
                    black_box(caster.build_many(&lights, &options, &mut pool, &mut outputs));
                }),
            ],
        );
    }
}

/// One light over 1 and 2 threads ([`VolumeScratch::parallel`]), side by side in one run, on
/// tori of 200k and 400k faces (where the cost model starts to choose several threads), the 1M
/// torus, its scan-like twin and the largest real scan. Target ≥ 1.7× on meshes over 500k
/// triangles; meshes under the cost model's threshold must be no slower.
#[cfg(feature = "parallel")]
fn one_light_threads() {
    let mut meshes: Vec<BenchMesh> = [200_000, 400_000]
        .map(|n| {
            let mesh = shapes::large_torus(n);
            BenchMesh { name: format!("torus {}", mesh.triangles().len()), kind: scans::Kind::Smooth, mesh }
        })
        .into();
    meshes.extend(scans::procedural(scans::procedural_size()));
    if let Some(largest) = scans::real_scans().into_iter().max_by_key(|b| b.mesh.triangles().len()) {
        meshes.push(largest);
    }
    let pools = [1, 2].map(|n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap());
    let zpass = VolumeOptions { silhouette: SilhouetteMethod::Linear, ..VolumeOptions::zpass() };
    let zfail = VolumeOptions { silhouette: SilhouetteMethod::Linear, ..VolumeOptions::zfail() };
    for bench in &meshes {
        let caster = ShadowCaster::new(&bench.mesh);
        let light = light_above(bench);
        let mut scratch: Vec<VolumeScratch> = (0..8).map(|_| VolumeScratch::parallel()).collect();
        let mut gpu: Vec<VolumeIndexBuffer> = (0..4).map(|_| VolumeIndexBuffer::new()).collect();
        let mut cpu: Vec<VolumeBuffers> = (0..4).map(|_| VolumeBuffers::new()).collect();
        let [s0, s1, s2, s3, s4, s5, s6, s7] = &mut scratch[..] else { unreachable!() };
        let [g0, g1, g2, g3] = &mut gpu[..] else { unreachable!() };
        let [c0, c1, c2, c3] = &mut cpu[..] else { unreachable!() };
        let [one, two] = &pools;
        let medians = common::print_ratios(
            &format!("{}: {} triangles, one light, 1 vs 2 threads", bench.name, bench.mesh.triangles().len()),
            15,
            &mut [
                ("GPU layout z-pass, 1 thread", &mut || {
                    black_box(one.install(|| caster.build_indices(&light, &zpass, s0, g0).unwrap()));
                }),
                ("GPU layout z-pass, 2 threads", &mut || {
                    black_box(two.install(|| caster.build_indices(&light, &zpass, s1, g1).unwrap()));
                }),
                ("GPU layout z-fail, 1 thread", &mut || {
                    black_box(one.install(|| caster.build_indices(&light, &zfail, s6, g2).unwrap()));
                }),
                ("GPU layout z-fail, 2 threads", &mut || {
                    black_box(two.install(|| caster.build_indices(&light, &zfail, s7, g3).unwrap()));
                }),
                ("linear sides (z-pass), 1 thread", &mut || {
                    black_box(one.install(|| caster.build(&light, &zpass, s2, c0).unwrap()));
                }),
                ("linear sides (z-pass), 2 threads", &mut || {
                    black_box(two.install(|| caster.build(&light, &zpass, s3, c1).unwrap()));
                }),
                ("linear z-fail, 1 thread", &mut || {
                    black_box(one.install(|| caster.build(&light, &zfail, s4, c2).unwrap()));
                }),
                ("linear z-fail, 2 threads", &mut || {
                    black_box(two.install(|| caster.build(&light, &zfail, s5, c3).unwrap()));
                }),
            ],
        );
        let speedup = |k: usize| medians[k].as_secs_f64() / medians[k + 1].as_secs_f64();
        println!(
            "  2 threads over 1: GPU layout z-pass {:.2}x, GPU layout z-fail {:.2}x, sides {:.2}x, z-fail {:.2}x (target >= 1.7 over 500k triangles)",
            speedup(0),
            speedup(2),
            speedup(4),
            speedup(6)
        );
    }
}

criterion_group!(benches, volume);

/// `-- one_light_threads` runs only [`one_light_threads`] (feature `parallel`).
fn main() {
    let threads_only = std::env::args().skip(1).any(|a| a == "one_light_threads");
    #[cfg(feature = "parallel")]
    if threads_only {
        one_light_threads();
        return;
    }
    if !threads_only {
        benches();
    }
    Criterion::default().configure_from_args().final_summary();
}
