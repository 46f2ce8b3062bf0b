//! The fault injector: turns a scenario's `[[faults]]` into actions on the processes of a
//! run at the sim times they name, and writes what it did to `faults.csv`.
//!
//! The injector only decides (which robots, when); the run loop carries the actions out,
//! since it owns the processes and knows how to start world-sim and the CCL again.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use fluidswarm_scenario::{FaultSpec, Service};
use rand::seq::index::sample;
use rand::SeedableRng;

/// What the run loop must do now.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// SIGKILL these robots' processes.
    Kill(Vec<u32>),
    /// Start these robots' processes again (same ids, fresh processes).
    Respawn(Vec<u32>),
    /// SIGSTOP these robots' processes.
    Freeze(Vec<u32>),
    /// SIGCONT them.
    Thaw(Vec<u32>),
    /// SIGKILL this service.
    Down(Service),
    /// Start this service again.
    Up(Service),
}

/// Pending faults and the timed second halves (thaw, restart) of those already begun.
#[derive(Debug)]
pub struct Injector {
    pending: VecDeque<FaultSpec>,
    later: Vec<(Instant, Action)>,
    rng: rand::rngs::StdRng,
    log: Option<BufWriter<File>>,
    started: Instant,
    /// Actions taken so far.
    pub injected: u32,
}

/// The robots a fault names: its ids, or a seeded sample of the live ones.
fn targets(
    robots: &[u32],
    fraction: Option<f64>,
    live: &[u32],
    rng: &mut rand::rngs::StdRng,
) -> Vec<u32> {
    match fraction {
        Some(p) => {
            let n = ((live.len() as f64 * p).round() as usize).clamp(1, live.len().max(1));
            if live.is_empty() {
                return Vec::new();
            }
            let mut picked: Vec<u32> = sample(rng, live.len(), n.min(live.len()))
                .into_iter()
                .map(|i| live[i])
                .collect();
            picked.sort_unstable();
            picked
        }
        None => robots
            .iter()
            .copied()
            .filter(|id| live.contains(id))
            .collect(),
    }
}

impl Injector {
    /// Faults of a run, seeded by the scenario seed; `faults.csv` goes into `dir` (none
    /// is written for a run without faults).
    pub fn new(faults: &[FaultSpec], seed: u64, dir: Option<&Path>) -> anyhow::Result<Injector> {
        let mut pending: Vec<FaultSpec> = faults.to_vec();
        pending.sort_by(|a, b| a.t().total_cmp(&b.t()));
        let log = match dir {
            Some(d) if !faults.is_empty() => {
                let f = fluidswarm_procs::private::create(&d.join("faults.csv"))?;
                let mut w = BufWriter::new(f);
                writeln!(w, "wall_s,sim_t,action,detail")?;
                Some(w)
            }
            _ => None,
        };
        Ok(Injector {
            pending: pending.into(),
            later: Vec::new(),
            rng: rand::rngs::StdRng::seed_from_u64(seed ^ 0x6661_756c_7473),
            log,
            started: Instant::now(),
            injected: 0,
        })
    }

    /// Whether anything is left to do.
    pub fn is_done(&self) -> bool {
        self.pending.is_empty() && self.later.is_empty()
    }

    /// The actions due at sim time `sim_t` and wall time `now`, given the live robots.
    pub fn due(&mut self, sim_t: f64, now: Instant, live: &[u32]) -> Vec<Action> {
        let mut out = Vec::new();
        let (ready, waiting): (Vec<_>, Vec<_>) =
            self.later.drain(..).partition(|(at, _)| *at <= now);
        self.later = waiting;
        out.extend(ready.into_iter().map(|(_, a)| a));
        while self.pending.front().is_some_and(|f| f.t() <= sim_t) {
            let Some(f) = self.pending.pop_front() else {
                break;
            };
            match f {
                FaultSpec::Kill {
                    robots,
                    fraction,
                    restart_after,
                    ..
                } => {
                    let ids = targets(&robots, fraction, live, &mut self.rng);
                    if let Some(after) = restart_after {
                        self.later.push((
                            now + Duration::from_secs_f64(after),
                            Action::Respawn(ids.clone()),
                        ));
                    }
                    out.push(Action::Kill(ids));
                }
                FaultSpec::Freeze {
                    robots,
                    fraction,
                    seconds,
                    ..
                } => {
                    let ids = targets(&robots, fraction, live, &mut self.rng);
                    self.later.push((
                        now + Duration::from_secs_f64(seconds),
                        Action::Thaw(ids.clone()),
                    ));
                    out.push(Action::Freeze(ids));
                }
                FaultSpec::Restart {
                    process, seconds, ..
                } => {
                    self.later
                        .push((now + Duration::from_secs_f64(seconds), Action::Up(process)));
                    out.push(Action::Down(process));
                }
            }
        }
        for a in &out {
            self.note(sim_t, a);
        }
        out
    }

