//! The CCL link: in lockstep with `--ccl`, the ccl-operator is part of the round. At the
//! ticks [`round_due`] names the world queries `ccl/round` with the bodies at the start
//! of the tick, before the frames go out, and takes the decision: the parameter set in
//! force from this tick (named in every frame), the robots to admit at this tick, and the
//! CCL's next round. The robots it injects are waited for while they keep joining
//! ([`crate::join_wait`]: `join_timeout_s` without one, `join_cap_s` at most).
//!
//! A CCL that misses its deadline is asked again at its next round, at most
//! [`MAX_ROUND_GAP_TICKS`] on; the run goes on and is marked irreproducible. One that
//! goes away is not asked again until its liveliness token is announced anew
//! ([`World::on_membership`]).

use std::time::Duration;

use fluidswarm_bus::decode_payload;
use fluidswarm_protocol::{encode, Authority, CclDecision, CclRound, RegionOp, RobotOutput};

use crate::answer::{classify, Answer};
use crate::join_wait::JoinWait;
use crate::world::World;
use crate::{recorder, MAX_ROUND_GAP_TICKS};

/// The CCL's part in the lockstep round.
#[derive(Debug, Default)]
pub(crate) struct CclLink {
    /// Its liveliness token is up.
    pub(crate) alive: bool,
    /// It went away after rounds ran: not asked again until its token is announced anew.
    pub(crate) lost: bool,
    /// The tick its last decision named; `None` before the first round or when it has
    /// nothing scheduled.
    pub(crate) next_round: Option<u64>,
    /// The tick of the last round.
    pub(crate) last_round: Option<u64>,
}

/// Whether the CCL's round is due at `tick`: before the first round, at the tick the last
/// decision named, or [`MAX_ROUND_GAP_TICKS`] after the last round. The in-process oracle
/// keeps the same schedule.
pub fn round_due(last_round: Option<u64>, next_round: Option<u64>, tick: u64) -> bool {
    match last_round {
        None => true,
        Some(last) => {
            next_round.is_some_and(|n| n <= tick)
                || tick >= last.saturating_add(MAX_ROUND_GAP_TICKS)
        }
    }
}

impl CclLink {
    fn due(&self, tick: u64) -> bool {
        self.alive && !self.lost && round_due(self.last_round, self.next_round, tick)
    }

    /// The round of `tick` got no decision. Asked again at the next round the schedule
    /// has with no decision (at most [`MAX_ROUND_GAP_TICKS`] on): a CCL that was only
    /// busy is back in the loop, and one that is gone costs one timeout per round, not
    /// one per tick.
    fn missed(&mut self, tick: u64) {
        self.last_round = Some(tick);
        self.next_round = None;
    }
}

impl<'s> World<'s> {
    /// The CCL's round at the current tick, if it is due: ask, take its decision, and
    /// wait for the robots it injects (they are admitted at this tick).
    pub(crate) async fn ccl_round(&mut self) {
        let tick = self.sim.tick();
        if !self.ccl.as_ref().is_some_and(|l| l.due(tick)) {
            return;
        }
        let timeout = Duration::from_millis(self.scenario.lockstep_timeout_ms);
        let mut early = Vec::new();
        let decision = self.ask_ccl(tick, timeout, &mut early).await;
        self.take_early(early, tick);
        let Some(link) = self.ccl.as_mut() else {
            return;
        };
        let d = match decision {
            Ok(d) => d,
            Err(why) => {
                link.missed(tick);
                if self.ccl_missed.len() < recorder::MAX_MISSED_ROUNDS {
                    self.ccl_missed.push(tick);
                }
                self.irreproducible(format!("the CCL missed the round of tick {tick}: {why}"));
                return;
            }
        };
        link.last_round = Some(tick);
        link.next_round = d.next_round;
        self.in_force = Some(d.set.stamp());
        // The world holds every body to the set in force from this tick on.
        self.sim.set_authority(Authority::from_set(&d.set));
        self.region_op(RegionOp::Hold(Box::new(d.set.clone())));
        if d.admit.is_empty() {
            return;
        }
        let want: Vec<u32> = d.admit.iter().map(|a| a.id).collect();
        self.deployed.extend(want.iter().copied());
        let began = tokio::time::Instant::now();
        let mut wait = JoinWait::of(&self.scenario);
        let mut early = Vec::new();
        // Its Hello, not only its token: a node says hello once it listens for frames.
        let ready = |w: &Self, id: &u32| w.alive.contains(id) && w.hellos.contains_key(id);
        loop {
            let n = want.iter().filter(|id| ready(self, id)).count();
            wait.note(n, began.elapsed());
            if n == want.len() || wait.gave_up(began.elapsed()).is_some() {
                break;
            }
            let until = began + wait.deadline();
            match self.next_event(until).await {
                Some(e) => {
                    if let Some(o) = self.on_membership(e) {
                        early.push(o);
                    }
                }
                None if tokio::time::Instant::now() >= until => {}
                // Shut down, or the session is going away.
                None => break,
            }
        }
        let missing: Vec<u32> = want.iter().copied().filter(|id| !ready(self, id)).collect();
        for a in d.admit.iter().filter(|a| !missing.contains(&a.id)) {
            // The decision's spawn point, whatever the robot's Hello says (one that has
            // not come yet is admitted where its own Hello says, when it does).
            self.hellos.insert(a.id, a.spawn);
            self.candidates.insert(a.id);
        }
        if !missing.is_empty() && !self.shutdown.is_triggered() {
            self.irreproducible(format!(
                "injected robots {missing:?} did not join at tick {tick}"
            ));
        }
        self.take_early(early, tick);
    }

