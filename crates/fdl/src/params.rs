//! The robot's tuning surface: every parameter of Table 4 and Table B.3.1 that the
//! on-robot layer uses, with its symbol, unit, range and the thesis's default.
//!
//! Defaults are Table 5, Sim 1.1 (gas, inviscid, R_c = 2.4 m, R_d = 1.6 m …) except where
//! Table 5 is silent; those choices are named in the field's doc and in docs/model.md.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Which on-robot model computes the velocity command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// Ch. 4 / App. B.3: Smoothed Particle Hydrodynamics, Listing 1.
    #[default]
    Sph,
    /// App. B.1/B.2: local density (3) and circular differences (6), Euler update (8).
    Circular,
}

/// Smoothing function W (Table B.3.1 "Kernel Function").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum KernelKind {
    /// Compact Gaussian (41); h = R_d / κ.
    #[default]
    Gaussian,
    /// Monaghan's cubic B-spline, support 2h; h = R_d / 2.
    CubicSpline,
    /// Wendland C2, support 2h; h = R_d / 2.
    Wendland,
}

/// How density is summed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DensityForm {
    /// Summation density (33).
    #[default]
    Summation,
    /// Normalised summation density (27), using the neighbours' broadcast ρ_j.
    Normalized,
}

/// State equation (37) and B.3 eq. (12).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Compressibility {
    /// Compressible: p = ρ R T.
    #[default]
    Gas,
    /// Incompressible by artificial compressibility: p = β((ρ/ρ0)^γ − 1).
    Liquid,
    /// Incompressible, linear form of B.3 eq. (12): p = β(ρ − ρ0).
    LiquidLinear,
}

/// Flow mode of Table 4: where physical viscosity acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FlowMode {
    /// No viscosity anywhere.
    #[default]
    Inviscid,
    /// Viscosity only between robots and obstacles (the e^(−Mμ) factor of (44)).
    Friction,
    /// Viscosity only among robots (the stress terms of (34)).
    Stress,
    /// Both.
    Both,
}

impl FlowMode {
    /// Whether the robot–robot viscous stress terms of (34) are active.
    pub fn robot_stress(self) -> bool {
        matches!(self, FlowMode::Stress | FlowMode::Both)
    }
    /// Whether the robot–obstacle no-slip factor e^(−Mμ) of (44) is active.
    pub fn wall_friction(self) -> bool {
        matches!(self, FlowMode::Friction | FlowMode::Both)
    }
}

/// What a robot with an empty support domain Ω_i does (the second branch of (48)).
///
/// docs/model.md §4.18 says why the default departs from the literal rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum IsolatedRule {
    /// (48) as written: V = 0 whenever Ω_i = ∅, body force or not.
    Stop,
    /// V = 0 when Ω_i = ∅ unless a body force of at least `isolated_force_min` acts; then
    /// the robot integrates v + a·Δt as one with neighbours would, and F over the
    /// neighbours heard damps all of it but the component toward their centroid (F = 0
    /// when none is heard).
    #[default]
    Guided,
    /// (48) with Ω_i read as the neighbours heard (the set r̄ and F are taken over, "the
    /// robot stops moving until it detects a neighbor"): V = F·V whenever anybody is
    /// heard, V = 0 when nobody is; no body-force threshold.
    Heard,
}

