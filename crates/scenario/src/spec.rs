//! The schema: one Rust type per table of the scenario file, with its defaults.
//!
//! Every table that has defaults is `#[serde(default, deny_unknown_fields)]`, so a
//! misspelt key is an error rather than a silently ignored line.

use std::path::PathBuf;

pub use fluidswarm_drive::Unicycle;
use serde::{Deserialize, Serialize};

use crate::error::ScenarioError;

/// How world-sim advances time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ClockMode {
    /// The world steps only once every live robot has answered the current tick
    /// (deterministic, as fast as the slowest robot). Default.
    #[default]
    Lockstep,
    /// The world steps every `dt` of wall-clock time; late robots keep their last command.
    Realtime,
}

/// `[world]`: the arena.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorldSpec {
    /// `[xmin, ymin, xmax, ymax]` in metres, xmin < xmax and ymin < ymax, each within
    /// ±1e6 m ([`fluidswarm_fdl::MAX_COORDINATE`], the farthest point a waypoint may
    /// name). Required unless `terrain` is given, in which case the loader fills it with
    /// the image extent from the origin (0, 0):
    /// `[0, 0, width·metres_per_pixel, height·metres_per_pixel]`. The world's obstacle
    /// grid also caps the area: at most `fluidswarm_world::occupancy::MAX_GRID_CELLS`
    /// (64 million) cells of the terrain's pixel, or of 5 cm without a terrain (about
    /// 400 m × 400 m); `swarm-launch check` and world-sim refuse a larger world.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bounds: Option<[f64; 4]>,
    /// `[world.terrain]`: a height map. Optional; none means flat ground.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub terrain: Option<TerrainSpec>,
    /// Steepest slope a robot can climb, degrees (Table 5 "Max. Inclination Degree"): steeper
    /// ground acts as an obstacle. In (0, 90]. Default 50.
    pub max_inclination_deg: f64,
    /// Whether the edges of `bounds` are walls (sensed as obstacles). Default true; false
    /// lets robots leave the arena (Sim 1.1's escaping nodes).
    pub walls: bool,
    /// `[[world.obstacles]]`: obstacle shapes. Default none.
    pub obstacles: Vec<ObstacleSpec>,
    /// `[[world.exits]]`: regions where robots leave the environment ([`ExitSpec`]).
    /// Default none.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub exits: Vec<ExitSpec>,
}

impl Default for WorldSpec {
    fn default() -> Self {
        WorldSpec {
            bounds: None,
            terrain: None,
            max_inclination_deg: 50.0,
            walls: true,
            obstacles: Vec::new(),
            exits: Vec::new(),
        }
    }
}

/// Most `[[world.exits]]` one scenario may hold.
pub const MAX_EXITS: usize = 64;

/// One `[[world.exits]]` entry: a region where robots leave the environment (thesis
/// Fig. 42, "the regions where the robots enter and leave the environment"; §5.3.1, "the
/// exit at the upper right edge"). A body inside it at the start of a tick leaves the
/// world there: it is removed and its process told to stop, as a `destroy` event does,
/// and `events.csv` names it under the action `exit`. An exit is no obstacle and is not
/// sensed: robots flow into it as into open ground.
///
/// ```toml
/// [[world.exits]]
/// region = [45.8, 13.8, 50.0, 20.0]   # [xmin, ymin, xmax, ymax] m
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExitSpec {
    /// `[xmin, ymin, xmax, ymax]` [m], closed; xmin < xmax and ymin < ymax, each within
    /// ±1e6 m ([`fluidswarm_fdl::MAX_COORDINATE`]), and overlapping the world bounds with
    /// a positive area (an exit no robot can reach is refused).
    pub region: [f64; 4],
}

impl ExitSpec {
    /// Whether `p` lies in the region (edges included).
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let r = &self.region;
        p[0] >= r[0] && p[0] <= r[2] && p[1] >= r[1] && p[1] <= r[3]
    }
}

