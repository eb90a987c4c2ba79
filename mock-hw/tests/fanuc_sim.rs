//! The pure link against the pure robot model in virtual time (no sockets): motion model, safety
//! layers and every fault knob.

use std::time::Duration;

use adapters::fanuc::envelope::{Envelope, EnvelopeError};
use adapters::fanuc::link::{Event, Fault, LinkConfig, MoveError, Port};
use adapters::fanuc::wire::{
    Body, CartMove, CommType, Decoder, Frame, Pose, RejectReason, ReplyCode, Reset, Termination,
    msg_type,
};
use palpate_mock_hw::robot::model::{
    ALARM_MOTN_017_LIMIT, ALARM_SRVO_001_ESTOP, ALARM_SRVO_050_COLLISION,
};
use palpate_mock_hw::robot::{
    AlarmMidMove, FaultKnobs, Output, Pair, RobotConfig, RobotModel, Trapezoid,
};

const ONE_WAY: Duration = Duration::from_millis(1);

fn sim(robot_config: RobotConfig, knobs: FaultKnobs, link_config: LinkConfig) -> Pair {
    Pair::new(robot_config, knobs, link_config, ONE_WAY)
}

/// The link with the robot's default envelope.
fn link() -> LinkConfig {
    LinkConfig::new(Envelope::default())
}

fn healthy() -> Pair {
    sim(RobotConfig::default(), FaultKnobs::default(), link())
}

/// Test helpers on top of the library pair.
trait SimExt {
    fn arm(&mut self);
    fn send(&mut self, target: Pose, speed_mm_s: f32) -> Result<i32, MoveError>;
    fn run_until_done(&mut self, seq: i32, limit: Duration) -> Duration;
    fn latched_fault(&self) -> Fault;
    fn cart_moves_sent_after(&self, t: Duration) -> usize;
}

impl SimExt for Pair {
    fn arm(&mut self) {
        self.link.arm(self.now).expect("arm starts");
        self.run_for(Duration::from_millis(100));
        assert!(self.link.is_armed(), "armed; events {:?}", self.events);
    }

    fn send(&mut self, target: Pose, speed_mm_s: f32) -> Result<i32, MoveError> {
        let r = self
            .link
            .send_move(self.now, target, speed_mm_s, Termination::Fine);
        self.drain();
        r
    }

    fn run_until_done(&mut self, seq: i32, limit: Duration) -> Duration {
        let end = self.now + limit;
        while self.now < end {
            self.run_for(Duration::from_millis(8));
            if let Some(t) = self.done_at(seq) {
                return t;
            }
        }
        panic!(
            "move {seq} not done; latched {:?}; events {:?}",
            self.link.latched(),
            self.events
        );
    }

    fn latched_fault(&self) -> Fault {
        self.link
            .latched()
            .cloned()
            .unwrap_or_else(|| panic!("not latched; events {:?}", self.events))
    }

    fn cart_moves_sent_after(&self, t: Duration) -> usize {
        self.sent
            .iter()
            .filter(|(at, f)| *at > t && matches!(f.body, Body::CartMove(_)))
            .count()
    }
}

fn home() -> Pose {
    RobotConfig::default().home
}

fn offset(dz_mm: f32, dx_mm: f32) -> Pose {
    let mut p = home();
    p.z_mm += dz_mm;
    p.x_mm += dx_mm;
    p
}

#[test]
fn sequence_of_moves_converges_within_repeatability() {
    let mut sim = healthy();
    sim.arm();
    let mut target = home();
    let mut seqs = Vec::new();
    for _ in 0..10 {
        target.z_mm -= 2.0;
        let seq = sim.send(target, 10.0).expect("move allowed");
        seqs.push(seq);
        sim.run_until_done(seq, Duration::from_secs(2));
        let pose = sim.robot.tool_position();
        assert!(
            pose.distance_mm(&target) <= 0.08 + 1e-4,
            "true pose {pose:?} vs {target:?}"
        );
    }
    sim.run_for(Duration::from_millis(50));
    let (_, state) = sim.link.latest_state().expect("state");
    assert!(
        state.pose.distance_mm(&target) <= 0.08 + 1e-4,
        "reported {:?}",
        state.pose
    );
    assert_eq!(state.done_seq, *seqs.last().unwrap_or(&-1));
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "seq strictly +1: {seqs:?}"
    );
    assert!(sim.link.latched().is_none());
}

