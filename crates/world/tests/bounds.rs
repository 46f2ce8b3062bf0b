//! Extreme world bounds: the obstacle grid either matches the bounds or is refused, never
//! overflowed. `world.bounds = ±1e300` once wrapped the grid's size to 1×1 cells and
//! world-sim started (issue 28, F5).

mod common;

use common::arena;
use fluidswarm_world::geometry::Shape;
use fluidswarm_world::occupancy::{MAX_BOUND, MAX_GRID_CELLS, VECTOR_CELL};
use fluidswarm_world::{Occupancy, Sim, Terrain};
use proptest::prelude::*;

/// Values a typo or an attack puts in a coordinate, and the ends of the range.
const EXTREMES: [f64; 16] = [
    1e300,
    -1e300,
    f64::MAX,
    f64::MIN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::NAN,
    f64::MIN_POSITIVE,
    -f64::MIN_POSITIVE,
    5e-324,
    0.0,
    -0.0,
    MAX_BOUND,
    -MAX_BOUND,
    MAX_BOUND * (1.0 + f64::EPSILON),
    9.3e18,
];

/// Whether the bounds are in the documented range: finite, within ±MAX_BOUND, ordered.
fn in_range(b: [f64; 4]) -> bool {
    b.iter().all(|v| v.abs() <= MAX_BOUND) && b[0] < b[2] && b[1] < b[3]
}

/// Checks an answer of `Occupancy::new(b, …)` with cells of `cell`: a grid whose size and
/// origin match the bounds, or a refusal that names `world.bounds`. Out-of-range bounds
/// must be refused; in-range bounds whose grid is clearly small enough must be built.
fn check(b: [f64; 4], cell: f64, got: Result<&Occupancy, String>) -> Result<(), String> {
    let needed = ((b[2] - b[0]) / cell + 2.0) * ((b[3] - b[1]) / cell + 2.0);
    match got {
        Err(e) => {
            if !e.contains("world.bounds") {
                return Err(format!("{b:?}: the refusal names no key: {e}"));
            }
            if in_range(b) && needed <= MAX_GRID_CELLS as f64 {
                return Err(format!("{b:?}: refused though it fits: {e}"));
            }
            Ok(())
        }
        Ok(o) => {
            if !in_range(b) {
                return Err(format!("{b:?}: out of range, yet built"));
            }
            let (nx, ny, i0, j0) = o.grid_shape();
            let c = o.cell();
            let cells = nx.checked_mul(ny).ok_or("nx·ny overflows")?;
            let (x0, y0) = (i0 as f64 * c, j0 as f64 * c);
            let (x1, y1) = ((i0 + nx as i64) as f64 * c, (j0 + ny as i64) as f64 * c);
            // The grid covers the bounds, by less than a cell more on each side (its
            // lattice is anchored at the origin), and holds one flag per cell.
            let tol = 1e-9 * b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            let covers =
                x0 <= b[0] + tol && y0 <= b[1] + tol && x1 >= b[2] - tol && y1 >= b[3] - tol;
            let tight = b[0] - x0 <= c + tol
                && b[1] - y0 <= c + tol
                && x1 - b[2] <= c + tol
                && y1 - b[3] <= c + tol;
            if o.bounds() != b || c != cell || !covers || !tight {
                return Err(format!(
                    "{b:?}: grid {nx}×{ny} of {c:e} m from ({x0:e}, {y0:e}) to ({x1:e}, {y1:e})"
                ));
            }
            if cells > MAX_GRID_CELLS || o.grid().len() != cells {
                return Err(format!("{b:?}: {cells} cells, {} flags", o.grid().len()));
            }
            Ok(())
        }
    }
}

fn occupancy(b: [f64; 4]) -> Result<Occupancy, String> {
    Occupancy::new(b, true, None, 50.0, vec![]).map_err(|e| e.to_string())
}

/// The world of a valid scenario with its bounds replaced (as a hand-built scenario, or a
/// loader that forgot to validate, would pass them).
fn sim(b: [f64; 4]) -> Result<Sim, String> {
    let mut s = arena(10.0, 10.0, &[[5.0, 5.0]], "");
    s.world.bounds = Some(b);
    Sim::new(&s).map_err(|e| e.to_string())
}

