//! A uniform-grid index of points for range queries, so neighbour search is O(n·k)
//! rather than O(n²). Deterministic: cells are kept in a sorted Vec (no hash-map
//! iteration) and query results come back sorted by point index.

use rayon::slice::ParallelSliceMut;

/// Points bucketed by square cells.
#[derive(Debug, Clone)]
pub struct SpatialIndex {
    cell: f64,
    /// (cell x, cell y, point index), sorted.
    entries: Vec<(i64, i64, usize)>,
    points: Vec<[f64; 2]>,
}

impl SpatialIndex {
    /// Index `points` with cells of size `cell` (use the largest query radius).
    pub fn new(points: &[[f64; 2]], cell: f64) -> SpatialIndex {
        let cell = if cell.is_finite() && cell > 0.0 {
            cell
        } else {
            1.0
        };
        let mut entries: Vec<(i64, i64, usize)> = points
            .iter()
            .enumerate()
            .map(|(k, p)| {
                (
                    (p[0] / cell).floor() as i64,
                    (p[1] / cell).floor() as i64,
                    k,
                )
            })
            .collect();
        // Every entry is distinct (its point index), so any sort gives this order.
        entries.par_sort_unstable();
        SpatialIndex {
            cell,
            entries,
            points: points.to_vec(),
        }
    }

    /// Indices of the points within `radius` of `p` (closed), sorted.
    pub fn within(&self, p: [f64; 2], radius: f64) -> Vec<usize> {
        let mut out = Vec::new();
        self.for_each_within(p, radius, |k| out.push(k));
        out.sort_unstable();
        out
    }

    /// Call `f` with the index of every point within `radius` of `p` (closed), in cell
    /// order (unsorted): the points of [`SpatialIndex::within`], without its sort, for a
    /// caller whose result does not depend on the order.
    pub fn for_each_within(&self, p: [f64; 2], radius: f64, mut f: impl FnMut(usize)) {
        if !(radius >= 0.0 && p[0].is_finite() && p[1].is_finite()) {
            return;
        }
        let r2 = radius * radius;
        let cx0 = ((p[0] - radius) / self.cell).floor() as i64;
        let cx1 = ((p[0] + radius) / self.cell).floor() as i64;
        let cy0 = ((p[1] - radius) / self.cell).floor() as i64;
        let cy1 = ((p[1] + radius) / self.cell).floor() as i64;
        for cx in cx0..=cx1 {
            // The cells (cx, cy0..=cy1) are one run of the sorted entries.
            let lo = self.entries.partition_point(|e| (e.0, e.1) < (cx, cy0));
            for e in self.entries[lo..]
                .iter()
                .take_while(|e| e.0 == cx && e.1 <= cy1)
            {
                let q = self.points[e.2];
                let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
                if dx * dx + dy * dy <= r2 {
                    f(e.2);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_brute_force() {
        let pts: Vec<[f64; 2]> = (0..200)
            .map(|k| {
                let k = k as f64;
                [(k * 1.37).sin() * 7.0, (k * 0.73).cos() * 5.0 - 1.0]
            })
            .collect();
        let idx = SpatialIndex::new(&pts, 1.5);
        for p in pts.iter().step_by(7) {
            let brute: Vec<usize> = (0..pts.len())
                .filter(|&k| (pts[k][0] - p[0]).hypot(pts[k][1] - p[1]) <= 1.5)
                .collect();
            assert_eq!(idx.within(*p, 1.5), brute);
            let mut any = Vec::new();
            idx.for_each_within(*p, 1.5, |k| any.push(k));
            any.sort_unstable();
            assert_eq!(any, brute);
        }
    }
}
