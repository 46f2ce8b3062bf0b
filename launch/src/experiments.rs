//! `swarm-launch experiments`: re-run every thesis experiment in-process (the oracle a
//! lockstep bus run equals), evaluate its checks ([`fluidswarm_experiments::catalog`]),
//! and rewrite the results table, figures and animations of docs/experiments.md, so the
//! document cannot drift from the code.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};
use fluidswarm_experiments::{
    calibration, catalog, table, Expect, Experiment, Row, Verdict, ANIMATION, END_SNAPSHOT,
};

use crate::batch::{Job, Seeds};

/// Command line of `swarm-launch experiments`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExperimentsArgs {
    /// Only these experiments (ids as in the table: fig20, sim1.1, …; repeatable).
    #[arg(long = "only", value_name = "ID")]
    pub only: Vec<String>,
    /// Where the runs go (`DIR/<scenario>/seed-<n>`).
    #[arg(long, value_name = "DIR", default_value = "runs/experiments")]
    pub out: PathBuf,
    /// Directory of the scenario files.
    #[arg(long, value_name = "DIR", default_value = "launch/scenarios")]
    pub scenarios: PathBuf,
    /// Rewrite this document's results table (between its markers) and write the figures
    /// and animations next to it into `img/` (drawn from the first seed's runs).
    #[arg(long, value_name = "FILE")]
    pub docs: Option<PathBuf>,
    /// The seeds every row runs on (`1-5`, `1,3,7`).
    #[arg(long, value_name = "LIST", default_value = "1-5")]
    pub seeds: Seeds,
    /// Override a key of every scenario (as `run --set`), e.g. to see the catalog under
    /// another reading of the model; repeatable. Not with `--docs`: the document holds the
    /// scenarios as committed.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Runs at once (default: the machine's cores).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl ExperimentsArgs {
    /// The defaults of the command line, with the runs under `out`.
    pub fn new(out: PathBuf, scenarios: PathBuf) -> ExperimentsArgs {
        ExperimentsArgs {
            only: Vec::new(),
            out,
            scenarios,
            docs: None,
            seeds: Seeds((1..=5).collect()),
            sets: Vec::new(),
            threads: None,
            quiet: true,
        }
    }

    /// The run directory of `scenario` on `seed`.
    pub fn dir(&self, scenario: &str, seed: u64) -> PathBuf {
        self.out.join(scenario).join(format!("seed-{seed}"))
    }
}

/// What `experiments` found: every experiment with its rows (one check over the seeds).
#[derive(Debug)]
pub struct Outcome {
    pub seeds: Vec<u64>,
    pub results: Vec<(Experiment, Vec<Row>)>,
}

impl Outcome {
    /// The rows that fail the catalog (a reproduced row that left its band on a seed, a
    /// known deviation that left the band of what we measure or now holds on every seed),
    /// one line each.
    pub fn failures(&self) -> Vec<String> {
        self.results
            .iter()
            .flat_map(|(e, rows)| {
                rows.iter()
                    .filter(|r| r.verdict().is_failure())
                    .map(move |r| {
                        let c = &r.check;
                        let what = match (r.verdict(), c.expect) {
                            (Verdict::NowHolds, _) => {
                                "a known deviation now holds on every seed: update the catalog"
                                    .to_string()
                            }
                            (Verdict::Drifted { .. }, Expect::Deviation { measured, .. }) => {
                                format!(
                                    "a known deviation left what we measure, [{}, {}]",
                                    measured[0], measured[1]
                                )
                            }
                            _ => "left its band".to_string(),
                        };
                        format!(
                            "{}: {} = {:?} (seeds, values), band [{}, {}]: {what}",
                            e.id, c.name, r.values, c.lo, c.hi
                        )
                    })
            })
            .collect()
    }
}

