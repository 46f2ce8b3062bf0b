//! rmw_zenoh's key expressions: the data key a topic is published on, the liveliness
//! token that announces a node, publisher or subscription to the ROS graph, the QoS
//! string inside that token, and the entity gid derived from it.
//!
//! Read from ros2/rmw_zenoh, `rmw_zenoh_cpp/src/detail/liveliness_utils.cpp`:
//! `TopicInfo::TopicInfo` (topic key), `Entity::Entity` (token, gid), `qos_to_keyexpr` /
//! `keyexpr_to_qos` (QoS string), `mangle_name`, and `qos.cpp` (the defaults the QoS
//! string leaves out). The token's parts, in order:
//!
//! ```text
//! @ros2_lv/<domain>/<zid>/<nid>/<id>/<NN|MP|MS|SS|SC>/<enclave>/<namespace>/<node>
//!          [/<topic>/<dds type>/<type hash>/<qos>]
//! ```
//!
//! where every name has each '/' replaced by '%' (so "/" becomes "%"), `<zid>` is the
//! zenoh session id as zenoh prints it, `<nid>` the node's id and `<id>` the entity's
//! (a node's token repeats its own id).

use std::fmt;

use crate::error::Ros2Error;

/// First chunk of every liveliness token (`ADMIN_SPACE`).
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// The DDS type name of a ROS type name: `geometry_msgs/msg/Twist` becomes
/// `geometry_msgs::msg::dds_::Twist_` (rmw_zenoh's `type_support_common.cpp`: namespace
/// joined with "::", then "dds_::", the name and "_").
pub fn dds_type_name(ros_type: &str) -> String {
    match ros_type.rsplit_once('/') {
        Some((ns, name)) => format!("{}::dds_::{name}_", ns.replace('/', "::")),
        None => format!("dds_::{ros_type}_"),
    }
}

/// The data key of a topic: `<domain>/<topic without its leading and trailing
/// '/'>/<dds type>/<type hash>` (`TopicInfo::TopicInfo`, `strip_slashes`).
pub fn topic_key(domain: u32, topic: &str, dds_type: &str, type_hash: &str) -> String {
    let stripped = topic.strip_prefix('/').unwrap_or(topic);
    let stripped = stripped.strip_suffix('/').unwrap_or(stripped);
    format!("{domain}/{stripped}/{dds_type}/{type_hash}")
}

/// A zenoh session id as zenoh (and so rmw_zenoh, through `zenoh::Id::to_string`)
/// prints it: the id's bytes read as a little-endian u128, in lowercase hex without
/// leading zeros (uhlc's `ID` Display).
pub fn zid_string(zid: &[u8; 16]) -> String {
    format!("{:x}", u128::from_le_bytes(*zid))
}

/// '/' → '%' (`mangle_name`).
pub fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// '%' → '/' (`demangle_name`).
pub fn demangle(name: &str) -> String {
    name.replace('%', "/")
}

/// The kind of entity a token announces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    Node,
    Publisher,
    Subscription,
    Service,
    Client,
}

impl EntityKind {
    /// The token's entity chunk (`NODE_STR`, `PUB_STR`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            EntityKind::Node => "NN",
            EntityKind::Publisher => "MP",
            EntityKind::Subscription => "MS",
            EntityKind::Service => "SS",
            EntityKind::Client => "SC",
        }
    }

    fn parse(s: &str) -> Option<EntityKind> {
        Some(match s {
            "NN" => EntityKind::Node,
            "MP" => EntityKind::Publisher,
            "MS" => EntityKind::Subscription,
            "SS" => EntityKind::Service,
            "SC" => EntityKind::Client,
            _ => return None,
        })
    }
}

/// rmw's `rmw_qos_reliability_policy_e` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reliability {
    SystemDefault = 0,
    Reliable = 1,
    BestEffort = 2,
    Unknown = 3,
}

/// rmw's `rmw_qos_durability_policy_e` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Durability {
    SystemDefault = 0,
    TransientLocal = 1,
    Volatile = 2,
    Unknown = 3,
}

/// rmw's `rmw_qos_history_policy_e` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum History {
    SystemDefault = 0,
    KeepLast = 1,
    KeepAll = 2,
    Unknown = 3,
}

