//! What the bus tells the world, decoded and checked in one place before anyone sees it:
//! the robots' liveliness tokens, `Hello`s and outputs, the CCL's token ([`Event`]), and
//! the robots' `Applied` reports. Every robot key is checked against the run's id bound
//! first; what is refused is counted in the [`RejectLog`](fluidswarm_bus::RejectLog).
//!
//! [`World::next_event`] waits for the next event, with a deadline checked before every
//! message; [`World::drain`] takes what is already queued between ticks, within a budget.
//! In lockstep a tick's answers are taken on zenoh's thread ([`output_of`], then
//! [`Collector`](crate::answer::Collector)); what it does not take comes here.

use fluidswarm_bus::decode_payload;
use fluidswarm_protocol::{Applied, Hello, Keys, RobotOutput};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Sample, SampleKind};

use crate::world::World;

/// At most this many queued messages are taken in one drain between ticks: a flood
/// must not keep the clock from ticking.
const DRAIN_BUDGET: usize = 4096;

/// Something the bus told the world.
pub(crate) enum Event {
    Hello(Hello),
    Alive(u32),
    Gone(u32),
    Output(RobotOutput),
    /// The CCL's liveliness token appeared (true) or went away.
    Ccl(bool),
    /// In lockstep, an answer taken on zenoh's thread completed a tick.
    Answered,
}

/// The robot id a robot's key names, if it is below `id_bound`; otherwise the reject's
/// kind and why. Every subscriber of robot keys checks this first.
fn robot_of_key(keys: &Keys, id_bound: u32, key: &str) -> Result<u32, (&'static str, String)> {
    let key_id = keys
        .robot_id(key)
        .ok_or_else(|| ("key", format!("unexpected key {key}")))?;
    if key_id >= id_bound {
        let why = format!("robot {key_id} on {key}: ids of this run are below {id_bound}");
        return Err(("id_bound", why));
    }
    Ok(key_id)
}

/// The [`RobotOutput`] on `key`, decoded and validated, from a robot below `id_bound`
/// whose key names it; otherwise the reject's kind and why.
pub(crate) fn output_of(
    keys: &Keys,
    id_bound: u32,
    key: &str,
    payload: &zenoh::bytes::ZBytes,
) -> Result<RobotOutput, (&'static str, String)> {
    let key_id = robot_of_key(keys, id_bound, key)?;
    let o = decode_payload::<RobotOutput>(payload).map_err(|e| (e.kind(), e.to_string()))?;
    if o.id != key_id {
        return Err((
            "id",
            format!("out of robot {} on the key of {key_id}", o.id),
        ));
    }
    Ok(o)
}

/// The [`Applied`] report on `key`, decoded and validated, from a robot below `id_bound`
/// whose key names it; otherwise the reject's kind and why.
pub(crate) fn applied_of(
    keys: &Keys,
    id_bound: u32,
    key: &str,
    payload: &zenoh::bytes::ZBytes,
) -> Result<Applied, (&'static str, String)> {
    let key_id = robot_of_key(keys, id_bound, key)?;
    let a = decode_payload::<Applied>(payload).map_err(|e| (e.kind(), e.to_string()))?;
    if a.id != key_id {
        return Err((
            "id",
            format!("applied of robot {} on the key of {key_id}", a.id),
        ));
    }
    Ok(a)
}

/// The next sample of `sub`; never, for a subscription this world does not have.
async fn recv(sub: Option<&Subscriber<FifoChannelHandler<Sample>>>) -> zenoh::Result<Sample> {
    match sub {
        Some(s) => s.recv_async().await,
        None => std::future::pending().await,
    }
}

impl<'s> World<'s> {
    /// Decode one sample of a subscriber into an event, counting what is refused.
    fn event(&self, what: &str, sample: Sample) -> Option<Event> {
        if what == "ccl" {
            return Some(Event::Ccl(sample.kind() == SampleKind::Put));
        }
        let key_id = match robot_of_key(&self.keys, self.id_bound, sample.key_expr().as_str()) {
            Ok(id) => id,
            Err((kind, why)) => {
                self.rejects.reject(what, kind, &why);
                return None;
            }
        };
        match what {
            "alive" => Some(match sample.kind() {
                SampleKind::Put => Event::Alive(key_id),
                SampleKind::Delete => Event::Gone(key_id),
            }),
            "hello" => self
                .decode_for::<Hello>(what, key_id, &sample, |h| h.id)
                .map(Event::Hello),
            _ => {
                let key = sample.key_expr().as_str();
                let o = match output_of(&self.keys, self.id_bound, key, sample.payload()) {
                    Ok(o) => o,
                    Err((kind, why)) => {
                        self.rejects.reject(what, kind, &why);
                        return None;
                    }
                };
                if self.answers.elsewhere(o.id) {
                    // A split world: another region sent its frame and takes its answer.
                    return None;
                }
                if !self.sim.contains(o.id) {
                    // No frame of this world asked for it (not late either).
                    let why = format!("output of robot {}, which has no body", o.id);
                    self.rejects.reject(what, "unknown", &why);
                    return None;
                }
                Some(Event::Output(o))
            }
        }
    }

