//! A region other than the lead (`--region R/K`, R > 0; [`crate::regions`]): it plays no
//! part in joins, the CCL or recording. Each tick it takes the lead's [`RegionLead`],
//! replays it on its own copy of the world, sends the frames of the robots in its
//! rectangle, waits for their answers as the lockstep clock does, and reports them.
//!
//! What it replays is checked against its own world: the tick must be the next one, an
//! admitted robot must get a body, so a lead it cannot follow ends it with the reason
//! rather than letting its copy drift from the lead's.

use std::collections::BTreeSet;
use std::time::Duration;

use anyhow::{anyhow, bail};
use fluidswarm_bus::payload_within;
use fluidswarm_protocol::{
    decode_within, encode, Authority, RegionLead, RegionOp, RegionReport, MAX_REGION_MESSAGE_BYTES,
};
use fluidswarm_scenario::ClockMode;
use tracing::{info, warn};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::SampleKind;
use zenoh::Wait;

use crate::events::{output_of, Event};
use crate::regions::Region;
use crate::world::World;

impl<'s> World<'s> {
    /// Follow the lead until it says the run is over; the reason it gave.
    pub(crate) async fn follow(&mut self) -> anyhow::Result<String> {
        if self.scenario.clock != ClockMode::Lockstep {
            bail!("a world split into regions runs in lockstep only");
        }
        let timeout = Duration::from_millis(self.scenario.lockstep_timeout_ms);
        let mut started = false;
        loop {
            let Some(lead) = self.next_lead().await? else {
                return Ok("shutdown".into());
            };
            if let Some(end) = lead.end {
                return Ok(end);
            }
            self.replay(&lead, started)?;
            started = true;
            let tick = lead.tick;
            let mut frames = self.sim.frames();
            frames.retain(|f| self.own(f.position));
            if let Some(stamp) = self.in_force {
                for f in &mut frames {
                    f.params = Some(stamp);
                }
            }
            for f in &frames {
                self.frame_publisher(f.id).await;
            }
            let sent: BTreeSet<u32> = frames.iter().map(|f| f.id).collect();
            let waiting = sent.difference(&self.failed).copied().collect();
            self.answers.arm(tick, sent, waiting);
            let before = self.frames_sent;
            self.publish_frames(&frames);
            let deadline = tokio::time::Instant::now() + timeout;
            while !self.answers.complete() {
                match self.next_event(deadline).await {
                    None => break,
                    // Only the lead admits and removes; a robot gone is not waited for.
                    Some(Event::Gone(id)) => self.answers.forget(id),
                    Some(_) => {}
                }
            }
            let (mut outputs, missed) = self.answers.disarm();
            if self.shutdown.is_triggered() {
                return Ok("shutdown".into());
            }
            for &id in &missed {
                warn!(
                    robot = id,
                    tick, "no answer within {timeout:?}: reported missed"
                );
            }
            outputs.sort_by_key(|o| o.id);
            let Some(Region::Follow(f)) = &self.region else {
                bail!("not a following region");
            };
            let mut report = RegionReport::new(tick, f.split.index);
            report.outputs = outputs;
            report.missed = missed.into_iter().collect();
            report.frames = (self.frames_sent - before) as u32;
            self.answers_on_time += report.outputs.len() as u64;
            f.report_pub
                .put(encode(&report))
                .wait()
                .map_err(|e| anyhow!("reporting tick {tick} to the lead: {e}"))?;
        }
    }

