//! The robot-node process around a [`Brain`]: everything that touches the bus or the clock.

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use anyhow::{anyhow, bail, Context};
use fluidswarm_bus::{decode_payload, RejectLog, Role, Shutdown};
use fluidswarm_protocol::{
    encode, Applied, Hello, Keys, ParamSet, ParamStamp, RunEnd, Seal, SensorFrame, Stop,
};
use tokio::time::Instant;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use crate::presence::{Heard, HelloPace, Presence, Quiet};
use crate::reach::{self, Reach, Step};
use crate::{initial_setup, Brain, NodeArgs};

/// How soon Hello is repeated while no frame arrives; each repeat doubles the wait, up
/// to [`HELLO_PERIOD_MAX`] ([`HelloPace`]).
pub const HELLO_PERIOD: Duration = Duration::from_millis(250);
/// The longest wait between two Hellos.
pub const HELLO_PERIOD_MAX: Duration = Duration::from_secs(2);
/// The pace of Hello while announcing.
const HELLO_PACE: HelloPace = HelloPace {
    first: HELLO_PERIOD,
    max: HELLO_PERIOD_MAX,
};
/// How long to wait for an existing liveliness token with our id before declaring ours.
pub const ALIVE_CHECK_TIMEOUT: Duration = Duration::from_millis(300);
/// How long to wait for the CCL's current parameter set at start, or for the set a
/// frame names that has not arrived.
pub const PARAMS_QUERY_TIMEOUT: Duration = Duration::from_millis(500);
/// How often the applied set is repeated on `robot/<id>/applied` while it does not
/// change (the operator counts a robot silent after 2 s).
pub const APPLIED_PERIOD: Duration = Duration::from_secs(1);
/// Valid frames queued while we are busy; a full queue drops (and counts) the newest.
const FRAME_QUEUE: usize = 8;

fn zerr(e: zenoh::Error) -> anyhow::Error {
    anyhow!("{e}")
}

/// Run one robot until `world/end`, shutdown, or a fatal bus error.
///
/// Fails before joining if another node with this id is alive on the run. A session
/// whose hub stops reading it ([`crate::reach`]) is closed and a new one opened, with
/// the brain, the last position and the set in force carried over.
pub async fn run(args: NodeArgs, shutdown: Shutdown) -> anyhow::Result<()> {
    let keys =
        Keys::new(&args.bus.run).map_err(|e| anyhow!("invalid --run `{}`: {e}", args.bus.run))?;
    let setup = initial_setup(&args)?;
    let brain = Brain::new(args.id, setup.params, setup.guidance)
        .context("the initial parameters or guidance are invalid")?
        .with_body(setup.body);
    check_credentials(&args)?;
    let probe = reach::probe_timeout(interests_timeout(&args.session_config()?));
    let mut carry = Carry {
        brain,
        position: setup.spawn,
        seal: [0; 16],
    };
    let mut session_no = 0u64;
    loop {
        session_no = session_no.saturating_add(1);
        let session = args.open_session().await?;
        let first = session_no == 1;
        let ready = args.ready_file.as_deref().filter(|_| first);
        let result = serve(
            &session,
            &keys,
            carry,
            first,
            probe,
            ready,
            shutdown.clone(),
        )
        .await;
        // Close explicitly so our liveliness token disappears now, not at a transport timeout.
        if let Err(e) = session.close().await {
            tracing::debug!("closing the zenoh session: {e}");
        }
        match result? {
            Served::Left => return Ok(()),
            Served::Unheard(c) => {
                tracing::warn!(
                    session = session_no + 1,
                    "opening a new session: the hub does not read this one"
                );
                carry = *c;
            }
        }
    }
}

/// zenoh's `routing/interests/timeout` of `config` (zenoh's default 10 s).
pub(crate) fn interests_timeout(config: &zenoh::Config) -> Duration {
    config
        .get_json("routing/interests/timeout")
        .ok()
        .and_then(|j| j.parse::<u64>().ok())
        .map_or(Duration::from_secs(10), Duration::from_millis)
}

