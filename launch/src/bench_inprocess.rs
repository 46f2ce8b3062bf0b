//! The in-process part of `swarm-launch bench` (`--only in-process`): the oracle's tick
//! — the same `Sim` and every robot's `Brain`, no bus — at 1 000 to 50 000 robots, on
//! one thread and on every core of the same run, so the speed-up is a ratio of one
//! bench run; and where a tick's time goes (the world's frames, the brains, the world's
//! moves and radio, the statistics). Recording is left out: it is the same file writing
//! for any clock (docs/performance.md, "Recording run.mcap").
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

/// One size of the in-process series on one thread count.
#[derive(Debug, Clone, Default, Serialize)]
pub struct InProcessRow {
    pub robots: u32,
    pub threads: usize,
    pub ticks: u64,
    pub ticks_per_second: f64,
    /// Mean per tick [ms]: frames (sensing, neighbours), brains, apply (moves, radio),
    /// statistics (one sample per second of sim time, spread over its ticks).
    pub frames_ms: f64,
    pub brains_ms: f64,
    pub apply_ms: f64,
    pub metrics_ms: f64,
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

/// The world of `scenario_path` with `n` robots on the bench's 1.2 m block (as its
/// `placement`; a scenario file holds at most `MAX_ROBOTS`, the world model any number)
/// and a brain per robot.
fn populate(scenario_path: &Path, n: u32) -> anyhow::Result<(Sim, BTreeMap<u32, Brain>)> {
    let scenario = crate::check(scenario_path, &[])?;
    let mut sim = Sim::new(&scenario).map_err(|e| anyhow!("{e}"))?;
    let mut brains = BTreeMap::new();
    let per_row = (f64::from(n)).sqrt().ceil() as u32;
    let centre = crate::bench::bench_side(n) / 2.0;
    let start = centre - 0.6 * f64::from(per_row.saturating_sub(1));
    for id in 0..n {
        let spawn = [
            start + 1.2 * f64::from(id % per_row),
            start + 1.2 * f64::from(id / per_row),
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

/// `ticks` oracle ticks of `n` robots on a pool of `threads`, after `warmup` ticks.
pub fn in_process_size(
    scenario: &Path,
    n: u32,
    ticks: u64,
    threads: usize,
) -> anyhow::Result<InProcessRow> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| anyhow!("thread pool: {e}"))?;
    pool.install(|| {
        let (mut sim, mut brains) = populate(scenario, n)?;
        // Two ticks first: the first frames carry no neighbours.
        for _ in 0..2 {
            let frames = sim.frames();
            let out = answer(&mut brains, &frames);
            sim.apply(&out);
        }
        let every = (1.0 / sim.dt()).round().max(1.0) as u64;
        let (mut frames_s, mut brains_s, mut apply_s, mut metrics_s) = (0.0, 0.0, 0.0, 0.0);
        let started = Instant::now();
        for k in 0..ticks {
            let t0 = Instant::now();
            let frames = sim.frames();
            let t1 = Instant::now();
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
        Ok(InProcessRow {
            robots: n,
            threads,
            ticks,
            ticks_per_second: ticks as f64 / wall.max(1e-9),
            frames_ms: per(frames_s),
            brains_ms: per(brains_s),
            apply_ms: per(apply_s),
            metrics_ms: per(metrics_s),
        })
    })
}

/// The border exchange of `scenario`'s world split at the middle of its bounds in x,
/// after `settle` ticks (so the broadcasts exist): region west's halo bodies to east.
pub fn border_exchange(scenario: &Path, n: u32, settle: u64) -> anyhow::Result<BorderRow> {
    let s = crate::check(scenario, &[])?;
    let (mut sim, mut brains) = populate(scenario, n)?;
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
