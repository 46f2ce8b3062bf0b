//! End-to-end tests that start real fluidswarm processes; the tests live in tests/tests/.
