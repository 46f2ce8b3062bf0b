//! Who may do what on the bus: the one table of roles and key expressions.
//!
//! Every key of a run ([`Keys`]) is granted here to the roles that use it, and nowhere
//! else. `fluidswarm-access` turns the table into zenoh's access-control configuration
//! (deny by default), so a key added to the protocol without a line here is refused to
//! everybody, and the intruder test exercises the table as a whole.

use std::fmt;

use crate::{HostName, Keys};

/// Handshakes a hub has in progress at most (zenoh's `transport/unicast/accept_pending`,
/// default 100). A connection that never sends a byte holds a slot until
/// [`HANDSHAKE_TIMEOUT_MS`]; with every slot held zenoh closes each new connection at
/// once, valid ones too. So the slots are many (a socket and a small task each) and the
/// wait short: an idle flood has to keep more than this many connections open at once to
/// turn a valid client away. docs/reliability.md, threat model.
pub const HANDSHAKE_SLOTS: usize = 4096;
/// How long a handshake may take on the hub [ms] (zenoh's
/// `transport/unicast/accept_timeout`, default 10 000): twice what a member waits for one
/// (`transport/unicast/open_timeout`, 10 000). A hub that gives up first can give up
/// after its OpenAck went out: zenoh then cancels the rest of its side before the link's
/// receive task starts, and the member keeps a link the hub never reads
/// (`robot_node::reach`). With the hub's limit the longer, a handshake the member took
/// within its own limit has at least as long again on the hub. A robot's handshake takes
/// milliseconds on loopback and tens with TLS across a LAN; under a 2000-robot start
/// some took over 5 s, the limit before.
pub const HANDSHAKE_TIMEOUT_MS: u64 = 20_000;

/// `accept_pending` for a hub of `sessions` clients: four handshakes per client (a
/// launcher starts every robot at once; TLS, a restart and a retry each add one), and
/// never fewer than [`HANDSHAKE_SLOTS`].
pub fn handshake_slots(sessions: usize) -> usize {
    sessions.saturating_mul(4).max(HANDSHAKE_SLOTS)
}

/// The roles of a run. Each process of a run joins the bus as exactly one of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Role {
    /// world-sim: bodies, sensing, the radio, the clock.
    World,
    /// ccl-operator's service: parameter sets, commands, the lockstep round.
    Ccl,
    /// One robot-node; every robot is its own subject.
    Robot(u32),
    /// A host's agent (`swarm-launch robots --name`): starts the robots the CCL injects
    /// on its host.
    Host(HostName),
    /// An operator's tool: commands through the CCL, telemetry.
    Console,
    /// A read-only tool: telemetry only.
    Viewer,
}

impl Role {
    /// The zenoh user name of this role (`world`, `ccl`, `robot-7`, `host-<name>`,
    /// `console`, `viewer`).
    pub fn user(self) -> String {
        match self {
            Role::World => "world".to_owned(),
            Role::Ccl => "ccl".to_owned(),
            Role::Robot(id) => format!("robot-{id}"),
            Role::Host(name) => format!("host-{name}"),
            Role::Console => "console".to_owned(),
            Role::Viewer => "viewer".to_owned(),
        }
    }

    /// The role of a user name written by [`Role::user`].
    pub fn from_user(user: &str) -> Option<Role> {
        match user {
            "world" => Some(Role::World),
            "ccl" => Some(Role::Ccl),
            "console" => Some(Role::Console),
            "viewer" => Some(Role::Viewer),
            _ if user.starts_with("host-") => {
                HostName::new(&user["host-".len()..]).ok().map(Role::Host)
            }
            _ => {
                let id = user.strip_prefix("robot-")?;
                // Only the canonical spelling, so one robot has one user name.
                let canonical = id.bytes().all(|b| b.is_ascii_digit())
                    && !id.is_empty()
                    && (id.len() == 1 || !id.starts_with('0'));
                canonical.then(|| id.parse().ok().map(Role::Robot))?
            }
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.user())
    }
}

/// A field robot's place on the ROS 2 side (`robot-node --ros2`): the ROS_DOMAIN_ID
/// and namespace of the base it drives. Its ROS 2 keys lie outside the run's prefix, so
/// they are granted apart ([`Keys::ros2_grants`]).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Ros2Binding {
    pub domain: u32,
    /// e.g. `/tb3_0`; "/" or "" for none (then every robot without one shares its keys).
    pub namespace: String,
}

