//! The attachment rmw_zenoh puts on every publication (and every query and reply of a
//! service): sequence number, source timestamp and the publisher's gid.
//!
//! rmw_zenoh (`attachment_helpers.cpp`, `AttachmentData::serialize_to_zbytes`) writes
//! them with zenoh-ext's serializer, in this order: `int64_t` sequence number,
//! `int64_t` source timestamp [ns since the Unix epoch], `std::array<uint8_t, 16>` gid.
//! In that format (zenoh `zenoh-ext/src/serialization.rs`, zenoh-cpp
//! `include/zenoh/api/ext/serialization.hxx`) a number is its little-endian bytes and
//! every sequence, fixed-size arrays included, is its length as LEB128 then its
//! elements. So the attachment is 33 bytes:
//!
//! ```text
//! seq: i64 LE (8) | timestamp: i64 LE (8) | 0x10 (LEB128 16) | gid (16)
//! ```
//!
//! That is the form of rmw_zenoh PR #601 (Kilted 0.6, Jazzy ≥ 0.2.4, rolling ≥ 0.6), the
//! one we send. Older releases (rolling 0.3.0, Jazzy 0.2.0–0.2.3, rolling before 0.6)
//! write each value behind its name, [`AttachmentFormat::Labelled`]:
//!
//! ```text
//! "sequence_number" i64 | "source_timestamp" i64 | "source_gid" 0x10 gid (16)
//! ```
//!
//! a string being its length as LEB128 then its UTF-8 bytes (77 bytes in all). They throw
//! on the newer form, so a peer that writes the old one cannot take what we publish
//! ([`crate::peers`] names it in the log); [`Attachment::decode_any`] reads both.

use crate::error::Ros2Error;

/// Length of an attachment as rmw_zenoh writes it [bytes].
pub const ATTACHMENT_LEN: usize = 8 + 8 + 1 + 16;

/// Which of rmw_zenoh's two attachment layouts a peer wrote (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AttachmentFormat {
    /// Positional, 33 bytes: rmw_zenoh_cpp ≥ 0.6 (Kilted), Jazzy ≥ 0.2.4, rolling ≥ 0.6.
    Positional,
    /// Each value after its name: rolling 0.3.0, Jazzy 0.2.0–0.2.3, rolling before 0.6.
    Labelled,
}

/// The names the labelled form puts before its three values, in order.
const LABELS: [&str; 3] = ["sequence_number", "source_timestamp", "source_gid"];

/// Length of an attachment in the labelled form [bytes]: the three names, each behind
/// its one-byte length, two i64, the gid's length and the gid.
pub const LABELLED_ATTACHMENT_LEN: usize = 3 + 15 + 16 + 10 + 8 + 8 + 1 + 16;

/// One publication's attachment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// Per publisher, from 1, one more for every message (`sequence_number_(1)`, `++`).
    pub sequence_number: i64,
    /// Publisher's system time at publication [ns since the Unix epoch].
    pub source_timestamp: i64,
    /// The publisher's gid ([`crate::Entity::gid`]).
    pub source_gid: [u8; 16],
}

impl Attachment {
    /// The attachment of publication `sequence_number` of the publisher `gid`, stamped
    /// `since_epoch` (its system time; a time past 2262 saturates).
    pub fn at(sequence_number: i64, since_epoch: std::time::Duration, gid: [u8; 16]) -> Attachment {
        Attachment {
            sequence_number,
            source_timestamp: i64::try_from(since_epoch.as_nanos()).unwrap_or(i64::MAX),
            source_gid: gid,
        }
    }

    /// The bytes rmw_zenoh writes.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(ATTACHMENT_LEN);
        out.extend(self.sequence_number.to_le_bytes());
        out.extend(self.source_timestamp.to_le_bytes());
        out.push(16); // LEB128 of the gid's length: one byte below 128.
        out.extend(self.source_gid);
        out
    }

    /// Parse an attachment; never panics. Accepts any LEB128 spelling of the length
    /// (zenoh's reader does) but only the length 16, and no trailing bytes.
    pub fn decode(bytes: &[u8]) -> Result<Attachment, Ros2Error> {
        let bad = |why: String| Ros2Error::Attachment(why);
        let (seq, rest) = bytes
            .split_first_chunk::<8>()
            .ok_or_else(|| bad(format!("{} bytes: no sequence number", bytes.len())))?;
        let (ts, rest) = rest
            .split_first_chunk::<8>()
            .ok_or_else(|| bad(format!("{} bytes: no timestamp", bytes.len())))?;
        let (len, rest) = leb128(rest).ok_or_else(|| bad("gid length is not LEB128".into()))?;
        if len != 16 {
            return Err(bad(format!("gid of {len} bytes, not 16")));
        }
        let (gid, rest) = rest
            .split_first_chunk::<16>()
            .ok_or_else(|| bad(format!("gid cut at {} bytes", rest.len())))?;
        if !rest.is_empty() {
            return Err(bad(format!("{} trailing bytes", rest.len())));
        }
        Ok(Attachment {
            sequence_number: i64::from_le_bytes(*seq),
            source_timestamp: i64::from_le_bytes(*ts),
            source_gid: *gid,
        })
    }
}

