//! The world process's state: one [`World`] per run, holding the session's subscribers
//! and publishers, the [`Sim`], who is alive, failed or admitted, and what the summary
//! will say. Its constructor declares everything on the bus; [`World::run`] joins the
//! robots, runs the scenario's clock (lockstep or realtime) and writes the summary. The
//! other rooms of the crate add their part of `impl World`.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::{bail, Context};
use fluidswarm_bus::decode_payload;
use fluidswarm_bus::{RejectLog, Shutdown};
use fluidswarm_protocol::{Authority, Keys, ParamSet, ParamStamp, WorldState};
use fluidswarm_scenario::{ClockMode, Scenario};
use fluidswarm_world::Sim;
use tracing::{info, warn};
use zenoh::handlers::{FifoChannel, IntoHandler};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Sample;
use zenoh::Session;

use crate::answer::Collector;
use crate::ccl_link::CclLink;
use crate::events::{applied_of, output_of};
use crate::timing::TickClock;
use crate::{zerr, Recorder, Summary};

/// The smallest subscriber queue (zenoh's default size).
const QUEUE_MIN: usize = 256;

/// At most this many reasons for irreproducibility are kept for the summary.
const MAX_REASONS: usize = 16;

/// One run's world on the bus.
pub(crate) struct World<'s> {
    pub(crate) session: &'s Session,
    pub(crate) keys: Keys,
    pub(crate) scenario: Scenario,
    pub(crate) sim: Sim,
    pub(crate) expect: u32,
    /// Robot ids at or above this are refused ([`Scenario::id_bound`]).
    pub(crate) id_bound: u32,
    pub(crate) shutdown: Shutdown,
    /// Shared with the `robot/*/applied` callback.
    pub(crate) rejects: Arc<RejectLog>,
    /// `robot/*/out`: in lockstep a tick's answers are taken by [`World::answers`] on
    /// zenoh's thread, everything else is queued here. None in a following region, which
    /// subscribes to its own robots' outputs only ([`World::out_subs`]).
    pub(crate) out_sub:
        Option<zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<Sample>>>,
    /// A following region's subscriptions to the outputs of the robots it sent frames.
    pub(crate) out_subs: BTreeMap<u32, zenoh::pubsub::Subscriber<()>>,
    pub(crate) answers: Arc<Collector>,
    /// `robot/*/hello`; None in a following region (joins are the lead's).
    pub(crate) hello_sub:
        Option<zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<Sample>>>,
    pub(crate) alive_sub: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<Sample>>,
    pub(crate) ccl_alive_sub:
        zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<Sample>>,
    /// `robot/*/applied`, taken on zenoh's callback into [`World::applied`]; None in a
    /// following region (the lead records them).
    pub(crate) _applied_sub: Option<zenoh::pubsub::Subscriber<()>>,
    /// The latest set each robot reported since the last tick, drained once per tick.
    pub(crate) applied: Arc<Mutex<BTreeMap<u32, ParamStamp>>>,
    /// The CCL in the lockstep round (`--ccl`).
    pub(crate) ccl: Option<CclLink>,
    /// In real time, the newest set the CCL published on `ccl/params` and the world has
    /// not taken yet (in lockstep each round's decision carries its set).
    pub(crate) published: Arc<Mutex<Option<ParamSet>>>,
    pub(crate) _params_sub: Option<zenoh::pubsub::Subscriber<()>>,
    /// The parameter set in force, named in every frame (lockstep with the CCL).
    pub(crate) in_force: Option<ParamStamp>,
    /// Why the run is not reproducible, if it is not.
    pub(crate) reasons: Vec<String>,
    /// Ticks of the CCL rounds that got no decision ([`Summary::ccl_missed_rounds`]).
    pub(crate) ccl_missed: Vec<u64>,
    pub(crate) frame_pubs: BTreeMap<u32, zenoh::pubsub::Publisher<'s>>,
    pub(crate) metrics_pub: zenoh::pubsub::Publisher<'s>,
    /// `telemetry/poses`, at most one per [`POSES_EVERY`](crate::POSES_EVERY) of wall time on average.
    pub(crate) poses_pub: zenoh::pubsub::Publisher<'s>,
    /// `telemetry/events`: every event and failure the recording's `/events` gets.
    pub(crate) events_pub: zenoh::pubsub::Publisher<'s>,
    /// When the next `telemetry/poses` is due (None: at once).
    pub(crate) poses_due: Option<Instant>,
    /// The (receiver, sender) pairs of the frames last sent: the links of the next tick.
    pub(crate) links: Vec<(u32, u32)>,
    /// Robots whose liveliness token is up.
    pub(crate) alive: BTreeSet<u32>,
    /// Spawn pose each alive-or-announced robot asked for.
    pub(crate) hellos: BTreeMap<u32, [f64; 2]>,
    /// Robots whose Hello or token came since [`World::admit`] last looked at them: the
    /// only ones it can admit. Looking at every Hello on every event instead cost the
    /// world's thread O(robots) per message and stalled a 2000-robot join.
    pub(crate) candidates: BTreeSet<u32>,
    pub(crate) failed: BTreeSet<u32>,
    pub(crate) departed: Vec<u32>,
    pub(crate) ever_failed: BTreeSet<u32>,
    /// Robots destroyed by a scenario event: never admitted again.
    pub(crate) destroyed: BTreeSet<u32>,
    /// Ids beyond the scenario's robots that a CCL decision admitted (lockstep with the
    /// CCL): only these may join late, so a spare id's credentials cannot add a body.
    pub(crate) deployed: BTreeSet<u32>,
    /// Any id may join (realtime, no CCL, or after a resume).
    pub(crate) open_admission: bool,
    /// The bodies after the last tick, answered on the `world/state` queryable.
    pub(crate) snapshot: Arc<Mutex<WorldState>>,
    /// Frames published, and answers that came for the frame of their tick in time (in
    /// lockstep before the timeout, in realtime before the next tick).
    pub(crate) frames_sent: u64,
    pub(crate) answers_on_time: u64,
    /// Where the loop's time goes (`summary.json` `tick_time`).
    pub(crate) clock: TickClock,
    /// Fewer than `expect` robots at the first tick fails the run (fresh lockstep runs).
    pub(crate) strict_join: bool,
    /// Sim seconds per wall second at most (lockstep); 0 = unpaced.
    pub(crate) pace: f64,
    /// `--ros2`: the bodies served as ROS 2 robots instead of by frames.
    pub(crate) ros2: Option<crate::ros2::Ros2Served>,
    /// `--region R/K`: this world-sim's part of a world split into regions.
    pub(crate) region: Option<crate::regions::Region>,
    /// Why a split world's run ended early: a region lost (the run then fails).
    pub(crate) region_lost: Option<String>,
}