/// What one session hands to the next.
struct Carry {
    brain: Brain,
    /// Where the robot is, for the Hello.
    position: [f64; 2],
    /// The CCL's seal of the set the brain runs.
    seal: Seal,
}

/// How a session ended.
enum Served {
    /// The run ended, the robot was told to stop, or shutdown.
    Left,
    /// The hub stopped reading this session: open another.
    Unheard(Box<Carry>),
}

/// A configuration holding another role's credentials would open a session whose every
/// message the hub drops: say so at once instead of announcing into the void.
fn check_credentials(args: &NodeArgs) -> anyhow::Result<()> {
    let config = fluidswarm_bus::session_config(&args.bus, Role::Member)?;
    let user = config
        .get_json("transport/auth/usrpwd/user")
        .ok()
        .and_then(|j| Some(j.strip_prefix('"')?.strip_suffix('"')?.to_owned()));
    match user {
        Some(u) if fluidswarm_protocol::Role::from_user(&u) != Some(fluidswarm_protocol::Role::Robot(args.id)) => bail!(
            "the zenoh configuration holds the credentials of `{u}`, not of robot {id} (use robots/robot-{id}.json5 of the run's access directory)",
            id = args.id
        ),
        _ => Ok(()),
    }
}

/// `--ready-file`: an empty file, owner-only like the robot's log beside it.
fn write_ready(path: &std::path::Path) -> std::io::Result<()> {
    use std::os::unix::fs::OpenOptionsExt;
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(path)
        .map(drop)
}

/// Whether a node with `id` already holds its liveliness token on this run.
async fn already_alive(session: &Session, key: &str) -> anyhow::Result<bool> {
    let replies = session
        .liveliness()
        .get(key)
        .timeout(ALIVE_CHECK_TIMEOUT)
        .await
        .map_err(zerr)
        .context("querying liveliness")?;
    let mut alive = false;
    // The channel closes once every reply is in or the timeout passed.
    while let Ok(reply) = replies.recv_async().await {
        alive |= reply.result().is_ok();
    }
    Ok(alive)
}

/// What a frame needs, shared by the frame subscriber's callback and the node's loop.
///
/// A frame is answered on zenoh's receive thread, in the callback that decoded it: no
/// hand-over to another thread between the frame arriving and the answer leaving, which
/// in lockstep is most of a round's cost. Only a frame that names a parameter set the
/// robot has not got goes to the loop, which asks the CCL for it.
struct Core {
    brain: Brain,
    /// Frames name the set in force (lockstep with the CCL): a set that arrives is held
    /// until a frame names it, instead of being applied at once.
    follow_frames: bool,
    /// The newest set received and not applied yet.
    held: Option<ParamSet>,
    /// Whether accepted frames are coming (Hello and stall warnings).
    presence: Presence,
    /// Where the robot is: its spawn point until the first frame, then its last GPS fix.
    /// A Hello carries it, so a restarted world-sim puts the body back where it was.
    position: [f64; 2],
    rejects: Arc<RejectLog>,
    /// The set last reported on `robot/<id>/applied`, and when.
    reported: Option<(ParamStamp, Instant)>,
    /// The CCL's seal of the set the brain runs, reported with it (zero for the
    /// scenario's own set, which needs none).
    seal: Seal,
}

/// Where a frame's answer goes: the output to world-sim, and the applied set to the CCL.
struct Outputs {
    out: zenoh::pubsub::Publisher<'static>,
    applied: zenoh::pubsub::Publisher<'static>,
}

/// What to do with a frame that passed decode-and-validate.
enum Admit {
    /// Stale or duplicate: no sign of life, nothing to answer.
    Ignore,
    /// Answer it now.
    Ready,
    /// It names a set this robot has not got: ask for it first.
    Needs(ParamStamp),
}

