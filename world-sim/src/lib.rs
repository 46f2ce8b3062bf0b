//! # world-sim — the environment of a fluidswarm run
//!
//! world-sim is the one process that plays everything outside the robots: terrain and
//! obstacles, the robots' bodies and sensors, the radio medium that relays every flow
//! broadcast like a communication broker, and the clock. The world model itself is the
//! pure [`fluidswarm_world::Sim`]; this crate wires it to the bus.
//!
//! - [`WorldArgs`] / [`run`] — the process: the hub's session, the run directory, a
//!   resume.
//! - [`recorder`] — the run directory (`metrics.csv`, `poses.csv`, `summary.json`),
//!   shared with the in-process oracle.
//! - [`answer`] — on time, late, or for a tick not sent yet (refused); the realtime
//!   command each body holds.
//! - [`timing`] — where the tick loop's wall time goes.
//!
//! ## Rooms
//! The running world is one `World` (`world.rs`: its state, its constructor, the run from
//! join to summary); each concept adds its part of `impl World` in a file of its own:
//!
//! - `events.rs` — what the bus tells the world, decoded and checked in one place;
//! - `membership.rs` — who has a body: liveliness tokens, `Hello`s, admission, the join;
//! - `lockstep.rs`, `realtime.rs` — the two clocks' tick loops;
//! - `ccl_link.rs` — the CCL's round in lockstep (`ccl/round`, [`round_due`]);
//! - `telemetry.rs` — frames, `telemetry/*`, `world/end`, and what each tick records;
//! - `state.rs` — the `world/state` queryable;
//! - `ros2.rs` — `--ros2`: every body served as a ROS 2 robot on rmw_zenoh (odom, scan,
//!   tf, cmd_vel) instead of frames, for field-mode robot-nodes or any ROS 2 controller.
//!
//! ## Distrust
//! Every robot id from the bus is checked against [`Scenario::id_bound`] before it keys
//! anything, so no map grows past the run's robots; outputs for robots without a body
//! or for ticks not sent yet are refused and counted. The lockstep deadline is checked
//! before every message, so no input rate can hold a tick open.
//!
//! ## Clocks
//! - **lockstep**: tick k+1 starts when every live robot answered tick k. A robot that
//!   does not answer within `lockstep_timeout_ms` is marked failed and no longer waited
//!   for (it still gets frames, and an answer in time readmits it). With `--ccl` the CCL
//!   is part of the round: at the ticks its last decision named (and at least every
//!   [`MAX_ROUND_GAP_TICKS`]) the world asks it on `ccl/round` before the frames, admits
//!   the robots it injects at that tick, and every frame names the parameter set in
//!   force. A CCL that misses its deadline is asked again at its next round (at most
//!   [`MAX_ROUND_GAP_TICKS`] later); the run goes on, and `summary.json` says it is no
//!   longer reproducible and names the missed rounds.
//! - **realtime**: ticks at a fixed rate 1/Δt; each robot's last command is held; a motor
//!   watchdog stops a robot whose commands stop for [`WATCHDOG`].

pub mod answer;
pub mod recorder;
pub mod timing;

mod ccl_link;
mod events;
mod follow;
mod join_wait;
mod lockstep;
mod membership;
mod realtime;
pub mod regions;
pub mod ros2;
mod state;
mod telemetry;
mod world;

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::anyhow;
use fluidswarm_bus::{open_configured, session_config, size_hub, BusArgs, Role, Shutdown};
use fluidswarm_protocol::Keys;
use fluidswarm_scenario::{ClockMode, Scenario};
use fluidswarm_world::Sim;
use tracing::{info, warn};

pub use ccl_link::round_due;
use ccl_link::CclLink;
pub use membership::JOIN_FILE;
pub use recorder::{Recorder, Resumed, Summary, TickTime};
use world::World;

/// In realtime, a robot whose last command is older than this holds still.
pub const WATCHDOG: Duration = Duration::from_millis(500);

/// In lockstep with a CCL, the world asks it at least this often (an operator's command
/// then takes effect within this many ticks).
pub const MAX_ROUND_GAP_TICKS: u64 = 20;
/// Shortest wall time between two `telemetry/poses` (20 Hz at most; every tick when the
/// ticks are slower).
pub const POSES_EVERY: Duration = Duration::from_millis(50);
/// How early a tick may be and still send its poses.
pub const POSES_SLACK: Duration = Duration::from_millis(10);

