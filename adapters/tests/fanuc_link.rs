//! The pure Fanuc link against a scripted robot: gates, matching, timeouts, latching, and a
//! property that no move ever leaves a latched or disarmed link.

use std::time::Duration;

use palpate_adapters::fanuc::envelope::{Envelope, EnvelopeError};
use palpate_adapters::fanuc::link::{Event, Fault, Link, LinkConfig, MoveError, Port};
use palpate_adapters::fanuc::wire::{
    Body, CartMoveReply, CartState, CommType, Decoder, Frame, Heartbeat, JointPosition,
    JointTrajPt, MotionDone, MotionResult, Ping, Pose, RejectReason, Reset, RobotMode, RobotStatus,
    SEQ_STOP_TRAJECTORY, Termination, TriState, WireError, msg_type,
};
use proptest::prelude::*;

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

fn good_status() -> RobotStatus {
    RobotStatus {
        drives_powered: TriState::True,
        e_stopped: TriState::False,
        error_code: 0,
        in_error: TriState::False,
        in_motion: TriState::False,
        mode: RobotMode::Auto,
        motion_possible: TriState::True,
    }
}

fn home() -> Pose {
    Pose::new(400.0, 0.0, 60.0, 180.0, 0.0, 0.0)
}

/// Everything the link sent, decoded.
fn sent(link: &mut Link) -> Vec<Frame> {
    let mut d = Decoder::new();
    let mut out = Vec::new();
    while let Some(bytes) = link.poll_transmit() {
        d.feed(&bytes);
        while let Some(r) = d.poll() {
            out.push(r.expect("link sends valid frames"));
        }
    }
    out
}

fn events(link: &mut Link) -> Vec<Event> {
    std::iter::from_fn(|| link.poll_event()).collect()
}

fn feed(link: &mut Link, now: Duration, port: Port, frame: Frame) {
    link.handle_bytes(now, port, &frame.to_bytes());
}

fn feed_state(link: &mut Link, now: Duration, status: RobotStatus, pose: Pose, done_seq: i32) {
    feed(link, now, Port::State, Frame::topic(Body::Status(status)));
    feed(
        link,
        now,
        Port::State,
        Frame::topic(Body::CartState(CartState {
            seq: 0,
            pose,
            in_motion: false,
            done_seq,
        })),
    );
}

/// An armed link at t = 10 ms with a fresh good STATUS and a pose.
fn armed() -> Link {
    let mut link = Link::new(LinkConfig::new(Envelope::default()), Duration::ZERO);
    link.arm(ms(1)).expect("arm");
    let frames = sent(&mut link);
    let reset_seq = frames
        .iter()
        .find_map(|f| match f.body {
            Body::Reset(r) if f.comm_type == CommType::Request => Some(r.seq),
            _ => None,
        })
        .expect("RESET sent");
    feed(
        &mut link,
        ms(2),
        Port::Motion,
        Frame::reply(
            Body::Reset(Reset {
                seq: reset_seq,
                alarm_code: 0,
            }),
            true,
        ),
    );
    assert_eq!(events(&mut link), vec![Event::Armed]);
    feed_state(&mut link, ms(10), good_status(), home(), -1);
    link
}

fn target(dz_mm: f32) -> Pose {
    let mut p = home();
    p.z_mm += dz_mm;
    p
}

#[test]
fn starts_disarmed_and_heartbeats_every_period() {
    let mut link = Link::new(LinkConfig::new(Envelope::default()), Duration::ZERO);
    assert!(!link.is_armed());
    assert!(matches!(
        link.send_move(ms(0), target(-1.0), 5.0, Termination::Fine),
        Err(MoveError::NotArmed)
    ));
    let mut seqs = Vec::new();
    let mut now = Duration::ZERO;
    for _ in 0..5 {
        now = link
            .poll_timeout()
            .expect("the heartbeat is always scheduled")
            .min(now + ms(100));
        link.handle_timeout(now);
        // Keep the peer alive so only heartbeats are due.
        feed(
            &mut link,
            now,
            Port::Motion,
            Frame::topic(Body::Heartbeat(Heartbeat {
                seq: seqs.len() as i32,
                time_ms: 0,
            })),
        );
        feed(
            &mut link,
            now,
            Port::State,
            Frame::topic(Body::Status(good_status())),
        );
        for f in sent(&mut link) {
            if let Body::Heartbeat(hb) = f.body {
                seqs.push((now, hb.seq));
            }
        }
    }
    let expected: Vec<(Duration, i32)> = (0..5).map(|i| (ms(100 * i as u64), i)).collect();
    assert_eq!(seqs, expected);
}

#[test]
fn move_gates_status_pose_and_sequence() {
    let mut link = Link::new(LinkConfig::new(Envelope::default()), Duration::ZERO);
    link.arm(ms(1)).expect("arm");
    let _ = sent(&mut link);
    feed(
        &mut link,
        ms(2),
        Port::Motion,
        Frame::reply(
            Body::Reset(Reset {
                seq: 1,
                alarm_code: 0,
            }),
            true,
        ),
    );
    assert!(link.is_armed());
    assert!(matches!(
        link.send_move(ms(3), target(-1.0), 5.0, Termination::Fine),
        Err(MoveError::StatusStale { age_ms: None })
    ));
    feed(
        &mut link,
        ms(4),
        Port::State,
        Frame::topic(Body::Status(good_status())),
    );
    assert!(matches!(
        link.send_move(ms(5), target(-1.0), 5.0, Termination::Fine),
        Err(MoveError::NoPose)
    ));
    feed_state(&mut link, ms(6), good_status(), home(), -1);
    assert!(matches!(
        link.send_move(ms(200), target(-1.0), 5.0, Termination::Fine),
        Err(MoveError::StatusStale { age_ms: Some(194) })
    ));
    let seq = link
        .send_move(ms(20), target(-1.0), 5.0, Termination::Cnt(20))
        .expect("allowed");
    assert_eq!(seq, 1);
    let frames = sent(&mut link);
    let Some(Body::CartMove(cmd)) = frames
        .iter()
        .map(|f| f.body)
        .find(|b| matches!(b, Body::CartMove(_)))
    else {
        panic!("no CART_MOVE in {frames:?}")
    };
    assert_eq!(
        (cmd.seq, cmd.uframe, cmd.utool, cmd.termination),
        (1, 8, 8, Termination::Cnt(20))
    );
    assert_eq!(cmd.target, target(-1.0));
    // The step is measured from the last commanded target, not from the (old) reported pose.
    let seq2 = link
        .send_move(ms(21), target(-2.5), 5.0, Termination::Fine)
        .expect("1.5 mm step");
    assert_eq!(seq2, 2);
    assert!(matches!(
        link.send_move(ms(22), target(-3.0), 5.0, Termination::Fine),
        Err(MoveError::Busy { in_flight: 2 })
    ));
}

