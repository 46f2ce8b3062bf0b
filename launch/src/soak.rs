//! `swarm-launch soak SCENARIO --minutes M [--seed N]`: a long realtime run under a
//! seeded random schedule of faults, then a report of what survived.
//!
//! The schedule mixes every fault kind — robots killed (and replaced), robots frozen and
//! thawed, radio loss bursts with extra latency, the ccl-operator and world-sim killed and
//! restarted — one every 15–35 s of sim time. The report (`soak.json`, `soak.md` in the
//! run directory) counts the faults, the panics found in every process log (must be 0),
//! the processes left behind (must be 0), each process's RSS under way and at the end,
//! the coverage dip and recovery time after each fault, and the malformed messages
//! rejected.

use std::path::{Path, PathBuf};

use anyhow::anyhow;
use fluidswarm_bus::Shutdown;
use fluidswarm_scenario::{EventSpec, FaultSpec, Scenario, Service};
use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::{RunArgs, DEFAULT_LISTEN};

#[derive(Debug, Clone, clap::Args)]
pub struct SoakArgs {
    /// Scenario file (TOML); its clock is switched to realtime.
    pub scenario: PathBuf,
    /// Length of the soak in minutes (of sim time = wall time, realtime).
    #[arg(long, default_value_t = 3.0)]
    pub minutes: f64,
    /// Seed of the fault schedule and of the run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Robot count (overrides robots.count).
    #[arg(long)]
    pub robots: Option<u32>,
    /// Run directory (default: runs/soak-<seed>-<unix time>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Override a scenario value, `KEY=VALUE` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// zenoh endpoint world-sim listens on.
    #[arg(long, value_name = "ENDPOINT", default_value = DEFAULT_LISTEN)]
    pub listen: String,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
    /// Directory holding the binaries (default: next to this one).
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
}

/// What happened to coverage after one fault.
#[derive(Debug, Clone, Serialize)]
pub struct Recovery {
    pub t: f64,
    pub fault: String,
    /// Coverage at the last sample before the fault [m²].
    pub before_m2: f64,
    /// Lowest coverage until the next fault [m²].
    pub lowest_m2: f64,
    /// Sim seconds from the fault until coverage is back to 95 % of `before`; None if it
    /// never was before the next fault.
    pub recovery_s: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ProcessRss {
    pub name: String,
    pub start_kb: u64,
    pub end_kb: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct SoakReport {
    pub minutes: f64,
    pub seed: u64,
    pub robots: u32,
    pub faults_injected: u32,
    pub faults_by_kind: std::collections::BTreeMap<String, u32>,
    pub panics: Vec<String>,
    pub orphans: Vec<u32>,
    pub rejected_messages: u64,
    pub end_reason: String,
    pub ticks: u64,
    pub recoveries: Vec<Recovery>,
    pub rss: Vec<ProcessRss>,
}

/// The seeded schedule: faults for swarm-launch, radio bursts as world events.
pub fn schedule(
    seed: u64,
    duration: f64,
    base_radio: (f64, u32),
) -> (Vec<FaultSpec>, Vec<EventSpec>) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut faults = Vec::new();
    let mut events = Vec::new();
    let mut t = 10.0;
    let mut k = 0usize;
    while t < duration - 15.0 {
        // Cycle through the kinds so a short soak still meets every one.
        match k % 5 {
            0 => faults.push(FaultSpec::Kill {
                t,
                robots: vec![],
                fraction: Some(rng.random_range(0.05..0.12)),
                restart_after: Some(3.0),
            }),
            1 => faults.push(FaultSpec::Freeze {
                t,
                robots: vec![],
                fraction: Some(rng.random_range(0.05..0.1)),
                seconds: rng.random_range(1.0..3.0),
            }),
            2 => {
                events.push(EventSpec::Radio {
                    t,
                    loss: Some(rng.random_range(0.3..0.7)),
                    latency_ticks: Some(rng.random_range(2..6)),
                    noise_std: None,
                });
                events.push(EventSpec::Radio {
                    t: t + 5.0,
                    loss: Some(base_radio.0),
                    latency_ticks: Some(base_radio.1),
                    noise_std: None,
                });
            }
            3 => faults.push(FaultSpec::Restart {
                t,
                process: Service::CclOperator,
                seconds: 2.0,
            }),
            _ => faults.push(FaultSpec::Restart {
                t,
                process: Service::WorldSim,
                seconds: 2.0,
            }),
        }
        k += 1;
        t += rng.random_range(15.0..35.0);
    }
    (faults, events)
}

/// A TOML inline value for `--set KEY=VALUE`.
fn toml_value<T: Serialize>(v: &T) -> anyhow::Result<String> {
    let value = toml::Value::try_from(v).map_err(|e| anyhow!("{e}"))?;
    Ok(value.to_string())
}

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// Coverage dip and recovery after each fault, from `metrics.csv` and `faults.csv`.
fn recoveries(dir: &Path, radio: &[EventSpec]) -> Vec<Recovery> {
    let samples: Vec<(f64, f64)> = csv_rows(&dir.join("metrics.csv"))
        .iter()
        .filter_map(|r| Some((r.first()?.parse().ok()?, r.get(3)?.parse().ok()?)))
        .collect();
    let mut hits: Vec<(f64, String)> = csv_rows(&dir.join("faults.csv"))
        .iter()
        .filter_map(|r| {
            let action = r.get(2)?;
            matches!(action.as_str(), "kill" | "freeze" | "down")
                .then(|| Some((r.get(1)?.parse().ok()?, format!("{action} {}", r.get(3)?))))?
        })
        .collect();
    for e in radio {
        if let EventSpec::Radio {
            t,
            loss: Some(loss),
            ..
        } = e
        {
            if *loss > 0.0 {
                hits.push((*t, format!("radio loss {loss:.2}")));
            }
        }
    }
    hits.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = Vec::new();
    for (i, (t, fault)) in hits.iter().enumerate() {
        let until = hits.get(i + 1).map_or(f64::INFINITY, |h| h.0);
        let before = samples.iter().rev().find(|s| s.0 < *t).map_or(0.0, |s| s.1);
        let window: Vec<&(f64, f64)> = samples
            .iter()
            .filter(|s| s.0 >= *t && s.0 < until)
            .collect();
        let lowest = window.iter().map(|s| s.1).fold(before, f64::min);
        let low_at = window.iter().find(|s| s.1 == lowest).map_or(*t, |s| s.0);
        let recovery_s = window
            .iter()
            .find(|s| s.0 >= low_at && s.1 >= 0.95 * before)
            .map(|s| s.0 - t);
        out.push(Recovery {
            t: *t,
            fault: fault.clone(),
            before_m2: before,
            lowest_m2: lowest,
            recovery_s,
        });
    }
    out
}

/// Lines of every log in `dir/logs` that report a panic.
fn panics(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir.join("logs")) else {
        return out;
    };
    for e in entries.flatten() {
        let text = std::fs::read_to_string(e.path()).unwrap_or_default();
        for line in text.lines().filter(|l| l.contains("panicked")) {
            out.push(format!("{}: {line}", e.file_name().to_string_lossy()));
        }
    }
    out
}

