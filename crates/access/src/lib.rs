//! # fluidswarm-access — who may steer a run
//!
//! Every process of a run joins the bus as one role of [`fluidswarm_protocol::Role`]:
//! world, ccl, each robot as its own user, console, viewer. This crate turns the
//! protocol's role table ([`fluidswarm_protocol::Keys::grants`]) into zenoh's access
//! control, deny by default ([`access_control`]), and writes a run's credentials: one
//! user and password per role, a complete zenoh configuration per role, owner-only files
//! ([`AccessDir`]). zenoh enforces it on the hub; nothing here inspects a message.

mod acl;
mod dir;
mod files;

pub use acl::{access_control, access_control_ros2};
pub use dir::{parse_ids, write_private_copy, AccessDir, Manifest, Plan};
pub use files::{check_private, private_dir, write_secret};
