//! # fluidswarm-animate — pictures of a run
//!
//! [`world_view`]: the world as every picture of a run shows it, and the font they write
//! with.

pub mod world_view;
