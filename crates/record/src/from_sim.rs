//! The world's state and frames in the scene's terms.

use fluidswarm_protocol::{MetricsSample, SensorFrame, METRICS_CSV_HEADER};
use fluidswarm_world::Sim;

use crate::mcap::RunFacts;
use crate::scene::RobotPose;

/// Every robot with a body, with the ground height under it.
pub fn robot_poses(sim: &Sim) -> Vec<RobotPose> {
    with_heights(sim, &sim.poses())
}

/// `poses` as [`Sim::poses`] gave them, with the ground height under each (for a caller
/// that already holds them this tick).
pub fn with_heights(sim: &Sim, poses: &[(u32, [f64; 2], [f64; 2])]) -> Vec<RobotPose> {
    let terrain = sim.terrain();
    let headings = sim.headings();
    poses
        .iter()
        .map(|&(id, position, velocity)| RobotPose {
            id,
            position,
            z: terrain.map_or(0.0, |t| t.height_at(position)),
            velocity,
            heading: headings.get(&id).copied(),
        })
        .collect()
}

/// The (receiver, sender) pairs the radio delivered in these frames.
pub fn heard(frames: &[SensorFrame]) -> Vec<(u32, u32)> {
    frames
        .iter()
        .flat_map(|f| f.neighbors.iter().map(move |n| (f.id, n.id)))
        .collect()
}

/// metrics.csv's column names.
pub fn metric_fields() -> Vec<&'static str> {
    METRICS_CSV_HEADER.split(',').collect()
}

/// A metrics sample's values in metrics.csv's column order (the row it writes).
pub fn metric_values(m: &MetricsSample) -> Vec<f64> {
    m.csv_row()
        .split(',')
        .map(|v| v.parse().unwrap_or(f64::NAN))
        .collect()
}

/// The run's fixed facts: the world's bounds (given, or the terrain's) and the ranges.
pub fn facts(sim: &Sim) -> RunFacts {
    RunFacts {
        bounds: sim.occupancy().bounds(),
        sensing_radius: sim.sensing_radius(),
        comm_radius: sim.default_comm_radius(),
    }
}
