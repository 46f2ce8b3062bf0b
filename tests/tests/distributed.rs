//! The distributed loop with real processes over loopback: world-sim plus one robot-node
//! process per robot, in lockstep.

use std::time::{Duration, Instant};

use fluidswarm_tests::{
    bin, corridor, finish, free_port, output_within, pids_with, run_oracle, scratch, serial,
    signal, sim_time, start_swarm, summary, workspace, Csv, COMMAND_TIMEOUT, RUN_TIMEOUT,
};

#[test]
fn a_lockstep_swarm_spreads_stays_connected_and_never_enters_an_obstacle() {
    let _serial = serial();
    let dir = scratch("spread");
    let (mut procs, ..) = start_swarm(&corridor(), &dir, 20, &[]);
    finish(&mut procs, &dir);
    let run = dir.join("run");

    let metrics = Csv::read(&run.join("metrics.csv"));
    let sep = metrics.column("mean_separation");
    let comps = metrics.column("components");
    let robots = metrics.column("robots");
    assert!(metrics.rows.len() >= 30, "a sample every 0.5 s over 15 s");
    assert!(robots.iter().all(|&r| r == 20.0), "{robots:?}");
    // Released 0.4 m apart, the gas spreads toward the spacing R_d sets.
    let last = sep[sep.len() - 1];
    assert!(sep[0] < 1.0, "starts compact: {}", sep[0]);
    assert!(
        last > 1.4 * sep[0],
        "spread out: mean separation {} → {last}",
        sep[0]
    );
    assert!(
        comps.iter().all(|&c| c == 1.0),
        "stays one radio component: {comps:?}"
    );

    // No body ever inside the obstacle (circle at (7.5, 4), r = 1) or out of bounds.
    let poses = Csv::read(&run.join("poses.csv"));
    let (x, y) = (poses.col("x"), poses.col("y"));
    assert!(poses.rows.len() >= 20 * 300);
    for row in &poses.rows {
        let d = ((row[x] - 7.5).powi(2) + (row[y] - 4.0).powi(2)).sqrt();
        assert!(d >= 1.0, "a body entered the obstacle: {row:?}");
        assert!(
            row[x] > 0.0 && row[x] < 14.0 && row[y] > 0.0 && row[y] < 8.0,
            "{row:?}"
        );
    }
    // The force drives robots onto the obstacle: it was actually met.
    let closest = poses
        .rows
        .iter()
        .map(|r| ((r[x] - 7.5).powi(2) + (r[y] - 4.0).powi(2)).sqrt())
        .fold(f64::INFINITY, f64::min);
    assert!(
        closest < 1.8,
        "the swarm reached the obstacle: closest {closest}"
    );

    let s = summary(&run);
    assert_eq!(s["end_reason"], "duration");
    assert_eq!(s["ticks"], 300);
    assert!(s["failed"].as_array().is_some_and(|a| a.is_empty()), "{s}");
}

#[test]
fn the_bus_run_and_the_in_process_oracle_write_identical_poses() {
    let _serial = serial();
    let dir = scratch("differential");
    let sets = [
        "radio.loss=0.15",
        "radio.noise_std=0.05",
        "radio.latency_ticks=1",
        "duration=8",
    ];
    let (mut procs, ..) = start_swarm(&corridor(), &dir, 20, &sets);
    finish(&mut procs, &dir);

    let oracle = dir.join("oracle");
    run_oracle(&corridor(), &oracle, &sets);

    let bus = std::fs::read(dir.join("run/poses.csv")).expect("bus poses");
    let inproc = std::fs::read(oracle.join("poses.csv")).expect("oracle poses");
    assert!(bus.len() > 10_000);
    assert!(
        bus == inproc,
        "poses.csv differ between the bus run and the oracle"
    );
    // Loss and noise were really on: the radio dropped some broadcasts.
    let m = Csv::read(&oracle.join("metrics.csv"));
    let dropped = m.column("dropped");
    assert!(dropped[dropped.len() - 1] > 0.0);
    assert_eq!(
        std::fs::read(dir.join("run/metrics.csv")).expect("bus metrics"),
        std::fs::read(oracle.join("metrics.csv")).expect("oracle metrics"),
    );
}

