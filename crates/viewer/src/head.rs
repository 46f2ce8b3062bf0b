//! The request's head, read by the gate ([`crate::gate`]) before the WebSocket library
//! sees it, so that a request the library would drop without a word is answered.
//!
//! tokio-tungstenite closes the connection, answering nothing and calling none of the
//! gate's checks, when the request line does not parse: a token holding a byte that is
//! not ASCII, a `"`, a `<` or a space never reached the gate's token check, and was
//! neither logged nor counted (issue 28). So the gate reads the head itself (at most
//! [`MAX_HEAD`] bytes), refuses with HTTP 400 and a body that says what was wrong a
//! request line that is not `METHOD TARGET VERSION` with a target HTTP allows, and hands
//! the library a [`Replay`] of the bytes it read.
//!
//! What a refusal says names the problem, never the token: a character a token never
//! holds is no part of any view's token.

use std::io;
use std::pin::Pin;
use std::task::{Context, Poll};

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, ReadBuf};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::http::Uri;

use crate::gate::Refusal;

/// Longest request head read [bytes]; a longer one is refused (431).
pub const MAX_HEAD: usize = 16 * 1024;

/// The characters of a token ([`crate::gate::MIN_TOKEN_CHARS`] or more of them).
pub fn token_char(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b"-._~".contains(&b)
}

/// What is wrong with `given`, the bytes after `token=`, if it holds a byte no token
/// holds: the class of the first such byte, never the token.
pub fn token_problem(given: &[u8]) -> Option<String> {
    let bad = *given.iter().find(|b| !token_char(**b))?;
    let what = match bad {
        b'%' => "a percent-escape".to_string(),
        b' ' => "a space".to_string(),
        b if b >= 0x80 => "a byte that is not ASCII".to_string(),
        b if b.is_ascii_control() => format!("the control character 0x{b:02x}"),
        b => format!("the character `{}`", char::from(b)),
    };
    Some(format!(
        "the URL's token is malformed: it holds {what}, and a token holds only A-Z, a-z, \
         0-9 and -._~; use the URL the viewer printed at start, unescaped"
    ))
}

/// The value of `token=` in the raw target `t` (its query), if any.
pub fn raw_token(t: &[u8]) -> Option<&[u8]> {
    let q = t.iter().position(|b| *b == b'?').map(|i| &t[i + 1..])?;
    q.split(|b| *b == b'&')
        .find_map(|kv| kv.strip_prefix(b"token=".as_slice()))
}

fn bad_request(kind: &'static str, body: String) -> Refusal {
    Refusal {
        status: 400,
        kind,
        body: format!("fluidswarm live view: {body}\n"),
    }
}

/// The end of the head in `buf` (after its blank line), once it holds all of it.
pub fn head_end(buf: &[u8]) -> Option<usize> {
    buf.windows(4).position(|w| w == b"\r\n\r\n").map(|i| i + 4)
}

/// Why the request line of `head` would not reach the gate's checks, if it would not.
pub fn check_line(head: &[u8]) -> Result<(), Refusal> {
    let end = head
        .windows(2)
        .position(|w| w == b"\r\n")
        .unwrap_or(head.len());
    let line = &head[..end];
    // The target is what lies between the method and the version, spaces and all: a
    // space inside a token splits the line into more than three parts.
    let (Some(first), Some(last)) = (
        line.iter().position(|b| *b == b' '),
        line.iter().rposition(|b| *b == b' '),
    ) else {
        return Err(bad_request(
            "malformed",
            "the request line is not `GET /?token=… HTTP/1.1`".into(),
        ));
    };
    let target = &line[(first + 1).min(last)..last];
    if let Some(why) = raw_token(target).and_then(token_problem) {
        return Err(bad_request("token_malformed", why));
    }
    let parts = line.split(|b| *b == b' ').count();
    if parts != 3 || Uri::try_from(target).is_err() {
        return Err(bad_request(
            "malformed",
            "the request line is not `GET /?token=… HTTP/1.1` with a URL HTTP allows".into(),
        ));
    }
    Ok(())
}

