//! # The gate: the live view's public door
//!
//! Foxglove's WebSocket protocol has no login, and the SDK's server has no hook on its
//! HTTP handshake. So the SDK's server listens on 127.0.0.1 at an ephemeral port (the
//! *inner* port), and the view's own address (`--view-host`, `--view-port`) is this relay:
//!
//! 0. It holds at most [`MAX_CONNECTIONS`] connections, [`MAX_PER_ADDRESS`] from one
//!    source address ([`crate::limits`]), and closes one that has not completed its
//!    handshake within [`HANDSHAKE_WITHIN`]; it reads the request's head itself and
//!    answers one the WebSocket library would drop unanswered ([`crate::head`]). Every
//!    refusal is counted and logged in the reject log by kind, never with the token.
//! 1. At the handshake it refuses, with HTTP 403 and a body that says why, a request whose
//!    `Origin` is present and not allowed ([`FOXGLOVE_APP`] and each `--allow-origin`): a
//!    browser always names the page's origin, so a page of another site cannot use the
//!    operator's browser to reach the view (cross-site WebSocket hijacking, DNS
//!    rebinding). A request without `Origin` is not a browser page's and passes this check.
//! 2. It refuses with 403 a request whose URL does not carry the view's token
//!    (`?token=…`, compared in constant time): 128 random bits per start, or the contents
//!    of `--token-file` for a URL that stays the same. A token holding a character no
//!    token holds is refused with 400 as malformed, naming what it holds.
//!    A browser page's script never sees an HTTP refusal (the app only learns that the
//!    connection failed), so a refused request that carries an `Origin` and offers one of
//!    [`SUBPROTOCOLS`] is answered in the protocol instead ([`Verdict::Tell`]): the
//!    WebSocket opens, the gate sends a server info and an error status that says why
//!    (the app shows it under Alerts) and closes with code 1008. Nothing reaches the
//!    SDK's server: such a page receives those two messages only.
//! 3. It picks the subprotocol the client offered that the gate speaks best
//!    ([`SUBPROTOCOLS`]), connects to the inner port offering the SDK's name for it, and
//!    relays text and binary messages both ways, one at a time: a slow client holds up
//!    its own connection only, and the SDK drops the oldest messages queued for it as it
//!    does for any slow client.
//! 4. On the way to its client it takes the listener's challenge out of the stream and
//!    confirms it ([`crate::challenge`]): only then does the listener take that client's
//!    commands.

use std::fmt::Write as _;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context as _};
use fluidswarm_bus::{RejectLog, Shutdown};
use foxglove::ws_protocol::server::ServerMessage;
use futures_util::{SinkExt, StreamExt};
use rand::RngCore;
use subtle::ConstantTimeEq;
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpListener, TcpStream};
use tokio::task::JoinSet;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::{header, HeaderValue, StatusCode};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::WebSocketStream;
use tracing::{debug, info};

use crate::challenge::{Challenges, STATUS_ID_PREFIX};
use crate::head::{check_line, read_head, token_char, token_problem, Replay};
use crate::limits::{Slot, Slots};
pub use crate::limits::{MAX_CONNECTIONS, MAX_PER_ADDRESS};

/// Foxglove's web app, the one browser origin allowed without `--allow-origin`.
pub const FOXGLOVE_APP: &str = "https://app.foxglove.dev";
/// The subprotocols the gate answers with, best first, each with the name the SDK's
/// server (0.30.3) knows it by. `foxglove.websocket.v1` is the ws-protocol spec's name
/// (docs/spec.md) for what the SDK speaks as `foxglove.sdk.v1`: the same JSON ops and
/// binary opcodes, advertisements with their schemas inline (only `foxglove.sdk.v1.1`
/// differs, with a schema table). Foxglove Studio up to 1.87 and `@foxglove/ws-protocol`'s
/// client offer only `foxglove.websocket.v1`; Lichtblick offers it beside `foxglove.sdk.v1`.
pub const SUBPROTOCOLS: [Speech; 3] = [
    Speech {
        answer: "foxglove.sdk.v1.1",
        inner: "foxglove.sdk.v1.1",
    },
    Speech {
        answer: "foxglove.sdk.v1",
        inner: "foxglove.sdk.v1",
    },
    Speech {
        answer: "foxglove.websocket.v1",
        inner: "foxglove.sdk.v1",
    },
];
/// Close code of an answer in the protocol: policy violation (RFC 6455, 7.4.1).
pub const TOLD_CLOSE_CODE: u16 = 1008;

/// A subprotocol as the client offered it, and as the gate speaks it to the SDK's server.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Speech {
    /// What the gate answers the client with: one of the names it offered.
    pub answer: &'static str,
    /// What the gate offers the SDK's server.
    pub inner: &'static str,
}
/// Random bytes of a token made at start.
pub const TOKEN_BYTES: usize = 16;
/// Shortest token a `--token-file` may hold [characters].
pub const MIN_TOKEN_CHARS: usize = 32;
/// A client that has not sent its request and passed the checks by then is closed, and
/// its slot given back: a browser on a tunnel needs well under a second.
pub const HANDSHAKE_WITHIN: Duration = Duration::from_secs(3);

/// What a request must show at the handshake.
#[derive(Debug)]
pub struct Door {
    token: String,
    origins: Vec<String>,
}

/// A refused handshake: the HTTP status, what was wrong (for the counts) and the body.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal {
    pub status: u16,
    pub kind: &'static str,
    pub body: String,
}

/// What the gate does with a handshake.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// Relay it to the SDK's server.
    Admit(Speech),
    /// A browser page refused: the WebSocket opens only to carry `app`, a status the app
    /// shows, and closes ([`tell`]); the refusal is counted as any other.
    Tell {
        speech: Speech,
        refusal: Refusal,
        app: String,
    },
    /// Refused at the handshake with this HTTP answer.
    Refuse(Refusal),
}

