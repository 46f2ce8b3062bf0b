//! Seed inputs built from valid messages: what `tests/corpus.rs` writes to
//! `corpus/<target>/seed-*` (`FLUIDSWARM_WRITE_SEEDS=1 cargo test`) and mutates.

use fluidswarm_fdl::{
    FlowVars, FluidParams, Guidance, IsolatedRule, Neighbor, ObstaclePoint, Strain,
};
use fluidswarm_protocol::{
    encode, Admission, BodyState, Broadcast, CclDecision, CclRound, DeployReply, DeployRequest,
    FieldBroadcast, Hello, MetricsSample, ParamSet, ParamStamp, RobotOutput, RobotOverride, RunEnd,
    SensorFrame, Stop, WorldState, MAX_ADMISSIONS, PROTOCOL_VERSION,
};

fn flow() -> FlowVars {
    FlowVars {
        density: 0.8,
        pressure: 4.0,
        strain: Strain {
            xx: 0.1,
            xy: -0.2,
            yy: 0.3,
        },
        temperature: 1.5,
    }
}

fn broadcast() -> Broadcast {
    Broadcast {
        flow: flow(),
        velocity: [0.5, -0.25],
        mass: 1.0,
        viscosity: 0.1,
        smoothing_length: 0.8,
        comm_radius: 2.4,
        param_version: 3,
        param_epoch: 1,
    }
}

fn neighbor(id: u32) -> Neighbor {
    Neighbor {
        id,
        rel_pos: [1.0, -0.5].into(),
        rel_vel: [0.0, 0.25].into(),
        flow: flow(),
        mass: 1.0,
        viscosity: 0.0,
        smoothing_length: 0.8,
    }
}

fn fields() -> Vec<Vec<u8>> {
    vec![
        encode(&FieldBroadcast::new(
            0,
            0.0,
            [0.0, 0.0],
            [0.0, 0.0],
            broadcast(),
        )),
        encode(&FieldBroadcast::new(
            9,
            1.7e9,
            [-12.5, 3.25],
            [0.2, -0.1],
            Broadcast {
                param_version: 3,
                param_epoch: 2,
                ..broadcast()
            },
        )),
    ]
}

/// ROS 2 messages as rmw_zenoh carries them: CDR behind the 4-byte header.
fn ros2_messages() -> Vec<Vec<u8>> {
    use fluidswarm_ros2::msg::Quaternion;
    use fluidswarm_ros2::{encode as cdr, Header, LaserScan, Odometry, TFMessage, Time};
    let mut odom = Odometry {
        header: Header {
            stamp: Time {
                sec: 1_700_000_000,
                nanosec: 5,
            },
            frame_id: "odom".into(),
        },
        child_frame_id: "base_link".into(),
        ..Odometry::default()
    };
    odom.pose.pose.orientation = Quaternion::from_yaw(0.7);
    odom.twist.twist.linear.x = 0.2;
    let scan = LaserScan {
        header: Header {
            frame_id: "base_link".into(),
            ..Header::default()
        },
        angle_increment: 0.5,
        angle_max: 1.0,
        range_max: 4.0,
        ranges: vec![1.0, f32::INFINITY, f32::NAN, 0.5],
        ..LaserScan::default()
    };
    vec![
        cdr(&fluidswarm_ros2::twist(0.3, -1.2)),
        cdr(&odom),
        cdr(&scan),
        cdr(&TFMessage::default()),
    ]
}

fn hellos() -> Vec<Vec<u8>> {
    vec![
        encode(&Hello::new(0, [0.0, 0.0], 1)),
        encode(&Hello::new(7, [12.5, -3.25], 4242)),
        encode(&Hello::new(u32::MAX, [-1e300, 1e-300], u32::MAX)),
    ]
}

