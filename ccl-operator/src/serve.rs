//! `ccl-operator serve`: the CCL service on the bus.
//!
//! - holds the [`ParamState`], publishes every new version on `ccl/params` (and again
//!   every [`REPUBLISH`], so a robot that started while the operator was down catches
//!   up) and answers the `ccl/params` queryable with the current set;
//! - answers JSON commands on `ccl/command`;
//! - makes its decisions ([`crate::rounds`]: `[[ccl.at]]` changes, adaptive deployment
//!   with [`crate::deploy`]) — in lockstep when world-sim asks on `ccl/round` at the ticks
//!   the last decision named, in real time on world-sim's `world/state` snapshots — and
//!   starts the robot-node processes it injects;
//! - follows every robot's `robot/<id>/out` (the applied `param_version`), the liveliness
//!   tokens and `telemetry/metrics` for `status`;
//! - persists its state ([`crate::persisted`]: JSON, atomically and durably) after every
//!   change and resumes from it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context};
use fluidswarm_bus::{
    decode_payload, open_session, payload_within, BusArgs, RejectLog, Role, Shutdown,
};
use fluidswarm_protocol::{
    encode, Applied, CclCommand, CclDecision, CclRound, HostName, Keys, MetricsSample, ParamSet,
    ParamStamp, RunEnd, WorldState, MAX_COMMAND_BYTES, MAX_MESSAGE_BYTES, MAX_WORLD_STATE_BYTES,
};
use fluidswarm_scenario::{ClockMode, DeploymentMode, Scenario};
use serde_json::{json, Value};
use zenoh::handlers::{FifoChannel, RingChannel};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::query::Query;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Session;

use crate::children::{Children, Spawner};
use crate::heard::Heard;
use crate::persisted::Persisted;
use crate::quorum::majority_past;
use crate::rounds::{refuse, Ccl, CclState, Decision};
use crate::seal::Sealer;
use crate::state::params_to_json;
use crate::world_clock::WorldClock;

/// The current set is published again this often, whether it changed or not.
pub const REPUBLISH: Duration = Duration::from_secs(1);
/// world-sim is asked for its snapshot this often in real time, where the CCL decides
/// on it.
pub const WORLD_POLL: Duration = Duration::from_millis(50);
/// And this often in lockstep, where every round brings the state the CCL decides on
/// (at least every `MAX_ROUND_GAP_TICKS`) and the snapshot only keeps `status` fresh
/// between rounds. At 20 Hz it was 20 JSON snapshots of every body a second, encoded by
/// world-sim and parsed here, for nothing the CCL decides.
pub const LOCKSTEP_WORLD_POLL: Duration = Duration::from_secs(1);
/// A robot whose output is older than this is not counted as following.
pub(crate) const HEARD_WITHIN: Duration = Duration::from_secs(2);

/// Command line of `ccl-operator serve`.
#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    /// Scenario file (TOML): initial parameters, `[[ccl.at]]`, `[ccl.deployment]`.
    #[arg(long, value_name = "FILE")]
    pub scenario: PathBuf,
    /// Override a scenario value, `KEY=VALUE` (repeatable); passed on to injected robots.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Run directory: the state file `ccl-state.json` and injected robots' `logs/`
    /// (default: runs/<run>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// State file (default: <out>/ccl-state.json). Resumed from when it exists.
    #[arg(long, value_name = "FILE")]
    pub state: Option<PathBuf>,
    /// robot-node binary for injection (default: next to this binary).
    #[arg(long, value_name = "FILE")]
    pub robot_node: Option<PathBuf>,
    /// Directory of robots' own zenoh configurations (`robot-<id>.json5`, from an access
    /// directory): an injected robot gets its own credentials, never the operator's.
    #[arg(long, value_name = "DIR")]
    pub robot_configs: Option<PathBuf>,
    /// Robot hosts whose agents start the robots it injects (`swarm-launch robots
    /// --name NAME`), asked in this order; without it it starts them itself.
    #[arg(long, value_delimiter = ',', value_name = "NAME,...")]
    pub deploy_hosts: Vec<String>,
    /// The run's seal key (an access directory's `ccl.seal`, 0600): every set published
    /// is sealed with it, and a robot's report of a stamp it does not seal is refused
    /// (docs/reliability.md). Without it the key is derived from the run name.
    #[arg(long, value_name = "FILE")]
    pub seal_key: Option<PathBuf>,
    #[command(flatten)]
    pub bus: BusArgs,
    /// Log to this file instead of stderr.
    #[arg(long, value_name = "FILE")]
    pub log_file: Option<PathBuf>,
}

fn zerr(e: zenoh::Error) -> anyhow::Error {
    anyhow!("{e}")
}

