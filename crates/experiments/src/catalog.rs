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

/// The centroid of the robots at sim time `t`; none when the run never reached it.
fn centroid_at(r: &crate::Run, t: f64) -> Option<[f64; 2]> {
    r.frame_at(t).filter(|f| !f.robots.is_empty()).map(centroid)
}

/// The last recorded frame.
fn last_frame(r: &crate::Run) -> anyhow::Result<&crate::run::Frame> {
    r.frames
        .last()
        .ok_or_else(|| anyhow::anyhow!("the run has no poses"))
}

// How the bands are written (docs/experiments.md, "How a row is judged"), before any run:
// a number the thesis states flatly gets ±10 % (a count ±15 %), "around"/"about" ±25 %,
// "less than X" is [0, X], an order ("faster", "denser") needs a 5 % margin: a ratio
// ≥ 1.05 or ≤ 0.95, and a trend ("drops as … increases") a correlation ≤ −0.5 (≥ 0.5).
// A claim that only a frozen or absent swarm would also meet gets a second check that
// such a swarm fails (the flow goes on, the leader is there).
//
// A known deviation carries a second band, around what we do measure: the committed
// catalog's [min, max] over seeds 1–5 widened on each side by the larger of 10 % of the
// mean's magnitude and a quarter of the range, rounded outwards to three digits. It is a
// regression guard, not a claim: a value that leaves it (or a NaN) fails like a reproduced
// row leaving the thesis's band. It is re-derived only in a change that alters the model
// or the scenario on purpose, and that change says so.

/// Sim 1.x and B.2's room (the indoor terrain, 16 m × 12 m at 0.1 m/px).
const ROOM: [f64; 4] = [0.0, 0.0, 16.0, 12.0];

const FIG16_SEP: &str = "§4.4.1: “Figure 17 also shows that when R_d is changed from 1m to 1.6m, the average separation among neighboring robots increases from 1.43m to 1.75m.”";
const FIG16_STD: &str = "§4.4.1: “For both cases, the standard deviation around the average separation is less than 3% after the system ceases to move.”";
const FIG16_STOP: &str = "§4.4.1: “The final distribution of the robots reached after spreading out and stopping due to the connectivity constraint is given in Figure 16.”";

fn spread(runs: &Runs, name: &str, thesis_sep: f64) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, name)?;
    let nn = metric_end(r, "nearest_spacing");
    let nn_std = metric_end(r, "nearest_spacing_std");
    let mut std = Check::new(
        "nearest-neighbour spacing spread at the end (std / mean)",
        "< 3 %",
        nn_std / nn,
        0.0,
        0.03,
    )
    .quote(FIG16_STD);
    if thesis_sep < 1.5 {
        std = std.deviation("at R_d = 1.0 m half the neighbours within R_c sit outside the support domain and never push, so a start that is off the lattice is not always evened out: the spread stays at 10 % on one seed of five", -0.008, 0.122);
    }
    Ok(vec![
        Check::new(
            "mean separation of robots within R_c at the end [m]",
            format!("{thesis_sep} m"),
            metric_end(r, "mean_separation"),
            thesis_sep * 0.9,
            thesis_sep * 1.1,
        )
        .quote(FIG16_SEP),
        std,
        Check::new(
            "mean speed at the end [m/s]",
            "stops",
            metric_end(r, "mean_speed"),
            0.0,
            0.02,
        )
        .quote(FIG16_STOP),
        Check::new(
            "radio components at the end",
            "connected (stopped by the connectivity constraint)",
            metric_end(r, "components"),
            1.0,
            1.0,
        )
        .quote(FIG16_STOP),
    ])
}

fn fig16_rd10(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    spread(runs, "fig16-spread-rd1.0", 1.43)
}

fn fig16_rd16(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let mut checks = spread(runs, "fig16-spread-rd1.6", 1.75)?;
    let sep = |n| run(runs, n).map(|r| metric_end(r, "mean_separation"));
    checks.push(
        Check::new(
            "mean separation at the end, R_d = 1.6 over R_d = 1.0",
            "1.75 / 1.43 = 1.22",
            sep("fig16-spread-rd1.6")? / sep("fig16-spread-rd1.0")?,
            1.22 * 0.9,
            1.22 * 1.1,
        )
        .quote("§4.4.1: “It is seen that the separation among robots is larger when R_d is increased.”")
        .against("fig16-spread-rd1.0"),
    );
    Ok(checks)
}

// Unicycle robots (issue 20; docs/model.md §6). The thesis runs none: its claim is only
// that real robot dynamics are the next step, so each row is a contrast with the point run
// of the same scenario and seed, and its band is how much the dynamics may cost, written
// before the first run: spacing, coverage and node count within the thesis's own ±10 %
// (count ±15 %), still one connected network, and at most twice the time to settle.
const CH6_DYNAMICS: &str = "Ch. 6: “the primary improvement would be to develop a realistic simulator that can simulate embodied agents, sensing uncertainties, communication aspects, more complex environment features, and various real robot dynamics.”";

const UNICYCLE_BRAKING: &str = "(48) stops a point body the tick its damping factor reaches 0; a unicycle brakes at a_max = 2 m/s² and overshoots, so links break and the spacing is not evened out; with a_max = 1000 m/s² the network stays connected on every seed (measured with --set robots.unicycle.max_accel=1000)";
const UNICYCLE_RUBBLE: &str = "the unicycle nodes clear the entrance slowly (every change of the FDL's direction is a turn first), so Listing 2 finds λ = 7 nodes within R_d of the deployment point on 69–76 % of the ticks to 60 s, against 40–55 % for the points, and injects 45–58 nodes against 74–98; it is not the rubble: the discs work in configuration space (each obstacle point's clearance from the rim, docs/model.md §8) and still meet it 590–740 times a run, but with radius 0 (0–8 blocked moves) the node ratio is 0.67 [0.57, 0.79], and before the obstacles were grown by the radius it was 0.65 [0.59, 0.71]";

/// The first sample time after which `col` stays at or below `level` to the end
/// (infinite if its last sample is above).
fn settled_at(r: &crate::Run, col: &str, level: f64) -> f64 {
    let s = r.series(col).unwrap_or_default();
    match s.iter().rposition(|(_, v)| *v > level) {
        None => s.first().map_or(f64::INFINITY, |(t, _)| *t),
        Some(k) => s.get(k + 1).map_or(f64::INFINITY, |(t, _)| *t),
    }
}

fn fig16_unicycle(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let (u, p) = (
        run(runs, "fig16-spread-rd1.6-unicycle")?,
        run(runs, "fig16-spread-rd1.6")?,
    );
    let ratio = |col| metric_end(u, col) / metric_end(p, col);
    let nn_std = metric_end(u, "nearest_spacing_std") / metric_end(u, "nearest_spacing");
    Ok(vec![
        Check::new(
            "mean separation at the end, unicycle over point",
            "within 10 % of the point run",
            ratio("mean_separation"),
            0.9,
            1.1,
        )
        .quote(CH6_DYNAMICS)
        .against("fig16-spread-rd1.6"),
        Check::new(
            "nearest-neighbour spacing spread at the end (std / mean), unicycle",
            "< 3 %, as the point run's",
            nn_std,
            0.0,
            0.03,
        )
        .quote(FIG16_STD)
        .deviation(UNICYCLE_BRAKING, 0.0137, 0.0693),
        Check::new(
            "coverage at the end, unicycle over point",
            "within 10 % of the point run",
            ratio("coverage_m2"),
            0.9,
            1.1,
        )
        .quote(CH6_DYNAMICS)
        .against("fig16-spread-rd1.6"),
        Check::new(
            "radio components at the end, unicycle",
            "connected",
            metric_end(u, "components"),
            1.0,
            1.0,
        )
        .quote(FIG16_STOP)
        .deviation(UNICYCLE_BRAKING, 0.5, 3.5),
        Check::new(
            "time until the mean speed stays ≤ 0.02 m/s, unicycle over point",
            "at most twice the point run's",
            settled_at(u, "mean_speed", 0.02) / settled_at(p, "mean_speed", 0.02),
            0.0,
            2.0,
        )
        .quote(CH6_DYNAMICS)
        .against("fig16-spread-rd1.6")
        .deviation("every change of the FDL's direction is a turn first (the steered point moves sideways at d·ω while the axle turns), so the small corrections after the spread keep the mean speed above 0.02 m/s about four times as long; with a_max = 1000 m/s² the ratio stays 5.8 [4.8, 6.2], so braking is not the cause", 2.98, 5.22),
    ])
}

