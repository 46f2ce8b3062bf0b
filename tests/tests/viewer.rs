//! The live Foxglove view from a client nobody here wrote: `@foxglove/ws-protocol`'s
//! `FoxgloveClient` over the `ws` package (tests/node/view_client.mjs) connects to the
//! viewer of a realtime `swarm-launch run --view --commands` with the URL the viewer
//! wrote (token included), receives the scene and the scenario's timed events on
//! `/events` (`telemetry/events`) with the obstacle one of them adds drawn at once, and
//! clicks: an append to a route the CCL does not
//! have (the CCL refuses), a point that becomes the route (the CCL's status shows it and
//! the swarm turns toward it), a point outside the world (the viewer refuses), and an
//! unknown parameter (the CCL refuses).
//!
//! In the same run, the view's gate: handshakes without the token, with a wrong one, or
//! from another site's page that offers none of our subprotocols are refused with HTTP
//! 403 beside the same handshakes with the token (none or Foxglove's origin) accepted; a
//! page refused for its origin or token hears why in the protocol (an error status, then
//! close code 1008), beside the same page let in; a client on the SDK server's inner port
//! (from the viewer's log) is challenged, cannot answer, and has its click and
//! `setParameters` (max_speed 0.001, then 1e308) refused with the CCL's route, speed and
//! version unchanged. Then a page of a self-hosted app (`run --allow-origin`) that offers
//! only `foxglove.websocket.v1`, as Foxglove Studio 1.48 does, publishes what the apps'
//! 3D panel publishes once the server info names a `ROS_DISTRO` (JSON
//! `geometry_msgs/PointStamped` in frame `world`), and the route and version move; one
//! offering an unknown subprotocol is refused.
//!
//! A second test does a user's steps in a real browser: Foxglove Studio 1.48 (npm's
//! `@foxglove/studio-base` bundle, tests/node/studio/) in headless Chromium, driven by
//! playwright-core (tests/node/studio_app.mjs); see its own comment.
//!
//! `tests/setup` installs the packages (`npm ci --prefix tests/node`) and, as root,
//! Debian's chromium; without node, them or Chromium the tests fail, saying so.

use std::io::{Read, Write};
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use fluidswarm_protocol::{decode, Keys, TelemetryPoses};
use fluidswarm_tests::{
    bin, client_config, corridor, free_port, launch_args, listening, output_within, pids_with,
    require_tool, scratch, serial, sim_time, start_swarm, workspace, Csv, Procs, COMMAND_TIMEOUT,
};
use serde_json::Value;

/// Where the click goes: above the block, which the scenario pushes along +x.
const TARGET: [f64; 2] = [3.5, 7.5];
/// Sim time of the scenario's event [s]: after the client connected (at t ≥ 1 s).
const EVENT_T: f64 = 4.0;
/// Where the client on the inner port clicks, and then the gated one: away from TARGET.
const DETOUR: [f64; 2] = [11.0, 2.0];
/// A self-hosted app's origin, let in with `run --allow-origin`.
const SELF_HOSTED: &str = "http://127.0.0.1:8080";
/// What the viewer tells a client that did not come through its gate.
const NOT_GATED: &str = "did not come through the live view's gate";

fn node_ready() -> bool {
    let pkg = workspace().join("tests/node/node_modules/@foxglove/ws-protocol");
    pkg.is_dir()
        && Command::new("node")
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
}

/// Whether `v` holds the point `p` anywhere (as `[x, y]`).
fn holds_point(v: &Value, p: [f64; 2]) -> bool {
    match v {
        Value::Array(a) => {
            let is_p = a.len() == 2 && a[0].as_f64() == Some(p[0]) && a[1].as_f64() == Some(p[1]);
            is_p || a.iter().any(|x| holds_point(x, p))
        }
        Value::Object(o) => o.values().any(|x| holds_point(x, p)),
        _ => false,
    }
}

/// The HTTP status and body the view's port answers a WebSocket handshake for `path`
/// offering `protocol` (as a page of `origin` when given); within 10 s.
fn handshake(port: u16, path: &str, origin: Option<&str>, protocol: &str) -> (u16, String) {
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).expect("the view's port");
    s.set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    let origin = origin
        .map(|o| format!("Origin: {o}\r\n"))
        .unwrap_or_default();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n\
         Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
         Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {protocol}\r\n{origin}\r\n"
    )
    .expect("request");
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    // The head, then as much body as it announces (an accepted one announces none).
    let (head, body_len) = loop {
        let n = s.read(&mut buf).unwrap_or(0);
        assert!(n > 0, "the view closed before answering: {got:?}");
        got.extend_from_slice(&buf[..n]);
        if let Some(end) = got.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&got[..end]).to_ascii_lowercase();
            let len = head
                .lines()
                .find_map(|l| l.strip_prefix("content-length:"))
                .and_then(|v| v.trim().parse::<usize>().ok())
                .unwrap_or(0);
            break (end + 4, len);
        }
    };
    while got.len() < head + body_len {
        let n = s.read(&mut buf).unwrap_or(0);
        assert!(n > 0, "the body was cut short: {got:?}");
        got.extend_from_slice(&buf[..n]);
    }
    let text = String::from_utf8_lossy(&got[..head]).into_owned();
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = String::from_utf8_lossy(&got[head..head + body_len]).into_owned();
    (status, body)
}

