//! Hole filling: each boundary loop triangulated on its best-fit plane with spade's constrained
//! Delaunay triangulation, or, where no plane fill is valid, in 3D by Liepa's minimum-weight
//! triangulation ("Filling holes in meshes", SGP 2003).
//!
//! Boundary edges (one face) are chained into directed loops that run opposite to their faces,
//! so the fill traverses each boundary edge the other way and continues the surface's winding.
//! Where several loops meet at one vertex, the chain is cut there, so every loop visits each
//! vertex once. A loop is projected onto its best-fit plane (through the centroid, with
//! Newell's area-weighted normal; if the projection is not simple there, the least-squares
//! plane is tried too) and triangulated with its edges as constraints (spade's `try_`
//! insertion, which refuses crossings instead of panicking); the triangles inside it are the
//! fill. Every fill is then checked, exactly, against itself and against the mesh's triangles
//! (earlier fills included) whose boxes overlap it: no two may share a point other than the
//! vertices and edges they have in common.
//!
//! When the projection is not a simple polygon (edges crossing or touching, vertices on one
//! point), or the plane fill would add an edge the mesh already has (which would become
//! non-manifold) or intersect the surface, the loop is triangulated in 3D instead: the
//! minimum-weight triangulation of its rim (largest dihedral angle, then area), which never
//! uses an existing edge, checked the same way. If that fill intersects, the diagonals of its
//! offending triangle are forbidden and the search runs again, a few times. The search takes
//! `O(n³)` time and `O(n²)` memory for a loop of `n` vertices. Liepa's later steps, refinement
//! (new vertices inside the fill to match the rim's edge lengths) and fairing (smoothing them),
//! are not done.
//!
//! A loop is refused, with a [`HoleRefusal`] naming why, when no fill gives a correct surface:
//! its boundary does not close, it encloses no area, two of its vertices are one point, every
//! fill tried intersects the surface or itself, or it is too long for the 3D search
//! ([`MAX_SPACE_FILL_VERTICES`]).
//!
//! The fill adds no vertices: a loop of n vertices gets n − 2 triangles.

use spade::handles::FixedVertexHandle;
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};

use super::space_fill::{Box3, MAX_SPACE_FILL_VERTICES, first_intersection, min_weight_triangulation};
use super::{EdgeTable, Mesh, edge_key};
use glam::DVec3;

/// What [`fill_holes`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HoleReport {
    pub filled: Vec<FilledHole>,
    pub refused: Vec<RefusedHole>,
    /// Triangles added, appended after the mesh's own.
    pub triangles_added: usize,
}

/// A loop that was triangulated.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FilledHole {
    /// The loop's number, in the order loops were found (refused ones count too).
    pub index: usize,
    pub vertices: usize,
    pub triangles: usize,
    /// How it was triangulated.
    pub method: FillMethod,
}

/// How a loop was triangulated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FillMethod {
    /// On its best-fit plane (constrained Delaunay).
    Plane,
    /// In 3D, by minimum-weight triangulation (no plane fill was valid).
    Space,
}

/// A loop that was left open, and why.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("hole {index} ({} vertices, from vertex {}): {reason}", vertices.len(), vertices.first().copied().unwrap_or_default())]
pub struct RefusedHole {
    /// The loop's number, in the order loops were found.
    pub index: usize,
    /// Its vertices in order (for an open chain, from one end to the other).
    pub vertices: Vec<u32>,
    pub reason: HoleRefusal,
}

