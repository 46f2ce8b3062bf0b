//! The run directory: `metrics.csv`, `poses.csv`, `heard.csv`, `headings.csv` (unicycle
//! bodies only), `events.csv`, `gaps.csv`, `summary.json` and the resolved scenario. Shared by the bus run and the in-process
//! oracle, so both write the same bytes for the same world.
//!
//! Every CSV is flushed after each tick's rows, so a world-sim that is killed loses at
//! most the tick it was writing; [`Recorder::resume`] takes the directory up again.
//!
//! The directory is its user's alone ([`fluidswarm_procs::private`]): made 0700, or
//! refused if it exists and is not a private directory of this user's; every file is
//! 0600 and opened without following a link, so nothing planted there is written through.
//!
//! `run.mcap` ([`fluidswarm_record`]) holds the same run for Foxglove: the scene after
//! every tick, the radio links of every tick's frames, obstacles and terrain, the
//! metrics rows, events, the parameter sets in force and the set each robot runs. The CSV files stay the record
//! of a run; a resume starts the next MCAP segment (`run.1.mcap`, …). A thread of its own
//! encodes and writes it, in the order of the tick's calls (the same bytes).

mod cut;

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use fluidswarm_procs::private;
use fluidswarm_protocol::{
    EventLevel, MetricsSample, ParamStamp, TelemetryEvent, METRICS_CSV_HEADER,
};
use fluidswarm_record::{from_sim, Background, Recording};
use fluidswarm_scenario::Scenario;
use fluidswarm_world::{EventOutcome, Sim};
use serde::{Deserialize, Serialize};

/// Missed CCL rounds a summary lists at most.
pub const MAX_MISSED_ROUNDS: usize = 1000;

/// What a finished run says about itself (`summary.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    pub run: String,
    pub scenario: String,
    pub clock: String,
    pub seed: u64,
    /// Ticks simulated.
    pub ticks: u64,
    /// Simulated time reached [s].
    pub sim_time: f64,
    /// Wall-clock time of the tick loop [s].
    pub wall_time: f64,
    /// Ticks per wall-clock second.
    pub ticks_per_second: f64,
    pub robots_start: u32,
    pub robots_end: u32,
    /// Robots that stopped answering in lockstep (marked failed).
    pub failed: Vec<u32>,
    /// Robots whose node went away (liveliness token gone).
    pub departed: Vec<u32>,
    /// Bus messages refused by decode-and-validate, by kind.
    pub rejected: std::collections::BTreeMap<String, u64>,
    /// Why the run ended ("duration", "shutdown", "no robots").
    pub end_reason: String,
    /// Sensor frames sent to robots.
    #[serde(default)]
    pub frames_sent: u64,
    /// Answers that arrived for their own frame in time (lockstep: before the timeout;
    /// realtime: before the next tick). `answers_on_time / frames_sent` is the on-time rate.
    #[serde(default)]
    pub answers_on_time: u64,
    /// Whether the same scenario and seed replay this run bit for bit: false once a
    /// robot or the CCL missed a lockstep deadline, an injected robot joined late, or the
    /// clock is real time.
    #[serde(default)]
    pub reproducible: bool,
    /// Why it is not (the first few reasons, in order).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub irreproducible: Vec<String>,
    /// Ticks of the lockstep rounds the CCL did not answer in time (the first
    /// [`MAX_MISSED_ROUNDS`]); world-sim asked it again at the next round each time.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ccl_missed_rounds: Vec<u64>,
    /// Broadcasts the world refused to relay, by sender: claims outside what the set in
    /// force allows the sender (`fluidswarm_protocol::Authority::adopt`).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub claims_refused: std::collections::BTreeMap<u32, u64>,
    /// Point-body commands the world cut to V_max or to a_max·Δt of speed gain.
    #[serde(default)]
    pub limited_commands: u64,
    pub final_metrics: Option<MetricsSample>,
    /// Where the tick loop's wall time went (bus runs; absent in-process).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tick_time: Option<TickTime>,
    /// A world split into regions (`--region`): frames per region, the barrier's cost.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub regions: Option<crate::regions::RegionsSummary>,
}

