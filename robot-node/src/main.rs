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
    // zenoh's receive runtime defaults to 2 workers; hundreds of nodes share a small
    // machine, so one is enough here unless the operator says otherwise. Set before any
    // thread exists (zenoh reads it once, at first use).
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        std::env::set_var("ZENOH_RUNTIME", "(rx: (worker_threads: 1))");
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