/// The adapter enforces its own envelope, whatever the layers above asked for: a move below the
/// depth floor, outside the box, too long a step, too fast or not finite is refused before a byte
/// is written, and the link latches, so that nothing moves until a deliberate re-arm.
#[test]
fn moves_outside_the_envelope_are_refused_latched_and_never_sent() {
    let floor = Envelope::default().z_floor_mm;
    let mut below_floor = home();
    below_floor.z_mm = floor as f32 - 0.1;
    let mut outside_x = home();
    outside_x.x_mm = 500.5;
    let mut nan = home();
    nan.y_mm = f32::NAN;
    let cases: [(&str, Pose, f32); 5] = [
        ("below the floor", below_floor, 5.0),
        ("outside the box", outside_x, 5.0),
        ("a 2.5 mm step", target(-2.5), 5.0),
        ("30 mm/s", target(-1.0), 30.0),
        ("a NaN target", nan, 5.0),
    ];
    for (what, pose, speed_mm_s) in cases {
        let mut link = armed();
        let _ = sent(&mut link);
        let err = match link.send_move(ms(20), pose, speed_mm_s, Termination::Fine) {
            Err(MoveError::Envelope(err)) => err,
            other => panic!("{what}: expected an envelope refusal, got {other:?}"),
        };
        let expected = match what {
            "below the floor" => matches!(err, EnvelopeError::BelowFloor { .. }),
            "outside the box" => {
                matches!(err, EnvelopeError::OutsideBox { axis, .. } if axis == "x")
            }
            "a 2.5 mm step" => matches!(err, EnvelopeError::StepTooLong { .. }),
            "30 mm/s" => matches!(err, EnvelopeError::Speed { .. }),
            _ => matches!(err, EnvelopeError::NonFinite { .. }),
        };
        assert!(expected, "{what}: refused for the wrong rule: {err:?}");
        assert_eq!(
            link.latched(),
            Some(&Fault::Envelope(err)),
            "{what}: latched"
        );
        assert!(
            !sent(&mut link)
                .iter()
                .any(|f| matches!(f.body, Body::CartMove(_))),
            "{what}: a CART_MOVE was written"
        );
        // Latched: even a move inside the envelope is refused now.
        assert!(
            link.send_move(ms(21), target(-1.0), 5.0, Termination::Fine)
                .is_err(),
            "{what}: a latched link refused nothing"
        );
    }
    // The limits themselves are allowed: a step of exactly `step_max_mm` at exactly the top speed.
    let mut link = armed();
    let max = Envelope::default();
    link.send_move(
        ms(20),
        target(-(max.step_max_mm as f32)),
        max.speed_max_mm_s as f32,
        Termination::Fine,
    )
    .expect("a step of exactly the maximum at exactly the top speed is inside the envelope");
}

#[test]
fn robot_not_ready_status_refuses_then_latches() {
    let mut link = armed();
    let mut bad = good_status();
    bad.motion_possible = TriState::False;
    // Within the grace window after arming a bad STATUS refuses but does not latch.
    feed(
        &mut link,
        ms(20),
        Port::State,
        Frame::topic(Body::Status(bad)),
    );
    assert!(link.latched().is_none());
    assert!(matches!(
        link.send_move(ms(21), target(-1.0), 5.0, Termination::Fine),
        Err(MoveError::RobotNotReady { .. })
    ));
    feed(
        &mut link,
        ms(100),
        Port::State,
        Frame::topic(Body::Status(bad)),
    );
    assert!(matches!(link.latched(), Some(Fault::RobotNotReady { .. })));
    let mut estop = good_status();
    estop.e_stopped = TriState::True;
    estop.error_code = 11001;
    let mut link = armed();
    feed(
        &mut link,
        ms(100),
        Port::State,
        Frame::topic(Body::Status(estop)),
    );
    assert_eq!(link.latched(), Some(&Fault::EStop { error_code: 11001 }));
    let frames = sent(&mut link);
    assert!(
        frames
            .iter()
            .any(|f| matches!(f.body, Body::JointTrajPt(p) if p.seq == -4)),
        "a latch sends STOP_TRAJECTORY"
    );
}

#[test]
fn replies_are_matched_by_seq() {
    let mut link = armed();
    let seq = link
        .send_move(ms(20), target(-1.0), 5.0, Termination::Fine)
        .expect("move");
    let _ = sent(&mut link);
    let reply = |seq, ok: bool, reason| {
        Frame::reply(
            Body::CartMoveReply(CartMoveReply {
                seq,
                reason,
                alarm_code: 0,
            }),
            ok,
        )
    };
    feed(
        &mut link,
        ms(22),
        Port::Motion,
        reply(seq, true, RejectReason::Accepted),
    );
    assert_eq!(events(&mut link), vec![Event::MoveAccepted { seq }]);
    feed(
        &mut link,
        ms(60),
        Port::Motion,
        Frame::topic(Body::MotionDone(MotionDone {
            seq,
            result: MotionResult::Completed,
            alarm_code: 0,
            pose: target(-1.0),
        })),
    );
    assert_eq!(
        events(&mut link),
        vec![Event::MoveDone {
            seq,
            pose: Some(target(-1.0))
        }]
    );
    // A reply nobody asked for latches.
    feed(
        &mut link,
        ms(61),
        Port::Motion,
        reply(seq + 5, true, RejectReason::Accepted),
    );
    assert_eq!(
        link.latched(),
        Some(&Fault::Unexpected {
            msg_type: msg_type::CART_MOVE_REPLY,
            seq: seq + 5
        })
    );
}

#[test]
fn rejection_latches_with_reason() {
    let mut link = armed();
    let seq = link
        .send_move(ms(20), target(-1.0), 5.0, Termination::Fine)
        .expect("move");
    let reply = Frame::reply(
        Body::CartMoveReply(CartMoveReply {
            seq,
            reason: RejectReason::SoftLimit,
            alarm_code: 15017,
        }),
        false,
    );
    feed(&mut link, ms(21), Port::Motion, reply);
    assert_eq!(
        link.latched(),
        Some(&Fault::MoveRejected {
            seq,
            reason: RejectReason::SoftLimit,
            alarm_code: 15017
        })
    );
    assert!(matches!(
        link.send_move(ms(22), target(-1.0), 5.0, Termination::Fine),
        Err(MoveError::Latched(_))
    ));
}