/// Mean wall time per tick of each part of the loop [ms]. `wait` is the time the world
/// spends waiting for and decoding answers (lockstep) or idle until the next tick
/// (realtime); the rest is its own work.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TickTime {
    /// Scenario events, sensing and the radio (building the frames).
    pub frames_ms: f64,
    /// Encoding and publishing the frames.
    pub publish_ms: f64,
    /// Waiting for the robots' answers (lockstep) or for the next tick (realtime).
    pub wait_ms: f64,
    /// Kinematics, statistics and recording.
    pub apply_ms: f64,
    /// The CCL's part of the round (lockstep with a CCL).
    pub ccl_ms: f64,
}

const POSES_HEADER: &str = "t,id,x,y,vx,vy";

fn poses_table(dt: f64) -> cut::Table<'static> {
    cut::Table {
        header: POSES_HEADER,
        tick: cut::TickAt::Time { dt },
        numeric: true,
    }
}

/// `headings.csv`: θ [rad] of every unicycle body after each tick.
const HEADINGS_HEADER: &str = "t,id,heading";

fn headings_table(dt: f64) -> cut::Table<'static> {
    cut::Table {
        header: HEADINGS_HEADER,
        tick: cut::TickAt::Time { dt },
        numeric: true,
    }
}

/// `heard.csv`, with every metrics sample: for each robot, how many robots received its
/// broadcast in the frames of the tick just run (the radio's answer to "who hears whom",
/// where the metrics' radio graph is geometry).
const HEARD: cut::Table<'static> = cut::Table {
    header: "t,tick,id,heard_by",
    tick: cut::TickAt::Column(1),
    numeric: true,
};

const METRICS: cut::Table<'static> = cut::Table {
    header: METRICS_CSV_HEADER,
    tick: cut::TickAt::Column(1),
    numeric: true,
};

/// `events.csv`: `destroyed` is the ids joined by `;`.
const EVENTS: cut::Table<'static> = cut::Table {
    header: "t,tick,action,destroyed,detail",
    tick: cut::TickAt::Column(1),
    numeric: false,
};

/// `gaps.csv`: one row per resume, the tick resumed at and the wall time it was down.
const GAPS: cut::Table<'static> = cut::Table {
    header: "tick,t,down_s",
    tick: cut::TickAt::Column(0),
    numeric: true,
};

/// The robots destroyed by the events recorded in `events.csv` (none if it is missing).
fn destroyed_in(path: &Path) -> anyhow::Result<BTreeSet<u32>> {
    let text = match private::read_regular(path, u64::MAX) {
        Ok(t) => String::from_utf8(t)
            .with_context(|| format!("reading {}: not UTF-8", path.display()))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(BTreeSet::new()),
        Err(e) => return Err(e.into()),
    };
    let mut ids = BTreeSet::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let Some(field) = line.split(',').nth(3) else {
            continue;
        };
        for id in field.split(';').filter(|s| !s.is_empty()) {
            let id = id.parse::<u32>().with_context(|| {
                format!(
                    "{} line {}: `{id}` is not a robot id in the destroyed column",
                    path.display(),
                    n + 1
                )
            })?;
            ids.insert(id);
        }
    }
    Ok(ids)
}

/// Make the files created or cut in `dir` durable (their directory entries).
fn sync_dir(dir: &Path) -> anyhow::Result<()> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("syncing the run directory {}", dir.display()))
}

/// A run directory taken up again by [`Recorder::resume`].
#[derive(Debug)]
pub struct Resumed {
    pub recorder: Recorder,
    /// The tick to resume at: every row of the ticks before it is kept.
    pub tick: u64,
    /// Robots destroyed by scenario events before `tick`: never admitted again.
    pub destroyed: BTreeSet<u32>,
}

/// Writes one run directory.
#[derive(Debug)]
pub struct Recorder {
    dir: PathBuf,
    metrics: BufWriter<File>,
    poses: BufWriter<File>,
    heard: BufWriter<File>,
    /// Receivers per sender of the frames last recorded ([`Recorder::record_links`]).
    heard_by: BTreeMap<u32, u32>,
    /// `events.csv`, created with the first event (or taken up by a resume).
    events: Option<BufWriter<File>>,
    /// `headings.csv`, created with the first tick that has a unicycle body (or taken up
    /// by a resume).
    headings: Option<BufWriter<File>>,
    metrics_every_ticks: u64,
    mcap: Mcap,
}

