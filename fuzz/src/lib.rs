//! The contracts the fuzz targets check, as plain functions: each cargo-fuzz target in
//! `fuzz_targets/` is one line calling one of them, and `tests/corpus.rs` feeds the same
//! functions the seed corpus and a few thousand mutated inputs on a stable toolchain.
//!
//! Every check panics (which libFuzzer reports as a crash) when the contract breaks:
//!
//! - the decoder never panics, whatever the bytes;
//! - what it accepts passes the type's own `validate()`/`check()`;
//! - what it accepts survives a round trip: encoding it again and decoding that gives
//!   an equal value (and, for postcard, the same bytes a second time).

use std::fmt::Debug;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use serde::Serialize;

use fluidswarm_protocol::{
    decode, encode, CclCommand, CclDecision, CclRound, DecodeError, DeployOutcome, DeployReply,
    DeployRequest, FieldBroadcast, Hello, Message, MetricsSample, ParamSet, RobotOutput, RunEnd,
    SensorFrame, Stop, WorldState, MAX_ADMISSIONS, MAX_COMMAND_BYTES, METRICS_CSV_HEADER,
    PROTOCOL_VERSION,
};
use fluidswarm_scenario::Scenario;

pub mod seeds;

/// Every target, in the order the README lists them.
pub const TARGETS: &[&str] = &[
    "decode_hello",
    "decode_frame",
    "decode_output",
    "decode_params",
    "decode_run_end",
    "decode_stop",
    "decode_round",
    "decode_decision",
    "decode_deploy_request",
    "decode_deploy_reply",
    "decode_field",
    "ros2_cdr",
    "ccl_command",
    "world_state",
    "metrics_json",
    "scenario_toml",
];

/// The check function of `target` (one of [`TARGETS`], or `ccl_apply` with the
/// `operator` feature).
pub fn check_fn(target: &str) -> Option<fn(&[u8])> {
    Some(match target {
        "decode_hello" => decode_hello,
        "decode_frame" => decode_frame,
        "decode_output" => decode_output,
        "decode_params" => decode_params,
        "decode_run_end" => decode_run_end,
        "decode_stop" => decode_stop,
        "decode_round" => decode_round,
        "decode_decision" => decode_decision,
        "decode_deploy_request" => decode_deploy_request,
        "decode_deploy_reply" => decode_deploy_reply,
        "decode_field" => decode_field,
        "ros2_cdr" => ros2_cdr,
        "ccl_command" => ccl_command,
        "world_state" => world_state,
        "metrics_json" => metrics_json,
        "scenario_toml" => scenario_toml,
        #[cfg(feature = "operator")]
        "ccl_apply" => operator::ccl_apply,
        _ => return None,
    })
}

/// The decode contract of one bus message type; `extra` checks what the receiver does
/// with an accepted message.
fn message<M>(data: &[u8], extra: impl FnOnce(&M))
where
    M: Message + PartialEq + Debug,
{
    let m = match decode::<M>(data) {
        Ok(m) => m,
        Err(e) => {
            // Error paths are used for counters and rate-limited logs: they must not panic.
            let _ = e.kind();
            let _ = e.to_string();
            if let DecodeError::Version { got, .. } = e {
                assert_ne!(
                    got,
                    PROTOCOL_VERSION,
                    "{}: version error for the right version",
                    M::NAME
                );
            }
            return;
        }
    };
    assert_eq!(
        m.version(),
        PROTOCOL_VERSION,
        "{}: decoded another version",
        M::NAME
    );
    if let Err(e) = m.validate() {
        panic!(
            "{}: decode accepted a message that does not validate: {e}\n{m:?}",
            M::NAME
        );
    }
    let bytes = encode(&m);
    // postcard's canonical encoding is never longer than any encoding it accepts.
    assert!(
        bytes.len() <= data.len(),
        "{}: re-encoding is {} bytes, the accepted input {}",
        M::NAME,
        bytes.len(),
        data.len()
    );
    let again = match decode::<M>(&bytes) {
        Ok(a) => a,
        Err(e) => panic!(
            "{}: re-encoded message does not decode: {e}\n{m:?}",
            M::NAME
        ),
    };
    assert_eq!(encode(&again), bytes, "{}: encoding not stable", M::NAME);
    // `m == m` fails only for a NaN, which `validate` refuses; compare anyway, so a NaN that
    // slipped through is reported by the assertion above or this one.
    assert_eq!(again, m, "{}: round trip changed the value", M::NAME);
    extra(&m);
}

