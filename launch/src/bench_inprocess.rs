//! The in-process part of `swarm-launch bench` (`--only in-process`): the oracle's tick
//! — the same `Sim` and every robot's `Brain`, no bus — at 1 000 to 100 000 robots, on
//! one thread and on every core of the same run, so the speed-up is a ratio of one
//! bench run; and where a tick's time goes (the world's frames, the brains, the world's
//! moves and radio, the statistics). Recording is left out: it is the same file writing
//! for any clock (docs/performance.md, "Recording run.mcap").
//!
//! Two blocks: the bench's 1.2 m one (about 8 radio neighbours each) and the dense 0.4 m
//! one every spreading scenario starts from (about 62). Each row also gives the cost per
//! neighbour pair: a part's time over the (receiver, sender) pairs of the tick's frames.
//!
//! Also the border exchange of a world split into two regions (docs/regions.md): at the
//! largest size, the bodies within a halo of the border, selected, encoded with postcard
//! and decoded, with their bytes and times.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use anyhow::anyhow;
use fluidswarm_protocol::{Broadcast, RobotOutput};
use fluidswarm_world::Sim;
use rayon::prelude::*;
use robot_node::Brain;
use serde::{Deserialize, Serialize};

/// Spacing of the bench's block [m] (R_c = 2.4 m: about 8 neighbours each).
pub const BENCH_SPACING: f64 = 1.2;

/// Spacing of the dense block every spreading scenario starts from [m] (about 62
/// neighbours each at R_c = 2.4 m).
pub const DENSE_SPACING: f64 = 0.4;

/// One size of the in-process series on one thread count.
#[derive(Debug, Clone, Default, Serialize)]
pub struct InProcessRow {
    pub robots: u32,
    /// Spacing of the start block [m].
    pub spacing_m: f64,
    pub threads: usize,
    pub ticks: u64,
    pub ticks_per_second: f64,
    /// Mean per tick [ms]: frames (sensing, neighbours), brains, apply (moves, radio),
    /// statistics (one sample per second of sim time, spread over its ticks).
    pub frames_ms: f64,
    pub brains_ms: f64,
    pub apply_ms: f64,
    pub metrics_ms: f64,
    /// Neighbour pairs per tick: the neighbours of every frame, summed (mean over the
    /// measured ticks).
    pub pairs_per_tick: f64,
    /// Each part's time per pair [ns] (its time over `pairs_per_tick`): frames (the
    /// neighbour lists, with each robot's sensing), radio (apply: the deliveries, with
    /// the moves), brains (the FDL's sums, with each robot's own work).
    pub frames_ns_per_pair: f64,
    pub apply_ns_per_pair: f64,
    pub brains_ns_per_pair: f64,
}

/// What one neighbour pair costs, each part's share [ns]: the dense block's time less the
/// bench block's at the same robots and threads, over the pairs the dense block has more.
/// The robots' own work (sensing, moves, the FDL's per-robot steps) is the same in both
/// and drops out.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PairCostRow {
    pub robots: u32,
    pub threads: usize,
    /// Pairs per tick the dense block has more.
    pub extra_pairs_per_tick: f64,
    /// Frames: the radio's deliveries read into each frame's neighbours.
    pub frames_ns: f64,
    /// Brains: the FDL's sums over Ω_i and r̄.
    pub brains_ns: f64,
    /// Apply: the radio's range search and loss draws, and the deliveries' sort.
    pub apply_ns: f64,
}

impl PairCostRow {
    /// The marginal cost per pair of `dense` over `sparse` (same robots and threads), or
    /// `None` when they differ or the dense block has no more pairs.
    pub fn between(sparse: &InProcessRow, dense: &InProcessRow) -> Option<PairCostRow> {
        let extra = dense.pairs_per_tick - sparse.pairs_per_tick;
        if (sparse.robots, sparse.threads) != (dense.robots, dense.threads) || extra <= 0.0 {
            return None;
        }
        let ns = |d: f64, s: f64| 1e6 * (d - s) / extra;
        Some(PairCostRow {
            robots: dense.robots,
            threads: dense.threads,
            extra_pairs_per_tick: extra,
            frames_ns: ns(dense.frames_ms, sparse.frames_ms),
            brains_ns: ns(dense.brains_ms, sparse.brains_ms),
            apply_ns: ns(dense.apply_ms, sparse.apply_ms),
        })
    }
}

