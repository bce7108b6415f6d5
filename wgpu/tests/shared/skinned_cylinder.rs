//! The skinned cylinder that `skinned.rs` and `skinned_silhouette.rs` draw, and the CPU's side of
//! their comparison: the rest mesh, its two-joint skin, the bent poses, and the CPU
//! rasterizer's scene and agreement.
#![allow(dead_code)]

use glam::{Mat4, Vec3};
use shadow_volume::mesh::{Mesh, shapes};
use shadow_volume::pose::{InfluenceSet, Skin};
use shadow_volume_wgpu::Frame;

use super::common::{Agreement, Buffers, Scene, Sensitivity};

/// A closed cylinder along y (radius 0.4, height 2), as a loader gives it: one vertex per
/// triangle corner.
pub fn cylinder(rings: u32, sides: u32) -> Mesh {
    shapes::unwelded(&shapes::closed_cylinder(0.4, 2.0, rings, sides))
}

pub const ELBOW: Vec3 = Vec3::new(0.0, 1.0, 0.0);

/// Two joints, the root and an elbow halfway up; weights ramp from one to the other between
/// y = 0.5 and y = 1.5.
pub fn skin_of(rest: &Mesh) -> Skin {
    let joints = vec![[0, 1, 0, 0]; rest.positions().len()];
    let weights = rest
        .positions()
        .iter()
        .map(|p| {
            let upper = (p.y - 0.5).clamp(0.0, 1.0);
            [1.0 - upper, upper, 0.0, 0.0]
        })
        .collect();
    let inverse_binds = vec![Mat4::IDENTITY, Mat4::from_translation(ELBOW).inverse()];
    Skin::new(rest.positions().len(), inverse_binds, vec![InfluenceSet { joints, weights }]).unwrap()
}

/// [`skin_of`]'s weights split into two influence sets (JOINTS_0 / WEIGHTS_0 the root's share,
/// JOINTS_1 / WEIGHTS_1 the elbow's): the same skinning, which only a sum over both sets gives.
pub fn skin_of_two_sets(rest: &Mesh) -> Skin {
    let upper = |p: &Vec3| (p.y - 0.5).clamp(0.0, 1.0);
    let set = |joint: u16, weight: &dyn Fn(&Vec3) -> f32| InfluenceSet {
        joints: vec![[joint, 0, 0, 0]; rest.positions().len()],
        weights: rest.positions().iter().map(|p| [weight(p), 0.0, 0.0, 0.0]).collect(),
    };
    let inverse_binds = vec![Mat4::IDENTITY, Mat4::from_translation(ELBOW).inverse()];
    let sets = vec![set(0, &|p| 1.0 - upper(p)), set(1, &upper)];
    Skin::new(rest.positions().len(), inverse_binds, sets).unwrap()
}

/// The elbow's global transform bent by `degrees` about z.
pub fn bent(degrees: f32) -> [Mat4; 2] {
    [Mat4::IDENTITY, Mat4::from_translation(ELBOW) * Mat4::from_rotation_z(degrees.to_radians())]
}

/// One frame against the CPU; the agreement and the CPU's shadowed pixel count.
pub fn agreement(scene: &Scene, frame: &Frame) -> (Agreement, usize) {
    let cpu = scene.cpu();
    let n = cpu.stencil.len();
    assert_eq!(frame.stencil.len(), n, "stencil size");
    let sens = if cpu.stencil == frame.stencil {
        Sensitivity { tie: vec![false; n], edge: vec![false; n] }
    } else {
        Sensitivity::of(scene, &cpu)
    };
    let gpu =
        Buffers { stencil: frame.stencil.clone(), depth: frame.depth.clone().unwrap_or_else(|| vec![f32::NAN; n]) };
    (Agreement::of(scene.width, scene.height, &cpu, &gpu, &sens), cpu.stencil.iter().filter(|&&s| s != 0).count())
}