fn sim11_unicycle(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let (u, p) = (
        run(runs, "sim1.1-deployment-unicycle")?,
        run(runs, "sim1.1-deployment")?,
    );
    let nd = |r| metric_mean(r, "mean_neighbor_distance", 80.0, 90.0);
    Ok(vec![
        Check::new(
            "nodes in the room at the end, unicycle over point",
            "within 15 % of the point run",
            in_room_end(u)? / in_room_end(p)?,
            0.85,
            1.15,
        )
        .quote(CH6_DYNAMICS)
        .against("sim1.1-deployment")
        .deviation(UNICYCLE_RUBBLE, 0.397, 0.916),
        Check::new(
            "coverage at the end, unicycle over point",
            "within 10 % of the point run",
            metric_end(u, "coverage_m2") / metric_end(p, "coverage_m2"),
            0.9,
            1.1,
        )
        .quote(CH6_DYNAMICS)
        .against("sim1.1-deployment")
        .deviation(UNICYCLE_RUBBLE, 0.538, 0.795),
        Check::new(
            "per-robot neighbour distance over 80–90 s, unicycle over point",
            "within 10 % of the point run",
            nd(u) / nd(p),
            0.9,
            1.1,
        )
        .quote(CH6_DYNAMICS)
        .against("sim1.1-deployment"),
        Check::new(
            "radio components at the end, unicycle",
            "one network",
            metric_end(u, "components"),
            1.0,
            1.0,
        )
        .quote(CH6_DYNAMICS),
        Check::new(
            "coverage gain t90, unicycle over point",
            "at most twice the point run's",
            t90(u) / t90(p),
            0.0,
            2.0,
        )
        .quote(CH6_DYNAMICS)
        .against("sim1.1-deployment"),
    ])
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
    const SPEED: &str = "§4.4.6: “Figure 22 shows the increase in the average velocity of robots when the R is changed from 0.5 to 2 and to 8.”";
    const LONGER: &str = "§4.4.6: “It can be seen that when R is smaller, spreading of robots takes longer with a lower average speed.”";
    Ok(vec![
        Check::new("peak mean speed, R = 2 over R = 0.5", "higher", peak(b) / peak(a), 1.05, 100.0)
            .quote(SPEED)
            .against("fig22-gas-R0.5"),
        Check::new("peak mean speed, R = 8 over R = 2", "higher", peak(c) / peak(b), 1.05, 100.0)
            .quote(SPEED)
            .against("fig22-gas-R2")
        .deviation("with a_max = 2 m/s² (Fig. 15's; the thesis gives none for Fig. 22) the acceleration limit, not R, sets the spreading rate once R ≥ 2: R = 8 spreads no faster than R = 2 (with a_max = 10 it did, but no a_max of the thesis says 10)", 0.87, 1.11),
        Check::new(
            "t90 of the coverage gain, R = 0.5 over R = 2",
            "longer",
            t90(a) / t90(b),
            1.05,
            100.0,
        )
        .quote(LONGER)
        .against("fig22-gas-R2"),
        Check::new(
            "t90 of the coverage gain, R = 2 over R = 8",
            "longer",
            t90(b) / t90(c),
            1.05,
            100.0,
        )
        .quote(LONGER)
        .against("fig22-gas-R8")
        .deviation("with a_max = 2 m/s² (Fig. 15's; the thesis gives none for Fig. 22) the acceleration limit, not R, sets the spreading rate once R ≥ 2: R = 8 spreads no faster than R = 2 (with a_max = 10 it did, but no a_max of the thesis says 10)", 0.9, 1.1),
        Check::new(
            "final coverage, largest over smallest of the three",
            "almost the same",
            cmax / cmin,
            1.0,
            1.10,
        )
        .quote("§4.4.6: “It is apparent in this figure that almost the same eventual coverage is attained with varying latencies.”"),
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
    let all = |r| metric_mean(r, "mean_speed", 5.0, f64::INFINITY);
    Ok(vec![
        Check::new(
            "boundary-layer speed / interior speed (t ≥ 5 s while moving; boundary: within 1 m of a wall or the obstacle)",
            "almost stationary",
            b / i,
            0.0,
            0.2,
        )
        .quote("§4.4.2: “A velocity plot of a viscous flow simulation in Figure 18 shows that the robots around the circular obstacle in the middle of the corridor are almost stationary as well as those along the horizontal walls.”")
        .deviation("at our μ = 0.1 with flow `both` (the thesis gives neither for Fig. 18) the robots within 1 m of a surface move at 0.37–0.54 of the interior's speed: slowed, not stationary", 0.322, 0.59),
        Check::new(
            "that ratio, viscous over inviscid",
            "viscosity makes the layer",
            (b / i) / (gb / gi),
            0.0,
            0.95,
        )
        .quote("§4.4.2: “The effect of viscosity on the flow can be observed most clearly along the boundaries of the environment because the velocities of robots adjacent to surfaces are almost zero …”")
        .against("fig20-compressible-corridor"),
        Check::new(
            "interior speed, viscous over inviscid (t ≥ 5 s while moving)",
            "as if no friction",
            i / gi,
            0.9,
            1.1,
        )
        .quote("§4.4.2: “Another aspect of viscosity is that it slows down the average movement although the robots interior to the boundaries move as if no friction is effective.”")
        .against("fig20-compressible-corridor")
        .deviation("flow `both` puts the viscous stress between robots as well as at the walls, so the interior is slowed too (to 0.49–0.61 of the inviscid interior's speed); the thesis does not say which flow mode Fig. 18 ran", 0.429, 0.664),
        Check::new(
            "mean speed of all robots, viscous over inviscid (t ≥ 5 s)",
            "slows down the average movement",
            all(visc) / all(gas),
            0.0,
            0.95,
        )
        .quote("§4.4.2: “Another aspect of viscosity is that it slows down the average movement …”")
        .against("fig20-compressible-corridor"),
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
    const NOT_COVERED: &str = "§4.4.4: “The area behind the circular object is not covered in the incompressible case instead the two branches result in a faster flow.”";
    Ok(vec![
        Check::new(
            "gas: fraction of the wake box x 13.2–17, y 3–5 inside a robot's R_s disc (t 10–15 s)",
            "rejoins behind the obstacle",
            fill(gas),
            0.5,
            1.0,
        )
        .quote("§4.4.4: “On the other hand, after the flow separates into two, the compressible robots spread out and rejoin behind the obstacle.”"),
        Check::new("liquid: the same fraction", "not covered", fill(liq), 0.0, 0.2)
            .quote(NOT_COVERED),
        Check::new(
            "branch speed v_x beside the obstacle (t ≥ 5 s), liquid over gas",
            "faster",
            mean_vx(liq, 5.0, in_branch) / mean_vx(gas, 5.0, in_branch),
            1.05,
            100.0,
        )
        .quote(NOT_COVERED)
        .against("fig20-compressible-corridor"),
        Check::new(
            "non-directional share 1 − Σv_x/Σ|v| (t ≥ 5 s), liquid over gas",
            "more directional",
            (1.0 - directionality(liq, 5.0)) / (1.0 - directionality(gas, 5.0)),
            0.0,
            0.95,
        )
        .quote("§4.4.4: “Note also that the flow in incompressible case is more directional.”")
        .against("fig20-compressible-corridor"),
    ])
}

const FIG21_ROUTE: [[f64; 2]; 5] = [
    [10.0, 5.0],
    [16.0, 15.0],
    [27.0, 10.0],
    [35.3, 9.6],
    [48.0, 17.0],
];

/// Mean distance to the waypoint track from t = 10 s.
fn track_distance(r: &crate::Run) -> f64 {
    mean(frames(r, 10.0, f64::INFINITY).flat_map(|f| {
        f.robots
            .iter()
            .map(|p| polyline_distance(p.p, &FIG21_ROUTE))
    }))
}

fn fig21(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let liq = run(runs, "fig21-dispatch-waypoints")?;
    let gas = run(runs, "fig21-dispatch-waypoints-gas")?;
    Ok(vec![
        Check::new(
            "fraction of robots that came within R_c = 3.2 m of the last waypoint",
            "dispatched through the 5 waypoints",
            fraction_visited(liq, [48.0, 17.0], 3.2),
            0.9,
            1.0,
        )
        .quote("§4.4.5: “Figure 21 shows an autonomous dispatching scenario, where robots are given 5 waypoints (coordinates of terrestrial points) in the terrain to navigate through.”"),
        Check::new(
            "mean distance to the waypoint track from t = 10 s, liquid over gas",
            "a thinner track than a gas",
            track_distance(liq) / track_distance(gas),
            0.0,
            0.95,
        )
        .quote("§4.4.5: “Moreover, modeling the robots as a liquid rather than a gas is particularly beneficial in keeping the robots on a thin track.”")
        .against("fig21-dispatch-waypoints-gas"),
    ])
}

const FIG24: &str = "§4.4.7: “… group leaders in the system may need to be equipped with more powerful wireless communication devices that have larger communication ranges to allow their connectivity to all group members as illustrated in Figure 24.”";

fn fig24(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let lead = run(runs, "fig24-leader")?;
    let ctrl = run(runs, "fig24-no-leader")?;
    Ok(vec![
        // On the radio (heard.csv: the members the world delivered robot 0's broadcast
        // to), not the geometry: the leader's range is the one the world relays with,
        // the CCL's set for robot 0, so a scenario without it fails here.
        Check::new(
            "smallest fraction of the members that heard robot 0 on the radio, t ≥ 1 s",
            "linked to all group members",
            min_fraction_heard(lead, 0, 1.0, f64::INFINITY),
            1.0,
            1.0,
        )
        .quote(FIG24),
        Check::new(
            "control, robot 0 with the members' R_c = 2 m: fraction of the members that heard it, t 19–20 s",
            "a member's range does not reach all",
            min_fraction_heard(ctrl, 0, 19.0, f64::INFINITY),
            0.0,
            0.95,
        )
        .quote(FIG24)
        .against("fig24-no-leader"),
    ])
}

/// B.1.5's neighbour counts with our jitter; the exact start's rows reproduce them.
const B15_JITTER: &str = "reproduced exactly from the thesis's block (the exact-start rows): with the start points moved by at most 5 cm (our jitter, not the thesis's) the 16 nodes settle with 1.9–3.1 (D = 20) and 6.9–8.3 (D = 10) neighbours; the counts belong to the one start, the coverage holds for all";

fn b15(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let a = run(runs, "b1.5-circular-D20")?;
    let b = run(runs, "b1.5-circular-D10")?;
    let a0 = run(runs, "b1.5-circular-D20-exact")?;
    let b0 = run(runs, "b1.5-circular-D10-exact")?;
    const A: &str = "App. B.1.5: “In Figure B.1.5 (a), the coverage attained is around 200 square units with each node having an average of 3.75 neighbors in its communication range.”";
    const B: &str = "App. B.1.5: “In Figure B.1.5 (b), on the other hand, maximum coverage is 175 square units with each node having an average of 10.25 neighbors in its communication range.”";
    Ok(vec![
        Check::new(
            "D = 20: coverage at the end [m²]",
            "~200",
            metric_end(a, "coverage_m2"),
            180.0,
            220.0,
        )
        .quote(A),
        Check::new(
            "D = 20: mean neighbours at the end",
            "3.75",
            metric_end(a, "mean_neighbors"),
            3.4,
            4.1,
        )
        .quote(A)
        .deviation(B15_JITTER, 1.56, 3.44),
        Check::new(
            "D = 10: largest coverage [m²]",
            "175",
            metric_max(b, "coverage_m2", 0.0, f64::INFINITY).0,
            157.0,
            193.0,
        )
        .quote(B),
        Check::new(
            "D = 10: mean neighbours at the end",
            "10.25",
            metric_end(b, "mean_neighbors"),
            9.5,
            11.0,
        )
        .quote(B)
        .deviation(B15_JITTER, 6.14, 8.99),
        Check::new(
            "D = 20 from the thesis's block exactly: mean neighbours at the end",
            "3.75",
            metric_end(a0, "mean_neighbors"),
            3.4,
            4.1,
        )
        .quote(A),
        Check::new(
            "D = 10 from the thesis's block exactly: mean neighbours at the end",
            "10.25",
            metric_end(b0, "mean_neighbors"),
            9.5,
            11.0,
        )
        .quote(B),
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
        )
        .quote("App. B.3.5 (Fig. B.3.7–B.3.9): “… plot in Figure B.3.7 typically shows that the coverage per robot is less when viscosity is nonzero.”")
        .against("b3.7-corridor-inviscid"),
        Check::new(
            "mean speed, viscous over inviscid (time mean)",
            "reduced, not stopped",
            speed(v) / speed(i),
            0.25,
            0.95,
        )
        .quote("App. B.3.5 (Fig. B.3.7–B.3.9): “Therefore, it can be concluded that increased viscosity results in slower deployment, whereas it increases the average density of the robots.”")
        .against("b3.7-corridor-inviscid"),
        Check::new(
            "mean density, viscous over inviscid (time mean)",
            "increased",
            density(v) / density(i),
            1.05,
            100.0,
        )
        .quote("App. B.3.5 (Fig. B.3.7–B.3.9): “However, reduction in coverage per robot can better be explained with the increased average robot density when viscosity is nonzero as shown in Figure B.3.9.”")
        .against("b3.7-corridor-inviscid"),
    ])
}

/// Nodes inside the room at the last frame (escaped ones are not the network's).
fn in_room_end(r: &crate::Run) -> anyhow::Result<f64> {
    Ok(count_in(last_frame(r)?, ROOM) as f64)
}

/// Mean over t0 ≤ t ≤ t1 of in-room nodes per m² of coverage (λ of Fig. 32/38).
fn node_density(r: &crate::Run, t0: f64, t1: f64) -> anyhow::Result<f64> {
    let cov = r.series("coverage_m2")?;
    Ok(mean(frames(r, t0, t1).filter_map(|f| {
        let c = cov.iter().find(|(t, _)| (t - f.t).abs() < 1e-6)?.1;
        (c > 0.0).then(|| count_in(f, ROOM) as f64 / c)
    })))
}

const SIM11_SPEED: &str = "§5.2.2: “Figure 31 shows that the average velocity of robots slowly decreases down to around 0.24 m/s as the network fills up the internal space of the terrain.”";
const SIM11_COUNT: &str =
    "§5.2.2: “The final value of the robot number is 87 and coverage is 128 m².”";

/// The Sim 1.1 row the injection period was calibrated on (docs/experiments.md, "Calibrated
/// parameters"): evidence of nothing, and shown as the target.
const SIM11_TARGET: &str = "the calibration's target (injection period 0.4 s, chosen on this row: [[calibration]] in sim1.1-deployment.toml): 70–95 nodes, in the band on four seeds of five";

fn sim11(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "sim1.1-deployment")?;
    let end = last_frame(r)?;
    let nd = metric_mean(r, "mean_neighbor_distance", 80.0, 90.0);
    let nd_std = metric_mean(r, "neighbor_distance_std", 80.0, 90.0);
    let inside = within_box(end, ROOM);
    let right = count_in(end, [8.0, 0.0, 16.0, 12.0]) as f64 / inside.robots.len().max(1) as f64;
    let c_end = metric_end(r, "coverage_m2");
    let t_sat = first_reaching(r, "coverage_m2", 0.0, 0.9 * c_end);
    let rho_peak = metric_max(r, "mean_density", 0.0, f64::INFINITY).0;
    Ok(vec![
        Check::new("nodes in the room at the end", "87", in_room_end(r)?, 74.0, 100.0)
            .quote(SIM11_COUNT)
        .deviation(SIM11_TARGET, 61.0, 104.0),
        Check::new("coverage at the end [m²]", "128", c_end, 115.2, 140.8).quote(SIM11_COUNT)
        .deviation("held out of the calibration on the node count: 113–126 m², in the thesis's band on four seeds of five", 101.0, 139.0),
        Check::new(
            "node density λ, in-room nodes / coverage over t 80–90 s [1/m²]",
            "0.68",
            node_density(r, 80.0, 90.0)?,
            0.612,
            0.748,
        )
        .quote("§5.2.2: “It turns out from Figure 32 that after the network covers the whole area, node density stabilizes at 0.68 nodes/m².”")
        .deviation("held out of the calibration on the node count: 0.62–0.76 nodes/m², in the band on four seeds of five", 0.546, 0.83),
        Check::new(
            "mean speed over t 85–90 s [m/s]",
            "around 0.24",
            metric_mean(r, "mean_speed", 85.0, 90.0),
            0.18,
            0.30,
        )
        .quote(SIM11_SPEED)
        .deviation("held out of the calibration on the node count: 0.14–0.18 m/s on every seed, below the thesis's 0.24: with injection running until the entrance closes at 60 s the room is full and slow at 85–90 s", 0.128, 0.191),
        Check::new(
            "mean robot density (33) over t 85–90 s / its peak",
            "goes to zero",
            metric_mean(r, "mean_density", 85.0, 90.0) / rho_peak,
            0.0,
            0.1,
        )
        .quote("§5.2.2: “Hence, “Average of robot densities” in Figure 32 is a plot of robot densities calculated in (33) and averaged among robots. It is seen that this value goes to zero.”")
        .deviation("held out of the calibration on the node count: 0.09–0.36 of its peak, near zero on one seed of five: nodes keep pressing in from the entrance until it closes at 60 s", 0.02, 0.426),
        Check::new(
            "per-robot mean distance to the neighbours within R_c, over t 80–90 s [m]",
            "1.8",
            nd,
            1.62,
            1.98,
        )
        .quote("§5.2.2: “… the average inter-nodal distance among neighboring robots (in terms of communication) reaches to 1.8m while R_d is 1.6m.”"),
        Check::new(
            "its spread across robots (std / mean) over t 80–90 s",
            "about 8 %",
            nd_std / nd,
            0.06,
            0.10,
        )
        .quote("§5.2.2: “The standard deviation around this mean spacing is about 8%, which shows that the network is quite uniformly distributed.”"),
        Check::new(
            "first time coverage reaches 90 % of its final value [s]",
            "saturating around 40 s",
            t_sat,
            30.0,
            50.0,
        )
        .quote("§5.2.2: “The resulting coverage graph shows that the area covered by the network starts saturating at around t = 40s.”")
        .deviation("held out of the calibration on the node count: coverage saturates at 46–60 s with injection running until 60 s, 30–50 s on two seeds of five", 41.0, 65.5),
        Check::new(
            "share of the in-room nodes in the room's right half (x > 8 m) at the end",
            "covers the whole area",
            right,
            0.3,
            0.7,
        )
        .quote("§5.2.2: “It turns out from Figure 32 that after the network covers the whole area, node density stabilizes at 0.68 nodes/m².”")
        .deviation("held out of the calibration on the node count: 0.24–0.33 of the nodes are beyond x = 8 m at the end, 0.30 or more on two seeds of five (every seed while injection ran on every tick): the slower inflow fills the room from the entrance side", 0.211, 0.355),
        Check::new(
            "median nearest-neighbour distance of the in-room nodes at the end / 2 R_s",
            "circles almost tangent",
            median(nearest_distances(&inside)) / 1.6,
            0.9,
            1.1,
        )
        .quote("§5.2.2: “In uniformly covered areas, the coverage circles of nodes almost tangentially intersect each other.” (Fig. 35)")
        .deviation("held out of the calibration on the node count: 0.81–0.99, in the band on three seeds of five", 0.71, 1.09),
        Check::new(
            "nodes that left the room before the entrance closed at 60 s",
            "transient drops at 23, 36, 50 s",
            escaped(r, ROOM, 0.0, 60.0).len() as f64,
            1.0,
            13.0,
        )
        .quote("§5.2.2: “Transient drops in node number at around t = 23s, 36s, and 50s are due to those nodes that escape from the environment during the initial stages of their deployment.”"),
    ])
}

/// The upper-left corner of the room, for Sim 1.2's "better covered".
const UPPER_LEFT: [f64; 4] = [0.0, 8.0, 5.0, 12.0];

fn sim12(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let a = run(runs, "sim1.1-deployment")?;
    let b = run(runs, "sim1.2-deployment-rd1.4")?;
    const COUNT: &str = "§5.2.3: “In qualitative terms, Figure 37 tells that the final value of robot number is 134 while coverage is 158 m².”";
    const MORE: &str = "§5.2.3: “Therefore, when compared with the previous case, coverage increases from $128 m^2$ to $158 m^2$ in expense of deploying 137 sensor nodes.”";
    let t_end = last_frame(b)?.t;
    let corner = |r| box_fill(r, UPPER_LEFT, 0.8, t_end - 10.0, t_end, 1.0);
    Ok(vec![
        Check::new("nodes in the room at the end", "134", in_room_end(b)?, 114.0, 154.0)
            .quote(COUNT)
            .deviation("held out of Sim 1.1's calibration (its injection period, 0.4 s): 86–117 nodes against the thesis's 134, in the band on one seed of five", 75.0, 128.0),
        Check::new("coverage at the end [m²]", "158", metric_end(b, "coverage_m2"), 142.2, 173.8)
            .quote(COUNT)
        .deviation("held out of Sim 1.1's calibration: 117–149 m², in the band on one seed of five", 104.0, 162.0),
        Check::new(
            "node density λ over t 80–90 s [1/m²]",
            "0.85",
            node_density(b, 80.0, 90.0)?,
            0.765,
            0.935,
        )
        .quote("§5.2.3: “This means that there are 0.85 nodes per m^2 as can also be seen from Figure 38.”")
        .deviation("held out of Sim 1.1's calibration: 0.72–0.81 nodes/m², in the band on three seeds of five", 0.646, 0.882),
        Check::new(
            "in-room nodes, R_d = 1.4 over R_d = 1.6",
            "more",
            in_room_end(b)? / in_room_end(a)?,
            1.05,
            100.0,
        )
        .quote(MORE)
        .against("sim1.1-deployment")
        .deviation("held out of Sim 1.1's calibration: 1.02–1.53, more by 5 % on four seeds of five", 0.89, 1.66),
        Check::new(
            "coverage, R_d = 1.4 over R_d = 1.6",
            "more",
            metric_end(b, "coverage_m2") / metric_end(a, "coverage_m2"),
            1.05,
            100.0,
        )
        .quote(MORE)
        .against("sim1.1-deployment")
        .deviation("held out of Sim 1.1's calibration: 0.93–1.31, more by 5 % on two seeds of five", 0.81, 1.42),
        Check::new(
            "covered share of the upper-left corner x < 5, y > 8 (last 10 s), R_d = 1.4 over 1.6",
            "better covered",
            corner(b) / corner(a),
            1.05,
            100.0,
        )
        .quote("§5.2.3: “Also, some of the areas, e.g. the upper left corner, which could not be covered previously, are now better covered.”")
        .against("sim1.1-deployment"),
    ])
}

/// The island of Sim 1.3 (levelled at 60 s).
const ISLAND: [f64; 4] = [6.8, 4.8, 9.2, 7.2];

fn sim13(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "sim1.3-destroyed-obstacle")?;
    let ctrl = run(runs, "sim1.1-deployment")?;
    let end = last_frame(r)?.t;
    let gap = |t0: f64, t1: f64| box_fill(r, ISLAND, 0.8, t0, t1, 0.5);
    let on_island = |t: f64| {
        r.frame_at(t)
            .map_or(f64::NAN, |f| count_in(f, ISLAND) as f64)
    };
    const RECOVERS: &str = "§5.2.4: “Eventually, the system compensates for the failure of nodes and recovers the whole environment as can be seen from Figure 40 and Figure 41.”";
    Ok(vec![
        Check::new(
            "covered share of the levelled island, t 60.5 s",
            "a large uncovered area",
            gap(60.5, 60.5),
            0.0,
            0.2,
        )
        .quote("§5.2.4: “When the middle obstacle is destroyed with 3 surrounding nodes at $t = 60$, a large uncovered area emerges.”")
        .deviation("held out of Sim 1.1's calibration: on two of five seeds the nodes around the island still cover more than a fifth of it (up to 0.32) after its 3 nearest are destroyed", 0.041, 0.375),
        Check::new(
            "nodes on the island at 65 s minus at 60.5 s",
            "flows into the gap",
            on_island(65.0) - on_island(60.5),
            1.0,
            100.0,
        )
        .quote("§5.2.4: “Since this spare area is a region of low pressure for the surrounding nodes, the network adapts to this dynamical event and starts flowing into this gap.”"),
        Check::new(
            "covered share of the levelled island over the last 10 s",
            "recovered",
            gap(end - 10.0, end),
            0.7,
            1.0,
        )
        .quote(RECOVERS),
        // The share above counts discs over the box, and with the heap still there the
        // nodes around it cover 0.46–0.68 of it: the recovery is measured against the run
        // whose heap stays (Sim 1.1), so a heap that is never removed fails.
        Check::new(
            "covered share of the levelled island over the last 10 s, with the event over without (Sim 1.1, the heap stays)",
            "the gap is refilled",
            gap(end - 10.0, end)
                / box_fill(ctrl, ISLAND, 0.8, end - 10.0, end, 0.5),
            1.05,
            100.0,
        )
        .quote(RECOVERS)
        .against("sim1.1-deployment"),
        Check::new(
            "coverage at the end, with the event over without (Sim 1.1)",
            "recovers the whole environment",
            metric_end(r, "coverage_m2") / metric_end(ctrl, "coverage_m2"),
            0.95,
            1.10,
        )
        .quote(RECOVERS)
        .against("sim1.1-deployment")
        .deviation("held out of Sim 1.1's calibration: with the room less full the levelled island adds coverage the run without the event lacks, 1.02–1.12, above 1.10 on one seed of five", 0.91, 1.23),
    ])
}

const GOAL: [f64; 2] = [49.0, 17.0];

fn sim21(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "sim2.1-navigation")?;
    let at20 = first_crossing_y(r, 20.0);
    let above = at20.iter().filter(|y| **y > 9.3).count() as f64 / at20.len().max(1) as f64;
    let at35 = first_crossing_y(r, 35.0);
    let pass =
        at35.iter().filter(|y| (7.5..12.5).contains(*y)).count() as f64 / at35.len().max(1) as f64;
    // Arrival, per robot: the first time it came within R_c = 3.2 m of the goal, or the
    // time it left the world through the exit (its last row in poses.csv: the scenario
    // destroys none, so every robot missing from the last frame left by the exit, and
    // events.csv's `exit` rows must name as many).
    let last = last_frame(r)?;
    let mut entered = std::collections::BTreeMap::new();
    let mut seen_last = std::collections::BTreeMap::new();
    let mut reached = std::collections::BTreeMap::new();
    for f in &r.frames {
        for p in &f.robots {
            entered.entry(p.id).or_insert(f.t);
            seen_last.insert(p.id, f.t);
            if (p.p[0] - GOAL[0]).hypot(p.p[1] - GOAL[1]) <= 3.2 {
                reached.entry(p.id).or_insert(f.t);
            }
        }
    }
    let left: Vec<(u32, f64)> = seen_last
        .iter()
        .filter(|(id, _)| last.robots.iter().all(|p| p.id != **id))
        .map(|(id, t)| (*id, *t))
        .collect();
    let exits: usize = r.events.iter().filter(|e| e.1 == "exit").map(|e| e.2).sum();
    if left.len() != exits {
        anyhow::bail!(
            "{} robots left the world, events.csv names {exits} through the exit",
            left.len()
        );
    }
    for (id, t) in left {
        let a = reached.entry(id).or_insert(t);
        *a = a.min(t);
    }
    // The fraction of the robots that had entered by t that had arrived by t (NaN for a
    // run that never reached t).
    let arrived_by = |t: f64| {
        if !r.reached(t) {
            return f64::NAN;
        }
        let n = entered.values().filter(|e| **e <= t).count();
        let a = reached.values().filter(|a| **a <= t).count();
        if n == 0 {
            f64::NAN
        } else {
            a as f64 / n as f64
        }
    };
    const SPLIT: &str = "§5.3.1: “It can be seen that the robots separate into two when they come across with the first hill and then rejoin to pass through a narrow passage between two other hills.”";
    const EXIT: &str = "§5.3.1: “There are totally 50 robots that enter the environment from the lower left edge and navigate thorough obstacles to the exit at the upper right edge.”";
    const HELD: &str = "by the end (62 s), 8–11 of the 50 robots never arrive: 4–6 held in a pocket north of the second hill (x 28–32, y 15–19.3), the wedge between our terrain's hill (centre (34, 15.5), r 3.6 m) and the top wall, under 1 m wide, into which the route force slides robots that meet the hill north of its west point (with the wedge flattened to a 2.5 m gap, 8–11 robots pass north of the hill by 40 s and 2–3 stay in it, and by 62 s 0.82–0.92 reach the goal), and 3–5 that lost every neighbour, stand still by (48) (nobody heard, F = 0)";
    Ok(vec![
        Check::new(
            "share of the robots passing x = 20 above the first hill (y > 9.3)",
            "separate into two",
            above,
            0.2,
            0.8,
        )
        .quote(SPLIT),
        Check::new(
            "share of the robots passing x = 35 through the pass (7.5 < y < 12.5)",
            "rejoin through the passage",
            pass,
            0.8,
            1.0,
        )
        .quote(SPLIT),
        Check::new(
            "robots passing x = 35 by the end (of the 50)",
            "all navigate past the hills",
            at35.len() as f64,
            45.0,
            50.0,
        )
        .quote(EXIT)
        .deviation(HELD, 35.8, 47.2),
        Check::new(
            "fraction of the robots that reached the goal (within R_c = 3.2 m of (49, 17), or left through the exit) by t = 40 s, Table 6's simulation time",
            "reach the exit",
            arrived_by(40.0),
            0.9,
            1.0,
        )
        .quote(EXIT)
        .deviation("our Listing 2 injects the last of the 50 at 26.4–27.1 s, and a robot needs at least 16.8 s from the entry to the goal (50.5 m at V_max = 3 m/s), so at 40 s the last ones cannot have arrived; the thesis's 50 reached the exit within Table 6's 40 s, so its injection was faster than ours", 0.519, 0.681),
        Check::new(
            "fraction of the robots that reached the goal (within R_c = 3.2 m of (49, 17), or left through the exit) by the end, t = 62 s (the last injection plus the longest travel)",
            "reach the exit",
            arrived_by(f64::INFINITY),
            0.9,
            1.0,
        )
        .quote(EXIT)
        .deviation(HELD, 0.698, 0.922),
    ])
}