/// The border exchange between two regions of one world.
#[derive(Debug, Clone, Default, Serialize)]
pub struct BorderRow {
    pub robots: u32,
    /// Halo width [m]: the largest R_c plus one tick's travel at the speed limit.
    pub halo_m: f64,
    /// Bodies of one region within the halo of the border (sent to the other).
    pub bodies: usize,
    /// Encoded size of that message [bytes].
    pub bytes: usize,
    pub select_us: f64,
    pub encode_us: f64,
    pub decode_us: f64,
}

/// What a region tells its neighbour of one body in the halo: enough to put it in the
/// neighbour's frames (position now, the broadcast it sent) and statistics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct HaloBody {
    id: u32,
    position: [f64; 2],
    velocity: [f64; 2],
    broadcast: Option<Broadcast>,
}

/// The world of `scenario_path` with `n` robots on a square block of `spacing` at the
/// centre of the bench's world (as its `placement` at 1.2 m; a scenario file holds at
/// most `MAX_ROBOTS`, the world model any number) and a brain per robot.
fn populate(
    scenario_path: &Path,
    n: u32,
    spacing: f64,
) -> anyhow::Result<(Sim, BTreeMap<u32, Brain>)> {
    let scenario = crate::check(scenario_path, &[])?;
    let mut sim = Sim::new(&scenario).map_err(|e| anyhow!("{e}"))?;
    let mut brains = BTreeMap::new();
    let per_row = (f64::from(n)).sqrt().ceil() as u32;
    let centre = crate::bench::bench_side(n) / 2.0;
    let start = centre - spacing / 2.0 * f64::from(per_row.saturating_sub(1));
    for id in 0..n {
        let spawn = [
            start + spacing * f64::from(id % per_row),
            start + spacing * f64::from(id / per_row),
        ];
        sim.add_robot(id, spawn).map_err(|e| anyhow!("{e}"))?;
        let b = Brain::new(id, scenario.robot_params(id), scenario.guidance())
            .map_err(|e| anyhow!("robot {id}: {e}"))?
            .with_body(scenario.body_of(id));
        brains.insert(id, b);
    }
    Ok((sim, brains))
}

/// The brains' answers to `frames`, in parallel, in id order.
fn answer(
    brains: &mut BTreeMap<u32, Brain>,
    frames: &[fluidswarm_protocol::SensorFrame],
) -> Vec<RobotOutput> {
    let mut pairs: Vec<(&fluidswarm_protocol::SensorFrame, &mut Brain)> =
        Vec::with_capacity(frames.len());
    let mut by_id = brains.iter_mut().peekable();
    for f in frames {
        while by_id.next_if(|(id, _)| **id < f.id).is_some() {}
        if let Some((_, b)) = by_id.next_if(|(id, _)| **id == f.id) {
            pairs.push((f, b));
        }
    }
    pairs
        .into_par_iter()
        .with_min_len(16)
        .filter_map(|(f, b)| b.on_frame(f))
        .collect()
}

