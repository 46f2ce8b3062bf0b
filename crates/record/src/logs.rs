//! Process logs merged into a finished recording: every line at warning and above from
//! the run's `logs/*.log` becomes a `foxglove.Log` message on `/log`, placed on the
//! sim-time axis through the recording's `/sim/clock` (wall time at sim times).
//!
//! The file is rewritten beside itself and renamed over the original, so a merge that
//! fails half-way leaves the recording as it was.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use foxglove::messages::Log;
use foxglove::Encode;

use crate::mcap::topics;
use crate::scene::stamp;

pub use crate::mcap::Level;

/// One log line at warning or above.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLine {
    /// Wall time [ns since the Unix epoch].
    pub wall_ns: u64,
    pub level: Level,
    /// The process (the log file's name without `.log`).
    pub process: String,
    /// The rest of the line after the level.
    pub message: String,
}

#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    #[error("{path}: {why}")]
    Read { path: PathBuf, why: String },
    #[error("writing {path}: {why}")]
    Write { path: PathBuf, why: String },
    /// A file that could not be opened, with its path and why.
    #[error("{0}")]
    File(String),
}

/// Nanoseconds since the epoch of a `YYYY-MM-DDTHH:MM:SS[.fraction]Z` timestamp (the
/// format the processes log in), or `None`.
pub fn parse_utc(s: &str) -> Option<u64> {
    let s = s.strip_suffix('Z')?;
    let (date, time) = s.split_once('T')?;
    let mut d = date.splitn(3, '-').map(|x| x.parse::<i64>().ok());
    let (y, m, day) = (d.next()??, d.next()??, d.next()??);
    let (hms, frac) = time.split_once('.').unwrap_or((time, ""));
    let mut t = hms.splitn(3, ':').map(|x| x.parse::<u64>().ok());
    let (hh, mm, ss) = (t.next()??, t.next()??, t.next()??);
    if !(1..=12).contains(&m) || !(1..=31).contains(&day) || hh > 23 || mm > 59 || ss > 60 {
        return None;
    }
    if frac.len() > 9 || !frac.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let nanos: u64 = if frac.is_empty() {
        0
    } else {
        frac.parse::<u64>().ok()? * 10u64.pow(9 - frac.len() as u32)
    };
    // Days from 1970-01-01 of a proleptic Gregorian date (Howard Hinnant's algorithm).
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    let secs = u64::try_from(days).ok()? * 86_400 + hh * 3600 + mm * 60 + ss;
    Some(secs * 1_000_000_000 + nanos)
}

/// The warning-and-above lines of one process's log (tracing's default format:
/// `TIMESTAMP  LEVEL target: message`). Other lines, and lines that do not parse (a
/// panic's backtrace, say), are skipped.
pub fn warnings(process: &str, text: &str) -> Vec<LogLine> {
    text.lines()
        .filter_map(|line| {
            let mut parts = line.split_whitespace();
            let wall_ns = parse_utc(parts.next()?)?;
            let level = match parts.next()? {
                "WARN" => Level::Warning,
                "ERROR" => Level::Error,
                _ => return None,
            };
            let rest = line
                .split_once(if level == Level::Warning {
                    "WARN"
                } else {
                    "ERROR"
                })?
                .1;
            Some(LogLine {
                wall_ns,
                level,
                process: process.to_string(),
                message: rest.trim().to_string(),
            })
        })
        .collect()
}

/// Sim time [ns] of wall time `wall` from (wall, sim) pairs sorted by wall time:
/// linear between two pairs, the nearest pair's sim time outside them.
fn sim_of(clock: &[(u64, u64)], wall: u64) -> u64 {
    match clock.partition_point(|&(w, _)| w <= wall) {
        0 => clock.first().map_or(0, |c| c.1),
        k if k == clock.len() => clock[k - 1].1,
        k => {
            let ((w0, s0), (w1, s1)) = (clock[k - 1], clock[k]);
            if w1 == w0 || s1 < s0 {
                return s0;
            }
            let f = (wall - w0) as f64 / (w1 - w0) as f64;
            s0 + (f * (s1 - s0) as f64) as u64
        }
    }
}

