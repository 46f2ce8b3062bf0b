//! The robot-node process around a [`Brain`]: everything that touches the bus or the clock.

use std::sync::Arc;
use std::time::Duration;

use anyhow::{anyhow, bail, Context};
use fluidswarm_bus::{decode_payload, open_session, RejectLog, Role, Shutdown};
use fluidswarm_protocol::{encode, Hello, Keys, ParamSet, ParamStamp, RunEnd, SensorFrame, Stop};
use tokio::time::{Instant, MissedTickBehavior};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Sample;
use zenoh::Session;

use crate::presence::{Heard, Presence, Quiet};
use crate::{initial_setup, Brain, NodeArgs};

/// How often Hello is repeated while no frame arrives.
pub const HELLO_PERIOD: Duration = Duration::from_millis(250);
/// How long to wait for an existing liveliness token with our id before declaring ours.
pub const ALIVE_CHECK_TIMEOUT: Duration = Duration::from_millis(300);
/// How long to wait for the CCL's current parameter set at start, or for the set a
/// frame names that has not arrived.
pub const PARAMS_QUERY_TIMEOUT: Duration = Duration::from_millis(500);
/// Valid frames queued while we are busy; a full queue drops (and counts) the newest.
const FRAME_QUEUE: usize = 8;

fn zerr(e: zenoh::Error) -> anyhow::Error {
    anyhow!("{e}")
}

/// Run one robot until `world/end`, shutdown, or a fatal bus error.
///
/// Fails before joining if another node with this id is alive on the run.
pub async fn run(args: NodeArgs, shutdown: Shutdown) -> anyhow::Result<()> {
    let keys =
        Keys::new(&args.bus.run).map_err(|e| anyhow!("invalid --run `{}`: {e}", args.bus.run))?;
    let setup = initial_setup(&args)?;
    let brain = Brain::new(args.id, setup.params, setup.guidance)
        .context("the initial parameters or guidance are invalid")?;
    check_credentials(&args)?;
    let session = open_session(&args.bus, Role::Member).await?;
    let result = serve(&session, &keys, brain, setup.spawn, shutdown).await;
    // Close explicitly so our liveliness token disappears now, not at a transport timeout.
    if let Err(e) = session.close().await {
        tracing::debug!("closing the zenoh session: {e}");
    }
    result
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

/// State of the node between frames.
struct Node<'a> {
    session: &'a Session,
    keys: &'a Keys,
    brain: Brain,
    /// Frames name the set in force (lockstep with the CCL): a set that arrives is held
    /// until a frame names it, instead of being applied at once.
    follow_frames: bool,
    /// The newest set received and not applied yet.
    held: Option<ParamSet>,
    rejects: Arc<RejectLog>,
    out: zenoh::pubsub::Publisher<'a>,
    /// Whether accepted frames are coming (Hello and stall warnings).
    presence: Presence,
    /// Where the robot is: its spawn point until the first frame, then its last GPS fix.
    /// A Hello carries it, so a restarted world-sim puts the body back where it was.
    position: [f64; 2],
}

