//! `world-sim`: thin wiring around the library.

// The tick's frames and moves run on several threads (rayon); glibc's allocator makes
// their small allocations wait on each other's arena locks.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use clap::Parser;
use fluidswarm_bus::{init_tracing, Shutdown};
use world_sim::WorldArgs;

fn main() -> std::process::ExitCode {
    let args = WorldArgs::parse();
    if let Err(e) = init_tracing(args.log_file.as_deref()) {
        eprintln!("world-sim: {e:#}");
        return std::process::ExitCode::FAILURE;
    }
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("world-sim: starting the async runtime: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    let result = runtime.block_on(async {
        let shutdown = Shutdown::new();
        shutdown.listen_for_signals()?;
        world_sim::run(args, shutdown).await
    });
    match result {
        Ok(summary) => {
            tracing::info!(
                ticks = summary.ticks,
                ticks_per_second = summary.ticks_per_second,
                "world-sim done"
            );
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("{e:#}");
            eprintln!("world-sim: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