/// Parameters of one robot's Fluid Dynamics Layer.
///
/// Units follow the thesis: metres, seconds, unit mass. Every field is validated by
/// [`FluidParams::validate`]; none is trusted blindly by [`crate::step`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FluidParams {
    /// Controller model (Ch. 4 SPH or App. B.1 circular differences). Default `sph`.
    pub model: Model,
    /// Smoothing function W. Default Gaussian (41).
    pub kernel: KernelKind,
    /// κ of (41): h = R_d/κ. Must be > 0. Default 2 (unity degraded by 1.83 %).
    pub kappa: f64,
    /// Summation (33) or normalised (27) density. Default summation.
    pub density_form: DensityForm,
    /// Whether ρ_i includes the robot's own mass m_i·W(0). Default false: the thesis's
    /// Fig. 32 shows mean density going to zero once robots leave each other's R_d.
    pub self_density: bool,
    /// Gas or liquid, state equation (37). Default gas.
    pub compressibility: Compressibility,
    /// Flow mode of Table 4. Default inviscid.
    pub flow: FlowMode,
    /// R_c, communication radius [m]; radio range and the damping ratio of (48). > 0. Default 2.4.
    pub communication_radius: f64,
    /// R_d, deployment radius [m]: support-domain radius, R_d ≤ R_c. Default 1.6.
    pub deployment_radius: f64,
    /// R_s, obstacle sensing radius [m], k of (43). > 0. Default 0.8.
    pub sensing_radius: f64,
    /// m, the robot's artificial mass (33). > 0. Default 1.
    pub mass: f64,
    /// R, specific gas constant of (37). ≥ 0. Default 5.
    pub gas_constant: f64,
    /// T_amb, ambient temperature of (46). ≥ 0. Default 1.
    pub ambient_temperature: f64,
    /// Surface temperature as a multiple of T_amb, T_b/T_amb, that (46) approaches as
    /// d → 0 (Table 3 "Boundary Temperature"). ≥ 1: a surface colder than the robots would
    /// draw neighbours toward it. Default 2, "twice the ambient temperature" (Ch. 4.3.5);
    /// more than 2 also repels the robots behind the boundary ones.
    pub boundary_temperature_ratio: f64,
    /// β, stiffness constant of the liquid state equation (37)/(12). ≥ 0. Default 1.
    pub stiffness: f64,
    /// ρ0, rest (initial) density of the liquid (37). In [0.001, 1000]. Default 1.
    pub rest_density: f64,
    /// γ of (32)/(37). > 0. Default 7.
    pub gamma: f64,
    /// μ, dynamic viscosity (34), (44). ≥ 0. Default 0.
    pub viscosity: f64,
    /// M of (44): strength of viscosity on the tangential velocity at a wall. ≥ 0.
    /// The thesis gives no value; default 10, so that μ = 0.1 leaves e^−1 ≈ 37 % of it.
    pub wall_viscous_factor: f64,
    /// B_Π of the reduced artificial viscosity (35). ≥ 0. Default 1 ("typically around 1").
    pub artificial_viscosity: f64,
    /// V_max, speed limit (47) [m/s]. > 0. Default 4.
    pub max_speed: f64,
    /// a_max, acceleration limit (47) [m/s²]. > 0. Default 2.
    pub max_accel: f64,
    /// D, damping coefficient of (48)/(10). ≥ 0; +∞ (Table 6) allowed: no damping. Default 14.
    pub damping: f64,
    /// C, maximum nodal spacing of (48)/(10), in proportion to R_c. 0 < C ≤ 1. Default 1.
    pub max_nodal_spacing: f64,
    /// What a robot with an empty support domain does (48). Default `guided`; `stop` is
    /// the literal (48) with Ω_i the support domain, `heard` reads Ω_i as the neighbours
    /// heard (docs/model.md §4.18).
    pub isolated: IsolatedRule,
    /// Smallest guidance body force |f| [m/s²] that keeps a robot with an empty support
    /// domain moving under `isolated = "guided"`. The obstacle force (45) does not count.
    /// ≥ 0. Default 0.05: Listing 2's decaying injection force (10, −2)·0.94^k falls below
    /// it after 4.3 s, so injected nodes come to rest.
    pub isolated_force_min: f64,
    /// A, normal avoidance factor of (45). ≥ 0. Default 2.
    pub normal_avoidance: f64,
    /// B, approach bias of App. B eq. (9) [m]: k uses d' = d − B. 0 ≤ B < R_s. Default 0.
    pub approach_bias: f64,
    /// Δt, control period [s] of (40). > 0. Default 0.05.
    pub dt: f64,
}

