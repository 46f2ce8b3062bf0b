//! The SPH robot controller of Ch. 4.3 — one pass of Listing 1.
//!
//! Notation follows the thesis: x_ij = x_i − x_j, v_ij = v_i − v_j, v_ji = v_j − v_i.
//! A neighbour's ρ_j, p_j, ε_j are the values of its last broadcast (one tick old): a real
//! robot cannot ask its neighbours for values computed in the same instant (docs/model.md,
//! "One-tick delay").

use nalgebra::Vector2;

use crate::boundary::{self, Surface};
use crate::constraints::{damping_factor, limit};
use crate::kernel::Kernel;
use crate::params::{Compressibility, DensityForm, FluidParams, IsolatedRule};
use crate::types::{Diagnostics, FlowVars, Neighbor, Strain, TickInput, TickOutput};

/// Densities at or below this are treated as "no density" (division guard).
const RHO_EPS: f64 = 1e-12;

/// State equation (37); B.3 eq. (12) for the linear liquid.
pub fn pressure(params: &FluidParams, density: f64, temperature: f64) -> f64 {
    match params.compressibility {
        Compressibility::Gas => density * params.gas_constant * temperature,
        Compressibility::Liquid => {
            params.stiffness * ((density / params.rest_density).powf(params.gamma) - 1.0)
        }
        Compressibility::LiquidLinear => params.stiffness * (density - params.rest_density),
    }
}

/// A neighbour with the pair quantities every later sum needs.
struct Pair<'a> {
    n: &'a Neighbor,
    r: f64,
    /// ∇_i W_ij.
    grad: Vector2<f64>,
    w: f64,
}

/// Whether a neighbour record is usable at all.
fn sane(n: &Neighbor) -> bool {
    let f = &n.flow;
    let finite = [
        n.rel_pos.x,
        n.rel_pos.y,
        n.rel_vel.x,
        n.rel_vel.y,
        f.density,
        f.pressure,
        f.strain.xx,
        f.strain.xy,
        f.strain.yy,
        f.temperature,
        n.mass,
        n.viscosity,
        n.smoothing_length,
    ]
    .iter()
    .all(|x| x.is_finite());
    finite && n.mass > 0.0 && n.viscosity >= 0.0 && n.smoothing_length > 0.0
}

/// Neighbours that pass [`sane`], in id order (so sums are reproducible whatever order
/// the radio delivered them in), and the number rejected.
pub(crate) fn ordered_neighbors(neighbors: &[Neighbor]) -> (Vec<&Neighbor>, u32) {
    let mut ok: Vec<&Neighbor> = neighbors.iter().filter(|n| sane(n)).collect();
    let rejected = (neighbors.len() - ok.len()) as u32;
    // A frame lists its neighbours in id order already: sorted, the (stable) sort would
    // leave it as it is.
    if !ok.is_sorted_by_key(|n| n.id) {
        ok.sort_by_key(|n| n.id);
    }
    (ok, rejected)
}

/// Mean distance r̄ to the neighbours heard, for (48) and (10); None without any.
///
/// Every neighbour whose broadcast arrived counts, also one measured a little beyond the
/// robot's own R_c (it moved since it sent, or it has a longer range, Fig. 24): r̄/R_c > 1
/// then drives F to 0, which is exactly the brake that keeps the swarm connected.
pub(crate) fn mean_distance(neighbors: &[&Neighbor]) -> Option<f64> {
    mean_of(neighbors.iter().map(|n| n.rel_pos.norm()), neighbors.len())
}

/// [`mean_distance`] of the `n` distances `r` taken already.
fn mean_of(r: impl Iterator<Item = f64>, n: usize) -> Option<f64> {
    if n == 0 {
        return None;
    }
    let sum: f64 = r.sum();
    Some(sum / n as f64)
}

/// The robot's own velocity and body force; a non-finite one is replaced by zero and
/// counted, so a corrupted odometry reading cannot propagate.
pub(crate) fn own_inputs(
    input: &TickInput<'_>,
    diag: &mut Diagnostics,
) -> (Vector2<f64>, Vector2<f64>) {
    let mut finite_or_zero = |v: Vector2<f64>| {
        if v.x.is_finite() && v.y.is_finite() {
            v
        } else {
            diag.rejected_inputs += 1;
            Vector2::zeros()
        }
    };
    (
        finite_or_zero(input.velocity),
        finite_or_zero(input.body_force),
    )
}

