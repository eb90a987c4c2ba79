//! Device states and faults in words, with units and fixed precision, for people: what the command
//! line prints, the probe report carries and the host's trial faults keep. Nothing here is Rust
//! `Debug` text; machines read the JSON, which keeps the structured values.

use adapters::fanuc::envelope::EnvelopeError;
use adapters::fanuc::link::{Event as FanucEvent, Fault as FanucFault, MoveError, Port};
use adapters::fanuc::wire::{
    Body, CommType, Frame, Pose, RejectReason, RobotMode, RobotStatus, TriState,
};
use adapters::netft::config::ConfigSource;
use adapters::netft::link::{Event as NetftEvent, Fault as NetftFault, FaultKind};
use controller::Phase;

use crate::host::safety::Violation;

/// `yes`, `no` or `unknown`.
pub fn tri(t: TriState) -> &'static str {
    match t {
        TriState::True => "yes",
        TriState::False => "no",
        TriState::Unknown => "unknown",
    }
}

/// `on`, `off` or `unknown`.
pub fn on_off(t: TriState) -> &'static str {
    match t {
        TriState::True => "on",
        TriState::False => "off",
        TriState::Unknown => "unknown",
    }
}

/// `auto`, `manual (T1/T2)` or `unknown`.
pub fn robot_mode(m: RobotMode) -> &'static str {
    match m {
        RobotMode::Auto => "auto",
        RobotMode::Manual => "manual (T1/T2)",
        RobotMode::Unknown => "unknown",
    }
}

/// A STATUS in one line.
pub fn robot_status(s: &RobotStatus) -> String {
    format!(
        "drives {}, e-stop {}, mode {}, error code {}, in alarm {}, in motion {}, motion possible {}",
        on_off(s.drives_powered),
        if s.e_stopped.is_true() {
            "PRESSED"
        } else {
            on_off(s.e_stopped)
        },
        robot_mode(s.mode),
        s.error_code,
        tri(s.in_error),
        tri(s.in_motion),
        tri(s.motion_possible)
    )
}

/// Why a STATUS does not allow motion (empty when it does).
pub fn not_ready_because(s: &RobotStatus) -> String {
    let mut why = Vec::new();
    if !s.drives_powered.is_true() {
        why.push("drives not powered");
    }
    if !s.e_stopped.is_false() {
        why.push("e-stop pressed or unknown");
    }
    if !s.in_error.is_false() {
        why.push("controller in alarm");
    }
    if !s.motion_possible.is_true() {
        why.push("motion not possible (held, or the program not running)");
    }
    why.join(", ")
}

/// True for the reasons that are the robot's envelope (box, floor, step, speed, soft limit).
pub fn is_envelope_reason(r: RejectReason) -> bool {
    matches!(
        r,
        RejectReason::OutsideBox
            | RejectReason::BelowFloor
            | RejectReason::StepTooLong
            | RejectReason::SpeedOutOfRange
            | RejectReason::SoftLimit
    )
}

fn port(p: Port) -> &'static str {
    match p {
        Port::Motion => "motion",
        Port::State => "state",
    }
}

/// A Fanuc link fault in words.
pub fn fanuc_fault(f: &FanucFault) -> String {
    match f {
        FanucFault::PeerSilent { port: p, silent_ms } => {
            format!(
                "the robot's {} port was silent for {silent_ms} ms",
                port(*p)
            )
        }
        FanucFault::Disconnected { port: p } => {
            format!("the robot's {} connection closed", port(*p))
        }
        FanucFault::Framing { port: p, error } => {
            format!("bytes on the {} port do not decode: {error}", port(*p))
        }
        FanucFault::ReplyTimeout {
            msg_type,
            seq,
            waited_ms,
        } => format!(
            "no reply to {} seq {seq} within {waited_ms} ms",
            msg_type_name(*msg_type)
        ),
        FanucFault::MoveRejected {
            seq,
            reason,
            alarm_code,
        } => format!(
            "the robot rejected move {seq}: {} (alarm {alarm_code})",
            reason
        ),
        FanucFault::LateRejection {
            seq,
            reason,
            alarm_code,
        } => format!(
            "the robot rejected move {seq} after accepting it: {} (alarm {alarm_code})",
            reason
        ),
        FanucFault::MotionAborted { seq, alarm_code } => {
            format!("the robot aborted move {seq} (alarm {alarm_code})")
        }
        FanucFault::MotionTimeout { seq, waited_ms } => {
            format!("move {seq} not done after {waited_ms} ms")
        }
        FanucFault::EStop { error_code } => format!("robot e-stopped (error {error_code})"),
        FanucFault::RobotAlarm { error_code } => format!("robot alarm {error_code}"),
        FanucFault::RobotNotReady { status } => {
            format!("robot not ready: {}", not_ready_because(status))
        }
        FanucFault::HeartbeatGap { expected, got } => {
            format!("robot heartbeat seq {got}, expected {expected}")
        }
        FanucFault::Unexpected { msg_type, seq } => format!(
            "unexpected {} seq {seq} from the robot",
            msg_type_name(*msg_type)
        ),
        FanucFault::Envelope(e) => format!("adapter envelope: {}", envelope_error(e)),
        FanucFault::StopRequested => "stop requested".into(),
        other => other.to_string(),
    }
}

