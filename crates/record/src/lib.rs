//! # fluidswarm-record — a run as Foxglove sees it
//!
//! - [`scene`]: the swarm, its radio links, obstacles and terrain as Foxglove's
//!   well-known messages (SceneUpdate, Grid), from plain data, with no I/O; shared by
//!   the recording and a live view.
//! - [`mcap`]: `run.mcap`, written by world-sim (bus runs) and by the in-process oracle,
//!   with sim-time log times; [`background`]: the same recording on a writer thread.
//! - [`logs`]: process warnings merged into a finished recording on `/log`.
//! - [`from_sim`]: what a [`fluidswarm_world::Sim`] and its frames hold, in the scene's
//!   terms.
//!
//! Topics, schemas and what each message holds are listed in docs/operator.md
//! ("Foxglove").

pub mod background;
pub mod from_sim;
pub mod logs;
pub mod mcap;
pub mod scene;

pub use background::Background;
pub use mcap::{segment_path, RecordError, Recording, RunFacts};
pub use scene::RobotPose;
