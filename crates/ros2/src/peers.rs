//! Telling an old rmw_zenoh peer, and saying so once.
//!
//! We send the positional attachment ([`crate::attachment`]); rmw_zenoh before PR #601
//! throws on it inside its subscriber callback and the process aborts. We cannot prevent
//! that, so each process that serves or drives ROS 2 topics notes what it sees of a
//! peer and names every old one in its log, once, with the versions that work:
//!
//! 1. a publication whose attachment has the labelled form (the peer publishes to us);
//! 2. a liveliness token whose QoS spells durability out as volatile
//!    ([`crate::keys::spells_volatile`]): its writer's default is still transient local,
//!    so it predates even the durability change, and subscribing to our topics will
//!    crash it. An empty durability tells nothing, so a subscriber on transient local or
//!    a release between the two changes (March–April 2025) is seen by 1 only.
//!
//! [`OldPeers`] is the pure part: it takes what was seen and answers whether to log,
//! and the message; the processes only feed it.

use std::collections::BTreeSet;
use std::fmt;

use crate::attachment::AttachmentFormat;
use crate::keys::{spells_volatile, Entity};

/// The rmw_zenoh releases that read the attachment we send.
pub const WORKING_VERSIONS: &str = "rmw_zenoh_cpp ≥ 0.6 (Kilted), Jazzy ≥ 0.2.4, rolling ≥ 0.6";

/// Most old peers named; past this each further one is only counted (a peer can make up
/// any number of gids and node names).
pub const MAX_NAMED: usize = 256;

/// What is known of a peer: from an attachment its gid (and the topic), from a token its
/// zenoh id, node and namespace.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Peer {
    pub gid: Option<[u8; 16]>,
    pub zid: Option<String>,
    pub namespace: Option<String>,
    pub node: Option<String>,
    /// The topic it was seen on.
    pub topic: Option<String>,
}

impl Peer {
    /// The peer of a publication with this attachment gid on `topic`.
    pub fn of_gid(gid: [u8; 16], topic: &str) -> Peer {
        Peer {
            gid: Some(gid),
            topic: Some(topic.to_owned()),
            ..Peer::default()
        }
    }

    /// The peer that holds the token of `e`, and `gid` if it is the entity's own.
    pub fn of_entity(e: &Entity, gid: Option<[u8; 16]>) -> Peer {
        Peer {
            gid,
            zid: Some(e.zid.clone()),
            namespace: Some(e.node.namespace.clone()),
            node: Some(e.node.name.clone()),
            topic: e.topic.as_ref().map(|t| t.name.clone()),
        }
    }

    /// Who it is, for the once-only rule: its node (zenoh id, namespace and name) if
    /// known, else its gid. Topics are left out: one node is one peer on all of them.
    fn identity(&self) -> String {
        match (&self.zid, &self.namespace, &self.node) {
            (Some(z), Some(ns), Some(n)) => format!("node {z}/{ns}/{n}"),
            _ => format!("gid {}", self.gid.map(hex).unwrap_or_default()),
        }
    }
}

fn hex(gid: [u8; 16]) -> String {
    gid.iter().map(|b| format!("{b:02x}")).collect()
}

impl fmt::Display for Peer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        if let Some(n) = &self.node {
            parts.push(format!("node `{n}`"));
        }
        if let Some(ns) = &self.namespace {
            parts.push(format!("namespace `{ns}`"));
        }
        if let Some(z) = &self.zid {
            parts.push(format!("zenoh id {z}"));
        }
        if let Some(g) = self.gid {
            parts.push(format!("gid {}", hex(g)));
        }
        if let Some(t) = &self.topic {
            parts.push(format!("on `{t}`"));
        }
        f.write_str(&parts.join(", "))
    }
}

/// Why a peer is taken for an old rmw_zenoh.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Evidence {
    /// It published with the labelled attachment.
    LabelledAttachment,
    /// Its token spells volatile durability out.
    VolatileSpelledOut,
}

impl fmt::Display for Evidence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Evidence::LabelledAttachment => "it publishes the older labelled attachment",
            Evidence::VolatileSpelledOut => {
                "its liveliness token spells volatile durability out (transient local is its default)"
            }
        })
    }
}

/// The old peers seen so far.
#[derive(Debug, Clone, Default)]
pub struct OldPeers {
    named: BTreeSet<String>,
    unnamed: u64,
}

impl OldPeers {
    pub fn new() -> OldPeers {
        OldPeers::default()
    }

    /// A publication from `peer` with an attachment of `format`: the line to log if
    /// this is the first sign that `peer` is old, else `None`.
    pub fn attachment(&mut self, format: AttachmentFormat, peer: &Peer) -> Option<String> {
        match format {
            AttachmentFormat::Positional => None,
            AttachmentFormat::Labelled => self.first(peer, Evidence::LabelledAttachment),
        }
    }

    /// A liveliness token `e` appeared whose QoS chunk is `qos` (the token's last
    /// chunk): the line to log if it marks its holder as old for the first time.
    pub fn token(&mut self, e: &Entity, qos: &str) -> Option<String> {
        if e.topic.is_none() || !spells_volatile(qos) {
            return None;
        }
        self.first(
            &Peer::of_entity(e, e.gid().ok()),
            Evidence::VolatileSpelledOut,
        )
    }

