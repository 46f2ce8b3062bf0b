//! Swarm statistics (the simulator's "Statistics" pane, Ch. 5.1.1 d; the thesis's figures
//! plot coverage, mean speed, mean density and separation over time).
//!
//! - coverage: area of the union of the robots' R_s discs within free space, clipped to
//!   the bounds, rasterised on cells of at most [`MAX_COVERAGE_CELL`] (a cell counts when
//!   its centre is covered and the obstacle grid says it is free); only cells inside the
//!   discs' bounding boxes are visited;
//! - radio graph: an edge between i and j when d_ij ≤ min(R_c,i, R_c,j) — both can hear
//!   each other. Separation statistics, neighbour counts and components use that edge.
//!
//! Three separation statistics, because pairs within R_c mix the first and second lattice
//! rings of a settled swarm, so the pair statistic spreads widely even on a perfect lattice
//! (hexagonal, spacing a, √3·a < R_c < 2a: std ≈ 28 % of the mean; 21.6 % measured at
//! R_d = 1.0 m in docs/experiments.md):
//! - pair separation (`mean_separation`, `separation_std`): over all edges of the graph;
//! - per-robot mean neighbour distance (`mean_neighbor_distance`, `neighbor_distance_std`):
//!   r̄_i = mean distance from robot i to its graph neighbours, then mean and population
//!   std of r̄_i over the robots with at least one neighbour;
//! - nearest-neighbour spacing (`nearest_spacing`, `nearest_spacing_std`): distance from
//!   each robot to its nearest graph neighbour, then mean and population std over the
//!   robots with at least one neighbour.
//!
//! Isolated robots are left out of the per-robot statistics; means over empty sets are 0.

use rayon::prelude::*;

use crate::occupancy::Occupancy;
use crate::spatial::SpatialIndex;

/// Largest coverage cell [m].
pub const MAX_COVERAGE_CELL: f64 = 0.05;

/// Area [m²] of the union of discs of `radius` around `centres` that is free space inside
/// the bounds.
pub fn coverage_m2(occ: &Occupancy, centres: &[[f64; 2]], radius: f64) -> f64 {
    if !(radius.is_finite() && radius > 0.0) || centres.is_empty() {
        return 0.0;
    }
    // Subdivide the obstacle grid's cells so coverage cells nest inside them.
    let k = ((occ.cell() / MAX_COVERAGE_CELL) - 1e-9).ceil().max(1.0) as i64;
    let fc = occ.cell() / k as f64;
    let b = occ.bounds();
    let fi0 = (b[0] / fc).floor() as i64;
    let fj0 = (b[1] / fc).floor() as i64;
    let nx = ((b[2] / fc).ceil() as i64 - fi0).max(1);
    let ny = ((b[3] / fc).ceil() as i64 - fj0).max(1);
    let r2 = radius * radius;
    // The rows of cells in bands, each band counted on its own: a cell lies in one band,
    // so the count is the same however the rows are split (one band on one thread).
    let bands = (4 * rayon::current_num_threads() as i64).clamp(1, ny);
    let rows = (ny + bands - 1) / bands;
    let count: u64 = (0..bands)
        .into_par_iter()
        .map(|band| {
            let (lo, hi) = (band * rows, ((band + 1) * rows).min(ny) - 1);
            band_cells(occ, centres, radius, r2, [fi0, fj0, nx, lo, hi], k, fc)
        })
        .sum();
    count as f64 * fc * fc
}

