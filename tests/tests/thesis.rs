//! Every row of docs/experiments.md as a test: the experiments run in-process (the
//! oracle, equal byte for byte to a lockstep bus run — tests/tests/replay.rs) on seeds
//! 1–5, and no row may regress: a reproduced check must lie in the band written beside it
//! in `crates/experiments/src/catalog.rs` on every seed, and a known deviation must not
//! have started to hold on every seed (the catalog would then claim less than the runs
//! show). All experiments run once per test binary, at full length, and each test
//! asserts its own experiment's rows.

use std::sync::OnceLock;

use fluidswarm_experiments::{catalog, rows, Row, Run, Runs, Verdict};
use fluidswarm_tests::{bus_run, scratch, serial, summary, workspace};
use swarm_launch::experiments::{ExperimentsArgs, Outcome};

fn outcome() -> &'static Outcome {
    static OUT: OnceLock<Outcome> = OnceLock::new();
    OUT.get_or_init(|| {
        let args = ExperimentsArgs::new(scratch("thesis"), workspace().join("launch/scenarios"));
        swarm_launch::experiments::run(&args).expect("running the experiments")
    })
}

fn assert_row(id: &str) {
    let (e, rows) = outcome()
        .results
        .iter()
        .find(|(e, _)| e.id == id)
        .unwrap_or_else(|| panic!("no experiment {id}"));
    assert!(!rows.is_empty(), "{id} has no checks");
    for r in rows {
        assert_eq!(
            r.values.len(),
            5,
            "{id}: {} ran on {:?}",
            r.check.name,
            r.values
        );
        eprintln!(
            "{id}: {} = {:?} in [{}, {}]: {:?} (thesis: {})",
            r.check.name,
            r.values,
            r.check.lo,
            r.check.hi,
            r.verdict(),
            r.check.thesis
        );
    }
    let bad: Vec<&Row> = rows.iter().filter(|r| r.verdict().is_failure()).collect();
    assert!(
        bad.is_empty(),
        "{} ({}): regressed: {bad:#?}",
        e.title,
        e.claim
    );
}

/// The same row from a lockstep bus run: world-sim, ccl-operator injecting real
/// robot-node processes, the robots on zenoh.
#[test]
fn sim1_1_on_the_bus_holds_the_same_bands() {
    let _serial = serial();
    let dir = scratch("thesis-bus");
    let out = dir.join("sim1.1-deployment");
    bus_run(
        &workspace().join("launch/scenarios/sim1.1-deployment.toml"),
        &out,
        &[],
    );
    assert_eq!(summary(&out)["reproducible"], true, "{}", summary(&out));
    let mut runs = Runs::new();
    runs.insert(
        "sim1.1-deployment".into(),
        Run::read(&out).expect("bus run"),
    );
    let e = catalog()
        .into_iter()
        .find(|e| e.id == "sim1.1")
        .expect("sim1.1");
    let checks = (e.checks)(&runs).expect("checks");
    let bus = rows(&[(1, checks)]).expect("rows");
    for r in &bus {
        eprintln!(
            "bus sim1.1: {} = {:?} in [{}, {}]: {:?}",
            r.check.name,
            r.values,
            r.check.lo,
            r.check.hi,
            r.verdict()
        );
    }
    // The bus run is seed 1 of the catalog's oracle runs, byte for byte: every row has the
    // oracle's value.
    let oracle = &outcome()
        .results
        .iter()
        .find(|(e, _)| e.id == "sim1.1")
        .expect("sim1.1 in the catalog")
        .1;
    for (b, o) in bus.iter().zip(oracle) {
        assert_eq!(b.check.name, o.check.name);
        let v = b.values[0].1;
        let w = o.values[0].1;
        assert!(
            v == w || (v.is_nan() && w.is_nan()),
            "{}: bus {v} against the oracle's seed 1 {w}",
            b.check.name
        );
        assert!(
            !matches!(b.verdict(), Verdict::Regressed { .. }),
            "outside the band on the bus: {b:#?}"
        );
    }
}

#[test]
fn every_experiment_of_the_catalog_has_a_test() {
    let ids: Vec<&str> = fluidswarm_experiments::catalog()
        .iter()
        .map(|e| e.id)
        .collect();
    let here = include_str!("thesis.rs");
    for id in ids {
        assert!(
            here.contains(&format!("assert_row(\"{id}\")")),
            "no test for {id}"
        );
    }
}