/// Merge `lines` into the recording at `path` on `/log`; returns how many were added.
/// Lines from before the recording's first clock sample or after its last take the
/// nearest sample's sim time.
pub fn merge(path: &Path, lines: &[LogLine]) -> Result<usize, MergeError> {
    let read_err = |why: String| MergeError::Read {
        path: path.to_path_buf(),
        why,
    };
    let bytes = std::fs::read(path).map_err(|e| read_err(e.to_string()))?;
    // A segment a crash cut short keeps every message before the tear, and is written
    // back whole.
    let messages: Vec<mcap::Message> = mcap::MessageStream::new(&bytes)
        .map_err(|e| read_err(e.to_string()))?
        .map_while(Result::ok)
        .collect();
    let mut clock: Vec<(u64, u64)> = messages
        .iter()
        .filter(|m| m.channel.topic == topics::CLOCK)
        .filter_map(|m| {
            let v: serde_json::Value = serde_json::from_slice(&m.data).ok()?;
            Some((v["wall_unix_ns"].as_u64()?, m.log_time))
        })
        .collect();
    clock.sort_unstable();
    if clock.is_empty() {
        return Ok(0);
    }
    let mut placed: Vec<(u64, &LogLine)> = lines
        .iter()
        .map(|l| (sim_of(&clock, l.wall_ns), l))
        .collect();
    placed.sort_by_key(|p| p.0);
    if placed.is_empty() {
        return Ok(0);
    }

    let schema = Log::get_schema().ok_or_else(|| read_err("no foxglove.Log schema".into()))?;
    // Ids after every one in the file (schema id 0 means "no schema").
    let next_id = messages.iter().map(|m| m.channel.id).max().unwrap_or(0) + 1;
    let schema_id = messages
        .iter()
        .filter_map(|m| m.channel.schema.as_ref().map(|s| s.id))
        .max()
        .unwrap_or(0)
        + 1;
    let log_channel = Arc::new(mcap::Channel {
        id: next_id,
        topic: topics::LOG.to_string(),
        schema: Some(Arc::new(mcap::Schema {
            id: schema_id,
            name: schema.name.clone(),
            encoding: schema.encoding.clone(),
            data: Cow::Owned(schema.data.to_vec()),
        })),
        message_encoding: Log::get_message_encoding(),
        metadata: BTreeMap::new(),
    });

    let tmp = path.with_extension("mcap.merging");
    let write_err = |why: String| MergeError::Write {
        path: tmp.clone(),
        why,
    };
    // Never through a link; 0600 as the recording it replaces.
    let file = fluidswarm_procs::private::create_fresh(&tmp)
        .map_err(|e| MergeError::File(e.to_string()))?;
    let options = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(crate::mcap::CHUNK_BYTES));
    let mut w = options
        .create(BufWriter::new(file))
        .map_err(|e| write_err(e.to_string()))?;
    let mut pending = placed.iter().peekable();
    let mut seq = 0u32;
    let mut write_log = |w: &mut mcap::Writer<_>, time: u64, l: &LogLine| {
        let msg = Log {
            timestamp: Some(stamp(time as f64 / 1e9)),
            level: l.level as i32,
            message: l.message.clone(),
            name: l.process.clone(),
            file: String::new(),
            line: 0,
        };
        let mut buf = Vec::new();
        msg.encode(&mut buf).map_err(|e| write_err(e.to_string()))?;
        seq += 1;
        w.write(&mcap::Message {
            channel: log_channel.clone(),
            sequence: seq,
            log_time: time,
            publish_time: time,
            data: Cow::Owned(buf),
        })
        .map_err(|e| write_err(e.to_string()))
    };
    for m in &messages {
        while let Some(&&(time, l)) = pending.peek() {
            if time > m.log_time {
                break;
            }
            write_log(&mut w, time, l)?;
            pending.next();
        }
        w.write(m).map_err(|e| write_err(e.to_string()))?;
    }
    for &(time, l) in pending {
        write_log(&mut w, time, l)?;
    }
    w.finish().map_err(|e| write_err(e.to_string()))?;
    drop(w);
    std::fs::rename(&tmp, path).map_err(|e| write_err(e.to_string()))?;
    Ok(placed.len())
}

