//! Planar tricks from the lecture that need no volume: the mirror matrix of a stencil-masked
//! planar reflection, and the projection matrix of a planar projected ("flattened") shadow.
//!
//! A plane is a `Vec4` `(a, b, c, d)`: the points `p` with `a·x + b·y + c·z + d = 0`, i.e.
//! `plane · (p, 1) = 0`. Its normal need not be unit length for [`planar_shadow_matrix`];
//! [`reflection_matrix`] normalizes it.

use glam::{Mat4, Vec3, Vec4};

#[cfg(feature = "raster")]
use super::compare::{View, depth_pass};
#[cfg(feature = "raster")]
use super::raster::{CompareFunc, Framebuffer, RasterError, RasterState, StencilFace, StencilOp, rasterize_indexed};

/// The stencil value of a visible receiver pixel in [`planar_shadow_view`]; a shadowed one is
/// one more.
#[cfg(feature = "raster")]
const RECEIVER: u8 = 1;

/// The matrix that projects points from a homogeneous `light` onto `plane` (flattened shadow).
///
/// With `P` the plane and `L` the light (point `(x, y, z, 1)` or directional `(-d, 0)`) this
/// is `M = (P·L)·I − L·Pᵀ`: for any point `a`, `M·a = (P·L)·a − (P·a)·L` is a combination of
/// `a` and `L` (so on the line from the light through `a`) with `P·(M·a) = 0` (so on the
/// plane). For the plane y = 0 (`P = (0, 1, 0, 0)`) and a point light it is the lecture's
///
/// ```text
/// | ly -lx  0  0 |
/// |  0   0  0  0 |
/// |  0 -lz ly  0 |
/// |  0  -1  0 ly |
/// ```
///
/// The sign is chosen so that `P·L` counts as positive whichever way the plane is oriented:
/// then points strictly between the light and its plane side project with `w > 0`, so they
/// survive clipping (a point on the far side of the light gets `w < 0` and is clipped, which
/// is right: it casts no shadow on the plane). When the light lies on the plane (or a
/// directional light runs parallel to it) `P·L = 0` and the matrix is degenerate: no planar
/// shadow exists.
///
/// ```
/// use glam::{Vec3, Vec4};
/// use shadow_volume::verify::planar::planar_shadow_matrix;
///
/// let m = planar_shadow_matrix(Vec4::new(0.0, 1.0, 0.0, 0.0), Vec4::new(0.0, 4.0, 0.0, 1.0));
/// // A point halfway down from the light lands twice as far out on the floor.
/// let s = m * Vec4::new(1.0, 2.0, 0.0, 1.0);
/// assert_eq!(s.truncate() / s.w, Vec3::new(2.0, 0.0, 0.0));
/// ```
pub fn planar_shadow_matrix(plane: Vec4, light: Vec4) -> Mat4 {
    let dot = plane.dot(light);
    let (plane, dot) = if dot < 0.0 { (-plane, -dot) } else { (plane, dot) };
    // Column j of L·Pᵀ is L scaled by P[j].
    let outer = Mat4::from_cols(light * plane.x, light * plane.y, light * plane.z, light * plane.w);
    Mat4::from_diagonal(Vec4::splat(dot)) - outer
}

/// The reflection (mirror) matrix across `plane`: `p ↦ p − 2 (n·p + d) n` with the normal
/// normalized. Its determinant is −1, so it reverses triangle winding: draw a mirrored mesh
/// with its triangles rewound (or with the front-face convention swapped), or back-face culling
/// removes the wrong faces. A plane with a zero or non-finite normal gives `None`.
///
/// ```
/// use glam::{Vec3, Vec4};
/// use shadow_volume::verify::planar::reflection_matrix;
///
/// let r = reflection_matrix(Vec4::new(0.0, 2.0, 0.0, -2.0)).unwrap(); // the plane y = 1
/// assert_eq!(r.transform_point3(Vec3::new(3.0, 4.0, 5.0)), Vec3::new(3.0, -2.0, 5.0));
/// assert_eq!(r.determinant(), -1.0);
/// ```
pub fn reflection_matrix(plane: Vec4) -> Option<Mat4> {
    let length = plane.truncate().length();
    if !(length > 0.0 && length.is_finite() && plane.w.is_finite()) {
        return None;
    }
    let (n, d) = (plane.truncate() / length, plane.w / length);
    let column = |axis: Vec3| (axis - 2.0 * n.dot(axis) * n).extend(0.0);
    Some(Mat4::from_cols(column(Vec3::X), column(Vec3::Y), column(Vec3::Z), (-2.0 * d * n).extend(1.0)))
}

