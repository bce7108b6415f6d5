//! Scissor rectangles and depth bounds: the screen rectangle and window-depth interval that
//! hold everything a light (its range sphere) or one volume can change.
//!
//! A light's range sphere is projected with Lengyel's tangent planes ("The Mechanics of Robust
//! Stencil Shadows", 2002): the planes through the eye tangent to the sphere touch it where its
//! outline is, so the rectangle is tight. A volume's hull (points and directions to infinity)
//! is projected point by point; a hull that reaches behind the eye gets the whole screen.
//!
//! Depth bounds (`GL_EXT_depth_bounds_test`) test the depth already stored, that is the
//! visible surface: a surface point outside the sphere (or the volume) is outside its depth
//! slab, so discarding fragments there changes nothing inside the light's reach.

use glam::{DVec3, DVec4};

use super::transform::largest_singular_value;
use super::{Camera, ClipDepth};

/// A scissor rectangle in pixels with rows counted **from the top** of the framebuffer, as
/// wgpu, Direct3D, Metal and Vulkan scissors are (and the rasterizer's `Scissor`): columns
/// `x..x + width`, rows `y..y + height`. NDC y = +1 is row 0.
///
/// For OpenGL's `glScissor`, whose origin is the bottom-left corner, use
/// [`ScreenRect::to_gl_scissor`]. For a projection that flips y so that NDC +y points down
/// (Vulkan's convention without a negative viewport height), use
/// [`ScreenRect::flip_rows`].
///
/// ```
/// use shadow_volume::scene::{GlScissor, ScreenRect};
///
/// // Rows 10..30 of a 100-row framebuffer, counted from the top.
/// let rect = ScreenRect { x: 4, y: 10, width: 8, height: 20 };
/// assert_eq!(rect.to_gl_scissor(100), GlScissor { x: 4, y: 70, width: 8, height: 20 });
/// assert_eq!(rect.flip_rows(100), ScreenRect { x: 4, y: 70, width: 8, height: 20 });
/// assert_eq!(rect.flip_rows(100).flip_rows(100), rect);
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct ScreenRect {
    /// First column.
    pub x: u32,
    /// First row, counted from the top.
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

/// A scissor rectangle with its origin at the **bottom-left** corner of the framebuffer, rows
/// counted upwards: the arguments of OpenGL's `glScissor(x, y, width, height)`. Made by
/// [`ScreenRect::to_gl_scissor`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct GlScissor {
    /// First column.
    pub x: u32,
    /// First row, counted from the bottom.
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

impl ScreenRect {
    /// The whole viewport.
    pub fn full(camera: &Camera) -> ScreenRect {
        ScreenRect { x: 0, y: 0, width: camera.width(), height: camera.height() }
    }

    /// The same pixels for `glScissor`, whose rows count up from the bottom of a framebuffer
    /// `framebuffer_height` rows high (the camera's viewport height).
    pub fn to_gl_scissor(&self, framebuffer_height: u32) -> GlScissor {
        let y = framebuffer_height.saturating_sub(self.y.saturating_add(self.height));
        GlScissor { x: self.x, y, width: self.width, height: self.height }
    }

    /// The rectangle mirrored top to bottom in a framebuffer `framebuffer_height` rows high.
    ///
    /// The plan computes rectangles with NDC +y at the top. A projection that flips y (as
    /// Vulkan renderers do, negating the projection's y row, so that NDC +y is the bottom)
    /// puts the same pixels at the mirrored rows: pass the plan's rectangles through this
    /// before `vkCmdSetScissor`. (With a negative viewport height instead, NDC +y is the top
    /// again and the rectangle is right as it is.)
    pub fn flip_rows(&self, framebuffer_height: u32) -> ScreenRect {
        let y = framebuffer_height.saturating_sub(self.y.saturating_add(self.height));
        ScreenRect { y, ..*self }
    }

    pub fn is_empty(&self) -> bool {
        self.width == 0 || self.height == 0
    }

    /// The overlap of two rectangles (empty if none).
    pub fn intersect(&self, other: &ScreenRect) -> ScreenRect {
        let (x0, y0) = (self.x.max(other.x), self.y.max(other.y));
        let x1 = (self.x + self.width).min(other.x + other.width);
        let y1 = (self.y + self.height).min(other.y + other.height);
        ScreenRect { x: x0, y: y0, width: x1.saturating_sub(x0), height: y1.saturating_sub(y0) }
    }

    /// The pixels whose centres may fall in NDC `[x0, x1] × [y0, y1]`, with a pixel of margin
    /// for sub-pixel snapping.
    fn from_ndc(camera: &Camera, (x0, x1): (f64, f64), (y0, y1): (f64, f64)) -> ScreenRect {
        let (w, h) = (f64::from(camera.width()), f64::from(camera.height()));
        let column = |x: f64| ((x + 1.0) * 0.5 * w).clamp(-1.0, w + 1.0);
        // Row 0 is the top: NDC y = 1.
        let row = |y: f64| ((1.0 - y) * 0.5 * h).clamp(-1.0, h + 1.0);
        let (c0, c1) = ((column(x0) - 1.0).floor().max(0.0), (column(x1) + 1.0).ceil().min(w));
        let (r0, r1) = ((row(y1) - 1.0).floor().max(0.0), (row(y0) + 1.0).ceil().min(h));
        if !(c0 < c1 && r0 < r1) {
            return ScreenRect::default();
        }
        ScreenRect { x: c0 as u32, y: r0 as u32, width: (c1 - c0) as u32, height: (r1 - r0) as u32 }
    }
}

#[cfg(feature = "raster")]
impl From<ScreenRect> for crate::verify::raster::Scissor {
    fn from(r: ScreenRect) -> crate::verify::raster::Scissor {
        crate::verify::raster::Scissor { x: r.x, y: r.y, width: r.width, height: r.height }
    }
}

/// A window-depth interval `[min, max]` within `[0, 1]`, for the depth-bounds test.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DepthInterval {
    pub min: f32,
    pub max: f32,
}

