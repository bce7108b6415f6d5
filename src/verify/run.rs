//! One verification run (feature `truth`): a caster on a ground plane, one light, one camera; the stencil mask
//! against ray-traced truth.

use std::time::{Duration, Instant};

use glam::{DVec3, Vec3, Vec4};

use super::compare::{Figures, Method, PixelClass, ProjectionKind, View, compare, depth_pass, volume_pass};
use super::near_clip::NearClip;
use super::raster::{Framebuffer, RasterError};
use super::truth::{DepthRange, RayScene, TruthError, TruthImage, TruthParams, TruthSampler, shadow_truth};
use crate::caster::{Casting, CastingRule};
use crate::caster::{ShadowCaster, VolumeBuildError, VolumeOptions, VolumeScratch, VolumeStats};
use crate::light::Light;
use crate::mesh::{Bounds, Mesh};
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
    /// A point the run needs (the default light, the ground, the camera) does not fit f32:
    /// the scene is too large to verify.
    #[error("{what} does not fit f32: the scene is too large to verify")]
    OutOfRange { what: &'static str },
    /// The projection has no visible depth range, e.g. a finite far plane closer than the near
    /// plane, or a near plane that is not in front of the camera.
    #[error("the projection cannot exist: {0}")]
    InvalidProjection(String),
    /// No pixel sees the scene (the camera looks away, or everything is clipped), so nothing
    /// was checked.
    #[error("the view covers no pixel of the scene, so nothing was checked")]
    NothingCovered,
    /// The eye is inside a closed caster that casts by one side, where no shadow volume is
    /// right (see [`NearClip`]).
    #[error(
        "the camera's eye is inside caster {caster}, a closed mesh cast by one side, where no shadow volume is right: move the eye out of it, or cast it two-sided (--two-sided)"
    )]
    EyeInsideCaster { caster: usize },
    /// Every covered pixel sees through a part of a caster that the near plane clips away
    /// (see [`NearClip`]), so nothing was checked.
    #[error(
        "all {pixels} covered pixels look through a part of a caster that the near plane clips away, so nothing was checked: bring the near plane closer to the eye, move the eye off the caster, or cast it two-sided (--two-sided)"
    )]
    AllNearClipped { pixels: usize },
}

/// The spacing, in pixels, at which truth is sampled within 1 px of a candidate gross
/// mismatch: four times the rasterizer's sub-pixel step of 1/256 px.
pub const GROSS_SAMPLE_STEP: f32 = 1.0 / 64.0;

/// Sub-pixel refinement of gross candidates takes at most this many truth samples, or as many
/// as the image has pixels if that is more, so it costs at most about as much as the truth
/// image itself. Candidates near a boundary stop at the first sample that differs (coarse to
/// fine, a few dozen samples); only real gross pixels take all (2·64 + 1)² samples. Candidates
/// left over when the budget runs out are counted in
/// [`Figures::gross_upper_bound`](super::compare::Figures) and not in `gross`.
pub const MIN_REFINE_SAMPLES: usize = 1 << 20;

/// Candidates are refined in chunks of this many (in parallel with the `parallel` feature);
/// the budget is checked between chunks, so which are refined does not depend on threads.
const REFINE_CHUNK: usize = 256;

/// Per-stage wall times.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct VerifyTimings {
    pub depth_pass: Duration,
    pub volume_pass: Duration,
    pub truth: Duration,
    /// Sub-pixel refinement of the gross candidates.
    pub refine: Duration,
}

/// The outcome of one run.
#[derive(Debug)]
pub struct VerifyOutcome {
    pub figures: Figures,
    pub classes: Vec<PixelClass>,
    /// Proven gross pixels: candidates that sub-pixel refinement confirmed.
    pub gross: Vec<bool>,
    /// The final stencil buffer, row 0 at the top.
    pub stencil: Vec<u8>,
    /// The mask compared with truth: stencil ≠ 0, or the surface faces away from the light.
    pub mask: Vec<bool>,
    pub truth: TruthImage,
    /// Where the near plane cuts the caster (if it casts by one side): those pixels are left
    /// out of the figures (counted in [`Figures::near_clipped`]).
    pub near_clip: NearClip,
    pub volume: VolumeBuffers,
    pub stats: VolumeStats,
    pub timings: VerifyTimings,
}

