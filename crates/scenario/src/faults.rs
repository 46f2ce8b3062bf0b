//! `[[faults]]`: process faults that swarm-launch injects into a run at sim times — the
//! failures a real deployment meets. (Radio faults — loss bursts, latency changes — are
//! world changes and live in `[[events]]` as `action = "radio"`.)
//!
//! Process faults act on real processes, so they are as repeatable as the machine's
//! scheduling is: the robots they pick are seeded, the moment they hit is the first
//! progress sample at or after `t`.
//!
//! ```toml
//! [[faults]]
//! t = 10.0
//! kind = "kill"                 # SIGKILL robot processes: these ids …
//! robots = [3, 7]
//!
//! [[faults]]
//! t = 12.0
//! kind = "kill"
//! fraction = 0.1                # … or this share of the live ones, chosen by the seed
//! restart_after = 3.0           # optional: replacements with the same ids, 3 s later
//!
//! [[faults]]
//! t = 15.0
//! kind = "freeze"               # SIGSTOP, then SIGCONT after `seconds` of wall time
//! robots = [5]
//! seconds = 2.0
//!
//! [[faults]]
//! t = 20.0
//! kind = "restart"              # SIGKILL a service and start it again after `seconds`
//! process = "world-sim"         # or "ccl-operator"
//! seconds = 1.0
//! ```

use serde::{Deserialize, Serialize};

use crate::error::ScenarioError;

/// Which service a `restart` fault hits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Service {
    WorldSim,
    CclOperator,
}

/// One `[[faults]]` entry, selected by its `kind` key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FaultSpec {
    /// SIGKILL robot processes.
    Kill {
        /// Sim time [s], finite, ≥ 0.
        t: f64,
        /// These robot ids (those still running).
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        robots: Vec<u32>,
        /// Or this fraction in (0, 1] of the running robots, chosen with the seed.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        fraction: Option<f64>,
        /// Start replacement processes with the same ids this many wall seconds later
        /// (they rejoin at their spawn point). Default: the robots stay dead.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        restart_after: Option<f64>,
    },
    /// SIGSTOP robot processes, SIGCONT them `seconds` later (a frozen node that comes
    /// back).
    Freeze {
        t: f64,
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        robots: Vec<u32>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        fraction: Option<f64>,
        /// Wall time frozen [s], > 0.
        seconds: f64,
    },
    /// SIGKILL a service and start it again `seconds` later.
    Restart {
        t: f64,
        process: Service,
        /// Wall time down [s], ≥ 0.
        seconds: f64,
    },
}

impl FaultSpec {
    /// Sim time of the fault [s].
    pub fn t(&self) -> f64 {
        match self {
            FaultSpec::Kill { t, .. }
            | FaultSpec::Freeze { t, .. }
            | FaultSpec::Restart { t, .. } => *t,
        }
    }

    /// The `kind` name as written in the file.
    pub fn kind(&self) -> &'static str {
        match self {
            FaultSpec::Kill { .. } => "kill",
            FaultSpec::Freeze { .. } => "freeze",
            FaultSpec::Restart { .. } => "restart",
        }
    }
}

