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
/// The default is [`FarCap::Full`], from the figures of `benches/far_cap.rs` (fixtures and CGAL
/// scans, README "Far caps and repair, measured"). The compact cap has 0.9–1.9 triangles per
/// silhouette edge, 3–20× fewer than the full cap. But a full far cap costs only three index
/// writes per casting face, made in the same pass as the near cap, so a compact build still
/// takes 1.3–2.8× as long (index layout). Full suits per-frame rebuilds. Compact suits bakes and
/// upload-bound engines, and `bake` uses it by default.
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

/// Scratch storage of the compact far cap, reused across builds (no allocation once warm).
#[derive(Clone, Debug, Default)]
#[cfg_attr(not(feature = "compact-caps"), allow(dead_code))]
pub(crate) struct FarCapScratch {
    /// Per mesh vertex: (generation stamp, slot in `ids`), so that no map is cleared per build.
    slots: Vec<[u32; 2]>,
    generation: u32,
    /// The silhouette's vertices (mesh ids), by slot, in order of first use.
    ids: Vec<u32>,
    /// The silhouette's edges of non-zero multiplicity: endpoint slots and multiplicity.
    edges: Vec<([u32; 2], i32)>,
    /// Union-find parents over slots; a connected part's root is its first-used slot.
    parent: Vec<u32>,
    /// Per part (at its root's slot): the slot its fan starts from.
    pivot: Vec<u32>,
    /// Each slot's direction from the light, projected on the plane facing it.
    points: Vec<[f64; 2]>,
    /// The crossing test's grid: each cell's first entry in `cell_edges` (CSR), and the
    /// edges that each cell's entries name.
    cell_start: Vec<u32>,
    cell_edges: Vec<u32>,
}

impl FarCapScratch {
    /// Numbers the silhouette's vertices by slot and records its edges.
    fn gather(&mut self, vertex_count: usize, silhouette: &[SilhouetteEdge]) {
        if self.slots.len() < vertex_count {
            self.slots.resize(vertex_count, [0, 0]);
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.slots.fill([0, 0]);
            self.generation = 1;
        }
        let (slots, generation, ids) = (&mut self.slots, self.generation, &mut self.ids);
        ids.clear();
        self.edges.clear();
        let mut slot = |id: u32| {
            let entry = &mut slots[id as usize];
            if entry[0] != generation {
                *entry = [generation, ids.len() as u32];
                ids.push(id);
            }
            entry[1]
        };
        for edge in silhouette.iter().filter(|e| e.multiplicity != 0) {
            let ends = [slot(edge.v[0]), slot(edge.v[1])];
            self.edges.push((ends, edge.multiplicity));
        }
    }

    /// Projects every slot's direction from `light` onto the plane n · x = 1, in an
    /// orthonormal frame of it.
    #[cfg_attr(not(feature = "compact-caps"), allow(dead_code))]
    fn project(&mut self, positions: &[Vec3], light: Vec3, normal: DVec3) {
        let e1 = normal.any_orthonormal_vector();
        let e2 = normal.cross(e1);
        let light = light.as_dvec3();
        let flush = |x: f64| if x.abs() < 1e-100 { 0.0 } else { x };
        self.points.clear();
        self.points.extend(self.ids.iter().map(|&id| {
            let d = positions[id as usize].as_dvec3() - light;
            let t = normal.dot(d);
            [flush(e1.dot(d) / t), flush(e2.dot(d) / t)]
        }));
    }
}