/// Check `[[world.exits]]` against the world's resolved `bounds`: at most [`MAX_EXITS`],
/// each region a finite rectangle within ±[`fluidswarm_fdl::MAX_COORDINATE`] that overlaps
/// the bounds with a positive area.
pub(crate) fn validate_exits(exits: &[ExitSpec], bounds: [f64; 4]) -> Result<(), ScenarioError> {
    if exits.len() > MAX_EXITS {
        return Err(ScenarioError::invalid(
            "world.exits",
            format!("at most {MAX_EXITS} exits, got {}", exits.len()),
        ));
    }
    let max = fluidswarm_fdl::MAX_COORDINATE;
    for (i, e) in exits.iter().enumerate() {
        let key = format!("world.exits[{i}].region");
        let r = e.region;
        if !(r.iter().all(|v| v.is_finite()) && r[0] < r[2] && r[1] < r[3]) {
            return Err(ScenarioError::invalid(
                key,
                format!(
                    "must be [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax, got {r:?}"
                ),
            ));
        }
        if !r.iter().all(|v| v.abs() <= max) {
            return Err(ScenarioError::invalid(
                key,
                format!("must lie within ±{max} m on each axis (fluidswarm_fdl::MAX_COORDINATE), got {r:?}"),
            ));
        }
        let overlap =
            r[0].max(bounds[0]) < r[2].min(bounds[2]) && r[1].max(bounds[1]) < r[3].min(bounds[3]);
        if !overlap {
            return Err(ScenarioError::invalid(
                key,
                format!("{r:?} does not overlap world.bounds {bounds:?}: no robot could reach it"),
            ));
        }
    }
    Ok(())
}

/// `[world.terrain]`: a gray-level height map (PNG or BMP).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TerrainSpec {
    /// Image file. Relative paths are relative to the scenario file's directory; the
    /// loader stores it joined with [`crate::Scenario::base_dir`] (so a resolved scenario
    /// written elsewhere still finds it). Required; must exist.
    pub image: PathBuf,
    /// Ground size of one pixel, metres. > 0. Default 0.1.
    pub metres_per_pixel: f64,
    /// Height of gray level 255, metres: z = gray/255 · height_scale. ≥ 0. Default 1.
    pub height_scale: f64,
}

impl Default for TerrainSpec {
    fn default() -> Self {
        TerrainSpec {
            image: PathBuf::new(),
            metres_per_pixel: 0.1,
            height_scale: 1.0,
        }
    }
}

/// One `[[world.obstacles]]` entry, selected by its `shape` key. Coordinates in metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "lowercase", deny_unknown_fields)]
pub enum ObstacleSpec {
    /// A wall segment from `from` to `to` (distinct points).
    Segment {
        /// First end `[x, y]`, metres.
        from: [f64; 2],
        /// Second end `[x, y]`, metres.
        to: [f64; 2],
    },
    /// A solid polygon, vertices in order (either orientation), at least 3.
    Polygon {
        /// Vertices `[x, y]`, metres; the last connects back to the first.
        points: Vec<[f64; 2]>,
    },
    /// A solid disc.
    Circle {
        /// Centre `[x, y]`, metres.
        center: [f64; 2],
        /// Radius, metres. > 0.
        radius: f64,
    },
}

impl ObstacleSpec {
    /// Whether `p` lies strictly inside the solid (circle, polygon). Segments have no
    /// inside.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        match self {
            ObstacleSpec::Segment { .. } => false,
            ObstacleSpec::Circle { center, radius } => {
                let (dx, dy) = (p[0] - center[0], p[1] - center[1]);
                dx * dx + dy * dy < radius * radius
            }
            ObstacleSpec::Polygon { points } => {
                // Even–odd ray casting toward +x.
                let mut inside = false;
                let n = points.len();
                for i in 0..n {
                    let a = points[i];
                    let b = points[(i + n - 1) % n];
                    if (a[1] > p[1]) != (b[1] > p[1]) {
                        let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                        if p[0] < x {
                            inside = !inside;
                        }
                    }
                }
                inside
            }
        }
    }
}

/// `[robots]`: how many robots and where they start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotsSpec {
    /// Number of robots; robot ids are `0..count`. 1..=1 000 000 (`MAX_ROBOTS`); a run on
    /// the bus, one robot-node process per robot, at most 10 000 (`MAX_BUS_ROBOTS`).
    /// Default 20.
    pub count: u32,
    /// `[robots.placement]`: initial positions. Default: a block (spacing 0.5 m) centred on
    /// the middle of the world bounds.
    pub placement: Placement,
    /// Initial velocity `[u0, v0]` of every robot, m/s (Table 5 "Initial Velocity").
    /// Finite. Default `[0, 0]`.
    pub initial_velocity: [f64; 2],
    /// Radius [m] of a seeded displacement of every `block` or `list` start point: each is
    /// moved by a uniform draw in the disc of this radius, so runs of different seeds start
    /// from slightly different configurations (results over seeds). 0 ≤ jitter ≤ 1.
    /// Default 0 (the points exactly).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub jitter: f64,
    /// The robots' body: `"point"` (the thesis's holonomic particle, Ch. 4.3.1 b; the
    /// default) or `"unicycle"` (differential drive, limits in `[robots.unicycle]`).
    #[serde(default, skip_serializing_if = "BodyModel::is_point")]
    pub model: BodyModel,
    /// `[robots.unicycle]`: speed, turn, acceleration limits, body radius and look-ahead
    /// of every unicycle body (`fluidswarm_drive::Unicycle`, each field's range there).
    #[serde(default, skip_serializing_if = "is_default_unicycle")]
    pub unicycle: Unicycle,
    /// `[[robots.bodies]]`: robots whose body is not `model`, `{ ids = [..], model = ".." }`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bodies: Vec<BodyOverride>,
    /// Start heading of unicycle bodies [rad], from +x counter-clockwise. Default: the
    /// direction of `initial_velocity`, or 0 when it is zero.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading: Option<f64>,
}