/// A Fanuc link event in words.
pub fn fanuc_event(e: &FanucEvent) -> String {
    match e {
        FanucEvent::Armed => "armed".into(),
        FanucEvent::Latched(f) => format!("latched: {}", fanuc_fault(f)),
        FanucEvent::ArmRefused { alarm_code } => {
            format!("the robot refused to arm (alarm {alarm_code})")
        }
        FanucEvent::MoveAccepted { seq } => format!("move {seq} accepted"),
        FanucEvent::MoveDone { seq, pose: Some(p) } => format!("move {seq} done at {}", pose(p)),
        FanucEvent::MoveDone { seq, pose: None } => format!("move {seq} done"),
        FanucEvent::Pong => "PING answered".into(),
        FanucEvent::EventsDropped { count } => format!("{count} link events dropped"),
        _ => "a link event".into(),
    }
}

/// Why the link refused a move, in words.
pub fn move_error(e: &MoveError) -> String {
    match e {
        MoveError::Latched(f) => format!("the link is latched: {}", fanuc_fault(f)),
        MoveError::NotArmed => "the link is not armed".into(),
        MoveError::StatusStale { age_ms: Some(age) } => {
            format!("the newest STATUS is {age} ms old")
        }
        MoveError::StatusStale { age_ms: None } => "no STATUS since arming".into(),
        MoveError::RobotNotReady { status } => {
            format!("robot not ready: {}", not_ready_because(status))
        }
        MoveError::Busy { in_flight } => format!("{in_flight} moves in flight"),
        MoveError::NoPose => "no robot pose to measure the step from".into(),
        MoveError::Envelope(e) => format!("adapter envelope: {}", envelope_error(e)),
        other => other.to_string(),
    }
}

/// An adapter envelope violation in words (mm to 3 decimals).
pub fn envelope_error(e: &EnvelopeError) -> String {
    match e {
        EnvelopeError::NonFinite { field } => format!("{field} is not a finite number"),
        EnvelopeError::OutsideBox {
            axis,
            value_mm,
            min_mm,
            max_mm,
        } => format!(
            "target {axis} {value_mm:.3} mm is outside the box {axis} {min_mm:.3} .. {max_mm:.3} mm"
        ),
        EnvelopeError::BelowFloor { z_mm, floor_mm } => {
            format!("target z {z_mm:.3} mm is below the floor z {floor_mm:.3} mm")
        }
        EnvelopeError::StepTooLong { step_mm, max_mm } => {
            format!("a step of {step_mm:.3} mm is over the step limit {max_mm:.3} mm")
        }
        EnvelopeError::Speed {
            speed_mm_s,
            max_mm_s,
        } => format!("speed {speed_mm_s:.3} mm/s is not in (0, {max_mm_s:.3}] mm/s"),
        other => other.to_string(),
    }
}

/// A safety monitor violation in words (mm to 3 decimals).
pub fn violation(v: &Violation) -> String {
    match v {
        Violation::OutsideEnvelope { target_mm } => format!(
            "target {} is outside the safety monitor's box",
            position_mm(*target_mm)
        ),
        Violation::NonFiniteTarget { target_mm } => format!(
            "target ({}, {}, {}) mm is not finite",
            target_mm[0], target_mm[1], target_mm[2]
        ),
        // The others print their values with fixed precision already.
        other => other.to_string(),
    }
}

