//! Harness for the end-to-end tests in `tests/tests/`: builds the binaries, picks free
//! loopback ports and unique run names, starts real processes and kills every one of
//! them when the test ends — also when it fails. Every wait for a child is bounded: a
//! hung process fails the test with the tail of its output instead of hanging CI.

use std::collections::BTreeMap;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

/// Longest a `swarm-launch run` (or another short-lived command of a test) may take.
pub const RUN_TIMEOUT: Duration = Duration::from_secs(15 * 60);
/// Longest a one-shot client command (`ccl-operator send`, `swarm-launch check`) may take.
pub const COMMAND_TIMEOUT: Duration = Duration::from_secs(60);
/// Longest the binaries' build may take.
const BUILD_TIMEOUT: Duration = Duration::from_secs(60 * 60);

/// The last `n` lines of `text`.
pub fn tail(text: &str, n: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// Run `cmd` to the end within `timeout` and return what it wrote. A command that is
/// still running then is SIGKILLed and fails the test with the tail of its output.
/// (Output goes through files, so a chatty child never blocks on a full pipe.)
pub fn output_within(cmd: &mut Command, timeout: Duration) -> Output {
    static N: AtomicUsize = AtomicUsize::new(0);
    let base = std::env::temp_dir().join(format!(
        "fluidswarm-cmd-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let (out_path, err_path) = (base.with_extension("out"), base.with_extension("err"));
    let out = std::fs::File::create(&out_path).expect("stdout file");
    let err = std::fs::File::create(&err_path).expect("stderr file");
    let mut child = cmd
        .stdout(out)
        .stderr(err)
        .spawn()
        .unwrap_or_else(|e| panic!("starting {cmd:?}: {e}"));
    let deadline = Instant::now() + timeout;
    let status = loop {
        match child.try_wait() {
            Ok(Some(s)) => break s,
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(20)),
            Ok(None) => {
                let _ = child.kill();
                let _ = child.wait();
                let text = |p: &Path| {
                    String::from_utf8_lossy(&std::fs::read(p).unwrap_or_default()).into_owned()
                };
                panic!(
                    "{cmd:?} still running after {timeout:?}: killed\n--- stdout (tail)\n{}\n--- stderr (tail)\n{}",
                    tail(&text(&out_path), 30),
                    tail(&text(&err_path), 30)
                );
            }
            Err(e) => panic!("waiting for {cmd:?}: {e}"),
        }
    };
    let output = Output {
        status,
        stdout: std::fs::read(&out_path).unwrap_or_default(),
        stderr: std::fs::read(&err_path).unwrap_or_default(),
    };
    let _ = std::fs::remove_file(&out_path);
    let _ = std::fs::remove_file(&err_path);
    output
}

/// The command that installs every outside tool the tests need, then runs them.
pub const SETUP: &str = "tests/setup";

/// Fail unless an outside tool a test needs is here (`present`): a client nobody here
/// wrote. No test skips for want of one: the failure names `what` is missing,
/// `install`, the command that installs it, and [`SETUP`], which installs them all.
pub fn require_tool(present: bool, what: &str, install: &str) {
    assert!(
        present,
        "{what} is missing: {install} installs it, {SETUP} installs every tool the tests \
         need and runs them"
    );
}

/// Whether `python3` can import `module`.
pub fn python_has(module: &str) -> bool {
    Command::new("python3")
        .args(["-c", &format!("import {module}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

/// The workspace root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ lives in the workspace")
        .to_path_buf()
}

/// Directory holding the workspace binaries of this build profile, built once per test
/// binary (`cargo test` builds only the binaries of the package under test).
pub fn bin_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let exe = std::env::current_exe().expect("test executable path");
        // target/<profile>/deps/<test> → target/<profile>
        let dir = exe
            .parent()
            .and_then(Path::parent)
            .expect("test executable in target/<profile>/deps")
            .to_path_buf();
        let profile = dir.file_name().and_then(|s| s.to_str()).unwrap_or("debug");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.current_dir(workspace()).args([
            "build",
            "--quiet",
            "-p",
            "world-sim",
            "-p",
            "robot-node",
            "-p",
            "swarm-launch",
            "-p",
            "ccl-operator",
        ]);
        if profile == "release" {
            cmd.arg("--release");
        }
        let o = output_within(&mut cmd, BUILD_TIMEOUT);
        assert!(
            o.status.success(),
            "building the binaries failed: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        dir
    })
}

pub fn bin(name: &str) -> PathBuf {
    bin_dir().join(name)
}

/// A free loopback TCP port (bound, then released for the process under test).
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free loopback port")
}

/// End-to-end tests run one at a time: each starts ~20 processes on a 2-core machine.
pub fn serial() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// A fresh, empty scratch directory under target/.
pub fn scratch(name: &str) -> PathBuf {
    let dir = workspace()
        .join("target")
        .join("e2e")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("creating scratch dir");
    dir
}

/// Children that are SIGKILLed and reaped when this is dropped.
#[derive(Debug, Default)]
pub struct Procs {
    pub children: BTreeMap<String, Child>,
}

impl Procs {
    pub fn spawn(&mut self, name: &str, program: &Path, args: &[String], log: &Path) {
        let out = std::fs::File::create(log).expect("log file");
        let err = out.try_clone().expect("log file");
        let child = Command::new(program)
            .args(args)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name}: {e}"));
        self.children.insert(name.to_string(), child);
    }

    pub fn pid(&self, name: &str) -> u32 {
        self.children[name].id()
    }

    /// SIGKILL one child now.
    pub fn kill(&mut self, name: &str) {
        if let Some(c) = self.children.get_mut(name) {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Wait for a child to exit; None on timeout.
    pub fn wait(&mut self, name: &str, timeout: Duration) -> Option<std::process::ExitStatus> {
        let deadline = Instant::now() + timeout;
        let c = self.children.get_mut(name)?;
        loop {
            if let Ok(Some(s)) = c.try_wait() {
                return Some(s);
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Wait (at most 20 s) until the child `name`, a world-sim logging to `log`, listens
    /// on loopback `port` and has said so ("waiting for robots", logged once its session
    /// is open): nodes connect as zenoh clients and fail fast if nobody listens yet, and
    /// CI saw a port accept a probe before world-sim was up. A child that exits first
    /// fails the test with its log.
    pub fn await_listening(&mut self, name: &str, port: u16, log: &Path) {
        let deadline = Instant::now() + Duration::from_secs(20);
        let up = || {
            std::fs::read_to_string(log).is_ok_and(|t| t.contains("waiting for robots"))
                && listening(port)
        };
        while !up() {
            assert!(Instant::now() < deadline, "{name} never listened");
            assert!(
                self.running().contains(&name.to_string()),
                "{name} exited early: {}",
                std::fs::read_to_string(log).unwrap_or_default()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Children that have not exited.
    pub fn running(&mut self) -> Vec<String> {
        self.children
            .iter_mut()
            .filter_map(|(n, c)| matches!(c.try_wait(), Ok(None)).then(|| n.clone()))
            .collect()
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        for c in self.children.values_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Whether something listens on loopback `port`. A connection to itself does not count:
/// with nobody listening on a port of the ephemeral range, Linux may pick that port as
/// the source and connect the socket to itself (TCP simultaneous open).
pub fn listening(port: u16) -> bool {
    std::net::TcpStream::connect(("127.0.0.1", port))
        .is_ok_and(|s| s.local_addr().ok() != s.peer_addr().ok())
}

/// A zenoh client of the hub at `endpoint`, without credentials and with scouting off:
/// how a test speaks to a run as a session of its own.
pub fn client_config(endpoint: &str) -> zenoh::Config {
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", "\"client\"").expect("mode");
    config
        .insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .expect("connect");
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .expect("scouting");
    config
}

/// Pids of processes whose command line contains `needle` (from /proc), excluding us.
pub fn pids_with(needle: &str) -> Vec<u32> {
    let me = std::process::id();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|&pid| pid != me)
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .map(|b| {
                    String::from_utf8_lossy(&b)
                        .replace('\0', " ")
                        .contains(needle)
                })
                .unwrap_or(false)
        })
        .collect()
}

/// One parsed CSV file: header names and rows of numbers.
#[derive(Debug)]
pub struct Csv {
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Csv {
    pub fn read(path: &Path) -> Csv {
        let text = std::fs::read_to_string(path)
            .unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
        let mut lines = text.lines();
        let header = lines
            .next()
            .unwrap_or_default()
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .map(|l| {
                l.split(',')
                    .map(|c| c.parse().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        Csv { header, rows }
    }

    pub fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.header))
    }

    pub fn column(&self, name: &str) -> Vec<f64> {
        let i = self.col(name);
        self.rows.iter().map(|r| r[i]).collect()
    }
}

pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

/// The end-to-end test world (tests/scenarios/corridor.toml).
pub fn corridor() -> PathBuf {
    workspace().join("tests/scenarios/corridor.toml")
}

/// What every test's world-sim is told: the scenario, the run directory `dir/run`, the
/// run name and the endpoint it listens on.
pub fn world_args(scenario: &Path, dir: &Path, run: &str, endpoint: &str) -> Vec<String> {
    vec![
        "--scenario".to_string(),
        scenario.display().to_string(),
        "--out".into(),
        dir.join("run").display().to_string(),
        "--run".into(),
        run.to_owned(),
        "--listen".into(),
        endpoint.to_owned(),
    ]
}

/// Start world-sim with `args`, logging to `dir/world-sim.log`, and wait until it
/// listens on loopback `port`.
pub fn spawn_world(procs: &mut Procs, dir: &Path, port: u16, args: &[String]) {
    let log = dir.join("world-sim.log");
    procs.spawn("world-sim", &bin("world-sim"), args, &log);
    procs.await_listening("world-sim", port, &log);
}

/// Start world-sim and `n` robot nodes of `scenario` on a fresh port and run name;
/// returns the processes, the run name and the endpoint.
pub fn start_swarm(scenario: &Path, dir: &Path, n: u32, extra: &[&str]) -> (Procs, String, String) {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run = dir
        .file_name()
        .and_then(|s| s.to_str())
        .expect("scratch dir name")
        .replace('.', "_");
    let mut sets = Vec::new();
    for s in extra {
        sets.push("--set".to_string());
        sets.push(s.to_string());
    }
    let mut procs = Procs::default();
    let mut args = world_args(scenario, dir, &run, &endpoint);
    args.extend(sets.iter().cloned());
    spawn_world(&mut procs, dir, port, &args);
    for id in 0..n {
        let mut args = vec![
            "--id".to_string(),
            id.to_string(),
            "--scenario".into(),
            scenario.display().to_string(),
            "--run".into(),
            run.clone(),
            "--connect".into(),
            endpoint.clone(),
        ];
        args.extend(sets.iter().cloned());
        procs.spawn(
            &format!("robot-{id}"),
            &bin("robot-node"),
            &args,
            &dir.join(format!("robot-{id}.log")),
        );
    }
    (procs, run, endpoint)
}

/// A ROS 2 swarm under way: its processes, run name, endpoint and access directory.
#[derive(Debug)]
pub struct Ros2Swarm {
    pub procs: Procs,
    pub run: String,
    pub endpoint: String,
    pub access: PathBuf,
}

/// world-sim `--ros2` and one field-mode robot-node per body (`/robot_<id>`) of
/// `scenario` with `sets` on a fresh port, each with its own credentials (`swarm-launch
/// access init --ros2-namespace`: a robot is granted its own base's ROS 2 keys only, and
/// the spare ids of the budget get credentials too); world-sim's and every robot-node's
/// extra flags. Returns once world-sim listens.
pub fn start_ros2_swarm(
    scenario: &Path,
    dir: &Path,
    robots: u32,
    sets: &[&str],
    world_flags: &[&str],
    node_flags: &[&str],
) -> Ros2Swarm {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run = format!("ros2world{}", std::process::id());
    let sets: Vec<String> = sets
        .iter()
        .flat_map(|s| ["--set".to_string(), s.to_string()])
        .collect();
    let access = dir.join("access");
    let init = output_within(
        Command::new(bin("swarm-launch"))
            .args(["access", "init"])
            .arg(scenario)
            .args(["--run", &run, "--listen", &endpoint, "--out"])
            .arg(&access)
            .args(["--ros2-namespace", "/robot_{id}"])
            .args(&sets),
        Duration::from_secs(60),
    );
    assert!(
        init.status.success(),
        "access init: {}",
        String::from_utf8_lossy(&init.stderr)
    );
    let mut procs = Procs::default();
    let mut world = world_args(scenario, dir, &run, &endpoint);
    world.extend([
        "--ros2".to_string(),
        "--zenoh-config".into(),
        access.join("hub.json5").display().to_string(),
    ]);
    world.extend(world_flags.iter().map(|f| f.to_string()));
    world.extend(sets.iter().cloned());
    spawn_world(&mut procs, dir, port, &world);
    for id in 0..robots {
        let mut args = vec![
            "--id".to_string(),
            id.to_string(),
            "--ros2".into(),
            "--namespace".into(),
            format!("/robot_{id}"),
            "--scenario".into(),
            scenario.display().to_string(),
            "--run".into(),
            run.clone(),
            "--connect".into(),
            endpoint.clone(),
            "--zenoh-config".into(),
            access
                .join(format!("robots/robot-{id}.json5"))
                .display()
                .to_string(),
        ];
        args.extend(sets.iter().cloned());
        args.extend(node_flags.iter().map(|f| f.to_string()));
        procs.spawn(
            &format!("robot-{id}"),
            &bin("robot-node"),
            &args,
            &dir.join(format!("robot-{id}.log")),
        );
    }
    Ros2Swarm {
        procs,
        run,
        endpoint,
        access,
    }
}

/// A `swarm-launch run` of `scenario` with `sets` under way: it listens on a fresh
/// loopback port with run name `run` and its access control, logs to `dir/launch.log`,
/// and has written `out/access/` and its first metrics rows. Returns the processes and the
/// endpoint.
pub fn launch_under_way(
    scenario: &Path,
    dir: &Path,
    out: &Path,
    run: &str,
    sets: &[&str],
) -> (Procs, String) {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let args = launch_args(
        scenario,
        out,
        &["--no-report", "--listen", &endpoint, "--run", run],
        sets,
    );
    let mut procs = Procs::default();
    procs.spawn(
        "swarm-launch",
        &bin("swarm-launch"),
        &args,
        &dir.join("launch.log"),
    );
    let console = out.join("access/console.json5");
    // A header and three samples.
    let under_way =
        || std::fs::read_to_string(out.join("metrics.csv")).is_ok_and(|s| s.lines().count() > 3);
    let deadline = Instant::now() + Duration::from_secs(60);
    while !console.is_file() || !under_way() {
        assert!(Instant::now() < deadline, "the run never got under way");
        std::thread::sleep(Duration::from_millis(100));
    }
    (procs, endpoint)
}

/// Coverage [m²] of the first row at or after `t` [s] of `dir/run/metrics.csv`.
pub fn coverage_at(dir: &Path, t: f64) -> f64 {
    let m = Csv::read(&dir.join("run/metrics.csv"));
    let (ts, c) = (m.column("t"), m.column("coverage_m2"));
    let i = ts
        .iter()
        .position(|&x| x >= t - 1e-9)
        .unwrap_or_else(|| panic!("no metrics row at {t} s in {}", dir.display()));
    c[i]
}

/// Robot 0's distance [m] from the centroid of robots 1..`robots` at the last row of
/// `dir/run/poses.csv` (other ids, such as a rogue's, are left out).
pub fn robot0_apart(dir: &Path, robots: u32) -> f64 {
    let p = Csv::read(&dir.join("run/poses.csv"));
    let (t, id, x, y) = (p.column("t"), p.column("id"), p.column("x"), p.column("y"));
    let end = t.iter().copied().fold(f64::MIN, f64::max);
    let at_end = |i: &usize| t[*i] == end && id[*i] < f64::from(robots);
    let rows: Vec<usize> = (0..t.len()).filter(at_end).collect();
    assert_eq!(rows.len(), robots as usize, "robots at t = {end}");
    let i0 = *rows.iter().find(|&&i| id[i] == 0.0).expect("robot 0");
    let others: Vec<usize> = rows.into_iter().filter(|&i| id[i] != 0.0).collect();
    let n = others.len() as f64;
    let cx = others.iter().map(|&i| x[i]).sum::<f64>() / n;
    let cy = others.iter().map(|&i| y[i]).sum::<f64>() / n;
    (x[i0] - cx).hypot(y[i0] - cy)
}

/// Wait for world-sim to finish and every node to leave on world/end.
pub fn finish(procs: &mut Procs, dir: &Path) {
    let status = procs.wait("world-sim", Duration::from_secs(240));
    let log = std::fs::read_to_string(dir.join("world-sim.log")).unwrap_or_default();
    assert!(
        status.is_some_and(|s| s.success()),
        "world-sim: {status:?} (None: still running after 240 s)\n{}",
        tail(&log, 60)
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    while !procs.running().is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        procs.running().is_empty(),
        "nodes still running after world/end: {:?}",
        procs.running()
    );
}

/// Send `sig` (e.g. "-STOP") to the child `name` with kill(1).
pub fn signal(procs: &Procs, name: &str, sig: &str) {
    let status = Command::new("kill")
        .args([sig, &procs.pid(name).to_string()])
        .status()
        .expect("kill");
    assert!(status.success());
}

/// Sim time of the last metrics sample written so far (0 before the first).
pub fn sim_time(metrics: &Path) -> f64 {
    std::fs::read_to_string(metrics)
        .ok()
        .and_then(|s| s.lines().last()?.split(',').next()?.parse::<f64>().ok())
        .unwrap_or(0.0)
}

/// The arguments of `swarm-launch run SCENARIO --quiet --out OUT` plus `flags` and
/// `--set`s, for tests that start the launcher themselves.
pub fn launch_args(scenario: &Path, out: &Path, flags: &[&str], sets: &[&str]) -> Vec<String> {
    let mut args = vec![
        "run".to_string(),
        scenario.display().to_string(),
        "--quiet".into(),
        "--out".into(),
        out.display().to_string(),
    ];
    args.extend(flags.iter().map(|f| f.to_string()));
    for s in sets {
        args.extend(["--set".to_string(), s.to_string()]);
    }
    args
}

/// `swarm-launch run SCENARIO --quiet --out OUT` plus `flags` and `--set`s; its output.
fn launch_run(
    scenario: &Path,
    out: &Path,
    flags: &[String],
    sets: &[&str],
) -> std::process::Output {
    let flags: Vec<&str> = flags.iter().map(String::as_str).collect();
    let args = launch_args(scenario, out, &flags, sets);
    output_within(
        Command::new(bin("swarm-launch"))
            .args(&args)
            .stdin(Stdio::null()),
        RUN_TIMEOUT,
    )
}

/// Run `scenario` with `sets` through `swarm-launch run --in-process` into `out` (the
/// oracle a bus run is compared with) and wait for it.
pub fn run_oracle(scenario: &Path, out: &Path, sets: &[&str]) {
    let o = launch_run(scenario, out, &["--in-process".into()], sets);
    assert!(
        o.status.success(),
        "the in-process oracle failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// `swarm-launch run` of `scenario` on the bus (world-sim, ccl-operator, one robot-node
/// per robot) on a free port into `out`, without the report; panics with its stderr if
/// it fails.
pub fn bus_run(scenario: &Path, out: &Path, sets: &[&str]) {
    bus_run_with(scenario, out, &[], sets)
}

/// [`bus_run`] with more of the launcher's flags (e.g. `--regions 2`).
pub fn bus_run_with(scenario: &Path, out: &Path, extra: &[&str], sets: &[&str]) {
    let mut flags = vec![
        "--no-report".to_string(),
        "--listen".into(),
        format!("tcp/127.0.0.1:{}", free_port()),
    ];
    flags.extend(extra.iter().map(|f| f.to_string()));
    let o = launch_run(scenario, out, &flags, sets);
    assert!(
        o.status.success(),
        "bus run of {} failed: {}",
        scenario.display(),
        String::from_utf8_lossy(&o.stderr)
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_tool_fails_naming_how_to_get_it_and_a_present_one_passes() {
        require_tool(true, "a tool", "get it");
        let e = std::panic::catch_unwind(|| require_tool(false, "node", "apt-get install nodejs"))
            .expect_err("a missing tool fails the test");
        let msg = e.downcast_ref::<String>().cloned().unwrap_or_default();
        assert!(
            msg.contains("node is missing")
                && msg.contains("apt-get install nodejs")
                && msg.contains(SETUP),
            "{msg}"
        );
    }
}
