//! What one control tick takes in and gives out (Listing 1, steps 2 and 13).

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// Shear strain rate tensor ε of (36); symmetric, so three components.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Strain {
    pub xx: f64,
    pub xy: f64,
    pub yy: f64,
}

/// The flow variables a robot broadcasts after its tick, and that its neighbours
/// use (one tick later) as ρ_j, p_j, ε_j, T_j.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlowVars {
    /// ρ_i of (33)/(27), or (3) in the circular model.
    pub density: f64,
    /// p_i of (37).
    pub pressure: f64,
    /// ε_i of (36).
    pub strain: Strain,
    /// T_i of (46).
    pub temperature: f64,
}

impl Default for FlowVars {
    fn default() -> Self {
        FlowVars {
            density: 0.0,
            pressure: 0.0,
            strain: Strain::default(),
            temperature: 1.0,
        }
    }
}

/// A neighbour as robot i perceives it: its relative position (measured), and what its
/// last broadcast delivered by the radio said.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Neighbor {
    /// The neighbour's id; only used to keep sums in a fixed order.
    pub id: u32,
    /// x_j − x_i [m] (note: the thesis's x_ij is x_i − x_j = −rel_pos).
    pub rel_pos: Vector2<f64>,
    /// v_j − v_i [m/s] (the thesis's v_ji).
    pub rel_vel: Vector2<f64>,
    /// ρ_j, p_j, ε_j, T_j from j's last broadcast.
    pub flow: FlowVars,
    /// m_j.
    pub mass: f64,
    /// μ_j.
    pub viscosity: f64,
    /// h_j, for h_ij of (35).
    pub smoothing_length: f64,
}

/// One sensed obstacle point, relative to the robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObstaclePoint {
    /// Distance to the point [m].
    pub range: f64,
    /// Direction of the point in the world frame [rad], from +x, counter-clockwise.
    pub bearing: f64,
}

impl ObstaclePoint {
    /// The point relative to the robot, x_obs − x_i.
    pub fn offset(&self) -> Vector2<f64> {
        Vector2::new(self.bearing.cos(), self.bearing.sin()) * self.range
    }
}

/// Everything the robot knows at one tick.
#[derive(Debug, Clone, Copy)]
pub struct TickInput<'a> {
    /// The robot's own velocity (odometry) [m/s]: v_i^t of (40).
    pub velocity: Vector2<f64>,
    /// Neighbours whose broadcast arrived, any order (sums are taken in id order).
    pub neighbors: &'a [Neighbor],
    /// Sensed obstacle points within R_s.
    pub obstacles: &'a [ObstaclePoint],
    /// f_i of (34): guidance force, without the obstacle force (45) which `step` adds.
    pub body_force: Vector2<f64>,
}

/// Intermediate values of one tick, for logs, tests and statistics.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Neighbours in the support domain Ω_i (r < R_d).
    pub support_neighbors: u32,
    /// Neighbours heard (all delivered broadcasts).
    pub comm_neighbors: u32,
    /// Acceleration after the limit (47) [m/s²].
    pub acceleration: Vector2<f64>,
    /// Obstacle force (45) added to the body force.
    pub obstacle_force: Vector2<f64>,
    /// Proximity factor k of (43), the smallest over sensed surfaces (1 = none near).
    pub proximity: f64,
    /// Damping factor F of (48)/(10) that was applied (1 when none).
    pub damping: f64,
    /// Inputs that were dropped as non-finite or out of range.
    pub rejected_inputs: u32,
}

/// The result of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TickOutput {
    /// Velocity command for the motion controller [m/s], |v| ≤ V_max.
    pub velocity: Vector2<f64>,
    /// Flow variables to broadcast.
    pub flow: FlowVars,
    pub diagnostics: Diagnostics,
}