#[test]
fn fig16_rd1_0_spreads_to_its_separation_and_stops() {
    assert_row("fig16-rd1.0");
}

#[test]
fn fig16_rd1_6_spreads_to_its_separation_and_stops() {
    assert_row("fig16-rd1.6");
}

#[test]
fn fig16_unicycle_robots_spread_at_the_points_spacing() {
    assert_row("fig16-unicycle");
}

#[test]
fn fig22_a_higher_gas_constant_spreads_faster_to_the_same_coverage() {
    assert_row("fig22");
}

#[test]
fn fig18_viscosity_forms_a_boundary_layer_while_the_flow_goes_on() {
    assert_row("fig18");
}

#[test]
fn fig19_a_point_force_moves_the_neighbours_of_a_viscous_swarm_along() {
    assert_row("fig19");
}

#[test]
fn fig20_the_gas_refills_the_wake_and_the_liquid_leaves_it_uncovered() {
    assert_row("fig20");
}

#[test]
fn fig21_the_liquid_is_dispatched_along_its_waypoints() {
    assert_row("fig21");
}

#[test]
fn fig24_the_leader_stays_linked_to_every_member() {
    assert_row("fig24");
}

#[test]
fn sim1_1_adaptive_deployment_covers_the_room() {
    assert_row("sim1.1");
}

#[test]
fn sim1_1_unicycle_nodes_deploy_against_the_point_run() {
    assert_row("sim1.1-unicycle");
}

#[test]
fn sim1_2_a_smaller_deployment_radius_adds_nodes_and_coverage() {
    assert_row("sim1.2");
}

#[test]
fn sim1_3_the_network_refills_the_destroyed_island() {
    assert_row("sim1.3");
}

#[test]
fn sim2_1_the_swarm_passes_the_hills_to_the_goal() {
    assert_row("sim2.1");
}

#[test]
fn sim2_2_the_swarm_follows_the_track() {
    assert_row("sim2.2");
}

#[test]
fn b1_5_the_circular_model_matches_coverage_and_neighbours() {
    assert_row("b1.5");
}

#[test]
fn b1_7_a_body_force_biases_the_spread() {
    assert_row("b1.7");
}

#[test]
fn b1_8_twenty_four_nodes_cover_a_bounded_room_at_either_deployment_radius() {
    assert_row("b1.8");
}

#[test]
fn b1_10_an_increasing_number_of_nodes_covers_more_at_a_steady_density() {
    assert_row("b1.10");
}

#[test]
fn b2_3_nine_nodes_are_guided_round_the_hills_to_the_target() {
    assert_row("b2.3");
}

#[test]
fn b2_6_noise_costs_nodes_not_coverage() {
    assert_row("b2.6");
}

#[test]
fn b2_8_speed_falls_as_density_rises_under_noise() {
    assert_row("b2.8");
}

#[test]
fn b2_4_continuous_deployment_spreads_in_all_directions() {
    assert_row("b2.4");
}

#[test]
fn b2_9_the_network_recovers_from_the_collapse() {
    assert_row("b2.9");
}

#[test]
fn b3_7_viscosity_slows_and_densifies_the_corridor_flow() {
    assert_row("b3.7");
}

/// One way to take an experiment's behaviour away: in a copy of the scenarios, `from`
/// (which must be there once) becomes `to` in `file`; or, for a key a `[[calibration]]`
/// records (the loader refuses the file edited), `KEY=VALUE` as `--set` gives it.
struct Removal {
    experiment: &'static str,
    change: Change,
    what: &'static str,
}

