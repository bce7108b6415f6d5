//! z-pass or z-fail per instance and light.
//!
//! z-pass counts a volume's crossings from the near plane to the visible surface, so it is
//! right for a volume exactly when no point of the near-plane rectangle lies inside it. A
//! near-plane point `q` inside the volume has its segment to the light crossing a casting face
//! of the caster; so if the caster is separated from the hull of the near rectangle and the
//! light (the rectangle swept towards a directional light), no such `q` exists. With depth
//! clamp nothing is clipped at the near plane, so the eye joins the rectangle.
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
    /// The near rectangle's corners (and the eye, with depth clamp).
    points: [DVec3; 6],
    count: usize,
    /// The point light, or the direction towards a directional light.
    light: DVec4,
    /// Candidate separating axes: the hull's face normals.
    axes: [DVec3; 6],
    axis_count: usize,
    scale: f64,
}

impl NearClipHull {
    /// The hull for `camera` and the homogeneous world light `light`.
    pub fn new(camera: &Camera, light: DVec4) -> NearClipHull {
        let corners = camera.near_corners();
        let mut points = [DVec3::ZERO; 6];
        points[..4].copy_from_slice(&corners);
        let mut count = 4;
        if camera.depth_clamp() {
            points[4] = camera.eye();
            count = 5;
        }
        if light.w != 0.0 {
            points[count] = light.truncate();
            count += 1;
        }
        let to_light = |p: DVec3| if light.w == 0.0 { light.truncate() } else { light.truncate() - p };
        let mut axes = [DVec3::ZERO; 6];
        axes[0] = (corners[1] - corners[0]).cross(corners[3] - corners[0]);
        for i in 0..4 {
            let (a, b) = (corners[i], corners[(i + 1) % 4]);
            axes[1 + i] = (b - a).cross(to_light(a));
        }
        let centre = corners.iter().sum::<DVec3>() / 4.0;
        axes[5] = to_light(centre);
        let scale = points[..count].iter().map(|p| p.abs().max_element()).fold(1.0, f64::max);
        NearClipHull { points, count, light, axes, axis_count: 6, scale }
    }

    /// The hull's extent along `axis`: `(min, max)`, infinite where it reaches infinity.
    fn extent(&self, axis: DVec3) -> (f64, f64) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in &self.points[..self.count] {
            let d = axis.dot(*p);
            lo = lo.min(d);
            hi = hi.max(d);
        }
        if self.light.w == 0.0 {
            let toward = axis.dot(self.light.truncate());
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
