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
/// stored as its affine part, three rows of four, so that blending is three 4-wide
/// multiply-adds per influence.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointMatrices {
    rows: Vec<[Vec4; 3]>,
}

/// The first element of `matrix` that makes it unusable as a joint matrix.
fn check_joint_matrix(joint: usize, matrix: &Mat4) -> Result<[Vec4; 3], PoseError> {
    if !matrix.is_finite() {
        return Err(PoseError::NonFiniteMatrix { joint });
    }
    if matrix.row(3) != Vec4::W {
        return Err(PoseError::NotAffine { joint });
    }
    Ok([matrix.row(0), matrix.row(1), matrix.row(2)])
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
        self.rows.clear();
        for (joint, matrix) in matrices.iter().enumerate() {
            match check_joint_matrix(joint, matrix) {
                Ok(rows) => self.rows.push(rows),
                Err(error) => {
                    self.rows.clear();
                    return Err(error);
                }
            }
        }
        Ok(())
    }

    /// How many joint matrices there are.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Joint matrix `joint`, if there is one.
    pub fn get(&self, joint: usize) -> Option<Mat4> {
        self.rows.get(joint).map(|r| Mat4::from_cols(r[0], r[1], r[2], Vec4::W).transpose())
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
        Skin::checked(vertices, inverse_binds, sets, false)
    }

    /// [`Skin::new`], but every vertex's weights are divided by their sum over all sets before
    /// use, so that weights which sum far from 1 are accepted (as engines do before skinning,
    /// e.g. three.js's `normalizeSkinWeights`), not refused with [`PoseError::WeightSum`]. Opt
    /// in for files known to store unnormalised weights; upload [`Skin::influence_sets`] (the
    /// normalised weights) to a GPU that skins with them.
    ///
    /// Errors: those of [`Skin::new`], except that [`PoseError::WeightSum`] is returned only for
    /// a vertex whose weights are all 0, or sum beyond f32 (there is nothing to scale by).
    ///
    /// ```
    /// use shadow_volume::glam::Mat4;
    /// use shadow_volume::pose::{InfluenceSet, PoseError, Skin};
    ///
    /// let set = || InfluenceSet { joints: vec![[0, 1, 0, 0]], weights: vec![[0.125, 0.375, 0.0, 0.0]] };
    /// assert!(matches!(Skin::new(1, vec![Mat4::IDENTITY; 2], vec![set()]), Err(PoseError::WeightSum { .. })));
    /// let skin = Skin::new_normalized(1, vec![Mat4::IDENTITY; 2], vec![set()])?;
    /// let (_, weights) = skin.influence_sets().next().unwrap();
    /// assert_eq!(weights[0], [0.25, 0.75, 0.0, 0.0]); // divided by their sum, 0.5
    /// # Ok::<(), PoseError>(())
    /// ```
    pub fn new_normalized(
        vertices: usize,
        inverse_binds: Vec<Mat4>,
        sets: Vec<InfluenceSet>,
    ) -> Result<Skin, PoseError> {
        Skin::checked(vertices, inverse_binds, sets, true)
    }

    fn checked(
        vertices: usize,
        inverse_binds: Vec<Mat4>,
        mut sets: Vec<InfluenceSet>,
        normalize: bool,
    ) -> Result<Skin, PoseError> {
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
            // Every weight was checked above; the sum may still overflow.
            if normalize && sum > 0.0 && sum.is_finite() {
                for set in &mut sets {
                    for weight in &mut set.weights[vertex] {
                        *weight /= sum;
                    }
                }
            } else if (sum - 1.0).abs() > tolerance {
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

    /// The JOINTS_n / WEIGHTS_n sets, in order, as `(joints, weights)` with one entry per vertex.
    ///
    /// ```
    /// use shadow_volume::glam::Mat4;
    /// use shadow_volume::pose::{InfluenceSet, Skin};
    ///
    /// let set = InfluenceSet { joints: vec![[0, 1, 0, 0]; 2], weights: vec![[0.25, 0.75, 0.0, 0.0]; 2] };
    /// let skin = Skin::new(2, vec![Mat4::IDENTITY; 2], vec![set])?;
    /// let (joints, weights) = skin.influence_sets().next().unwrap();
    /// assert_eq!((joints[1], weights[1]), ([0, 1, 0, 0], [0.25, 0.75, 0.0, 0.0]));
    /// # Ok::<(), shadow_volume::pose::PoseError>(())
    /// ```
    pub fn influence_sets(&self) -> impl ExactSizeIterator<Item = (&[[u16; 4]], &[[f32; 4]])> + '_ {
        self.joints.iter().zip(&self.weights).map(|(j, w)| (&j[..], &w[..]))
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
        out.rows.clear();
        for (joint, (global, inverse_bind)) in global_transforms.iter().zip(&self.inverse_binds).enumerate() {
            if !global.is_finite() {
                out.rows.clear();
                return Err(PoseError::NonFiniteMatrix { joint });
            }
            match check_joint_matrix(joint, &(*global * *inverse_bind)) {
                Ok(rows) => out.rows.push(rows),
                Err(error) => {
                    out.rows.clear();
                    return Err(error);
                }
            }
        }
        Ok(())
    }

    /// Skins `positions` (the rest pose, or the output of
    /// [`MorphTargets::apply`](super::MorphTargets::apply)) into `out`:
    /// `out[v] = (Σ w · jointMatrix[j]) · positions[v]` over every influence of every set, in
    /// set and influence order, as a vertex shader does. In f32, exactly: each element of the
    /// blended 3 × 4 matrix is `0 + w₀m₀ + w₁m₁ + …` summed left to right, and each output
    /// coordinate is its row `r` against `(p, 1)` as `(r.x·p.x + r.z·p.z) + (r.y·p.y + r.w)`.
    /// `out` is resized and reused: a warm call allocates nothing, and writes each output once.
    ///
    /// Errors: [`PoseError::WrongLength`] for `positions` or for `matrices` (one per joint).
    pub fn apply(&self, matrices: &JointMatrices, positions: &[Vec3], out: &mut Vec<Vec3>) -> Result<(), PoseError> {
        if positions.len() != self.vertices {
            return Err(PoseError::WrongLength {
                what: "the positions to skin",
                expected: self.vertices,
                got: positions.len(),
            });
        }
        if matrices.rows.len() != self.inverse_binds.len() {
            return Err(PoseError::WrongLength {
                what: "the joint matrices",
                expected: self.inverse_binds.len(),
                got: matrices.rows.len(),
            });
        }
        out.clear();
        let rows = &matrices.rows[..];
        let (Some((first_joints, other_joints)), Some((first_weights, other_weights))) =
            (self.joints.split_first(), self.weights.split_first())
        else {
            // No influence sets means no vertices (every vertex needs weights summing to 1).
            return Ok(());
        };
        let first = positions.iter().zip(first_joints).zip(first_weights);
        if other_joints.is_empty() {
            // One set (the common case): a loop with no inner loop over sets.
            out.extend(first.map(|((p, joints), weights)| {
                let mut blend = [Vec4::ZERO; 3];
                blend_set(rows, &mut blend, joints, weights);
                transform(&blend, *p)
            }));
        } else {
            out.extend(first.enumerate().map(|(vertex, ((p, joints), weights))| {
                let mut blend = [Vec4::ZERO; 3];
                blend_set(rows, &mut blend, joints, weights);
                for (joints, weights) in other_joints.iter().zip(other_weights) {
                    blend_set(rows, &mut blend, &joints[vertex], &weights[vertex]);
                }
                transform(&blend, *p)
            }));
        }
        Ok(())
    }
}

/// Adds one set's four weighted joint matrices (as rows) to `blend`, in influence order.
#[inline(always)]
fn blend_set(rows: &[[Vec4; 3]], blend: &mut [Vec4; 3], joints: &[u16; 4], weights: &[f32; 4]) {
    for (&joint, &weight) in joints.iter().zip(weights) {
        let matrix = &rows[usize::from(joint)];
        blend[0] += weight * matrix[0];
        blend[1] += weight * matrix[1];
        blend[2] += weight * matrix[2];
    }
}

/// The blended rows against `(p, 1)`, each as `(r.x·p.x + r.z·p.z) + (r.y·p.y + r.w)` (spelled
/// out, not left to a dot product whose grouping depends on the SIMD backend).
#[inline(always)]
fn transform(blend: &[Vec4; 3], p: Vec3) -> Vec3 {
    let p = p.extend(1.0);
    let dot = |row: Vec4| {
        let q = row * p;
        (q.x + q.z) + (q.y + q.w)
    };
    Vec3::new(dot(blend[0]), dot(blend[1]), dot(blend[2]))
}
