//! A run's access directory: one user and password per role, the hub's dictionary and
//! access control, and a complete zenoh configuration (json5) per role.
//!
//! ```text
//! access/
//!   manifest.json      run, endpoint, robot ids (no secrets)
//!   passwords.txt      user:password per line, the hub's dictionary
//!   hub.json5          world-sim as the hub: listens, dictionary, access control
//!   router.json5       a zenoh router in the middle (zenohd -c): the same, no user
//!   world.json5        world-sim behind a router: connects with the world's user
//!   ccl.json5  console.json5  viewer.json5
//!   ccl.seal           the CCL's key for sealing parameter stamps (only the CCL reads it)
//!   robots/robot-<id>.json5
//!   hosts/host-<name>.json5   a robot host's agent (adaptive deployment across hosts)
//! ```
//!
//! Everything is 0600 in a 0700 directory and created once; secrets never go on a
//! command line, processes get the path of their file.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context};
use fluidswarm_protocol::{
    handshake_slots, HostName, Keys, Role, Ros2Binding, HANDSHAKE_TIMEOUT_MS,
};
use rand::RngCore;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use crate::files::{check_private, private_dir, write_secret};

/// What an access directory is made for.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Run name (the ACL's keys live under `fluidswarm/<run>/`).
    pub run: String,
    /// The hub's endpoint: world-sim (or a router) listens on it, everyone connects to it.
    pub endpoint: String,
    /// Every robot id the run can have: the scenario's robots and the deployment budget.
    pub robots: Vec<u32>,
    /// The robot hosts whose agents start injected robots (`swarm-launch robots --name`).
    pub hosts: Vec<HostName>,
    /// A zenoh configuration (json5) every generated file starts from, e.g. TLS settings.
    pub base: Option<PathBuf>,
    /// Field robots (`robot-node --ros2`): the ROS 2 base each drives, whose keys its
    /// role is granted too (docs/field.md).
    pub ros2: BTreeMap<u32, Ros2Binding>,
}

/// The non-secret part of a directory.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Manifest {
    pub run: String,
    pub endpoint: String,
    pub robots: Vec<u32>,
    /// Host agents with credentials here (absent in directories made before they existed).
    #[serde(default)]
    pub hosts: Vec<String>,
}

/// An access directory on disk.
#[derive(Debug, Clone)]
pub struct AccessDir {
    root: PathBuf,
    manifest: Manifest,
}

const MANIFEST: &str = "manifest.json";
/// Sessions the hub accepts beyond one per role: consoles, viewers, a restarted process
/// whose old session has not timed out yet.
const SPARE_SESSIONS: usize = 64;
/// zenoh's own default for `transport/unicast/max_sessions`; a small run keeps it.
const ZENOH_MAX_SESSIONS: usize = 1000;
const PASSWORDS: &str = "passwords.txt";
/// The CCL's key for sealing parameter stamps (ccl-operator's `seal` module).
const SEAL: &str = "ccl.seal";

