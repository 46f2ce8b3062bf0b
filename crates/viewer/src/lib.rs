//! # fluidswarm-viewer — a live Foxglove view of a running swarm
//!
//! A zenoh client of the run (viewer role; console role with `--commands`) that follows
//! `telemetry/poses`, `telemetry/metrics` and `telemetry/events` and serves them over the
//! Foxglove WebSocket protocol with the recording's topics (`/swarm/robots`,
//! `/swarm/ranges`, `/swarm/links`, `/world/obstacles`, `/world/terrain`, `/metrics`,
//! `/events`), drawn by [`fluidswarm_record::scene`]. The world's obstacles and terrain
//! come from the scenario file, with its events applied as the run's ticks reach them.
//!
//! A slow client never slows the swarm: the zenoh callbacks only replace the latest
//! poses and metrics sample (older ones are dropped) and queue at most [`EVENT_QUEUE`]
//! events, and the server drops the oldest queued messages of a client that does not
//! keep up.
//!
//! With `--commands`, clicks of the 3D panel's "Publish point" on `/clicked_point`
//! (`/clicked_point/append`) become `waypoints` commands of the CCL, and the Parameters
//! panel reads and sets the CCL's `fluid.*` values; the CCL's refusals come back as
//! error status messages. Off by default: Foxglove's WebSocket has no login.
//!
//! The view's port is [`gate`]'s: a client needs the view's token in its URL, a browser
//! page must come from Foxglove's app, and the SDK's server behind it takes commands only
//! from clients that came through the gate ([`challenge`]). The gate holds a bounded
//! number of connections per source address and in all ([`limits`]) and reads each
//! request's head itself ([`head`]), so no request is dropped without a word.

pub mod challenge;
pub mod convert;
pub mod gate;
pub mod head;
pub mod layout;
pub mod limits;

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{anyhow, Context as _};
use fluidswarm_bus::{decode_payload, open_session, payload_within, BusArgs, RejectLog, Shutdown};
use fluidswarm_protocol::{Keys, MetricsSample, TelemetryEvent, TelemetryPoses, MAX_MESSAGE_BYTES};
use fluidswarm_record::mcap::{json_channel, topics};
use fluidswarm_record::{from_sim, scene};
use fluidswarm_scenario::Scenario;
use fluidswarm_world::geometry::Shape;
use fluidswarm_world::Sim;
use foxglove::messages::{Grid, Log, SceneUpdate};
use foxglove::websocket::{
    AnyClient, Capability, ChannelView, Client, ClientChannel, GetParametersResponder, Parameter,
    ParameterHandler, ServerListener, SetParametersResponder, Status, StatusLevel,
};
use foxglove::{Channel, Context, RawChannel, WebSocketServer};
use serde_json::{Map, Value};
use tokio::sync::{mpsc, watch, Notify, OwnedSemaphorePermit, Semaphore};
use tracing::info;
use zenoh::bytes::ZBytes;
use zenoh::Session;

use crate::challenge::{Challenges, NOT_GATED};
use crate::convert::{click_point, parameters_of, refusal, set_command, waypoint_command, Scene};
use crate::gate::{Door, Gate};

/// The port Foxglove's "Open connection" suggests.
pub const DEFAULT_PORT: u16 = 8765;
/// The obstacles and terrain are sent again this often, for clients that missed them.
pub const WORLD_EVERY: Duration = Duration::from_secs(2);
/// Messages queued per client at most; a slow client loses the oldest.
pub const BACKLOG: usize = 64;
/// CCL commands in flight at most; more clicks meanwhile are refused.
pub const MAX_IN_FLIGHT: usize = 4;
/// Events waiting to be served at most; more that come meanwhile are dropped (counted).
pub const EVENT_QUEUE: usize = 256;
/// Commands waiting for their client's challenge at most; more are refused.
pub const MAX_WAITING: usize = 16;
/// A line of counts this often.
const STATS_EVERY: Duration = Duration::from_secs(10);
/// Where the SDK's server listens, behind the gate.
const INNER_HOST: &str = "127.0.0.1";
/// The server info's `ROS_DISTRO`, sent with `--commands` only. Lichtblick and Foxglove
/// Studio (FoxgloveWebSocketPlayer) offer the 3D panel's Publish tool only to a data
/// source with a ROS profile, and take the profile from this key: any value but
/// `melodic`/`noetic` is ROS 2. What else it changes there: ROS 2's common message
/// definitions join the data source's (the Publish panel's types), and the 3D panel
/// drops a leading `/` of frame ids (ours is `world`). The encoding a click is published
/// in is not among them: the apps take the first of the server's `supportedEncodings`
/// they write (`json`, `ros1`, `cdr`), and ours is `json` alone. Jazzy is the release
/// crates/ros2 speaks to.
pub const ROS_DISTRO: &str = "jazzy";