/// The CCL's answer to `status`, through the console's credentials.
fn ccl_status(run: &str, endpoint: &str, console: &Path) -> Value {
    let o = output_within(
        Command::new(bin("ccl-operator")).args([
            "send",
            r#"{"cmd":"status"}"#,
            "--run",
            run,
            "--connect",
            endpoint,
            "--zenoh-config",
            &console.display().to_string(),
        ]),
        COMMAND_TIMEOUT,
    );
    serde_json::from_slice(&o.stdout).unwrap_or(Value::Null)
}

/// tests/node/view_client.mjs with `args`, at most 60 s; its one JSON line.
fn node_client(args: &[String]) -> Value {
    let (ok, seen) = node_offering(None, args);
    assert!(ok, "node {args:?}: {seen}");
    seen
}

/// The same, offering only `protocols` (comma-separated) when given: whether it
/// connected, and its JSON line (with `error` when it did not).
fn node_offering(protocols: Option<&str>, args: &[String]) -> (bool, Value) {
    let script = workspace().join("tests/node/view_client.mjs");
    let mut cmd = Command::new("node");
    cmd.arg(&script).args(args);
    if let Some(p) = protocols {
        cmd.env("VIEW_SUBPROTOCOLS", p);
    }
    let o = output_within(&mut cmd, Duration::from_secs(60));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let seen = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| {
        panic!(
            "node {args:?}: not one JSON line ({e}): {stdout}\n{}",
            String::from_utf8_lossy(&o.stderr)
        )
    });
    (o.status.success(), seen)
}

/// Whether a status of `level` (0 info, 2 error) holding `text` is among `seen`'s.
fn has_status(seen: &Value, level: u64, text: &str) -> bool {
    seen["statuses"].as_array().is_some_and(|a| {
        a.iter().any(|s| {
            s["level"].as_u64() == Some(level)
                && s["message"].as_str().is_some_and(|m| m.contains(text))
        })
    })
}

/// utime + stime of `pid` [clock ticks].
fn cpu_ticks(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name, which is in parentheses and may hold spaces.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split(' ').collect();
    Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
}

/// Cosine between the swarm's mean velocity and the direction from its centroid to
/// `target`, at each time of poses.csv (t, id, x, y, vx, vy).
fn heading_to(poses: &Path, target: [f64; 2]) -> Vec<(f64, f64)> {
    let csv = Csv::read(poses);
    let mut acc: Vec<(f64, [f64; 4], f64)> = Vec::new();
    for r in &csv.rows {
        if acc.last().is_none_or(|l| l.0 != r[0]) {
            acc.push((r[0], [0.0; 4], 0.0));
        }
        if let Some(l) = acc.last_mut() {
            for k in 0..4 {
                l.1[k] += r[2 + k];
            }
            l.2 += 1.0;
        }
    }
    acc.into_iter()
        .filter_map(|(t, s, n)| {
            let (cx, cy, vx, vy) = (s[0] / n, s[1] / n, s[2] / n, s[3] / n);
            let (dx, dy) = (target[0] - cx, target[1] - cy);
            let norm = vx.hypot(vy) * dx.hypot(dy);
            (norm > 1e-9).then(|| (t, (vx * dx + vy * dy) / norm))
        })
        .collect()
}

