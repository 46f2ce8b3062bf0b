//! Access control: with zenoh's user/password authentication on world-sim's endpoint, a
//! robot-node without credentials cannot join; with them it can.

use std::time::{Duration, Instant};

use fluidswarm_tests::{bin, free_port, scratch, serial, summary, workspace, Procs};

#[test]
fn only_robots_with_credentials_join_an_authenticated_bus() {
    let _serial = serial();
    let dir = scratch("access");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let credentials = dir.join("credentials.txt");
    std::fs::write(&credentials, "robot:s3cret-robot\nworld:s3cret-world\n").expect("dictionary");
    let hub = dir.join("hub.json5");
    std::fs::write(
        &hub,
        format!(
            "{{ transport: {{ auth: {{ usrpwd: {{ user: \"world\", password: \"s3cret-world\", \
             dictionary_file: \"{}\" }} }} }} }}",
            credentials.display()
        ),
    )
    .expect("hub config");
    let good = dir.join("robot.json5");
    std::fs::write(
        &good,
        "{ transport: { auth: { usrpwd: { user: \"robot\", password: \"s3cret-robot\" } } } }",
    )
    .expect("robot config");
    let bad = dir.join("intruder.json5");
    std::fs::write(
        &bad,
        "{ transport: { auth: { usrpwd: { user: \"robot\", password: \"guess\" } } } }",
    )
    .expect("intruder config");

    let scenario = workspace().join("launch/scenarios/spread.toml");
    let scenario = scenario.display().to_string();
    let run = format!("access{}", std::process::id());
    let sets = [
        "--set",
        "robots.count=1",
        "--set",
        "duration=2",
        "--set",
        "join_timeout_s=30",
    ];
    let mut procs = Procs::default();
    let mut args: Vec<String> = [
        "--scenario",
        &scenario,
        "--run",
        &run,
        "--listen",
        &endpoint,
        "--zenoh-config",
        &hub.display().to_string(),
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
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < deadline, "world-sim never listened");
        std::thread::sleep(Duration::from_millis(20));
    }

    let node_args = |config: Option<&std::path::Path>| {
        let mut v: Vec<String> = ["--id", "0", "--scenario", &scenario, "--run", &run]
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.extend(["--connect".to_string(), endpoint.clone()]);
        if let Some(c) = config {
            v.extend(["--zenoh-config".to_string(), c.display().to_string()]);
        }
        v.extend(sets.iter().map(|s| s.to_string()));
        v
    };
    // Without credentials, and with a wrong password: refused at the transport.
    for (name, config) in [("anonymous", None), ("intruder", Some(bad.as_path()))] {
        procs.spawn(
            name,
            &bin("robot-node"),
            &node_args(config),
            &dir.join(format!("{name}.log")),
        );
        let status = procs.wait(name, Duration::from_secs(30));
        let log = std::fs::read_to_string(dir.join(format!("{name}.log"))).unwrap_or_default();
        assert!(
            status.is_some_and(|s| !s.success()),
            "{name} must not join: {status:?}\n{log}"
        );
    }
    assert!(
        procs.running().contains(&"world-sim".to_string()),
        "world-sim is still waiting for a robot"
    );

    // With them it joins and the run completes.
    procs.spawn(
        "robot",
        &bin("robot-node"),
        &node_args(Some(&good)),
        &dir.join("robot.log"),
    );
    let status = procs.wait("world-sim", Duration::from_secs(60));
    assert!(status.is_some_and(|s| s.success()), "world-sim: {status:?}");
    let s = summary(&dir.join("run"));
    assert_eq!(s["robots_start"], 1, "{s}");
    assert_eq!(s["ticks"], 40);
    assert!(procs.wait("robot", Duration::from_secs(10)).is_some());
}
