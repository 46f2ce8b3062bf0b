//! [`FieldBroadcast`]: one field robot → every other on `robot/<id>/field`, each tick.
//!
//! In simulation world-sim is the radio: it hands each robot the broadcasts of the
//! robots within R_c, with positions relative to the receiver. On real robots
//! (`robot-node --ros2`) nobody stands in between: each robot announces its own
//! odometry position and its [`Broadcast`], and every receiver works out who is a
//! neighbour. That needs the positions in one frame all robots share (a common `map`
//! or `odom` origin): docs/field.md says how.

use serde::{Deserialize, Serialize};

use crate::codec::{finite2, non_negative, DecodeError, Message};
use crate::messages::Broadcast;

/// A field robot's announcement of itself.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FieldBroadcast {
    pub version: u16,
    /// The sender; must match the id in the key it was published on.
    pub id: u32,
    /// The sender's clock [s since the Unix epoch]: a receiver keeps the newest per
    /// sender, so a reordered older one is not adopted. Freshness is judged by arrival.
    pub time: f64,
    /// The sender's own odometry position [m], in the frame all field robots share.
    pub position: [f64; 2],
    /// The sender's measured velocity [m/s] (odometry, v·h), same frame.
    pub velocity: [f64; 2],
    /// What the FDL broadcasts after its tick (v_j, ρ_j, p_j, m_j, μ_j, h_j, R_c).
    pub broadcast: Broadcast,
}

impl FieldBroadcast {
    /// A field broadcast of the current [`crate::PROTOCOL_VERSION`].
    pub fn new(
        id: u32,
        time: f64,
        position: [f64; 2],
        velocity: [f64; 2],
        broadcast: Broadcast,
    ) -> FieldBroadcast {
        FieldBroadcast {
            version: crate::PROTOCOL_VERSION,
            id,
            time,
            position,
            velocity,
            broadcast,
        }
    }
}

impl Message for FieldBroadcast {
    const NAME: &'static str = "FieldBroadcast";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        non_negative("time", self.time)?;
        finite2("position", &self.position)?;
        finite2("velocity", &self.velocity)?;
        self.broadcast.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{decode, encode};
    use fluidswarm_fdl::FlowVars;

    fn sample() -> FieldBroadcast {
        FieldBroadcast::new(
            3,
            1.7e9,
            [1.0, -2.0],
            [0.1, 0.0],
            Broadcast {
                flow: FlowVars::default(),
                velocity: [0.2, 0.0],
                mass: 1.0,
                viscosity: 0.0,
                smoothing_length: 0.8,
                comm_radius: 2.4,
                param_version: 0,
                param_epoch: 0,
            },
        )
    }

    #[test]
    fn round_trips_and_refuses_bad_values_beside_a_good_one() {
        let good = sample();
        assert_eq!(decode::<FieldBroadcast>(&encode(&good)), Ok(good));
        let mut bad = [good; 5];
        bad[0].position[1] = f64::NAN;
        bad[1].velocity[0] = f64::INFINITY;
        bad[2].time = -1.0;
        bad[3].broadcast.mass = 0.0;
        bad[4].broadcast.comm_radius = f64::NAN;
        for b in bad {
            assert!(
                matches!(
                    decode::<FieldBroadcast>(&encode(&b)),
                    Err(DecodeError::Invalid(_))
                ),
                "{b:?}"
            );
        }
        let mut other = good;
        other.version = crate::PROTOCOL_VERSION - 1;
        assert!(matches!(
            decode::<FieldBroadcast>(&encode(&other)),
            Err(DecodeError::Version { .. })
        ));
    }
}
