//! # fluidswarm-animate — a run as an animated GIF
//!
//! [`animate`] reads a run directory (`scenario.toml`, `poses.csv`, `events.csv` if
//! any) and writes `animation.gif`: the world as `swarm-launch report` draws it
//! ([`world_view`]: ground height shaded gray, slope cells and vector obstacles dark, the
//! bounds' frame black where they are walls), each robot as a red dot with a fading trail
//! of its last seconds, the sim time and robot count as text. A robot that a scenario
//! event destroyed vanishes at the event and a blue cross marks the spot for two seconds;
//! an event that changes the world (an obstacle added or removed, ground levelled) shows
//! from its tick on.
//!
//! ## Frames and timing
//!
//! One frame every [`Options::every`] sim seconds (default 0.5 s) from the first recorded
//! tick, plus the last recorded tick when it falls between two: a run of duration T that
//! records from t = 0 gives ⌊T / every⌋ + 1 frames, one more when T is not a multiple.
//! Frames play at [`Options::fps`] (default 10 per second: 5 s of sim time per wall
//! second, so Sim 1.1's 90 s play in 18 s and a 15 s corridor in 3 s); the last frame is
//! held [`END_HOLD_CS`] so a looping viewer shows the end state before starting over.
//!
//! ## Size
//!
//! [`Options::size`] pixels on the long side (default 560); one global palette and
//! frames holding only the pixels that changed ([`encode`]) keep Sim 1.1 (90 s, 80
//! robots) under a megabyte. `poses.csv` is streamed one tick at a time ([`record`]), so
//! the length of a run costs time, not memory.

pub mod encode;
pub mod record;
pub mod world_view;

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use anyhow::{anyhow, bail, Context};
use fluidswarm_scenario::Scenario;
use fluidswarm_world::Sim;

use encode::{GifWriter, Palette};
use record::{PoseReader, Tick};

/// Where [`animate`] writes unless told otherwise, in the run directory.
pub const FILE_NAME: &str = "animation.gif";
/// How long the last frame stays up [1/100 s].
pub const END_HOLD_CS: u16 = 200;
/// How long a destroyed robot's cross stays [s].
const WRECK_SECONDS: f64 = 2.0;

/// A robot.
pub const ROBOT: [u8; 3] = [200, 0, 0];
/// Where a scenario event destroyed a robot.
pub const WRECK: [u8; 3] = [30, 60, 200];
/// Trail segments from the newest to the oldest quarter of the trail.
pub const TRAIL: [[u8; 3]; 4] = [
    [235, 120, 0],
    [242, 150, 55],
    [246, 180, 115],
    [248, 208, 165],
];
const WHITE_PX: [u8; 3] = [255, 255, 255];
const WALL: [u8; 3] = [0, 0, 0];
const OPEN_EDGE: [u8; 3] = [160, 160, 160];

/// Empty space around the map and the caption strip above it [px].
const MARGIN: u32 = 6;
const CAPTION: u32 = 22;

/// How to draw an animation.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Sim seconds between frames (rounded to whole ticks, at least one).
    pub every: f64,
    /// Frames per wall-clock second when played.
    pub fps: f64,
    /// Pixels on the long side of the picture.
    pub size: u32,
    /// Sim seconds of path each robot's trail shows.
    pub trail: f64,
    /// Output file (default: `RUN_DIR/animation.gif`).
    pub out: Option<PathBuf>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            every: 0.5,
            fps: 10.0,
            size: 560,
            trail: 3.0,
            out: None,
        }
    }
}

