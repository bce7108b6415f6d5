//! One verification run: a caster on a ground plane, one light, one camera; the stencil mask
//! against ray-traced truth.

use std::time::{Duration, Instant};

use glam::{Vec3, Vec4};

use super::compare::{Figures, Method, PixelClass, View, compare, depth_pass, volume_pass};
use super::raster::{Framebuffer, RasterError};
use super::truth::{DepthRange, RayScene, TruthError, TruthImage, TruthParams, shade_sample, shadow_truth};
use crate::caster::{ShadowCaster, VolumeBuildError, VolumeOptions, VolumeScratch, VolumeStats};
use crate::light::Light;
use crate::mesh::{Bounds, Mesh};
use crate::silhouette::Casting;
use crate::volume::{Caps, VolumeBuffers};

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VerifyError {
    #[error(transparent)]
    Volume(#[from] VolumeBuildError),
    #[error(transparent)]
    Raster(#[from] RasterError),
    #[error(transparent)]
    Truth(#[from] TruthError),
}

/// The spacing, in pixels, at which truth is sampled within 1 px of a candidate gross
/// mismatch: four times the rasterizer's sub-pixel step of 1/256 px.
pub const GROSS_SAMPLE_STEP: f32 = 1.0 / 64.0;

/// At most this many gross candidates are refined by sub-pixel truth sampling; with more, the
/// reported gross count is an upper bound.
pub const MAX_REFINED_CANDIDATES: usize = 16;

/// Per-stage wall times.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct VerifyTimings {
    pub depth_pass: Duration,
    pub volume_pass: Duration,
    pub truth: Duration,
}

/// The outcome of one run.
#[derive(Debug)]
pub struct VerifyOutcome {
    pub figures: Figures,
    pub classes: Vec<PixelClass>,
    pub gross: Vec<bool>,
    /// The final stencil buffer, row 0 at the top.
    pub stencil: Vec<u8>,
    /// The mask compared with truth: stencil ≠ 0, or the surface faces away from the light.
    pub mask: Vec<bool>,
    pub truth: TruthImage,
    pub volume: VolumeBuffers,
    pub stats: VolumeStats,
    pub timings: VerifyTimings,
}

/// A square ground quad at height `y`, facing up, `extent` wide about `center`.
pub fn ground_quad(center: Vec3, extent: f32, y: f32) -> Mesh {
    let h = extent * 0.5;
    let p = |dx: f32, dz: f32| Vec3::new(center.x + dx * h, y, center.z + dz * h);
    Mesh::new(vec![p(-1.0, -1.0), p(-1.0, 1.0), p(1.0, 1.0), p(1.0, -1.0)], vec![[0, 1, 2], [0, 2, 3]])
        .expect("a finite quad is a valid mesh")
}

/// The default ground height: just under the mesh's lowest point.
pub fn default_ground_y(bounds: &Bounds) -> f32 {
    bounds.min.y - 1e-3 * bounds.size().length().max(f32::MIN_POSITIVE)
}

/// A camera that frames `bounds` from above and to the side: (eye, target).
pub fn default_camera(bounds: &Bounds) -> (Vec3, Vec3) {
    let radius = (bounds.size().length() * 0.5).max(1e-6);
    (bounds.center() + Vec3::new(0.9, 1.1, 1.6).normalize() * radius * 3.2, bounds.center())
}

/// A point light above and beside `bounds`.
pub fn default_light(bounds: &Bounds) -> Light {
    let radius = (bounds.size().length() * 0.5).max(1e-6);
    Light::point(bounds.center() + Vec3::new(-0.6, 2.2, 0.4) * radius).expect("finite")
}

/// Renders the caster (on the ground, if any) into depth, draws its volume into the stencil,
/// ray-traces the truth, and compares. The volume has infinite extrusion; see [`verify_with`]
/// for other options.
pub fn verify(
    caster: &ShadowCaster,
    ground: Option<&Mesh>,
    light: &Light,
    view: &View,
    method: Method,
    casting: Casting,
) -> Result<VerifyOutcome, VerifyError> {
    verify_with(caster, ground, light, view, method, &VolumeOptions { casting, ..Default::default() })
}

/// The caster and the ground (if any) as one mesh, the caster's triangles first.
pub fn scene_mesh(caster: &ShadowCaster, ground: Option<&Mesh>) -> Mesh {
    match ground {
        Some(g) => Mesh::merge(&[caster.mesh().clone(), g.clone()]).expect("two valid meshes merge"),
        None => caster.mesh().clone(),
    }
}

/// [`verify`] with every volume option (casting, extrusion, silhouette method). `options.caps`
/// is ignored: the caps always follow `method` (sides only for z-pass, both caps for z-fail).
///
/// The truth does not model light ranges: with [`Extrusion::ToRange`](crate::volume::Extrusion)
/// keep the visible scene within `FINITE_REACH × range` of the light, where the finite volume
/// is complete.
pub fn verify_with(
    caster: &ShadowCaster,
    ground: Option<&Mesh>,
    light: &Light,
    view: &View,
    method: Method,
    options: &VolumeOptions,
) -> Result<VerifyOutcome, VerifyError> {
    let scene = scene_mesh(caster, ground);
    let indices: Vec<u32> = scene.triangles().iter().flatten().copied().collect();
    let mut fb = Framebuffer::new(view.width, view.height)?;

    let start = Instant::now();
    depth_pass(&mut fb, view, scene.positions(), &indices)?;
    let depth_time = start.elapsed();

    let caps = if method == Method::ZPass { Caps::ZPass } else { Caps::ZFail };
    let mut volume = VolumeBuffers::new();
    let stats = caster.build(light, &VolumeOptions { caps, ..*options }, &mut VolumeScratch::new(), &mut volume)?;
    let start = Instant::now();
    volume_pass(&mut fb, view, &volume, method)?;
    let volume_time = start.elapsed();

    let start = Instant::now();
    let rays = RayScene::new(scene.positions(), scene.triangles())?;
    let params = TruthParams {
        inverse_view_projection: view.view_projection().inverse(),
        depth_range: if view.clip_control() == super::raster::ClipControl::NegOneToOne {
            DepthRange::NegOneToOne
        } else {
            DepthRange::ZeroToOne
        },
        width: view.width,
        height: view.height,
        light: light.homogeneous(),
    };
    let truth = shadow_truth(&rays, &params)?;
    let truth_time = start.elapsed();

    let stencil = fb.stencil().to_vec();
    let pixels = truth.pixels();
    let mask: Vec<bool> = stencil.iter().zip(pixels).map(|(&s, p)| s != 0 || p.back_facing_light).collect();
    let (figures, classes, gross) = figures_against_truth(&rays, &params, &truth, &mask);
    Ok(VerifyOutcome {
        figures,
        classes,
        gross,
        stencil,
        mask,
        truth,
        volume,
        stats,
        timings: VerifyTimings { depth_pass: depth_time, volume_pass: volume_time, truth: truth_time },
    })
}

/// Compares a shadow `mask` (row 0 at the top) with `truth`, rendered from `rays` with
/// `params`. A candidate gross mismatch is refined by sampling truth within 1 px of it at
/// [`GROSS_SAMPLE_STEP`] (for up to [`MAX_REFINED_CANDIDATES`] candidates; with more, the gross
/// count is an upper bound).
pub fn figures_against_truth(
    rays: &RayScene,
    params: &TruthParams,
    truth: &TruthImage,
    mask: &[bool],
) -> (Figures, Vec<PixelClass>, Vec<bool>) {
    let pixels = truth.pixels();
    let truth_mask: Vec<Option<bool>> = pixels.iter().map(|p| p.covered.then_some(p.shadowed)).collect();
    let (mut figures, classes, mut gross) = compare(params.width, params.height, mask, &truth_mask);
    // Pixel centres 1 px apart cannot see a truth boundary around a sliver narrower than a
    // pixel. Before calling a candidate gross, sample truth over the square within 1 px of it
    // at GROSS_SAMPLE_STEP. Only a handful of candidates are refined: a run with more is
    // failing anyway, and its count is then an upper bound.
    let w = params.width as usize;
    let steps = (1.0 / GROSS_SAMPLE_STEP) as i32;
    let refine = figures.gross <= MAX_REFINED_CANDIDATES;
    for (i, is_gross) in gross.iter_mut().enumerate().filter(|(_, g)| **g && refine) {
        let (cx, cy) = ((i % w) as f32 + 0.5, (i / w) as f32 + 0.5);
        let center = truth_mask[i];
        let near_boundary = (-steps..=steps).any(|dy| {
            (-steps..=steps).any(|dx| {
                let p =
                    shade_sample(rays, params, cx + dx as f32 * GROSS_SAMPLE_STEP, cy + dy as f32 * GROSS_SAMPLE_STEP);
                p.covered.then_some(p.shadowed) != center
            })
        });
        if near_boundary {
            *is_gross = false;
            figures.gross -= 1;
        }
    }
    (figures, classes, gross)
}

/// Picks the counting method for a camera, conservatively: z-pass only when no point of the
/// near-plane rectangle can lie inside any shadow volume of `caster`, z-fail otherwise.
///
/// The rule (z-pass needs every near-plane point outside every volume, because it counts
/// crossings from the near plane on):
/// 1. The eye and the four near-plane corners must each see the light unoccluded, ray-traced
///    in `scene` (the whole scene, receivers included, so it errs towards z-fail).
/// 2. The near-clip volume, the convex hull of the near rectangle and a point light (or the
///    rectangle swept towards a directional light), must touch no caster triangle. A triangle
///    counts as clear only if its three vertices lie strictly outside one face plane of that
///    hull (the frustum-culling test, which can only err towards "touching"). Any point in a
///    volume has its segment to the light crossing a casting face, so with no triangle in the
///    hull no near-plane point is in a volume, for every casting rule and extrusion.
///
/// Step 1 is implied by step 2 for the corners; it is kept as a cheap, independent check.
/// Degenerate hulls (a light on the near plane, a directional light parallel to it) give
/// z-fail. Light ranges are ignored, which is conservative.
pub fn auto_method(caster: &Mesh, scene: &RayScene, light: &Light, view: &View) -> Method {
    let l = light.homogeneous();
    let corners = view.near_corners();
    let sees_light = |p: Vec3| {
        if !p.is_finite() {
            return false;
        }
        if l.w == 0.0 {
            !scene.occluded(p, l.truncate(), 0.0, f32::INFINITY)
        } else {
            !scene.occluded(p, l.truncate() - p, 0.0, 1.0)
        }
    };
    if !std::iter::once(view.eye()).chain(corners).all(sees_light) {
        return Method::ZFail;
    }
    match near_clip_planes(&corners, l) {
        Some(planes)
            if !caster.triangles().iter().any(|t| touches(&planes, t.map(|i| caster.positions()[i as usize]))) =>
        {
            Method::ZPass
        }
        _ => Method::ZFail,
    }
}

/// [`auto_method`] for the scene [`verify`] would render.
pub fn choose_method(
    caster: &ShadowCaster,
    ground: Option<&Mesh>,
    light: &Light,
    view: &View,
) -> Result<Method, VerifyError> {
    let scene = scene_mesh(caster, ground);
    let rays = RayScene::new(scene.positions(), scene.triangles())?;
    Ok(auto_method(caster.mesh(), &rays, light, view))
}

/// Outward face planes `(n, q)` (point `p` is outside when `n · (p − q) > 0`) of the near-clip
/// volume, or `None` when it is degenerate.
fn near_clip_planes(corners: &[Vec3; 4], light: Vec4) -> Option<Vec<(Vec3, Vec3)>> {
    if !corners.iter().all(|c| c.is_finite()) {
        return None;
    }
    let centre = corners.iter().sum::<Vec3>() / 4.0;
    let size = (corners[2] - corners[0]).length();
    let to_light = |p: Vec3| if light.w == 0.0 { light.truncate().normalize_or_zero() } else { light.truncate() - p };
    // A point strictly inside the hull, to orient the planes.
    let inside = if light.w == 0.0 { centre + to_light(centre) * size } else { (centre + light.truncate()) * 0.5 };
    let mut planes = Vec::with_capacity(5);
    let mut push = |n: Vec3, q: Vec3| {
        let n = n.normalize_or_zero();
        let side = n.dot(inside - q);
        // The inside point must be clearly off every face, else the hull is flat.
        let clear = side.abs() > 1e-6 * size.max(f32::MIN_POSITIVE);
        if n == Vec3::ZERO || !clear {
            return false;
        }
        planes.push((if side > 0.0 { -n } else { n }, q));
        true
    };
    let mut ok = push((corners[1] - corners[0]).cross(corners[3] - corners[0]), corners[0]);
    for i in 0..4 {
        let (a, b) = (corners[i], corners[(i + 1) % 4]);
        ok &= push((b - a).cross(to_light(a)), a);
    }
    ok.then_some(planes)
}

/// Whether a triangle may touch the hull: false only if one plane has it wholly outside.
fn touches(planes: &[(Vec3, Vec3)], triangle: [Vec3; 3]) -> bool {
    !planes.iter().any(|&(n, q)| {
        let margin = 1e-6 * (q.abs().max_element() + 1.0);
        triangle.iter().all(|&v| n.dot(v - q) > margin)
    })
}
