//! `[ccl]`: what the central Collective Control Layer (`ccl-operator serve`) does on its
//! own during a run — timed parameter changes (`[[ccl.at]]`) and adaptive deployment
//! (`[ccl.deployment]`, thesis Table 4 "Deployment Mode", Listing 2).
//!
//! ```toml
//! [[ccl.at]]                      # at t = 20 s of sim time, send this command
//! t = 20.0
//! cmd = "set"                     # any command of the CCL API (docs/operator.md)
//! param = "compressibility"
//! value = "liquid"
//!
//! [ccl.deployment]
//! mode = "adaptive"               # or "invariant" (default): the robot count stays fixed
//! entrances = [[1.0, 10.0]]       # Listing 2 step 1
//! lambda = 7                      # inject while fewer than λ nodes are within R_d (step 6)
//! epsilon = 0.1                   # stop when new nodes arrive slower than ε per s (step 8)
//! epsilon_window = 5.0            # s of sim time that rate is taken over
//! budget = 100                    # nodes available for injection
//! injection_force = [10.0, -2.0]  # optional direct body force of a new node ...
//! injection_reduction = 0.94      # ... reduced by FR per tick (Table 5)
//! ```

use fluidswarm_fdl::FluidParams;
use fluidswarm_protocol::CclCommand;
use serde::{Deserialize, Serialize};

use crate::error::ScenarioError;

/// `[ccl]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CclSpec {
    /// `[[ccl.at]]`: commands sent at given sim times, in the order written. Default none.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub at: Vec<TimedChange>,
    /// `[ccl.deployment]`: invariant (default) or adaptive deployment.
    pub deployment: DeploymentSpec,
}

/// One `[[ccl.at]]` entry: `t` plus the fields of a [`CclCommand`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimedChange {
    /// Sim time [s] at which the command is applied. ≥ 0, finite.
    pub t: f64,
    /// The command, as in the JSON API (`cmd = "set"`, `param`, `value`, …).
    #[serde(flatten)]
    pub command: CclCommand,
}

/// Table 4 "Deployment Mode".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeploymentMode {
    /// The robot count stays at `robots.count`. Default.
    #[default]
    Invariant,
    /// Listing 2: new robot processes are injected at the entrances.
    Adaptive,
}

/// `[ccl.deployment]`: Listing 2's parameters. The initial velocity (u0, v0) of an
/// injected node is `robots.initial_velocity`: world-sim gives it to every body it admits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DeploymentSpec {
    /// `invariant` | `adaptive`. Default `invariant`.
    pub mode: DeploymentMode,
    /// Deployment locations `[x, y]` (Listing 2 step 1). Adaptive mode needs at least one;
    /// each inside the bounds and outside every obstacle.
    pub entrances: Vec<[f64; 2]>,
    /// λ: a node is injected at an entrance while fewer than λ nodes are within R_d of it
    /// (Listing 2 step 6; Table 5: 7). > 0.
    pub lambda: f64,
    /// ε [nodes/s]: injection stops for good once the number of deployed nodes grew
    /// slower than ε over the last `epsilon_window` (Listing 2 step 8). ≥ 0; 0 stops only
    /// when the count falls. Default 0.1.
    pub epsilon: f64,
    /// The Δt of Listing 2 step 8 [s of sim time] over which that rate is taken: one tick
    /// would always read 0 between two injections. > 0. Default 5.
    pub epsilon_window: f64,
    /// Most nodes injected in the whole run (the "available sensors"). ≤ 1 000 000
    /// (`MAX_ROBOTS`); on the bus, with `robots.count`, ≤ 10 000 (`MAX_BUS_ROBOTS`).
    /// Default 100.
    pub budget: u32,
    /// Sim time [s] from which injection runs. ≥ 0. Default 0.
    pub start: f64,
    /// Direct body force f0 given to each injected node (the thesis's "injection force",
    /// App. B.2) on top of nothing else: it replaces that node's guidance until it has
    /// decayed. Default none (the node runs the swarm's guidance from the start).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub injection_force: Option<[f64; 2]>,
    /// FR of the injection force, f(t) = FR^(t/Δt)·f0. In (0, 1). Default 0.94 (Table 5).
    pub injection_reduction: f64,
    /// Injected nodes are placed up to this far from the entrance [m] (deterministic
    /// spiral), so two never share a point. ≥ 0. Default 0.1.
    pub spawn_jitter: f64,
    /// An injected node that world-sim has not admitted after this many seconds is given
    /// up (counted as a failed injection). > 0. Default 15.
    pub join_timeout_s: f64,
    /// When injection ends (Listing 2 step 8 or App. B.2.4). Default `epsilon`.
    pub rule: InjectionRule,
    /// How often the CCL decides [s of sim time]; in lockstep it takes part in the world's
    /// round only at those ticks. ≥ Δt. Default 0.05 (every tick at Δt = 0.05).
    pub period: f64,
}

