//! robot-node: one robot's process running the Fluid Dynamics Layer.
//!
//! Each robot of a swarm is one `robot-node` process. It knows only what the bus tells
//! it: world-sim sends its sensor frame each tick (`robot/<id>/frame`), the node answers
//! with a motor command and the broadcast its neighbours will hear (`robot/<id>/out`),
//! and the CCL tunes it with versioned parameter sets (`ccl/params`).
//!
//! - [`Brain`] — the pure per-robot logic (also driven in-process by the oracle).
//! - [`NodeArgs`] / [`run`] — the process around it: bus wiring, liveliness, hello,
//!   watchdog and shutdown; `presence` decides from the accepted frames when to
//!   announce again.
//! - [`FieldArgs`] / `field` — field mode (`--ros2`): the same brain on a ROS 2 robot
//!   running rmw_zenoh, its odometry and scan in, a Twist out, neighbours heard
//!   directly (`field_inputs` builds the frames; docs/field.md).

mod brain;
mod field;
mod field_inputs;
mod node;
mod presence;
pub mod reach;

use std::path::PathBuf;

use anyhow::{bail, Context};
use fluidswarm_bus::{BusArgs, Shutdown};

pub use brain::Brain;
pub use field_inputs::{FieldInputs, NotReady, Odom};
pub use node::{run, ALIVE_CHECK_TIMEOUT, HELLO_PERIOD, HELLO_PERIOD_MAX, PARAMS_QUERY_TIMEOUT};

/// Command line of `robot-node`.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "robot-node",
    about = "One robot of a fluidswarm: runs the Fluid Dynamics Layer on sensor frames from the bus"
)]
pub struct NodeArgs {
    /// This robot's id (unique within the run).
    #[arg(long)]
    pub id: u32,
    /// Requested spawn position `x,y` [m]; default: the scenario's spawn position of this id.
    #[arg(long, value_name = "X,Y", value_parser = parse_point, allow_hyphen_values = true)]
    pub spawn: Option<[f64; 2]>,
    /// Scenario file giving the initial parameters and guidance (Listing 1 step 0).
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Override a scenario value, `KEY=VALUE` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE", requires = "scenario")]
    pub set: Vec<String>,
    #[command(flatten)]
    pub bus: BusArgs,
    /// How long to keep trying to reach the hub at start [s], 0 to 3600: a hub busy
    /// accepting a thousand robots, or not up yet, is waited for (zenoh's connect retry);
    /// 0 tries once. swarm-launch passes the scenario's `join_timeout_s`.
    #[arg(long, value_name = "S", default_value_t = DEFAULT_START_BUDGET_S, value_parser = parse_budget)]
    pub start_budget_s: f64,
    #[command(flatten)]
    pub field: FieldArgs,
    /// Log to this file instead of stderr.
    #[arg(long, value_name = "FILE")]
    pub log_file: Option<PathBuf>,
    /// Write FILE (empty) once joined: the session open and everything this robot
    /// declares declared. A launcher on this host paces its starts by it (`swarm-launch
    /// robots`), where the world's own count of joins is on another host.
    #[arg(long, value_name = "FILE")]
    pub ready_file: Option<PathBuf>,
}

/// Field mode: drive a ROS 2 robot (rmw_zenoh) instead of a body in world-sim.
#[derive(Debug, Clone, PartialEq, Eq, clap::Args)]
pub struct FieldArgs {
    /// Drive a ROS 2 robot on rmw_zenoh: odometry and scan in, Twist on cmd_vel out.
    #[arg(long)]
    pub ros2: bool,
    /// The robot's ROS namespace, e.g. /tb3_0 (default: none).
    #[arg(long, value_name = "NS", requires = "ros2")]
    pub namespace: Option<String>,
    /// ROS_DOMAIN_ID.
    #[arg(long, value_name = "ID", default_value_t = 0, requires = "ros2")]
    pub domain: u32,
    /// Read geometry_msgs/PoseStamped on `pose` instead of nav_msgs/Odometry on `odom`.
    #[arg(long, requires = "ros2")]
    pub pose_topic: bool,
    /// Publish geometry_msgs/TwistStamped (as Jazzy's nav2 does) instead of Twist.
    #[arg(long, requires = "ros2")]
    pub twist_stamped: bool,
    /// Command a zero Twist when odometry or scan is older than this [ms].
    #[arg(long, value_name = "MS", default_value_t = 500, requires = "ros2")]
    pub stale_ms: u64,
}

/// The start-up budget when none is given [s]: the scenario format's default
/// `join_timeout_s`, as long as a world waits for its robots.
pub const DEFAULT_START_BUDGET_S: f64 = 30.0;

