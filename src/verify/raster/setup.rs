//! Viewport transform, sub-pixel snapping and triangle setup (facing, culling, edge functions,
//! depth plane).

use glam::Vec4;

#[cfg(test)]
use super::SUBPIXEL_BITS;
use super::{ClipControl, CullMode, DrawStats};

/// One pixel in snapped units, at the default precision.
#[cfg(test)]
const ONE: i64 = 1 << SUBPIXEL_BITS;
/// Snapped coordinates beyond this are rejected. The guard band keeps real ones below about
/// 2^23; this bound keeps every edge-function term well inside `i64`.
const SNAP_LIMIT: f64 = (1u64 << 28) as f64;
/// Window depths are kept finite (they can only get large with depth clamp, and are then
/// clamped per fragment anyway).
const DEPTH_LIMIT: f32 = 1e30;

/// A vertex in window space. `x` and `y` are snapped, in 1/256 pixel, relative to the grid of
/// pixel centres: pixel column `i` has its centre at `x = i · 256` (GL y-up for `y`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct WinVertex {
    x: i64,
    y: i64,
    z: f32,
}

/// The viewport transform for a full-framebuffer viewport and depth range [0, 1].
#[derive(Debug, Clone, Copy)]
pub(super) struct Viewport {
    half_width: f32,
    half_height: f32,
    z_scale: f32,
    z_bias: f32,
    /// One pixel in snapped units: `2^subpixel_bits`.
    one: i64,
    /// `subpixel_bits`: snapped units are divided into pixels by shifting.
    pub(super) bits: u32,
}

impl Viewport {
    pub(super) fn new(width: u32, height: u32, clip_control: ClipControl, subpixel_bits: u32) -> Viewport {
        let (z_scale, z_bias) = match clip_control {
            ClipControl::ZeroToOne => (1.0, 0.0),
            ClipControl::NegOneToOne => (0.5, 0.5),
        };
        let one = 1 << subpixel_bits;
        Viewport {
            half_width: width as f32 * 0.5,
            half_height: height as f32 * 0.5,
            z_scale,
            z_bias,
            one,
            bits: subpixel_bits,
        }
    }

    /// Divides by w (which clipping made >= W_MIN), maps to window space and snaps, in f32 as
    /// `x · (1/w) · scale + translate`.
    pub(super) fn window(&self, p: Vec4) -> Option<WinVertex> {
        let inv_w = 1.0 / p.w;
        let x = p.x * inv_w * self.half_width + self.half_width;
        let y = p.y * inv_w * self.half_height + self.half_height;
        let z = p.z * inv_w * self.z_scale + self.z_bias;
        Some(WinVertex { x: snap(x, self.one)?, y: snap(y, self.one)?, z: z.clamp(-DEPTH_LIMIT, DEPTH_LIMIT) })
    }
}

/// Shift so pixel centres are at integers, then round to 1/`one` pixel (half to even, as the
/// SSE conversion llvmpipe uses).
fn snap(v: f32, one: i64) -> Option<i64> {
    let s = (v - 0.5) * one as f32;
    // Adding and removing 1.5 · 2^52 rounds an f64 below 2^51 to an integer, half to even
    // (the default rounding mode); `round_ties_even` would be a libm call without SSE4.1.
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let r = (f64::from(s) + MAGIC) - MAGIC;
    (r.abs() < SNAP_LIMIT).then_some(r as i64)
}

/// The pixels a draw may touch: columns `x0..=x1`, GL rows `j0..=j1` (framebuffer ∩ scissor).
#[derive(Debug, Clone, Copy)]
pub(super) struct Rect {
    pub(super) x0: i32,
    pub(super) x1: i32,
    pub(super) j0: i32,
    pub(super) j1: i32,
}

/// An edge function `e(i, j) = a·i + b·j + c` over pixel indices; the pixel centre is on the
/// covered side iff `e >= 0` (the fill-rule bias is folded into `c`).
#[derive(Debug, Clone, Copy)]
struct Edge {
    a: i64,
    b: i64,
    c: i64,
}

