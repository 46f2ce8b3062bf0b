//! What the viewer turns into what, without I/O: telemetry into the scene's updates,
//! clicks and parameter edits into CCL commands, the CCL's replies into parameters.

use std::collections::{BTreeMap, BTreeSet};

use fluidswarm_protocol::TelemetryPoses;
use fluidswarm_record::scene::{self, RobotPose};
use fluidswarm_record::RunFacts;
use foxglove::messages::SceneUpdate;
use foxglove::websocket::{Parameter, ParameterValue};
use serde_json::{json, Value};

/// Prefix of the CCL's parameters as the Parameters panel names them (the scenario's
/// `fluid.*` keys).
pub const PARAM_PREFIX: &str = "fluid.";

/// Largest click payload parsed [bytes]: a PointStamped is a few hundred.
pub const MAX_CLICK_BYTES: usize = 4096;

/// The robots, their ranges and links of one poses message, as the recording draws them.
#[derive(Debug)]
pub struct Scene {
    facts: RunFacts,
    /// Robots drawn by the last update, to delete the ones that left.
    shown: BTreeSet<u32>,
}

/// One poses message as the three scene topics.
#[derive(Debug)]
pub struct Frame {
    pub robots: SceneUpdate,
    pub ranges: SceneUpdate,
    pub links: SceneUpdate,
}

impl Scene {
    pub fn new(facts: RunFacts) -> Scene {
        Scene {
            facts,
            shown: BTreeSet::new(),
        }
    }

    pub fn facts(&self) -> &RunFacts {
        &self.facts
    }

    pub fn frame(&mut self, p: &TelemetryPoses) -> Frame {
        let robots: Vec<RobotPose> = p
            .robots
            .iter()
            .map(|r| RobotPose {
                id: r.id,
                position: r.position,
                z: r.z,
                velocity: r.velocity,
                heading: r.heading,
            })
            .collect();
        let now: BTreeSet<u32> = robots.iter().map(|r| r.id).collect();
        let gone: Vec<u32> = self.shown.difference(&now).copied().collect();
        self.shown = now;
        let positions: BTreeMap<u32, [f64; 3]> = robots
            .iter()
            .map(|r| (r.id, [r.position[0], r.position[1], r.z]))
            .collect();
        Frame {
            robots: scene::robots(p.time, &robots, &gone),
            ranges: scene::ranges(
                p.time,
                &robots,
                &gone,
                self.facts.sensing_radius,
                self.facts.comm_radius,
            ),
            links: scene::links(p.time, &positions, &p.links),
        }
    }
}

/// The point of a click: a `geometry_msgs/PointStamped`-like JSON object
/// (`{"header": …, "point": {"x", "y", "z"}}`, what the 3D panel's "Publish point"
/// sends), or a bare `{"x", "y"}`. Finite x and y inside `bounds` only, and in the
/// scene's frame when the header names one (`world`; `/world` as ROS tools may spell it):
/// a point in another frame is not a point of the world.
pub fn click_point(payload: &[u8], bounds: [f64; 4]) -> Result<[f64; 2], String> {
    if payload.len() > MAX_CLICK_BYTES {
        return Err(format!(
            "a click of {} bytes exceeds the limit of {MAX_CLICK_BYTES}",
            payload.len()
        ));
    }
    let v: Value =
        serde_json::from_slice(payload).map_err(|e| format!("a click is not JSON: {e}"))?;
    if let Some(frame) = v.pointer("/header/frame_id") {
        let name = frame.as_str().map(|f| f.strip_prefix('/').unwrap_or(f));
        if name != Some(scene::FRAME) {
            return Err(format!(
                "a click in frame {frame}, not {}: set the 3D panel's display frame to {}",
                scene::FRAME,
                scene::FRAME
            ));
        }
    }
    let p = v.get("point").unwrap_or(&v);
    let coord = |k: &str| {
        p.get(k)
            .and_then(Value::as_f64)
            .filter(|c| c.is_finite())
            .ok_or_else(|| format!("a click needs a finite point.{k}, got {v}"))
    };
    let (x, y) = (coord("x")?, coord("y")?);
    let [x0, y0, x1, y1] = bounds;
    if !(x0..=x1).contains(&x) || !(y0..=y1).contains(&y) {
        return Err(format!(
            "({x}, {y}) lies outside the world [{x0}, {x1}] × [{y0}, {y1}]"
        ));
    }
    Ok([x, y])
}