    /// The lead's next message; None at shutdown. Err once the lead's token goes or the
    /// session closes.
    async fn next_lead(&mut self) -> anyhow::Result<Option<RegionLead>> {
        loop {
            let Some(Region::Follow(f)) = &self.region else {
                bail!("not a following region");
            };
            let far = tokio::time::Instant::now() + Duration::from_secs(3600);
            let s = tokio::select! {
                biased;
                _ = self.shutdown.recv() => return Ok(None),
                s = f.lead_token.recv_async() => {
                    let s = s.map_err(|_| anyhow!("the session closed"))?;
                    if s.kind() == SampleKind::Delete {
                        bail!("the lead region went away at tick {}", self.sim.tick());
                    }
                    continue;
                }
                s = f.leads.recv_async() => s.map_err(|_| anyhow!("the session closed"))?,
                // Membership and outputs are the lead's business: taken here only so that
                // their queues never fill (zenoh blocks its receive thread on a full one).
                e = self.next_event(far) => {
                    if e.is_none() && !self.shutdown.is_triggered() {
                        bail!("the session closed");
                    }
                    continue;
                }
            };
            match payload_within(s.payload(), MAX_REGION_MESSAGE_BYTES)
                .and_then(|b| decode_within::<RegionLead>(&b, MAX_REGION_MESSAGE_BYTES))
            {
                Ok(lead) => return Ok(Some(lead)),
                Err(e) => self.rejects.reject("region", e.kind(), &e),
            }
        }
    }

    /// Bring this copy of the world to the start of the lead's tick.
    fn replay(&mut self, lead: &RegionLead, started: bool) -> anyhow::Result<()> {
        if started {
            self.apply_ops(&lead.settle)?;
            if self.sim.tick() + 1 != lead.tick {
                bail!(
                    "the lead is at tick {}, this region at {}: out of step",
                    lead.tick,
                    self.sim.tick()
                );
            }
            self.sim.apply(&lead.outputs);
        } else if self.sim.tick() != lead.tick || !lead.outputs.is_empty() {
            bail!(
                "the lead started at tick {}, this region at {}",
                lead.tick,
                self.sim.tick()
            );
        }
        for o in self.sim.apply_due_events() {
            for id in o.destroyed {
                self.frame_pubs.remove(&id);
                self.out_subs.remove(&id);
            }
        }
        self.apply_ops(&lead.ops)?;
        self.failed = lead.failed.iter().copied().collect();
        self.in_force = lead.in_force;
        Ok(())
    }

    fn apply_ops(&mut self, ops: &[RegionOp]) -> anyhow::Result<()> {
        for op in ops {
            match op {
                RegionOp::Admit { id, spawn } => {
                    self.sim
                        .add_robot(*id, *spawn)
                        .map_err(|e| anyhow!("the lead admitted robot {id}, here: {e}"))?;
                }
                RegionOp::Remove { id } => {
                    self.sim.remove_robot(*id);
                    self.frame_pubs.remove(id);
                    self.out_subs.remove(id);
                }
                RegionOp::Hold(set) => self.sim.set_authority(Authority::from_set(set)),
            }
        }
        Ok(())
    }

    /// Declare robot `id`'s frame publisher, and the subscription to its outputs, if this
    /// region has none yet (it came into this region's rectangle).
    async fn frame_publisher(&mut self, id: u32) {
        if !self.out_subs.contains_key(&id) {
            // Its answers, taken on zenoh's thread as the lead takes its own; anything
            // else (late, another tick's) is the lead's to count, which hears every one.
            let (keys, answers, bound) = (self.keys.clone(), self.answers.clone(), self.id_bound);
            match self
                .session
                .declare_subscriber(self.keys.robot_out(id))
                .callback(move |s| {
                    if answers.armed() {
                        let key = s.key_expr().as_str();
                        if let Ok(o) = output_of(&keys, bound, key, s.payload()) {
                            answers.offer(o);
                        }
                    }
                })
                .await
            {
                Ok(sub) => {
                    self.out_subs.insert(id, sub);
                }
                Err(e) => warn!(robot = id, "cannot take its answers: {e}"),
            }
        }
        if self.frame_pubs.contains_key(&id) {
            return;
        }
        match self
            .session
            .declare_publisher(self.keys.robot_frame(id))
            .congestion_control(CongestionControl::Block)
            .priority(Priority::RealTime)
            .await
        {
            Ok(p) => {
                info!(robot = id, "frames of this robot from this region");
                self.frame_pubs.insert(id, p);
            }
            Err(e) => warn!(robot = id, "cannot publish frames: {e}"),
        }
    }
}
