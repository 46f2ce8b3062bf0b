//! `swarm-launch robots`: this host's share of a run's robot-node processes, against a
//! router (or a world-sim hub) on another host. The same supervision as `run`: every
//! robot in its own process group with a parent-death signal, SIGINT/SIGTERM stops them
//! cleanly, and the command exits once they all left (they leave on `world/end`). With
//! `--name` it is also the host's agent ([`crate::host_agent`]): it starts the robots the
//! CCL injects on this host, and runs until the run ends.
//!
//! Its robots are started as `run` starts them, through the same [`Pacer`]: at most
//! `--start-window` started and not yet in. The world's count of joins is on another
//! host, so a robot here is in once it says it joined (robot-node `--ready-file`, written
//! when its session is open and its declarations are made) or once its process exited.
//! In lockstep no robot leaves before every robot joined unless the run ended (a join
//! that failed, a shutdown), so a robot that left cleanly before the last was started
//! stops the start: the rest are reported as not started.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail};
use fluidswarm_access::{parse_ids, AccessDir};
use fluidswarm_bus::{decode_payload, BusArgs, RejectLog, Role as BusRole, Shutdown};
use fluidswarm_protocol::{encode, DeployReply, DeployRequest, HostName, Keys, Role, RunEnd};

use crate::access::AccessArgs;
use crate::host_agent::decide;
use crate::setup::{find_binary, Pacer, Setup};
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
    /// Serve as this host's agent under this name: start the robots the CCL injects
    /// here (`swarm-launch world --deploy-hosts NAME,...`), until the run ends.
    #[arg(long, value_name = "NAME")]
    pub name: Option<String>,
    /// Robots started and not yet joined at most [1, 10000], as `run --start-window`:
    /// the next starts when a robot wrote its ready file (or exited).
    #[arg(long, value_name = "N", default_value_t = crate::DEFAULT_START_WINDOW,
          value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub start_window: u32,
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

/// What each process is given to join: its own credentials from the bundle, or the
/// base configuration without access control.
struct Creds {
    bundle: Option<AccessDir>,
    base: Option<PathBuf>,
}

fn config_flag(p: &std::path::Path) -> Vec<String> {
    vec!["--zenoh-config".to_string(), p.display().to_string()]
}

impl Creds {
    fn new(args: &RobotsArgs) -> anyhow::Result<Creds> {
        match (&args.access.access, args.access.no_access) {
            (Some(dir), _) => {
                if args.access.zenoh_config.is_some() {
                    bail!("--zenoh-config is baked into the bundle's files when the access directory is made; it cannot be added with --access");
                }
                Ok(Creds {
                    bundle: Some(AccessDir::open(dir)?),
                    base: None,
                })
            }
            (None, true) => Ok(Creds {
                bundle: None,
                base: args.access.zenoh_config.clone(),
            }),
            (None, false) => bail!(
                "pass --access DIR with this host's bundle (`swarm-launch access bundle … --ids {}`), or --no-access",
                args.ids
            ),
        }
    }

    /// robot-node `id`'s configuration flags.
    fn robot(&self, id: u32) -> anyhow::Result<Vec<String>> {
        match &self.bundle {
            Some(b) => Ok(config_flag(&b.config(Role::Robot(id))?)),
            None => Ok(self.base.as_deref().map(config_flag).unwrap_or_default()),
        }
    }

    /// The robot ids this host holds credentials for (None: no access control).
    fn held(&self) -> Option<Vec<u32>> {
        self.bundle.as_ref().map(|b| b.manifest().robots.clone())
    }

    /// The agent's own configuration file.
    fn agent(&self, name: HostName) -> anyhow::Result<Option<PathBuf>> {
        match &self.bundle {
            Some(b) => Ok(Some(b.config(Role::Host(name))?)),
            None => Ok(self.base.clone()),
        }
    }
}

/// Where robot-node `id` says it joined (`--ready-file`).
fn ready_file(setup: &Setup, id: u32) -> PathBuf {
    setup.logs.join(format!("robot-{id}.ready"))
}

/// This host's robot-node processes.
struct Fleet<'a> {
    setup: &'a Setup,
    node_bin: &'a std::path::Path,
    connect: &'a [String],
    children: Children,
    /// Child index → robot id.
    index: BTreeMap<usize, u32>,
    /// Robots the pacer started that are not in yet (child index, id), and how many are.
    in_flight: Vec<(usize, u32)>,
    settled: u32,
}

