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
    sense_fan(occ, p, radius, &fan(rays))
}

/// The fan's rays: (bearing, unit vector) of each, in ray order. The same for every robot
/// and tick, so a world computes it once.
pub fn fan(rays: u32) -> Vec<(f64, [f64; 2])> {
    (0..rays)
        .map(|k| {
            let bearing = ray_bearing(k, rays);
            (bearing, [bearing.cos(), bearing.sin()])
        })
        .collect()
}

/// [`sense`] with the rays of [`fan`] given.
pub fn sense_fan(
    occ: &Occupancy,
    p: [f64; 2],
    radius: f64,
    fan: &[(f64, [f64; 2])],
) -> Vec<ObstaclePoint> {
    if !(radius.is_finite() && radius > 0.0) || fan.is_empty() {
        return Vec::new();
    }
    let near = occ.shapes_near(&[p[0] - radius, p[1] - radius, p[0] + radius, p[1] + radius]);
    // In open space (most of a swarm) no ray can hit: the fan's are unit vectors.
    if occ.rays_meet_nothing(p, radius, &near) {
        return Vec::new();
    }
    fan.iter()
        .filter_map(|&(bearing, u)| {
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
    // No beam can return (each is a cos/sin unit vector), so no noise is drawn either.
    if occ.rays_meet_nothing(p, reach, &near) {
        return Vec::new();
    }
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

/// A disc another body occupies, as a laser sees it: centre [m] and radius [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    pub centre: [f64; 2],
    pub radius: f64,
}

/// Distance along `o + t·u` (u a unit vector) to where the ray enters `d`, if it does
/// ahead of `o`. A ray starting inside the disc hits it at 0.
pub fn ray_disc(o: [f64; 2], u: [f64; 2], d: &Disc) -> Option<f64> {
    let (fx, fy) = (o[0] - d.centre[0], o[1] - d.centre[1]);
    let b = fx * u[0] + fy * u[1];
    let c = fx * fx + fy * fy - d.radius * d.radius;
    if c <= 0.0 {
        return Some(0.0);
    }
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let t = -b - disc.sqrt();
    (t >= 0.0).then_some(t)
}

/// A full laser scan as a ROS 2 `LaserScan` carries it: one range per beam of `s`
/// (beam k at `s.heading + 2πk/beams`), the first hit of an obstacle or of one of
/// `others` within `s.max_range`, with `noise(beam)` added (kept ≥ 0), and
/// `f64::INFINITY` for a beam that hits nothing (REP 117). `s.keep_within` is not
/// applied: a real scanner reports its whole reach, and the robot cuts at R_s itself.
pub fn laser_ranges(
    occ: &Occupancy,
    s: &ScanSpec,
    others: &[Disc],
    noise: impl Fn(u32) -> f64,
) -> Vec<f64> {
    let reach = s.max_range;
    if !(reach.is_finite() && reach > 0.0) {
        return vec![f64::INFINITY; s.beams as usize];
    }
    let p = s.origin;
    let near = occ.shapes_near(&[p[0] - reach, p[1] - reach, p[0] + reach, p[1] + reach]);
    (0..s.beams)
        .map(|k| {
            let bearing = s.heading + ray_bearing(k, s.beams);
            let u = [bearing.cos(), bearing.sin()];
            let wall = occ.ray(p, u, reach, &near).unwrap_or(f64::INFINITY);
            let hit = others
                .iter()
                .filter_map(|d| ray_disc(p, u, d))
                .fold(wall, f64::min);
            if hit <= reach {
                (hit + noise(k)).max(0.0)
            } else {
                f64::INFINITY
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn open() -> Occupancy {
        Occupancy::new([0.0, 0.0, 10.0, 10.0], true, None, 50.0, vec![]).expect("valid")
    }

    #[test]
    fn a_ray_enters_a_disc_ahead_and_misses_one_behind_or_aside() {
        let d = Disc {
            centre: [3.0, 0.0],
            radius: 0.5,
        };
        let hit = ray_disc([0.0, 0.0], [1.0, 0.0], &d).expect("ahead");
        assert!((hit - 2.5).abs() < 1e-12, "{hit}");
        assert_eq!(ray_disc([0.0, 0.0], [-1.0, 0.0], &d), None, "behind");
        assert_eq!(ray_disc([0.0, 0.0], [0.0, 1.0], &d), None, "aside");
        assert_eq!(ray_disc([3.1, 0.0], [0.0, 1.0], &d), Some(0.0), "inside");
    }

    #[test]
    fn a_laser_sees_walls_and_other_bodies_and_reports_no_return_as_infinite() {
        let occ = open();
        let s = ScanSpec {
            origin: [5.0, 5.0],
            heading: 0.0,
            beams: 4,
            max_range: 3.0,
            keep_within: 3.0,
        };
        let other = Disc {
            centre: [5.0, 6.0],
            radius: 0.1,
        };
        // Beam 1 points along +y at the other body; nothing else is within 3 m.
        let r = laser_ranges(&occ, &s, &[other], |_| 0.0);
        assert_eq!(r.len(), 4);
        assert!((r[1] - 0.9).abs() < 1e-9, "{r:?}");
        assert!(r[0].is_infinite() && r[2].is_infinite() && r[3].is_infinite());
        // Near the east wall beam 0 hits it; without the body beam 1 returns nothing.
        let s = ScanSpec {
            origin: [8.0, 5.0],
            ..s
        };
        let r = laser_ranges(&occ, &s, &[], |_| 0.0);
        assert!((r[0] - 2.0).abs() < 1e-9, "{r:?}");
        assert!(r[1].is_infinite(), "{r:?}");
        // Noise moves a return, never below 0.
        let r = laser_ranges(&occ, &s, &[], |_| -5.0);
        assert_eq!(r[0], 0.0);
    }
}