/// The compact far cap of `silhouette` as mesh-vertex triples (each sent to its far copy), seen
/// from `light`; `normal` must have every casting direction strictly in front of the light.
///
/// A fan over each connected part of the silhouette first: O(silhouette), and exact whatever
/// the loops do (see [`fan`]). When its triangles all face one way it covers every point just
/// |winding| times, as few fragments as any cap, and it is kept. Otherwise (non-convex loops,
/// holes) the constrained triangulation removes the overdraw, but it cannot exist where two
/// projected silhouette edges cross, which is nearly always so for scans: a grid test finds
/// such a crossing in O(silhouette) before spade is asked. `Ok` with the reason when the cap
/// is a fan that overdraws; `Err` when the full cap must be built.
pub(crate) fn compact_far_cap(
    positions: &[Vec3],
    light: Vec3,
    normal: DVec3,
    silhouette: &[SilhouetteEdge],
    scratch: &mut FarCapScratch,
    out: &mut Vec<[u32; 3]>,
) -> Result<Option<FarCapFallback>, FarCapFallback> {
    out.clear();
    scratch.gather(positions.len(), silhouette);
    if scratch.ids.is_empty() {
        return Ok(None);
    }
    // A fan from one vertex may hold a triangle of no area (its spoke along a straight run of
    // the silhouette, as on CAD meshes) where a fan from another does not.
    let mut fan_shape = Orientations::Flat;
    for pivot in [Pivot::FirstUsed, Pivot::SmallestId, Pivot::LargestId] {
        out.clear();
        fan(scratch, pivot, out);
        fan_shape = orientations(positions, light, out);
        if fan_shape != Orientations::Flat {
            break;
        }
    }
    if fan_shape == Orientations::OneWay {
        return Ok(None);
    }
    #[cfg(feature = "compact-caps")]
    let reason = {
        scratch.project(positions, light, normal);
        let crossing =
            proper_crossing(&scratch.points, &scratch.edges, &mut scratch.cell_start, &mut scratch.cell_edges);
        let mut triangulated = Vec::new();
        let attempt = if crossing {
            Err(FarCapFallback::SilhouetteCrossing)
        } else {
            triangulate::triangulate(&scratch.ids, &scratch.points, &scratch.edges, &mut triangulated)
        };
        match attempt {
            // Three directions in one plane with the light make a triangle of no area at
            // infinity (see below); the fan may still do without one.
            Ok(()) if orientations(positions, light, &triangulated) != Orientations::Flat => {
                std::mem::swap(out, &mut triangulated);
                return Ok(None);
            }
            Ok(()) => FarCapFallback::CoplanarDirections,
            Err(reason) => reason,
        }
    };
    #[cfg(not(feature = "compact-caps"))]
    let reason = {
        let _ = normal;
        FarCapFallback::FeatureDisabled
    };
    // Three directions in one plane with the light (a spoke along an edge, or collinear points
    // that the projection's rounding spread apart) make a triangle with no area at infinity.
    // Dropping it would leave a T-junction, keeping it a degenerate triangle: the full cap.
    if fan_shape == Orientations::Flat { Err(FarCapFallback::CoplanarDirections) } else { Ok(Some(reason)) }
}

/// How a cap's triangles face the light.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Orientations {
    /// All one way: no point is covered with both signs, so no fragment is wasted.
    OneWay,
    /// Both ways: some points are covered by triangles that cancel.
    Mixed,
    /// Some triangle has three directions in one plane with the light.
    Flat,
}

/// The orientations of `triangles` seen from `light`, by exact predicates.
fn orientations(positions: &[Vec3], light: Vec3, triangles: &[[u32; 3]]) -> Orientations {
    let at = |p: Vec3| robust::Coord3D { x: p.x, y: p.y, z: p.z };
    let l = at(light);
    let mut signs = [false; 2];
    for t in triangles {
        let [a, b, c] = t.map(|i| at(positions[i as usize]));
        let orientation = robust::orient3d(l, a, b, c);
        if orientation == 0.0 {
            return Orientations::Flat;
        }
        signs[(orientation > 0.0) as usize] = true;
    }
    if signs[0] && signs[1] { Orientations::Mixed } else { Orientations::OneWay }
}

/// Which vertex of each connected part of the silhouette its fan starts from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pivot {
    FirstUsed,
    SmallestId,
    LargestId,
}

