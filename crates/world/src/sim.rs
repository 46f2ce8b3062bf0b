//! The world's tick: bodies, frames and the radio's delivery.
//!
//! ## One tick k
//!
//! 1. [`Sim::frames`] — one [`SensorFrame`] per live robot, sorted by id, built from the
//!    state at tick k: own position (GPS), terrain height z, own velocity (odometry, the
//!    velocity the body actually moved with last tick), the obstacle points within
//!    R_s = `fluid.sensing_radius` from a fan of `sensing.rays` rays ([`crate::sensing`]),
//!    and the neighbours whose broadcast the radio delivers in this frame.
//! 2. The robots answer; world-sim passes their outputs to [`Sim::apply`].
//! 3. [`Sim::apply`] — for each live robot in id order, v = its commanded velocity
//!    (missing output or a non-finite command: v = 0, the body holds still — except a
//!    body whose robot has never answered, which keeps its entry velocity); the body
//!    moves straight to p + v·Δt unless that move crosses an obstacle or leaves the
//!    walled bounds, in which case it stays where it was with v = 0 and `collisions`
//!    grows by one — a body never enters an obstacle. The world is the physics authority:
//!    a point body carries out its command no faster than V_max of its robot's
//!    parameters in the set the world holds ([`Sim::set_authority`]), and gains at most
//!    a_max·Δt of speed per tick over the faster of its own speed and its last command
//!    (braking is not bounded: (48) stops a robot in one tick). A unicycle body
//!    (`robots.model`) instead takes the output's wheel command and moves by `Unicycle::step`, its disc
//!    kept off obstacles (docs/model.md §8); its frame carries its heading and wheel
//!    odometry, and with `sensing.model = "scan"` its obstacle points come from a noisy
//!    laser scan turned with it. Then each output's broadcast is handed to the radio, and
//!    the tick becomes k + 1.
//!
//! ## Exits
//!
//! At the start of each tick ([`Sim::apply_due_events`]), after the scenario events due,
//! every body inside a `[[world.exits]]` region leaves the world: its body is removed (as
//! a `destroy` event removes one) and the outcome, action `exit`, names it, so world-sim
//! stops its process and the oracle drops its brain. An exit is not an obstacle and is
//! not sensed.
//!
//! ## The radio
//!
//! A broadcast is first checked against the set the world holds
//! ([`fluidswarm_protocol::Authority::adopt`]): flow variables outside the sender's
//! ranges, or radii other than the set's, and it is not relayed at all (counted per
//! sender, [`Sim::refusals`]); otherwise it is relayed with the set's R_c, h, m and μ
//! for the sender, never the ones it claims. A broadcast sent with the output of tick k
//! goes to every *other* live robot within the sender's R_c at send time (positions of
//! tick k, before the move), and for each such receiver the loss draw of (k, sender, receiver) decides whether it arrives
//! (`delivered` / `dropped` count these decisions). An arriving broadcast appears in the
//! frame of tick k + 1 + `latency_ticks`. In that frame, receiver i gets from sender j:
//!
//! ```text
//! Neighbor { id: j,
//!            rel_pos: x_j(now) − x_i(now) + noise,   // measured at frame time, N(0, σ²) per axis
//!            rel_vel: broadcast.velocity − v_i(now),  // v_j as j announced it
//!            flow, mass, viscosity, smoothing_length } // from the broadcast
//! ```
//!
//! The relative position is a measurement (Ch. 4.3.1 c.1: "a robot is able to measure the
//! relative positions of its neighbors and to learn the relative velocities and some
//! other variables of them"), hence current and noisy; the rest is what j said, hence as
//! old as the latency. A neighbour whose broadcast was lost, or that sent none (no
//! output), is absent from that frame: each frame lists exactly the broadcasts delivered
//! in it, sorted by sender id. A robot added at tick k also hears the broadcasts due at k
//! whose sender was within its R_c of the spawn point at send time ([`Sim::add_robot`]).
//! Broadcasts from or to a removed robot are discarded. A
//! frame carries at most [`MAX_NEIGHBORS`] of them (the wire limit every robot enforces):
//! in a denser crowd the nearest by measured distance, ties by id ([`keep_nearest`]).
//!
//! ## Determinism
//!
//! State lives in `BTreeMap`s and sorted `Vec`s, every random draw is a function of
//! (seed, tick, sender, receiver, purpose) ([`crate::radio`]): the same scenario, seed and
//! outputs give bit-identical frames, whatever the order of the outputs passed in.

use std::collections::{BTreeMap, VecDeque};

use fluidswarm_drive::{wrap_angle, Unicycle, UnicycleState, Wheels};
use fluidswarm_fdl::Neighbor;
use fluidswarm_protocol::{
    Authority, BodyState, Broadcast, DriveReading, MetricsSample, Refusal, RefusalTally,
    RobotOutput, SensorFrame, WorldState, MAX_NEIGHBORS, PROTOCOL_VERSION,
};
use fluidswarm_scenario::{EventSpec, RobotsSpec, Scenario, SensorModel};
use nalgebra::Vector2;
use rayon::prelude::*;

use crate::error::WorldError;
use crate::geometry::Shape;
use crate::metrics::{coverage_m2, radio_graph};
use crate::occupancy::Occupancy;
use crate::radio::Radio;
use crate::sensing::{fan, scan, sense_fan, ScanSpec};
use crate::spatial::SpatialIndex;
use crate::terrain::Terrain;

mod laser;
pub use laser::BodyReading;

