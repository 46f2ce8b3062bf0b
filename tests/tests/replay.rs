//! Lockstep runs with the CCL in the round: steering a settled swarm with timed
//! waypoints, and adaptive deployment, replay bit for bit on the bus and equal the
//! in-process oracle, which refuses what it cannot run.

use std::path::Path;
use std::process::{Command, Stdio};

use fluidswarm_tests::{
    bin, bus_run, bus_run_with, output_within, run_oracle, scratch, serial, summary, workspace,
    Csv, COMMAND_TIMEOUT,
};

fn same_file(a: &Path, b: &Path) -> bool {
    std::fs::read(a).expect("read a") == std::fs::read(b).expect("read b")
}

/// (t, centroid, mean speed) per recorded tick, and the components column of metrics.
fn centroids(dir: &Path) -> Vec<(f64, [f64; 2])> {
    let poses = Csv::read(&dir.join("poses.csv"));
    let (t, x, y) = (poses.col("t"), poses.col("x"), poses.col("y"));
    let mut out: Vec<(f64, [f64; 2], f64)> = Vec::new();
    for r in &poses.rows {
        if out.last().is_none_or(|l| l.0 != r[t]) {
            out.push((r[t], [0.0, 0.0], 0.0));
        }
        if let Some(l) = out.last_mut() {
            l.1[0] += r[x];
            l.1[1] += r[y];
            l.2 += 1.0;
        }
    }
    out.into_iter()
        .map(|(t, c, n)| (t, [c[0] / n, c[1] / n]))
        .collect()
}

#[test]
fn timed_waypoints_steer_a_settled_swarm_in_lockstep_and_the_bus_run_equals_the_oracle() {
    let _serial = serial();
    let dir = scratch("replay-steer");
    // The default swarm settles within ~3 s (every robot's support domain then empty);
    // at t = 5 the CCL sends it to (16, 10), 6 m east.
    let base = std::fs::read_to_string(workspace().join("launch/scenarios/spread.toml"))
        .expect("spread.toml");
    let text =
        format!("{base}\n[[ccl.at]]\nt = 5.0\ncmd = \"waypoints\"\npoints = [[16.0, 10.0]]\n");
    let scenario = dir.join("steer.toml");
    std::fs::write(&scenario, text).expect("write scenario");
    let sets = ["duration=25"];
    bus_run(&scenario, &dir.join("bus"), &sets);
    run_oracle(&scenario, &dir.join("oracle"), &sets);
    assert!(
        same_file(&dir.join("bus/poses.csv"), &dir.join("oracle/poses.csv")),
        "bus and oracle poses differ with a timed waypoint"
    );
    assert_eq!(summary(&dir.join("bus"))["reproducible"], true);

    let c = centroids(&dir.join("bus"));
    let at = |t: f64| {
        c.iter()
            .find(|(ct, _)| *ct >= t - 1e-9)
            .map(|(_, p)| *p)
            .expect("a tick at t")
    };
    let settled = at(4.9);
    assert!(
        (settled[0] - 10.0).abs() < 0.2,
        "settled at the start point: {settled:?}"
    );
    let end = at(25.0);
    eprintln!("centroid at 5 s {settled:?}, at 25 s {end:?}");
    assert!(
        end[0] > 14.5,
        "the swarm did not go to the waypoint: {end:?}"
    );
    assert!(
        (end[1] - 10.0).abs() < 1.0,
        "it drifted off the line: {end:?}"
    );
    let metrics = Csv::read(&dir.join("bus/metrics.csv"));
    let comps = metrics.column("components");
    assert!(
        comps.iter().all(|c| *c == 1.0),
        "the swarm split on the way: {comps:?}"
    );
}

