//! The live view's gate (`swarm-launch run --view`, crates/viewer/src/gate.rs) against a
//! flood of idle connections and against malformed tokens (issue 28: F3, and a malformed
//! token that was dropped without a word).
//!
//! F3: 193 idle TCP connections held every one of the view's slots, and no open with the
//! right token got in: the gate waited for a free slot before it accepted the next
//! connection, so the token holder's queued in the kernel behind all the idle ones. Here
//! 400 idle connections come from 127.0.0.1 while the token holder connects from
//! 127.0.0.2 (all of 127.0.0.0/8 is loopback on Linux). What lets it in is the cap per
//! source address: 127.0.0.1 holds at most `MAX_PER_ADDRESS` slots, the rest of its
//! connections are closed at once, and 127.0.0.2 finds a free one while the flood still
//! holds its share. The handshake deadline then closes the flood's held connections, and
//! a token holder from 127.0.0.1 itself gets in again.
//!
//! Malformed tokens: a byte that is not ASCII, a `"`, a space, a `{` or a percent-escape
//! in the token. The WebSocket library dropped the first three unanswered, uncounted and
//! unlogged; the others were called wrong. Now each is answered with HTTP 400 saying what
//! the token holds, and counted and logged by kind, never with the token.

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use fluidswarm_tests::{
    bin, corridor, free_port, launch_args, listening, pids_with, scratch, serial, sim_time, tail,
    Procs,
};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};

/// Idle connections of the flood.
const FLOOD: usize = 400;
/// `fluidswarm_viewer::gate::MAX_PER_ADDRESS`: connections one address may hold.
const MAX_PER_ADDRESS: usize = 16;
/// `fluidswarm_viewer::gate::HANDSHAKE_WITHIN`: an idle connection is closed after it.
const HANDSHAKE_WITHIN: Duration = Duration::from_secs(3);
/// The flood's address, and the token holder's.
const FLOODER: Ipv4Addr = Ipv4Addr::new(127, 0, 0, 1);
const HOLDER: Ipv4Addr = Ipv4Addr::new(127, 0, 0, 2);

/// A run with its live view, up and serving.
struct View {
    procs: Procs,
    dir: PathBuf,
    out: PathBuf,
    port: u16,
    token: String,
    run: String,
}

