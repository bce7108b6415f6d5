//! Whether a volume is closed: every directed edge of its triangles matched by its reverse, as a
//! multiset. A z-fail volume must be, or the stencil counts go wrong where the gap shows; a
//! z-pass volume (sides only) is open by design.

use std::collections::HashMap;

/// An edge of a volume's triangles that the other triangles do not run back along.
///
/// `a < b`; `balance` is how many more times the triangles run `a → b` than `b → a` (negative
/// when `b → a` is the one in excess).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the edge between volume vertices {a} and {b} is unmatched (balance {balance})")]
pub struct OpenEdge {
    pub a: u32,
    pub b: u32,
    pub balance: i64,
}

/// The closure check with its edge table kept between calls, so that checking many volumes
/// reuses one allocation.
#[derive(Clone, Debug, Default)]
pub struct EdgeBalance {
    balance: HashMap<(u32, u32), i64>,
}

impl EdgeBalance {
    pub fn new() -> EdgeBalance {
        EdgeBalance::default()
    }

    /// [`check_closed`], reusing this table.
    pub fn check(&mut self, indices: &[u32]) -> Result<(), OpenEdge> {
        self.balance.clear();
        for t in indices.chunks_exact(3) {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if a != b {
                    *self.balance.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 };
                }
            }
        }
        // The smallest open edge, so the answer does not depend on the table's order.
        match self.balance.iter().filter(|&(_, &n)| n != 0).min() {
            Some((&(a, b), &balance)) => Err(OpenEdge { a, b, balance }),
            None => Ok(()),
        }
    }
}

/// Checks that the triangles `indices` (three per triangle; a trailing partial triangle is
/// ignored) form a closed surface: every directed edge is matched by its reverse. Edges from a
/// vertex to itself are skipped. On failure, the open edge with the smallest vertex pair.
///
/// Pass a z-fail volume's whole index range ([`VolumeRanges::zfail`](super::VolumeRanges::zfail));
/// the sides alone are open.
///
/// ```
/// use shadow_volume::{Light, ShadowCaster, VolumeOptions, VolumeScratch, glam::Vec3, mesh::shapes};
/// use shadow_volume::volume::{VolumeBuffers, check_closed};
///
/// let caster = ShadowCaster::new(&shapes::torus(1.0, 0.3, 12, 8));
/// let mut volume = VolumeBuffers::new();
/// let light = Light::point(Vec3::new(0.5, 3.0, 0.2))?;
/// caster.build(&light, &VolumeOptions::zfail(), &mut VolumeScratch::new(), &mut volume)?;
/// assert!(check_closed(volume.indices()).is_ok());
///
/// // Without its last triangle, the volume has a hole.
/// let indices = volume.indices();
/// assert!(check_closed(&indices[..indices.len() - 3]).is_err());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn check_closed(indices: &[u32]) -> Result<(), OpenEdge> {
    EdgeBalance::new().check(indices)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tetrahedron, wound consistently.
    const TETRAHEDRON: [u32; 12] = [0, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2];

    #[test]
    fn a_missing_triangle_names_its_smallest_edge() {
        assert_eq!(check_closed(&TETRAHEDRON), Ok(()));
        // Without 1 2 3, its edges 1→2, 2→3 and 3→1 are run only the other way by the rest.
        let open = check_closed(&[0, 2, 1, 0, 1, 3, 0, 3, 2]);
        assert_eq!(open, Err(OpenEdge { a: 1, b: 2, balance: -1 }));
    }

    #[test]
    fn a_triangle_twice_over_is_open_and_the_table_is_reused() {
        let mut balance = EdgeBalance::new();
        let doubled: Vec<u32> = TETRAHEDRON.iter().chain(&TETRAHEDRON[..3]).copied().collect();
        assert_eq!(balance.check(&doubled), Err(OpenEdge { a: 0, b: 1, balance: -1 }));
        assert_eq!(balance.check(&TETRAHEDRON), Ok(()));
    }
}
