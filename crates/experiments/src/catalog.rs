//! Every experiment of docs/experiments.md: its scenarios, the thesis's claim, and the
//! checks that hold our runs to it. A band is where our value must lie; where the thesis
//! gives a number the band is around it, where it only describes behaviour the band
//! encodes that behaviour (and the row in docs/experiments.md says how).

use crate::run::Pose;
use crate::stats::*;
use crate::{Check, Runs};

/// The `file` of a [`Figure`] that is the run's last snapshot, whatever its duration.
pub const END_SNAPSHOT: &str = "snapshot-end.png";
/// The `file` of a [`Figure`] that is the run animated (`swarm-launch animate`), drawn
/// smaller for the document.
pub const ANIMATION: &str = "animation.gif";

/// A figure of docs/experiments.md drawn from one run: `swarm-launch report` writes
/// `report/<file>` in the run directory (snapshots from `at`; [`END_SNAPSHOT`] for the
/// last one), copied to `docs/img/<name>`; [`ANIMATION`] is drawn to `docs/img/<name>`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figure {
    pub scenario: &'static str,
    pub file: &'static str,
    pub name: &'static str,
}

/// One experiment of the thesis.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// Short id (`fig20`), for `--only` and test names.
    pub id: &'static str,
    /// Where in the thesis.
    pub title: &'static str,
    /// The scenarios it runs (launch/scenarios/<name>.toml).
    pub scenarios: &'static [&'static str],
    /// What the thesis says happens.
    pub claim: &'static str,
    /// Snapshot times drawn for the figures.
    pub at: &'static [f64],
    pub figures: &'static [Figure],
    /// The checks, from the runs of `scenarios`.
    pub checks: fn(&Runs) -> anyhow::Result<Vec<Check>>,
}

fn run<'a>(runs: &'a Runs, name: &str) -> anyhow::Result<&'a crate::Run> {
    runs.get(name)
        .ok_or_else(|| anyhow::anyhow!("the experiment needs a run of `{name}`"))
}

/// Coverage gain t90: first time the coverage gain reaches 90 % of its final value.
fn t90(r: &crate::Run) -> f64 {
    let c0 = metric_at(r, "coverage_m2", 0.0);
    let c1 = metric_end(r, "coverage_m2");
    first_reaching(r, "coverage_m2", 0.0, c0 + 0.9 * (c1 - c0))
}

/// Time mean over t > 0 of coverage per robot.
fn coverage_per_robot(r: &crate::Run) -> f64 {
    let c = r.series("coverage_m2").unwrap_or_default();
    let n = r.series("robots").unwrap_or_default();
    mean(
        c.iter()
            .zip(&n)
            .filter(|((t, _), (_, k))| *t > 0.0 && *k > 0.0)
            .map(|((_, c), (_, k))| c / k),
    )
}

/// A collapse/destroy at `t_event` (applied at the start of its tick, after the sample
/// at `t_event` was taken): (coverage 0.5 s after / at `t_event`, seconds from the event
/// until the coverage is back at 98 % of what it was).
fn dip_and_recovery(r: &crate::Run, t_event: f64) -> (f64, f64) {
    let before = metric_at(r, "coverage_m2", t_event);
    let after = metric_at(r, "coverage_m2", t_event + 0.5);
    let back = first_reaching(r, "coverage_m2", t_event + 0.5, 0.98 * before);
    (after / before, back - t_event)
}

/// Robots destroyed by the run's `destroy` events.
fn destroyed(r: &crate::Run) -> usize {
    r.events
        .iter()
        .filter(|e| e.1 == "destroy")
        .map(|e| e.2)
        .sum()
}

/// The last recorded frame.
fn last_frame(r: &crate::Run) -> anyhow::Result<&crate::run::Frame> {
    r.frames
        .last()
        .ok_or_else(|| anyhow::anyhow!("the run has no poses"))
}

/// The radio graph is one component at the end of the run.
fn one_component(r: &crate::Run, thesis: &str) -> Check {
    Check::new(
        "radio components at the end",
        thesis,
        metric_end(r, "components"),
        1.0,
        1.0,
    )
}

