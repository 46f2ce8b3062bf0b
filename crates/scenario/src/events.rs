//! `[[events]]`: changes of the world at given sim times — robots destroyed, obstacles
//! removed or added, terrain levelled (thesis Sim 1.3: "the obstacle in the middle is
//! destroyed along with 3 surrounding nodes at t = 60 s"; App. B.2 Fig. B.2.9: "some hills
//! collapse, destroying 14 nodes").
//!
//! world-sim applies an event at the start of the first tick whose time is ≥ `t`, before
//! that tick's frames, in file order; the in-process oracle does the same, so a bus run
//! and the oracle stay identical. Destroyed robots lose their body and their processes
//! are told to stop (`robot/<id>/stop`).
//!
//! ```toml
//! [[events]]
//! t = 60.0
//! action = "destroy"                  # the robots inside `region` …
//! region = [20.0, 8.0, 24.0, 12.0]    # … [xmin, ymin, xmax, ymax]
//! max = 3                             # optional: at most this many, nearest the centre
//!
//! [[events]]
//! t = 60.0
//! action = "remove_obstacle"
//! obstacle = 0                        # index into world.obstacles (added ones follow)
//!
//! [[events]]
//! t = 30.0
//! action = "add_obstacle"
//! obstacle = { shape = "circle", center = [10.0, 5.0], radius = 1.0 }
//!
//! [[events]]
//! t = 100.0
//! action = "flatten"                  # the terrain in `region` becomes level ground
//! region = [20.0, 8.0, 24.0, 12.0]
//!
//! [[events]]                          # a radio fault: a loss burst with extra latency …
//! t = 20.0
//! action = "radio"
//! loss = 0.6                          # any of loss, latency_ticks, noise_std
//! latency_ticks = 3
//!
//! [[events]]                          # … until t = 25 s
//! t = 25.0
//! action = "radio"
//! loss = 0.0
//! latency_ticks = 0
//! ```

use serde::{Deserialize, Serialize};

use crate::error::ScenarioError;
use crate::spec::ObstacleSpec;

/// One `[[events]]` entry, selected by its `action` key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "action", rename_all = "snake_case", deny_unknown_fields)]
pub enum EventSpec {
    /// Destroy the robots inside `region` (node failure): their bodies are removed and
    /// their processes stopped.
    Destroy {
        /// Sim time [s]. ≥ 0, finite.
        t: f64,
        /// `[xmin, ymin, xmax, ymax]` [m], xmin < xmax and ymin < ymax (closed).
        region: [f64; 4],
        /// At most this many robots, those nearest the region's centre (ties by id).
        /// Default: all inside.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        max: Option<u32>,
    },
    /// Remove an obstacle: `obstacle` indexes `world.obstacles`, then the obstacles added
    /// by earlier `add_obstacle` events in file order (`world.obstacles.len()` is the
    /// first added one).
    RemoveObstacle {
        /// Sim time [s]. ≥ 0, finite.
        t: f64,
        /// Index of the obstacle.
        obstacle: usize,
    },
    /// Add an obstacle (same keys as a `[[world.obstacles]]` entry). Robots already
    /// inside it keep their place but cannot move deeper in.
    AddObstacle {
        /// Sim time [s]. ≥ 0, finite.
        t: f64,
        /// The shape.
        obstacle: ObstacleSpec,
    },
    /// Change the radio from now on (fault injection: loss bursts, latency changes):
    /// each given field replaces the `[radio]` value of the same name; the others stay.
    Radio {
        /// Sim time [s]. ≥ 0, finite.
        t: f64,
        /// Loss probability in [0, 1].
        #[serde(default, skip_serializing_if = "Option::is_none")]
        loss: Option<f64>,
        /// Delivery latency [ticks], ≤ 100.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        latency_ticks: Option<u32>,
        /// Standard deviation of the relative-position noise [m], ≥ 0.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        noise_std: Option<f64>,
    },
    /// Level the terrain inside `region`: its slope obstacles disappear (a collapsed hill).
    Flatten {
        /// Sim time [s]. ≥ 0, finite.
        t: f64,
        /// `[xmin, ymin, xmax, ymax]` [m], xmin < xmax and ymin < ymax.
        region: [f64; 4],
    },
}

