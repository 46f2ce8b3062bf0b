//! zenoh session wiring shared by every fluidswarm binary.
//!
//! Thin on purpose: the same bus flags on every binary ([`BusArgs`]), a session opened
//! for the process's [`Role`] ([`open_session`]), a rate-limited log of rejected
//! messages ([`RejectLog`]), a shutdown signal any task can await ([`Shutdown`]) and
//! logging setup with secrets blanked ([`init_tracing`], [`redact`]). No domain logic lives here.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use tokio::sync::watch;

pub mod expired;
mod redact;
pub mod refused;
pub use redact::{redact, Redacting, RedactingMake, REDACTED};

/// The hub's endpoint when no flag or config file names one: loopback only, so a
/// default run never listens on, or reaches, another interface.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// zenoh mode as a flag value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    Peer,
    Client,
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// Which side of the hub-and-spoke bus a process is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// world-sim: listens (default [`DEFAULT_ENDPOINT`]) in peer mode; everyone connects to it.
    Hub,
    /// robot-node, CCL, launch: connects to the hub (default [`DEFAULT_ENDPOINT`]) in
    /// client mode, so hundreds of node processes do not build a peer mesh, and listens
    /// on nothing.
    Member,
}

/// The bus flags every binary takes (`#[command(flatten)]`), like zenoh's examples.
#[derive(Debug, Clone, PartialEq, Eq, clap::Args)]
pub struct BusArgs {
    /// Name of the run; every key lives under it, so runs on one bus do not mix.
    #[arg(long, value_name = "NAME", default_value = "default")]
    pub run: String,
    /// zenoh endpoint to listen on (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// zenoh endpoint to connect to (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long = "connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// zenoh configuration file (json5); the flags above override it.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// zenoh mode; default peer for world-sim, client for everything else.
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
}

impl Default for BusArgs {
    fn default() -> Self {
        BusArgs {
            run: "default".to_owned(),
            listen: Vec::new(),
            connect: Vec::new(),
            zenoh_config: None,
            mode: None,
        }
    }
}

fn zerr(e: zenoh::Error) -> anyhow::Error {
    anyhow!("{e}")
}

/// Parse endpoints given on the command line, naming the one that is malformed.
fn endpoints_json(flag: &str, endpoints: &[String]) -> anyhow::Result<String> {
    for e in endpoints {
        zenoh::config::EndPoint::from_str(e)
            .map_err(|err| anyhow!("invalid --{flag} endpoint `{e}`: {err}"))?;
    }
    serde_json::to_string(endpoints).context("serialising endpoints")
}

/// Whether `key` still has zenoh's default value, i.e. the config file did not set it.
fn is_default(config: &zenoh::Config, key: &str) -> bool {
    let default = zenoh::Config::default();
    match (config.get_json(key), default.get_json(key)) {
        (Ok(a), Ok(b)) => a == b,
        _ => true,
    }
}

