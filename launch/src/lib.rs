//! # swarm-launch — start, watch and record whole swarms
//!
//! - `swarm-launch run SCENARIO` starts world-sim and one robot-node process per robot on
//!   a loopback zenoh endpoint, shows progress, stops every process it started and leaves
//!   the run directory (`metrics.csv`, `poses.csv`, `summary.json`, `scenario.toml`,
//!   `logs/`).
//! - `swarm-launch run --in-process SCENARIO` runs the same world model and robot logic in
//!   one process without the bus: the test oracle ([`inprocess`]).
//! - `swarm-launch check SCENARIO` only validates.
//! - `swarm-launch animate DIR` draws a run directory as `DIR/animation.gif`
//!   ([`fluidswarm_animate`]; `run --animate` does it at the end of the run).
//! - `swarm-launch experiments [--docs docs/experiments.md]` re-runs every thesis
//!   experiment and checks it ([`experiments`]).
//! - `swarm-launch sweep SCENARIO --seeds 1-10 --grid KEY=V1,V2` runs one scenario over
//!   seeds and a grid in-process, in parallel ([`sweep`], [`batch`]).
//! - `swarm-launch calibrate SCENARIO --target ROW --grid KEY=V1,V2 [--write]` chooses a
//!   value the thesis leaves open on one row of the catalog, the others held out
//!   ([`calibrate`]).
//! - Every bus run also starts `ccl-operator serve` (after world-sim listens, before the
//!   robots): the CCL, its command API and adaptive deployment.
//!
//! - `swarm-launch view` (and `run --view`): a live Foxglove view of a run ([`view`]).
//!
//! [`supervisor`] owns the child processes: none outlives the launcher.

pub mod access;
pub mod animate;
pub mod batch;
pub mod bench;
pub mod bench_inprocess;
pub mod bench_regions;
pub mod bench_start;
pub mod bench_work;
pub mod calibrate;
pub mod experiments;
pub mod faults;
pub mod host_agent;
pub mod inprocess;
pub mod region;
pub mod report;
pub mod robots;
pub mod router;
pub mod setup;
pub mod soak;
pub mod supervisor;
pub mod sweep;
pub mod terrain_gen;
pub mod view;
pub mod world_side;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail};
use fluidswarm_bus::Shutdown;
use fluidswarm_procs::private;
use fluidswarm_scenario::{Scenario, Service};
use fluidswarm_world::Sim;
pub(crate) use setup::run_name_for;
use setup::{world_joined, Pacer, Setup};
use supervisor::{spawn, Children};
use world_side::Hub;
use world_sim::{Summary, JOIN_FILE};

