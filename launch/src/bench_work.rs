//! The bench's work floor (`echo-lockstep-work`): the bare bus's lockstep, on the bench's
//! own keys, with each client doing with its ping what a robot-node does with its frame:
//! decode and validate a real frame of the bench scenario, run the control step
//! (Listing 1, [`Brain::on_frame`]) and answer with the real encoded output. Against the
//! bare floor of the same run it prices the robot's own side of a message; against the
//! robots, everything else a run carries (docs/performance.md).
//!
//! A ping is the round's sequence number (8 bytes, little-endian) and then the client's
//! frame; the answer is the same number and then the encoded output. The hub sends the
//! same frame every round, so the client numbers the ticks itself: the brain refuses a
//! tick it already answered.

use std::path::Path;

use anyhow::anyhow;
use fluidswarm_protocol::{decode, encode, SensorFrame};
use robot_node::Brain;

/// One client's robot: the brain of the bench scenario's robot `id`.
#[derive(Debug)]
pub struct Work {
    brain: Brain,
    tick: u64,
}

impl Work {
    /// The brain of robot `id` of the scenario file the probe ran (`bench::wire_sizes`).
    pub fn new(scenario: &Path, id: u32) -> anyhow::Result<Work> {
        let scenario = crate::check(scenario, &[])?;
        let brain = Brain::new(id, scenario.robot_params(id), scenario.guidance())
            .map_err(|e| anyhow!("{e}"))?
            .with_body(scenario.body_of(id));
        Ok(Work { brain, tick: 0 })
    }

    /// The answer to a ping, or None for one that holds no frame of this robot.
    pub fn answer(&mut self, ping: &[u8]) -> Option<Vec<u8>> {
        let (seq, frame) = ping.split_at_checked(8)?;
        let mut frame: SensorFrame = decode(frame).ok()?;
        self.tick += 1;
        frame.tick = self.tick;
        let out = self.brain.on_frame(&frame)?;
        let mut pong = seq.to_vec();
        pong.extend_from_slice(&encode(&out));
        Some(pong)
    }
}

/// The ping of round `seq` to a client whose frame is `frame`.
pub fn ping(seq: u64, frame: &[u8]) -> Vec<u8> {
    let mut p = Vec::with_capacity(8 + frame.len());
    p.extend_from_slice(&seq.to_le_bytes());
    p.extend_from_slice(frame);
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_client_answers_each_round_with_its_robots_real_output() {
        let dir = tempfile::tempdir().expect("dir");
        let wire = crate::bench::wire_sizes(dir.path(), 16).expect("probe");
        assert_eq!(wire.frames.len(), 16);
        let mut work = Work::new(&wire.scenario, 5).expect("brain");
        for seq in [u64::MAX - 1, u64::MAX - 2, 1, 2] {
            let pong = work.answer(&ping(seq, &wire.frames[5])).expect("an answer");
            assert_eq!(pong[..8], seq.to_le_bytes(), "the round comes back first");
            let out: fluidswarm_protocol::RobotOutput = decode(&pong[8..]).expect("an output");
            assert_eq!(out.id, 5);
            assert!(out.velocity.iter().all(|v| v.is_finite()), "{out:?}");
        }
        // Another robot's frame, and a ping with no frame at all, get no answer.
        assert!(work.answer(&ping(3, &wire.frames[6])).is_none());
        assert!(work.answer(&3u64.to_le_bytes()).is_none());
        assert!(work.answer(&[1, 2, 3]).is_none());
    }
}
