//! What each body would report as a ROS 2 base (world-sim `--ros2`): its planar pose,
//! its wheel odometry, and a full laser scan that, unlike the frames' obstacle points,
//! also sees the other bodies — a real scanner cannot tell a robot from a wall.
//!
//! The scan has `sensing.rays` beams over 360° from the heading, reaches
//! `sensing.max_range` (R_s with the fan model), and carries the scan model's range
//! noise, drawn as the frames' scan draws it (seed, tick, robot, beam).

use fluidswarm_drive::Wheels;

use super::{Sensor, Sim};
use crate::sensing::{laser_ranges, Disc, ScanSpec};
use crate::spatial::SpatialIndex;

/// One body as its ROS 2 driver reports it ([`Sim::readings`]).
#[derive(Debug, Clone, PartialEq)]
pub struct BodyReading {
    pub id: u32,
    /// Axle centre [m], world frame.
    pub position: [f64; 2],
    /// θ [rad] (0 for a point body).
    pub heading: f64,
    /// (v, ω) the body moved with last tick (a point body: its speed, ω = 0).
    pub wheels: Wheels,
    /// One range per beam [m], beam k at θ + 2πk/beams; `INFINITY` for no return.
    pub ranges: Vec<f64>,
}

impl Sim {
    /// The laser's reach [m]: `sensing.max_range` of the scan model, else R_s.
    pub fn laser_reach(&self) -> f64 {
        match self.sensor {
            Sensor::Fan => self.sensing_radius,
            Sensor::Scan { max_range, .. } => max_range.unwrap_or(self.sensing_radius),
        }
    }

    /// Beams per scan (`sensing.rays`).
    pub fn laser_beams(&self) -> u32 {
        self.rays
    }

    /// Every body's pose, odometry and laser scan at the current tick, sorted by id.
    /// Does not change the world.
    pub fn readings(&self) -> Vec<BodyReading> {
        let reach = self.laser_reach();
        let noise_sigma = match self.sensor {
            Sensor::Fan => 0.0,
            Sensor::Scan { range_noise, .. } => range_noise,
        };
        let positions: Vec<[f64; 2]> = self.bodies.values().map(|b| b.position).collect();
        let radii: Vec<f64> = self
            .bodies
            .values()
            .map(|b| b.drive.map_or(0.0, |d| d.model.radius))
            .collect();
        let largest = radii.iter().copied().fold(0.0, f64::max);
        let index = SpatialIndex::new(&positions, (reach + largest).max(1e-6));
        self.bodies
            .iter()
            .enumerate()
            .map(|(k, (&id, body))| {
                let heading = body.drive.map_or(0.0, |d| d.heading);
                let wheels = body.drive.map_or(
                    Wheels {
                        v: body.velocity[0].hypot(body.velocity[1]),
                        omega: 0.0,
                    },
                    |d| d.wheels,
                );
                let others: Vec<Disc> = index
                    .within(body.position, reach + largest)
                    .into_iter()
                    .filter(|&j| j != k && radii[j] > 0.0)
                    .map(|j| Disc {
                        centre: positions[j],
                        radius: radii[j],
                    })
                    .collect();
                let spec = ScanSpec {
                    origin: body.position,
                    heading,
                    beams: self.rays,
                    max_range: reach,
                    keep_within: reach,
                };
                let ranges = laser_ranges(&self.occupancy, &spec, &others, |beam| {
                    self.radio.range_noise(self.tick, id, beam, noise_sigma)
                });
                BodyReading {
                    id,
                    position: body.position,
                    heading,
                    wheels,
                    ranges,
                }
            })
            .collect()
    }
}
