//! Serving the bodies as ROS 2 robots (`world-sim --ros2`, real time only). Every body of
//! the scenario is a differential-drive base in its own namespace (`/robot_<id>` by
//! default), on rmw_zenoh's wire (fluidswarm_ros2) — what a TurtleBot's driver gives:
//!
//! - `<ns>/odom` (nav_msgs/Odometry): pose in the shared `odom` frame, (v, ω) in
//!   `base_link`, each tick;
//! - `<ns>/scan` (sensor_msgs/LaserScan): `sensing.rays` beams over 360° from the
//!   heading out to the laser's reach, seeing walls, obstacles and the other bodies
//!   ([`fluidswarm_world::Sim::readings`]), each tick;
//! - `<ns>/tf` (tf2_msgs/TFMessage): odom → base_link, each tick;
//! - `<ns>/pose` (geometry_msgs/PoseStamped): the same pose, as a localiser gives it
//!   (`robot-node --pose-topic`), each tick;
//! - `<ns>/cmd_vel` (geometry_msgs/Twist, or TwistStamped): the wheel command, held
//!   until the next and dropped after [`WATCHDOG`] (the base stops, as the realtime
//!   clock's motor watchdog stops a native body);
//! - the rmw_zenoh liveliness tokens of one node `fluidswarm_world` per namespace.
//!
//! A controller here is anything that publishes on a body's `cmd_vel` (field-mode
//! robot-nodes, or any ROS 2 node): the world waits for one per body (while they
//! keep coming: `join_wait.rs`) before its first tick, publishing the bodies' odometry
//! and scans
//! meanwhile so that controllers can start. A body counts as controlled only on what the
//! run's ACL vouches for ([`vouched`]): a cmd_vel publisher token declared in the body's
//! own namespace (only the body's robot may declare tokens there), or a first valid
//! command on its cmd_vel (only its robot may publish there). A token in another
//! namespace naming the body's topic is anyone's claim and counts for nothing.
//!
//! Every publisher takes its zenoh reliability and congestion control from its QoS as
//! rmw_zenoh does ([`Qos::publisher`]). A command's attachment may have either of
//! rmw_zenoh's forms; a peer on the older one, seen by its attachments or its tokens, is
//! named once in the log with the versions that can read ours ([`OldPeers`]). The field robots' own
//! [`FieldBroadcast`]s (`robot/<id>/field`) are read only for the statistics (each body's
//! R_c and density, as native broadcasts are); the robots hear each other directly, so
//! the world relays nothing and records no radio links.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, bail, Context};
use fluidswarm_bus::{decode_payload, RejectLog};
use fluidswarm_protocol::{Broadcast, FieldBroadcast, Keys, RobotOutput, Wheels};
use fluidswarm_ros2::keys::{Congestion, Reliability, WireReliability};
use fluidswarm_ros2::msg::{
    Point, Pose, PoseWithCovariance, Quaternion, Transform, TransformStamped, TwistWithCovariance,
    Vector3,
};
use fluidswarm_ros2::{
    topic_info, Attachment, Entity, EntityKind, Header, LaserScan, NodeInfo, Odometry, OldPeers,
    Peer, PoseStamped, PublisherQos, Qos, Ros2Message, TFMessage, Time, TopicInfo, Twist,
    TwistStamped,
};
use fluidswarm_scenario::{ClockMode, Scenario};
use fluidswarm_world::{BodyReading, Sim};
use tracing::{info, warn};
use zenoh::bytes::ZBytes;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::qos::Reliability as ZenohReliability;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Session;

use crate::join_wait::{id_ranges, JoinWait};
use crate::membership::MAX_RANGES;
use crate::world::World;
use crate::{zerr, WATCHDOG};

/// The ROS node each namespace holds.
const NODE_NAME: &str = "fluidswarm_world";

/// `world-sim --ros2 …`.
#[derive(Debug, Clone, PartialEq, Eq, clap::Args)]
pub struct Ros2Args {
    /// Serve every body as a ROS 2 robot on rmw_zenoh (odom, scan, tf out; cmd_vel in)
    /// instead of sending frames; real time only, unicycle bodies only.
    #[arg(long)]
    pub ros2: bool,
    /// ROS_DOMAIN_ID of the served robots.
    #[arg(
        long = "ros2-domain",
        value_name = "ID",
        default_value_t = 0,
        requires = "ros2"
    )]
    pub domain: u32,
    /// Namespace of body i: this with `{id}` replaced by i.
    #[arg(
        long = "ros2-namespace",
        value_name = "NS",
        default_value = "/robot_{id}",
        requires = "ros2"
    )]
    pub namespace: String,
    /// Read geometry_msgs/TwistStamped on cmd_vel instead of Twist (as
    /// `robot-node --twist-stamped`).
    #[arg(long = "ros2-twist-stamped", requires = "ros2")]
    pub twist_stamped: bool,
}

impl Ros2Args {
    /// The namespace of body `id` ([`fluidswarm_ros2::namespace_for`]).
    pub fn namespace_of(&self, id: u32) -> anyhow::Result<String> {
        fluidswarm_ros2::namespace_for(&self.namespace, id)
            .map_err(|e| anyhow!("--ros2-namespace: {e}"))
    }
}