/// A set-up triangle, ready for any band to draw.
#[derive(Debug, Clone, Copy)]
pub(super) struct Triangle {
    edges: [Edge; 3],
    /// The edges bounding a row's span from the left (`a > 0`) and from the right (`a < 0`),
    /// by index into `edges`; one bound of a kind is listed twice. A horizontal edge bounds
    /// only rows, and is folded into `rect` at setup.
    lower: [u8; 2],
    upper: [u8; 2],
    /// Bounding box ∩ draw rectangle, in columns and GL rows, never empty.
    pub(super) rect: Rect,
    /// Depth plane: `z(i, j) = z_origin + dzdx·i + dzdy·j`.
    z_origin: f64,
    pub(super) dzdx: f64,
    dzdy: f64,
    pub(super) front: bool,
    pub(super) id: u32,
}

/// `floor(n / 2^bits)`: an arithmetic shift rounds towards minus infinity.
#[inline]
fn floor_shift(n: i64, bits: u32) -> i64 {
    n >> bits
}

/// `ceil(n / 2^bits)`.
#[inline]
fn ceil_shift(n: i64, bits: u32) -> i64 {
    -((-n) >> bits)
}

impl Triangle {
    /// The covered spans of GL rows `j_top, j_top - 1, …` (top image row first), stepped
    /// exactly in integers: [`Triangle::span`] row for row, without its per-row guesses.
    #[inline]
    pub(super) fn rows_down(&self, j_top: i32) -> RowSpans {
        let j = i64::from(j_top);
        // A triangle on one row never steps (which saves a division per edge).
        let steps = self.rect.j0 < j_top;
        let stepper = |k: u8, sign: i64| {
            let e = self.edges[usize::from(k)];
            let (r, b) = (e.b * j + e.c, if steps { e.b } else { 0 });
            // Lower (sign 1): inside iff i >= -r / a, the bound ceil(-r / a); r falls by b a
            // row. Upper (sign -1): inside iff i <= r / -a, the bound floor(r / -a).
            Stepper::new(-sign * r, sign * e.a, sign * b)
        };
        let first_lower = stepper(self.lower[0], 1);
        let first_upper = stepper(self.upper[0], -1);
        // A bound listed twice is stepped twice rather than divided again.
        let lower = [first_lower, if self.lower[1] == self.lower[0] { first_lower } else { stepper(self.lower[1], 1) }];
        let upper =
            [first_upper, if self.upper[1] == self.upper[0] { first_upper } else { stepper(self.upper[1], -1) }];
        RowSpans { lower, upper, x0: i64::from(self.rect.x0), x1: i64::from(self.rect.x1) }
    }

    /// Depth at column 0 of GL row `j`; add `dzdx · i` for column `i`.
    #[inline]
    pub(super) fn z_row(&self, j: i32) -> f64 {
        self.z_origin + self.dzdy * f64::from(j)
    }

    /// Number of pixels in the bounding rectangle (a work estimate).
    pub(super) fn area_estimate(&self) -> u64 {
        let r = self.rect;
        (r.x1 - r.x0 + 1) as u64 * (r.j1 - r.j0 + 1) as u64
    }
}