fn spread(
    runs: &Runs,
    name: &str,
    thesis_sep: f64,
    spread_band: f64,
) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, name)?;
    let nn = metric_end(r, "nearest_spacing");
    let nn_std = metric_end(r, "nearest_spacing_std");
    Ok(vec![
        Check::new(
            "mean separation of robots within R_c at the end [m]",
            format!("{thesis_sep} m"),
            metric_end(r, "mean_separation"),
            thesis_sep * 0.9,
            thesis_sep * 1.1,
        ),
        Check::new(
            "nearest-neighbour spacing spread at the end (std / mean)",
            "< 3 % (its statistic is not defined)",
            nn_std / nn,
            0.0,
            spread_band,
        ),
        Check::new(
            "mean speed at the end [m/s] (the swarm stops)",
            "stops",
            metric_end(r, "mean_speed"),
            0.0,
            0.02,
        ),
        one_component(r, "1"),
    ])
}

fn fig16_rd10(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    spread(runs, "fig16-spread-rd1.0", 1.43, 0.2)
}

fn fig16_rd16(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    spread(runs, "fig16-spread-rd1.6", 1.75, 0.05)
}

fn fig22(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let (a, b, c) = (
        run(runs, "fig22-gas-R0.5")?,
        run(runs, "fig22-gas-R2")?,
        run(runs, "fig22-gas-R8")?,
    );
    let peak = |r| metric_max(r, "mean_speed", 0.0, f64::INFINITY).0;
    let cov = [a, b, c].map(|r| metric_end(r, "coverage_m2"));
    let cmax = cov.iter().copied().fold(f64::MIN, f64::max);
    let cmin = cov.iter().copied().fold(f64::MAX, f64::min);
    Ok(vec![
        Check::new(
            "peak mean speed, R = 2 over R = 0.5",
            "higher R: faster",
            peak(b) / peak(a),
            1.3,
            10.0,
        ),
        Check::new(
            "peak mean speed, R = 8 over R = 2",
            "higher R: faster",
            peak(c) / peak(b),
            1.1,
            10.0,
        ),
        Check::new(
            "t90 of the coverage gain, R = 0.5 over R = 8",
            "longer with smaller R",
            t90(a) / t90(c),
            1.5,
            10.0,
        ),
        Check::new(
            "final coverage, largest over smallest of the three",
            "about the same",
            cmax / cmin,
            1.0,
            1.05,
        ),
    ])
}

/// Within 1 m of a corridor wall (y = 0, y = 8) or of the obstacle's surface.
fn near_boundary(p: &Pose) -> bool {
    let wall = p.p[1].min(8.0 - p.p[1]) < 1.0;
    let obstacle = (p.p[0] - 12.0).hypot(p.p[1] - 4.0) - 1.2 < 1.0;
    wall || obstacle
}

fn fig18(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let visc = run(runs, "fig18-viscous-corridor")?;
    let gas = run(runs, "fig20-compressible-corridor")?;
    let (b, i) = speed_split(visc, 5.0, 0.1, near_boundary);
    let (gb, gi) = speed_split(gas, 5.0, 0.1, near_boundary);
    Ok(vec![
        Check::new(
            "boundary-layer speed / interior speed (t ≥ 5 s while moving; boundary: within 1 m of a wall or the obstacle)",
            "near-still robots at the walls and around the obstacle",
            b / i,
            0.0,
            0.5,
        ),
        Check::new(
            "that ratio, viscous over the inviscid gas of Fig. 20",
            "viscosity makes the layer",
            (b / i) / (gb / gi),
            0.0,
            0.75,
        ),
        Check::new("interior speed [m/s] (the flow goes on)", "flows", i, 0.2, 2.0),
    ])
}

const WAKE: [f64; 4] = [13.2, 3.0, 17.0, 5.0];

fn in_branch(p: &Pose) -> bool {
    (10.8..=13.2).contains(&p.p[0]) && (p.p[1] - 4.0).abs() > 1.2
}