/// rmw's `rmw_qos_liveliness_policy_e` values (2, manual-by-node, is gone from rmw and
/// from rmw_zenoh's table).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Liveliness {
    SystemDefault = 0,
    Automatic = 1,
    ManualByTopic = 3,
    Unknown = 4,
    BestAvailable = 5,
}

/// An `rmw_time_t`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RmwDuration {
    pub sec: u64,
    pub nsec: u64,
}

impl RmwDuration {
    /// `RMW_DURATION_INFINITE`: {9223372036, 854775807}, i.e. i64::MAX nanoseconds.
    pub const INFINITE: RmwDuration = RmwDuration {
        sec: 9_223_372_036,
        nsec: 854_775_807,
    };
}

/// The QoS a token carries, after rmw_zenoh's `best_available_qos` has replaced the
/// "system default" values by its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub reliability: Reliability,
    pub durability: Durability,
    pub history: History,
    pub depth: u64,
    pub deadline: RmwDuration,
    pub lifespan: RmwDuration,
    pub liveliness: Liveliness,
    pub liveliness_lease: RmwDuration,
}

impl Default for Qos {
    /// rmw_zenoh's defaults (`qos.cpp`): reliable, volatile, keep last 42, infinite
    /// deadline, lifespan and lease, automatic liveliness. The QoS string leaves each
    /// value that equals its default empty.
    fn default() -> Self {
        Qos {
            reliability: Reliability::Reliable,
            durability: Durability::Volatile,
            history: History::KeepLast,
            depth: 42,
            deadline: RmwDuration::INFINITE,
            lifespan: RmwDuration::INFINITE,
            liveliness: Liveliness::Automatic,
            liveliness_lease: RmwDuration::INFINITE,
        }
    }
}

impl Qos {
    /// rclcpp's default profile as rmw_zenoh announces it: keep last `depth`, the rest
    /// rmw_zenoh's defaults (rclcpp's zero durations mean "default", i.e. infinite).
    pub fn keep_last(depth: u64) -> Qos {
        Qos {
            depth,
            ..Qos::default()
        }
    }

    /// The token's QoS chunk (`qos_to_keyexpr`):
    /// `<rel>:<dur>:<hist>,<depth>:<deadline s>,<ns>:<lifespan s>,<ns>:<liveliness>,<lease s>,<ns>`
    /// with every value equal to [`Qos::default`] left empty; the default profile is
    /// `::,:,:,:,,`.
    pub fn to_key(&self) -> String {
        let d = Qos::default();
        let opt = |differs: bool, v: u64| {
            if differs {
                v.to_string()
            } else {
                String::new()
            }
        };
        format!(
            "{}:{}:{},{}:{},{}:{},{}:{},{},{}",
            opt(self.reliability != d.reliability, self.reliability as u64),
            opt(self.durability != d.durability, self.durability as u64),
            opt(self.history != d.history, self.history as u64),
            opt(self.depth != d.depth, self.depth),
            opt(self.deadline.sec != d.deadline.sec, self.deadline.sec),
            opt(self.deadline.nsec != d.deadline.nsec, self.deadline.nsec),
            opt(self.lifespan.sec != d.lifespan.sec, self.lifespan.sec),
            opt(self.lifespan.nsec != d.lifespan.nsec, self.lifespan.nsec),
            opt(self.liveliness != d.liveliness, self.liveliness as u64),
            opt(
                self.liveliness_lease.sec != d.liveliness_lease.sec,
                self.liveliness_lease.sec
            ),
            opt(
                self.liveliness_lease.nsec != d.liveliness_lease.nsec,
                self.liveliness_lease.nsec
            ),
        )
    }

