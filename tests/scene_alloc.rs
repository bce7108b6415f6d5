//! Once warm, planning a frame allocates nothing (a counting global allocator).
#![cfg(feature = "scene")]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use shadow_volume::glam::{Affine3A, Quat, Vec3};
use shadow_volume::mesh::shapes;
use shadow_volume::scene::{Camera, ClipDepth, FramePlan, Savings, Scene, SceneLight};
use shadow_volume::{ShadowCaster, VolumeOptions};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` (this test binary runs one test, so no other thread counts).
fn allocations(f: impl FnOnce()) -> usize {
    ALLOCATIONS.store(0, Ordering::Relaxed);
    COUNTING.store(true, Ordering::Relaxed);
    f();
    COUNTING.store(false, Ordering::Relaxed);
    ALLOCATIONS.load(Ordering::Relaxed)
}

#[test]
fn a_warm_frame_allocates_nothing() {
    let mut scene = Scene::with_options(VolumeOptions::default());
    let casters = [
        scene.add_caster(ShadowCaster::new(&shapes::unit_cube())),
        scene.add_caster(ShadowCaster::new(&shapes::icosphere(Vec3::ZERO, 0.5, 3))),
        scene.add_caster(ShadowCaster::new(&shapes::torus(0.45, 0.18, 16, 8))),
    ];
    for k in 0..120 {
        let at = Vec3::new((k % 12) as f32 * 2.0 - 11.0, 0.6, (k / 12) as f32 * 2.0 - 9.0);
        let t = Affine3A::from_translation(at) * Affine3A::from_quat(Quat::from_rotation_y(k as f32));
        let t = if k % 4 == 3 { t * Affine3A::from_scale(Vec3::new(-1.0, 1.0, 1.3)) } else { t };
        scene.add_instance(casters[k % 3], t).unwrap();
    }
    scene.add_light(SceneLight::point(Vec3::new(-2.0, 4.0, 1.0)).unwrap().with_range(6.0).unwrap());
    scene.add_light(SceneLight::point(Vec3::new(5.0, 8.0, -3.0)).unwrap());
    scene.add_light(SceneLight::spot(Vec3::new(3.0, 6.0, 2.0), Vec3::NEG_Y, 0.6).unwrap().with_range(10.0).unwrap());
    scene.add_light(SceneLight::directional(Vec3::new(0.3, -1.0, 0.2)).unwrap());
    let projection = shadow_volume::glam::camera::rh::proj::directx::perspective_infinite_reverse(1.0, 1.5, 0.05);
    let cameras: Vec<Camera> = (0..16)
        .map(|i| {
            let t = i as f32 / 15.0;
            let eye = Vec3::new(-12.0 + 20.0 * t, 7.0 - 6.5 * t, 10.0 - 14.0 * t);
            let view = shadow_volume::glam::camera::rh::view::look_at_mat4(eye, Vec3::new(0.0, 0.0, -2.0), Vec3::Y);
            Camera::new(view, projection, ClipDepth::ZeroToOne, 320, 200).unwrap()
        })
        .collect();
    let mut plan = FramePlan::new();
    let mut run_path = |savings: Savings| {
        for camera in &cameras {
            scene.plan(camera, savings, &mut plan).unwrap();
        }
    };
    // Warm: every volume the path needs is built and every buffer has grown.
    run_path(Savings::ALL);
    run_path(Savings::NONE);
    run_path(Savings::ALL);
    let warm = allocations(|| run_path(Savings::ALL));
    assert_eq!(warm, 0, "a warm frame allocated");
    // The counter counts: a cold plan allocates.
    assert!(allocations(|| scene.plan(&cameras[0], Savings::ALL, &mut FramePlan::new()).unwrap()) > 0);
}