/// Why this scenario cannot be served as ROS 2 robots, if it cannot.
pub fn check_scenario(s: &Scenario, resume: bool) -> anyhow::Result<()> {
    if s.clock != ClockMode::Realtime {
        bail!("world-sim --ros2 runs in real time: ROS 2 robots keep their own clock (set clock = \"realtime\"); the lockstep oracle is the native path");
    }
    if resume {
        bail!("world-sim --ros2 cannot --resume: the bodies start from the scenario");
    }
    if let Some(id) = (0..s.robots.count).find(|&id| s.body_of(id).is_none()) {
        bail!("world-sim --ros2 serves differential-drive bases: robot {id} is a point (set robots.model = \"unicycle\")");
    }
    Ok(())
}

fn unix_now() -> Duration {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
}

/// One topic this world publishes: the zenoh publisher, its gid and sequence number.
struct RosPub {
    publisher: Publisher<'static>,
    gid: [u8; 16],
    seq: i64,
}

impl RosPub {
    async fn put(&mut self, payload: Vec<u8>, now: Duration, rejects: &RejectLog) {
        self.seq += 1;
        let a = Attachment::at(self.seq, now, self.gid);
        let put = self
            .publisher
            .put(payload)
            .attachment(ZBytes::from(a.encode()));
        if let Err(e) = put.await {
            rejects.reject("ros2", "publish", &e);
        }
    }
}

/// One body's ROS 2 side.
struct Base {
    odom: RosPub,
    scan: RosPub,
    tf: RosPub,
    pose: RosPub,
    _cmd_vel: Subscriber<()>,
}

/// What a body whose robot broadcast nothing yet sends: invalid (R_c = NaN), so the
/// world neither relays it nor takes it for the statistics.
fn unheard() -> Broadcast {
    Broadcast {
        flow: Default::default(),
        velocity: [0.0, 0.0],
        mass: 0.0,
        viscosity: 0.0,
        smoothing_length: 0.0,
        comm_radius: f64::NAN,
        param_version: 0,
        param_epoch: 0,
    }
}

/// Most cmd_vel publisher tokens kept per body: one is all the world needs to know the
/// body is controlled, and a holder of the body's credentials may declare any number of
/// distinct tokens in its namespace.
pub const MAX_CONTROLLERS: usize = 16;

/// Keep or drop the publisher `token` in a body's `set` by its liveliness sample `kind`;
/// false when a new token is not kept because the set is full ([`MAX_CONTROLLERS`]).
fn note_controller(set: &mut BTreeSet<String>, token: &str, kind: SampleKind) -> bool {
    match kind {
        SampleKind::Put if set.contains(token) => true,
        SampleKind::Put if set.len() >= MAX_CONTROLLERS => false,
        SampleKind::Put => set.insert(token.to_owned()),
        SampleKind::Delete => {
            set.remove(token);
            true
        }
    }
}

/// Whether the cmd_vel publisher `e` counts as the controller of the body in namespace
/// `body_ns`: only if its node is in that namespace, the one the ACL lets nobody but the
/// body's robot declare tokens in (module doc). The topic was matched already.
fn vouched(e: &Entity, body_ns: &str) -> bool {
    e.kind == EntityKind::Publisher && e.node.namespace == body_ns
}

/// zenoh's options for a publisher of this QoS ([`Qos::publisher`]).
fn zenoh_options(q: PublisherQos) -> (ZenohReliability, CongestionControl) {
    (
        match q.reliability {
            WireReliability::Reliable => ZenohReliability::Reliable,
            WireReliability::BestEffort => ZenohReliability::BestEffort,
        },
        match q.congestion {
            Congestion::Drop => CongestionControl::Drop,
            Congestion::Block => CongestionControl::Block,
        },
    )
}

/// Most gids of cmd_vel publishers kept to name an old peer by its node: a peer may
/// declare any number of tokens.
const MAX_KNOWN_GIDS: usize = 4096;

/// What the world knows of the peers that publish to it: the node behind each cmd_vel
/// publisher's gid (from its token), and the old ones already named.
#[derive(Default)]
struct PeerLog {
    by_gid: BTreeMap<[u8; 16], Peer>,
    old: OldPeers,
}

/// The line to log, once, if a command of `topic` carried an attachment of an old peer;
/// the attachment's refusal if it has neither of rmw_zenoh's forms. None: no attachment.
fn check_attachment(
    peers: &Mutex<PeerLog>,
    attachment: Option<&[u8]>,
    topic: &str,
) -> Result<Option<String>, fluidswarm_ros2::Ros2Error> {
    let Some(bytes) = attachment else {
        return Ok(None);
    };
    let (a, format) = Attachment::decode_any(bytes)?;
    let mut p = lock(peers);
    let peer = p
        .by_gid
        .get(&a.source_gid)
        .cloned()
        .unwrap_or_else(|| Peer::of_gid(a.source_gid, topic));
    Ok(p.old.attachment(format, &peer))
}

/// Of `bodies`, those with no vouched publisher token in `controllers` and no valid
/// command in `commands` (module doc).
fn uncontrolled<T>(
    bodies: impl Iterator<Item = u32>,
    controllers: &BTreeMap<u32, BTreeSet<String>>,
    commands: &BTreeMap<u32, T>,
) -> Vec<u32> {
    bodies
        .filter(|id| {
            controllers.get(id).is_none_or(BTreeSet::is_empty) && !commands.contains_key(id)
        })
        .collect()
}

/// The cmd_vel topics this world reads: topic name → (body, its namespace, DDS type,
/// type hash).
type CmdTopics = BTreeMap<String, (u32, String, String, String)>;

