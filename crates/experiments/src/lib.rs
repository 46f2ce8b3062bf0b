//! # fluidswarm-experiments — the thesis's experiments as regression checks
//!
//! Each experiment of docs/experiments.md is one [`Experiment`] in [`catalog`]: the
//! scenarios it runs (`launch/scenarios/<name>.toml`), its control runs, and a list of
//! [`Check`]s — a statistic computed from the run directories ([`stats`] over
//! [`run::Run`]), the thesis's sentence it tests (quoted, with its section), and the band
//! our value must lie in. Every check is evaluated on every seed of the catalog; a
//! [`Row`] holds one check over the seeds and its [`Verdict`].
//!
//! The rules the catalog follows (docs/experiments.md, "How a row is judged"):
//! - a band is the thesis's claim as the thesis states it, written before the run, two-sided
//!   where the claim is, and never widened to admit a value;
//! - a contrast is checked against its control run ([`Check::against`]);
//! - a check the thesis makes that we do not reproduce stays, marked
//!   [`Expect::Deviation`] with the reason and a second band around what we do measure,
//!   written from the committed catalog's runs: it is shown as **not reproduced** and
//!   fails CI when a seed leaves that measured band in either direction, or gives no
//!   value (a NaN, a statistic asked for at a time the run never reached), as a
//!   reproduced row fails when one seed leaves its band; and it fails as soon as it holds
//!   on every seed (the catalog must then be corrected).
//!
//! This crate only reads run directories; running scenarios is the launcher's job.

pub mod calibration;
pub mod catalog;
pub mod run;
pub mod stats;
pub mod table;

pub use catalog::{catalog, Experiment, Figure, ANIMATION, END_SNAPSHOT};
pub use run::Run;

/// What the catalog expects of a check over the seeds, decided before the run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Expect {
    /// The thesis's claim holds on every seed.
    Reproduced,
    /// Known not to hold on every seed; `reason` says why. `measured` is the inclusive
    /// band around what we do measure (the committed catalog's seeds 1–5, widened as
    /// catalog.rs says): a regression guard that fails in both directions, as the thesis's
    /// band does for a reproduced row.
    Deviation {
        reason: &'static str,
        measured: [f64; 2],
    },
}

/// One statistic of one experiment on one seed, with the band it must lie in.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    /// What is measured, in words (with the window or region).
    pub name: String,
    /// The thesis's value or claim, short ("87 nodes", "slower than the gas").
    pub thesis: String,
    /// The sentence the check tests, quoted from the thesis with its section
    /// ("§5.2.2: “…”").
    pub quote: &'static str,
    /// The control run a contrast is measured against (a scenario name), if any.
    pub control: Option<&'static str>,
    pub value: f64,
    /// Inclusive band [lo, hi].
    pub lo: f64,
    pub hi: f64,
    pub expect: Expect,
}

impl Check {
    pub fn new(
        name: impl Into<String>,
        thesis: impl Into<String>,
        value: f64,
        lo: f64,
        hi: f64,
    ) -> Check {
        Check {
            name: name.into(),
            thesis: thesis.into(),
            quote: "",
            control: None,
            value,
            lo,
            hi,
            expect: Expect::Reproduced,
        }
    }

    /// The thesis's sentence this check tests.
    pub fn quote(mut self, quote: &'static str) -> Check {
        self.quote = quote;
        self
    }

    /// The control run of a contrast.
    pub fn against(mut self, control: &'static str) -> Check {
        self.control = Some(control);
        self
    }

    /// Known not to reproduce, for this reason; what we measure lies in [lo, hi].
    pub fn deviation(mut self, reason: &'static str, lo: f64, hi: f64) -> Check {
        self.expect = Expect::Deviation {
            reason,
            measured: [lo, hi],
        };
        self
    }

    /// Whether the value lies in the band (NaN never does).
    pub fn holds(&self) -> bool {
        self.value >= self.lo && self.value <= self.hi
    }
}

/// One check over every seed of the catalog.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The check as evaluated on the first seed (its words, band and expectation; the
    /// other seeds' checks have the same).
    pub check: Check,
    /// (seed, value), in seed order.
    pub values: Vec<(u64, f64)>,
}

