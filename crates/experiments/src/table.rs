//! The results table of docs/experiments.md, between two marker lines so the rest of the
//! document stays hand-written.

use crate::{Check, Experiment};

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

/// The markdown table of every experiment's checks.
pub fn render(results: &[(Experiment, Vec<Check>)]) -> String {
    let mut s = String::from(
        "| experiment | scenarios | statistic | thesis | ours | band | |\n| --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for (e, checks) in results {
        for (i, c) in checks.iter().enumerate() {
            let (title, scen) = if i == 0 {
                (
                    e.title.to_string(),
                    e.scenarios
                        .iter()
                        .map(|s| format!("`{s}`"))
                        .collect::<Vec<_>>()
                        .join(", "),
                )
            } else {
                (String::new(), String::new())
            };
            s.push_str(&format!(
                "| {title} | {scen} | {} | {} | **{}** | [{}, {}] | {} |\n",
                c.name,
                c.thesis,
                num(c.value),
                num(c.lo),
                num(c.hi),
                if c.holds() { "✓" } else { "✗" }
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
    fn splice_replaces_only_between_the_markers() {
        let doc = format!("head\n{BEGIN}\nold\n{END}\ntail\n");
        let out = splice(&doc, "new");
        assert_eq!(out, format!("head\n{BEGIN}\n\nnew\n{END}\ntail\n"));
        assert_eq!(splice(&out, "new"), out, "idempotent");
        let fresh = splice("doc", "t");
        assert!(fresh.contains(BEGIN) && fresh.ends_with(&format!("{END}\n")));
    }
}
