//! Access control by hand, as docs/deployment.md describes it: `swarm-launch access init`
//! writes the run's credentials, world-sim is the hub with `hub.json5`, and each
//! robot-node joins with its own file. A node without credentials, or with a wrong
//! password, is refused at the handshake; one given another robot's credentials refuses
//! to start, naming the mismatch; with its own it joins and the run completes.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use fluidswarm_tests::{
    bin, free_port, output_within, scratch, serial, summary, workspace, Procs, COMMAND_TIMEOUT,
};

/// zenoh's words when the hub closes a handshake it will not accept (as opposed to
/// nothing listening, "Connection refused").
fn refused_at_handshake(log: &str) -> bool {
    log.contains("Received a close message") && log.contains("in response to an")
}

#[test]
fn robots_join_with_their_own_credentials_only() {
    let _serial = serial();
    let dir = scratch("access");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run = format!("access{}", std::process::id());
    let scenario = workspace().join("launch/scenarios/spread.toml");
    let scenario = scenario.display().to_string();
    let sets = [
        "--set",
        "robots.count=2",
        "--set",
        "duration=2",
        "--set",
        "join_timeout_s=60",
    ];
    let access = dir.join("access");
    let init = output_within(
        Command::new(bin("swarm-launch"))
            .args([
                "access", "init", &scenario, "--run", &run, "--listen", &endpoint,
            ])
            .args(["--out", &access.display().to_string()])
            .args(sets),
        COMMAND_TIMEOUT,
    );
    assert!(
        init.status.success(),
        "{}",
        String::from_utf8_lossy(&init.stderr)
    );
    let robot_config = |id: u32| access.join(format!("robots/robot-{id}.json5"));

    let mut procs = Procs::default();
    let mut args: Vec<String> = [
        "--scenario",
        &scenario,
        "--run",
        &run,
        "--listen",
        &endpoint,
        "--zenoh-config",
        &access.join("hub.json5").display().to_string(),
        "--out",
        &dir.join("run").display().to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(sets.iter().map(|s| s.to_string()));
    procs.spawn(
        "world-sim",
        &bin("world-sim"),
        &args,
        &dir.join("world-sim.log"),
    );
    procs.await_listening("world-sim", port, &dir.join("world-sim.log"));

    let node_args = |id: u32, config: Option<&Path>| {
        let mut v: Vec<String> = ["--scenario", &scenario, "--run", &run]
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.extend(["--id".to_string(), id.to_string()]);
        v.extend(["--connect".to_string(), endpoint.clone()]);
        if let Some(c) = config {
            v.extend(["--zenoh-config".to_string(), c.display().to_string()]);
        }
        v.extend(sets.iter().map(|s| s.to_string()));
        v
    };

    // Without credentials, and with a wrong password: the hub closes the handshake.
    let wrong = dir.join("wrong.json5");
    let text = std::fs::read_to_string(robot_config(0)).expect("robot 0's file");
    let mut v: serde_json::Value = serde_json::from_str(&text).expect("json");
    v["transport"]["auth"]["usrpwd"]["password"] = "guess".into();
    std::fs::write(&wrong, v.to_string()).expect("wrong password file");
    // Each keeps trying for its start-up budget (3 s here), refused every time, then
    // exits naming the budget.
    for (name, config) in [("anonymous", None), ("wrong", Some(wrong.as_path()))] {
        let log = dir.join(format!("{name}.log"));
        let mut a = node_args(0, config);
        a.extend(["--start-budget-s".to_string(), "3".to_string()]);
        procs.spawn(name, &bin("robot-node"), &a, &log);
        let status = procs.wait(name, Duration::from_secs(30));
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        assert!(
            status.is_some_and(|s| !s.success()),
            "{name} must not join: {status:?}\n{text}"
        );
        assert!(
            refused_at_handshake(&text),
            "{name} was not refused by the hub's authentication:\n{text}"
        );
        let attempts = text.matches("Received a close message").count();
        assert!(
            attempts >= 2,
            "{name} tried {attempts} time(s) within its budget:\n{text}"
        );
        assert!(
            text.contains("start-up budget of 3 s"),
            "{name}'s error does not name its budget:\n{text}"
        );
    }

    // Robot 1's credentials claiming id 0: robot-node refuses to start with them (the
    // hub would drop its every message; tests/tests/intruder.rs tries that directly).
    let impostor_log = dir.join("impostor.log");
    procs.spawn(
        "impostor",
        &bin("robot-node"),
        &node_args(0, Some(&robot_config(1))),
        &impostor_log,
    );
    let status = procs.wait("impostor", Duration::from_secs(30));
    let text = std::fs::read_to_string(&impostor_log).unwrap_or_default();
    assert!(
        status.is_some_and(|s| !s.success()),
        "impostor: {status:?}\n{text}"
    );
    assert!(
        text.contains("credentials of `robot-1`, not of robot 0"),
        "the impostor's error does not name the mismatch:\n{text}"
    );

    // Each with its own credentials: they join and the run completes.
    for id in 0..2 {
        let name = format!("robot{id}");
        procs.spawn(
            &name,
            &bin("robot-node"),
            &node_args(id, Some(&robot_config(id))),
            &dir.join(format!("{name}.log")),
        );
    }
    let status = procs.wait("world-sim", Duration::from_secs(60));
    let log = std::fs::read_to_string(dir.join("world-sim.log")).unwrap_or_default();
    assert!(
        status.is_some_and(|s| s.success()),
        "world-sim: {status:?}\n{log}"
    );
    let s = summary(&dir.join("run"));
    assert_eq!(s["robots_start"], 2, "{s}");
    assert_eq!(s["ticks"], 40);
    for id in 0..2 {
        assert!(
            procs
                .wait(&format!("robot{id}"), Duration::from_secs(10))
                .is_some(),
            "robot {id} did not leave at the end"
        );
    }
}
