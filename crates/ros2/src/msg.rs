//! The ROS 2 messages fluidswarm reads and writes, field for field as in ROS 2 Jazzy's
//! `.msg` files (common_interfaces, rcl_interfaces, geometry2), so that serde's field
//! order is the CDR order.
//!
//! Each message type implements [`Ros2Message`]: its ROS name, its DDS name (what
//! rmw_zenoh puts in key expressions) and the range checks [`crate::decode`] runs.

use serde::de::{self, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::{check, finite, Ros2Error};

/// Longest `frame_id` / `child_frame_id` accepted [bytes]. tf2 frame names are short
/// identifiers; a long one is a bug or an attack.
pub const MAX_FRAME_ID_BYTES: usize = 256;
/// Most beams one [`LaserScan`] may carry (a 0.1° scanner has 3600; a 3D lidar's rings
/// do not come as LaserScan).
pub const MAX_SCAN_BEAMS: usize = 100_000;
/// Most transforms one [`TFMessage`] may carry.
pub const MAX_TRANSFORMS: usize = 1024;

/// A message with its ROS 2 names and the checks run on receipt.
pub trait Ros2Message: Serialize + for<'de> Deserialize<'de> {
    /// ROS name, as in type descriptions: `geometry_msgs/msg/Twist`.
    const TYPE_NAME: &'static str;
    /// Range checks on decoded values; [`crate::decode`] calls it.
    fn validate(&self) -> Result<(), Ros2Error>;

    /// The DDS type name rmw_zenoh puts in keys: `geometry_msgs::msg::dds_::Twist_`.
    fn dds_type_name() -> String {
        crate::keys::dds_type_name(Self::TYPE_NAME)
    }
}

/// builtin_interfaces/msg/Time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    /// In [0, 1e9), added to `sec`.
    pub nanosec: u32,
}

impl Time {
    /// The stamp of `since_epoch` (system time; seconds past 2038 saturate, as an i32
    /// `sec` must).
    pub fn from_unix(since_epoch: std::time::Duration) -> Time {
        Time {
            sec: i32::try_from(since_epoch.as_secs()).unwrap_or(i32::MAX),
            nanosec: since_epoch.subsec_nanos(),
        }
    }

    fn validate(&self) -> Result<(), Ros2Error> {
        check(self.nanosec < 1_000_000_000, || {
            format!("stamp.nanosec {} is not below 1e9", self.nanosec)
        })
    }
}

/// std_msgs/msg/Header.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

fn frame_name(name: &str, v: &str) -> Result<(), Ros2Error> {
    check(v.len() <= MAX_FRAME_ID_BYTES, || {
        format!("{name} of {} bytes exceeds {MAX_FRAME_ID_BYTES}", v.len())
    })
}

impl Header {
    fn validate(&self) -> Result<(), Ros2Error> {
        self.stamp.validate()?;
        frame_name("frame_id", &self.frame_id)
    }
}

/// geometry_msgs/msg/Vector3.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Vector3 {
    fn validate(&self, name: &str) -> Result<(), Ros2Error> {
        finite(name, self.x)?;
        finite(name, self.y)?;
        finite(name, self.z)
    }
}

/// geometry_msgs/msg/Point.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Point {
    fn validate(&self, name: &str) -> Result<(), Ros2Error> {
        finite(name, self.x)?;
        finite(name, self.y)?;
        finite(name, self.z)
    }
}

/// geometry_msgs/msg/Quaternion (ROS's default is the identity, w = 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion::IDENTITY
    }
}

impl Quaternion {
    pub const IDENTITY: Quaternion = Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// The rotation by `yaw` [rad] about +z.
    pub fn from_yaw(yaw: f64) -> Quaternion {
        let (s, c) = (yaw / 2.0).sin_cos();
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// Finite components only: a zero quaternion is accepted here (some publishers send
    /// one for "no orientation") and refused by the conversions that need a rotation.
    fn validate(&self, name: &str) -> Result<(), Ros2Error> {
        finite(name, self.x)?;
        finite(name, self.y)?;
        finite(name, self.z)?;
        finite(name, self.w)
    }
}

/// geometry_msgs/msg/Pose.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

impl Pose {
    fn validate(&self) -> Result<(), Ros2Error> {
        self.position.validate("pose.position")?;
        self.orientation.validate("pose.orientation")
    }
}

/// geometry_msgs/msg/Twist.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

impl Twist {
    fn check(&self) -> Result<(), Ros2Error> {
        self.linear.validate("twist.linear")?;
        self.angular.validate("twist.angular")
    }
}

/// geometry_msgs/msg/TwistStamped.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TwistStamped {
    pub header: Header,
    pub twist: Twist,
}

/// geometry_msgs/msg/PoseStamped.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

