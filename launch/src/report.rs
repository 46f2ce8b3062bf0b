//! `swarm-launch report DIR` and `swarm-launch compare DIR…`: PNG plots of a run
//! directory, drawn with plotters' bitmap backend and a font shipped in the binary
//! (DejaVu Sans Mono, [`fluidswarm_animate::world_view::font`]), so they work on a
//! machine without fonts.
//!
//! `report` writes into `DIR/report/`:
//! - `coverage.png`, `robots.png`, `speed.png` — coverage [m²], robot count, mean speed
//!   against time (Figs 23, 31, 34, 41, B.3.8);
//! - `density.png` — mean SPH density ρ (33) and node density λ = robots / coverage
//!   (Fig. 32, 38);
//! - `separation.png` — separation of radio neighbours (Fig. 17, 33): the mean over all
//!   connected pairs ± one standard deviation, the per-robot mean neighbour distance ± its
//!   standard deviation across robots, and the mean nearest-neighbour spacing (the last
//!   two only when `metrics.csv` has their columns);
//! - `coverage_vs_robots.png` (Fig. 34, 37);
//! - `snapshot-<t>.png` — the swarm over the terrain at time t: slope and vector
//!   obstacles dark, height as shading, each robot's R_s coverage circle and its trail
//!   (Fig. 35 style), at the end and at the `--at` times. Scenario events (`events.csv`)
//!   are applied to the world drawn, and marked on the time plots.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};
use fluidswarm_animate::world_view::{font, world_pixels};
use fluidswarm_scenario::Scenario;
use fluidswarm_world::Sim;
use plotters::coord::Shift;
use plotters::prelude::*;

/// Size of the time plots [px].
pub const PLOT_SIZE: (u32, u32) = (800, 480);
/// Longest side of a snapshot [px].
pub const SNAPSHOT_MAX: u32 = 900;

/// A CSV of numbers with a header (one reader for reports and experiments).
pub use fluidswarm_experiments::run::Table;

/// One line of a plot.
struct Series<'a> {
    label: String,
    points: &'a [(f64, f64)],
    color: RGBColor,
}

/// A shaded ± band of a plot: (t, mean, std) per sample, drawn as mean ± std.
struct Band<'a> {
    points: &'a [(f64, f64, f64)],
    color: RGBColor,
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(90, 90, 90),
];

fn range_of(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        let pad = hi.abs().max(1.0) * 0.05;
        return (lo - pad, hi + pad);
    }
    (lo, hi)
}

/// Encode an RGB buffer as PNG, into a file opened as every file of a run directory is
/// (0600, never through a link: [`fluidswarm_procs::private::create`]).
fn save_png(path: &Path, buf: &[u8], size: (u32, u32)) -> anyhow::Result<()> {
    let mut png = std::io::Cursor::new(Vec::new());
    image::write_buffer_with_format(
        &mut png,
        buf,
        size.0,
        size.1,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .with_context(|| format!("encoding {}", path.display()))?;
    Ok(fluidswarm_procs::private::write(path, png.into_inner())?)
}

fn draw_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing: {e:?}")
}

/// A line plot of `series` against time, with shaded ± `bands` and vertical event marks.
#[allow(clippy::too_many_arguments)]
fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    bands: &[Band],
    marks: &[f64],
    y_from_zero: bool,
) -> anyhow::Result<()> {
    font()?;
    let size = PLOT_SIZE;
    let mut buf = vec![255u8; (size.0 * size.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let (x0, x1) = range_of(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
        let band_vals = bands
            .iter()
            .flat_map(|b| b.points.iter())
            .flat_map(|b| [b.1 - b.2, b.1 + b.2]);
        let (mut y0, mut y1) = range_of(
            series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.1))
                .chain(band_vals),
        );
        if y_from_zero && y0 > 0.0 {
            y0 = 0.0;
        }
        y1 += (y1 - y0) * 0.05;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(64)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 15))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(draw_err)?;
        for b in bands {
            let upper: Vec<(f64, f64)> = b.points.iter().map(|p| (p.0, p.1 + p.2)).collect();
            let lower: Vec<(f64, f64)> = b.points.iter().rev().map(|p| (p.0, p.1 - p.2)).collect();
            let poly: Vec<(f64, f64)> = upper.into_iter().chain(lower).collect();
            chart
                .draw_series(std::iter::once(Polygon::new(
                    poly,
                    b.color.mix(0.2).filled(),
                )))
                .map_err(draw_err)?;
        }
        for &t in marks {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(t, y0), (t, y1)],
                    RGBColor(120, 120, 120).stroke_width(1),
                )))
                .map_err(draw_err)?;
        }
        for s in series {
            let color = s.color;
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect();
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                .map_err(draw_err)?
                .label(s.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
        }
        if series.len() > 1 || !bands.is_empty() {
            chart
                .configure_series_labels()
                .label_font(("sans-serif", 13))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(draw_err)?;
        }
        root.present().map_err(draw_err)?;
    }
    save_png(path, &buf, size)
}

