//! What every command that starts processes of a run settles first: the scenario (with
//! its overrides), the run directory and its `logs/`, the run name, the binaries, and
//! the arguments every process of the run shares. `run`, `world` and `robots` start
//! from the same [`Setup`], so the processes of one run agree wherever they are started.
//! `run` and `robots` start their robots through the same [`Pacer`].

use std::net::{TcpStream, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use fluidswarm_procs::private;
use fluidswarm_protocol::Keys;
use fluidswarm_scenario::{DeploymentMode, Scenario, MAX_BUS_ROBOTS, MAX_ROBOTS};

use crate::supervisor::Children;

/// A run about to be started on this host.
#[derive(Debug, Clone)]
pub struct Setup {
    pub scenario: Scenario,
    /// The scenario file as given: every process reads its own copy.
    pub scenario_path: PathBuf,
    /// `--set` overrides (with `--seed` last), handed on to every process.
    pub sets: Vec<String>,
    pub dir: PathBuf,
    pub logs: PathBuf,
    pub run: String,
}

impl Setup {
    /// Load and check the scenario; the run directory is `out` or
    /// `runs/<scenario name>-<unix time>`, the run name `run`, else `fallback_run`
    /// (e.g. an access directory's), else one derived from the directory.
    pub fn new(
        scenario_path: &Path,
        sets: Vec<String>,
        out: Option<PathBuf>,
        run: Option<String>,
        fallback_run: Option<String>,
    ) -> anyhow::Result<Setup> {
        let scenario = crate::check(scenario_path, &sets)?;
        let dir = out.unwrap_or_else(|| default_out(&scenario));
        let run = run.or(fallback_run).unwrap_or_else(|| run_name_for(&dir));
        Keys::new(&run).map_err(|e| anyhow!("--run {run}: {e}"))?;
        let logs = dir.join("logs");
        Ok(Setup {
            scenario,
            scenario_path: scenario_path.to_path_buf(),
            sets,
            dir,
            logs,
            run,
        })
    }

    /// Refuse to start this run's robots on the bus if it has more than
    /// [`MAX_BUS_ROBOTS`]: each is a robot-node OS process. A scenario may hold more
    /// ([`MAX_ROBOTS`]) for the in-process oracle, which the error names.
    pub fn check_bus_size(&self) -> anyhow::Result<()> {
        let s = &self.scenario;
        let adaptive = s.ccl.deployment.mode == DeploymentMode::Adaptive;
        let injected = if adaptive { s.ccl.deployment.budget } else { 0 };
        let robots = u64::from(s.robots.count) + u64::from(injected);
        if robots > u64::from(MAX_BUS_ROBOTS) {
            let what = if adaptive {
                format!(
                    "robots.count {} + ccl.deployment.budget {injected}",
                    s.robots.count
                )
            } else {
                format!("robots.count {}", s.robots.count)
            };
            bail!(
                "{what}: a run on the bus starts one robot-node process per robot, at most \
                 {MAX_BUS_ROBOTS} (MAX_BUS_ROBOTS); run it in one process with --in-process \
                 (up to {MAX_ROBOTS} robots)"
            );
        }
        Ok(())
    }

    /// Create the run directory 0700, or take up an existing one only if it is this
    /// user's and private ([`fluidswarm_procs::private::dir`]: a directory someone else
    /// can write to, or a link, is refused with its path and what is wrong).
    pub fn create_dir(&self) -> anyhow::Result<()> {
        private::dir(&self.dir).context("the run directory")
    }

    /// Create `logs/` (and the run directory), owner-only like every file in it
    /// (fluidswarm_bus::open_log).
    pub fn create_logs(&self) -> anyhow::Result<()> {
        self.create_dir()?;
        private::dir(&self.logs)?;
        Ok(())
    }

    /// `--scenario`, every `--set`, `--run`, then `extra`: what every process takes.
    pub fn common(&self, extra: &[String]) -> Vec<String> {
        let mut v = vec![
            "--scenario".to_string(),
            self.scenario_path.display().to_string(),
        ];
        for s in &self.sets {
            v.push("--set".into());
            v.push(s.clone());
        }
        v.extend(["--run".to_string(), self.run.clone()]);
        v.extend_from_slice(extra);
        v
    }

    /// robot-node `id`'s arguments: the common ones, its id, where it connects, its log.
    pub fn robot_args(&self, id: u32, connect: &[String]) -> Vec<String> {
        let mut extra = vec!["--id".to_string(), id.to_string()];
        for c in connect {
            extra.extend(["--connect".to_string(), c.clone()]);
        }
        extra.extend([
            "--log-file".to_string(),
            self.robot_log(id).display().to_string(),
            // A robot keeps trying to reach its hub as long as the world waits for it.
            "--start-budget-s".to_string(),
            self.scenario
                .join_timeout_s
                .min(fluidswarm_bus::MAX_START_BUDGET_S)
                .to_string(),
        ]);
        self.common(&extra)
    }

    pub fn robot_log(&self, id: u32) -> PathBuf {
        self.logs.join(format!("robot-{id}.log"))
    }
}

/// Starts robots in the order given, at most a window of them started and not yet in:
/// a hub busy with a thousand handshakes at once admits fewer of them in time than one
/// handed them a window at a time (docs/performance.md, start under load). What counts
/// as in is the caller's: `run` reads world-sim's joins ([`world_joined`]), `robots` on
/// another host its robots' own word that they joined (robot-node `--ready-file`).
#[derive(Debug, Clone)]
pub(crate) struct Pacer {
    ids: Vec<u32>,
    /// How many of `ids` are started.
    next: usize,
    window: u32,
}

impl Pacer {
    /// `ids` in the order to start them, at most `window` (at least 1) in flight.
    pub(crate) fn new(ids: Vec<u32>, window: u32) -> Pacer {
        Pacer {
            ids,
            next: 0,
            window: window.max(1),
        }
    }

    /// The robots to start now, when `joined` of those started so far are in.
    pub(crate) fn due(&mut self, joined: u32) -> &[u32] {
        let from = self.next;
        let in_flight = (from as u64).saturating_sub(u64::from(joined));
        let room = u64::from(self.window).saturating_sub(in_flight) as usize;
        self.next = from.saturating_add(room).min(self.ids.len());
        &self.ids[from..self.next]
    }

    /// Every robot is started.
    pub(crate) fn done(&self) -> bool {
        self.next >= self.ids.len()
    }

    /// The robots not started yet.
    pub(crate) fn rest(&self) -> &[u32] {
        &self.ids[self.next..]
    }
}

/// world-sim's `join.json` is one short line; more is not read.
const JOIN_FILE_MAX: u64 = 4096;

/// How many robots world-sim says have joined, from its `join.json` (0 until it says).
/// Read on the run's async loop, so only a regular file is read (a FIFO or a link there
/// counts as nothing: [`fluidswarm_procs::private::read_regular`]).
pub(crate) fn world_joined(join_file: &Path) -> u32 {
    let bytes = private::read_regular(join_file, JOIN_FILE_MAX).unwrap_or_default();
    serde_json::from_slice::<serde_json::Value>(&bytes)
        .ok()
        .and_then(|v| v.get("joined")?.as_u64())
        .map_or(0, |n| n.min(u64::from(u32::MAX)) as u32)
}

/// A run name from a directory name: the characters a key expression chunk allows.
pub(crate) fn run_name_for(dir: &Path) -> String {
    let raw = dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "run".into());
    let mut name: String = raw
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(64)
        .collect();
    if name.is_empty() {
        name.push_str("run");
    }
    name
}

