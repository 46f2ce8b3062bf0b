//! CDR payloads as ROS 2 puts them on the wire: a 4-byte encapsulation header, then the
//! message in OMG CDR (version 1, "plain CDR"), aligned relative to the byte after the
//! header.
//!
//! The header is `00 01 00 00` (CDR_LE) from every ROS 2 publisher on x86 and ARM;
//! `00 00 00 00` (CDR_BE) is legal CDR and decoded too. The last two bytes are options,
//! which plain CDR leaves unused. [`decode`] checks, in this order and without panicking:
//! size, header, CDR structure (with at most 3 trailing padding bytes), then
//! [`Ros2Message::validate`].

use byteorder::{BigEndian, LittleEndian};

use crate::error::Ros2Error;
use crate::msg::Ros2Message;

/// Encapsulation header of little-endian plain CDR, what [`encode`] writes.
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Encapsulation header of big-endian plain CDR, accepted by [`decode`].
pub const CDR_BE: [u8; 4] = [0x00, 0x00, 0x00, 0x00];
/// Largest payload [`decode`] parses [bytes]: a LaserScan of
/// [`crate::MAX_SCAN_BEAMS`] ranges and as many intensities is 800 kB.
pub const MAX_PAYLOAD_BYTES: usize = 1024 * 1024;

/// The CDR_LE payload of `m`, header included.
pub fn encode<M: Ros2Message>(m: &M) -> Vec<u8> {
    let mut out = CDR_LE.to_vec();
    // These plain structs (numbers, strings, sequences, fixed arrays) always serialise
    // into a Vec; cdr-encoding fails only on serde features they do not use.
    out.extend(cdr_encoding::to_vec::<M, LittleEndian>(m).unwrap_or_default());
    out
}

