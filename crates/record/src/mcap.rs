//! `run.mcap`: one run as Foxglove opens it, written through the Foxglove SDK's MCAP
//! writer on a context of its own (so two recordings in one process never mix).
//!
//! Log times are sim time ([`crate::scene::nanos`]). Chunks are zstd-compressed and small
//! ([`CHUNK_BYTES`]), and each is written whole when it fills: a world-sim killed half-way
//! leaves every complete chunk readable by a non-seeking reader. A resumed world-sim
//! starts a new segment ([`segment_path`]) instead of appending to a file it cannot
//! finish.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use fluidswarm_world::geometry::Shape;
use fluidswarm_world::terrain::Terrain;
use foxglove::messages::{Grid, Log, SceneUpdate};
use foxglove::{
    Channel, Context, McapCompression, McapWriteOptions, McapWriter, McapWriterHandle,
    PartialMetadata, RawChannel, Schema,
};
use serde_json::{json, Map, Value};

use crate::scene::{self, nanos, RobotPose};

pub use foxglove::messages::log::Level;

/// Uncompressed bytes per chunk at most (about a second of a 100-robot run).
pub const CHUNK_BYTES: u64 = 256 * 1024;

/// Sim time between two flushes [s]: the current chunk is finished and written, so a
/// crash loses at most this much of the recording (the CSV files lose at most a tick).
pub const FLUSH_EVERY_S: f64 = 1.0;

/// Every topic a recording has, in the order they are created.
pub mod topics {
    pub const ROBOTS: &str = "/swarm/robots";
    pub const RANGES: &str = "/swarm/ranges";
    pub const LINKS: &str = "/swarm/links";
    pub const WORLD: &str = "/world/obstacles";
    pub const TERRAIN: &str = "/world/terrain";
    pub const METRICS: &str = "/metrics";
    pub const EVENTS: &str = "/events";
    pub const PARAMS: &str = "/ccl/params";
    pub const APPLIED: &str = "/robots/applied";
    pub const LOG: &str = "/log";
    pub const CLOCK: &str = "/sim/clock";
}

/// What went wrong creating or closing a recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file itself (it says which, and why: e.g. a link in its place).
    #[error("{0}")]
    File(std::io::Error),
    #[error("creating {path}: {source}")]
    Create {
        path: PathBuf,
        source: foxglove::FoxgloveError,
    },
    #[error("channel {topic}: {source}")]
    Channel {
        topic: &'static str,
        source: foxglove::FoxgloveError,
    },
    #[error("writing {path}: {source}")]
    Flush {
        path: PathBuf,
        source: foxglove::FoxgloveError,
    },
    #[error("finishing {path}: {source}")]
    Close {
        path: PathBuf,
        source: foxglove::FoxgloveError,
    },
    #[error("starting the writer thread of {path}: {source}")]
    Thread {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("the writer thread of {path} panicked")]
    Panicked { path: PathBuf },
}

/// `run.mcap` for segment 0, `run.<k>.mcap` for the k-th resume.
pub fn segment_name(k: u32) -> String {
    if k == 0 {
        "run.mcap".to_string()
    } else {
        format!("run.{k}.mcap")
    }
}

/// The first segment of `dir` that does not exist yet.
pub fn segment_path(dir: &Path) -> PathBuf {
    (0..)
        .map(|k| dir.join(segment_name(k)))
        .find(|p| !p.exists())
        .unwrap_or_else(|| dir.join("run.mcap"))
}

/// A JSON-encoded channel whose messages are objects of the given number fields (the
/// recording's and the live view's `/metrics`).
pub fn json_channel(
    ctx: &Arc<Context>,
    topic: &'static str,
    schema: &str,
    fields: &[&str],
) -> Result<Arc<RawChannel>, RecordError> {
    let props: Map<String, Value> = fields
        .iter()
        .map(|f| (f.to_string(), json!({"type": "number"})))
        .collect();
    let schema_doc = json!({"type": "object", "properties": props});
    ctx.channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(
            schema,
            "jsonschema",
            schema_doc.to_string().into_bytes(),
        ))
        .build_raw()
        .map_err(|source| RecordError::Channel { topic, source })
}