impl Default for FluidParams {
    fn default() -> Self {
        FluidParams {
            model: Model::Sph,
            kernel: KernelKind::Gaussian,
            kappa: 2.0,
            density_form: DensityForm::Summation,
            self_density: false,
            compressibility: Compressibility::Gas,
            flow: FlowMode::Inviscid,
            communication_radius: 2.4,
            deployment_radius: 1.6,
            sensing_radius: 0.8,
            mass: 1.0,
            gas_constant: 5.0,
            ambient_temperature: 1.0,
            boundary_temperature_ratio: 2.0,
            stiffness: 1.0,
            rest_density: 1.0,
            gamma: 7.0,
            viscosity: 0.0,
            wall_viscous_factor: 10.0,
            artificial_viscosity: 1.0,
            max_speed: 4.0,
            max_accel: 2.0,
            damping: 14.0,
            max_nodal_spacing: 1.0,
            isolated: IsolatedRule::Guided,
            isolated_force_min: 0.05,
            normal_avoidance: 2.0,
            approach_bias: 0.0,
            dt: 0.05,
        }
    }
}

/// A parameter set that would make the controller meaningless, naming the parameter.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    /// NaN or ±∞ where a finite number is needed.
    #[error("parameter `{name}` must be a finite number, got {value}")]
    NotFinite { name: &'static str, value: f64 },
    /// Zero or negative where the value must be positive.
    #[error("parameter `{name}` must be > 0, got {value}")]
    NotPositive { name: &'static str, value: f64 },
    /// Negative where the value must be zero or more.
    #[error("parameter `{name}` must be >= 0, got {value}")]
    Negative { name: &'static str, value: f64 },
    /// Outside its physical range ([`RANGES`]).
    #[error("parameter `{name}` must be in {range}, got {value}")]
    OutOfRange {
        name: &'static str,
        value: f64,
        range: String,
    },
    /// A relation between parameters that does not hold.
    #[error("{0}")]
    Relation(String),
}

/// The physical range of one numeric parameter: what [`FluidParams::validate`] checks,
/// for the scenario loader, the CCL and every robot alike (docs/model.md, "Parameter
/// ranges"). Upper bounds sit far above any robot the thesis has in mind and keep the
/// arithmetic of (33)–(48) finite: a value past them is a typo or an attack.
#[derive(Debug, Clone, Copy)]
pub struct Range {
    /// The field of [`FluidParams`] (and the scenario's `fluid.*` key).
    pub name: &'static str,
    /// Reads the field.
    pub get: fn(&FluidParams) -> f64,
    /// Its unit, "" for a pure number.
    pub unit: &'static str,
    /// Smallest value; excluded when `above` is set.
    pub lo: f64,
    /// The value must be strictly greater than `lo`.
    pub above: bool,
    /// Largest value allowed (inclusive); `f64::INFINITY` only where ∞ has a meaning.
    pub hi: f64,
}

impl Range {
    const fn new(
        name: &'static str,
        get: fn(&FluidParams) -> f64,
        unit: &'static str,
        lo: f64,
        above: bool,
        hi: f64,
    ) -> Self {
        Range {
            name,
            get,
            unit,
            lo,
            above,
            hi,
        }
    }

    /// The range as the docs write it, e.g. `(0, 100] m/s`.
    pub fn describe(&self) -> String {
        let hi = if self.hi == f64::INFINITY {
            "∞".to_owned()
        } else {
            self.hi.to_string()
        };
        let open = if self.above { "(" } else { "[" };
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        format!("{open}{}, {hi}]{unit}", self.lo)
    }

    /// Whether `value` is in the range; the error names the parameter.
    pub fn check(&self, value: f64) -> Result<(), ParamError> {
        let name = self.name;
        if value.is_nan() || (value.is_infinite() && !(value == self.hi)) {
            return Err(ParamError::NotFinite { name, value });
        }
        let low = if self.above {
            value <= self.lo
        } else {
            value < self.lo
        };
        if low && self.lo == 0.0 {
            return Err(if self.above {
                ParamError::NotPositive { name, value }
            } else {
                ParamError::Negative { name, value }
            });
        }
        if low || value > self.hi {
            return Err(ParamError::OutOfRange {
                name,
                value,
                range: self.describe(),
            });
        }
        Ok(())
    }
}

/// Every numeric parameter's physical range, in the order of [`FluidParams`].
pub const RANGES: &[Range] = &[
    // h = R_d/κ: beyond 10 the kernel no longer reaches the neighbours within R_d.
    Range::new("kappa", |p| p.kappa, "", 0.0, true, 10.0),
    // A radio's range; past 1 km a swarm is no longer a fluid of neighbours.
    Range::new(
        "communication_radius",
        |p| p.communication_radius,
        "m",
        0.0,
        true,
        1000.0,
    ),
    Range::new(
        "deployment_radius",
        |p| p.deployment_radius,
        "m",
        0.0,
        true,
        1000.0,
    ),
    // Range sensors of swarm robots reach metres, a lidar 100 m at most.
    Range::new(
        "sensing_radius",
        |p| p.sensing_radius,
        "m",
        0.0,
        true,
        100.0,
    ),
    // Artificial unit mass (33); six decades around 1 keep ρ and 1/ρ finite.
    Range::new("mass", |p| p.mass, "", 1e-3, false, 1e3),
    Range::new("gas_constant", |p| p.gas_constant, "", 0.0, false, 1e4),
    Range::new(
        "ambient_temperature",
        |p| p.ambient_temperature,
        "",
        0.0,
        false,
        1e4,
    ),
    // ≥ 1: a surface colder than the robots would draw them toward it.
    Range::new(
        "boundary_temperature_ratio",
        |p| p.boundary_temperature_ratio,
        "",
        1.0,
        false,
        100.0,
    ),
    Range::new("stiffness", |p| p.stiffness, "", 0.0, false, 1e4),
    // A density of masses m ≥ 0.001: the six decades of `mass`. Below them ρ/ρ0 of any
    // real neighbourhood overflows (ρ/ρ0)^γ (37) and −βρ0 is no pull at all.
    Range::new("rest_density", |p| p.rest_density, "", 1e-3, false, 1e3),
    // (ρ/ρ0)^γ: Monaghan's water is 7; past 20 it overflows for ρ/ρ0 of a few.
    Range::new("gamma", |p| p.gamma, "", 0.0, true, 20.0),
    Range::new("viscosity", |p| p.viscosity, "", 0.0, false, 100.0),
    Range::new(
        "wall_viscous_factor",
        |p| p.wall_viscous_factor,
        "",
        0.0,
        false,
        1000.0,
    ),
    Range::new(
        "artificial_viscosity",
        |p| p.artificial_viscosity,
        "",
        0.0,
        false,
        100.0,
    ),
    // Faster than any ground robot or quadrotor of a swarm.
    Range::new("max_speed", |p| p.max_speed, "m/s", 0.0, true, 100.0),
    Range::new("max_accel", |p| p.max_accel, "m/s²", 0.0, true, 1000.0),
    // +∞ is Table 6's "no damping": (r̄/R_c)^∞ = 0 for r̄ < R_c.
    Range::new("damping", |p| p.damping, "", 0.0, false, f64::INFINITY),
    // C is a proportion of R_c.
    Range::new(
        "max_nodal_spacing",
        |p| p.max_nodal_spacing,
        "",
        0.0,
        true,
        1.0,
    ),
    Range::new(
        "isolated_force_min",
        |p| p.isolated_force_min,
        "m/s²",
        0.0,
        false,
        MAX_BODY_FORCE,
    ),
    Range::new(
        "normal_avoidance",
        |p| p.normal_avoidance,
        "",
        0.0,
        false,
        1000.0,
    ),
    Range::new("approach_bias", |p| p.approach_bias, "m", 0.0, false, 100.0),
    // A control period between 0.1 ms and 10 s.
    Range::new("dt", |p| p.dt, "s", 1e-4, false, 10.0),
];

/// Largest body force [m/s²] a guidance, an injection or an operator may give: that of
/// `max_accel`'s upper bound, past which a force only saturates (47).
pub const MAX_BODY_FORCE: f64 = 1000.0;
/// Largest coordinate [m] of a target or waypoint: 1000 km, beyond any world a scenario
/// can describe.
pub const MAX_COORDINATE: f64 = 1e6;

impl FluidParams {
    /// Smoothing length h = R_d/κ for the Gaussian (41); R_d/2 for the kernels whose
    /// support is 2h.
    pub fn smoothing_length(&self) -> f64 {
        match self.kernel {
            KernelKind::Gaussian => self.deployment_radius / self.kappa,
            KernelKind::CubicSpline | KernelKind::Wendland => self.deployment_radius / 2.0,
        }
    }

    /// Check every field against [`RANGES`] and the relations between them; the error
    /// names the first offending parameter.
    pub fn validate(&self) -> Result<(), ParamError> {
        for r in RANGES {
            r.check((r.get)(self))?;
        }
        if self.deployment_radius > self.communication_radius {
            return Err(ParamError::Relation(format!(
                "parameter `deployment_radius` (R_d = {}) must not exceed `communication_radius` (R_c = {})",
                self.deployment_radius, self.communication_radius
            )));
        }
        if self.approach_bias >= self.sensing_radius {
            return Err(ParamError::Relation(format!(
                "parameter `approach_bias` (B = {}) must be smaller than `sensing_radius` (R_s = {})",
                self.approach_bias, self.sensing_radius
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_table_5() {
        let p = FluidParams::default();
        p.validate().expect("defaults valid");
        assert_eq!(p.communication_radius, 2.4);
        assert_eq!(p.deployment_radius, 1.6);
        assert_eq!(p.sensing_radius, 0.8);
        assert_eq!(p.gas_constant, 5.0);
        assert_eq!(p.damping, 14.0);
        assert_eq!(p.smoothing_length(), 0.8);
    }

    #[test]
    fn validation_names_the_parameter() {
        let p = FluidParams {
            gas_constant: f64::NAN,
            ..Default::default()
        };
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("gas_constant"), "{e}");

        let p = FluidParams {
            deployment_radius: 3.0,
            ..Default::default()
        };
        let e = p.validate().unwrap_err().to_string();
        assert!(
            e.contains("deployment_radius") && e.contains("communication_radius"),
            "{e}"
        );

        let p = FluidParams {
            kappa: 0.0,
            ..Default::default()
        };
        assert!(matches!(
            p.validate(),
            Err(ParamError::NotPositive { name: "kappa", .. })
        ));

        let p = FluidParams {
            viscosity: -1.0,
            ..Default::default()
        };
        assert!(matches!(
            p.validate(),
            Err(ParamError::Negative {
                name: "viscosity",
                ..
            })
        ));
    }

    /// The defaults with the field of `r` set to `v`.
    fn with(r: &Range, v: f64) -> FluidParams {
        // Keep the relations true so that only the range decides.
        let mut p = FluidParams {
            communication_radius: 1000.0,
            sensing_radius: 100.0,
            ..Default::default()
        };
        match r.name {
            "kappa" => p.kappa = v,
            "communication_radius" => {
                p.communication_radius = v;
                p.deployment_radius = v.min(1.6);
            }
            "deployment_radius" => p.deployment_radius = v,
            "sensing_radius" => p.sensing_radius = v,
            "mass" => p.mass = v,
            "gas_constant" => p.gas_constant = v,
            "ambient_temperature" => p.ambient_temperature = v,
            "boundary_temperature_ratio" => p.boundary_temperature_ratio = v,
            "stiffness" => p.stiffness = v,
            "rest_density" => p.rest_density = v,
            "gamma" => p.gamma = v,
            "viscosity" => p.viscosity = v,
            "wall_viscous_factor" => p.wall_viscous_factor = v,
            "artificial_viscosity" => p.artificial_viscosity = v,
            "max_speed" => p.max_speed = v,
            "max_accel" => p.max_accel = v,
            "damping" => p.damping = v,
            "max_nodal_spacing" => p.max_nodal_spacing = v,
            "isolated_force_min" => p.isolated_force_min = v,
            "normal_avoidance" => p.normal_avoidance = v,
            "approach_bias" => p.approach_bias = v,
            "dt" => p.dt = v,
            other => panic!("no setter for {other}"),
        }
        assert_eq!((r.get)(&p).to_bits(), v.to_bits(), "{}", r.name);
        p
    }

    #[test]
    fn every_range_takes_its_ends_and_refuses_past_them() {
        assert_eq!(RANGES.len(), 22, "a numeric field without a range");
        for r in RANGES {
            // Positive controls: the ends that belong to the range, and a value inside.
            let inside = if r.hi.is_finite() {
                (r.lo + r.hi) / 2.0
            } else {
                r.lo + 1.0
            };
            let mut good = vec![inside];
            if r.name != "approach_bias" {
                good.push(r.hi);
            }
            if !r.above {
                good.push(r.lo);
            }
            for v in good {
                assert!(with(r, v).validate().is_ok(), "{} = {v} refused", r.name);
            }
            // Past each end, and the attack's 1e308 (and 1e-308 below a positive floor).
            let mut bad = vec![r.lo - r.lo.abs().max(1.0) * 0.5, f64::NAN];
            if r.above {
                bad.push(r.lo);
            }
            if r.hi.is_finite() {
                bad.extend([r.hi * 1.01, 1e308, f64::INFINITY]);
            }
            if r.lo > 0.0 {
                bad.push(1e-308);
            }
            for v in bad {
                let e = with(r, v)
                    .validate()
                    .expect_err(&format!("{} = {v}", r.name));
                assert!(e.to_string().contains(r.name), "{e}");
            }
        }
        let speed = RANGES
            .iter()
            .find(|r| r.name == "max_speed")
            .expect("a range");
        let e = with(speed, 1e308).validate().unwrap_err().to_string();
        assert!(
            e.starts_with("parameter `max_speed` must be in (0, 100] m/s, got 1000"),
            "{e}"
        );
    }

    #[test]
    fn a_rest_density_of_1e_308_is_refused_by_name_and_the_corridors_is_kept() {
        let liquid = |rho0: f64| FluidParams {
            compressibility: Compressibility::LiquidLinear,
            rest_density: rho0,
            ..Default::default()
        };
        // Positive controls: fig20-incompressible-corridor's 0.5 and the floor itself.
        for ok in [0.5, 1e-3, 1e3] {
            assert!(liquid(ok).validate().is_ok(), "rest_density = {ok}");
        }
        for bad in [1e-308, 9.9e-4, 0.0, -1.0] {
            let e = liquid(bad).validate().expect_err("below the floor");
            assert!(
                e.to_string()
                    .starts_with("parameter `rest_density` must be in [0.001, 1000]"),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn the_models_docs_show_every_range_as_the_table_has_it() {
        let doc = include_str!("../../../docs/model.md");
        for r in RANGES {
            let row = doc
                .lines()
                .find(|l| l.starts_with(&format!("| `{}` |", r.name)))
                .unwrap_or_else(|| panic!("docs/model.md has no row for `{}`", r.name));
            let shown = if r.name == "damping" {
                "[0, ∞]".to_owned()
            } else {
                r.describe()
            };
            assert!(row.contains(&shown), "`{}`: {shown} not in {row}", r.name);
        }
    }

    #[test]
    fn infinite_damping_is_allowed_nan_is_not() {
        let mut p = FluidParams {
            damping: f64::INFINITY,
            ..Default::default()
        };
        p.validate().expect("D = inf is Table 6's setting");
        p.damping = f64::NAN;
        assert!(p.validate().is_err());
    }
}