fn frames() -> Vec<Vec<u8>> {
    let base = SensorFrame {
        version: fluidswarm_protocol::PROTOCOL_VERSION,
        id: 3,
        tick: 0,
        time: 0.0,
        position: [1.0, 2.0],
        z: 0.0,
        velocity: [0.0, 0.0],
        obstacles: Vec::new(),
        neighbors: Vec::new(),
        params: None,
        drive: None,
    };
    vec![
        encode(&base),
        encode(&SensorFrame {
            tick: 120,
            time: 6.0,
            z: 0.75,
            velocity: [0.5, -0.5],
            obstacles: vec![
                ObstaclePoint {
                    range: 0.5,
                    bearing: 1.5,
                },
                ObstaclePoint {
                    range: 0.0,
                    bearing: -3.0,
                },
            ],
            neighbors: vec![neighbor(1), neighbor(9)],
            ..base.clone()
        }),
        encode(&SensorFrame {
            tick: u64::MAX,
            time: 1e9,
            neighbors: (0..20).map(neighbor).collect(),
            ..base.clone()
        }),
        // A unicycle body: heading and wheel odometry.
        encode(&SensorFrame {
            tick: 7,
            drive: Some(fluidswarm_protocol::DriveReading {
                heading: -2.5,
                wheels: fluidswarm_protocol::Wheels { v: 0.3, omega: 1.2 },
            }),
            ..base.clone()
        }),
        // Lockstep with the CCL: every frame names the set in force.
        encode(&SensorFrame {
            tick: 40,
            time: 2.0,
            neighbors: vec![neighbor(1)],
            params: Some(ParamStamp {
                epoch: 1,
                version: 3,
            }),
            ..base.clone()
        }),
        encode(&SensorFrame {
            tick: 41,
            time: 2.05,
            params: Some(ParamStamp {
                epoch: 3,
                version: 0,
            }),
            ..base.clone()
        }),
        encode(&SensorFrame {
            params: Some(ParamStamp {
                epoch: u32::MAX,
                version: u64::MAX,
            }),
            ..base
        }),
    ]
}

fn outputs() -> Vec<Vec<u8>> {
    // A unicycle robot's answer carries its wheel command.
    let mut wheeled = RobotOutput::new(2, 5, [0.1, 0.2], broadcast());
    wheeled.wheels = Some(fluidswarm_protocol::Wheels {
        v: -0.4,
        omega: 3.0,
    });
    vec![
        encode(&RobotOutput::new(1, 0, [0.0, 0.0], broadcast())),
        encode(&wheeled),
        encode(&RobotOutput::new(
            42,
            987_654,
            [-3.5, 4.0],
            Broadcast {
                param_version: u64::MAX,
                param_epoch: 1,
                flow: FlowVars::default(),
                ..broadcast()
            },
        )),
        encode(&RobotOutput::new(
            7,
            41,
            [0.25, 0.0],
            Broadcast {
                param_version: 0,
                param_epoch: 2,
                ..broadcast()
            },
        )),
        encode(&RobotOutput::new(
            u32::MAX,
            u64::MAX,
            [0.0, -1.0],
            Broadcast {
                param_version: 5,
                param_epoch: u32::MAX,
                ..broadcast()
            },
        )),
    ]
}

