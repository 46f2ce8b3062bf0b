//! `[[calibration]]`: a value the thesis leaves open, chosen in the open.
//!
//! `swarm-launch calibrate` runs a grid of one scenario key over seeds, picks the value
//! whose target row of the experiments' catalog comes nearest its band, writes that value
//! into the file and records how it was found:
//!
//! ```toml
//! [ccl.deployment]
//! period = 0.55                        # the value chosen
//!
//! [[calibration]]
//! key = "ccl.deployment.period"        # the key calibrated (as `--set` spells it)
//! experiment = "sim1.1"                # the catalog's experiment …
//! target = "nodes in the room at the end"  # … and the one row it was chosen on
//! band = [74.0, 100.0]                 # that row's band (it never moves)
//! seeds = [1, 2, 3, 4, 5]
//! value = 0.55                         # must equal the file's value of `key`
//! command = "swarm-launch calibrate launch/scenarios/sim1.1-deployment.toml …"
//! grid = [                             # the target over the seeds, per grid value
//!   { value = 0.5, mean = 92.0, min = 82.0, max = 103.0, in_band = 4 },
//!   { value = 0.55, mean = 86.2, min = 80.0, max = 93.0, in_band = 5 },
//! ]
//! ```
//!
//! Every other row of the experiment is held out: the calibration does not look at it.
//! On load the entry is checked against the file: the key must be written there with
//! `value`, and `value` must be one of the grid's. A `--set` of the calibrated key makes
//! the run something else than the calibrated scenario, so its entry is dropped.

use serde::{Deserialize, Serialize};
use toml::{Table, Value};

use crate::error::ScenarioError;
use crate::overrides::Override;

/// One `[[calibration]]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// The scenario key chosen, dotted as `--set` takes it (`ccl.deployment.period`).
    pub key: String,
    /// The id of the catalog's experiment whose row was the target (`sim1.1`).
    pub experiment: String,
    /// The target row: its statistic as the results table names it.
    pub target: String,
    /// The target row's band [lo, hi] when it was calibrated.
    pub band: [f64; 2],
    /// The seeds every grid value ran on.
    pub seeds: Vec<u64>,
    /// The value chosen: one of `grid`'s, and the file's value of `key`.
    pub value: Value,
    /// The command that reproduces the calibration (with `--write`, it writes this entry).
    pub command: String,
    /// Each grid value with its target statistic over the seeds, in grid order.
    pub grid: Vec<GridPoint>,
}

/// One grid value of a calibration and what the target row gave at it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridPoint {
    pub value: Value,
    /// Mean, smallest and largest value of the target statistic over the seeds (NaN when
    /// no seed gave a number).
    pub mean: f64,
    pub min: f64,
    pub max: f64,
    /// Seeds on which the target lay in its band.
    pub in_band: u32,
}

