//! The run directory: `metrics.csv`, `poses.csv`, `summary.json` and the resolved
//! scenario. Shared by the bus run and the in-process oracle, so both write the same
//! bytes for the same world.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use fluidswarm_protocol::{MetricsSample, METRICS_CSV_HEADER};
use fluidswarm_scenario::Scenario;
use fluidswarm_world::{EventOutcome, Sim};
use serde::{Deserialize, Serialize};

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
    pub final_metrics: Option<MetricsSample>,
}

/// Writes one run directory.
#[derive(Debug)]
pub struct Recorder {
    dir: PathBuf,
    metrics: BufWriter<File>,
    poses: BufWriter<File>,
    /// `events.csv`, created with the first event.
    events: Option<BufWriter<File>>,
    metrics_every_ticks: u64,
}

fn create(path: &Path) -> anyhow::Result<BufWriter<File>> {
    let f = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    Ok(BufWriter::new(f))
}

impl Recorder {
    /// Create `dir` (and parents) and write the resolved scenario into it.
    pub fn create(dir: &Path, scenario: &Scenario) -> anyhow::Result<Recorder> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating run directory {}", dir.display()))?;
        std::fs::write(dir.join("scenario.toml"), scenario.to_toml_string())
            .with_context(|| format!("writing {}", dir.join("scenario.toml").display()))?;
        let mut metrics = create(&dir.join("metrics.csv"))?;
        writeln!(metrics, "{METRICS_CSV_HEADER}")?;
        let mut poses = create(&dir.join("poses.csv"))?;
        writeln!(poses, "t,id,x,y,vx,vy")?;
        let every = (scenario.metrics_every / scenario.dt).round().max(1.0) as u64;
        Ok(Recorder {
            dir: dir.to_path_buf(),
            metrics,
            poses,
            events: None,
            metrics_every_ticks: every,
        })
    }

    /// Continue the run directory `dir` of a world-sim that died: keep every complete
    /// row before the last recorded tick (whose rows may be cut short), append from
    /// there, and note the gap in `gaps.csv` (`tick,t,down_s`, the wall time since the
    /// last write). Returns the recorder and the tick to resume at.
    pub fn resume(dir: &Path, scenario: &Scenario) -> anyhow::Result<(Recorder, u64)> {
        let poses_path = dir.join("poses.csv");
        let down = std::fs::metadata(&poses_path)
            .and_then(|m| m.modified())
            .ok()
            .and_then(|m| m.elapsed().ok())
            .map_or(0.0, |d| d.as_secs_f64());
        let poses = std::fs::read_to_string(&poses_path)
            .with_context(|| format!("resuming: reading {}", poses_path.display()))?;
        let complete: Vec<&str> = poses
            .lines()
            .skip(1)
            .filter(|l| l.split(',').count() == 6)
            .collect();
        let t_of = |l: &str| l.split(',').next().and_then(|t| t.parse::<f64>().ok());
        let last_t = complete.iter().rev().find_map(|l| t_of(l)).unwrap_or(0.0);
        let tick = (last_t / scenario.dt).round() as u64;
        let resume_t = tick as f64 * scenario.dt;
        // Rewrite both CSVs with the rows strictly before the resumed tick.
        let keep = |text: &str, header: &str| -> String {
            let mut out = format!("{header}\n");
            for l in text.lines().skip(1) {
                if let Some(t) = t_of(l) {
                    if t < resume_t - 1e-9 && l.split(',').count() == header.split(',').count() {
                        out.push_str(l);
                        out.push('\n');
                    }
                }
            }
            out
        };
        std::fs::write(&poses_path, keep(&poses, "t,id,x,y,vx,vy"))?;
        let metrics_path = dir.join("metrics.csv");
        let metrics = std::fs::read_to_string(&metrics_path).unwrap_or_default();
        std::fs::write(&metrics_path, keep(&metrics, METRICS_CSV_HEADER))?;
        let append = |path: &Path| -> anyhow::Result<BufWriter<File>> {
            let f = std::fs::OpenOptions::new()
                .append(true)
                .open(path)
                .with_context(|| format!("resuming: opening {}", path.display()))?;
            Ok(BufWriter::new(f))
        };
        let gaps_path = dir.join("gaps.csv");
        let new = !gaps_path.is_file();
        let mut gaps = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&gaps_path)
            .with_context(|| format!("writing {}", gaps_path.display()))?;
        if new {
            writeln!(gaps, "tick,t,down_s")?;
        }
        writeln!(gaps, "{tick},{resume_t},{down:.3}")?;
        let every = (scenario.metrics_every / scenario.dt).round().max(1.0) as u64;
        let recorder = Recorder {
            dir: dir.to_path_buf(),
            metrics: append(&metrics_path)?,
            poses: append(&poses_path)?,
            events: None,
            metrics_every_ticks: every,
        };
        Ok((recorder, tick))
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Record the state after a tick: poses always, metrics every `metrics_every`.
    /// Returns the metrics sample when one was taken.
    pub fn record(&mut self, sim: &Sim) -> anyhow::Result<Option<MetricsSample>> {
        let t = sim.time();
        for (id, p, v) in sim.poses() {
            writeln!(self.poses, "{t},{id},{},{},{},{}", p[0], p[1], v[0], v[1])?;
        }
        // Per tick: a killed world-sim loses at most the tick it was writing.
        self.poses.flush()?;
        if sim.tick() % self.metrics_every_ticks == 0 {
            let m = sim.metrics();
            writeln!(self.metrics, "{}", m.csv_row())?;
            // Flushed per sample so progress readers (swarm-launch, tests) see it live.
            self.metrics.flush()?;
            return Ok(Some(m));
        }
        Ok(None)
    }

    /// Append applied scenario events to `events.csv` (`t,tick,action,destroyed,detail`;
    /// `destroyed` is the ids joined by `;`).
    pub fn record_events(&mut self, sim: &Sim, outcomes: &[EventOutcome]) -> anyhow::Result<()> {
        if self.events.is_none() {
            let mut w = create(&self.dir.join("events.csv"))?;
            writeln!(w, "t,tick,action,destroyed,detail")?;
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
        Ok(())
    }

    /// Flush the CSVs and write `summary.json`.
    pub fn finish(mut self, mut summary: Summary, sim: &Sim) -> anyhow::Result<Summary> {
        self.metrics.flush()?;
        self.poses.flush()?;
        if summary.final_metrics.is_none() {
            summary.final_metrics = Some(sim.metrics());
        }
        let path = self.dir.join("summary.json");
        let json = serde_json::to_string_pretty(&summary)?;
        std::fs::write(&path, json).with_context(|| format!("writing {}", path.display()))?;
        Ok(summary)
    }
}