fn param_sets() -> Vec<Vec<u8>> {
    let plain = ParamSet::new(1, FluidParams::default(), Guidance::None);
    let liquid = FluidParams {
        compressibility: fluidswarm_fdl::Compressibility::Liquid,
        kernel: fluidswarm_fdl::KernelKind::Wendland,
        flow: fluidswarm_fdl::FlowMode::Both,
        viscosity: 0.1,
        damping: f64::INFINITY,
        ..FluidParams::default()
    };
    let mut with_overrides = ParamSet::new(
        7,
        liquid,
        Guidance::Route {
            waypoints: vec![[16.0, 16.0], [39.0, 7.0], [49.0, 17.0]],
            force_magnitude: 5.0,
        },
    );
    with_overrides.overrides = vec![
        RobotOverride {
            ids: vec![1, 2, 3],
            params: Some(FluidParams {
                communication_radius: 3.0,
                ..FluidParams::default()
            }),
            guidance: Some(Guidance::Target {
                point: [49.0, 17.0],
                force_magnitude: 2.0,
            }),
            body_force: None,
        },
        RobotOverride {
            ids: vec![2],
            params: None,
            guidance: Some(Guidance::Direct {
                force: [10.0, -2.0],
                reduction: 0.94,
            }),
            body_force: Some([1.0, 0.5]),
        },
        RobotOverride {
            ids: vec![9],
            params: None,
            guidance: Some(Guidance::None),
            body_force: None,
        },
    ];
    // A CCL that found robots running a newer set than its own started a new epoch;
    // the isolated-robot rule (protocol 2) in the global and an override's parameters.
    let mut new_epoch = ParamSet::new(
        0,
        FluidParams {
            isolated: IsolatedRule::Stop,
            isolated_force_min: 0.0,
            ..FluidParams::default()
        },
        Guidance::Target {
            point: [5.0, 5.0],
            force_magnitude: 1.0,
        },
    );
    new_epoch.epoch = 2;
    new_epoch.overrides = vec![
        RobotOverride {
            ids: vec![20, 21],
            params: Some(FluidParams {
                isolated: IsolatedRule::Guided,
                isolated_force_min: 2.5,
                ..FluidParams::default()
            }),
            guidance: Some(Guidance::Direct {
                force: [10.0, -2.0],
                reduction: 0.9,
            }),
            body_force: None,
        },
        RobotOverride {
            // Protocol 6: the `heard` reading of (48).
            ids: vec![22],
            params: Some(FluidParams {
                isolated: IsolatedRule::Heard,
                ..FluidParams::default()
            }),
            guidance: None,
            body_force: None,
        },
    ];
    let mut last_epoch = ParamSet::new(u64::MAX, FluidParams::default(), Guidance::None);
    last_epoch.epoch = u32::MAX;
    vec![
        encode(&plain),
        encode(&with_overrides),
        encode(&new_epoch),
        encode(&last_epoch),
    ]
}

fn body(id: u32, position: [f64; 2], velocity: [f64; 2]) -> BodyState {
    BodyState {
        id,
        position,
        velocity,
    }
}

/// `ccl/round` query payloads: the bodies at the start of a tick.
fn rounds() -> Vec<Vec<u8>> {
    // The first round: tick 0, before any robot has a body.
    let first = CclRound::new(WorldState {
        dt: 0.05,
        ..WorldState::default()
    });
    let some = CclRound::new(WorldState {
        tick: 40,
        time: 2.0,
        dt: 0.05,
        robots: vec![
            body(0, [1.0, 2.0], [0.0, 0.5]),
            body(1, [-4.5, 1e-7], [3.25, -0.125]),
            body(20, [1.0, 5.0], [0.0, 0.0]),
        ],
    });
    let edge = CclRound::new(WorldState {
        tick: u64::MAX,
        time: 1e300,
        dt: 5e-324,
        robots: vec![
            body(0, [-1e300, 1e300], [-0.0, 5e-324]),
            body(u32::MAX, [0.0, 0.0], [1e-300, -1e-300]),
        ],
    });
    let crowd = CclRound::new(WorldState {
        tick: 600,
        time: 30.0,
        dt: 0.05,
        robots: (0..100)
            .map(|i| body(i * 3, [f64::from(i) * 0.5, 10.0], [0.1, -0.1]))
            .collect(),
    });
    vec![encode(&first), encode(&some), encode(&edge), encode(&crowd)]
}