/// Fixed facts of the run the scene needs.
#[derive(Debug, Clone)]
pub struct RunFacts {
    /// `[xmin, ymin, xmax, ymax]` [m].
    pub bounds: [f64; 4],
    /// R_s [m].
    pub sensing_radius: f64,
    /// R_c [m].
    pub comm_radius: f64,
}

/// An open recording.
pub struct Recording {
    path: PathBuf,
    _ctx: Arc<Context>,
    writer: Option<McapWriterHandle<BufWriter<File>>>,
    facts: RunFacts,
    robots: Channel<SceneUpdate>,
    ranges: Channel<SceneUpdate>,
    links: Channel<SceneUpdate>,
    world: Channel<SceneUpdate>,
    terrain: Channel<Grid>,
    metrics: Arc<RawChannel>,
    events: Channel<Log>,
    params: Arc<RawChannel>,
    applied: Arc<RawChannel>,
    log: Channel<Log>,
    /// Wall time against sim time, to place process logs (written in wall time) on the
    /// sim-time axis ([`crate::logs`]).
    clock: Arc<RawChannel>,
    /// Robots drawn by the last update, to delete the ones that left.
    shown: BTreeSet<u32>,
    /// Last known position of each robot (with z), for drawing links.
    positions: BTreeMap<u32, [f64; 3]>,
    metric_fields: Vec<String>,
    /// Sim time of the last flush (NaN before the first update).
    flushed_at: f64,
}

