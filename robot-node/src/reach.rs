//! Whether the hub still reads this robot's link, asked while the robot announces in
//! vain. Pure: the node passes the clock in and runs the query.
//!
//! zenoh can leave a client holding a session whose hub never reads it: the hub sends
//! its OpenAck, then its `accept_timeout` cancels the rest of the handshake before the
//! link's receive task starts (zenoh-transport 1.10.2, `init_new_transport_unicast`
//! awaits `notify_new_link_unicast` after `send_open_ack`). The hub's keep-alives keep
//! the client's lease alive, and nothing the client sends arrives: not its
//! declarations, not its Hello. zenoh's own reconnection never starts, because to the
//! client the link is up. A 2000-robot start under load left 41 robots so, announcing
//! for minutes into nothing. The hub's side has no lease running either, so only the
//! robot can notice.
//!
//! The question is a liveliness query for the robot's own token key: a hub that reads
//! the link answers at once (zenoh's `DeclareFinal`, with or without tokens); one that
//! does not lets the query time out. It is asked only while nothing proves the link:
//! while a native robot announces (frames come only over a link the hub reads), and
//! while a field robot (`--ros2`) lacks an input (its odometry and scan come through the
//! same router). After [`REACH_MISSES`] unanswered in a row the node opens a new
//! session.

use std::time::Duration;

use tokio::time::Instant;

/// How long a robot announces before it first asks whether the hub hears it, and
/// between questions the hub answered. A 2000-robot start waits about this long for its
/// first tick with a hub that hears fine; each question then is one small message per
/// robot at a hub already at its busiest.
pub const REACH_EVERY: Duration = Duration::from_secs(30);
/// Unanswered questions in a row that end the session. One can be a hub too busy to
/// answer in time; two in a row, right after each other, are a link it does not read.
pub const REACH_MISSES: u32 = 2;
/// The robot's `routing/interests/timeout` [ms] (zenoh's default 10 000): how long its
/// zenoh waits for the hub to finish a query before finishing it itself. At a 2000-robot
/// start on two cores (load average 150), a third of the robots waited over 5 s for
/// their answer; a link the hub does not read never gets one.
pub const INTERESTS_TIMEOUT_MS: u64 = 40_000;

/// The wait for an answer: half of zenoh's interest timeout (`routing/interests/timeout`,
/// [`INTERESTS_TIMEOUT_MS`] unless the config file sets it). After that timeout the
/// client's own router gives up on the hub and finishes the query itself, which would
/// read as an answer.
pub fn probe_timeout(interests_timeout: Duration) -> Duration {
    interests_timeout / 2
}

/// What the node should do about the hub's hearing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Nothing now.
    Wait,
    /// Send the question.
    Ask,
    /// The hub did not answer [`REACH_MISSES`] times in a row: open a new session.
    Reopen,
}

/// The robot's view of whether the hub reads its link.
#[derive(Debug, Clone, Default)]
pub struct Reach {
    /// When the next question is due; `None` while frames come or one is out.
    next: Option<Instant>,
    asking: bool,
    misses: u32,
}

impl Reach {
    /// Look at `now`, announcing or not: whether to ask. Frames coming (not announcing)
    /// prove the link both ways and put the first question [`REACH_EVERY`] after the
    /// next announcement begins.
    pub fn on_timer(&mut self, now: Instant, announcing: bool) -> Step {
        if !announcing {
            self.next = None;
            self.misses = 0;
            return Step::Wait;
        }
        if self.asking {
            return Step::Wait;
        }
        match self.next {
            None => {
                self.next = Some(now + REACH_EVERY);
                Step::Wait
            }
            Some(at) if now >= at => {
                self.asking = true;
                self.next = None;
                Step::Ask
            }
            Some(_) => Step::Wait,
        }
    }

    /// When [`Reach::on_timer`] wants to look next, if it does.
    pub fn next_check(&self) -> Option<Instant> {
        self.next.filter(|_| !self.asking)
    }

