//! Filling a loop in 3D, for rims whose projection onto a plane is not simple (a saddle, a
//! helix, a rim that curls over): Liepa's minimum-weight triangulation ("Filling holes in
//! meshes", SGP 2003, after Barequet and Sharir), and the exact intersection test every fill
//! passes before it is kept.
//!
//! The triangulation uses the loop's own vertices only. Among all triangulations of the
//! polygon `v0 … vn−1`, dynamic programming over its sub-polygons `vi … vj` picks the one of
//! least weight, compared lexicographically: first the largest dihedral angle between
//! neighbouring triangles (the fill's own, and each rim triangle with the mesh face beyond its
//! rim edge), then the total area. That is `O(n³)` time and `O(n²)` memory, so loops longer than
//! [`MAX_SPACE_FILL_VERTICES`] are refused. Triangles of zero area and diagonals that the mesh (or
//! an earlier fill) already has are never chosen. Liepa's later steps, refinement (inserting
//! vertices to match the surrounding edge lengths) and fairing (smoothing them), are not done:
//! the fill adds no vertices, as the planar fill does not.

use glam::DVec3;

/// The longest loop filled in 3D: its tables take about `40·n²` bytes (40 MB here) and its
/// search `n³/6` steps (a second or so).
pub const MAX_SPACE_FILL_VERTICES: usize = 1000;

/// Lexicographic weight: the largest dihedral angle (as `1 − cos`, which orders angles the
/// same way without an arc cosine), then the area.
#[derive(Clone, Copy, PartialEq, PartialOrd)]
struct Weight {
    angle: f64,
    area: f64,
}

const UNREACHABLE: Weight = Weight { angle: f64::INFINITY, area: f64::INFINITY };

/// The minimum-weight triangulation of the loop `points` (mesh ids `vertices`), each triangle
/// `[vi, vm, vj]` (`i < m < j`) traversing the loop's edges `vk → vk+1` and `vn−1 → v0`
/// forwards, as the fill must. `beyond[k]` is the unit normal of the mesh face across the loop
/// edge `vk → vk+1` (`None` if degenerate); `forbidden(a, b)` says whether a diagonal `a`–`b`
/// may not be used. `None` when every triangulation needs a forbidden diagonal or a triangle
/// of zero area.
pub(crate) fn min_weight_triangulation(
    vertices: &[u32],
    points: &[DVec3],
    beyond: &[Option<DVec3>],
    forbidden: impl Fn(u32, u32) -> bool,
) -> Option<Vec<[u32; 3]>> {
    let n = points.len();
    debug_assert!(n >= 3 && n == vertices.len() && n == beyond.len());
    let at = |i: usize, j: usize| i * n + j;
    let mut weight = vec![UNREACHABLE; n * n];
    let mut split = vec![0u32; n * n];
    // The unit normal of the top triangle of each sub-polygon's best triangulation.
    let mut normal = vec![DVec3::ZERO; n * n];
    for i in 0..n - 1 {
        weight[at(i, i + 1)] = Weight { angle: 0.0, area: 0.0 };
    }
    let dihedral = |a: DVec3, b: Option<DVec3>| b.map_or(0.0, |b| 1.0 - a.dot(b));
    for length in 2..n {
        for i in 0..n - length {
            let j = i + length;
            let whole = i == 0 && j == n - 1;
            if !whole && forbidden(vertices[i], vertices[j]) {
                continue;
            }
            let mut best = (UNREACHABLE, 0, DVec3::ZERO);
            for m in i + 1..j {
                let (left, right) = (weight[at(i, m)], weight[at(m, j)]);
                if left.angle.is_infinite() || right.angle.is_infinite() {
                    continue;
                }
                let cross = (points[m] - points[i]).cross(points[j] - points[i]);
                let Some(unit) = cross.try_normalize() else { continue };
                let with_left = dihedral(unit, if m == i + 1 { beyond[i] } else { Some(normal[at(i, m)]) });
                let with_right = dihedral(unit, if j == m + 1 { beyond[m] } else { Some(normal[at(m, j)]) });
                let with_top = if whole { dihedral(unit, beyond[n - 1]) } else { 0.0 };
                let candidate = Weight {
                    angle: left.angle.max(right.angle).max(with_left).max(with_right).max(with_top),
                    area: left.area + right.area + cross.length() / 2.0,
                };
                if candidate < best.0 {
                    best = (candidate, m, unit);
                }
            }
            weight[at(i, j)] = best.0;
            split[at(i, j)] = best.1 as u32;
            normal[at(i, j)] = best.2;
        }
    }
    if weight[at(0, n - 1)].angle.is_infinite() {
        return None;
    }
    let mut triangles = Vec::with_capacity(n - 2);
    let mut stack = vec![(0, n - 1)];
    while let Some((i, j)) = stack.pop() {
        if j - i < 2 {
            continue;
        }
        let m = split[at(i, j)] as usize;
        triangles.push([vertices[i], vertices[m], vertices[j]]);
        stack.extend([(i, m), (m, j)]);
    }
    Some(triangles)
}

