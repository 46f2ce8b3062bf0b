//! System constraints: hard limits on velocity and acceleration (47) and the
//! connectivity damping factor of (48) and App. B eq. (10).

use nalgebra::Vector2;

use crate::params::FluidParams;

/// (47): scale `v` down to magnitude `max` if it is longer. Non-finite input gives zero,
/// so a corrupted value can never reach the motors.
pub fn limit(v: Vector2<f64>, max: f64) -> Vector2<f64> {
    if !(v.x.is_finite() && v.y.is_finite()) {
        return Vector2::zeros();
    }
    let n = v.norm();
    if n <= max {
        v
    } else if n.is_finite() {
        v * (max / n)
    } else {
        // Finite components whose norm overflows: rescale first.
        let s = v.x.abs().max(v.y.abs());
        let u = v / s;
        u * (max / u.norm())
    }
}

/// Damping factor F = C − (r̄/R_c)^D of (48)/(10), clamped to [0, 1].
///
/// `mean_distance` is r̄, the mean distance to the neighbours the robot hears (within
/// R_c); the clamp keeps F a damping: with C < 1 and r̄ near R_c the formula would go
/// negative and reverse the robot.
pub fn damping_factor(mean_distance: f64, params: &FluidParams) -> f64 {
    let ratio = mean_distance / params.communication_radius;
    let f = params.max_nodal_spacing - ratio.powf(params.damping);
    if f.is_finite() {
        f.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_hold() {
        let v = Vector2::new(3.0, 4.0);
        assert_eq!(limit(v, 10.0), v);
        let l = limit(v, 2.0);
        assert!((l.norm() - 2.0).abs() < 1e-12);
        assert!((l.normalize() - v.normalize()).norm() < 1e-12);
        assert_eq!(limit(Vector2::new(f64::NAN, 1.0), 2.0), Vector2::zeros());
        let huge = limit(Vector2::new(1e300, 1e300), 2.0);
        assert!((huge.norm() - 2.0).abs() < 1e-12);
    }

    #[test]
    fn damping_follows_eq_48() {
        let p = FluidParams {
            communication_radius: 2.0,
            damping: 14.0,
            max_nodal_spacing: 1.0,
            ..Default::default()
        };
        // r̄ = 1.75, R_c = 2: F = 1 − 0.875^14.
        let f = damping_factor(1.75, &p);
        assert!((f - (1.0 - 0.875f64.powi(14))).abs() < 1e-12);
        assert_eq!(damping_factor(0.0, &p), 1.0);
        assert_eq!(damping_factor(2.0, &p), 0.0);
        // C < 1 and r̄ near R_c would give F < 0: clamped.
        let c = FluidParams {
            max_nodal_spacing: 0.8,
            ..p
        };
        assert_eq!(damping_factor(1.99, &c), 0.0);
        // D = ∞ (Table 6): no damping inside R_c.
        let inf = FluidParams {
            damping: f64::INFINITY,
            ..p
        };
        assert_eq!(damping_factor(1.9, &inf), 1.0);
    }
}
