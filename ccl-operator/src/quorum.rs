//! When the robots' parameter sets say the operator's state was lost.
//!
//! A robot running a set newer than the operator's state means the state was lost (a
//! restart without its file): the operator then starts a new epoch past it
//! ([`crate::state::ParamState::move_past`]). One robot's word is not enough: a single
//! compromised robot reporting a huge (epoch, version) would push the epoch, and every
//! later set would carry it. So the operator moves past only a stamp that more than half
//! of the live robots, heard recently, run (or a newer one).

use std::collections::BTreeSet;

use fluidswarm_protocol::ParamStamp;

/// Who votes: the stamps reported (`report`) by the robots `following` (heard recently)
/// that have a body in the world (`bodies`), and how many of `alive` have one. A live
/// token on a spare id of the budget is no robot: it neither votes nor counts.
pub fn voters(
    bodies: &BTreeSet<u32>,
    following: &[u32],
    alive: &BTreeSet<u32>,
    report: impl Fn(u32) -> Option<ParamStamp>,
) -> (Vec<ParamStamp>, usize) {
    let heard = following
        .iter()
        .filter(|r| bodies.contains(r))
        .filter_map(|&r| report(r))
        .collect();
    (heard, alive.intersection(bodies).count())
}

/// The newest stamp that more than half of `alive` robots run, taken from the stamps of
/// those heard recently (`heard`, one per robot), if it is newer than `ours`.
pub fn majority_past(heard: &[ParamStamp], alive: usize, ours: ParamStamp) -> Option<ParamStamp> {
    let mut newer: Vec<ParamStamp> = heard.iter().copied().filter(|s| *s > ours).collect();
    // More than half of the live robots (and of those heard, if more were heard).
    let need = alive.max(heard.len()) / 2 + 1;
    if newer.len() < need {
        return None;
    }
    newer.sort_unstable_by(|a, b| b.cmp(a));
    // `need` robots run this stamp or a newer one.
    newer.get(need - 1).copied()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn st(epoch: u32, version: u64) -> ParamStamp {
        ParamStamp { epoch, version }
    }

    #[test]
    fn spare_ids_without_a_body_neither_vote_nor_count() {
        // 8 robots with bodies run the CCL's own e1.v1; 12 spare ids hold live tokens
        // and report a genuinely sealed e1.v9 (a set of an earlier run).
        let ours = st(1, 1);
        let bodies: BTreeSet<u32> = (0..8).collect();
        let all: Vec<u32> = (0..20).collect();
        let alive: BTreeSet<u32> = (0..20).collect();
        let report = |r: u32| Some(if r < 8 { st(1, 1) } else { st(1, 9) });
        let (heard, n) = voters(&bodies, &all, &alive, report);
        assert_eq!((heard.len(), n), (8, 8));
        assert_eq!(majority_past(&heard, n, ours), None);
        // Control: were they robots with bodies, their 12 of 20 would move the CCL.
        let (heard, n) = voters(&alive, &all, &alive, report);
        assert_eq!((heard.len(), n), (20, 20));
        assert_eq!(majority_past(&heard, n, ours), Some(st(1, 9)));
        // A robot with a body that was not heard recently does not vote either.
        let (heard, _) = voters(&bodies, &all[..4], &alive, report);
        assert_eq!(heard.len(), 4);
    }

    #[test]
    fn one_robot_cannot_push_the_epoch() {
        let ours = st(1, 4);
        let mut heard = vec![st(1, 4); 4];
        heard.push(st(u32::MAX, u64::MAX));
        assert_eq!(majority_past(&heard, 5, ours), None);
        // Even when it is the only one heard yet, the live robots count.
        assert_eq!(majority_past(&[st(u32::MAX, u64::MAX)], 5, ours), None);
    }

    #[test]
    fn a_majority_on_a_newer_set_moves_past_the_stamp_they_share() {
        let ours = st(1, 1);
        // A lost state: three of five robots run (1, 7), one liar claims more.
        let heard = [st(1, 7), st(1, 7), st(1, 7), st(1, 1), st(9, 9)];
        assert_eq!(majority_past(&heard, 5, ours), Some(st(1, 7)));
        // Two of five are not enough.
        let heard = [st(1, 7), st(1, 7), st(1, 1), st(1, 1), st(1, 1)];
        assert_eq!(majority_past(&heard, 5, ours), None);
        // Mixed newer stamps: the one more than half run at least.
        let heard = [st(2, 3), st(1, 9), st(1, 8), st(1, 1)];
        assert_eq!(majority_past(&heard, 4, ours), Some(st(1, 8)));
        assert_eq!(majority_past(&[], 0, ours), None);
        assert_eq!(majority_past(&[st(1, 5)], 1, ours), Some(st(1, 5)));
    }
}
