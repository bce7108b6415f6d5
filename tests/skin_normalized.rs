//! Opt-in weight normalisation (`Skin::new_normalized`) on the one real file that needs it: this
//! copy of the Khronos RiggedFigure, whose float weights sum to 0.20–0.91 at 31 vertices.
#![cfg(feature = "gltf")]

use std::path::Path;

use shadow_volume::glam::{Affine3A, Mat4, Vec3};
use shadow_volume::pose::{InfluenceSet, JointMatrices, PoseError, Skin};

/// RiggedFigure's rest positions, inverse bind matrices and JOINTS_0 / WEIGHTS_0, as stored.
fn rigged_figure() -> (Vec<Vec3>, Vec<Mat4>, InfluenceSet) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/rigged/RiggedFigure.gltf");
    let document = gltf::Gltf::open(&path).unwrap();
    let buffers: Vec<Vec<u8>> = document
        .buffers()
        .map(|b| match b.source() {
            gltf::buffer::Source::Uri(uri) => std::fs::read(path.parent().unwrap().join(uri)).unwrap(),
            gltf::buffer::Source::Bin => panic!("external buffers expected"),
        })
        .collect();
    let data = |b: gltf::Buffer<'_>| Some(&buffers[b.index()][..]);
    let primitive = document.meshes().next().unwrap().primitives().next().unwrap();
    let reader = primitive.reader(data);
    let positions = reader.read_positions().unwrap().map(Vec3::from).collect();
    let joints = reader.read_joints(0).unwrap().into_u16().collect();
    let weights = reader.read_weights(0).unwrap().into_f32().collect();
    let skin = document.skins().next().unwrap();
    let inverse_binds =
        skin.reader(data).read_inverse_bind_matrices().unwrap().map(|m| Mat4::from_cols_array_2d(&m)).collect();
    (positions, inverse_binds, InfluenceSet { joints, weights })
}

#[test]
fn without_the_option_the_weight_sum_is_refused() {
    let (positions, inverse_binds, set) = rigged_figure();
    match Skin::new(positions.len(), inverse_binds, vec![set]) {
        // The vertex and sum that `load_gltf_scene` reports for this file (tests/rigged_gltf.rs).
        Err(PoseError::WeightSum { vertex, sum, .. }) => {
            assert_eq!(vertex, 26);
            assert!((sum - 0.897_738_6).abs() < 1e-5, "{sum}");
        }
        other => panic!("expected WeightSum, got {other:?}"),
    }
}

#[test]
fn normalised_weights_load_and_pose_the_rigged_figure() {
    let (positions, inverse_binds, set) = rigged_figure();
    let short = set.weights.iter().filter(|w| (w.iter().sum::<f32>() - 1.0).abs() > 0.01).count();
    assert_eq!(short, 31, "the file's unnormalised vertices");
    let skin = Skin::new_normalized(positions.len(), inverse_binds.clone(), vec![set.clone()]).unwrap();
    let (joints, weights) = skin.influence_sets().next().unwrap();
    assert_eq!(joints, &set.joints[..]);
    for (vertex, (w, stored)) in weights.iter().zip(&set.weights).enumerate() {
        let sum: f32 = stored.iter().sum();
        assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6, "vertex {vertex}: {w:?}");
        for k in 0..4 {
            assert_eq!(w[k], stored[k] / sum, "vertex {vertex}");
        }
    }

    // Every joint moved by one translation moves every vertex by it, the 31 included: with
    // the stored weights they would move by only 0.20–0.91 of it, and shrink towards the origin.
    let shift = Vec3::new(0.5, -2.0, 1.25);
    // Affine inverses, so that every joint matrix stays exactly affine.
    let bind = |ib: &Mat4| Mat4::from(Affine3A::from_mat4(*ib).inverse());
    let globals: Vec<Mat4> = inverse_binds.iter().map(|ib| Mat4::from_translation(shift) * bind(ib)).collect();
    let (mut matrices, mut posed) = (JointMatrices::new(), Vec::new());
    skin.update_joint_matrices(&globals, &mut matrices).unwrap();
    skin.apply(&matrices, &positions, &mut posed).unwrap();
    assert_eq!(posed.len(), positions.len());
    let scale = positions.iter().map(|p| p.abs().max_element()).fold(1.0f32, f32::max);
    for (vertex, (p, q)) in positions.iter().zip(&posed).enumerate() {
        assert!((*q - (*p + shift)).abs().max_element() < 1e-4 * scale, "vertex {vertex}: {p} -> {q}");
    }
}

#[test]
fn all_zero_weights_are_still_refused() {
    let set = InfluenceSet { joints: vec![[0; 4]], weights: vec![[0.0; 4]] };
    assert!(matches!(
        Skin::new_normalized(1, vec![Mat4::IDENTITY], vec![set]),
        Err(PoseError::WeightSum { vertex: 0, sum: 0.0, .. })
    ));
    let huge = InfluenceSet { joints: vec![[0; 4]], weights: vec![[f32::MAX; 4]] };
    assert!(matches!(Skin::new_normalized(1, vec![Mat4::IDENTITY], vec![huge]), Err(PoseError::WeightSum { .. })));
}
