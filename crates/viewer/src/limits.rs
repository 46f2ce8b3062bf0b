//! How many connections the gate ([`crate::gate`]) holds: at most [`MAX_CONNECTIONS`] in
//! all and [`MAX_PER_ADDRESS`] from one source address, handshakes included.
//!
//! A connection over either cap is closed at once, with a line in the reject log; the
//! gate never stops accepting to wait for a slot. Waiting was what let idle connections
//! lock the token holder out (issue 28, F3): 64 of them held every slot for the
//! handshake deadline, and the token holder's connection queued in the kernel behind all
//! the others. Now one address holds at most 16 slots, each at most
//! [`crate::gate::HANDSHAKE_WITHIN`] unless it completes its handshake with the token,
//! so a client from any other address finds a slot, and one from the same address does
//! once the deadline has closed the idle ones.
//!
//! Plain state: [`Slots::take`] is decided by value; the gate holds the [`Slot`] for as
//! long as the connection lives.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::{Arc, Mutex, MutexGuard};

/// Connections through the gate at most, handshakes included.
pub const MAX_CONNECTIONS: usize = 64;
/// Connections from one source address at most, handshakes included: a browser opens one
/// per Foxglove tab, and an operator's few tabs and tools stay well below it, while one
/// address can hold at most a quarter of [`MAX_CONNECTIONS`].
pub const MAX_PER_ADDRESS: usize = 16;

/// Why [`Slots::take`] found no slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Full {
    /// The address already holds this many connections.
    Address(usize),
    /// The gate holds this many connections in all.
    Total(usize),
}

impl Full {
    /// The reject log's kind.
    pub fn kind(&self) -> &'static str {
        match self {
            Full::Address(_) => "per_address",
            Full::Total(_) => "full",
        }
    }

    /// What the reject log says about a connection from `ip` refused so.
    pub fn describe(&self, ip: IpAddr) -> String {
        match self {
            Full::Address(n) => format!(
                "{ip} already holds {n} connections to the view (MAX_PER_ADDRESS); \
                 its next one was closed"
            ),
            Full::Total(n) => format!(
                "the view holds {n} connections (MAX_CONNECTIONS); one from {ip} was closed"
            ),
        }
    }
}

#[derive(Debug, Default)]
struct Held {
    total: usize,
    by_address: HashMap<IpAddr, usize>,
}

/// The gate's connection slots, shared by its accept loop and its connections.
#[derive(Debug)]
pub struct Slots {
    total: usize,
    per_address: usize,
    held: Mutex<Held>,
}

/// One connection's slot, given back when dropped.
#[derive(Debug)]
pub struct Slot {
    slots: Arc<Slots>,
    ip: IpAddr,
}

impl Slots {
    /// At most `total` connections, `per_address` of them from one address.
    pub fn new(total: usize, per_address: usize) -> Arc<Slots> {
        Arc::new(Slots {
            total,
            per_address,
            held: Mutex::new(Held::default()),
        })
    }

    fn lock(&self) -> MutexGuard<'_, Held> {
        // Only counts behind the lock: a panic elsewhere leaves them usable.
        self.held.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A slot for a connection from `ip`, or which cap it would pass. The address's cap is
    /// checked first, so that a flood from one address is named as such.
    pub fn take(self: &Arc<Self>, ip: IpAddr) -> Result<Slot, Full> {
        let mut held = self.lock();
        let mine = held.by_address.get(&ip).copied().unwrap_or(0);
        if mine >= self.per_address {
            return Err(Full::Address(mine));
        }
        if held.total >= self.total {
            return Err(Full::Total(held.total));
        }
        held.total += 1;
        *held.by_address.entry(ip).or_default() += 1;
        Ok(Slot {
            slots: self.clone(),
            ip,
        })
    }

    /// Connections held in all, and from `ip`.
    pub fn held(&self, ip: IpAddr) -> (usize, usize) {
        let held = self.lock();
        (held.total, held.by_address.get(&ip).copied().unwrap_or(0))
    }

    /// Addresses holding at least one connection (the map forgets the others).
    pub fn addresses(&self) -> usize {
        self.lock().by_address.len()
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        let mut held = self.slots.lock();
        held.total = held.total.saturating_sub(1);
        if let Some(n) = held.by_address.get_mut(&self.ip) {
            *n = n.saturating_sub(1);
            if *n == 0 {
                held.by_address.remove(&self.ip);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ip(s: &str) -> IpAddr {
        s.parse().expect("an address")
    }

    #[test]
    fn one_address_holds_its_share_and_another_still_gets_in() {
        let slots = Slots::new(4, 2);
        let (a, b) = (ip("127.0.0.1"), ip("127.0.0.2"));
        let first = [slots.take(a), slots.take(a)];
        assert!(first.iter().all(Result::is_ok), "{first:?}");
        let refused = slots.take(a).expect_err("a third from the same address");
        assert_eq!(refused, Full::Address(2));
        assert_eq!(refused.kind(), "per_address");
        assert!(refused.describe(a).contains("127.0.0.1 already holds 2"));
        // Positive control: another address is let in while the first is at its cap.
        let other = slots.take(b).expect("another address");
        assert_eq!(slots.held(a), (3, 2));
        drop(first);
        assert_eq!(slots.held(a), (1, 0), "given back when the connections end");
        assert!(slots.take(a).is_ok(), "the address has its slots again");
        drop(other);
        assert_eq!(
            slots.addresses(),
            0,
            "no address is remembered without a connection"
        );
    }

    #[test]
    fn the_total_caps_many_addresses_and_frees_as_they_leave() {
        let slots = Slots::new(3, 2);
        let held: Vec<Slot> = ["10.0.0.1", "10.0.0.2", "10.0.0.3"]
            .iter()
            .map(|a| slots.take(ip(a)).expect("below both caps"))
            .collect();
        let e = slots.take(ip("10.0.0.4")).expect_err("the gate is full");
        assert_eq!((e, e.kind()), (Full::Total(3), "full"));
        assert!(e.describe(ip("10.0.0.4")).contains("from 10.0.0.4"));
        drop(held);
        assert_eq!(slots.held(ip("10.0.0.1")), (0, 0));
        assert!(slots.take(ip("10.0.0.4")).is_ok());
    }

    #[test]
    fn the_documented_caps_leave_room_for_other_addresses() {
        const { assert!(MAX_PER_ADDRESS * 4 <= MAX_CONNECTIONS) };
        let slots = Slots::new(MAX_CONNECTIONS, MAX_PER_ADDRESS);
        let flood = ip("127.0.0.1");
        let held: Vec<Slot> = (0..400).filter_map(|_| slots.take(flood).ok()).collect();
        assert_eq!(held.len(), MAX_PER_ADDRESS);
        assert!(
            slots.take(ip("127.0.0.2")).is_ok(),
            "the token holder's slot"
        );
    }
}
