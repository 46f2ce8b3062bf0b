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