/// What the operator knows of the robots. Keyed by ids below the scenario's
/// [`Scenario::id_bound`] only, so no map outgrows the run's robots.
#[derive(Debug, Default)]
struct Monitor {
    alive: BTreeSet<u32>,
    /// Applied parameter set of each robot and when it was last heard.
    applied: BTreeMap<u32, (ParamStamp, Instant)>,
    metrics: Option<MetricsSample>,
    world: Option<WorldState>,
    /// The set being propagated and when it was published.
    propagating: Option<(ParamStamp, Instant)>,
    /// (version, ms until every following robot ran it) of the last completed one.
    last_propagation: Option<(u64, f64)>,
}

impl Monitor {
    /// Whether set `pv` has reached every live robot: how many run it, and when the last
    /// of them was heard running it. A robot alive but never heard has not got it yet; one
    /// heard before but silent for [`HEARD_WITHIN`] (frozen) is not waited for.
    fn propagated(&self, pv: ParamStamp, now: Instant) -> Option<(usize, Instant)> {
        let mut running = 0;
        let mut reached = None::<Instant>;
        for id in &self.alive {
            match self.applied.get(id) {
                None => return None,
                Some((v, at)) if *v >= pv => {
                    running += 1;
                    reached = Some(reached.map_or(*at, |r| r.max(*at)));
                }
                Some((_, at)) if now.saturating_duration_since(*at) <= HEARD_WITHIN => return None,
                Some(_) => {}
            }
        }
        Some((running, reached?))
    }

    fn following(&self, now: Instant) -> Vec<u32> {
        self.applied
            .iter()
            .filter(|(id, (_, at))| {
                self.alive.contains(id) && now.saturating_duration_since(*at) <= HEARD_WITHIN
            })
            .map(|(id, _)| *id)
            .collect()
    }
}

struct Operator {
    keys: Keys,
    scenario: Scenario,
    scenario_path: PathBuf,
    sets: Vec<String>,
    bus: BusArgs,
    state_path: PathBuf,
    logs: PathBuf,
    node_bin: PathBuf,
    robot_configs: Option<PathBuf>,
    deploy_hosts: Vec<HostName>,
    session: Session,
    ccl: Ccl,
    mon: Monitor,
    /// Outputs folded in by the output subscriber's callback.
    heard: Arc<Heard>,
    children: Children,
    spawner: Spawner,
    /// Shared with the `world/state` poller.
    rejects: Arc<RejectLog>,
    /// Robot ids at or above this are refused.
    id_bound: u32,
    /// The set last put on the bus.
    published: ParamStamp,
    /// Lockstep: decisions only in world-sim's rounds on `ccl/round`.
    lockstep: bool,
    /// Seals the sets published (shared with the applied-set subscriber, which checks).
    sealer: Arc<Sealer>,
}

/// The run directory `out`, and the state file's directory when `--state` puts it
/// elsewhere: each created 0700, or taken up only if it is this user's private directory
/// ([`fluidswarm_procs::private::dir`]); anything else is refused with its path and what
/// is wrong, before anything is read, written or started. (swarm-launch has made and
/// checked `out` already; a `ccl-operator serve` of its own makes it here.)
fn run_dirs(out: &Path, state: &Path) -> anyhow::Result<()> {
    fluidswarm_procs::private::dir(out).context("the run directory (--out)")?;
    if let Some(dir) = state
        .parent()
        .filter(|d| !d.as_os_str().is_empty() && *d != out)
    {
        fluidswarm_procs::private::dir(dir).context("the state file's directory (--state)")?;
    }
    Ok(())
}

