//! Child processes: started so that none outlives the launcher, stopped in order.
//!
//! Every child gets its own process group (a Ctrl-C in the terminal reaches only the
//! launcher, which then stops world-sim first so it can write its summary) and a
//! parent-death signal, so even a SIGKILLed launcher leaves no process behind.
//! [`Children`] kills whatever is still running when it is dropped, so an error path
//! cannot leak processes either.

use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;

/// Low-level process calls that the standard library does not offer.
#[allow(unsafe_code)]
mod sys {
    use std::os::unix::process::CommandExt;
    use std::process::Command;

    /// Ask the kernel to SIGTERM the child when the thread that forked it dies.
    /// Children are forked from the launcher's main thread, which lives as long as it.
    pub fn die_with_parent(cmd: &mut Command) {
        // SAFETY: prctl is async-signal-safe and touches no memory of the parent; this
        // runs in the forked child before exec.
        unsafe {
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) == -1 {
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

    /// Clock ticks per second of /proc/<pid>/stat's CPU times.
    pub fn clock_ticks_per_second() -> f64 {
        // SAFETY: sysconf reads a system constant.
        let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
        if t > 0 {
            t as f64
        } else {
            100.0
        }
    }

    /// Send `signal` to process `pid`.
    pub fn signal(pid: u32, signal: libc::c_int) {
        // SAFETY: kill(2) on a pid we spawned and have not reaped yet, so the pid
        // cannot have been reused.
        unsafe {
            libc::kill(pid as libc::pid_t, signal);
        }
    }
}

pub use sys::clock_ticks_per_second;

/// CPU ticks (user + system) and RSS [kB] of a process, from /proc.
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

/// A started child with its role, for messages.
#[derive(Debug)]
pub struct Proc {
    pub name: String,
    pub child: Child,
    pub status: Option<ExitStatus>,
}

impl Proc {
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Whether it has exited (reaping it if so).
    pub fn poll(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            if let Ok(Some(s)) = self.child.try_wait() {
                self.status = Some(s);
            }
        }
        self.status
    }

    /// SIGSTOP (`true`) or SIGCONT (`false`): a frozen node that may come back.
    pub fn freeze(&mut self, frozen: bool) {
        if self.poll().is_none() {
            sys::signal(
                self.pid(),
                if frozen { libc::SIGSTOP } else { libc::SIGCONT },
            );
        }
    }

    pub fn terminate(&mut self) {
        if self.poll().is_none() {
            sys::signal(self.pid(), libc::SIGTERM);
        }
    }

    pub fn kill(&mut self) {
        if self.poll().is_none() {
            let _ = self.child.kill();
            if let Ok(s) = self.child.wait() {
                self.status = Some(s);
            }
        }
    }
}

/// Start `program` with `args`, output to `log` (stdout and stderr appended).
pub fn spawn(name: &str, program: &Path, args: &[String], log: &Path) -> anyhow::Result<Proc> {
    let out = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .with_context(|| format!("opening log {}", log.display()))?;
    let err = out.try_clone()?;
    let mut cmd = Command::new(program);
    cmd.args(args).stdin(Stdio::null()).stdout(out).stderr(err);
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    sys::die_with_parent(&mut cmd);
    let child = cmd
        .spawn()
        .with_context(|| format!("starting {name} ({})", program.display()))?;
    Ok(Proc {
        name: name.to_string(),
        child,
        status: None,
    })
}

/// Resident memory of a run's processes: a first sample once the run is under way and
/// the latest one, per process name (a restarted process keeps its name).
#[derive(Debug, Default)]
pub struct RssLog {
    first: std::collections::BTreeMap<String, (u32, u64)>,
    last: std::collections::BTreeMap<String, (u32, u64)>,
}

impl RssLog {
    /// Look at every running child; `first` samples only count once `under_way`.
    pub fn sample(&mut self, children: &Children, under_way: bool) {
        for p in &children.procs {
            if p.status.is_some() {
                continue;
            }
            if let Some((_, kb)) = proc_usage(p.pid()) {
                if under_way {
                    self.first.entry(p.name.clone()).or_insert((p.pid(), kb));
                }
                self.last.insert(p.name.clone(), (p.pid(), kb));
            }
        }
    }

    /// `processes.csv`: `name,pid_start,rss_start_kb,pid_end,rss_end_kb`.
    pub fn write(&self, path: &Path) -> anyhow::Result<()> {
        let mut out = String::from("name,pid_start,rss_start_kb,pid_end,rss_end_kb\n");
        for (name, &(pid1, kb1)) in &self.last {
            let (pid0, kb0) = self.first.get(name).copied().unwrap_or((pid1, kb1));
            out.push_str(&format!("{name},{pid0},{kb0},{pid1},{kb1}\n"));
        }
        std::fs::write(path, out).with_context(|| format!("writing {}", path.display()))
    }

    /// (start, end) RSS in kB of each process name.
    pub fn pairs(&self) -> Vec<(String, u64, u64)> {
        self.last
            .iter()
            .map(|(n, &(_, end))| {
                let start = self.first.get(n).map_or(end, |&(_, kb)| kb);
                (n.clone(), start, end)
            })
            .collect()
    }
}

/// Every process a run started; dropping it kills the survivors.
#[derive(Debug, Default)]
pub struct Children {
    pub procs: Vec<Proc>,
}

impl Children {
    pub fn push(&mut self, p: Proc) {
        self.procs.push(p);
    }

    /// Processes still running.
    pub fn running(&mut self) -> usize {
        self.procs
            .iter_mut()
            .filter_map(|p| p.poll().is_none().then_some(()))
            .count()
    }

    /// Wait until all exited or `timeout` passed; returns whether all exited.
    pub async fn wait_all(&mut self, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        loop {
            if self.running() == 0 {
                return true;
            }
            if Instant::now() >= deadline {
                return false;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// Wait until process `index` exited or `timeout` passed; returns whether it exited.
    pub async fn wait_one(&mut self, index: usize, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        while self.procs[index].poll().is_none() {
            if Instant::now() >= deadline {
                return false;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        true
    }

    /// SIGTERM everything, wait `grace`, SIGKILL what is left.
    pub async fn stop_all(&mut self, grace: Duration) {
        for p in &mut self.procs {
            p.terminate();
        }
        if !self.wait_all(grace).await {
            for p in &mut self.procs {
                p.kill();
            }
        }
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        for p in &mut self.procs {
            p.kill();
        }
    }
}
