//! Coverage and radio-graph statistics.

mod common;

use std::f64::consts::PI;

use common::{arena, broadcast, output};
use fluidswarm_world::metrics::{coverage_m2, radio_graph};
use fluidswarm_world::{Occupancy, Sim};

fn open() -> Occupancy {
    Occupancy::new([0.0, 0.0, 10.0, 10.0], true, None, 50.0, vec![]).expect("occupancy")
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b
}

#[test]
fn one_disc_in_open_space() {
    let c = coverage_m2(&open(), &[[5.0, 5.0]], 0.8);
    assert!(close(c, PI * 0.64, 0.02), "{c}");
    // Off-lattice centre too.
    let c = coverage_m2(&open(), &[[5.013, 4.977]], 0.8);
    assert!(close(c, PI * 0.64, 0.02), "{c}");
}

#[test]
fn coincident_discs_count_once_disjoint_twice() {
    let one = coverage_m2(&open(), &[[5.0, 5.0]], 0.8);
    assert_eq!(coverage_m2(&open(), &[[5.0, 5.0], [5.0, 5.0]], 0.8), one);
    let two = coverage_m2(&open(), &[[2.0, 2.0], [7.0, 7.0]], 0.8);
    assert!(close(two, 2.0 * PI * 0.64, 0.02), "{two}");
    // Half-overlapping: the union, not the sum.
    let lens = coverage_m2(&open(), &[[5.0, 5.0], [5.8, 5.0]], 0.8);
    let d = 0.8f64;
    let overlap = 2.0 * 0.64 * (d / 1.6).acos() - d / 2.0 * (4.0 * 0.64 - d * d).sqrt();
    assert!(close(lens, 2.0 * PI * 0.64 - overlap, 0.02), "{lens}");
}

#[test]
fn coverage_is_clipped_by_walls_and_obstacles() {
    // Disc 0.3 m from the west wall: the circular segment beyond x = 0 is cut off.
    let r: f64 = 0.8;
    let d: f64 = 0.3;
    let segment = r * r * (d / r).acos() - d * (r * r - d * d).sqrt();
    let c = coverage_m2(&open(), &[[0.3, 5.0]], r);
    assert!(close(c, PI * r * r - segment, 0.02), "{c}");
    // A solid block covering the disc's east half.
    let occ = Occupancy::new(
        [0.0, 0.0, 10.0, 10.0],
        true,
        None,
        50.0,
        vec![fluidswarm_world::geometry::Shape::Polygon {
            points: vec![[5.0, 3.0], [8.0, 3.0], [8.0, 7.0], [5.0, 7.0]],
        }],
    )
    .expect("occupancy");
    let c = coverage_m2(&occ, &[[5.0, 5.0]], r);
    assert!(close(c, PI * r * r / 2.0, 0.03), "{c}");
}

#[test]
fn components_of_the_radio_graph() {
    let a = [[1.0, 1.0], [2.0, 1.0], [1.5, 2.0]];
    let b = [[8.0, 8.0], [9.0, 8.0]];
    let pts: Vec<[f64; 2]> = a.iter().chain(b.iter()).copied().collect();
    let g = radio_graph(&pts, &[2.4; 5]);
    assert_eq!(g.components, 2);
    // Pairs: 3 in cluster a, 1 in cluster b.
    assert!((g.mean_neighbors - 8.0 / 5.0).abs() < 1e-12);
    let ds = [1.0, 1.118_033_988_749_895, 1.118_033_988_749_895, 1.0];
    let mean = ds.iter().sum::<f64>() / 4.0;
    assert!((g.mean_separation - mean).abs() < 1e-12);
    let std = (ds.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / 4.0).sqrt();
    assert!((g.separation_std - std).abs() < 1e-9);
    // The edge needs both ranges: a short-range robot splits the graph.
    let g = radio_graph(&[[0.0, 0.0], [2.0, 0.0]], &[2.4, 1.5]);
    assert_eq!(g.components, 2);
    assert_eq!(radio_graph(&pts, &[100.0; 5]).components, 1);
    assert_eq!(radio_graph(&[], &[]).components, 0);
}

#[test]
fn sim_metrics_sample() {
    let pts = [[1.0, 1.0], [2.0, 1.0], [8.0, 8.0]];
    let mut sim = Sim::new(&arena(10.0, 10.0, &pts, "")).expect("sim");
    for (k, p) in pts.iter().enumerate() {
        sim.add_robot(k as u32, *p).expect("spawn");
    }
    sim.apply(&[
        output(0, 0, [1.0, 0.0], broadcast(0.5, [1.0, 0.0], 2.4)),
        output(1, 0, [0.0, 0.0], broadcast(1.5, [0.0, 0.0], 2.4)),
    ]);
    sim.note_late_frame();
    let m = sim.metrics();
    assert_eq!(m.tick, 1);
    assert!((m.t - 0.05).abs() < 1e-12);
    assert_eq!(m.robots, 3);
    assert_eq!(m.components, 2);
    assert!((m.mean_speed - 1.0 / 3.0).abs() < 1e-12);
    assert!(
        (m.mean_density - 1.0).abs() < 1e-12,
        "over the robots that broadcast"
    );
    assert!((m.mean_separation - 0.95).abs() < 1e-12);
    assert_eq!(m.late_frames, 1);
    assert_eq!(m.delivered, 2);
    assert!(m.coverage_m2 > 2.0 * PI * 0.64 && m.coverage_m2 < 3.0 * PI * 0.64);
}