/// Run the service until the run ends or `shutdown` fires.
pub async fn serve(args: ServeArgs, shutdown: Shutdown) -> anyhow::Result<()> {
    let keys =
        Keys::new(&args.bus.run).map_err(|e| anyhow!("invalid --run `{}`: {e}", args.bus.run))?;
    let scenario = Scenario::load(&args.scenario, &args.set).map_err(|e| anyhow!("{e}"))?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(keys.run()));
    let state_path = args
        .state
        .clone()
        .unwrap_or_else(|| out.join("ccl-state.json"));
    run_dirs(&out, &state_path)?;
    let logs = out.join("logs");
    let node_bin = match &args.robot_node {
        Some(p) => p.clone(),
        None => std::env::current_exe()
            .context("locating ccl-operator")?
            .with_file_name("robot-node"),
    };
    let p = match Persisted::load_or_set_aside(&state_path)? {
        Some(p) => {
            tracing::info!(
                version = p.params.version,
                injected = p.deploy.spent,
                "resuming from {}",
                state_path.display()
            );
            if p.run != keys.run() {
                tracing::warn!(
                    "the state file is of run `{}`, this is `{}`",
                    p.run,
                    keys.run()
                );
            }
            p
        }
        None => Persisted::new(keys.run(), CclState::initial(&scenario)),
    };
    let deploy_hosts = args
        .deploy_hosts
        .iter()
        .map(|h| HostName::new(h).map_err(|e| anyhow!("--deploy-hosts: {e}")))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let sealer = Arc::new(match &args.seal_key {
        Some(path) => Sealer::from_file(path, keys.run())?,
        None => {
            tracing::info!(
                "no --seal-key: parameter stamps are sealed with a key derived from the run name"
            );
            Sealer::unkeyed(keys.run())
        }
    });
    let session = open_session(&args.bus, Role::Member).await?;
    let lockstep = scenario.clock == ClockMode::Lockstep;
    let id_bound = scenario.id_bound();
    let mut op = Operator {
        keys,
        ccl: Ccl::new(&scenario, p.into_state()),
        scenario,
        scenario_path: args.scenario.clone(),
        sets: args.set.clone(),
        bus: args.bus.clone(),
        state_path,
        logs,
        node_bin,
        robot_configs: args.robot_configs.clone(),
        deploy_hosts,
        session: session.clone(),
        mon: Monitor::default(),
        heard: Arc::default(),
        children: Children::default(),
        spawner: Spawner::new()?,
        rejects: Arc::new(RejectLog::new()),
        id_bound,
        published: ParamStamp::default(),
        lockstep,
        sealer,
    };
    // Logged if it fails: a state file that cannot be written leaves the operator
    // running (commands then say so), it does not stop the run.
    let _ = op.persist();
    let result = op.run(&session, shutdown).await;
    op.children.stop_all(Duration::from_secs(3)).await;
    let _ = op.persist();
    if let Err(e) = session.close().await {
        tracing::debug!("closing the zenoh session: {e}");
    }
    result
}

impl Operator {
    /// Save the state; a failure is logged (and returned for a command to report).
    fn persist(&self) -> anyhow::Result<()> {
        let p = Persisted::new(self.keys.run(), self.ccl.state.clone());
        let saved = p.save(&self.state_path);
        if let Err(e) = &saved {
            tracing::error!("the state is not persisted: {e:#}");
        }
        saved
    }

    fn stamp(&self) -> ParamStamp {
        self.ccl.state.params.stamp()
    }

    /// The current set, sealed.
    fn param_set(&self) -> Option<ParamSet> {
        match self.ccl.param_set() {
            Ok(mut s) => {
                s.seal = self.sealer.seal(s.stamp());
                Some(s)
            }
            Err(e) => {
                // Every change was validated before it was accepted: a bug if reached.
                tracing::error!("the current parameter set does not validate: {e}");
                None
            }
        }
    }

    async fn publish(&mut self, publisher: &zenoh::pubsub::Publisher<'_>) {
        let Some(set) = self.param_set() else { return };
        let stamp = set.stamp();
        if let Err(e) = publisher.put(encode(&set)).await {
            tracing::warn!("publishing parameter set {stamp}: {e}");
            return;
        }
        if stamp != self.published {
            tracing::info!(%stamp, "published parameter set");
            self.published = stamp;
            self.mon.propagating = Some((stamp, Instant::now()));
        }
    }

