//! Fanuc simple_message codec: REP-I0006 vectors, pinned hex of every message, the layout table,
//! round trips, fragmentation and hostile bytes.

use palpate_adapters::fanuc::wire::{
    Body, CartMove, CartMoveReply, CartState, CommType, Decoder, Frame, Heartbeat, JointPosition,
    JointTrajPt, LAYOUTS, MotionDone, MotionResult, Ping, Pose, RejectReason, ReplyCode, Reset,
    RobotMode, RobotStatus, Termination, TriState, WireError, decode_frame, layout_table_markdown,
};
use proptest::prelude::*;

fn hex(bytes: &[u8]) -> String {
    bytes
        .chunks(4)
        .map(|w| w.iter().map(|b| format!("{b:02X}")).collect::<String>())
        .collect::<Vec<_>>()
        .join(" ")
}

fn unhex(s: &str) -> Vec<u8> {
    let digits: Vec<u8> = s.bytes().filter(u8::is_ascii_hexdigit).collect();
    digits
        .chunks(2)
        .map(|p| u8::from_str_radix(std::str::from_utf8(p).unwrap_or("00"), 16).unwrap_or(0))
        .collect()
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
        .max(1000)
}

fn status_rep() -> RobotStatus {
    RobotStatus {
        drives_powered: TriState::True,
        e_stopped: TriState::Unknown,
        error_code: 0,
        in_error: TriState::False,
        in_motion: TriState::False,
        mode: RobotMode::Auto,
        motion_possible: TriState::True,
    }
}

fn pose() -> Pose {
    Pose::new(412.5, -3.25, 38.0, 180.0, 0.0, -90.0)
}

/// One of every message, named.
fn samples() -> Vec<(&'static str, Frame)> {
    vec![
        (
            "ping_request_empty",
            Frame::request(Body::Ping(Ping::Empty)),
        ),
        (
            "ping_request_dummy",
            Frame::request(Body::Ping(Ping::Dummy([0; 10]))),
        ),
        (
            "ping_reply_empty",
            Frame::reply(Body::Ping(Ping::Empty), true),
        ),
        (
            "joint_position_topic",
            Frame::topic(Body::JointPosition(JointPosition {
                seq: 0,
                joints_rad: [0.5; 10],
            })),
        ),
        (
            "relay_success_reply_seq5",
            Frame::reply(
                Body::JointPosition(JointPosition {
                    seq: 5,
                    joints_rad: [0.0; 10],
                }),
                true,
            ),
        ),
        (
            "stop_trajectory",
            Frame::request(Body::JointTrajPt(JointTrajPt::stop())),
        ),
        ("status_rep", Frame::topic(Body::Status(status_rep()))),
        (
            "cart_move",
            Frame::request(Body::CartMove(CartMove {
                seq: 7,
                target: pose(),
                speed_mm_s: 10.0,
                termination: Termination::Fine,
                uframe: 8,
                utool: 8,
            })),
        ),
        (
            "cart_move_cnt50",
            Frame::request(Body::CartMove(CartMove {
                seq: 8,
                target: pose(),
                speed_mm_s: 20.0,
                termination: Termination::Cnt(50),
                uframe: 8,
                utool: 8,
            })),
        ),
        (
            "cart_move_reply_accepted",
            Frame::reply(
                Body::CartMoveReply(CartMoveReply {
                    seq: 7,
                    reason: RejectReason::Accepted,
                    alarm_code: 0,
                }),
                true,
            ),
        ),
        (
            "cart_move_reply_soft_limit",
            Frame::reply(
                Body::CartMoveReply(CartMoveReply {
                    seq: 7,
                    reason: RejectReason::SoftLimit,
                    alarm_code: 15017,
                }),
                false,
            ),
        ),
        (
            "cart_state",
            Frame::topic(Body::CartState(CartState {
                seq: 41,
                pose: pose(),
                in_motion: true,
                done_seq: 6,
            })),
        ),
        (
            "heartbeat",
            Frame::topic(Body::Heartbeat(Heartbeat {
                seq: 3,
                time_ms: 300,
            })),
        ),
        (
            "reset_request",
            Frame::request(Body::Reset(Reset {
                seq: 1,
                alarm_code: 0,
            })),
        ),
        (
            "reset_reply_refused",
            Frame::reply(
                Body::Reset(Reset {
                    seq: 1,
                    alarm_code: 11001,
                }),
                false,
            ),
        ),
        (
            "motion_done",
            Frame::topic(Body::MotionDone(MotionDone {
                seq: 7,
                result: MotionResult::Completed,
                alarm_code: 0,
                pose: pose(),
            })),
        ),
    ]
}