/// The MCAP side of a recorder: opened with the first tick recorded (it needs the world's
/// facts), or off. Written by a thread of its own ([`Background`]): the tick hands it the
/// poses, links and rows it already has.
#[derive(Debug)]
enum Mcap {
    Off,
    Pending,
    Open {
        rec: Background,
        /// The parameter set last recorded as in force.
        params: Option<ParamStamp>,
        /// The set each robot was last recorded running.
        applied: BTreeMap<u32, ParamStamp>,
    },
}

/// A CSV of the run directory, written from its start (0600, never through a link).
fn create(path: &Path) -> anyhow::Result<BufWriter<File>> {
    Ok(BufWriter::new(private::create(path)?))
}

impl Recorder {
    /// Create `dir` (and parents; `dir` itself 0700, or an existing private directory
    /// of this user's, [`private::dir`]) and write the resolved scenario into it.
    pub fn create(dir: &Path, scenario: &Scenario) -> anyhow::Result<Recorder> {
        private::dir(dir)?;
        private::write(&dir.join("scenario.toml"), scenario.to_toml_string())?;
        let mut metrics = create(&dir.join("metrics.csv"))?;
        writeln!(metrics, "{METRICS_CSV_HEADER}")?;
        let mut poses = create(&dir.join("poses.csv"))?;
        writeln!(poses, "{POSES_HEADER}")?;
        let mut heard = create(&dir.join("heard.csv"))?;
        writeln!(heard, "{}", HEARD.header)?;
        let every = (scenario.metrics_every / scenario.dt).round().max(1.0) as u64;
        Ok(Recorder {
            dir: dir.to_path_buf(),
            metrics,
            poses,
            heard,
            heard_by: BTreeMap::new(),
            events: None,
            headings: None,
            metrics_every_ticks: every,
            mcap: Mcap::Pending,
        })
    }