/// Command line of the viewer (`swarm-launch view`).
#[derive(Debug, Clone, clap::Args)]
pub struct ViewArgs {
    /// Scenario file of the run: the world's bounds, obstacles, terrain and ranges.
    #[arg(long, value_name = "FILE")]
    pub scenario: PathBuf,
    /// Override a scenario value, `KEY=VALUE` (repeatable), as the run was started.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Address the view listens on.
    #[arg(long, value_name = "HOST", default_value = "127.0.0.1")]
    pub view_host: String,
    /// Port of the view (0: any free one).
    #[arg(long, value_name = "PORT", default_value_t = DEFAULT_PORT)]
    pub view_port: u16,
    /// Clicks and parameter edits become CCL commands (needs the console role). Whoever
    /// has the view's URL, token included, can then steer the swarm.
    #[arg(long)]
    pub commands: bool,
    /// The view's token from this file (0600; made with a fresh token if missing), for a
    /// URL that stays the same; without it, a new token every start.
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
    /// Also write the view's URL, token included, to this file (0600).
    #[arg(long, value_name = "FILE")]
    pub url_file: Option<PathBuf>,
    /// Write a Foxglove/Lichtblick layout for this world to FILE (its camera on the
    /// world's bounds; Layouts → Import from file).
    #[arg(long, value_name = "FILE")]
    pub layout_file: Option<PathBuf>,
    /// A browser origin allowed besides Foxglove's app (repeatable), e.g. a self-hosted
    /// Foxglove at `https://foxglove.example.org`.
    #[arg(long = "allow-origin", value_name = "ORIGIN")]
    pub allow_origin: Vec<String>,
    /// Topic of clicked points that replace the route (`<topic>/append` appends).
    #[arg(long, value_name = "TOPIC", default_value = "/clicked_point")]
    pub click_topic: String,
    #[command(flatten)]
    pub bus: BusArgs,
}

/// The channels of the live view, on a context of its own.
struct Channels {
    robots: Channel<SceneUpdate>,
    ranges: Channel<SceneUpdate>,
    links: Channel<SceneUpdate>,
    world: Channel<SceneUpdate>,
    terrain: Channel<Grid>,
    metrics: Arc<RawChannel>,
    events: Channel<Log>,
}

/// What the viewer counted (also for tests).
#[derive(Debug, Default)]
pub struct Counts {
    pub poses: AtomicU64,
    pub metrics: AtomicU64,
    pub events: AtomicU64,
    pub commands: AtomicU64,
    /// Commands refused because their client did not come through the gate.
    pub ungated: AtomicU64,
}

/// The server's callbacks: subscriptions, clicks, parameters.
struct Listener {
    commands: bool,
    click_topic: String,
    append_topic: String,
    bounds: [f64; 4],
    session: Session,
    keys: Keys,
    runtime: tokio::runtime::Handle,
    world_due: Arc<Notify>,
    in_flight: Arc<Semaphore>,
    guard: challenge::Guard,
    counts: Arc<Counts>,
}

fn status(level: StatusLevel, message: impl Into<String>) -> Status {
    Status::new(level, message)
}

