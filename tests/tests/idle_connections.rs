//! A flood of idle connections does not lock valid sessions out of the hub.
//!
//! A real-time Sim 1.1 run (adaptive deployment: the CCL injects robot processes as the
//! entrance clears) with per-run credentials. A thread opens 1000 TCP connections to the
//! hub that never send a byte, and opens each one again as soon as the hub closes it.
//! While the flood holds them, a console session must open and be answered, and robots
//! the CCL injects must join the world. With zenoh's default of 100 handshakes in
//! progress, 150 such connections were enough to refuse every valid session
//! (docs/reliability.md, threat model).

use std::io::Read;
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use fluidswarm_protocol::Keys;
use fluidswarm_tests::{bin, free_port, launch_args, scratch, serial, tail, workspace, Procs};
use zenoh::Wait;

const FLOOD: usize = 1000;

/// Connections held open by the flood, and how many it has opened in all.
#[derive(Default)]
struct Flood {
    open: AtomicUsize,
    opened: AtomicUsize,
    stop: AtomicBool,
}

/// Keep `FLOOD` idle connections to `addr` open: poll each without blocking, and open
/// again any the hub has closed.
fn flood(addr: SocketAddr, state: Arc<Flood>) {
    let connect = || {
        let s = TcpStream::connect_timeout(&addr, Duration::from_secs(2)).ok()?;
        s.set_nonblocking(true).ok()?;
        Some(s)
    };
    let mut conns: Vec<Option<TcpStream>> = (0..FLOOD).map(|_| None).collect();
    let mut buf = [0u8; 256];
    while !state.stop.load(Ordering::Relaxed) {
        let mut open = 0;
        for slot in conns.iter_mut() {
            let alive = match slot {
                Some(s) => match s.read(&mut buf) {
                    Ok(0) => false,
                    Ok(_) => true,
                    Err(e) => e.kind() == std::io::ErrorKind::WouldBlock,
                },
                None => false,
            };
            if !alive {
                *slot = connect();
                if slot.is_some() {
                    state.opened.fetch_add(1, Ordering::Relaxed);
                }
            }
            open += usize::from(slot.is_some());
        }
        state.open.store(open, Ordering::Relaxed);
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The robots in the world at the last whole row of metrics.csv (world-sim may be
/// writing the next one).
fn last_robots(metrics: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(metrics).ok()?;
    let header: Vec<&str> = text.lines().next()?.split(',').collect();
    let col = header.iter().position(|h| *h == "robots")?;
    text.lines()
        .skip(1)
        .filter(|l| l.split(',').count() == header.len())
        .filter_map(|l| l.split(',').nth(col)?.parse().ok())
        .last()
}

#[test]
fn a_thousand_idle_connections_lock_out_neither_a_console_nor_joining_robots() {
    let _serial = serial();
    let dir = scratch("idle-connections");
    let out = dir.join("run");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run = format!("idle{}", std::process::id());
    let scenario = workspace().join("launch/scenarios/sim1.1-deployment.toml");
    let sets = ["clock=realtime", "duration=40", "ccl.deployment.budget=100"];
    let args = launch_args(
        &scenario,
        &out,
        &["--no-report", "--listen", &endpoint, "--run", &run],
        &sets,
    );
    let mut procs = Procs::default();
    let launch_log = dir.join("launch.log");
    procs.spawn("swarm-launch", &bin("swarm-launch"), &args, &launch_log);
    let metrics = out.join("metrics.csv");
    let console = out.join("access/console.json5");
    // The flood starts as soon as the hub listens, while the CCL is still injecting.
    let deadline = Instant::now() + Duration::from_secs(60);
    while !fluidswarm_tests::listening(port) {
        assert!(
            Instant::now() < deadline,
            "the hub never listened:\n{}",
            tail(
                &std::fs::read_to_string(&launch_log).unwrap_or_default(),
                30
            )
        );
        std::thread::sleep(Duration::from_millis(50));
    }

    let state = Arc::new(Flood::default());
    let addr: SocketAddr = format!("127.0.0.1:{port}").parse().expect("address");
    let flooder = {
        let state = Arc::clone(&state);
        std::thread::spawn(move || flood(addr, state))
    };
    let deadline = Instant::now() + Duration::from_secs(20);
    while state.open.load(Ordering::Relaxed) < FLOOD {
        assert!(
            Instant::now() < deadline,
            "the flood never held {FLOOD} connections: {}",
            state.open.load(Ordering::Relaxed)
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let flood_start = Instant::now();
    // Until the run is under way.
    let deadline = Instant::now() + Duration::from_secs(60);
    while !console.is_file() || last_robots(&metrics).is_none() {
        assert!(
            Instant::now() < deadline,
            "the run never got under way during the flood:\n{}",
            tail(
                &std::fs::read_to_string(&launch_log).unwrap_or_default(),
                30
            )
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let before = last_robots(&metrics).expect("a metrics row");

    // A console opens a session and is answered while the flood holds every connection.
    let config = zenoh::Config::from_file(&console).expect("console config");
    let session = zenoh::open(config)
        .wait()
        .expect("the console's session opens during the flood");
    let keys = Keys::new(&run).expect("run name");
    let reply = session
        .get(keys.ccl_command())
        .payload(r#"{"cmd":"status"}"#)
        .timeout(Duration::from_secs(5))
        .wait()
        .expect("query")
        .recv()
        .expect("the CCL answers the console during the flood");
    let status: serde_json::Value =
        serde_json::from_slice(&reply.result().expect("an answer").payload().to_bytes())
            .expect("JSON");
    assert!(status["epoch"].is_u64(), "a status answer: {status}");
    let during_console = state.open.load(Ordering::Relaxed);

    // Robots the CCL injects join the world during the flood.
    let deadline = Instant::now() + Duration::from_secs(30);
    let joined = loop {
        let now = last_robots(&metrics).expect("a metrics row");
        if now >= before + 3.0 {
            break now;
        }
        assert!(
            Instant::now() < deadline,
            "no robot joined during the flood: {before} then {now}\n{}",
            tail(
                &std::fs::read_to_string(&launch_log).unwrap_or_default(),
                30
            )
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    let during_join = state.open.load(Ordering::Relaxed);
    // The hub closes idle connections at its handshake limit, and the flood opens them
    // again: the slots are freed, not only many.
    let limit =
        Duration::from_millis(fluidswarm_protocol::HANDSHAKE_TIMEOUT_MS) + Duration::from_secs(10);
    while state.opened.load(Ordering::Relaxed) <= FLOOD {
        assert!(
            flood_start.elapsed() < limit,
            "the hub never closed an idle connection within {limit:?} of the flood"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let opened = state.opened.load(Ordering::Relaxed);
    state.stop.store(true, Ordering::Relaxed);
    flooder.join().expect("the flood thread");
    drop(session);

    // The flood was whole while both joined, and the hub closed idle connections (the
    // flood had to open some again).
    assert!(
        during_console >= FLOOD * 9 / 10 && during_join >= FLOOD * 9 / 10,
        "the flood had thinned: {during_console} and {during_join} of {FLOOD} open"
    );
    let status = procs.wait("swarm-launch", Duration::from_secs(120));
    assert!(
        status.is_some_and(|s| s.success()),
        "the run failed: {status:?}\n{}",
        tail(
            &std::fs::read_to_string(&launch_log).unwrap_or_default(),
            40
        )
    );
    eprintln!(
        "robots {before} -> {joined} during the flood; {opened} idle connections opened in all"
    );
    std::fs::remove_dir_all(&dir).ok();
}
