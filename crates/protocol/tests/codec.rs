//! Round trips and rejections of every message, through the public API only.

use fluidswarm_fdl::{FlowVars, FluidParams, Guidance, Neighbor, ObstaclePoint, Strain};
use fluidswarm_protocol::*;
use nalgebra::Vector2;
use proptest::prelude::*;

fn broadcast() -> Broadcast {
    Broadcast {
        flow: FlowVars {
            density: 0.7,
            pressure: -0.25,
            strain: Strain {
                xx: 0.1,
                xy: -0.2,
                yy: 0.3,
            },
            temperature: 1.5,
        },
        velocity: [0.5, -1.0],
        mass: 1.0,
        viscosity: 0.1,
        smoothing_length: 0.8,
        comm_radius: 2.4,
        param_version: 9,
        param_epoch: 1,
    }
}

fn neighbor(id: u32) -> Neighbor {
    Neighbor {
        id,
        rel_pos: Vector2::new(1.0, -0.5),
        rel_vel: Vector2::new(0.25, 0.0),
        flow: broadcast().flow,
        mass: 1.0,
        viscosity: 0.0,
        smoothing_length: 0.8,
    }
}

fn frame(neighbors: usize) -> SensorFrame {
    SensorFrame {
        version: PROTOCOL_VERSION,
        id: 3,
        tick: 1234,
        time: 61.7,
        position: [3.5, -2.0],
        z: 0.4,
        velocity: [0.1, 0.2],
        obstacles: vec![
            ObstaclePoint {
                range: 0.5,
                bearing: 0.0,
            },
            ObstaclePoint {
                range: 0.79,
                bearing: -3.0,
            },
        ],
        neighbors: (0..neighbors as u32).map(neighbor).collect(),
        params: None,
        drive: None,
    }
}

fn params() -> ParamSet {
    let mut p = ParamSet::new(
        4,
        FluidParams {
            damping: f64::INFINITY,
            ..Default::default()
        },
        Guidance::Route {
            waypoints: vec![[1.0, 2.0], [3.0, 4.0]],
            force_magnitude: 6.0,
        },
    );
    p.overrides = vec![
        RobotOverride {
            ids: vec![1, 2],
            params: Some(FluidParams {
                mass: 2.0,
                ..Default::default()
            }),
            guidance: Some(Guidance::Direct {
                force: [1.0, 0.0],
                reduction: 0.9,
            }),
            body_force: None,
        },
        RobotOverride {
            ids: vec![2],
            params: None,
            guidance: Some(Guidance::Target {
                point: [5.0, 5.0],
                force_magnitude: 2.0,
            }),
            body_force: Some([0.0, -1.0]),
        },
        RobotOverride {
            ids: vec![7],
            params: None,
            guidance: Some(Guidance::None),
            body_force: None,
        },
    ];
    p
}

fn round_trip<M: Message + PartialEq + std::fmt::Debug>(m: &M) {
    let bytes = encode(m);
    let back: M = decode(&bytes).expect("round trip");
    assert_eq!(&back, m);
    // Every strict prefix is rejected, never accepted as something else or a panic.
    for cut in 0..bytes.len() {
        let e = decode::<M>(&bytes[..cut]).expect_err("truncated must fail");
        assert_eq!(e.kind(), "malformed", "cut at {cut}: {e}");
    }
    // Trailing garbage is rejected too.
    let mut longer = bytes.clone();
    longer.push(0);
    assert_eq!(
        decode::<M>(&longer).expect_err("trailing").kind(),
        "malformed"
    );
}

#[test]
fn every_message_round_trips() {
    round_trip(&Hello::new(17, [1.5, -2.25], 4242));
    round_trip(&frame(5));
    round_trip(&RobotOutput::new(3, 1234, [0.3, 0.4], broadcast()));
    round_trip(&params());
    round_trip(&RunEnd::new("duration reached"));
}