fn fig20(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let gas = run(runs, "fig20-compressible-corridor")?;
    let liq = run(runs, "fig20-incompressible-corridor")?;
    let fill = |r| box_fill(r, WAKE, 0.8, 10.0, 15.0, 0.5);
    Ok(vec![
        Check::new(
            "gas: fraction of the wake box x 13.2–17, y 3–5 inside a robot's R_s disc (t 10–15 s)",
            "splits and rejoins behind the obstacle",
            fill(gas),
            0.4,
            1.0,
        ),
        Check::new(
            "liquid: the same fraction",
            "the area behind the obstacle is not covered",
            fill(liq),
            0.0,
            0.1,
        ),
        Check::new(
            "branch speed v_x beside the obstacle (t ≥ 5 s), liquid over gas",
            "the two branches result in a faster flow",
            mean_vx(liq, 5.0, in_branch) / mean_vx(gas, 5.0, in_branch),
            1.5,
            10.0,
        ),
        Check::new(
            "liquid directionality Σv_x/Σ|v| (t ≥ 5 s)",
            "more directional",
            directionality(liq, 5.0),
            directionality(gas, 5.0).max(0.9),
            1.0,
        ),
        Check::new(
            "gas: radio components at the end",
            "rejoins",
            metric_end(gas, "components"),
            1.0,
            1.0,
        ),
    ])
}

fn fig21(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "fig21-dispatch-waypoints")?;
    let path = [
        [10.0, 5.0],
        [16.0, 15.0],
        [27.0, 10.0],
        [35.3, 9.6],
        [48.0, 17.0],
    ];
    let end = last_frame(r)?;
    let track = mean(
        frames(r, 10.0, f64::INFINITY)
            .flat_map(|f| f.robots.iter().map(|p| polyline_distance(p.p, &path))),
    );
    Ok(vec![
        Check::new(
            "fraction of robots within R_c = 3.2 m of the last waypoint at the end",
            "dispatched through 5 waypoints",
            fraction_within(end, [48.0, 17.0], 3.2),
            0.5,
            1.0,
        ),
        Check::new(
            "mean distance to the waypoint track from t = 10 s [m]",
            "a thin track",
            track,
            0.0,
            2.0,
        ),
        one_component(r, "one body"),
    ])
}

fn fig24(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "fig24-leader")?;
    Ok(vec![
        Check::new(
            "largest distance from the leader (robot 0, R_c = 6 m) to any member, whole run [m]",
            "the leader stays linked to all",
            max_distance_from(r, 0),
            0.0,
            6.0,
        ),
        one_component(r, "1"),
    ])
}

fn b15(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let a = run(runs, "b1.5-circular-D20")?;
    let b = run(runs, "b1.5-circular-D10")?;
    Ok(vec![
        Check::new(
            "D = 20: coverage at the end [m²]",
            "~200",
            metric_end(a, "coverage_m2"),
            180.0,
            220.0,
        ),
        Check::new(
            "D = 20: mean neighbours at the end",
            "3.75",
            metric_end(a, "mean_neighbors"),
            3.4,
            4.1,
        ),
        Check::new(
            "D = 10: coverage at the end [m²]",
            "~175",
            metric_end(b, "coverage_m2"),
            157.0,
            193.0,
        ),
        Check::new(
            "D = 10: mean neighbours at the end",
            "10.25",
            metric_end(b, "mean_neighbors"),
            9.5,
            11.0,
        ),
    ])
}

fn b37(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let i = run(runs, "b3.7-corridor-inviscid")?;
    let v = run(runs, "b3.7-corridor-viscous")?;
    let speed = |r| metric_mean(r, "mean_speed", 1e-9, f64::INFINITY);
    let density = |r| metric_mean(r, "mean_density", 1e-9, f64::INFINITY);
    Ok(vec![
        Check::new(
            "coverage per robot, viscous over inviscid (time mean)",
            "less",
            coverage_per_robot(v) / coverage_per_robot(i),
            0.0,
            0.95,
        ),
        Check::new(
            "mean speed, viscous over inviscid (time mean)",
            "slower",
            speed(v) / speed(i),
            0.0,
            0.85,
        ),
        Check::new(
            "mean density, viscous over inviscid (time mean)",
            "denser",
            density(v) / density(i),
            1.2,
            10.0,
        ),
    ])
}

