//! How long the world waits for its robots: while they keep coming. A start of 1000
//! processes beside a busy compile takes minutes where a quiet machine takes seconds, so
//! no fixed deadline fits both; a stall does. The world gives up when nothing joined for
//! `join_timeout_s` (the stall bound), or at `join_cap_s` however steadily they come.
//!
//! Pure: the caller passes the time since the wait began, so the tests run on a fake
//! clock. Only how long the world waits depends on it, never which robots a run has:
//! a lockstep run that starts has all of them, so its results do not change.

use std::time::Duration;

/// The wait for robots (or controllers, or injected robots) to join.
#[derive(Debug, Clone)]
pub(crate) struct JoinWait {
    stall: Duration,
    cap: Duration,
    /// The most that had joined at once; only a count above it is progress, so a robot
    /// leaving and coming back again does not hold the wait open.
    best: usize,
    /// When `best` was reached (the wait's start until the first join).
    last: Duration,
}

/// Why the wait ended without everyone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum GaveUp {
    /// Nothing joined for the stall bound; the last join came `last` into the wait
    /// (zero: nothing joined at all).
    Stalled { last: Duration },
    /// They were still coming at the cap.
    Capped,
}

impl JoinWait {
    /// A wait that gives up `stall` after the last join, and at `cap` at the latest.
    pub(crate) fn new(stall: Duration, cap: Duration) -> Self {
        JoinWait {
            stall,
            cap: cap.max(stall),
            best: 0,
            last: Duration::ZERO,
        }
    }

    /// From a scenario's `join_timeout_s` and `join_cap_s` (validated: finite, > 0).
    pub(crate) fn of(scenario: &fluidswarm_scenario::Scenario) -> Self {
        let secs = |s: f64| Duration::from_secs_f64(s.max(0.0));
        JoinWait::new(secs(scenario.join_timeout_s), secs(scenario.join_cap_s()))
    }

    /// `joined` have joined at `now` (since the wait began).
    pub(crate) fn note(&mut self, joined: usize, now: Duration) {
        if joined > self.best {
            self.best = joined;
            self.last = now;
        }
    }

    /// When to give up, unless something joins first (since the wait began).
    pub(crate) fn deadline(&self) -> Duration {
        (self.last + self.stall).min(self.cap)
    }

    /// Whether the wait is over at `now` without everyone, and why.
    pub(crate) fn gave_up(&self, now: Duration) -> Option<GaveUp> {
        if now < self.deadline() {
            None
        } else if self.last + self.stall <= self.cap {
            Some(GaveUp::Stalled { last: self.last })
        } else {
            Some(GaveUp::Capped)
        }
    }

    /// Why the wait ended, in the scenario's words.
    pub(crate) fn why(&self, gave_up: Option<GaveUp>) -> String {
        match gave_up {
            Some(GaveUp::Stalled { .. }) if self.best == 0 => format!(
                "none joined within join_timeout_s = {} s",
                self.stall.as_secs_f64()
            ),
            Some(GaveUp::Stalled { last }) => format!(
                "none joined for join_timeout_s = {} s after the last, {:.1} s into the wait",
                self.stall.as_secs_f64(),
                last.as_secs_f64()
            ),
            Some(GaveUp::Capped) => format!(
                "still joining at join_cap_s = {} s, the longest the world waits",
                self.cap.as_secs_f64()
            ),
            None => "the wait was cut short".into(),
        }
    }
}