/// A robot's body model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BodyModel {
    /// Takes any commanded velocity at once (today's and the thesis's robots).
    #[default]
    Point,
    /// Differential drive: forward speed and turn rate, with limits.
    Unicycle,
}

impl BodyModel {
    fn is_point(&self) -> bool {
        *self == BodyModel::Point
    }
}

fn is_default_unicycle(u: &Unicycle) -> bool {
    *u == Unicycle::default()
}

/// `[[robots.bodies]]`: these robots have this body model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyOverride {
    pub ids: Vec<u32>,
    pub model: BodyModel,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl RobotsSpec {
    /// Robot `id`'s body: `None` for a point, the unicycle's limits for a unicycle
    /// (`[[robots.bodies]]` first, then `model`).
    pub fn body_of(&self, id: u32) -> Option<Unicycle> {
        let model = self
            .bodies
            .iter()
            .find(|b| b.ids.contains(&id))
            .map_or(self.model, |b| b.model);
        (model == BodyModel::Unicycle).then_some(self.unicycle)
    }
}

impl Default for RobotsSpec {
    fn default() -> Self {
        RobotsSpec {
            count: 20,
            placement: Placement::default(),
            initial_velocity: [0.0, 0.0],
            jitter: 0.0,
            model: BodyModel::Point,
            unicycle: Unicycle::default(),
            bodies: Vec::new(),
            heading: None,
        }
    }
}

/// Initial positions, selected by the `kind` key of `[robots.placement]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Placement {
    /// A compact near-square grid: ⌈√n⌉ columns, filled row-major from the lower-left,
    /// the grid's bounding box centred on `center`.
    Block {
        /// Centre of the grid `[x, y]`, metres. Default (when omitted): the centre of the
        /// world bounds.
        center: [f64; 2],
        /// Distance between grid neighbours, metres. > 0. Default 0.5.
        #[serde(default = "default_block_spacing")]
        spacing: f64,
    },
    /// Explicit positions; robot i starts at `points[i]`. Must hold at least
    /// `robots.count` distinct points (extra points are ignored).
    List {
        /// Positions `[x, y]`, metres.
        points: Vec<[f64; 2]>,
    },
    /// Uniformly random positions in `region`, no two closer than `min_separation`, none
    /// inside an obstacle or outside the bounds. Deterministic for a given
    /// [`crate::Scenario::seed`].
    Random {
        /// `[xmin, ymin, xmax, ymax]`, metres, xmin < xmax and ymin < ymax.
        region: [f64; 4],
        /// Smallest distance between two robots, metres. ≥ 0. Default 0.3.
        #[serde(default = "default_min_separation")]
        min_separation: f64,
    },
}

fn default_block_spacing() -> f64 {
    0.5
}
fn default_min_separation() -> f64 {
    0.3
}

impl Default for Placement {
    fn default() -> Self {
        Placement::Block {
            center: [0.0, 0.0],
            spacing: default_block_spacing(),
        }
    }
}

/// Guiding mode of Table 4.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum GuidanceMode {
    /// No body force (self-spreading). Default.
    #[default]
    None,
    /// Fixed force `force`, reduced by `force_reduction` every tick.
    Direct,
    /// Force toward `target`.
    Target,
    /// Force toward each of `waypoints` in turn (Listing 3).
    Route,
}

/// `[guidance]`: the body force the CCL sets at the start of the run. Only the keys of the
/// selected `mode` are used; the others may stay set (e.g. for `--set guidance.mode=…`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuidanceSpec {
    /// `none` | `direct` | `target` | `route`. Default `none`.
    pub mode: GuidanceMode,
    /// Direct mode: f0 = `[f_x, f_y]`, N per unit mass. Finite. Default `[0, 0]`.
    pub force: [f64; 2],
    /// Direct mode: FR of f(t) = FR^(t/Δt)·f0. In (0, 1]. Default 1 (constant force).
    pub force_reduction: f64,
    /// Target mode: the point `[x, y]` to head for, metres. Required in target mode.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target: Option<[f64; 2]>,
    /// Route mode: waypoints `[x, y]`, metres, visited in order. 1..=256 in route mode.
    pub waypoints: Vec<[f64; 2]>,
    /// Target and route modes: f_M of Listing 3, N per unit mass. ≥ 0. Default 6 (Table 6).
    pub force_magnitude: f64,
}