/// `swarm-launch run SCENARIO --view --commands --allow-origin ORIGIN` in real time with
/// 6 robots for `duration` s into `dir/run`, logging to `dir/launch.log`; returns once
/// the run has ticked 1 s, its view listens on `view_port` and `view.url` is written
/// whole (at most 60 s).
fn start_view_run(
    dir: &Path,
    scenario: &Path,
    run: &str,
    endpoint: &str,
    view_port: u16,
    origin: &str,
    duration: u32,
) -> Procs {
    let out = dir.join("run");
    let duration = format!("duration={duration}");
    let args = launch_args(
        scenario,
        &out,
        &[
            "--no-report",
            "--listen",
            endpoint,
            "--run",
            run,
            "--view",
            "--commands",
            "--view-port",
            &view_port.to_string(),
            "--allow-origin",
            origin,
        ],
        &["clock=\"realtime\"", "robots.count=6", &duration],
    );
    let mut procs = Procs::default();
    procs.spawn(
        "swarm-launch",
        &bin("swarm-launch"),
        &args,
        &dir.join("launch.log"),
    );
    let metrics = out.join("metrics.csv");
    let url_written =
        || std::fs::read_to_string(out.join("view.url")).is_ok_and(|u| u.ends_with('\n'));
    let deadline = Instant::now() + Duration::from_secs(60);
    while sim_time(&metrics) < 1.0 || !listening(view_port) || !url_written() {
        assert!(
            Instant::now() < deadline,
            "the run or its view never got under way: {}",
            std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    procs
}

#[test]
fn a_foxglove_client_sees_the_swarm_and_its_clicks_steer_it_through_the_ccl() {
    require_tool(
        node_ready(),
        "node or tests/node's packages",
        "npm ci --prefix tests/node (node from Debian's nodejs)",
    );
    let _serial = serial();
    let dir = scratch("viewer");
    let out = dir.join("run");
    let run = format!("view{}", std::process::id());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let view_port = free_port();
    // A radio event that changes nothing the swarm does, while the client listens.
    let base = std::fs::read_to_string(corridor()).expect("corridor.toml");
    let scenario = dir.join("scenario.toml");
    // In the same tick, a post added in the far corner, out of the swarm's way.
    std::fs::write(
        &scenario,
        format!(
            "{base}\n[[events]]\nt = {EVENT_T}\naction = \"radio\"\nloss = 0.0\n\
             [[events]]\nt = {EVENT_T}\naction = \"add_obstacle\"\n\
             obstacle = {{ shape = \"circle\", center = [13.6, 0.4], radius = 0.1 }}\n"
        ),
    )
    .expect("scenario");
    let mut procs = start_view_run(&dir, &scenario, &run, &endpoint, view_port, SELF_HOSTED, 22);
    let metrics = out.join("metrics.csv");
    let url_file = out.join("view.url");
    let url_of = || std::fs::read_to_string(&url_file).ok();
    let url = url_of().unwrap_or_default().trim().to_string();
    let prefix = format!("ws://127.0.0.1:{view_port}/?token=");
    let token = url.strip_prefix(&prefix).unwrap_or_default().to_string();
    assert!(token.len() >= 32, "{url} is not {prefix}<token>");
    let mode = std::fs::metadata(&url_file).map(|m| m.permissions().mode() & 0o777);
    assert_eq!(mode.ok(), Some(0o600), "view.url is its owner's only");
    // The SDK server's own port, from the viewer's log.
    let view_log = std::fs::read_to_string(out.join("logs/viewer.log")).unwrap_or_default();
    let inner_port: u16 = view_log
        .split("inner port 127.0.0.1:")
        .nth(1)
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next()?.parse().ok())
        .unwrap_or_else(|| panic!("no inner port in the viewer's log: {view_log}"));
    assert_ne!(inner_port, view_port);
    let viewer_pid = pids_with("swarm-launch view")
        .into_iter()
        .find(|&p| {
            std::fs::read(format!("/proc/{p}/cmdline"))
                .is_ok_and(|c| String::from_utf8_lossy(&c).contains(&run))
        })
        .expect("the viewer process");
    let cpu_before = cpu_ticks(viewer_pid);
    let t_before = sim_time(&metrics);
    let started = Instant::now();
    let script = workspace().join("tests/node/view_client.mjs");
    // At most 60 s; a client still running then fails the test with its output.
    let o = output_within(
        Command::new("node")
            .arg(&script)
            .arg("tour")
            .arg(&url)
            .arg(TARGET[0].to_string())
            .arg(TARGET[1].to_string())
            .arg("3"),
        Duration::from_secs(60),
    );
    let wall = started.elapsed().as_secs_f64();
    let t_click = sim_time(&metrics);
    let cpu = cpu_before
        .zip(cpu_ticks(viewer_pid))
        .map(|(a, b)| (b - a) as f64 / 100.0 / wall);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "node: {stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let seen: Value = serde_json::from_str(stdout.trim()).expect("one JSON line");
    eprintln!("the client saw: {seen}");
    eprintln!("viewer CPU while the client was connected: {cpu:?} of one core");

    // The scene and the metrics arrived, on the recording's topics.
    assert_eq!(seen["server"], "fluidswarm-viewer", "{seen}");
    for topic in [
        "/swarm/robots",
        "/swarm/ranges",
        "/swarm/links",
        "/world/obstacles",
        "/metrics",
        "/events",
    ] {
        assert!(
            seen["topics"]
                .as_array()
                .is_some_and(|t| t.iter().any(|x| x == topic)),
            "{topic} not advertised: {seen}"
        );
    }
    let robots_hz = seen["rate_hz"]["/swarm/robots"].as_f64().unwrap_or(0.0);
    assert!(robots_hz >= 5.0, "scene at {robots_hz} Hz: {seen}");
    assert!(
        seen["counts"]["/world/obstacles"].as_u64() >= Some(1),
        "{seen}"
    );
    assert!(seen["counts"]["/metrics"].as_u64() >= Some(1), "{seen}");
    assert_eq!(seen["metrics_last"]["robots"], 6, "{seen}");
    // The scenario's event, live, as the recording's Log line (level 2 = info).
    let event = &seen["events"][0];
    assert_eq!(event["schema"], "foxglove.Log", "{seen}");
    assert_eq!(event["log"]["name"], "radio", "{seen}");
    assert_eq!(event["log"]["level"], 2, "{seen}");
    // The values in force, not Rust's Option (it once read `loss Some(0.0)`).
    let radio = event["log"]["message"].as_str().unwrap_or_default();
    assert!(
        radio.starts_with("radio: loss 0, latency ") && radio.ends_with(" m"),
        "{seen}"
    );
    assert!(
        !radio.contains("Some") && !radio.contains("None"),
        "{radio}"
    );
    // The scenario's disc, then the post the event added, drawn live.
    assert_eq!(
        seen["obstacle_sets"],
        serde_json::json!(["obstacle/0", "obstacle/0,obstacle/1"]),
        "{seen}"
    );
    // The layout written for this world: its camera on the bounds' centre, +y up.
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("view-layout.json")).expect("view-layout.json"),
    )
    .expect("a layout");
    let camera = &layout["configById"]["3D!swarm"]["cameraState"];
    assert_eq!(
        camera["targetOffset"],
        serde_json::json!([7.0, 4.0, 0]),
        "{camera}"
    );
    assert_eq!(camera["thetaOffset"], 0, "{camera}");
    let statuses = seen["statuses"].as_array().cloned().unwrap_or_default();
    let has = |level: u64, text: &str| {
        statuses.iter().any(|s| {
            s["level"].as_u64() == Some(level)
                && s["message"].as_str().is_some_and(|m| m.contains(text))
        })
    };
    // Level 0 info, 2 error (the protocol's StatusLevel).
    assert!(has(2, "cannot append"), "the CCL's refusal: {seen}");
    assert!(has(0, "waypoint route"), "the accepted click: {seen}");
    assert!(has(2, "outside the world"), "the viewer's refusal: {seen}");
    assert!(has(2, "unknown parameter"), "the refused set: {seen}");
    assert!(
        seen["parameters"]
            .as_array()
            .is_some_and(|p| p.iter().any(|x| x == "fluid.gas_constant")),
        "{seen}"
    );

    // The CCL's own status names the clicked route.
    let console = out.join("access/console.json5");
    let status = ccl_status(&run, &endpoint, &console);
    assert!(
        holds_point(&status["guidance"], TARGET),
        "the status does not show the route to {TARGET:?}: {status}"
    );

    // The gate's handshake: each refusal beside the same request let in.
    let right = format!("/?token={token}");
    let wrong = format!("/?token={}", "0".repeat(token.len()));
    let app = Some("https://app.foxglove.dev");
    let evil = Some("http://evil.example.com");
    // A page offering none of our subprotocols could not read our words: HTTP for it.
    let sdk = "foxglove.sdk.v1";
    for (path, origin, protocol, code, why) in [
        (right.as_str(), None, sdk, 101, ""),
        (right.as_str(), app, sdk, 101, ""),
        (right.as_str(), Some(SELF_HOSTED), sdk, 101, ""),
        ("/", None, sdk, 403, "has no token"),
        (wrong.as_str(), None, sdk, 403, "wrong token"),
        (wrong.as_str(), app, "chat", 403, "wrong token"),
        (
            right.as_str(),
            evil,
            "chat",
            403,
            "evil.example.com may not connect",
        ),
        (
            right.as_str(),
            None,
            "chat",
            400,
            "offer one of the subprotocols",
        ),
    ] {
        let (got, body) = handshake(view_port, path, origin, protocol);
        assert_eq!(got, code, "{path} as {origin:?} ({protocol}): {body}");
        assert!(body.contains(why), "{path} as {origin:?}: {body}");
    }
    // What an app's page is told instead: an error status (the app's Alerts), then
    // close code 1008; nothing of the swarm.
    let pt = |p: [f64; 2]| [p[0].to_string(), p[1].to_string()];
    let [dx, dy] = pt(DETOUR);
    let app_page = |url: &str, origin: &str| {
        node_client(&[
            "app".into(),
            url.to_string(),
            dx.clone(),
            dy.clone(),
            origin.into(),
        ])
    };
    let wrong_url = format!("ws://127.0.0.1:{view_port}{wrong}");
    for (page, origin, why) in [
        (
            app_page(&url, "http://127.0.0.1:8081"),
            "http://127.0.0.1:8081",
            "start the view with --allow-origin http://127.0.0.1:8081",
        ),
        (
            app_page(&wrong_url, "https://app.foxglove.dev"),
            "https://app.foxglove.dev",
            "the URL has a wrong token",
        ),
    ] {
        eprintln!("a refused page of {origin} saw: {page}");
        assert_eq!(page["closed"]["code"], 1008, "{page}");
        assert!(has_status(&page, 2, why), "{page}");
        assert_eq!(page["server"], "fluidswarm live view (refused)", "{page}");
        assert_eq!(page["topics"], serde_json::json!([]), "{page}");
        assert!(!has_status(&page, 0, "waypoint"), "{page}");
    }

    // A client on the inner port: challenged, it cannot answer through the gate, and
    // nothing it asks is done.
    let (speed, version) = (
        status["global"]["max_speed"].clone(),
        status["version"].clone(),
    );
    assert!(
        speed.as_f64().is_some() && version.as_u64().is_some(),
        "{status}"
    );
    let inner_url = format!("ws://127.0.0.1:{inner_port}/");
    let bypass = node_client(&[
        "steer".into(),
        inner_url,
        dx.clone(),
        dy.clone(),
        "-".into(),
        "fluid.max_speed=0.001".into(),
        "fluid.max_speed=1e308".into(),
    ]);
    eprintln!("the client on the inner port saw: {bypass}");
    let challenged = bypass["statuses"].as_array().is_some_and(|a| {
        a.iter().any(|s| {
            s["id"]
                .as_str()
                .is_some_and(|i| i.starts_with("fluidswarm.view.gate/"))
        })
    });
    assert!(challenged, "it was sent its challenge: {bypass}");
    let refusals = bypass["statuses"].as_array().map_or(0, |a| {
        a.iter()
            .filter(|s| {
                s["level"] == 2 && s["message"].as_str().is_some_and(|m| m.contains(NOT_GATED))
            })
            .count()
    });
    assert_eq!(refusals, 4, "click, two sets and a get refused: {bypass}");
    assert!(!has_status(&bypass, 0, "waypoint"), "{bypass}");
    for id in ["set0", "set1", "get"] {
        assert_eq!(
            bypass["answers"][id],
            serde_json::json!([]),
            "{id}: {bypass}"
        );
    }
    let after = ccl_status(&run, &endpoint, &console);
    assert!(
        holds_point(&after["guidance"], TARGET) && !holds_point(&after["guidance"], DETOUR),
        "the route moved: {after}"
    );
    assert_eq!(after["global"]["max_speed"], speed, "{after}");
    assert_eq!(after["version"], version, "{after}");
    let warned = std::fs::read_to_string(out.join("logs/viewer.log"))
        .unwrap_or_default()
        .matches("refused a command")
        .count();
    assert_eq!(warned, 1, "one line for the client's four refusals");

    // A client offering a subprotocol we do not speak is refused (400) ...
    let (connected, unknown) = node_offering(
        Some("foxglove.websocket.v2"),
        &[
            "app".into(),
            url.clone(),
            dx.clone(),
            dy.clone(),
            SELF_HOSTED.into(),
        ],
    );
    assert!(!connected, "{unknown}");
    assert!(
        unknown["error"].as_str().is_some_and(|e| e.contains("400")),
        "{unknown}"
    );
    // ... and the same click from the self-hosted app's page, offering only the spec's
    // name, as the apps' 3D panel publishes it, is carried out.
    let t_detour = sim_time(&metrics);
    let (connected, gated) = node_offering(
        Some("foxglove.websocket.v1"),
        &["app".into(), url.clone(), dx, dy, SELF_HOSTED.into()],
    );
    eprintln!("the self-hosted app's page saw: {gated}");
    assert!(connected, "{gated}");
    assert_eq!(gated["protocol"], "foxglove.websocket.v1", "{gated}");
    assert!(gated["closed"].is_null(), "{gated}");
    assert_eq!(
        gated["publish_offered"], true,
        "ROS_DISTRO and clientPublish: {gated}"
    );
    assert!(
        gated["metadata"]["ROS_DISTRO"]
            .as_str()
            .is_some_and(|d| !d.is_empty()),
        "{gated}"
    );
    assert_eq!(gated["encoding"], "json", "{gated}");
    assert_eq!(gated["published"]["header"]["frame_id"], "world", "{gated}");
    assert!(has_status(&gated, 0, "waypoint route (11, 2)"), "{gated}");
    assert!(!has_status(&gated, 2, NOT_GATED), "{gated}");
    assert!(
        gated["answers"]["get"]
            .as_array()
            .is_some_and(|p| !p.is_empty()),
        "the parameters, read through the gate: {gated}"
    );
    let moved = ccl_status(&run, &endpoint, &console);
    assert!(holds_point(&moved["guidance"], DETOUR), "{moved}");
    assert!(
        moved["version"].as_u64() > version.as_u64(),
        "the version moved: {moved}"
    );

    let end = procs.wait("swarm-launch", Duration::from_secs(90));
    assert!(
        end.is_some_and(|s| s.success()),
        "swarm-launch: {end:?}\n{}",
        std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default()
    );
    assert!(
        pids_with(&run).is_empty(),
        "processes of the run left behind: {:?}",
        pids_with(&run)
    );

    // Before the click the swarm went along +x; from a second after it, toward the point.
    let h = heading_to(&out.join("poses.csv"), TARGET);
    let before: Vec<f64> = h
        .iter()
        .filter(|(t, _)| *t <= t_before)
        .map(|x| x.1)
        .collect();
    let after: Vec<f64> = h
        .iter()
        .filter(|(t, _)| *t >= t_click + 1.0 && *t < t_detour)
        .map(|x| x.1)
        .collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    eprintln!(
        "heading toward {TARGET:?}: cos {:.2} before (t ≤ {t_before:.1} s), {:.2} after ({:.1} ≤ t < {t_detour:.1} s)",
        mean(&before),
        mean(&after),
        t_click + 1.0
    );
    assert!(
        !before.is_empty(),
        "no poses before the click (t ≤ {t_before:.1} s): {h:?}"
    );
    assert!(!after.is_empty(), "no poses after the click: {h:?}");
    assert!(mean(&before) < 0.5, "already heading there: {h:?}");
    assert!(mean(&after) > 0.7, "did not turn toward the point: {h:?}");
}