impl Options {
    fn check(&self) -> anyhow::Result<()> {
        if !(self.every.is_finite() && self.every > 0.0) {
            bail!(
                "--every must be a positive number of seconds, got {}",
                self.every
            );
        }
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 50.0) {
            bail!(
                "--fps must be in (0, 50] (GIF delays are whole 1/100 s, at least 2), got {}",
                self.fps
            );
        }
        if !(120..=4000).contains(&self.size) {
            bail!("--size must be 120..=4000 px, got {}", self.size);
        }
        if !(self.trail.is_finite() && self.trail >= 0.0) {
            bail!("--trail must be >= 0 seconds, got {}", self.trail);
        }
        Ok(())
    }

    /// Frame delay [1/100 s].
    fn delay_cs(&self) -> u16 {
        (100.0 / self.fps).round().clamp(2.0, 65_535.0) as u16
    }
}

/// What [`animate`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Animation {
    pub path: PathBuf,
    pub frames: usize,
    pub width: u32,
    pub height: u32,
    pub bytes: u64,
}

/// Where the map lies in the picture, and world → pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Layout {
    bounds: [f64; 4],
    width: u32,
    height: u32,
    /// Map's top-left pixel and size.
    x0: u32,
    y0: u32,
    map_w: u32,
    map_h: u32,
}

impl Layout {
    fn new(bounds: [f64; 4], size: u32) -> Layout {
        let (wm, hm) = (bounds[2] - bounds[0], bounds[3] - bounds[1]);
        let avail = f64::from(size - 2 * MARGIN);
        let scale = (avail / wm).min((avail - f64::from(CAPTION)) / hm);
        let map_w = (wm * scale).round().max(1.0) as u32;
        let map_h = (hm * scale).round().max(1.0) as u32;
        Layout {
            bounds,
            width: map_w + 2 * MARGIN,
            height: map_h + 2 * MARGIN + CAPTION,
            x0: MARGIN,
            y0: MARGIN + CAPTION,
            map_w,
            map_h,
        }
    }

    /// Pixels per metre.
    fn scale(&self) -> f64 {
        f64::from(self.map_w) / (self.bounds[2] - self.bounds[0])
    }

    /// The pixel holding world point `p` (the pixel whose world cell contains it, as
    /// [`world_view::world_pixels`] samples them).
    fn px(&self, p: [f64; 2]) -> (i64, i64) {
        let b = &self.bounds;
        // Far off the picture is as good as a little off it, and keeps the pixel
        // arithmetic small.
        let lim = f64::from(self.width + self.height);
        let fx = ((p[0] - b[0]) / (b[2] - b[0]) * f64::from(self.map_w)).clamp(-lim, lim);
        let fy = ((b[3] - p[1]) / (b[3] - b[1]) * f64::from(self.map_h)).clamp(-lim, lim);
        (
            i64::from(self.x0) + fx.floor() as i64,
            i64::from(self.y0) + fy.floor() as i64,
        )
    }
}

/// An RGB picture being drawn.
struct Canvas {
    w: u32,
    h: u32,
    rgb: Vec<u8>,
}

