//! Spare budget ids cannot outvote the swarm or wedge the CCL's stamps.
//!
//! An 8-robot real-time run whose access directory also holds credentials for the
//! deployment budget's spare ids. An attacker holds the liveliness tokens of 12 spare
//! ids (more than there are live robots) and reports, on each one's own applied key, a
//! stamp the CCL never issued: `(u32::MAX, u64::MAX)`, first with no seal and then with
//! the seal of a genuine set it read on `ccl/params`. The CCL must adopt none of it: its
//! epoch stays 1, a `set` command that follows is applied by all 8 robots, and the CCL
//! logs the forgery. Only robots with a body in the world count, and only stamps the CCL
//! sealed (docs/reliability.md).

use std::path::Path;
use std::time::{Duration, Instant};

use fluidswarm_protocol::{decode, encode, Applied, Keys, ParamSet, ParamStamp};
use fluidswarm_tests::{launch_under_way, scratch, serial, workspace};
use serde_json::Value;
use zenoh::Wait;

const ROBOTS: u32 = 8;
/// Spare ids the attacker holds: more than the live robots.
const SPARES: std::ops::Range<u32> = 8..20;

fn config_from(path: &Path) -> zenoh::Config {
    zenoh::Config::from_file(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn command(session: &zenoh::Session, keys: &Keys, cmd: &str) -> Value {
    let replies = session
        .get(keys.ccl_command())
        .payload(cmd)
        .timeout(Duration::from_secs(5))
        .wait()
        .expect("query");
    let reply = replies
        .recv()
        .unwrap_or_else(|e| panic!("no answer to {cmd}: {e}"));
    let bytes = reply
        .result()
        .unwrap_or_else(|e| panic!("{cmd} answered with an error: {e:?}"))
        .payload()
        .to_bytes()
        .to_vec();
    serde_json::from_slice(&bytes).expect("a JSON answer")
}

/// What `robot/<id>/applied` says each of the run's robots runs, per the CCL's status.
fn applied_versions(status: &Value) -> Vec<Option<u64>> {
    (0..ROBOTS)
        .map(|id| status["applied"][id.to_string()].as_u64())
        .collect()
}

#[test]
fn spare_ids_reporting_forged_stamps_neither_move_the_epoch_nor_block_a_change() {
    let _serial = serial();
    let dir = scratch("forged-stamps");
    let out = dir.join("run");
    let run = format!("forged{}", std::process::id());
    let scenario = workspace().join("launch/scenarios/spread.toml");
    let count = format!("robots.count={ROBOTS}");
    let sets = [count.as_str(), "clock=realtime", "duration=30"];
    let (mut procs, _) = launch_under_way(&scenario, &dir, &out, &run, &sets);
    let keys = Keys::new(&run).expect("run name");
    let console = out.join("access/console.json5");
    let console = zenoh::open(config_from(&console))
        .wait()
        .expect("the console joins");
    // Every robot reports the initial set before the attack starts.
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let s = command(&console, &keys, r#"{"cmd":"status"}"#);
        if applied_versions(&s).iter().all(|v| *v == Some(1)) {
            break;
        }
        assert!(Instant::now() < deadline, "robots never reported: {s}");
        std::thread::sleep(Duration::from_millis(200));
    }

    // The attacker: one session per spare id, each with its token and its forged report.
    let attackers: Vec<(u32, zenoh::Session)> = SPARES
        .map(|id| {
            let path = out.join(format!("access/robots/robot-{id}.json5"));
            let s = zenoh::open(config_from(&path))
                .wait()
                .unwrap_or_else(|e| panic!("robot-{id}'s credentials open a session: {e}"));
            (id, s)
        })
        .collect();
    let _tokens: Vec<_> = attackers
        .iter()
        .map(|(id, s)| {
            s.liveliness()
                .declare_token(keys.robot_alive(*id))
                .wait()
                .expect("a spare id's own token")
        })
        .collect();
    // A genuine seal, read where every robot reads its set.
    let genuine = attackers[0]
        .1
        .get(keys.ccl_params())
        .timeout(Duration::from_secs(5))
        .wait()
        .expect("query")
        .recv()
        .expect("the CCL answers ccl/params");
    let genuine: ParamSet =
        decode(&genuine.result().expect("a set").payload().to_bytes()).expect("a set");
    let forged = ParamStamp {
        epoch: u32::MAX,
        version: u64::MAX,
    };
    let until = Instant::now() + Duration::from_secs(4);
    while Instant::now() < until {
        for seal in [[0u8; 16], genuine.seal] {
            for (id, s) in &attackers {
                let report = Applied::new(*id, forged, seal);
                s.put(keys.robot_applied(*id), encode(&report))
                    .wait()
                    .expect("a spare id may report on its own key");
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }

    // The CCL kept its own stamp, and a change still reaches every robot.
    let s = command(&console, &keys, r#"{"cmd":"status"}"#);
    assert_eq!(s["epoch"], 1, "the forged stamps moved the epoch: {s}");
    let reply = command(
        &console,
        &keys,
        r#"{"cmd":"set","param":"max_speed","value":1.5}"#,
    );
    assert_eq!(reply["ok"], true, "{reply}");
    let version = reply["version"].as_u64().expect("a version");
    assert_eq!(version, 2, "{reply}");
    let deadline = Instant::now() + Duration::from_secs(15);
    loop {
        let s = command(&console, &keys, r#"{"cmd":"status"}"#);
        if applied_versions(&s).iter().all(|v| *v == Some(version)) {
            assert_eq!(s["epoch"], 1, "{s}");
            break;
        }
        assert!(
            Instant::now() < deadline,
            "not every robot applied version {version}: {s}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    for (_, s) in attackers {
        let _ = s.close().wait();
    }
    let _ = console.close().wait();
    let status = procs.wait("swarm-launch", Duration::from_secs(90));
    let log = std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default();
    assert!(
        status.is_some_and(|s| s.success()),
        "swarm-launch: {status:?}\n{log}"
    );

    // On record: the state file's stamp, and the CCL's refusal of the forgeries.
    let state: Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("ccl-state.json")).expect("ccl-state.json"),
    )
    .expect("JSON");
    assert_eq!(state["params"]["epoch"], 1, "{state}");
    assert_eq!(state["params"]["version"], 2, "{state}");
    let ccl = std::fs::read_to_string(out.join("logs/ccl-operator.log")).expect("ccl log");
    assert!(
        ccl.contains("forged") && ccl.contains("a seal the CCL never made"),
        "the CCL did not log the forgery:\n{ccl}"
    );
    assert!(
        !ccl.contains("starting a new epoch") && !ccl.contains("started epoch"),
        "the CCL moved its epoch:\n{ccl}"
    );
}
