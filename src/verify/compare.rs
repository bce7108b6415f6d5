//! The verification passes (feature `raster`): a depth pre-pass of the scene, the volume pass (z-pass or z-fail
//! with two-sided stencil in one pass), and error figures of the shadow mask against truth.

use glam::{Mat4, Vec3, Vec4};

use super::raster::{
    ClipControl, CompareFunc, DrawStats, Framebuffer, RasterError, RasterState, StencilFace, StencilOp,
    rasterize_homogeneous, rasterize_indexed,
};
use crate::volume::{HVertex, VolumeBuffers};

/// How the far plane is kept from clipping far caps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ProjectionKind {
    /// Infinite reverse-Z (depth 0..1, far points at depth exactly 0), depth func GREATER.
    #[default]
    ReverseZ,
    /// Classic OpenGL infinite projection (depth −1..1) nudged by ε so that points at infinity
    /// land just inside the far plane (Everitt and Kilgard).
    GlInfinite,
    /// A finite far plane with depth clamp: far caps are clamped instead of clipped.
    DepthClamp,
    /// A finite far plane and nothing else: far caps are clipped and z-fail leaks. Only for
    /// showing the lecture's far-plane problem.
    FiniteUnclamped,
}

/// The sub-pixel precision of verification draws ([`View::depth_state`], [`volume_state`]).
/// Snapping tilts each triangle's depth plane by up to half a snap step over its size; at
/// GL's usual 8 bits that swapped a receiver lit at a grazing angle (n·L ≈ 1e-3, triangles
/// about 1.5 px) with the volume side leaving it along a silhouette edge: whole pixels lit
/// inside a shadow. 12 bits shrink the tilt 16-fold while coverage and depth still come from
/// the same snapped vertices, so closed volumes still cancel exactly.
pub const VERIFY_SUBPIXEL_BITS: u32 = 12;

/// The ε of [`ProjectionKind::GlInfinite`].
pub const GL_INFINITE_EPSILON: f32 = 1.0 / (1 << 20) as f32;

/// Stencil counting method.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Method {
    /// Front faces increment, back faces decrement on depth pass (camera outside volumes).
    ZPass,
    /// Back faces increment, front faces decrement on depth fail (Carmack's reverse).
    #[default]
    ZFail,
}

/// A camera and projection, with the raster state that goes with the projection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub view: Mat4,
    pub projection: Mat4,
    pub kind: ProjectionKind,
    pub width: u32,
    pub height: u32,
}

impl View {
    /// A right-handed look-at camera with vertical field of view `fov_y` (radians).
    #[allow(clippy::too_many_arguments)]
    pub fn look_at(
        eye: Vec3,
        target: Vec3,
        up: Vec3,
        fov_y: f32,
        near: f32,
        far: f32,
        kind: ProjectionKind,
        width: u32,
        height: u32,
    ) -> View {
        let aspect = width as f32 / height.max(1) as f32;
        let projection = match kind {
            ProjectionKind::ReverseZ => {
                glam::camera::rh::proj::directx::perspective_infinite_reverse(fov_y, aspect, near)
            }
            ProjectionKind::GlInfinite => {
                let f = 1.0 / (fov_y * 0.5).tan();
                let e = GL_INFINITE_EPSILON;
                Mat4::from_cols(
                    Vec4::new(f / aspect, 0.0, 0.0, 0.0),
                    Vec4::new(0.0, f, 0.0, 0.0),
                    Vec4::new(0.0, 0.0, e - 1.0, -1.0),
                    Vec4::new(0.0, 0.0, (e - 2.0) * near, 0.0),
                )
            }
            ProjectionKind::DepthClamp | ProjectionKind::FiniteUnclamped => {
                glam::camera::rh::proj::directx::perspective(fov_y, aspect, near, far)
            }
        };
        // In f64: the f32 look-at squares the view vector, which overflows past about 1e19.
        let view = glam::dcamera::rh::view::look_at_mat4(eye.as_dvec3(), target.as_dvec3(), up.as_dvec3()).as_mat4();
        View { view, projection, kind, width, height }
    }