#[test]
fn adaptive_deployment_in_lockstep_replays_bit_for_bit_and_equals_the_oracle() {
    let _serial = serial();
    let dir = scratch("replay-adaptive");
    let scenario = workspace().join("launch/scenarios/sim1.1-deployment.toml");
    // 20 s: Listing 2 injects ~60 robot-node processes, one decision per tick.
    let sets = ["duration=20"];
    bus_run(&scenario, &dir.join("a"), &sets);
    bus_run(&scenario, &dir.join("b"), &sets);
    run_oracle(&scenario, &dir.join("oracle"), &sets);
    let s = summary(&dir.join("a"));
    let injected = s["robots_end"].as_u64().unwrap_or(0);
    eprintln!("{injected} robots at the end: {s}");
    assert!(injected > 30, "adaptive deployment injected robots: {s}");
    assert_eq!(s["reproducible"], true, "{s}");
    for f in ["poses.csv", "metrics.csv"] {
        assert!(
            same_file(&dir.join("a").join(f), &dir.join("b").join(f)),
            "two lockstep bus runs wrote different {f}"
        );
    }
    assert!(
        same_file(&dir.join("a/poses.csv"), &dir.join("oracle/poses.csv")),
        "the bus run and the oracle differ with adaptive deployment"
    );
    // Listing 2 step 6: every injected node starts with the entry velocity (2, −0.5). Its
    // first recorded velocity (after its first tick) carries it, on the bus and in the
    // oracle alike; the control with (u0, v0) = (0, 0) starts them from rest.
    run_oracle(
        &scenario,
        &dir.join("rest"),
        &["duration=20", "robots.initial_velocity=[0.0, 0.0]"],
    );
    let bus = first_velocities(&dir.join("a"));
    let rest = first_velocities(&dir.join("rest"));
    assert!(
        bus.len() > 30 && rest.len() > 30,
        "{} and {} injected",
        bus.len(),
        rest.len()
    );
    let mean_vx = |v: &[[f64; 2]]| v.iter().map(|v| v[0]).sum::<f64>() / v.len() as f64;
    eprintln!(
        "first-tick v_x of the injected nodes: {:.3} with u0 = 2, {:.3} from rest",
        mean_vx(&bus),
        mean_vx(&rest)
    );
    assert!(mean_vx(&bus) > 1.5, "the entry velocity is lost: {bus:?}");
    assert!(
        mean_vx(&rest) < 0.5,
        "the control did not start from rest: {rest:?}"
    );
    assert!(
        !same_file(&dir.join("oracle/poses.csv"), &dir.join("rest/poses.csv")),
        "(u0, v0) changed nothing"
    );
}

/// The velocity of every robot injected after t = 0 in the first row it appears in.
fn first_velocities(dir: &Path) -> Vec<[f64; 2]> {
    let poses = Csv::read(&dir.join("poses.csv"));
    let (t, id, vx, vy) = (
        poses.col("t"),
        poses.col("id"),
        poses.col("vx"),
        poses.col("vy"),
    );
    let mut seen = std::collections::BTreeMap::new();
    for r in &poses.rows {
        if r[t] > 0.0 {
            seen.entry(r[id] as u64).or_insert([r[vx], r[vy]]);
        }
    }
    // Robot 0 was there at t = 0: not injected.
    seen.remove(&0);
    seen.into_values().collect()
}

#[test]
fn in_process_refuses_faults_and_a_realtime_clock_naming_them() {
    let scenario = workspace().join("launch/scenarios/spread.toml");
    let dir = scratch("replay-refuse");
    for (set, needle) in [
        ("clock=realtime", "realtime"),
        (
            "faults=[{t = 1.0, kind = \"kill\", robots = [0]}]",
            "faults",
        ),
    ] {
        let mut cmd = Command::new(bin("swarm-launch"));
        cmd.args(["run", "--in-process", "--quiet", "--no-report"])
            .arg(&scenario)
            .args(["--set", set, "--out"])
            .arg(dir.join("run"))
            .stdin(Stdio::null());
        let o = output_within(&mut cmd, COMMAND_TIMEOUT);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{set} was run in-process");
        assert!(
            err.contains(needle),
            "{set}: `{needle}` not named in: {err}"
        );
    }
}

#[test]
fn a_ccl_killed_in_lockstep_leaves_the_world_going_and_the_run_marked_irreproducible() {
    let _serial = serial();
    let dir = scratch("replay-ccl-kill");
    let scenario = workspace().join("launch/scenarios/sim1.1-deployment.toml");
    let out = dir.join("run");
    bus_run(
        &scenario,
        &out,
        &[
            "duration=8",
            "faults=[{t = 3.0, kind = \"restart\", process = \"ccl-operator\", seconds = 1.0}]",
        ],
    );
    let s = summary(&out);
    assert_eq!(s["end_reason"], "duration", "{s}");
    assert_eq!(s["reproducible"], false, "{s}");
    let reasons = s["irreproducible"].to_string();
    assert!(
        reasons.contains("CCL"),
        "the reason names the CCL: {reasons}"
    );
}

