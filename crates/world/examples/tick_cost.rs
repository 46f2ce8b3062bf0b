//! What one world tick costs: 1000 robots on a 0.5 m block (~60 radio neighbours each).
//!
//! `cargo run --release -p fluidswarm-world --example tick_cost -- "[radio];loss=0.1"`
//! (the argument is extra scenario TOML, `;` for newlines).

use std::time::{Duration, Instant};

use fluidswarm_fdl::FlowVars;
use fluidswarm_protocol::{Broadcast, RobotOutput};
use fluidswarm_scenario::Scenario;
use fluidswarm_world::Sim;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let extra = std::env::args()
        .nth(1)
        .unwrap_or_default()
        .replace(';', "\n");
    let text = format!(
        "duration = 10.0\n[world]\nbounds = [0.0, 0.0, 50.0, 50.0]\n[robots]\ncount = 1000\n\
         placement = {{ kind = \"block\", center = [25.0, 25.0], spacing = 0.5 }}\n{extra}\n"
    );
    let s = Scenario::from_toml_str(&text, std::path::Path::new("."), "tick_cost", &[])?;
    let mut sim = Sim::new(&s)?;
    for (i, p) in s.spawn_positions().iter().enumerate() {
        sim.add_robot(i as u32, *p)?;
    }
    let b = Broadcast {
        flow: FlowVars::default(),
        velocity: [0.1, 0.0],
        mass: 1.0,
        viscosity: 0.0,
        smoothing_length: 0.8,
        comm_radius: 2.4,
        param_version: 0,
        param_epoch: 0,
    };
    let (mut tf, mut ta) = (Duration::ZERO, Duration::ZERO);
    let ticks = 10;
    for _ in 0..ticks {
        let a = Instant::now();
        let frames = sim.frames();
        tf += a.elapsed();
        let outs: Vec<_> = frames
            .iter()
            .map(|f| RobotOutput::new(f.id, f.tick, [0.1, 0.0], b))
            .collect();
        let a = Instant::now();
        sim.apply(&outs);
        ta += a.elapsed();
    }
    let a = Instant::now();
    let m = sim.metrics();
    println!(
        "per tick: frames {:?}, apply {:?}; one metrics sample {:?}; {} broadcasts delivered",
        tf / ticks,
        ta / ticks,
        a.elapsed(),
        m.delivered
    );
    Ok(())
}
