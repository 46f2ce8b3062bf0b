//! Links zenoh closed at their lease, for the operator's log.
//!
//! zenoh 1.10 closes a link when nothing came on it for the lease its peer announced
//! (10 s by default), and says so only at debug level ("RX task failed: … expired after
//! 10000 milliseconds"). On one host that is not a lost peer: it is a process whose
//! zenoh threads did not run for that long, and every robot behind such a link then
//! loses its token, its body and its session, and reconnects. [`layer`] counts those
//! closes whatever `RUST_LOG` says, and [`report`] logs the count at warn level, at
//! most once per [`REPORT_EVERY`](crate::refused::REPORT_EVERY).

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use tracing::{Event, Level, Subscriber};
use tracing_subscriber::filter::{Filtered, Targets};
use tracing_subscriber::layer::{Context, Layer};

use crate::refused::{Message, REPORT_EVERY};

/// Where zenoh reports a link's receive task ending, with its error.
pub const LINK_TARGET: &str = "zenoh_transport::unicast::universal::link";

static EXPIRED: AtomicU64 = AtomicU64::new(0);
/// The lease of the last expiry counted [ms].
static LEASE_MS: AtomicU64 = AtomicU64::new(0);

/// The lease [ms] a line of zenoh's link code names, if it reports a link closed at it.
pub fn expiry(target: &str, message: &str) -> Option<u64> {
    if target != LINK_TARGET || !message.starts_with("RX task failed") {
        return None;
    }
    let (_, rest) = message.rsplit_once("expired after ")?;
    rest.split_whitespace().next()?.parse().ok()
}

/// The links closed at their lease since the last call, and the lease of the last.
pub fn take() -> (u64, u64) {
    (
        EXPIRED.swap(0, Ordering::Relaxed),
        LEASE_MS.load(Ordering::Relaxed),
    )
}

/// Counts the links zenoh closed at their lease.
#[derive(Debug)]
pub struct Expiries;

impl<S: Subscriber> Layer<S> for Expiries {
    fn on_event(&self, event: &Event<'_>, _cx: Context<'_, S>) {
        let mut m = Message(String::new());
        event.record(&mut m);
        if let Some(ms) = expiry(event.metadata().target(), &m.0) {
            EXPIRED.fetch_add(1, Ordering::Relaxed);
            LEASE_MS.store(ms, Ordering::Relaxed);
        }
    }
}

/// The layer, listening to zenoh's link target only (at debug), whatever the log filter
/// of the rest is.
pub fn layer<S>() -> Filtered<Expiries, Targets, S>
where
    S: Subscriber + for<'a> tracing_subscriber::registry::LookupSpan<'a>,
{
    Expiries.with_filter(Targets::new().with_target(LINK_TARGET, Level::DEBUG))
}

/// The warning for `n` links closed at a lease of `lease_ms`.
pub fn describe(n: u64, lease_ms: u64) -> String {
    format!(
        "zenoh closed {n} link(s) on which nothing came for their lease ({lease_ms} ms): \
         on one host, processes whose zenoh threads did not run for that long \
         (docs/performance.md, \"two thousand in two regions\")"
    )
}

/// Log the links closed at their lease, at once for the first and then at most once per
/// [`REPORT_EVERY`], until the process ends. The hub (world-sim) runs it.
pub async fn report() {
    let mut last: Option<Instant> = None;
    loop {
        tokio::time::sleep(Duration::from_secs(1)).await;
        if last.is_some_and(|t| t.elapsed() < REPORT_EVERY) {
            continue;
        }
        let (n, lease_ms) = take();
        if n == 0 {
            continue;
        }
        tracing::warn!(expired = n, "{}", describe(n, lease_ms));
        last = Some(Instant::now());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_link_closed_at_its_lease_is_told_from_every_other_close() {
        let line = "RX task failed: tcp/127.0.0.1:17911 => tcp/127.0.0.1:38798:\
                    TransportLinkUnicastConfig { direction: Inbound, batch: BatchConfig \
                    { mtu: 8192, is_streamed: true }, priorities: None, reliability: None }: \
                    expired after 10000 milliseconds at src/unicast/universal/link.rs:531.";
        assert_eq!(expiry(LINK_TARGET, line), Some(10_000));
        // Positive controls: a peer that closed, another target, another task.
        let eof = "RX task failed: Read error on TCP link 127.0.0.1:36694 => \
                   127.0.0.1:17911: early eof at src/unicast.rs:163.";
        assert_eq!(expiry(LINK_TARGET, eof), None);
        assert_eq!(expiry("zenoh_transport::unicast::manager", line), None);
        let tx = line.replacen("RX", "TX", 1);
        assert_eq!(expiry(LINK_TARGET, &tx), None);
        assert_eq!(
            expiry(LINK_TARGET, "RX task failed: expired after soon"),
            None
        );
    }

    #[test]
    fn the_layer_counts_what_zenoh_logs_at_debug_below_an_info_filter() {
        use tracing_subscriber::filter::LevelFilter;
        use tracing_subscriber::layer::SubscriberExt as _;
        let _ = take();
        let fmt = tracing_subscriber::fmt::layer()
            .with_writer(std::io::sink)
            .with_filter(LevelFilter::INFO);
        let sub = tracing_subscriber::registry().with(fmt).with(layer());
        tracing::subscriber::with_default(sub, || {
            for _ in 0..3 {
                tracing::debug!(
                    target: LINK_TARGET,
                    "RX task failed: tcp/a => tcp/b: expired after 3000 milliseconds at x"
                );
            }
            tracing::debug!(target: LINK_TARGET, "RX task failed: early eof");
            tracing::debug!(target: "other", "RX task failed: expired after 1 milliseconds");
        });
        assert_eq!(take(), (3, 3000));
        assert_eq!(take().0, 0, "taken once");
        assert!(describe(3, 3000).starts_with("zenoh closed 3 link(s)"));
    }
}
