//! # fluidswarm-scenario — scenario files
//!
//! One TOML file describes one run: how long, the world (bounds, terrain, obstacles), the
//! robots (how many, where they start), the fluid parameters every robot runs with
//! ([`fluidswarm_fdl::FluidParams`], Table 4/5/6 of the thesis), the guidance, and the
//! simulated radio and obstacle sensor. world-sim, robot-node and swarm-launch all read
//! the same file through [`Scenario::load`], so they agree on every value.
//!
//! - Every key except `duration` (and `world.bounds` when there is no terrain) has a
//!   default; [`Scenario::to_toml_string`] writes the fully resolved scenario, which loads
//!   back to an equal [`Scenario`].
//! - A misspelt key, an unknown enum value, a NaN or ±∞ (except `fluid.damping = inf`,
//!   Table 6's D = ∞), a value out of range or a missing terrain image is an error that
//!   names the key and, when it can, `file:line` or the `--set` responsible.
//! - `--set KEY=VALUE` overrides (dotted KEY, VALUE a TOML value or else a bare string)
//!   are applied before the schema check, so they are checked exactly like the file.
//! - The control period is the top-level `dt`; it is copied into `fluid.dt`, which must
//!   not be set in the file.
//!
//! ## The file
//!
//! ```toml
//! name = "sim-2.1"                       # optional
//! description = "Table 6, Sim 2.1"        # optional
//! duration = 40.0                         # s, required
//! dt = 0.05                               # s, control period = sim step
//! seed = 1
//! clock = "lockstep"                      # or "realtime"
//! metrics_every = 0.5                     # s
//! lockstep_timeout_ms = 2000
//! join_timeout_s = 30.0                  # s without a new robot joining: give up
//! join_cap_s = 600.0                     # s of waiting for robots at most
//!
//! [world]
//! bounds = [0.0, 0.0, 50.0, 20.0]         # xmin, ymin, xmax, ymax (m), each within ±1e6
//! max_inclination_deg = 50.0
//! walls = true
//! # [world.terrain]                       # optional height map
//! # image = "hills.png"                   # relative to this file
//! # metres_per_pixel = 0.1
//! # height_scale = 1.0                    # z = gray/255 * height_scale
//!
//! [[world.obstacles]]
//! shape = "circle"                        # or "segment" (from, to), "polygon" (points)
//! center = [25.0, 10.0]
//! radius = 2.0
//!
//! [[world.exits]]                         # optional: a body inside it leaves the world
//! region = [45.8, 13.8, 50.0, 20.0]       # xmin, ymin, xmax, ymax (m), overlapping the bounds
//!
//! [robots]
//! count = 50
//! initial_velocity = [0.0, 0.0]
//! placement = { kind = "block", center = [5.0, 5.0], spacing = 0.5 }
//! # or { kind = "list", points = [[x, y], ...] }
//! # or { kind = "random", region = [xmin, ymin, xmax, ymax], min_separation = 0.3 }
//! jitter = 0.0                            # block/list points moved up to this far, by the seed
//!
//! [fluid]                                 # any field of fluidswarm_fdl::FluidParams
//! communication_radius = 3.2
//! deployment_radius = 1.6
//! sensing_radius = 1.2
//! gas_constant = 1.0
//! max_speed = 3.0
//! max_accel = 3.0
//! damping = inf
//!
//! [guidance]
//! mode = "route"                          # none | direct | target | route
//! waypoints = [[49.0, 17.0]]
//! force_magnitude = 6.0
//!
//! [radio]
//! loss = 0.0                              # probability
//! loss_model = "constant"                 # or "distance"
//! latency_ticks = 0
//! noise_std = 0.0                         # m
//!
//! [sensing]
//! rays = 36
//! ```
//!
//! ```
//! use std::path::Path;
//! use fluidswarm_scenario::Scenario;
//!
//! let text = r#"
//!     duration = 40.0
//!     [world]
//!     bounds = [0.0, 0.0, 50.0, 20.0]
//!     [fluid]
//!     communication_radius = 3.2
//!     damping = inf
//!     [guidance]
//!     mode = "route"
//!     waypoints = [[49.0, 17.0]]
//! "#;
//! let set = vec!["robots.count=50".to_string(), "fluid.gas_constant=0.5".to_string()];
//! let s = Scenario::from_toml_str(text, Path::new("."), "sim.toml", &set).unwrap();
//! assert_eq!(s.robots.count, 50);
//! assert_eq!(s.fluid.gas_constant, 0.5);
//! assert_eq!(s.fluid.dt, s.dt);
//! assert_eq!(s.spawn_positions().len(), 50);
//!
//! let e = Scenario::from_toml_str(text, Path::new("."), "sim.toml",
//!     &["fluid.gas_constnt=1".to_string()]).unwrap_err();
//! assert!(e.to_string().contains("gas_constnt"));
//! ```
//!
//! Modules: [`spec`] (the schema types), [`overrides`] (`--set`), [`placement`] (initial
//! positions), [`error`] ([`ScenarioError`]).