enum Change {
    Text {
        file: &'static str,
        from: &'static str,
        to: &'static str,
    },
    Set(&'static str),
}

/// The behaviours the thesis names, removed one at a time.
const REMOVALS: &[Removal] = &[
    Removal {
        experiment: "fig24",
        change: Change::Text {
            file: "fig24-leader.toml",
            from: "value = 6.0",
            to: "value = 2.0",
        },
        what: "the leader's larger range",
    },
    Removal {
        experiment: "sim1.3",
        change: Change::Text {
            file: "sim1.3-destroyed-obstacle.toml",
            from: "region = [6.8, 4.8, 9.2, 7.2]",
            to: "region = [0.0, 0.0, 0.1, 0.1]",
        },
        what: "the heap's removal (the flatten event levels a corner instead)",
    },
    Removal {
        experiment: "b1.7",
        change: Change::Text {
            file: "b1.7-directed-f0.5.toml",
            from: "force = [0.5, 0.0]",
            to: "force = [0.0, 0.0]",
        },
        what: "the body force f_x",
    },
    Removal {
        experiment: "b2.3",
        change: Change::Set("guidance.force_magnitude=0.0"),
        what: "the guidance towards the target",
    },
    Removal {
        experiment: "fig19",
        change: Change::Text {
            file: "fig19-point-force-viscous.toml",
            from: "force = [1.0, 0.0]",
            to: "force = [0.0, 0.0]",
        },
        what: "the point force",
    },
];

fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).expect("creating the copy");
    for entry in std::fs::read_dir(from).expect("reading the scenarios") {
        let entry = entry.expect("an entry");
        let target = to.join(entry.file_name());
        if entry.file_type().expect("its type").is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).expect("copying a scenario file");
        }
    }
}

/// Whether experiment `id` fails on seed 1 from the scenarios in `dir` with `sets`: a row
/// out of its band (or without a value), or a run that could not be evaluated at all.
fn fails(id: &str, dir: &std::path::Path, out: &std::path::Path, sets: &[String]) -> bool {
    // A removal the scenario refuses would fail for the wrong reason: each must load.
    let e = catalog()
        .into_iter()
        .find(|e| e.id == id)
        .expect("in the catalog");
    for s in e.scenarios {
        let path = dir.join(format!("{s}.toml"));
        if let Err(err) = fluidswarm_scenario::Scenario::load(&path, sets) {
            panic!("{} with {sets:?} is refused: {err}", path.display());
        }
    }
    let mut args = ExperimentsArgs::new(out.to_path_buf(), dir.to_path_buf());
    args.only = vec![id.to_string()];
    args.seeds = swarm_launch::batch::Seeds(vec![1]);
    args.sets = sets.to_vec();
    match swarm_launch::experiments::run(&args) {
        Err(e) => {
            eprintln!(
                "{id} with {sets:?} from {}: no result: {e:#}",
                dir.display()
            );
            true
        }
        Ok(o) => {
            let failed = o.failures();
            eprintln!("{id} with {sets:?} from {}: {failed:#?}", dir.display());
            !failed.is_empty()
        }
    }
}

/// Every experiment fails once its behaviour is gone: with every robot held to 1 mm/s (a
/// frozen swarm), with the runs cut to 0.5 s (no statistic of a later time has a value),
/// and with each named behaviour of [`REMOVALS`] taken out of its scenario. The control
/// is the committed catalog itself, which the tests above hold to its bands on seed 1
/// among the others.
#[test]
fn every_experiment_fails_once_its_behaviour_is_removed() {
    let scenarios = workspace().join("launch/scenarios");
    let out = scratch("thesis-removed");
    let mut kept = Vec::new();
    for e in catalog() {
        for set in ["fluid.max_speed=0.001", "duration=0.5"] {
            if !fails(e.id, &scenarios, &out, &[set.to_string()]) {
                kept.push(format!("{}: {set}", e.id));
            }
        }
    }
    for r in REMOVALS {
        assert!(
            catalog().iter().any(|e| e.id == r.experiment),
            "no experiment {}",
            r.experiment
        );
        let removed = match r.change {
            Change::Text { file, from, to } => {
                let dir = out.join(format!("scenarios-{}", r.experiment));
                copy_dir(&scenarios, &dir);
                let path = dir.join(file);
                let text = std::fs::read_to_string(&path).expect("the scenario");
                assert_eq!(text.matches(from).count(), 1, "{file}: `{from}`");
                std::fs::write(&path, text.replace(from, to)).expect("writing the copy");
                fails(r.experiment, &dir, &out, &[])
            }
            Change::Set(set) => fails(r.experiment, &scenarios, &out, &[set.to_string()]),
        };
        if !removed {
            kept.push(format!("{}: without {}", r.experiment, r.what));
        }
    }
    assert!(
        kept.is_empty(),
        "experiments that still pass with their behaviour removed: {kept:#?}"
    );
}
