//! Where the camera's near plane cuts into a caster (feature `truth`): the pixels no
//! stencil shadow volume can get right, kept out of a verification's verdict.
//!
//! A caster that casts by one side (back faces or lit faces, the rule for closed meshes)
//! assumes the camera sees it from outside. Where the near plane clips part of it away, the
//! view rays through that part start inside the solid and see its faces from behind; truth
//! then shades the inside while the volume, built from the outside surface, does not enclose
//! it. No counting method is right there (two-sided casting is, and a near plane in front of
//! the caster avoids it). The same holds for every pixel when the eye is inside a closed
//! caster.
//!
//! [`NearClip`] finds those pixels in the spirit of the z-pass proof: a triangle counts when a
//! part of it lies in the near-clip region (in front of the near plane inside the view
//! pyramid, between the eye and the near plane for a perspective); that part, clipped exactly
//! in clip space, is projected to the screen and every pixel within one pixel of it is marked.
//! With depth clamp nothing is clipped, so only the eye test applies.

use glam::{DMat4, DVec3, DVec4, Vec3};

use super::compare::{ProjectionKind, View};

/// One caster that the near plane cuts (or that holds the eye), as [`NearClip`] reports it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClippedCaster {
    /// The caster's id as given to [`NearClip::add_caster`] (the instance index for a scene).
    pub caster: usize,
    /// Its triangles with a part in front of the near plane inside the view.
    pub triangles: usize,
    /// The eye (the near rectangle's centre for an orthographic camera) is inside this
    /// closed caster, so every view ray may start inside it: every pixel is marked.
    pub eye_inside: bool,
}

/// The casters a camera's near plane cuts, and the pixels whose view rays may pass through
/// the clipped-away part (see the [module docs](self)).
///
/// ```
/// use glam::Vec3;
/// use shadow_volume::mesh::shapes;
/// use shadow_volume::verify::compare::{ProjectionKind, View};
/// use shadow_volume::verify::near_clip::NearClip;
///
/// let cube = shapes::cuboid(Vec3::new(-1.0, 0.0, -1.0), Vec3::new(1.0, 1.5, 1.0));
/// // The eye 0.2 above the top face, looking down past its edge.
/// let looking_down = |near| {
///     let eye = Vec3::new(0.8, 1.7, 0.0);
///     View::look_at(eye, Vec3::new(2.5, 0.0, 0.0), Vec3::Y, 0.8, near, 100.0, ProjectionKind::ReverseZ, 64, 48)
/// };
/// // A near plane at 0.3 cuts into the cube.
/// let mut clip = NearClip::new(&looking_down(0.3));
/// clip.add_caster(0, cube.positions(), cube.triangles(), true);
/// assert_eq!(clip.casters()[0].triangles, 2); // the top face
/// assert!(clip.pixel_count() > 0);
/// // At 0.05 it does not.
/// let mut clip = NearClip::new(&looking_down(0.05));
/// clip.add_caster(0, cube.positions(), cube.triangles(), true);
/// assert!(clip.is_empty() && clip.pixel_count() == 0);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct NearClip {
    width: usize,
    height: usize,
    view_projection: DMat4,
    kind: ProjectionKind,
    eye: DVec3,
    /// For a perspective, how far from the eye the near-clip region reaches (its farthest
    /// points are the near rectangle's corners); `None` for a region without that bound.
    reach: Option<f64>,
    casters: Vec<ClippedCaster>,
    pixels: Vec<bool>,
    count: usize,
}

impl NearClip {
    /// Nothing marked yet, for `view`.
    pub fn new(view: &View) -> NearClip {
        let (width, height) = (view.width as usize, view.height as usize);
        let view_projection = view.projection.as_dmat4() * view.view.as_dmat4();
        // A perspective's eye; an orthographic camera's near rectangle centre.
        let perspective = view.projection.w_axis.w == 0.0;
        let corners = view.near_corners().map(|c| c.as_dvec3());
        let eye = if perspective {
            view.view.as_dmat4().inverse().transform_point3(DVec3::ZERO)
        } else {
            corners.iter().sum::<DVec3>() / 4.0
        };
        let reach = perspective.then(|| corners.iter().map(|c| c.distance(eye)).fold(0.0, f64::max));
        let reach = reach.filter(|r| r.is_finite());
        NearClip {
            width,
            height,
            view_projection,
            kind: view.kind,
            eye,
            reach,
            casters: Vec::new(),
            pixels: vec![false; width.saturating_mul(height)],
            count: 0,
        }
    }

