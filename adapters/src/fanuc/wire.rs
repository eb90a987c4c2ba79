//! simple_message wire codec (pure): the one definition of the Fanuc frames.
//!
//! Every frame is big-endian: `length: i32` (bytes after itself), `msg_type: i32`, `comm_type: i32`,
//! `reply_code: i32`, then the body of int32/float32 words. The standard messages follow REP-I0006;
//! the project messages live in the Fanuc vendor range 1400–1499. [`LAYOUTS`] is the single table of
//! message layouts; `docs/protocol-fanuc.md` and the snapshot tests pin it.
//!
//! [`Decoder`] accepts any fragmentation down to one byte. A length prefix that is negative, shorter
//! than a header or over [`MAX_LENGTH`] makes the framing unrecoverable: the decoder returns a fatal
//! error and keeps returning it until [`Decoder::reset`]. A frame with a sane length but an unknown
//! type, a wrong length for its type or an invalid header/field is consumed whole and reported as a
//! recoverable error, so framing is never silently lost.

use std::fmt;

use thiserror::Error;

pub use super::layout::{FieldLayout, LAYOUTS, MessageLayout, layout_table_markdown};

/// Bytes of the length prefix.
pub const PREFIX_LEN_BYTES: usize = 4;
/// Bytes of the header after the prefix (msg_type, comm_type, reply_code).
pub const HEADER_LEN_BYTES: i32 = 12;
/// Largest length prefix accepted (the largest REP-I0006 message, JOINT_FEEDBACK, has 132).
pub const MAX_LENGTH: i32 = 256;

/// msg_type identifiers.
pub mod msg_type {
    /// PING (REP-I0006).
    pub const PING: i32 = 1;
    /// JOINT_POSITION (REP-I0006; Fanuc uses it for state and for trajectory replies).
    pub const JOINT_POSITION: i32 = 10;
    /// JOINT_TRAJ_PT (REP-I0006).
    pub const JOINT_TRAJ_PT: i32 = 11;
    /// STATUS (REP-I0006).
    pub const STATUS: i32 = 13;
    /// Project: Cartesian linear move request.
    pub const CART_MOVE: i32 = 1400;
    /// Project: reply to [`CART_MOVE`].
    pub const CART_MOVE_REPLY: i32 = 1401;
    /// Project: Cartesian state topic.
    pub const CART_STATE: i32 = 1402;
    /// Project: heartbeat topic, both directions.
    pub const HEARTBEAT: i32 = 1403;
    /// Project: reset / re-arm request and its reply.
    pub const RESET: i32 = 1404;
    /// Project: motion-done topic on the motion port.
    pub const MOTION_DONE: i32 = 1405;
}

/// A msg_type by name (`CART_MOVE`), or `msg_type N` for one this codec does not know.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MsgTypeName(pub i32);

impl fmt::Display for MsgTypeName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = match self.0 {
            msg_type::PING => "PING",
            msg_type::JOINT_POSITION => "JOINT_POSITION",
            msg_type::JOINT_TRAJ_PT => "JOINT_TRAJ_PT",
            msg_type::STATUS => "STATUS",
            msg_type::CART_MOVE => "CART_MOVE",
            msg_type::CART_MOVE_REPLY => "CART_MOVE_REPLY",
            msg_type::CART_STATE => "CART_STATE",
            msg_type::HEARTBEAT => "HEARTBEAT",
            msg_type::RESET => "RESET",
            msg_type::MOTION_DONE => "MOTION_DONE",
            other => return write!(f, "msg_type {other}"),
        };
        f.write_str(name)
    }
}

/// JOINT_TRAJ_PT sequence value STOP_TRAJECTORY (REP-I0006).
pub const SEQ_STOP_TRAJECTORY: i32 = -4;

