//! The pure per-robot logic: one `fdl::Controller` plus the bookkeeping that makes it
//! safe to drive from an unreliable bus (stale ticks, parameter versions). No bus, no
//! clock — the in-process oracle runs the very same code.
//!
//! A unicycle body ([`Brain::with_body`]) is driven around the unchanged FDL: the FDL is
//! told the velocity of the point ahead of the axle, ṗ of (U2), and the velocity it asks
//! for is turned into the wheel command (v, ω) of (U3)–(U4) (`fluidswarm_drive`).
//!
//! A disc body works in configuration space: the robot knows its radius r, so it gives the
//! FDL each obstacle point's clearance from its rim, max(range − r, 1 mm), where a point body
//! gives the range from its centre. The boundary terms (43)–(46) then keep the disc, not
//! its centre, off an obstacle, as they keep a point off an obstacle grown by r. Its
//! sensor reaches R_s beyond the rim ([`Brain::obstacle_reach`]).

use fluidswarm_drive::Unicycle;
use fluidswarm_fdl::{Controller, Diagnostics, FluidParams, Guidance, ObstaclePoint, ParamError};
use fluidswarm_protocol::{Broadcast, ParamSet, ParamStamp, RobotOutput, SensorFrame};
use nalgebra::Vector2;

/// The smallest clearance [m] a disc body gives the FDL for an obstacle point: one at or
/// inside its rim is taken 1 mm off it, since a point at range 0 has no direction and the
/// FDL could build no surface from it (k of (43) is then 6·10⁻⁴ at R_s = 0.8 m).
const MIN_CLEARANCE: f64 = 1e-3;

/// One robot's brain (Listing 1 for robot `id`).
#[derive(Debug, Clone)]
pub struct Brain {
    id: u32,
    controller: Controller,
    /// The applied set's (epoch, version); (0, 0) = the initial (scenario) parameters, so
    /// any CCL set replaces them.
    params: ParamStamp,
    /// Tick of the last frame handled; later frames must be newer.
    last_tick: Option<u64>,
    last_diagnostics: Diagnostics,
    /// A unicycle body's limits and look-ahead; `None` for a point body.
    body: Option<Unicycle>,
}

impl Brain {
    /// A brain with validated initial parameters and guidance (Listing 1 step 0).
    pub fn new(id: u32, params: FluidParams, guidance: Guidance) -> Result<Brain, ParamError> {
        Ok(Brain {
            id,
            controller: Controller::new(params, guidance)?,
            params: ParamStamp::default(),
            last_tick: None,
            last_diagnostics: Diagnostics::default(),
            body: None,
        })
    }

    /// The same brain for a unicycle body (`Some`) or a point body (`None`).
    pub fn with_body(mut self, body: Option<Unicycle>) -> Brain {
        self.body = body;
        self
    }

    /// Whether this frame's body is the one this brain drives: a unicycle brain needs the
    /// frame's heading, and a point brain's velocity would not move a unicycle.
    pub fn body_matches(&self, frame: &SensorFrame) -> bool {
        self.body.is_some() == frame.drive.is_some()
    }

    pub fn id(&self) -> u32 {
        self.id
    }

    /// The radius of this robot's body [m]: a unicycle's disc, 0 for a point.
    pub fn body_radius(&self) -> f64 {
        self.body.map_or(0.0, |u| u.radius)
    }

    /// How far from its centre the robot takes obstacle points [m]: R_s beyond its rim,
    /// R_s + r (a point: R_s). The world's sensor and a field robot's scan cut there.
    pub fn obstacle_reach(&self) -> f64 {
        self.controller.params().sensing_radius + self.body_radius()
    }

    /// The applied parameter set's version (0 until the CCL's first set).
    pub fn param_version(&self) -> u64 {
        self.params.version
    }

    /// The applied parameter set's (epoch, version).
    pub fn params(&self) -> ParamStamp {
        self.params
    }

    /// Whether this frame names a parameter set newer than the one applied: the node must
    /// apply it ([`Brain::apply_params`]) before [`Brain::on_frame`].
    pub fn needs(&self, frame: &SensorFrame) -> Option<ParamStamp> {
        frame.params.filter(|want| *want > self.params)
    }

    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The tick of the last frame handled, if any.
    pub fn last_tick(&self) -> Option<u64> {
        self.last_tick
    }