impl std::fmt::Debug for Recording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recording")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl Recording {
    /// Create the MCAP file at `path` (which must not exist: nor a link there; 0600, as
    /// every file of a run directory, [`fluidswarm_procs::private`]) with every channel,
    /// the metrics channel carrying `metric_fields` (metrics.csv's columns).
    pub fn create(
        path: &Path,
        facts: RunFacts,
        metric_fields: &[&str],
    ) -> Result<Self, RecordError> {
        let ctx = Context::new();
        let options = McapWriteOptions::new()
            .compression(Some(McapCompression::Zstd))
            .chunk_size(Some(CHUNK_BYTES));
        let file = fluidswarm_procs::private::create_new(path).map_err(RecordError::File)?;
        let writer = McapWriter::with_options(options)
            .context(&ctx)
            .create(BufWriter::new(file))
            .map_err(|source| RecordError::Create {
                path: path.to_path_buf(),
                source,
            })?;
        let typed = |topic: &str| ctx.channel_builder(topic);
        Ok(Recording {
            path: path.to_path_buf(),
            robots: typed(topics::ROBOTS).build(),
            ranges: typed(topics::RANGES).build(),
            links: typed(topics::LINKS).build(),
            world: typed(topics::WORLD).build(),
            terrain: typed(topics::TERRAIN).build(),
            metrics: json_channel(&ctx, topics::METRICS, "fluidswarm.Metrics", metric_fields)?,
            events: typed(topics::EVENTS).build(),
            params: json_channel(
                &ctx,
                topics::PARAMS,
                "fluidswarm.ParamSet",
                &["epoch", "version"],
            )?,
            applied: json_channel(
                &ctx,
                topics::APPLIED,
                "fluidswarm.Applied",
                &["id", "epoch", "version"],
            )?,
            log: typed(topics::LOG).build(),
            clock: json_channel(&ctx, topics::CLOCK, "fluidswarm.Clock", &["wall_unix_ns"])?,
            metric_fields: metric_fields.iter().map(|s| s.to_string()).collect(),
            _ctx: ctx,
            writer: Some(writer),
            facts,
            shown: BTreeSet::new(),
            positions: BTreeMap::new(),
            flushed_at: f64::NAN,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The robots after a tick at sim time `t`: bodies, velocity arrows and ranges. Every
    /// [`FLUSH_EVERY_S`] of sim time the chunk so far is written out.
    pub fn robots(&mut self, t: f64, robots: &[RobotPose]) -> Result<(), RecordError> {
        let now: BTreeSet<u32> = robots.iter().map(|r| r.id).collect();
        let gone: Vec<u32> = self.shown.difference(&now).copied().collect();
        let ts = nanos(t);
        self.robots
            .log_with_time(&scene::robots(t, robots, &gone), ts);
        self.ranges.log_with_time(
            &scene::ranges(
                t,
                robots,
                &gone,
                self.facts.sensing_radius,
                self.facts.comm_radius,
            ),
            ts,
        );
        self.positions = robots
            .iter()
            .map(|r| (r.id, [r.position[0], r.position[1], r.z]))
            .collect();
        self.shown = now;
        if self.flushed_at.is_nan() {
            self.flushed_at = t;
            self.wall_clock(t);
        } else if t - self.flushed_at >= FLUSH_EVERY_S {
            self.flushed_at = t;
            self.wall_clock(t);
            if let Some(w) = &self.writer {
                w.flush().map_err(|source| RecordError::Flush {
                    path: self.path.clone(),
                    source,
                })?;
            }
        }
        Ok(())
    }

    /// The broadcasts the radio delivered in the tick at `t`, (receiver, sender), drawn
    /// between the positions of the last [`Self::robots`].
    pub fn links(&mut self, t: f64, heard: &[(u32, u32)]) {
        self.links
            .log_with_time(&scene::links(t, &self.positions, heard), nanos(t));
    }

    /// The world's obstacles as they are at `t` (at the start, and after an event).
    pub fn obstacles(&mut self, t: f64, shapes: &[Shape]) {
        self.world
            .log_with_time(&scene::world(t, self.facts.bounds, shapes), nanos(t));
    }

    /// The terrain and its slope obstacles at `t`.
    pub fn terrain(&mut self, t: f64, terrain: &Terrain, slope: &[bool]) {
        self.terrain
            .log_with_time(&scene::terrain(t, terrain, slope), nanos(t));
    }

    /// One metrics.csv row (`values` in the order of the fields given at creation).
    pub fn metrics(&mut self, t: f64, values: &[f64]) {
        let obj: Map<String, Value> = self
            .metric_fields
            .iter()
            .zip(values)
            .map(|(k, v)| (k.clone(), json!(v)))
            .collect();
        self.log_json(&self.metrics, t, &Value::Object(obj));
    }

    /// A scenario event, fault or failure seen by the world, shown in the Log panel.
    pub fn event(&mut self, t: f64, level: Level, name: &str, message: &str) {
        self.events
            .log_with_time(&scene::log(t, level, name, message), nanos(t));
    }

    /// A process's log line (warning and above) at sim time `t`.
    pub fn log_line(&mut self, t: f64, level: Level, process: &str, message: &str) {
        self.log
            .log_with_time(&scene::log(t, level, process, message), nanos(t));
    }

    /// The parameter set the CCL put in force at `t`.
    pub fn params(&mut self, t: f64, epoch: u32, version: u64) {
        self.log_json(
            &self.params,
            t,
            &json!({"epoch": epoch, "version": version}),
        );
    }

    /// The set robot `id` reported running at `t`.
    pub fn applied(&mut self, t: f64, id: u32, epoch: u32, version: u64) {
        self.log_json(
            &self.applied,
            t,
            &json!({"id": id, "epoch": epoch, "version": version}),
        );
    }

    /// The wall time now, logged at sim time `t`.
    fn wall_clock(&self, t: f64) {
        let wall = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        self.log_json(&self.clock, t, &json!({ "wall_unix_ns": wall }));
    }

    fn log_json(&self, channel: &RawChannel, t: f64, v: &Value) {
        channel.log_with_meta(
            v.to_string().as_bytes(),
            PartialMetadata::with_log_time(nanos(t)),
        );
    }

    /// Write the last chunk and the summary section.
    pub fn close(mut self) -> Result<(), RecordError> {
        self.finish()
    }

    fn finish(&mut self) -> Result<(), RecordError> {
        match self.writer.take() {
            Some(w) => w.close().map(|_| ()).map_err(|source| RecordError::Close {
                path: self.path.clone(),
                source,
            }),
            None => Ok(()),
        }
    }
}
