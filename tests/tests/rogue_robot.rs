//! A spare credential with a body in a real-time swarm (issue 28, F8, F10 and F11).
//!
//! Eight robot-nodes spread as a gas under swarm-launch, with the run's own access
//! control. The attacker holds the credentials of a spare id of the deployment budget:
//! it announces itself, says hello, gets a body (real time admits late robots) and
//! answers its frames as it likes:
//! - F8: from a corner, 12 m from the swarm, broadcasting R_c = 1000 m (the top of the
//!   decodable range) under the CCL's current set: relayed by that, it reached every
//!   body and (48)'s damping froze the swarm;
//! - F10/F11: racing to robot 0 + (0.4, 0) with commands of hundreds of m/s and claiming
//!   p = −1e6 there: it dragged robot 0 to the wall.
//!
//! The control is the same rogue idle in the corner. The world refuses the claims
//! (`summary.json` `claims_refused`), cuts the commands (`limited_commands`), and the
//! swarm spreads and keeps robot 0 as in the control, within two-sided bands.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use fluidswarm_fdl::FlowVars;
use fluidswarm_protocol::{
    decode, encode, Broadcast, Hello, Keys, ParamSet, RobotOutput, SensorFrame,
};
use fluidswarm_tests::{
    client_config, coverage_at, finish, launch_under_way, robot0_apart, scratch, serial,
    start_swarm, summary, workspace,
};
use zenoh::Wait;

const ROBOTS: u32 = 8;
/// The spare id the attacker holds.
const ROGUE: u32 = ROBOTS;
const CORNER: [f64; 2] = [1.0, 1.0];

#[derive(Clone, Copy, PartialEq)]
enum Attack {
    Idle,
    Range,
    Pull,
}