fn sim11(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "sim1.1-deployment")?;
    let end = last_frame(r)?;
    let density = mean(
        r.series("robots")?
            .iter()
            .zip(r.series("coverage_m2")?)
            .filter(|((t, _), _)| (80.0..=90.0).contains(t))
            .map(|((_, n), (_, c))| n / c),
    );
    let nd = metric_mean(r, "mean_neighbor_distance", 80.0, 90.0);
    let nd_std = metric_mean(r, "neighbor_distance_std", 80.0, 90.0);
    Ok(vec![
        Check::new(
            "nodes at the end",
            "87",
            metric_end(r, "robots"),
            87.0 * 0.75,
            87.0 * 1.25,
        ),
        Check::new(
            "coverage at the end [m²]",
            "128",
            metric_end(r, "coverage_m2"),
            128.0 * 0.75,
            128.0 * 1.25,
        ),
        Check::new(
            "node density, nodes / coverage over t 80–90 s [1/m²]",
            "0.68",
            density,
            0.55,
            0.95,
        ),
        Check::new(
            "per-robot mean neighbour distance over t 80–90 s [m]",
            "1.8",
            nd,
            1.5,
            2.0,
        ),
        Check::new(
            "its spread across robots (std / mean) over t 80–90 s",
            "about 8 %",
            nd_std / nd,
            0.0,
            0.12,
        ),
        Check::new(
            "nodes in the room's right half (x > 8 m) at the end",
            "the whole room is covered",
            count_in(end, [8.0, 0.0, 16.0, 12.0]) as f64,
            15.0,
            100.0,
        ),
        one_component(r, "1"),
    ])
}

fn sim12(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let a = run(runs, "sim1.1-deployment")?;
    let b = run(runs, "sim1.2-deployment-rd1.4")?;
    Ok(vec![
        Check::new(
            "nodes at the end",
            "134",
            metric_end(b, "robots"),
            100.0,
            168.0,
        ),
        Check::new(
            "nodes, R_d = 1.4 over R_d = 1.6",
            "134 / 87 = 1.54",
            metric_end(b, "robots") / metric_end(a, "robots"),
            1.1,
            2.0,
        ),
        Check::new(
            "coverage, R_d = 1.4 over R_d = 1.6",
            "158 / 128 = 1.23",
            metric_end(b, "coverage_m2") / metric_end(a, "coverage_m2"),
            1.03,
            1.5,
        ),
    ])
}

fn sim13(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "sim1.3-destroyed-obstacle")?;
    let destroyed = destroyed(r);
    let (dip, back) = dip_and_recovery(r, 60.0);
    let end = last_frame(r)?;
    Ok(vec![
        Check::new(
            "nodes destroyed at t = 60 s",
            "3",
            destroyed as f64,
            3.0,
            3.0,
        ),
        Check::new(
            "coverage 0.5 s after / at the event",
            "a large uncovered area emerges",
            dip,
            0.0,
            0.98,
        ),
        Check::new(
            "seconds until coverage is back at 98 % of before",
            "the network flows into the gap",
            back,
            0.0,
            6.0,
        ),
        Check::new(
            "coverage gain from t = 60 s to the end [m²]",
            "recovers the whole environment",
            metric_end(r, "coverage_m2") - metric_at(r, "coverage_m2", 60.0),
            8.0,
            100.0,
        ),
        Check::new(
            "nodes on the levelled island [6.8, 4.8, 9.2, 7.2] at the end",
            "the gap is refilled",
            count_in(end, [6.8, 4.8, 9.2, 7.2]) as f64,
            2.0,
            20.0,
        ),
    ])
}

