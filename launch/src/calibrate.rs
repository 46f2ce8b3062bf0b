//! `swarm-launch calibrate SCENARIO --target ROW --grid KEY=V1,V2,… [--seeds 1-5] [--write]`:
//! choose a value the thesis leaves open on one row of the experiments' catalog, in the
//! open ([`fluidswarm_experiments::calibration`]).
//!
//! 1. The experiment is the catalog's one whose scenarios hold SCENARIO (by file stem; the
//!    one that runs it alone when several hold it, else the one it is the first scenario
//!    of, or `--experiment`); ROW is one
//!    of its rows, by its statistic's name or its index. Every grid point, every control
//!    scenario and the row are checked before the first run starts.
//! 2. Every grid value runs SCENARIO over the seeds; the experiment's other scenarios (its
//!    controls, found beside SCENARIO) run once per seed as committed. All in-process and
//!    in parallel ([`crate::batch`]), under `--out`.
//! 3. The experiment's checks are evaluated at every grid value. The value chosen is the
//!    one whose target mean over the seeds lies nearest the band's centre, in half-widths
//!    of the band (ties: more seeds in the band, then grid order;
//!    [`calibration::choose`]). Every other row is held out: printed, never looked at.
//! 4. `--write` sets the value in SCENARIO (its comments kept) and records a
//!    `[[calibration]]` entry ([`fluidswarm_scenario::calibration`]) under a comment that
//!    states the target, grid, seeds, the result per grid value and the command that
//!    reproduces it. `swarm-launch experiments --docs` lists it and marks the rows.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};
use fluidswarm_experiments::calibration::{self, num, Calibrated};
use fluidswarm_experiments::{catalog, Experiment, Row};
use fluidswarm_scenario::{Calibration, GridPoint, Scenario};

use crate::batch::{Job, Seeds};
use crate::sweep::{parse_axis, point_name, Axis};

