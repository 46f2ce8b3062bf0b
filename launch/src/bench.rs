//! `swarm-launch bench`: how many robot processes one machine carries.
//!
//! Its measurements run in one process, back to back, so they read as ratios to each other:
//! - **echo** — the bare bus's real-time ceiling: a hub in this process publishes one
//!   frame-sized message per client process at 20 Hz, and each client
//!   (`swarm-launch echo-client`) only replies with an answer-sized message.
//! - **realtime** — `swarm-launch run` at 20 Hz with N robot-node processes, everything a
//!   real run has on (access control, the CCL, recording): the share of frames answered
//!   before the next tick, CPU, and memory per node.
//! - **echo-lockstep** — the bare bus's lockstep floor: the hub sends one frame to every
//!   client and waits for every reply, round after round. Named in `--only`, the same
//!   floor with each client declaring itself as a robot-node does (**echo-lockstep-robot**)
//!   and with the run's access control on top (**echo-lockstep-acl**).
//! - **echo-lockstep-work** — the floor with each client doing a robot's work with a real
//!   frame of its own (`bench_work`): what the robot's own side of a message costs.
//! - **lockstep** — ticks per second of `swarm-launch run` in lockstep, and where
//!   world-sim's time goes per tick; with `--compare-bin-dir` once more with another
//!   build's binaries, right after.
//! - **regions** — named in `--only`: the same lockstep robots with the world split into
//!   K = 1, 2, 4 world-sims (`run --regions K`): ticks per second, the robots each region
//!   serves, and the barrier among the regions (`bench_regions`).
//! - **start** — N robot processes started in lockstep beside spinning threads, paced by
//!   the world's joins and all at once (`bench_start`).
//! - **in-process** — the oracle's tick at 1 000–100 000 robots from the bench's block
//!   and at 10 000 from the dense one, on one thread and on every core, with each part's
//!   cost per neighbour pair, and a region border's exchange (`bench_inprocess`).
//!
//! Ping and pong are sized from the bench scenario itself: the mean `encode()` length of
//! its first frames, and of the robots' answers to them.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use fluidswarm_bus::{BusArgs, Role, Shutdown};
use fluidswarm_protocol::{encode, Keys};
use fluidswarm_world::Sim;
use robot_node::Brain;
use serde::Serialize;
use tokio::sync::Notify;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

use crate::supervisor::{clock_ticks_per_second, proc_usage, spawn, Children};
use world_sim::{Summary, TickTime};

/// Every part of the bench, in the order it runs.
pub const PARTS: [&str; 10] = [
    "echo",
    "realtime",
    "echo-lockstep",
    "echo-lockstep-robot",
    "echo-lockstep-acl",
    "echo-lockstep-work",
    "lockstep",
    "regions",
    "start",
    "in-process",
];

/// Parts that run only when `--only` names them: what the floor costs with the hub's
/// routing tables and access control of a real run, and the world split into regions
/// (three whole runs a size).
pub const ON_REQUEST: [&str; 3] = ["echo-lockstep-robot", "echo-lockstep-acl", "regions"];

#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// Robot counts for the realtime and echo scale series (steps of 25 near the limit).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "50,100,200,250,275,300,325,350,375,400,425,450,475,500"
    )]
    pub sizes: Vec<u32>,
    /// Seconds of measurement per size (real time: the same window for echo and robots).
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Robot counts for the lockstep series (robots and bare bus).
    #[arg(long, value_delimiter = ',', default_value = "20,100,300,1000")]
    pub lockstep: Vec<u32>,
    /// Ticks of each lockstep measurement.
    #[arg(long, default_value_t = 600)]
    pub lockstep_ticks: u64,
    /// Robot counts for the in-process series (the oracle's tick, no bus) from the
    /// bench's 1.2 m block, each on one thread and on every core.
    #[arg(long, value_delimiter = ',', default_value = "1000,10000,50000,100000")]
    pub in_process: Vec<u32>,
    /// Robot counts for the in-process series from the dense 0.4 m block every spreading
    /// scenario starts from (about 62 neighbours each), on one thread and on every core.
    #[arg(long, value_delimiter = ',', default_value = "10000")]
    pub in_process_dense: Vec<u32>,
    /// Ticks of each in-process measurement.
    #[arg(long, default_value_t = 40)]
    pub in_process_ticks: u64,
    /// Ping size of the bare-bus series [bytes] instead of the bench scenario's mean
    /// frame: what a smaller frame would buy the bus, measured before changing the wire.
    #[arg(long, value_name = "BYTES", value_parser = clap::value_parser!(u32).range(8..=65536))]
    pub ping_bytes: Option<u32>,
    /// Robot counts for the start series (each started paced, then all at once).
    #[arg(long, value_delimiter = ',', default_value = "1000")]
    pub start: Vec<u32>,
    /// Spinning threads beside each start of the start series.
    #[arg(long, default_value_t = 2)]
    pub start_load: u32,
    /// Only these parts (echo, realtime, echo-lockstep, lockstep, start, in-process);
    /// default all.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Stop a scale series at the first size whose on-time share falls below this.
    #[arg(long, default_value_t = 99.0)]
    pub on_time_floor: f64,
    /// Where to write bench.json, scenarios and logs.
    #[arg(long, value_name = "DIR", default_value = "runs/bench")]
    pub out: PathBuf,
    /// Directory holding the world-sim, robot-node and ccl-operator binaries (default:
    /// next to this one).
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
    /// Run each lockstep size's robots a second time right after, with the world-sim,
    /// robot-node and ccl-operator in DIR: two builds side by side in one run
    /// (`lockstep_b` in bench.json).
    #[arg(long, value_name = "DIR")]
    pub compare_bin_dir: Option<PathBuf>,
}

/// One echo-client process: answer every ping on its key (hidden subcommand).
#[derive(Debug, Clone, clap::Args)]
pub struct EchoClientArgs {
    #[arg(long)]
    pub id: u32,
    /// Bytes of each answer (at least 8: the ping's sequence number comes back first).
    #[arg(long, default_value_t = 120)]
    pub pong_bytes: usize,
    /// Sit on the bus as robot-node `--id` does: pinged on its frame key, answering on
    /// its output key, with its other subscriptions, publishers and liveliness token.
    #[arg(long)]
    pub as_robot: bool,
    /// Do a robot's work with each ping (the work floor): decode the frame after the
    /// sequence number, run the control step of this id's robot of this bench scenario
    /// file, and answer with the encoded output.
    #[arg(long, value_name = "SCENARIO", conflicts_with = "as_robot")]
    pub work: Option<PathBuf>,
    #[command(flatten)]
    pub bus: BusArgs,
}

/// Memory of one process [kB]: resident (shared text pages included), proportional
/// (shared pages divided among the processes mapping them) and private.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Memory {
    pub rss_kb: u64,
    pub pss_kb: u64,
    pub private_kb: u64,
}

/// Mean memory of a set of processes [MB].
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct MemoryMb {
    pub rss: f64,
    pub pss: f64,
    pub private: f64,
}