/// (t, mean, min, max) per sample of one metric over several runs.
pub(crate) type Spread = Vec<(f64, f64, f64, f64)>;

/// One line per entry of `lines`: (label, its [`Spread`]), the mean drawn
/// as the line and the band shaded from min to max (`swarm-launch sweep`).
pub(crate) fn spread_plot(
    path: &Path,
    title: &str,
    y_label: &str,
    lines: &[(String, Spread)],
) -> anyhow::Result<()> {
    let means: Vec<Vec<(f64, f64)>> = lines
        .iter()
        .map(|(_, p)| p.iter().map(|q| (q.0, q.1)).collect())
        .collect();
    // A band is centre ± half-width: the min–max range as such.
    let ranges: Vec<Vec<(f64, f64, f64)>> = lines
        .iter()
        .map(|(_, p)| {
            p.iter()
                .map(|q| (q.0, 0.5 * (q.2 + q.3), 0.5 * (q.3 - q.2)))
                .collect()
        })
        .collect();
    let series: Vec<Series> = lines
        .iter()
        .zip(&means)
        .enumerate()
        .map(|(i, ((label, _), points))| Series {
            label: label.clone(),
            points,
            color: PALETTE[i % PALETTE.len()],
        })
        .collect();
    let bands: Vec<Band> = ranges
        .iter()
        .enumerate()
        .map(|(i, points)| Band {
            points,
            color: PALETTE[i % PALETTE.len()],
        })
        .collect();
    line_plot(path, title, "t [s]", y_label, &series, &bands, &[], true)
}

/// What `report` wrote.
#[derive(Debug, Clone, Default)]
pub struct Written {
    pub files: Vec<PathBuf>,
}

/// Times of the events recorded in `dir/events.csv` (none without the file).
fn event_times(dir: &Path) -> Vec<f64> {
    Table::read(&dir.join("events.csv"))
        .and_then(|t| t.column("t"))
        .map(|v| v.into_iter().filter(|x| x.is_finite()).collect())
        .unwrap_or_default()
}

/// The scenario a run directory recorded (`scenario.toml`, terrain paths absolute).
pub fn run_scenario(dir: &Path) -> anyhow::Result<Scenario> {
    let path = dir.join("scenario.toml");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    Scenario::from_toml_str(&text, dir, &path.display().to_string(), &[])
        .map_err(|e| anyhow!("{e}"))
}

/// Poses by time: t → [(id, x, y)], from `poses.csv`.
type Poses = BTreeMap<u64, Vec<(u32, f64, f64)>>;

/// Read `poses.csv`, keeping one sample every `every` seconds (trails need no more).
fn read_poses(dir: &Path, every: f64) -> anyhow::Result<(Poses, f64)> {
    let path = dir.join("poses.csv");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut out: Poses = BTreeMap::new();
    let mut t_max: f64 = 0.0;
    let step = every.max(1e-6);
    for line in text.lines().skip(1) {
        let mut c = line.split(',');
        let (Some(t), Some(id), Some(x), Some(y)) = (c.next(), c.next(), c.next(), c.next()) else {
            continue;
        };
        let (Ok(t), Ok(id), Ok(x), Ok(y)) = (
            t.parse::<f64>(),
            id.parse::<u32>(),
            x.parse::<f64>(),
            y.parse::<f64>(),
        ) else {
            continue;
        };
        t_max = t_max.max(t);
        let k = (t / step).round();
        if (t / step - k).abs() > 1e-6 {
            continue;
        }
        out.entry(k as u64).or_default().push((id, x, y));
    }
    Ok((out, t_max))
}