/// One robot's body.
#[derive(Debug, Clone, PartialEq)]
struct Body {
    position: [f64; 2],
    velocity: [f64; 2],
    /// The last broadcast it sent (for metrics: density, R_c).
    last: Option<Broadcast>,
    /// Whether an output of its robot has moved it yet. Until then its velocity is the
    /// entry velocity (u0, v0) it was placed with (Listing 2 steps 3 and 6), the state
    /// its controller starts from, and a tick without output does not zero it.
    commanded: bool,
    /// A unicycle body's limits, heading and wheel speeds; `None` for a point.
    drive: Option<Drive>,
    /// Speed of the last command a point body carried out [m/s]: with its own speed, the
    /// base its next command may exceed by a_max·Δt at most.
    last_speed: f64,
}

/// A unicycle body ([`fluidswarm_drive`]): `position` is its axle centre and `velocity`
/// v·(cos θ, sin θ).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Drive {
    model: Unicycle,
    heading: f64,
    wheels: Wheels,
}

/// Points on the rim of a body's disc tested against the obstacles: 16 around a 0.1 m
/// body are 4 cm apart, below the thinnest wall a map of 5 cm cells holds.
const RIM_POINTS: u32 = 16;

/// The broadcasts delivered in the frame of one tick.
#[derive(Debug, Clone, Default)]
struct Slot {
    /// Frame tick of delivery.
    tick: u64,
    /// Tick the broadcasts were sent in (the loss draws' tick).
    sent: u64,
    /// (sender, broadcast), one per sender, sorted by sender.
    broadcasts: Vec<(u32, Broadcast)>,
    /// The sender's position at send time, one per broadcast.
    from: Vec<[f64; 2]>,
    /// (receiver, sender, index into `broadcasts`), sorted.
    deliveries: Vec<(u32, u32, usize)>,
}

/// The simulated world of one run.
#[derive(Debug, Clone)]
pub struct Sim {
    dt: f64,
    tick: u64,
    occupancy: Occupancy,
    terrain: Option<Terrain>,
    radio: Radio,
    latency_ticks: u64,
    sensing_radius: f64,
    rays: u32,
    default_comm_radius: f64,
    initial_velocity: [f64; 2],
    bodies: BTreeMap<u32, Body>,
    /// Broadcasts in flight, one slot per frame tick of delivery, oldest first.
    in_flight: VecDeque<Slot>,
    collisions: u64,
    delivered: u64,
    dropped: u64,
    late_frames: u64,
    /// Most neighbours in one frame ([`MAX_NEIGHBORS`]; lower only in tests).
    max_neighbors: usize,
    max_inclination_deg: f64,
    /// Scenario events not applied yet, (tick, event) in the order they apply.
    pending: VecDeque<(u64, EventSpec)>,
    /// `[[world.exits]]` regions `[xmin, ymin, xmax, ymax]`: a body inside one at the start
    /// of a tick leaves the world ([`Sim::apply_due_events`]).
    exits: Vec<[f64; 4]>,
    /// Which robots have unicycle bodies (`robots.model`, `[[robots.bodies]]`).
    robots: RobotsSpec,
    /// A unicycle's start heading [rad].
    start_heading: f64,
    sensor: Sensor,
    /// The fan's rays ([`crate::sensing::fan`] of `rays`), computed once.
    fan: Vec<(f64, [f64; 2])>,
    /// Whether the radio relays the broadcasts ([`Sim::without_relay`]).
    relay: bool,
    /// The parameters the world holds every robot to ([`Sim::set_authority`]).
    authority: Authority,
    /// Broadcasts refused by [`Authority::adopt`], per sender.
    refusals: RefusalTally,
    /// Each sender's first refusal, until [`Sim::take_first_refusals`].
    first_refusals: Vec<(u32, Refusal)>,
    /// Point-body commands cut to the speed or acceleration limit.
    limited_commands: u64,
}

/// The obstacle sensor of `[sensing]`.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Sensor {
    /// World-frame rays, exact ([`crate::sensing::sense`]).
    Fan,
    /// A laser scan from the heading, with range noise and reach
    /// ([`crate::sensing::scan`]): `sensing.max_range`, or the body's R_s (+ r) without.
    Scan {
        range_noise: f64,
        max_range: Option<f64>,
    },
}

/// What one scenario event did ([`Sim::apply_due_events`]).
#[derive(Debug, Clone, PartialEq)]
pub struct EventOutcome {
    /// Tick at which it was applied.
    pub tick: u64,
    /// Its `action`, or `exit` for the robots that left through a `[[world.exits]]`
    /// region.
    pub action: &'static str,
    /// Robots destroyed by it (or that left through the exit), sorted: their processes
    /// must be stopped.
    pub destroyed: Vec<u32>,
    /// Human-readable account for the log.
    pub detail: String,
}

/// Tiles of fewer bodies than this are not split further across threads: below it the
/// hand-off costs more than the work.
const PAR_MIN: usize = 64;

/// What moving one body did.
#[derive(Debug, Clone, Copy, Default)]
struct Moved {
    blocked: bool,
    /// The command was cut to the body's limits ([`Authority::limit_command`]).
    limited: bool,
}

