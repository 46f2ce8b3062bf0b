//! Reading what a run recorded: `poses.csv` one tick at a time (a long run's file is
//! hundreds of megabytes, and a frame needs only the latest tick and the trails), and the
//! robots `events.csv` destroyed. A missing or malformed file is an error naming the file
//! and, for a bad row, its line.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};

/// Every robot of one recorded tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Tick {
    /// round(t / dt).
    pub tick: u64,
    /// Robots as recorded, (id, position).
    pub robots: Vec<(u32, [f64; 2])>,
}

/// `poses.csv` (`t,id,x,y,vx,vy`, rows grouped by t in time order), read tick by tick.
#[derive(Debug)]
pub struct PoseReader {
    path: PathBuf,
    reader: BufReader<File>,
    line: String,
    line_no: usize,
    columns: usize,
    dt: f64,
    /// The latest time a row may have (the scenario's duration).
    t_max: f64,
    /// A row read past the end of the previous tick.
    next: Option<Row>,
}

/// One data row of `poses.csv`.
#[derive(Debug, Clone, Copy)]
struct Row {
    line: usize,
    tick: u64,
    id: u32,
    p: [f64; 2],
}

impl PoseReader {
    /// Open `path` and check its header; `dt` turns times into ticks, and no row may be
    /// later than `t_max` (the scenario's duration: a time past it is a broken record,
    /// and would ask for frames without end).
    pub fn open(path: &Path, dt: f64, t_max: f64) -> anyhow::Result<PoseReader> {
        let file = File::open(path).with_context(|| format!("reading {}", path.display()))?;
        let mut r = PoseReader {
            path: path.to_path_buf(),
            reader: BufReader::with_capacity(1 << 16, file),
            line: String::new(),
            line_no: 0,
            columns: 0,
            dt,
            t_max,
            next: None,
        };
        if !r.read_line()? {
            bail!("{} is empty: no header", path.display());
        }
        let header: Vec<&str> = r.line.trim_end().split(',').collect();
        if header.len() < 4 || header[..4] != ["t", "id", "x", "y"] {
            bail!(
                "{} line 1: the header is `{}`, expected `t,id,x,y,vx,vy`",
                path.display(),
                r.line.trim_end()
            );
        }
        r.columns = header.len();
        Ok(r)
    }

    /// Read the next line into `self.line`; false at the end of the file.
    fn read_line(&mut self) -> anyhow::Result<bool> {
        self.line.clear();
        let n = self
            .reader
            .read_line(&mut self.line)
            .with_context(|| format!("{} line {}", self.path.display(), self.line_no + 1))?;
        self.line_no += 1;
        Ok(n > 0)
    }

    /// The next data row, skipping blank lines.
    fn row(&mut self) -> anyhow::Result<Option<Row>> {
        loop {
            if !self.read_line()? {
                return Ok(None);
            }
            let text = self.line.trim_end();
            if text.is_empty() {
                continue;
            }
            let at = |why: String| anyhow!("{} line {}: {why}", self.path.display(), self.line_no);
            let cells: Vec<&str> = text.split(',').collect();
            if cells.len() != self.columns {
                return Err(at(format!(
                    "{} columns, the header has {}: `{text}`",
                    cells.len(),
                    self.columns
                )));
            }
            let num = |i: usize, name: &str| -> anyhow::Result<f64> {
                match cells[i].parse::<f64>() {
                    Ok(v) if v.is_finite() => Ok(v),
                    _ => Err(at(format!(
                        "{name} = `{}` is not a finite number",
                        cells[i]
                    ))),
                }
            };
            let t = num(0, "t")?;
            if t < 0.0 {
                return Err(at(format!("t = {t} is negative")));
            }
            if t > self.t_max + self.dt {
                return Err(at(format!(
                    "t = {t} is past the scenario's duration ({} s)",
                    self.t_max
                )));
            }
            let id = cells[1]
                .parse::<u32>()
                .map_err(|_| at(format!("id = `{}` is not a robot id", cells[1])))?;
            let p = [num(2, "x")?, num(3, "y")?];
            return Ok(Some(Row {
                line: self.line_no,
                tick: (t / self.dt).round() as u64,
                id,
                p,
            }));
        }
    }

    /// The next tick's robots, or `None` at the end of the file. Ticks come in time
    /// order; a row going back in time is an error.
    pub fn next_tick(&mut self) -> anyhow::Result<Option<Tick>> {
        let first = match self.next.take() {
            Some(r) => r,
            None => match self.row()? {
                Some(r) => r,
                None => return Ok(None),
            },
        };
        let tick = first.tick;
        let mut robots = vec![(first.id, first.p)];
        while let Some(r) = self.row()? {
            if r.tick == tick {
                robots.push((r.id, r.p));
                continue;
            }
            if r.tick < tick {
                bail!(
                    "{} line {}: t = {} goes back in time (the rows before are at t = {})",
                    self.path.display(),
                    r.line,
                    r.tick as f64 * self.dt,
                    tick as f64 * self.dt
                );
            }
            self.next = Some(r);
            break;
        }
        Ok(Some(Tick { tick, robots }))
    }
}