/// The session configuration for `role`, without opening anything.
///
/// Precedence per setting: flag, then the `--zenoh-config` file (where it sets the key),
/// then the role's default. Multicast and gossip scouting are off unless the file turns
/// them on: the bus is hub-and-spoke with explicit endpoints, and a test on loopback
/// must never send scouting packets on other interfaces.
pub fn session_config(args: &BusArgs, role: Role) -> anyhow::Result<zenoh::Config> {
    let mut config = match &args.zenoh_config {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|e| anyhow!("reading zenoh config file {}: {e}", path.display()))?,
        None => zenoh::Config::default(),
    };
    let insert = |config: &mut zenoh::Config, key: &str, value: &str| {
        config
            .insert_json5(key, value)
            .map_err(|e| anyhow!("setting zenoh config `{key}` to {value}: {e}"))
    };

    let mode = match (args.mode, role) {
        (Some(m), _) => Some(m),
        (None, _) if !is_default(&config, "mode") => None,
        (None, Role::Hub) => Some(Mode::Peer),
        (None, Role::Member) => Some(Mode::Client),
    };
    if let Some(m) = mode {
        insert(&mut config, "mode", &format!("\"{}\"", m.as_str()))?;
    }

    // A hub run as a zenoh client (behind a router) cannot listen: it takes a member's
    // defaults and connects to the router.
    let client = config
        .get_json("mode")
        .map(|m| m.trim_matches('"') == "client")
        .unwrap_or(false);
    let hub = role == Role::Hub && !client;
    let default_listen: &[&str] = if hub { &[DEFAULT_ENDPOINT] } else { &[] };
    let default_connect: &[&str] = if hub { &[] } else { &[DEFAULT_ENDPOINT] };
    let own = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    if !args.listen.is_empty() {
        insert(
            &mut config,
            "listen/endpoints",
            &endpoints_json("listen", &args.listen)?,
        )?;
    } else if is_default(&config, "listen/endpoints") {
        // zenoh's own default (peer: tcp/[::]:0) would listen on every interface.
        insert(
            &mut config,
            "listen/endpoints",
            &endpoints_json("listen", &own(default_listen))?,
        )?;
    }
    if !args.connect.is_empty() {
        insert(
            &mut config,
            "connect/endpoints",
            &endpoints_json("connect", &args.connect)?,
        )?;
    } else if is_default(&config, "connect/endpoints") {
        insert(
            &mut config,
            "connect/endpoints",
            &endpoints_json("connect", &own(default_connect))?,
        )?;
    }

    for key in ["scouting/multicast/enabled", "scouting/gossip/enabled"] {
        if is_default(&config, key) {
            insert(&mut config, key, "false")?;
        }
    }
    // zenoh reassembles up to 1 GiB by default before any decoder sees a byte; nothing
    // of ours is longer than the world snapshot.
    let max = "transport/link/rx/max_message_size";
    if is_default(&config, max) {
        insert(
            &mut config,
            max,
            &fluidswarm_protocol::MAX_BUS_MESSAGE_BYTES.to_string(),
        )?;
    }
    Ok(config)
}

/// A short description of where a session listens/connects, for error messages.
fn describe(config: &zenoh::Config) -> String {
    let get = |k: &str| config.get_json(k).unwrap_or_else(|_| "?".to_owned());
    format!(
        "mode {}, listen {}, connect {}",
        get("mode"),
        get("listen/endpoints"),
        get("connect/endpoints")
    )
}

/// zenoh's default for the sessions a listener takes: every client of the run holds one.
const ZENOH_MAX_SESSIONS: usize = 1000;
pub use fluidswarm_protocol::{handshake_slots, HANDSHAKE_SLOTS, HANDSHAKE_TIMEOUT_MS};

/// Size a hub for `sessions` clients (robots, the CCL, tools), where the config file
/// left zenoh's defaults: `max_sessions` at least that many; `accept_pending`
/// [`handshake_slots`], so that neither a launcher starting every
/// robot at once nor a flood of idle connections smaller than that turns a valid client
/// away; `accept_timeout` [`HANDSHAKE_TIMEOUT_MS`]. docs/reliability.md, threat model.
pub fn size_hub(config: &mut zenoh::Config, sessions: usize) -> anyhow::Result<()> {
    for (key, value) in [
        (
            "transport/unicast/max_sessions",
            sessions.max(ZENOH_MAX_SESSIONS) as u64,
        ),
        (
            "transport/unicast/accept_pending",
            handshake_slots(sessions) as u64,
        ),
        ("transport/unicast/accept_timeout", HANDSHAKE_TIMEOUT_MS),
    ] {
        if is_default(config, key) {
            config
                .insert_json5(key, &value.to_string())
                .map_err(|e| anyhow!("setting zenoh config `{key}` to {value}: {e}"))?;
        }
    }
    Ok(())
}

/// Batch size and receive buffer of a lean client [bytes]: a robot's messages are a
/// frame (about 1 KB with ten neighbours) and a 120-byte answer a tick; a larger message
/// is fragmented. zenoh's 64 KB default costs every send and receive a 64 KB batch.
pub const LEAN_BATCH_BYTES: u16 = 8192;

/// Tune a client that sends a few small messages a tick (robot-node): small batches
/// and one batch per priority queue, where the config file left zenoh's defaults.
/// Measured in docs/performance.md.
pub fn lean_client(config: &mut zenoh::Config) -> anyhow::Result<()> {
    let queue = "{ control: 1, real_time: 1, interactive_high: 1, interactive_low: 1, \
                 data_high: 1, data: 1, data_low: 1, background: 1 }";
    let batch = LEAN_BATCH_BYTES.to_string();
    set_defaults(
        config,
        &[
            ("transport/link/tx/batch_size", batch.as_str()),
            ("transport/link/rx/buffer_size", batch.as_str()),
            ("transport/link/tx/queue/size", queue),
        ],
    )
}

