//! Field mode (`robot-node --ros2`) against software nobody here wrote:
//! `tests/python/ros2_robot.py` plays two ROS 2 robots on rmw_zenoh with eclipse-zenoh
//! and rosbags (a zenoh router, as rmw_zenohd is; Odometry and LaserScan on the exact
//! rmw_zenoh keys; the Twist each robot-node sends read back with its attachment). Two
//! robot-nodes drive them and hear each other's `robot/<id>/field` broadcasts.
//!
//! Checked: (a) zero Twists before any input; (b) a wall on the front left turns robot A
//! right, and without the wall it does not turn; (c) with B moved to A's left inside R_d
//! (a liquid, tests/scenarios/field.toml) A turns left toward B and B right toward A;
//! (d) a zero Twist within the stale timeout once A's odometry stops, and driving again
//! when it resumes; (e) the liveliness tokens parse with fluidswarm_ros2 and are
//! rmw_zenoh's NN, MP and MS with the right topics, types, hashes and session id; and
//! the last Twist after SIGTERM is zero.
//!
//! It fails, never skips, without python3 or the packages: `.ci/run` installs them
//! (`python3 -m pip install rosbags==0.11.0 eclipse-zenoh==1.10.2`).

use std::time::{Duration, Instant};

use fluidswarm_ros2::{Entity, EntityKind, LaserScan, Odometry, Ros2Message, Twist};
use fluidswarm_tests::{
    bin, finish, free_port, listening, scratch, serial, signal, spawn_world, start_ros2_swarm,
    start_swarm, summary, tail, workspace, world_args, Csv, Procs,
};
use serde_json::Value;

const STALE_MS: u64 = 500;

fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

