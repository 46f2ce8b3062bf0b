//! Cutting a run directory's CSV in place, for a resume.
//!
//! Every CSV world-sim writes is a header line and then rows in tick order, appended and
//! flushed as they are made. A world-sim that was killed leaves at most a torn last line
//! (no newline, or garbage the kernel kept of an interrupted write). To resume at tick K,
//! each file is cut at the byte offset just after its last complete, well-formed row of a
//! tick before K (`File::set_len`), synced, and appended to from there: no row before K
//! is ever rewritten, so a crash during a resume cannot lose it.
//!
//! The rows are found by reading the file backward from its end in growing windows, so a
//! resume costs the rows it looks at (the last tick or two), not the size of the file.
//! The scan itself is a pure function of a window of bytes ([`find_cut`], [`last_tick`]).

use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

use anyhow::{bail, Context};
use fluidswarm_procs::private;

/// The first window read from a file's end; it grows ×4 until the scan has its answer.
const FIRST_WINDOW: u64 = 64 * 1024;

/// Where a row says its tick.
#[derive(Debug, Clone, Copy)]
pub enum TickAt {
    /// The first column is the sim time t [s]; the tick is t / dt.
    Time { dt: f64 },
    /// This column holds the tick.
    Column(usize),
}

/// One CSV of the run directory: its header and how to read a row.
#[derive(Debug, Clone, Copy)]
pub struct Table<'a> {
    pub header: &'a str,
    pub tick: TickAt,
    /// Every column is a number (poses, metrics, gaps); `events.csv` ends in free text.
    pub numeric: bool,
}

impl Table<'_> {
    /// The tick of `line` if it is a complete, well-formed row of this table: the
    /// header's number of columns, numbers where numbers belong.
    pub fn tick_of(&self, line: &[u8]) -> Option<u64> {
        let line = std::str::from_utf8(line).ok()?;
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != self.header.split(',').count() {
            return None;
        }
        if self.numeric && fields.iter().any(|f| f.parse::<f64>().is_err()) {
            return None;
        }
        match self.tick {
            TickAt::Time { dt } => {
                let t = fields[0].parse::<f64>().ok()?;
                (t.is_finite() && t >= 0.0).then(|| (t / dt).round() as u64)
            }
            TickAt::Column(i) => fields.get(i)?.parse::<u64>().ok(),
        }
    }
}

/// The bytes of a file from `start` to its end.
#[derive(Debug, Clone, Copy)]
pub struct Window<'a> {
    pub start: u64,
    pub bytes: &'a [u8],
}

impl<'a> Window<'a> {
    /// Complete lines (without their newline), last first, with the file offset of the
    /// byte after their newline. The bytes after the last newline (a torn row) are left
    /// out, and so is the window's first line unless the window starts the file (it may
    /// begin mid-line).
    fn lines_back(self) -> impl Iterator<Item = (u64, &'a [u8])> {
        let bytes = self.bytes;
        let start = self.start;
        let mut newline = bytes.iter().rposition(|&b| b == b'\n');
        std::iter::from_fn(move || {
            let nl = newline?;
            let begin = match bytes[..nl].iter().rposition(|&b| b == b'\n') {
                Some(p) => p + 1,
                None if start == 0 => 0,
                None => {
                    newline = None;
                    return None;
                }
            };
            newline = begin.checked_sub(1);
            Some((start + nl as u64 + 1, &bytes[begin..nl]))
        })
    }

    fn whole(self) -> bool {
        self.start == 0
    }
}

/// What a scan of a window found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Scan<T> {
    Found(T),
    /// The window does not reach far enough back: read a larger one.
    More,
}

/// Where to cut a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cut {
    /// Keep the bytes before this offset.
    At(u64),
    /// No complete header (an empty file, or one cut short in its first line): write
    /// the header anew.
    Header,
}

/// The end of the last well-formed row of `table` with a tick before `before` (or of
/// the header when there is none). Fails when the file's first line is not the header.
pub fn find_cut(w: Window<'_>, table: &Table<'_>, before: u64) -> anyhow::Result<Scan<Cut>> {
    for (end, line) in w.lines_back() {
        if end == line.len() as u64 + 1 {
            // The file's first line.
            if line != table.header.as_bytes() {
                bail!(
                    "it does not start with the header `{}` (found `{}`)",
                    table.header,
                    String::from_utf8_lossy(line)
                );
            }
            return Ok(Scan::Found(Cut::At(end)));
        }
        if table.tick_of(line).is_some_and(|k| k < before) {
            return Ok(Scan::Found(Cut::At(end)));
        }
    }
    Ok(if w.whole() {
        Scan::Found(Cut::Header)
    } else {
        Scan::More
    })
}

/// The tick of the last well-formed row; `None` when there is no row.
pub fn last_tick(w: Window<'_>, table: &Table<'_>) -> Scan<Option<u64>> {
    for (end, line) in w.lines_back() {
        if end == line.len() as u64 + 1 {
            return Scan::Found(None);
        }
        if let Some(k) = table.tick_of(line) {
            return Scan::Found(Some(k));
        }
    }
    if w.whole() {
        Scan::Found(None)
    } else {
        Scan::More
    }
}

