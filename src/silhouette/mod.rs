//! Stage 4, silhouette: edges whose casting faces do not cancel, with their multiplicity.
//!
//! The volume is the sum of the prisms that the casting faces sweep away from the light. Each
//! casting face contributes ±1 to each of its edges, by the direction in which it traverses the
//! edge and the orientation its prism needs; interior contributions cancel and what remains is
//! the silhouette. A record with multiplicity `m` yields `|m|` side quads, oriented by its sign.
//!
//! Casting faces (see [`CastingRule`]):
//! - [`CastingRule::BackFaces`] (Doom 3): faces turned away from the light, each sweeping a prism
//!   that starts on the unlit surface, so caps never lie on lit surface and cannot make acne
//!   there. On a closed mesh it stays right with the light inside the mesh.
//! - [`CastingRule::LitFaces`]: faces turned towards the light. The same silhouette on a closed
//!   mesh; the near cap lies on the lit surface. Wrong for a light inside a closed mesh, where
//!   no face is lit and so nothing casts.
//! - [`CastingRule::TwoSided`]: every face casts, flipped as needed. A point is then in shadow
//!   exactly when its segment to the light crosses any triangle, on any mesh, open or not
//!   (GPU Gems 3, chapter 11).
//!
//! Under every rule, a face whose plane holds the light ([`Facing::InPlane`]) casts nothing: its
//! prism is flat. That keeps the light off every silhouette edge and every cap, so no vertex at
//! the light is extruded (see [`crate::facing`] for the proof).

pub(crate) mod clusters;

use crate::facing::Facing;

/// The casting rule a volume is built with: which faces sweep prisms away from the light.
///
/// This is the resolved rule, as [`ShadowCaster`](crate::caster::ShadowCaster) used it and a
/// `.svol` file stores it; the request in
/// [`VolumeOptions`](crate::caster::VolumeOptions) is [`Casting`](crate::caster::Casting), which
/// may also say "decide by the mesh".
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum CastingRule {
    /// Faces turned away from the light (requires a closed mesh).
    #[default]
    BackFaces,
    /// Faces turned towards the light (requires a closed mesh; wrong for a light inside it).
    LitFaces,
    /// Every face, for open, non-manifold or inconsistently wound meshes.
    TwoSided,
}

impl CastingRule {
    /// The prism orientation of a face: +1 swept as a back face, −1 as a lit face, 0 if it does
    /// not cast (in-plane faces never do). Edge contributions are this sign for the face's own
    /// traversal direction.
    #[inline]
    pub(crate) fn sign(self, facing: Facing) -> i32 {
        match (self, facing) {
            (CastingRule::BackFaces | CastingRule::TwoSided, Facing::Back) => 1,
            (CastingRule::LitFaces | CastingRule::TwoSided, Facing::Lit) => -1,
            _ => 0,
        }
    }
}

/// A silhouette edge: `multiplicity > 0` gives that many quads `(v0, v1, v1', v0')`, a negative
/// one gives `|m|` quads the other way round.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SilhouetteEdge {
    pub v: [u32; 2],
    pub multiplicity: i32,
}