#[test]
fn unicycle_bodies_on_the_bus_equal_the_oracle_headings_and_all() {
    let _serial = serial();
    let dir = scratch("replay-unicycle");
    let scenario = workspace().join("launch/scenarios/fig16-spread-rd1.6-unicycle.toml");
    let sets = ["duration=5"];
    bus_run(&scenario, &dir.join("bus"), &sets);
    run_oracle(&scenario, &dir.join("oracle"), &sets);
    for f in ["poses.csv", "metrics.csv", "headings.csv"] {
        assert!(
            same_file(&dir.join("bus").join(f), &dir.join("oracle").join(f)),
            "the unicycle bus run and the oracle wrote different {f}"
        );
    }
    // Every body's heading each tick (20 robots × 101 rows), and they turned: the
    // bodies start facing +x and spread in every direction.
    let text = std::fs::read_to_string(dir.join("bus/headings.csv")).expect("headings.csv");
    let headings: Vec<f64> = text
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(2)?.parse().ok())
        .collect();
    assert_eq!(headings.len(), 20 * 101, "{} heading rows", headings.len());
    let turned = headings.iter().filter(|h| h.abs() > 0.5).count();
    assert!(turned > 100, "only {turned} headings away from +x");
    // The control: the same scenario with point bodies moves differently and writes no
    // headings.
    run_oracle(
        &scenario,
        &dir.join("point"),
        &["duration=5", "robots.model=\"point\""],
    );
    assert!(!dir.join("point/headings.csv").exists());
    assert!(
        !same_file(&dir.join("oracle/poses.csv"), &dir.join("point/poses.csv")),
        "the unicycle changed nothing"
    );
}

/// The ids named under `action` in a run's events.csv, in order.
fn event_ids(dir: &Path, action: &str) -> Vec<u32> {
    let Ok(text) = std::fs::read_to_string(dir.join("events.csv")) else {
        return Vec::new();
    };
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c.get(2) == Some(&action)).then(|| c.get(3).copied().unwrap_or(""))
        })
        .flat_map(|ids| {
            ids.split(';')
                .filter_map(|s| s.parse().ok())
                .collect::<Vec<u32>>()
        })
        .collect()
}

#[test]
fn robots_leaving_through_an_exit_on_the_bus_equal_the_oracle() {
    let _serial = serial();
    let dir = scratch("replay-exit");
    // Sim 2.1: 50 robots injected at the lower left, the exit at the upper right; the
    // first ones reach it after about 18 s.
    let scenario = workspace().join("launch/scenarios/sim2.1-navigation.toml");
    let sets = ["duration=22"];
    bus_run(&scenario, &dir.join("bus"), &sets);
    run_oracle(&scenario, &dir.join("oracle"), &sets);
    for f in ["poses.csv", "metrics.csv", "events.csv"] {
        assert!(
            same_file(&dir.join("bus").join(f), &dir.join("oracle").join(f)),
            "with an exit the bus run and the oracle wrote different {f}"
        );
    }
    let s = summary(&dir.join("bus"));
    assert_eq!(s["reproducible"], true, "{s}");
    let left = event_ids(&dir.join("bus"), "exit");
    eprintln!("left through the exit by 22 s: {left:?}; {s}");
    assert!(left.len() >= 2, "nobody left through the exit: {left:?}");
    // A robot that left has no row after its exit tick, and the world ended without it.
    let poses = Csv::read(&dir.join("bus/poses.csv"));
    let (t, id) = (poses.col("t"), poses.col("id"));
    let end = poses.rows.last().map(|r| r[t]).expect("rows");
    for gone in &left {
        assert!(
            !poses
                .rows
                .iter()
                .any(|r| r[id] as u32 == *gone && r[t] == end),
            "robot {gone} left and is still there at {end}"
        );
    }
    // The control: no exit, and every robot that came is still there at the end.
    run_oracle(
        &scenario,
        &dir.join("closed"),
        &["duration=22", "world.exits=[]"],
    );
    assert!(event_ids(&dir.join("closed"), "exit").is_empty());
    let closed = summary(&dir.join("closed"));
    let came = |s: &serde_json::Value| s["robots_end"].as_u64().unwrap_or(0);
    assert_eq!(
        came(&s) + left.len() as u64,
        came(&closed),
        "the bus run lost only the robots that left: {s} against {closed}"
    );
}