fn default_out(scenario: &Scenario) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let name = if scenario.name.is_empty() {
        "run"
    } else {
        &scenario.name
    };
    PathBuf::from("runs").join(format!("{name}-{secs}"))
}

/// `host:port` of a `tcp/host:port` or `tls/host:port` endpoint (TLS runs over TCP, so
/// the same address tells when the hub listens).
pub fn tcp_addr(endpoint: &str) -> anyhow::Result<String> {
    let rest = endpoint
        .strip_prefix("tcp/")
        .or_else(|| endpoint.strip_prefix("tls/"))
        .ok_or_else(|| {
            anyhow!("endpoint {endpoint}: only tcp/<host>:<port> and tls/<host>:<port> endpoints are supported")
        })?;
    let addr = rest.split('#').next().unwrap_or(rest);
    Ok(addr.to_string())
}

/// `name` in `dir`, or next to this executable.
pub fn find_binary(dir: &Option<PathBuf>, name: &str) -> anyhow::Result<PathBuf> {
    let dir = match dir {
        Some(d) => d.clone(),
        None => std::env::current_exe()
            .context("locating swarm-launch")?
            .parent()
            .map(Path::to_path_buf)
            .ok_or_else(|| anyhow!("swarm-launch has no parent directory"))?,
    };
    let path = dir.join(name);
    if !path.is_file() {
        bail!(
            "{name} not found at {} (build the workspace with `cargo build`, or pass --bin-dir)",
            path.display()
        );
    }
    Ok(path)
}

/// A command line's scenario overrides: its `--set`s, then `--seed` (last, so it wins).
pub fn overrides(set: &[String], seed: Option<u64>) -> Vec<String> {
    let mut sets = set.to_vec();
    if let Some(seed) = seed {
        sets.push(format!("seed={seed}"));
    }
    sets
}

/// The last `n` lines of a file, for error messages.
pub fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// Whether something listens on `addr`: a TCP connection to it succeeds, and not to
/// itself. With nobody listening on a loopback port of the ephemeral range, Linux may
/// pick that same port as the connection's source and connect the socket to itself
/// (TCP simultaneous open): that is no listener, and robots started on it are refused.
pub fn accepting(addr: &str) -> bool {
    addr.to_socket_addrs()
        .ok()
        .and_then(|mut a| a.next())
        .and_then(|a| TcpStream::connect_timeout(&a, Duration::from_millis(200)).ok())
        .is_some_and(|s| s.local_addr().ok() != s.peer_addr().ok())
}

