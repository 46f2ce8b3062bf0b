//! `swarm-launch`: thin wiring around the library.

use std::process::ExitCode;

use clap::Parser;
use fluidswarm_bus::Shutdown;
use swarm_launch::{Cli, Command};

fn main() -> ExitCode {
    let cli = Cli::parse();
    if std::env::var_os("RUST_LOG").is_some() {
        let _ = fluidswarm_bus::init_tracing(None);
    }
    match cli.command {
        Command::Report { dir, at } => match swarm_launch::report::report(&dir, &at) {
            Ok(w) => {
                for f in &w.files {
                    println!("{}", f.display());
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("swarm-launch: {e:#}");
                ExitCode::FAILURE
            }
        },
        Command::Compare { dirs, metric, out } => {
            match swarm_launch::report::compare(&dirs, &metric, &out) {
                Ok(()) => {
                    println!("{}", out.display());
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("swarm-launch: {e:#}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Terrain { kind, out } => match swarm_launch::terrain_gen::write(kind, &out) {
            Ok(g) => {
                println!("{} ({}×{} px)", out.display(), g.width, g.height);
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("swarm-launch: {e:#}");
                ExitCode::FAILURE
            }
        },
        Command::Check { scenario, set } => match swarm_launch::check(&scenario, &set) {
            Ok(s) => {
                println!(
                    "{}: ok ({} robots, {} s, {:?} clock)",
                    scenario.display(),
                    s.robots.count,
                    s.duration,
                    s.clock
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("swarm-launch: {e:#}");
                ExitCode::FAILURE
            }
        },
        Command::Run(args) => {
            // The launcher forks its children from this (main) thread: their
            // parent-death signal is tied to it.
            let runtime = match tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
            {
                Ok(rt) => rt,
                Err(e) => {
                    eprintln!("swarm-launch: starting the async runtime: {e}");
                    return ExitCode::FAILURE;
                }
            };
            let quiet = args.quiet;
            let result = runtime.block_on(async {
                let shutdown = Shutdown::new();
                shutdown.listen_for_signals()?;
                swarm_launch::run(args, shutdown).await
            });
            match result {
                Ok((dir, summary)) => {
                    if !quiet {
                        println!("{}", dir.display());
                    }
                    if summary.end_reason == "duration" {
                        ExitCode::SUCCESS
                    } else {
                        eprintln!("swarm-launch: run ended early: {}", summary.end_reason);
                        ExitCode::FAILURE
                    }
                }
                Err(e) => {
                    eprintln!("swarm-launch: {e:#}");
                    ExitCode::FAILURE
                }
            }
        }
    }
}