/// A lockstep run ticks far faster than a screen needs: world-sim sends its poses at most
/// 20 times a second of wall time, each one valid and complete.
#[test]
fn a_fast_lockstep_run_sends_poses_at_most_twenty_times_a_second() {
    let _serial = serial();
    let dir = scratch("poses-rate");
    let (procs, run, endpoint) =
        start_swarm(&corridor(), &dir, 4, &["duration=300", "robots.count=4"]);
    let keys = Keys::new(&run).expect("run name");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let got: Vec<(Instant, TelemetryPoses)> = runtime.block_on(async {
        let config = client_config(&endpoint);
        let session = zenoh::open(config).await.expect("test session");
        let sub = session
            .declare_subscriber(keys.telemetry_poses())
            .await
            .expect("subscriber");
        let mut got = Vec::new();
        let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
        let mut window_end: Option<Instant> = None;
        while window_end.is_none_or(|end| Instant::now() < end) {
            let next = tokio::time::timeout_at(deadline, sub.recv_async()).await;
            let Ok(Ok(sample)) = next else { break };
            let m = decode::<TelemetryPoses>(&sample.payload().to_bytes())
                .expect("poses decode and validate");
            // Once all four bodies are there, listen for 4 s.
            if window_end.is_none() && m.robots.len() == 4 {
                window_end = Some(Instant::now() + Duration::from_secs(4));
            }
            if window_end.is_some() {
                got.push((Instant::now(), m));
            }
        }
        let _ = session.close().await;
        got
    });
    drop(procs);
    assert!(got.len() > 10, "only {} poses messages", got.len());
    let (first, last) = (&got[0], &got[got.len() - 1]);
    let wall = last.0.duration_since(first.0).as_secs_f64();
    let hz = (got.len() - 1) as f64 / wall;
    let ticks_per_msg = (last.1.tick - first.1.tick) as f64 / (got.len() - 1) as f64;
    eprintln!(
        "{} poses in {wall:.2} s: {hz:.1} Hz, {ticks_per_msg:.1} ticks apart, {} links in the last",
        got.len(),
        last.1.links.len()
    );
    assert!(hz <= 21.0, "{hz:.1} Hz");
    assert!(hz >= 10.0, "{hz:.1} Hz: fewer than the world could send");
    assert!(
        ticks_per_msg > 1.0,
        "the run was not faster than 20 Hz here"
    );
    assert!(got.windows(2).all(|w| w[0].1.tick < w[1].1.tick));
    assert!(got.iter().all(|(_, m)| m.robots.len() == 4));
    assert!(!last.1.links.is_empty(), "no radio links in {:?}", last.1);
}

