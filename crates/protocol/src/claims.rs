//! What a receiver may adopt of a neighbour's [`Broadcast`]: every claim checked against
//! what the receiver itself knows, the CCL's parameter set ([`Authority`]).
//!
//! A broadcast that decodes and validates ([`Broadcast::validate`]: finite, ρ ≥ 0, …) is
//! still only a claim. A holder of one robot's credentials can claim R_c = 10³⁰⁰ and be
//! relayed to every body, so that (48)'s damping stops the swarm, or claim p = −10⁶ beside
//! a robot and pull it away. The receiver knows the sender's parameters (the CCL's set,
//! with its per-robot overrides), and from them the range every flow variable of an
//! honest sender lies in:
//!
//! - m_j, μ_j, h_j = R_d/κ and R_c are the set's, exactly, when the broadcast names the
//!   set the receiver holds; a sender that names another set (it is mid-change, in real
//!   time) is given the set's values ([`Authority::adopt`] returns them), never its own;
//! - |v_j| ≤ V_max (47);
//! - T_j ∈ [T_amb, T_b] of (46) (k ∈ [0, 1]);
//! - ρ_j ∈ [0, ρ_max], ρ_max the densest packing a frame can hold: [`MAX_NEIGHBORS`]
//!   neighbours of the heaviest mass in the set at r = 0, plus the sender itself, summed
//!   with the sender's own W(0) by (33) (for (27), own²/(m_i·W(0)) of that sum; for the
//!   circular model's (3), every neighbour at its 1 mm floor);
//! - p_j within the state equation (37) over those ranges: ρRT ∈ [0, ρ_max·R·T_b] for the
//!   gas, β((ρ/ρ0)^γ − 1) ∈ [−β, β((ρ_max/ρ0)^γ − 1)] for the liquid, and when the
//!   broadcast names the receiver's set, p_j = p(ρ_j, T_j) itself.
//!
//! What is left: a sender inside those ranges is believed. The densest packing is a loose
//! bound, so a deployed robot's credentials can still claim a crowd's pressure and push its
//! neighbours (at most at a_max, as a real robot pushing through the fluid would).

use std::collections::BTreeMap;

use fluidswarm_fdl::kernel::Kernel;
use fluidswarm_fdl::params::{Compressibility, DensityForm, Model};
use fluidswarm_fdl::FluidParams;

use crate::codec::MAX_NEIGHBORS;
use crate::messages::{Broadcast, ParamSet, ParamStamp};

/// Relative slack of every comparison: the sender computed the same numbers from the same
/// bits, so only rounding separates an honest claim from the bound.
const SLACK: f64 = 1e-9;

/// Most senders a [`RefusalTally`] names one by one; the rest are counted together.
pub const MAX_TALLIED_SENDERS: usize = 4096;

/// Why a claim was refused: the field and what was wrong with it.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    pub field: &'static str,
    pub detail: String,
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.detail)
    }
}

fn refuse(field: &'static str, detail: String) -> Refusal {
    Refusal { field, detail }
}

fn at_most(x: f64, max: f64) -> bool {
    x <= max + SLACK * max.abs().max(1.0)
}

fn at_least(x: f64, min: f64) -> bool {
    x >= min - SLACK * min.abs().max(1.0)
}

fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= SLACK * a.abs().max(b.abs()).max(1.0)
}

/// The receiver's knowledge of every sender: the parameters of the CCL's set in force
/// (global values and per-robot overrides), or a scenario's before any set came.
#[derive(Debug, Clone, PartialEq)]
pub struct Authority {
    stamp: ParamStamp,
    global: FluidParams,
    robots: BTreeMap<u32, FluidParams>,
    max_mass: f64,
    max_comm_radius: f64,
}

impl Authority {
    /// Every robot on `params`, stamp (0, 0): what a robot runs before the CCL's first set.
    pub fn new(params: FluidParams) -> Authority {
        Authority::build(ParamStamp::default(), params, BTreeMap::new())
    }

    /// The parameters of `set` for every robot ([`ParamSet::for_robot`]).
    pub fn from_set(set: &ParamSet) -> Authority {
        let ids: std::collections::BTreeSet<u32> = set
            .overrides
            .iter()
            .filter(|o| o.params.is_some())
            .flat_map(|o| o.ids.iter().copied())
            .collect();
        let robots = ids
            .into_iter()
            .map(|id| (id, set.for_robot(id).0))
            .collect();
        Authority::build(set.stamp(), set.global.clone(), robots)
    }

