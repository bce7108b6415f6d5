//! Silhouette and volume on a 1M-triangle smooth closed mesh, one light, against a streaming
//! pass that reads as many bytes (face planes with their bounds, as the caster stores them, plus
//! the topology's edge records), in the same run. Also the clustered silhouette against the linear one, and 16 moving lights.

mod common;

use std::hint::black_box;

use criterion::{Criterion, criterion_group};
use glam::Vec3;
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, SilhouetteMethod, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::shapes;
use shadow_volume::volume::{Caps, VolumeBuffers, VolumeIndexBuffer};

/// Per face a plane (x, y, z, offset) and an error bound, as the caster stores them: the same
/// number of bytes that a linear silhouette pass reads, besides the edge records.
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
fn streaming_pass(faces: &FaceBytes, caster: &ShadowCaster) -> f32 {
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
    let records: &[u64] = bytemuck::cast_slice(caster.topology().edges());
    let bits =
        records.chunks_exact(4).fold([0u64; 4], |acc, x| [acc[0] ^ x[0], acc[1] ^ x[1], acc[2] ^ x[2], acc[3] ^ x[3]]);
    sum.element_sum() + tolerance_sum.iter().sum::<f32>() + (bits[0] ^ bits[1] ^ bits[2] ^ bits[3]) as f32
}

fn volume(c: &mut Criterion) {
    let mesh = shapes::large_torus(1_000_000);
    let triangles = mesh.triangles().len();
    let caster = ShadowCaster::new(&mesh);
    let face_bytes = FaceBytes::new(&caster);
    let light = Light::point(Vec3::new(1.0, 5.0, 2.0)).unwrap();
    let linear_zpass = VolumeOptions { caps: Caps::ZPass, silhouette: SilhouetteMethod::Linear, ..Default::default() };
    let clustered_zpass = VolumeOptions { silhouette: SilhouetteMethod::Clustered, ..linear_zpass };
    let linear_zfail = VolumeOptions { caps: Caps::ZFail, ..linear_zpass };
    let (mut scratch, mut cpu, mut gpu) = (VolumeScratch::new(), VolumeBuffers::new(), VolumeIndexBuffer::new());

    let mut group = c.benchmark_group("volume_1m");
    group.sample_size(20);
    group.bench_function("streaming pass (same bytes)", |b| b.iter(|| black_box(streaming_pass(&face_bytes, &caster))));
    group.bench_function("linear silhouette + CPU volume (z-pass)", |b| {
        b.iter(|| caster.build(&light, &linear_zpass, &mut scratch, &mut cpu).unwrap())
    });
    group.bench_function("linear silhouette + GPU indices (z-pass)", |b| {
        b.iter(|| caster.build_indices(&light, &linear_zpass, &mut scratch, &mut gpu).unwrap())
    });
    group.bench_function("clustered silhouette + CPU volume (z-pass)", |b| {
        b.iter(|| caster.build(&light, &clustered_zpass, &mut scratch, &mut cpu).unwrap())
    });
    group.finish();

    let (mut s1, mut s2, mut s3, mut s4, mut s5) =
        (VolumeScratch::new(), VolumeScratch::new(), VolumeScratch::new(), VolumeScratch::new(), VolumeScratch::new());
    let (mut v1, mut v2, mut v4, mut v5) =
        (VolumeBuffers::new(), VolumeBuffers::new(), VolumeBuffers::new(), VolumeBuffers::new());
    let mut i1 = VolumeIndexBuffer::new();
    let medians = common::print_ratios(
        &format!("one light, {triangles} triangles, 1 thread"),
        15,
        &mut [
            ("streaming pass (same bytes)", &mut || {
                black_box(streaming_pass(&face_bytes, &caster));
            }),
            ("linear + CPU volume, z-pass", &mut || {
                black_box(caster.build(&light, &linear_zpass, &mut s1, &mut v1).unwrap());
            }),
            ("linear + GPU indices, z-pass", &mut || {
                black_box(caster.build_indices(&light, &linear_zpass, &mut s3, &mut i1).unwrap());
            }),
            ("linear + CPU volume, z-fail (caps)", &mut || {
                black_box(caster.build(&light, &linear_zfail, &mut s2, &mut v2).unwrap());
            }),
            ("clustered + CPU volume, z-pass", &mut || {
                black_box(caster.build(&light, &clustered_zpass, &mut s4, &mut v4).unwrap());
            }),
            ("linear silhouette only, z-pass (reference)", &mut || {
                black_box(caster.build(&light, &linear_zpass, &mut s5, &mut v5).unwrap());
            }),
        ],
    );
    let ns_per_triangle = |k: usize| medians[k].as_secs_f64() * 1e9 / triangles as f64;
    println!(
        "  ns/triangle: streaming {:.2}, linear CPU {:.2}, linear GPU {:.2}, clustered {:.2}",
        ns_per_triangle(0),
        ns_per_triangle(1),
        ns_per_triangle(2),
        ns_per_triangle(4)
    );
    println!(
        "  clustered is {:.1}x faster than linear (z-pass sides); linear CPU is {:.2}x the streaming pass",
        medians[1].as_secs_f64() / medians[4].as_secs_f64(),
        medians[1].as_secs_f64() / medians[0].as_secs_f64()
    );

    #[cfg(feature = "parallel")]
    {
        let lights: Vec<Light> = (0..16)
            .map(|i| {
                let a = i as f32 * 0.4;
                Light::point(Vec3::new(4.0 * a.cos(), 3.0 + (i % 3) as f32, 4.0 * a.sin())).unwrap()
            })
            .collect();
        let options = VolumeOptions::default();
        let mut outputs = Vec::new();
        let mut sequential: Vec<VolumeBuffers> = (0..16).map(|_| VolumeBuffers::new()).collect();
        let mut scratch = VolumeScratch::new();
        common::print_ratios(
            &format!("16 moving point lights, z-fail, {} threads", rayon::current_num_threads()),
            7,
            &mut [
                ("16 sequential builds", &mut || {
                    for (light, out) in lights.iter().zip(&mut sequential) {
                        caster.build(light, &options, &mut scratch, out).unwrap();
                    }
                }),
                ("build_many (rayon)", &mut || {
                    black_box(caster.build_many(&lights, &options, &mut outputs));
                }),
            ],
        );
    }
}

criterion_group!(benches, volume);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