impl Core {
    fn lock(core: &Mutex<Core>) -> MutexGuard<'_, Core> {
        // A panic while holding the lock leaves plain data behind; go on with it.
        core.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn admit(&mut self, frame: &SensorFrame, now: Instant) -> Admit {
        // A stale frame is no sign of life (see `presence`), names no set to bring in
        // and moves nothing.
        if !self.brain.accepts(frame) {
            tracing::debug!(tick = frame.tick, "stale or duplicate frame ignored");
            return Admit::Ignore;
        }
        match self.presence.heard(now) {
            Heard::First if !self.brain.body_matches(frame) => tracing::warn!(
                tick = frame.tick,
                "first sensor frame: running, but the world's body is {} and this robot's \
                 scenario says {}: a unicycle given no wheel command stops",
                if frame.drive.is_some() {
                    "a unicycle"
                } else {
                    "a point"
                },
                if frame.drive.is_some() {
                    "a point"
                } else {
                    "a unicycle"
                },
            ),
            Heard::First => tracing::info!(tick = frame.tick, "first sensor frame: running"),
            Heard::Resumed => tracing::info!(tick = frame.tick, "sensor frames resumed"),
            Heard::Running => {}
        }
        self.position = frame.position;
        self.follow_frames = frame.params.is_some();
        match self.brain.needs(frame) {
            Some(want) if !self.apply_held(want) => Admit::Needs(want),
            _ => Admit::Ready,
        }
    }

    /// Apply the held set if it is `want`; sets older than `want` are dropped.
    fn apply_held(&mut self, want: ParamStamp) -> bool {
        if let Some(h) = self.held.take_if(|h| h.stamp() <= want) {
            if h.stamp() == want {
                self.apply(&h, "held");
                return true;
            }
        }
        false
    }

    /// The answer to an admitted frame, published; the applied set too when it changed
    /// or [`APPLIED_PERIOD`] passed.
    fn answer(&mut self, frame: &SensorFrame, to: &Outputs) {
        let Some(o) = self.brain.on_frame(frame) else {
            return tracing::debug!(tick = frame.tick, "stale or duplicate frame ignored");
        };
        if let Err(e) = to.out.put(encode(&o)).wait() {
            self.rejects.reject("out", "publish", &e);
        }
        let (stamp, now) = (self.brain.params(), Instant::now());
        let due = self
            .reported
            .is_none_or(|(s, at)| s != stamp || now.duration_since(at) >= APPLIED_PERIOD);
        if due {
            self.reported = Some((stamp, now));
            let msg = Applied::new(self.brain.id(), stamp, self.seal);
            if let Err(e) = to.applied.put(encode(&msg)).wait() {
                self.rejects.reject("applied", "publish", &e);
            }
        }
    }

    /// A newer set than the held one is kept (lockstep with the CCL).
    fn hold(&mut self, set: ParamSet) {
        if self.held.as_ref().is_none_or(|h| set.stamp() > h.stamp()) {
            self.held = Some(set);
        }
    }

    fn on_params(&mut self, sample: &Sample, via: &str) {
        let set = match decode_payload::<ParamSet>(sample.payload()) {
            Ok(s) => s,
            Err(e) => return self.rejects.reject("params", e.kind(), &e),
        };
        if set.stamp() <= self.brain.params() {
            return tracing::debug!(
                stamp = %set.stamp(),
                running = %self.brain.params(),
                "parameter set not newer: ignored"
            );
        }
        if self.follow_frames {
            // Applied when a frame names it, at the same tick in every robot.
            self.hold(set);
        } else {
            self.apply(&set, via);
        }
    }

    fn apply(&mut self, set: &ParamSet, via: &str) {
        let before = self.brain.params();
        let result = self.brain.apply_params(set);
        if self.brain.params() == set.stamp() {
            self.seal = set.seal;
        }
        match result {
            Ok(true) => tracing::info!(
                from = %before,
                to = %set.stamp(),
                "applied parameter set ({via})"
            ),
            Ok(false) => {}
            Err(e) => {
                let why = format!("parameter set {} refused: {e}", set.stamp());
                self.rejects.reject("params", "refused", &why);
            }
        }
    }

    /// Periodic housekeeping: returns whether Hello should go out now.
    fn on_timer(&mut self, now: Instant) -> bool {
        match self.presence.on_timer(now) {
            Quiet::Nothing => {}
            Quiet::Stalled(quiet) => {
                tracing::warn!("no sensor frames for {quiet:.1?}: holding still");
            }
            Quiet::Reannounce(quiet) => {
                tracing::info!("no sensor frames for {quiet:.1?}: announcing again");
                self.brain.reset_ticks();
            }
        }
        self.presence.announcing()
    }
}