pub mod calibration;
pub mod ccl;
pub mod error;
pub mod events;
pub mod faults;
mod locate;
pub mod overrides;
pub mod placement;
pub mod spec;

use std::path::{Path, PathBuf};

use fluidswarm_fdl::guidance::{check_force, check_point};
use fluidswarm_fdl::{FluidParams, Guidance, ParamError, MAX_COORDINATE};
use serde::{Deserialize, Serialize};

pub use calibration::{Calibration, GridPoint};
pub use ccl::{CclSpec, DeploymentMode, DeploymentSpec, InjectionRule, TimedChange};
pub use error::ScenarioError;
pub use events::EventSpec;
pub use faults::{FaultSpec, Service};
pub use overrides::Override;
pub use spec::{
    BodyModel, BodyOverride, ClockMode, ExitSpec, GuidanceMode, GuidanceSpec, LossModel,
    ObstacleSpec, Placement, RadioSpec, RobotsSpec, SensingSpec, SensorModel, TerrainSpec,
    Unicycle, WorldSpec, MAX_EXITS,
};

/// Most robots one scenario may hold: what the in-process oracle (one process, every
/// robot's brain in it) may be asked to carry. A bus run starts one robot-node process per
/// robot and holds at most [`MAX_BUS_ROBOTS`].
pub const MAX_ROBOTS: u32 = 1_000_000;
/// Most robots of a run on the bus: one robot-node OS process each, and a thousand of
/// them already take a machine's two cores (docs/performance.md). The launcher refuses a
/// larger bus run and names `--in-process`.
pub const MAX_BUS_ROBOTS: u32 = 10_000;
/// Longest radio latency, ticks.
pub const MAX_LATENCY_TICKS: u32 = 100;
/// Allowed sizes of the obstacle-sensing ray fan.
pub const RAYS_RANGE: std::ops::RangeInclusive<u32> = 4..=720;

fn default_dt() -> f64 {
    0.05
}
fn default_seed() -> u64 {
    1
}
fn default_metrics_every() -> f64 {
    0.5
}
fn default_lockstep_timeout_ms() -> u64 {
    2000
}
fn default_join_timeout_s() -> f64 {
    30.0
}

/// The longest `join_timeout_s` and `join_cap_s` [s]: an hour, the longest a robot keeps
/// trying to reach its hub (`fluidswarm_bus::MAX_START_BUDGET_S`); a start slower than
/// that has a configuration problem, not a slow machine.
pub const MAX_JOIN_S: f64 = 3600.0;

/// `join_cap_s` when the file gives none: the larger of this and `join_timeout_s` (so a
/// scenario written when `join_timeout_s` was the whole wait waits at least as long).
pub const DEFAULT_JOIN_CAP_S: f64 = 600.0;

/// Ids beyond the scenario's robots and deployment budget a run still accepts
/// ([`Scenario::id_bound`]).
pub const ID_MARGIN: u32 = 64;

/// One run, as described by a scenario file. Build it with [`Scenario::load`] or
/// [`Scenario::from_toml_str`]: they apply overrides, fill defaults, resolve paths and
/// bounds, and [`validate`](Scenario::validate).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Free-form name of the run, for logs and metrics. Default "".
    #[serde(default)]
    pub name: String,
    /// Free-form description. Optional.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Simulated time of the run, seconds. > 0, finite. Required.
    pub duration: f64,
    /// Control period = simulation step, seconds (Table 5 "Time Step"). > 0, ≤ `duration`.
    /// Default 0.05. Copied into `fluid.dt`.
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// Seed of every random stream of the run (placement, radio loss, noise).
    /// 0..=2⁶³−1 (a TOML integer). Default 1.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// `lockstep` (default) or `realtime`.
    #[serde(default)]
    pub clock: ClockMode,
    /// Period of the metrics record, seconds. > 0, finite. Default 0.5.
    #[serde(default = "default_metrics_every")]
    pub metrics_every: f64,
    /// Lockstep: a robot that does not answer a tick within this many milliseconds is
    /// marked failed. 1..=3 600 000. Default 2000.
    #[serde(default = "default_lockstep_timeout_ms")]
    pub lockstep_timeout_ms: u64,
    /// Before the first tick world-sim waits for `robots.count` robots while they keep
    /// joining, and gives up when none joined for this long, seconds. In (0, 3600].
    /// Default 30.
    #[serde(default = "default_join_timeout_s")]
    pub join_timeout_s: f64,
    /// The longest world-sim waits for its robots however steadily they join, seconds
    /// (a trickle of one every `join_timeout_s` does not hold a run for ever). From
    /// `join_timeout_s` to 3600. Default: the larger of 600 and `join_timeout_s`, filled
    /// in on load ([`Scenario::join_cap_s`] reads it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub join_cap_s: Option<f64>,
    /// `[world]`: bounds, terrain, obstacles.
    #[serde(default)]
    pub world: WorldSpec,
    /// `[robots]`: count, placement, initial velocity.
    #[serde(default)]
    pub robots: RobotsSpec,
    /// `[fluid]`: the FDL parameters of every robot (see [`FluidParams`] for each key,
    /// its unit, default and range). `fluid.dt` is not a file key: it is always `dt`.
    #[serde(default)]
    pub fluid: FluidParams,
    /// `[guidance]`: the body force set at the start.
    #[serde(default)]
    pub guidance: GuidanceSpec,
    /// `[radio]`: simulated message loss, latency and measurement noise.
    #[serde(default)]
    pub radio: RadioSpec,
    /// `[sensing]`: simulated obstacle sensor.
    #[serde(default)]
    pub sensing: SensingSpec,
    /// `[[events]]`: world changes at given sim times ([`events`]). Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<EventSpec>,
    /// `[[faults]]`: process faults swarm-launch injects ([`faults`]). Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<FaultSpec>,
    /// `[ccl]`: timed parameter changes and adaptive deployment ([`ccl`]). Default: no
    /// timed changes, invariant deployment.
    #[serde(default)]
    pub ccl: CclSpec,
    /// `[[calibration]]`: values the thesis leaves open, each chosen by `swarm-launch
    /// calibrate` on one row of the experiments' catalog ([`calibration`]). Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub calibration: Vec<Calibration>,
    /// Directory of the scenario file, for relative paths. Not a file key.
    #[serde(skip)]
    pub base_dir: PathBuf,
}