/// The CCL command of a click: the route becomes that point, or it is appended.
pub fn waypoint_command(point: [f64; 2], append: bool) -> Value {
    if append {
        json!({"cmd": "waypoints", "points": [point], "append": true})
    } else {
        json!({"cmd": "waypoints", "points": [point]})
    }
}

fn to_parameter_value(v: &Value) -> Option<ParameterValue> {
    match v {
        Value::Bool(b) => Some(ParameterValue::Bool(*b)),
        Value::Number(n) => n.as_f64().map(ParameterValue::Float64),
        Value::String(s) => Some(ParameterValue::String(s.clone())),
        _ => None,
    }
}

/// The global fluid parameters of a `status` reply (`"global": {name: value}`) as the
/// Parameters panel lists them, `fluid.<name>`; only `names` when some are asked for.
/// Values that are not a number, string or bool are left out.
pub fn parameters_of(status: &Value, names: &[String]) -> Vec<Parameter> {
    let Some(global) = status.get("global").and_then(Value::as_object) else {
        return Vec::new();
    };
    global
        .iter()
        .map(|(k, v)| (format!("{PARAM_PREFIX}{k}"), v))
        .filter(|(name, _)| names.is_empty() || names.contains(name))
        .filter_map(|(name, v)| {
            Some(Parameter {
                name,
                r#type: None,
                value: Some(to_parameter_value(v)?),
            })
        })
        .collect()
}

/// The `set` command of one edited parameter (`fluid.<name>` = number, string or bool).
pub fn set_command(p: &Parameter) -> Result<Value, String> {
    let param = p
        .name
        .strip_prefix(PARAM_PREFIX)
        .filter(|n| !n.is_empty())
        .ok_or_else(|| format!("`{}` is not a CCL parameter ({PARAM_PREFIX}…)", p.name))?;
    let value = match &p.value {
        Some(ParameterValue::Float64(f)) if f.is_finite() => json!(f),
        Some(ParameterValue::Integer(i)) => json!(i),
        Some(ParameterValue::Bool(b)) => json!(b),
        Some(ParameterValue::String(s)) => json!(s),
        other => return Err(format!("`{}`: unsupported value {other:?}", p.name)),
    };
    Ok(json!({"cmd": "set", "param": param, "value": value}))
}