/// Set each (key, json5 value) that the config file left at zenoh's default.
pub fn set_defaults(config: &mut zenoh::Config, settings: &[(&str, &str)]) -> anyhow::Result<()> {
    for &(key, value) in settings {
        if is_default(config, key) {
            config
                .insert_json5(key, value)
                .map_err(|e| anyhow!("setting zenoh config `{key}` to {value}: {e}"))?;
        }
    }
    Ok(())
}

/// The longest start-up budget a member takes [s]: an hour. A robot that has not reached
/// its hub by then has a configuration problem, not a slow hub.
pub const MAX_START_BUDGET_S: f64 = 3600.0;

/// Keep trying to reach the hub for `budget` at start instead of giving up after one
/// attempt (zenoh's client default, `connect/timeout_ms` 0), with zenoh's own connect
/// retry: the first retry after 250 ms, doubling up to 2 s. A hub busy with a thousand
/// handshakes, or not listening yet, is then waited for; one that keeps refusing (a wrong
/// password) is tried until the budget is spent and the session fails to open, with
/// every refusal in the log. A zero budget keeps zenoh's single attempt. Settings the
/// config file gave are kept.
pub fn start_budget(config: &mut zenoh::Config, budget: Duration) -> anyhow::Result<()> {
    let s = budget.as_secs_f64();
    if s > MAX_START_BUDGET_S {
        bail!("a start-up budget of {s} s is longer than {MAX_START_BUDGET_S} s");
    }
    let ms = budget.as_millis().to_string();
    set_defaults(
        config,
        &[
            ("connect/timeout_ms", ms.as_str()),
            ("connect/exit_on_failure", "true"),
            (
                "connect/retry",
                "{ period_init_ms: 250, period_max_ms: 2000, period_increase_factor: 2 }",
            ),
        ],
    )
}

/// Open the zenoh session for `role` (see [`session_config`]).
pub async fn open_session(args: &BusArgs, role: Role) -> anyhow::Result<zenoh::Session> {
    open_configured(args, session_config(args, role)?).await
}

/// Open a session from a configuration built with [`session_config`] and adjusted.
pub async fn open_configured(
    args: &BusArgs,
    config: zenoh::Config,
) -> anyhow::Result<zenoh::Session> {
    let what = describe(&config);
    let file = args
        .zenoh_config
        .as_ref()
        .map(|p| format!(", config file {}", p.display()))
        .unwrap_or_default();
    zenoh::open(config)
        .await
        .map_err(zerr)
        .with_context(|| format!("opening zenoh session ({what}{file})"))
}

/// Messages [`put_each`] hands to one thread at a time: enough to pay for the hand-over,
/// few enough that both cores get work at a hundred robots.
const PUT_CHUNK: usize = 16;

/// Put one message per item from every thread of rayon's pool (`RAYON_NUM_THREADS`):
/// `put` encodes the item's message and puts it (`None`: nothing to put for it). A tick's
/// frames go to a thousand links; one thread encoding and routing them all while the
/// other core idles was most of world-sim's share of a lockstep tick. Which robot gets
/// its message first changes nothing a robot computes. Returns how many were put, and
/// the failed items' indices with their errors.
pub fn put_each<T, F>(items: &[T], put: F) -> (u64, Vec<(usize, zenoh::Error)>)
where
    T: Sync,
    F: Fn(&T) -> Option<zenoh::Result<()>> + Sync,
{
    use rayon::prelude::*;
    items
        .par_chunks(PUT_CHUNK)
        .enumerate()
        .map(|(c, chunk)| {
            let mut sent = 0;
            let mut failed = Vec::new();
            for (i, item) in chunk.iter().enumerate() {
                match put(item) {
                    Some(Ok(())) => sent += 1,
                    Some(Err(e)) => failed.push((c * PUT_CHUNK + i, e)),
                    None => {}
                }
            }
            (sent, failed)
        })
        .reduce(
            || (0, Vec::new()),
            |(a, mut fa), (b, fb)| {
                fa.extend(fb);
                (a + b, fa)
            },
        )
}