/// Sensed surfaces with their proximity factor k (43), nearest first, and the rejected count.
pub(crate) fn sensed_surfaces(
    input: &TickInput<'_>,
    params: &FluidParams,
) -> (Vec<(Surface, f64)>, u32) {
    let (surfaces, rejected) = boundary::surfaces(input.obstacles, params);
    let with_k = surfaces
        .into_iter()
        .map(|s| {
            let k = boundary::proximity(s.distance, params);
            (s, k)
        })
        .collect();
    (with_k, rejected)
}

/// One tick of Listing 1 for the SPH model.
pub fn step(params: &FluidParams, input: &TickInput<'_>) -> TickOutput {
    let mut diag = Diagnostics {
        damping: 1.0,
        proximity: 1.0,
        ..Default::default()
    };
    let kernel = Kernel::from_params(params);
    let h_i = kernel.h;
    let m_i = params.mass;
    let mu_i = params.viscosity;

    let (v_i, body_force) = own_inputs(input, &mut diag);

    // Step 2: neighbour information; step 3: the support domain Ω_i = {j : |x_ij| < R_d}.
    let (heard, rejected) = ordered_neighbors(input.neighbors);
    diag.rejected_inputs += rejected;
    diag.comm_neighbors = heard.len() as u32;
    // |x_ij| of every neighbour heard, once: Ω_i and r̄ of (48) both take it.
    let dist: Vec<f64> = heard.iter().map(|n| n.rel_pos.norm()).collect();
    let support: Vec<Pair<'_>> = heard
        .iter()
        .zip(&dist)
        .filter(|(_, &r)| kernel.in_support(r))
        .map(|(n, &r)| {
            let (w, grad) = kernel.w_and_grad(-n.rel_pos, r);
            Pair { n, r, grad, w }
        })
        .collect();
    diag.support_neighbors = support.len() as u32;

    // Boundary: surfaces, k (43), temperature (46).
    let (surfaces, rejected) = sensed_surfaces(input, params);
    diag.rejected_inputs += rejected;
    let k_min = surfaces.iter().map(|(_, k)| *k).fold(1.0, f64::min);
    diag.proximity = k_min;
    let temperature = boundary::temperature(k_min, params);

    // Step 4: density, (33) or (27).
    let w0 = kernel.w(0.0);
    let summed: f64 = support.iter().map(|p| p.n.mass * p.w).sum::<f64>();
    let density = match params.density_form {
        DensityForm::Summation if params.self_density => summed + m_i * w0,
        DensityForm::Summation => summed,
        DensityForm::Normalized => {
            // (27) always counts the robot itself: without it the ratio is a weighted
            // mean of the neighbours' densities and no longer follows the spacing. The
            // robot's own m_i/ρ_i uses its summation density (33) with the self term;
            // a neighbour that broadcast no density is taken to have that density too.
            let own = summed + m_i * w0;
            let den: f64 = m_i / own * w0
                + support
                    .iter()
                    .map(|p| {
                        let rho = if p.n.flow.density > RHO_EPS {
                            p.n.flow.density
                        } else {
                            own
                        };
                        p.n.mass / rho * p.w
                    })
                    .sum::<f64>();
            own / den
        }
    };

    // A neighbour that broadcast no density (its support domain was empty a tick ago)
    // is taken to have ours: the pair term is then symmetric instead of undefined.
    let rho_j = |p: &Pair<'_>| {
        if p.n.flow.density > RHO_EPS {
            p.n.flow.density
        } else {
            density
        }
    };

    // Step 5: shear strain rate (36), ε_i from v_ji = v_j − v_i.
    let mut strain = Strain::default();
    for p in &support {
        let rho = rho_j(p);
        if rho <= RHO_EPS {
            continue;
        }
        let vol = p.n.mass / rho;
        let (u_ji, v_ji) = (p.n.rel_vel.x, p.n.rel_vel.y);
        let (wx, wy) = (p.grad.x, p.grad.y);
        strain.xx += vol * (2.0 / 3.0) * (2.0 * u_ji * wx - v_ji * wy);
        strain.xy += vol * (v_ji * wx + u_ji * wy);
        strain.yy += vol * (2.0 / 3.0) * (2.0 * v_ji * wy - u_ji * wx);
    }

    // Step 6: pressure (37).
    let p_i = pressure(params, density, temperature);

    // Steps 8–9: artificial viscosity (35) and momentum (34).
    let mut accel = Vector2::zeros();
    if density > RHO_EPS {
        for p in &support {
            let rho = rho_j(p);
            if rho <= RHO_EPS {
                continue;
            }
            let m_j = p.n.mass;
            let rr = density * rho;
            // v_ij · x_ij with v_ij = −rel_vel, x_ij = −rel_pos.
            let vx = p.n.rel_vel.dot(&p.n.rel_pos);
            let pi_ij = if vx < 0.0 {
                let h_ij = 0.5 * (h_i + p.n.smoothing_length);
                let varphi = 0.1 * h_ij;
                let phi = h_ij * vx / (p.r * p.r + varphi * varphi);
                let rho_bar = 0.5 * (density + rho);
                params.artificial_viscosity * phi * phi / rho_bar
            } else {
                0.0
            };
            accel -= p.grad * (m_j * ((p_i + p.n.flow.pressure) / rr + pi_ij));

            if params.flow.robot_stress() {
                let s_j = &p.n.flow.strain;
                let mu_j = p.n.viscosity;
                let sxx = mu_i * strain.xx + mu_j * s_j.xx;
                let sxy = mu_i * strain.xy + mu_j * s_j.xy;
                let syy = mu_i * strain.yy + mu_j * s_j.yy;
                accel.x += m_j * (sxx * p.grad.x + sxy * p.grad.y) / rr;
                accel.y += m_j * (sxy * p.grad.x + syy * p.grad.y) / rr;
            }
        }
    }

    // Body force plus the normal avoidance force (45) of every sensed surface.
    let obstacle_force: Vector2<f64> = surfaces
        .iter()
        .map(|(s, k)| boundary::avoidance_force(s, *k, params))
        .sum();
    diag.obstacle_force = obstacle_force;
    accel += body_force + obstacle_force;

    // Step 10: acceleration limit (47). Step 11: integration (40).
    let accel = limit(accel, params.max_accel);
    diag.acceleration = accel;
    let mut v = v_i + accel * params.dt;

    // Step 12: boundary conditions (44), nearest surface first, then damping (48), then
    // the velocity limit (47) last so that |v| ≤ V_max whatever came before.
    let wall_mu = if params.flow.wall_friction() {
        mu_i
    } else {
        0.0
    };
    for (s, k) in &surfaces {
        v = boundary::apply_velocity(v, s, *k, wall_mu, params);
    }
    // (48): damping by F over the neighbours heard. With an empty support domain the
    // literal rule stops the robot; `guided` lets a guidance force keep it moving, and
    // F = 0 (stop) when nobody is heard at all (docs/model.md §4.18).
    let guided = params.isolated == IsolatedRule::Guided
        && body_force.norm() >= params.isolated_force_min
        && body_force != Vector2::zeros();
    let heard_only = params.isolated == IsolatedRule::Heard;
    let f = match mean_of(dist.iter().copied(), dist.len()) {
        Some(_) if support.is_empty() && !guided && !heard_only => 0.0,
        Some(r_bar) => damping_factor(r_bar, params),
        None => 0.0,
    };
    diag.damping = f;
    if f == 0.0 {
        v = Vector2::zeros();
    } else if support.is_empty() && !heard_only {
        // Guided with an empty support domain: the brake acts on motion that weakens the
        // links; moving toward the neighbours heard is not damped (docs/model.md §4.18).
        v = damp_away(v, f, &heard);
    } else {
        v *= f;
    }
    let v = limit(v, params.max_speed);

    let flow = FlowVars {
        density: finite_or(density, 0.0),
        pressure: finite_or(p_i, 0.0),
        strain: Strain {
            xx: finite_or(strain.xx, 0.0),
            xy: finite_or(strain.xy, 0.0),
            yy: finite_or(strain.yy, 0.0),
        },
        temperature: finite_or(temperature, params.ambient_temperature),
    };
    TickOutput {
        velocity: v,
        flow,
        diagnostics: diag,
    }
}

/// `v` with F applied to all of it except its component toward the centroid of the
/// neighbours heard (all of it when that centroid is the robot's own position).
fn damp_away(v: Vector2<f64>, f: f64, heard: &[&Neighbor]) -> Vector2<f64> {
    let c: Vector2<f64> =
        heard.iter().map(|n| n.rel_pos).sum::<Vector2<f64>>() / heard.len().max(1) as f64;
    let n = c.norm();
    if !n.is_finite() || n <= 1e-9 {
        return v * f;
    }
    let u = c / n;
    let along = v.dot(&u);
    if along > 0.0 {
        u * along + (v - u * along) * f
    } else {
        v * f
    }
}

pub(crate) fn finite_or(x: f64, fallback: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        fallback
    }
}
