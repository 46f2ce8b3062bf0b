//! # fluidswarm-ros2 — the wire layer between robot-node and ROS 2 robots on rmw_zenoh
//!
//! A ROS 2 Jazzy robot running `rmw_zenoh_cpp` is a zenoh peer like any robot-node, so
//! robot-node can drive it directly on the zenoh bus once it speaks rmw_zenoh's wire
//! format. This crate is that format and nothing else: pure, no zenoh, no I/O, no
//! clock, so it can be tested byte by byte. The process around it declares the keys and
//! tokens and moves the bytes.
//!
//! - [`msg`]: the messages (Twist, TwistStamped, PoseStamped, Odometry, LaserScan,
//!   TFMessage and what they hold), with [`encode`] / [`decode`] in CDR behind the
//!   4-byte encapsulation header; [`decode`] validates before anyone sees a value.
//! - [`keys`]: the data key of a topic, `<domain>/<topic>/<dds type>/<RIHS01 hash>`, the
//!   liveliness token `@ros2_lv/<domain>/<zid>/<nid>/<id>/<kind>/<enclave>/<ns>/<node>
//!   [/<topic>/<type>/<hash>/<qos>]` (builder and parser), and the entity gid
//!   (XXH3-128 of the token).
//! - [`attachment`]: sequence number, source timestamp and gid of each publication, in
//!   zenoh-ext's serializer format (33 bytes; the older labelled form read too).
//! - [`peers`]: an old rmw_zenoh peer told from its attachments or tokens, named once.
//! - [`mod@type_hash`]: RIHS01 hashes computed from type descriptions held as data.
//! - [`convert`]: scan → world-frame obstacle points within R_s, Odometry → planar
//!   state, (v, ω) → Twist.
//!
//! ## How rmw_zenoh maps ROS 2 onto zenoh
//!
//! A publisher on `/cmd_vel` of `geometry_msgs/msg/Twist` in domain 0 puts CDR payloads
//! on `0/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45…8d2a`, each with an
//! attachment, and holds a liveliness token
//! `@ros2_lv/0/<zid>/<nid>/<id>/MP/%/%/<node>/%cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_…/<qos>`
//! for as long as it exists; a subscription's token says `MS`, a node's stops after the
//! node name. ROS tools (`ros2 topic list`, `ros2 node list`) build the graph from these
//! tokens alone, and a subscriber matches only keys with its own type hash.
//! docs/protocol.md ("ROS 2 keys (rmw_zenoh)") lists the forms with examples.
//!
//! The sources read for each form are named in the module that implements it
//! (ros2/rmw_zenoh `liveliness_utils.cpp`, `attachment_helpers.cpp`,
//! `rmw_publisher_data.cpp`, `qos.cpp`; eclipse-zenoh `zenoh-ext` serialization;
//! ros2/rosidl `rosidl_generator_type_description`).

pub mod attachment;
mod cdr;
pub mod convert;
mod error;
pub mod keys;
pub mod msg;
pub mod peers;
pub mod type_hash;

#[cfg(test)]
mod golden;

pub use attachment::{Attachment, AttachmentFormat, ATTACHMENT_LEN};
pub use cdr::{decode, encode, CDR_BE, CDR_LE, MAX_PAYLOAD_BYTES};
pub use convert::{odometry_state, scan_obstacles, twist, PlanarState, Pose2};
pub use error::Ros2Error;
pub use keys::{
    dds_type_name, namespace_for, normalize_namespace, topic_key, zid_string, Entity, EntityKind,
    NodeInfo, PublisherQos, Qos, TopicInfo,
};
pub use msg::{
    Header, LaserScan, Odometry, PoseStamped, Ros2Message, TFMessage, Time, Twist, TwistStamped,
    MAX_FRAME_ID_BYTES, MAX_SCAN_BEAMS, MAX_TRANSFORMS,
};
pub use peers::{OldPeers, Peer, WORKING_VERSIONS};
pub use type_hash::type_hash;

/// The full [`TopicInfo`] of a topic of message type `M`: its DDS name and computed
/// type hash filled in.
pub fn topic_info<M: Ros2Message>(name: &str, qos: Qos) -> Option<TopicInfo> {
    Some(TopicInfo {
        name: name.to_owned(),
        dds_type: M::dds_type_name(),
        type_hash: type_hash(M::TYPE_NAME)?,
        qos,
    })
}