/// Run `scan` on ever larger windows at the end of `file` until it has its answer.
fn scan_back<T>(
    file: &mut File,
    mut scan: impl FnMut(Window<'_>) -> anyhow::Result<Scan<T>>,
) -> anyhow::Result<T> {
    let len = file.metadata()?.len();
    let mut size = FIRST_WINDOW.min(len);
    loop {
        let start = len - size;
        file.seek(SeekFrom::Start(start))?;
        let mut bytes = Vec::with_capacity(size as usize);
        Read::by_ref(file).take(size).read_to_end(&mut bytes)?;
        if let Scan::Found(t) = scan(Window {
            start,
            bytes: &bytes,
        })? {
            return Ok(t);
        }
        // `More` is only answered for a window that does not start the file.
        size = size.saturating_mul(4).min(len);
    }
}

/// The tick of the last well-formed row of the file at `path` (`None`: no row).
pub fn last_tick_of(path: &Path, table: &Table<'_>) -> anyhow::Result<Option<u64>> {
    let mut f = private::open_regular(path)?;
    scan_back(&mut f, |w| Ok(last_tick(w, table)))
        .with_context(|| format!("reading {}", path.display()))
}

/// Cut the file at `path` after its last well-formed row of a tick before `before`,
/// sync it, and return it open at its new end for appending. A file that is missing or
/// has no complete header is (re)started with the header. It is opened as every file of
/// the run directory is ([`private::open_rw`]: 0600, never through a link).
pub fn cut_in_place(path: &Path, table: &Table<'_>, before: u64) -> anyhow::Result<File> {
    let mut f = private::open_rw(path)?;
    let cut = scan_back(&mut f, |w| find_cut(w, table, before))
        .with_context(|| format!("resuming {}", path.display()))?;
    let len = f.metadata()?.len();
    match cut {
        Cut::At(end) if end == len => {}
        Cut::At(end) => f
            .set_len(end)
            .with_context(|| format!("cutting {} at byte {end}", path.display()))?,
        Cut::Header => {
            f.set_len(0)
                .with_context(|| format!("emptying {}", path.display()))?;
            f.seek(SeekFrom::Start(0))?;
            writeln!(f, "{}", table.header)
                .with_context(|| format!("writing the header of {}", path.display()))?;
        }
    }
    // Every row kept is on disk before anything is appended after it.
    f.sync_all()
        .with_context(|| format!("syncing {}", path.display()))?;
    f.seek(SeekFrom::End(0))?;
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    const POSES: Table<'static> = Table {
        header: "t,id,x,y,vx,vy",
        tick: TickAt::Time { dt: 0.5 },
        numeric: true,
    };

    fn whole(bytes: &[u8]) -> Window<'_> {
        Window { start: 0, bytes }
    }

    const FILE: &[u8] = b"t,id,x,y,vx,vy\n0,0,1,1,0,0\n0,1,2,2,0,0\n0.5,0,1,1,0,0\n0.5,1,2,2,0,0\n1,0,1,1,0,0\n1,1,2,2,0,0\n";

    #[test]
    fn a_cut_in_the_middle_keeps_every_row_of_the_ticks_before() {
        let cut = find_cut(whole(FILE), &POSES, 1).expect("scan");
        let at = b"t,id,x,y,vx,vy\n0,0,1,1,0,0\n0,1,2,2,0,0\n".len() as u64;
        assert_eq!(cut, Scan::Found(Cut::At(at)));
        assert_eq!(last_tick(whole(FILE), &POSES), Scan::Found(Some(2)));
    }

    #[test]
    fn a_torn_last_line_is_never_kept() {
        let mut torn = FILE.to_vec();
        torn.extend_from_slice(b"1.5,0,1.2");
        assert_eq!(last_tick(whole(&torn), &POSES), Scan::Found(Some(2)));
        let cut = find_cut(whole(&torn), &POSES, 99).expect("scan");
        assert_eq!(cut, Scan::Found(Cut::At(FILE.len() as u64)));
        // Garbage that did end in a newline is not a row either.
        let mut junk = FILE.to_vec();
        junk.extend_from_slice(b"1.5,0,\0\0\0,1,0,0\n");
        assert_eq!(last_tick(whole(&junk), &POSES), Scan::Found(Some(2)));
    }

    #[test]
    fn an_empty_file_or_a_torn_header_is_started_again() {
        for bytes in [&b""[..], b"t,id,x"] {
            assert_eq!(
                find_cut(whole(bytes), &POSES, 5).expect("scan"),
                Scan::Found(Cut::Header)
            );
            assert_eq!(last_tick(whole(bytes), &POSES), Scan::Found(None));
        }
        let header = b"t,id,x,y,vx,vy\n";
        assert_eq!(
            find_cut(whole(header), &POSES, 5).expect("scan"),
            Scan::Found(Cut::At(header.len() as u64))
        );
    }

    #[test]
    fn a_file_that_is_not_this_table_is_refused_naming_its_header() {
        let e = find_cut(whole(b"a,b\n1,2\n"), &POSES, 5).expect_err("refused");
        assert!(e.to_string().contains("`a,b`"), "{e}");
    }

    #[test]
    fn a_window_that_starts_mid_file_asks_for_more_until_it_can_answer() {
        // The last 20 bytes hold only tick 2's rows (and a partial line before them).
        let start = FILE.len() - 20;
        let w = Window {
            start: start as u64,
            bytes: &FILE[start..],
        };
        assert_eq!(find_cut(w, &POSES, 2).expect("scan"), Scan::More);
        assert_eq!(last_tick(w, &POSES), Scan::Found(Some(2)));
    }
}
