//! # swarm-launch — start, watch and record whole swarms
//!
//! - `swarm-launch run SCENARIO` starts world-sim and one robot-node process per robot on
//!   a loopback zenoh endpoint, shows progress, stops every process it started and leaves
//!   the run directory (`metrics.csv`, `poses.csv`, `summary.json`, `scenario.toml`,
//!   `logs/`).
//! - `swarm-launch run --in-process SCENARIO` runs the same world model and robot logic in
//!   one process without the bus: the test oracle ([`inprocess`]).
//! - `swarm-launch check SCENARIO` only validates.
//! - `swarm-launch experiments [--docs docs/experiments.md]` re-runs every thesis
//!   experiment and checks it ([`experiments`]).
//! - Every bus run also starts `ccl-operator serve` (after world-sim listens, before the
//!   robots): the CCL, its command API and adaptive deployment.
//!
//! [`supervisor`] owns the child processes: none outlives the launcher.

pub mod access;
pub mod bench;
pub mod experiments;
pub mod faults;
pub mod inprocess;
pub mod report;
pub mod soak;
pub mod supervisor;
pub mod terrain_gen;

use std::net::{TcpStream, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use fluidswarm_bus::Shutdown;
use fluidswarm_protocol::Keys;
use fluidswarm_scenario::{Scenario, Service};
use fluidswarm_world::Sim;
use supervisor::{spawn, Children};
use world_sim::Summary;

/// Where world-sim listens unless `--listen` says otherwise.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

#[derive(Debug, clap::Parser)]
#[command(
    name = "swarm-launch",
    about = "Start, watch and record fluidswarm runs"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Run a scenario: world-sim plus one robot-node process per robot.
    Run(RunArgs),
    /// Draw the PNG plots of a run directory into DIR/report/.
    Report {
        /// Run directory (holds metrics.csv, poses.csv, scenario.toml).
        dir: PathBuf,
        /// Also draw swarm snapshots at these sim times [s] (comma-separated).
        #[arg(long, value_delimiter = ',', value_name = "T,...")]
        at: Vec<f64>,
    },
    /// Overlay one metric of several runs in one PNG.
    Compare {
        /// Run directories.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// A metrics.csv column (coverage_m2, mean_speed, mean_density, mean_separation,
        /// separation_std, mean_neighbor_distance, neighbor_distance_std, nearest_spacing,
        /// nearest_spacing_std, robots, …) or node_density.
        #[arg(long, default_value = "coverage_m2")]
        metric: String,
        /// Output PNG.
        #[arg(long, value_name = "FILE", default_value = "compare.png")]
        out: PathBuf,
    },
    /// Generate one of the deterministic terrain height maps (launch/scenarios/terrain/).
    Terrain {
        kind: terrain_gen::TerrainKind,
        /// Output image (.png or .bmp).
        out: PathBuf,
    },
    /// Re-run every thesis experiment in-process, check it against its band, and
    /// optionally rewrite docs/experiments.md's results table and figures.
    Experiments(experiments::ExperimentsArgs),
    /// Measure how many robot processes this machine carries (docs/performance.md).
    Bench(bench::BenchArgs),
    /// A long realtime run under a seeded random fault schedule, with a report.
    Soak(soak::SoakArgs),
    /// One echo client of `bench` (started by it).
    #[command(hide = true)]
    EchoClient(bench::EchoClientArgs),
    /// Credentials and access control for runs started by hand or over several hosts.
    #[command(subcommand)]
    Access(access::AccessCommand),
    /// Validate a scenario (schema, ranges, terrain image) without starting anything.
    Check {
        scenario: PathBuf,
        /// Override a scenario value, `KEY=VALUE` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
}

#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    /// Run directory (default: runs/<scenario name>-<unix time>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Override a scenario value, `KEY=VALUE` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Seed for every random draw (overrides the scenario's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// zenoh endpoint world-sim listens on; robots connect to it.
    #[arg(long, value_name = "ENDPOINT", default_value = DEFAULT_LISTEN)]
    pub listen: String,
    /// Run name: the key prefix `fluidswarm/<run>/` (default: derived from the run directory).
    #[arg(long)]
    pub run: Option<String>,
    /// No progress output (for scripts).
    #[arg(long)]
    pub quiet: bool,
    /// Run world model and robot logic in this process, without the bus (the test oracle).
    #[arg(long)]
    pub in_process: bool,
    /// Directory holding the world-sim and robot-node binaries (default: next to this one).
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
    /// Do not draw the report (PNGs in DIR/report/) at the end of the run.
    #[arg(long)]
    pub no_report: bool,
    /// Snapshot times [s] for the report, besides the end (comma-separated).
    #[arg(long, value_delimiter = ',', value_name = "T,...")]
    pub at: Vec<f64>,
    #[command(flatten)]
    pub access: access::AccessArgs,
}