fn coord(p: DVec3) -> robust::Coord3D<f64> {
    robust::Coord3D { x: p.x, y: p.y, z: p.z }
}

fn orient3d(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> f64 {
    robust::orient3d(coord(a), coord(b), coord(c), coord(d))
}

/// Whether the closed segment `p`–`q` meets the closed triangle `t` at a point, the segment
/// not lying in the triangle's plane (exact).
fn segment_meets_triangle(p: DVec3, q: DVec3, t: [DVec3; 3]) -> bool {
    let (dp, dq) = (orient3d(t[0], t[1], t[2], p), orient3d(t[0], t[1], t[2], q));
    if (dp == 0.0 && dq == 0.0) || (dp > 0.0 && dq > 0.0) || (dp < 0.0 && dq < 0.0) {
        return false;
    }
    let sides = [0, 1, 2].map(|k| orient3d(p, q, t[k], t[(k + 1) % 3]));
    !(sides.iter().any(|&s| s > 0.0) && sides.iter().any(|&s| s < 0.0))
}

/// Whether two triangles (mesh ids `a` and `b`, positions from `positions`) share a point other
/// than the vertices and the edge they have in common: a self-intersection, or two surfaces
/// touching, exactly. Triangles that are the same three vertices intersect.
pub(crate) fn triangles_intersect(a: [u32; 3], b: [u32; 3], positions: &[glam::Vec3]) -> bool {
    let shared = a.iter().filter(|v| b.contains(v)).count();
    if shared == 3 {
        return true;
    }
    let (pa, pb) = (a.map(|v| positions[v as usize].as_dvec3()), b.map(|v| positions[v as usize].as_dvec3()));
    // A shared vertex is in the plane: only the others are asked (an exact zero is the
    // predicate's slowest answer).
    let off_plane = (0..3).filter(|&k| !a.contains(&b[k])).any(|k| orient3d(pa[0], pa[1], pa[2], pb[k]) != 0.0);
    if !off_plane {
        return coplanar_overlap(a, b, pa, pb);
    }
    if shared == 2 {
        // Not coplanar: they meet on their common edge only.
        return false;
    }
    // Edges without a shared vertex against the other triangle: a shared vertex lies on the
    // other triangle, and any other contact shows as such an edge meeting it.
    let edges = |t: [u32; 3], other: [u32; 3]| {
        (0..3)
            .filter(move |&k| !other.contains(&t[k]) && !other.contains(&t[(k + 1) % 3]))
            .map(move |k| (k, (k + 1) % 3))
    };
    edges(a, b).any(|(i, j)| segment_meets_triangle(pa[i], pa[j], pb))
        || edges(b, a).any(|(i, j)| segment_meets_triangle(pb[i], pb[j], pa))
}

/// [`triangles_intersect`] for triangles in one plane: their interiors overlap, or a vertex of
/// one that is not the other's lies on the other (exact, on the projection along the plane's
/// dominant axis).
fn coplanar_overlap(a: [u32; 3], b: [u32; 3], pa: [DVec3; 3], pb: [DVec3; 3]) -> bool {
    let n = (pa[1] - pa[0]).cross(pa[2] - pa[0]);
    let n = if n == DVec3::ZERO { (pb[1] - pb[0]).cross(pb[2] - pb[0]) } else { n };
    if n == DVec3::ZERO {
        return false;
    }
    let axis = n.abs().max_position();
    let flat = |p: DVec3| {
        let (x, y) = [(1, 2), (2, 0), (0, 1)][axis];
        robust::Coord { x: p[x], y: p[y] }
    };
    let (qa, qb) = (pa.map(flat), pb.map(flat));
    let orient = robust::orient2d;
    let inside = |p: robust::Coord<f64>, t: [robust::Coord<f64>; 3]| {
        let s = [0, 1, 2].map(|k| orient(t[k], t[(k + 1) % 3], p));
        let area = orient(t[0], t[1], t[2]);
        area != 0.0 && !(s.iter().any(|&v| v > 0.0) && s.iter().any(|&v| v < 0.0))
    };
    for k in 0..3 {
        if !b.contains(&a[k]) && inside(qa[k], qb) || !a.contains(&b[k]) && inside(qb[k], qa) {
            return true;
        }
    }
    // Edges that cross at a point inside both, sharing no vertex.
    for i in 0..3 {
        let (a0, a1) = (i, (i + 1) % 3);
        for j in 0..3 {
            let (b0, b1) = (j, (j + 1) % 3);
            if [a[a0], a[a1]].iter().any(|v| *v == b[b0] || *v == b[b1]) {
                continue;
            }
            let (s0, s1) = (orient(qa[a0], qa[a1], qb[b0]), orient(qa[a0], qa[a1], qb[b1]));
            let (t0, t1) = (orient(qb[b0], qb[b1], qa[a0]), orient(qb[b0], qb[b1], qa[a1]));
            if s0 * s1 < 0.0 && t0 * t1 < 0.0 {
                return true;
            }
        }
    }
    false
}

/// Axis-aligned boxes of triangles, for the candidates of the intersection test.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Box3 {
    pub min: glam::Vec3,
    pub max: glam::Vec3,
}

