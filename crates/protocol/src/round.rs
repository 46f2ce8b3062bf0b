//! The CCL's part of a lockstep round: world-sim asks on `ccl/round` ([`CclRound`], a
//! zenoh query) at the ticks the CCL named, and the CCL answers with its decision for
//! that tick ([`CclDecision`]): which parameter set is in force from it and which
//! injected robots the world admits at it. Both sides run the decision at a defined tick,
//! so a lockstep run with adaptive deployment and timed changes replays bit for bit.

use serde::{Deserialize, Serialize};

use crate::ccl::{BodyState, WorldState};
use crate::codec::{check, finite2, non_negative, positive, DecodeError, Message};
use crate::messages::ParamSet;

/// Most robots one [`CclDecision`] may admit at once.
pub const MAX_ADMISSIONS: usize = 256;

/// world-sim → ccl-operator, the payload of a `ccl/round` query at tick `state.tick`:
/// the bodies at the start of the tick (after its scenario events).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CclRound {
    pub version: u16,
    pub state: WorldState,
}

/// One injected robot the world admits at the decision's tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Admission {
    pub id: u32,
    /// Where its body is placed [m].
    pub spawn: [f64; 2],
}

/// ccl-operator → world-sim, the reply to a [`CclRound`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CclDecision {
    pub version: u16,
    /// The round's tick (a reply for another tick is refused).
    pub tick: u64,
    /// The parameter set in force from this tick, whole: every frame of it names this
    /// set's stamp, and the world relays and moves every body by it (the radio's R_c
    /// and the speed limits are the set's, never what a robot claims).
    pub set: ParamSet,
    /// Robots to admit at this tick, in id order; the world waits for their processes.
    pub admit: Vec<Admission>,
    /// The next tick at which the CCL decides (> `tick`), or `None`: no more rounds.
    pub next_round: Option<u64>,
}

impl CclRound {
    pub fn new(state: WorldState) -> CclRound {
        CclRound {
            version: crate::PROTOCOL_VERSION,
            state,
        }
    }
}

fn body_ok(b: &BodyState) -> Result<(), DecodeError> {
    finite2("robot.position", &b.position)?;
    finite2("robot.velocity", &b.velocity)
}

impl Message for CclRound {
    const NAME: &'static str = "CclRound";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        non_negative("state.time", self.state.time)?;
        positive("state.dt", self.state.dt)?;
        let ids = self.state.robots.windows(2).all(|w| w[0].id < w[1].id);
        check(ids, || "robots must be sorted by id, each once".into())?;
        self.state.robots.iter().try_for_each(body_ok)
    }
}

impl Message for CclDecision {
    const NAME: &'static str = "CclDecision";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        check(self.admit.len() <= MAX_ADMISSIONS, || {
            format!("{} admissions, at most {MAX_ADMISSIONS}", self.admit.len())
        })?;
        let ids = self.admit.windows(2).all(|w| w[0].id < w[1].id);
        check(ids, || "admissions must be sorted by id, each once".into())?;
        for a in &self.admit {
            finite2("admit.spawn", &a.spawn)?;
        }
        check(self.set.version == self.version, || {
            format!(
                "set of version {} in a decision of version {}",
                self.set.version, self.version
            )
        })?;
        self.set
            .validate()
            .map_err(|e| DecodeError::Invalid(format!("set: {e}")))?;
        check(self.next_round.is_none_or(|n| n > self.tick), || {
            format!(
                "next_round {:?} must come after tick {}",
                self.next_round, self.tick
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{decode, encode};

    fn decision() -> CclDecision {
        let mut set = ParamSet::new(3, Default::default(), Default::default());
        set.epoch = 1;
        CclDecision {
            version: crate::PROTOCOL_VERSION,
            tick: 40,
            set,
            admit: vec![
                Admission {
                    id: 20,
                    spawn: [1.0, 5.0],
                },
                Admission {
                    id: 21,
                    spawn: [1.1, 5.0],
                },
            ],
            next_round: Some(41),
        }
    }

    #[test]
    fn round_and_decision_round_trip() {
        let r = CclRound::new(WorldState {
            tick: 40,
            time: 2.0,
            dt: 0.05,
            robots: vec![BodyState {
                id: 0,
                position: [1.0, 2.0],
                velocity: [0.0, 0.5],
            }],
        });
        assert_eq!(decode::<CclRound>(&encode(&r)), Ok(r));
        let d = decision();
        assert_eq!(decode::<CclDecision>(&encode(&d)), Ok(d));
    }

    #[test]
    fn bad_decisions_are_refused_naming_the_field() {
        let mut d = decision();
        d.next_round = Some(40);
        let e = decode::<CclDecision>(&encode(&d)).unwrap_err().to_string();
        assert!(e.contains("next_round"), "{e}");
        let mut d = decision();
        d.admit.swap(0, 1);
        let e = decode::<CclDecision>(&encode(&d)).unwrap_err().to_string();
        assert!(e.contains("sorted"), "{e}");
        let mut d = decision();
        d.admit[0].spawn[1] = f64::NAN;
        let e = decode::<CclDecision>(&encode(&d)).unwrap_err().to_string();
        assert!(e.contains("admit.spawn"), "{e}");
        let mut d = decision();
        d.set.global.communication_radius = -1.0;
        let e = decode::<CclDecision>(&encode(&d)).unwrap_err().to_string();
        assert!(
            e.contains("set:") && e.contains("communication_radius"),
            "{e}"
        );
    }

    #[test]
    fn a_round_with_unsorted_or_non_finite_bodies_is_refused() {
        let b = |id, x| BodyState {
            id,
            position: [x, 0.0],
            velocity: [0.0, 0.0],
        };
        let mut r = CclRound::new(WorldState {
            tick: 1,
            time: 0.05,
            dt: 0.05,
            robots: vec![b(2, 0.0), b(1, 0.0)],
        });
        assert!(decode::<CclRound>(&encode(&r)).is_err());
        r.state.robots = vec![b(1, f64::INFINITY)];
        let e = decode::<CclRound>(&encode(&r)).unwrap_err().to_string();
        assert!(e.contains("robot.position"), "{e}");
    }
}