/// Command line of `world-sim`.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "world-sim",
    about = "The world of a fluidswarm run: terrain, bodies, sensing, radio and clock"
)]
pub struct WorldArgs {
    /// Scenario file (TOML).
    #[arg(long, value_name = "FILE")]
    pub scenario: PathBuf,
    /// Override a scenario value, `KEY=VALUE` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Run directory to write (default: runs/<run>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// How many robots to wait for before the first tick (default: robots.count).
    #[arg(long)]
    pub expect: Option<u32>,
    /// Continue the run in `--out` where a world-sim that died left it: the robots rejoin
    /// at their last position and the gap is noted in `gaps.csv`.
    #[arg(long)]
    pub resume: bool,
    /// A ccl-operator takes part in the run: in lockstep, wait for it before the first
    /// tick and run its rounds (`ccl/round`).
    #[arg(long)]
    pub ccl: bool,
    /// Lockstep: run at most this many seconds of sim time per wall second (1 = as fast
    /// as real time), to watch a run live; 0 runs as fast as the robots answer. Only
    /// wall time changes: the run stays reproducible. Real time ignores it.
    #[arg(long, default_value_t = 0.0, value_parser = parse_pace)]
    pub pace: f64,
    /// Write no `run.mcap` (the CSV files are always written).
    #[arg(long)]
    pub no_mcap: bool,
    #[command(flatten)]
    pub ros2: ros2::Ros2Args,
    #[command(flatten)]
    pub bus: BusArgs,
    /// This world-sim's part of a world split into K regions (lockstep only): `0/K` leads
    /// (joins, the CCL, recording), `R/K` for R > 0 follows it; see docs/regions.md.
    #[arg(long, value_name = "R/K")]
    pub region: Option<regions::Split>,
    /// Log to this file instead of stderr.
    #[arg(long, value_name = "FILE")]
    pub log_file: Option<PathBuf>,
}

fn parse_pace(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("`{s}`: {e}"))?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("must be a finite number ≥ 0, got {s}"))
    }
}

fn zerr(e: zenoh::Error) -> anyhow::Error {
    anyhow!("{e}")
}

/// Load the scenario named by the arguments.
pub fn load_scenario(args: &WorldArgs) -> anyhow::Result<Scenario> {
    Scenario::load(&args.scenario, &args.set).map_err(|e| anyhow!("{e}"))
}