/// A number to at most 3 decimals, trailing zeros dropped (`25`, `32.1`, `0.3` for
/// 0.30000000000000004).
pub fn num(v: f64) -> String {
    let text = format!("{v:.3}");
    let text = if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        text
    };
    if text == "-0" { "0".into() } else { text }
}

/// `(x, y, z) mm` to 3 decimals.
pub fn position_mm(p: [f64; 3]) -> String {
    format!("({:.3}, {:.3}, {:.3}) mm", p[0], p[1], p[2])
}

/// A tool pose: position in mm and W, P, R in degrees, to 3 decimals.
pub fn pose(p: &Pose) -> String {
    format!(
        "x {:.3} y {:.3} z {:.3} mm, w {:.3} p {:.3} r {:.3} deg",
        p.x_mm, p.y_mm, p.z_mm, p.w_deg, p.p_deg, p.r_deg
    )
}

/// A wrench: forces in N to 4 decimals, torques in N·m to 6.
pub fn wrench(w: &[f64; 6]) -> String {
    format!(
        "Fx {:.4} Fy {:.4} Fz {:.4} N, Tx {:.6} Ty {:.6} Tz {:.6} N·m",
        w[0], w[1], w[2], w[3], w[4], w[5]
    )
}

/// Where a Net F/T configuration came from.
pub fn config_source(s: ConfigSource) -> &'static str {
    match s {
        ConfigSource::Http => "HTTP (netftapi2.xml)",
        ConfigSource::TcpCalInfo => "TCP READCALINFO (rate assumed)",
        ConfigSource::Override => "the caller's override",
    }
}

fn fault_kind(k: FaultKind) -> &'static str {
    match k {
        FaultKind::Saturation => "saturation",
        FaultKind::DeviceError => "device error",
        FaultKind::MonitorLatched => "latched monitor condition",
        FaultKind::Stale => "staleness",
        _ => "a fault",
    }
}

/// A Net F/T link fault in words.
pub fn netft_fault(f: &NetftFault) -> String {
    match f {
        NetftFault::Saturation {
            status,
            rdt_sequence,
        } => format!("transducer saturated from rdt_sequence {rdt_sequence} (status {status})"),
        NetftFault::DeviceError { status } => format!("device error bits (status {status})"),
        NetftFault::MonitorLatched { status } => {
            format!("a monitor condition latched (status {status})")
        }
        NetftFault::Stale { silent_for } => format!(
            "no valid record for {:.1} ms",
            silent_for.as_secs_f64() * 1000.0
        ),
        NetftFault::Disconnected { attempts } => {
            format!("no data after {attempts} start requests")
        }
        NetftFault::Reboot { from_ft, to_ft } => {
            format!("the box rebooted (ft_sequence {from_ft} to {to_ft})")
        }
        NetftFault::FtStall { ft_sequence } => {
            format!("ft_sequence stalled at {ft_sequence}")
        }
        NetftFault::UnexpectedRestart { rdt_sequence } => {
            format!("the stream restarted at rdt_sequence {rdt_sequence} without a start request")
        }
        NetftFault::Malformed { len_bytes } => {
            format!("a datagram of {len_bytes} bytes does not decode")
        }
        _ => "a fault".into(),
    }
}

/// A Net F/T link event (other than a sample) in words.
pub fn netft_event(e: &NetftEvent) -> String {
    match e {
        NetftEvent::Sample(s) => format!("sample rdt_sequence {}", s.rdt_sequence),
        NetftEvent::Streaming => "streaming".into(),
        NetftEvent::Fault(f) => netft_fault(f),
        NetftEvent::Cleared(k) => format!("{} cleared", fault_kind(*k)),
        NetftEvent::TareDone { bias, samples } => {
            format!("host tare over {samples} samples: {}", wrench(bias))
        }
        NetftEvent::TareFailed => "host tare failed: no sample in the window".into(),
        _ => "a link event".into(),
    }
}