    async fn run(&mut self, session: &Session, shutdown: Shutdown) -> anyhow::Result<()> {
        let keys = self.keys.clone();
        let publisher = session
            .declare_publisher(keys.ccl_params())
            .congestion_control(CongestionControl::Block)
            .priority(Priority::DataHigh)
            .await
            .map_err(zerr)
            .context("declaring the parameter publisher")?;
        // zenoh blocks its receive thread while a queue is full, and the loop awaits
        // host agents while it injects: room for a start-up query and a liveliness
        // change of every robot the run can have.
        let queue = || FifoChannel::new((2 * self.id_bound as usize).max(256));
        let params_q = session
            .declare_queryable(keys.ccl_params())
            .with(queue())
            .await
            .map_err(zerr)
            .context("declaring the ccl/params queryable")?;
        let (_command_q, mut commands) =
            crate::inbox::declare(session, &keys, self.rejects.clone()).await?;
        let round_q = session
            .declare_queryable(keys.ccl_round())
            .await
            .map_err(zerr)
            .context("declaring the ccl/round queryable")?;
        // Announced once every queryable is up: world-sim starts its rounds on it.
        let _alive = session
            .liveliness()
            .declare_token(keys.ccl_alive())
            .await
            .map_err(zerr)
            .context("declaring the ccl liveliness token")?;
        // The set each robot runs ([`Applied`], when it changes and once a second), not
        // every output of every tick: the operator stays off the control loop's path.
        // Decoded and folded in on zenoh's thread ([`Heard`]); only a change wakes the loop.
        let (out_keys, out_rejects, heard) =
            (keys.clone(), self.rejects.clone(), self.heard.clone());
        let (id_bound, sealer) = (self.id_bound, self.sealer.clone());
        let take = Arc::new(move |s: Sample| {
            if let Some((id, stamp)) = applied_of(&out_keys, id_bound, &sealer, &out_rejects, &s) {
                heard.note(id, stamp, Instant::now());
            }
        });
        // One subscription per id of the run, not `robot/*/applied`: a client session
        // caches a message's route only for a key it has a subscription on, and computes
        // it again for every other, by a walk over every robot's key. At 2000 robots that
        // walk took the operator 18 % of the machine (docs/performance.md).
        let mut _applied = Vec::with_capacity(id_bound as usize);
        for id in 0..id_bound {
            let take = take.clone();
            _applied.push(
                session
                    .declare_subscriber(keys.robot_applied(id))
                    .callback(move |s| take(s))
                    .await
                    .map_err(zerr)
                    .with_context(|| format!("subscribing to robot {id}'s applied sets"))?,
            );
        }
        let alive = session
            .liveliness()
            .declare_subscriber(keys.all_alive())
            .history(true)
            .with(queue())
            .await
            .map_err(zerr)
            .context("subscribing to liveliness")?;
        let metrics = session
            .declare_subscriber(keys.telemetry_metrics())
            .with(RingChannel::new(4))
            .await
            .map_err(zerr)
            .context("subscribing to metrics")?;
        let end = session
            .declare_subscriber(keys.world_end())
            .await
            .map_err(zerr)
            .context("subscribing to the run end")?;
        let (world_tx, mut world_rx) = tokio::sync::mpsc::channel::<WorldState>(1);
        let clock = WorldClock::new(
            self.scenario.dt,
            self.scenario.duration,
            self.scenario.clock == ClockMode::Realtime,
        );
        let poll = if self.lockstep {
            LOCKSTEP_WORLD_POLL
        } else {
            WORLD_POLL
        };
        let poller = tokio::spawn(poll_world(
            session.clone(),
            keys.world_state(),
            poll,
            world_tx,
            clock,
            self.rejects.clone(),
        ));

        tracing::info!(
            run = keys.run(),
            stamp = %self.stamp(),
            deployment = ?self.scenario.ccl.deployment.mode,
            lockstep = self.lockstep,
            "ccl-operator serving"
        );
        self.publish(&publisher).await;
        let mut timer = tokio::time::interval(Duration::from_millis(250));
        timer.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut last_publish = Instant::now();
        let stop = shutdown.recv();
        tokio::pin!(stop);
        let result = loop {
            let before = self.stamp();
            tokio::select! {
                _ = &mut stop => {
                    tracing::info!("shutdown requested");
                    break Ok(());
                }
                q = commands.recv() => match q {
                    Some(q) => self.on_command(&q).await,
                    None => break Err(anyhow!("command queryable closed")),
                },
                q = round_q.recv_async() => match q {
                    Ok(q) => self.on_round(&q, &publisher).await,
                    Err(e) => break Err(anyhow!("round queryable closed: {e}")),
                },
                q = params_q.recv_async() => match q {
                    Ok(q) => {
                        if let Some(set) = self.param_set() {
                            if let Err(e) = q.reply(keys.ccl_params(), encode(&set)).await {
                                tracing::debug!("answering a ccl/params query: {e}");
                            }
                        }
                    }
                    Err(e) => break Err(anyhow!("params queryable closed: {e}")),
                },
                _ = self.heard.changed.notified() => self.take_heard(),
                s = alive.recv_async() => match s {
                    Ok(s) => self.on_alive(&s),
                    Err(e) => break Err(anyhow!("liveliness subscription closed: {e}")),
                },
                s = metrics.recv_async() => match s {
                    Ok(s) => match payload_within(s.payload(), MAX_MESSAGE_BYTES)
                        .map_err(|e| e.to_string())
                        .and_then(|b| String::from_utf8(b.into_owned()).map_err(|e| e.to_string()))
                        .and_then(|t| MetricsSample::from_json(&t).map_err(|e| e.to_string()))
                    {
                        Ok(m) => self.mon.metrics = Some(m),
                        Err(e) => self.rejects.reject("metrics", "malformed", &e),
                    },
                    Err(e) => break Err(anyhow!("metrics subscription closed: {e}")),
                },
                s = end.recv_async() => match s {
                    Ok(s) => match decode_payload::<RunEnd>(s.payload()) {
                        Ok(end) => {
                            tracing::info!(reason = %end.reason, "run ended: stopping");
                            break Ok(());
                        }
                        Err(e) => self.rejects.reject("end", e.kind(), &e),
                    },
                    Err(e) => break Err(anyhow!("run-end subscription closed: {e}")),
                },
                w = world_rx.recv() => {
                    if let Some(w) = w {
                        self.on_world(w).await;
                    }
                }
                _ = timer.tick() => {
                    self.take_heard();
                    self.housekeeping();
                }
            }
            if self.stamp() != before || last_publish.elapsed() >= REPUBLISH {
                self.publish(&publisher).await;
                last_publish = Instant::now();
            }
        };
        poller.abort();
        if self.rejects.total() > 0 {
            tracing::info!(rejected = ?self.rejects.snapshot(), "rejected messages");
        }
        result
    }