const SIM22_PATH: [[f64; 2]; 4] = [[1.0, 1.5], [16.0, 16.0], [39.0, 7.0], [49.0, 17.0]];

fn track_at(r: &crate::Run, t: f64) -> anyhow::Result<f64> {
    let f = r.frame_at(t).ok_or_else(|| anyhow::anyhow!("no poses"))?;
    Ok(median(
        f.robots
            .iter()
            .map(|p| polyline_distance(p.p, &SIM22_PATH))
            .collect(),
    ))
}

fn sim22(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "sim2.2-path-following")?;
    let ctrl = run(runs, "sim2.2-path-following-R1")?;
    const THIN: &str = "§5.3.2: “Using a low R value, the robots do not repel each other considerably and they can be concentrated over a track and directed along the route under a suitable body force.”";
    Ok(vec![
        Check::new(
            "median distance to the track (entry, 3 waypoints) at t = 20 s [m]",
            "a sequence along the trajectory: within R_d = 1.6 m",
            track_at(r, 20.0)?,
            0.0,
            1.6,
        )
        .quote("§5.3.2: “In contrast to the previous simulation, the robots do not disperse over the environment and can maintain a sequence along a trajectory that connects the waypoints.”"),
        Check::new(
            "that distance, R = 0.5 over Sim 2.1's R = 1",
            "concentrated by the low R",
            track_at(r, 20.0)? / track_at(ctrl, 20.0)?,
            0.0,
            0.95,
        )
        .quote(THIN)
        .against("sim2.2-path-following-R1")
        .deviation("on one seed of five the R = 0.5 swarm is no tighter than with R = 1 at t = 20 s (ratio 1.07)", 0.55, 1.18),
        Check::new(
            "lowest mean speed over t 5–25 s / its median there",
            "speed preserved past obstacles",
            metric_min(r, "mean_speed", 5.0, 25.0)
                / median(
                    r.series("mean_speed")?
                        .into_iter()
                        .filter(|(t, _)| (5.0..=25.0).contains(t))
                        .map(|(_, v)| v)
                        .collect(),
                ),
            0.8,
            1.0,
        )
        .quote("§5.3.2: “It can be noted that the robots preserve their speed even if they encounter obstacles.”")
        .deviation("the mean speed dips below 0.8 of its median on one seed of five, while the swarm passes the first hill", 0.689, 0.966),
    ])
}

