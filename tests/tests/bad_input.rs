//! Garbage on every key the system subscribes to, while a lockstep swarm runs: random
//! bytes, empty, truncated and oversized frames, a wrong protocol version, NaN fields,
//! unknown and mismatched ids, bogus liveliness tokens. No process may panic or stop,
//! every bad message is counted, and — since none of it is valid — the run is still
//! exactly the in-process oracle's.

use std::time::{Duration, Instant};

use fluidswarm_fdl::{FlowVars, FluidParams, Guidance};
use fluidswarm_protocol::{
    encode, Broadcast, Hello, Keys, ParamSet, RobotOutput, SensorFrame, PROTOCOL_VERSION,
};
use fluidswarm_tests::{
    client_config, corridor, finish, run_oracle, scratch, serial, start_swarm, summary,
};
use rand::{Rng, SeedableRng};

fn broadcast() -> Broadcast {
    Broadcast {
        flow: FlowVars::default(),
        velocity: [0.0, 0.0],
        mass: 1.0,
        viscosity: 0.0,
        smoothing_length: 0.8,
        comm_radius: 2.0,
        param_version: 0,
        param_epoch: 0,
    }
}

fn frame(id: u32) -> SensorFrame {
    SensorFrame {
        version: PROTOCOL_VERSION,
        id,
        tick: 0,
        time: 0.0,
        position: [1.0, 1.0],
        z: 0.0,
        velocity: [0.0, 0.0],
        obstacles: Vec::new(),
        neighbors: Vec::new(),
        params: None,
        drive: None,
    }
}

/// Every kind of bad payload for a key whose valid message encodes to `valid`, plus the
/// message-specific ones in `specific`.
fn payloads(rng: &mut impl Rng, valid: &[u8], specific: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
    let mut out = vec![
        Vec::new(),
        valid[..valid.len() / 2].to_vec(),
        valid[..1].to_vec(),
        vec![0u8; 300 * 1024],
        [valid, &[0xff, 0xff, 0xff]].concat(),
    ];
    for _ in 0..4 {
        let n = rng.random_range(1..200);
        out.push((0..n).map(|_| rng.random()).collect());
    }
    out.extend(specific);
    out
}

