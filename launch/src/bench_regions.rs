//! The split-world part of `swarm-launch bench` (`--only regions`): the lockstep robots of
//! the bench scenario with the world split into K = 1, 2, 4 world-sims
//! (`swarm-launch run --regions K`, docs/regions.md), each size and K one whole run, as an
//! operator starts it. A row gives the robots each region sent frames to, the ticks a
//! second, and the barrier among the regions: how long the lead waited for the other
//! regions' reports after its own robots had answered.

use std::time::Duration;

use serde::Serialize;
use world_sim::TickTime;

use crate::bench::{bench_scenario, BenchArgs, SwarmRun};

/// The regions K of the series.
pub const REGIONS: [u32; 3] = [1, 2, 4];

/// One size and K of the series.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RegionRow {
    pub robots: u32,
    pub regions: u32,
    /// Mean robots each region sent a frame per tick, by region.
    pub robots_per_region: Vec<f64>,
    pub ticks: u64,
    pub ticks_per_second: f64,
    /// Mean wait of the lead for the other regions' reports [ms a tick] (0 for K = 1).
    pub barrier_ms: f64,
    /// The lead's breakdown of a tick.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tick_time: Option<TickTime>,
}

/// `n` lockstep robots of the bench scenario with the world in `k` regions.
pub async fn regions_size(args: &BenchArgs, n: u32, k: u32) -> anyhow::Result<RegionRow> {
    let duration = args.lockstep_ticks as f64 * 0.05;
    let scenario = bench_scenario(&args.out, n, "lockstep", duration)?;
    let tag = format!("regions-{n}-k{k}");
    let run = SwarmRun::start_with(args, &scenario, &tag, &["--regions".into(), k.to_string()])?;
    let s = run.finish(Duration::from_secs(1800)).await?;
    if s.ticks == 0 {
        anyhow::bail!("{n} robots in {k} regions made no tick: {}", s.end_reason);
    }
    let ticks = s.ticks.max(1) as f64;
    let (robots_per_region, barrier_ms) = match &s.regions {
        Some(r) => (
            r.frames.values().map(|&f| f as f64 / ticks).collect(),
            r.barrier_ms,
        ),
        None => (vec![s.frames_sent as f64 / ticks], 0.0),
    };
    Ok(RegionRow {
        robots: n,
        regions: k,
        robots_per_region,
        ticks: s.ticks,
        ticks_per_second: s.ticks_per_second,
        barrier_ms,
        tick_time: s.tick_time,
    })
}

/// The series as a markdown table, each row over the bare bus's lockstep floor of its
/// size when this bench run measured it (`floor`, the echo-lockstep rows).
pub fn markdown(rows: &[RegionRow], floor: &[crate::bench::LockstepRow]) -> String {
    let mut out = String::from(
        "| robots | regions | robots per region | ticks/s | over the floor | barrier [ms/tick] | lead's frames / publish / wait [ms/tick] |\n\
         | ---: | ---: | --- | ---: | ---: | ---: | --- |\n",
    );
    for r in rows {
        let per: Vec<String> = r
            .robots_per_region
            .iter()
            .map(|n| format!("{n:.0}"))
            .collect();
        let parts = r.tick_time.map_or("—".to_string(), |t| {
            format!(
                "{:.1} / {:.1} / {:.1}",
                t.frames_ms, t.publish_ms, t.wait_ms
            )
        });
        let ratio = floor
            .iter()
            .find(|f| f.clients == r.robots && f.ticks_per_second > 0.0)
            .map_or("—".to_string(), |f| {
                format!("{:.2}", r.ticks_per_second / f.ticks_per_second)
            });
        out.push_str(&format!(
            "| {} | {} | {} | {:.1} | {ratio} | {:.2} | {parts} |\n",
            r.robots,
            r.regions,
            per.join(" + "),
            r.ticks_per_second,
            r.barrier_ms
        ));
    }
    out
}