#[test]
fn sigkilled_robots_are_gone_and_the_run_finishes() {
    let _serial = serial();
    let dir = scratch("sigkill");
    let (mut procs, ..) = start_swarm(&corridor(), &dir, 20, &["duration=60"]);
    let metrics = dir.join("run/metrics.csv");
    // Wait until the run is under way (sim time ≥ 2 s), then SIGKILL two nodes.
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        if sim_time(&metrics) >= 2.0 {
            break;
        }
        assert!(Instant::now() < deadline, "the run never got going");
        std::thread::sleep(Duration::from_millis(10));
    }
    procs.kill("robot-3");
    procs.kill("robot-11");
    finish(&mut procs, &dir);

    let run = dir.join("run");
    let s = summary(&run);
    assert_eq!(s["end_reason"], "duration");
    assert_eq!(s["robots_start"], 20);
    assert_eq!(s["robots_end"], 18, "{s}");
    let departed: Vec<u64> = s["departed"]
        .as_array()
        .expect("departed list")
        .iter()
        .filter_map(|v| v.as_u64())
        .collect();
    assert!(
        departed.contains(&3) && departed.contains(&11),
        "{departed:?}"
    );

    let poses = Csv::read(&run.join("poses.csv"));
    let (t, id) = (poses.col("t"), poses.col("id"));
    let last_seen = |who: f64| {
        poses
            .rows
            .iter()
            .filter(|r| r[id] == who)
            .map(|r| r[t])
            .fold(0.0, f64::max)
    };
    for who in [3.0, 11.0] {
        let seen = last_seen(who);
        assert!(
            (2.0..59.0).contains(&seen),
            "robot {who} last seen at {seen}"
        );
    }
    assert_eq!(last_seen(4.0), 60.0, "the others run to the end");
    let m = Csv::read(&run.join("metrics.csv"));
    let robots = m.column("robots");
    assert_eq!(robots[robots.len() - 1], 18.0);
}

#[test]
fn a_lockstep_run_short_of_a_robot_fails_naming_it() {
    let _serial = serial();
    let dir = scratch("short");
    // Three robots in the scenario, two started: the third never joins.
    let sets = ["robots.count=3", "join_timeout_s=2", "duration=2"];
    let (mut procs, ..) = start_swarm(&corridor(), &dir, 2, &sets);
    let status = procs.wait("world-sim", Duration::from_secs(60));
    let log = std::fs::read_to_string(dir.join("world-sim.log")).unwrap_or_default();
    assert!(
        status.is_some_and(|s| !s.success()),
        "world-sim must fail ({status:?}): {log}"
    );
    assert!(
        log.contains("2 of 3 robots joined; missing ids 2 (1 in all)")
            && log.contains("none joined for join_timeout_s = 2 s after the last"),
        "the failure names what is missing, and that the joins stalled: {log}"
    );
    assert!(
        !dir.join("run/summary.json").exists(),
        "no run was recorded as done"
    );
    // The two that came were told the run is over, and leave.
    for id in 0..2 {
        let s = procs.wait(&format!("robot-{id}"), Duration::from_secs(15));
        assert!(s.is_some_and(|s| s.success()), "robot {id}: {s:?}");
    }
}

#[test]
fn a_lockstep_start_slower_than_the_stall_bound_runs_while_robots_keep_joining() {
    let _serial = serial();
    let dir = scratch("slow-start");
    // Two robots at once, then one every 2 s: the last starts 8 s into the wait, past
    // join_timeout_s = 5 (once the whole wait), but no gap between joins is 5 s.
    let sets = ["robots.count=6", "join_timeout_s=5", "duration=1"];
    let (mut procs, run, endpoint) = start_swarm(&corridor(), &dir, 2, &sets);
    let began = Instant::now();
    for id in 2..6u32 {
        std::thread::sleep(Duration::from_secs(2));
        let mut args: Vec<String> = [
            "--id",
            &id.to_string(),
            "--scenario",
            &corridor().display().to_string(),
            "--run",
            &run,
            "--connect",
            &endpoint,
        ]
        .map(String::from)
        .to_vec();
        for s in sets {
            args.extend(["--set".to_string(), s.to_string()]);
        }
        let log = dir.join(format!("robot-{id}.log"));
        procs.spawn(&format!("robot-{id}"), &bin("robot-node"), &args, &log);
    }
    assert!(
        began.elapsed() > Duration::from_secs(5),
        "slower than one bound"
    );
    finish(&mut procs, &dir);
    let s = summary(&dir.join("run"));
    assert_eq!(s["robots_start"], 6, "every robot, the late ones too: {s}");
    assert_eq!(s["reproducible"], true, "{s}");
    // How long the robots took to come changes nothing of the run.
    let oracle = dir.join("oracle");
    run_oracle(&corridor(), &oracle, &sets);
    let bus = std::fs::read(dir.join("run/poses.csv")).expect("bus poses");
    let inproc = std::fs::read(oracle.join("poses.csv")).expect("oracle poses");
    assert!(
        bus == inproc,
        "poses.csv differ from the in-process oracle's"
    );
}

