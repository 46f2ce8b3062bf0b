//! A world split into regions (docs/regions.md): K world-sim processes, each sending the
//! frames of the robots in its rectangle of the bounds and taking their answers. Region 0
//! leads: it joins the robots, runs the CCL's round, records, and at the start of every
//! tick tells the others ([`RegionLead`] on `region/lead`) which outputs the world applied
//! at the end of the last tick and what changed since (joins, departures, the set in
//! force). Every region holds the whole world's state and applies exactly these, in id
//! order, so every region's world is the lead's, bit for bit. At the end of a tick each
//! other region sends the lead its robots' answers ([`RegionReport`] on
//! `region/<r>/report`).
//!
//! The lead's outputs of a tick are the union of the regions' reports, so a tick waits for
//! every region: one barrier among the regions on top of the one among the robots.

use serde::{Deserialize, Serialize};

use crate::codec::{check, finite2, DecodeError, Message, MAX_BUS_MESSAGE_BYTES};
use crate::messages::{ParamSet, ParamStamp, RobotOutput};
use crate::MAX_REASON_CHARS;

/// Most regions one world may be split into.
pub const MAX_REGIONS: u32 = 64;
/// Largest [`RegionLead`] / [`RegionReport`] [bytes]: every robot's output of a tick
/// (about 120 bytes each) for tens of thousands of robots.
pub const MAX_REGION_MESSAGE_BYTES: usize = MAX_BUS_MESSAGE_BYTES;

/// One change the lead made to the world between two ticks, replayed in order by every
/// other region.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum RegionOp {
    /// A robot got a body at `spawn`.
    Admit { id: u32, spawn: [f64; 2] },
    /// A robot's body was removed (its process went away).
    Remove { id: u32 },
    /// The parameter set the world holds every body to from now on (a CCL decision).
    Hold(Box<ParamSet>),
}

/// lead (region 0) → every other region, on `region/lead`: the start of tick `tick`, or
/// the end of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegionLead {
    pub version: u16,
    /// The tick about to start.
    pub tick: u64,
    /// Changes made during tick `tick - 1`, before its outputs were applied.
    pub settle: Vec<RegionOp>,
    /// The outputs applied at the end of tick `tick - 1`, by id (none at the first tick).
    pub outputs: Vec<RobotOutput>,
    /// Changes made at the start of `tick`, after its scenario events.
    pub ops: Vec<RegionOp>,
    /// The set every frame of `tick` names (lockstep with the CCL).
    pub in_force: Option<ParamStamp>,
    /// Robots marked failed: their frames go out, their answers are not waited for.
    pub failed: Vec<u32>,
    /// The run is over, and why: no tick follows.
    pub end: Option<String>,
}

/// region r → the lead, on `region/<r>/report`: its robots' part of tick `tick`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegionReport {
    pub version: u16,
    pub tick: u64,
    /// The sender's index (must be the one its key names).
    pub region: u32,
    /// The first answer of each of its robots to its frame of `tick`, by id.
    pub outputs: Vec<RobotOutput>,
    /// Its robots waited for that did not answer within `lockstep_timeout_ms`.
    pub missed: Vec<u32>,
    /// Frames it published this tick.
    pub frames: u32,
}

impl RegionLead {
    pub fn new(tick: u64) -> RegionLead {
        RegionLead {
            version: crate::PROTOCOL_VERSION,
            tick,
            settle: Vec::new(),
            outputs: Vec::new(),
            ops: Vec::new(),
            in_force: None,
            failed: Vec::new(),
            end: None,
        }
    }
}

impl RegionReport {
    pub fn new(tick: u64, region: u32) -> RegionReport {
        RegionReport {
            version: crate::PROTOCOL_VERSION,
            tick,
            region,
            outputs: Vec::new(),
            missed: Vec::new(),
            frames: 0,
        }
    }
}

fn sorted_ids(name: &str, ids: impl Iterator<Item = u32>) -> Result<(), DecodeError> {
    let mut last = None;
    for id in ids {
        check(last.is_none_or(|l| l < id), || {
            format!("{name} must be sorted by id, each once")
        })?;
        last = Some(id);
    }
    Ok(())
}