    /// Parse a token's QoS chunk (`keyexpr_to_qos`), an empty value meaning the default.
    /// As rmw_zenoh does, it needs at least 6 ':'-separated parts (and at least 2 or 3
    /// ','-separated values in each) and ignores any after them, so that a field a later
    /// rmw_zenoh appends does not hide its endpoints from us.
    pub fn parse(s: &str) -> Result<Qos, Ros2Error> {
        let bad = |why: &str| Ros2Error::Key(format!("QoS `{s}`: {why}"));
        let parts: Vec<&str> = s.split(':').collect();
        let [rel, dur, hist, deadline, lifespan, live, ..] = parts[..] else {
            return Err(bad(&format!(
                "{} ':'-separated parts, fewer than 6",
                parts.len()
            )));
        };
        let pair = |p: &str, n: usize| -> Result<Vec<String>, Ros2Error> {
            let v: Vec<String> = p.split(',').map(str::to_owned).collect();
            if v.len() >= n {
                Ok(v)
            } else {
                Err(bad(&format!(
                    "`{p}` has fewer than {n} ','-separated values"
                )))
            }
        };
        let num = |p: &str, default: u64| -> Result<u64, Ros2Error> {
            if p.is_empty() {
                Ok(default)
            } else if p.bytes().all(|b| b.is_ascii_digit()) {
                p.parse().map_err(|_| bad(&format!("`{p}` overflows")))
            } else {
                Err(bad(&format!("`{p}` is not a number")))
            }
        };
        let d = Qos::default();
        let hist = pair(hist, 2)?;
        let deadline = pair(deadline, 2)?;
        let lifespan = pair(lifespan, 2)?;
        let live = pair(live, 3)?;
        let enum_of = |p: &str| num(p, u64::MAX);
        let reliability = match enum_of(rel)? {
            u64::MAX => d.reliability,
            0 => Reliability::SystemDefault,
            1 => Reliability::Reliable,
            2 => Reliability::BestEffort,
            3 => Reliability::Unknown,
            v => return Err(bad(&format!("reliability {v}"))),
        };
        let durability = match enum_of(dur)? {
            u64::MAX => d.durability,
            0 => Durability::SystemDefault,
            1 => Durability::TransientLocal,
            2 => Durability::Volatile,
            3 => Durability::Unknown,
            v => return Err(bad(&format!("durability {v}"))),
        };
        let history = match enum_of(&hist[0])? {
            u64::MAX => d.history,
            0 => History::SystemDefault,
            1 => History::KeepLast,
            2 => History::KeepAll,
            3 => History::Unknown,
            v => return Err(bad(&format!("history {v}"))),
        };
        let liveliness = match enum_of(&live[0])? {
            u64::MAX => d.liveliness,
            0 => Liveliness::SystemDefault,
            1 => Liveliness::Automatic,
            3 => Liveliness::ManualByTopic,
            4 => Liveliness::Unknown,
            5 => Liveliness::BestAvailable,
            v => return Err(bad(&format!("liveliness {v}"))),
        };
        Ok(Qos {
            reliability,
            durability,
            history,
            depth: num(&hist[1], d.depth)?,
            deadline: RmwDuration {
                sec: num(&deadline[0], d.deadline.sec)?,
                nsec: num(&deadline[1], d.deadline.nsec)?,
            },
            lifespan: RmwDuration {
                sec: num(&lifespan[0], d.lifespan.sec)?,
                nsec: num(&lifespan[1], d.lifespan.nsec)?,
            },
            liveliness,
            liveliness_lease: RmwDuration {
                sec: num(&live[1], d.liveliness_lease.sec)?,
                nsec: num(&live[2], d.liveliness_lease.nsec)?,
            },
        })
    }
}

/// How a zenoh publisher carries a topic: its reliability.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WireReliability {
    Reliable,
    BestEffort,
}

/// What a zenoh publisher does when the link is congested.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Congestion {
    /// The sample is dropped.
    Drop,
    /// `put` waits until it can go.
    Block,
}

/// The zenoh publisher options of a topic with some QoS ([`Qos::publisher`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PublisherQos {
    pub reliability: WireReliability,
    pub congestion: Congestion,
}

impl Qos {
    /// The zenoh publisher rmw_zenoh declares for this QoS (`PublisherData::make`):
    /// reliable only for reliable QoS, else best effort; it blocks on congestion only
    /// when reliable and keep-all, else drops. "System default" and "unknown" are first
    /// made rmw_zenoh's defaults (reliable, keep last), as its `best_available_qos` does.
    /// Every publisher we declare takes its options from here.
    pub fn publisher(&self) -> PublisherQos {
        let reliable = matches!(
            self.reliability,
            Reliability::Reliable | Reliability::SystemDefault | Reliability::Unknown
        );
        let keep_all = self.history == History::KeepAll;
        PublisherQos {
            reliability: if reliable {
                WireReliability::Reliable
            } else {
                WireReliability::BestEffort
            },
            congestion: if reliable && keep_all {
                Congestion::Block
            } else {
                Congestion::Drop
            },
        }
    }
}