impl DepthInterval {
    /// The overlap, or `None` when the two do not overlap.
    pub fn intersect(&self, other: &DepthInterval) -> Option<DepthInterval> {
        let (min, max) = (self.min.max(other.min), self.max.min(other.max));
        (min <= max).then_some(DepthInterval { min, max })
    }
}

#[cfg(feature = "raster")]
impl From<DepthInterval> for crate::verify::raster::DepthBounds {
    fn from(d: DepthInterval) -> crate::verify::raster::DepthBounds {
        crate::verify::raster::DepthBounds { min: d.min, max: d.max }
    }
}

/// Eye-space depth (distance in front of the eye along the view axis) of a world point.
fn eye_depth(camera: &Camera, p: DVec4) -> f64 {
    -(camera.view().as_dmat4() * p).z
}

/// The window depth of eye depth `depth` (`f64::INFINITY` for points at infinity), if the
/// projection's depth depends on eye depth alone.
fn window_depth(camera: &Camera, depth: f64) -> Option<f64> {
    let p = camera.projection().as_dmat4();
    let (row2, row3) = (p.row(2), p.row(3));
    if row2.x != 0.0 || row2.y != 0.0 || row3.x != 0.0 || row3.y != 0.0 {
        return None;
    }
    let (z, w) =
        if depth.is_infinite() { (-row2.z, -row3.z) } else { (row2.w - row2.z * depth, row3.w - row3.z * depth) };
    if w == 0.0 {
        return None;
    }
    let ndc = z / w;
    Some(match camera.clip_depth() {
        ClipDepth::ZeroToOne => ndc,
        ClipDepth::NegOneToOne => (ndc + 1.0) * 0.5,
    })
}