impl Fleet<'_> {
    /// Start robot-node `id` (at `spawn`, for an injected one) with `creds`; its pid.
    fn start(
        &mut self,
        id: u32,
        spawn_at: Option<[f64; 2]>,
        creds: Vec<String>,
    ) -> anyhow::Result<u32> {
        let mut a = self.setup.robot_args(id, self.connect);
        if let Some([x, y]) = spawn_at {
            a.extend(["--spawn".to_string(), format!("{x},{y}")]);
        }
        // An earlier run's file in the same directory says nothing of this robot.
        let ready = ready_file(self.setup, id);
        let _ = std::fs::remove_file(&ready);
        a.extend(["--ready-file".to_string(), ready.display().to_string()]);
        a.extend(creds);
        self.index.insert(self.children.procs.len(), id);
        let p = spawn(
            &format!("robot-node {id}"),
            self.node_bin,
            &a,
            &self.setup.robot_log(id),
        )?;
        let pid = p.pid();
        self.children.push(p);
        Ok(pid)
    }

    /// Start the robots `pacer` lets go now, given how many of those it started are in:
    /// joined (their ready file is there) or exited (never in flight again). The ids
    /// started.
    fn start_due(&mut self, pacer: &mut Pacer, creds: &Creds) -> anyhow::Result<Vec<u32>> {
        let before = self.in_flight.len();
        let (procs, setup) = (&mut self.children.procs, self.setup);
        self.in_flight.retain(|&(i, id)| {
            let joined = std::fs::symlink_metadata(ready_file(setup, id)).is_ok();
            !(joined || procs[i].poll().is_some())
        });
        self.settled += (before - self.in_flight.len()) as u32;
        let due = pacer.due(self.settled).to_vec();
        for &id in &due {
            let i = self.children.procs.len();
            self.start(id, None, creds.robot(id)?)?;
            self.in_flight.push((i, id));
        }
        Ok(due)
    }

    /// Whether a robot exited with success: it heard the run end (or its stop).
    fn left_cleanly(&mut self) -> bool {
        self.children
            .procs
            .iter_mut()
            .any(|p| p.poll().is_some_and(|s| s.success()))
    }

    fn running(&mut self) -> BTreeSet<u32> {
        let index = &self.index;
        self.children
            .procs
            .iter_mut()
            .enumerate()
            .filter_map(|(i, p)| p.poll().is_none().then(|| index[&i]))
            .collect()
    }

    /// Carry out (or refuse) the CCL's request to start a robot here.
    fn deploy(
        &mut self,
        req: &DeployRequest,
        bound: u32,
        held: Option<&[u32]>,
        creds: &Creds,
    ) -> DeployReply {
        let running = self.running();
        let started = decide(req, bound, held, &running).and_then(|()| {
            let c = creds.robot(req.id).map_err(|e| format!("{e:#}"))?;
            self.start(req.id, Some(req.spawn), c)
                .map_err(|e| format!("{e:#}"))
        });
        match started {
            Ok(pid) => {
                tracing::info!(robot = req.id, pid, "started an injected robot-node");
                DeployReply::started(req.id, pid)
            }
            Err(why) => {
                tracing::warn!(robot = req.id, "refused to start an injected robot: {why}");
                DeployReply::refused(req.id, &why)
            }
        }
    }
}

