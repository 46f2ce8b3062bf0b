//! Smoothing functions W(r, h) and their gradients (Table B.3.1 "Kernel Function").
//!
//! The support is cut off at r < R_d for every kernel — the support domain Ω_i of
//! Listing 1 steps 3 and 7 — so a robot's neighbourhood is the same whichever W it uses.
//! (41) writes the cut-off as R_ij ≤ R_d with R_ij = r/h; read literally that compares a
//! scaled distance with a length. We compare r with R_d = κh, which is what Fig. 12 draws
//! and what "compact within a radius R_d" says (docs/model.md, "Kernel cut-off").

use nalgebra::Vector2;
use std::f64::consts::PI;

use crate::params::{FluidParams, KernelKind};

/// Spatial dimension of the flow, for the normalisation α_d.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dim {
    Two,
    Three,
}

/// α_d of the Gaussian: 1/(πh²) in 2D (24), 1/(π^{3/2}h³) in 3D (B.3 eq. 4).
pub fn gaussian_alpha(h: f64, dim: Dim) -> f64 {
    match dim {
        Dim::Two => 1.0 / (PI * h * h),
        Dim::Three => 1.0 / (PI.powf(1.5) * h * h * h),
    }
}

/// α_d of Monaghan's cubic B-spline: 10/(7πh²) in 2D, 1/(πh³) in 3D.
pub fn cubic_spline_alpha(h: f64, dim: Dim) -> f64 {
    match dim {
        Dim::Two => 10.0 / (7.0 * PI * h * h),
        Dim::Three => 1.0 / (PI * h * h * h),
    }
}

/// α_d of the Wendland C2 kernel: 7/(4πh²) in 2D, 21/(16πh³) in 3D.
pub fn wendland_alpha(h: f64, dim: Dim) -> f64 {
    match dim {
        Dim::Two => 7.0 / (4.0 * PI * h * h),
        Dim::Three => 21.0 / (16.0 * PI * h * h * h),
    }
}

/// A kernel ready to evaluate: kind, smoothing length h, cut-off R_d and α_d.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kernel {
    pub kind: KernelKind,
    /// Smoothing length h [m].
    pub h: f64,
    /// Cut-off radius R_d [m]: W = 0 for r ≥ R_d.
    pub cutoff: f64,
    /// Normalisation α_d.
    pub alpha: f64,
}

impl Kernel {
    /// The robot's 2D kernel from its parameters.
    pub fn from_params(params: &FluidParams) -> Kernel {
        Kernel::new(
            params.kernel,
            params.smoothing_length(),
            params.deployment_radius,
            Dim::Two,
        )
    }

    pub fn new(kind: KernelKind, h: f64, cutoff: f64, dim: Dim) -> Kernel {
        let alpha = match kind {
            KernelKind::Gaussian => gaussian_alpha(h, dim),
            KernelKind::CubicSpline => cubic_spline_alpha(h, dim),
            KernelKind::Wendland => wendland_alpha(h, dim),
        };
        Kernel {
            kind,
            h,
            cutoff,
            alpha,
        }
    }

    /// Whether a neighbour at distance r is inside the support domain Ω_i.
    pub fn in_support(&self, r: f64) -> bool {
        r < self.cutoff
    }

    /// W(r, h): (41) for the Gaussian.
    pub fn w(&self, r: f64) -> f64 {
        if !self.in_support(r) {
            return 0.0;
        }
        let q = r / self.h;
        match self.kind {
            KernelKind::Gaussian => self.alpha * (-q * q).exp(),
            KernelKind::CubicSpline => {
                if q < 1.0 {
                    self.alpha * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
                } else if q < 2.0 {
                    self.alpha * 0.25 * (2.0 - q).powi(3)
                } else {
                    0.0
                }
            }
            KernelKind::Wendland => {
                if q < 2.0 {
                    self.alpha * (1.0 - 0.5 * q).powi(4) * (2.0 * q + 1.0)
                } else {
                    0.0
                }
            }
        }
    }

