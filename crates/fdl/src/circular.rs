//! The earlier meshfree model of App. B.1/B.2: local density (3), circular differences
//! (6), Euler update (8) with damping viscosity (10) and boundary condition (9).
//!
//! It runs behind the same [`crate::step`] as SPH and broadcasts the same flow variables
//! (its strain is zero: the model has no viscous stress).

use nalgebra::Vector2;

use crate::boundary;
use crate::constraints::{damping_factor, limit};
use crate::sph::{finite_or, mean_distance, ordered_neighbors, own_inputs, sensed_surfaces};
use crate::types::{Diagnostics, FlowVars, Strain, TickInput, TickOutput};
use crate::FluidParams;

/// Local density (3): ρ_i = 1 + R_d·n_i² / Σ r_ij over the deployment neighbourhood; 1 if
/// it is empty ("to account for node i itself"). Distances are floored at 1 mm so that
/// coincident nodes give a large but finite density.
pub fn local_density(deployment_radius: f64, distances: &[f64]) -> f64 {
    if distances.is_empty() {
        return 1.0;
    }
    let n = distances.len() as f64;
    let sum: f64 = distances.iter().map(|r| r.max(1e-3)).sum();
    1.0 + deployment_radius * n * n / sum
}

/// Smoothing factor K of (9): d' = d − B, K = d'/(2R_s − d'). Unlike k of (43) it may go
/// negative (down to −1) inside the bias distance, which turns (9) into a push away from
/// the surface — "the node is also repelled by the surface if it is closer than a certain
/// distance" (App. B.2).
pub fn smoothing_factor(distance: f64, params: &FluidParams) -> f64 {
    let rs = params.sensing_radius;
    let d = distance - params.approach_bias;
    if d >= rs {
        1.0
    } else {
        (d / (2.0 * rs - d)).clamp(-1.0, 1.0)
    }
}

/// One tick of the circular-difference model.
pub fn step(params: &FluidParams, input: &TickInput<'_>) -> TickOutput {
    let mut diag = Diagnostics {
        damping: 1.0,
        proximity: 1.0,
        ..Default::default()
    };
    let (v_i, body_force) = own_inputs(input, &mut diag);

    let (heard, rejected) = ordered_neighbors(input.neighbors);
    diag.rejected_inputs += rejected;
    diag.comm_neighbors = heard.len() as u32;
    // Deployment neighbourhood N_i: r_ij < R_d; coincident nodes have no bearing and
    // contribute to density only.
    let near: Vec<_> = heard
        .iter()
        .copied()
        .filter(|n| n.rel_pos.norm() < params.deployment_radius)
        .collect();
    diag.support_neighbors = near.len() as u32;
    let distances: Vec<f64> = near.iter().map(|n| n.rel_pos.norm()).collect();
    let density = local_density(params.deployment_radius, &distances);

    let (surfaces, rejected) = sensed_surfaces(input, params);
    diag.rejected_inputs += rejected;
    let k_min = surfaces
        .iter()
        .map(|(s, _)| smoothing_factor(s.distance, params))
        .fold(1.0, f64::min);
    diag.proximity = k_min.clamp(0.0, 1.0);
    // (5): T = 1 + (1 − K), generalised to T_amb and T_b like (46).
    let temperature = boundary::temperature(k_min.clamp(0.0, 1.0), params);
    // (4): p = ρRT.
    let p_i = density * params.gas_constant * temperature;

    // (6): ∂ζ/∂x = (1/n) Σ (ζ_j − ζ_i) cos θ_ij / r_ij, with cos θ_ij / r_ij = Δx / r².
    let mut dp = Vector2::zeros();
    let mut du = Vector2::zeros();
    let mut dv = Vector2::zeros();
    for n in &near {
        let r2 = n.rel_pos.norm_squared();
        if r2 <= 1e-18 {
            continue;
        }
        let w = n.rel_pos / r2; // (cos θ / r, sin θ / r)
        dp += w * (n.flow.pressure - p_i);
        du += w * n.rel_vel.x; // u_j − u_i
        dv += w * n.rel_vel.y; // v_j − v_i
    }
    // 1/n_i over the whole neighbourhood, as (6) writes it; a coincident node adds no
    // difference term but still counts.
    if !near.is_empty() {
        let inv = 1.0 / near.len() as f64;
        dp *= inv;
        du *= inv;
        dv *= inv;
    }

    // (2)/(8): ∂V/∂t = −(u ∂V/∂x + v ∂V/∂y + ∇p/ρ) + f.
    let (u, v) = (v_i.x, v_i.y);
    let dvdt = Vector2::new(
        -(u * du.x + v * du.y + dp.x / density) + body_force.x,
        -(u * dv.x + v * dv.y + dp.y / density) + body_force.y,
    );
    let dvdt = limit(dvdt, params.max_accel);
    diag.acceleration = dvdt;

    // (10): V^{t+Δt} = F·V^t + (∂V/∂t)Δt, F over the mean distance to the nodes heard.
    let f = mean_distance(&heard)
        .map(|r_bar| damping_factor(r_bar, params))
        .unwrap_or(params.max_nodal_spacing);
    diag.damping = f;
    let mut vel = v_i * f + dvdt * params.dt;

    // (9): Ṽ = V + (1 − K)V^n with V^n = −V⊥ when heading into the surface.
    for (s, _) in &surfaces {
        let k = smoothing_factor(s.distance, params);
        let toward = vel.dot(&s.normal);
        if toward < 0.0 {
            vel -= s.normal * (toward * (1.0 - k));
        }
    }
    let vel = limit(vel, params.max_speed);

    TickOutput {
        velocity: vel,
        flow: FlowVars {
            density: finite_or(density, 1.0),
            pressure: finite_or(p_i, 0.0),
            strain: Strain::default(),
            temperature: finite_or(temperature, params.ambient_temperature),
        },
        diagnostics: diag,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_density_by_hand() {
        assert_eq!(local_density(2.0, &[]), 1.0);
        // n = 2, Σr = 1 + 3 = 4, R_d = 2: 1 + 2·4/4 = 3.
        assert!((local_density(2.0, &[1.0, 3.0]) - 3.0).abs() < 1e-12);
        assert!(local_density(2.0, &[0.0, 0.0]).is_finite());
    }

    #[test]
    fn smoothing_factor_goes_negative_inside_the_bias() {
        let p = FluidParams {
            sensing_radius: 1.0,
            approach_bias: 0.2,
            ..Default::default()
        };
        assert_eq!(smoothing_factor(1.5, &p), 1.0);
        assert!((smoothing_factor(0.7, &p) - 0.5 / 1.5).abs() < 1e-12);
        assert!(smoothing_factor(0.1, &p) < 0.0);
        assert!(smoothing_factor(-5.0, &p) >= -1.0);
    }
}
