//! How [`Guidance`] travels in postcard.
//!
//! fdl's `Guidance` is an internally tagged enum (`{"mode": "direct", …}`), the natural
//! shape for scenario files and JSON, but internally tagged enums need
//! `deserialize_any`, which postcard (not self-describing) cannot provide. So on
//! non-human-readable formats the guidance goes through an externally tagged mirror with
//! the same variants and fields; human-readable formats (JSON, TOML) keep fdl's shape.

use fluidswarm_fdl::Guidance;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Externally tagged mirror of [`Guidance`]; variant order is part of the wire format.
#[derive(Serialize, Deserialize)]
enum Wire {
    None,
    Direct {
        force: [f64; 2],
        reduction: f64,
    },
    Target {
        point: [f64; 2],
        force_magnitude: f64,
    },
    Route {
        waypoints: Vec<[f64; 2]>,
        force_magnitude: f64,
    },
}

impl From<&Guidance> for Wire {
    fn from(g: &Guidance) -> Wire {
        match g.clone() {
            Guidance::None => Wire::None,
            Guidance::Direct { force, reduction } => Wire::Direct { force, reduction },
            Guidance::Target {
                point,
                force_magnitude,
            } => Wire::Target {
                point,
                force_magnitude,
            },
            Guidance::Route {
                waypoints,
                force_magnitude,
            } => Wire::Route {
                waypoints,
                force_magnitude,
            },
        }
    }
}

impl From<Wire> for Guidance {
    fn from(w: Wire) -> Guidance {
        match w {
            Wire::None => Guidance::None,
            Wire::Direct { force, reduction } => Guidance::Direct { force, reduction },
            Wire::Target {
                point,
                force_magnitude,
            } => Guidance::Target {
                point,
                force_magnitude,
            },
            Wire::Route {
                waypoints,
                force_magnitude,
            } => Guidance::Route {
                waypoints,
                force_magnitude,
            },
        }
    }
}

/// `#[serde(with = "guidance_wire::plain")]` for a `Guidance` field.
pub(crate) mod plain {
    use super::*;

    pub(crate) fn serialize<S: Serializer>(g: &Guidance, s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            g.serialize(s)
        } else {
            Wire::from(g).serialize(s)
        }
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Guidance, D::Error> {
        if d.is_human_readable() {
            Guidance::deserialize(d)
        } else {
            Wire::deserialize(d).map(Guidance::from)
        }
    }
}

/// `#[serde(with = "guidance_wire::option")]` for an `Option<Guidance>` field.
pub(crate) mod option {
    use super::*;

    pub(crate) fn serialize<S: Serializer>(g: &Option<Guidance>, s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            g.serialize(s)
        } else {
            g.as_ref().map(Wire::from).serialize(s)
        }
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Option<Guidance>, D::Error> {
        if d.is_human_readable() {
            Option::<Guidance>::deserialize(d)
        } else {
            Option::<Wire>::deserialize(d).map(|w| w.map(Guidance::from))
        }
    }
}
