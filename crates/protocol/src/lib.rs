//! # fluidswarm-protocol — the frame layer of the fluidswarm bus
//!
//! Every robot is its own `robot-node` process and talks to `world-sim` (its body, the
//! environment and the radio) and to the CCL only over zenoh. This crate is what those
//! processes agree on, and nothing else: key expressions ([`Keys`]), typed messages
//! ([`Hello`], [`SensorFrame`], [`RobotOutput`], [`ParamSet`], [`RunEnd`],
//! [`CclRound`], [`CclDecision`], [`DeployRequest`], [`DeployReply`], [`MetricsSample`],
//! [`TelemetryPoses`], [`TelemetryEvent`]) and a codec ([`encode`], [`decode`]) that never trusts the bytes it
//! is given. It is pure: no zenoh, no I/O, no clock — so it can be tested byte by byte.
//!
//! The messages carry the Fluid Dynamics Layer's own types ([`fluidswarm_fdl::Neighbor`],
//! [`fluidswarm_fdl::ObstaclePoint`], [`fluidswarm_fdl::FlowVars`],
//! [`fluidswarm_fdl::FluidParams`], [`fluidswarm_fdl::Guidance`]): what a robot senses and
//! hears each tick is exactly the input of one pass of the thesis's Listing 1, and what it
//! broadcasts is exactly what its neighbours need one tick later (ρ_j, p_j, ε_j, T_j, v_j,
//! m_j, μ_j, h_j; Ch. 4.3.1 c).
//!
//! docs/protocol.md lists each key expression with its publisher, subscribers, rate and
//! zenoh QoS.

mod access;
mod ccl;
mod claims;
mod codec;
mod field;
mod guidance_wire;
mod host;
mod keys;
mod messages;
mod metrics;
mod region;
mod round;
mod stop;
mod telemetry;

pub use access::{
    handshake_slots, Grant, Role, Ros2Binding, HANDSHAKE_SLOTS, HANDSHAKE_TIMEOUT_MS,
};
pub use ccl::{
    group_name_ok, BodyState, CclCommand, WorldState, MAX_COMMAND_BYTES, MAX_COMMAND_ROBOTS,
    MAX_GROUP_NAME,
};
pub use claims::{Authority, Refusal, RefusalTally, MAX_TALLIED_SENDERS};
pub use codec::{
    decode, decode_within, encode, DecodeError, Message, MAX_BUS_MESSAGE_BYTES,
    MAX_IDS_PER_OVERRIDE, MAX_MESSAGE_BYTES, MAX_NEIGHBORS, MAX_OBSTACLE_POINTS, MAX_OVERRIDES,
    MAX_REASON_CHARS, MAX_WORLD_STATE_BYTES,
};
pub use field::FieldBroadcast;
pub use host::{DeployOutcome, DeployReply, DeployRequest, HostName, MAX_HOST_NAME};
pub use keys::{KeyError, Keys, MAX_RUN_NAME_LEN};
pub use messages::{
    Applied, Broadcast, DriveReading, Hello, ParamSet, ParamStamp, RobotOutput, RobotOverride,
    RunEnd, Seal, SensorFrame, Wheels,
};
pub use metrics::{MetricsSample, METRICS_CSV_HEADER};
pub use region::{RegionLead, RegionOp, RegionReport, MAX_REGIONS, MAX_REGION_MESSAGE_BYTES};
pub use round::{Admission, CclDecision, CclRound, MAX_ADMISSIONS};
pub use stop::Stop;
pub use telemetry::{
    EventLevel, PoseEntry, TelemetryEvent, TelemetryPoses, MAX_EVENT_NAME_CHARS,
    MAX_EVENT_TEXT_CHARS, MAX_POSE_LINKS, MAX_POSE_ROBOTS,
};

/// Version of the wire format; the first field of every control-path message.
///
/// A receiver rejects any other version ([`DecodeError::Version`]) instead of guessing at
/// a layout it does not know: postcard is not self-describing, so a field added by a newer
/// sender would silently shift every field after it.
///
/// 2: `ParamSet::epoch`, `Broadcast::param_epoch`, `SensorFrame::params`, the `ccl/round`
/// messages, and the isolated-robot rule in `FluidParams`.
///
/// 3: adaptive deployment across hosts — `DeployRequest` and `DeployReply` on
/// `host/<name>/deploy`, and the host agent's role; `Applied` on `robot/<id>/applied`
/// (the CCL no longer subscribes to every output).
///
/// 4: `TelemetryPoses` on `telemetry/poses`, the bodies and radio links for a live view.
///
/// 5: `TelemetryEvent` on `telemetry/events`, scenario events and failures for a live view.
///
/// 6: `FluidParams::isolated` may be `Heard` (the (48) reading with Ω_i the neighbours
/// heard), a value a version-5 robot could not decode inside a `ParamSet`.
///
/// 7: `ParamSet::seal` and `Applied::seal`, the CCL's MAC over a set's stamp, so that a
/// robot can report only stamps the CCL issued.
///
/// 8: unicycle bodies — `SensorFrame::drive` (heading and wheel odometry),
/// `RobotOutput::wheels` (the (v, ω) command) and the headings in `TelemetryPoses`;
/// `FieldBroadcast` on `robot/<id>/field`, field robots' broadcasts to each other
/// (`robot-node --ros2`).
///
/// 9: `CclDecision::set`, the whole parameter set in force instead of its stamp: the
/// world relays each broadcast over the sender's R_c in that set and limits each body's
/// speed by it ([`Authority`]), never by what the robot claims.
///
/// 10: a world split into regions — `RegionLead` on `region/lead` and `RegionReport` on
/// `region/<r>/report`, with each region's liveliness token on `region/<r>/alive`.
pub const PROTOCOL_VERSION: u16 = 10;