#[test]
fn rep_i0006_status_vector() {
    let expected = unhex(
        "00000028 0000000D 00000001 00000000 00000001 FFFFFFFF 00000000 00000000 00000000 00000002 00000001",
    );
    let frame = Frame::topic(Body::Status(status_rep()));
    assert_eq!(frame.to_bytes(), expected);
    let (decoded, used) = decode_frame(&expected).expect("REP STATUS decodes");
    assert_eq!(used, 44);
    assert_eq!(decoded, frame);
}

#[test]
fn rep_i0006_joint_traj_pt_vector() {
    let bytes = unhex(
        "00000040 0000000B 00000002 00000000 00000001 A7600000 3EA7CDE8 BF5D9E57 C0490FDB 3F34815F C0490FDB \
         00000000 00000000 00000000 00000000 3DCCCCCD 40A00000",
    );
    let (frame, used) = decode_frame(&bytes).expect("REP JOINT_TRAJ_PT decodes");
    assert_eq!(used, 68);
    let Body::JointTrajPt(pt) = frame.body else {
        panic!("wrong body {frame:?}")
    };
    assert_eq!(pt.seq, 1);
    assert_eq!(pt.velocity_fraction.to_bits(), 0x3DCC_CCCD);
    assert_eq!(pt.duration_s.to_bits(), 0x40A0_0000);
    assert_eq!(frame.to_bytes(), bytes, "re-encoding is bit-exact");
}

#[test]
fn reference_vectors_stop_ping_relay_reply() {
    let stop = unhex(&format!(
        "00000040 0000000B 00000002 00000000 FFFFFFFC {}",
        "00000000 ".repeat(12)
    ));
    assert_eq!(
        Frame::request(Body::JointTrajPt(JointTrajPt::stop())).to_bytes(),
        stop
    );
    let ping = unhex(&format!(
        "00000034 00000001 00000002 00000000 {}",
        "00000000 ".repeat(10)
    ));
    assert_eq!(
        Frame::request(Body::Ping(Ping::Dummy([0; 10]))).to_bytes(),
        ping
    );
    let reply = unhex(&format!(
        "00000038 0000000A 00000003 00000001 00000005 {}",
        "00000000 ".repeat(10)
    ));
    let (frame, _) = decode_frame(&reply).expect("relay reply decodes");
    assert_eq!(frame.comm_type, CommType::Reply);
    assert_eq!(frame.reply_code, ReplyCode::Success);
    assert_eq!(
        frame.body,
        Body::JointPosition(JointPosition {
            seq: 5,
            joints_rad: [0.0; 10]
        })
    );
}

#[test]
fn ping_empty_and_dummy_both_decode() {
    let empty = unhex("0000000C 00000001 00000002 00000000");
    let (frame, used) = decode_frame(&empty).expect("empty ping");
    assert_eq!((frame.body, used), (Body::Ping(Ping::Empty), 16));
    let mut dummy = unhex("00000034 00000001 00000002 00000000");
    for i in 0..10_i32 {
        dummy.extend_from_slice(&(i * 7).to_be_bytes());
    }
    let (frame, used) = decode_frame(&dummy).expect("dummy ping");
    assert_eq!(used, 56);
    assert_eq!(
        frame.body,
        Body::Ping(Ping::Dummy([0, 7, 14, 21, 28, 35, 42, 49, 56, 63]))
    );
}

#[test]
fn hex_vectors_of_every_message() {
    let text: String = samples()
        .iter()
        .map(|(name, frame)| format!("{name}: {}\n", hex(&frame.to_bytes())))
        .collect();
    insta::assert_snapshot!("fanuc_hex_vectors", text);
}

