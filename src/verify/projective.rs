//! Projective texturing: the matrix that takes a point in a camera's eye space to the texture
//! coordinates of a projector (a shadow map's light) in one multiplication.
//!
//! Conventions: light projections use clip depth `0..1` (the `directx` matrices of
//! `glam::camera`, as the rasterizer's `raster::ClipControl::ZeroToOne`),
//! so the bias maps x and y from `-1..1` to `0..1` and leaves depth alone. Texture `t` grows
//! upwards, as GL's does: texel row `floor(t · size)` counted from the bottom is image row
//! `size - 1 - floor(t · size)`.

use glam::{Mat4, Vec4};

/// The bias matrix: `s = (x + w) / 2`, `t = (y + w) / 2`, depth and `w` unchanged.
///
/// ```
/// use glam::Vec4;
/// use shadow_volume::verify::projective::texture_bias;
///
/// assert_eq!(texture_bias() * Vec4::new(-1.0, 1.0, 0.25, 1.0), Vec4::new(0.0, 1.0, 0.25, 1.0));
/// ```
pub fn texture_bias() -> Mat4 {
    Mat4::from_cols(
        Vec4::new(0.5, 0.0, 0.0, 0.0),
        Vec4::new(0.0, 0.5, 0.0, 0.0),
        Vec4::new(0.0, 0.0, 1.0, 0.0),
        Vec4::new(0.5, 0.5, 0.0, 1.0),
    )
}

/// The lecture's projective texture matrix, `bias · light projection · light view · eye view⁻¹`:
/// an eye-space point `(x, y, z, 1)` becomes `(s·q, t·q, depth·q, q)`, so after dividing by `q`
/// it gives the point's texture coordinates in the light's map and its depth from the light.
///
/// ```
/// use glam::{Vec3, Vec4};
/// use glam::camera::rh::{proj::directx::perspective_infinite_reverse, view::look_at_mat4};
/// use shadow_volume::verify::projective::{projective_texture_matrix, texture_bias};
///
/// let eye_view = look_at_mat4(Vec3::new(0.0, 2.0, 5.0), Vec3::ZERO, Vec3::Y);
/// let light_view = look_at_mat4(Vec3::new(0.0, 6.0, 0.0), Vec3::ZERO, Vec3::Z);
/// let light_projection = perspective_infinite_reverse(1.0, 1.0, 0.5);
/// let texture = projective_texture_matrix(light_projection, light_view, eye_view);
///
/// // The point under the light, given in eye space, lands in the middle of the map.
/// let eye_point = eye_view * Vec4::new(0.0, 0.0, 0.0, 1.0);
/// let coords = texture * eye_point;
/// let (s, t) = (coords.x / coords.w, coords.y / coords.w);
/// assert!((s - 0.5).abs() < 1e-6 && (t - 0.5).abs() < 1e-6);
/// // The same as going back to the world first and projecting from there.
/// let direct = texture_bias() * light_projection * light_view * Vec4::new(0.0, 0.0, 0.0, 1.0);
/// assert!((coords / coords.w - direct / direct.w).abs().max_element() < 1e-6);
/// ```
pub fn projective_texture_matrix(light_projection: Mat4, light_view: Mat4, eye_view: Mat4) -> Mat4 {
    texture_bias() * light_projection * light_view * eye_view.inverse()
}