/// `o` as browsers send it: lower case, no trailing slash. Only `scheme://host[:port]`,
/// or what a page from a local file sends (`file://`, `null`): Foxglove's desktop app
/// loads its pages from files.
fn origin_of(o: &str) -> anyhow::Result<String> {
    let o = o.trim().to_ascii_lowercase();
    if o == "file://" || o == "null" {
        return Ok(o);
    }
    let o = o.trim_end_matches('/').to_string();
    let Some((scheme, host)) = o.split_once("://") else {
        bail!("origin `{o}` is not scheme://host[:port]");
    };
    let ok = |s: &str, extra: &str| {
        !s.is_empty()
            && s.chars()
                .all(|c| c.is_ascii_alphanumeric() || extra.contains(c))
    };
    if !ok(scheme, "+-.") || !ok(host, "-.:[]") {
        bail!("origin `{o}` is not scheme://host[:port]");
    }
    Ok(o)
}

/// The value of `token=` in a URL's query.
fn token_in(query: Option<&str>) -> Option<&str> {
    query?.split('&').find_map(|kv| kv.strip_prefix("token="))
}

/// The best of [`SUBPROTOCOLS`] among those offered (exact names only), none when the
/// client offers none of them.
pub fn subprotocol(req: &Request) -> Option<Speech> {
    let offered: Vec<&str> = req
        .headers()
        .get_all(header::SEC_WEBSOCKET_PROTOCOL)
        .iter()
        .flat_map(|h| h.to_str().unwrap_or_default().split(','))
        .map(str::trim)
        .collect();
    SUBPROTOCOLS
        .into_iter()
        .find(|p| offered.contains(&p.answer))
}

/// Each of `origins` as `--allow-origin` takes it, or the first that is not one.
pub fn check_origins(origins: &[String]) -> anyhow::Result<()> {
    for o in origins {
        origin_of(o).with_context(|| format!("--allow-origin {o}"))?;
    }
    Ok(())
}

impl Door {
    /// A door for `token`, open to Foxglove's app and `extra` origins.
    pub fn new(token: String, extra: &[String]) -> anyhow::Result<Door> {
        check_token(&token)?;
        let mut origins = vec![FOXGLOVE_APP.to_string()];
        for o in extra {
            origins.push(origin_of(o).with_context(|| format!("--allow-origin {o}"))?);
        }
        Ok(Door { token, origins })
    }

    /// The view's URL for clients, token included.
    pub fn url(&self, host: &str, port: u16) -> String {
        let host = if host.contains(':') {
            format!("[{host}]")
        } else {
            host.to_string()
        };
        format!("ws://{host}:{port}/?token={}", self.token)
    }

    /// What to do with `req`: relay it, or refuse it (in the protocol for a browser page
    /// that offered one of [`SUBPROTOCOLS`], with an HTTP answer otherwise).
    pub fn admit(&self, req: &Request) -> Verdict {
        let speech = subprotocol(req);
        match (self.check(req), speech) {
            (Ok(()), Some(s)) => Verdict::Admit(s),
            (Ok(()), None) => Verdict::Refuse(Refusal {
                status: 400,
                kind: "subprotocol",
                body: format!(
                    "fluidswarm live view: offer one of the subprotocols {}\n",
                    SUBPROTOCOLS.map(|p| p.answer).join(", ")
                ),
            }),
            (Err((refusal, app)), Some(speech)) if req.headers().contains_key(header::ORIGIN) => {
                Verdict::Tell {
                    speech,
                    refusal,
                    app,
                }
            }
            (Err((refusal, _)), _) => Verdict::Refuse(refusal),
        }
    }

    /// Why `req`'s origin or token is refused: the HTTP answer, and the words for the
    /// app's Alerts (for a foreign page, without the list of allowed origins).
    fn check(&self, req: &Request) -> Result<(), (Refusal, String)> {
        let refuse = |status, kind, body: String| Refusal { status, kind, body };
        if let Some(o) = req.headers().get(header::ORIGIN) {
            let o = o.to_str().unwrap_or("(not text)");
            let known = origin_of(o).is_ok_and(|o| self.origins.contains(&o));
            if !known {
                let app = format!(
                    "fluidswarm live view: a page from {o} may not connect; start the view \
                     with --allow-origin {o} (swarm-launch run --view or swarm-launch view)"
                );
                return Err((
                    refuse(
                        403,
                        "origin",
                        format!(
                            "fluidswarm live view: a page from {o} may not connect; allowed: {} \
                             (--allow-origin ORIGIN of swarm-launch view or run --view adds \
                             one)\n",
                            self.origins.join(", ")
                        ),
                    ),
                    app,
                ));
            }
        }
        let given = token_in(req.uri().query()).unwrap_or_default();
        if let Some(why) = token_problem(given.as_bytes()) {
            let body = format!("fluidswarm live view: {why}");
            return Err((refuse(400, "token_malformed", format!("{body}\n")), body));
        }
        // Lengths differ only for a wrong token; the comparison of equal lengths is
        // constant-time, so a guess learns nothing from the time it takes.
        if !bool::from(given.as_bytes().ct_eq(self.token.as_bytes())) {
            let what = if given.is_empty() {
                "has no"
            } else {
                "has a wrong"
            };
            let body = format!(
                "fluidswarm live view: the URL {what} token; use the URL the viewer \
                 printed at start (ws://HOST:PORT/?token=…)"
            );
            return Err((refuse(403, "token", format!("{body}\n")), body));
        }
        Ok(())
    }
}

fn error_response(r: &Refusal) -> ErrorResponse {
    let mut resp = ErrorResponse::new(Some(r.body.clone()));
    *resp.status_mut() = StatusCode::from_u16(r.status).unwrap_or(StatusCode::FORBIDDEN);
    let h = resp.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static("text/plain"));
    h.insert(header::CONTENT_LENGTH, HeaderValue::from(r.body.len()));
    h.insert(header::CONNECTION, HeaderValue::from_static("close"));
    resp
}

/// A token for a URL: characters that need no escaping, at least [`MIN_TOKEN_CHARS`].
fn check_token(t: &str) -> anyhow::Result<()> {
    if t.len() < MIN_TOKEN_CHARS {
        bail!(
            "the view's token has {} characters, fewer than {MIN_TOKEN_CHARS}",
            t.len()
        );
    }
    if !t.bytes().all(token_char) {
        bail!("the view's token may hold only A-Z, a-z, 0-9 and -._~");
    }
    Ok(())
}