/// Start this host's robots and supervise them until they all left or `shutdown`.
pub async fn robots(args: RobotsArgs, shutdown: Shutdown) -> anyhow::Result<RobotsEnd> {
    let ids = parse_ids(&args.ids)?;
    let bundle_run = match &args.access.access {
        Some(d) => Some(AccessDir::open(d)?.manifest().run.clone()),
        None => None,
    };
    let sets = crate::setup::overrides(&args.set, args.seed);
    let run = args.run.clone().or(bundle_run);
    let Some(run_name) = run.clone() else {
        bail!("pass --run NAME (the run's name on the world host)");
    };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&run_name));
    let setup = Setup::new(&args.scenario, sets, Some(out), run, None)?;
    setup.check_bus_size()?;
    let bound = setup.scenario.id_bound();
    if let Some(id) = ids.iter().find(|&&id| id >= bound) {
        bail!("robot id {id} is beyond this scenario's ids (below {bound}: robots.count + deployment budget + 64)");
    }
    let creds = Creds::new(&args)?;
    if let Some(b) = &creds.bundle {
        b.require(&setup.run, ids.iter().copied())?;
    }
    let name = args
        .name
        .as_deref()
        .map(|n| HostName::new(n).map_err(|e| anyhow!("--name: {e}")))
        .transpose()?;
    let node_bin = find_binary(&args.bin_dir, "robot-node")?;
    setup.create_logs()?;
    let connect: Vec<String> = args.connect.iter().cloned().collect();
    let mut fleet = Fleet {
        setup: &setup,
        node_bin: &node_bin,
        connect: &connect,
        children: Children::default(),
        index: BTreeMap::new(),
        in_flight: Vec::new(),
        settled: 0,
    };
    let mut pacer = Pacer::new(ids.clone(), args.start_window);
    fleet.start_due(&mut pacer, &creds)?;
    let lockstep = setup.scenario.clock == fluidswarm_scenario::ClockMode::Lockstep;
    // The robots left unstarted because the run ended first.
    let mut not_started: Option<Vec<u32>> = None;
    // The agent's session, if this host takes injected robots.
    let agent = match name {
        Some(name) => {
            let bus = BusArgs {
                run: setup.run.clone(),
                connect: connect.clone(),
                zenoh_config: creds.agent(name)?,
                ..BusArgs::default()
            };
            // Reconnected on the robots' schedule (their start-up budget and zenoh's
            // connect retry): an agent back later than its robots after a lost link can
            // miss `world/end` and wait for ever.
            let mut config = fluidswarm_bus::session_config(&bus, BusRole::Member)?;
            fluidswarm_bus::start_budget(
                &mut config,
                Duration::from_secs_f64(
                    setup
                        .scenario
                        .join_timeout_s
                        .min(fluidswarm_bus::MAX_START_BUDGET_S),
                ),
            )?;
            let session = fluidswarm_bus::open_configured(&bus, config).await?;
            let keys = Keys::new(&setup.run).map_err(|e| anyhow!("{e}"))?;
            let deploy = session
                .declare_queryable(keys.host_deploy(name))
                .await
                .map_err(|e| anyhow!("declaring {}: {e}", keys.host_deploy(name)))?;
            let end = session
                .declare_subscriber(keys.world_end())
                .await
                .map_err(|e| anyhow!("subscribing to {}: {e}", keys.world_end()))?;
            tracing::info!(host = %name, "host agent serving {}", keys.host_deploy(name));
            Some((session, deploy, end))
        }
        None => None,
    };
    let held = creds.held();
    let rejects = RejectLog::new();
    if !args.quiet {
        eprintln!(
            "starting {} robot-node(s) of run `{}` ({}), at most {} not yet joined; logs in {}",
            ids.len(),
            setup.run,
            args.ids,
            args.start_window,
            setup.logs.display()
        );
    }
    let started = Instant::now();
    // When the run's end was heard (agent only): the robots leave on it too.
    let mut ended: Option<Instant> = None;
    let stopped = loop {
        if not_started.is_none() {
            fleet.start_due(&mut pacer, &creds)?;
            if lockstep && !pacer.done() && fleet.left_cleanly() {
                tracing::warn!(
                    not_started = pacer.rest().len(),
                    "a robot left before every robot here was started: the run ended"
                );
                not_started = Some(pacer.rest().to_vec());
            }
        }
        let started = pacer.done() || not_started.is_some();
        let all_left = started && fleet.children.running() == 0;
        // Without an agent the robots are the whole job; an agent waits for the run's
        // end, since the CCL may still inject, then gives its robots a moment to leave.
        match (&agent, ended) {
            (None, _) if all_left => break false,
            (Some(_), Some(_)) if all_left => break false,
            (Some(_), Some(at)) if at.elapsed() > Duration::from_secs(5) => {
                fleet.children.stop_all(Duration::from_secs(2)).await;
                break false;
            }
            _ => {}
        }
        if shutdown.is_triggered() {
            break true;
        }
        // While robots are still to start, look at their joins more often.
        let nap = if started { 200 } else { 20 };
        let tick = tokio::time::sleep(Duration::from_millis(nap));
        match &agent {
            Some((_, deploy, end)) => tokio::select! {
                _ = tick => {}
                _ = shutdown.recv() => {}
                q = deploy.recv_async() => match q {
                    Ok(q) => {
                        let reply = match q.payload().map(decode_payload::<DeployRequest>) {
                            Some(Ok(req)) => Some(fleet.deploy(&req, bound, held.as_deref(), &creds)),
                            Some(Err(e)) => {
                                rejects.reject("deploy", e.kind(), &e);
                                None
                            }
                            None => {
                                rejects.reject("deploy", "empty", &"request without payload");
                                None
                            }
                        };
                        if let Some(r) = reply {
                            if let Err(e) = q.reply(q.key_expr().clone(), encode(&r)).await {
                                tracing::warn!("answering a deploy request: {e}");
                            }
                        }
                    }
                    Err(e) => bail!("the deploy queryable closed: {e}"),
                },
                s = end.recv_async() => match s {
                    Ok(s) => match decode_payload::<RunEnd>(s.payload()) {
                        Ok(e) if ended.is_none() => {
                            tracing::info!(reason = %e.reason, "the run ended");
                            ended = Some(Instant::now());
                        }
                        Ok(_) => {}
                        Err(e) => rejects.reject("end", e.kind(), &e),
                    },
                    Err(e) => bail!("the run-end subscription closed: {e}"),
                },
            },
            None => tokio::select! {
                _ = tick => {}
                _ = shutdown.recv() => {}
            },
        }
    };
    let mut children = fleet.children;
    let index = fleet.index;
    if stopped {
        children.stop_all(Duration::from_secs(3)).await;
    }
    if let Some((session, ..)) = agent {
        if let Err(e) = session.close().await {
            tracing::debug!("closing the agent's session: {e}");
        }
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
    for id in not_started.unwrap_or_default() {
        let why = "not started: the run ended before its turn".to_string();
        end.failed.insert(id, why);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The robot ids of the children running, in start order.
    fn started(fleet: &Fleet) -> Vec<u32> {
        (0..fleet.children.procs.len())
            .map(|i| fleet.index[&i])
            .collect()
    }

    #[test]
    fn this_hosts_robots_start_a_window_ahead_of_their_joins() {
        let dir = std::env::temp_dir().join(format!("fluidswarm-robots-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let scenario = crate::bench::bench_scenario(&dir, 8, "lockstep", 1.0).expect("scenario");
        let setup =
            Setup::new(&scenario, Vec::new(), Some(dir.join("run")), None, None).expect("setup");
        setup.create_logs().expect("logs");
        // Stands in for robot-node: it never joins by itself.
        let node = dir.join("robot-node");
        let script = "#!/bin/sh\nprintf '%s\\n' \"$@\" > \"$0.$$.args\"\nexec sleep 60\n";
        std::fs::write(&node, script).expect("script");
        let exec = <std::fs::Permissions as std::os::unix::fs::PermissionsExt>::from_mode(0o755);
        std::fs::set_permissions(&node, exec).expect("chmod");
        // A ready file an earlier run left does not count for this one.
        std::fs::write(ready_file(&setup, 9), "").expect("stale");
        let creds = Creds {
            bundle: None,
            base: None,
        };
        let mut fleet = Fleet {
            setup: &setup,
            node_bin: &node,
            connect: &[],
            children: Children::default(),
            index: BTreeMap::new(),
            in_flight: Vec::new(),
            settled: 0,
        };
        let mut pacer = Pacer::new(vec![2, 5, 9, 11, 12], 2);
        assert_eq!(fleet.start_due(&mut pacer, &creds).expect("start"), [2, 5]);
        // Nobody joined: nobody more, however often it looks.
        for _ in 0..3 {
            assert!(fleet
                .start_due(&mut pacer, &creds)
                .expect("start")
                .is_empty());
        }
        assert_eq!(started(&fleet), [2, 5]);
        // Each robot is told where to say it joined.
        let args = dir.join(format!("robot-node.{}.args", fleet.children.procs[0].pid()));
        let deadline = Instant::now() + Duration::from_secs(10);
        while !std::fs::read_to_string(&args).is_ok_and(|a| a.ends_with('\n')) {
            assert!(Instant::now() < deadline, "the stand-in never ran");
            std::thread::sleep(Duration::from_millis(10));
        }
        let args = std::fs::read_to_string(&args).expect("args");
        let ready = ready_file(&setup, 2).display().to_string();
        assert!(args.contains(&format!("--ready-file\n{ready}\n")), "{args}");
        // Robot 2 joined: one more, robot 9, whose stale file was cleared.
        std::fs::write(ready_file(&setup, 2), "").expect("ready");
        assert_eq!(fleet.start_due(&mut pacer, &creds).expect("start"), [9]);
        assert!(fleet
            .start_due(&mut pacer, &creds)
            .expect("start")
            .is_empty());
        // Robot 5 exited without joining: it is no longer in flight either (and, killed,
        // it did not leave cleanly: the run goes on).
        fleet.children.procs[1].kill();
        assert!(!fleet.left_cleanly());
        assert_eq!(fleet.start_due(&mut pacer, &creds).expect("start"), [11]);
        assert!(!pacer.done());
        std::fs::write(ready_file(&setup, 9), "").expect("ready");
        std::fs::write(ready_file(&setup, 11), "").expect("ready");
        assert_eq!(fleet.start_due(&mut pacer, &creds).expect("start"), [12]);
        assert!(pacer.done());
        assert_eq!(started(&fleet), [2, 5, 9, 11, 12]);
        drop(fleet);
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