    /// The robot id a key names, if it is one of this run's; counted otherwise.
    fn robot_of(&self, what: &str, key: &str) -> Option<u32> {
        let Some(id) = self.keys.robot_id(key) else {
            self.rejects.reject(what, "key", &key);
            return None;
        };
        if id >= self.id_bound {
            let why = format!("robot {id}: ids of this run are below {}", self.id_bound);
            self.rejects.reject(what, "id_bound", &why);
            return None;
        }
        Some(id)
    }

    /// Fold in what the robots' outputs said since the last look: a robot past our set
    /// may mean our state was lost, and a propagating set may now have reached everyone.
    fn take_heard(&mut self) {
        let fresh = self.heard.take();
        if fresh.is_empty() {
            return;
        }
        let now = Instant::now();
        let mut newest: Option<(u32, ParamStamp)> = None;
        for (id, (v, at)) in fresh {
            self.mon.applied.insert(id, (v, at));
            if v > self.stamp() && newest.is_none_or(|(_, n)| v > n) {
                newest = Some((id, v));
            }
        }
        if let Some((id, v)) = newest {
            self.maybe_move_past(id, v, now);
        }
        if let Some((pv, at)) = self.mon.propagating {
            if let Some((robots, reached)) = self.mon.propagated(pv, now) {
                let ms = reached.saturating_duration_since(at).as_secs_f64() * 1000.0;
                tracing::info!(stamp = %pv, robots, "every robot runs {pv} after {ms:.0} ms");
                self.mon.last_propagation = Some((pv.version, ms));
                self.mon.propagating = None;
            }
        }
    }

    /// Robot `id` runs `seen`, newer than our set: our state was lost if most robots
    /// agree ([`crate::quorum`]); then start a new epoch past what they run. Only robots
    /// with a body in the world's last snapshot count, alive and heard: a live token on
    /// a spare id of the budget is no robot, and must not outvote the swarm.
    fn maybe_move_past(&mut self, id: u32, seen: ParamStamp, now: Instant) {
        let Some(world) = &self.mon.world else {
            return tracing::debug!(robot = id, %seen, "a robot runs a newer set; the world's bodies are not known yet");
        };
        let bodies: BTreeSet<u32> = world.robots.iter().map(|b| b.id).collect();
        let following = self.mon.following(now);
        let reports = |r: u32| self.mon.applied.get(&r).map(|(s, _)| *s);
        let (heard, alive) = crate::quorum::voters(&bodies, &following, &self.mon.alive, reports);
        let ours = self.stamp();
        let Some(past) = majority_past(&heard, alive, ours) else {
            return tracing::debug!(robot = id, %seen, %ours, "a robot runs a newer set; not the majority");
        };
        if let Err(e) = self.ccl.state.params.move_past(past) {
            return tracing::error!(robot = id, seen = %past, %ours, "most robots run a newer set, but {e}");
        }
        tracing::warn!(
            robot = id,
            seen = %past,
            %ours,
            "most robots run a newer set: started epoch {}",
            self.stamp().epoch
        );
        // Kept even if not saved: the robots already run past it.
        let _ = self.persist();
    }

    fn on_alive(&mut self, sample: &Sample) {
        let key = sample.key_expr().as_str();
        let Some(id) = self.robot_of("alive", key) else {
            return;
        };
        match sample.kind() {
            SampleKind::Put => {
                self.mon.alive.insert(id);
            }
            SampleKind::Delete => {
                self.mon.alive.remove(&id);
                self.mon.applied.remove(&id);
                self.heard.forget(id);
            }
        }
    }

    fn housekeeping(&mut self) {
        for (id, status) in self.children.reap() {
            tracing::info!(robot = id, %status, "injected robot-node exited");
            self.ccl.give_up(id);
        }
    }

    /// Carry out a decision: start its robots (and persist a changed state).
    async fn carry_out(&mut self, d: &Decision) {
        for a in &d.admit {
            self.inject(a.id, a.spawn).await;
        }
        if d.changed || !d.admit.is_empty() {
            // The world already acts on it: kept in force even if not saved (logged).
            let _ = self.persist();
        }
    }