/// A square ground quad at height `y`, facing up, `extent` wide about `center`.
///
/// # Errors
/// [`VerifyError::OutOfRange`] if a corner does not fit f32 (or an input is not finite).
pub fn ground_quad(center: Vec3, extent: f32, y: f32) -> Result<Mesh, VerifyError> {
    let (c, h) = (center.as_dvec3(), f64::from(extent) * 0.5);
    let p = |dx: f64, dz: f64| DVec3::new(c.x + dx * h, f64::from(y), c.z + dz * h).as_vec3();
    let corners = vec![p(-1.0, -1.0), p(-1.0, 1.0), p(1.0, 1.0), p(1.0, -1.0)];
    if !corners.iter().all(|v| v.is_finite()) {
        return Err(VerifyError::OutOfRange { what: "the ground quad" });
    }
    Mesh::new(corners, vec![[0, 1, 2], [0, 2, 3]]).map_err(|_| VerifyError::OutOfRange { what: "the ground quad" })
}

/// Half the diagonal of `bounds` (at least 1e-6), in f64 so that it cannot overflow.
pub fn bounds_radius(bounds: &Bounds) -> f64 {
    (bounds.max.as_dvec3() - bounds.min.as_dvec3()).length().max(2e-6) * 0.5
}

/// The default ground height: just under the mesh's lowest point (−∞ if that does not fit
/// f32, which [`ground_quad`] refuses).
pub fn default_ground_y(bounds: &Bounds) -> f32 {
    let size = (bounds.max.as_dvec3() - bounds.min.as_dvec3()).length().max(f64::from(f32::MIN_POSITIVE));
    (f64::from(bounds.min.y) - 1e-3 * size) as f32
}

/// A camera that frames `bounds` from above and to the side: (eye, target). The eye is not
/// finite if it does not fit f32 ([`verify_with`] refuses such a view).
pub fn default_camera(bounds: &Bounds) -> (Vec3, Vec3) {
    let offset = DVec3::new(0.9, 1.1, 1.6).normalize() * bounds_radius(bounds) * 3.2;
    ((bounds.center().as_dvec3() + offset).as_vec3(), bounds.center())
}

/// A point light above and beside `bounds`.
///
/// # Errors
/// [`VerifyError::OutOfRange`] if its position does not fit f32.
pub fn default_light(bounds: &Bounds) -> Result<Light, VerifyError> {
    let offset = DVec3::new(-0.6, 2.2, 0.4) * bounds_radius(bounds);
    Light::point((bounds.center().as_dvec3() + offset).as_vec3())
        .map_err(|_| VerifyError::OutOfRange { what: "the default light" })
}

/// Checks that `view` can be rendered: finite matrices, a near plane in front of the camera
/// (anywhere along the view axis for an orthographic projection) and a far plane beyond it
/// (or at infinity).
///
/// # Errors
/// [`VerifyError::OutOfRange`] for a non-finite matrix, [`VerifyError::InvalidProjection`]
/// for a projection with no visible depth range.
pub fn check_view(view: &View) -> Result<(), VerifyError> {
    if !view.view.is_finite() || !view.projection.is_finite() || !view.view_projection().is_finite() {
        return Err(VerifyError::OutOfRange { what: "the camera" });
    }
    let (near_z, far_z) = match view.kind {
        ProjectionKind::ReverseZ => (1.0, 0.0),
        ProjectionKind::GlInfinite => (-1.0, 1.0),
        ProjectionKind::DepthClamp | ProjectionKind::FiniteUnclamped => (0.0, 1.0),
    };
    // Eye-space points on the axis at both ends of the depth range, in f64.
    let inverse = view.projection.as_dmat4().inverse();
    let (near, far) =
        (inverse * glam::DVec4::new(0.0, 0.0, near_z, 1.0), inverse * glam::DVec4::new(0.0, 0.0, far_z, 1.0));
    let near_depth = -near.z / near.w;
    // An orthographic projection (last row (0, 0, 0, 1)) has no eye: its near plane may lie at
    // or behind the view origin.
    let orthographic = view.projection.row(3) == glam::Vec4::W;
    if !(near_depth.is_finite() && (orthographic || near_depth > 0.0)) {
        return Err(VerifyError::InvalidProjection(format!(
            "the near plane is at depth {near_depth}, not in front of the camera"
        )));
    }
    // A far point at or beyond infinity (w = 0, or w of the other sign) leaves depth unbounded.
    let far_depth = -far.z / far.w;
    if far.w != 0.0
        && far.w.signum() == near.w.signum()
        && far_depth.partial_cmp(&near_depth) != Some(std::cmp::Ordering::Greater)
    {
        return Err(VerifyError::InvalidProjection(format!(
            "the far plane (depth {far_depth}) is not beyond the near plane (depth {near_depth})"
        )));
    }
    Ok(())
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
    check_view(view)?;
    // Where the near plane cuts a caster cast by one side, no volume is right: found first, so
    // that a camera inside the caster is refused before any work.
    let mut near_clip = NearClip::new(view);
    if options.casting.resolve(caster.is_closed()) != CastingRule::TwoSided {
        near_clip.add_caster(0, caster.mesh().positions(), caster.mesh().triangles(), caster.is_closed());
    }
    if let Some(inside) = near_clip.casters().iter().find(|c| c.eye_inside) {
        return Err(VerifyError::EyeInsideCaster { caster: inside.caster });
    }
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
        // Inverted in f64, so the only error is the final rounding of each element.
        inverse_view_projection: view.view_projection().as_dmat4().inverse().as_mat4(),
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
    // Only pixels that see the caster itself (from inside, through the cut) can be wrong.
    let caster_triangles = caster.mesh().triangles().len();
    near_clip.keep_only(|i| truth.pixels()[i].triangle.is_some_and(|t| (t as usize) < caster_triangles));

    let stencil = fb.stencil().to_vec();
    let mut mask: Vec<bool> = stencil.iter().map(|&s| s != 0).collect();
    shadow_back_faces(&truth, &mut mask);
    let start = Instant::now();
    let excluded = (!near_clip.is_empty()).then(|| near_clip.pixels());
    let (figures, classes, gross) = figures_against_truth_excluding(&rays, &params, &truth, &mask, excluded)?;
    let refine_time = start.elapsed();
    Ok(VerifyOutcome {
        figures,
        classes,
        gross,
        stencil,
        mask,
        truth,
        near_clip,
        volume,
        stats,
        timings: VerifyTimings {
            depth_pass: depth_time,
            volume_pass: volume_time,
            truth: truth_time,
            refine: refine_time,
        },
    })
}