impl MemoryMb {
    fn mean(m: &[Memory]) -> MemoryMb {
        if m.is_empty() {
            return MemoryMb::default();
        }
        let n = m.len() as f64 * 1024.0;
        MemoryMb {
            rss: m.iter().map(|x| x.rss_kb).sum::<u64>() as f64 / n,
            pss: m.iter().map(|x| x.pss_kb).sum::<u64>() as f64 / n,
            private: m.iter().map(|x| x.private_kb).sum::<u64>() as f64 / n,
        }
    }
}

/// `/proc/PID/smaps_rollup`; None if the process is gone.
pub fn memory(pid: u32) -> Option<Memory> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
    let field = |name: &str| -> u64 {
        text.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.split_whitespace().next()?.parse().ok())
            .unwrap_or(0)
    };
    Some(Memory {
        rss_kb: field("Rss:"),
        pss_kb: field("Pss:"),
        private_kb: field("Private_Clean:") + field("Private_Dirty:"),
    })
}

/// One row of a real-time scale series.
#[derive(Debug, Clone, Serialize)]
pub struct ScaleRow {
    pub part: String,
    pub clients: u32,
    /// Clients connected (echo) or robots at the first tick (realtime).
    pub connected: u32,
    pub frames_sent: u64,
    pub answered_on_time: u64,
    pub on_time_pct: f64,
    /// CPU of all processes of the measurement, % of one core.
    pub cpu_pct: f64,
    /// Mean memory of one client/robot process.
    pub client: MemoryMb,
    /// The hub (this process for echo, world-sim for realtime).
    pub hub: MemoryMb,
}

/// One row of a lockstep series.
#[derive(Debug, Clone, Serialize)]
pub struct LockstepRow {
    pub part: String,
    pub clients: u32,
    /// Clients that answered every round (echo) or robots at the end (robots).
    pub answering: u32,
    pub ticks: u64,
    pub wall_s: f64,
    pub ticks_per_second: f64,
    /// world-sim's breakdown of a tick (robots only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tick_time: Option<TickTime>,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct BenchReport {
    pub machine: String,
    /// Mean `encode()` length of a frame of the bench scenario, and of a robot's answer
    /// to it: the sizes of the echo series' ping and pong.
    pub frame_bytes: usize,
    pub answer_bytes: usize,
    /// The bare-bus series' ping size when `--ping-bytes` set it apart from the frame.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ping_bytes: Option<usize>,
    pub echo: Vec<ScaleRow>,
    pub realtime: Vec<ScaleRow>,
    pub echo_lockstep: Vec<LockstepRow>,
    /// The floor with each client declaring itself as a robot (`echo-lockstep-robot`),
    /// and that under the run's access control (`echo-lockstep-acl`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub echo_lockstep_robot: Vec<LockstepRow>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub echo_lockstep_acl: Vec<LockstepRow>,
    /// The floor with each client doing a robot's work with a real frame
    /// (`echo-lockstep-work`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub echo_lockstep_work: Vec<LockstepRow>,
    pub lockstep: Vec<LockstepRow>,
    /// The robots with `--compare-bin-dir`'s binaries.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub lockstep_b: Vec<LockstepRow>,
    /// The lockstep robots with the world in K = 1, 2, 4 regions (`--only regions`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub regions: Vec<crate::bench_regions::RegionRow>,
    pub start: Vec<crate::bench_start::StartRow>,
    pub in_process: Vec<crate::bench_inprocess::InProcessRow>,
    /// The same from the dense 0.4 m block.
    pub in_process_dense: Vec<crate::bench_inprocess::InProcessRow>,
    /// What a neighbour pair costs, where a size ran from both blocks.
    pub pair_cost: Vec<crate::bench_inprocess::PairCostRow>,
    pub border: Option<crate::bench_inprocess::BorderRow>,
}

impl BenchReport {
    /// Largest size of a series at or above the on-time floor.
    pub fn ceiling(rows: &[ScaleRow], floor: f64) -> Option<u32> {
        rows.iter()
            .filter(|r| r.on_time_pct >= floor && r.connected == r.clients)
            .map(|r| r.clients)
            .max()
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

/// The echo client: answer each ping with `pong_bytes` bytes starting with its sequence
/// number, from the subscriber's callback as a robot-node answers a frame.
pub async fn echo_client(args: EchoClientArgs, shutdown: Shutdown) -> anyhow::Result<()> {
    let mut config = fluidswarm_bus::session_config(&args.bus, Role::Member)?;
    fluidswarm_bus::lean_client(&mut config)?;
    let session = fluidswarm_bus::open_configured(&args.bus, config).await?;
    if args.as_robot {
        return echo_as_robot(&args, session, shutdown).await;
    }
    let prefix = format!("fluidswarm/{}/echo/{}", args.bus.run, args.id);
    let pong = session
        .declare_publisher(format!("{prefix}/pong"))
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let size = args.pong_bytes.max(8);
    // Locked per ping, as robot-node locks its core.
    let work = match &args.work {
        Some(scenario) => Some(std::sync::Mutex::new(crate::bench_work::Work::new(
            scenario, args.id,
        )?)),
        None => None,
    };
    let _ping = session
        .declare_subscriber(format!("{prefix}/ping"))
        .callback(move |s| {
            let ping = s.payload().to_bytes();
            let answer = match &work {
                Some(w) => match w.lock().ok().and_then(|mut w| w.answer(&ping)) {
                    Some(a) => a,
                    None => return tracing::warn!("a ping without this robot's frame"),
                },
                None => pong_of(&ping, size),
            };
            if let Err(e) = pong.put(answer).wait() {
                tracing::warn!("pong: {e}");
            }
        })
        .await
        .map_err(|e| anyhow!("{e}"))?;
    // Alive only once it listens: the hub's first ping must find the subscriber.
    let _token = session
        .liveliness()
        .declare_token(format!("{prefix}/alive"))
        .await
        .map_err(|e| anyhow!("{e}"))?;
    shutdown.recv().await;
    let _ = session.close().await;
    Ok(())
}

/// The pong of an echo client: `size` bytes, the ping's sequence number first.
fn pong_of(ping: &[u8], size: usize) -> Vec<u8> {
    let mut answer = vec![0u8; size.max(8)];
    let n = ping.len().min(8);
    answer[..n].copy_from_slice(&ping[..n]);
    answer
}

/// The echo client as a robot on the bus: what robot-node's `serve` declares, with the
/// same QoS, but answering each ping with its pong in the frame subscriber's callback
/// instead of running the robot. The token comes last, as the bare client's does, so the
/// hub's first ping finds the subscriber; the routing tables end up the same.
async fn echo_as_robot(
    args: &EchoClientArgs,
    session: zenoh::Session,
    shutdown: Shutdown,
) -> anyhow::Result<()> {
    let e = |e: zenoh::Error| anyhow!("{e}");
    let keys = Keys::new(&args.bus.run).map_err(|e| anyhow!("{e}"))?;
    let id = args.id;
    let short = Duration::from_millis(500);
    // Whether another node runs this id.
    let replies = session
        .liveliness()
        .get(keys.robot_alive(id))
        .timeout(short)
        .await
        .map_err(e)?;
    while replies.recv_async().await.is_ok() {}
    let pong = session
        .declare_publisher(keys.robot_out(id))
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .await
        .map_err(e)?;
    let _applied = session
        .declare_publisher(keys.robot_applied(id))
        .congestion_control(CongestionControl::Drop)
        .priority(Priority::DataLow)
        .await
        .map_err(e)?;
    let _hello = session
        .declare_publisher(keys.robot_hello(id))
        .await
        .map_err(e)?;
    let size = args.pong_bytes;
    let _frames = session
        .declare_subscriber(keys.robot_frame(id))
        .callback(move |s| {
            if let Err(e) = pong.put(pong_of(&s.payload().to_bytes(), size)).wait() {
                tracing::warn!("pong: {e}");
            }
        })
        .await
        .map_err(e)?;
    let _params = session
        .declare_subscriber(keys.ccl_params())
        .await
        .map_err(e)?;
    let _stop = session
        .declare_subscriber(keys.robot_stop(id))
        .await
        .map_err(e)?;
    let _end = session
        .declare_subscriber(keys.world_end())
        .await
        .map_err(e)?;
    let replies = session
        .get(keys.ccl_params())
        .timeout(short)
        .await
        .map_err(e)?;
    while replies.recv_async().await.is_ok() {}
    let _token = session
        .liveliness()
        .declare_token(keys.robot_alive(id))
        .await
        .map_err(e)?;
    shutdown.recv().await;
    let _ = session.close().await;
    Ok(())
}

/// How the bare bus's clients sit on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Floor {
    /// One subscription, one publisher and a token each, on the bench's own keys.
    Bare,
    /// On a robot's keys with everything a robot-node declares; the hub declares what
    /// world-sim does (`echo-client --as-robot`).
    Robot,
    /// As `Robot`, each client with its robot's credentials and the hub enforcing the
    /// run's access control, as `swarm-launch run` has it.
    Access,
    /// As `Bare`, each client doing a robot's work with a real frame of its own
    /// (`crate::bench_work`).
    Work,
}

impl Floor {
    fn part(self) -> &'static str {
        match self {
            Floor::Bare => "echo-lockstep",
            Floor::Robot => "echo-lockstep-robot",
            Floor::Access => "echo-lockstep-acl",
            Floor::Work => "echo-lockstep-work",
        }
    }
}

