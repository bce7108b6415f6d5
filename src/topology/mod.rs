//! Stage 2, topology: one record per edge, with its adjacent faces and the direction in which
//! each traverses it, built in O(n) by a vertex-star (CSR) scan.
//!
//! Every half-edge `a → b` of a triangle is filed under its smaller vertex. Each vertex's star
//! is then tiny (about six half-edges on a closed mesh), so sorting it by the other vertex and
//! pairing opposite directions is cheap and needs no hash map.
//!
//! Records come in three contiguous runs, in this order, so the silhouette loop over the
//! (usually dominant) manifold run has no branches on the kind:
//! - manifold: `faces[0]` traverses `v[0] → v[1]`, `faces[1]` traverses `v[1] → v[0]`;
//! - inconsistent: both faces traverse `v[0] → v[1]` (their windings disagree);
//! - boundary-like: one face, traversing `v[0] → v[1]`, and `faces[1] == NO_FACE`. Boundary
//!   edges and the leftovers of non-manifold edges land here.
//!
//! An edge shared by more than two faces is non-manifold: its half-edges are paired greedily in
//! opposite directions (as OGRE does) and the leftovers become boundary-like records. Triangles
//! with a repeated index contribute no edges: their half-edges would cancel in every count.

mod diagnostics;

pub use diagnostics::MeshDiagnostics;

use crate::mesh::Mesh;

/// A topology cannot be built.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum TopologyError {
    /// More faces than `u32` half-edge offsets can hold.
    #[error("{faces} triangles is more than the topology can count in u32 ({max}); split the mesh", max = Mesh::MAX_TRIANGLES)]
    TooLarge { faces: usize },
}

/// Checks that `faces` triangles fit the topology's `u32` counts: at most
/// [`Mesh::MAX_TRIANGLES`] `= ⌊(2³² − 1) / 3⌋`. Star offsets count half-edges, three per face,
/// and every edge record consumes at least one half-edge, so both stay within `u32::MAX`; face
/// ids then fit the 31 bits a star entry keeps for them, and never reach [`NO_FACE`].
///
/// ```
/// use shadow_volume::{mesh::Mesh, topology::{TopologyError, check_face_count}};
///
/// assert!(check_face_count(Mesh::MAX_TRIANGLES).is_ok());
/// let faces = Mesh::MAX_TRIANGLES + 1;
/// assert_eq!(check_face_count(faces), Err(TopologyError::TooLarge { faces }));
/// ```
pub fn check_face_count(faces: usize) -> Result<(), TopologyError> {
    if faces > Mesh::MAX_TRIANGLES { Err(TopologyError::TooLarge { faces }) } else { Ok(()) }
}

/// Marks the missing second face of a boundary-like record.
pub const NO_FACE: u32 = u32::MAX;

/// One edge record: two vertices and up to two faces (see the module docs for directions).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct Edge {
    pub v: [u32; 2],
    pub faces: [u32; 2],
}

/// What kind of record an edge is, by the run it sits in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EdgeKind {
    Manifold,
    Inconsistent,
    BoundaryLike,
}

/// Counts over undirected edges (distinct vertex pairs), as the diagnostics report them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct EdgeCounts {
    /// Distinct undirected edges.
    pub edges: usize,
    /// Edges with exactly one face.
    pub boundary: usize,
    /// Edges with more than two faces.
    pub non_manifold: usize,
    /// Edges with exactly two faces that traverse it in the same direction.
    pub inconsistent: usize,
}

/// The edge topology of a mesh.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Topology {
    edges: Vec<Edge>,
    manifold_end: usize,
    inconsistent_end: usize,
    counts: EdgeCounts,
    face_count: usize,
    vertex_count: usize,
    index_degenerate_faces: usize,
}

impl Topology {
    /// Builds the topology of `mesh` in O(n).
    ///
    /// ```
    /// use shadow_volume::{mesh::shapes, topology::Topology};
    ///
    /// let topology = Topology::build(&shapes::unit_cube());
    /// assert_eq!(topology.counts().edges, 18);
    /// assert!(topology.is_closed());
    /// ```
    pub fn build(mesh: &Mesh) -> Topology {
        Topology::from_triangles(mesh.positions().len(), mesh.triangles())
            .expect("a Mesh holds at most Mesh::MAX_TRIANGLES triangles")
    }

    /// Builds the topology of raw triangles over `vertex_count` vertices. Every index must be
    /// below `vertex_count` (a [`Mesh`] guarantees it); more than [`Mesh::MAX_TRIANGLES`]
    /// triangles is [`TopologyError::TooLarge`] (see [`check_face_count`]).
    pub fn from_triangles(vertex_count: usize, triangles: &[[u32; 3]]) -> Result<Topology, TopologyError> {
        Topology::from_triangles_in(vertex_count, triangles, &mut Vec::new())
    }

    /// [`Topology::build`] with the vertex stars in `scratch` (resized, its contents
    /// overwritten), so that preparation reuses pages that an earlier stage touched.
    pub(crate) fn build_in(mesh: &Mesh, scratch: &mut Vec<u64>) -> Topology {
        Topology::from_triangles_in(mesh.positions().len(), mesh.triangles(), scratch)
            .expect("a Mesh holds at most Mesh::MAX_TRIANGLES triangles")
    }