/// The free covered cells in rows `lo..=hi` of the coverage grid (origin cell
/// (fi0, fj0), `nx` columns, cells of `fc`, `k` to an obstacle cell's side).
fn band_cells(
    occ: &Occupancy,
    centres: &[[f64; 2]],
    radius: f64,
    r2: f64,
    [fi0, fj0, nx, lo, hi]: [i64; 5],
    k: i64,
    fc: f64,
) -> u64 {
    if hi < lo {
        return 0;
    }
    let b = occ.bounds();
    let mut seen = vec![0u64; ((nx * (hi - lo + 1)) as usize).div_ceil(64)];
    let mut count: u64 = 0;
    for c in centres {
        if !(c[0].is_finite() && c[1].is_finite()) {
            continue;
        }
        let gi0 = (((c[0] - radius) / fc).floor() as i64 - fi0).max(0);
        let gi1 = (((c[0] + radius) / fc).floor() as i64 - fi0).min(nx - 1);
        let gj0 = (((c[1] - radius) / fc).floor() as i64 - fj0).max(lo);
        let gj1 = (((c[1] + radius) / fc).floor() as i64 - fj0).min(hi);
        for gj in gj0..=gj1 {
            let y = ((fj0 + gj) as f64 + 0.5) * fc;
            if y < b[1] || y > b[3] {
                continue;
            }
            for gi in gi0..=gi1 {
                let x = ((fi0 + gi) as f64 + 0.5) * fc;
                if x < b[0] || x > b[2] {
                    continue;
                }
                let (dx, dy) = (x - c[0], y - c[1]);
                if dx * dx + dy * dy > r2 {
                    continue;
                }
                let bit = ((gj - lo) * nx + gi) as usize;
                let (w, m) = (bit / 64, 1u64 << (bit % 64));
                if seen[w] & m != 0 {
                    continue;
                }
                seen[w] |= m;
                if !occ.blocked_cell((fi0 + gi).div_euclid(k), (fj0 + gj).div_euclid(k)) {
                    count += 1;
                }
            }
        }
    }
    count
}

/// Statistics of the radio graph.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GraphStats {
    /// Mean distance over connected pairs [m] (0 without pairs).
    pub mean_separation: f64,
    /// Population standard deviation of those distances [m].
    pub separation_std: f64,
    /// Mean over robots with ≥ 1 graph neighbour of r̄_i, the robot's mean distance to its
    /// graph neighbours [m] (0 without such robots).
    pub mean_neighbor_distance: f64,
    /// Population standard deviation of r̄_i over those robots [m].
    pub neighbor_distance_std: f64,
    /// Mean over robots with ≥ 1 graph neighbour of the distance to the nearest graph
    /// neighbour [m] (0 without such robots).
    pub nearest_spacing: f64,
    /// Population standard deviation of those nearest distances [m].
    pub nearest_spacing_std: f64,
    /// Mean number of graph neighbours per robot.
    pub mean_neighbors: f64,
    /// Connected components (isolated robots count one each).
    pub components: u32,
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// Mean and population standard deviation of `xs` (two passes; (0, 0) when empty).
fn mean_std(xs: &[f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (0.0, 0.0);
    }
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, var.max(0.0).sqrt())
}

