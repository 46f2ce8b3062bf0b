//! The ray-fan sensor and blocked moves.

mod common;

use std::f64::consts::{FRAC_PI_2, PI};

use common::{arena, broadcast, lenient, output};
use fluidswarm_world::Sim;

#[test]
fn ray_fan_sees_a_wall_half_a_metre_away_and_nothing_beyond_rs() {
    // R_s = 0.8 (default), 36 rays; the east wall of the bounds 0.5 m away.
    let s = arena(10.0, 10.0, &[[9.5, 5.0]], "");
    let mut sim = Sim::new(&s).expect("sim");
    sim.add_robot(0, [9.5, 5.0]).expect("spawn");
    let f = &sim.frames()[0];
    assert!(!f.obstacles.is_empty());
    let ahead = f
        .obstacles
        .iter()
        .find(|o| o.bearing == 0.0)
        .expect("ray along +x");
    assert!((ahead.range - 0.5).abs() < 1e-12, "{}", ahead.range);
    for o in &f.obstacles {
        assert!(o.range <= 0.8, "beyond R_s: {o:?}");
        // Only the east wall is within R_s: every hit lies on x = 10.
        let hit_x = 9.5 + o.range * o.bearing.cos();
        assert!((hit_x - 10.0).abs() < 1e-9, "{o:?}");
        assert!(o.bearing.cos() > 0.0);
    }
    // Rays at ±10°, ±20°, ±30° reach the wall within 0.8 m (0.5/cos 50° = 0.78 too).
    assert_eq!(f.obstacles.len(), 11, "{:?}", f.obstacles);
}

#[test]
fn open_space_senses_nothing_and_shapes_are_hit_exactly() {
    let s = arena(
        10.0,
        10.0,
        &[[5.0, 5.0]],
        "[[world.obstacles]]\nshape = \"segment\"\nfrom = [4.0, 5.5]\nto = [6.0, 5.5]\n\
         [[world.obstacles]]\nshape = \"circle\"\ncenter = [2.0, 2.0]\nradius = 0.5\n\
         [sensing]\nrays = 4\n",
    );
    let mut sim = Sim::new(&s).expect("sim");
    sim.add_robot(0, [5.0, 5.0]).expect("spawn");
    sim.add_robot(1, [5.0, 8.0]).expect("spawn");
    sim.add_robot(2, [2.0, 3.1]).expect("spawn");
    let frames = sim.frames();
    assert_eq!(frames[0].obstacles.len(), 1);
    let o = frames[0].obstacles[0];
    assert!(
        (o.bearing - FRAC_PI_2).abs() < 1e-12 && (o.range - 0.5).abs() < 1e-12,
        "{o:?}"
    );
    assert!(frames[1].obstacles.is_empty(), "open space");
    // Circle 1.1 − 0.5 = 0.6 m south of robot 2.
    let o = frames[2]
        .obstacles
        .iter()
        .find(|o| (o.bearing - 1.5 * PI).abs() < 1e-12)
        .expect("south");
    assert!((o.range - 0.6).abs() < 1e-9);
}

#[test]
fn moves_into_walls_are_blocked_and_counted() {
    let s = arena(
        10.0,
        10.0,
        &[[9.95, 5.0]],
        "[[world.obstacles]]\nshape = \"segment\"\nfrom = [3.0, 0.0]\nto = [3.0, 10.0]\n",
    );
    let mut sim = Sim::new(&s).expect("sim");
    lenient(&mut sim);
    sim.add_robot(0, [9.95, 5.0]).expect("spawn");
    sim.add_robot(1, [2.98, 5.0]).expect("spawn");
    sim.add_robot(2, [5.0, 5.0]).expect("spawn");
    let b = broadcast(0.0, [0.0, 0.0], 2.4);
    sim.apply(&[
        output(0, 0, [2.0, 0.0], b), // 9.95 → 10.05: out of the walled bounds
        output(1, 0, [2.0, 0.0], b), // 2.98 → 3.08: through the thin wall
        output(2, 0, [2.0, 1.0], b), // free
    ]);
    let poses = sim.poses();
    assert_eq!(poses[0], (0, [9.95, 5.0], [0.0, 0.0]));
    assert_eq!(poses[1], (1, [2.98, 5.0], [0.0, 0.0]));
    assert_eq!(poses[2], (2, [5.1, 5.05], [2.0, 1.0]));
    assert_eq!(sim.metrics().collisions, 2);
    // Non-finite and missing commands: hold still, no collision.
    sim.apply(&[output(2, 1, [f64::NAN, 0.0], b)]);
    assert_eq!(sim.poses()[2], (2, [5.1, 5.05], [0.0, 0.0]));
    assert_eq!(sim.poses()[0].1, [9.95, 5.0]);
    assert_eq!(sim.metrics().collisions, 2);
    // A body never enters an obstacle, whatever it is told.
    for k in 0..200u64 {
        let t = sim.tick();
        let v = [
            ((k as f64) * 0.7).cos() * 4.0,
            ((k as f64) * 1.3).sin() * 4.0,
        ];
        sim.apply(&[
            output(0, t, v, b),
            output(1, t, [4.0, 0.0], b),
            output(2, t, v, b),
        ]);
        for (_, p, _) in sim.poses() {
            assert!(sim.occupancy().is_free(p), "{p:?}");
        }
        assert!(sim.poses()[1].1[0] < 3.0);
    }
}

#[test]
fn spawns_are_checked() {
    let s = arena(
        10.0,
        10.0,
        &[[1.0, 1.0]],
        "[[world.obstacles]]\nshape = \"polygon\"\npoints = [[4.0, 4.0], [6.0, 4.0], [6.0, 6.0], [4.0, 6.0]]\n",
    );
    let mut sim = Sim::new(&s).expect("sim");
    assert!(sim.add_robot(0, [5.0, 5.0]).is_err(), "inside the polygon");
    assert!(sim.add_robot(0, [11.0, 5.0]).is_err(), "out of bounds");
    assert!(sim.add_robot(0, [f64::NAN, 5.0]).is_err());
    sim.add_robot(0, [1.0, 1.0]).expect("free");
    assert!(sim.add_robot(0, [2.0, 2.0]).is_err(), "duplicate");
    sim.add_robot(3, [2.0, 2.0]).expect("free");
    assert_eq!(sim.robot_ids(), vec![0, 3]);
    sim.remove_robot(0);
    assert_eq!(sim.robot_ids(), vec![3]);
    assert_eq!(sim.frames().len(), 1);
    assert_eq!(sim.metrics().robots, 1);
}