impl Box3 {
    pub(crate) fn of(t: [u32; 3], positions: &[glam::Vec3]) -> Box3 {
        let p = t.map(|v| positions[v as usize]);
        Box3 { min: p[0].min(p[1]).min(p[2]), max: p[0].max(p[1]).max(p[2]) }
    }
    pub(crate) fn union(self, other: Box3) -> Box3 {
        Box3 { min: self.min.min(other.min), max: self.max.max(other.max) }
    }
    pub(crate) fn overlaps(&self, other: &Box3) -> bool {
        self.min.cmple(other.max).all() && other.min.cmple(self.max).all()
    }
}

/// The first pair (fill triangle, other triangle) that intersects, among the fill's triangles
/// and between them and the mesh's `triangles` whose boxes (`boxes`) overlap the fill's.
pub(crate) fn first_intersection(
    fill: &[[u32; 3]],
    triangles: &[[u32; 3]],
    boxes: &[Box3],
    positions: &[glam::Vec3],
) -> Option<([u32; 3], [u32; 3])> {
    let fill_boxes: Vec<Box3> = fill.iter().map(|&t| Box3::of(t, positions)).collect();
    let hole = fill_boxes.iter().copied().reduce(Box3::union)?;
    for (k, (&t, tb)) in fill.iter().zip(&fill_boxes).enumerate() {
        for (&u, ub) in fill[k + 1..].iter().zip(&fill_boxes[k + 1..]) {
            if tb.overlaps(ub) && triangles_intersect(t, u, positions) {
                return Some((t, u));
            }
        }
    }
    let near = triangles.iter().zip(boxes).filter(|(_, b)| b.overlaps(&hole));
    for (&u, ub) in near {
        for (&t, tb) in fill.iter().zip(&fill_boxes) {
            if tb.overlaps(ub) && triangles_intersect(t, u, positions) {
                return Some((t, u));
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn crossing_touching_and_adjacent_triangles() {
        let positions = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
            Vec3::new(0.5, 0.5, -1.0),
            Vec3::new(0.5, 0.5, 1.0),
            Vec3::new(3.0, 3.0, 1.0),
            Vec3::new(2.0, 2.0, 0.0),
            Vec3::new(0.5, 0.5, 0.0),
        ];
        // A triangle pierced through its interior, and one only touching its plane far away.
        assert!(triangles_intersect([0, 1, 2], [3, 4, 5], &positions));
        assert!(!triangles_intersect([0, 1, 2], [4, 5, 6], &positions));
        // Sharing an edge, not coplanar: no intersection; folded onto it in its plane: one.
        assert!(!triangles_intersect([0, 1, 2], [1, 0, 3], &positions));
        assert!(triangles_intersect([0, 1, 2], [1, 0, 7], &positions));
        // Coplanar and continuing across the edge: none.
        assert!(!triangles_intersect([1, 2, 0], [2, 1, 6], &positions));
        // A vertex of one on the other's interior.
        assert!(triangles_intersect([0, 1, 2], [7, 4, 5], &positions));
        assert!(triangles_intersect([0, 1, 2], [0, 1, 2], &positions));
    }

    #[test]
    fn a_square_is_triangulated_without_its_forbidden_diagonals() {
        // A square: both diagonals give the same angles and area; either is a fill of 2.
        let points = [DVec3::ZERO, DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Y];
        let fill = min_weight_triangulation(&[0, 1, 2, 3], &points, &[None; 4], |_, _| false).unwrap();
        assert_eq!(fill.len(), 2);
        // Forbidding the diagonal 0–2 leaves 1–3.
        let fill = min_weight_triangulation(&[0, 1, 2, 3], &points, &[None; 4], |a, b| (a, b) == (0, 2)).unwrap();
        assert!(fill.iter().all(|t| !(t.contains(&0) && t.contains(&2))), "{fill:?}");
        // Forbidding both leaves none.
        assert_eq!(min_weight_triangulation(&[0, 1, 2, 3], &points, &[None; 4], |_, _| true), None);
    }
}
