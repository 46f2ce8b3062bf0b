//! `swarm-launch robots`: this host's share of a run's robot-node processes, against a
//! router (or a world-sim hub) on another host. The same supervision as `run`: every
//! robot in its own process group with a parent-death signal, SIGINT/SIGTERM stops them
//! cleanly, and the command exits once they all left (they leave on `world/end`).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::bail;
use fluidswarm_access::{parse_ids, AccessDir};
use fluidswarm_bus::Shutdown;
use fluidswarm_protocol::Role;

use crate::access::AccessArgs;
use crate::setup::{find_binary, Setup};
use crate::supervisor::{spawn, Children};

/// Command line of `swarm-launch robots`.
#[derive(Debug, Clone, clap::Args)]
pub struct RobotsArgs {
    /// Scenario file (TOML): the same file (and `--set`s) as the world host's.
    pub scenario: PathBuf,
    /// This host's robot ids, e.g. `100-199` or `0-9,12`.
    #[arg(long, value_name = "IDS")]
    pub ids: String,
    /// The router's (or world-sim hub's) endpoint as this host reaches it; wins over the
    /// bundle's.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Option<String>,
    /// Where the robots' logs go (DIR/logs/robot-<id>.log; default runs/<run>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Override a scenario value, `KEY=VALUE` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Seed (overrides the scenario's; must match the world host's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run name (default: the bundle's).
    #[arg(long)]
    pub run: Option<String>,
    /// Directory holding the robot-node binary (default: next to this one).
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
    /// `--access DIR`: this host's bundle (`swarm-launch access bundle`).
    #[command(flatten)]
    pub access: AccessArgs,
}

/// How the robots ended.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RobotsEnd {
    /// Robots that exited with success (they left on `world/end` or a stop).
    pub ok: Vec<u32>,
    /// Robots that exited otherwise, with their status.
    pub failed: BTreeMap<u32, String>,
    /// Stopped by SIGINT/SIGTERM.
    pub stopped: bool,
}

/// What each robot is given to join: its own credentials from the bundle, or the base
/// configuration without access control.
fn credentials(args: &RobotsArgs, run: &str, ids: &[u32]) -> anyhow::Result<Vec<Vec<String>>> {
    let flag = |p: &std::path::Path| vec!["--zenoh-config".to_string(), p.display().to_string()];
    match (&args.access.access, args.access.no_access) {
        (Some(dir), _) => {
            if args.access.zenoh_config.is_some() {
                bail!("--zenoh-config is baked into the bundle's files when the access directory is made; it cannot be added with --access");
            }
            let bundle = AccessDir::open(dir)?;
            bundle.require(run, ids.iter().copied())?;
            ids.iter()
                .map(|&id| Ok(flag(&bundle.config(Role::Robot(id))?)))
                .collect()
        }
        (None, true) => Ok(ids
            .iter()
            .map(|_| args.access.zenoh_config.as_deref().map(flag).unwrap_or_default())
            .collect()),
        (None, false) => bail!(
            "pass --access DIR with this host's bundle (`swarm-launch access bundle … --ids {}`), or --no-access",
            args.ids
        ),
    }
}

/// Start this host's robots and supervise them until they all left or `shutdown`.
pub async fn robots(args: RobotsArgs, shutdown: Shutdown) -> anyhow::Result<RobotsEnd> {
    let ids = parse_ids(&args.ids)?;
    let bundle_run = match &args.access.access {
        Some(d) => Some(AccessDir::open(d)?.manifest().run.clone()),
        None => None,
    };
    let mut sets = args.set.clone();
    if let Some(seed) = args.seed {
        sets.push(format!("seed={seed}"));
    }
    let run = args.run.clone().or(bundle_run);
    let Some(run_name) = run.clone() else {
        bail!("pass --run NAME (the run's name on the world host)");
    };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&run_name));
    let setup = Setup::new(&args.scenario, sets, Some(out), run, None)?;
    let bound = setup.scenario.id_bound();
    if let Some(id) = ids.iter().find(|&&id| id >= bound) {
        bail!("robot id {id} is beyond this scenario's ids (below {bound}: robots.count + deployment budget + 64)");
    }
    let creds = credentials(&args, &setup.run, &ids)?;
    let node_bin = find_binary(&args.bin_dir, "robot-node")?;
    setup.create_logs()?;
    let connect: Vec<String> = args.connect.iter().cloned().collect();
    let mut children = Children::default();
    let mut index = BTreeMap::new();
    for (&id, cred) in ids.iter().zip(creds) {
        let mut a = setup.robot_args(id, &connect);
        a.extend(cred);
        index.insert(children.procs.len(), id);
        children.push(spawn(
            &format!("robot-node {id}"),
            &node_bin,
            &a,
            &setup.robot_log(id),
        )?);
    }
    if !args.quiet {
        eprintln!(
            "{} robot-node(s) of run `{}` started ({}); logs in {}",
            ids.len(),
            setup.run,
            args.ids,
            setup.logs.display()
        );
    }
    let started = Instant::now();
    let stopped = loop {
        if children.running() == 0 {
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
    if stopped {
        children.stop_all(Duration::from_secs(3)).await;
    }
    let mut end = RobotsEnd {
        stopped,
        ..RobotsEnd::default()
    };
    for (i, p) in children.procs.iter_mut().enumerate() {
        let id = index[&i];
        match p.poll() {
            Some(s) if s.success() => end.ok.push(id),
            Some(s) => {
                end.failed.insert(id, s.to_string());
            }
            None => {
                end.failed.insert(id, "still running".into());
            }
        }
    }
    if !args.quiet {
        eprintln!(
            "robots done after {:.1} s wall: {} left cleanly, {} failed",
            started.elapsed().as_secs_f64(),
            end.ok.len(),
            end.failed.len()
        );
    }
    Ok(end)
}