    fn build(
        stamp: ParamStamp,
        global: FluidParams,
        robots: BTreeMap<u32, FluidParams>,
    ) -> Authority {
        let all = || std::iter::once(&global).chain(robots.values());
        let max_mass = all().map(|p| p.mass).fold(0.0, f64::max);
        let max_comm_radius = all().map(|p| p.communication_radius).fold(0.0, f64::max);
        Authority {
            stamp,
            max_mass,
            max_comm_radius,
            global,
            robots,
        }
    }

    /// The set these parameters are of.
    pub fn stamp(&self) -> ParamStamp {
        self.stamp
    }

    /// Robot `id`'s parameters.
    pub fn params(&self, id: u32) -> &FluidParams {
        self.robots.get(&id).unwrap_or(&self.global)
    }

    /// Robot `id`'s R_c [m]: the range its broadcasts are relayed over.
    pub fn comm_radius(&self, id: u32) -> f64 {
        self.params(id).communication_radius
    }

    /// The largest R_c of any robot [m].
    pub fn max_comm_radius(&self) -> f64 {
        self.max_comm_radius
    }

    /// ρ_max of sender `id`: the densest packing a frame holds (module doc).
    pub fn max_density(&self, id: u32) -> f64 {
        let p = self.params(id);
        if p.model == Model::Circular {
            // (3) with every neighbour at the 1 mm floor.
            let n = MAX_NEIGHBORS as f64;
            return 1.0 + p.deployment_radius * n / 1e-3;
        }
        let w0 = Kernel::from_params(p).w(0.0);
        let own = (MAX_NEIGHBORS as f64 + 1.0) * self.max_mass * w0;
        match p.density_form {
            DensityForm::Summation => own,
            DensityForm::Normalized => own * own / (p.mass * w0),
        }
    }

    /// The pressure range (37) of sender `id` over ρ ∈ [0, ρ_max], T ∈ [T_amb, T_b].
    pub fn pressure_range(&self, id: u32) -> (f64, f64) {
        let p = self.params(id);
        let rho = self.max_density(id);
        match p.compressibility {
            _ if p.model == Model::Circular => (0.0, rho * p.gas_constant * max_temperature(p)),
            Compressibility::Gas => (0.0, rho * p.gas_constant * max_temperature(p)),
            Compressibility::Liquid => (
                -p.stiffness,
                p.stiffness * ((rho / p.rest_density).powf(p.gamma) - 1.0),
            ),
            Compressibility::LiquidLinear => (
                -p.stiffness * p.rest_density,
                p.stiffness * (rho - p.rest_density),
            ),
        }
    }

    /// `b` as the receiver adopts it from `sender`, or why not: its flow variables and
    /// velocity within the sender's ranges, its radii and mass the set's (module doc).
    pub fn adopt(&self, sender: u32, b: &Broadcast) -> Result<Broadcast, Refusal> {
        let p = self.params(sender);
        let named = b.params() == self.stamp;
        if named {
            for (field, claimed, known) in [
                ("comm_radius", b.comm_radius, p.communication_radius),
                ("smoothing_length", b.smoothing_length, p.smoothing_length()),
                ("mass", b.mass, p.mass),
                ("viscosity", b.viscosity, p.viscosity),
            ] {
                if !same(claimed, known) {
                    return Err(refuse(
                        field,
                        format!(
                            "{claimed} where set {} gives robot {sender} {known}",
                            self.stamp
                        ),
                    ));
                }
            }
        }
        let speed = b.velocity[0].hypot(b.velocity[1]);
        if !at_most(speed, p.max_speed) {
            return Err(refuse(
                "velocity",
                format!("|v| = {speed} m/s over V_max = {} m/s", p.max_speed),
            ));
        }
        let f = &b.flow;
        let (t_lo, t_hi) = (p.ambient_temperature, max_temperature(p));
        if !(at_least(f.temperature, t_lo) && at_most(f.temperature, t_hi)) {
            return Err(refuse(
                "temperature",
                format!("{} outside (46)'s [{t_lo}, {t_hi}]", f.temperature),
            ));
        }
        let rho_max = self.max_density(sender);
        if !at_most(f.density, rho_max) {
            return Err(refuse(
                "density",
                format!("{} over the densest packing's {rho_max}", f.density),
            ));
        }
        let (p_lo, p_hi) = self.pressure_range(sender);
        if !(at_least(f.pressure, p_lo) && at_most(f.pressure, p_hi)) {
            return Err(refuse(
                "pressure",
                format!("{} outside (37)'s [{p_lo}, {p_hi}]", f.pressure),
            ));
        }
        if named {
            let eos = state_equation(p, f.density, f.temperature);
            if !same(f.pressure, eos) {
                return Err(refuse(
                    "pressure",
                    format!(
                        "{} where (37) gives {eos} for ρ = {}, T = {}",
                        f.pressure, f.density, f.temperature
                    ),
                ));
            }
        }
        Ok(Broadcast {
            comm_radius: p.communication_radius,
            smoothing_length: p.smoothing_length(),
            mass: p.mass,
            viscosity: p.viscosity,
            ..*b
        })
    }