/// A row-major 6×6 covariance (x, y, z, rotation about X, Y, Z), `float64[36]` in ROS.
///
/// Its own type because serde's array impls stop at 32; CDR writes a fixed array as its
/// elements with no length, which is what a serde tuple is. Values are not range-checked:
/// fluidswarm never reads them, and drivers use −1 (and worse) for "unknown".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Covariance([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let mut t = s.serialize_tuple(36)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Covariance;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("36 float64")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Covariance, A::Error> {
                let mut out = [0.0; 36];
                for (i, slot) in out.iter_mut().enumerate() {
                    *slot = seq
                        .next_element()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance(out))
            }
        }
        d.deserialize_tuple(36, V)
    }
}

/// geometry_msgs/msg/PoseWithCovariance.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    pub covariance: Covariance,
}

/// geometry_msgs/msg/TwistWithCovariance.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    pub twist: Twist,
    pub covariance: Covariance,
}

/// nav_msgs/msg/Odometry: pose in `header.frame_id`, twist in `child_frame_id`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    pub header: Header,
    pub child_frame_id: String,
    pub pose: PoseWithCovariance,
    pub twist: TwistWithCovariance,
}

/// geometry_msgs/msg/Transform.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// geometry_msgs/msg/TransformStamped.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

impl TransformStamped {
    fn check(&self) -> Result<(), Ros2Error> {
        self.header.validate()?;
        frame_name("child_frame_id", &self.child_frame_id)?;
        self.transform
            .translation
            .validate("transform.translation")?;
        self.transform.rotation.validate("transform.rotation")
    }
}

/// tf2_msgs/msg/TFMessage.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TFMessage {
    pub transforms: Vec<TransformStamped>,
}

/// sensor_msgs/msg/LaserScan: angles [rad] about +z of `header.frame_id`, ranges [m].
///
/// A range may be NaN, ±inf or outside [range_min, range_max] (REP 117: no return, too
/// close, too far); such beams are kept here and skipped by [`crate::scan_obstacles`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LaserScan {
    pub header: Header,
    pub angle_min: f32,
    pub angle_max: f32,
    pub angle_increment: f32,
    pub time_increment: f32,
    pub scan_time: f32,
    pub range_min: f32,
    pub range_max: f32,
    pub ranges: Vec<f32>,
    pub intensities: Vec<f32>,
}

impl Ros2Message for Twist {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Twist";
    fn validate(&self) -> Result<(), Ros2Error> {
        self.check()
    }
}

impl Ros2Message for TwistStamped {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/TwistStamped";
    fn validate(&self) -> Result<(), Ros2Error> {
        self.header.validate()?;
        self.twist.check()
    }
}

impl Ros2Message for PoseStamped {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/PoseStamped";
    fn validate(&self) -> Result<(), Ros2Error> {
        self.header.validate()?;
        self.pose.validate()
    }
}

impl Ros2Message for Odometry {
    const TYPE_NAME: &'static str = "nav_msgs/msg/Odometry";
    fn validate(&self) -> Result<(), Ros2Error> {
        self.header.validate()?;
        frame_name("child_frame_id", &self.child_frame_id)?;
        self.pose.pose.validate()?;
        self.twist.twist.check()
    }
}

impl Ros2Message for TFMessage {
    const TYPE_NAME: &'static str = "tf2_msgs/msg/TFMessage";
    fn validate(&self) -> Result<(), Ros2Error> {
        check(self.transforms.len() <= MAX_TRANSFORMS, || {
            format!(
                "{} transforms exceed {MAX_TRANSFORMS}",
                self.transforms.len()
            )
        })?;
        self.transforms.iter().try_for_each(TransformStamped::check)
    }
}

impl Ros2Message for LaserScan {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/LaserScan";
    fn validate(&self) -> Result<(), Ros2Error> {
        self.header.validate()?;
        for (name, v) in [
            ("angle_min", self.angle_min),
            ("angle_max", self.angle_max),
            ("angle_increment", self.angle_increment),
            ("time_increment", self.time_increment),
            ("scan_time", self.scan_time),
            ("range_min", self.range_min),
            ("range_max", self.range_max),
        ] {
            finite(name, f64::from(v))?;
        }
        check(self.angle_increment != 0.0, || {
            "angle_increment must not be 0".into()
        })?;
        check(self.range_min >= 0.0, || {
            format!("range_min {} is negative", self.range_min)
        })?;
        check(self.range_min <= self.range_max, || {
            format!(
                "range_min {} exceeds range_max {}",
                self.range_min, self.range_max
            )
        })?;
        check(self.ranges.len() <= MAX_SCAN_BEAMS, || {
            format!("{} ranges exceed {MAX_SCAN_BEAMS}", self.ranges.len())
        })?;
        check(self.intensities.len() <= MAX_SCAN_BEAMS, || {
            format!(
                "{} intensities exceed {MAX_SCAN_BEAMS}",
                self.intensities.len()
            )
        })
    }
}
