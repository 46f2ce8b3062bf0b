//! The CCL's parameter set as the operator holds it: global values, named groups and
//! per-robot overrides of any fluid parameter (thesis 4.4.7, heterogeneity), guidance and
//! explicit body forces — and how a command changes it. Pure: no bus, no clock.
//!
//! Overrides are kept as *differences* from the global values (`{"communication_radius":
//! 3.0}`), so a later global change still reaches a robot with an override of another
//! parameter; [`ParamState::param_set`] renders them into the full per-robot
//! [`FluidParams`] that [`ParamSet::for_robot`] hands each robot.
//!
//! Every change is staged on a copy, rendered, and validated as the robots will validate
//! it ([`Message::validate`]: `FluidParams::validate` and `Guidance::validate` for the
//! global set and every override); a refused command changes nothing.

use std::collections::{BTreeMap, BTreeSet};

use fluidswarm_fdl::{FluidParams, Guidance};
use fluidswarm_protocol::{
    CclCommand, Message, ParamSet, ParamStamp, RobotOverride, MAX_OVERRIDES,
};
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// Most named groups the state holds: a group without overrides renders into nothing,
/// so [`MAX_OVERRIDES`] does not bound them, and each is kept (and saved) for good.
pub const MAX_GROUPS: usize = 256;

/// Parameter values that differ from the global ones, by `fluid.*` key.
pub type Delta = BTreeMap<String, Value>;

/// A named group of robots and what it overrides.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Group {
    pub robots: BTreeSet<u32>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub params: Delta,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub guidance: Option<Guidance>,
}

/// What one robot overrides.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RobotOv {
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub params: Delta,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub guidance: Option<Guidance>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body_force: Option<[f64; 2]>,
}

impl RobotOv {
    fn is_empty(&self) -> bool {
        self.params.is_empty() && self.guidance.is_none() && self.body_force.is_none()
    }
}

/// The versioned parameter set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamState {
    /// [`ParamSet::epoch`] of the current set: 1 for a fresh state, one more each time
    /// robots turned out to run a set newer than this state knows (it was lost).
    #[serde(default = "first_epoch")]
    pub epoch: u32,
    /// [`ParamSet::param_version`] of the current set; every accepted change adds one.
    pub version: u64,
    #[serde(with = "params_serde")]
    pub global: FluidParams,
    pub guidance: Guidance,
    #[serde(default)]
    pub groups: BTreeMap<String, Group>,
    #[serde(default)]
    pub robots: BTreeMap<u32, RobotOv>,
}

