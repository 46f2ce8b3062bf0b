//! From ROS messages to the planar quantities the swarm's model works in, and back.
//!
//! The robot moves in the plane of the odometry frame (`Odometry.header.frame_id`,
//! taken as the world frame); a scan is taken in the robot's own frame (x forward, z
//! up), which is also where a `Twist` command is expressed.

use crate::error::Ros2Error;
use crate::msg::{LaserScan, Odometry, Quaternion, Twist, Vector3};

/// A robot's planar pose in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose2 {
    /// [m]
    pub x: f64,
    /// [m]
    pub y: f64,
    /// Angle of the robot's x axis from the world's x axis, counter-clockwise [rad].
    pub heading: f64,
}

/// What an `Odometry` says about the robot in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarState {
    /// [m]
    pub x: f64,
    /// [m]
    pub y: f64,
    /// Yaw of the orientation, in (−π, π] [rad].
    pub heading: f64,
    /// World-frame velocity [m/s].
    pub vx: f64,
    /// World-frame velocity [m/s].
    pub vy: f64,
}

/// World-frame obstacle points from a scan taken at `pose`: one per beam whose range is
/// finite, within [range_min, range_max] and not beyond `sensing_range` (R_s) [m].
/// NaN, ±inf and out-of-band beams are skipped (REP 117: no echo, too near, too far).
pub fn scan_obstacles(scan: &LaserScan, pose: Pose2, sensing_range: f64) -> Vec<[f64; 2]> {
    let (min, max) = (f64::from(scan.range_min), f64::from(scan.range_max));
    let (a0, da) = (f64::from(scan.angle_min), f64::from(scan.angle_increment));
    scan.ranges
        .iter()
        .enumerate()
        .filter_map(|(i, &r)| {
            let r = f64::from(r);
            if !(r.is_finite() && r >= min && r <= max && r <= sensing_range) {
                return None;
            }
            // Multiplying, not accumulating, keeps the last beam's angle exact.
            let a = pose.heading + a0 + da * i as f64;
            let p = [pose.x + r * a.cos(), pose.y + r * a.sin()];
            (p[0].is_finite() && p[1].is_finite()).then_some(p)
        })
        .collect()
}

/// Rotate `v` by the unit quaternion `q`.
fn rotate(q: &Quaternion, v: &Vector3) -> [f64; 3] {
    // v' = v + 2w (u × v) + 2 u × (u × v), u = (x, y, z).
    let u = [q.x, q.y, q.z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let v = [v.x, v.y, v.z];
    let t = cross(u, v).map(|c| 2.0 * c);
    let ut = cross(u, t);
    [
        v[0] + q.w * t[0] + ut[0],
        v[1] + q.w * t[1] + ut[1],
        v[2] + q.w * t[2] + ut[2],
    ]
}

/// The planar state an `Odometry` reports. Its twist is in `child_frame_id` (the
/// robot's body), so the linear velocity is rotated by the pose's orientation into the
/// world frame. Refuses a zero (or non-finite) orientation, which names no rotation.
pub fn odometry_state(odom: &Odometry) -> Result<PlanarState, Ros2Error> {
    let q = odom.pose.pose.orientation;
    let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if !(norm.is_finite() && norm > 1e-9) {
        return Err(Ros2Error::Invalid(format!(
            "orientation ({}, {}, {}, {}) is not a rotation",
            q.x, q.y, q.z, q.w
        )));
    }
    let q = Quaternion {
        x: q.x / norm,
        y: q.y / norm,
        z: q.z / norm,
        w: q.w / norm,
    };
    let heading = (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z));
    let v = rotate(&q, &odom.twist.twist.linear);
    let p = odom.pose.pose.position;
    let out = PlanarState {
        x: p.x,
        y: p.y,
        heading,
        vx: v[0],
        vy: v[1],
    };
    if [out.x, out.y, out.heading, out.vx, out.vy]
        .iter()
        .all(|v| v.is_finite())
    {
        Ok(out)
    } else {
        Err(Ros2Error::Invalid("odometry state is not finite".into()))
    }
}