/// Debian's Chromium, which tests/node/studio_app.mjs drives.
const CHROMIUM: &str = "/usr/bin/chromium";
/// The value the browser test sets fluid.max_speed to [m/s]: not the scenario's.
const BROWSER_MAX_SPEED: f64 = 2.5;

/// The pixels of a screenshot that are the robots' blue (the scene's spheres, shaded):
/// how many, and how many separate blobs they make.
fn robot_pixels(png: &Path) -> (usize, usize) {
    let img = image::open(png)
        .unwrap_or_else(|e| panic!("{}: {e}", png.display()))
        .to_rgb8();
    let (w, h) = img.dimensions();
    let blue = |x: u32, y: u32| {
        let [r, g, b] = img.get_pixel(x, y).0.map(i32::from);
        b > 110 && b > r + 60 && b > g + 30
    };
    let mut seen = vec![false; (w * h) as usize];
    let (mut pixels, mut blobs) = (0, 0);
    for start in 0..w * h {
        let (sx, sy) = (start % w, start / w);
        if seen[start as usize] || !blue(sx, sy) {
            continue;
        }
        blobs += 1;
        let mut stack = vec![(sx, sy)];
        seen[start as usize] = true;
        while let Some((x, y)) = stack.pop() {
            pixels += 1;
            for (nx, ny) in [
                (x.wrapping_sub(1), y),
                (x + 1, y),
                (x, y.wrapping_sub(1)),
                (x, y + 1),
            ] {
                if nx < w && ny < h && !seen[(ny * w + nx) as usize] && blue(nx, ny) {
                    seen[(ny * w + nx) as usize] = true;
                    stack.push((nx, ny));
                }
            }
        }
    }
    (pixels, blobs)
}