/// Move body `id` by its robot's output of this tick (`None`: it sent none). A body
/// whose robot never answered keeps its entry velocity and does not move by it; a
/// unicycle given no wheel command brakes. A point body's command is carried out within
/// the limits of `authority`: no faster than V_max, gaining at most a_max·Δt of speed.
fn move_body(
    occ: &Occupancy,
    authority: &Authority,
    dt: f64,
    id: u32,
    body: &mut Body,
    out: Option<&RobotOutput>,
) -> Moved {
    if !body.commanded && out.is_none() {
        return Moved::default();
    }
    body.commanded = true;
    if let Some(drive) = body.drive {
        let cmd = out.and_then(|o| o.wheels).unwrap_or_default();
        return Moved {
            blocked: !move_unicycle(occ, dt, body, drive, cmd),
            limited: false,
        };
    }
    let cmd = out
        .map(|o| o.velocity)
        .filter(|v| finite2(*v))
        .unwrap_or([0.0, 0.0]);
    if cmd == [0.0, 0.0] {
        body.velocity = cmd;
        body.last_speed = 0.0;
        return Moved::default();
    }
    let speed = body.velocity[0]
        .hypot(body.velocity[1])
        .max(body.last_speed);
    let (cmd, limited) = authority.limit_command(id, cmd, speed, dt);
    body.last_speed = cmd[0].hypot(cmd[1]);
    Moved {
        blocked: !move_point(occ, dt, body, cmd),
        limited,
    }
}

/// A point body's straight move by `cmd` over Δt; false (and v = 0) if blocked.
fn move_point(occ: &Occupancy, dt: f64, body: &mut Body, cmd: [f64; 2]) -> bool {
    let p = body.position;
    let q = [p[0] + cmd[0] * dt, p[1] + cmd[1] * dt];
    if occ.move_is_free(p, q) {
        body.position = q;
        body.velocity = cmd;
        true
    } else {
        body.velocity = [0.0, 0.0];
        false
    }
}

/// One tick of a unicycle body under `cmd` ([`Unicycle::step`]). Returns false for a
/// blocked move: the step would take its disc into an obstacle or out of the walled
/// bounds, so the body stays where it is with v = 0 (it may still turn in place).
fn move_unicycle(occ: &Occupancy, dt: f64, body: &mut Body, drive: Drive, cmd: Wheels) -> bool {
    let state = UnicycleState {
        position: body.position,
        heading: drive.heading,
        wheels: drive.wheels,
    };
    let next = drive.model.step(state, cmd, dt);
    let p = body.position;
    let q = next.position;
    let r = drive.model.radius;
    // A body spawned touching an obstacle may move out of it, not further in.
    let free = occ.move_is_free(p, q) && {
        let at_q = rim_blocked(occ, q, r);
        at_q == 0 || at_q < rim_blocked(occ, p, r)
    };
    let (position, wheels) = if free {
        (q, next.wheels)
    } else {
        (
            p,
            Wheels {
                v: 0.0,
                omega: next.wheels.omega,
            },
        )
    };
    body.position = position;
    body.drive = Some(Drive {
        heading: next.heading,
        wheels,
        ..drive
    });
    body.velocity = along(next.heading, wheels.v);
    free
}

/// How many of the [`RIM_POINTS`] on the rim of a disc of radius `r` at `c` are in an
/// obstacle or out of bounds.
fn rim_blocked(occ: &Occupancy, c: [f64; 2], r: f64) -> usize {
    if r <= 0.0 {
        return 0;
    }
    (0..RIM_POINTS)
        .filter(|&k| {
            let a = std::f64::consts::TAU * f64::from(k) / f64::from(RIM_POINTS);
            let q = [c[0] + r * a.cos(), c[1] + r * a.sin()];
            !(occ.in_bounds(q) && occ.is_free(q))
        })
        .count()
}

/// v along heading θ: (v cos θ, v sin θ).
fn along(heading: f64, v: f64) -> [f64; 2] {
    let (s, c) = heading.sin_cos();
    [v * c, v * s]
}

fn finite2(v: [f64; 2]) -> bool {
    v[0].is_finite() && v[1].is_finite()
}

/// The deliveries sorted by (receiver, sender, broadcast) without a sort: `per_sender[b]`
/// holds the receivers (indices into `ids`) of broadcast b, the senders in id order, and
/// each delivery goes to its receiver's run (a counting sort by receiver). The receivers
/// are split into one range per thread, each range filled by one thread walking every
/// sender in order, so any number of threads gives the order of one.
fn by_receiver(
    ids: &[u32],
    per_sender: &[(Vec<u32>, u64)],
    broadcasts: &[(u32, Broadcast)],
) -> Vec<(u32, u32, usize)> {
    let n = ids.len();
    let parts = rayon::current_num_threads().clamp(1, n.max(1));
    let per = n.div_ceil(parts).max(1);
    let range = |p: usize| (p * per).min(n)..((p + 1) * per).min(n);
    // How many deliveries each receiver of each range has.
    let counts: Vec<Vec<usize>> = (0..parts)
        .into_par_iter()
        .map(|p| {
            let r = range(p);
            let mut c = vec![0usize; r.len()];
            for (got, _) in per_sender {
                for &k in got {
                    if r.contains(&(k as usize)) {
                        c[k as usize - r.start] += 1;
                    }
                }
            }
            c
        })
        .collect();
    let total = counts.iter().flatten().sum();
    let mut deliveries = vec![(0, 0, 0); total];
    let mut chunks = Vec::with_capacity(parts);
    let mut rest: &mut [(u32, u32, usize)] = &mut deliveries;
    for c in &counts {
        let (chunk, tail) = std::mem::take(&mut rest).split_at_mut(c.iter().sum());
        chunks.push(chunk);
        rest = tail;
    }
    chunks
        .into_par_iter()
        .zip(counts)
        .enumerate()
        .for_each(|(p, (chunk, mut next))| {
            let r = range(p);
            let mut at = 0;
            for c in &mut next {
                (*c, at) = (at, at + *c);
            }
            for (b, ((got, _), &(sender, _))) in per_sender.iter().zip(broadcasts).enumerate() {
                for &k in got {
                    let k = k as usize;
                    if r.contains(&k) {
                        let at = &mut next[k - r.start];
                        chunk[*at] = (ids[k], sender, b);
                        *at += 1;
                    }
                }
            }
        });
    deliveries
}

