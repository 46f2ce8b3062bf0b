//! The test oracle: the same scenario with the same world model ([`Sim`]), the same robot
//! logic ([`Brain`]) and the same CCL decisions ([`Ccl`]) in one process, without the
//! bus. A lockstep bus run of the same scenario and seed — timed changes, per-robot
//! overrides and adaptive deployment included — writes the same `poses.csv` byte for
//! byte. What the oracle cannot do (process faults, a real-time clock) it refuses.
//!
//! Its `run.mcap` has the bus run's channels. `/robots/applied` holds, for each robot,
//! the set its brain ran in a tick whenever that changed, logged after the tick, where a
//! bus run logs the robot's `Applied` report at the first tick after it came: the same
//! sets, at the same or a later tick.
//!
//! A tick's brains, like the world's frames and moves, run in parallel on rayon's pool
//! (`RAYON_NUM_THREADS` threads, default one per core); the run directory is byte for
//! byte the same for any number of threads.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use anyhow::{anyhow, bail};
use ccl_operator::rounds::{Ccl, CclState};
use fluidswarm_protocol::{Authority, RobotOutput, SensorFrame};
use fluidswarm_scenario::{ClockMode, Scenario};
use fluidswarm_world::Sim;
use rayon::prelude::*;
use robot_node::Brain;
use world_sim::{Recorder, Summary};

/// Brains run per parallel task at least (fewer cost more to hand out than to run).
const BRAINS_PER_TASK: usize = 16;

/// What the oracle cannot run, or `Ok`.
pub fn supported(scenario: &Scenario) -> anyhow::Result<()> {
    if !scenario.faults.is_empty() {
        bail!(
            "--in-process cannot run `[[faults]]` ({} in this scenario): they kill and freeze processes; run it on the bus",
            scenario.faults.len()
        );
    }
    if scenario.clock == ClockMode::Realtime {
        bail!("--in-process runs lockstep only; this scenario has clock = \"realtime\" (use --set clock=lockstep)");
    }
    Ok(())
}