/// Processes whose command line names the run directory and that are still there after
/// a grace of 3 s (a process already exiting is not an orphan; a zombie is not running).
async fn orphans(dir: &Path) -> Vec<u32> {
    let mut left = running_with(dir);
    for _ in 0..30 {
        if left.is_empty() {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
        left = running_with(dir);
    }
    left
}

fn zombie(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            s.rsplit_once(')')
                .map(|(_, r)| r.trim_start().starts_with('Z'))
        })
        .unwrap_or(true)
}

/// This process and its ancestors (a `timeout` or shell wrapper names the run directory
/// in its command line too, and is no orphan).
fn ancestors() -> Vec<u32> {
    let mut out = vec![std::process::id()];
    let mut pid = std::process::id();
    while pid > 1 {
        match fluidswarm_procs::parent_pid(pid) {
            Some(p) if p != pid => {
                out.push(p);
                pid = p;
            }
            _ => break,
        }
    }
    out
}

fn running_with(dir: &Path) -> Vec<u32> {
    let needle = dir.display().to_string();
    let mine = ancestors();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| !mine.contains(pid))
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .map(|b| String::from_utf8_lossy(&b).contains(&needle))
                .unwrap_or(false)
        })
        .filter(|&pid| !zombie(pid))
        .collect()
}

pub async fn run(args: SoakArgs, shutdown: Shutdown) -> anyhow::Result<SoakReport> {
    let mut sets = args.set.clone();
    sets.push("clock=\"realtime\"".into());
    let duration = (args.minutes * 60.0).max(20.0);
    sets.push(format!("duration={duration}"));
    if let Some(n) = args.robots {
        sets.push(format!("robots.count={n}"));
    }
    let base = Scenario::load(&args.scenario, &sets).map_err(|e| anyhow!("{e}"))?;
    let (faults, radio) = schedule(
        args.seed,
        duration,
        (base.radio.loss, base.radio.latency_ticks),
    );
    let mut all_faults = base.faults.clone();
    all_faults.extend(faults);
    let mut all_events = base.events.clone();
    all_events.extend(radio.iter().cloned());
    sets.push(format!("faults={}", toml_value(&all_faults)?));
    sets.push(format!("events={}", toml_value(&all_events)?));
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("soak-{}-{secs}", args.seed)));
    let run_args = RunArgs {
        scenario: args.scenario.clone(),
        out: Some(dir.clone()),
        set: sets,
        seed: Some(args.seed),
        listen: args.listen.clone(),
        run: None,
        quiet: args.quiet,
        in_process: false,
        bin_dir: args.bin_dir.clone(),
        no_report: false,
        no_mcap: false,
        at: Vec::new(),
        animate: false,
        start_window: crate::DEFAULT_START_WINDOW,
        view: false,
        view_port: fluidswarm_viewer::DEFAULT_PORT,
        commands: false,
        allow_origin: Vec::new(),
        regions: 1,
        access: Default::default(),
    };
    let (dir, summary) = crate::run(run_args, shutdown).await?;

    let mut by_kind = std::collections::BTreeMap::new();
    let mut injected = 0;
    for row in csv_rows(&dir.join("faults.csv")) {
        if let Some(action) = row.get(2) {
            *by_kind.entry(action.clone()).or_insert(0) += 1;
            injected += 1;
        }
    }
    let radio_bursts = radio
        .iter()
        .filter(|e| matches!(e, EventSpec::Radio { loss: Some(l), .. } if *l > 0.0))
        .count() as u32;
    if radio_bursts > 0 {
        by_kind.insert("radio_burst".into(), radio_bursts);
        injected += radio_bursts;
    }
    let rss = csv_rows(&dir.join("processes.csv"))
        .iter()
        .filter_map(|r| {
            Some(ProcessRss {
                name: r.first()?.clone(),
                start_kb: r.get(2)?.parse().ok()?,
                end_kb: r.get(4)?.parse().ok()?,
            })
        })
        .collect();
    let report = SoakReport {
        minutes: args.minutes,
        seed: args.seed,
        robots: base.robots.count,
        faults_injected: injected,
        faults_by_kind: by_kind,
        panics: panics(&dir),
        orphans: orphans(&dir).await,
        rejected_messages: summary.rejected.values().sum(),
        end_reason: summary.end_reason.clone(),
        ticks: summary.ticks,
        recoveries: recoveries(&dir, &radio),
        rss,
    };
    let json = serde_json::to_string_pretty(&report)?;
    fluidswarm_procs::private::write(&dir.join("soak.json"), json)?;
    fluidswarm_procs::private::write(&dir.join("soak.md"), markdown(&report))?;
    if !args.quiet {
        println!("{}", markdown(&report));
    }
    Ok(report)
}

