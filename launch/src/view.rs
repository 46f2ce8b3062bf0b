//! `swarm-launch view`: the live Foxglove view of a run (`fluidswarm-viewer`), joined
//! with the run's viewer credentials, or the console's when `--commands` steers it.

use std::path::PathBuf;

use fluidswarm_access::AccessDir;
use fluidswarm_bus::Shutdown;

/// Command line of `swarm-launch view`.
#[derive(Debug, Clone, clap::Args)]
pub struct ViewCmd {
    /// The run's access directory (DIR/access of a run, or one from `swarm-launch access
    /// init`): `viewer.json5`, or `console.json5` with `--commands`; the run name is its.
    #[arg(long, value_name = "DIR")]
    pub access: Option<PathBuf>,
    /// Log to this file instead of stderr.
    #[arg(long, value_name = "FILE")]
    pub log_file: Option<PathBuf>,
    #[command(flatten)]
    pub view: fluidswarm_viewer::ViewArgs,
}

/// Serve the view until Ctrl-C/SIGTERM.
pub async fn view(cmd: ViewCmd, shutdown: Shutdown) -> anyhow::Result<()> {
    let mut args = cmd.view;
    if let Some(dir) = &cmd.access {
        let a = AccessDir::open(dir)?;
        args.bus.run = a.manifest().run.clone();
        args.bus.zenoh_config = Some(a.config(fluidswarm_viewer::role(args.commands))?);
    }
    fluidswarm_viewer::serve(args, shutdown).await
}