/// A fan over each connected part of the silhouette from its `pivot` vertex. The triangle
/// (o, a, b) has boundary o→a + a→b + b→o: summed over a closed part, the spokes cancel and
/// the boundary is the silhouette, which is all a far cap needs (see the module docs).
fn fan(scratch: &mut FarCapScratch, pivot: Pivot, out: &mut Vec<[u32; 3]>) {
    let (parent, pivots, ids) = (&mut scratch.parent, &mut scratch.pivot, &scratch.ids);
    parent.clear();
    parent.extend(0..scratch.ids.len() as u32);
    fn root(parent: &mut [u32], mut k: u32) -> u32 {
        while parent[k as usize] != k {
            parent[k as usize] = parent[parent[k as usize] as usize];
            k = parent[k as usize];
        }
        k
    }
    for &([a, b], _) in &scratch.edges {
        let (a, b) = (root(parent, a), root(parent, b));
        parent[a.max(b) as usize] = a.min(b);
    }
    // The root is a part's first-used slot; other pivots are picked by mesh id.
    pivots.clear();
    pivots.extend(0..ids.len() as u32);
    if pivot != Pivot::FirstUsed {
        for slot in 0..ids.len() as u32 {
            let r = root(parent, slot) as usize;
            let (current, candidate) = (ids[pivots[r] as usize], ids[slot as usize]);
            let better = if pivot == Pivot::SmallestId { candidate < current } else { candidate > current };
            if better {
                pivots[r] = slot;
            }
        }
    }
    for &([a, b], multiplicity) in &scratch.edges {
        let o = pivots[root(parent, a) as usize];
        if o != a && o != b {
            let [o, a, b] = [o, a, b].map(|slot| ids[slot as usize]);
            let triangle = if multiplicity > 0 { [o, a, b] } else { [o, b, a] };
            out.extend(std::iter::repeat_n(triangle, multiplicity.unsigned_abs() as usize));
        }
    }
}