/// A decode failure. Fatal variants ([`WireError::is_fatal`]) mean the framing is lost.
#[derive(Debug, Clone, PartialEq, Eq, Error, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub enum WireError {
    /// The length prefix is negative (fatal).
    #[error("negative length prefix {length}")]
    NegativeLength {
        /// The length prefix as read.
        length: i32,
    },
    /// The length prefix is shorter than the 12-byte header (fatal).
    #[error("length prefix {length} shorter than the 12-byte header")]
    LengthTooShort {
        /// The length prefix as read.
        length: i32,
    },
    /// The length prefix exceeds [`MAX_LENGTH`] (fatal).
    #[error("length prefix {length} over the maximum {max}")]
    LengthTooLarge {
        /// The length prefix as read.
        length: i32,
        /// The maximum accepted.
        max: i32,
    },
    /// A known msg_type with a length that does not fit its layout (frame skipped).
    #[error("msg_type {msg_type}: length {length} does not fit its layout")]
    WrongLength {
        /// The msg_type.
        msg_type: i32,
        /// The length prefix as read.
        length: i32,
    },
    /// A msg_type this codec does not know (frame skipped).
    #[error("unknown msg_type {msg_type} (length {length})")]
    UnknownMsgType {
        /// The msg_type.
        msg_type: i32,
        /// The length prefix as read.
        length: i32,
    },
    /// comm_type is not 1, 2 or 3 (frame skipped).
    #[error("msg_type {msg_type}: invalid comm_type {comm_type}")]
    InvalidCommType {
        /// The msg_type.
        msg_type: i32,
        /// The comm_type as read.
        comm_type: i32,
    },
    /// reply_code invalid for the comm_type (frame skipped).
    #[error("msg_type {msg_type}: reply_code {reply_code} invalid for comm_type {comm_type}")]
    InvalidReplyCode {
        /// The msg_type.
        msg_type: i32,
        /// The comm_type.
        comm_type: i32,
        /// The reply_code as read.
        reply_code: i32,
    },
    /// A body field holds a value outside its enumeration (frame skipped).
    #[error("msg_type {msg_type}: field {field} has invalid value {value}")]
    InvalidField {
        /// The msg_type.
        msg_type: i32,
        /// The field name as in [`LAYOUTS`].
        #[serde(with = "crate::fanuc::names")]
        field: crate::fanuc::names::Name,
        /// The value as read.
        value: i32,
    },
    /// [`decode_frame`] was given fewer bytes than the frame needs.
    #[error("truncated frame: need {needed} bytes, have {available}")]
    Truncated {
        /// Bytes the frame needs.
        needed: usize,
        /// Bytes available.
        available: usize,
    },
}

impl WireError {
    /// True when the framing is lost and the stream must be reset (reconnect).
    pub fn is_fatal(&self) -> bool {
        matches!(
            self,
            Self::NegativeLength { .. } | Self::LengthTooShort { .. } | Self::LengthTooLarge { .. }
        )
    }
}

/// simple_message comm_type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum CommType {
    /// 1: topic (no reply).
    Topic,
    /// 2: service request.
    Request,
    /// 3: service reply.
    Reply,
}

impl CommType {
    /// Wire value.
    pub fn code(self) -> i32 {
        match self {
            Self::Topic => 1,
            Self::Request => 2,
            Self::Reply => 3,
        }
    }
    fn from_code(code: i32) -> Option<Self> {
        match code {
            1 => Some(Self::Topic),
            2 => Some(Self::Request),
            3 => Some(Self::Reply),
            _ => None,
        }
    }
}

/// simple_message reply_code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum ReplyCode {
    /// 0: unused (topics and requests).
    Unused,
    /// 1: success.
    Success,
    /// 2: failure.
    Failure,
}

impl ReplyCode {
    /// Wire value.
    pub fn code(self) -> i32 {
        match self {
            Self::Unused => 0,
            Self::Success => 1,
            Self::Failure => 2,
        }
    }
    fn from_code(code: i32) -> Option<Self> {
        match code {
            0 => Some(Self::Unused),
            1 => Some(Self::Success),
            2 => Some(Self::Failure),
            _ => None,
        }
    }
}

/// REP-I0006 tri-state (-1 unknown, 0 false, 1 true).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum TriState {
    /// -1.
    Unknown,
    /// 0.
    False,
    /// 1.
    True,
}

impl TriState {
    /// Wire value.
    pub fn code(self) -> i32 {
        match self {
            Self::Unknown => -1,
            Self::False => 0,
            Self::True => 1,
        }
    }
    fn from_code(code: i32) -> Option<Self> {
        match code {
            -1 => Some(Self::Unknown),
            0 => Some(Self::False),
            1 => Some(Self::True),
            _ => None,
        }
    }
    /// From a boolean.
    pub fn from_bool(value: bool) -> Self {
        if value { Self::True } else { Self::False }
    }
    /// True only for [`TriState::True`].
    pub fn is_true(self) -> bool {
        self == Self::True
    }
    /// True only for [`TriState::False`].
    pub fn is_false(self) -> bool {
        self == Self::False
    }
    /// `yes`, `no` or `unknown`.
    pub fn yes_no(self) -> &'static str {
        match self {
            Self::True => "yes",
            Self::False => "no",
            Self::Unknown => "unknown",
        }
    }
    /// `on`, `off` or `unknown`.
    pub fn on_off(self) -> &'static str {
        match self {
            Self::True => "on",
            Self::False => "off",
            Self::Unknown => "unknown",
        }
    }
}

/// REP-I0006 robot mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum RobotMode {
    /// -1.
    Unknown,
    /// 1 (T1/T2).
    Manual,
    /// 2.
    Auto,
}

impl RobotMode {
    /// Wire value.
    pub fn code(self) -> i32 {
        match self {
            Self::Unknown => -1,
            Self::Manual => 1,
            Self::Auto => 2,
        }
    }
    fn from_code(code: i32) -> Option<Self> {
        match code {
            -1 => Some(Self::Unknown),
            1 => Some(Self::Manual),
            2 => Some(Self::Auto),
            _ => None,
        }
    }
}