/// 128 random bits as hex.
pub fn fresh_token() -> String {
    let mut b = [0u8; TOKEN_BYTES];
    rand::rng().fill_bytes(&mut b);
    b.iter().fold(String::new(), |mut s, x| {
        let _ = write!(s, "{x:02x}");
        s
    })
}

/// The token of `file` (created with a fresh one if missing; readable by its owner only,
/// as ssh wants its keys), or a fresh one without a file.
pub fn load_token(file: Option<&Path>) -> anyhow::Result<String> {
    let Some(path) = file else {
        return Ok(fresh_token());
    };
    if !path.exists() {
        let token = fresh_token();
        write_private(path, &format!("{token}\n"), false)?;
        return Ok(token);
    }
    fluidswarm_access::check_private(path)?;
    let token = std::fs::read_to_string(path)
        .with_context(|| format!("reading {}", path.display()))?
        .trim()
        .to_string();
    check_token(&token).with_context(|| path.display().to_string())?;
    Ok(token)
}

/// Write `text` to `path` as a new file, mode 0600; with `replace`, an old file goes
/// first (a reader never sees a file open to others, nor half of an old one).
pub fn write_private(path: &Path, text: &str, replace: bool) -> anyhow::Result<()> {
    if replace {
        match std::fs::remove_file(path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(e).with_context(|| format!("replacing {}", path.display()));
            }
            _ => {}
        }
    }
    fluidswarm_access::write_secret(path, text)
}

/// Everything a connection through the gate needs.
#[derive(Debug)]
pub struct Gate {
    pub door: Door,
    /// The SDK server's address (127.0.0.1 and the inner port).
    pub inner: SocketAddr,
    pub challenges: Arc<Challenges>,
    /// Refused handshakes, counted and logged at most once a second per kind.
    pub rejects: Arc<RejectLog>,
}