/// Whether a token's QoS chunk spells durability out as volatile (`2`). rmw_zenoh leaves
/// a value that equals its default empty; volatile is the default since rmw_zenoh PR #521
/// (March 2025), before it transient local was. So a writer that spells volatile out is
/// older than that, and older still than the new attachment form (PR #601, April 2025):
/// it cannot read what we publish. The converse does not hold: an empty durability says
/// nothing about the writer's age.
pub fn spells_volatile(qos: &str) -> bool {
    qos.split(':').nth(1) == Some("2")
}

/// The node part of a token (`NodeInfo`). ROS gives an empty namespace and the default
/// enclave as "/".
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    pub domain: u32,
    pub enclave: String,
    pub namespace: String,
    pub name: String,
}

/// The topic part of a publisher's or subscription's token (`TopicInfo`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// Fully qualified, as rcl hands it over: `/cmd_vel`.
    pub name: String,
    /// `geometry_msgs::msg::dds_::Twist_` ([`dds_type_name`]).
    pub dds_type: String,
    /// `RIHS01_<64 hex>` ([`fn@crate::type_hash`]).
    pub type_hash: String,
    pub qos: Qos,
}

impl TopicInfo {
    /// The data key this topic is published on ([`topic_key`]).
    pub fn key(&self, domain: u32) -> String {
        topic_key(domain, &self.name, &self.dds_type, &self.type_hash)
    }
}

/// One entity of the ROS graph, as its liveliness token describes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entity {
    /// [`zid_string`] of the zenoh session.
    pub zid: String,
    /// The node's id within its context.
    pub node_id: u64,
    /// This entity's id (a node's is its own `node_id`).
    pub id: u64,
    pub kind: EntityKind,
    pub node: NodeInfo,
    /// Present for every kind but [`EntityKind::Node`].
    pub topic: Option<TopicInfo>,
}

/// Characters that would change a zenoh key expression's meaning or split a chunk.
fn key_safe(what: &str, v: &str) -> Result<(), Ros2Error> {
    if v.is_empty() {
        return Err(Ros2Error::Key(format!("{what} is empty")));
    }
    if let Some(c) = v
        .chars()
        .find(|c| matches!(c, '*' | '$' | '#' | '?' | '%') || c.is_whitespace())
    {
        return Err(Ros2Error::Key(format!("{what} `{v}` contains {c:?}")));
    }
    Ok(())
}

impl Entity {
    /// A node's entity.
    pub fn node(zid: &str, node_id: u64, node: NodeInfo) -> Entity {
        Entity {
            zid: zid.to_owned(),
            node_id,
            id: node_id,
            kind: EntityKind::Node,
            node,
            topic: None,
        }
    }