/// One thing a role may do with a key expression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Grant {
    /// Put samples on the key.
    Publish,
    /// Declare a subscriber and receive samples.
    Subscribe,
    /// Send queries and receive their replies.
    Query,
    /// Declare a queryable: receive queries and reply.
    Serve,
    /// Hold a liveliness token.
    Token,
    /// Watch liveliness tokens (subscriber and query).
    Watch,
    /// Declare a liveliness subscriber or query on the key, which may be wider than what
    /// a [`Grant::Watch`] lets through: only the tokens a Watch grant names are delivered.
    /// rmw_zenoh's graph watches a whole domain (`@ros2_lv/<domain>/**`).
    Browse,
}

impl Keys {
    /// What `role` may do on this run, as (grant, key expression) pairs. Anything not
    /// listed is refused.
    pub fn grants(&self, role: Role) -> Vec<(Grant, String)> {
        use Grant::*;
        let telemetry = format!("{}/telemetry/**", self.prefix());
        match role {
            Role::World => vec![
                (Publish, self.all_frame()),
                (Publish, self.all_stop()),
                (Publish, self.world_end()),
                (Publish, telemetry),
                (Subscribe, self.all_out()),
                (Subscribe, self.all_hello()),
                // Each robot's set in force, for the recording (`/robots/applied`).
                (Subscribe, self.all_applied()),
                (Watch, self.all_alive()),
                (Watch, self.ccl_alive()),
                (Query, self.ccl_round()),
                // In real time the set in force, which the world holds the bodies to.
                (Subscribe, self.ccl_params()),
                (Serve, self.world_state()),
                // A world split into regions: its world-sims talk among themselves.
                (Publish, self.region_lead()),
                (Subscribe, self.region_lead()),
                (Publish, self.all_region_report()),
                (Subscribe, self.all_region_report()),
                (Token, self.all_region_alive()),
                (Watch, self.all_region_alive()),
            ],
            Role::Ccl => vec![
                (Publish, self.ccl_params()),
                (Serve, self.ccl_params()),
                (Serve, self.ccl_command()),
                (Serve, self.ccl_round()),
                (Token, self.ccl_alive()),
                (Subscribe, self.all_applied()),
                (Subscribe, self.world_end()),
                (Subscribe, self.telemetry_metrics()),
                (Watch, self.all_alive()),
                (Query, self.world_state()),
                (Query, self.all_host_deploy()),
            ],
            Role::Robot(id) => vec![
                (Publish, self.robot_out(id)),
                (Publish, self.robot_applied(id)),
                (Publish, self.robot_hello(id)),
                (Token, self.robot_alive(id)),
                // Whether another node already runs this id.
                (Watch, self.robot_alive(id)),
                (Subscribe, self.robot_frame(id)),
                (Subscribe, self.robot_stop(id)),
                (Subscribe, self.world_end()),
                (Subscribe, self.ccl_params()),
                (Query, self.ccl_params()),
                // Field mode: its own broadcast out, every field robot's in (the radio
                // is real, so the receiver picks its neighbours).
                (Publish, self.robot_field(id)),
                (Subscribe, self.all_field()),
            ],
            // Nothing but its own queryable and the end of the run; the robots it starts
            // join with their own credentials.
            Role::Host(name) => vec![
                (Serve, self.host_deploy(name)),
                (Subscribe, self.world_end()),
            ],
            Role::Console => vec![(Query, self.ccl_command()), (Subscribe, telemetry)],
            Role::Viewer => vec![(Subscribe, telemetry)],
        }
    }
}

