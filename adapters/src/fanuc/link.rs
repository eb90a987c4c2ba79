//! The PC side of the Fanuc link (pure, sans-IO, time as input).
//!
//! Run loop (the transport in [`crate::fanuc::transport`] is one such loop):
//! 1. make the link with [`Link::new`] once both connections are up, and arm it with [`Link::arm`];
//! 2. feed received bytes with [`Link::handle_bytes`] (and [`Link::handle_connect`] /
//!    [`Link::handle_disconnect`] for connection changes);
//! 3. call [`Link::handle_timeout`] whenever `now` reaches [`Link::poll_timeout`] (extra calls are
//!    no-ops; the heartbeat keeps a timer armed at all times);
//! 4. after every mutation drain [`Link::poll_transmit`] (bytes for the motion port) and
//!    [`Link::poll_event`].
//!
//! Time is a [`Duration`] since an epoch chosen by the caller; it must not go backwards. The Net F/T
//! link ([`crate::netft::link`]) has the same shape.
//!
//! Safety behaviour (each layer independent of the controller):
//! - move sequence numbers strictly +1 (never reset, also across re-arms); each request is matched to
//!   its reply by type and sequence within `reply_timeout`;
//! - heartbeats both ways: a motion port silent for `peer_timeout` (default 500 ms) or a STATUS older
//!   than `peer_timeout` is a fault;
//! - [`Link::send_move`] refuses unless armed, the latest STATUS is fresh (`status_fresh`) and allows
//!   motion, and the target passes the [`Envelope`];
//! - any fault latches a stop (queued moves are abandoned, STOP_TRAJECTORY is sent) until
//!   [`Link::arm`] succeeds (a RESET request the robot accepts). The link starts disarmed.

use std::collections::VecDeque;
use std::time::Duration;

use thiserror::Error;

use crate::fanuc::envelope::{Envelope, EnvelopeError};
use crate::fanuc::wire::{
    Body, CartMove, CartState, CommType, Decoder, Frame, Heartbeat, JointTrajPt, MotionResult,
    MsgTypeName, Ping, Pose, RejectReason, ReplyCode, Reset, RobotStatus, SEQ_STOP_TRAJECTORY,
    Termination, WireError, msg_type,
};

/// Default TCP port of the motion server (`S4:` on the robot).
pub const DEFAULT_MOTION_PORT: u16 = 11000;
/// Default TCP port of the state server (`S3:` on the robot).
pub const DEFAULT_STATE_PORT: u16 = 11002;

/// Maximum queued transmit frames and events (bounded queues).
const QUEUE_MAX: usize = 256;

/// Which robot channel bytes came from. Serial carries both on one line: feed it all as `Motion`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Port {
    /// Motion server (requests, replies, heartbeats, MOTION_DONE).
    Motion,
    /// State server (STATUS, CART_STATE).
    State,
}

impl std::fmt::Display for Port {
    /// `motion` or `state`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Motion => "motion",
            Self::State => "state",
        })
    }
}

/// The age of the newest STATUS in words (`None`: none since arming).
struct StatusAge(Option<u64>);

impl std::fmt::Display for StatusAge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            Some(age_ms) => write!(f, "the newest STATUS is {age_ms} ms old"),
            None => f.write_str("no STATUS since arming"),
        }
    }
}

/// Link configuration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LinkConfig {
    /// PC heartbeat period in ms.
    pub heartbeat_period_ms: u64,
    /// Silence on the motion port, or STATUS age, after which the peer is dead, in ms.
    pub peer_timeout_ms: u64,
    /// Maximum STATUS age for a move to be sent, in ms.
    pub status_fresh_ms: u64,
    /// STATUS received within this time after arming does not latch (it may predate the RESET), in ms.
    pub status_grace_ms: u64,
    /// Reply timeout for requests, in ms.
    pub reply_timeout_ms: u64,
    /// Extra time beyond twice the nominal duration before an accepted move counts as lost, in ms.
    pub motion_timeout_margin_ms: u64,
    /// Moves sent but not yet done (awaiting reply or executing).
    pub moves_in_flight_max: usize,
    /// The envelope every outgoing move must pass.
    pub envelope: Envelope,
    /// UFRAME number sent with each move (the robot rejects a mismatch).
    pub uframe: i32,
    /// UTOOL number sent with each move.
    pub utool: i32,
}

