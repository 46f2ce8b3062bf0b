//! `swarm-launch bench --only start`: a lockstep swarm of N robot processes started on a
//! machine kept busy on purpose, paced by the world's joins (`--start-window` of
//! [`paced_window`]: the default, and always below N) and all at once.
//!
//! `--start-load` threads of this process spin for the whole measurement, as a build or
//! another run beside the swarm would. For each start it records when the world reported
//! every robot joined (world-sim's `join.json`) and whether the run kept all of them.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::bench::{bench_scenario, BenchArgs, SwarmRun};

/// The paced start's window for `n` robots: the launcher's default
/// ([`crate::DEFAULT_START_WINDOW`]), but below `n` (half of it, at least 1) for a swarm no
/// larger than the default, so the pacer holds robots back in every paced start, the
/// bench's own test of 4 robots included.
pub fn paced_window(n: u32) -> u32 {
    crate::DEFAULT_START_WINDOW.min(n / 2).max(1)
}

/// One start of the series.
#[derive(Debug, Clone, Serialize)]
pub struct StartRow {
    pub robots: u32,
    pub load_threads: u32,
    /// `--start-window` (robots started and not yet joined at most).
    pub window: u32,
    /// Robots the world admitted before its first tick.
    pub joined: u32,
    /// From the launcher's start until the world reported the last join [s] (`None`:
    /// not every robot joined).
    pub join_s: Option<f64>,
    /// The run's robots at its first tick (`summary.json`), 0 if it failed.
    pub robots_start: u32,
    /// "ok", or why the run failed (the last line of the launcher's log).
    pub result: String,
}

/// Busy threads: each spins until dropped.
struct Load {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Load {
    fn start(n: u32) -> Load {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..n)
            .map(|_| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let mut x = 0u64;
                    while !stop.load(Ordering::Relaxed) {
                        x = std::hint::black_box(
                            x.wrapping_mul(6364136223846793005).wrapping_add(1),
                        );
                    }
                })
            })
            .collect();
        Load { stop, threads }
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// The world's count of joins (read on an async loop: a regular file only).
fn joined(dir: &Path) -> u32 {
    fluidswarm_procs::private::read_regular(&dir.join(world_sim::JOIN_FILE), 4096)
        .ok()
        .and_then(|t| serde_json::from_slice::<serde_json::Value>(&t).ok())
        .and_then(|v| v["joined"].as_u64())
        .map_or(0, |n| n as u32)
}

/// The launcher log's last non-empty line.
fn last_line(path: &Path) -> String {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("")
        .to_string()
}

/// One start of `n` robots with `window` under `load` spinning threads: 20 lockstep
/// ticks after the joins, and the world's usual 30 s join timeout.
pub async fn start_size(args: &BenchArgs, n: u32, window: u32) -> anyhow::Result<StartRow> {
    let scenario = bench_scenario(&args.out, n, "lockstep", 1.0)?;
    let tag = format!("start-{n}-window-{window}");
    let extra = [
        "--set".to_string(),
        "join_timeout_s=30".to_string(),
        "--no-mcap".to_string(),
        "--start-window".to_string(),
        window.to_string(),
    ];
    let _load = Load::start(args.start_load);
    let t0 = Instant::now();
    let mut run = SwarmRun::start_with(args, &scenario, &tag, &extra)?;
    let mut join_s = None;
    while !run.exited() && t0.elapsed() < Duration::from_secs(120) {
        if joined(&run.dir) >= n {
            join_s = Some(t0.elapsed().as_secs_f64());
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let dir = run.dir.clone();
    let log = args.out.join(format!("{tag}.log"));
    let (robots_start, result) = match run.finish(Duration::from_secs(300)).await {
        Ok(s) if s.robots_start == n => (s.robots_start, "ok".to_string()),
        Ok(s) => (
            s.robots_start,
            format!("{} of {n} at the first tick", s.robots_start),
        ),
        Err(_) => (0, last_line(&log)),
    };
    Ok(StartRow {
        robots: n,
        load_threads: args.start_load,
        window,
        joined: joined(&dir),
        join_s,
        robots_start,
        result,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_paced_start_holds_robots_back_at_every_size() {
        assert_eq!(paced_window(1000), crate::DEFAULT_START_WINDOW);
        assert_eq!(paced_window(4), 2);
        assert_eq!(paced_window(1), 1);
        for n in 2..=1000 {
            let w = paced_window(n);
            assert!(w >= 1 && w < n, "{n}: {w}");
        }
    }
}