/// 128 random bits from the OS-seeded generator, as hex.
fn password() -> String {
    let mut bytes = [0u8; 16];
    rand::rng().fill_bytes(&mut bytes);
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// `over` written onto `base`: objects merge key by key, anything else replaces.
fn merge(base: &mut Value, over: Value) {
    match (base, over) {
        (Value::Object(b), Value::Object(o)) => {
            for (k, v) in o {
                merge(b.entry(k).or_insert(Value::Null), v);
            }
        }
        (b, o) => *b = o,
    }
}

fn no_scouting() -> Value {
    json!({ "multicast": { "enabled": false }, "gossip": { "enabled": false } })
}

/// A client of the hub at `endpoint` holding `user`'s credentials.
fn client(endpoint: &str, user: &str, password: &str) -> Value {
    json!({
        "mode": "client",
        "connect": { "endpoints": [endpoint] },
        "listen": { "endpoints": [] },
        "scouting": no_scouting(),
        "transport": { "auth": { "usrpwd": { "user": user, "password": password } } },
    })
}

fn to_json5(v: &Value) -> anyhow::Result<String> {
    // JSON is json5; pretty so an operator can read what the file grants.
    serde_json::to_string_pretty(v).context("serialising a zenoh configuration")
}

impl AccessDir {
    /// Create the directory `root` for `plan`. `root` must not hold one already: a run
    /// that reuses credentials says so with [`AccessDir::open`].
    pub fn create(root: &Path, plan: &Plan) -> anyhow::Result<AccessDir> {
        let keys = Keys::new(&plan.run).map_err(|e| anyhow!("run name {}: {e}", plan.run))?;
        if root.join(MANIFEST).exists() {
            bail!("{} already holds an access directory", root.display());
        }
        let base = match &plan.base {
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .with_context(|| format!("reading zenoh config {}", p.display()))?;
                let v: Value = json5::from_str(&text)
                    .map_err(|e| anyhow!("zenoh config {}: {e}", p.display()))?;
                if !v.is_object() {
                    bail!("zenoh config {}: not an object", p.display());
                }
                v
            }
            None => json!({}),
        };
        let robots: Vec<u32> = plan
            .robots
            .iter()
            .copied()
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        let hosts: Vec<HostName> = plan
            .hosts
            .iter()
            .copied()
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        let mut roles = vec![Role::World, Role::Ccl, Role::Console, Role::Viewer];
        roles.extend(robots.iter().map(|&id| Role::Robot(id)));
        roles.extend(hosts.iter().map(|&h| Role::Host(h)));

        private_dir(root)?;
        private_dir(&root.join("robots"))?;
        if !hosts.is_empty() {
            private_dir(&root.join("hosts"))?;
        }
        let secrets: Vec<(Role, String)> = roles.iter().map(|&r| (r, password())).collect();
        let dictionary: String = secrets
            .iter()
            .map(|(r, p)| format!("{}:{p}\n", r.user()))
            .collect();
        let dict_path = root.join(PASSWORDS);
        write_secret(&dict_path, &dictionary)?;
        // zenoh resolves a relative dictionary path against its working directory.
        let dict_abs = std::fs::canonicalize(&dict_path)
            .with_context(|| format!("resolving {}", dict_path.display()))?;
        let acl = crate::access_control_ros2(&keys, &roles, &plan.ros2);
        // Every id of the run may be connected at once, plus the tools.
        let max_sessions = (roles.len() + SPARE_SESSIONS).max(ZENOH_MAX_SESSIONS);
        // Handshake slots and wait, as world-sim sizes a hub itself (`size_hub`): a router
        // started from router.json5 must hold off an idle flood the same way.
        let accept_pending = handshake_slots(roles.len() + SPARE_SESSIONS);
        let endpoint = plan.endpoint.as_str();
        let write = |name: &Path, v: Value| -> anyhow::Result<()> {
            let mut full = base.clone();
            merge(&mut full, v);
            write_secret(&root.join(name), &to_json5(&full)?)
        };
        let world_pw = &secrets[0].1;
        write(
            Path::new("hub.json5"),
            json!({
                "mode": "peer",
                "listen": { "endpoints": [endpoint] },
                "connect": { "endpoints": [] },
                "scouting": no_scouting(),
                "transport": {
                    "auth": { "usrpwd": {
                        "user": "world", "password": world_pw,
                        "dictionary_file": dict_abs.display().to_string(),
                    } },
                    "unicast": {
                        "max_sessions": max_sessions,
                        "accept_pending": accept_pending,
                        "accept_timeout": HANDSHAKE_TIMEOUT_MS,
                    },
                },
                "access_control": acl.clone(),
            }),
        )?;
        write(
            Path::new("router.json5"),
            json!({
                "mode": "router",
                "listen": { "endpoints": [endpoint] },
                "connect": { "endpoints": [] },
                "scouting": no_scouting(),
                "transport": {
                    "auth": { "usrpwd": {
                        "dictionary_file": dict_abs.display().to_string(),
                    } },
                    "unicast": {
                        "max_sessions": max_sessions,
                        "accept_pending": accept_pending,
                        "accept_timeout": HANDSHAKE_TIMEOUT_MS,
                    },
                },
                "access_control": acl,
            }),
        )?;
        let dir = AccessDir {
            root: root.to_path_buf(),
            manifest: Manifest {
                run: plan.run.clone(),
                endpoint: plan.endpoint.clone(),
                robots,
                hosts: hosts.iter().map(|h| h.to_string()).collect(),
            },
        };
        for (role, pw) in &secrets {
            let rel = dir.relative(*role);
            write(&rel, client(endpoint, &role.user(), pw))?;
        }
        // 256 bits for the CCL's seal; no other role's file names it.
        write_secret(&root.join(SEAL), &format!("{}{}\n", password(), password()))?;
        let manifest = serde_json::to_string_pretty(&dir.manifest).context("manifest")?;
        write_secret(&root.join(MANIFEST), &manifest)?;
        Ok(dir)
    }

    /// Open an existing directory (written by [`AccessDir::create`] or a bundle).
    pub fn open(root: &Path) -> anyhow::Result<AccessDir> {
        let path = root.join(MANIFEST);
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "{} is not an access directory (no {MANIFEST})",
                root.display()
            )
        })?;
        let manifest: Manifest =
            serde_json::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
        Keys::new(&manifest.run).map_err(|e| anyhow!("{}: run name: {e}", path.display()))?;
        check_private(root)?;
        Ok(AccessDir {
            root: root.to_path_buf(),
            manifest,
        })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    fn relative(&self, role: Role) -> PathBuf {
        match role {
            Role::Robot(_) => Path::new("robots").join(format!("{}.json5", role.user())),
            Role::Host(_) => Path::new("hosts").join(format!("{}.json5", role.user())),
            _ => PathBuf::from(format!("{}.json5", role.user())),
        }
    }

    /// The zenoh configuration of `role` as a client of the hub. It must exist and be
    /// private.
    pub fn config(&self, role: Role) -> anyhow::Result<PathBuf> {
        let p = self.root.join(self.relative(role));
        if !p.is_file() {
            bail!(
                "{} has no credentials for {role} ({})",
                self.root.display(),
                p.display()
            );
        }
        check_private(&p)?;
        Ok(p)
    }

    /// world-sim's configuration when it is the hub (listens, checks every user).
    pub fn hub(&self) -> anyhow::Result<PathBuf> {
        self.secret("hub.json5")
    }

    /// The configuration of a zenoh router in the middle of a multi-host run.
    pub fn router(&self) -> anyhow::Result<PathBuf> {
        self.secret("router.json5")
    }

    /// The CCL's seal key (`ccl-operator serve --seal-key`): 64 hex digits, private.
    /// A directory made before stamps were sealed has none; make a new one.
    pub fn seal_key(&self) -> anyhow::Result<PathBuf> {
        self.secret(SEAL).context(
            "the CCL's seal key: make a new access directory with `swarm-launch access init`",
        )
    }

    fn secret(&self, name: &str) -> anyhow::Result<PathBuf> {
        let p = self.root.join(name);
        if !p.is_file() {
            bail!("{} has no {name}", self.root.display());
        }
        check_private(&p)?;
        Ok(p)
    }

    /// The directory holding `robot-<id>.json5` for every robot id.
    pub fn robots_dir(&self) -> PathBuf {
        self.root.join("robots")
    }

    /// Fail unless this directory is for `run` and holds credentials for every id.
    pub fn require(&self, run: &str, ids: impl IntoIterator<Item = u32>) -> anyhow::Result<()> {
        if self.manifest.run != run {
            bail!(
                "{} holds credentials for run `{}`, not `{run}` (pass --run {})",
                self.root.display(),
                self.manifest.run,
                self.manifest.run
            );
        }
        let missing: Vec<u32> = ids
            .into_iter()
            .filter(|id| self.manifest.robots.binary_search(id).is_err())
            .collect();
        if !missing.is_empty() {
            bail!(
                "{} has no credentials for robot(s) {missing:?}: create it for robots.count plus the deployment budget",
                self.root.display()
            );
        }
        Ok(())
    }

    /// Write a bundle for another host into `out`: the credentials of robots `ids` only
    /// (and of that host's agent `host`, if given), connecting to `connect` (the address
    /// of the hub or router as that host sees it; default: this directory's endpoint).
    pub fn bundle(
        &self,
        ids: &[u32],
        host: Option<HostName>,
        connect: Option<&str>,
        out: &Path,
    ) -> anyhow::Result<AccessDir> {
        if out.join(MANIFEST).exists() {
            bail!("{} already holds an access directory", out.display());
        }
        let mut ids: Vec<u32> = ids.to_vec();
        ids.sort_unstable();
        ids.dedup();
        self.require(&self.manifest.run, ids.iter().copied())?;
        if let Some(h) = host {
            if !self.manifest.hosts.iter().any(|n| n == h.as_str()) {
                bail!(
                    "{} has no credentials for the host agent `{h}` (make it with --hosts {h})",
                    self.root.display()
                );
            }
            private_dir(&out.join("hosts"))?;
        }
        private_dir(&out.join("robots"))?;
        let endpoint = connect.unwrap_or(&self.manifest.endpoint);
        let roles = ids
            .iter()
            .map(|&id| Role::Robot(id))
            .chain(host.map(Role::Host));
        for role in roles {
            let src = self.config(role)?;
            let text = std::fs::read_to_string(&src)
                .with_context(|| format!("reading {}", src.display()))?;
            let mut v: Value =
                json5::from_str(&text).map_err(|e| anyhow!("{}: {e}", src.display()))?;
            merge(&mut v, json!({ "connect": { "endpoints": [endpoint] } }));
            write_secret(&out.join(self.relative(role)), &to_json5(&v)?)?;
        }
        let manifest = Manifest {
            run: self.manifest.run.clone(),
            endpoint: endpoint.to_owned(),
            robots: ids,
            hosts: host.iter().map(|h| h.to_string()).collect(),
        };
        let text = serde_json::to_string_pretty(&manifest).context("manifest")?;
        write_secret(&out.join(MANIFEST), &text)?;
        Ok(AccessDir {
            root: out.to_path_buf(),
            manifest,
        })
    }
}

