//! How a robot's output relates to the tick world-sim is at.
//!
//! The frames of tick k are the newest world-sim has sent, so an output can only answer
//! tick k (on time) or an older one (late). An output for a later tick answers no frame:
//! it comes from a confused or hostile client, and taken as the "newest" command it
//! would pin a body in realtime (the held command is the one with the greatest tick), so
//! it is refused and counted instead.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use fluidswarm_protocol::RobotOutput;

/// Where an output's tick falls.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answer {
    /// For the frame of the current tick.
    OnTime,
    /// For an older frame.
    Late,
    /// For a frame not sent yet: refused.
    Future,
}

/// Classify an output for tick `out` while world-sim is at tick `now`.
pub fn classify(out: u64, now: u64) -> Answer {
    match out.cmp(&now) {
        std::cmp::Ordering::Equal => Answer::OnTime,
        std::cmp::Ordering::Less => Answer::Late,
        std::cmp::Ordering::Greater => Answer::Future,
    }
}

/// Realtime: each robot's last command and when it came; a body follows it until the
/// motor watchdog runs out.
#[derive(Debug, Default)]
pub struct Held {
    commands: BTreeMap<u32, (RobotOutput, Instant)>,
}

impl Held {
    /// Offer output `o` at world tick `now`, arrived `at`. Held unless it is for a tick
    /// not sent yet, or older than the command already held.
    pub fn offer(&mut self, o: RobotOutput, now: u64, at: Instant) -> Answer {
        let answer = classify(o.tick, now);
        if answer == Answer::Future {
            return answer;
        }
        if self
            .commands
            .get(&o.id)
            .is_none_or(|(h, _)| o.tick >= h.tick)
        {
            self.commands.insert(o.id, (o, at));
        }
        answer
    }

    /// Forget the robots that have no body any more (`ids` sorted).
    pub fn retain(&mut self, ids: &[u32]) {
        self.commands.retain(|id, _| ids.binary_search(id).is_ok());
    }

    /// The commands younger than `watchdog` at `now`, as outputs of tick `tick`.
    pub fn in_force(&self, tick: u64, now: Instant, watchdog: Duration) -> Vec<RobotOutput> {
        self.commands
            .values()
            .filter(|(_, at)| now.saturating_duration_since(*at) <= watchdog)
            .map(|(o, _)| RobotOutput { tick, ..*o })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fluidswarm_fdl::FlowVars;
    use fluidswarm_protocol::Broadcast;

    fn out(id: u32, tick: u64, vx: f64) -> RobotOutput {
        let b = Broadcast {
            flow: FlowVars::default(),
            velocity: [vx, 0.0],
            mass: 1.0,
            viscosity: 0.0,
            smoothing_length: 0.8,
            comm_radius: 2.0,
            param_version: 0,
            param_epoch: 0,
        };
        RobotOutput::new(id, tick, [vx, 0.0], b)
    }

    #[test]
    fn a_command_for_the_last_tick_does_not_pin_the_body() {
        let mut held = Held::default();
        let t0 = Instant::now();
        let watchdog = Duration::from_millis(500);
        assert_eq!(held.offer(out(3, 10, 0.5), 10, t0), Answer::OnTime);
        assert_eq!(held.offer(out(3, u64::MAX, 0.0), 10, t0), Answer::Future);
        assert_eq!(held.in_force(11, t0, watchdog)[0].velocity, [0.5, 0.0]);
        // The robot's next real command still takes over.
        assert_eq!(held.offer(out(3, 11, 0.25), 11, t0), Answer::OnTime);
        let now = held.in_force(12, t0, watchdog);
        assert_eq!((now[0].tick, now[0].velocity), (12, [0.25, 0.0]));
        // A late one does not replace a newer command, and the watchdog still runs.
        assert_eq!(held.offer(out(3, 9, 1.0), 12, t0), Answer::Late);
        assert_eq!(held.in_force(12, t0, watchdog)[0].velocity, [0.25, 0.0]);
        assert!(held
            .in_force(12, t0 + Duration::from_secs(1), watchdog)
            .is_empty());
        held.retain(&[1, 2]);
        assert!(held.in_force(12, t0, watchdog).is_empty());
    }

    #[test]
    fn outputs_for_ticks_not_sent_yet_are_refused() {
        assert_eq!(classify(7, 7), Answer::OnTime);
        assert_eq!(classify(6, 7), Answer::Late);
        assert_eq!(classify(0, 7), Answer::Late);
        assert_eq!(classify(8, 7), Answer::Future);
        assert_eq!(classify(u64::MAX, 7), Answer::Future);
        assert_eq!(classify(u64::MAX, u64::MAX), Answer::OnTime);
    }
}