const B26_SAME: &str = "App. B.2.5: “It is seen from Figure B.2.7 that the same coverage can be provided in presence of localization error but with deploying more sensors than the noiseless case.”";

fn b26(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let n = run(runs, "b2.6-noise")?;
    let q = run(runs, "b2.7-no-noise")?;
    let cov = |r| metric_mean(r, "coverage_m2", 150.0, 200.0);
    Ok(vec![
        Check::new(
            "mean coverage over t 150–200, noise over no noise",
            "the same",
            cov(n) / cov(q),
            0.93,
            1.07,
        )
        .quote(B26_SAME)
        .against("b2.7-no-noise"),
        Check::new(
            "in-room nodes at the end, noise over no noise",
            "more sensors",
            in_room_end(n)? / in_room_end(q)?,
            1.05,
            100.0,
        )
        .quote(B26_SAME)
        .against("b2.7-no-noise")
        .deviation("our noise perturbs each measured relative position independently per tick and the network holds as many nodes as without; the thesis does not say how its noise enters the model", 0.8, 1.14),
    ])
}

const B28_SLOWS: &str = "App. B.2.5: “In Figure B.2.8, variations of average node velocity and density (with 0.01 noise variance) are plotted. As the density increases, velocities of nodes drop and the network flow slows down due to increased nodal interactions and damping viscosity.”";
const B28_FADE: &str = "App. B.2.5: “Note the transient fluctuations in both plots with magnitudes that clearly decrease after approximately $t=100$.”";