#[test]
fn swarm_launch_fails_at_once_when_a_robot_process_dies_before_the_first_tick() {
    let _serial = serial();
    let dir = scratch("dead-robot");
    // The real world-sim and operator, and a robot-node that cannot start.
    let bins = dir.join("bin");
    std::fs::create_dir_all(&bins).expect("bin dir");
    for b in ["world-sim", "ccl-operator"] {
        std::os::unix::fs::symlink(bin(b), bins.join(b)).expect("symlink");
    }
    let node = bins.join("robot-node");
    std::fs::write(
        &node,
        "#!/bin/sh\necho 'robot-node: cannot start' >&2\nexit 3\n",
    )
    .expect("script");
    std::fs::set_permissions(&node, std::os::unix::fs::PermissionsExt::from_mode(0o755))
        .expect("chmod");
    let started = Instant::now();
    let run = output_within(
        std::process::Command::new(bin("swarm-launch")).args([
            "run",
            &corridor().display().to_string(),
            "--quiet",
            "--no-report",
            "--set",
            "robots.count=3",
            "--listen",
            &format!("tcp/127.0.0.1:{}", free_port()),
            "--bin-dir",
            &bins.display().to_string(),
            "--out",
            &dir.join("run").display().to_string(),
        ]),
        RUN_TIMEOUT,
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "the run must fail: {stderr}");
    assert!(
        // Every node fails; whichever the launcher saw first is named.
        stderr.contains("exited (exit status: 3) before the run started")
            && stderr.contains("robot-node ")
            && stderr.contains("cannot start"),
        "the failure names the robot and shows its log: {stderr}"
    );
    // At once, not after the 30 s join timeout.
    assert!(
        started.elapsed() < Duration::from_secs(25),
        "{:?}",
        started.elapsed()
    );
    assert!(
        pids_with(&dir.display().to_string()).is_empty(),
        "processes left"
    );
}