    /// Diagnostics of the last handled tick.
    pub fn last_diagnostics(&self) -> &Diagnostics {
        &self.last_diagnostics
    }

    /// Forget the last tick, so a restarted world (whose ticks start again from 0) is
    /// followed. Called by the node once frames have stopped for long.
    pub fn reset_ticks(&mut self) {
        self.last_tick = None;
    }

    /// Whether [`Brain::on_frame`] would answer this frame: it is this robot's and its
    /// tick is newer than the last handled. Only such frames prove the world is talking
    /// to us; a stale one (a forged frame at `u64::MAX` makes every later one stale) must
    /// not keep the node from announcing itself again.
    pub fn accepts(&self, frame: &SensorFrame) -> bool {
        frame.id == self.id && self.last_tick.is_none_or(|t| frame.tick > t)
    }

    /// One control tick (Listing 1 steps 2–13) for a frame of this robot.
    ///
    /// `None` — nothing to send — for a frame of another robot, or one whose tick is not
    /// newer than the last handled (a duplicate or a reordered late frame: answering it
    /// would advance guidance twice for one tick).
    pub fn on_frame(&mut self, frame: &SensorFrame) -> Option<RobotOutput> {
        if !self.accepts(frame) {
            return None;
        }
        self.last_tick = Some(frame.tick);
        let drive = self.body.zip(frame.drive);
        // (U2): the FDL steers the point ahead of the axle, so it starts from that
        // point's velocity.
        let own = drive.map_or(frame.velocity, |(u, d)| {
            u.point_velocity(d.heading, d.wheels)
        });
        // Configuration space: the clearance of each point from the disc's rim, at least
        // MIN_CLEARANCE so that a point in contact keeps the bearing its surface needs.
        let grown: Vec<ObstaclePoint>;
        let obstacles = match drive.map(|(u, _)| u.radius).filter(|r| *r > 0.0) {
            Some(r) => {
                grown = frame
                    .obstacles
                    .iter()
                    .map(|o| ObstaclePoint {
                        range: (o.range - r).max(MIN_CLEARANCE),
                        bearing: o.bearing,
                    })
                    .collect();
                &grown[..]
            }
            None => &frame.obstacles[..],
        };
        let out = self.controller.tick(
            Vector2::new(frame.position[0], frame.position[1]),
            Vector2::new(own[0], own[1]),
            &frame.neighbors,
            obstacles,
        );
        self.last_diagnostics = out.diagnostics;
        let p = self.controller.params();
        let velocity = [out.velocity.x, out.velocity.y];
        let mut reply = RobotOutput::new(
            self.id,
            frame.tick,
            velocity,
            Broadcast {
                flow: out.flow,
                velocity,
                mass: p.mass,
                viscosity: p.viscosity,
                smoothing_length: p.smoothing_length(),
                comm_radius: p.communication_radius,
                param_version: self.params.version,
                param_epoch: self.params.epoch,
            },
        );
        reply.wheels = drive.map(|(u, d)| u.command(d.heading, velocity));
        Some(reply)
    }