impl LinkConfig {
    /// A link that checks every move against `envelope` (the cell's own; there is no default),
    /// with the standard timings and frames: a 100 ms PC heartbeat, the peer dead after 500 ms of
    /// silence, a move sent only on a STATUS younger than 100 ms (60 ms of grace after arming),
    /// replies within 300 ms, a move lost 1 s after twice its nominal duration, at most 2 moves in
    /// flight, UFRAME 8 and UTOOL 8 (as `docs/real-cell.md` teaches them).
    #[must_use]
    pub const fn new(envelope: Envelope) -> Self {
        Self {
            heartbeat_period_ms: 100,
            peer_timeout_ms: 500,
            status_fresh_ms: 100,
            status_grace_ms: 60,
            reply_timeout_ms: 300,
            motion_timeout_margin_ms: 1000,
            moves_in_flight_max: 2,
            envelope,
            uframe: 8,
            utool: 8,
        }
    }
}

/// A fault: latches a stop until re-armed.
#[derive(Debug, Clone, PartialEq, Error, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub enum Fault {
    /// No frame on the motion port, or no STATUS, for longer than the peer timeout.
    #[error("the robot's {port} port was silent for {silent_ms} ms")]
    PeerSilent {
        /// Which channel went silent.
        port: Port,
        /// Silence so far.
        silent_ms: u64,
    },
    /// The transport reported a closed connection.
    #[error("the robot's {port} connection closed")]
    Disconnected {
        /// Which channel.
        port: Port,
    },
    /// Bytes that do not decode (framing lost or a bad frame).
    #[error("bytes on the {port} port do not decode: {error}")]
    Framing {
        /// Which channel.
        port: Port,
        /// The decode error.
        error: WireError,
    },
    /// A request got no reply in time.
    #[error("no reply to {} seq {seq} within {waited_ms} ms", MsgTypeName(*.msg_type))]
    ReplyTimeout {
        /// Request msg_type.
        msg_type: i32,
        /// Request seq.
        seq: i32,
        /// Time waited.
        waited_ms: u64,
    },
    /// The robot rejected a move.
    #[error("the robot rejected move {seq}: {reason} (alarm {alarm_code})")]
    MoveRejected {
        /// Move seq.
        seq: i32,
        /// Reason code.
        reason: RejectReason,
        /// Alarm raised.
        alarm_code: i32,
    },
    /// A FAILURE reply after a SUCCESS for the same move (the reply-before-execution quirk).
    #[error("the robot rejected move {seq} after accepting it: {reason} (alarm {alarm_code})")]
    LateRejection {
        /// Move seq.
        seq: i32,
        /// Reason code.
        reason: RejectReason,
        /// Alarm raised.
        alarm_code: i32,
    },
    /// The robot aborted a move (MOTION_DONE result 1).
    #[error("the robot aborted move {seq} (alarm {alarm_code})")]
    MotionAborted {
        /// Move seq.
        seq: i32,
        /// Alarm that aborted it.
        alarm_code: i32,
    },
    /// An accepted move did not complete in time.
    #[error("move {seq} not done after {waited_ms} ms")]
    MotionTimeout {
        /// Move seq.
        seq: i32,
        /// Time waited since acceptance.
        waited_ms: u64,
    },
    /// STATUS says e-stopped.
    #[error("robot e-stopped (error {error_code})")]
    EStop {
        /// STATUS error_code.
        error_code: i32,
    },
    /// STATUS says in error.
    #[error("robot alarm {error_code}")]
    RobotAlarm {
        /// STATUS error_code.
        error_code: i32,
    },
    /// STATUS says motion not possible or drives off, without an alarm.
    #[error("robot not ready: {}", .status.not_ready_because())]
    RobotNotReady {
        /// The STATUS.
        status: RobotStatus,
    },
    /// Robot heartbeat sequence not +1.
    #[error("robot heartbeat seq {got}, expected {expected}")]
    HeartbeatGap {
        /// Expected seq.
        expected: i32,
        /// Received seq.
        got: i32,
    },
    /// A reply or notification that matches nothing sent.
    #[error("unexpected {} seq {seq} from the robot", MsgTypeName(*.msg_type))]
    Unexpected {
        /// msg_type.
        msg_type: i32,
        /// seq.
        seq: i32,
    },
    /// An outgoing move failed the envelope (a controller bug: refused and latched).
    #[error("adapter envelope: {0}")]
    Envelope(EnvelopeError),
    /// [`Link::stop`] was called.
    #[error("stop requested")]
    StopRequested,
}