    /// Outputs that came in before the frames of `tick` went out: late answers to older
    /// frames, or answers to frames never sent.
    fn take_early(&mut self, early: Vec<RobotOutput>, tick: u64) {
        for o in early {
            match classify(o.tick, tick) {
                Answer::Late => self.late_answer(&o),
                // No frame of this tick has gone out yet: an answer for it is not real.
                Answer::OnTime | Answer::Future => self.refuse_future(&o, tick),
            }
        }
    }

    /// One `ccl/round` query; the CCL's decision for `tick`.
    ///
    /// The subscribers are drained while it is out (membership applied, outputs into
    /// `early`): zenoh blocks its receive thread on a full subscriber queue, and Hellos
    /// at 4 Hz from every robot not yet running would fill them and keep the answer out.
    async fn ask_ccl(
        &mut self,
        tick: u64,
        timeout: Duration,
        early: &mut Vec<RobotOutput>,
    ) -> Result<CclDecision, String> {
        let payload = encode(&CclRound::new(self.sim.state()));
        let replies = self
            .session
            .get(self.keys.ccl_round())
            .payload(payload)
            .timeout(timeout)
            .await
            .map_err(|e| e.to_string())?;
        let mut why = format!("no answer within {timeout:?}");
        // zenoh ends the query at `timeout`; the margin lets its own reply say so.
        let deadline = tokio::time::Instant::now() + timeout + Duration::from_millis(500);
        loop {
            let next = tokio::select! {
                biased;
                r = replies.recv_async() => Ok(r),
                e = self.next_event(deadline) => Err(e),
            };
            let reply = match next {
                Ok(Ok(reply)) => reply,
                // Every reply is in (or zenoh's timeout ended the query).
                Ok(Err(_)) => break,
                Err(Some(event)) => {
                    early.extend(self.on_membership(event));
                    continue;
                }
                Err(None) => break,
            };
            let sample = match reply.result() {
                Ok(s) => s,
                Err(e) => {
                    // Text for the log, cut short: the payload came over the bus.
                    let bytes = e.payload().to_bytes();
                    let text: String = String::from_utf8_lossy(&bytes).chars().take(200).collect();
                    why = format!("error reply: {text}");
                    continue;
                }
            };
            match decode_payload::<CclDecision>(sample.payload()) {
                Ok(d) if d.tick == tick => return Ok(d),
                Ok(d) => {
                    why = format!("a decision for tick {} instead of {tick}", d.tick);
                    self.rejects.reject("round", "tick", &why);
                }
                Err(e) => {
                    self.rejects.reject("round", e.kind(), &e);
                    why = e.to_string();
                }
            }
        }
        Err(why)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ccl_that_missed_a_round_is_asked_again_at_the_next_round() {
        let mut link = CclLink {
            alive: true,
            last_round: Some(80),
            next_round: Some(100),
            ..Default::default()
        };
        assert!(link.due(100), "the round its decision named");
        link.missed(100);
        // Not at every tick after the miss, and not never: at the next round.
        assert!(!link.due(101));
        assert!(!link.due(100 + MAX_ROUND_GAP_TICKS - 1));
        assert!(link.due(100 + MAX_ROUND_GAP_TICKS));
        // Missed again: the same schedule from the new miss.
        link.missed(120);
        assert!(!link.due(121) && link.due(120 + MAX_ROUND_GAP_TICKS));
    }
}