impl Attachment {
    /// Parse either form ([`AttachmentFormat`]), telling which it was; never panics.
    /// Bytes that start with the first name behind its length (15, `sequence_number`)
    /// are read as the labelled form, any others as the positional one: a positional
    /// attachment would need a sequence number and timestamp that spell the name.
    pub fn decode_any(bytes: &[u8]) -> Result<(Attachment, AttachmentFormat), Ros2Error> {
        let name = LABELS[0].as_bytes();
        if bytes.first() == Some(&(name.len() as u8)) && bytes.get(1..=name.len()) == Some(name) {
            decode_labelled(bytes).map(|a| (a, AttachmentFormat::Labelled))
        } else {
            Attachment::decode(bytes).map(|a| (a, AttachmentFormat::Positional))
        }
    }
}

/// The labelled form (module doc); no trailing bytes.
fn decode_labelled(bytes: &[u8]) -> Result<Attachment, Ros2Error> {
    let bad = |why: String| Ros2Error::Attachment(format!("labelled form: {why}"));
    let mut rest = bytes;
    let label = |rest: &mut &[u8], want: &str| -> Result<(), Ros2Error> {
        let (len, after) =
            leb128(rest).ok_or_else(|| bad(format!("no length of the name `{want}`")))?;
        let name = usize::try_from(len)
            .ok()
            .and_then(|n| after.get(..n))
            .ok_or_else(|| bad(format!("name of {len} bytes cut where `{want}` was due")))?;
        if name != want.as_bytes() {
            return Err(bad(format!(
                "`{}` where `{want}` was due",
                String::from_utf8_lossy(name)
            )));
        }
        *rest = &after[name.len()..];
        Ok(())
    };
    let int = |rest: &mut &[u8], what: &str| -> Result<i64, Ros2Error> {
        let (v, after) = rest
            .split_first_chunk::<8>()
            .ok_or_else(|| bad(format!("{what} cut at {} bytes", rest.len())))?;
        *rest = after;
        Ok(i64::from_le_bytes(*v))
    };
    label(&mut rest, LABELS[0])?;
    let sequence_number = int(&mut rest, "sequence number")?;
    label(&mut rest, LABELS[1])?;
    let source_timestamp = int(&mut rest, "timestamp")?;
    label(&mut rest, LABELS[2])?;
    let (len, after) = leb128(rest).ok_or_else(|| bad("gid length is not LEB128".into()))?;
    if len != 16 {
        return Err(bad(format!("gid of {len} bytes, not 16")));
    }
    let (gid, after) = after
        .split_first_chunk::<16>()
        .ok_or_else(|| bad(format!("gid cut at {} bytes", after.len())))?;
    if !after.is_empty() {
        return Err(bad(format!("{} trailing bytes", after.len())));
    }
    Ok(Attachment {
        sequence_number,
        source_timestamp,
        source_gid: *gid,
    })
}