impl Node<'_> {
    /// A frame that already passed decode-and-validate and names this robot.
    async fn on_frame(&mut self, frame: SensorFrame) {
        // A stale frame is no sign of life (see `presence`), names no set to bring in
        // and moves nothing.
        if !self.brain.accepts(&frame) {
            return tracing::debug!(tick = frame.tick, "stale or duplicate frame ignored");
        }
        match self.presence.heard(Instant::now()) {
            Heard::First => tracing::info!(tick = frame.tick, "first sensor frame: running"),
            Heard::Resumed => tracing::info!(tick = frame.tick, "sensor frames resumed"),
            Heard::Running => {}
        }
        self.position = frame.position;
        self.follow_frames = frame.params.is_some();
        if let Some(want) = self.brain.needs(&frame) {
            self.bring_in(want).await;
        }
        let Some(out) = self.brain.on_frame(&frame) else {
            tracing::debug!(tick = frame.tick, "stale or duplicate frame ignored");
            return;
        };
        if let Err(e) = self.out.put(encode(&out)).await {
            self.rejects.reject("out", "publish", &e);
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
            if self.held.as_ref().is_none_or(|h| set.stamp() > h.stamp()) {
                self.held = Some(set);
            }
        } else {
            self.apply(&set, via);
        }
    }

    fn apply(&mut self, set: &ParamSet, via: &str) {
        let before = self.brain.params();
        match self.brain.apply_params(set) {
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

    /// Apply the set `want` a frame names: the held one, or else the CCL's current set
    /// asked for on `ccl/params`. Without it the robot runs on with what it has.
    async fn bring_in(&mut self, want: ParamStamp) {
        if let Some(h) = self.held.take_if(|h| h.stamp() <= want) {
            if h.stamp() == want {
                return self.apply(&h, "held");
            }
        }
        let replies = match self
            .session
            .get(self.keys.ccl_params())
            .timeout(PARAMS_QUERY_TIMEOUT)
            .await
        {
            Ok(r) => r,
            Err(e) => return tracing::warn!(%want, "asking for the parameter set: {e}"),
        };
        while let Ok(reply) = replies.recv_async().await {
            let Ok(sample) = reply.result() else { continue };
            match decode_payload::<ParamSet>(sample.payload()) {
                Ok(set) if set.stamp() == want => return self.apply(&set, "asked"),
                Ok(set) if set.stamp() > want => {
                    if self.held.as_ref().is_none_or(|h| set.stamp() > h.stamp()) {
                        self.held = Some(set);
                    }
                }
                Ok(_) => {}
                Err(e) => self.rejects.reject("params", e.kind(), &e),
            }
        }
        tracing::warn!(%want, running = %self.brain.params(), "the frame's parameter set did not come: running on");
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

async fn serve(
    session: &Session,
    keys: &Keys,
    brain: Brain,
    spawn: [f64; 2],
    shutdown: Shutdown,
) -> anyhow::Result<()> {
    let id = brain.id();
    let run = keys.run();
    let alive_key = keys.robot_alive(id);
    if already_alive(session, &alive_key).await? {
        bail!("robot id {id} is already alive on run {run}");
    }
    let _token = session
        .liveliness()
        .declare_token(&alive_key)
        .await
        .map_err(zerr)
        .with_context(|| format!("declaring liveliness token {alive_key}"))?;

    // Subscribe before asking for the current parameters, so a set published in between
    // is not missed.
    // Frames are decoded and checked as they arrive, and only valid ones of this robot
    // are queued: a flood of garbage on our key can then never push a real frame out of
    // the queue (in lockstep a lost frame stalls the whole world for its timeout).
    let rejects = Arc::new(RejectLog::new());
    let (frame_tx, mut frames) = tokio::sync::mpsc::channel::<SensorFrame>(FRAME_QUEUE);
    let edge_rejects = rejects.clone();
    let _frames_sub = session
        .declare_subscriber(keys.robot_frame(id))
        .callback(move |sample| {
            match decode_payload::<SensorFrame>(sample.payload()) {
                Ok(f) if f.id == id => {
                    if frame_tx.try_send(f).is_err() {
                        // Only a node that cannot keep up fills it; the world notices.
                        edge_rejects.reject("frame", "queue_full", &"frame queue full");
                    }
                }
                Ok(f) => {
                    let why = format!("frame for robot {} on robot {id}'s key", f.id);
                    edge_rejects.reject("frame", "wrong_id", &why);
                }
                Err(e) => edge_rejects.reject("frame", e.kind(), &e),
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
    // Block, not drop: the world waits for every robot's output each tick.
    let out = session
        .declare_publisher(keys.robot_out(id))
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .await
        .map_err(zerr)
        .context("declaring the output publisher")?;
    let hello_pub = session
        .declare_publisher(keys.robot_hello(id))
        .await
        .map_err(zerr)
        .context("declaring the hello publisher")?;

    let mut node = Node {
        session,
        keys,
        brain,
        follow_frames: false,
        held: None,
        rejects,
        out,
        presence: Presence::default(),
        position: spawn,
    };

    // The CCL's current set, if a CCL is up; no answer keeps the scenario's parameters.
    match session
        .get(keys.ccl_params())
        .timeout(PARAMS_QUERY_TIMEOUT)
        .await
    {
        Ok(replies) => {
            while let Ok(reply) = replies.recv_async().await {
                if let Ok(sample) = reply.result() {
                    node.on_params(sample, "query");
                }
            }
        }
        Err(e) => tracing::warn!("querying the current parameter set: {e}"),
    }
    tracing::info!(
        id,
        run,
        param_version = node.brain.param_version(),
        "robot joined; waiting for sensor frames"
    );

    let mut timer = tokio::time::interval(HELLO_PERIOD);
    timer.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let stop = shutdown.recv();
    tokio::pin!(stop);
    loop {
        tokio::select! {
            _ = &mut stop => {
                tracing::info!("shutdown requested: leaving");
                break;
            }
            f = frames.recv() => match f {
                Some(f) => node.on_frame(f).await,
                None => bail!("frame subscription closed"),
            },
            s = params.recv_async() => match s {
                Ok(s) => node.on_params(&s, "published"),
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
                        node.rejects.reject("stop", "wrong_id", &why);
                    }
                    Err(e) => node.rejects.reject("stop", e.kind(), &e),
                },
                Err(e) => bail!("stop subscription closed: {e}"),
            },
            s = end.recv_async() => match s {
                Ok(s) => match decode_payload::<RunEnd>(s.payload()) {
                    Ok(end) => {
                        tracing::info!(reason = %end.reason, "run ended: leaving");
                        break;
                    }
                    Err(e) => node.rejects.reject("end", e.kind(), &e),
                },
                Err(e) => bail!("run-end subscription closed: {e}"),
            },
            now = timer.tick() => {
                if node.on_timer(now) {
                    let hello = Hello::new(id, node.position, std::process::id());
                    if let Err(e) = hello_pub.put(encode(&hello)).await {
                        node.rejects.reject("hello", "publish", &e);
                    }
                }
            }
        }
    }
    if node.rejects.total() > 0 {
        tracing::info!(rejected = ?node.rejects.snapshot(), "rejected messages");
    }
    Ok(())
}