    /// Sightings of old peers past [`MAX_NAMED`], counted and not named.
    pub fn unnamed(&self) -> u64 {
        self.unnamed
    }

    /// How many old peers have been named.
    pub fn named(&self) -> usize {
        self.named.len()
    }

    fn first(&mut self, peer: &Peer, why: Evidence) -> Option<String> {
        let id = peer.identity();
        if self.named.contains(&id) {
            return None;
        }
        if self.named.len() >= MAX_NAMED {
            self.unnamed += 1;
            return (self.unnamed == 1).then(|| {
                format!("more old rmw_zenoh peers than the {MAX_NAMED} named: not named further")
            });
        }
        self.named.insert(id);
        Some(format!(
            "old rmw_zenoh peer ({peer}): {why}. It cannot read the attachment we send and \
             aborts on our first sample if it subscribes to us; upgrade it to {WORKING_VERSIONS}"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keys::{EntityKind, NodeInfo, Qos, Reliability, TopicInfo};

    fn entity(ns: &str, qos: Qos) -> Entity {
        Entity {
            zid: "8f3a1c".into(),
            node_id: 0,
            id: 3,
            kind: EntityKind::Subscription,
            node: NodeInfo {
                domain: 0,
                enclave: "/".into(),
                namespace: ns.into(),
                name: "listener".into(),
            },
            topic: Some(TopicInfo {
                name: format!("{ns}/scan"),
                dds_type: "sensor_msgs::msg::dds_::LaserScan_".into(),
                type_hash: "RIHS01_00".into(),
                qos,
            }),
        }
    }

    #[test]
    fn an_old_publisher_is_named_once_and_a_new_one_never() {
        let mut seen = OldPeers::new();
        let old = Peer::of_gid([7; 16], "/robot_0/cmd_vel");
        let first = seen
            .attachment(AttachmentFormat::Labelled, &old)
            .expect("first sight is logged");
        assert!(first.contains("gid 0707"), "{first}");
        assert!(first.contains("/robot_0/cmd_vel"), "{first}");
        assert!(first.contains(WORKING_VERSIONS), "{first}");
        for _ in 0..100 {
            assert_eq!(seen.attachment(AttachmentFormat::Labelled, &old), None);
        }
        // The same gid on another topic is the same peer.
        let elsewhere = Peer::of_gid([7; 16], "/robot_1/cmd_vel");
        assert_eq!(
            seen.attachment(AttachmentFormat::Labelled, &elsewhere),
            None
        );
        // A new peer is never named, however often it publishes.
        let new = Peer::of_gid([8; 16], "/robot_0/cmd_vel");
        for _ in 0..100 {
            assert_eq!(seen.attachment(AttachmentFormat::Positional, &new), None);
        }
        // Control: a second old peer is named too.
        let other = Peer::of_gid([9; 16], "/robot_0/cmd_vel");
        assert!(seen
            .attachment(AttachmentFormat::Labelled, &other)
            .is_some());
        assert_eq!(seen.named(), 2);
    }

    #[test]
    fn a_token_spelling_volatile_names_its_node_once_and_ours_never() {
        let mut seen = OldPeers::new();
        let sensor = Qos {
            reliability: Reliability::BestEffort,
            depth: 5,
            ..Qos::default()
        };
        // What our Qos writes (volatile left empty) is no mark.
        let ours = entity("/robot_0", sensor);
        assert_eq!(seen.token(&ours, &sensor.to_key()), None);
        // The same subscription as rmw_zenoh 0.3.0 writes it: "2:2:,5:,:,:,,".
        let line = seen
            .token(&ours, "2:2:,5:,:,:,,")
            .expect("an old subscriber is logged");
        assert!(line.contains("node `listener`"), "{line}");
        assert!(line.contains("namespace `/robot_0`"), "{line}");
        assert!(line.contains("zenoh id 8f3a1c"), "{line}");
        assert!(line.contains("Jazzy ≥ 0.2.4"), "{line}");
        assert_eq!(seen.token(&ours, "2:2:,5:,:,:,,"), None);
        // The node's labelled attachments, matched to it by gid, are the same peer.
        let by_gid = Peer::of_entity(&ours, ours.gid().ok());
        assert_eq!(seen.attachment(AttachmentFormat::Labelled, &by_gid), None);
        // A node token has no QoS: never a mark.
        let mut node = ours.clone();
        node.kind = EntityKind::Node;
        node.topic = None;
        assert_eq!(seen.token(&node, "2:2:,5:,:,:,,"), None);
    }

    #[test]
    fn past_the_cap_peers_are_counted_and_the_overflow_said_once() {
        let mut seen = OldPeers::new();
        for i in 0..MAX_NAMED {
            let mut gid = [0u8; 16];
            gid[..8].copy_from_slice(&(i as u64).to_le_bytes());
            let p = Peer::of_gid(gid, "/t");
            assert!(seen.attachment(AttachmentFormat::Labelled, &p).is_some());
        }
        let more = |i: u64| Peer::of_gid([0xee; 16].map(|b: u8| b ^ (i as u8)), "/t");
        let said = seen
            .attachment(AttachmentFormat::Labelled, &more(0))
            .expect("the overflow is said");
        assert!(said.contains("not named further"), "{said}");
        assert_eq!(seen.attachment(AttachmentFormat::Labelled, &more(1)), None);
        assert_eq!((seen.named(), seen.unnamed()), (MAX_NAMED, 2));
    }
}