fn b28(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let n = run(runs, "b2.8-noise-0.01")?;
    let fade =
        |col| fluctuation(n, col, 100.0, 200.0, 10.0) / fluctuation(n, col, 20.0, 100.0, 10.0);
    Ok(vec![
        Check::new(
            "correlation of mean speed with mean density over t 20–200",
            "velocities drop as the density increases",
            correlation(n, "mean_speed", "mean_density", 20.0, 200.0),
            -1.0,
            -0.5,
        )
        .quote(B28_SLOWS)
        .deviation("mean speed and density are not anti-correlated at variance 0.01 either (r from −0.25 to 0.17 over the seeds): the mean of (33) over the nodes has no trend as the network grows (the deployment rule holds the local density), while the speed falls with the node count (the hypothesis row below)", -0.353, 0.276),
        Check::new(
            "hypothesis: correlation of mean speed with the number of nodes over t 20–200",
            "(ours) the flow slows as the network grows",
            correlation(n, "mean_speed", "robots", 20.0, 200.0),
            -1.0,
            -0.5,
        )
        .quote(B28_SLOWS),
        Check::new(
            "mean speed over t 150–200 over t 20–70",
            "the network flow slows down",
            metric_mean(n, "mean_speed", 150.0, 200.0) / metric_mean(n, "mean_speed", 20.0, 70.0),
            0.0,
            0.95,
        )
        .quote(B28_SLOWS),
        Check::new(
            "fluctuation of the mean speed (std about its 10 s mean), t 100–200 over t 20–100",
            "clearly decrease after about t = 100",
            fade("mean_speed"),
            0.0,
            0.95,
        )
        .quote(B28_FADE),
        Check::new(
            "fluctuation of the mean density, the same ratio",
            "clearly decrease after about t = 100",
            fade("mean_density"),
            0.0,
            0.95,
        )
        .quote(B28_FADE)
        .deviation("on one seed of five the density fluctuates as much after t = 100 as before (ratio 0.95)", 0.11, 1.13),
    ])
}

/// How far the network moved as a whole against how far it spread: the distance from the
/// first frame's centroid to the last frame's, over the last frame's rms distance of a
/// node from its own centroid. Near 0 for a spread in all directions, large for a flow
/// that goes somewhere.
fn drift_over_spread(r: &crate::Run) -> anyhow::Result<f64> {
    let (first, end) = (r.frames.first(), last_frame(r)?);
    let Some(first) = first else {
        return Ok(f64::NAN);
    };
    let (c0, c1) = (centroid(first), centroid(end));
    let rms = mean(
        end.robots
            .iter()
            .map(|p| (p.p[0] - c1[0]).powi(2) + (p.p[1] - c1[1]).powi(2)),
    )
    .sqrt();
    Ok((c1[0] - c0[0]).hypot(c1[1] - c0[1]) / rms)
}

fn b24(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "b2.4-continuous")?;
    let g = run(runs, "b2.3-gps-target")?;
    const GRADUAL: &str = "App. B.2.5: “Gradual increase of coverage area with increasing node number and conservatively preserved density is the evidence of the scalability of the adaptive deployment scheme.”";
    Ok(vec![
        Check::new(
            "nodes at t = 100 over the 9 at the start",
            "nodes are dynamically injected",
            metric_end(r, "robots") / 9.0,
            1.05,
            100.0,
        )
        .quote("App. B.2.5: “In this simulation, nodes are dynamically injected into the environment depending on the densities at the initial locations such that when any of them drops below 3 a new node is added to the environment at that location.”"),
        Check::new(
            "correlation of coverage with node number over t 0–100",
            "gradual increase of coverage with node number",
            correlation(r, "coverage_m2", "robots", 0.0, 100.0),
            0.5,
            1.0,
        )
        .quote(GRADUAL),
        Check::new(
            "mean density over t 80–100 over t 20–40",
            "conservatively preserved (read as about the same: ±25 %)",
            metric_mean(r, "mean_density", 80.0, 100.0) / metric_mean(r, "mean_density", 20.0, 40.0),
            0.75,
            1.25,
        )
        .quote(GRADUAL)
        .deviation("on one seed of five the density ends 26 % above its early value", 0.83, 1.37),
        Check::new(
            "drift of the network's centroid over its rms spread at the end, over the same for Fig. B.2.3's guided flow",
            "spread out in all directions, not to one region",
            drift_over_spread(r)? / drift_over_spread(g)?,
            0.0,
            0.95,
        )
        .quote("App. B.2.5: “Under no body force, nodes tend to spread out in all directions to maximize coverage. … While the requirement in Figure B.2.3 is to cover a particular target region of the landscape, in Figure B.2.4 homogeneous coverage of all parts of the area is aimed.”")
        .against("b2.3-gps-target"),
    ])
}

