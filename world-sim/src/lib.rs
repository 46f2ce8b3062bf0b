//! world-sim: the environment, radio medium and clock of a fluidswarm run
