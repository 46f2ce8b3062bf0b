//! Who a run's processes are on the bus: per-run credentials and access control
//! (`fluidswarm-access`), or an explicit `--no-access`; and `swarm-launch access`, which
//! writes the same files for runs started by hand or spread over hosts.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};
use fluidswarm_access::{parse_ids, AccessDir, Plan};
use fluidswarm_protocol::{HostName, Role};
use fluidswarm_scenario::Scenario;

/// The access flags of `swarm-launch run`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct AccessArgs {
    /// Use this access directory (from `swarm-launch access init`) instead of creating
    /// DIR/access/ for the run; the run name defaults to the directory's.
    #[arg(long, value_name = "DIR", conflicts_with = "no_access")]
    pub access: Option<PathBuf>,
    /// Run without authentication or access control: any client that reaches the
    /// endpoint can steer the swarm.
    #[arg(long)]
    pub no_access: bool,
    /// A zenoh configuration (json5) every process starts from (e.g. TLS settings); the
    /// generated credentials are written on top of it.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

/// Every robot id a run of `scenario` can have: its robots and the deployment budget
/// (injection can be switched on by command, so the budget counts in every mode).
pub fn run_ids(scenario: &Scenario) -> Vec<u32> {
    let n = scenario
        .robots
        .count
        .saturating_add(scenario.ccl.deployment.budget);
    (0..n).collect()
}

/// What each process of a run is given to join the bus.
#[derive(Debug, Clone)]
pub enum RunAccess {
    /// `--no-access`: the base configuration, if any, for everyone.
    Off {
        base: Option<PathBuf>,
    },
    On(AccessDir),
}

impl RunAccess {
    /// The run name an `--access` directory was made for.
    pub fn run_name_of(args: &AccessArgs) -> anyhow::Result<Option<String>> {
        match &args.access {
            Some(d) => Ok(Some(AccessDir::open(d)?.manifest().run.clone())),
            None => Ok(None),
        }
    }

    /// Open `--access`, or create `dir/access/` for this run (its hub on `endpoint`).
    /// Either way the run's `dir/access/console.json5` exists afterwards, for outside
    /// tools. `check`: the endpoint an `--access` directory must have been made for
    /// (None behind a router, where each host reaches it by its own address).
    pub fn prepare(
        args: &AccessArgs,
        run: &str,
        endpoint: &str,
        check: Option<&str>,
        scenario: &Scenario,
        dir: &Path,
    ) -> anyhow::Result<RunAccess> {
        if args.no_access {
            return Ok(RunAccess::Off {
                base: args.zenoh_config.clone(),
            });
        }
        let ids = run_ids(scenario);
        let own = dir.join("access");
        let access = match &args.access {
            Some(d) => {
                if args.zenoh_config.is_some() {
                    bail!("--zenoh-config is baked into an access directory when it is made (swarm-launch access init --zenoh-config); it cannot be added with --access");
                }
                let a = AccessDir::open(d)?;
                a.require(run, ids)?;
                let endpoint_of = &a.manifest().endpoint;
                if let Some(endpoint) = check.filter(|e| e != endpoint_of) {
                    bail!(
                        "{} was made for the endpoint {endpoint_of}, the run listens on {endpoint} (pass --listen {endpoint_of})",
                        d.display()
                    );
                }
                if std::fs::canonicalize(d).ok() != std::fs::canonicalize(&own).ok() {
                    copy_console(&a, &own)?;
                }
                a
            }
            None => AccessDir::create(
                &own,
                &Plan {
                    run: run.to_owned(),
                    endpoint: endpoint.to_owned(),
                    robots: ids,
                    hosts: Vec::new(),
                    base: args.zenoh_config.clone(),
                    ros2: Default::default(),
                },
            )?,
        };
        Ok(RunAccess::On(access))
    }

    fn base(base: &Option<PathBuf>) -> Vec<String> {
        base.iter()
            .flat_map(|p| ["--zenoh-config".to_string(), p.display().to_string()])
            .collect()
    }

    /// world-sim's extra arguments: it is the hub.
    pub fn world(&self) -> anyhow::Result<Vec<String>> {
        match self {
            RunAccess::Off { base } => Ok(Self::base(base)),
            RunAccess::On(a) => Ok(vec![
                "--zenoh-config".into(),
                a.hub()?.display().to_string(),
            ]),
        }
    }

    /// world-sim's as a client of a router (the router checks every user).
    pub fn world_behind_router(&self) -> anyhow::Result<Vec<String>> {
        match self {
            RunAccess::Off { base } => {
                let mut v = Self::base(base);
                v.extend(["--mode".to_string(), "client".into()]);
                Ok(v)
            }
            RunAccess::On(a) => Ok(vec![
                "--zenoh-config".into(),
                a.config(Role::World)?.display().to_string(),
            ]),
        }
    }