impl EventSpec {
    /// Sim time of the event [s].
    pub fn t(&self) -> f64 {
        match self {
            EventSpec::Destroy { t, .. }
            | EventSpec::RemoveObstacle { t, .. }
            | EventSpec::AddObstacle { t, .. }
            | EventSpec::Radio { t, .. }
            | EventSpec::Flatten { t, .. } => *t,
        }
    }

    /// The `action` name as written in the file.
    pub fn action(&self) -> &'static str {
        match self {
            EventSpec::Destroy { .. } => "destroy",
            EventSpec::RemoveObstacle { .. } => "remove_obstacle",
            EventSpec::AddObstacle { .. } => "add_obstacle",
            EventSpec::Radio { .. } => "radio",
            EventSpec::Flatten { .. } => "flatten",
        }
    }

    /// The tick at which the event applies: the first tick k with k·dt ≥ t (a small
    /// tolerance absorbs rounding, so t = 60 with dt = 0.05 is tick 1200).
    pub fn tick(&self, dt: f64) -> u64 {
        let k = (self.t() / dt - 1e-9).ceil();
        if k.is_finite() && k > 0.0 {
            k as u64
        } else {
            0
        }
    }
}

fn invalid(key: String, message: impl Into<String>) -> ScenarioError {
    ScenarioError::invalid(key, message)
}

fn region_ok(key: String, r: &[f64; 4]) -> Result<(), ScenarioError> {
    if !(r.iter().all(|v| v.is_finite()) && r[0] < r[2] && r[1] < r[3]) {
        return Err(invalid(
            key,
            format!("must be [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax, got {r:?}"),
        ));
    }
    Ok(())
}

