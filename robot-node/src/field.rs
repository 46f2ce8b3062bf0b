//! Field mode (`robot-node --ros2`): the same [`Brain`] driving a ROS 2 robot that runs
//! rmw_zenoh, on the same zenoh bus. Everything here touches the bus or the clock; the
//! rules of what a tick sees are in `field_inputs`, the wire format in fluidswarm_ros2.
//!
//! Each control period (the scenario's dt) the latest odometry, scan and neighbour
//! broadcasts become a [`SensorFrame`], the brain answers, and its wheel command goes
//! out as a Twist on `<ns>/cmd_vel` with rmw_zenoh's attachment; the robot's own
//! [`FieldBroadcast`] goes to the other field robots. A zero Twist goes out at start,
//! whenever an input is missing or stale, and on every way out (stop, run end,
//! SIGINT/SIGTERM) before the session closes.
//!
//! The cmd_vel publisher takes its zenoh reliability and congestion control from its
//! QoS as rmw_zenoh does (`Qos::publisher`: reliable, dropped on congestion). The base's
//! samples may carry either of rmw_zenoh's attachment forms; one of neither is refused,
//! and a base on the older form is named once in the log with the versions that can
//! read our commands ([`OldPeers`]).

use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, Context};
use fluidswarm_bus::{decode_payload, RejectLog, Shutdown};
use fluidswarm_drive::Unicycle;
use fluidswarm_protocol::{
    encode, Authority, FieldBroadcast, Keys, ParamSet, RunEnd, Stop, Wheels,
};
use fluidswarm_ros2::keys::{Congestion, WireReliability};
use fluidswarm_ros2::{
    topic_info, Attachment, Entity, EntityKind, Header, LaserScan, NodeInfo, Odometry, OldPeers,
    Peer, PoseStamped, PublisherQos, Qos, Ros2Message, Time, TopicInfo, Twist, TwistStamped,
};
use tokio::time::MissedTickBehavior;
use zenoh::bytes::ZBytes;
use zenoh::qos::{CongestionControl, Reliability};
use zenoh::Session;

use crate::field_inputs::{FieldInputs, Known, NotReady, Odom};
use crate::node::{ask_hub, took_answer};
use crate::reach::{self, Reach, Step};
use crate::{Brain, NodeArgs};

/// How long the last zero Twist is given to leave before the session closes.
const FLUSH: Duration = Duration::from_millis(200);
/// Largest ROS payload read; a LaserScan of [`fluidswarm_ros2::MAX_SCAN_BEAMS`] fits.
const MAX_ROS_BYTES: usize = fluidswarm_ros2::MAX_PAYLOAD_BYTES;

fn zerr(e: zenoh::Error) -> anyhow::Error {
    anyhow!("{e}")
}

/// What field mode runs with, from the scenario (or the defaults without one).
struct FieldSetup {
    brain: Brain,
    dt: Duration,
    sensing_radius: f64,
    /// The base: its ṗ for rel_vel, its radius taken for every robot's in the mask.
    body: Unicycle,
    /// What the robot checks the others' broadcasts against.
    known: Known,
}

fn setup(args: &NodeArgs) -> anyhow::Result<FieldSetup> {
    let (params, guidance, body, robots, bounds) = match &args.scenario {
        Some(path) => {
            let s = fluidswarm_scenario::Scenario::load(path, &args.set)
                .with_context(|| format!("loading scenario {}", path.display()))?;
            let bounds = s.resolved_bounds().ok();
            (
                s.robot_params(args.id),
                s.guidance(),
                s.body_of(args.id),
                Some(s.robots.count),
                bounds,
            )
        }
        None => {
            tracing::warn!(
                "no --scenario: any robot id with credentials is taken as a neighbour, anywhere"
            );
            (
                fluidswarm_fdl::FluidParams::default(),
                fluidswarm_fdl::Guidance::None,
                None,
                None,
                None,
            )
        }
    };
    let known = Known {
        authority: Authority::new(params.clone()),
        robots,
        bounds,
    };
    // A ROS 2 base is differential drive whatever the scenario's robots were.
    let body = match body {
        Some(u) => {
            tracing::info!(?u, "body: the scenario's unicycle");
            u
        }
        None => {
            let u = Unicycle::default();
            tracing::info!(
                ?u,
                "body: the scenario says point; driving the default unicycle"
            );
            u
        }
    };
    let dt = Duration::try_from_secs_f64(params.dt)
        .ok()
        .filter(|d| !d.is_zero())
        .context("the scenario's dt is no control period")?;
    let brain = Brain::new(args.id, params, guidance)
        .context("the initial parameters or guidance are invalid")?
        .with_body(Some(body));
    // R_s beyond the body's rim: the brain works in configuration space.
    let sensing_radius = brain.obstacle_reach();
    Ok(FieldSetup {
        brain,
        dt,
        sensing_radius,
        body,
        known,
    })
}

