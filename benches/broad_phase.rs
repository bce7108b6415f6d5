//! The broad phase (issue 13): `Scene::plan` for one ranged point light over grids of 1,000,
//! 10,000 and 100,000 instances of a box, warm (every volume already built, as in a frame where
//! nothing moved). The light's range holds about a dozen instances at every size, so a plan that
//! finds them through the BVH should grow far slower than the instance count. Side by side in one
//! process: the plan with culling (BVH), the plan with culling skipped (every instance drawn, its
//! volume reused), and a plain scan of every instance's bounds against the range (the least a
//! broad phase without a hierarchy must do).

mod common;

use std::hint::black_box;

use criterion::{Criterion, criterion_group};

use shadow_volume::glam::{Affine3A, Vec3};
use shadow_volume::mesh::shapes;
use shadow_volume::scene::{Camera, ClipDepth, FramePlan, InstanceId, Savings, Scene, SceneLight, cull};
use shadow_volume::{ShadowCaster, VolumeOptions};

fn grid(side: usize) -> Scene {
    let mut scene = Scene::with_options(VolumeOptions::default());
    let cube = scene.add_caster(ShadowCaster::new(&shapes::cuboid(Vec3::ZERO, Vec3::ONE)));
    let half = side as f32 * 1.5;
    for k in 0..side * side {
        let at = Vec3::new((k % side) as f32 * 3.0 - half, 0.0, (k / side) as f32 * 3.0 - half);
        scene.add_instance(cube, Affine3A::from_translation(at)).expect("finite transform");
    }
    scene.add_light(SceneLight::point(Vec3::new(0.5, 2.0, 0.5)).unwrap().with_range(6.0).unwrap());
    scene
}

fn camera() -> Camera {
    let view = shadow_volume::glam::camera::rh::view::look_at_mat4(Vec3::new(0.0, 30.0, 20.0), Vec3::ZERO, Vec3::Y);
    let projection = shadow_volume::glam::camera::rh::proj::directx::perspective_infinite_reverse(1.0, 1.6, 0.1);
    Camera::new(view, projection, ClipDepth::ZeroToOne, 320, 200).expect("valid camera")
}

fn broad_phase(c: &mut Criterion) {
    let camera = camera();
    let culling_off = Savings { cull: false, ..Savings::ALL };
    println!("instances  drawn-with-culling  drawn-without");
    let mut medians = Vec::new();
    for side in [32usize, 100, 317] {
        let scene = grid(side);
        let light = *scene.light(shadow_volume::scene::LightId(0)).unwrap();
        let n = scene.instance_count();
        let (mut with, mut without) = (FramePlan::new(), FramePlan::new());
        scene.plan(&camera, Savings::ALL, &mut with).unwrap();
        scene.plan(&camera, culling_off, &mut without).unwrap();
        println!("{n:>9}  {:>18}  {:>13}", with.counts().drawn, without.counts().drawn);
        let mut bvh_plan = || scene.plan(&camera, Savings::ALL, &mut with).unwrap();
        let mut full_plan = || scene.plan(&camera, culling_off, &mut without).unwrap();
        let mut scan = || {
            let reached = (0..n as u32)
                .filter(|&i| cull::in_reach(&light, &scene.instance_bounds(InstanceId(i)).unwrap()))
                .count();
            black_box(reached);
        };
        let title = format!("broad phase, {n} instances, warm");
        medians.push((
            n,
            common::print_ratios(
                &title,
                21,
                &mut [
                    ("plan, culling through the BVH", &mut bvh_plan),
                    ("plan, culling skipped", &mut full_plan),
                    ("scan of every instance's bounds", &mut scan),
                ],
            ),
        ));
        c.bench_function(&format!("broad_phase/{n} instances/plan with culling"), |b| {
            b.iter(|| scene.plan(&camera, Savings::ALL, &mut with).unwrap())
        });
    }
    println!("\ngrowth from the smallest grid (instances ×, time ×)");
    let (n0, base) = &medians[0];
    for (n, m) in &medians[1..] {
        let grow = |k: usize| m[k].as_secs_f64() / base[k].as_secs_f64();
        println!(
            "  {:>6.1}× instances: BVH plan {:>6.2}×, plan without culling {:>6.2}×, bounds scan {:>6.2}×",
            *n as f64 / *n0 as f64,
            grow(0),
            grow(1),
            grow(2)
        );
    }
}

criterion_group!(benches, broad_phase);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
