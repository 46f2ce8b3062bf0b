//! `swarm-launch animate DIR` and `run --animate`: the command line of
//! [`fluidswarm_animate`], which draws the run as `DIR/animation.gif`.

use std::path::{Path, PathBuf};

use fluidswarm_animate::{Animation, Options};

/// Command line of `swarm-launch animate`.
#[derive(Debug, Clone, clap::Args)]
pub struct AnimateArgs {
    /// Run directory (holds scenario.toml and poses.csv; events.csv if any).
    pub dir: PathBuf,
    /// Sim seconds between frames.
    #[arg(long, value_name = "S", default_value_t = Options::default().every)]
    pub every: f64,
    /// Frames per second when played (the default plays 5 sim seconds a second).
    #[arg(long, default_value_t = Options::default().fps)]
    pub fps: f64,
    /// Pixels on the long side.
    #[arg(long, value_name = "PX", default_value_t = Options::default().size)]
    pub size: u32,
    /// Sim seconds of path in each robot's trail.
    #[arg(long, value_name = "S", default_value_t = Options::default().trail)]
    pub trail: f64,
    /// Output GIF (default: DIR/animation.gif).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

impl AnimateArgs {
    pub fn options(&self) -> Options {
        Options {
            every: self.every,
            fps: self.fps,
            size: self.size,
            trail: self.trail,
            out: self.out.clone(),
        }
    }
}

/// `swarm-launch animate`.
pub fn command(args: &AnimateArgs) -> anyhow::Result<Animation> {
    fluidswarm_animate::animate(&args.dir, &args.options())
}

/// One line about what was written.
pub fn describe(a: &Animation) -> String {
    format!(
        "{} ({} frames, {}×{} px, {:.0} kB)",
        a.path.display(),
        a.frames,
        a.width,
        a.height,
        a.bytes as f64 / 1000.0
    )
}

/// Animate a finished run with the default options; a failure to draw is a warning,
/// the run itself stands.
pub(crate) fn end_animation(dir: &Path, quiet: bool) {
    match fluidswarm_animate::animate(dir, &Options::default()) {
        Ok(a) if !quiet => eprintln!("animation: {}", describe(&a)),
        Ok(_) => {}
        Err(e) => eprintln!("swarm-launch: warning: no animation: {e:#}"),
    }
}
