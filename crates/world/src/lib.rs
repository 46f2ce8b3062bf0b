//! The simulated world: terrain, bodies, sensing, radio and statistics