/// Check the faults of a scenario with `count` robots.
pub(crate) fn validate(faults: &[FaultSpec], count: u32) -> Result<(), ScenarioError> {
    for (i, f) in faults.iter().enumerate() {
        let key = |field: &str| format!("faults[{i}].{field}");
        let t = f.t();
        if !(t.is_finite() && t >= 0.0) {
            return Err(ScenarioError::invalid(
                key("t"),
                format!("must be a finite time >= 0, got {t}"),
            ));
        }
        let targets = |robots: &Vec<u32>, fraction: &Option<f64>| -> Result<(), ScenarioError> {
            match (robots.is_empty(), fraction) {
                (true, None) => Err(ScenarioError::invalid(
                    key("robots"),
                    "name the robots (`robots = [ids]`) or a `fraction` of them",
                )),
                (false, Some(_)) => Err(ScenarioError::invalid(
                    key("fraction"),
                    "give either `robots` or `fraction`, not both",
                )),
                (_, Some(p)) if !(p.is_finite() && *p > 0.0 && *p <= 1.0) => Err(
                    ScenarioError::invalid(key("fraction"), format!("must be in (0, 1], got {p}")),
                ),
                _ => match robots.iter().find(|&&id| id >= count) {
                    Some(id) => Err(ScenarioError::invalid(
                        key("robots"),
                        format!("robot {id} does not exist (robots.count = {count})"),
                    )),
                    None => Ok(()),
                },
            }
        };
        match f {
            FaultSpec::Kill {
                robots,
                fraction,
                restart_after,
                ..
            } => {
                targets(robots, fraction)?;
                if let Some(r) = restart_after {
                    if !(r.is_finite() && *r >= 0.0) {
                        return Err(ScenarioError::invalid(
                            key("restart_after"),
                            format!("must be >= 0, got {r}"),
                        ));
                    }
                }
            }
            FaultSpec::Freeze {
                robots,
                fraction,
                seconds,
                ..
            } => {
                targets(robots, fraction)?;
                if !(seconds.is_finite() && *seconds > 0.0) {
                    return Err(ScenarioError::invalid(
                        key("seconds"),
                        format!("must be > 0, got {seconds}"),
                    ));
                }
            }
            FaultSpec::Restart { seconds, .. } => {
                if !(seconds.is_finite() && *seconds >= 0.0) {
                    return Err(ScenarioError::invalid(
                        key("seconds"),
                        format!("must be >= 0, got {seconds}"),
                    ));
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use crate::Scenario;

    use super::*;

    const BASE: &str =
        "duration = 30.0\n[world]\nbounds = [0.0, 0.0, 10.0, 10.0]\n[robots]\ncount = 10\n";

    fn load(extra: &str, sets: &[String]) -> Result<Scenario, ScenarioError> {
        Scenario::from_toml_str(&format!("{BASE}{extra}"), Path::new("."), "f.toml", sets)
    }

    #[test]
    fn faults_parse_round_trip_and_come_from_the_command_line() {
        let s = load(
            "[[faults]]\nt = 5.0\nkind = \"kill\"\nrobots = [1, 2]\n\
             [[faults]]\nt = 6.0\nkind = \"freeze\"\nfraction = 0.2\nseconds = 1.5\n\
             [[faults]]\nt = 7.0\nkind = \"restart\"\nprocess = \"ccl-operator\"\nseconds = 1.0\n",
            &[],
        )
        .expect("valid");
        assert_eq!(s.faults.len(), 3);
        assert_eq!(s.faults[1].kind(), "freeze");
        let again =
            Scenario::from_toml_str(&s.to_toml_string(), Path::new("."), "", &[]).expect("again");
        assert_eq!(again.faults, s.faults);
        let cli = load(
            "",
            &[
                "faults=[{t = 3.0, kind = \"restart\", process = \"world-sim\", seconds = 2.0}]"
                    .to_string(),
            ],
        )
        .expect("from --set");
        assert_eq!(
            cli.faults,
            vec![FaultSpec::Restart {
                t: 3.0,
                process: Service::WorldSim,
                seconds: 2.0
            }]
        );
    }

    #[test]
    fn bad_faults_are_refused_naming_the_key() {
        let cases = [
            ("[[faults]]\nt = 1.0\nkind = \"kill\"\n", "faults[0].robots"),
            ("[[faults]]\nt = 1.0\nkind = \"kill\"\nrobots = [99]\n", "faults[0].robots"),
            ("[[faults]]\nt = 1.0\nkind = \"kill\"\nfraction = 1.5\n", "faults[0].fraction"),
            ("[[faults]]\nt = -1.0\nkind = \"kill\"\nrobots = [1]\n", "faults[0].t"),
            ("[[faults]]\nt = 1.0\nkind = \"freeze\"\nrobots = [1]\nseconds = 0.0\n", "faults[0].seconds"),
            ("[[faults]]\nt = 1.0\nkind = \"melt\"\n", "melt"),
            ("[[faults]]\nt = 1.0\nkind = \"restart\"\nprocess = \"robot-node\"\nseconds = 1.0\n", "robot-node"),
        ];
        for (text, needle) in cases {
            let e = load(text, &[]).expect_err(text);
            assert!(e.to_string().contains(needle), "{needle}: {e}");
        }
    }
}