/// `ticks` oracle ticks of `n` robots from a block of `spacing` on a pool of `threads`,
/// after two ticks.
pub fn in_process_size(
    scenario: &Path,
    n: u32,
    spacing: f64,
    ticks: u64,
    threads: usize,
) -> anyhow::Result<InProcessRow> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| anyhow!("thread pool: {e}"))?;
    pool.install(|| {
        let (mut sim, mut brains) = populate(scenario, n, spacing)?;
        // Two ticks first: the first frames carry no neighbours.
        for _ in 0..2 {
            let frames = sim.frames();
            let out = answer(&mut brains, &frames);
            sim.apply(&out);
        }
        let every = (1.0 / sim.dt()).round().max(1.0) as u64;
        let (mut frames_s, mut brains_s, mut apply_s, mut metrics_s) = (0.0, 0.0, 0.0, 0.0);
        let mut pairs = 0usize;
        let started = Instant::now();
        for k in 0..ticks {
            let t0 = Instant::now();
            let frames = sim.frames();
            let t1 = Instant::now();
            pairs += frames.iter().map(|f| f.neighbors.len()).sum::<usize>();
            let out = answer(&mut brains, &frames);
            let t2 = Instant::now();
            sim.apply(&out);
            let t3 = Instant::now();
            if k % every == 0 {
                std::hint::black_box(sim.metrics());
            }
            let t4 = Instant::now();
            frames_s += (t1 - t0).as_secs_f64();
            brains_s += (t2 - t1).as_secs_f64();
            apply_s += (t3 - t2).as_secs_f64();
            metrics_s += (t4 - t3).as_secs_f64();
        }
        let wall = started.elapsed().as_secs_f64();
        let per = |s: f64| 1e3 * s / ticks.max(1) as f64;
        let per_pair = |s: f64| {
            if pairs > 0 {
                1e9 * s / pairs as f64
            } else {
                0.0
            }
        };
        Ok(InProcessRow {
            robots: n,
            spacing_m: spacing,
            threads,
            ticks,
            ticks_per_second: ticks as f64 / wall.max(1e-9),
            frames_ms: per(frames_s),
            brains_ms: per(brains_s),
            apply_ms: per(apply_s),
            metrics_ms: per(metrics_s),
            pairs_per_tick: pairs as f64 / ticks.max(1) as f64,
            frames_ns_per_pair: per_pair(frames_s),
            apply_ns_per_pair: per_pair(apply_s),
            brains_ns_per_pair: per_pair(brains_s),
        })
    })
}

/// The border exchange of `scenario`'s world split at the middle of its bounds in x,
/// after `settle` ticks (so the broadcasts exist): region west's halo bodies to east.
pub fn border_exchange(scenario: &Path, n: u32, settle: u64) -> anyhow::Result<BorderRow> {
    let s = crate::check(scenario, &[])?;
    let (mut sim, mut brains) = populate(scenario, n, BENCH_SPACING)?;
    for _ in 0..settle {
        let frames = sim.frames();
        let out = answer(&mut brains, &frames);
        sim.apply(&out);
    }
    let b = s
        .resolved_bounds()
        .map_err(|e| anyhow!("the bench scenario's bounds: {e}"))?;
    let border = (b[0] + b[2]) / 2.0;
    let halo = s.fluid.communication_radius + s.fluid.max_speed * s.dt;
    let state = sim.state();
    let last: BTreeMap<u32, Broadcast> = sim.last_broadcasts().into_iter().collect();
    let t0 = Instant::now();
    let bodies: Vec<HaloBody> = state
        .robots
        .iter()
        .filter(|r| r.position[0] < border && r.position[0] >= border - halo)
        .map(|r| HaloBody {
            id: r.id,
            position: r.position,
            velocity: r.velocity,
            broadcast: last.get(&r.id).copied(),
        })
        .collect();
    let t1 = Instant::now();
    let bytes = postcard::to_allocvec(&bodies).map_err(|e| anyhow!("encode: {e}"))?;
    let t2 = Instant::now();
    let back: Vec<HaloBody> = postcard::from_bytes(&bytes).map_err(|e| anyhow!("decode: {e}"))?;
    let t3 = Instant::now();
    anyhow::ensure!(back == bodies, "the halo did not survive its round trip");
    let us = |a: Instant, b: Instant| 1e6 * (b - a).as_secs_f64();
    Ok(BorderRow {
        robots: n,
        halo_m: halo,
        bodies: bodies.len(),
        bytes: bytes.len(),
        select_us: us(t0, t1),
        encode_us: us(t1, t2),
        decode_us: us(t2, t3),
    })
}
