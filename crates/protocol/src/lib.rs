//! Typed messages and key expressions of the fluidswarm bus
