//! Encoding and the distrustful decoder.
//!
//! Every byte that arrives over the bus may come from a buggy, old or hostile process, so
//! [`decode`] checks in this order and never panics: size (before any parsing), version
//! (the first field, read on its own so a frame of another version is named as such
//! instead of failing somewhere in the middle), postcard structure (including trailing
//! garbage), then [`Message::validate`] on the values.

use serde::de::DeserializeOwned;
use serde::Serialize;
use thiserror::Error;

use crate::PROTOCOL_VERSION;

/// Largest frame [`decode`] parses [bytes]. A frame with the maximum 1024 neighbours is
/// about 120 KiB; anything bigger is a bug or an attack.
pub const MAX_MESSAGE_BYTES: usize = 256 * 1024;
/// Longest `world/state` snapshot (JSON): the largest message of the protocol.
pub const MAX_WORLD_STATE_BYTES: usize = 16 * MAX_MESSAGE_BYTES;
/// The largest message any key of the protocol carries; zenoh is told to drop anything
/// longer before reassembling it (its own default is 1 GiB).
pub const MAX_BUS_MESSAGE_BYTES: usize = MAX_WORLD_STATE_BYTES;
/// Most neighbours one [`crate::SensorFrame`] may carry.
pub const MAX_NEIGHBORS: usize = 1024;
/// Most obstacle points one [`crate::SensorFrame`] may carry.
pub const MAX_OBSTACLE_POINTS: usize = 1024;
/// Most overrides one [`crate::ParamSet`] may carry.
pub const MAX_OVERRIDES: usize = 1024;
/// Most robot ids one [`crate::RobotOverride`] may name.
pub const MAX_IDS_PER_OVERRIDE: usize = 10_000;
/// Longest [`crate::RunEnd::reason`] [characters].
pub const MAX_REASON_CHARS: usize = 256;

/// Why a frame was rejected.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum DecodeError {
    /// Bigger than [`MAX_MESSAGE_BYTES`]; not parsed at all.
    #[error("message of {len} bytes exceeds the limit of {max}")]
    TooLarge { len: usize, max: usize },
    /// Not a postcard encoding of the expected message (truncated, garbage, trailing bytes).
    #[error("malformed message: {0}")]
    Malformed(String),
    /// Well-formed prefix but another protocol version.
    #[error("protocol version {got}, expected {expected}")]
    Version { got: u16, expected: u16 },
    /// Parsed, but a value is out of range (non-finite, negative mass, too many items …).
    #[error("invalid message: {0}")]
    Invalid(String),
}

impl DecodeError {
    /// A short stable name of the error kind, for counters and logs: `too_large`,
    /// `malformed`, `version` or `invalid`.
    pub fn kind(&self) -> &'static str {
        match self {
            DecodeError::TooLarge { .. } => "too_large",
            DecodeError::Malformed(_) => "malformed",
            DecodeError::Version { .. } => "version",
            DecodeError::Invalid(_) => "invalid",
        }
    }
}

/// A control-path message: postcard-encoded, versioned, validated on receipt.
pub trait Message: Serialize + DeserializeOwned {
    /// The message's name, for logs.
    const NAME: &'static str;
    /// The message's `version` field.
    fn version(&self) -> u16;
    /// Range checks on the decoded values; [`decode`] calls it.
    fn validate(&self) -> Result<(), DecodeError>;
}

/// postcard bytes of `m`.
pub fn encode<M: Message>(m: &M) -> Vec<u8> {
    // Serialising these plain structs into a Vec cannot fail: postcard only fails on
    // unsupported serde features (none are used) or a full fixed buffer (a Vec grows).
    postcard::to_stdvec(m).unwrap_or_default()
}

/// Decode and validate a frame; never panics, whatever the bytes.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, DecodeError> {
    decode_within(bytes, MAX_MESSAGE_BYTES)
}

/// [`decode`] for a message that may be longer than [`MAX_MESSAGE_BYTES`], up to `max`
/// (a region's messages carry a whole tick's outputs).
pub fn decode_within<M: Message>(bytes: &[u8], max: usize) -> Result<M, DecodeError> {
    if bytes.len() > max {
        return Err(DecodeError::TooLarge {
            len: bytes.len(),
            max,
        });
    }
    let (got, _) = postcard::take_from_bytes::<u16>(bytes)
        .map_err(|e| DecodeError::Malformed(format!("{}: version: {e}", M::NAME)))?;
    if got != PROTOCOL_VERSION {
        return Err(DecodeError::Version {
            got,
            expected: PROTOCOL_VERSION,
        });
    }
    let (m, rest) = postcard::take_from_bytes::<M>(bytes)
        .map_err(|e| DecodeError::Malformed(format!("{}: {e}", M::NAME)))?;
    if !rest.is_empty() {
        return Err(DecodeError::Malformed(format!(
            "{}: {} trailing bytes",
            M::NAME,
            rest.len()
        )));
    }
    m.validate().map_err(|e| match e {
        DecodeError::Invalid(s) => DecodeError::Invalid(format!("{}: {s}", M::NAME)),
        other => other,
    })?;
    Ok(m)
}

pub(crate) fn check(ok: bool, why: impl FnOnce() -> String) -> Result<(), DecodeError> {
    if ok {
        Ok(())
    } else {
        Err(DecodeError::Invalid(why()))
    }
}

/// Names are formatted only for an error: validation runs on every message of a tick.
pub(crate) fn finite(name: impl std::fmt::Display, v: f64) -> Result<(), DecodeError> {
    check(v.is_finite(), || {
        format!("`{name}` must be finite, got {v}")
    })
}

pub(crate) fn finite2(name: impl std::fmt::Display, v: &[f64; 2]) -> Result<(), DecodeError> {
    finite(&name, v[0])?;
    finite(&name, v[1])
}

pub(crate) fn non_negative(name: impl std::fmt::Display, v: f64) -> Result<(), DecodeError> {
    finite(&name, v)?;
    check(v >= 0.0, || format!("`{name}` must be >= 0, got {v}"))
}

pub(crate) fn positive(name: impl std::fmt::Display, v: f64) -> Result<(), DecodeError> {
    finite(&name, v)?;
    check(v > 0.0, || format!("`{name}` must be > 0, got {v}"))
}