/// A payload's bytes if it is at most `max` long. The length is checked first: a
/// fragmented payload is only copied into one buffer once it is known to fit.
pub fn payload_within(
    payload: &zenoh::bytes::ZBytes,
    max: usize,
) -> Result<std::borrow::Cow<'_, [u8]>, fluidswarm_protocol::DecodeError> {
    let len = payload.len();
    if len > max {
        return Err(fluidswarm_protocol::DecodeError::TooLarge { len, max });
    }
    Ok(payload.to_bytes())
}

/// Decode-and-validate a message straight from a zenoh payload, refusing an oversized
/// one before copying it.
pub fn decode_payload<M: fluidswarm_protocol::Message>(
    payload: &zenoh::bytes::ZBytes,
) -> Result<M, fluidswarm_protocol::DecodeError> {
    fluidswarm_protocol::decode(&payload_within(
        payload,
        fluidswarm_protocol::MAX_MESSAGE_BYTES,
    )?)
}

/// Counts of rejected messages of one (key kind, error kind).
#[derive(Debug, Default)]
struct RejectEntry {
    count: u64,
    unreported: u64,
    last_report: Option<Instant>,
}

/// Counts rejected bus messages per (key kind, error kind) and reports them with
/// `tracing::warn!` at most once per [`RejectLog::INTERVAL`] per kind, so a flood of
/// garbage cannot flood the log. Shareable between tasks (`&self` everywhere).
#[derive(Debug, Default)]
pub struct RejectLog {
    entries: Mutex<BTreeMap<(String, String), RejectEntry>>,
}

impl RejectLog {
    /// Shortest time between two reports of the same kind.
    pub const INTERVAL: Duration = Duration::from_secs(1);

    pub fn new() -> Self {
        Self::default()
    }

    fn lock(&self) -> MutexGuard<'_, BTreeMap<(String, String), RejectEntry>> {
        // A panic elsewhere while holding the lock leaves only counters behind: keep going.
        self.entries.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Count one rejected message; `key_kind` names the key (e.g. "frame"), `error_kind`
    /// the reason (e.g. a `DecodeError::kind()`).
    pub fn reject(&self, key_kind: &str, error_kind: &str, detail: &dyn fmt::Display) {
        self.reject_at(key_kind, error_kind, detail, Instant::now());
    }

    /// [`RejectLog::reject`] with the clock injected; returns whether it logged.
    pub fn reject_at(
        &self,
        key_kind: &str,
        error_kind: &str,
        detail: &dyn fmt::Display,
        now: Instant,
    ) -> bool {
        let mut entries = self.lock();
        let entry = entries
            .entry((key_kind.to_owned(), error_kind.to_owned()))
            .or_default();
        entry.count += 1;
        entry.unreported += 1;
        let due = entry
            .last_report
            .is_none_or(|t| now.saturating_duration_since(t) >= Self::INTERVAL);
        if due {
            tracing::warn!(
                key = key_kind,
                error = error_kind,
                "rejected {} message(s) on {key_kind} ({error_kind}) since the last report, {} in all; last: {detail}",
                entry.unreported,
                entry.count,
            );
            entry.unreported = 0;
            entry.last_report = Some(now);
        }
        due
    }

    /// All rejections so far.
    pub fn total(&self) -> u64 {
        self.lock().values().map(|e| e.count).sum()
    }

    /// Rejections per `"<key kind>/<error kind>"`.
    pub fn snapshot(&self) -> BTreeMap<String, u64> {
        self.lock()
            .iter()
            .map(|((k, e), v)| (format!("{k}/{e}"), v.count))
            .collect()
    }
}

/// A process-wide shutdown signal (after mini-redis's `shutdown.rs`): clone it into
/// every task; any of them can await [`Shutdown::recv`]. Triggered by Ctrl-C/SIGTERM
/// once [`Shutdown::listen_for_signals`] ran, or by [`Shutdown::trigger`].
#[derive(Debug, Clone)]
pub struct Shutdown {
    tx: Arc<watch::Sender<bool>>,
    rx: watch::Receiver<bool>,
}

impl Default for Shutdown {
    fn default() -> Self {
        Self::new()
    }
}