/// Keep the `cap` neighbours nearest by measured distance (ties: lower id), in id order.
/// A frame over the wire limit would be refused by its robot, so the crowd's farthest
/// go; what a robot hears then depends on positions only, the same on the bus and in the
/// in-process oracle.
pub fn keep_nearest(neighbors: &mut Vec<Neighbor>, cap: usize) {
    if neighbors.len() <= cap {
        return;
    }
    neighbors.sort_by(|a, b| {
        a.rel_pos
            .norm_squared()
            .total_cmp(&b.rel_pos.norm_squared())
            .then(a.id.cmp(&b.id))
    });
    neighbors.truncate(cap);
    neighbors.sort_by_key(|n| n.id);
}

impl Sim {
    /// The world of `scenario`: loads the terrain (the error names a missing or
    /// undecodable image), builds the obstacle map, seeds the radio. No robots yet.
    pub fn new(scenario: &Scenario) -> Result<Sim, WorldError> {
        if !(scenario.dt.is_finite() && scenario.dt > 0.0) {
            return Err(WorldError::Config(format!(
                "dt must be > 0, got {}",
                scenario.dt
            )));
        }
        let w = &scenario.world;
        let terrain = match (&w.terrain, scenario.terrain_path()) {
            (Some(t), Some(path)) => {
                Some(Terrain::load(&path, t.metres_per_pixel, t.height_scale)?)
            }
            _ => None,
        };
        let bounds = match (w.bounds, &terrain) {
            (Some(b), _) => b,
            (None, Some(t)) => [
                0.0,
                0.0,
                t.width() as f64 * t.metres_per_pixel(),
                t.height() as f64 * t.metres_per_pixel(),
            ],
            (None, None) => {
                return Err(WorldError::Config(
                    "world.bounds is required unless world.terrain is given".into(),
                ))
            }
        };
        let shapes = w.obstacles.iter().map(Shape::from_spec).collect();
        let occupancy = Occupancy::new(
            bounds,
            w.walls,
            terrain.as_ref(),
            w.max_inclination_deg,
            shapes,
        )?;
        Ok(Sim {
            dt: scenario.dt,
            tick: 0,
            occupancy,
            terrain,
            radio: Radio::from_spec(scenario.seed, &scenario.radio),
            latency_ticks: u64::from(scenario.radio.latency_ticks),
            sensing_radius: scenario.fluid.sensing_radius,
            rays: scenario.sensing.rays,
            default_comm_radius: scenario.fluid.communication_radius,
            initial_velocity: if finite2(scenario.robots.initial_velocity) {
                scenario.robots.initial_velocity
            } else {
                [0.0, 0.0]
            },
            bodies: BTreeMap::new(),
            in_flight: VecDeque::new(),
            collisions: 0,
            delivered: 0,
            dropped: 0,
            late_frames: 0,
            max_neighbors: MAX_NEIGHBORS,
            max_inclination_deg: w.max_inclination_deg,
            robots: scenario.robots.clone(),
            start_heading: scenario.start_heading(),
            sensor: match scenario.sensing.model {
                SensorModel::Fan => Sensor::Fan,
                SensorModel::Scan => Sensor::Scan {
                    range_noise: scenario.sensing.range_noise,
                    max_range: scenario.sensing.max_range,
                },
            },
            relay: true,
            authority: Authority::new(scenario.robot_params(0)),
            refusals: RefusalTally::default(),
            first_refusals: Vec::new(),
            limited_commands: 0,
            fan: fan(scenario.sensing.rays),
            exits: w.exits.iter().map(|e| e.region).collect(),
            pending: {
                let mut ev: Vec<(u64, EventSpec)> = scenario
                    .events
                    .iter()
                    .map(|e| (e.tick(scenario.dt), e.clone()))
                    .collect();
                // Stable: events of one tick apply in file order.
                ev.sort_by_key(|(k, _)| *k);
                ev.into()
            },
        })
    }

    /// A world whose radio relays nothing: the robots hear each other on a network of
    /// their own (world-sim `--ros2`). Their broadcasts still give each body's R_c and
    /// density to the statistics; `delivered` and `dropped` stay 0 and every frame's
    /// neighbour list is empty.
    pub fn without_relay(mut self) -> Sim {
        self.relay = false;
        self
    }

    /// Apply the scenario events due at the current tick (those whose tick ≤ now), in
    /// order, then let the bodies inside a `[[world.exits]]` region leave the world (one
    /// outcome per exit that someone left by, action `exit`, its robots in `destroyed`:
    /// their processes must be stopped as a destroyed robot's are). Call it at the start
    /// of a tick, before [`Sim::frames`]; world-sim and the in-process oracle both do, so
    /// they stay identical.
    pub fn apply_due_events(&mut self) -> Vec<EventOutcome> {
        let mut out = self.apply_events_through(self.tick);
        out.extend(self.leave_by_exits());
        out
    }

    /// Remove the bodies inside an exit region (a body in two leaves by the first).
    fn leave_by_exits(&mut self) -> Vec<EventOutcome> {
        let mut out = Vec::new();
        for k in 0..self.exits.len() {
            let r = self.exits[k];
            let left: Vec<u32> = self
                .bodies
                .iter()
                .filter(|(_, b)| {
                    let p = b.position;
                    p[0] >= r[0] && p[0] <= r[2] && p[1] >= r[1] && p[1] <= r[3]
                })
                .map(|(&id, _)| id)
                .collect();
            if left.is_empty() {
                continue;
            }
            for &id in &left {
                self.remove_robot(id);
            }
            out.push(EventOutcome {
                tick: self.tick,
                action: "exit",
                detail: format!(
                    "{} robots left through exit {k} {r:?}: {left:?}",
                    left.len()
                ),
                destroyed: left,
            });
        }
        out
    }