#[test]
fn done_seq_in_cart_state_completes_moves() {
    let (mut link, seq) = accepted();
    let _ = events(&mut link);
    feed_state(&mut link, ms(40), good_status(), target(-1.0), seq);
    assert_eq!(events(&mut link), vec![Event::MoveDone { seq, pose: None }]);
}

#[test]
fn a_reconnected_link_numbers_its_moves_after_the_servers_done_seq() {
    // The server ran moves 1..=57 for an earlier connection and still reports done_seq 57.
    let mut link = armed();
    feed_state(&mut link, ms(12), good_status(), home(), 57);
    let _ = events(&mut link);
    let seq = link
        .send_move(ms(20), target(-1.0), 5.0, Termination::Fine)
        .expect("move");
    assert_eq!(seq, 58, "numbered after the server's done_seq");
    feed(
        &mut link,
        ms(21),
        Port::Motion,
        Frame::reply(
            Body::CartMoveReply(CartMoveReply {
                seq,
                reason: RejectReason::Accepted,
                alarm_code: 0,
            }),
            true,
        ),
    );
    let _ = events(&mut link);
    // The stale done_seq does not complete the new move ...
    feed_state(&mut link, ms(40), good_status(), home(), 57);
    assert_eq!(events(&mut link), vec![]);
    assert_eq!(link.moves_in_flight(), 1);
    // ... its own does.
    feed_state(&mut link, ms(60), good_status(), target(-1.0), 58);
    assert_eq!(events(&mut link), vec![Event::MoveDone { seq, pose: None }]);
}

#[test]
fn timeouts_reply_motion_and_peer() {
    // Reply timeout.
    let mut link = armed();
    let seq = link
        .send_move(ms(20), target(-1.0), 5.0, Termination::Fine)
        .expect("move");
    link.handle_timeout(ms(320));
    assert!(link.latched().is_none(), "not before reply_timeout_ms");
    let t = link.poll_timeout().expect("a deadline");
    assert!(t <= ms(321), "deadline {t:?}");
    link.handle_timeout(ms(321));
    assert!(
        matches!(link.latched(), Some(Fault::ReplyTimeout { msg_type: msg_type::CART_MOVE, seq: s, .. }) if *s == seq)
    );

    // Motion timeout: 1 mm at 5 mm/s = 0.2 s nominal → 2 × 0.2 s + 1 s margin after acceptance.
    let (mut link, seq) = accepted();
    for t in (40..1400).step_by(40) {
        feed(
            &mut link,
            ms(t),
            Port::Motion,
            Frame::topic(Body::Heartbeat(Heartbeat {
                seq: (t / 40) as i32,
                time_ms: 0,
            })),
        );
        feed(
            &mut link,
            ms(t),
            Port::State,
            Frame::topic(Body::Status(good_status())),
        );
        link.handle_timeout(ms(t));
        if t < 1421 - 40 {
            assert!(
                link.latched().is_none(),
                "latched early at {t}: {:?}",
                link.latched()
            );
        }
    }
    link.handle_timeout(ms(1500));
    assert!(
        matches!(link.latched(), Some(Fault::MotionTimeout { seq: s, .. }) if *s == seq),
        "{:?}",
        link.latched()
    );

    // Silent motion port (its last frame, the RESET reply, came at 2 ms): silent for exactly
    // the peer timeout is not yet a fault, a millisecond more is.
    let mut link = armed();
    link.handle_timeout(ms(500));
    assert!(link.latched().is_none());
    link.handle_timeout(ms(502));
    assert!(link.latched().is_none(), "{:?}", link.latched());
    link.handle_timeout(ms(503));
    assert!(
        matches!(
            link.latched(),
            Some(Fault::PeerSilent {
                port: Port::Motion,
                ..
            })
        ),
        "{:?}",
        link.latched()
    );
}

#[test]
fn heartbeat_gap_and_framing_errors_latch() {
    let mut link = armed();
    feed(
        &mut link,
        ms(20),
        Port::Motion,
        Frame::topic(Body::Heartbeat(Heartbeat { seq: 4, time_ms: 0 })),
    );
    feed(
        &mut link,
        ms(30),
        Port::Motion,
        Frame::topic(Body::Heartbeat(Heartbeat { seq: 6, time_ms: 0 })),
    );
    assert_eq!(
        link.latched(),
        Some(&Fault::HeartbeatGap {
            expected: 5,
            got: 6
        })
    );

    let mut link = armed();
    link.handle_bytes(ms(20), Port::State, &(-7_i32).to_be_bytes());
    assert_eq!(
        link.latched(),
        Some(&Fault::Framing {
            port: Port::State,
            error: WireError::NegativeLength { length: -7 }
        })
    );

    let mut link = armed();
    let mut unknown = 16_i32.to_be_bytes().to_vec();
    for w in [1499_i32, 1, 0, 0] {
        unknown.extend_from_slice(&w.to_be_bytes());
    }
    link.handle_bytes(ms(20), Port::Motion, &unknown);
    assert_eq!(
        link.latched(),
        Some(&Fault::Framing {
            port: Port::Motion,
            error: WireError::UnknownMsgType {
                msg_type: 1499,
                length: 16
            }
        })
    );
}

#[test]
fn rearm_after_latch_keeps_sequence_and_refused_reset_stays_latched() {
    let mut link = armed();
    let first = link
        .send_move(ms(20), target(-1.0), 5.0, Termination::Fine)
        .expect("move");
    link.stop(ms(21));
    assert_eq!(link.latched(), Some(&Fault::StopRequested));
    link.arm(ms(30)).expect("arm");
    let reset_seq = sent(&mut link)
        .iter()
        .find_map(|f| match f.body {
            Body::Reset(r) => Some(r.seq),
            _ => None,
        })
        .expect("RESET");
    assert!(matches!(
        link.arm(ms(31)),
        Err(palpate_adapters::fanuc::link::ArmError::InProgress)
    ));
    feed(
        &mut link,
        ms(32),
        Port::Motion,
        Frame::reply(
            Body::Reset(Reset {
                seq: reset_seq,
                alarm_code: 11001,
            }),
            false,
        ),
    );
    assert!(events(&mut link).contains(&Event::ArmRefused { alarm_code: 11001 }));
    assert!(!link.is_armed());
    link.arm(ms(40)).expect("arm again");
    feed(
        &mut link,
        ms(41),
        Port::Motion,
        Frame::reply(
            Body::Reset(Reset {
                seq: reset_seq + 1,
                alarm_code: 0,
            }),
            true,
        ),
    );
    assert!(link.is_armed());
    feed_state(&mut link, ms(120), good_status(), home(), -1);
    let second = link
        .send_move(ms(121), target(-1.0), 5.0, Termination::Fine)
        .expect("move after re-arm");
    assert_eq!(second, first + 1);
}

