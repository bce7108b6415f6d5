//! Mesh repair at preparation (feature `repair`): fill holes and make the winding consistent and outward, so that a
//! real scan takes the closed-mesh path (one-sided casting, about half the fill of two-sided).
//!
//! [`repair`] runs the steps the options ask for, in an order that lets each help the next:
//! 1. orientation ([`orient()`]): faces are made to agree with their neighbours across every
//!    manifold edge, so that boundaries chain into directed loops;
//! 2. hole filling ([`holes`]): each boundary loop is triangulated on its best-fit plane with
//!    spade's constrained Delaunay triangulation, or in 3D by minimum-weight triangulation where
//!    no plane fill is valid, or refused with a reason;
//! 3. orientation again, so that the components the fill has closed are turned outward.
//!
//! Input and output are plain data: a welded [`Mesh`] in, a new mesh and a [`RepairReport`] out.
//! Weld first ([`crate::mesh::weld`]): unwelded seams look like holes.
//!
//! ```
//! use glam::Vec3;
//! use shadow_volume::mesh::{Mesh, repair::{RepairOptions, repair}, shapes};
//! use shadow_volume::topology::Topology;
//!
//! // A cube with its top face removed, and one side face wound the wrong way.
//! let (positions, mut triangles) = shapes::unit_cube().into_parts();
//! let top = |t: &[u32; 3]| t.iter().all(|&i| positions[i as usize].y > 0.0);
//! triangles.retain(|t| !top(t));
//! triangles[0].swap(1, 2);
//! let open = Mesh::new(positions, triangles)?;
//! assert!(!Topology::build(&open).is_closed());
//!
//! let (fixed, report) = repair(&open, &RepairOptions::default());
//! assert!(Topology::build(&fixed).is_closed());
//! assert_eq!((report.holes_filled, report.triangles_added, report.faces_flipped), (1, 2, 1));
//! assert!(report.holes_refused.is_empty());
//! # Ok::<(), shadow_volume::MeshError>(())
//! ```

pub mod holes;
pub mod orient;
mod space_fill;

pub use holes::{FillMethod, FilledHole, HoleRefusal, HoleReport, RefusedHole, fill_holes};
pub use orient::{OrientReport, orient};
pub use space_fill::MAX_SPACE_FILL_VERTICES;

use super::Mesh;

/// Which repairs [`repair`] makes. The default makes both.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct RepairOptions {
    /// Triangulate boundary loops ([`holes`]).
    pub fill_holes: bool,
    /// Make the winding consistent and closed components outward ([`orient()`]).
    pub orient: bool,
}

impl Default for RepairOptions {
    fn default() -> RepairOptions {
        RepairOptions { fill_holes: true, orient: true }
    }
}

/// What [`repair`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RepairReport {
    /// Boundary loops triangulated.
    pub holes_filled: usize,
    /// Of those, the loops triangulated in 3D because no plane fill was valid
    /// ([`FillMethod::Space`]).
    pub holes_filled_in_3d: usize,
    /// Boundary loops left open, each with its reason.
    pub holes_refused: Vec<RefusedHole>,
    /// Triangles the fills added (appended after the original triangles).
    pub triangles_added: usize,
    /// Original faces whose winding the result reverses.
    pub faces_flipped: usize,
    /// Closed components turned outward because their signed volume was negative.
    pub components_turned_outward: usize,
    /// Edges with more than two faces, left alone (in the result).
    pub non_manifold_edges: usize,
    /// Manifold edges whose two faces cannot agree (a Möbius-like component), left alone.
    pub non_orientable_edges: usize,
}

/// Repairs `mesh` as `options` ask (see the module docs for the order of the steps).
pub fn repair(mesh: &Mesh, options: &RepairOptions) -> (Mesh, RepairReport) {
    let original = mesh.triangles().len();
    let mut report = RepairReport::default();
    let mut current = mesh.clone();
    let mut flipped = vec![false; original];
    let orient_pass = |mesh: &Mesh, flipped: &mut [bool], report: &mut RepairReport| {
        let (oriented, pass) = orient::orient_with_mask(mesh);
        for (f, &flip) in flipped.iter_mut().zip(&pass.mask) {
            *f ^= flip;
        }
        report.components_turned_outward += pass.report.components_turned_outward;
        report.non_manifold_edges = pass.report.non_manifold_edges;
        report.non_orientable_edges = pass.report.non_orientable_edges;
        oriented
    };
    if options.orient {
        current = orient_pass(&current, &mut flipped, &mut report);
    }
    if options.fill_holes {
        let (filled, holes) = fill_holes(&current);
        report.holes_filled = holes.filled.len();
        report.holes_filled_in_3d = holes.filled.iter().filter(|h| h.method == FillMethod::Space).count();
        report.triangles_added = holes.triangles_added;
        report.holes_refused = holes.refused;
        current = filled;
        if options.orient && report.holes_filled > 0 {
            current = orient_pass(&current, &mut flipped, &mut report);
        }
    }
    if !options.orient {
        report.non_manifold_edges = EdgeTable::new(current.triangles()).non_manifold_edges();
    }
    report.faces_flipped = flipped.iter().filter(|&&f| f).count();
    (current, report)
}

/// One directed half-edge of a face, keyed by its undirected edge.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct HalfEdge {
    /// `lo << 32 | hi`, the undirected edge.
    key: u64,
    face: u32,
    /// The face traverses the edge from `lo` to `hi`.
    forward: bool,
}

/// Every half-edge of the faces without a repeated index, sorted by undirected edge, so that
/// the faces of one edge are adjacent. Boundary, manifold and non-manifold edges are then runs
/// of length 1, 2 and more.
struct EdgeTable {
    half_edges: Vec<HalfEdge>,
}

impl EdgeTable {
    fn new(triangles: &[[u32; 3]]) -> EdgeTable {
        let mut half_edges = Vec::with_capacity(triangles.len() * 3);
        for (face, t) in triangles.iter().enumerate() {
            if t[0] == t[1] || t[1] == t[2] || t[2] == t[0] {
                continue;
            }
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                half_edges.push(HalfEdge { key: edge_key(a, b), face: face as u32, forward: a < b });
            }
        }
        half_edges.sort_unstable();
        EdgeTable { half_edges }
    }

    /// The runs of half-edges that share an undirected edge.
    fn runs(&self) -> impl Iterator<Item = &[HalfEdge]> {
        self.half_edges.chunk_by(|a, b| a.key == b.key)
    }

    fn non_manifold_edges(&self) -> usize {
        self.runs().filter(|run| run.len() > 2).count()
    }

    /// The face of the undirected edge `a`–`b` when it has exactly one.
    fn only_face(&self, a: u32, b: u32) -> Option<u32> {
        let key = edge_key(a, b);
        let (at, end) =
            (self.half_edges.partition_point(|h| h.key < key), self.half_edges.partition_point(|h| h.key <= key));
        (end == at + 1).then(|| self.half_edges[at].face)
    }

    /// Whether the mesh has the undirected edge `a`–`b`.
    fn contains(&self, a: u32, b: u32) -> bool {
        let key = edge_key(a, b);
        let at = self.half_edges.partition_point(|h| h.key < key);
        self.half_edges.get(at).is_some_and(|h| h.key == key)
    }
}

fn edge_key(a: u32, b: u32) -> u64 {
    (u64::from(a.min(b)) << 32) | u64::from(a.max(b))
}