impl fmt::Display for RobotMode {
    /// `auto`, `manual (T1/T2)` or `unknown`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Auto => "auto",
            Self::Manual => "manual (T1/T2)",
            Self::Unknown => "unknown",
        })
    }
}

/// PING body: industrial_core sends none, REP-I0006 shows ten dummy int32.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Ping {
    /// Empty body (length 12).
    Empty,
    /// Ten dummy int32 words (length 52), kept for an exact echo.
    Dummy([i32; 10]),
}

/// JOINT_POSITION (10).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JointPosition {
    /// Sequence (0 as state; echoed in trajectory replies).
    pub seq: i32,
    /// Joint positions in rad (unused entries 0).
    pub joints_rad: [f32; 10],
}

/// JOINT_TRAJ_PT (11).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JointTrajPt {
    /// Sequence (≥ 0 index, or −1..−4 special values).
    pub seq: i32,
    /// Joint positions in rad.
    pub joints_rad: [f32; 10],
    /// Velocity as a fraction (0, 1] of the maximum.
    pub velocity_fraction: f32,
    /// Duration in s.
    pub duration_s: f32,
}

impl JointTrajPt {
    /// STOP_TRAJECTORY (seq −4, all zeros).
    pub fn stop() -> Self {
        Self {
            seq: SEQ_STOP_TRAJECTORY,
            joints_rad: [0.0; 10],
            velocity_fraction: 0.0,
            duration_s: 0.0,
        }
    }
}

/// STATUS (13).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RobotStatus {
    /// Servo power on.
    pub drives_powered: TriState,
    /// Any E-stop active.
    pub e_stopped: TriState,
    /// Latest alarm code (facility × 1000 + number, e.g. 11001 = SRVO-001), 0 none.
    pub error_code: i32,
    /// Controller in alarm.
    pub in_error: TriState,
    /// Robot moving.
    pub in_motion: TriState,
    /// Operating mode.
    pub mode: RobotMode,
    /// Motion possible (no alarm, not held, drives on, program running).
    pub motion_possible: TriState,
}

impl RobotStatus {
    /// True when a move may be commanded: motion possible, no error, no e-stop, drives powered.
    pub fn allows_motion(&self) -> bool {
        self.motion_possible.is_true()
            && self.in_error.is_false()
            && self.e_stopped.is_false()
            && self.drives_powered.is_true()
    }

    /// Why this STATUS does not allow motion, in words (empty when it does).
    pub fn not_ready_because(&self) -> String {
        let mut why = Vec::new();
        if !self.drives_powered.is_true() {
            why.push("drives not powered");
        }
        if !self.e_stopped.is_false() {
            why.push("e-stop pressed or unknown");
        }
        if !self.in_error.is_false() {
            why.push("controller in alarm");
        }
        if !self.motion_possible.is_true() {
            why.push("motion not possible (held, or the program not running)");
        }
        why.join(", ")
    }
}

impl fmt::Display for RobotStatus {
    /// The STATUS in one line.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "drives {}, e-stop {}, mode {}, error code {}, in alarm {}, in motion {}, motion possible {}",
            self.drives_powered.on_off(),
            if self.e_stopped.is_true() {
                "PRESSED"
            } else {
                self.e_stopped.on_off()
            },
            self.mode,
            self.error_code,
            self.in_error.yes_no(),
            self.in_motion.yes_no(),
            self.motion_possible.yes_no()
        )
    }
}

impl fmt::Display for Pose {
    /// Position in mm and W, P, R in degrees, to 3 decimals.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "x {:.3} y {:.3} z {:.3} mm, w {:.3} p {:.3} r {:.3} deg",
            self.x_mm, self.y_mm, self.z_mm, self.w_deg, self.p_deg, self.r_deg
        )
    }
}

/// Cartesian pose of the tool (UTOOL) in the user frame (UFRAME): mm and degrees (Fanuc W, P, R).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// X in mm.
    pub x_mm: f32,
    /// Y in mm.
    pub y_mm: f32,
    /// Z in mm (up; the depth floor is a minimum Z).
    pub z_mm: f32,
    /// W (about X) in degrees.
    pub w_deg: f32,
    /// P (about Y) in degrees.
    pub p_deg: f32,
    /// R (about Z) in degrees.
    pub r_deg: f32,
}

impl Pose {
    /// Pose from position and orientation.
    pub fn new(x_mm: f32, y_mm: f32, z_mm: f32, w_deg: f32, p_deg: f32, r_deg: f32) -> Self {
        Self {
            x_mm,
            y_mm,
            z_mm,
            w_deg,
            p_deg,
            r_deg,
        }
    }
    /// Euclidean distance of the positions in mm (f64).
    pub fn distance_mm(&self, other: &Self) -> f64 {
        let dx = f64::from(self.x_mm) - f64::from(other.x_mm);
        let dy = f64::from(self.y_mm) - f64::from(other.y_mm);
        let dz = f64::from(self.z_mm) - f64::from(other.z_mm);
        (dx * dx + dy * dy + dz * dz).sqrt()
    }
    /// True when all six values are finite.
    pub fn is_finite(&self) -> bool {
        [
            self.x_mm, self.y_mm, self.z_mm, self.w_deg, self.p_deg, self.r_deg,
        ]
        .iter()
        .all(|v| v.is_finite())
    }
}