/// Sets up one triangle (after clipping) and appends it to `out` if it can produce fragments.
pub(super) fn setup(
    v: [WinVertex; 3],
    bits: u32,
    id: u32,
    cull: CullMode,
    rect: Rect,
    out: &mut Vec<Triangle>,
    stats: &mut DrawStats,
) {
    let area = (v[1].x - v[0].x) * (v[2].y - v[0].y) - (v[2].x - v[0].x) * (v[1].y - v[0].y);
    if area == 0 {
        stats.degenerate += 1;
        return;
    }
    // Counter-clockwise in y-up window space is front (glFrontFace(GL_CCW)).
    let front = area > 0;
    let culled = match cull {
        CullMode::None => false,
        CullMode::Front => front,
        CullMode::Back => !front,
        CullMode::FrontAndBack => true,
    };
    if culled {
        stats.culled += 1;
        return;
    }
    // Edge setup below assumes counter-clockwise order.
    let v = if front { v } else { [v[0], v[2], v[1]] };

    let (min_x, max_x) = (v[0].x.min(v[1].x).min(v[2].x), v[0].x.max(v[1].x).max(v[2].x));
    let (min_y, max_y) = (v[0].y.min(v[1].y).min(v[2].y), v[0].y.max(v[1].y).max(v[2].y));
    // A horizontal top edge (not covered on the edge, see below) leaves out a row of centres
    // exactly on it: `j < y` rather than `j <= y`. A horizontal bottom edge leaves none out.
    let top_is_flat = (0..3).any(|k| v[k].y == max_y && v[(k + 1) % 3].y == max_y);
    let bbox = Rect {
        x0: ceil_shift(min_x, bits).max(i64::from(rect.x0)) as i32,
        x1: floor_shift(max_x, bits).min(i64::from(rect.x1)) as i32,
        j0: ceil_shift(min_y, bits).max(i64::from(rect.j0)) as i32,
        j1: floor_shift(max_y - i64::from(top_is_flat), bits).min(i64::from(rect.j1)) as i32,
    };
    if bbox.x0 > bbox.x1 || bbox.j0 > bbox.j1 {
        return;
    }

    let one = 1i64 << bits;
    let edges = [0u8, 1, 2].map(|k| {
        let k = usize::from(k);
        let (p, q) = (v[k], v[(k + 1) % 3]);
        let (dx, dy) = (q.x - p.x, q.y - p.y);
        // e(X, Y) = a·(X - p.x) + b·(Y - p.y) > 0 inside (interior left of p→q, y up).
        let (a, b) = (-dy, dx);
        // Fill rule: centres on a left edge (a > 0, interior towards +x) or a bottom edge
        // (a == 0, b > 0, interior towards +y) are covered; on other edges they are not.
        let covered_on_edge = a > 0 || (a == 0 && b > 0);
        Edge { a: a * one, b: b * one, c: -(a * p.x + b * p.y) - i64::from(!covered_on_edge) }
    });
    // Edge a's are -dy, which sum to zero: with the area non-zero, both signs occur, so
    // there are one or two lower and one or two upper bounds (a horizontal edge has a = 0).
    let kinds = edges.map(|e| e.a.signum());
    let of_kind = |sign: i64| {
        let mut found = [0u8; 2];
        let mut n = 0;
        for k in 0..3u8 {
            if kinds[usize::from(k)] == sign {
                found[n.min(1)] = k;
                n += 1;
            }
        }
        if n == 1 {
            found[1] = found[0];
        }
        found
    };
    let (lower, upper) = (of_kind(1), of_kind(-1));

    // Depth plane through the snapped vertices, in pixel units, in f64.
    // Multiplying by 2^-bits is exact, so this is the division by `one`, without dividing.
    let inv_one = 1.0 / one as f64;
    let px = v.map(|p| p.x as f64 * inv_one);
    let py = v.map(|p| p.y as f64 * inv_one);
    let pz = v.map(|p| f64::from(p.z));
    let (dx1, dy1, dz1) = (px[1] - px[0], py[1] - py[0], pz[1] - pz[0]);
    let (dx2, dy2, dz2) = (px[2] - px[0], py[2] - py[0], pz[2] - pz[0]);
    let det = dx1 * dy2 - dx2 * dy1;
    let dzdx = (dz1 * dy2 - dz2 * dy1) / det;
    let dzdy = (dx1 * dz2 - dx2 * dz1) / det;
    let z_origin = pz[0] - dzdx * px[0] - dzdy * py[0];

    out.push(Triangle { edges, lower, upper, rect: bbox, z_origin, dzdx, dzdy, front, id });
}

/// `n = q·d + rem` with `0 <= rem < d` (`d > 0`), as `n` moves by a constant step.
#[derive(Debug, Clone, Copy)]
pub(super) struct Stepper {
    q: i64,
    rem: i64,
    d: i64,
    step_q: i64,
    step_rem: i64,
}

impl Stepper {
    fn new(n: i64, d: i64, step: i64) -> Stepper {
        // One division each: the remainder follows from the quotient.
        let (q, step_q) = (n.div_euclid(d), step.div_euclid(d));
        Stepper { q, rem: n - q * d, d, step_q, step_rem: step - step_q * d }
    }

