//! [`TelemetryPoses`]: world-sim → outside tools on `telemetry/poses`, the bodies and the
//! radio links of one tick, for a live view (`fluidswarm-viewer`); [`TelemetryEvent`] on
//! `telemetry/events`, each scenario event and failure as the recording's `/events` has
//! it. Postcard, like the control path, and validated on receipt like every other
//! message.

use serde::{Deserialize, Serialize};

use crate::codec::{check, finite, finite2, non_negative, DecodeError, Message};

/// Most robots one [`TelemetryPoses`] may carry (about 45 bytes each).
pub const MAX_POSE_ROBOTS: usize = 4096;
/// Most links one [`TelemetryPoses`] may carry; a sender with more sends none.
pub const MAX_POSE_LINKS: usize = 16_384;

/// One robot's body as a viewer draws it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseEntry {
    pub id: u32,
    /// Position [m].
    pub position: [f64; 2],
    /// Ground height under it [m] (0 without terrain).
    pub z: f64,
    /// Velocity [m/s].
    pub velocity: [f64; 2],
    /// Heading [rad] of a unicycle body; `None` for a point.
    pub heading: Option<f64>,
}

/// The bodies after a tick and the broadcasts the radio delivered in it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TelemetryPoses {
    pub version: u16,
    /// World tick.
    pub tick: u64,
    /// Sim time [s].
    pub time: f64,
    /// At most [`MAX_POSE_ROBOTS`].
    pub robots: Vec<PoseEntry>,
    /// (receiver, sender) pairs delivered in the tick, at most [`MAX_POSE_LINKS`].
    pub links: Vec<(u32, u32)>,
}

impl TelemetryPoses {
    /// A message of the current [`crate::PROTOCOL_VERSION`]. More robots than
    /// [`MAX_POSE_ROBOTS`] are cut; more links than [`MAX_POSE_LINKS`] are left out
    /// altogether (a partial graph would draw a split swarm that is not split).
    pub fn new(
        tick: u64,
        time: f64,
        mut robots: Vec<PoseEntry>,
        mut links: Vec<(u32, u32)>,
    ) -> Self {
        robots.truncate(MAX_POSE_ROBOTS);
        if links.len() > MAX_POSE_LINKS {
            links.clear();
        }
        TelemetryPoses {
            version: crate::PROTOCOL_VERSION,
            tick,
            time,
            robots,
            links,
        }
    }
}

impl Message for TelemetryPoses {
    const NAME: &'static str = "TelemetryPoses";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        finite("time", self.time)?;
        let (n, l) = (self.robots.len(), self.links.len());
        check(n <= MAX_POSE_ROBOTS, || {
            format!("{n} robots, at most {MAX_POSE_ROBOTS}")
        })?;
        check(l <= MAX_POSE_LINKS, || {
            format!("{l} links, at most {MAX_POSE_LINKS}")
        })?;
        for r in &self.robots {
            finite2("position", &r.position)?;
            finite("z", r.z)?;
            finite2("velocity", &r.velocity)?;
            if let Some(h) = r.heading {
                finite("heading", h)?;
            }
        }
        Ok(())
    }
}

/// Longest [`TelemetryEvent::text`] [characters].
pub const MAX_EVENT_TEXT_CHARS: usize = 1024;
/// Longest [`TelemetryEvent::name`] [characters].
pub const MAX_EVENT_NAME_CHARS: usize = 64;

/// How much a [`TelemetryEvent`] matters; Foxglove's Log levels of the same names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EventLevel {
    Debug,
    Info,
    Warning,
    Error,
}

/// Something the world saw happen, as run.mcap's `/events` records it: a scenario event
/// as it applies (`name` its action: `destroy`, `radio`, …) or a robot marked failed
/// (`name` = `world-sim`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TelemetryEvent {
    pub version: u16,
    /// The world's tick.
    pub tick: u64,
    /// Sim time [s], ≥ 0.
    pub time: f64,
    pub level: EventLevel,
    /// Who or what: at most [`MAX_EVENT_NAME_CHARS`] characters.
    pub name: String,
    /// What happened: at most [`MAX_EVENT_TEXT_CHARS`] characters.
    pub text: String,
}

impl TelemetryEvent {
    /// An event of the current [`crate::PROTOCOL_VERSION`]; a longer name or text is cut.
    pub fn new(tick: u64, time: f64, level: EventLevel, name: &str, text: &str) -> Self {
        TelemetryEvent {
            version: crate::PROTOCOL_VERSION,
            tick,
            time,
            level,
            name: name.chars().take(MAX_EVENT_NAME_CHARS).collect(),
            text: text.chars().take(MAX_EVENT_TEXT_CHARS).collect(),
        }
    }
}

