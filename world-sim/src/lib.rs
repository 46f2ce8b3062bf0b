//! # world-sim — the environment of a fluidswarm run
//!
//! world-sim is the one process that plays everything outside the robots: terrain and
//! obstacles, the robots' bodies and sensors, the radio medium that relays every flow
//! broadcast like a communication broker, and the clock. The world model itself is the
//! pure [`fluidswarm_world::Sim`]; this crate wires it to the bus.
//!
//! - [`WorldArgs`] / [`run`] — the process: membership from liveliness tokens and
//!   `Hello`s, the tick loop, telemetry, the run directory.
//! - [`recorder`] — the run directory (`metrics.csv`, `poses.csv`, `summary.json`),
//!   shared with the in-process oracle.
//! - [`answer`] — on time, late, or for a tick not sent yet (refused); the realtime
//!   command each body holds.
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
//!   force. A CCL that misses its deadline is no longer asked until it announces itself
//!   again; the run goes on, and `summary.json` says it is no longer reproducible.
//! - **realtime**: ticks at a fixed rate 1/Δt; each robot's last command is held; a motor
//!   watchdog stops a robot whose commands stop for [`WATCHDOG`].

pub mod answer;
pub mod recorder;
pub mod timing;

mod ccl_link;
mod events;
mod membership;
mod state;
mod telemetry;
mod world;

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::anyhow;
use fluidswarm_bus::{open_configured, session_config, size_hub, BusArgs, Role, Shutdown};
use fluidswarm_protocol::{Keys, RobotOutput};
use fluidswarm_scenario::{ClockMode, Scenario};
use fluidswarm_world::Sim;
use tracing::{info, warn};

use crate::answer::{classify, Answer, Held};

pub use ccl_link::round_due;
use ccl_link::CclLink;
use events::Event;
pub use recorder::{Recorder, Resumed, Summary, TickTime};
use timing::Part;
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
    pub bus: BusArgs,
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
    let keys = Keys::new(&args.bus.run).map_err(|e| anyhow!("--run: {e}"))?;
    let mut sim = Sim::new(&scenario).map_err(|e| anyhow!("{e}"))?;
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(keys.run()));
    let mut destroyed = BTreeSet::new();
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
    let mut world = World::new(&session, keys, scenario, sim, expect, shutdown).await?;
    // Destroyed before a crash: refused after the resume as they were before it.
    world.destroyed = destroyed;
    if args.ccl && world.scenario.clock == ClockMode::Lockstep {
        world.ccl = Some(CclLink::default());
    }
    world.strict_join = !args.resume && world.scenario.clock == ClockMode::Lockstep;
    world.pace = args.pace;
    if args.resume {
        world.irreproducible("world-sim was restarted (--resume)".into());
        // The CCL's earlier admissions are not on record: its robots may come back.
        world.open_admission = true;
    }
    let result = world.run(recorder).await;
    refusals.abort();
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

impl<'s> World<'s> {
    /// An answer for an older frame: counted late; from a robot marked failed it also
    /// proves the robot is back, so from the next tick on it is waited for again.
    fn late_answer(&mut self, o: &RobotOutput) {
        if !self.sim.note_late_frame(o.id) {
            return;
        }
        if self.failed.remove(&o.id) {
            info!(robot = o.id, "failed robot answered again");
        }
    }