fn median(mut v: Vec<f64>) -> f64 {
    assert!(!v.is_empty(), "no commands in the window");
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The `zid=…` robot-node logged when it joined.
fn logged_zid(log: &str) -> Option<String> {
    let at = log.find("zid=")? + 4;
    Some(
        log[at..]
            .chars()
            .take_while(|c| c.is_ascii_hexdigit())
            .collect(),
    )
}

/// Fail, not skip: CI and this machine must have them (`.ci/run` installs them).
fn require_python_packages() {
    for (module, pip) in [
        ("zenoh", "python3 -m pip install 'eclipse-zenoh==1.10.2'"),
        ("rosbags", "python3 -m pip install 'rosbags==0.11.0'"),
    ] {
        assert!(
            fluidswarm_tests::python_has(module),
            "python3 cannot import {module}: {pip}"
        );
    }
}

#[test]
fn field_robots_drive_ros2_bases_on_rmw_zenoh() {
    let _serial = serial();
    require_python_packages();
    // Build the binaries first: the script's phases run on its own clock.
    let robot_node = bin("robot-node");
    let dir = scratch("field");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run = format!("field{}", std::process::id());
    let (ns_a, ns_b) = ("/tb3_0", "/tb3_1");
    let mut procs = Procs::default();
    let script = workspace().join("tests/python/ros2_robot.py");
    procs.spawn(
        "python",
        std::path::Path::new("python3"),
        &[
            script.display().to_string(),
            endpoint.clone(),
            "0".into(),
            ns_a.into(),
            ns_b.into(),
            dir.display().to_string(),
            STALE_MS.to_string(),
        ],
        &dir.join("python.log"),
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    while !listening(port) {
        assert!(
            Instant::now() < deadline && procs.running().contains(&"python".to_string()),
            "the python router never listened: {}",
            std::fs::read_to_string(dir.join("python.log")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let scenario = workspace().join("tests/scenarios/field.toml");
    for (id, ns) in [(0, ns_a), (1, ns_b)] {
        procs.spawn(
            &format!("robot-{id}"),
            &robot_node,
            &[
                "--id".into(),
                id.to_string(),
                "--ros2".into(),
                "--namespace".into(),
                ns.into(),
                "--stale-ms".into(),
                STALE_MS.to_string(),
                "--scenario".into(),
                scenario.display().to_string(),
                "--run".into(),
                run.clone(),
                "--connect".into(),
                endpoint.clone(),
            ],
            &dir.join(format!("robot-{id}.log")),
        );
    }
    // The script asks for robot A's SIGTERM once it is driving.
    let deadline = Instant::now() + Duration::from_secs(120);
    while !dir.join("term").exists() {
        assert!(
            Instant::now() < deadline && procs.running().contains(&"python".to_string()),
            "the script never reached its last phase: {}",
            std::fs::read_to_string(dir.join("python.log")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    signal(&procs, "robot-0", "-TERM");
    let a_exit = procs.wait("robot-0", Duration::from_secs(15));
    let status = procs.wait("python", Duration::from_secs(60));
    let py_log = std::fs::read_to_string(dir.join("python.log")).unwrap_or_default();
    let log_a = std::fs::read_to_string(dir.join("robot-0.log")).unwrap_or_default();
    assert!(
        a_exit.is_some_and(|s| s.success()),
        "robot-0 on SIGTERM: {a_exit:?}\n{log_a}"
    );
    assert!(
        status.is_some_and(|s| s.success()),
        "python: {status:?}\n{py_log}"
    );
    let r: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("result.json")).expect("result.json"),
    )
    .expect("result.json is JSON");

    // (a) Zero before any input, from both nodes.
    for who in ["a", "b"] {
        let q = &r["quiet"][who];
        assert!(q["n"].as_u64() >= Some(5), "{who}: {q}");
        let all_zero = nums(&q["v"])
            .iter()
            .chain(&nums(&q["omega"]))
            .all(|x| *x == 0.0);
        assert!(all_zero, "{who} moved before any input: {q}");
    }

    // (b) The wall on the front left turns A right; without it A does not turn.
    let nowall = median(nums(&r["nowall"]["omega"]));
    let wall = median(nums(&r["wall"]["omega"]));
    assert!(nowall.abs() < 1e-6, "A turned with no wall: ω {nowall}");
    assert!(wall < -0.1, "A did not turn away from the wall: ω {wall}");
    // Control: B is heard (beyond R_d: no force), so only the wall moves A.
    assert!(r["nowall"]["n"].as_u64() > Some(10), "{}", r["nowall"]);
    assert!(
        median(nums(&r["wall"]["v"])) < -0.01,
        "A did not back off the wall: {}",
        r["wall"]
    );

    // (c) B to A's left: each turns toward the other.
    let pa = median(nums(&r["pair"]["a"]["omega"]));
    let pb = median(nums(&r["pair"]["b"]["omega"]));
    assert!(pa > 0.1, "A did not turn toward B on its left: ω {pa}");
    assert!(pb < -0.1, "B did not turn toward A on its right: ω {pb}");

    // (d) Stale odometry: zero within the timeout (plus two ticks and delivery), and
    // zero from then on; driving before and again after.
    assert!(
        median(nums(&r["stale_before"]["omega"])) > 0.1,
        "{}",
        r["stale_before"]
    );
    let first = r["stale"]["first_zero_s"]
        .as_f64()
        .expect("no zero Twist after the odometry stopped");
    let bound = STALE_MS as f64 / 1000.0 + 0.25;
    assert!(
        first <= bound,
        "zero only {first} s after odometry stopped (bound {bound} s)"
    );
    let tail = &r["stale"]["tail"];
    assert!(tail["n"].as_u64() > Some(3), "{tail}");
    assert!(
        nums(&tail["v"])
            .iter()
            .chain(&nums(&tail["omega"]))
            .all(|x| *x == 0.0),
        "A moved on stale odometry: {tail}"
    );
    assert!(
        median(nums(&r["resumed"]["omega"])) > 0.1,
        "A did not resume: {}",
        r["resumed"]
    );
    // Only bad odometry came while it was stale (garbage CDR, a zero quaternion): each
    // was counted and logged, none adopted (else the zero above would not have come).
    for kind in ["on odom (malformed)", "on odom (invalid)"] {
        assert!(
            log_a.contains(kind),
            "robot-0 logged no rejection {kind}:\n{log_a}"
        );
    }

    // Shutdown: A was driving when told to stop; its last command is zero.
    let term = &r["term"];
    let (v, w) = (nums(&term["v"]), nums(&term["omega"]));
    assert!(v.len() > 2, "{term}");
    assert!(
        w[..w.len() - 1].iter().any(|x| *x != 0.0),
        "A was not driving: {term}"
    );
    assert_eq!((v[v.len() - 1], w[w.len() - 1]), (0.0, 0.0), "{term}");

    // Attachments: rmw_zenoh's 33 bytes, seq from 1 increasing by one, one gid per
    // publisher, a timestamp near now; only linear.x and angular.z set.
    for ns in [ns_a, ns_b] {
        let at = &r["attachments"][ns];
        assert_eq!(at["bad"], 0, "{ns}: {at}");
        assert_eq!(at["others_zero"], true, "{ns}");
        let seq = nums(&at["seq"]);
        assert!(seq.len() > 10, "{ns}");
        assert!(seq.windows(2).all(|w| w[1] == w[0] + 1.0), "{ns}: {seq:?}");
        assert_eq!(at["gid"].as_array().map(Vec::len), Some(1), "{ns}");
        let ts = nums(&at["ts"]);
        let now_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as f64)
            .unwrap_or_default();
        assert!(ts.iter().all(|t| (now_ns - t).abs() < 600e9), "{ns}");
    }

    // (e) The tokens: rmw_zenoh's form, parsed by fluidswarm_ros2, with each node's zid.
    let tokens: Vec<Entity> = r["tokens"]
        .as_array()
        .expect("tokens")
        .iter()
        .filter_map(Value::as_str)
        .map(|t| Entity::parse(t).unwrap_or_else(|e| panic!("{t}: {e}")))
        .collect();
    for (id, ns) in [(0, ns_a), (1, ns_b)] {
        let log = std::fs::read_to_string(dir.join(format!("robot-{id}.log"))).unwrap_or_default();
        let zid = logged_zid(&log).unwrap_or_else(|| panic!("robot-{id} logged no zid:\n{log}"));
        let mine: Vec<&Entity> = tokens.iter().filter(|e| e.zid == zid).collect();
        assert_eq!(mine.len(), 4, "robot-{id} ({zid}): {mine:?}");
        let node = mine
            .iter()
            .find(|e| e.kind == EntityKind::Node)
            .expect("NN");
        assert_eq!(node.node.namespace, ns);
        assert_eq!(node.node.name, format!("fluidswarm_robot_{id}"));
        assert_eq!((node.node.domain, node.node.enclave.as_str()), (0, "/"));
        let topic = |kind: EntityKind, name: &str| {
            mine.iter()
                .find(|e| {
                    e.kind == kind
                        && e.topic
                            .as_ref()
                            .is_some_and(|t| t.name == format!("{ns}/{name}"))
                })
                .and_then(|e| e.topic.clone())
                .unwrap_or_else(|| panic!("robot-{id}: no {kind} on {ns}/{name}: {mine:?}"))
        };
        let check = |t: fluidswarm_ros2::TopicInfo, dds: String, ty: &str| {
            assert_eq!(t.dds_type, dds);
            assert_eq!(Some(t.type_hash), fluidswarm_ros2::type_hash(ty));
        };
        check(
            topic(EntityKind::Publisher, "cmd_vel"),
            Twist::dds_type_name(),
            Twist::TYPE_NAME,
        );
        check(
            topic(EntityKind::Subscription, "odom"),
            Odometry::dds_type_name(),
            Odometry::TYPE_NAME,
        );
        check(
            topic(EntityKind::Subscription, "scan"),
            LaserScan::dds_type_name(),
            LaserScan::TYPE_NAME,
        );
        for e in &mine {
            assert_eq!(e.node_id, node.node_id);
            assert_eq!(e.node, node.node);
        }
    }
    // Control for the filter above: the router's own session holds no token.
    let router = r["zid"].as_str().unwrap_or_default();
    assert!(tokens.iter().all(|e| e.zid != router), "{router}");
}

/// The real-time Fig. 16 run both ways: the same sets for both.
const FIG16_SETS: [&str; 2] = ["clock=\"realtime\"", "duration=20"];
const FIG16_ROBOTS: u32 = 20;

/// world-sim `--ros2` and one field-mode robot-node per body (`/robot_<id>`) on a
/// fresh port, each with its own credentials (`swarm-launch access init
/// --ros2-namespace`: a robot is granted its own base's ROS 2 keys only); waits for the
/// world to end the run and every node to leave.
fn ros2_run(scenario: &std::path::Path, dir: &std::path::Path) {
    ros2_run_with(scenario, dir, FIG16_ROBOTS, &FIG16_SETS, &[], &[]);
}

/// [`ros2_run`] of `robots` bodies with `sets`, world-sim's and every robot-node's
/// extra flags.
fn ros2_run_with(
    scenario: &std::path::Path,
    dir: &std::path::Path,
    robots: u32,
    sets: &[&str],
    world_flags: &[&str],
    node_flags: &[&str],
) {
    let mut swarm = start_ros2_swarm(scenario, dir, robots, sets, world_flags, node_flags);
    finish(&mut swarm.procs, dir);
}

/// (first, last) row of `column` in a run's metrics.csv.
fn first_last(dir: &std::path::Path, column: &str) -> (f64, f64) {
    let m = Csv::read(&dir.join("run/metrics.csv"));
    let c = m.column(column);
    assert!(
        c.len() >= 2,
        "{} metrics rows in {}",
        c.len(),
        dir.display()
    );
    (c[0], c[c.len() - 1])
}

#[test]
fn a_swarm_on_ros2_topics_spreads_as_the_native_one_does() {
    let _serial = serial();
    let scenario = workspace().join("launch/scenarios/fig16-spread-rd1.6-unicycle.toml");
    let dir = scratch("ros2-world");
    let (native, ros2) = (dir.join("native"), dir.join("ros2"));
    for d in [&native, &ros2] {
        std::fs::create_dir_all(d).expect("run dir");
    }
    let (mut procs, _, _) = start_swarm(&scenario, &native, FIG16_ROBOTS, &FIG16_SETS);
    finish(&mut procs, &native);
    ros2_run(&scenario, &ros2);

    let log = std::fs::read_to_string(ros2.join("world-sim.log")).unwrap_or_default();
    assert!(
        log.contains("every body has a controller"),
        "the world started without its controllers:\n{}",
        tail(&log, 30)
    );
    let s = summary(&ros2.join("run"));
    assert_eq!(s["robots_start"], FIG16_ROBOTS, "{s}");
    assert_eq!(s["robots_end"], FIG16_ROBOTS, "{s}");
    // Commands came: most ticks had a fresh one from every body.
    let ticks = s["ticks"].as_u64().expect("ticks");
    let fresh = s["answers_on_time"].as_u64().expect("answers");
    assert!(
        fresh > ticks * u64::from(FIG16_ROBOTS) * 8 / 10,
        "{fresh} fresh commands over {ticks} ticks"
    );
    // The field broadcasts reached the statistics (the densities of the packed start),
    // and the world relayed none of them: the robots heard each other directly.
    let m = Csv::read(&ros2.join("run/metrics.csv"));
    let density = m.column("mean_density").into_iter().fold(0.0, f64::max);
    assert!(density > 1.0, "largest mean density {density}");
    assert_eq!(s["final_metrics"]["delivered"], 0, "{s}");

    // The bands of docs/field.md ("Native and ROS 2 runs agree within these bands").
    let (n0, n1) = first_last(&native, "nearest_spacing");
    let (r0, r1) = first_last(&ros2, "nearest_spacing");
    let (_, nc) = first_last(&native, "coverage_m2");
    let (_, rc) = first_last(&ros2, "coverage_m2");
    eprintln!(
        "nearest spacing native {n0:.3} → {n1:.3}, ROS 2 {r0:.3} → {r1:.3} (ratio {:.3}); \
         coverage native {nc:.2}, ROS 2 {rc:.2} (ratio {:.3})",
        r1 / n1,
        rc / nc
    );
    assert!(n1 >= 2.0 * n0 && r1 >= 2.0 * r0, "a run did not spread");
    assert!(
        (0.9..=1.1).contains(&(r1 / n1)),
        "nearest spacing ratio {}",
        r1 / n1
    );
    assert!(
        (0.9..=1.1).contains(&(rc / nc)),
        "coverage ratio {}",
        rc / nc
    );
}

#[test]
fn stamped_commands_and_localiser_poses_drive_the_bodies_and_a_type_mismatch_does_not() {
    let _serial = serial();
    let scenario = workspace().join("launch/scenarios/fig16-spread-rd1.6-unicycle.toml");
    let dir = scratch("ros2-flags");
    let sets = [
        "clock=\"realtime\"",
        "duration=4",
        "robots.count=4",
        "join_timeout_s=3",
    ];
    let stamped = dir.join("stamped");
    std::fs::create_dir_all(&stamped).expect("dir");
    ros2_run_with(
        &scenario,
        &stamped,
        4,
        &sets,
        &["--ros2-twist-stamped"],
        &["--twist-stamped", "--pose-topic"],
    );
    let s = summary(&stamped.join("run"));
    let ticks = s["ticks"].as_u64().expect("ticks");
    let fresh = s["answers_on_time"].as_u64().expect("answers");
    assert!(
        fresh > ticks * 4 * 8 / 10,
        "{fresh} fresh commands over {ticks} ticks"
    );
    // Spread measured by the area covered: four unicycles split the radio network within
    // 2 s on every run (the catalog's unicycle rows split too), and once no robot has a
    // neighbour the nearest spacing among neighbours is 0.
    let (a, b) = first_last(&stamped, "coverage_m2");
    assert!(b > 1.5 * a, "the gas did not spread: coverage {a} → {b} m²");
    // A node driving from poses takes v and ω by difference: it logs no stale pose.
    let log = std::fs::read_to_string(stamped.join("robot-0.log")).unwrap_or_default();
    assert!(log.contains("inputs ready"), "{}", tail(&log, 20));
    // Every node read its odometry from world-sim's poses (`<ns>/pose`, PoseStamped) and
    // from nothing else: what it joined on is the pose key, never the odom one, so the
    // spread above was driven from poses end to end.
    for id in 0..4 {
        let log =
            std::fs::read_to_string(stamped.join(format!("robot-{id}.log"))).unwrap_or_default();
        let joined = log
            .lines()
            .find(|l| l.contains("field robot joined"))
            .unwrap_or_else(|| panic!("robot {id} never joined:\n{}", tail(&log, 20)));
        let pose = format!("/robot_{id}/pose/geometry_msgs::msg::dds_::PoseStamped_/");
        assert!(joined.contains(&pose), "robot {id}: {joined}");
        assert!(!joined.contains("/odom/"), "robot {id}: {joined}");
    }

    // Control: the world reads Twist, the nodes send TwistStamped (another key). No body
    // has a controller of its type, the world starts after the join timeout, and
    // nothing moves.
    let mismatch = dir.join("mismatch");
    std::fs::create_dir_all(&mismatch).expect("dir");
    ros2_run_with(&scenario, &mismatch, 4, &sets, &[], &["--twist-stamped"]);
    let s = summary(&mismatch.join("run"));
    assert_eq!(s["answers_on_time"], 0, "{s}");
    let why = s["irreproducible"].to_string();
    assert!(why.contains("4 bodies had no controller"), "{why}");
    let log = std::fs::read_to_string(mismatch.join("world-sim.log")).unwrap_or_default();
    assert!(
        !log.contains("every body has a controller"),
        "{}",
        tail(&log, 20)
    );
    let (a, b) = first_last(&mismatch, "coverage_m2");
    assert_eq!(a, b, "a body moved without a command");
    let (a, b) = first_last(&mismatch, "nearest_spacing");
    assert_eq!(a, b, "a body moved without a command");
}

#[test]
fn a_ros2_controller_nobody_here_wrote_drives_a_world_sim_body() {
    let _serial = serial();
    require_python_packages();
    let dir = scratch("ros2-controller");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let scenario = workspace().join("tests/scenarios/ros2-world.toml");
    let mut procs = Procs::default();
    let run = format!("ros2ctl{}", std::process::id());
    let mut world = world_args(&scenario, &dir, &run, &endpoint);
    world.push("--ros2".into());
    spawn_world(&mut procs, &dir, port, &world);
    let script = workspace().join("tests/python/ros2_controller.py");
    procs.spawn(
        "python",
        std::path::Path::new("python3"),
        &[
            script.display().to_string(),
            endpoint.clone(),
            dir.display().to_string(),
        ],
        &dir.join("python.log"),
    );
    let status = procs.wait("python", Duration::from_secs(90));
    let py_log = std::fs::read_to_string(dir.join("python.log")).unwrap_or_default();
    assert!(
        status.is_some_and(|s| s.success()),
        "python: {status:?}\n{py_log}"
    );
    let world_status = procs.wait("world-sim", Duration::from_secs(60));
    let log = std::fs::read_to_string(dir.join("world-sim.log")).unwrap_or_default();
    assert!(
        world_status.is_some_and(|s| s.success()),
        "world-sim: {world_status:?}\n{}",
        tail(&log, 30)
    );
    let r: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("result.json")).expect("result.json"),
    )
    .expect("result.json is JSON");
    let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);

    // Odometry while the world waits: the start pose in the shared odom frame.
    let b = &r["before"];
    assert_eq!(
        (f(&b["x"]), f(&b["y"]), f(&b["yaw"])),
        (2.0, 5.0, 0.0),
        "{b}"
    );
    assert_eq!(
        (b["frame"].as_str(), b["child"].as_str()),
        (Some("odom"), Some("base_link"))
    );
    // The scan: 36 beams from the heading out to 1.5 m; beam 0 meets robot 1's disc at
    // 0.5 m; straight back (beam 18) the wall is 2 m away, past the reach: no return.
    let s = &r["scan"];
    assert_eq!(s["n"], 36, "{s}");
    assert!((f(&s["range_max"]) - 1.5).abs() < 1e-6, "{s}");
    assert!((f(&s["angle_increment"]) - std::f64::consts::TAU / 36.0).abs() < 1e-6);
    assert_eq!(f(&s["angle_min"]), 0.0);
    let ranges = s["ranges"].as_array().expect("ranges");
    assert!((f(&ranges[0]) - 0.5).abs() < 1e-3, "beam 0: {}", ranges[0]);
    assert!(ranges[18].is_null(), "beam 18: {}", ranges[18]);
    // The graph: the node and its four publishers and one subscription, rmw_zenoh's form.
    let tokens: Vec<Entity> = r["tokens"]
        .as_array()
        .expect("tokens")
        .iter()
        .filter_map(|t| Entity::parse(t.as_str()?).ok())
        .collect();
    let kinds = |k: EntityKind| tokens.iter().filter(|e| e.kind == k).count();
    assert_eq!(
        (
            kinds(EntityKind::Node),
            kinds(EntityKind::Publisher),
            kinds(EntityKind::Subscription)
        ),
        (1, 4, 1),
        "{}",
        r["tokens"]
    );
    let sub = tokens
        .iter()
        .find(|e| e.kind == EntityKind::Subscription)
        .and_then(|e| e.topic.clone())
        .expect("the cmd_vel subscription");
    assert_eq!(sub.name, "/robot_0/cmd_vel");
    assert_eq!(
        sub.type_hash,
        fluidswarm_ros2::type_hash(Twist::TYPE_NAME).expect("hash")
    );

    // Zero until both bodies had a controller; then backward at 0.3 m/s for 2 s (within
    // a_max = 1 m/s²: about 0.55 m), without turning.
    let start = f(&r["start"]["x"]);
    assert!(
        (start - 2.0).abs() < 1e-9,
        "moved before a command: {}",
        r["start"]
    );
    let back = &r["back"];
    assert!((f(&back["v"]) + 0.3).abs() < 1e-6, "{back}");
    let moved = start - f(&back["x"]);
    assert!((0.35..=0.65).contains(&moved), "backed {moved} m: {back}");
    assert!(f(&back["yaw"]).abs() < 1e-9, "{back}");
    // Turning in place at 1 rad/s for 1.5 s; tf and pose say the same pose.
    let turn = &r["turn"];
    assert!((f(&turn["omega"]) - 1.0).abs() < 1e-6, "{turn}");
    assert!((1.0..=1.6).contains(&f(&turn["yaw"])), "{turn}");
    for other in ["tf", "pose"] {
        let o = &r[other];
        assert!(
            (f(&o["x"]) - f(&turn["x"])).abs() < 1e-6,
            "{other}: {o} vs {turn}"
        );
        assert!(
            (f(&o["yaw"]) - f(&turn["yaw"])).abs() < 0.15,
            "{other}: {o} vs {turn}"
        );
    }
    assert_eq!(r["tf"]["child"], "base_link");
    // Silence: the watchdog stops the base; garbage and a NaN Twist change nothing.
    for phase in ["silent", "bad"] {
        let p = &r[phase];
        assert_eq!((f(&p["v"]), f(&p["omega"])), (0.0, 0.0), "{phase}: {p}");
    }
    let rejected = summary(&dir.join("run"))["rejected"].to_string();
    for kind in ["malformed", "invalid"] {
        assert!(
            rejected.contains("cmd_vel") && rejected.contains(kind),
            "world-sim did not count a {kind} cmd_vel: {rejected}"
        );
    }
    // Each odometry carries rmw_zenoh's attachment, its sequence numbers one apart.
    let seqs: Vec<u64> = r["seqs"]["odom"]
        .as_array()
        .expect("seqs")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    assert!(seqs.len() > 50, "{} odometry messages", seqs.len());
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "{seqs:?}");
    assert_eq!(r["seqs"]["odom_bad_attachments"], 0);
}
