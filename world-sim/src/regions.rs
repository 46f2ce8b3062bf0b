//! A world split into regions (`--region R/K`, docs/regions.md): K world-sim processes on
//! one run, each sending the frames of the robots whose bodies are in its rectangle of
//! the bounds ([`Grid`]) and taking their answers. The robots keep their keys and never
//! learn their region: zenoh routes `robot/<id>/frame` from whichever region publishes it.
//!
//! Every region holds the whole world (the halo of docs/regions.md's design A is the whole
//! world here), so ownership is a function of the same state everywhere, a body crossing a
//! border is handed over by the next tick's ownership, and the statistics need no
//! reduction: region 0 records them from its own copy.
//!
//! One tick, in lockstep:
//! 1. region 0 (the lead) applies the scenario's events, runs the CCL's round and the
//!    joins, and publishes [`RegionLead`]: the outputs of the last tick and every change it
//!    made to the world since, in order ([`RegionOp`]);
//! 2. every other region applies exactly those (the outputs in id order, then the tick's
//!    scenario events, then the changes): its world is now the lead's, bit for bit;
//! 3. each region sends its robots' frames and waits for their answers
//!    (`lockstep_timeout_ms`), as one world-sim does for all;
//! 4. each other region sends the lead its answers ([`RegionReport`]); the lead applies
//!    the union in id order and records.
//!
//! A region whose report does not come within the deadline, or whose liveliness token
//! goes, ends the run with that reason (the run directory and summary are written); a
//! region that loses the lead ends with an error. Resume and real time are refused with a
//! split world: neither has a tick every region can agree on.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::str::FromStr;
use std::time::Duration;

use anyhow::{anyhow, bail, Context};
use fluidswarm_bus::payload_within;
use fluidswarm_protocol::{
    decode_within, encode, RegionLead, RegionOp, RegionReport, RobotOutput, MAX_REGIONS,
    MAX_REGION_MESSAGE_BYTES,
};
use fluidswarm_scenario::Scenario;
use tracing::{info, warn};
use zenoh::handlers::FifoChannelHandler;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::{Sample, SampleKind};
use zenoh::Wait;

use crate::events::Event;
use crate::world::World;
use crate::zerr;

/// What the lead adds to twice `lockstep_timeout_ms` before it gives a region up: the
/// region starts its tick one message later, builds and publishes its frames, waits at
/// most one deadline for its robots, and reports. A region that is gone is noticed
/// sooner, by its token (at zenoh's lease); this bound is for one that is up but stuck,
/// and is wide so that a loaded host is not taken for a lost one.
pub const REPORT_MARGIN: Duration = Duration::from_secs(5);

/// Which region of how many this world-sim is (`--region R/K`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Split {
    pub index: u32,
    pub of: u32,
}

impl Split {
    /// The whole world in one process.
    pub const WHOLE: Split = Split { index: 0, of: 1 };

    pub fn is_lead(self) -> bool {
        self.index == 0
    }
}

impl FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Split, String> {
        let (r, k) = s
            .split_once('/')
            .ok_or_else(|| format!("`{s}`: expected R/K, e.g. 1/4"))?;
        let index: u32 = r.parse().map_err(|e| format!("`{s}`: region R: {e}"))?;
        let of: u32 = k.parse().map_err(|e| format!("`{s}`: regions K: {e}"))?;
        if !(1..=MAX_REGIONS).contains(&of) {
            return Err(format!("`{s}`: K must be in 1..={MAX_REGIONS}"));
        }
        if index >= of {
            return Err(format!("`{s}`: R must be in 0..K (0..{of})"));
        }
        Ok(Split { index, of })
    }
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.of)
    }
}

/// The bounds cut into `cols` × `rows` rectangles, region `row · cols + col`. K regions
/// are the grid of K's divisor pair closest to square, the longer side of the bounds cut
/// more often.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    bounds: [f64; 4],
    cols: u32,
    rows: u32,
}

impl Grid {
    pub fn new(bounds: [f64; 4], regions: u32) -> Grid {
        let k = regions.max(1);
        let short = (1..=k)
            .filter(|d| k.is_multiple_of(*d) && d * d <= k)
            .max()
            .unwrap_or(1);
        let long = k / short;
        let wide = bounds[2] - bounds[0] >= bounds[3] - bounds[1];
        let (cols, rows) = if wide { (long, short) } else { (short, long) };
        Grid { bounds, cols, rows }
    }

    pub fn of(scenario: &Scenario, regions: u32) -> anyhow::Result<Grid> {
        let bounds = scenario.resolved_bounds().map_err(|e| anyhow!("{e}"))?;
        Ok(Grid::new(bounds, regions))
    }

