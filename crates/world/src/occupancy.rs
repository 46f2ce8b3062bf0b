//! The obstacle map: one grid combining the terrain's slope cells and the rasterised
//! vector shapes, plus the exact tests that are cheap enough to use instead of the grid.
//!
//! Which test is used where, and why:
//! - **grid** ([`Occupancy::blocked_at`]): coverage (a cell is free space when the grid
//!   says so) and viewers. Resolution = the terrain's pixel, or [`VECTOR_CELL`] for
//!   vector-only worlds. Solids are rasterised by cell centre (area-true for coverage),
//!   segments by every cell they pass through.
//! - **exact** ([`Occupancy::is_free`], [`Occupancy::move_is_free`], [`Occupancy::ray`]):
//!   bodies and sensors. Terrain obstacles are the slope cells themselves (there is
//!   nothing finer to be exact about; traversed with a DDA), vector shapes and the bounds'
//!   walls are intersected exactly, so a sensor sees a wall 0.5 m away at 0.5 m and a body
//!   never slips through a thin wall between two grid cells.
//!
//! The grid's lattice is anchored at the world origin (cell (i, j) covers
//! `[i·c, (i+1)·c) × [j·c, (j+1)·c)`), the same lattice as the terrain's pixels
//! ([`crate::terrain`]).

use fluidswarm_fdl::MAX_COORDINATE;

use crate::error::WorldError;
use crate::geometry::{aabb_overlap, Aabb, Shape, EPS};
use crate::terrain::Terrain;

/// Grid cell of a world without terrain [m].
pub const VECTOR_CELL: f64 = 0.05;
/// Largest grid accepted (cells, 64 MB of flags); a bigger world needs a coarser terrain.
/// A vector-only world at [`VECTOR_CELL`] is at most 400 m × 400 m.
pub const MAX_GRID_CELLS: usize = 64_000_000;
/// Largest |coordinate| of the bounds [m]: fdl's [`MAX_COORDINATE`], the farthest point a
/// target or waypoint may name (1000 km).
pub const MAX_BOUND: f64 = MAX_COORDINATE;
/// Largest |lattice index| of the grid's edges: an f64 holds every integer up to 2^53
/// exactly, so the edges' indices are exact and fit an i64.
const MAX_LATTICE_INDEX: f64 = 9_007_199_254_740_992.0;

/// The world's obstacles.
#[derive(Debug, Clone)]
pub struct Occupancy {
    bounds: Aabb,
    walls: bool,
    cell: f64,
    i0: i64,
    j0: i64,
    nx: usize,
    ny: usize,
    blocked: Vec<bool>,
    terrain: Option<TerrainCells>,
    shapes: Vec<(Shape, Aabb)>,
    /// Shapes taken away by a scenario event; their index stays reserved.
    removed: Vec<bool>,
}

/// The terrain's slope-obstacle cells on the grid's lattice.
#[derive(Debug, Clone)]
struct TerrainCells {
    width: usize,
    height: usize,
    blocked: Vec<bool>,
    any: bool,
}

impl TerrainCells {
    fn get(&self, i: i64, j: i64) -> bool {
        i >= 0
            && j >= 0
            && (i as usize) < self.width
            && (j as usize) < self.height
            && self.blocked[j as usize * self.width + i as usize]
    }
}