/// Why a loop was not filled.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum HoleRefusal {
    /// The boundary edges do not chain into a closed loop here.
    #[error("its boundary edges do not close into a loop (the winding next to them disagrees; orient the mesh first)")]
    OpenChain,
    /// The loop encloses no area on any plane (all its points on one line, say).
    #[error("it has no best-fit plane: it encloses no area")]
    NoPlane,
    /// Two vertices of the loop are one point (in 3D), so every fill touches itself there.
    #[error("vertices {0} and {1} of its boundary are one point, so any fill would touch itself there")]
    CoincidentVertices(u32, u32),
    /// An edge of the loop crosses another, or passes through one of its vertices.
    #[error(
        "its projection onto its best-fit plane is not simple: edge {0}-{1} crosses or touches another of its edges"
    )]
    Crossing(u32, u32),
    /// The triangulation would add an edge the mesh already has.
    #[error("filling it would add the edge {0}-{1}, which the mesh already has (it would become non-manifold)")]
    ExistingEdge(u32, u32),
    /// A projected coordinate is outside what spade accepts.
    #[error("a projected coordinate is outside the triangulator's range")]
    OutOfRange,
    /// Every fill tried (on the plane, and in 3D) intersects the surface or itself: `fill` is a
    /// triangle of the last one, and `other` the triangle it meets (of the mesh or the fill).
    #[error(
        "every fill tried intersects the surface or itself: its triangle {}-{}-{} meets the triangle {}-{}-{}",
        fill[0], fill[1], fill[2], other[0], other[1], other[2]
    )]
    Intersecting { fill: [u32; 3], other: [u32; 3] },
    /// No plane fill is valid, and no triangulation in 3D avoids triangles of zero area and
    /// edges the mesh already has.
    #[error(
        "no plane fill is valid, and every triangulation in 3D has a triangle of zero area or an edge the mesh already has"
    )]
    NoSpaceTriangulation,
    /// No plane fill is valid, and the loop is longer than the 3D search takes (its time grows
    /// as the cube of the length).
    #[error(
        "no plane fill is valid, and at {vertices} vertices it is longer than the {max} that the 3D fill takes (its search grows as n³)"
    )]
    TooLongForSpaceFill { vertices: usize, max: usize },
}

/// The mesh with every boundary loop filled that can be (see the module docs), and the report.
///
/// ```
/// use shadow_volume::mesh::{repair::fill_holes, shapes};
/// use shadow_volume::topology::Topology;
///
/// let tube = shapes::open_cylinder(1.0, 2.0, 16); // open at both ends
/// let (capped, report) = fill_holes(&tube);
/// assert_eq!((report.filled.len(), report.triangles_added), (2, 2 * 14));
/// assert!(Topology::build(&capped).is_closed());
/// ```
pub fn fill_holes(mesh: &Mesh) -> (Mesh, HoleReport) {
    let table = EdgeTable::new(mesh.triangles());
    let loops = boundary_loops(&table, mesh.triangles(), mesh.positions().len());
    let positions = mesh.positions();
    let mut triangles = mesh.triangles().to_vec();
    let mut report = HoleReport::default();
    let mut added_edges = std::collections::HashSet::new();
    let mut boxes: Vec<Box3> = triangles.iter().map(|&t| Box3::of(t, positions)).collect();
    for (index, boundary) in loops.into_iter().enumerate() {
        let result = match boundary {
            Boundary::Open(vertices) => Err((vertices, HoleRefusal::OpenChain)),
            Boundary::Loop(vertices) => {
                let surface =
                    Surface { table: &table, original: mesh.triangles(), triangles: &triangles, boxes: &boxes };
                match fill_loop(&vertices, positions, &surface, &added_edges) {
                    Ok((fill, method)) => Ok((vertices, fill, method)),
                    Err(reason) => Err((vertices, reason)),
                }
            }
        };
        match result {
            Ok((vertices, fill, method)) => {
                for t in &fill {
                    added_edges.extend((0..3).map(|k| edge_key(t[k], t[(k + 1) % 3])));
                }
                report.filled.push(FilledHole { index, vertices: vertices.len(), triangles: fill.len(), method });
                report.triangles_added += fill.len();
                boxes.extend(fill.iter().map(|&t| Box3::of(t, positions)));
                triangles.extend(fill);
            }
            Err((vertices, reason)) => report.refused.push(RefusedHole { index, vertices, reason }),
        }
    }
    (Mesh { positions: positions.to_vec(), triangles }, report)
}

enum Boundary {
    /// Vertices v0 … vn−1, with fill edges v_i → v_(i+1) and v_(n−1) → v0.
    Loop(Vec<u32>),
    /// A chain that ends where no boundary edge leaves.
    Open(Vec<u32>),
}

