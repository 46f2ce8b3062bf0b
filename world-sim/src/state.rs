//! State serving: the `world/state` queryable answers any client (the CCL, tools) with
//! the bodies after the last tick, the snapshot [`World`](crate::world::World) replaces in `record`.

use std::sync::{Arc, Mutex};

use anyhow::Context;
use fluidswarm_protocol::{Keys, WorldState};
use zenoh::Session;

use crate::zerr;

/// Answer `world/state` queries with the latest snapshot until the session closes.
pub(crate) async fn serve_state(
    session: &Session,
    keys: &Keys,
    snapshot: Arc<Mutex<WorldState>>,
) -> anyhow::Result<()> {
    let key = keys.world_state();
    let queryable = session
        .declare_queryable(&key)
        .await
        .map_err(zerr)
        .context("declaring the world/state queryable")?;
    tokio::spawn(async move {
        while let Ok(query) = queryable.recv_async().await {
            let json = snapshot
                .lock()
                .map(|s| s.to_json())
                .unwrap_or_else(|p| p.into_inner().to_json());
            if let Err(e) = query.reply(key.as_str(), json).await {
                tracing::debug!("answering a world/state query: {e}");
            }
        }
    });
    Ok(())
}