pub fn decode_field(data: &[u8]) {
    message::<FieldBroadcast>(data, |b| {
        if let Err(e) = b.broadcast.validate() {
            panic!("FieldBroadcast accepted with an invalid broadcast: {e}");
        }
    });
}

/// The CDR decode contract of one ROS 2 message type: never panics; what it accepts
/// validates, and encodes to bytes that decode to a value encoding to the same bytes
/// (bytes, not values: a LaserScan range may be NaN, REP 117's "no return").
fn ros2<M>(data: &[u8])
where
    M: fluidswarm_ros2::Ros2Message + Debug,
{
    let m = match fluidswarm_ros2::decode::<M>(data) {
        Ok(m) => m,
        Err(e) => {
            let _ = e.kind();
            let _ = e.to_string();
            return;
        }
    };
    if let Err(e) = m.validate() {
        panic!(
            "{}: decode accepted what does not validate: {e}\n{m:?}",
            M::TYPE_NAME
        );
    }
    let bytes = fluidswarm_ros2::encode(&m);
    match fluidswarm_ros2::decode::<M>(&bytes) {
        Ok(again) => assert_eq!(
            fluidswarm_ros2::encode(&again),
            bytes,
            "{}: encoding not stable",
            M::TYPE_NAME
        ),
        Err(e) => panic!(
            "{}: re-encoded message does not decode: {e}\n{m:?}",
            M::TYPE_NAME
        ),
    }
}

/// Every ROS 2 message robot-node or world-sim `--ros2` reads from the bus, tried on the
/// same bytes (a publisher may put anything on any key).
pub fn ros2_cdr(data: &[u8]) {
    use fluidswarm_ros2::{LaserScan, Odometry, PoseStamped, TFMessage, Twist, TwistStamped};
    ros2::<Twist>(data);
    ros2::<TwistStamped>(data);
    ros2::<Odometry>(data);
    ros2::<PoseStamped>(data);
    ros2::<LaserScan>(data);
    ros2::<TFMessage>(data);
    // What the receivers do next with what they accepted: refuse, never panic.
    if let Ok(o) = fluidswarm_ros2::decode::<Odometry>(data) {
        let _ = fluidswarm_ros2::odometry_state(&o);
    }
    if let Ok(s) = fluidswarm_ros2::decode::<LaserScan>(data) {
        let pose = fluidswarm_ros2::Pose2 {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
        };
        for p in fluidswarm_ros2::scan_obstacles(&s, pose, 10.0) {
            assert!(p[0].is_finite() && p[1].is_finite(), "scan point {p:?}");
        }
    }
}

pub fn decode_hello(data: &[u8]) {
    message::<Hello>(data, |_| {});
}

pub fn decode_frame(data: &[u8]) {
    message::<SensorFrame>(data, |f| {
        assert!(f.obstacles.len() <= fluidswarm_protocol::MAX_OBSTACLE_POINTS);
        assert!(f.neighbors.len() <= fluidswarm_protocol::MAX_NEIGHBORS);
    });
}

pub fn decode_output(data: &[u8]) {
    message::<RobotOutput>(data, |o| {
        if let Err(e) = o.broadcast.validate() {
            panic!("RobotOutput accepted with an invalid broadcast: {e}");
        }
    });
}

pub fn decode_params(data: &[u8]) {
    message::<ParamSet>(data, |set| {
        // What a robot does with the set: pick its own parameters. They must validate
        // too, for every robot an override names and for one that none names.
        let mut ids: Vec<u32> = set
            .overrides
            .iter()
            .flat_map(|o| o.ids.iter().copied().take(4))
            .take(32)
            .collect();
        ids.push(u32::MAX);
        for id in ids {
            let (p, g, f) = set.for_robot(id);
            if let Err(e) = p.validate() {
                panic!("ParamSet::for_robot({id}): invalid parameters: {e}");
            }
            if let Err(e) = g.validate() {
                panic!("ParamSet::for_robot({id}): invalid guidance: {e}");
            }
            assert!(
                f.iter().all(|x| x.is_finite()),
                "for_robot({id}): body force {f:?}"
            );
        }
    });
}