#[test]
fn param_set_json_keeps_fdl_guidance_shape() {
    // JSON has no +inf, so D = inf (which postcard carries) is left out here.
    let mut p = params();
    p.global.damping = 14.0;
    let json = serde_json::to_string(&p).expect("json");
    assert!(json.contains(r#""mode":"route""#), "{json}");
    let back: ParamSet = serde_json::from_str(&json).expect("json back");
    assert_eq!(back, p);
}

#[test]
fn for_robot_applies_overrides_in_order() {
    let p = params();
    let (fp, g, f) = p.for_robot(0);
    assert_eq!(fp, p.global);
    assert_eq!(g, p.guidance);
    assert_eq!(f, [0.0, 0.0]);
    let (fp, g, f) = p.for_robot(1);
    assert_eq!(fp.mass, 2.0);
    assert!(matches!(g, Guidance::Direct { .. }));
    assert_eq!(f, [0.0, 0.0]);
    let (fp, g, f) = p.for_robot(2);
    assert_eq!(fp.mass, 2.0, "params of the first override stay");
    assert!(
        matches!(g, Guidance::Target { .. }),
        "the later guidance wins"
    );
    assert_eq!(f, [0.0, -1.0]);
    let (_, g, _) = p.for_robot(7);
    assert_eq!(g, Guidance::None);
}

#[test]
fn empty_and_garbage_are_malformed() {
    assert_eq!(decode::<Hello>(&[]).expect_err("empty").kind(), "malformed");
    assert_eq!(
        decode::<SensorFrame>(&[PROTOCOL_VERSION as u8, 0xff, 0xff])
            .expect_err("junk")
            .kind(),
        "malformed"
    );
}

#[test]
fn oversized_is_rejected_before_parsing() {
    let bytes = vec![1u8; MAX_MESSAGE_BYTES + 1];
    let e = decode::<SensorFrame>(&bytes).expect_err("too large");
    assert_eq!(e.kind(), "too_large");
    assert_eq!(
        e,
        DecodeError::TooLarge {
            len: MAX_MESSAGE_BYTES + 1,
            max: MAX_MESSAGE_BYTES
        }
    );
    // The biggest legal frame fits well inside the limit.
    let big = frame(MAX_NEIGHBORS);
    assert!(encode(&big).len() < MAX_MESSAGE_BYTES);
    decode::<SensorFrame>(&encode(&big)).expect("max neighbours is legal");
}

#[test]
fn wrong_version_is_named() {
    let mut h = Hello::new(1, [0.0, 0.0], 1);
    h.version = PROTOCOL_VERSION + 1;
    let e = decode::<Hello>(&encode(&h)).expect_err("version");
    assert_eq!(
        e,
        DecodeError::Version {
            got: PROTOCOL_VERSION + 1,
            expected: PROTOCOL_VERSION
        }
    );
    assert_eq!(e.kind(), "version");
    // A future version whose layout we cannot parse is still reported as a version error.
    let mut bytes = encode(&RunEnd::new("x"));
    bytes[0] = u8::try_from(PROTOCOL_VERSION + 1).expect("a one-byte varint");
    bytes.truncate(1);
    assert_eq!(
        decode::<RunEnd>(&bytes).expect_err("next").kind(),
        "version"
    );
}

fn invalid<M: Message + std::fmt::Debug>(m: &M) -> DecodeError {
    let e = decode::<M>(&encode(m)).expect_err("must be invalid");
    assert_eq!(e.kind(), "invalid", "{e}");
    e
}

#[test]
fn non_finite_and_out_of_range_values_are_invalid() {
    invalid(&Hello::new(1, [f64::NAN, 0.0], 1));
    let mut f = frame(2);
    f.neighbors[1].rel_pos.y = f64::NAN;
    invalid(&f);
    let mut f = frame(2);
    f.neighbors[0].mass = 0.0;
    invalid(&f);
    let mut f = frame(0);
    f.obstacles[0].range = -0.1;
    invalid(&f);
    let mut f = frame(0);
    f.position[0] = f64::INFINITY;
    invalid(&f);
    let mut f = frame(1);
    f.neighbors[0].flow.pressure = f64::NEG_INFINITY;
    invalid(&f);

    let mut b = broadcast();
    b.comm_radius = 0.0;
    invalid(&RobotOutput::new(1, 0, [0.0, 0.0], b));
    let mut b = broadcast();
    b.mass = -1.0;
    invalid(&RobotOutput::new(1, 0, [0.0, 0.0], b));
    invalid(&RobotOutput::new(1, 0, [f64::NAN, 0.0], broadcast()));

    let mut p = params();
    p.global.sensing_radius = f64::NAN;
    let e = invalid(&p);
    assert!(e.to_string().contains("sensing_radius"), "{e}");
    let mut p = params();
    p.guidance = Guidance::Direct {
        force: [1.0, 0.0],
        reduction: 2.0,
    };
    invalid(&p);
    let mut p = params();
    p.overrides[1].body_force = Some([f64::NAN, 0.0]);
    invalid(&p);

    let mut r = RunEnd::new("");
    r.reason = "x".repeat(MAX_REASON_CHARS + 1);
    invalid(&r);
    assert_eq!(
        RunEnd::new(&"y".repeat(1000)).reason.chars().count(),
        MAX_REASON_CHARS
    );
}

#[test]
fn counts_are_bounded() {
    invalid(&frame(MAX_NEIGHBORS + 1));
    let mut f = frame(0);
    f.obstacles = vec![
        ObstaclePoint {
            range: 0.1,
            bearing: 0.0
        };
        MAX_OBSTACLE_POINTS + 1
    ];
    invalid(&f);
    let mut p = params();
    p.overrides[0].ids = (0..=MAX_IDS_PER_OVERRIDE as u32).collect();
    invalid(&p);
    let mut p = params();
    p.overrides = vec![p.overrides[2].clone(); MAX_OVERRIDES + 1];
    invalid(&p);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let _ = decode::<Hello>(&bytes);
        let _ = decode::<SensorFrame>(&bytes);
        let _ = decode::<RobotOutput>(&bytes);
        let _ = decode::<ParamSet>(&bytes);
        let _ = decode::<RunEnd>(&bytes);
        let _ = decode::<TelemetryPoses>(&bytes);
        let _ = decode::<TelemetryEvent>(&bytes);
    }

    #[test]
    fn any_event_the_world_builds_survives_the_bus(
        tick in any::<u64>(),
        time in 0.0f64..1e9,
        level in 0usize..4,
        name in ".{0,80}",
        text in ".{0,1100}",
    ) {
        let levels = [EventLevel::Debug, EventLevel::Info, EventLevel::Warning, EventLevel::Error];
        let e = TelemetryEvent::new(tick, time, levels[level], &name, &text);
        prop_assert!(e.text.chars().count() <= MAX_EVENT_TEXT_CHARS);
        prop_assert!(text.starts_with(e.text.as_str()));
        prop_assert_eq!(decode::<TelemetryEvent>(&encode(&e)), Ok(e));
    }

    #[test]
    fn mutated_events_never_panic(idx in 0usize..400, byte in any::<u8>()) {
        let e = TelemetryEvent::new(7, 0.35, EventLevel::Info, "radio", "radio: loss 0.05");
        let mut bytes = encode(&e);
        let i = idx % bytes.len();
        bytes[i] = byte;
        if let Ok(m) = decode::<TelemetryEvent>(&bytes) {
            prop_assert!(m.time >= 0.0 && m.text.chars().count() <= MAX_EVENT_TEXT_CHARS);
        }
    }

    #[test]
    fn mutated_frames_never_panic(idx in 0usize..400, byte in any::<u8>()) {
        let mut bytes = encode(&frame(3));
        let i = idx % bytes.len();
        bytes[i] = byte;
        let _ = decode::<SensorFrame>(&bytes);
        let mut bytes = encode(&params());
        let i = idx % bytes.len();
        bytes[i] = byte;
        let _ = decode::<ParamSet>(&bytes);
    }
}

#[test]
fn a_unicycle_frame_and_its_wheel_command_round_trip_and_non_finite_ones_are_refused() {
    let mut f = frame(2);
    f.drive = Some(DriveReading {
        heading: -1.25,
        wheels: Wheels { v: 0.3, omega: 0.7 },
    });
    assert_eq!(decode::<SensorFrame>(&encode(&f)), Ok(f.clone()));
    let mut bad = f.clone();
    bad.drive = Some(DriveReading {
        heading: f64::NAN,
        wheels: Wheels::default(),
    });
    let e = decode::<SensorFrame>(&encode(&bad)).expect_err("NaN heading");
    assert!(e.to_string().contains("drive.heading"), "{e}");

    let mut o = RobotOutput::new(3, 1234, [0.1, 0.2], broadcast());
    o.wheels = Some(Wheels {
        v: 0.2,
        omega: -1.0,
    });
    assert_eq!(decode::<RobotOutput>(&encode(&o)), Ok(o));
    o.wheels = Some(Wheels {
        v: 0.2,
        omega: f64::INFINITY,
    });
    let e = decode::<RobotOutput>(&encode(&o)).expect_err("infinite ω");
    assert!(e.to_string().contains("wheels.omega"), "{e}");
}
