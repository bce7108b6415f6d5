//! Hole filling: each boundary loop triangulated on its best-fit plane with spade's constrained
//! Delaunay triangulation.
//!
//! Boundary edges (one face) are chained into directed loops that run opposite to their faces,
//! so the fill traverses each boundary edge the other way and continues the surface's winding.
//! Where several loops meet at one vertex, the chain is cut there, so every loop visits each
//! vertex once. A loop is projected onto its best-fit plane (through the centroid, with
//! Newell's area-weighted normal; if the projection is not simple there, the least-squares
//! plane is tried too) and triangulated with its edges as constraints (spade's `try_`
//! insertion, which refuses crossings instead of panicking); the triangles inside it are the
//! fill. A loop is refused, with a [`HoleRefusal`] naming why, when that would not give a
//! correct surface: when its boundary does not close, when its projection is not a simple
//! polygon (two vertices on one point, edges crossing or touching), or when the fill would add
//! an edge the mesh already has (which would become non-manifold).
//!
//! The fill adds no vertices: a loop of n vertices gets n − 2 triangles.

use spade::handles::FixedVertexHandle;
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};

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
    /// Two vertices of the loop land on the same point of its best-fit plane.
    #[error("its projection onto its best-fit plane is not simple: vertices {0} and {1} land on the same point")]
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
    for (index, boundary) in loops.into_iter().enumerate() {
        let result = match boundary {
            Boundary::Open(vertices) => Err((vertices, HoleRefusal::OpenChain)),
            Boundary::Loop(vertices) => match triangulate_loop(&vertices, positions) {
                Ok(fill) => check_new_edges(&vertices, &fill, &table, &added_edges).map(|()| (vertices, fill)),
                Err(reason) => Err((vertices, reason)),
            },
        };
        match result {
            Ok((vertices, fill)) => {
                for t in &fill {
                    added_edges.extend((0..3).map(|k| edge_key(t[k], t[(k + 1) % 3])));
                }
                report.filled.push(FilledHole { index, vertices: vertices.len(), triangles: fill.len() });
                report.triangles_added += fill.len();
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

/// Refuses a fill whose diagonals the mesh (or an earlier fill) already has.
fn check_new_edges(
    vertices: &[u32],
    fill: &[[u32; 3]],
    table: &EdgeTable,
    added: &std::collections::HashSet<u64>,
) -> Result<(), (Vec<u32>, HoleRefusal)> {
    let n = vertices.len();
    let loop_edges: std::collections::HashSet<u64> =
        (0..n).map(|k| edge_key(vertices[k], vertices[(k + 1) % n])).collect();
    for t in fill {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let key = edge_key(a, b);
            if !loop_edges.contains(&key) && (table.contains(a, b) || added.contains(&key)) {
                return Err((vertices.to_vec(), HoleRefusal::ExistingEdge(a.min(b), a.max(b))));
            }
        }
    }
    Ok(())
}