    /// Adds a caster that casts by one side (a two-sided caster is right from anywhere: leave
    /// it out): its world-space `positions` and `triangles`, `closed` if it is a closed mesh
    /// (only then can the eye be inside it). Out-of-range indices are skipped.
    pub fn add_caster(&mut self, caster: usize, positions: &[Vec3], triangles: &[[u32; 3]], closed: bool) {
        let mut clipped = 0;
        let corners = |t: &[u32; 3]| -> Option<[DVec3; 3]> {
            let mut v = [DVec3::ZERO; 3];
            for (slot, &i) in v.iter_mut().zip(t) {
                *slot = positions.get(i as usize)?.as_dvec3();
            }
            Some(v)
        };
        // Cheap rejections first: a caster whose bounds are beyond the region's reach has no
        // triangle in it, and one whose bounds do not hold the eye does not hold it.
        let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        for t in triangles {
            for p in corners(t).into_iter().flatten() {
                (lo, hi) = (lo.min(p), hi.max(p));
            }
        }
        if lo.cmpgt(hi).any() {
            return;
        }
        let distance = (lo - self.eye).max(self.eye - hi).max(DVec3::ZERO).length();
        let margin = 1e-6 * (self.eye.abs().max_element() + hi.abs().max(lo.abs()).max_element() + 1.0);
        let in_reach = self.reach.is_none_or(|r| distance <= r * (1.0 + 1e-6) + margin);
        let holds_eye = distance <= margin;
        if self.kind != ProjectionKind::DepthClamp && in_reach {
            for t in triangles {
                let Some(v) = corners(t) else { continue };
                let polygon = self.clipped_part(v);
                if polygon.is_empty() {
                    continue;
                }
                clipped += 1;
                self.mark(&polygon);
            }
        }
        let eye_inside = closed && holds_eye && {
            let winding: f64 = triangles.iter().filter_map(corners).map(|v| solid_angle(v, self.eye)).sum();
            (winding / (4.0 * std::f64::consts::PI)).abs() > 0.5
        };
        if eye_inside {
            self.pixels.iter_mut().for_each(|p| *p = true);
            self.count = self.pixels.len();
        }
        if clipped > 0 || eye_inside {
            self.casters.push(ClippedCaster { caster, triangles: clipped, eye_inside });
        }
    }

    /// Unmarks every pixel for which `keep(pixel)` is false (pixels in row-major order, row 0
    /// at the top), as verification does for pixels whose visible surface is not a clipped
    /// caster's: a view ray that passes through a clipped-away part and leaves the solid there
    /// sees a surface outside it, where z-fail counts only faces behind that surface, none of
    /// them clipped.
    pub fn keep_only(&mut self, keep: impl Fn(usize) -> bool) {
        for (i, marked) in self.pixels.iter_mut().enumerate() {
            if *marked && !keep(i) {
                *marked = false;
                self.count -= 1;
            }
        }
    }

    /// The casters cut by the near plane or holding the eye, in the order added.
    pub fn casters(&self) -> &[ClippedCaster] {
        &self.casters
    }

    /// One flag per pixel, row 0 at the top: its view ray may pass through a clipped-away part.
    pub fn pixels(&self) -> &[bool] {
        &self.pixels
    }

    /// How many pixels are marked.
    pub fn pixel_count(&self) -> usize {
        self.count
    }

    /// No caster is cut and none holds the eye.
    pub fn is_empty(&self) -> bool {
        self.casters.is_empty()
    }

    /// The part of a world triangle in the near-clip region, as clip-space vertices (empty if
    /// none): the triangle clipped to the view pyramid's sides and to the near side of the near
    /// plane.
    fn clipped_part(&self, v: [DVec3; 3]) -> Vec<DVec4> {
        let mut polygon: Vec<DVec4> = v.iter().map(|p| self.view_projection * p.extend(1.0)).collect();
        if !polygon.iter().all(|c| c.is_finite()) {
            return Vec::new();
        }
        // Kept where each function is >= 0.
        let near: fn(DVec4) -> f64 = match self.kind {
            ProjectionKind::ReverseZ => |c| c.z - c.w,
            ProjectionKind::GlInfinite => |c| -c.z - c.w,
            ProjectionKind::DepthClamp | ProjectionKind::FiniteUnclamped => |c| -c.z,
        };
        let planes: [fn(DVec4) -> f64; 5] = [|c| c.w + c.x, |c| c.w - c.x, |c| c.w + c.y, |c| c.w - c.y, |c| c.w];
        for plane in planes.iter().copied().chain(std::iter::once(near)) {
            polygon = clip_polygon(&polygon, plane);
            if polygon.is_empty() {
                break;
            }
        }
        polygon
    }

