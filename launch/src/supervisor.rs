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
