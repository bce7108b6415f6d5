//! Compact far caps for point lights: the silhouette loops, as seen from the light,
//! triangulated (constrained Delaunay, spade) instead of one far triangle per casting face.
//!
//! Why it is exact: the far cap lies on the sphere at infinity, and both caps are 2-chains there
//! whose boundary is the signed silhouette (that is what closes the volume against its sides).
//! When every casting direction lies in one open half-space, central projection onto a plane
//! facing the light maps that half of the sphere onto the plane, great circles onto lines, and
//! the far triangles onto straight triangles. In the plane a 2-chain is fixed by its boundary:
//! each point is covered, with sign, by the winding number of the silhouette around it. So any
//! triangulation of the projected loops, each triangle emitted as often and with the
//! orientation its winding number asks, gives the same stencil as the full cap.

use glam::{DVec3, Vec3};

use crate::mesh::Bounds;
use crate::silhouette::SilhouetteEdge;

/// Which far cap a z-fail volume for a point light gets.
///
/// The default is [`FarCap::Full`]: measured on the fixtures and CGAL scans (`benches/far_cap.rs`),
/// the compact cap has 0.92–1.00 triangles per silhouette edge (5–16× fewer than the full cap)
/// but takes 1.2–11× longer to build, so it pays for bakes and upload-bound engines, not for
/// per-frame rebuilds. `bake` uses compact by default.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum FarCap {
    /// The silhouette loops triangulated: about one triangle per silhouette edge. Falls back to
    /// [`FarCap::Full`] (and says why, see [`FarCapFallback`]) where it does not apply.
    Compact,
    /// One far triangle per casting face.
    #[default]
    Full,
}

impl FarCap {
    /// `"compact"` or `"full"`, as the CLI spells it.
    pub fn name(self) -> &'static str {
        match self {
            FarCap::Compact => "compact",
            FarCap::Full => "full",
        }
    }
}

/// Why the far cap is not the constrained triangulation that [`FarCap::Compact`] asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum FarCapFallback {
    /// No plane through the light has the whole caster strictly on one side (the light is
    /// inside or on the caster's hull, say), so the far cap cannot be projected onto a plane:
    /// the full cap is built.
    NotOneSided,
    /// Finite extrusion ([`Extrusion::ToRange`](crate::volume::Extrusion::ToRange)): its far
    /// cap is flat chords at the reach, which only the full cap is sized for. The full cap is
    /// built.
    FiniteExtrusion,
    /// The compact cap would have no fewer triangles than the full one (small casters,
    /// two-sided casting with overlapping layers): the full cap is built.
    NotSmaller,
    /// Two silhouette edges cross as seen from the light (usual for non-convex casters), so a
    /// triangulation would need vertices that are not silhouette vertices. The compact cap is
    /// a fan instead: from one vertex of each connected part of the silhouette, one triangle
    /// per edge. As many triangles and the same stencil, with more overdraw.
    SilhouetteCrossing,
    /// Two silhouette vertices lie on one ray from the light: a fan, as for crossings.
    SharedDirection,
    /// Three silhouette directions lie in one plane through the light (a light in the plane of
    /// a face, say), which would give the compact cap a triangle of no area: the full cap is
    /// built.
    CoplanarDirections,
    /// The projected coordinates are beyond what the triangulation accepts: a fan.
    OutOfRange,
    /// The crate was built without the `compact-caps` feature (no triangulator): a fan.
    FeatureDisabled,
}

impl FarCapFallback {
    /// `"not_one_sided"`, `"silhouette_crossing"`, …, as the CLI's JSON spells it.
    pub fn name(self) -> &'static str {
        match self {
            FarCapFallback::NotOneSided => "not_one_sided",
            FarCapFallback::FiniteExtrusion => "finite_extrusion",
            FarCapFallback::NotSmaller => "not_smaller",
            FarCapFallback::SilhouetteCrossing => "silhouette_crossing",
            FarCapFallback::SharedDirection => "shared_direction",
            FarCapFallback::CoplanarDirections => "coplanar_directions",
            FarCapFallback::OutOfRange => "out_of_range",
            FarCapFallback::FeatureDisabled => "feature_disabled",
        }
    }
}