/// Whether the segment p→q meets the closed box (Liang–Barsky clipping).
fn segment_meets_box(p: [f64; 2], q: [f64; 2], b: &Aabb) -> bool {
    let d = [q[0] - p[0], q[1] - p[1]];
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (pk, qk) in [
        (-d[0], p[0] - b[0]),
        (d[0], b[2] - p[0]),
        (-d[1], p[1] - b[1]),
        (d[1], b[3] - p[1]),
    ] {
        if pk == 0.0 {
            if qk < 0.0 {
                return false;
            }
        } else {
            let r = qk / pk;
            if pk < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// The grid over `bounds` with cells of `cell`: the global index of its lower-left cell
/// and its size (columns, rows), or why there is none. Every step is in f64 and checked
/// before it is cast: bounds past [`MAX_BOUND`] (or not finite, or inverted), edges whose
/// lattice index an f64 does not hold exactly, or more than [`MAX_GRID_CELLS`] cells are
/// refused, so no cast saturates and no subtraction overflows.
fn grid_of(bounds: Aabb, cell: f64) -> Result<(i64, i64, usize, usize), WorldError> {
    if !bounds.iter().all(|v| v.abs() <= MAX_BOUND) {
        return Err(WorldError::Config(format!(
            "world.bounds must lie within ±{MAX_BOUND} m on each axis, got {bounds:?}"
        )));
    }
    if !(bounds[0] < bounds[2] && bounds[1] < bounds[3]) {
        return Err(WorldError::Config(format!(
            "world.bounds must be [xmin, ymin, xmax, ymax] with xmin < xmax, ymin < ymax, got {bounds:?}"
        )));
    }
    if !(cell.is_finite() && cell > 0.0) {
        return Err(WorldError::Config(format!(
            "the obstacle grid's cell must be > 0 m, got {cell}"
        )));
    }
    let edges = [
        (bounds[0] / cell).floor(),
        (bounds[1] / cell).floor(),
        (bounds[2] / cell).ceil(),
        (bounds[3] / cell).ceil(),
    ];
    let nx = (edges[2] - edges[0]).max(1.0);
    let ny = (edges[3] - edges[1]).max(1.0);
    // NaN fails every comparison, so it is refused here too.
    let exact = edges.iter().all(|e| e.abs() <= MAX_LATTICE_INDEX);
    if !(exact && nx * ny <= MAX_GRID_CELLS as f64) {
        return Err(WorldError::Config(format!(
            "world.bounds {bounds:?} need an obstacle grid of {nx}×{ny} cells of {cell} m, \
             more than {MAX_GRID_CELLS} (a vector-only world is at most 400 m × 400 m; \
             a larger one needs a terrain with coarser pixels)"
        )));
    }
    // In range: |edges| ≤ 2^53 and nx·ny ≤ MAX_GRID_CELLS, so the casts are exact.
    Ok((edges[0] as i64, edges[1] as i64, nx as usize, ny as usize))
}

impl Occupancy {
    /// Build the map of a world with the given bounds (`[xmin, ymin, xmax, ymax]`), whether
    /// its edges are walls, its terrain (slopes steeper than `max_inclination_deg` are
    /// obstacles) and its vector shapes.
    pub fn new(
        bounds: Aabb,
        walls: bool,
        terrain: Option<&Terrain>,
        max_inclination_deg: f64,
        shapes: Vec<Shape>,
    ) -> Result<Occupancy, WorldError> {
        if let Some(bad) = shapes.iter().position(|s| !s.is_valid()) {
            return Err(WorldError::Config(format!(
                "obstacle {bad} is degenerate or not finite"
            )));
        }
        let cell = terrain.map_or(VECTOR_CELL, Terrain::metres_per_pixel);
        let (i0, j0, nx, ny) = grid_of(bounds, cell)?;
        let terrain = terrain.map(|t| {
            let blocked = t.slope_obstacles(max_inclination_deg);
            TerrainCells {
                width: t.width(),
                height: t.height(),
                any: blocked.iter().any(|b| *b),
                blocked,
            }
        });
        let shapes: Vec<(Shape, Aabb)> = shapes
            .into_iter()
            .map(|s| {
                let bb = s.aabb();
                (s, bb)
            })
            .collect();
        let removed = vec![false; shapes.len()];
        let mut occ = Occupancy {
            bounds,
            walls,
            cell,
            i0,
            j0,
            nx,
            ny,
            blocked: vec![false; nx * ny],
            terrain,
            shapes,
            removed,
        };
        occ.rasterise();
        Ok(occ)
    }

    fn rasterise(&mut self) {
        let mut blocked = vec![false; self.nx * self.ny];
        if let Some(t) = &self.terrain {
            for (gj, row) in blocked.chunks_mut(self.nx).enumerate() {
                for (gi, b) in row.iter_mut().enumerate() {
                    *b = t.get(self.i0 + gi as i64, self.j0 + gj as i64);
                }
            }
        }
        for (k, (shape, bb)) in self.shapes.iter().enumerate() {
            if self.removed[k] {
                continue;
            }
            let c = self.cell;
            // The grid's cells the box spans, clamped in f64 before the cast: a shape may
            // lie anywhere a finite number reaches, far past the grid's lattice.
            let span = |lo: f64, hi: f64, o: i64, n: usize| {
                let a = ((lo / c).floor() - o as f64).max(0.0);
                let b = ((hi / c).floor() - o as f64).min(n as f64 - 1.0);
                (a <= b).then_some((a as i64, b as i64))
            };
            let (Some((gi_lo, gi_hi)), Some((gj_lo, gj_hi))) = (
                span(bb[0], bb[2], self.i0, self.nx),
                span(bb[1], bb[3], self.j0, self.ny),
            ) else {
                continue;
            };
            for gj in gj_lo..=gj_hi {
                for gi in gi_lo..=gi_hi {
                    let x0 = (self.i0 + gi) as f64 * c;
                    let y0 = (self.j0 + gj) as f64 * c;
                    let hit = match shape {
                        Shape::Segment { a, b } => {
                            segment_meets_box(*a, *b, &[x0, y0, x0 + c, y0 + c])
                        }
                        _ => shape.contains([x0 + c / 2.0, y0 + c / 2.0]),
                    };
                    if hit {
                        blocked[gj as usize * self.nx + gi as usize] = true;
                    }
                }
            }
        }
        self.blocked = blocked;
    }

    /// `[xmin, ymin, xmax, ymax]`.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Whether the bounds' edges are walls.
    pub fn walls(&self) -> bool {
        self.walls
    }

    /// Grid cell size [m].
    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// Grid size in cells (columns, rows) and the global index of its lower-left cell.
    pub fn grid_shape(&self) -> (usize, usize, i64, i64) {
        (self.nx, self.ny, self.i0, self.j0)
    }

    /// The combined grid, row-major from the bottom row.
    pub fn grid(&self) -> &[bool] {
        &self.blocked
    }

    /// The vector shapes in place (not removed by an event).
    pub fn shapes(&self) -> impl Iterator<Item = &Shape> {
        self.shapes
            .iter()
            .zip(&self.removed)
            .filter(|(_, r)| !**r)
            .map(|((s, _), _)| s)
    }

    /// Add a vector shape (a scenario event); returns its index. The grid is rebuilt.
    pub fn add_shape(&mut self, shape: Shape) -> Result<usize, WorldError> {
        if !shape.is_valid() {
            return Err(WorldError::Config(
                "added obstacle is degenerate or not finite".into(),
            ));
        }
        let bb = shape.aabb();
        self.shapes.push((shape, bb));
        self.removed.push(false);
        self.rasterise();
        Ok(self.shapes.len() - 1)
    }

    /// Take shape `k` away (a scenario event); false when there is no such shape in
    /// place. The grid is rebuilt. Indices of the other shapes do not change.
    pub fn remove_shape(&mut self, k: usize) -> bool {
        match self.removed.get_mut(k) {
            Some(r) if !*r => {
                *r = true;
                self.rasterise();
                true
            }
            _ => false,
        }
    }

    /// Replace the terrain's slope cells by those of `terrain` (after it changed, e.g. a
    /// levelled hill). The grid is rebuilt.
    pub fn set_terrain(&mut self, terrain: &Terrain, max_inclination_deg: f64) {
        let blocked = terrain.slope_obstacles(max_inclination_deg);
        self.terrain = Some(TerrainCells {
            width: terrain.width(),
            height: terrain.height(),
            any: blocked.iter().any(|b| *b),
            blocked,
        });
        self.rasterise();
    }

    /// Whether `p` lies within the bounds (closed).
    pub fn in_bounds(&self, p: [f64; 2]) -> bool {
        let b = &self.bounds;
        p[0] >= b[0] && p[0] <= b[2] && p[1] >= b[1] && p[1] <= b[3]
    }

    /// Whether `p` lies strictly inside the bounds: where a body may be when the edges are
    /// walls (never on a wall, so a sensed wall is always at a range > 0).
    pub fn strictly_inside(&self, p: [f64; 2]) -> bool {
        let b = &self.bounds;
        p[0] > b[0] && p[0] < b[2] && p[1] > b[1] && p[1] < b[3]
    }

    /// The combined grid's verdict at `p`: outside the grid, blocked when the edges are
    /// walls, free otherwise.
    pub fn blocked_at(&self, p: [f64; 2]) -> bool {
        self.blocked_cell(
            (p[0] / self.cell).floor() as i64,
            (p[1] / self.cell).floor() as i64,
        )
    }

    /// The combined grid's verdict for global cell (i, j).
    pub fn blocked_cell(&self, i: i64, j: i64) -> bool {
        let (gi, gj) = (i - self.i0, j - self.j0);
        if gi < 0 || gj < 0 || gi as usize >= self.nx || gj as usize >= self.ny {
            return self.walls;
        }
        self.blocked[gj as usize * self.nx + gi as usize]
    }

    fn terrain_blocked(&self, p: [f64; 2]) -> bool {
        self.terrain.as_ref().is_some_and(|t| {
            t.any
                && t.get(
                    (p[0] / self.cell).floor() as i64,
                    (p[1] / self.cell).floor() as i64,
                )
        })
    }

    /// Indices of the shapes whose bounding box meets `bb`.
    pub fn shapes_near(&self, bb: &Aabb) -> Vec<usize> {
        (0..self.shapes.len())
            .filter(|&k| !self.removed[k] && aabb_overlap(&self.shapes[k].1, bb))
            .collect()
    }

    /// Whether a body may stand at `p`: finite, strictly inside the bounds when they are walls, not
    /// on a slope cell, not inside a solid and not on a thin wall.
    pub fn is_free(&self, p: [f64; 2]) -> bool {
        if !(p[0].is_finite() && p[1].is_finite()) {
            return false;
        }
        if self.walls && !self.strictly_inside(p) {
            return false;
        }
        if self.terrain_blocked(p) {
            return false;
        }
        let bb = [p[0], p[1], p[0], p[1]];
        !self
            .shapes_near(&bb)
            .into_iter()
            .any(|k| match &self.shapes[k].0 {
                s @ Shape::Segment { .. } => s.distance(p) <= EPS,
                s => s.contains(p),
            })
    }

    /// Whether the straight move `p`→`q` stays in free space: within the bounds (convex,
    /// so checking `q` suffices) when they are walls, across no slope cell, touching no
    /// vector shape.
    pub fn move_is_free(&self, p: [f64; 2], q: [f64; 2]) -> bool {
        if !(q[0].is_finite() && q[1].is_finite()) {
            return false;
        }
        if self.walls && !self.strictly_inside(q) {
            return false;
        }
        let d = [q[0] - p[0], q[1] - p[1]];
        let len = d[0].hypot(d[1]);
        if len > 0.0 && self.terrain_ray([d[0] / len, d[1] / len], p, len).is_some() {
            return false;
        }
        if self.terrain_blocked(q) {
            return false;
        }
        let bb = [
            p[0].min(q[0]),
            p[1].min(q[1]),
            p[0].max(q[0]),
            p[1].max(q[1]),
        ];
        !self
            .shapes_near(&bb)
            .into_iter()
            .any(|k| self.shapes[k].0.blocks_move(p, q))
    }

    /// First slope cell along the ray `o + t·u`, t ∈ [0, len]: the distance at which the
    /// ray enters it (Amanatides–Woo traversal of the terrain lattice).
    fn terrain_ray(&self, u: [f64; 2], o: [f64; 2], len: f64) -> Option<f64> {
        let t = self.terrain.as_ref().filter(|t| t.any)?;
        let c = self.cell;
        let mut i = (o[0] / c).floor() as i64;
        let mut j = (o[1] / c).floor() as i64;
        let axis = |o: f64, u: f64, i: i64| -> (i64, f64, f64) {
            if u > 0.0 {
                (1, ((i + 1) as f64 * c - o) / u, c / u)
            } else if u < 0.0 {
                (-1, (i as f64 * c - o) / u, -c / u)
            } else {
                (0, f64::INFINITY, f64::INFINITY)
            }
        };
        let (sx, mut tx, dx) = axis(o[0], u[0], i);
        let (sy, mut ty, dy) = axis(o[1], u[1], j);
        let mut dist = 0.0;
        // Bounded loop: a ray of length len crosses at most len/c + 2 cells per axis.
        let max_steps = (2.0 * (len / c).ceil() + 4.0) as usize;
        for _ in 0..max_steps {
            if t.get(i, j) {
                return Some(dist);
            }
            if tx < ty {
                dist = tx;
                i += sx;
                tx += dx;
            } else {
                dist = ty;
                j += sy;
                ty += dy;
            }
            if dist > len {
                return None;
            }
        }
        None
    }

    /// Whether [`Occupancy::ray`] from `o` over at most `max` returns `None` for every
    /// direction u with |u_x|, |u_y| ≤ 1, given `candidates` as it would be: no shape
    /// among them, no slope cell in the world, and no wall within `max` along either
    /// axis. A wall's exit distance (hi − o)/u or (lo − o)/u is then, rounded as `ray`
    /// rounds it, at least hi − o or o − lo, both beyond `max`.
    pub fn rays_meet_nothing(&self, o: [f64; 2], max: f64, candidates: &[usize]) -> bool {
        if !candidates.is_empty() || self.terrain.as_ref().is_some_and(|t| t.any) {
            return false;
        }
        if !self.walls {
            return true;
        }
        let b = &self.bounds;
        o[0] - b[0] > max && b[2] - o[0] > max && o[1] - b[1] > max && b[3] - o[1] > max
    }

    /// Distance along the ray `o + t·u` (u a unit vector) to the first obstacle within
    /// `max`: a wall of the bounds, a slope cell or a vector shape (only the shapes in
    /// `candidates` are tried; pass [`Occupancy::shapes_near`] of the ray's reach).
    pub fn ray(&self, o: [f64; 2], u: [f64; 2], max: f64, candidates: &[usize]) -> Option<f64> {
        let mut best = f64::INFINITY;
        if self.walls {
            let b = &self.bounds;
            let exit = |o: f64, u: f64, lo: f64, hi: f64| {
                if u > 0.0 {
                    (hi - o) / u
                } else if u < 0.0 {
                    (lo - o) / u
                } else {
                    f64::INFINITY
                }
            };
            best = exit(o[0], u[0], b[0], b[2])
                .min(exit(o[1], u[1], b[1], b[3]))
                .max(0.0);
        }
        if let Some(t) = self.terrain_ray(u, o, best.min(max)) {
            best = best.min(t);
        }
        for &k in candidates {
            if self.removed.get(k).copied().unwrap_or(true) {
                continue;
            }
            if let Some((shape, _)) = self.shapes.get(k) {
                if let Some(t) = shape.ray_hit(o, u) {
                    best = best.min(t);
                }
            }
        }
        (best <= max).then_some(best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn open(walls: bool) -> Occupancy {
        Occupancy::new([0.0, 0.0, 10.0, 5.0], walls, None, 50.0, vec![]).expect("valid")
    }

    #[test]
    fn walls_bound_moves_and_rays() {
        let o = open(true);
        assert!(o.move_is_free([9.0, 2.0], [9.9, 2.0]));
        assert!(!o.move_is_free([9.9, 2.0], [10.1, 2.0]));
        let t = o.ray([9.5, 2.0], [1.0, 0.0], 0.8, &[]).expect("wall");
        assert!((t - 0.5).abs() < 1e-12);
        assert!(o.ray([9.5, 2.0], [-1.0, 0.0], 0.8, &[]).is_none());
        let o = open(false);
        assert!(
            o.move_is_free([9.9, 2.0], [10.1, 2.0]),
            "no walls: robots may leave"
        );
        assert!(o.ray([9.5, 2.0], [1.0, 0.0], 0.8, &[]).is_none());
    }

    #[test]
    fn shapes_are_rasterised() {
        let o = Occupancy::new(
            [0.0, 0.0, 2.0, 2.0],
            true,
            None,
            50.0,
            vec![
                Shape::Circle {
                    center: [1.0, 1.0],
                    radius: 0.3,
                },
                Shape::Segment {
                    a: [0.0, 0.52],
                    b: [2.0, 0.52],
                },
            ],
        )
        .expect("valid");
        assert!(o.blocked_at([1.0, 1.0]));
        assert!(o.blocked_at([1.25, 1.0]));
        assert!(!o.blocked_at([1.4, 1.0]));
        assert!(o.blocked_at([0.3, 0.51]), "segment cells");
        assert!(!o.blocked_at([0.3, 0.45]));
        let blocked = o.grid().iter().filter(|b| **b).count() as f64 * 0.05 * 0.05;
        let expected = std::f64::consts::PI * 0.09 + 2.0 * 0.05;
        assert!((blocked - expected).abs() < 0.02, "{blocked} vs {expected}");
        assert!(!o.is_free([1.0, 1.0]));
        assert!(!o.is_free([0.5, 0.52]));
        assert!(o.is_free([0.5, 0.6]));
    }
}