/// The window-depth interval of eye depths `[near, far]` (`far` may be infinite), widened
/// against rounding and clamped to `[0, 1]`. `None` if the projection does not allow it.
pub fn depth_interval(camera: &Camera, near: f64, far: f64) -> Option<DepthInterval> {
    let near_plane = eye_depth_of_near_plane(camera)?;
    let (near, far) = (near.max(near_plane), far.max(near_plane));
    let (a, b) = (window_depth(camera, near)?, window_depth(camera, far)?);
    let (lo, hi) = (a.min(b), a.max(b));
    // The stored depth is an f32 interpolation: widen by far more than its rounding.
    let widen = |v: f64| 1e-5 * v.abs() + 1e-7;
    let (lo, hi) = ((lo - widen(lo)).clamp(0.0, 1.0), (hi + widen(hi)).clamp(0.0, 1.0));
    (lo.is_finite() && hi.is_finite()).then_some(DepthInterval { min: lo as f32, max: hi as f32 })
}

fn eye_depth_of_near_plane(camera: &Camera) -> Option<f64> {
    let inverse = camera.projection().as_dmat4().inverse();
    let p = inverse * DVec4::new(0.0, 0.0, camera.near_ndc(), 1.0);
    let d = -p.z / p.w;
    // An orthographic near plane may lie at or behind the view origin.
    (d.is_finite() && (camera.is_orthographic() || d > 0.0)).then_some(d)
}

/// The scissor rectangle and depth interval of a light's range sphere (Lengyel's tangent
/// planes for a perspective camera, the sphere's exact extents for an orthographic one).
/// `None` for the rectangle means the whole screen.
///
/// The view may scale and mirror: the sphere's image in eye space is then an ellipsoid, whose
/// depth extent is taken exactly and whose outline is bounded by the sphere of the view's
/// largest stretch.
pub fn sphere_bounds(camera: &Camera, center: DVec3, radius: f64) -> (Option<ScreenRect>, Option<DepthInterval>) {
    let view = camera.view().as_dmat4();
    let c = view * center.extend(1.0);
    let (cx, cy, depth) = (c.x, c.y, -c.z);
    // Eye depth is −(row 2 of the view)·p: over the sphere it varies by radius·|row 2|.
    let depth_radius = radius * view.row(2).truncate().length() * (1.0 + 1e-9);
    let depth_bounds = depth_interval(camera, depth - depth_radius, depth + depth_radius);
    if camera.is_orthographic() {
        // NDC x and y are affine in the world point: each varies by radius·|its row|.
        let vp = camera.view_projection();
        let extent = |row: DVec4| {
            let (mid, half) = (row.dot(center.extend(1.0)), radius * row.truncate().length() * (1.0 + 1e-9));
            (mid - half - 1e-4, mid + half + 1e-4)
        };
        let rect = ScreenRect::from_ndc(camera, extent(vp.row(0)), extent(vp.row(1)));
        return (Some(rect), depth_bounds);
    }
    // A sphere holding the ellipsoid, in eye space.
    let radius = radius * largest_singular_value(glam::DMat3::from_mat4(view));
    let near = eye_depth_of_near_plane(camera);
    let p = camera.projection().as_dmat4();
    // Lengyel needs a symmetric-enough perspective: x and y from eye x, y and depth only.
    let (row0, row1, row3) = (p.row(0), p.row(1), p.row(3));
    let perspective = row0.y == 0.0 && row1.x == 0.0 && row3.x == 0.0 && row3.y == 0.0 && row3.w == 0.0;
    let Some(near) = near.filter(|_| perspective && row3.z == -1.0) else {
        return (None, depth_bounds);
    };
    // The sphere reaches the eye plane's near side: its outline is unbounded on screen.
    if depth - radius <= near {
        return (None, depth_bounds);
    }
    // NDC of an eye-space lateral coordinate at a depth (w = depth, as row 3 is (0, 0, -1, 0)).
    let ndc = |(scale, row): (f64, DVec4), lateral: f64, d: f64| (scale * lateral - row.z * d + row.w) / d;
    let mut extents = [(0.0, 0.0); 2];
    for (axis, (lateral, row)) in [(cx, (row0.x, row0)), (cy, (row1.y, row1))].into_iter().enumerate() {
        // Tangent planes through the eye containing the other axis: in the (lateral, depth)
        // plane, lines through the origin tangent to the circle (lateral, depth), radius r.
        let (l, d, r) = (lateral, depth, radius);
        let length_sq = l * l + d * d;
        let disc = r * r * l * l - (length_sq) * (r * r - d * d);
        if disc <= 0.0 {
            return (None, depth_bounds);
        }
        // Tangent directions (n_l, n_d) with n_l·l + n_d·d = r, |n| = 1; the touching point
        // is centre − r·n.
        let root = disc.sqrt();
        let mut ndcs = [0.0; 2];
        for (k, sign) in [-1.0, 1.0].into_iter().enumerate() {
            let n_l = (r * l + sign * root) / length_sq;
            let n_d = (r - n_l * l) / d;
            let (tl, td) = (l - r * n_l, d - r * n_d);
            if td <= 0.0 {
                return (None, depth_bounds);
            }
            ndcs[k] = ndc(row, tl, td);
        }
        extents[axis] = (ndcs[0].min(ndcs[1]), ndcs[0].max(ndcs[1]));
    }
    // Pad for the tangent points' rounding: a hundredth of a pixel is ample.
    let pad = |(a, b): (f64, f64)| (a - 1e-4, b + 1e-4);
    (Some(ScreenRect::from_ndc(camera, pad(extents[0]), pad(extents[1]))), depth_bounds)
}

