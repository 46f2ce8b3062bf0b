//! The simulated obstacle sensor (Ch. 4.3.1 c.2, App. A.1): a fan of `rays` evenly spaced
//! rays of length R_s around the robot, like a scanning range finder. Each ray reports
//! the first obstacle point it hits within R_s — a wall of the bounds, a slope cell or a
//! vector shape — as range + bearing. Several points on one surface let the FDL fit the
//! surface of (42); rays that hit nothing report nothing.
//!
//! [`scan`] is the shape a real 2-D laser scanner gives (`[sensing] model = "scan"`):
//! beams evenly spaced over 360° starting at the body's heading, each range with
//! Gaussian noise, returns beyond the scanner's reach lost, and of the rest those within
//! R_s given to the robot as points (a return within R_s stays one even if noise moves it
//! out; a noisy range is kept ≥ 0).

use std::f64::consts::TAU;

use fluidswarm_fdl::ObstaclePoint;

use crate::occupancy::Occupancy;

/// Bearing of ray `k` of `rays` [rad]: 2πk/rays, in the world frame from +x
/// counter-clockwise (ray 0 points along +x).
pub fn ray_bearing(k: u32, rays: u32) -> f64 {
    TAU * f64::from(k) / f64::from(rays.max(1))
}

/// The obstacle points robot at `p` senses within `radius`, one per ray that hits, in ray
/// order. Only the shapes whose box meets the sensing disc's box are tried.
pub fn sense(occ: &Occupancy, p: [f64; 2], radius: f64, rays: u32) -> Vec<ObstaclePoint> {
    if !(radius.is_finite() && radius > 0.0) || rays == 0 {
        return Vec::new();
    }
    let near = occ.shapes_near(&[p[0] - radius, p[1] - radius, p[0] + radius, p[1] + radius]);
    (0..rays)
        .filter_map(|k| {
            let bearing = ray_bearing(k, rays);
            let u = [bearing.cos(), bearing.sin()];
            occ.ray(p, u, radius, &near)
                .map(|range| ObstaclePoint { range, bearing })
        })
        .collect()
}

/// One laser scan's geometry ([`scan`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanSpec {
    /// The scanner's position [m], world frame.
    pub origin: [f64; 2],
    /// Bearing of beam 0 [rad]: the body's heading.
    pub heading: f64,
    /// Number of beams over 360°.
    pub beams: u32,
    /// The scanner's reach [m]: a beam hitting nothing nearer returns nothing.
    pub max_range: f64,
    /// R_s [m]: returns farther than this are not given to the robot.
    pub keep_within: f64,
}

/// The returns of a laser scan as obstacle points (range with noise, world-frame
/// bearing), in beam order. `noise(beam)` gives beam `beam`'s range error [m].
pub fn scan(occ: &Occupancy, s: &ScanSpec, noise: impl Fn(u32) -> f64) -> Vec<ObstaclePoint> {
    let reach = s.max_range.min(s.keep_within);
    if !(reach.is_finite() && reach > 0.0) || s.beams == 0 {
        return Vec::new();
    }
    let p = s.origin;
    let near = occ.shapes_near(&[p[0] - reach, p[1] - reach, p[0] + reach, p[1] + reach]);
    (0..s.beams)
        .filter_map(|k| {
            let bearing = s.heading + ray_bearing(k, s.beams);
            let u = [bearing.cos(), bearing.sin()];
            occ.ray(p, u, reach, &near).map(|range| ObstaclePoint {
                range: (range + noise(k)).max(0.0),
                bearing,
            })
        })
        .collect()
}
