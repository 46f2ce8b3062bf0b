//! swarm-launch: start, watch and record whole swarms