impl<'s> World<'s> {
    /// The world of `session`. A following region (`follower`) declares no subscription
    /// to every robot's outputs, hellos and applied sets: joins and recording are the
    /// lead's, and its robots' outputs it takes per robot. In a 2000-robot run its zenoh
    /// threads spent over half their time routing the messages of those wildcards
    /// (docs/performance.md, "Two thousand in two regions").
    pub(crate) async fn new(
        session: &'s Session,
        keys: Keys,
        scenario: Scenario,
        sim: Sim,
        expect: u32,
        shutdown: Shutdown,
        follower: bool,
    ) -> anyhow::Result<World<'s>> {
        let id_bound = scenario
            .id_bound()
            .max(expect.saturating_add(fluidswarm_scenario::ID_MARGIN));
        // zenoh blocks its receive thread while a subscriber's queue is full: room for
        // two answers and two announcements of every robot the run can have, so a tick's
        // answers do not wait for the world to finish publishing its frames.
        let queue = || FifoChannel::new((2 * id_bound as usize).max(QUEUE_MIN));
        let answers = Arc::new(Collector::default());
        // A tick's answer is decoded and taken in zenoh's callback, and the world woken
        // once the last is in; the rest goes to the queue (and is decoded again there,
        // where it is refused or counted).
        let (to_queue, queued) = queue().into_handler();
        let take = {
            let (keys, answers) = (keys.clone(), answers.clone());
            move |s: Sample| {
                if answers.armed() {
                    let key = s.key_expr().as_str();
                    if let Ok(o) = output_of(&keys, id_bound, key, s.payload()) {
                        match answers.offer(o) {
                            None => return,
                            // Another region's robot: that region takes it.
                            Some(o) if answers.elsewhere(o.id) => return,
                            Some(_) => {}
                        }
                    }
                }
                to_queue.call(s);
            }
        };
        let (out_sub, hello_sub) = if follower {
            (None, None)
        } else {
            let out_sub = session
                .declare_subscriber(keys.all_out())
                .with((take, queued))
                .await
                .map_err(zerr)
                .context("subscribing to robot outputs")?;
            let hello_sub = session
                .declare_subscriber(keys.all_hello())
                .with(queue())
                .await
                .map_err(zerr)
                .context("subscribing to hellos")?;
            (Some(out_sub), Some(hello_sub))
        };
        let alive_sub = session
            .liveliness()
            .declare_subscriber(keys.all_alive())
            .history(true)
            .with(queue())
            .await
            .map_err(zerr)
            .context("subscribing to liveliness")?;
        let ccl_alive_sub = session
            .liveliness()
            .declare_subscriber(keys.ccl_alive())
            .history(true)
            .await
            .map_err(zerr)
            .context("subscribing to the CCL's liveliness")?;
        let metrics_pub = session
            .declare_publisher(keys.telemetry_metrics())
            .congestion_control(CongestionControl::Drop)
            .priority(Priority::DataLow)
            .await
            .map_err(zerr)?;
        // A live view only: lost or late poses are replaced by the next ones.
        let poses_pub = session
            .declare_publisher(keys.telemetry_poses())
            .congestion_control(CongestionControl::Drop)
            .priority(Priority::DataLow)
            .await
            .map_err(zerr)?;
        // Rare (scenario events, failures); a lost one is not sent again.
        let events_pub = session
            .declare_publisher(keys.telemetry_events())
            .congestion_control(CongestionControl::Drop)
            .await
            .map_err(zerr)?;
        let snapshot = Arc::new(Mutex::new(WorldState {
            dt: scenario.dt,
            ..Default::default()
        }));
        let rejects = Arc::new(RejectLog::new());
        let applied = Arc::new(Mutex::new(BTreeMap::new()));
        // Off the tick loop: the callback decodes and keeps only each robot's latest set
        // (at most `id_bound` entries); the tick takes them in `record`.
        let _applied_sub = if follower {
            None
        } else {
            let (keys, rejects, applied) = (keys.clone(), rejects.clone(), applied.clone());
            let sub = session
                .declare_subscriber(keys.all_applied())
                .callback(move |s: Sample| {
                    match applied_of(&keys, id_bound, s.key_expr().as_str(), s.payload()) {
                        Ok(a) => {
                            let mut m = applied.lock().unwrap_or_else(|p| p.into_inner());
                            m.insert(a.id, a.params);
                        }
                        Err((kind, why)) => rejects.reject("applied", kind, &why),
                    }
                })
                .await
                .map_err(zerr)
                .context("subscribing to the robots' applied sets")?;
            Some(sub)
        };
        let published = Arc::new(Mutex::new(None::<ParamSet>));
        let _params_sub = if scenario.clock == ClockMode::Realtime {
            let (rejects, published) = (rejects.clone(), published.clone());
            let sub = session
                .declare_subscriber(keys.ccl_params())
                .callback(
                    move |s: Sample| match decode_payload::<ParamSet>(s.payload()) {
                        Ok(set) => {
                            let mut p = published.lock().unwrap_or_else(|p| p.into_inner());
                            if p.as_ref().is_none_or(|held| set.stamp() > held.stamp()) {
                                *p = Some(set);
                            }
                        }
                        Err(e) => rejects.reject("params", e.kind(), &e),
                    },
                )
                .await
                .map_err(zerr)
                .context("subscribing to the CCL's parameter sets")?;
            Some(sub)
        } else {
            None
        };
        Ok(World {
            session,
            keys,
            scenario,
            sim,
            expect,
            id_bound,
            shutdown,
            rejects,
            out_sub,
            out_subs: BTreeMap::new(),
            answers,
            hello_sub,
            alive_sub,
            ccl_alive_sub,
            _applied_sub,
            applied,
            ccl: None,
            published,
            _params_sub,
            in_force: None,
            reasons: Vec::new(),
            ccl_missed: Vec::new(),
            frame_pubs: BTreeMap::new(),
            metrics_pub,
            poses_pub,
            events_pub,
            poses_due: None,
            links: Vec::new(),
            alive: BTreeSet::new(),
            hellos: BTreeMap::new(),
            candidates: BTreeSet::new(),
            failed: BTreeSet::new(),
            departed: Vec::new(),
            ever_failed: BTreeSet::new(),
            frames_sent: 0,
            answers_on_time: 0,
            destroyed: BTreeSet::new(),
            deployed: BTreeSet::new(),
            open_admission: false,
            snapshot,
            clock: TickClock::default(),
            strict_join: false,
            pace: 0.0,
            ros2: None,
            region: None,
            region_lost: None,
        })
    }

    pub(crate) async fn run(mut self, mut recorder: Recorder) -> anyhow::Result<Summary> {
        if let Err(e) = self.region_join().await {
            self.end(&format!("join failed: {e}")).await;
            return Err(e);
        }
        let short = if self.ros2.is_some() {
            self.join_ros2().await;
            None
        } else {
            self.join(Some(recorder.dir())).await
        };
        let robots_start = self.sim.robot_ids().len() as u32;
        // A lockstep run is a reproducible experiment of `expect` robots: one that did
        // not come (its session refused, its process dead) fails the run rather than
        // shrinking it. A resume, or real time, goes on and admits late robots.
        if self.strict_join && robots_start < self.expect && !self.shutdown.is_triggered() {
            let why = short.unwrap_or_else(|| self.missing());
            self.region_end(&format!("join failed: {why}"));
            self.end(&format!("join failed: {why}")).await;
            bail!("{why}");
        }
        let total_ticks = (self.scenario.duration / self.scenario.dt).round() as u64;
        let started = Instant::now();
        let end_reason = match self.scenario.clock {
            ClockMode::Lockstep => self.lockstep(total_ticks, &mut recorder).await?,
            ClockMode::Realtime => self.realtime(total_ticks, &mut recorder).await?,
        };
        let wall = started.elapsed().as_secs_f64();
        info!(
            ticks = self.sim.tick(),
            wall_s = wall,
            "run ended: {end_reason}"
        );
        self.region_end(&end_reason);
        self.end(&end_reason).await;
        let regions = self.regions_summary(self.frames_sent);
        let summary = Summary {
            run: self.keys.run().to_string(),
            scenario: self.scenario.name.clone(),
            clock: format!("{:?}", self.scenario.clock).to_lowercase(),
            seed: self.scenario.seed,
            ticks: self.sim.tick(),
            sim_time: self.sim.time(),
            wall_time: wall,
            ticks_per_second: if wall > 0.0 {
                self.sim.tick() as f64 / wall
            } else {
                0.0
            },
            robots_start,
            robots_end: self.sim.robot_ids().len() as u32,
            failed: self.ever_failed.iter().copied().collect(),
            departed: self.departed.clone(),
            rejected: self.rejects.snapshot(),
            end_reason,
            frames_sent: regions
                .as_ref()
                .map_or(self.frames_sent, |r| r.frames.values().sum()),
            answers_on_time: self.answers_on_time,
            reproducible: self.scenario.clock == ClockMode::Lockstep && self.reasons.is_empty(),
            irreproducible: self.reasons.clone(),
            ccl_missed_rounds: self.ccl_missed.clone(),
            claims_refused: self.sim.refusals().by_sender().clone(),
            limited_commands: self.sim.limited_commands(),
            final_metrics: None,
            tick_time: Some(self.clock.mean()),
            regions,
        };
        let summary = recorder.finish(summary, &self.sim)?;
        match self.region_lost.take() {
            Some(why) => bail!("{why}"),
            None => Ok(summary),
        }
    }

    /// Real time: hold the bodies to the newest set the CCL published, if it is newer
    /// than the one the world holds.
    pub(crate) fn take_published(&mut self) {
        let set = self
            .published
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .take();
        if let Some(set) = set.filter(|s| s.stamp() > self.sim.authority().stamp()) {
            info!(set = %set.stamp(), "holding the bodies to the CCL's set");
            self.sim.set_authority(Authority::from_set(&set));
        }
    }

    /// Note that this run can no longer be replayed bit for bit, and why.
    pub(crate) fn irreproducible(&mut self, why: String) {
        if self.reasons.len() < MAX_REASONS {
            warn!("run no longer reproducible: {why}");
            self.reasons.push(why);
        }
    }
}
