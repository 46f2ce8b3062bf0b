//! The world side of a run: world-sim and the ccl-operator, started in that order and
//! stopped world-sim first, so it writes what it recorded. `swarm-launch run` starts it
//! beside the robots; `swarm-launch world` starts it alone, for a run whose robots are
//! on other hosts (`swarm-launch robots`), through a router or with world-sim as the hub.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use fluidswarm_bus::Shutdown;
use world_sim::Summary;

use crate::access::{AccessArgs, RunAccess};
use crate::setup::{accepting, find_binary, tail, tcp_addr, wait_for_port, Setup};
use crate::supervisor::{spawn, Children};

/// Child index of world-sim in the world side's [`Children`].
pub const WORLD: usize = 0;
/// Child index of the ccl-operator.
pub const CCL: usize = 1;

/// Where the bus's hub is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Hub {
    /// world-sim is the hub and listens here.
    Listen(String),
    /// A router is the hub; world-sim and the operator are its clients.
    Connect(String),
}

impl Hub {
    /// The endpoint everyone else connects to.
    pub fn endpoint(&self) -> &str {
        match self {
            Hub::Listen(e) | Hub::Connect(e) => e,
        }
    }
}

/// Arguments of one run for world-sim and the operator beyond the shared ones.
#[derive(Debug, Clone, Default)]
pub struct Extra {
    pub world: Vec<String>,
    pub ccl: Vec<String>,
    /// World-sims the world is split into (docs/regions.md); 0 or 1: one.
    pub regions: u32,
    /// Only the lead region here: the others are started on their own hosts
    /// (`swarm-launch region`).
    pub remote_regions: bool,
}

/// `--regions K`: how many world-sims a bus run's world is split into.
pub const MAX_REGIONS_ARG: i64 = fluidswarm_protocol::MAX_REGIONS as i64;

/// How the world side was started, to start its processes again (restart faults).
#[derive(Debug, Clone)]
pub struct WorldSide {
    pub world_bin: PathBuf,
    pub world_args: Vec<String>,
    pub world_log: PathBuf,
    pub ccl_bin: PathBuf,
    pub ccl_args: Vec<String>,
    pub ccl_log: PathBuf,
    /// The hub's `host:port`, to tell when world-sim listens (or the router answers).
    pub addr: String,
    pub hub: Hub,
}

