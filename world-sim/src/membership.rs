//! Membership: who has a body. A robot gets one when its liveliness token is up and it
//! said `Hello` (at the spawn point it asked for, or the one a CCL round gave it), loses
//! it when its token goes, and a robot destroyed by a scenario event never gets one
//! again. In lockstep with the CCL, joins are part of the replayable run: only the
//! scenario's own ids and those a CCL round admitted may join ([`World::may_join`]).
//!
//! Before the first tick [`World::join`] waits for `expect` robots (and the CCL, with
//! `--ccl`) while they keep joining: until none joined for `join_timeout_s`, or
//! `join_cap_s` at most ([`JoinWait`]).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use fluidswarm_protocol::{RegionOp, RobotOutput};
use fluidswarm_scenario::ClockMode;
use tracing::{info, warn};
use zenoh::qos::{CongestionControl, Priority};

use crate::events::Event;
use crate::join_wait::{id_ranges, JoinWait};
use crate::world::World;

impl<'s> World<'s> {
    /// Apply a membership event; outputs are returned to the caller.
    pub(crate) fn on_membership(&mut self, event: Event) -> Option<RobotOutput> {
        match event {
            Event::Alive(id) => {
                self.alive.insert(id);
                self.candidates.insert(id);
            }
            Event::Gone(id) => {
                self.alive.remove(&id);
                self.hellos.remove(&id);
                // With --ros2 the bodies are the world's: a controller leaving stops
                // commanding its base (the watchdog), the base stays.
                if self.ros2.is_none() && self.sim.robot_ids().contains(&id) {
                    info!(robot = id, "node gone: removing its body");
                    self.sim.remove_robot(id);
                    self.region_op(RegionOp::Remove { id });
                    self.frame_pubs.remove(&id);
                    self.failed.remove(&id);
                    self.departed.push(id);
                }
            }
            // Ids are below `id_bound` (checked in `event`), so neither map outgrows it.
            Event::Hello(h) => {
                self.hellos.insert(h.id, h.spawn);
                self.candidates.insert(h.id);
            }
            Event::Output(o) if self.ros2.is_some() => {
                let why = format!(
                    "robot {}'s native output: this world serves ROS 2 robots (--ros2)",
                    o.id
                );
                self.rejects.reject("out", "ros2", &why);
            }
            Event::Output(o) => return Some(o),
            // The lockstep wait looks at the collector itself.
            Event::Answered => {}
            Event::Ccl(up) => {
                let tick = self.sim.tick();
                let mut gone = false;
                if let Some(link) = &mut self.ccl {
                    info!(up, tick, "the CCL's liveliness token changed");
                    if up && (link.lost || link.last_round.is_some()) {
                        // Back after a restart: asked again from the next tick on.
                        link.lost = false;
                        link.last_round = None;
                    }
                    // Once rounds ran, a CCL that goes away misses decisions.
                    gone = !up && link.alive && link.last_round.is_some();
                    link.alive = up;
                }
                if gone {
                    self.irreproducible(format!("the CCL went away at tick {tick}"));
                }
            }
        }
        None
    }

