//! The console and viewer roles from a client nobody here wrote: the eclipse-zenoh
//! Python package loads `DIR/access/console.json5` and `viewer.json5` with
//! `zenoh.Config.from_file` (docs/operator.md), while a run goes on. The console's
//! commands are answered; the viewer reads telemetry and its commands go unanswered.
//!
//! `tests/setup` installs the package (tests/python/requirements.txt); without it the
//! test fails, saying so.

use std::process::Command;
use std::time::{Duration, Instant};

use fluidswarm_tests::{
    bin, free_port, launch_args, output_within, python_has, require_tool, scratch, serial, signal,
    workspace, Procs,
};

#[test]
fn python_console_commands_and_viewer_only_reads() {
    require_tool(
        python_has("zenoh"),
        "python3's eclipse-zenoh package",
        "python3 -m pip install -r tests/python/requirements.txt",
    );
    let _serial = serial();
    let dir = scratch("python");
    let out = dir.join("run");
    let run = format!("py{}", std::process::id());
    let scenario = workspace().join("launch/scenarios/spread.toml");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let args = launch_args(
        &scenario,
        &out,
        &["--no-report", "--listen", &endpoint, "--run", &run],
        &["clock=\"realtime\"", "robots.count=6", "duration=30"],
    );
    let mut procs = Procs::default();
    procs.spawn(
        "swarm-launch",
        &bin("swarm-launch"),
        &args,
        &dir.join("launch.log"),
    );
    let deadline = Instant::now() + Duration::from_secs(60);
    while !std::fs::read_to_string(out.join("metrics.csv")).is_ok_and(|s| s.lines().count() > 2) {
        assert!(Instant::now() < deadline, "the run never got under way");
        std::thread::sleep(Duration::from_millis(50));
    }
    let script = workspace().join("tests/python/roles.py");
    // At most 60 s; a client still running then fails the test with its output.
    let o = output_within(
        Command::new("python3")
            .arg(&script)
            .arg(out.join("access"))
            .arg(&run),
        Duration::from_secs(60),
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "python: {}\n{}",
        stdout,
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).expect("one JSON line");
    assert_eq!(v["console"]["status"]["ok"], true, "{v}");
    assert_eq!(v["console"]["set"]["ok"], true, "{v}");
    assert!(v["console"]["telemetry"].as_u64() > Some(0), "{v}");
    assert!(
        v["viewer"]["status"].is_null(),
        "the viewer's command was answered: {v}"
    );
    assert!(
        v["viewer"]["set"].is_null(),
        "the viewer's command was answered: {v}"
    );
    assert!(v["viewer"]["telemetry"].as_u64() > Some(0), "{v}");
    // Stop the run as an operator would; the launcher stops every process it started.
    signal(&procs, "swarm-launch", "-TERM");
    assert!(
        procs
            .wait("swarm-launch", Duration::from_secs(30))
            .is_some(),
        "swarm-launch did not stop on SIGTERM"
    );
}
