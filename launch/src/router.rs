//! `swarm-launch router`: a zenoh router for a run spread over hosts — zenoh's own
//! router mode in this process, so every host runs the same build and flags. With
//! `--access DIR` it loads the run's `router.json5`: the dictionary of every role's
//! password and the role table as access control, so the router enforces the run's
//! roles as world-sim does when it is the hub.

use std::path::PathBuf;

use anyhow::{anyhow, Context};
use fluidswarm_access::AccessDir;
use fluidswarm_bus::{session_config, BusArgs, Mode, Role, Shutdown};
use serde_json::Value;

/// zenoh's runtime threads for the router (`ZENOH_RUNTIME`, unless set): zenoh closes a
/// lost host's TCP links with SO_LINGER, which blocks the receive thread doing it for up
/// to 10 s per link; with zenoh's default of two receive threads, two dead links stop
/// all routing for that long. 16 keep the router routing while up to 15 links of lost
/// hosts close at once (docs/reliability.md, "Lost host").
pub const ZENOH_RUNTIME: &str = "(rx: (worker_threads: 16))";

/// Command line of `swarm-launch router`.
#[derive(Debug, Clone, clap::Args)]
pub struct RouterArgs {
    /// Endpoint to listen on (repeatable), e.g. tcp/0.0.0.0:7447; wins over the file's.
    #[arg(long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// A run's access directory (`swarm-launch access init`): serve with its
    /// `router.json5` (credentials and access control).
    #[arg(long, value_name = "DIR")]
    pub access: Option<PathBuf>,
    /// A zenoh configuration (json5): the router's whole configuration, or with
    /// `--access` settings written on top of its `router.json5` (e.g. a shorter
    /// `block/wait_before_close` than the clients').
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Log to this file instead of stderr.
    #[arg(long, value_name = "FILE")]
    pub log_file: Option<PathBuf>,
}

impl RouterArgs {
    /// The session flags of the router: router mode, our listeners, the chosen file.
    pub fn bus(&self) -> anyhow::Result<BusArgs> {
        let zenoh_config = match &self.access {
            Some(dir) => Some(AccessDir::open(dir)?.router()?),
            None => self.zenoh_config.clone(),
        };
        Ok(BusArgs {
            listen: self.listen.clone(),
            zenoh_config,
            mode: Some(Mode::Router),
            ..BusArgs::default()
        })
    }

    /// The router's whole configuration: [`RouterArgs::bus`], then (with `--access`)
    /// every setting of `--zenoh-config` on top, then the flags again.
    pub fn config(&self) -> anyhow::Result<zenoh::Config> {
        let bus = self.bus()?;
        let mut config = session_config(&bus, Role::Hub)?;
        if let (Some(_), Some(file)) = (&self.access, &self.zenoh_config) {
            let text = std::fs::read_to_string(file)
                .with_context(|| format!("reading {}", file.display()))?;
            let over: Value =
                json5::from_str(&text).map_err(|e| anyhow!("{}: {e}", file.display()))?;
            let mut leaves = Vec::new();
            flatten("", &over, &mut leaves);
            for (key, value) in leaves {
                config
                    .insert_json5(&key, &value.to_string())
                    .map_err(|e| anyhow!("{}: setting `{key}`: {e}", file.display()))?;
            }
            // The flags still win over the file.
            let again = session_config(&bus, Role::Hub)?;
            for key in ["mode", "listen/endpoints"] {
                if let Ok(v) = again.get_json(key) {
                    config
                        .insert_json5(key, &v)
                        .map_err(|e| anyhow!("setting `{key}`: {e}"))?;
                }
            }
        }
        Ok(config)
    }
}

/// Every non-object value of `v` with its `a/b/c` path.
fn flatten(path: &str, v: &Value, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Object(map) if !map.is_empty() => {
            for (k, child) in map {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}/{k}")
                };
                flatten(&p, child, out);
            }
        }
        _ => out.push((path.to_owned(), v.clone())),
    }
}

/// Route until `shutdown` (SIGINT/SIGTERM), then close the session.
pub async fn serve(args: RouterArgs, shutdown: Shutdown) -> anyhow::Result<()> {
    let config = args.config()?;
    let listening = config.get_json("listen/endpoints").unwrap_or_default();
    let session = zenoh::open(config)
        .await
        .map_err(|e| anyhow!("starting the router (listen {listening}): {e}"))?;
    tracing::info!(
        zid = %session.zid(),
        listen = %listening,
        access = args.access.is_some(),
        "router serving"
    );
    // The hub of a run across hosts: the sessions it turns away, and the links it closes
    // because nothing came on them for a lease (a host lost, or starved), in its log.
    let refusals = tokio::spawn(fluidswarm_bus::refused::report());
    let expiries = tokio::spawn(fluidswarm_bus::expired::report());
    shutdown.recv().await;
    refusals.abort();
    expiries.abort();
    tracing::info!("shutdown requested: closing the router");
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the router session: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_router_runs_in_router_mode_on_the_listen_flag() -> anyhow::Result<()> {
        let args = RouterArgs {
            listen: vec!["tcp/127.0.0.1:17447".into()],
            access: None,
            zenoh_config: None,
            log_file: None,
        };
        let c = args.config()?;
        assert_eq!(
            c.get_json("mode").map_err(|e| anyhow::anyhow!("{e}"))?,
            "\"router\""
        );
        assert_eq!(
            c.get_json("listen/endpoints")
                .map_err(|e| anyhow::anyhow!("{e}"))?,
            "[\"tcp/127.0.0.1:17447\"]"
        );
        Ok(())
    }

    #[test]
    fn a_missing_access_directory_is_refused_by_name() {
        let args = RouterArgs {
            listen: vec![],
            access: Some("/nonexistent/fluidswarm-access".into()),
            zenoh_config: None,
            log_file: None,
        };
        let e = args
            .config()
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("/nonexistent/fluidswarm-access"), "{e}");
    }

    #[test]
    fn settings_of_the_file_go_on_top_of_the_access_directory() -> anyhow::Result<()> {
        let top = std::env::temp_dir().join(format!("fluidswarm-router-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&top);
        std::fs::create_dir_all(&top)?;
        fluidswarm_access::AccessDir::create(
            &top.join("access"),
            &fluidswarm_access::Plan {
                run: "r1".into(),
                endpoint: "tcp/127.0.0.1:17448".into(),
                robots: vec![0, 1],
                hosts: Vec::new(),
                base: None,
                ros2: Default::default(),
            },
        )?;
        let over = top.join("router-extra.json5");
        std::fs::write(
            &over,
            "{ transport: { link: { tx: { queue: { congestion_control: { block: { wait_before_close: 500000 } } } } } } }",
        )?;
        let args = RouterArgs {
            listen: vec!["tcp/127.0.0.1:17449".into()],
            access: Some(top.join("access")),
            zenoh_config: Some(over),
            log_file: None,
        };
        let c = args.config()?;
        let get = |k: &str| c.get_json(k).map_err(|e| anyhow::anyhow!("{e}"));
        assert_eq!(get("mode")?, "\"router\"");
        assert_eq!(
            get("access_control/enabled")?,
            "true",
            "the run's roles are enforced"
        );
        assert_eq!(
            get("transport/link/tx/queue/congestion_control/block/wait_before_close")?,
            "500000"
        );
        assert_eq!(get("listen/endpoints")?, "[\"tcp/127.0.0.1:17449\"]");
        std::fs::remove_dir_all(&top)?;
        Ok(())
    }
}
