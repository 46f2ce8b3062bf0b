//! The API's client side: one JSON command to `ccl/command`, one JSON reply back — what
//! `send` and the console do, and what any zenoh client can do (docs/operator.md).

use std::time::Duration;

use anyhow::{anyhow, bail, Context};
use fluidswarm_protocol::Keys;
use zenoh::Session;

/// How long a command waits for the operator's reply.
pub const REPLY_TIMEOUT: Duration = Duration::from_secs(5);

/// Send `json` to the operator of the run and return its reply (a JSON object).
pub async fn request(
    session: &Session,
    keys: &Keys,
    json: &str,
) -> anyhow::Result<serde_json::Value> {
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
pub fn is_ok(reply: &serde_json::Value) -> bool {
    reply.get("ok").and_then(serde_json::Value::as_bool) == Some(true)
}