    /// Apply the CCL's parameter set (Listing 1 step 14) if its (epoch, version) is
    /// strictly newer than the applied one; returns whether it was applied. A set whose
    /// values for this robot are invalid is refused as a whole and the old parameters,
    /// guidance and version are kept.
    pub fn apply_params(&mut self, set: &ParamSet) -> Result<bool, ParamError> {
        if set.stamp() <= self.params {
            return Ok(false);
        }
        let (params, guidance, force) = set.for_robot(self.id);
        // Stage on a copy so a refusal half-way leaves nothing changed. Rare (a CCL
        // update), so the clone is no per-tick cost.
        let mut staged = self.controller.clone();
        staged.set_params(params)?;
        staged.set_guidance(guidance)?;
        staged.set_extra_force(Vector2::new(force[0], force[1]))?;
        self.controller = staged;
        self.params = set.stamp();
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fluidswarm_fdl::{FlowVars, Neighbor};
    use fluidswarm_protocol::{RobotOverride, PROTOCOL_VERSION};

    fn frame(id: u32, tick: u64, neighbors: Vec<Neighbor>) -> SensorFrame {
        SensorFrame {
            version: PROTOCOL_VERSION,
            id,
            tick,
            time: tick as f64 * 0.05,
            position: [0.0, 0.0],
            z: 0.0,
            velocity: [0.5, -0.25],
            obstacles: Vec::new(),
            neighbors,
            params: None,
            drive: None,
        }
    }

    fn neighbor(id: u32, x: f64, y: f64) -> Neighbor {
        Neighbor {
            id,
            rel_pos: Vector2::new(x, y),
            rel_vel: Vector2::zeros(),
            flow: FlowVars::default(),
            mass: 1.0,
            viscosity: 0.0,
            smoothing_length: 0.8,
        }
    }

    fn brain(id: u32) -> Result<Brain, ParamError> {
        Brain::new(id, FluidParams::default(), Guidance::None)
    }

    #[test]
    fn no_neighbours_means_standing_still() -> Result<(), ParamError> {
        // Empty support domain: damping (48) stops the robot even though it was moving.
        let mut b = brain(3)?;
        let out = b.on_frame(&frame(3, 1, vec![]));
        let out = out.ok_or(ParamError::Relation("no output".into()))?;
        assert_eq!(out.velocity, [0.0, 0.0]);
        assert_eq!(out.broadcast.velocity, [0.0, 0.0]);
        Ok(())
    }

    #[test]
    fn output_carries_id_tick_version_and_broadcast() -> Result<(), ParamError> {
        let mut b = brain(7)?;
        let out = b
            .on_frame(&frame(
                7,
                42,
                vec![neighbor(8, 1.0, 0.0), neighbor(9, 0.0, 1.2)],
            ))
            .ok_or(ParamError::Relation("no output".into()))?;
        assert_eq!(out.version, PROTOCOL_VERSION);
        assert_eq!((out.id, out.tick), (7, 42));
        assert_eq!(out.broadcast.param_version, 0);
        let p = FluidParams::default();
        assert_eq!(out.broadcast.mass, p.mass);
        assert_eq!(out.broadcast.viscosity, p.viscosity);
        assert_eq!(out.broadcast.smoothing_length, p.smoothing_length());
        assert_eq!(out.broadcast.comm_radius, p.communication_radius);
        assert_eq!(out.broadcast.velocity, out.velocity);
        assert!(out.velocity.iter().all(|v| v.is_finite()));
        assert!(fluidswarm_protocol::Message::validate(&out).is_ok());
        assert_eq!(b.last_tick(), Some(42));
        Ok(())
    }

    #[test]
    fn duplicate_and_older_ticks_are_ignored() -> Result<(), ParamError> {
        let mut b = brain(1)?;
        assert!(b.on_frame(&frame(1, 5, vec![])).is_some());
        assert!(b.on_frame(&frame(1, 5, vec![])).is_none());
        assert!(b.on_frame(&frame(1, 4, vec![])).is_none());
        assert!(b.on_frame(&frame(1, 6, vec![])).is_some());
        // Another robot's frame is not ours to answer.
        assert!(b.on_frame(&frame(2, 7, vec![])).is_none());
        assert_eq!(b.last_tick(), Some(6));
        // A restarted world counts from 0 again.
        b.reset_ticks();
        assert!(b.on_frame(&frame(1, 0, vec![])).is_some());
        Ok(())
    }

    #[test]
    fn a_frame_at_the_last_tick_wedges_only_until_reset() -> Result<(), ParamError> {
        let mut b = brain(1)?;
        assert!(b.on_frame(&frame(1, 3, vec![])).is_some());
        assert!(b.on_frame(&frame(1, u64::MAX, vec![])).is_some());
        // Every real frame is stale now, and says so before any work is done.
        assert!(!b.accepts(&frame(1, 4, vec![])));
        assert!(b.on_frame(&frame(1, 4, vec![])).is_none());
        assert!(!b.accepts(&frame(1, u64::MAX, vec![])));
        b.reset_ticks();
        assert!(b.accepts(&frame(1, 5, vec![])));
        assert!(b.on_frame(&frame(1, 5, vec![])).is_some());
        Ok(())
    }

    #[test]
    fn only_strictly_newer_param_sets_apply() -> Result<(), ParamError> {
        let mut b = brain(1)?;
        let p2 = FluidParams {
            mass: 2.0,
            ..Default::default()
        };
        let mut set = ParamSet::new(3, p2.clone(), Guidance::None);
        assert!(b.apply_params(&set)?);
        assert_eq!(b.param_version(), 3);
        assert_eq!(b.controller().params().mass, 2.0);

        // Equal and older versions change nothing.
        set.global.mass = 5.0;
        assert!(!b.apply_params(&set)?);
        set.param_version = 2;
        assert!(!b.apply_params(&set)?);
        assert_eq!(b.controller().params().mass, 2.0);

        let out = b
            .on_frame(&frame(1, 1, vec![]))
            .ok_or(ParamError::Relation("no output".into()))?;
        assert_eq!(out.broadcast.param_version, 3);
        assert_eq!(out.broadcast.mass, 2.0);
        Ok(())
    }

    #[test]
    fn invalid_param_set_is_refused_and_old_kept() -> Result<(), ParamError> {
        let mut b = brain(4)?;
        assert!(b.apply_params(&ParamSet::new(1, FluidParams::default(), Guidance::None))?);
        let bad = ParamSet::new(
            2,
            FluidParams {
                mass: -1.0,
                ..Default::default()
            },
            Guidance::None,
        );
        assert!(b.apply_params(&bad).is_err());
        assert_eq!(b.param_version(), 1);
        assert_eq!(b.controller().params().mass, 1.0);

        // Valid params but an invalid override force for this robot: refused whole.
        let mut bad = ParamSet::new(
            2,
            FluidParams {
                mass: 3.0,
                ..Default::default()
            },
            Guidance::None,
        );
        bad.overrides.push(RobotOverride {
            ids: vec![4],
            params: None,
            guidance: None,
            body_force: Some([f64::NAN, 0.0]),
        });
        assert!(b.apply_params(&bad).is_err());
        assert_eq!(b.param_version(), 1);
        assert_eq!(b.controller().params().mass, 1.0);
        Ok(())
    }

    #[test]
    fn overrides_for_this_robot_apply() -> Result<(), ParamError> {
        let mut b = brain(4)?;
        let mut set = ParamSet::new(1, FluidParams::default(), Guidance::None);
        set.overrides.push(RobotOverride {
            ids: vec![4],
            params: Some(FluidParams {
                viscosity: 0.5,
                ..Default::default()
            }),
            guidance: None,
            body_force: None,
        });
        assert!(b.apply_params(&set)?);
        assert_eq!(b.controller().params().viscosity, 0.5);
        Ok(())
    }

    /// A unicycle facing +x with an obstacle wall close ahead and to its left.
    fn unicycle_frame(heading: f64) -> SensorFrame {
        // A neighbour to the right, so that (48) does not stop a robot that hears nobody.
        let mut f = frame(1, 0, vec![neighbor(2, 0.0, -0.9)]);
        f.velocity = [0.0, 0.0];
        f.obstacles = (0..5)
            .map(|k| fluidswarm_fdl::ObstaclePoint {
                range: 0.4,
                bearing: 0.3 * f64::from(k) - 0.6,
            })
            .collect();
        f.drive = Some(fluidswarm_protocol::DriveReading {
            heading,
            wheels: fluidswarm_protocol::Wheels::default(),
        });
        f
    }

    #[test]
    fn a_unicycle_brain_answers_with_the_wheel_command_of_the_fdl_velocity() {
        let body = Unicycle::default();
        let mut b = Brain::new(1, FluidParams::default(), Guidance::None)
            .expect("valid")
            .with_body(Some(body));
        let f = unicycle_frame(0.0);
        assert!(b.body_matches(&f));
        let out = b.on_frame(&f).expect("answered");
        let w = out.wheels.expect("a unicycle brain sends wheels");
        // The FDL pushes away from the wall ahead (−x) and from the neighbour on the right
        // (+y): the wheels back off and turn left.
        assert!(
            out.velocity[0] < 0.0 && out.velocity[1] > 0.0,
            "{:?}",
            out.velocity
        );
        assert_eq!(w, body.command(0.0, out.velocity));
        assert!(w.v < 0.0 && w.omega > 0.0, "{w:?}");
        // The same wall seen by a point brain at the disc's clearance from it (its range
        // less the body radius): same FDL velocity (the start state is at rest either
        // way), no wheels.
        let mut point = Brain::new(1, FluidParams::default(), Guidance::None).expect("valid");
        let mut pf = f.clone();
        pf.drive = None;
        for o in &mut pf.obstacles {
            o.range -= body.radius;
        }
        let pout = point.on_frame(&pf).expect("answered");
        assert_eq!(pout.wheels, None);
        assert_eq!(pout.velocity, out.velocity);
    }

    #[test]
    fn a_unicycle_brain_starts_from_the_velocity_of_the_point_ahead() {
        let body = Unicycle::default();
        let params = FluidParams::default();
        let mut b = Brain::new(1, params.clone(), Guidance::None)
            .expect("valid")
            .with_body(Some(body));
        // Turning in place: the axle centre is still, the point ahead moves at d·ω.
        let mut f = frame(1, 0, Vec::new());
        f.velocity = [0.0, 0.0];
        let wheels = fluidswarm_protocol::Wheels { v: 0.0, omega: 2.0 };
        f.drive = Some(fluidswarm_protocol::DriveReading {
            heading: 0.0,
            wheels,
        });
        let out = b.on_frame(&f).expect("answered");
        let mut point = Brain::new(1, params, Guidance::None).expect("valid");
        let mut pf = f.clone();
        pf.drive = None;
        pf.velocity = body.point_velocity(0.0, wheels);
        assert_eq!(pf.velocity, [0.0, 0.2]);
        // Its FDL ran on ṗ = (0, 0.2), exactly as a point moving so would.
        assert_eq!(
            point.on_frame(&pf).expect("answered").velocity,
            out.velocity
        );
    }

    #[test]
    fn a_brain_knows_when_its_body_is_not_the_frames() {
        let point = Brain::new(1, FluidParams::default(), Guidance::None).expect("valid");
        let uni = point.clone().with_body(Some(Unicycle::default()));
        let f = unicycle_frame(0.0);
        assert!(!point.body_matches(&f));
        assert!(uni.body_matches(&f));
        let mut pf = f;
        pf.drive = None;
        assert!(point.body_matches(&pf));
        assert!(!uni.body_matches(&pf));
    }

    /// A field robot at rest facing +x with one neighbour at `rel`; its wheel command.
    fn field_turn(params: FluidParams, rel: [f64; 2]) -> fluidswarm_protocol::Wheels {
        let mut b = Brain::new(1, params, Guidance::None)
            .expect("valid")
            .with_body(Some(Unicycle::default()));
        let mut f = frame(1, 0, vec![neighbor(2, rel[0], rel[1])]);
        f.velocity = [0.0, 0.0];
        f.drive = Some(fluidswarm_protocol::DriveReading {
            heading: 0.0,
            wheels: fluidswarm_protocol::Wheels::default(),
        });
        b.on_frame(&f)
            .and_then(|o| o.wheels)
            .expect("a unicycle brain answers wheels")
    }

    #[test]
    fn a_liquid_turns_toward_a_neighbour_and_a_gas_away() {
        let liquid = FluidParams {
            compressibility: fluidswarm_fdl::params::Compressibility::Liquid,
            ..FluidParams::default()
        };
        let gas = FluidParams::default();
        // Neighbour on the left at 1.2 m, inside R_d = 1.6: the liquid's negative
        // pressure (37) pulls (turn left, ω > 0), the gas pushes (ω < 0).
        let l = field_turn(liquid.clone(), [0.0, 1.2]);
        let g = field_turn(gas.clone(), [0.0, 1.2]);
        assert!(l.omega > 0.1, "liquid {l:?}");
        assert!(g.omega < -0.1, "gas {g:?}");
        // Beyond R_d (2.0 m, still within R_c = 2.4): the support domain is empty, no
        // SPH force acts and (48) holds the robot still, liquid or gas. Nothing in the
        // FDL attracts a robot it only hears.
        for p in [liquid, gas] {
            assert_eq!(
                field_turn(p, [0.0, 2.0]),
                fluidswarm_protocol::Wheels::default()
            );
        }
    }

    #[test]
    fn a_disc_body_feels_an_obstacle_from_its_rim_as_a_point_feels_it_grown_by_the_radius() {
        // The wall ahead of unicycle_frame at range `at` from the centre; the FDL's answer
        // (velocity and the proximity k of (43)) of a brain with body radius `r`.
        let answer = |r: f64, at: f64| {
            let mut f = unicycle_frame(0.0);
            for o in &mut f.obstacles {
                o.range = at;
            }
            let body = Unicycle {
                radius: r,
                ..Unicycle::default()
            };
            let mut b = Brain::new(1, FluidParams::default(), Guidance::None)
                .expect("valid")
                .with_body(Some(body));
            let out = b.on_frame(&f).expect("answered");
            (out.velocity, b.last_diagnostics().proximity)
        };
        // A disc of 0.1 m whose centre is 0.5 m off the wall is 0.4 m off it with its rim:
        // it answers as a zero-radius body at 0.4 m, bit for bit.
        let disc = answer(0.1, 0.5);
        assert_eq!(disc, answer(0.0, 0.4));
        // Control: at 0.5 m a zero-radius body feels the wall less (a larger k).
        let point = answer(0.0, 0.5);
        assert!(point.1 > disc.1, "k {} against {}", point.1, disc.1);
        assert_ne!(point.0, disc.0);
        // In contact (the rim past the wall) the clearance is 1 mm, not negative: k ≈ 0,
        // and the wall still pushes (the FDL built its surface).
        let contact = answer(0.1, 0.05);
        assert!(contact.1 < 1e-3, "k {}", contact.1);
        assert!(contact.0[0] < 0.0, "{:?}", contact.0);
        // The sensor reaches R_s beyond the rim.
        let b = |r: f64| {
            Brain::new(1, FluidParams::default(), Guidance::None)
                .expect("valid")
                .with_body(Some(Unicycle {
                    radius: r,
                    ..Unicycle::default()
                }))
        };
        let rs = FluidParams::default().sensing_radius;
        assert_eq!(b(0.1).obstacle_reach(), rs + 0.1);
        assert_eq!(b(0.0).obstacle_reach(), rs);
        assert_eq!(
            brain(1).expect("valid").obstacle_reach(),
            rs,
            "a point body"
        );
    }

    #[test]
    fn a_wall_on_the_front_left_turns_a_field_robot_right() {
        // tests/scenarios/field.toml: a liquid, (48) over the neighbours heard; the only
        // neighbour 2 m behind, beyond R_d. A wall at 0.4 m from 20° to 70°.
        let params = FluidParams {
            compressibility: fluidswarm_fdl::params::Compressibility::Liquid,
            isolated: fluidswarm_fdl::params::IsolatedRule::Heard,
            ..FluidParams::default()
        };
        let mut f = frame(1, 0, vec![neighbor(2, -2.0, 0.0)]);
        f.velocity = [0.0, 0.0];
        f.drive = Some(fluidswarm_protocol::DriveReading {
            heading: 0.0,
            wheels: fluidswarm_protocol::Wheels::default(),
        });
        let answer = |f: &SensorFrame| {
            let mut b = Brain::new(1, params.clone(), Guidance::None)
                .expect("valid")
                .with_body(Some(Unicycle::default()));
            b.on_frame(f).and_then(|o| o.wheels).expect("wheels")
        };
        // Control: no wall, no force: still.
        assert_eq!(answer(&f), fluidswarm_protocol::Wheels::default());
        f.obstacles = (20..=70)
            .step_by(5)
            .map(|deg| fluidswarm_fdl::ObstaclePoint {
                range: 0.4,
                bearing: f64::from(deg).to_radians(),
            })
            .collect();
        let w = answer(&f);
        assert!(w.omega < -0.1 && w.v < 0.0, "{w:?}");
    }
}
