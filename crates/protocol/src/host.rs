//! Adaptive deployment across hosts: the CCL asks a host's agent (`swarm-launch robots
//! --name NAME`) on `host/<name>/deploy` to start an injected robot there, with a
//! [`DeployRequest`] as the query's payload; the agent answers a [`DeployReply`]: started,
//! or refused with a reason (an id beyond the run's, one it holds no credentials for, one
//! already running there).

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::codec::{check, DecodeError, Message, MAX_REASON_CHARS};

/// Longest host name [bytes].
pub const MAX_HOST_NAME: usize = 32;

/// A host agent's name: 1–32 of `a-z 0-9 -`, starting with a letter or digit. It is a
/// key chunk (`host/<name>/deploy`) and a user name (`host-<name>`), so nothing in it may
/// widen a key expression. Stored inline so that a [`crate::Role`] stays `Copy`.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct HostName {
    len: u8,
    bytes: [u8; MAX_HOST_NAME],
}

impl HostName {
    /// The name `s`, or why it is not one.
    pub fn new(s: &str) -> Result<HostName, String> {
        let ok_char = |b: u8| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-';
        if s.is_empty() || s.len() > MAX_HOST_NAME {
            return Err(format!("host name `{s}`: 1 to {MAX_HOST_NAME} characters"));
        }
        if !s.bytes().all(ok_char) || s.starts_with('-') {
            return Err(format!(
                "host name `{s}`: only a-z, 0-9 and '-' (not first) are allowed"
            ));
        }
        let mut bytes = [0u8; MAX_HOST_NAME];
        bytes[..s.len()].copy_from_slice(s.as_bytes());
        Ok(HostName {
            len: s.len() as u8,
            bytes,
        })
    }

    pub fn as_str(&self) -> &str {
        // Only ASCII was ever stored (checked in `new`).
        std::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or("")
    }
}

impl fmt::Display for HostName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Debug for HostName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "HostName({})", self.as_str())
    }
}

/// CCL → host agent: start robot `id` at `spawn` (its admission's point).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeployRequest {
    pub version: u16,
    pub id: u32,
    pub spawn: [f64; 2],
}

/// What the agent did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum DeployOutcome {
    /// The robot-node runs, as this process.
    Started { pid: u32 },
    /// Not started, and why (at most [`MAX_REASON_CHARS`] characters).
    Refused { reason: String },
}

/// Host agent → CCL: the answer to a [`DeployRequest`] for `id`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeployReply {
    pub version: u16,
    pub id: u32,
    pub outcome: DeployOutcome,
}

impl DeployReply {
    /// A refusal of the current version; a longer reason is cut.
    pub fn refused(id: u32, reason: &str) -> DeployReply {
        DeployReply {
            version: crate::PROTOCOL_VERSION,
            id,
            outcome: DeployOutcome::Refused {
                reason: reason.chars().take(MAX_REASON_CHARS).collect(),
            },
        }
    }

    pub fn started(id: u32, pid: u32) -> DeployReply {
        DeployReply {
            version: crate::PROTOCOL_VERSION,
            id,
            outcome: DeployOutcome::Started { pid },
        }
    }
}

impl Message for DeployRequest {
    const NAME: &'static str = "DeployRequest";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        check(self.spawn.iter().all(|v| v.is_finite()), || {
            format!("spawn {:?} is not finite", self.spawn)
        })
    }
}

impl Message for DeployReply {
    const NAME: &'static str = "DeployReply";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        match &self.outcome {
            DeployOutcome::Started { .. } => Ok(()),
            DeployOutcome::Refused { reason } => {
                let n = reason.chars().count();
                check(n <= MAX_REASON_CHARS, || {
                    format!("reason is {n} characters, at most {MAX_REASON_CHARS}")
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{decode, encode, PROTOCOL_VERSION};

    #[test]
    fn host_names_are_key_and_user_safe() {
        for ok in ["b", "host-b", "rack3-n12", &"a".repeat(MAX_HOST_NAME)] {
            assert_eq!(HostName::new(ok).map(|h| h.to_string()), Ok(ok.to_string()));
        }
        for bad in [
            "",
            "-b",
            "B",
            "a/b",
            "a*",
            "a b",
            "ä",
            &"a".repeat(MAX_HOST_NAME + 1),
        ] {
            assert!(HostName::new(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn deploy_messages_round_trip_and_refuse_nonsense() {
        let req = DeployRequest {
            version: PROTOCOL_VERSION,
            id: 21,
            spawn: [1.0, 2.5],
        };
        assert_eq!(decode::<DeployRequest>(&encode(&req)), Ok(req.clone()));
        let nan = DeployRequest {
            spawn: [f64::NAN, 0.0],
            ..req
        };
        assert!(matches!(
            decode::<DeployRequest>(&encode(&nan)),
            Err(DecodeError::Invalid(_))
        ));
        for r in [
            DeployReply::started(21, 4242),
            DeployReply::refused(21, "no credentials"),
        ] {
            assert_eq!(decode::<DeployReply>(&encode(&r)), Ok(r.clone()));
        }
        let long = DeployReply {
            version: PROTOCOL_VERSION,
            id: 1,
            outcome: DeployOutcome::Refused {
                reason: "x".repeat(MAX_REASON_CHARS + 1),
            },
        };
        assert!(matches!(
            decode::<DeployReply>(&encode(&long)),
            Err(DecodeError::Invalid(_))
        ));
        assert_eq!(
            DeployReply::refused(1, &"y".repeat(999)),
            DeployReply {
                version: PROTOCOL_VERSION,
                id: 1,
                outcome: DeployOutcome::Refused {
                    reason: "y".repeat(MAX_REASON_CHARS)
                }
            }
        );
        let old = DeployRequest {
            version: 2,
            id: 1,
            spawn: [0.0, 0.0],
        };
        assert!(matches!(
            decode::<DeployRequest>(&encode(&old)),
            Err(DecodeError::Version { got: 2, .. })
        ));
    }
}
