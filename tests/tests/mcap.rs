//! `run.mcap` read back by a reader nobody here wrote (the `mcap` package from PyPI,
//! installed by `.ci/run`), and by the `mcap` crate:
//!
//! - a lockstep bus run and the in-process oracle of the same scenario record the same
//!   scene and metrics message for message, at sim time, and the channels, schemas and
//!   message counts match the run's CSV files; both record every robot's applied
//!   parameter set once, the one the CCL put in force;
//! - a world-sim killed mid-run leaves every chunk before the kill readable by the
//!   non-seeking reader, and its resume records a new segment (`run.1.mcap`).
//!
//! `tests/setup` installs the Python package (tests/python/requirements.txt); without it
//! the tests fail at their start, saying so.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use fluidswarm_tests::{
    bin, bus_run, corridor, free_port, output_within, python_has, require_tool, run_oracle,
    scratch, serial, workspace, Csv, Procs,
};
use serde_json::Value;

const DT: f64 = 0.05;

fn require_mcap() {
    require_tool(
        python_has("mcap.reader"),
        "python3's mcap package",
        "python3 -m pip install -r tests/python/requirements.txt",
    );
}

/// What tests/python/mcap_check.py says of each file.
fn python_read(files: &[PathBuf]) -> Value {
    let mut cmd = Command::new("python3");
    cmd.arg(workspace().join("tests/python/mcap_check.py"))
        .args(files);
    let o = output_within(&mut cmd, Duration::from_secs(60));
    assert!(
        o.status.success(),
        "mcap_check.py: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("one JSON object")
}

/// The corridor with six robots, a destroy event and a radio change, for `duration` s.
fn scenario(dir: &Path, duration: f64) -> PathBuf {
    let base = std::fs::read_to_string(corridor()).expect("corridor.toml");
    let text = format!(
        "{base}\n[[events]]\nt = 1.0\naction = \"destroy\"\nregion = [0.0, 0.0, 14.0, 8.0]\nmax = 1\n\n\
         [[events]]\nt = 2.0\naction = \"radio\"\nloss = 0.05\n"
    )
    .replace("duration = 15.0", &format!("duration = {duration}"))
    .replace("count = 20", "count = 6");
    let path = dir.join("scenario.toml");
    std::fs::write(&path, text).expect("scenario");
    path
}

/// (log time, bytes) of every message per topic, read with the `mcap` crate.
fn messages(path: &Path) -> BTreeMap<String, Vec<(u64, Vec<u8>)>> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a whole message");
        out.entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, m.data.to_vec()));
    }
    out
}

