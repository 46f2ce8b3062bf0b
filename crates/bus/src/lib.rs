//! zenoh session wiring shared by every fluidswarm binary