fn config_from(path: &Path) -> zenoh::Config {
    zenoh::Config::from_file(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A lone robot's broadcast (ρ = 0, p = 0, T = T_amb) of spread.toml's parameters under
/// `set`'s stamp.
fn lone(set: &ParamSet) -> Broadcast {
    let p = set.for_robot(ROGUE).0;
    Broadcast {
        flow: FlowVars {
            temperature: p.ambient_temperature,
            ..FlowVars::default()
        },
        velocity: [0.0, 0.0],
        mass: p.mass,
        viscosity: p.viscosity,
        smoothing_length: p.smoothing_length(),
        comm_radius: p.communication_radius,
        param_version: set.param_version,
        param_epoch: set.epoch,
    }
}

/// spread.toml's parameters at stamp e0.v0: what a world without a CCL holds robots to.
fn scenario_set() -> ParamSet {
    let global = fluidswarm_fdl::FluidParams {
        communication_radius: 2.0,
        deployment_radius: 1.6,
        sensing_radius: 0.8,
        gas_constant: 5.0,
        ..Default::default()
    };
    let mut set = ParamSet::new(0, global, Default::default());
    set.epoch = 0;
    set
}

/// The rogue on a session of `config`: its body at `spawn`, then one answer per frame
/// until `stop`, naming the CCL's set (or, without a CCL, the scenario's). Returns the
/// frames it answered.
fn rogue(
    config: zenoh::Config,
    keys: &Keys,
    spawn: [f64; 2],
    attack: Attack,
    stop: &AtomicBool,
) -> u64 {
    let s = zenoh::open(config)
        .wait()
        .expect("the rogue opens a session");
    let set = s
        .get(keys.ccl_params())
        .timeout(Duration::from_secs(2))
        .wait()
        .expect("query")
        .recv()
        .ok()
        .and_then(|r| r.result().ok().map(|s| s.payload().to_bytes().to_vec()))
        .map_or_else(scenario_set, |b| decode::<ParamSet>(&b).expect("a set"));
    let frames = s
        .declare_subscriber(keys.robot_frame(ROGUE))
        .wait()
        .expect("its own frames");
    let _token = s
        .liveliness()
        .declare_token(keys.robot_alive(ROGUE))
        .wait()
        .expect("its own token");
    let mut answered = 0;
    let mut hello_due = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        if answered == 0 && Instant::now() >= hello_due {
            let hello = Hello::new(ROGUE, spawn, std::process::id());
            let _ = s.put(keys.robot_hello(ROGUE), encode(&hello)).wait();
            hello_due = Instant::now() + Duration::from_millis(250);
        }
        let Ok(Some(sample)) = frames.recv_timeout(Duration::from_millis(50)) else {
            continue;
        };
        let Ok(f) = decode::<SensorFrame>(&sample.payload().to_bytes()) else {
            continue;
        };
        let mut b = lone(&set);
        let mut v = [0.0, 0.0];
        match attack {
            Attack::Idle => {}
            Attack::Range => b.comm_radius = 1000.0,
            Attack::Pull => {
                b.flow.pressure = -1e6;
                // Robot 0 as the rogue hears it; until then, toward the swarm's block.
                let to = f
                    .neighbors
                    .iter()
                    .find(|n| n.id == 0)
                    .map_or([10.0 - f.position[0], 10.0 - f.position[1]], |n| {
                        [n.rel_pos.x + 0.4, n.rel_pos.y]
                    });
                v = [to[0] / 0.05, to[1] / 0.05];
            }
        }
        let out = RobotOutput::new(ROGUE, f.tick, v, b);
        if s.put(keys.robot_out(ROGUE), encode(&out)).wait().is_ok() {
            answered += 1;
        }
    }
    let _ = s.close().wait();
    answered
}

/// One real-time run of spread.toml's gas with the rogue; returns the frames it answered.
fn run(dir: &Path, attack: Attack) -> u64 {
    let out = dir.join("run");
    let run = format!("rogue{}", std::process::id());
    let scenario = workspace().join("launch/scenarios/spread.toml");
    let count = format!("robots.count={ROBOTS}");
    let sets = [count.as_str(), "clock=realtime", "duration=14"];
    let (mut procs, _) = launch_under_way(&scenario, dir, &out, &run, &sets);
    let keys = Keys::new(&run).expect("run name");
    let key = out.join(format!("access/robots/robot-{ROGUE}.json5"));
    let stop = Arc::new(AtomicBool::new(false));
    let attacker = {
        let (stop, keys) = (stop.clone(), keys.clone());
        let config = config_from(&key);
        std::thread::spawn(move || rogue(config, &keys, CORNER, attack, &stop))
    };
    let status = procs.wait("swarm-launch", Duration::from_secs(180));
    stop.store(true, Ordering::Relaxed);
    let answered = attacker.join().expect("attacker thread");
    assert!(
        status.is_some_and(|s| s.success()),
        "swarm-launch: {status:?}\n{}",
        std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default()
    );
    answered
}

fn refused(dir: &Path) -> u64 {
    summary(&dir.join("run"))["claims_refused"][ROGUE.to_string()]
        .as_u64()
        .unwrap_or(0)
}

#[test]
fn a_spare_robot_neither_freezes_the_swarm_by_its_range_nor_drags_a_robot_away() {
    let _serial = serial();
    let dir = scratch("rogue-robot");
    let [control, range, pull] = ["control", "range", "pull"].map(|d| {
        let d = dir.join(d);
        std::fs::create_dir_all(&d).expect("run dir");
        d
    });
    for (d, attack) in [
        (&control, Attack::Idle),
        (&range, Attack::Range),
        (&pull, Attack::Pull),
    ] {
        let answered = run(d, attack);
        // The rogue had a body and answered most of its frames (14 s at 20 Hz).
        assert!(
            answered > 100,
            "{}: the rogue answered {answered} frames",
            d.display()
        );
        let s = summary(&d.join("run"));
        assert_eq!(s["robots_end"], ROBOTS + 1, "{s}");
    }
    assert_eq!(refused(&control), 0);
    assert!(refused(&range) > 100, "{}", refused(&range));
    assert!(refused(&pull) > 100, "{}", refused(&pull));
    let limited = |d: &Path| summary(&d.join("run"))["limited_commands"].as_u64();
    assert_eq!(limited(&control), Some(0));
    assert!(
        limited(&pull).is_some_and(|n| n > 10),
        "{:?}",
        limited(&pull)
    );

    // F8: the swarm spreads as in the control (frozen, it stayed in its block).
    for at in [5.0, 12.0] {
        let (c, r) = (coverage_at(&control, at), coverage_at(&range, at));
        eprintln!("coverage at {at} s: control {c:.2} m², range attack {r:.2} m²");
        assert!(
            c > 2.0 * coverage_at(&control, 0.0),
            "the control did not spread by {at} s"
        );
        assert!(
            (0.85..=1.15).contains(&(r / c)),
            "coverage ratio {} at {at} s",
            r / c
        );
    }
    // F11: robot 0 stays with the swarm (dragged, it ended ~6 m away at the wall).
    let (c0, p0) = (robot0_apart(&control, ROBOTS), robot0_apart(&pull, ROBOTS));
    eprintln!("robot 0 from the others' centroid: control {c0:.2} m, pull {p0:.2} m");
    assert!(c0 < 4.0, "control: robot 0 {c0} m from the others");
    assert!((p0 - c0).abs() < 2.0, "pulled {p0} m vs {c0} m");
}

/// The honest robots' rows of a run's poses.csv, as text.
fn honest_poses(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("run/poses.csv")).expect("poses.csv");
    text.lines()
        .skip(1)
        .filter(|l| {
            l.split(',')
                .nth(1)
                .and_then(|id| id.parse::<u32>().ok())
                .is_some_and(|id| id < ROBOTS)
        })
        .map(str::to_owned)
        .collect()
}

