//! [`Stop`]: world-sim → one robot-node on `robot/<id>/stop`, "your body is gone, exit"
//! (a scenario `destroy` event: node failure). The node leaves as on `world/end`.

use serde::{Deserialize, Serialize};

use crate::codec::{check, DecodeError, Message, MAX_REASON_CHARS};

/// Tells robot `id` to stop its process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stop {
    pub version: u16,
    /// The robot that must stop; must match the id in the key.
    pub id: u32,
    /// Why, at most [`MAX_REASON_CHARS`] characters (e.g. "destroyed at t = 60 s").
    pub reason: String,
}

impl Stop {
    /// A stop of the current [`crate::PROTOCOL_VERSION`]; a longer reason is cut.
    pub fn new(id: u32, reason: &str) -> Stop {
        Stop {
            version: crate::PROTOCOL_VERSION,
            id,
            reason: reason.chars().take(MAX_REASON_CHARS).collect(),
        }
    }
}

impl Message for Stop {
    const NAME: &'static str = "Stop";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        let n = self.reason.chars().count();
        check(n <= MAX_REASON_CHARS, || {
            format!("reason is {n} characters, at most {MAX_REASON_CHARS}")
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{decode, encode};

    #[test]
    fn stop_round_trips_and_refuses_a_long_reason() {
        let s = Stop::new(7, "destroyed");
        assert_eq!(decode::<Stop>(&encode(&s)), Ok(s));
        let long = Stop {
            version: crate::PROTOCOL_VERSION,
            id: 1,
            reason: "x".repeat(MAX_REASON_CHARS + 1),
        };
        assert!(matches!(
            decode::<Stop>(&encode(&long)),
            Err(DecodeError::Invalid(_))
        ));
        assert_eq!(
            Stop::new(1, &"y".repeat(999)).reason.len(),
            MAX_REASON_CHARS
        );
    }
}
