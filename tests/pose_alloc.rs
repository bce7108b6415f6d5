//! A warm animated frame allocates nothing (issue 18 item 2): morph targets, joint matrices and
//! skinning fill buffers the caller keeps, and the refit and build that follow reuse theirs.
//! Counted by a global allocator, one test in its own binary.

use shadow_volume::caster::{DeformingCaster, VolumeOptions, VolumeScratch};
use shadow_volume::glam::{Mat4, Vec3};
use shadow_volume::mesh::{shapes, weld::Weld};
use shadow_volume::pose::{InfluenceSet, JointMatrices, MorphTargets, Skin};
use shadow_volume::{Light, VolumeBuffers};

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;

#[test]
fn a_warm_skinned_and_morphed_frame_allocates_nothing() {
    let source = shapes::unwelded(&shapes::icosphere(Vec3::ZERO, 1.0, 4));
    let n = source.positions().len();
    // Two joints split by height, weights by position alone (welded copies weigh alike).
    let weights = source
        .positions()
        .iter()
        .map(|p| {
            let upper = (0.5 + 0.5 * p.y).clamp(0.0, 1.0);
            [1.0 - upper, upper, 0.0, 0.0]
        })
        .collect();
    let skin =
        Skin::new(n, vec![Mat4::IDENTITY; 2], vec![InfluenceSet { joints: vec![[0, 1, 0, 0]; n], weights }]).unwrap();
    // One target that swells the sphere (a function of position, so copies move alike).
    let targets = MorphTargets::new(n, &[source.positions().iter().map(|p| 0.2 * *p).collect()]).unwrap();
    let mut deforming = DeformingCaster::new(&source, Weld::Exact).unwrap();
    let light = Light::point(Vec3::new(2.0, 3.0, 1.0)).unwrap();
    let options = VolumeOptions::zfail();
    let (mut scratch, mut volume) = (VolumeScratch::new(), VolumeBuffers::new());
    let (mut matrices, mut morphed, mut posed) = (JointMatrices::new(), Vec::new(), Vec::new());

    let mut frame = |k: usize| {
        let t = k as f32 * 0.3;
        targets.apply(source.positions(), &[t.sin().abs()], &mut morphed).unwrap();
        skin.update_joint_matrices(&[Mat4::IDENTITY, Mat4::from_rotation_z(t)], &mut matrices).unwrap();
        skin.apply(&matrices, &morphed, &mut posed).unwrap();
        deforming.refit(&posed).unwrap();
        deforming.caster().build(&light, &options, &mut scratch, &mut volume).unwrap();
    };
    let cold = allocations(|| frame(0));
    assert!(cold > 0, "the first frame grows the buffers (so the counter counts)");
    // A first round grows the build's buffers to every pose's volume; the second is warm.
    for k in 1..5 {
        frame(k);
    }
    for k in 1..5 {
        assert_eq!(allocations(|| frame(k)), 0, "warm frame {k} allocated");
    }
}