    fn from_triangles_in(
        vertex_count: usize,
        triangles: &[[u32; 3]],
        scratch: &mut Vec<u64>,
    ) -> Result<Topology, TopologyError> {
        check_face_count(triangles.len())?;
        // Star ends: half-edges filed under their smaller vertex, counted, then summed so that
        // `offsets[v]` is one past the end of v's star.
        let mut offsets = vec![0u32; vertex_count + 1];
        let mut index_degenerate_faces = 0;
        for t in triangles {
            if t[0] == t[1] || t[1] == t[2] || t[2] == t[0] {
                index_degenerate_faces += 1;
                continue;
            }
            for k in 0..3 {
                offsets[t[k].min(t[(k + 1) % 3]) as usize] += 1;
            }
        }
        for i in 0..vertex_count {
            offsets[i + 1] += offsets[i];
        }
        // Star entries: (other vertex << 32) | (face << 1) | reversed, reversed when the face
        // traverses the edge from the larger vertex to the smaller. Each star fills from its
        // end down, which leaves `offsets[v]` at its start (stars are sorted below, so the
        // filling order does not matter).
        // Every slot is written below, so the scratch's old contents need no clearing.
        scratch.resize(offsets[vertex_count] as usize, 0);
        let stars = scratch.as_mut_slice();
        for (face, t) in triangles.iter().enumerate() {
            if t[0] == t[1] || t[1] == t[2] || t[2] == t[0] {
                continue;
            }
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let (lo, hi, reversed) = if a < b { (a, b, 0) } else { (b, a, 1) };
                let slot = &mut offsets[lo as usize];
                *slot -= 1;
                stars[*slot as usize] = (u64::from(hi) << 32) | ((face as u64) << 1) | reversed;
            }
        }

        let mut edges = Vec::with_capacity(stars.len() / 2 + 16);
        let mut inconsistent = Vec::new();
        let mut boundary = Vec::new();
        let mut counts = EdgeCounts::default();
        for lo in 0..vertex_count {
            let star = &mut stars[offsets[lo] as usize..offsets[lo + 1] as usize];
            sort_small(star);
            let lo = lo as u32;
            let mut start = 0;
            while start < star.len() {
                let hi = (star[start] >> 32) as u32;
                let mut end = start + 1;
                while end < star.len() && (star[end] >> 32) as u32 == hi {
                    end += 1;
                }
                counts.edges += 1;
                let group = &star[start..end];
                let face = |entry: u64| (entry as u32) >> 1;
                let reversed = |entry: u64| entry & 1 == 1;
                // Oriented so that faces[0] traverses v[0] -> v[1].
                let record = |first: u64, second: u32| {
                    let v = if reversed(first) { [hi, lo] } else { [lo, hi] };
                    Edge { v, faces: [face(first), second] }
                };
                match *group {
                    [only] => {
                        counts.boundary += 1;
                        boundary.push(record(only, NO_FACE));
                    }
                    [x, y] if reversed(x) != reversed(y) => edges.push(record(x, face(y))),
                    [x, y] => {
                        counts.inconsistent += 1;
                        inconsistent.push(record(x, face(y)));
                    }
                    _ => {
                        counts.non_manifold += 1;
                        let (forward, backward): (Vec<u64>, Vec<u64>) = group.iter().partition(|&&e| !reversed(e));
                        let pairs = forward.len().min(backward.len());
                        for (&f, &b) in forward.iter().zip(&backward) {
                            edges.push(record(f, face(b)));
                        }
                        for &left in forward[pairs..].iter().chain(&backward[pairs..]) {
                            boundary.push(record(left, NO_FACE));
                        }
                    }
                }
                start = end;
            }
        }
        let manifold_end = edges.len();
        edges.append(&mut inconsistent);
        let inconsistent_end = edges.len();
        edges.append(&mut boundary);
        Ok(Topology {
            edges,
            manifold_end,
            inconsistent_end,
            counts,
            face_count: triangles.len(),
            vertex_count,
            index_degenerate_faces,
        })
    }

    /// Every record: manifold, then inconsistent, then boundary-like.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }
    /// Records whose two faces traverse the edge in opposite directions.
    pub fn manifold_edges(&self) -> &[Edge] {
        &self.edges[..self.manifold_end]
    }
    /// Records whose two faces traverse the edge in the same direction.
    pub fn inconsistent_edges(&self) -> &[Edge] {
        &self.edges[self.manifold_end..self.inconsistent_end]
    }
    /// Records with one face: boundary edges and non-manifold leftovers.
    pub fn boundary_like_edges(&self) -> &[Edge] {
        &self.edges[self.inconsistent_end..]
    }
    /// The kind of record `index` in [`Topology::edges`].
    pub fn kind(&self, index: usize) -> EdgeKind {
        if index < self.manifold_end {
            EdgeKind::Manifold
        } else if index < self.inconsistent_end {
            EdgeKind::Inconsistent
        } else {
            EdgeKind::BoundaryLike
        }
    }
    pub fn counts(&self) -> EdgeCounts {
        self.counts
    }
    /// Every edge manifold and consistently wound.
    pub fn is_closed(&self) -> bool {
        self.counts.boundary == 0 && self.counts.non_manifold == 0 && self.counts.inconsistent == 0
    }
    pub fn face_count(&self) -> usize {
        self.face_count
    }
    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }
    /// Triangles with a repeated vertex index; they contribute no edges.
    pub fn index_degenerate_faces(&self) -> usize {
        self.index_degenerate_faces
    }
    /// Bytes held by the finished topology.
    pub fn heap_bytes(&self) -> usize {
        self.edges.capacity() * std::mem::size_of::<Edge>()
    }
}

/// Insertion sort: vertex stars hold a handful of entries.
#[inline]
fn sort_small(star: &mut [u64]) {
    if star.len() > 24 {
        star.sort_unstable();
        return;
    }
    for i in 1..star.len() {
        let x = star[i];
        let mut j = i;
        while j > 0 && star[j - 1] > x {
            star[j] = star[j - 1];
            j -= 1;
        }
        star[j] = x;
    }
}