/// Motion termination of a linear move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Termination {
    /// FINE (wire 0): stop in position.
    Fine,
    /// CNT n, n in 1..=100 (wire n): blend into the next move.
    Cnt(u8),
}

impl Termination {
    /// Wire value.
    pub fn code(self) -> i32 {
        match self {
            Self::Fine => 0,
            Self::Cnt(n) => i32::from(n),
        }
    }
    fn from_code(code: i32) -> Option<Self> {
        match code {
            0 => Some(Self::Fine),
            1..=100 => u8::try_from(code).ok().map(Self::Cnt),
            _ => None,
        }
    }
}

/// CART_MOVE (1400), PC → robot, request: a linear move `L PR[..] speed mm/s FINE|CNT`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CartMove {
    /// Move sequence, strictly +1 per move.
    pub seq: i32,
    /// Target pose in the fixed user/tool frame.
    pub target: Pose,
    /// Linear speed in mm/s.
    pub speed_mm_s: f32,
    /// FINE or CNT.
    pub termination: Termination,
    /// User frame number the PC believes in (the robot rejects a mismatch).
    pub uframe: i32,
    /// Tool frame number the PC believes in (the robot rejects a mismatch).
    pub utool: i32,
}

/// Why a move was refused (CART_MOVE_REPLY `reason`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum RejectReason {
    /// 0: accepted (reply_code SUCCESS).
    Accepted,
    /// 1: seq not previous + 1.
    SequenceGap,
    /// 2: target outside the Cartesian box.
    OutsideBox,
    /// 3: target below the depth floor.
    BelowFloor,
    /// 4: step from the previous target too long.
    StepTooLong,
    /// 5: speed not in (0, max].
    SpeedOutOfRange,
    /// 6: robot not ready (alarm, e-stop, held, drives off).
    NotReady,
    /// 7: server latched after a fault, send RESET.
    Latched,
    /// 8: motion queue full.
    QueueFull,
    /// 9: UFRAME/UTOOL mismatch.
    FrameMismatch,
    /// 10: NaN/infinite value.
    InvalidValue,
    /// 11: soft workspace limit (MOTN-017 raised).
    SoftLimit,
    /// Any other code.
    Other(i32),
}

impl fmt::Display for RejectReason {
    /// The reason in words, with its wire code: `target below the depth floor (reason 3)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let words = match self {
            Self::Accepted => "accepted",
            Self::SequenceGap => "sequence gap",
            Self::OutsideBox => "target outside the box",
            Self::BelowFloor => "target below the depth floor",
            Self::StepTooLong => "step too long",
            Self::SpeedOutOfRange => "speed out of range",
            Self::NotReady => "robot not ready",
            Self::Latched => "server latched (RESET needed)",
            Self::QueueFull => "motion queue full",
            Self::FrameMismatch => "UFRAME/UTOOL mismatch",
            Self::InvalidValue => "invalid (non-finite) value",
            Self::SoftLimit => "soft workspace limit (MOTN-017)",
            Self::Other(_) => "unknown reason",
        };
        write!(f, "{words} (reason {})", self.code())
    }
}

impl RejectReason {
    /// True for the reasons that are the robot's envelope (box, floor, step, speed, soft limit).
    pub fn is_envelope(self) -> bool {
        matches!(
            self,
            Self::OutsideBox
                | Self::BelowFloor
                | Self::StepTooLong
                | Self::SpeedOutOfRange
                | Self::SoftLimit
        )
    }

    /// Wire value.
    pub fn code(self) -> i32 {
        match self {
            Self::Accepted => 0,
            Self::SequenceGap => 1,
            Self::OutsideBox => 2,
            Self::BelowFloor => 3,
            Self::StepTooLong => 4,
            Self::SpeedOutOfRange => 5,
            Self::NotReady => 6,
            Self::Latched => 7,
            Self::QueueFull => 8,
            Self::FrameMismatch => 9,
            Self::InvalidValue => 10,
            Self::SoftLimit => 11,
            Self::Other(code) => code,
        }
    }
    /// From the wire value (unassigned codes become [`RejectReason::Other`]).
    pub fn from_code(code: i32) -> Self {
        match code {
            0 => Self::Accepted,
            1 => Self::SequenceGap,
            2 => Self::OutsideBox,
            3 => Self::BelowFloor,
            4 => Self::StepTooLong,
            5 => Self::SpeedOutOfRange,
            6 => Self::NotReady,
            7 => Self::Latched,
            8 => Self::QueueFull,
            9 => Self::FrameMismatch,
            10 => Self::InvalidValue,
            11 => Self::SoftLimit,
            other => Self::Other(other),
        }
    }
}