/// `ccl/round` replies: the CCL's decision for the round's tick.
fn decisions() -> Vec<Vec<u8>> {
    let stamp = |epoch, version| ParamStamp { epoch, version };
    let admit = |id, spawn| Admission { id, spawn };
    let d = |tick, params: ParamStamp, admit, next_round| {
        let mut set = ParamSet::new(params.version, FluidParams::default(), Guidance::None);
        set.epoch = params.epoch;
        CclDecision {
            version: PROTOCOL_VERSION,
            tick,
            set,
            admit,
            next_round,
        }
    };
    vec![
        // Nothing to admit and nothing scheduled.
        encode(&d(0, stamp(1, 0), Vec::new(), None)),
        // Nothing to admit; the next timed change is due at tick 20.
        encode(&d(0, stamp(1, 1), Vec::new(), Some(20))),
        // A few injections at the entrance, deployment goes on.
        encode(&d(
            40,
            stamp(1, 3),
            vec![
                admit(20, [1.0, 5.0]),
                admit(21, [1.1, 5.0]),
                admit(22, [1.0, 5.1]),
            ],
            Some(60),
        )),
        // A new epoch, one admission, the last deployment round.
        encode(&d(
            61,
            stamp(2, 0),
            vec![admit(u32::MAX, [-1e300, 5e-324])],
            None,
        )),
        // Edge values: the last ticks, the largest stamp.
        encode(&d(
            u64::MAX - 1,
            stamp(u32::MAX, u64::MAX),
            Vec::new(),
            Some(u64::MAX),
        )),
        encode(&d(u64::MAX, stamp(0, 0), Vec::new(), None)),
        // As many admissions as one decision may carry.
        encode(&d(
            100,
            stamp(1, 7),
            (0..MAX_ADMISSIONS as u32)
                .map(|i| admit(1000 + i, [f64::from(i) * 0.25, 2.0]))
                .collect(),
            Some(101),
        )),
    ]
}

fn run_ends() -> Vec<Vec<u8>> {
    vec![
        encode(&RunEnd::new("")),
        encode(&RunEnd::new("duration reached")),
        encode(&RunEnd::new("opérateur: arrêt ✋")),
        encode(&RunEnd::new(&"x".repeat(300))),
    ]
}

fn stops() -> Vec<Vec<u8>> {
    vec![
        encode(&Stop::new(0, "")),
        encode(&Stop::new(5, "destroyed at t = 60 s")),
        encode(&Stop::new(u32::MAX, &"é".repeat(300))),
    ]
}

fn deploy_requests() -> Vec<Vec<u8>> {
    [[0.0, 0.0], [1.0, 1.0], [-3.5e6, 12.25]]
        .into_iter()
        .zip([0, 8, u32::MAX])
        .map(|(spawn, id)| {
            encode(&DeployRequest {
                version: PROTOCOL_VERSION,
                id,
                spawn,
            })
        })
        .collect()
}

fn deploy_replies() -> Vec<Vec<u8>> {
    vec![
        encode(&DeployReply::started(8, 4242)),
        encode(&DeployReply::refused(
            8,
            "this host holds no credentials for robot 8",
        )),
        encode(&DeployReply::refused(u32::MAX, &"é".repeat(300))),
    ]
}

fn ccl_commands() -> Vec<Vec<u8>> {
    [
        r#"{"cmd":"status"}"#,
        r#"{"cmd":"get"}"#,
        r#"{"cmd":"set","param":"gas_constant","value":0.5}"#,
        r#"{"cmd":"set","param":"compressibility","value":"liquid","group":"front"}"#,
        r#"{"cmd":"set","param":"damping","value":"inf","robots":[1,2]}"#,
        r#"{"cmd":"unset","param":"gas_constant","robots":[1]}"#,
        r#"{"cmd":"group","name":"front","robots":[1,2,3]}"#,
        r#"{"cmd":"waypoints","points":[[16,16],[39,7],[49,17]],"force_magnitude":5}"#,
        r#"{"cmd":"waypoints","points":[[1.5,2.5]],"append":true,"group":"front"}"#,
        r#"{"cmd":"clear_waypoints","robots":[4]}"#,
        r#"{"cmd":"target","point":[49,17]}"#,
        r#"{"cmd":"force","force":[10,-2],"reduction":0.94}"#,
        r#"{"cmd":"body_force","robots":[1,2],"force":[1.0,0.0]}"#,
        r#"{"cmd":"body_force","robots":[1],"force":null}"#,
        r#"{"cmd":"inject","on":true}"#,
    ]
    .iter()
    .map(|s| s.as_bytes().to_vec())
    .collect()
}

