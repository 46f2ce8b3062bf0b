//! The pure half of field mode (`robot-node --ros2`): the latest odometry, scan and
//! neighbour broadcasts, and the [`SensorFrame`] a control tick builds from them. No
//! bus, no clock: every call is given `now`, so the rules are tested by value.
//!
//! The rules, in order:
//! 1. No frame until odometry and a scan have both arrived, and none while either is
//!    older than the stale timeout: the process then commands a zero Twist.
//! 2. The frame holds the odometry position, heading and wheels (v, ω), and velocity
//!    v·h of the axle centre (as world-sim's frames do for a unicycle).
//! 3. The scan's beams become world-frame points within R_s at the current pose
//!    (fluidswarm_ros2::scan_obstacles), then range and world bearing from the robot,
//!    the nearest [`MAX_OBSTACLE_POINTS`] kept. The laser is taken to sit at the
//!    base's origin, facing forward. A return within [`FieldInputs::mask_radius`] of a
//!    robot heard (its broadcast position moved on by its velocity for the broadcast's
//!    age) is that robot, not an obstacle, and is dropped: the fluid already has it as a
//!    particle, and (41) would push it away twice.
//! 4. A broadcast is a claim, checked against what the robot knows before it is kept
//!    ([`FieldInputs::heard`]): its sender must be one of the run's robots (the
//!    scenario's `robots.count`: a spare credential with no base is nobody's neighbour),
//!    its position inside the world's bounds, and its flow variables and radii those the
//!    parameter set allows the sender ([`Authority::adopt`]); what is kept carries the
//!    set's R_c, h, m and μ, never the claimed ones. Refusals are counted per sender.
//! 5. A neighbour is a robot whose last [`FieldBroadcast`] arrived within
//!    [`FieldInputs::fresh`] and whose position is within its R_c in the set of ours:
//!    rel_pos = its position − ours, rel_vel = its broadcast v_j − our ṗ of (U2) (as
//!    world-sim computes them for a unicycle). The nearest [`MAX_NEIGHBORS`] are kept, sorted by id.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use fluidswarm_drive::Unicycle;
use fluidswarm_fdl::{Neighbor, ObstaclePoint};
use fluidswarm_protocol::{
    Authority, DriveReading, FieldBroadcast, Refusal, RefusalTally, SensorFrame, Wheels,
    MAX_NEIGHBORS, MAX_OBSTACLE_POINTS, PROTOCOL_VERSION,
};
use fluidswarm_ros2::{LaserScan, Pose2};
use nalgebra::Vector2;

/// The robot's planar odometry: pose and wheel speeds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Odom {
    /// [m], shared frame.
    pub x: f64,
    pub y: f64,
    /// θ [rad].
    pub heading: f64,
    /// Forward speed v [m/s] and turn rate ω [rad/s].
    pub wheels: Wheels,
}

/// Why no frame can be built now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NotReady {
    /// Nothing heard yet on this input.
    Waiting(&'static str),
    /// This input is older than the stale timeout.
    Stale(&'static str),
}

impl std::fmt::Display for NotReady {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NotReady::Waiting(what) => write!(f, "waiting for the first {what}"),
            NotReady::Stale(what) => write!(f, "{what} is stale"),
        }
    }
}

/// A broadcast [`FieldInputs::heard`] did not keep: why, and whether it is its sender's
/// first refusal (the one to log).
#[derive(Debug, Clone, PartialEq)]
pub struct Refused {
    pub why: Refusal,
    pub first: bool,
}

/// What a field robot knows of the others, to check their claims against.
#[derive(Debug, Clone)]
pub struct Known {
    /// Every robot's parameters: the CCL's set in force, or the scenario's.
    pub authority: Authority,
    /// The run's robots are ids below this (`robots.count`); `None`: not known (no
    /// scenario), any id is taken.
    pub robots: Option<u32>,
    /// The world's bounds [x_min, y_min, x_max, y_max] [m], if known.
    pub bounds: Option<[f64; 4]>,
}

/// The latest inputs of one field robot.
#[derive(Debug, Clone)]
pub struct FieldInputs {
    id: u32,
    /// Input timeout (`--stale-ms`).
    stale: Duration,
    /// How long a neighbour's broadcast counts as heard.
    fresh: Duration,
    odom: Option<(Odom, Instant)>,
    scan: Option<(LaserScan, Instant)>,
    heard: BTreeMap<u32, (FieldBroadcast, Instant)>,
    /// Scan returns this near a heard robot are that robot [m].
    mask: f64,
    /// The base, for ṗ of (U2) (rel_vel is measured against the steered point, as
    /// world-sim measures it); None: the axle centre's v·h.
    body: Option<Unicycle>,
    known: Known,
    refusals: RefusalTally,
}

