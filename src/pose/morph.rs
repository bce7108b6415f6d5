//! Morph targets: the base positions plus the weighted POSITION deltas of every target.

use glam::Vec3;

use super::PoseError;

/// The POSITION deltas of a mesh's morph targets, checked once and stored flat (x, y, z per
/// vertex), so that each target's pass is one vectorising multiply-add over `3 × vertices`
/// floats.
#[derive(Debug, Clone, PartialEq)]
pub struct MorphTargets {
    vertices: usize,
    deltas: Vec<Vec<f32>>,
}

impl MorphTargets {
    /// Targets for a mesh of `vertices` vertices, one delta per vertex in each.
    ///
    /// Errors: [`PoseError::WrongLength`] for a target of another length,
    /// [`PoseError::NonFiniteDelta`] naming the target and vertex.
    pub fn new(vertices: usize, targets: &[Vec<Vec3>]) -> Result<MorphTargets, PoseError> {
        let mut deltas = Vec::with_capacity(targets.len());
        for (target, positions) in targets.iter().enumerate() {
            if positions.len() != vertices {
                return Err(PoseError::WrongLength {
                    what: "a morph target",
                    expected: vertices,
                    got: positions.len(),
                });
            }
            if let Some(vertex) = positions.iter().position(|d| !d.is_finite()) {
                return Err(PoseError::NonFiniteDelta { target, vertex });
            }
            deltas.push(bytemuck::cast_slice::<Vec3, f32>(positions).to_vec());
        }
        Ok(MorphTargets { vertices, deltas })
    }

    /// How many targets there are (the length the weights must have).
    pub fn len(&self) -> usize {
        self.deltas.len()
    }

    /// Whether there are no targets.
    pub fn is_empty(&self) -> bool {
        self.deltas.is_empty()
    }

    /// `out[v] = base[v] + Σ weights[i] · delta_i[v]`, targets added in order (a target whose
    /// weight is 0 is skipped: it adds nothing). `out` is resized to the vertex count and
    /// reused: a warm call allocates nothing.
    ///
    /// Errors: [`PoseError::WrongLength`] for `base`, [`PoseError::MorphWeightCount`] when the
    /// weights do not match the targets, [`PoseError::NonFiniteMorphWeight`].
    pub fn apply(&self, base: &[Vec3], weights: &[f32], out: &mut Vec<Vec3>) -> Result<(), PoseError> {
        if base.len() != self.vertices {
            return Err(PoseError::WrongLength {
                what: "the base positions",
                expected: self.vertices,
                got: base.len(),
            });
        }
        if weights.len() != self.deltas.len() {
            return Err(PoseError::MorphWeightCount { targets: self.deltas.len(), got: weights.len() });
        }
        if let Some(target) = weights.iter().position(|w| !w.is_finite()) {
            return Err(PoseError::NonFiniteMorphWeight { target, weight: weights[target] });
        }
        out.clear();
        out.extend_from_slice(base);
        let flat: &mut [f32] = bytemuck::cast_slice_mut(out.as_mut_slice());
        for (&weight, delta) in weights.iter().zip(&self.deltas) {
            if weight == 0.0 {
                continue;
            }
            for (position, &d) in flat.iter_mut().zip(delta) {
                *position += weight * d;
            }
        }
        Ok(())
    }
}