impl Canvas {
    fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && x < i64::from(self.w) && y < i64::from(self.h) {
            let i = (y as usize * self.w as usize + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    fn line(&mut self, a: (i64, i64), b: (i64, i64), c: [u8; 3]) {
        // Bresenham: solid pixels only, so every colour drawn is one of the palette's.
        let (mut x, mut y) = a;
        let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
        let (sx, sy) = (
            if a.0 < b.0 { 1 } else { -1 },
            if a.1 < b.1 { 1 } else { -1 },
        );
        let mut err = dx + dy;
        for _ in 0..=dx.max(-dy) {
            self.set(x, y, c);
            if (x, y) == b {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    fn disc(&mut self, (cx, cy): (i64, i64), r: i64, c: [u8; 3]) {
        for dy in -r..=r {
            for dx in -r..=r {
                if dx * dx + dy * dy <= r * r + r {
                    self.set(cx + dx, cy + dy, c);
                }
            }
        }
    }

    fn cross(&mut self, (cx, cy): (i64, i64), r: i64, c: [u8; 3]) {
        for d in [-1, 0, 1] {
            self.line((cx - r + d, cy - r), (cx + r + d, cy + r), c);
            self.line((cx - r + d, cy + r), (cx + r + d, cy - r), c);
        }
    }

    /// Black antialiased `text` from `x` on the baseline `y`, `px` pixels high. Laid
    /// out here on one baseline with subpixel advances (plotters rounds each glyph's
    /// offset on its own, which jumbles small text).
    fn text(&mut self, font: &FontRef, text: &str, (x, y): (f32, f32), px: f32) {
        let scaled = font.as_scaled(PxScale::from(px));
        let mut caret = x;
        let mut prev = None;
        for ch in text.chars() {
            let id = scaled.glyph_id(ch);
            if let Some(p) = prev {
                caret += scaled.kern(p, id);
            }
            prev = Some(id);
            let glyph = id.with_scale_and_position(px, ab_glyph::point(caret, y));
            caret += scaled.h_advance(id);
            let Some(outline) = font.outline_glyph(glyph) else {
                continue;
            };
            let b = outline.px_bounds();
            outline.draw(|gx, gy, coverage| {
                let (px, py) = (
                    b.min.x as i64 + i64::from(gx),
                    b.min.y as i64 + i64::from(gy),
                );
                if px < 0 || py < 0 || px >= i64::from(self.w) || py >= i64::from(self.h) {
                    return;
                }
                let i = (py as usize * self.w as usize + px as usize) * 3;
                let keep = 1.0 - coverage.clamp(0.0, 1.0);
                for v in &mut self.rgb[i..i + 3] {
                    *v = (f32::from(*v) * keep).round() as u8;
                }
            });
        }
    }
}

/// The still part of every frame: margins, caption strip, the map and its frame.
fn background(layout: &Layout, sim: &Sim) -> Vec<u8> {
    let mut c = Canvas {
        w: layout.width,
        h: layout.height,
        rgb: WHITE_PX.repeat((layout.width * layout.height) as usize),
    };
    let world = world_view::world_pixels(sim, layout.map_w, layout.map_h);
    for (i, px) in world.iter().enumerate() {
        let (x, y) = (i as u32 % layout.map_w, i as u32 / layout.map_w);
        c.set(
            i64::from(layout.x0 + x),
            i64::from(layout.y0 + y),
            [px.0, px.1, px.2],
        );
    }
    let edge = if sim.occupancy().walls() {
        WALL
    } else {
        OPEN_EDGE
    };
    let (l, t) = (i64::from(layout.x0) - 1, i64::from(layout.y0) - 1);
    let (r, b) = (
        i64::from(layout.x0 + layout.map_w),
        i64::from(layout.y0 + layout.map_h),
    );
    c.line((l, t), (r, t), edge);
    c.line((l, b), (r, b), edge);
    c.line((l, t), (l, b), edge);
    c.line((r, t), (r, b), edge);
    c.rgb
}

/// The swarm as far as `poses.csv` has been read.
#[derive(Debug, Default)]
struct Swarm {
    /// Robots of the latest tick read.
    now: Vec<(u32, [f64; 2])>,
    /// Each present robot's recent path, (tick, position), oldest first.
    trails: BTreeMap<u32, VecDeque<(u64, [f64; 2])>>,
    /// (tick destroyed, last position).
    wrecks: Vec<(u64, [f64; 2])>,
}

impl Swarm {
    fn apply(&mut self, t: Tick, trail_ticks: u64, destroyed: &BTreeMap<u32, u64>) {
        let present: BTreeSet<u32> = t.robots.iter().map(|r| r.0).collect();
        let gone: Vec<u32> = self
            .trails
            .keys()
            .filter(|id| !present.contains(id))
            .copied()
            .collect();
        for id in gone {
            let last = self.trails.remove(&id).and_then(|tr| tr.back().copied());
            if let (Some((_, p)), Some(&k)) = (last, destroyed.get(&id)) {
                if k <= t.tick {
                    self.wrecks.push((t.tick, p));
                }
            }
        }
        for &(id, p) in &t.robots {
            let tr = self.trails.entry(id).or_default();
            tr.push_back((t.tick, p));
            while tr
                .front()
                .is_some_and(|&(k, _)| k.saturating_add(trail_ticks) < t.tick)
            {
                tr.pop_front();
            }
        }
        self.now = t.robots;
    }
}

/// Draws frames and feeds them to the GIF.
struct Painter<'a> {
    layout: Layout,
    name: String,
    dt: f64,
    trail_ticks: u64,
    wreck_ticks: u64,
    radius: i64,
    delay: u16,
    sim: Sim,
    background: Vec<u8>,
    font: FontRef<'static>,
    /// The background as palette indices.
    background_idx: Vec<u8>,
    palette: Palette,
    gif: GifWriter<BufWriter<File>>,
    /// Frame ticks drawn, the last one.
    last: Option<u64>,
    out: &'a Path,
}

/// The colours drawn over the world, kept exact in the palette.
fn overlay_colors() -> Vec<[u8; 3]> {
    let mut v = vec![ROBOT, WRECK, WALL, OPEN_EDGE, WHITE_PX];
    v.extend(TRAIL);
    let o = world_view::OBSTACLE;
    v.push([o.0, o.1, o.2]);
    // Text is antialiased black on white: grays between.
    v.extend((1..8).map(|k| [k * 32; 3]));
    v
}

fn to_indices(palette: &mut Palette, rgb: &[u8]) -> Vec<u8> {
    rgb.chunks_exact(3)
        .map(|c| palette.index([c[0], c[1], c[2]]))
        .collect()
}

impl Painter<'_> {
    fn frame(&mut self, tick: u64, swarm: &Swarm) -> anyhow::Result<()> {
        // The row of tick k is the state after tick k − 1, whose events had applied.
        if tick > 0 {
            let changed = self
                .sim
                .apply_events_through(tick - 1)
                .iter()
                .any(|o| !matches!(o.action, "destroy" | "radio"));
            if changed {
                self.background = background(&self.layout, &self.sim);
                self.background_idx = to_indices(&mut self.palette, &self.background);
            }
        }
        let mut c = Canvas {
            w: self.layout.width,
            h: self.layout.height,
            rgb: self.background.clone(),
        };
        // Older segments first, so the newer path lies on top.
        for (q, color) in TRAIL.iter().enumerate().rev() {
            for tr in swarm.trails.values() {
                for (a, b) in tr.iter().zip(tr.iter().skip(1)) {
                    let age = tick.saturating_sub(b.0) as f64 / self.trail_ticks.max(1) as f64;
                    if ((age * 4.0) as usize).min(3) == q {
                        c.line(self.layout.px(a.1), self.layout.px(b.1), *color);
                    }
                }
            }
        }
        for &(k, p) in &swarm.wrecks {
            if tick >= k && tick - k <= self.wreck_ticks {
                c.cross(self.layout.px(p), self.radius + 2, WRECK);
            }
        }
        for &(_, p) in &swarm.now {
            c.disc(self.layout.px(p), self.radius, ROBOT);
        }
        let n = swarm.now.len();
        let caption = format!(
            "{}  t = {:.1} s  {n} robot{}",
            self.name,
            tick as f64 * self.dt,
            if n == 1 { "" } else { "s" }
        );
        c.text(
            &self.font,
            &caption,
            (MARGIN as f32, CAPTION as f32 - 4.0),
            15.0,
        );
        // Pixels still showing the background need no lookup.
        let indices: Vec<u8> = c
            .rgb
            .chunks_exact(3)
            .zip(self.background.chunks_exact(3))
            .zip(&self.background_idx)
            .map(|((px, bg), &bi)| {
                if px == bg {
                    bi
                } else {
                    self.palette.index([px[0], px[1], px[2]])
                }
            })
            .collect();
        self.gif
            .push(indices, self.delay)
            .with_context(|| format!("writing {}", self.out.display()))?;
        self.last = Some(tick);
        Ok(())
    }
}

/// Animate the run in `dir` (see the crate doc).
pub fn animate(dir: &Path, opts: &Options) -> anyhow::Result<Animation> {
    opts.check()?;
    if !dir.is_dir() {
        bail!("{} is not a run directory", dir.display());
    }
    let scenario_path = dir.join("scenario.toml");
    let scenario = Scenario::load(&scenario_path, &[]).map_err(|e| anyhow!("{e}"))?;
    let sim = Sim::new(&scenario).map_err(|e| anyhow!("{}: {e}", scenario_path.display()))?;
    let destroyed = record::destroyed(&dir.join("events.csv"))?;
    let mut poses = PoseReader::open(&dir.join("poses.csv"), scenario.dt, scenario.duration)?;

    let font = FontRef::try_from_slice(world_view::FONT)
        .map_err(|_| anyhow!("the shipped font cannot be parsed"))?;
    let layout = Layout::new(sim.occupancy().bounds(), opts.size);
    let bg = background(&layout, &sim);
    let bg_colors: Vec<[u8; 3]> = bg.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let mut palette = Palette::new(&overlay_colors(), &bg_colors);
    let background_idx = to_indices(&mut palette, &bg);

    let out = opts.out.clone().unwrap_or_else(|| dir.join(FILE_NAME));
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    // Written aside and renamed at the end: a failure leaves no half animation behind.
    // Private as the run directory it is drawn from, and never through a link.
    let part = out.with_extension("gif.part");
    let file = fluidswarm_procs::private::create_fresh(&part)?;
    let gif = GifWriter::new(
        BufWriter::new(file),
        layout.width as u16,
        layout.height as u16,
        &palette,
    )
    .with_context(|| format!("writing {}", part.display()))?;
    let ticks = |s: f64| (s / scenario.dt).round() as u64;
    let every = ticks(opts.every).max(1);
    let mut p = Painter {
        layout,
        name: if scenario.name.is_empty() {
            "run".into()
        } else {
            scenario.name.clone()
        },
        dt: scenario.dt,
        trail_ticks: ticks(opts.trail),
        wreck_ticks: ticks(WRECK_SECONDS),
        radius: (0.12 * layout.scale()).round().clamp(2.0, 5.0) as i64,
        delay: opts.delay_cs(),
        sim,
        background: bg,
        font,
        background_idx,
        palette,
        gif,
        last: None,
        out: &out,
    };

    let result = (|| -> anyhow::Result<()> {
        let mut swarm = Swarm::default();
        let mut read: Option<u64> = None;
        while let Some(t) = poses.next_tick()? {
            let tick = t.tick;
            // Frames due in a gap of the record show the last state before it.
            if let Some(n) = read {
                let mut f = (n / every).saturating_add(1).saturating_mul(every);
                while f < tick {
                    p.frame(f, &swarm)?;
                    f = f.saturating_add(every);
                }
            }
            swarm.apply(t, p.trail_ticks, &destroyed);
            if read.is_none() || tick % every == 0 {
                p.frame(tick, &swarm)?;
            }
            read = Some(tick);
        }
        match read {
            None => bail!("{}: no poses recorded", dir.join("poses.csv").display()),
            Some(n) if p.last != Some(n) => p.frame(n, &swarm),
            Some(_) => Ok(()),
        }
    })();
    let frames = p.gif.frames;
    let finished = result.and_then(|()| {
        use std::io::Write;
        let mut w = p.gif.finish(END_HOLD_CS)?;
        w.flush()
            .with_context(|| format!("writing {}", part.display()))
    });
    if let Err(e) = finished {
        let _ = std::fs::remove_file(&part);
        return Err(e);
    }
    std::fs::rename(&part, &out)
        .with_context(|| format!("renaming {} to {}", part.display(), out.display()))?;
    let bytes = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
    Ok(Animation {
        path: out,
        frames,
        width: layout.width,
        height: layout.height,
        bytes,
    })
}

#[cfg(test)]
mod tests;