#[test]
fn timing_follows_the_trapezoid_latency_and_itp() {
    let config = RobotConfig::default();
    let mut sim = sim(config, FaultKnobs::default(), link());
    sim.arm();
    sim.run_for(Duration::from_millis(30));
    let target = offset(-2.0, 0.0);
    let sent_at = sim.now;
    let seq = sim.send(target, 10.0).expect("move");
    let done = sim.run_until_done(seq, Duration::from_secs(2));
    let profile = Trapezoid::new(2.0, 10.0, config.accel_mm_s2);
    let nominal = Duration::from_millis(config.latency_ms + config.fine_settle_ms)
        + Duration::from_secs_f64(profile.duration_s);
    let took = done - sent_at;
    // Early by at most the noise on the path (0.08 mm at 10 mm/s = 8 ms); late by at most two ITP
    // ticks, the noise and the two 1 ms pipes.
    let early = Duration::from_millis(9);
    let late = Duration::from_millis(2 * 8 + 8 + 3);
    assert!(
        took + early >= nominal && took <= nominal + late,
        "took {took:?}, nominal {nominal:?}"
    );
    // Mid-move the pose follows the profile: after latency + half the duration it is near halfway.
    let mut sim2 = healthy();
    sim2.arm();
    let t0 = sim2.now;
    let seq = sim2.send(offset(-2.0, 0.0), 10.0).expect("move");
    sim2.run_until(
        t0 + Duration::from_millis(config.latency_ms)
            + Duration::from_secs_f64(profile.duration_s / 2.0),
    );
    let travelled = f64::from(home().z_mm - sim2.robot.tool_position().z_mm);
    assert!(
        (0.6..=1.4).contains(&travelled),
        "halfway travelled {travelled} mm"
    );
    assert!(sim2.done_at(seq).is_none());
}

#[test]
fn trapezoid_profile_is_consistent() {
    let p = Trapezoid::new(10.0, 20.0, 500.0);
    assert!((p.duration_s - (10.0 / 20.0 + 20.0 / 500.0)).abs() < 1e-12);
    assert!((p.distance_mm(p.duration_s) - 10.0).abs() < 1e-9);
    assert!((p.distance_mm(p.duration_s / 2.0) - 5.0).abs() < 1e-9);
    let tri = Trapezoid::new(0.1, 20.0, 500.0);
    assert!(tri.peak_mm_s < 20.0);
    assert!((tri.duration_s - 2.0 * (0.1_f64 / 500.0).sqrt()).abs() < 1e-12);
    assert!((tri.distance_mm(tri.duration_s) - 0.1).abs() < 1e-12);
}

#[test]
fn robot_refuses_move_below_floor_even_without_the_adapter() {
    let mut robot = RobotModel::new(
        RobotConfig::default(),
        FaultKnobs::default(),
        Duration::ZERO,
    );
    robot.connect(Duration::ZERO, Port::Motion);
    let floor = RobotConfig::default().envelope.z_floor_mm;
    let mut target = home();
    target.z_mm = (floor - 0.5) as f32;
    // Start close to the floor so only the floor rule can fail.
    let mut near = home();
    near.z_mm = (floor + 1.0) as f32;
    let cfg = RobotConfig {
        home: near,
        ..RobotConfig::default()
    };
    let mut robot2 = RobotModel::new(cfg, FaultKnobs::default(), Duration::ZERO);
    robot2.connect(Duration::ZERO, Port::Motion);
    for (r, start) in [(&mut robot, home()), (&mut robot2, near)] {
        let cmd = CartMove {
            seq: 1,
            target,
            speed_mm_s: 5.0,
            termination: Termination::Fine,
            uframe: 8,
            utool: 8,
        };
        r.handle_bytes(
            Duration::from_millis(1),
            Port::Motion,
            &Frame::request(Body::CartMove(cmd)).to_bytes(),
        );
        r.advance(Duration::from_secs(2));
        let mut d = Decoder::new();
        let mut reply = None;
        while let Some(out) = r.poll_transmit() {
            if let Output::Send { bytes, .. } = out {
                d.feed(&bytes);
                while let Some(Ok(f)) = d.poll() {
                    if let Body::CartMoveReply(m) = f.body {
                        reply = Some((f.reply_code, m));
                    }
                }
            }
        }
        let (code, m) = reply.expect("a reply");
        assert_eq!(code, ReplyCode::Failure);
        assert!(
            matches!(
                m.reason,
                RejectReason::BelowFloor | RejectReason::StepTooLong
            ),
            "{m:?}"
        );
        assert_eq!(r.tool_position(), start, "no motion");
        assert!(r.is_latched());
        assert_eq!(r.moves_accepted(), 0);
    }
    // The one starting 1 mm above the floor must be refused by the floor rule itself.
    let mut r = RobotModel::new(cfg, FaultKnobs::default(), Duration::ZERO);
    r.connect(Duration::ZERO, Port::Motion);
    let cmd = CartMove {
        seq: 1,
        target,
        speed_mm_s: 5.0,
        termination: Termination::Fine,
        uframe: 8,
        utool: 8,
    };
    r.handle_bytes(
        Duration::from_millis(1),
        Port::Motion,
        &Frame::request(Body::CartMove(cmd)).to_bytes(),
    );
    let replies = replies_of(&mut r);
    assert_eq!(
        replies,
        vec![(ReplyCode::Failure, RejectReason::BelowFloor)]
    );
}