/// CART_MOVE_REPLY (1401), robot → PC, reply: accepted (SUCCESS) or rejected (FAILURE) with a reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct CartMoveReply {
    /// Echoed move sequence.
    pub seq: i32,
    /// [`RejectReason::Accepted`] or why not.
    pub reason: RejectReason,
    /// Alarm code raised by the refusal (e.g. 15017 = MOTN-017), 0 none.
    pub alarm_code: i32,
}

/// CART_STATE (1402), robot → PC, topic on the state port.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CartState {
    /// State sequence, +1 per publication.
    pub seq: i32,
    /// Current tool pose.
    pub pose: Pose,
    /// Robot moving.
    pub in_motion: bool,
    /// Sequence of the last completed move, −1 none.
    pub done_seq: i32,
}

/// HEARTBEAT (1403), topic, both directions on the motion port.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Heartbeat {
    /// Heartbeat sequence, +1 per heartbeat.
    pub seq: i32,
    /// Sender's clock in ms (wrapping), for diagnostics.
    pub time_ms: u32,
}

/// RESET (1404): request clears the robot-side latch and alarms; reply says whether it worked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Reset {
    /// Request sequence, echoed in the reply.
    pub seq: i32,
    /// In a FAILURE reply: the alarm that remains (e.g. 11001 while the E-stop is pressed); else 0.
    pub alarm_code: i32,
}

/// How a move ended (MOTION_DONE `result`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum MotionResult {
    /// 0: reached the target (FINE: in position; CNT: blended).
    Completed,
    /// 1: aborted (alarm, e-stop, STOP, heartbeat loss).
    Aborted,
}

impl MotionResult {
    /// Wire value.
    pub fn code(self) -> i32 {
        match self {
            Self::Completed => 0,
            Self::Aborted => 1,
        }
    }
    fn from_code(code: i32) -> Option<Self> {
        match code {
            0 => Some(Self::Completed),
            1 => Some(Self::Aborted),
            _ => None,
        }
    }
}

/// MOTION_DONE (1405), robot → PC, topic on the motion port when a move ends.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MotionDone {
    /// Sequence of the move that ended.
    pub seq: i32,
    /// Completed or aborted.
    pub result: MotionResult,
    /// Alarm that aborted it, 0 none.
    pub alarm_code: i32,
    /// Tool pose when it ended.
    pub pose: Pose,
}

/// A message body, one variant per msg_type.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Body {
    /// PING (1).
    Ping(Ping),
    /// JOINT_POSITION (10).
    JointPosition(JointPosition),
    /// JOINT_TRAJ_PT (11).
    JointTrajPt(JointTrajPt),
    /// STATUS (13).
    Status(RobotStatus),
    /// CART_MOVE (1400).
    CartMove(CartMove),
    /// CART_MOVE_REPLY (1401).
    CartMoveReply(CartMoveReply),
    /// CART_STATE (1402).
    CartState(CartState),
    /// HEARTBEAT (1403).
    Heartbeat(Heartbeat),
    /// RESET (1404).
    Reset(Reset),
    /// MOTION_DONE (1405).
    MotionDone(MotionDone),
}

impl Body {
    /// The msg_type of this body.
    pub fn msg_type(&self) -> i32 {
        match self {
            Self::Ping(_) => msg_type::PING,
            Self::JointPosition(_) => msg_type::JOINT_POSITION,
            Self::JointTrajPt(_) => msg_type::JOINT_TRAJ_PT,
            Self::Status(_) => msg_type::STATUS,
            Self::CartMove(_) => msg_type::CART_MOVE,
            Self::CartMoveReply(_) => msg_type::CART_MOVE_REPLY,
            Self::CartState(_) => msg_type::CART_STATE,
            Self::Heartbeat(_) => msg_type::HEARTBEAT,
            Self::Reset(_) => msg_type::RESET,
            Self::MotionDone(_) => msg_type::MOTION_DONE,
        }
    }
}

/// One simple_message frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Frame {
    /// comm_type.
    pub comm_type: CommType,
    /// reply_code (must be [`ReplyCode::Unused`] unless a reply; a reply must not use it).
    pub reply_code: ReplyCode,
    /// The body.
    pub body: Body,
}