/// Chains the fill edges (each boundary half-edge reversed) into loops, cutting a walk into a
/// loop whenever it comes back to a vertex it has visited.
fn boundary_loops(table: &EdgeTable, triangles: &[[u32; 3]], vertex_count: usize) -> Vec<Boundary> {
    // Fill edges b → a for each boundary half-edge a → b, sorted by b so each vertex's
    // outgoing ones are adjacent.
    let mut fill_edges: Vec<(u32, u32)> = table
        .runs()
        .filter_map(|run| match run {
            [h] => {
                let t = triangles[h.face as usize];
                let (lo, hi) = ((h.key >> 32) as u32, h.key as u32);
                debug_assert!(t.contains(&lo) && t.contains(&hi));
                Some(if h.forward { (hi, lo) } else { (lo, hi) })
            }
            _ => None,
        })
        .collect();
    fill_edges.sort_unstable();
    let mut used = vec![false; fill_edges.len()];
    let first_out = |v: u32| fill_edges.partition_point(|e| e.0 < v);
    // Position of each vertex on the current walk.
    const OFF_PATH: u32 = u32::MAX;
    let mut on_path = vec![OFF_PATH; vertex_count];
    let mut loops = Vec::new();
    for start in 0..fill_edges.len() {
        if used[start] {
            continue;
        }
        let mut path = vec![fill_edges[start].0];
        on_path[path[0] as usize] = 0;
        let mut edge = start;
        loop {
            used[edge] = true;
            let next = fill_edges[edge].1;
            let seen = on_path[next as usize];
            if seen != OFF_PATH {
                let cycle = path.split_off(seen as usize + 1);
                let mut vertices = vec![path[seen as usize]];
                vertices.extend(cycle);
                vertices[1..].iter().for_each(|&v| on_path[v as usize] = OFF_PATH);
                loops.push(Boundary::Loop(vertices));
            } else {
                on_path[next as usize] = path.len() as u32;
                path.push(next);
            }
            let head = *path.last().expect("the walk keeps its start");
            let from = first_out(head);
            match (from..fill_edges.len()).take_while(|&e| fill_edges[e].0 == head).find(|&e| !used[e]) {
                Some(e) => edge = e,
                None => break,
            }
        }
        path.iter().for_each(|&v| on_path[v as usize] = OFF_PATH);
        if path.len() > 1 {
            loops.push(Boundary::Open(path));
        }
    }
    loops
}

/// A loop vertex on the projection plane, with its id in the mesh.
use crate::geometry::ProjectedVertex as LoopVertex;

/// The n − 2 triangles filling a loop, counter-clockwise seen from the side its Newell normal
/// points to (which continues the surface's winding).
fn triangulate_loop(vertices: &[u32], positions: &[glam::Vec3]) -> Result<Vec<[u32; 3]>, HoleRefusal> {
    let points: Vec<DVec3> = vertices.iter().map(|&v| positions[v as usize].as_dvec3()).collect();
    let n = points.len();
    let centroid = points.iter().sum::<DVec3>() / n as f64;
    let normal = (0..n)
        .map(|i| {
            let (a, b) = (points[i] - centroid, points[(i + 1) % n] - centroid);
            a.cross(b)
        })
        .sum::<DVec3>();
    let scale = points.iter().map(|p| (*p - centroid).abs().max_element()).fold(0.0, f64::max);
    if !(normal.length() > 0.0 && scale > 0.0) {
        return Err(HoleRefusal::NoPlane);
    }
    if n == 3 {
        return Ok(vec![[vertices[0], vertices[1], vertices[2]]]);
    }
    let newell = normal.normalize();
    let first = triangulate_on_plane(vertices, &points, centroid, scale, newell);
    if first.is_ok() {
        return first;
    }
    // A curved rim can fold over on the area-weighted plane and still lie flat on the
    // least-squares one: try that before refusing.
    match least_squares_normal(&points, centroid, newell) {
        Some(fit) if fit.dot(newell).abs() < 1.0 - 1e-9 => {
            let fit = if fit.dot(newell) < 0.0 { -fit } else { fit };
            triangulate_on_plane(vertices, &points, centroid, scale, fit).or(first)
        }
        _ => first,
    }
}

