//! Orientation: consistent winding across each component, and closed components outward.
//!
//! Faces are joined across manifold edges (exactly two faces). A breadth-first search from the
//! lowest face of each component decides, for every face, whether it must flip to agree with
//! its neighbours, that is, to traverse each shared edge opposite to the neighbour. A component
//! keeps the winding of its majority of faces. Edges with more than two faces join nothing and
//! are counted; so are manifold edges whose faces cannot be made to agree (a Möbius-like
//! component), which are left as they are.
//!
//! A component that ends up closed (no boundary, non-manifold or disagreeing edge) and has a
//! negative signed volume is turned inside out, so it faces outward. Each closed component is
//! judged on its own: the inner wall of a hollow solid, which should face inward, is turned
//! outward too.

use std::collections::VecDeque;

use super::{EdgeTable, Mesh};

/// What [`orient`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct OrientReport {
    /// Faces whose winding was reversed.
    pub faces_flipped: usize,
    /// Closed components turned outward because their signed volume was negative.
    pub components_turned_outward: usize,
    /// Components joined across manifold edges (faces with a repeated index are left out).
    pub components: usize,
    /// Edges with more than two faces, which join no faces.
    pub non_manifold_edges: usize,
    /// Manifold edges whose two faces cannot agree, left alone.
    pub non_orientable_edges: usize,
}

/// The mesh with consistent, outward winding where it can be decided (see the module docs).
///
/// ```
/// use shadow_volume::mesh::{repair::orient, shapes};
/// use shadow_volume::topology::{MeshDiagnostics, Topology};
///
/// let inward = shapes::inward_sphere(2);
/// let (outward, report) = orient(&inward);
/// assert_eq!(report.faces_flipped, inward.triangles().len());
/// let d = MeshDiagnostics::compute(&outward, &Topology::build(&outward), outward.positions().len(), 0);
/// assert!(d.closed && d.signed_volume > 0.0);
/// ```
pub fn orient(mesh: &Mesh) -> (Mesh, OrientReport) {
    let (oriented, pass) = orient_with_mask(mesh);
    (oriented, pass.report)
}

/// The result of one pass: which faces flipped, and the counts.
pub(super) struct OrientPass {
    pub mask: Vec<bool>,
    pub report: OrientReport,
}

pub(super) fn orient_with_mask(mesh: &Mesh) -> (Mesh, OrientPass) {
    let triangles = mesh.triangles();
    let face_count = triangles.len();
    let table = EdgeTable::new(triangles);

    // Neighbours across manifold edges, as CSR: (neighbour, same direction).
    let mut degree = vec![0u32; face_count + 1];
    // A face on a boundary or non-manifold edge cannot be part of a closed component.
    let mut open_face = vec![false; face_count];
    let mut report = OrientReport::default();
    for run in table.runs() {
        match run {
            [a, b] if a.face != b.face => {
                degree[a.face as usize + 1] += 1;
                degree[b.face as usize + 1] += 1;
            }
            _ => {
                if run.len() > 2 {
                    report.non_manifold_edges += 1;
                }
                run.iter().for_each(|h| open_face[h.face as usize] = true);
            }
        }
    }
    for f in 0..face_count {
        degree[f + 1] += degree[f];
    }
    let mut cursor = degree.clone();
    let mut neighbours = vec![(0u32, false); degree[face_count] as usize];
    for run in table.runs() {
        if let [a, b] = run
            && a.face != b.face
        {
            let same = a.forward == b.forward;
            for (from, to) in [(a.face, b.face), (b.face, a.face)] {
                neighbours[cursor[from as usize] as usize] = (to, same);
                cursor[from as usize] += 1;
            }
        }
    }
    drop(cursor);

    let positions = mesh.positions();
    let origin = mesh.bounds().center().as_dvec3();
    let signed_volume = |face: usize, flip: bool| {
        let [a, b, c] = triangles[face].map(|i| positions[i as usize].as_dvec3() - origin);
        let v = a.dot(b.cross(c));
        if flip { -v } else { v }
    };

    let mut mask = vec![false; face_count];
    let mut visited = vec![false; face_count];
    let mut queue = VecDeque::new();
    let mut component = Vec::new();
    for seed in 0..face_count {
        let t = triangles[seed];
        if visited[seed] || t[0] == t[1] || t[1] == t[2] || t[2] == t[0] {
            continue;
        }
        report.components += 1;
        visited[seed] = true;
        queue.push_back(seed as u32);
        component.clear();
        let mut closed = true;
        while let Some(face) = queue.pop_front() {
            let face = face as usize;
            component.push(face);
            closed &= !open_face[face];
            for &(next, same) in &neighbours[degree[face] as usize..degree[face + 1] as usize] {
                // Same traversal direction: exactly one of the two must flip.
                let wanted = mask[face] ^ same;
                let next = next as usize;
                if !visited[next] {
                    visited[next] = true;
                    mask[next] = wanted;
                    queue.push_back(next as u32);
                } else if mask[next] != wanted {
                    closed = false;
                    // Seen from both faces: count it once.
                    if face < next {
                        report.non_orientable_edges += 1;
                    }
                }
            }
        }
        let flips = component.iter().filter(|&&f| mask[f]).count();
        let mut invert = 2 * flips > component.len();
        if closed {
            let volume: f64 = component.iter().map(|&f| signed_volume(f, mask[f] ^ invert)).sum();
            if volume < 0.0 {
                invert = !invert;
                report.components_turned_outward += 1;
            }
        }
        if invert {
            component.iter().for_each(|&f| mask[f] = !mask[f]);
        }
    }

    let oriented: Vec<[u32; 3]> =
        triangles.iter().zip(&mask).map(|(&[a, b, c], &flip)| if flip { [a, c, b] } else { [a, b, c] }).collect();
    report.faces_flipped = mask.iter().filter(|&&f| f).count();
    let mesh = Mesh { positions: positions.to_vec(), triangles: oriented };
    (mesh, OrientPass { mask, report })
}
