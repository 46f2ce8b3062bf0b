//! Calibration: a value the thesis leaves open, chosen on one row and judged on the rest.
//!
//! `swarm-launch calibrate` runs a grid of one scenario key over seeds and evaluates the
//! experiment's checks at every grid value ([`evaluate`]). It picks the value whose
//! *target* row comes nearest its band by the rule of [`distance`]; every other row of the
//! experiment is *held out*: it did not take part in the choice, and its result at the
//! chosen value stands whatever it is. A band never moves.
//!
//! The results table marks the target row as the calibration's (it is not evidence: the
//! value was chosen to meet it) and the others as held out ([`mark`]); [`section`] writes
//! docs/experiments.md's list of calibrated parameters between [`BEGIN`] and [`END`].

use std::path::PathBuf;

use anyhow::{bail, Context};

use crate::{rows, Experiment, Row, Run, Runs};

pub const BEGIN: &str = "<!-- calibrations:begin (written by `swarm-launch experiments`) -->";
pub const END: &str = "<!-- calibrations:end -->";

/// Every experiment run with its rows, as `swarm-launch experiments` has them.
pub type Results = Vec<(Experiment, Vec<Row>)>;

/// A calibrated parameter as the document shows it: a scenario's `[[calibration]]` entry
/// (`fluidswarm_scenario::Calibration`), its values written as TOML.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibrated {
    /// The scenario the key was calibrated in.
    pub scenario: String,
    pub key: String,
    pub value: String,
    /// The experiment's id and its target row.
    pub experiment: String,
    pub target: String,
    pub band: [f64; 2],
    pub seeds: Vec<u64>,
    /// (value, mean, min, max, seeds in band) per grid value, in grid order.
    pub grid: Vec<(String, f64, f64, f64, u32)>,
    pub command: String,
}

/// The rows of experiment `e` over `seeds`, from the run directories `dir(scenario, seed)`.
pub fn evaluate(
    e: &Experiment,
    seeds: &[u64],
    dir: impl Fn(&str, u64) -> PathBuf,
) -> anyhow::Result<Vec<Row>> {
    let mut per_seed = Vec::new();
    for &seed in seeds {
        let mut runs = Runs::new();
        for s in e.scenarios {
            runs.insert(s.to_string(), Run::read(&dir(s, seed))?);
        }
        let checks =
            (e.checks)(&runs).with_context(|| format!("experiment {} on seed {seed}", e.id))?;
        per_seed.push((seed, checks));
    }
    rows(&per_seed).with_context(|| format!("experiment {}", e.id))
}

