//! Linear blend skinning with glTF's JOINTS_n / WEIGHTS_n sets.

use glam::{Mat4, Vec3, Vec4};

use super::PoseError;

/// How far from 1 a vertex's weights may sum, per influence: a vertex with `s` sets (4
/// influences each) is refused when `|Σ w − 1| > WEIGHT_SUM_TOLERANCE × 4s`. glTF asks for
/// weights that sum to 1 "as close as reasonably possible"; this allows for weights quantised
/// to 8 or 16 bits and stored as floats. Weights within the tolerance are used as given, not
/// renormalised, as a vertex shader uses them.
pub const WEIGHT_SUM_TOLERANCE: f32 = 2e-3;

/// One JOINTS_n / WEIGHTS_n pair: for every vertex, four joint indices (into the skin's
/// joints) and their four weights.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct InfluenceSet {
    pub joints: Vec<[u16; 4]>,
    pub weights: Vec<[f32; 4]>,
}

/// A skin: its inverse bind matrices and every vertex's influences, checked once.
///
/// Joints are numbered as in the glTF skin's `joints` array. The skinned mesh node's own
/// transform is ignored, as glTF 2.0 specifies: only the joints' global transforms place a
/// skinned mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct Skin {
    vertices: usize,
    inverse_binds: Vec<Mat4>,
    // Structure of arrays: per set, the joints and the weights in separate arrays.
    joints: Vec<Vec<[u16; 4]>>,
    weights: Vec<Vec<[f32; 4]>>,
}

/// The joint matrices of one frame, `global transform of joint j × inverse bind matrix j`,
/// kept by the caller and refilled every frame (a warm refill allocates nothing). Each is
/// stored as its affine part, 12 floats (the columns' x, y, z).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointMatrices {
    columns: Vec<[f32; 12]>,
}

/// The first element of `matrix` that makes it unusable as a joint matrix.
fn check_joint_matrix(joint: usize, matrix: &Mat4) -> Result<[f32; 12], PoseError> {
    if !matrix.is_finite() {
        return Err(PoseError::NonFiniteMatrix { joint });
    }
    if matrix.row(3) != Vec4::W {
        return Err(PoseError::NotAffine { joint });
    }
    let [x, y, z, w] = [matrix.x_axis, matrix.y_axis, matrix.z_axis, matrix.w_axis];
    Ok([x.x, x.y, x.z, y.x, y.y, y.z, z.x, z.y, z.z, w.x, w.y, w.z])
}

impl JointMatrices {
    /// No matrices yet.
    pub fn new() -> JointMatrices {
        JointMatrices::default()
    }

    /// Takes joint matrices computed elsewhere (for instance by an engine's animation system).
    ///
    /// Errors: [`PoseError::NonFiniteMatrix`], [`PoseError::NotAffine`], naming the joint; the
    /// matrices are then left empty.
    pub fn set(&mut self, matrices: &[Mat4]) -> Result<(), PoseError> {
        self.columns.clear();
        for (joint, matrix) in matrices.iter().enumerate() {
            match check_joint_matrix(joint, matrix) {
                Ok(columns) => self.columns.push(columns),
                Err(error) => {
                    self.columns.clear();
                    return Err(error);
                }
            }
        }
        Ok(())
    }

    /// How many joint matrices there are.
    pub fn len(&self) -> usize {
        self.columns.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.columns.is_empty()
    }

    /// Joint matrix `joint`, if there is one.
    pub fn get(&self, joint: usize) -> Option<Mat4> {
        self.columns.get(joint).map(|c| {
            Mat4::from_cols(
                Vec4::new(c[0], c[1], c[2], 0.0),
                Vec4::new(c[3], c[4], c[5], 0.0),
                Vec4::new(c[6], c[7], c[8], 0.0),
                Vec4::new(c[9], c[10], c[11], 1.0),
            )
        })
    }
}

