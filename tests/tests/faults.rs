//! Faults in lockstep: a frozen node (SIGSTOP) is marked failed and the run goes on; when
//! it comes back (SIGCONT) its late answer readmits it.

use std::time::{Duration, Instant};

use fluidswarm_tests::{
    corridor, finish, scratch, serial, signal, sim_time, start_swarm, summary, Csv,
};

#[test]
fn a_frozen_robot_is_marked_failed_and_readmitted_when_it_answers_again() {
    let _serial = serial();
    let dir = scratch("freeze");
    let (mut procs, ..) = start_swarm(
        &corridor(),
        &dir,
        10,
        &[
            "robots.count=10",
            "duration=120",
            "lockstep_timeout_ms=300",
            // A weak gas under a steady force: everyone keeps moving.
            "fluid.gas_constant=0.05",
            "fluid.max_speed=0.02",
            "guidance.force_reduction=1.0",
        ],
    );
    let metrics = dir.join("run/metrics.csv");
    let deadline = Instant::now() + Duration::from_secs(60);
    while sim_time(&metrics) < 1.0 {
        assert!(Instant::now() < deadline, "the run never got going");
        std::thread::sleep(Duration::from_millis(10));
    }
    signal(&procs, "robot-4", "-STOP");
    let frozen_at = sim_time(&metrics);
    std::thread::sleep(Duration::from_millis(1500));
    let thawed_at = sim_time(&metrics);
    signal(&procs, "robot-4", "-CONT");
    finish(&mut procs, &dir);

    let run = dir.join("run");
    let s = summary(&run);
    assert_eq!(s["end_reason"], "duration", "{s}");
    assert_eq!(s["robots_end"], 10, "a frozen node keeps its body");
    let failed: Vec<u64> = s["failed"]
        .as_array()
        .expect("failed")
        .iter()
        .filter_map(|v| v.as_u64())
        .collect();
    assert_eq!(failed, vec![4], "{s}");
    assert!(thawed_at > frozen_at + 1.0, "the world went on without it");

    let poses = Csv::read(&run.join("poses.csv"));
    let (t, id, vx) = (poses.col("t"), poses.col("id"), poses.col("vx"));
    let moving = |lo: f64, hi: f64| {
        poses
            .rows
            .iter()
            .filter(|r| r[id] == 4.0 && r[t] > lo && r[t] < hi)
            .any(|r| r[vx] != 0.0)
    };
    assert!(
        !moving(frozen_at + 1.0, thawed_at - 0.5),
        "its body held still while it was frozen"
    );
    assert!(
        moving(thawed_at + 5.0, 120.0),
        "readmitted: it moves again after SIGCONT"
    );
    let log = std::fs::read_to_string(dir.join("world-sim.log")).expect("log");
    assert!(log.contains("answered again"), "{log}");
}