/// What [`Scenario::to_toml_string`] writes: the scenario in file order, without
/// `fluid.dt` and `base_dir`.
#[derive(Serialize)]
struct FileView<'a> {
    name: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    description: Option<&'a str>,
    duration: f64,
    dt: f64,
    seed: u64,
    clock: ClockMode,
    metrics_every: f64,
    lockstep_timeout_ms: u64,
    join_timeout_s: f64,
    join_cap_s: f64,
    world: &'a WorldSpec,
    robots: &'a RobotsSpec,
    fluid: toml::Table,
    guidance: &'a GuidanceSpec,
    radio: &'a RadioSpec,
    sensing: &'a SensingSpec,
    #[serde(skip_serializing_if = "<[EventSpec]>::is_empty")]
    events: &'a [EventSpec],
    #[serde(skip_serializing_if = "<[FaultSpec]>::is_empty")]
    faults: &'a [FaultSpec],
    ccl: &'a CclSpec,
    #[serde(skip_serializing_if = "<[Calibration]>::is_empty")]
    calibration: &'a [Calibration],
}

fn finite(key: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ScenarioError::invalid(
            key,
            format!("must be a finite number, got {v}"),
        ))
    }
}
fn positive(key: &str, v: f64) -> Result<(), ScenarioError> {
    finite(key, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(ScenarioError::invalid(key, format!("must be > 0, got {v}")))
    }
}
fn non_negative(key: &str, v: f64) -> Result<(), ScenarioError> {
    finite(key, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(ScenarioError::invalid(
            key,
            format!("must be >= 0, got {v}"),
        ))
    }
}
fn finite_all(key: &str, v: &[f64]) -> Result<(), ScenarioError> {
    v.iter().try_for_each(|&x| finite(key, x))
}
fn rect(key: &str, r: &[f64; 4]) -> Result<(), ScenarioError> {
    finite_all(key, r)?;
    if !(r[0] < r[2] && r[1] < r[3]) {
        return Err(ScenarioError::invalid(
            key,
            format!("must be [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax, got {r:?}"),
        ));
    }
    Ok(())
}

impl Scenario {
    /// The longest world-sim waits for its robots [s]: `join_cap_s`, or its default (the
    /// larger of [`DEFAULT_JOIN_CAP_S`] and `join_timeout_s`).
    pub fn join_cap_s(&self) -> f64 {
        self.join_cap_s
            .unwrap_or(self.join_timeout_s.max(DEFAULT_JOIN_CAP_S))
    }