/// The normal of the least-squares plane through `centroid`: the covariance's eigenvector of
/// least eigenvalue, by power iteration on trace · I − covariance (from `start`).
fn least_squares_normal(points: &[DVec3], centroid: DVec3, start: DVec3) -> Option<DVec3> {
    let mut covariance = glam::DMat3::ZERO;
    for p in points {
        let d = *p - centroid;
        covariance += glam::DMat3::from_cols(d * d.x, d * d.y, d * d.z);
    }
    let shifted =
        glam::DMat3::from_diagonal(DVec3::splat(covariance.x_axis.x + covariance.y_axis.y + covariance.z_axis.z))
            - covariance;
    let mut normal = start;
    for _ in 0..64 {
        normal = (shifted * normal).try_normalize()?;
    }
    Some(normal)
}

/// Triangulates the loop projected along `normal` (a unit vector with which the loop winds
/// counter-clockwise).
fn triangulate_on_plane(
    vertices: &[u32],
    points: &[DVec3],
    centroid: DVec3,
    scale: f64,
    normal: DVec3,
) -> Result<Vec<[u32; 3]>, HoleRefusal> {
    let n = points.len();
    let u = normal.any_orthonormal_vector();
    let v = normal.cross(u);
    let mut cdt = ConstrainedDelaunayTriangulation::<LoopVertex>::new();
    let mut handles: Vec<FixedVertexHandle> = Vec::with_capacity(n);
    // Loop position of each inserted vertex, by handle index.
    let mut slot_of: Vec<usize> = Vec::with_capacity(n);
    for (k, p) in points.iter().enumerate() {
        let d = (*p - centroid) / scale;
        let vertex = LoopVertex { position: Point2::new(d.dot(u), d.dot(v)), id: vertices[k] };
        let handle = cdt.insert(vertex).map_err(|_| HoleRefusal::OutOfRange)?;
        if handle.index() < slot_of.len() {
            return Err(HoleRefusal::CoincidentVertices(vertices[slot_of[handle.index()]], vertices[k]));
        }
        slot_of.push(k);
        handles.push(handle);
    }
    for k in 0..n {
        let (a, b) = (handles[k], handles[(k + 1) % n]);
        if cdt.try_add_constraint(a, b).len() != 1 {
            return Err(HoleRefusal::Crossing(vertices[k], vertices[(k + 1) % n]));
        }
    }

    // Inside: an odd number of constraint edges away from the outer face.
    let mut inside: Vec<Option<bool>> = vec![None; cdt.num_all_faces()];
    let mut stack = Vec::new();
    for edge in cdt.convex_hull() {
        let face =
            [edge.face(), edge.rev().face()].into_iter().find_map(|f| f.as_inner()).expect("hull edges border a face");
        if inside[face.fix().index()].is_none() {
            inside[face.fix().index()] = Some(edge.is_constraint_edge());
            stack.push(face.fix());
        }
    }
    while let Some(face) = stack.pop() {
        let here = inside[face.index()].expect("faces on the stack are decided");
        for edge in cdt.face(face).adjacent_edges() {
            if let Some(next) = edge.rev().face().as_inner() {
                let slot = &mut inside[next.fix().index()];
                if slot.is_none() {
                    *slot = Some(here ^ edge.is_constraint_edge());
                    stack.push(next.fix());
                }
            }
        }
    }
    let fill: Vec<[u32; 3]> = cdt
        .inner_faces()
        .filter(|f| inside[f.fix().index()] == Some(true))
        .map(|f| f.vertices().map(|v| v.data().id))
        .collect();
    // A simple polygon without interior vertices has exactly n − 2 triangles; anything else
    // means the projection was not simple after all.
    if fill.len() != n - 2 {
        return Err(HoleRefusal::Crossing(vertices[0], vertices[1]));
    }
    Ok(fill)
}

/// The surface a fill must fit into: the mesh's edges, its original faces (which border the
/// loops) and every triangle so far (earlier fills included), with their boxes.
struct Surface<'a> {
    table: &'a EdgeTable,
    original: &'a [[u32; 3]],
    triangles: &'a [[u32; 3]],
    boxes: &'a [Box3],
}

/// How many times the 3D search runs again after its fill intersected.
const SPACE_FILL_ATTEMPTS: usize = 8;