/// Added to a body's radius for the mask: odometry and timing errors of the two robots.
pub const MASK_MARGIN: f64 = 0.05;

impl FieldInputs {
    /// Inputs of robot `id`, stale after `stale`; a neighbour's broadcast is heard for
    /// three control periods `dt` (a lost packet or two is no departure).
    pub fn new(id: u32, stale: Duration, dt: Duration) -> FieldInputs {
        FieldInputs {
            id,
            stale,
            fresh: dt * 3,
            odom: None,
            scan: None,
            heard: BTreeMap::new(),
            mask: MASK_MARGIN,
            body: None,
            known: Known {
                authority: Authority::new(fluidswarm_fdl::FluidParams::default()),
                robots: None,
                bounds: None,
            },
            refusals: RefusalTally::default(),
        }
    }

    /// What the robot knows of the others (module doc, rule 4).
    pub fn with_known(mut self, known: Known) -> FieldInputs {
        self.known = known;
        self
    }

    /// What the robot knows of the others now.
    pub fn known(&self) -> &Known {
        &self.known
    }

    /// Check the others against a new parameter set from now on (the CCL's, applied).
    pub fn set_authority(&mut self, authority: Authority) {
        self.known.authority = authority;
    }

    /// Broadcasts refused so far, per sender.
    pub fn refusals(&self) -> &RefusalTally {
        &self.refusals
    }

    /// The base this robot drives. Its ṗ (U2) is the velocity a neighbour's is measured
    /// against, and the other robots are taken to be discs of its radius (a swarm of one
    /// kind of base): scan returns within radius + [`MASK_MARGIN`] of one are masked.
    pub fn with_body(mut self, body: Unicycle) -> FieldInputs {
        if body.radius.is_finite() && body.radius >= 0.0 {
            self.mask = body.radius + MASK_MARGIN;
        }
        self.body = Some(body);
        self
    }

    /// Scan returns within this of a heard robot's position are dropped [m].
    pub fn mask_radius(&self) -> f64 {
        self.mask
    }

    /// How long a neighbour's broadcast counts as heard.
    pub fn fresh(&self) -> Duration {
        self.fresh
    }

    pub fn odometry(&mut self, odom: Odom, now: Instant) {
        self.odom = Some((odom, now));
    }

    pub fn latest_odometry(&self) -> Option<Odom> {
        self.odom.map(|(o, _)| o)
    }

    pub fn scan(&mut self, scan: LaserScan, now: Instant) {
        self.scan = Some((scan, now));
    }

    /// Keep `b` as its sender's latest unless it is ours or older than the one held, and
    /// if its claims pass (module doc, rule 4). `Ok`: whether it was kept.
    pub fn heard(&mut self, b: FieldBroadcast, now: Instant) -> Result<bool, Refused> {
        if b.id == self.id {
            return Ok(false);
        }
        let adopted = self.check(&b).map_err(|why| Refused {
            first: self.refusals.note(b.id),
            why,
        })?;
        if self.heard.get(&b.id).is_some_and(|(h, _)| b.time < h.time) {
            return Ok(false);
        }
        self.heard.insert(
            b.id,
            (
                FieldBroadcast {
                    broadcast: adopted,
                    ..b
                },
                now,
            ),
        );
        Ok(true)
    }

    /// `b`'s broadcast as this robot adopts it, or why not.
    fn check(&self, b: &FieldBroadcast) -> Result<fluidswarm_protocol::Broadcast, Refusal> {
        if let Some(n) = self.known.robots.filter(|&n| b.id >= n) {
            return Err(Refusal {
                field: "id",
                detail: format!("robot {} is none of the run's robots 0..{n}", b.id),
            });
        }
        if let Some([x0, y0, x1, y1]) = self.known.bounds {
            let [x, y] = b.position;
            if !(x0..=x1).contains(&x) || !(y0..=y1).contains(&y) {
                return Err(Refusal {
                    field: "position",
                    detail: format!("({x}, {y}) is outside the world [{x0}, {y0}, {x1}, {y1}]"),
                });
            }
        }
        self.known.authority.adopt(b.id, &b.broadcast)
    }