fn replies_of(r: &mut RobotModel) -> Vec<(ReplyCode, RejectReason)> {
    let mut d = Decoder::new();
    let mut out = Vec::new();
    while let Some(o) = r.poll_transmit() {
        if let Output::Send { bytes, .. } = o {
            d.feed(&bytes);
            while let Some(Ok(f)) = d.poll() {
                if let Body::CartMoveReply(m) = f.body {
                    out.push((f.reply_code, m.reason));
                }
            }
        }
    }
    out
}

#[test]
fn soft_limit_raises_motn_017_and_refuses_until_reset() {
    let mut cfg = RobotConfig {
        envelope: Envelope {
            x_max_mm: 2000.0,
            step_max_mm: 2000.0,
            ..Envelope::default()
        },
        ..RobotConfig::default()
    };
    cfg.workspace.max_mm[0] = 450.0;
    let mut r = RobotModel::new(cfg, FaultKnobs::default(), Duration::ZERO);
    r.connect(Duration::ZERO, Port::Motion);
    let mv = |seq, x: f32| {
        let mut t = home();
        t.x_mm = x;
        Frame::request(Body::CartMove(CartMove {
            seq,
            target: t,
            speed_mm_s: 5.0,
            termination: Termination::Fine,
            uframe: 8,
            utool: 8,
        }))
        .to_bytes()
    };
    r.handle_bytes(Duration::from_millis(1), Port::Motion, &mv(1, 460.0));
    assert_eq!(
        replies_of(&mut r),
        vec![(ReplyCode::Failure, RejectReason::SoftLimit)]
    );
    assert_eq!(r.alarm(), Some(ALARM_MOTN_017_LIMIT));
    let status = r.status();
    assert!(
        status.in_error.is_true()
            && !status.allows_motion()
            && status.error_code == ALARM_MOTN_017_LIMIT
    );
    r.handle_bytes(Duration::from_millis(2), Port::Motion, &mv(2, 401.0));
    assert_eq!(
        replies_of(&mut r),
        vec![(ReplyCode::Failure, RejectReason::Latched)]
    );
    r.handle_bytes(
        Duration::from_millis(3),
        Port::Motion,
        &Frame::request(Body::Reset(Reset {
            seq: 1,
            alarm_code: 0,
        }))
        .to_bytes(),
    );
    let _ = replies_of(&mut r);
    assert!(r.status().allows_motion());
    r.handle_bytes(Duration::from_millis(4), Port::Motion, &mv(3, 401.0));
    assert_eq!(
        replies_of(&mut r),
        vec![(ReplyCode::Success, RejectReason::Accepted)]
    );
}