#[test]
fn answers_robot_ping_and_accepts_stop_reply() {
    let mut link = armed();
    feed(
        &mut link,
        ms(20),
        Port::Motion,
        Frame::request(Body::Ping(Ping::Empty)),
    );
    assert!(sent(&mut link).contains(&Frame::reply(Body::Ping(Ping::Empty), true)));
    link.stop(ms(21));
    let _ = sent(&mut link);
    feed(
        &mut link,
        ms(22),
        Port::Motion,
        Frame::reply(
            Body::JointPosition(JointPosition {
                seq: -4,
                joints_rad: [0.0; 10],
            }),
            true,
        ),
    );
    // The STOP is answered: no reply timeout later (the link stays latched by the stop only).
    feed(
        &mut link,
        ms(300),
        Port::Motion,
        Frame::topic(Body::Heartbeat(Heartbeat { seq: 0, time_ms: 0 })),
    );
    feed(
        &mut link,
        ms(300),
        Port::State,
        Frame::topic(Body::Status(good_status())),
    );
    link.handle_timeout(ms(400));
    assert_eq!(link.latched(), Some(&Fault::StopRequested));
}

fn move_reply(seq: i32, ok: bool, reason: RejectReason) -> Frame {
    Frame::reply(
        Body::CartMoveReply(CartMoveReply {
            seq,
            reason,
            alarm_code: 0,
        }),
        ok,
    )
}

/// An armed link with one 1 mm move sent at 20 ms and accepted at 21 ms, and its seq.
fn accepted() -> (Link, i32) {
    let mut link = armed();
    let seq = link
        .send_move(ms(20), target(-1.0), 5.0, Termination::Fine)
        .expect("move");
    feed(
        &mut link,
        ms(21),
        Port::Motion,
        move_reply(seq, true, RejectReason::Accepted),
    );
    (link, seq)
}

/// The STOP_TRAJECTORY requests among the frames.
fn stops(frames: &[Frame]) -> usize {
    frames
        .iter()
        .filter(|f| {
            f.comm_type == CommType::Request
                && matches!(f.body, Body::JointTrajPt(jt) if jt.seq == SEQ_STOP_TRAJECTORY)
        })
        .count()
}

/// A robot that stays alive from `from` to `to`: its heartbeats (numbered from `*hb`) on the
/// motion port and a good STATUS on the state port every 50 ms, the link's timers driven between.
fn keep_alive(link: &mut Link, hb: &mut i32, from: Duration, to: Duration) {
    let mut now = from;
    while now <= to {
        feed(
            link,
            now,
            Port::Motion,
            Frame::topic(Body::Heartbeat(Heartbeat {
                seq: *hb,
                time_ms: 0,
            })),
        );
        *hb += 1;
        feed_state(link, now, good_status(), home(), -1);
        link.handle_timeout(now);
        now += ms(50);
    }
}

/// Re-arms a latched link at `now` (RESET and its accepting reply).
fn rearm(link: &mut Link, now: Duration) {
    link.arm(now).expect("arm");
    let reset_seq = sent(link)
        .iter()
        .find_map(|f| match f.body {
            Body::Reset(r) if f.comm_type == CommType::Request => Some(r.seq),
            _ => None,
        })
        .expect("RESET sent");
    feed(
        link,
        now,
        Port::Motion,
        Frame::reply(
            Body::Reset(Reset {
                seq: reset_seq,
                alarm_code: 0,
            }),
            true,
        ),
    );
}

/// Every latch stops the robot: the first fault sends one STOP_TRAJECTORY, a second fault while
/// latched sends none, and once the robot confirms the stop (with either reply the servers use)
/// nothing is left to time out, even after a re-arm that comes before the confirmation.
#[test]
fn every_latch_sends_one_stop_and_its_confirmation_leaves_nothing_to_time_out() {
    let confirmations = [
        Body::JointPosition(JointPosition {
            seq: SEQ_STOP_TRAJECTORY,
            joints_rad: [0.0; 10],
        }),
        Body::JointTrajPt(JointTrajPt::stop()),
    ];
    for confirmation in confirmations {
        for rearm_first in [false, true] {
            let mut link = armed();
            let _ = sent(&mut link);
            link.stop(ms(20));
            assert_eq!(stops(&sent(&mut link)), 1, "{confirmation:?}");
            link.handle_disconnect(ms(21), Port::State);
            assert_eq!(stops(&sent(&mut link)), 0, "one stop per latch");
            assert_eq!(link.latched(), Some(&Fault::StopRequested));
            let mut hb = 0;
            if rearm_first {
                rearm(&mut link, ms(30));
            }
            feed(
                &mut link,
                ms(31),
                Port::Motion,
                Frame::reply(confirmation, true),
            );
            if !rearm_first {
                rearm(&mut link, ms(32));
            }
            assert!(link.is_armed(), "{confirmation:?} {rearm_first}");
            keep_alive(&mut link, &mut hb, ms(40), ms(1000));
            assert!(
                link.is_armed(),
                "{confirmation:?} {rearm_first}: {:?}",
                link.latched()
            );
        }
    }
}

/// A stop the robot never confirms is a fault of its own: the re-armed link latches when the
/// stop's reply is overdue.
#[test]
fn an_unconfirmed_stop_latches_the_rearmed_link_when_its_reply_is_overdue() {
    let mut link = armed();
    link.stop(ms(20));
    rearm(&mut link, ms(30));
    assert!(link.is_armed());
    let mut hb = 0;
    keep_alive(&mut link, &mut hb, ms(40), ms(600));
    assert!(matches!(
        link.latched(),
        Some(Fault::ReplyTimeout { msg_type: m, seq, .. })
            if *m == msg_type::JOINT_TRAJ_PT && *seq == SEQ_STOP_TRAJECTORY
    ));
}

/// Losing the motion connection forgets what was sent on it (its stop can never be confirmed);
/// losing the state connection does not.
#[test]
fn a_motion_disconnect_forgets_its_requests_and_a_state_disconnect_does_not() {
    for port in [Port::Motion, Port::State] {
        let mut link = armed();
        link.handle_disconnect(ms(20), port);
        assert_eq!(link.latched(), Some(&Fault::Disconnected { port }));
        assert_eq!(stops(&sent(&mut link)), 1, "{port:?}");
        link.handle_connect(ms(25), port);
        rearm(&mut link, ms(30));
        let mut hb = 0;
        keep_alive(&mut link, &mut hb, ms(40), ms(600));
        match port {
            Port::Motion => assert!(link.is_armed(), "{:?}", link.latched()),
            Port::State => assert!(
                matches!(link.latched(), Some(Fault::ReplyTimeout { seq, .. }) if *seq == SEQ_STOP_TRAJECTORY),
                "{:?}",
                link.latched()
            ),
        }
    }
}