/// What world-sim declares besides its frames and the outputs' subscription, so the
/// hub's tables hold what they hold in a run (background: until the session closes).
async fn declare_as_world(session: &zenoh::Session, keys: &Keys) -> anyhow::Result<()> {
    let e = |e: zenoh::Error| anyhow!("{e}");
    for key in [keys.all_hello(), keys.all_applied()] {
        session
            .declare_subscriber(key)
            .callback(|_| {})
            .background()
            .await
            .map_err(e)?;
    }
    session
        .liveliness()
        .declare_subscriber(keys.ccl_alive())
        .history(true)
        .callback(|_| {})
        .background()
        .await
        .map_err(e)?;
    session
        .declare_queryable(keys.world_state())
        .callback(|_| {})
        .background()
        .await
        .map_err(e)?;
    Ok(())
}

/// Answers of the current round, counted by the pong subscriber.
#[derive(Default)]
struct Round {
    seq: AtomicU64,
    on_time: AtomicU64,
    this_round: AtomicU64,
    want: AtomicU64,
    complete: Notify,
}

/// The echo hub: this process, `n` echo-client processes connected to it.
struct EchoHub {
    session: zenoh::Session,
    children: Children,
    pubs: Vec<zenoh::pubsub::Publisher<'static>>,
    /// The work floor's frame of each client, sent after the round's number.
    frames: Option<Vec<Vec<u8>>>,
    connected: u32,
    round: Arc<Round>,
    _pongs: zenoh::pubsub::Subscriber<()>,
}

impl EchoHub {
    /// `block`: pings wait for a full queue (lockstep) instead of being dropped (real
    /// time), as world-sim's frames do.
    async fn start(
        n: u32,
        pong_bytes: usize,
        logs: &Path,
        run: &str,
        block: bool,
        floor: Floor,
        work: Option<&Wire>,
    ) -> anyhow::Result<EchoHub> {
        if floor == Floor::Work && work.is_none_or(|w| w.frames.is_empty()) {
            bail!("the work floor needs the probe's frames");
        }
        let me = std::env::current_exe()?;
        let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
        let keys = Keys::new(run).map_err(|e| anyhow!("{e}"))?;
        std::fs::create_dir_all(logs)?;
        let access = if floor == Floor::Access {
            let dir = logs.join("access");
            if dir.exists() {
                std::fs::remove_dir_all(&dir)?;
            }
            let plan = fluidswarm_access::Plan {
                run: run.to_string(),
                endpoint: endpoint.clone(),
                robots: (0..n).collect(),
                hosts: Vec::new(),
                base: None,
                ros2: Default::default(),
            };
            Some(fluidswarm_access::AccessDir::create(&dir, &plan)?)
        } else {
            None
        };
        let hub_args = BusArgs {
            run: run.to_string(),
            listen: vec![endpoint.clone()],
            zenoh_config: access.as_ref().map(|a| a.hub()).transpose()?,
            ..BusArgs::default()
        };
        let mut config = fluidswarm_bus::session_config(&hub_args, Role::Hub)?;
        fluidswarm_bus::size_hub(&mut config, n as usize + 64)?;
        let session = fluidswarm_bus::open_configured(&hub_args, config).await?;
        let (alive_key, pong_key) = match floor {
            Floor::Bare | Floor::Work => (
                format!("fluidswarm/{run}/echo/*/alive"),
                format!("fluidswarm/{run}/echo/*/pong"),
            ),
            Floor::Robot | Floor::Access => {
                declare_as_world(&session, &keys).await?;
                (keys.all_alive(), keys.all_out())
            }
        };
        let ping_key = |id: u32| match floor {
            Floor::Bare | Floor::Work => format!("fluidswarm/{run}/echo/{id}/ping"),
            Floor::Robot | Floor::Access => keys.robot_frame(id),
        };
        let alive = session
            .liveliness()
            .declare_subscriber(alive_key)
            .history(true)
            .await
            .map_err(|e| anyhow!("{e}"))?;
        let round = Arc::new(Round::default());
        let r = round.clone();
        let pongs = session
            .declare_subscriber(pong_key)
            .callback(move |s| {
                let bytes = s.payload().to_bytes();
                if bytes.len() >= 8 {
                    let mut seq = [0u8; 8];
                    seq.copy_from_slice(&bytes[..8]);
                    if u64::from_le_bytes(seq) == r.seq.load(Ordering::Acquire) {
                        r.on_time.fetch_add(1, Ordering::Relaxed);
                        let got = r.this_round.fetch_add(1, Ordering::AcqRel) + 1;
                        if got == r.want.load(Ordering::Acquire) {
                            r.complete.notify_one();
                        }
                    }
                }
            })
            .await
            .map_err(|e| anyhow!("{e}"))?;
        let mut children = Children::default();
        for id in 0..n {
            let mut a = vec![
                "echo-client".to_string(),
                "--id".into(),
                id.to_string(),
                "--pong-bytes".into(),
                pong_bytes.to_string(),
                "--run".into(),
                run.to_string(),
                "--connect".into(),
                endpoint.clone(),
            ];
            match (floor, work) {
                (Floor::Robot | Floor::Access, _) => a.push("--as-robot".into()),
                (Floor::Work, Some(w)) => {
                    a.extend(["--work".to_string(), w.scenario.display().to_string()])
                }
                _ => {}
            }
            if let Some(access) = &access {
                let config = access.config(fluidswarm_protocol::Role::Robot(id))?;
                a.extend(["--zenoh-config".to_string(), config.display().to_string()]);
            }
            children.push(spawn(
                &format!("echo {id}"),
                &me,
                &a,
                &logs.join(format!("{id}.log")),
            )?);
        }
        // Each client declares a token once connected; at most 120 s for all of them.
        let mut connected = BTreeSet::new();
        let deadline = tokio::time::Instant::now() + Duration::from_secs(120);
        while connected.len() < n as usize {
            tokio::select! {
                s = alive.recv_async() => {
                    if let Ok(s) = s {
                        connected.insert(s.key_expr().as_str().to_string());
                    }
                }
                _ = tokio::time::sleep_until(deadline) => break,
            }
            if connected.len() + children.running() < n as usize {
                // Clients that gave up (could not open a session) will never connect.
                break;
            }
        }
        let mut pubs = Vec::new();
        for id in 0..n {
            pubs.push(
                session
                    .declare_publisher(ping_key(id))
                    .congestion_control(if block {
                        CongestionControl::Block
                    } else {
                        CongestionControl::Drop
                    })
                    .priority(Priority::RealTime)
                    .await
                    .map_err(|e| anyhow!("{e}"))?,
            );
        }
        Ok(EchoHub {
            session,
            children,
            pubs,
            frames: work
                .filter(|_| floor == Floor::Work)
                .map(|w| crate::bench_work::spread(&w.frames, n as usize)),
            connected: connected.len() as u32,
            round,
            _pongs: pongs,
        })
    }

