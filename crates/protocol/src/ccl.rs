//! The CCL's command API (`ccl/command`, JSON) and world-sim's snapshot (`world/state`,
//! JSON): the two JSON interfaces any zenoh client — a Python script, the operator
//! console — can use without this crate.
//!
//! [`CclCommand::from_json`] is the one way a command is read: a size limit before any
//! parsing, an unknown `cmd` or field is refused, and a number where a point is expected
//! (or a point with a NaN) is refused here already. Whether a command makes sense for the
//! current parameter set (an unknown parameter, R_d > R_c after the change) is the
//! operator's check, since it needs that set.

use serde::{Deserialize, Serialize};

/// Largest command payload [`CclCommand::from_json`] parses [bytes].
pub const MAX_COMMAND_BYTES: usize = 64 * 1024;

/// Most robots a command may name.
pub const MAX_COMMAND_ROBOTS: usize = 10_000;

/// Longest group name [characters].
pub const MAX_GROUP_NAME: usize = 64;

/// A command of the CCL's JSON API: `{"cmd": "<name>", …}`. Commands that change the
/// parameter set take an optional target: `"robots": [ids]` or `"group": "name"` (not
/// both); without one they change the global values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "snake_case", deny_unknown_fields)]
pub enum CclCommand {
    /// Robots alive, the version each has applied, the last metrics, deployment state.
    Status {},
    /// The full current parameter set (global, guidance, groups, per-robot overrides).
    Get {},
    /// Set one fluid parameter (a `fluid.*` key of the scenario, e.g. `gas_constant`).
    /// `value`: a number, a string for enums (`"liquid"`), a bool, or `"inf"` for
    /// `damping`.
    Set {
        param: String,
        value: serde_json::Value,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        robots: Option<Vec<u32>>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        group: Option<String>,
    },
    /// Remove a per-robot or per-group value of `param`, so the global one applies again.
    Unset {
        param: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        robots: Option<Vec<u32>>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        group: Option<String>,
    },
    /// Define (or with an empty list, delete) a named group of robots.
    Group { name: String, robots: Vec<u32> },
    /// Route guidance (Listing 3) through `points`; `append` adds them to the current
    /// route instead. `force_magnitude` defaults to the scenario's
    /// `guidance.force_magnitude`.
    Waypoints {
        points: Vec<[f64; 2]>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        force_magnitude: Option<f64>,
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        append: bool,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        robots: Option<Vec<u32>>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        group: Option<String>,
    },
    /// No guidance any more (self-spreading).
    ClearWaypoints {
        #[serde(default, skip_serializing_if = "Option::is_none")]
        robots: Option<Vec<u32>>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        group: Option<String>,
    },
    /// Target guidance toward `point`.
    Target {
        point: [f64; 2],
        #[serde(default, skip_serializing_if = "Option::is_none")]
        force_magnitude: Option<f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        robots: Option<Vec<u32>>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        group: Option<String>,
    },
    /// Direct guidance: force f0 with force reduction FR (default 1, constant).
    Force {
        force: [f64; 2],
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reduction: Option<f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        robots: Option<Vec<u32>>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        group: Option<String>,
    },
    /// An explicit extra body force for `robots` (added to their guidance); `null`
    /// removes it.
    BodyForce {
        robots: Vec<u32>,
        force: Option<[f64; 2]>,
    },
    /// Switch adaptive injection on or off.
    Inject { on: bool },
}

impl CclCommand {
    /// Parse and shape-check one command; the error is a sentence for the reply.
    pub fn from_json(bytes: &[u8]) -> Result<CclCommand, String> {
        if bytes.len() > MAX_COMMAND_BYTES {
            return Err(format!(
                "command of {} bytes exceeds the limit of {MAX_COMMAND_BYTES}",
                bytes.len()
            ));
        }
        let cmd: CclCommand =
            serde_json::from_slice(bytes).map_err(|e| format!("not a valid command: {e}"))?;
        cmd.check()?;
        Ok(cmd)
    }