/// How adaptive deployment ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InjectionRule {
    /// Listing 2 step 8: once fewer than ε new nodes per second arrived over
    /// `epsilon_window`, injection stops for good (Sim 1.x).
    #[default]
    Epsilon,
    /// App. B.2.4: hold the density level at the entrances for the whole run — a node is
    /// injected whenever fewer than λ are within R_d of one, so injection pauses while the
    /// entrance is full and resumes when nodes are lost (B.2.6–B.2.11). Only the budget
    /// ends it.
    Hold,
}

impl Default for DeploymentSpec {
    fn default() -> Self {
        DeploymentSpec {
            mode: DeploymentMode::Invariant,
            entrances: Vec::new(),
            lambda: 7.0,
            epsilon: 0.1,
            epsilon_window: 5.0,
            budget: 100,
            start: 0.0,
            injection_force: None,
            injection_reduction: 0.94,
            spawn_jitter: 0.1,
            join_timeout_s: 15.0,
            rule: InjectionRule::Epsilon,
            period: 0.05,
        }
    }
}

/// The names a `set`/`unset` may use: the `fluid.*` keys of a scenario (every
/// [`FluidParams`] field but `dt`, the world's control period).
pub fn fluid_param_names() -> Vec<String> {
    match toml::Value::try_from(FluidParams::default()) {
        Ok(toml::Value::Table(t)) => t.keys().filter(|k| *k != "dt").cloned().collect(),
        _ => Vec::new(),
    }
}

fn invalid(key: impl Into<String>, message: impl Into<String>) -> ScenarioError {
    ScenarioError::invalid(key, message)
}