    /// ccl-operator's: its own credentials, and where the robots' are for injection.
    pub fn ccl(&self) -> anyhow::Result<Vec<String>> {
        match self {
            RunAccess::Off { base } => Ok(Self::base(base)),
            RunAccess::On(a) => Ok(vec![
                "--zenoh-config".into(),
                a.config(Role::Ccl)?.display().to_string(),
                "--robot-configs".into(),
                a.robots_dir().display().to_string(),
                "--seal-key".into(),
                a.seal_key()?.display().to_string(),
            ]),
        }
    }

    /// An outside tool's (`swarm-launch view`): the access directory, whose credentials
    /// for `role` it picks itself.
    pub fn tool(&self, role: Role) -> anyhow::Result<Vec<String>> {
        match self {
            RunAccess::Off { base } => Ok(Self::base(base)),
            RunAccess::On(a) => {
                a.config(role)?;
                Ok(vec!["--access".into(), a.root().display().to_string()])
            }
        }
    }

    /// robot-node `id`'s: its own credentials.
    pub fn robot(&self, id: u32) -> anyhow::Result<Vec<String>> {
        match self {
            RunAccess::Off { base } => Ok(Self::base(base)),
            RunAccess::On(a) => Ok(vec![
                "--zenoh-config".into(),
                a.config(Role::Robot(id))?.display().to_string(),
            ]),
        }
    }
}

/// Put the console's configuration of a shared access directory into the run directory,
/// where tools look for it.
fn copy_console(a: &AccessDir, own: &Path) -> anyhow::Result<()> {
    let src = a.config(Role::Console)?;
    let text =
        std::fs::read_to_string(&src).with_context(|| format!("reading {}", src.display()))?;
    fluidswarm_access::write_private_copy(own, "console.json5", &text)
}

/// `swarm-launch access …`.
#[derive(Debug, clap::Subcommand)]
pub enum AccessCommand {
    /// Write an access directory for a scenario's run: credentials for every role and
    /// robot id (robots.count plus the deployment budget), the hub's and a router's
    /// access control.
    Init {
        scenario: PathBuf,
        /// Where to write it (must not hold one already).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Run name (default: the scenario's name).
        #[arg(long)]
        run: Option<String>,
        /// The hub's endpoint: world-sim or a router listens there, everyone connects.
        #[arg(long, value_name = "ENDPOINT", default_value = crate::DEFAULT_LISTEN)]
        listen: String,
        /// Override a scenario value, `KEY=VALUE` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// A zenoh configuration (json5) every generated file starts from (e.g. TLS).
        #[arg(long = "zenoh-config", value_name = "FILE")]
        zenoh_config: Option<PathBuf>,
        /// Robot hosts whose agents start injected robots (`swarm-launch robots --name`):
        /// credentials for each agent.
        #[arg(long, value_delimiter = ',', value_name = "NAME,...")]
        hosts: Vec<String>,
        /// Field robots (`robot-node --ros2`): robot i drives the ROS 2 base in this
        /// namespace, `{id}` replaced by i (e.g. /tb3_{id}); its role is granted that
        /// base's cmd_vel, odom, pose, scan and liveliness tokens, nobody else's.
        #[arg(long = "ros2-namespace", value_name = "NS")]
        ros2_namespace: Option<String>,
        /// The bases' ROS_DOMAIN_ID.
        #[arg(
            long = "ros2-domain",
            value_name = "ID",
            default_value_t = 0,
            requires = "ros2_namespace"
        )]
        ros2_domain: u32,
    },
    /// Write the credentials of some robots only, for the host that runs them.
    Bundle {
        /// The access directory.
        dir: PathBuf,
        /// Robot ids, e.g. `0-9,12`.
        #[arg(long, value_name = "IDS")]
        ids: String,
        /// Where to write the bundle.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// The hub's or router's endpoint as that host reaches it.
        #[arg(long, value_name = "ENDPOINT")]
        connect: Option<String>,
        /// Also the credentials of this host's agent (made with `access init --hosts`).
        #[arg(long, value_name = "NAME")]
        host: Option<String>,
    },
}

/// Each robot's ROS 2 base by the namespace template (`access init --ros2-namespace`);
/// none without one.
fn ros2_bindings(
    template: Option<&str>,
    domain: u32,
    ids: &[u32],
) -> anyhow::Result<std::collections::BTreeMap<u32, fluidswarm_protocol::Ros2Binding>> {
    let Some(t) = template else {
        return Ok(Default::default());
    };
    ids.iter()
        .map(|&id| {
            let namespace = fluidswarm_ros2::namespace_for(t, id)
                .map_err(|e| anyhow!("--ros2-namespace: {e}"))?;
            Ok((id, fluidswarm_protocol::Ros2Binding { domain, namespace }))
        })
        .collect()
}