fn sim21(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "sim2.1-navigation")?;
    let end = last_frame(r)?;
    let at20 = first_crossing_y(r, 20.0);
    let above = at20.iter().filter(|y| **y > 9.3).count() as f64;
    let below = at20.iter().filter(|y| **y <= 9.3).count() as f64;
    let pass = first_crossing_y(r, 35.0)
        .iter()
        .filter(|y| (7.5..12.5).contains(*y))
        .count() as f64;
    Ok(vec![
        Check::new(
            "robots injected (Table 6: adaptive)",
            "50",
            metric_end(r, "robots"),
            50.0,
            50.0,
        ),
        Check::new(
            "robots passing x = 20 above the first hill (y > 9.3)",
            "the swarm splits at the first hill",
            above,
            5.0,
            50.0,
        ),
        Check::new(
            "robots passing x = 20 below it",
            "the swarm splits at the first hill",
            below,
            5.0,
            50.0,
        ),
        Check::new(
            "robots passing x = 35 through the pass (7.5 < y < 12.5)",
            "rejoins through the pass",
            pass,
            25.0,
            50.0,
        ),
        Check::new(
            "fraction of robots within 6 m of the goal (49, 17) at t = 40 s",
            "the robots reach the exit",
            fraction_within(end, [49.0, 17.0], 6.0),
            0.5,
            1.0,
        ),
    ])
}

fn sim22(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "sim2.2-path-following")?;
    let path = [[1.0, 1.5], [16.0, 16.0], [39.0, 7.0], [49.0, 17.0]];
    let at20 = r
        .frame_at(20.0)
        .ok_or_else(|| anyhow::anyhow!("no poses"))?;
    let track = median(
        at20.robots
            .iter()
            .map(|p| polyline_distance(p.p, &path))
            .collect(),
    );
    Ok(vec![
        Check::new(
            "median distance to the track (entry, 3 waypoints) at t = 20 s [m]",
            "a sequence along the trajectory",
            track,
            0.0,
            1.5,
        ),
        Check::new(
            "mean speed over t 5–25 s [m/s]",
            "speed preserved below V_max = 3",
            metric_mean(r, "mean_speed", 5.0, 25.0),
            2.3,
            3.0,
        ),
    ])
}

fn b26(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let n = run(runs, "b2.6-noise")?;
    let q = run(runs, "b2.7-no-noise")?;
    let cov = |r| metric_mean(r, "coverage_m2", 150.0, 200.0);
    Ok(vec![Check::new(
        "mean coverage over t 150–200, noise over no noise",
        "the same coverage",
        cov(n) / cov(q),
        0.93,
        1.07,
    )])
}

fn b29(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "b2.9-collapse")?;
    let destroyed = destroyed(r);
    let (dip, back) = dip_and_recovery(r, 100.0);
    let before = metric_at(r, "coverage_m2", 100.0);
    Ok(vec![
        Check::new(
            "nodes destroyed at t = 100",
            "14 of 86",
            destroyed as f64,
            12.0,
            18.0,
        ),
        Check::new(
            "coverage 0.5 s after / at the collapse",
            "97.0 / 122.8 = 0.79",
            dip,
            0.6,
            0.9,
        ),
        Check::new(
            "seconds until coverage is back at 98 % of before",
            "within 10 units",
            back,
            0.0,
            12.0,
        ),
        Check::new(
            "largest coverage over t 110–120 / coverage before",
            "covers the new area",
            metric_max(r, "coverage_m2", 110.0, 120.0).0 / before,
            1.0,
            2.0,
        ),
    ])
}

