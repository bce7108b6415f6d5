//! GPU volumes compared triangle for triangle: by the positions of their corners (whatever the
//! numbering), or by index in the order-free form that workgroup appends leave.
#![allow(dead_code)]

use shadow_volume::volume::HVertex;

/// The triangles of a volume by the positions of their corners in `vertices`, each rotated to
/// its least corner (winding kept), sorted.
pub fn position_triangles(vertices: &[HVertex], indices: &[u32]) -> Vec<[[u32; 4]; 3]> {
    let mut out: Vec<[[u32; 4]; 3]> = indices
        .chunks_exact(3)
        .map(|t| {
            let mut t = [0, 1, 2].map(|k| vertices[t[k] as usize].map(|c| (c + 0.0).to_bits()));
            let least = (0..3).min_by_key(|&k| t[k]).unwrap();
            t.rotate_left(least);
            t
        })
        .collect();
    out.sort_unstable();
    out
}
