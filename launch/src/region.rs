//! `swarm-launch region R/K`: one region of a world split into K (docs/regions.md) on
//! this host, for a run whose lead is elsewhere (`swarm-launch world --regions K
//! --remote-regions`). It starts one world-sim with `--region R/K` as a client of the
//! router (or the lead's hub) with the world's credentials from the run's access
//! directory, and exits with it: when the lead ends the run, or with its error when the
//! lead goes away. SIGINT/SIGTERM stop it.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::bail;
use fluidswarm_bus::Shutdown;
use world_sim::regions::Split;

use crate::access::{AccessArgs, RunAccess};
use crate::setup::{find_binary, tail, Setup};
use crate::supervisor::{spawn, Children};

/// Command line of `swarm-launch region`.
#[derive(Debug, Clone, clap::Args)]
pub struct RegionArgs {
    /// This host's region of the split, `R/K` with 0 < R < K (region 0 is the lead's).
    pub region: Split,
    /// Scenario file (TOML): the same file (and `--set`s) as the lead's.
    pub scenario: PathBuf,
    /// The router's (or the lead's hub) endpoint as this host reaches it.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: String,
    /// Where its log goes (DIR/logs/world-sim-<R>.log; default runs/<run>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Override a scenario value, `KEY=VALUE` (repeatable); as on the lead's host.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Seed (overrides the scenario's; must match the lead's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run name (default: the access directory's).
    #[arg(long)]
    pub run: Option<String>,
    /// Directory holding the world-sim binary (default: next to this one).
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
    /// `--access DIR`: the run's access directory (the world's credentials).
    #[command(flatten)]
    pub access: AccessArgs,
}

/// Run this host's region until the lead ends the run (or `shutdown`).
pub async fn region(args: RegionArgs, shutdown: Shutdown) -> anyhow::Result<()> {
    if args.region.is_lead() {
        bail!("region 0 is the lead's: start it with `swarm-launch world --regions K --remote-regions`");
    }
    let sets = crate::setup::overrides(&args.set, args.seed);
    let setup = Setup::new(
        &args.scenario,
        sets,
        args.out.clone(),
        args.run.clone(),
        RunAccess::run_name_of(&args.access)?,
    )?;
    setup.create_logs()?;
    let access = RunAccess::prepare(
        &args.access,
        &setup.run,
        &args.connect,
        None,
        &setup.scenario,
        &setup.dir,
    )?;
    let world_bin = find_binary(&args.bin_dir, "world-sim")?;
    let log = setup
        .logs
        .join(format!("world-sim-{}.log", args.region.index));
    let mut world_args = setup.common(&[
        "--connect".to_string(),
        args.connect.clone(),
        "--region".into(),
        args.region.to_string(),
        "--log-file".into(),
        log.display().to_string(),
    ]);
    world_args.extend(access.world_behind_router()?);
    let mut children = Children::default();
    children.push(spawn(
        &format!("world-sim {}", args.region.index),
        &world_bin,
        &world_args,
        &log,
    )?);
    let status = loop {
        if let Some(s) = children.procs[0].poll() {
            break s;
        }
        if shutdown.is_triggered() {
            children.stop_all(Duration::from_secs(3)).await;
            return Ok(());
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    if !status.success() {
        bail!(
            "region {}'s world-sim ended ({status}); last lines of its log:\n{}",
            args.region,
            tail(&log, 10)
        );
    }
    Ok(())
}