    /// A point body's commanded velocity as the world carries it out: its speed at most
    /// V_max (47), and at most a_max·Δt above `speed`, the faster of the body's own and
    /// its last command (a body accelerates no faster than its limit; braking, which
    /// (48) does in one tick, is not bounded). Returns the command and whether it was cut.
    pub fn limit_command(&self, id: u32, cmd: [f64; 2], speed: f64, dt: f64) -> ([f64; 2], bool) {
        let p = self.params(id);
        let max = p.max_speed.min(speed.max(0.0) + p.max_accel * dt);
        let s = cmd[0].hypot(cmd[1]);
        if at_most(s, max) {
            (cmd, false)
        } else {
            let k = max / s;
            ([cmd[0] * k, cmd[1] * k], true)
        }
    }
}

/// The pressure the sender's model computes from ρ and T: (37), or (4) p = ρRT of the
/// circular model whatever its compressibility.
fn state_equation(p: &FluidParams, density: f64, temperature: f64) -> f64 {
    if p.model == Model::Circular {
        density * p.gas_constant * temperature
    } else {
        fluidswarm_fdl::sph::pressure(p, density, temperature)
    }
}

/// T_b of (46): the temperature at a surface, ≥ T_amb.
fn max_temperature(p: &FluidParams) -> f64 {
    p.ambient_temperature * p.boundary_temperature_ratio.max(1.0)
}

/// Refused claims, counted per sender: each sender's first refusal is the one to log.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RefusalTally {
    by_sender: BTreeMap<u32, u64>,
    /// Refusals of senders past [`MAX_TALLIED_SENDERS`].
    others: u64,
}

impl RefusalTally {
    /// Count one refusal of `sender`; whether it is that sender's first.
    pub fn note(&mut self, sender: u32) -> bool {
        if let Some(n) = self.by_sender.get_mut(&sender) {
            *n += 1;
            return false;
        }
        if self.by_sender.len() >= MAX_TALLIED_SENDERS {
            self.others += 1;
            return false;
        }
        self.by_sender.insert(sender, 1);
        true
    }

    /// Refusals by sender.
    pub fn by_sender(&self) -> &BTreeMap<u32, u64> {
        &self.by_sender
    }

