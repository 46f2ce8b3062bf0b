//! The bench's work floor (`echo-lockstep-work`): the bare bus's lockstep, on the bench's
//! own keys, with each client doing with its ping what a robot-node does with its frame:
//! decode and validate a real frame of the bench scenario, run the control step
//! (Listing 1, [`Brain::on_frame`]) and answer with the real encoded output. Against the
//! bare floor of the same run it prices the robot's own side of a message; against the
//! robots, everything else a run carries (docs/performance.md).
//!
//! A ping is the round's sequence number (8 bytes, little-endian) and then a frame; the
//! answer is the same number and then the encoded output. The hub sends each client the
//! same frame every round, so the client numbers the ticks itself (the brain refuses a
//! tick it already answered). The frames are taken evenly over the probe's whole block,
//! so that a smaller floor's frames are the size of the bare floor's pings (the block's
//! mean), and the client answers each as its own robot's.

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

    /// The answer to a ping, or None for one that holds no valid frame.
    pub fn answer(&mut self, ping: &[u8]) -> Option<Vec<u8>> {
        let (seq, frame) = ping.split_at_checked(8)?;
        let mut frame: SensorFrame = decode(frame).ok()?;
        self.tick += 1;
        frame.tick = self.tick;
        frame.id = self.brain.id();
        let out = self.brain.on_frame(&frame)?;
        let mut pong = seq.to_vec();
        pong.extend_from_slice(&encode(&out));
        Some(pong)
    }
}

/// The frames of `n` clients: `frames` (the probe's, by robot) taken evenly over the block.
pub fn spread(frames: &[Vec<u8>], n: usize) -> Vec<Vec<u8>> {
    if frames.is_empty() {
        return Vec::new();
    }
    (0..n)
        .map(|i| frames[(i * frames.len() / n.max(1)).min(frames.len() - 1)].clone())
        .collect()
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
        // Another robot's frame is answered as this robot's; a ping without a valid
        // frame is not answered.
        let out = work.answer(&ping(3, &wire.frames[6])).expect("an answer");
        let out: fluidswarm_protocol::RobotOutput = decode(&out[8..]).expect("an output");
        assert_eq!(out.id, 5);
        assert!(work.answer(&3u64.to_le_bytes()).is_none());
        assert!(work.answer(&[1, 2, 3]).is_none());
        let mut torn = ping(4, &wire.frames[5]);
        torn.truncate(torn.len() - 3);
        assert!(work.answer(&torn).is_none());
    }

    #[test]
    fn a_smaller_floor_takes_its_frames_over_the_whole_block() {
        let frames: Vec<Vec<u8>> = (0..10u8).map(|i| vec![i; usize::from(i) + 1]).collect();
        let four = spread(&frames, 4);
        let firsts: Vec<u8> = four.iter().map(|f| f[0]).collect();
        assert_eq!(firsts, [0, 2, 5, 7]);
        assert_eq!(spread(&frames, 10), frames, "the whole block, in order");
        assert!(spread(&[], 3).is_empty());
    }
}