/// Start world-sim (as child [`WORLD`]) and the ccl-operator (as [`CCL`]) into `children`,
/// which must be empty; returns once the operator wrote its state file. `extra` holds
/// arguments for world-sim (e.g. `--no-mcap`) and the operator (e.g. `--deploy-hosts`).
pub async fn start(
    setup: &Setup,
    hub: &Hub,
    access: &RunAccess,
    bin_dir: &Option<PathBuf>,
    extra: &Extra,
    children: &mut Children,
) -> anyhow::Result<WorldSide> {
    let world_bin = find_binary(bin_dir, "world-sim")?;
    let node_bin = find_binary(bin_dir, "robot-node")?;
    let ccl_bin = find_binary(bin_dir, "ccl-operator")?;
    let addr = tcp_addr(hub.endpoint())?;
    let dir = setup.dir.display().to_string();
    let world_log = setup.logs.join("world-sim.log");
    // The operator started below takes part in world-sim's lockstep rounds (`--ccl`).
    let mut world_extra = vec!["--out".to_string(), dir.clone(), "--ccl".into()];
    world_extra.extend_from_slice(&extra.world);
    if extra.regions > 1 {
        world_extra.extend(["--region".to_string(), format!("0/{}", extra.regions)]);
    }
    match hub {
        Hub::Listen(e) => {
            if accepting(&addr) {
                bail!("something already listens on {addr} (another run?); pass --listen tcp/127.0.0.1:<free port>");
            }
            world_extra.extend(["--listen".to_string(), e.clone()]);
            world_extra.extend(access.world()?);
        }
        Hub::Connect(e) => {
            // A zenoh client that finds nobody fails at once: wait for the router.
            wait_for_port(&addr, children, None, &world_log, Duration::from_secs(30))
                .await
                .with_context(|| format!("the router at {e}"))?;
            world_extra.extend(["--connect".to_string(), e.clone()]);
            world_extra.extend(access.world_behind_router()?);
        }
    }
    world_extra.extend(["--log-file".to_string(), world_log.display().to_string()]);
    let world_args = setup.common(&world_extra);
    children.push(spawn("world-sim", &world_bin, &world_args, &world_log)?);
    match hub {
        Hub::Listen(_) => {
            wait_for_port(
                &addr,
                children,
                Some(WORLD),
                &world_log,
                Duration::from_secs(20),
            )
            .await?
        }
        // Behind a router nothing tells when world-sim is up; the operator waits for
        // nobody, and world-sim waits `join_timeout_s` for the robots anyway.
        Hub::Connect(_) => {}
    }
    // The other regions are clients of the hub with the world's credentials; the lead
    // waits for them before its first tick. They end when the lead ends the run.
    let here = if extra.remote_regions {
        1
    } else {
        extra.regions.max(1)
    };
    for r in 1..here {
        let log = setup.logs.join(format!("world-sim-{r}.log"));
        let mut args = setup.common(&[
            "--connect".to_string(),
            hub.endpoint().to_string(),
            "--region".into(),
            format!("{r}/{}", extra.regions),
            "--log-file".into(),
            log.display().to_string(),
        ]);
        args.extend(access.world_behind_router()?);
        children.push(spawn(&format!("world-sim {r}"), &world_bin, &args, &log)?);
    }

    // The CCL before the robots, so they find its parameter set when they start. Its
    // injected robot-nodes die with it (parent-death signal), so stopping it stops them.
    let ccl_log = setup.logs.join("ccl-operator.log");
    let mut ccl_args = vec!["serve".to_string()];
    ccl_args.extend(setup.common(&[
        "--out".into(),
        dir,
        "--connect".into(),
        hub.endpoint().to_string(),
        "--robot-node".into(),
        node_bin.display().to_string(),
        "--log-file".into(),
        ccl_log.display().to_string(),
    ]));
    ccl_args.extend(access.ccl()?);
    ccl_args.extend_from_slice(&extra.ccl);
    children.push(spawn("ccl-operator", &ccl_bin, &ccl_args, &ccl_log)?);
    let ready = Instant::now() + Duration::from_secs(5);
    while !setup.dir.join("ccl-state.json").is_file() && Instant::now() < ready {
        if children.procs[CCL].poll().is_some() {
            bail!(
                "ccl-operator exited at start; last lines of its log:\n{}",
                tail(&ccl_log, 15)
            );
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    Ok(WorldSide {
        world_bin,
        world_args,
        world_log,
        ccl_bin,
        ccl_args,
        ccl_log,
        addr,
        hub: hub.clone(),
    })
}

impl WorldSide {
    /// Start world-sim again on the run directory (`--resume`), expecting `expect` robots.
    pub async fn restart_world(
        &self,
        children: &mut Children,
        expect: usize,
    ) -> anyhow::Result<()> {
        let mut again = self.world_args.clone();
        again.extend([
            "--resume".to_string(),
            "--expect".into(),
            expect.to_string(),
        ]);
        children.procs[WORLD] = spawn("world-sim", &self.world_bin, &again, &self.world_log)?;
        if matches!(self.hub, Hub::Listen(_)) {
            wait_for_port(
                &self.addr,
                children,
                Some(WORLD),
                &self.world_log,
                Duration::from_secs(20),
            )
            .await?;
        }
        Ok(())
    }

    /// Start the operator again (it resumes from `ccl-state.json`).
    pub fn restart_ccl(&self, children: &mut Children) -> anyhow::Result<()> {
        children.procs[CCL] = spawn("ccl-operator", &self.ccl_bin, &self.ccl_args, &self.ccl_log)?;
        Ok(())
    }

    /// Stop the run: world-sim first if the user stopped it (`by_user`), so it writes
    /// what it recorded; then everyone, who leaves on `world/end`, within a few seconds.
    /// Returns world-sim's exit status.
    pub async fn wind_down(
        &self,
        children: &mut Children,
        by_user: bool,
    ) -> Option<std::process::ExitStatus> {
        if by_user {
            children.procs[WORLD].terminate();
            if !children.wait_one(WORLD, Duration::from_secs(5)).await {
                children.procs[WORLD].kill();
            }
        }
        if !children.wait_all(Duration::from_secs(3)).await {
            children.stop_all(Duration::from_secs(2)).await;
        }
        children.procs[WORLD].poll()
    }

    /// The run's `summary.json` (a regular file only: read on the run's async loop), or
    /// an error with the end of world-sim's log.
    pub fn summary(
        &self,
        dir: &Path,
        status: Option<std::process::ExitStatus>,
    ) -> anyhow::Result<Summary> {
        let path = dir.join("summary.json");
        match fluidswarm_procs::private::read_regular(&path, u64::MAX) {
            Ok(text) => {
                serde_json::from_slice(&text).with_context(|| format!("reading {}", path.display()))
            }
            Err(_) => bail!(
                "world-sim ended ({}) without writing {}; last lines of its log:\n{}",
                status.map_or("killed".to_string(), |s| s.to_string()),
                path.display(),
                tail(&self.world_log, 15)
            ),
        }
    }
}

/// `swarm-launch world`: the world side of a run whose robots run elsewhere.
#[derive(Debug, Clone, clap::Args)]
pub struct WorldArgs {
    /// Scenario file (TOML); every host of the run needs the same one.
    pub scenario: PathBuf,
    /// Run directory (default: runs/<scenario name>-<unix time>), created 0700; an
    /// existing one must be this user's, private and no link, or the run is refused.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Override a scenario value, `KEY=VALUE` (repeatable); every host must pass the same.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Seed for every random draw (overrides the scenario's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Connect to the router at this endpoint (world-sim and the operator are its clients).
    #[arg(long, value_name = "ENDPOINT", conflicts_with = "listen")]
    pub connect: Option<String>,
    /// Or: world-sim is the hub and listens here (e.g. tcp/0.0.0.0:7447).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Option<String>,
    /// Run name (default: the access directory's, else derived from the run directory).
    #[arg(long)]
    pub run: Option<String>,
    /// Robot hosts whose agents start the robots the CCL injects (`swarm-launch robots
    /// --name NAME`), tried in this order; without it the operator starts them here.
    #[arg(long, value_delimiter = ',', value_name = "NAME,...")]
    pub deploy_hosts: Vec<String>,
    /// Directory holding the world-sim, ccl-operator and robot-node binaries.
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
    /// Do not draw the report at the end of the run.
    #[arg(long)]
    pub no_report: bool,
    /// Do not record `run.mcap` (the CSV files are always written).
    #[arg(long)]
    pub no_mcap: bool,
    /// Also draw the run as DIR/animation.gif at the end (after the report).
    #[arg(long)]
    pub animate: bool,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
    /// Split the world into K world-sim processes, each sending the frames of the robots
    /// in its rectangle of the bounds (lockstep; docs/regions.md).
    #[arg(long, value_name = "K", default_value_t = 1,
          value_parser = clap::value_parser!(u32).range(1..=MAX_REGIONS_ARG))]
    pub regions: u32,
    /// Start only the lead region here; the others run on their own hosts
    /// (`swarm-launch region R/K`), and the lead waits `join_cap_s` for them.
    #[arg(long)]
    pub remote_regions: bool,
    #[command(flatten)]
    pub access: AccessArgs,
}

