//! `swarm-launch experiments`: re-run every thesis experiment in-process (the oracle a
//! lockstep bus run equals), evaluate its checks ([`fluidswarm_experiments::catalog`]),
//! and rewrite the results table, figures and animations of docs/experiments.md, so the
//! document cannot drift from the code.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};
use fluidswarm_experiments::{
    catalog, table, Check, Experiment, Run, Runs, ANIMATION, END_SNAPSHOT,
};
use fluidswarm_scenario::Scenario;

/// Command line of `swarm-launch experiments`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExperimentsArgs {
    /// Only these experiments (ids as in the table: fig20, sim1.1, …; repeatable).
    #[arg(long = "only", value_name = "ID")]
    pub only: Vec<String>,
    /// Where the runs go (one directory per scenario).
    #[arg(long, value_name = "DIR", default_value = "runs/experiments")]
    pub out: PathBuf,
    /// Directory of the scenario files.
    #[arg(long, value_name = "DIR", default_value = "launch/scenarios")]
    pub scenarios: PathBuf,
    /// Rewrite this document's results table (between its markers) and write the figures
    /// and animations next to it into `img/`.
    #[arg(long, value_name = "FILE")]
    pub docs: Option<PathBuf>,
}

/// What `experiments` found: every experiment with its checks.
#[derive(Debug)]
pub struct Outcome {
    pub results: Vec<(Experiment, Vec<Check>)>,
}

impl Outcome {
    /// The checks outside their band, as "experiment: statistic = value not in [lo, hi]".
    pub fn failures(&self) -> Vec<String> {
        self.results
            .iter()
            .flat_map(|(e, cs)| {
                cs.iter().filter(|c| !c.holds()).map(move |c| {
                    format!(
                        "{}: {} = {} not in [{}, {}]",
                        e.id, c.name, c.value, c.lo, c.hi
                    )
                })
            })
            .collect()
    }
}

/// Run the selected experiments; see the module doc.
pub fn run(args: &ExperimentsArgs) -> anyhow::Result<Outcome> {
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
    let mut done: BTreeSet<&str> = BTreeSet::new();
    let mut runs = Runs::new();
    for e in &chosen {
        for s in e.scenarios {
            if done.insert(s) {
                let dir = args.out.join(s);
                run_one(&args.scenarios.join(format!("{s}.toml")), &dir)?;
                runs.insert(s.to_string(), Run::read(&dir)?);
            }
        }
    }
    let mut results = Vec::new();
    for e in chosen {
        let checks = (e.checks)(&runs).with_context(|| format!("experiment {}", e.id))?;
        results.push((e, checks));
    }
    if let Some(doc) = &args.docs {
        write_docs(args, doc, &results)?;
    }
    Ok(Outcome { results })
}

fn run_one(scenario: &Path, dir: &Path) -> anyhow::Result<()> {
    let s = Scenario::load(scenario, &[]).map_err(|e| anyhow!("{e}"))?;
    let name = dir
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("experiment")
        .replace('.', "_");
    crate::inprocess::run(&s, &name, dir, true)
        .with_context(|| format!("running {}", scenario.display()))?;
    Ok(())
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

fn write_docs(
    args: &ExperimentsArgs,
    doc: &Path,
    results: &[(Experiment, Vec<Check>)],
) -> anyhow::Result<()> {
    let img = doc.parent().unwrap_or(Path::new(".")).join("img");
    std::fs::create_dir_all(&img).with_context(|| format!("creating {}", img.display()))?;
    for (e, _) in results {
        if e.figures.is_empty() {
            continue;
        }
        for s in e.scenarios {
            let dir = args.out.join(s);
            if e.figures.iter().any(|f| f.scenario == *s) {
                crate::report::report(&dir, e.at)
                    .with_context(|| format!("drawing the report of {s}"))?;
            }
        }
        for f in e.figures {
            let to = img.join(f.name);
            if f.file == ANIMATION {
                let dir = args.out.join(f.scenario);
                fluidswarm_animate::animate(&dir, &doc_animation(to))
                    .with_context(|| format!("animating {}", f.scenario))?;
                continue;
            }
            let report = args.out.join(f.scenario).join("report");
            let from = if f.file == END_SNAPSHOT {
                last_snapshot(&report)?
            } else {
                report.join(f.file)
            };
            std::fs::copy(&from, &to)
                .with_context(|| format!("copying {} to {}", from.display(), to.display()))?;
        }
    }
    let text =
        std::fs::read_to_string(doc).with_context(|| format!("reading {}", doc.display()))?;
    let out = table::splice(&text, &table::render(results));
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