    #[inline]
    fn advance(&mut self) {
        self.q += self.step_q;
        self.rem += self.step_rem;
        if self.rem >= self.d {
            self.rem -= self.d;
            self.q += 1;
        }
    }

    #[inline]
    fn ceil(&self) -> i64 {
        self.q + i64::from(self.rem != 0)
    }
}

/// Row spans of one triangle from a starting GL row downwards (see [`Triangle::rows_down`]).
#[derive(Debug, Clone, Copy)]
pub(super) struct RowSpans {
    /// Covered columns are `>= ceil` of each.
    lower: [Stepper; 2],
    /// Covered columns are `<= q` of each.
    upper: [Stepper; 2],
    x0: i64,
    x1: i64,
}

impl RowSpans {
    /// The covered columns of the current row (clipped to the rectangle's columns), then
    /// moves one GL row down.
    #[inline]
    pub(super) fn next_row(&mut self) -> Option<(i32, i32)> {
        let lo = self.x0.max(self.lower[0].ceil()).max(self.lower[1].ceil());
        let hi = self.x1.min(self.upper[0].q).min(self.upper[1].q);
        for s in self.lower.iter_mut().chain(&mut self.upper) {
            s.advance();
        }
        // lo, hi are within the rectangle's i32 columns when the span is not empty.
        (lo <= hi).then_some((lo as i32, hi as i32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    impl Triangle {
        /// The former per-row span (kept as a reference for [`Triangle::rows_down`]): covered
        /// columns of GL row `j` within the rectangle, exactly the pixels whose edge functions are all `>= 0`. Each edge bounds the span on one side; the bound is guessed in
        /// floating point and then settled with exact integer tests, so the result is the same as
        /// testing every pixel.
        fn span(&self, j: i32) -> Option<(i32, i32)> {
            let (mut lo, mut hi) = (i64::from(self.rect.x0), i64::from(self.rect.x1));
            for e in &self.edges {
                let r = e.b * i64::from(j) + e.c;
                let inside = |i: i64| e.a * i + r >= 0;
                if e.a == 0 {
                    if r < 0 {
                        return None;
                    }
                    continue;
                }
                // Where a·i + r crosses zero, clamped so the fix-up loops stay short and in range.
                let guess = ((-r as f64 / e.a as f64) as i64).clamp(lo - 1, hi + 1);
                if e.a > 0 {
                    // Smallest inside column >= lo.
                    let mut i = guess.max(lo);
                    while i > lo && inside(i - 1) {
                        i -= 1;
                    }
                    while i <= hi && !inside(i) {
                        i += 1;
                    }
                    lo = i;
                } else {
                    // Largest inside column <= hi.
                    let mut i = guess.min(hi);
                    while i < hi && inside(i + 1) {
                        i += 1;
                    }
                    while i >= lo && !inside(i) {
                        i -= 1;
                    }
                    hi = i;
                }
                if lo > hi {
                    return None;
                }
            }
            // lo, hi are within the rectangle's i32 columns here.
            Some((lo as i32, hi as i32))
        }
    }

    #[test]
    fn snapping_rounds_half_to_even_on_the_centre_grid() {
        // 0.5 is the first centre; 0.5 + 1.5/256 rounds to 2/256, 0.5 + 2.5/256 to 2/256.
        assert_eq!(snap(0.5, ONE), Some(0));
        assert_eq!(snap(0.5 + 1.5 / 256.0, ONE), Some(2));
        assert_eq!(snap(0.5 + 2.5 / 256.0, ONE), Some(2));
        assert_eq!(snap(1.5, ONE), Some(256));
        assert_eq!(snap(0.5 + 1.5 / 4096.0, 4096), Some(2));
        assert_eq!(snap(1.5, 4096), Some(4096));
        assert_eq!(snap(f32::INFINITY, ONE), None);
        assert_eq!(snap(f32::NAN, ONE), None);
    }

    #[test]
    fn spans_match_testing_every_pixel() {
        let mut seed = 99u64;
        let mut rnd = move |range: i64| {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((seed >> 33) as i64).rem_euclid(2 * range + 1) - range
        };
        let rect = Rect { x0: 0, x1: 63, j0: 0, j1: 47 };
        let mut checked = 0;
        for round in 0..2000 {
            // Coordinates in 1/256 pixel; every fourth triangle on whole centres for ties, some huge.
            let scale = if round % 4 == 0 { 256 } else { 1 };
            let range = if round % 7 == 0 { 1 << 22 } else { 80 * 256 / scale };
            let v = [(); 3].map(|_| WinVertex {
                x: 32 * 256 + rnd(range) * scale,
                y: 24 * 256 + rnd(range) * scale,
                z: 0.5,
            });
            let mut out = Vec::new();
            setup(v, SUBPIXEL_BITS, 0, CullMode::None, rect, &mut out, &mut DrawStats::default());
            let Some(tri) = out.first() else { continue };
            for j in rect.j0..=rect.j1 {
                let brute: Vec<i32> = (rect.x0..=rect.x1)
                    .filter(|&i| tri.edges.iter().all(|e| e.a * i64::from(i) + e.b * i64::from(j) + e.c >= 0))
                    .collect();
                let want = brute.first().map(|&lo| (lo, *brute.last().unwrap_or(&lo)));
                let got = if (tri.rect.j0..=tri.rect.j1).contains(&j) { tri.span(j) } else { None };
                assert_eq!(got, want, "row {j} of {v:?}");
                checked += brute.len();
            }
        }
        assert!(checked > 100_000, "only {checked} pixels covered");
    }

    #[test]
    fn stepped_rows_match_spans_and_every_pixel() {
        let mut seed = 5u64;
        let mut rnd = move |range: i64| {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((seed >> 33) as i64).rem_euclid(2 * range + 1) - range
        };
        let mut checked = 0;
        for round in 0..3000 {
            let bits = if round % 2 == 0 { 8 } else { 12 };
            let one = 1i64 << bits;
            let rect = if round % 5 == 0 {
                Rect { x0: 7, x1: 40, j0: 3, j1: 30 }
            } else {
                Rect { x0: 0, x1: 63, j0: 0, j1: 47 }
            };
            // Whole or half centres for ties, horizontal and vertical edges, huge slivers.
            let scale = match round % 4 {
                0 => one,
                1 => one / 2,
                _ => 1,
            };
            // Huge slivers up to 2^26 sub-pixels: snapped coordinates stay within the 2^28 that
            // the guard band of the largest framebuffer allows (see `MAX_SUBPIXEL_BITS`).
            let range = if round % 7 == 0 { (1 << 26) / scale } else { 80 * one / scale };
            let mut v = [(); 3].map(|_| WinVertex {
                x: 32 * one + rnd(range) * scale,
                y: 24 * one + rnd(range) * scale,
                z: 0.5,
            });
            if round % 9 == 0 {
                v[1].y = v[0].y;
            }
            if round % 11 == 0 {
                v[2].x = v[1].x;
            }
            let mut out = Vec::new();
            setup(v, bits, 0, CullMode::None, rect, &mut out, &mut DrawStats::default());
            let Some(tri) = out.first() else { continue };
            let mut rows = tri.rows_down(tri.rect.j1);
            for j in (tri.rect.j0..=tri.rect.j1).rev() {
                let brute: Vec<i32> = (tri.rect.x0..=tri.rect.x1)
                    .filter(|&i| tri.edges.iter().all(|e| e.a * i64::from(i) + e.b * i64::from(j) + e.c >= 0))
                    .collect();
                let want = brute.first().map(|&lo| (lo, *brute.last().unwrap_or(&lo)));
                assert_eq!(rows.next_row(), want, "row {j} of {v:?} at {bits} bits");
                assert_eq!(tri.span(j), want, "row {j} of {v:?} at {bits} bits");
                checked += brute.len();
            }
        }
        assert!(checked > 100_000, "only {checked} pixels covered");
    }

    #[test]
    fn shifts_round_the_right_way() {
        assert_eq!((floor_shift(-1, 8), ceil_shift(-1, 8)), (-1, 0));
        assert_eq!((floor_shift(256, 8), ceil_shift(256, 8)), (1, 1));
        assert_eq!((floor_shift(257, 8), ceil_shift(257, 8)), (1, 2));
        assert_eq!((floor_shift(-257, 8), ceil_shift(-257, 8)), (-2, -1));
    }
}