/// The triangles of a mesh with their winding reversed, for drawing it through a matrix of
/// negative determinant such as [`reflection_matrix`].
pub fn rewound(triangles: &[[u32; 3]]) -> Vec<[u32; 3]> {
    triangles.iter().map(|&[a, b, c]| [a, c, b]).collect()
}

/// The mesh whose flattened shadow is drawn, and the planar receiver that takes it.
#[cfg(feature = "raster")]
#[cfg_attr(docsrs, doc(cfg(feature = "raster")))]
#[derive(Clone, Copy, Debug)]
pub struct PlanarScene<'a> {
    pub caster_positions: &'a [Vec3],
    /// Three vertex indices per caster triangle.
    pub caster_indices: &'a [u32],
    /// The receiver: triangles lying in `plane`, drawn after the caster.
    pub receiver_positions: &'a [Vec3],
    pub receiver_indices: &'a [u32],
    pub plane: Vec4,
}

/// A planar projected shadow, the lecture's way, through the rasterizer: the caster's depth,
/// then the receiver with depth test, setting stencil 1 where it is visible; then the caster
/// flattened by [`planar_shadow_matrix`] with depth test off and stencil `EQUAL 1`, `INCR` on
/// pass, so each receiver pixel takes the shadow at most once (no double blending) and none
/// falls off the receiver. `out` gets one flag per pixel, row 0 at the top: shadowed receiver
/// pixels.
///
/// Only the receiver is shadowed: the caster's shadow on itself (or on anything but the plane)
/// is outside what planar shadows can do, and counts as lit.
#[cfg(feature = "raster")]
#[cfg_attr(docsrs, doc(cfg(feature = "raster")))]
pub fn planar_shadow_view(
    fb: &mut Framebuffer,
    view: &View,
    scene: &PlanarScene,
    light: Vec4,
    out: &mut Vec<bool>,
) -> Result<(), RasterError> {
    depth_pass(fb, view, scene.caster_positions, scene.caster_indices)?;
    let vp = view.view_projection();
    let clip = |positions: &[Vec3], model: Mat4| -> Vec<Vec4> {
        let m = vp * model;
        positions.iter().map(|p| m * p.extend(1.0)).collect()
    };
    let both = |face: StencilFace, state: RasterState| RasterState {
        stencil_test: true,
        stencil_front: face,
        stencil_back: face,
        ..state
    };
    let mark = StencilFace { reference: RECEIVER, dppass: StencilOp::Replace, ..StencilFace::default() };
    let receiver = clip(scene.receiver_positions, Mat4::IDENTITY);
    rasterize_indexed(fb, &both(mark, view.depth_state()), &receiver, scene.receiver_indices)?;

    let once = StencilFace {
        func: CompareFunc::Equal,
        reference: RECEIVER,
        dppass: StencilOp::Incr,
        ..StencilFace::default()
    };
    let flat = RasterState { depth_test: false, depth_write: false, ..view.depth_state() };
    let flattened = clip(scene.caster_positions, planar_shadow_matrix(scene.plane, light));
    rasterize_indexed(fb, &both(once, flat), &flattened, scene.caster_indices)?;
    out.clear();
    out.extend(fb.stencil().iter().map(|&s| s == RECEIVER + 1));
    Ok(())
}