impl Skin {
    /// A skin of `inverse_binds.len()` joints over `vertices` vertices (glTF's identity
    /// matrices when the skin has no `inverseBindMatrices`), with any number of influence sets.
    ///
    /// Errors, each naming what it refuses: [`PoseError::SingularInverseBind`];
    /// [`PoseError::WrongLength`] for a set whose joints or weights are not one per vertex;
    /// [`PoseError::JointOutOfRange`] and [`PoseError::BadWeight`] (NaN, infinite or negative)
    /// naming the vertex and set; [`PoseError::WeightSum`] naming the vertex whose weights,
    /// over all sets, sum far from 1 (see [`WEIGHT_SUM_TOLERANCE`]).
    pub fn new(vertices: usize, inverse_binds: Vec<Mat4>, sets: Vec<InfluenceSet>) -> Result<Skin, PoseError> {
        for (joint, matrix) in inverse_binds.iter().enumerate() {
            let determinant = matrix.determinant();
            if !matrix.is_finite() || determinant == 0.0 || !determinant.is_finite() || !matrix.inverse().is_finite() {
                return Err(PoseError::SingularInverseBind { joint });
            }
        }
        for set in &sets {
            for (what, got) in [("a JOINTS_n set", set.joints.len()), ("a WEIGHTS_n set", set.weights.len())] {
                if got != vertices {
                    return Err(PoseError::WrongLength { what, expected: vertices, got });
                }
            }
        }
        let tolerance = WEIGHT_SUM_TOLERANCE * (4 * sets.len()) as f32;
        for vertex in 0..vertices {
            let mut sum = 0.0f32;
            for (index, set) in sets.iter().enumerate() {
                for (&joint, &weight) in set.joints[vertex].iter().zip(&set.weights[vertex]) {
                    if !weight.is_finite() || weight < 0.0 {
                        return Err(PoseError::BadWeight { vertex, set: index, weight });
                    }
                    if usize::from(joint) >= inverse_binds.len() {
                        return Err(PoseError::JointOutOfRange {
                            vertex,
                            set: index,
                            joint: joint.into(),
                            joints: inverse_binds.len(),
                        });
                    }
                    sum += weight;
                }
            }
            // Negated so that a NaN sum (impossible after the checks above) would be refused too.
            if !((sum - 1.0).abs() <= tolerance) {
                return Err(PoseError::WeightSum { vertex, sum, tolerance });
            }
        }
        let (joints, weights) = sets.into_iter().map(|s| (s.joints, s.weights)).unzip();
        Ok(Skin { vertices, inverse_binds, joints, weights })
    }

    /// How many vertices the skin poses.
    pub fn vertex_count(&self) -> usize {
        self.vertices
    }

    /// How many joints the skin has.
    pub fn joint_count(&self) -> usize {
        self.inverse_binds.len()
    }

    /// Fills `out` with `global_transforms[j] × inverse_bind[j]` for every joint: the joint
    /// nodes' global transforms (over the node hierarchy) in the skin's joint order. The
    /// skinned mesh node's transform is not an input: glTF ignores it.
    ///
    /// Errors: [`PoseError::WrongLength`] unless there is one transform per joint,
    /// [`PoseError::NonFiniteMatrix`] and [`PoseError::NotAffine`] naming the joint.
    pub fn update_joint_matrices(&self, global_transforms: &[Mat4], out: &mut JointMatrices) -> Result<(), PoseError> {
        if global_transforms.len() != self.inverse_binds.len() {
            return Err(PoseError::WrongLength {
                what: "the joints' global transforms",
                expected: self.inverse_binds.len(),
                got: global_transforms.len(),
            });
        }
        out.columns.clear();
        for (joint, (global, inverse_bind)) in global_transforms.iter().zip(&self.inverse_binds).enumerate() {
            if !global.is_finite() {
                out.columns.clear();
                return Err(PoseError::NonFiniteMatrix { joint });
            }
            match check_joint_matrix(joint, &(*global * *inverse_bind)) {
                Ok(columns) => out.columns.push(columns),
                Err(error) => {
                    out.columns.clear();
                    return Err(error);
                }
            }
        }
        Ok(())
    }

    /// Skins `positions` (the rest pose, or the output of
    /// [`MorphTargets::apply`](super::MorphTargets::apply)) into `out`:
    /// `out[v] = (Σ w · jointMatrix[j]) · positions[v]` over every influence of every set, in
    /// set and influence order, as a vertex shader does. `out` is resized and reused: a warm
    /// call allocates nothing.
    ///
    /// Errors: [`PoseError::WrongLength`] for `positions` or for `matrices` (one per joint).
    pub fn apply(&self, matrices: &JointMatrices, positions: &[Vec3], out: &mut Vec<Vec3>) -> Result<(), PoseError> {
        if positions.len() != self.vertices {
            return Err(PoseError::WrongLength { what: "the positions to skin", expected: self.vertices, got: positions.len() });
        }
        if matrices.columns.len() != self.inverse_binds.len() {
            return Err(PoseError::WrongLength {
                what: "the joint matrices",
                expected: self.inverse_binds.len(),
                got: matrices.columns.len(),
            });
        }
        out.clear();
        out.resize(self.vertices, Vec3::ZERO);
        let columns = &matrices.columns[..];
        for (vertex, (skinned, p)) in out.iter_mut().zip(positions).enumerate() {
            let mut blend = [0.0f32; 12];
            for (joints, weights) in self.joints.iter().zip(&self.weights) {
                for (&joint, &weight) in joints[vertex].iter().zip(&weights[vertex]) {
                    let matrix = &columns[usize::from(joint)];
                    for (b, &m) in blend.iter_mut().zip(matrix) {
                        *b += weight * m;
                    }
                }
            }
            let b = &blend;
            *skinned = Vec3::new(
                b[0] * p.x + b[3] * p.y + b[6] * p.z + b[9],
                b[1] * p.x + b[4] * p.y + b[7] * p.z + b[10],
                b[2] * p.x + b[5] * p.y + b[8] * p.z + b[11],
            );
        }
        Ok(())
    }
}
