//! Properties over random worlds and commands.

mod common;

use common::{arena, broadcast, output};
use fluidswarm_world::Sim;
use proptest::prelude::*;

fn world(circles: &[(f64, f64, f64)], segments: &[(f64, f64, f64, f64)]) -> String {
    let mut t = String::new();
    for (x, y, r) in circles {
        t += &format!(
            "[[world.obstacles]]\nshape = \"circle\"\ncenter = [{x:?}, {y:?}]\nradius = {r:?}\n"
        );
    }
    for (a, b, c, d) in segments {
        t += &format!("[[world.obstacles]]\nshape = \"segment\"\nfrom = [{a:?}, {b:?}]\nto = [{c:?}, {d:?}]\n");
    }
    t
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Whatever the robots command, no body ever stands in an obstacle or outside the
    /// walls, every sensed point is within (0, R_s], and frames are a pure function of
    /// the state.
    #[test]
    fn bodies_never_enter_obstacles(
        circles in proptest::collection::vec((1.0f64..9.0, 1.0f64..9.0, 0.2f64..1.0), 0..4),
        segments in proptest::collection::vec((0.5f64..9.5, 0.5f64..9.5, 0.5f64..9.5, 0.5f64..9.5), 0..4),
        cmds in proptest::collection::vec((-6.0f64..6.0, -6.0f64..6.0), 60),
    ) {
        let spawns = [[0.25, 0.25], [9.75, 9.75], [0.25, 9.75]];
        let s = arena(10.0, 10.0, &[[0.25, 0.25]], &world(&circles, &segments));
        let mut sim = Sim::new(&s).expect("sim");
        for (k, p) in spawns.iter().enumerate() {
            let _ = sim.add_robot(k as u32, *p);
        }
        for (k, c) in cmds.iter().enumerate() {
            let t = sim.tick();
            let outs: Vec<_> = sim
                .robot_ids()
                .iter()
                .map(|&id| {
                    let v = if id % 2 == 0 { [c.0, c.1] } else { [c.1, -c.0] };
                    output(id, t, v, broadcast(k as f64, v, 2.4))
                })
                .collect();
            let frames = sim.frames();
            prop_assert_eq!(&frames, &sim.frames());
            for f in &frames {
                for o in &f.obstacles {
                    prop_assert!(o.range > 0.0 && o.range <= 0.8, "{:?}", o);
                }
            }
            sim.apply(&outs);
            for (_, p, _) in sim.poses() {
                prop_assert!(sim.occupancy().is_free(p), "{:?}", p);
            }
        }
    }
}
