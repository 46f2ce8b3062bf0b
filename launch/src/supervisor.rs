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

pub use fluidswarm_procs::{clock_ticks_per_second, proc_usage};
use fluidswarm_procs::{die_with_parent, signal, Signal};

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
            signal(self.pid(), if frozen { Signal::Stop } else { Signal::Cont });
        }
    }

    pub fn terminate(&mut self) {
        if self.poll().is_none() {
            signal(self.pid(), Signal::Term);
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
    let out = fluidswarm_bus::open_log(log)?;
    let err = out.try_clone()?;
    let mut cmd = Command::new(program);
    cmd.args(args).stdin(Stdio::null()).stdout(out).stderr(err);
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    die_with_parent(&mut cmd);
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

    /// `processes.csv`: `name,pid_start,rss_start_kb,pid_end,rss_end_kb` (0600, never
    /// through a link, as every file of the run directory).
    pub fn write(&self, path: &Path) -> anyhow::Result<()> {
        let mut out = String::from("name,pid_start,rss_start_kb,pid_end,rss_end_kb\n");
        for (name, &(pid1, kb1)) in &self.last {
            let (pid0, kb0) = self.first.get(name).copied().unwrap_or((pid1, kb1));
            out.push_str(&format!("{name},{pid0},{kb0},{pid1},{kb1}\n"));
        }
        Ok(fluidswarm_procs::private::write(path, out)?)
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