/// The report as Markdown (docs/reliability.md).
pub fn markdown(r: &SoakReport) -> String {
    let mut s = format!(
        "Soak: {} min, {} robots, seed {} — {} ticks, ended by {}\n\n",
        r.minutes, r.robots, r.seed, r.ticks, r.end_reason
    );
    s.push_str(&format!(
        "- faults injected: {} ({:?})\n- panics: {}\n- orphan processes: {}\n- malformed messages rejected (world-sim): {}\n",
        r.faults_injected,
        r.faults_by_kind,
        r.panics.len(),
        r.orphans.len(),
        r.rejected_messages
    ));
    let (mut n, mut start, mut end, mut max_growth) = (0u64, 0u64, 0u64, 0i64);
    for p in &r.rss {
        if p.name.starts_with("robot-node") {
            n += 1;
            start += p.start_kb;
            end += p.end_kb;
        }
    }
    for p in &r.rss {
        max_growth = max_growth.max(p.end_kb as i64 - p.start_kb as i64);
    }
    if n > 0 {
        s.push_str(&format!(
            "- robot-node RSS: {:.1} MB under way, {:.1} MB at the end (mean of {n}); largest growth of any process {:.1} MB\n",
            start as f64 / n as f64 / 1024.0,
            end as f64 / n as f64 / 1024.0,
            max_growth as f64 / 1024.0
        ));
    }
    for p in r.rss.iter().filter(|p| !p.name.starts_with("robot-node")) {
        s.push_str(&format!(
            "- {} RSS: {:.1} → {:.1} MB\n",
            p.name,
            p.start_kb as f64 / 1024.0,
            p.end_kb as f64 / 1024.0
        ));
    }
    s.push_str("\n| t (s) | fault | coverage before (m²) | lowest (m²) | recovered after (s) |\n| ---: | --- | ---: | ---: | ---: |\n");
    for rec in &r.recoveries {
        s.push_str(&format!(
            "| {:.1} | {} | {:.1} | {:.1} | {} |\n",
            rec.t,
            rec.fault,
            rec.before_m2,
            rec.lowest_m2,
            rec.recovery_s
                .map_or("not before the next fault".to_string(), |x| format!(
                    "{x:.1}"
                ))
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wrapper_naming_the_run_directory_is_no_orphan() {
        let me = std::process::id();
        let a = ancestors();
        assert_eq!(a[0], me);
        assert!(a.len() >= 2, "the test runner has a parent: {a:?}");
    }

    #[test]
    fn the_schedule_is_seeded_and_meets_every_kind() {
        let (f1, e1) = schedule(3, 180.0, (0.0, 0));
        let (f2, e2) = schedule(3, 180.0, (0.0, 0));
        assert_eq!(f1, f2);
        assert_eq!(e1, e2);
        let (f3, _) = schedule(4, 180.0, (0.0, 0));
        assert_ne!(f1, f3);
        let kinds: std::collections::BTreeSet<&str> = f1.iter().map(|f| f.kind()).collect();
        assert!(kinds.contains("kill") && kinds.contains("freeze") && kinds.contains("restart"));
        assert!(f1.iter().any(|f| matches!(
            f,
            FaultSpec::Restart {
                process: Service::WorldSim,
                ..
            }
        )));
        assert!(!e1.is_empty(), "a radio burst");
        assert!(f1.iter().all(|f| f.t() >= 10.0 && f.t() < 165.0));
    }
}