/// Every experiment, in the order of docs/experiments.md.
pub fn catalog() -> Vec<Experiment> {
    vec![
        Experiment {
            id: "fig16-rd1.0",
            title: "Fig. 16/17, R_d = 1.0 m",
            scenarios: &["fig16-spread-rd1.0"],
            claim: "mean separation 1.43 m, std < 3 %; the swarm stops",
            at: &[],
            figures: &[Figure { scenario: "fig16-spread-rd1.0", file: END_SNAPSHOT, name: "fig16-rd1.0.png" }],
            checks: fig16_rd10,
        },
        Experiment {
            id: "fig16-rd1.6",
            title: "Fig. 16/17, R_d = 1.6 m",
            scenarios: &["fig16-spread-rd1.6"],
            claim: "mean separation 1.75 m, std < 3 %; the swarm stops",
            at: &[],
            figures: &[
                Figure { scenario: "fig16-spread-rd1.6", file: END_SNAPSHOT, name: "fig16-rd1.6.png" },
                Figure { scenario: "fig16-spread-rd1.6", file: "separation.png", name: "fig17-separation.png" },
            ],
            checks: fig16_rd16,
        },
        Experiment {
            id: "fig22",
            title: "Fig. 22/23, R = 0.5, 2, 8",
            scenarios: &["fig22-gas-R0.5", "fig22-gas-R2", "fig22-gas-R8"],
            claim: "higher R: faster spreading, higher mean speed; about the same final coverage",
            at: &[],
            figures: &[
                Figure { scenario: "fig22-gas-R8", file: "speed.png", name: "fig22-speed.png" },
                Figure { scenario: "fig22-gas-R0.5", file: "coverage.png", name: "fig23-coverage.png" },
            ],
            checks: fig22,
        },
        Experiment {
            id: "fig18",
            title: "Fig. 18 viscous corridor",
            scenarios: &["fig18-viscous-corridor", "fig20-compressible-corridor"],
            claim: "a boundary layer of near-still robots at the walls and around the obstacle while the rest flows",
            at: &[10.0],
            figures: &[Figure { scenario: "fig18-viscous-corridor", file: "snapshot-10.0.png", name: "fig18-viscous-t10.png" }],
            checks: fig18,
        },
        Experiment {
            id: "fig20",
            title: "Fig. 20 compressible vs incompressible",
            scenarios: &["fig20-compressible-corridor", "fig20-incompressible-corridor"],
            claim: "the gas splits and rejoins behind the obstacle; the liquid's two faster, more directional branches leave it uncovered",
            at: &[12.0],
            figures: &[
                Figure { scenario: "fig20-compressible-corridor", file: "snapshot-12.0.png", name: "fig20-compressible-t12.png" },
                Figure { scenario: "fig20-incompressible-corridor", file: "snapshot-12.0.png", name: "fig20-incompressible-t12.png" },
                Figure { scenario: "fig20-compressible-corridor", file: ANIMATION, name: "fig20-compressible.gif" },
                Figure { scenario: "fig20-incompressible-corridor", file: ANIMATION, name: "fig20-incompressible.gif" },
            ],
            checks: fig20,
        },
        Experiment {
            id: "fig21",
            title: "Fig. 21 / B.3.10 dispatching through 5 waypoints, liquid",
            scenarios: &["fig21-dispatch-waypoints"],
            claim: "the liquid stays on a thin track through the waypoints",
            at: &[],
            figures: &[],
            checks: fig21,
        },
        Experiment {
            id: "fig24",
            title: "Fig. 24 leader with a larger R_c",
            scenarios: &["fig24-leader"],
            claim: "the leader stays linked to all members",
            at: &[],
            figures: &[Figure { scenario: "fig24-leader", file: END_SNAPSHOT, name: "fig24-leader.png" }],
            checks: fig24,
        },
        Experiment {
            id: "sim1.1",
            title: "Sim 1.1 (Table 5) adaptive deployment",
            scenarios: &["sim1.1-deployment"],
            claim: "87 nodes, 128 m², λ 0.68 /m², mean speed → 0.24 m/s, separation 1.8 m ± 8 %",
            at: &[],
            figures: &[
                Figure { scenario: "sim1.1-deployment", file: END_SNAPSHOT, name: "sim1.1-end.png" },
                Figure { scenario: "sim1.1-deployment", file: "coverage_vs_robots.png", name: "sim1.1-coverage-vs-robots.png" },
                Figure { scenario: "sim1.1-deployment", file: ANIMATION, name: "sim1.1.gif" },
            ],
            checks: sim11,
        },
        Experiment {
            id: "sim1.2",
            title: "Sim 1.2 (R_d = 1.4)",
            scenarios: &["sim1.1-deployment", "sim1.2-deployment-rd1.4"],
            claim: "134 nodes, 158 m², 0.85 /m²: more nodes, more coverage",
            at: &[],
            figures: &[Figure { scenario: "sim1.2-deployment-rd1.4", file: "coverage_vs_robots.png", name: "sim1.2-coverage-vs-robots.png" }],
            checks: sim12,
        },
        Experiment {
            id: "sim1.3",
            title: "Sim 1.3 (island and 3 nodes destroyed at 60 s)",
            scenarios: &["sim1.3-destroyed-obstacle"],
            claim: "the network flows into the gap and recovers the whole environment",
            at: &[],
            figures: &[Figure { scenario: "sim1.3-destroyed-obstacle", file: "coverage.png", name: "sim1.3-coverage.png" }],
            checks: sim13,
        },
        Experiment {
            id: "sim2.1",
            title: "Sim 2.1 (Table 6) single-waypoint navigation",
            scenarios: &["sim2.1-navigation"],
            claim: "50 robots split at the first hill, rejoin through the pass, reach (49, 17)",
            at: &[15.0],
            figures: &[
                Figure { scenario: "sim2.1-navigation", file: "snapshot-15.0.png", name: "sim2.1-t15.png" },
                Figure { scenario: "sim2.1-navigation", file: END_SNAPSHOT, name: "sim2.1-end.png" },
                Figure { scenario: "sim2.1-navigation", file: ANIMATION, name: "sim2.1.gif" },
            ],
            checks: sim21,
        },
        Experiment {
            id: "sim2.2",
            title: "Sim 2.2 (R = 0.5, 3 waypoints)",
            scenarios: &["sim2.2-path-following"],
            claim: "a sequence along the track; speed kept near V_max",
            at: &[20.0],
            figures: &[Figure { scenario: "sim2.2-path-following", file: END_SNAPSHOT, name: "sim2.2-t20.png" }],
            checks: sim22,
        },
        Experiment {
            id: "b1.5",
            title: "App. B.1.5 circular model, D = 20 and D = 10",
            scenarios: &["b1.5-circular-D20", "b1.5-circular-D10"],
            claim: "coverage ~200 / ~175 units², 3.75 / 10.25 neighbours",
            at: &[],
            figures: &[Figure { scenario: "b1.5-circular-D20", file: END_SNAPSHOT, name: "b1.5-D20.png" }],
            checks: b15,
        },
        Experiment {
            id: "b2.6",
            title: "App. B.2.6–B.2.8 noise / no noise",
            scenarios: &["b2.6-noise", "b2.7-no-noise"],
            claim: "the same coverage with localisation noise, with more nodes",
            at: &[],
            figures: &[Figure { scenario: "b2.6-noise", file: "coverage_vs_robots.png", name: "b2.6-coverage-vs-robots.png" }],
            checks: b26,
        },
        Experiment {
            id: "b2.9",
            title: "App. B.2.9–B.2.11 collapse",
            scenarios: &["b2.9-collapse"],
            claim: "14 of 86 nodes destroyed, coverage 122.8 → 97.0 (−21 %), recovered within 10 units",
            at: &[99.5, 101.0],
            figures: &[
                Figure { scenario: "b2.9-collapse", file: "coverage.png", name: "b2.9-coverage.png" },
                Figure { scenario: "b2.9-collapse", file: "snapshot-99.5.png", name: "b2.9-before.png" },
            ],
            checks: b29,
        },
        Experiment {
            id: "b3.7",
            title: "App. B.3.7–B.3.9 inviscid vs viscous",
            scenarios: &["b3.7-corridor-inviscid", "b3.7-corridor-viscous"],
            claim: "viscous: less coverage per robot, slower, denser",
            at: &[],
            figures: &[],
            checks: b37,
        },
    ]
}