/// A controller phase in words.
pub fn phase(p: Phase) -> &'static str {
    match p {
        Phase::MovingToStart => "moving to the start pose",
        Phase::Approaching => "approaching",
        Phase::StaticIndenting => "indenting",
        Phase::StaticSettling => "settling",
        Phase::StaticMeasuring => "measuring",
        Phase::Seeding => "seeding",
        Phase::Palpating => "palpating",
        Phase::Retracting => "retracting",
        Phase::Finished => "finished",
    }
}

/// A simple_message msg_type by name.
pub fn msg_type_name(msg_type: i32) -> String {
    use adapters::fanuc::wire::msg_type as m;
    let name = match msg_type {
        m::PING => "PING",
        m::JOINT_POSITION => "JOINT_POSITION",
        m::JOINT_TRAJ_PT => "JOINT_TRAJ_PT",
        m::STATUS => "STATUS",
        m::CART_MOVE => "CART_MOVE",
        m::CART_MOVE_REPLY => "CART_MOVE_REPLY",
        m::CART_STATE => "CART_STATE",
        m::HEARTBEAT => "HEARTBEAT",
        m::RESET => "RESET",
        m::MOTION_DONE => "MOTION_DONE",
        other => return format!("msg_type {other}"),
    };
    name.into()
}

/// A decoded simple_message frame in one line.
pub fn fanuc_frame(frame: &Frame) -> String {
    let kind = match frame.comm_type {
        CommType::Topic => "topic",
        CommType::Request => "request",
        CommType::Reply => "reply",
    };
    let name = msg_type_name(frame.body.msg_type());
    let body = match &frame.body {
        Body::CartMove(m) => format!(
            "seq {} to {} at {:.3} mm/s, UFRAME {} / UTOOL {}",
            m.seq,
            pose(&m.target),
            m.speed_mm_s,
            m.uframe,
            m.utool
        ),
        Body::CartMoveReply(r) => format!("seq {}: {} (alarm {})", r.seq, r.reason, r.alarm_code),
        Body::CartState(s) => format!(
            "seq {} at {}, in motion {}, done seq {}",
            s.seq,
            pose(&s.pose),
            if s.in_motion { "yes" } else { "no" },
            s.done_seq
        ),
        Body::Heartbeat(h) => format!("seq {} at {} ms", h.seq, h.time_ms),
        Body::Reset(r) => format!("seq {} (alarm {})", r.seq, r.alarm_code),
        Body::Status(s) => robot_status(s),
        Body::JointTrajPt(j) => format!("seq {}", j.seq),
        Body::JointPosition(j) => format!("seq {}", j.seq),
        Body::MotionDone(d) => format!(
            "seq {} at {} (alarm {})",
            d.seq,
            pose(&d.pose),
            d.alarm_code
        ),
        Body::Ping(_) => String::new(),
    };
    if body.is_empty() {
        format!("{name} {kind}")
    } else {
        format!("{name} {kind}: {body}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_not_ready_fault_names_the_reasons_without_debug_text() {
        let status = RobotStatus {
            drives_powered: TriState::False,
            e_stopped: TriState::False,
            error_code: 0,
            in_error: TriState::False,
            in_motion: TriState::False,
            mode: RobotMode::Auto,
            motion_possible: TriState::True,
        };
        let text = fanuc_fault(&FanucFault::RobotNotReady { status });
        assert_eq!(text, "robot not ready: drives not powered");
        assert!(!robot_status(&status).contains('{'));
    }

    #[test]
    fn a_box_violation_prints_the_target_to_three_decimals() {
        let v = Violation::OutsideEnvelope {
            target_mm: [0.1 + 0.2, 1.0 / 3.0, 520.0],
        };
        assert_eq!(
            violation(&v),
            "target (0.300, 0.333, 520.000) mm is outside the safety monitor's box"
        );
    }

    #[test]
    fn numbers_drop_float_tails_and_trailing_zeros() {
        assert_eq!(num(0.1 + 0.2), "0.3");
        assert_eq!(num(25.0), "25");
        assert_eq!(num(32.1), "32.1");
        assert_eq!(num(-0.0001), "0");
        assert_eq!(num(-2.5), "-2.5");
    }

    #[test]
    fn the_envelope_reasons_are_the_robots_limits() {
        assert!(is_envelope_reason(RejectReason::BelowFloor));
        assert!(!is_envelope_reason(RejectReason::NotReady));
    }
}