#[test]
fn layout_table_is_pinned_and_in_the_docs() {
    let table = layout_table_markdown();
    insta::assert_snapshot!("fanuc_layout_table", table);
    let docs = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../docs/protocol-fanuc.md"
    ))
    .expect("docs/protocol-fanuc.md exists");
    assert!(
        docs.contains(&table),
        "docs/protocol-fanuc.md must contain layout_table_markdown() verbatim"
    );
}

#[test]
fn a_rejection_reason_reads_as_words_with_its_wire_code() {
    assert_eq!(
        RejectReason::StepTooLong.to_string(),
        "step too long (reason 4)"
    );
    assert_eq!(
        RejectReason::BelowFloor.to_string(),
        "target below the depth floor (reason 3)"
    );
    assert_eq!(
        RejectReason::Other(42).to_string(),
        "unknown reason (reason 42)"
    );
}

#[test]
fn encoded_sizes_match_layouts() {
    for (name, frame) in samples() {
        let bytes = frame.to_bytes();
        let length = i32::from_be_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]);
        let layout = LAYOUTS
            .iter()
            .find(|l| l.msg_type == frame.body.msg_type() && l.length == length)
            .unwrap_or_else(|| {
                panic!(
                    "{name}: no layout with msg_type {} length {length}",
                    frame.body.msg_type()
                )
            });
        assert_eq!(
            bytes.len(),
            usize::try_from(layout.length).unwrap_or(0) + 4,
            "{name}"
        );
        let last = layout.fields.last().map_or(16, |f| {
            let words = f.ty.split_once('[').map_or(1, |(_, n)| {
                n.trim_end_matches(']').parse::<usize>().unwrap_or(1)
            });
            f.offset + 4 * words
        });
        assert_eq!(
            last,
            bytes.len(),
            "{name}: layout fields end at the frame end"
        );
    }
}

#[test]
fn fatal_lengths_are_typed_and_sticky() {
    for (prefix, expected) in [
        (-1_i32, WireError::NegativeLength { length: -1 }),
        (4, WireError::LengthTooShort { length: 4 }),
        (
            100_000,
            WireError::LengthTooLarge {
                length: 100_000,
                max: palpate_adapters::fanuc::wire::MAX_LENGTH,
            },
        ),
    ] {
        let mut d = Decoder::new();
        d.feed(&prefix.to_be_bytes());
        assert_eq!(d.poll(), Some(Err(expected.clone())));
        assert!(expected.is_fatal());
        // Valid bytes after a fatal error do not silently resynchronise.
        d.feed(&Frame::topic(Body::Heartbeat(Heartbeat { seq: 1, time_ms: 2 })).to_bytes());
        assert_eq!(d.poll(), Some(Err(expected.clone())));
        d.reset();
        d.feed(&Frame::topic(Body::Heartbeat(Heartbeat { seq: 1, time_ms: 2 })).to_bytes());
        assert!(matches!(d.poll(), Some(Ok(_))));
    }
}

#[test]
fn recoverable_errors_skip_one_frame_and_keep_framing() {
    let good = Frame::topic(Body::Heartbeat(Heartbeat { seq: 9, time_ms: 1 }));
    let bad_frames: Vec<(Vec<u8>, WireError)> = vec![
        (
            unhex("00000010 000003E7 00000001 00000000 DEADBEEF"),
            WireError::UnknownMsgType {
                msg_type: 999,
                length: 16,
            },
        ),
        (
            unhex("00000010 0000000D 00000001 00000000 00000000"),
            WireError::WrongLength {
                msg_type: 13,
                length: 16,
            },
        ),
        (
            unhex("00000014 0000057B 00000007 00000000 00000001 00000002"),
            WireError::InvalidCommType {
                msg_type: 1403,
                comm_type: 7,
            },
        ),
        (
            unhex("00000014 0000057B 00000001 00000001 00000001 00000002"),
            WireError::InvalidReplyCode {
                msg_type: 1403,
                comm_type: 1,
                reply_code: 1,
            },
        ),
        (
            unhex("00000014 0000057C 00000003 00000000 00000001 00000002"),
            WireError::InvalidReplyCode {
                msg_type: 1404,
                comm_type: 3,
                reply_code: 0,
            },
        ),
        (
            {
                let mut b = Frame::topic(Body::Status(status_rep())).to_bytes();
                b[20..24].copy_from_slice(&5_i32.to_be_bytes());
                b
            },
            WireError::InvalidField {
                msg_type: 13,
                field: "e_stopped",
                value: 5,
            },
        ),
    ];
    for (bad, expected) in bad_frames {
        let mut d = Decoder::new();
        d.feed(&bad);
        d.feed(&good.to_bytes());
        assert_eq!(d.poll(), Some(Err(expected.clone())));
        assert!(!expected.is_fatal());
        assert_eq!(
            d.poll(),
            Some(Ok(good)),
            "the next frame still decodes after {expected}"
        );
        assert_eq!(d.poll(), None);
    }
}

