//! `swarm-launch sweep SCENARIO --seeds 1-10 [--grid KEY=V1,V2,…]`: one scenario over
//! seeds and a grid of scenario keys, every run in-process (the oracle a lockstep bus run
//! equals) and up to the machine's cores at once ([`crate::batch`]).
//!
//! It writes, under `--out`:
//! - `runs.csv`: one row per run — the grid values, the seed, and the last sample of
//!   every `metrics.csv` column;
//! - `<metric>.png` for each `--metrics` column: its mean over the seeds against time,
//!   shaded from the smallest to the largest seed, one line per grid point;
//! - `<grid point>/seed-<n>/`: each run directory.
//!
//! A grid point whose seeds all gave the same run (byte-identical `poses.csv`: the
//! scenario draws nothing from its seed) is named on stderr, so its rows over the seeds
//! are not read as a spread.
//!
//! Every grid point is loaded and validated before any run starts, so a bad key or value
//! is refused with its name before the machine is busy.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{anyhow, bail, Context};
use fluidswarm_experiments::run::Table;
use fluidswarm_scenario::Scenario;

use crate::batch::{Job, Seeds};
use crate::report::Spread;

/// Most runs one sweep may ask for.
pub const MAX_RUNS: usize = 10_000;

/// Command line of `swarm-launch sweep`.
#[derive(Debug, Clone, clap::Args)]
pub struct SweepArgs {
    /// The scenario file.
    pub scenario: PathBuf,
    /// The seeds of every grid point (`1-10`, `1,3,7`).
    #[arg(long, value_name = "LIST", default_value = "1-10")]
    pub seeds: Seeds,
    /// A scenario key and the values it takes (`fluid.gas_constant=0.5,2,8`); repeatable,
    /// the grid is every combination.
    #[arg(long = "grid", value_name = "KEY=V1,V2,…")]
    pub grid: Vec<String>,
    /// Override a key of every run (as `run --set`); repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Where the runs, runs.csv and the plots go.
    #[arg(long, value_name = "DIR", default_value = "runs/sweep")]
    pub out: PathBuf,
    /// The metrics.csv columns to plot.
    #[arg(
        long,
        value_delimiter = ',',
        value_name = "COL,…",
        default_value = "robots,coverage_m2,mean_speed,mean_density,mean_separation,components"
    )]
    pub metrics: Vec<String>,
    /// Runs at once (default: the machine's cores).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// One axis of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub key: String,
    pub values: Vec<String>,
}