/// How a row came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Expected to reproduce, and holds on every seed.
    Reproduced,
    /// Expected to reproduce, and leaves its band on `failed` of the seeds: a regression.
    Regressed { failed: usize },
    /// A known deviation that holds on `held` of the seeds (0: not reproduced at all).
    NotReproduced { held: usize },
    /// A known deviation that now holds on every seed: the catalog is out of date.
    NowHolds,
    /// A known deviation whose value left the band of what we measure, or gave none, on
    /// `outside` of the seeds: the behaviour changed, a regression until explained.
    Drifted { outside: usize },
}

impl Verdict {
    /// Whether this verdict fails `swarm-launch experiments` and the tests.
    pub fn is_failure(&self) -> bool {
        matches!(
            self,
            Verdict::Regressed { .. } | Verdict::NowHolds | Verdict::Drifted { .. }
        )
    }
}

impl Row {
    /// Seeds whose value lies in the band.
    pub fn held(&self) -> usize {
        self.values
            .iter()
            .filter(|(_, v)| {
                Check {
                    value: *v,
                    ..self.check.clone()
                }
                .holds()
            })
            .count()
    }

    pub fn verdict(&self) -> Verdict {
        let (held, n) = (self.held(), self.values.len());
        match self.check.expect {
            Expect::Reproduced if held == n && n > 0 => Verdict::Reproduced,
            Expect::Reproduced => Verdict::Regressed { failed: n - held },
            Expect::Deviation { measured, .. } => {
                let outside = self
                    .values
                    .iter()
                    .filter(|(_, v)| !(*v >= measured[0] && *v <= measured[1]))
                    .count();
                if outside > 0 || n == 0 {
                    Verdict::Drifted { outside }
                } else if held == n {
                    Verdict::NowHolds
                } else {
                    Verdict::NotReproduced { held }
                }
            }
        }
    }

    /// (mean, min, max) of the finite values; NaN when there is none.
    pub fn summary(&self) -> (f64, f64, f64) {
        let v: Vec<f64> = self
            .values
            .iter()
            .map(|(_, v)| *v)
            .filter(|v| v.is_finite())
            .collect();
        if v.is_empty() {
            return (f64::NAN, f64::NAN, f64::NAN);
        }
        let min = v.iter().copied().fold(f64::INFINITY, f64::min);
        let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (stats::mean(v.iter().copied()), min, max)
    }
}

/// The rows of one experiment from its checks on each seed: `per_seed[i]` is
/// `(seed, checks)`. Every seed must give the same checks in the same order.
pub fn rows(per_seed: &[(u64, Vec<Check>)]) -> anyhow::Result<Vec<Row>> {
    let Some((_, first)) = per_seed.first() else {
        anyhow::bail!("no seed was run");
    };
    for c in first {
        if let Expect::Deviation {
            measured: [lo, hi], ..
        } = c.expect
        {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                anyhow::bail!("`{}`: what we measure, [{lo}, {hi}], is no band", c.name);
            }
            if lo >= c.lo && hi <= c.hi {
                anyhow::bail!(
                    "`{}`: what we measure, [{lo}, {hi}], lies inside the thesis's band [{}, {}]: such a row can only hold, it is no deviation",
                    c.name,
                    c.lo,
                    c.hi
                );
            }
        }
    }
    let mut rows: Vec<Row> = first
        .iter()
        .map(|c| Row {
            check: c.clone(),
            values: Vec::new(),
        })
        .collect();
    for (seed, checks) in per_seed {
        if checks.len() != rows.len() {
            anyhow::bail!(
                "seed {seed} gave {} checks where the first seed gave {}",
                checks.len(),
                rows.len()
            );
        }
        for (row, c) in rows.iter_mut().zip(checks) {
            if c.name != row.check.name || (c.lo, c.hi) != (row.check.lo, row.check.hi) {
                anyhow::bail!(
                    "seed {seed}'s check `{}` is not the first seed's `{}`",
                    c.name,
                    row.check.name
                );
            }
            row.values.push((*seed, c.value));
        }
    }
    Ok(rows)
}

/// The runs of one experiment on one seed, by scenario name.
pub type Runs = std::collections::BTreeMap<String, Run>;