impl fmt::Display for Frame {
    /// The frame in one line: `CART_MOVE request: seq 3 to x … at 5.000 mm/s, UFRAME 8 / UTOOL 8`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let kind = match self.comm_type {
            CommType::Topic => "topic",
            CommType::Request => "request",
            CommType::Reply => "reply",
        };
        write!(f, "{} {kind}", MsgTypeName(self.body.msg_type()))?;
        match &self.body {
            Body::CartMove(m) => write!(
                f,
                ": seq {} to {} at {:.3} mm/s, UFRAME {} / UTOOL {}",
                m.seq, m.target, m.speed_mm_s, m.uframe, m.utool
            ),
            Body::CartMoveReply(r) => {
                write!(f, ": seq {}: {} (alarm {})", r.seq, r.reason, r.alarm_code)
            }
            Body::CartState(s) => write!(
                f,
                ": seq {} at {}, in motion {}, done seq {}",
                s.seq,
                s.pose,
                if s.in_motion { "yes" } else { "no" },
                s.done_seq
            ),
            Body::Heartbeat(h) => write!(f, ": seq {} at {} ms", h.seq, h.time_ms),
            Body::Reset(r) => write!(f, ": seq {} (alarm {})", r.seq, r.alarm_code),
            Body::Status(s) => write!(f, ": {s}"),
            Body::JointTrajPt(j) => write!(f, ": seq {}", j.seq),
            Body::JointPosition(j) => write!(f, ": seq {}", j.seq),
            Body::MotionDone(d) => {
                write!(f, ": seq {} at {} (alarm {})", d.seq, d.pose, d.alarm_code)
            }
            Body::Ping(_) => Ok(()),
        }
    }
}

impl Frame {
    /// A topic frame.
    pub fn topic(body: Body) -> Self {
        Self {
            comm_type: CommType::Topic,
            reply_code: ReplyCode::Unused,
            body,
        }
    }
    /// A service-request frame.
    pub fn request(body: Body) -> Self {
        Self {
            comm_type: CommType::Request,
            reply_code: ReplyCode::Unused,
            body,
        }
    }
    /// A service-reply frame.
    pub fn reply(body: Body, success: bool) -> Self {
        let reply_code = if success {
            ReplyCode::Success
        } else {
            ReplyCode::Failure
        };
        Self {
            comm_type: CommType::Reply,
            reply_code,
            body,
        }
    }
    /// Encoded length prefix (bytes after the prefix).
    pub fn length(&self) -> i32 {
        HEADER_LEN_BYTES + body_len_bytes(&self.body)
    }
    /// Append the encoded frame to `out`.
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        let mut w = Writer(out);
        w.i32(self.length());
        w.i32(self.body.msg_type());
        w.i32(self.comm_type.code());
        w.i32(self.reply_code.code());
        encode_body(&self.body, &mut w);
    }
    /// The encoded frame.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(PREFIX_LEN_BYTES + 64);
        self.encode_into(&mut out);
        out
    }
}

fn body_len_bytes(body: &Body) -> i32 {
    match body {
        Body::Ping(Ping::Empty) => 0,
        Body::Ping(Ping::Dummy(_)) => 40,
        Body::JointPosition(_) => 44,
        Body::JointTrajPt(_) => 52,
        Body::Status(_) => 28,
        Body::CartMove(_) => 44,
        Body::CartMoveReply(_) => 12,
        Body::CartState(_) => 36,
        Body::Heartbeat(_) => 8,
        Body::Reset(_) => 8,
        Body::MotionDone(_) => 36,
    }
}

struct Writer<'a>(&'a mut Vec<u8>);

impl Writer<'_> {
    fn i32(&mut self, v: i32) {
        self.0.extend_from_slice(&v.to_be_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.0.extend_from_slice(&v.to_be_bytes());
    }
    fn pose(&mut self, p: &Pose) {
        for v in [p.x_mm, p.y_mm, p.z_mm, p.w_deg, p.p_deg, p.r_deg] {
            self.f32(v);
        }
    }
}

fn encode_body(body: &Body, w: &mut Writer<'_>) {
    match body {
        Body::Ping(Ping::Empty) => {}
        Body::Ping(Ping::Dummy(words)) => words.iter().for_each(|v| w.i32(*v)),
        Body::JointPosition(m) => {
            w.i32(m.seq);
            m.joints_rad.iter().for_each(|v| w.f32(*v));
        }
        Body::JointTrajPt(m) => {
            w.i32(m.seq);
            m.joints_rad.iter().for_each(|v| w.f32(*v));
            w.f32(m.velocity_fraction);
            w.f32(m.duration_s);
        }
        Body::Status(m) => {
            w.i32(m.drives_powered.code());
            w.i32(m.e_stopped.code());
            w.i32(m.error_code);
            w.i32(m.in_error.code());
            w.i32(m.in_motion.code());
            w.i32(m.mode.code());
            w.i32(m.motion_possible.code());
        }
        Body::CartMove(m) => {
            w.i32(m.seq);
            w.pose(&m.target);
            w.f32(m.speed_mm_s);
            w.i32(m.termination.code());
            w.i32(m.uframe);
            w.i32(m.utool);
        }
        Body::CartMoveReply(m) => {
            w.i32(m.seq);
            w.i32(m.reason.code());
            w.i32(m.alarm_code);
        }
        Body::CartState(m) => {
            w.i32(m.seq);
            w.pose(&m.pose);
            w.i32(i32::from(m.in_motion));
            w.i32(m.done_seq);
        }
        Body::Heartbeat(m) => {
            w.i32(m.seq);
            w.i32(i32::from_be_bytes(m.time_ms.to_be_bytes()));
        }
        Body::Reset(m) => {
            w.i32(m.seq);
            w.i32(m.alarm_code);
        }
        Body::MotionDone(m) => {
            w.i32(m.seq);
            w.i32(m.result.code());
            w.i32(m.alarm_code);
            w.pose(&m.pose);
        }
    }
}