/// A (re)connection starts clean: a frame cut off by the old connection does not corrupt the
/// first frame of the new one, the PC heartbeat goes out at once, and a new state connection
/// must deliver a fresh STATUS before any move.
#[test]
fn a_connection_starts_with_a_fresh_decoder_heartbeat_and_status() {
    let mut link = armed();
    let _ = sent(&mut link);
    let hb = Frame::topic(Body::Heartbeat(Heartbeat { seq: 0, time_ms: 0 })).to_bytes();
    link.handle_bytes(ms(20), Port::Motion, &hb[..hb.len() / 2]);
    link.handle_connect(ms(30), Port::Motion);
    assert_eq!(
        link.poll_timeout(),
        Some(ms(30)),
        "the heartbeat is due at once"
    );
    link.handle_timeout(ms(30));
    assert!(
        sent(&mut link)
            .iter()
            .any(|f| matches!(f.body, Body::Heartbeat(_))),
        "heartbeat sent on the new connection"
    );
    link.handle_bytes(ms(31), Port::Motion, &hb);
    assert!(link.is_armed(), "{:?}", link.latched());
    // Half a STATUS on the state port, then a new state connection.
    let status = Frame::topic(Body::Status(good_status())).to_bytes();
    link.handle_bytes(ms(32), Port::State, &status[..status.len() / 2]);
    link.handle_connect(ms(33), Port::State);
    assert_eq!(link.latest_status(), None, "the old STATUS is not trusted");
    assert!(matches!(
        link.send_move(ms(34), target(-1.0), 5.0, Termination::Fine),
        Err(MoveError::StatusStale { age_ms: None })
    ));
    link.handle_bytes(ms(35), Port::State, &status);
    assert!(link.is_armed(), "{:?}", link.latched());
    assert_eq!(link.latest_status(), Some((ms(35), good_status())));
}

/// On a serial line every frame arrives on the motion port: the robot's STATUS and CART_STATE
/// there prove the line alive, even between its heartbeats.
#[test]
fn on_one_line_state_frames_keep_the_motion_port_alive() {
    let mut link = armed();
    let mut now = ms(20);
    while now <= ms(1500) {
        feed(
            &mut link,
            now,
            Port::Motion,
            Frame::topic(Body::Status(good_status())),
        );
        feed(
            &mut link,
            now,
            Port::Motion,
            Frame::topic(Body::CartState(CartState {
                seq: 0,
                pose: home(),
                in_motion: false,
                done_seq: -1,
            })),
        );
        link.handle_timeout(now);
        now += ms(50);
    }
    assert!(link.is_armed(), "{:?}", link.latched());
}

/// A reply to nothing the link asked for latches, naming the message and its seq.
#[test]
fn an_unrequested_joint_reply_latches_with_its_message_and_seq() {
    let cases = [
        (
            Body::JointPosition(JointPosition {
                seq: 7,
                joints_rad: [0.0; 10],
            }),
            msg_type::JOINT_POSITION,
            7,
        ),
        (
            Body::JointTrajPt(JointTrajPt {
                seq: 9,
                ..JointTrajPt::stop()
            }),
            msg_type::JOINT_TRAJ_PT,
            9,
        ),
    ];
    for (body, msg, seq) in cases {
        let mut link = armed();
        feed(&mut link, ms(20), Port::Motion, Frame::reply(body, true));
        assert_eq!(
            link.latched(),
            Some(&Fault::Unexpected { msg_type: msg, seq }),
            "{body:?}"
        );
    }
}

/// A move succeeds only when the reply says success and gives the accepted reason; a rejection
/// that comes after the move was accepted, or after it completed, latches as a late rejection.
#[test]
fn move_replies_need_success_and_accepted_and_late_rejections_are_told_apart() {
    // Success with a refusal reason, or a failure code with the accepted reason: both refused.
    for (ok, reason) in [
        (true, RejectReason::OutsideBox),
        (false, RejectReason::Accepted),
    ] {
        let mut link = armed();
        let seq = link
            .send_move(ms(20), target(-1.0), 5.0, Termination::Fine)
            .expect("move");
        feed(&mut link, ms(21), Port::Motion, move_reply(seq, ok, reason));
        assert!(
            matches!(link.latched(), Some(Fault::MoveRejected { seq: s, reason: r, .. }) if *s == seq && *r == reason),
            "{ok} {reason:?}: {:?}",
            link.latched()
        );
    }
    // Accepted, then rejected: a late rejection. Likewise after the move completed.
    for complete_first in [false, true] {
        let (mut link, seq) = accepted();
        if complete_first {
            feed_state(&mut link, ms(30), good_status(), target(-1.0), seq);
            assert_eq!(link.moves_in_flight(), 0);
        }
        feed(
            &mut link,
            ms(31),
            Port::Motion,
            move_reply(seq, false, RejectReason::SoftLimit),
        );
        assert!(
            matches!(link.latched(), Some(Fault::LateRejection { seq: s, .. }) if *s == seq),
            "{complete_first}: {:?}",
            link.latched()
        );
    }
}