/// The steering scenario of the first test: a swarm released across the middle of its
/// bounds, sent east through the borders of a 2 × 2 split by a timed waypoint.
fn steer_scenario(dir: &Path) -> std::path::PathBuf {
    let base = std::fs::read_to_string(workspace().join("launch/scenarios/spread.toml"))
        .expect("spread.toml");
    let text =
        format!("{base}\n[[ccl.at]]\nt = 2.0\ncmd = \"waypoints\"\npoints = [[16.0, 14.0]]\n");
    let scenario = dir.join("steer.toml");
    std::fs::write(&scenario, text).expect("write scenario");
    scenario
}

/// Frames each region sent, from `summary.json`'s `regions`.
fn region_frames(dir: &Path) -> Vec<u64> {
    let s = summary(dir);
    let frames = s["regions"]["frames"]
        .as_object()
        .unwrap_or_else(|| panic!("no regions in {s}"));
    let mut v: Vec<(u32, u64)> = frames
        .iter()
        .map(|(k, v)| (k.parse().expect("region"), v.as_u64().expect("frames")))
        .collect();
    v.sort();
    v.into_iter().map(|(_, n)| n).collect()
}

#[test]
fn a_world_split_into_one_two_or_four_regions_writes_the_oracles_run() {
    let _serial = serial();
    let dir = scratch("replay-regions");
    let scenario = steer_scenario(&dir);
    let sets = ["duration=8"];
    run_oracle(&scenario, &dir.join("oracle"), &sets);
    for k in [1, 2, 4] {
        let out = dir.join(format!("k{k}"));
        bus_run_with(&scenario, &out, &["--regions", &k.to_string()], &sets);
        for f in ["poses.csv", "metrics.csv", "heard.csv"] {
            assert!(
                same_file(&out.join(f), &dir.join("oracle").join(f)),
                "{k} regions: {f} differs from the oracle's"
            );
        }
        let s = summary(&out);
        assert_eq!(s["reproducible"], true, "{k} regions: {s}");
        if k == 1 {
            assert!(s["regions"].is_null(), "one world-sim is no split: {s}");
            continue;
        }
        // Every region sent frames, and together every frame of the run once.
        let frames = region_frames(&out);
        eprintln!("{k} regions: frames {frames:?}");
        assert_eq!(frames.len(), k, "{s}");
        assert!(
            frames.iter().all(|&n| n > 0),
            "a region sent nothing: {frames:?}"
        );
        let ticks = s["ticks"].as_u64().expect("ticks");
        assert_eq!(
            frames.iter().sum::<u64>(),
            20 * ticks,
            "{frames:?} over {ticks} ticks"
        );
    }
    // The swarm crossed the split's borders (x = 10, y = 10): its bodies were handed
    // from region to region on the way, and the runs above still equal the oracle.
    let poses = Csv::read(&dir.join("oracle/poses.csv"));
    let (id, x, y) = (poses.col("id"), poses.col("x"), poses.col("y"));
    let mut quadrants: std::collections::BTreeMap<u64, std::collections::BTreeSet<(bool, bool)>> =
        Default::default();
    for r in &poses.rows {
        quadrants
            .entry(r[id] as u64)
            .or_default()
            .insert((r[x] >= 10.0, r[y] >= 10.0));
    }
    let crossed = quadrants.values().filter(|q| q.len() > 1).count();
    assert!(
        crossed >= 5,
        "only {crossed} robots changed region: {quadrants:?}"
    );

    // Adaptive deployment: the CCL's robots are admitted by the lead and replayed by the
    // other region, which takes them over as they spread east.
    let sim = workspace().join("launch/scenarios/sim1.1-deployment.toml");
    let sets = ["duration=15"];
    run_oracle(&sim, &dir.join("sim-oracle"), &sets);
    bus_run_with(&sim, &dir.join("sim-k2"), &["--regions", "2"], &sets);
    for f in ["poses.csv", "metrics.csv", "heard.csv"] {
        assert!(
            same_file(&dir.join("sim-k2").join(f), &dir.join("sim-oracle").join(f)),
            "adaptive deployment in 2 regions: {f} differs from the oracle's"
        );
    }
    let s = summary(&dir.join("sim-k2"));
    assert!(
        s["robots_end"].as_u64().unwrap_or(0) > 30,
        "robots were injected: {s}"
    );
    let frames = region_frames(&dir.join("sim-k2"));
    assert!(
        frames[1] > 0,
        "no robot reached the east region: {frames:?}"
    );
}

