//! Which `world/state` replies the operator believes.
//!
//! Any client may answer the operator's `world/state` query, and the CCL's timed changes
//! fire by the reply's tick: a forged `time` far ahead would fire them all at once. So a
//! reply is taken only if it is a state this world could be in: its time is tick · Δt of
//! the scenario, not past the scenario's duration, not behind the last one believed, and
//! not further ahead of it than the world can have advanced since (at most
//! [`MAX_SPEEDUP`] times real time in realtime, plus [`MARGIN_S`]). A world restarted
//! from tick 0 is believed again once [`RESET_AFTER`] passed without a believable reply.

use std::time::{Duration, Instant};

use fluidswarm_protocol::WorldState;

/// How much faster than real time a realtime world may appear to run (a late reply
/// followed by a prompt one).
pub const MAX_SPEEDUP: f64 = 2.0;
/// Slack on every bound [s of sim time].
pub const MARGIN_S: f64 = 1.0;
/// Without a believable reply for this long, a world that went back (restarted) is
/// believed again.
pub const RESET_AFTER: Duration = Duration::from_secs(5);

/// The world's clock as the operator believes it.
#[derive(Debug, Clone)]
pub struct WorldClock {
    dt: f64,
    duration: f64,
    /// Realtime: bound the advance by the wall clock. Lockstep worlds run as fast as
    /// they can, so only the other bounds apply.
    realtime: bool,
    /// (tick, time) of the last reply believed, and when it came.
    last: Option<(u64, f64, Instant)>,
}

impl WorldClock {
    pub fn new(dt: f64, duration: f64, realtime: bool) -> WorldClock {
        WorldClock {
            dt,
            duration,
            realtime,
            last: None,
        }
    }

    /// Whether to believe `w`, arrived at `now`; `Err` says why not. A believed reply
    /// becomes the new reference.
    pub fn check(&mut self, w: &WorldState, now: Instant) -> Result<(), String> {
        let slack = self.dt.max(1e-9);
        if !w.time.is_finite() || w.time < 0.0 || w.time > self.duration + MARGIN_S {
            return Err(format!("time {} outside [0, {}]", w.time, self.duration));
        }
        if (w.dt - self.dt).abs() > 1e-9 {
            return Err(format!("dt {} is not the scenario's {}", w.dt, self.dt));
        }
        if (w.tick as f64 * self.dt - w.time).abs() > slack {
            return Err(format!("tick {} does not match time {}", w.tick, w.time));
        }
        if let Some((tick, time, at)) = self.last {
            let quiet = now.saturating_duration_since(at);
            if w.tick < tick && quiet < RESET_AFTER {
                return Err(format!("tick {} behind {tick}", w.tick));
            }
            let most = if self.realtime {
                time + quiet.as_secs_f64() * MAX_SPEEDUP + MARGIN_S
            } else {
                f64::INFINITY
            };
            if w.tick >= tick && w.time > most {
                return Err(format!(
                    "time {} jumps ahead of {time} (at most {most:.2})",
                    w.time
                ));
            }
        }
        self.last = Some((w.tick, w.time, now));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(tick: u64) -> WorldState {
        WorldState {
            tick,
            time: tick as f64 * 0.05,
            dt: 0.05,
            robots: Vec::new(),
        }
    }

    #[test]
    fn forged_times_are_refused_and_the_real_clock_goes_on() {
        let mut c = WorldClock::new(0.05, 120.0, true);
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        assert!(c.check(&state(100), at(0)).is_ok());
        // Far ahead: 50 s of sim time in 50 ms of wall time.
        assert!(c.check(&state(1_100), at(50)).is_err());
        // Past the scenario's end, non-finite, inconsistent, or going back.
        assert!(c.check(&state(100_000), at(50)).is_err());
        let mut nan = state(101);
        nan.time = f64::NAN;
        assert!(c.check(&nan, at(50)).is_err());
        let mut lie = state(101);
        lie.time = 90.0;
        assert!(c.check(&lie, at(50)).is_err());
        let mut other_dt = state(101);
        other_dt.dt = 0.5;
        assert!(c.check(&other_dt, at(50)).is_err());
        assert!(c.check(&state(50), at(60)).is_err());
        // The real world, one tick per 50 ms, is believed throughout.
        for k in 1..=20u64 {
            assert!(c.check(&state(100 + k), at(50 * k)).is_ok(), "tick {k}");
        }
        // A restarted world (tick 0 again) is believed after a quiet spell.
        assert!(c.check(&state(0), at(2_000)).is_err());
        assert!(c.check(&state(0), at(7_000)).is_ok());
    }

    #[test]
    fn a_lockstep_world_may_run_faster_than_real_time() {
        let mut c = WorldClock::new(0.05, 120.0, false);
        let t0 = Instant::now();
        assert!(c.check(&state(0), t0).is_ok());
        assert!(c
            .check(&state(2_000), t0 + Duration::from_millis(100))
            .is_ok());
        assert!(c
            .check(&state(1_000), t0 + Duration::from_millis(200))
            .is_err());
        assert!(
            c.check(&state(2_500), t0 + Duration::from_millis(300))
                .is_err(),
            "past the end"
        );
    }
}