#[test]
fn link_envelope_refuses_and_latches_without_sending() {
    let mut sim = healthy();
    sim.arm();
    let before = sim.sent.len();
    let mut deep = home();
    deep.z_mm = 20.0;
    match sim.send(deep, 5.0) {
        Err(MoveError::Envelope(
            EnvelopeError::StepTooLong { .. } | EnvelopeError::BelowFloor { .. },
        )) => {}
        other => panic!("expected envelope refusal, got {other:?}"),
    }
    assert!(matches!(sim.latched_fault(), Fault::Envelope(_)));
    assert!(
        !sim.sent[before..]
            .iter()
            .any(|(_, f)| matches!(f.body, Body::CartMove(_)))
    );
    assert!(matches!(
        sim.send(offset(-1.0, 0.0), 5.0),
        Err(MoveError::Latched(Fault::Envelope(_)))
    ));
    // Box, step and speed rules each refuse on their own.
    let env = Envelope::default();
    let p = home();
    let mut out = p;
    out.y_mm = 150.0;
    assert!(matches!(
        env.check(&out, &out, 5.0),
        Err(EnvelopeError::OutsideBox { axis: "y", .. })
    ));
    assert!(matches!(
        env.check(&p, &offset(0.0, 3.0), 5.0),
        Err(EnvelopeError::StepTooLong { .. })
    ));
    assert!(matches!(
        env.check(&p, &offset(0.0, 1.0), 40.0),
        Err(EnvelopeError::Speed { .. })
    ));
    assert!(matches!(
        env.check(&p, &offset(0.0, 1.0), f32::NAN),
        Err(EnvelopeError::NonFinite { .. })
    ));
    let mut floor = p;
    floor.z_mm = 34.5;
    let mut below = floor;
    below.z_mm = 33.9;
    assert!(matches!(
        env.check(&floor, &below, 5.0),
        Err(EnvelopeError::BelowFloor { .. })
    ));
    assert!(env.check(&p, &offset(-1.5, 1.0), 5.0).is_ok());
}

#[test]
fn moves_wait_for_arming_and_fresh_status() {
    let mut sim = healthy();
    sim.run_for(Duration::from_millis(50));
    assert!(matches!(
        sim.send(offset(-1.0, 0.0), 5.0),
        Err(MoveError::NotArmed)
    ));
    sim.link.arm(sim.now).expect("arm");
    sim.drain();
    // Before any STATUS after arming.
    assert!(matches!(
        sim.send(offset(-1.0, 0.0), 5.0),
        Err(MoveError::NotArmed | MoveError::StatusStale { .. })
    ));
    sim.run_for(Duration::from_millis(60));
    assert!(sim.send(offset(-1.0, 0.0), 5.0).is_ok());
}

#[test]
fn dead_robot_is_found_within_the_peer_timeout() {
    let mut sim = healthy();
    sim.arm();
    sim.robot_mute = true;
    let muted_at = sim.now;
    sim.run_for(Duration::from_millis(700));
    let (t, fault) = sim
        .events
        .iter()
        .find_map(|(t, e)| match e {
            Event::Latched(f) => Some((*t, f.clone())),
            _ => None,
        })
        .expect("latched");
    assert!(matches!(fault, Fault::PeerSilent { .. }), "{fault:?}");
    // Last frames arrived at most ~24 ms before muting; detection within 500 ms + one tick.
    assert!(
        t - muted_at <= Duration::from_millis(502),
        "found after {:?}",
        t - muted_at
    );
    assert!(
        t - muted_at >= Duration::from_millis(450),
        "not before the timeout: {:?}",
        t - muted_at
    );
}

#[test]
fn dead_pc_makes_the_robot_abort_and_latch() {
    let mut sim = healthy();
    sim.arm();
    let mut target = home();
    target.z_mm -= 2.0;
    let seq = sim.send(target, 1.0).expect("slow move");
    sim.run_for(Duration::from_millis(100));
    sim.pc_mute = true;
    sim.run_for(Duration::from_millis(700));
    assert!(sim.robot.is_latched());
    assert!(!sim.robot.in_motion());
    assert!(
        sim.robot.tool_position().distance_mm(&target) > 0.5,
        "stopped short of the target"
    );
    assert!(sim.done_at(seq).is_none());
}

