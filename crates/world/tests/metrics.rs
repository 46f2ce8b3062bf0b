//! Coverage and radio-graph statistics.

mod common;

use std::f64::consts::PI;

use common::{arena, broadcast, lenient, output};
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
    lenient(&mut sim);
    for (k, p) in pts.iter().enumerate() {
        sim.add_robot(k as u32, *p).expect("spawn");
    }
    sim.apply(&[
        output(0, 0, [1.0, 0.0], broadcast(0.5, [1.0, 0.0], 2.4)),
        output(1, 0, [0.0, 0.0], broadcast(1.5, [0.0, 0.0], 2.4)),
    ]);
    assert!(sim.note_late_frame(2));
    assert!(!sim.note_late_frame(9_999), "no body, no late frame");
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
    // Robot 2 is isolated: the per-robot statistics are over robots 0 and 1 only.
    assert!((m.mean_neighbor_distance - 0.95).abs() < 1e-12);
    assert!(m.neighbor_distance_std.abs() < 1e-12);
    assert!((m.nearest_spacing - 0.95).abs() < 1e-12);
    assert!(m.nearest_spacing_std.abs() < 1e-12);
    assert_eq!(m.late_frames, 1);
    assert_eq!(m.delivered, 2);
    assert!(m.coverage_m2 > 2.0 * PI * 0.64 && m.coverage_m2 < 3.0 * PI * 0.64);
}

