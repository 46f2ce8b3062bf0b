//! The control-path messages. Each struct's first field is `version`, checked by
//! [`crate::decode`] before anything else is parsed.

pub use fluidswarm_drive::Wheels;
use fluidswarm_fdl::{FlowVars, FluidParams, Guidance, Neighbor, ObstaclePoint};
use serde::{Deserialize, Serialize};

use crate::codec::{
    check, finite, finite2, non_negative, positive, DecodeError, Message, MAX_IDS_PER_OVERRIDE,
    MAX_NEIGHBORS, MAX_OBSTACLE_POINTS, MAX_OVERRIDES, MAX_REASON_CHARS,
};
use crate::guidance_wire;

/// robot-node → world-sim on `robot/<id>/hello`, repeated until the first frame arrives:
/// "I exist, put my body here". Spawning is the world's decision ([`Hello::spawn`] is a
/// request; world-sim refuses one inside an obstacle).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    pub version: u16,
    /// The robot's id; must match the id in the key it was published on.
    pub id: u32,
    /// Where the robot asks to be placed [m], world frame.
    pub spawn: [f64; 2],
    /// OS process id of the robot-node, for logs and for the launcher's bookkeeping.
    pub pid: u32,
}

/// robot-node → ccl-operator on `robot/<id>/applied`: the parameter set the robot runs,
/// sent when it changes and once a second, so the operator knows who lags without being
/// sent every robot's output every tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Applied {
    pub version: u16,
    /// The robot's id; must match the id in the key it was published on.
    pub id: u32,
    /// The set it runs.
    pub params: ParamStamp,
    /// That set's [`ParamSet::seal`], as received: the CCL adopts no stamp whose seal it
    /// did not make.
    pub seal: Seal,
}

/// world-sim → robot-node on `robot/<id>/frame`, once per tick: everything the robot's
/// sensors and radio give it (Ch. 4.3.1 c): its own GPS/odometry, the obstacle points
/// within R_s, and the neighbours whose broadcast the radio delivered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorFrame {
    pub version: u16,
    pub id: u32,
    /// The world's tick number; the reply [`RobotOutput::tick`] must repeat it.
    pub tick: u64,
    /// Simulated time [s] = tick · Δt.
    pub time: f64,
    /// Own position (GPS) [m], world frame.
    pub position: [f64; 2],
    /// Terrain height under the robot [m] (0 without terrain); the thesis's robots live in
    /// 3-D (Ch. 5.1.1 b) but move in 2-D.
    pub z: f64,
    /// Own velocity (odometry) [m/s], v_i^t of (40).
    pub velocity: [f64; 2],
    /// Sensed obstacle points within R_s, range + world-frame bearing.
    pub obstacles: Vec<ObstaclePoint>,
    /// Neighbours heard this tick, sorted by id.
    pub neighbors: Vec<Neighbor>,
    /// The CCL parameter set in force at this tick (lockstep with the CCL in the round):
    /// the robot runs exactly this set for this frame. `None`: apply sets as they arrive.
    pub params: Option<ParamStamp>,
    /// A unicycle body's heading and wheel odometry; `None` for a point body. `velocity`
    /// is then the axle centre's, v·(cos θ, sin θ).
    pub drive: Option<DriveReading>,
}

/// A unicycle's own odometry in a [`SensorFrame`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DriveReading {
    /// θ [rad], from +x counter-clockwise, in (−π, π].
    pub heading: f64,
    /// The forward speed and turn rate it moved with last tick.
    pub wheels: Wheels,
}

/// Which parameter set: the CCL's epoch (a new one when its state was lost) and the
/// version within it. Ordered epoch first, so any set of a newer epoch is newer.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
pub struct ParamStamp {
    pub epoch: u32,
    pub version: u64,
}

/// A [`ParamSet`]'s seal: 128 bits of an HMAC-SHA-256 (ccl-operator's `seal` module).
pub type Seal = [u8; 16];

impl std::fmt::Display for ParamStamp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "e{}.v{}", self.epoch, self.version)
    }
}