#[test]
fn estop_latches_and_rearm_needs_release() {
    let mut sim = healthy();
    sim.arm();
    let seq = sim.send(offset(-2.0, 0.0), 2.0).expect("move");
    sim.run_for(Duration::from_millis(200));
    let latch_time = sim.now;
    sim.robot.inject_estop(sim.now);
    sim.run_for(Duration::from_millis(100));
    assert!(matches!(
        sim.latched_fault(),
        Fault::EStop {
            error_code: ALARM_SRVO_001_ESTOP
        } | Fault::MotionAborted { .. }
    ));
    assert!(sim.done_at(seq).is_none());
    assert!(matches!(
        sim.send(offset(-1.0, 0.0), 2.0),
        Err(MoveError::Latched(_))
    ));
    assert_eq!(
        sim.cart_moves_sent_after(latch_time),
        0,
        "no command after the latch"
    );
    sim.link.arm(sim.now).expect("arm");
    sim.run_for(Duration::from_millis(50));
    assert!(sim.events.iter().any(|(_, e)| *e
        == Event::ArmRefused {
            alarm_code: ALARM_SRVO_001_ESTOP
        }));
    assert!(!sim.link.is_armed());
    sim.robot.release_estop(sim.now);
    sim.arm();
    sim.run_for(Duration::from_millis(30));
    let next = sim.send(sim.robot.tool_position(), 2.0);
    let next = next.unwrap_or_else(|e| panic!("move after re-arm: {e}"));
    assert_eq!(next, seq + 1, "seq continues +1 across re-arms");
}

#[test]
fn knob_reply_delay_gives_reply_timeout() {
    let mut sim = healthy();
    sim.arm();
    sim.robot.set_knobs(FaultKnobs {
        reply_delay_ms: 400,
        ..FaultKnobs::default()
    });
    sim.run_for(Duration::from_millis(30));
    let seq = sim.send(offset(-1.0, 0.0), 5.0).expect("move");
    sim.run_for(Duration::from_millis(350));
    assert!(
        matches!(sim.latched_fault(), Fault::ReplyTimeout { msg_type: msg_type::CART_MOVE, seq: s, .. } if s == seq),
        "{:?}",
        sim.link.latched()
    );
}

#[test]
fn knob_reply_drop_gives_reply_timeout() {
    let mut sim = healthy();
    sim.arm();
    sim.robot.set_knobs(FaultKnobs {
        seed: 3,
        reply_drop_probability: 1.0,
        ..FaultKnobs::default()
    });
    sim.run_for(Duration::from_millis(30));
    sim.send(offset(-1.0, 0.0), 5.0).expect("move");
    sim.run_for(Duration::from_millis(400));
    assert!(matches!(
        sim.latched_fault(),
        Fault::ReplyTimeout {
            msg_type: msg_type::CART_MOVE,
            ..
        }
    ));
}

#[test]
fn knob_reply_before_execution_gives_late_rejection() {
    // The robot's floor is stricter than the PC's, so the PC lets a move through that the robot refuses.
    let mut cfg = RobotConfig::default();
    cfg.envelope.z_floor_mm = 59.5;
    for (quirk, expect_late) in [(true, true), (false, false)] {
        let knobs = FaultKnobs {
            reply_before_execution: quirk,
            ..FaultKnobs::default()
        };
        let mut sim = sim(cfg, knobs, link());
        sim.arm();
        sim.run_for(Duration::from_millis(30));
        let seq = sim
            .send(offset(-1.0, 0.0), 5.0)
            .expect("PC envelope allows it");
        sim.run_for(Duration::from_millis(50));
        let fault = sim.latched_fault();
        if expect_late {
            assert!(
                sim.events
                    .iter()
                    .any(|(_, e)| *e == Event::MoveAccepted { seq }),
                "SUCCESS came first"
            );
            assert!(
                matches!(fault, Fault::LateRejection { seq: s, reason: RejectReason::BelowFloor, .. } if s == seq),
                "{fault:?}"
            );
        } else {
            assert!(
                matches!(
                    fault,
                    Fault::MoveRejected {
                        reason: RejectReason::BelowFloor,
                        ..
                    }
                ),
                "{fault:?}"
            );
        }
    }
}

#[test]
fn knob_split_segments_is_transparent() {
    let knobs = FaultKnobs {
        seed: 11,
        segment_max_bytes: Some(3),
        ..FaultKnobs::default()
    };
    let mut sim = sim(RobotConfig::default(), knobs, link());
    sim.arm();
    let mut target = home();
    for _ in 0..3 {
        target.x_mm += 1.5;
        let seq = sim.send(target, 10.0).expect("move");
        sim.run_until_done(seq, Duration::from_secs(2));
    }
    assert!(sim.link.latched().is_none(), "{:?}", sim.link.latched());
    assert!(sim.robot.tool_position().distance_mm(&target) <= 0.08 + 1e-4);
}