/// tests/node/studio_app.mjs, and every Chromium process of its profile, gone when this
/// is dropped (a failed assertion included).
struct Browser {
    child: std::process::Child,
    profile: String,
    lines: std::sync::mpsc::Receiver<String>,
}

impl Browser {
    /// Its next JSON line, within `timeout`; a line with `error`, or none, fails the test.
    fn step(&mut self, name: &str, timeout: Duration, log: &Path) -> Value {
        let line = self.lines.recv_timeout(timeout).unwrap_or_else(|e| {
            panic!(
                "the browser's step {name}: no line within {timeout:?} ({e}): {}",
                std::fs::read_to_string(log).unwrap_or_default()
            )
        });
        let v: Value = serde_json::from_str(&line).unwrap_or(Value::Null);
        assert_eq!(v["step"], name, "the browser said: {line}");
        v
    }

    /// Tells it to go on to the next step.
    fn next(&mut self) {
        let stdin = self.child.stdin.as_mut().expect("its stdin");
        writeln!(stdin, "next").expect("the browser's driver is gone");
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        // A Chromium of our profile left behind: each by its pid.
        for pid in pids_with(&self.profile) {
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
        }
    }
}

/// Foxglove Studio 1.48, a real Foxglove app (npm's @foxglove/studio-base bundle, hosted
/// by tests/node/studio/index.html and served from loopback), in headless Chromium
/// (Debian's), driven by playwright-core (tests/node/studio_app.mjs) against a realtime
/// `swarm-launch run --view --commands --allow-origin http://127.0.0.1:PORT`. What a user
/// sees, each with its control: with a wrong token the app lists no topics, its Problems
/// tab shows our refusal, and its 3D panel has none of the robots' blue; with the URL's
/// token, /swarm/robots receives and the 3D panel shows the robots; a value set in the
/// Parameters panel becomes the CCL's (its version moves); two clicks with the 3D
/// panel's Publish tool, in opposite quarters of the panel, become the CCL's route, each
/// on its side of the world's centre. A screenshot of each step is kept in the test's
/// scratch directory (the app's data-source address, which holds the token, masked).
#[test]
fn foxglove_studio_in_chromium_shows_the_swarm_and_sets_a_parameter_and_a_waypoint() {
    require_tool(
        Path::new(CHROMIUM).is_file(),
        "Chromium (/usr/bin/chromium)",
        "apt-get install chromium (as root)",
    );
    require_tool(
        node_ready()
            && workspace()
                .join("tests/node/node_modules/@foxglove/studio-base/assets/index.js")
                .is_file()
            && workspace()
                .join("tests/node/node_modules/playwright-core")
                .is_dir(),
        "node or tests/node's packages (@foxglove/studio-base, playwright-core)",
        "npm ci --prefix tests/node (node from Debian's nodejs)",
    );
    let _serial = serial();
    let dir = scratch("viewer-browser");
    let out = dir.join("run");
    let shots = dir.join("shots");
    let run = format!("browser{}", std::process::id());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let view_port = free_port();
    let app_port = free_port();
    let origin = format!("http://127.0.0.1:{app_port}");
    let _procs = start_view_run(&dir, &corridor(), &run, &endpoint, view_port, &origin, 300);
    let console = out.join("access/console.json5");
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("view-layout.json")).expect("view-layout.json"),
    )
    .expect("a layout");
    // The world's centre, where the layout's top-down camera looks.
    let centre = &layout["configById"]["3D!swarm"]["cameraState"]["targetOffset"];
    let (cx, cy) = (
        centre[0].as_f64().expect("camera x"),
        centre[1].as_f64().expect("camera y"),
    );

    // The app and its browser; the URL goes from view.url to it, not through us.
    let script = workspace().join("tests/node/studio_app.mjs");
    let driver_log = dir.join("studio_app.log");
    let mut child = Command::new("node")
        .arg(&script)
        .arg(&out)
        .arg(&shots)
        .arg(app_port.to_string())
        .arg(BROWSER_MAX_SPEED.to_string())
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::fs::File::create(&driver_log).expect("driver log"))
        .spawn()
        .expect("node tests/node/studio_app.mjs");
    let stdout = child.stdout.take().expect("its stdout");
    let (tx, lines) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
        {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let profile = shots.join("profile").display().to_string();
    let mut browser = Browser {
        child,
        profile: profile.clone(),
        lines,
    };
    let step = Duration::from_secs(120);
    let robots_of = |v: &Value, key: &str| robot_pixels(Path::new(v[key].as_str().unwrap_or("")));

    // The control: a wrong token. No topics, our refusal shown, no robots drawn.
    let refused = browser.step("refused", step, &driver_log);
    eprintln!("with a wrong token the app showed: {refused}");
    eprintln!("screenshot: {}", refused["shot"].as_str().unwrap_or(""));
    assert_eq!(refused["topics"], serde_json::json!([]), "{refused}");
    // The sidebar's text with its Problems tab open.
    let said = |v: &Value, text: &str| v["problems"].as_str().is_some_and(|p| p.contains(text));
    assert!(said(&refused, "wrong token"), "our refusal: {refused}");
    let (dark_pixels, _) = robots_of(&refused, "panel");
    browser.next();

    // The URL's token: connected, the robots arriving and drawn.
    let connected = browser.step("connected", step, &driver_log);
    eprintln!("with the URL the app showed: {connected}");
    eprintln!("screenshot: {}", connected["shot"].as_str().unwrap_or(""));
    for topic in [
        "/swarm/robots",
        "/swarm/links",
        "/world/obstacles",
        "/metrics",
    ] {
        assert!(
            connected["topics"]
                .as_array()
                .is_some_and(|t| t.iter().any(|x| x == topic)),
            "{topic} not listed: {connected}"
        );
    }
    let rate: f64 = connected["robots_rate"]
        .as_str()
        .and_then(|r| r.strip_suffix(" Hz")?.parse().ok())
        .unwrap_or(0.0);
    assert!(rate >= 5.0, "/swarm/robots at {rate} Hz: {connected}");
    assert!(!said(&connected, "Connection failed"), "{connected}");
    assert!(!said(&connected, "wrong token"), "{connected}");
    let (pixels, blobs) = robots_of(&connected, "panel");
    eprintln!(
        "robots' blue in the 3D panel: {pixels} px in {blobs} blobs (wrong token: {dark_pixels} px)"
    );
    assert!(
        dark_pixels < 20,
        "blue without a connection: {dark_pixels} px"
    );
    assert!(pixels >= 6 * 40, "the robots are not drawn: {pixels} px");
    assert!((3..=6).contains(&blobs), "{blobs} blobs for 6 robots");

    // The Parameters panel: the CCL's value and version before, then after.
    let before = ccl_status(&run, &endpoint, &console);
    let version = before["version"].as_u64().expect("the CCL's version");
    assert_ne!(
        before["global"]["max_speed"].as_f64(),
        Some(BROWSER_MAX_SPEED),
        "{before}"
    );
    assert!(
        before["guidance"]["waypoints"].is_null(),
        "no route yet: {before}"
    );
    browser.next();
    let parameter = browser.step("parameter", step, &driver_log);
    eprintln!("screenshot: {}", parameter["shot"].as_str().unwrap_or(""));
    let until = |what: &str, ok: &dyn Fn(&Value) -> bool| {
        let deadline = Instant::now() + Duration::from_secs(15);
        loop {
            let s = ccl_status(&run, &endpoint, &console);
            if ok(&s) {
                return s;
            }
            assert!(Instant::now() < deadline, "{what} within 15 s: {s}");
            std::thread::sleep(Duration::from_millis(200));
        }
    };
    let set = until("max_speed set from the panel", &|s| {
        s["global"]["max_speed"].as_f64() == Some(BROWSER_MAX_SPEED)
    });
    let version_set = set["version"].as_u64().unwrap_or(0);
    assert!(version_set > version, "the version moved: {set}");

    // The 3D panel's Publish tool: up-right of the centre, then down-left.
    let route = |s: &Value| -> Option<(f64, f64)> {
        let w = s["guidance"]["waypoints"].as_array()?.last()?.clone();
        Some((w[0].as_f64()?, w[1].as_f64()?))
    };
    let mut last_version = version_set;
    for (name, up_right) in [("click1", true), ("click2", false)] {
        browser.next();
        let click = browser.step(name, step, &driver_log);
        eprintln!("screenshot: {}", click["shot"].as_str().unwrap_or(""));
        let moved = until(&format!("the route from {name}"), &|s| {
            s["version"].as_u64() > Some(last_version) && route(s).is_some()
        });
        let (x, y) = route(&moved).expect("a route");
        eprintln!(
            "{name} at {} of the panel: the route is ({x:.2}, {y:.2})",
            click["at"]
        );
        // The corridor's bounds start at the origin: the world is [0, 2 cx] × [0, 2 cy].
        assert!(
            (0.0..=2.0 * cx).contains(&x) && (0.0..=2.0 * cy).contains(&y),
            "outside the world: {moved}"
        );
        assert_eq!(
            x > cx && y > cy,
            up_right,
            "{name}: ({x}, {y}) vs centre ({cx}, {cy})"
        );
        assert_eq!(
            x < cx && y < cy,
            !up_right,
            "{name}: ({x}, {y}) vs centre ({cx}, {cy})"
        );
        last_version = moved["version"].as_u64().unwrap_or(0);
    }
    browser.next();
    browser.step("done", step, &driver_log);
    let status = browser.child.wait().expect("the driver's end");
    assert!(
        status.success(),
        "{}",
        std::fs::read_to_string(&driver_log).unwrap_or_default()
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    while !pids_with(&profile).is_empty() {
        assert!(
            Instant::now() < deadline,
            "Chromium outlived its driver: {:?}",
            pids_with(&profile)
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    eprintln!("screenshots: {}", shots.display());
}
