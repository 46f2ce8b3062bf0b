//! # fluidswarm-procs — the few process and file calls the standard library lacks
//!
//! swarm-launch and ccl-operator both start robot processes that must never outlive
//! them, and every process of a run writes into its run directory. The unsafe calls
//! that takes live here, once:
//!
//! - [`die_with_parent`] — the child gets SIGKILL when the thread that forked it dies.
//! - [`signal`] — SIGTERM / SIGSTOP / SIGCONT a child (SIGKILL is `Child::kill`).
//! - [`proc_usage`], [`clock_ticks_per_second`] — CPU time and RSS from /proc.
//! - [`private`] — the run directory and its files: 0700 and 0600, this user's alone,
//!   never opened through a link or blocked on by a FIFO.
#![allow(unsafe_code)]

pub mod private;

use std::os::unix::process::CommandExt;
use std::process::Command;

/// A signal for [`signal`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    Term,
    Stop,
    Cont,
}

/// Ask the kernel to SIGKILL the child when the thread that forks it dies, so a parent
/// that is SIGKILLed leaves no child behind. Fork from a thread that lives as long as the
/// parent (its main thread, or a dedicated spawner thread).
///
/// SIGKILL, not SIGTERM: a stopped child (SIGSTOP, a fault test's frozen robot) does not
/// act on SIGTERM until it is continued, and nobody is left to continue it. No graceful
/// exit is lost by it: a parent that stops normally stops its children itself first
/// (swarm-launch's supervisor, ccl-operator's `stop_all`: SIGTERM, a grace period, then
/// SIGKILL); this signal only fires when the parent died without doing so, and what the
/// children write is kept as they go (world-sim's CSV rows, the operator's state file),
/// for `--resume`.
pub fn die_with_parent(cmd: &mut Command) {
    // SAFETY: prctl, getppid and _exit are async-signal-safe and touch no memory of the
    // parent; this runs in the forked child before exec.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) == -1 {
                return Err(std::io::Error::last_os_error());
            }
            // The parent may have died between fork and prctl.
            if libc::getppid() == 1 {
                libc::_exit(1);
            }
            Ok(())
        });
    }
}

/// Send `sig` to process `pid`. Call it only for a child not yet reaped, so the pid
/// cannot have been reused.
pub fn signal(pid: u32, sig: Signal) {
    let sig = match sig {
        Signal::Term => libc::SIGTERM,
        Signal::Stop => libc::SIGSTOP,
        Signal::Cont => libc::SIGCONT,
    };
    // SAFETY: kill(2) has no memory effects on this process.
    unsafe {
        libc::kill(pid as libc::pid_t, sig);
    }
}

/// Clock ticks per second of /proc/<pid>/stat's CPU times.
pub fn clock_ticks_per_second() -> f64 {
    // SAFETY: sysconf only reads a system constant.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 {
        t as f64
    } else {
        100.0
    }
}

/// The parent of a process, from /proc; None if it is gone.
pub fn parent_pid(pid: u32) -> Option<u32> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // After the parenthesised command name (which may hold spaces): state, then ppid.
    stat.rsplit_once(')')?
        .1
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// CPU ticks (user + system) and RSS [kB] of a process, from /proc; None if it is gone.
pub fn proc_usage(pid: u32) -> Option<(u64, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the parenthesised command name; utime and stime are 14 and 15.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or(0);
    Some((ticks, rss))
}

/// Raise this process's open-file limit to its hard limit: a hub holds a socket per
/// session and per handshake in progress (`fluidswarm_bus::size_hub`), more than a
/// default soft limit of 1024 allows. Returns the limit in force.
pub fn raise_open_files() -> std::io::Result<u64> {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit/setrlimit read and write the struct we pass, nothing else.
    if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    if lim.rlim_cur < lim.rlim_max {
        let want = libc::rlimit {
            rlim_cur: lim.rlim_max,
            rlim_max: lim.rlim_max,
        };
        // SAFETY: as above.
        if unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &want) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
        lim = want;
    }
    Ok(lim.rlim_cur)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn usage_of_this_process_and_signals_to_a_child() {
        // SAFETY: getppid only reads this process's parent id.
        let ppid = unsafe { libc::getppid() } as u32;
        assert_eq!(parent_pid(std::process::id()), Some(ppid));
        assert_eq!(parent_pid(u32::MAX), None);
        let (ticks, rss) = proc_usage(std::process::id()).expect("our own /proc entry");
        assert!(rss > 0);
        let _ = ticks;
        assert!(clock_ticks_per_second() >= 1.0);
        let mut cmd = Command::new("sleep");
        cmd.arg("30");
        die_with_parent(&mut cmd);
        let mut child = cmd.spawn().expect("sleep");
        signal(child.id(), Signal::Stop);
        let state = |pid: u32| {
            std::fs::read_to_string(format!("/proc/{pid}/stat"))
                .ok()
                .and_then(|s| {
                    s.rsplit_once(')')
                        .map(|(_, r)| r.trim_start().chars().next())
                })
                .flatten()
        };
        let mut stopped = false;
        for _ in 0..100 {
            if state(child.id()) == Some('T') {
                stopped = true;
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        signal(child.id(), Signal::Cont);
        signal(child.id(), Signal::Term);
        let status = child.wait().expect("wait");
        assert!(stopped, "SIGSTOP stopped it");
        assert!(!status.success(), "SIGTERM ended it");
        assert!(proc_usage(u32::MAX).is_none());
    }
}