/// A fully qualified topic name under `ns`: `/tb3_0` + `cmd_vel` → `/tb3_0/cmd_vel`.
pub fn qualified(ns: &str, topic: &str) -> String {
    let ns = ns.trim_end_matches('/');
    format!("{ns}/{topic}")
}

/// The namespace as ROS gives it: "/" for none, else with one leading '/'.
fn namespace(arg: Option<&str>) -> anyhow::Result<String> {
    fluidswarm_ros2::normalize_namespace(arg.unwrap_or_default())
        .map_err(|e| anyhow!("--namespace: {e}"))
}

/// The ROS graph entities this node declares: the node, the cmd_vel publisher, the
/// odometry (or pose) and scan subscriptions.
struct Graph {
    node: Entity,
    cmd_vel: Entity,
    odom: Entity,
    scan: Entity,
}

fn entity(node: &Entity, id: u64, kind: EntityKind, topic: TopicInfo) -> Entity {
    Entity {
        id,
        kind,
        topic: Some(topic),
        ..node.clone()
    }
}

fn topic<M: Ros2Message>(name: String, qos: Qos) -> anyhow::Result<TopicInfo> {
    topic_info::<M>(&name, qos).with_context(|| format!("no type hash for {}", M::TYPE_NAME))
}

fn graph(args: &NodeArgs, zid: &str) -> anyhow::Result<Graph> {
    let f = &args.field;
    let ns = namespace(f.namespace.as_deref())?;
    let node = Entity::node(
        zid,
        0,
        NodeInfo {
            domain: f.domain,
            enclave: "/".into(),
            namespace: ns.clone(),
            name: format!("fluidswarm_robot_{}", args.id),
        },
    );
    let cmd = qualified(&ns, "cmd_vel");
    let cmd_vel = if f.twist_stamped {
        topic::<TwistStamped>(cmd, Qos::keep_last(10))?
    } else {
        topic::<Twist>(cmd, Qos::keep_last(10))?
    };
    let odom = if f.pose_topic {
        topic::<PoseStamped>(qualified(&ns, "pose"), Qos::keep_last(10))?
    } else {
        topic::<Odometry>(qualified(&ns, "odom"), Qos::keep_last(10))?
    };
    // rclcpp's sensor-data profile, what scan subscribers use: best effort, depth 5.
    let sensor = Qos {
        reliability: fluidswarm_ros2::keys::Reliability::BestEffort,
        depth: 5,
        ..Qos::default()
    };
    let scan = topic::<LaserScan>(qualified(&ns, "scan"), sensor)?;
    Ok(Graph {
        cmd_vel: entity(&node, 1, EntityKind::Publisher, cmd_vel),
        odom: entity(&node, 2, EntityKind::Subscription, odom),
        scan: entity(&node, 3, EntityKind::Subscription, scan),
        node,
    })
}

fn topic_key(e: &Entity) -> String {
    e.topic
        .as_ref()
        .map(|t| t.key(e.node.domain))
        .unwrap_or_default()
}

fn unix_now() -> Duration {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
}

/// The cmd_vel publisher: the CDR payload and rmw_zenoh's attachment of each command.
struct CmdVel {
    publisher: zenoh::pubsub::Publisher<'static>,
    gid: [u8; 16],
    seq: i64,
    stamped: bool,
    /// Whether the last command sent was zero, to log the transitions only.
    last_zero: Option<bool>,
    rejects: std::sync::Arc<RejectLog>,
}