impl View {
    /// `swarm-launch run --view` of the corridor, real time, two robots, `duration` s.
    fn start(tag: &str, duration: u32) -> View {
        let dir = scratch(tag);
        let out = dir.join("run");
        let run = format!("{}{}", tag.replace('-', ""), std::process::id());
        let endpoint = format!("tcp/127.0.0.1:{}", free_port());
        let port = free_port();
        let args = launch_args(
            &corridor(),
            &out,
            &[
                "--no-report",
                "--listen",
                &endpoint,
                "--run",
                &run,
                "--view",
                "--view-port",
                &port.to_string(),
            ],
            &[
                "clock=\"realtime\"",
                "robots.count=2",
                &format!("duration={duration}"),
            ],
        );
        let mut procs = Procs::default();
        procs.spawn(
            "swarm-launch",
            &bin("swarm-launch"),
            &args,
            &dir.join("launch.log"),
        );
        let url_file = out.join("view.url");
        let url_of = || {
            std::fs::read_to_string(&url_file)
                .ok()
                .filter(|u| u.ends_with('\n'))
        };
        let deadline = Instant::now() + Duration::from_secs(60);
        while sim_time(&out.join("metrics.csv")) < 0.5 || !listening(port) || url_of().is_none() {
            assert!(
                Instant::now() < deadline,
                "the run or its view never got under way:\n{}",
                tail(
                    &std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default(),
                    30
                )
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        let url = url_of().unwrap_or_default().trim().to_string();
        let prefix = format!("ws://127.0.0.1:{port}/?token=");
        let token = url.strip_prefix(&prefix).unwrap_or_default().to_string();
        assert!(token.len() >= 32, "{url} is not {prefix}<token>");
        View {
            procs,
            dir,
            out,
            port,
            token,
            run,
        }
    }

    fn log(&self) -> String {
        std::fs::read_to_string(self.out.join("logs/viewer.log")).unwrap_or_default()
    }

    /// The viewer's log once it holds a line with every one of `needles` (at most 10 s).
    fn log_line(&self, needles: &[&str]) -> String {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let log = self.log();
            if let Some(l) = log.lines().find(|l| needles.iter().all(|n| l.contains(n))) {
                return l.to_string();
            }
            assert!(
                Instant::now() < deadline,
                "no line with {needles:?} in the viewer's log:\n{}",
                tail(&log, 30)
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// The run ends by itself, every process with it; no refusal line shows the token.
    fn finish(mut self) {
        let end = self.procs.wait("swarm-launch", Duration::from_secs(90));
        assert!(
            end.is_some_and(|s| s.success()),
            "swarm-launch: {end:?}\n{}",
            tail(
                &std::fs::read_to_string(self.dir.join("launch.log")).unwrap_or_default(),
                30
            )
        );
        assert!(
            pids_with(&self.run).is_empty(),
            "processes of the run left behind: {:?}",
            pids_with(&self.run)
        );
        let log = self.log();
        let leaks: Vec<&str> = log
            .lines()
            .filter(|l| l.contains("rejected") && l.contains(&self.token[..16]))
            .collect();
        assert!(leaks.is_empty(), "refusals that show the token: {leaks:?}");
    }
}

/// A TCP connection to the view's port on 127.0.0.1 from `src`.
async fn connect_from(src: Ipv4Addr, port: u16) -> std::io::Result<TcpStream> {
    let s = TcpSocket::new_v4()?;
    s.bind(SocketAddr::new(IpAddr::V4(src), 0))?;
    s.connect(SocketAddr::from(([127, 0, 0, 1], port))).await
}

/// What the view answered a WebSocket handshake for `target`: the HTTP status (0 when it
/// closed without an answer or gave none within 5 s) and the body, or for 101 the first
/// message of the session (the server's `serverInfo`).
async fn handshake(s: &mut TcpStream, port: u16, target: &[u8]) -> (u16, String) {
    let mut req = b"GET ".to_vec();
    req.extend_from_slice(target);
    req.extend_from_slice(
        format!(
            " HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n\
             Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
             Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
        )
        .as_bytes(),
    );
    let exchange = async {
        s.write_all(&req).await.map_err(|e| e.to_string())?;
        let mut got = Vec::new();
        let mut buf = [0u8; 4096];
        let head = loop {
            let n = s.read(&mut buf).await.map_err(|e| e.to_string())?;
            if n == 0 {
                return Err(format!(
                    "closed without an answer: {:?}",
                    String::from_utf8_lossy(&got)
                ));
            }
            got.extend_from_slice(&buf[..n]);
            if let Some(end) = got.windows(4).position(|w| w == b"\r\n\r\n") {
                break end + 4;
            }
        };
        let text = String::from_utf8_lossy(&got[..head]).to_ascii_lowercase();
        let status: u16 = text
            .split_whitespace()
            .nth(1)
            .and_then(|c| c.parse().ok())
            .unwrap_or(0);
        // For 101, one frame: the server's are unmasked, its length in 1, 3 or 9 bytes.
        // (start, end) of the body, or of the frame's payload, once `got` holds it.
        let span = |got: &[u8]| -> Option<(usize, usize)> {
            if status != 101 {
                let len = text
                    .lines()
                    .find_map(|l| l.strip_prefix("content-length:"))
                    .and_then(|v| v.trim().parse::<usize>().ok())
                    .unwrap_or(0);
                return Some((head, head + len));
            }
            let f = got.get(head..)?;
            let (len, skip) = match *f.get(1)? & 0x7f {
                126 => (usize::from(u16::from_be_bytes([*f.get(2)?, *f.get(3)?])), 4),
                127 => {
                    let n = u64::from_be_bytes(f.get(2..10)?.try_into().ok()?);
                    (usize::try_from(n).ok()?, 10)
                }
                n => (usize::from(n), 2),
            };
            Some((head + skip, head + skip + len))
        };
        let (start, end) = loop {
            if let Some((start, end)) = span(&got).filter(|(_, end)| got.len() >= *end) {
                break (start, end);
            }
            let n = s.read(&mut buf).await.map_err(|e| e.to_string())?;
            if n == 0 {
                return Err(format!("cut short: {:?}", String::from_utf8_lossy(&got)));
            }
            got.extend_from_slice(&buf[..n]);
        };
        let body = String::from_utf8_lossy(&got[start..end]).into_owned();
        Ok((status, body))
    };
    match tokio::time::timeout(Duration::from_secs(5), exchange).await {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => (0, e),
        Err(_) => (0, "no answer within 5 s".into()),
    }
}

/// A right-token open from `src`: the status, what came, and how long it took.
async fn open(view: &View, src: Ipv4Addr) -> (u16, String, Duration) {
    let t = Instant::now();
    let target = format!("/?token={}", view.token);
    match tokio::time::timeout(Duration::from_secs(5), connect_from(src, view.port)).await {
        Ok(Ok(mut s)) => {
            let (code, body) = handshake(&mut s, view.port, target.as_bytes()).await;
            (code, body, t.elapsed())
        }
        Ok(Err(e)) => (0, format!("connect: {e}"), t.elapsed()),
        Err(_) => (0, "connect: no answer within 5 s".into(), t.elapsed()),
    }
}

/// How many of `conns` the view has not closed (reading what it sent them, if anything).
fn still_open(conns: &[TcpStream]) -> usize {
    let mut buf = [0u8; 1024];
    conns
        .iter()
        .filter(|s| loop {
            match s.try_read(&mut buf) {
                Ok(0) => break false,
                Ok(_) => continue,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break true,
                Err(_) => break false,
            }
        })
        .count()
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime")
}

#[test]
fn a_token_holder_gets_into_the_view_past_400_idle_connections_from_one_address() {
    let _serial = serial();
    let view = View::start("view-flood", 25);
    runtime().block_on(async {
        // Positive control: before the flood, the token holder gets in.
        let (code, hello, _) = open(&view, HOLDER).await;
        assert_eq!(code, 101, "before the flood: {hello}");
        assert!(
            hello.contains(r#""op":"serverInfo""#) && hello.contains("fluidswarm-viewer"),
            "the session's first message: {hello}"
        );

        // The flood: 400 connections from 127.0.0.1 that never send a byte.
        let flooded = Instant::now();
        let mut flood = Vec::with_capacity(FLOOD);
        for _ in 0..FLOOD {
            flood.push(
                connect_from(FLOODER, view.port)
                    .await
                    .expect("an idle connection"),
            );
        }
        // The view closes all but its cap of them at once: it never stops accepting.
        let deadline = flooded + HANDSHAKE_WITHIN / 2;
        let mut open_now = still_open(&flood);
        while open_now > MAX_PER_ADDRESS && Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(20)).await;
            open_now = still_open(&flood);
        }
        assert_eq!(
            open_now,
            MAX_PER_ADDRESS,
            "idle connections from 127.0.0.1 the view still holds {:?} after the flood",
            flooded.elapsed()
        );

        // The token holder from 127.0.0.2 gets in at once, while 127.0.0.1 holds its
        // share; a wrong token from there is refused for its token, and a right one from
        // 127.0.0.1 for its address (the mechanism that let 127.0.0.2 in).
        let (code, hello, took) = open(&view, HOLDER).await;
        assert_eq!(code, 101, "the token holder during the flood: {hello}");
        assert!(hello.contains(r#""op":"serverInfo""#), "{hello}");
        assert!(took < Duration::from_secs(1), "it took {took:?}");
        let mut s = connect_from(HOLDER, view.port).await.expect("connect");
        let wrong = format!("/?token={}", "0".repeat(view.token.len()));
        let (code, body) = handshake(&mut s, view.port, wrong.as_bytes()).await;
        assert_eq!(code, 403, "a wrong token during the flood: {body}");
        assert!(body.contains("wrong token"), "{body}");
        // Closed at once, with a 503 when it arrives before the close (best effort: a
        // request already sent may turn the close into a reset).
        let (code, body, took) = open(&view, FLOODER).await;
        let told = code == 503 && body.contains("too many connections");
        let closed = code == 0 && (body.contains("closed") || body.contains("reset"));
        assert!(
            told || closed,
            "a 17th connection from 127.0.0.1: {code} {body}"
        );
        assert!(took < Duration::from_secs(1), "it was held {took:?}");
        assert_eq!(
            still_open(&flood),
            MAX_PER_ADDRESS,
            "all of this happened while the flood held its slots ({:?} after it)",
            flooded.elapsed()
        );

        // The deadline closes every idle connection; then 127.0.0.1 gets in again.
        let deadline = flooded + HANDSHAKE_WITHIN + Duration::from_secs(3);
        while still_open(&flood) > 0 {
            assert!(
                Instant::now() < deadline,
                "{} idle connections still open {:?} after the flood",
                still_open(&flood),
                flooded.elapsed()
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let closed_after = flooded.elapsed();
        assert!(
            closed_after >= HANDSHAKE_WITHIN - Duration::from_millis(500),
            "the held ones were closed at {closed_after:?}, before the deadline"
        );
        let (code, hello, _) = open(&view, FLOODER).await;
        assert_eq!(code, 101, "127.0.0.1 after the deadline: {hello}");
    });

    // Each refusal is in the viewer's log, by kind, with the address and the count.
    let cap = view.log_line(&[
        "view connection (per_address)",
        "127.0.0.1 already holds 16",
    ]);
    eprintln!("{cap}");
    let late = view.log_line(&["view handshake (timeout)", "from 127.0.0.1"]);
    eprintln!("{late}");
    view.log_line(&["view handshake (token)", "from 127.0.0.2", "wrong token"]);
    view.finish();
}

#[test]
fn a_malformed_token_is_refused_saying_what_it_holds_and_counted() {
    let _serial = serial();
    let view = View::start("view-malformed", 15);
    let token = view.token.clone();
    // Typos of the right token: its last character replaced by one no token holds.
    let typo = |bad: &[u8]| {
        let mut t = format!("/?token={}", &token[..token.len() - 1]).into_bytes();
        t.extend_from_slice(bad);
        t
    };
    let space = format!("/?token={} {}", &token[..8], &token[8..]).into_bytes();
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (typo(b"\xc3\xa9"), "a byte that is not ASCII"),
        (typo(b"\""), "the character `\"`"),
        (space, "a space"),
        (typo(b"{"), "the character `{`"),
        (typo(b"%41"), "a percent-escape"),
    ];
    runtime().block_on(async {
        for (target, why) in &cases {
            let mut s = connect_from(HOLDER, view.port).await.expect("connect");
            let (code, body) = handshake(&mut s, view.port, target).await;
            let shown = String::from_utf8_lossy(target);
            assert_eq!(code, 400, "{shown}: {body}");
            assert!(
                body.contains("token is malformed") && body.contains(why),
                "{shown}: {body}"
            );
            assert!(
                !body.contains(&token[..16]),
                "the answer shows the token: {body}"
            );
        }
        // Beside them: a wrong token that is well formed is refused as wrong, and the
        // right one is let in.
        let mut s = connect_from(HOLDER, view.port).await.expect("connect");
        let wrong = format!("/?token={}", "0".repeat(token.len()));
        let (code, body) = handshake(&mut s, view.port, wrong.as_bytes()).await;
        assert_eq!(code, 403, "{body}");
        assert!(body.contains("wrong token"), "{body}");
        let (code, hello, _) = open(&view, HOLDER).await;
        assert_eq!(code, 101, "the right token: {hello}");

        // The reject log reports a kind at most once a second: one more, later, carries
        // the count of those in between.
        tokio::time::sleep(Duration::from_millis(1200)).await;
        let mut s = connect_from(HOLDER, view.port).await.expect("connect");
        let (code, body) = handshake(&mut s, view.port, &typo(b"\x7f")).await;
        assert_eq!(code, 400, "{body}");
        assert!(body.contains("control character 0x7f"), "{body}");
    });
    let first = view.log_line(&[
        "view handshake (token_malformed)",
        "1 in all",
        "from 127.0.0.2",
        "a byte that is not ASCII",
    ]);
    eprintln!("{first}");
    let counted = view.log_line(&[
        "view handshake (token_malformed)",
        "rejected 5 message(s)",
        "6 in all",
        "control character 0x7f",
    ]);
    eprintln!("{counted}");
    for line in [&first, &counted] {
        assert!(
            !line.contains(&token[..16]),
            "the log shows the token: {line}"
        );
    }
    view.finish();
}