fn world_states() -> Vec<Vec<u8>> {
    let one = WorldState {
        tick: 3,
        time: 0.15,
        dt: 0.05,
        robots: vec![
            BodyState {
                id: 1,
                position: [1.0, 2.0],
                velocity: [0.0, 0.5],
            },
            BodyState {
                id: 2,
                position: [-4.5, 1e-7],
                velocity: [3.25, -0.125],
            },
        ],
    };
    vec![
        WorldState {
            dt: 0.05,
            ..WorldState::default()
        }
        .to_json()
        .into_bytes(),
        one.to_json().into_bytes(),
    ]
}

fn metrics() -> Vec<Vec<u8>> {
    let full = MetricsSample {
        t: 12.5,
        tick: 250,
        robots: 50,
        coverage_m2: 123.456,
        mean_speed: 0.75,
        mean_density: 0.31,
        mean_separation: 1.62,
        separation_std: 0.2,
        mean_neighbors: 4.5,
        components: 1,
        collisions: 3,
        delivered: 100_000,
        dropped: 12,
        late_frames: 0,
        mean_neighbor_distance: 1.41,
        neighbor_distance_std: 0.06,
        nearest_spacing: 1.18,
        nearest_spacing_std: 0.04,
    };
    vec![
        MetricsSample::default().to_json().into_bytes(),
        full.to_json().into_bytes(),
        // Integers where floats are expected, and an unknown field (accepted and dropped).
        br#"{"t":1,"tick":2,"robots":3,"coverage_m2":4,"mean_speed":0,"mean_density":1e-3,"mean_separation":2,"separation_std":0,"mean_neighbors":3,"components":1,"collisions":0,"delivered":5,"dropped":1,"late_frames":0,"mean_neighbor_distance":2,"neighbor_distance_std":0,"nearest_spacing":1,"nearest_spacing_std":0,"extra":[null]}"#.to_vec(),
        // A sample from before the per-robot separation fields (they default to 0).
        br#"{"t":1,"tick":2,"robots":3,"coverage_m2":4,"mean_speed":0,"mean_density":1e-3,"mean_separation":2,"separation_std":0,"mean_neighbors":3,"components":1,"collisions":0,"delivered":5,"dropped":1,"late_frames":0}"#.to_vec(),
    ]
}

const SMALL: &str = r#"duration = 10.0
[world]
bounds = [0.0, 0.0, 20.0, 10.0]
[robots]
count = 4
"#;

const SECTIONS: &str = r#"name = "sections"
duration = 30.0
dt = 0.1
seed = 9
clock = "realtime"
[world]
bounds = [0.0, 0.0, 40.0, 20.0]
walls = false
[[world.obstacles]]
shape = "circle"
center = [30.0, 10.0]
radius = 2.0
[[world.obstacles]]
shape = "segment"
from = [20.0, 0.0]
to = [20.0, 8.0]
[[world.obstacles]]
shape = "polygon"
points = [[25.0, 15.0], [28.0, 15.0], [28.0, 18.0]]
[robots]
count = 6
initial_velocity = [1.0, 0.0]
placement = { kind = "list", points = [[1, 1], [2, 1], [3, 1], [1, 2], [2, 2], [3, 2]] }
[fluid]
compressibility = "liquid_linear"
kernel = "cubic_spline"
damping = inf
[guidance]
mode = "target"
target = [35.0, 5.0]
force_magnitude = 2.0
[radio]
loss = 0.2
latency_ticks = 3
[sensing]
rays = 36
[[events]]
t = 5.0
action = "destroy"
region = [0.0, 0.0, 2.5, 2.5]
max = 2
[[events]]
t = 6.0
action = "remove_obstacle"
obstacle = 0
[[events]]
t = 7.0
action = "radio"
loss = 0.5
[[ccl.at]]
t = 2.0
cmd = "set"
param = "compressibility"
value = "gas"
[[ccl.at]]
t = 3.0
cmd = "waypoints"
points = [[9.0, 9.0]]
[ccl.deployment]
mode = "adaptive"
entrances = [[1.0, 5.0]]
lambda = 3
budget = 10
injection_force = [10.0, -2.0]
"#;

