//! Homogeneous lights: a point light is (x, y, z, 1), a directional light is (-d, 0) for light
//! travelling along d.

use glam::{Vec3, Vec4};

/// A light is invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LightError {
    #[error("light {0:?} has a non-finite component")]
    NonFinite([f32; 4]),
    #[error("a directional light needs a non-zero direction")]
    ZeroDirection,
    #[error("homogeneous light w must be 1 (point) or 0 (directional), got {0}")]
    BadW(f32),
    #[error("light range must be finite and positive, got {0}")]
    BadRange(f32),
    #[error("only point lights can have a range")]
    RangeOnDirectional,
}

/// A light in homogeneous coordinates, optionally with a finite range (point lights only).
///
/// ```
/// use glam::{Vec3, Vec4};
/// use shadow_volume::Light;
///
/// let sun = Light::directional(Vec3::new(0.0, -1.0, 0.0))?; // shines straight down
/// assert_eq!(sun.homogeneous(), Vec4::new(0.0, 1.0, 0.0, 0.0));
/// let lamp = Light::point(Vec3::new(1.0, 3.0, 1.0))?.with_range(10.0)?;
/// assert_eq!(lamp.range(), Some(10.0));
/// # Ok::<(), shadow_volume::LightError>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    position: Vec4,
    range: Option<f32>,
}

impl Light {
    /// A point light at `position`.
    pub fn point(position: Vec3) -> Result<Light, LightError> {
        Light::from_homogeneous(position.extend(1.0))
    }

    /// A directional light travelling along `direction` (need not be normalized).
    pub fn directional(direction: Vec3) -> Result<Light, LightError> {
        // Adding +0.0 keeps -0.0 out of the stored light.
        Light::from_homogeneous((-direction + Vec3::ZERO).extend(0.0))
    }

    /// A light from its homogeneous form: w = 1 is a point, w = 0 a direction (towards the light).
    pub fn from_homogeneous(position: Vec4) -> Result<Light, LightError> {
        if !position.is_finite() {
            return Err(LightError::NonFinite(position.to_array()));
        }
        match position.w {
            1.0 => {}
            0.0 if position.truncate() == Vec3::ZERO => return Err(LightError::ZeroDirection),
            0.0 => {}
            w => return Err(LightError::BadW(w)),
        }
        Ok(Light { position, range: None })
    }

    /// The same light with a finite range: nothing beyond `range` of the light is lit by it.
    pub fn with_range(self, range: f32) -> Result<Light, LightError> {
        if self.is_directional() {
            return Err(LightError::RangeOnDirectional);
        }
        if !(range.is_finite() && range > 0.0) {
            return Err(LightError::BadRange(range));
        }
        Ok(Light { range: Some(range), ..self })
    }

    /// (x, y, z, 1) for a point light, (-d, 0) for a directional one.
    pub fn homogeneous(&self) -> Vec4 {
        self.position
    }

    pub fn is_directional(&self) -> bool {
        self.position.w == 0.0
    }

    pub fn range(&self) -> Option<f32> {
        self.range
    }

    /// Where `point` goes when extruded to infinity: (v - L, 0) for a point light, the single
    /// apex (d, 0) for a directional light. The result is always finite: where `v - L`
    /// overflows f32 (coordinates near ±3.4e38), it is computed in f64 and halved, which denotes
    /// the same point at infinity. This is the lecture's worked example:
    ///
    /// ```
    /// use glam::{Vec3, Vec4};
    /// use shadow_volume::Light;
    ///
    /// let light = Light::point(Vec3::new(1.0, 3.0, 1.0))?;
    /// assert_eq!(light.extrude(Vec3::new(-3.0, -1.0, 1.0)), Vec4::new(-4.0, -4.0, 0.0, 0.0));
    /// assert_eq!(light.extrude(Vec3::new(2.0, -2.0, 1.0)), Vec4::new(1.0, -5.0, 0.0, 0.0));
    /// # Ok::<(), shadow_volume::LightError>(())
    /// ```
    #[inline]
    pub fn extrude(&self, point: Vec3) -> Vec4 {
        // One formula for both kinds, the same one a GPU extrusion shader uses. Adding +0.0
        // turns -0.0 into 0.0, so equal inputs give bit-identical outputs in every layout.
        let far = point * self.position.w - self.position.truncate() + Vec3::ZERO;
        if far.is_finite() { far.extend(0.0) } else { self.extrude_halved(point) }
    }

    /// `(v - L) / 2` in f64: each coordinate of `v - L` is below 2 × f32::MAX in magnitude, so
    /// the half rounds to a finite f32, and scaling a w = 0 point keeps the point it denotes.
    #[cold]
    fn extrude_halved(&self, point: Vec3) -> Vec4 {
        let far = (point.as_dvec3() * self.position.w as f64 - self.position.truncate().as_dvec3()) * 0.5;
        (far.as_vec3() + Vec3::ZERO).extend(0.0)
    }
}