/// Ids as ranges, `672-689, 701, 713-999`: the first `max_ranges`, then how many more.
pub(crate) fn id_ranges(ids: &[u32], max_ranges: usize) -> String {
    let mut sorted = ids.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    let mut ranges: Vec<(u32, u32)> = Vec::new();
    for id in sorted {
        match ranges.last_mut() {
            Some((_, hi)) if hi.checked_add(1) == Some(id) => *hi = id,
            _ => ranges.push((id, id)),
        }
    }
    let mut parts: Vec<String> = ranges
        .iter()
        .take(max_ranges)
        .map(|&(lo, hi)| {
            if lo == hi {
                lo.to_string()
            } else {
                format!("{lo}-{hi}")
            }
        })
        .collect();
    if ranges.len() > parts.len() {
        parts.push(format!("… and {} ranges more", ranges.len() - parts.len()));
    }
    parts.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: fn(f64) -> Duration = Duration::from_secs_f64;

    #[test]
    fn steady_joins_past_the_stall_bound_keep_the_world_waiting() {
        // 1000 robots at 15 a second, as beside a niced compile: 67 s, past 30 s.
        let mut w = JoinWait::new(S(30.0), S(600.0));
        for k in 0..=1000u32 {
            let now = S(f64::from(k) / 15.0);
            assert_eq!(w.gave_up(now), None, "{k} joined at {now:?}");
            w.note(k as usize, now);
            assert!(w.deadline() > now + S(29.9), "{k}");
        }
        // Control: a fixed 30 s deadline would have given up at robot 450.
        assert!(S(1000.0 / 15.0) > S(30.0));
    }

    #[test]
    fn a_stall_gives_up_one_stall_bound_after_the_last_join() {
        let mut w = JoinWait::new(S(30.0), S(600.0));
        for k in 0..672u32 {
            w.note(k as usize + 1, S(f64::from(k) * 0.1));
        }
        let last = S(671.0 * 0.1);
        assert_eq!(w.gave_up(last + S(29.9)), None, "not yet");
        assert_eq!(w.deadline(), last + S(30.0));
        let g = w.gave_up(last + S(30.0));
        assert_eq!(g, Some(GaveUp::Stalled { last }));
        let why = w.why(g);
        assert!(
            why.contains("join_timeout_s = 30 s") && why.contains("67.1 s"),
            "{why}"
        );
    }

    #[test]
    fn a_robot_leaving_and_coming_back_is_no_progress() {
        let mut w = JoinWait::new(S(10.0), S(600.0));
        w.note(5, S(1.0));
        w.note(4, S(5.0));
        w.note(5, S(9.0));
        assert_eq!(w.gave_up(S(11.0)), Some(GaveUp::Stalled { last: S(1.0) }));
        // Control: a sixth is progress.
        w.note(6, S(10.5));
        assert_eq!(w.gave_up(S(11.0)), None);
    }

    #[test]
    fn nothing_joining_gives_up_at_the_stall_bound() {
        let w = JoinWait::new(S(2.0), S(600.0));
        assert_eq!(w.gave_up(S(1.99)), None);
        assert_eq!(
            w.gave_up(S(2.0)),
            Some(GaveUp::Stalled {
                last: Duration::ZERO
            })
        );
        assert_eq!(
            w.why(w.gave_up(S(2.0))),
            "none joined within join_timeout_s = 2 s"
        );
    }

    #[test]
    fn the_cap_ends_a_trickle() {
        // One robot every 29 s never stalls a 30 s bound; the cap ends it.
        let mut w = JoinWait::new(S(30.0), S(600.0));
        let mut k = 0;
        while w.gave_up(S(f64::from(k) * 29.0)).is_none() {
            k += 1;
            w.note(k as usize, S(f64::from(k) * 29.0));
        }
        assert_eq!(w.deadline(), S(600.0));
        assert_eq!(w.gave_up(S(599.9)), None, "nothing before the cap");
        assert_eq!(w.gave_up(S(600.0)), Some(GaveUp::Capped));
        assert!(w.why(Some(GaveUp::Capped)).contains("join_cap_s = 600 s"));
        // A stall that ends exactly at the cap is named a stall, the more useful word.
        let mut w = JoinWait::new(S(30.0), S(60.0));
        w.note(1, S(30.0));
        assert_eq!(w.gave_up(S(60.0)), Some(GaveUp::Stalled { last: S(30.0) }));
    }

    #[test]
    fn a_cap_below_the_stall_bound_is_the_stall_bound() {
        let w = JoinWait::new(S(30.0), S(5.0));
        assert_eq!(w.deadline(), S(30.0));
        assert_eq!(w.gave_up(S(29.0)), None);
    }

    #[test]
    fn missing_ids_are_ranges() {
        let mut ids: Vec<u32> = (672..=689).chain([701]).chain(713..=999).collect();
        ids.reverse();
        assert_eq!(id_ranges(&ids, 20), "672-689, 701, 713-999");
        assert_eq!(id_ranges(&[2], 20), "2");
        assert_eq!(id_ranges(&[], 20), "");
        assert_eq!(id_ranges(&[3, 3, 4], 20), "3-4");
        assert_eq!(
            id_ranges(&[u32::MAX - 1, u32::MAX, 0], 20),
            "0, 4294967294-4294967295"
        );
        // Every other id missing: the list stays short.
        let odd: Vec<u32> = (0..1000).filter(|i| i % 2 == 1).collect();
        let s = id_ranges(&odd, 3);
        assert_eq!(s, "1, 3, 5, … and 497 ranges more");
    }
}