fn near(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

/// A centre robot and a hexagonal ring of 6 around it at spacing `a` (the ring's side is
/// `a` too).
fn hexagon(a: f64) -> Vec<[f64; 2]> {
    let mut pts = vec![[5.0, 5.0]];
    for k in 0..6 {
        let phi = f64::from(k) * PI / 3.0;
        pts.push([5.0 + a * phi.cos(), 5.0 + a * phi.sin()]);
    }
    pts
}

#[test]
fn hexagon_with_only_the_first_ring_in_range() {
    // a < R_c < √3·a: the 12 edges (6 spokes, 6 ring sides) all have length a.
    let a = 0.8;
    let g = radio_graph(&hexagon(a), &[1.5 * a; 7]);
    assert_eq!(g.components, 1);
    assert!(near(g.mean_neighbors, 24.0 / 7.0));
    assert!(near(g.mean_separation, a));
    // The pair std is √(E[d²] − mean²): rounding of ~1e-16 in the difference shows as
    // ~1e-8 after the root. The per-robot statistics are computed in two passes.
    assert!(g.separation_std < 1e-7, "{}", g.separation_std);
    assert!(near(g.mean_neighbor_distance, a));
    assert!(g.neighbor_distance_std < 1e-12);
    assert!(near(g.nearest_spacing, a));
    assert!(g.nearest_spacing_std < 1e-12);
}

#[test]
fn hexagon_with_the_second_ring_in_range() {
    // √3·a < R_c < 2a: the ring robots also hear their second neighbours on the ring
    // (√3·a away), not the opposite one (2a).
    let a = 0.8;
    let s3 = 3f64.sqrt();
    let g = radio_graph(&hexagon(a), &[1.9 * a; 7]);
    assert_eq!(g.components, 1);
    // 12 edges of length a, 6 of length √3·a.
    assert!(near(g.mean_neighbors, 36.0 / 7.0));
    // Pairs: mean (12 + 6√3)a/18 = (2 + √3)a/3; E[d²] = (12 + 18)a²/18 = 5a²/3, so
    // var = (8 − 4√3)a²/9 and std = 2√(2 − √3)·a/3 = (√6 − √2)a/3 (≈ 28 % of the mean).
    assert!(near(g.mean_separation, (2.0 + s3) * a / 3.0));
    assert!(near(
        g.separation_std,
        (6f64.sqrt() - 2f64.sqrt()) * a / 3.0
    ));
    // Per robot: the centre has r̄ = a (six spokes); a ring robot has the centre and two
    // ring sides at a and two at √3·a, so r̄ = (3 + 2√3)a/5.
    let r_ring = (3.0 + 2.0 * s3) * a / 5.0;
    let mean = (a + 6.0 * r_ring) / 7.0;
    assert!(near(mean, (23.0 + 12.0 * s3) * a / 35.0));
    assert!(near(g.mean_neighbor_distance, mean));
    // Two values with weights 1/7 and 6/7: std = |r_ring − a|·√(1/7 · 6/7)
    // = 2(√3 − 1)√6·a/35.
    let std = 2.0 * (s3 - 1.0) * 6f64.sqrt() * a / 35.0;
    assert!(near(g.neighbor_distance_std, std));
    // Everyone's nearest neighbour is a away.
    assert!(near(g.nearest_spacing, a));
    assert!(g.nearest_spacing_std < 1e-12);
}

#[test]
fn line_of_three_at_unequal_spacing() {
    // 0 —1— 1 ——2—— 2; R_c = 2.5 links 0–1 (1) and 1–2 (2) but not 0–2 (3).
    let pts = [[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]];
    let g = radio_graph(&pts, &[2.5; 3]);
    assert_eq!(g.components, 1);
    assert!(near(g.mean_neighbors, 4.0 / 3.0));
    // Pairs 1 and 2.
    assert!(near(g.mean_separation, 1.5));
    assert!(near(g.separation_std, 0.5));
    // r̄ = 1, 1.5, 2: mean 1.5, var (0.25 + 0 + 0.25)/3 = 1/6.
    assert!(near(g.mean_neighbor_distance, 1.5));
    assert!(near(g.neighbor_distance_std, (1.0f64 / 6.0).sqrt()));
    // Nearest = 1, 1, 2: mean 4/3, deviations −1/3, −1/3, 2/3, var 2/9.
    assert!(near(g.nearest_spacing, 4.0 / 3.0));
    assert!(near(g.nearest_spacing_std, 2f64.sqrt() / 3.0));
}

#[test]
fn isolated_robots_are_left_out_of_the_per_robot_statistics() {
    let line = [[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]];
    let alone = radio_graph(&line, &[2.5; 3]);
    // A far robot, and one 1.5 from robot 2 whose own R_c (1.0) is too short to link:
    // both isolated.
    let pts = [line[0], line[1], line[2], [9.0, 9.0], [4.5, 0.0]];
    let g = radio_graph(&pts, &[2.5, 2.5, 2.5, 2.5, 1.0]);
    assert_eq!(g.components, 3);
    assert!(near(g.mean_neighbors, 4.0 / 5.0), "counted over all robots");
    assert_eq!(g.mean_separation, alone.mean_separation);
    assert_eq!(g.separation_std, alone.separation_std);
    assert_eq!(g.mean_neighbor_distance, alone.mean_neighbor_distance);
    assert_eq!(g.neighbor_distance_std, alone.neighbor_distance_std);
    assert_eq!(g.nearest_spacing, alone.nearest_spacing);
    assert_eq!(g.nearest_spacing_std, alone.nearest_spacing_std);
    assert!(near(g.mean_neighbor_distance, 1.5));
    assert!(near(g.nearest_spacing, 4.0 / 3.0));
    // Nobody linked: every separation statistic is 0, not NaN.
    for g in [
        radio_graph(&[[0.0, 0.0], [5.0, 5.0]], &[1.0; 2]),
        radio_graph(&[[0.0, 0.0]], &[1.0]),
        radio_graph(&[], &[]),
    ] {
        assert_eq!(
            [
                g.mean_separation,
                g.separation_std,
                g.mean_neighbor_distance,
                g.neighbor_distance_std,
                g.nearest_spacing,
                g.nearest_spacing_std
            ],
            [0.0; 6]
        );
    }
}

#[test]
fn per_robot_statistics_do_not_depend_on_the_input_order() {
    let mut pts = hexagon(0.8);
    pts.extend([[6.5, 5.2], [3.1, 4.4], [7.9, 7.9]]);
    let radii = [1.5; 10];
    let g = radio_graph(&pts, &radii);
    pts.reverse();
    let r = radio_graph(&pts, &radii);
    assert_eq!(g.components, r.components);
    for (x, y) in [
        (g.mean_separation, r.mean_separation),
        (g.separation_std, r.separation_std),
        (g.mean_neighbor_distance, r.mean_neighbor_distance),
        (g.neighbor_distance_std, r.neighbor_distance_std),
        (g.nearest_spacing, r.nearest_spacing),
        (g.nearest_spacing_std, r.nearest_spacing_std),
    ] {
        assert!(near(x, y), "{x} vs {y}");
    }
    // Same input, same bits.
    assert_eq!(radio_graph(&pts, &radii), r);
}
