//! Whether the world is talking to this robot, from the frames it accepted: announcing
//! (Hello) until the first one, a warning when they stop, and announcing again when they
//! stay away. Pure: the node passes the clock in.
//!
//! Only frames the [`crate::Brain`] accepts (this robot's, with a newer tick) count. A
//! stale frame refreshing the clock would let one forged frame at tick `u64::MAX` deafen
//! the robot for good: every real frame after it is stale, yet "frames are coming".

use std::time::Duration;

use tokio::time::Instant;

/// Frames stopped for this long: warn once, we are holding still. The bound grows with
/// the pace of the frames ([`Presence::stall_after`]).
pub const STALL_WARN_AFTER: Duration = Duration::from_secs(1);
/// Frames stopped for this long: announce again (a restarted world-sim re-adds us) and
/// accept its ticks from 0 again. The bound grows with the pace of the frames
/// ([`Presence::reannounce_after`]).
pub const REANNOUNCE_AFTER: Duration = Duration::from_secs(2);
/// The quiet bounds are at least this many of the longest recent gap between frames: a
/// lockstep world of two thousand robots ticks every 1–2 s, and fixed bounds of 1 s and
/// 2 s had every robot warn at every tick and announce again, two thousand Hellos more
/// load on the world that was slow already.
const STALL_GAPS: u32 = 2;
const REANNOUNCE_GAPS: u32 = 4;
/// However slow the frames were, a world silent this long is looked for again.
pub const MAX_REANNOUNCE_AFTER: Duration = Duration::from_secs(30);

/// How far past a quiet bound [`Presence::next_check`] looks, so the bound is passed.
const CHECK_SLACK: Duration = Duration::from_millis(1);

/// What an accepted frame ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Heard {
    /// The first frame since we (re)announced.
    First,
    /// Frames are back after a stall warning.
    Resumed,
    /// Frames keep coming.
    Running,
}

/// What the quiet since the last accepted frame calls for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quiet {
    /// Nothing new.
    Nothing,
    /// Warn once: holding still for this long.
    Stalled(Duration),
    /// Announce again and forget the last tick ([`crate::Brain::reset_ticks`]).
    Reannounce(Duration),
}

/// The robot's view of whether frames are coming.
#[derive(Debug, Clone)]
pub struct Presence {
    last_frame: Option<Instant>,
    announcing: bool,
    stall_warned: bool,
    /// Hellos sent since announcing began: each doubles the wait for the next.
    hellos: u32,
    /// The longest gap between two accepted frames of a run, an eighth less with every
    /// frame after it: the pace the quiet bounds scale with.
    gap: Duration,
}

impl Default for Presence {
    fn default() -> Self {
        Presence {
            last_frame: None,
            announcing: true,
            stall_warned: false,
            hellos: 0,
            gap: Duration::ZERO,
        }
    }
}

/// The pace of Hello while announcing: the first at once, then `first`, doubling with
/// each one up to `max`. A robot the world took in hears nothing until the first tick,
/// which in a big swarm comes after every other robot joined: a thousand robots
/// repeating Hello four times a second all that while were 4 000 messages a second at
/// the hub for nothing. A world that missed one still hears the next within `max`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HelloPace {
    pub first: Duration,
    pub max: Duration,
}

impl HelloPace {
    /// The wait after the `sent`-th Hello (1-based) of an announcement.
    pub fn after(&self, sent: u32) -> Duration {
        let doublings = sent.saturating_sub(1).min(16);
        self.first.saturating_mul(1 << doublings).min(self.max)
    }
}

impl Presence {
    /// Sending Hello: no accepted frame yet, or none for [`REANNOUNCE_AFTER`].
    pub fn announcing(&self) -> bool {
        self.announcing
    }