fn arb_f32() -> impl Strategy<Value = f32> {
    prop_oneof![any::<f32>(), -1000.0_f32..1000.0]
}

fn arb_pose() -> impl Strategy<Value = Pose> {
    (
        arb_f32(),
        arb_f32(),
        arb_f32(),
        arb_f32(),
        arb_f32(),
        arb_f32(),
    )
        .prop_map(|(a, b, c, d, e, f)| Pose::new(a, b, c, d, e, f))
}

fn arb_tri() -> impl Strategy<Value = TriState> {
    prop_oneof![
        Just(TriState::Unknown),
        Just(TriState::False),
        Just(TriState::True)
    ]
}

fn arb_body() -> impl Strategy<Value = Body> {
    prop_oneof![
        Just(Body::Ping(Ping::Empty)),
        any::<[i32; 10]>().prop_map(|w| Body::Ping(Ping::Dummy(w))),
        (any::<i32>(), prop::array::uniform10(arb_f32()))
            .prop_map(|(seq, joints_rad)| Body::JointPosition(JointPosition { seq, joints_rad })),
        (
            any::<i32>(),
            prop::array::uniform10(arb_f32()),
            arb_f32(),
            arb_f32()
        )
            .prop_map(|(seq, j, v, d)| {
                Body::JointTrajPt(JointTrajPt {
                    seq,
                    joints_rad: j,
                    velocity_fraction: v,
                    duration_s: d,
                })
            }),
        (
            arb_tri(),
            arb_tri(),
            any::<i32>(),
            arb_tri(),
            arb_tri(),
            arb_tri(),
            0..3_usize
        )
            .prop_map(
                |(
                    drives_powered,
                    e_stopped,
                    error_code,
                    in_error,
                    in_motion,
                    motion_possible,
                    m,
                )| {
                    let mode = [RobotMode::Unknown, RobotMode::Manual, RobotMode::Auto][m];
                    Body::Status(RobotStatus {
                        drives_powered,
                        e_stopped,
                        error_code,
                        in_error,
                        in_motion,
                        mode,
                        motion_possible,
                    })
                }
            ),
        (
            any::<i32>(),
            arb_pose(),
            arb_f32(),
            0..=100_u8,
            any::<i32>(),
            any::<i32>()
        )
            .prop_map(|(seq, target, speed_mm_s, t, uframe, utool)| {
                let termination = if t == 0 {
                    Termination::Fine
                } else {
                    Termination::Cnt(t)
                };
                Body::CartMove(CartMove {
                    seq,
                    target,
                    speed_mm_s,
                    termination,
                    uframe,
                    utool,
                })
            }),
        (any::<i32>(), any::<i32>(), any::<i32>()).prop_map(|(seq, r, alarm_code)| {
            Body::CartMoveReply(CartMoveReply {
                seq,
                reason: RejectReason::from_code(r),
                alarm_code,
            })
        }),
        (any::<i32>(), arb_pose(), any::<bool>(), any::<i32>()).prop_map(
            |(seq, pose, in_motion, done_seq)| Body::CartState(CartState {
                seq,
                pose,
                in_motion,
                done_seq
            })
        ),
        (any::<i32>(), any::<u32>())
            .prop_map(|(seq, time_ms)| Body::Heartbeat(Heartbeat { seq, time_ms })),
        (any::<i32>(), any::<i32>())
            .prop_map(|(seq, alarm_code)| Body::Reset(Reset { seq, alarm_code })),
        (any::<i32>(), any::<bool>(), any::<i32>(), arb_pose()).prop_map(
            |(seq, aborted, alarm_code, pose)| {
                let result = if aborted {
                    MotionResult::Aborted
                } else {
                    MotionResult::Completed
                };
                Body::MotionDone(MotionDone {
                    seq,
                    result,
                    alarm_code,
                    pose,
                })
            }
        ),
    ]
}