/// Marks shadowed every pixel of `mask` whose visible surface faces away from the light in
/// `truth` (its `back_facing_light`, decided by [`seen_side`](super::light_side::seen_side)):
/// one rule for every row that is compared with truth (volumes, planar shadows, shadow maps),
/// applied to the same pixels, so that no row gains or loses by the winding of a mesh.
pub fn shadow_back_faces(truth: &TruthImage, mask: &mut [bool]) {
    mask.iter_mut().zip(truth.pixels()).for_each(|(m, p)| *m |= p.back_facing_light);
}

/// Compares a shadow `mask` (row 0 at the top) with `truth`, rendered from `rays` with
/// `params`, and refines every gross candidate with [`refine_gross`]. A run that covers no pixel
/// checked nothing and is [`VerifyError::NothingCovered`].
pub fn figures_against_truth(
    rays: &RayScene,
    params: &TruthParams,
    truth: &TruthImage,
    mask: &[bool],
) -> Result<(Figures, Vec<PixelClass>, Vec<bool>), VerifyError> {
    figures_against_truth_excluding(rays, params, truth, mask, None)
}

/// [`figures_against_truth`] leaving the pixels flagged in `excluded` (one flag per pixel, such
/// as [`NearClip::pixels`]) out of the verdict: they count as uncovered, and the covered ones
/// among them go to [`Figures::near_clipped`]. A view whose every covered pixel is excluded is
/// [`VerifyError::NothingCovered`] as well.
pub fn figures_against_truth_excluding(
    rays: &RayScene,
    params: &TruthParams,
    truth: &TruthImage,
    mask: &[bool],
    excluded: Option<&[bool]>,
) -> Result<(Figures, Vec<PixelClass>, Vec<bool>), VerifyError> {
    let mut near_clipped = 0;
    let truth_mask: Vec<Option<bool>> = truth
        .pixels()
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let out = p.covered && excluded.is_some_and(|e| e.get(i).copied().unwrap_or(false));
            near_clipped += usize::from(out);
            (p.covered && !out).then_some(p.shadowed)
        })
        .collect();
    let (mut figures, classes, mut gross) = compare(params.width, params.height, mask, &truth_mask);
    figures.near_clipped = near_clipped;
    if figures.covered == 0 {
        return Err(if near_clipped > 0 {
            VerifyError::AllNearClipped { pixels: near_clipped }
        } else {
            VerifyError::NothingCovered
        });
    }
    refine_gross(&TruthSampler::new(rays, params)?, params.width as usize, &truth_mask, &mut gross, &mut figures);
    Ok((figures, classes, gross))
}