/// Wait until something accepts connections on `addr`: the hub child `index` (failing
/// early if it exits, with its log's tail), or a router elsewhere (`index` None).
pub async fn wait_for_port(
    addr: &str,
    children: &mut Children,
    index: Option<usize>,
    log: &Path,
    within: Duration,
) -> anyhow::Result<()> {
    let deadline = Instant::now() + within;
    loop {
        if accepting(addr) {
            return Ok(());
        }
        if let Some(i) = index {
            if let Some(status) = children.procs[i].poll() {
                bail!(
                    "{} exited ({status}) before listening on {addr}; last lines of its log:\n{}",
                    children.procs[i].name,
                    tail(log, 15)
                );
            }
        }
        if Instant::now() >= deadline {
            bail!("nothing accepts connections on {addr} after {within:?}");
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pacer_keeps_at_most_a_window_in_flight_and_starts_every_robot() {
        let mut p = Pacer::new(vec![3, 4, 5, 9, 12, 13, 20], 3);
        // Nothing in yet: one window.
        assert_eq!(p.due(0), [3, 4, 5]);
        assert_eq!(p.due(0), [] as [u32; 0]);
        assert!(!p.done());
        // Two in, one in flight: two more.
        assert_eq!(p.due(2), [9, 12]);
        assert_eq!(p.due(2), [] as [u32; 0]);
        // A count that goes back (a torn file read as nothing) starts no robot more.
        assert_eq!(p.due(0), [] as [u32; 0]);
        assert_eq!(p.rest(), [13, 20]);
        assert_eq!(p.due(5), [13, 20]);
        assert!(p.done());
        assert_eq!(p.due(7), [] as [u32; 0]);
        // A window of 0 is one.
        assert_eq!(Pacer::new(vec![1, 2], 0).due(0), [1]);
    }

    /// The setup of a scenario of `count` robots on a 0.4 m block, with `extra` TOML.
    fn setup_of(dir: &Path, count: u32, extra: &str) -> Setup {
        let path = dir.join(format!("n{count}.toml"));
        let text = format!(
            "duration = 1\n[world]\nbounds = [0, 0, 100, 100]\n[robots]\ncount = {count}\n\
             placement = {{ kind = \"block\", center = [50.0, 50.0], spacing = 0.4 }}\n{extra}"
        );
        std::fs::write(&path, text).expect("scenario");
        Setup::new(&path, vec![], Some(dir.join("run")), Some("t".into()), None).expect("setup")
    }

    #[test]
    fn a_bus_run_over_the_bus_cap_is_refused_naming_the_cap_and_in_process() {
        let tmp = tempfile::tempdir().expect("tmp");
        // One robot over: the scenario loads (the oracle could run it), the bus refuses.
        let over = setup_of(tmp.path(), MAX_BUS_ROBOTS + 1, "");
        let e = over
            .check_bus_size()
            .expect_err("over the bus cap")
            .to_string();
        assert!(
            e.contains("robots.count 10001")
                && e.contains("at most 10000 (MAX_BUS_ROBOTS)")
                && e.contains("--in-process"),
            "{e}"
        );
        // Positive control: at the cap, the same scenario starts on the bus.
        setup_of(tmp.path(), MAX_BUS_ROBOTS, "")
            .check_bus_size()
            .expect("at the bus cap");
        // Adaptive deployment starts a process for every injected node too.
        let adaptive =
            "[ccl.deployment]\nmode = \"adaptive\"\nentrances = [[10.0, 10.0]]\nbudget = 2\n";
        let e = setup_of(tmp.path(), MAX_BUS_ROBOTS - 1, adaptive)
            .check_bus_size()
            .expect_err("count + budget over the cap")
            .to_string();
        assert!(e.contains("ccl.deployment.budget 2"), "{e}");
        setup_of(tmp.path(), MAX_BUS_ROBOTS - 2, adaptive)
            .check_bus_size()
            .expect("count + budget at the cap");
    }

    #[test]
    fn world_joins_are_read_from_a_regular_join_file_only() {
        let dir = std::env::temp_dir().join(format!("fluidswarm-joined-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let join_file = dir.join(world_sim::JOIN_FILE);
        // No file yet, a torn one, another's: nothing joined.
        assert_eq!(world_joined(&join_file), 0);
        std::fs::write(&join_file, "{\"joi").expect("write");
        assert_eq!(world_joined(&join_file), 0);
        std::fs::remove_file(&join_file).expect("rm");
        let made = std::process::Command::new("mkfifo")
            .arg(&join_file)
            .status()
            .expect("mkfifo");
        assert!(made.success(), "mkfifo {}", join_file.display());
        // A FIFO is no count, and reading it does not hang (no writer ever opens it).
        let (tx, rx) = std::sync::mpsc::channel();
        let file = join_file.clone();
        std::thread::spawn(move || {
            let _ = tx.send(world_joined(&file));
        });
        let joined = rx
            .recv_timeout(Duration::from_secs(5))
            .expect("read within 5 s");
        assert_eq!(joined, 0);
        // Control: the same path as world-sim writes it is read.
        std::fs::remove_file(&join_file).expect("rm fifo");
        private::replace(&join_file, r#"{"joined":3,"expect":10}"#).expect("write");
        assert_eq!(world_joined(&join_file), 3);
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
