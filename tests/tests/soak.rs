//! The CI-sized soak: three minutes of realtime with 30 robot processes under a seeded
//! random fault schedule (robots killed and replaced, frozen and thawed, radio loss
//! bursts, the ccl-operator and world-sim killed and restarted). Nothing may panic, no
//! process may be left behind, and the run must reach its end.

use std::time::Duration;

use fluidswarm_tests::{bin, free_port, pids_with, scratch, serial, workspace, Procs};

#[test]
fn a_three_minute_soak_with_every_fault_survives() {
    let _serial = serial();
    let dir = scratch("soak");
    let out = dir.join("run");
    let mut procs = Procs::default();
    let args: Vec<String> = [
        "soak",
        &workspace()
            .join("launch/scenarios/spread.toml")
            .display()
            .to_string(),
        "--minutes",
        "3",
        "--robots",
        "30",
        "--seed",
        "1",
        "--quiet",
        "--listen",
        &format!("tcp/127.0.0.1:{}", free_port()),
        "--out",
        &out.display().to_string(),
        // A wider arena for 30 robots.
        "--set",
        "world.bounds=[0.0, 0.0, 30.0, 30.0]",
        "--set",
        "robots.placement={kind = \"block\", center = [15.0, 15.0], spacing = 0.4}",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    procs.spawn("soak", &bin("swarm-launch"), &args, &dir.join("soak.log"));
    let status = procs.wait("soak", Duration::from_secs(600));
    let log = std::fs::read_to_string(dir.join("soak.log")).unwrap_or_default();
    assert!(
        status.is_some_and(|s| s.success()),
        "soak: {status:?}\n{log}"
    );

    let text = std::fs::read_to_string(out.join("soak.json")).expect("soak.json");
    let r: serde_json::Value = serde_json::from_str(&text).expect("soak.json is JSON");
    assert_eq!(r["end_reason"], "duration", "{r}");
    assert_eq!(r["panics"].as_array().map(Vec::len), Some(0), "{r}");
    assert_eq!(r["orphans"].as_array().map(Vec::len), Some(0), "{r}");
    assert!(r["ticks"].as_u64().unwrap_or(0) >= 3500, "{r}");
    let kinds = r["faults_by_kind"].as_object().expect("kinds");
    for kind in [
        "kill",
        "respawn",
        "freeze",
        "thaw",
        "down",
        "up",
        "radio_burst",
    ] {
        assert!(
            kinds.get(kind).and_then(|v| v.as_u64()).unwrap_or(0) > 0,
            "no {kind} fault: {kinds:?}"
        );
    }
    // world-sim was restarted and resumed the same run directory.
    let gaps = std::fs::read_to_string(out.join("gaps.csv")).expect("gaps.csv");
    assert!(gaps.lines().count() >= 2, "{gaps}");
    let recoveries = r["recoveries"].as_array().expect("recoveries");
    assert!(recoveries.len() >= 5, "{r}");
    let rss = r["rss"].as_array().expect("rss");
    assert!(rss.len() >= 30, "RSS of every process: {}", rss.len());
    assert!(pids_with(&out.display().to_string()).is_empty());
}
