//! The one error type of the crate: every decoder and parser here returns it.

use thiserror::Error;

/// Why bytes or a key from the ROS 2 side were refused.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum Ros2Error {
    /// Longer than the decoder's limit; not parsed at all.
    #[error("payload of {len} bytes exceeds the limit of {max}")]
    TooLarge { len: usize, max: usize },
    /// The 4-byte encapsulation header is missing or names a representation other than
    /// plain CDR (XCDR2, PL_CDR, …).
    #[error("encapsulation {0}")]
    Encapsulation(String),
    /// Not a CDR encoding of the expected type (truncated, bad UTF-8, trailing bytes).
    #[error("malformed payload: {0}")]
    Malformed(String),
    /// Parsed, but a value is out of range (non-finite, inconsistent scan, …).
    #[error("invalid message: {0}")]
    Invalid(String),
    /// A liveliness token, topic key or QoS string not of rmw_zenoh's form.
    #[error("bad key expression: {0}")]
    Key(String),
    /// A publication attachment not of rmw_zenoh's form.
    #[error("bad attachment: {0}")]
    Attachment(String),
}

impl Ros2Error {
    /// A short stable name of the error kind, for counters and logs.
    pub fn kind(&self) -> &'static str {
        match self {
            Ros2Error::TooLarge { .. } => "too_large",
            Ros2Error::Encapsulation(_) => "encapsulation",
            Ros2Error::Malformed(_) => "malformed",
            Ros2Error::Invalid(_) => "invalid",
            Ros2Error::Key(_) => "key",
            Ros2Error::Attachment(_) => "attachment",
        }
    }
}

pub(crate) fn check(ok: bool, why: impl FnOnce() -> String) -> Result<(), Ros2Error> {
    if ok {
        Ok(())
    } else {
        Err(Ros2Error::Invalid(why()))
    }
}

pub(crate) fn finite(name: &str, v: f64) -> Result<(), Ros2Error> {
    check(v.is_finite(), || {
        format!("`{name}` must be finite, got {v}")
    })
}
