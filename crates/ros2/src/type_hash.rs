//! RIHS01 type hashes (REP 2011), the last chunk of every rmw_zenoh topic key: a
//! subscriber only matches a publisher whose key carries the same hash.
//!
//! The rule, from ros2/rosidl `rosidl_generator_type_description/__init__.py`
//! (`serialize_field_type`, `extract_full_type_description`, `calculate_type_hash`):
//!
//! 1. A type's description is `{"type_description": <the type>,
//!    "referenced_type_descriptions": [<every type it reaches, directly or through
//!    others, once each, sorted by type name>]}`.
//! 2. Each type is `{"type_name": "pkg/msg/Name", "fields": [...]}`, fields in the
//!    `.msg` order, each `{"name": ..., "type": {"type_id": ..., "capacity": ...,
//!    "string_capacity": ..., "nested_type_name": ...}}` — `default_value` is removed
//!    before hashing, and constants are not part of a description at all.
//! 3. `type_id` is `FieldType.msg`'s number: the element type's id, plus 48 for a fixed
//!    array, 96 for a bounded and 144 for an unbounded sequence. `capacity` is the
//!    array's size or the sequence's bound (else 0); `nested_type_name` is empty for
//!    primitive fields.
//! 4. The JSON is Python's `json.dumps` with `separators=(', ', ': ')`, no indent, keys
//!    in the order above, ASCII only. RIHS01 is `RIHS01_` + the hex SHA-256 of it.
//!
//! The descriptions below are the Jazzy `.msg` files' fields (common_interfaces,
//! rcl_interfaces, geometry2), written out as data.

use sha2::{Digest, Sha256};

/// `FieldType.msg` ids used by the messages below.
mod id {
    pub const NESTED: u8 = 1;
    pub const INT32: u8 = 6;
    pub const UINT32: u8 = 7;
    pub const FLOAT: u8 = 10;
    pub const DOUBLE: u8 = 11;
    pub const STRING: u8 = 17;
    pub const ARRAY: u8 = 48;
    pub const UNBOUNDED_SEQUENCE: u8 = 144;
}

/// One field of a type description.
#[derive(Debug, Clone, Copy)]
pub struct Field {
    pub name: &'static str,
    pub type_id: u8,
    pub capacity: u64,
    pub string_capacity: u64,
    /// `pkg/msg/Name` of a nested type, else "".
    pub nested_type_name: &'static str,
}

/// One type's own fields, without the types they refer to.
#[derive(Debug, Clone, Copy)]
pub struct TypeDescription {
    pub type_name: &'static str,
    pub fields: &'static [Field],
}

const fn prim(name: &'static str, type_id: u8) -> Field {
    Field {
        name,
        type_id,
        capacity: 0,
        string_capacity: 0,
        nested_type_name: "",
    }
}

const fn nested(name: &'static str, type_name: &'static str) -> Field {
    Field {
        name,
        type_id: id::NESTED,
        capacity: 0,
        string_capacity: 0,
        nested_type_name: type_name,
    }
}

const TIME: &str = "builtin_interfaces/msg/Time";
const HEADER: &str = "std_msgs/msg/Header";
const VECTOR3: &str = "geometry_msgs/msg/Vector3";
const POINT: &str = "geometry_msgs/msg/Point";
const QUATERNION: &str = "geometry_msgs/msg/Quaternion";
const POSE: &str = "geometry_msgs/msg/Pose";
const TWIST: &str = "geometry_msgs/msg/Twist";
const POSE_COV: &str = "geometry_msgs/msg/PoseWithCovariance";
const TWIST_COV: &str = "geometry_msgs/msg/TwistWithCovariance";
const TRANSFORM: &str = "geometry_msgs/msg/Transform";
const TRANSFORM_STAMPED: &str = "geometry_msgs/msg/TransformStamped";

const XYZ: [Field; 3] = [
    prim("x", id::DOUBLE),
    prim("y", id::DOUBLE),
    prim("z", id::DOUBLE),
];

const COVARIANCE: Field = Field {
    name: "covariance",
    type_id: id::DOUBLE + id::ARRAY,
    capacity: 36,
    string_capacity: 0,
    nested_type_name: "",
};