/// The fill of one loop: on its plane if that is valid, else in 3D (see the module docs).
fn fill_loop(
    vertices: &[u32],
    positions: &[glam::Vec3],
    surface: &Surface<'_>,
    added: &std::collections::HashSet<u64>,
) -> Result<(Vec<[u32; 3]>, FillMethod), HoleRefusal> {
    let valid = |fill: &[[u32; 3]]| -> Result<(), HoleRefusal> {
        check_new_edges(vertices, fill, surface.table, added)?;
        match first_intersection(fill, surface.triangles, surface.boxes, positions) {
            Some((fill, other)) => Err(HoleRefusal::Intersecting { fill, other }),
            None => Ok(()),
        }
    };
    // Any other failure of the plane fill sends the loop to 3D.
    match triangulate_loop(vertices, positions) {
        Ok(fill) if valid(&fill).is_ok() => return Ok((fill, FillMethod::Plane)),
        Err(HoleRefusal::NoPlane) => return Err(HoleRefusal::NoPlane),
        _ => {}
    }
    let n = vertices.len();
    let mut seen = std::collections::HashMap::with_capacity(n);
    for &v in vertices {
        if let Some(first) = seen.insert(positions[v as usize].to_array().map(|c| (c + 0.0).to_bits()), v) {
            return Err(HoleRefusal::CoincidentVertices(first, v));
        }
    }
    if n > MAX_SPACE_FILL_VERTICES {
        return Err(HoleRefusal::TooLongForSpaceFill { vertices: n, max: MAX_SPACE_FILL_VERTICES });
    }
    let points: Vec<DVec3> = vertices.iter().map(|&v| positions[v as usize].as_dvec3()).collect();
    // The normal of the mesh face across each loop edge (it runs the edge the other way).
    let beyond: Vec<Option<DVec3>> = (0..n)
        .map(|k| {
            let face = surface.table.only_face(vertices[k], vertices[(k + 1) % n])?;
            let [a, b, c] = surface.original[face as usize].map(|v| positions[v as usize].as_dvec3());
            (b - a).cross(c - a).try_normalize()
        })
        .collect();
    let mut refused = std::collections::HashSet::new();
    let mut last = HoleRefusal::NoSpaceTriangulation;
    for _ in 0..SPACE_FILL_ATTEMPTS {
        let forbidden = |a: u32, b: u32| {
            let key = edge_key(a, b);
            refused.contains(&key) || surface.table.contains(a, b) || added.contains(&key)
        };
        let Some(fill) = min_weight_triangulation(vertices, &points, &beyond, forbidden) else { return Err(last) };
        match valid(&fill) {
            Ok(()) => return Ok((fill, FillMethod::Space)),
            Err(reason) => {
                let HoleRefusal::Intersecting { fill: offending, .. } = reason else { return Err(reason) };
                let loop_edge = |a: u32, b: u32| {
                    let (i, j) = (vertices.iter().position(|&v| v == a), vertices.iter().position(|&v| v == b));
                    i.zip(j).is_some_and(|(i, j)| (i + 1) % n == j || (j + 1) % n == i)
                };
                let diagonals: Vec<u64> = (0..3)
                    .map(|k| (offending[k], offending[(k + 1) % 3]))
                    .filter(|&(a, b)| !loop_edge(a, b))
                    .map(|(a, b)| edge_key(a, b))
                    .collect();
                if diagonals.is_empty() {
                    return Err(reason);
                }
                refused.extend(diagonals);
                last = reason;
            }
        }
    }
    Err(last)
}

/// Refuses a fill whose diagonals the mesh (or an earlier fill) already has.
fn check_new_edges(
    vertices: &[u32],
    fill: &[[u32; 3]],
    table: &EdgeTable,
    added: &std::collections::HashSet<u64>,
) -> Result<(), HoleRefusal> {
    let n = vertices.len();
    let loop_edges: std::collections::HashSet<u64> =
        (0..n).map(|k| edge_key(vertices[k], vertices[(k + 1) % n])).collect();
    for t in fill {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let key = edge_key(a, b);
            if !loop_edges.contains(&key) && (table.contains(a, b) || added.contains(&key)) {
                return Err(HoleRefusal::ExistingEdge(a.min(b), a.max(b)));
            }
        }
    }
    Ok(())
}
