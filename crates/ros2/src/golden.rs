//! Golden bytes from a real rmw_zenoh_cpp: `tests/fixtures/rmw_zenoh/golden.json`, written
//! by `tools/ros2-real/capture.py` (rclpy on rmw_zenoh_cpp, recorded by an eclipse-zenoh
//! listener). Every token must parse and be built again to the same string, every
//! attachment must decode with the gid of its publisher's token and sequence numbers from
//! 1, and every payload must decode to the message capture.py published, which
//! [`encode`] must turn back into the same bytes. `FLUIDSWARM_GOLDEN=FILE` checks another
//! capture (tools/ros2-real/check does, on a fresh one).

use std::path::PathBuf;

use serde_json::Value;

use crate::keys::{Durability, History, Reliability};
use crate::msg::{
    Covariance, Point, Pose, PoseWithCovariance, Quaternion, TwistWithCovariance, Vector3,
};
use crate::{
    decode, encode, Attachment, AttachmentFormat, Entity, EntityKind, Header, LaserScan, Odometry,
    PoseStamped, Ros2Message, Time, Twist, TwistStamped,
};

/// capture.py's `STAMP`.
const STAMP: Time = Time {
    sec: 1_766_534_400,
    nanosec: 123_456_789,
};

fn header(frame: &str) -> Header {
    Header {
        stamp: STAMP,
        frame_id: frame.into(),
    }
}

fn twist(vx: f64, wz: f64) -> Twist {
    Twist {
        linear: Vector3 {
            x: vx,
            y: -0.0,
            z: 0.0,
        },
        angular: Vector3 {
            x: 0.0,
            y: 0.0,
            z: wz,
        },
    }
}

fn diagonal(f: impl Fn(usize) -> f64) -> Covariance {
    Covariance(std::array::from_fn(|i| if i % 7 == 0 { f(i) } else { 0.0 }))
}

/// capture.py's `messages()`, built here with crates/ros2.
fn odom() -> Odometry {
    Odometry {
        header: header("odom"),
        child_frame_id: "base_link".into(),
        pose: PoseWithCovariance {
            pose: Pose {
                position: Point {
                    x: 1.5,
                    y: -2.25,
                    z: 0.0,
                },
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.6,
                    w: 0.8,
                },
            },
            covariance: diagonal(|i| 0.01 * (i + 1) as f64),
        },
        twist: TwistWithCovariance {
            twist: twist(0.3, -0.2),
            covariance: diagonal(|_| 1e-3),
        },
    }
}

fn scan() -> LaserScan {
    let inc = std::f64::consts::TAU / 36.0;
    LaserScan {
        header: header("base_scan"),
        angle_min: 0.0,
        angle_max: (inc * 35.0) as f32,
        angle_increment: inc as f32,
        time_increment: 0.0,
        scan_time: 0.05,
        range_min: 0.05,
        range_max: 3.5,
        ranges: (0..36)
            .map(|i| {
                if i % 3 != 0 {
                    f32::INFINITY
                } else {
                    (0.5 + 0.1 * i as f64) as f32
                }
            })
            .collect(),
        intensities: vec![],
    }
}

fn scan_intensities() -> LaserScan {
    LaserScan {
        header: header("laser"),
        angle_min: -1.5,
        angle_max: 1.5,
        angle_increment: 1.0,
        time_increment: 0.0,
        scan_time: 0.1,
        range_min: 0.1,
        range_max: 10.0,
        ranges: vec![1.0, 2.5, f32::INFINITY, 0.25],
        intensities: vec![100.0, 50.0, 0.0, 7.5],
    }
}

fn pose() -> PoseStamped {
    PoseStamped {
        header: header("map"),
        pose: Pose {
            position: Point {
                x: 3.0,
                y: 4.0,
                z: 0.0,
            },
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: -0.28,
                w: 0.96,
            },
        },
    }
}

/// The capture of an rmw_zenoh_cpp of the current attachment (`golden.json`,
/// `FLUIDSWARM_GOLDEN`).
fn fixture() -> Value {
    capture("FLUIDSWARM_GOLDEN", "golden.json")
}

/// The capture of one of the older labelled attachment (`labelled.json`,
/// `FLUIDSWARM_GOLDEN_LABELLED`).
fn labelled_fixture() -> Value {
    capture("FLUIDSWARM_GOLDEN_LABELLED", "labelled.json")
}

fn capture(var: &str, file: &str) -> Value {
    let path = std::env::var_os(var).map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../tests/fixtures/rmw_zenoh")
            .join(file)
    });
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (tools/ros2-real/check --capture writes it)",
            path.display()
        )
    });
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn hex(s: &str) -> Vec<u8> {
    assert!(s.len().is_multiple_of(2), "odd hex length");
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex"))
        .collect()
}