/// Answer a frame that names a set this robot has not got: the CCL's current set is
/// asked for on `ccl/params` (without holding the core, so other messages go on), then
/// the frame is answered. Without the set the robot runs on with what it has.
async fn bring_in(
    session: &Session,
    keys: &Keys,
    core: &Mutex<Core>,
    out: &Outputs,
    frame: SensorFrame,
    want: ParamStamp,
) {
    // Frames queued behind one that brought the set in need no query of their own.
    let running = {
        let mut c = Core::lock(core);
        c.brain.needs(&frame).is_none() || c.apply_held(want)
    };
    let found = running || ask_for(session, keys, core, want).await;
    let mut c = Core::lock(core);
    if !found && !c.apply_held(want) {
        tracing::warn!(%want, running = %c.brain.params(), "the frame's parameter set did not come: running on");
    }
    c.answer(&frame, out);
}

/// Ask the CCL for set `want`; newer sets that come are held. Whether it was applied.
async fn ask_for(session: &Session, keys: &Keys, core: &Mutex<Core>, want: ParamStamp) -> bool {
    let replies = match session
        .get(keys.ccl_params())
        .timeout(PARAMS_QUERY_TIMEOUT)
        .await
    {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!(%want, "asking for the parameter set: {e}");
            return false;
        }
    };
    while let Ok(reply) = replies.recv_async().await {
        let Ok(sample) = reply.result() else { continue };
        let mut c = Core::lock(core);
        match decode_payload::<ParamSet>(sample.payload()) {
            Ok(set) if set.stamp() == want => {
                c.apply(&set, "asked");
                return true;
            }
            Ok(set) if set.stamp() > want => c.hold(set),
            Ok(_) => {}
            Err(e) => c.rejects.reject("params", e.kind(), &e),
        }
    }
    false
}

/// Ask, in a task of its own, whether the hub answers a liveliness query for `key`
/// within `timeout` ([`crate::reach`]); the task's result is [`took_answer`]'s input.
pub(crate) fn ask_hub(
    session: &Session,
    key: &str,
    timeout: Duration,
) -> tokio::task::JoinHandle<bool> {
    let (session, key) = (session.clone(), key.to_owned());
    tokio::spawn(async move { hub_answers(&session, &key, timeout).await })
}

/// The question's answer, logged, into `reach`: `doing` says what the robot was doing
/// without proof of the link ("announcing", "inputs missing").
pub(crate) fn took_answer(
    reach: &mut Reach,
    answer: Result<bool, tokio::task::JoinError>,
    doing: &str,
    timeout: Duration,
) -> Step {
    let answered = answer.unwrap_or(false);
    if answered {
        tracing::debug!("the hub answered: it hears this robot");
    } else {
        tracing::warn!(
            "{doing}, and the hub did not answer whether it hears this robot within {timeout:?}"
        );
    }
    reach.answered(Instant::now(), answered)
}

/// Whether the hub answers a liveliness query for `key` within `timeout` ([`crate::reach`]).
async fn hub_answers(session: &Session, key: &str, timeout: Duration) -> bool {
    let replies = match session.liveliness().get(key).timeout(timeout).await {
        Ok(r) => r,
        Err(e) => {
            tracing::debug!("asking whether the hub hears us: {e}");
            return false;
        }
    };
    // A timeout comes as an error reply; the hub's answer closes the channel.
    while let Ok(reply) = replies.recv_async().await {
        if reply.result().is_err() {
            return false;
        }
    }
    true
}

/// The loop's next timer: the presence's next look, or the hub question's if sooner.
fn next_wake(hello_at: Instant, reach: &Reach) -> Instant {
    reach.next_check().map_or(hello_at, |at| at.min(hello_at))
}