/// Merge the warnings of every `*.log` in `logs` into each recording segment of `dir`
/// (`run.mcap`, `run.1.mcap`, …); returns the lines added.
pub fn merge_run_logs(dir: &Path, logs: &Path) -> Result<usize, MergeError> {
    let mut lines = Vec::new();
    let entries = std::fs::read_dir(logs).map_err(|e| MergeError::Read {
        path: logs.to_path_buf(),
        why: e.to_string(),
    })?;
    let mut files: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "log"))
        .collect();
    files.sort();
    for f in files {
        let process = f
            .file_stem()
            .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
        // A log that cannot be read as text (binary noise) is skipped, not fatal.
        let Ok(text) = std::fs::read_to_string(&f) else {
            continue;
        };
        lines.extend(warnings(&process, &text));
    }
    // Each line goes to the segment that was being written at its wall time: the last
    // one that started before it (the first segment takes what came before any).
    let segments: Vec<PathBuf> = (0..)
        .map(|k| dir.join(crate::mcap::segment_name(k)))
        .take_while(|p| p.is_file())
        .collect();
    let mut starts = Vec::with_capacity(segments.len());
    for seg in &segments {
        starts.push(first_wall(seg)?);
    }
    let mut added = 0;
    for (k, seg) in segments.iter().enumerate() {
        let mine: Vec<LogLine> = lines
            .iter()
            .filter(|l| {
                let began = k == 0 || starts[k].is_some_and(|s| l.wall_ns >= s);
                let next = starts[k + 1..].iter().flatten().next();
                began && next.is_none_or(|&n| l.wall_ns < n)
            })
            .cloned()
            .collect();
        added += merge(seg, &mine)?;
    }
    Ok(added)
}

/// The wall time of a segment's first clock sample (None if it has none).
fn first_wall(path: &Path) -> Result<Option<u64>, MergeError> {
    let bytes = std::fs::read(path).map_err(|e| MergeError::Read {
        path: path.to_path_buf(),
        why: e.to_string(),
    })?;
    let Ok(stream) = mcap::MessageStream::new(&bytes) else {
        return Ok(None);
    };
    for m in stream.flatten() {
        if m.channel.topic == topics::CLOCK {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap_or_default();
            return Ok(v["wall_unix_ns"].as_u64());
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_timestamps_parse_to_unix_nanoseconds() {
        assert_eq!(parse_utc("1970-01-01T00:00:01Z"), Some(1_000_000_000));
        // date -u -d 2026-12-15T08:12:43Z +%s = 1797322363
        assert_eq!(
            parse_utc("2026-12-15T08:12:43.217933Z"),
            Some(1_797_322_363_217_933_000)
        );
        assert_eq!(
            parse_utc("2024-02-29T00:00:00Z"),
            Some(1_709_164_800_000_000_000)
        );
        for bad in [
            "2026-13-01T00:00:00Z",
            "2026-12-15 08:12:43Z",
            "garbage",
            "2026-12-15T08:12:43",
        ] {
            assert_eq!(parse_utc(bad), None, "{bad}");
        }
    }

    #[test]
    fn only_warnings_and_errors_are_taken_with_their_message() {
        let text = "2026-12-15T08:12:43.000000Z  INFO world_sim: robot joined\n\
                    2026-12-15T08:12:44.500000Z  WARN robot_node::node: late frame tick=3\n\
                    thread 'main' panicked at src/x.rs:1:1\n\
                    2026-12-15T08:12:45.000000Z ERROR robot_node: gone";
        let l = warnings("robot-3", text);
        assert_eq!(l.len(), 2);
        assert_eq!(l[0].level, Level::Warning);
        assert_eq!(l[0].message, "robot_node::node: late frame tick=3");
        assert_eq!(l[0].process, "robot-3");
        assert_eq!(l[1].level, Level::Error);
        assert_eq!(l[1].wall_ns - l[0].wall_ns, 500_000_000);
    }

    #[test]
    fn wall_time_maps_to_sim_time_between_clock_samples_and_clamps_outside() {
        let clock = [(1_000, 0), (3_000, 1_000_000), (5_000, 3_000_000)];
        assert_eq!(sim_of(&clock, 500), 0);
        assert_eq!(sim_of(&clock, 2_000), 500_000);
        assert_eq!(sim_of(&clock, 4_000), 2_000_000);
        assert_eq!(sim_of(&clock, 9_000), 3_000_000);
    }
}