    /// Give a body to every robot that is alive and said hello, in id order.
    pub(crate) async fn admit(&mut self) {
        if self.ros2.is_some() {
            // Every body was placed at the start; a native Hello gets none.
            return;
        }
        // Ready: alive, said hello, no body yet, not destroyed. Only a Hello or a token
        // makes a robot ready, and both add it to the candidates; one that is not ready
        // leaves them until the next. A refused one stays: a CCL round may admit it.
        let ready: Vec<(u32, [f64; 2])> = self
            .candidates
            .iter()
            .filter_map(|id| {
                let spawn = self.hellos.get(id)?;
                (self.alive.contains(id)
                    && !self.frame_pubs.contains_key(id)
                    && !self.destroyed.contains(id))
                .then_some((*id, *spawn))
            })
            .collect();
        self.candidates.clear();
        let (ready, refused): (Vec<_>, Vec<_>) =
            ready.into_iter().partition(|(id, _)| self.may_join(*id));
        for (id, _) in refused {
            self.candidates.insert(id);
            let why =
                format!("robot {id} is beyond the scenario's robots and no CCL round admitted it");
            self.rejects.reject("hello", "not_deployed", &why);
        }
        for (id, spawn) in ready {
            if let Err(e) = self.sim.add_robot(id, spawn) {
                warn!(robot = id, "refusing to admit robot: {e}");
                self.hellos.remove(&id);
                continue;
            }
            self.region_op(RegionOp::Admit { id, spawn });
            let congestion = match self.scenario.clock {
                ClockMode::Lockstep => CongestionControl::Block,
                ClockMode::Realtime => CongestionControl::Drop,
            };
            match self
                .session
                .declare_publisher(self.keys.robot_frame(id))
                .congestion_control(congestion)
                .priority(Priority::RealTime)
                .await
            {
                Ok(p) => {
                    info!(robot = id, x = spawn[0], y = spawn[1], "robot joined");
                    self.frame_pubs.insert(id, p);
                }
                Err(e) => {
                    warn!(robot = id, "cannot publish frames: {e}");
                    self.sim.remove_robot(id);
                    self.region_op(RegionOp::Remove { id });
                }
            }
        }
    }

    /// Whether robot `id` may get a body now. In lockstep with the CCL, joins are part of
    /// the replayable run: the scenario's own ids, and those a CCL round admitted.
    fn may_join(&self, id: u32) -> bool {
        self.open_admission
            || self.ccl.is_none()
            || id < self.expect.max(self.scenario.robots.count)
            || self.deployed.contains(&id)
    }

    /// Wait until `expect` robots are admitted (and the CCL is up, with `--ccl`), for as
    /// long as they keep coming ([`JoinWait`]). How many have joined is kept in
    /// `dir`/[`JOIN_FILE`] meanwhile, for a launcher pacing its starts. Returns why the
    /// wait ended short, naming the missing ids.
    pub(crate) async fn join(&mut self, dir: Option<&Path>) -> Option<String> {
        let began = tokio::time::Instant::now();
        let mut wait = JoinWait::of(&self.scenario);
        info!(
            expect = self.expect,
            ccl = self.ccl.is_some(),
            stall_s = self.scenario.join_timeout_s,
            cap_s = self.scenario.join_cap_s(),
            "waiting for robots"
        );
        let mut progress = dir.map(|d| JoinProgress::new(d, self.expect));
        let ccl_missing = |w: &Self| w.ccl.as_ref().is_some_and(|l| !l.alive);
        let mut gave_up = None;
        loop {
            let n = self.sim.robot_ids().len();
            if n as u32 >= self.expect && !ccl_missing(self) {
                break;
            }
            // The CCL coming up is progress as a robot's join is.
            wait.note(n + usize::from(!ccl_missing(self)), began.elapsed());
            gave_up = wait.gave_up(began.elapsed());
            if gave_up.is_some() || self.shutdown.is_triggered() {
                break;
            }
            if let Some(p) = &mut progress {
                p.update(n, false);
            }
            // Woken at least every JoinProgress::PERIOD to write what changed.
            let until =
                (began + wait.deadline()).min(tokio::time::Instant::now() + JoinProgress::PERIOD);
            match self.next_event(until).await {
                Some(e) => {
                    self.on_membership(e);
                }
                // Woken to write the progress or to give up: the top of the loop says.
                None if tokio::time::Instant::now() >= until => {}
                // Shut down, or a subscriber closed (the session is going away).
                None => break,
            }
            self.admit().await;
        }
        let n = self.sim.robot_ids().len();
        if let Some(p) = &mut progress {
            p.update(n, true);
        }
        let mut short = None;
        if (n as u32) < self.expect && !self.shutdown.is_triggered() {
            let why = format!("{}: {}", self.missing(), wait.why(gave_up));
            warn!(joined = n, expect = self.expect, "join timeout: {why}");
            self.irreproducible(format!("{n} of {} robots joined", self.expect));
            short = Some(why);
        }
        if ccl_missing(self) && !self.shutdown.is_triggered() {
            self.irreproducible("the CCL was not there at the first tick".into());
        }
        short
    }