fn parse_budget(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|e| format!("`{s}`: {e}"))?;
    let max = fluidswarm_bus::MAX_START_BUDGET_S;
    if v.is_finite() && (0.0..=max).contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "must be a number of seconds from 0 to {max}, got {s}"
        ))
    }
}

impl NodeArgs {
    /// The session configuration of a robot: a lean client that keeps trying to reach
    /// its hub for `--start-budget-s`.
    pub fn session_config(&self) -> anyhow::Result<zenoh::Config> {
        let mut config = fluidswarm_bus::session_config(&self.bus, fluidswarm_bus::Role::Member)?;
        fluidswarm_bus::lean_client(&mut config)?;
        // Time for the hub to answer whether it hears us (`reach`).
        fluidswarm_bus::set_defaults(
            &mut config,
            &[(
                "routing/interests/timeout",
                &reach::INTERESTS_TIMEOUT_MS.to_string(),
            )],
        )?;
        fluidswarm_bus::start_budget(
            &mut config,
            std::time::Duration::from_secs_f64(self.start_budget_s),
        )?;
        Ok(config)
    }

    /// Open the robot's session ([`NodeArgs::session_config`]), saying in the error how
    /// long it tried.
    pub async fn open_session(&self) -> anyhow::Result<zenoh::Session> {
        let config = self.session_config()?;
        fluidswarm_bus::open_configured(&self.bus, config)
            .await
            .with_context(|| {
                format!(
                    "the hub did not take this robot within its start-up budget of {} s (--start-budget-s)",
                    self.start_budget_s
                )
            })
    }
}

/// Parse `x,y` into a finite point (shared with the operator console).
pub use fluidswarm_scenario::parse_point;

/// What the robot starts with (Listing 1 step 0).
#[derive(Debug, Clone, PartialEq)]
pub struct InitialSetup {
    pub params: fluidswarm_fdl::FluidParams,
    pub guidance: fluidswarm_fdl::Guidance,
    pub spawn: [f64; 2],
    /// A unicycle body's limits (`robots.model`); `None` for a point.
    pub body: Option<fluidswarm_drive::Unicycle>,
}

/// The initial parameters, guidance and spawn request: from the scenario (with `--set`)
/// if given, else the layer's defaults without guidance; `--spawn` wins over the
/// scenario's placement.
pub fn initial_setup(args: &NodeArgs) -> anyhow::Result<InitialSetup> {
    let Some(path) = &args.scenario else {
        let spawn = args
            .spawn
            .context("--spawn X,Y is required when no --scenario is given")?;
        return Ok(InitialSetup {
            params: fluidswarm_fdl::FluidParams::default(),
            guidance: fluidswarm_fdl::Guidance::None,
            spawn,
            body: None,
        });
    };
    let scenario = fluidswarm_scenario::Scenario::load(path, &args.set)
        .with_context(|| format!("loading scenario {}", path.display()))?;
    let spawn = match args.spawn {
        Some(p) => p,
        None => {
            let spawns = scenario.spawn_positions();
            *spawns.get(args.id as usize).with_context(|| {
                format!(
                    "scenario {} places {} robots, none with id {}; give --spawn",
                    path.display(),
                    spawns.len(),
                    args.id
                )
            })?
        }
    };
    Ok(InitialSetup {
        params: scenario.robot_params(args.id),
        guidance: scenario.guidance(),
        spawn,
        body: scenario.body_of(args.id),
    })
}

/// The whole process after argument parsing: a small multi-thread runtime (zenoh needs
/// one; one worker is plenty for a robot), Ctrl-C/SIGTERM wired to [`Shutdown`], then
/// [`run`].
/// The node's zenoh runtime (`ZENOH_RUNTIME`, RON): one receive worker, on which a
/// frame is decoded and answered, and one worker for everything else. The sender runs
/// apart from the receiver on purpose: an answer put while the send queue is full
/// waits for the sender, which must then be free to drain it.
pub const ZENOH_RUNTIME: &str = "(rx: (worker_threads: 1), app: (worker_threads: 1), \
     tx: (handover: app), acc: (handover: app), net: (handover: app))";