    fn pids(&self) -> Vec<u32> {
        let mut pids: Vec<u32> = self.children.procs.iter().map(|p| p.pid()).collect();
        pids.push(std::process::id());
        pids
    }

    /// Send round `k` to every client; how many pings went out.
    async fn send(&self, k: u64, payload: &mut [u8]) -> u64 {
        self.round.this_round.store(0, Ordering::Release);
        self.round.seq.store(k, Ordering::Release);
        payload[..8].copy_from_slice(&k.to_le_bytes());
        let mut sent = 0;
        for (i, p) in self.pubs.iter().enumerate() {
            let ping = match &self.frames {
                Some(frames) => crate::bench_work::ping(k, &frames[i]),
                None => payload.to_vec(),
            };
            if p.put(ping).wait().is_ok() {
                sent += 1;
            }
        }
        sent
    }

    /// Round `k` to every client and all `want` answers back within `bound`.
    async fn round_trip(&self, k: u64, payload: &mut [u8], want: u64, bound: Duration) -> bool {
        let notified = self.round.complete.notified();
        tokio::pin!(notified);
        // Registered before the pings go out, so a round completed while sending counts.
        notified.as_mut().enable();
        self.send(k, payload).await;
        self.round.this_round.load(Ordering::Acquire) >= want
            || tokio::time::timeout(bound, notified).await.is_ok()
    }

    async fn stop(mut self) {
        self.round.seq.store(u64::MAX, Ordering::Release);
        self.children.stop_all(Duration::from_secs(3)).await;
        let _ = self.session.close().await;
    }
}

/// CPU ticks of a set of processes.
fn cpu_ticks(pids: &[u32]) -> u64 {
    pids.iter()
        .filter_map(|&p| proc_usage(p))
        .map(|u| u.0)
        .sum()
}

/// Echo series for one size: 20 Hz for `seconds`, on time = the answer to ping k came
/// before ping k+1 went out.
async fn echo_size(args: &BenchArgs, n: u32, sizes: (usize, usize)) -> anyhow::Result<ScaleRow> {
    let logs = args.out.join(format!("echo-{n}"));
    let hub = EchoHub::start(
        n,
        sizes.1,
        &logs,
        &format!("echo{n}"),
        false,
        Floor::Bare,
        None,
    )
    .await?;
    let pids = hub.pids();
    let cpu0 = cpu_ticks(&pids);
    let t0 = Instant::now();
    let mut interval = tokio::time::interval(Duration::from_millis(50));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let ticks = (args.seconds * 20.0).round() as u64;
    let mut sent = 0u64;
    let mut payload = vec![0u8; sizes.0.max(8)];
    let mut mem = Vec::new();
    for k in 1..=ticks {
        interval.tick().await;
        if k == ticks / 2 {
            mem = hub.pids().iter().filter_map(|&p| memory(p)).collect();
        }
        sent += hub.send(k, &mut payload).await;
    }
    // Answers to the last ping get their 50 ms too.
    tokio::time::sleep(Duration::from_millis(50)).await;
    let answered = hub.round.on_time.load(Ordering::Relaxed);
    let wall = t0.elapsed();
    let cpu1 = cpu_ticks(&pids);
    let connected = hub.connected;
    hub.stop().await;
    let hub_mem = mem.pop().unwrap_or_default();
    Ok(ScaleRow {
        part: "echo".into(),
        clients: n,
        connected,
        frames_sent: sent,
        answered_on_time: answered,
        on_time_pct: pct(answered, sent),
        cpu_pct: cpu_pct(cpu1.saturating_sub(cpu0), wall),
        client: MemoryMb::mean(&mem),
        hub: MemoryMb::mean(&[hub_mem]),
    })
}

/// A timed round of the bare bus's lockstep that takes longer ends the series.
const ROUND_BOUND: Duration = Duration::from_secs(5);
/// The untimed first round is sent again this often until every client answers one.
const WARM_EVERY: Duration = Duration::from_secs(2);
/// Sequence number of the first warm-up round (counting down; the timed rounds count up
/// from 1, and a stopped hub counts nothing at `u64::MAX`).
const WARM_SEQ: u64 = u64::MAX - 1;