/// Where world-sim listens unless `--listen` says otherwise.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";
/// Where `run --view` has the view write its URL, token included (0600).
pub const VIEW_URL_FILE: &str = "view.url";
/// Where `run --view` has the view write a Foxglove/Lichtblick layout for the run's world.
pub const VIEW_LAYOUT_FILE: &str = "view-layout.json";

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
    /// A zenoh router for a run over several hosts (zenoh's router mode, with the run's
    /// access control from `--access DIR`).
    Router(router::RouterArgs),
    /// Only the world side of a run: world-sim and the ccl-operator, for robots on
    /// other hosts.
    World(world_side::WorldArgs),
    /// This host's share of a run's robots, against a router on another host.
    Robots(robots::RobotsArgs),
    /// One region of a world split into K on this host (`world --regions K
    /// --remote-regions` runs the lead elsewhere; docs/regions.md).
    Region(region::RegionArgs),
    /// Draw the PNG plots of a run directory into DIR/report/.
    Report {
        /// Run directory (holds metrics.csv, poses.csv, scenario.toml).
        dir: PathBuf,
        /// Also draw swarm snapshots at these sim times [s] (comma-separated).
        #[arg(long, value_delimiter = ',', value_name = "T,...")]
        at: Vec<f64>,
    },
    /// Draw a run directory as an animated GIF (DIR/animation.gif): the swarm over the
    /// terrain with trails, one frame per 0.5 s of sim time.
    Animate(animate::AnimateArgs),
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
    /// One scenario over seeds and a grid of scenario keys, in-process and in parallel:
    /// runs.csv of every run's final statistics and each metric's mean with its min–max
    /// band over time, one line per grid point.
    Sweep(sweep::SweepArgs),
    /// Choose a value the thesis leaves open on ONE row of the experiments' catalog: run
    /// the grid over seeds with the experiment's controls, pick the value whose target mean
    /// lies nearest the band's centre, print every other row as held out, and with
    /// --write record it in the scenario.
    Calibrate(calibrate::CalibrateArgs),
    /// Measure how many robot processes this machine carries (docs/performance.md).
    Bench(bench::BenchArgs),
    /// A long realtime run under a seeded random fault schedule, with a report.
    Soak(soak::SoakArgs),
    /// One echo client of `bench` (started by it).
    #[command(hide = true)]
    EchoClient(bench::EchoClientArgs),
    /// A live Foxglove view of a running swarm (Foxglove WebSocket, default
    /// ws://127.0.0.1:8765).
    View(view::ViewCmd),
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
    /// Run directory (default: runs/<scenario name>-<unix time>), created 0700; an
    /// existing one must be this user's, private and no link, or the run is refused.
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
    /// Do not record `run.mcap` (the CSV files are always written).
    #[arg(long)]
    pub no_mcap: bool,
    /// Snapshot times [s] for the report, besides the end (comma-separated).
    #[arg(long, value_delimiter = ',', value_name = "T,...")]
    pub at: Vec<f64>,
    /// Also draw the run as DIR/animation.gif at the end (after the report; see
    /// `swarm-launch animate` for other options).
    #[arg(long)]
    pub animate: bool,
    /// Also start the live Foxglove view (`swarm-launch view`) for the run's length; its
    /// URL, token included, is written to DIR/view.url.
    #[arg(long)]
    pub view: bool,
    /// Port of the view's Foxglove WebSocket server.
    #[arg(long, value_name = "PORT", default_value_t = fluidswarm_viewer::DEFAULT_PORT, requires = "view")]
    pub view_port: u16,
    /// The view turns clicks and parameter edits into CCL commands (console role).
    #[arg(long, requires = "view")]
    pub commands: bool,
    /// A browser origin the view lets in besides Foxglove's app (repeatable), e.g. a
    /// self-hosted Lichtblick at `http://127.0.0.1:8080`; as `swarm-launch view` has it.
    #[arg(long = "allow-origin", value_name = "ORIGIN", requires = "view")]
    pub allow_origin: Vec<String>,
    /// Robots started and not yet joined at most [1, 10000]: the launcher starts the next
    /// as the world reports joins (`join.json`), so a hub busy with handshakes is not
    /// handed a thousand at once.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_START_WINDOW,
          value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub start_window: u32,
    /// Split the world into K world-sim processes, each sending the frames of the robots
    /// in its rectangle of the bounds (lockstep only; docs/regions.md). The run directory
    /// is the same as with one.
    #[arg(long, value_name = "K", default_value_t = 1, conflicts_with = "in_process",
          value_parser = clap::value_parser!(u32).range(1..=world_side::MAX_REGIONS_ARG))]
    pub regions: u32,
    #[command(flatten)]
    pub access: access::AccessArgs,
}

/// Robots in flight at the start when `--start-window` is not given. Measured in
/// docs/performance.md (start under load).
pub const DEFAULT_START_WINDOW: u32 = 64;

/// Draw the report of a finished run; a failure to draw is a warning, the run itself
/// stands.
pub(crate) fn end_report(dir: &Path, at: &[f64], quiet: bool) {
    match report::report(dir, at) {
        Ok(w) if !quiet => eprintln!(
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
        setup::overrides(&self.set, self.seed)
    }
}

/// Load and fully validate a scenario, including that its world can be built.
pub fn check(scenario: &Path, set: &[String]) -> anyhow::Result<Scenario> {
    let s = Scenario::load(scenario, set).map_err(|e| anyhow!("{e}"))?;
    Sim::new(&s).map_err(|e| anyhow!("{}: {e}", scenario.display()))?;
    Ok(s)
}

/// Sim time and robot count from the last row of `metrics.csv` (its last 4 KiB, and only
/// if it is a regular file: this runs on the run's async loop).
fn progress(dir: &Path) -> Option<(f64, u32, f64)> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = private::open_regular(&dir.join("metrics.csv")).ok()?;
    let len = f.metadata().ok()?.len();
    f.seek(SeekFrom::Start(len.saturating_sub(4096))).ok()?;
    let mut tail = String::new();
    f.take(4096).read_to_string(&mut tail).ok()?;
    let last = tail.lines().last()?;
    let mut cols = last.split(',');
    let t = cols.next()?.parse().ok()?;
    let _tick = cols.next()?;
    let robots = cols.next()?.parse().ok()?;
    let coverage = cols.next()?.parse().ok()?;
    Some((t, robots, coverage))
}

