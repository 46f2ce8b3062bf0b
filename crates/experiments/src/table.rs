//! The results table of docs/experiments.md, between two marker lines so the rest of the
//! document stays hand-written.

use crate::{Expect, Experiment, Row, Verdict};

pub const BEGIN: &str = "<!-- results:begin (written by `swarm-launch experiments`) -->";
pub const END: &str = "<!-- results:end -->";

fn num(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let a = x.abs();
    if a != 0.0 && !(0.01..10_000.0).contains(&a) {
        format!("{x:.3e}")
    } else if a >= 100.0 {
        format!("{x:.1}")
    } else {
        format!("{x:.3}")
    }
}

/// "mean [min, max]", or one value when every seed gave it.
fn spread(row: &Row) -> String {
    let (mean, min, max) = row.summary();
    if row.values.len() > 1 && min == max {
        format!("**{}** (every seed)", num(mean))
    } else if row.values.len() > 1 {
        format!("**{}** [{}, {}]", num(mean), num(min), num(max))
    } else {
        format!("**{}**", num(mean))
    }
}

fn result(row: &Row) -> String {
    let n = row.values.len();
    let (reason, measured) = match row.check.expect {
        Expect::Deviation { reason, measured } => (reason, measured),
        Expect::Reproduced => ("", [f64::NAN; 2]),
    };
    match row.verdict() {
        Verdict::Reproduced => format!("✓ {n}/{n}"),
        Verdict::Regressed { failed } => format!("✗ out of its band on {failed}/{n}"),
        Verdict::NotReproduced { held: 0 } => format!("**not reproduced** (0/{n}): {reason}"),
        Verdict::NotReproduced { held } => {
            format!("**holds on {held}/{n} seeds only**: {reason}")
        }
        Verdict::NowHolds => format!("✗ a known deviation now holds on {n}/{n}: {reason}"),
        Verdict::Drifted { outside } => format!(
            "✗ a known deviation left what we measure ([{}, {}]) on {outside}/{n}: {reason}",
            num(measured[0]),
            num(measured[1])
        ),
    }
}

/// `seeds` as a range `a{dash}b` when they are consecutive, else joined by `sep`: "1–5" for
/// a reader, "1-5" or "1,3,7" as `--seeds` takes them.
pub fn seed_list(seeds: &[u64], dash: &str, sep: &str) -> String {
    match (seeds.first(), seeds.last()) {
        (Some(a), Some(b)) if seeds.len() > 1 && b - a + 1 == seeds.len() as u64 => {
            format!("{a}{dash}{b}")
        }
        _ => seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(sep),
    }
}

/// Markdown table cells cannot hold a bare `|`.
fn cell(s: &str) -> String {
    s.replace('|', "\\|")
}

/// The markdown table of every experiment's rows over `seeds`.
pub fn render(seeds: &[u64], results: &[(Experiment, Vec<Row>)]) -> String {
    let seeds = format!("seeds {}", seed_list(seeds, "–", ", "));
    let mut s = format!(
        "Every row ran on {seeds}. *ours*: mean [min, max] over the seeds; *band*: the thesis's, and for a known deviation below it the band of what we measure (a regression guard); *result*: on how many seeds the value lay in the band.\n\n\
         | experiment | statistic | the thesis | control | ours | band | result |\n| --- | --- | --- | --- | --- | --- | --- |\n"
    );
    for (e, rows) in results {
        for (i, r) in rows.iter().enumerate() {
            let c = &r.check;
            let title = if i == 0 {
                let scen = e
                    .scenarios
                    .iter()
                    .map(|s| format!("`{s}`"))
                    .collect::<Vec<_>>()
                    .join(", ");
                format!("{}<br>{scen}", e.title)
            } else {
                String::new()
            };
            let thesis = if c.quote.is_empty() {
                cell(&c.thesis)
            } else {
                format!("{}<br>*{}*", cell(&c.thesis), cell(c.quote))
            };
            let band = match c.expect {
                Expect::Reproduced => format!("[{}, {}]", num(c.lo), num(c.hi)),
                Expect::Deviation { measured, .. } => format!(
                    "[{}, {}]<br>ours: [{}, {}]",
                    num(c.lo),
                    num(c.hi),
                    num(measured[0]),
                    num(measured[1])
                ),
            };
            s.push_str(&format!(
                "| {title} | {} | {thesis} | {} | {} | {band} | {} |\n",
                cell(&c.name),
                c.control
                    .map_or_else(|| "—".to_string(), |c| format!("`{c}`")),
                spread(r),
                cell(&result(r)),
            ));
        }
    }
    s
}

/// `doc` with the text between the markers replaced by `table` (the markers are added
/// at the end when missing).
pub fn splice(doc: &str, table: &str) -> String {
    match (doc.find(BEGIN), doc.find(END)) {
        (Some(b), Some(e)) if b < e => {
            format!("{}{BEGIN}\n\n{table}\n{}", &doc[..b], &doc[e..])
        }
        _ => format!("{doc}\n{BEGIN}\n\n{table}\n{END}\n"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_shows_each_verdict_with_its_reason_quote_and_control() {
        use crate::{Check, Row};
        let e = crate::catalog().into_iter().next().expect("an experiment");
        let row = |c: Check, v: &[f64]| Row {
            check: c,
            values: v
                .iter()
                .enumerate()
                .map(|(i, v)| (i as u64 + 1, *v))
                .collect(),
        };
        let ok = Check::new("ok", "t", 0.0, 0.0, 1.0)
            .quote("§1: “said”")
            .against("ctrl");
        let dev = Check::new("dev", "t", 0.0, 0.0, 1.0).deviation("because", 0.0, 4.0);
        let rows = vec![
            row(ok.clone(), &[0.5, 0.5]),
            row(ok, &[0.5, 2.0]),
            row(dev.clone(), &[3.0, 2.0]),
            row(dev.clone(), &[0.5, 2.0]),
            row(dev.clone(), &[0.5, 0.6]),
            row(dev, &[5.0, 0.5]),
        ];
        let t = render(&[1, 2], &[(e, rows)]);
        assert!(t.contains("seeds 1–2"), "{t}");
        assert!(
            t.contains("✓ 2/2") && t.contains("*§1: “said”*") && t.contains("`ctrl`"),
            "{t}"
        );
        assert!(t.contains("**0.500** (every seed)"), "{t}");
        assert!(t.contains("✗ out of its band on 1/2"), "{t}");
        assert!(t.contains("**not reproduced** (0/2): because"), "{t}");
        assert!(t.contains("**holds on 1/2 seeds only**: because"), "{t}");
        assert!(t.contains("✗ a known deviation now holds on 2/2"), "{t}");
        assert!(
            t.contains("✗ a known deviation left what we measure ([0.000, 4.000]) on 1/2"),
            "{t}"
        );
        assert!(
            t.contains("| [0.000, 1.000]<br>ours: [0.000, 4.000] |"),
            "{t}"
        );
        assert!(t.contains("**1.250** [0.500, 2.000]"), "{t}");
    }

    #[test]
    fn splice_replaces_only_between_the_markers() {
        let doc = format!("head\n{BEGIN}\nold\n{END}\ntail\n");
        let out = splice(&doc, "new");
        assert_eq!(out, format!("head\n{BEGIN}\n\nnew\n{END}\ntail\n"));
        assert_eq!(splice(&out, "new"), out, "idempotent");
        let fresh = splice("doc", "t");
        assert!(fresh.contains(BEGIN) && fresh.ends_with(&format!("{END}\n")));
    }
}
