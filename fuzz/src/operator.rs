//! `ccl_apply` (feature `operator`): what ccl-operator does with a command it received —
//! [`CclCommand::from_json`], then [`ParamState::apply`] — for a sequence of commands.

use ccl_operator::console::{parse_line, Line};
use ccl_operator::state::ParamState;
use fluidswarm_fdl::{FluidParams, Guidance};
use fluidswarm_protocol::{decode, encode, CclCommand, Message, ParamSet};

/// Most commands taken from one input.
pub const MAX_COMMANDS: usize = 16;

/// The scenario's `guidance.force_magnitude` the operator passes to `apply`.
const DEFAULT_FORCE_MAGNITUDE: f64 = 5.0;

/// One command per line: a console line (`set mass 2 robots 1,2`), or JSON if the line
/// starts with `{`. After every command, accepted or refused:
///
/// - a refused command changed nothing; an accepted one bumped the version by one exactly
///   when the rendered set changed;
/// - the state renders a [`ParamSet`] that validates and survives the bus round trip;
/// - the state survives the JSON round trip of the state file.
pub fn ccl_apply(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let mut state = ParamState::initial(FluidParams::default(), Guidance::None);
    for line in text.lines().take(MAX_COMMANDS) {
        let json = if line.trim_start().starts_with('{') {
            line.as_bytes().to_vec()
        } else {
            match parse_line(line) {
                Ok(Line::Send(v)) => v.to_string().into_bytes(),
                Ok(_) => continue,
                Err(e) => {
                    assert!(!e.is_empty(), "empty console error");
                    continue;
                }
            }
        };
        let Ok(cmd) = CclCommand::from_json(&json) else {
            continue;
        };
        let before = state.clone();
        let before_set = match before.param_set() {
            Ok(s) => s,
            Err(e) => panic!("state before `{line}` does not render: {e}"),
        };
        match state.apply(&cmd, DEFAULT_FORCE_MAGNITUDE) {
            Err(e) => {
                assert!(!e.is_empty(), "empty refusal");
                assert_eq!(state, before, "refused `{line}` ({e}) changed the state");
            }
            Ok(changed) => {
                let set = match state.param_set() {
                    Ok(s) => s,
                    Err(e) => panic!("state after accepted `{line}` does not render: {e}"),
                };
                let same = set.global == before_set.global
                    && set.guidance == before_set.guidance
                    && set.overrides == before_set.overrides;
                assert_eq!(changed, !same, "`{line}`: apply said changed={changed}");
                let expected = before.version + u64::from(changed);
                assert_eq!(state.version, expected, "`{line}`: version");
            }
        }
        check_state(&state, line);
    }
}

fn check_state(state: &ParamState, line: &str) {
    let set = match state.param_set() {
        Ok(s) => s,
        Err(e) => panic!("after `{line}`: state does not render: {e}"),
    };
    if let Err(e) = set.validate() {
        panic!("after `{line}`: rendered set does not validate: {e}");
    }
    match decode::<ParamSet>(&encode(&set)) {
        Ok(back) => assert_eq!(back, set, "after `{line}`: bus round trip"),
        Err(e) => panic!("after `{line}`: rendered set does not decode: {e}"),
    }
    let json = match serde_json::to_string(state) {
        Ok(j) => j,
        Err(e) => panic!("after `{line}`: state does not serialise: {e}"),
    };
    match serde_json::from_str::<ParamState>(&json) {
        Ok(back) => crate::assert_json_round_trip(&back, state, "state file", &json),
        Err(e) => panic!("after `{line}`: state file does not load: {e}\n{json}"),
    }
}