    /// Read, override, resolve and validate the scenario file at `path`. `overrides` are
    /// `KEY=VALUE` strings (see [`overrides`]); relative paths in the file are relative to
    /// its directory (made absolute).
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let parent = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let base_dir = std::path::absolute(&parent).unwrap_or(parent);
        Scenario::from_toml_str(&text, &base_dir, &path.display().to_string(), overrides)
    }

    /// Parse `text` as a scenario file whose relative paths are relative to `base_dir`;
    /// `origin` names it in messages. Applies `overrides`, fills defaults, copies `dt` into
    /// `fluid.dt`, joins the terrain image to `base_dir`, derives the bounds from the
    /// terrain when they are not given, and validates.
    pub fn from_toml_str(
        text: &str,
        base_dir: &Path,
        origin: &str,
        overrides: &[String],
    ) -> Result<Scenario, ScenarioError> {
        let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let location = match e.span() {
                Some(span) => {
                    let (line, col) = locate::line_col(text, span.start);
                    format!("{origin}:{line}:{col}")
                }
                None => origin.to_string(),
            };
            ScenarioError::Syntax {
                location,
                message: e.message().trim().replace('\n', "; "),
            }
        })?;

        let overrides = overrides
            .iter()
            .map(|s| Override::parse(s))
            .collect::<Result<Vec<_>, _>>()?;
        // A calibration is checked against the file as written, before any `--set`.
        let as_written = table.contains_key("calibration").then(|| table.clone());
        for ov in &overrides {
            overrides::apply(&mut table, ov)?;
        }
        let locate = |key: &str| -> Option<String> {
            let by_override = overrides.iter().rev().find(|ov| {
                key == ov.key
                    || key.starts_with(&format!("{}.", ov.key))
                    || key.starts_with(&format!("{}[", ov.key))
                    || ov.key.starts_with(&format!("{key}."))
            });
            if let Some(ov) = by_override {
                return Some(format!("--set {}", ov.spec));
            }
            if origin.is_empty() {
                return None;
            }
            Some(match locate::find_key_line(text, key) {
                Some(line) => format!("{origin}:{line}"),
                None => origin.to_string(),
            })
        };

        let fluid_dt_set = table
            .get("fluid")
            .and_then(toml::Value::as_table)
            .is_some_and(|f| f.contains_key("dt"));
        if fluid_dt_set {
            return Err(ScenarioError::invalid(
                "fluid.dt",
                "must not be set: use the top-level `dt` (it is copied into fluid.dt)",
            )
            .with_location(locate("fluid.dt")));
        }
        let center_from_bounds = placement_needs_center(&mut table);

        let mut s: Scenario =
            serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
                let key = schema_key(&e);
                let mut message = e.inner().message().trim().to_string();
                if key.starts_with("fluid.") && message.starts_with("unknown field") {
                    // `dt` is a FluidParams field but not a file key.
                    message = message.replace(", `dt`", "");
                }
                ScenarioError::Schema {
                    message,
                    location: locate(&key),
                    key,
                }
            })?;

        if let Some(file) = &as_written {
            calibration::check(&mut s.calibration, file, &overrides)
                .map_err(|e| e.with_location(locate("calibration")))?;
        }
        s.base_dir = base_dir.to_path_buf();
        s.fluid.dt = s.dt;
        s.join_cap_s = Some(s.join_cap_s());
        if let Some(t) = &mut s.world.terrain {
            if !t.image.as_os_str().is_empty() {
                t.image = base_dir.join(&t.image);
            }
        }
        if s.world.bounds.is_none() {
            if let Some(t) = &s.world.terrain {
                if t.metres_per_pixel.is_finite() && t.metres_per_pixel > 0.0 {
                    let (w, h) = terrain_dimensions(&t.image)
                        .map_err(|e| e.with_location(locate("world.terrain.image")))?;
                    s.world.bounds = Some([
                        0.0,
                        0.0,
                        f64::from(w) * t.metres_per_pixel,
                        f64::from(h) * t.metres_per_pixel,
                    ]);
                }
            }
        }
        if center_from_bounds {
            if let (Some(b), Placement::Block { center, .. }) =
                (s.world.bounds, &mut s.robots.placement)
            {
                *center = [(b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0];
            }
        }
        s.validate().map_err(|e| {
            let loc = e.key().and_then(&locate);
            e.with_location(loc)
        })?;
        Ok(s)
    }

    /// Check every value: ranges, finiteness, relations (R_d ≤ R_c …), guidance, terrain
    /// file, and that the robots can be placed inside the bounds and outside obstacles.
    /// The error names the first offending key.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        positive("duration", self.duration)?;
        positive("dt", self.dt)?;
        if self.dt > self.duration {
            return Err(ScenarioError::invalid(
                "dt",
                format!(
                    "must not exceed `duration` ({} s), got {} s",
                    self.duration, self.dt
                ),
            ));
        }
        if self.seed > i64::MAX as u64 {
            return Err(ScenarioError::invalid(
                "seed",
                format!(
                    "must be <= {} (a TOML integer), got {}",
                    i64::MAX,
                    self.seed
                ),
            ));
        }
        positive("metrics_every", self.metrics_every)?;
        if !(1..=3_600_000).contains(&self.lockstep_timeout_ms) {
            return Err(ScenarioError::invalid(
                "lockstep_timeout_ms",
                format!("must be in 1..=3600000, got {}", self.lockstep_timeout_ms),
            ));
        }
        positive("join_timeout_s", self.join_timeout_s)?;
        if self.join_timeout_s > MAX_JOIN_S {
            return Err(ScenarioError::invalid(
                "join_timeout_s",
                format!(
                    "must be <= {MAX_JOIN_S} s (the longest a robot keeps trying to reach its hub), got {}",
                    self.join_timeout_s
                ),
            ));
        }
        let cap = self.join_cap_s();
        finite("join_cap_s", cap)?;
        if !(self.join_timeout_s..=MAX_JOIN_S).contains(&cap) {
            return Err(ScenarioError::invalid(
                "join_cap_s",
                format!(
                    "must be in [join_timeout_s, {MAX_JOIN_S}] = [{}, {MAX_JOIN_S}] s (the whole wait, at least one stall bound), got {cap}",
                    self.join_timeout_s
                ),
            ));
        }

        self.validate_world()?;
        self.validate_robots()?;

        let mut fluid = self.fluid.clone();
        fluid.dt = self.dt;
        fluid
            .validate()
            .map_err(|e| ScenarioError::from_param(e, "fluid"))?;

        // Every guidance key within fdl's bounds, whichever mode uses it.
        let g = &self.guidance;
        let guide =
            |r: Result<(), ParamError>| r.map_err(|e| ScenarioError::from_param(e, "guidance"));
        finite_all("guidance.force", &g.force)?;
        guide(check_force("guidance.force", g.force[0].hypot(g.force[1])))?;
        finite("guidance.force_reduction", g.force_reduction)?;
        if let Some(t) = &g.target {
            guide(check_point("guidance.target", t))?;
        }
        for w in &g.waypoints {
            guide(check_point("guidance.waypoints", w))?;
        }
        non_negative("guidance.force_magnitude", g.force_magnitude)?;
        guide(check_force("guidance.force_magnitude", g.force_magnitude))?;
        g.to_guidance()?;

        let r = &self.radio;
        finite("radio.loss", r.loss)?;
        if !(0.0..=1.0).contains(&r.loss) {
            return Err(ScenarioError::invalid(
                "radio.loss",
                format!("must be a probability in [0, 1], got {}", r.loss),
            ));
        }
        if r.latency_ticks > MAX_LATENCY_TICKS {
            return Err(ScenarioError::invalid(
                "radio.latency_ticks",
                format!("must be <= {MAX_LATENCY_TICKS}, got {}", r.latency_ticks),
            ));
        }
        non_negative("radio.noise_std", r.noise_std)?;

        self.ccl.validate(self.world.bounds, &|p| {
            self.world.obstacles.iter().position(|o| o.contains(p))
        })?;
        for (i, e) in self.ccl.deployment.entrances.iter().enumerate() {
            if let Some(k) = self.world.exits.iter().position(|x| x.contains(*e)) {
                return Err(ScenarioError::invalid(
                    format!("ccl.deployment.entrances[{i}]"),
                    format!("{e:?} lies inside world.exits[{k}]: every node injected there would leave at once"),
                ));
            }
        }

        faults::validate(&self.faults, self.robots.count)?;

        events::validate(
            &self.events,
            self.world.obstacles.len(),
            self.world.terrain.is_some(),
        )?;

        if !RAYS_RANGE.contains(&self.sensing.rays) {
            return Err(ScenarioError::invalid(
                "sensing.rays",
                format!(
                    "must be in {}..={}, got {}",
                    RAYS_RANGE.start(),
                    RAYS_RANGE.end(),
                    self.sensing.rays
                ),
            ));
        }
        let s = &self.sensing;
        if !(0.0..=1.0).contains(&s.range_noise) {
            return Err(ScenarioError::invalid(
                "sensing.range_noise",
                format!("must be in [0, 1] m, got {}", s.range_noise),
            ));
        }
        if let Some(r) = s.max_range {
            if !(r > 0.0 && r <= 1000.0) {
                return Err(ScenarioError::invalid(
                    "sensing.max_range",
                    format!("must be in (0, 1000] m, got {r}"),
                ));
            }
        }
        if s.model == SensorModel::Fan && (s.range_noise != 0.0 || s.max_range.is_some()) {
            return Err(ScenarioError::invalid(
                "sensing.model",
                "range_noise and max_range belong to the \"scan\" model; the fan is exact",
            ));
        }
        Ok(())
    }

    /// Robot `id`'s body: `None` for a point, its limits for a unicycle
    /// (`[[robots.bodies]]` first, then `robots.model`).
    pub fn body_of(&self, id: u32) -> Option<Unicycle> {
        self.robots.body_of(id)
    }

    /// A unicycle's start heading [rad]: `robots.heading`, else along the initial
    /// velocity, else 0.
    pub fn start_heading(&self) -> f64 {
        let [u, v] = self.robots.initial_velocity;
        self.robots.heading.unwrap_or(if u == 0.0 && v == 0.0 {
            0.0
        } else {
            v.atan2(u)
        })
    }

    fn validate_world(&self) -> Result<(), ScenarioError> {
        let w = &self.world;
        if let Some(t) = &w.terrain {
            positive("world.terrain.metres_per_pixel", t.metres_per_pixel)?;
            non_negative("world.terrain.height_scale", t.height_scale)?;
            if t.image.as_os_str().is_empty() {
                return Err(ScenarioError::invalid(
                    "world.terrain.image",
                    "is required in [world.terrain]",
                ));
            }
            terrain_dimensions(&self.terrain_path().unwrap_or_default())?;
        }
        match &w.bounds {
            Some(b) => rect("world.bounds", b)?,
            None if w.terrain.is_none() => {
                return Err(ScenarioError::invalid(
                    "world.bounds",
                    "is required unless world.terrain is given",
                ))
            }
            None => {}
        }
        // The terrain's extent counts as the bounds when they were not given.
        let b = self.resolved_bounds()?;
        if !b.iter().all(|v| v.abs() <= MAX_COORDINATE) {
            return Err(ScenarioError::invalid(
                "world.bounds",
                format!(
                    "must lie within ±{MAX_COORDINATE} m on each axis (fluidswarm_fdl::MAX_COORDINATE), got {b:?}"
                ),
            ));
        }
        finite("world.max_inclination_deg", w.max_inclination_deg)?;
        if !(w.max_inclination_deg > 0.0 && w.max_inclination_deg <= 90.0) {
            return Err(ScenarioError::invalid(
                "world.max_inclination_deg",
                format!("must be in (0, 90], got {}", w.max_inclination_deg),
            ));
        }
        for (i, o) in w.obstacles.iter().enumerate() {
            let key = |field: &str| format!("world.obstacles[{i}].{field}");
            match o {
                ObstacleSpec::Segment { from, to } => {
                    finite_all(&key("from"), from)?;
                    finite_all(&key("to"), to)?;
                    if from == to {
                        return Err(ScenarioError::invalid(
                            key("to"),
                            "must differ from `from` (a segment needs two distinct ends)",
                        ));
                    }
                }
                ObstacleSpec::Polygon { points } => {
                    if points.len() < 3 {
                        return Err(ScenarioError::invalid(
                            key("points"),
                            format!("a polygon needs at least 3 points, got {}", points.len()),
                        ));
                    }
                    for p in points {
                        finite_all(&key("points"), p)?;
                    }
                }
                ObstacleSpec::Circle { center, radius } => {
                    finite_all(&key("center"), center)?;
                    positive(&key("radius"), *radius)?;
                }
            }
        }
        spec::validate_exits(&w.exits, b)?;
        Ok(())
    }

    fn validate_robots(&self) -> Result<(), ScenarioError> {
        let r = &self.robots;
        if !(1..=MAX_ROBOTS).contains(&r.count) {
            return Err(ScenarioError::invalid(
                "robots.count",
                format!("must be in 1..={MAX_ROBOTS}, got {}", r.count),
            ));
        }
        finite_all("robots.initial_velocity", &r.initial_velocity)?;
        r.unicycle.validate().map_err(|e| {
            ScenarioError::invalid(
                "robots.unicycle",
                format!("`{}` must be in {}, got {}", e.name, e.range, e.value),
            )
        })?;
        if let Some(h) = r.heading {
            if !h.is_finite() {
                return Err(ScenarioError::invalid("robots.heading", "must be finite"));
            }
        }
        for (i, b) in r.bodies.iter().enumerate() {
            if b.ids.is_empty() {
                return Err(ScenarioError::invalid(
                    "robots.bodies",
                    format!("entry {i} names no robot (ids = [])"),
                ));
            }
        }
        if !(0.0..=1.0).contains(&r.jitter) {
            return Err(ScenarioError::invalid(
                "robots.jitter",
                format!("must be in [0, 1] m, got {}", r.jitter),
            ));
        }
        if r.jitter > 0.0 && matches!(r.placement, Placement::Random { .. }) {
            return Err(ScenarioError::invalid(
                "robots.jitter",
                "moves block and list start points; a random placement is already drawn from the seed",
            ));
        }
        match &r.placement {
            Placement::Block { center, spacing } => {
                finite_all("robots.placement.center", center)?;
                positive("robots.placement.spacing", *spacing)?;
            }
            Placement::List { points } => {
                for p in points {
                    finite_all("robots.placement.points", p)?;
                }
            }
            Placement::Random {
                region,
                min_separation,
            } => {
                rect("robots.placement.region", region)?;
                non_negative("robots.placement.min_separation", *min_separation)?;
            }
        }
        let positions = self.try_spawn_positions()?;
        let bounds = self.resolved_bounds()?;
        let mut seen = std::collections::HashMap::new();
        for (i, p) in positions.iter().enumerate() {
            if !(p[0] >= bounds[0] && p[0] <= bounds[2] && p[1] >= bounds[1] && p[1] <= bounds[3]) {
                return Err(ScenarioError::invalid(
                    "robots.placement",
                    format!("robot {i} would start at {p:?}, outside world.bounds {bounds:?}"),
                ));
            }
            if let Some(k) = self.world.obstacles.iter().position(|o| o.contains(*p)) {
                return Err(ScenarioError::invalid(
                    "robots.placement",
                    format!("robot {i} would start at {p:?}, inside world.obstacles[{k}]"),
                ));
            }
            if let Some(k) = self.world.exits.iter().position(|x| x.contains(*p)) {
                return Err(ScenarioError::invalid(
                    "robots.placement",
                    format!("robot {i} would start at {p:?}, inside world.exits[{k}], and leave at once"),
                ));
            }
            let bits = (p[0].to_bits(), p[1].to_bits());
            if let Some(j) = seen.insert(bits, i) {
                return Err(ScenarioError::invalid(
                    "robots.placement",
                    format!("robots {j} and {i} would both start at {p:?}"),
                ));
            }
        }
        Ok(())
    }

    /// The terrain image joined with [`Scenario::base_dir`] (a no-op after loading, which
    /// already joined it), if there is a terrain.
    pub fn terrain_path(&self) -> Option<PathBuf> {
        self.world
            .terrain
            .as_ref()
            .map(|t| self.base_dir.join(&t.image))
    }

    /// `[xmin, ymin, xmax, ymax]`: `world.bounds`, or the terrain's extent from the origin
    /// when the bounds were not given (loading fills them in, so this only reads the image
    /// for a hand-built scenario).
    pub fn resolved_bounds(&self) -> Result<[f64; 4], ScenarioError> {
        if let Some(b) = self.world.bounds {
            return Ok(b);
        }
        match (&self.world.terrain, self.terrain_path()) {
            (Some(t), Some(path)) => {
                let (w, h) = terrain_dimensions(&path)?;
                Ok([
                    0.0,
                    0.0,
                    f64::from(w) * t.metres_per_pixel,
                    f64::from(h) * t.metres_per_pixel,
                ])
            }
            _ => Err(ScenarioError::invalid(
                "world.bounds",
                "is required unless world.terrain is given",
            )),
        }
    }

    /// The start positions of robots `0..robots.count`, or why they cannot all be placed
    /// (too few list points, random placement too dense).
    pub fn try_spawn_positions(&self) -> Result<Vec<[f64; 2]>, ScenarioError> {
        let n = self.robots.count as usize;
        match &self.robots.placement {
            Placement::Block { center, spacing } => Ok(placement::jitter(
                placement::block(n, *center, *spacing),
                self.robots.jitter,
                self.seed,
            )),
            Placement::List { points } => {
                if points.len() < n {
                    return Err(ScenarioError::invalid(
                        "robots.placement.points",
                        format!("holds {} points but robots.count is {n}", points.len()),
                    ));
                }
                Ok(placement::jitter(
                    points[..n].to_vec(),
                    self.robots.jitter,
                    self.seed,
                ))
            }
            Placement::Random {
                region,
                min_separation,
            } => placement::random(
                n,
                *region,
                *min_separation,
                self.seed,
                self.resolved_bounds().ok(),
                &self.world.obstacles,
            )
            .map_err(|short| {
                ScenarioError::invalid(
                    "robots.placement",
                    format!(
                        "could place only {} of {n} robots in region {region:?} at \
                         min_separation {min_separation} (inside the bounds, outside obstacles)",
                        short.placed.len()
                    ),
                )
            }),
        }
    }

    /// Robot ids at or above this are no robot of this run: `robots.count` start robots,
    /// the CCL injects at most `ccl.deployment.budget` more (ids counted on from
    /// `robots.count`), plus [`ID_MARGIN`] for robots an operator starts by hand.
    /// Everything keyed by a robot id from the bus is bounded by it.
    pub fn id_bound(&self) -> u32 {
        self.robots
            .count
            .saturating_add(self.ccl.deployment.budget)
            .saturating_add(ID_MARGIN)
    }

    /// `robots.count` start positions; robot id i starts at element i. Deterministic for a
    /// given seed. For a validated scenario this is [`Scenario::try_spawn_positions`]; an
    /// unvalidated one that cannot be placed gets the missing robots on a 0.5 m block at
    /// the centre of its bounds, so the length is always `robots.count`.
    pub fn spawn_positions(&self) -> Vec<[f64; 2]> {
        let n = self.robots.count as usize;
        match self.try_spawn_positions() {
            Ok(p) => p,
            Err(_) => {
                let mut p = match &self.robots.placement {
                    Placement::List { points } => points.iter().take(n).copied().collect(),
                    Placement::Random {
                        region,
                        min_separation,
                    } => placement::random(
                        n,
                        *region,
                        *min_separation,
                        self.seed,
                        self.resolved_bounds().ok(),
                        &self.world.obstacles,
                    )
                    .unwrap_or_else(|short| short.placed),
                    Placement::Block { .. } => Vec::new(),
                };
                let c = match self.world.bounds {
                    Some(b) => [(b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0],
                    None => [0.0, 0.0],
                };
                let missing = n.saturating_sub(p.len());
                p.extend(placement::block(missing, c, 0.5));
                p
            }
        }
    }

    /// The FDL parameters of robot `id`: today the global `[fluid]` set (with `fluid.dt =
    /// dt`) for every robot; the seam for per-robot overrides.
    pub fn robot_params(&self, id: u32) -> FluidParams {
        let _ = id;
        let mut p = self.fluid.clone();
        p.dt = self.dt;
        p
    }

    /// The initial guidance. [`Scenario::validate`] has checked it; an unvalidated,
    /// invalid guidance yields [`Guidance::None`].
    pub fn guidance(&self) -> Guidance {
        self.guidance.to_guidance().unwrap_or_default()
    }

    /// The fully resolved scenario as TOML (every default written, `fluid.dt` left out,
    /// terrain path as resolved). [`Scenario::from_toml_str`] with the same `base_dir`
    /// parses it back to an equal `Scenario`.
    pub fn to_toml_string(&self) -> String {
        let fluid = match toml::Value::try_from(&self.fluid) {
            Ok(toml::Value::Table(mut t)) => {
                t.remove("dt");
                t
            }
            _ => toml::Table::new(),
        };
        let view = FileView {
            name: &self.name,
            description: self.description.as_deref(),
            duration: self.duration,
            dt: self.dt,
            seed: self.seed,
            clock: self.clock,
            metrics_every: self.metrics_every,
            lockstep_timeout_ms: self.lockstep_timeout_ms,
            join_timeout_s: self.join_timeout_s,
            join_cap_s: self.join_cap_s(),
            world: &self.world,
            robots: &self.robots,
            fluid,
            guidance: &self.guidance,
            radio: &self.radio,
            sensing: &self.sensing,
            events: &self.events,
            faults: &self.faults,
            ccl: &self.ccl,
            calibration: &self.calibration,
        };
        toml::to_string(&view)
            .unwrap_or_else(|e| format!("# cannot write this scenario as TOML: {e}\n"))
    }
}

