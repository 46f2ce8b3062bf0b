//! # fluidswarm-ccl-client — talking to a run's CCL
//!
//! The client side of ccl-operator's JSON command API (docs/operator.md): one JSON
//! command to `ccl/command`, one JSON reply back ([`request`], [`is_ok`]), and the
//! `status` command ([`status_command`]). ccl-operator's `send` and console use it, and
//! so does any library that steers a run (the viewer), without depending on the
//! operator's binary crate. What any zenoh client can do; nothing here decides.

use std::time::Duration;

use anyhow::{anyhow, bail, Context};
use fluidswarm_protocol::Keys;
use serde_json::{json, Value};
use zenoh::Session;

/// How long a command waits for the operator's reply.
pub const REPLY_TIMEOUT: Duration = Duration::from_secs(5);

/// Send `json` to the operator of the run and return its reply (a JSON object).
pub async fn request(session: &Session, keys: &Keys, json: &str) -> anyhow::Result<Value> {
    let key = keys.ccl_command();
    let replies = session
        .get(&key)
        .payload(json.to_owned())
        .timeout(REPLY_TIMEOUT)
        .await
        .map_err(|e| anyhow!("{e}"))
        .with_context(|| format!("querying {key}"))?;
    // The first reply is the answer (one operator serves a run).
    if let Ok(reply) = replies.recv_async().await {
        match reply.result() {
            Ok(sample) => {
                let bytes = sample.payload().to_bytes();
                return serde_json::from_slice(&bytes)
                    .with_context(|| format!("the reply on {key} is not JSON"));
            }
            Err(e) => {
                let text = String::from_utf8_lossy(&e.payload().to_bytes()).into_owned();
                bail!("error reply on {key}: {text}");
            }
        }
    }
    bail!(
        "no ccl-operator answered on {key} within {:?} (is `ccl-operator serve --run {}` running?)",
        REPLY_TIMEOUT,
        keys.run()
    )
}

/// Whether a reply says `"ok": true`.
pub fn is_ok(reply: &Value) -> bool {
    reply.get("ok").and_then(Value::as_bool) == Some(true)
}

/// The API's `status` command: the console's `status` and `json status`, the viewer's
/// parameter reads.
pub fn status_command() -> Value {
    json!({"cmd": "status"})
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_boolean_true_ok_is_ok() {
        assert!(is_ok(&json!({"ok": true, "version": 3})));
        assert!(!is_ok(&json!({"ok": false, "error": "refused"})));
        assert!(!is_ok(&json!({"ok": "true"})));
        assert!(!is_ok(&json!({"version": 3})));
        assert!(!is_ok(&json!([true])));
    }

    #[test]
    fn the_status_command_is_what_the_api_parses_as_status() {
        use fluidswarm_protocol::CclCommand;
        let cmd = status_command().to_string();
        assert_eq!(
            CclCommand::from_json(cmd.as_bytes()),
            Ok(CclCommand::Status {})
        );
    }
}