/// The compact far cap of `silhouette` as mesh-vertex triples (each sent to its far copy), seen
/// from `light`; `normal` must have every casting direction strictly in front of the light.
/// The constrained triangulation where it exists, else a fan (`Ok` with the reason); `Err` when
/// the full cap must be built.
pub(crate) fn compact_far_cap(
    positions: &[Vec3],
    light: Vec3,
    normal: DVec3,
    silhouette: &[SilhouetteEdge],
    ids: &mut Vec<u32>,
    out: &mut Vec<[u32; 3]>,
) -> Result<Option<FarCapFallback>, FarCapFallback> {
    out.clear();
    ids.clear();
    ids.extend(silhouette.iter().filter(|e| e.multiplicity != 0).flat_map(|e| e.v));
    ids.sort_unstable();
    ids.dedup();
    if ids.is_empty() {
        return Ok(None);
    }
    #[cfg(feature = "compact-caps")]
    let reason = triangulate::triangulate(positions, light, normal, silhouette, ids, out).err();
    #[cfg(not(feature = "compact-caps"))]
    let reason = {
        let _ = normal;
        Some(FarCapFallback::FeatureDisabled)
    };
    if reason.is_some() {
        out.clear();
        fan(silhouette, ids, out);
    }
    // Three directions in one plane with the light (a spoke along an edge, or collinear points
    // that the projection's rounding spread apart) make a triangle with no area at infinity.
    // Dropping it would leave a T-junction, keeping it a degenerate triangle: the full cap.
    let at = |p: DVec3| robust::Coord3D { x: p.x, y: p.y, z: p.z };
    let l = at(light.as_dvec3());
    let flat = out.iter().any(|t| {
        let [a, b, c] = t.map(|i| at(positions[i as usize].as_dvec3()));
        robust::orient3d(l, a, b, c) == 0.0
    });
    if flat { Err(FarCapFallback::CoplanarDirections) } else { Ok(reason) }
}

/// A fan over each connected part of the silhouette from its first vertex. The triangle
/// (o, a, b) has boundary o→a + a→b + b→o: summed over a closed part, the spokes cancel and
/// the boundary is the silhouette, which is all a far cap needs (see the module docs).
fn fan(silhouette: &[SilhouetteEdge], ids: &[u32], out: &mut Vec<[u32; 3]>) {
    let index = |id: u32| ids.binary_search(&id).unwrap_or(0);
    // Union-find over the silhouette vertices, the root being a part's smallest index.
    let mut parent: Vec<usize> = (0..ids.len()).collect();
    fn root(parent: &mut [usize], mut k: usize) -> usize {
        while parent[k] != k {
            parent[k] = parent[parent[k]];
            k = parent[k];
        }
        k
    }
    for edge in silhouette.iter().filter(|e| e.multiplicity != 0) {
        let (a, b) = (root(&mut parent, index(edge.v[0])), root(&mut parent, index(edge.v[1])));
        parent[a.max(b)] = a.min(b);
    }
    for edge in silhouette.iter().filter(|e| e.multiplicity != 0) {
        let o = ids[root(&mut parent, index(edge.v[0]))];
        let [a, b] = edge.v;
        if o != a && o != b {
            let triangle = if edge.multiplicity > 0 { [o, a, b] } else { [o, b, a] };
            out.extend(std::iter::repeat_n(triangle, edge.multiplicity.unsigned_abs() as usize));
        }
    }
}

/// A unit direction `n` with `n · (v - L) > 0` for every point of `bounds`, when the light lies
/// clearly outside the bounds' sphere (a cheap test that settles most lights).
pub(crate) fn direction_past_bounds(light: Vec3, bounds: &Bounds) -> Option<DVec3> {
    let (min, max) = (bounds.min.as_dvec3(), bounds.max.as_dvec3());
    let (center, radius) = ((min + max) * 0.5, (max - min).length() * 0.5);
    let towards = center - light.as_dvec3();
    let distance = towards.length();
    (distance > radius * (1.0 + 1e-6) + 1e-30).then(|| towards / distance)
}

/// A unit direction with every point of `points` strictly in front of the light along it (with
/// a margin that survives rounding), tried along the mean of the points' directions.
pub(crate) fn direction_of_points(light: Vec3, points: impl Iterator<Item = Vec3> + Clone) -> Option<DVec3> {
    let light = light.as_dvec3();
    let unit = |p: Vec3| (p.as_dvec3() - light).try_normalize();
    let mut sum = DVec3::ZERO;
    for p in points.clone() {
        sum += unit(p)?;
    }
    let n = sum.try_normalize()?;
    points.into_iter().all(|p| unit(p).is_some_and(|u| n.dot(u) > 1e-6)).then_some(n)
}

#[cfg(feature = "compact-caps")]
mod triangulate {
    use glam::{DVec3, Vec3};
    use spade::handles::{FixedVertexHandle, OUTER_FACE};
    use spade::{ConstrainedDelaunayTriangulation, HasPosition, Point2, Triangulation};

    use super::FarCapFallback;
    use crate::silhouette::SilhouetteEdge;

    /// A projected silhouette vertex, keeping its mesh vertex id (spade merges duplicates).
    #[derive(Clone, Copy, Debug)]
    struct CapVertex {
        position: Point2<f64>,
        id: u32,
    }