    pub fn regions(&self) -> u32 {
        self.cols * self.rows
    }

    /// The region whose rectangle holds `p`; a point outside the bounds belongs to the
    /// nearest edge's rectangle.
    pub fn owner(&self, p: [f64; 2]) -> u32 {
        let cell = |v: f64, lo: f64, hi: f64, n: u32| -> u32 {
            let f = ((v - lo) / (hi - lo) * f64::from(n)).floor();
            if f.is_nan() || f < 0.0 {
                0
            } else {
                (f as u32).min(n - 1)
            }
        };
        let col = cell(p[0], self.bounds[0], self.bounds[2], self.cols);
        let row = cell(p[1], self.bounds[1], self.bounds[3], self.rows);
        row * self.cols + col
    }
}

/// The lead's side: what it tells the other regions, and hears from them.
pub(crate) struct LeadLink {
    pub(crate) grid: Grid,
    pub(crate) lead_pub: zenoh::pubsub::Publisher<'static>,
    pub(crate) reports: zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
    pub(crate) tokens: zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
    /// Regions whose token is up.
    pub(crate) up: BTreeSet<u32>,
    /// Changes since the last lead, in order.
    pub(crate) pending: Vec<RegionOp>,
    /// Changes made during the last tick before its outputs were applied.
    pub(crate) settle: Vec<RegionOp>,
    /// The outputs applied at the end of the last tick.
    pub(crate) applied: Vec<RobotOutput>,
    /// Mean wait for the other regions' reports after the lead's own robots [s], and
    /// frames each region sent (`summary.json` `regions`).
    pub(crate) barrier_s: f64,
    pub(crate) ticks: u64,
    pub(crate) frames: BTreeMap<u32, u64>,
}

/// A follower's side: the lead's messages and its token.
pub(crate) struct FollowLink {
    pub(crate) split: Split,
    pub(crate) grid: Grid,
    pub(crate) leads: zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
    pub(crate) lead_token: zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
    pub(crate) report_pub: zenoh::pubsub::Publisher<'static>,
    pub(crate) _token: zenoh::liveliness::LivelinessToken,
}

/// The part of the world a region plays.
pub(crate) enum Region {
    Lead(Box<LeadLink>),
    Follow(Box<FollowLink>),
}

/// What `summary.json` says of a split world.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct RegionsSummary {
    pub regions: u32,
    /// Frames each region published over the run, by region.
    pub frames: BTreeMap<u32, u64>,
    /// Mean time the lead waited for the other regions' reports after its own robots
    /// answered [ms]: the barrier among regions.
    pub barrier_ms: f64,
}

/// What a split world cannot do, refused before anything starts: real time (no tick every
/// region agrees on), a resume (the lead's record is not the others'), ROS 2 bodies.
pub(crate) fn check(scenario: &Scenario, args: &crate::WorldArgs) -> anyhow::Result<()> {
    if scenario.clock != fluidswarm_scenario::ClockMode::Lockstep {
        bail!("--region: a world split into regions runs in lockstep only (clock = \"lockstep\")");
    }
    if args.resume {
        bail!("--region: a split world cannot be resumed; run it again from the start");
    }
    if args.ros2.ros2 {
        bail!("--region: --ros2 bodies are served by one world-sim");
    }
    Grid::of(scenario, 1).map(|_| ())
}

fn is_up(s: &Sample) -> bool {
    s.kind() == SampleKind::Put
}