/// Write every plot of the run in `dir` into `dir/report/`; `at` adds snapshot times
/// [s] to the final one.
pub fn report(dir: &Path, at: &[f64]) -> anyhow::Result<Written> {
    let metrics_path = dir.join("metrics.csv");
    if !metrics_path.is_file() {
        bail!(
            "{} is not a run directory: it has no metrics.csv",
            dir.display()
        );
    }
    let m = Table::read(&metrics_path)?;
    let out = dir.join("report");
    // Inside the run directory, and as private.
    fluidswarm_procs::private::dir(&out)?;
    let mut written = Written::default();
    let t = m.column("t")?;
    let col = |name: &str| -> anyhow::Result<Vec<(f64, f64)>> {
        Ok(t.iter().copied().zip(m.column(name)?).collect())
    };
    let marks = event_times(dir);
    let name = dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut one = |file: &str, title: &str, y: &str, pts: &[(f64, f64)]| -> anyhow::Result<()> {
        let p = out.join(file);
        let s = [Series {
            label: y.to_string(),
            points: pts,
            color: PALETTE[0],
        }];
        line_plot(
            &p,
            &format!("{title} — {name}"),
            "t [s]",
            y,
            &s,
            &[],
            &marks,
            true,
        )?;
        written.files.push(p);
        Ok(())
    };
    one(
        "coverage.png",
        "Coverage",
        "coverage [m²]",
        &col("coverage_m2")?,
    )?;
    one("robots.png", "Robots", "robots", &col("robots")?)?;
    one(
        "speed.png",
        "Mean speed",
        "mean speed [m/s]",
        &col("mean_speed")?,
    )?;

    let robots = m.column("robots")?;
    let cov = m.column("coverage_m2")?;
    let node_density: Vec<(f64, f64)> = t
        .iter()
        .zip(robots.iter().zip(&cov))
        .map(|(&t, (&n, &c))| (t, if c > 0.0 { n / c } else { f64::NAN }))
        .collect();
    let rho = col("mean_density")?;
    let p = out.join("density.png");
    line_plot(
        &p,
        &format!("SPH density and node density — {name}"),
        "t [s]",
        "ρ, λ [nodes/m²]",
        &[
            Series {
                label: "mean SPH density ρ".into(),
                points: &rho,
                color: PALETTE[0],
            },
            Series {
                label: "node density λ = robots / coverage".into(),
                points: &node_density,
                color: PALETTE[1],
            },
        ],
        &[],
        &marks,
        true,
    )?;
    written.files.push(p);

    // Three separation statistics (metrics.csv columns, docs/protocol.md): over all radio
    // pairs, per robot, and to the nearest neighbour. Run directories from before the
    // per-robot columns existed only have the pair statistic.
    let with_std = |mean: &str, std: &str| -> anyhow::Result<Vec<(f64, f64, f64)>> {
        let (mean, std) = (m.column(mean)?, m.column(std)?);
        Ok(t.iter()
            .zip(mean.iter().zip(&std))
            .map(|(&t, (&s, &d))| (t, s, d))
            .collect())
    };
    let pair = with_std("mean_separation", "separation_std")?;
    let per_robot = with_std("mean_neighbor_distance", "neighbor_distance_std").ok();
    let nearest = col("nearest_spacing").ok();
    let means =
        |b: &[(f64, f64, f64)]| -> Vec<(f64, f64)> { b.iter().map(|b| (b.0, b.1)).collect() };
    let pair_pts = means(&pair);
    let per_robot_pts = per_robot.as_deref().map(means);
    let mut series = vec![Series {
        label: "all radio pairs: mean ± std".into(),
        points: &pair_pts,
        color: PALETTE[0],
    }];
    let mut bands = vec![Band {
        points: &pair,
        color: PALETTE[0],
    }];
    if let (Some(b), Some(pts)) = (&per_robot, &per_robot_pts) {
        series.push(Series {
            label: "per-robot mean neighbour distance: mean ± std over robots".into(),
            points: pts,
            color: PALETTE[1],
        });
        bands.push(Band {
            points: b,
            color: PALETTE[1],
        });
    }
    if let Some(pts) = &nearest {
        series.push(Series {
            label: "nearest-neighbour spacing: mean over robots".into(),
            points: pts,
            color: PALETTE[2],
        });
    }
    let p = out.join("separation.png");
    line_plot(
        &p,
        &format!("Separation of radio neighbours — {name}"),
        "t [s]",
        "separation [m]",
        &series,
        &bands,
        &marks,
        true,
    )?;
    written.files.push(p);

    let cvr: Vec<(f64, f64)> = robots.iter().copied().zip(cov.iter().copied()).collect();
    let p = out.join("coverage_vs_robots.png");
    line_plot(
        &p,
        &format!("Coverage vs robot count — {name}"),
        "robots",
        "coverage [m²]",
        &[Series {
            label: "coverage".into(),
            points: &cvr,
            color: PALETTE[0],
        }],
        &[],
        &[],
        true,
    )?;
    written.files.push(p);

    // Snapshots need the poses and, for the world, the scenario.
    if dir.join("poses.csv").is_file() {
        let scenario = run_scenario(dir)?;
        let every = scenario.metrics_every.max(scenario.dt);
        let (poses, t_end) = read_poses(dir, every)?;
        let mut times: Vec<f64> = at.iter().copied().filter(|x| x.is_finite()).collect();
        times.push(t_end);
        for time in times {
            let p = out.join(format!("snapshot-{time:.1}.png"));
            snapshot(&p, &scenario, &poses, every, time)?;
            written.files.push(p);
        }
    }
    Ok(written)
}