/// A unicycle command: forward speed `v` [m/s] along the robot's x, turn rate `omega`
/// [rad/s] about its z.
pub fn twist(v: f64, omega: f64) -> Twist {
    Twist {
        linear: Vector3 {
            x: v,
            y: 0.0,
            z: 0.0,
        },
        angular: Vector3 {
            x: 0.0,
            y: 0.0,
            z: omega,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-5
    }

    fn scan(ranges: Vec<f32>) -> LaserScan {
        LaserScan {
            angle_min: -FRAC_PI_2 as f32,
            angle_max: FRAC_PI_2 as f32,
            angle_increment: FRAC_PI_2 as f32,
            range_min: 0.2,
            range_max: 8.0,
            ranges,
            ..LaserScan::default()
        }
    }

    #[test]
    fn beams_land_in_the_world_frame() {
        // Robot at (1, 2) facing +y: the beam at −90° points to +x, 0° to +y, +90° to −x.
        let pose = Pose2 {
            x: 1.0,
            y: 2.0,
            heading: FRAC_PI_2,
        };
        let pts = scan_obstacles(&scan(vec![1.0, 2.0, 3.0]), pose, 5.0);
        assert_eq!(pts.len(), 3);
        assert!(close(pts[0][0], 2.0) && close(pts[0][1], 2.0), "{pts:?}");
        assert!(close(pts[1][0], 1.0) && close(pts[1][1], 4.0), "{pts:?}");
        assert!(close(pts[2][0], -2.0) && close(pts[2][1], 2.0), "{pts:?}");
    }

    #[test]
    fn invalid_and_far_beams_are_skipped_beside_kept_ones() {
        let pose = Pose2 {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
        };
        let s = scan(vec![
            f32::NAN,
            f32::INFINITY,
            0.1,
            9.0,
            6.0,
            4.0,
            f32::NEG_INFINITY,
        ]);
        // Indices 4 (6 m, past R_s = 5) and 5 (4 m, kept) are the only in-band ones.
        let pts = scan_obstacles(&s, pose, 5.0);
        assert_eq!(pts.len(), 1);
        let a = -FRAC_PI_2 + 5.0 * FRAC_PI_2;
        assert!(close(pts[0][0], 4.0 * a.cos()) && close(pts[0][1], 4.0 * a.sin()));
        // Control: with R_s past 6 m the 6 m beam is kept too.
        assert_eq!(scan_obstacles(&s, pose, 7.0).len(), 2);
        // range_max itself is in band, and so is range_min.
        assert_eq!(scan_obstacles(&scan(vec![8.0, 0.2]), pose, 10.0).len(), 2);
    }

    #[test]
    fn odometry_heading_and_body_twist_to_world() {
        let mut o = Odometry::default();
        o.pose.pose.position.x = 3.0;
        o.pose.pose.position.y = -1.0;
        o.pose.pose.orientation = Quaternion::from_yaw(FRAC_PI_2);
        o.twist.twist.linear.x = 0.5; // forward in the body frame
        o.twist.twist.linear.y = 0.1; // to the left
        let s = odometry_state(&o).expect("valid");
        assert!(close(s.x, 3.0) && close(s.y, -1.0));
        assert!(close(s.heading, FRAC_PI_2));
        // Facing +y: forward is +y, left is −x.
        assert!(close(s.vx, -0.1) && close(s.vy, 0.5), "{s:?}");
        // An unnormalised quaternion names the same heading.
        let q = Quaternion::from_yaw(-3.0);
        o.pose.pose.orientation = Quaternion {
            x: q.x * 4.0,
            y: q.y * 4.0,
            z: q.z * 4.0,
            w: q.w * 4.0,
        };
        assert!(close(odometry_state(&o).expect("valid").heading, -3.0));
        o.pose.pose.orientation = Quaternion::from_yaw(PI);
        assert!(close(odometry_state(&o).expect("valid").heading.abs(), PI));
    }

    #[test]
    fn a_zero_orientation_is_refused_beside_the_identity() {
        let mut o = Odometry::default();
        assert!(odometry_state(&o).is_ok());
        o.pose.pose.orientation = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        assert_eq!(odometry_state(&o).map_err(|e| e.kind()), Err("invalid"));
    }

    #[test]
    fn twist_is_a_unicycle_command() {
        let t = twist(0.3, -0.7);
        assert_eq!(t.linear.x, 0.3);
        assert_eq!(t.angular.z, -0.7);
        assert_eq!([t.linear.y, t.linear.z, t.angular.x, t.angular.y], [0.0; 4]);
    }
}