    /// An accepted frame arrived at `now`.
    pub fn heard(&mut self, now: Instant) -> Heard {
        let was = if self.announcing {
            Heard::First
        } else if self.stall_warned {
            Heard::Resumed
        } else {
            Heard::Running
        };
        // The wait for the first frame is the join, not the world's pace.
        if let (false, Some(last)) = (self.announcing, self.last_frame) {
            let gap = now.saturating_duration_since(last);
            self.gap = gap.max(self.gap - self.gap / 8);
        }
        self.last_frame = Some(now);
        self.announcing = false;
        self.stall_warned = false;
        self.hellos = 0;
        was
    }

    /// A Hello went out.
    pub fn said_hello(&mut self) {
        self.hellos = self.hellos.saturating_add(1);
    }

    /// The quiet after which we warn: [`STALL_WARN_AFTER`], or two of the recent gaps
    /// between frames if longer, and below [`Presence::reannounce_after`].
    pub fn stall_after(&self) -> Duration {
        STALL_WARN_AFTER
            .max(self.gap.saturating_mul(STALL_GAPS))
            .min(MAX_REANNOUNCE_AFTER / 2)
    }

    /// The quiet after which we announce again: [`REANNOUNCE_AFTER`], or four of the
    /// recent gaps between frames if longer, at most [`MAX_REANNOUNCE_AFTER`].
    pub fn reannounce_after(&self) -> Duration {
        REANNOUNCE_AFTER
            .max(self.gap.saturating_mul(REANNOUNCE_GAPS))
            .min(MAX_REANNOUNCE_AFTER)
    }

    /// When [`Presence::on_timer`] is due next, seen at `now`: while announcing, when the
    /// next Hello is due at `pace`; else just after the quiet since the last frame
    /// passes its next bound. Frames that keep coming move that bound on, so a running
    /// robot looks about once per [`STALL_WARN_AFTER`], not once per Hello period:
    /// on a host of hundreds of robots, each wake-up is a thread switch.
    pub fn next_check(&self, now: Instant, pace: HelloPace) -> Instant {
        let bound = match self.last_frame {
            Some(last) if !self.announcing && !self.stall_warned => last + self.stall_after(),
            Some(last) if !self.announcing => last + self.reannounce_after(),
            _ => return now + pace.after(self.hellos),
        };
        // `on_timer` asks for a quiet longer than the bound; a bound already passed
        // changed the state there, so this is never a busy loop.
        bound.max(now) + CHECK_SLACK
    }