    /// Record one action in `faults.csv`.
    fn note(&mut self, sim_t: f64, action: &Action) {
        self.injected += 1;
        let (name, detail) = match action {
            Action::Kill(ids) => ("kill", format!("{ids:?}")),
            Action::Respawn(ids) => ("respawn", format!("{ids:?}")),
            Action::Freeze(ids) => ("freeze", format!("{ids:?}")),
            Action::Thaw(ids) => ("thaw", format!("{ids:?}")),
            Action::Down(s) => ("down", format!("{s:?}")),
            Action::Up(s) => ("up", format!("{s:?}")),
        };
        tracing::info!(sim_t, "fault: {name} {detail}");
        if let Some(w) = &mut self.log {
            let wall = self.started.elapsed().as_secs_f64();
            let _ = writeln!(w, "{wall:.3},{sim_t},{name},{}", detail.replace(',', " "));
            let _ = w.flush();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_fire_at_their_sim_time_and_their_second_half_later() {
        let faults = vec![
            FaultSpec::Freeze {
                t: 2.0,
                robots: vec![1, 4],
                fraction: None,
                seconds: 0.5,
            },
            FaultSpec::Kill {
                t: 1.0,
                robots: vec![3, 99],
                fraction: None,
                restart_after: None,
            },
            FaultSpec::Restart {
                t: 3.0,
                process: Service::CclOperator,
                seconds: 0.0,
            },
        ];
        let mut inj = Injector::new(&faults, 1, None).expect("injector");
        let live: Vec<u32> = (0..10).collect();
        let t0 = Instant::now();
        assert!(inj.due(0.5, t0, &live).is_empty());
        // Only live robots are hit; 99 does not exist.
        assert_eq!(inj.due(1.0, t0, &live), vec![Action::Kill(vec![3])]);
        assert_eq!(inj.due(2.5, t0, &live), vec![Action::Freeze(vec![1, 4])]);
        assert!(inj.due(2.6, t0, &live).is_empty(), "thaw waits its 0.5 s");
        let later = t0 + Duration::from_millis(600);
        assert_eq!(
            inj.due(3.0, later, &live),
            vec![Action::Thaw(vec![1, 4]), Action::Down(Service::CclOperator),]
        );
        assert_eq!(
            inj.due(3.0, later, &live),
            vec![Action::Up(Service::CclOperator)]
        );
        assert!(inj.is_done());
        assert_eq!(inj.injected, 5);
    }

    #[test]
    fn a_fraction_is_a_seeded_sample_of_the_live_robots() {
        let f = vec![FaultSpec::Kill {
            t: 0.0,
            robots: vec![],
            fraction: Some(0.3),
            restart_after: None,
        }];
        let live: Vec<u32> = (10..30).collect();
        let pick = |seed| {
            let mut inj = Injector::new(&f, seed, None).expect("injector");
            match inj.due(0.0, Instant::now(), &live).pop() {
                Some(Action::Kill(ids)) => ids,
                other => panic!("{other:?}"),
            }
        };
        let a = pick(7);
        assert_eq!(a.len(), 6);
        assert!(a.iter().all(|id| live.contains(id)));
        assert_eq!(a, pick(7), "same seed, same robots");
        assert_ne!(a, pick(8), "another seed, others");
    }
}
