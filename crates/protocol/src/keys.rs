//! Key expressions: every topic of one run lives under `fluidswarm/<run>/`, so several
//! runs can share one zenoh network without hearing each other.

use thiserror::Error;

/// Longest run name accepted by [`Keys::new`].
pub const MAX_RUN_NAME_LEN: usize = 64;

/// Root of every key expression.
const ROOT: &str = "fluidswarm";

/// A run name that cannot be put into a key expression.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum KeyError {
    /// The run name is empty.
    #[error("run name must not be empty")]
    Empty,
    /// The run name is longer than [`MAX_RUN_NAME_LEN`].
    #[error("run name is {len} characters long, at most {MAX_RUN_NAME_LEN} allowed")]
    TooLong { len: usize },
    /// The run name holds a character outside `[A-Za-z0-9_-]` (zenoh gives `*`, `$`, `/`,
    /// `?`, `#` meaning, so they could widen a subscription to other runs).
    #[error("run name holds {ch:?}; only A-Z, a-z, 0-9, '_' and '-' are allowed")]
    BadChar { ch: char },
}

/// The key expressions of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    run: String,
    prefix: String,
}

impl Keys {
    /// Keys of the run `run` (1–64 characters of `[A-Za-z0-9_-]`).
    pub fn new(run: &str) -> Result<Keys, KeyError> {
        if run.is_empty() {
            return Err(KeyError::Empty);
        }
        let len = run.chars().count();
        if len > MAX_RUN_NAME_LEN {
            return Err(KeyError::TooLong { len });
        }
        if let Some(ch) = run
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
        {
            return Err(KeyError::BadChar { ch });
        }
        Ok(Keys {
            run: run.to_owned(),
            prefix: format!("{ROOT}/{run}"),
        })
    }

    /// The run name.
    pub fn run(&self) -> &str {
        &self.run
    }