    /// world-sim's lockstep round: decide, publish the set in force, start the injected
    /// robots, and answer with the decision.
    async fn on_round(&mut self, q: &Query, publisher: &zenoh::pubsub::Publisher<'_>) {
        let round = match q.payload().map(decode_payload::<CclRound>) {
            Some(Ok(r)) => r,
            Some(Err(e)) => return self.rejects.reject("round", e.kind(), &e),
            None => {
                return self
                    .rejects
                    .reject("round", "empty", &"round without payload")
            }
        };
        let d = self.ccl.round(&round.state);
        self.mon.world = Some(round.state);
        // The set goes out before the answer: a robot that misses it asks `ccl/params`.
        self.publish(publisher).await;
        self.carry_out(&d).await;
        // Unanswered, the world counts a missed round and runs on its last set.
        let Some(set) = self.param_set() else { return };
        let reply = CclDecision {
            version: fluidswarm_protocol::PROTOCOL_VERSION,
            tick: d.tick,
            set,
            admit: d.admit.clone(),
            next_round: d.next_round,
        };
        if let Err(e) = q.reply(self.keys.ccl_round(), encode(&reply)).await {
            tracing::warn!(tick = d.tick, "answering the round: {e}");
        }
    }

    /// One world snapshot in real time: decide on it (in lockstep only for `status`).
    async fn on_world(&mut self, w: WorldState) {
        if self.lockstep || (w.tick == 0 && w.robots.is_empty()) {
            // Lockstep decides in rounds; at tick 0 without bodies world-sim is still
            // waiting for its first robots.
            self.mon.world = Some(w);
            return;
        }
        let d = self.ccl.round(&w);
        self.mon.world = Some(w);
        self.carry_out(&d).await;
    }

    /// Start robot-node `id` at `spawn`: on a robot host if `--deploy-hosts`, else here.
    async fn inject(&mut self, id: u32, spawn: [f64; 2]) {
        if !self.deploy_hosts.is_empty() {
            let hosts = &self.deploy_hosts;
            match crate::remote::deploy(&self.session, &self.keys, hosts, id, spawn, &self.rejects)
                .await
            {
                Ok((host, pid)) => tracing::info!(
                    robot = id,
                    %host,
                    pid,
                    x = spawn[0],
                    y = spawn[1],
                    "injected a robot-node on a robot host"
                ),
                Err(why) => {
                    tracing::error!(robot = id, "no robot host started it: {why}");
                    self.ccl.give_up(id);
                }
            }
            return;
        }
        if let Err(e) = fluidswarm_procs::private::dir(&self.logs) {
            tracing::error!("{e}");
        }
        let log = self.logs.join(format!("robot-{id}.log"));
        let mut args = vec![
            "--id".to_string(),
            id.to_string(),
            "--spawn".into(),
            format!("{},{}", spawn[0], spawn[1]),
            "--scenario".into(),
            self.scenario_path.display().to_string(),
        ];
        for s in &self.sets {
            args.extend(["--set".to_string(), s.clone()]);
        }
        args.extend(["--run".to_string(), self.keys.run().to_string()]);
        for c in &self.bus.connect {
            args.extend(["--connect".to_string(), c.clone()]);
        }
        match (&self.robot_configs, &self.bus.zenoh_config) {
            (Some(dir), _) => {
                let own = dir.join(format!("{}.json5", fluidswarm_protocol::Role::Robot(id)));
                if !own.is_file() {
                    tracing::error!(
                        robot = id,
                        "no credentials for robot {id} in {}: not injected",
                        dir.display()
                    );
                    self.ccl.give_up(id);
                    return;
                }
                args.extend(["--zenoh-config".to_string(), own.display().to_string()]);
            }
            // Without access control the operator's own configuration (endpoints, TLS)
            // is all a robot needs.
            (None, Some(z)) => {
                args.extend(["--zenoh-config".to_string(), z.display().to_string()]);
            }
            (None, None) => {}
        }
        args.extend(["--log-file".to_string(), log.display().to_string()]);
        // An injected robot has the deployment's join timeout to reach the hub.
        args.extend([
            "--start-budget-s".to_string(),
            self.scenario
                .ccl
                .deployment
                .join_timeout_s
                .min(fluidswarm_bus::MAX_START_BUDGET_S)
                .to_string(),
        ]);
        match self.spawner.spawn(&self.node_bin, args, &log).await {
            Ok(child) => {
                tracing::info!(
                    robot = id,
                    pid = child.id(),
                    x = spawn[0],
                    y = spawn[1],
                    "injected a robot-node"
                );
                self.children.procs.insert(id, child);
            }
            Err(e) => {
                tracing::error!(robot = id, "injection failed: {e:#}");
                self.ccl.give_up(id);
            }
        }
    }