/// Carry out `swarm-launch access …`; returns what to print.
pub fn command(cmd: AccessCommand) -> anyhow::Result<String> {
    match cmd {
        AccessCommand::Init {
            scenario,
            out,
            run,
            listen,
            set,
            zenoh_config,
            hosts,
            ros2_namespace,
            ros2_domain,
        } => {
            let hosts = hosts
                .iter()
                .map(|h| HostName::new(h).map_err(|e| anyhow!("--hosts: {e}")))
                .collect::<anyhow::Result<Vec<_>>>()?;
            let s = crate::check(&scenario, &set)?;
            let run = run.unwrap_or_else(|| crate::run_name_for(Path::new(&s.name)));
            let ids = run_ids(&s);
            let n = ids.len();
            let ros2 = ros2_bindings(ros2_namespace.as_deref(), ros2_domain, &ids)?;
            let field = match ros2_namespace {
                Some(t) => format!("; field robots on ROS 2 domain {ros2_domain}, namespaces {t}"),
                None => String::new(),
            };
            AccessDir::create(
                &out,
                &Plan {
                    run: run.clone(),
                    endpoint: listen.clone(),
                    robots: ids,
                    hosts,
                    base: zenoh_config,
                    ros2,
                },
            )?;
            Ok(format!(
                "{}: run `{run}`, hub {listen}, robots 0-{} ({n} ids), roles world, ccl, console, viewer{field}",
                out.display(),
                n.saturating_sub(1)
            ))
        }
        AccessCommand::Bundle {
            dir,
            ids,
            out,
            connect,
            host,
        } => {
            let ids = parse_ids(&ids)?;
            let host = host
                .map(|h| HostName::new(&h).map_err(|e| anyhow!("--host: {e}")))
                .transpose()?;
            let b = AccessDir::open(&dir)?.bundle(&ids, host, connect.as_deref(), &out)?;
            Ok(format!(
                "{}: {} robot credential file(s) for run `{}`, connecting to {}",
                out.display(),
                b.manifest().robots.len(),
                b.manifest().run,
                b.manifest().endpoint
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_namespace_template_binds_every_robot_to_its_own_base() {
        let b = ros2_bindings(Some("/tb3_{id}"), 7, &[0, 3]).expect("valid");
        assert_eq!(b.len(), 2);
        assert_eq!(b[&3].namespace, "/tb3_3");
        assert_eq!(b[&3].domain, 7);
        assert!(ros2_bindings(None, 0, &[0, 1]).expect("none").is_empty());
        let e = ros2_bindings(Some("/tb3"), 0, &[0]).expect_err("no {id}");
        assert!(e.to_string().contains("{id}"), "{e}");
        assert!(ros2_bindings(Some("/tb 3_{id}"), 0, &[0]).is_err());
    }

    #[test]
    fn access_init_with_ros2_grants_each_field_robot_its_base_in_the_hub_acl() {
        let dir = std::env::temp_dir().join(format!("fs-access-ros2-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let scenario =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/scenarios/field.toml");
        let init = |out: &Path, ns: Option<&str>| {
            command(AccessCommand::Init {
                scenario: scenario.clone(),
                out: out.to_path_buf(),
                run: Some("fieldrun".into()),
                listen: "tcp/127.0.0.1:7447".into(),
                set: Vec::new(),
                zenoh_config: None,
                hosts: Vec::new(),
                ros2_namespace: ns.map(str::to_owned),
                ros2_domain: 0,
            })
        };
        let said = init(&dir.join("field"), Some("/tb3_{id}")).expect("init");
        assert!(said.contains("namespaces /tb3_{id}"), "{said}");
        let hub = std::fs::read_to_string(
            AccessDir::open(&dir.join("field"))
                .and_then(|a| a.hub())
                .expect("hub config"),
        )
        .expect("read hub");
        assert!(
            hub.contains("0/tb3_1/cmd_vel/**"),
            "robot 1's base is granted"
        );
        assert!(
            hub.contains("%tb3_0/**"),
            "robot 0's namespace tokens are granted"
        );
        // Control: the same init without the flag grants no ROS 2 key.
        init(&dir.join("plain"), None).expect("init");
        let plain = std::fs::read_to_string(
            AccessDir::open(&dir.join("plain"))
                .and_then(|a| a.hub())
                .expect("hub config"),
        )
        .expect("read hub");
        assert!(
            !plain.contains("cmd_vel"),
            "no ROS 2 grants without --ros2-namespace"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