impl Region {
    /// Declare the region's keys: the lead's publisher, reports and tokens; or a
    /// follower's subscription to the lead, its report publisher and its own token.
    pub(crate) async fn declare(
        session: &zenoh::Session,
        keys: &fluidswarm_protocol::Keys,
        split: Split,
        grid: Grid,
    ) -> anyhow::Result<Region> {
        // 'static publishers: the session outlives the world (lib.rs closes it last).
        let session: zenoh::Session = session.clone();
        if split.is_lead() {
            let lead_pub = session
                .declare_publisher(keys.region_lead())
                .congestion_control(CongestionControl::Block)
                .priority(Priority::RealTime)
                .await
                .map_err(zerr)?;
            let reports = session
                .declare_subscriber(keys.all_region_report())
                .with(zenoh::handlers::FifoChannel::new(4 * MAX_REGIONS as usize))
                .await
                .map_err(zerr)
                .context("subscribing to the regions' reports")?;
            let tokens = session
                .liveliness()
                .declare_subscriber(keys.all_region_alive())
                .history(true)
                .with(zenoh::handlers::FifoChannel::new(4 * MAX_REGIONS as usize))
                .await
                .map_err(zerr)?;
            Ok(Region::Lead(Box::new(LeadLink {
                grid,
                lead_pub,
                reports,
                tokens,
                up: BTreeSet::new(),
                pending: Vec::new(),
                settle: Vec::new(),
                applied: Vec::new(),
                barrier_s: 0.0,
                ticks: 0,
                frames: BTreeMap::new(),
            })))
        } else {
            let leads = session
                .declare_subscriber(keys.region_lead())
                .with(zenoh::handlers::FifoChannel::new(64))
                .await
                .map_err(zerr)
                .context("subscribing to the lead region")?;
            let lead_token = session
                .liveliness()
                .declare_subscriber(keys.region_alive(0))
                .history(true)
                .with(zenoh::handlers::FifoChannel::new(64))
                .await
                .map_err(zerr)?;
            let report_pub = session
                .declare_publisher(keys.region_report(split.index))
                .congestion_control(CongestionControl::Block)
                .priority(Priority::RealTime)
                .await
                .map_err(zerr)?;
            // Last: the lead counts this region in once it can hear the lead.
            let _token = session
                .liveliness()
                .declare_token(keys.region_alive(split.index))
                .await
                .map_err(zerr)?;
            Ok(Region::Follow(Box::new(FollowLink {
                split,
                grid,
                leads,
                lead_token,
                report_pub,
                _token,
            })))
        }
    }

    pub(crate) fn grid(&self) -> Grid {
        match self {
            Region::Lead(l) => l.grid,
            Region::Follow(f) => f.grid,
        }
    }

    pub(crate) fn index(&self) -> u32 {
        match self {
            Region::Lead(_) => 0,
            Region::Follow(f) => f.split.index,
        }
    }
}

impl<'s> World<'s> {
    /// A change to the world a split world's other regions must replay.
    pub(crate) fn region_op(&mut self, op: RegionOp) {
        if let Some(Region::Lead(l)) = &mut self.region {
            l.pending.push(op);
        }
    }

    /// The robots whose frames this world-sim sends this tick: all, or its region's.
    pub(crate) fn own(&self, position: [f64; 2]) -> bool {
        self.region
            .as_ref()
            .is_none_or(|r| r.grid().owner(position) == r.index())
    }

    /// Lead: wait for every other region's token (they listen once it is up), for as
    /// long as `join_cap_s`.
    pub(crate) async fn region_join(&mut self) -> anyhow::Result<()> {
        let Some(Region::Lead(l)) = &mut self.region else {
            return Ok(());
        };
        let want = l.grid.regions() - 1;
        let until = tokio::time::Instant::now()
            + Duration::from_secs_f64(self.scenario.join_cap_s().max(1.0));
        info!(regions = want + 1, "waiting for the other regions");
        while (l.up.len() as u32) < want {
            let s = tokio::select! {
                s = l.tokens.recv_async() => s,
                _ = tokio::time::sleep_until(until) => {
                    let missing: Vec<u32> = (1..=want).filter(|r| !l.up.contains(r)).collect();
                    bail!(
                        "regions {missing:?} did not come within join_cap_s = {} s",
                        self.scenario.join_cap_s()
                    );
                }
                _ = self.shutdown.recv() => return Ok(()),
            };
            let s = s.map_err(|_| anyhow!("the session closed while waiting for regions"))?;
            match self.keys.region_of(s.key_expr().as_str()) {
                Some(r) if (1..=want).contains(&r) && is_up(&s) => {
                    l.up.insert(r);
                }
                Some(r) if (1..=want).contains(&r) => {
                    l.up.remove(&r);
                }
                _ => warn!(key = %s.key_expr(), "a region token outside this run's split"),
            }
        }
        info!(regions = want + 1, "every region is up");
        Ok(())
    }

    /// Lead, before the frames of `tick`: tell the other regions how the world got here.
    pub(crate) fn region_lead(&mut self, tick: u64) {
        let failed: Vec<u32> = self.failed.iter().copied().collect();
        let in_force = self.in_force;
        let Some(Region::Lead(l)) = &mut self.region else {
            return;
        };
        let mut lead = RegionLead::new(tick);
        lead.settle = std::mem::take(&mut l.settle);
        lead.outputs = std::mem::take(&mut l.applied);
        lead.ops = std::mem::take(&mut l.pending);
        lead.in_force = in_force;
        lead.failed = failed;
        if let Err(e) = l.lead_pub.put(encode(&lead)).wait() {
            warn!(tick, "publishing the lead of tick {tick}: {e}");
        }
    }

