//! Unicycle bodies and the laser-scan sensor.

mod common;

use common::{arena, broadcast, lenient, output};
use fluidswarm_protocol::Wheels;
use fluidswarm_world::Sim;

fn with_wheels(id: u32, tick: u64, w: Wheels) -> fluidswarm_protocol::RobotOutput {
    let mut o = output(id, tick, [0.0, 0.0], broadcast(0.0, [0.0, 0.0], 2.4));
    o.wheels = Some(w);
    o
}

#[test]
fn a_unicycle_drives_along_its_heading_within_its_acceleration_limit() {
    let s = arena(
        10.0,
        10.0,
        &[[2.0, 5.0], [5.0, 5.0]],
        "model = \"unicycle\"\nheading = 1.5707963267948966\n\
         [[robots.bodies]]\nids = [1]\nmodel = \"point\"\n",
    );
    let mut sim = Sim::new(&s).expect("sim");
    sim.add_robot(0, [2.0, 5.0]).expect("spawn");
    sim.add_robot(1, [5.0, 5.0]).expect("spawn");
    let frames = sim.frames();
    let d = frames[0].drive.expect("robot 0 is a unicycle");
    assert!((d.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert_eq!(
        frames[1].drive, None,
        "robot 1 is a point by [[robots.bodies]]"
    );
    // Full speed asked at once: a_max = 2 m/s² gives 0.1 m/s after one tick of 0.05 s.
    let full = Wheels { v: 1.0, omega: 0.0 };
    sim.apply(&[
        with_wheels(0, 0, full),
        output(1, 0, [1.0, 0.0], broadcast(0.0, [1.0, 0.0], 2.4)),
    ]);
    let f = sim.frames();
    let w = f[0].drive.expect("unicycle").wheels;
    assert!((w.v - 0.1).abs() < 1e-12, "{w:?}");
    assert!((f[0].position[0] - 2.0).abs() < 1e-12);
    assert!(
        (f[0].position[1] - 5.005).abs() < 1e-12,
        "{:?}",
        f[0].position
    );
    assert!(f[0].velocity[0].abs() < 1e-12 && (f[0].velocity[1] - 0.1).abs() < 1e-12);
    // The point is held to the same a_max by the world (its command cut, and counted).
    assert!((f[1].velocity[0] - 0.1).abs() < 1e-12 && f[1].velocity[1] == 0.0);
    assert_eq!(sim.limited_commands(), 1);
    assert_eq!(sim.headings().len(), 1);
}

#[test]
fn a_unicycle_given_no_wheel_command_brakes_to_a_stop() {
    let s = arena(10.0, 10.0, &[[2.0, 5.0]], "model = \"unicycle\"\n");
    let mut sim = Sim::new(&s).expect("sim");
    sim.add_robot(0, [2.0, 5.0]).expect("spawn");
    for k in 0..10 {
        sim.apply(&[with_wheels(0, k, Wheels { v: 1.0, omega: 0.0 })]);
    }
    let v = sim.frames()[0].drive.expect("unicycle").wheels.v;
    assert!((v - 1.0).abs() < 1e-12, "reached v_max: {v}");
    // A point-style output (no wheels) and then none at all: it decelerates at a_max.
    sim.apply(&[output(0, 10, [1.0, 0.0], broadcast(0.0, [1.0, 0.0], 2.4))]);
    let v = sim.frames()[0].drive.expect("unicycle").wheels.v;
    assert!((v - 0.9).abs() < 1e-12, "{v}");
    for _ in 0..20 {
        sim.apply(&[]);
    }
    let v = sim.frames()[0].drive.expect("unicycle").wheels.v;
    assert_eq!(v, 0.0);
}

#[test]
fn a_unicycles_disc_stops_at_a_wall_it_may_still_turn() {
    // Radius 0.3: the body at x = 9.6 touches x = 9.9; the wall of the bounds is x = 10.
    let s = arena(
        10.0,
        10.0,
        &[[9.6, 5.0]],
        "model = \"unicycle\"\n[robots.unicycle]\nradius = 0.3\nmax_accel = 1000.0\n",
    );
    let mut sim = Sim::new(&s).expect("sim");
    sim.add_robot(0, [9.6, 5.0]).expect("spawn");
    // 0.05 s at 1 m/s: 0.05 m east, the rim would reach 9.95 — free.
    sim.apply(&[with_wheels(0, 0, Wheels { v: 1.0, omega: 0.0 })]);
    let f = &sim.frames()[0];
    assert!((f.position[0] - 9.65).abs() < 1e-12, "{:?}", f.position);
    assert_eq!(sim.metrics().collisions, 0);
    // More: the rim would pass x = 10 — blocked, counted, v = 0.
    for k in 1..4 {
        sim.apply(&[with_wheels(0, k, Wheels { v: 1.0, omega: 0.0 })]);
    }
    let f = &sim.frames()[0];
    let at = f.position;
    assert!(at[0] + 0.3 <= 10.0, "{at:?}");
    assert!(sim.metrics().collisions >= 1);
    assert_eq!(f.drive.expect("unicycle").wheels.v, 0.0);
    // Turning in place moves no part of the disc outward: allowed.
    sim.apply(&[with_wheels(0, 4, Wheels { v: 0.0, omega: 2.0 })]);
    let f = &sim.frames()[0];
    let d = f.drive.expect("unicycle");
    assert_eq!(f.position, at);
    assert!(
        d.heading > 0.0 && d.wheels.omega > 0.0,
        "turned in place: {d:?}"
    );
}

#[test]
fn a_point_world_is_unchanged_by_the_unicycle_code() {
    // Without robots.model the frame has no drive reading and the body moves as before.
    let s = arena(10.0, 10.0, &[[2.0, 5.0]], "");
    let mut sim = Sim::new(&s).expect("sim");
    lenient(&mut sim);
    sim.add_robot(0, [2.0, 5.0]).expect("spawn");
    assert_eq!(sim.frames()[0].drive, None);
    sim.apply(&[output(0, 0, [1.0, 0.5], broadcast(0.0, [1.0, 0.5], 2.4))]);
    let f = &sim.frames()[0];
    assert_eq!(f.position, [2.0 + 1.0 * 0.05, 5.0 + 0.5 * 0.05]);
    assert!(sim.headings().is_empty());
}

#[test]
fn the_scan_turns_with_the_heading_is_noisy_and_replays() {
    // A wall 0.5 m east; R_s 0.8. The scan's beam 0 points along the heading (π/2: north),
    // so the beam toward the wall is beam 27 of 36 (−90°).
    let extra = "model = \"unicycle\"\nheading = 1.5707963267948966\n\
                 [sensing]\nmodel = \"scan\"\nrange_noise = 0.01\n";
    let s = arena(10.0, 10.0, &[[9.5, 5.0]], extra);
    let mut sim = Sim::new(&s).expect("sim");
    sim.add_robot(0, [9.5, 5.0]).expect("spawn");
    let f = sim.frames();
    let east: Vec<_> = f[0]
        .obstacles
        .iter()
        .filter(|o| o.bearing.cos() > 0.999)
        .collect();
    assert_eq!(east.len(), 1, "{:?}", f[0].obstacles);
    let e = east[0];
    assert!((e.range - 0.5).abs() < 0.05, "within 5σ: {e:?}");
    assert!(e.range != 0.5, "noisy");
    // Every return lies within R_s, and a second world of the same seed sees the same.
    assert!(f[0].obstacles.iter().all(|o| o.range <= 0.8 + 0.05));
    let mut again = Sim::new(&s).expect("sim");
    again.add_robot(0, [9.5, 5.0]).expect("spawn");
    assert_eq!(again.frames()[0].obstacles, f[0].obstacles);
    // Without noise the scan hits exactly where the fan does, at rotated bearings.
    let exact = arena(10.0, 10.0, &[[9.5, 5.0]], "[sensing]\nmodel = \"scan\"\n");
    let mut sim = Sim::new(&exact).expect("sim");
    sim.add_robot(0, [9.5, 5.0]).expect("spawn");
    let fan = arena(10.0, 10.0, &[[9.5, 5.0]], "");
    let mut fsim = Sim::new(&fan).expect("sim");
    fsim.add_robot(0, [9.5, 5.0]).expect("spawn");
    assert_eq!(sim.frames()[0].obstacles, fsim.frames()[0].obstacles);
}

#[test]
fn the_frames_scan_turns_with_the_body() {
    // Four beams from the heading: turned by 0.3 rad, beam 0 meets the east wall 0.5 m
    // away at 0.5 / cos 0.3 and bearing 0.3; from a heading of 0 it would meet it at
    // 0.5 m, bearing 0.
    let turned = |heading: f64| {
        let s = arena(
            10.0,
            10.0,
            &[[9.5, 5.0]],
            &format!(
                "model = \"unicycle\"\nheading = {heading:?}\n[sensing]\nmodel = \"scan\"\nrays = 4\n"
            ),
        );
        let mut sim = Sim::new(&s).expect("sim");
        sim.add_robot(0, [9.5, 5.0]).expect("spawn");
        sim.frames()[0].obstacles.clone()
    };
    let o = turned(0.3);
    assert_eq!(o.len(), 1, "{o:?}");
    assert!((o[0].bearing - 0.3).abs() < 1e-12, "{o:?}");
    assert!((o[0].range - 0.5 / 0.3f64.cos()).abs() < 1e-9, "{o:?}");
    // Control: facing east, the same beam is straight at the wall.
    let o = turned(0.0);
    assert_eq!(o.len(), 1, "{o:?}");
    assert!(
        o[0].bearing.abs() < 1e-12 && (o[0].range - 0.5).abs() < 1e-9,
        "{o:?}"
    );
}

#[test]
fn a_short_scanner_loses_the_far_returns() {
    let s = arena(
        10.0,
        10.0,
        &[[9.5, 5.0]],
        "[sensing]\nmodel = \"scan\"\nmax_range = 0.52\n",
    );
    let mut sim = Sim::new(&s).expect("sim");
    sim.add_robot(0, [9.5, 5.0]).expect("spawn");
    let f = sim.frames();
    // Only beams within ~16° of east reach the wall within 0.52 m.
    assert!(!f[0].obstacles.is_empty());
    assert!(f[0].obstacles.len() < 11, "{:?}", f[0].obstacles);
    assert!(f[0].obstacles.iter().all(|o| o.range <= 0.52));
}

#[test]
fn a_ros2_reading_gives_pose_odometry_and_a_scan_that_sees_the_other_bodies() {
    // Robot 0 faces +y; robot 1 sits 1 m ahead of it, robot 2 (a point) 0.5 m to its
    // right. R_s = 0.8 (the arena's default fan): the laser reaches 0.8 m.
    let s = arena(
        10.0,
        10.0,
        &[[5.0, 5.0], [5.0, 5.7], [5.5, 5.0]],
        "model = \"unicycle\"\nheading = 1.5707963267948966\n\
         [[robots.bodies]]\nids = [2]\nmodel = \"point\"\n",
    );
    let mut sim = Sim::new(&s).expect("sim");
    for (id, p) in [(0, [5.0, 5.0]), (1, [5.0, 5.7]), (2, [5.5, 5.0])] {
        sim.add_robot(id, p).expect("spawn");
    }
    let r = sim.readings();
    assert_eq!(r.iter().map(|b| b.id).collect::<Vec<_>>(), vec![0, 1, 2]);
    let r0 = &r[0];
    assert_eq!(r0.position, [5.0, 5.0]);
    assert!((r0.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    let beams = sim.laser_beams() as usize;
    assert_eq!(r0.ranges.len(), beams);
    // Beam 0 looks along the heading, at robot 1's rim 0.6 m away (radius 0.1).
    assert!((r0.ranges[0] - 0.6).abs() < 1e-9, "{:?}", &r0.ranges[..3]);
    // A point body has no disc: the beam toward robot 2 (3/4 of a turn on) is empty,
    // as is every beam that meets neither a body nor a wall within reach.
    assert!(r0.ranges[3 * beams / 4].is_infinite());
    let returns = r0.ranges.iter().filter(|x| x.is_finite()).count();
    assert!(returns >= 1 && returns < beams / 4, "{returns} returns");
    // The frames' obstacle points stay the thesis's: no body is an obstacle there.
    assert!(sim.frames()[0].obstacles.is_empty());
}

#[test]
fn a_turning_unicycle_measures_rel_vel_against_its_steered_point() {
    // Robot 0 turns in place beside robot 1, which broadcasts v_j = 0: its axle centre
    // stands still, its steered point ahead of the axle moves (U2), and rel_vel is
    // v_j − ṗ, not v_j − 0.
    let s = arena(
        10.0,
        10.0,
        &[[5.0, 5.0], [6.0, 5.0]],
        "model = \"unicycle\"\n",
    );
    let body = s.body_of(0).expect("a unicycle");
    let mut sim = Sim::new(&s).expect("sim");
    sim.add_robot(0, [5.0, 5.0]).expect("spawn");
    sim.add_robot(1, [6.0, 5.0]).expect("spawn");
    let mut turn = with_wheels(0, 0, Wheels { v: 0.0, omega: 1.0 });
    turn.broadcast = broadcast(1.0, [0.0, 0.0], 2.4);
    let mut still = with_wheels(1, 0, Wheels::default());
    still.broadcast = broadcast(1.0, [0.0, 0.0], 2.4);
    sim.apply(&[turn, still]);
    let f = &sim.frames()[0];
    let d = f.drive.expect("unicycle");
    assert!(d.wheels.omega > 0.0 && d.wheels.v == 0.0, "{d:?}");
    assert!(
        f.velocity[0].hypot(f.velocity[1]) < 1e-12,
        "the axle stands"
    );
    let p_dot = body.point_velocity(d.heading, d.wheels);
    assert!(p_dot[0].hypot(p_dot[1]) > 1e-3, "{p_dot:?}");
    assert_eq!(f.neighbors.len(), 1, "{:?}", f.neighbors);
    let rel = f.neighbors[0].rel_vel;
    assert!(
        (rel.x + p_dot[0]).abs() < 1e-12 && (rel.y + p_dot[1]).abs() < 1e-12,
        "rel_vel {rel:?}, ṗ {p_dot:?}"
    );
}

#[test]
fn a_world_without_relay_keeps_the_broadcasts_for_the_statistics_only() {
    let s = arena(
        10.0,
        10.0,
        &[[5.0, 5.0], [6.0, 5.0]],
        "model = \"unicycle\"\n",
    );
    let run = |sim: Sim| {
        let mut sim = sim;
        sim.add_robot(0, [5.0, 5.0]).expect("spawn");
        sim.add_robot(1, [6.0, 5.0]).expect("spawn");
        let w = Wheels { v: 0.0, omega: 0.0 };
        let mut a = with_wheels(0, 0, w);
        a.broadcast = broadcast(3.0, [0.0, 0.0], 2.4);
        let mut b = with_wheels(1, 0, w);
        b.broadcast = broadcast(5.0, [0.0, 0.0], 2.4);
        sim.apply(&[a, b]);
        sim
    };
    // Control: the simulated radio delivers each to the other.
    let relayed = run(Sim::new(&s).expect("sim"));
    assert_eq!(relayed.frames()[0].neighbors.len(), 1);
    assert_eq!(relayed.metrics().delivered, 2);
    let direct = run(Sim::new(&s).expect("sim").without_relay());
    assert!(direct.frames().iter().all(|f| f.neighbors.is_empty()));
    let m = direct.metrics();
    assert_eq!((m.delivered, m.dropped), (0, 0));
    // The densities the robots broadcast (3 and 5) are the statistics' either way.
    assert_eq!(m.mean_density, relayed.metrics().mean_density);
    assert!((m.mean_density - 4.0).abs() < 1e-12, "{}", m.mean_density);
}

#[test]
fn a_disc_body_senses_r_s_beyond_its_rim() {
    // The east wall 0.85 m from the centre: beyond R_s = 0.8 for a point, within
    // R_s + r = 0.9 for a disc of 0.1 m (its robot takes the clearance from the rim).
    let at = [9.15, 5.0];
    let east = |extra: &str| {
        let s = arena(10.0, 10.0, &[at], extra);
        let mut sim = Sim::new(&s).expect("sim");
        sim.add_robot(0, at).expect("spawn");
        let f = sim.frames();
        f[0].obstacles
            .iter()
            .filter(|o| o.bearing.cos() > 0.999)
            .map(|o| o.range)
            .collect::<Vec<f64>>()
    };
    let disc = "model = \"unicycle\"\n[robots.unicycle]\nradius = 0.1\n";
    for sensing in ["", "[sensing]\nmodel = \"scan\"\n"] {
        let d = east(&format!("{disc}{sensing}"));
        assert_eq!(d.len(), 1, "{sensing}: {d:?}");
        assert!((d[0] - 0.85).abs() < 1e-9, "{sensing}: {d:?}");
        // Controls: a point there, and a disc of radius 0, sense nothing east.
        assert!(east(sensing).is_empty(), "{sensing}: a point body");
        let zero = format!("model = \"unicycle\"\n[robots.unicycle]\nradius = 0.0\n{sensing}");
        assert!(east(&zero).is_empty(), "{sensing}: a zero-radius disc");
    }
    // A scanner given a shorter reach keeps it: 0.82 m does not reach the wall.
    let short = format!("{disc}[sensing]\nmodel = \"scan\"\nmax_range = 0.82\n");
    assert!(east(&short).is_empty());
}