/// What a liveliness sample calls for besides the state it changed.
#[derive(Debug, PartialEq)]
enum GraphNote {
    /// An old rmw_zenoh peer, named for the first time: the line to warn.
    OldPeer(String),
    /// A body's controller set is full ([`MAX_CONTROLLERS`]): the refusal.
    TooMany(String),
}

/// One liveliness sample of the ROS graph: an old peer's token is noted, a cmd_vel
/// publisher's gid is kept to name the peer of its commands, and a vouched one
/// ([`vouched`]) of the type this world reads is kept or dropped as its body's
/// controller. A token not of rmw_zenoh's form is refused.
fn on_token(
    cmd_topics: &CmdTopics,
    controllers: &mut BTreeMap<u32, BTreeSet<String>>,
    peers: &mut PeerLog,
    token: &str,
    kind: SampleKind,
) -> Result<Vec<GraphNote>, fluidswarm_ros2::Ros2Error> {
    let e = Entity::parse(token)?;
    let mut notes = Vec::new();
    if kind == SampleKind::Put {
        let qos = token.rsplit('/').next().unwrap_or_default();
        notes.extend(peers.old.token(&e, qos).map(GraphNote::OldPeer));
    }
    let Some(t) = e.topic.as_ref().filter(|_| e.kind == EntityKind::Publisher) else {
        return Ok(notes);
    };
    // Only a publisher of the type this world reads: rmw_zenoh keys carry the type, so a
    // TwistStamped publisher never reaches a Twist reader.
    let Some((id, ns, _, _)) = cmd_topics
        .get(&t.name)
        .filter(|(_, _, ty, hash)| *ty == t.dds_type && *hash == t.type_hash)
    else {
        return Ok(notes);
    };
    let gid = fluidswarm_ros2::keys::gid_of_token(token);
    match kind {
        SampleKind::Put if peers.by_gid.len() < MAX_KNOWN_GIDS => {
            peers.by_gid.insert(gid, Peer::of_entity(&e, Some(gid)));
        }
        SampleKind::Put => {}
        SampleKind::Delete => {
            peers.by_gid.remove(&gid);
        }
    }
    if vouched(&e, ns) && !note_controller(controllers.entry(*id).or_default(), token, kind) {
        notes.push(GraphNote::TooMany(format!(
            "body {id} already has {MAX_CONTROLLERS} cmd_vel publishers: {token} not kept"
        )));
    }
    Ok(notes)
}

/// The latest command of each body and when it came.
type Commands = Arc<Mutex<BTreeMap<u32, (Wheels, Instant)>>>;