    /// `fluidswarm/<run>`, the prefix of every key of this run.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    fn robot(&self, id: u32, leaf: &str) -> String {
        format!("{}/robot/{id}/{leaf}", self.prefix)
    }

    /// `…/robot/<id>/alive`: the liveliness token a robot-node holds while it runs.
    pub fn robot_alive(&self, id: u32) -> String {
        self.robot(id, "alive")
    }

    /// `…/robot/<id>/hello`: robot-node → world-sim, [`crate::Hello`].
    pub fn robot_hello(&self, id: u32) -> String {
        self.robot(id, "hello")
    }

    /// `…/robot/<id>/frame`: world-sim → robot-node, [`crate::SensorFrame`].
    pub fn robot_frame(&self, id: u32) -> String {
        self.robot(id, "frame")
    }

    /// `…/robot/<id>/out`: robot-node → world-sim, [`crate::RobotOutput`].
    pub fn robot_out(&self, id: u32) -> String {
        self.robot(id, "out")
    }

    /// `…/robot/<id>/applied`: robot-node → ccl-operator, [`crate::Applied`]: the set it
    /// runs, when that changes and once a second.
    pub fn robot_applied(&self, id: u32) -> String {
        self.robot(id, "applied")
    }

    /// `…/robot/*/applied`: every robot's applied set (the CCL's grant).
    pub fn all_applied(&self) -> String {
        format!("{}/robot/*/applied", self.prefix)
    }

    /// `…/robot/<id>/stop`: world-sim → robot-node, [`crate::Stop`]: the body was destroyed,
    /// the process must exit.
    pub fn robot_stop(&self, id: u32) -> String {
        self.robot(id, "stop")
    }

    /// `…/robot/<id>/field`: a field robot → the others, [`crate::FieldBroadcast`]
    /// (`robot-node --ros2`: robots hear each other directly).
    pub fn robot_field(&self, id: u32) -> String {
        self.robot(id, "field")
    }

    /// `…/robot/*/field`: every field robot's broadcast.
    pub fn all_field(&self) -> String {
        format!("{}/robot/*/field", self.prefix)
    }

    /// `…/robot/*/alive`: every robot's liveliness token (membership).
    pub fn all_alive(&self) -> String {
        format!("{}/robot/*/alive", self.prefix)
    }

    /// `…/robot/*/hello`: every robot's hello.
    pub fn all_hello(&self) -> String {
        format!("{}/robot/*/hello", self.prefix)
    }

    /// `…/robot/*/frame`: every robot's sensor frame (world-sim's grant).
    pub fn all_frame(&self) -> String {
        format!("{}/robot/*/frame", self.prefix)
    }

    /// `…/robot/*/stop`: every robot's stop key (world-sim's grant).
    pub fn all_stop(&self) -> String {
        format!("{}/robot/*/stop", self.prefix)
    }

    /// `…/robot/*/out`: every robot's output.
    pub fn all_out(&self) -> String {
        format!("{}/robot/*/out", self.prefix)
    }

    /// `…/ccl/params`: the CCL's [`crate::ParamSet`] (publication and queryable).
    pub fn ccl_params(&self) -> String {
        format!("{}/ccl/params", self.prefix)
    }

    /// `…/ccl/round`: queryable of the CCL, world-sim's lockstep round ([`crate::CclRound`]).
    pub fn ccl_round(&self) -> String {
        format!("{}/ccl/round", self.prefix)
    }

    /// Liveliness token of the CCL service.
    pub fn ccl_alive(&self) -> String {
        format!("{}/ccl/alive", self.prefix)
    }

    /// `…/ccl/command`: the CCL's JSON command API (queryable; see [`crate::CclCommand`]).
    pub fn ccl_command(&self) -> String {
        format!("{}/ccl/command", self.prefix)
    }

    /// `…/host/<name>/deploy`: queryable of host agent `name` ([`crate::DeployRequest`]
    /// → [`crate::DeployReply`]): start an injected robot on that host.
    pub fn host_deploy(&self, host: crate::HostName) -> String {
        format!("{}/host/{host}/deploy", self.prefix)
    }

    /// `…/host/*/deploy`: every host agent's deploy queryable (the CCL's grant).
    pub fn all_host_deploy(&self) -> String {
        format!("{}/host/*/deploy", self.prefix)
    }

    /// `…/world/end`: world-sim → everyone, [`crate::RunEnd`].
    pub fn world_end(&self) -> String {
        format!("{}/world/end", self.prefix)
    }

    /// `…/world/state`: world-sim's queryable answering a [`crate::WorldState`] (JSON):
    /// the bodies after the last tick.
    pub fn world_state(&self) -> String {
        format!("{}/world/state", self.prefix)
    }

    /// `…/region/lead`: region 0 → the other regions of a split world,
    /// [`crate::RegionLead`] at the start of every tick.
    pub fn region_lead(&self) -> String {
        format!("{}/region/lead", self.prefix)
    }

    /// `…/region/<r>/report`: region r → region 0, [`crate::RegionReport`] at the end of
    /// every tick.
    pub fn region_report(&self, region: u32) -> String {
        format!("{}/region/{region}/report", self.prefix)
    }

    /// `…/region/*/report`: every region's reports.
    pub fn all_region_report(&self) -> String {
        format!("{}/region/*/report", self.prefix)
    }

    /// `…/region/<r>/alive`: the liveliness token of region r's world-sim.
    pub fn region_alive(&self, region: u32) -> String {
        format!("{}/region/{region}/alive", self.prefix)
    }

    /// `…/region/*/alive`: every region's token.
    pub fn all_region_alive(&self) -> String {
        format!("{}/region/*/alive", self.prefix)
    }

    /// The region index in a `region/<r>/…` key of this run.
    pub fn region_of(&self, key: &str) -> Option<u32> {
        let rest = key.strip_prefix(&self.prefix)?.strip_prefix("/region/")?;
        let (r, _) = rest.split_once('/')?;
        let canonical = !r.is_empty() && (r.len() == 1 || !r.starts_with('0'));
        canonical.then(|| r.parse().ok())?
    }

    /// `…/telemetry/metrics`: world-sim → outside tools, [`crate::MetricsSample`] as JSON.
    pub fn telemetry_metrics(&self) -> String {
        format!("{}/telemetry/metrics", self.prefix)
    }

    /// `…/telemetry/poses`: world-sim → outside tools, [`crate::TelemetryPoses`]
    /// (postcard): the bodies and radio links, at most 20 times a second.
    pub fn telemetry_poses(&self) -> String {
        format!("{}/telemetry/poses", self.prefix)
    }

    /// `…/telemetry/events`: world-sim → outside tools, [`crate::TelemetryEvent`]
    /// (postcard): each scenario event and failure as the recording's `/events` has it.
    pub fn telemetry_events(&self) -> String {
        format!("{}/telemetry/events", self.prefix)
    }

    /// The robot id in a key `fluidswarm/<run>/robot/<id>/<leaf…>` of *this* run; `None`
    /// for a key of another run, another topic, or an id that is not a plain decimal u32.
    pub fn robot_id(&self, key: &str) -> Option<u32> {
        let rest = key.strip_prefix(self.prefix.as_str())?;
        let rest = rest.strip_prefix("/robot/")?;
        let (id, leaf) = rest.split_once('/')?;
        if leaf.is_empty() || id.is_empty() || id.len() > 10 {
            return None;
        }
        // u32::from_str would take "+7"; a key is only ours if we could have written it.
        if !id.bytes().all(|b| b.is_ascii_digit()) || (id.len() > 1 && id.starts_with('0')) {
            return None;
        }
        id.parse().ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_built_under_the_run() {
        let k = Keys::new("run_1-a").expect("valid");
        assert_eq!(k.robot_alive(7), "fluidswarm/run_1-a/robot/7/alive");
        assert_eq!(k.robot_hello(7), "fluidswarm/run_1-a/robot/7/hello");
        assert_eq!(k.robot_frame(7), "fluidswarm/run_1-a/robot/7/frame");
        assert_eq!(k.robot_out(7), "fluidswarm/run_1-a/robot/7/out");
        assert_eq!(k.robot_stop(7), "fluidswarm/run_1-a/robot/7/stop");
        assert_eq!(k.robot_field(7), "fluidswarm/run_1-a/robot/7/field");
        assert_eq!(k.all_field(), "fluidswarm/run_1-a/robot/*/field");
        assert_eq!(k.robot_id(&k.robot_field(7)), Some(7));
        assert_eq!(k.all_alive(), "fluidswarm/run_1-a/robot/*/alive");
        assert_eq!(k.all_hello(), "fluidswarm/run_1-a/robot/*/hello");
        assert_eq!(k.all_out(), "fluidswarm/run_1-a/robot/*/out");
        assert_eq!(k.ccl_params(), "fluidswarm/run_1-a/ccl/params");
        assert_eq!(k.world_end(), "fluidswarm/run_1-a/world/end");
        assert_eq!(k.ccl_command(), "fluidswarm/run_1-a/ccl/command");
        assert_eq!(k.ccl_round(), "fluidswarm/run_1-a/ccl/round");
        assert_eq!(k.ccl_alive(), "fluidswarm/run_1-a/ccl/alive");
        assert_eq!(k.world_state(), "fluidswarm/run_1-a/world/state");
        let b = crate::HostName::new("host-b").expect("valid");
        assert_eq!(k.host_deploy(b), "fluidswarm/run_1-a/host/host-b/deploy");
        assert_eq!(k.all_host_deploy(), "fluidswarm/run_1-a/host/*/deploy");
        assert_eq!(
            k.telemetry_metrics(),
            "fluidswarm/run_1-a/telemetry/metrics"
        );
        assert_eq!(k.telemetry_poses(), "fluidswarm/run_1-a/telemetry/poses");
        assert_eq!(k.telemetry_events(), "fluidswarm/run_1-a/telemetry/events");
        assert_eq!(k.region_lead(), "fluidswarm/run_1-a/region/lead");
        assert_eq!(k.region_report(3), "fluidswarm/run_1-a/region/3/report");
        assert_eq!(k.region_of(&k.region_report(3)), Some(3));
        assert_eq!(k.region_of(&k.region_alive(12)), Some(12));
        for bad in [
            "fluidswarm/run_1-a/region/03/report",
            "fluidswarm/other/region/3/report",
            "fluidswarm/run_1-a/region//report",
            "fluidswarm/run_1-a/region/x/report",
        ] {
            assert_eq!(k.region_of(bad), None, "{bad}");
        }
    }

    #[test]
    fn bad_run_names_are_refused() {
        assert_eq!(Keys::new(""), Err(KeyError::Empty));
        assert_eq!(
            Keys::new(&"a".repeat(65)),
            Err(KeyError::TooLong { len: 65 })
        );
        assert!(Keys::new(&"a".repeat(64)).is_ok());
        for bad in ["a/b", "a*", "**", "a b", "ä", "a$b", "a?b", "a#b"] {
            assert!(
                matches!(Keys::new(bad), Err(KeyError::BadChar { .. })),
                "{bad}"
            );
        }
    }

    #[test]
    fn robot_id_parses_own_keys_only() {
        let k = Keys::new("r").expect("valid");
        for id in [0, 1, 42, u32::MAX] {
            assert_eq!(k.robot_id(&k.robot_out(id)), Some(id));
            assert_eq!(k.robot_id(&k.robot_alive(id)), Some(id));
        }
        let other = Keys::new("r2").expect("valid");
        assert_eq!(k.robot_id(&other.robot_out(3)), None, "another run");
        assert_eq!(k.robot_id("fluidswarm/r/robot/abc/out"), None);
        assert_eq!(k.robot_id("fluidswarm/r/robot/+3/out"), None);
        assert_eq!(k.robot_id("fluidswarm/r/robot/03/out"), None);
        assert_eq!(k.robot_id("fluidswarm/r/robot/4294967296/out"), None);
        assert_eq!(k.robot_id("fluidswarm/r/robot/*/out"), None);
        assert_eq!(k.robot_id("fluidswarm/r/robot/3"), None);
        assert_eq!(k.robot_id("fluidswarm/r/robot/3/"), None);
        assert_eq!(k.robot_id("fluidswarm/r/robot//out"), None);
        assert_eq!(k.robot_id("fluidswarm/r/ccl/params"), None);
        assert_eq!(k.robot_id(""), None);
    }
}