/// Write `text` as the private file `dir/name` (creating `dir` owner-only), e.g. a
/// copy of the console's configuration in a run directory.
pub fn write_private_copy(dir: &Path, name: &str, text: &str) -> anyhow::Result<()> {
    private_dir(dir)?;
    write_secret(&dir.join(name), text)
}

/// Robot ids in a list such as `0-9,12,20-24`.
pub fn parse_ids(s: &str) -> anyhow::Result<Vec<u32>> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let parse = |t: &str| {
            t.trim()
                .parse::<u32>()
                .map_err(|e| anyhow!("robot id `{t}` in `{s}`: {e}"))
        };
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (parse(a)?, parse(b)?);
                if a > b {
                    bail!("id range `{part}` in `{s}` runs backwards");
                }
                if b - a >= 1_000_000 {
                    bail!("id range `{part}` in `{s}` is too long");
                }
                out.extend(a..=b);
            }
            None => out.push(parse(part)?),
        }
    }
    if out.is_empty() {
        bail!("no robot ids in `{s}`");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    fn scratch(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("fluidswarm-access-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn plan(robots: Vec<u32>) -> Plan {
        Plan {
            run: "r1".into(),
            endpoint: "tcp/127.0.0.1:7999".into(),
            robots,
            hosts: vec![HostName::new("b").expect("valid")],
            base: None,
            ros2: BTreeMap::new(),
        }
    }

    #[test]
    fn a_directory_holds_private_loadable_configs_for_every_role() -> anyhow::Result<()> {
        let root = scratch("create").join("access");
        let dir = AccessDir::create(&root, &plan(vec![0, 1, 2]))?;
        for role in [
            Role::World,
            Role::Ccl,
            Role::Console,
            Role::Viewer,
            Role::Robot(2),
        ] {
            let p = dir.config(role)?;
            let c = zenoh::Config::from_file(&p).map_err(|e| anyhow!("{e}"))?;
            assert_eq!(
                c.get_json("mode").map_err(|e| anyhow!("{e}"))?,
                "\"client\""
            );
            let user = c
                .get_json("transport/auth/usrpwd/user")
                .map_err(|e| anyhow!("{e}"))?;
            assert_eq!(user, format!("\"{}\"", role.user()));
        }
        let hub = zenoh::Config::from_file(dir.hub()?).map_err(|e| anyhow!("{e}"))?;
        assert_eq!(
            hub.get_json("access_control/enabled")
                .map_err(|e| anyhow!("{e}"))?,
            "true"
        );
        let sessions = hub
            .get_json("transport/unicast/max_sessions")
            .map_err(|e| anyhow!("{e}"))?;
        assert_eq!(sessions, "1000", "a small run keeps zenoh's default");
        zenoh::Config::from_file(dir.router()?).map_err(|e| anyhow!("{e}"))?;
        let dict = std::fs::read_to_string(root.join(PASSWORDS))?;
        assert_eq!(
            dict.lines().count(),
            4 + 3 + 1,
            "roles, robots, the host agent"
        );
        let pws: BTreeSet<&str> = dict
            .lines()
            .filter_map(|l| l.split_once(':'))
            .map(|p| p.1)
            .collect();
        assert_eq!(pws.len(), 8, "every user has its own password");
        assert!(pws.iter().all(|p| p.len() == 32));
        assert_eq!(
            std::fs::metadata(&root)?.permissions().mode() & 0o777,
            0o700
        );
        assert!(
            dir.config(Role::Robot(3)).is_err(),
            "no credentials beyond the plan"
        );
        assert!(
            AccessDir::create(&root, &plan(vec![0])).is_err(),
            "never overwritten"
        );
        let again = AccessDir::open(&root)?;
        again.require("r1", [0, 1, 2])?;
        let e = again
            .require("r1", [0, 5])
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("[5]"), "{e}");
        assert!(again.require("other", [0]).is_err());
        std::fs::remove_dir_all(root.parent().unwrap_or(&root))?;
        Ok(())
    }

    #[test]
    fn a_bundle_holds_only_its_hosts_robots() -> anyhow::Result<()> {
        let top = scratch("bundle");
        let dir = AccessDir::create(&top.join("access"), &plan((0..6).collect()))?;
        let host_b = HostName::new("b").map_err(|e| anyhow!(e))?;
        let b = dir.bundle(
            &[4, 2],
            Some(host_b),
            Some("tcp/10.0.0.1:7447"),
            &top.join("host-b"),
        )?;
        assert_eq!(b.manifest().hosts, vec!["b".to_string()]);
        let agent =
            zenoh::Config::from_file(b.config(Role::Host(host_b))?).map_err(|e| anyhow!("{e}"))?;
        assert_eq!(
            agent
                .get_json("transport/auth/usrpwd/user")
                .map_err(|e| anyhow!("{e}"))?,
            "\"host-b\""
        );
        let unknown = HostName::new("z").map_err(|e| anyhow!(e))?;
        assert!(dir
            .bundle(&[2], Some(unknown), None, &top.join("host-z"))
            .is_err());
        assert_eq!(b.manifest().robots, vec![2, 4]);
        let names: BTreeSet<String> = std::fs::read_dir(top.join("host-b/robots"))?
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            ["robot-2.json5", "robot-4.json5"].map(String::from).into()
        );
        assert!(!top.join("host-b").join(PASSWORDS).exists());
        let c = zenoh::Config::from_file(b.config(Role::Robot(4))?).map_err(|e| anyhow!("{e}"))?;
        assert_eq!(
            c.get_json("connect/endpoints")
                .map_err(|e| anyhow!("{e}"))?,
            "[\"tcp/10.0.0.1:7447\"]"
        );
        assert!(dir.bundle(&[9], None, None, &top.join("host-c")).is_err());
        std::fs::remove_dir_all(&top)?;
        Ok(())
    }

    #[test]
    fn a_base_configuration_is_kept_under_the_generated_settings() -> anyhow::Result<()> {
        let top = scratch("base");
        std::fs::create_dir_all(&top)?;
        let base = top.join("base.json5");
        std::fs::write(
            &base,
            "{ transport: { link: { tx: { lease: 3000 } } }, mode: 'router' }",
        )?;
        let mut p = plan(vec![0]);
        p.base = Some(base);
        let dir = AccessDir::create(&top.join("access"), &p)?;
        let c =
            zenoh::Config::from_file(dir.config(Role::Robot(0))?).map_err(|e| anyhow!("{e}"))?;
        assert_eq!(
            c.get_json("transport/link/tx/lease")
                .map_err(|e| anyhow!("{e}"))?,
            "3000"
        );
        assert_eq!(
            c.get_json("mode").map_err(|e| anyhow!("{e}"))?,
            "\"client\""
        );
        std::fs::remove_dir_all(&top)?;
        Ok(())
    }

    #[test]
    fn the_hub_takes_a_session_for_every_id_and_the_tools() -> anyhow::Result<()> {
        let top = scratch("sessions");
        let dir = AccessDir::create(&top.join("access"), &plan((0..1100).collect()))?;
        for path in [dir.hub()?, dir.router()?] {
            let c = zenoh::Config::from_file(&path).map_err(|e| anyhow!("{e}"))?;
            let n = c
                .get_json("transport/unicast/max_sessions")
                .map_err(|e| anyhow!("{e}"))?;
            assert_eq!(
                n,
                (1100 + 4 + 1 + SPARE_SESSIONS).to_string(),
                "{}",
                path.display()
            );
            // An idle flood below the slots never turns a valid client away.
            let pending = c
                .get_json("transport/unicast/accept_pending")
                .map_err(|e| anyhow!("{e}"))?;
            assert_eq!(
                pending,
                (4 * (1100 + 4 + 1 + SPARE_SESSIONS)).to_string(),
                "{}",
                path.display()
            );
            let wait = c
                .get_json("transport/unicast/accept_timeout")
                .map_err(|e| anyhow!("{e}"))?;
            assert_eq!(wait, HANDSHAKE_TIMEOUT_MS.to_string(), "{}", path.display());
        }
        std::fs::remove_dir_all(&top)?;
        Ok(())
    }

    #[test]
    fn id_lists_parse_ranges_and_refuse_nonsense() -> anyhow::Result<()> {
        assert_eq!(parse_ids("0-3,7, 9")?, vec![0, 1, 2, 3, 7, 9]);
        for bad in ["", "3-1", "x", "1-", "0-99999999"] {
            assert!(parse_ids(bad).is_err(), "{bad}");
        }
        Ok(())
    }
}