/// Whether two TOML values are the same value (integers and floats compare as numbers).
pub fn same_value(a: &Value, b: &Value) -> bool {
    let num = |v: &Value| match v {
        Value::Integer(i) => Some(*i as f64),
        Value::Float(f) => Some(*f),
        _ => None,
    };
    match (num(a), num(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// The value at dotted `key` in `table` (numeric segments index arrays), if written there.
pub fn lookup<'a>(table: &'a Table, key: &str) -> Option<&'a Value> {
    let mut segs = key.split('.');
    let mut cur = table.get(segs.next()?)?;
    for seg in segs {
        cur = match cur {
            Value::Table(t) => t.get(seg)?,
            Value::Array(a) => a.get(seg.parse::<usize>().ok()?)?,
            _ => return None,
        };
    }
    Some(cur)
}

/// Whether override `ov` sets `key` or a part of it, or a table that holds it.
fn touches(ov: &Override, key: &str) -> bool {
    ov.key == key
        || key.starts_with(&format!("{}.", ov.key))
        || ov.key.starts_with(&format!("{key}."))
        || ov.key == "calibration"
        || ov.key.starts_with("calibration.")
}

/// Drop the entries whose key an override sets, and check the others against `file`, the
/// scenario file's table as written (before overrides).
pub(crate) fn check(
    entries: &mut Vec<Calibration>,
    file: &Table,
    overrides: &[Override],
) -> Result<(), ScenarioError> {
    entries.retain(|c| !overrides.iter().any(|ov| touches(ov, &c.key)));
    for (i, c) in entries.iter().enumerate() {
        let at = |field: &str| format!("calibration[{i}].{field}");
        for (field, text) in [
            ("key", &c.key),
            ("experiment", &c.experiment),
            ("target", &c.target),
            ("command", &c.command),
        ] {
            if text.trim().is_empty() {
                return Err(ScenarioError::invalid(at(field), "must not be empty"));
            }
        }
        if entries[..i].iter().any(|o| o.key == c.key) {
            return Err(ScenarioError::invalid(
                at("key"),
                format!("`{}` is calibrated twice", c.key),
            ));
        }
        if c.key == "calibration" || c.key.starts_with("calibration.") {
            return Err(ScenarioError::invalid(
                at("key"),
                "a calibration cannot calibrate itself",
            ));
        }
        let Some(written) = lookup(file, &c.key) else {
            return Err(ScenarioError::invalid(
                at("key"),
                format!(
                    "`{}` is not written in the file: a calibrated key holds its value there",
                    c.key
                ),
            ));
        };
        if !same_value(written, &c.value) {
            return Err(ScenarioError::invalid(
                at("value"),
                format!(
                    "is {}, but the file sets `{}` = {written}: calibrate again, or set the value chosen",
                    c.value, c.key
                ),
            ));
        }
        if c.grid.is_empty() {
            return Err(ScenarioError::invalid(at("grid"), "names no value"));
        }
        if !c.grid.iter().any(|g| same_value(&g.value, &c.value)) {
            return Err(ScenarioError::invalid(
                at("value"),
                format!("{} is not one of the grid's values", c.value),
            ));
        }
        if c.seeds.is_empty() {
            return Err(ScenarioError::invalid(at("seeds"), "names no seed"));
        }
        let [lo, hi] = c.band;
        if lo.is_nan() || hi.is_nan() || lo > hi {
            return Err(ScenarioError::invalid(
                at("band"),
                format!("must be [lo, hi] with lo ≤ hi, got [{lo}, {hi}]"),
            ));
        }
        for (j, g) in c.grid.iter().enumerate() {
            let ordered = g.min <= g.mean && g.mean <= g.max;
            let none = g.mean.is_nan() && g.min.is_nan() && g.max.is_nan();
            if !ordered && !none {
                return Err(ScenarioError::invalid(
                    format!("calibration[{i}].grid[{j}]"),
                    format!(
                        "needs min ≤ mean ≤ max (or all NaN), got {} ≤ {} ≤ {}",
                        g.min, g.mean, g.max
                    ),
                ));
            }
            if g.in_band as usize > c.seeds.len() {
                return Err(ScenarioError::invalid(
                    format!("calibration[{i}].grid[{j}].in_band"),
                    format!("{} exceeds the {} seeds", g.in_band, c.seeds.len()),
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use crate::Scenario;

    const BASE: &str = r#"
duration = 1.0
[world]
bounds = [0.0, 0.0, 10.0, 10.0]
[robots]
count = 2
placement = { kind = "list", points = [[1.0, 1.0], [2.0, 1.0]] }
[fluid]
gas_constant = 2.0
"#;

    fn entry(value: &str, grid: &[&str]) -> String {
        let grid: Vec<String> = grid
            .iter()
            .map(|v| format!("{{ value = {v}, mean = 80.0, min = 70.0, max = 90.0, in_band = 2 }}"))
            .collect();
        format!(
            "\n[[calibration]]\nkey = \"fluid.gas_constant\"\nexperiment = \"x\"\n\
             target = \"nodes\"\nband = [74.0, 100.0]\nseeds = [1, 2]\nvalue = {value}\n\
             command = \"swarm-launch calibrate x.toml\"\ngrid = [{}]\n",
            grid.join(", ")
        )
    }

    fn load(text: &str, sets: &[&str]) -> Result<Scenario, String> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Scenario::from_toml_str(text, Path::new("."), "x.toml", &sets).map_err(|e| e.to_string())
    }

    #[test]
    fn a_calibration_that_matches_the_file_loads_and_round_trips() {
        let text = format!("{BASE}{}", entry("2.0", &["1", "2.0", "4"]));
        let s = load(&text, &[]).expect("loads");
        assert_eq!(s.calibration.len(), 1);
        assert_eq!(s.calibration[0].grid.len(), 3);
        let again = load(&s.to_toml_string(), &[]).expect("the written scenario loads");
        assert_eq!(again.calibration, s.calibration);
        // An integer and a float of the same number are the same value.
        let int = format!("{BASE}{}", entry("2", &["2"]));
        assert!(load(&int, &[]).is_ok());
    }

    #[test]
    fn a_calibration_that_does_not_match_the_file_is_refused_by_name() {
        let wrong = format!("{BASE}{}", entry("4.0", &["2.0", "4.0"]));
        let e = load(&wrong, &[]).expect_err("value differs from the file");
        assert!(
            e.contains("calibration[0].value") && e.contains("fluid.gas_constant"),
            "{e}"
        );
        let off_grid = format!("{BASE}{}", entry("2.0", &["1.0", "4.0"]));
        let e = load(&off_grid, &[]).expect_err("value not in the grid");
        assert!(e.contains("not one of the grid"), "{e}");
        let unwritten = format!("{BASE}{}", entry("2.0", &["2.0"]))
            .replace("key = \"fluid.gas_constant\"", "key = \"fluid.viscosity\"");
        let e = load(&unwritten, &[]).expect_err("key not in the file");
        assert!(e.contains("not written in the file"), "{e}");
        let bad_band = format!("{BASE}{}", entry("2.0", &["2.0"]))
            .replace("band = [74.0, 100.0]", "band = [100.0, 74.0]");
        assert!(load(&bad_band, &[]).is_err());
    }

    #[test]
    fn a_set_of_the_calibrated_key_drops_the_entry_and_another_set_keeps_it() {
        let text = format!("{BASE}{}", entry("2.0", &["2.0", "4.0"]));
        let other = load(&text, &["fluid.viscosity=0.1"]).expect("loads");
        assert_eq!(other.calibration.len(), 1);
        let set = load(&text, &["fluid.gas_constant=4.0"]).expect("loads");
        assert!(
            set.calibration.is_empty(),
            "the run is not the calibrated one"
        );
        assert_eq!(set.fluid.gas_constant, 4.0);
        let table = load(&text, &["fluid={ gas_constant = 3.0 }"]).expect("loads");
        assert!(table.calibration.is_empty());
    }
}
