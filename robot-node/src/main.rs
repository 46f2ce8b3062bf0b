//! `robot-node`: parse the command line and hand over to the library.

use std::process::ExitCode;

use clap::Parser;
use robot_node::NodeArgs;

fn main() -> ExitCode {
    let args = NodeArgs::parse();
    if let Err(e) = fluidswarm_bus::init_tracing(args.log_file.as_deref()) {
        eprintln!("robot-node: {e:#}");
        return ExitCode::from(2);
    }
    // zenoh runs five thread pools by default (rx with 2 workers). A node has one link
    // and a few messages a tick, and hundreds of nodes share a small machine: two
    // workers are enough (robot_node::ZENOH_RUNTIME). The operator's ZENOH_RUNTIME wins.
    // Set before any thread exists (zenoh reads it once, at first use).
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        std::env::set_var("ZENOH_RUNTIME", robot_node::ZENOH_RUNTIME);
    }
    let to_file = args.log_file.is_some();
    match robot_node::run_blocking(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            if to_file {
                // The launcher and the operator read stderr, whatever the log goes to.
                eprintln!("robot-node: {e:#}");
            }
            ExitCode::FAILURE
        }
    }
}