/// MOTION_DONE: an abort of the executing move latches with its alarm, an abort of a move the
/// link is not running is ignored, and a completion of a move never sent latches.
#[test]
fn motion_done_aborts_and_unknown_completions() {
    let done = |seq, result, alarm_code| {
        Frame::topic(Body::MotionDone(MotionDone {
            seq,
            result,
            alarm_code,
            pose: target(-1.0),
        }))
    };
    let (mut link, seq) = accepted();
    feed(
        &mut link,
        ms(30),
        Port::Motion,
        done(seq, MotionResult::Aborted, 15017),
    );
    assert_eq!(
        link.latched(),
        Some(&Fault::MotionAborted {
            seq,
            alarm_code: 15017
        })
    );
    let (mut link, seq) = accepted();
    feed(
        &mut link,
        ms(30),
        Port::Motion,
        done(seq - 1, MotionResult::Aborted, 1),
    );
    assert!(link.is_armed(), "{:?}", link.latched());
    assert_eq!(link.moves_in_flight(), 1);
    // The next seq has not been sent: its completion is not ours to take.
    let (mut link, seq) = accepted();
    feed(
        &mut link,
        ms(30),
        Port::Motion,
        done(seq + 1, MotionResult::Completed, 0),
    );
    assert_eq!(
        link.latched(),
        Some(&Fault::Unexpected {
            msg_type: msg_type::MOTION_DONE,
            seq: seq + 1
        })
    );
    // An old seq (from before this link numbered its moves) is ignored.
    let (mut link, seq) = accepted();
    feed(
        &mut link,
        ms(30),
        Port::Motion,
        done(seq - 1, MotionResult::Completed, 0),
    );
    assert!(link.is_armed(), "{:?}", link.latched());
    // A CART_STATE done_seq beyond what was sent completes what was sent, and no more.
    let (mut link, seq) = accepted();
    let _ = events(&mut link);
    feed_state(&mut link, ms(30), good_status(), target(-1.0), seq + 3);
    assert!(link.is_armed(), "{:?}", link.latched());
    assert_eq!(events(&mut link), vec![Event::MoveDone { seq, pose: None }]);
}

/// A done_seq is taken as an earlier connection's count only when it is plausible: below half the
/// seq range (beyond it the link's own numbering would soon overflow).
#[test]
fn an_implausible_done_seq_is_not_adopted_for_numbering() {
    for (done_seq, first) in [(i32::MAX / 2 - 1, i32::MAX / 2), (i32::MAX / 2, 1)] {
        let mut link = armed();
        feed_state(&mut link, ms(12), good_status(), home(), done_seq);
        assert_eq!(link.next_move_seq(), first, "done_seq {done_seq}");
    }
}

/// A peer that stops reading must not make the link's output grow without bound: the transmit
/// queue keeps the newest 256 frames.
#[test]
fn an_undrained_transmit_queue_keeps_the_newest_frames() {
    let mut link = Link::new(LinkConfig::new(Envelope::default()), Duration::ZERO);
    for k in 0..300u64 {
        link.handle_timeout(ms(100 * k));
    }
    let frames = sent(&mut link);
    assert_eq!(frames.len(), 256);
    let last = frames.last().map(|f| f.body);
    assert!(
        matches!(last, Some(Body::Heartbeat(hb)) if hb.seq == 299),
        "{last:?}"
    );
}

/// The transport hands over whatever a read returned: many frames at once, or the last bytes of
/// a frame on their own. Each is handled in that call.
#[test]
fn a_read_is_handled_whole_however_the_frames_fall_in_it() {
    let mut link = armed();
    let _ = events(&mut link);
    let pong = Frame::reply(Body::Ping(Ping::Empty), true).to_bytes();
    let many: Vec<u8> = std::iter::repeat_n(pong.as_slice(), 20)
        .flatten()
        .copied()
        .collect();
    link.handle_bytes(ms(20), Port::Motion, &many);
    assert_eq!(events(&mut link), vec![Event::Pong; 20]);
    let (head, tail) = pong.split_at(pong.len() - 2);
    link.handle_bytes(ms(21), Port::Motion, head);
    assert_eq!(events(&mut link), vec![]);
    link.handle_bytes(ms(22), Port::Motion, tail);
    assert_eq!(events(&mut link), vec![Event::Pong]);
    assert!(link.is_armed(), "{:?}", link.latched());
}

/// A move needs a STATUS that arrived after the robot accepted the RESET (one from before the
/// re-arm describes the robot before it) and is at most `status_fresh_ms` old, boundaries
/// included.
#[test]
fn a_move_needs_a_status_from_after_arming_and_no_older_than_the_bound() {
    let armed_at = |status_at: Duration| {
        let mut link = Link::new(LinkConfig::new(Envelope::default()), Duration::ZERO);
        feed_state(&mut link, ms(1), good_status(), home(), -1);
        link.arm(ms(2)).expect("arm");
        feed_state(&mut link, status_at, good_status(), home(), -1);
        let reset_seq = sent(&mut link)
            .iter()
            .find_map(|f| match f.body {
                Body::Reset(r) => Some(r.seq),
                _ => None,
            })
            .expect("RESET sent");
        feed(
            &mut link,
            ms(10),
            Port::Motion,
            Frame::reply(
                Body::Reset(Reset {
                    seq: reset_seq,
                    alarm_code: 0,
                }),
                true,
            ),
        );
        assert!(link.is_armed());
        link
    };
    // A STATUS from before the RESET was accepted.
    let mut link = armed_at(ms(5));
    assert!(matches!(
        link.send_move(ms(20), target(-1.0), 5.0, Termination::Fine),
        Err(MoveError::StatusStale { age_ms: Some(15) })
    ));
    // One at the instant of arming counts.
    let mut link = armed_at(ms(10));
    assert!(
        link.send_move(ms(20), target(-1.0), 5.0, Termination::Fine)
            .is_ok()
    );
    // Exactly the bound old is still fresh; a millisecond more is not.
    let fresh_ms = LinkConfig::new(Envelope::default()).status_fresh_ms;
    let mut link = armed_at(ms(10));
    assert!(
        link.send_move(ms(10 + fresh_ms), target(-1.0), 5.0, Termination::Fine)
            .is_ok()
    );
    let mut link = armed_at(ms(10));
    assert!(matches!(
        link.send_move(ms(11 + fresh_ms), target(-1.0), 5.0, Termination::Fine),
        Err(MoveError::StatusStale { age_ms: Some(a) }) if a == fresh_ms + 1
    ));
}

/// After a re-arm, a reply to a move of the abandoned numbering is ignored, but one for a seq the
/// link has not sent yet still latches.
#[test]
fn after_a_rearm_only_replies_to_abandoned_moves_are_ignored() {
    let mut link = armed();
    let seq = link
        .send_move(ms(20), target(-1.0), 5.0, Termination::Fine)
        .expect("move");
    link.stop(ms(21));
    feed(
        &mut link,
        ms(22),
        Port::Motion,
        Frame::reply(Body::JointTrajPt(JointTrajPt::stop()), true),
    );
    rearm(&mut link, ms(23));
    let unsent = link.next_move_seq();
    assert_eq!(unsent, seq + 1);
    feed(
        &mut link,
        ms(24),
        Port::Motion,
        move_reply(seq, true, RejectReason::Accepted),
    );
    assert!(link.is_armed(), "{:?}", link.latched());
    assert_eq!(link.moves_in_flight(), 0);
    feed(
        &mut link,
        ms(25),
        Port::Motion,
        move_reply(unsent, true, RejectReason::Accepted),
    );
    assert_eq!(
        link.latched(),
        Some(&Fault::Unexpected {
            msg_type: msg_type::CART_MOVE_REPLY,
            seq: unsent
        })
    );
}