/// `KEY=V1,V2,…` as an axis; the values are TOML values, so an array is written
/// `[1.0, 2.0]` and kept whole (commas inside brackets or quotes do not split).
pub fn parse_axis(s: &str) -> Result<Axis, String> {
    let (key, values) = s
        .split_once('=')
        .ok_or_else(|| format!("--grid `{s}`: expected KEY=V1,V2,…"))?;
    let key = key.trim();
    if key.is_empty() {
        return Err(format!("--grid `{s}`: the key is empty"));
    }
    let mut out = Vec::new();
    let (mut depth, mut quoted, mut cur) = (0i32, false, String::new());
    for c in values.chars() {
        match c {
            '"' => quoted = !quoted,
            '[' | '{' if !quoted => depth += 1,
            ']' | '}' if !quoted => depth -= 1,
            ',' if depth == 0 && !quoted => {
                out.push(std::mem::take(&mut cur).trim().to_string());
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    out.push(cur.trim().to_string());
    if out.iter().any(String::is_empty) {
        return Err(format!("--grid `{s}`: an empty value"));
    }
    Ok(Axis {
        key: key.to_string(),
        values: out,
    })
}

/// Every combination of the axes' values, each as (key, value) pairs in axis order; one
/// empty combination without axes.
pub fn combinations(axes: &[Axis]) -> Vec<Vec<(String, String)>> {
    let mut out: Vec<Vec<(String, String)>> = vec![Vec::new()];
    for a in axes {
        out = out
            .into_iter()
            .flat_map(|c| {
                a.values.iter().map(move |v| {
                    let mut c = c.clone();
                    c.push((a.key.clone(), v.clone()));
                    c
                })
            })
            .collect();
    }
    out
}

/// A grid point as a directory name (`fluid.gas_constant=0.5`, joined by `,`).
pub(crate) fn point_name(point: &[(String, String)]) -> String {
    if point.is_empty() {
        return "all".into();
    }
    file_safe(
        &point
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(","),
    )
}

/// `s` with every character but ASCII letters, digits and `._=,-` replaced by `_`.
fn file_safe(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._=,-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// What a sweep wrote.
#[derive(Debug)]
pub struct SweepOutcome {
    pub csv: PathBuf,
    pub plots: Vec<PathBuf>,
    pub runs: usize,
    /// The grid points whose seeds all gave the same run (byte-identical poses.csv): the
    /// scenario draws nothing from its seed there (no radio loss or noise, no random
    /// placement, jitter or deployment spiral), so its rows over the seeds are one result.
    pub seedless: Vec<String>,
}

/// Whether every seed's run of one grid point wrote the same poses.csv.
fn same_over_seeds(dirs: &[PathBuf]) -> anyhow::Result<bool> {
    let mut first: Option<Vec<u8>> = None;
    for d in dirs {
        let path = d.join("poses.csv");
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        match &first {
            None => first = Some(bytes),
            Some(f) if *f != bytes => return Ok(false),
            Some(_) => {}
        }
    }
    Ok(dirs.len() > 1)
}

/// Run the sweep; see the module doc.
pub fn run(args: &SweepArgs) -> anyhow::Result<SweepOutcome> {
    let axes = args
        .grid
        .iter()
        .map(|g| parse_axis(g).map_err(|e| anyhow!(e)))
        .collect::<anyhow::Result<Vec<Axis>>>()?;
    let points = combinations(&axes);
    let runs = points.len().saturating_mul(args.seeds.0.len());
    if runs > MAX_RUNS {
        bail!("the sweep asks for {runs} runs; at most {MAX_RUNS}");
    }
    let overrides = |p: &[(String, String)]| -> Vec<String> {
        let mut o = args.sets.clone();
        o.extend(p.iter().map(|(k, v)| format!("{k}={v}")));
        o
    };
    for p in &points {
        let s = Scenario::load(&args.scenario, &overrides(p))
            .map_err(|e| anyhow!("grid point {}: {e}", point_name(p)))?;
        crate::inprocess::supported(&s)?;
    }
    let dir = |p: &[(String, String)], seed: u64| {
        args.out.join(point_name(p)).join(format!("seed-{seed}"))
    };
    let jobs: Vec<Job> = points
        .iter()
        .flat_map(|p| {
            args.seeds.0.iter().map(move |&seed| Job {
                scenario: args.scenario.clone(),
                overrides: overrides(p),
                seed,
                dir: dir(p, seed),
                mcap: false,
            })
        })
        .collect();
    let threads = args.threads.unwrap_or_else(crate::batch::default_threads);
    let results = crate::batch::run_all(&jobs, threads, args.quiet);
    let failed: Vec<String> = jobs
        .iter()
        .zip(&results)
        .filter_map(|(j, r)| {
            r.as_ref()
                .err()
                .map(|e| format!("{}: {e:#}", j.dir.display()))
        })
        .collect();
    if !failed.is_empty() {
        bail!(
            "{} of {} runs failed:\n{}",
            failed.len(),
            jobs.len(),
            failed.join("\n")
        );
    }

    // runs.csv: the grid values, the seed, then the last metrics sample of each run.
    let mut header: Option<Vec<String>> = None;
    let mut lines = Vec::new();
    let mut tables: Vec<(String, Vec<Table>)> = Vec::new();
    for p in &points {
        let mut per_seed = Vec::new();
        for &seed in &args.seeds.0 {
            let m = Table::read(&dir(p, seed).join("metrics.csv"))?;
            let last = m
                .rows
                .last()
                .ok_or_else(|| anyhow!("{}: no metrics", dir(p, seed).display()))?;
            if header.is_none() {
                header = Some(m.header.clone());
            }
            let mut cells: Vec<String> = p.iter().map(|(_, v)| csv_cell(v)).collect();
            cells.push(seed.to_string());
            cells.extend(last.iter().map(|x| x.to_string()));
            lines.push(cells.join(","));
            per_seed.push(m);
        }
        tables.push((point_name(p), per_seed));
    }
    let mut head: Vec<String> = axes.iter().map(|a| csv_cell(&a.key)).collect();
    head.push("seed".into());
    head.extend(header.unwrap_or_default());
    let csv = args.out.join("runs.csv");
    std::fs::write(&csv, format!("{}\n{}\n", head.join(","), lines.join("\n")))
        .with_context(|| format!("writing {}", csv.display()))?;

    let mut plots = Vec::new();
    for metric in &args.metrics {
        let mut lines = Vec::new();
        for (name, per_seed) in &tables {
            lines.push((name.clone(), spread_over_seeds(per_seed, metric)?));
        }
        let path = args.out.join(format!("{}.png", file_safe(metric)));
        let title = format!(
            "{metric}: mean and min–max over {} seeds",
            args.seeds.0.len()
        );
        crate::report::spread_plot(&path, &title, metric, &lines)?;
        plots.push(path);
    }
    let mut seedless = Vec::new();
    for p in &points {
        let dirs: Vec<PathBuf> = args.seeds.0.iter().map(|&s| dir(p, s)).collect();
        if same_over_seeds(&dirs)? {
            seedless.push(point_name(p));
        }
    }
    Ok(SweepOutcome {
        csv,
        plots,
        runs: jobs.len(),
        seedless,
    })
}

/// A CSV cell: quoted when it holds a comma or a quote.
fn csv_cell(s: &str) -> String {
    if s.contains(',') || s.contains('"') {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Per sample time: (t, mean, min, max) of column `metric` over the runs that have a
/// sample at that time.
pub(crate) fn spread_over_seeds(runs: &[Table], metric: &str) -> anyhow::Result<Spread> {
    let mut at: BTreeMap<u64, (f64, Vec<f64>)> = BTreeMap::new();
    for m in runs {
        let t = m.column("t")?;
        let v = m
            .column(metric)
            .with_context(|| format!("--metrics {metric}"))?;
        for (t, v) in t.into_iter().zip(v) {
            if t.is_finite() && v.is_finite() {
                // Sample times are multiples of metrics_every: key them by the exact bits.
                at.entry(t.to_bits()).or_insert((t, Vec::new())).1.push(v);
            }
        }
    }
    let mut out: Spread = at
        .into_values()
        .map(|(t, vs)| {
            let n = vs.len() as f64;
            let mean = vs.iter().sum::<f64>() / n;
            let min = vs.iter().copied().fold(f64::INFINITY, f64::min);
            let max = vs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (t, mean, min, max)
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sweep_says_when_its_seeds_gave_one_run() {
        let scenarios = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
        let out = std::env::temp_dir().join(format!("fluidswarm-sweep-{}", std::process::id()));
        let sweep = |file: &str, grid: Vec<String>| {
            let args = SweepArgs {
                scenario: scenarios.join(file),
                seeds: Seeds(vec![1, 2]),
                grid,
                sets: vec!["duration=1.0".into()],
                out: out.join(file),
                metrics: vec!["robots".into()],
                threads: Some(2),
                quiet: true,
            };
            run(&args).expect("the sweep")
        };
        // spread.toml draws nothing from its seed; with a jitter each seed starts apart.
        let plain = sweep("spread.toml", Vec::new());
        assert_eq!(plain.seedless, vec!["all".to_string()]);
        let both = sweep("spread.toml", vec!["robots.jitter=0.0,0.05".into()]);
        assert_eq!(both.seedless.len(), 1, "{:?}", both.seedless);
        assert!(both.seedless[0].contains("0.0"), "{:?}", both.seedless);
        let jittered = sweep("fig16-spread-rd1.6.toml", Vec::new());
        assert!(jittered.seedless.is_empty(), "{:?}", jittered.seedless);
        let _ = std::fs::remove_dir_all(&out);
    }

    #[test]
    fn axes_parse_with_arrays_kept_whole_and_refuse_nonsense() {
        let a = parse_axis("fluid.gas_constant=0.5, 2,8").expect("axis");
        assert_eq!(a.key, "fluid.gas_constant");
        assert_eq!(a.values, vec!["0.5", "2", "8"]);
        let b = parse_axis("robots.initial_velocity=[1.0, 0.0],[0.0, 0.0]").expect("axis");
        assert_eq!(b.values, vec!["[1.0, 0.0]", "[0.0, 0.0]"]);
        for bad in ["x", "=1,2", "k=", "k=1,,2"] {
            assert!(parse_axis(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn the_spread_over_seeds_is_mean_min_and_max_per_sample_time() {
        let table = |rows: &[[f64; 2]]| Table {
            header: vec!["t".into(), "x".into()],
            rows: rows.iter().map(|r| r.to_vec()).collect(),
        };
        // The second run ended a sample early: the last time has one value.
        let a = table(&[[0.0, 1.0], [0.5, 4.0], [1.0, 6.0]]);
        let b = table(&[[0.0, 3.0], [0.5, 2.0]]);
        let s = spread_over_seeds(&[a, b], "x").expect("spread");
        assert_eq!(
            s,
            vec![
                (0.0, 2.0, 1.0, 3.0),
                (0.5, 3.0, 2.0, 4.0),
                (1.0, 6.0, 6.0, 6.0)
            ]
        );
        assert!(
            spread_over_seeds(&[table(&[])], "nope").is_err(),
            "no such column"
        );
    }

    #[test]
    fn the_grid_is_every_combination_in_axis_order() {
        let axes = [
            parse_axis("a=1,2").expect("a"),
            parse_axis("b=x,y,z").expect("b"),
        ];
        let c = combinations(&axes);
        assert_eq!(c.len(), 6);
        assert_eq!(
            c[0],
            vec![("a".into(), "1".into()), ("b".into(), "x".into())]
        );
        assert_eq!(
            c[5],
            vec![("a".into(), "2".into()), ("b".into(), "z".into())]
        );
        assert_eq!(combinations(&[]), vec![Vec::new()]);
        assert_eq!(point_name(&c[1]), "a=1,b=y");
        assert_eq!(point_name(&[("k".into(), "[1, 2]".into())]), "k=_1,_2_");
    }
}
