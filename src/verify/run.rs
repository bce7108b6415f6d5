//! One verification run: a caster on a ground plane, one light, one camera; the stencil mask
//! against ray-traced truth.

use std::time::{Duration, Instant};

use glam::{Vec3, Vec4};

use super::compare::{Figures, Method, PixelClass, View, compare, depth_pass, volume_pass};
use super::raster::{Framebuffer, RasterError};
use super::truth::{DepthRange, RayScene, TruthError, TruthImage, TruthParams, shadow_truth};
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
/// ray-traces the truth, and compares.
pub fn verify(
    caster: &ShadowCaster,
    ground: Option<&Mesh>,
    light: &Light,
    view: &View,
    method: Method,
    casting: Casting,
) -> Result<VerifyOutcome, VerifyError> {
    let scene = match ground {
        Some(g) => Mesh::merge(&[caster.mesh().clone(), g.clone()]).expect("two valid meshes merge"),
        None => caster.mesh().clone(),
    };
    let indices: Vec<u32> = scene.triangles().iter().flatten().copied().collect();
    let mut fb = Framebuffer::new(view.width, view.height)?;

    let start = Instant::now();
    depth_pass(&mut fb, view, scene.positions(), &indices)?;
    let depth_time = start.elapsed();

    let caps = if method == Method::ZPass { Caps::ZPass } else { Caps::ZFail };
    let mut volume = VolumeBuffers::new();
    let stats = caster.build(
        light,
        &VolumeOptions { casting, caps, ..Default::default() },
        &mut VolumeScratch::new(),
        &mut volume,
    )?;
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
    let truth_mask: Vec<Option<bool>> = pixels.iter().map(|p| p.covered.then_some(p.shadowed)).collect();
    let (figures, classes, gross) = compare(view.width, view.height, &mask, &truth_mask);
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

/// A light's homogeneous position, for reports.
pub fn light_array(light: &Light) -> [f32; 4] {
    let l: Vec4 = light.homogeneous();
    l.to_array()
}
