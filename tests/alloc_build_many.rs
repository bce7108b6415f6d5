//! A warm multi-light rebuild allocates nothing: `build_many` into caller-owned scratch and
//! buffers, counted by a global allocator. One test in its own binary, so that no other test's
//! allocations are counted.
#![cfg(feature = "parallel")]

use std::sync::atomic::Ordering;

use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratchPool};
use shadow_volume::glam::Vec3;
use shadow_volume::mesh::shapes;
use shadow_volume::{Light, VolumeBuffers};

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::ALLOCATIONS;

#[test]
fn warm_build_many_allocates_nothing() {
    let caster = ShadowCaster::new(&shapes::icosphere(Vec3::ZERO, 1.0, 4));
    let lights: Vec<Light> = (0..8)
        .map(|k| {
            let a = k as f32 * 0.8;
            Light::point(Vec3::new(3.0 * a.cos(), 2.0 + (k % 3) as f32, 3.0 * a.sin())).unwrap()
        })
        .collect();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let (mut scratch, mut outputs): (VolumeScratchPool, Vec<VolumeBuffers>) = (VolumeScratchPool::new(), Vec::new());
    let frames = |scratch: &mut VolumeScratchPool, outputs: &mut Vec<VolumeBuffers>, options: &VolumeOptions| {
        // The frame loop: the same lights every frame, so the buffers stop growing after one.
        pool.install(|| {
            (0..4)
                .map(|_| {
                    let before = ALLOCATIONS.load(Ordering::SeqCst);
                    let results = caster.build_many(&lights, options, scratch, outputs);
                    assert!(results.iter().all(|r| r.is_ok()));
                    ALLOCATIONS.load(Ordering::SeqCst) - before
                })
                .collect::<Vec<usize>>()
        })
    };
    let all_options = [VolumeOptions::zfail(), VolumeOptions::zpass(), VolumeOptions::two_sided()];
    // A first pass warms rayon too: its threads make some state of their own lazily (two
    // allocations, once per process, on whichever early frame a worker first steals work).
    for (k, options) in all_options.iter().enumerate() {
        let counts = frames(&mut scratch, &mut outputs, options);
        if k == 0 {
            assert!(counts[0] > 0, "the cold build allocates (so the counter counts): {counts:?}");
        }
    }
    for options in &all_options {
        let (mut scratch, mut outputs) = (VolumeScratchPool::new(), Vec::new());
        let counts = frames(&mut scratch, &mut outputs, options);
        assert!(counts[0] > 0, "a new pool allocates on its first frame: {counts:?}");
        assert_eq!(&counts[1..], &[0, 0, 0], "warm builds allocated ({options:?}): {counts:?}");
    }
}