    /// The liveliness token (`Entity::Entity`). Refuses what rmw_zenoh would refuse or
    /// turn into a broken key: an empty name, namespace or enclave (an empty chunk ends
    /// rmw_zenoh's token early), a topic on a node or none on a topic entity, and
    /// characters with a meaning in key expressions.
    pub fn token(&self) -> Result<String, Ros2Error> {
        if self.zid.is_empty() || !self.zid.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(Ros2Error::Key(format!("zid `{}` is not hex", self.zid)));
        }
        key_safe("enclave", &self.node.enclave)?;
        key_safe("namespace", &self.node.namespace)?;
        key_safe("node name", &self.node.name)?;
        let mut key = format!(
            "{ADMIN_SPACE}/{}/{}/{}/{}/{}/{}/{}/{}",
            self.node.domain,
            self.zid,
            self.node_id,
            self.id,
            self.kind.as_str(),
            mangle(&self.node.enclave),
            mangle(&self.node.namespace),
            mangle(&self.node.name),
        );
        match (self.kind, &self.topic) {
            (EntityKind::Node, None) => {}
            (EntityKind::Node, Some(_)) => {
                return Err(Ros2Error::Key("a node's token has no topic".into()))
            }
            (_, None) => {
                return Err(Ros2Error::Key(format!(
                    "a {} token needs a topic",
                    self.kind.as_str()
                )))
            }
            (_, Some(t)) => {
                key_safe("topic", &t.name)?;
                key_safe("type", &t.dds_type)?;
                key_safe("type hash", &t.type_hash)?;
                key.push_str(&format!(
                    "/{}/{}/{}/{}",
                    mangle(&t.name),
                    mangle(&t.dds_type),
                    mangle(&t.type_hash),
                    t.qos.to_key()
                ));
            }
        }
        Ok(key)
    }

    /// The entity's 16-byte gid, as rmw_zenoh derives it: XXH3-128 (seed 0) of the
    /// token's bytes, its low 64 bits then its high 64 bits, each in host order
    /// (`memcpy` of `low64`, `high64`) — little endian on every platform ROS 2 Jazzy
    /// ships for. This is the gid a publisher puts in every attachment.
    pub fn gid(&self) -> Result<[u8; 16], Ros2Error> {
        Ok(gid_of_token(&self.token()?))
    }

    /// Parse a liveliness token (`Entity::make(keyexpr)`). Stricter than rmw_zenoh in
    /// that a token with extra chunks is refused.
    pub fn parse(token: &str) -> Result<Entity, Ros2Error> {
        let bad = |why: String| Ros2Error::Key(format!("token `{token}`: {why}"));
        let parts: Vec<&str> = token.split('/').collect();
        if parts.len() != 9 && parts.len() != 13 {
            return Err(bad(format!("{} chunks, not 9 or 13", parts.len())));
        }
        if let Some(i) = parts.iter().position(|p| p.is_empty()) {
            return Err(bad(format!("chunk {i} is empty")));
        }
        if parts[0] != ADMIN_SPACE {
            return Err(bad(format!("admin space `{}`", parts[0])));
        }
        let number = |i: usize, what: &str| -> Result<u64, Ros2Error> {
            let p = parts[i];
            if p.bytes().all(|b| b.is_ascii_digit()) {
                p.parse()
                    .map_err(|_| bad(format!("{what} `{p}` overflows")))
            } else {
                Err(bad(format!("{what} `{p}` is not a number")))
            }
        };
        let domain =
            u32::try_from(number(1, "domain")?).map_err(|_| bad("domain overflows u32".into()))?;
        let zid = parts[2];
        if zid.len() > 32
            || !zid
                .bytes()
                .all(|b| b.is_ascii_hexdigit() && !b.is_ascii_uppercase())
        {
            return Err(bad(format!("zid `{zid}` is not lowercase hex of 16 bytes")));
        }
        let node_id = number(3, "node id")?;
        let id = number(4, "entity id")?;
        let kind =
            EntityKind::parse(parts[5]).ok_or_else(|| bad(format!("kind `{}`", parts[5])))?;
        let node = NodeInfo {
            domain,
            enclave: demangle(parts[6]),
            namespace: demangle(parts[7]),
            name: demangle(parts[8]),
        };
        let topic = match (kind, parts.len()) {
            (EntityKind::Node, 9) => None,
            (EntityKind::Node, _) => return Err(bad("a node's token has topic chunks".into())),
            (_, 13) => Some(TopicInfo {
                name: demangle(parts[9]),
                dds_type: demangle(parts[10]),
                type_hash: demangle(parts[11]),
                qos: Qos::parse(parts[12])?,
            }),
            (k, _) => return Err(bad(format!("a {} token needs topic chunks", k.as_str()))),
        };
        Ok(Entity {
            zid: zid.to_owned(),
            node_id,
            id,
            kind,
            node,
            topic,
        })
    }
}

