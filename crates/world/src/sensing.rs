//! The simulated obstacle sensor (Ch. 4.3.1 c.2, App. A.1): a fan of `rays` evenly spaced
//! rays of length R_s around the robot, like a scanning range finder. Each ray reports
//! the first obstacle point it hits within R_s — a wall of the bounds, a slope cell or a
//! vector shape — as range + bearing. Several points on one surface let the FDL fit the
//! surface of (42); rays that hit nothing report nothing.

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