    /// ∂W/∂r.
    pub fn dw_dr(&self, r: f64) -> f64 {
        if !self.in_support(r) {
            return 0.0;
        }
        let h = self.h;
        let q = r / h;
        match self.kind {
            // d/dr α e^{−r²/h²} = −(2r/h²) α e^{−r²/h²}
            KernelKind::Gaussian => -2.0 * r / (h * h) * self.alpha * (-q * q).exp(),
            KernelKind::CubicSpline => {
                if q < 1.0 {
                    self.alpha / h * (-3.0 * q + 2.25 * q * q)
                } else if q < 2.0 {
                    -self.alpha / h * 0.75 * (2.0 - q).powi(2)
                } else {
                    0.0
                }
            }
            KernelKind::Wendland => {
                if q < 2.0 {
                    -5.0 * q * self.alpha / h * (1.0 - 0.5 * q).powi(3)
                } else {
                    0.0
                }
            }
        }
    }

    /// ∇_i W_ij = (x_ij / r_ij) ∂W/∂r (23), with x_ij = x_i − x_j.
    ///
    /// For the Gaussian this is −(2/h²) x_ij α e^{−R²} of (41). Zero at r = 0, where the
    /// direction is undefined and every kernel here has zero slope.
    pub fn grad(&self, x_ij: Vector2<f64>) -> Vector2<f64> {
        let r = x_ij.norm();
        if r == 0.0 || !self.in_support(r) {
            return Vector2::zeros();
        }
        x_ij * (self.dw_dr(r) / r)
    }
}

