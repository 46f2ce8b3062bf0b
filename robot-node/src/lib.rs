//! robot-node: one robot's process running the Fluid Dynamics Layer