    /// The command's name, as in its `cmd` field.
    pub fn name(&self) -> &'static str {
        match self {
            CclCommand::Status {} => "status",
            CclCommand::Get {} => "get",
            CclCommand::Set { .. } => "set",
            CclCommand::Unset { .. } => "unset",
            CclCommand::Group { .. } => "group",
            CclCommand::Waypoints { .. } => "waypoints",
            CclCommand::ClearWaypoints { .. } => "clear_waypoints",
            CclCommand::Target { .. } => "target",
            CclCommand::Force { .. } => "force",
            CclCommand::BodyForce { .. } => "body_force",
            CclCommand::Inject { .. } => "inject",
        }
    }

    /// Whether the command only reads.
    pub fn is_query(&self) -> bool {
        matches!(self, CclCommand::Status {} | CclCommand::Get {})
    }

    /// The `robots` / `group` target of the command, if it has one.
    pub fn target(&self) -> (Option<&[u32]>, Option<&str>) {
        match self {
            CclCommand::Set { robots, group, .. }
            | CclCommand::Unset { robots, group, .. }
            | CclCommand::Waypoints { robots, group, .. }
            | CclCommand::ClearWaypoints { robots, group }
            | CclCommand::Target { robots, group, .. }
            | CclCommand::Force { robots, group, .. } => (robots.as_deref(), group.as_deref()),
            CclCommand::BodyForce { robots, .. } => (Some(robots.as_slice()), None),
            CclCommand::Group { robots, name } => (Some(robots.as_slice()), Some(name.as_str())),
            _ => (None, None),
        }
    }

    /// Checks that need no parameter set: finite points and numbers, sizes, a target
    /// that names robots or a group but not both.
    pub fn check(&self) -> Result<(), String> {
        let finite = |what: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(format!("`{what}` must be a finite number, got {v}"))
            }
        };
        let (robots, group) = self.target();
        if let Some(r) = robots {
            if r.len() > MAX_COMMAND_ROBOTS {
                return Err(format!(
                    "`robots` names {} robots, at most {MAX_COMMAND_ROBOTS}",
                    r.len()
                ));
            }
        }
        if let Some(g) = group {
            group_name_ok(g)?;
        }
        match self {
            CclCommand::Set { robots, group, .. }
            | CclCommand::Unset { robots, group, .. }
            | CclCommand::Waypoints { robots, group, .. }
            | CclCommand::ClearWaypoints { robots, group }
            | CclCommand::Target { robots, group, .. }
            | CclCommand::Force { robots, group, .. } => {
                if robots.is_some() && group.is_some() {
                    return Err("give `robots` or `group`, not both".into());
                }
                if robots.as_ref().is_some_and(|r| r.is_empty()) {
                    return Err("`robots` must name at least one robot".into());
                }
            }
            CclCommand::BodyForce { robots, .. } if robots.is_empty() => {
                return Err("`robots` must name at least one robot".into());
            }
            _ => {}
        }
        if matches!(
            self,
            CclCommand::Unset {
                robots: None,
                group: None,
                ..
            }
        ) {
            return Err(
                "`unset` needs `robots` or `group` (a global value cannot be unset; use `set`)"
                    .into(),
            );
        }
        match self {
            CclCommand::Waypoints {
                points,
                force_magnitude,
                ..
            } => {
                if points.is_empty() {
                    return Err("`points` must hold at least one waypoint".into());
                }
                for p in points {
                    finite("points", p[0])?;
                    finite("points", p[1])?;
                }
                if let Some(m) = force_magnitude {
                    finite("force_magnitude", *m)?;
                }
            }
            CclCommand::Target {
                point,
                force_magnitude,
                ..
            } => {
                finite("point", point[0])?;
                finite("point", point[1])?;
                if let Some(m) = force_magnitude {
                    finite("force_magnitude", *m)?;
                }
            }
            CclCommand::Force {
                force, reduction, ..
            } => {
                finite("force", force[0])?;
                finite("force", force[1])?;
                if let Some(r) = reduction {
                    finite("reduction", *r)?;
                }
            }
            CclCommand::BodyForce {
                force: Some(force), ..
            } => {
                finite("force", force[0])?;
                finite("force", force[1])?;
            }
            _ => {}
        }
        Ok(())
    }
}

/// A group name: 1–64 characters of `[A-Za-z0-9_-]`.
pub fn group_name_ok(g: &str) -> Result<(), String> {
    let n = g.chars().count();
    if n == 0 || n > MAX_GROUP_NAME {
        return Err(format!(
            "group name must be 1-{MAX_GROUP_NAME} characters, got {n}"
        ));
    }
    if let Some(c) = g
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
    {
        return Err(format!(
            "group name holds {c:?}; only A-Z, a-z, 0-9, '_' and '-' are allowed"
        ));
    }
    Ok(())
}

/// One body in a [`WorldState`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BodyState {
    pub id: u32,
    /// Position [m], world frame.
    pub position: [f64; 2],
    /// Velocity [m/s].
    pub velocity: [f64; 2],
}

