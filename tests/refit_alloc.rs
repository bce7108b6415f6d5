//! A warm refit allocates nothing (issue 18 item 1): the caster's planes, cones and bounds are
//! recomputed in the storage they already hold, whether posed in the caster's input numbering
//! or through a deforming caster's weld map; and a build for the new pose, into warm scratch,
//! allocates nothing either. Counted by a global allocator, one test in its own binary, so that
//! no other test's allocations are counted.

use shadow_volume::caster::{DeformingCaster, ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::glam::{Mat3, Vec3};
use shadow_volume::mesh::{shapes, weld::Weld};
use shadow_volume::{Light, VolumeBuffers};

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;

/// Frame `k` of a twisting animation.
fn pose(rest: &[Vec3], k: usize) -> Vec<Vec3> {
    let twist = 0.25 * k as f32;
    rest.iter().map(|&p| Mat3::from_rotation_y(twist * p.y) * p * (1.0 + 0.05 * (k as f32 + 3.0 * p.x).sin())).collect()
}

#[test]
fn warm_refits_allocate_nothing() {
    // Large enough for clusters to pay (more than 16 × 128 faces).
    let rest = shapes::icosphere(Vec3::ZERO, 1.0, 5);
    let poses: Vec<Vec<Vec3>> = (0..4).map(|k| pose(rest.positions(), k)).collect();
    let light = Light::point(Vec3::new(2.0, 3.0, 1.0)).unwrap();
    let options = VolumeOptions::zfail();
    let (mut scratch, mut volume) = (VolumeScratch::new(), VolumeBuffers::new());

    let cold = allocations(|| drop(ShadowCaster::new(&rest)));
    assert!(cold > 0, "preparing allocates (so the counter counts)");
    let mut caster = ShadowCaster::new(&rest);
    for round in 0..2 {
        for positions in &poses {
            let refit = allocations(|| assert!(caster.refit(positions).unwrap().clusters_pay));
            assert_eq!(refit, 0, "a refit allocated (round {round})");
            let build = allocations(|| {
                caster.build(&light, &options, &mut scratch, &mut volume).unwrap();
            });
            // The first round grows the scratch and buffers to each pose's volume.
            if round == 1 {
                assert_eq!(build, 0, "a warm build after a refit allocated");
            }
        }
    }

    let source = shapes::unwelded(&rest);
    let source_poses: Vec<Vec<Vec3>> = (0..4).map(|k| pose(source.positions(), k)).collect();
    let mut deforming = DeformingCaster::new(&source, Weld::Exact).unwrap();
    for positions in &source_poses {
        let refit = allocations(|| {
            deforming.refit(positions).unwrap();
        });
        assert_eq!(refit, 0, "a deforming refit allocated");
    }
}
