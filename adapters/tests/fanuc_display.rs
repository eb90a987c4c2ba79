//! The Fanuc types in words: no Rust `Debug` text, fixed precision.

use palpate_adapters::fanuc::envelope::EnvelopeError;
use palpate_adapters::fanuc::link::{Event, Fault, MoveError, Port};
use palpate_adapters::fanuc::wire::{
    Body, CartMove, Frame, MsgTypeName, Pose, RejectReason, RobotMode, RobotStatus, Termination,
    TriState, msg_type,
};

fn status(drives: TriState) -> RobotStatus {
    RobotStatus {
        drives_powered: drives,
        e_stopped: TriState::False,
        error_code: 0,
        in_error: TriState::False,
        in_motion: TriState::False,
        mode: RobotMode::Auto,
        motion_possible: TriState::True,
    }
}

#[test]
fn a_not_ready_fault_names_the_reasons_without_debug_text() {
    let s = status(TriState::False);
    assert_eq!(
        Fault::RobotNotReady { status: s }.to_string(),
        "robot not ready: drives not powered"
    );
    assert_eq!(
        MoveError::RobotNotReady { status: s }.to_string(),
        "robot not ready: drives not powered"
    );
    assert_eq!(
        s.to_string(),
        "drives off, e-stop off, mode auto, error code 0, in alarm no, in motion no, \
         motion possible yes"
    );
    assert_eq!(status(TriState::True).not_ready_because(), "");
}

#[test]
fn faults_name_the_port_and_the_message_type() {
    assert_eq!(
        Fault::PeerSilent {
            port: Port::State,
            silent_ms: 500
        }
        .to_string(),
        "the robot's state port was silent for 500 ms"
    );
    assert_eq!(
        Fault::ReplyTimeout {
            msg_type: msg_type::CART_MOVE,
            seq: 3,
            waited_ms: 250
        }
        .to_string(),
        "no reply to CART_MOVE seq 3 within 250 ms"
    );
    assert_eq!(MsgTypeName(999).to_string(), "msg_type 999");
    assert_eq!(
        MoveError::StatusStale { age_ms: None }.to_string(),
        "no STATUS since arming"
    );
    assert_eq!(
        MoveError::StatusStale { age_ms: Some(80) }.to_string(),
        "the newest STATUS is 80 ms old"
    );
}

#[test]
fn envelope_errors_and_poses_print_millimetres_to_three_decimals() {
    let e = EnvelopeError::BelowFloor {
        z_mm: 0.1 + 0.2,
        floor_mm: 1.0 / 3.0,
    };
    assert_eq!(
        e.to_string(),
        "target z 0.300 mm is below the floor z 0.333 mm"
    );
    assert_eq!(
        Fault::Envelope(e).to_string(),
        "adapter envelope: target z 0.300 mm is below the floor z 0.333 mm"
    );
    let pose = Pose::new(400.0, 0.0, 41.5, 180.0, 0.0, 0.0);
    assert_eq!(
        Event::MoveDone {
            seq: 2,
            pose: Some(pose)
        }
        .to_string(),
        "move 2 done at x 400.000 y 0.000 z 41.500 mm, w 180.000 p 0.000 r 0.000 deg"
    );
    let frame = Frame::request(Body::CartMove(CartMove {
        seq: 2,
        target: pose,
        speed_mm_s: 5.0,
        uframe: 8,
        utool: 8,
        termination: Termination::Fine,
    }));
    assert_eq!(
        frame.to_string(),
        "CART_MOVE request: seq 2 to x 400.000 y 0.000 z 41.500 mm, w 180.000 p 0.000 r 0.000 \
         deg at 5.000 mm/s, UFRAME 8 / UTOOL 8"
    );
    for text in [e.to_string(), frame.to_string(), pose.to_string()] {
        assert!(!text.contains('{'), "{text}");
    }
}

#[test]
fn the_envelope_reasons_are_the_robots_limits() {
    assert!(RejectReason::BelowFloor.is_envelope());
    assert!(RejectReason::SoftLimit.is_envelope());
    assert!(!RejectReason::NotReady.is_envelope());
}