fn outputs_ok(tick: u64, outputs: &[RobotOutput]) -> Result<(), DecodeError> {
    sorted_ids("outputs", outputs.iter().map(|o| o.id))?;
    for o in outputs {
        check(o.tick == tick, || {
            format!("output of robot {} for tick {}, not {tick}", o.id, o.tick)
        })?;
        o.validate()?;
    }
    Ok(())
}

fn ops_ok(ops: &[RegionOp]) -> Result<(), DecodeError> {
    for op in ops {
        match op {
            RegionOp::Admit { spawn, .. } => finite2("admit.spawn", spawn)?,
            RegionOp::Remove { .. } => {}
            RegionOp::Hold(set) => set.validate()?,
        }
    }
    Ok(())
}

impl Message for RegionLead {
    const NAME: &'static str = "RegionLead";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        if !self.outputs.is_empty() {
            check(self.tick > 0, || "outputs before the first tick".into())?;
            outputs_ok(self.tick - 1, &self.outputs)?;
        }
        ops_ok(&self.settle)?;
        ops_ok(&self.ops)?;
        sorted_ids("failed", self.failed.iter().copied())?;
        if let Some(why) = &self.end {
            check(why.chars().count() <= MAX_REASON_CHARS, || {
                format!("end reason longer than {MAX_REASON_CHARS} characters")
            })?;
        }
        Ok(())
    }
}

impl Message for RegionReport {
    const NAME: &'static str = "RegionReport";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        check((1..MAX_REGIONS).contains(&self.region), || {
            format!("region {} is not a reporting region", self.region)
        })?;
        outputs_ok(self.tick, &self.outputs)?;
        sorted_ids("missed", self.missed.iter().copied())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{decode_within, encode, Broadcast};

    fn out(id: u32, tick: u64) -> RobotOutput {
        RobotOutput {
            version: crate::PROTOCOL_VERSION,
            id,
            tick,
            velocity: [0.1, 0.0],
            broadcast: Broadcast {
                flow: Default::default(),
                velocity: [0.1, 0.0],
                mass: 1.0,
                viscosity: 0.0,
                smoothing_length: 1.0,
                comm_radius: 2.0,
                param_version: 0,
                param_epoch: 0,
            },
            wheels: None,
        }
    }

    fn dec<M: Message>(m: &M) -> Result<M, DecodeError> {
        decode_within(&encode(m), MAX_REGION_MESSAGE_BYTES)
    }

    #[test]
    fn a_lead_round_trips_and_its_outputs_must_be_of_the_last_tick_in_id_order() {
        let mut lead = RegionLead::new(5);
        lead.outputs = vec![out(1, 4), out(3, 4)];
        lead.ops = vec![RegionOp::Admit {
            id: 9,
            spawn: [1.0, 2.0],
        }];
        lead.settle = vec![RegionOp::Remove { id: 2 }];
        lead.failed = vec![4, 7];
        assert_eq!(dec(&lead).expect("a valid lead"), lead);
        let mut unsorted = lead.clone();
        unsorted.outputs = vec![out(3, 4), out(1, 4)];
        assert!(dec(&unsorted).unwrap_err().to_string().contains("sorted"));
        let mut stale = lead.clone();
        stale.outputs = vec![out(1, 3)];
        assert!(dec(&stale).unwrap_err().to_string().contains("for tick 3"));
        let mut first = RegionLead::new(0);
        first.outputs = vec![out(1, 0)];
        assert!(dec(&first).is_err(), "no outputs before the first tick");
        let mut nan = lead;
        nan.ops = vec![RegionOp::Admit {
            id: 9,
            spawn: [f64::NAN, 0.0],
        }];
        assert!(dec(&nan).unwrap_err().to_string().contains("admit.spawn"));
    }

    #[test]
    fn a_report_names_a_reporting_region_and_answers_of_its_tick() {
        let mut r = RegionReport::new(7, 1);
        r.outputs = vec![out(2, 7)];
        r.missed = vec![5];
        assert_eq!(dec(&r).expect("a valid report"), r);
        let mut lead = r.clone();
        lead.region = 0;
        assert!(dec(&lead).unwrap_err().to_string().contains("region 0"));
        let mut other = r;
        other.outputs = vec![out(2, 6)];
        assert!(dec(&other).is_err());
    }
}