impl Kernel {
    /// W(r, h) and ∇_i W_ij at once, for r = |x_ij|: bit for bit [`Kernel::w`] and
    /// [`Kernel::grad`], with the Gaussian's exponential taken once instead of twice (a
    /// robot takes both for every neighbour in Ω_i).
    pub fn w_and_grad(&self, x_ij: Vector2<f64>, r: f64) -> (f64, Vector2<f64>) {
        if !self.in_support(r) {
            return (0.0, Vector2::zeros());
        }
        match self.kind {
            KernelKind::Gaussian => {
                let h = self.h;
                let q = r / h;
                let e = (-q * q).exp();
                let w = self.alpha * e;
                if r == 0.0 {
                    return (w, Vector2::zeros());
                }
                (w, x_ij * (-2.0 * r / (h * h) * self.alpha * e / r))
            }
            KernelKind::CubicSpline | KernelKind::Wendland => (self.w(r), self.grad(x_ij)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gaussian(h: f64, cutoff: f64) -> Kernel {
        Kernel::new(KernelKind::Gaussian, h, cutoff, Dim::Two)
    }

    /// ∫ W dA over the support, by the midpoint rule on rings.
    fn integral_2d(k: &Kernel) -> f64 {
        let n = 200_000;
        let dr = k.cutoff / n as f64;
        (0..n)
            .map(|i| {
                let r = (i as f64 + 0.5) * dr;
                k.w(r) * 2.0 * PI * r * dr
            })
            .sum()
    }

    #[test]
    fn gaussian_values_by_hand() {
        // h = 0.8 (R_d = 1.6, κ = 2): α = 1/(π·0.64) = 0.497359…
        let k = gaussian(0.8, 1.6);
        assert!((k.alpha - 0.497_359_2).abs() < 1e-6);
        assert!((k.w(0.0) - 0.497_359_2).abs() < 1e-6);
        // r = 0.8: R = 1, W = α/e = 0.182968…
        assert!((k.w(0.8) - 0.182_968_2).abs() < 1e-6);
        // dW/dr at r = 0.8: −(2·0.8/0.64)·α/e = −2.5·0.182968 = −0.457421…
        assert!((k.dw_dr(0.8) + 0.457_420_6).abs() < 1e-6);
        // Cut off at R_d, not at R_d·h.
        assert!(k.w(1.5) > 0.0);
        assert_eq!(k.w(1.6), 0.0);
        assert_eq!(k.w(2.0), 0.0);
    }

    #[test]
    fn gaussian_gradient_matches_eq_41() {
        let k = gaussian(0.8, 1.6);
        let x_ij = Vector2::new(0.3, -0.4); // r = 0.5
        let g = k.grad(x_ij);
        let expected = x_ij * (-2.0 / 0.64 * k.alpha * (-(0.5f64 / 0.8).powi(2)).exp());
        assert!((g - expected).norm() < 1e-12);
        // The gradient points from j back to i's side negatively: W falls as i moves away.
        assert!(g.dot(&x_ij) < 0.0);
        assert_eq!(k.grad(Vector2::zeros()), Vector2::zeros());
    }

    #[test]
    fn gaussian_unity_condition_is_short_by_e_to_minus_kappa_squared() {
        for kappa in [1.0, 2.0, 3.0] {
            let h = 0.8;
            let k = gaussian(h, kappa * h);
            let integral = integral_2d(&k);
            let expected = 1.0 - (-kappa * kappa).exp();
            assert!(
                (integral - expected).abs() < 1e-6,
                "κ = {kappa}: {integral}"
            );
        }
        // κ = 2: 1.83 % short, as the thesis says.
        let k = gaussian(0.8, 1.6);
        let short = 1.0 - integral_2d(&k);
        assert!((short - 0.0183).abs() < 5e-5, "{short}");
    }

    #[test]
    fn spline_and_wendland_are_normalised_and_smooth() {
        for kind in [KernelKind::CubicSpline, KernelKind::Wendland] {
            let k = Kernel::new(kind, 0.8, 1.6, Dim::Two);
            let integral = integral_2d(&k);
            assert!((integral - 1.0).abs() < 1e-6, "{kind:?}: {integral}");
            // dW/dr matches a central difference everywhere inside the support.
            for i in 1..40 {
                let r = 1.6 * i as f64 / 40.0;
                let e = 1e-6;
                let fd = (k.w(r + e) - k.w(r - e)) / (2.0 * e);
                assert!((fd - k.dw_dr(r)).abs() < 1e-5, "{kind:?} at {r}");
            }
        }
    }

    #[test]
    fn w_and_grad_is_w_and_grad_bit_for_bit() {
        let kinds = [
            KernelKind::Gaussian,
            KernelKind::CubicSpline,
            KernelKind::Wendland,
        ];
        let mut checked = 0;
        for kind in kinds {
            let k = Kernel::new(kind, 0.8, 1.6, Dim::Two);
            for i in 0..400 {
                let t = f64::from(i);
                let x_ij = Vector2::new((t * 0.37).sin() * 1.7, (t * 0.91).cos() * 1.3);
                let x_ij = if i == 0 { Vector2::zeros() } else { x_ij };
                let r = x_ij.norm();
                let (w, g) = k.w_and_grad(x_ij, r);
                assert_eq!(w.to_bits(), k.w(r).to_bits(), "{kind:?} {x_ij:?}");
                let want = k.grad(x_ij);
                assert_eq!(g.x.to_bits(), want.x.to_bits(), "{kind:?} {x_ij:?}");
                assert_eq!(g.y.to_bits(), want.y.to_bits(), "{kind:?} {x_ij:?}");
                checked += usize::from(w > 0.0);
            }
        }
        // Inside and outside the support both came up.
        assert!(checked > 300 && checked < 1200, "{checked}");
    }

    #[test]
    fn gaussian_3d_alpha() {
        let h: f64 = 0.5;
        assert!((gaussian_alpha(h, Dim::Three) - 1.0 / (PI.powf(1.5) * 0.125)).abs() < 1e-12);
        // The 3D Gaussian integrates to 1 over all space: 4π∫ α e^{−r²/h²} r² dr = 1.
        let n = 100_000;
        let rmax = 8.0 * h;
        let dr = rmax / n as f64;
        let a = gaussian_alpha(h, Dim::Three);
        let total: f64 = (0..n)
            .map(|i| {
                let r = (i as f64 + 0.5) * dr;
                a * (-(r / h).powi(2)).exp() * 4.0 * PI * r * r * dr
            })
            .sum();
        assert!((total - 1.0).abs() < 1e-6);
    }
}
