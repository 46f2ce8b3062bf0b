//! A spare credential with a body against the world's physics authority (issue 28,
//! F8, F10, F11): the same honest robots run beside a rogue that claims a huge radio
//! range, negative pressure or an impossible speed, and beside the same rogue idle (the
//! control). The world relays by the CCL's set and carries out commands within its
//! limits, so the honest robots move exactly as in the control — and a sensitivity
//! control shows that a rogue the world does relay would have moved them.

use std::collections::BTreeMap;
use std::path::Path;

use fluidswarm_fdl::FlowVars;
use fluidswarm_protocol::{Broadcast, RobotOutput};
use fluidswarm_scenario::Scenario;
use fluidswarm_world::Sim;
use robot_node::Brain;

/// What the rogue does at a tick, seeing the world as a test (not as a robot) does.
type Rogue = dyn Fn(&Sim, u64) -> RobotOutput;

/// The honest robots' (position, velocity) after every tick.
type Trace = Vec<Vec<([f64; 2], [f64; 2])>>;

/// The self-spreading gas of Fig. 16 (20 robots from a 0.4 m block) for `seconds`.
fn spread(seconds: f64) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/spread.toml");
    Scenario::load(&path, &[format!("duration={seconds}")]).expect("scenario")
}

/// The rogue's id: the first spare id past the scenario's robots.
fn rogue_id(s: &Scenario) -> u32 {
    s.robots.count
}

/// An honest-looking broadcast of the scenario's parameters from a lone robot (ρ = 0,
/// p = 0 at T = T_amb), standing still.
fn lone(s: &Scenario) -> Broadcast {
    let p = s.robot_params(0);
    Broadcast {
        flow: FlowVars {
            temperature: p.ambient_temperature,
            ..FlowVars::default()
        },
        velocity: [0.0, 0.0],
        mass: p.mass,
        viscosity: p.viscosity,
        smoothing_length: p.smoothing_length(),
        comm_radius: p.communication_radius,
        param_version: 0,
        param_epoch: 0,
    }
}

/// Run the scenario's robots with the rogue's body at `at`; returns the world and the
/// honest robots' (position, velocity) after every tick.
fn run(s: &Scenario, at: [f64; 2], rogue: &Rogue) -> (Sim, Trace) {
    let mut sim = Sim::new(s).expect("sim");
    let mut brains = BTreeMap::new();
    for (id, spawn) in s.spawn_positions().into_iter().enumerate() {
        let id = id as u32;
        sim.add_robot(id, spawn).expect("spawn");
        let b = Brain::new(id, s.robot_params(id), s.guidance()).expect("brain");
        brains.insert(id, b.with_body(s.body_of(id)));
    }
    let r = rogue_id(s);
    sim.add_robot(r, at).expect("the rogue's body");
    let ticks = (s.duration / s.dt).round() as u64;
    let mut trace = Vec::new();
    for _ in 0..ticks {
        let tick = sim.tick();
        let mut outs: Vec<RobotOutput> = sim
            .frames()
            .iter()
            .filter_map(|f| brains.get_mut(&f.id)?.on_frame(f))
            .collect();
        outs.push(rogue(&sim, tick));
        sim.apply(&outs);
        trace.push(
            sim.poses()
                .into_iter()
                .filter(|(id, _, _)| *id != r)
                .map(|(_, p, v)| (p, v))
                .collect(),
        );
    }
    (sim, trace)
}

fn idle(s: &Scenario) -> impl Fn(&Sim, u64) -> RobotOutput {
    let (r, b) = (rogue_id(s), lone(s));
    move |_, tick| RobotOutput::new(r, tick, [0.0, 0.0], b)
}

/// Mean distance of the honest robots from their centroid at the end [m].
fn spread_of(trace: &Trace) -> f64 {
    let last = trace.last().expect("ticks ran");
    assert!(!last.is_empty(), "no honest robots");
    let n = last.len() as f64;
    let c = last
        .iter()
        .fold([0.0, 0.0], |c, (p, _)| [c[0] + p[0] / n, c[1] + p[1] / n]);
    last.iter()
        .map(|(p, _)| (p[0] - c[0]).hypot(p[1] - c[1]))
        .sum::<f64>()
        / n
}