impl CmdVel {
    async fn send(&mut self, w: Wheels) {
        self.seq += 1;
        let now = unix_now();
        let twist = fluidswarm_ros2::twist(w.v, w.omega);
        let payload = if self.stamped {
            fluidswarm_ros2::encode(&TwistStamped {
                header: Header {
                    stamp: Time::from_unix(now),
                    frame_id: "base_link".into(),
                },
                twist,
            })
        } else {
            fluidswarm_ros2::encode(&twist)
        };
        let attachment = Attachment::at(self.seq, now, self.gid);
        let put = self
            .publisher
            .put(payload)
            .attachment(ZBytes::from(attachment.encode()));
        if let Err(e) = put.await {
            self.rejects.reject("cmd_vel", "publish", &e);
        }
        let zero = w.v == 0.0 && w.omega == 0.0;
        if self.last_zero != Some(zero) {
            tracing::debug!(
                v = w.v,
                omega = w.omega,
                "cmd_vel now {}",
                if zero { "zero" } else { "moving" }
            );
            self.last_zero = Some(zero);
        }
    }

    async fn stop(&mut self) {
        self.send(Wheels::default()).await;
    }
}

/// zenoh's options for a publisher of this QoS (`Qos::publisher`).
fn zenoh_options(q: PublisherQos) -> (Reliability, CongestionControl) {
    (
        match q.reliability {
            WireReliability::Reliable => Reliability::Reliable,
            WireReliability::BestEffort => Reliability::BestEffort,
        },
        match q.congestion {
            Congestion::Drop => CongestionControl::Drop,
            Congestion::Block => CongestionControl::Block,
        },
    )
}

/// The line to log, once, if a sample on `topic` carried an old peer's attachment; the
/// refusal if the attachment has neither of rmw_zenoh's forms. None: no attachment.
fn check_attachment(
    old: &mut OldPeers,
    attachment: Option<&[u8]>,
    topic: &str,
) -> Result<Option<String>, fluidswarm_ros2::Ros2Error> {
    let Some(bytes) = attachment else {
        return Ok(None);
    };
    let (a, format) = Attachment::decode_any(bytes)?;
    Ok(old.attachment(format, &Peer::of_gid(a.source_gid, topic)))
}

/// Decode-and-validate one ROS payload and its attachment (an old peer's is named once
/// in `old`); a refusal is counted, never adopted.
fn ros<M: Ros2Message>(
    sample: &zenoh::sample::Sample,
    kind: &str,
    rejects: &RejectLog,
    old: &mut OldPeers,
) -> Option<M> {
    let payload = sample.payload();
    if payload.len() > MAX_ROS_BYTES {
        rejects.reject(kind, "too_large", &format!("{} bytes", payload.len()));
        return None;
    }
    let attachment = sample.attachment().map(|a| a.to_bytes());
    // rmw_zenoh throws on an attachment of neither form: so do we.
    match check_attachment(old, attachment.as_deref(), sample.key_expr().as_str()) {
        Ok(Some(line)) => tracing::warn!(topic = kind, "{line}"),
        Ok(None) => {}
        Err(e) => {
            rejects.reject(kind, e.kind(), &e);
            return None;
        }
    }
    match fluidswarm_ros2::decode::<M>(&payload.to_bytes()) {
        Ok(m) => Some(m),
        Err(e) => {
            rejects.reject(kind, e.kind(), &e);
            None
        }
    }
}

/// The planar odometry of an Odometry message: pose, heading, v = linear.x, ω = angular.z.
fn odom_of(o: &Odometry) -> Result<Odom, fluidswarm_ros2::Ros2Error> {
    let s = fluidswarm_ros2::odometry_state(o)?;
    Ok(Odom {
        x: s.x,
        y: s.y,
        heading: s.heading,
        wheels: Wheels {
            v: o.twist.twist.linear.x,
            omega: o.twist.twist.angular.z,
        },
    })
}