/// What a robot broadcasts after its tick; its neighbours receive it (one or more ticks
/// later, if the radio delivers it) as the `flow`, `mass`, `viscosity`, `smoothing_length`
/// and v_j of a [`Neighbor`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Broadcast {
    /// ρ_i, p_i, ε_i, T_i after the tick.
    pub flow: FlowVars,
    /// The sender's commanded velocity [m/s]: what neighbours learn as v_j.
    pub velocity: [f64; 2],
    /// m_i.
    pub mass: f64,
    /// μ_i.
    pub viscosity: f64,
    /// h_i, for h_ij of (35).
    pub smoothing_length: f64,
    /// The sender's R_c [m]: the radio range of this broadcast.
    pub comm_radius: f64,
    /// Which [`ParamSet::param_version`] the sender was running, so the CCL can see when
    /// a new parameter set has reached every robot.
    pub param_version: u64,
    /// The [`ParamSet::epoch`] of that set.
    pub param_epoch: u32,
}

impl Broadcast {
    /// The set the sender was running.
    pub fn params(&self) -> ParamStamp {
        ParamStamp {
            epoch: self.param_epoch,
            version: self.param_version,
        }
    }
}

/// robot-node → world-sim on `robot/<id>/out`, exactly one reply per frame: the motor
/// command (world-sim is the body) and the broadcast (world-sim is the radio medium).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobotOutput {
    pub version: u16,
    pub id: u32,
    /// The tick of the frame this answers.
    pub tick: u64,
    /// The FDL's velocity [m/s]: a point body's motor command.
    pub velocity: [f64; 2],
    pub broadcast: Broadcast,
    /// A unicycle body's motor command (v, ω), mapped from `velocity` by the robot
    /// (fluidswarm_drive); `None` from a point robot. A unicycle body given none stops.
    pub wheels: Option<Wheels>,
}

/// Per-robot exceptions to a [`ParamSet`]'s global values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotOverride {
    /// The robots this override applies to.
    pub ids: Vec<u32>,
    /// Replaces the global [`FluidParams`] for these robots.
    pub params: Option<FluidParams>,
    /// Replaces the global [`Guidance`] for these robots.
    #[serde(with = "guidance_wire::option")]
    pub guidance: Option<Guidance>,
    /// An extra body force f_i of (34) added to the guidance force [N per unit mass].
    pub body_force: Option<[f64; 2]>,
}

/// The Collective Control Layer's parameter set (Ch. 4: the CCL tunes the flow by
/// setting the FDL's parameters). Versioned: a robot applies a set only if its
/// (`epoch`, `param_version`) is newer than the one it runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamSet {
    pub version: u16,
    /// The CCL's epoch: a CCL that finds robots running a set newer than its own state
    /// starts a new epoch instead of counting on from a number it did not issue.
    pub epoch: u32,
    /// Monotonic version of the set within its epoch; newer wins.
    pub param_version: u64,
    /// The CCL's MAC over the run and (epoch, version) under a key only the CCL holds:
    /// a robot reports it back in [`Applied`], so that a stamp the CCL never issued is
    /// known for a forgery (docs/reliability.md). Zero in a set nobody sealed.
    pub seal: Seal,
    /// Parameters of every robot without an override.
    pub global: FluidParams,
    /// Guidance of every robot without an override.
    #[serde(with = "guidance_wire::plain")]
    pub guidance: Guidance,
    /// Exceptions, applied in order: a later override that names the same robot wins for
    /// each field it sets.
    pub overrides: Vec<RobotOverride>,
}

impl ParamSet {
    /// (epoch, version) of this set.
    pub fn stamp(&self) -> ParamStamp {
        ParamStamp {
            epoch: self.epoch,
            version: self.param_version,
        }
    }

