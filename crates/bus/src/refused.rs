//! Sessions the hub refused, for the operator's log.
//!
//! zenoh 1.10 reports a failed handshake only at debug level of its own targets (e.g.
//! "UsrPwd extension - Recv OpenSyn. Invalid password."), without the user or the peer's
//! address, and a connection turned away because every handshake slot is taken only at
//! trace level. [`layer`] listens to those targets whatever `RUST_LOG` says, counts each
//! refusal by its reason, and [`report`] logs the counts at warn level: the first refusal
//! at once, then at most once per [`REPORT_EVERY`]. Neither the user nor the address is
//! in what zenoh reports; docs/reliability.md says so.

use std::collections::BTreeMap;
use std::fmt;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::filter::{Filtered, Targets};
use tracing_subscriber::layer::{Context, Layer};

/// Where zenoh reports a handshake that failed (authentication, a malformed open).
pub const ACCEPT_TARGET: &str = "zenoh_transport::unicast::establishment::accept";
/// Where zenoh reports a connection closed for want of a handshake slot or time.
pub const MANAGER_TARGET: &str = "zenoh_transport::unicast::manager";
/// The refusals are logged at most this often.
pub const REPORT_EVERY: Duration = Duration::from_secs(10);
/// Longest reason kept (zenoh's messages are short; a long one is cut).
const MAX_REASON: usize = 120;
/// Distinct reasons counted at most; more are counted as "other".
const MAX_REASONS: usize = 32;

static COUNTS: Mutex<BTreeMap<String, u64>> = Mutex::new(BTreeMap::new());

/// The refusal an event of zenoh's handshake code reports, if it is one.
pub fn refusal(target: &str, message: &str) -> Option<String> {
    let reason = if target == ACCEPT_TARGET {
        // Every failed step of the accepting side; a successful one says "accepted".
        if message.contains("accepted") {
            return None;
        }
        message
    } else if target == MANAGER_TARGET {
        if message.starts_with("Closing link for preventing potential DoS") {
            "every handshake slot is taken (accept_pending): connection closed at once"
        } else if message.starts_with("Failed to accept link before deadline") {
            "handshake not finished before accept_timeout"
        } else {
            return None;
        }
    } else {
        return None;
    };
    let mut r: String = reason.trim().chars().take(MAX_REASON).collect();
    if r.is_empty() {
        r = "unknown".into();
    }
    Some(r)
}

fn count(reason: String) {
    let mut c = COUNTS.lock().unwrap_or_else(|e| e.into_inner());
    let key = if c.len() < MAX_REASONS || c.contains_key(&reason) {
        reason
    } else {
        "other".into()
    };
    *c.entry(key).or_insert(0) += 1;
}

/// The refusals counted since the last call, by reason.
pub fn take() -> BTreeMap<String, u64> {
    std::mem::take(&mut *COUNTS.lock().unwrap_or_else(|e| e.into_inner()))
}

/// The `message` field of a tracing event (also read by [`crate::expired`]).
pub(crate) struct Message(pub(crate) String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }
    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0 = value.to_owned();
        }
    }
}

/// Counts the refusals zenoh reports.
#[derive(Debug)]
pub struct Refusals;

impl<S: Subscriber> Layer<S> for Refusals {
    fn on_event(&self, event: &Event<'_>, _cx: Context<'_, S>) {
        let mut m = Message(String::new());
        event.record(&mut m);
        if let Some(r) = refusal(event.metadata().target(), &m.0) {
            count(r);
        }
    }
}

/// The layer, listening to zenoh's handshake targets only (at debug, and trace for the
/// slot refusals), whatever the log filter of the rest is.
pub fn layer<S>() -> Filtered<Refusals, Targets, S>
where
    S: Subscriber + for<'a> tracing_subscriber::registry::LookupSpan<'a>,
{
    let targets = Targets::new()
        .with_target(ACCEPT_TARGET, Level::DEBUG)
        .with_target(MANAGER_TARGET, Level::TRACE);
    Refusals.with_filter(targets)
}

/// One line for `counts`: "3 × Invalid password.; 1 × …".
pub fn describe(counts: &BTreeMap<String, u64>) -> String {
    counts
        .iter()
        .map(|(r, n)| format!("{n} × {r}"))
        .collect::<Vec<_>>()
        .join("; ")
}

/// Log the refusals counted, at once for the first and then at most once per
/// [`REPORT_EVERY`], until the process ends. The hub (world-sim) runs it.
pub async fn report() {
    let mut last: Option<Instant> = None;
    loop {
        tokio::time::sleep(Duration::from_secs(1)).await;
        // Counts not yet due stay counted: the hub's last line at the end takes them.
        if last.is_some_and(|t| t.elapsed() < REPORT_EVERY) {
            continue;
        }
        let counts = take();
        if counts.is_empty() {
            continue;
        }
        let total: u64 = counts.values().sum();
        tracing::warn!(
            refused = total,
            "the hub refused {total} session(s): {} (zenoh reports neither user nor address)",
            describe(&counts)
        );
        last = Some(Instant::now());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenohs_handshake_failures_are_counted_by_reason_and_nothing_else() {
        assert_eq!(
            refusal(
                ACCEPT_TARGET,
                "UsrPwd extension - Recv OpenSyn. Invalid password."
            ),
            Some("UsrPwd extension - Recv OpenSyn. Invalid password.".into())
        );
        assert_eq!(
            refusal(
                MANAGER_TARGET,
                "Closing link for preventing potential DoS: tcp/…"
            ),
            Some(
                "every handshake slot is taken (accept_pending): connection closed at once".into()
            )
        );
        assert!(refusal(
            MANAGER_TARGET,
            "Failed to accept link before deadline (5000ms)"
        )
        .is_some_and(|r| r.contains("accept_timeout")));
        // Positive controls: what is not a refusal is not counted.
        assert_eq!(refusal(MANAGER_TARGET, "Accepting link... tcp/…"), None);
        assert_eq!(
            refusal(
                ACCEPT_TARGET,
                "New transport link accepted from a to b: tcp"
            ),
            None
        );
        assert_eq!(refusal("zenoh::net::routing", "Invalid password."), None);
    }

    #[test]
    fn the_layer_counts_what_zenoh_logs_at_debug_below_an_info_filter() {
        use tracing_subscriber::filter::LevelFilter;
        use tracing_subscriber::layer::SubscriberExt as _;
        let _ = take();
        // The rest of the log at info: the refusal layer still sees zenoh's debug line.
        let fmt = tracing_subscriber::fmt::layer()
            .with_writer(std::io::sink)
            .with_filter(LevelFilter::INFO);
        let sub = tracing_subscriber::registry().with(fmt).with(layer());
        tracing::subscriber::with_default(sub, || {
            tracing::debug!(target: ACCEPT_TARGET, "UsrPwd extension - Recv OpenSyn. Invalid user.");
            tracing::debug!(target: ACCEPT_TARGET, "UsrPwd extension - Recv OpenSyn. Invalid user.");
            tracing::trace!(target: MANAGER_TARGET, "Accepting link... tcp/x");
            tracing::debug!(target: "other", "UsrPwd extension - Recv OpenSyn. Invalid user.");
        });
        let got = take();
        assert_eq!(
            got.get("UsrPwd extension - Recv OpenSyn. Invalid user."),
            Some(&2),
            "{got:?}"
        );
        assert_eq!(got.len(), 1, "{got:?}");
        assert!(take().is_empty(), "taken once");
        assert_eq!(
            describe(&got),
            "2 × UsrPwd extension - Recv OpenSyn. Invalid user."
        );
    }
}