pub fn decode_run_end(data: &[u8]) {
    message::<RunEnd>(data, |r| {
        assert!(r.reason.chars().count() <= fluidswarm_protocol::MAX_REASON_CHARS);
    });
}

pub fn decode_stop(data: &[u8]) {
    message::<Stop>(data, |s| {
        assert!(s.reason.chars().count() <= fluidswarm_protocol::MAX_REASON_CHARS);
    });
}

/// `ccl/round` (world-sim → ccl-operator, the query payload): the bodies at the start of
/// the tick. ccl-operator decides on the state and keeps it for `status`; the same bodies
/// travel as `world/state` JSON, so that round trip must hold too.
pub fn decode_round(data: &[u8]) {
    message::<CclRound>(data, |r| {
        let s = &r.state;
        assert!(s.time.is_finite() && s.time >= 0.0 && s.dt.is_finite() && s.dt > 0.0);
        assert!(
            s.robots.windows(2).all(|w| w[0].id < w[1].id),
            "CclRound accepted with bodies out of id order"
        );
        for b in &s.robots {
            assert!(
                b.position.iter().chain(&b.velocity).all(|x| x.is_finite()),
                "CclRound accepted with a non-finite body: {b:?}"
            );
        }
        let json = s.to_json();
        match WorldState::from_json(json.as_bytes()) {
            Ok(b) => assert_json_round_trip(&b, s, "round's world state", &json),
            Err(e) => panic!("a round's state is refused as world/state JSON: {e}\n{json}"),
        }
    });
}

/// `host/<name>/deploy` query payload (ccl-operator → a host agent): the agent starts a
/// robot-node at the spawn it names.
pub fn decode_deploy_request(data: &[u8]) {
    message::<DeployRequest>(data, |r| {
        assert!(
            r.spawn.iter().all(|x| x.is_finite()),
            "DeployRequest accepted with a non-finite spawn: {r:?}"
        );
    });
}

/// `host/<name>/deploy` reply (a host agent → ccl-operator): started, or refused with a
/// reason the operator logs.
pub fn decode_deploy_reply(data: &[u8]) {
    message::<DeployReply>(data, |r| {
        if let DeployOutcome::Refused { reason } = &r.outcome {
            assert!(reason.chars().count() <= fluidswarm_protocol::MAX_REASON_CHARS);
        }
    });
}

/// `ccl/round` reply (ccl-operator → world-sim): the decision world-sim acts on — the set
/// every frame of the tick names, the robots it admits there, the next round.
pub fn decode_decision(data: &[u8]) {
    message::<CclDecision>(data, |d| {
        assert!(
            d.admit.len() <= MAX_ADMISSIONS,
            "{} admissions",
            d.admit.len()
        );
        assert!(
            d.admit.windows(2).all(|w| w[0].id < w[1].id),
            "CclDecision accepted with admissions out of id order"
        );
        for a in &d.admit {
            assert!(
                a.spawn.iter().all(|x| x.is_finite()),
                "CclDecision accepted with a non-finite spawn: {a:?}"
            );
        }
        if let Some(n) = d.next_round {
            assert!(n > d.tick, "next_round {n} not after tick {}", d.tick);
        }
        // World-sim stamps the decision's set into every frame of the tick: a frame
        // carrying it must still be accepted. The set itself is one the robots take, and
        // the world's authority over the radio can be built from it.
        let stamp = d.set.stamp();
        assert!(
            d.set.validate().is_ok(),
            "CclDecision accepted with a bad set"
        );
        let authority = fluidswarm_protocol::Authority::from_set(&d.set);
        assert!(authority.max_comm_radius() > 0.0 && authority.max_comm_radius().is_finite());
        let frame = SensorFrame {
            version: PROTOCOL_VERSION,
            id: 0,
            tick: d.tick,
            time: 0.0,
            position: [0.0, 0.0],
            z: 0.0,
            velocity: [0.0, 0.0],
            obstacles: Vec::new(),
            neighbors: Vec::new(),
            params: Some(stamp),
            drive: None,
        };
        match decode::<SensorFrame>(&encode(&frame)) {
            Ok(f) => assert_eq!(f.params, Some(stamp), "frame lost the decision's stamp"),
            Err(e) => panic!("a frame naming the decision's set {stamp} is refused: {e}"),
        }
    });
}

