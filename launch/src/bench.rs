//! `swarm-launch bench`: how many robot processes one machine carries.
//!
//! Three measurements in one run, so they read as ratios to each other:
//! - **echo** — the bare bus's ceiling: a hub in this process publishes one frame-sized
//!   message per client process at 20 Hz, and each client (`swarm-launch echo-client`)
//!   only replies. No world, no controller.
//! - **realtime** — world-sim at 20 Hz with N robot-node processes: the share of frames
//!   answered before the next tick, CPU, and RSS per node.
//! - **lockstep** — ticks per second with 20 and 100 robot processes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use fluidswarm_bus::{open_session, BusArgs, Role, Shutdown};
use serde::Serialize;
use zenoh::qos::{CongestionControl, Priority};

use crate::supervisor::{clock_ticks_per_second, proc_usage, spawn, Children};
use world_sim::Summary;

/// Bytes of an echo frame: about a sensor frame with six neighbours and a few obstacle
/// points, so the bus carries what it carries in a real run.
pub const ECHO_FRAME_BYTES: usize = 600;

#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// Robot counts for the realtime and echo scale tests.
    #[arg(long, value_delimiter = ',', default_value = "50,100,200,300")]
    pub sizes: Vec<u32>,
    /// Seconds of measurement per size.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Robot counts for the lockstep throughput test.
    #[arg(long, value_delimiter = ',', default_value = "20,100")]
    pub lockstep: Vec<u32>,
    /// Only these parts (echo, realtime, lockstep); default all.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Stop a scale series at the first size whose on-time share falls below this.
    #[arg(long, default_value_t = 99.0)]
    pub on_time_floor: f64,
    /// Where to write bench.json, scenarios and logs.
    #[arg(long, value_name = "DIR", default_value = "runs/bench")]
    pub out: PathBuf,
    /// Directory holding the world-sim and robot-node binaries (default: next to this one).
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
}

/// One echo-client process: reply to every ping on its key (hidden subcommand).
#[derive(Debug, Clone, clap::Args)]
pub struct EchoClientArgs {
    #[arg(long)]
    pub id: u32,
    #[command(flatten)]
    pub bus: BusArgs,
}