fn token_strings(f: &Value) -> Vec<&str> {
    let all: Vec<&str> = f["tokens"]
        .as_array()
        .expect("tokens")
        .iter()
        .map(|t| t.as_str().expect("a token is a string"))
        .collect();
    assert!(!all.is_empty(), "no tokens in the capture");
    all
}

/// The capture's tokens, parsed. A `current` rmw_zenoh's must be built again to the
/// same string; an old one's QoS chunks spell out what its other defaults leave empty.
fn tokens(f: &Value, current: bool) -> Vec<Entity> {
    token_strings(f)
        .into_iter()
        .map(|t| {
            let e = Entity::parse(t).unwrap_or_else(|err| panic!("{t}: {err}"));
            if current {
                assert_eq!(e.token().expect("builds").as_str(), t, "rebuilt token");
            }
            e
        })
        .collect()
}

/// The topic's publisher entity among the capture's tokens.
fn publisher<'a>(tokens: &'a [Entity], topic: &str) -> &'a Entity {
    tokens
        .iter()
        .find(|e| {
            e.kind == EntityKind::Publisher && e.topic.as_ref().is_some_and(|t| t.name == topic)
        })
        .unwrap_or_else(|| panic!("no publisher token on {topic}"))
}

/// The samples on `topic`, in the order published: (attachment, payload).
fn samples(f: &Value, topic: &str, form: AttachmentFormat) -> Vec<(Attachment, Vec<u8>)> {
    let chunk = format!("/{}/", topic.trim_start_matches('/'));
    let mut got: Vec<(Attachment, Vec<u8>)> = f["samples"]
        .as_array()
        .expect("samples")
        .iter()
        .filter(|s| {
            let key = s["key"].as_str().unwrap_or_default();
            // `<domain>/<topic>/<type>/<hash>`: the topic is everything between the
            // domain and the type's two chunks.
            let mut parts: Vec<&str> = key.split('/').collect();
            parts.truncate(parts.len().saturating_sub(2));
            format!("/{}/", parts.get(1..).unwrap_or_default().join("/")) == chunk
        })
        .map(|s| {
            let bytes = hex(s["attachment"]
                .as_str()
                .expect("every sample has an attachment"));
            let (a, got_form) = Attachment::decode_any(&bytes).expect("attachment decodes");
            assert_eq!(got_form, form, "{topic}");
            if form == AttachmentFormat::Positional {
                assert_eq!(a.encode(), bytes, "{topic}: attachment re-encoded");
            }
            (a, hex(s["payload"].as_str().expect("payload")))
        })
        .collect();
    got.sort_by_key(|(a, _)| a.sequence_number);
    got
}

/// `topic`'s samples against `want`: sequence numbers 1, 2, 3 … with the gid of the
/// topic's publisher token, and payloads that decode to `want` and encode back to
/// themselves.
fn check_topic<M: Ros2Message + PartialEq + std::fmt::Debug>(
    f: &Value,
    tokens: &[Entity],
    topic: &str,
    want: &M,
    form: AttachmentFormat,
) {
    let got = samples(f, topic, form);
    assert!(got.len() >= 3, "{topic}: {} samples", got.len());
    // The gid is the hash of the token as its publisher wrote it.
    let gid = token_strings(f)
        .into_iter()
        .find(|t| Entity::parse(t).is_ok_and(|e| &e == publisher(tokens, topic)))
        .map(crate::keys::gid_of_token)
        .expect("the publisher's token");
    for (i, (a, payload)) in got.iter().enumerate() {
        assert_eq!(a.sequence_number, i as i64 + 1, "{topic}");
        assert_eq!(
            a.source_gid, gid,
            "{topic}: the gid of its publisher's token"
        );
        // After 2025-12-24, when the capture was first made, and not after 2100.
        assert!(
            (1_766_534_400_000_000_000..4_102_444_800_000_000_000).contains(&a.source_timestamp),
            "{topic}: source timestamp {}",
            a.source_timestamp
        );
        let m: M = decode(payload).unwrap_or_else(|e| panic!("{topic}: {e}"));
        assert_eq!(&m, want, "{topic}: decoded");
        // Bit for bit, -0.0 included (PartialEq takes it for 0.0).
        assert_eq!(encode(&m), encode(want), "{topic}: decoded, re-encoded");
        if let Err(e) = same_but_padding(&encode(want), payload) {
            panic!("{topic}: our bytes differ from rmw_zenoh's: {e}");
        }
    }
}