/// Decode and validate a ROS 2 payload; never panics, whatever the bytes.
pub fn decode<M: Ros2Message>(bytes: &[u8]) -> Result<M, Ros2Error> {
    if bytes.len() > MAX_PAYLOAD_BYTES {
        return Err(Ros2Error::TooLarge {
            len: bytes.len(),
            max: MAX_PAYLOAD_BYTES,
        });
    }
    let Some((header, body)) = bytes.split_first_chunk::<4>() else {
        return Err(Ros2Error::Encapsulation(format!(
            "header missing: {} bytes",
            bytes.len()
        )));
    };
    // Options (bytes 2..4) are ignored: plain CDR defines none, and the spec tells a
    // reader to ignore them.
    let parsed = match [header[0], header[1]] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<M, LittleEndian>(body),
        [0x00, 0x00] => cdr_encoding::from_bytes::<M, BigEndian>(body),
        other => {
            return Err(Ros2Error::Encapsulation(format!(
                "{:02x} {:02x} is not plain CDR (00 01 little endian, 00 00 big endian)",
                other[0], other[1]
            )))
        }
    };
    let (m, used) = parsed.map_err(|e| Ros2Error::Malformed(format!("{}: {e}", M::TYPE_NAME)))?;
    // A writer may pad the payload to a multiple of 4; more than that is not this type.
    let rest = body.len().saturating_sub(used);
    if rest > 3 {
        return Err(Ros2Error::Malformed(format!(
            "{}: {rest} trailing bytes",
            M::TYPE_NAME
        )));
    }
    m.validate().map_err(|e| match e {
        Ros2Error::Invalid(s) => Ros2Error::Invalid(format!("{}: {s}", M::TYPE_NAME)),
        other => other,
    })?;
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::*;

    fn scan() -> LaserScan {
        LaserScan {
            header: Header {
                stamp: Time {
                    sec: 12,
                    nanosec: 500,
                },
                frame_id: "base_scan".into(),
            },
            angle_min: -1.5,
            angle_max: 1.5,
            angle_increment: 0.5,
            time_increment: 0.0,
            scan_time: 0.1,
            range_min: 0.1,
            range_max: 10.0,
            ranges: vec![1.0, f32::NAN, f32::INFINITY, 0.05, 11.0, 2.0, 3.0],
            intensities: vec![],
        }
    }

    #[test]
    fn twist_bytes_are_plain_cdr_le() {
        let t = Twist {
            linear: Vector3 {
                x: 1.0,
                y: 2.0,
                z: 3.0,
            },
            angular: Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.5,
            },
        };
        let b = encode(&t);
        // Header, then six f64 little endian, no padding (offset 0 is 8-aligned).
        assert_eq!(b.len(), 4 + 48);
        assert_eq!(&b[..4], &CDR_LE);
        assert_eq!(&b[4..12], &1.0f64.to_le_bytes());
        assert_eq!(&b[44..52], &0.5f64.to_le_bytes());
        assert_eq!(decode::<Twist>(&b), Ok(t));
    }

    #[test]
    fn header_string_carries_its_nul_and_aligns_what_follows() {
        let p = PoseStamped {
            header: Header {
                stamp: Time { sec: 1, nanosec: 2 },
                frame_id: "map".into(),
            },
            pose: Pose::default(),
        };
        let b = encode(&p);
        // sec, nanosec, len 4 ("map\0"), "map\0", then position.x at body offset 16.
        assert_eq!(&b[4..8], &1i32.to_le_bytes());
        assert_eq!(&b[12..16], &4u32.to_le_bytes());
        assert_eq!(&b[16..20], b"map\0");
        assert_eq!(b.len(), 4 + 16 + 7 * 8);
        assert_eq!(decode::<PoseStamped>(&b), Ok(p));
    }

    #[test]
    fn big_endian_is_read_and_other_encapsulations_are_refused() {
        let t = Twist {
            linear: Vector3 {
                x: 0.25,
                ..Vector3::default()
            },
            ..Twist::default()
        };
        let mut be = CDR_BE.to_vec();
        be.extend(0.25f64.to_be_bytes());
        be.extend([0u8; 40]);
        assert_eq!(decode::<Twist>(&be), Ok(t));
        // Control: the same body under the LE header is another value, not an error.
        let mut le_header = be.clone();
        le_header[1] = 0x01;
        assert_ne!(decode::<Twist>(&le_header), Ok(t));
        for bad in [[0x00, 0x02], [0x00, 0x03], [0x00, 0x0a], [0x01, 0x01]] {
            let mut b = be.clone();
            b[0] = bad[0];
            b[1] = bad[1];
            assert_eq!(
                decode::<Twist>(&b).map_err(|e| e.kind()),
                Err("encapsulation")
            );
        }
        assert_eq!(
            decode::<Twist>(&[0x00, 0x01]).map_err(|e| e.kind()),
            Err("encapsulation")
        );
    }

    #[test]
    fn scan_round_trips_with_nan_and_inf_beams() {
        let s = scan();
        let b = encode(&s);
        let back = decode::<LaserScan>(&b).expect("valid scan");
        assert_eq!(back.ranges.len(), 7);
        assert!(back.ranges[1].is_nan());
        assert_eq!(back.ranges[2], f32::INFINITY);
        assert_eq!(back.header.frame_id, "base_scan");
        assert_eq!(back.range_max, 10.0);
    }

    #[test]
    fn inconsistent_scans_are_refused_beside_a_valid_one() {
        assert!(decode::<LaserScan>(&encode(&scan())).is_ok());
        let cases: Vec<(&str, LaserScan)> = vec![
            (
                "angle_increment",
                LaserScan {
                    angle_increment: 0.0,
                    ..scan()
                },
            ),
            (
                "range_min",
                LaserScan {
                    range_min: 20.0,
                    ..scan()
                },
            ),
            (
                "range_min",
                LaserScan {
                    range_min: -1.0,
                    ..scan()
                },
            ),
            (
                "angle_min",
                LaserScan {
                    angle_min: f32::NAN,
                    ..scan()
                },
            ),
            (
                "range_max",
                LaserScan {
                    range_max: f32::INFINITY,
                    ..scan()
                },
            ),
            (
                "ranges exceed",
                LaserScan {
                    ranges: vec![1.0; MAX_SCAN_BEAMS + 1],
                    ..scan()
                },
            ),
            (
                "frame_id",
                LaserScan {
                    header: Header {
                        frame_id: "f".repeat(MAX_FRAME_ID_BYTES + 1),
                        ..Header::default()
                    },
                    ..scan()
                },
            ),
            (
                "nanosec",
                LaserScan {
                    header: Header {
                        stamp: Time {
                            sec: 0,
                            nanosec: 1_000_000_000,
                        },
                        ..Header::default()
                    },
                    ..scan()
                },
            ),
        ];
        for (why, s) in cases {
            match decode::<LaserScan>(&encode(&s)) {
                Err(Ros2Error::Invalid(msg)) => assert!(msg.contains(why), "{why}: {msg}"),
                other => panic!("{why}: expected Invalid, got {other:?}"),
            }
        }
        // Boundaries that are fine: exactly the limits, and a negative increment.
        let edge = LaserScan {
            ranges: vec![1.0; MAX_SCAN_BEAMS],
            angle_increment: -0.001,
            range_min: 10.0,
            header: Header {
                frame_id: "f".repeat(MAX_FRAME_ID_BYTES),
                ..Header::default()
            },
            ..scan()
        };
        assert!(decode::<LaserScan>(&encode(&edge)).is_ok());
    }

    #[test]
    fn non_finite_physics_is_refused_beside_finite() {
        let ok = Odometry {
            child_frame_id: "base_link".into(),
            ..Odometry::default()
        };
        assert!(decode::<Odometry>(&encode(&ok)).is_ok());
        let mut bad = ok.clone();
        bad.twist.twist.linear.x = f64::NAN;
        assert_eq!(
            decode::<Odometry>(&encode(&bad)).map_err(|e| e.kind()),
            Err("invalid")
        );
        let mut bad = ok.clone();
        bad.pose.pose.orientation.w = f64::INFINITY;
        assert_eq!(
            decode::<Odometry>(&encode(&bad)).map_err(|e| e.kind()),
            Err("invalid")
        );
        // Covariance is not checked (drivers put -1 or NaN for unknown).
        let mut cov = ok.clone();
        cov.pose.covariance.0[35] = f64::NAN;
        assert!(decode::<Odometry>(&encode(&cov)).is_ok());
    }

    #[test]
    fn odometry_covariance_is_36_doubles_without_length() {
        let mut o = Odometry::default();
        o.pose.covariance.0[0] = 7.0;
        o.pose.covariance.0[35] = 9.0;
        let b = encode(&o);
        // Header (4+4+4+1 -> pad to 16) + child_frame_id (4+1 -> pad to 24) + pose 56 +
        // 36*8 + twist 48 + 36*8.
        assert_eq!(b.len(), 4 + 24 + 56 + 288 + 48 + 288);
        let back = decode::<Odometry>(&b).expect("valid");
        assert_eq!(back.pose.covariance.0[0], 7.0);
        assert_eq!(back.pose.covariance.0[35], 9.0);
    }

    #[test]
    fn truncation_and_trailing_garbage_are_malformed() {
        let b = encode(&scan());
        for cut in 4..b.len() - 3 {
            let r = decode::<LaserScan>(&b[..cut]);
            assert!(r.is_err(), "cut at {cut} decoded");
        }
        // Up to three padding bytes are accepted, four are not.
        let mut padded = b.clone();
        padded.extend([0, 0, 0]);
        assert!(decode::<LaserScan>(&padded).is_ok());
        padded.push(0);
        assert_eq!(
            decode::<LaserScan>(&padded).map_err(|e| e.kind()),
            Err("malformed")
        );
        let huge = vec![0u8; MAX_PAYLOAD_BYTES + 1];
        assert_eq!(
            decode::<LaserScan>(&huge).map_err(|e| e.kind()),
            Err("too_large")
        );
    }

    #[test]
    fn a_huge_claimed_sequence_fails_fast() {
        // A TFMessage claiming 4 billion transforms, with none behind it.
        let mut b = CDR_LE.to_vec();
        b.extend(u32::MAX.to_le_bytes());
        assert_eq!(
            decode::<TFMessage>(&b).map_err(|e| e.kind()),
            Err("malformed")
        );
        let many = TFMessage {
            transforms: vec![TransformStamped::default(); MAX_TRANSFORMS + 1],
        };
        let b = encode(&many);
        // Control: one fewer is fine.
        let fewer = TFMessage {
            transforms: vec![TransformStamped::default(); MAX_TRANSFORMS],
        };
        assert!(decode::<TFMessage>(&encode(&fewer)).is_ok());
        assert_eq!(
            decode::<TFMessage>(&b).map_err(|e| e.kind()),
            Err("invalid")
        );
    }

    mod fuzz {
        use super::*;
        use proptest::prelude::*;

        fn all(bytes: &[u8]) {
            let _ = decode::<Twist>(bytes);
            let _ = decode::<TwistStamped>(bytes);
            let _ = decode::<PoseStamped>(bytes);
            let _ = decode::<Odometry>(bytes);
            let _ = decode::<LaserScan>(bytes);
            let _ = decode::<TFMessage>(bytes);
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(2000))]
            #[test]
            fn random_bytes_never_panic(mut bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
                all(&bytes);
                // The same body behind a valid header reaches the CDR parser.
                if bytes.len() >= 4 {
                    bytes[..4].copy_from_slice(&CDR_LE);
                    all(&bytes);
                }
            }

            #[test]
            fn mutated_valid_payloads_never_panic(
                flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8),
                cut in any::<usize>(),
            ) {
                let tf = TFMessage { transforms: vec![TransformStamped {
                    child_frame_id: "base_link".into(), ..TransformStamped::default() }; 2] };
                for mut b in [encode(&scan()), encode(&tf), encode(&Odometry::default())] {
                    for &(at, v) in &flips {
                        let i = at % b.len();
                        b[i] ^= v;
                    }
                    b.truncate(cut % (b.len() + 1));
                    all(&b);
                }
            }
        }
    }
}
