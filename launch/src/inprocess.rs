//! The test oracle: the same scenario with the same world model ([`Sim`]) and the same
//! robot logic ([`Brain`]) in one process, without the bus. A lockstep bus run of the
//! same scenario and seed must write the same `poses.csv` byte for byte.

use std::path::Path;
use std::time::Instant;

use anyhow::anyhow;
use fluidswarm_scenario::Scenario;
use fluidswarm_world::Sim;
use robot_node::Brain;
use world_sim::{Recorder, Summary};

/// Run `scenario` in-process and write the run directory `dir`.
pub fn run(scenario: &Scenario, run_name: &str, dir: &Path) -> anyhow::Result<Summary> {
    let mut sim = Sim::new(scenario).map_err(|e| anyhow!("{e}"))?;
    let mut brains = Vec::new();
    for (id, spawn) in scenario.spawn_positions().into_iter().enumerate() {
        let id = id as u32;
        sim.add_robot(id, spawn).map_err(|e| anyhow!("{e}"))?;
        let brain = Brain::new(id, scenario.robot_params(id), scenario.guidance())
            .map_err(|e| anyhow!("robot {id}: {e}"))?;
        brains.push(brain);
    }
    let mut recorder = Recorder::create(dir, scenario)?;
    let total_ticks = (scenario.duration / scenario.dt).round() as u64;
    let started = Instant::now();
    recorder.record(&sim)?;
    let robots_start = sim.robot_ids().len() as u32;
    let mut end_reason = "duration";
    let mut frames_sent = 0u64;
    let mut answers = 0u64;
    while sim.tick() < total_ticks {
        // Scenario events first, exactly as world-sim applies them.
        let outcomes = sim.apply_due_events();
        if !outcomes.is_empty() {
            recorder.record_events(&sim, &outcomes)?;
        }
        let frames = sim.frames();
        frames_sent += frames.len() as u64;
        let outputs: Vec<_> = frames
            .iter()
            .filter_map(|f| brains.get_mut(f.id as usize)?.on_frame(f))
            .collect();
        answers += outputs.len() as u64;
        sim.apply(&outputs);
        recorder.record(&sim)?;
        if sim.robot_ids().is_empty() {
            end_reason = "no robots";
            break;
        }
    }
    let wall = started.elapsed().as_secs_f64();
    let n = sim.robot_ids().len() as u32;
    let summary = Summary {
        run: run_name.to_string(),
        scenario: scenario.name.clone(),
        clock: "in-process".into(),
        seed: scenario.seed,
        ticks: sim.tick(),
        sim_time: sim.time(),
        wall_time: wall,
        ticks_per_second: if wall > 0.0 {
            sim.tick() as f64 / wall
        } else {
            0.0
        },
        robots_start,
        robots_end: n,
        failed: Vec::new(),
        departed: Vec::new(),
        rejected: Default::default(),
        end_reason: end_reason.into(),
        frames_sent,
        answers_on_time: answers,
        final_metrics: None,
    };
    recorder.finish(summary, &sim)
}
