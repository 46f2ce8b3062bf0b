//! Where the tick loop's wall time goes: the world's own work against waiting for the
//! robots, reported in `summary.json` (`tick_time`) and docs/performance.md.

use std::time::{Duration, Instant};

use crate::recorder::TickTime;

/// Parts of one tick, in the order the loop runs them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    Ccl,
    Frames,
    Publish,
    Wait,
    Apply,
    /// Held back by `--pace`: not counted in any part.
    Pace,
}

/// Accumulated wall time per part over the ticks of a run.
#[derive(Debug, Default)]
pub struct TickClock {
    spent: [Duration; 6],
    ticks: u64,
    mark: Option<Instant>,
}

impl TickClock {
    /// Start timing (the first part begins now).
    pub fn start(&mut self) {
        self.mark = Some(Instant::now());
    }

    /// The part that just ended: its time since the last mark is added to it.
    pub fn lap(&mut self, part: Part) {
        let now = Instant::now();
        if let Some(m) = self.mark.replace(now) {
            self.spent[part as usize] += now - m;
        }
    }

    /// One tick completed.
    pub fn tick(&mut self) {
        self.ticks += 1;
    }

    /// Mean milliseconds per tick of each part.
    pub fn mean(&self) -> TickTime {
        let per = |p: Part| {
            if self.ticks == 0 {
                0.0
            } else {
                self.spent[p as usize].as_secs_f64() * 1e3 / self.ticks as f64
            }
        };
        TickTime {
            frames_ms: per(Part::Frames),
            publish_ms: per(Part::Publish),
            wait_ms: per(Part::Wait),
            apply_ms: per(Part::Apply),
            ccl_ms: per(Part::Ccl),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn laps_add_to_their_part_and_average_per_tick() {
        let mut c = TickClock::default();
        c.lap(Part::Wait); // before start: nothing to add
        c.start();
        std::thread::sleep(Duration::from_millis(4));
        c.lap(Part::Wait);
        c.lap(Part::Apply);
        c.tick();
        c.tick();
        let m = c.mean();
        assert!(m.wait_ms >= 2.0, "{m:?}");
        assert!(m.apply_ms < m.wait_ms, "{m:?}");
        assert_eq!(m.frames_ms, 0.0);
        assert_eq!(TickClock::default().mean(), TickTime::default());
    }
}
