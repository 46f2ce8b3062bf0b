//! `swarm-launch bench` at a small size: every series is measured and written to
//! bench.json with the fields docs/performance.md is built from. Speeds are not
//! asserted here (benchmarks measure them; a shared CI machine would make any bound
//! flaky), only that each part really ran and counted what it says.

use std::process::Command;
use std::time::Duration;

use fluidswarm_tests::{bin, output_within, scratch, serial, tail};

/// The least share of a lockstep tick's wall time the timed parts account for.
const TICK_SHARE: f64 = 0.5;

#[test]
fn bench_writes_every_series_with_sized_messages() {
    let _serial = serial();
    let dir = scratch("bench");
    let mut cmd = Command::new(bin("swarm-launch"));
    cmd.args(["bench", "--sizes", "4", "--seconds", "2", "--lockstep", "4"])
        .args([
            "--lockstep-ticks",
            "40",
            "--start",
            "4",
            "--start-load",
            "1",
        ])
        .args(["--in-process", "200", "--in-process-dense", "100"])
        .args(["--in-process-ticks", "5", "--out"])
        .arg(&dir);
    let o = output_within(&mut cmd, Duration::from_secs(240));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "bench failed:\n{}", tail(&stderr, 30));
    let text = std::fs::read_to_string(dir.join("bench.json")).expect("bench.json");
    let r: serde_json::Value = serde_json::from_str(&text).expect("bench.json is JSON");

    // Ping and pong sized from the scenario's real messages: a frame with neighbours is
    // far larger than an answer.
    let frame = r["frame_bytes"].as_u64().unwrap_or(0);
    let answer = r["answer_bytes"].as_u64().unwrap_or(0);
    assert!(
        frame > 2 * answer && answer >= 50,
        "frame {frame}, answer {answer}"
    );

    for part in ["echo", "realtime"] {
        let rows = r[part]
            .as_array()
            .unwrap_or_else(|| panic!("{part} in {text}"));
        assert_eq!(rows.len(), 1, "{part}: {text}");
        let row = &rows[0];
        assert_eq!(row["clients"], 4, "{part}");
        assert_eq!(row["connected"], 4, "{part}: every process connected");
        let sent = row["frames_sent"].as_u64().unwrap_or(0);
        let on_time = row["answered_on_time"].as_u64().unwrap_or(u64::MAX);
        // 2 s at 20 Hz to 4 processes.
        assert!((120..=170).contains(&sent), "{part}: {sent} frames sent");
        assert!(
            on_time <= sent && on_time > sent / 2,
            "{part}: {on_time} of {sent}"
        );
        let mem = &row["client"];
        let (rss, private) = (
            mem["rss"].as_f64().unwrap_or(0.0),
            mem["private"].as_f64().unwrap_or(0.0),
        );
        assert!(rss > private && private > 0.0, "{part}: memory {mem}");
        assert!(row["cpu_pct"].as_f64().unwrap_or(0.0) > 0.0, "{part}: CPU");
    }
    // The start series: paced by the joins (a window below the swarm's 4, so the pacer
    // holds robots back), then all at once, each beside a spinning thread; every robot
    // joined and was there at the first tick.
    let starts = r["start"]
        .as_array()
        .unwrap_or_else(|| panic!("start in {text}"));
    let windows: Vec<u64> = starts.iter().filter_map(|s| s["window"].as_u64()).collect();
    assert_eq!(windows, [2, 4], "{text}");
    for s in starts {
        assert_eq!(s["robots"], 4, "{s}");
        assert_eq!(s["load_threads"], 1, "{s}");
        assert_eq!(s["joined"], 4, "{s}");
        assert_eq!(s["robots_start"], 4, "{s}");
        assert_eq!(s["result"], "ok", "{s}");
        let join = s["join_s"].as_f64().unwrap_or(0.0);
        assert!(join > 0.0 && join < 60.0, "{s}");
    }
    // The in-process series: the size on one thread, then on every core.
    let inproc = r["in_process"]
        .as_array()
        .unwrap_or_else(|| panic!("in_process in {text}"));
    assert!(!inproc.is_empty(), "{text}");
    assert_eq!(inproc[0]["threads"], 1, "{text}");
    for row in inproc {
        assert_eq!(row["robots"], 200, "{row}");
        assert_eq!(row["spacing_m"], 1.2, "{row}");
        assert!(
            row["ticks_per_second"].as_f64().unwrap_or(0.0) > 0.0,
            "{row}"
        );
    }
    // The dense block: far more neighbour pairs per robot than the bench's, and each
    // part's cost per pair.
    let dense = r["in_process_dense"]
        .as_array()
        .unwrap_or_else(|| panic!("in_process_dense in {text}"));
    assert!(!dense.is_empty(), "{text}");
    let pairs = |row: &serde_json::Value| row["pairs_per_tick"].as_f64().unwrap_or(0.0);
    for row in dense {
        assert_eq!(
            (row["robots"].as_u64(), row["spacing_m"].as_f64()),
            (Some(100), Some(0.4))
        );
        // 100 robots on a 10 × 10 block of 0.4 m, R_c = 2.4 m: about 50 of 99 each.
        assert!(
            pairs(row) > 100.0 * 30.0 && pairs(row) < 100.0 * 99.0,
            "{row}"
        );
        for part in ["frames", "brains", "apply"] {
            let ns = row[format!("{part}_ns_per_pair")].as_f64().unwrap_or(0.0);
            assert!(ns > 0.0 && ns.is_finite(), "{part}: {row}");
        }
    }
    assert!(
        pairs(&dense[0]) / 100.0 > 2.0 * pairs(&inproc[0]) / 200.0,
        "{text}"
    );
    // The work floor's rounds complete only if every client decoded its frame, ran its
    // robot and answered with the round's number.
    for part in ["echo_lockstep", "echo_lockstep_work", "lockstep"] {
        let rows = r[part]
            .as_array()
            .unwrap_or_else(|| panic!("{part} in {text}"));
        assert_eq!(rows.len(), 1, "{part}: {text}");
        let row = &rows[0];
        assert_eq!(row["clients"], 4, "{part}");
        assert_eq!(row["ticks"], 40, "{part}: every round completed");
        assert!(
            row["ticks_per_second"].as_f64().unwrap_or(0.0) > 0.0,
            "{part}"
        );
    }
    // The robots' lockstep row says where world-sim's time went: mean milliseconds per
    // tick of each part of the loop. Every part ran (each is timed every tick, so none
    // is 0), and together they fit in the tick: the parts are laps of one clock inside
    // the run's wall time, so their sum is at most the wall time per tick, and it is
    // most of it (the rest is the run's start and end around the loop).
    let row = &r["lockstep"][0];
    let t = &row["tick_time"];
    let mut sum = 0.0;
    for k in ["frames_ms", "publish_ms", "wait_ms", "apply_ms", "ccl_ms"] {
        let v = t[k].as_f64().unwrap_or(f64::NAN);
        assert!(v.is_finite() && v > 0.0, "{k} in {t}");
        sum += v;
    }
    let tick_ms = 1e3 / row["ticks_per_second"].as_f64().unwrap_or(f64::NAN);
    let share = sum / tick_ms;
    eprintln!("lockstep: the parts sum to {sum:.2} ms of a {tick_ms:.2} ms tick");
    assert!(
        (TICK_SHARE..=1.0 + 1e-6).contains(&share),
        "the parts of a tick sum to {sum} ms, the tick is {tick_ms} ms: {t}"
    );
    // A real run: access control and the CCL were on.
    let run = dir.join("lockstep-4");
    assert!(
        run.join("access/hub.json5").is_file(),
        "the bench run had no access control"
    );
    assert!(
        run.join("ccl-state.json").is_file(),
        "the bench run had no CCL"
    );
    assert!(
        run.join("poses.csv").is_file(),
        "the bench run recorded nothing"
    );
}