/// The ROS 2 robots this world serves.
pub(crate) struct Ros2Served {
    bases: BTreeMap<u32, Base>,
    commands: Commands,
    /// Each field robot's latest broadcast (for the statistics only) and its send time.
    broadcasts: Arc<Mutex<BTreeMap<u32, (Broadcast, f64)>>>,
    /// Per body, the cmd_vel publishers the ROS graph shows in its own namespace (their
    /// tokens).
    controllers: Arc<Mutex<BTreeMap<u32, BTreeSet<String>>>>,
    _field_sub: Subscriber<()>,
    _graph_sub: Subscriber<()>,
    _tokens: Vec<LivelinessToken>,
    dt: f64,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn topic<M: Ros2Message>(name: String, qos: Qos) -> anyhow::Result<TopicInfo> {
    topic_info::<M>(&name, qos).with_context(|| format!("no type hash for {}", M::TYPE_NAME))
}

/// rclcpp's sensor-data profile: best effort, depth 5.
fn sensor_qos() -> Qos {
    Qos {
        reliability: Reliability::BestEffort,
        depth: 5,
        ..Qos::default()
    }
}

/// A command of the wire decoded and validated into (v, ω); the other components of a
/// Twist mean nothing to a differential drive and are ignored.
fn wheels_of(payload: &[u8], stamped: bool) -> Result<Wheels, fluidswarm_ros2::Ros2Error> {
    let t = if stamped {
        fluidswarm_ros2::decode::<TwistStamped>(payload)?.twist
    } else {
        fluidswarm_ros2::decode::<Twist>(payload)?
    };
    Ok(Wheels {
        v: t.linear.x,
        omega: t.angular.z,
    })
}

/// The field broadcast on `key`, from a robot the world has a body for, whose key names it.
fn field_of(
    keys: &Keys,
    bodies: &BTreeSet<u32>,
    key: &str,
    payload: &ZBytes,
) -> Result<FieldBroadcast, (&'static str, String)> {
    let id = keys
        .robot_id(key)
        .ok_or_else(|| ("key", format!("unexpected key {key}")))?;
    if !bodies.contains(&id) {
        return Err((
            "unknown",
            format!("field broadcast of robot {id}, which has no body"),
        ));
    }
    let b = decode_payload::<FieldBroadcast>(payload).map_err(|e| (e.kind(), e.to_string()))?;
    if b.id != id {
        return Err((
            "id",
            format!("robot {}'s broadcast on robot {id}'s key", b.id),
        ));
    }
    Ok(b)
}

impl Ros2Served {
    /// Declare every body's topics, subscriptions and graph tokens.
    pub(crate) async fn declare(
        session: &Session,
        keys: &Keys,
        args: &Ros2Args,
        sim: &Sim,
        rejects: Arc<RejectLog>,
    ) -> anyhow::Result<Ros2Served> {
        let zid = session.zid().to_string();
        let ids: BTreeSet<u32> = sim.robot_ids().into_iter().collect();
        let commands: Commands = Arc::default();
        let controllers: Arc<Mutex<BTreeMap<u32, BTreeSet<String>>>> = Arc::default();
        let peers: Arc<Mutex<PeerLog>> = Arc::default();
        let mut by_cmd_topic = CmdTopics::new();
        let mut bases = BTreeMap::new();
        let mut tokens = Vec::new();
        for &id in &ids {
            let ns = args.namespace_of(id)?;
            let node = Entity::node(
                &zid,
                u64::from(id),
                NodeInfo {
                    domain: args.domain,
                    enclave: "/".into(),
                    namespace: ns.clone(),
                    name: NODE_NAME.into(),
                },
            );
            let q = |t: &str| format!("{ns}/{t}");
            let cmd_topic = if args.twist_stamped {
                topic::<TwistStamped>(q("cmd_vel"), Qos::keep_last(10))?
            } else {
                topic::<Twist>(q("cmd_vel"), Qos::keep_last(10))?
            };
            by_cmd_topic.insert(
                cmd_topic.name.clone(),
                (
                    id,
                    ns.clone(),
                    cmd_topic.dds_type.clone(),
                    cmd_topic.type_hash.clone(),
                ),
            );
            let entities = [
                (
                    EntityKind::Publisher,
                    topic::<Odometry>(q("odom"), Qos::keep_last(10))?,
                ),
                (
                    EntityKind::Publisher,
                    topic::<LaserScan>(q("scan"), sensor_qos())?,
                ),
                (
                    EntityKind::Publisher,
                    topic::<TFMessage>(q("tf"), Qos::keep_last(100))?,
                ),
                (
                    EntityKind::Publisher,
                    topic::<PoseStamped>(q("pose"), Qos::keep_last(10))?,
                ),
                (EntityKind::Subscription, cmd_topic),
            ]
            .into_iter()
            .enumerate()
            .map(|(k, (kind, t))| Entity {
                // Entity ids are unique within the session: the node's, then its five.
                id: 1_000_000 + 5 * u64::from(id) + k as u64,
                kind,
                topic: Some(t),
                ..node.clone()
            })
            .collect::<Vec<_>>();
            let mut pubs = Vec::new();
            let (published, subscribed) = entities.split_at(4);
            for e in published {
                let Some(t) = e.topic.as_ref() else {
                    bail!("a publisher entity without a topic");
                };
                let key = t.key(args.domain);
                let (reliability, congestion) = zenoh_options(t.qos.publisher());
                let publisher = session
                    .declare_publisher(key.clone())
                    .reliability(reliability)
                    .congestion_control(congestion)
                    .await
                    .map_err(zerr)
                    .with_context(|| format!("declaring {key}"))?;
                pubs.push(RosPub {
                    publisher,
                    gid: e.gid()?,
                    seq: 0,
                });
            }
            let cmd_key = subscribed[0]
                .topic
                .as_ref()
                .map(|t| t.key(args.domain))
                .unwrap_or_default();
            let cmd_vel = {
                let (commands, rejects, stamped, peers) = (
                    commands.clone(),
                    rejects.clone(),
                    args.twist_stamped,
                    peers.clone(),
                );
                let topic = q("cmd_vel");
                session
                    .declare_subscriber(cmd_key.clone())
                    .callback(move |s: Sample| {
                        let payload = s.payload().to_bytes();
                        if payload.len() > fluidswarm_ros2::MAX_PAYLOAD_BYTES {
                            rejects.reject("cmd_vel", "too_large", &payload.len());
                            return;
                        }
                        // rmw_zenoh throws on an attachment of neither form: so do we.
                        let attachment = s.attachment().map(|a| a.to_bytes());
                        match check_attachment(&peers, attachment.as_deref(), &topic) {
                            Ok(Some(line)) => warn!(body = id, "{line}"),
                            Ok(None) => {}
                            Err(e) => return rejects.reject("cmd_vel", e.kind(), &e),
                        }
                        match wheels_of(&payload, stamped) {
                            Ok(w) => {
                                lock(&commands).insert(id, (w, Instant::now()));
                            }
                            Err(e) => rejects.reject("cmd_vel", e.kind(), &e),
                        }
                    })
                    .await
                    .map_err(zerr)
                    .with_context(|| format!("subscribing to {cmd_key}"))?
            };
            for e in std::iter::once(&node).chain(&entities) {
                let t = e.token()?;
                tokens.push(
                    session
                        .liveliness()
                        .declare_token(t.clone())
                        .await
                        .map_err(zerr)
                        .with_context(|| format!("declaring {t}"))?,
                );
            }
            let mut pubs = pubs.into_iter();
            let (Some(odom), Some(scan), Some(tf), Some(pose)) =
                (pubs.next(), pubs.next(), pubs.next(), pubs.next())
            else {
                bail!("four publishers were declared");
            };
            bases.insert(
                id,
                Base {
                    odom,
                    scan,
                    tf,
                    pose,
                    _cmd_vel: cmd_vel,
                },
            );
        }
        // The ROS graph: a publisher on a body's cmd_vel in its namespace is its
        // controller; a token spelling volatile out is an old peer's.
        let graph_sub = {
            let (controllers, rejects, peers) =
                (controllers.clone(), rejects.clone(), peers.clone());
            session
                .liveliness()
                .declare_subscriber(format!("@ros2_lv/{}/**", args.domain))
                .history(true)
                .callback(move |s: Sample| {
                    let token = s.key_expr().as_str();
                    let notes = on_token(
                        &by_cmd_topic,
                        &mut lock(&controllers),
                        &mut lock(&peers),
                        token,
                        s.kind(),
                    );
                    match notes {
                        Ok(notes) => notes.into_iter().for_each(|n| match n {
                            GraphNote::OldPeer(line) => warn!("{line}"),
                            GraphNote::TooMany(why) => {
                                rejects.reject("ros2_graph", "too_many", &why)
                            }
                        }),
                        Err(e) => rejects.reject("ros2_graph", e.kind(), &e),
                    }
                })
                .await
                .map_err(zerr)
                .context("watching the ROS graph")?
        };
        let broadcasts: Arc<Mutex<BTreeMap<u32, (Broadcast, f64)>>> = Arc::default();
        let field_sub = {
            let (keys, broadcasts, rejects, ids) = (keys.clone(), broadcasts.clone(), rejects, ids);
            session
                .declare_subscriber(keys.all_field())
                .callback(move |s: Sample| {
                    match field_of(&keys, &ids, s.key_expr().as_str(), s.payload()) {
                        Ok(b) => {
                            let mut m = lock(&broadcasts);
                            // The newest by its sender's clock: a reordered older one is not adopted.
                            if m.get(&b.id).is_none_or(|(_, t)| b.time >= *t) {
                                m.insert(b.id, (b.broadcast, b.time));
                            }
                        }
                        Err((kind, why)) => rejects.reject("field", kind, &why),
                    }
                })
                .await
                .map_err(zerr)
                .context("subscribing to the field broadcasts")?
        };
        info!(
            bodies = bases.len(),
            domain = args.domain,
            first = %args.namespace_of(*bases.keys().next().unwrap_or(&0))?,
            "serving the bodies as ROS 2 robots (odom, scan, tf, cmd_vel)"
        );
        Ok(Ros2Served {
            bases,
            commands,
            broadcasts,
            controllers,
            _field_sub: field_sub,
            _graph_sub: graph_sub,
            _tokens: tokens,
            dt: sim.dt(),
        })
    }