/// What a target of a command resolves to.
enum Target<'a> {
    Global,
    Group(&'a str),
    Robots(&'a [u32]),
}

fn target<'a>(robots: &'a Option<Vec<u32>>, group: &'a Option<String>) -> Target<'a> {
    match (robots, group) {
        (Some(r), _) => Target::Robots(r),
        (None, Some(g)) => Target::Group(g),
        (None, None) => Target::Global,
    }
}

fn first_epoch() -> u32 {
    1
}

impl ParamState {
    /// (epoch, version) of the current set.
    pub fn stamp(&self) -> ParamStamp {
        ParamStamp {
            epoch: self.epoch,
            version: self.version,
        }
    }

    /// Robots run `seen`, newer than this state: start a new epoch after it, so every
    /// later set is newer than anything issued before. One checked step: an epoch that
    /// cannot grow is refused, never saturated, so no stamp is issued twice.
    pub fn move_past(&mut self, seen: ParamStamp) -> Result<(), String> {
        if seen > self.stamp() {
            self.epoch = seen.epoch.checked_add(1).ok_or_else(|| {
                format!(
                    "no epoch follows {seen}: the state stays at {}",
                    self.stamp()
                )
            })?;
            self.version = 1;
        }
        Ok(())
    }

    /// The version after this one; none past `u64::MAX` (a state never wraps or repeats).
    fn next_version(&self) -> Result<u64, String> {
        self.version.checked_add(1).ok_or_else(|| {
            format!(
                "version {} is the last of epoch {}: nothing can follow it",
                self.version, self.epoch
            )
        })
    }

    /// Version 1: the scenario's values.
    pub fn initial(global: FluidParams, guidance: Guidance) -> ParamState {
        ParamState {
            epoch: 1,
            version: 1,
            global,
            guidance,
            groups: BTreeMap::new(),
            robots: BTreeMap::new(),
        }
    }

    /// The set the robots receive.
    pub fn param_set(&self) -> Result<ParamSet, String> {
        let mut set = ParamSet::new(self.version, self.global.clone(), self.guidance.clone());
        set.epoch = self.epoch;
        // Groups in name order, then robots: a later override wins (`ParamSet::for_robot`).
        let mut member_of: BTreeMap<u32, Vec<&Group>> = BTreeMap::new();
        for (name, g) in &self.groups {
            for id in &g.robots {
                member_of.entry(*id).or_default().push(g);
            }
            if g.params.is_empty() && g.guidance.is_none() {
                continue;
            }
            let params = if g.params.is_empty() {
                None
            } else {
                let p = apply_delta(&self.global, &g.params)
                    .map_err(|e| format!("group `{name}`: {e}"))?;
                p.validate().map_err(|e| format!("group `{name}`: {e}"))?;
                Some(p)
            };
            set.overrides.push(RobotOverride {
                ids: g.robots.iter().copied().collect(),
                params,
                guidance: g.guidance.clone(),
                body_force: None,
            });
        }
        let mut ids: BTreeSet<u32> = self.robots.keys().copied().collect();
        // A robot in several groups with parameter overrides gets them merged (in name
        // order), not just the last group's.
        ids.extend(member_of.iter().filter_map(|(id, gs)| {
            (gs.iter().filter(|g| !g.params.is_empty()).count() > 1).then_some(*id)
        }));
        let empty = RobotOv::default();
        for id in ids {
            let r = self.robots.get(&id).unwrap_or(&empty);
            let groups = member_of.get(&id).map(Vec::as_slice).unwrap_or(&[]);
            let mut delta = Delta::new();
            for g in groups {
                delta.extend(g.params.clone());
            }
            let merged = groups.iter().filter(|g| !g.params.is_empty()).count() > 1;
            delta.extend(r.params.clone());
            let params = if r.params.is_empty() && !merged {
                None
            } else {
                let p =
                    apply_delta(&self.global, &delta).map_err(|e| format!("robot {id}: {e}"))?;
                p.validate().map_err(|e| format!("robot {id}: {e}"))?;
                Some(p)
            };
            if params.is_none() && r.guidance.is_none() && r.body_force.is_none() {
                continue;
            }
            set.overrides.push(RobotOverride {
                ids: vec![id],
                params,
                guidance: r.guidance.clone(),
                body_force: r.body_force,
            });
        }
        if set.overrides.len() > MAX_OVERRIDES {
            return Err(format!(
                "the set would hold {} overrides, at most {MAX_OVERRIDES}",
                set.overrides.len()
            ));
        }
        set.validate().map_err(|e| match e {
            fluidswarm_protocol::DecodeError::Invalid(s) => s,
            other => other.to_string(),
        })?;
        // Every robot would refuse a set over the message limit: refuse it here instead.
        let bytes = fluidswarm_protocol::encode(&set).len();
        let max = fluidswarm_protocol::MAX_MESSAGE_BYTES;
        if bytes > max {
            return Err(format!(
                "the set would encode to {bytes} bytes, {} bytes over the message limit of {max} (fewer per-robot overrides, or one group for them)",
                bytes - max
            ));
        }
        Ok(set)
    }

    /// The guidance `target` runs now (for `append`).
    fn guidance_of(&self, t: &Target) -> Guidance {
        match t {
            Target::Global => self.guidance.clone(),
            Target::Group(g) => self
                .groups
                .get(*g)
                .and_then(|g| g.guidance.clone())
                .unwrap_or_else(|| self.guidance.clone()),
            Target::Robots(ids) => ids
                .first()
                .and_then(|id| self.robots.get(id))
                .and_then(|r| r.guidance.clone())
                .unwrap_or_else(|| self.guidance.clone()),
        }
    }

    fn set_guidance(&mut self, t: &Target, g: Guidance) -> Result<(), String> {
        match t {
            Target::Global => self.guidance = g,
            Target::Group(name) => self.group_mut(name)?.guidance = Some(g),
            Target::Robots(ids) => {
                for id in *ids {
                    self.robots.entry(*id).or_default().guidance = Some(g.clone());
                }
            }
        }
        Ok(())
    }

    fn group_mut(&mut self, name: &str) -> Result<&mut Group, String> {
        self.groups.get_mut(name).ok_or_else(|| {
            format!(
                "no group `{name}`; define it first with {{\"cmd\":\"group\",\"name\":\"{name}\",\"robots\":[…]}}"
            )
        })
    }

    /// Apply a changing command (not `status`, `get`, `inject`) to a staged copy; on
    /// success the copy replaces `self` with the next version and `Ok(true)` is returned,
    /// `Ok(false)` when the rendered set is unchanged (no new version). On refusal
    /// nothing changes.
    pub fn apply(
        &mut self,
        cmd: &CclCommand,
        default_force_magnitude: f64,
    ) -> Result<bool, String> {
        cmd.check()?;
        let before = self.param_set()?;
        let mut s = self.clone();
        match cmd {
            CclCommand::Set {
                param,
                value,
                robots,
                group,
            } => {
                check_param(param)?;
                // Type-check against the global set at once, for a precise message.
                let one = Delta::from([(param.clone(), value.clone())]);
                let updated = apply_delta(&s.global, &one)?;
                match target(robots, group) {
                    Target::Global => s.global = updated,
                    Target::Group(g) => {
                        s.group_mut(g)?.params.insert(param.clone(), value.clone());
                    }
                    Target::Robots(ids) => {
                        for id in ids {
                            s.robots
                                .entry(*id)
                                .or_default()
                                .params
                                .insert(param.clone(), value.clone());
                        }
                    }
                }
            }
            CclCommand::Unset {
                param,
                robots,
                group,
            } => {
                let is_guidance = param == "guidance";
                if !is_guidance {
                    check_param(param)?;
                }
                match target(robots, group) {
                    Target::Global => {
                        return Err("a global value cannot be unset; use `set`".into())
                    }
                    Target::Group(g) => {
                        let g = s.group_mut(g)?;
                        if is_guidance {
                            g.guidance = None;
                        } else {
                            g.params.remove(param);
                        }
                    }
                    Target::Robots(ids) => {
                        for id in ids {
                            if let Some(r) = s.robots.get_mut(id) {
                                if is_guidance {
                                    r.guidance = None;
                                } else {
                                    r.params.remove(param);
                                }
                            }
                        }
                        s.robots.retain(|_, r| !r.is_empty());
                    }
                }
            }
            CclCommand::Group { name, robots } => {
                if robots.is_empty() {
                    if s.groups.remove(name).is_none() {
                        return Err(format!("no group `{name}` to delete"));
                    }
                } else {
                    s.groups.entry(name.clone()).or_default().robots =
                        robots.iter().copied().collect();
                }
            }
            CclCommand::Waypoints {
                points,
                force_magnitude,
                append,
                robots,
                group,
            } => {
                let t = target(robots, group);
                let (mut waypoints, current_fm) = if *append {
                    match s.guidance_of(&t) {
                        Guidance::Route {
                            waypoints,
                            force_magnitude,
                        } => (waypoints, Some(force_magnitude)),
                        _ => {
                            return Err("cannot append: the current guidance is not a route".into())
                        }
                    }
                } else {
                    (Vec::new(), None)
                };
                waypoints.extend(points.iter().copied());
                let force_magnitude = force_magnitude
                    .or(current_fm)
                    .unwrap_or(default_force_magnitude);
                s.set_guidance(
                    &t,
                    Guidance::Route {
                        waypoints,
                        force_magnitude,
                    },
                )?;
            }
            CclCommand::ClearWaypoints { robots, group } => {
                s.set_guidance(&target(robots, group), Guidance::None)?;
            }
            CclCommand::Target {
                point,
                force_magnitude,
                robots,
                group,
            } => {
                s.set_guidance(
                    &target(robots, group),
                    Guidance::Target {
                        point: *point,
                        force_magnitude: force_magnitude.unwrap_or(default_force_magnitude),
                    },
                )?;
            }
            CclCommand::Force {
                force,
                reduction,
                robots,
                group,
            } => {
                s.set_guidance(
                    &target(robots, group),
                    Guidance::Direct {
                        force: *force,
                        reduction: reduction.unwrap_or(1.0),
                    },
                )?;
            }
            CclCommand::BodyForce { robots, force } => {
                for id in robots {
                    s.robots.entry(*id).or_default().body_force = *force;
                }
                s.robots.retain(|_, r| !r.is_empty());
            }
            CclCommand::Status {} | CclCommand::Get {} | CclCommand::Inject { .. } => {
                return Err(format!(
                    "`{}` does not change the parameter set",
                    cmd.name()
                ))
            }
        }
        if s.groups.len() > MAX_GROUPS {
            return Err(format!(
                "at most {MAX_GROUPS} groups; delete one first ({{\"cmd\":\"group\",\"name\":…,\"robots\":[]}})"
            ));
        }
        let after = s.param_set()?;
        if after.global == before.global
            && after.guidance == before.guidance
            && after.overrides == before.overrides
        {
            // Nothing the robots would see changed (a group defined without overrides
            // is still kept).
            *self = s;
            return Ok(false);
        }
        s.version = self.next_version()?;
        *self = s;
        Ok(true)
    }

    /// Give robot `id` its own guidance (the injection force) — or remove it.
    pub fn set_robot_guidance(&mut self, id: u32, g: Option<Guidance>) -> Result<(), String> {
        let mut s = self.clone();
        s.robots.entry(id).or_default().guidance = g;
        s.robots.retain(|_, r| !r.is_empty());
        s.param_set()?;
        s.version = self.next_version()?;
        *self = s;
        Ok(())
    }

    /// The state as JSON for `get` (non-finite numbers as strings, e.g. `"inf"`).
    pub fn to_json(&self) -> Value {
        serde_json::to_value(self).unwrap_or(Value::Null)
    }
}

/// `param` is a `fluid.*` key (every [`FluidParams`] field but `dt`).
pub fn check_param(param: &str) -> Result<(), String> {
    if param == "dt" {
        return Err("parameter `dt` is the world's control period and cannot be changed".into());
    }
    let names = fluidswarm_scenario::ccl::fluid_param_names();
    if names.iter().any(|n| n == param) {
        Ok(())
    } else {
        Err(format!(
            "unknown parameter `{param}`; known: {}",
            names.join(", ")
        ))
    }
}

/// `base` with `delta` applied, type-checked (not range-checked: that is
/// `FluidParams::validate`, which [`ParamState::param_set`] calls).
pub fn apply_delta(base: &FluidParams, delta: &Delta) -> Result<FluidParams, String> {
    let mut table = match toml::Value::try_from(base) {
        Ok(toml::Value::Table(t)) => t,
        _ => return Err("cannot represent the parameter set".into()),
    };
    for (k, v) in delta {
        check_param(k)?;
        let tv = json_to_toml(v).map_err(|e| format!("parameter `{k}`: {e}"))?;
        table.insert(k.clone(), tv);
    }
    toml::Value::Table(table)
        .try_into::<FluidParams>()
        .map_err(|e| {
            let keys: Vec<&str> = delta.keys().map(String::as_str).collect();
            format!("parameter `{}`: {}", keys.join("`, `"), e.message().trim())
        })
}

/// A JSON value as TOML: numbers become floats (every numeric FluidParams field is an
/// f64), and a string that reads as a non-finite float (`"inf"`) becomes that float.
fn json_to_toml(v: &Value) -> Result<toml::Value, String> {
    Ok(match v {
        Value::Null => return Err("null is not a value".into()),
        Value::Bool(b) => toml::Value::Boolean(*b),
        Value::Number(n) => match n.as_f64() {
            Some(f) => toml::Value::Float(f),
            None => return Err(format!("{n} is not a number")),
        },
        Value::String(s) => match s.trim().parse::<f64>() {
            Ok(f) if !f.is_finite() => toml::Value::Float(f),
            _ => toml::Value::String(s.clone()),
        },
        Value::Array(a) => {
            toml::Value::Array(a.iter().map(json_to_toml).collect::<Result<_, _>>()?)
        }
        Value::Object(o) => toml::Value::Table(
            o.iter()
                .map(|(k, v)| Ok((k.clone(), json_to_toml(v)?)))
                .collect::<Result<_, String>>()?,
        ),
    })
}

fn toml_to_json(v: &toml::Value) -> Value {
    match v {
        toml::Value::Float(f) if !f.is_finite() => Value::String(f.to_string()),
        toml::Value::Float(f) => {
            serde_json::Number::from_f64(*f).map_or(Value::Null, Value::Number)
        }
        toml::Value::Integer(i) => Value::from(*i),
        toml::Value::Boolean(b) => Value::Bool(*b),
        toml::Value::String(s) => Value::String(s.clone()),
        toml::Value::Datetime(d) => Value::String(d.to_string()),
        toml::Value::Array(a) => Value::Array(a.iter().map(toml_to_json).collect()),
        toml::Value::Table(t) => Value::Object(
            t.iter()
                .map(|(k, v)| (k.clone(), toml_to_json(v)))
                .collect(),
        ),
    }
}

/// [`FluidParams`] as JSON with `"inf"` for D = ∞ (JSON has no infinity).
pub fn params_to_json(p: &FluidParams) -> Value {
    match toml::Value::try_from(p) {
        Ok(v) => toml_to_json(&v),
        Err(_) => Value::Null,
    }
}

/// The inverse of [`params_to_json`].
pub fn params_from_json(v: &Value) -> Result<FluidParams, String> {
    json_to_toml(v)?
        .try_into::<FluidParams>()
        .map_err(|e| e.message().trim().to_string())
}

/// `#[serde(with)]` for a [`FluidParams`] field in JSON.
mod params_serde {
    use super::*;
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(p: &FluidParams, s: S) -> Result<S::Ok, S::Error> {
        params_to_json(p).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<FluidParams, D::Error> {
        let v = Value::deserialize(d)?;
        params_from_json(&v).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> ParamState {
        ParamState::initial(FluidParams::default(), Guidance::None)
    }

    fn cmd(json: &str) -> CclCommand {
        match CclCommand::from_json(json.as_bytes()) {
            Ok(c) => c,
            Err(e) => panic!("{json}: {e}"),
        }
    }

    fn apply(s: &mut ParamState, json: &str) -> Result<bool, String> {
        s.apply(&cmd(json), 6.0)
    }

    #[test]
    fn set_changes_the_global_value_and_the_version() {
        let mut s = state();
        assert_eq!(
            apply(
                &mut s,
                r#"{"cmd":"set","param":"gas_constant","value":0.5}"#
            ),
            Ok(true)
        );
        assert_eq!((s.version, s.global.gas_constant), (2, 0.5));
        // Same value again: no new version.
        assert_eq!(
            apply(
                &mut s,
                r#"{"cmd":"set","param":"gas_constant","value":0.5}"#
            ),
            Ok(false)
        );
        assert_eq!(s.version, 2);
        apply(
            &mut s,
            r#"{"cmd":"set","param":"compressibility","value":"liquid"}"#,
        )
        .expect("liquid");
        assert_eq!(
            s.global.compressibility,
            fluidswarm_fdl::Compressibility::Liquid
        );
        apply(&mut s, r#"{"cmd":"set","param":"damping","value":"inf"}"#).expect("D = inf");
        assert_eq!(s.global.damping, f64::INFINITY);
        apply(
            &mut s,
            r#"{"cmd":"set","param":"self_density","value":true}"#,
        )
        .expect("bool");
        assert!(s.global.self_density);
        assert_eq!(s.version, 5);
    }

    #[test]
    fn invalid_commands_are_refused_and_change_nothing() {
        let mut s = state();
        let before = s.clone();
        for (json, why) in [
            (
                r#"{"cmd":"set","param":"gas_constnt","value":1}"#,
                "unknown parameter",
            ),
            (
                r#"{"cmd":"set","param":"gas_constant","value":"abc"}"#,
                "gas_constant",
            ),
            (
                r#"{"cmd":"set","param":"gas_constant","value":"nan"}"#,
                "gas_constant",
            ),
            (
                r#"{"cmd":"set","param":"gas_constant","value":null}"#,
                "null",
            ),
            (r#"{"cmd":"set","param":"gas_constant","value":-1}"#, ">= 0"),
            (
                r#"{"cmd":"set","param":"deployment_radius","value":3.0}"#,
                "must not exceed",
            ),
            (
                r#"{"cmd":"set","param":"deployment_radius","value":3.0,"robots":[4]}"#,
                "robot 4",
            ),
            (
                r#"{"cmd":"set","param":"compressibility","value":"plasma"}"#,
                "plasma",
            ),
            (
                r#"{"cmd":"set","param":"dt","value":0.1}"#,
                "control period",
            ),
            (
                r#"{"cmd":"set","param":"mass","value":2,"group":"nope"}"#,
                "no group",
            ),
            (
                r#"{"cmd":"force","force":[1,0],"reduction":1.5}"#,
                "force_reduction",
            ),
            (
                r#"{"cmd":"target","point":[1,1],"force_magnitude":-1}"#,
                "force_magnitude",
            ),
            (
                r#"{"cmd":"waypoints","points":[[1,1]],"append":true}"#,
                "not a route",
            ),
            (r#"{"cmd":"group","name":"g","robots":[]}"#, "no group"),
        ] {
            let e = apply(&mut s, json).err().unwrap_or_default();
            assert!(e.contains(why), "{json}: {e}");
            assert_eq!(s, before, "{json} changed the state");
        }
        // Shape errors are refused before the state is looked at.
        assert!(CclCommand::from_json(br#"{"cmd":"waypoints","points":[]}"#).is_err());
        assert!(CclCommand::from_json(br#"{"cmd":"set","param":"mass","value":1e400}"#).is_err());
    }

    #[test]
    fn values_past_their_physical_range_are_refused_for_everyone_and_change_nothing() {
        let mut s = state();
        // The attack: 1e308 for every one of these, mass 1e-308, points and forces at 1e308.
        let mut attacks: Vec<(String, String)> = [
            "max_speed",
            "max_accel",
            "communication_radius",
            "deployment_radius",
            "sensing_radius",
            "gas_constant",
            "gamma",
            "kappa",
            "viscosity",
        ]
        .iter()
        .map(|p| {
            (
                format!(r#"{{"cmd":"set","param":"{p}","value":1e308}}"#),
                p.to_string(),
            )
        })
        .collect();
        for (json, why) in [
            (r#"{"cmd":"set","param":"mass","value":1e-308}"#, "mass"),
            (
                r#"{"cmd":"set","param":"rest_density","value":1e-308}"#,
                "rest_density",
            ),
            (
                r#"{"cmd":"set","param":"max_speed","value":1e308,"robots":[3]}"#,
                "robot 3",
            ),
            (
                r#"{"cmd":"waypoints","points":[[1,1],[1e308,-1e308]]}"#,
                "guidance.waypoints",
            ),
            (r#"{"cmd":"target","point":[-1e308,0]}"#, "guidance.target"),
            (
                r#"{"cmd":"target","point":[1,1],"force_magnitude":1e308}"#,
                "guidance.force_magnitude",
            ),
            (r#"{"cmd":"force","force":[1e308,0]}"#, "guidance.force"),
            (
                r#"{"cmd":"body_force","robots":[2],"force":[0,-1e308]}"#,
                "body_force",
            ),
        ] {
            attacks.push((json.to_string(), why.to_string()));
        }
        for (json, why) in &attacks {
            let before = s.clone();
            let e = apply(&mut s, json).err().unwrap_or_default();
            assert!(e.contains(why.as_str()), "{json}: {e}");
            assert_eq!(s, before, "{json} changed the state");
        }
        // Positive controls: the same commands within the ranges are applied.
        for json in [
            r#"{"cmd":"set","param":"max_speed","value":100}"#,
            r#"{"cmd":"set","param":"mass","value":0.001}"#,
            r#"{"cmd":"set","param":"rest_density","value":0.5}"#,
            r#"{"cmd":"waypoints","points":[[1,1],[1e6,-1e6]]}"#,
            r#"{"cmd":"target","point":[1,1],"force_magnitude":1000}"#,
            r#"{"cmd":"body_force","robots":[2],"force":[0,-1000]}"#,
        ] {
            assert_eq!(apply(&mut s, json), Ok(true), "{json}");
        }
    }

    #[test]
    fn overrides_are_differences_that_follow_later_global_changes() {
        let mut s = state();
        apply(
            &mut s,
            r#"{"cmd":"set","param":"communication_radius","value":3.0,"robots":[7]}"#,
        )
        .expect("per-robot");
        apply(
            &mut s,
            r#"{"cmd":"set","param":"gas_constant","value":0.5}"#,
        )
        .expect("global");
        let set = s.param_set().expect("valid");
        let (p7, _, _) = set.for_robot(7);
        let (p1, _, _) = set.for_robot(1);
        assert_eq!((p7.communication_radius, p7.gas_constant), (3.0, 0.5));
        assert_eq!((p1.communication_radius, p1.gas_constant), (2.4, 0.5));
        // A group, and a robot in two groups gets both.
        apply(&mut s, r#"{"cmd":"group","name":"a","robots":[1,2]}"#).expect("group a");
        apply(&mut s, r#"{"cmd":"group","name":"b","robots":[2,3]}"#).expect("group b");
        apply(
            &mut s,
            r#"{"cmd":"set","param":"mass","value":2,"group":"a"}"#,
        )
        .expect("a");
        apply(
            &mut s,
            r#"{"cmd":"set","param":"viscosity","value":0.1,"group":"b"}"#,
        )
        .expect("b");
        let set = s.param_set().expect("valid");
        let p = |id| set.for_robot(id).0;
        assert_eq!((p(1).mass, p(1).viscosity), (2.0, 0.0));
        assert_eq!((p(2).mass, p(2).viscosity), (2.0, 0.1));
        assert_eq!((p(3).mass, p(3).viscosity), (1.0, 0.1));
        // Unset returns robot 7 to the global R_c.
        apply(
            &mut s,
            r#"{"cmd":"unset","param":"communication_radius","robots":[7]}"#,
        )
        .expect("unset");
        assert_eq!(
            s.param_set()
                .expect("valid")
                .for_robot(7)
                .0
                .communication_radius,
            2.4
        );
        assert!(!s.robots.contains_key(&7));
    }

    #[test]
    fn guidance_commands_set_route_target_direct_and_body_force() {
        let mut s = state();
        apply(&mut s, r#"{"cmd":"waypoints","points":[[16,16],[39,7]]}"#).expect("route");
        apply(
            &mut s,
            r#"{"cmd":"waypoints","points":[[49,17]],"append":true}"#,
        )
        .expect("append");
        assert_eq!(
            s.guidance,
            Guidance::Route {
                waypoints: vec![[16.0, 16.0], [39.0, 7.0], [49.0, 17.0]],
                force_magnitude: 6.0
            }
        );
        apply(&mut s, r#"{"cmd":"target","point":[49,17],"robots":[2]}"#).expect("target");
        apply(
            &mut s,
            r#"{"cmd":"force","force":[10,-2],"reduction":0.94,"robots":[3]}"#,
        )
        .expect("force");
        apply(&mut s, r#"{"cmd":"body_force","robots":[3],"force":[0,1]}"#).expect("body force");
        let set = s.param_set().expect("valid");
        assert!(matches!(
            set.for_robot(2).1,
            Guidance::Target {
                point: [49.0, 17.0],
                ..
            }
        ));
        assert_eq!(
            set.for_robot(3).1,
            Guidance::Direct {
                force: [10.0, -2.0],
                reduction: 0.94
            }
        );
        assert_eq!(set.for_robot(3).2, [0.0, 1.0]);
        apply(&mut s, r#"{"cmd":"clear_waypoints"}"#).expect("clear");
        assert_eq!(s.guidance, Guidance::None);
        apply(&mut s, r#"{"cmd":"unset","param":"guidance","robots":[2]}"#)
            .expect("unset guidance");
        assert_eq!(s.param_set().expect("valid").for_robot(2).1, Guidance::None);
    }

    #[test]
    fn state_round_trips_through_json_with_infinite_damping() {
        let mut s = state();
        apply(&mut s, r#"{"cmd":"set","param":"damping","value":"inf"}"#).expect("inf");
        apply(
            &mut s,
            r#"{"cmd":"set","param":"mass","value":3,"robots":[1]}"#,
        )
        .expect("mass");
        let text = serde_json::to_string(&s).expect("json");
        assert!(text.contains("\"inf\""), "{text}");
        let back: ParamState = serde_json::from_str(&text).expect("parse");
        assert_eq!(back, s);
    }

    #[test]
    fn epoch_and_version_never_saturate_or_repeat() {
        let mut s = ParamState::initial(FluidParams::default(), Guidance::None);
        let last = ParamStamp {
            epoch: u32::MAX,
            version: u64::MAX,
        };
        let e = s.move_past(last).expect_err("no epoch after u32::MAX");
        assert!(e.contains("no epoch follows"), "{e}");
        assert_eq!(
            s.stamp(),
            ParamStamp {
                epoch: 1,
                version: 1
            },
            "left as it was"
        );
        // Positive control: a reachable epoch is moved past.
        s.move_past(ParamStamp {
            epoch: 7,
            version: 3,
        })
        .expect("epoch 8");
        assert_eq!(
            s.stamp(),
            ParamStamp {
                epoch: 8,
                version: 1
            }
        );
        // At the last version a change is refused, and the set keeps its stamp.
        s.version = u64::MAX;
        let before = s.clone();
        let set = |v: f64| CclCommand::Set {
            param: "max_speed".into(),
            value: serde_json::json!(v),
            robots: None,
            group: None,
        };
        let e = s
            .apply(&set(1.0), 1.0)
            .expect_err("no version after u64::MAX");
        assert!(e.contains("nothing can follow"), "{e}");
        assert_eq!(s, before);
        s.version = u64::MAX - 1;
        assert_eq!(s.apply(&set(1.0), 1.0), Ok(true));
        assert_eq!(s.version, u64::MAX);
    }
}
