//! `ccl-operator console`: an interactive console (history, help, tab completion) that
//! turns short lines into the API's JSON commands and prints the replies: `status` as a
//! summary ([`crate::status_view`]), the others as JSON. [`parse_line`] is the pure part.

use fluidswarm_scenario::parse_point;
use rustyline::completion::Completer;
use rustyline::highlight::Highlighter;
use rustyline::hint::Hinter;
use rustyline::validate::Validator;
use serde_json::{json, Value};

/// The API's `status` command, for `status` and `json status`.
pub use fluidswarm_ccl_client::status_command;

/// What one console line asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum Line {
    /// Send this command, print the reply as JSON.
    Send(Value),
    /// Send [`status_command`], print the reply's summary.
    Status,
    Help,
    Quit,
    Empty,
}

/// The console's words, for help and completion.
pub const COMMANDS: &[(&str, &str)] = &[
    (
        "status",
        "a summary: robots, the set in force and who lags, deployment, guidance, metrics",
    ),
    ("get", "the full parameter set"),
    (
        "set",
        "set PARAM VALUE [robots 1,2 | group NAME]   e.g. set gas_constant 0.5",
    ),
    ("unset", "unset PARAM|guidance (robots 1,2 | group NAME)"),
    ("group", "group NAME 1,2,3   (group NAME alone deletes it)"),
    (
        "waypoints",
        "waypoints X,Y X,Y ... [force F] [robots ..|group ..]   route guidance",
    ),
    (
        "append",
        "append X,Y ...   add waypoints to the current route",
    ),
    ("clear", "clear   no guidance (self-spreading)"),
    ("target", "target X,Y [force F]"),
    ("force", "force FX,FY [REDUCTION]   direct guidance"),
    ("body-force", "body-force 1,2 FX,FY | off"),
    ("gas", "compressible (compressibility = gas)"),
    ("liquid", "incompressible (compressibility = liquid)"),
    ("inject", "inject on|off   adaptive deployment"),
    (
        "json",
        "json {...}   send a raw JSON command; json status   the raw status reply",
    ),
    ("help", "this list"),
    ("quit", "leave the console (the swarm keeps running)"),
];

fn ids(s: &str) -> Result<Vec<u32>, String> {
    s.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            p.trim()
                .parse::<u32>()
                .map_err(|_| format!("`{}` is not a robot id", p.trim()))
        })
        .collect()
}

fn number(s: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| format!("`{s}` is not a finite number"))
}

/// A VALUE word: a number, `true`/`false`, or else a string (`liquid`, `inf`).
fn value(s: &str) -> Value {
    if let Ok(n) = s.parse::<f64>() {
        if let Some(n) = serde_json::Number::from_f64(n) {
            return Value::Number(n);
        }
    }
    match s {
        "true" => Value::Bool(true),
        "false" => Value::Bool(false),
        _ => Value::String(s.to_string()),
    }
}

/// Split off trailing `robots IDS` / `group NAME` / `force F` options.
struct Opts {
    robots: Option<Vec<u32>>,
    group: Option<String>,
    force: Option<f64>,
}

fn opts<'a>(words: &[&'a str]) -> Result<(Vec<&'a str>, Opts), String> {
    let mut rest = Vec::new();
    let mut o = Opts {
        robots: None,
        group: None,
        force: None,
    };
    let mut it = words.iter();
    while let Some(w) = it.next() {
        match *w {
            "robots" | "robot" => {
                o.robots = Some(ids(it
                    .next()
                    .ok_or("`robots` needs ids, e.g. robots 1,2")?)?)
            }
            "group" => o.group = Some(it.next().ok_or("`group` needs a name")?.to_string()),
            "force" => o.force = Some(number(it.next().ok_or("`force` needs a number")?)?),
            _ => rest.push(*w),
        }
    }
    Ok((rest, o))
}

fn with_target(mut v: Value, o: &Opts) -> Value {
    if let Some(r) = &o.robots {
        v["robots"] = json!(r);
    }
    if let Some(g) = &o.group {
        v["group"] = json!(g);
    }
    v
}