/// Our CDR against rmw_zenoh's, byte by byte, but for alignment padding: Fast-CDR
/// leaves the bytes it skips to align a field as the buffer held them, where we write
/// zeros (CDR gives padding no value, and neither decoder reads it). A byte may differ
/// only inside a run of our zeros that ends where a field of 4 or 8 bytes is aligned
/// (offsets count from the end of the 4-byte encapsulation header). A value byte that
/// falls in such a run (one of a zero f64) is caught by [`check_topic`]'s re-encoding of
/// what it decoded. Returns how many bytes differed.
fn same_but_padding(ours: &[u8], theirs: &[u8]) -> Result<usize, String> {
    if ours.len() != theirs.len() {
        return Err(format!("{} bytes against {}", ours.len(), theirs.len()));
    }
    let mut differed = 0;
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        if a == b {
            continue;
        }
        // Padding before a field aligned to 4 (a length, an f32) or 8 (an f64).
        let in_padding = i >= 4
            && [4, 8].iter().any(|align| {
                let end = 4 + ((i - 4) / align + 1) * align;
                end <= ours.len() && ours[i..end].iter().all(|&z| z == 0)
            });
        if !in_padding {
            return Err(format!("byte {i}: ours {a:#04x}, theirs {b:#04x}"));
        }
        differed += 1;
    }
    Ok(differed)
}

#[test]
fn padding_is_the_only_difference_allowed() {
    // The header, a 5-byte string and 3 bytes of padding before an f64.
    let ours = [
        0, 1, 0, 0, 1, 0, 0, 0, b'o', 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0x80,
    ];
    let mut theirs = ours;
    theirs[9..12].copy_from_slice(&[0xa8, 0x08, 0xb5]);
    assert_eq!(same_but_padding(&ours, &theirs), Ok(3));
    // Control: the same bytes changed inside a value (the f64's sign) are refused, and
    // so is a length that differs.
    let mut value = ours;
    value[23] = 0;
    assert!(same_but_padding(&ours, &value).is_err());
    assert!(same_but_padding(&ours, &ours[..20]).is_err());
}

/// Every topic of capture `f`, its attachments of `form`.
fn check_messages(f: &Value, form: AttachmentFormat) {
    let ns = f["namespace"].as_str().expect("namespace");
    let t = tokens(f, form == AttachmentFormat::Positional);
    let topic = |name: &str| format!("{ns}/{name}");
    check_topic(f, &t, &topic("odom"), &odom(), form);
    check_topic(f, &t, &topic("scan"), &scan(), form);
    check_topic(f, &t, &topic("scan_intensities"), &scan_intensities(), form);
    check_topic(f, &t, &topic("cmd_vel"), &twist(0.22, 1.5), form);
    let stamped = TwistStamped {
        header: header("base_link"),
        twist: twist(-0.1, -0.75),
    };
    check_topic(f, &t, &topic("cmd_vel_stamped"), &stamped, form);
    check_topic(f, &t, &topic("pose"), &pose(), form);
}

#[test]
fn golden_messages_decode_and_encode_byte_for_byte() {
    check_messages(&fixture(), AttachmentFormat::Positional);
}

#[test]
fn an_old_rmw_zenohs_labelled_attachments_are_read_and_its_tokens_tell_it_old() {
    let old = labelled_fixture();
    check_messages(&old, AttachmentFormat::Labelled);
    // Its tokens spell rclpy's default durability (volatile) out, since its own default
    // is transient local: the mark crate::peers reads. The current one's never do.
    let spelled = |f: &Value| {
        token_strings(f)
            .iter()
            .filter(|t| crate::keys::spells_volatile(t.rsplit('/').next().unwrap_or_default()))
            .count()
    };
    assert!(spelled(&old) >= 6, "{}", spelled(&old));
    assert_eq!(spelled(&fixture()), 0);
}