fn b110(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "b1.10-adaptive")?;
    Ok(vec![
        Check::new("nodes deployed at t = 400", "74", metric_at(r, "robots", 400.0), 62.9, 85.1)
            .quote("App. B.1.5: “At the final distribution shown by white nodes in Figure B.1.10, there are 74 nodes deployed within 400 time units.”"),
        // The calibration's target (λ = 4, [[calibration]] in b1.10-adaptive.toml): it holds
        // because λ was chosen on it, and the table says so; at λ = 3 it gave 40–57.
        Check::new(
            "correlation of coverage with node number over t 0–400",
            "the area covered increases with the number of nodes",
            correlation(r, "coverage_m2", "robots", 0.0, 400.0),
            0.5,
            1.0,
        )
        .quote("App. B.1.5: “Variations of local density, node number, and coverage area with respect to time are shown in Figure B.1.11 from which it is seen that the area covered by the network increases with increasing number of nodes.”"),
        Check::new(
            "mean density over t 300–400 over t 100–200",
            "returns to a nominal value (read as about the same: ±25 %)",
            metric_mean(r, "mean_density", 300.0, 400.0) / metric_mean(r, "mean_density", 100.0, 200.0),
            0.75,
            1.25,
        )
        .quote("App. B.1.5: “Note also that node density simultaneously responds to the stepwise changes in node number by local increases and then conservatively returns to a nominal lower value later on.”"),
    ])
}

fn b29(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "b2.9-collapse")?;
    let (dip, back) = dip_and_recovery(r, 100.0);
    let end = last_frame(r)?.t;
    const RECOVERS: &str = "App. B.2.5: “However, the network recovers from this situation within 10 time units and covers the new area that is created as a result of landscape change as shown in Figure B.2.11.”";
    Ok(vec![
        Check::new(
            "coverage 0.5 s after / at the collapse",
            "97.0 / 122.8 = 0.79",
            dip,
            0.74,
            0.84,
        )
        .quote("App. B.2.5: “Figure B.2.10 shows the destruction of these 14 nodes (out of 86) resulting in an immediate decrease in coverage by 21% (from 122.8 to 97.0 unit squares).”"),
        Check::new(
            "seconds until coverage is back at 98 % of before",
            "within 10 units",
            back,
            0.0,
            10.0,
        )
        .quote(RECOVERS)
        .deviation("recovers within 6–9.5 s on four seeds of five and in 11 s on the fifth", 4.7, 12.3),
        Check::new(
            "covered share of the collapsed region [7, 3, 12, 9] over the last 10 s",
            "covers the new area",
            box_fill(r, [7.0, 3.0, 12.0, 9.0], 1.0, end - 10.0, end, 1.0),
            0.7,
            1.0,
        )
        .quote(RECOVERS),
    ])
}

fn b17(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let f = run(runs, "b1.7-directed-f0.5")?;
    let z = run(runs, "b1.7-directed-f0")?;
    const DIRECTED: &str = "App. B.1.5: “This simulation shows that improved coverage and fast deployment may be achieved by biasing the deployment of the network towards a desired direction by using the body force terms available in the governing equations.”";
    const WALL: &str = "with our walls (a segment across the lower 9 of the corridor's 16 m at x = 12, the thesis gives no layout) the force f_x = 0.5 presses most nodes against the segment: the boundary condition (9) turns their velocity along it, and a force straight along x has no part that carries them round its end";
    let down = |r: &crate::Run| centroid_at(r, 50.0).map_or(f64::NAN, |c| c[0]);
    Ok(vec![
        Check::new(
            "mean x of the nodes at t = 50 (how far down the corridor), with f_x = 0.5 over without",
            "biased towards the desired direction, +x",
            down(f) / down(z),
            1.05,
            100.0,
        )
        .quote(DIRECTED)
        .against("b1.7-directed-f0"),
        Check::new(
            "coverage at t = 50, with f_x = 0.5 over without",
            "fast deployment",
            metric_at(f, "coverage_m2", 50.0) / metric_at(z, "coverage_m2", 50.0),
            1.05,
            100.0,
        )
        .quote(DIRECTED)
        .against("b1.7-directed-f0")
        .deviation(WALL, 0.76, 1.12),
        Check::new(
            "coverage with f_x = 0.5 at t = 50 over without it at t = 150",
            "improved coverage (Fig. B.1.7 (a) at 50 against (b) at 150)",
            metric_at(f, "coverage_m2", 50.0) / metric_at(z, "coverage_m2", 150.0),
            1.0,
            100.0,
        )
        .quote(DIRECTED)
        .against("b1.7-directed-f0")
        .deviation(WALL, 0.632, 0.963),
    ])
}

const CEASES: &str = "App. B.1.5: “After 150 time units, dispersion of nodes throughout the environment almost ceases.”";

fn b18(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let a = run(runs, "b1.8-bounded-rd3")?;
    let b = run(runs, "b1.8-bounded-rd6")?;
    let most = 24.0 * std::f64::consts::PI * 2.0 * 2.0;
    let peak = metric_max(a, "mean_speed", 0.0, f64::INFINITY).0;
    let d = run(runs, "b1.8-bounded-rd3-damped")?;
    let damped_rest = metric_mean(d, "mean_speed", 145.0, 150.0)
        / metric_max(d, "mean_speed", 0.0, f64::INFINITY).0;
    const SIMILAR: &str = "App. B.1.5: “When the two plots in Figure B.1.9 are compared, it can be seen that the variation of coverage with respect to time is similar, whereas transient fluctuations in coverage and density –due mostly to obstacles– are more significant for the lower value of the deployment radius.”";
    Ok(vec![
        Check::new(
            "R_d = 3: coverage at t = 150 over the most 24 discs of R_s = 2 can cover",
            "83 %",
            metric_end(a, "coverage_m2") / most,
            0.83 * 0.9,
            0.83 * 1.1,
        )
        .quote("App. B.1.5: “Large circles around the nodes indicate their sensing area at the final configuration in which the coverage provided is around 250 square units (83% of the maximum that can be obtained from 24 nodes with $R_s=2$) as shown in Figure B.1.9.”"),
        Check::new(
            "R_d = 3: mean speed over t 145–150 / its peak",
            "dispersion almost ceases",
            metric_mean(a, "mean_speed", 145.0, 150.0) / peak,
            0.0,
            0.05,
        )
        .quote(CEASES)
        .deviation("on no seed has the spread stopped at t = 150: the mean speed is still 0.10–0.49 of its peak; we have not found what keeps the nodes moving in our room", 0.004, 0.586),
        Check::new(
            "coverage at t = 150, R_d = 3 over R_d = 6",
            "similar",
            metric_end(a, "coverage_m2") / metric_end(b, "coverage_m2"),
            0.9,
            1.1,
        )
        .quote(SIMILAR)
        .against("b1.8-bounded-rd6")
        .deviation("on two seeds of five R_d = 3 ends with 11–12 % more coverage than R_d = 6", 0.8, 1.23),
        Check::new(
            "fluctuation of coverage (std about its 5-unit mean, t 15–150), R_d = 3 over R_d = 6",
            "more significant for the lower R_d",
            fluctuation(a, "coverage_m2", 15.0, 150.0, 5.0)
                / fluctuation(b, "coverage_m2", 15.0, 150.0, 5.0),
            1.05,
            100.0,
        )
        .quote(SIMILAR)
        .against("b1.8-bounded-rd6")
        .deviation("on one seed of five the R_d = 3 coverage fluctuates no more than at R_d = 6 (ratio 0.98)", 0.64, 2.64),
        Check::new(
            "fluctuation of the mean density, the same ratio",
            "more significant for the lower R_d",
            fluctuation(a, "mean_density", 15.0, 150.0, 5.0)
                / fluctuation(b, "mean_density", 15.0, 150.0, 5.0),
            1.05,
            100.0,
        )
        .quote(SIMILAR)
        .against("b1.8-bounded-rd6")
        .deviation("on one seed of five the R_d = 3 density fluctuates only 3 % more than at R_d = 6", 0.63, 2.98),
        // A hypothesis for the row above that does not hold: (10)'s damping factor is
        // about 1 at our spacing, so nothing takes the flow's energy out of the room.
        Check::new(
            "hypothesis: (10)'s damping factor F = C − (r̄/R_c)^D at R_d = 3 over t 145–150 (r̄: mean neighbour distance)",
            "(ours) F ≈ 1: the flow is not damped",
            1.0 - (metric_mean(a, "mean_neighbor_distance", 145.0, 150.0) / 6.0).powf(16.0),
            0.99,
            1.0,
        )
        .quote(CEASES),
        Check::new(
            "hypothesis: R_d = 3 with C = 0.98 (F ≈ 0.98): mean speed over t 145–150 / its peak, over the same with C = 1",
            "(ours) damped, the spread slows",
            damped_rest / (metric_mean(a, "mean_speed", 145.0, 150.0) / peak),
            0.0,
            0.95,
        )
        .quote(CEASES)
        .against("b1.8-bounded-rd3")
        .deviation("the hypothesis holds on four seeds of five (0.17–0.66); on the fifth, whose undamped run had nearly stopped (0.10 of its peak), the damped one keeps as much motion (1.07)", -0.054, 1.3),
        Check::new(
            "R_d = 3 with C = 0.98: mean speed over t 145–150 / its peak",
            "dispersion almost ceases",
            damped_rest,
            0.0,
            0.05,
        )
        .quote(CEASES)
        .deviation("damping 2 % of the velocity each tick slows the rest to 0.08–0.16 of the peak, a third of the undamped run's, and still not below 0.05: the weak damping of (10) is part of the cause, not all of it", 0.055, 0.186),
    ])
}

const B23_TARGET: [f64; 2] = [28.0, 7.0];