/// Run `scenario` in-process and write the run directory `dir`.
pub fn run(scenario: &Scenario, run_name: &str, dir: &Path, mcap: bool) -> anyhow::Result<Summary> {
    supported(scenario)?;
    let mut sim = Sim::new(scenario).map_err(|e| anyhow!("{e}"))?;
    let brain = |id: u32| {
        Brain::new(id, scenario.robot_params(id), scenario.guidance())
            .map(|b| b.with_body(scenario.body_of(id)))
            .map_err(|e| anyhow!("robot {id}: {e}"))
    };
    let mut brains = BTreeMap::new();
    for (id, spawn) in scenario.spawn_positions().into_iter().enumerate() {
        let id = id as u32;
        sim.add_robot(id, spawn).map_err(|e| anyhow!("{e}"))?;
        brains.insert(id, brain(id)?);
    }
    // The CCL as swarm-launch starts it with every bus run: its rounds at the ticks its
    // decisions name, on world-sim's schedule (`world_sim::round_due`).
    let mut ccl = Ccl::new(scenario, CclState::initial(scenario));
    let mut set = ccl.param_set().map_err(|e| anyhow!("the CCL's set: {e}"))?;
    let mut next_round: Option<u64> = None;
    let mut last_round: Option<u64> = None;
    let mut recorder = Recorder::create(dir, scenario)?;
    if !mcap {
        recorder = recorder.without_mcap();
    }
    let total_ticks = (scenario.duration / scenario.dt).round() as u64;
    let started = Instant::now();
    recorder.record(&sim)?;
    let robots_start = sim.robot_ids().len() as u32;
    let mut end_reason = "duration";
    let mut frames_sent = 0u64;
    let mut answers = 0u64;
    while sim.tick() < total_ticks {
        let tick = sim.tick();
        // Scenario events first, exactly as world-sim applies them.
        let outcomes = sim.apply_due_events();
        if !outcomes.is_empty() {
            recorder.record_events(&sim, &outcomes)?;
            for o in &outcomes {
                for id in &o.destroyed {
                    brains.remove(id);
                }
            }
        }
        if world_sim::round_due(last_round, next_round, tick) {
            let d = ccl.round(&sim.state());
            last_round = Some(tick);
            next_round = d.next_round;
            set = ccl.param_set().map_err(|e| anyhow!("the CCL's set: {e}"))?;
            sim.set_authority(Authority::from_set(&set));
            for a in &d.admit {
                sim.add_robot(a.id, a.spawn)
                    .map_err(|e| anyhow!("injecting robot {}: {e}", a.id))?;
                brains.insert(a.id, brain(a.id)?);
            }
        }
        let stamp = set.stamp();
        let mut frames = sim.frames();
        recorder.record_params(&sim, stamp)?;
        recorder.record_links(&sim, &fluidswarm_record::from_sim::heard(&frames))?;
        frames_sent += frames.len() as u64;
        // Every brain sees only its own frame: they run in parallel, and the outputs
        // (and the first refusal, by id) come back in id order, as one thread gives them.
        let mut pairs: Vec<(&mut SensorFrame, &mut Brain)> = Vec::with_capacity(frames.len());
        let mut by_id = brains.iter_mut().peekable();
        for f in &mut frames {
            f.params = Some(stamp);
            while by_id.next_if(|(id, _)| **id < f.id).is_some() {}
            if let Some((_, b)) = by_id.next_if(|(id, _)| **id == f.id) {
                pairs.push((f, b));
            }
        }
        let answered: Vec<anyhow::Result<Option<RobotOutput>>> = pairs
            .into_par_iter()
            .with_min_len(BRAINS_PER_TASK)
            .map(|(f, b)| {
                if b.needs(f).is_some() {
                    b.apply_params(&set).map_err(|e| {
                        anyhow!("robot {} refused the CCL's set {stamp}: {e}", f.id)
                    })?;
                }
                Ok(b.on_frame(f))
            })
            .collect();
        let mut outputs = Vec::with_capacity(answered.len());
        for a in answered {
            outputs.extend(a?);
        }
        answers += outputs.len() as u64;
        sim.apply(&outputs);
        recorder.record(&sim)?;
        // What each robot-node reports on `robot/<id>/applied` with its answer: the set
        // it ran, recorded when it changed (world-sim records the report when it comes).
        for f in &frames {
            if let Some(b) = brains.get(&f.id) {
                recorder.record_applied(&sim, f.id, b.params())?;
            }
        }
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
        reproducible: true,
        irreproducible: Vec::new(),
        ccl_missed_rounds: Vec::new(),
        claims_refused: sim.refusals().by_sender().clone(),
        limited_commands: sim.limited_commands(),
        final_metrics: None,
        tick_time: None,
        regions: None,
    };
    recorder.finish(summary, &sim)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The oracle of `scenario` on a pool of `threads`, into `dir`.
    fn run_on(threads: usize, scenario: &Scenario, dir: &Path) {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            assert_eq!(rayon::current_num_threads(), threads);
            run(scenario, "par", dir, false).expect("oracle run");
        });
    }

    #[test]
    fn any_number_of_threads_writes_the_one_thread_run_byte_for_byte() {
        // 300 robots: several tiles of bodies (64) and brains (16) per tick; a lossy,
        // noisy radio and the CCL, so every draw and every round is in the comparison
        // (metrics.csv counts the deliveries and losses).
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/fig16-spread-rd1.6.toml");
        let sets = [
            "robots.count=300",
            "duration=1",
            "world.bounds=[0.0, 0.0, 60.0, 60.0]",
            "robots.placement={ kind = \"block\", center = [30.0, 30.0], spacing = 0.4 }",
            "radio.loss=0.2",
            "radio.noise_std=0.02",
        ]
        .map(String::from);
        let scenario = Scenario::load(&path, &sets).expect("scenario");
        let tmp = tempfile::tempdir().expect("tmp");
        let one = tmp.path().join("one");
        run_on(1, &scenario, &one);
        let poses = std::fs::read_to_string(one.join("poses.csv")).expect("poses");
        // 300 robots × 21 rows (t = 0 … 1 s) and a header.
        assert_eq!(poses.lines().count(), 300 * 21 + 1);
        for threads in [2, 5] {
            let many = tmp.path().join(format!("t{threads}"));
            run_on(threads, &scenario, &many);
            for f in ["poses.csv", "metrics.csv"] {
                let (a, b) = (one.join(f), many.join(f));
                let a = std::fs::read(&a).unwrap_or_else(|e| panic!("{f}: {e}"));
                let b = std::fs::read(&b).unwrap_or_else(|e| panic!("{f}: {e}"));
                assert!(a == b, "{f} differs with {threads} threads");
            }
        }
    }

    #[test]
    fn the_oracle_runs_a_swarm_larger_than_a_bus_run_starts() {
        // One robot over the bus's cap (refused there: setup.rs), two ticks in process.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/spread.toml");
        let n = fluidswarm_scenario::MAX_BUS_ROBOTS + 1;
        let sets = [
            format!("robots.count={n}"),
            "duration=0.1".into(),
            "world.bounds=[0.0, 0.0, 100.0, 100.0]".into(),
            "robots.placement={ kind = \"block\", center = [50.0, 50.0], spacing = 0.4 }".into(),
        ];
        let scenario = Scenario::load(&path, &sets).expect("scenario over the bus cap");
        let tmp = tempfile::tempdir().expect("tmp");
        let s = run(&scenario, "big", &tmp.path().join("big"), false).expect("oracle run");
        assert_eq!((s.robots_start, s.robots_end, s.ticks), (n, n, 2), "{s:?}");
        assert_eq!(s.answers_on_time, 2 * u64::from(n));
    }

    #[test]
    fn honest_swarms_are_never_refused_nor_held_back_by_the_world() {
        // The world's checks (crates/protocol claims) bind only on lies: every model, state
        // equation, body and CCL path below runs with no broadcast refused and no command
        // cut, so the catalog's runs are the ones they were before the checks.
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
        let tmp = tempfile::tempdir().expect("tmp");
        for (name, seconds) in [
            ("spread", 10.0),
            ("fig20-incompressible-corridor", 15.0),
            ("b1.5-circular-D10", 20.0),
            ("fig24-leader", 10.0),
            ("fig16-spread-rd1.6-unicycle", 10.0),
            ("b1.10-adaptive", 40.0),
            ("sim1.1-deployment", 30.0),
            ("fig19-point-force-viscous", 3.0),
        ] {
            let sets = [format!("duration={seconds}")];
            let scenario = Scenario::load(&dir.join(format!("{name}.toml")), &sets)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            let s = run(&scenario, name, &tmp.path().join(name), false).expect("oracle run");
            assert!(s.ticks > 0 && s.answers_on_time > 0, "{name}: {s:?}");
            assert!(
                s.claims_refused.is_empty(),
                "{name}: {:?}",
                s.claims_refused
            );
            assert_eq!(s.limited_commands, 0, "{name}");
        }
    }
}
