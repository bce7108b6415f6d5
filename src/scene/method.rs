//! z-pass or z-fail per instance and light.
//!
//! z-pass counts a volume's crossings from the near plane to the visible surface, so it is
//! right for a volume exactly when no point of the near-plane rectangle lies inside it. A
//! near-plane point `q` inside the volume has its segment to the light crossing a casting face
//! of the caster; so if the caster is separated from the hull of the near rectangle and the
//! light (the rectangle swept towards a directional light), no such `q` exists. With depth
//! clamp nothing is clipped at the near plane, so the eye joins the rectangle (for an
//! orthographic camera, which has no eye, the rectangle swept backwards to infinity).
//!
//! Separation is proven along candidate axes (a separating axis proves it; failing to find one
//! proves nothing): first for the instance's bounds, then, if undecided, triangle by triangle.
//! Anything undecided is z-fail, which is right wherever the camera is.

use glam::{DVec3, DVec4};

use super::{Camera, Instance};
use crate::caster::ShadowCaster;
use crate::volume::Caps;

/// Relative slack of a separation, against f32 rounding in the draw.
const SLACK: f64 = 1e-5;
/// Above this many triangles an undecided instance is simply z-fail.
pub const MAX_EXACT_TRIANGLES: usize = 1 << 14;

/// The near-clip hull of a camera and a light: where a point of a volume can make z-pass wrong.
#[derive(Clone, Copy, Debug)]
pub struct NearClipHull {
    /// The near rectangle's corners (and the eye, for a perspective camera with depth clamp),
    /// and a point light.
    points: [DVec3; 6],
    count: usize,
    /// Directions the hull reaches infinity along: towards a directional light, and backwards
    /// from the near plane for an orthographic camera with depth clamp.
    directions: [DVec3; 2],
    direction_count: usize,
    /// Candidate separating axes: the hull's face normals.
    axes: [DVec3; 10],
    axis_count: usize,
    scale: f64,
}

impl NearClipHull {
    /// The hull for `camera` and the homogeneous world light `light`.
    ///
    /// With depth clamp nothing is clipped at the near plane: a perspective camera's view
    /// rays start at the eye, an orthographic camera's at infinity behind the near rectangle
    /// (the rectangle swept backwards).
    pub fn new(camera: &Camera, light: DVec4) -> NearClipHull {
        let corners = camera.near_corners();
        let mut points = [DVec3::ZERO; 6];
        points[..4].copy_from_slice(&corners);
        let mut count = 4;
        let mut directions = [DVec3::ZERO; 2];
        let mut direction_count = 0;
        let backwards = (camera.depth_clamp() && camera.is_orthographic()).then(|| -camera.view_direction());
        if let Some(back) = backwards {
            directions[direction_count] = back;
            direction_count += 1;
        } else if camera.depth_clamp() {
            points[count] = camera.eye();
            count += 1;
        }
        if light.w != 0.0 {
            points[count] = light.truncate();
            count += 1;
        } else {
            directions[direction_count] = light.truncate();
            direction_count += 1;
        }
        let to_light = |p: DVec3| if light.w == 0.0 { light.truncate() } else { light.truncate() - p };
        let mut axes = [DVec3::ZERO; 10];
        axes[0] = (corners[1] - corners[0]).cross(corners[3] - corners[0]);
        for i in 0..4 {
            let (a, b) = (corners[i], corners[(i + 1) % 4]);
            axes[1 + i] = (b - a).cross(to_light(a));
        }
        let centre = corners.iter().sum::<DVec3>() / 4.0;
        axes[5] = to_light(centre);
        let mut axis_count = 6;
        if let Some(back) = backwards {
            // The swept rectangle's sides.
            for i in 0..4 {
                axes[axis_count] = (corners[(i + 1) % 4] - corners[i]).cross(back);
                axis_count += 1;
            }
        }
        let scale = points[..count].iter().map(|p| p.abs().max_element()).fold(1.0, f64::max);
        NearClipHull { points, count, directions, direction_count, axes, axis_count, scale }
    }

    /// The hull's extent along `axis`: `(min, max)`, infinite where it reaches infinity.
    fn extent(&self, axis: DVec3) -> (f64, f64) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in &self.points[..self.count] {
            let d = axis.dot(*p);
            lo = lo.min(d);
            hi = hi.max(d);
        }
        for direction in &self.directions[..self.direction_count] {
            let toward = axis.dot(*direction);
            if toward > 0.0 {
                hi = f64::INFINITY;
            } else if toward < 0.0 {
                lo = f64::NEG_INFINITY;
            }
        }
        (lo, hi)
    }

    /// Whether some candidate axis (the hull's, and `extra`) separates the hull from the
    /// convex hull of `points` (with slack).
    pub fn separated(&self, points: &[DVec3], extra: &[DVec3]) -> bool {
        let scale = points.iter().map(|p| p.abs().max_element()).fold(self.scale, f64::max);
        self.axes[..self.axis_count].iter().chain(extra).any(|&axis| {
            let length = axis.length();
            if !(length > 0.0 && length.is_finite()) {
                return false;
            }
            let axis = axis / length;
            let (lo, hi) = self.extent(axis);
            let (plo, phi) = points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                let d = axis.dot(*p);
                (lo.min(d), hi.max(d))
            });
            let slack = SLACK * scale;
            hi + slack < plo || phi + slack < lo
        })
    }
}