    /// The parameters, guidance and extra body force of robot `id`: the global values,
    /// then every override naming `id` in order, each replacing the fields it sets.
    pub fn for_robot(&self, id: u32) -> (FluidParams, Guidance, [f64; 2]) {
        let mut params = &self.global;
        let mut guidance = &self.guidance;
        let mut force = [0.0, 0.0];
        for o in self.overrides.iter().filter(|o| o.ids.contains(&id)) {
            if let Some(p) = &o.params {
                params = p;
            }
            if let Some(g) = &o.guidance {
                guidance = g;
            }
            if let Some(f) = o.body_force {
                force = f;
            }
        }
        (params.clone(), guidance.clone(), force)
    }
}

/// world-sim → everyone on `world/end` when the run ends (duration reached, operator
/// stop, fatal error); robot-nodes exit on it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunEnd {
    pub version: u16,
    /// Why the run ended, at most [`MAX_REASON_CHARS`] characters.
    pub reason: String,
}

/// `what.field`, formatted only if a check fails.
struct Field<'a>(&'a str, &'static str);

impl std::fmt::Display for Field<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.0, self.1)
    }
}

fn flow_ok(what: &str, f: &FlowVars) -> Result<(), DecodeError> {
    finite(Field(what, "flow.pressure"), f.pressure)?;
    non_negative(Field(what, "flow.density"), f.density)?;
    finite(Field(what, "flow.strain.xx"), f.strain.xx)?;
    finite(Field(what, "flow.strain.xy"), f.strain.xy)?;
    finite(Field(what, "flow.strain.yy"), f.strain.yy)?;
    non_negative(Field(what, "flow.temperature"), f.temperature)
}

fn params_ok(what: &str, p: &FluidParams) -> Result<(), DecodeError> {
    p.validate()
        .map_err(|e| DecodeError::Invalid(format!("{what}: {e}")))
}

fn guidance_ok(what: &str, g: &Guidance) -> Result<(), DecodeError> {
    g.validate()
        .map_err(|e| DecodeError::Invalid(format!("{what}: {e}")))
}

impl Broadcast {
    /// Finite numbers, ρ ≥ 0, T ≥ 0, m > 0, μ ≥ 0, h > 0, R_c > 0.
    pub fn validate(&self) -> Result<(), DecodeError> {
        flow_ok("broadcast", &self.flow)?;
        finite2("broadcast.velocity", &self.velocity)?;
        positive("broadcast.mass", self.mass)?;
        non_negative("broadcast.viscosity", self.viscosity)?;
        positive("broadcast.smoothing_length", self.smoothing_length)?;
        positive("broadcast.comm_radius", self.comm_radius)
    }
}

impl Message for Hello {
    const NAME: &'static str = "Hello";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        finite2("spawn", &self.spawn)
    }
}

impl Message for SensorFrame {
    const NAME: &'static str = "SensorFrame";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        non_negative("time", self.time)?;
        finite2("position", &self.position)?;
        finite("z", self.z)?;
        finite2("velocity", &self.velocity)?;
        check(self.obstacles.len() <= MAX_OBSTACLE_POINTS, || {
            format!(
                "{} obstacle points, at most {MAX_OBSTACLE_POINTS}",
                self.obstacles.len()
            )
        })?;
        check(self.neighbors.len() <= MAX_NEIGHBORS, || {
            format!(
                "{} neighbours, at most {MAX_NEIGHBORS}",
                self.neighbors.len()
            )
        })?;
        if let Some(d) = &self.drive {
            finite("drive.heading", d.heading)?;
            finite("drive.wheels.v", d.wheels.v)?;
            finite("drive.wheels.omega", d.wheels.omega)?;
        }
        for o in &self.obstacles {
            non_negative("obstacle.range", o.range)?;
            finite("obstacle.bearing", o.bearing)?;
        }
        for n in &self.neighbors {
            finite2("neighbor.rel_pos", &[n.rel_pos.x, n.rel_pos.y])?;
            finite2("neighbor.rel_vel", &[n.rel_vel.x, n.rel_vel.y])?;
            flow_ok("neighbor", &n.flow)?;
            positive("neighbor.mass", n.mass)?;
            non_negative("neighbor.viscosity", n.viscosity)?;
            positive("neighbor.smoothing_length", n.smoothing_length)?;
        }
        Ok(())
    }
}