pub fn run_blocking(args: NodeArgs) -> anyhow::Result<()> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("robot-node")
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    // Spawned onto the worker rather than polled by `block_on`: the worker drives the
    // timers and the signals, so a wake-up of the node's loop is one thread switch, not
    // the worker waking the main thread each time (measured: 5 600 switches a second over
    // 300 robots in lockstep, docs/performance.md).
    let node = rt.spawn(async move {
        let shutdown = Shutdown::new();
        shutdown
            .listen_for_signals()
            .context("installing signal handlers")?;
        if args.field.ros2 {
            field::run(args, shutdown).await
        } else {
            run(args, shutdown).await
        }
    });
    match rt.block_on(node) {
        Ok(result) => result,
        Err(e) => bail!("the node's task ended abnormally: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[test]
    fn parses_points() {
        assert_eq!(parse_point("1.5,-2"), Ok([1.5, -2.0]));
        assert_eq!(parse_point(" 0 , 3 "), Ok([0.0, 3.0]));
        assert!(parse_point("1").is_err());
        assert!(parse_point("nan,1").is_err());
        assert!(parse_point("1,x").is_err());
    }

    #[test]
    fn parses_the_command_line() -> anyhow::Result<()> {
        let a = NodeArgs::try_parse_from([
            "robot-node",
            "--id",
            "4",
            "--spawn",
            "-1,2",
            "--run",
            "r",
            "--connect",
            "tcp/127.0.0.1:7000",
        ])?;
        assert_eq!(a.id, 4);
        assert_eq!(a.spawn, Some([-1.0, 2.0]));
        assert_eq!(a.bus.run, "r");
        let s = initial_setup(&a)?;
        assert_eq!(s.spawn, [-1.0, 2.0]);
        assert_eq!(s.guidance, fluidswarm_fdl::Guidance::None);
        // --set needs a scenario to apply to.
        assert!(NodeArgs::try_parse_from(["robot-node", "--id", "1", "--set", "a=1"]).is_err());
        // No scenario and no spawn: nothing to ask the world for.
        let a = NodeArgs::try_parse_from(["robot-node", "--id", "1"])?;
        assert!(initial_setup(&a).is_err());
        Ok(())
    }

    #[test]
    fn the_hub_gets_time_to_answer_whether_it_hears_us_unless_the_file_says_otherwise(
    ) -> anyhow::Result<()> {
        use std::time::Duration;
        let a = NodeArgs::try_parse_from(["robot-node", "--id", "4", "--spawn", "0,0"])?;
        let c = a.session_config()?;
        assert_eq!(node::interests_timeout(&c), Duration::from_secs(40));
        let wait = reach::probe_timeout(node::interests_timeout(&c));
        assert_eq!(wait, Duration::from_secs(20));
        let dir = std::env::temp_dir().join(format!("robot-node-int-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let file = dir.join("z.json5");
        std::fs::write(&file, "{ routing: { interests: { timeout: 8000 } } }")?;
        let p = file.to_string_lossy().into_owned();
        let a = NodeArgs::try_parse_from([
            "robot-node",
            "--id",
            "4",
            "--spawn",
            "0,0",
            "--zenoh-config",
            &p,
        ])?;
        let c = a.session_config()?;
        assert_eq!(node::interests_timeout(&c), Duration::from_secs(8));
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn scenario_gives_parameters_guidance_and_spawn() -> anyhow::Result<()> {
        let dir = std::env::temp_dir().join(format!("robot-node-scn-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let path = dir.join("s.toml");
        std::fs::write(
            &path,
            r#"
duration = 10.0
[world]
bounds = [0.0, 0.0, 10.0, 10.0]
[robots]
count = 2
placement = { kind = "list", points = [[1.0, 2.0], [3.0, 4.0]] }
[fluid]
mass = 2.0
[guidance]
mode = "target"
target = [9.0, 9.0]
"#,
        )?;
        let p = path.to_string_lossy().into_owned();
        let base = ["robot-node", "--id", "1", "--scenario", &p];
        let s = initial_setup(&NodeArgs::try_parse_from(base)?)?;
        assert_eq!(s.spawn, [3.0, 4.0]);
        assert_eq!(s.params.mass, 2.0);
        assert!(matches!(
            s.guidance,
            fluidswarm_fdl::Guidance::Target {
                point: [9.0, 9.0],
                ..
            }
        ));

        // --set reaches the scenario; --spawn wins over its placement.
        let args = [&base[..], &["--set", "fluid.mass=3", "--spawn", "0,0"]].concat();
        let s = initial_setup(&NodeArgs::try_parse_from(args)?)?;
        assert_eq!((s.params.mass, s.spawn), (3.0, [0.0, 0.0]));

        // An id the scenario does not place, and a bad override, are errors.
        let args = ["robot-node", "--id", "5", "--scenario", &p];
        let e = format!(
            "{:#}",
            initial_setup(&NodeArgs::try_parse_from(args)?)
                .err()
                .unwrap_or_else(|| anyhow::anyhow!(""))
        );
        assert!(e.contains("--spawn"), "{e}");
        let args = [&base[..], &["--set", "fluid.no_such_key=1"]].concat();
        assert!(initial_setup(&NodeArgs::try_parse_from(args)?).is_err());
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }
}