#[cfg(test)]
mod tests {
    use super::*;

    fn row(expect: Expect, values: &[f64]) -> Row {
        let mut c = Check::new("x", "t", 0.0, 1.0, 2.0);
        c.expect = expect;
        Row {
            check: c,
            values: values
                .iter()
                .enumerate()
                .map(|(i, v)| (i as u64 + 1, *v))
                .collect(),
        }
    }

    #[test]
    fn a_reproduced_row_fails_when_one_seed_leaves_the_band() {
        assert_eq!(
            row(Expect::Reproduced, &[1.0, 2.0, 1.5]).verdict(),
            Verdict::Reproduced
        );
        let v = row(Expect::Reproduced, &[1.0, 2.5, f64::NAN]).verdict();
        assert_eq!(v, Verdict::Regressed { failed: 2 });
        assert!(v.is_failure());
        assert!(
            row(Expect::Reproduced, &[]).verdict().is_failure(),
            "no seed is no result"
        );
    }

    #[test]
    fn a_known_deviation_stays_visible_and_fails_once_it_holds_everywhere() {
        // The thesis's band is [1, 2]; what we measure lies in [0, 3].
        let d = Expect::Deviation {
            reason: "why",
            measured: [0.0, 3.0],
        };
        let none = row(d, &[0.0, 3.0]).verdict();
        assert_eq!(none, Verdict::NotReproduced { held: 0 });
        assert!(!none.is_failure());
        let some = row(d, &[1.5, 3.0]).verdict();
        assert_eq!(some, Verdict::NotReproduced { held: 1 });
        assert!(!some.is_failure());
        let all = row(d, &[1.5, 1.0]).verdict();
        assert_eq!(all, Verdict::NowHolds);
        assert!(all.is_failure());
    }

    #[test]
    fn a_known_deviation_fails_when_it_leaves_what_we_measure_either_way() {
        let d = Expect::Deviation {
            reason: "why",
            measured: [2.5, 3.5],
        };
        assert_eq!(
            row(d, &[2.5, 3.0, 3.5]).verdict(),
            Verdict::NotReproduced { held: 0 },
            "the control: inside what we measure"
        );
        for v in [2.4, 3.6, f64::NAN, f64::INFINITY] {
            let got = row(d, &[3.0, v]).verdict();
            assert_eq!(got, Verdict::Drifted { outside: 1 }, "{v}");
            assert!(got.is_failure(), "{v}");
        }
        // Leaving towards the thesis's band is a change too, short of holding everywhere.
        assert_eq!(
            row(d, &[3.0, 1.5]).verdict(),
            Verdict::Drifted { outside: 1 }
        );
        assert!(row(d, &[]).verdict().is_failure(), "no seed is no result");
    }

    #[test]
    fn rows_gather_each_check_over_the_seeds_and_refuse_a_mismatch() {
        let a = Check::new("a", "t", 1.0, 0.0, 2.0);
        let b = Check::new("b", "t", 5.0, 0.0, 2.0);
        let per_seed = vec![
            (1, vec![a.clone(), b.clone()]),
            (
                2,
                vec![
                    Check {
                        value: 1.5,
                        ..a.clone()
                    },
                    Check {
                        value: 0.5,
                        ..b.clone()
                    },
                ],
            ),
        ];
        let rows = rows(&per_seed).expect("rows");
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].values, vec![(1, 1.0), (2, 1.5)]);
        assert_eq!(rows[1].summary(), (2.75, 0.5, 5.0));
        assert_eq!(rows[1].held(), 1);
        let dev = |lo, hi| Check::new("d", "t", 1.0, 0.0, 2.0).deviation("why", lo, hi);
        assert!(
            super::rows(&[(1, vec![dev(1.5, 3.0)])]).is_ok(),
            "the control"
        );
        for (lo, hi) in [(0.5, 1.5), (3.0, 2.5), (f64::NAN, 3.0)] {
            assert!(
                super::rows(&[(1, vec![dev(lo, hi)])]).is_err(),
                "[{lo}, {hi}]"
            );
        }
        let short = vec![(1, vec![a.clone(), b]), (2, vec![a])];
        assert!(super::rows(&short).is_err());
        assert!(super::rows(&[]).is_err());
    }
}