/// Word reader over a validated body; a short body yields `WrongLength`, never a panic.
struct Reader<'a> {
    bytes: &'a [u8],
    msg_type: i32,
    length: i32,
}

impl Reader<'_> {
    fn word(&mut self) -> Result<[u8; 4], WireError> {
        let (head, rest) = self
            .bytes
            .split_first_chunk::<4>()
            .ok_or(WireError::WrongLength {
                msg_type: self.msg_type,
                length: self.length,
            })?;
        self.bytes = rest;
        Ok(*head)
    }
    fn i32(&mut self) -> Result<i32, WireError> {
        self.word().map(i32::from_be_bytes)
    }
    fn f32(&mut self) -> Result<f32, WireError> {
        self.word().map(f32::from_be_bytes)
    }
    fn f32x10(&mut self) -> Result<[f32; 10], WireError> {
        let mut out = [0.0; 10];
        for v in &mut out {
            *v = self.f32()?;
        }
        Ok(out)
    }
    fn pose(&mut self) -> Result<Pose, WireError> {
        Ok(Pose {
            x_mm: self.f32()?,
            y_mm: self.f32()?,
            z_mm: self.f32()?,
            w_deg: self.f32()?,
            p_deg: self.f32()?,
            r_deg: self.f32()?,
        })
    }
    fn field<T>(
        &mut self,
        field: &'static str,
        parse: fn(i32) -> Option<T>,
    ) -> Result<T, WireError> {
        let value = self.i32()?;
        parse(value).ok_or(WireError::InvalidField {
            msg_type: self.msg_type,
            field,
            value,
        })
    }
}

/// Check a length prefix; `Err` is always fatal.
fn check_length(length: i32) -> Result<usize, WireError> {
    if length < 0 {
        return Err(WireError::NegativeLength { length });
    }
    if length < HEADER_LEN_BYTES {
        return Err(WireError::LengthTooShort { length });
    }
    if length > MAX_LENGTH {
        return Err(WireError::LengthTooLarge {
            length,
            max: MAX_LENGTH,
        });
    }
    usize::try_from(length).map_err(|_| WireError::NegativeLength { length })
}

/// Decode the frame content after the prefix (`payload.len() == length`).
fn decode_payload(length: i32, payload: &[u8]) -> Result<Frame, WireError> {
    let mut r = Reader {
        bytes: payload,
        msg_type: 0,
        length,
    };
    let msg_type = r.i32()?;
    r.msg_type = msg_type;
    let comm_raw = r.i32()?;
    let reply_raw = r.i32()?;
    // The accepted lengths are those of the layout table, the one description of each message.
    let mut layouts = LAYOUTS.iter().filter(|m| m.msg_type == msg_type).peekable();
    if layouts.peek().is_none() {
        return Err(WireError::UnknownMsgType { msg_type, length });
    }
    if !layouts.any(|m| m.length == length) {
        return Err(WireError::WrongLength { msg_type, length });
    }
    let comm_type = CommType::from_code(comm_raw).ok_or(WireError::InvalidCommType {
        msg_type,
        comm_type: comm_raw,
    })?;
    let reply_code = ReplyCode::from_code(reply_raw)
        .filter(|code| (comm_type == CommType::Reply) == (*code != ReplyCode::Unused));
    let reply_code = reply_code.ok_or(WireError::InvalidReplyCode {
        msg_type,
        comm_type: comm_raw,
        reply_code: reply_raw,
    })?;
    let body = match msg_type {
        msg_type::PING if length == HEADER_LEN_BYTES => Body::Ping(Ping::Empty),
        msg_type::PING => {
            let mut words = [0; 10];
            for v in &mut words {
                *v = r.i32()?;
            }
            Body::Ping(Ping::Dummy(words))
        }
        msg_type::JOINT_POSITION => Body::JointPosition(JointPosition {
            seq: r.i32()?,
            joints_rad: r.f32x10()?,
        }),
        msg_type::JOINT_TRAJ_PT => Body::JointTrajPt(JointTrajPt {
            seq: r.i32()?,
            joints_rad: r.f32x10()?,
            velocity_fraction: r.f32()?,
            duration_s: r.f32()?,
        }),
        msg_type::STATUS => Body::Status(RobotStatus {
            drives_powered: r.field("drives_powered", TriState::from_code)?,
            e_stopped: r.field("e_stopped", TriState::from_code)?,
            error_code: r.i32()?,
            in_error: r.field("in_error", TriState::from_code)?,
            in_motion: r.field("in_motion", TriState::from_code)?,
            mode: r.field("mode", RobotMode::from_code)?,
            motion_possible: r.field("motion_possible", TriState::from_code)?,
        }),
        msg_type::CART_MOVE => Body::CartMove(CartMove {
            seq: r.i32()?,
            target: r.pose()?,
            speed_mm_s: r.f32()?,
            termination: r.field("termination", Termination::from_code)?,
            uframe: r.i32()?,
            utool: r.i32()?,
        }),
        msg_type::CART_MOVE_REPLY => Body::CartMoveReply(CartMoveReply {
            seq: r.i32()?,
            reason: RejectReason::from_code(r.i32()?),
            alarm_code: r.i32()?,
        }),
        msg_type::CART_STATE => Body::CartState(CartState {
            seq: r.i32()?,
            pose: r.pose()?,
            in_motion: r.field("in_motion", |v| match v {
                0 => Some(false),
                1 => Some(true),
                _ => None,
            })?,
            done_seq: r.i32()?,
        }),
        msg_type::HEARTBEAT => Body::Heartbeat(Heartbeat {
            seq: r.i32()?,
            time_ms: u32::from_be_bytes(r.word()?),
        }),
        msg_type::RESET => Body::Reset(Reset {
            seq: r.i32()?,
            alarm_code: r.i32()?,
        }),
        msg_type::MOTION_DONE => Body::MotionDone(MotionDone {
            seq: r.i32()?,
            result: r.field("result", MotionResult::from_code)?,
            alarm_code: r.i32()?,
            pose: r.pose()?,
        }),
        _ => return Err(WireError::UnknownMsgType { msg_type, length }),
    };
    Ok(Frame {
        comm_type,
        reply_code,
        body,
    })
}