/// The head of the request on `stream` and whatever came with it, up to [`MAX_HEAD`]
/// bytes; a refusal when it is longer or the client closed first.
pub async fn read_head(stream: &mut TcpStream) -> Result<Vec<u8>, Result<Refusal, String>> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 2048];
    loop {
        let n = stream
            .read(&mut chunk)
            .await
            .map_err(|e| Err(format!("reading the request: {e}")))?;
        if n == 0 {
            return Err(Err(
                "the client closed before its request was complete".into()
            ));
        }
        // Only the new bytes and the three before them can complete the blank line.
        let from = buf.len().saturating_sub(3);
        buf.extend_from_slice(&chunk[..n]);
        if head_end(&buf[from..]).is_some() {
            return Ok(buf);
        }
        if buf.len() > MAX_HEAD {
            return Err(Ok(Refusal {
                status: 431,
                kind: "too_large",
                body: format!(
                    "fluidswarm live view: the request's head is longer than {MAX_HEAD} bytes\n"
                ),
            }));
        }
    }
}

/// A stream that yields `head` (bytes already read from `inner`) and then `inner`'s.
#[derive(Debug)]
pub struct Replay {
    head: Vec<u8>,
    at: usize,
    inner: TcpStream,
}

impl Replay {
    pub fn new(head: Vec<u8>, inner: TcpStream) -> Replay {
        Replay { head, at: 0, inner }
    }
}

impl AsyncRead for Replay {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        if this.at < this.head.len() {
            let n = (this.head.len() - this.at).min(buf.remaining());
            buf.put_slice(&this.head[this.at..this.at + n]);
            this.at += n;
            if this.at == this.head.len() {
                this.head = Vec::new();
                this.at = 0;
            }
            return Poll::Ready(Ok(()));
        }
        Pin::new(&mut this.inner).poll_read(cx, buf)
    }
}

impl AsyncWrite for Replay {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.get_mut().inner).poll_write(cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_shutdown(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TOKEN: &str = "0123456789abcdef0123456789abcdef";

    fn head(target: &[u8]) -> Vec<u8> {
        let mut h = b"GET ".to_vec();
        h.extend_from_slice(target);
        h.extend_from_slice(b" HTTP/1.1\r\nHost: x\r\n\r\n");
        h
    }

    #[test]
    fn a_token_with_a_byte_no_token_holds_is_named_by_its_class_not_echoed() {
        let bad: [(&[u8], &str); 7] = [
            (b"/?token=0123456789abcdef0123456789abcde\xff", "not ASCII"),
            (
                b"/?token=0123456789abcdef0123456789abcde\"",
                "the character `\"`",
            ),
            (b"/?token=0123456789abcdef 0123456789abcdef", "a space"),
            (
                b"/?token=0123456789abcdef0123456789abcde<",
                "the character `<`",
            ),
            (
                b"/?token=0123456789abcdef0123456789abcde\x01",
                "control character 0x01",
            ),
            (
                b"/?token=%30123456789abcdef0123456789abcdef",
                "a percent-escape",
            ),
            (
                b"/?layout=x&token=0123456789abcdef0123456789abcde{",
                "the character `{`",
            ),
        ];
        for (target, why) in bad {
            let r = check_line(&head(target)).expect_err("malformed");
            assert_eq!((r.status, r.kind), (400, "token_malformed"), "{why}");
            assert!(r.body.contains(why), "{why}: {}", r.body);
            assert!(
                !r.body.contains("0123456789abcde"),
                "echoes the token: {}",
                r.body
            );
        }
        // Positive controls: a well-formed token, right or wrong, passes to the gate's
        // own check; so does a URL without one (the gate says it has none).
        for target in [
            format!("/?token={TOKEN}"),
            format!("/x?layout=a&token={TOKEN}"),
            "/?token=ffffffffffffffffffffffffffffffff".into(),
            "/".into(),
        ] {
            assert_eq!(check_line(&head(target.as_bytes())), Ok(()), "{target}");
        }
    }

    #[test]
    fn a_request_line_that_is_not_http_is_refused_as_malformed() {
        for h in [
            b"GET\r\n\r\n".to_vec(),
            b"GET /a b HTTP/1.1\r\n\r\n".to_vec(),
            head(b"/\xff"),
            head(b"/<script>"),
        ] {
            let r = check_line(&h).expect_err("not HTTP");
            assert_eq!((r.status, r.kind), (400, "malformed"), "{h:?}");
        }
    }

    #[test]
    fn the_head_ends_at_its_blank_line() {
        assert_eq!(head_end(b"GET / HTTP/1.1\r\n\r\nrest"), Some(18));
        assert_eq!(head_end(b"GET / HTTP/1.1\r\n"), None);
        assert_eq!(raw_token(b"/?a=1&token=xyz&b=2"), Some(b"xyz".as_slice()));
        assert_eq!(raw_token(b"/token=xyz"), None);
        assert!(token_problem(TOKEN.as_bytes()).is_none());
    }
}