    pub fn view_projection(&self) -> Mat4 {
        self.projection * self.view
    }

    /// The camera position in world space.
    pub fn eye(&self) -> Vec3 {
        self.view.inverse().transform_point3(Vec3::ZERO)
    }

    /// The four corners of the near-plane rectangle in world space, in order around it
    /// (bottom-left, bottom-right, top-right, top-left in NDC).
    pub fn near_corners(&self) -> [Vec3; 4] {
        // The NDC depth of the near plane: 1 for reverse-Z, −1 for the GL range, else 0.
        let z = match self.kind {
            ProjectionKind::ReverseZ => 1.0,
            ProjectionKind::GlInfinite => -1.0,
            ProjectionKind::DepthClamp | ProjectionKind::FiniteUnclamped => 0.0,
        };
        let inverse = self.view_projection().inverse();
        [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(x, y)| {
            let h = inverse * Vec4::new(x, y, z, 1.0);
            h.truncate() / h.w
        })
    }

    pub fn clip_control(&self) -> ClipControl {
        if self.kind == ProjectionKind::GlInfinite { ClipControl::NegOneToOne } else { ClipControl::ZeroToOne }
    }

    /// The depth buffer's clear value: the far end of the depth range.
    pub fn clear_depth(&self) -> f32 {
        if self.kind == ProjectionKind::ReverseZ { 0.0 } else { 1.0 }
    }

    /// Depth state shared by both passes, at [`VERIFY_SUBPIXEL_BITS`].
    pub fn depth_state(&self) -> RasterState {
        RasterState {
            subpixel_bits: VERIFY_SUBPIXEL_BITS,
            depth_test: true,
            depth_func: if self.kind == ProjectionKind::ReverseZ { CompareFunc::Greater } else { CompareFunc::Less },
            depth_clamp: self.kind == ProjectionKind::DepthClamp,
            clip_control: self.clip_control(),
            ..RasterState::default()
        }
    }
}

/// Clears depth and stencil and draws the scene's depth.
pub fn depth_pass(
    fb: &mut Framebuffer,
    view: &View,
    positions: &[Vec3],
    indices: &[u32],
) -> Result<DrawStats, RasterError> {
    fb.clear_depth(view.clear_depth());
    fb.clear_stencil(0);
    let vp = view.view_projection();
    let clip: Vec<Vec4> = positions.iter().map(|p| vp * p.extend(1.0)).collect();
    rasterize_indexed(fb, &view.depth_state(), &clip, indices)
}

/// The stencil state of the volume pass: two-sided, one pass, wrapping.
pub fn volume_state(view: &View, method: Method) -> RasterState {
    let face = |dppass, dpfail| StencilFace {
        func: CompareFunc::Always,
        sfail: StencilOp::Keep,
        dpfail,
        dppass,
        ..StencilFace::default()
    };
    let (front, back) = match method {
        Method::ZPass => (face(StencilOp::IncrWrap, StencilOp::Keep), face(StencilOp::DecrWrap, StencilOp::Keep)),
        Method::ZFail => (face(StencilOp::Keep, StencilOp::DecrWrap), face(StencilOp::Keep, StencilOp::IncrWrap)),
    };
    RasterState {
        depth_write: false,
        stencil_test: true,
        stencil_front: front,
        stencil_back: back,
        ..view.depth_state()
    }
}

/// Draws a volume into the stencil (after [`depth_pass`]): the sides for z-pass, everything
/// for z-fail.
pub fn volume_pass(
    fb: &mut Framebuffer,
    view: &View,
    volume: &VolumeBuffers,
    method: Method,
) -> Result<DrawStats, RasterError> {
    let ranges = volume.ranges();
    let range = if method == Method::ZPass { ranges.zpass() } else { ranges.zfail() };
    draw_volume(fb, view, volume.vertices(), &volume.indices()[range], method)
}

/// Draws volume triangles given as homogeneous vertices and indices.
pub fn draw_volume(
    fb: &mut Framebuffer,
    view: &View,
    vertices: &[HVertex],
    indices: &[u32],
    method: Method,
) -> Result<DrawStats, RasterError> {
    rasterize_homogeneous(fb, &volume_state(view, method), view.view_projection(), vertices, indices)
}