/// Decode one frame from the start of `bytes`; returns the frame and the bytes it used.
///
/// # Errors
/// [`WireError::Truncated`] when `bytes` holds less than a whole frame, otherwise as [`Decoder::poll`].
pub fn decode_frame(bytes: &[u8]) -> Result<(Frame, usize), WireError> {
    let (prefix, rest) = bytes.split_first_chunk::<4>().ok_or(WireError::Truncated {
        needed: PREFIX_LEN_BYTES,
        available: bytes.len(),
    })?;
    let length = i32::from_be_bytes(*prefix);
    let len = check_length(length)?;
    let payload = rest.get(..len).ok_or(WireError::Truncated {
        needed: PREFIX_LEN_BYTES + len,
        available: bytes.len(),
    })?;
    decode_payload(length, payload).map(|frame| (frame, PREFIX_LEN_BYTES + len))
}

/// Streaming decoder: feed any fragments, poll frames.
#[derive(Debug, Default, Clone, serde::Serialize, serde::Deserialize)]
pub struct Decoder {
    buf: Vec<u8>,
    start: usize,
    fatal: Option<WireError>,
}

impl Decoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Append received bytes. Poll until `None` after each call to keep the buffer small.
    pub fn feed(&mut self, bytes: &[u8]) {
        if self.fatal.is_some() {
            return;
        }
        if self.start > 0 && self.start >= self.buf.len() / 2 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Next decoded frame, `None` when more bytes are needed.
    ///
    /// A recoverable error consumes its frame; a fatal error is returned on every call until
    /// [`Decoder::reset`].
    pub fn poll(&mut self) -> Option<Result<Frame, WireError>> {
        if let Some(err) = &self.fatal {
            return Some(Err(err.clone()));
        }
        let pending = self.buf.get(self.start..).unwrap_or_default();
        match decode_frame(pending) {
            Ok((frame, used)) => {
                self.start += used;
                Some(Ok(frame))
            }
            Err(WireError::Truncated { .. }) => None,
            Err(err) if err.is_fatal() => {
                self.fatal = Some(err.clone());
                self.buf.clear();
                self.start = 0;
                Some(Err(err))
            }
            Err(err) => {
                // Recoverable: the length was sane and the whole frame is buffered; skip it.
                let skip = pending
                    .first_chunk::<4>()
                    .and_then(|p| usize::try_from(i32::from_be_bytes(*p)).ok())
                    .map_or(pending.len(), |len| PREFIX_LEN_BYTES + len);
                self.start += skip.min(pending.len());
                Some(Err(err))
            }
        }
    }

    /// Bytes buffered but not yet decoded.
    pub fn buffered_len(&self) -> usize {
        self.buf.len().saturating_sub(self.start)
    }

    /// True after a fatal error.
    pub fn is_failed(&self) -> bool {
        self.fatal.is_some()
    }

    /// Forget all buffered bytes and any fatal error (after a reconnect).
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}
