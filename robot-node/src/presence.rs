//! Whether the world is talking to this robot, from the frames it accepted: announcing
//! (Hello) until the first one, a warning when they stop, and announcing again when they
//! stay away. Pure: the node passes the clock in.
//!
//! Only frames the [`crate::Brain`] accepts (this robot's, with a newer tick) count. A
//! stale frame refreshing the clock would let one forged frame at tick `u64::MAX` deafen
//! the robot for good: every real frame after it is stale, yet "frames are coming".

use std::time::Duration;

use tokio::time::Instant;

/// Frames stopped for this long: warn once, we are holding still.
pub const STALL_WARN_AFTER: Duration = Duration::from_secs(1);
/// Frames stopped for this long: announce again (a restarted world-sim re-adds us) and
/// accept its ticks from 0 again.
pub const REANNOUNCE_AFTER: Duration = Duration::from_secs(2);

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
}

impl Default for Presence {
    fn default() -> Self {
        Presence {
            last_frame: None,
            announcing: true,
            stall_warned: false,
        }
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
        self.last_frame = Some(now);
        self.announcing = false;
        self.stall_warned = false;
        was
    }

    /// When [`Presence::on_timer`] is due next, seen at `now`: every `announce_every`
    /// while announcing (Hello repeats), else just after the quiet since the last frame
    /// passes its next bound. Frames that keep coming move that bound on, so a running
    /// robot looks about once per [`STALL_WARN_AFTER`], not once per `announce_every`:
    /// on a host of hundreds of robots, each wake-up is a thread switch.
    pub fn next_check(&self, now: Instant, announce_every: Duration) -> Instant {
        let bound = match self.last_frame {
            Some(last) if !self.announcing && !self.stall_warned => last + STALL_WARN_AFTER,
            Some(last) if !self.announcing => last + REANNOUNCE_AFTER,
            _ => return now + announce_every,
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
        if quiet > REANNOUNCE_AFTER && !self.announcing {
            self.announcing = true;
            self.stall_warned = true;
            return Quiet::Reannounce(quiet);
        }
        if quiet > STALL_WARN_AFTER && !self.stall_warned {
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
        let hello = Duration::from_millis(250);
        assert_eq!(
            p.next_check(ms(0), hello),
            ms(250),
            "announcing: every period"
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
        assert_eq!(p.next_check(again, hello), again + hello);
        // A bound long passed (the host was suspended) is looked at at once.
        let mut late = Presence::default();
        late.heard(ms(0));
        assert_eq!(late.next_check(ms(60_000), hello), ms(60_001));
        assert!(matches!(late.on_timer(ms(60_001)), Quiet::Reannounce(_)));
    }
}