const RANDOM: &str = r#"duration = 5.0
[world]
bounds = [0.0, 0.0, 10.0, 10.0]
[robots]
count = 20
placement = { kind = "random", region = [0.0, 0.0, 10.0, 10.0], min_separation = 0.5 }
"#;

const TERRAIN: &str = r#"duration = 20.0
[world.terrain]
image = "terrain/indoor-rubble.png"
metres_per_pixel = 0.1
[robots]
count = 1
placement = { kind = "list", points = [[0.8, 6.0]] }
[[events]]
t = 1.0
action = "flatten"
region = [1.0, 1.0, 3.0, 3.0]
"#;

const FAULTS: &str = r#"duration = 30.0
[world]
bounds = [0.0, 0.0, 20.0, 20.0]
[robots]
count = 10
[[faults]]
t = 10.0
kind = "kill"
robots = [3, 7]
[[faults]]
t = 12.0
kind = "kill"
fraction = 0.1
restart_after = 3.0
[[faults]]
t = 15.0
kind = "freeze"
robots = [5]
seconds = 2.0
[[faults]]
t = 20.0
kind = "restart"
process = "world-sim"
seconds = 1.0
"#;

/// Scenario seeds: inline files covering every section, some with `--set` overrides;
/// [`scenario_files`] adds the repository's own scenarios when generating.
fn scenarios() -> Vec<Vec<u8>> {
    use crate::join_scenario_input as join;
    vec![
        join(SMALL, &[]),
        join(SMALL, &["fluid.gas_constant=2.5", "robots.count=9"]),
        join(
            SMALL,
            &["guidance.mode=route", "guidance.waypoints=[[1,1],[5,5]]"],
        ),
        join(SECTIONS, &[]),
        join(
            SECTIONS,
            &["world.obstacles.0.radius=1.5", "fluid.flow=both"],
        ),
        join(RANDOM, &[]),
        join(FAULTS, &[]),
        join(
            FAULTS,
            &["faults.1.fraction=0.5", "faults.3.process=ccl-operator"],
        ),
        join(TERRAIN, &[]),
        join(TERRAIN, &["world.terrain.height_scale=2", "dt=0.02"]),
    ]
}

/// The scenario files of the repository (`launch/scenarios`, `tests/scenarios`, the
/// scenario crate's full.toml), if they are there.
fn scenario_files() -> Vec<Vec<u8>> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    for dir in ["launch/scenarios", "tests/scenarios"] {
        if let Ok(rd) = std::fs::read_dir(root.join(dir)) {
            let mut paths: Vec<_> = rd
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                .collect();
            paths.sort();
            files.extend(paths);
        }
    }
    files.push(root.join("crates/scenario/testdata/full.toml"));
    files
        .into_iter()
        .filter_map(|p| std::fs::read(p).ok())
        .collect()
}

/// Seeds of `target`, valid inputs the check accepts.
pub fn seeds(target: &str) -> Vec<Vec<u8>> {
    match target {
        "decode_hello" => hellos(),
        "decode_field" => fields(),
        "ros2_cdr" => ros2_messages(),
        "decode_frame" => frames(),
        "decode_output" => outputs(),
        "decode_params" => param_sets(),
        "decode_run_end" => run_ends(),
        "decode_stop" => stops(),
        "decode_round" => rounds(),
        "decode_decision" => decisions(),
        "decode_deploy_request" => deploy_requests(),
        "decode_deploy_reply" => deploy_replies(),
        "ccl_command" => ccl_commands(),
        "world_state" => world_states(),
        "metrics_json" => metrics(),
        "scenario_toml" => {
            let mut s = scenarios();
            s.extend(scenario_files());
            s
        }
        "ccl_apply" => vec![
            b"group front 1,2,3\nset gas_constant 0.5 group front\nset mass 2 robots 4\nunset mass robots 4\n".to_vec(),
            b"waypoints 1,1 5,5 force 3\nappend 9,9\ntarget 4,4 robots 1\nforce 1,0 0.9 group x\nbody-force 1,2 0.5,0.5\nbody-force 1 off\n".to_vec(),
            ccl_commands().join(&b'\n'),
        ],
        _ => Vec::new(),
    }
}