/// Run a scenario as the command line says; returns the run's summary.
pub async fn run(args: RunArgs, shutdown: Shutdown) -> anyhow::Result<(PathBuf, Summary)> {
    let setup = Setup::new(
        &args.scenario,
        args.overrides(),
        args.out.clone(),
        args.run.clone(),
        access::RunAccess::run_name_of(&args.access)?,
    )?;
    // A malformed origin would stop the viewer after the swarm started: refused first.
    fluidswarm_viewer::gate::check_origins(&args.allow_origin)?;
    // The run directory first: one that is not ours alone is refused before anything
    // starts or is written.
    setup.create_dir()?;
    let (scenario, dir) = (&setup.scenario, setup.dir.clone());
    let end_report = |dir: &Path| {
        if !args.no_report {
            end_report(dir, &args.at, args.quiet);
        }
        if args.animate {
            animate::end_animation(dir, args.quiet);
        }
    };

    if args.in_process {
        let summary = inprocess::run(scenario, &setup.run, &dir, !args.no_mcap)?;
        end_report(&dir);
        return Ok((dir, summary));
    }

    setup.check_bus_size()?;
    let node_bin = setup::find_binary(&args.bin_dir, "robot-node")?;
    setup.create_logs()?;
    let hub = Hub::Listen(args.listen.clone());
    if setup::accepting(&setup::tcp_addr(&args.listen)?) {
        bail!(
            "something already listens on {} (another run?); pass --listen tcp/127.0.0.1:<free port>",
            args.listen
        );
    }
    let access = access::RunAccess::prepare(
        &args.access,
        &setup.run,
        &args.listen,
        Some(&args.listen),
        scenario,
        &dir,
    )?;
    let mut children = Children::default();
    let mut extra = world_side::Extra::default();
    if args.no_mcap {
        extra.world.push("--no-mcap".into());
    }
    extra.regions = args.regions;
    // The pacing reads this world's joins, not an earlier run's in the same directory.
    let _ = std::fs::remove_file(dir.join(JOIN_FILE));
    let side =
        world_side::start(&setup, &hub, &access, &args.bin_dir, &extra, &mut children).await?;

    // The view after the CCL (its commands need it), before the robots (it shows them
    // joining). Stopped first at the end: it never ends by itself.
    let view_url = dir.join(VIEW_URL_FILE);
    let viewer = if args.view {
        let bin = setup::find_binary(&args.bin_dir, "swarm-launch")?;
        let log = setup.logs.join("viewer.log");
        // A URL left by an earlier run in this directory is not shown for this one.
        let _ = std::fs::remove_file(&view_url);
        let mut view_args = vec!["view".to_string()];
        view_args.extend(setup.common(&[
            "--connect".into(),
            args.listen.clone(),
            "--view-port".into(),
            args.view_port.to_string(),
            "--url-file".into(),
            view_url.display().to_string(),
            "--layout-file".into(),
            dir.join(VIEW_LAYOUT_FILE).display().to_string(),
            "--log-file".into(),
            log.display().to_string(),
        ]));
        if args.commands {
            view_args.push("--commands".into());
        }
        for o in &args.allow_origin {
            view_args.extend(["--allow-origin".to_string(), o.clone()]);
        }
        view_args.extend(access.tool(fluidswarm_viewer::role(args.commands))?);
        children.push(spawn("viewer", &bin, &view_args, &log)?);
        Some(children.procs.len() - 1)
    } else {
        None
    };

    // Which child runs which robot, and how it was started, for the fault injector.
    let mut robot_index = std::collections::BTreeMap::new();
    let mut robot_args = std::collections::BTreeMap::new();
    let connect = [args.listen.clone()];
    let mut pacer = Pacer::new((0..scenario.robots.count).collect(), args.start_window);
    let join_file = dir.join(JOIN_FILE);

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
    // Until the first tick, a robot process that fails is one the run will miss: the run
    // fails at once, naming it, instead of starting smaller after the join timeout. (A
    // node that exits cleanly left on `world/end`: a short run may end between looks.)
    let mut started_ticking = false;
    // The view's URL carries its token, known once the viewer has written it.
    let mut url_unshown = args.view;
    let world_status = loop {
        if let Some(bar) = bar.as_ref().filter(|_| url_unshown) {
            let url = private::read_regular(&view_url, 4096).unwrap_or_default();
            let url = String::from_utf8_lossy(&url);
            if url.ends_with('\n') {
                let line = format!(
                    "live view: {} (layout: {})",
                    url.trim_end(),
                    dir.join(VIEW_LAYOUT_FILE).display()
                );
                // A hidden bar (stderr not a terminal) prints nothing itself.
                if bar.is_hidden() {
                    eprintln!("{line}");
                } else {
                    bar.println(line);
                }
                url_unshown = false;
            }
        }
        for &id in pacer.due(world_joined(&join_file)) {
            robot_index.insert(id, children.procs.len());
            let log = setup.robot_log(id);
            let mut node_args = setup.robot_args(id, &connect);
            node_args.extend(access.robot(id)?);
            children.push(spawn(
                &format!("robot-node {id}"),
                &node_bin,
                &node_args,
                &log,
            )?);
            robot_args.insert(id, (node_args, log));
        }
        if let Some(status) = children.procs[world_side::WORLD].poll() {
            if !world_down {
                break Some(status);
            }
        }
        if !started_ticking {
            let failed = robot_index.iter().find_map(|(&id, &i)| {
                let status = children.procs[i].poll()?;
                (!status.success()).then_some((id, status))
            });
            // Looked at after the exits: a run that started meanwhile is not failed.
            started_ticking = progress(&dir).is_some();
            if let Some((id, status)) = failed.filter(|_| !started_ticking) {
                let log = &robot_args[&id].1;
                let why = format!(
                    "robot-node {id} exited ({status}) before the run started; last lines of its log:\n{}",
                    setup::tail(log, 10)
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
                                world_side::WORLD
                            }
                            Service::CclOperator => world_side::CCL,
                        };
                        children.procs[i].kill();
                    }
                    faults::Action::Up(Service::WorldSim) => {
                        // It resumes the run directory; the robots rejoin where they are.
                        side.restart_world(&mut children, live.len()).await?;
                        world_down = false;
                    }
                    faults::Action::Up(Service::CclOperator) => {
                        // It resumes from ccl-state.json in the run directory.
                        side.restart_ccl(&mut children)?;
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
        // While robots are still to start, look at the joins more often.
        let nap = if pacer.done() { 200 } else { 20 };
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(nap)) => {}
            _ = shutdown.recv() => {}
        }
    };
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    if let Some(i) = viewer {
        children.procs[i].terminate();
    }
    let status = side.wind_down(&mut children, world_status.is_none()).await;
    drop(children);
    rss.write(&dir.join("processes.csv"))?;
    let summary = side.summary(&dir, status)?;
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
    // Every process has exited: their warnings go into the recording, on sim time.
    if !args.no_mcap {
        match fluidswarm_record::logs::merge_run_logs(&dir, &setup.logs) {
            Ok(n) if n > 0 && !args.quiet => {
                eprintln!("{n} warning lines of the processes' logs merged into run.mcap")
            }
            Ok(_) => {}
            Err(e) => eprintln!("warning: merging the logs into run.mcap: {e}"),
        }
    }
    end_report(&dir);
    Ok((dir, summary))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_takes_allow_origin_repeated_and_only_with_its_view() {
        let parse = |more: &[&str]| {
            let mut a = vec!["swarm-launch", "run", "s.toml"];
            a.extend_from_slice(more);
            <Cli as clap::Parser>::try_parse_from(a).map(|c| match c.command {
                Command::Run(r) => r.allow_origin,
                c => panic!("{c:?}"),
            })
        };
        let two = [
            "--view",
            "--allow-origin",
            "http://a:1",
            "--allow-origin",
            "file://",
        ];
        assert_eq!(
            parse(&two).expect("two origins"),
            vec!["http://a:1".to_string(), "file://".into()]
        );
        assert_eq!(parse(&["--view"]).expect("none"), Vec::<String>::new());
        let e = parse(&["--allow-origin", "http://a:1"]).expect_err("no view");
        assert!(e.to_string().contains("--view"), "{e}");
    }

    #[test]
    fn a_run_directory_open_to_others_is_refused_before_anything_starts() {
        use std::os::unix::fs::PermissionsExt;
        let base = std::env::temp_dir().join(format!("fluidswarm-run-dir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        let (open, bins) = (base.join("open"), base.join("bin"));
        std::fs::create_dir_all(&open).expect("dir");
        std::fs::create_dir_all(&bins).expect("bins");
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).expect("chmod");
        let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/spread.toml");
        let args = |out: &Path, more: &[&str]| {
            let mut a = vec![
                "swarm-launch".to_string(),
                "run".into(),
                scenario.display().to_string(),
                "--quiet".into(),
                "--no-report".into(),
                "--out".into(),
                out.display().to_string(),
                "--bin-dir".into(),
                bins.display().to_string(),
                "--set".into(),
                "duration=0.5".into(),
            ];
            a.extend(more.iter().map(|m| m.to_string()));
            match <Cli as clap::Parser>::try_parse_from(a)
                .expect("arguments")
                .command
            {
                Command::Run(r) => r,
                c => panic!("{c:?}"),
            }
        };
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("runtime");
        let e = runtime
            .block_on(run(args(&open, &[]), Shutdown::new()))
            .err()
            .map(|e| format!("{e:#}"))
            .unwrap_or_default();
        assert!(
            e.contains(&open.display().to_string()) && e.contains("mode 777"),
            "refused, naming the directory: {e}"
        );
        assert_eq!(
            std::fs::read_dir(&open).expect("ls").count(),
            0,
            "nothing was written (no logs/, no access/)"
        );

        // A malformed --allow-origin is refused before the run directory is made.
        let unmade = base.join("runs/unmade");
        let e = runtime
            .block_on(run(
                args(
                    &unmade,
                    &[
                        "--view",
                        "--allow-origin",
                        "https://ok.example.org",
                        "--allow-origin",
                        "localhost:8080",
                    ],
                ),
                Shutdown::new(),
            ))
            .err()
            .map(|e| format!("{e:#}"))
            .unwrap_or_default();
        assert!(e.contains("--allow-origin localhost:8080"), "{e}");
        assert!(!unmade.exists(), "nothing was made for a refused origin");

        // Control: a fresh path is made 0700, and every file of the run is 0600.
        let fresh = base.join("runs/fresh");
        let (dir, summary) = runtime
            .block_on(run(args(&fresh, &["--in-process"]), Shutdown::new()))
            .expect("an in-process run");
        assert_eq!(dir, fresh);
        assert!(summary.ticks > 0);
        let mode = |p: &Path| {
            std::fs::symlink_metadata(p)
                .expect("stat")
                .permissions()
                .mode()
                & 0o7777
        };
        assert_eq!(mode(&fresh), 0o700);
        let files: Vec<_> = std::fs::read_dir(&fresh)
            .expect("ls")
            .map(|e| e.expect("entry").path())
            .collect();
        assert!(files.len() >= 4, "{files:?}");
        for f in &files {
            assert_eq!(mode(f), 0o600, "{}", f.display());
        }
        let setup = Setup::new(&scenario, vec![], Some(fresh.clone()), None, None).expect("setup");
        setup.create_logs().expect("logs");
        assert_eq!(mode(&fresh.join("logs")), 0o700);
        std::fs::remove_dir_all(&base).expect("cleanup");
    }
}