    /// Continue the run directory `dir` of a world-sim that died (or was killed during
    /// an earlier resume). The resume tick K is the last tick with a row in `poses.csv`
    /// (its rows may be cut short, so they are dropped and written again), and never
    /// before the tick of the last resume in `gaps.csv` (a world killed during a resume,
    /// or before it wrote a row, has already dropped them). Every file is then cut in
    /// place after its last complete row of a tick before K ([`cut`]) and appended to;
    /// `gaps.csv` gets `K,t,down_s` (the wall time since the last write) before anything
    /// is cut, so a resume that is killed half-way is taken up again at the same K.
    pub fn resume(dir: &Path, scenario: &Scenario) -> anyhow::Result<Resumed> {
        let dt = scenario.dt;
        private::check_dir(dir)?;
        let poses_path = dir.join("poses.csv");
        if !poses_path.is_file() {
            anyhow::bail!(
                "resuming: {} is missing: not a run directory",
                poses_path.display()
            );
        }
        let down = std::fs::metadata(&poses_path)
            .and_then(|m| m.modified())
            .ok()
            .and_then(|m| m.elapsed().ok())
            .map_or(0.0, |d| d.as_secs_f64());
        let gaps_path = dir.join("gaps.csv");
        let mut gaps = cut::cut_in_place(&gaps_path, &GAPS, u64::MAX)?;
        let last_gap = cut::last_tick_of(&gaps_path, &GAPS)?;
        let last_row = cut::last_tick_of(&poses_path, &poses_table(dt))?;
        let tick = last_row.unwrap_or(0).max(last_gap.unwrap_or(0));
        let resume_t = tick as f64 * dt;
        writeln!(gaps, "{tick},{resume_t},{down:.3}")
            .and_then(|()| gaps.sync_all())
            .with_context(|| format!("writing {}", gaps_path.display()))?;
        let poses = cut::cut_in_place(&poses_path, &poses_table(dt), tick)?;
        let metrics = cut::cut_in_place(&dir.join("metrics.csv"), &METRICS, tick)?;
        // A run directory from before heard.csv gets one from the resume on.
        let heard_path = dir.join("heard.csv");
        let heard = if heard_path.is_file() {
            cut::cut_in_place(&heard_path, &HEARD, tick)?
        } else {
            let mut f = private::create(&heard_path)?;
            writeln!(f, "{}", HEARD.header)?;
            f
        };
        let events_path = dir.join("events.csv");
        let events = if events_path.is_file() {
            Some(cut::cut_in_place(&events_path, &EVENTS, tick)?)
        } else {
            None
        };
        let headings_path = dir.join("headings.csv");
        let headings = if headings_path.is_file() {
            Some(cut::cut_in_place(
                &headings_path,
                &headings_table(dt),
                tick,
            )?)
        } else {
            None
        };
        sync_dir(dir)?;
        let destroyed = destroyed_in(&events_path)?;
        let every = (scenario.metrics_every / dt).round().max(1.0) as u64;
        let recorder = Recorder {
            dir: dir.to_path_buf(),
            metrics: BufWriter::new(metrics),
            poses: BufWriter::new(poses),
            heard: BufWriter::new(heard),
            heard_by: BTreeMap::new(),
            events: events.map(BufWriter::new),
            headings: headings.map(BufWriter::new),
            metrics_every_ticks: every,
            mcap: Mcap::Pending,
        };
        Ok(Resumed {
            recorder,
            tick,
            destroyed,
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Write no `run.mcap` (`--no-mcap`).
    pub fn without_mcap(mut self) -> Recorder {
        self.mcap = Mcap::Off;
        self
    }

    /// The open recording, opening it (with the world as it is now) on first use.
    fn mcap(&mut self, sim: &Sim) -> anyhow::Result<Option<&Background>> {
        if matches!(self.mcap, Mcap::Pending) {
            let path = fluidswarm_record::segment_path(&self.dir);
            let rec = Recording::create(&path, from_sim::facts(sim), &from_sim::metric_fields())?;
            let rec = Background::start(rec)?;
            draw_world(&rec, sim);
            self.mcap = Mcap::Open {
                rec,
                params: None,
                applied: BTreeMap::new(),
            };
        }
        Ok(match &self.mcap {
            Mcap::Open { rec, .. } => Some(rec),
            _ => None,
        })
    }

    /// The radio links the frames of the tick about to run deliver, (receiver, sender)
    /// ([`from_sim::heard`]).
    pub fn record_links(&mut self, sim: &Sim, heard: &[(u32, u32)]) -> anyhow::Result<()> {
        self.heard_by.clear();
        for (_, sender) in heard {
            *self.heard_by.entry(*sender).or_default() += 1;
        }
        if let Some(rec) = self.mcap(sim)? {
            rec.links(sim.time(), heard.to_vec());
        }
        Ok(())
    }

    /// The parameter set in force for the tick about to run (recorded when it changes).
    pub fn record_params(&mut self, sim: &Sim, stamp: ParamStamp) -> anyhow::Result<()> {
        self.mcap(sim)?;
        if let Mcap::Open { rec, params, .. } = &mut self.mcap {
            if *params != Some(stamp) {
                rec.params(sim.time(), stamp.epoch, stamp.version);
                *params = Some(stamp);
            }
        }
        Ok(())
    }

    /// The set robot `id` runs (its `Applied` report, or in the oracle its brain's set),
    /// recorded on `/robots/applied` at the world's sim time when it differs from the one
    /// last recorded for that robot: the once-a-second repeats are not.
    pub fn record_applied(&mut self, sim: &Sim, id: u32, stamp: ParamStamp) -> anyhow::Result<()> {
        self.mcap(sim)?;
        if let Mcap::Open { rec, applied, .. } = &mut self.mcap {
            if applied.insert(id, stamp) != Some(stamp) {
                rec.applied(sim.time(), id, stamp.epoch, stamp.version);
            }
        }
        Ok(())
    }

    /// Something the world saw happen to a robot (failed, left, injected), for the log
    /// of the recording; returned as the event world-sim also publishes.
    pub fn record_note(
        &mut self,
        sim: &Sim,
        warning: bool,
        message: &str,
    ) -> anyhow::Result<TelemetryEvent> {
        let level = if warning {
            EventLevel::Warning
        } else {
            EventLevel::Info
        };
        let e = TelemetryEvent::new(sim.tick(), sim.time(), level, "world-sim", message);
        if let Some(rec) = self.mcap(sim)? {
            record_event(rec, &e);
        }
        Ok(e)
    }

    /// Record the state after a tick: poses always, metrics every `metrics_every`.
    /// Returns the metrics sample when one was taken.
    pub fn record(&mut self, sim: &Sim) -> anyhow::Result<Option<MetricsSample>> {
        let t = sim.time();
        let poses = sim.poses();
        for (id, p, v) in &poses {
            writeln!(self.poses, "{t},{id},{},{},{},{}", p[0], p[1], v[0], v[1])?;
        }
        // Per tick: a killed world-sim loses at most the tick it was writing.
        self.poses.flush()?;
        let headings = sim.headings();
        if !headings.is_empty() {
            if self.headings.is_none() {
                let mut f = create(&self.dir.join("headings.csv"))?;
                writeln!(f, "{HEADINGS_HEADER}")?;
                self.headings = Some(f);
            }
            if let Some(f) = &mut self.headings {
                for (id, h) in &headings {
                    writeln!(f, "{t},{id},{h}")?;
                }
                f.flush()?;
            }
        }
        let sample = if sim.tick().is_multiple_of(self.metrics_every_ticks) {
            let m = sim.metrics();
            writeln!(self.metrics, "{}", m.csv_row())?;
            for (id, _, _) in &poses {
                let n = self.heard_by.get(id).copied().unwrap_or(0);
                writeln!(self.heard, "{t},{},{id},{n}", sim.tick())?;
            }
            self.heard.flush()?;
            // Flushed per sample so progress readers (swarm-launch, tests) see it live.
            self.metrics.flush()?;
            Some(m)
        } else {
            None
        };
        if let Some(rec) = self.mcap(sim)? {
            rec.robots(t, from_sim::with_heights(sim, &poses));
            if let Some(m) = &sample {
                rec.metrics(t, from_sim::metric_values(m));
            }
        }
        Ok(sample)
    }

    /// Append applied scenario events to `events.csv` (`t,tick,action,destroyed,detail`;
    /// `destroyed` is the ids joined by `;`), flushed at once, and to the recording's
    /// `/events`; returned as the events world-sim also publishes.
    pub fn record_events(
        &mut self,
        sim: &Sim,
        outcomes: &[EventOutcome],
    ) -> anyhow::Result<Vec<TelemetryEvent>> {
        if self.events.is_none() {
            let mut w = create(&self.dir.join("events.csv"))?;
            writeln!(w, "{}", EVENTS.header)?;
            self.events = Some(w);
        }
        if let Some(w) = &mut self.events {
            for o in outcomes {
                let ids: Vec<String> = o.destroyed.iter().map(u32::to_string).collect();
                let detail = o.detail.replace([',', '"', '\n'], " ");
                writeln!(
                    w,
                    "{},{},{},{},{detail}",
                    sim.time(),
                    o.tick,
                    o.action,
                    ids.join(";")
                )?;
            }
            w.flush()?;
        }
        let events: Vec<TelemetryEvent> = outcomes
            .iter()
            .map(|o| TelemetryEvent::new(o.tick, sim.time(), EventLevel::Info, o.action, &o.detail))
            .collect();
        if let Some(rec) = self.mcap(sim)? {
            for e in &events {
                record_event(rec, e);
            }
            // An event may have removed an obstacle or flattened the ground.
            draw_world(rec, sim);
        }
        Ok(events)
    }

    /// Flush the CSVs, finish `run.mcap` and write `summary.json`.
    pub fn finish(mut self, mut summary: Summary, sim: &Sim) -> anyhow::Result<Summary> {
        self.metrics.flush()?;
        self.poses.flush()?;
        if let Mcap::Open { rec, .. } = std::mem::replace(&mut self.mcap, Mcap::Off) {
            rec.close()?;
        }
        if summary.final_metrics.is_none() {
            summary.final_metrics = Some(sim.metrics());
        }
        let path = self.dir.join("summary.json");
        let json = serde_json::to_string_pretty(&summary)?;
        private::write(&path, json)?;
        Ok(summary)
    }
}

/// A world event on `/events`, as a live view shows it.
fn record_event(rec: &Background, e: &TelemetryEvent) {
    rec.event(
        e.time,
        fluidswarm_record::scene::level(e.level),
        &e.name,
        &e.text,
    );
}

/// The obstacles and terrain as they are now.
fn draw_world(rec: &Background, sim: &Sim) {
    let t = sim.time();
    rec.obstacles(t, sim.occupancy().shapes().cloned().collect());
    if let Some(terrain) = sim.terrain() {
        rec.terrain(t, terrain, sim.slope_obstacles());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.5;

    fn scenario(dir: &Path) -> Scenario {
        let text = "name = \"t\"\nduration = 100.0\ndt = 0.5\nmetrics_every = 1.0\n\
                    [world]\nbounds = [0.0, 0.0, 20.0, 10.0]\n[robots]\ncount = 2\n\
                    placement = { kind = \"block\", center = [5.0, 5.0], spacing = 0.5 }\n";
        Scenario::from_toml_str(text, dir, "test", &[]).expect("scenario")
    }

    /// A run directory as a world killed after writing `ticks` ticks (two robots, metrics
    /// every other tick) leaves it, plus `tail` after poses' last row.
    fn run_dir(name: &str, ticks: u64, tail: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("recorder-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        private::dir(&dir).expect("dir");
        let mut poses = format!("{POSES_HEADER}\n");
        let mut metrics = format!("{METRICS_CSV_HEADER}\n");
        for k in 0..ticks {
            let t = k as f64 * DT;
            for id in 0..2 {
                poses.push_str(&format!("{t},{id},{k}.5,1.25,0.1,-0.1\n"));
            }
            if k % 2 == 0 {
                let m = MetricsSample {
                    t,
                    tick: k,
                    ..Default::default()
                };
                metrics.push_str(&format!("{}\n", m.csv_row()));
            }
        }
        poses.push_str(tail);
        std::fs::write(dir.join("poses.csv"), poses).expect("poses");
        std::fs::write(dir.join("metrics.csv"), metrics).expect("metrics");
        dir
    }

    fn read(dir: &Path, name: &str) -> String {
        std::fs::read_to_string(dir.join(name)).expect(name)
    }

    /// The lines of `text` whose tick (first column t, in DT) is before `tick`.
    fn rows_before(text: &str, tick: u64) -> Vec<&str> {
        text.lines()
            .skip(1)
            .filter(|l| {
                l.split(',')
                    .next()
                    .and_then(|t| t.parse::<f64>().ok())
                    .is_some_and(|t| ((t / DT).round() as u64) < tick)
            })
            .collect()
    }

    #[test]
    fn a_torn_last_line_drops_its_tick_and_keeps_every_row_before_byte_for_byte() {
        let dir = run_dir("torn", 6, "3,0,2.5,1.");
        let before = read(&dir, "poses.csv");
        let r = Recorder::resume(&dir, &scenario(&dir)).expect("resume");
        // Tick 5 is the last with a complete row: it may be incomplete, so it goes too.
        assert_eq!(r.tick, 5);
        let kept = read(&dir, "poses.csv");
        let want: String = before
            .lines()
            .take(1 + 5 * 2)
            .map(|l| format!("{l}\n"))
            .collect();
        assert_eq!(kept, want);
        // Metrics of ticks 0, 2, 4 stay; the file is appended to from there.
        assert_eq!(read(&dir, "metrics.csv").lines().count(), 1 + 3);
        assert!(read(&dir, "gaps.csv")
            .lines()
            .nth(1)
            .is_some_and(|l| l.starts_with("5,2.5,")));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_cut_tick_in_the_middle_of_metrics_and_events_keeps_the_rows_before_it() {
        let dir = run_dir("middle", 9, "");
        // Events recorded at ticks 1, 4 and 8: the world resumes at 8 and applies the
        // last one again.
        let events = "t,tick,action,destroyed,detail\n0.5,1,destroy,0;1,destroyed 2 robots\n\
                      2,4,radio,,radio: loss 0.5\n4,8,destroy,7,destroyed 1 robots\n";
        std::fs::write(dir.join("events.csv"), events).expect("events");
        let mut r = Recorder::resume(&dir, &scenario(&dir)).expect("resume");
        assert_eq!(r.tick, 8);
        assert_eq!(r.destroyed, BTreeSet::from([0, 1]));
        assert_eq!(
            read(&dir, "events.csv"),
            "t,tick,action,destroyed,detail\n0.5,1,destroy,0;1,destroyed 2 robots\n\
             2,4,radio,,radio: loss 0.5\n"
        );
        let metrics = read(&dir, "metrics.csv");
        let ticks: Vec<&str> = metrics
            .lines()
            .skip(1)
            .filter_map(|l| l.split(',').nth(1))
            .collect();
        assert_eq!(ticks, ["0", "2", "4", "6"]);
        // The next event is appended after the kept ones, not over them.
        let sim = Sim::new(&scenario(&dir)).expect("sim");
        let o = EventOutcome {
            tick: 8,
            action: "destroy",
            destroyed: vec![7],
            detail: "again".into(),
        };
        r.recorder.record_events(&sim, &[o]).expect("record");
        let events = read(&dir, "events.csv");
        assert_eq!(events.lines().count(), 4, "{events}");
        assert!(events.ends_with("0,8,destroy,7,again\n"), "{events}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn empty_files_of_a_world_killed_at_once_resume_at_tick_zero_with_their_headers() {
        let dir = run_dir("empty", 0, "");
        std::fs::write(dir.join("poses.csv"), "").expect("poses");
        std::fs::write(dir.join("metrics.csv"), "t,tick,rob").expect("metrics");
        let r = Recorder::resume(&dir, &scenario(&dir)).expect("resume");
        assert_eq!(r.tick, 0);
        assert_eq!(read(&dir, "poses.csv"), format!("{POSES_HEADER}\n"));
        assert_eq!(read(&dir, "metrics.csv"), format!("{METRICS_CSV_HEADER}\n"));
        assert!(r.destroyed.is_empty());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_resume_killed_half_way_is_taken_up_again_at_the_same_tick_losing_nothing() {
        let dir = run_dir("twice", 7, "");
        let before = read(&dir, "poses.csv");
        let first = Recorder::resume(&dir, &scenario(&dir)).expect("first resume");
        assert_eq!(first.tick, 6);
        drop(first);
        // Killed before it wrote a row: poses ends at tick 5 now, yet tick 5 is kept.
        let second = Recorder::resume(&dir, &scenario(&dir)).expect("second resume");
        assert_eq!(second.tick, 6);
        drop(second);
        // Killed after its gap row, before any cut: the same again.
        let gaps = dir.join("gaps.csv");
        let mut g = std::fs::OpenOptions::new()
            .append(true)
            .open(&gaps)
            .expect("gaps");
        write!(g, "6,3,0.0").expect("torn gap row");
        drop(g);
        let third = Recorder::resume(&dir, &scenario(&dir)).expect("third resume");
        assert_eq!(third.tick, 6);
        let kept = read(&dir, "poses.csv");
        assert_eq!(rows_before(&kept, 6), rows_before(&before, 6));
        assert_eq!(kept.lines().count(), 1 + 6 * 2);
        let gaps = read(&dir, "gaps.csv");
        assert_eq!(
            gaps.lines().count(),
            1 + 3,
            "the torn gap row is dropped: {gaps}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A scratch directory for the run directory tests, and nothing in it.
    fn base(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("recorder-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("base");
        d
    }

    fn mode(p: &Path) -> u32 {
        use std::os::unix::fs::PermissionsExt;
        std::fs::symlink_metadata(p)
            .expect("stat")
            .permissions()
            .mode()
            & 0o7777
    }

    #[test]
    fn heard_csv_counts_the_receivers_of_each_robots_broadcast_in_the_tick_just_run() {
        let scratch = base("heard");
        let dir = scratch.join("run");
        let s = scenario(&dir);
        let mut rec = Recorder::create(&dir, &s).expect("recorder").without_mcap();
        let mut sim = Sim::new(&s).expect("sim");
        sim.add_robot(0, [5.0, 5.0]).expect("robot 0");
        sim.add_robot(1, [5.5, 5.0]).expect("robot 1");
        // Tick 1 (no sample): robot 1 is heard by robot 0. Tick 2 (a sample, metrics every
        // other tick): robot 0 is heard by robot 1, robot 1 by nobody.
        for links in [vec![(0, 1)], vec![(1, 0)]] {
            rec.record_links(&sim, &links).expect("links");
            sim.apply(&[]);
            rec.record(&sim).expect("tick");
        }
        assert_eq!(
            read(&dir, "heard.csv"),
            "t,tick,id,heard_by\n1,2,0,1\n1,2,1,0\n"
        );
        let _ = std::fs::remove_dir_all(&scratch);
    }

    #[test]
    fn a_run_directory_open_to_others_is_refused_and_a_fresh_one_is_private() {
        use std::os::unix::fs::PermissionsExt;
        let base = base("private");
        let open = base.join("open");
        std::fs::create_dir(&open).expect("dir");
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).expect("chmod");
        let e = format!(
            "{:#}",
            Recorder::create(&open, &scenario(&open)).expect_err("refused")
        );
        assert!(
            e.contains(&open.display().to_string()) && e.contains("mode 777"),
            "{e}"
        );
        assert_eq!(
            std::fs::read_dir(&open).expect("ls").count(),
            0,
            "nothing written"
        );

        // Control: a path that does not exist yet is made private, and so is every file.
        let fresh = base.join("runs/fresh");
        let s = scenario(&fresh);
        let mut rec = Recorder::create(&fresh, &s).expect("fresh");
        let mut sim = Sim::new(&s).expect("sim");
        sim.apply(&[]);
        rec.record(&sim).expect("tick");
        let o = EventOutcome {
            tick: 1,
            action: "radio",
            destroyed: vec![],
            detail: "loss 0.5".into(),
        };
        rec.record_events(&sim, &[o]).expect("events");
        let summary: Summary = serde_json::from_value(serde_json::json!({
            "run": "t", "scenario": "t", "clock": "lockstep", "seed": 1, "ticks": 1,
            "sim_time": 0.5, "wall_time": 0.0, "ticks_per_second": 0.0, "robots_start": 2,
            "robots_end": 2, "failed": [], "departed": [], "rejected": {},
            "end_reason": "duration", "final_metrics": null,
        }))
        .expect("summary");
        rec.finish(summary, &sim).expect("finish");
        assert_eq!(mode(&fresh), 0o700);
        let mut names = Vec::new();
        for entry in std::fs::read_dir(&fresh).expect("ls") {
            let entry = entry.expect("entry");
            let name = entry.file_name().to_string_lossy().into_owned();
            assert_eq!(mode(&entry.path()), 0o600, "{name}");
            names.push(name);
        }
        names.sort();
        assert_eq!(
            names,
            [
                "events.csv",
                "heard.csv",
                "metrics.csv",
                "poses.csv",
                "run.mcap",
                "scenario.toml",
                "summary.json"
            ]
        );
        let _ = std::fs::remove_dir_all(&base);
    }

    #[test]
    fn a_link_planted_at_a_run_file_is_not_written_through_and_is_named() {
        let base = base("link");
        let target = base.join("operator-secret");
        std::fs::write(&target, "secret\n").expect("target");
        let run = base.join("run");
        private::dir(&run).expect("run dir");
        let metrics = run.join("metrics.csv");
        std::os::unix::fs::symlink(&target, &metrics).expect("symlink");
        let e = format!(
            "{:#}",
            Recorder::create(&run, &scenario(&run)).expect_err("refused")
        );
        assert!(e.contains(&metrics.display().to_string()), "{e}");
        assert_eq!(
            std::fs::read_to_string(&target).expect("target"),
            "secret\n"
        );

        // A resume does not cut through one either (gaps.csv is the first it opens).
        let dir = run_dir("link-resume", 4, "");
        let gaps = dir.join("gaps.csv");
        std::os::unix::fs::symlink(&target, &gaps).expect("symlink");
        let e = format!(
            "{:#}",
            Recorder::resume(&dir, &scenario(&dir)).expect_err("refused")
        );
        assert!(e.contains(&gaps.display().to_string()), "{e}");
        assert_eq!(
            std::fs::read_to_string(&target).expect("target"),
            "secret\n"
        );
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_dir_all(&base);
    }

    #[test]
    fn a_directory_without_poses_is_refused_naming_the_file() {
        let dir = run_dir("none", 0, "");
        std::fs::remove_file(dir.join("poses.csv")).expect("rm");
        let e = Recorder::resume(&dir, &scenario(&dir)).expect_err("refused");
        assert!(e.to_string().contains("poses.csv"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