/// Whether two of `edges` (slots into `points`) cross properly: each strictly separates the
/// other's endpoints. Such a pair has no constrained triangulation. Edges are bucketed in a
/// uniform grid over the points' bounds and tested only against those sharing a cell, so a
/// scan's silhouette costs O(edges); `false` also when the grid would grow past a budget
/// (long edges, dense clusters), which leaves the question to the triangulation.
#[cfg_attr(not(feature = "compact-caps"), allow(dead_code))]
fn proper_crossing(
    points: &[[f64; 2]],
    edges: &[([u32; 2], i32)],
    cell_start: &mut Vec<u32>,
    cell_edges: &mut Vec<u32>,
) -> bool {
    let at = |slot: u32| {
        let [x, y] = points[slot as usize];
        robust::Coord { x, y }
    };
    let crossing = |e: u32, f: u32| {
        let ([a, b], [c, d]) = (edges[e as usize].0, edges[f as usize].0);
        if a == c || a == d || b == c || b == d {
            return false;
        }
        let side = |p: u32, q: u32, r: u32| robust::orient2d(at(p), at(q), at(r));
        side(a, b, c) * side(a, b, d) < 0.0 && side(c, d, a) * side(c, d, b) < 0.0
    };
    let budget = 64 * edges.len() + 1024;
    if edges.len() <= 32 {
        let n = edges.len() as u32;
        return (0..n).any(|e| (e + 1..n).any(|f| crossing(e, f)));
    }
    let (mut min, mut max) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for k in 0..2 {
            min[k] = min[k].min(p[k]);
            max[k] = max[k].max(p[k]);
        }
    }
    let side = (edges.len() as f64).sqrt().ceil().min(1024.0) as usize;
    let scale = [0, 1].map(|k| if max[k] > min[k] { side as f64 / (max[k] - min[k]) } else { 0.0 });
    if !scale.iter().all(|s| s.is_finite()) {
        return false;
    }
    let cell = |p: [f64; 2], k: usize| (((p[k] - min[k]) * scale[k]) as usize).min(side - 1);
    let cells_of = |e: usize| {
        let [a, b] = edges[e].0.map(|slot| points[slot as usize]);
        let (x0, x1) = (cell(a, 0).min(cell(b, 0)), cell(a, 0).max(cell(b, 0)));
        let (y0, y1) = (cell(a, 1).min(cell(b, 1)), cell(a, 1).max(cell(b, 1)));
        (y0..=y1).flat_map(move |y| (x0..=x1).map(move |x| y * side + x))
    };
    // Counting sort of (cell, edge) entries into CSR.
    cell_start.clear();
    cell_start.resize(side * side + 1, 0);
    let mut entries = 0;
    for e in 0..edges.len() {
        for c in cells_of(e) {
            cell_start[c + 1] += 1;
            entries += 1;
        }
        if entries > budget {
            return false;
        }
    }
    for c in 0..side * side {
        cell_start[c + 1] += cell_start[c];
    }
    cell_edges.clear();
    cell_edges.resize(entries, 0);
    for e in 0..edges.len() {
        for c in cells_of(e) {
            // `cell_start[c]` runs ahead while filling and is put back below.
            cell_edges[cell_start[c] as usize] = e as u32;
            cell_start[c] += 1;
        }
    }
    for c in (1..=side * side).rev() {
        cell_start[c] = cell_start[c - 1];
    }
    cell_start[0] = 0;
    let mut tests = 0;
    for c in 0..side * side {
        let members = &cell_edges[cell_start[c] as usize..cell_start[c + 1] as usize];
        for (k, &e) in members.iter().enumerate() {
            for &f in &members[k + 1..] {
                if crossing(e, f) {
                    return true;
                }
            }
            tests += members.len() - k - 1;
        }
        if tests > budget {
            return false;
        }
    }
    false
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
    use spade::handles::{FixedVertexHandle, OUTER_FACE};
    use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};

    use super::FarCapFallback;

    /// A projected silhouette vertex, keeping its mesh vertex id.
    use crate::geometry::ProjectedVertex as CapVertex;

    /// The constrained Delaunay triangulation of the silhouette (mesh vertices `ids`, projected
    /// to `points`, by slot; `edges` between slots), each triangle with the orientation and as
    /// many times as the silhouette's winding number around it asks.
    pub(super) fn triangulate(
        ids: &[u32],
        points: &[[f64; 2]],
        edges: &[([u32; 2], i32)],
        out: &mut Vec<[u32; 3]>,
    ) -> Result<(), FarCapFallback> {
        let vertices: Vec<CapVertex> =
            ids.iter().zip(points).map(|(&id, &[x, y])| CapVertex { position: Point2::new(x, y), id }).collect();
        let count = vertices.len();
        let mut cdt = ConstrainedDelaunayTriangulation::<CapVertex>::bulk_load_cdt(vertices, Vec::new())
            .map_err(|_| FarCapFallback::OutOfRange)?;
        if cdt.num_vertices() != count {
            return Err(FarCapFallback::SharedDirection);
        }
        // Bulk loading keeps the order when nothing merged: handle k is slot k.
        let handle = |slot: u32| FixedVertexHandle::from_index(slot as usize);
        // Constraints first (the triangulation changes while they go in), then the signed
        // multiplicity each constraint piece carries, from its endpoints.
        let mut pieces: Vec<(FixedVertexHandle, FixedVertexHandle, i32)> = Vec::with_capacity(edges.len());
        for &([a, b], multiplicity) in edges {
            let added = cdt.try_add_constraint(handle(a), handle(b));
            if added.is_empty() {
                return Err(FarCapFallback::SilhouetteCrossing);
            }
            for piece in added {
                let [a, b] = cdt.directed_edge(piece).vertices().map(|v| v.fix());
                pieces.push((a, b, multiplicity));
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