/// PING goes out as an empty request and its reply is reported; the PC heartbeat carries the
/// link's clock in milliseconds, modulo 2³².
#[test]
fn ping_and_the_heartbeat_clock() {
    let mut link = armed();
    let _ = sent(&mut link);
    let _ = events(&mut link);
    link.ping();
    assert_eq!(
        sent(&mut link),
        vec![Frame::request(Body::Ping(Ping::Empty))]
    );
    feed(
        &mut link,
        ms(20),
        Port::Motion,
        Frame::reply(Body::Ping(Ping::Empty), true),
    );
    assert_eq!(events(&mut link), vec![Event::Pong]);
    for (now, time_ms) in [(ms(1234), 1234), (ms((1 << 32) + 5), 5)] {
        let mut link = Link::new(LinkConfig::new(Envelope::default()), Duration::ZERO);
        link.handle_timeout(now);
        let clocks: Vec<u32> = sent(&mut link)
            .iter()
            .filter_map(|f| match f.body {
                Body::Heartbeat(hb) => Some(hb.time_ms),
                _ => None,
            })
            .collect();
        assert_eq!(clocks.last(), Some(&time_ms), "{now:?}: {clocks:?}");
    }
}

/// A driver that sleeps until `poll_timeout` and then calls `handle_timeout` must see every
/// timeout fire at the deadline the link announced, and never be handed a deadline that has
/// passed: after a fault is reported its deadline is gone. Here a move overruns its motion
/// deadline (1 mm at 5 mm/s accepted at 21 ms: 21 + 2 × 200 + 1000 = 1421 ms, a fault from
/// 1422 ms on), then both peers fall silent.
#[test]
fn driven_by_its_own_deadlines_every_timeout_fires_when_announced() {
    let (mut link, seq) = accepted();
    // The heartbeat due since the start goes out now; from here on the link's own deadlines
    // drive it.
    link.handle_timeout(ms(21));
    let mut hb = 0;
    let mut previous = ms(21);
    let mut faults = Vec::new();
    let mut motion_timeout_at = None;
    for _ in 0..200 {
        let t = link.poll_timeout().expect("a deadline");
        assert!(t > previous, "deadline {t:?} not after {previous:?}");
        if t >= ms(2500) {
            break;
        }
        if t <= ms(1300) {
            feed(
                &mut link,
                t,
                Port::Motion,
                Frame::topic(Body::Heartbeat(Heartbeat {
                    seq: hb,
                    time_ms: 0,
                })),
            );
            hb += 1;
            feed(
                &mut link,
                t,
                Port::State,
                Frame::topic(Body::Status(good_status())),
            );
        }
        if t == ms(1422) {
            link.handle_timeout(ms(1421));
            assert!(
                link.is_armed(),
                "at its deadline the move has not overrun yet"
            );
        }
        let was = link.latched().cloned();
        link.handle_timeout(t);
        if was.is_none()
            && let Some(fault) = link.latched()
        {
            faults.push(fault.clone());
            if matches!(fault, Fault::MotionTimeout { seq: s, .. } if *s == seq) {
                motion_timeout_at = Some(t);
            }
        }
        previous = t;
    }
    assert_eq!(motion_timeout_at, Some(ms(1422)), "{faults:?}");
    assert!(previous > ms(2000), "the deadlines ran on to {previous:?}");
}

/// A latch while an earlier stop is still unconfirmed sends no second stop; but when that stop's
/// reply is overdue, the latch it causes stops the robot again.
#[test]
fn an_unconfirmed_stop_is_not_repeated_until_it_times_out() {
    let mut link = armed();
    link.stop(ms(20));
    assert_eq!(stops(&sent(&mut link)), 1);
    rearm(&mut link, ms(30));
    link.handle_disconnect(ms(40), Port::State);
    assert_eq!(
        link.latched(),
        Some(&Fault::Disconnected { port: Port::State })
    );
    assert_eq!(
        stops(&sent(&mut link)),
        0,
        "the first stop is still pending"
    );
    link.handle_connect(ms(41), Port::State);
    rearm(&mut link, ms(50));
    let mut hb = 0;
    keep_alive(&mut link, &mut hb, ms(60), ms(600));
    assert!(matches!(
        link.latched(),
        Some(Fault::ReplyTimeout { seq, .. }) if *seq == SEQ_STOP_TRAJECTORY
    ));
    assert_eq!(stops(&sent(&mut link)), 1, "the overdue stop is sent again");
}

/// The state port on its own: no STATUS for exactly the peer timeout is not yet a fault, a
/// millisecond more is, and it names the state port.
#[test]
fn a_silent_state_port_latches_past_the_peer_timeout() {
    let mut link = armed();
    // The last STATUS came at 10 ms; the motion port stays alive.
    for (hb, t) in (20..=510).step_by(10).enumerate() {
        feed(
            &mut link,
            ms(t),
            Port::Motion,
            Frame::topic(Body::Heartbeat(Heartbeat {
                seq: i32::try_from(hb).expect("few heartbeats"),
                time_ms: 0,
            })),
        );
        link.handle_timeout(ms(t));
    }
    assert!(link.is_armed(), "{:?}", link.latched());
    link.handle_timeout(ms(511));
    assert!(
        matches!(
            link.latched(),
            Some(Fault::PeerSilent {
                port: Port::State,
                silent_ms: 501
            })
        ),
        "{:?}",
        link.latched()
    );
}

/// A second accepting reply for a move already accepted is a reply nobody asked for, not a
/// rejection.
#[test]
fn a_repeated_acceptance_latches_as_unexpected() {
    let (mut link, seq) = accepted();
    assert!(link.is_armed());
    feed(
        &mut link,
        ms(22),
        Port::Motion,
        move_reply(seq, true, RejectReason::Accepted),
    );
    assert_eq!(
        link.latched(),
        Some(&Fault::Unexpected {
            msg_type: msg_type::CART_MOVE_REPLY,
            seq
        })
    );
}