#[test]
fn golden_tokens_carry_the_graph_and_its_qos() {
    let f = fixture();
    let ns = f["namespace"].as_str().expect("namespace");
    let node = f["node"].as_str().expect("node");
    let t = tokens(&f, true);
    // capture.py's six publishers and two subscriptions in its namespace; besides them
    // rcl's own /rosout and /parameter_events publishers and the type description
    // service every node serves.
    let count = |k: EntityKind, mine: bool| {
        t.iter()
            .filter(|e| e.kind == k)
            .filter(|e| {
                e.topic
                    .as_ref()
                    .is_some_and(|i| i.name.starts_with(&format!("{ns}/")))
                    == mine
            })
            .count()
    };
    assert_eq!(count(EntityKind::Node, false), 1);
    assert_eq!(count(EntityKind::Publisher, true), 6);
    assert_eq!(count(EntityKind::Subscription, true), 2);
    assert_eq!(
        count(EntityKind::Publisher, false),
        2,
        "rosout, parameter_events"
    );
    assert_eq!(count(EntityKind::Service, true), 1, "get_type_description");
    for e in &t {
        assert_eq!(
            (e.node.namespace.as_str(), e.node.name.as_str()),
            (ns, node)
        );
        assert_eq!(e.zid, t[0].zid, "one session");
    }
    let q = |k: EntityKind, name: &str| {
        t.iter()
            .filter(|e| e.kind == k)
            .find_map(|e| {
                e.topic
                    .as_ref()
                    .filter(|i| i.name == format!("{ns}/{name}"))
            })
            .map(|i| i.qos)
            .unwrap_or_else(|| panic!("no {} token on {name}", k.as_str()))
    };
    let p = EntityKind::Publisher;
    // rclpy's default (reliable, volatile, keep last 10).
    let odom = q(p, "odom");
    assert_eq!(
        (odom.reliability, odom.durability, odom.history, odom.depth),
        (
            Reliability::Reliable,
            Durability::Volatile,
            History::KeepLast,
            10
        )
    );
    let scan = q(p, "scan");
    assert_eq!((scan.reliability, scan.depth), (Reliability::BestEffort, 5));
    let latched = q(p, "scan_intensities");
    assert_eq!(
        (latched.durability, latched.depth),
        (Durability::TransientLocal, 1)
    );
    let all = q(p, "cmd_vel_stamped");
    assert_eq!(all.history, History::KeepAll);
    assert_eq!((all.deadline.sec, all.deadline.nsec), (1, 500_000_000));
    assert_eq!((all.lifespan.sec, all.lifespan.nsec), (2, 0));
    assert_eq!(q(p, "pose").depth, 7);
    let sub = q(EntityKind::Subscription, "scan_in");
    assert_eq!((sub.reliability, sub.depth), (Reliability::BestEffort, 5));
    // Each topic's type as its token names it, with the hash crates/ros2 computes.
    for (name, ty) in [
        ("odom", Odometry::TYPE_NAME),
        ("scan", LaserScan::TYPE_NAME),
        ("cmd_vel", Twist::TYPE_NAME),
        ("cmd_vel_stamped", TwistStamped::TYPE_NAME),
        ("pose", PoseStamped::TYPE_NAME),
    ] {
        let info = publisher(&t, &format!("{ns}/{name}"))
            .topic
            .clone()
            .expect("topic");
        assert_eq!(info.dds_type, crate::dds_type_name(ty), "{name}");
        assert_eq!(Some(info.type_hash), crate::type_hash(ty), "{name}");
    }
}

/// The capture with `edit` applied to every sample or token on `topic` (its key chunk).
fn mutated(edit: impl Fn(&mut Value), topic: &str) -> Value {
    let mut f = fixture();
    for s in f["samples"].as_array_mut().expect("samples") {
        if s["key"]
            .as_str()
            .is_some_and(|k| k.contains(&format!("/{topic}/")))
        {
            edit(s);
        }
    }
    f
}

/// Flips the low bit of byte `i` of a hex string.
fn flip(hex_str: &str, i: usize) -> String {
    let mut b = hex(hex_str);
    b[i] ^= 1;
    b.iter().map(|x| format!("{x:02x}")).collect()
}

#[test]
fn a_capture_with_one_bit_changed_is_refused() {
    let refused = |f: Value| {
        std::panic::catch_unwind(|| check_messages(&f, AttachmentFormat::Positional)).is_err()
    };
    // Control: the capture as written passes.
    assert!(!refused(fixture()));
    // A value bit (cmd_vel's linear.x, its lowest mantissa byte after the header).
    let value = mutated(
        |s| s["payload"] = flip(s["payload"].as_str().unwrap_or_default(), 4).into(),
        "cmd_vel",
    );
    assert!(refused(value), "a changed value passed");
    // A gid bit of odom's attachment (its last byte).
    let gid = mutated(
        |s| s["attachment"] = flip(s["attachment"].as_str().unwrap_or_default(), 32).into(),
        "odom",
    );
    assert!(refused(gid), "a changed gid passed");
    // A digit of the scan publisher's QoS (depth 5 → 6): its token, hence its gid.
    let mut qos = fixture();
    for t in qos["tokens"].as_array_mut().expect("tokens") {
        if let Some(s) = t.as_str().filter(|s| s.contains("%golden%scan/")) {
            *t = s.replace("/2::,5:", "/2::,6:").into();
        }
    }
    assert!(refused(qos), "a changed QoS passed");
}
