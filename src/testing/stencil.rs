//! The stencil against ray-traced truth.

use crate::caster::Casting;
use crate::caster::ShadowCaster;
use crate::light::Light;
use crate::verify::compare::{Figures, Method, View};
use crate::verify::run::{default_ground_y, ground_quad, verify};

use super::VolumeDefect;

/// Draws the caster's volume for `light` on a ground just under it with the crate's stencil
/// rasterizer, and fails if any pixel differs from ray-traced truth more than 1 px from every
/// truth boundary (a gross mismatch). Returns the figures.
///
/// The ground receives but casts no volume, so it is left out when the light is not above
/// it (truth would have it shadow the caster).
pub fn check_stencil(
    caster: &ShadowCaster,
    light: &Light,
    view: &View,
    method: Method,
    casting: Casting,
) -> Result<Figures, VolumeDefect> {
    let bounds = caster.mesh().bounds();
    let extent = bounds.size().max_element().max(f32::MIN_POSITIVE) * 60.0;
    let ground_y = default_ground_y(&bounds);
    let l = light.homogeneous();
    let above = if light.is_directional() { l.y > 0.0 } else { l.y > ground_y };
    let ground = above.then(|| ground_quad(bounds.center(), extent, ground_y)).transpose()?;
    let figures = verify(caster, ground.as_ref(), light, view, method, casting)?.figures;
    if figures.gross > 0 {
        return Err(VolumeDefect::Gross { figures });
    }
    Ok(figures)
}
