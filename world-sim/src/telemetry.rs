//! Telemetry: what the world publishes and records around a tick. The frames to each
//! robot (`robot/<id>/frame`), the metrics sample (`telemetry/metrics`), the bodies and
//! radio links for a live view (`telemetry/poses`, at most one per [`POSES_EVERY`] of
//! wall time), events and failures (`telemetry/events`, the recording's `/events`), the
//! scenario's events with the `Stop` of a destroyed robot, and `world/end`. The run
//! directory is the [`Recorder`]'s; [`World::record`] feeds it after every tick.

use std::time::Instant;

use fluidswarm_bus::put_each;
use fluidswarm_protocol::{
    encode, MetricsSample, PoseEntry, RunEnd, SensorFrame, Stop, TelemetryEvent, TelemetryPoses,
};
use tracing::{info, warn};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

use crate::world::World;
use crate::{Recorder, POSES_EVERY, POSES_SLACK};

impl<'s> World<'s> {
    /// Each frame to its robot, encoded and put from every core ([`put_each`]).
    pub(crate) fn publish_frames(&mut self, frames: &[SensorFrame]) {
        let pubs = &self.frame_pubs;
        let (sent, failed) = put_each(frames, |f| {
            let p = pubs.get(&f.id)?;
            Some(p.put(encode(f)).wait())
        });
        self.frames_sent += sent;
        for (i, e) in failed {
            warn!(robot = frames[i].id, "publishing frame: {e}");
        }
    }

    async fn publish_metrics(&self, m: &MetricsSample) {
        if let Err(e) = self.metrics_pub.put(m.to_json()).await {
            warn!("publishing metrics: {e}");
        }
    }

    /// The bodies and last links on `telemetry/poses`, at most at [`POSES_EVERY`] on
    /// average (wall time: a fast lockstep run is not drawn at 1000 Hz). A tick up to
    /// [`POSES_SLACK`] early still goes out, so 20 Hz realtime ticks are all sent.
    async fn publish_poses(&mut self) {
        let now = Instant::now();
        if self.poses_due.is_some_and(|due| now + POSES_SLACK < due) {
            return;
        }
        // The due time advances by a whole period per message: the average stays at or
        // below one per period, jitter or not.
        let due = self.poses_due.map_or(now, |d| d + POSES_EVERY);
        self.poses_due = Some(due.max(now + POSES_EVERY - POSES_SLACK));
        let headings = self.sim.headings();
        let robots = fluidswarm_record::from_sim::robot_poses(&self.sim)
            .into_iter()
            .map(|r| PoseEntry {
                id: r.id,
                position: r.position,
                z: r.z,
                velocity: r.velocity,
                heading: headings.get(&r.id).copied(),
            })
            .collect();
        let m = TelemetryPoses::new(self.sim.tick(), self.sim.time(), robots, self.links.clone());
        if let Err(e) = self.poses_pub.put(encode(&m)).await {
            warn!("publishing poses: {e}");
        }
    }

    /// An event of the recording's `/events` on `telemetry/events`, for a live view.
    pub(crate) async fn publish_event(&self, e: &TelemetryEvent) {
        if let Err(e) = self.events_pub.put(encode(e)).await {
            warn!("publishing an event: {e}");
        }
    }

    /// Record the state after a tick, publishing the metrics sample when one is taken.
    pub(crate) async fn record(&mut self, recorder: &mut Recorder) -> anyhow::Result<()> {
        let state = self.sim.state();
        if let Ok(mut s) = self.snapshot.lock() {
            *s = state;
        }
        if let Some(m) = recorder.record(&self.sim)? {
            self.publish_metrics(&m).await;
        }
        self.publish_poses().await;
        // The sets the robots reported since the last tick, at this tick's time.
        let reported = {
            let mut m = self.applied.lock().unwrap_or_else(|p| p.into_inner());
            std::mem::take(&mut *m)
        };
        for (id, stamp) in reported {
            recorder.record_applied(&self.sim, id, stamp)?;
        }
        // Once per sender: a robot whose claims the world refuses keeps being counted
        // (`summary.json` `claims_refused`), not logged every tick.
        for (id, why) in self.sim.take_first_refusals() {
            warn!(
                robot = id,
                "broadcast refused, not relayed: {why} (counted from now on, logged once)"
            );
        }
        Ok(())
    }

    /// Apply the scenario events due now: log them, record them, and tell the nodes of
    /// destroyed robots, and of robots that left through a `[[world.exits]]` region, to
    /// stop.
    pub(crate) async fn events(&mut self, recorder: &mut Recorder) -> anyhow::Result<()> {
        let outcomes = self.sim.apply_due_events();
        if outcomes.is_empty() {
            return Ok(());
        }
        for e in recorder.record_events(&self.sim, &outcomes)? {
            self.publish_event(&e).await;
        }
        for o in outcomes {
            info!(
                tick = o.tick,
                action = o.action,
                "scenario event: {}",
                o.detail
            );
            for id in o.destroyed {
                self.destroyed.insert(id);
                self.frame_pubs.remove(&id);
                self.failed.remove(&id);
                self.hellos.remove(&id);
                let how = if o.action == "exit" {
                    "left through an exit"
                } else {
                    "destroyed"
                };
                let reason = format!("{how} at t = {} s", self.sim.time());
                if let Err(e) = self
                    .session
                    .put(self.keys.robot_stop(id), encode(&Stop::new(id, &reason)))
                    .congestion_control(CongestionControl::Block)
                    .priority(Priority::DataHigh)
                    .await
                {
                    warn!(robot = id, "publishing stop: {e}");
                }
            }
        }
        Ok(())
    }

    /// Tell every node the run is over.
    pub(crate) async fn end(&self, reason: &str) {
        let msg = encode(&RunEnd::new(reason));
        if let Err(e) = self
            .session
            .put(self.keys.world_end(), msg)
            .congestion_control(CongestionControl::Block)
            .priority(Priority::DataHigh)
            .await
        {
            warn!("publishing run end: {e}");
        }
    }
}