/// The names of experiment `e`'s rows, without running it: its checks evaluated on
/// stand-in runs (`metrics` the metrics.csv columns, every value 0, two robots at rest,
/// 300 s long), whose values mean nothing. A check's name does not depend on the run.
pub fn row_names(e: &Experiment, metrics: &[&str]) -> anyhow::Result<Vec<String>> {
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("fluidswarm-rows-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    // Written as a run directory and read back, so the stand-in is whatever Run reads.
    let times: Vec<f64> = (0..=600).map(|i| f64::from(i) * 0.5).collect();
    let mut m = format!("{}\n", metrics.join(","));
    let mut p = String::from("t,id,x,y,vx,vy\n");
    for (i, t) in times.iter().enumerate() {
        let row: Vec<String> = metrics
            .iter()
            .map(|c| if *c == "t" { t.to_string() } else { "0".into() })
            .collect();
        m.push_str(&format!("{}\n", row.join(",")));
        if i % 2 == 0 {
            p.push_str(&format!("{t},0,1,1,0,0\n{t},1,2,1,0,0\n"));
        }
    }
    let read = std::fs::write(dir.join("metrics.csv"), m)
        .and_then(|()| std::fs::write(dir.join("poses.csv"), p))
        .map_err(anyhow::Error::from)
        .and_then(|()| Run::read(&dir));
    let _ = std::fs::remove_dir_all(&dir);
    let stand_in = read.context("writing a stand-in run")?;
    let runs: Runs = e
        .scenarios
        .iter()
        .map(|s| (s.to_string(), stand_in.clone()))
        .collect();
    let checks =
        (e.checks)(&runs).with_context(|| format!("listing the rows of experiment {}", e.id))?;
    Ok(checks.into_iter().map(|c| c.name).collect())
}

/// The row `target` names among `names`: its statistic exactly as the table writes it,
/// or its index from 0. The error lists the rows there are.
pub fn find_row(names: &[String], target: &str, experiment: &str) -> anyhow::Result<usize> {
    if let Some(i) = names.iter().position(|n| n == target) {
        return Ok(i);
    }
    if let Ok(i) = target.trim().parse::<usize>() {
        if i < names.len() {
            return Ok(i);
        }
    }
    let list: Vec<String> = names
        .iter()
        .enumerate()
        .map(|(i, n)| format!("  {i}: {n}"))
        .collect();
    bail!(
        "experiment {experiment} has no row `{target}`; its rows (name or index):\n{}",
        list.join("\n")
    )
}

/// How far a grid value's target lies from its band: the distance of the mean over the
/// seeds to the band's centre, in half-widths of the band. 0 is the centre, 1 an edge; a
/// NaN mean is infinitely far. The thesis's value is the centre of every band written as
/// "a value ± a tolerance", so for those this is the distance to the thesis's value.
/// A zero-width band counts the distance itself.
pub fn distance(mean: f64, band: [f64; 2]) -> f64 {
    let (centre, half) = ((band[0] + band[1]) / 2.0, (band[1] - band[0]) / 2.0);
    let d = (mean - centre).abs();
    match d {
        d if d.is_nan() => f64::INFINITY,
        d if half > 0.0 => d / half,
        d => d,
    }
}

/// The grid value chosen: the smallest [`distance`]; on a tie, more seeds in the band;
/// then the first in grid order. `points` are (mean, seeds in band) in grid order.
pub fn choose(points: &[(f64, u32)], band: [f64; 2]) -> Option<usize> {
    let mut best: Option<(usize, f64, u32)> = None;
    for (i, &(mean, held)) in points.iter().enumerate() {
        let d = distance(mean, band);
        let better = match best {
            None => true,
            Some((_, bd, bh)) => d < bd - 1e-12 || ((d - bd).abs() <= 1e-12 && held > bh),
        };
        if better {
            best = Some((i, d, held));
        }
    }
    best.map(|(i, _, _)| i)
}

/// The results with each calibration's target row marked as such and the experiment's
/// other rows as held out (in the statistic's cell).
pub fn mark(results: &[(Experiment, Vec<Row>)], calibrations: &[Calibrated]) -> Results {
    results
        .iter()
        .map(|(e, rows)| {
            let mine: Vec<&Calibrated> = calibrations
                .iter()
                .filter(|c| c.experiment == e.id)
                .collect();
            let rows = rows
                .iter()
                .map(|r| {
                    let mut r = r.clone();
                    let targets: Vec<String> = mine
                        .iter()
                        .filter(|c| c.target == r.check.name)
                        .map(|c| format!("`{}`", c.key))
                        .collect();
                    if !targets.is_empty() {
                        r.check.name = format!(
                            "{}<br>*calibration target of {}: not evidence*",
                            r.check.name,
                            targets.join(", ")
                        );
                    } else if !mine.is_empty() {
                        let keys: Vec<String> =
                            mine.iter().map(|c| format!("`{}`", c.key)).collect();
                        r.check.name =
                            format!("{}<br>*held out from {}*", r.check.name, keys.join(", "));
                    }
                    r
                })
                .collect();
            (e.clone(), rows)
        })
        .collect()
}

/// A value as the calibration's tables print it: one decimal from 100 up, else three.
pub fn num(x: f64) -> String {
    if !x.is_finite() {
        format!("{x}")
    } else if x.abs() >= 100.0 {
        format!("{x:.1}")
    } else {
        format!("{x:.3}")
    }
}

fn cell(s: &str) -> String {
    s.replace('|', "\\|")
}

/// docs/experiments.md's section of calibrated parameters: for each, its target, grid and
/// value, and how every row of its experiment came out in `results` (the catalog as run).
pub fn section(results: &[(Experiment, Vec<Row>)], calibrations: &[Calibrated]) -> String {
    if calibrations.is_empty() {
        return "No parameter is calibrated.\n".to_string();
    }
    let mut s = String::new();
    for c in calibrations {
        s.push_str(&format!(
            "### `{}` = {} in `{}`\n\n",
            c.key, c.value, c.scenario
        ));
        s.push_str(&format!(
            "Chosen on **one row** of `{}`, *{}* (band [{}, {}]), over seeds {}: the value \
             whose mean over the seeds lies nearest the band's centre, in half-widths of the \
             band (ties: more seeds in the band). Reproduce it with `{}`.\n\n",
            c.experiment,
            cell(&c.target),
            num(c.band[0]),
            num(c.band[1]),
            crate::table::seed_list(&c.seeds, "–", ", "),
            c.command
        ));
        s.push_str(
            "| value | target: mean [min, max] | in band | distance |\n| --- | --- | --- | --- |\n",
        );
        for (v, mean, min, max, held) in &c.grid {
            let chosen = *v == c.value;
            let v = if chosen {
                format!("**{v}** (chosen)")
            } else {
                v.clone()
            };
            s.push_str(&format!(
                "| {v} | {} [{}, {}] | {held}/{} | {:.2} |\n",
                num(*mean),
                num(*min),
                num(*max),
                c.seeds.len(),
                distance(*mean, c.band)
            ));
        }
        match results.iter().find(|(e, _)| e.id == c.experiment) {
            None => s.push_str(&format!(
                "\nExperiment `{}` was not run here: its rows are not shown.\n\n",
                c.experiment
            )),
            Some((_, rows)) => {
                if let Some(note) = stale(c, rows) {
                    s.push_str(&format!("\n{note}\n"));
                }
                s.push_str(&format!(
                    "\nEvery row of `{}` at {} = {}, as the results table below has it; only \
                     the target took part in the choice:\n\n\
                     | row | role | ours | band | in band |\n| --- | --- | --- | --- | --- |\n",
                    c.experiment, c.key, c.value
                ));
                for r in rows {
                    let (mean, min, max) = r.summary();
                    let role = if r.check.name == c.target {
                        "target"
                    } else {
                        "held out"
                    };
                    s.push_str(&format!(
                        "| {} | {role} | {} [{}, {}] | [{}, {}] | {}/{} |\n",
                        cell(&r.check.name),
                        num(mean),
                        num(min),
                        num(max),
                        num(r.check.lo),
                        num(r.check.hi),
                        r.held(),
                        r.values.len()
                    ));
                }
            }
        }
        let others: Vec<String> = results
            .iter()
            .filter(|(e, _)| e.id != c.experiment && e.scenarios.contains(&c.scenario.as_str()))
            .map(|(e, _)| format!("`{}`", e.id))
            .collect();
        if !others.is_empty() {
            s.push_str(&format!(
                "\n`{}` also runs in {}: their rows are held out as well.\n",
                c.scenario,
                others.join(", ")
            ));
        }
        s.push('\n');
    }
    s
}

/// A note when the target no longer gives, on the calibration's own seeds, what the
/// calibration measured at the value chosen: the model or a scenario changed since, and
/// the choice may no longer be the rule's.
fn stale(c: &Calibrated, rows: &[Row]) -> Option<String> {
    let row = rows.iter().find(|r| r.check.name == c.target)?;
    let seeds: Vec<u64> = row.values.iter().map(|(s, _)| *s).collect();
    if seeds != c.seeds {
        return None;
    }
    let (_, mean, _, _, _) = c.grid.iter().find(|g| g.0 == c.value)?;
    let now = row.summary().0;
    let same = (now - mean).abs() <= 1e-9 * mean.abs().max(1.0) || (now.is_nan() && mean.is_nan());
    (!same).then(|| {
        format!(
            "*The target now gives {} at {} on these seeds, where the calibration measured {}: \
             the model or a scenario changed since. Calibrate again.*",
            num(now),
            c.value,
            num(*mean)
        )
    })
}

/// `doc` with the text between [`BEGIN`] and [`END`] replaced by `text`; `doc` unchanged
/// when it has no such markers (the section is placed by hand).
pub fn splice(doc: &str, text: &str) -> String {
    match (doc.find(BEGIN), doc.find(END)) {
        (Some(b), Some(e)) if b < e => format!("{}{BEGIN}\n\n{text}\n{}", &doc[..b], &doc[e..]),
        _ => doc.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{catalog, Check};

    #[test]
    fn the_distance_is_in_half_widths_from_the_centre_and_nan_is_farthest() {
        assert_eq!(distance(87.0, [74.0, 100.0]), 0.0);
        assert_eq!(distance(100.0, [74.0, 100.0]), 1.0);
        assert_eq!(distance(61.0, [74.0, 100.0]), 2.0);
        assert_eq!(distance(f64::NAN, [74.0, 100.0]), f64::INFINITY);
        assert_eq!(distance(3.0, [1.0, 1.0]), 2.0);
    }

    #[test]
    fn the_choice_is_the_nearest_then_more_seeds_then_grid_order() {
        let band = [74.0, 100.0];
        assert_eq!(choose(&[(110.0, 1), (90.0, 4), (70.0, 2)], band), Some(1));
        // 84 and 90 are as far from 87: the one with more seeds in the band.
        assert_eq!(choose(&[(84.0, 3), (90.0, 5)], band), Some(1));
        assert_eq!(choose(&[(84.0, 5), (90.0, 5)], band), Some(0));
        assert_eq!(choose(&[(f64::NAN, 0), (200.0, 0)], band), Some(1));
        assert_eq!(choose(&[], band), None);
    }

    #[test]
    fn every_experiment_lists_its_rows_without_a_run() {
        let cols = ["t", "robots", "coverage_m2", "mean_speed", "mean_density"];
        for e in catalog() {
            let names = row_names(&e, &cols).unwrap_or_else(|err| panic!("{}: {err:#}", e.id));
            assert!(!names.is_empty(), "{}", e.id);
        }
    }

    #[test]
    fn a_row_is_found_by_name_or_index_and_an_unknown_one_lists_the_rows() {
        let names = vec!["nodes".to_string(), "coverage".to_string()];
        assert_eq!(find_row(&names, "coverage", "x").expect("by name"), 1);
        assert_eq!(find_row(&names, "0", "x").expect("by index"), 0);
        let e = format!("{:#}", find_row(&names, "node", "x").expect_err("unknown"));
        assert!(
            e.contains("no row `node`") && e.contains("1: coverage"),
            "{e}"
        );
        assert!(find_row(&names, "2", "x").is_err(), "index out of range");
    }

    fn calibrated(experiment: &str) -> Calibrated {
        Calibrated {
            scenario: "s".into(),
            key: "ccl.deployment.period".into(),
            value: "0.5".into(),
            experiment: experiment.into(),
            target: "nodes".into(),
            band: [74.0, 100.0],
            seeds: vec![1, 2],
            grid: vec![
                ("0.25".into(), 120.0, 110.0, 130.0, 0),
                ("0.5".into(), 88.0, 86.0, 90.0, 2),
            ],
            command: "swarm-launch calibrate s.toml".into(),
        }
    }

    #[test]
    fn the_target_is_marked_and_the_other_rows_held_out_only_in_its_experiment() {
        let all = catalog();
        let e = all[0].clone();
        let row = |name: &str, v: f64| Row {
            check: Check::new(name, "t", v, 74.0, 100.0),
            values: vec![(1, v), (2, v + 1.0)],
        };
        let results = vec![(e.clone(), vec![row("nodes", 88.0), row("coverage", 50.0)])];
        let marked = mark(&results, &[calibrated(e.id)]);
        assert!(marked[0].1[0]
            .check
            .name
            .contains("calibration target of `ccl.deployment.period`"));
        assert!(marked[0].1[1].check.name.contains("held out"));
        // A calibration of another experiment leaves these rows as they were.
        let other = mark(&results, &[calibrated("elsewhere")]);
        assert_eq!(other[0].1[0].check.name, "nodes");
        let text = section(&results, &[calibrated(e.id)]);
        assert!(
            text.contains("| **0.5** (chosen) | 88.000 [86.000, 90.000] | 2/2 | 0.08 |"),
            "{text}"
        );
        assert!(
            text.contains("| nodes | target |") && text.contains("| coverage | held out |"),
            "{text}"
        );
        assert!(text.contains("`swarm-launch calibrate s.toml`"), "{text}");
        // The target now gives 88.5 on seeds 1–2 where 88.0 was measured: said so.
        assert!(
            text.contains("now gives 88.500 at 0.5") && text.contains("Calibrate again"),
            "{text}"
        );
        let mut fresh = calibrated(e.id);
        fresh.grid[1].1 = 88.5;
        let text = section(&results, &[fresh.clone()]);
        assert!(!text.contains("Calibrate again"), "{text}");
        // On other seeds than the calibration's there is nothing to compare.
        fresh.seeds = vec![1, 2, 3];
        fresh.grid[1].1 = 70.0;
        assert!(!section(&results, &[fresh]).contains("Calibrate again"));
    }

    #[test]
    fn splice_writes_between_the_markers_only() {
        let doc = format!("a\n{BEGIN}\nold\n{END}\nb\n");
        let out = splice(&doc, "new\n");
        assert_eq!(out, format!("a\n{BEGIN}\n\nnew\n\n{END}\nb\n"));
        assert_eq!(splice(&out, "new\n"), out, "idempotent");
        assert_eq!(splice("no markers", "x"), "no markers");
    }
}
