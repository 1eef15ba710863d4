//! The vector types of the physics: aliases of nalgebra's `Vector3<f64>` and
//! `UnitQuaternion<f64>`, plus the two quaternion helpers nalgebra has no equivalent for with
//! the same arithmetic (documented on each).
//!
//! Everything else is plain nalgebra: `a.dot(&b)`, `a.cross(&b)`, `v.norm_squared()`,
//! `v.norm()`, `V3::zeros()`, `Quat::identity()`, `q.transform_vector(&v)` (body → world),
//! `q.inverse_transform_vector(&v)` (world → body), `q.i`, `q.j`, `q.k`, `q.w`.
use nalgebra::{Quaternion, Unit, UnitQuaternion, Vector3};

/// A 3-vector of `f64` (m, m/s, N, rad/s, … as named at the use site).
pub type V3 = Vector3<f64>;

/// A unit quaternion (body → world rotation); `w` is the scalar part, `i`, `j`, `k` the
/// vector part.
pub type Quat = UnitQuaternion<f64>;

/// All three components finite (nalgebra's `Vector3` has no such method).
#[inline(always)]
pub fn is_finite(v: &V3) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

/// The larger of `a` and `b`, `a` when `b` is NaN or they are equal: the same as `a.max(b)` for
/// every `a` that is not NaN. `f64::max` also handles a NaN `a`, which costs five instructions
/// instead of one in the contact law, where `a` is a running maximum that starts at 0 (ours).
#[inline(always)]
pub fn larger(a: f64, b: f64) -> f64 {
    if b > a {
        b
    } else {
        a
    }
}

/// The smaller of `a` and `b`, `a` when `b` is NaN or they are equal; see [`larger`].
#[inline(always)]
pub fn smaller(a: f64, b: f64) -> f64 {
    if b < a {
        b
    } else {
        a
    }
}

/// The quaternion `(w, x, y, z)` scaled to unit norm by one reciprocal and four products.
///
/// nalgebra's `Unit::new_normalize`/`renormalize` divide each component by the norm, which
/// rounds differently; this keeps the results of the hand-written type this module replaced
/// bit for bit (ours).
#[inline(always)]
pub fn normalized(w: f64, x: f64, y: f64, z: f64) -> Quat {
    let n = (w * w + x * x + y * y + z * z).sqrt();
    let s = 1.0 / n;
    Unit::new_unchecked(Quaternion::new(w * s, x * s, y * s, z * s))
}

/// `q` scaled back to unit norm (it drifts by rounding after many products); see
/// [`normalized`].
#[inline(always)]
pub fn renormalized(q: Quat) -> Quat {
    normalized(q.w, q.i, q.j, q.k)
}

/// Advance `q` by a world-frame rotation vector `phi = ω·dt` (rad): q ← exp(φ/2) ⊗ q.
///
/// The exponential is exact to rounding: for |φ| < 0.02 rad (every realistic step) sin and cos
/// of |φ|/2 come from their Taylor series to 4th order in |φ| (truncation < 1e-16), otherwise
/// from `sin_cos`. nalgebra's `UnitQuaternion::from_scaled_axis` always calls `sin_cos` and
/// takes a square root, which costs more in the hot loop (ours). The product of unit
/// quaternions is unit up to rounding; callers renormalise periodically (see
/// [`renormalized`]).
#[inline(always)]
pub fn rotated_by(q: Quat, phi: V3) -> Quat {
    let a2 = phi.norm_squared();
    let (c, k) = if a2 < 4e-4 {
        // cos(a/2) and sin(a/2)/a as series in a².
        (
            1.0 - a2 * (1.0 / 8.0) + a2 * a2 * (1.0 / 384.0),
            0.5 - a2 * (1.0 / 48.0) + a2 * a2 * (1.0 / 3840.0),
        )
    } else {
        let a = a2.sqrt();
        let (s, c) = (0.5 * a).sin_cos();
        (c, s / a)
    };
    let dq = Quaternion::new(c, phi.x * k, phi.y * k, phi.z * k);
    Unit::new_unchecked(dq * q.into_inner())
}

/// Rotate a body-frame vector into the world frame: v + w·t + u × t with t = 2 u × v
/// (u the vector part).
///
/// The same formula as nalgebra's `q * v`, summed in this order to keep the results of the
/// hand-written type bit for bit (ours).
#[inline(always)]
pub fn rotate(q: &Quat, v: V3) -> V3 {
    let u = q.imag();
    let t = 2.0 * u.cross(&v);
    v + q.w * t + u.cross(&t)
}

/// Rotate a world-frame vector into the body frame (the inverse rotation); see [`rotate`].
#[inline(always)]
pub fn inverse_rotate(q: &Quat, v: V3) -> V3 {
    let u = -q.imag();
    let t = 2.0 * u.cross(&v);
    v + q.w * t + u.cross(&t)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `larger`/`smaller` agree with `f64::max`/`min` whenever the first argument is not NaN,
    /// including a NaN second argument.
    #[test]
    fn larger_and_smaller_are_max_and_min() {
        let xs = [
            0.0,
            -0.0,
            1.5,
            -2.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for a in xs.into_iter().filter(|a| !a.is_nan()) {
            for b in xs {
                assert_eq!(larger(a, b), a.max(b), "larger({a}, {b})");
                assert_eq!(smaller(a, b), a.min(b), "smaller({a}, {b})");
            }
        }
    }

    /// Rotation by 90° about z (independent closed form: q = (cos 45°, 0, 0, sin 45°)) takes x
    /// to y and back.
    #[test]
    fn quarter_turn_about_z() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let q = normalized(h, 0.0, 0.0, h);
        let y = rotate(&q, V3::new(1.0, 0.0, 0.0));
        assert!((y - V3::new(0.0, 1.0, 0.0)).norm() < 1e-15, "{y:?}");
        let x = inverse_rotate(&q, y);
        assert!((x - V3::new(1.0, 0.0, 0.0)).norm() < 1e-15, "{x:?}");
        // Same as nalgebra's own rotation up to rounding.
        assert!(
            (q.transform_vector(&V3::new(0.3, -0.2, 0.7)) - rotate(&q, V3::new(0.3, -0.2, 0.7)))
                .norm()
                < 1e-15
        );
    }

    /// exp(φ/2) ⊗ q for a small and a large φ against the closed-form axis-angle quaternion
    /// (cos(a/2), sin(a/2)·φ/a).
    #[test]
    fn exponential_matches_axis_angle() {
        for a in [1e-3_f64, 0.5] {
            let phi = V3::new(0.0, a, 0.0);
            let q = rotated_by(Quat::identity(), phi);
            assert!((q.w - (0.5 * a).cos()).abs() < 1e-15, "{a}: {q:?}");
            assert!((q.j - (0.5 * a).sin()).abs() < 1e-15, "{a}: {q:?}");
            assert!(q.i == 0.0 && q.k == 0.0);
        }
    }
}