    /// The answer to the question out, at `now`: whether the hub answered. After a
    /// first miss [`Reach::on_timer`] asks again at once.
    pub fn answered(&mut self, now: Instant, answered: bool) -> Step {
        self.asking = false;
        if answered {
            self.misses = 0;
            self.next = Some(now + REACH_EVERY);
            return Step::Wait;
        }
        self.misses += 1;
        if self.misses >= REACH_MISSES {
            self.misses = 0;
            self.next = None;
            return Step::Reopen;
        }
        // The miss took a whole timeout already: ask again at once.
        self.next = Some(now);
        Step::Wait
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: Duration = Duration::from_secs(1);

    #[test]
    fn the_first_question_comes_after_announcing_for_a_while() {
        let t0 = Instant::now();
        let mut r = Reach::default();
        assert_eq!(r.on_timer(t0, true), Step::Wait);
        assert_eq!(r.next_check(), Some(t0 + REACH_EVERY));
        assert_eq!(r.on_timer(t0 + REACH_EVERY - S, true), Step::Wait);
        assert_eq!(r.on_timer(t0 + REACH_EVERY, true), Step::Ask);
        // One question at a time.
        assert_eq!(r.next_check(), None);
        assert_eq!(r.on_timer(t0 + REACH_EVERY * 3, true), Step::Wait);
    }

    #[test]
    fn frames_coming_ask_nothing_and_start_the_wait_over() {
        let t0 = Instant::now();
        let mut r = Reach::default();
        r.on_timer(t0, true);
        assert_eq!(r.on_timer(t0 + 10 * S, false), Step::Wait);
        assert_eq!(r.next_check(), None);
        assert_eq!(r.on_timer(t0 + 100 * S, false), Step::Wait);
        // Announcing again: the full wait again, not a question at once.
        assert_eq!(r.on_timer(t0 + 200 * S, true), Step::Wait);
        assert_eq!(r.on_timer(t0 + 200 * S + REACH_EVERY - S, true), Step::Wait);
        assert_eq!(r.on_timer(t0 + 200 * S + REACH_EVERY, true), Step::Ask);
    }

    #[test]
    fn an_answer_puts_off_the_next_question() {
        let t0 = Instant::now();
        let mut r = Reach::default();
        r.on_timer(t0, true);
        assert_eq!(r.on_timer(t0 + REACH_EVERY, true), Step::Ask);
        let at = t0 + REACH_EVERY + S;
        assert_eq!(r.answered(at, true), Step::Wait);
        assert_eq!(r.next_check(), Some(at + REACH_EVERY));
        assert_eq!(r.on_timer(at + REACH_EVERY - S, true), Step::Wait);
        assert_eq!(r.on_timer(at + REACH_EVERY, true), Step::Ask);
    }

    #[test]
    fn two_misses_in_a_row_reopen_and_an_answer_between_them_does_not() {
        let t0 = Instant::now();
        let mut r = Reach::default();
        r.on_timer(t0, true);
        assert_eq!(r.on_timer(t0 + REACH_EVERY, true), Step::Ask);
        // A miss asks again at once.
        assert_eq!(r.answered(t0 + 20 * S, false), Step::Wait);
        assert_eq!(r.next_check(), Some(t0 + 20 * S));
        assert_eq!(r.on_timer(t0 + 20 * S, true), Step::Ask);
        // Answered: the misses start over.
        assert_eq!(r.answered(t0 + 21 * S, true), Step::Wait);
        assert_eq!(r.on_timer(t0 + 21 * S + REACH_EVERY, true), Step::Ask);
        assert_eq!(r.answered(t0 + 40 * S, false), Step::Wait);
        assert_eq!(r.on_timer(t0 + 40 * S, true), Step::Ask);
        assert_eq!(r.answered(t0 + 45 * S, false), Step::Reopen);
        // After the reopen the wait starts over with the next announcement.
        assert_eq!(r.next_check(), None);
        assert_eq!(r.on_timer(t0 + 46 * S, true), Step::Wait);
        assert_eq!(r.next_check(), Some(t0 + 46 * S + REACH_EVERY));
    }

    #[test]
    fn the_wait_for_an_answer_stays_inside_zenohs_interest_timeout() {
        let d = Duration::from_secs(10);
        assert_eq!(probe_timeout(d), Duration::from_secs(5));
        assert!(probe_timeout(d) < d);
    }
}