/// The CCL's reason for refusing, from a reply that is not `ok`.
pub fn refusal(reply: &Value) -> Option<String> {
    if reply.get("ok").and_then(Value::as_bool) == Some(true) {
        return None;
    }
    Some(
        reply
            .get("error")
            .and_then(Value::as_str)
            .map_or_else(|| format!("refused: {reply}"), str::to_string),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use fluidswarm_protocol::PoseEntry;

    const B: [f64; 4] = [0.0, 0.0, 20.0, 10.0];

    #[test]
    fn a_point_stamped_or_a_bare_point_is_a_click_inside_the_world() {
        let ps = br#"{"header":{"stamp":{"sec":1,"nsec":2},"frame_id":"world"},"point":{"x":3.5,"y":4,"z":0}}"#;
        assert_eq!(click_point(ps, B), Ok([3.5, 4.0]));
        assert_eq!(click_point(br#"{"x":1,"y":2}"#, B), Ok([1.0, 2.0]));
        for bad in [
            &br#"{"point":{"x":1}}"#[..],
            br#"{"point":{"x":"1","y":2}}"#,
            br#"not json"#,
            br#"[1,2]"#,
            br#"{"point":{"x":1e999,"y":2}}"#,
        ] {
            assert!(
                click_point(bad, B).is_err(),
                "{}",
                String::from_utf8_lossy(bad)
            );
        }
        // What Lichtblick's 3D panel sends (its display frame as frame_id, ROS time).
        let app = br#"{"header":{"stamp":{"sec":1766550000,"nsec":5e8},"frame_id":"/world"},"point":{"x":1,"y":2,"z":0}}"#;
        assert_eq!(click_point(app, B), Ok([1.0, 2.0]));
        for frame in [
            r#""map""#,
            r#""""#,
            "null",
            "7",
            r#""world/x""#,
            r#""//world""#,
        ] {
            let other = format!(r#"{{"header":{{"frame_id":{frame}}},"point":{{"x":1,"y":2}}}}"#);
            let e = click_point(other.as_bytes(), B).expect_err(frame);
            assert!(e.contains("display frame to world"), "{frame}: {e}");
        }
        let e = click_point(br#"{"point":{"x":25,"y":2}}"#, B).expect_err("outside");
        assert!(e.contains("outside the world"), "{e}");
        assert!(click_point(&vec![b' '; MAX_CLICK_BYTES + 1], B).is_err());
    }

    #[test]
    fn clicks_become_the_ccls_waypoints_commands() {
        let replace = waypoint_command([3.0, 4.0], false);
        let append = waypoint_command([3.0, 4.0], true);
        for (v, append) in [(replace, false), (append, true)] {
            let cmd = fluidswarm_protocol::CclCommand::from_json(v.to_string().as_bytes())
                .expect("a command the CCL parses");
            match cmd {
                fluidswarm_protocol::CclCommand::Waypoints {
                    points, append: a, ..
                } => {
                    assert_eq!(points, vec![[3.0, 4.0]]);
                    assert_eq!(a, append);
                }
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn parameters_come_from_the_status_and_go_back_as_set_commands() {
        let status = json!({"ok": true, "global": {"gas_constant": 0.5, "compressibility": "gas", "isolated_stop": true, "nested": {"a": 1}}});
        let all = parameters_of(&status, &[]);
        let names: Vec<&str> = all.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "fluid.compressibility",
                "fluid.gas_constant",
                "fluid.isolated_stop"
            ]
        );
        let one = parameters_of(&status, &["fluid.gas_constant".into()]);
        assert_eq!(one.len(), 1);
        assert_eq!(one[0].value, Some(ParameterValue::Float64(0.5)));
        let cmd = set_command(&one[0]).expect("set");
        assert_eq!(cmd, json!({"cmd":"set","param":"gas_constant","value":0.5}));
        fluidswarm_protocol::CclCommand::from_json(cmd.to_string().as_bytes()).expect("parses");
        let bad = Parameter {
            name: "gas_constant".into(),
            r#type: None,
            value: Some(ParameterValue::Float64(1.0)),
        };
        assert!(set_command(&bad).is_err());
        assert_eq!(
            refusal(&json!({"ok": false, "error": "no such parameter"})),
            Some("no such parameter".into())
        );
        assert_eq!(refusal(&json!({"ok": true})), None);
    }

    #[test]
    fn robots_that_leave_are_deleted_and_links_drawn_between_positions() {
        let facts = RunFacts {
            bounds: B,
            sensing_radius: 1.0,
            comm_radius: 3.0,
        };
        let mut s = Scene::new(facts);
        let e = |id, x| PoseEntry {
            id,
            position: [x, 1.0],
            z: 0.0,
            velocity: [0.0, 0.0],
            heading: None,
        };
        let p = |robots, links| TelemetryPoses::new(1, 0.05, robots, links);
        let f = s.frame(&p(vec![e(0, 1.0), e(1, 2.0)], vec![(0, 1), (1, 0)]));
        assert_eq!(f.robots.entities.len(), 2);
        assert_eq!(f.ranges.entities.len(), 4);
        assert_eq!(f.links.entities[0].lines[0].indices.len(), 2);
        let f = s.frame(&p(vec![e(0, 1.0)], Vec::new()));
        let dels: Vec<&str> = f.robots.deletions.iter().map(|d| d.id.as_str()).collect();
        assert_eq!(dels, ["robot/1"]);
    }
}