/// [`Entity::gid`] of a token string.
/// A ROS namespace as given on a command line, normalised as rcl does: "/" for none,
/// else one leading '/' and no trailing one. Its tokens must be [A-Za-z0-9_]: anything
/// else would be refused by ROS or mean something in a key expression.
pub fn normalize_namespace(s: &str) -> Result<String, Ros2Error> {
    let trimmed = s.trim_matches('/');
    if trimmed.is_empty() {
        return Ok("/".into());
    }
    let ok = trimmed
        .split('/')
        .all(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_'));
    if !ok {
        return Err(Ros2Error::Key(format!(
            "namespace `{s}`: ROS names are '/'-separated [A-Za-z0-9_] tokens"
        )));
    }
    Ok(format!("/{trimmed}"))
}

/// The namespace of robot `id` by `template`, which must hold `{id}` (every robot needs
/// its own): `/robot_{id}` → `/robot_3`.
pub fn namespace_for(template: &str, id: u32) -> Result<String, Ros2Error> {
    if !template.contains("{id}") {
        return Err(Ros2Error::Key(format!(
            "namespace template `{template}` must contain {{id}}: every robot needs its own"
        )));
    }
    normalize_namespace(&template.replace("{id}", &id.to_string()))
}

pub fn gid_of_token(token: &str) -> [u8; 16] {
    xxhash_rust::xxh3::xxh3_128(token.as_bytes()).to_le_bytes()
}

impl fmt::Display for EntityKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWIST_HASH: &str =
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a";

    fn node() -> NodeInfo {
        NodeInfo {
            domain: 0,
            enclave: "/".into(),
            namespace: "/".into(),
            name: "robot_3".into(),
        }
    }

    fn publisher() -> Entity {
        Entity {
            zid: "8f3a1c".into(),
            node_id: 0,
            id: 10,
            kind: EntityKind::Publisher,
            node: node(),
            topic: Some(TopicInfo {
                name: "/robot_3/cmd_vel".into(),
                dds_type: dds_type_name("geometry_msgs/msg/Twist"),
                type_hash: TWIST_HASH.into(),
                qos: Qos::keep_last(10),
            }),
        }
    }

    #[test]
    fn dds_names_and_topic_keys() {
        assert_eq!(
            dds_type_name("geometry_msgs/msg/Twist"),
            "geometry_msgs::msg::dds_::Twist_"
        );
        assert_eq!(
            dds_type_name("sensor_msgs/msg/LaserScan"),
            "sensor_msgs::msg::dds_::LaserScan_"
        );
        assert_eq!(
            topic_key(
                0,
                "/cmd_vel",
                "geometry_msgs::msg::dds_::Twist_",
                TWIST_HASH
            ),
            format!("0/cmd_vel/geometry_msgs::msg::dds_::Twist_/{TWIST_HASH}")
        );
        // Inner '/' is kept; a trailing one is stripped like the leading one.
        assert_eq!(
            topic_key(7, "/robot_3/scan/", "T_", "H"),
            "7/robot_3/scan/T_/H"
        );
        assert_eq!(
            publisher().topic.map(|t| t.key(0)),
            Some(format!(
                "0/robot_3/cmd_vel/geometry_msgs::msg::dds_::Twist_/{TWIST_HASH}"
            ))
        );
    }

    #[test]
    fn zid_prints_as_zenoh_does() {
        let mut id = [0u8; 16];
        id[0] = 0x01;
        id[1] = 0x02;
        // Little-endian u128 0x0201, no leading zeros.
        assert_eq!(zid_string(&id), "201");
        let full: [u8; 16] = core::array::from_fn(|i| (i as u8) + 1);
        assert_eq!(zid_string(&full), "100f0e0d0c0b0a090807060504030201");
    }

    #[test]
    fn node_token_form() {
        let t = Entity::node("8f3a1c", 0, node()).token().expect("valid");
        assert_eq!(t, "@ros2_lv/0/8f3a1c/0/0/NN/%/%/robot_3");
        let ns = Entity::node(
            "8f3a1c",
            4,
            NodeInfo {
                namespace: "/swarm/a".into(),
                ..node()
            },
        );
        assert_eq!(
            ns.token().expect("valid"),
            "@ros2_lv/0/8f3a1c/4/4/NN/%/%swarm%a/robot_3"
        );
        assert_eq!(Entity::parse(&ns.token().expect("valid")), Ok(ns));
    }

    #[test]
    fn publisher_token_form_and_round_trip() {
        let p = publisher();
        let t = p.token().expect("valid");
        assert_eq!(
            t,
            format!(
                "@ros2_lv/0/8f3a1c/0/10/MP/%/%/robot_3/%robot_3%cmd_vel/\
                 geometry_msgs::msg::dds_::Twist_/{TWIST_HASH}/::,10:,:,:,,"
            )
        );
        assert_eq!(Entity::parse(&t), Ok(p));
    }

    #[test]
    fn qos_strings() {
        assert_eq!(Qos::default().to_key(), "::,:,:,:,,");
        assert_eq!(Qos::keep_last(10).to_key(), "::,10:,:,:,,");
        let sensor = Qos {
            reliability: Reliability::BestEffort,
            depth: 5,
            ..Qos::default()
        };
        assert_eq!(sensor.to_key(), "2::,5:,:,:,,");
        let odd = Qos {
            durability: Durability::TransientLocal,
            history: History::KeepAll,
            deadline: RmwDuration { sec: 1, nsec: 5 },
            lifespan: RmwDuration {
                sec: 3,
                nsec: RmwDuration::INFINITE.nsec,
            },
            liveliness: Liveliness::ManualByTopic,
            liveliness_lease: RmwDuration { sec: 2, nsec: 0 },
            ..Qos::default()
        };
        assert_eq!(odd.to_key(), ":1:2,:1,5:3,:3,2,0");
        for q in [Qos::default(), Qos::keep_last(10), sensor, odd] {
            assert_eq!(Qos::parse(&q.to_key()), Ok(q));
        }
        for bad in [
            "",
            "::,:,:,:,",
            "::,:,:,:",
            "::,:,:,,",
            "9::,:,:,:,,",
            "::,x:,:,:,,",
            "::,-1:,:,:,,",
        ] {
            assert_eq!(Qos::parse(bad).map_err(|e| e.kind()), Err("key"), "{bad}");
        }
    }

    #[test]
    fn extra_qos_fields_are_ignored_as_rmw_zenoh_ignores_them() {
        let q = Qos::keep_last(10);
        assert_eq!(Qos::parse("::,10:,:,:,,"), Ok(q));
        // A seventh ':'-part (a field a later rmw_zenoh may append), empty or not.
        assert_eq!(Qos::parse("::,10:,:,:,,:7"), Ok(q));
        assert_eq!(Qos::parse("::,10:,:,:,,:"), Ok(q));
        // An extra ','-value in a part.
        assert_eq!(Qos::parse("::,10,3:,:,:,,"), Ok(q));
        // Control: five parts are still refused, naming why.
        let e = Qos::parse("::,10:,:,").expect_err("5 parts");
        assert!(e.to_string().contains("5 ':'-separated parts"), "{e}");
        // A token whose QoS has the extra field parses (controller discovery).
        let mut t = publisher().token().expect("valid");
        t.push_str(":7");
        assert_eq!(Entity::parse(&t), Ok(publisher()));
    }

    #[test]
    fn publisher_options_follow_rmw_zenoh() {
        use Congestion::*;
        use WireReliability::*;
        let with = |reliability, history| Qos {
            reliability,
            history,
            ..Qos::default()
        };
        let cases = [
            (Reliability::Reliable, History::KeepLast, Reliable, Drop),
            (Reliability::Reliable, History::KeepAll, Reliable, Block),
            (Reliability::BestEffort, History::KeepLast, BestEffort, Drop),
            (Reliability::BestEffort, History::KeepAll, BestEffort, Drop),
            (
                Reliability::SystemDefault,
                History::KeepAll,
                Reliable,
                Block,
            ),
            (Reliability::Unknown, History::KeepLast, Reliable, Drop),
            (
                Reliability::Reliable,
                History::SystemDefault,
                Reliable,
                Drop,
            ),
        ];
        for (rel, hist, wire, congestion) in cases {
            assert_eq!(
                with(rel, hist).publisher(),
                PublisherQos {
                    reliability: wire,
                    congestion
                },
                "{rel:?} {hist:?}"
            );
        }
        // The profiles we announce: rclcpp's default (cmd_vel, odom, tf, pose) and the
        // sensor profile (scan).
        assert_eq!(
            Qos::keep_last(10).publisher(),
            PublisherQos {
                reliability: Reliable,
                congestion: Drop
            }
        );
        let sensor = with(Reliability::BestEffort, History::KeepLast);
        assert_eq!(sensor.publisher().reliability, BestEffort);
    }

    #[test]
    fn only_a_durability_spelled_volatile_marks_an_old_writer() {
        // A writer whose default is transient local spells volatile out.
        assert!(spells_volatile("2:2:1,5:,:,:,,"));
        assert!(spells_volatile(":2:,10:,:,:,,"));
        // Ours and every newer writer leave it empty; transient local is spelled 1.
        assert!(!spells_volatile(&Qos::keep_last(10).to_key()));
        assert!(!spells_volatile("2::,5:,:,:,,"));
        assert!(!spells_volatile(":1:,10:,:,:,,"));
        assert!(!spells_volatile(""));
    }

    #[test]
    fn bad_tokens_are_refused_beside_a_good_one() {
        let good = publisher().token().expect("valid");
        assert!(Entity::parse(&good).is_ok());
        let bad = [
            good.replacen("@ros2_lv", "@ros3_lv", 1),
            good.replacen("/MP/", "/XX/", 1),
            good.replacen("/8f3a1c/", "/8F3A1C/", 1),
            good.replacen("/0/10/", "/0/x/", 1),
            good.replacen("/%/%/", "//%/", 1),
            format!("{good}/extra"),
            good.rsplit_once('/')
                .map(|(head, _)| head.to_owned())
                .unwrap_or_default(),
            "@ros2_lv/0/8f3a1c/0/0/NN/%/%/robot_3/%t/T_/H/::,:,:,:,,".into(),
            "@ros2_lv/99999999999/8f3a1c/0/0/NN/%/%/n".into(),
            String::new(),
        ];
        for b in bad {
            assert_eq!(Entity::parse(&b).map_err(|e| e.kind()), Err("key"), "{b}");
        }
    }

    #[test]
    fn the_builder_refuses_what_would_break_a_key() {
        assert!(publisher().token().is_ok());
        let mut e = publisher();
        e.node.enclave.clear();
        assert!(e.token().is_err());
        let mut e = publisher();
        e.topic = None;
        assert!(e.token().is_err());
        let mut e = publisher();
        if let Some(t) = e.topic.as_mut() {
            t.name = "/robot_*/cmd_vel".into();
        }
        assert!(e.token().is_err());
        let mut e = Entity::node("8f3a1c", 0, node());
        e.topic = publisher().topic;
        assert!(e.token().is_err());
        let e = Entity::node("not hex", 0, node());
        assert!(e.token().is_err());
    }

    #[test]
    fn gid_is_xxh3_128_of_the_token_low_half_first() {
        // XXH3-128 of the empty input (seed 0) is 99aa06d3014798d8_6001c324468d497f
        // (xxHash's sanity value); the gid holds the low 64 bits first, little endian.
        assert_eq!(
            gid_of_token(""),
            [
                0x7f, 0x49, 0x8d, 0x46, 0x24, 0xc3, 0x01, 0x60, 0xd8, 0x98, 0x47, 0x01, 0xd3, 0x06,
                0xaa, 0x99
            ]
        );
        let p = publisher();
        let t = p.token().expect("valid");
        assert_eq!(p.gid(), Ok(gid_of_token(&t)));
        // Any chunk of the token changes the gid.
        let mut other = p.clone();
        other.id = 11;
        assert_ne!(other.gid(), p.gid());
    }

    #[test]
    fn namespaces_are_normalised_and_templates_need_the_id() {
        assert_eq!(normalize_namespace("").ok().as_deref(), Some("/"));
        assert_eq!(
            normalize_namespace("tb3_0/").ok().as_deref(),
            Some("/tb3_0")
        );
        assert_eq!(normalize_namespace("/a/b").ok().as_deref(), Some("/a/b"));
        for bad in ["/a b", "/a//b", "/a*", "/a%b"] {
            assert!(normalize_namespace(bad).is_err(), "{bad}");
        }
        assert_eq!(
            namespace_for("/robot_{id}", 3).ok().as_deref(),
            Some("/robot_3")
        );
        assert_eq!(
            namespace_for("x/r{id}/", 12).ok().as_deref(),
            Some("/x/r12")
        );
        assert!(namespace_for("/robot", 1).is_err());
        assert!(namespace_for("/{id}", 1).is_ok());
        assert!(namespace_for("/r {id}", 1).is_err());
    }
}
