//! Geometry helpers shared by the stages (exact predicates, distances), so that no stage
//! imports one above it.

use glam::DVec3;

/// The exact sign of `((b − a) × (c − a))·l` for f32 input, as −1, 0 or 1.
///
/// The normal is `a×b + b×c + c×a`, so the value is a sum of 18 triple products of f32
/// numbers. A product of two f32 values is exact in f64; the third factor gives an exact
/// two-term result by a fused multiply-add; the 36 terms are summed exactly as a
/// non-overlapping expansion (Shewchuk's grow-expansion).
pub fn directional_facing_sign(a: [f32; 3], b: [f32; 3], c: [f32; 3], l: [f32; 3]) -> i32 {
    let mut expansion: Vec<f64> = Vec::with_capacity(64);
    let mut add_triple = |x: f32, y: f32, z: f32, sign: f64| {
        let xy = x as f64 * y as f64; // exact: 48 significant bits
        let hi = xy * z as f64;
        let lo = xy.mul_add(z as f64, -hi);
        grow_expansion(&mut expansion, sign * hi);
        grow_expansion(&mut expansion, sign * lo);
    };
    // det[p, q, l] = p·(q × l), for (p, q) in (a, b), (b, c), (c, a).
    for (p, q) in [(a, b), (b, c), (c, a)] {
        add_triple(p[0], q[1], l[2], 1.0);
        add_triple(p[0], q[2], l[1], -1.0);
        add_triple(p[1], q[2], l[0], 1.0);
        add_triple(p[1], q[0], l[2], -1.0);
        add_triple(p[2], q[0], l[1], 1.0);
        add_triple(p[2], q[1], l[0], -1.0);
    }
    // The expansion's largest-magnitude component carries the sign of the sum.
    match expansion.iter().rev().find(|&&x| x != 0.0) {
        Some(&x) if x > 0.0 => 1,
        Some(_) => -1,
        None => 0,
    }
}

/// Adds `x` to a non-overlapping expansion (components in increasing magnitude), exactly.
fn grow_expansion(expansion: &mut Vec<f64>, x: f64) {
    let mut q = x;
    let mut out = 0;
    for i in 0..expansion.len() {
        let e = expansion[i];
        let sum = q + e;
        let b_virtual = sum - q;
        let error = (q - (sum - b_virtual)) + (e - b_virtual);
        q = sum;
        if error != 0.0 {
            expansion[out] = error;
            out += 1;
        }
    }
    expansion.truncate(out);
    if q != 0.0 {
        expansion.push(q);
    }
}

/// Distance from `q` to triangle `p` (closest point by Voronoi regions).
pub(crate) fn triangle_distance(p: [DVec3; 3], q: DVec3) -> f64 {
    let [a, b, c] = p;
    let (ab, ac, ap) = (b - a, c - a, q - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return (q - a).length();
    }
    let bp = q - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return (q - b).length();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let t = d1 / (d1 - d3);
        return (q - (a + ab * t)).length();
    }
    let cp = q - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return (q - c).length();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let t = d2 / (d2 - d6);
        return (q - (a + ac * t)).length();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (q - (b + (c - b) * t)).length();
    }
    let denominator = va + vb + vc;
    if denominator == 0.0 || !denominator.is_finite() {
        // Degenerate: the nearest of the three edges' closest points.
        return [(a, b), (b, c), (c, a)]
            .iter()
            .map(|&(s, e)| {
                let d = e - s;
                let t =
                    if d.length_squared() > 0.0 { ((q - s).dot(d) / d.length_squared()).clamp(0.0, 1.0) } else { 0.0 };
                (q - (s + d * t)).length()
            })
            .fold(f64::INFINITY, f64::min);
    }
    let (v, w) = (vb / denominator, vc / denominator);
    (q - (a + ab * v + ac * w)).length()
}

/// A point projected to a plane for spade's triangulations, keeping its mesh vertex id (spade
/// merges duplicate positions, so triangles are read back by id).
#[cfg(any(feature = "repair", feature = "compact-caps"))]
#[derive(Clone, Copy, Debug)]
pub(crate) struct ProjectedVertex {
    pub position: spade::Point2<f64>,
    pub id: u32,
}

#[cfg(any(feature = "repair", feature = "compact-caps"))]
impl spade::HasPosition for ProjectedVertex {
    type Scalar = f64;
    fn position(&self) -> spade::Point2<f64> {
        self.position
    }
}