/// Command line of `swarm-launch calibrate`.
#[derive(Debug, Clone, clap::Args)]
pub struct CalibrateArgs {
    /// The scenario file whose key is calibrated (a scenario of the catalog; its
    /// experiment's other scenarios are read from the same directory).
    pub scenario: PathBuf,
    /// The one row the value is chosen on: its statistic as the results table names it,
    /// or its index in the experiment (from 0).
    #[arg(long, value_name = "ROW")]
    pub target: String,
    /// The key and the values it takes (`ccl.deployment.period=0.2,0.3,0.4`); at least two.
    #[arg(long, value_name = "KEY=V1,V2,…")]
    pub grid: String,
    /// The seeds of every grid value (`1-5`, `1,3,7`).
    #[arg(long, value_name = "LIST", default_value = "1-5")]
    pub seeds: Seeds,
    /// The experiment (id, as `experiments --only` takes it) when SCENARIO runs in
    /// several; default: the one that runs it alone, else the one it is the first of.
    #[arg(long, value_name = "ID")]
    pub experiment: Option<String>,
    /// Write the chosen value and its `[[calibration]]` entry into SCENARIO.
    #[arg(long)]
    pub write: bool,
    /// Where the runs go (`DIR/<grid point>/<scenario>/seed-<n>`, controls in
    /// `DIR/<scenario>/seed-<n>`).
    #[arg(long, value_name = "DIR", default_value = "runs/calibrate")]
    pub out: PathBuf,
    /// Runs at once (default: the machine's cores).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// What a calibration found.
#[derive(Debug)]
pub struct Outcome {
    pub experiment: Experiment,
    /// The target row's index in the experiment's rows.
    pub target: usize,
    /// The calibrated key and its grid values, as given.
    pub key: String,
    pub values: Vec<String>,
    /// The experiment's rows at each grid value, in grid order.
    pub rows: Vec<Vec<Row>>,
    /// The grid value chosen (an index into `values`).
    pub chosen: usize,
    /// The entry written (or that `--write` would write).
    pub entry: Calibration,
}

/// The scenario name of a scenario file: its stem.
fn stem(path: &Path) -> anyhow::Result<String> {
    path.file_stem()
        .and_then(|s| s.to_str())
        .map(str::to_string)
        .ok_or_else(|| anyhow!("{}: not a scenario file name", path.display()))
}

/// The experiment SCENARIO `name` is calibrated for; see the module doc.
pub fn experiment_of(name: &str, wanted: Option<&str>) -> anyhow::Result<Experiment> {
    let all = catalog();
    let holding: Vec<&Experiment> = all.iter().filter(|e| e.scenarios.contains(&name)).collect();
    let ids = |es: &[&Experiment]| es.iter().map(|e| e.id).collect::<Vec<_>>().join(", ");
    if holding.is_empty() {
        bail!("scenario `{name}` is in no experiment of the catalog: calibrate a scenario of docs/experiments.md's table");
    }
    if let Some(id) = wanted {
        return holding
            .iter()
            .find(|e| e.id == id)
            .map(|e| (*e).clone())
            .ok_or_else(|| {
                anyhow!(
                    "--experiment {id}: not an experiment that runs `{name}`; those are {}",
                    ids(&holding)
                )
            });
    }
    if let [one] = holding[..] {
        return Ok(one.clone());
    }
    let alone = holding.iter().copied().filter(|e| e.scenarios == [name]);
    let first = holding
        .iter()
        .copied()
        .filter(|e| e.scenarios.first() == Some(&name));
    let alone: Vec<&Experiment> = alone.collect();
    let first: Vec<&Experiment> = first.collect();
    match (&alone[..], &first[..]) {
        ([one], _) | ([], [one]) => Ok((*one).clone()),
        _ => bail!(
            "scenario `{name}` runs in several experiments ({}): name one with --experiment",
            ids(&holding)
        ),
    }
}

/// A `KEY=VALUE` with the value quoted for a shell when it needs it.
fn shell_word(s: &str) -> String {
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || "._-=,/:".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// The seeds as `--seeds` takes them (`1-5`, or a list).
fn seeds_arg(seeds: &[u64]) -> String {
    fluidswarm_experiments::table::seed_list(seeds, "-", ",")
}

/// A calibration checked and laid out, before any run.
#[derive(Debug)]
pub struct Plan {
    pub experiment: Experiment,
    /// The scenario's name (its file stem) and the experiment's row names.
    pub name: String,
    pub names: Vec<String>,
    pub target: usize,
    pub axis: Axis,
    /// Every run: the controls on each seed, then SCENARIO at each grid value.
    pub jobs: Vec<Job>,
}

impl Plan {
    /// The run directory of `scenario` on `seed` at grid value `v` (the controls have one
    /// for every value).
    pub fn dir(&self, out: &Path, v: &str, scenario: &str, seed: u64) -> PathBuf {
        let seed_dir = format!("seed-{seed}");
        if scenario == self.name {
            out.join(point_name(&[(self.axis.key.clone(), v.to_string())]))
                .join(scenario)
                .join(seed_dir)
        } else {
            out.join(scenario).join(seed_dir)
        }
    }
}

/// Check everything a calibration needs and lay out its runs; nothing runs yet. Refuses a
/// grid of fewer than two values, a scenario of no experiment, an unknown row, a key or
/// value the scenario does not take, and a control that does not load.
pub fn plan(args: &CalibrateArgs) -> anyhow::Result<Plan> {
    let axis = parse_axis(&args.grid).map_err(|e| anyhow!(e))?;
    if axis.values.len() < 2 {
        bail!(
            "--grid `{}`: a calibration needs at least two values",
            args.grid
        );
    }
    let name = stem(&args.scenario)?;
    let e = experiment_of(&name, args.experiment.as_deref())?;
    let header: Vec<&str> = fluidswarm_protocol::METRICS_CSV_HEADER.split(',').collect();
    let names = calibration::row_names(&e, &header)?;
    let target = calibration::find_row(&names, &args.target, e.id)?;
    let dir_of = args.scenario.parent().unwrap_or(Path::new("."));
    let controls: Vec<&str> = e.scenarios.iter().copied().filter(|s| *s != name).collect();
    for c in &controls {
        let s = Scenario::load(&dir_of.join(format!("{c}.toml")), &[])
            .map_err(|err| anyhow!("control scenario `{c}` of {}: {err}", e.id))?;
        crate::inprocess::supported(&s)?;
    }
    let key = axis.key.clone();
    let set = |v: &str| format!("{key}={v}");
    for v in &axis.values {
        let s = Scenario::load(&args.scenario, &[set(v)])
            .map_err(|err| anyhow!("--grid {}: {err}", set(v)))?;
        crate::inprocess::supported(&s)?;
    }
    let mut plan = Plan {
        experiment: e,
        name,
        names,
        target,
        axis,
        jobs: Vec::new(),
    };
    let mut jobs = Vec::new();
    for &seed in &args.seeds.0 {
        for c in &controls {
            jobs.push(Job {
                scenario: dir_of.join(format!("{c}.toml")),
                overrides: Vec::new(),
                seed,
                dir: plan.dir(&args.out, "", c, seed),
                mcap: false,
            });
        }
        for v in &plan.axis.values {
            jobs.push(Job {
                scenario: args.scenario.clone(),
                overrides: vec![set(v)],
                seed,
                dir: plan.dir(&args.out, v, &plan.name, seed),
                mcap: false,
            });
        }
    }
    plan.jobs = jobs;
    Ok(plan)
}

/// Run the calibration; see the module doc.
pub fn run(args: &CalibrateArgs) -> anyhow::Result<Outcome> {
    let plan = plan(args)?;
    let threads = args.threads.unwrap_or_else(crate::batch::default_threads);
    for (job, r) in plan
        .jobs
        .iter()
        .zip(crate::batch::run_all(&plan.jobs, threads, args.quiet))
    {
        r.with_context(|| format!("{} (seed {})", job.dir.display(), job.seed))?;
    }
    let Plan {
        experiment: e,
        names,
        target,
        axis,
        ..
    } = &plan;
    let target = *target;
    let mut rows = Vec::new();
    for v in &axis.values {
        let r = calibration::evaluate(e, &args.seeds.0, |s, seed| plan.dir(&args.out, v, s, seed))?;
        let got = r.get(target).map(|r| r.check.name.as_str());
        if got != Some(names[target].as_str()) {
            bail!(
                "experiment {} gave row {target} as {got:?} where its rows listed `{}`: its checks depend on the run",
                e.id,
                names[target]
            );
        }
        rows.push(r);
    }
    let t = |r: &[Row]| r[target].clone();
    let band = [rows[0][target].check.lo, rows[0][target].check.hi];
    let points: Vec<(f64, u32)> = rows
        .iter()
        .map(|r| (t(r).summary().0, t(r).held() as u32))
        .collect();
    let chosen = calibration::choose(&points, band).ok_or_else(|| anyhow!("an empty grid"))?;

    let mut command = format!(
        "swarm-launch calibrate {} --target {} --grid {} --seeds {}",
        shell_word(&args.scenario.display().to_string()),
        shell_word(&names[target]),
        shell_word(&format!("{}={}", axis.key, axis.values.join(","))),
        seeds_arg(&args.seeds.0)
    );
    if let Some(id) = &args.experiment {
        command.push_str(&format!(" --experiment {id}"));
    }
    command.push_str(" --write");
    let value = |v: &str| fluidswarm_scenario::overrides::parse_value(v);
    let entry = Calibration {
        key: axis.key.clone(),
        experiment: e.id.to_string(),
        target: names[target].clone(),
        band,
        seeds: args.seeds.0.clone(),
        value: value(&axis.values[chosen]),
        command,
        grid: axis
            .values
            .iter()
            .zip(&rows)
            .map(|(v, r)| {
                let (mean, min, max) = t(r).summary();
                GridPoint {
                    value: value(v),
                    mean,
                    min,
                    max,
                    in_band: t(r).held() as u32,
                }
            })
            .collect(),
    };
    let outcome = Outcome {
        experiment: e.clone(),
        target,
        key: axis.key.clone(),
        values: axis.values.clone(),
        rows,
        chosen,
        entry,
    };
    if args.write {
        write(&args.scenario, &outcome.entry)?;
    }
    Ok(outcome)
}

/// The printed result: the target per grid value, then every held-out row per grid value.
pub fn table(o: &Outcome) -> String {
    let n = o.entry.seeds.len();
    let tr = &o.rows[0][o.target].check;
    let mut s = format!(
        "{}: `{}` chosen on the row `{}` (band [{}, {}]) over {n} seeds\n\n{:<14} {:>10} {:>10} {:>10} {:>8} {:>9}\n",
        o.experiment.id,
        o.key,
        tr.name,
        num(tr.lo),
        num(tr.hi),
        "value",
        "mean",
        "min",
        "max",
        "in band",
        "distance"
    );
    for (i, g) in o.entry.grid.iter().enumerate() {
        let mark = if i == o.chosen { " ← chosen" } else { "" };
        s.push_str(&format!(
            "{:<14} {:>10} {:>10} {:>10} {:>8} {:>9.2}{mark}\n",
            o.values[i],
            num(g.mean),
            num(g.min),
            num(g.max),
            format!("{}/{n}", g.in_band),
            calibration::distance(g.mean, o.entry.band)
        ));
    }
    s.push_str("\nheld out (mean over the seeds, seeds in band), per value:\n");
    for (j, r) in o.rows[0].iter().enumerate() {
        if j == o.target {
            continue;
        }
        s.push_str(&format!(
            "  {} [band {}, {}]\n   ",
            r.check.name,
            num(r.check.lo),
            num(r.check.hi)
        ));
        for (i, rows) in o.rows.iter().enumerate() {
            let row = &rows[j];
            s.push_str(&format!(
                " {}: {} ({}/{n})",
                o.values[i],
                num(row.summary().0),
                row.held()
            ));
        }
        s.push('\n');
    }
    s
}

/// `text` as `# ` lines of at most about `width` characters.
fn comment_lines(text: &str, width: usize) -> String {
    let mut out = String::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        if !line.is_empty() && line.len() + 1 + word.len() > width {
            out.push_str(&format!("# {line}\n"));
            line.clear();
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        out.push_str(&format!("# {line}\n"));
    }
    out
}

/// A number as short as it reads: whole numbers without decimals, others to 3 places.
fn short(x: f64) -> String {
    if x.is_finite() && x == x.round() && x.abs() < 1e15 {
        format!("{x:.0}")
    } else if x.is_finite() {
        let t = format!("{x:.3}");
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{x}")
    }
}

/// The comment written above a `[[calibration]]` entry: what was calibrated, on which row,
/// over what, what each value gave, and how to reproduce it.
fn comment(c: &Calibration) -> String {
    let n = c.seeds.len();
    let mut s = String::from("\n");
    s.push_str(&comment_lines(
        &format!(
            "Calibrated, not given by the thesis: `{}` was chosen on ONE row of experiment {}, \
             \"{}\" (band [{}, {}]), over seeds {}: the value whose mean over the seeds lies \
             nearest the band's centre, in half-widths of the band (ties: more seeds in the \
             band). Every other row is held out (docs/experiments.md, \"Calibrated parameters\").",
            c.key,
            c.experiment,
            c.target,
            short(c.band[0]),
            short(c.band[1]),
            seeds_arg(&c.seeds)
        ),
        88,
    ));
    s.push_str("#   value        mean [min, max]        in band  distance\n");
    for g in &c.grid {
        let chosen = if fluidswarm_scenario::calibration::same_value(&g.value, &c.value) {
            "  chosen"
        } else {
            ""
        };
        s.push_str(&format!(
            "#   {:<12} {:<22} {:>7}  {:>8.2}{chosen}\n",
            g.value.to_string(),
            format!("{} [{}, {}]", short(g.mean), short(g.min), short(g.max)),
            format!("{}/{n}", g.in_band),
            calibration::distance(g.mean, c.band)
        ));
    }
    s.push_str(&format!("# Reproduce:\n#   {}\n", c.command));
    s
}

/// `c` as the text of one `[[calibration]]` entry, its comment above it, one grid value
/// per line so the entry reads as the comment's table.
fn entry_text(c: &Calibration) -> String {
    use toml::Value;
    let st = |s: &str| Value::String(s.to_string()).to_string();
    let f = |x: f64| Value::Float(x).to_string();
    let seeds: Vec<String> = c.seeds.iter().map(u64::to_string).collect();
    let grid: Vec<String> = c
        .grid
        .iter()
        .map(|g| {
            format!(
                "    {{ value = {}, mean = {}, min = {}, max = {}, in_band = {} }},\n",
                g.value,
                f(g.mean),
                f(g.min),
                f(g.max),
                g.in_band
            )
        })
        .collect();
    format!(
        "{}[[calibration]]\nkey = {}\nexperiment = {}\ntarget = {}\nband = [{}, {}]\n\
         seeds = [{}]\nvalue = {}\ncommand = {}\ngrid = [\n{}]\n",
        comment(c),
        st(&c.key),
        st(&c.experiment),
        st(&c.target),
        f(c.band[0]),
        f(c.band[1]),
        seeds.join(", "),
        c.value,
        st(&c.command),
        grid.concat()
    )
}

/// Write `c.value` at `c.key` into the scenario file `path` (its comments kept) and
/// replace any `[[calibration]]` entry of the same key by `c`; the file must load after.
pub fn write(path: &Path, c: &Calibration) -> anyhow::Result<()> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let out = written(&text, c)?;
    let base = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let base = std::path::absolute(base).unwrap_or_else(|_| base.to_path_buf());
    Scenario::from_toml_str(&out, &base, &path.display().to_string(), &[])
        .map_err(|e| anyhow!("the calibrated scenario would not load: {e}"))?;
    std::fs::write(path, out).with_context(|| format!("writing {}", path.display()))
}

/// `text` with `c` written into it; see [`write`].
fn written(text: &str, c: &Calibration) -> anyhow::Result<String> {
    use toml_edit::{DocumentMut, Item};
    let mut doc: DocumentMut = text
        .parse()
        .map_err(|e| anyhow!("the scenario is not valid TOML: {e}"))?;
    let mut new: toml_edit::Value = format!("v = {}", c.value)
        .parse::<DocumentMut>()
        .ok()
        .and_then(|d| d.get("v").and_then(Item::as_value).cloned())
        .ok_or_else(|| anyhow!("{} is not a TOML value", c.value))?;
    let segs: Vec<&str> = c.key.split('.').collect();
    if segs.iter().any(|s| s.parse::<usize>().is_ok()) {
        bail!(
            "`{}` lies in an array: set it in the file by hand (calibrate writes table keys only)",
            c.key
        );
    }
    let (last, parents) = segs.split_last().ok_or_else(|| anyhow!("an empty key"))?;
    let mut cur: &mut Item = doc.as_item_mut();
    for seg in parents {
        let table = cur
            .as_table_like_mut()
            .ok_or_else(|| anyhow!("`{}`: `{seg}` is not in a table", c.key))?;
        if table.get(seg).is_none() {
            table.insert(seg, Item::Table(toml_edit::Table::new()));
        }
        cur = table
            .get_mut(seg)
            .ok_or_else(|| anyhow!("`{}`: cannot reach `{seg}`", c.key))?;
    }
    let table = cur
        .as_table_like_mut()
        .ok_or_else(|| anyhow!("`{}`: its parent is not a table", c.key))?;
    match table.get_mut(last) {
        // In place, so the key keeps the comment above it and the value its own.
        Some(Item::Value(old)) => {
            *new.decor_mut() = old.decor().clone();
            *old = new;
        }
        _ => {
            table.insert(last, Item::Value(new));
        }
    }
    finish(doc, c)
}

/// `doc` without an earlier entry of `c.key`, then `c` appended.
fn finish(mut doc: toml_edit::DocumentMut, c: &Calibration) -> anyhow::Result<String> {
    if let Some(arr) = doc
        .get_mut("calibration")
        .and_then(toml_edit::Item::as_array_of_tables_mut)
    {
        let mut i = 0;
        while i < arr.len() {
            let same = arr
                .get(i)
                .and_then(|t| t.get("key"))
                .and_then(toml_edit::Item::as_str)
                == Some(c.key.as_str());
            if same {
                arr.remove(i);
            } else {
                i += 1;
            }
        }
        if arr.is_empty() {
            doc.remove("calibration");
        }
    }
    let mut out = doc.to_string();
    if !out.ends_with('\n') {
        out.push('\n');
    }
    out.push_str(&entry_text(c));
    Ok(out)
}

/// Every `[[calibration]]` of the scenarios of `experiments` (files in `dir`), checked
/// against the catalog's rows in `results`: its experiment must be one of them, its
/// target one of that experiment's rows, with the band it was calibrated on.
pub fn calibrations(
    dir: &Path,
    results: &[(Experiment, Vec<Row>)],
) -> anyhow::Result<Vec<Calibrated>> {
    let mut names: Vec<&str> = results
        .iter()
        .flat_map(|(e, _)| e.scenarios.iter().copied())
        .collect();
    names.sort_unstable();
    names.dedup();
    let mut out = Vec::new();
    for name in names {
        let path = dir.join(format!("{name}.toml"));
        let s = Scenario::load(&path, &[]).map_err(|e| anyhow!("{e}"))?;
        for c in s.calibration {
            let Some((_, rows)) = results.iter().find(|(e, _)| e.id == c.experiment) else {
                // Its experiment was not run (`--only`): nothing to show it against.
                continue;
            };
            let Some(row) = rows.iter().find(|r| r.check.name == c.target) else {
                bail!(
                    "{}: the calibration of `{}` targets the row `{}`, which experiment {} no longer has: calibrate again",
                    path.display(),
                    c.key,
                    c.target,
                    c.experiment
                );
            };
            if [row.check.lo, row.check.hi] != c.band {
                bail!(
                    "{}: the calibration of `{}` was made on the band {:?} of `{}`, which is now [{}, {}]: a band never moves; calibrate again if the catalog was corrected",
                    path.display(),
                    c.key,
                    c.band,
                    c.target,
                    row.check.lo,
                    row.check.hi
                );
            }
            out.push(Calibrated {
                scenario: name.to_string(),
                key: c.key.clone(),
                value: c.value.to_string(),
                experiment: c.experiment.clone(),
                target: c.target.clone(),
                band: c.band,
                seeds: c.seeds.clone(),
                grid: c
                    .grid
                    .iter()
                    .map(|g| (g.value.to_string(), g.mean, g.min, g.max, g.in_band))
                    .collect(),
                command: c.command.clone(),
            });
        }
    }
    Ok(out)
}

/// The results marked by their calibrations and the section of calibrated parameters,
/// for [`crate::experiments`]'s document.
pub fn docs(
    dir: &Path,
    results: &[(Experiment, Vec<Row>)],
) -> anyhow::Result<(calibration::Results, String)> {
    let c = calibrations(dir, results)?;
    Ok((
        calibration::mark(results, &c),
        calibration::section(results, &c),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(name: &str) -> PathBuf {
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios"))
            .join(format!("{name}.toml"))
    }

    fn args(scenario: PathBuf, target: &str, grid: &str, out: &Path) -> CalibrateArgs {
        CalibrateArgs {
            scenario,
            target: target.into(),
            grid: grid.into(),
            seeds: Seeds(vec![1, 2]),
            experiment: None,
            write: false,
            out: out.to_path_buf(),
            threads: Some(2),
            quiet: true,
        }
    }

    fn refused(a: &CalibrateArgs) -> String {
        format!("{:#}", plan(a).expect_err("refused"))
    }

    #[test]
    fn bad_input_is_refused_by_name_before_any_run_and_good_input_is_planned() {
        let out = std::env::temp_dir().join(format!("fluidswarm-cal-plan-{}", std::process::id()));
        let nodes = "nodes in the room at the end";
        let good = args(
            scenario("sim1.1-deployment"),
            nodes,
            "ccl.deployment.period=0.3,0.4",
            &out,
        );
        // The positive control: the same command with valid input is planned.
        let p = plan(&good).expect("a valid calibration");
        assert_eq!(
            p.experiment.id, "sim1.1",
            "the experiment that runs it alone"
        );
        assert_eq!(p.names[p.target], nodes);
        assert_eq!(p.jobs.len(), 2 * 2, "two values on two seeds, no control");
        assert!(p.jobs[0].overrides == ["ccl.deployment.period=0.3"]);
        let by_index = CalibrateArgs {
            target: "0".into(),
            ..good.clone()
        };
        assert_eq!(plan(&by_index).expect("by index").target, 0);
        // Sim 1.2 runs Sim 1.1 as its control: named, it is that experiment's calibration.
        let sim12 = CalibrateArgs {
            experiment: Some("sim1.2".into()),
            ..good.clone()
        };
        let p12 = plan(&sim12).expect("sim1.2 holds sim1.1-deployment");
        assert_eq!(
            p12.jobs.len(),
            2 * 2 + 2,
            "its control sim1.2 once per seed"
        );
        // A scenario with its control: the control runs once per seed, at its default.
        let rd16 = args(
            scenario("fig16-spread-rd1.6"),
            "mean speed at the end [m/s]",
            "fluid.gas_constant=1,2",
            &out,
        );
        let p = plan(&rd16).expect("fig16-rd1.6");
        let ctrl: Vec<&Job> = p.jobs.iter().filter(|j| j.overrides.is_empty()).collect();
        assert_eq!(ctrl.len(), 2);
        assert!(ctrl[0].scenario.ends_with("fig16-spread-rd1.0.toml"));

        let e = refused(&CalibrateArgs {
            target: "nodes in the room".into(),
            ..good.clone()
        });
        assert!(
            e.contains("no row `nodes in the room`")
                && e.contains("0: nodes in the room at the end"),
            "{e}"
        );
        let e = refused(&CalibrateArgs {
            grid: "ccl.deployment.perod=0.3,0.4".into(),
            ..good.clone()
        });
        assert!(e.contains("perod"), "{e}");
        let e = refused(&CalibrateArgs {
            grid: "ccl.deployment.period=0.3,-1".into(),
            ..good.clone()
        });
        assert!(e.contains("ccl.deployment.period=-1"), "{e}");
        let e = refused(&CalibrateArgs {
            grid: "ccl.deployment.period=0.3".into(),
            ..good.clone()
        });
        assert!(e.contains("at least two values"), "{e}");
        let e = refused(&args(
            scenario("spread"),
            nodes,
            "fluid.gas_constant=1,2",
            &out,
        ));
        assert!(e.contains("`spread` is in no experiment"), "{e}");
        let e = refused(&CalibrateArgs {
            experiment: Some("fig20".into()),
            ..good.clone()
        });
        assert!(
            e.contains("--experiment fig20") && e.contains("sim1.2"),
            "{e}"
        );
        // Its control is looked for beside it: a copy alone in a directory has none.
        let alone =
            std::env::temp_dir().join(format!("fluidswarm-cal-alone-{}", std::process::id()));
        std::fs::create_dir_all(&alone).expect("tmp");
        let copy = alone.join("fig16-spread-rd1.6.toml");
        std::fs::copy(scenario("fig16-spread-rd1.6"), &copy).expect("copy");
        let e = refused(&args(copy, "0", "fluid.gas_constant=1,2", &out));
        assert!(e.contains("control scenario `fig16-spread-rd1.0`"), "{e}");
        let _ = std::fs::remove_dir_all(&alone);
        assert!(!out.exists(), "nothing ran");
    }

    fn entry(value: f64) -> Calibration {
        let g = |v: f64, mean: f64| GridPoint {
            value: toml::Value::Float(v),
            mean,
            min: mean - 1.0,
            max: mean + 1.0,
            in_band: 1,
        };
        Calibration {
            key: "fluid.gas_constant".into(),
            experiment: "x".into(),
            target: "a \"quoted\" row".into(),
            band: [1.0, 2.0],
            seeds: vec![1],
            value: toml::Value::Float(value),
            command: "swarm-launch calibrate x.toml --target 'a row' --write".into(),
            grid: vec![g(2.0, 1.5), g(4.0, 9.0)],
        }
    }

    const TEXT: &str = "duration = 1.0\n[world]\nbounds = [0.0, 0.0, 10.0, 10.0]\n\
        [robots]\ncount = 1\nplacement = { kind = \"list\", points = [[1.0, 1.0]] }\n\
        [fluid]\n# the gas constant R of (37)\ngas_constant = 5.0 # Table 5\n";

    fn load(text: &str) -> Scenario {
        Scenario::from_toml_str(text, Path::new("."), "x.toml", &[]).expect("loads")
    }

    #[test]
    fn write_sets_the_value_in_place_and_replaces_the_entry_of_its_key() {
        let once = written(TEXT, &entry(2.0)).expect("written");
        assert!(
            once.contains("# the gas constant R of (37)\ngas_constant = 2.0 # Table 5\n"),
            "{once}"
        );
        assert!(
            once.contains("# Calibrated, not given by the thesis: `fluid.gas_constant`"),
            "{once}"
        );
        assert!(once.contains("2.0          1.5 [0.5, 2.5]"), "{once}");
        let s = load(&once);
        assert_eq!(s.fluid.gas_constant, 2.0);
        assert_eq!(s.calibration, vec![entry(2.0)]);
        // Again with another choice: one entry, the new one, and its value.
        let twice = written(&once, &entry(4.0)).expect("written again");
        assert_eq!(twice.matches("[[calibration]]").count(), 1, "{twice}");
        assert_eq!(
            twice.matches("# Calibrated, not given").count(),
            1,
            "{twice}"
        );
        let s = load(&twice);
        assert_eq!(s.fluid.gas_constant, 4.0);
        assert_eq!(s.calibration, vec![entry(4.0)]);
        // A key the file does not write yet is added to its table.
        let visc = Calibration {
            key: "fluid.viscosity".into(),
            ..entry(2.0)
        };
        let added = load(&written(&twice, &visc).expect("added"));
        assert_eq!(added.fluid.viscosity, 2.0);
        assert_eq!(added.calibration.len(), 2);
        // A key inside an array is refused with its name.
        let arr = Calibration {
            key: "world.obstacles.0.radius".into(),
            ..entry(2.0)
        };
        let e = format!("{:#}", written(TEXT, &arr).expect_err("an array"));
        assert!(e.contains("world.obstacles.0.radius"), "{e}");
    }

    #[test]
    fn a_calibration_runs_the_grid_picks_the_value_nearest_the_band_and_writes_it() {
        let tmp = std::env::temp_dir().join(format!("fluidswarm-cal-run-{}", std::process::id()));
        std::fs::create_dir_all(&tmp).expect("tmp");
        let file = tmp.join("fig16-spread-rd1.0.toml");
        std::fs::copy(scenario("fig16-spread-rd1.0"), &file).expect("copy");
        let row = "mean separation of robots within R_c at the end [m]";
        let a = CalibrateArgs {
            seeds: Seeds(vec![1]),
            write: true,
            ..args(
                file.clone(),
                row,
                "fluid.deployment_radius=0.5,1.0",
                &tmp.join("runs"),
            )
        };
        let o = run(&a).expect("calibrated");
        assert_eq!(o.experiment.id, "fig16-rd1.0");
        assert_eq!(o.rows.len(), 2);
        assert!(!o.rows[0].is_empty());
        // R_d = 1.0 spreads to the thesis's 1.43 m; R_d = 0.5 stays far denser.
        let sep = |i: usize| o.entry.grid[i].mean;
        assert!(sep(0) < 1.2 && sep(1) > 1.3, "{:?}", o.entry.grid);
        assert_eq!(o.values[o.chosen], "1.0");
        let t = table(&o);
        assert!(t.contains("← chosen") && t.contains("held out"), "{t}");
        let s = Scenario::load(&file, &[]).expect("the written file loads");
        assert_eq!(s.fluid.deployment_radius, 1.0);
        assert_eq!(s.calibration.len(), 1);
        assert_eq!(s.calibration[0].target, row);
        assert!(s.calibration[0]
            .command
            .contains("--grid fluid.deployment_radius=0.5,1.0 --seeds 1"));
        let _ = std::fs::remove_dir_all(&tmp);
    }
}

#[cfg(test)]
mod docs_tests {
    use super::*;
    use fluidswarm_experiments::Check;

    /// A scenarios directory with fig16-spread-rd1.0 calibrated on `band`.
    fn scenarios_with(band: [f64; 2], target: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "fluidswarm-cal-docs-{}-{}",
            std::process::id(),
            band[0]
        ));
        std::fs::create_dir_all(&dir).expect("tmp");
        let src = PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scenarios/fig16-spread-rd1.0.toml"
        ));
        let text = std::fs::read_to_string(src).expect("scenario");
        let c = Calibration {
            key: "fluid.gas_constant".into(),
            experiment: "fig16-rd1.0".into(),
            target: target.into(),
            band,
            seeds: vec![1, 2],
            value: toml::Value::Float(2.0),
            command: "swarm-launch calibrate fig16-spread-rd1.0.toml --write".into(),
            grid: vec![GridPoint {
                value: toml::Value::Float(2.0),
                mean: 1.4,
                min: 1.3,
                max: 1.5,
                in_band: 2,
            }],
        };
        let text = written(&text, &c).expect("written");
        std::fs::write(dir.join("fig16-spread-rd1.0.toml"), text).expect("write");
        dir
    }

    fn results(band: [f64; 2]) -> calibration::Results {
        let e = catalog()
            .into_iter()
            .find(|e| e.id == "fig16-rd1.0")
            .expect("fig16-rd1.0");
        let row = |name: &str| Row {
            check: Check::new(name, "t", 1.4, band[0], band[1]),
            values: vec![(1, 1.4), (2, 1.45)],
        };
        vec![(e, vec![row("sep"), row("speed")])]
    }

    #[test]
    fn the_docs_list_a_calibration_only_while_its_row_keeps_its_band() {
        let band = [1.287, 1.573];
        let dir = scenarios_with(band, "sep");
        // The positive control: the row is there with the band it was chosen on.
        let c = calibrations(&dir, &results(band)).expect("listed");
        assert_eq!(c.len(), 1);
        assert_eq!(
            (c[0].key.as_str(), c[0].value.as_str()),
            ("fluid.gas_constant", "2.0")
        );
        let (marked, section) = docs(&dir, &results(band)).expect("docs");
        assert!(
            marked[0].1[0].check.name.contains("calibration target"),
            "{marked:?}"
        );
        assert!(marked[0].1[1].check.name.contains("held out"), "{marked:?}");
        assert!(
            section.contains("### `fluid.gas_constant` = 2.0 in `fig16-spread-rd1.0`"),
            "{section}"
        );
        // The band moved: refused.
        let e = format!(
            "{:#}",
            calibrations(&dir, &results([1.0, 2.0])).expect_err("moved")
        );
        assert!(e.contains("a band never moves"), "{e}");
        // The row is gone: refused.
        let gone = scenarios_with([1.288, 1.573], "no such row");
        let e = format!(
            "{:#}",
            calibrations(&gone, &results([1.288, 1.573])).expect_err("gone")
        );
        assert!(e.contains("no longer has"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_dir_all(&gone);
    }
}
