//! One run directory as columns: `metrics.csv`, `poses.csv` and `events.csv`.

use std::path::Path;

use anyhow::{anyhow, Context};

/// A CSV of numbers with a header.
#[derive(Debug, Clone, Default)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// Read `path`; a cell that is not a number becomes NaN.
    pub fn read(path: &Path) -> anyhow::Result<Table> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .ok_or_else(|| anyhow!("{} is empty", path.display()))?
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .filter(|l| !l.trim().is_empty())
            .map(|l| {
                l.split(',')
                    .map(|c| c.parse().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        Ok(Table { header, rows })
    }

    /// Index of column `name`, or an error naming the columns there are.
    pub fn col(&self, name: &str) -> anyhow::Result<usize> {
        self.header.iter().position(|h| h == name).ok_or_else(|| {
            anyhow!(
                "no column `{name}`; the columns are {}",
                self.header.join(", ")
            )
        })
    }

    /// Values of column `name` (NaN where a row is short).
    pub fn column(&self, name: &str) -> anyhow::Result<Vec<f64>> {
        let i = self.col(name)?;
        Ok(self
            .rows
            .iter()
            .map(|r| r.get(i).copied().unwrap_or(f64::NAN))
            .collect())
    }
}

/// One robot at one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub id: u32,
    pub p: [f64; 2],
    pub v: [f64; 2],
}

impl Pose {
    pub fn speed(&self) -> f64 {
        self.v[0].hypot(self.v[1])
    }
}

/// Every robot at one recorded time.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub t: f64,
    pub robots: Vec<Pose>,
}

/// A run directory, read.
#[derive(Debug, Clone)]
pub struct Run {
    pub metrics: Table,
    pub frames: Vec<Frame>,
    /// (t, action, destroyed count) of each scenario event.
    pub events: Vec<(f64, String, usize)>,
    /// `heard.csv`, (t, id, heard_by): with each metrics sample, how many robots the
    /// radio delivered robot id's broadcast to (empty for a run without the file).
    pub heard: Vec<(f64, u32, u32)>,
}

impl Run {
    pub fn read(dir: &Path) -> anyhow::Result<Run> {
        let metrics = Table::read(&dir.join("metrics.csv"))?;
        let poses = Table::read(&dir.join("poses.csv"))?;
        let (t, id, x, y, vx, vy) = (
            poses.col("t")?,
            poses.col("id")?,
            poses.col("x")?,
            poses.col("y")?,
            poses.col("vx")?,
            poses.col("vy")?,
        );
        let mut frames: Vec<Frame> = Vec::new();
        for r in &poses.rows {
            if frames.last().is_none_or(|f| f.t != r[t]) {
                frames.push(Frame {
                    t: r[t],
                    robots: Vec::new(),
                });
            }
            if let Some(f) = frames.last_mut() {
                f.robots.push(Pose {
                    id: r[id] as u32,
                    p: [r[x], r[y]],
                    v: [r[vx], r[vy]],
                });
            }
        }
        let mut events = Vec::new();
        if let Ok(text) = std::fs::read_to_string(dir.join("events.csv")) {
            for line in text.lines().skip(1) {
                let c: Vec<&str> = line.split(',').collect();
                if c.len() >= 4 {
                    let n = c[3].split(';').filter(|s| !s.is_empty()).count();
                    events.push((c[0].parse().unwrap_or(f64::NAN), c[2].to_string(), n));
                }
            }
        }
        let mut heard = Vec::new();
        if dir.join("heard.csv").is_file() {
            let h = Table::read(&dir.join("heard.csv"))?;
            let (t, id, n) = (h.col("t")?, h.col("id")?, h.col("heard_by")?);
            heard = h
                .rows
                .iter()
                .filter(|r| r.len() > n.max(id).max(t))
                .map(|r| (r[t], r[id] as u32, r[n] as u32))
                .collect();
        }
        Ok(Run {
            metrics,
            frames,
            events,
            heard,
        })
    }

    /// Column `name` of metrics.csv as (t, value) pairs.
    pub fn series(&self, name: &str) -> anyhow::Result<Vec<(f64, f64)>> {
        let (t, c) = (self.metrics.col("t")?, self.metrics.col(name)?);
        Ok(self.metrics.rows.iter().map(|r| (r[t], r[c])).collect())
    }

    /// The frame nearest to sim time `t`; none when the run never reached `t`.
    pub fn frame_at(&self, t: f64) -> Option<&Frame> {
        if !self.reached(t) {
            return None;
        }
        self.frames
            .iter()
            .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
    }

    /// Sim time of the last sample, metrics or poses (NaN for a run with neither).
    pub fn end(&self) -> f64 {
        let m = self.series("t").ok().and_then(|s| s.last().map(|x| x.0));
        let f = self.frames.last().map(|f| f.t);
        match (m, f) {
            (Some(a), Some(b)) => a.max(b),
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => f64::NAN,
        }
    }

    /// Whether the run lasted until sim time `t`, to within half a metrics sample: a
    /// statistic "at t = 50" of a run that ended at t = 3 has no value. An infinite `t`
    /// means "to the end", which every run with a sample reaches.
    pub fn reached(&self, t: f64) -> bool {
        let end = self.end();
        if t == f64::INFINITY {
            return end.is_finite();
        }
        let half = self
            .series("t")
            .ok()
            .filter(|s| s.len() >= 2)
            .map_or(0.0, |s| 0.5 * (s[1].0 - s[0].0).abs());
        t <= end + half + 1e-9
    }
}