    /// Lead, at the end of the run: no tick follows.
    pub(crate) fn region_end(&mut self, reason: &str) {
        let tick = self.sim.tick();
        let Some(Region::Lead(l)) = &mut self.region else {
            return;
        };
        let mut lead = RegionLead::new(tick);
        lead.end = Some(
            reason
                .chars()
                .take(fluidswarm_protocol::MAX_REASON_CHARS)
                .collect(),
        );
        if let Err(e) = l.lead_pub.put(encode(&lead)).wait() {
            warn!("publishing the end to the regions: {e}");
        }
    }

    /// Lead, after its own robots answered tick `tick`: every other region's report,
    /// its outputs merged into `outputs`; returns the robots the regions waited for in
    /// vain. Err names the region that did not report in time, or went away.
    pub(crate) async fn region_reports(
        &mut self,
        tick: u64,
        outputs: &mut Vec<RobotOutput>,
    ) -> Result<Vec<u32>, String> {
        let Some(Region::Lead(l)) = &self.region else {
            return Ok(Vec::new());
        };
        let (want, grid) = (l.grid.regions() - 1, l.grid);
        let began = tokio::time::Instant::now();
        let deadline =
            began + 2 * Duration::from_millis(self.scenario.lockstep_timeout_ms) + REPORT_MARGIN;
        let mut got: BTreeSet<u32> = BTreeSet::new();
        let mut missed = Vec::new();
        // Where each body is at the start of the tick: what decides its region.
        let at: BTreeMap<u32, [f64; 2]> = self
            .sim
            .poses()
            .into_iter()
            .map(|(id, p, _)| (id, p))
            .collect();
        enum Next {
            Report(Sample),
            Token(Sample),
            Event(Option<Event>),
            Closed,
        }
        while (got.len() as u32) < want {
            let Some(Region::Lead(l)) = &self.region else {
                break;
            };
            let next = tokio::select! {
                biased;
                s = l.reports.recv_async() => s.map_or(Next::Closed, Next::Report),
                s = l.tokens.recv_async() => s.map_or(Next::Closed, Next::Token),
                e = self.next_event(deadline) => Next::Event(e),
            };
            match next {
                Next::Report(s) => {
                    let Some(r) = self.keys.region_of(s.key_expr().as_str()) else {
                        continue;
                    };
                    let report = match payload_within(s.payload(), MAX_REGION_MESSAGE_BYTES)
                        .and_then(|b| decode_within::<RegionReport>(&b, MAX_REGION_MESSAGE_BYTES))
                    {
                        Ok(m) => m,
                        Err(e) => {
                            self.rejects.reject("region", e.kind(), &e);
                            continue;
                        }
                    };
                    if report.region != r || r > want || report.tick != tick {
                        let why = format!(
                            "report of region {} for tick {} on the key of region {r}, lead at tick {tick}",
                            report.region, report.tick
                        );
                        self.rejects.reject("region", "stale", &why);
                        continue;
                    }
                    if !got.insert(r) {
                        self.rejects.reject(
                            "region",
                            "duplicate",
                            &format!("a second report of region {r} for tick {tick}"),
                        );
                        continue;
                    }
                    // Taken only for robots the lead itself puts in that region.
                    let theirs = |id: u32| at.get(&id).is_some_and(|&p| grid.owner(p) == r);
                    for o in report.outputs {
                        if theirs(o.id) {
                            outputs.push(o);
                        } else {
                            let why = format!(
                                "region {r} answered for robot {}, not in its rectangle",
                                o.id
                            );
                            self.rejects.reject("region", "not_owned", &why);
                        }
                    }
                    missed.extend(report.missed.into_iter().filter(|&id| theirs(id)));
                    if let Some(Region::Lead(l)) = &mut self.region {
                        *l.frames.entry(r).or_default() += u64::from(report.frames);
                    }
                }
                Next::Token(s) => {
                    if let Some(r) = self.keys.region_of(s.key_expr().as_str()) {
                        if !is_up(&s) && (1..=want).contains(&r) {
                            return Err(format!("region {r}'s world-sim went away at tick {tick}"));
                        }
                    }
                }
                Next::Event(Some(e)) => {
                    if let Event::Gone(id) = e {
                        self.answers.forget(id);
                    }
                    // A late answer of this world's own robots, or a membership change.
                    if let Some(o) = self.on_membership(e) {
                        if o.tick < tick {
                            self.late_answer(&o);
                        }
                    }
                }
                Next::Event(None) if self.shutdown.is_triggered() => return Err("shutdown".into()),
                Next::Event(None) => {
                    let missing: Vec<u32> = (1..=want).filter(|r| !got.contains(r)).collect();
                    return Err(format!(
                        "regions {missing:?} sent no report for tick {tick} within {:?}",
                        deadline - began
                    ));
                }
                Next::Closed => return Err("the session closed".into()),
            }
        }
        if let Some(Region::Lead(l)) = &mut self.region {
            l.barrier_s += began.elapsed().as_secs_f64();
            l.ticks += 1;
        }
        Ok(missed)
    }

