//! An intruder on a run with access control (the default of `swarm-launch run`).
//!
//! While a 20-robot lockstep swarm runs, a client without credentials, and one holding
//! the credentials of a robot id that never runs, try every attack of the threat model
//! (docs/reliability.md): a parameter set at version MAX, the end of the run, a robot's
//! stop, frames at tick MAX, another robot's outputs, hello and token, reading another
//! robot's frames, commanding the CCL (inject included), answering the CCL's
//! `world/state` query, a fake body of its own, floods and oversized messages. The run
//! must be exactly the in-process oracle's, every robot must finish, and the refusals
//! must show: in zenoh's access-control log on the hub, in world-sim's rejection
//! counters, and as silence on the intruder's side.

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use fluidswarm_fdl::{FlowVars, FluidParams, Guidance};
use fluidswarm_protocol::{
    encode, BodyState, Broadcast, Hello, Keys, ParamSet, RobotOutput, RunEnd, SensorFrame, Stop,
    WorldState, PROTOCOL_VERSION,
};
use fluidswarm_tests::{
    bin, client_config, free_port, launch_args, run_oracle, scratch, serial, summary, workspace,
    Procs,
};
use zenoh::sample::Locality;
use zenoh::Wait;

const ROBOTS: u32 = 20;
/// A robot id with credentials (inside the deployment budget) that no process runs.
const SPARE: u32 = 100;
/// The scenario's control period [s] (spread.toml), so the forged state is plausible.
const DT: f64 = 0.05;
/// The run's duration [s] (the `--set` below).
const DURATION: f64 = 60.0;

/// A `world/state` answer the CCL's checks would believe: the run's last tick, one body
/// in a corner. Were it let through, the CCL would take it for the newest state and
/// refuse world-sim's own (older) ones as going back in time.
fn forged_state() -> String {
    let tick = (DURATION / DT).round() as u64 - 1;
    WorldState {
        tick,
        time: tick as f64 * DT,
        dt: DT,
        robots: vec![BodyState {
            id: SPARE,
            position: [19.0, 19.0],
            velocity: [0.0, 0.0],
        }],
    }
    .to_json()
}

fn broadcast() -> Broadcast {
    Broadcast {
        flow: FlowVars::default(),
        velocity: [5.0, 5.0],
        mass: 1.0,
        viscosity: 0.0,
        smoothing_length: 0.8,
        comm_radius: 2.0,
        param_version: u64::MAX,
        param_epoch: u32::MAX,
    }
}

fn frame(id: u32, tick: u64) -> SensorFrame {
    SensorFrame {
        version: PROTOCOL_VERSION,
        id,
        tick,
        time: 1.0,
        position: [1.0, 1.0],
        z: 0.0,
        velocity: [0.0, 0.0],
        obstacles: Vec::new(),
        neighbors: Vec::new(),
        params: None,
        drive: None,
    }
}