/// The swarm over the terrain at `time` (the last sample at or before it), with R_s
/// circles and trails.
fn snapshot(
    path: &Path,
    scenario: &Scenario,
    poses: &Poses,
    every: f64,
    time: f64,
) -> anyhow::Result<()> {
    font()?;
    let mut sim = Sim::new(scenario).map_err(|e| anyhow!("{e}"))?;
    let k_end = (time / every + 1e-6).floor().max(0.0) as u64;
    sim.apply_events_through((time / scenario.dt + 1e-6).floor() as u64);
    let b = sim.occupancy().bounds();
    let (w_m, h_m) = (b[2] - b[0], b[3] - b[1]);
    let scale = (f64::from(SNAPSHOT_MAX) - 100.0) / w_m.max(h_m);
    let plot_w = (w_m * scale).round().max(50.0) as u32;
    let plot_h = (h_m * scale).round().max(50.0) as u32;
    let size = (plot_w + 80, plot_h + 80);
    let mut buf = vec![255u8; (size.0 * size.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let title = format!(
            "{} at t = {:.1} s",
            if scenario.name.is_empty() {
                "run"
            } else {
                &scenario.name
            },
            (k_end as f64 * every).min(time)
        );
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(40)
            .build_cartesian_2d(b[0]..b[2], b[1]..b[3])
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(draw_err)?;
        draw_world(&chart, &sim)?;

        let rs = scenario.fluid.sensing_radius;
        // Trails: every sample up to k_end, per robot.
        let mut trails: BTreeMap<u32, Vec<(f64, f64)>> = BTreeMap::new();
        for (_, ps) in poses.range(..=k_end) {
            for &(id, x, y) in ps {
                trails.entry(id).or_default().push((x, y));
            }
        }
        let now: Vec<(u32, f64, f64)> = poses
            .range(..=k_end)
            .next_back()
            .map(|(_, v)| v.clone())
            .unwrap_or_default();
        let alive: std::collections::BTreeSet<u32> = now.iter().map(|p| p.0).collect();
        for (id, tr) in &trails {
            if !alive.contains(id) {
                continue;
            }
            chart
                .draw_series(std::iter::once(PathElement::new(
                    tr.clone(),
                    RGBColor(255, 140, 0).mix(0.7).stroke_width(1),
                )))
                .map_err(draw_err)?;
        }
        let px_rs = (rs * scale).round().max(1.0) as i32;
        chart
            .draw_series(
                now.iter()
                    .map(|&(_, x, y)| Circle::new((x, y), px_rs, RGBColor(31, 119, 180).mix(0.8))),
            )
            .map_err(draw_err)?;
        chart
            .draw_series(
                now.iter()
                    .map(|&(_, x, y)| Circle::new((x, y), 3, RGBColor(200, 0, 0).filled())),
            )
            .map_err(draw_err)?;
        root.present().map_err(draw_err)?;
    }
    save_png(path, &buf, size)
}

/// Background: the world as every picture of a run shows it
/// ([`fluidswarm_animate::world_view`]).
fn draw_world(
    chart: &ChartContext<
        BitMapBackend,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    sim: &Sim,
) -> anyhow::Result<()> {
    let area: &DrawingArea<BitMapBackend, Shift> = &chart.plotting_area().strip_coord_spec();
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    let (pw, ph) = ((xr.end - xr.start).max(1), (yr.end - yr.start).max(1));
    let pixels = world_pixels(sim, pw as u32, ph as u32);
    for (i, color) in pixels.iter().enumerate() {
        let (px, py) = (i as i32 % pw, i as i32 / pw);
        area.draw_pixel((px, py), color).map_err(draw_err)?;
    }
    Ok(())
}

/// Overlay `metric` (a metrics.csv column, or `node_density`) of several runs against
/// time into `out`.
pub fn compare(dirs: &[PathBuf], metric: &str, out: &Path) -> anyhow::Result<()> {
    if dirs.is_empty() {
        bail!("compare needs at least one run directory");
    }
    let mut data: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for d in dirs {
        let path = d.join("metrics.csv");
        let m = Table::read(&path)
            .with_context(|| format!("{} is not a run directory", d.display()))?;
        let t = m.column("t")?;
        let v = if metric == "node_density" {
            let n = m.column("robots")?;
            let c = m.column("coverage_m2")?;
            n.iter()
                .zip(&c)
                .map(|(n, c)| if *c > 0.0 { n / c } else { f64::NAN })
                .collect()
        } else {
            m.column(metric)
                .with_context(|| format!("{}: --metric {metric}", path.display()))?
        };
        let label = run_scenario(d)
            .ok()
            .map(|s| s.name)
            .filter(|n| !n.is_empty())
            .map(|n| {
                format!(
                    "{n} ({})",
                    d.file_name().unwrap_or_default().to_string_lossy()
                )
            })
            .unwrap_or_else(|| d.display().to_string());
        data.push((label, t.into_iter().zip(v).collect()));
    }
    let series: Vec<Series> = data
        .iter()
        .enumerate()
        .map(|(i, (label, pts))| Series {
            label: label.clone(),
            points: pts,
            color: PALETTE[i % PALETTE.len()],
        })
        .collect();
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    line_plot(
        out,
        &format!("{metric} of {} runs", dirs.len()),
        "t [s]",
        metric,
        &series,
        &[],
        &[],
        true,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run directory holding only `metrics.csv` with `header` and `rows`.
    fn run_dir(tag: &str, header: &str, rows: &[&str]) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("swarm-launch-report-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("mkdir");
        let mut text = format!("{header}\n");
        for r in rows {
            text.push_str(r);
            text.push('\n');
        }
        std::fs::write(d.join("metrics.csv"), text).expect("write");
        d
    }

    fn assert_png(p: &Path) {
        let bytes = std::fs::read(p).expect("png written");
        assert!(bytes.starts_with(b"\x89PNG"), "{}", p.display());
    }

    #[test]
    fn separation_plot_with_and_without_the_per_robot_columns() {
        // Today's columns.
        let d = run_dir(
            "new",
            fluidswarm_protocol::METRICS_CSV_HEADER,
            &[
                "0,0,3,2,0,0,1.5,0.5,1.3,1,0,0,0,0,1.5,0.41,1.33,0.47",
                "1,20,3,2.5,0.1,0.2,1.4,0.4,1.3,1,0,5,0,0,1.4,0.3,1.2,0.2",
            ],
        );
        let w = report(&d, &[]).expect("report");
        assert!(w.files.contains(&d.join("report/separation.png")));
        assert_png(&d.join("report/separation.png"));
        let _ = std::fs::remove_dir_all(&d);
        // A run directory from before the per-robot columns: the pair statistic alone.
        let d = run_dir(
            "old",
            "t,tick,robots,coverage_m2,mean_speed,mean_density,mean_separation,separation_std,mean_neighbors,components,collisions,delivered,dropped,late_frames",
            &["0,0,3,2,0,0,1.5,0.5,1.3,1,0,0,0,0", "1,20,3,2.5,0.1,0.2,1.4,0.4,1.3,1,0,5,0,0"],
        );
        let w = report(&d, &[]).expect("report of an older run");
        assert!(w.files.contains(&d.join("report/separation.png")));
        assert_png(&d.join("report/separation.png"));
        let _ = std::fs::remove_dir_all(&d);
    }
}
