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
    /// Where each cell's run of `entries` starts, when the cells the points span are few.
    table: Option<CellTable>,
}

/// The start of every cell's run in the sorted entries, over the rectangle of cells the
/// points span: cell (cx, cy) is number (cx − cx0)·ny + (cy − cy0), the entries' order.
#[derive(Debug, Clone)]
struct CellTable {
    cx0: i64,
    cy0: i64,
    /// The last column and row of cells.
    cx1: i64,
    cy1: i64,
    ny: i64,
    /// `start[c]..start[c + 1]` are cell c's entries; one per cell, and one more.
    start: Vec<usize>,
}

/// Most cells of a [`CellTable`] per point (beyond, points spread far apart are looked up
/// by binary search instead).
const CELLS_PER_POINT: i128 = 16;

impl CellTable {
    fn new(entries: &[(i64, i64, usize)]) -> Option<CellTable> {
        let (first, last) = (entries.first()?, entries.last()?);
        let (cy0, cy1) = entries.iter().fold((i64::MAX, i64::MIN), |(lo, hi), e| {
            (lo.min(e.1), hi.max(e.1))
        });
        let nx = i128::from(last.0) - i128::from(first.0) + 1;
        let ny = i128::from(cy1) - i128::from(cy0) + 1;
        if nx * ny > CELLS_PER_POINT * entries.len() as i128 + 1024 {
            return None;
        }
        let (cx0, nx, ny) = (first.0, nx as i64, ny as i64);
        let mut start = vec![0usize; (nx * ny + 1) as usize];
        for e in entries {
            start[((e.0 - cx0) * ny + (e.1 - cy0)) as usize + 1] += 1;
        }
        for c in 1..start.len() {
            start[c] += start[c - 1];
        }
        Some(CellTable {
            cx0,
            cy0,
            cx1: last.0,
            cy1,
            ny,
            start,
        })
    }

    /// The entries of cells (cx, cy0..=cy1), one run; empty outside the table.
    fn column(&self, cx: i64, cy0: i64, cy1: i64) -> std::ops::Range<usize> {
        let (lo, hi) = (cy0.max(self.cy0), cy1.min(self.cy1));
        if cx < self.cx0 || cx > self.cx1 || lo > hi {
            return 0..0;
        }
        let at = |cy: i64| ((cx - self.cx0) * self.ny + (cy - self.cy0)) as usize;
        self.start[at(lo)]..self.start[at(hi) + 1]
    }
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
            table: CellTable::new(&entries),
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
            let run = match &self.table {
                Some(t) => &self.entries[t.column(cx, cy0, cy1)],
                None => {
                    let lo = self.entries.partition_point(|e| (e.0, e.1) < (cx, cy0));
                    let n = self.entries[lo..]
                        .iter()
                        .take_while(|e| e.0 == cx && e.1 <= cy1)
                        .count();
                    &self.entries[lo..lo + n]
                }
            };
            for e in run {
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
        assert!(idx.table.is_some());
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
        // Points spread too far for a table of cells: found by binary search, the same.
        let mut far = pts.clone();
        far.push([1e9, -1e9]);
        let idx = SpatialIndex::new(&far, 1.5);
        assert!(idx.table.is_none());
        for p in pts.iter().step_by(7) {
            assert_eq!(
                idx.within(*p, 1.5),
                SpatialIndex::new(&pts, 1.5).within(*p, 1.5)
            );
        }
        assert_eq!(idx.within([1e9, -1e9], 1.0), [200]);
    }
}