/// Run the selected experiments; see the module doc.
pub fn run(args: &ExperimentsArgs) -> anyhow::Result<Outcome> {
    if args.docs.is_some() && !args.sets.is_empty() {
        bail!("--docs writes the committed scenarios' results: leave out --set");
    }
    if args.seeds.0.is_empty() {
        bail!("--seeds names no seed");
    }
    let all = catalog();
    for id in &args.only {
        if !all.iter().any(|e| e.id == id) {
            let ids: Vec<&str> = all.iter().map(|e| e.id).collect();
            bail!(
                "no experiment `{id}`; the experiments are {}",
                ids.join(", ")
            );
        }
    }
    let chosen: Vec<Experiment> = all
        .into_iter()
        .filter(|e| args.only.is_empty() || args.only.iter().any(|id| id == e.id))
        .collect();
    let scenarios: BTreeSet<&str> = chosen
        .iter()
        .flat_map(|e| e.scenarios.iter().copied())
        .collect();
    let first = args.seeds.0[0];
    let jobs: Vec<Job> = scenarios
        .iter()
        .flat_map(|s| {
            args.seeds.0.iter().map(move |&seed| Job {
                scenario: args.scenarios.join(format!("{s}.toml")),
                overrides: args.sets.clone(),
                seed,
                dir: args.dir(s, seed),
                // The recording of the documented (first) seed only.
                mcap: seed == first,
            })
        })
        .collect();
    let threads = args.threads.unwrap_or_else(crate::batch::default_threads);
    for (job, r) in jobs
        .iter()
        .zip(crate::batch::run_all(&jobs, threads, args.quiet))
    {
        r.with_context(|| format!("{} (seed {})", job.scenario.display(), job.seed))?;
    }
    let mut results = Vec::new();
    for e in chosen {
        let rows = calibration::evaluate(&e, &args.seeds.0, |s, seed| args.dir(s, seed))?;
        results.push((e, rows));
    }
    let outcome = Outcome {
        seeds: args.seeds.0.clone(),
        results,
    };
    if let Some(doc) = &args.docs {
        write_docs(args, doc, &outcome)?;
    }
    Ok(outcome)
}

/// The document's animations: smaller than `swarm-launch animate`'s default, so each
/// stays around a megabyte; still one frame per 0.5 s.
fn doc_animation(out: PathBuf) -> fluidswarm_animate::Options {
    fluidswarm_animate::Options {
        size: 480,
        out: Some(out),
        ..fluidswarm_animate::Options::default()
    }
}

/// A figure of the docs is for everyone: readable by all (a run's own files are 0600).
fn public(path: &Path) -> anyhow::Result<()> {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o644))
        .with_context(|| format!("making {} readable", path.display()))
}

fn write_docs(args: &ExperimentsArgs, doc: &Path, outcome: &Outcome) -> anyhow::Result<()> {
    let seed = outcome.seeds[0];
    let img = doc.parent().unwrap_or(Path::new(".")).join("img");
    std::fs::create_dir_all(&img).with_context(|| format!("creating {}", img.display()))?;
    for (e, _) in &outcome.results {
        if e.figures.is_empty() {
            continue;
        }
        for s in e.scenarios {
            let dir = args.dir(s, seed);
            if e.figures.iter().any(|f| f.scenario == *s) {
                crate::report::report(&dir, e.at)
                    .with_context(|| format!("drawing the report of {s}"))?;
            }
        }
        for f in e.figures {
            let to = img.join(f.name);
            if f.file == ANIMATION {
                let dir = args.dir(f.scenario, seed);
                fluidswarm_animate::animate(&dir, &doc_animation(to.clone()))
                    .with_context(|| format!("animating {}", f.scenario))?;
                public(&to)?;
                continue;
            }
            let report = args.dir(f.scenario, seed).join("report");
            let from = if f.file == END_SNAPSHOT {
                last_snapshot(&report)?
            } else {
                report.join(f.file)
            };
            std::fs::copy(&from, &to)
                .with_context(|| format!("copying {} to {}", from.display(), to.display()))?;
            public(&to)?;
        }
    }
    let text =
        std::fs::read_to_string(doc).with_context(|| format!("reading {}", doc.display()))?;
    // The rows a calibration chose a value on are marked, and its section lists them.
    let (marked, calibrated) = crate::calibrate::docs(&args.scenarios, &outcome.results)?;
    let out = table::splice(&text, &table::render(&outcome.seeds, &marked));
    let out = calibration::splice(&out, &calibrated);
    std::fs::write(doc, out).with_context(|| format!("writing {}", doc.display()))
}

/// The snapshot of the latest sim time in a report directory (`snapshot-<t>.png`).
fn last_snapshot(report: &Path) -> anyhow::Result<PathBuf> {
    let mut best: Option<(f64, PathBuf)> = None;
    for entry in
        std::fs::read_dir(report).with_context(|| format!("reading {}", report.display()))?
    {
        let path = entry?.path();
        let t = path.file_name().and_then(|n| n.to_str()).and_then(|n| {
            n.strip_prefix("snapshot-")?
                .strip_suffix(".png")?
                .parse::<f64>()
                .ok()
        });
        if let Some(t) = t {
            if best.as_ref().is_none_or(|(b, _)| t > *b) {
                best = Some((t, path));
            }
        }
    }
    best.map(|(_, p)| p)
        .ok_or_else(|| anyhow!("no snapshot in {}", report.display()))
}
