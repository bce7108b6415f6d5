//! Volumes compared by position, whatever the vertex numbering: include with
//! `#[path = "common/position_triangles.rs"] mod position_triangles;`.

use shadow_volume::volume::VolumeBuffers;

pub type PositionTriangle = [[u32; 4]; 3];

/// The triangles of `range` by the bits of their corners, each rotated to start at its least
/// corner (the winding is kept), sorted: a multiset that no numbering can change.
pub fn position_triangles(volume: &VolumeBuffers, range: std::ops::Range<usize>) -> Vec<PositionTriangle> {
    let mut out: Vec<PositionTriangle> = volume
        .triangles(range)
        .map(|t| {
            let mut t = t.map(|v| v.map(f32::to_bits));
            let least = (0..3).min_by_key(|&k| t[k]).unwrap();
            t.rotate_left(least);
            t
        })
        .collect();
    out.sort_unstable();
    out
}
