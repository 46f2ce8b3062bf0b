//! world-sim keeps reading the bus while it waits for the CCL's lockstep round.
//!
//! zenoh hands a sample to a subscriber's queue on its receive thread and blocks there
//! while the queue is full. A world that waited for the round without draining its
//! queues let announcements fill them, and with both receive threads blocked the CCL's
//! answer could not get in: at 1000 robots, whose Hellos come at 4 Hz each until the
//! first frame, round 0 timed out and the run went on without the CCL.

use std::time::{Duration, Instant};

use fluidswarm_protocol::{decode, encode, CclDecision, CclRound, Keys, ParamSet};
use fluidswarm_tests::*;
use zenoh::Wait;

/// How long the CCL takes to answer; the flood runs all that time.
const ANSWER_AFTER: Duration = Duration::from_millis(1500);
/// Sessions flooding at once: more than zenoh's receive threads on the hub.
const FLOODERS: u32 = 4;

/// A stand-in CCL's answer at `tick`: nothing admitted, no next round, and the default
/// parameters at stamp (0, 0), the one the robots start on.
fn stand_in_decision(tick: u64) -> CclDecision {
    let mut set = ParamSet::new(0, Default::default(), Default::default());
    set.epoch = 0;
    CclDecision {
        version: fluidswarm_protocol::PROTOCOL_VERSION,
        tick,
        set,
        admit: Vec::new(),
        next_round: None,
    }
}

/// world-sim on `port` with `--ccl` and the corridor scenario with `sets`, until it listens.
fn start_world(procs: &mut Procs, dir: &std::path::Path, run: &str, port: u16, sets: &[&str]) {
    let mut args = vec![
        "--scenario".to_string(),
        corridor().display().to_string(),
        "--out".into(),
        dir.join("run").display().to_string(),
        "--run".into(),
        run.to_string(),
        "--listen".into(),
        format!("tcp/127.0.0.1:{port}"),
        "--ccl".into(),
    ];
    for s in sets {
        args.extend(["--set".to_string(), s.to_string()]);
    }
    procs.spawn(
        "world-sim",
        &bin("world-sim"),
        &args,
        &dir.join("world-sim.log"),
    );
    procs.await_listening("world-sim", port, &dir.join("world-sim.log"));
}

/// Robots 0..n of the corridor scenario with `sets`, connecting to `endpoint`.
fn start_robots(
    procs: &mut Procs,
    dir: &std::path::Path,
    run: &str,
    endpoint: &str,
    n: u32,
    sets: &[&str],
) {
    for id in 0..n {
        let mut args = vec![
            "--id".to_string(),
            id.to_string(),
            "--scenario".into(),
            corridor().display().to_string(),
            "--run".into(),
            run.to_string(),
            "--connect".into(),
            endpoint.to_string(),
        ];
        for s in sets {
            args.extend(["--set".to_string(), s.to_string()]);
        }
        procs.spawn(
            &format!("robot-{id}"),
            &bin("robot-node"),
            &args,
            &dir.join(format!("robot-{id}.log")),
        );
    }
}