#[test]
fn the_findings_bounds_are_refused_and_huge_but_valid_ones_built_to_size() {
    // F5 itself: ±1e300, and f64's own ends.
    for b in [
        [-1e300, -1e300, 1e300, 1e300],
        [f64::MIN, f64::MIN, f64::MAX, f64::MAX],
        [0.0, 0.0, f64::INFINITY, 10.0],
        [f64::NAN, 0.0, 10.0, 10.0],
        [10.0, 0.0, 0.0, 10.0],
        [0.0, 0.0, 0.0, 10.0],
        [-MAX_BOUND, -MAX_BOUND, MAX_BOUND, MAX_BOUND],
    ] {
        let e = occupancy(b).expect_err(&format!("{b:?}"));
        assert!(e.contains("world.bounds"), "{b:?}: {e}");
        let e = sim(b).err().unwrap_or_default();
        assert!(e.contains("world.bounds"), "Sim::new {b:?}: {e}");
    }
    // Positive controls: the largest vector-only world the grid holds (400 m × 400 m at
    // 5 cm), one far from the origin, and a tiny one: built, each grid to its bounds.
    let side = (MAX_GRID_CELLS as f64).sqrt() * VECTOR_CELL;
    for b in [
        [0.0, 0.0, side - 0.01, side - 0.01],
        [MAX_BOUND - 10.0, -MAX_BOUND, MAX_BOUND, 10.0 - MAX_BOUND],
        [0.0, 0.0, 1e-9, 1e-9],
        [0.0, 0.0, 10.0, 10.0],
    ] {
        let o = occupancy(b).unwrap_or_else(|e| panic!("{b:?}: {e}"));
        check(b, VECTOR_CELL, Ok(&o)).unwrap_or_else(|e| panic!("{e}"));
    }
    let (nx, ny, _, _) = occupancy([0.0, 0.0, 10.0, 10.0])
        .expect("10 m")
        .grid_shape();
    assert_eq!((nx, ny), (200, 200));
    let s = sim([0.0, 0.0, 20.0, 8.0]).expect("a world of 20 m × 8 m");
    assert_eq!(s.occupancy().grid_shape(), (400, 160, 0, 0));
    // Just past the cell cap: refused by the count, not by the range.
    let e = occupancy([0.0, 0.0, side + 1.0, side + 1.0]).expect_err("past the cap");
    assert!(e.contains(&MAX_GRID_CELLS.to_string()), "{e}");
}

#[test]
fn obstacles_far_past_the_grid_are_left_out_and_one_across_it_is_drawn() {
    let far = vec![
        Shape::Circle {
            center: [1e300, 0.0],
            radius: 1.0,
        },
        Shape::Circle {
            center: [-f64::MAX / 2.0, -1e300],
            radius: 1e300,
        },
        Shape::Segment {
            a: [-1e300, 0.5],
            b: [1e300, 0.5],
        },
    ];
    let o = Occupancy::new([-10.0, -10.0, 10.0, 10.0], true, None, 50.0, far)
        .expect("a valid world with far obstacles");
    assert!(o.blocked_at([3.0, 0.51]), "the segment across the world");
    assert!(!o.blocked_at([3.0, 2.0]), "nothing else in the grid");
}

#[test]
fn every_combination_of_extreme_coordinates_is_refused_or_built_to_size() {
    let mut built = 0;
    for &a in &EXTREMES {
        for &b in &EXTREMES {
            // x and y take the same pair, and one axis stays ordinary: 256 worlds of each.
            for bounds in [[a, a, b, b], [a, 0.0, b, 10.0], [0.0, a, 10.0, b]] {
                let o = occupancy(bounds);
                check(bounds, VECTOR_CELL, o.as_ref().map_err(Clone::clone))
                    .unwrap_or_else(|e| panic!("{e}"));
                built += usize::from(o.is_ok());
            }
        }
    }
    // The valid ones among them: tiny worlds around the origin, and up to 1e6 on one axis
    // with 10 m on the other.
    assert!(built > 0, "no extreme world was valid");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Neither `Occupancy::new` (with cells of 5 cm, or a terrain's pixel of any size) nor
    /// `Sim::new` panics on any bounds; each either refuses naming `world.bounds` or
    /// builds a grid whose size and origin match them.
    #[test]
    fn any_bounds_are_refused_or_built_to_size(
        b in proptest::array::uniform4(prop_oneof![
            3 => proptest::sample::select(EXTREMES.to_vec()),
            3 => -2e6f64..2e6,
            3 => -50.0f64..50.0,
            1 => any::<f64>(),
        ]),
        pixel in prop_oneof![
            1e-3f64..10.0,
            proptest::sample::select(vec![1e-300, 5e-324, 1e-12, 1e300, f64::MAX]),
        ],
    ) {
        let o = occupancy(b);
        let verdict = check(b, VECTOR_CELL, o.as_ref().map_err(Clone::clone));
        prop_assert!(verdict.is_ok(), "{}", verdict.unwrap_err());

        let t = Terrain::from_gray(2, 2, &[0; 4], pixel, 1.0).expect("a flat terrain");
        let o = Occupancy::new(b, true, Some(&t), 50.0, vec![]).map_err(|e| e.to_string());
        let verdict = check(b, pixel, o.as_ref().map_err(Clone::clone));
        prop_assert!(verdict.is_ok(), "pixel {pixel} m: {}", verdict.unwrap_err());

        let s = sim(b);
        let verdict = check(b, VECTOR_CELL, s.as_ref().map(Sim::occupancy).map_err(Clone::clone));
        prop_assert!(verdict.is_ok(), "Sim::new: {}", verdict.unwrap_err());
    }
}
