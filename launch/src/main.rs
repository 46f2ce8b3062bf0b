//! `swarm-launch`: thin wiring around the library.

// The oracle's tick runs on several threads (rayon): with glibc's allocator its small
// allocations waited on arena locks, and two threads ran slower than one
// (docs/performance.md, "Ten thousand robots in one process").
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use std::future::Future;
use std::process::ExitCode;

use clap::Parser;
use fluidswarm_bus::Shutdown;
use swarm_launch::{Cli, Command};

/// Run `f` on a tokio runtime with Ctrl-C/SIGTERM wired to a [`Shutdown`].
///
/// The future runs on this (main) thread, which is the thread that forks children: their
/// parent-death signal is tied to it. zenoh needs a multi-thread runtime where it is used.
fn block_on<T, F, Fut>(workers: usize, f: F) -> anyhow::Result<T>
where
    F: FnOnce(Shutdown) -> Fut,
    Fut: Future<Output = anyhow::Result<T>>,
{
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(workers)
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let shutdown = Shutdown::new();
        shutdown.listen_for_signals()?;
        f(shutdown).await
    })
}

fn fail(e: anyhow::Error) -> ExitCode {
    eprintln!("swarm-launch: {e:#}");
    ExitCode::FAILURE
}

/// A run's exit status: success only if it ran its whole duration.
fn run_ended(quiet: bool, dir: &std::path::Path, summary: &world_sim::Summary) -> ExitCode {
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    match &cli.command {
        // Services log what they do, like world-sim.
        Command::Router(args) => {
            if let Err(e) = fluidswarm_bus::init_tracing(args.log_file.as_deref()) {
                return fail(e);
            }
        }
        Command::View(args) => {
            if let Err(e) = fluidswarm_bus::init_tracing(args.log_file.as_deref()) {
                return fail(e);
            }
        }
        Command::Robots(_) | Command::World(_) | Command::Region(_) => {
            let _ = fluidswarm_bus::init_tracing(None);
        }
        _ if std::env::var_os("RUST_LOG").is_some() => {
            let _ = fluidswarm_bus::init_tracing(None);
        }
        _ => {}
    }
    match cli.command {
        Command::Router(args) => {
            // zenoh closes a dead host's TCP link with SO_LINGER (10 s): each close can
            // hold one of its receive threads that long, and with its default two a host
            // with two robots stalls the whole router. Spare threads keep it routing.
            if std::env::var_os("ZENOH_RUNTIME").is_none() {
                std::env::set_var("ZENOH_RUNTIME", swarm_launch::router::ZENOH_RUNTIME);
            }
            match block_on(2, |s| swarm_launch::router::serve(args, s)) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => fail(e),
            }
        }
        Command::World(args) => {
            let quiet = args.quiet;
            match block_on(1, |s| swarm_launch::world_side::world(args, s)) {
                Ok((dir, summary)) => run_ended(quiet, &dir, &summary),
                Err(e) => fail(e),
            }
        }
        Command::Region(args) => match block_on(1, |s| swarm_launch::region::region(args, s)) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(e),
        },
        Command::Robots(args) => match block_on(1, |s| swarm_launch::robots::robots(args, s)) {
            Ok(end) if end.failed.is_empty() => ExitCode::SUCCESS,
            Ok(end) => {
                for (id, status) in &end.failed {
                    eprintln!("swarm-launch: robot-node {id}: {status}");
                }
                ExitCode::FAILURE
            }
            Err(e) => fail(e),
        },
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
        Command::Animate(args) => match swarm_launch::animate::command(&args) {
            Ok(a) => {
                println!("{}", swarm_launch::animate::describe(&a));
                ExitCode::SUCCESS
            }
            Err(e) => fail(e),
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
        Command::View(args) => match block_on(2, |s| swarm_launch::view::view(args, s)) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(e),
        },
        Command::Access(cmd) => match swarm_launch::access::command(cmd) {
            Ok(msg) => {
                println!("{msg}");
                ExitCode::SUCCESS
            }
            Err(e) => fail(e),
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
            Err(e) => fail(e),
        },
        Command::Run(args) => {
            let quiet = args.quiet;
            match block_on(1, |shutdown| swarm_launch::run(args, shutdown)) {
                Ok((dir, summary)) => run_ended(quiet, &dir, &summary),
                Err(e) => fail(e),
            }
        }
        Command::Experiments(args) => match swarm_launch::experiments::run(&args) {
            Ok(o) => {
                print!(
                    "{}",
                    fluidswarm_experiments::table::render(&o.seeds, &o.results)
                );
                let failed = o.failures();
                if failed.is_empty() {
                    ExitCode::SUCCESS
                } else {
                    for f in &failed {
                        eprintln!("swarm-launch: regression: {f}");
                    }
                    ExitCode::FAILURE
                }
            }
            Err(e) => fail(e),
        },
        Command::Sweep(args) => match swarm_launch::sweep::run(&args) {
            Ok(o) => {
                println!(
                    "{} runs; {} and {} plots in {}",
                    o.runs,
                    o.csv.display(),
                    o.plots.len(),
                    args.out.display()
                );
                for p in &o.seedless {
                    eprintln!(
                        "swarm-launch: note: every seed of {p} gave the same run (poses.csv byte for byte): the scenario draws nothing from its seed (no radio loss or noise, random placement, jitter or deployment), so its {} rows are one result",
                        args.seeds.0.len()
                    );
                }
                ExitCode::SUCCESS
            }
            Err(e) => fail(e),
        },
        Command::Calibrate(args) => match swarm_launch::calibrate::run(&args) {
            Ok(o) => {
                print!("{}", swarm_launch::calibrate::table(&o));
                if args.write {
                    println!(
                        "wrote {} = {} and its [[calibration]] into {}",
                        o.key,
                        o.values[o.chosen],
                        args.scenario.display()
                    );
                }
                ExitCode::SUCCESS
            }
            Err(e) => fail(e),
        },
        Command::Bench(args) => match block_on(2, |s| swarm_launch::bench::run(args, s)) {
            Ok(_) => ExitCode::SUCCESS,
            Err(e) => fail(e),
        },
        Command::Soak(args) => match block_on(1, |s| swarm_launch::soak::run(args, s)) {
            Ok(r) if r.panics.is_empty() && r.orphans.is_empty() && r.end_reason == "duration" => {
                ExitCode::SUCCESS
            }
            Ok(r) => {
                eprintln!(
                    "swarm-launch: soak failed: {} panics, {} orphans, ended by {}",
                    r.panics.len(),
                    r.orphans.len(),
                    r.end_reason
                );
                ExitCode::FAILURE
            }
            Err(e) => fail(e),
        },
        Command::EchoClient(args) => {
            // As lean as a robot-node: the same zenoh runtime, one worker.
            if std::env::var_os("ZENOH_RUNTIME").is_none() {
                std::env::set_var("ZENOH_RUNTIME", robot_node::ZENOH_RUNTIME);
            }
            match block_on(1, |s| swarm_launch::bench::echo_client(args, s)) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => fail(e),
            }
        }
    }
}
