//! The crate's wire format against software nobody here wrote:
//! `tests/python/ros2_cdr.py` decodes our CDR payloads with rosbags (its ROS 2 Jazzy
//! type store), compares our RIHS01 hashes with rosbags' and our attachment with what
//! zenoh's own serializer (eclipse-zenoh, zenoh.ext) writes, then encodes messages that
//! this test decodes and checks.
//!
//! It fails, never skips, without python3 or the packages: `.ci/run` installs them
//! (`python3 -m pip install rosbags==0.11.0 eclipse-zenoh==1.10.2`).

use std::path::{Path, PathBuf};
use std::process::Command;

use fluidswarm_ros2::msg::{
    Covariance, Point, Pose, PoseWithCovariance, Quaternion, Transform, TransformStamped,
    TwistWithCovariance, Vector3,
};
use fluidswarm_ros2::{
    decode, encode, type_hash, Attachment, Header, LaserScan, Odometry, PoseStamped, Ros2Message,
    TFMessage, Time, Twist, TwistStamped,
};

const PIP: &str = "python3 -m pip install 'rosbags==0.11.0' 'eclipse-zenoh==1.10.2'";

fn v3(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

fn header(sec: i32, nanosec: u32, frame: &str) -> Header {
    Header {
        stamp: Time { sec, nanosec },
        frame_id: frame.into(),
    }
}

const Q: Quaternion = Quaternion {
    x: 0.0,
    y: 0.0,
    z: 0.6,
    w: 0.8,
};

fn golden_twist() -> Twist {
    Twist {
        linear: v3(0.5, -0.25, 0.0),
        angular: v3(0.0, 0.0, 1.25),
    }
}

fn file_name(prefix: &str, type_name: &str) -> String {
    format!("{prefix}{}.cdr", type_name.replace('/', "."))
}

fn put<M: Ros2Message>(dir: &Path, m: &M) {
    let path = dir.join(file_name("", M::TYPE_NAME));
    std::fs::write(&path, encode(m)).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

/// The golden messages; ros2_cdr.py's `check_ours` holds the same values.
fn write_ours(dir: &Path) {
    put(dir, &golden_twist());
    put(
        dir,
        &TwistStamped {
            header: header(17, 250_000_000, "base_link"),
            twist: golden_twist(),
        },
    );
    put(
        dir,
        &PoseStamped {
            header: header(3, 4, "map"),
            pose: Pose {
                position: Point {
                    x: 1.5,
                    y: -2.0,
                    z: 0.0,
                },
                orientation: Q,
            },
        },
    );
    let mut twist_cov = [0.0; 36];
    twist_cov[0] = 0.01;
    twist_cov[35] = 0.02;
    put(
        dir,
        &Odometry {
            header: header(5, 6, "odom"),
            child_frame_id: "base_link".into(),
            pose: PoseWithCovariance {
                pose: Pose {
                    position: Point {
                        x: 1.0,
                        y: 2.0,
                        z: 0.0,
                    },
                    orientation: Q,
                },
                covariance: Covariance(core::array::from_fn(|i| i as f64 * 0.5)),
            },
            twist: TwistWithCovariance {
                twist: Twist {
                    linear: v3(0.3, 0.0, 0.0),
                    angular: v3(0.0, 0.0, -0.2),
                },
                covariance: Covariance(twist_cov),
            },
        },
    );
    put(
        dir,
        &LaserScan {
            header: header(7, 8, "base_scan"),
            angle_min: -1.5,
            angle_max: 1.5,
            angle_increment: 0.75,
            time_increment: 0.001,
            scan_time: 0.1,
            range_min: 0.12,
            range_max: 3.5,
            ranges: vec![1.0, f32::NAN, f32::INFINITY, 0.05, 2.5],
            intensities: vec![100.0, 0.0, 0.0, 5.0, 42.0],
        },
    );
    put(
        dir,
        &TFMessage {
            transforms: vec![
                TransformStamped {
                    header: header(9, 10, "odom"),
                    child_frame_id: "base_link".into(),
                    transform: Transform {
                        translation: v3(1.0, 2.0, 0.0),
                        rotation: Q,
                    },
                },
                TransformStamped {
                    header: header(9, 10, "base_link"),
                    child_frame_id: "base_scan".into(),
                    transform: Transform {
                        translation: v3(0.1, 0.0, 0.2),
                        rotation: Quaternion::IDENTITY,
                    },
                },
            ],
        },
    );
    let hashes: String = [
        Twist::TYPE_NAME,
        TwistStamped::TYPE_NAME,
        PoseStamped::TYPE_NAME,
        Odometry::TYPE_NAME,
        LaserScan::TYPE_NAME,
        TFMessage::TYPE_NAME,
    ]
    .iter()
    .map(|n| format!("{n} {}\n", type_hash(n).unwrap_or_default()))
    .collect();
    std::fs::write(dir.join("hashes.txt"), hashes).expect("hashes.txt");
    let attachment = Attachment {
        sequence_number: 7,
        source_timestamp: 1_734_000_000_123_456_789,
        source_gid: core::array::from_fn(|i| 0xa0 + i as u8),
    };
    std::fs::write(dir.join("attachment.bin"), attachment.encode()).expect("attachment.bin");
}

fn theirs<M: Ros2Message>(dir: &Path, prefix: &str) -> M {
    let path = dir.join(file_name(prefix, M::TYPE_NAME));
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    decode::<M>(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// ros2_cdr.py's `write_theirs`, decoded here.
fn check_theirs(dir: &Path) {
    let want = Twist {
        linear: v3(-1.0, 0.5, 0.0),
        angular: v3(0.0, 0.0, -0.75),
    };
    assert_eq!(theirs::<Twist>(dir, "py."), want);
    let be_bytes = std::fs::read(dir.join(file_name("py.be.", Twist::TYPE_NAME))).expect("be");
    assert_eq!(&be_bytes[..4], &[0, 0, 0, 0], "rosbags' big-endian header");
    assert_eq!(theirs::<Twist>(dir, "py.be."), want);

    let ts: TwistStamped = theirs(dir, "py.");
    assert_eq!(ts.header, header(42, 999_999_999, "robot_7/base_link"));
    assert_eq!(ts.twist.linear, v3(0.2, 0.0, 0.0));
    assert_eq!(ts.twist.angular, v3(0.0, 0.0, 0.1));

    let ps: PoseStamped = theirs(dir, "py.");
    assert_eq!(ps.header, header(1, 2, "map"));
    assert_eq!(
        ps.pose.position,
        Point {
            x: -3.0,
            y: 4.0,
            z: 0.5
        }
    );
    assert_eq!(ps.pose.orientation, Quaternion { z: -0.6, ..Q });

    let o: Odometry = theirs(dir, "py.");
    assert_eq!(o.header, header(11, 12, "odom"));
    assert_eq!(o.child_frame_id, "base_footprint");
    assert_eq!(o.pose.pose.position.x, 2.0);
    assert_eq!(o.pose.pose.orientation.z, 0.8);
    assert_eq!(o.pose.covariance.0[35], -35.0);
    assert_eq!(o.pose.covariance.0[1], -1.0);
    assert_eq!(o.twist.covariance.0[7], 3.0);
    assert_eq!(
        o.twist.covariance.0.iter().filter(|&&v| v != 0.0).count(),
        1
    );
    assert_eq!(o.twist.twist.linear, v3(0.4, 0.05, 0.0));
    assert_eq!(o.twist.twist.angular.z, 0.3);

    let s: LaserScan = theirs(dir, "py.");
    assert_eq!(s.header, header(13, 14, "laser"));
    assert_eq!(
        (s.angle_min, s.angle_max, s.angle_increment),
        (-3.0, 3.0, 1.5)
    );
    assert_eq!((s.range_min, s.range_max, s.scan_time), (0.1, 12.0, 0.2));
    assert_eq!(s.ranges.len(), 5);
    assert_eq!(s.ranges[0], 0.5);
    assert!(s.ranges[1].is_nan());
    assert_eq!(s.ranges[2], f32::INFINITY);
    assert_eq!(s.ranges[3..], [11.5, 12.5]);
    assert!(s.intensities.is_empty());

    let tf: TFMessage = theirs(dir, "py.");
    assert_eq!(tf.transforms.len(), 1);
    assert_eq!(tf.transforms[0].header, header(15, 16, "world"));
    assert_eq!(tf.transforms[0].child_frame_id, "robot_7/odom");
    assert_eq!(tf.transforms[0].transform.translation, v3(10.0, -5.0, 0.0));
    assert_eq!(tf.transforms[0].transform.rotation, Quaternion::IDENTITY);
}

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/ros2_cdr.py")
}

#[test]
fn rosbags_and_zenoh_agree_with_our_bytes() {
    let dir = tempfile::tempdir().expect("temp dir");
    write_ours(dir.path());
    let out = Command::new("python3")
        .arg(script())
        .arg(dir.path())
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e}); install it, then {PIP}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    match out.status.code() {
        Some(0) => {}
        Some(3) => panic!("a Python package is missing: {stderr}; run {PIP}"),
        _ => panic!("ros2_cdr.py failed ({}):\n{stdout}\n{stderr}", out.status),
    }
    // Positive evidence that the checks ran, not only that the script exited 0.
    assert!(stdout.contains("checks passed"), "{stdout}");
    let n: usize = stdout
        .split_whitespace()
        .nth(1)
        .and_then(|w| w.parse().ok())
        .unwrap_or(0);
    assert!(n >= 40, "only {n} checks ran: {stdout}");
    check_theirs(dir.path());
}
