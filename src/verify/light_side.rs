//! The one rule by which every verification row (ray-traced truth, the stencil volumes, planar
//! shadows, shadow maps) decides that a visible surface faces away from the light.
//!
//! A surface is seen from one side: the side the view ray arrives from. It is **back-facing the
//! light** when the light is not strictly on that side of the triangle's plane, whatever the
//! triangle's winding, and it is then unlit with no occlusion test. An open mesh seen from
//! inside, or a mesh wound inwards, is therefore judged exactly like a closed, outward-wound
//! one.
//!
//! ```
//! use glam::{Vec3, Vec4};
//! use shadow_volume::verify::light_side::seen_side;
//!
//! // A floor wound to face down (-y), seen from above, under a light above it.
//! let floor = [Vec3::ZERO, Vec3::X, Vec3::Z];
//! let side = seen_side(floor, Vec3::NEG_Y, Vec4::new(0.0, 5.0, 0.0, 1.0));
//! assert_eq!(side.normal, Vec3::Y); // turned to the camera
//! assert!(!side.back_facing_light); // the light is on the seen side
//! // The same floor seen from below is back-facing that light.
//! assert!(seen_side(floor, Vec3::Y, Vec4::new(0.0, 5.0, 0.0, 1.0)).back_facing_light);
//! ```

use glam::{Vec3, Vec4};

/// The side of a triangle a view ray sees, and whether the light reaches that side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeenSide {
    /// The unit geometric normal turned to the side the view ray comes from (the reversed view
    /// direction for a degenerate triangle).
    pub normal: Vec3,
    /// The light is not strictly on the seen side of the triangle's plane (grazing light
    /// included), so the point is unlit whatever occlusion says.
    pub back_facing_light: bool,
}

/// [`SeenSide`] of `triangle` for a view ray travelling along `view_direction` (any length) and
/// the homogeneous `light` (point (x, y, z, 1), directional (−d, 0)).
///
/// For a point light the side is decided exactly (the sign of orient3d of the triangle and the
/// light), so a light a rounding away from the plane never lands on the wrong side; for a
/// directional one by `normal · L.xyz > 0`.
pub fn seen_side(triangle: [Vec3; 3], view_direction: Vec3, light: Vec4) -> SeenSide {
    let [a, b, c] = triangle;
    let n = (b.as_dvec3() - a.as_dvec3()).cross(c.as_dvec3() - a.as_dvec3()).normalize_or_zero().as_vec3();
    let mut normal = if n != Vec3::ZERO && n.is_finite() { n } else { -view_direction.normalize_or_zero() };
    let seen_from_behind = normal.dot(view_direction) > 0.0;
    if seen_from_behind {
        normal = -normal;
    }
    let light_side = if light.w == 0.0 {
        normal.dot(light.truncate()) > 0.0
    } else {
        let position = if light.w == 1.0 { light.truncate() } else { light.truncate() / light.w };
        // orient3d is positive when the light lies behind the counter-clockwise triangle.
        let behind = orient(a, b, c, position);
        if seen_from_behind { behind > 0.0 } else { behind < 0.0 }
    };
    SeenSide { normal, back_facing_light: !light_side }
}

/// robust's orient3d: positive when `d` lies below the plane of the counter-clockwise `a b c`
/// (behind it), negative above, zero exactly on it.
pub(crate) fn orient(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> f64 {
    let coord = |p: Vec3| robust::Coord3D { x: p.x, y: p.y, z: p.z };
    robust::orient3d(coord(a), coord(b), coord(c), coord(d))
}