/// Draw the report of a finished run unless `--no-report`; a failure to draw is a
/// warning, the run itself stands.
fn end_report(args: &RunArgs, dir: &Path) {
    if args.no_report {
        return;
    }
    match report::report(dir, &args.at) {
        Ok(w) if !args.quiet => eprintln!(
            "report: {} plots in {}",
            w.files.len(),
            dir.join("report").display()
        ),
        Ok(_) => {}
        Err(e) => eprintln!("swarm-launch: warning: no report: {e:#}"),
    }
}

impl RunArgs {
    /// The scenario overrides, with `--seed` last so it wins.
    fn overrides(&self) -> Vec<String> {
        let mut sets = self.set.clone();
        if let Some(seed) = self.seed {
            sets.push(format!("seed={seed}"));
        }
        sets
    }
}

/// Load and fully validate a scenario, including that its world can be built.
pub fn check(scenario: &Path, set: &[String]) -> anyhow::Result<Scenario> {
    let s = Scenario::load(scenario, set).map_err(|e| anyhow!("{e}"))?;
    Sim::new(&s).map_err(|e| anyhow!("{}: {e}", scenario.display()))?;
    Ok(s)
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
fn tcp_addr(endpoint: &str) -> anyhow::Result<String> {
    let rest = endpoint
        .strip_prefix("tcp/")
        .or_else(|| endpoint.strip_prefix("tls/"))
        .ok_or_else(|| {
            anyhow!("--listen {endpoint}: only tcp/<host>:<port> and tls/<host>:<port> endpoints are supported")
        })?;
    let addr = rest.split('#').next().unwrap_or(rest);
    Ok(addr.to_string())
}

fn find_binary(dir: &Option<PathBuf>, name: &str) -> anyhow::Result<PathBuf> {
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

/// The last `n` lines of a file, for error messages.
fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// Sim time and robot count from the last row of `metrics.csv`.
fn progress(dir: &Path) -> Option<(f64, u32, f64)> {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).ok()?;
    let last = text.lines().last()?;
    let mut cols = last.split(',');
    let t = cols.next()?.parse().ok()?;
    let _tick = cols.next()?;
    let robots = cols.next()?.parse().ok()?;
    let coverage = cols.next()?.parse().ok()?;
    Some((t, robots, coverage))
}

/// Run a scenario as the command line says; returns the run's summary.
pub async fn run(args: RunArgs, shutdown: Shutdown) -> anyhow::Result<(PathBuf, Summary)> {
    let sets = args.overrides();
    let scenario = check(&args.scenario, &sets)?;
    let dir = args.out.clone().unwrap_or_else(|| default_out(&scenario));
    let run_name = match (&args.run, access::RunAccess::run_name_of(&args.access)?) {
        (Some(r), _) => r.clone(),
        (None, Some(r)) => r,
        (None, None) => run_name_for(&dir),
    };
    Keys::new(&run_name).map_err(|e| anyhow!("--run {run_name}: {e}"))?;

    if args.in_process {
        let summary = inprocess::run(&scenario, &run_name, &dir)?;
        end_report(&args, &dir);
        return Ok((dir, summary));
    }

    let world_bin = find_binary(&args.bin_dir, "world-sim")?;
    let node_bin = find_binary(&args.bin_dir, "robot-node")?;
    let ccl_bin = find_binary(&args.bin_dir, "ccl-operator")?;
    let addr = tcp_addr(&args.listen)?;
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let scenario_path = args.scenario.display().to_string();
    let common = |extra: &[String]| {
        let mut v = vec!["--scenario".to_string(), scenario_path.clone()];
        for s in &sets {
            v.push("--set".into());
            v.push(s.clone());
        }
        v.extend(["--run".to_string(), run_name.clone()]);
        v.extend_from_slice(extra);
        v
    };

    if accepting(&addr) {
        bail!(
            "something already listens on {addr} (another run?); pass --listen tcp/127.0.0.1:<free port>"
        );
    }
    let access =
        access::RunAccess::prepare(&args.access, &run_name, &args.listen, &scenario, &dir)?;
    let mut children = Children::default();
    let world_log = logs.join("world-sim.log");
    // The operator started below takes part in world-sim's lockstep rounds (`--ccl`).
    let world_args = common(&[
        "--out".into(),
        dir.display().to_string(),
        "--listen".into(),
        args.listen.clone(),
        "--ccl".into(),
        "--log-file".into(),
        world_log.display().to_string(),
    ]);
    let mut world_args = world_args;
    world_args.extend(access.world()?);
    children.push(spawn("world-sim", &world_bin, &world_args, &world_log)?);
    wait_for_port(&addr, &mut children, &world_log).await?;

    // The CCL before the robots, so they find its parameter set when they start. Its
    // injected robot-nodes die with it (parent-death signal), so stopping it stops them.
    let ccl_log = logs.join("ccl-operator.log");
    let mut ccl_args = vec!["serve".to_string()];
    ccl_args.extend(common(&[
        "--out".into(),
        dir.display().to_string(),
        "--connect".into(),
        args.listen.clone(),
        "--robot-node".into(),
        node_bin.display().to_string(),
        "--log-file".into(),
        ccl_log.display().to_string(),
    ]));
    ccl_args.extend(access.ccl()?);
    children.push(spawn("ccl-operator", &ccl_bin, &ccl_args, &ccl_log)?);
    let ready = Instant::now() + Duration::from_secs(5);
    while !dir.join("ccl-state.json").is_file() && Instant::now() < ready {
        if children.procs[1].poll().is_some() {
            bail!(
                "ccl-operator exited at start; last lines of its log:\n{}",
                tail(&ccl_log, 15)
            );
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    // Which child runs which robot, and how it was started, for the fault injector.
    let mut robot_index = std::collections::BTreeMap::new();
    let mut robot_args = std::collections::BTreeMap::new();
    for id in 0..scenario.robots.count {
        robot_index.insert(id, children.procs.len());
        let log = logs.join(format!("robot-{id}.log"));
        let mut node_args = common(&[
            "--id".into(),
            id.to_string(),
            "--connect".into(),
            args.listen.clone(),
            "--log-file".into(),
            log.display().to_string(),
        ]);
        node_args.extend(access.robot(id)?);
        children.push(spawn(
            &format!("robot-node {id}"),
            &node_bin,
            &node_args,
            &log,
        )?);
        robot_args.insert(id, (node_args, log));
    }

    let bar = (!args.quiet).then(|| {
        let bar = indicatif::ProgressBar::new((scenario.duration * 1000.0).round() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} [{bar:30}] sim {msg} ({elapsed} wall)",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        bar
    });
    let started = Instant::now();
    let mut injector = faults::Injector::new(&scenario.faults, scenario.seed, Some(&dir))?;
    // Memory of every process: once the run is under way, and the last look before the end.
    let mut rss = supervisor::RssLog::default();
    let mut next_rss = Instant::now();
    // world-sim killed on purpose by a restart fault, and due back.
    let mut world_down = false;
    // Until the first tick, a robot process that exits is one the run will miss: the
    // run fails at once, naming it, instead of starting smaller after the join timeout.
    let mut started_ticking = false;
    let world_status = loop {
        if let Some(status) = children.procs[0].poll() {
            if !world_down {
                break Some(status);
            }
        }
        if !started_ticking {
            started_ticking = progress(&dir).is_some();
            if let Some((id, status)) = robot_index
                .iter()
                .find_map(|(&id, &i)| children.procs[i].poll().map(|s| (id, s)))
            {
                let log = &robot_args[&id].1;
                let why = format!(
                    "robot-node {id} exited ({status}) before the run started; last lines of its log:\n{}",
                    tail(log, 10)
                );
                children.stop_all(Duration::from_secs(3)).await;
                bail!("{why}");
            }
        }
        if Instant::now() >= next_rss && !world_down {
            next_rss = Instant::now() + Duration::from_secs(2);
            let under_way = progress(&dir).is_some_and(|p| p.0 >= 2.0);
            rss.sample(&children, under_way);
        }
        if !injector.is_done() {
            let sim_t = progress(&dir).map_or(0.0, |p| p.0);
            let live: Vec<u32> = robot_index
                .iter()
                .filter_map(|(&id, &i)| children.procs[i].poll().is_none().then_some(id))
                .collect();
            for action in injector.due(sim_t, Instant::now(), &live) {
                match action {
                    faults::Action::Kill(ids) => {
                        for id in ids {
                            children.procs[robot_index[&id]].kill();
                        }
                    }
                    faults::Action::Respawn(ids) => {
                        for id in ids {
                            let (a, log) = &robot_args[&id];
                            let name = format!("robot-node {id}");
                            children.procs[robot_index[&id]] = spawn(&name, &node_bin, a, log)?;
                        }
                    }
                    faults::Action::Freeze(ids) => {
                        for id in ids {
                            children.procs[robot_index[&id]].freeze(true);
                        }
                    }
                    faults::Action::Thaw(ids) => {
                        for id in ids {
                            children.procs[robot_index[&id]].freeze(false);
                        }
                    }
                    faults::Action::Down(service) => {
                        let i = match service {
                            Service::WorldSim => {
                                world_down = true;
                                0
                            }
                            Service::CclOperator => 1,
                        };
                        children.procs[i].kill();
                    }
                    faults::Action::Up(Service::WorldSim) => {
                        // It resumes the run directory; the robots rejoin where they are.
                        let mut again = world_args.clone();
                        again.extend([
                            "--resume".to_string(),
                            "--expect".into(),
                            live.len().to_string(),
                        ]);
                        children.procs[0] = spawn("world-sim", &world_bin, &again, &world_log)?;
                        wait_for_port(&addr, &mut children, &world_log).await?;
                        world_down = false;
                    }
                    faults::Action::Up(Service::CclOperator) => {
                        // It resumes from ccl-state.json in the run directory.
                        children.procs[1] = spawn("ccl-operator", &ccl_bin, &ccl_args, &ccl_log)?;
                    }
                }
            }
        }
        if shutdown.is_triggered() {
            break None;
        }
        if let Some(bar) = &bar {
            if let Some((t, robots, coverage)) = progress(&dir) {
                bar.set_position((t * 1000.0) as u64);
                bar.set_message(format!(
                    "{t:.1}/{:.1} s, {robots} robots, coverage {coverage:.1} m²",
                    scenario.duration
                ));
            }
            bar.tick();
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(200)) => {}
            _ = shutdown.recv() => {}
        }
    };
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    if world_status.is_none() {
        // Stopped by the user: world-sim first, so it writes what it recorded.
        children.procs[0].terminate();
        if !children.wait_one(0, Duration::from_secs(5)).await {
            children.procs[0].kill();
        }
    }
    // Nodes leave on world/end; give them a moment, then make sure.
    if !children.wait_all(Duration::from_secs(3)).await {
        children.stop_all(Duration::from_secs(2)).await;
    }
    let status = children.procs[0].poll();
    drop(children);
    rss.write(&dir.join("processes.csv"))?;

    let summary_path = dir.join("summary.json");
    let summary: Summary = match std::fs::read_to_string(&summary_path) {
        Ok(text) => serde_json::from_str(&text)
            .with_context(|| format!("reading {}", summary_path.display()))?,
        Err(_) => bail!(
            "world-sim ended ({}) without writing {}; last lines of its log:\n{}",
            status.map_or("killed".to_string(), |s| s.to_string()),
            summary_path.display(),
            tail(&world_log, 15)
        ),
    };
    if !args.quiet {
        eprintln!(
            "run finished in {:.1} s wall: {} ticks ({:.0} ticks/s), {} robots at the end",
            started.elapsed().as_secs_f64(),
            summary.ticks,
            summary.ticks_per_second,
            summary.robots_end
        );
        if let Some(t) = summary.tick_time {
            eprintln!(
                "per tick: world {:.2} ms, publishing frames {:.2} ms, waiting for robots {:.2} ms, CCL {:.2} ms",
                t.frames_ms + t.apply_ms,
                t.publish_ms,
                t.wait_ms,
                t.ccl_ms
            );
        }
    }
    end_report(&args, &dir);
    Ok((dir, summary))
}

/// Whether a TCP connection to `addr` succeeds.
fn accepting(addr: &str) -> bool {
    addr.to_socket_addrs()
        .ok()
        .and_then(|mut a| a.next())
        .is_some_and(|a| TcpStream::connect_timeout(&a, Duration::from_millis(200)).is_ok())
}

/// Wait until world-sim accepts connections on `addr` (or fails).
async fn wait_for_port(addr: &str, children: &mut Children, log: &Path) -> anyhow::Result<()> {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        if accepting(addr) {
            return Ok(());
        }
        if let Some(status) = children.procs[0].poll() {
            bail!(
                "world-sim exited ({status}) before listening on {addr}; last lines of its log:\n{}",
                tail(log, 15)
            );
        }
        if Instant::now() >= deadline {
            bail!("world-sim is not listening on {addr} after 20 s");
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}