fn arb_frame() -> impl Strategy<Value = Frame> {
    (arb_body(), 0..4_u8).prop_map(|(body, kind)| match kind {
        0 => Frame::topic(body),
        1 => Frame::request(body),
        2 => Frame::reply(body, true),
        _ => Frame::reply(body, false),
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn round_trip_is_bit_exact(frame in arb_frame()) {
        let bytes = frame.to_bytes();
        prop_assert_eq!(bytes.len(), usize::try_from(frame.length()).unwrap_or(0) + 4);
        let (decoded, used) = decode_frame(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert_eq!(used, bytes.len());
        prop_assert_eq!(decoded.to_bytes(), bytes);
        prop_assert_eq!(decoded.comm_type, frame.comm_type);
        prop_assert_eq!(decoded.reply_code, frame.reply_code);
        prop_assert_eq!(decoded.body.msg_type(), frame.body.msg_type());
    }

    #[test]
    fn byte_by_byte_equals_whole(frames in prop::collection::vec(arb_frame(), 1..8), cuts in prop::collection::vec(1..40_usize, 0..30)) {
        let stream: Vec<u8> = frames.iter().flat_map(Frame::to_bytes).collect();
        let collect = |chunks: &mut dyn Iterator<Item = &[u8]>| {
            let mut d = Decoder::new();
            let mut out = Vec::new();
            for chunk in chunks {
                d.feed(chunk);
                while let Some(r) = d.poll() {
                    out.push(r.map(|f| f.to_bytes()));
                }
            }
            (out, d.buffered_len())
        };
        let whole = collect(&mut std::iter::once(stream.as_slice()));
        let bytewise = collect(&mut stream.chunks(1));
        // Random cut points.
        let mut pieces = Vec::new();
        let mut rest = stream.as_slice();
        for c in &cuts {
            let n = (*c).min(rest.len());
            let (a, b) = rest.split_at(n);
            pieces.push(a);
            rest = b;
        }
        pieces.push(rest);
        let random = collect(&mut pieces.into_iter());
        prop_assert_eq!(whole.0.len(), frames.len());
        prop_assert_eq!(whole.1, 0);
        prop_assert_eq!(&whole, &bytewise);
        prop_assert_eq!(&whole, &random);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600), chunk in 1..64_usize) {
        let mut d = Decoder::new();
        let mut polled = 0_usize;
        for piece in bytes.chunks(chunk) {
            d.feed(piece);
            // Bounded: each Ok/recoverable error consumes ≥ 16 bytes, a fatal error repeats.
            for _ in 0..64 {
                match d.poll() {
                    None => break,
                    Some(Err(e)) if e.is_fatal() => { prop_assert!(d.is_failed()); break; }
                    Some(_) => polled += 1,
                }
            }
        }
        prop_assert!(polled <= bytes.len() / 16);
        prop_assert!(d.buffered_len() <= bytes.len());
        let _ = decode_frame(&bytes);
    }

    #[test]
    fn structured_round_trip_without_nan(frame in arb_frame()) {
        let bytes = frame.to_bytes();
        let (decoded, _) = decode_frame(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let has_nan = bytes.chunks(4).skip(4).any(|w| w.len() == 4 && f32::from_be_bytes([w[0], w[1], w[2], w[3]]).is_nan());
        if !has_nan {
            prop_assert_eq!(decoded, frame);
        }
    }
}
