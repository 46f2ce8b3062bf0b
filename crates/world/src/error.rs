//! What can go wrong building or populating a world.

use std::path::PathBuf;

use thiserror::Error;

/// A world that cannot be built, or a robot that cannot be placed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum WorldError {
    /// The terrain image is missing or cannot be decoded.
    #[error("terrain image {}: {message}", path.display())]
    Terrain { path: PathBuf, message: String },
    /// The scenario describes a world that cannot be simulated.
    #[error("world: {0}")]
    Config(String),
    /// A spawn point inside an obstacle, outside the bounds or not finite.
    #[error("robot {id}: cannot spawn at {position:?}: {reason}")]
    Spawn {
        id: u32,
        position: [f64; 2],
        reason: String,
    },
    /// A robot id that already has a body.
    #[error("robot {0} already has a body")]
    DuplicateRobot(u32),
}