impl Shutdown {
    pub fn new() -> Self {
        let (tx, rx) = watch::channel(false);
        Shutdown {
            tx: Arc::new(tx),
            rx,
        }
    }

    /// Signal every holder to stop. Idempotent.
    pub fn trigger(&self) {
        self.tx.send_replace(true);
    }

    pub fn is_triggered(&self) -> bool {
        *self.rx.borrow()
    }

    /// Wait until triggered (returns at once if it already was).
    pub async fn recv(&self) {
        let mut rx = self.rx.clone();
        // The sender lives as long as `self`, so this only returns once triggered.
        let _ = rx.wait_for(|t| *t).await;
    }

    /// Trigger on SIGINT (Ctrl-C) or SIGTERM. Must be called within a tokio runtime.
    pub fn listen_for_signals(&self) -> std::io::Result<()> {
        use tokio::signal::unix::{signal, SignalKind};
        let mut int = signal(SignalKind::interrupt())?;
        let mut term = signal(SignalKind::terminate())?;
        let this = self.clone();
        tokio::spawn(async move {
            let name = tokio::select! {
                _ = int.recv() => "SIGINT",
                _ = term.recv() => "SIGTERM",
                _ = this.recv() => return,
            };
            tracing::info!("{name} received: shutting down");
            this.trigger();
        });
        Ok(())
    }
}

/// Open `path` for appending log lines, created owner-only (0600): a log can name
/// hosts, ids and keys an outsider has no business reading. An existing file is
/// narrowed to 0600 too; a link, a FIFO or another user's file in its place is refused
/// ([`fluidswarm_procs::private::append`]).
pub fn open_log(path: &Path) -> anyhow::Result<std::fs::File> {
    fluidswarm_procs::private::append(path).context("the log file")
}

