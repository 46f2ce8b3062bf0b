//! A robot host's agent (`swarm-launch robots --name NAME`): serves `host/<name>/deploy`,
//! where the CCL asks it to start a robot it injects (adaptive deployment across hosts).
//!
//! The rule ([`decide`], pure): a request is carried out only for an id below the run's
//! bound (`robots.count` + deployment budget + 64, as everywhere), that this host holds
//! the credentials of (its bundle's `robots/robot-<id>.json5`), and that does not run on
//! this host already; anything else is answered with the reason. The agent's own role
//! may do nothing but serve its key and hear the run's end; every robot it starts joins
//! with that robot's own credentials.

use std::collections::BTreeSet;

use fluidswarm_protocol::DeployRequest;

/// Whether the agent starts the robot of `req`: `Ok`, or the reason it does not.
/// `held`: the ids this host has credentials for (None: a run without access control).
pub fn decide(
    req: &DeployRequest,
    bound: u32,
    held: Option<&[u32]>,
    running: &BTreeSet<u32>,
) -> Result<(), String> {
    let id = req.id;
    if id >= bound {
        return Err(format!(
            "robot {id} is beyond this run's ids (below {bound})"
        ));
    }
    if held.is_some_and(|ids| ids.binary_search(&id).is_err()) {
        return Err(format!("this host holds no credentials for robot {id}"));
    }
    if running.contains(&id) {
        return Err(format!("robot {id} already runs on this host"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use fluidswarm_protocol::PROTOCOL_VERSION;

    fn req(id: u32) -> DeployRequest {
        DeployRequest {
            version: PROTOCOL_VERSION,
            id,
            spawn: [1.0, 1.0],
        }
    }

    #[test]
    fn only_held_ids_within_the_bound_that_do_not_run_yet_are_started() {
        let held = [10, 11, 12];
        let running: BTreeSet<u32> = [11].into();
        assert_eq!(decide(&req(10), 100, Some(&held), &running), Ok(()));
        let why = |id, bound| decide(&req(id), bound, Some(&held), &running).unwrap_err();
        assert!(why(11, 100).contains("already runs"), "{}", why(11, 100));
        assert!(why(13, 100).contains("no credentials for robot 13"));
        assert!(why(12, 12).contains("beyond this run's ids (below 12)"));
        assert_eq!(
            decide(&req(50), 100, None, &running),
            Ok(()),
            "no access control"
        );
        assert!(decide(&req(100), 100, None, &running).is_err());
    }
}