impl CclSpec {
    /// Check every value; `bounds` and `inside_obstacle` place the entrances.
    pub(crate) fn validate(
        &self,
        bounds: Option<[f64; 4]>,
        inside_obstacle: &dyn Fn([f64; 2]) -> Option<usize>,
    ) -> Result<(), ScenarioError> {
        let names = fluid_param_names();
        for (i, c) in self.at.iter().enumerate() {
            let key = format!("ccl.at[{i}]");
            if !(c.t.is_finite() && c.t >= 0.0) {
                return Err(invalid(
                    format!("{key}.t"),
                    format!("must be a finite time >= 0, got {}", c.t),
                ));
            }
            if c.command.is_query() {
                return Err(invalid(
                    format!("{key}.cmd"),
                    format!(
                        "`{}` changes nothing; a timed change must",
                        c.command.name()
                    ),
                ));
            }
            c.command.check().map_err(|e| invalid(&key, e))?;
            if let CclCommand::Set { param, .. } | CclCommand::Unset { param, .. } = &c.command {
                if !names.iter().any(|n| n == param) {
                    return Err(invalid(
                        format!("{key}.param"),
                        format!("unknown parameter `{param}`; the `fluid.*` keys are allowed"),
                    ));
                }
            }
        }
        let d = &self.deployment;
        let finite = |k: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(invalid(
                    format!("ccl.deployment.{k}"),
                    format!("must be finite, got {v}"),
                ))
            }
        };
        finite("lambda", d.lambda)?;
        if d.lambda <= 0.0 {
            return Err(invalid("ccl.deployment.lambda", "must be > 0"));
        }
        finite("epsilon", d.epsilon)?;
        if d.epsilon < 0.0 {
            return Err(invalid("ccl.deployment.epsilon", "must be >= 0"));
        }
        finite("epsilon_window", d.epsilon_window)?;
        if d.epsilon_window <= 0.0 {
            return Err(invalid("ccl.deployment.epsilon_window", "must be > 0"));
        }
        if d.budget > crate::MAX_ROBOTS {
            return Err(invalid(
                "ccl.deployment.budget",
                format!("must be <= {}, got {}", crate::MAX_ROBOTS, d.budget),
            ));
        }
        finite("start", d.start)?;
        if d.start < 0.0 {
            return Err(invalid("ccl.deployment.start", "must be >= 0"));
        }
        if let Some(f) = d.injection_force {
            finite("injection_force", f[0])?;
            finite("injection_force", f[1])?;
            let m = f[0].hypot(f[1]);
            if m > fluidswarm_fdl::MAX_BODY_FORCE {
                return Err(invalid(
                    "ccl.deployment.injection_force",
                    format!(
                        "must be at most {} m/s² in magnitude, got {m}",
                        fluidswarm_fdl::MAX_BODY_FORCE
                    ),
                ));
            }
        }
        finite("injection_reduction", d.injection_reduction)?;
        if !(d.injection_reduction > 0.0 && d.injection_reduction < 1.0) {
            return Err(invalid(
                "ccl.deployment.injection_reduction",
                format!(
                    "must be in (0, 1) so the injection force dies out, got {}",
                    d.injection_reduction
                ),
            ));
        }
        finite("spawn_jitter", d.spawn_jitter)?;
        if d.spawn_jitter < 0.0 {
            return Err(invalid("ccl.deployment.spawn_jitter", "must be >= 0"));
        }
        finite("join_timeout_s", d.join_timeout_s)?;
        if d.join_timeout_s <= 0.0 {
            return Err(invalid("ccl.deployment.join_timeout_s", "must be > 0"));
        }
        finite("period", d.period)?;
        if d.period <= 0.0 {
            return Err(invalid("ccl.deployment.period", "must be > 0"));
        }
        if d.mode == DeploymentMode::Adaptive && d.entrances.is_empty() {
            return Err(invalid(
                "ccl.deployment.entrances",
                "adaptive deployment needs at least one entrance",
            ));
        }
        for (i, e) in d.entrances.iter().enumerate() {
            let key = format!("ccl.deployment.entrances[{i}]");
            finite("entrances", e[0])?;
            finite("entrances", e[1])?;
            if let Some(b) = bounds {
                if !(e[0] > b[0] && e[0] < b[2] && e[1] > b[1] && e[1] < b[3]) {
                    return Err(invalid(
                        key,
                        format!("{e:?} is not inside world.bounds {b:?}"),
                    ));
                }
            }
            if let Some(k) = inside_obstacle(*e) {
                return Err(invalid(
                    key,
                    format!("{e:?} is inside world.obstacles[{k}]"),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use crate::Scenario;

    use super::*;

    const BASE: &str = r#"
duration = 10.0
[world]
bounds = [0.0, 0.0, 10.0, 10.0]
[[world.obstacles]]
shape = "circle"
center = [8.0, 8.0]
radius = 0.5
"#;

    fn load(extra: &str) -> Result<Scenario, ScenarioError> {
        Scenario::from_toml_str(&format!("{BASE}{extra}"), Path::new("."), "s.toml", &[])
    }

    #[test]
    fn defaults_are_invariant_without_timed_changes() -> Result<(), ScenarioError> {
        let s = load("")?;
        assert_eq!(s.ccl, CclSpec::default());
        assert_eq!(s.ccl.deployment.mode, DeploymentMode::Invariant);
        Ok(())
    }

    #[test]
    fn timed_changes_and_deployment_parse_and_round_trip() -> Result<(), ScenarioError> {
        let s = load(
            r#"
[[ccl.at]]
t = 2.0
cmd = "set"
param = "compressibility"
value = "liquid"
[[ccl.at]]
t = 3.0
cmd = "waypoints"
points = [[9.0, 9.0]]
[ccl.deployment]
mode = "adaptive"
entrances = [[1.0, 5.0]]
lambda = 3
injection_force = [10.0, -2.0]
"#,
        )?;
        assert_eq!(s.ccl.at.len(), 2);
        assert_eq!(s.ccl.at[0].t, 2.0);
        assert!(
            matches!(&s.ccl.at[0].command, CclCommand::Set { param, .. } if param == "compressibility")
        );
        assert_eq!(s.ccl.deployment.lambda, 3.0);
        let back = Scenario::from_toml_str(&s.to_toml_string(), Path::new("."), "", &[])?;
        assert_eq!(back, s);
        Ok(())
    }

    #[test]
    fn bad_ccl_sections_name_the_key() {
        for (extra, key) in [
            (
                "[[ccl.at]]\nt = -1.0\ncmd = \"inject\"\non = true\n",
                "ccl.at[0].t",
            ),
            (
                "[[ccl.at]]\nt = 1.0\ncmd = \"set\"\nparam = \"gas_constnt\"\nvalue = 1\n",
                "gas_constnt",
            ),
            (
                "[[ccl.at]]\nt = 1.0\ncmd = \"set\"\nparam = \"dt\"\nvalue = 1\n",
                "`dt`",
            ),
            ("[[ccl.at]]\nt = 1.0\ncmd = \"status\"\n", "ccl.at[0].cmd"),
            (
                "[[ccl.at]]\nt = 1.0\ncmd = \"waypoints\"\npoints = []\n",
                "ccl.at[0]",
            ),
            ("[ccl.deployment]\nmode = \"adaptive\"\n", "entrances"),
            (
                "[ccl.deployment]\nentrances = [[8.0, 8.0]]\n",
                "obstacles[0]",
            ),
            ("[ccl.deployment]\nentrances = [[50.0, 5.0]]\n", "bounds"),
            (
                "[ccl.deployment]\ninjection_reduction = 1.0\n",
                "injection_reduction",
            ),
            ("[ccl.deployment]\nlamda = 3\n", "lamda"),
        ] {
            let e = load(extra).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(key), "{extra}: {e}");
        }
    }
}