/// A pose carries no velocity: v and ω from the last pose, by its header stamps.
fn odom_of_pose(
    p: &PoseStamped,
    last: Option<(Odom, f64)>,
) -> Result<(Odom, f64), fluidswarm_ros2::Ros2Error> {
    let o = Odometry {
        pose: fluidswarm_ros2::msg::PoseWithCovariance {
            pose: p.pose,
            ..Default::default()
        },
        ..Default::default()
    };
    let s = fluidswarm_ros2::odometry_state(&o)?;
    let t = f64::from(p.header.stamp.sec) + f64::from(p.header.stamp.nanosec) * 1e-9;
    let mut wheels = Wheels::default();
    if let Some((prev, pt)) = last {
        let dt = t - pt;
        if dt > 1e-3 && dt < 1.0 {
            let (dx, dy) = (s.x - prev.x, s.y - prev.y);
            let dth = (s.heading - prev.heading + std::f64::consts::PI)
                .rem_euclid(2.0 * std::f64::consts::PI)
                - std::f64::consts::PI;
            wheels = Wheels {
                v: (dx * s.heading.cos() + dy * s.heading.sin()) / dt,
                omega: dth / dt,
            };
        }
    }
    Ok((
        Odom {
            x: s.x,
            y: s.y,
            heading: s.heading,
            wheels,
        },
        t,
    ))
}

/// Run one field robot until stop, run end, shutdown, or a fatal bus error. Every way
/// out, errors included, sends a zero Twist and gives it [`FLUSH`] to leave.
pub async fn run(args: NodeArgs, shutdown: Shutdown) -> anyhow::Result<()> {
    let keys =
        Keys::new(&args.bus.run).map_err(|e| anyhow!("invalid --run `{}`: {e}", args.bus.run))?;
    let mut setup = setup(&args)?;
    let probe = reach::probe_timeout(crate::node::interests_timeout(&args.session_config()?));
    let mut session_no = 0u64;
    loop {
        session_no = session_no.saturating_add(1);
        let session = args.open_session().await?;
        // A new session has a new zid, so a new ROS graph: rmw_zenoh keys it by zid.
        let zid = session.zid().to_string();
        let result = match graph(&args, &zid) {
            Ok(g) => drive(&session, &keys, &args, setup, &g, probe, shutdown.clone()).await,
            Err(e) => Err(e),
        };
        if let Err(e) = session.close().await {
            tracing::debug!("closing the zenoh session: {e}");
        }
        match result? {
            Ended::Left(_) => return Ok(()),
            Ended::Unheard(s) => {
                tracing::warn!(
                    session = session_no + 1,
                    "opening a new session: the hub does not read this one"
                );
                setup = *s;
            }
        }
    }
}

/// How one session of a field robot ended.
enum Ended {
    /// Stop, run end or shutdown: why.
    Left(String),
    /// The hub does not read this session ([`crate::reach`]): what the next one runs
    /// with, the parameter set in force included.
    Unheard(Box<FieldSetup>),
}

/// Declare the cmd_vel publisher, send zero, serve, and send zero again however
/// serving ended.
async fn drive(
    session: &Session,
    keys: &Keys,
    args: &NodeArgs,
    setup: FieldSetup,
    g: &Graph,
    probe: Duration,
    shutdown: Shutdown,
) -> anyhow::Result<Ended> {
    let rejects = std::sync::Arc::new(RejectLog::new());
    let qos = g.cmd_vel.topic.as_ref().map(|t| t.qos).unwrap_or_default();
    let (reliability, congestion) = zenoh_options(qos.publisher());
    let mut cmd = CmdVel {
        publisher: session
            .declare_publisher(topic_key(&g.cmd_vel))
            .reliability(reliability)
            .congestion_control(congestion)
            .await
            .map_err(zerr)
            .context("declaring the cmd_vel publisher")?,
        gid: g.cmd_vel.gid()?,
        seq: 0,
        stamped: args.field.twist_stamped,
        last_zero: None,
        rejects: rejects.clone(),
    };
    // Zero before anything else: a robot that moved under a previous controller stops.
    cmd.stop().await;
    let result = serve(
        session, keys, args, setup, g, &mut cmd, &rejects, probe, shutdown,
    )
    .await;
    match &result {
        Ok(Ended::Left(why)) => tracing::info!("{why}: zero Twist, leaving"),
        Ok(Ended::Unheard(_)) => {
            tracing::warn!("the hub does not read this session: zero Twist, closing it")
        }
        Err(e) => tracing::error!("{e:#}: zero Twist, leaving"),
    }
    cmd.stop().await;
    // put() hands the sample to the transport; give it time to leave before close.
    tokio::time::sleep(FLUSH).await;
    if rejects.total() > 0 {
        tracing::info!(rejected = ?rejects.snapshot(), "rejected messages");
    }
    result
}