/// One session of the robot: join, answer frames, until the run ends, the robot leaves,
/// or the hub stops reading it. `first`: the process's first session; a later one skips
/// the check for another node with this id, since the token it would find may be this
/// robot's own, left by the session the hub stopped reading.
async fn serve(
    session: &Session,
    keys: &Keys,
    carry: Carry,
    first: bool,
    probe_timeout: Duration,
    ready_file: Option<&std::path::Path>,
    shutdown: Shutdown,
) -> anyhow::Result<Served> {
    let Carry {
        mut brain,
        position: spawn,
        seal,
    } = carry;
    brain.reset_ticks();
    let id = brain.id();
    let run = keys.run();
    let alive_key = keys.robot_alive(id);
    if first && already_alive(session, &alive_key).await? {
        bail!("robot id {id} is already alive on run {run}");
    }
    let _token = session
        .liveliness()
        .declare_token(&alive_key)
        .await
        .map_err(zerr)
        .with_context(|| format!("declaring liveliness token {alive_key}"))?;

    // Block, not drop: the world waits for every robot's output each tick. The applied
    // set is news for the operator only: dropped rather than waited for.
    let out = Arc::new(Outputs {
        out: session
            .declare_publisher(keys.robot_out(id))
            .congestion_control(CongestionControl::Block)
            .priority(Priority::RealTime)
            .await
            .map_err(zerr)
            .context("declaring the output publisher")?,
        applied: session
            .declare_publisher(keys.robot_applied(id))
            .congestion_control(CongestionControl::Drop)
            .priority(Priority::DataLow)
            .await
            .map_err(zerr)
            .context("declaring the applied-set publisher")?,
    });
    let hello_pub = session
        .declare_publisher(keys.robot_hello(id))
        .await
        .map_err(zerr)
        .context("declaring the hello publisher")?;
    let rejects = Arc::new(RejectLog::new());
    let core = Arc::new(Mutex::new(Core {
        brain,
        follow_frames: false,
        held: None,
        presence: Presence::default(),
        position: spawn,
        rejects: rejects.clone(),
        reported: None,
        seal,
    }));

    // Subscribe before asking for the current parameters, so a set published in between
    // is not missed.
    // Frames are decoded and checked as they arrive and answered in the callback; only
    // those that need a set asked for are queued for the loop, so a flood of garbage on
    // our key can never push a real frame out of the queue (in lockstep a lost frame
    // stalls the whole world for its timeout).
    let (slow_tx, mut slow) = tokio::sync::mpsc::channel::<(SensorFrame, ParamStamp)>(FRAME_QUEUE);
    let (edge_core, edge_out) = (core.clone(), out.clone());
    let _frames_sub = session
        .declare_subscriber(keys.robot_frame(id))
        .callback(move |sample| {
            let f = match decode_payload::<SensorFrame>(sample.payload()) {
                Ok(f) if f.id == id => f,
                Ok(f) => {
                    let why = format!("frame for robot {} on robot {id}'s key", f.id);
                    return Core::lock(&edge_core)
                        .rejects
                        .reject("frame", "wrong_id", &why);
                }
                Err(e) => return Core::lock(&edge_core).rejects.reject("frame", e.kind(), &e),
            };
            let mut c = Core::lock(&edge_core);
            match c.admit(&f, Instant::now()) {
                Admit::Ignore => {}
                Admit::Ready => c.answer(&f, &edge_out),
                Admit::Needs(want) => {
                    if slow_tx.try_send((f, want)).is_err() {
                        // Only a node that cannot keep up fills it; the world notices.
                        c.rejects.reject("frame", "queue_full", &"frame queue full");
                    }
                }
            }
        })
        .await
        .map_err(zerr)
        .context("subscribing to frames")?;
    let params = session
        .declare_subscriber(keys.ccl_params())
        .await
        .map_err(zerr)
        .context("subscribing to parameter sets")?;
    let stop_sub = session
        .declare_subscriber(keys.robot_stop(id))
        .await
        .map_err(zerr)
        .context("subscribing to stop")?;
    let end = session
        .declare_subscriber(keys.world_end())
        .await
        .map_err(zerr)
        .context("subscribing to the run end")?;

    // The CCL's current set, if a CCL is up; no answer keeps the scenario's parameters.
    match session
        .get(keys.ccl_params())
        .timeout(PARAMS_QUERY_TIMEOUT)
        .await
    {
        Ok(replies) => {
            while let Ok(reply) = replies.recv_async().await {
                if let Ok(sample) = reply.result() {
                    Core::lock(&core).on_params(sample, "query");
                }
            }
        }
        Err(e) => tracing::warn!("querying the current parameter set: {e}"),
    }
    tracing::info!(
        id,
        run,
        param_version = Core::lock(&core).brain.param_version(),
        "robot joined; waiting for sensor frames"
    );
    if let Some(path) = ready_file {
        if let Err(e) = write_ready(path) {
            tracing::warn!("writing the ready file {}: {e}", path.display());
        }
    }

    // Hello at once, then whenever the presence asks to look again.
    let mut hello_at = Instant::now();
    let mut reach = Reach::default();
    let mut probe: Option<tokio::task::JoinHandle<bool>> = None;
    let stop = shutdown.recv();
    tokio::pin!(stop);
    loop {
        tokio::select! {
            _ = &mut stop => {
                tracing::info!("shutdown requested: leaving");
                break;
            }
            f = slow.recv() => match f {
                Some((f, want)) => bring_in(session, keys, &core, &out, f, want).await,
                None => bail!("frame subscription closed"),
            },
            s = params.recv_async() => match s {
                Ok(s) => Core::lock(&core).on_params(&s, "published"),
                Err(e) => bail!("parameter subscription closed: {e}"),
            },
            s = stop_sub.recv_async() => match s {
                Ok(s) => match decode_payload::<Stop>(s.payload()) {
                    Ok(stop) if stop.id == id => {
                        tracing::info!(reason = %stop.reason, "told to stop: leaving");
                        break;
                    }
                    Ok(stop) => {
                        let why = format!("stop for robot {} on robot {id}'s key", stop.id);
                        rejects.reject("stop", "wrong_id", &why);
                    }
                    Err(e) => rejects.reject("stop", e.kind(), &e),
                },
                Err(e) => bail!("stop subscription closed: {e}"),
            },
            s = end.recv_async() => match s {
                Ok(s) => match decode_payload::<RunEnd>(s.payload()) {
                    Ok(end) => {
                        tracing::info!(reason = %end.reason, "run ended: leaving");
                        break;
                    }
                    Err(e) => rejects.reject("end", e.kind(), &e),
                },
                Err(e) => bail!("run-end subscription closed: {e}"),
            },
            answered = async { probe.as_mut().expect("guarded by the branch").await },
                if probe.is_some() =>
            {
                probe = None;
                if took_answer(&mut reach, answered, "announcing", probe_timeout) == Step::Reopen {
                    let c = Core::lock(&core);
                    return Ok(Served::Unheard(Box::new(Carry {
                        brain: c.brain.clone(),
                        position: c.position,
                        seal: c.seal,
                    })));
                }
            }
            _ = tokio::time::sleep_until(next_wake(hello_at, &reach)) => {
                let now = Instant::now();
                // A wake for the question alone sends no Hello.
                // One look at the core a wake; `on_timer` returns whether we announce.
                let (announce, announcing, position) = {
                    let mut c = Core::lock(&core);
                    if now >= hello_at {
                        let announce = c.on_timer(now);
                        if announce {
                            c.presence.said_hello();
                        }
                        hello_at = c.presence.next_check(now, HELLO_PACE);
                        (announce, announce, c.position)
                    } else {
                        (false, c.presence.announcing(), c.position)
                    }
                };
                if reach.on_timer(now, announcing) == Step::Ask {
                    probe = Some(ask_hub(session, &alive_key, probe_timeout));
                }
                if announce {
                    let hello = Hello::new(id, position, std::process::id());
                    if let Err(e) = hello_pub.put(encode(&hello)).await {
                        rejects.reject("hello", "publish", &e);
                    }
                }
            }
        }
    }
    if let Some(p) = probe {
        p.abort();
    }
    if rejects.total() > 0 {
        tracing::info!(rejected = ?rejects.snapshot(), "rejected messages");
    }
    Ok(Served::Left)
}