    /// Continue at `tick` (a restarted world-sim): the events before it take effect, the
    /// clock jumps there. Call before any robot is added.
    pub fn skip_to(&mut self, tick: u64) {
        if tick > 0 {
            self.apply_events_through(tick - 1);
        }
        self.tick = self.tick.max(tick);
    }

    /// Apply every pending event whose tick is ≤ `tick` (viewers rebuilding the world
    /// of a past time use this on a fresh [`Sim`]).
    pub fn apply_events_through(&mut self, tick: u64) -> Vec<EventOutcome> {
        let mut out = Vec::new();
        while self.pending.front().is_some_and(|(k, _)| *k <= tick) {
            let Some((_, event)) = self.pending.pop_front() else {
                break;
            };
            out.push(self.apply_event(&event));
        }
        out
    }

    fn apply_event(&mut self, event: &EventSpec) -> EventOutcome {
        let mut destroyed = Vec::new();
        let detail = match event {
            EventSpec::Destroy { region, max, .. } => {
                let c = [(region[0] + region[2]) / 2.0, (region[1] + region[3]) / 2.0];
                let mut inside: Vec<(f64, u32)> = self
                    .bodies
                    .iter()
                    .filter(|(_, b)| {
                        let p = b.position;
                        p[0] >= region[0]
                            && p[0] <= region[2]
                            && p[1] >= region[1]
                            && p[1] <= region[3]
                    })
                    .map(|(&id, b)| ((b.position[0] - c[0]).hypot(b.position[1] - c[1]), id))
                    .collect();
                inside.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                if let Some(m) = max {
                    inside.truncate(*m as usize);
                }
                destroyed = inside.into_iter().map(|(_, id)| id).collect();
                destroyed.sort_unstable();
                for &id in &destroyed {
                    self.remove_robot(id);
                }
                format!(
                    "destroyed {} robots in {region:?}: {destroyed:?}",
                    destroyed.len()
                )
            }
            EventSpec::RemoveObstacle { obstacle, .. } => {
                if self.occupancy.remove_shape(*obstacle) {
                    format!("removed obstacle {obstacle}")
                } else {
                    format!("obstacle {obstacle} was not in place: nothing removed")
                }
            }
            EventSpec::AddObstacle { obstacle, .. } => {
                match self.occupancy.add_shape(Shape::from_spec(obstacle)) {
                    Ok(k) => format!("added obstacle {k}"),
                    Err(e) => format!("obstacle not added: {e}"),
                }
            }
            EventSpec::Radio {
                loss,
                latency_ticks,
                noise_std,
                ..
            } => {
                self.radio = self.radio.with(*loss, *noise_std);
                if let Some(l) = latency_ticks {
                    self.latency_ticks = u64::from(*l);
                }
                // What is in force now, the values the event left alone included.
                format!(
                    "radio: loss {}, latency {} ticks, noise σ {} m",
                    self.radio.loss(),
                    self.latency_ticks,
                    self.radio.noise_std()
                )
            }
            EventSpec::Flatten { region, .. } => match &mut self.terrain {
                Some(t) => {
                    let n = t.flatten(*region);
                    self.occupancy.set_terrain(t, self.max_inclination_deg);
                    format!("levelled {n} terrain cells in {region:?}")
                }
                None => "no terrain to level".to_string(),
            },
        };
        EventOutcome {
            tick: self.tick,
            action: event.action(),
            destroyed,
            detail,
        }
    }

    /// Give robot `id` a body at `spawn` with the scenario's initial velocity. Refuses a
    /// duplicate id, a non-finite point, a point outside the bounds or inside an obstacle.
    ///
    /// The new robot hears the broadcasts due in this tick's frames whose sender was in
    /// range of `spawn` when it sent them (each with its own loss draw, as for a receiver
    /// that was there): a node is switched on at its entrance before it is released, so
    /// its first control tick sees its neighbours. Without them its first tick would have
    /// nobody heard and (48) would stop it, discarding the entry velocity.
    pub fn add_robot(&mut self, id: u32, spawn: [f64; 2]) -> Result<(), WorldError> {
        if self.bodies.contains_key(&id) {
            return Err(WorldError::DuplicateRobot(id));
        }
        let refuse = |reason: &str| WorldError::Spawn {
            id,
            position: spawn,
            reason: reason.into(),
        };
        if !finite2(spawn) {
            return Err(refuse("not a finite point"));
        }
        if !self.occupancy.in_bounds(spawn) {
            return Err(refuse("outside the world bounds"));
        }
        if !self.occupancy.is_free(spawn) {
            return Err(refuse("inside an obstacle"));
        }
        let drive = self.robots.body_of(id).map(|model| {
            let heading = wrap_angle(self.start_heading);
            let (sin, cos) = heading.sin_cos();
            // The entry velocity's part along the heading is the start speed.
            let v = (self.initial_velocity[0] * cos + self.initial_velocity[1] * sin)
                .clamp(-model.max_speed, model.max_speed);
            Drive {
                model,
                heading,
                wheels: Wheels { v, omega: 0.0 },
            }
        });
        let velocity = match &drive {
            Some(d) => along(d.heading, d.wheels.v),
            None => self.initial_velocity,
        };
        self.bodies.insert(
            id,
            Body {
                position: spawn,
                velocity,
                last: None,
                commanded: false,
                drive,
                last_speed: 0.0,
            },
        );
        if let Some(slot) = self.in_flight.iter_mut().find(|s| s.tick == self.tick) {
            for (k, ((sender, b), from)) in slot.broadcasts.iter().zip(&slot.from).enumerate() {
                if !self.bodies.contains_key(sender) {
                    continue;
                }
                let d = (spawn[0] - from[0]).hypot(spawn[1] - from[1]);
                if d > b.comm_radius {
                    continue;
                }
                if self
                    .radio
                    .delivered(slot.sent, *sender, id, d, b.comm_radius)
                {
                    slot.deliveries.push((id, *sender, k));
                    self.delivered += 1;
                } else {
                    self.dropped += 1;
                }
            }
            slot.deliveries.sort_unstable();
        }
        Ok(())
    }