fn ns(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

#[test]
fn a_lockstep_bus_run_and_the_oracle_record_the_same_scene_and_python_reads_it_all() {
    require_mcap();
    let _serial = serial();
    let dir = scratch("mcap-same");
    let path = scenario(&dir, 3.0);
    let (bus, oracle) = (dir.join("bus"), dir.join("oracle"));
    bus_run(&path, &bus, &[]);
    run_oracle(&path, &oracle, &[]);

    let (b, o) = (
        messages(&bus.join("run.mcap")),
        messages(&oracle.join("run.mcap")),
    );
    for topic in [
        "/swarm/robots",
        "/swarm/ranges",
        "/swarm/links",
        "/world/obstacles",
        "/metrics",
        "/events",
    ] {
        let (bt, ot) = (&b[topic], &o[topic]);
        assert_eq!(bt.len(), ot.len(), "{topic}: message count");
        for (k, (x, y)) in bt.iter().zip(ot).enumerate() {
            assert!(
                x == y,
                "{topic}: message {k} differs (log times {} / {})",
                x.0,
                y.0
            );
        }
    }

    // Every robot's applied set, once: the one the CCL put in force (the once-a-second
    // repeats of its report are not recorded). The oracle's brains ran the same sets.
    let ccl: Value = serde_json::from_slice(&b["/ccl/params"][0].1).expect("json");
    let want: std::collections::BTreeSet<(u64, u64, u64)> = (0..6)
        .map(|id| {
            let n = |k: &str| ccl[k].as_u64().expect("a stamp");
            (id, n("epoch"), n("version"))
        })
        .collect();
    for (side, rec) in [("bus", &b), ("oracle", &o)] {
        let got: Vec<(u64, u64, u64)> = rec
            .get("/robots/applied")
            .into_iter()
            .flatten()
            .map(|(_, data)| {
                let v: Value = serde_json::from_slice(data).expect("json");
                let n = |k: &str| v[k].as_u64().expect("a number");
                (n("id"), n("epoch"), n("version"))
            })
            .collect();
        assert_eq!(got.len(), want.len(), "{side}: /robots/applied {got:?}");
        assert_eq!(
            got.into_iter().collect::<std::collections::BTreeSet<_>>(),
            want,
            "{side}"
        );
    }

    // What the CSV files hold, the recording holds: a scene per recorded tick (and a
    // link set per tick run), a metrics message per row with its values, every event.
    let poses = Csv::read(&bus.join("poses.csv"));
    let ticks: std::collections::BTreeSet<u64> = poses
        .column("t")
        .iter()
        .map(|t| (t / DT).round() as u64)
        .collect();
    let metrics = Csv::read(&bus.join("metrics.csv"));
    let events = std::fs::read_to_string(bus.join("events.csv")).expect("events.csv");
    let event_rows = events.lines().count() - 1;
    assert_eq!(event_rows, 2, "{events}");
    let first_metrics: Value = serde_json::from_slice(&b["/metrics"][1].1).expect("json");
    for (k, name) in metrics.header.iter().enumerate() {
        assert_eq!(
            first_metrics[name].as_f64(),
            Some(metrics.rows[1][k]),
            "metrics column {name}"
        );
    }

    // swarm-launch merged every warning of the processes' logs into the recording.
    let mut warnings = 0;
    for e in std::fs::read_dir(bus.join("logs"))
        .expect("logs/")
        .flatten()
    {
        let text = std::fs::read_to_string(e.path()).unwrap_or_default();
        warnings += text
            .lines()
            .filter(|l| matches!(l.split_whitespace().nth(1), Some("WARN" | "ERROR")))
            .count();
    }
    assert!(
        warnings > 0,
        "a bus run logs some warning (zenoh's gossip notice)"
    );
    assert_eq!(
        b.get("/log").map_or(0, Vec::len),
        warnings,
        "one /log message per line"
    );

    let seen = python_read(&[bus.join("run.mcap")]);
    let file = &seen[bus.join("run.mcap").display().to_string()];
    assert_eq!(file["complete"], true, "{file}");
    let want = [
        (
            "/swarm/robots",
            "foxglove.SceneUpdate",
            "protobuf",
            ticks.len(),
        ),
        (
            "/swarm/ranges",
            "foxglove.SceneUpdate",
            "protobuf",
            ticks.len(),
        ),
        (
            "/swarm/links",
            "foxglove.SceneUpdate",
            "protobuf",
            ticks.len() - 1,
        ),
        ("/metrics", "fluidswarm.Metrics", "json", metrics.rows.len()),
        ("/events", "foxglove.Log", "protobuf", event_rows),
        ("/ccl/params", "fluidswarm.ParamSet", "json", 1),
        ("/robots/applied", "fluidswarm.Applied", "json", 6),
        // Once at the start and again after each event.
        (
            "/world/obstacles",
            "foxglove.SceneUpdate",
            "protobuf",
            1 + event_rows,
        ),
    ];
    for (topic, schema, encoding, count) in want {
        let c = &file["channels"][topic];
        assert_eq!(c["schema"], schema, "{topic}: {c}");
        assert_eq!(c["encoding"], encoding, "{topic}: {c}");
        assert_eq!(c["count"], count as u64, "{topic}: {c}");
        assert_eq!(c["ascending"], true, "{topic}: {c}");
    }
    let robots = &file["channels"]["/swarm/robots"];
    assert_eq!(robots["first"], 0, "sim time starts at 0");
    assert_eq!(robots["last"], ns(3.0), "and ends at the run's duration");
}

#[test]
fn a_killed_world_leaves_its_chunks_readable_and_the_resume_starts_a_new_segment() {
    require_mcap();
    let _serial = serial();
    let dir = scratch("mcap-crash");
    let path = scenario(&dir, 6.0);
    let out = dir.join("run");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run = format!("mcap-crash-{}", std::process::id());
    let common = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = ["--scenario", &path.display().to_string(), "--run", &run]
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let world = |resume: bool| -> Vec<String> {
        let o = out.display().to_string();
        let mut a = common(&["--out", &o, "--listen", &endpoint, "--pace", "2"]);
        if resume {
            a.extend(["--resume".into(), "--expect".into(), "5".into()]);
        }
        a
    };
    let mut procs = Procs::default();
    procs.spawn(
        "world-sim",
        &bin("world-sim"),
        &world(false),
        &dir.join("world-1.log"),
    );
    procs.await_listening("world-sim", port, &dir.join("world-1.log"));
    for id in 0..6 {
        let args = common(&["--id", &id.to_string(), "--connect", &endpoint]);
        procs.spawn(
            &format!("robot-{id}"),
            &bin("robot-node"),
            &args,
            &dir.join(format!("robot-{id}.log")),
        );
    }
    let sim_time = || fluidswarm_tests::sim_time(&out.join("metrics.csv"));
    let deadline = Instant::now() + Duration::from_secs(60);
    while sim_time() < 3.0 {
        assert!(Instant::now() < deadline, "the run never reached t = 3 s");
        std::thread::sleep(Duration::from_millis(10));
    }
    procs.kill("world-sim");
    let killed_at = sim_time();

    procs.spawn(
        "world-sim",
        &bin("world-sim"),
        &world(true),
        &dir.join("world-2.log"),
    );
    let status = procs.wait("world-sim", Duration::from_secs(60));
    assert!(
        status.is_some_and(|s| s.success()),
        "the resumed world-sim: {status:?}\n{}",
        std::fs::read_to_string(dir.join("world-2.log")).unwrap_or_default()
    );
    let (first, second) = (out.join("run.mcap"), out.join("run.1.mcap"));
    assert!(second.is_file(), "the resume records run.1.mcap");

    // The killed segment: whatever the crash tore, the reader yields every message
    // before it, up to the last flush at most 1 s of sim time before the kill.
    let killed = messages_until_torn(&first);
    let last = killed.get("/swarm/robots").copied().unwrap_or(0);
    assert!(
        last + ns(1.0 + 2.0 * DT) >= ns(killed_at),
        "killed at t = {killed_at}, the robots are readable up to {last} ns only"
    );
    // The resumed segment is whole and starts where the world took the run up again.
    let resumed = messages(&second);
    let gaps = std::fs::read_to_string(out.join("gaps.csv")).expect("gaps.csv");
    let resume_t: f64 = gaps
        .lines()
        .nth(1)
        .and_then(|l| l.split(',').nth(1)?.parse().ok())
        .expect("a gap row");
    assert_eq!(resumed["/swarm/robots"][0].0, ns(resume_t), "{gaps}");
    assert_eq!(resumed["/world/obstacles"][0].0, ns(resume_t));
    assert_eq!(resumed["/swarm/robots"].last().map(|m| m.0), Some(ns(6.0)));

    // The Python reader reads as far, and the resumed segment whole.
    let seen = python_read(&[first.clone(), second.clone()]);
    let a = &seen[first.display().to_string()];
    let robots = &a["channels"]["/swarm/robots"];
    assert_eq!(robots["ascending"], true, "{a}");
    assert_eq!(
        robots["last"].as_u64(),
        Some(last),
        "the Python non-seeking reader reads as far as the mcap crate: {a}"
    );
    let b = &seen[second.display().to_string()];
    assert_eq!(b["complete"], true, "{b}");
    assert_eq!(b["channels"]["/swarm/robots"]["first"], ns(resume_t));
    // Every robot leaves cleanly on the run's end (or, destroyed, on its stop).
    for id in 0..6 {
        let status = procs.wait(&format!("robot-{id}"), Duration::from_secs(20));
        assert!(
            status.is_some_and(|s| s.success()),
            "robot-{id}: {status:?}\n{}",
            std::fs::read_to_string(dir.join(format!("robot-{id}.log"))).unwrap_or_default()
        );
    }
}

/// The last log time per topic of the messages readable before a torn tail.
fn messages_until_torn(path: &Path) -> BTreeMap<String, u64> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut last = BTreeMap::new();
    let Ok(stream) = mcap::MessageStream::new(&bytes) else {
        return last;
    };
    for m in stream {
        let Ok(m) = m else { break };
        last.insert(m.channel.topic.clone(), m.log_time);
    }
    last
}