impl Listener {
    /// A slot for one of `client`'s commands once the client is known to have come
    /// through the gate ([`challenge::Guard::admit`]), else why not. Refused while
    /// [`MAX_IN_FLIGHT`] are pending.
    fn pass(
        &self,
        client: &Client,
    ) -> impl std::future::Future<Output = Result<OwnedSemaphorePermit, String>> + Send + 'static
    {
        let admit = self.guard.admit(client);
        let (counts, in_flight) = (self.counts.clone(), self.in_flight.clone());
        async move {
            if let Err(why) = admit.await {
                counts.ungated.fetch_add(1, Ordering::Relaxed);
                return Err(why.to_string());
            }
            let permit = in_flight
                .try_acquire_owned()
                .map_err(|_| format!("{MAX_IN_FLIGHT} commands are still waiting for the CCL"))?;
            counts.commands.fetch_add(1, Ordering::Relaxed);
            Ok(permit)
        }
    }

    fn click(&self, client: Client, payload: &[u8], append: bool) {
        let point = match click_point(payload, self.bounds) {
            Ok(p) => p,
            Err(e) => return client.send_status(status(StatusLevel::Error, e)),
        };
        let cmd = waypoint_command(point, append);
        let what = if append { "appended" } else { "route" };
        let pass = self.pass(&client);
        let (session, keys) = (self.session.clone(), self.keys.clone());
        self.runtime.spawn(async move {
            let permit = match pass.await {
                Ok(p) => p,
                Err(e) => return client.send_status(status(StatusLevel::Error, e)),
            };
            let r = fluidswarm_ccl_client::request(&session, &keys, &cmd.to_string())
                .await
                .map_err(|e| format!("{e:#}"));
            drop(permit);
            let s = match r.map(|reply| (refusal(&reply), reply)) {
                Ok((None, reply)) => status(
                    StatusLevel::Info,
                    format!(
                        "waypoint {what} ({}, {}): parameter set version {}",
                        point[0], point[1], reply["version"]
                    ),
                ),
                Ok((Some(why), _)) => status(StatusLevel::Error, format!("CCL: {why}")),
                Err(e) => status(StatusLevel::Error, e),
            };
            client.send_status(s);
        });
    }
}

impl ServerListener for Listener {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        // Challenged early, so that its first command finds it confirmed.
        if self.commands {
            self.guard.ask(&client);
        }
        if channel.topic() == topics::WORLD || channel.topic() == topics::TERRAIN {
            self.world_due.notify_one();
        }
    }

    fn on_client_advertise(&self, client: Client, _channel: &ClientChannel) {
        if self.commands {
            self.guard.ask(&client);
        }
    }

    fn on_message_data(&self, client: Client, channel: &ClientChannel, payload: &[u8]) {
        if !self.commands {
            return;
        }
        if channel.topic == self.click_topic {
            self.click(client, payload, false);
        } else if channel.topic == self.append_topic {
            self.click(client, payload, true);
        }
    }
}

impl ParameterHandler for Listener {
    fn get(
        &self,
        client: AnyClient,
        names: Vec<String>,
        _request_id: Option<String>,
        responder: GetParametersResponder,
    ) {
        let Some(pass) = client.as_websocket().map(|c| self.pass(c)) else {
            client.send_error(NOT_GATED);
            return responder.respond(Vec::new());
        };
        let (session, keys) = (self.session.clone(), self.keys.clone());
        self.runtime.spawn(async move {
            let permit = match pass.await {
                Ok(p) => p,
                Err(e) => {
                    client.send_error(e);
                    return responder.respond(Vec::new());
                }
            };
            let status_cmd = fluidswarm_ccl_client::status_command().to_string();
            let r = fluidswarm_ccl_client::request(&session, &keys, &status_cmd).await;
            drop(permit);
            match r {
                Ok(reply) => {
                    if let Some(why) = refusal(&reply) {
                        client.send_error(format!("CCL: {why}"));
                    }
                    responder.respond(parameters_of(&reply, &names));
                }
                Err(e) => {
                    client.send_error(format!("{e:#}"));
                    responder.respond(Vec::new());
                }
            }
        });
    }