    /// Remove robot `id`'s body (its node is gone): absent from later frames, neighbour
    /// lists, metrics and poses; its broadcasts in flight are discarded.
    pub fn remove_robot(&mut self, id: u32) {
        if self.bodies.remove(&id).is_some() {
            for slot in &mut self.in_flight {
                slot.deliveries.retain(|&(r, s, _)| r != id && s != id);
            }
        }
    }

    /// Whether robot `id` has a body.
    pub fn contains(&self, id: u32) -> bool {
        self.bodies.contains_key(&id)
    }

    /// Number of live robots.
    pub fn robot_count(&self) -> usize {
        self.bodies.len()
    }

    /// Ids of the live robots, sorted.
    pub fn robot_ids(&self) -> Vec<u32> {
        self.bodies.keys().copied().collect()
    }

    /// The current tick.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated time [s] = tick · Δt.
    pub fn time(&self) -> f64 {
        self.tick as f64 * self.dt
    }

    /// Δt [s].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The obstacle map (for viewers and tests).
    pub fn occupancy(&self) -> &Occupancy {
        &self.occupancy
    }

    /// The terrain's slope-obstacle cells, row-major from the bottom (empty without one).
    pub fn slope_obstacles(&self) -> Vec<bool> {
        self.terrain
            .as_ref()
            .map_or_else(Vec::new, |t| t.slope_obstacles(self.max_inclination_deg))
    }

    /// R_s, the obstacle sensor's range [m].
    pub fn sensing_radius(&self) -> f64 {
        self.sensing_radius
    }

    /// R_c of a robot that has not broadcast its own yet [m] (`fluid.communication_radius`).
    pub fn default_comm_radius(&self) -> f64 {
        self.default_comm_radius
    }

    /// The terrain, if the world has one.
    pub fn terrain(&self) -> Option<&Terrain> {
        self.terrain.as_ref()
    }

    /// The frames of the current tick, one per live robot, sorted by id (neighbours
    /// sorted by id). Does not change the world: calling it twice gives the same frames.
    pub fn frames(&self) -> Vec<SensorFrame> {
        let time = self.time();
        let slot = self.in_flight.iter().find(|s| s.tick == self.tick);
        // In parallel over the bodies (each frame reads the world, writes nothing), in id
        // order: the result is the sequential one for any thread count.
        let bodies: Vec<(&u32, &Body)> = self.bodies.iter().collect();
        // Where each sender of the slot's broadcasts is now (`None`: removed since).
        let now: Vec<Option<[f64; 2]>> = slot.map_or_else(Vec::new, |s| {
            // Both in id order: one walk.
            let mut live = bodies.iter().peekable();
            s.broadcasts
                .iter()
                .map(|&(sender, _)| {
                    while live.next_if(|(&id, _)| id < sender).is_some() {}
                    live.peek()
                        .filter(|(&id, _)| id == sender)
                        .map(|(_, b)| b.position)
                })
                .collect()
        });
        bodies
            .par_iter()
            .with_min_len(PAR_MIN)
            .map(|&(&id, body)| {
                let (heard, broadcasts) = slot.map_or((&[][..], &[][..]), |s| {
                    let lo = s.deliveries.partition_point(|d| d.0 < id);
                    let n = s.deliveries[lo..].iter().take_while(|d| d.0 == id).count();
                    (&s.deliveries[lo..lo + n], &s.broadcasts[..])
                });
                // v_i of rel_vel is the velocity the robot's FDL runs on: for a unicycle
                // that of the steered point ahead of the axle, ṗ of (U2).
                let own = body.drive.map_or(body.velocity, |d| {
                    d.model.point_velocity(d.heading, d.wheels)
                });
                let mut neighbors: Vec<Neighbor> = Vec::with_capacity(heard.len());
                for &(_, sender, k) in heard {
                    let b = &broadcasts[k].1;
                    let Some(other) = now[k] else {
                        continue;
                    };
                    let noise = self.radio.noise(self.tick, sender, id);
                    neighbors.push(Neighbor {
                        id: sender,
                        rel_pos: Vector2::new(
                            other[0] - body.position[0] + noise[0],
                            other[1] - body.position[1] + noise[1],
                        ),
                        rel_vel: Vector2::new(b.velocity[0] - own[0], b.velocity[1] - own[1]),
                        flow: b.flow,
                        mass: b.mass,
                        viscosity: b.viscosity,
                        smoothing_length: b.smoothing_length,
                    });
                }
                keep_nearest(&mut neighbors, self.max_neighbors);
                SensorFrame {
                    version: PROTOCOL_VERSION,
                    id,
                    tick: self.tick,
                    time,
                    position: body.position,
                    z: self
                        .terrain
                        .as_ref()
                        .map_or(0.0, |t| t.height_at(body.position)),
                    velocity: body.velocity,
                    obstacles: self.sense(id, body),
                    neighbors,
                    params: None,
                    drive: body.drive.map(|d| DriveReading {
                        heading: d.heading,
                        wheels: d.wheels,
                    }),
                }
            })
            .collect()
    }

