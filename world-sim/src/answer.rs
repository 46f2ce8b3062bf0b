//! How a robot's output relates to the tick world-sim is at.
//!
//! The frames of tick k are the newest world-sim has sent, so an output can only answer
//! tick k (on time) or an older one (late). An output for a later tick answers no frame:
//! it comes from a confused or hostile client, and taken as the "newest" command it
//! would pin a body in realtime (the held command is the one with the greatest tick), so
//! it is refused and counted instead.
//!
//! In lockstep the answers of a tick are taken where zenoh delivers them ([`Collector`]).

use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use fluidswarm_protocol::RobotOutput;
use tokio::sync::Notify;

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

/// Lockstep: the answers to one tick's frames, taken on zenoh's receive thread as they
/// arrive. The world's task is woken once, when the last robot it waits for answered,
/// instead of once per answer through the subscriber's queue (docs/performance.md, the
/// per-message gap). Only a robot's first on-time answer to a frame it was sent is taken
/// here; everything else (late, duplicate, for a tick not sent yet, undecodable) goes on
/// to the queue, where the world refuses or counts it as before.
#[derive(Debug, Default)]
pub struct Collector {
    armed: AtomicBool,
    state: Mutex<Collecting>,
    done: Notify,
    /// A world split into regions: the answers of robots another region sent a frame
    /// are that region's, dropped here ([`Collector::elsewhere`]).
    split: AtomicBool,
    /// The robots sent a frame of the last armed tick (kept while disarmed).
    mine: Mutex<BTreeSet<u32>>,
}

#[derive(Debug, Default)]
struct Collecting {
    tick: u64,
    /// Robots sent a frame of `tick`: only their answers are taken.
    sent: BTreeSet<u32>,
    /// Robots whose answer the tick waits for.
    waiting: BTreeSet<u32>,
    /// Robots whose answer was taken.
    answered: BTreeSet<u32>,
    outputs: Vec<RobotOutput>,
}

impl Collector {
    fn lock(&self) -> std::sync::MutexGuard<'_, Collecting> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Take the answers to the frames of `tick`, sent to `sent`, waiting for `waiting`.
    /// Called before the frames go out.
    pub fn arm(&self, tick: u64, sent: BTreeSet<u32>, waiting: BTreeSet<u32>) {
        if self.split.load(Ordering::Acquire) {
            *self.mine.lock().unwrap_or_else(|p| p.into_inner()) = sent.clone();
        }
        *self.lock() = Collecting {
            tick,
            sent,
            waiting,
            ..Collecting::default()
        };
        self.armed.store(true, Ordering::Release);
    }

    /// This world-sim is one region of a split world.
    pub fn set_split(&self) {
        self.split.store(true, Ordering::Release);
    }

    /// Whether robot `id`'s answers belong to another region: split, and this region sent
    /// it no frame at the last tick armed.
    pub fn elsewhere(&self, id: u32) -> bool {
        self.split.load(Ordering::Acquire)
            && !self
                .mine
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .contains(&id)
    }

    /// Whether answers are being taken (a cheap look before decoding on zenoh's thread).
    pub fn armed(&self) -> bool {
        self.armed.load(Ordering::Acquire)
    }

    /// Offer an output: None if taken, else handed back.
    pub fn offer(&self, o: RobotOutput) -> Option<RobotOutput> {
        let mut c = self.lock();
        if !self.armed() || o.tick != c.tick || !c.sent.contains(&o.id) || !c.answered.insert(o.id)
        {
            return Some(o);
        }
        c.waiting.remove(&o.id);
        c.outputs.push(o);
        if c.waiting.is_empty() {
            self.done.notify_one();
        }
        None
    }

    /// Robot `id` is gone: no longer waited for.
    pub fn forget(&self, id: u32) {
        self.lock().waiting.remove(&id);
    }

    /// Whether every robot waited for answered.
    pub fn complete(&self) -> bool {
        self.lock().waiting.is_empty()
    }

    /// Resolves after an answer completed the tick (possibly an earlier tick's: check
    /// [`Collector::complete`]).
    pub async fn completed(&self) {
        self.done.notified().await
    }

    /// Stop taking answers: the outputs taken, and the robots that did not answer.
    pub fn disarm(&self) -> (Vec<RobotOutput>, BTreeSet<u32>) {
        let mut c = self.lock();
        self.armed.store(false, Ordering::Release);
        let c = std::mem::take(&mut *c);
        (c.outputs, c.waiting)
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
    fn a_ticks_answers_are_taken_once_each_and_only_from_robots_sent_a_frame() {
        let c = Collector::default();
        // Not armed: everything goes on to the queue.
        assert!(c.offer(out(1, 5, 0.1)).is_some());
        // Robot 3 is marked failed: sent a frame, not waited for.
        c.arm(5, BTreeSet::from([1, 2, 3]), BTreeSet::from([1, 2]));
        assert!(c.armed() && !c.complete());
        assert!(c.offer(out(1, 4, 0.1)).is_some(), "late");
        assert!(c.offer(out(1, 6, 0.1)).is_some(), "for a tick not sent yet");
        assert!(c.offer(out(9, 5, 0.1)).is_some(), "sent no frame");
        assert!(c.offer(out(1, 5, 0.1)).is_none());
        assert!(c.offer(out(1, 5, 0.2)).is_some(), "a second answer");
        // A failed robot's answer in time is taken: it is back.
        assert!(c.offer(out(3, 5, 0.3)).is_none());
        assert!(!c.complete(), "robot 2 is waited for");
        c.forget(2);
        assert!(c.complete());
        let (outputs, waiting) = c.disarm();
        let got: Vec<(u32, f64)> = outputs.iter().map(|o| (o.id, o.velocity[0])).collect();
        assert_eq!(got, [(1, 0.1), (3, 0.3)]);
        assert!(waiting.is_empty());
        assert!(!c.armed());
        assert!(c.offer(out(2, 5, 0.1)).is_some(), "after the tick");
        // The next tick starts afresh; who did not answer is told.
        c.arm(6, BTreeSet::from([1, 2]), BTreeSet::from([1, 2]));
        assert!(c.offer(out(1, 6, 0.4)).is_none());
        let (outputs, waiting) = c.disarm();
        assert_eq!(outputs.len(), 1);
        assert_eq!(waiting, BTreeSet::from([2]));
    }

    #[test]
    fn the_last_answer_wakes_the_world_once() {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()
            .expect("runtime");
        let c = std::sync::Arc::new(Collector::default());
        c.arm(0, BTreeSet::from([1, 2]), BTreeSet::from([1, 2]));
        let answering = {
            let c = c.clone();
            std::thread::spawn(move || {
                assert!(c.offer(out(1, 0, 0.0)).is_none());
                std::thread::sleep(Duration::from_millis(50));
                assert!(c.offer(out(2, 0, 0.0)).is_none());
            })
        };
        rt.block_on(async {
            tokio::time::timeout(Duration::from_secs(10), c.completed())
                .await
                .expect("woken by the last answer");
        });
        assert!(c.complete());
        answering.join().expect("answering thread");
        assert_eq!(c.disarm().0.len(), 2);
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