    fn set(
        &self,
        client: AnyClient,
        parameters: Vec<Parameter>,
        _request_id: Option<String>,
        responder: SetParametersResponder,
    ) {
        let Some(pass) = client.as_websocket().map(|c| self.pass(c)) else {
            client.send_error(NOT_GATED);
            return responder.respond(Vec::new());
        };
        let (session, keys) = (self.session.clone(), self.keys.clone());
        self.runtime.spawn(async move {
            let permit = match pass.await {
                Ok(p) => p,
                Err(e) => {
                    client.send_error(e);
                    return responder.respond(Vec::new());
                }
            };
            let names: Vec<String> = parameters.iter().map(|p| p.name.clone()).collect();
            for p in &parameters {
                let outcome = match set_command(p) {
                    Ok(cmd) => fluidswarm_ccl_client::request(&session, &keys, &cmd.to_string())
                        .await
                        .map_err(|e| format!("{e:#}"))
                        .and_then(|reply| refusal(&reply).map_or(Ok(()), Err)),
                    Err(e) => Err(e),
                };
                if let Err(why) = outcome {
                    client.send_error(format!("CCL: {}: {why}", p.name));
                }
            }
            // Answer with the values in force, refused or not.
            let status = fluidswarm_ccl_client::status_command().to_string();
            let now = fluidswarm_ccl_client::request(&session, &keys, &status)
                .await
                .map(|reply| parameters_of(&reply, &names))
                .unwrap_or_default();
            drop(permit);
            responder.respond(now);
        });
    }
}

/// The obstacles and terrain of the scenario, as sent to every client.
struct World {
    bounds: [f64; 4],
    shapes: Vec<Shape>,
    terrain: Option<Grid>,
}

impl World {
    fn of(sim: &Sim, bounds: [f64; 4]) -> World {
        World {
            bounds,
            shapes: sim.occupancy().shapes().cloned().collect(),
            terrain: sim
                .terrain()
                .map(|t| scene::terrain(0.0, t, &sim.slope_obstacles())),
        }
    }
}

/// The scenario's world as of `tick`: the events due by then applied to `sim`, a world
/// without robots (so only obstacles, terrain and the radio change). A new [`World`]
/// when one applied, none when the world is as it was.
fn world_at(sim: &mut Sim, tick: u64, bounds: [f64; 4]) -> Option<World> {
    (!sim.apply_events_through(tick).is_empty()).then(|| World::of(sim, bounds))
}

