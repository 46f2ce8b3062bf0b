//! How the world looks in every picture of a run — `swarm-launch report`'s snapshots and
//! the animation share it — and the font both write with.

use std::sync::OnceLock;

use fluidswarm_world::Sim;
use plotters::style::{FontStyle, RGBColor};

/// DejaVu Sans Mono (`crates/animate/assets/`, its licence beside it), shipped in the
/// binary so pictures get text on a machine without fonts.
pub static FONT: &[u8] = include_bytes!("../assets/DejaVuSansMono.ttf");

/// Obstacles (slope cells, vector shapes, closed walls beyond the bounds).
pub const OBSTACLE: RGBColor = RGBColor(70, 70, 70);

/// Register the shipped font as plotters' "sans-serif" (once per process).
pub fn font() -> anyhow::Result<()> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .map_err(|_| "the shipped font cannot be parsed".to_string())
    })
    .clone()
    .map_err(|e| anyhow::anyhow!(e))
}

/// The world of `sim` rasterised to `width × height` pixels over its bounds, row-major
/// from the top row: obstacles dark, ground height as gray shading (higher is darker).
/// Pixel centres are sampled, so a pixel shows the cell under its centre.
pub fn world_pixels(sim: &Sim, width: u32, height: u32) -> Vec<RGBColor> {
    let b = sim.occupancy().bounds();
    let (pw, ph) = (width.max(1), height.max(1));
    // Shading is relative to the highest cell, so a flat map stays light.
    let zmax = sim.terrain().map_or(0.0, |t| {
        let mut m: f64 = 0.0;
        for j in 0..t.height() {
            for i in 0..t.width() {
                m = m.max(t.cell_z(i, j));
            }
        }
        m
    });
    let mut out = Vec::with_capacity(pw as usize * ph as usize);
    for py in 0..ph {
        for px in 0..pw {
            let x = b[0] + (f64::from(px) + 0.5) / f64::from(pw) * (b[2] - b[0]);
            let y = b[3] - (f64::from(py) + 0.5) / f64::from(ph) * (b[3] - b[1]);
            let color = if sim.occupancy().blocked_at([x, y]) {
                OBSTACLE
            } else {
                let z = sim.terrain().map_or(0.0, |t| t.height_at([x, y]));
                let shade = if zmax > 0.0 { z / zmax } else { 0.0 };
                let v = (245.0 - 90.0 * shade).round() as u8;
                RGBColor(v, v, (f64::from(v) * 0.97) as u8)
            };
            out.push(color);
        }
    }
    out
}