/// Every type description the crate knows.
pub const TYPES: &[TypeDescription] = &[
    TypeDescription {
        type_name: TIME,
        fields: &[prim("sec", id::INT32), prim("nanosec", id::UINT32)],
    },
    TypeDescription {
        type_name: HEADER,
        fields: &[nested("stamp", TIME), prim("frame_id", id::STRING)],
    },
    TypeDescription {
        type_name: VECTOR3,
        fields: &XYZ,
    },
    TypeDescription {
        type_name: POINT,
        fields: &XYZ,
    },
    TypeDescription {
        type_name: QUATERNION,
        fields: &[
            prim("x", id::DOUBLE),
            prim("y", id::DOUBLE),
            prim("z", id::DOUBLE),
            prim("w", id::DOUBLE),
        ],
    },
    TypeDescription {
        type_name: POSE,
        fields: &[nested("position", POINT), nested("orientation", QUATERNION)],
    },
    TypeDescription {
        type_name: TWIST,
        fields: &[nested("linear", VECTOR3), nested("angular", VECTOR3)],
    },
    TypeDescription {
        type_name: "geometry_msgs/msg/TwistStamped",
        fields: &[nested("header", HEADER), nested("twist", TWIST)],
    },
    TypeDescription {
        type_name: "geometry_msgs/msg/PoseStamped",
        fields: &[nested("header", HEADER), nested("pose", POSE)],
    },
    TypeDescription {
        type_name: POSE_COV,
        fields: &[nested("pose", POSE), COVARIANCE],
    },
    TypeDescription {
        type_name: TWIST_COV,
        fields: &[nested("twist", TWIST), COVARIANCE],
    },
    TypeDescription {
        type_name: "nav_msgs/msg/Odometry",
        fields: &[
            nested("header", HEADER),
            prim("child_frame_id", id::STRING),
            nested("pose", POSE_COV),
            nested("twist", TWIST_COV),
        ],
    },
    TypeDescription {
        type_name: TRANSFORM,
        fields: &[
            nested("translation", VECTOR3),
            nested("rotation", QUATERNION),
        ],
    },
    TypeDescription {
        type_name: TRANSFORM_STAMPED,
        fields: &[
            nested("header", HEADER),
            prim("child_frame_id", id::STRING),
            nested("transform", TRANSFORM),
        ],
    },
    TypeDescription {
        type_name: "tf2_msgs/msg/TFMessage",
        fields: &[Field {
            name: "transforms",
            type_id: id::NESTED + id::UNBOUNDED_SEQUENCE,
            capacity: 0,
            string_capacity: 0,
            nested_type_name: TRANSFORM_STAMPED,
        }],
    },
    TypeDescription {
        type_name: "sensor_msgs/msg/LaserScan",
        fields: &[
            nested("header", HEADER),
            prim("angle_min", id::FLOAT),
            prim("angle_max", id::FLOAT),
            prim("angle_increment", id::FLOAT),
            prim("time_increment", id::FLOAT),
            prim("scan_time", id::FLOAT),
            prim("range_min", id::FLOAT),
            prim("range_max", id::FLOAT),
            prim("ranges", id::FLOAT + id::UNBOUNDED_SEQUENCE),
            prim("intensities", id::FLOAT + id::UNBOUNDED_SEQUENCE),
        ],
    },
];

fn find(type_name: &str) -> Option<&'static TypeDescription> {
    TYPES.iter().find(|t| t.type_name == type_name)
}

/// JSON string literal as Python's `json.dumps(ensure_ascii=True)` writes it.
fn json_str(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 || !c.is_ascii() => {
                let mut buf = [0u16; 2];
                for unit in c.encode_utf16(&mut buf) {
                    out.push_str(&format!("\\u{unit:04x}"));
                }
            }
            c => out.push(c),
        }
    }
    out.push('"');
}

fn json_type(out: &mut String, t: &TypeDescription) {
    out.push_str("{\"type_name\": ");
    json_str(out, t.type_name);
    out.push_str(", \"fields\": [");
    for (i, f) in t.fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        out.push_str("{\"name\": ");
        json_str(out, f.name);
        out.push_str(&format!(
            ", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \
             \"nested_type_name\": ",
            f.type_id, f.capacity, f.string_capacity
        ));
        json_str(out, f.nested_type_name);
        out.push_str("}}");
    }
    out.push_str("]}");
}