    /// Periodic check at `now`.
    pub fn on_timer(&mut self, now: Instant) -> Quiet {
        let Some(last) = self.last_frame else {
            return Quiet::Nothing;
        };
        let quiet = now.saturating_duration_since(last);
        if quiet > self.reannounce_after() && !self.announcing {
            self.announcing = true;
            self.stall_warned = true;
            self.hellos = 0;
            return Quiet::Reannounce(quiet);
        }
        if quiet > self.stall_after() && !self.stall_warned {
            self.stall_warned = true;
            return Quiet::Stalled(quiet);
        }
        Quiet::Nothing
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Brain;
    use fluidswarm_fdl::{FluidParams, Guidance, ParamError};
    use fluidswarm_protocol::{SensorFrame, PROTOCOL_VERSION};

    fn frame(tick: u64) -> SensorFrame {
        SensorFrame {
            version: PROTOCOL_VERSION,
            id: 2,
            tick,
            time: 0.0,
            position: [0.0, 0.0],
            z: 0.0,
            velocity: [0.0, 0.0],
            obstacles: Vec::new(),
            neighbors: Vec::new(),
            params: None,
            drive: None,
        }
    }

    /// What the node does with a frame: only an accepted one counts as heard.
    fn deliver(b: &mut Brain, p: &mut Presence, f: &SensorFrame, now: Instant) -> bool {
        if !b.accepts(f) {
            return false;
        }
        p.heard(now);
        b.on_frame(f).is_some()
    }

    #[test]
    fn a_forged_last_tick_does_not_deafen_the_robot() -> Result<(), ParamError> {
        let mut b = Brain::new(2, FluidParams::default(), Guidance::None)?;
        let mut p = Presence::default();
        let t0 = Instant::now();
        let ms = |n: u64| t0 + Duration::from_millis(n);
        assert!(p.announcing());
        assert!(deliver(&mut b, &mut p, &frame(10), ms(0)));
        assert!(!p.announcing());
        assert!(deliver(&mut b, &mut p, &frame(u64::MAX), ms(50)));
        // The world goes on at 11, 12, … every 50 ms: all stale, none heard.
        let mut now = 100;
        let mut quiet = Vec::new();
        while now <= 3_000 {
            assert!(!deliver(&mut b, &mut p, &frame(now / 50 + 10), ms(now)));
            match p.on_timer(ms(now)) {
                Quiet::Nothing => {}
                Quiet::Reannounce(q) => {
                    b.reset_ticks();
                    quiet.push(q);
                    break;
                }
                Quiet::Stalled(q) => quiet.push(q),
            }
            now += 50;
        }
        assert_eq!(quiet.len(), 2, "warned, then announced again: {quiet:?}");
        assert!(quiet[0] > STALL_WARN_AFTER && quiet[1] > REANNOUNCE_AFTER);
        assert!(p.announcing());
        // The next real frame is answered again.
        assert!(deliver(&mut b, &mut p, &frame(now / 50 + 11), ms(now + 50)));
        assert!(!p.announcing());
        Ok(())
    }

    #[test]
    fn heard_reports_first_resumed_and_running() {
        let mut p = Presence::default();
        let t0 = Instant::now();
        let ms = |n: u64| t0 + Duration::from_millis(n);
        assert_eq!(
            p.on_timer(ms(5_000)),
            Quiet::Nothing,
            "never heard: just announce"
        );
        assert_eq!(p.heard(ms(0)), Heard::First);
        assert_eq!(p.heard(ms(50)), Heard::Running);
        assert!(matches!(p.on_timer(ms(1_200)), Quiet::Stalled(_)));
        assert_eq!(p.on_timer(ms(1_300)), Quiet::Nothing, "warned once");
        assert_eq!(p.heard(ms(1_400)), Heard::Resumed);
        // A single long gap (the robot itself was stopped) announces at once.
        assert!(matches!(p.on_timer(ms(9_000)), Quiet::Reannounce(_)));
        assert_eq!(p.on_timer(ms(9_250)), Quiet::Nothing);
        assert_eq!(p.heard(ms(9_300)), Heard::First);
    }

    /// The node sleeps until `next_check` and calls `on_timer` then: the warning and the
    /// new announcement come just after their bounds, while frames that keep coming
    /// wake it once a second; announcing, it looks every period.
    #[test]
    fn next_check_follows_the_quiet_bounds() {
        let mut p = Presence::default();
        let t0 = Instant::now();
        let ms = |n: u64| t0 + Duration::from_millis(n);
        let hello = HelloPace {
            first: Duration::from_millis(250),
            max: Duration::from_secs(2),
        };
        p.said_hello();
        assert_eq!(
            p.next_check(ms(0), hello),
            ms(250),
            "announcing: the first period after the first Hello"
        );
        p.heard(ms(100));
        let first = p.next_check(ms(100), hello);
        assert_eq!(first, ms(1_101), "running: just past the warning bound");
        // Frames every 50 ms: the check at 1.101 s finds nothing and looks a second on.
        for k in 1..=20 {
            p.heard(ms(100 + 50 * k));
        }
        assert_eq!(p.on_timer(first), Quiet::Nothing);
        assert_eq!(p.next_check(first, hello), ms(2_101));
        // Frames stop at 1.1 s: a warning just past 2.1 s, announcing just past 3.1 s.
        let warn = p.next_check(ms(2_000), hello);
        assert!(matches!(p.on_timer(warn), Quiet::Stalled(_)));
        let again = p.next_check(warn, hello);
        assert_eq!(again, ms(3_101));
        assert_eq!(
            p.on_timer(ms(3_099)),
            Quiet::Nothing,
            "not before the bound"
        );
        assert!(matches!(p.on_timer(again), Quiet::Reannounce(_)));
        p.said_hello();
        assert_eq!(
            p.next_check(again, hello),
            again + hello.first,
            "announcing again starts at the first period"
        );
        // A bound long passed (the host was suspended) is looked at at once.
        let mut late = Presence::default();
        late.heard(ms(0));
        assert_eq!(late.next_check(ms(60_000), hello), ms(60_001));
        assert!(matches!(late.on_timer(ms(60_001)), Quiet::Reannounce(_)));
    }

    /// A world that ticks every 1.5 s is not taken for a stalled or a lost one: the
    /// bounds grow to two and four gaps, and shrink back when the frames speed up.
    #[test]
    fn the_quiet_bounds_follow_the_pace_of_the_frames() {
        let mut p = Presence::default();
        let t0 = Instant::now();
        let ms = |n: u64| t0 + Duration::from_millis(n);
        // The first frame after a 60 s join: the join is not a gap.
        p.heard(ms(60_000));
        assert_eq!(p.reannounce_after(), REANNOUNCE_AFTER);
        for k in 1..=5 {
            p.heard(ms(60_000 + 1_500 * k));
        }
        let last = ms(67_500);
        assert_eq!(p.stall_after(), Duration::from_secs(3));
        assert_eq!(p.reannounce_after(), Duration::from_secs(6));
        assert_eq!(
            p.on_timer(last + Duration::from_millis(2_900)),
            Quiet::Nothing
        );
        assert!(matches!(
            p.on_timer(last + Duration::from_millis(3_100)),
            Quiet::Stalled(_)
        ));
        assert_eq!(
            p.on_timer(last + Duration::from_millis(5_900)),
            Quiet::Nothing
        );
        assert!(matches!(
            p.on_timer(last + Duration::from_millis(6_100)),
            Quiet::Reannounce(_)
        ));
        // Frames at 50 ms again: after some forty the fixed bounds are back.
        let mut at = last + Duration::from_millis(6_200);
        p.heard(at);
        for _ in 0..40 {
            at += Duration::from_millis(50);
            p.heard(at);
        }
        assert_eq!(p.stall_after(), STALL_WARN_AFTER);
        assert_eq!(p.reannounce_after(), REANNOUNCE_AFTER);
        // A world that once paused a minute is still looked for within the cap.
        let mut q = Presence::default();
        q.heard(ms(0));
        q.heard(ms(60_000));
        assert_eq!(q.reannounce_after(), MAX_REANNOUNCE_AFTER);
        assert!(q.stall_after() < q.reannounce_after());
    }

    /// Hello backs off while nothing comes: 250 ms, 0.5 s, 1 s, then every 2 s; a frame
    /// and a new announcement start it over.
    #[test]
    fn hello_backs_off_to_its_cap_and_starts_over() {
        let pace = HelloPace {
            first: Duration::from_millis(250),
            max: Duration::from_secs(2),
        };
        let waits: Vec<u64> = (1..=7).map(|n| pace.after(n).as_millis() as u64).collect();
        assert_eq!(waits, [250, 500, 1_000, 2_000, 2_000, 2_000, 2_000]);
        assert_eq!(pace.after(u32::MAX), pace.max, "no overflow");
        assert_eq!(pace.after(0), pace.first);

        let mut p = Presence::default();
        let t0 = Instant::now();
        let mut at = t0;
        let mut sent = Vec::new();
        // The node's loop: each check announces, and sleeps until the next.
        for _ in 0..6 {
            assert!(p.announcing());
            p.said_hello();
            sent.push(at.duration_since(t0).as_millis() as u64);
            at = p.next_check(at, pace);
        }
        assert_eq!(sent, [0, 250, 750, 1_750, 3_750, 5_750]);
        // A frame: running; then quiet past the bound, announcing again from 250 ms.
        p.heard(at);
        let later = at + Duration::from_secs(3);
        assert!(matches!(p.on_timer(later), Quiet::Reannounce(_)));
        p.said_hello();
        assert_eq!(p.next_check(later, pace), later + pace.first);
    }
}