impl Message for TelemetryEvent {
    const NAME: &'static str = "TelemetryEvent";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        non_negative("time", self.time)?;
        let (n, t) = (self.name.chars().count(), self.text.chars().count());
        check(n <= MAX_EVENT_NAME_CHARS, || {
            format!("name is {n} characters, at most {MAX_EVENT_NAME_CHARS}")
        })?;
        check(t <= MAX_EVENT_TEXT_CHARS, || {
            format!("text is {t} characters, at most {MAX_EVENT_TEXT_CHARS}")
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{decode, encode};

    fn entry(id: u32) -> PoseEntry {
        PoseEntry {
            id,
            position: [1.0, 2.0],
            z: 0.0,
            velocity: [0.1, 0.0],
            heading: (id % 2 == 1).then_some(0.5),
        }
    }

    #[test]
    fn poses_round_trip() {
        let m = TelemetryPoses::new(7, 0.35, vec![entry(0), entry(1)], vec![(0, 1), (1, 0)]);
        assert_eq!(decode::<TelemetryPoses>(&encode(&m)), Ok(m));
    }

    #[test]
    fn non_finite_numbers_and_too_many_items_are_refused() {
        let mut m = TelemetryPoses::new(1, 0.0, vec![entry(0)], Vec::new());
        m.robots[0].velocity[1] = f64::NAN;
        assert!(matches!(
            decode::<TelemetryPoses>(&encode(&m)),
            Err(DecodeError::Invalid(_))
        ));
        let mut m = TelemetryPoses::new(1, 0.0, Vec::new(), Vec::new());
        m.time = f64::INFINITY;
        assert!(decode::<TelemetryPoses>(&encode(&m)).is_err());
        let mut m = TelemetryPoses::new(1, 0.0, Vec::new(), Vec::new());
        m.links = vec![(0, 1); MAX_POSE_LINKS + 1];
        assert!(matches!(
            decode::<TelemetryPoses>(&encode(&m)),
            Err(DecodeError::Invalid(_))
        ));
        let mut m = TelemetryPoses::new(1, 0.0, Vec::new(), Vec::new());
        m.robots = vec![entry(0); MAX_POSE_ROBOTS + 1];
        assert!(decode::<TelemetryPoses>(&encode(&m)).is_err());
    }

    #[test]
    fn the_constructor_keeps_a_message_within_its_limits() {
        let m = TelemetryPoses::new(
            1,
            0.0,
            vec![entry(0); MAX_POSE_ROBOTS + 5],
            vec![(0, 1); MAX_POSE_LINKS + 1],
        );
        assert_eq!(m.robots.len(), MAX_POSE_ROBOTS);
        assert!(m.links.is_empty());
        let bytes = encode(&m);
        assert!(bytes.len() <= crate::MAX_MESSAGE_BYTES, "{}", bytes.len());
        assert!(decode::<TelemetryPoses>(&bytes).is_ok());
    }

    #[test]
    fn events_round_trip_and_refuse_long_text_and_bad_times() {
        let e = TelemetryEvent::new(
            20,
            1.0,
            EventLevel::Warning,
            "destroy",
            "destroyed 1 robots",
        );
        assert_eq!(decode::<TelemetryEvent>(&encode(&e)), Ok(e.clone()));
        let invalid = |m: &TelemetryEvent| {
            matches!(
                decode::<TelemetryEvent>(&encode(m)),
                Err(DecodeError::Invalid(_))
            )
        };
        let mut m = e.clone();
        m.text = "x".repeat(MAX_EVENT_TEXT_CHARS + 1);
        assert!(invalid(&m));
        let mut m = e.clone();
        m.name = "n".repeat(MAX_EVENT_NAME_CHARS + 1);
        assert!(invalid(&m));
        for t in [f64::NAN, f64::INFINITY, -0.5] {
            let mut m = e.clone();
            m.time = t;
            assert!(invalid(&m), "{t}");
        }
        // A level past the last one is no level at all.
        let mut bytes = encode(&e);
        let level_at = bytes.len() - 1 - e.text.len() - 1 - e.name.len() - 1;
        bytes[level_at] = 9;
        assert!(matches!(
            decode::<TelemetryEvent>(&bytes),
            Err(DecodeError::Malformed(_))
        ));
    }

    #[test]
    fn the_event_constructor_cuts_on_characters() {
        let e = TelemetryEvent::new(
            1,
            0.0,
            EventLevel::Info,
            &"ä".repeat(MAX_EVENT_NAME_CHARS + 3),
            &"é".repeat(MAX_EVENT_TEXT_CHARS * 2),
        );
        assert_eq!(e.name.chars().count(), MAX_EVENT_NAME_CHARS);
        assert_eq!(e.text.chars().count(), MAX_EVENT_TEXT_CHARS);
        assert_eq!(decode::<TelemetryEvent>(&encode(&e)), Ok(e));
    }
}