/// Why [`Link::send_move`] refused a move.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum MoveError {
    /// Latched after a fault: re-arm first.
    #[error("the link is latched: {0}")]
    Latched(Fault),
    /// Never armed, or re-arm in progress.
    #[error("the link is not armed")]
    NotArmed,
    /// No STATUS since arming, or the latest is older than `status_fresh_ms`.
    #[error("{}", StatusAge(*.age_ms))]
    StatusStale {
        /// Age of the latest STATUS (None: none since arming).
        age_ms: Option<u64>,
    },
    /// The latest STATUS does not allow motion.
    #[error("robot not ready: {}", .status.not_ready_because())]
    RobotNotReady {
        /// The STATUS.
        status: RobotStatus,
    },
    /// `moves_in_flight_max` moves are in flight.
    #[error("{in_flight} moves in flight")]
    Busy {
        /// Moves in flight.
        in_flight: usize,
    },
    /// No commanded target and no CART_STATE to measure the step from.
    #[error("no robot pose to measure the step from")]
    NoPose,
    /// The envelope refused the target (also latches [`Fault::Envelope`]).
    #[error("adapter envelope: {0}")]
    Envelope(EnvelopeError),
}

/// Why [`Link::arm`] did not start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum ArmError {
    /// A RESET is already awaiting its reply.
    #[error("re-arm already in progress")]
    InProgress,
}

/// Something the caller should know.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub enum Event {
    /// The robot accepted RESET: moves may go out once a fresh STATUS allows it.
    Armed,
    /// A fault latched a stop. Only the first fault of a latch period is reported.
    Latched(Fault),
    /// The robot refused RESET (e.g. E-stop still pressed); still latched.
    ArmRefused {
        /// The remaining alarm.
        alarm_code: i32,
    },
    /// A move was accepted (queued on the robot).
    MoveAccepted {
        /// Move seq.
        seq: i32,
    },
    /// A move completed.
    MoveDone {
        /// Move seq.
        seq: i32,
        /// Pose reported with MOTION_DONE (None when learnt from CART_STATE `done_seq`).
        pose: Option<Pose>,
    },
    /// A PING reply.
    Pong,
    /// Events were dropped because the queue was full.
    EventsDropped {
        /// Count dropped.
        count: u64,
    },
}