    async fn on_command(&mut self, queued: &crate::inbox::Queued) {
        let q = &queued.query;
        let waited = queued.arrived.elapsed();
        let expired = crate::inbox::expired(waited, self.ccl.state.params.version);
        if expired.is_some() {
            let why = format!("waited {:.1} s in the queue", waited.as_secs_f64());
            self.rejects.reject("command", "expired", &why);
        }
        let reply = match (expired, q.payload()) {
            (Some(refusal), _) => refusal,
            (None, None) => refuse(
                "empty query: send a JSON command as the payload".into(),
                self.ccl.state.params.version,
            ),
            (None, Some(bytes)) => match payload_within(bytes, MAX_COMMAND_BYTES)
                .map_err(|e| format!("command refused: {e}"))
                .and_then(|b| CclCommand::from_json(&b))
            {
                Ok(cmd) => {
                    let r = self.execute(&cmd);
                    if !cmd.is_query() {
                        tracing::info!(cmd = cmd.name(), ok = crate::client::is_ok(&r), "command");
                    }
                    r
                }
                Err(e) => refuse(e, self.ccl.state.params.version),
            },
        };
        let mut reply = reply;
        if let Some(obj) = reply.as_object_mut() {
            // When, in the run's time, the command took effect (the last snapshot seen).
            obj.entry("sim_time")
                .or_insert(json!(self.mon.world.as_ref().map(|w| w.time)));
        }
        if let Err(e) = q.reply(self.keys.ccl_command(), reply.to_string()).await {
            tracing::debug!("answering a command: {e}");
        }
    }

    /// Carry out one command; the reply JSON.
    ///
    /// A change is answered `ok` only once it is in the state file. When the file cannot
    /// be written the change is rolled back and refused, naming the file and the OS
    /// error: an operator reads `ok: false` as "nothing changed" (as for any refusal), and
    /// a change the operator would lose on its next restart must not reach the robots —
    /// it has not been published yet, that happens after the reply.
    fn execute(&mut self, cmd: &CclCommand) -> Value {
        if matches!(cmd, CclCommand::Status {}) {
            return self.status();
        }
        let before = self.ccl.state.clone();
        let reply = self.ccl.command(cmd);
        if self.ccl.state == before {
            return reply;
        }
        match self.persist() {
            Ok(()) => reply,
            Err(e) => {
                self.ccl.state = before;
                // Best effort: a save that failed after its rename left the new state.
                let _ = self.persist();
                refuse(
                    format!(
                        "{} not carried out: the state could not be saved ({e:#}); nothing changed",
                        cmd.name()
                    ),
                    self.ccl.state.params.version,
                )
            }
        }
    }

    fn status(&self) -> Value {
        let now = Instant::now();
        let stamp = self.stamp();
        let v = stamp.version;
        let applied: serde_json::Map<String, Value> = self
            .mon
            .applied
            .iter()
            .map(|(id, (pv, _))| (id.to_string(), json!(pv.version)))
            .collect();
        let lagging: Vec<u32> = self
            .mon
            .alive
            .iter()
            .filter(|id| self.mon.applied.get(id).is_none_or(|(pv, _)| *pv < stamp))
            .copied()
            .collect();
        let silent: Vec<u32> = self
            .mon
            .alive
            .iter()
            .filter(|id| {
                self.mon
                    .applied
                    .get(id)
                    .is_none_or(|(_, at)| now.saturating_duration_since(*at) > HEARD_WITHIN)
            })
            .copied()
            .collect();
        let d = &self.ccl.state.deploy;
        let spec = self.ccl.spec();
        let pending: Vec<u32> = d
            .nodes
            .iter()
            .filter(|(_, n)| n.joined.is_none() && !n.given_up)
            .map(|(id, _)| *id)
            .collect();
        let (timed_applied, timed_total) = self.ccl.timed_progress();
        json!({
            "ok": true,
            "run": self.keys.run(),
            "version": v,
            "epoch": stamp.epoch,
            "lockstep": self.lockstep,
            "sim_time": self.mon.world.as_ref().map(|w| w.time),
            "tick": self.mon.world.as_ref().map(|w| w.tick),
            "robots_alive": self.mon.alive.len(),
            "robots_in_world": self.mon.world.as_ref().map(|w| w.robots.len()),
            "alive": self.mon.alive,
            "applied": applied,
            "lagging": lagging,
            "silent": silent,
            "last_propagation": self.mon.last_propagation.map(|(v, ms)| json!({"version": v, "ms": ms})),
            "metrics": self.mon.metrics,
            "guidance": self.ccl.state.params.guidance,
            "global": params_to_json(&self.ccl.state.params.global),
            "deployment": {
                "mode": match spec.mode { DeploymentMode::Adaptive => "adaptive", DeploymentMode::Invariant => "invariant" },
                "injecting": d.active(),
                "rule": spec.rule,
                "on": d.on,
                "stopped": d.stopped,
                "stopped_at": d.stopped_at,
                "injected": d.spent,
                "budget": spec.budget,
                "pending": pending,
                "children_running": self.children.running(),
                "entrances": spec.entrances,
                "lambda": spec.lambda,
            },
            "timed_changes": {"applied": timed_applied, "total": timed_total},
        })
    }
}