/// Serve the view until `shutdown`.
pub async fn serve(args: ViewArgs, shutdown: Shutdown) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario, &args.set).map_err(|e| anyhow!("{e}"))?;
    // Kept: the scenario's events change obstacles and terrain as the run reaches them
    // (the ticks of telemetry/poses and telemetry/events say when).
    let mut sim = Sim::new(&scenario).map_err(|e| anyhow!("{}: {e}", args.scenario.display()))?;
    let facts = from_sim::facts(&sim);
    let mut world = World::of(&sim, facts.bounds);
    let keys = Keys::new(&args.bus.run).map_err(|e| anyhow!("--run {}: {e}", args.bus.run))?;
    let door = Door::new(
        gate::load_token(args.token_file.as_deref())?,
        &args.allow_origin,
    )?;
    let session = open_session(&args.bus, fluidswarm_bus::Role::Member).await?;

    let ctx = Context::new();
    let fields = from_sim::metric_fields();
    let ch = Channels {
        robots: ctx.channel_builder(topics::ROBOTS).build(),
        ranges: ctx.channel_builder(topics::RANGES).build(),
        links: ctx.channel_builder(topics::LINKS).build(),
        world: ctx.channel_builder(topics::WORLD).build(),
        terrain: ctx.channel_builder(topics::TERRAIN).build(),
        metrics: json_channel(&ctx, topics::METRICS, "fluidswarm.Metrics", &fields)?,
        events: ctx.channel_builder(topics::EVENTS).build(),
    };
    let counts = Arc::new(Counts::default());
    let challenges = Arc::new(Challenges::new());
    let world_due = Arc::new(Notify::new());
    let listener = Arc::new(Listener {
        commands: args.commands,
        click_topic: args.click_topic.clone(),
        append_topic: format!("{}/append", args.click_topic),
        bounds: world.bounds,
        session: session.clone(),
        keys: keys.clone(),
        runtime: tokio::runtime::Handle::current(),
        world_due: world_due.clone(),
        in_flight: Arc::new(Semaphore::new(MAX_IN_FLIGHT)),
        guard: challenge::Guard::new(challenges.clone(), MAX_WAITING),
        counts: counts.clone(),
    });
    // The SDK's server on loopback only, at any free port: the gate is the way in.
    let mut server = WebSocketServer::new()
        .name("fluidswarm-viewer")
        .bind(INNER_HOST, 0)
        .context(&ctx)
        .supported_encodings(["json"])
        .message_backlog_size(BACKLOG)
        .listener(listener.clone());
    if args.commands {
        server = server
            .capabilities([Capability::ClientPublish, Capability::Parameters])
            .parameter_handler(listener.clone());
    }
    server = server.server_info(server_metadata(args.commands));
    let handle = server
        .start()
        .await
        .map_err(|e| anyhow!("{e}"))
        .context("starting the Foxglove WebSocket server on loopback")?;
    let inner = std::net::SocketAddr::from(([127, 0, 0, 1], handle.port()));
    info!("inner port {inner}: the SDK's server, reached through the gate");
    let public = tokio::net::TcpListener::bind((args.view_host.as_str(), args.view_port))
        .await
        .with_context(|| format!("listening on {}:{}", args.view_host, args.view_port))?;
    let url = door.url(&args.view_host, public.local_addr()?.port());
    let rejects = Arc::new(RejectLog::new());
    let gate = Arc::new(Gate {
        door,
        inner,
        challenges,
        rejects: rejects.clone(),
    });
    let gate_task = tokio::spawn(gate::serve(public, gate, shutdown.clone()));
    // The one place the token is shown: the operator needs it (logs are 0600 in 0700).
    info!(
        run = keys.run(),
        commands = args.commands,
        "live view: {url} (Foxglove app: {})",
        foxglove::AppUrl::new().with_websocket(&url)
    );
    for link in app_links(&args.allow_origin, &url) {
        info!("live view in a self-hosted app: {link}");
    }
    if let Some(f) = &args.url_file {
        gate::write_private(f, &format!("{url}\n"), true)?;
    }
    if let Some(f) = &args.layout_file {
        let l = layout::layout(world.bounds, &args.click_topic, args.commands);
        let text = serde_json::to_string_pretty(&l).context("the layout")?;
        gate::write_private(f, &format!("{text}\n"), true)?;
        info!("layout for this world: {}", f.display());
    }

    // The callbacks only keep the latest payload: decoding and drawing happen below,
    // and whatever arrives meanwhile replaces what was not drawn yet.
    let (poses_tx, mut poses_rx) = watch::channel::<Option<ZBytes>>(None);
    let (metrics_tx, mut metrics_rx) = watch::channel::<Option<ZBytes>>(None);
    let _poses_sub = session
        .declare_subscriber(keys.telemetry_poses())
        .callback(move |s| {
            poses_tx.send_replace(Some(s.payload().clone()));
        })
        .await
        .map_err(|e| anyhow!("subscribing to telemetry/poses: {e}"))?;
    let _metrics_sub = session
        .declare_subscriber(keys.telemetry_metrics())
        .callback(move |s| {
            metrics_tx.send_replace(Some(s.payload().clone()));
        })
        .await
        .map_err(|e| anyhow!("subscribing to telemetry/metrics: {e}"))?;

    // Events are rare and each one counts: queued, not replaced, up to EVENT_QUEUE.
    let (events_tx, mut events_rx) = mpsc::channel::<ZBytes>(EVENT_QUEUE);
    let dropped = rejects.clone();
    let _events_sub = session
        .declare_subscriber(keys.telemetry_events())
        .callback(move |s| {
            if events_tx.try_send(s.payload().clone()).is_err() {
                dropped.reject("events", "queue_full", &"the viewer is behind");
            }
        })
        .await
        .map_err(|e| anyhow!("subscribing to telemetry/events: {e}"))?;

    let mut scene_state = Scene::new(facts);
    let mut world_every = tokio::time::interval(WORLD_EVERY);
    let mut stats = tokio::time::interval(STATS_EVERY);
    stats.tick().await;
    loop {
        tokio::select! {
            _ = shutdown.recv() => break,
            r = poses_rx.changed() => {
                if r.is_err() { break; }
                let p = poses_rx.borrow_and_update().clone();
                if let Some(p) = p {
                    match decode_payload::<TelemetryPoses>(&p) {
                        Ok(m) => {
                            if let Some(w) = world_at(&mut sim, m.tick, world.bounds) {
                                world = w;
                                send_world(&ch, &world);
                            }
                            let f = scene_state.frame(&m);
                            ch.robots.log(&f.robots);
                            ch.ranges.log(&f.ranges);
                            ch.links.log(&f.links);
                            counts.poses.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(e) => rejects.reject("poses", e.kind(), &e),
                    }
                }
            }
            r = metrics_rx.changed() => {
                if r.is_err() { break; }
                let p = metrics_rx.borrow_and_update().clone();
                if let Some(p) = p {
                    match metrics_json(&p, &fields) {
                        Ok(json) => {
                            ch.metrics.log(json.as_bytes());
                            counts.metrics.fetch_add(1, Ordering::Relaxed);
                        }
                        Err((kind, why)) => rejects.reject("metrics", kind, &why),
                    }
                }
            }
            p = events_rx.recv() => {
                let Some(p) = p else { break };
                match decode_payload::<TelemetryEvent>(&p) {
                    Ok(e) => {
                        if let Some(w) = world_at(&mut sim, e.tick, world.bounds) {
                            world = w;
                            send_world(&ch, &world);
                        }
                        ch.events.log(&scene::event(&e));
                        counts.events.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(e) => rejects.reject("events", e.kind(), &e),
                }
            }
            _ = world_due.notified() => send_world(&ch, &world),
            _ = world_every.tick() => send_world(&ch, &world),
            _ = stats.tick() => info!(
                poses = counts.poses.load(Ordering::Relaxed),
                metrics = counts.metrics.load(Ordering::Relaxed),
                events = counts.events.load(Ordering::Relaxed),
                commands = counts.commands.load(Ordering::Relaxed),
                ungated = counts.ungated.load(Ordering::Relaxed),
                rejected = rejects.total(),
                clients = handle.client_count(),
                "viewer"
            ),
        }
    }
    gate_task.abort();
    handle.stop().wait().await;
    let _ = session.close().await;
    Ok(())
}

fn send_world(ch: &Channels, w: &World) {
    ch.world.log(&scene::world(0.0, w.bounds, &w.shapes));
    if let Some(g) = &w.terrain {
        ch.terrain.log(g);
    }
}

/// A `telemetry/metrics` payload as the recording's `/metrics` message: an object of
/// metrics.csv's columns. Errors name their kind for the reject log.
fn metrics_json(p: &ZBytes, fields: &[&str]) -> Result<String, (&'static str, String)> {
    let bytes = payload_within(p, MAX_MESSAGE_BYTES).map_err(|e| (e.kind(), e.to_string()))?;
    let text = std::str::from_utf8(&bytes).map_err(|e| ("malformed", e.to_string()))?;
    let m = MetricsSample::from_json(text).map_err(|e| ("malformed", e.to_string()))?;
    let obj: Map<String, Value> = fields
        .iter()
        .zip(from_sim::metric_values(&m))
        .map(|(k, v)| (k.to_string(), Value::from(v)))
        .collect();
    Ok(Value::Object(obj).to_string())
}

/// The server info's metadata: [`ROS_DISTRO`] when the view takes clicks, nothing
/// otherwise (without `clientPublish` the apps offer no Publish tool anyway).
pub fn server_metadata(commands: bool) -> std::collections::HashMap<String, String> {
    let mut m = std::collections::HashMap::new();
    if commands {
        m.insert("ROS_DISTRO".to_string(), ROS_DISTRO.to_string());
    }
    m
}

/// `text` percent-encoded but for RFC 3986's unreserved characters, as a query value.
fn query_value(text: &str) -> String {
    text.bytes()
        .map(|b| {
            if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
                char::from(b).to_string()
            } else {
                format!("%{b:02X}")
            }
        })
        .collect()
}