impl Message for RobotOutput {
    const NAME: &'static str = "RobotOutput";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        finite2("velocity", &self.velocity)?;
        if let Some(w) = &self.wheels {
            finite("wheels.v", w.v)?;
            finite("wheels.omega", w.omega)?;
        }
        self.broadcast.validate()
    }
}

impl Message for ParamSet {
    const NAME: &'static str = "ParamSet";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        params_ok("global", &self.global)?;
        guidance_ok("guidance", &self.guidance)?;
        check(self.overrides.len() <= MAX_OVERRIDES, || {
            format!(
                "{} overrides, at most {MAX_OVERRIDES}",
                self.overrides.len()
            )
        })?;
        for (i, o) in self.overrides.iter().enumerate() {
            check(o.ids.len() <= MAX_IDS_PER_OVERRIDE, || {
                format!(
                    "override {i} names {} robots, at most {MAX_IDS_PER_OVERRIDE}",
                    o.ids.len()
                )
            })?;
            if let Some(p) = &o.params {
                params_ok(&format!("override {i}"), p)?;
            }
            if let Some(g) = &o.guidance {
                guidance_ok(&format!("override {i}"), g)?;
            }
            if let Some(f) = &o.body_force {
                finite2("override.body_force", f)?;
                fluidswarm_fdl::guidance::check_force("override.body_force", f[0].hypot(f[1]))
                    .map_err(|e| DecodeError::Invalid(format!("override {i}: {e}")))?;
            }
        }
        Ok(())
    }
}

impl Message for Applied {
    const NAME: &'static str = "Applied";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        Ok(())
    }
}

impl Applied {
    /// An applied-set report of the current [`crate::PROTOCOL_VERSION`].
    pub fn new(id: u32, params: ParamStamp, seal: Seal) -> Applied {
        Applied {
            version: crate::PROTOCOL_VERSION,
            id,
            params,
            seal,
        }
    }
}

impl Message for RunEnd {
    const NAME: &'static str = "RunEnd";
    fn version(&self) -> u16 {
        self.version
    }
    fn validate(&self) -> Result<(), DecodeError> {
        let n = self.reason.chars().count();
        check(n <= MAX_REASON_CHARS, || {
            format!("reason is {n} characters, at most {MAX_REASON_CHARS}")
        })
    }
}

impl Hello {
    /// A hello of the current [`crate::PROTOCOL_VERSION`].
    pub fn new(id: u32, spawn: [f64; 2], pid: u32) -> Hello {
        Hello {
            version: crate::PROTOCOL_VERSION,
            id,
            spawn,
            pid,
        }
    }
}

impl RobotOutput {
    /// An output of the current [`crate::PROTOCOL_VERSION`].
    pub fn new(id: u32, tick: u64, velocity: [f64; 2], broadcast: Broadcast) -> RobotOutput {
        RobotOutput {
            version: crate::PROTOCOL_VERSION,
            id,
            tick,
            velocity,
            broadcast,
            wheels: None,
        }
    }
}

impl ParamSet {
    /// A parameter set of the current [`crate::PROTOCOL_VERSION`] without overrides.
    pub fn new(param_version: u64, global: FluidParams, guidance: Guidance) -> ParamSet {
        ParamSet {
            version: crate::PROTOCOL_VERSION,
            epoch: 1,
            param_version,
            seal: [0; 16],
            global,
            guidance,
            overrides: Vec::new(),
        }
    }
}

impl RunEnd {
    /// A run end of the current [`crate::PROTOCOL_VERSION`]; a reason longer than
    /// [`MAX_REASON_CHARS`] is cut so the message always validates.
    pub fn new(reason: &str) -> RunEnd {
        RunEnd {
            version: crate::PROTOCOL_VERSION,
            reason: reason.chars().take(MAX_REASON_CHARS).collect(),
        }
    }
}