fn b23(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let r = run(runs, "b2.3-gps-target")?;
    let covered = {
        let last: Vec<&crate::run::Frame> = frames(r, 25.0, 30.0).collect();
        let n = last.len().max(1) as f64;
        last.iter()
            .filter(|f| {
                f.robots
                    .iter()
                    .any(|p| (p.p[0] - B23_TARGET[0]).hypot(p.p[1] - B23_TARGET[1]) <= 2.0)
            })
            .count() as f64
            / n
    };
    let to_target = |t| {
        centroid_at(r, t).map_or(f64::NAN, |c| {
            (c[0] - B23_TARGET[0]).hypot(c[1] - B23_TARGET[1])
        })
    };
    const COVERED: &str = "App. B.2.5: “… simulation demonstrates that high hills in the terrain that are seen as obstacles are avoided and a target location is covered effectively by a guided flow.”";
    Ok(vec![
        Check::new(
            "distance from the nodes' centroid to the target, t = 30 over t = 0",
            "guided towards the target",
            to_target(30.0) / to_target(0.0),
            0.0,
            0.95,
        )
        .quote(COVERED),
        Check::new(
            "share of t 25–30 in which the target lies within R_s = 2 of a node",
            "the target location is covered",
            covered,
            0.9,
            1.0,
        )
        .quote(COVERED)
        .deviation("held out of the calibration of f_M: on one seed of five the target is covered in 0.41 of t 25–30 (the flow goes round the first hill's north side and arrives late), on the others in 0.9 or more", 0.25, 1.15),
        Check::new(
            "share of the 9 nodes within 2 R_c = 8 of the target at t = 30",
            "covered effectively by a guided flow",
            r.frame_at(30.0)
                .map_or(f64::NAN, |f| fraction_within(f, B23_TARGET, 8.0)),
            8.0 / 9.0,
            1.0,
        )
        .quote(COVERED)
        .deviation("the calibration's target (f_M = 6 from 1–6, [[calibration]] in b2.3-gps-target.toml; the thesis gives no force law): 6–8 of the 9 nodes within 8 of the target at t = 30, 8 or 9 (in the band) on two seeds of five", 0.589, 0.967),
    ])
}

/// The velocity a point force induces: over the frames with t0 ≤ t ≤ t1, the mean v_x of
/// the robots `pick` selects by their start offset (dx, dy) from robot `centre`, less the
/// same robots' v_x in the run without the force (`ctrl`, same start), over the centre's
/// own induced v_x. NaN when a frame or robot is missing.
fn induced_ratio(
    forced: &crate::Run,
    ctrl: &crate::Run,
    centre: u32,
    pick: impl Fn(f64, f64) -> bool,
    t0: f64,
    t1: f64,
) -> f64 {
    let Some(start) = forced.frames.first() else {
        return f64::NAN;
    };
    let Some(c0) = start.robots.iter().find(|p| p.id == centre) else {
        return f64::NAN;
    };
    let ids: Vec<u32> = start
        .robots
        .iter()
        .filter(|p| p.id != centre && pick(p.p[0] - c0.p[0], p.p[1] - c0.p[1]))
        .map(|p| p.id)
        .collect();
    if ids.is_empty() {
        return f64::NAN;
    }
    let vx = |f: &crate::run::Frame, id: u32| f.robots.iter().find(|p| p.id == id).map(|p| p.v[0]);
    let (mut ring, mut own) = (Vec::new(), Vec::new());
    for f in frames(forced, t0, t1) {
        let Some(g) = ctrl.frame_at(f.t).filter(|g| (g.t - f.t).abs() < 1e-9) else {
            return f64::NAN;
        };
        let (Some(a), Some(b)) = (vx(f, centre), vx(g, centre)) else {
            return f64::NAN;
        };
        own.push(a - b);
        for &id in &ids {
            let (Some(a), Some(b)) = (vx(f, id), vx(g, id)) else {
                return f64::NAN;
            };
            ring.push(a - b);
        }
    }
    mean(ring) / mean(own)
}

/// The speed at which the velocity field of a point force spreads (eq. (15)): for each
/// robot that starts farther than `beyond` from robot `centre`, its start distance from
/// the centre over the time from the centre's first change of velocity to its own, each
/// change read against the run without the force (`ctrl`: same seed and start, so until
/// the force reaches a robot its velocity is bit for bit the control's). The mean over
/// those robots; NaN when a robot never moves or a frame is missing.
fn propagation_speed(forced: &crate::Run, ctrl: &crate::Run, centre: u32, beyond: f64) -> f64 {
    let Some(start) = forced.frames.first() else {
        return f64::NAN;
    };
    let Some(c0) = start.robots.iter().find(|p| p.id == centre) else {
        return f64::NAN;
    };
    let onset = |id: u32| -> Option<f64> {
        forced.frames.iter().find_map(|f| {
            let g = ctrl.frame_at(f.t).filter(|g| (g.t - f.t).abs() < 1e-9)?;
            let a = f.robots.iter().find(|p| p.id == id)?;
            let b = g.robots.iter().find(|p| p.id == id)?;
            (a.v != b.v).then_some(f.t)
        })
    };
    let Some(t_centre) = onset(centre) else {
        return f64::NAN;
    };
    let speeds: Option<Vec<f64>> = start
        .robots
        .iter()
        .filter(|p| (p.p[0] - c0.p[0]).hypot(p.p[1] - c0.p[1]) > beyond)
        .map(|p| {
            let d = (p.p[0] - c0.p[0]).hypot(p.p[1] - c0.p[1]);
            onset(p.id).map(|t| d / (t - t_centre))
        })
        .collect();
    match speeds {
        Some(v) if !v.is_empty() => mean(v),
        _ => f64::NAN,
    }
}

