//! # fluidswarm-world — the simulated world
//!
//! What the thesis's MATLAB simulator played (Ch. 5.1): the environment (a height-map
//! terrain whose steep slopes are obstacles, plus vector obstacles and walls), the
//! robots' bodies (point particles with 2-D velocity, Ch. 4.3.1 b), their sensors
//! (obstacle points within R_s, own position and velocity, Ch. 4.3.1 c) and the radio
//! between them (neighbours within R_c, with loss, latency and measurement noise), and the
//! statistics of the run.
//!
//! Deterministic and passive: no bus, no clock, no threads. `world-sim` owns a [`Sim`],
//! asks it for the frames of a tick, feeds it the robots' outputs and publishes what comes
//! out; the same scenario, seed and outputs give bit-identical frames.
//!
//! - [`terrain`] — grayscale height map, slope obstacles.
//! - [`geometry`] — segments, polygons, circles: containment, moves, rays.
//! - [`occupancy`] — the combined obstacle grid and the exact tests.
//! - [`sensing`] — the ray-fan obstacle sensor.
//! - [`radio`] — order-independent seeded loss and noise draws.
//! - [`spatial`] — range queries over robot positions.
//! - [`metrics`] — coverage and radio-graph statistics.
//! - [`sim`] — bodies, frames, the radio's delivery and the tick.

pub mod error;
pub mod geometry;
pub mod metrics;
pub mod occupancy;
pub mod radio;
pub mod sensing;
pub mod sim;
pub mod spatial;
pub mod terrain;

pub use error::WorldError;
pub use occupancy::Occupancy;
pub use radio::Radio;
pub use sim::{BodyReading, EventOutcome, Sim};
pub use terrain::Terrain;