    /// The frame of control tick `tick` at `time` [s], or why there is none.
    pub fn frame(
        &mut self,
        tick: u64,
        time: f64,
        sensing_radius: f64,
        now: Instant,
    ) -> Result<SensorFrame, NotReady> {
        let (odom, at) = self.odom.ok_or(NotReady::Waiting("odometry"))?;
        let (scan, scan_at) = self.scan.as_ref().ok_or(NotReady::Waiting("scan"))?;
        if now.saturating_duration_since(at) > self.stale {
            return Err(NotReady::Stale("odometry"));
        }
        if now.saturating_duration_since(*scan_at) > self.stale {
            return Err(NotReady::Stale("scan"));
        }
        let here = [odom.x, odom.y];
        let h = [odom.heading.cos(), odom.heading.sin()];
        let velocity = [odom.wheels.v * h[0], odom.wheels.v * h[1]];
        let own = self
            .body
            .map_or(velocity, |b| b.point_velocity(odom.heading, odom.wheels));
        let pose = Pose2 {
            x: odom.x,
            y: odom.y,
            heading: odom.heading,
        };
        // Forget senders not heard for long, so the table holds only the living.
        let fresh = self.fresh;
        self.heard
            .retain(|_, (_, t)| now.saturating_duration_since(*t) <= fresh);
        // Where each heard robot is now: its position moved on for the broadcast's age.
        let bodies: Vec<[f64; 2]> = self
            .heard
            .values()
            .map(|(b, at)| {
                let age = now.saturating_duration_since(*at).as_secs_f64();
                [
                    b.position[0] + b.velocity[0] * age,
                    b.position[1] + b.velocity[1] * age,
                ]
            })
            .collect();
        let mask = self.mask;
        let mut obstacles: Vec<ObstaclePoint> =
            fluidswarm_ros2::scan_obstacles(scan, pose, sensing_radius)
                .into_iter()
                .filter(|p| {
                    bodies
                        .iter()
                        .all(|q| (p[0] - q[0]).hypot(p[1] - q[1]) > mask)
                })
                .map(|p| {
                    let (dx, dy) = (p[0] - here[0], p[1] - here[1]);
                    ObstaclePoint {
                        range: dx.hypot(dy),
                        bearing: dy.atan2(dx),
                    }
                })
                .filter(|o| o.range.is_finite() && o.bearing.is_finite())
                .collect();
        obstacles.sort_by(|a, b| a.range.total_cmp(&b.range));
        obstacles.truncate(MAX_OBSTACLE_POINTS);
        let mut neighbors: Vec<(f64, Neighbor)> = self
            .heard
            .values()
            .filter_map(|(b, _)| {
                let rel = Vector2::new(b.position[0] - here[0], b.position[1] - here[1]);
                let r = rel.norm();
                // The set's R_c (what `heard` kept), never a claimed one.
                (r.is_finite() && r <= b.broadcast.comm_radius).then(|| {
                    let v = b.broadcast.velocity;
                    (
                        r,
                        Neighbor {
                            id: b.id,
                            rel_pos: rel,
                            rel_vel: Vector2::new(v[0] - own[0], v[1] - own[1]),
                            flow: b.broadcast.flow,
                            mass: b.broadcast.mass,
                            viscosity: b.broadcast.viscosity,
                            smoothing_length: b.broadcast.smoothing_length,
                        },
                    )
                })
            })
            .collect();
        neighbors.sort_by(|a, b| a.0.total_cmp(&b.0));
        neighbors.truncate(MAX_NEIGHBORS);
        let mut neighbors: Vec<Neighbor> = neighbors.into_iter().map(|(_, n)| n).collect();
        neighbors.sort_by_key(|n| n.id);

        Ok(SensorFrame {
            version: PROTOCOL_VERSION,
            id: self.id,
            tick,
            time,
            position: here,
            z: 0.0,
            velocity,
            obstacles,
            neighbors,
            params: None,
            drive: Some(DriveReading {
                heading: odom.heading,
                wheels: odom.wheels,
            }),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fluidswarm_fdl::FlowVars;
    use fluidswarm_protocol::Broadcast;

    const STALE: Duration = Duration::from_millis(500);
    const DT: Duration = Duration::from_millis(50);

    fn odom(x: f64, y: f64) -> Odom {
        Odom {
            x,
            y,
            heading: 0.0,
            wheels: Wheels { v: 0.5, omega: 0.0 },
        }
    }

    fn empty_scan() -> LaserScan {
        LaserScan {
            angle_min: -1.0,
            angle_max: 1.0,
            angle_increment: 0.5,
            range_min: 0.1,
            range_max: 5.0,
            ranges: vec![f32::INFINITY; 5],
            ..LaserScan::default()
        }
    }

    fn bc(id: u32, time: f64, position: [f64; 2]) -> FieldBroadcast {
        FieldBroadcast::new(
            id,
            time,
            position,
            [0.0, 0.0],
            Broadcast {
                // Nobody within R_d: ρ = 0, p = ρRT = 0 at T = T_amb.
                flow: FlowVars {
                    temperature: 1.0,
                    ..FlowVars::default()
                },
                velocity: [0.0, 0.25],
                mass: 1.0,
                viscosity: 0.0,
                smoothing_length: 0.8,
                comm_radius: 2.4,
                param_version: 0,
                param_epoch: 0,
            },
        )
    }

    #[test]
    fn no_frame_until_both_inputs_and_none_once_one_is_stale() {
        let t0 = Instant::now();
        let mut f = FieldInputs::new(1, STALE, DT);
        assert_eq!(f.frame(0, 0.0, 0.8, t0), Err(NotReady::Waiting("odometry")));
        f.odometry(odom(0.0, 0.0), t0);
        assert_eq!(f.frame(0, 0.0, 0.8, t0), Err(NotReady::Waiting("scan")));
        f.scan(empty_scan(), t0);
        assert!(f.frame(0, 0.0, 0.8, t0).is_ok());
        // At the timeout still fresh; past it stale.
        assert!(f.frame(1, 0.0, 0.8, t0 + STALE).is_ok());
        let late = t0 + STALE + Duration::from_millis(1);
        assert_eq!(f.frame(2, 0.0, 0.8, late), Err(NotReady::Stale("odometry")));
        f.odometry(odom(0.0, 0.0), late);
        assert_eq!(f.frame(2, 0.0, 0.8, late), Err(NotReady::Stale("scan")));
        f.scan(empty_scan(), late);
        assert!(f.frame(3, 0.0, 0.8, late).is_ok());
    }

    #[test]
    fn odometry_gives_position_heading_wheels_and_axle_velocity() {
        let t0 = Instant::now();
        let mut f = FieldInputs::new(1, STALE, DT);
        let mut o = odom(1.0, 2.0);
        o.heading = std::f64::consts::FRAC_PI_2;
        f.odometry(o, t0);
        f.scan(empty_scan(), t0);
        let fr = f.frame(7, 0.35, 0.8, t0).expect("ready");
        assert_eq!((fr.id, fr.tick, fr.position), (1, 7, [1.0, 2.0]));
        assert!(fr.velocity[0].abs() < 1e-12 && (fr.velocity[1] - 0.5).abs() < 1e-12);
        assert_eq!(fr.drive.map(|d| d.wheels), Some(o.wheels));
        assert!(fr.obstacles.is_empty());
        assert!(fluidswarm_protocol::Message::validate(&fr).is_ok());
    }

    #[test]
    fn beams_within_sensing_range_become_world_bearings() {
        let t0 = Instant::now();
        let mut f = FieldInputs::new(1, STALE, DT);
        let mut o = odom(1.0, 1.0);
        o.heading = std::f64::consts::FRAC_PI_2;
        f.odometry(o, t0);
        let mut s = empty_scan();
        // Beam 2 (straight ahead, +y in the world) at 0.5 m; beam 3 at 2 m, past R_s.
        s.ranges[2] = 0.5;
        s.ranges[3] = 2.0;
        f.scan(s, t0);
        let fr = f.frame(0, 0.0, 0.8, t0).expect("ready");
        assert_eq!(fr.obstacles.len(), 1, "{:?}", fr.obstacles);
        let o = fr.obstacles[0];
        assert!((o.range - 0.5).abs() < 1e-6);
        assert!((o.bearing - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
        // Control: with R_s past 2 m the far beam is kept too.
        assert_eq!(f.frame(1, 0.0, 2.5, t0).map(|f| f.obstacles.len()), Ok(2));
    }

    #[test]
    fn neighbours_are_the_fresh_ones_within_their_comm_radius() {
        let t0 = Instant::now();
        let mut f = FieldInputs::new(1, STALE, DT);
        f.odometry(odom(1.0, 0.0), t0);
        f.scan(empty_scan(), t0);
        assert_eq!(Ok(true), f.heard(bc(4, 10.0, [1.0, 2.0]), t0));
        assert_eq!(Ok(true), f.heard(bc(2, 10.0, [3.0, 0.0]), t0));
        // Beyond R_c = 2.4 of us: heard on the bus, not a neighbour.
        assert_eq!(Ok(true), f.heard(bc(3, 10.0, [5.0, 0.0]), t0));
        // Our own echo and an older broadcast of a sender are not adopted.
        assert_eq!(Ok(false), f.heard(bc(1, 11.0, [1.0, 0.5]), t0));
        assert_eq!(Ok(false), f.heard(bc(2, 9.0, [1.5, 0.0]), t0));
        let fr = f.frame(0, 0.0, 0.8, t0).expect("ready");
        let ids: Vec<u32> = fr.neighbors.iter().map(|n| n.id).collect();
        assert_eq!(ids, vec![2, 4]);
        assert_eq!(fr.neighbors[0].rel_pos, Vector2::new(2.0, 0.0));
        assert_eq!(fr.neighbors[1].rel_pos, Vector2::new(0.0, 2.0));
        // v_j (0, 0.25) − our (0.5, 0).
        assert_eq!(fr.neighbors[0].rel_vel, Vector2::new(-0.5, 0.25));
        // Three control periods later they are gone unless heard again.
        let later = t0 + DT * 3 + Duration::from_millis(1);
        assert_eq!(Ok(true), f.heard(bc(4, 10.1, [1.0, 2.0]), later));
        f.odometry(odom(1.0, 0.0), later);
        let fr = f.frame(1, 0.0, 0.8, later).expect("ready");
        let ids: Vec<u32> = fr.neighbors.iter().map(|n| n.id).collect();
        assert_eq!(ids, vec![4]);
    }

    #[test]
    fn a_turning_base_measures_rel_vel_against_its_steered_point() {
        let t0 = Instant::now();
        let body = Unicycle::default();
        assert!(body.lookahead > 0.0);
        let mut o = odom(1.0, 0.0);
        o.wheels = Wheels { v: 0.5, omega: 1.0 };
        let rel_vel = |f: &mut FieldInputs| {
            f.odometry(o, t0);
            f.scan(empty_scan(), t0);
            assert_eq!(Ok(true), f.heard(bc(2, 10.0, [2.0, 0.0]), t0));
            let fr = f.frame(0, 0.0, 0.8, t0).expect("ready");
            // The frame's own velocity stays the axle centre's v·h either way.
            assert_eq!(fr.velocity, [0.5, 0.0]);
            assert_eq!(fr.neighbors.len(), 1);
            fr.neighbors[0].rel_vel
        };
        // ṗ of (U2) at heading 0: (v, l·ω); v_j = (0, 0.25).
        let with_body = rel_vel(&mut FieldInputs::new(1, STALE, DT).with_body(body));
        let expected = Vector2::new(-0.5, 0.25 - body.lookahead);
        assert!((with_body - expected).norm() < 1e-12, "{with_body:?}");
        // Control: without a body, against the axle centre's v·h.
        let axle = rel_vel(&mut FieldInputs::new(1, STALE, DT));
        assert_eq!(axle, Vector2::new(-0.5, 0.25));
    }

    /// Robot 1 of a run of 6 robots in a 20 m world, on the default parameters.
    fn knowing() -> FieldInputs {
        FieldInputs::new(1, STALE, DT).with_known(Known {
            authority: Authority::new(fluidswarm_fdl::FluidParams::default()),
            robots: Some(6),
            bounds: Some([0.0, 0.0, 20.0, 20.0]),
        })
    }

    #[test]
    fn a_ghost_far_away_with_a_huge_range_is_refused_and_an_honest_neighbour_is_kept() {
        let t0 = Instant::now();
        let mut f = knowing();
        f.odometry(odom(1.0, 0.0), t0);
        f.scan(empty_scan(), t0);
        // F6: a spare id (7, no base) at (1000, 1000) claiming R_c = 1e300.
        let mut ghost = bc(7, 10.0, [1000.0, 1000.0]);
        ghost.broadcast.comm_radius = 1e300;
        let e = f.heard(ghost, t0).expect_err("a spare id");
        assert_eq!((e.why.field, e.first), ("id", true));
        assert_eq!(f.heard(ghost, t0).map_err(|e| e.first), Err(false));
        // A run robot's id at the ghost's place: outside the world.
        ghost.id = 5;
        assert_eq!(
            f.heard(ghost, t0).expect_err("outside").why.field,
            "position"
        );
        // In the world, at a run robot's id, naming the set: its R_c is the set's or it
        // is refused.
        ghost.position = [3.0, 0.0];
        assert_eq!(
            f.heard(ghost, t0).expect_err("R_c").why.field,
            "comm_radius"
        );
        assert_eq!(f.refusals().by_sender().get(&7), Some(&2));
        assert_eq!(f.refusals().total(), 4);
        // Control: the honest robot 2 beside us is a neighbour.
        assert_eq!(f.heard(bc(2, 10.0, [3.0, 0.0]), t0), Ok(true));
        let fr = f.frame(0, 0.0, 0.8, t0).expect("ready");
        let ids: Vec<u32> = fr.neighbors.iter().map(|n| n.id).collect();
        assert_eq!(ids, vec![2]);
    }

    #[test]
    fn a_pull_by_negative_pressure_is_refused_and_a_sender_mid_change_gets_the_sets_radii() {
        let t0 = Instant::now();
        let mut f = knowing();
        f.odometry(odom(1.0, 1.0), t0);
        f.scan(empty_scan(), t0);
        // F7: robot 3's credentials 0.4 m from us claiming p = −1e6.
        let mut pull = bc(3, 10.0, [1.4, 1.0]);
        pull.broadcast.flow.pressure = -1e6;
        assert_eq!(f.heard(pull, t0).expect_err("p < 0").why.field, "pressure");
        assert!(f
            .frame(0, 0.0, 0.8, t0)
            .expect("ready")
            .neighbors
            .is_empty());
        // A sender still on another set claims R_c = 1000: kept with the set's 2.4, so
        // from 5 m away it is no neighbour.
        let mut old = bc(4, 10.0, [6.0, 1.0]);
        old.broadcast.param_version = 3;
        old.broadcast.comm_radius = 1000.0;
        assert_eq!(f.heard(old, t0), Ok(true));
        assert!(f
            .frame(1, 0.0, 0.8, t0)
            .expect("ready")
            .neighbors
            .is_empty());
        // Control: the same sender 2 m away is one.
        old.position = [3.0, 1.0];
        old.time = 11.0;
        assert_eq!(f.heard(old, t0), Ok(true));
        let fr = f.frame(2, 0.0, 0.8, t0).expect("ready");
        assert_eq!(fr.neighbors.len(), 1);
        assert_eq!(fr.neighbors[0].id, 4);
    }

    #[test]
    fn scan_returns_on_a_heard_robot_are_masked_and_walls_are_not() {
        let t0 = Instant::now();
        let body = Unicycle {
            radius: 0.1,
            ..Unicycle::default()
        };
        let mut f = FieldInputs::new(1, STALE, DT).with_body(body);
        assert!((f.mask_radius() - 0.15).abs() < 1e-12);
        f.odometry(odom(0.0, 0.0), t0);
        let mut s = empty_scan();
        // Beam 2 (ahead, +x) returns at 0.5 m: robot 4's rim, robot 4 at 0.6 m.
        // Beam 4 (+1 rad) returns at 0.4 m: a wall, no robot there.
        s.ranges[2] = 0.5;
        s.ranges[4] = 0.4;
        f.scan(s, t0);
        // Control first: nobody heard, both are obstacles.
        assert_eq!(f.frame(0, 0.0, 0.8, t0).map(|f| f.obstacles.len()), Ok(2));
        let mut b = bc(4, 10.0, [0.6, 0.0]);
        assert_eq!(f.heard(b, t0), Ok(true));
        let fr = f.frame(1, 0.0, 0.8, t0).expect("ready");
        assert_eq!(fr.obstacles.len(), 1, "{:?}", fr.obstacles);
        assert!((fr.obstacles[0].range - 0.4).abs() < 1e-6);
        assert_eq!(fr.neighbors.len(), 1);
        // A robot that broadcast from 0.8 m away and moves at 2 m/s toward us is masked
        // where it is 0.1 s later, not where it said.
        b.position = [0.8, 0.0];
        b.velocity = [-2.0, 0.0];
        b.time = 11.0;
        assert_eq!(f.heard(b, t0), Ok(true));
        let later = t0 + Duration::from_millis(100);
        f.odometry(odom(0.0, 0.0), later);
        let fr = f.frame(2, 0.0, 0.8, later).expect("ready");
        assert_eq!(fr.obstacles.len(), 1, "{:?}", fr.obstacles);
        // Without the prediction (the same broadcast, heard just now) it is a wall.
        b.time = 12.0;
        assert_eq!(f.heard(b, later), Ok(true));
        assert_eq!(
            f.frame(3, 0.0, 0.8, later).map(|f| f.obstacles.len()),
            Ok(2)
        );
    }
}