/// Accept on `listener` until `shutdown`; every connection is checked, then relayed.
/// Accepting never waits: a connection past [`MAX_CONNECTIONS`] or [`MAX_PER_ADDRESS`]
/// is closed at once (counted and logged), so one that may pass is always reached.
pub async fn serve(listener: TcpListener, gate: Arc<Gate>, shutdown: Shutdown) {
    let slots = Slots::new(MAX_CONNECTIONS, MAX_PER_ADDRESS);
    let mut conns = JoinSet::new();
    loop {
        let (stream, peer) = tokio::select! {
            _ = shutdown.recv() => break,
            a = listener.accept() => match a {
                Ok(a) => a,
                Err(e) => {
                    // Out of files, most likely: try again shortly rather than spin.
                    gate.rejects.reject("view", "accept", &e);
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            },
        };
        let slot = match slots.take(peer.ip()) {
            Ok(s) => s,
            Err(full) => {
                gate.rejects
                    .reject("view connection", full.kind(), &full.describe(peer.ip()));
                // A word for a client that reads, never a wait for one that does not.
                let busy = Refusal {
                    status: 503,
                    kind: full.kind(),
                    body: "fluidswarm live view: too many connections, try again later\n".into(),
                };
                let _ = stream.try_write(response_of(&busy).as_bytes());
                drop(stream);
                continue;
            }
        };
        let gate = gate.clone();
        conns.spawn(async move {
            if let Err(e) = connection(&gate, stream, peer, slot).await {
                debug!(%peer, "view connection: {e}");
            }
        });
        // Reap finished connections so the set holds the live ones only.
        while conns.try_join_next().is_some() {}
    }
    // Dropping the set ends every relay.
}

/// `r` as an HTTP response of its own, for a request the WebSocket library never saw.
fn response_of(r: &Refusal) -> String {
    let reason = StatusCode::from_u16(r.status)
        .ok()
        .and_then(|c| c.canonical_reason())
        .unwrap_or("Bad Request");
    format!(
        "HTTP/1.1 {} {reason}\r\ncontent-type: text/plain\r\ncontent-length: {}\r\n\
         connection: close\r\n\r\n{}",
        r.status,
        r.body.len(),
        r.body
    )
}

/// Count and log `r`, refused for a connection from `peer`.
fn count(gate: &Gate, peer: SocketAddr, r: &Refusal) {
    let detail = format!("from {}: {}", peer.ip(), r.body.trim_end());
    gate.rejects.reject("view handshake", r.kind, &detail);
}

/// What went wrong in the WebSocket library's handshake, for the reject log: its kind,
/// and the library's words where they hold no part of the request (never the URL).
fn handshake_error(e: &tokio_tungstenite::tungstenite::Error) -> (&'static str, String) {
    use tokio_tungstenite::tungstenite::Error as E;
    match e {
        E::Protocol(p) => ("malformed", format!("not a WebSocket upgrade: {p}")),
        E::Capacity(c) => ("too_large", format!("the request is too large: {c}")),
        E::HttpFormat(_) | E::Utf8(_) => (
            "malformed",
            "the request's head has characters HTTP does not allow".into(),
        ),
        E::Io(e) => ("incomplete", format!("the connection failed: {}", e.kind())),
        _ => ("malformed", "the handshake failed".into()),
    }
}

/// How a handshake ended before the WebSocket library took the connection.
enum Early {
    /// Refused by the head's check, and answered.
    Refused(Refusal),
    /// The client left, or its socket failed.
    Left(String),
}

/// Answer `r` on `stream` (the WebSocket library never saw this request) and close it.
async fn answer(stream: &mut TcpStream, r: Refusal) -> Early {
    let _ = stream.write_all(response_of(&r).as_bytes()).await;
    let _ = stream.shutdown().await;
    Early::Refused(r)
}

/// One connection: the checks at the handshake, the inner connection, the relay. The
/// slot is held for as long as the connection lives.
async fn connection(
    gate: &Gate,
    mut stream: TcpStream,
    peer: SocketAddr,
    _slot: Slot,
) -> Result<(), String> {
    let mut verdict = None;
    let mut refused = None;
    let handshake = async {
        let head = match read_head(&mut stream).await {
            Ok(h) => h,
            Err(Ok(r)) => return Err(answer(&mut stream, r).await),
            Err(Err(e)) => return Err(Early::Left(e)),
        };
        if let Err(r) = check_line(&head) {
            return Err(answer(&mut stream, r).await);
        }
        let accept = tokio_tungstenite::accept_hdr_async(
            Replay::new(head, stream),
            |req: &Request, mut resp: Response| match gate.door.admit(req) {
                Verdict::Refuse(r) => {
                    let e = error_response(&r);
                    refused = Some(r);
                    Err(e)
                }
                v @ (Verdict::Admit(speech) | Verdict::Tell { speech, .. }) => {
                    resp.headers_mut().insert(
                        header::SEC_WEBSOCKET_PROTOCOL,
                        HeaderValue::from_static(speech.answer),
                    );
                    verdict = Some(v);
                    Ok(resp)
                }
            },
        );
        Ok(accept.await)
    };
    let client = match tokio::time::timeout(HANDSHAKE_WITHIN, handshake).await {
        Err(_) => {
            let why = format!(
                "from {}: no complete handshake within {} s, closed",
                peer.ip(),
                HANDSHAKE_WITHIN.as_secs()
            );
            gate.rejects.reject("view handshake", "timeout", &why);
            return Err("no handshake in time".into());
        }
        Ok(Err(Early::Refused(r))) => {
            count(gate, peer, &r);
            return Err(format!("refused: {}", r.body.trim_end()));
        }
        // Not a refusal: a port check, or a client that gave up.
        Ok(Err(Early::Left(e))) => return Err(e),
        Ok(Ok(Err(e))) => {
            if let Some(r) = refused {
                count(gate, peer, &r);
                return Err(format!("refused: {}", r.body.trim_end()));
            }
            let (kind, why) = handshake_error(&e);
            gate.rejects.reject(
                "view handshake",
                kind,
                &format!("from {}: {why}", peer.ip()),
            );
            return Err(why);
        }
        Ok(Ok(Ok(ws))) => ws,
    };
    let protocol = match verdict.ok_or("no verdict")? {
        Verdict::Admit(speech) => speech.inner,
        Verdict::Tell { refusal, app, .. } => {
            count(gate, peer, &refusal);
            tell(client, &app).await;
            return Err(format!("refused: {}", refusal.body.trim_end()));
        }
        Verdict::Refuse(_) => return Err("refused".into()),
    };

    let mut req = format!("ws://{}/", gate.inner)
        .into_client_request()
        .map_err(|e| e.to_string())?;
    req.headers_mut().insert(
        header::SEC_WEBSOCKET_PROTOCOL,
        HeaderValue::from_static(protocol),
    );
    let inner = async {
        let tcp = TcpStream::connect(gate.inner)
            .await
            .map_err(|e| format!("inner port: {e}"))?;
        tokio_tungstenite::client_async(req, tcp)
            .await
            .map_err(|e| format!("inner handshake: {e}"))
    };
    let (upstream, resp) = tokio::time::timeout(HANDSHAKE_WITHIN, inner)
        .await
        .map_err(|_| "no inner handshake in time".to_string())??;
    let answered = resp.headers().get(header::SEC_WEBSOCKET_PROTOCOL);
    if answered.and_then(|h| h.to_str().ok()) != Some(protocol) {
        return Err(format!(
            "the inner server answered {answered:?}, not {protocol}"
        ));
    }
    relay(client, upstream, &gate.challenges).await
}

/// The first `max` bytes of `text` at most, cut at a character's boundary.
fn cut(text: &str, max: usize) -> &str {
    let mut end = text.len().min(max);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    &text[..end]
}

/// The in-protocol refusal ([`Verdict::Tell`]): a server info with no capabilities, an
/// error status saying `why`, and a close with code [`TOLD_CLOSE_CODE`] (its reason at
/// most the 123 bytes a close frame holds).
async fn tell(mut client: WebSocketStream<Replay>, why: &str) {
    use tokio_tungstenite::tungstenite::protocol::frame::{coding::CloseCode, CloseFrame};
    let info = serde_json::json!({
        "op": "serverInfo",
        "name": "fluidswarm live view (refused)",
        "capabilities": [],
    });
    let status = serde_json::json!({"op": "status", "level": 2, "message": why});
    let send = async {
        client.send(Message::text(info.to_string())).await?;
        client.send(Message::text(status.to_string())).await?;
        client
            .close(Some(CloseFrame {
                code: CloseCode::from(TOLD_CLOSE_CODE),
                reason: cut(why, 123).to_string().into(),
            }))
            .await
    };
    let _ = tokio::time::timeout(HANDSHAKE_WITHIN, send).await;
}

/// The challenge's nonce, if `text` is the listener's challenge status.
fn challenge_in(text: &str) -> Option<String> {
    // Most messages are not statuses: only parsed when the prefix is in them.
    if !text.contains(STATUS_ID_PREFIX) {
        return None;
    }
    match ServerMessage::parse_json(text) {
        Ok(ServerMessage::Status(s)) => {
            s.id.as_deref()
                .and_then(|id| id.strip_prefix(STATUS_ID_PREFIX))
                .map(str::to_string)
        }
        _ => None,
    }
}

/// Messages both ways until either side closes; the challenge is confirmed, not passed.
async fn relay(
    client: WebSocketStream<Replay>,
    upstream: WebSocketStream<TcpStream>,
    challenges: &Challenges,
) -> Result<(), String> {
    let (mut to_client, mut from_client) = client.split();
    let (mut to_server, mut from_server) = upstream.split();
    let mut confirmed = Vec::new();
    // Pings are answered by each side's own socket; only data and the close pass.
    let up = async {
        while let Some(m) = from_client.next().await {
            match m.map_err(|e| format!("client: {e}"))? {
                m @ (Message::Text(_) | Message::Binary(_)) => to_server
                    .send(m)
                    .await
                    .map_err(|e| format!("server: {e}"))?,
                Message::Close(f) => {
                    let _ = to_server.send(Message::Close(f)).await;
                    break;
                }
                _ => {}
            }
        }
        Ok::<_, String>(())
    };
    let down = async {
        while let Some(m) = from_server.next().await {
            match m.map_err(|e| format!("server: {e}"))? {
                Message::Text(t) => {
                    if let Some(nonce) = challenge_in(&t) {
                        if let Some(id) = challenges.confirm(&nonce) {
                            info!(client = id, "a view client came through the gate");
                            confirmed.push(id);
                        }
                        continue;
                    }
                    to_client
                        .send(Message::Text(t))
                        .await
                        .map_err(|e| format!("client: {e}"))?
                }
                m @ Message::Binary(_) => to_client
                    .send(m)
                    .await
                    .map_err(|e| format!("client: {e}"))?,
                Message::Close(f) => {
                    let _ = to_client.send(Message::Close(f)).await;
                    break;
                }
                _ => {}
            }
        }
        Ok::<_, String>(())
    };
    let r = tokio::select! {
        r = up => r,
        r = down => r,
    };
    for id in confirmed {
        challenges.forget(id);
    }
    // Closed on both sides, so the SDK lets its client go at once.
    let close = async {
        let _ = to_client.close().await;
        let _ = to_server.close().await;
    };
    let _ = tokio::time::timeout(Duration::from_secs(1), close).await;
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::challenge::Check;
    use std::os::unix::fs::PermissionsExt;

    fn door() -> Door {
        Door::new("0123456789abcdef0123456789abcdef".into(), &[]).expect("door")
    }

    fn request(path: &str, origin: Option<&str>, protocols: &str) -> Request {
        let mut b = Request::builder().uri(path);
        if let Some(o) = origin {
            b = b.header("Origin", o);
        }
        b.header("Sec-WebSocket-Protocol", protocols)
            .body(())
            .expect("request")
    }

    const RIGHT: &str = "/?token=0123456789abcdef0123456789abcdef";
    const V1: &str = "foxglove.sdk.v1, foxglove.websocket.v1";

    /// The subprotocol a request is answered with, or its refusal: an HTTP one as it is,
    /// one in the protocol with status 101 (the WebSocket opens to say why).
    fn outcome(v: Verdict) -> Result<&'static str, Refusal> {
        match v {
            Verdict::Admit(s) => Ok(s.answer),
            Verdict::Refuse(r) => Err(r),
            Verdict::Tell { refusal, .. } => Err(Refusal {
                status: 101,
                ..refusal
            }),
        }
    }

    #[test]
    fn the_right_token_without_an_origin_or_from_foxglove_is_let_in() {
        let d = door();
        let admit = |path: &str, origin: Option<&str>| outcome(d.admit(&request(path, origin, V1)));
        assert_eq!(admit(RIGHT, None), Ok("foxglove.sdk.v1"));
        assert_eq!(
            admit(RIGHT, Some("https://app.foxglove.dev")),
            Ok("foxglove.sdk.v1")
        );
        // As browsers may spell it, and among other query parameters.
        let also = "/x?layout=a&token=0123456789abcdef0123456789abcdef";
        assert_eq!(
            admit(also, Some("HTTPS://App.Foxglove.dev/")),
            Ok("foxglove.sdk.v1")
        );
    }

    #[test]
    fn a_missing_or_wrong_token_is_refused_and_the_right_one_passes() {
        let d = door();
        let refused = |path: &str, origin: Option<&str>| {
            outcome(d.admit(&request(path, origin, V1))).map_err(|r| (r.status, r.kind))
        };
        let app = Some(FOXGLOVE_APP);
        assert_eq!(
            refused(RIGHT, None),
            Ok("foxglove.sdk.v1"),
            "positive control"
        );
        assert_eq!(
            refused(RIGHT, app),
            Ok("foxglove.sdk.v1"),
            "positive control"
        );
        for path in [
            "/",
            "/?token=",
            "/?token=0123456789abcdef0123456789abcdee",
            "/?token=0123456789abcdef0123456789abcdef0",
            "/?token=0123456789abcdef",
            "/?tokens=0123456789abcdef0123456789abcdef",
            "/token=0123456789abcdef0123456789abcdef",
        ] {
            // A program is answered in HTTP, a page of the app in the protocol.
            assert_eq!(refused(path, None), Err((403, "token")), "{path}");
            assert_eq!(refused(path, app), Err((101, "token")), "{path}");
        }
        let body = outcome(d.admit(&request("/", None, V1)))
            .expect_err("refused")
            .body;
        assert!(body.contains("has no token"), "{body}");
        let Verdict::Tell { app: told, .. } = d.admit(&request("/?token=x", app, V1)) else {
            panic!("a page with a wrong token is told in the protocol");
        };
        assert!(told.contains("has a wrong token"), "{told}");
        let Verdict::Tell { app: told, .. } = d.admit(&request("/?token=%41", app, V1)) else {
            panic!("a page with a malformed token is told in the protocol");
        };
        assert!(
            told.contains("malformed") && !told.contains("%41"),
            "{told}"
        );
    }

    #[test]
    fn another_sites_page_is_refused_even_with_the_token() {
        let d = door();
        for o in [
            "http://evil.example.com",
            "https://app.foxglove.dev.evil.example.com",
            "http://app.foxglove.dev",
            "null",
            "file://",
        ] {
            let Verdict::Tell {
                speech,
                refusal: r,
                app,
            } = d.admit(&request(RIGHT, Some(o), V1))
            else {
                panic!("{o}: a page is told in the protocol");
            };
            assert_eq!((r.status, r.kind), (403, "origin"), "{o}");
            assert_eq!(speech.answer, "foxglove.sdk.v1", "{o}");
            assert!(r.body.contains("--allow-origin"), "{}", r.body);
            // The page learns what to do, not which sites are let in.
            assert!(app.contains(&format!("--allow-origin {o}")), "{app}");
            assert!(!app.contains("allowed"), "{app}");
            // Offering no subprotocol of ours, it gets the HTTP answer.
            let http = outcome(d.admit(&request(RIGHT, Some(o), "chat")));
            assert_eq!(http.map_err(|r| (r.status, r.kind)), Err((403, "origin")));
        }
        // The same page, allowed by name, passes.
        let d = Door::new(
            "0123456789abcdef0123456789abcdef".into(),
            &["http://evil.example.com/".into()],
        )
        .expect("door");
        assert_eq!(
            outcome(d.admit(&request(RIGHT, Some("http://evil.example.com"), V1))),
            Ok("foxglove.sdk.v1")
        );
        assert!(check_origins(&["https://foxglove.example.org:8080".into()]).is_ok());
        let e = check_origins(&["https://ok.example.org".into(), "ftp:/x".into()])
            .expect_err("not an origin");
        assert!(format!("{e:#}").contains("--allow-origin ftp:/x"), "{e:#}");
    }

    #[test]
    fn the_subprotocol_is_the_best_offered_and_the_spec_name_reaches_the_sdk_as_its_own() {
        let d = door();
        let speech = |offered: &str| match d.admit(&request(RIGHT, None, offered)) {
            Verdict::Admit(s) => Ok((s.answer, s.inner)),
            Verdict::Refuse(r) => Err((r.status, r.kind)),
            Verdict::Tell { .. } => Err((101, "told")),
        };
        let v1_1 = ("foxglove.sdk.v1.1", "foxglove.sdk.v1.1");
        let v1 = ("foxglove.sdk.v1", "foxglove.sdk.v1");
        let spec = ("foxglove.websocket.v1", "foxglove.sdk.v1");
        assert_eq!(speech("foxglove.sdk.v1, foxglove.sdk.v1.1"), Ok(v1_1));
        assert_eq!(speech("foxglove.websocket.v1, foxglove.sdk.v1"), Ok(v1));
        // Foxglove Studio 1.48 and ws-protocol's client offer only the spec's name.
        assert_eq!(speech("foxglove.websocket.v1"), Ok(spec));
        assert_eq!(speech("x, foxglove.websocket.v1"), Ok(spec));
        for unknown in [
            "",
            "foxglove.websocket.v2",
            "foxglove.websocket.v1.1",
            "foxglove.websocket",
            "foxglove.sdk.v2",
        ] {
            assert_eq!(speech(unknown), Err((400, "subprotocol")), "{unknown:?}");
        }
        // A page offering none of ours hears it in HTTP: it could not read our status.
        let r = outcome(d.admit(&request("/", Some(FOXGLOVE_APP), "foxglove.sdk.v2")))
            .expect_err("no subprotocol of ours");
        assert_eq!((r.status, r.kind), (403, "token"));
    }

    #[test]
    fn tokens_are_long_url_safe_and_fresh() {
        let (a, b) = (fresh_token(), fresh_token());
        assert_eq!(a.len(), 2 * TOKEN_BYTES);
        assert_ne!(a, b);
        assert!(check_token(&a).is_ok());
        assert!(check_token("short").is_err());
        assert!(check_token(&format!("{a}&x=1")).is_err(), "no URL syntax");
        assert_eq!(
            door().url("127.0.0.1", 8765),
            "ws://127.0.0.1:8765/?token=0123456789abcdef0123456789abcdef"
        );
        assert!(door().url("::1", 1).starts_with("ws://[::1]:1/"));
        assert!(origin_of("https://app.foxglove.dev/x").is_err(), "no path");
        assert!(origin_of("app.foxglove.dev").is_err(), "a scheme");
        assert!(
            origin_of("file:///etc").is_err(),
            "a file's origin names no path"
        );
        let local = Door::new(door().token.clone(), &["file://".into()]).expect("door");
        assert_eq!(
            outcome(local.admit(&request(RIGHT, Some("file://"), V1))),
            Ok("foxglove.sdk.v1"),
            "a local page, allowed by name"
        );
    }

    #[test]
    fn a_token_file_is_made_private_kept_and_refused_when_open_to_others() -> anyhow::Result<()> {
        let dir = std::env::temp_dir().join(format!("fluidswarm-gate-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        let f = dir.join("view.token");
        let made = load_token(Some(&f))?;
        assert_eq!(std::fs::metadata(&f)?.permissions().mode() & 0o777, 0o600);
        assert_eq!(load_token(Some(&f))?, made, "the same token next time");
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o644))?;
        let e = load_token(Some(&f)).expect_err("open to others");
        assert!(e.to_string().contains("readable by others"), "{e}");
        std::fs::remove_file(&f)?;
        write_private(&f, "short\n", false)?;
        assert!(load_token(Some(&f)).is_err(), "a short token is refused");
        write_private(&f, &format!("{made}\n"), true)?;
        assert_eq!(load_token(Some(&f))?, made);
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn only_a_status_with_the_challenge_id_is_a_challenge() {
        let id = format!("{STATUS_ID_PREFIX}abc");
        let status = format!(r#"{{"op":"status","level":1,"message":"x","id":"{id}"}}"#);
        assert_eq!(challenge_in(&status).as_deref(), Some("abc"));
        // The prefix in a message, not in the id; another op.
        let in_message = format!(r#"{{"op":"status","level":2,"message":"{id}"}}"#);
        assert_eq!(challenge_in(&in_message), None);
        let other = format!(r#"{{"op":"removeStatus","statusIds":["{id}"]}}"#);
        assert_eq!(challenge_in(&other), None);
    }

    type Verdicts = Arc<std::sync::Mutex<Vec<(u32, Result<(), &'static str>)>>>;

    /// The SDK's server behind a gate, with a listener that challenges every client that
    /// advertises and admits its messages as the view's listener does, noting the verdicts.
    struct Asker {
        guard: crate::challenge::Guard,
        runtime: tokio::runtime::Handle,
        seen: std::sync::Mutex<Vec<u32>>,
        verdicts: Verdicts,
    }

    impl foxglove::websocket::ServerListener for Asker {
        fn on_client_advertise(
            &self,
            client: foxglove::websocket::Client,
            _channel: &foxglove::websocket::ClientChannel,
        ) {
            self.guard.ask(&client);
            if let Ok(mut s) = self.seen.lock() {
                s.push(u32::from(client.id()));
            }
        }

        fn on_message_data(
            &self,
            client: foxglove::websocket::Client,
            _channel: &foxglove::websocket::ClientChannel,
            _payload: &[u8],
        ) {
            let (admit, verdicts) = (self.guard.admit(&client), self.verdicts.clone());
            let id = u32::from(client.id());
            self.runtime.spawn(async move {
                let v = admit.await;
                if let Ok(mut all) = verdicts.lock() {
                    all.push((id, v));
                }
            });
        }
    }

    type Ws = WebSocketStream<TcpStream>;

    async fn open(addr: SocketAddr, path: &str, origin: Option<&str>) -> Result<Ws, String> {
        open_as(addr, path, origin, "foxglove.sdk.v1")
            .await
            .map(|(ws, _)| ws)
    }

    /// A WebSocket offering `protocols`, and the subprotocol the server answered with.
    async fn open_as(
        addr: SocketAddr,
        path: &str,
        origin: Option<&str>,
        protocols: &'static str,
    ) -> Result<(Ws, String), String> {
        let mut req = format!("ws://{addr}{path}")
            .into_client_request()
            .map_err(|e| e.to_string())?;
        let h = req.headers_mut();
        h.insert(
            header::SEC_WEBSOCKET_PROTOCOL,
            HeaderValue::from_static(protocols),
        );
        if let Some(o) = origin {
            h.insert(
                header::ORIGIN,
                HeaderValue::from_str(o).map_err(|e| e.to_string())?,
            );
        }
        let tcp = TcpStream::connect(addr).await.map_err(|e| e.to_string())?;
        match tokio_tungstenite::client_async(req, tcp).await {
            Ok((ws, resp)) => {
                let answered = resp
                    .headers()
                    .get(header::SEC_WEBSOCKET_PROTOCOL)
                    .and_then(|h| h.to_str().ok())
                    .unwrap_or_default()
                    .to_string();
                Ok((ws, answered))
            }
            Err(tokio_tungstenite::tungstenite::Error::Http(r)) => Err(format!(
                "{} {}",
                r.status().as_u16(),
                String::from_utf8_lossy(r.body().as_deref().unwrap_or_default())
            )),
            Err(e) => Err(e.to_string()),
        }
    }

    /// Text messages `ws` receives within `d`, and the close frame's code and reason if
    /// the server closed it.
    async fn until_closed(ws: &mut Ws, d: Duration) -> (Vec<String>, Option<(u16, String)>) {
        let mut out = Vec::new();
        let end = tokio::time::Instant::now() + d;
        while let Ok(Some(Ok(m))) = tokio::time::timeout_at(end, ws.next()).await {
            match m {
                Message::Text(t) => out.push(t.to_string()),
                Message::Close(f) => {
                    let f = f.map(|f| (u16::from(f.code), f.reason.to_string()));
                    return (out, f);
                }
                _ => {}
            }
        }
        (out, None)
    }

    /// Text messages `ws` receives within `d`.
    async fn texts(ws: &mut Ws, d: Duration) -> Vec<String> {
        let mut out = Vec::new();
        let end = tokio::time::Instant::now() + d;
        while let Ok(Some(Ok(m))) = tokio::time::timeout_at(end, ws.next()).await {
            if let Message::Text(t) = m {
                out.push(t.to_string());
            }
        }
        out
    }

    /// What the gate answers `raw`, sent as the whole request, within 2 s.
    async fn answer_to(addr: SocketAddr, raw: &[u8]) -> String {
        use tokio::io::AsyncReadExt;
        let Ok(mut s) = TcpStream::connect(addr).await else {
            return "no connection".into();
        };
        let _ = s.write_all(raw).await;
        let mut out = Vec::new();
        let _ = tokio::time::timeout(Duration::from_secs(2), s.read_to_end(&mut out)).await;
        String::from_utf8_lossy(&out).into_owned()
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn malformed_requests_and_connections_past_the_cap_are_answered_and_counted() {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("gate port");
        let public = listener.local_addr().expect("gate address");
        let rejects = Arc::new(RejectLog::new());
        let gate = Arc::new(Gate {
            door: door(),
            // Nobody listens there: these requests never get that far.
            inner: SocketAddr::from(([127, 0, 0, 1], 1)),
            challenges: Arc::new(Challenges::new()),
            rejects: rejects.clone(),
        });
        let shutdown = Shutdown::new();
        let task = tokio::spawn(serve(listener, gate, shutdown.clone()));
        let request = |target: &[u8]| {
            let mut r = b"GET ".to_vec();
            r.extend_from_slice(target);
            r.extend_from_slice(
                b" HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
                  Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
                  Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n",
            );
            r
        };
        // Each once dropped without a word by the WebSocket library, or called wrong.
        let malformed: [&[u8]; 4] = [
            b"/?token=0123456789abcdef0123456789abcde\xff",
            b"/?token=0123456789abcdef0123456789abcde\"",
            b"/?token=0123456789abcdef 0123456789abcde",
            b"/?token=0123456789abcdef0123456789abcde%66",
        ];
        for target in malformed {
            let got = answer_to(public, &request(target)).await;
            assert!(
                got.starts_with("HTTP/1.1 400 ") && got.contains("token is malformed"),
                "{}: {got}",
                String::from_utf8_lossy(target)
            );
            assert!(!got.contains("0123456789abcde"), "the token in {got}");
        }
        let not_http = answer_to(public, b"GET /<x> HTTP/1.1\r\n\r\n").await;
        assert!(not_http.starts_with("HTTP/1.1 400 "), "{not_http}");
        // Positive control: a well-formed wrong token is told it is wrong.
        let wrong = answer_to(
            public,
            &request(b"/?token=ffffffffffffffffffffffffffffffff"),
        )
        .await;
        assert!(
            wrong.starts_with("HTTP/1.1 403 ") && wrong.contains("wrong token"),
            "{wrong}"
        );

        // One address holds MAX_PER_ADDRESS idle connections; the next is told and closed.
        let mut idle = Vec::new();
        for _ in 0..MAX_PER_ADDRESS {
            idle.push(TcpStream::connect(public).await.expect("idle"));
        }
        // Closed at once: the 503 is best effort (a request already sent may turn the
        // close into a reset that the client sees before the answer).
        let t = tokio::time::Instant::now();
        let busy = answer_to(public, &request(RIGHT.as_bytes())).await;
        assert!(
            busy.is_empty() || busy.starts_with("HTTP/1.1 503 "),
            "{busy}"
        );
        assert!(
            t.elapsed() < Duration::from_secs(1),
            "held {:?}",
            t.elapsed()
        );
        let counts = rejects.snapshot();
        let of = |k: &str| counts.get(k).copied().unwrap_or(0);
        assert_eq!(of("view handshake/token_malformed"), 4, "{counts:?}");
        assert_eq!(of("view handshake/malformed"), 1, "{counts:?}");
        assert_eq!(of("view handshake/token"), 1, "{counts:?}");
        assert_eq!(of("view connection/per_address"), 1, "{counts:?}");
        shutdown.trigger();
        let _ = task.await;
    }

    const ADVERTISE: &str = r#"{"op":"advertise","channels":[{"id":1,"topic":"/clicked_point","encoding":"json","schemaName":"geometry_msgs/PointStamped"}]}"#;

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_client_through_the_gate_is_admitted_and_one_on_the_inner_port_is_not() {
        let challenges = Arc::new(Challenges::new());
        let asker = Arc::new(Asker {
            guard: crate::challenge::Guard::new(challenges.clone(), 4),
            runtime: tokio::runtime::Handle::current(),
            seen: std::sync::Mutex::new(Vec::new()),
            verdicts: Verdicts::default(),
        });
        let ctx = foxglove::Context::new();
        let server = foxglove::WebSocketServer::new()
            .name("gate-test")
            .bind("127.0.0.1", 0)
            .context(&ctx)
            .supported_encodings(["json"])
            .capabilities([foxglove::websocket::Capability::ClientPublish])
            .listener(asker.clone())
            .start()
            .await
            .expect("SDK server");
        let inner = SocketAddr::from(([127, 0, 0, 1], server.port()));
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("gate port");
        let public = listener.local_addr().expect("gate address");
        let gate = Arc::new(Gate {
            door: door(),
            inner,
            challenges: challenges.clone(),
            rejects: Arc::new(RejectLog::new()),
        });
        let shutdown = Shutdown::new();
        let task = tokio::spawn(serve(listener, gate, shutdown.clone()));

        // Refused at the handshake, beside the same request with the token (below).
        let e = open(public, "/?token=wrong", None)
            .await
            .err()
            .unwrap_or_default();
        assert!(e.starts_with("403 ") && e.contains("wrong token"), "{e}");
        // Another site's page is told why in the protocol, and hears nothing else.
        let mut evil = open(public, RIGHT, Some("http://evil.example.com"))
            .await
            .expect("a page is answered in the protocol");
        let (told, close) = until_closed(&mut evil, Duration::from_secs(2)).await;
        assert_eq!(told.len(), 2, "{told:?}");
        assert!(
            told[0].contains(r#""op":"serverInfo""#) && !told[0].contains("gate-test"),
            "{told:?}"
        );
        let status: serde_json::Value = serde_json::from_str(&told[1]).expect("status");
        assert_eq!(status["op"], "status", "{told:?}");
        assert_eq!(status["level"], 2, "{told:?}");
        let why = status["message"].as_str().unwrap_or_default();
        assert!(
            why.contains("--allow-origin http://evil.example.com"),
            "{why}"
        );
        let (code, reason) = close.expect("closed by the gate");
        assert_eq!(code, TOLD_CLOSE_CODE);
        assert!(reason.len() <= 123 && why.starts_with(&reason), "{reason}");
        // A client with the token offering only the spec's name is relayed under it.
        let (mut spec, answered) = open_as(public, RIGHT, None, "foxglove.websocket.v1")
            .await
            .expect("foxglove.websocket.v1 through the gate");
        assert_eq!(answered, "foxglove.websocket.v1");
        let hello = texts(&mut spec, Duration::from_millis(300)).await;
        assert!(
            hello.iter().any(|m| m.contains("gate-test")),
            "the SDK's hello under the spec's name: {hello:?}"
        );
        drop(spec);
        // Positive control of the name: one we do not speak is refused.
        let e = open_as(public, RIGHT, None, "foxglove.websocket.v2")
            .await
            .err()
            .unwrap_or_default();
        assert!(e.starts_with("400 ") && e.contains("subprotocols"), "{e}");

        let mut gated = open(public, RIGHT, Some(FOXGLOVE_APP))
            .await
            .expect("through the gate");
        let first = texts(&mut gated, Duration::from_millis(300)).await;
        assert!(
            first
                .iter()
                .any(|m| m.contains(r#""op":"serverInfo""#) && m.contains("gate-test")),
            "the server's hello, relayed: {first:?}"
        );
        gated
            .send(Message::text(ADVERTISE))
            .await
            .expect("advertise");
        let mut direct = open(inner, "/", None)
            .await
            .expect("the inner port is open");
        direct
            .send(Message::text(ADVERTISE))
            .await
            .expect("advertise");
        let to_gated = texts(&mut gated, Duration::from_millis(500)).await;
        let to_direct = texts(&mut direct, Duration::from_millis(500)).await;

        let seen = asker.seen.lock().map(|s| s.clone()).unwrap_or_default();
        assert_eq!(seen.len(), 2, "both advertised: {seen:?}");
        // A message on channel 1 from each (opcode 1, channel id, payload).
        let data = Message::binary(vec![1u8, 1, 0, 0, 0, b'{', b'}']);
        gated.send(data.clone()).await.expect("message");
        direct.send(data).await.expect("message");
        let end = tokio::time::Instant::now() + Duration::from_secs(5);
        let verdicts = loop {
            let v = asker.verdicts.lock().map(|v| v.clone()).unwrap_or_default();
            if v.len() == 2 || tokio::time::Instant::now() > end {
                break v;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        };
        let of = |id: u32| verdicts.iter().find(|v| v.0 == id).map(|v| v.1);
        assert_eq!(of(seen[0]), Some(Ok(())), "the gated client: {verdicts:?}");
        assert_eq!(
            of(seen[1]),
            Some(Err(crate::challenge::NOT_GATED)),
            "the one on the inner port: {verdicts:?}"
        );
        // The gate took its client's challenge out; the other client got its own.
        assert!(
            !to_gated.iter().any(|m| m.contains(STATUS_ID_PREFIX)),
            "{to_gated:?}"
        );
        assert!(
            to_direct.iter().any(|m| m.contains(STATUS_ID_PREFIX)),
            "{to_direct:?}"
        );

        // Its connection gone, the gated client is forgotten.
        drop(gated);
        let gone = tokio::time::Instant::now() + Duration::from_secs(2);
        while matches!(
            challenges.check(seen[0], std::time::Instant::now()),
            Check::Gated
        ) {
            assert!(
                tokio::time::Instant::now() < gone,
                "still gated after it left"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        shutdown.trigger();
        let _ = task.await;
        server.stop().wait().await;
    }
}