    /// All refusals.
    pub fn total(&self) -> u64 {
        self.by_sender.values().sum::<u64>() + self.others
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::RobotOverride;
    use fluidswarm_fdl::{FlowVars, Guidance};

    fn honest(p: &FluidParams, stamp: ParamStamp, density: f64, temperature: f64) -> Broadcast {
        Broadcast {
            flow: FlowVars {
                density,
                pressure: fluidswarm_fdl::sph::pressure(p, density, temperature),
                temperature,
                ..FlowVars::default()
            },
            velocity: [0.3, -0.2],
            mass: p.mass,
            viscosity: p.viscosity,
            smoothing_length: p.smoothing_length(),
            comm_radius: p.communication_radius,
            param_version: stamp.version,
            param_epoch: stamp.epoch,
        }
    }

    fn leader_set() -> ParamSet {
        let mut set = ParamSet::new(3, FluidParams::default(), Guidance::None);
        set.epoch = 1;
        let leader = FluidParams {
            communication_radius: 6.0,
            ..FluidParams::default()
        };
        set.overrides.push(RobotOverride {
            ids: vec![0],
            params: Some(leader),
            guidance: None,
            body_force: None,
        });
        set
    }

    #[test]
    fn an_honest_broadcast_is_adopted_and_every_lie_is_refused_by_name() {
        let a = Authority::from_set(&leader_set());
        let p = a.params(1).clone();
        let good = honest(&p, a.stamp(), 1.2, 1.5);
        assert_eq!(a.adopt(1, &good), Ok(good));
        // The leader's own R_c is the override's; a member claiming it is refused.
        let lead = honest(a.params(0), a.stamp(), 0.4, 1.0);
        assert_eq!(a.adopt(0, &lead), Ok(lead));
        assert_eq!(a.comm_radius(0), 6.0);
        assert_eq!(a.comm_radius(1), p.communication_radius);
        assert_eq!(a.max_comm_radius(), 6.0);

        let mut lies: Vec<(&str, Broadcast)> = Vec::new();
        let mut b = good;
        b.comm_radius = 1e300;
        lies.push(("comm_radius", b));
        b = good;
        b.comm_radius = 6.0;
        lies.push(("comm_radius", b));
        b = good;
        b.smoothing_length *= 2.0;
        lies.push(("smoothing_length", b));
        b = good;
        b.mass = 50.0;
        lies.push(("mass", b));
        b = good;
        b.flow.pressure = -1e6;
        lies.push(("pressure", b));
        b = good;
        b.flow.pressure += 0.5;
        lies.push(("pressure", b));
        b = good;
        b.flow.density = 1e9;
        b.flow.pressure = fluidswarm_fdl::sph::pressure(&p, 1e9, 1.5);
        lies.push(("density", b));
        b = good;
        b.flow.temperature = 0.5;
        lies.push(("temperature", b));
        b = good;
        b.flow.temperature = 3.0;
        lies.push(("temperature", b));
        b = good;
        b.velocity = [248.0, 0.0];
        lies.push(("velocity", b));
        for (field, lie) in lies {
            let e = a.adopt(1, &lie).expect_err(field);
            assert_eq!(e.field, field, "{e}");
        }
    }

    #[test]
    fn a_sender_naming_another_set_is_given_the_sets_radii_and_still_bounded() {
        let a = Authority::from_set(&leader_set());
        let p = a.params(2).clone();
        let mut old = honest(&p, ParamStamp::default(), 1.0, 1.0);
        old.comm_radius = 1000.0;
        old.smoothing_length = 3.0;
        let adopted = a.adopt(2, &old).expect("mid-change sender");
        assert_eq!(adopted.comm_radius, p.communication_radius);
        assert_eq!(adopted.smoothing_length, p.smoothing_length());
        assert_eq!(adopted.flow, old.flow);
        // Its pressure is not checked against (37) at its own values, but its range is.
        old.flow.pressure = -1.0;
        assert_eq!(a.adopt(2, &old).expect_err("p < 0").field, "pressure");
    }

    #[test]
    fn the_liquid_range_admits_a_lone_robots_negative_pressure_and_no_lower() {
        let p = FluidParams {
            compressibility: Compressibility::Liquid,
            stiffness: 2.0,
            ..FluidParams::default()
        };
        let a = Authority::new(p.clone());
        let lone = honest(&p, a.stamp(), 0.0, 1.0);
        assert_eq!(lone.flow.pressure, -2.0);
        assert!(a.adopt(4, &lone).is_ok());
        let (lo, hi) = a.pressure_range(4);
        assert_eq!(lo, -2.0);
        assert!(hi > 0.0 && hi.is_finite(), "{hi}");
        let mut b = lone;
        b.param_version = 9; // another set: the range alone is checked
        b.flow.pressure = -2.5;
        assert_eq!(a.adopt(4, &b).expect_err("below −β").field, "pressure");
    }

    #[test]
    fn a_command_is_cut_to_v_max_and_to_what_the_body_can_gain_in_a_tick() {
        let a = Authority::new(FluidParams::default()); // V_max 4, a_max 2
        let dt = 0.05;
        // Within both limits: untouched.
        assert_eq!(
            a.limit_command(0, [0.5, 0.0], 0.45, dt),
            ([0.5, 0.0], false)
        );
        // Braking is never cut.
        assert_eq!(a.limit_command(0, [0.0, 0.0], 3.0, dt), ([0.0, 0.0], false));
        // 248 m/s from rest: a_max·Δt = 0.1 m/s.
        let (v, cut) = a.limit_command(0, [248.0, 0.0], 0.0, dt);
        assert!(cut);
        assert!((v[0] - 0.1).abs() < 1e-12 && v[1] == 0.0, "{v:?}");
        // At speed: V_max, direction kept.
        let (v, cut) = a.limit_command(0, [30.0, 40.0], 3.95, dt);
        assert!(cut);
        assert!((v[0].hypot(v[1]) - 4.0).abs() < 1e-12 && (v[1] / v[0] - 4.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn the_tally_counts_per_sender_and_names_each_sender_once() {
        let mut t = RefusalTally::default();
        assert!(t.note(7));
        assert!(!t.note(7));
        assert!(t.note(8));
        assert_eq!(t.by_sender().get(&7), Some(&2));
        assert_eq!(t.total(), 3);
        for id in 100..(100 + MAX_TALLIED_SENDERS as u32) {
            t.note(id);
        }
        assert_eq!(t.by_sender().len(), MAX_TALLIED_SENDERS);
        assert_eq!(t.total(), 3 + MAX_TALLIED_SENDERS as u64);
    }
}