/// Which way the plan decided, and how.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Decision {
    /// The bounds are clear of the near-clip hull.
    ZPassByBounds,
    /// Every triangle is clear of it.
    ZPassByTriangles,
    /// Something may touch it (or the test was not tried).
    ZFail,
}

impl Decision {
    pub fn caps(self) -> Caps {
        if self == Decision::ZFail { Caps::ZFail } else { Caps::ZPass }
    }
}

/// Decides z-pass or z-fail for one instance of `caster`.
pub(crate) fn decide(hull: &NearClipHull, instance: &Instance, caster: &ShadowCaster) -> Decision {
    let linear = instance.inverse.matrix3.transpose();
    // The instance box's face normals in world space (rows of the inverse).
    let box_axes = [linear.x_axis, linear.y_axis, linear.z_axis];
    if hull.separated(&instance.corners, &box_axes) {
        return Decision::ZPassByBounds;
    }
    let mesh = caster.mesh();
    if mesh.triangles().len() > MAX_EXACT_TRIANGLES {
        return Decision::ZFail;
    }
    let transform = instance.world;
    let positions = mesh.positions();
    let all_clear = mesh.triangles().iter().all(|t| {
        let v = t.map(|i| transform.transform_point3(positions[i as usize].as_dvec3()));
        let normal = (v[1] - v[0]).cross(v[2] - v[0]);
        hull.separated(&v, &[normal])
    });
    if all_clear { Decision::ZPassByTriangles } else { Decision::ZFail }
}

/// Largest angle (radians) between an orthographic camera's view direction and a directional
/// light's that still counts as looking along its volumes: their sides then leave the view
/// ray so far away that depth precision is gone.
const PARALLEL_ANGLE: f64 = 1e-3;

/// Whether, for an orthographic camera, a view ray may end at infinity inside the instance's
/// volume for `light` (the view direction lies in the volume's cone of directions at
/// infinity). Its far cap is then at the projection's centre, where no rasterizer draws it,
/// so z-fail cannot be right there. Conservative: false only when provably not.
pub(crate) fn view_may_end_in_volume(camera: &Camera, light: DVec4, instance: &Instance) -> bool {
    if !camera.is_orthographic() {
        return false;
    }
    let view = camera.view_direction();
    if light.w == 0.0 {
        // The volume's only direction at infinity is the light's travel.
        let travel = -light.truncate().normalize();
        return view.dot(travel) >= PARALLEL_ANGLE.cos();
    }
    // Directions at infinity of the volume are those from the light through the caster: the
    // ray from the light along the view direction must meet the instance's bounds.
    let origin = light.truncate();
    let (min, max) = (instance.bounds.min.as_dvec3(), instance.bounds.max.as_dvec3());
    let slack = SLACK * (1.0 + origin.abs().max_element() + min.abs().max_element().max(max.abs().max_element()));
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for axis in 0..3 {
        let (o, d, lo, hi) = (origin[axis], view[axis], min[axis] - slack, max[axis] + slack);
        if d == 0.0 {
            if o < lo || o > hi {
                return false;
            }
            continue;
        }
        let (a, b) = ((lo - o) / d, (hi - o) / d);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    t0 <= t1
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    use crate::scene::ClipDepth;

    /// An orthographic camera 10 above the ground looking down, znear = 0.
    fn top_down(depth_clamp: bool) -> Camera {
        let view = glam::camera::rh::view::look_at_mat4(Vec3::new(0.0, 10.0, 0.0), Vec3::ZERO, Vec3::NEG_Z);
        let projection = glam::camera::rh::proj::directx::orthographic(-4.0, 4.0, -3.0, 3.0, 0.0, 50.0);
        Camera::new(view, projection, ClipDepth::ZeroToOne, 64, 48).unwrap().with_depth_clamp(depth_clamp)
    }

    #[test]
    fn orthographic_near_hull_is_the_near_rectangle_or_its_backward_sweep() {
        // A sun low in the sky, travelling +x: the hull reaches towards it (−x).
        let sun = DVec4::new(-1.0, 0.2, 0.0, 0.0);
        let (plain, clamped) = (NearClipHull::new(&top_down(false), sun), NearClipHull::new(&top_down(true), sun));
        // Far behind the camera (above it), within the rectangle's columns.
        let behind = [DVec3::new(0.5, 1000.0, 0.5), DVec3::new(-0.5, 1001.0, -0.5), DVec3::new(0.0, 1000.5, 0.3)];
        assert!(plain.separated(&behind, &[]), "without depth clamp nothing behind the near plane is drawn");
        assert!(!clamped.separated(&behind, &[]), "with depth clamp view rays start at infinity behind");
        // Below the ground, under the rectangle: clear of both.
        let below = [DVec3::new(0.5, -5.0, 0.5), DVec3::new(-0.5, -6.0, -0.5), DVec3::new(0.0, -5.5, 0.3)];
        assert!(plain.separated(&below, &[]) && clamped.separated(&below, &[]));
        // The near rectangle is at the eye (znear = 0), not at the far plane.
        assert!(top_down(false).near_corners().iter().all(|c| (c.y - 10.0).abs() < 1e-9));
    }
}
