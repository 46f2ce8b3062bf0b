//! Injection on other hosts: instead of starting an injected robot-node itself, the
//! operator asks the agents of `--deploy-hosts` on `host/<name>/deploy`, in the order
//! given, until one starts it. An agent refuses what it cannot do (an id it holds no
//! credentials for, one already running there) with a reason, and the next is asked.

use std::time::Duration;

use fluidswarm_bus::{decode_payload, RejectLog};
use fluidswarm_protocol::{
    encode, DeployOutcome, DeployReply, DeployRequest, HostName, Keys, PROTOCOL_VERSION,
};
use zenoh::Session;

/// How long one agent may take to answer (it only forks a process).
pub const DEPLOY_TIMEOUT: Duration = Duration::from_secs(2);

/// Ask `hosts` in order to start robot `id` at `spawn`: the host that did and the pid,
/// or every host's reason.
pub async fn deploy(
    session: &Session,
    keys: &Keys,
    hosts: &[HostName],
    id: u32,
    spawn: [f64; 2],
    rejects: &RejectLog,
) -> Result<(HostName, u32), String> {
    let req = DeployRequest {
        version: PROTOCOL_VERSION,
        id,
        spawn,
    };
    let mut reasons = Vec::new();
    for &host in hosts {
        match ask(session, keys, host, &req, rejects).await {
            Ok(pid) => return Ok((host, pid)),
            Err(why) => reasons.push(format!("{host}: {why}")),
        }
    }
    Err(reasons.join("; "))
}

/// One agent's answer: its pid, or why not.
async fn ask(
    session: &Session,
    keys: &Keys,
    host: HostName,
    req: &DeployRequest,
    rejects: &RejectLog,
) -> Result<u32, String> {
    let key = keys.host_deploy(host);
    let replies = session
        .get(&key)
        .payload(encode(req))
        .timeout(DEPLOY_TIMEOUT)
        .await
        .map_err(|e| format!("asking {key}: {e}"))?;
    while let Ok(reply) = replies.recv_async().await {
        let Ok(sample) = reply.result() else { continue };
        match decode_payload::<DeployReply>(sample.payload()) {
            Ok(r) if r.id == req.id => {
                return match r.outcome {
                    DeployOutcome::Started { pid } => Ok(pid),
                    DeployOutcome::Refused { reason } => Err(reason),
                }
            }
            Ok(r) => {
                let why = format!("a reply for robot {} to a request for {}", r.id, req.id);
                rejects.reject("deploy", "id", &why);
            }
            Err(e) => rejects.reject("deploy", e.kind(), &e),
        }
    }
    Err(format!("no answer within {DEPLOY_TIMEOUT:?}"))
}