/// An unsigned LEB128 of at most 10 bytes (a u64), and what follows it.
fn leb128(bytes: &[u8]) -> Option<(u64, &[u8])> {
    let mut v: u64 = 0;
    for (i, &b) in bytes.iter().enumerate().take(10) {
        let part = u64::from(b & 0x7f);
        // The tenth byte may only hold u64's last bit.
        if i == 9 && part > 1 {
            return None;
        }
        v |= part << (7 * i);
        if b & 0x80 == 0 {
            return Some((v, &bytes[i + 1..]));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn sample() -> Attachment {
        Attachment {
            sequence_number: 1,
            source_timestamp: 1_734_000_000_123_456_789,
            source_gid: core::array::from_fn(|i| 0xa0 + i as u8),
        }
    }

    #[test]
    fn bytes_are_zenoh_ext_serializer_layout() {
        let b = sample().encode();
        assert_eq!(b.len(), ATTACHMENT_LEN);
        assert_eq!(&b[..8], &[1, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(&b[8..16], &1_734_000_000_123_456_789i64.to_le_bytes());
        assert_eq!(b[16], 0x10);
        assert_eq!(b[17], 0xa0);
        assert_eq!(b[32], 0xaf);
        assert_eq!(Attachment::decode(&b), Ok(sample()));
    }

    #[test]
    fn a_stamp_is_nanoseconds_since_the_epoch_and_saturates() {
        use std::time::Duration;
        let a = Attachment::at(3, Duration::new(1_700_000_000, 25), [9; 16]);
        assert_eq!(a.source_timestamp, 1_700_000_000_000_000_025);
        assert_eq!((a.sequence_number, a.source_gid), (3, [9; 16]));
        assert_eq!(
            Attachment::at(1, Duration::MAX, [0; 16]).source_timestamp,
            i64::MAX
        );
        let t = crate::Time::from_unix(Duration::new(1_700_000_000, 25));
        assert_eq!((t.sec, t.nanosec), (1_700_000_000, 25));
        assert_eq!(crate::Time::from_unix(Duration::MAX).sec, i32::MAX);
    }

    #[test]
    fn negative_numbers_and_long_leb128_spellings() {
        let a = Attachment {
            sequence_number: -1,
            source_timestamp: i64::MIN,
            ..sample()
        };
        assert_eq!(Attachment::decode(&a.encode()), Ok(a));
        // 16 spelled in two LEB128 bytes (0x90 0x00) is still 16.
        let mut long = a.encode();
        long.splice(16..17, [0x90, 0x00]);
        assert_eq!(Attachment::decode(&long), Ok(a));
    }

    #[test]
    fn wrong_lengths_are_refused_beside_the_right_one() {
        let b = sample().encode();
        assert!(Attachment::decode(&b).is_ok());
        for cut in 0..b.len() {
            assert_eq!(
                Attachment::decode(&b[..cut]).map_err(|e| e.kind()),
                Err("attachment"),
                "cut {cut}"
            );
        }
        let mut longer = b.clone();
        longer.push(0);
        assert!(Attachment::decode(&longer).is_err());
        let mut other_len = b.clone();
        other_len[16] = 15;
        assert!(Attachment::decode(&other_len).is_err());
        // An unterminated LEB128 (all continuation bits).
        let mut endless = b[..16].to_vec();
        endless.extend([0xff; 17]);
        assert!(Attachment::decode(&endless).is_err());
    }

    /// The labelled form of [`sample`], written by hand from the format: each name as
    /// its length then its bytes, each i64 little endian, the gid after 0x10.
    fn labelled_golden() -> Vec<u8> {
        let mut b = vec![15];
        b.extend(b"sequence_number");
        b.extend([1, 0, 0, 0, 0, 0, 0, 0]);
        b.push(16);
        b.extend(b"source_timestamp");
        // 1_734_000_000_123_456_789 = 0x1810_67d0_1fe2_cd15.
        b.extend([0x15, 0xcd, 0xe2, 0x1f, 0xd0, 0x67, 0x10, 0x18]);
        b.push(10);
        b.extend(b"source_gid");
        b.push(16);
        b.extend(0xa0..=0xaf);
        b
    }

    #[test]
    fn both_forms_are_read_and_say_which_they_were() {
        let old = labelled_golden();
        assert_eq!(old.len(), LABELLED_ATTACHMENT_LEN);
        assert_eq!(
            Attachment::decode_any(&old),
            Ok((sample(), AttachmentFormat::Labelled))
        );
        // The positional form, also by hand.
        let mut new = vec![1, 0, 0, 0, 0, 0, 0, 0];
        new.extend([0x15, 0xcd, 0xe2, 0x1f, 0xd0, 0x67, 0x10, 0x18, 0x10]);
        new.extend(0xa0..=0xaf);
        assert_eq!(new, sample().encode());
        assert_eq!(
            Attachment::decode_any(&new),
            Ok((sample(), AttachmentFormat::Positional))
        );
        // The strict reader still takes the positional form only.
        assert!(Attachment::decode(&old).is_err());
    }

    #[test]
    fn a_cut_or_mislabelled_old_attachment_is_refused_naming_why() {
        let old = labelled_golden();
        assert!(Attachment::decode_any(&old).is_ok());
        for cut in 0..old.len() {
            assert_eq!(
                Attachment::decode_any(&old[..cut]).map_err(|e| e.kind()),
                Err("attachment"),
                "cut {cut}"
            );
        }
        let mut longer = old.clone();
        longer.push(0);
        assert!(Attachment::decode_any(&longer).is_err());
        // Another name where `source_timestamp` is due (same length).
        let mut renamed = old.clone();
        renamed[25] = b'S';
        let e = Attachment::decode_any(&renamed).expect_err("renamed");
        assert!(e.to_string().contains("`source_timestamp` was due"), "{e}");
        // A gid of 15 bytes.
        let mut short_gid = old.clone();
        short_gid[60] = 15;
        short_gid.pop();
        assert!(Attachment::decode_any(&short_gid).is_err());
        // A name length running past the end.
        let mut endless = old.clone();
        endless[0] = 0x7f;
        assert!(Attachment::decode_any(&endless).is_err());
        // Garbage of either length.
        assert!(Attachment::decode_any(&[0x0f; LABELLED_ATTACHMENT_LEN]).is_err());
        assert!(Attachment::decode_any(&[0xff; 40]).is_err());
        assert!(Attachment::decode_any(&[]).is_err());
    }

    proptest! {
        #[test]
        fn any_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..96)) {
            let _ = Attachment::decode(&bytes);
            let _ = Attachment::decode_any(&bytes);
        }

        #[test]
        fn any_bytes_after_a_first_label_never_panic(tail in proptest::collection::vec(any::<u8>(), 0..80)) {
            let mut b = vec![15];
            b.extend(b"sequence_number");
            b.extend(tail);
            let _ = Attachment::decode_any(&b);
        }

        #[test]
        fn any_attachment_round_trips(seq in any::<i64>(), ts in any::<i64>(), gid in any::<[u8; 16]>()) {
            let a = Attachment { sequence_number: seq, source_timestamp: ts, source_gid: gid };
            prop_assert_eq!(Attachment::decode(&a.encode()), Ok(a));
        }
    }
}