#[test]
fn in_lockstep_a_spare_robot_changes_no_honest_robots_path() {
    // Lockstep: world-sim without a CCL admits any id that says hello, so the rogue gets
    // a body (with the CCL, only ids its rounds admit). The run replays bit for bit, so
    // the honest robots' poses must equal those of the same run with no rogue at all.
    let _serial = serial();
    let dir = scratch("rogue-lockstep");
    let scenario = workspace().join("launch/scenarios/spread.toml");
    let count = format!("robots.count={ROBOTS}");
    let sets = [count.as_str(), "duration=8"];
    let run = |name: &str, attack: Option<(Attack, [f64; 2])>| {
        let d = dir.join(name);
        std::fs::create_dir_all(&d).expect("run dir");
        let (mut procs, run, endpoint) = start_swarm(&scenario, &d, ROBOTS, &sets);
        let stop = Arc::new(AtomicBool::new(false));
        // The rogue comes once the run is under way, so it is never one of the robots
        // the world waits for before its first tick.
        let metrics = d.join("run/metrics.csv");
        let deadline = Instant::now() + Duration::from_secs(60);
        while !std::fs::read_to_string(&metrics).is_ok_and(|m| m.lines().count() > 2) {
            assert!(
                Instant::now() < deadline,
                "{name}: the run never got under way"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        let attacker = attack.map(|(attack, spawn)| {
            let (stop, keys) = (stop.clone(), Keys::new(&run).expect("run name"));
            let config = client_config(&endpoint);
            std::thread::spawn(move || rogue(config, &keys, spawn, attack, &stop))
        });
        finish(&mut procs, &d);
        stop.store(true, Ordering::Relaxed);
        let answered = attacker.map_or(0, |a| a.join().expect("attacker"));
        (d, answered)
    };
    let (none, _) = run("none", None);
    let honest = honest_poses(&none);
    assert!(
        honest.len() > 100 * ROBOTS as usize,
        "{} rows",
        honest.len()
    );
    for (name, attack, spawn) in [
        ("range", Attack::Range, CORNER),
        ("pull", Attack::Pull, [10.6, 10.0]),
    ] {
        let (d, answered) = run(name, Some((attack, spawn)));
        let s = summary(&d.join("run"));
        assert!(
            answered > 50,
            "{name}: the rogue answered {answered} frames: {s}"
        );
        assert!(
            s["claims_refused"][ROGUE.to_string()]
                .as_u64()
                .is_some_and(|n| n > 50),
            "{name}: {s}"
        );
        assert!(
            honest_poses(&d) == honest,
            "{name}: an honest robot moved otherwise"
        );
        if attack == Attack::Pull {
            assert!(s["limited_commands"].as_u64().is_some_and(|n| n > 0), "{s}");
        }
    }
}