/// Whether this build's serde_json reads back every float it writes. By default it does
/// not: its fast float parser can land one ULP off for 16-17 significant digits, e.g.
/// `"1.3333333333333335"` reads as 1.3333333333333337 (serde_json's `float_roundtrip`
/// feature makes it exact). See README.md, finding 1.
pub fn json_floats_exact() -> bool {
    static EXACT: OnceLock<bool> = OnceLock::new();
    *EXACT.get_or_init(|| {
        serde_json::from_str::<f64>("1.3333333333333335").ok() == Some(1.333_333_333_333_333_5)
    })
}

/// Whether two floats are equal or (when serde_json's parser is not exact) adjacent.
fn float_close(a: f64, b: f64) -> bool {
    a == b
        || (!json_floats_exact()
            && a.is_finite()
            && b.is_finite()
            && a.is_sign_negative() == b.is_sign_negative()
            && a.to_bits().abs_diff(b.to_bits()) <= 1)
}

fn json_close(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    use serde_json::Value as V;
    match (a, b) {
        (V::Number(x), V::Number(y)) if x.is_f64() && y.is_f64() => float_close(
            x.as_f64().unwrap_or(f64::NAN),
            y.as_f64().unwrap_or(f64::NAN),
        ),
        (V::Array(x), V::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(x, y)| json_close(x, y))
        }
        (V::Object(x), V::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| json_close(v, w)))
        }
        _ => a == b,
    }
}

/// A JSON round trip gave `back` for `orig`: equal, or — only while serde_json's float
/// parser is inexact — equal up to one ULP in each float.
pub fn assert_json_round_trip<T: Serialize + PartialEq + Debug>(
    back: &T,
    orig: &T,
    what: &str,
    json: &str,
) {
    if back == orig {
        return;
    }
    let close = match (serde_json::to_value(back), serde_json::to_value(orig)) {
        (Ok(b), Ok(o)) => json_close(&b, &o),
        _ => false,
    };
    assert!(
        close,
        "round trip changed the {what}\n  read back: {back:?}\n  original:  {orig:?}\nre-serialised as {json}"
    );
}

/// `ccl/command`: [`CclCommand::from_json`], then the JSON round trip.
pub fn ccl_command(data: &[u8]) {
    let cmd = match CclCommand::from_json(data) {
        Ok(c) => c,
        Err(e) => {
            assert!(!e.is_empty(), "empty refusal");
            return;
        }
    };
    if let Err(e) = cmd.check() {
        panic!("from_json accepted a command that fails check(): {e}\n{cmd:?}");
    }
    let _ = (cmd.name(), cmd.is_query(), cmd.target());
    let json = match serde_json::to_vec(&cmd) {
        Ok(j) => j,
        Err(e) => panic!("accepted command does not serialise: {e}\n{cmd:?}"),
    };
    // Integers come back as floats (`[1,2]` -> `[1.0,2.0]`), so a command near the size
    // limit can re-serialise past it; only then is the limit bypassed for the round trip.
    let back = if json.len() <= MAX_COMMAND_BYTES {
        CclCommand::from_json(&json)
    } else {
        serde_json::from_slice::<CclCommand>(&json)
            .map_err(|e| e.to_string())
            .and_then(|c| c.check().map(|()| c))
    };
    match back {
        Ok(b) => assert_json_round_trip(&b, &cmd, "command", &String::from_utf8_lossy(&json)),
        Err(e) => panic!(
            "re-serialised command is refused: {e}\n{}",
            String::from_utf8_lossy(&json)
        ),
    }
}

/// `world/state`: [`WorldState::from_json`], then the JSON round trip.
pub fn world_state(data: &[u8]) {
    let s = match WorldState::from_json(data) {
        Ok(s) => s,
        Err(e) => {
            assert!(!e.is_empty(), "empty refusal");
            return;
        }
    };
    assert!(s.time.is_finite() && s.time >= 0.0 && s.dt.is_finite() && s.dt > 0.0);
    let json = s.to_json();
    match WorldState::from_json(json.as_bytes()) {
        Ok(b) => assert_json_round_trip(&b, &s, "world state", &json),
        Err(e) => panic!("re-serialised state is refused: {e}\n{json}"),
    }
}