/// The robots scenario events destroyed, id → tick of the event, from `events.csv`
/// (`t,tick,action,destroyed,detail`, the ids joined by `;`). No file: none.
pub fn destroyed(path: &Path) -> anyhow::Result<BTreeMap<u32, u64>> {
    let mut out = BTreeMap::new();
    if !path.exists() {
        return Ok(out);
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    for (i, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let at = |why: String| anyhow!("{} line {}: {why}", path.display(), i + 1);
        let cells: Vec<&str> = line.splitn(5, ',').collect();
        if cells.len() < 4 {
            return Err(at(format!(
                "expected `t,tick,action,destroyed,detail`, got `{line}`"
            )));
        }
        let tick = cells[1]
            .parse::<u64>()
            .map_err(|_| at(format!("tick = `{}` is not a tick", cells[1])))?;
        for id in cells[3].split(';').filter(|s| !s.is_empty()) {
            let id = id
                .parse::<u32>()
                .map_err(|_| at(format!("destroyed robot `{id}` is not a robot id")))?;
            out.insert(id, tick);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(tag: &str, text: &str) -> PathBuf {
        let p = std::env::temp_dir().join(format!(
            "fluidswarm-animate-{tag}-{}.csv",
            std::process::id()
        ));
        std::fs::write(&p, text).expect("write");
        p
    }

    #[test]
    fn ticks_group_rows_and_skip_blank_lines() {
        let p = file(
            "group",
            "t,id,x,y,vx,vy\n0,0,1,2,0,0\n0,1,3,4,0,0\n0.1,0,1.5,2,0,0\n\n0.30000000000000004,1,3,4,0,0\n",
        );
        let mut r = PoseReader::open(&p, 0.1, 10.0).expect("open");
        let a = r.next_tick().expect("ok").expect("tick 0");
        assert_eq!(a.tick, 0);
        assert_eq!(a.robots, vec![(0, [1.0, 2.0]), (1, [3.0, 4.0])]);
        assert_eq!(r.next_tick().expect("ok").expect("tick 1").tick, 1);
        assert_eq!(
            r.next_tick().expect("ok").expect("tick 3").robots,
            vec![(1, [3.0, 4.0])]
        );
        assert_eq!(r.next_tick().expect("ok"), None);
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn bad_rows_name_the_file_and_line() {
        for (text, line, what) in [
            ("t,id,x,y,vx,vy\n0,0,1,2,0,0\n0,1,zz,2,0,0\n", 3, "x = `zz`"),
            ("t,id,x,y,vx,vy\n0,0,1,2,0\n", 2, "5 columns"),
            ("t,id,x,y,vx,vy\n0,-1,1,2,0,0\n", 2, "id = `-1`"),
            (
                "t,id,x,y,vx,vy\n1,0,1,2,0,0\n0.5,0,1,2,0,0\n",
                3,
                "goes back in time",
            ),
            ("t,id,x,y,vx,vy\n0,0,NaN,2,0,0\n", 2, "x = `NaN`"),
            (
                "t,id,x,y,vx,vy\n0,0,1,2,0,0\n1e300,0,1,2,0,0\n",
                3,
                "past the scenario's duration",
            ),
        ] {
            let p = file("bad", text);
            let mut r = PoseReader::open(&p, 0.5, 10.0).expect("open");
            let e = loop {
                match r.next_tick() {
                    Ok(Some(_)) => continue,
                    Ok(None) => panic!("{text:?} read without error"),
                    Err(e) => break e.to_string(),
                }
            };
            assert!(
                e.contains(&format!("{} line {line}: ", p.display())) && e.contains(what),
                "{text:?}: {e}"
            );
            let _ = std::fs::remove_file(p);
        }
        let p = file("header", "a,b,c\n");
        let e = PoseReader::open(&p, 0.5, 10.0)
            .expect_err("bad header")
            .to_string();
        assert!(e.contains("line 1") && e.contains("`a,b,c`"), "{e}");
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn destroyed_robots_from_events_csv() {
        let p = file(
            "events",
            "t,tick,action,destroyed,detail\n60,1200,add_obstacle,,added obstacle 0\n10,200,destroy,3;5,destroyed 2 robots in [0 0 1 1]: [3 5]\n",
        );
        let d = destroyed(&p).expect("events");
        assert_eq!(d.into_iter().collect::<Vec<_>>(), vec![(3, 200), (5, 200)]);
        std::fs::write(&p, "t,tick,action,destroyed,detail\n10,x,destroy,3,\n").expect("write");
        let e = destroyed(&p).expect_err("bad tick").to_string();
        assert!(e.contains("line 2") && e.contains("tick = `x`"), "{e}");
        let _ = std::fs::remove_file(&p);
        assert!(destroyed(&p).expect("no file").is_empty());
    }
}