#[test]
fn knob_state_stop_gives_stale_then_peer_silent() {
    let knobs = FaultKnobs {
        state_stop_at_ms: Some(300),
        ..FaultKnobs::default()
    };
    let mut sim = sim(RobotConfig::default(), knobs, link());
    sim.arm();
    sim.run_until(Duration::from_millis(450));
    assert!(
        matches!(sim.send(offset(-1.0, 0.0), 5.0), Err(MoveError::StatusStale { age_ms: Some(a) }) if a > 100)
    );
    assert!(
        sim.link.latched().is_none(),
        "stale status refuses but has not latched yet"
    );
    sim.run_until(Duration::from_millis(900));
    assert!(
        matches!(
            sim.latched_fault(),
            Fault::PeerSilent {
                port: Port::State,
                ..
            }
        ),
        "{:?}",
        sim.link.latched()
    );
}

#[test]
fn knob_alarm_mid_move_aborts_and_latches() {
    let knobs = FaultKnobs {
        alarm_mid_move: Some(AlarmMidMove {
            move_index: 1,
            alarm_code: ALARM_SRVO_050_COLLISION,
        }),
        ..FaultKnobs::default()
    };
    let mut sim = sim(RobotConfig::default(), knobs, link());
    sim.arm();
    let first = sim.send(offset(-2.0, 0.0), 10.0).expect("move 0");
    sim.run_until_done(first, Duration::from_secs(2));
    let second = sim.send(offset(-4.0, 0.0), 10.0).expect("move 1");
    sim.run_for(Duration::from_millis(600));
    assert!(sim.done_at(second).is_none());
    let fault = sim.latched_fault();
    assert!(
        matches!(fault, Fault::MotionAborted { seq, alarm_code: ALARM_SRVO_050_COLLISION } if seq == second)
            || fault
                == Fault::RobotAlarm {
                    error_code: ALARM_SRVO_050_COLLISION
                },
        "{fault:?}"
    );
    let z = f64::from(sim.robot.tool_position().z_mm);
    let (z2, z4) = (
        f64::from(offset(-2.0, 0.0).z_mm),
        f64::from(offset(-4.0, 0.0).z_mm),
    );
    assert!(z < z2 - 0.3 && z > z4 + 0.3, "stopped mid-move at z {z}");
}

#[test]
fn knob_drop_connection_gives_disconnected() {
    let knobs = FaultKnobs {
        drop_connection_at_ms: Some(400),
        ..FaultKnobs::default()
    };
    let mut sim = sim(RobotConfig::default(), knobs, link());
    sim.arm();
    sim.run_until(Duration::from_millis(500));
    assert!(matches!(sim.latched_fault(), Fault::Disconnected { .. }));
}

#[test]
fn robot_rejects_sequence_gap_and_frame_mismatch() {
    let mut r = RobotModel::new(
        RobotConfig::default(),
        FaultKnobs::default(),
        Duration::ZERO,
    );
    r.connect(Duration::ZERO, Port::Motion);
    let mv = |seq, uframe| {
        Frame::request(Body::CartMove(CartMove {
            seq,
            target: offset(-1.0, 0.0),
            speed_mm_s: 5.0,
            termination: Termination::Fine,
            uframe,
            utool: 8,
        }))
        .to_bytes()
    };
    r.handle_bytes(Duration::from_millis(1), Port::Motion, &mv(5, 8));
    r.handle_bytes(Duration::from_millis(2), Port::Motion, &mv(7, 8));
    assert_eq!(
        replies_of(&mut r),
        vec![
            (ReplyCode::Success, RejectReason::Accepted),
            (ReplyCode::Failure, RejectReason::SequenceGap)
        ]
    );
    let mut r = RobotModel::new(
        RobotConfig::default(),
        FaultKnobs::default(),
        Duration::ZERO,
    );
    r.connect(Duration::ZERO, Port::Motion);
    r.handle_bytes(Duration::from_millis(1), Port::Motion, &mv(1, 3));
    assert_eq!(
        replies_of(&mut r),
        vec![(ReplyCode::Failure, RejectReason::FrameMismatch)]
    );
}