/// Check the events of a scenario with `obstacles` initial obstacles and a terrain or not.
pub(crate) fn validate(
    events: &[EventSpec],
    obstacles: usize,
    has_terrain: bool,
) -> Result<(), ScenarioError> {
    let mut count = obstacles;
    for (i, e) in events.iter().enumerate() {
        let key = |field: &str| format!("events[{i}].{field}");
        let t = e.t();
        if !(t.is_finite() && t >= 0.0) {
            return Err(invalid(
                key("t"),
                format!("must be a finite time >= 0, got {t}"),
            ));
        }
        match e {
            EventSpec::Destroy { region, .. } => region_ok(key("region"), region)?,
            EventSpec::Radio {
                loss,
                latency_ticks,
                noise_std,
                ..
            } => {
                if loss.is_none() && latency_ticks.is_none() && noise_std.is_none() {
                    return Err(invalid(
                        key("action"),
                        "`radio` needs at least one of loss, latency_ticks, noise_std",
                    ));
                }
                if let Some(p) = loss {
                    if !(p.is_finite() && (0.0..=1.0).contains(p)) {
                        return Err(invalid(key("loss"), format!("must be in [0, 1], got {p}")));
                    }
                }
                if let Some(l) = latency_ticks {
                    if *l > crate::MAX_LATENCY_TICKS {
                        return Err(invalid(
                            key("latency_ticks"),
                            format!("must be <= {}, got {l}", crate::MAX_LATENCY_TICKS),
                        ));
                    }
                }
                if let Some(s) = noise_std {
                    if !(s.is_finite() && *s >= 0.0) {
                        return Err(invalid(
                            key("noise_std"),
                            format!("must be a finite number >= 0, got {s}"),
                        ));
                    }
                }
            }
            EventSpec::Flatten { region, .. } => {
                region_ok(key("region"), region)?;
                if !has_terrain {
                    return Err(invalid(
                        key("action"),
                        "`flatten` needs a [world.terrain] to level",
                    ));
                }
            }
            EventSpec::RemoveObstacle { obstacle, .. } => {
                if *obstacle >= count {
                    return Err(invalid(
                        key("obstacle"),
                        format!(
                            "is {obstacle}, but only {count} obstacles exist by then \
                             (world.obstacles, then those added by earlier events)"
                        ),
                    ));
                }
            }
            EventSpec::AddObstacle { obstacle, .. } => {
                let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
                let ok = match obstacle {
                    ObstacleSpec::Segment { from, to } => finite(from) && finite(to) && from != to,
                    ObstacleSpec::Polygon { points } => {
                        points.len() >= 3 && points.iter().all(|p| finite(p))
                    }
                    ObstacleSpec::Circle { center, radius } => {
                        finite(center) && radius.is_finite() && *radius > 0.0
                    }
                };
                if !ok {
                    return Err(invalid(
                        key("obstacle"),
                        "is degenerate or not finite (a segment needs two distinct ends, \
                         a polygon 3 points, a circle a radius > 0)",
                    ));
                }
                count += 1;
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

    const BASE: &str = r#"
duration = 10.0
[world]
bounds = [0.0, 0.0, 10.0, 10.0]
[[world.obstacles]]
shape = "circle"
center = [8.0, 8.0]
radius = 1.0
"#;

    fn load(extra: &str) -> Result<Scenario, ScenarioError> {
        Scenario::from_toml_str(&format!("{BASE}{extra}"), Path::new("."), "ev.toml", &[])
    }

    #[test]
    fn events_parse_and_round_trip() {
        let s = load(
            r#"
[[events]]
t = 2.0
action = "destroy"
region = [0.0, 0.0, 5.0, 5.0]
max = 3
[[events]]
t = 3.0
action = "add_obstacle"
obstacle = { shape = "circle", center = [2.0, 8.0], radius = 0.5 }
[[events]]
t = 4.0
action = "remove_obstacle"
obstacle = 1
"#,
        )
        .expect("valid");
        assert_eq!(s.events.len(), 3);
        assert_eq!(s.events[0].tick(0.05), 40);
        assert_eq!(s.events[2].action(), "remove_obstacle");
        let again = Scenario::from_toml_str(&s.to_toml_string(), Path::new("."), "", &[])
            .expect("round trip");
        assert_eq!(again.events, s.events);
    }

    #[test]
    fn radio_events_parse_and_bad_ones_are_refused() {
        let s = load("[[events]]\nt = 1.0\naction = \"radio\"\nloss = 0.5\nlatency_ticks = 3\n")
            .expect("valid");
        assert_eq!(
            s.events[0],
            EventSpec::Radio {
                t: 1.0,
                loss: Some(0.5),
                latency_ticks: Some(3),
                noise_std: None
            }
        );
        let again = Scenario::from_toml_str(&s.to_toml_string(), Path::new("."), "", &[])
            .expect("round trip");
        assert_eq!(again.events, s.events);
        let e = load("[[events]]\nt = 1.0\naction = \"radio\"\nloss = 1.5\n").unwrap_err();
        assert!(e.to_string().contains("events[0].loss"), "{e}");
        let e = load("[[events]]\nt = 1.0\naction = \"radio\"\n").unwrap_err();
        assert!(e.to_string().contains("at least one"), "{e}");
        let e =
            load("[[events]]\nt = 1.0\naction = \"radio\"\nlatency_ticks = 1000\n").unwrap_err();
        assert!(e.to_string().contains("events[0].latency_ticks"), "{e}");
    }

    #[test]
    fn bad_events_are_refused_naming_the_key() {
        let e = load("[[events]]\nt = 1.0\naction = \"explode\"\n").unwrap_err();
        assert!(e.to_string().contains("explode"), "{e}");
        let e = load("[[events]]\nt = 1.0\naction = \"destroy\"\nregon = [0.0, 0.0, 1.0, 1.0]\n")
            .unwrap_err();
        assert!(e.to_string().contains("regon"), "{e}");
        let e =
            load("[[events]]\nt = 1.0\naction = \"remove_obstacle\"\nobstacle = 1\n").unwrap_err();
        assert!(e.to_string().contains("events[0].obstacle"), "{e}");
        let e = load("[[events]]\nt = -1.0\naction = \"destroy\"\nregion = [0.0, 0.0, 1.0, 1.0]\n")
            .unwrap_err();
        assert!(e.to_string().contains("events[0].t"), "{e}");
        let e = load("[[events]]\nt = 1.0\naction = \"flatten\"\nregion = [0.0, 0.0, 1.0, 1.0]\n")
            .unwrap_err();
        assert!(e.to_string().contains("terrain"), "{e}");
    }
}