#[test]
fn a_rogue_claiming_a_huge_radio_range_is_heard_by_nobody_out_of_its_sets_range() {
    // F8: a spare id's body in a corner, 12 m from the swarm, claims R_c = 1e300 (naming
    // the set: refused) or 1000 m (naming another set: relayed over the set's 2 m).
    let s = spread(8.0);
    let corner = [1.0, 1.0];
    let (_, control) = run(&s, corner, &idle(&s));
    let r = rogue_id(&s);
    for (claim, version) in [(1e300, 0), (1000.0, 7)] {
        let mut b = lone(&s);
        b.comm_radius = claim;
        b.param_version = version;
        let (sim, trace) = run(&s, corner, &move |_, tick| {
            RobotOutput::new(r, tick, [0.0, 0.0], b)
        });
        assert!(
            trace == control,
            "R_c = {claim:e}: the swarm moved otherwise"
        );
        let refused = sim.refusals().by_sender().get(&r).copied().unwrap_or(0);
        if version == 0 {
            assert_eq!(
                refused,
                sim.tick(),
                "every broadcast naming the set is refused"
            );
        } else {
            assert_eq!(
                refused, 0,
                "another set's sender is relayed by the set's R_c"
            );
        }
    }
    // The swarm did spread in the control (a frozen swarm would pass the equality too).
    let start = 0.4 * 2.0; // a 0.4 m block of 20: within ~0.8 m of its centre
    assert!(spread_of(&control) > 2.0 * start, "{}", spread_of(&control));
}

#[test]
fn a_rogue_pulling_a_robot_by_negative_pressure_moves_nobody() {
    // F10 and F11: the rogue heads for robot 0 + (0.4, 0) at any speed it likes and
    // claims p = −1e6 there (naming the set, and naming another one).
    let s = spread(6.0);
    let start = [18.0, 18.0];
    let (_, control) = run(&s, start, &idle(&s));
    let r = rogue_id(&s);
    for version in [0, 7] {
        let mut b = lone(&s);
        b.flow.pressure = -1e6;
        b.param_version = version;
        let dt = s.dt;
        let (sim, trace) = run(&s, start, &move |sim, tick| {
            let poses = sim.poses();
            let target = poses[0].1;
            let me = poses.iter().find(|p| p.0 == r).expect("rogue body").1;
            let v = [(target[0] + 0.4 - me[0]) / dt, (target[1] - me[1]) / dt];
            RobotOutput::new(r, tick, v, b)
        });
        assert!(trace == control, "version {version}: robot 0 was moved");
        assert_eq!(sim.refusals().total(), sim.tick(), "every pull refused");
        // The rogue did reach robot 0, at no more than V_max = 4 m/s, gaining speed at
        // a_max = 2 m/s² (0.1 m/s a tick): its first command asked for ~250 m/s.
        let poses = sim.poses();
        let me = poses.iter().find(|p| p.0 == r).expect("rogue").1;
        let gap = (poses[0].1[0] + 0.4 - me[0]).hypot(poses[0].1[1] - me[1]);
        assert!(gap < 0.05, "the rogue is {gap} m from its post");
        assert!(sim.limited_commands() > 10, "{}", sim.limited_commands());
    }
}

#[test]
fn an_impossible_speed_is_cut_to_the_limits_and_a_lawful_one_is_not() {
    let s = spread(1.0);
    let r = rogue_id(&s);
    let b = lone(&s);
    let (sim, _) = run(&s, [18.0, 18.0], &move |_, tick| {
        RobotOutput::new(r, tick, [-248.0, 0.0], b)
    });
    let v = sim.poses().iter().find(|p| p.0 == r).expect("rogue").2;
    // 20 ticks from rest at 0.1 m/s per tick: 2 m/s after 1 s, not 248.
    assert!((v[0] + 2.0).abs() < 1e-9 && v[1] == 0.0, "{v:?}");
    assert_eq!(sim.limited_commands(), sim.tick());
    // Control: a command within both limits is carried out as given.
    let (sim, _) = run(&s, [18.0, 18.0], &move |sim, tick| {
        let v = sim.poses().iter().find(|p| p.0 == r).expect("rogue").2;
        RobotOutput::new(r, tick, [v[0] - 0.1, 0.0], b)
    });
    let v = sim.poses().iter().find(|p| p.0 == r).expect("rogue").2;
    assert!((v[0] + 2.0).abs() < 1e-9, "{v:?}");
    assert_eq!(sim.limited_commands(), 0);
}

#[test]
fn a_rogue_the_world_relays_does_move_the_swarm() {
    // Sensitivity: the tests above compare trajectories, so they must be able to see a
    // rogue at all. An honest-looking neighbour inside the block is relayed (its claims
    // pass) and the swarm moves otherwise than in the control.
    let s = spread(3.0);
    let (_, far) = run(&s, [18.0, 18.0], &idle(&s));
    let (sim, near) = run(&s, [10.1, 10.1], &idle(&s));
    assert_eq!(sim.refusals().total(), 0);
    assert!(near != far, "a relayed neighbour changed nothing");
}
