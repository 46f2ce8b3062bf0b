//! What the robots tell the operator: the parameter set each one runs, and when it was
//! last heard.
//!
//! Robots report their set on `robot/<id>/applied` when it changes and once a second
//! (hundreds of robots: hundreds of reports a second). They are decoded and checked on
//! zenoh's receive thread (the subscriber's callback) and folded into [`Heard`]; the
//! operator's loop is woken only when a robot moves to another set, and otherwise takes
//! the latest values on its timer.

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::time::Instant;

use fluidswarm_protocol::ParamStamp;
use tokio::sync::Notify;

/// The newest applied set of each robot, shared by the callback and the loop.
#[derive(Debug, Default)]
pub struct Heard {
    inner: Mutex<Inner>,
    /// Signalled when a robot reports a set other than the one it last reported.
    pub changed: Notify,
}

#[derive(Debug, Default)]
struct Inner {
    /// Heard since the loop last took them.
    fresh: BTreeMap<u32, (ParamStamp, Instant)>,
    /// The last set each robot reported (kept; compared with each new output).
    last: BTreeMap<u32, ParamStamp>,
}

impl Heard {
    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        // Plain data: a panic elsewhere leaves nothing half-written worth refusing.
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Robot `id` runs `stamp` (heard `at`).
    pub fn note(&self, id: u32, stamp: ParamStamp, at: Instant) {
        let moved = {
            let mut g = self.lock();
            g.fresh.insert(id, (stamp, at));
            g.last.insert(id, stamp) != Some(stamp)
        };
        if moved {
            self.changed.notify_one();
        }
    }

    /// Everything heard since the last call, by robot id.
    pub fn take(&self) -> BTreeMap<u32, (ParamStamp, Instant)> {
        std::mem::take(&mut self.lock().fresh)
    }

    /// Forget a robot (it left the run).
    pub fn forget(&self, id: u32) {
        let mut g = self.lock();
        g.fresh.remove(&id);
        g.last.remove(&id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stamp(version: u64) -> ParamStamp {
        ParamStamp { epoch: 0, version }
    }

    #[tokio::test]
    async fn only_a_new_set_wakes_the_loop_and_take_keeps_the_newest() {
        let h = Heard::default();
        let t0 = Instant::now();
        h.note(3, stamp(1), t0);
        // The first report is news.
        tokio::time::timeout(std::time::Duration::from_millis(100), h.changed.notified())
            .await
            .expect("first set wakes");
        let t1 = Instant::now();
        h.note(3, stamp(1), t1);
        h.note(4, stamp(1), t1);
        let woke = tokio::time::timeout(std::time::Duration::from_millis(50), async {
            // Robot 4 is new: one permit. Drain it, then nothing more is pending.
            h.changed.notified().await;
            h.changed.notified().await;
        })
        .await;
        assert!(woke.is_err(), "the same set again must not wake the loop");
        let got = h.take();
        assert_eq!(got.get(&3), Some(&(stamp(1), t1)));
        assert_eq!(got.len(), 2);
        assert!(h.take().is_empty());
        h.note(3, stamp(2), t1);
        tokio::time::timeout(std::time::Duration::from_millis(100), h.changed.notified())
            .await
            .expect("a new set wakes");
        h.forget(3);
        assert!(h.take().is_empty());
        h.note(3, stamp(2), t1);
        tokio::time::timeout(std::time::Duration::from_millis(100), h.changed.notified())
            .await
            .expect("a forgotten robot's set is news again");
    }
}
