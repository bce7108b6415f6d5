//! Instance transforms: validation, inverse, mirroring, and how much object space stretches.

use glam::{Affine3A, DAffine3, DMat3, DVec3};

use super::SceneError;
use crate::mesh::Bounds;

/// What an accepted transform gives.
pub(super) struct Checked {
    pub(super) world: DAffine3,
    pub(super) inverse: DAffine3,
    pub(super) mirrored: bool,
    pub(super) inverse_stretch: f64,
}

/// Refuses non-finite and singular transforms (those whose inverse does not fit f32).
pub(super) fn checked(transform: Affine3A) -> Result<Checked, SceneError> {
    if !transform.is_finite() {
        return Err(SceneError::NonFiniteTransform);
    }
    let linear = transform.matrix3.as_dmat3();
    let det = linear.determinant();
    let world = DAffine3::from_mat3_translation(linear, transform.translation.as_dvec3());
    let inverse = world.inverse();
    // The object-space light must fit f32, so the inverse must too.
    if det == 0.0 || !det.is_finite() || !inverse.is_finite() || !inverse.as_affine3a().is_finite() {
        return Err(SceneError::SingularTransform(det as f32));
    }
    let inverse_stretch = largest_singular_value(linear.inverse());
    if !inverse_stretch.is_finite() || inverse_stretch > f64::from(f32::MAX) {
        return Err(SceneError::SingularTransform(det as f32));
    }
    Ok(Checked { world, inverse, mirrored: det < 0.0, inverse_stretch })
}

/// The largest singular value of `m`, rounded up by a relative 1e-9 (so that `|m·v| <= σ·|v|`
/// holds for every `v` despite rounding): the square root of the largest eigenvalue of `mᵀm`,
/// in closed form (Smith 1961), bounded below by the largest column length.
pub(crate) fn largest_singular_value(m: DMat3) -> f64 {
    let a = m.transpose() * m;
    let column_max = [m.x_axis, m.y_axis, m.z_axis].iter().map(|c| c.length()).fold(0.0, f64::max);
    let q = (a.x_axis.x + a.y_axis.y + a.z_axis.z) / 3.0;
    let p1 = a.y_axis.x.powi(2) + a.z_axis.x.powi(2) + a.z_axis.y.powi(2);
    let p2 = (a.x_axis.x - q).powi(2) + (a.y_axis.y - q).powi(2) + (a.z_axis.z - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let largest = if p == 0.0 {
        q
    } else {
        let b = (a - DMat3::from_diagonal(DVec3::splat(q))) * (1.0 / p);
        let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
        q + 2.0 * p * (r.acos() / 3.0).cos()
    };
    // The Frobenius norm bounds it above; the largest column below.
    let frobenius = (a.x_axis.x + a.y_axis.y + a.z_axis.z).sqrt();
    largest.max(0.0).sqrt().max(column_max).min(frobenius) * (1.0 + 1e-9)
}

/// The eight corners of `bounds` carried into world space, in f64.
pub(crate) fn world_corners(transform: &Affine3A, bounds: &Bounds) -> [DVec3; 8] {
    let (lo, hi) = (bounds.min.as_dvec3(), bounds.max.as_dvec3());
    let linear = transform.matrix3.as_dmat3();
    let translation = transform.translation.as_dvec3();
    std::array::from_fn(|i| {
        let c = DVec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
        linear * c + translation
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Mat3, Vec3};

    #[test]
    fn singular_value_bounds_every_stretch() {
        let matrices = [
            DMat3::IDENTITY,
            DMat3::from_diagonal(DVec3::new(3.0, 0.5, -2.0)),
            DMat3::from_cols(DVec3::new(1.0, 0.0, 0.0), DVec3::new(2.0, 1.0, 0.0), DVec3::new(0.0, 0.5, 0.1)),
            Mat3::from_axis_angle(Vec3::new(1.0, 2.0, 3.0).normalize(), 0.7).as_dmat3()
                * DMat3::from_diagonal(DVec3::new(5.0, 1.0, 0.2)),
        ];
        let expected = [1.0, 3.0, f64::NAN, 5.0];
        for (m, want) in matrices.iter().zip(expected) {
            let sigma = largest_singular_value(*m);
            if !want.is_nan() {
                assert!((sigma - want).abs() < 1e-6 * want, "{sigma} vs {want}");
            }
            // No direction stretches more, and some direction comes close.
            let mut best: f64 = 0.0;
            for i in 0..2000 {
                let (u, v) = (i as f64 * 0.618_033_988_7 % 1.0, i as f64 * 0.754_877_666 % 1.0);
                let (theta, z) = (u * std::f64::consts::TAU, 2.0 * v - 1.0);
                let d = DVec3::new((1.0 - z * z).sqrt() * theta.cos(), (1.0 - z * z).sqrt() * theta.sin(), z);
                let stretch = (*m * d).length();
                assert!(stretch <= sigma, "{stretch} > {sigma}");
                best = best.max(stretch);
            }
            assert!(best > 0.98 * sigma, "{best} vs {sigma}");
        }
    }

    #[test]
    fn bad_transforms_are_refused() {
        let nan = Affine3A::from_translation(Vec3::new(f32::NAN, 0.0, 0.0));
        assert!(matches!(checked(nan), Err(SceneError::NonFiniteTransform)));
        let flat = Affine3A::from_scale(Vec3::new(1.0, 0.0, 1.0));
        assert!(matches!(checked(flat), Err(SceneError::SingularTransform(_))));
        let tiny = Affine3A::from_scale(Vec3::splat(1e-39));
        assert!(matches!(checked(tiny), Err(SceneError::SingularTransform(_))));
        let mirror = checked(Affine3A::from_scale(Vec3::new(-1.0, 2.0, 1.0))).unwrap();
        assert!(mirror.mirrored);
        assert!((mirror.inverse_stretch - 1.0).abs() < 1e-6);
    }
}