/// Run world-sim until the scenario's duration is reached or `shutdown` fires.
pub async fn run(args: WorldArgs, shutdown: Shutdown) -> anyhow::Result<Summary> {
    let scenario = load_scenario(&args)?;
    if args.ros2.ros2 {
        ros2::check_scenario(&scenario, args.resume)?;
    }
    let split = args.region.filter(|s| s.of > 1);
    if split.is_some() {
        regions::check(&scenario, &args)?;
    }
    let keys = Keys::new(&args.bus.run).map_err(|e| anyhow!("--run: {e}"))?;
    let mut sim = Sim::new(&scenario).map_err(|e| anyhow!("{e}"))?;
    if args.ros2.ros2 {
        sim = sim.without_relay();
    }
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(keys.run()));
    let mut destroyed = BTreeSet::new();
    if let Some(split) = split.filter(|s| !s.is_lead()) {
        return follow(args, scenario, sim, split, shutdown).await;
    }
    let recorder = if args.resume {
        let resumed = Recorder::resume(&dir, &scenario)?;
        let tick = resumed.tick;
        info!(
            tick,
            t = tick as f64 * scenario.dt,
            destroyed = ?resumed.destroyed,
            "resuming the run in {}",
            dir.display()
        );
        sim.skip_to(tick);
        destroyed = resumed.destroyed;
        resumed.recorder
    } else {
        Recorder::create(&dir, &scenario)?
    };
    let recorder = if args.no_mcap {
        recorder.without_mcap()
    } else {
        recorder
    };
    let expect = args.expect.unwrap_or(scenario.robots.count);
    // Every id the run can have (a robot restarted by hand may still hold its old
    // session for a lease), the CCL and the tools.
    let mut config = session_config(&args.bus, Role::Hub)?;
    // A socket per session and per handshake in progress (size_hub): more than a default
    // soft limit of 1024 open files.
    match fluidswarm_procs::raise_open_files() {
        Ok(n) if n < 2 * fluidswarm_bus::HANDSHAKE_SLOTS as u64 => tracing::warn!(
            open_files = n,
            "the open-file limit is low for a hub: a flood of connections can exhaust it"
        ),
        Ok(_) => {}
        Err(e) => tracing::warn!("raising the open-file limit: {e}"),
    }
    let ids = scenario.id_bound().max(expect) as usize;
    size_hub(&mut config, ids + fluidswarm_scenario::ID_MARGIN as usize)?;
    let session = open_configured(&args.bus, config).await?;
    // Sessions the hub turns away (a wrong password, a flood of idle connections), in
    // the log at warn level, rate-limited.
    let refusals = tokio::spawn(fluidswarm_bus::refused::report());
    // Links zenoh closed because nothing came on them for a lease: on one host, a sign
    // of processes starved of the CPU, which otherwise only says "node gone".
    let expiries = tokio::spawn(fluidswarm_bus::expired::report());
    let mut world = World::new(&session, keys, scenario, sim, expect, shutdown, false).await?;
    // Only the world that records answers `world/state` (a split world's other regions
    // never update theirs).
    state::serve_state(&session, &world.keys, world.snapshot.clone()).await?;
    // Destroyed before a crash: refused after the resume as they were before it.
    world.destroyed = destroyed;
    if args.ccl && world.scenario.clock == ClockMode::Lockstep {
        world.ccl = Some(CclLink::default());
    }
    world.strict_join = !args.resume && world.scenario.clock == ClockMode::Lockstep;
    if let Some(split) = split {
        let grid = regions::Grid::of(&world.scenario, split.of)?;
        world.region = Some(regions::Region::declare(&session, &world.keys, split, grid).await?);
        world.answers.set_split();
    }
    world.pace = args.pace;
    if args.ros2.ros2 {
        world.place_all()?;
        world.ros2 = Some(
            ros2::Ros2Served::declare(
                &session,
                &world.keys,
                &args.ros2,
                &world.sim,
                world.rejects.clone(),
            )
            .await?,
        );
    }
    if args.resume {
        world.irreproducible("world-sim was restarted (--resume)".into());
        // The CCL's earlier admissions are not on record: its robots may come back.
        world.open_admission = true;
    }
    let result = world.run(recorder).await;
    refusals.abort();
    expiries.abort();
    let (expired, lease_ms) = fluidswarm_bus::expired::take();
    if expired > 0 {
        warn!(
            expired,
            "{} (since the last report)",
            fluidswarm_bus::expired::describe(expired, lease_ms)
        );
    }
    let refused = fluidswarm_bus::refused::take();
    if !refused.is_empty() {
        let total: u64 = refused.values().sum();
        warn!(
            refused = total,
            "the hub refused {total} session(s): {} (since the last report)",
            fluidswarm_bus::refused::describe(&refused)
        );
    }
    if let Err(e) = session.close().await {
        warn!("closing zenoh session: {e}");
    }
    result
}

/// A following region (`--region R/K`, R > 0): a session of the world's role as a client
/// of the hub, no run directory of its own; it runs until the lead ends the run.
async fn follow(
    args: WorldArgs,
    scenario: Scenario,
    sim: Sim,
    split: regions::Split,
    shutdown: Shutdown,
) -> anyhow::Result<Summary> {
    let keys = Keys::new(&args.bus.run).map_err(|e| anyhow!("--run: {e}"))?;
    let config = session_config(&args.bus, Role::Member)?;
    let session = open_configured(&args.bus, config).await?;
    let expect = args.expect.unwrap_or(scenario.robots.count);
    let grid = regions::Grid::of(&scenario, split.of)?;
    let mut world = World::new(&session, keys, scenario, sim, expect, shutdown, true).await?;
    world.region = Some(regions::Region::declare(&session, &world.keys, split, grid).await?);
    world.answers.set_split();
    info!(region = %split, "following the lead region");
    let result = world.follow().await;
    let summary = world.follower_summary(result.as_deref().unwrap_or("error"));
    if let Err(e) = session.close().await {
        warn!("closing zenoh session: {e}");
    }
    let reason = result?;
    info!(region = %split, ticks = summary.ticks, "the lead ended the run: {reason}");
    Ok(summary)
}
