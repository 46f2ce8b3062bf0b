//! Scenario events: destroyed robots, removed and added obstacles, levelled terrain.

mod common;

use common::{arena, broadcast, lenient, output, scenario_in, temp_dir, write_gray};
use fluidswarm_world::Sim;

fn sim_with(points: &[[f64; 2]], extra: &str) -> Sim {
    let s = arena(10.0, 10.0, points, extra);
    let mut sim = Sim::new(&s).expect("sim");
    for (id, p) in points.iter().enumerate() {
        sim.add_robot(id as u32, *p).expect("spawn");
    }
    sim
}

fn step(sim: &mut Sim, velocities: &[(u32, [f64; 2])]) {
    let tick = sim.tick();
    let outs: Vec<_> = velocities
        .iter()
        .map(|&(id, v)| output(id, tick, v, broadcast(0.0, v, 2.4)))
        .collect();
    sim.apply(&outs);
}

#[test]
fn a_destroy_event_removes_the_robots_in_its_region_at_its_tick() {
    let pts = [[1.0, 1.0], [2.0, 1.0], [2.5, 1.2], [8.0, 8.0]];
    let mut sim = sim_with(
        &pts,
        "[[events]]\nt = 0.1\naction = \"destroy\"\nregion = [0.5, 0.5, 3.0, 3.0]\nmax = 2\n",
    );
    assert!(sim.apply_due_events().is_empty(), "not yet at tick 0");
    step(&mut sim, &[]);
    assert!(sim.apply_due_events().is_empty(), "not yet at tick 1");
    step(&mut sim, &[]);
    let done = sim.apply_due_events();
    assert_eq!(done.len(), 1);
    // The two nearest the region's centre (1.75, 1.75): robots 1 (2,1) and 2 (2.5,1.2).
    assert_eq!(done[0].destroyed, vec![1, 2]);
    assert_eq!(sim.robot_ids(), vec![0, 3]);
    assert_eq!(sim.frames().len(), 2);
    assert!(sim.apply_due_events().is_empty(), "applied once");
}

#[test]
fn a_body_in_an_exit_leaves_the_world_and_one_outside_stays() {
    // The exit is the strip x ≥ 9. Both robots move +x at 4 m/s (0.2 m a tick): robot 0
    // from x = 8.85 into the exit, robot 1 from x = 5 stays west of it.
    let pts = [[8.85, 5.0], [5.0, 5.0]];
    let exit = "[[world.exits]]\nregion = [9.0, 0.0, 10.0, 10.0]\n";
    let run = |extra: &str| {
        let mut sim = sim_with(&pts, extra);
        lenient(&mut sim);
        let mut said = Vec::new();
        for _ in 0..3 {
            said.extend(sim.apply_due_events());
            let ids = sim.robot_ids();
            let v: Vec<(u32, [f64; 2])> = ids.iter().map(|&id| (id, [4.0, 0.0])).collect();
            step(&mut sim, &v);
        }
        said.extend(sim.apply_due_events());
        (sim, said)
    };
    let (sim, said) = run(exit);
    assert_eq!(said.len(), 1, "{said:?}");
    assert_eq!(said[0].action, "exit");
    // Robot 0 reached x = 9.05 in tick 0 and left at the start of tick 1.
    assert_eq!(said[0].tick, 1);
    assert_eq!(said[0].destroyed, vec![0]);
    assert_eq!(sim.robot_ids(), vec![1]);
    assert_eq!(sim.frames().len(), 1);
    assert!(
        (sim.poses()[0].1[0] - 5.6).abs() < 1e-9,
        "{:?}",
        sim.poses()
    );
    // Control: the same moves without the exit keep both bodies (robot 0 at x = 9.45).
    let (sim, said) = run("");
    assert!(said.is_empty(), "{said:?}");
    assert_eq!(sim.robot_ids(), vec![0, 1]);
    assert!(
        (sim.poses()[0].1[0] - 9.45).abs() < 1e-9,
        "{:?}",
        sim.poses()
    );
}