/// Mismatch counts between a shadow mask and the truth, over covered pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Figures {
    pub covered: usize,
    pub truth_shadowed: usize,
    pub shadowed: usize,
    /// Shadowed in the mask, lit in truth.
    pub false_shadow: usize,
    /// Lit in the mask, shadowed in truth.
    pub leak: usize,
    /// Mismatches more than 1 px from any truth boundary (of shadow or coverage): no pixel
    /// centre of the 3×3 neighbourhood differs, and (in [`crate::verify::run`]) neither does
    /// truth sampled every 1/64 px within 1 px. [`compare`] alone applies the first test only.
    pub gross: usize,
    /// `gross` plus the candidates that were not refined by sub-pixel sampling (its budget ran
    /// out): the true gross count lies in `gross..=gross_upper_bound`. Equal to `gross` when
    /// every candidate was refined; [`compare`] sets both to its candidate count.
    pub gross_upper_bound: usize,
    /// Candidates that the truth image got wrong: at the pixel centre the exact segment test
    /// (see [`TruthSampler::exact_occlusion`](super::truth::TruthSampler::exact_occlusion))
    /// agrees with the mask, where the offset rule of the truth image did not (a grazing light
    /// skimming a sliver of the mesh thinner than the offset). Neither gross nor counted in
    /// `gross_upper_bound`; still counted in `false_shadow` or `leak`. Set by
    /// [`crate::verify::run`] only.
    pub truth_corrected: usize,
    /// Covered pixels left out of the verdict (not in `covered` or any count above) because the
    /// view ray may pass through a part of a one-sided caster that the near plane clips away,
    /// or start inside one, where no volume is right: see
    /// [`NearClip`](crate::verify::near_clip::NearClip). Set by [`crate::verify::run`] and the scene
    /// check only.
    pub near_clipped: usize,
}

impl Figures {
    pub fn false_shadow_percent(&self) -> f64 {
        100.0 * self.false_shadow as f64 / self.covered.max(1) as f64
    }
    pub fn leak_percent(&self) -> f64 {
        100.0 * self.leak as f64 / self.covered.max(1) as f64
    }
}

/// What each pixel turned out as.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelClass {
    Empty,
    Agree,
    FalseShadow,
    Leak,
}

/// Compares `mask` (shadowed per pixel) with truth, both `width × height`, row 0 at the top.
/// `truth` gives `None` for uncovered pixels and `Some(shadowed)` for covered ones.
pub fn compare(
    width: u32,
    height: u32,
    mask: &[bool],
    truth: &[Option<bool>],
) -> (Figures, Vec<PixelClass>, Vec<bool>) {
    let (w, h) = (width as usize, height as usize);
    let mut figures = Figures::default();
    let mut classes = vec![PixelClass::Empty; w * h];
    let mut gross = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let Some(truth_shadowed) = truth[i] else { continue };
            figures.covered += 1;
            figures.truth_shadowed += truth_shadowed as usize;
            figures.shadowed += mask[i] as usize;
            classes[i] = match (mask[i], truth_shadowed) {
                (true, false) => PixelClass::FalseShadow,
                (false, true) => PixelClass::Leak,
                _ => PixelClass::Agree,
            };
            if classes[i] == PixelClass::Agree {
                continue;
            }
            *if mask[i] { &mut figures.false_shadow } else { &mut figures.leak } += 1;
            // Gross: the whole 3×3 neighbourhood has this pixel's truth, so no boundary is near.
            let near_boundary = (y.saturating_sub(1)..(y + 2).min(h))
                .any(|ny| (x.saturating_sub(1)..(x + 2).min(w)).any(|nx| truth[ny * w + nx] != truth[i]));
            if !near_boundary && x > 0 && y > 0 && x + 1 < w && y + 1 < h {
                gross[i] = true;
                figures.gross += 1;
            }
        }
    }
    figures.gross_upper_bound = figures.gross;
    (figures, classes, gross)
}