#[test]
fn a_flood_while_the_world_waits_for_the_round_does_not_hold_back_the_ccls_answer() {
    let _serial = serial();
    let dir = scratch("ccl_round_flood");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run = "ccl_round_flood".to_string();
    let keys = Keys::new(&run).expect("run name");
    let sets = [
        "robots.count=3",
        "duration=0.5",
        "lockstep_timeout_ms=4000",
        "join_timeout_s=20",
    ];
    let mut procs = Procs::default();
    start_world(&mut procs, &dir, &run, port, &sets);

    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let flooded = runtime.block_on(async {
        // A CCL that takes its time: every round is answered after ANSWER_AFTER, with
        // the set the robots already run, while other sessions flood the world.
        let ccl = zenoh::open(client_config(&endpoint))
            .await
            .expect("ccl session");
        let rounds_q = ccl
            .declare_queryable(keys.ccl_round())
            .await
            .expect("round queryable");
        let _token = ccl
            .liveliness()
            .declare_token(keys.ccl_alive())
            .await
            .expect("ccl token");
        // Held until the run is over: a CCL that goes away is a reason of its own.
        let ended = ccl.declare_subscriber(keys.world_end()).await.expect("end");
        let mut flooders = Vec::new();
        for _ in 0..FLOODERS {
            flooders.push(
                zenoh::open(client_config(&endpoint))
                    .await
                    .expect("flood session"),
            );
        }
        start_robots(&mut procs, &dir, &run, &endpoint, 3, &sets);
        // A run of 10 ticks has one round, at tick 0 (the next would be due at 20).
        let query = tokio::time::timeout(Duration::from_secs(60), rounds_q.recv_async())
            .await
            .expect("the world never asked for round 0")
            .expect("round queryable");
        let round: CclRound = decode(
            &query
                .payload()
                .expect("a round carries the world")
                .to_bytes(),
        )
        .expect("a valid round");
        let stop = Instant::now() + ANSWER_AFTER;
        let mut floods = Vec::new();
        for (i, s) in flooders.iter().enumerate() {
            let (s, key) = (s.clone(), keys.robot_hello(100 + i as u32));
            floods.push(tokio::task::spawn_blocking(move || {
                let mut n = 0u64;
                while Instant::now() < stop {
                    // Garbage: the world refuses it, but only after taking it off its
                    // queue.
                    let _ = s.put(&key, vec![0xAB; 64]).wait();
                    n += 1;
                }
                n
            }));
        }
        let mut flooded = 0;
        for f in floods {
            flooded += f.await.expect("flood task");
        }
        let decision = stand_in_decision(round.state.tick);
        query
            .reply(keys.ccl_round(), encode(&decision))
            .await
            .expect("answering the round");
        drop(query);
        for s in flooders {
            let _ = s.close().await;
        }
        let _ = tokio::time::timeout(Duration::from_secs(60), ended.recv_async()).await;
        let _ = ccl.close().await;
        flooded
    });
    drop(runtime);

    let status = procs.wait("world-sim", Duration::from_secs(60));
    let log = std::fs::read_to_string(dir.join("world-sim.log")).unwrap_or_default();
    assert!(
        status.is_some_and(|s| s.success()),
        "world-sim: {status:?}\n{}",
        tail(&log, 40)
    );
    assert!(
        flooded > 10_000,
        "the flood was too small to fill a queue: {flooded} messages"
    );
    let summary = summary(&dir.join("run"));
    assert_eq!(
        summary["reproducible"],
        true,
        "the round's answer was held back: {}\n{}",
        summary["irreproducible"],
        tail(&log, 40)
    );
    assert_eq!(summary["robots_end"], 3, "{summary}");
    assert!(
        summary["rejected"]
            .as_object()
            .is_some_and(|m| m.keys().any(|k| k.starts_with("hello"))),
        "the flood never reached the world: {summary}"
    );
    assert!(
        !log.contains("missed the round"),
        "world-sim: {}",
        tail(&log, 40)
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    while !procs.running().is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(procs.running().is_empty(), "{:?}", procs.running());
}

/// A CCL that lets round 0 pass unanswered is asked again at the next round of the
/// schedule (tick 20, `MAX_ROUND_GAP_TICKS` on), not never again; the summary names the
/// miss. Before, world-sim asked a CCL that missed a round never again in the run.
#[test]
fn a_ccl_that_missed_a_round_is_asked_again_at_the_next_round() {
    let _serial = serial();
    let dir = scratch("ccl_round_missed");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run = "ccl_round_missed".to_string();
    let keys = Keys::new(&run).expect("run name");
    // 40 ticks of 50 ms: rounds due at 0 and, after a miss there, at 20.
    let sets = [
        "robots.count=2",
        "duration=2",
        "lockstep_timeout_ms=1000",
        "join_timeout_s=20",
    ];
    let mut procs = Procs::default();
    start_world(&mut procs, &dir, &run, port, &sets);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let asked = runtime.block_on(async {
        let ccl = zenoh::open(client_config(&endpoint))
            .await
            .expect("ccl session");
        let rounds_q = ccl
            .declare_queryable(keys.ccl_round())
            .await
            .expect("round queryable");
        let _token = ccl
            .liveliness()
            .declare_token(keys.ccl_alive())
            .await
            .expect("ccl token");
        let ended = ccl.declare_subscriber(keys.world_end()).await.expect("end");
        start_robots(&mut procs, &dir, &run, &endpoint, 2, &sets);
        let mut asked = Vec::new();
        let decode_round = |q: &zenoh::query::Query| -> CclRound {
            decode(&q.payload().expect("a round carries the world").to_bytes())
                .expect("a valid round")
        };
        // Round 0: held past the world's deadline, then dropped unanswered.
        let first = tokio::time::timeout(Duration::from_secs(60), rounds_q.recv_async())
            .await
            .expect("the world never asked for round 0")
            .expect("round queryable");
        asked.push(decode_round(&first).state.tick);
        tokio::time::sleep(Duration::from_millis(1500)).await;
        drop(first);
        // The next round: answered.
        let second = tokio::time::timeout(Duration::from_secs(30), rounds_q.recv_async())
            .await
            .expect("the world never asked again after the miss")
            .expect("round queryable");
        let round = decode_round(&second);
        asked.push(round.state.tick);
        let decision = stand_in_decision(round.state.tick);
        second
            .reply(keys.ccl_round(), encode(&decision))
            .await
            .expect("answering the round");
        drop(second);
        let _ = tokio::time::timeout(Duration::from_secs(60), ended.recv_async()).await;
        let _ = ccl.close().await;
        asked
    });
    drop(runtime);

    let status = procs.wait("world-sim", Duration::from_secs(60));
    let log = std::fs::read_to_string(dir.join("world-sim.log")).unwrap_or_default();
    assert!(
        status.is_some_and(|s| s.success()),
        "world-sim: {status:?}\n{}",
        tail(&log, 40)
    );
    assert_eq!(asked, [0, 20], "the rounds world-sim asked for");
    let summary = summary(&dir.join("run"));
    assert_eq!(
        summary["ccl_missed_rounds"],
        serde_json::json!([0]),
        "{summary}"
    );
    assert_eq!(summary["reproducible"], false, "{summary}");
    assert!(
        log.contains("the CCL missed the round of tick 0"),
        "{}",
        tail(&log, 40)
    );
    assert_eq!(summary["robots_end"], 2, "{summary}");
    let deadline = Instant::now() + Duration::from_secs(10);
    while !procs.running().is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(procs.running().is_empty(), "{:?}", procs.running());
}