#[test]
fn robot_answers_both_ping_forms_and_stop() {
    let mut r = RobotModel::new(
        RobotConfig::default(),
        FaultKnobs::default(),
        Duration::ZERO,
    );
    r.connect(Duration::ZERO, Port::Motion);
    let empty = Frame::request(Body::Ping(adapters::fanuc::wire::Ping::Empty));
    let dummy = Frame::request(Body::Ping(adapters::fanuc::wire::Ping::Dummy([1; 10])));
    let stop = Frame::request(Body::JointTrajPt(adapters::fanuc::wire::JointTrajPt::stop()));
    let mut bytes = empty.to_bytes();
    bytes.extend(dummy.to_bytes());
    bytes.extend(stop.to_bytes());
    r.handle_bytes(Duration::from_millis(1), Port::Motion, &bytes);
    let mut d = Decoder::new();
    let mut replies = Vec::new();
    while let Some(o) = r.poll_transmit() {
        if let Output::Send { bytes, .. } = o {
            d.feed(&bytes);
            while let Some(Ok(f)) = d.poll() {
                if f.comm_type == CommType::Reply {
                    replies.push(f);
                }
            }
        }
    }
    assert_eq!(replies.len(), 3);
    assert_eq!(replies[0], Frame::reply(empty.body, true));
    assert_eq!(replies[1], Frame::reply(dummy.body, true));
    assert!(
        matches!(replies[2].body, Body::JointPosition(jp) if jp.seq == -4)
            && replies[2].reply_code == ReplyCode::Success
    );
}

#[test]
fn model_is_deterministic_for_a_seed() {
    let run = |seed| {
        let cfg = RobotConfig {
            seed,
            ..RobotConfig::default()
        };
        let mut sim = sim(cfg, FaultKnobs::default(), link());
        sim.arm();
        let seq = sim.send(offset(-2.0, 0.0), 10.0).expect("move");
        sim.run_until_done(seq, Duration::from_secs(2));
        sim.robot.tool_position()
    };
    assert_eq!(run(5), run(5));
    assert_ne!(run(5), run(6));
}

#[test]
fn state_is_published_at_about_41_hz_and_heartbeats_at_about_10_hz() {
    let mut r = RobotModel::new(
        RobotConfig::default(),
        FaultKnobs::default(),
        Duration::ZERO,
    );
    r.connect(Duration::ZERO, Port::Motion);
    r.connect(Duration::ZERO, Port::State);
    r.advance(Duration::from_secs(1));
    let (mut status, mut state, mut heartbeats) = (0, 0, 0);
    let mut decoders = [Decoder::new(), Decoder::new()];
    while let Some(o) = r.poll_transmit() {
        if let Output::Send { port, bytes } = o {
            let d = &mut decoders[usize::from(port == Port::State)];
            d.feed(&bytes);
            while let Some(Ok(f)) = d.poll() {
                match (port, f.body) {
                    (Port::State, Body::Status(_)) => status += 1,
                    (Port::State, Body::CartState(_)) => state += 1,
                    (Port::Motion, Body::Heartbeat(_)) => heartbeats += 1,
                    other => panic!("unexpected {other:?}"),
                }
            }
        }
    }
    assert!((41..=42).contains(&status), "{status} STATUS/s");
    assert_eq!(status, state);
    assert!((10..=11).contains(&heartbeats), "{heartbeats} heartbeats/s");
}

#[test]
fn cnt_moves_skip_the_fine_settle() {
    let run = |termination| {
        let mut p = healthy();
        p.arm();
        let mut target = home();
        let mut seqs = Vec::new();
        let t0 = p.now;
        for _ in 0..2 {
            target.x_mm += 1.0;
            let seq = p
                .link
                .send_move(p.now, target, 10.0, termination)
                .expect("move");
            p.drain();
            seqs.push(seq);
        }
        let last = seqs[1];
        p.run_until_done(last, Duration::from_secs(2)) - t0
    };
    let fine = run(Termination::Fine);
    let cnt = run(Termination::Cnt(50));
    let settle = Duration::from_millis(RobotConfig::default().fine_settle_ms);
    // Two FINE settles against none, give or take one ITP tick and the noise.
    assert!(fine > cnt + settle, "fine {fine:?} vs cnt {cnt:?}");
}