/// Pixel centres 1 px apart cannot see a truth boundary around a sliver narrower than a pixel.
/// Before a candidate counts as gross, its centre is re-decided by
/// [`TruthSampler::sample_exact`] (a candidate the truth image got wrong is counted in
/// `figures.truth_corrected` instead), and truth is sampled over the square within 1 px of it at
/// [`GROSS_SAMPLE_STEP`]; any sample that differs from the centre clears it. Every candidate
/// is refined while the budget ([`MIN_REFINE_SAMPLES`]) lasts; the rest stay unproven.
///
/// `gross` holds the candidates on entry (one flag per pixel of a `width`-wide image) and the
/// proven gross pixels on return; `figures.gross` and `figures.gross_upper_bound` are set.
/// [`verify_with`] calls it on the candidates of [`compare`].
pub fn refine_gross(
    sampler: &TruthSampler,
    width: usize,
    truth_mask: &[Option<bool>],
    gross: &mut [bool],
    figures: &mut Figures,
) {
    let candidates: Vec<usize> = (0..gross.len()).filter(|&i| gross[i]).collect();
    let offsets = refine_offsets();
    let budget = gross.len().max(MIN_REFINE_SAMPLES);
    // What one candidate turned out as, and the samples it took. Truth here is the exact
    // sampler's: the centre first (the truth image may be wrong there), then the square.
    let refine = |&i: &usize| -> (Refined, usize) {
        let (cx, cy) = ((i % width) as f32 + 0.5, (i / width) as f32 + 0.5);
        let truth_at = |fx: f32, fy: f32| {
            let p = sampler.sample_exact(fx, fy);
            p.covered.then_some(p.shadowed)
        };
        let centre = truth_at(cx, cy);
        if centre != truth_mask[i] {
            return (Refined::TruthCorrected, 1);
        }
        for (n, &(dx, dy)) in offsets.iter().enumerate() {
            if truth_at(cx + f32::from(dx) * GROSS_SAMPLE_STEP, cy + f32::from(dy) * GROSS_SAMPLE_STEP) != centre {
                return (Refined::NearBoundary, n + 2);
            }
        }
        (Refined::Gross, offsets.len() + 1)
    };
    let (mut spent, mut refined, mut proven, mut corrected) = (0, 0, 0, 0);
    for chunk in candidates.chunks(REFINE_CHUNK) {
        if spent >= budget {
            break;
        }
        #[cfg(feature = "parallel")]
        let results: Vec<(Refined, usize)> = {
            use rayon::prelude::*;
            chunk.par_iter().map(refine).collect()
        };
        #[cfg(not(feature = "parallel"))]
        let results: Vec<(Refined, usize)> = chunk.iter().map(refine).collect();
        for (&i, (outcome, samples)) in chunk.iter().zip(results) {
            spent += samples;
            gross[i] = outcome == Refined::Gross;
            proven += usize::from(outcome == Refined::Gross);
            corrected += usize::from(outcome == Refined::TruthCorrected);
        }
        refined += chunk.len();
    }
    // Unrefined candidates are not proven: they only raise the upper bound.
    for &i in &candidates[refined..] {
        gross[i] = false;
    }
    figures.gross = proven;
    figures.gross_upper_bound = proven + (candidates.len() - refined);
    figures.truth_corrected = corrected;
}

/// What [`refine_gross`] made of one candidate.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Refined {
    Gross,
    /// Truth differs within 1 px.
    NearBoundary,
    /// The exact truth at the centre agrees with the mask.
    TruthCorrected,
}

/// The sample offsets of [`refine_gross`], in units of [`GROSS_SAMPLE_STEP`] within ±1 px,
/// coarse to fine (1/2 px, then 1/4, ... then 1/64), nearest first within a level, so a boundary
/// crossing the square is found within a few dozen samples.
fn refine_offsets() -> Vec<(i8, i8)> {
    let steps = (1.0 / GROSS_SAMPLE_STEP) as i8;
    let level = |d: i8| if d == 0 { 8 } else { d.trailing_zeros() };
    let mut offsets: Vec<(i8, i8)> =
        (-steps..=steps).flat_map(|dy| (-steps..=steps).map(move |dx| (dx, dy))).filter(|&o| o != (0, 0)).collect();
    offsets.sort_by_key(|&(dx, dy)| {
        let (dx32, dy32) = (i32::from(dx), i32::from(dy));
        (std::cmp::Reverse(level(dx).min(level(dy))), dx32 * dx32 + dy32 * dy32, dy, dx)
    });
    offsets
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
    check_view(view)?;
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