#[test]
fn a_region_that_goes_away_ends_the_run_naming_it() {
    let _serial = serial();
    let dir = scratch("replay-region-lost");
    let scenario = steer_scenario(&dir);
    let out = dir.join("run");
    let run = format!("region-lost-{}", std::process::id());
    let port = fluidswarm_tests::free_port();
    let mut args = fluidswarm_tests::launch_args(
        &scenario,
        &out,
        &["--no-report", "--regions", "2", "--run", &run],
        &["duration=600"],
    );
    args.extend(["--listen".to_string(), format!("tcp/127.0.0.1:{port}")]);
    let mut launcher = Command::new(bin("swarm-launch"))
        .args(&args)
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the launcher");
    // Under way: a second of sim time recorded.
    let began = std::time::Instant::now();
    while fluidswarm_tests::sim_time(&out.join("metrics.csv")) < 1.0 {
        assert!(
            began.elapsed() < COMMAND_TIMEOUT,
            "the split run never started"
        );
        assert!(
            launcher.try_wait().expect("poll").is_none(),
            "the launcher ended early"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let follower = region_pid(&run, "1/2").expect("region 1's world-sim is running");
    let kill = Command::new("kill")
        .args(["-KILL", &follower.to_string()])
        .status()
        .expect("kill");
    assert!(kill.success(), "kill {follower}");
    let killed = std::time::Instant::now();
    let status = loop {
        if let Some(s) = launcher.try_wait().expect("poll") {
            break s;
        }
        if killed.elapsed() > std::time::Duration::from_secs(60) {
            let _ = launcher.kill();
            panic!("the run hung after region 1 went away");
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    let mut err = String::new();
    use std::io::Read;
    launcher
        .stderr
        .take()
        .expect("stderr")
        .read_to_string(&mut err)
        .expect("read stderr");
    eprintln!(
        "ended {:.1} s after the kill: {status}",
        killed.elapsed().as_secs_f64()
    );
    assert!(
        !status.success(),
        "a run that lost a region succeeded: {err}"
    );
    let s = summary(&out);
    let why = s["end_reason"].as_str().unwrap_or_default();
    assert!(
        why.contains("region 1"),
        "the end does not name region 1: {s}"
    );
    assert_eq!(s["reproducible"], false, "{s}");
    assert!(
        fluidswarm_tests::sim_time(&out.join("metrics.csv")) < 590.0,
        "the run went on"
    );
}

/// The pid of the world-sim playing region `split` of run `run`.
fn region_pid(run: &str, split: &str) -> Option<i32> {
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: i32 = e.file_name().to_str()?.parse().ok()?;
        let cmd = std::fs::read(e.path().join("cmdline")).ok()?;
        let args: Vec<&[u8]> = cmd.split(|&b| b == 0).collect();
        let has = |a: &str| args.contains(&a.as_bytes());
        (has("--region") && has(split) && has(run)).then_some(pid)
    })
}

#[test]
fn a_split_world_refuses_real_time_and_a_region_outside_its_split() {
    let scenario = workspace().join("launch/scenarios/spread.toml");
    for (args, needle) in [
        (
            vec!["--set", "clock=realtime", "--region", "0/2"],
            "lockstep only",
        ),
        (vec!["--region", "2/2"], "R must be in 0..K"),
        (vec!["--region", "0/0"], "K must be in 1..="),
    ] {
        let mut cmd = Command::new(bin("world-sim"));
        cmd.arg("--scenario")
            .arg(&scenario)
            .args(&args)
            .args([
                "--listen",
                &format!("tcp/127.0.0.1:{}", fluidswarm_tests::free_port()),
            ])
            .stdin(Stdio::null());
        let o = output_within(&mut cmd, COMMAND_TIMEOUT);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} was run");
        assert!(
            err.contains(needle),
            "{args:?}: `{needle}` not named in: {err}"
        );
    }
}