/// The canonical JSON that is hashed (step 1–4 above), or `None` for a type (or a
/// referenced type) the crate has no description of.
pub fn hashable_json(type_name: &str) -> Option<String> {
    let top = find(type_name)?;
    // Every type reached, once, sorted by name (a BTreeSet is both).
    let mut seen = std::collections::BTreeSet::new();
    let mut queue: Vec<&str> = top.fields.iter().map(|f| f.nested_type_name).collect();
    while let Some(name) = queue.pop() {
        if name.is_empty() || !seen.insert(name) {
            continue;
        }
        queue.extend(find(name)?.fields.iter().map(|f| f.nested_type_name));
    }
    let mut out = String::from("{\"type_description\": ");
    json_type(&mut out, top);
    out.push_str(", \"referenced_type_descriptions\": [");
    for (i, name) in seen.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        json_type(&mut out, find(name)?);
    }
    out.push_str("]}");
    Some(out)
}

/// `RIHS01_<64 hex>` of a type the crate describes ([`TYPES`]).
pub fn type_hash(type_name: &str) -> Option<String> {
    let digest = Sha256::digest(hashable_json(type_name)?.as_bytes());
    let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
    Some(format!("RIHS01_{hex}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::*;

    /// RIHS01 hashes ROS 2 Jazzy publishes, as rosidl_generator_c writes them into each
    /// type's `detail/<name>__struct.h` (`<pkg>__msg__<Name>__TYPE_HASH`); the copies read
    /// are the Jazzy builds vendored by micro-ROS (micro-ROS/micro_ros_arduino
    /// `src/geometry_msgs/msg/detail/twist__struct.h` and its siblings). The same six
    /// values are what rosbags 0.11's `get_typestore(Stores.ROS2_JAZZY).hash_rihs01`
    /// gives, and Twist's is the one in public rmw_zenoh keys
    /// (`0/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45…8d2a`).
    const PUBLISHED: [(&str, &str); 6] = [
        (
            "geometry_msgs/msg/Twist",
            "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
        ),
        (
            "geometry_msgs/msg/TwistStamped",
            "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
        ),
        (
            "nav_msgs/msg/Odometry",
            "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
        ),
        (
            "sensor_msgs/msg/LaserScan",
            "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828",
        ),
        (
            "geometry_msgs/msg/PoseStamped",
            "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
        ),
        (
            "tf2_msgs/msg/TFMessage",
            "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
        ),
    ];

    #[test]
    fn computed_hashes_match_the_published_ones() {
        for (name, published) in PUBLISHED {
            assert_eq!(type_hash(name).as_deref(), Some(published), "{name}");
        }
        // Control: a description one field off hashes to something else.
        let json = hashable_json("geometry_msgs/msg/Twist").unwrap_or_default();
        let tweaked = json.replacen("\"angular\"", "\"angulr\"", 1);
        assert_ne!(json, tweaked);
        let hex: String = Sha256::digest(tweaked.as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_ne!(format!("RIHS01_{hex}"), PUBLISHED[0].1);
    }

    #[test]
    fn the_hashed_json_has_python_separators_and_sorted_references() {
        let json = hashable_json("geometry_msgs/msg/TwistStamped").unwrap_or_default();
        assert!(json.starts_with(
            "{\"type_description\": {\"type_name\": \"geometry_msgs/msg/TwistStamped\", \
             \"fields\": [{\"name\": \"header\", \"type\": {\"type_id\": 1, \"capacity\": 0, \
             \"string_capacity\": 0, \"nested_type_name\": \"std_msgs/msg/Header\"}}"
        ));
        let order: Vec<usize> = [
            "\"type_name\": \"builtin_interfaces/msg/Time\"",
            "\"type_name\": \"geometry_msgs/msg/Twist\"",
            "\"type_name\": \"geometry_msgs/msg/Vector3\"",
            "\"type_name\": \"std_msgs/msg/Header\"",
        ]
        .iter()
        .map(|s| json.find(s).unwrap_or(usize::MAX))
        .collect();
        assert!(order.windows(2).all(|w| w[0] < w[1]), "{order:?}");
        assert!(!json.contains("default_value"));
    }

    #[test]
    fn every_message_type_has_a_description_and_unknown_types_none() {
        for name in [
            Twist::TYPE_NAME,
            TwistStamped::TYPE_NAME,
            PoseStamped::TYPE_NAME,
            Odometry::TYPE_NAME,
            LaserScan::TYPE_NAME,
            TFMessage::TYPE_NAME,
        ] {
            assert!(type_hash(name).is_some(), "{name}");
        }
        assert_eq!(type_hash("std_msgs/msg/String"), None);
    }

    #[test]
    fn json_strings_escape_as_python_does() {
        let mut s = String::new();
        json_str(&mut s, "a\"b\\c\u{e9}\u{1f600}");
        assert_eq!(s, "\"a\\\"b\\\\c\\u00e9\\ud83d\\ude00\"");
    }
}