/// Subscribe, announce, and run the control loop; returns why it ended. While an input
/// is missing the robot asks whether the hub hears it, as a native robot does while it
/// announces ([`crate::reach`]): inputs that come prove the link, and none coming may be
/// a link the hub does not read.
#[allow(clippy::too_many_arguments)]
async fn serve(
    session: &Session,
    keys: &Keys,
    args: &NodeArgs,
    setup: FieldSetup,
    g: &Graph,
    cmd: &mut CmdVel,
    rejects: &RejectLog,
    probe_timeout: Duration,
    shutdown: Shutdown,
) -> anyhow::Result<Ended> {
    let id = args.id;
    let zid = &g.node.zid;
    let odom_sub = session
        .declare_subscriber(topic_key(&g.odom))
        .await
        .map_err(zerr)
        .context("subscribing to odometry")?;
    let scan_sub = session
        .declare_subscriber(topic_key(&g.scan))
        .await
        .map_err(zerr)
        .context("subscribing to the scan")?;
    let field_sub = session
        .declare_subscriber(keys.all_field())
        .await
        .map_err(zerr)
        .context("subscribing to field broadcasts")?;
    let field_pub = session
        .declare_publisher(keys.robot_field(id))
        .congestion_control(CongestionControl::Drop)
        .await
        .map_err(zerr)
        .context("declaring the field broadcast publisher")?;
    let params_sub = session
        .declare_subscriber(keys.ccl_params())
        .await
        .map_err(zerr)
        .context("subscribing to parameter sets")?;
    let stop_sub = session
        .declare_subscriber(keys.robot_stop(id))
        .await
        .map_err(zerr)
        .context("subscribing to stop")?;
    let end_sub = session
        .declare_subscriber(keys.world_end())
        .await
        .map_err(zerr)
        .context("subscribing to the run end")?;

    // The ROS graph sees the node once its subscriptions and publisher exist.
    let mut tokens = Vec::new();
    for e in [&g.node, &g.cmd_vel, &g.odom, &g.scan] {
        let t = e.token()?;
        tokens.push(
            session
                .liveliness()
                .declare_token(&t)
                .await
                .map_err(zerr)
                .with_context(|| format!("declaring liveliness token {t}"))?,
        );
    }
    let alive_key = keys.robot_alive(id);
    let _alive = session
        .liveliness()
        .declare_token(&alive_key)
        .await
        .map_err(zerr)
        .context("declaring the robot's liveliness token")?;
    tracing::info!(
        id,
        zid = %zid,
        node = %g.node.token()?,
        cmd_vel = %topic_key(&g.cmd_vel),
        odom = %topic_key(&g.odom),
        scan = %topic_key(&g.scan),
        "field robot joined; zero Twist until odometry and scan arrive"
    );

    let FieldSetup {
        mut brain,
        dt,
        sensing_radius,
        body,
        known,
    } = setup;
    let stale = Duration::from_millis(args.field.stale_ms);
    let mut inputs = FieldInputs::new(id, stale, dt)
        .with_body(body)
        .with_known(known);
    let mut sensing_radius = sensing_radius;
    let mut last_pose: Option<(Odom, f64)> = None;
    let mut old_peers = OldPeers::new();
    let mut not_ready: Option<NotReady> = Some(NotReady::Waiting("odometry"));
    let start = Instant::now();
    let mut tick: u64 = 0;
    let mut timer = tokio::time::interval(dt);
    timer.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut reach = Reach::default();
    let mut probe: Option<tokio::task::JoinHandle<bool>> = None;
    let stop = shutdown.recv();
    tokio::pin!(stop);
    let ended = loop {
        tokio::select! {
            _ = &mut stop => break Ended::Left("shutdown requested".to_owned()),
            s = odom_sub.recv_async() => {
                let s = s.map_err(|e| anyhow!("odometry subscription closed: {e}"))?;
                let got = if args.field.pose_topic {
                    ros::<PoseStamped>(&s, "pose", rejects, &mut old_peers).and_then(|p| {
                        odom_of_pose(&p, last_pose)
                            .map_err(|e| rejects.reject("pose", e.kind(), &e))
                            .ok()
                    }).map(|(o, t)| { last_pose = Some((o, t)); o })
                } else {
                    ros::<Odometry>(&s, "odom", rejects, &mut old_peers).and_then(|o| {
                        odom_of(&o).map_err(|e| rejects.reject("odom", e.kind(), &e)).ok()
                    })
                };
                if let Some(o) = got {
                    inputs.odometry(o, Instant::now());
                }
            }
            s = scan_sub.recv_async() => {
                let s = s.map_err(|e| anyhow!("scan subscription closed: {e}"))?;
                if let Some(scan) = ros::<LaserScan>(&s, "scan", rejects, &mut old_peers) {
                    inputs.scan(scan, Instant::now());
                }
            }
            s = field_sub.recv_async() => {
                let s = s.map_err(|e| anyhow!("field subscription closed: {e}"))?;
                match keys.robot_id(s.key_expr().as_str()) {
                    Some(from) if from == id => {}
                    Some(from) => match decode_payload::<FieldBroadcast>(s.payload()) {
                        Ok(b) if b.id == from => {
                            if let Err(r) = inputs.heard(b, Instant::now()) {
                                if r.first {
                                    tracing::warn!(robot = from, "broadcast refused, not a neighbour: {} (counted from now on, logged once)", r.why);
                                }
                            }
                        }
                        Ok(b) => rejects.reject("field", "wrong_id", &format!("robot {}'s broadcast on robot {from}'s key", b.id)),
                        Err(e) => rejects.reject("field", e.kind(), &e),
                    },
                    None => rejects.reject("field", "key", &s.key_expr()),
                }
            }
            s = params_sub.recv_async() => {
                let s = s.map_err(|e| anyhow!("parameter subscription closed: {e}"))?;
                match decode_payload::<ParamSet>(s.payload()) {
                    Ok(set) => match brain.apply_params(&set) {
                        Ok(true) => {
                            sensing_radius = brain.obstacle_reach();
                            inputs.set_authority(Authority::from_set(&set));
                            tracing::info!(to = %set.stamp(), "applied parameter set");
                        }
                        Ok(false) => {}
                        Err(e) => rejects.reject("params", "refused", &e),
                    },
                    Err(e) => rejects.reject("params", e.kind(), &e),
                }
            }
            s = stop_sub.recv_async() => {
                let s = s.map_err(|e| anyhow!("stop subscription closed: {e}"))?;
                match decode_payload::<Stop>(s.payload()) {
                    Ok(st) if st.id == id => break Ended::Left(format!("told to stop: {}", st.reason)),
                    Ok(st) => rejects.reject("stop", "wrong_id", &format!("stop for robot {} on robot {id}'s key", st.id)),
                    Err(e) => rejects.reject("stop", e.kind(), &e),
                }
            }
            s = end_sub.recv_async() => {
                let s = s.map_err(|e| anyhow!("run-end subscription closed: {e}"))?;
                match decode_payload::<RunEnd>(s.payload()) {
                    Ok(end) => break Ended::Left(format!("run ended: {}", end.reason)),
                    Err(e) => rejects.reject("end", e.kind(), &e),
                }
            }
            answered = async { probe.as_mut().expect("guarded by the branch").await },
                if probe.is_some() =>
            {
                probe = None;
                if took_answer(&mut reach, answered, "inputs missing", probe_timeout) == Step::Reopen {
                    break Ended::Unheard(Box::new(FieldSetup {
                        brain,
                        dt,
                        sensing_radius,
                        body,
                        known: inputs.known().clone(),
                    }));
                }
            }
            _ = timer.tick() => {
                let now = Instant::now();
                let time = now.duration_since(start).as_secs_f64();
                match inputs.frame(tick, time, sensing_radius, now) {
                    Ok(frame) => {
                        if let Some(why) = not_ready.take() {
                            tracing::info!(tick, "inputs ready ({why} before): driving");
                        }
                        let Some(out) = brain.on_frame(&frame) else {
                            cmd.stop().await;
                            continue;
                        };
                        // A unicycle brain always answers wheels; none would be a bug: stop.
                        cmd.send(out.wheels.unwrap_or_default()).await;
                        let b = FieldBroadcast::new(id, unix_now().as_secs_f64(), frame.position, frame.velocity, out.broadcast);
                        if let Err(e) = field_pub.put(encode(&b)).await {
                            rejects.reject("field", "publish", &e);
                        }
                    }
                    Err(why) => {
                        if not_ready != Some(why) {
                            tracing::warn!("{why}: zero Twist");
                            not_ready = Some(why);
                        }
                        cmd.stop().await;
                    }
                }
                tick += 1;
                let now = tokio::time::Instant::now();
                if reach.on_timer(now, not_ready.is_some()) == Step::Ask {
                    probe = Some(ask_hub(session, &alive_key, probe_timeout));
                }
            }
        }
    };
    if let Some(p) = probe {
        p.abort();
    }
    drop(tokens);
    if inputs.refusals().total() > 0 {
        tracing::warn!(by_sender = ?inputs.refusals().by_sender(), "refused broadcasts");
    }
    Ok(ended)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topic_names_and_namespaces() {
        assert_eq!(qualified("/", "cmd_vel"), "/cmd_vel");
        assert_eq!(qualified("/tb3_0", "odom"), "/tb3_0/odom");
        assert_eq!(namespace(None).ok().as_deref(), Some("/"));
        assert_eq!(namespace(Some("tb3_0")).ok().as_deref(), Some("/tb3_0"));
        assert_eq!(namespace(Some("/a/b/")).ok().as_deref(), Some("/a/b"));
        for bad in ["/a b", "/a//b", "/a*", "/a%b"] {
            assert!(namespace(Some(bad)).is_err(), "{bad}");
        }
    }

    #[test]
    fn cmd_vel_is_declared_with_rmw_zenohs_options_for_its_qos() {
        use clap::Parser;
        for extra in [&[][..], &["--twist-stamped"][..]] {
            let mut argv = vec!["robot-node", "--id", "3", "--ros2", "--namespace", "/tb3_3"];
            argv.extend(extra);
            let args = NodeArgs::try_parse_from(argv).expect("valid");
            let g = graph(&args, "8f3a1c").expect("valid");
            let qos = g.cmd_vel.topic.as_ref().map(|t| t.qos).expect("a topic");
            // rclcpp's default profile: reliable, keep last 10, so dropped on congestion
            // (a blocked put would hold the control loop), as rmw_zenoh declares it.
            assert_eq!(
                zenoh_options(qos.publisher()),
                (Reliability::Reliable, CongestionControl::Drop)
            );
        }
        // Control: reliable and keep-all blocks.
        let all = Qos {
            history: fluidswarm_ros2::keys::History::KeepAll,
            ..Qos::default()
        };
        assert_eq!(zenoh_options(all.publisher()).1, CongestionControl::Block);
    }

    #[test]
    fn a_base_on_the_old_attachment_is_named_once_and_a_new_one_never() {
        // The older labelled form, written from the format.
        let mut old = Vec::new();
        for (name, v) in [("sequence_number", 1i64), ("source_timestamp", 5)] {
            old.push(name.len() as u8);
            old.extend(name.as_bytes());
            old.extend(v.to_le_bytes());
        }
        old.push(10);
        old.extend(b"source_gid");
        old.push(16);
        old.extend([0xab; 16]);
        let key = "0/tb3_3/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_x";
        let mut peers = OldPeers::new();
        let line = check_attachment(&mut peers, Some(&old), key)
            .expect("valid")
            .expect("named");
        assert!(line.contains(&"ab".repeat(16)), "{line}");
        assert!(
            line.contains(key) && line.contains("Jazzy ≥ 0.2.4"),
            "{line}"
        );
        for _ in 0..10 {
            assert_eq!(check_attachment(&mut peers, Some(&old), key), Ok(None));
        }
        let new = Attachment::at(1, Duration::from_secs(1), [0xcd; 16]).encode();
        for _ in 0..10 {
            assert_eq!(check_attachment(&mut peers, Some(&new), key), Ok(None));
        }
        assert_eq!(check_attachment(&mut peers, None, key), Ok(None));
        assert_eq!(peers.named(), 1);
        // Neither form: refused, naming the attachment.
        let e = check_attachment(&mut peers, Some(&old[..50]), key).expect_err("cut");
        assert_eq!(e.kind(), "attachment");
    }

    #[test]
    fn odometry_gives_wheels_from_its_body_twist() {
        let mut o = Odometry::default();
        o.pose.pose.position.x = 2.0;
        o.twist.twist.linear.x = 0.3;
        o.twist.twist.angular.z = -0.4;
        let od = odom_of(&o).expect("valid");
        assert_eq!((od.x, od.y, od.heading), (2.0, 0.0, 0.0));
        assert_eq!(
            od.wheels,
            Wheels {
                v: 0.3,
                omega: -0.4
            }
        );
        o.pose.pose.orientation = fluidswarm_ros2::msg::Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        assert!(odom_of(&o).is_err());
    }

    #[test]
    fn world_sims_poses_drive_a_frame_through_the_wire() {
        use crate::field_inputs::FieldInputs;
        // What world-sim publishes on <ns>/pose each tick (50 ms): a base at heading 0.3
        // moving at 0.4 m/s and turning at 0.5 rad/s, as CDR bytes.
        let bytes = |k: u32| {
            let t = f64::from(k) * 0.05;
            let heading = 0.3 + 0.5 * t;
            let mut p = PoseStamped::default();
            p.header.stamp = Time {
                sec: 100,
                nanosec: k * 50_000_000,
            };
            p.header.frame_id = "odom".into();
            p.pose.position.x = 1.0 + 0.4 * t * 0.3f64.cos();
            p.pose.position.y = 2.0 + 0.4 * t * 0.3f64.sin();
            p.pose.orientation = fluidswarm_ros2::msg::Quaternion::from_yaw(heading);
            fluidswarm_ros2::encode(&p)
        };
        let t0 = Instant::now();
        let mut inputs = FieldInputs::new(0, Duration::from_millis(500), Duration::from_millis(50));
        let mut last = None;
        for k in 0..2 {
            let p = fluidswarm_ros2::decode::<PoseStamped>(&bytes(k)).expect("valid");
            let (o, t) = odom_of_pose(&p, last).expect("valid");
            last = Some((o, t));
            inputs.odometry(o, t0);
        }
        inputs.scan(
            LaserScan {
                angle_increment: 1.0,
                range_max: 5.0,
                ranges: vec![f32::INFINITY],
                ..LaserScan::default()
            },
            t0,
        );
        let fr = inputs.frame(0, 0.0, 0.8, t0).expect("ready");
        let d = fr.drive.expect("a drive reading");
        assert!((d.heading - 0.325).abs() < 1e-6, "{d:?}");
        assert!((d.wheels.omega - 0.5).abs() < 1e-6, "{d:?}");
        // The chord along the new heading: 0.4 · cos(0.025).
        assert!((d.wheels.v - 0.4 * 0.025f64.cos()).abs() < 1e-6, "{d:?}");
        assert!((fr.position[0] - (1.0 + 0.02 * 0.3f64.cos())).abs() < 1e-9);
        // The frame's velocity is v along the heading.
        let speed = fr.velocity[0].hypot(fr.velocity[1]);
        assert!((speed - d.wheels.v).abs() < 1e-9, "{:?}", fr.velocity);
    }

    #[test]
    fn poses_give_wheels_by_difference() {
        let mut p = PoseStamped::default();
        p.header.stamp = Time {
            sec: 10,
            nanosec: 0,
        };
        let (first, t) = odom_of_pose(&p, None).expect("valid");
        assert_eq!(first.wheels, Wheels::default());
        p.header.stamp = Time {
            sec: 10,
            nanosec: 500_000_000,
        };
        p.pose.position.x = 0.1;
        p.pose.orientation = fluidswarm_ros2::msg::Quaternion::from_yaw(0.2);
        let (next, _) = odom_of_pose(&p, Some((first, t))).expect("valid");
        assert!((next.wheels.omega - 0.4).abs() < 1e-9, "{next:?}");
        assert!(
            (next.wheels.v - 0.2 * 0.2f64.cos()).abs() < 1e-9,
            "{next:?}"
        );
    }
}
