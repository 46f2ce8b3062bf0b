//! The console's reading of a `status` reply: a few lines for a person, built only from
//! the fields the reply carries ([`crate::serve`]'s `status`). The reply is read as JSON,
//! not as a typed struct, because it may come from another version of the operator: a
//! field that is missing or of another type leaves out its part of the summary, never
//! the whole of it. `json status` prints the reply itself.

use serde_json::{Map, Value};

/// Most robot ids (and waypoints) a line lists before "… and N more".
pub const MAX_LISTED: usize = 10;

/// The summary of a `status` reply, one line per topic, without a final newline. A
/// refusal is one `error: …` line.
pub fn summary(reply: &Value) -> String {
    let Some(r) = reply.as_object() else {
        return format!("error: the status reply is not a JSON object: {reply}");
    };
    if r.get("ok").and_then(Value::as_bool) == Some(false) {
        let why = r
            .get("error")
            .and_then(Value::as_str)
            .map(one_line)
            .unwrap_or_else(|| "the operator refused `status` without a reason".into());
        return format!("error: {why}");
    }
    let lines: Vec<String> = [
        header(r),
        robots(r),
        param_set(r),
        lagging(r),
        deployment(r),
        guidance(r),
        metrics(r),
        timed_changes(r),
    ]
    .into_iter()
    .flatten()
    .collect();
    if lines.is_empty() {
        return "status: the reply has none of the fields this console reads; `json status` shows it whole".into();
    }
    lines.join("\n")
}

/// Collapse an error message onto one line.
fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// `items` joined by `sep`, the first [`MAX_LISTED`] only.
fn listed<T: ToString>(items: &[T], sep: &str) -> String {
    let shown: Vec<String> = items.iter().take(MAX_LISTED).map(T::to_string).collect();
    let mut s = shown.join(sep);
    if items.len() > MAX_LISTED {
        s.push_str(&format!(" … and {} more", items.len() - MAX_LISTED));
    }
    s
}

/// A list of robot ids; entries that are not ids are skipped.
fn ids(v: Option<&Value>) -> Option<Vec<u64>> {
    v.and_then(Value::as_array)
        .map(|a| a.iter().filter_map(Value::as_u64).collect())
}

fn u64_of(o: &Map<String, Value>, key: &str) -> Option<u64> {
    o.get(key).and_then(Value::as_u64)
}

fn f64_of(o: &Map<String, Value>, key: &str) -> Option<f64> {
    o.get(key).and_then(Value::as_f64)
}

/// `[x, y]` as "(x, y)".
fn point(v: &Value) -> Option<String> {
    match v.as_array()?.as_slice() {
        [x, y] => Some(format!("({}, {})", x.as_f64()?, y.as_f64()?)),
        _ => None,
    }
}

