//! The API's client side: one JSON command to `ccl/command`, one JSON reply back — what
//! `send` and the console do, and what any zenoh client can do (docs/operator.md). It
//! lives in [`fluidswarm_ccl_client`], a library, so that other libraries (the viewer)
//! can use it without depending on this binary's crate.

pub use fluidswarm_ccl_client::{is_ok, request, REPLY_TIMEOUT};