    /// Marks every pixel whose square, grown by a pixel on each side, meets the projected
    /// `polygon` (convex: a triangle clipped in front of the eye).
    fn mark(&mut self, polygon: &[DVec4]) {
        let (w, h) = (self.width as f64, self.height as f64);
        let scale = polygon.iter().map(|c| c.abs().max_element()).fold(0.0, f64::max);
        if polygon.iter().any(|c| c.w <= 1e-12 * scale) {
            // Through the eye: its projection is unbounded, so take the whole image.
            self.pixels.iter_mut().for_each(|p| *p = true);
            self.count = self.pixels.len();
            return;
        }
        let points: Vec<(f64, f64)> =
            polygon.iter().map(|c| ((c.x / c.w + 1.0) * 0.5 * w, (1.0 - c.y / c.w) * 0.5 * h)).collect();
        let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
        for &(x, y) in &points {
            (lo, hi) = ((lo.0.min(x), lo.1.min(y)), (hi.0.max(x), hi.1.max(y)));
        }
        let area: f64 = (0..points.len())
            .map(|i| {
                let (a, b) = (points[i], points[(i + 1) % points.len()]);
                a.0 * b.1 - b.0 * a.1
            })
            .sum();
        let orientation = area.signum();
        let column = |x: f64| x.clamp(0.0, w) as usize;
        let row = |y: f64| y.clamp(0.0, h) as usize;
        let (x0, x1) = (column(lo.0 - 2.0), column(hi.0 + 2.0).min(self.width.saturating_sub(1)));
        let (y0, y1) = (row(lo.1 - 2.0), row(hi.1 + 2.0).min(self.height.saturating_sub(1)));
        if self.width == 0 || self.height == 0 {
            return;
        }
        for y in y0..=y1 {
            for x in x0..=x1 {
                // The pixel's square grown by one pixel: [x − 1, x + 2] × [y − 1, y + 2].
                let (sx0, sx1, sy0, sy1) = (x as f64 - 1.0, x as f64 + 2.0, y as f64 - 1.0, y as f64 + 2.0);
                if hi.0 < sx0 || lo.0 > sx1 || hi.1 < sy0 || lo.1 > sy1 {
                    continue;
                }
                // An edge of the polygon with the whole square outside it separates them (a
                // degenerate polygon relies on its bounds alone).
                let separated = area.abs() > 1e-12 * (w + h)
                    && (0..points.len()).any(|i| {
                        let (a, b) = (points[i], points[(i + 1) % points.len()]);
                        let outside = |px: f64, py: f64| {
                            orientation * ((b.0 - a.0) * (py - a.1) - (b.1 - a.1) * (px - a.0)) < 0.0
                        };
                        outside(sx0, sy0) && outside(sx1, sy0) && outside(sx0, sy1) && outside(sx1, sy1)
                    });
                let i = y * self.width + x;
                if !separated && !self.pixels[i] {
                    self.pixels[i] = true;
                    self.count += 1;
                }
            }
        }
    }
}

/// Sutherland–Hodgman: the part of convex `polygon` where `f >= 0` (`f` linear).
fn clip_polygon(polygon: &[DVec4], f: fn(DVec4) -> f64) -> Vec<DVec4> {
    let mut out = Vec::with_capacity(polygon.len() + 1);
    for i in 0..polygon.len() {
        let (a, b) = (polygon[i], polygon[(i + 1) % polygon.len()]);
        let (fa, fb) = (f(a), f(b));
        if fa >= 0.0 {
            out.push(a);
        }
        if (fa >= 0.0) != (fb >= 0.0) {
            let t = fa / (fa - fb);
            out.push(a + (b - a) * t);
        }
    }
    out
}

/// The signed solid angle of triangle `v` seen from `p` (Van Oosterom and Strackee): summed over
/// a closed mesh it is ±4π inside and 0 outside.
fn solid_angle(v: [DVec3; 3], p: DVec3) -> f64 {
    let [a, b, c] = v.map(|q| q - p);
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let numerator = a.dot(b.cross(c));
    let denominator = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    2.0 * numerator.atan2(denominator)
}