fn plural(n: u64, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

/// How many robots are alive: the count, or else the length of the list.
fn alive(r: &Map<String, Value>) -> Option<u64> {
    u64_of(r, "robots_alive").or_else(|| ids(r.get("alive")).map(|a| a.len() as u64))
}

fn line(topic: &str, parts: Vec<String>) -> Option<String> {
    (!parts.is_empty()).then(|| format!("{topic}: {}", parts.join(", ")))
}

/// "run R, sim time 12.35 s (tick 247), lockstep".
fn header(r: &Map<String, Value>) -> Option<String> {
    let mut parts = Vec::new();
    if let Some(run) = r.get("run").and_then(Value::as_str) {
        parts.push(format!("run {run}"));
    }
    match (f64_of(r, "sim_time"), u64_of(r, "tick")) {
        (Some(t), Some(tick)) => parts.push(format!("sim time {t:.2} s (tick {tick})")),
        (Some(t), None) => parts.push(format!("sim time {t:.2} s")),
        // `null`: the operator has not seen a world snapshot yet.
        (None, _) if r.get("sim_time").is_some_and(Value::is_null) => {
            parts.push("no world snapshot yet".into())
        }
        (None, _) => {}
    }
    match r.get("lockstep").and_then(Value::as_bool) {
        Some(true) => parts.push("lockstep".into()),
        Some(false) => parts.push("real time".into()),
        None => {}
    }
    (!parts.is_empty()).then(|| parts.join(", "))
}

/// "robots: 40 in the world, 38 alive, 2 silent (not heard for 2 s): 7, 12".
fn robots(r: &Map<String, Value>) -> Option<String> {
    let mut parts = Vec::new();
    if let Some(n) = u64_of(r, "robots_in_world") {
        parts.push(format!("{n} in the world"));
    }
    if let Some(n) = alive(r) {
        parts.push(format!("{n} alive"));
    }
    if let Some(silent) = ids(r.get("silent")) {
        if silent.is_empty() {
            parts.push("none silent".into());
        } else {
            parts.push(format!(
                "{} silent (not heard for {} s): {}",
                silent.len(),
                crate::serve::HEARD_WITHIN.as_secs(),
                listed(&silent, ", ")
            ));
        }
    }
    line("robots", parts)
}

/// "parameter set: version 5 (epoch 1), run by 36 of 38 alive robots; …".
fn param_set(r: &Map<String, Value>) -> Option<String> {
    let version = u64_of(r, "version")?;
    let mut s = match u64_of(r, "epoch") {
        Some(e) => format!("parameter set: version {version} (epoch {e})"),
        None => format!("parameter set: version {version}"),
    };
    // `lagging` holds the alive robots behind the set; the others run it.
    if let (Some(n), Some(lag)) = (alive(r), ids(r.get("lagging"))) {
        let running = n.saturating_sub(lag.len() as u64);
        s.push_str(&format!(", run by {running} of {n} alive robots"));
    }
    if let Some(p) = r.get("last_propagation").and_then(Value::as_object) {
        if let (Some(v), Some(ms)) = (u64_of(p, "version"), f64_of(p, "ms")) {
            s.push_str(&format!("; version {v} reached every robot in {ms:.0} ms"));
        }
    }
    Some(s)
}

/// "lagging (2): 3, 9" or "lagging: none".
fn lagging(r: &Map<String, Value>) -> Option<String> {
    let lag = ids(r.get("lagging"))?;
    Some(if lag.is_empty() {
        "lagging: none".into()
    } else {
        format!("lagging ({}): {}", lag.len(), listed(&lag, ", "))
    })
}

/// "deployment: adaptive (rule epsilon), injecting, 12 of 30 injected, 2 pending: 41, 42".
fn deployment(r: &Map<String, Value>) -> Option<String> {
    let d = r.get("deployment")?.as_object()?;
    let mode = d.get("mode").and_then(Value::as_str);
    let injecting = d.get("injecting").and_then(Value::as_bool);
    let injected = u64_of(d, "injected");
    let pending = ids(d.get("pending"));
    // An invariant run that never injected has nothing more to say.
    if mode == Some("invariant")
        && injecting != Some(true)
        && injected.unwrap_or(0) == 0
        && pending.as_ref().is_none_or(Vec::is_empty)
    {
        return Some("deployment: invariant (the robot count stays fixed)".into());
    }
    let mut parts = Vec::new();
    match (mode, d.get("rule").and_then(Value::as_str)) {
        (Some(m), Some(rule)) => parts.push(format!("{m} (rule {rule})")),
        (Some(m), None) => parts.push(m.to_string()),
        (None, _) => {}
    }
    let stopped = d.get("stopped").and_then(Value::as_str);
    match (injecting, stopped, f64_of(d, "stopped_at")) {
        (Some(true), _, _) => parts.push("injecting".into()),
        (_, Some(why), Some(t)) => parts.push(format!("stopped at {t:.2} s: {}", one_line(why))),
        (_, Some(why), None) => parts.push(format!("stopped: {}", one_line(why))),
        (Some(false), None, _) => parts.push("switched off".into()),
        (None, None, _) => {}
    }
    match (injected, u64_of(d, "budget")) {
        (Some(n), Some(b)) => parts.push(format!("{n} of {b} injected")),
        (Some(n), None) => parts.push(format!("{n} injected")),
        (None, _) => {}
    }
    match pending {
        Some(p) if p.is_empty() => parts.push("none pending".into()),
        Some(p) => parts.push(format!("{} pending: {}", p.len(), listed(&p, ", "))),
        None => {}
    }
    line("deployment", parts)
}

/// "guidance (global): route through 3 waypoints (16, 16) → (39, 7) → (49, 17), force 6".
/// Only the global guidance is in the reply; groups' and robots' are in `get`.
fn guidance(r: &Map<String, Value>) -> Option<String> {
    let g = r.get("guidance")?.as_object()?;
    let mode = g.get("mode").and_then(Value::as_str)?;
    let mut parts = Vec::new();
    match mode {
        "none" => parts.push("none (self-spreading)".into()),
        "direct" => {
            parts.push("direct".into());
            if let Some(f) = g.get("force").and_then(point) {
                parts.push(format!("force {f}"));
            }
            if let Some(fr) = f64_of(g, "reduction") {
                parts.push(format!("reduction {fr}"));
            }
        }
        "target" => match g.get("point").and_then(point) {
            Some(p) => parts.push(format!("target {p}")),
            None => parts.push("target".into()),
        },
        "route" => match g.get("waypoints").and_then(Value::as_array) {
            Some(w) => {
                let points: Vec<String> = w.iter().filter_map(point).collect();
                parts.push(format!(
                    "route through {} {}",
                    plural(points.len() as u64, "waypoint", "waypoints"),
                    listed(&points, " → ")
                ));
            }
            None => parts.push("route".into()),
        },
        other => parts.push(other.to_string()),
    }
    if let Some(m) = f64_of(g, "force_magnitude") {
        parts.push(format!("force {m}"));
    }
    line("guidance (global)", parts)
}

/// "metrics at 12.30 s: 38 robots, coverage 85.2 m², …" or "metrics: none yet".
fn metrics(r: &Map<String, Value>) -> Option<String> {
    let m = r.get("metrics")?;
    if m.is_null() {
        return Some("metrics: none yet".into());
    }
    let m = m.as_object()?;
    let mut parts = Vec::new();
    if let Some(n) = u64_of(m, "robots") {
        parts.push(plural(n, "robot", "robots"));
    }
    if let Some(a) = f64_of(m, "coverage_m2") {
        parts.push(format!("coverage {a:.1} m²"));
    }
    if let Some(v) = f64_of(m, "mean_speed") {
        parts.push(format!("mean speed {v:.2} m/s"));
    }
    if let Some(c) = u64_of(m, "components") {
        parts.push(plural(c, "component", "components"));
    }
    if let Some(n) = f64_of(m, "mean_neighbors") {
        parts.push(format!("{n:.1} neighbours on average"));
    }
    if let Some(d) = f64_of(m, "nearest_spacing") {
        parts.push(format!("nearest spacing {d:.2} m"));
    }
    if let Some(c) = u64_of(m, "collisions") {
        parts.push(plural(c, "collision", "collisions"));
    }
    let topic = match f64_of(m, "t") {
        Some(t) => format!("metrics at {t:.2} s"),
        None => "metrics".into(),
    };
    line(&topic, parts)
}

/// "timed changes: 1 of 2 applied", when the scenario has any.
fn timed_changes(r: &Map<String, Value>) -> Option<String> {
    let t = r.get("timed_changes")?.as_object()?;
    let total = u64_of(t, "total").filter(|n| *n > 0)?;
    let applied = u64_of(t, "applied")?;
    Some(format!("timed changes: {applied} of {total} applied"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// A reply as `serve` builds it, every field filled in.
    fn full() -> Value {
        json!({
            "ok": true,
            "run": "spread-1734",
            "version": 5,
            "epoch": 1,
            "lockstep": true,
            "sim_time": 12.35,
            "tick": 247,
            "robots_alive": 4,
            "robots_in_world": 5,
            "alive": [0, 1, 2, 3],
            "applied": {"0": 5, "1": 5, "2": 4},
            "lagging": [2, 3],
            "silent": [3],
            "last_propagation": {"version": 4, "ms": 118.6},
            "metrics": {
                "t": 12.3, "tick": 246, "robots": 5, "coverage_m2": 85.24,
                "mean_speed": 0.412, "mean_density": 1.1, "mean_separation": 1.0,
                "separation_std": 0.2, "mean_neighbors": 5.24, "components": 1,
                "collisions": 3, "delivered": 900, "dropped": 2, "late_frames": 0,
                "mean_neighbor_distance": 1.0, "neighbor_distance_std": 0.1,
                "nearest_spacing": 0.934, "nearest_spacing_std": 0.05
            },
            "guidance": {"mode": "route", "waypoints": [[16.0, 16.0], [39.0, 7.0], [49.5, 17.0]], "force_magnitude": 6.0},
            "global": {"gas_constant": 0.5},
            "deployment": {
                "mode": "adaptive", "injecting": true, "rule": "epsilon", "on": true,
                "stopped": null, "stopped_at": null, "injected": 12, "budget": 30,
                "pending": [41, 42], "children_running": 12, "entrances": [[0.8, 2.5]],
                "lambda": 4.0
            },
            "timed_changes": {"applied": 1, "total": 2}
        })
    }

    #[test]
    fn a_full_reply_reads_as_one_line_per_topic() {
        assert_eq!(
            summary(&full()),
            "run spread-1734, sim time 12.35 s (tick 247), lockstep\n\
             robots: 5 in the world, 4 alive, 1 silent (not heard for 2 s): 3\n\
             parameter set: version 5 (epoch 1), run by 2 of 4 alive robots; version 4 reached every robot in 119 ms\n\
             lagging (2): 2, 3\n\
             deployment: adaptive (rule epsilon), injecting, 12 of 30 injected, 2 pending: 41, 42\n\
             guidance (global): route through 3 waypoints (16, 16) → (39, 7) → (49.5, 17), force 6\n\
             metrics at 12.30 s: 5 robots, coverage 85.2 m², mean speed 0.41 m/s, 1 component, 5.2 neighbours on average, nearest spacing 0.93 m, 3 collisions\n\
             timed changes: 1 of 2 applied"
        );
    }

    #[test]
    fn long_lists_show_the_first_ten_and_how_many_more() {
        let mut r = full();
        r["robots_alive"] = json!(15);
        r["alive"] = json!((0..15).collect::<Vec<u32>>());
        r["lagging"] = json!((2..15).collect::<Vec<u32>>());
        r["silent"] = json!([]);
        let text = summary(&r);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[1], "robots: 5 in the world, 15 alive, none silent");
        assert_eq!(
            lines[2],
            "parameter set: version 5 (epoch 1), run by 2 of 15 alive robots; version 4 reached every robot in 119 ms"
        );
        assert_eq!(
            lines[3],
            "lagging (13): 2, 3, 4, 5, 6, 7, 8, 9, 10, 11 … and 3 more"
        );
        // Exactly ten listed: no shortening.
        r["lagging"] = json!((1..11).collect::<Vec<u32>>());
        assert_eq!(
            summary(&r).lines().nth(3),
            Some("lagging (10): 1, 2, 3, 4, 5, 6, 7, 8, 9, 10")
        );
        r["lagging"] = json!([]);
        assert_eq!(summary(&r).lines().nth(3), Some("lagging: none"));
    }

    #[test]
    fn a_refusal_is_one_error_line() {
        let r = json!({"ok": false, "error": "empty query: send a JSON command\nas the payload", "version": 2, "sim_time": 3.1});
        assert_eq!(
            summary(&r),
            "error: empty query: send a JSON command as the payload"
        );
        assert_eq!(
            summary(&json!({"ok": false, "version": 2})),
            "error: the operator refused `status` without a reason"
        );
        assert_eq!(
            summary(&json!([1, 2])),
            "error: the status reply is not a JSON object: [1,2]"
        );
    }

    #[test]
    fn a_reply_missing_fields_shows_what_is_there() {
        // An operator before epochs, silent robots, the world's count and deployment.
        let old = json!({
            "ok": true,
            "version": 3,
            "sim_time": null,
            "alive": [0, 1, 2],
            "lagging": [1],
            "metrics": null
        });
        assert_eq!(
            summary(&old),
            "no world snapshot yet\n\
             robots: 3 alive\n\
             parameter set: version 3, run by 2 of 3 alive robots\n\
             lagging (1): 1\n\
             metrics: none yet"
        );
        // Fields of another type are left out, the others still shown.
        let odd = json!({
            "ok": true,
            "version": "five",
            "robots_alive": 2,
            "lagging": "none",
            "silent": [1, "x"],
            "deployment": 7,
            "guidance": {"mode": "route", "waypoints": [[1.0, 2.0], [3.0], "x"]},
            "metrics": {"t": "soon", "robots": 2},
            "timed_changes": {"applied": 0, "total": 0}
        });
        assert_eq!(
            summary(&odd),
            "robots: 2 alive, 1 silent (not heard for 2 s): 1\n\
             guidance (global): route through 1 waypoint (1, 2)\n\
             metrics: 2 robots"
        );
        assert_eq!(
            summary(&json!({"ok": true, "sim_time": 1.0})),
            "sim time 1.00 s"
        );
        assert_eq!(
            summary(&json!({"ok": true})),
            "status: the reply has none of the fields this console reads; `json status` shows it whole"
        );
    }

    #[test]
    fn every_guidance_mode_and_deployment_state_reads() {
        let with = |key: &str, v: Value| {
            let mut r = json!({"ok": true});
            r[key] = v;
            summary(&r)
        };
        assert_eq!(
            with("guidance", json!({"mode": "none"})),
            "guidance (global): none (self-spreading)"
        );
        assert_eq!(
            with(
                "guidance",
                json!({"mode": "direct", "force": [10.0, -2.0], "reduction": 0.94})
            ),
            "guidance (global): direct, force (10, -2), reduction 0.94"
        );
        assert_eq!(
            with(
                "guidance",
                json!({"mode": "target", "point": [49.0, 17.0], "force_magnitude": 5.0})
            ),
            "guidance (global): target (49, 17), force 5"
        );
        let route: Vec<[f64; 2]> = (0..12).map(|i| [f64::from(i), 0.0]).collect();
        assert_eq!(
            with("guidance", json!({"mode": "route", "waypoints": route, "force_magnitude": 6.0})),
            "guidance (global): route through 12 waypoints (0, 0) → (1, 0) → (2, 0) → (3, 0) → (4, 0) → (5, 0) → (6, 0) → (7, 0) → (8, 0) → (9, 0) … and 2 more, force 6"
        );
        assert_eq!(
            with(
                "deployment",
                json!({"mode": "invariant", "injecting": false, "on": false, "stopped": null, "injected": 0, "budget": 0, "pending": []})
            ),
            "deployment: invariant (the robot count stays fixed)"
        );
        assert_eq!(
            with(
                "deployment",
                json!({"mode": "adaptive", "rule": "hold", "injecting": false, "on": true,
                       "stopped": "node budget of 30 spent", "stopped_at": 21.5,
                       "injected": 30, "budget": 30, "pending": []})
            ),
            "deployment: adaptive (rule hold), stopped at 21.50 s: node budget of 30 spent, 30 of 30 injected, none pending"
        );
        assert_eq!(
            with(
                "deployment",
                json!({"mode": "adaptive", "rule": "epsilon", "injecting": false, "on": false,
                       "stopped": null, "injected": 3, "budget": 30, "pending": [7]})
            ),
            "deployment: adaptive (rule epsilon), switched off, 3 of 30 injected, 1 pending: 7"
        );
    }
}