#[test]
fn removing_and_adding_an_obstacle_changes_sensing_and_collisions() {
    // A disc right of robot 0; removed at t = 0, a wall added at t = 0.05.
    let extra = "[[world.obstacles]]\nshape = \"circle\"\ncenter = [5.6, 5.0]\nradius = 0.3\n\
                 [[events]]\nt = 0.0\naction = \"remove_obstacle\"\nobstacle = 0\n\
                 [[events]]\nt = 0.05\naction = \"add_obstacle\"\n\
                 obstacle = { shape = \"segment\", from = [5.2, 4.0], to = [5.2, 6.0] }\n";
    let mut sim = sim_with(&[[5.0, 5.0]], extra);
    lenient(&mut sim);
    let before = sim.frames()[0].obstacles.len();
    assert!(before > 0, "the disc is sensed before the event");
    let done = sim.apply_due_events();
    assert_eq!(done.len(), 1);
    assert!(
        sim.frames()[0].obstacles.is_empty(),
        "nothing within R_s once removed"
    );
    assert!(!sim.occupancy().blocked_at([5.6, 5.0]));
    // Free to move right now.
    step(&mut sim, &[(0, [2.0, 0.0])]);
    assert!((sim.poses()[0].1[0] - 5.1).abs() < 1e-12);
    // The wall appears at tick 1: sensed, and the next move across it is refused.
    assert_eq!(sim.apply_due_events().len(), 1);
    let f = &sim.frames()[0];
    let ahead = f
        .obstacles
        .iter()
        .find(|o| o.bearing == 0.0)
        .expect("wall ahead");
    assert!((ahead.range - 0.1).abs() < 1e-9, "{}", ahead.range);
    let collisions = sim.metrics().collisions;
    step(&mut sim, &[(0, [4.0, 0.0])]);
    assert!(
        (sim.poses()[0].1[0] - 5.1).abs() < 1e-12,
        "blocked by the added wall"
    );
    assert_eq!(sim.metrics().collisions, collisions + 1);
}

#[test]
fn flattening_a_hill_removes_its_slope_obstacles() {
    let tmp = temp_dir("flatten");
    let dir = tmp.path();
    // 40×40 px at 0.25 m: a 10 m square, a steep block in the middle.
    let (w, h) = (40u32, 40u32);
    let gray: Vec<u8> = (0..w * h)
        .map(|k| {
            let (i, j) = (k % w, k / w);
            if (15..25).contains(&i) && (15..25).contains(&j) {
                255
            } else {
                0
            }
        })
        .collect();
    write_gray(&dir.join("hill.png"), w, h, &gray);
    let s = scenario_in(
        "duration = 5.0\n[world]\n[world.terrain]\nimage = \"hill.png\"\nmetres_per_pixel = 0.25\n\
         height_scale = 2.0\n[robots]\ncount = 1\nplacement = { kind = \"list\", points = [[1.0, 1.0]] }\n\
         [[events]]\nt = 0.0\naction = \"flatten\"\nregion = [3.0, 3.0, 7.0, 7.0]\n",
        dir,
    );
    let mut sim = Sim::new(&s).expect("sim");
    let edge = [3.8, 5.0];
    assert!(
        sim.occupancy().blocked_at(edge),
        "the hill's flank is an obstacle"
    );
    assert_eq!(sim.apply_due_events().len(), 1);
    assert!(!sim.occupancy().blocked_at(edge), "levelled");
    assert!(sim.occupancy().is_free([5.0, 5.0]));
    assert_eq!(sim.terrain().map(|t| t.height_at([5.0, 5.0])), Some(0.0));
}

#[test]
fn a_radio_event_changes_loss_and_latency_from_its_tick_on() {
    // Two robots in range; everything lost from t = 0.1 s, back with 2 ticks of latency
    // from t = 0.2 s.
    let pts = [[1.0, 1.0], [2.0, 1.0]];
    let mut sim = sim_with(
        &pts,
        "[[events]]\nt = 0.1\naction = \"radio\"\nloss = 1.0\n\n\
         [[events]]\nt = 0.2\naction = \"radio\"\nloss = 0.0\nlatency_ticks = 2\n",
    );
    let heard = |sim: &Sim| {
        sim.frames()
            .iter()
            .map(|f| f.neighbors.len())
            .sum::<usize>()
    };
    let mut log = Vec::new();
    let mut said = Vec::new();
    for _ in 0..10 {
        said.extend(sim.apply_due_events().into_iter().map(|e| e.detail));
        log.push(heard(&sim));
        step(&mut sim, &[(0, [0.0, 0.0]), (1, [0.0, 0.0])]);
    }
    // Tick 0: nothing sent yet. Ticks 1–2 hear the sends of ticks 0–1. The burst from tick
    // 2 loses the sends of ticks 2–3, so ticks 3–4 hear nothing; from tick 4 the loss is
    // gone but sends arrive 1 + 2 ticks later, so ticks 5–6 hear nothing either.
    assert_eq!(log, vec![0, 2, 2, 0, 0, 0, 0, 2, 2, 2], "{log:?}");
    let m = sim.metrics();
    assert_eq!(m.dropped, 4, "ticks 2 and 3 lost both directions");
    // The values in force, the ones an event left alone included (no Some/None).
    assert_eq!(
        said,
        vec![
            "radio: loss 1, latency 0 ticks, noise σ 0 m",
            "radio: loss 0, latency 2 ticks, noise σ 0 m",
        ]
    );
}
