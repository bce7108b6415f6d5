//! Depth+stencil fill rate of the CPU rasterizer at 1024×1024, in fragments per second.
//!
//! `zpass_sphere`: a big closed icosphere filling most of the screen, counted z-pass style
//! (INCR_WRAP front, DECR_WRAP back, depth test LESS without writes) against a depth buffer
//! with a floor in it. `overlapping`: 64 large overlapping two-sided triangles. `torus_100k`:
//! a 100k-triangle torus, where setup dominates. Threads: the available parallelism, and one.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::camera::rh::{proj, view};
use glam::{Mat4, Vec3, Vec4};
use shadow_volume::mesh::{Mesh, shapes};
use shadow_volume::verify::raster::{CompareFunc, Framebuffer, RasterState, StencilOp, rasterize, rasterize_indexed};

const SIZE: u32 = 1024;

fn camera() -> Mat4 {
    proj::directx::perspective(1.0, 1.0, 0.1, 100.0) * view::look_at_mat4(Vec3::new(0.4, 0.9, 2.6), Vec3::ZERO, Vec3::Y)
}

fn clip(mesh: &Mesh, mvp: Mat4) -> (Vec<Vec4>, Vec<u32>) {
    let v = mesh.positions().iter().map(|p| mvp * p.extend(1.0)).collect();
    let i = mesh.triangles().iter().flatten().copied().collect();
    (v, i)
}

fn volume_state() -> RasterState {
    let mut state = RasterState::new()
        .with_depth_test(true)
        .with_depth_func(CompareFunc::Less)
        .with_depth_write(false)
        .with_stencil_test(true);
    state.stencil_front.dppass = StencilOp::IncrWrap;
    state.stencil_back.dppass = StencilOp::DecrWrap;
    state
}

/// A framebuffer with a floor drawn into its depth buffer.
fn scene(threads: usize) -> Framebuffer {
    let mut fb = Framebuffer::new(SIZE, SIZE).expect("valid size");
    fb.set_threads(threads);
    let floor = shapes::cuboid(Vec3::new(-4.0, -1.2, -4.0), Vec3::new(4.0, -1.0, 4.0));
    let (v, i) = clip(&floor, camera());
    let state = RasterState::new().with_depth_test(true);
    rasterize_indexed(&mut fb, &state, &v, &i).expect("valid indices");
    fb
}

fn bench(c: &mut Criterion) {
    let mvp = camera();
    let sphere = clip(&shapes::icosphere(Vec3::ZERO, 1.0, 4), mvp);
    let torus =
        clip(&shapes::large_torus(100_000).transformed(Mat4::from_scale(Vec3::splat(0.5))).expect("finite"), mvp);
    let mut seed = 7u32;
    let mut rnd = move || {
        seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (seed >> 8) as f32 / (1 << 24) as f32
    };
    let overlapping: Vec<[Vec4; 3]> =
        (0..64).map(|_| [(); 3].map(|_| Vec4::new(rnd() * 3.0 - 1.5, rnd() * 3.0 - 1.5, rnd() * 0.5, 1.0))).collect();

    let auto = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut group = c.benchmark_group("raster_1024");
    for threads in [auto, 1] {
        let state = volume_state();
        for (name, (v, i)) in [("zpass_sphere", &sphere), ("torus_100k", &torus)] {
            let mut fb = scene(threads);
            let fragments = rasterize_indexed(&mut fb, &state, v, i).expect("valid").fragments_rasterized;
            group.throughput(Throughput::Elements(fragments));
            group.bench_function(format!("{name}/threads={threads}"), |b| {
                b.iter(|| rasterize_indexed(&mut fb, &state, black_box(v), black_box(i)).expect("valid"))
            });
        }
        let mut fb = scene(threads);
        let fragments = rasterize(&mut fb, &state, &overlapping).expect("valid").fragments_rasterized;
        group.throughput(Throughput::Elements(fragments));
        group.bench_function(format!("overlapping/threads={threads}"), |b| {
            b.iter(|| rasterize(&mut fb, &state, black_box(&overlapping)).expect("valid"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