    /// Apply the outputs of the current tick, move the bodies, relay the broadcasts and
    /// advance to the next tick. Outputs of another tick or of an unknown robot are
    /// ignored (world-sim counts late ones with [`Sim::note_late_frame`]); of several
    /// outputs of one robot the first counts; a robot without output holds still.
    pub fn apply(&mut self, outputs: &[RobotOutput]) {
        // This tick's outputs by (id, place in `outputs`): the first of each id first.
        let mut mine: Vec<(u32, usize)> = outputs
            .iter()
            .enumerate()
            .filter(|(_, o)| o.tick == self.tick)
            .map(|(k, o)| (o.id, k))
            .collect();
        if !mine.is_sorted() {
            mine.sort_unstable();
        }
        // Send-time positions: the radio reaches whoever is in range at tick k.
        let ids: Vec<u32> = self.bodies.keys().copied().collect();
        let positions: Vec<[f64; 2]> = self.bodies.values().map(|b| b.position).collect();
        // Each body's output (the first of its robot's), beside the body.
        let mut next = mine.iter().peekable();
        let by_body: Vec<Option<&RobotOutput>> = ids
            .iter()
            .map(|&id| {
                while next.next_if(|(o, _)| *o < id).is_some() {}
                let first = next.next_if(|(o, _)| *o == id).map(|&(_, k)| &outputs[k]);
                while next.next_if(|(o, _)| *o == id).is_some() {}
                first
            })
            .collect();

        // Each body moves on its own against the obstacles (no body blocks another), so
        // the moves run in parallel; the counts of blocked and limited ones are sums.
        let (occ, dt, authority) = (&self.occupancy, self.dt, &self.authority);
        let mut bodies: Vec<(&u32, &mut Body)> = self.bodies.iter_mut().collect();
        let (blocked, limited): (u64, u64) = bodies
            .par_iter_mut()
            .zip(by_body.par_iter())
            .with_min_len(PAR_MIN)
            .map(|((id, body), out)| {
                let m = move_body(occ, authority, dt, **id, body, *out);
                (u64::from(m.blocked), u64::from(m.limited))
            })
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        self.collisions += blocked;
        self.limited_commands += limited;

        let mut slot = Slot {
            tick: self
                .tick
                .saturating_add(1)
                .saturating_add(self.latency_ticks),
            sent: self.tick,
            ..Slot::default()
        };
        // Relayed as the world knows the sender: over its R_c in the set, with its flow
        // variables in their ranges, never as it claims. Each check is a function of the
        // output and the set, so they run in parallel; the senders are then taken in id
        // order.
        let adopted: Vec<Option<Result<Broadcast, Refusal>>> = by_body
            .par_iter()
            .zip(ids.par_iter())
            .with_min_len(PAR_MIN)
            .map(|(out, &sender)| {
                let out = (*out)?;
                out.broadcast.validate().ok()?;
                Some(authority.adopt(sender, &out.broadcast))
            })
            .collect();
        for (k, adoption) in adopted.into_iter().enumerate() {
            let sender = ids[k];
            let b = match adoption {
                None => continue,
                Some(Ok(b)) => b,
                Some(Err(why)) => {
                    if self.refusals.note(sender) {
                        self.first_refusals.push((sender, why));
                    }
                    continue;
                }
            };
            slot.broadcasts.push((sender, b));
            slot.from.push(positions[k]);
            bodies[k].1.last = Some(b);
        }
        drop(bodies);
        let max_rc = slot
            .broadcasts
            .iter()
            .map(|(_, b)| b.comm_radius)
            .fold(0.0, f64::max);
        let index = SpatialIndex::new(&positions, max_rc.max(1e-6));
        if self.relay {
            // Every loss draw is a function of (tick, sender, receiver): the senders are
            // taken in parallel, each giving the bodies it reaches in any order.
            let (radio, tick) = (&self.radio, self.tick);
            let per_sender: Vec<(Vec<u32>, u64)> = slot
                .broadcasts
                .par_iter()
                .zip(slot.from.par_iter())
                .with_min_len(PAR_MIN)
                .map(|(&(sender, b), &from)| {
                    let mut got = Vec::new();
                    let mut lost = 0;
                    index.for_each_within(from, b.comm_radius, |r| {
                        let receiver = ids[r];
                        if receiver == sender {
                            return;
                        }
                        let d = || (positions[r][0] - from[0]).hypot(positions[r][1] - from[1]);
                        if radio.delivered_over(tick, sender, receiver, d, b.comm_radius) {
                            got.push(r as u32);
                        } else {
                            lost += 1;
                        }
                    });
                    (got, lost)
                })
                .collect();
            for (got, lost) in &per_sender {
                self.delivered += got.len() as u64;
                self.dropped += lost;
            }
            slot.deliveries = by_receiver(&ids, &per_sender, &slot.broadcasts);
        }
        // This tick's deliveries were in this tick's frames; drop them.
        while self.in_flight.front().is_some_and(|s| s.tick <= self.tick) {
            self.in_flight.pop_front();
        }
        self.in_flight.push_back(slot);
        self.tick += 1;
    }