impl WorldArgs {
    fn hub(&self) -> anyhow::Result<Hub> {
        match (&self.connect, &self.listen) {
            (Some(c), _) => Ok(Hub::Connect(c.clone())),
            (None, Some(l)) => Ok(Hub::Listen(l.clone())),
            (None, None) => bail!(
                "pass --connect ENDPOINT (a router) or --listen ENDPOINT (world-sim as the hub)"
            ),
        }
    }
}

/// Run the world side until world-sim ends the run (or `shutdown`); returns the summary.
pub async fn world(args: WorldArgs, shutdown: Shutdown) -> anyhow::Result<(PathBuf, Summary)> {
    let hub = args.hub()?;
    let sets = crate::setup::overrides(&args.set, args.seed);
    let setup = Setup::new(
        &args.scenario,
        sets,
        args.out.clone(),
        args.run.clone(),
        RunAccess::run_name_of(&args.access)?,
    )?;
    if matches!(hub, Hub::Connect(_)) && args.access.access.is_none() && !args.access.no_access {
        bail!("behind a router the run's credentials come from the router's access directory: pass --access DIR (from `swarm-launch access init`), or --no-access");
    }
    setup.create_logs()?;
    let check = matches!(hub, Hub::Listen(_)).then_some(hub.endpoint());
    let access = RunAccess::prepare(
        &args.access,
        &setup.run,
        hub.endpoint(),
        check,
        &setup.scenario,
        &setup.dir,
    )?;
    let mut extra = Extra::default();
    if !args.deploy_hosts.is_empty() {
        extra
            .ccl
            .extend(["--deploy-hosts".to_string(), args.deploy_hosts.join(",")]);
    }
    if args.no_mcap {
        extra.world.push("--no-mcap".into());
    }
    extra.regions = args.regions;
    extra.remote_regions = args.remote_regions;
    let mut children = Children::default();
    let side = start(&setup, &hub, &access, &args.bin_dir, &extra, &mut children).await?;
    if !args.quiet {
        eprintln!(
            "world side of run `{}` up ({}); waiting for its robots",
            setup.run,
            match &hub {
                Hub::Listen(e) => format!("hub on {e}"),
                Hub::Connect(e) => format!("through the router at {e}"),
            }
        );
    }
    let started = Instant::now();
    let by_user = loop {
        if children.procs[WORLD].poll().is_some() {
            break false;
        }
        if shutdown.is_triggered() {
            break true;
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(200)) => {}
            _ = shutdown.recv() => {}
        }
    };
    let status = side.wind_down(&mut children, by_user).await;
    drop(children);
    let summary = side.summary(&setup.dir, status)?;
    if !args.quiet {
        eprintln!(
            "run finished in {:.1} s wall: {} ticks, {} robots at the end",
            started.elapsed().as_secs_f64(),
            summary.ticks,
            summary.robots_end
        );
    }
    if !args.no_report {
        crate::end_report(&setup.dir, &[], args.quiet);
    }
    if args.animate {
        crate::animate::end_animation(&setup.dir, args.quiet);
    }
    Ok((setup.dir, summary))
}