#[test]
fn swarm_launch_runs_a_scenario_and_leaves_no_process() {
    let _serial = serial();
    let dir = scratch("launch");
    let out = dir.join("run");
    let port = free_port();
    let run = output_within(
        std::process::Command::new(bin("swarm-launch")).args([
            "run",
            &workspace()
                .join("launch/scenarios/spread.toml")
                .display()
                .to_string(),
            "--quiet",
            "--set",
            "duration=3",
            "--seed",
            "42",
            "--listen",
            &format!("tcp/127.0.0.1:{port}"),
            "--out",
            &out.display().to_string(),
        ]),
        RUN_TIMEOUT,
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    for f in ["metrics.csv", "poses.csv", "summary.json", "scenario.toml"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let s = summary(&out);
    assert_eq!(s["seed"], 42);
    assert_eq!(s["ticks"], 60);
    assert_eq!(s["robots_end"], 20);
    assert_eq!(
        std::fs::read_dir(out.join("logs")).expect("logs").count(),
        22,
        "one log per process: world-sim, ccl-operator, 20 robots"
    );
    let resolved = std::fs::read_to_string(out.join("scenario.toml")).expect("scenario");
    assert!(resolved.contains("seed = 42"), "{resolved}");
    // Every process it started is gone.
    let left = pids_with(&format!("{}", out.display()));
    assert!(left.is_empty(), "processes left behind: {left:?}");
}

#[test]
fn a_bad_scenario_is_refused_naming_the_problem() {
    let dir = scratch("bad");
    let world = "[world]\nbounds = [0.0, 0.0, 10.0, 10.0]\n";
    let cases = [
        (
            format!("duration = 5\n{world}[fluid]\ngas_constnt = 1.0\n"),
            "gas_constnt",
        ),
        (
            format!("duration = 5\n{world}[fluid]\ncompressibility = \"plasma\"\n"),
            "plasma",
        ),
        (
            "duration = 5\n[world.terrain]\nimage = \"missing.png\"\n".to_string(),
            "missing.png",
        ),
        (
            format!("duration = 5\n{world}[fluid]\ngas_constant = nan\n"),
            "gas_constant",
        ),
        (format!("durration = 5\n{world}"), "durration"),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad-{i}.toml"));
        std::fs::write(&path, text).expect("write scenario");
        let out = output_within(
            std::process::Command::new(bin("swarm-launch"))
                .args(["check", &path.display().to_string()]),
            COMMAND_TIMEOUT,
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "accepted: {text}");
        assert!(stderr.contains(needle), "`{needle}` not named in: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    let ok = output_within(
        std::process::Command::new(bin("swarm-launch")).args([
            "check",
            &workspace()
                .join("launch/scenarios/spread.toml")
                .display()
                .to_string(),
        ]),
        COMMAND_TIMEOUT,
    );
    assert!(ok.status.success());
}

#[test]
fn pids_helper_finds_a_live_process() {
    // The no-orphans assertion above is only as good as this lookup.
    let mut child = std::process::Command::new("sleep")
        .arg("30")
        .spawn()
        .expect("sleep");
    // Right after fork the child may not have exec'd yet (its cmdline is still ours).
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut found = pids_with("sleep 30");
    while !found.contains(&child.id()) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
        found = pids_with("sleep 30");
    }
    let _ = child.kill();
    let _ = child.wait();
    assert!(found.contains(&child.id()), "{found:?}");
}

/// How much longer than its ticks' worth of wall time a real-time run may take: 5 %,
/// six missed ticks in 120.
const RATE_MARGIN: f64 = 0.05;

#[test]
fn realtime_holds_the_rate_and_the_watchdog_stops_a_frozen_robot() {
    let _serial = serial();
    let dir = scratch("realtime");
    let started = Instant::now();
    let (mut procs, ..) = start_swarm(
        &corridor(),
        &dir,
        10,
        &[
            "clock=\"realtime\"",
            "duration=6",
            "robots.count=10",
            "join_timeout_s=20",
            // A weak gas under a steady force: the block drifts as one, so every robot
            // would keep moving if nothing stopped it.
            "fluid.gas_constant=0.05",
            "fluid.max_speed=0.3",
            "guidance.force_reduction=1.0",
        ],
    );
    let metrics = dir.join("run/metrics.csv");
    let deadline = Instant::now() + Duration::from_secs(60);
    while sim_time(&metrics) < 1.5 {
        assert!(Instant::now() < deadline, "the run never got going");
        std::thread::sleep(Duration::from_millis(10));
    }
    // Freeze robot 4 (it keeps its session and token, it just stops answering).
    signal(&procs, "robot-4", "-STOP");
    let frozen_at = sim_time(&metrics);
    std::thread::sleep(Duration::from_millis(2000));
    signal(&procs, "robot-4", "-CONT");
    let thawed_at = sim_time(&metrics);
    finish(&mut procs, &dir);
    let wall = started.elapsed().as_secs_f64();

    let s = summary(&dir.join("run"));
    assert_eq!(s["clock"], "realtime");
    assert_eq!(s["ticks"], 120);
    // 120 ticks at 20 Hz take 6 s (the first at once, so 5.95 s). Not faster: the clock
    // is the wall's. Not slower: world-sim skips a tick it missed instead of catching up,
    // so each tick the loop overran shows as 50 ms more; RATE_MARGIN allows some on a
    // shared machine, and a frozen robot must not cost any (the world does not wait).
    let run_wall = s["wall_time"].as_f64().expect("wall_time");
    let (ticks, period) = (120.0, 0.05);
    assert!(
        run_wall >= (ticks - 1.0) * period - 0.05,
        "120 ticks at 20 Hz take 6 s, took {run_wall} s: faster than real time"
    );
    assert!(
        run_wall <= ticks * period * (1.0 + RATE_MARGIN),
        "120 ticks at 20 Hz take 6 s, took {run_wall} s: the rate did not hold"
    );
    assert!(wall >= run_wall);

    let poses = Csv::read(&dir.join("run/poses.csv"));
    let (t, id, vx, vy) = (
        poses.col("t"),
        poses.col("id"),
        poses.col("vx"),
        poses.col("vy"),
    );
    let speed = |r: &Vec<f64>| r[vx].hypot(r[vy]);
    // While frozen (after the 0.5 s watchdog), robot 4's body holds still; the others
    // keep flowing under the body force.
    let window = |r: &&Vec<f64>| r[t] > frozen_at + 1.0 && r[t] < thawed_at - 0.2;
    let frozen: Vec<f64> = poses
        .rows
        .iter()
        .filter(window)
        .filter(|r| r[id] == 4.0)
        .map(speed)
        .collect();
    assert!(!frozen.is_empty(), "no samples in the frozen window");
    assert!(frozen.iter().all(|&v| v == 0.0), "watchdog: {frozen:?}");
    let others = poses
        .rows
        .iter()
        .filter(window)
        .filter(|r| r[id] != 4.0)
        .map(speed)
        .fold(0.0, f64::max);
    assert!(others > 0.05, "the others move meanwhile: {others}");
    // Thawed, it answers again and moves.
    let after = poses
        .rows
        .iter()
        .filter(|r| r[id] == 4.0 && r[t] > thawed_at + 0.5)
        .map(speed)
        .fold(0.0, f64::max);
    assert!(after > 0.0, "robot 4 moves again after SIGCONT");
}

/// `swarm-launch run --start-window N` starts the next robot only as the world reports
/// joins: with world-sim frozen mid-join, no more than the joined robots and a window
/// are started; thawed, every robot is started and the run completes with all of them.
#[test]
fn the_launcher_starts_robots_a_window_ahead_of_the_joins() {
    let _serial = serial();
    let dir = scratch("paced");
    let run = dir.join("run");
    let (n, window) = (30, 2);
    let mut launcher = std::process::Command::new(bin("swarm-launch"))
        .args(fluidswarm_tests::launch_args(
            &workspace().join("launch/scenarios/spread.toml"),
            &run,
            &[
                "--no-report",
                "--no-mcap",
                "--start-window",
                &window.to_string(),
                "--listen",
                &format!("tcp/127.0.0.1:{}", free_port()),
            ],
            &[&format!("robots.count={n}"), "duration=1"],
        ))
        .stdin(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("swarm-launch");
    let joined = || -> u32 {
        std::fs::read_to_string(run.join("join.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["joined"].as_u64())
            .unwrap_or(0) as u32
    };
    let started = || -> u32 {
        std::fs::read_dir(run.join("logs"))
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .filter(|e| e.file_name().to_string_lossy().starts_with("robot-"))
                    .count() as u32
            })
            .unwrap_or(0)
    };
    // The first join reported, then the world frozen.
    let t0 = Instant::now();
    while joined() == 0 && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
    let world = pids_with(&format!("--out {}", run.display()))
        .into_iter()
        .find(|pid| {
            std::fs::read_to_string(format!("/proc/{pid}/comm"))
                .is_ok_and(|c| c.trim() == "world-sim")
        })
        .expect("world-sim's pid");
    let kill = |sig: &str| {
        let s = std::process::Command::new("kill")
            .args([sig, &world.to_string()])
            .status()
            .expect("kill");
        assert!(s.success());
    };
    kill("-STOP");
    std::thread::sleep(Duration::from_millis(1500));
    let (j, s) = (joined(), started());
    kill("-CONT");
    assert!(j >= 1 && j < n - window, "joined when frozen: {j}");
    assert!(
        s >= j && s <= j + window,
        "{s} robots started with {j} joined and a window of {window}"
    );
    // Thawed: the rest start, and the run has them all.
    let deadline = Instant::now() + RUN_TIMEOUT;
    let status = loop {
        if let Some(st) = launcher.try_wait().expect("try_wait") {
            break Some(st);
        }
        if Instant::now() > deadline {
            let _ = launcher.kill();
            break None;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(status.is_some_and(|s| s.success()), "the run: {status:?}");
    assert_eq!(started(), n);
    let sum = summary(&run);
    assert_eq!(sum["robots_start"], n, "{sum}");
}