    /// Lead, as the tick's outputs are applied: what the other regions replay next.
    pub(crate) fn region_applied(&mut self, outputs: &[RobotOutput]) {
        if let Some(Region::Lead(l)) = &mut self.region {
            l.settle = std::mem::take(&mut l.pending);
            l.applied = outputs.to_vec();
        }
    }

    /// A follower's account of its run (it writes no run directory).
    pub(crate) fn follower_summary(&self, end_reason: &str) -> crate::Summary {
        crate::Summary {
            run: self.keys.run().to_string(),
            scenario: self.scenario.name.clone(),
            clock: "lockstep".into(),
            seed: self.scenario.seed,
            ticks: self.sim.tick(),
            sim_time: self.sim.time(),
            wall_time: 0.0,
            ticks_per_second: 0.0,
            robots_start: 0,
            robots_end: self.sim.robot_ids().len() as u32,
            failed: Vec::new(),
            departed: Vec::new(),
            rejected: self.rejects.snapshot(),
            end_reason: end_reason.to_string(),
            frames_sent: self.frames_sent,
            answers_on_time: self.answers_on_time,
            reproducible: false,
            irreproducible: Vec::new(),
            ccl_missed_rounds: Vec::new(),
            claims_refused: Default::default(),
            limited_commands: 0,
            final_metrics: None,
            tick_time: None,
            regions: None,
        }
    }

    /// Lead: `summary.json`'s `regions`.
    pub(crate) fn regions_summary(&self, own_frames: u64) -> Option<RegionsSummary> {
        let Some(Region::Lead(l)) = &self.region else {
            return None;
        };
        let mut frames = l.frames.clone();
        frames.insert(0, own_frames);
        Some(RegionsSummary {
            regions: l.grid.regions(),
            frames,
            barrier_ms: if l.ticks > 0 {
                1e3 * l.barrier_s / l.ticks as f64
            } else {
                0.0
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_split_is_r_of_k_with_r_below_k() {
        assert_eq!("1/4".parse::<Split>(), Ok(Split { index: 1, of: 4 }));
        assert!("0/1".parse::<Split>().is_ok_and(|s| s.is_lead()));
        for (bad, why) in [
            ("4/4", "R must be in 0..K"),
            ("0/0", "K must be in"),
            ("0/65", "K must be in"),
            ("1", "expected R/K"),
            ("a/2", "region R"),
            ("-1/2", "region R"),
        ] {
            let e = bad.parse::<Split>().expect_err(bad);
            assert!(e.contains(why), "{bad}: {e}");
        }
    }

    #[test]
    fn the_grid_cuts_the_longer_side_and_every_point_has_one_owner() {
        // 20 × 10: two regions side by side in x, four as 2 × 2, three as 3 × 1.
        let b = [0.0, 0.0, 20.0, 10.0];
        let two = Grid::new(b, 2);
        assert_eq!((two.cols, two.rows), (2, 1));
        assert_eq!(two.owner([9.99, 5.0]), 0);
        assert_eq!(two.owner([10.0, 5.0]), 1);
        let four = Grid::new(b, 4);
        assert_eq!((four.cols, four.rows), (2, 2));
        assert_eq!(
            [[1.0, 1.0], [11.0, 1.0], [1.0, 6.0], [11.0, 6.0]].map(|p| four.owner(p)),
            [0, 1, 2, 3]
        );
        assert_eq!((Grid::new(b, 3).cols, Grid::new(b, 3).rows), (3, 1));
        // Tall bounds are cut in y.
        let tall = Grid::new([0.0, 0.0, 10.0, 20.0], 2);
        assert_eq!((tall.cols, tall.rows), (1, 2));
        // Outside the bounds (a body pushed through a wall, or NaN): the nearest edge's
        // region, never out of range.
        for p in [
            [-5.0, -5.0],
            [99.0, 99.0],
            [f64::NAN, 5.0],
            [f64::INFINITY, 0.0],
        ] {
            assert!(four.owner(p) < 4, "{p:?}");
        }
        assert_eq!(four.owner([99.0, 99.0]), 3);
        assert_eq!(Grid::new(b, 1).owner([3.0, 3.0]), 0);
    }
}
