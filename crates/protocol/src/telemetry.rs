//! [`TelemetryPoses`]: world-sim → outside tools on `telemetry/poses`, the bodies and the
//! radio links of one tick, for a live view (`fluidswarm-viewer`). Postcard, like the
//! control path, and validated on receipt like every other message.

use serde::{Deserialize, Serialize};

use crate::codec::{check, finite, finite2, DecodeError, Message};

/// Most robots one [`TelemetryPoses`] may carry (about 45 bytes each).
pub const MAX_POSE_ROBOTS: usize = 4096;
/// Most links one [`TelemetryPoses`] may carry; a sender with more sends none.
pub const MAX_POSE_LINKS: usize = 16_384;

/// One robot's body as a viewer draws it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseEntry {
    pub id: u32,
    /// Position [m].
    pub position: [f64; 2],
    /// Ground height under it [m] (0 without terrain).
    pub z: f64,
    /// Velocity [m/s].
    pub velocity: [f64; 2],
}

/// The bodies after a tick and the broadcasts the radio delivered in it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TelemetryPoses {
    pub version: u16,
    /// World tick.
    pub tick: u64,
    /// Sim time [s].
    pub time: f64,
    /// At most [`MAX_POSE_ROBOTS`].
    pub robots: Vec<PoseEntry>,
    /// (receiver, sender) pairs delivered in the tick, at most [`MAX_POSE_LINKS`].
    pub links: Vec<(u32, u32)>,
}

impl TelemetryPoses {
    /// A message of the current [`crate::PROTOCOL_VERSION`]. More robots than
    /// [`MAX_POSE_ROBOTS`] are cut; more links than [`MAX_POSE_LINKS`] are left out
    /// altogether (a partial graph would draw a split swarm that is not split).
    pub fn new(
        tick: u64,
        time: f64,
        mut robots: Vec<PoseEntry>,
        mut links: Vec<(u32, u32)>,
    ) -> Self {
        robots.truncate(MAX_POSE_ROBOTS);
        if links.len() > MAX_POSE_LINKS {
            links.clear();
        }
        TelemetryPoses {
            version: crate::PROTOCOL_VERSION,
            tick,
            time,
            robots,
            links,
        }
    }
}

impl Message for TelemetryPoses {
    const NAME: &'static str = "TelemetryPoses";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        finite("time", self.time)?;
        let (n, l) = (self.robots.len(), self.links.len());
        check(n <= MAX_POSE_ROBOTS, || {
            format!("{n} robots, at most {MAX_POSE_ROBOTS}")
        })?;
        check(l <= MAX_POSE_LINKS, || {
            format!("{l} links, at most {MAX_POSE_LINKS}")
        })?;
        for r in &self.robots {
            finite2("position", &r.position)?;
            finite("z", r.z)?;
            finite2("velocity", &r.velocity)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{decode, encode};

    fn entry(id: u32) -> PoseEntry {
        PoseEntry {
            id,
            position: [1.0, 2.0],
            z: 0.0,
            velocity: [0.1, 0.0],
        }
    }

    #[test]
    fn poses_round_trip() {
        let m = TelemetryPoses::new(7, 0.35, vec![entry(0), entry(1)], vec![(0, 1), (1, 0)]);
        assert_eq!(decode::<TelemetryPoses>(&encode(&m)), Ok(m));
    }

    #[test]
    fn non_finite_numbers_and_too_many_items_are_refused() {
        let mut m = TelemetryPoses::new(1, 0.0, vec![entry(0)], Vec::new());
        m.robots[0].velocity[1] = f64::NAN;
        assert!(matches!(
            decode::<TelemetryPoses>(&encode(&m)),
            Err(DecodeError::Invalid(_))
        ));
        let mut m = TelemetryPoses::new(1, 0.0, Vec::new(), Vec::new());
        m.time = f64::INFINITY;
        assert!(decode::<TelemetryPoses>(&encode(&m)).is_err());
        let mut m = TelemetryPoses::new(1, 0.0, Vec::new(), Vec::new());
        m.links = vec![(0, 1); MAX_POSE_LINKS + 1];
        assert!(matches!(
            decode::<TelemetryPoses>(&encode(&m)),
            Err(DecodeError::Invalid(_))
        ));
        let mut m = TelemetryPoses::new(1, 0.0, Vec::new(), Vec::new());
        m.robots = vec![entry(0); MAX_POSE_ROBOTS + 1];
        assert!(decode::<TelemetryPoses>(&encode(&m)).is_err());
    }

    #[test]
    fn the_constructor_keeps_a_message_within_its_limits() {
        let m = TelemetryPoses::new(
            1,
            0.0,
            vec![entry(0); MAX_POSE_ROBOTS + 5],
            vec![(0, 1); MAX_POSE_LINKS + 1],
        );
        assert_eq!(m.robots.len(), MAX_POSE_ROBOTS);
        assert!(m.links.is_empty());
        let bytes = encode(&m);
        assert!(bytes.len() <= crate::MAX_MESSAGE_BYTES, "{}", bytes.len());
        assert!(decode::<TelemetryPoses>(&bytes).is_ok());
    }
}