/// Graph statistics of robots at `positions` with radio ranges `comm_radii`. One pass over
/// the edges (found through a [`SpatialIndex`]) plus O(n) per-robot work.
pub fn radio_graph(positions: &[[f64; 2]], comm_radii: &[f64]) -> GraphStats {
    let n = positions.len().min(comm_radii.len());
    if n == 0 {
        return GraphStats::default();
    }
    let rmax = comm_radii[..n]
        .iter()
        .copied()
        .filter(|r| r.is_finite())
        .fold(0.0, f64::max);
    let index = SpatialIndex::new(&positions[..n], rmax.max(1e-6));
    let mut parent: Vec<usize> = (0..n).collect();
    let (mut sum, mut sum2, mut pairs) = (0.0, 0.0, 0u64);
    // Per robot: sum of distances to its neighbours, their count, the nearest one. Each
    // robot's sum is accumulated in increasing neighbour index order (edges to lower
    // indices come first, from their outer iterations; each robot's edges are sorted).
    let mut nsum = vec![0.0f64; n];
    let mut ncount = vec![0u32; n];
    let mut nmin = vec![f64::INFINITY; n];
    // Each robot's edges to higher indices, (j, d_ij) by increasing j, found in parallel;
    // the sums below take them in the order of one thread.
    let edges: Vec<Vec<(usize, f64)>> = (0..n)
        .into_par_iter()
        .with_min_len(64)
        .map(|i| {
            let mut e = Vec::new();
            index.for_each_within(positions[i], rmax, |j| {
                if j <= i {
                    return;
                }
                let d =
                    (positions[j][0] - positions[i][0]).hypot(positions[j][1] - positions[i][1]);
                if d <= comm_radii[i].min(comm_radii[j]) {
                    e.push((j, d));
                }
            });
            e.sort_unstable_by_key(|&(j, _)| j);
            e
        })
        .collect();
    for (i, e) in edges.iter().enumerate() {
        for &(j, d) in e {
            sum += d;
            sum2 += d * d;
            pairs += 1;
            for k in [i, j] {
                nsum[k] += d;
                ncount[k] += 1;
                nmin[k] = nmin[k].min(d);
            }
            let (a, b) = (find(&mut parent, i), find(&mut parent, j));
            if a != b {
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    let components = (0..n).filter(|&i| find(&mut parent, i) == i).count() as u32;
    let (mean, std) = if pairs > 0 {
        let m = sum / pairs as f64;
        (m, (sum2 / pairs as f64 - m * m).max(0.0).sqrt())
    } else {
        (0.0, 0.0)
    };
    // Robots in index order, isolated ones skipped.
    let linked = || (0..n).filter(|&k| ncount[k] > 0);
    let per_robot: Vec<f64> = linked().map(|k| nsum[k] / f64::from(ncount[k])).collect();
    let nearest: Vec<f64> = linked().map(|k| nmin[k]).collect();
    let (mean_neighbor_distance, neighbor_distance_std) = mean_std(&per_robot);
    let (nearest_spacing, nearest_spacing_std) = mean_std(&nearest);
    GraphStats {
        mean_separation: mean,
        separation_std: std,
        mean_neighbor_distance,
        neighbor_distance_std,
        nearest_spacing,
        nearest_spacing_std,
        mean_neighbors: 2.0 * pairs as f64 / n as f64,
        components,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_statistics_are_the_same_bits_on_any_number_of_threads() {
        // A jittered block with a wall shape through it: covered cells and graph edges
        // on every band and thread.
        let occ = Occupancy::new(
            [0.0, 0.0, 30.0, 30.0],
            true,
            None,
            50.0,
            vec![crate::geometry::Shape::Circle {
                center: [15.0, 15.0],
                radius: 2.0,
            }],
        )
        .expect("world");
        let pts: Vec<[f64; 2]> = (0..900)
            .map(|k| {
                let t = f64::from(k);
                [
                    3.0 + 0.8 * f64::from(k % 30) + 0.3 * (t * 1.37).sin(),
                    3.0 + 0.8 * f64::from(k / 30) + 0.3 * (t * 0.73).cos(),
                ]
            })
            .collect();
        let radii: Vec<f64> = (0..900).map(|k| 2.0 + 0.1 * f64::from(k % 5)).collect();
        let on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            pool.install(|| {
                (
                    coverage_m2(&occ, &pts, 0.8).to_bits(),
                    radio_graph(&pts, &radii),
                )
            })
        };
        let one = on(1);
        assert!(f64::from_bits(one.0) > 100.0 && one.1.mean_neighbors > 5.0);
        for threads in [2, 3, 7] {
            let many = on(threads);
            assert_eq!(many.0, one.0, "coverage on {threads} threads");
            let (a, b) = (many.1, one.1);
            for (x, y) in [
                (a.mean_separation, b.mean_separation),
                (a.separation_std, b.separation_std),
                (a.mean_neighbor_distance, b.mean_neighbor_distance),
                (a.neighbor_distance_std, b.neighbor_distance_std),
                (a.nearest_spacing, b.nearest_spacing),
                (a.nearest_spacing_std, b.nearest_spacing_std),
                (a.mean_neighbors, b.mean_neighbors),
            ] {
                assert_eq!(x.to_bits(), y.to_bits(), "graph on {threads} threads");
            }
            assert_eq!(a.components, b.components);
        }
    }
}
