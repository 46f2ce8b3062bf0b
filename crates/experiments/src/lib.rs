//! # fluidswarm-experiments — the thesis's experiments as regression checks
//!
//! Each experiment of docs/experiments.md is one [`Experiment`] in [`catalog`]: the
//! scenarios it runs (`launch/scenarios/<name>.toml`), what the thesis says, and a list
//! of [`Check`]s — a statistic computed from the run directories ([`stats`] over
//! [`run::Run`]), the thesis's number where it gives one, and the band our value must lie
//! in. `swarm-launch experiments` runs them all in-process and rewrites the results
//! table of docs/experiments.md ([`table`]); `tests/tests/thesis.rs` asserts every band.
//!
//! This crate only reads run directories; running scenarios is the launcher's job.

pub mod catalog;
pub mod run;
pub mod stats;
pub mod table;

pub use catalog::{catalog, Experiment, Figure, ANIMATION, END_SNAPSHOT};
pub use run::Run;

/// One statistic of one experiment, with the band it must lie in.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    /// What is measured, in words (with the window or region).
    pub name: String,
    /// The thesis's value or claim, as text ("87 nodes", "slower than the gas").
    pub thesis: String,
    pub value: f64,
    /// Inclusive band [lo, hi].
    pub lo: f64,
    pub hi: f64,
}

impl Check {
    pub fn new(
        name: impl Into<String>,
        thesis: impl Into<String>,
        value: f64,
        lo: f64,
        hi: f64,
    ) -> Check {
        Check {
            name: name.into(),
            thesis: thesis.into(),
            value,
            lo,
            hi,
        }
    }

    /// Whether the value lies in the band (NaN never does).
    pub fn holds(&self) -> bool {
        self.value >= self.lo && self.value <= self.hi
    }
}

/// The runs of one experiment, by scenario name.
pub type Runs = std::collections::BTreeMap<String, Run>;