/// Parse one console line.
pub fn parse_line(line: &str) -> Result<Line, String> {
    let line = line.trim();
    if line.is_empty() || line.starts_with('#') {
        return Ok(Line::Empty);
    }
    let (head, tail) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
    let words: Vec<&str> = tail.split_whitespace().collect();
    let send = |v: Value| Ok(Line::Send(v));
    match head {
        "help" | "?" => Ok(Line::Help),
        "quit" | "exit" => Ok(Line::Quit),
        "status" => Ok(Line::Status),
        "get" => send(json!({"cmd": "get"})),
        // The whole reply, as `send` prints it, for what the summary leaves out.
        "json" if tail.trim() == "status" => send(status_command()),
        "json" => serde_json::from_str(tail)
            .map(Line::Send)
            .map_err(|e| format!("not JSON (or `json status`): {e}")),
        "gas" | "liquid" => send(json!({"cmd": "set", "param": "compressibility", "value": head})),
        "inject" => match words.as_slice() {
            ["on"] => send(json!({"cmd": "inject", "on": true})),
            ["off"] => send(json!({"cmd": "inject", "on": false})),
            _ => Err("usage: inject on|off".into()),
        },
        "set" => {
            let (rest, o) = opts(&words)?;
            match rest.as_slice() {
                [param, v] => send(with_target(
                    json!({"cmd": "set", "param": param, "value": value(v)}),
                    &o,
                )),
                _ => Err("usage: set PARAM VALUE [robots 1,2 | group NAME]".into()),
            }
        }
        "unset" => {
            let (rest, o) = opts(&words)?;
            match rest.as_slice() {
                [param] => send(with_target(json!({"cmd": "unset", "param": param}), &o)),
                _ => Err("usage: unset PARAM (robots 1,2 | group NAME)".into()),
            }
        }
        "group" => match words.as_slice() {
            [name] => send(json!({"cmd": "group", "name": name, "robots": []})),
            [name, list] => send(json!({"cmd": "group", "name": name, "robots": ids(list)?})),
            _ => Err("usage: group NAME 1,2,3".into()),
        },
        "waypoints" | "append" => {
            let (rest, o) = opts(&words)?;
            if rest.is_empty() {
                return Err(format!("usage: {head} X,Y [X,Y ...]"));
            }
            let points = rest
                .iter()
                .map(|p| parse_point(p))
                .collect::<Result<Vec<_>, _>>()?;
            let mut v = json!({"cmd": "waypoints", "points": points});
            if head == "append" {
                v["append"] = json!(true);
            }
            if let Some(f) = o.force {
                v["force_magnitude"] = json!(f);
            }
            send(with_target(v, &o))
        }
        "clear" => {
            let (_, o) = opts(&words)?;
            send(with_target(json!({"cmd": "clear_waypoints"}), &o))
        }
        "target" => {
            let (rest, o) = opts(&words)?;
            match rest.as_slice() {
                [p] => {
                    let mut v = json!({"cmd": "target", "point": parse_point(p)?});
                    if let Some(f) = o.force {
                        v["force_magnitude"] = json!(f);
                    }
                    send(with_target(v, &o))
                }
                _ => Err("usage: target X,Y [force F]".into()),
            }
        }
        "force" => {
            let (rest, o) = opts(&words)?;
            let v = match rest.as_slice() {
                [f] => json!({"cmd": "force", "force": parse_point(f)?}),
                [f, r] => {
                    json!({"cmd": "force", "force": parse_point(f)?, "reduction": number(r)?})
                }
                _ => return Err("usage: force FX,FY [REDUCTION]".into()),
            };
            send(with_target(v, &o))
        }
        "body-force" | "body_force" => match words.as_slice() {
            [list, "off"] => {
                send(json!({"cmd": "body_force", "robots": ids(list)?, "force": null}))
            }
            [list, f] => {
                send(json!({"cmd": "body_force", "robots": ids(list)?, "force": parse_point(f)?}))
            }
            _ => Err("usage: body-force 1,2 FX,FY | off".into()),
        },
        other => Err(format!("unknown command `{other}`; `help` lists them")),
    }
}

/// The help text.
pub fn help() -> String {
    let mut s = String::from("commands:\n");
    for (name, what) in COMMANDS {
        s.push_str(&format!("  {name:<11} {what}\n"));
    }
    s.push_str(&format!(
        "parameters: {}\n",
        fluidswarm_scenario::ccl::fluid_param_names().join(", ")
    ));
    s
}

/// Completion candidates for the word being typed at `pos`.
pub fn complete(line: &str, pos: usize) -> (usize, Vec<String>) {
    let before = line.get(..pos).unwrap_or(line);
    let start = before.rfind(char::is_whitespace).map_or(0, |i| i + 1);
    let word = &before[start..];
    let words: Vec<&str> = before[..start].split_whitespace().collect();
    let pool: Vec<String> = match words.as_slice() {
        [] => COMMANDS.iter().map(|(c, _)| c.to_string()).collect(),
        ["set"] => fluidswarm_scenario::ccl::fluid_param_names(),
        ["unset"] => {
            let mut p = fluidswarm_scenario::ccl::fluid_param_names();
            p.push("guidance".into());
            p
        }
        ["inject"] => vec!["on".into(), "off".into()],
        ["json"] => vec!["status".into()],
        ["set", "compressibility"] => vec!["gas".into(), "liquid".into(), "liquid_linear".into()],
        ["set", "flow"] => ["inviscid", "friction", "stress", "both"]
            .map(String::from)
            .to_vec(),
        _ => vec!["robots".into(), "group".into(), "force".into()],
    };
    let mut c: Vec<String> = pool.into_iter().filter(|p| p.starts_with(word)).collect();
    c.sort();
    (start, c)
}

