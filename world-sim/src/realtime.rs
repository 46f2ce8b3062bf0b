//! The realtime clock: ticks at a fixed rate 1/Δt whatever the robots do. Answers are
//! taken as they come; each robot's last command is held ([`crate::answer::Held`]), and
//! a motor watchdog stops a robot whose commands stop for [`WATCHDOG`]. The frames of
//! the next tick go out at the end of each tick.

use std::time::{Duration, Instant};

use crate::answer::{Answer, Held};
use crate::timing::Part;
use crate::world::World;
use crate::{Recorder, WATCHDOG};

impl<'s> World<'s> {
    pub(crate) async fn realtime(
        &mut self,
        total_ticks: u64,
        recorder: &mut Recorder,
    ) -> anyhow::Result<String> {
        let period = Duration::from_secs_f64(self.scenario.dt);
        let mut interval = tokio::time::interval(period);
        interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        // Last command of each robot and when it arrived.
        let mut held = Held::default();
        self.record(recorder).await?;
        self.clock.start();
        while self.sim.tick() < total_ticks {
            // Answers are taken as they come, not when the tick is due: a queue left to
            // fill meanwhile blocks zenoh's receive thread, and the answers behind it
            // miss the tick.
            let mut fresh = Vec::new();
            let until = tokio::time::Instant::now() + 2 * period;
            loop {
                tokio::select! {
                    biased;
                    _ = self.shutdown.recv() => return Ok("shutdown".into()),
                    _ = interval.tick() => break,
                    e = self.next_event(until) => match e {
                        Some(e) => fresh.extend(self.on_membership(e)),
                        // Shutdown or a late tick: both are the branches above.
                        None => tokio::task::yield_now().await,
                    },
                }
            }
            self.clock.lap(Part::Wait);
            self.events(recorder).await?;
            self.drain(&mut fresh).await;
            let tick = self.sim.tick();
            for o in fresh {
                // The frames of this tick went out at the end of the last one: an answer
                // for them is on time, an answer for an older frame is late.
                let (id, out_tick) = (o.id, o.tick);
                match held.offer(o, tick, Instant::now()) {
                    Answer::OnTime => self.answers_on_time += 1,
                    Answer::Late => {
                        self.sim.note_late_frame(id);
                    }
                    Answer::Future => {
                        let why =
                            format!("output of robot {id} for tick {out_tick}, world at {tick}");
                        self.rejects.reject("out", "future_tick", &why);
                    }
                }
            }
            held.retain(&self.sim.robot_ids());
            let outputs = if self.ros2.is_some() {
                self.ros2_outputs()
            } else {
                held.in_force(tick, Instant::now(), WATCHDOG)
            };
            self.take_published();
            self.sim.apply(&outputs);
            self.record(recorder).await?;
            self.clock.lap(Part::Apply);
            // After the last tick there is no next one to answer for.
            if self.sim.tick() < total_ticks && self.ros2.is_some() {
                self.publish_ros2().await;
                self.clock.lap(Part::Publish);
            } else if self.sim.tick() < total_ticks {
                let frames = self.sim.frames();
                self.links = fluidswarm_record::from_sim::heard(&frames);
                recorder.record_links(&self.sim, &self.links)?;
                self.clock.lap(Part::Frames);
                self.publish_frames(&frames);
                self.clock.lap(Part::Publish);
            }
            self.clock.tick();
        }
        Ok("duration".into())
    }
}