/// The scissor rectangle and depth interval of the hull of `points` and the points at
/// infinity along `directions` (world space). `None` for the rectangle means the whole screen
/// (the hull reaches behind the eye, where no finite rectangle holds it).
pub fn hull_bounds(
    camera: &Camera,
    points: &[DVec3],
    directions: &[DVec3],
) -> (Option<ScreenRect>, Option<DepthInterval>) {
    let vp = camera.view_projection();
    let (mut near, mut far) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut x, mut y) = ((f64::INFINITY, f64::NEG_INFINITY), (f64::INFINITY, f64::NEG_INFINITY));
    let mut all_in_front = true;
    for h in points.iter().map(|p| p.extend(1.0)).chain(directions.iter().map(|d| d.extend(0.0))) {
        let depth = eye_depth(camera, h);
        if h.w == 0.0 {
            // Along a direction depth grows without bound if it points away from the eye.
            if depth > 0.0 {
                far = f64::INFINITY;
            } else if depth < 0.0 {
                near = f64::NEG_INFINITY;
            }
        } else {
            near = near.min(depth);
            far = far.max(depth);
        }
        let clip = vp * h;
        // (An orthographic clip w is 1 for every point and 0 for every direction.) Every
        // point strictly in front of the eye plane: the hull projects inside the hull
        // of the projected points.
        let in_front = clip.w > 1e-9 * clip.truncate().abs().max_element().max(1e-300);
        if !in_front {
            all_in_front = false;
            continue;
        }
        let (px, py) = (clip.x / clip.w, clip.y / clip.w);
        x = (x.0.min(px), x.1.max(px));
        y = (y.0.min(py), y.1.max(py));
    }
    let depth_bounds = depth_interval(camera, near, far);
    let pad = |(a, b): (f64, f64)| (a - 1e-4 * (1.0 + a.abs()), b + 1e-4 * (1.0 + b.abs()));
    let rect = all_in_front.then(|| ScreenRect::from_ndc(camera, pad(x), pad(y)));
    (rect, depth_bounds)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn camera(projection: glam::Mat4, clip: ClipDepth) -> Camera {
        camera_scaled(projection, clip, Vec3::ONE)
    }

    fn camera_scaled(projection: glam::Mat4, clip: ClipDepth, scale: Vec3) -> Camera {
        let view = glam::camera::rh::view::look_at_mat4(Vec3::new(1.0, 2.0, 10.0), Vec3::ZERO, Vec3::Y);
        Camera::new(glam::Mat4::from_scale(scale) * view, projection, clip, 120, 80).unwrap()
    }

    /// Perspective cameras, orthographic ones with the near plane in front of, at and behind
    /// the eye, and views that scale and mirror.
    fn cameras() -> Vec<Camera> {
        use glam::camera::rh::proj::{directx, opengl};
        vec![
            camera(directx::perspective_infinite_reverse(1.0, 1.5, 0.1), ClipDepth::ZeroToOne),
            camera(directx::perspective(1.0, 1.5, 0.1, 100.0), ClipDepth::ZeroToOne),
            camera(opengl::perspective(1.0, 1.5, 0.1, 100.0), ClipDepth::NegOneToOne),
            camera(directx::orthographic(-9.0, 9.0, -6.0, 6.0, 0.5, 40.0), ClipDepth::ZeroToOne),
            camera(directx::orthographic(-9.0, 9.0, -6.0, 6.0, 0.0, 40.0), ClipDepth::ZeroToOne),
            camera(opengl::orthographic(-9.0, 9.0, -6.0, 6.0, -5.0, 40.0), ClipDepth::NegOneToOne),
            camera(directx::orthographic(-9.0, 9.0, -6.0, 6.0, 40.0, -5.0), ClipDepth::ZeroToOne),
            camera_scaled(directx::perspective(1.0, 1.5, 0.1, 100.0), ClipDepth::ZeroToOne, Vec3::splat(2.0)),
            camera_scaled(directx::perspective(1.0, 1.5, 0.1, 100.0), ClipDepth::ZeroToOne, Vec3::new(0.5, 2.0, 1.3)),
            camera_scaled(directx::perspective(1.0, 1.5, 0.1, 100.0), ClipDepth::ZeroToOne, Vec3::new(-1.0, 1.0, 1.0)),
            camera_scaled(
                directx::orthographic(-9.0, 9.0, -6.0, 6.0, 0.0, 40.0),
                ClipDepth::ZeroToOne,
                Vec3::new(0.5, 2.0, 1.3),
            ),
        ]
    }

    /// Projects a world point to (column, row from the top, window depth), `None` if clipped.
    fn window(camera: &Camera, p: DVec3) -> Option<(f64, f64, f64)> {
        let clip = camera.view_projection() * p.extend(1.0);
        if clip.w <= 0.0 {
            return None;
        }
        let ndc = clip.truncate() / clip.w;
        let depth = if camera.clip_depth() == ClipDepth::ZeroToOne { ndc.z } else { (ndc.z + 1.0) * 0.5 };
        // Clipped by the near or far plane.
        if !(0.0..=1.0).contains(&depth) {
            return None;
        }
        let (w, h) = (f64::from(camera.width()), f64::from(camera.height()));
        Some(((ndc.x + 1.0) * 0.5 * w, (1.0 - ndc.y) * 0.5 * h, depth))
    }

    /// Whether a projected point on screen is in the rectangle, and its depth in the interval.
    fn holds(camera: &Camera, rect: &ScreenRect, depth: &DepthInterval, (x, y, z): (f64, f64, f64)) -> bool {
        let (w, h) = (f64::from(camera.width()), f64::from(camera.height()));
        let on_screen = (0.0..=w).contains(&x) && (0.0..=h).contains(&y);
        let in_rect = (f64::from(rect.x)..=f64::from(rect.x + rect.width)).contains(&x)
            && (f64::from(rect.y)..=f64::from(rect.y + rect.height)).contains(&y);
        (!on_screen || in_rect) && f64::from(depth.min) <= z && z <= f64::from(depth.max)
    }

    #[test]
    fn sphere_bounds_hold_the_sphere_and_are_tight() {
        for camera in cameras() {
            let (w, h) = (camera.width(), camera.height());
            for (center, radius) in
                [(DVec3::ZERO, 1.0), (DVec3::new(3.0, -1.0, -4.0), 2.0), (DVec3::new(-2.0, 1.0, 4.0), 0.5)]
            {
                let (rect, depth) = sphere_bounds(&camera, center, radius);
                let (rect, depth) = (rect.expect("in front of the eye"), depth.unwrap());
                let mut extreme = (f64::INFINITY, f64::NEG_INFINITY);
                for i in 0..4000 {
                    let (u, v) = (i as f64 * 0.618_033_988_7 % 1.0, i as f64 * 0.754_877_666 % 1.0);
                    let (theta, z) = (u * std::f64::consts::TAU, 2.0 * v - 1.0);
                    let d = DVec3::new((1.0 - z * z).sqrt() * theta.cos(), (1.0 - z * z).sqrt() * theta.sin(), z);
                    let Some(p) = window(&camera, center + d * radius) else { continue };
                    assert!(holds(&camera, &rect, &depth, p), "{p:?} outside {rect:?} {depth:?}");
                    extreme = (extreme.0.min(p.0), extreme.1.max(p.0));
                }
                // Tight: within two pixels of the sampled outline (the margin is one), when
                // the view does not stretch a sphere into an ellipsoid.
                let linear = glam::DMat3::from_mat4(camera.view().as_dmat4());
                let lengths = [linear.x_axis, linear.y_axis, linear.z_axis].map(|c| c.length());
                if lengths.iter().any(|l| (l - lengths[0]).abs() > 1e-6) {
                    continue;
                }
                assert!(f64::from(rect.x) > extreme.0 - 3.0 || rect.x == 0, "{rect:?} {extreme:?}");
                assert!(f64::from(rect.x + rect.width) < extreme.1 + 3.0 || rect.x + rect.width == w, "{rect:?}");
                assert!(rect.width < w || rect.height < h, "{rect:?} is the whole screen");
            }
            // Around the eye: the whole screen (an orthographic camera has no eye).
            if !camera.is_orthographic() {
                assert_eq!(sphere_bounds(&camera, camera.eye(), 1.0).0, None);
            }
        }
    }

    #[test]
    fn hull_bounds_hold_the_hull() {
        for camera in cameras() {
            let points = [DVec3::new(-1.0, 0.0, 0.0), DVec3::new(1.0, 0.5, -1.0), DVec3::new(0.0, 1.0, 1.0)];
            // An orthographic camera sees a direction off its axis run off screen: no
            // rectangle holds it, so check its points alone.
            let mut directions = vec![DVec3::new(0.0, -1.0, -1.0)];
            if camera.is_orthographic() {
                assert_eq!(hull_bounds(&camera, &points, &directions).0, None);
                directions.clear();
            }
            let (rect, depth) = hull_bounds(&camera, &points, &directions);
            let (rect, depth) = (rect.unwrap(), depth.unwrap());
            for i in 0..200 {
                let t = i as f64 / 199.0;
                let p = points[0] * (1.0 - t) + points[1] * t;
                for s in [0.0, 0.5, 3.0, 40.0] {
                    let q = p + directions.first().copied().unwrap_or_default() * s;
                    if let Some(w) = window(&camera, q) {
                        assert!(holds(&camera, &rect, &depth, w), "{q:?} {w:?} outside {rect:?} {depth:?}");
                    }
                }
            }
            // A hull reaching behind the eye (for an orthographic camera, to infinity off the
            // view axis) has no rectangle.
            assert_eq!(hull_bounds(&camera, &points, &[DVec3::new(1.0, 2.0, 10.0)]).0, None);
        }
    }
}