    /// Count an output for a tick whose frames were not sent yet.
    pub(crate) fn refuse_future(&self, o: &RobotOutput, tick: u64) {
        let why = format!(
            "output of robot {} for tick {}, world at {tick}",
            o.id, o.tick
        );
        self.rejects.reject("out", "future_tick", &why);
    }

    /// Decode a robot's message and check it is the robot its key names.
    fn decode_for<M: fluidswarm_protocol::Message>(
        &self,
        what: &str,
        key_id: u32,
        sample: &Sample,
        id_of: impl Fn(&M) -> u32,
    ) -> Option<M> {
        match decode_payload::<M>(sample.payload()) {
            Ok(m) if id_of(&m) == key_id => Some(m),
            Ok(m) => {
                let detail = format!("{what} of robot {} on the key of {key_id}", id_of(&m));
                self.rejects.reject(what, "id", &detail);
                None
            }
            Err(e) => {
                self.rejects.reject(what, e.kind(), &e);
                None
            }
        }
    }

    /// Wait for the next event from the bus, or None at `deadline` / shutdown.
    ///
    /// The deadline is checked before every message, first: under a flood the
    /// subscribers are always ready, and a deadline polled after them never fires.
    pub(crate) async fn next_event(&self, deadline: tokio::time::Instant) -> Option<Event> {
        loop {
            if self.shutdown.is_triggered() || tokio::time::Instant::now() >= deadline {
                return None;
            }
            let (what, sample) = tokio::select! {
                biased;
                _ = self.shutdown.recv() => return None,
                _ = tokio::time::sleep_until(deadline) => return None,
                _ = self.answers.completed() => return Some(Event::Answered),
                // Unbiased among the subscribers: a flood on one starves no other.
                s = async {
                    tokio::select! {
                        s = recv(self.out_sub.as_ref()) => ("out", s),
                        s = self.alive_sub.recv_async() => ("alive", s),
                        s = recv(self.hello_sub.as_ref()) => ("hello", s),
                        s = self.ccl_alive_sub.recv_async() => ("ccl", s),
                    }
                } => s,
            };
            let Ok(sample) = sample else {
                // A subscriber closed: the session is going away.
                return None;
            };
            if let Some(e) = self.event(what, sample) {
                return Some(e);
            }
        }
    }

    /// A message already queued on any subscriber, without waiting; the subscriber tried
    /// first rotates with `turn`, so none is starved.
    fn ready_sample(&self, turn: usize) -> Option<(&'static str, Sample)> {
        for k in 0..4 {
            let (what, sub) = match (turn + k) % 4 {
                0 => ("out", self.out_sub.as_ref()),
                1 => ("alive", Some(&self.alive_sub)),
                2 => ("hello", self.hello_sub.as_ref()),
                _ => ("ccl", Some(&self.ccl_alive_sub)),
            };
            if let Some(Ok(Some(s))) = sub.map(|s| s.try_recv()) {
                return Some((what, s));
            }
        }
        None
    }

    /// Take what is already queued (at most [`DRAIN_BUDGET`] messages), without waiting.
    pub(crate) async fn drain(&mut self, outputs: &mut Vec<RobotOutput>) {
        for turn in 0..DRAIN_BUDGET {
            let Some((what, sample)) = self.ready_sample(turn) else {
                break;
            };
            if let Some(o) = self.event(what, sample).and_then(|e| self.on_membership(e)) {
                outputs.push(o);
            }
        }
        self.admit().await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fluidswarm_protocol::{encode, ParamStamp};
    use zenoh::bytes::ZBytes;

    #[test]
    fn an_applied_report_is_taken_only_from_the_robot_its_key_names() {
        let keys = Keys::new("r").expect("valid");
        let stamp = ParamStamp {
            epoch: 1,
            version: 3,
        };
        let report = |id| ZBytes::from(encode(&Applied::new(id, stamp, [7; 16])));
        let got = applied_of(&keys, 10, &keys.robot_applied(4), &report(4));
        assert_eq!(got, Ok(Applied::new(4, stamp, [7; 16])));
        let kind =
            |key: &str, payload: &ZBytes| applied_of(&keys, 10, key, payload).map_err(|e| e.0);
        assert_eq!(kind(&keys.robot_applied(4), &report(5)), Err("id"));
        assert_eq!(kind(&keys.robot_applied(12), &report(12)), Err("id_bound"));
        assert_eq!(kind("fluidswarm/r/robot/x/applied", &report(4)), Err("key"));
        assert_eq!(
            kind(&keys.robot_applied(4), &ZBytes::from(vec![99u8, 0xff])),
            Err("version")
        );
        let junk = ZBytes::from(vec![fluidswarm_protocol::PROTOCOL_VERSION as u8, 0xff]);
        assert_eq!(kind(&keys.robot_applied(4), &junk), Err("malformed"));
    }
}