    /// The obstacle points robot `id` senses from `body` in this tick's frame.
    ///
    /// A disc body senses R_s beyond its rim, to R_s + r from its centre: its robot works in
    /// configuration space and takes each point's clearance from the rim (robot-node's
    /// `Brain`), so R_s keeps the thesis's meaning, the distance at which a surface is felt.
    fn sense(&self, id: u32, body: &Body) -> Vec<fluidswarm_fdl::ObstaclePoint> {
        let reach = self.sensing_radius + body.drive.map_or(0.0, |d| d.model.radius);
        match self.sensor {
            Sensor::Fan => sense_fan(&self.occupancy, body.position, reach, &self.fan),
            Sensor::Scan {
                range_noise,
                max_range,
            } => scan(
                &self.occupancy,
                &ScanSpec {
                    origin: body.position,
                    heading: body.drive.map_or(0.0, |d| d.heading),
                    beams: self.rays,
                    max_range: max_range.unwrap_or(reach),
                    keep_within: reach,
                },
                |beam| self.radio.range_noise(self.tick, id, beam, range_noise),
            ),
        }
    }

    /// Each body's last broadcast, by id (none for a robot that has not sent one).
    pub fn last_broadcasts(&self) -> Vec<(u32, Broadcast)> {
        self.bodies
            .iter()
            .filter_map(|(&id, b)| b.last.map(|l| (id, l)))
            .collect()
    }

    /// Each unicycle body's heading [rad], by id (no entry for a point body).
    pub fn headings(&self) -> BTreeMap<u32, f64> {
        self.bodies
            .iter()
            .filter_map(|(&id, b)| b.drive.map(|d| (id, d.heading)))
            .collect()
    }

    /// Count one output of robot `id` that arrived too late for its tick; returns whether
    /// it counted. Only a robot with a body can be late: an output for an unknown id is
    /// no frame of this world (world-sim rejects it), so `late_frames` stays what the
    /// in-process oracle counts.
    pub fn note_late_frame(&mut self, id: u32) -> bool {
        if !self.bodies.contains_key(&id) {
            return false;
        }
        self.late_frames = self.late_frames.saturating_add(1);
        true
    }

    /// Hold every robot to the parameters of `authority` from the next [`Sim::apply`]
    /// on: the CCL's set in force (world-sim takes it from each round's decision, or
    /// from `ccl/params` in real time). Until then, the scenario's.
    pub fn set_authority(&mut self, authority: Authority) {
        self.authority = authority;
    }

    /// The parameters the world holds the robots to.
    pub fn authority(&self) -> &Authority {
        &self.authority
    }

    /// Broadcasts the world refused to relay, per sender ([`Authority::adopt`]).
    pub fn refusals(&self) -> &RefusalTally {
        &self.refusals
    }

    /// The first refusal of each sender refused since the last call (to log once).
    pub fn take_first_refusals(&mut self) -> Vec<(u32, Refusal)> {
        std::mem::take(&mut self.first_refusals)
    }

    /// Point-body commands cut to the speed or acceleration limit so far.
    pub fn limited_commands(&self) -> u64 {
        self.limited_commands
    }

    /// Lower the neighbours per frame below [`MAX_NEIGHBORS`] (tests of the cut).
    pub fn set_max_neighbors(&mut self, cap: usize) {
        self.max_neighbors = cap.min(MAX_NEIGHBORS);
    }

    /// `(id, position, velocity)` of every live robot, sorted by id.
    pub fn poses(&self) -> Vec<(u32, [f64; 2], [f64; 2])> {
        self.bodies
            .iter()
            .map(|(&id, b)| (id, b.position, b.velocity))
            .collect()
    }

    /// The bodies now, as the CCL sees them (`world/state`, the lockstep round).
    pub fn state(&self) -> WorldState {
        WorldState {
            tick: self.tick,
            time: self.time(),
            dt: self.dt,
            robots: self
                .bodies
                .iter()
                .map(|(&id, b)| BodyState {
                    id,
                    position: b.position,
                    velocity: b.velocity,
                })
                .collect(),
        }
    }

    /// Statistics of the current state ([`crate::metrics`]). A robot's R_c is the one of
    /// its last broadcast, or the scenario's `fluid.communication_radius` before it sent
    /// any; mean density is over the robots that have broadcast.
    pub fn metrics(&self) -> MetricsSample {
        let positions: Vec<[f64; 2]> = self.bodies.values().map(|b| b.position).collect();
        let radii: Vec<f64> = self
            .bodies
            .values()
            .map(|b| b.last.map_or(self.default_comm_radius, |l| l.comm_radius))
            .collect();
        let n = self.bodies.len();
        let mean = |xs: &mut dyn Iterator<Item = f64>| {
            let (s, c) = xs.fold((0.0, 0usize), |(s, c), x| (s + x, c + 1));
            if c == 0 {
                0.0
            } else {
                s / c as f64
            }
        };
        let graph = radio_graph(&positions, &radii);
        MetricsSample {
            t: self.time(),
            tick: self.tick,
            robots: n as u32,
            coverage_m2: coverage_m2(&self.occupancy, &positions, self.sensing_radius),
            mean_speed: mean(
                &mut self
                    .bodies
                    .values()
                    .map(|b| b.velocity[0].hypot(b.velocity[1])),
            ),
            mean_density: mean(
                &mut self
                    .bodies
                    .values()
                    .filter_map(|b| b.last.map(|l| l.flow.density)),
            ),
            mean_separation: graph.mean_separation,
            separation_std: graph.separation_std,
            mean_neighbors: graph.mean_neighbors,
            components: graph.components,
            collisions: self.collisions,
            delivered: self.delivered,
            dropped: self.dropped,
            late_frames: self.late_frames,
            mean_neighbor_distance: graph.mean_neighbor_distance,
            neighbor_distance_std: graph.neighbor_distance_std,
            nearest_spacing: graph.nearest_spacing,
            nearest_spacing_std: graph.nearest_spacing_std,
        }
    }
}