    /// Bodies with neither a vouched cmd_vel publisher of the type this world reads in
    /// the ROS graph nor a valid command yet ([`uncontrolled`]).
    fn uncontrolled(&self) -> Vec<u32> {
        uncontrolled(
            self.bases.keys().copied(),
            &lock(&self.controllers),
            &lock(&self.commands),
        )
    }

    /// Each body's output for `tick`: its last command if it came within [`WATCHDOG`],
    /// else zero (the base stops), and its robot's latest broadcast for the statistics.
    /// Returns the outputs and how many commands were fresh.
    fn outputs(&self, tick: u64, now: Instant) -> (Vec<RobotOutput>, u64) {
        let commands = lock(&self.commands);
        let broadcasts = lock(&self.broadcasts);
        let mut fresh = 0;
        let outputs = self
            .bases
            .keys()
            .map(|&id| {
                let wheels = match commands.get(&id) {
                    Some((w, at)) if now.saturating_duration_since(*at) <= WATCHDOG => {
                        fresh += 1;
                        *w
                    }
                    _ => Wheels::default(),
                };
                // No broadcast heard: one the radio does not carry (R_c = 0) and the
                // statistics skip, so the body keeps the scenario's R_c there.
                let broadcast = broadcasts.get(&id).map_or_else(unheard, |(b, _)| *b);
                let mut o = RobotOutput::new(id, tick, [0.0, 0.0], broadcast);
                o.wheels = Some(wheels);
                o
            })
            .collect();
        (outputs, fresh)
    }

    /// Publish every body's odometry, scan and transform of the current tick.
    async fn publish(&mut self, readings: &[BodyReading], reach: f64, rejects: &RejectLog) {
        let now = unix_now();
        let header = |frame: &str| Header {
            stamp: Time::from_unix(now),
            frame_id: frame.into(),
        };
        for r in readings {
            let Some(base) = self.bases.get_mut(&r.id) else {
                continue;
            };
            let rotation = Quaternion::from_yaw(r.heading);
            let odom = Odometry {
                header: header("odom"),
                child_frame_id: "base_link".into(),
                pose: PoseWithCovariance {
                    pose: Pose {
                        position: Point {
                            x: r.position[0],
                            y: r.position[1],
                            z: 0.0,
                        },
                        orientation: rotation,
                    },
                    ..Default::default()
                },
                twist: TwistWithCovariance {
                    twist: fluidswarm_ros2::twist(r.wheels.v, r.wheels.omega),
                    ..Default::default()
                },
            };
            base.odom
                .put(fluidswarm_ros2::encode(&odom), now, rejects)
                .await;
            let beams = r.ranges.len().max(1) as f64;
            let inc = std::f64::consts::TAU / beams;
            let scan = LaserScan {
                // The laser sits at the base's origin, beam 0 forward.
                header: header("base_link"),
                angle_min: 0.0,
                angle_max: (inc * (beams - 1.0)) as f32,
                angle_increment: inc as f32,
                time_increment: 0.0,
                scan_time: self.dt as f32,
                range_min: 0.0,
                range_max: reach as f32,
                ranges: r.ranges.iter().map(|&x| x as f32).collect(),
                intensities: Vec::new(),
            };
            base.scan
                .put(fluidswarm_ros2::encode(&scan), now, rejects)
                .await;
            let tf = TFMessage {
                transforms: vec![TransformStamped {
                    header: header("odom"),
                    child_frame_id: "base_link".into(),
                    transform: Transform {
                        translation: Vector3 {
                            x: r.position[0],
                            y: r.position[1],
                            z: 0.0,
                        },
                        rotation,
                    },
                }],
            };
            base.tf
                .put(fluidswarm_ros2::encode(&tf), now, rejects)
                .await;
            // What a localiser (or motion capture) would give: `robot-node --pose-topic`.
            let pose = PoseStamped {
                header: header("odom"),
                pose: odom.pose.pose,
            };
            base.pose
                .put(fluidswarm_ros2::encode(&pose), now, rejects)
                .await;
        }
    }
}

impl<'s> World<'s> {
    /// Give every robot of the scenario its body at its start position (`--ros2`: the
    /// bodies are the world's, whoever drives them).
    pub(crate) fn place_all(&mut self) -> anyhow::Result<()> {
        let spawns = self.scenario.spawn_positions();
        for (id, p) in (0..self.scenario.robots.count).zip(spawns) {
            self.sim
                .add_robot(id, p)
                .map_err(|e| anyhow!("placing robot {id}: {e}"))?;
        }
        Ok(())
    }

