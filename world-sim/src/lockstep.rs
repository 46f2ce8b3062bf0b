//! The lockstep clock: tick k+1 starts when every live robot answered tick k, so the
//! simulated time does not depend on how fast the machine is (docs/architecture.md,
//! "One tick, in lockstep"). One tick: the scenario's events, the CCL's round
//! ([`crate::ccl_link`]), membership, the frames out, then the answers until every robot
//! waited for answered or `lockstep_timeout_ms` passed; a robot that did not answer is
//! marked failed and no longer waited for. The outputs are applied in id order.
//!
//! The deadline is checked before every message ([`World::next_event`]), so no input
//! rate can hold a tick open.
//!
//! A tick's answers are taken on zenoh's receive thread as they arrive
//! ([`crate::answer::Collector`]): the world's task is woken once, by the last answer it
//! waits for, not once per answer. Which outputs a tick applies does not depend on it:
//! each robot's first answer to its frame of this tick, in id order.

use std::collections::BTreeSet;
use std::time::Duration;

use fluidswarm_protocol::RobotOutput;
use tracing::{info, warn};

use crate::answer::{classify, Answer};
use crate::events::Event;
use crate::timing::Part;
use crate::world::World;
use crate::Recorder;

impl<'s> World<'s> {
    /// An answer for an older frame: counted late; from a robot marked failed it also
    /// proves the robot is back, so from the next tick on it is waited for again.
    pub(crate) fn late_answer(&mut self, o: &RobotOutput) {
        if !self.sim.note_late_frame(o.id) {
            return;
        }
        if self.failed.remove(&o.id) {
            info!(robot = o.id, "failed robot answered again");
        }
    }

    pub(crate) async fn lockstep(
        &mut self,
        total_ticks: u64,
        recorder: &mut Recorder,
    ) -> anyhow::Result<String> {
        let timeout = Duration::from_millis(self.scenario.lockstep_timeout_ms);
        self.record(recorder).await?;
        let mut early = Vec::new();
        let (paced_from, first_tick) = (tokio::time::Instant::now(), self.sim.tick());
        self.clock.start();
        while self.sim.tick() < total_ticks {
            if self.shutdown.is_triggered() {
                return Ok("shutdown".into());
            }
            if self.pace > 0.0 {
                let ahead = (self.sim.tick() - first_tick) as f64 * self.scenario.dt / self.pace;
                tokio::time::sleep_until(paced_from + Duration::from_secs_f64(ahead)).await;
                self.clock.lap(Part::Pace);
            }
            self.events(recorder).await?;
            self.clock.lap(Part::Frames);
            self.ccl_round().await;
            self.clock.lap(Part::Ccl);
            self.drain(&mut early).await;
            // A split world's other regions start the tick from here.
            self.region_lead(self.sim.tick());
            let mut frames = self.sim.frames();
            if let Some(stamp) = self.in_force {
                for f in &mut frames {
                    f.params = Some(stamp);
                }
                recorder.record_params(&self.sim, stamp)?;
            }
            // Computed once: recorded, and sent with the next telemetry/poses.
            self.links = fluidswarm_record::from_sim::heard(&frames);
            recorder.record_links(&self.sim, &self.links)?;
            // Split into regions: this region's robots only (the links are the world's).
            frames.retain(|f| self.own(f.position));
            let tick = self.sim.tick();
            let sent: BTreeSet<u32> = frames.iter().map(|f| f.id).collect();
            let waiting = sent
                .iter()
                .copied()
                .filter(|id| !self.failed.contains(id))
                .collect();
            // Before the frames go out, so that no answer to them passes by.
            self.answers.arm(tick, sent, waiting);
            self.clock.lap(Part::Frames);
            self.publish_frames(&frames);
            self.clock.lap(Part::Publish);
            // Drained before this tick's frames went out: none can answer them.
            for o in early.drain(..) {
                match classify(o.tick, tick) {
                    Answer::Late => self.late_answer(&o),
                    Answer::OnTime | Answer::Future => self.refuse_future(&o, tick),
                }
            }
            // One answer per robot and tick: a second one is counted, not applied.
            let deadline = tokio::time::Instant::now() + timeout;
            while !self.answers.complete() {
                let Some(event) = self.next_event(deadline).await else {
                    break;
                };
                if let Event::Gone(id) = event {
                    self.answers.forget(id);
                }
                let Some(o) = self.on_membership(event) else {
                    continue;
                };
                // What zenoh's thread did not take: it may still be a first answer that
                // came through the queue.
                let Some(o) = self.answers.offer(o) else {
                    continue;
                };
                match classify(o.tick, tick) {
                    Answer::OnTime => {
                        let why = format!("a second output of robot {} for tick {tick}", o.id);
                        self.rejects.reject("out", "duplicate", &why);
                    }
                    Answer::Late => self.late_answer(&o),
                    Answer::Future => self.refuse_future(&o, tick),
                }
            }
            let (mut outputs, mut waiting) = self.answers.disarm();
            match self.region_reports(tick, &mut outputs).await {
                Ok(missed) => waiting.extend(missed),
                Err(_) if self.shutdown.is_triggered() => return Ok("shutdown".into()),
                Err(why) => {
                    let e = recorder.record_note(&self.sim, true, &why)?;
                    self.publish_event(&e).await;
                    self.irreproducible(why.clone());
                    self.region_lost = Some(why.clone());
                    return Ok(why);
                }
            }
            self.answers_on_time += outputs.len() as u64;
            for o in &outputs {
                if self.failed.remove(&o.id) {
                    info!(robot = o.id, "failed robot answered again");
                }
            }
            if self.shutdown.is_triggered() {
                return Ok("shutdown".into());
            }
            for id in waiting {
                warn!(
                    robot = id,
                    tick, "no answer within {timeout:?}: marked failed"
                );
                self.failed.insert(id);
                self.ever_failed.insert(id);
                let why = format!("robot {id} missed the deadline of tick {tick}");
                let e = recorder.record_note(&self.sim, true, &format!("{why}: marked failed"))?;
                self.publish_event(&e).await;
                self.irreproducible(why);
            }
            self.clock.lap(Part::Wait);
            // Outputs in id order: the world must not depend on arrival order.
            outputs.sort_by_key(|o| o.id);
            self.region_applied(&outputs);
            self.sim.apply(&outputs);
            self.record(recorder).await?;
            self.clock.lap(Part::Apply);
            self.clock.tick();
            if self.sim.robot_ids().is_empty() {
                return Ok("no robots".into());
            }
        }
        Ok("duration".into())
    }
}