/// `telemetry/metrics`: [`MetricsSample::from_json`], then the JSON round trip and the
/// CSV row.
pub fn metrics_json(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let m = match MetricsSample::from_json(text) {
        Ok(m) => m,
        Err(e) => {
            let _ = e.to_string();
            return;
        }
    };
    for (name, v) in [
        ("t", m.t),
        ("coverage_m2", m.coverage_m2),
        ("mean_speed", m.mean_speed),
        ("mean_density", m.mean_density),
        ("mean_separation", m.mean_separation),
        ("separation_std", m.separation_std),
        ("mean_neighbors", m.mean_neighbors),
        ("mean_neighbor_distance", m.mean_neighbor_distance),
        ("neighbor_distance_std", m.neighbor_distance_std),
        ("nearest_spacing", m.nearest_spacing),
        ("nearest_spacing_std", m.nearest_spacing_std),
    ] {
        assert!(v.is_finite(), "JSON gave a non-finite `{name}`: {v}");
    }
    let json = m.to_json();
    match MetricsSample::from_json(&json) {
        Ok(b) => assert_json_round_trip(&b, &m, "metrics sample", &json),
        Err(e) => panic!("re-serialised sample is refused: {e}\n{json}"),
    }
    let row = m.csv_row();
    assert_eq!(
        row.split(',').count(),
        METRICS_CSV_HEADER.split(',').count(),
        "CSV row {row}"
    );
}

/// Directory the scenario target resolves relative paths against: it holds the terrain
/// images the seed scenarios name (`terrain/indoor-rubble.png`, `terrain/outdoor-hills.png`,
/// `hills.png`).
pub fn assets_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets")
}

/// Most `--set` overrides taken from one input.
pub const MAX_FUZZ_OVERRIDES: usize = 4;

/// A scenario input: the TOML text, then up to [`MAX_FUZZ_OVERRIDES`] `KEY=VALUE`
/// overrides, separated by NUL bytes (`text\0fluid.mass=2\0robots.count=3`). Invalid
/// UTF-8 is replaced, not refused, so every input reaches the parser.
pub fn split_scenario_input(data: &[u8]) -> (String, Vec<String>) {
    let mut parts = data.split(|&b| b == 0);
    let text = String::from_utf8_lossy(parts.next().unwrap_or_default()).into_owned();
    let overrides = parts
        .take(MAX_FUZZ_OVERRIDES)
        .map(|p| String::from_utf8_lossy(p).into_owned())
        .collect();
    (text, overrides)
}

/// The inverse of [`split_scenario_input`], for seeds.
pub fn join_scenario_input(text: &str, overrides: &[&str]) -> Vec<u8> {
    let mut v = text.as_bytes().to_vec();
    for o in overrides {
        v.push(0);
        v.extend_from_slice(o.as_bytes());
    }
    v
}

/// The scenario loader: [`Scenario::from_toml_str`] with overrides; an accepted scenario
/// validates, can place its robots, and [`Scenario::to_toml_string`] loads back equal.
pub fn scenario_toml(data: &[u8]) {
    let (text, overrides) = split_scenario_input(data);
    let base = assets_dir();
    let s = match Scenario::from_toml_str(&text, &base, "fuzz.toml", &overrides) {
        Ok(s) => s,
        Err(e) => {
            let _ = e.to_string();
            let _ = e.key();
            return;
        }
    };
    if let Err(e) = s.validate() {
        panic!("loaded scenario does not validate: {e}");
    }
    match s.try_spawn_positions() {
        Ok(p) => assert_eq!(p.len(), s.robots.count as usize, "spawn positions"),
        Err(e) => panic!("validated scenario cannot place its robots: {e}"),
    }
    if let Err(e) = s.resolved_bounds() {
        panic!("validated scenario has no bounds: {e}");
    }
    if let Err(e) = s.robot_params(0).validate() {
        panic!("robot_params(0) does not validate: {e}");
    }
    if let Err(e) = s.guidance().validate() {
        panic!("guidance() does not validate: {e}");
    }
    let written = s.to_toml_string();
    match Scenario::from_toml_str(&written, &base, "round-trip.toml", &[]) {
        Ok(back) => assert_eq!(
            back, s,
            "round trip changed the scenario; written as\n{written}"
        ),
        Err(e) => panic!("written scenario does not load: {e}\n--- written ---\n{written}"),
    }
}

#[cfg(feature = "operator")]
pub mod operator;