/// The robot and set of one [`Applied`] report, if it passes decode-and-validate (the
/// key names one of this run's robots, and the report is that robot's).
fn applied_of(
    keys: &Keys,
    id_bound: u32,
    sealer: &Sealer,
    rejects: &RejectLog,
    sample: &Sample,
) -> Option<(u32, ParamStamp)> {
    let key = sample.key_expr().as_str();
    let Some(id) = keys.robot_id(key) else {
        rejects.reject("applied", "key", &key);
        return None;
    };
    if id >= id_bound {
        let why = format!("robot {id}: ids of this run are below {id_bound}");
        rejects.reject("applied", "id_bound", &why);
        return None;
    }
    match decode_payload::<Applied>(sample.payload()) {
        Ok(a) if a.id == id && sealer.verify(a.params, &a.seal) => Some((id, a.params)),
        Ok(a) if a.id == id => {
            // Robot credentials can publish any stamp on their own key; only one the CCL
            // sealed is evidence of what the robot runs.
            let why = format!(
                "robot {id} reports {} under a seal the CCL never made",
                a.params
            );
            rejects.reject("applied", "forged", &why);
            None
        }
        Ok(a) => {
            let why = format!("applied set of {} on the key of {id}", a.id);
            rejects.reject("applied", "id", &why);
            None
        }
        Err(e) => {
            rejects.reject("applied", e.kind(), &e);
            None
        }
    }
}

/// Ask world-sim for its snapshot every `period`; hand on each newer one that `clock`
/// believes (the others are counted in `rejects`).
async fn poll_world(
    session: Session,
    key: String,
    period: Duration,
    tx: tokio::sync::mpsc::Sender<WorldState>,
    mut clock: WorldClock,
    rejects: Arc<RejectLog>,
) {
    let mut last_tick = None;
    let mut interval = tokio::time::interval(period);
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        interval.tick().await;
        let replies = match session.get(&key).timeout(Duration::from_millis(500)).await {
            Ok(r) => r,
            Err(e) => {
                tracing::debug!("querying {key}: {e}");
                continue;
            }
        };
        while let Ok(reply) = replies.recv_async().await {
            let Ok(sample) = reply.result() else { continue };
            let w = match payload_within(sample.payload(), MAX_WORLD_STATE_BYTES)
                .map_err(|e| e.to_string())
                .and_then(|b| WorldState::from_json(&b))
            {
                Ok(w) => w,
                Err(e) => {
                    rejects.reject("world_state", "malformed", &e);
                    continue;
                }
            };
            if let Err(why) = clock.check(&w, Instant::now()) {
                rejects.reject("world_state", "implausible", &why);
                continue;
            }
            let seen = (w.tick, w.robots.len());
            if last_tick != Some(seen) {
                last_tick = Some(seen);
                if tx.send(w).await.is_err() {
                    return;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stamp(version: u64) -> ParamStamp {
        ParamStamp { epoch: 1, version }
    }

    #[test]
    fn a_set_has_propagated_only_once_every_live_robot_was_heard_running_it() {
        let t0 = Instant::now();
        let at = |ms| t0 + Duration::from_millis(ms);
        let mut mon = Monitor {
            alive: (0..3).collect(),
            ..Default::default()
        };
        // One robot heard on the new set and two not heard at all: not yet.
        mon.applied.insert(0, (stamp(2), at(10)));
        assert_eq!(mon.propagated(stamp(2), at(20)), None);
        // One still on the old set and fresh: not yet.
        mon.applied.insert(1, (stamp(2), at(30)));
        mon.applied.insert(2, (stamp(1), at(40)));
        assert_eq!(mon.propagated(stamp(2), at(50)), None);
        // It moves on: done when the last was heard running it.
        mon.applied.insert(2, (stamp(2), at(60)));
        assert_eq!(mon.propagated(stamp(2), at(70)), Some((3, at(60))));
        // A robot that froze on the old set is not waited for once silent; one that
        // went away (no token) does not count.
        mon.applied.insert(2, (stamp(1), at(80)));
        assert_eq!(mon.propagated(stamp(2), at(90)), None);
        let later = at(80) + HEARD_WITHIN + Duration::from_millis(1);
        assert_eq!(mon.propagated(stamp(2), later), Some((2, at(30))));
        mon.alive.remove(&2);
        assert_eq!(mon.propagated(stamp(2), at(90)), Some((2, at(30))));
        // Nobody running it at all is no propagation.
        mon.alive = BTreeSet::from([5]);
        mon.applied.insert(5, (stamp(1), at(0)));
        assert_eq!(mon.propagated(stamp(2), later), None);
    }
}