    async fn lockstep(
        &mut self,
        total_ticks: u64,
        recorder: &mut Recorder,
    ) -> anyhow::Result<String> {
        let timeout = Duration::from_millis(self.scenario.lockstep_timeout_ms);
        self.record(recorder).await?;
        let mut early = Vec::new();
        let (paced_from, first_tick) = (tokio::time::Instant::now(), self.sim.tick());
        self.clock.start();
        while self.sim.tick() < total_ticks {
            if self.shutdown.is_triggered() {
                return Ok("shutdown".into());
            }
            if self.pace > 0.0 {
                let ahead = (self.sim.tick() - first_tick) as f64 * self.scenario.dt / self.pace;
                tokio::time::sleep_until(paced_from + Duration::from_secs_f64(ahead)).await;
                self.clock.lap(Part::Pace);
            }
            self.events(recorder).await?;
            self.clock.lap(Part::Frames);
            self.ccl_round().await;
            self.clock.lap(Part::Ccl);
            self.drain(&mut early).await;
            let mut frames = self.sim.frames();
            if let Some(stamp) = self.in_force {
                for f in &mut frames {
                    f.params = Some(stamp);
                }
                recorder.record_params(&self.sim, stamp)?;
            }
            // Computed once: recorded, and sent with the next telemetry/poses.
            self.links = fluidswarm_record::from_sim::heard(&frames);
            recorder.record_links(&self.sim, &self.links)?;
            let tick = self.sim.tick();
            let mut waiting: BTreeSet<u32> = frames
                .iter()
                .map(|f| f.id)
                .filter(|id| !self.failed.contains(id))
                .collect();
            self.clock.lap(Part::Frames);
            self.publish_frames(&frames).await;
            self.clock.lap(Part::Publish);
            let mut outputs: Vec<RobotOutput> = Vec::with_capacity(frames.len());
            // Drained before this tick's frames went out: none can answer them.
            for o in early.drain(..) {
                match classify(o.tick, tick) {
                    Answer::Late => self.late_answer(&o),
                    Answer::OnTime | Answer::Future => self.refuse_future(&o, tick),
                }
            }
            // One answer per robot and tick: a second one is counted, not applied.
            let mut answered: BTreeSet<u32> = BTreeSet::new();
            let deadline = tokio::time::Instant::now() + timeout;
            while !waiting.is_empty() {
                let Some(event) = self.next_event(deadline).await else {
                    break;
                };
                if let Event::Gone(id) = event {
                    waiting.remove(&id);
                }
                let Some(o) = self.on_membership(event) else {
                    continue;
                };
                match classify(o.tick, tick) {
                    Answer::OnTime if answered.insert(o.id) => {
                        self.answers_on_time += 1;
                        waiting.remove(&o.id);
                        if self.failed.remove(&o.id) {
                            info!(robot = o.id, "failed robot answered again");
                        }
                        outputs.push(o);
                    }
                    Answer::OnTime => {
                        let why = format!("a second output of robot {} for tick {tick}", o.id);
                        self.rejects.reject("out", "duplicate", &why);
                    }
                    Answer::Late => self.late_answer(&o),
                    Answer::Future => self.refuse_future(&o, tick),
                }
            }
            if self.shutdown.is_triggered() {
                return Ok("shutdown".into());
            }
            for id in waiting {
                warn!(
                    robot = id,
                    tick, "no answer within {timeout:?}: marked failed"
                );
                self.failed.insert(id);
                self.ever_failed.insert(id);
                let why = format!("robot {id} missed the deadline of tick {tick}");
                let e = recorder.record_note(&self.sim, true, &format!("{why}: marked failed"))?;
                self.publish_event(&e).await;
                self.irreproducible(why);
            }
            self.clock.lap(Part::Wait);
            // Outputs in id order: the world must not depend on arrival order.
            outputs.sort_by_key(|o| o.id);
            self.sim.apply(&outputs);
            self.record(recorder).await?;
            self.clock.lap(Part::Apply);
            self.clock.tick();
            if self.sim.robot_ids().is_empty() {
                return Ok("no robots".into());
            }
        }
        Ok("duration".into())
    }

    async fn realtime(
        &mut self,
        total_ticks: u64,
        recorder: &mut Recorder,
    ) -> anyhow::Result<String> {
        let period = Duration::from_secs_f64(self.scenario.dt);
        let mut interval = tokio::time::interval(period);
        interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        // Last command of each robot and when it arrived.
        let mut held = Held::default();
        self.record(recorder).await?;
        self.clock.start();
        while self.sim.tick() < total_ticks {
            // Answers are taken as they come, not when the tick is due: a queue left to
            // fill meanwhile blocks zenoh's receive thread, and the answers behind it
            // miss the tick.
            let mut fresh = Vec::new();
            let until = tokio::time::Instant::now() + 2 * period;
            loop {
                tokio::select! {
                    biased;
                    _ = self.shutdown.recv() => return Ok("shutdown".into()),
                    _ = interval.tick() => break,
                    e = self.next_event(until) => match e {
                        Some(e) => fresh.extend(self.on_membership(e)),
                        // Shutdown or a late tick: both are the branches above.
                        None => tokio::task::yield_now().await,
                    },
                }
            }
            self.clock.lap(Part::Wait);
            self.events(recorder).await?;
            self.drain(&mut fresh).await;
            let tick = self.sim.tick();
            for o in fresh {
                // The frames of this tick went out at the end of the last one: an answer
                // for them is on time, an answer for an older frame is late.
                let (id, out_tick) = (o.id, o.tick);
                match held.offer(o, tick, Instant::now()) {
                    Answer::OnTime => self.answers_on_time += 1,
                    Answer::Late => {
                        self.sim.note_late_frame(id);
                    }
                    Answer::Future => {
                        let why =
                            format!("output of robot {id} for tick {out_tick}, world at {tick}");
                        self.rejects.reject("out", "future_tick", &why);
                    }
                }
            }
            held.retain(&self.sim.robot_ids());
            let outputs = held.in_force(tick, Instant::now(), WATCHDOG);
            self.sim.apply(&outputs);
            self.record(recorder).await?;
            self.clock.lap(Part::Apply);
            // After the last tick there is no next one to answer for.
            if self.sim.tick() < total_ticks {
                let frames = self.sim.frames();
                self.links = fluidswarm_record::from_sim::heard(&frames);
                recorder.record_links(&self.sim, &self.links)?;
                self.clock.lap(Part::Frames);
                self.publish_frames(&frames).await;
                self.clock.lap(Part::Publish);
            }
            self.clock.tick();
        }
        Ok("duration".into())
    }
}