/// One row of a scale series.
#[derive(Debug, Clone, Serialize)]
pub struct ScaleRow {
    pub part: String,
    pub clients: u32,
    /// Clients that were connected when the measurement started.
    pub connected: u32,
    pub frames_sent: u64,
    pub answered_on_time: u64,
    pub on_time_pct: f64,
    /// CPU of all processes of the measurement, % of one core.
    pub cpu_pct: f64,
    /// Mean resident set size of one client/robot process [MB].
    pub rss_mb_per_client: f64,
    /// Resident set size of the hub (world-sim, or this process for echo) [MB].
    pub rss_mb_hub: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct LockstepRow {
    pub robots: u32,
    pub ticks: u64,
    pub wall_s: f64,
    pub ticks_per_second: f64,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct BenchReport {
    pub machine: String,
    pub echo: Vec<ScaleRow>,
    pub realtime: Vec<ScaleRow>,
    pub lockstep: Vec<LockstepRow>,
}

/// CPU ticks of a set of processes and their RSS.
fn sample(pids: &[u32]) -> (u64, Vec<u64>) {
    let mut ticks = 0;
    let mut rss = Vec::new();
    for &pid in pids {
        if let Some((t, r)) = proc_usage(pid) {
            ticks += t;
            rss.push(r);
        }
    }
    (ticks, rss)
}

fn mean_mb(kb: &[u64]) -> f64 {
    if kb.is_empty() {
        0.0
    } else {
        kb.iter().sum::<u64>() as f64 / kb.len() as f64 / 1024.0
    }
}

fn cpu_pct(ticks: u64, wall: Duration) -> f64 {
    100.0 * ticks as f64 / clock_ticks_per_second() / wall.as_secs_f64().max(1e-9)
}

fn free_port() -> anyhow::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

fn bin_path(dir: &Option<PathBuf>, name: &str) -> anyhow::Result<PathBuf> {
    let dir = match dir {
        Some(d) => d.clone(),
        None => std::env::current_exe()?
            .parent()
            .map(Path::to_path_buf)
            .ok_or_else(|| anyhow!("no directory for the binaries"))?,
    };
    let p = dir.join(name);
    if !p.is_file() {
        bail!(
            "{name} not found at {} (cargo build --release)",
            p.display()
        );
    }
    Ok(p)
}

/// The echo client: reply to each ping with the same payload.
pub async fn echo_client(args: EchoClientArgs, shutdown: Shutdown) -> anyhow::Result<()> {
    let session = open_session(&args.bus, Role::Member).await?;
    let prefix = format!("fluidswarm/{}/echo/{}", args.bus.run, args.id);
    let _token = session
        .liveliness()
        .declare_token(format!("{prefix}/alive"))
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let pong = session
        .declare_publisher(format!("{prefix}/pong"))
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let ping = session
        .declare_subscriber(format!("{prefix}/ping"))
        .await
        .map_err(|e| anyhow!("{e}"))?;
    loop {
        tokio::select! {
            _ = shutdown.recv() => break,
            s = ping.recv_async() => {
                let Ok(s) = s else { break };
                if let Err(e) = pong.put(s.payload().clone()).await {
                    tracing::warn!("pong: {e}");
                }
            }
        }
    }
    let _ = session.close().await;
    Ok(())
}

/// Echo series for one size: hub here, `n` client processes.
async fn echo_size(args: &BenchArgs, n: u32, dir: &Path) -> anyhow::Result<ScaleRow> {
    let me = std::env::current_exe()?;
    let port = free_port()?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run = format!("echo{n}");
    let hub_args = BusArgs {
        run: run.clone(),
        listen: vec![endpoint.clone()],
        ..BusArgs::default()
    };
    let session = open_session(&hub_args, Role::Hub).await?;
    let alive = session
        .liveliness()
        .declare_subscriber(format!("fluidswarm/{run}/echo/*/alive"))
        .history(true)
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let tick = Arc::new(AtomicU64::new(0));
    let on_time = Arc::new(AtomicU64::new(0));
    let (t2, o2) = (tick.clone(), on_time.clone());
    let _pongs = session
        .declare_subscriber(format!("fluidswarm/{run}/echo/*/pong"))
        .callback(move |s| {
            let bytes = s.payload().to_bytes();
            if bytes.len() >= 8 {
                let mut seq = [0u8; 8];
                seq.copy_from_slice(&bytes[..8]);
                if u64::from_le_bytes(seq) == t2.load(Ordering::Acquire) {
                    o2.fetch_add(1, Ordering::Relaxed);
                }
            }
        })
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let logs = dir.join(format!("echo-{n}"));
    std::fs::create_dir_all(&logs)?;
    let mut children = Children::default();
    for id in 0..n {
        let a = vec![
            "echo-client".to_string(),
            "--id".into(),
            id.to_string(),
            "--run".into(),
            run.clone(),
            "--connect".into(),
            endpoint.clone(),
        ];
        children.push(spawn(
            &format!("echo {id}"),
            &me,
            &a,
            &logs.join(format!("{id}.log")),
        )?);
    }
    // Wait for the clients (each declares a token once connected), at most 60 s.
    let mut connected = std::collections::BTreeSet::new();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    while connected.len() < n as usize {
        tokio::select! {
            s = alive.recv_async() => {
                if let Ok(s) = s {
                    connected.insert(s.key_expr().as_str().to_string());
                }
            }
            _ = tokio::time::sleep_until(deadline) => break,
        }
        if children.running() < n as usize && connected.len() + children.running() < n as usize {
            // Clients that gave up (could not open a session) will never connect.
            break;
        }
    }
    let connected = connected.len() as u32;
    let mut pubs = Vec::new();
    for id in 0..n {
        pubs.push(
            session
                .declare_publisher(format!("fluidswarm/{run}/echo/{id}/ping"))
                .congestion_control(CongestionControl::Drop)
                .priority(Priority::RealTime)
                .await
                .map_err(|e| anyhow!("{e}"))?,
        );
    }
    let mut pids: Vec<u32> = children.procs.iter().map(|p| p.pid()).collect();
    pids.push(std::process::id());
    let (cpu0, _) = sample(&pids);
    let t0 = Instant::now();
    let mut interval = tokio::time::interval(Duration::from_millis(50));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let ticks = (args.seconds * 20.0).round() as u64;
    let mut sent = 0u64;
    let mut payload = vec![0u8; ECHO_FRAME_BYTES];
    for k in 1..=ticks {
        interval.tick().await;
        tick.store(k, Ordering::Release);
        payload[..8].copy_from_slice(&k.to_le_bytes());
        for p in &pubs {
            if p.put(payload.clone()).await.is_ok() {
                sent += 1;
            }
        }
    }
    // Answers to the last frame get their 50 ms too.
    tokio::time::sleep(Duration::from_millis(50)).await;
    tick.store(u64::MAX, Ordering::Release);
    let wall = t0.elapsed();
    let (cpu1, rss) = sample(&pids);
    let hub_rss = proc_usage(std::process::id()).map_or(0, |(_, r)| r);
    children.stop_all(Duration::from_secs(3)).await;
    let _ = session.close().await;
    let answered = on_time.load(Ordering::Relaxed);
    let client_rss: Vec<u64> = rss[..rss.len().saturating_sub(1)].to_vec();
    Ok(ScaleRow {
        part: "echo".into(),
        clients: n,
        connected,
        frames_sent: sent,
        answered_on_time: answered,
        on_time_pct: if sent > 0 {
            100.0 * answered as f64 / sent as f64
        } else {
            0.0
        },
        cpu_pct: cpu_pct(cpu1.saturating_sub(cpu0), wall),
        rss_mb_per_client: mean_mb(&client_rss),
        rss_mb_hub: hub_rss as f64 / 1024.0,
    })
}

/// A scenario for `n` robots in an open arena, about six neighbours each.
fn bench_scenario(dir: &Path, n: u32, clock: &str, duration: f64) -> anyhow::Result<PathBuf> {
    let side = ((n as f64).sqrt().ceil() * 1.2 + 10.0).max(20.0);
    let text = format!(
        "name = \"bench-{clock}-{n}\"\nduration = {duration}\ndt = 0.05\nseed = 1\n\
         clock = \"{clock}\"\nmetrics_every = 1.0\nlockstep_timeout_ms = 30000\n\
         join_timeout_s = 180.0\n\n[world]\nbounds = [0.0, 0.0, {side}, {side}]\n\n\
         [robots]\ncount = {n}\nplacement = {{ kind = \"block\", center = [{c}, {c}], spacing = 1.2 }}\n\n\
         [fluid]\ncommunication_radius = 2.4\ndeployment_radius = 1.6\ngas_constant = 0.5\n",
        c = side / 2.0
    );
    let path = dir.join(format!("bench-{clock}-{n}.toml"));
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Start world-sim and `n` robot-nodes on `scenario`; returns the children (world-sim
/// first), the run directory and the world log.
async fn start_world(
    args: &BenchArgs,
    scenario: &Path,
    n: u32,
    dir: &Path,
    tag: &str,
) -> anyhow::Result<(Children, PathBuf)> {
    let world = bin_path(&args.bin_dir, "world-sim")?;
    let node = bin_path(&args.bin_dir, "robot-node")?;
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let run_dir = dir.join(tag);
    let logs = run_dir.join("logs");
    std::fs::create_dir_all(&logs)?;
    let scenario_s = scenario.display().to_string();
    let mut children = Children::default();
    let w_args = vec![
        "--scenario".to_string(),
        scenario_s.clone(),
        "--run".into(),
        tag.into(),
        "--listen".into(),
        endpoint.clone(),
        "--out".into(),
        run_dir.display().to_string(),
    ];
    children.push(spawn(
        "world-sim",
        &world,
        &w_args,
        &logs.join("world-sim.log"),
    )?);
    let addr = endpoint.trim_start_matches("tcp/").to_string();
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(&addr).is_err() {
        if Instant::now() > deadline || children.procs[0].poll().is_some() {
            bail!("world-sim did not start listening on {addr}");
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    for id in 0..n {
        let a = vec![
            "--id".to_string(),
            id.to_string(),
            "--scenario".into(),
            scenario_s.clone(),
            "--run".into(),
            tag.into(),
            "--connect".into(),
            endpoint.clone(),
        ];
        children.push(spawn(
            &format!("robot {id}"),
            &node,
            &a,
            &logs.join(format!("robot-{id}.log")),
        )?);
    }
    Ok((children, run_dir))
}

fn read_summary(run_dir: &Path) -> anyhow::Result<Summary> {
    let path = run_dir.join("summary.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    Ok(serde_json::from_str(&text)?)
}

/// Sim time of the last metrics row.
fn sim_time(run_dir: &Path) -> f64 {
    std::fs::read_to_string(run_dir.join("metrics.csv"))
        .ok()
        .and_then(|s| s.lines().last()?.split(',').next()?.parse().ok())
        .unwrap_or(-1.0)
}

async fn realtime_size(args: &BenchArgs, n: u32, dir: &Path) -> anyhow::Result<ScaleRow> {
    let duration = args.seconds + 2.0;
    let scenario = bench_scenario(dir, n, "realtime", duration)?;
    let tag = format!("realtime-{n}");
    let (mut children, run_dir) = start_world(args, &scenario, n, dir, &tag).await?;
    // Measure CPU over the steady part: from sim time 1 s to duration − 1 s.
    let deadline = Instant::now() + Duration::from_secs(240);
    while sim_time(&run_dir) < 1.0 {
        if Instant::now() > deadline || children.procs[0].poll().is_some() {
            bail!("realtime run with {n} robots never got going");
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let pids: Vec<u32> = children.procs.iter().map(|p| p.pid()).collect();
    let (cpu0, _) = sample(&pids);
    let t0 = Instant::now();
    while sim_time(&run_dir) < duration - 1.0 && children.procs[0].poll().is_none() {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let wall = t0.elapsed();
    let (cpu1, rss) = sample(&pids);
    children.wait_one(0, Duration::from_secs(30)).await;
    if !children.wait_all(Duration::from_secs(5)).await {
        children.stop_all(Duration::from_secs(2)).await;
    }
    let s = read_summary(&run_dir)?;
    Ok(ScaleRow {
        part: "realtime".into(),
        clients: n,
        connected: s.robots_start,
        frames_sent: s.frames_sent,
        answered_on_time: s.answers_on_time,
        on_time_pct: if s.frames_sent > 0 {
            100.0 * s.answers_on_time as f64 / s.frames_sent as f64
        } else {
            0.0
        },
        cpu_pct: cpu_pct(cpu1.saturating_sub(cpu0), wall),
        rss_mb_per_client: mean_mb(rss.get(1..).unwrap_or(&[])),
        rss_mb_hub: rss.first().map_or(0.0, |&r| r as f64 / 1024.0),
    })
}

async fn lockstep_size(args: &BenchArgs, n: u32, dir: &Path) -> anyhow::Result<LockstepRow> {
    let scenario = bench_scenario(dir, n, "lockstep", 30.0)?;
    let tag = format!("lockstep-{n}");
    let (mut children, run_dir) = start_world(args, &scenario, n, dir, &tag).await?;
    if !children.wait_one(0, Duration::from_secs(600)).await {
        bail!("lockstep run with {n} robots did not finish in 10 minutes");
    }
    if !children.wait_all(Duration::from_secs(5)).await {
        children.stop_all(Duration::from_secs(2)).await;
    }
    let s = read_summary(&run_dir)?;
    Ok(LockstepRow {
        robots: n,
        ticks: s.ticks,
        wall_s: s.wall_time,
        ticks_per_second: s.ticks_per_second,
    })
}

fn machine() -> String {
    let cpus = std::thread::available_parallelism().map_or(0, |n| n.get());
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("model name"))
                .map(|m| m.trim_start_matches([' ', '\t', ':']).to_string())
        })
        .unwrap_or_default();
    format!("{cpus} cores, {model}")
}

/// Run the benchmark and write `bench.json`; prints a Markdown table.
pub async fn run(args: BenchArgs, shutdown: Shutdown) -> anyhow::Result<BenchReport> {
    std::fs::create_dir_all(&args.out)?;
    let want = |part: &str| args.only.is_empty() || args.only.iter().any(|p| p == part);
    let mut report = BenchReport {
        machine: machine(),
        ..Default::default()
    };
    let mut series: BTreeMap<&str, bool> = BTreeMap::new();
    for &n in &args.sizes {
        for part in ["echo", "realtime"] {
            if !want(part) || series.get(part).copied().unwrap_or(false) || shutdown.is_triggered()
            {
                continue;
            }
            let row = match part {
                "echo" => echo_size(&args, n, &args.out).await,
                _ => realtime_size(&args, n, &args.out).await,
            };
            match row {
                Ok(row) => {
                    eprintln!(
                        "{part:>8} {n:>4}: {:.2} % on time ({} connected), CPU {:.0} %, {:.1} MB/process",
                        row.on_time_pct, row.connected, row.cpu_pct, row.rss_mb_per_client
                    );
                    // The series ends at the first size that no longer keeps up.
                    if row.on_time_pct < args.on_time_floor || row.connected < n {
                        series.insert(part, true);
                    }
                    if part == "echo" {
                        report.echo.push(row);
                    } else {
                        report.realtime.push(row);
                    }
                }
                Err(e) => {
                    eprintln!("{part:>8} {n:>4}: failed: {e:#}");
                    series.insert(part, true);
                }
            }
        }
    }
    if want("lockstep") {
        for &n in &args.lockstep {
            if shutdown.is_triggered() {
                break;
            }
            match lockstep_size(&args, n, &args.out).await {
                Ok(row) => {
                    eprintln!("lockstep {n:>4}: {:.1} ticks/s", row.ticks_per_second);
                    report.lockstep.push(row);
                }
                Err(e) => eprintln!("lockstep {n:>4}: failed: {e:#}"),
            }
        }
    }
    let path = args.out.join("bench.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", path.display()))?;
    println!("{}", markdown(&report));
    Ok(report)
}

/// The report as Markdown tables (docs/performance.md).
pub fn markdown(r: &BenchReport) -> String {
    let mut s = format!("Machine: {}\n\n", r.machine);
    s.push_str("| part | processes | connected | on time | CPU (% of one core) | RSS per process | hub RSS |\n");
    s.push_str("| --- | ---: | ---: | ---: | ---: | ---: | ---: |\n");
    for row in r.echo.iter().chain(&r.realtime) {
        s.push_str(&format!(
            "| {} | {} | {} | {:.2} % | {:.0} | {:.1} MB | {:.1} MB |\n",
            row.part,
            row.clients,
            row.connected,
            row.on_time_pct,
            row.cpu_pct,
            row.rss_mb_per_client,
            row.rss_mb_hub
        ));
    }
    s.push_str("\n| lockstep robots | ticks | wall | ticks/s |\n| ---: | ---: | ---: | ---: |\n");
    for row in &r.lockstep {
        s.push_str(&format!(
            "| {} | {} | {:.2} s | {:.1} |\n",
            row.robots, row.ticks, row.wall_s, row.ticks_per_second
        ));
    }
    s
}