impl Default for GuidanceSpec {
    fn default() -> Self {
        GuidanceSpec {
            mode: GuidanceMode::None,
            force: [0.0, 0.0],
            force_reduction: 1.0,
            target: None,
            waypoints: Vec::new(),
            force_magnitude: 6.0,
        }
    }
}

impl GuidanceSpec {
    /// The on-robot guidance of the selected mode, checked by
    /// [`fluidswarm_fdl::Guidance::validate`]. Target mode needs `target`; route mode needs
    /// at least one waypoint.
    pub fn to_guidance(&self) -> Result<fluidswarm_fdl::Guidance, ScenarioError> {
        use fluidswarm_fdl::Guidance;
        let g = match self.mode {
            GuidanceMode::None => Guidance::None,
            GuidanceMode::Direct => Guidance::Direct {
                force: self.force,
                reduction: self.force_reduction,
            },
            GuidanceMode::Target => match self.target {
                Some(point) => Guidance::Target {
                    point,
                    force_magnitude: self.force_magnitude,
                },
                None => {
                    return Err(ScenarioError::invalid(
                        "guidance.target",
                        "is required when guidance.mode = \"target\"",
                    ))
                }
            },
            GuidanceMode::Route => {
                if self.waypoints.is_empty() {
                    return Err(ScenarioError::invalid(
                        "guidance.waypoints",
                        "must hold at least one waypoint when guidance.mode = \"route\"",
                    ));
                }
                Guidance::Route {
                    waypoints: self.waypoints.clone(),
                    force_magnitude: self.force_magnitude,
                }
            }
        };
        g.validate()
            .map_err(|e| ScenarioError::from_param(e, "guidance"))?;
        Ok(g)
    }
}

/// How the radio drops messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum LossModel {
    /// Every message is dropped with probability `loss`. Default.
    #[default]
    Constant,
    /// Dropped with p = loss · (d / R_c of the sender)², d the sender–receiver distance.
    Distance,
}

/// `[radio]`: the simulated robot-to-robot channel (beyond R_c nothing arrives).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RadioSpec {
    /// Message loss probability (see `loss_model`). In [0, 1]. Default 0.
    pub loss: f64,
    /// `constant` | `distance`. Default `constant`.
    pub loss_model: LossModel,
    /// Delivery delay in ticks. 0..=100. Default 0.
    pub latency_ticks: u32,
    /// Standard deviation of the Gaussian noise added to each measured relative position
    /// component, metres. ≥ 0. Default 0.
    pub noise_std: f64,
}

impl Default for RadioSpec {
    fn default() -> Self {
        RadioSpec {
            loss: 0.0,
            loss_model: LossModel::Constant,
            latency_ticks: 0,
            noise_std: 0.0,
        }
    }
}

/// `[sensing]`: the simulated obstacle sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensingSpec {
    /// Number of rays in the obstacle-sensing fan (evenly spaced over 360°, range R_s),
    /// or beams of the scan. 4..=720. Default 36.
    pub rays: u32,
    /// `"fan"` (default): exact ranges along world-frame rays, ray 0 along +x. `"scan"`:
    /// a range-and-bearing laser scan: beams over 360° from the body's heading, each range
    /// with Gaussian noise of σ = `range_noise`, returns beyond `max_range` lost; the
    /// robot is given the returns within R_s.
    #[serde(default, skip_serializing_if = "SensorModel::is_fan")]
    pub model: SensorModel,
    /// σ of the scan's range noise [m]. [0, 1]. Default 0. Scan only.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub range_noise: f64,
    /// The scanner's reach [m]. (0, 1000]. Default: R_s. Scan only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_range: Option<f64>,
}

/// The obstacle sensor's model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SensorModel {
    #[default]
    Fan,
    Scan,
}

impl SensorModel {
    fn is_fan(&self) -> bool {
        *self == SensorModel::Fan
    }
}

impl Default for SensingSpec {
    fn default() -> Self {
        SensingSpec {
            rays: 36,
            model: SensorModel::Fan,
            range_noise: 0.0,
            max_range: None,
        }
    }
}