/// The link that opens the view at each web origin of `origins` (a self-hosted Foxglove
/// or Lichtblick: both take `?ds=foxglove-websocket&ds.url=…`, as app.foxglove.dev does).
/// `file://` and `null` are no place a link can open.
pub fn app_links(origins: &[String], url: &str) -> Vec<String> {
    origins
        .iter()
        .map(|o| o.trim().trim_end_matches('/'))
        .filter(|o| o.starts_with("http://") || o.starts_with("https://"))
        .map(|o| format!("{o}/?ds=foxglove-websocket&ds.url={}", query_value(url)))
        .collect()
}

/// The bus role the viewer needs.
pub fn role(commands: bool) -> fluidswarm_protocol::Role {
    if commands {
        fluidswarm_protocol::Role::Console
    } else {
        fluidswarm_protocol::Role::Viewer
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_become_the_recordings_object_and_garbage_is_refused_by_kind() {
        let fields = from_sim::metric_fields();
        let m = MetricsSample {
            t: 1.5,
            robots: 6,
            coverage_m2: 2.25,
            ..Default::default()
        };
        let json = metrics_json(&ZBytes::from(m.to_json()), &fields).expect("metrics");
        let v: Value = serde_json::from_str(&json).expect("json");
        assert_eq!(
            (v["t"].as_f64(), v["robots"].as_f64()),
            (Some(1.5), Some(6.0))
        );
        assert_eq!(v.as_object().map(|o| o.len()), Some(fields.len()));
        for (bad, kind) in [
            (ZBytes::from(vec![0xff, 0xfe]), "malformed"),
            (ZBytes::from("{\"t\": \"x\"}"), "malformed"),
            (ZBytes::from(vec![b' '; MAX_MESSAGE_BYTES + 1]), "too_large"),
        ] {
            assert_eq!(metrics_json(&bad, &fields).map_err(|e| e.0), Err(kind));
        }
    }

    #[test]
    fn obstacles_added_and_removed_by_events_are_drawn_when_the_run_reaches_them() {
        // An obstacle added at t = 1 s (tick 20), the scenario's disc removed at 2 s (40).
        let text = "name = \"w\"\nduration = 5.0\ndt = 0.05\n\
                    [world]\nbounds = [0.0, 0.0, 10.0, 8.0]\n\
                    [[world.obstacles]]\nshape = \"circle\"\ncenter = [5.0, 4.0]\nradius = 1.0\n\
                    [robots]\ncount = 1\nplacement = { kind = \"list\", points = [[1.0, 1.0]] }\n\
                    [[events]]\nt = 1.0\naction = \"add_obstacle\"\n\
                    obstacle = { shape = \"segment\", from = [2.0, 6.0], to = [8.0, 6.0] }\n\
                    [[events]]\nt = 2.0\naction = \"remove_obstacle\"\nobstacle = 0\n";
        let scenario = Scenario::from_toml_str(text, std::path::Path::new("."), "w.toml", &[])
            .expect("scenario");
        let mut sim = Sim::new(&scenario).expect("sim");
        let bounds = [0.0, 0.0, 10.0, 8.0];
        let start = World::of(&sim, bounds);
        assert_eq!(start.shapes.len(), 1, "the scenario's disc");
        let names = |w: &World| -> Vec<String> {
            scene::world(0.0, w.bounds, &w.shapes)
                .entities
                .iter()
                .map(|e| e.id.clone())
                .collect()
        };
        assert!(world_at(&mut sim, 19, bounds).is_none(), "before the event");
        let added = world_at(&mut sim, 25, bounds).expect("the added wall");
        assert_eq!(added.shapes.len(), 2);
        assert!(matches!(added.shapes[1], Shape::Segment { .. }));
        assert_eq!(names(&added), ["bounds", "obstacle/0", "obstacle/1"]);
        assert!(world_at(&mut sim, 25, bounds).is_none(), "applied once");
        // Both due by the time a late message arrives: applied together, in order.
        let mut late = Sim::new(&scenario).expect("sim");
        let both = world_at(&mut late, 100, bounds).expect("both events");
        assert_eq!(both.shapes.len(), 1);
        assert!(
            matches!(both.shapes[0], Shape::Segment { .. }),
            "the disc went"
        );
        let removed = world_at(&mut sim, 40, bounds).expect("the disc removed");
        assert_eq!(names(&removed), ["bounds", "obstacle/0"]);
    }

    #[test]
    fn ros_distro_is_claimed_only_where_clicks_are_taken_and_names_ros_2() {
        let with = server_metadata(true);
        // Lichtblick/Foxglove Studio: melodic and noetic are ROS 1, anything else ROS 2.
        let distro = with.get("ROS_DISTRO").map(String::as_str);
        assert!(distro.is_some_and(|d| !d.is_empty() && !["melodic", "noetic"].contains(&d)));
        assert!(
            server_metadata(false).is_empty(),
            "no ROS profile without --commands"
        );
    }

    #[test]
    fn a_self_hosted_app_gets_a_link_like_foxgloves_and_a_local_file_none() {
        let url = "ws://127.0.0.1:8765/?token=0a1b";
        let links = app_links(
            &[
                "http://127.0.0.1:8080/".into(),
                "file://".into(),
                "null".into(),
                "https://lichtblick.example.org".into(),
            ],
            url,
        );
        let encoded = "ws%3A%2F%2F127.0.0.1%3A8765%2F%3Ftoken%3D0a1b";
        assert_eq!(
            links,
            [
                format!("http://127.0.0.1:8080/?ds=foxglove-websocket&ds.url={encoded}"),
                format!("https://lichtblick.example.org/?ds=foxglove-websocket&ds.url={encoded}"),
            ]
        );
        // The same encoding as the SDK's own link to app.foxglove.dev.
        let sdk = foxglove::AppUrl::new().with_websocket(url).to_string();
        assert!(sdk.ends_with(&format!("ds.url={encoded}")), "{sdk}");
        assert!(app_links(&[], url).is_empty());
    }

    #[test]
    fn poses_that_do_not_decode_are_refused_not_drawn() {
        let mut m = TelemetryPoses::new(1, 0.0, Vec::new(), Vec::new());
        m.time = f64::NAN;
        let bad = ZBytes::from(fluidswarm_protocol::encode(&m));
        assert_eq!(
            decode_payload::<TelemetryPoses>(&bad).map_err(|e| e.kind()),
            Err("invalid")
        );
        let junk = ZBytes::from(vec![4u8, 0xff, 0xff, 0xff]);
        assert!(decode_payload::<TelemetryPoses>(&junk).is_err());
    }

    #[test]
    fn an_event_is_served_as_the_recordings_log_line_and_garbage_is_refused() {
        use fluidswarm_protocol::EventLevel;
        let e = TelemetryEvent::new(40, 2.0, EventLevel::Info, "radio", "radio: loss 0.05");
        let got = decode_payload::<TelemetryEvent>(&ZBytes::from(fluidswarm_protocol::encode(&e)))
            .expect("decodes");
        let log = scene::event(&got);
        assert_eq!(
            (log.name.as_str(), log.message.as_str()),
            ("radio", "radio: loss 0.05")
        );
        assert_eq!(log.level, fluidswarm_record::mcap::Level::Info as i32);
        assert_eq!(log.timestamp, Some(scene::stamp(2.0)));
        let mut bad = e;
        bad.time = -1.0;
        let bad = ZBytes::from(fluidswarm_protocol::encode(&bad));
        assert_eq!(
            decode_payload::<TelemetryEvent>(&bad).map_err(|e| e.kind()),
            Err("invalid")
        );
    }
}