    /// Publish the bodies' ROS 2 topics of the current tick.
    pub(crate) async fn publish_ros2(&mut self) {
        let Some(r) = self.ros2.as_mut() else {
            return;
        };
        let readings = self.sim.readings();
        r.publish(&readings, self.sim.laser_reach(), &self.rejects)
            .await;
    }

    /// The ROS 2 outputs in force at this tick (see [`Ros2Served::outputs`]).
    pub(crate) fn ros2_outputs(&mut self) -> Vec<RobotOutput> {
        let Some(r) = self.ros2.as_ref() else {
            return Vec::new();
        };
        let (outputs, fresh) = r.outputs(self.sim.tick(), Instant::now());
        self.answers_on_time += fresh;
        outputs
    }

    /// Before the first tick: publish the bodies' topics every Δt until every body has a
    /// controller in the ROS graph, for as long as controllers keep coming
    /// ([`JoinWait`]).
    pub(crate) async fn join_ros2(&mut self) {
        let period = Duration::from_secs_f64(self.scenario.dt);
        let began = tokio::time::Instant::now();
        let mut wait = JoinWait::of(&self.scenario);
        info!("waiting for robots: a cmd_vel publisher on every body");
        loop {
            let missing = self
                .ros2
                .as_ref()
                .map(Ros2Served::uncontrolled)
                .unwrap_or_default();
            if missing.is_empty() {
                info!("every body has a controller: starting");
                return;
            }
            let bodies = self.sim.robot_count();
            wait.note(bodies.saturating_sub(missing.len()), began.elapsed());
            if let Some(g) = wait.gave_up(began.elapsed()) {
                warn!(
                    "join timeout: {} of {bodies} bodies have no controller (ids {}): {}; starting without",
                    missing.len(),
                    id_ranges(&missing, MAX_RANGES),
                    wait.why(Some(g)),
                );
                self.irreproducible(format!("{} bodies had no controller", missing.len()));
                break;
            }
            self.publish_ros2().await;
            tokio::select! {
                _ = self.shutdown.recv() => return,
                _ = tokio::time::sleep(period) => {}
            }
            // Drain the native subscribers meanwhile (tokens of the field robots).
            let mut ignored = Vec::new();
            self.drain(&mut ignored).await;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(ns: &str) -> Ros2Args {
        Ros2Args {
            ros2: true,
            domain: 0,
            namespace: ns.into(),
            twist_stamped: false,
        }
    }

    #[test]
    fn each_body_gets_its_own_namespace() {
        assert_eq!(
            args("/robot_{id}").namespace_of(3).ok().as_deref(),
            Some("/robot_3")
        );
        assert_eq!(
            args("tb3_{id}/").namespace_of(0).ok().as_deref(),
            Some("/tb3_0")
        );
        assert_eq!(
            args("/a/r{id}").namespace_of(12).ok().as_deref(),
            Some("/a/r12")
        );
        for bad in ["/robot", "/r {id}", "/r//{id}", "/r*{id}"] {
            assert!(args(bad).namespace_of(1).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_command_is_v_and_omega_of_a_valid_twist_only() {
        let t = fluidswarm_ros2::twist(0.3, -0.5);
        let w = wheels_of(&fluidswarm_ros2::encode(&t), false).expect("valid");
        assert_eq!(
            w,
            Wheels {
                v: 0.3,
                omega: -0.5
            }
        );
        let mut bad = t;
        bad.linear.x = f64::NAN;
        assert!(wheels_of(&fluidswarm_ros2::encode(&bad), false).is_err());
        assert!(wheels_of(&[0, 1, 0, 0, 9], false).is_err());
        // A Twist where a TwistStamped is expected is refused, not misread.
        assert!(wheels_of(&fluidswarm_ros2::encode(&t), true).is_err());
    }

    #[test]
    fn one_credentials_tokens_hold_at_most_the_cap_and_a_departure_makes_room() {
        let mut set = BTreeSet::new();
        let token = |i: usize| format!("@ros2_lv/0/zid{i}/0/11/MP/%/%/%robot_0%cmd_vel/t/h/q");
        for i in 0..MAX_CONTROLLERS {
            assert!(note_controller(&mut set, &token(i), SampleKind::Put));
        }
        // 20 000 more distinct tokens from the same holder: none kept, the set stays.
        for i in MAX_CONTROLLERS..20_000 {
            assert!(!note_controller(&mut set, &token(i), SampleKind::Put));
        }
        assert_eq!(set.len(), MAX_CONTROLLERS);
        // A token held again is no new entry; a gone one makes room for the next.
        assert!(note_controller(&mut set, &token(0), SampleKind::Put));
        assert!(note_controller(&mut set, &token(3), SampleKind::Delete));
        assert!(note_controller(&mut set, &token(20_000), SampleKind::Put));
        assert_eq!(set.len(), MAX_CONTROLLERS);
        assert!(set.contains(&token(20_000)) && !set.contains(&token(3)));
    }

    /// Bodies 0 and 1 in /robot_0 and /robot_1, reading Twist.
    fn cmd_topics() -> CmdTopics {
        (0..2)
            .map(|id| {
                let ns = format!("/robot_{id}");
                let t = topic::<Twist>(format!("{ns}/cmd_vel"), Qos::keep_last(10)).expect("hash");
                (t.name, (id, ns, t.dds_type, t.type_hash))
            })
            .collect()
    }

    /// The token of a cmd_vel publisher of body `body`'s topic, held by node `node` in
    /// namespace `ns` of session `zid`, with QoS chunk `qos`.
    fn cmd_token(zid: &str, ns: &str, node: &str, body: u32, qos: Qos) -> String {
        Entity {
            zid: zid.into(),
            node_id: 0,
            id: 1,
            kind: EntityKind::Publisher,
            node: NodeInfo {
                domain: 0,
                enclave: "/".into(),
                namespace: ns.into(),
                name: node.into(),
            },
            topic: topic::<Twist>(format!("/robot_{body}/cmd_vel"), qos).ok(),
        }
        .token()
        .expect("valid")
    }

    #[test]
    fn a_token_in_another_namespace_controls_no_body_and_the_bodys_own_does() {
        let topics = cmd_topics();
        let (mut c, mut p) = (BTreeMap::new(), PeerLog::default());
        let none: BTreeMap<u32, ()> = BTreeMap::new();
        let q = Qos::keep_last(10);
        // A spare id (or robot 1) declares, in its own namespace, a publisher of body 0's
        // cmd_vel: the ACL lets it, and it proves nothing.
        let spoof = cmd_token("a1", "/robot_1", "spare", 0, q);
        assert_eq!(
            on_token(&topics, &mut c, &mut p, &spoof, SampleKind::Put),
            Ok(vec![])
        );
        assert_eq!(uncontrolled(0..2, &c, &none), vec![0, 1]);
        // Also from the root namespace, where a ROS tool would sit.
        let root = cmd_token("a1", "/", "teleop", 0, q);
        assert!(on_token(&topics, &mut c, &mut p, &root, SampleKind::Put).is_ok());
        assert_eq!(uncontrolled(0..2, &c, &none), vec![0, 1]);
        // Control: body 0's own robot, in /robot_0, controls body 0 and no other.
        let honest = cmd_token("b2", "/robot_0", "fluidswarm_robot_0", 0, q);
        assert!(on_token(&topics, &mut c, &mut p, &honest, SampleKind::Put).is_ok());
        assert_eq!(uncontrolled(0..2, &c, &none), vec![1]);
        // Its token gone, the body is uncontrolled again.
        assert!(on_token(&topics, &mut c, &mut p, &honest, SampleKind::Delete).is_ok());
        assert_eq!(uncontrolled(0..2, &c, &none), vec![0, 1]);
        // A token not of rmw_zenoh's form is refused, not counted.
        let e = on_token(&topics, &mut c, &mut p, "@ros2_lv/0/x", SampleKind::Put);
        assert_eq!(e.map_err(|e| e.kind()), Err("key"));
    }

    #[test]
    fn a_first_valid_command_controls_its_body() {
        let c = BTreeMap::new();
        let mut commands = BTreeMap::new();
        assert_eq!(uncontrolled(0..3, &c, &commands), vec![0, 1, 2]);
        commands.insert(1, ());
        assert_eq!(uncontrolled(0..3, &c, &commands), vec![0, 2]);
    }

    /// The older labelled attachment of publication `seq` of `gid`, by the format.
    fn labelled(seq: i64, gid: [u8; 16]) -> Vec<u8> {
        let mut b = Vec::new();
        for (name, v) in [("sequence_number", seq), ("source_timestamp", 1_000)] {
            b.push(name.len() as u8);
            b.extend(name.as_bytes());
            b.extend(v.to_le_bytes());
        }
        b.push(10);
        b.extend(b"source_gid");
        b.push(16);
        b.extend(gid);
        b
    }

    #[test]
    fn an_old_commanding_peer_is_named_once_by_its_node_and_a_new_one_never() {
        let topics = cmd_topics();
        let (mut c, peers) = (BTreeMap::new(), Mutex::new(PeerLog::default()));
        // A Jazzy 0.2.3 teleop in /robot_0: its token marks it already (volatile spelled).
        let token = cmd_token("c3", "/robot_0", "teleop", 0, Qos::keep_last(10));
        let old_token = token.replace("/::,10:,:,:,,", "/:2:,10:,:,:,,");
        let notes = on_token(
            &topics,
            &mut c,
            &mut lock(&peers),
            &old_token,
            SampleKind::Put,
        )
        .expect("valid");
        let [GraphNote::OldPeer(line)] = &notes[..] else {
            panic!("{notes:?}");
        };
        assert!(
            line.contains("node `teleop`") && line.contains("Kilted"),
            "{line}"
        );
        // Its labelled commands: the same peer by its gid, not named again.
        let gid = fluidswarm_ros2::keys::gid_of_token(&old_token);
        let topic = "/robot_0/cmd_vel";
        for seq in 1..5 {
            let a = labelled(seq, gid);
            assert_eq!(check_attachment(&peers, Some(&a), topic), Ok(None));
        }
        // One whose token did not tell: named on its first labelled command only.
        let other = labelled(1, [5; 16]);
        let line = check_attachment(&peers, Some(&other), topic)
            .expect("valid")
            .expect("named");
        assert!(line.contains("gid 0505") && line.contains(topic), "{line}");
        assert_eq!(check_attachment(&peers, Some(&other), topic), Ok(None));
        // A new peer's commands never are; none without an attachment either.
        let new = Attachment::at(1, Duration::from_secs(1), [6; 16]).encode();
        for _ in 0..3 {
            assert_eq!(check_attachment(&peers, Some(&new), topic), Ok(None));
        }
        assert_eq!(check_attachment(&peers, None, topic), Ok(None));
        // Garbage and a cut old form are refused naming the attachment.
        for bad in [&[1u8, 2, 3][..], &other[..40]] {
            let e = check_attachment(&peers, Some(bad), topic).expect_err("bad");
            assert_eq!(e.kind(), "attachment");
        }
        assert_eq!(lock(&peers).old.named(), 2);
    }

    #[test]
    fn every_served_topic_takes_rmw_zenohs_publisher_options() {
        // The scan's sensor profile: best effort on the wire too, dropped on congestion.
        assert_eq!(
            zenoh_options(sensor_qos().publisher()),
            (ZenohReliability::BestEffort, CongestionControl::Drop)
        );
        // odom, tf, pose: keep last, reliable, and still dropped (only keep-all blocks).
        for depth in [10, 100] {
            assert_eq!(
                zenoh_options(Qos::keep_last(depth).publisher()),
                (ZenohReliability::Reliable, CongestionControl::Drop)
            );
        }
        let keep_all = Qos {
            history: fluidswarm_ros2::keys::History::KeepAll,
            ..Qos::default()
        };
        assert_eq!(
            zenoh_options(keep_all.publisher()),
            (ZenohReliability::Reliable, CongestionControl::Block)
        );
    }

    #[test]
    fn a_field_broadcast_is_taken_only_from_a_body_its_key_names() {
        let keys = Keys::new("r").expect("valid");
        let bodies: BTreeSet<u32> = [0, 1].into();
        let b = |id| {
            ZBytes::from(fluidswarm_protocol::encode(&FieldBroadcast::new(
                id,
                1.0,
                [0.0, 0.0],
                [0.0, 0.0],
                Broadcast {
                    comm_radius: 2.0,
                    mass: 1.0,
                    smoothing_length: 1.0,
                    ..unheard()
                },
            )))
        };
        let got = field_of(&keys, &bodies, &keys.robot_field(1), &b(1));
        assert_eq!(got.map(|f| f.id), Ok(1));
        let kind = |key: &str, p: &ZBytes| {
            field_of(&keys, &bodies, key, p)
                .map(|_| ())
                .map_err(|e| e.0)
        };
        assert_eq!(kind(&keys.robot_field(1), &b(0)), Err("id"));
        assert_eq!(kind(&keys.robot_field(7), &b(7)), Err("unknown"));
        assert_eq!(kind("fluidswarm/r/robot/x/field", &b(0)), Err("key"));
        assert_eq!(
            kind(&keys.robot_field(0), &ZBytes::from(vec![1u8])),
            Err("version")
        );
    }

    #[test]
    fn point_bodies_lockstep_and_resume_are_refused_with_the_reason() {
        let text = |extra: &str| {
            format!(
                "name = \"t\"\nduration = 1.0\ndt = 0.05\nclock = \"realtime\"\n\
                 [world]\nbounds = [0.0, 0.0, 10.0, 10.0]\n\
                 [robots]\ncount = 2\nplacement = {{ kind = \"list\", points = [[1.0, 1.0], [2.0, 2.0]] }}\n{extra}"
            )
        };
        let s = |extra: &str| {
            Scenario::from_toml_str(&text(extra), std::path::Path::new("."), "test", &[])
                .expect("valid")
        };
        let ok = s("model = \"unicycle\"\n");
        assert!(check_scenario(&ok, false).is_ok());
        let e = check_scenario(&s(""), false)
            .expect_err("points")
            .to_string();
        assert!(e.contains("robot 0 is a point"), "{e}");
        assert!(check_scenario(&ok, true).is_err());
        let mut lock = ok.clone();
        lock.clock = ClockMode::Lockstep;
        assert!(check_scenario(&lock, false)
            .expect_err("lockstep")
            .to_string()
            .contains("real time"));
    }
}