/// rustyline glue: completion from [`complete`], nothing else.
#[derive(Debug, Default)]
pub struct ConsoleHelper;

impl Completer for ConsoleHelper {
    type Candidate = String;
    fn complete(
        &self,
        line: &str,
        pos: usize,
        _ctx: &rustyline::Context<'_>,
    ) -> rustyline::Result<(usize, Vec<String>)> {
        Ok(complete(line, pos))
    }
}

impl Hinter for ConsoleHelper {
    type Hint = String;
}
impl Highlighter for ConsoleHelper {}
impl Validator for ConsoleHelper {}
impl rustyline::Helper for ConsoleHelper {}

#[cfg(test)]
mod tests {
    use super::*;

    fn sent(line: &str) -> Value {
        match parse_line(line) {
            Ok(Line::Send(v)) => v,
            other => panic!("{line}: {other:?}"),
        }
    }

    #[test]
    fn lines_become_api_commands() {
        assert_eq!(parse_line("status"), Ok(Line::Status));
        assert_eq!(sent("json status"), json!({"cmd": "status"}));
        assert_eq!(sent(" json  status "), json!({"cmd": "status"}));
        assert_eq!(sent(r#"json {"cmd":"status"}"#), json!({"cmd": "status"}));
        assert_eq!(
            sent("set gas_constant 0.5"),
            json!({"cmd": "set", "param": "gas_constant", "value": 0.5})
        );
        assert_eq!(
            sent("set mass 2 robots 1,2"),
            json!({"cmd": "set", "param": "mass", "value": 2.0, "robots": [1, 2]})
        );
        assert_eq!(
            sent("set damping inf"),
            json!({"cmd": "set", "param": "damping", "value": "inf"})
        );
        assert_eq!(
            sent("liquid"),
            json!({"cmd": "set", "param": "compressibility", "value": "liquid"})
        );
        assert_eq!(
            sent("waypoints 16,16 39,7 force 4"),
            json!({"cmd": "waypoints", "points": [[16.0, 16.0], [39.0, 7.0]], "force_magnitude": 4.0})
        );
        assert_eq!(
            sent("append 49,17"),
            json!({"cmd": "waypoints", "points": [[49.0, 17.0]], "append": true})
        );
        assert_eq!(sent("clear"), json!({"cmd": "clear_waypoints"}));
        assert_eq!(
            sent("force 10,-2 0.94"),
            json!({"cmd": "force", "force": [10.0, -2.0], "reduction": 0.94})
        );
        assert_eq!(sent("inject off"), json!({"cmd": "inject", "on": false}));
        assert_eq!(
            sent("body-force 3 off"),
            json!({"cmd": "body_force", "robots": [3], "force": null})
        );
        assert_eq!(sent(r#"json {"cmd":"get"}"#), json!({"cmd": "get"}));
        assert_eq!(parse_line("  "), Ok(Line::Empty));
        assert_eq!(parse_line("help"), Ok(Line::Help));
        assert_eq!(parse_line("quit"), Ok(Line::Quit));
    }

    #[test]
    fn bad_lines_say_why() {
        for bad in [
            "fly",
            "set gas_constant",
            "waypoints",
            "waypoints 1",
            "waypoints nan,1",
            "target 1,2 3,4",
            "inject maybe",
            "set mass 1 robots a",
            "json {",
            "json statu",
            "json status now",
        ] {
            assert!(parse_line(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn completion_offers_commands_parameters_and_values() {
        assert_eq!(complete("sta", 3), (0, vec!["status".to_string()]));
        let (start, c) = complete("set gas_c", 9);
        assert_eq!((start, c), (4, vec!["gas_constant".to_string()]));
        assert_eq!(
            complete("inject o", 8).1,
            vec!["off".to_string(), "on".to_string()]
        );
        assert!(complete("set compressibility l", 21)
            .1
            .contains(&"liquid".to_string()));
        assert_eq!(complete("json s", 6), (5, vec!["status".to_string()]));
    }

    #[test]
    fn help_names_the_raw_status_reply() {
        let help = help();
        assert!(
            help.lines().any(|l| l
                == "  json        json {...}   send a raw JSON command; json status   the raw status reply"),
            "{help}"
        );
        assert!(
            help.lines()
                .any(|l| l.starts_with("  status      a summary: ")),
            "{help}"
        );
    }
}