/// What the runner reads to decide the robot is up (the first STATUS and CART_STATE) and what
/// it shows: the link keeps the latest of each with the time it arrived, and the seq its next
/// move will carry.
#[test]
fn the_link_reports_the_latest_status_and_state_and_the_next_seq() {
    let config = LinkConfig {
        reply_timeout_ms: 250,
        ..LinkConfig::new(Envelope::default())
    };
    let link = Link::new(config, Duration::ZERO);
    assert_eq!(link.config(), &config);
    assert_eq!(link.latest_status(), None);
    assert_eq!(link.latest_state(), None);
    let mut link = armed();
    let status = link.latest_status().expect("the STATUS fed at 10 ms");
    assert_eq!(status, (ms(10), good_status()));
    let (at, state) = link.latest_state().expect("the CART_STATE fed at 10 ms");
    assert_eq!((at, state.pose), (ms(10), home()));
    let mut busy = good_status();
    busy.in_motion = TriState::True;
    feed_state(&mut link, ms(30), busy, target(-0.5), -1);
    assert_eq!(link.latest_status(), Some((ms(30), busy)));
    assert_eq!(
        link.latest_state().map(|(t, s)| (t, s.pose)),
        Some((ms(30), target(-0.5)))
    );
    feed_state(&mut link, ms(31), good_status(), home(), -1);
    let first = link.next_move_seq();
    let seq = link
        .send_move(ms(32), target(-1.0), 5.0, Termination::Fine)
        .expect("allowed");
    assert_eq!(seq, first);
    assert_eq!(link.next_move_seq(), first + 1);
    let moved: Vec<i32> = sent(&mut link)
        .iter()
        .filter_map(|f| match f.body {
            Body::CartMove(m) => Some(m.seq),
            _ => None,
        })
        .collect();
    assert_eq!(moved, vec![first]);
}

/// A driver that stops polling must not make the link grow without bound or lose track of what
/// it missed: past the queue's capacity the oldest events go, and the next poll says how many.
#[test]
fn an_unpolled_event_queue_keeps_the_newest_and_reports_what_it_dropped() {
    let mut link = armed();
    assert!(!link.has_events());
    let pong = Frame::reply(Body::Ping(Ping::Empty), true);
    feed(&mut link, ms(20), Port::Motion, pong);
    assert!(link.has_events());
    assert_eq!(events(&mut link), vec![Event::Pong]);
    assert!(!link.has_events());
    let capacity = 256;
    let extra = 10;
    for k in 0..capacity + extra {
        feed(&mut link, ms(21 + k as u64 / 100), Port::Motion, pong);
    }
    assert!(link.has_events());
    assert_eq!(
        link.poll_event(),
        Some(Event::EventsDropped {
            count: extra as u64
        })
    );
    assert!(link.has_events(), "the kept events are still there");
    let rest = events(&mut link);
    assert_eq!(rest.len(), capacity);
    assert!(rest.iter().all(|e| *e == Event::Pong));
    assert!(!link.has_events());
}

#[derive(Debug, Clone)]
enum Op {
    Advance(u16),
    Arm,
    Move(i8, i8),
    Status(bool),
    Reply(i8, bool),
    ResetReply(i8, bool),
    Bytes(Vec<u8>),
    Done(i8),
}

fn arb_op() -> impl Strategy<Value = Op> {
    prop_oneof![
        (0..300_u16).prop_map(Op::Advance),
        Just(Op::Arm),
        (-30..30_i8, -30..30_i8).prop_map(|(a, b)| Op::Move(a, b)),
        any::<bool>().prop_map(Op::Status),
        (-2..6_i8, any::<bool>()).prop_map(|(s, ok)| Op::Reply(s, ok)),
        (-1..4_i8, any::<bool>()).prop_map(|(s, ok)| Op::ResetReply(s, ok)),
        prop::collection::vec(any::<u8>(), 0..40).prop_map(Op::Bytes),
        (-1..6_i8).prop_map(Op::Done),
    ]
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
        .max(1000)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    /// Whatever the robot says: no move leaves a latched or disarmed link, every move passes the
    /// envelope box and speed, and move seqs are strictly +1.
    #[test]
    fn no_move_while_latched_and_seq_strictly_increasing(ops in prop::collection::vec(arb_op(), 1..60)) {
        let config = LinkConfig::new(Envelope::default());
        let mut link = Link::new(config, Duration::ZERO);
        let mut now = Duration::ZERO;
        let mut last_seq: Option<i32> = None;
        let mut last_target: Option<Pose> = None;
        feed_state(&mut link, now, good_status(), home(), -1);
        for op in ops {
            let gate_open_before = link.is_armed() && link.latched().is_none();
            match op {
                Op::Advance(d) => {
                    now += ms(u64::from(d));
                    if link.poll_timeout().is_some_and(|t| now >= t) {
                        link.handle_timeout(now);
                    }
                }
                Op::Arm => { let _ = link.arm(now); }
                Op::Move(dx, dz) => {
                    let base = last_target.unwrap_or(home());
                    let mut t = base;
                    t.x_mm += f32::from(dx) * 0.1;
                    t.z_mm += f32::from(dz) * 0.1;
                    let _ = link.send_move(now, t, 5.0, Termination::Fine);
                }
                Op::Status(ok) => {
                    let mut s = good_status();
                    if !ok { s.in_error = TriState::True; }
                    feed_state(&mut link, now, s, last_target.unwrap_or(home()), -1);
                }
                Op::Reply(s, ok) => {
                    let seq = last_seq.unwrap_or(0) + i32::from(s);
                    let reason = if ok { RejectReason::Accepted } else { RejectReason::BelowFloor };
                    feed(&mut link, now, Port::Motion, Frame::reply(Body::CartMoveReply(CartMoveReply { seq, reason, alarm_code: 0 }), ok));
                }
                Op::ResetReply(s, ok) => feed(&mut link, now, Port::Motion, Frame::reply(Body::Reset(Reset { seq: i32::from(s), alarm_code: 0 }), ok)),
                Op::Bytes(b) => link.handle_bytes(now, Port::Motion, &b),
                Op::Done(s) => {
                    let seq = last_seq.unwrap_or(0) + i32::from(s);
                    feed(&mut link, now, Port::Motion, Frame::topic(Body::MotionDone(MotionDone { seq, result: MotionResult::Completed, alarm_code: 0, pose: home() })));
                }
            }
            let _ = events(&mut link);
            for f in sent(&mut link) {
                if let Body::CartMove(cmd) = f.body {
                    prop_assert!(gate_open_before, "CART_MOVE from a latched/disarmed link");
                    if let Some(prev) = last_seq {
                        prop_assert_eq!(cmd.seq, prev + 1);
                    }
                    prop_assert!(config.envelope.contains(&cmd.target));
                    prop_assert!(cmd.speed_mm_s > 0.0 && f64::from(cmd.speed_mm_s) <= config.envelope.speed_max_mm_s);
                    last_seq = Some(cmd.seq);
                    last_target = Some(cmd.target);
                }
            }
        }
    }
}