    impl HasPosition for CapVertex {
        type Scalar = f64;
        fn position(&self) -> Point2<f64> {
            self.position
        }
    }

    /// The constrained Delaunay triangulation of the silhouette (vertices `ids`, sorted) projected
    /// along `normal`, each triangle with the orientation and as many times as the silhouette's
    /// winding number around it asks.
    pub(super) fn triangulate(
        positions: &[Vec3],
        light: Vec3,
        normal: DVec3,
        silhouette: &[SilhouetteEdge],
        ids: &[u32],
        out: &mut Vec<[u32; 3]>,
    ) -> Result<(), FarCapFallback> {
        // An orthonormal frame of the plane n · x = 1 (in directions from the light).
        let e1 = normal.any_orthonormal_vector();
        let e2 = normal.cross(e1);
        let light = light.as_dvec3();
        let vertices: Vec<CapVertex> = ids
            .iter()
            .map(|&id| {
                let d = positions[id as usize].as_dvec3() - light;
                let t = normal.dot(d);
                let flush = |x: f64| if x.abs() < 1e-100 { 0.0 } else { x };
                CapVertex { position: Point2::new(flush(e1.dot(d) / t), flush(e2.dot(d) / t)), id }
            })
            .collect();
        let count = vertices.len();
        let mut cdt = ConstrainedDelaunayTriangulation::<CapVertex>::bulk_load_cdt(vertices, Vec::new())
            .map_err(|_| FarCapFallback::OutOfRange)?;
        if cdt.num_vertices() != count {
            return Err(FarCapFallback::SharedDirection);
        }
        // Bulk loading keeps the order when nothing merged: handle k is ids[k].
        let handle = |id: u32| FixedVertexHandle::from_index(ids.binary_search(&id).unwrap_or(0));
        // Constraints first (the triangulation changes while they go in), then the signed
        // multiplicity each constraint piece carries, from its endpoints.
        let mut pieces: Vec<(FixedVertexHandle, FixedVertexHandle, i32)> = Vec::with_capacity(silhouette.len());
        for edge in silhouette.iter().filter(|e| e.multiplicity != 0) {
            let (from, to) = (handle(edge.v[0]), handle(edge.v[1]));
            let added = cdt.try_add_constraint(from, to);
            if added.is_empty() {
                return Err(FarCapFallback::SilhouetteCrossing);
            }
            for piece in added {
                let [a, b] = cdt.directed_edge(piece).vertices().map(|v| v.fix());
                pieces.push((a, b, edge.multiplicity));
            }
        }
        // Flow across each undirected edge, along its even-numbered direction.
        let mut flow = vec![0i32; cdt.num_undirected_edges()];
        for (a, b, m) in pieces {
            let edge = cdt.get_edge_from_neighbors(a, b).ok_or(FarCapFallback::SilhouetteCrossing)?.fix();
            flow[edge.as_undirected().index()] += if edge.index().is_multiple_of(2) { m } else { -m };
        }
        let along = |edge: spade::handles::FixedDirectedEdgeHandle| {
            let f = flow[edge.as_undirected().index()];
            if edge.index().is_multiple_of(2) { f } else { -f }
        };
        // Winding numbers by a walk over the faces from the outside (winding 0): for an edge
        // with face F on its left and G on its right, w(F) = w(G) + flow along the edge.
        const UNSET: i32 = i32::MIN;
        let mut winding = vec![UNSET; cdt.num_all_faces()];
        winding[OUTER_FACE.index()] = 0;
        let mut stack = Vec::new();
        for face in cdt.inner_faces() {
            for edge in face.adjacent_edges() {
                if edge.rev().face().is_outer() && winding[face.fix().index()] == UNSET {
                    winding[face.fix().index()] = along(edge.fix());
                    stack.push(face.fix());
                }
            }
        }
        while let Some(face) = stack.pop() {
            let w = winding[face.index()];
            for edge in cdt.face(face).adjacent_edges() {
                let neighbour = edge.rev().face().fix();
                let expected = w - along(edge.fix());
                match winding[neighbour.index()] {
                    UNSET => {
                        winding[neighbour.index()] = expected;
                        if let Some(inner) = neighbour.as_inner() {
                            stack.push(inner);
                        }
                    }
                    // A silhouette that is not a closed chain cannot bound a cap.
                    known if known != expected => return Err(FarCapFallback::SilhouetteCrossing),
                    _ => {}
                }
            }
        }
        for face in cdt.inner_faces() {
            let w = winding[face.fix().index()];
            let [a, b, c] = face.vertices().map(|v| v.data().id);
            let triangle = if w > 0 { [a, b, c] } else { [a, c, b] };
            out.extend(std::iter::repeat_n(triangle, w.unsigned_abs() as usize));
        }
        Ok(())
    }
}