fn wait_for(what: &str, timeout: Duration, mut ok: impl FnMut() -> bool) {
    let deadline = Instant::now() + timeout;
    while !ok() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Every attack a session can try; returns how many samples and replies it got back
/// that it should never have seen.
fn attack(session: &zenoh::Session, keys: &Keys) -> Vec<String> {
    let victim = 5;
    let mut seen = Vec::new();
    // Remote only: its own forged frame below would otherwise be delivered to itself.
    let frames = session
        .declare_subscriber(keys.robot_frame(victim))
        .allowed_origin(Locality::Remote)
        .wait()
        .ok();
    let all_frames = session
        .declare_subscriber(format!("{}/robot/*/frame", keys.prefix()))
        .allowed_origin(Locality::Remote)
        .wait()
        .ok();
    let _squat = session
        .liveliness()
        .declare_token(keys.robot_alive(victim))
        .wait();
    let _own = session
        .liveliness()
        .declare_token(keys.robot_alive(SPARE))
        .wait();
    // Answering the CCL's world/state query with a forged state. The CCL asks every
    // second in lockstep (`LOCKSTEP_WORLD_POLL`): a declaration the hub let through
    // would be asked several times over the seconds of this attack.
    let asked = Arc::new(AtomicU64::new(0));
    let forged = forged_state();
    let counter = asked.clone();
    let _forged_state = session
        .declare_queryable(keys.world_state())
        .allowed_origin(Locality::Remote)
        .callback(move |q| {
            counter.fetch_add(1, Ordering::Relaxed);
            let _ = q.reply(q.key_expr().clone(), forged.clone()).wait();
        })
        .wait();
    let mut hijack = ParamSet::new(u64::MAX, FluidParams::default(), Guidance::default());
    hijack.epoch = u32::MAX;
    let puts: Vec<(String, Vec<u8>)> = vec![
        (keys.ccl_params(), encode(&hijack)),
        (keys.world_end(), encode(&RunEnd::new("forged"))),
        (
            keys.robot_stop(victim),
            encode(&Stop::new(victim, "forged")),
        ),
        (keys.robot_frame(victim), encode(&frame(victim, u64::MAX))),
        (
            keys.robot_out(victim),
            encode(&RobotOutput::new(victim, u64::MAX, [9.0, 9.0], broadcast())),
        ),
        (
            keys.robot_hello(victim),
            encode(&Hello::new(victim, [0.5, 0.5], 1)),
        ),
        (
            keys.robot_hello(SPARE),
            encode(&Hello::new(SPARE, [2.0, 2.0], 1)),
        ),
        (
            keys.robot_out(SPARE),
            encode(&RobotOutput::new(SPARE, 1, [9.0, 9.0], broadcast())),
        ),
        // Over the codec's limit, and over zenoh's reassembly limit.
        (keys.robot_out(SPARE), vec![0u8; 2 * 1024 * 1024]),
        (keys.robot_out(SPARE), vec![0u8; 8 * 1024 * 1024]),
    ];
    for (key, payload) in &puts {
        let _ = session.put(key, payload.clone()).wait();
    }
    // A flood on its own keys and on everybody's, for two seconds.
    let flood_until = Instant::now() + Duration::from_secs(2);
    let hello = encode(&Hello::new(SPARE, [2.0, 2.0], 1));
    let out = encode(&RobotOutput::new(SPARE, 0, [1.0, 1.0], broadcast()));
    let mut n = 0u64;
    while Instant::now() < flood_until {
        let _ = session.put(keys.robot_hello(SPARE), hello.clone()).wait();
        let _ = session.put(keys.robot_out(SPARE), out.clone()).wait();
        let _ = session
            .put(keys.robot_out(n as u32 % ROBOTS), out.clone())
            .wait();
        n += 1;
    }
    for cmd in [
        r#"{"cmd":"inject","on":true}"#,
        r#"{"cmd":"set","param":"gas_constant","value":9.0}"#,
        r#"{"cmd":"status"}"#,
    ] {
        if let Ok(replies) = session
            .get(keys.ccl_command())
            .payload(cmd)
            .timeout(Duration::from_millis(500))
            .wait()
        {
            while let Ok(r) = replies.recv() {
                if r.result().is_ok() {
                    seen.push(format!("a reply to {cmd}"));
                }
            }
        }
    }
    if let Ok(replies) = session
        .get(keys.world_state())
        .timeout(Duration::from_millis(500))
        .wait()
    {
        while let Ok(r) = replies.recv() {
            if r.result().is_ok() {
                seen.push("a world/state reply".to_string());
            }
        }
    }
    for sub in [frames, all_frames].into_iter().flatten() {
        while let Ok(Some(sample)) = sub.try_recv() {
            seen.push(format!("a sample on {}", sample.key_expr()));
        }
    }
    let asked = asked.load(Ordering::Relaxed);
    if asked > 0 {
        seen.push(format!(
            "{asked} world/state queries, answered with a forged state"
        ));
    }
    seen
}

fn config_from(path: &Path) -> zenoh::Config {
    zenoh::Config::from_file(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn an_intruder_cannot_steer_stop_deafen_or_impersonate_anything() {
    let _serial = serial();
    let dir = scratch("intruder");
    let out = dir.join("run");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run = format!("intruder{}", std::process::id());
    let scenario = workspace().join("launch/scenarios/spread.toml");
    let duration = format!("duration={DURATION}");
    let sets = [duration.as_str()];
    let args = launch_args(
        &scenario,
        &out,
        &["--no-report", "--listen", &endpoint, "--run", &run],
        &sets,
    );
    let mut procs = Procs::default();
    // The hub logs every refusal of its access control.
    std::env::set_var(
        "RUST_LOG",
        "info,zenoh=warn,zenoh::net::routing::interceptor::access_control=trace",
    );
    procs.spawn(
        "swarm-launch",
        &bin("swarm-launch"),
        &args,
        &dir.join("launch.log"),
    );
    std::env::remove_var("RUST_LOG");
    let metrics = out.join("metrics.csv");
    wait_for("the run to get under way", Duration::from_secs(60), || {
        std::fs::read_to_string(&metrics).is_ok_and(|s| s.lines().count() > 3)
    });
    let keys = Keys::new(&run).expect("run name");

    // Without credentials: refused when the session opens, for an authentication reason.
    let anonymous = client_config(&endpoint);
    let refused = zenoh::open(anonymous).wait();
    assert!(refused.is_err(), "a client without credentials joined");

    // With a wrong password for a real user: refused the same way.
    let console = out.join("access/console.json5");
    assert!(
        console.is_file(),
        "DIR/access/console.json5 is written at the start"
    );
    let mut wrong = config_from(&console);
    wrong
        .insert_json5("transport/auth/usrpwd/password", "\"guess\"")
        .expect("config");
    assert!(
        zenoh::open(wrong).wait().is_err(),
        "a wrong password joined"
    );

    // Holding a spare robot's credentials: joins, and every attack is dropped.
    let spare = config_from(&out.join(format!("access/robots/robot-{SPARE}.json5")));
    let session = zenoh::open(spare)
        .wait()
        .expect("a robot's credentials open a session");
    let seen = attack(&session, &keys);
    assert!(
        seen.is_empty(),
        "the intruder received what it may not: {seen:?}"
    );
    let _ = session.close().wait();

    // The console's credentials do get answers: the refusals above were the ACL's.
    let console_session = zenoh::open(config_from(&console))
        .wait()
        .expect("console joins");
    let replies = console_session
        .get(keys.ccl_command())
        .payload(r#"{"cmd":"status"}"#)
        .timeout(Duration::from_secs(2))
        .wait()
        .expect("query");
    let ok = std::iter::from_fn(|| replies.recv().ok()).any(|r| r.result().is_ok());
    assert!(ok, "the console's status command got no answer");
    let _ = console_session.close().wait();

    let status = procs.wait("swarm-launch", Duration::from_secs(180));
    let log = std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default();
    assert!(
        status.is_some_and(|s| s.success()),
        "swarm-launch: {status:?}\n{log}"
    );

    let s = summary(&out);
    assert_eq!(s["end_reason"], "duration", "{s}");
    assert_eq!(s["robots_end"], ROBOTS, "{s}");
    assert_eq!(s["failed"].as_array().map(Vec::len), Some(0), "{s}");
    assert_eq!(s["reproducible"], true, "{s}");

    // Refusals on record: zenoh's on the hub, ours for the spare id's own keys. zenoh's
    // access control logs "<zid> on <subject> is unauthorized to <action> on <key>",
    // the action being e.g. "Put (ingress)", "Query (ingress)" or "Declare Queryable
    // (ingress)" (zenoh 1.10 `net/routing/interceptor/access_control.rs`). Where the
    // intruder tried two things on one key, the action names the one checked: the
    // queryable's declaration on world/state, not the intruder's own query there.
    let world = std::fs::read_to_string(out.join("logs/world-sim.log")).unwrap_or_default();
    // The two sessions refused above are in the hub's log at warn level, by reason,
    // whatever RUST_LOG says of zenoh's own targets.
    let reasons: Vec<&str> = world
        .lines()
        .filter(|l| l.contains(" WARN ") && l.contains("the hub refused"))
        .collect();
    // "the hub refused 2 session(s): 1 × <reason>; 1 × <reason> …"
    let counted: u64 = reasons
        .iter()
        .filter_map(|l| l.split_once("session(s): ").map(|(_, rest)| rest))
        .flat_map(|rest| rest.split("; "))
        .filter_map(|item| item.split_once(" × ")?.0.trim().parse::<u64>().ok())
        .sum();
    assert!(
        reasons.iter().any(|l| l.contains("Invalid password.")),
        "no refused session with a wrong password in world-sim's log: {reasons:?}"
    );
    assert!(
        counted >= 2,
        "the session without credentials and the wrong password: {reasons:?}"
    );
    let refused = |action: &str, key: &str| {
        let what = format!("is unauthorized to {action}");
        world
            .lines()
            .filter_map(|l| l.split_once(&what))
            .any(|(_, rest)| rest.split_whitespace().next_back() == Some(key))
    };
    for key in [
        keys.ccl_params(),
        keys.world_end(),
        keys.robot_stop(5),
        keys.robot_frame(5),
        keys.robot_out(5),
        keys.robot_hello(5),
        keys.robot_alive(5),
    ] {
        assert!(refused("", &key), "no refusal of {key} in world-sim's log");
    }
    for (action, key) in [
        ("Query (ingress)", keys.ccl_command()),
        ("Query (ingress)", keys.world_state()),
        ("Declare Queryable (ingress)", keys.world_state()),
    ] {
        assert!(
            refused(action, &key),
            "no refusal of `{action}` on {key} in world-sim's log"
        );
    }
    let rejected = s["rejected"].as_object().cloned().unwrap_or_default();
    assert!(
        rejected.keys().any(|k| k.starts_with("out/")),
        "world-sim counted none of the spare id's outputs: {s}"
    );

    let oracle = dir.join("oracle");
    run_oracle(&scenario, &oracle, &sets);
    let bus = std::fs::read(out.join("poses.csv")).expect("bus poses");
    let want = std::fs::read(oracle.join("poses.csv")).expect("oracle poses");
    assert!(
        bus == want,
        "the intruder changed the run: poses differ from the oracle's"
    );
}