#[test]
fn garbage_on_every_key_is_counted_and_changes_nothing() {
    let _serial = serial();
    let dir = scratch("garbage");
    let sets = ["duration=10", "radio.noise_std=0.02"];
    let (mut procs, run, endpoint) = start_swarm(&corridor(), &dir, 20, &sets);
    let keys = Keys::new(&run).expect("run name");

    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let sent = runtime.block_on(async {
        let config = client_config(&endpoint);
        let session = zenoh::open(config).await.expect("test session");
        // Liveliness tokens the world must not take for robots.
        let _tokens = [
            session
                .liveliness()
                .declare_token(format!("{}/robot/not-a-number/alive", keys.prefix()))
                .await
                .expect("token"),
            session
                .liveliness()
                .declare_token(keys.robot_alive(4_000_000_000))
                .await
                .expect("token"),
        ];

        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let mut nan_frame = frame(5);
        nan_frame.position = [f64::NAN, 1.0];
        let mut old_frame = frame(5);
        old_frame.version = PROTOCOL_VERSION + 98;
        let mut nan_out = RobotOutput::new(5, 0, [f64::INFINITY, 0.0], broadcast());
        nan_out.broadcast.mass = f64::NAN;
        let mut old_out = RobotOutput::new(5, 0, [0.0, 0.0], broadcast());
        old_out.version = 0;
        let mut nan_params = ParamSet::new(1_000, FluidParams::default(), Guidance::None);
        nan_params.global.gas_constant = f64::NAN;
        let mut bad_rd = ParamSet::new(1_001, FluidParams::default(), Guidance::None);
        bad_rd.global.deployment_radius = 99.0;
        let mut old_params = ParamSet::new(1_002, FluidParams::default(), Guidance::None);
        old_params.version = 77;
        let nan_hello = Hello::new(5, [f64::NAN, 0.0], 1);

        let targets: Vec<(String, Vec<Vec<u8>>)> = vec![
            (
                keys.robot_frame(5),
                payloads(
                    &mut rng,
                    &encode(&frame(5)),
                    vec![
                        encode(&nan_frame),
                        encode(&old_frame),
                        encode(&frame(6)), // someone else's frame on our key
                    ],
                ),
            ),
            (
                keys.robot_frame(0),
                payloads(&mut rng, &encode(&frame(0)), vec![encode(&nan_frame)]),
            ),
            (
                keys.robot_out(5),
                payloads(
                    &mut rng,
                    &encode(&RobotOutput::new(5, 0, [0.0, 0.0], broadcast())),
                    vec![
                        encode(&nan_out),
                        encode(&old_out),
                        encode(&RobotOutput::new(6, 0, [0.0, 0.0], broadcast())),
                        // For a tick not sent yet: refused, never held.
                        encode(&RobotOutput::new(5, u64::MAX, [1.0, 0.0], broadcast())),
                    ],
                ),
            ),
            (
                // An unknown robot within the run's id bound, well formed: its output
                // has no body to move (and is no late frame).
                keys.robot_out(150),
                vec![encode(&RobotOutput::new(150, 0, [1.0, 0.0], broadcast()))],
            ),
            (
                format!("{}/robot/abc/out", keys.prefix()),
                vec![encode(&RobotOutput::new(1, 0, [1.0, 0.0], broadcast()))],
            ),
            (
                // Beyond every id this run can have: refused before it keys anything.
                keys.robot_out(4_000_000),
                vec![encode(&RobotOutput::new(
                    4_000_000,
                    0,
                    [1.0, 0.0],
                    broadcast(),
                ))],
            ),
            (
                keys.robot_hello(5),
                payloads(
                    &mut rng,
                    &encode(&Hello::new(5, [1.0, 1.0], 1)),
                    vec![encode(&nan_hello), encode(&Hello::new(6, [1.0, 1.0], 1))],
                ),
            ),
            (
                // A hello without a liveliness token: never admitted.
                keys.robot_hello(4_000),
                vec![encode(&Hello::new(4_000, [1.0, 1.0], 1))],
            ),
            (
                keys.ccl_params(),
                payloads(
                    &mut rng,
                    &encode(&ParamSet::new(3, FluidParams::default(), Guidance::None)),
                    vec![encode(&nan_params), encode(&bad_rd), encode(&old_params)],
                ),
            ),
            (
                // Only garbage: a valid RunEnd would legitimately end the run.
                keys.world_end(),
                payloads(&mut rng, &[0u8, 1, 2, 3, 4, 5, 6, 7], Vec::new()),
            ),
        ];

        // Wait until the swarm is under way, then keep throwing garbage until it ends.
        let metrics = dir.join("run/metrics.csv");
        let deadline = Instant::now() + Duration::from_secs(60);
        while std::fs::read_to_string(&metrics).map_or(0, |s| s.lines().count()) < 3 {
            assert!(Instant::now() < deadline, "the run never got going");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let mut sent = 0usize;
        for _round in 0..5 {
            for (key, bodies) in &targets {
                for body in bodies {
                    session.put(key, body.clone()).await.expect("put");
                    sent += 1;
                }
            }
            tokio::time::sleep(Duration::from_millis(150)).await;
        }
        session.close().await.expect("close");
        sent
    });
    assert!(sent > 200);
    finish(&mut procs, &dir);

    let run_dir = dir.join("run");
    let s = summary(&run_dir);
    assert_eq!(s["end_reason"], "duration", "{s}");
    assert_eq!(s["robots_end"], 20, "{s}");
    assert!(s["failed"].as_array().is_some_and(|a| a.is_empty()), "{s}");
    let rejected = s["rejected"].as_object().expect("rejected counts");
    for kind in [
        "out/malformed",
        "out/too_large",
        "out/version",
        "out/invalid",
        "out/id",
        "out/unknown",
        "out/future_tick",
        "out/id_bound",
        "hello/malformed",
        "hello/invalid",
        "hello/id",
    ] {
        let n = rejected.get(kind).and_then(|v| v.as_u64()).unwrap_or(0);
        assert!(n > 0, "world-sim counted no {kind}: {rejected:?}");
    }
    // The nodes that were targeted logged their rejections, none panicked.
    for id in [0, 5] {
        let log = std::fs::read_to_string(dir.join(format!("robot-{id}.log"))).expect("log");
        assert!(log.contains("rejected"), "robot {id} logged no rejection");
    }
    let rejected_params = std::fs::read_to_string(dir.join("robot-3.log")).expect("log");
    assert!(rejected_params.contains("on params"), "{rejected_params}");
    for entry in std::fs::read_dir(&dir).expect("scratch") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "log") {
            let log = std::fs::read_to_string(&path).expect("log");
            assert!(!log.contains("panicked"), "{}: {log}", path.display());
        }
    }

    // Nothing valid was injected, so the run is the oracle's, bit for bit — its bodies
    // and its statistics (`late_frames` counts no output of a robot without a body).
    let oracle = dir.join("oracle");
    run_oracle(&corridor(), &oracle, &sets);
    assert!(
        std::fs::read(run_dir.join("poses.csv")).expect("poses")
            == std::fs::read(oracle.join("poses.csv")).expect("oracle poses"),
        "garbage changed the run"
    );
    let metrics = std::fs::read_to_string(run_dir.join("metrics.csv")).expect("metrics");
    let expected = std::fs::read_to_string(oracle.join("metrics.csv")).expect("oracle metrics");
    let differ = metrics.lines().zip(expected.lines()).find(|(a, b)| a != b);
    assert!(
        metrics == expected,
        "garbage changed metrics.csv; first difference (bus, oracle): {differ:?}"
    );
}