impl Keys {
    /// What a field robot driving the ROS 2 base at `b` may do on rmw_zenoh's keys: put
    /// on its `cmd_vel`, read its `odom`, `pose` and `scan` (any type: the key's type
    /// chunks follow the topic), and hold liveliness tokens of nodes in its namespace.
    pub fn ros2_grants(&self, b: &Ros2Binding) -> Vec<(Grant, String)> {
        use Grant::*;
        let ns = b.namespace.trim_matches('/');
        let (topics, mangled) = if ns.is_empty() {
            (b.domain.to_string(), "%".to_owned())
        } else {
            (
                format!("{}/{ns}", b.domain),
                format!("%{}", ns.replace('/', "%")),
            )
        };
        vec![
            (Publish, format!("{topics}/cmd_vel/**")),
            (Subscribe, format!("{topics}/odom/**")),
            (Subscribe, format!("{topics}/pose/**")),
            (Subscribe, format!("{topics}/scan/**")),
            // @ros2_lv/<domain>/<zid>/<nid>/<id>/<kind>/<enclave>/<namespace>/…: the
            // session id is not known before the session opens.
            (
                Token,
                format!("@ros2_lv/{}/*/*/*/*/*/{mangled}/**", b.domain),
            ),
            // The graph of its own namespace (the base's nodes, or world-sim's for the
            // body), so that ROS tools on these credentials list what they drive:
            // rmw_zenoh asks for the domain's, the hub delivers the namespace's.
            (
                Watch,
                format!("@ros2_lv/{}/*/*/*/*/*/{mangled}/**", b.domain),
            ),
            (Browse, format!("@ros2_lv/{}/**", b.domain)),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn has(keys: &Keys, role: Role, grant: Grant, key: &str) -> bool {
        keys.grants(role)
            .iter()
            .any(|(g, k)| *g == grant && k == key)
    }

    #[test]
    fn user_names_round_trip_and_only_canonical_ids_parse() {
        for role in [
            Role::World,
            Role::Ccl,
            Role::Robot(0),
            Role::Robot(42),
            Role::Robot(u32::MAX),
            Role::Host(HostName::new("b").expect("valid")),
            Role::Host(HostName::new("rack-2").expect("valid")),
            Role::Console,
            Role::Viewer,
        ] {
            assert_eq!(Role::from_user(&role.user()), Some(role), "{role}");
        }
        for bad in [
            "robot-",
            "robot-07",
            "robot-+1",
            "robot-x",
            "robot-4294967296",
            "root",
            "host-",
            "host-B",
            "host-a/b",
        ] {
            assert_eq!(Role::from_user(bad), None, "{bad}");
        }
    }

    #[test]
    fn a_robot_publishes_only_its_own_keys_and_reads_only_what_it_needs() {
        let k = Keys::new("r").expect("valid");
        let r = Role::Robot(3);
        assert!(has(&k, r, Grant::Publish, &k.robot_out(3)));
        assert!(has(&k, r, Grant::Publish, &k.robot_hello(3)));
        assert!(has(&k, r, Grant::Token, &k.robot_alive(3)));
        assert!(has(&k, r, Grant::Subscribe, &k.robot_frame(3)));
        assert!(!has(&k, r, Grant::Publish, &k.robot_out(4)));
        assert!(!has(&k, r, Grant::Subscribe, &k.robot_frame(4)));
        for (g, key) in k.grants(r) {
            // The one wildcard: every field robot's broadcast, read only.
            let field_in = g == Grant::Subscribe && key == k.all_field();
            assert!(
                !key.contains('*') || field_in,
                "a robot's grants name no other wildcard: {g:?} {key}"
            );
            let own = k.robot_id(&key).is_none_or(|id| id == 3) || field_in;
            assert!(own, "{g:?} {key}");
            if g == Grant::Publish || g == Grant::Token {
                assert_eq!(k.robot_id(&key), Some(3), "{g:?} {key}");
            }
        }
        // Nothing that steers others: no parameter sets, no frames, no end of the run.
        for key in [k.ccl_params(), k.world_end(), k.ccl_command()] {
            assert!(!has(&k, r, Grant::Publish, &key) && !has(&k, r, Grant::Serve, &key));
        }
    }

    #[test]
    fn a_host_agent_serves_only_its_own_deploy_key_and_only_the_ccl_asks_it() {
        let k = Keys::new("r").expect("valid");
        let b = HostName::new("b").expect("valid");
        let c = HostName::new("c").expect("valid");
        assert_eq!(
            k.grants(Role::Host(b)),
            vec![
                (Grant::Serve, k.host_deploy(b)),
                (Grant::Subscribe, k.world_end())
            ]
        );
        assert!(!has(&k, Role::Host(b), Grant::Serve, &k.host_deploy(c)));
        assert!(has(&k, Role::Ccl, Grant::Query, &k.all_host_deploy()));
        for role in [Role::World, Role::Robot(1), Role::Console, Role::Viewer] {
            assert!(
                k.grants(role)
                    .iter()
                    .all(|(_, key)| !key.contains("/host/")),
                "{role}"
            );
        }
    }

    #[test]
    fn tools_read_telemetry_and_only_the_console_commands() {
        let k = Keys::new("r").expect("valid");
        assert!(has(&k, Role::Console, Grant::Query, &k.ccl_command()));
        assert!(!has(&k, Role::Viewer, Grant::Query, &k.ccl_command()));
        for role in [Role::Console, Role::Viewer] {
            assert!(k.grants(role).iter().all(|(g, key)| *g == Grant::Subscribe
                && key.ends_with("/telemetry/**")
                || *g == Grant::Query && *key == k.ccl_command()));
        }
    }

    #[test]
    fn the_world_publishes_poses_and_events_and_the_tools_may_read_them() {
        let k = Keys::new("r").expect("valid");
        for topic in [k.telemetry_poses(), k.telemetry_events()] {
            // `telemetry/**` covers it: a key one level below the prefix.
            let covered = |role: Role, grant: Grant| {
                k.grants(role).iter().any(|(g, key)| {
                    *g == grant && key.strip_suffix("**").is_some_and(|p| topic.starts_with(p))
                })
            };
            assert!(covered(Role::World, Grant::Publish), "{topic}");
            assert!(covered(Role::Viewer, Grant::Subscribe), "{topic}");
            assert!(covered(Role::Console, Grant::Subscribe), "{topic}");
            for role in [Role::Ccl, Role::Robot(1), Role::Viewer, Role::Console] {
                assert!(!covered(role, Grant::Publish), "{role} {topic}");
            }
        }
    }

    #[test]
    fn the_world_and_the_ccl_hear_every_robots_applied_set_and_only_the_robot_says_it() {
        let k = Keys::new("r").expect("valid");
        assert!(has(&k, Role::World, Grant::Subscribe, &k.all_applied()));
        assert!(has(&k, Role::Ccl, Grant::Subscribe, &k.all_applied()));
        assert!(has(&k, Role::Robot(3), Grant::Publish, &k.robot_applied(3)));
        for role in [Role::World, Role::Ccl, Role::Console, Role::Viewer] {
            let says = k.grants(role).iter().any(|(g, key)| {
                *g == Grant::Publish && (key.ends_with("/applied") || *key == k.all_applied())
            });
            assert!(!says, "{role} may not speak for a robot");
        }
        // The tools see telemetry only, not the robots' keys.
        for role in [Role::Console, Role::Viewer] {
            assert!(!has(&k, role, Grant::Subscribe, &k.all_applied()), "{role}");
        }
    }

    #[test]
    fn every_grant_lies_under_the_run() {
        let k = Keys::new("r").expect("valid");
        for role in [
            Role::World,
            Role::Ccl,
            Role::Robot(1),
            Role::Host(HostName::new("b").expect("valid")),
            Role::Console,
            Role::Viewer,
        ] {
            for (_, key) in k.grants(role) {
                assert!(key.starts_with("fluidswarm/r/"), "{role}: {key}");
            }
        }
    }

    #[test]
    fn a_field_robot_speaks_for_its_own_ros2_namespace_only() {
        let k = Keys::new("r").expect("valid");
        let b = Ros2Binding {
            domain: 7,
            namespace: "/tb3_0".into(),
        };
        let g = k.ros2_grants(&b);
        assert!(g.contains(&(Grant::Publish, "7/tb3_0/cmd_vel/**".into())));
        assert!(g.contains(&(Grant::Subscribe, "7/tb3_0/odom/**".into())));
        assert!(g.contains(&(Grant::Subscribe, "7/tb3_0/scan/**".into())));
        assert!(g.contains(&(Grant::Token, "@ros2_lv/7/*/*/*/*/*/%tb3_0/**".into())));
        assert!(g.contains(&(Grant::Watch, "@ros2_lv/7/*/*/*/*/*/%tb3_0/**".into())));
        assert!(g.contains(&(Grant::Browse, "@ros2_lv/7/**".into())));
        // Nothing it may put on, announce or watch of another robot's base.
        let other = k.ros2_grants(&Ros2Binding {
            domain: 7,
            namespace: "tb3_1/".into(),
        });
        for (grant, key) in &g {
            if matches!(grant, Grant::Publish | Grant::Token | Grant::Watch) {
                assert!(!other.iter().any(|(_, o)| o == key), "{key}");
            }
        }
        assert!(other.contains(&(Grant::Publish, "7/tb3_1/cmd_vel/**".into())));
        // No namespace: the domain's root topics and "%" tokens.
        let root = k.ros2_grants(&Ros2Binding {
            domain: 0,
            namespace: "/".into(),
        });
        assert!(root.contains(&(Grant::Publish, "0/cmd_vel/**".into())));
        assert!(root.contains(&(Grant::Token, "@ros2_lv/0/*/*/*/*/*/%/**".into())));
        // The field broadcasts: its own out, everyone's in, nothing of the world's.
        let r = Role::Robot(3);
        assert!(has(&k, r, Grant::Publish, &k.robot_field(3)));
        assert!(!has(&k, r, Grant::Publish, &k.robot_field(4)));
        assert!(has(&k, r, Grant::Subscribe, &k.all_field()));
        assert!(!has(&k, r, Grant::Subscribe, &k.all_frame()));
    }
}