impl std::fmt::Display for Event {
    /// The event in words (`move 3 done at x 400.000 … deg`).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Armed => f.write_str("armed"),
            Self::Latched(fault) => write!(f, "latched: {fault}"),
            Self::ArmRefused { alarm_code } => {
                write!(f, "the robot refused to arm (alarm {alarm_code})")
            }
            Self::MoveAccepted { seq } => write!(f, "move {seq} accepted"),
            Self::MoveDone { seq, pose: Some(p) } => write!(f, "move {seq} done at {p}"),
            Self::MoveDone { seq, pose: None } => write!(f, "move {seq} done"),
            Self::Pong => f.write_str("PING answered"),
            Self::EventsDropped { count } => write!(f, "{count} link events dropped"),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
enum Request {
    Move {
        seq: i32,
        target: Pose,
        speed_mm_s: f32,
    },
    Reset {
        seq: i32,
    },
    Stop,
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct Pending {
    request: Request,
    sent_at: Duration,
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct Executing {
    seq: i32,
    accepted_at: Duration,
    deadline: Duration,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
enum ArmState {
    Disarmed,
    Arming { seq: i32 },
    Armed { at: Duration },
    Latched(Fault),
}

/// The pure PC-side link state machine.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Link {
    config: LinkConfig,
    arm: ArmState,
    decoders: [Decoder; 2],
    transmit: VecDeque<Vec<u8>>,
    events: VecDeque<Event>,
    events_dropped: u64,
    pending: VecDeque<Pending>,
    executing: VecDeque<Executing>,
    next_move_seq: i32,
    next_reset_seq: i32,
    next_heartbeat_seq: i32,
    next_heartbeat_at: Duration,
    expected_peer_heartbeat: Option<i32>,
    last_motion_rx: Duration,
    motion_silent_reported: bool,
    status: Option<(Duration, RobotStatus)>,
    status_window_start: Duration,
    state_silent_reported: bool,
    cart_state: Option<(Duration, CartState)>,
    last_target: Option<Pose>,
    last_done_seq: i32,
    abandoned_below: i32,
    /// [`Link::poll_timeout`], recomputed after every call that can move a timer (the world and the
    /// runner ask for it at every step; it changes at a few events per second).
    deadline: Duration,
    /// `peer_timeout_ms` + 1 ms and `reply_timeout_ms` + 1 ms as durations.
    peer_timeout_after: Duration,
    reply_timeout_after: Duration,
}

fn ms(d: Duration) -> u64 {
    u64::try_from(d.as_millis()).unwrap_or(u64::MAX)
}

impl Link {
    /// A disarmed link whose connections were established at `now`.
    pub fn new(config: LinkConfig, now: Duration) -> Self {
        let one_ms = Duration::from_millis(1);
        let mut link = Self {
            peer_timeout_after: Duration::from_millis(config.peer_timeout_ms) + one_ms,
            reply_timeout_after: Duration::from_millis(config.reply_timeout_ms) + one_ms,
            deadline: now,
            config,
            arm: ArmState::Disarmed,
            decoders: [Decoder::new(), Decoder::new()],
            transmit: VecDeque::new(),
            events: VecDeque::new(),
            events_dropped: 0,
            pending: VecDeque::new(),
            executing: VecDeque::new(),
            next_move_seq: 1,
            next_reset_seq: 1,
            next_heartbeat_seq: 0,
            next_heartbeat_at: now,
            expected_peer_heartbeat: None,
            last_motion_rx: now,
            motion_silent_reported: false,
            status: None,
            status_window_start: now,
            state_silent_reported: false,
            cart_state: None,
            last_target: None,
            last_done_seq: -1,
            abandoned_below: 1,
        };
        link.refresh_deadline();
        link
    }

    /// The configuration.
    pub fn config(&self) -> &LinkConfig {
        &self.config
    }

    /// True when armed (moves may go out subject to STATUS and the envelope).
    pub fn is_armed(&self) -> bool {
        matches!(self.arm, ArmState::Armed { .. })
    }

    /// The fault holding the latch, if latched.
    pub fn latched(&self) -> Option<&Fault> {
        match &self.arm {
            ArmState::Latched(fault) => Some(fault),
            _ => None,
        }
    }

    /// Latest STATUS and when it arrived.
    pub fn latest_status(&self) -> Option<(Duration, RobotStatus)> {
        self.status
    }

    /// Latest CART_STATE and when it arrived.
    pub fn latest_state(&self) -> Option<(Duration, CartState)> {
        self.cart_state
    }

    /// Seq the next move will carry.
    pub fn next_move_seq(&self) -> i32 {
        self.next_move_seq
    }

    /// Moves sent and not yet done.
    pub fn moves_in_flight(&self) -> usize {
        self.executing.len()
            + self
                .pending
                .iter()
                .filter(|p| matches!(p.request, Request::Move { .. }))
                .count()
    }

    fn push_event(&mut self, event: Event) {
        if self.events.len() >= QUEUE_MAX {
            self.events.pop_front();
            self.events_dropped += 1;
        }
        self.events.push_back(event);
    }

    fn queue_frame(&mut self, frame: &Frame) {
        // Bounded: a peer that never drains is dead long before 256 frames at 10 Hz heartbeats.
        if self.transmit.len() >= QUEUE_MAX {
            self.transmit.pop_front();
        }
        self.transmit.push_back(frame.to_bytes());
    }

    fn latch(&mut self, now: Duration, fault: Fault) {
        if matches!(self.arm, ArmState::Latched(_)) {
            return;
        }
        tracing::warn!(%fault, "fanuc link latched");
        self.arm = ArmState::Latched(fault.clone());
        self.pending.retain(|p| matches!(p.request, Request::Stop));
        self.executing.clear();
        self.last_target = None;
        self.abandoned_below = self.next_move_seq;
        if !self.pending.iter().any(|p| p.request == Request::Stop) {
            self.queue_frame(&Frame::request(Body::JointTrajPt(JointTrajPt::stop())));
            self.pending.push_back(Pending {
                request: Request::Stop,
                sent_at: now,
            });
        }
        self.push_event(Event::Latched(fault));
    }

    /// Feed bytes received on `port`.
    pub fn handle_bytes(&mut self, now: Duration, port: Port, bytes: &[u8]) {
        self.handle_bytes_inner(now, port, bytes);
        self.refresh_deadline();
    }

    fn handle_bytes_inner(&mut self, now: Duration, port: Port, bytes: &[u8]) {
        let index = usize::from(port == Port::State);
        if let Some(decoder) = self.decoders.get_mut(index) {
            decoder.feed(bytes);
        }
        // Bounded: each iteration consumes a frame or stops; a fatal error stops after latching.
        for _ in 0..=bytes.len() / 4 + 1 {
            let Some(next) = self.decoders.get_mut(index).and_then(Decoder::poll) else {
                break;
            };
            match next {
                Ok(frame) => self.handle_frame(now, port, frame),
                Err(error) => {
                    let fatal = error.is_fatal();
                    self.latch(now, Fault::Framing { port, error });
                    if fatal {
                        break;
                    }
                }
            }
        }
    }

    /// A (re)connection on `port` at `now`: fresh decoder and liveness timers.
    pub fn handle_connect(&mut self, now: Duration, port: Port) {
        self.handle_connect_inner(now, port);
        self.refresh_deadline();
    }

    fn handle_connect_inner(&mut self, now: Duration, port: Port) {
        let index = usize::from(port == Port::State);
        if let Some(decoder) = self.decoders.get_mut(index) {
            decoder.reset();
        }
        match port {
            Port::Motion => {
                self.last_motion_rx = now;
                self.motion_silent_reported = false;
                self.expected_peer_heartbeat = None;
                self.next_heartbeat_at = now;
            }
            Port::State => {
                self.status = None;
                self.status_window_start = now;
                self.state_silent_reported = false;
            }
        }
    }

    /// The transport lost the connection on `port`: latches [`Fault::Disconnected`].
    pub fn handle_disconnect(&mut self, now: Duration, port: Port) {
        self.latch(now, Fault::Disconnected { port });
        if port == Port::Motion {
            // Nothing sent on the old connection can be answered any more.
            self.pending.clear();
        }
        self.refresh_deadline();
    }

    fn handle_frame(&mut self, now: Duration, port: Port, frame: Frame) {
        if port == Port::Motion || !matches!(frame.body, Body::Status(_) | Body::CartState(_)) {
            self.last_motion_rx = now;
            self.motion_silent_reported = false;
        }
        match (frame.comm_type, frame.body) {
            (CommType::Topic, Body::Heartbeat(hb)) => self.on_heartbeat(now, hb),
            (CommType::Topic, Body::Status(status)) => self.on_status(now, status),
            (CommType::Topic, Body::CartState(state)) => self.on_cart_state(now, state),
            (CommType::Topic, Body::MotionDone(done)) => {
                let pose = Some(done.pose);
                match done.result {
                    MotionResult::Completed => {
                        self.complete(now, done.seq, pose, msg_type::MOTION_DONE)
                    }
                    MotionResult::Aborted => {
                        if self.executing.iter().any(|e| e.seq == done.seq) {
                            self.latch(
                                now,
                                Fault::MotionAborted {
                                    seq: done.seq,
                                    alarm_code: done.alarm_code,
                                },
                            );
                        }
                    }
                }
            }
            (CommType::Reply, Body::CartMoveReply(reply)) => {
                let success = frame.reply_code == ReplyCode::Success
                    && reply.reason == RejectReason::Accepted;
                self.on_move_reply(now, reply.seq, success, reply.reason, reply.alarm_code);
            }
            (CommType::Reply, Body::Reset(reset)) => {
                self.on_reset_reply(now, reset, frame.reply_code)
            }
            (CommType::Reply, Body::JointPosition(jp)) if jp.seq == SEQ_STOP_TRAJECTORY => {
                self.pending.retain(|p| p.request != Request::Stop);
            }
            (CommType::Reply, Body::JointTrajPt(jp)) if jp.seq == SEQ_STOP_TRAJECTORY => {
                self.pending.retain(|p| p.request != Request::Stop);
            }
            (CommType::Reply, Body::Ping(_)) => self.push_event(Event::Pong),
            (CommType::Request, Body::Ping(ping)) => {
                self.queue_frame(&Frame::reply(Body::Ping(ping), true));
            }
            // JOINT_POSITION state and other topics carry nothing the link needs.
            (CommType::Topic, _) => {}
            (_, body) => {
                let seq = match body {
                    Body::JointPosition(m) => m.seq,
                    Body::JointTrajPt(m) => m.seq,
                    _ => 0,
                };
                self.latch(
                    now,
                    Fault::Unexpected {
                        msg_type: body.msg_type(),
                        seq,
                    },
                );
            }
        }
    }

    fn on_heartbeat(&mut self, now: Duration, hb: Heartbeat) {
        if let Some(expected) = self.expected_peer_heartbeat
            && hb.seq != expected
        {
            self.latch(
                now,
                Fault::HeartbeatGap {
                    expected,
                    got: hb.seq,
                },
            );
        }
        self.expected_peer_heartbeat = Some(hb.seq.wrapping_add(1));
    }

    fn on_status(&mut self, now: Duration, status: RobotStatus) {
        self.status = Some((now, status));
        self.state_silent_reported = false;
        if let ArmState::Armed { at } = self.arm {
            let grace = Duration::from_millis(self.config.status_grace_ms);
            if now >= at + grace && !status.allows_motion() {
                let fault = if status.e_stopped.is_true() {
                    Fault::EStop {
                        error_code: status.error_code,
                    }
                } else if status.in_error.is_true() {
                    Fault::RobotAlarm {
                        error_code: status.error_code,
                    }
                } else {
                    Fault::RobotNotReady { status }
                };
                self.latch(now, fault);
            }
        }
    }

    fn on_cart_state(&mut self, now: Duration, state: CartState) {
        self.cart_state = Some((now, state));
        // A server that kept running across connections reports the done_seq of the previous
        // connection's moves: before this link's first move, number its moves after it, or the
        // backup completion path below would take our move 1 as done at once.
        if self.next_move_seq == 1
            && self.executing.is_empty()
            && state.done_seq >= 1
            && state.done_seq < i32::MAX / 2
        {
            self.next_move_seq = state.done_seq + 1;
            self.abandoned_below = self.next_move_seq;
            self.last_done_seq = state.done_seq;
        }
        // Backup completion path: done_seq covers every move up to it.
        let done: Vec<i32> = self
            .executing
            .iter()
            .filter(|e| e.seq <= state.done_seq)
            .map(|e| e.seq)
            .collect();
        for seq in done {
            self.complete(now, seq, None, msg_type::CART_STATE);
        }
    }

    fn complete(&mut self, now: Duration, seq: i32, pose: Option<Pose>, source: i32) {
        if let Some(index) = self.executing.iter().position(|e| e.seq == seq) {
            // Earlier moves still executing completed too (FINE moves run in order).
            let finished: Vec<i32> = self.executing.drain(..=index).map(|e| e.seq).collect();
            for s in finished {
                self.last_done_seq = self.last_done_seq.max(s);
                let pose = if s == seq { pose } else { None };
                self.push_event(Event::MoveDone { seq: s, pose });
            }
        } else if seq >= self.next_move_seq && source == msg_type::MOTION_DONE {
            self.latch(
                now,
                Fault::Unexpected {
                    msg_type: source,
                    seq,
                },
            );
        }
    }

    fn on_move_reply(
        &mut self,
        now: Duration,
        seq: i32,
        success: bool,
        reason: RejectReason,
        alarm_code: i32,
    ) {
        let index = self
            .pending
            .iter()
            .position(|p| matches!(p.request, Request::Move { seq: s, .. } if s == seq));
        match index {
            Some(index) => {
                let Some(pending) = self.pending.remove(index) else {
                    return;
                };
                if !success {
                    self.latch(
                        now,
                        Fault::MoveRejected {
                            seq,
                            reason,
                            alarm_code,
                        },
                    );
                    return;
                }
                let nominal = match pending.request {
                    Request::Move {
                        target, speed_mm_s, ..
                    } => {
                        let from = self.cart_state.map(|(_, s)| s.pose).unwrap_or(target);
                        let secs = from.distance_mm(&target) / f64::from(speed_mm_s).max(1e-3);
                        Duration::from_secs_f64((2.0 * secs).min(3600.0))
                    }
                    _ => Duration::ZERO,
                };
                let deadline =
                    now + nominal + Duration::from_millis(self.config.motion_timeout_margin_ms);
                if seq > self.last_done_seq {
                    self.executing.push_back(Executing {
                        seq,
                        accepted_at: now,
                        deadline,
                    });
                }
                self.push_event(Event::MoveAccepted { seq });
            }
            None if !success
                && (self.executing.iter().any(|e| e.seq == seq) || seq <= self.last_done_seq) =>
            {
                self.latch(
                    now,
                    Fault::LateRejection {
                        seq,
                        reason,
                        alarm_code,
                    },
                );
            }
            // A reply to a move abandoned by a latch or a re-arm.
            None if seq < self.abandoned_below => {}
            None => self.latch(
                now,
                Fault::Unexpected {
                    msg_type: msg_type::CART_MOVE_REPLY,
                    seq,
                },
            ),
        }
    }

    fn on_reset_reply(&mut self, now: Duration, reset: Reset, code: ReplyCode) {
        let Some(index) = self
            .pending
            .iter()
            .position(|p| p.request == Request::Reset { seq: reset.seq })
        else {
            self.latch(
                now,
                Fault::Unexpected {
                    msg_type: msg_type::RESET,
                    seq: reset.seq,
                },
            );
            return;
        };
        self.pending.remove(index);
        if code == ReplyCode::Success {
            self.arm = ArmState::Armed { at: now };
            self.push_event(Event::Armed);
        } else {
            self.arm = ArmState::Disarmed;
            self.push_event(Event::ArmRefused {
                alarm_code: reset.alarm_code,
            });
        }
    }

    /// Start (re-)arming: sends RESET; [`Event::Armed`] follows when the robot accepts it. A no-op
    /// when already armed.
    ///
    /// # Errors
    /// [`ArmError::InProgress`] while a RESET awaits its reply.
    pub fn arm(&mut self, now: Duration) -> Result<(), ArmError> {
        let result = self.arm_inner(now);
        self.refresh_deadline();
        result
    }

    fn arm_inner(&mut self, now: Duration) -> Result<(), ArmError> {
        match self.arm {
            ArmState::Armed { .. } => return Ok(()),
            ArmState::Arming { .. } => return Err(ArmError::InProgress),
            ArmState::Disarmed | ArmState::Latched(_) => {}
        }
        let seq = self.next_reset_seq;
        self.next_reset_seq = self.next_reset_seq.wrapping_add(1);
        self.pending
            .retain(|p| !matches!(p.request, Request::Move { .. }));
        self.executing.clear();
        self.last_target = None;
        self.abandoned_below = self.next_move_seq;
        self.arm = ArmState::Arming { seq };
        self.queue_frame(&Frame::request(Body::Reset(Reset { seq, alarm_code: 0 })));
        self.pending.push_back(Pending {
            request: Request::Reset { seq },
            sent_at: now,
        });
        Ok(())
    }

    /// Latch a stop now ([`Fault::StopRequested`]).
    pub fn stop(&mut self, now: Duration) {
        self.latch(now, Fault::StopRequested);
        self.refresh_deadline();
    }

    /// Send a linear move to `target` (in the configured UFRAME/UTOOL) if every gate passes.
    /// Returns the move seq; [`Event::MoveAccepted`] and [`Event::MoveDone`] follow.
    ///
    /// # Errors
    /// See [`MoveError`]; an envelope violation also latches.
    pub fn send_move(
        &mut self,
        now: Duration,
        target: Pose,
        speed_mm_s: f32,
        termination: Termination,
    ) -> Result<i32, MoveError> {
        let result = self.send_move_inner(now, target, speed_mm_s, termination);
        self.refresh_deadline();
        result
    }

    fn send_move_inner(
        &mut self,
        now: Duration,
        target: Pose,
        speed_mm_s: f32,
        termination: Termination,
    ) -> Result<i32, MoveError> {
        match &self.arm {
            ArmState::Latched(fault) => return Err(MoveError::Latched(fault.clone())),
            ArmState::Disarmed | ArmState::Arming { .. } => return Err(MoveError::NotArmed),
            ArmState::Armed { .. } => {}
        }
        let armed_at = match self.arm {
            ArmState::Armed { at } => at,
            _ => now,
        };
        let Some((status_at, status)) = self.status else {
            return Err(MoveError::StatusStale { age_ms: None });
        };
        let age = now.saturating_sub(status_at);
        if status_at < armed_at || age > Duration::from_millis(self.config.status_fresh_ms) {
            return Err(MoveError::StatusStale {
                age_ms: Some(ms(age)),
            });
        }
        if !status.allows_motion() {
            return Err(MoveError::RobotNotReady { status });
        }
        let in_flight = self.moves_in_flight();
        if in_flight >= self.config.moves_in_flight_max {
            return Err(MoveError::Busy { in_flight });
        }
        let reference = self
            .last_target
            .or(self.cart_state.map(|(_, s)| s.pose))
            .ok_or(MoveError::NoPose)?;
        if let Err(err) = self.config.envelope.check(&reference, &target, speed_mm_s) {
            self.latch(now, Fault::Envelope(err));
            return Err(MoveError::Envelope(err));
        }
        let seq = self.next_move_seq;
        self.next_move_seq = self.next_move_seq.wrapping_add(1);
        let cmd = CartMove {
            seq,
            target,
            speed_mm_s,
            termination,
            uframe: self.config.uframe,
            utool: self.config.utool,
        };
        self.queue_frame(&Frame::request(Body::CartMove(cmd)));
        self.pending.push_back(Pending {
            request: Request::Move {
                seq,
                target,
                speed_mm_s,
            },
            sent_at: now,
        });
        self.last_target = Some(target);
        Ok(seq)
    }

    /// Send a PING request (empty body); [`Event::Pong`] follows. Not matched or timed.
    pub fn ping(&mut self) {
        self.queue_frame(&Frame::request(Body::Ping(Ping::Empty)));
    }

    /// Process timers due at `now`. Extra calls are no-ops.
    pub fn handle_timeout(&mut self, now: Duration) {
        self.handle_timeout_inner(now);
        self.refresh_deadline();
    }

    fn handle_timeout_inner(&mut self, now: Duration) {
        if now >= self.next_heartbeat_at {
            let hb = Heartbeat {
                seq: self.next_heartbeat_seq,
                time_ms: u32::try_from(ms(now) % (u64::from(u32::MAX) + 1)).unwrap_or(0),
            };
            self.next_heartbeat_seq = self.next_heartbeat_seq.wrapping_add(1);
            self.queue_frame(&Frame::topic(Body::Heartbeat(hb)));
            let period = Duration::from_millis(self.config.heartbeat_period_ms.max(1));
            self.next_heartbeat_at = (self.next_heartbeat_at + period).max(now);
        }
        let timeout = Duration::from_millis(self.config.peer_timeout_ms);
        let silent = now.saturating_sub(self.last_motion_rx);
        if !self.motion_silent_reported && silent > timeout {
            self.motion_silent_reported = true;
            self.latch(
                now,
                Fault::PeerSilent {
                    port: Port::Motion,
                    silent_ms: ms(silent),
                },
            );
        }
        let status_at = self.status.map_or(self.status_window_start, |(at, _)| at);
        let silent = now.saturating_sub(status_at);
        if !self.state_silent_reported && silent > timeout {
            self.state_silent_reported = true;
            self.latch(
                now,
                Fault::PeerSilent {
                    port: Port::State,
                    silent_ms: ms(silent),
                },
            );
        }
        let reply_timeout = Duration::from_millis(self.config.reply_timeout_ms);
        if let Some(p) = self
            .pending
            .iter()
            .find(|p| now.saturating_sub(p.sent_at) > reply_timeout)
            .copied()
        {
            self.pending.retain(|q| *q != p);
            let (msg_type, seq) = match p.request {
                Request::Move { seq, .. } => (msg_type::CART_MOVE, seq),
                Request::Reset { seq } => {
                    if matches!(self.arm, ArmState::Arming { .. }) {
                        self.arm = ArmState::Disarmed;
                    }
                    (msg_type::RESET, seq)
                }
                Request::Stop => (msg_type::JOINT_TRAJ_PT, SEQ_STOP_TRAJECTORY),
            };
            self.latch(
                now,
                Fault::ReplyTimeout {
                    msg_type,
                    seq,
                    waited_ms: ms(now.saturating_sub(p.sent_at)),
                },
            );
        }
        if let Some(e) = self.executing.iter().find(|e| now > e.deadline).copied() {
            self.latch(
                now,
                Fault::MotionTimeout {
                    seq: e.seq,
                    waited_ms: ms(now.saturating_sub(e.accepted_at)),
                },
            );
        }
    }

    /// The next instant [`Link::handle_timeout`] must be called at. Always `Some`: the PC
    /// heartbeat is always scheduled (the `Option` is the shape every sans-IO core here shares).
    #[inline]
    pub fn poll_timeout(&self) -> Option<Duration> {
        debug_assert_eq!(
            self.deadline,
            self.compute_deadline(),
            "stale cached deadline"
        );
        Some(self.deadline)
    }

    fn refresh_deadline(&mut self) {
        self.deadline = self.compute_deadline();
    }

    fn compute_deadline(&self) -> Duration {
        let mut next = self.next_heartbeat_at;
        if !self.motion_silent_reported {
            next = next.min(self.last_motion_rx + self.peer_timeout_after);
        }
        if !self.state_silent_reported {
            next = next.min(
                self.status.map_or(self.status_window_start, |(at, _)| at)
                    + self.peer_timeout_after,
            );
        }
        for p in &self.pending {
            next = next.min(p.sent_at + self.reply_timeout_after);
        }
        let one_ms = Duration::from_millis(1);
        for e in &self.executing {
            next = next.min(e.deadline + one_ms);
        }
        next
    }

    /// Next frame (encoded bytes) to write to the motion port (serial: the line).
    pub fn poll_transmit(&mut self) -> Option<Vec<u8>> {
        self.transmit.pop_front()
    }

    /// Whether [`Link::poll_event`] has something (cheap; drivers use it to skip idle work).
    pub fn has_events(&self) -> bool {
        self.events_dropped > 0 || !self.events.is_empty()
    }

    /// Next event.
    pub fn poll_event(&mut self) -> Option<Event> {
        if self.events_dropped > 0 {
            let count = self.events_dropped;
            self.events_dropped = 0;
            return Some(Event::EventsDropped { count });
        }
        self.events.pop_front()
    }
}