/// Parse `x,y` (a command-line point, e.g. `--spawn 1.5,-2`) into a finite point.
pub fn parse_point(s: &str) -> Result<[f64; 2], String> {
    let (x, y) = s
        .split_once(',')
        .ok_or_else(|| format!("expected X,Y, got `{s}`"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("`{}` is not a finite number", v.trim()))
    };
    Ok([num(x)?, num(y)?])
}

/// The dotted key of a schema error: serde's path, plus the offending key of an
/// "unknown field" error when the path stops at its table.
fn schema_key(e: &serde_path_to_error::Error<toml::de::Error>) -> String {
    let path = e.path().to_string();
    let path = if path == "." { String::new() } else { path };
    let msg = e.inner().message();
    if let Some(rest) = msg.strip_prefix("unknown field `") {
        if let Some(field) = rest.split('`').next() {
            if !path.ends_with(field) {
                return if path.is_empty() {
                    field.to_string()
                } else {
                    format!("{path}.{field}")
                };
            }
        }
    }
    path
}

/// Whether the loader must centre a block placement on the bounds: no
/// `robots.placement`, or a block without `center` (a placeholder is inserted so the
/// schema check passes).
fn placement_needs_center(table: &mut toml::Table) -> bool {
    let Some(robots) = table.get_mut("robots").and_then(toml::Value::as_table_mut) else {
        return true;
    };
    match robots.get_mut("placement") {
        None => true,
        Some(toml::Value::Table(p)) => {
            let is_block = p.get("kind").and_then(toml::Value::as_str) == Some("block");
            if is_block && !p.contains_key("center") {
                p.insert(
                    "center".into(),
                    toml::Value::Array(vec![toml::Value::Float(0.0), toml::Value::Float(0.0)]),
                );
                true
            } else {
                false
            }
        }
        Some(_) => false,
    }
}

/// Width and height in pixels of the terrain image, or an error naming its path.
fn terrain_dimensions(path: &Path) -> Result<(u32, u32), ScenarioError> {
    let err = |message: String| ScenarioError::Terrain {
        path: path.to_path_buf(),
        message,
        location: None,
    };
    if !path.is_file() {
        return Err(err(if path.exists() {
            "is not a file".into()
        } else {
            "does not exist".into()
        }));
    }
    image::image_dimensions(path).map_err(|e| err(format!("is not a readable image: {e}")))
}

#[cfg(test)]
mod tests;