/// Log to stderr, or to `log_file` (appending, 0600: [`open_log`]), filtered by
/// `RUST_LOG` (default: info, with zenoh's own chatter at warn). Every line is
/// [`redact`]ed first, at every level. A second call is a no-op.
pub fn init_tracing(log_file: Option<&Path>) -> anyhow::Result<()> {
    use tracing_subscriber::layer::SubscriberExt as _;
    use tracing_subscriber::util::SubscriberInitExt as _;
    use tracing_subscriber::{EnvFilter, Layer as _};
    let filter = EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new("info,zenoh=warn,zenoh_transport=warn"));
    // The refused sessions and the links closed at their lease are counted whatever the
    // filter says ([`refused`], [`expired`]).
    let registry = tracing_subscriber::registry()
        .with(refused::layer())
        .with(expired::layer());
    // try_init: tests and embedders may already have a subscriber; keep theirs.
    match log_file {
        Some(path) => {
            let file = open_log(path)?;
            let fmt = tracing_subscriber::fmt::layer()
                .with_ansi(false)
                .with_writer(RedactingMake(Mutex::new(file)))
                .with_filter(filter);
            let _ = registry.with(fmt).try_init();
        }
        None => {
            // Colour only for a person at a terminal; launchers and tests parse stderr.
            let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
            let fmt = tracing_subscriber::fmt::layer()
                .with_ansi(ansi)
                .with_writer(RedactingMake(std::io::stderr))
                .with_filter(filter);
            let _ = registry.with(fmt).try_init();
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn json(c: &zenoh::Config, k: &str) -> String {
        c.get_json(k).unwrap_or_default()
    }

    #[test]
    fn hub_defaults_listen_on_loopback_in_peer_mode_without_scouting() -> anyhow::Result<()> {
        let c = session_config(&BusArgs::default(), Role::Hub)?;
        assert_eq!(json(&c, "mode"), "\"peer\"");
        assert_eq!(json(&c, "listen/endpoints"), "[\"tcp/127.0.0.1:7447\"]");
        assert_eq!(json(&c, "connect/endpoints"), "[]");
        assert_eq!(json(&c, "scouting/multicast/enabled"), "false");
        assert_eq!(json(&c, "scouting/gossip/enabled"), "false");
        assert_eq!(
            json(&c, "transport/link/rx/max_message_size"),
            fluidswarm_protocol::MAX_BUS_MESSAGE_BYTES.to_string()
        );
        Ok(())
    }

    #[test]
    fn a_hub_in_client_mode_connects_instead_of_listening() -> anyhow::Result<()> {
        let args = BusArgs {
            mode: Some(Mode::Client),
            ..BusArgs::default()
        };
        let c = session_config(&args, Role::Hub)?;
        assert_eq!(json(&c, "mode"), "\"client\"");
        assert_eq!(json(&c, "listen/endpoints"), "[]");
        assert_eq!(json(&c, "connect/endpoints"), "[\"tcp/127.0.0.1:7447\"]");
        Ok(())
    }

    #[test]
    fn member_defaults_connect_as_client_and_listen_nowhere() -> anyhow::Result<()> {
        let c = session_config(&BusArgs::default(), Role::Member)?;
        assert_eq!(json(&c, "mode"), "\"client\"");
        assert_eq!(json(&c, "listen/endpoints"), "[]");
        assert_eq!(json(&c, "connect/endpoints"), "[\"tcp/127.0.0.1:7447\"]");
        assert_eq!(json(&c, "scouting/multicast/enabled"), "false");
        Ok(())
    }

    #[test]
    fn flags_override_defaults() -> anyhow::Result<()> {
        let args = BusArgs {
            connect: vec!["tcp/127.0.0.1:9000".into(), "tcp/127.0.0.1:9001".into()],
            listen: vec!["tcp/127.0.0.1:9100".into()],
            mode: Some(Mode::Peer),
            ..Default::default()
        };
        let c = session_config(&args, Role::Member)?;
        assert_eq!(json(&c, "mode"), "\"peer\"");
        assert_eq!(
            json(&c, "connect/endpoints"),
            "[\"tcp/127.0.0.1:9000\",\"tcp/127.0.0.1:9001\"]"
        );
        assert_eq!(json(&c, "listen/endpoints"), "[\"tcp/127.0.0.1:9100\"]");
        Ok(())
    }

    #[test]
    fn a_hub_is_sized_for_its_run_unless_the_file_says_otherwise() -> anyhow::Result<()> {
        let mut c = session_config(&BusArgs::default(), Role::Hub)?;
        size_hub(&mut c, 1064)?;
        assert_eq!(
            c.get_json("transport/unicast/max_sessions")
                .map_err(|e| anyhow!("{e}"))?,
            "1064"
        );
        assert_eq!(
            c.get_json("transport/unicast/accept_pending")
                .map_err(|e| anyhow!("{e}"))?,
            "4256"
        );
        assert_eq!(
            c.get_json("transport/unicast/accept_timeout")
                .map_err(|e| anyhow!("{e}"))?,
            "20000"
        );
        // Longer than a member waits for its handshake, which keeps zenoh's default.
        let member = session_config(&BusArgs::default(), Role::Member)?;
        let open: u64 = member
            .get_json("transport/unicast/open_timeout")
            .map_err(|e| anyhow!("{e}"))?
            .parse()?;
        assert_eq!(open, 10_000, "zenoh's open_timeout default moved");
        assert!(HANDSHAKE_TIMEOUT_MS >= 2 * open);
        // A small run keeps zenoh's session default and the handshake slots, never less.
        let mut small = session_config(&BusArgs::default(), Role::Hub)?;
        size_hub(&mut small, 10)?;
        assert_eq!(
            small
                .get_json("transport/unicast/max_sessions")
                .map_err(|e| anyhow!("{e}"))?,
            "1000"
        );
        assert_eq!(
            small
                .get_json("transport/unicast/accept_pending")
                .map_err(|e| anyhow!("{e}"))?,
            "4096"
        );
        let mut file = zenoh::Config::default();
        file.insert_json5("transport/unicast/max_sessions", "5")
            .map_err(|e| anyhow!("{e}"))?;
        size_hub(&mut file, 1064)?;
        assert_eq!(
            file.get_json("transport/unicast/max_sessions")
                .map_err(|e| anyhow!("{e}"))?,
            "5"
        );
        Ok(())
    }

    #[test]
    fn a_lean_client_has_small_batches_unless_the_file_says_otherwise() -> anyhow::Result<()> {
        let mut c = session_config(&BusArgs::default(), Role::Member)?;
        lean_client(&mut c)?;
        assert_eq!(
            c.get_json("transport/link/tx/batch_size")
                .map_err(|e| anyhow!("{e}"))?,
            "8192"
        );
        assert_eq!(
            c.get_json("transport/link/rx/buffer_size")
                .map_err(|e| anyhow!("{e}"))?,
            "8192"
        );
        assert_eq!(
            c.get_json("transport/link/tx/queue/size/real_time")
                .map_err(|e| anyhow!("{e}"))?,
            "1"
        );
        let mut file = zenoh::Config::default();
        file.insert_json5("transport/link/tx/batch_size", "4096")
            .map_err(|e| anyhow!("{e}"))?;
        lean_client(&mut file)?;
        assert_eq!(
            file.get_json("transport/link/tx/batch_size")
                .map_err(|e| anyhow!("{e}"))?,
            "4096"
        );
        Ok(())
    }

    #[test]
    fn a_start_budget_turns_on_zenohs_connect_retry_unless_the_file_says_otherwise(
    ) -> anyhow::Result<()> {
        let get = |c: &zenoh::Config, k: &str| c.get_json(k).map_err(|e| anyhow!("{e}"));
        let mut c = session_config(&BusArgs::default(), Role::Member)?;
        assert_ne!(
            get(&c, "connect/timeout_ms")?,
            "30000",
            "zenoh's default differs"
        );
        start_budget(&mut c, Duration::from_secs(30))?;
        assert_eq!(get(&c, "connect/timeout_ms")?, "30000");
        assert_eq!(get(&c, "connect/exit_on_failure")?, "true");
        let retry: serde_json::Value = serde_json::from_str(&get(&c, "connect/retry")?)?;
        assert_eq!(retry["period_init_ms"], 250, "{retry}");
        assert_eq!(retry["period_max_ms"], 2000, "{retry}");
        let mut file = zenoh::Config::default();
        file.insert_json5("connect/timeout_ms", "5")
            .map_err(|e| anyhow!("{e}"))?;
        start_budget(&mut file, Duration::from_secs(30))?;
        assert_eq!(get(&file, "connect/timeout_ms")?, "5");
        let e = start_budget(&mut c, Duration::from_secs(7200))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("7200"), "{e}");
        Ok(())
    }

    #[test]
    fn a_log_is_private_and_never_written_through_a_link() -> anyhow::Result<()> {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("fluidswarm-bus-log-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        let target = dir.join("operator-secret");
        std::fs::write(&target, "secret\n")?;
        let log = dir.join("world-sim.log");
        std::os::unix::fs::symlink(&target, &log)?;
        let e = format!("{:#}", open_log(&log).err().context("a link is refused")?);
        assert!(e.contains(&log.display().to_string()), "{e}");
        assert_eq!(std::fs::read_to_string(&target)?, "secret\n");
        // Control: a plain path is a 0600 log, an old wider one narrowed.
        std::fs::remove_file(&log)?;
        std::fs::write(&log, "old\n")?;
        std::fs::set_permissions(&log, std::fs::Permissions::from_mode(0o644))?;
        std::io::Write::write_all(&mut open_log(&log)?, b"new\n")?;
        assert_eq!(std::fs::read_to_string(&log)?, "old\nnew\n");
        assert_eq!(std::fs::metadata(&log)?.permissions().mode() & 0o777, 0o600);
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn config_file_is_read_and_flags_win_over_it() -> anyhow::Result<()> {
        let dir = std::env::temp_dir().join(format!("fluidswarm-bus-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let path = dir.join("z.json5");
        std::fs::write(
            &path,
            r#"{ mode: "router", connect: { endpoints: ["tcp/127.0.0.1:9200"] },
                 scouting: { multicast: { enabled: true } } }"#,
        )?;
        let args = BusArgs {
            zenoh_config: Some(path.clone()),
            ..Default::default()
        };
        let c = session_config(&args, Role::Member)?;
        // The file's settings are kept where no flag overrides them.
        assert_eq!(json(&c, "mode"), "\"router\"");
        assert_eq!(json(&c, "connect/endpoints"), "[\"tcp/127.0.0.1:9200\"]");
        assert_eq!(json(&c, "scouting/multicast/enabled"), "true");
        assert_eq!(json(&c, "scouting/gossip/enabled"), "false");

        let args = BusArgs {
            connect: vec!["tcp/127.0.0.1:9300".into()],
            mode: Some(Mode::Client),
            ..args
        };
        let c = session_config(&args, Role::Member)?;
        assert_eq!(json(&c, "mode"), "\"client\"");
        assert_eq!(json(&c, "connect/endpoints"), "[\"tcp/127.0.0.1:9300\"]");
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn errors_name_the_bad_endpoint_or_file() {
        let args = BusArgs {
            connect: vec!["not an endpoint".into()],
            ..Default::default()
        };
        let e = session_config(&args, Role::Member)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            e.contains("--connect") && e.contains("not an endpoint"),
            "{e}"
        );

        let args = BusArgs {
            zenoh_config: Some("/nonexistent/zenoh.json5".into()),
            ..Default::default()
        };
        let e = session_config(&args, Role::Hub)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("/nonexistent/zenoh.json5"), "{e}");
    }

    #[test]
    fn clap_parses_the_bus_flags() {
        use clap::Parser;
        #[derive(Parser)]
        struct Cli {
            #[command(flatten)]
            bus: BusArgs,
        }
        let cli = Cli::parse_from([
            "x",
            "--run",
            "r1",
            "--connect",
            "tcp/127.0.0.1:1",
            "--connect",
            "tcp/127.0.0.1:2",
            "--mode",
            "peer",
        ]);
        assert_eq!(cli.bus.run, "r1");
        assert_eq!(cli.bus.connect.len(), 2);
        assert_eq!(cli.bus.mode, Some(Mode::Peer));
        let cli = Cli::parse_from(["x"]);
        assert_eq!(cli.bus, BusArgs::default());
    }

    #[test]
    fn oversized_payloads_are_refused_before_decoding() {
        use fluidswarm_protocol::{encode, DecodeError, RunEnd, MAX_MESSAGE_BYTES};
        let big = zenoh::bytes::ZBytes::from(vec![0u8; MAX_MESSAGE_BYTES + 1]);
        assert!(matches!(
            decode_payload::<RunEnd>(&big),
            Err(DecodeError::TooLarge { len, .. }) if len == MAX_MESSAGE_BYTES + 1
        ));
        assert!(payload_within(&big, MAX_MESSAGE_BYTES + 1).is_ok());
        let ok = zenoh::bytes::ZBytes::from(encode(&RunEnd::new("done")));
        assert_eq!(decode_payload::<RunEnd>(&ok), Ok(RunEnd::new("done")));
    }

    #[test]
    fn reject_log_rate_limits_per_kind_and_counts_everything() {
        let log = RejectLog::new();
        let t0 = Instant::now();
        let ms = |n| t0 + Duration::from_millis(n);
        assert!(log.reject_at("frame", "version", &"v9", ms(0)));
        assert!(!log.reject_at("frame", "version", &"v9", ms(10)));
        assert!(!log.reject_at("frame", "version", &"v9", ms(999)));
        // Another kind has its own limit.
        assert!(log.reject_at("frame", "truncated", &"x", ms(20)));
        assert!(log.reject_at("params", "version", &"x", ms(30)));
        assert!(log.reject_at("frame", "version", &"v9", ms(1000)));
        assert!(!log.reject_at("frame", "version", &"v9", ms(1500)));
        assert_eq!(log.total(), 7);
        let snap = log.snapshot();
        assert_eq!(snap.get("frame/version"), Some(&5));
        assert_eq!(snap.get("frame/truncated"), Some(&1));
        assert_eq!(snap.get("params/version"), Some(&1));
    }

    #[tokio::test]
    async fn shutdown_wakes_every_waiter() {
        let s = Shutdown::new();
        assert!(!s.is_triggered());
        let waiters: Vec<_> = (0..3)
            .map(|_| {
                let s = s.clone();
                tokio::spawn(async move { s.recv().await })
            })
            .collect();
        tokio::task::yield_now().await;
        s.trigger();
        for w in waiters {
            let r = tokio::time::timeout(Duration::from_secs(5), w).await;
            assert!(matches!(r, Ok(Ok(()))));
        }
        assert!(s.is_triggered());
        // Already triggered: returns at once; triggering again is harmless.
        s.trigger();
        let r = tokio::time::timeout(Duration::from_secs(1), s.recv()).await;
        assert!(r.is_ok());
    }
}