/// The bare bus in lockstep: a round = one ping to every client and every answer back.
async fn echo_lockstep_size(
    args: &BenchArgs,
    n: u32,
    sizes: (usize, usize),
    floor: Floor,
    wire: &Wire,
) -> anyhow::Result<LockstepRow> {
    let logs = args.out.join(format!("{}-{n}", floor.part()));
    let run = format!("{}{n}", floor.part().replace('-', ""));
    let hub = EchoHub::start(n, sizes.1, &logs, &run, true, floor, Some(wire)).await?;
    let want = u64::from(hub.connected);
    hub.round.want.store(want, Ordering::Release);
    let mut payload = vec![0u8; sizes.0.max(8)];
    // The first round is not timed and has a minute: a thousand sessions that just
    // declared their tokens are still settling at the hub, as a run's robots are in its
    // join, and a client whose link zenoh closed and opened again missed its ping. So it
    // is sent again, as a new round, every WARM_EVERY until one is answered by all.
    let mut warm = false;
    let warm_until = Instant::now() + Duration::from_secs(60);
    for attempt in 0.. {
        let seq = WARM_SEQ - attempt;
        if hub.round_trip(seq, &mut payload, want, WARM_EVERY).await {
            warm = true;
            break;
        }
        if Instant::now() >= warm_until {
            break;
        }
    }
    let t0 = Instant::now();
    let mut rounds = 0;
    if warm {
        for k in 1..=args.lockstep_ticks {
            if !hub.round_trip(k, &mut payload, want, ROUND_BOUND).await {
                break;
            }
            rounds += 1;
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    // How far the round that stopped the series got, for its error.
    let answered = hub.round.this_round.load(Ordering::Acquire);
    let answering = hub.connected;
    hub.stop().await;
    if !warm {
        bail!(
            "no untimed first round was answered by every client within 60 s (the last by \
             {answered} of {want})"
        );
    }
    if rounds < args.lockstep_ticks {
        bail!(
            "round {} was answered by {answered} of {want} clients within {ROUND_BOUND:?}",
            rounds + 1
        );
    }
    Ok(LockstepRow {
        part: floor.part().into(),
        clients: n,
        answering,
        ticks: rounds,
        wall_s: wall,
        ticks_per_second: rounds as f64 / wall.max(1e-9),
        tick_time: None,
    })
}

fn pct(part: u64, whole: u64) -> f64 {
    if whole > 0 {
        100.0 * part as f64 / whole as f64
    } else {
        0.0
    }
}

/// The bench scenario for `n` robots: a gas in an open arena, R_c = 2.4 m, spacing 1.2 m
/// (8–12 neighbours at the start, fewer as it spreads).
pub(crate) fn bench_scenario(
    dir: &Path,
    n: u32,
    clock: &str,
    duration: f64,
) -> anyhow::Result<PathBuf> {
    let side = bench_side(n);
    let text = format!(
        "name = \"bench-{clock}-{n}\"\nduration = {duration}\ndt = 0.05\nseed = 1\n\
         clock = \"{clock}\"\nmetrics_every = 1.0\nlockstep_timeout_ms = 30000\n\
         join_timeout_s = 300.0\n\n[world]\nbounds = [0.0, 0.0, {side}, {side}]\n\n\
         [robots]\ncount = {n}\nplacement = {{ kind = \"block\", center = [{c}, {c}], spacing = 1.2 }}\n\n\
         [fluid]\ncommunication_radius = 2.4\ndeployment_radius = 1.6\ngas_constant = 0.5\n",
        c = side / 2.0,
        // A scenario file holds at most MAX_ROBOTS; the in-process bench places more
        // bodies itself (bench_inprocess::populate) in the same block.
        n = n.min(fluidswarm_scenario::MAX_ROBOTS)
    );
    std::fs::create_dir_all(dir)?;
    let path = dir.join(format!("bench-{clock}-{n}.toml"));
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Side of the bench world for `n` robots [m]: their 1.2 m block and 5 m around it.
pub(crate) fn bench_side(n: u32) -> f64 {
    ((n as f64).sqrt().ceil() * 1.2 + 10.0).max(20.0)
}

/// Ticks the probe runs before measuring: the first frames carry no neighbours (nothing
/// was broadcast yet).
const PROBE_TICKS: u64 = 3;

/// What the probe of the bench scenario found (`wire_sizes`).
#[derive(Debug)]
pub struct Wire {
    /// Mean encoded size of a frame once the radio carries every neighbour's broadcast,
    /// and of a robot's answer to it.
    pub frame_bytes: usize,
    pub answer_bytes: usize,
    /// Each robot's encoded frame of that tick, by id: the work floor's pings.
    pub frames: Vec<Vec<u8>>,
    /// The scenario file the probe ran.
    pub scenario: PathBuf,
}

/// Run the bench scenario of `n` robots in process until every robot has heard its
/// neighbours, and measure its frames and answers.
pub fn wire_sizes(dir: &Path, n: u32) -> anyhow::Result<Wire> {
    let path = bench_scenario(dir, n, "lockstep", 1.0)?;
    let scenario = crate::check(&path, &[])?;
    let mut sim = Sim::new(&scenario).map_err(|e| anyhow!("{e}"))?;
    for (id, spawn) in scenario.spawn_positions().into_iter().enumerate() {
        sim.add_robot(id as u32, spawn)
            .map_err(|e| anyhow!("{e}"))?;
    }
    let mut brains = BTreeMap::new();
    for id in sim.robot_ids() {
        let brain = Brain::new(id, scenario.robot_params(id), scenario.guidance())
            .map_err(|e| anyhow!("{e}"))?
            .with_body(scenario.body_of(id));
        brains.insert(id, brain);
    }
    let (mut frame_bytes, mut answer_bytes, mut count) = (0, 0, 0);
    let mut encoded = vec![Vec::new(); n as usize];
    for tick in 0..=PROBE_TICKS {
        let frames = sim.frames();
        if frames.is_empty() {
            bail!("the bench scenario has no robots");
        }
        let mut outputs = Vec::new();
        for f in &frames {
            let Some(brain) = brains.get_mut(&f.id) else {
                continue;
            };
            let out = brain
                .on_frame(f)
                .ok_or_else(|| anyhow!("robot {} did not answer frame {}", f.id, f.tick))?;
            if tick == PROBE_TICKS {
                if let Some(e) = encoded.get_mut(f.id as usize) {
                    *e = encode(f);
                }
                frame_bytes += encode(f).len();
                answer_bytes += encode(&out).len();
                count += 1;
            }
            outputs.push(out);
        }
        sim.apply(&outputs);
    }
    Ok(Wire {
        frame_bytes: frame_bytes / count.max(1),
        answer_bytes: answer_bytes / count.max(1),
        frames: encoded,
        scenario: path,
    })
}

/// Every process below `root` (children, grandchildren, …), from /proc.
fn descendants(root: u32) -> Vec<u32> {
    let mut parent: BTreeMap<u32, u32> = BTreeMap::new();
    if let Ok(dir) = std::fs::read_dir("/proc") {
        for e in dir.flatten() {
            let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
                continue;
            };
            if let Some(ppid) = fluidswarm_procs::parent_pid(pid) {
                parent.insert(pid, ppid);
            }
        }
    }
    let mut out = Vec::new();
    let mut frontier = vec![root];
    while let Some(p) = frontier.pop() {
        for (&c, _) in parent.iter().filter(|(_, &pp)| pp == p) {
            out.push(c);
            frontier.push(c);
        }
    }
    out
}

fn comm(pid: u32) -> String {
    std::fs::read_to_string(format!("/proc/{pid}/comm"))
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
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

/// A whole `swarm-launch run` of a bench scenario, as an operator starts it.
pub(crate) struct SwarmRun {
    children: Children,
    pub(crate) dir: PathBuf,
}

impl SwarmRun {
    fn start(args: &BenchArgs, scenario: &Path, tag: &str) -> anyhow::Result<SwarmRun> {
        Self::start_with(args, scenario, tag, &[])
    }

    /// [`SwarmRun::start`] with more `swarm-launch run` flags.
    pub(crate) fn start_with(
        args: &BenchArgs,
        scenario: &Path,
        tag: &str,
        extra: &[String],
    ) -> anyhow::Result<SwarmRun> {
        let me = std::env::current_exe()?;
        let dir = args.out.join(tag);
        if dir.exists() {
            std::fs::remove_dir_all(&dir).with_context(|| format!("clearing {}", dir.display()))?;
        }
        let mut a = vec![
            "run".to_string(),
            scenario.display().to_string(),
            "--out".into(),
            dir.display().to_string(),
            "--listen".into(),
            format!("tcp/127.0.0.1:{}", free_port()?),
            "--quiet".into(),
            "--no-report".into(),
        ];
        if let Some(b) = &args.bin_dir {
            a.extend(["--bin-dir".to_string(), b.display().to_string()]);
        }
        a.extend_from_slice(extra);
        let mut children = Children::default();
        std::fs::create_dir_all(&args.out)?;
        children.push(spawn(
            &format!("swarm-launch {tag}"),
            &me,
            &a,
            &args.out.join(format!("{tag}.log")),
        )?);
        Ok(SwarmRun { children, dir })
    }

    pub(crate) fn exited(&mut self) -> bool {
        self.children.procs[0].poll().is_some()
    }

    /// Wait until sim time `t` is recorded; false if the run ended first or `limit` passed.
    async fn reach(&mut self, t: f64, limit: Duration) -> bool {
        let deadline = Instant::now() + limit;
        while sim_time(&self.dir) < t {
            if self.exited() || Instant::now() > deadline {
                return false;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        true
    }

    /// The run's summary once the launcher exits (at most `limit`).
    pub(crate) async fn finish(mut self, limit: Duration) -> anyhow::Result<Summary> {
        if !self.children.wait_one(0, limit).await {
            self.children.stop_all(Duration::from_secs(5)).await;
            bail!(
                "the run in {} did not finish in {limit:?}",
                self.dir.display()
            );
        }
        read_summary(&self.dir)
    }
}

async fn realtime_size(args: &BenchArgs, n: u32) -> anyhow::Result<ScaleRow> {
    let duration = args.seconds;
    let scenario = bench_scenario(&args.out, n, "realtime", duration)?;
    let tag = format!("realtime-{n}");
    let mut run = SwarmRun::start(args, &scenario, &tag)?;
    if !run.reach(0.5, Duration::from_secs(400)).await {
        bail!(
            "realtime run with {n} robots never got going (see {})",
            run.dir.display()
        );
    }
    // CPU over the steady part, memory half-way.
    let launcher = run.children.procs[0].pid();
    let mut pids = descendants(launcher);
    pids.push(launcher);
    let cpu0 = cpu_ticks(&pids);
    let t0 = Instant::now();
    run.reach(duration / 2.0, Duration::from_secs(60)).await;
    let mut nodes = Vec::new();
    let mut world = Memory::default();
    for &p in &pids {
        match (comm(p).as_str(), memory(p)) {
            ("robot-node", Some(m)) => nodes.push(m),
            ("world-sim", Some(m)) => world = m,
            _ => {}
        }
    }
    run.reach(duration - 0.5, Duration::from_secs(60)).await;
    let wall = t0.elapsed();
    let cpu1 = cpu_ticks(&pids);
    let s = run.finish(Duration::from_secs(120)).await?;
    Ok(ScaleRow {
        part: "realtime".into(),
        clients: n,
        connected: s.robots_start,
        frames_sent: s.frames_sent,
        answered_on_time: s.answers_on_time,
        on_time_pct: pct(s.answers_on_time, s.frames_sent),
        cpu_pct: cpu_pct(cpu1.saturating_sub(cpu0), wall),
        client: MemoryMb::mean(&nodes),
        hub: MemoryMb::mean(&[world]),
    })
}

/// The robots in lockstep; `part` "lockstep-b" with `--compare-bin-dir`'s binaries.
async fn lockstep_size(args: &BenchArgs, n: u32, part: &str) -> anyhow::Result<LockstepRow> {
    let duration = args.lockstep_ticks as f64 * 0.05;
    let scenario = bench_scenario(&args.out, n, "lockstep", duration)?;
    let tag = format!("{part}-{n}");
    let b;
    let args = if part == "lockstep-b" {
        b = BenchArgs {
            bin_dir: args.compare_bin_dir.clone(),
            ..args.clone()
        };
        &b
    } else {
        args
    };
    let run = SwarmRun::start(args, &scenario, &tag)?;
    let s = run.finish(Duration::from_secs(1800)).await?;
    Ok(LockstepRow {
        part: part.into(),
        clients: n,
        answering: s.robots_end,
        ticks: s.ticks,
        wall_s: s.wall_time,
        ticks_per_second: s.ticks_per_second,
        tick_time: s.tick_time,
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

/// Run the benchmark and write `bench.json`; prints Markdown tables.
pub async fn run(args: BenchArgs, shutdown: Shutdown) -> anyhow::Result<BenchReport> {
    for part in &args.only {
        if !PARTS.contains(&part.as_str()) {
            bail!("--only {part}: the parts are {}", PARTS.join(", "));
        }
    }
    // The bus runs need these next to swarm-launch (or in --bin-dir): say so before
    // starting. The in-process part runs in this process.
    let bus_parts = PARTS.iter().filter(|p| **p != "in-process");
    if bus_parts
        .clone()
        .any(|p| args.only.is_empty() || args.only.iter().any(|o| o == p))
    {
        for bin in ["world-sim", "robot-node", "ccl-operator"] {
            crate::setup::find_binary(&args.bin_dir, bin)?;
            if args.compare_bin_dir.is_some() {
                crate::setup::find_binary(&args.compare_bin_dir, bin)?;
            }
        }
    }
    std::fs::create_dir_all(&args.out)?;
    let want = |part: &str| {
        (args.only.is_empty() && !ON_REQUEST.contains(&part)) || args.only.iter().any(|p| p == part)
    };
    // Interior robots of every block start with the same 8–12 neighbours.
    let probe = args
        .sizes
        .iter()
        .chain(&args.lockstep)
        .copied()
        .max()
        .unwrap_or(100);
    let wire = wire_sizes(&args.out.join("wire"), probe)?;
    let sizes = (wire.frame_bytes, wire.answer_bytes);
    let mut report = BenchReport {
        machine: machine(),
        frame_bytes: sizes.0,
        answer_bytes: sizes.1,
        ..Default::default()
    };
    eprintln!("frame {} bytes, answer {} bytes", sizes.0, sizes.1);
    if let Some(b) = args.ping_bytes {
        eprintln!("bare-bus pings of {b} bytes (--ping-bytes)");
        report.ping_bytes = Some(b as usize);
    }
    let sizes = (args.ping_bytes.map_or(sizes.0, |b| b as usize), sizes.1);
    let mut ended: BTreeSet<&str> = BTreeSet::new();
    for &n in &args.sizes {
        for part in ["echo", "realtime"] {
            if !want(part) || ended.contains(part) || shutdown.is_triggered() {
                continue;
            }
            let row = match part {
                "echo" => echo_size(&args, n, sizes).await,
                _ => realtime_size(&args, n).await,
            };
            match row {
                Ok(row) => {
                    eprintln!(
                        "{part:>13} {n:>4}: {:.2} % on time ({} connected), CPU {:.0} %, RSS {:.1} MB, private {:.1} MB",
                        row.on_time_pct, row.connected, row.cpu_pct, row.client.rss, row.client.private
                    );
                    // The series ends at the first size that no longer keeps up.
                    if row.on_time_pct < args.on_time_floor || row.connected < n {
                        ended.insert(part);
                    }
                    if part == "echo" {
                        report.echo.push(row);
                    } else {
                        report.realtime.push(row);
                    }
                }
                Err(e) => {
                    eprintln!("{part:>13} {n:>4}: failed: {e:#}");
                    ended.insert(part);
                }
            }
        }
    }
    // At each size back to back, so that the ratios share the machine's load.
    let lockstep_parts = [
        "echo-lockstep",
        "echo-lockstep-robot",
        "echo-lockstep-acl",
        "echo-lockstep-work",
        "lockstep",
        "lockstep-b",
    ];
    for &n in &args.lockstep {
        for part in lockstep_parts {
            let wanted = match part {
                "lockstep-b" => want("lockstep") && args.compare_bin_dir.is_some(),
                _ => want(part),
            };
            if !wanted || shutdown.is_triggered() {
                continue;
            }
            let row = match part {
                "echo-lockstep" => echo_lockstep_size(&args, n, sizes, Floor::Bare, &wire).await,
                "echo-lockstep-robot" => {
                    echo_lockstep_size(&args, n, sizes, Floor::Robot, &wire).await
                }
                "echo-lockstep-acl" => {
                    echo_lockstep_size(&args, n, sizes, Floor::Access, &wire).await
                }
                "echo-lockstep-work" => {
                    echo_lockstep_size(&args, n, sizes, Floor::Work, &wire).await
                }
                _ => lockstep_size(&args, n, part).await,
            };
            match row {
                Ok(row) => {
                    eprintln!("{part:>19} {n:>4}: {:.1} ticks/s", row.ticks_per_second);
                    match part {
                        "echo-lockstep" => report.echo_lockstep.push(row),
                        "echo-lockstep-robot" => report.echo_lockstep_robot.push(row),
                        "echo-lockstep-acl" => report.echo_lockstep_acl.push(row),
                        "echo-lockstep-work" => report.echo_lockstep_work.push(row),
                        "lockstep" => report.lockstep.push(row),
                        _ => report.lockstep_b.push(row),
                    }
                }
                Err(e) => eprintln!("{part:>19} {n:>4}: failed: {e:#}"),
            }
        }
    }
    if want("regions") {
        for &n in &args.lockstep {
            for k in crate::bench_regions::REGIONS {
                if shutdown.is_triggered() {
                    break;
                }
                match crate::bench_regions::regions_size(&args, n, k).await {
                    Ok(row) => {
                        eprintln!(
                            "{:>19} {n:>4}: {:.1} ticks/s, barrier {:.2} ms a tick",
                            format!("regions {k}"),
                            row.ticks_per_second,
                            row.barrier_ms
                        );
                        report.regions.push(row);
                    }
                    Err(e) => eprintln!("{:>19} {n:>4}: failed: {e:#}", format!("regions {k}")),
                }
            }
        }
    }
    if want("start") {
        for &n in &args.start {
            // Paced by the joins (the default window, below n), then every robot at once.
            for window in [crate::bench_start::paced_window(n), n.max(1)] {
                if shutdown.is_triggered() {
                    break;
                }
                let row = crate::bench_start::start_size(&args, n, window).await?;
                eprintln!(
                    "        start {n:>4}: window {window}, {} load threads: {} joined{}, {}",
                    row.load_threads,
                    row.joined,
                    row.join_s
                        .map_or(String::new(), |s| format!(" in {s:.1} s")),
                    row.result
                );
                report.start.push(row);
            }
        }
    }
    if want("in-process") && !shutdown.is_triggered() {
        in_process(&args, &mut report)?;
    }
    let path = args.out.join("bench.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", path.display()))?;
    println!("{}", markdown(&report, args.on_time_floor));
    if !report.regions.is_empty() {
        println!(
            "{}",
            crate::bench_regions::markdown(&report.regions, &report.echo_lockstep)
        );
    }
    Ok(report)
}

/// The in-process series: each size on one thread, then on every core, from the bench's
/// block and from the dense one; the border exchange at the largest size.
fn in_process(args: &BenchArgs, report: &mut BenchReport) -> anyhow::Result<()> {
    use crate::bench_inprocess::{in_process_size, PairCostRow, BENCH_SPACING, DENSE_SPACING};
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    let dir = args.out.join("in-process");
    let mut threads = vec![1];
    if cores > 1 {
        threads.push(cores);
    }
    let series = [
        (&args.in_process, BENCH_SPACING),
        (&args.in_process_dense, DENSE_SPACING),
    ];
    for (sizes, spacing) in series {
        for &n in sizes {
            let scenario = bench_scenario(&dir, n, "lockstep", 3600.0)?;
            for &t in &threads {
                let row = in_process_size(&scenario, n, spacing, args.in_process_ticks, t)?;
                eprintln!(
                    "   in-process {n:>6} ({spacing} m) on {t} thread(s): {:.1} ticks/s (frames {:.2}, brains {:.2}, apply {:.2}, statistics {:.2} ms a tick; {:.0} pairs: {:.0} / {:.0} / {:.0} ns each)",
                    row.ticks_per_second,
                    row.frames_ms,
                    row.brains_ms,
                    row.apply_ms,
                    row.metrics_ms,
                    row.pairs_per_tick,
                    row.frames_ns_per_pair,
                    row.brains_ns_per_pair,
                    row.apply_ns_per_pair
                );
                if spacing == BENCH_SPACING {
                    report.in_process.push(row);
                } else {
                    report.in_process_dense.push(row);
                }
            }
        }
    }
    for dense in &report.in_process_dense {
        let sparse = report
            .in_process
            .iter()
            .find(|s| (s.robots, s.threads) == (dense.robots, dense.threads));
        if let Some(c) = sparse.and_then(|s| PairCostRow::between(s, dense)) {
            eprintln!(
                "   a neighbour pair at {} robots on {} thread(s): frames {:.0}, brains {:.0}, apply {:.0} ns",
                c.robots, c.threads, c.frames_ns, c.brains_ns, c.apply_ns
            );
            report.pair_cost.push(c);
        }
    }
    if let Some(&n) = args.in_process.iter().max() {
        let scenario = bench_scenario(&dir, n, "lockstep", 3600.0)?;
        let b = crate::bench_inprocess::border_exchange(&scenario, n, 3)?;
        eprintln!(
            "  border {n}: {} bodies in a {:.2} m halo, {} bytes; select {:.0} µs, encode {:.0} µs, decode {:.0} µs",
            b.bodies, b.halo_m, b.bytes, b.select_us, b.encode_us, b.decode_us
        );
        report.border = Some(b);
    }
    Ok(())
}

/// The report as Markdown tables (docs/performance.md).
pub fn markdown(r: &BenchReport, floor: f64) -> String {
    let mut s = format!(
        "Machine: {}; frame {} bytes, answer {} bytes\n\n",
        r.machine, r.frame_bytes, r.answer_bytes
    );
    if let Some(p) = r.ping_bytes {
        s.push_str(&format!(
            "The bare bus's pings: {p} bytes (--ping-bytes).\n\n"
        ));
    }
    s.push_str("| part | processes | connected | on time | CPU (% of one core) | RSS / PSS / private per process | hub RSS |\n");
    s.push_str("| --- | ---: | ---: | ---: | ---: | ---: | ---: |\n");
    for row in r.echo.iter().chain(&r.realtime) {
        s.push_str(&format!(
            "| {} | {} | {} | {:.2} % | {:.0} | {:.1} / {:.1} / {:.1} MB | {:.1} MB |\n",
            row.part,
            row.clients,
            row.connected,
            row.on_time_pct,
            row.cpu_pct,
            row.client.rss,
            row.client.pss,
            row.client.private,
            row.hub.rss
        ));
    }
    let echo = BenchReport::ceiling(&r.echo, floor);
    let robots = BenchReport::ceiling(&r.realtime, floor);
    if let (Some(e), Some(rt)) = (echo, robots) {
        s.push_str(&format!(
            "\nReal-time ceiling at {floor} % on time: bare bus {e}, robots {rt} (ratio {:.2})\n",
            rt as f64 / e as f64
        ));
    }
    s.push_str("\n| lockstep processes | bare bus ticks/s | robots ticks/s | ratio | world work / publish / wait / CCL [ms per tick] |\n");
    s.push_str("| ---: | ---: | ---: | ---: | ---: |\n");
    let sizes: BTreeSet<u32> = r
        .lockstep
        .iter()
        .chain(&r.echo_lockstep)
        .map(|x| x.clients)
        .collect();
    for n in sizes {
        let bare = r.echo_lockstep.iter().find(|x| x.clients == n);
        let robots = r.lockstep.iter().find(|x| x.clients == n);
        let f = |x: Option<&LockstepRow>| {
            x.map_or("—".to_string(), |x| format!("{:.1}", x.ticks_per_second))
        };
        let ratio = match (bare, robots) {
            (Some(b), Some(x)) => format!("{:.2}", x.ticks_per_second / b.ticks_per_second),
            _ => "—".into(),
        };
        let breakdown = robots
            .and_then(|x| x.tick_time)
            .map_or("—".to_string(), |t| {
                format!(
                    "{:.2} / {:.2} / {:.2} / {:.2}",
                    t.frames_ms + t.apply_ms,
                    t.publish_ms,
                    t.wait_ms,
                    t.ccl_ms
                )
            });
        s.push_str(&format!(
            "| {n} | {} | {} | {ratio} | {breakdown} |\n",
            f(bare),
            f(robots)
        ));
    }
    let others = [
        &r.echo_lockstep_robot,
        &r.echo_lockstep_acl,
        &r.echo_lockstep_work,
        &r.lockstep_b,
    ];
    if others.iter().any(|rows| !rows.is_empty()) {
        s.push_str("\n| lockstep processes | bare bus | on a robot's keys | + access control | + a robot's work | robots | robots B (--compare-bin-dir) |\n");
        s.push_str("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n");
        let sizes: BTreeSet<u32> = others
            .iter()
            .flat_map(|rows| rows.iter())
            .chain(&r.lockstep)
            .chain(&r.echo_lockstep)
            .map(|x| x.clients)
            .collect();
        for n in sizes {
            let find = |rows: &[LockstepRow]| rows.iter().find(|x| x.clients == n).cloned();
            let floor = find(&r.echo_lockstep);
            // Ticks (rounds) a second, and the share of the bare bus's.
            let cell = |x: Option<LockstepRow>| match (x, &floor) {
                (Some(x), Some(f)) => format!(
                    "{:.1} ({:.2})",
                    x.ticks_per_second,
                    x.ticks_per_second / f.ticks_per_second
                ),
                (Some(x), None) => format!("{:.1}", x.ticks_per_second),
                (None, _) => "—".into(),
            };
            s.push_str(&format!(
                "| {n} | {} | {} | {} | {} | {} | {} |\n",
                cell(floor.clone()),
                cell(find(&r.echo_lockstep_robot)),
                cell(find(&r.echo_lockstep_acl)),
                cell(find(&r.echo_lockstep_work)),
                cell(find(&r.lockstep)),
                cell(find(&r.lockstep_b)),
            ));
        }
    }
    if !r.start.is_empty() {
        s.push_str("\n| start: robots | load threads | start window | joined | all joined after | robots at the first tick | result |\n");
        s.push_str("| ---: | ---: | ---: | ---: | ---: | ---: | --- |\n");
        for row in &r.start {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} |\n",
                row.robots,
                row.load_threads,
                row.window,
                row.joined,
                row.join_s.map_or("—".to_string(), |s| format!("{s:.1} s")),
                row.robots_start,
                row.result
            ));
        }
    }
    let rows: Vec<_> = r.in_process.iter().chain(&r.in_process_dense).collect();
    if !rows.is_empty() {
        s.push_str("\n| in-process robots | block | threads | ticks/s | ÷ one thread | frames / brains / apply / statistics [ms per tick] | pairs per tick | frames / brains / apply [ns per pair] |\n");
        s.push_str("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n");
        for row in &rows {
            let one = rows
                .iter()
                .find(|x| x.robots == row.robots && x.spacing_m == row.spacing_m && x.threads == 1)
                .map_or(f64::NAN, |x| x.ticks_per_second);
            s.push_str(&format!(
                "| {} | {} m | {} | {:.1} | {:.2} | {:.2} / {:.2} / {:.2} / {:.2} | {:.0} | {:.0} / {:.0} / {:.0} |\n",
                row.robots,
                row.spacing_m,
                row.threads,
                row.ticks_per_second,
                row.ticks_per_second / one,
                row.frames_ms,
                row.brains_ms,
                row.apply_ms,
                row.metrics_ms,
                row.pairs_per_tick,
                row.frames_ns_per_pair,
                row.brains_ns_per_pair,
                row.apply_ns_per_pair
            ));
        }
    }
    if !r.pair_cost.is_empty() {
        s.push_str("\n| a neighbour pair at robots | threads | pairs more (0.4 m block) | frames / brains / apply [ns per pair] |\n");
        s.push_str("| ---: | ---: | ---: | ---: |\n");
        for c in &r.pair_cost {
            s.push_str(&format!(
                "| {} | {} | {:.0} | {:.0} / {:.0} / {:.0} |\n",
                c.robots, c.threads, c.extra_pairs_per_tick, c.frames_ns, c.brains_ns, c.apply_ns
            ));
        }
    }
    if let Some(b) = &r.border {
        s.push_str(&format!(
            "\nRegion border at {} robots: {} bodies in a {:.2} m halo, {} bytes; select {:.0} µs, encode {:.0} µs, decode {:.0} µs\n",
            b.robots, b.bodies, b.halo_m, b.bytes, b.select_us, b.encode_us, b.decode_us
        ));
    }
    s
}