    /// Which of the expected robots have no body: `672 of 1000 robots joined; missing
    /// ids 672-689, 701, 713-999 (328 in all)`.
    pub(crate) fn missing(&self) -> String {
        let have: BTreeSet<u32> = self.sim.robot_ids().into_iter().collect();
        let missing: Vec<u32> = (0..self.expect).filter(|id| !have.contains(id)).collect();
        let mut why = format!(
            "{} of {} robots joined; missing ids {} ({} in all)",
            have.len(),
            self.expect,
            id_ranges(&missing, MAX_RANGES),
            missing.len()
        );
        // Robots that joined and went away (their sessions lost, e.g. on an overloaded
        // host) count as missing too; saying so tells a stall from a loss.
        let left: Vec<u32> = missing
            .iter()
            .copied()
            .filter(|id| self.departed.contains(id))
            .collect();
        if !left.is_empty() {
            why.push_str(&format!(
                "; of these, {} joined and left again: {}",
                left.len(),
                id_ranges(&left, MAX_RANGES)
            ));
        }
        why
    }
}

/// Ranges of missing ids a message lists at most (the count says how many in all).
pub(crate) const MAX_RANGES: usize = 20;

/// The run directory's file saying how many robots have joined while the world waits for
/// them: `{"joined": n, "expect": m}`, replaced whole (written aside to `join.json.part`,
/// then renamed) so a reader never sees half of it. swarm-launch paces its robot starts
/// by it.
pub const JOIN_FILE: &str = "join.json";

/// Writes [`JOIN_FILE`] when the count changed, at most every [`JoinProgress::PERIOD`].
struct JoinProgress {
    path: PathBuf,
    expect: u32,
    written: Option<usize>,
    last: Option<Instant>,
    /// A failure to write it was logged (once: it is retried every period).
    warned: bool,
}

impl JoinProgress {
    const PERIOD: Duration = Duration::from_millis(100);

    fn new(dir: &Path, expect: u32) -> Self {
        JoinProgress {
            path: dir.join(JOIN_FILE),
            expect,
            written: None,
            last: None,
            warned: false,
        }
    }

    fn update(&mut self, joined: usize, last: bool) {
        let due = self.last.is_none_or(|t| t.elapsed() >= Self::PERIOD);
        if self.written == Some(joined) || !(due || last) {
            return;
        }
        let text = serde_json::json!({ "joined": joined, "expect": self.expect }).to_string();
        // Through `join.json.part`, created O_EXCL and never through a link.
        match fluidswarm_procs::private::replace(&self.path, text) {
            Ok(()) => {
                self.written = Some(joined);
                self.last = Some(Instant::now());
            }
            // Only pacing reads it: the run goes on without (the error names the file).
            Err(e) if !self.warned => {
                warn!("{e}");
                self.warned = true;
            }
            Err(_) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_link_planted_at_the_part_file_is_not_written_through() {
        let base = std::env::temp_dir().join(format!("join-part-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        let run = base.join("run");
        fluidswarm_procs::private::dir(&run).expect("run dir");
        let target = base.join("operator-secret");
        std::fs::write(&target, "secret\n").expect("target");
        let part = run.join("join.json.part");
        std::os::unix::fs::symlink(&target, &part).expect("symlink");
        let mut p = JoinProgress::new(&run, 4);
        p.update(1, true);
        assert_eq!(
            std::fs::read_to_string(&target).expect("target"),
            "secret\n"
        );
        assert!(
            !run.join(JOIN_FILE).exists(),
            "nothing written through the link"
        );

        // Control: without the link the count is written whole, 0600, and no .part stays.
        std::fs::remove_file(&part).expect("rm");
        p.update(2, true);
        let text = std::fs::read_to_string(run.join(JOIN_FILE)).expect("join.json");
        assert_eq!(text, r#"{"expect":4,"joined":2}"#);
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(run.join(JOIN_FILE))
            .expect("stat")
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
        assert!(!part.exists());
        std::fs::remove_dir_all(&base).expect("cleanup");
    }
}