fn fig19(runs: &Runs) -> anyhow::Result<Vec<Check>> {
    let (fv, cv) = (
        run(runs, "fig19-point-force-viscous")?,
        run(runs, "fig19-no-force-viscous")?,
    );
    let (fi, ci) = (
        run(runs, "fig19-point-force-inviscid")?,
        run(runs, "fig19-no-force-inviscid")?,
    );
    // The support domain's neighbours of the centre robot (id 12 of the 5 × 5 block).
    let ring = |dx: f64, dy: f64| dx.hypot(dy) < 1.6;
    let vertical = |dx: f64, dy: f64| dx.abs() < 0.5 && (0.5..1.6).contains(&dy.abs());
    let v = induced_ratio(fv, cv, 12, ring, 0.5, 1.5);
    const SIMILAR: &str = "§4.4.3: “Viscosity is not only effective along obstacle surfaces but also among neighboring robots such that movement of one robot induces a similar motion on the surrounding robots.”";
    Ok(vec![
        Check::new(
            "induced v_x of the centre's support neighbours / the centre's own, t 0.5–1.5 s (μ = 1, less the run without the force)",
            "a similar motion",
            v,
            0.05,
            1.0,
        )
        .quote(SIMILAR)
        .against("fig19-no-force-viscous")
        .deviation("the support neighbours move along, but with only 3.5–4.9 % of the centre's induced speed (the ratio the thesis shows is not given; ours sits just under the 5 % floor we set)", 0.0308, 0.0532),
        Check::new(
            "that ratio, μ = 1 over μ = 0",
            "more prominent with high viscosity",
            v / induced_ratio(fi, ci, 12, ring, 0.5, 1.5),
            1.05,
            100.0,
        )
        .quote("§4.4.3: “This situation is even more prominent in case of high viscosity that results in strong cohesion among robots such that the inertial forces (e.g. density gradient) become smaller when compared to viscous forces.”")
        .against("fig19-point-force-inviscid"),
        Check::new(
            "induced v_x of the neighbours straight above and below the centre / the centre's own (μ = 1)",
            "moved along by the shear stresses",
            induced_ratio(fv, cv, 12, vertical, 0.5, 1.5),
            0.05,
            1.0,
        )
        .quote("§4.4.3: “As illustrated in Figure 19, on the particles neighboring the center particle, the induced velocity components that are along the horizontal axis are due to the normal stresses between particles and those along the vertical axis are due to the shear stresses, as formulated in (36).”")
        .against("fig19-no-force-viscous")
        .deviation("the neighbours beside the moving robot move backwards (−0.10 to −0.12 of the centre's induced v_x; −0.02 without viscosity), from the first tick they can feel it and also without artificial viscosity. For one pair the shear term of (34) with (36) drags forwards (test viscous_stress_drags_a_robot_along_with_its_neighbour); worked by hand on the lattice, a side neighbour's stress divergence is dominated by the normal strain of its own neighbours, compressed ahead of the centre and stretched behind it, which pushes backwards. On a 0.5 m lattice (the hypothesis row below) they still move backwards, at 0.4 of this", -0.133, -0.092),
        Check::new(
            "speed at which the induced velocity reaches the robots beyond the centre's support domain (R_d = 1.6 m), μ = 1 [m/s]",
            "R_d / T_com = 1.6 m / 0.05 s = 32",
            propagation_speed(fv, cv, 12, 1.6),
            28.8,
            35.2,
        )
        .quote("App. B.3: “Such a force induces a velocity field that radially propagates around this particle with an average speed given by (15) where R_d is the radius of the support domain and \\bar{T}_{com} is the average period of local communication among robots to exchange flow information.” (15): v̄_prop = R_d / T̄_com")
        .against("fig19-no-force-viscous")
        .deviation("every robot beyond R_d first moves exactly two broadcast periods (0.1 s) after the centre, at 2–2.83 m: the field advances one support neighbour per period, and on this 1 m lattice a support neighbour is 1–1.41 m away, not R_d; (15) is the speed for neighbours at the edge of the support domain", 20.9, 25.7),
        // A hypothesis for the backward side neighbours: the coarse lattice.
        Check::new(
            "hypothesis, on a 0.5 m lattice (9 × 9, a quarter of the mass): induced v_x of the neighbours straight above and below the centre / the centre's own (μ = 1)",
            "moved along by the shear stresses",
            induced_ratio(
                run(runs, "fig19-point-force-viscous-fine")?,
                run(runs, "fig19-no-force-viscous-fine")?,
                40,
                |dx: f64, dy: f64| dx.abs() < 0.25 && (0.25..1.6).contains(&dy.abs()),
                0.5,
                1.5,
            ),
            0.05,
            1.0,
        )
        .quote("§4.4.3: “As illustrated in Figure 19, on the particles neighboring the center particle, the induced velocity components that are along the horizontal axis are due to the normal stresses between particles and those along the vertical axis are due to the shear stresses, as formulated in (36).”")
        .against("fig19-no-force-viscous-fine")
        .deviation("on the 0.5 m lattice the side neighbours still move backwards, at −0.042 to −0.046 of the centre's induced v_x (−0.10 to −0.12 on the 1 m lattice): refining the lattice shrinks the backward motion 2.5-fold but does not turn it forwards, so the coarse lattice is not the whole cause", -0.0504, -0.0376),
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
            scenarios: &["fig16-spread-rd1.6", "fig16-spread-rd1.0"],
            claim: "mean separation 1.75 m, std < 3 %; the swarm stops",
            at: &[],
            figures: &[
                Figure { scenario: "fig16-spread-rd1.6", file: END_SNAPSHOT, name: "fig16-rd1.6.png" },
                Figure { scenario: "fig16-spread-rd1.6", file: "separation.png", name: "fig17-separation.png" },
            ],
            checks: fig16_rd16,
        },
        Experiment {
            id: "fig16-unicycle",
            title: "Fig. 16/17, R_d = 1.6 m, unicycle robots",
            scenarios: &["fig16-spread-rd1.6-unicycle", "fig16-spread-rd1.6"],
            claim: "(no thesis run) differential-drive robots spread as the points do: spacing, coverage within 10 %, connected, settled within twice the time",
            at: &[],
            figures: &[Figure { scenario: "fig16-spread-rd1.6-unicycle", file: END_SNAPSHOT, name: "fig16-unicycle.png" }],
            checks: fig16_unicycle,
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
            id: "fig19",
            title: "Fig. 19 / B.3.11 the velocity field of a point force",
            scenarios: &[
                "fig19-point-force-viscous",
                "fig19-no-force-viscous",
                "fig19-point-force-inviscid",
                "fig19-no-force-inviscid",
                "fig19-point-force-viscous-fine",
                "fig19-no-force-viscous-fine",
            ],
            claim: "a force on one robot of a viscous swarm moves its neighbours along, more so with high viscosity",
            at: &[1.5],
            figures: &[Figure { scenario: "fig19-point-force-viscous", file: "snapshot-1.5.png", name: "fig19-viscous-t1.5.png" }],
            checks: fig19,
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
            scenarios: &["fig21-dispatch-waypoints", "fig21-dispatch-waypoints-gas"],
            claim: "the liquid goes through the waypoints on a thinner track than a gas",
            at: &[],
            figures: &[],
            checks: fig21,
        },
        Experiment {
            id: "fig24",
            title: "Fig. 24 leader with a larger R_c",
            scenarios: &["fig24-leader", "fig24-no-leader"],
            claim: "the leader's larger range links it to every member, which a member's range would not",
            at: &[],
            figures: &[Figure { scenario: "fig24-leader", file: END_SNAPSHOT, name: "fig24-leader.png" }],
            checks: fig24,
        },
        Experiment {
            id: "sim1.1",
            title: "Sim 1.1 (Table 5) adaptive deployment",
            scenarios: &["sim1.1-deployment"],
            claim: "87 nodes, 128 m², λ 0.68 /m², mean speed → 0.24 m/s, densities → 0, separation 1.8 m ± 8 %, saturating near 40 s, escapes during deployment",
            at: &[],
            figures: &[
                Figure { scenario: "sim1.1-deployment", file: END_SNAPSHOT, name: "sim1.1-end.png" },
                Figure { scenario: "sim1.1-deployment", file: "coverage_vs_robots.png", name: "sim1.1-coverage-vs-robots.png" },
                Figure { scenario: "sim1.1-deployment", file: ANIMATION, name: "sim1.1.gif" },
            ],
            checks: sim11,
        },
        Experiment {
            id: "sim1.1-unicycle",
            title: "Sim 1.1 with unicycle robots",
            scenarios: &["sim1.1-deployment-unicycle", "sim1.1-deployment"],
            claim: "(no thesis run) differential-drive nodes deploy as the points do: count within 15 %, coverage and spacing within 10 %, one network, t90 within twice the time",
            at: &[],
            figures: &[Figure { scenario: "sim1.1-deployment-unicycle", file: END_SNAPSHOT, name: "sim1.1-unicycle-end.png" }],
            checks: sim11_unicycle,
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
            scenarios: &["sim1.3-destroyed-obstacle", "sim1.1-deployment"],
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
            scenarios: &["sim2.2-path-following", "sim2.2-path-following-R1"],
            claim: "a sequence along the track, tighter than with R = 1; speed preserved past obstacles",
            at: &[20.0],
            figures: &[Figure { scenario: "sim2.2-path-following", file: END_SNAPSHOT, name: "sim2.2-t20.png" }],
            checks: sim22,
        },
        Experiment {
            id: "b1.5",
            title: "App. B.1.5 circular model, D = 20 and D = 10",
            scenarios: &["b1.5-circular-D20", "b1.5-circular-D10", "b1.5-circular-D20-exact", "b1.5-circular-D10-exact"],
            claim: "coverage ~200 / ~175 units², 3.75 / 10.25 neighbours",
            at: &[],
            figures: &[Figure { scenario: "b1.5-circular-D20", file: END_SNAPSHOT, name: "b1.5-D20.png" }],
            checks: b15,
        },
        Experiment {
            id: "b1.7",
            title: "App. B.1.5 Fig. B.1.7 directed diffusion, f_x = 0.5 and 0",
            scenarios: &["b1.7-directed-f0.5", "b1.7-directed-f0"],
            claim: "a body force biases the spread: more coverage, sooner",
            at: &[50.0],
            figures: &[Figure { scenario: "b1.7-directed-f0.5", file: "snapshot-50.0.png", name: "b1.7-f0.5-t50.png" }],
            checks: b17,
        },
        Experiment {
            id: "b1.8",
            title: "App. B.1.5 Fig. B.1.8/B.1.9 24 nodes in a bounded room, R_d = 3 and 6",
            scenarios: &["b1.8-bounded-rd3", "b1.8-bounded-rd6", "b1.8-bounded-rd3-damped"],
            claim: "about 250 units² (83 % of the most), the spread almost stops; R_d = 6 covers alike with smaller fluctuations",
            at: &[],
            figures: &[Figure { scenario: "b1.8-bounded-rd3", file: END_SNAPSHOT, name: "b1.8-rd3.png" }],
            checks: b18,
        },
        Experiment {
            id: "b1.10",
            title: "App. B.1.5 Fig. B.1.10/B.1.11 adaptive deployment of an increasing number of nodes",
            scenarios: &["b1.10-adaptive"],
            claim: "74 nodes within 400 units; coverage grows with node number; the density returns to a nominal value after each step",
            at: &[],
            figures: &[
                Figure { scenario: "b1.10-adaptive", file: END_SNAPSHOT, name: "b1.10-adaptive.png" },
                Figure { scenario: "b1.10-adaptive", file: "coverage_vs_robots.png", name: "b1.11-coverage-vs-robots.png" },
            ],
            checks: b110,
        },
        Experiment {
            id: "b2.3",
            title: "App. B.2.5 Fig. B.2.3 9 nodes guided to a GPS target",
            scenarios: &["b2.3-gps-target"],
            claim: "the hills are avoided and the target is covered by the guided flow",
            at: &[],
            figures: &[Figure { scenario: "b2.3-gps-target", file: END_SNAPSHOT, name: "b2.3-target.png" }],
            checks: b23,
        },
        Experiment {
            id: "b2.6",
            title: "App. B.2.5 Fig. B.2.6/B.2.7 noise / no noise",
            scenarios: &["b2.6-noise", "b2.7-no-noise"],
            claim: "the same coverage with localisation noise, with more nodes",
            at: &[],
            figures: &[Figure { scenario: "b2.6-noise", file: "coverage_vs_robots.png", name: "b2.6-coverage-vs-robots.png" }],
            checks: b26,
        },
        Experiment {
            id: "b2.8",
            title: "App. B.2.5 Fig. B.2.8 velocity and density under noise of variance 0.01",
            scenarios: &["b2.8-noise-0.01"],
            claim: "speed falls as density rises; the fluctuations of both fade after t ≈ 100",
            at: &[],
            figures: &[Figure { scenario: "b2.8-noise-0.01", file: "speed.png", name: "b2.8-speed.png" }],
            checks: b28,
        },
        Experiment {
            id: "b2.4",
            title: "App. B.2.5 Fig. B.2.4/B.2.5 continuous deployment without body force",
            scenarios: &["b2.4-continuous", "b2.3-gps-target"],
            claim: "nodes injected where the start points thin out spread in all directions; coverage grows with node number at a preserved density",
            at: &[],
            figures: &[Figure { scenario: "b2.4-continuous", file: END_SNAPSHOT, name: "b2.4-continuous.png" }],
            checks: b24,
        },
        Experiment {
            id: "b2.9",
            title: "App. B.2.9–B.2.11 collapse",
            scenarios: &["b2.9-collapse"],
            claim: "coverage 122.8 → 97.0 (−21 %), recovered within 10 units, the new area covered",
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
