//! `--set KEY=VALUE` overrides, applied to the parsed TOML table before it is checked
//! against the schema (so an unknown KEY is refused like a misspelt key in the file).

use toml::{Table, Value};

use crate::error::ScenarioError;

/// One parsed override.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// The override as given, for messages.
    pub spec: String,
    /// The dotted key, e.g. `fluid.gas_constant`.
    pub key: String,
    /// The key split at dots; numeric segments index into arrays
    /// (`world.obstacles.0.radius`).
    pub path: Vec<String>,
    /// The value: a TOML value (`0.5`, `true`, `"gas"`, `[1, 2]`, `{ a = 1 }`), or the raw
    /// text as a string when it is not one (`liquid`).
    pub value: Value,
}

impl Override {
    /// Parse `KEY=VALUE` (split at the first `=`; spaces around KEY are ignored).
    pub fn parse(spec: &str) -> Result<Override, ScenarioError> {
        let err = |message: &str| ScenarioError::Override {
            spec: spec.to_string(),
            message: message.to_string(),
        };
        let Some((key, raw)) = spec.split_once('=') else {
            return Err(err("expected KEY=VALUE (no `=` found)"));
        };
        let key = key.trim();
        if key.is_empty() {
            return Err(err("empty KEY"));
        }
        let path: Vec<String> = key.split('.').map(|s| s.trim().to_string()).collect();
        if path.iter().any(String::is_empty) {
            return Err(err("KEY has an empty segment"));
        }
        Ok(Override {
            spec: spec.to_string(),
            key: path.join("."),
            path,
            value: parse_value(raw),
        })
    }
}

/// A TOML value, or the text itself as a string when it is not exactly one TOML value.
pub fn parse_value(raw: &str) -> Value {
    let doc = format!("v = {raw}");
    match doc.parse::<Table>() {
        Ok(mut t) if t.len() == 1 => t.remove("v").unwrap_or_else(|| raw_string(raw)),
        _ => raw_string(raw),
    }
}

fn raw_string(raw: &str) -> Value {
    Value::String(raw.trim().to_string())
}

/// Set `ov.value` at `ov.path` in `table`, creating missing tables on the way.
pub fn apply(table: &mut Table, ov: &Override) -> Result<(), ScenarioError> {
    let mut root = Value::Table(std::mem::take(table));
    let result = set(&mut root, ov, 0);
    if let Value::Table(t) = root {
        *table = t;
    }
    result
}

fn set(cur: &mut Value, ov: &Override, depth: usize) -> Result<(), ScenarioError> {
    let fail = |message: String| ScenarioError::Override {
        spec: ov.spec.clone(),
        message,
    };
    let Some(seg) = ov.path.get(depth) else {
        return Err(fail("empty KEY".into()));
    };
    let last = depth + 1 == ov.path.len();
    let walked = || ov.path[..depth].join(".");
    match cur {
        Value::Table(t) => {
            if last {
                t.insert(seg.clone(), ov.value.clone());
                return Ok(());
            }
            let next = t
                .entry(seg.clone())
                .or_insert_with(|| Value::Table(Table::new()));
            set(next, ov, depth + 1)
        }
        Value::Array(a) => {
            let Ok(i) = seg.parse::<usize>() else {
                return Err(fail(format!(
                    "`{}` is an array: `{seg}` is not an index",
                    walked()
                )));
            };
            let len = a.len();
            let Some(slot) = a.get_mut(i) else {
                return Err(fail(format!(
                    "`{}` has {len} elements, index {i} is out of range",
                    walked()
                )));
            };
            if last {
                *slot = ov.value.clone();
                return Ok(());
            }
            set(slot, ov, depth + 1)
        }
        other => Err(fail(format!(
            "`{}` is not a table (its value is of type {}): cannot set `{}`",
            walked(),
            other.type_str(),
            ov.key
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_parse_as_toml_or_fall_back_to_strings() {
        assert_eq!(parse_value("0.5"), Value::Float(0.5));
        assert_eq!(parse_value("3"), Value::Integer(3));
        assert_eq!(parse_value("true"), Value::Boolean(true));
        assert_eq!(parse_value("\"gas\""), Value::String("gas".into()));
        assert_eq!(parse_value("liquid"), Value::String("liquid".into()));
        assert_eq!(
            parse_value("[1, 2]"),
            Value::Array(vec![Value::Integer(1), Value::Integer(2)])
        );
        // Not a way to inject a second key.
        assert_eq!(
            parse_value("1\nfoo = 2"),
            Value::String("1\nfoo = 2".into())
        );
    }

    #[test]
    fn apply_creates_tables_and_refuses_paths_through_scalars() {
        let mut t: Table = "duration = 3\n[fluid]\ngas_constant = 1\n"
            .parse()
            .expect("toml");
        let ov = Override::parse("fluid.gas_constant=2.5").expect("parse");
        apply(&mut t, &ov).expect("apply");
        assert_eq!(t["fluid"]["gas_constant"], Value::Float(2.5));
        let ov = Override::parse("world.terrain.image=a.png").expect("parse");
        apply(&mut t, &ov).expect("apply");
        assert_eq!(
            t["world"]["terrain"]["image"],
            Value::String("a.png".into())
        );
        let ov = Override::parse("duration.x=1").expect("parse");
        let e = apply(&mut t, &ov)
            .expect_err("through a scalar")
            .to_string();
        assert!(e.contains("`duration`") && e.contains("duration.x"), "{e}");
        assert!(Override::parse("duration").is_err());
        assert!(Override::parse("=3").is_err());
        assert!(Override::parse("a..b=3").is_err());
    }

    #[test]
    fn apply_indexes_arrays() {
        let mut t: Table = "[[world.obstacles]]\nshape = \"circle\"\ncenter = [0, 0]\nradius = 1\n"
            .parse()
            .expect("toml");
        let ov = Override::parse("world.obstacles.0.radius=2.0").expect("parse");
        apply(&mut t, &ov).expect("apply");
        assert_eq!(t["world"]["obstacles"][0]["radius"], Value::Float(2.0));
        let ov = Override::parse("world.obstacles.3.radius=2.0").expect("parse");
        assert!(apply(&mut t, &ov).is_err());
    }
}