/// world-sim's answer on the `world/state` queryable (JSON): the bodies after the last
/// tick.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct WorldState {
    /// World tick.
    pub tick: u64,
    /// Simulated time [s].
    pub time: f64,
    /// Control period Δt [s].
    pub dt: f64,
    /// Every body, by id.
    pub robots: Vec<BodyState>,
}

impl WorldState {
    /// Parse and check a snapshot: finite numbers, time ≥ 0, dt > 0.
    pub fn from_json(bytes: &[u8]) -> Result<WorldState, String> {
        if bytes.len() > crate::MAX_WORLD_STATE_BYTES {
            return Err(format!("world state of {} bytes is too large", bytes.len()));
        }
        let s: WorldState =
            serde_json::from_slice(bytes).map_err(|e| format!("not a world state: {e}"))?;
        let ok = s.time.is_finite()
            && s.time >= 0.0
            && s.dt.is_finite()
            && s.dt > 0.0
            && s.robots.iter().all(|b| {
                b.position.iter().all(|x| x.is_finite()) && b.velocity.iter().all(|x| x.is_finite())
            });
        if !ok {
            return Err("world state holds a non-finite or out-of-range number".into());
        }
        Ok(s)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<CclCommand, String> {
        CclCommand::from_json(s.as_bytes())
    }

    #[test]
    fn the_issue_examples_parse() {
        assert_eq!(parse(r#"{"cmd":"status"}"#), Ok(CclCommand::Status {}));
        assert!(matches!(
            parse(r#"{"cmd":"set","param":"gas_constant","value":0.5}"#),
            Ok(CclCommand::Set { robots: None, .. })
        ));
        assert!(matches!(
            parse(r#"{"cmd":"set","param":"gas_constant","value":0.5,"robots":[1,2]}"#),
            Ok(CclCommand::Set {
                robots: Some(_),
                ..
            })
        ));
        assert!(parse(r#"{"cmd":"waypoints","points":[[16,16],[39,7],[49,17]]}"#).is_ok());
        assert!(parse(r#"{"cmd":"target","point":[49,17]}"#).is_ok());
        assert!(parse(r#"{"cmd":"force","force":[10,-2],"reduction":0.94}"#).is_ok());
        assert_eq!(
            parse(r#"{"cmd":"inject","on":true}"#),
            Ok(CclCommand::Inject { on: true })
        );
    }

    #[test]
    fn malformed_commands_are_refused_with_a_reason() {
        for bad in [
            "",
            "not json",
            "[]",
            r#"{"cmd":"launch_missiles"}"#,
            r#"{"cmd":"status","extra":1}"#,
            r#"{"cmd":"waypoints","points":[]}"#,
            r#"{"cmd":"waypoints","points":[[1]]}"#,
            r#"{"cmd":"target","point":"here"}"#,
            r#"{"cmd":"inject","on":"yes"}"#,
            r#"{"cmd":"set","param":"mass","value":1,"robots":[1],"group":"a"}"#,
            r#"{"cmd":"set","param":"mass","value":1,"robots":[]}"#,
            r#"{"cmd":"set","param":"mass","value":1,"group":"a b"}"#,
            r#"{"cmd":"unset","param":"mass"}"#,
            r#"{"cmd":"set","param":"mass"}"#,
            r#"{"cmd":"body_force","robots":[],"force":[1,1]}"#,
            r#"{"cmd":"waypoints","points":[[1,2]],"force_magnitude":1e999}"#,
        ] {
            let e = parse(bad);
            assert!(e.is_err(), "{bad} accepted: {e:?}");
        }
        let big = format!(
            r#"{{"cmd":"status","x":"{}"}}"#,
            "a".repeat(MAX_COMMAND_BYTES)
        );
        let e = parse(&big).err().unwrap_or_default();
        assert!(e.contains("exceeds the limit"), "{e}");
    }

    #[test]
    fn world_state_round_trips_and_refuses_garbage() {
        let s = WorldState {
            tick: 3,
            time: 0.15,
            dt: 0.05,
            robots: vec![BodyState {
                id: 1,
                position: [1.0, 2.0],
                velocity: [0.0, 0.5],
            }],
        };
        assert_eq!(WorldState::from_json(s.to_json().as_bytes()), Ok(s));
        assert!(WorldState::from_json(b"{}").is_err());
        assert!(WorldState::from_json(br#"{"tick":1,"time":-1,"dt":0.05,"robots":[]}"#).is_err());
    }
}
