//! The pure R-J3iB + KAREL-server model: bytes and `now` in, bytes and a deadline out.
//!
//! It speaks only through [`adapters::fanuc::wire`] and runs the same [`Envelope`] check as the KAREL
//! server, so it refuses a move below the floor whatever sent it. Motion: linear, trapezoidal
//! velocity (speed limit + acceleration), sampled on the 8 ms interpolation (ITP) period, started a
//! configurable latency after acceptance, ending at the target plus seeded repeatability noise.
//! STATUS and CART_STATE go out every `state_period_ms` (24 ms ≈ 41 Hz); HEARTBEAT every
//! `heartbeat_period_ms` on the motion port.

use std::collections::VecDeque;
use std::time::Duration;

use adapters::fanuc::envelope::Envelope;
use adapters::fanuc::link::Port;
use adapters::fanuc::wire::{
    Body, CartMove, CartMoveReply, CartState, CommType, Decoder, Frame, Heartbeat, JointPosition,
    MotionDone, MotionResult, Pose, RejectReason, Reset, RobotMode, RobotStatus,
    SEQ_STOP_TRAJECTORY, Termination, TriState,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::robot::faults::FaultKnobs;

/// SRVO-001 Operator panel E-stop (facility 11 × 1000 + 1).
pub const ALARM_SRVO_001_ESTOP: i32 = 11001;
/// MOTN-017 Limit error (facility 15 × 1000 + 17) [unverified facility number].
pub const ALARM_MOTN_017_LIMIT: i32 = 15017;
/// SRVO-050 Collision detection alarm, a typical mid-move alarm.
pub const ALARM_SRVO_050_COLLISION: i32 = 11050;

/// Most ITP ticks processed by one [`RobotModel::advance`] call (≈ 2.2 h of robot time).
const TICKS_PER_ADVANCE_MAX: u64 = 1_000_000;
/// Most queued outputs; beyond this the oldest are dropped (the peer is not reading).
const OUTPUT_QUEUE_MAX: usize = 4096;

/// Soft workspace limits of the arm (the controller's own limit check, wider than the envelope).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Workspace {
    /// Minimum X, Y, Z in mm.
    pub min_mm: [f64; 3],
    /// Maximum X, Y, Z in mm.
    pub max_mm: [f64; 3],
}

impl Workspace {
    /// True when the position lies inside the limits.
    pub fn contains(&self, pose: &Pose) -> bool {
        let p = [
            f64::from(pose.x_mm),
            f64::from(pose.y_mm),
            f64::from(pose.z_mm),
        ];
        p.iter()
            .zip(self.min_mm.iter().zip(self.max_mm.iter()))
            .all(|(v, (lo, hi))| (*lo..=*hi).contains(v))
    }
}

/// Robot model parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotConfig {
    /// Interpolation period in ms (R-J3iB: 8).
    pub itp_period_ms: u64,
    /// State publication period in ms (24 ≈ 41 Hz).
    pub state_period_ms: u64,
    /// Robot heartbeat period in ms.
    pub heartbeat_period_ms: u64,
    /// PC silence after which motion is aborted and the server latches, in ms.
    pub peer_timeout_ms: u64,
    /// Acceptance-to-motion latency in ms.
    pub latency_ms: u64,
    /// Linear acceleration in mm/s².
    pub accel_mm_s2: f64,
    /// Robot linear speed limit in mm/s (the commanded speed is clamped to it).
    pub speed_limit_mm_s: f64,
    /// Repeatability radius in mm (final position noise, uniform in a ball).
    pub repeatability_mm: f64,
    /// FINE in-position settling time in ms (CNT skips it).
    pub fine_settle_ms: u64,
    /// Moves held: one executing plus staged ones.
    pub queue_depth: usize,
    /// The KAREL envelope check.
    pub envelope: Envelope,
    /// Soft workspace limits (MOTN-017 on violation).
    pub workspace: Workspace,
    /// The fixed UFRAME the server accepts.
    pub uframe: i32,
    /// The fixed UTOOL the server accepts.
    pub utool: i32,
    /// Initial tool pose.
    pub home: Pose,
    /// Seed of the repeatability noise.
    pub seed: u64,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            itp_period_ms: 8,
            state_period_ms: 24,
            heartbeat_period_ms: 96,
            peer_timeout_ms: 500,
            latency_ms: 40,
            accel_mm_s2: 500.0,
            speed_limit_mm_s: 250.0,
            repeatability_mm: 0.08,
            fine_settle_ms: 16,
            queue_depth: 2,
            envelope: Envelope::default(),
            workspace: Workspace {
                min_mm: [200.0, -300.0, -50.0],
                max_mm: [700.0, 300.0, 400.0],
            },
            uframe: 8,
            utool: 8,
            home: Pose::new(400.0, 0.0, 60.0, 180.0, 0.0, 0.0),
            seed: 1,
        }
    }
}

/// What the model wants the shell to do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Output {
    /// Write bytes on a port (serial: the line).
    Send {
        /// The port.
        port: Port,
        /// Bytes (a whole frame, or a piece when segment splitting is on).
        bytes: Vec<u8>,
    },
    /// Close the connection on a port (drop-connection fault).
    Close {
        /// The port.
        port: Port,
    },
}

/// Trapezoidal (or triangular) velocity profile along a straight line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trapezoid {
    /// Path length in mm.
    pub length_mm: f64,
    /// Peak speed reached in mm/s.
    pub peak_mm_s: f64,
    /// Acceleration in mm/s².
    pub accel_mm_s2: f64,
    /// Acceleration phase in s.
    pub accel_s: f64,
    /// Total duration in s.
    pub duration_s: f64,
}

impl Trapezoid {
    /// Profile for `length_mm` at `speed_mm_s` with `accel_mm_s2` (both clamped to ≥ 1e-6).
    pub fn new(length_mm: f64, speed_mm_s: f64, accel_mm_s2: f64) -> Self {
        let length_mm = length_mm.max(0.0);
        let v = speed_mm_s.max(1e-6);
        let a = accel_mm_s2.max(1e-6);
        if length_mm * a < v * v {
            let accel_s = (length_mm / a).sqrt();
            Self {
                length_mm,
                peak_mm_s: a * accel_s,
                accel_mm_s2: a,
                accel_s,
                duration_s: 2.0 * accel_s,
            }
        } else {
            let accel_s = v / a;
            Self {
                length_mm,
                peak_mm_s: v,
                accel_mm_s2: a,
                accel_s,
                duration_s: length_mm / v + accel_s,
            }
        }
    }

    /// Distance travelled after `t_s` seconds.
    pub fn distance_mm(&self, t_s: f64) -> f64 {
        let a = self.accel_mm_s2;
        let t = t_s.clamp(0.0, self.duration_s);
        if t < self.accel_s {
            0.5 * a * t * t
        } else if t < self.duration_s - self.accel_s {
            0.5 * a * self.accel_s * self.accel_s + self.peak_mm_s * (t - self.accel_s)
        } else {
            let rest = self.duration_s - t;
            self.length_mm - 0.5 * a * rest * rest
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Queued {
    cmd: CartMove,
    start_not_before: Duration,
    index: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Active {
    cmd: CartMove,
    from: Pose,
    to: Pose,
    profile: Trapezoid,
    start: Duration,
    settle: Duration,
    index: u64,
}

/// The robot model.
#[derive(Debug, Clone)]
pub struct RobotModel {
    config: RobotConfig,
    knobs: FaultKnobs,
    noise: ChaCha8Rng,
    faults: ChaCha8Rng,
    decoders: [Decoder; 2],
    connected: [bool; 2],
    pose: Pose,
    queue: VecDeque<Queued>,
    active: Option<Active>,
    next_itp: Duration,
    next_state: Duration,
    next_heartbeat: Duration,
    heartbeat_seq: i32,
    state_seq: i32,
    last_pc_rx: Option<Duration>,
    expected_seq: Option<i32>,
    last_target: Option<Pose>,
    done_seq: i32,
    moves_accepted: u64,
    moves_completed: u64,
    alarm: Option<i32>,
    last_error_code: i32,
    estop_pressed: bool,
    karel_latched: bool,
    connection_dropped: bool,
    outputs: VecDeque<Output>,
    delayed: VecDeque<(Duration, Port, Vec<u8>)>,
    now: Duration,
}

fn lerp(a: f32, b: f32, s: f64) -> f32 {
    (f64::from(a) + (f64::from(b) - f64::from(a)) * s) as f32
}

fn port_index(port: Port) -> usize {
    usize::from(port == Port::State)
}

impl RobotModel {
    /// A powered, alarm-free robot at `config.home`, nothing connected, at time `now`.
    pub fn new(config: RobotConfig, knobs: FaultKnobs, now: Duration) -> Self {
        let itp = Duration::from_millis(config.itp_period_ms.max(1));
        Self {
            noise: ChaCha8Rng::seed_from_u64(config.seed),
            faults: ChaCha8Rng::seed_from_u64(knobs.seed ^ 0x9E37_79B9_7F4A_7C15),
            config,
            knobs,
            decoders: [Decoder::new(), Decoder::new()],
            connected: [false, false],
            pose: config.home,
            queue: VecDeque::new(),
            active: None,
            next_itp: now + itp,
            next_state: now + itp,
            next_heartbeat: now + itp,
            heartbeat_seq: 0,
            state_seq: 0,
            last_pc_rx: None,
            expected_seq: None,
            last_target: None,
            done_seq: -1,
            moves_accepted: 0,
            moves_completed: 0,
            alarm: None,
            last_error_code: 0,
            estop_pressed: false,
            karel_latched: false,
            connection_dropped: false,
            outputs: VecDeque::new(),
            delayed: VecDeque::new(),
            now,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &RobotConfig {
        &self.config
    }

    /// The fault knobs.
    pub fn knobs(&self) -> &FaultKnobs {
        &self.knobs
    }

    /// Replace the fault knobs (the fault RNG keeps its stream).
    pub fn set_knobs(&mut self, knobs: FaultKnobs) {
        self.knobs = knobs;
    }

    /// The true tool pose (what a tissue phantom touches).
    pub fn tool_position(&self) -> Pose {
        self.pose
    }

    /// Sequence of the last completed move, −1 none.
    pub fn done_seq(&self) -> i32 {
        self.done_seq
    }

    /// Moves accepted since creation.
    pub fn moves_accepted(&self) -> u64 {
        self.moves_accepted
    }

    /// Moves completed since creation.
    pub fn moves_completed(&self) -> u64 {
        self.moves_completed
    }

    /// True while a move executes or waits.
    pub fn in_motion(&self) -> bool {
        self.active.is_some() || !self.queue.is_empty()
    }

    /// True while the KAREL server refuses motion until RESET.
    pub fn is_latched(&self) -> bool {
        self.karel_latched
    }

    /// Active alarm code, if any.
    pub fn alarm(&self) -> Option<i32> {
        self.alarm
    }

    /// The STATUS the state server would publish now.
    pub fn status(&self) -> RobotStatus {
        let drives = !self.estop_pressed && self.alarm != Some(ALARM_SRVO_001_ESTOP);
        let in_error = self.alarm.is_some();
        let motion_connected = self.connected.first().copied().unwrap_or(false);
        RobotStatus {
            drives_powered: TriState::from_bool(drives),
            e_stopped: TriState::from_bool(self.estop_pressed),
            error_code: self.last_error_code,
            in_error: TriState::from_bool(in_error),
            in_motion: TriState::from_bool(self.active.is_some()),
            mode: RobotMode::Auto,
            motion_possible: TriState::from_bool(
                !in_error && drives && !self.karel_latched && motion_connected,
            ),
        }
    }

    /// A client connected on `port` at `now`.
    pub fn connect(&mut self, now: Duration, port: Port) {
        self.advance(now);
        let i = port_index(port);
        if let Some(c) = self.connected.get_mut(i) {
            *c = true;
        }
        if let Some(d) = self.decoders.get_mut(i) {
            d.reset();
        }
        if port == Port::Motion {
            self.last_pc_rx = Some(now);
            self.expected_seq = None;
            self.heartbeat_seq = 0;
            self.next_heartbeat = now;
        }
    }

    /// The client on `port` went away at `now`. Losing the motion client aborts motion.
    pub fn disconnect(&mut self, now: Duration, port: Port) {
        self.advance(now);
        let i = port_index(port);
        if let Some(c) = self.connected.get_mut(i) {
            *c = false;
        }
        if port == Port::Motion {
            self.last_pc_rx = None;
            self.abort_motion(0);
            self.delayed.retain(|(_, p, _)| *p != Port::Motion);
            self.outputs.retain(|o| {
                !matches!(
                    o,
                    Output::Send {
                        port: Port::Motion,
                        ..
                    }
                )
            });
        } else {
            self.outputs.retain(|o| {
                !matches!(
                    o,
                    Output::Send {
                        port: Port::State,
                        ..
                    }
                )
            });
        }
    }

    /// Press the E-stop: motion stops at once, drives off, SRVO-001.
    pub fn inject_estop(&mut self, now: Duration) {
        self.advance(now);
        self.estop_pressed = true;
        self.raise_alarm(ALARM_SRVO_001_ESTOP);
    }

    /// Release the E-stop (the alarm stays until RESET).
    pub fn release_estop(&mut self, now: Duration) {
        self.advance(now);
        self.estop_pressed = false;
    }

    /// Raise an alarm (e.g. [`ALARM_SRVO_050_COLLISION`]): motion stops, refused until RESET.
    pub fn inject_alarm(&mut self, now: Duration, alarm_code: i32) {
        self.advance(now);
        self.raise_alarm(alarm_code);
    }

    fn raise_alarm(&mut self, code: i32) {
        tracing::info!(code, "robot alarm");
        self.alarm = Some(code);
        self.last_error_code = code;
        self.abort_motion(code);
    }

    fn abort_motion(&mut self, alarm_code: i32) {
        if let Some(active) = self.active.take() {
            self.send_done(active.cmd.seq, MotionResult::Aborted, alarm_code);
        }
        let queued: Vec<i32> = self.queue.drain(..).map(|q| q.cmd.seq).collect();
        for seq in queued {
            self.send_done(seq, MotionResult::Aborted, alarm_code);
        }
        self.last_target = None;
    }

    fn send_done(&mut self, seq: i32, result: MotionResult, alarm_code: i32) {
        let done = MotionDone {
            seq,
            result,
            alarm_code,
            pose: self.pose,
        };
        self.emit(Port::Motion, &Frame::topic(Body::MotionDone(done)));
    }

    fn push_output(&mut self, output: Output) {
        if self.outputs.len() >= OUTPUT_QUEUE_MAX {
            self.outputs.pop_front();
        }
        self.outputs.push_back(output);
    }

    fn push_bytes(&mut self, port: Port, bytes: Vec<u8>) {
        if !self
            .connected
            .get(port_index(port))
            .copied()
            .unwrap_or(false)
        {
            return;
        }
        match self.knobs.segment_max_bytes {
            Some(max) if max > 0 => {
                let mut rest = bytes.as_slice();
                // Bounded: each piece takes at least one byte.
                while !rest.is_empty() {
                    let n = self.faults.random_range(1..=max).min(rest.len());
                    let (piece, tail) = rest.split_at(n);
                    self.push_output(Output::Send {
                        port,
                        bytes: piece.to_vec(),
                    });
                    rest = tail;
                }
            }
            _ => self.push_output(Output::Send { port, bytes }),
        }
    }

    fn emit(&mut self, port: Port, frame: &Frame) {
        self.push_bytes(port, frame.to_bytes());
    }

    fn emit_reply(&mut self, frame: &Frame) {
        let p = self.knobs.reply_drop_probability;
        if p > 0.0 && self.faults.random_bool(p.clamp(0.0, 1.0)) {
            tracing::debug!("reply dropped by fault knob");
            return;
        }
        if self.knobs.reply_delay_ms > 0 {
            let due = self.now + Duration::from_millis(self.knobs.reply_delay_ms);
            self.delayed
                .push_back((due, Port::Motion, frame.to_bytes()));
        } else {
            self.emit(Port::Motion, frame);
        }
    }

    /// Feed bytes received on `port` at `now` (input on the state port is ignored, as on the robot).
    pub fn handle_bytes(&mut self, now: Duration, port: Port, bytes: &[u8]) {
        self.advance(now);
        if port == Port::State {
            return;
        }
        let i = port_index(port);
        if let Some(d) = self.decoders.get_mut(i) {
            d.feed(bytes);
        }
        // Bounded: each frame is at least 16 bytes; a fatal error closes the connection.
        for _ in 0..=bytes.len() / 4 + 1 {
            let Some(next) = self.decoders.get_mut(i).and_then(Decoder::poll) else {
                break;
            };
            match next {
                Ok(frame) => {
                    self.last_pc_rx = Some(now);
                    self.handle_frame(frame);
                }
                Err(err) if err.is_fatal() => {
                    tracing::warn!(%err, "motion framing lost: closing");
                    self.push_output(Output::Close { port });
                    self.disconnect(now, port);
                    break;
                }
                // Unknown types and bad frames are skipped; the relay logs them.
                Err(err) => tracing::warn!(%err, "bad frame skipped"),
            }
        }
    }

    fn handle_frame(&mut self, frame: Frame) {
        match (frame.comm_type, frame.body) {
            (CommType::Request, Body::Ping(ping)) => {
                self.emit_reply(&Frame::reply(Body::Ping(ping), true))
            }
            (CommType::Request, Body::CartMove(cmd)) => self.on_move(cmd),
            (CommType::Request, Body::Reset(reset)) => self.on_reset(reset),
            (CommType::Request, Body::JointTrajPt(pt)) if pt.seq == SEQ_STOP_TRAJECTORY => {
                self.abort_motion(0);
                let reply = JointPosition {
                    seq: pt.seq,
                    joints_rad: [0.0; 10],
                };
                self.emit_reply(&Frame::reply(Body::JointPosition(reply), true));
            }
            (CommType::Request, Body::JointTrajPt(pt)) => {
                // Joint streaming is not offered by this server: FAILURE, as REP-I0006 asks.
                let reply = JointPosition {
                    seq: pt.seq,
                    joints_rad: [0.0; 10],
                };
                self.emit_reply(&Frame::reply(Body::JointPosition(reply), false));
            }
            (CommType::Request, body) => {
                tracing::warn!(msg_type = body.msg_type(), "unsupported request ignored");
            }
            // Heartbeats only refresh liveness; other topics and stray replies are ignored.
            _ => {}
        }
    }

    fn reject(&mut self, seq: i32, reason: RejectReason, alarm_code: i32) {
        let reply = CartMoveReply {
            seq,
            reason,
            alarm_code,
        };
        self.emit_reply(&Frame::reply(Body::CartMoveReply(reply), false));
    }

    fn on_move(&mut self, cmd: CartMove) {
        let quirk = self.knobs.reply_before_execution;
        if quirk {
            // The relay answers SUCCESS on receipt and checks afterwards.
            let reply = CartMoveReply {
                seq: cmd.seq,
                reason: RejectReason::Accepted,
                alarm_code: 0,
            };
            self.emit_reply(&Frame::reply(Body::CartMoveReply(reply), true));
        }
        let refusal = self.check_move(&cmd);
        if let Some((reason, alarm_code, latch)) = refusal {
            tracing::info!(seq = cmd.seq, ?reason, "move refused");
            if latch {
                self.karel_latched = true;
                self.abort_motion(alarm_code);
            }
            self.reject(cmd.seq, reason, alarm_code);
            return;
        }
        self.expected_seq = Some(cmd.seq.wrapping_add(1));
        self.last_target = Some(cmd.target);
        let start_not_before = self.now + Duration::from_millis(self.config.latency_ms);
        self.queue.push_back(Queued {
            cmd,
            start_not_before,
            index: self.moves_accepted,
        });
        self.moves_accepted += 1;
        if !quirk {
            let reply = CartMoveReply {
                seq: cmd.seq,
                reason: RejectReason::Accepted,
                alarm_code: 0,
            };
            self.emit_reply(&Frame::reply(Body::CartMoveReply(reply), true));
        }
    }

    /// The KAREL server's checks, in order. `Some((reason, alarm, latch))` refuses.
    fn check_move(&mut self, cmd: &CartMove) -> Option<(RejectReason, i32, bool)> {
        if !cmd.target.is_finite() || !cmd.speed_mm_s.is_finite() {
            return Some((RejectReason::InvalidValue, 0, true));
        }
        if cmd.uframe != self.config.uframe || cmd.utool != self.config.utool {
            return Some((RejectReason::FrameMismatch, 0, true));
        }
        if self.karel_latched {
            return Some((RejectReason::Latched, 0, false));
        }
        if let Some(code) = self.alarm {
            return Some((RejectReason::NotReady, code, false));
        }
        if self.estop_pressed {
            return Some((RejectReason::NotReady, ALARM_SRVO_001_ESTOP, false));
        }
        if let Some(expected) = self.expected_seq
            && cmd.seq != expected
        {
            return Some((RejectReason::SequenceGap, 0, true));
        }
        let held = usize::from(self.active.is_some()) + self.queue.len();
        if held >= self.config.queue_depth {
            return Some((RejectReason::QueueFull, 0, false));
        }
        let previous = self.last_target.unwrap_or(self.pose);
        if let Err(err) = self
            .config
            .envelope
            .check(&previous, &cmd.target, cmd.speed_mm_s)
        {
            return Some((err.reject_reason(), 0, true));
        }
        if !self.config.workspace.contains(&cmd.target) {
            self.raise_alarm(ALARM_MOTN_017_LIMIT);
            return Some((RejectReason::SoftLimit, ALARM_MOTN_017_LIMIT, true));
        }
        None
    }

    fn on_reset(&mut self, reset: Reset) {
        if self.estop_pressed {
            let reply = Reset {
                seq: reset.seq,
                alarm_code: ALARM_SRVO_001_ESTOP,
            };
            self.emit_reply(&Frame::reply(Body::Reset(reply), false));
            return;
        }
        self.alarm = None;
        self.karel_latched = false;
        self.expected_seq = None;
        self.abort_motion(0);
        self.emit_reply(&Frame::reply(
            Body::Reset(Reset {
                seq: reset.seq,
                alarm_code: 0,
            }),
            true,
        ));
    }

    fn motion_tick(&mut self, t: Duration) {
        if self.active.is_none() && self.alarm.is_none() {
            self.start_next(t);
        }
        let Some(active) = self.active else { return };
        let elapsed = t.saturating_sub(active.start).as_secs_f64();
        if let Some(mid) = self.knobs.alarm_mid_move
            && mid.move_index == active.index
            && elapsed >= 0.5 * active.profile.duration_s
        {
            self.set_pose_along(&active, elapsed);
            self.raise_alarm(mid.alarm_code);
            return;
        }
        self.set_pose_along(&active, elapsed);
        let end = active.profile.duration_s + active.settle.as_secs_f64();
        if elapsed + 1e-9 >= end {
            self.pose = active.to;
            self.active = None;
            self.done_seq = active.cmd.seq;
            self.moves_completed += 1;
            self.send_done(active.cmd.seq, MotionResult::Completed, 0);
            // CNT blends: the next move starts on the same tick.
            if matches!(active.cmd.termination, Termination::Cnt(_)) {
                self.start_next(t);
            }
        }
    }

    fn set_pose_along(&mut self, active: &Active, elapsed_s: f64) {
        let s = if active.profile.length_mm > 0.0 {
            active.profile.distance_mm(elapsed_s) / active.profile.length_mm
        } else {
            1.0
        };
        let (a, b) = (active.from, active.to);
        self.pose = Pose::new(
            lerp(a.x_mm, b.x_mm, s),
            lerp(a.y_mm, b.y_mm, s),
            lerp(a.z_mm, b.z_mm, s),
            lerp(a.w_deg, b.w_deg, s),
            lerp(a.p_deg, b.p_deg, s),
            lerp(a.r_deg, b.r_deg, s),
        );
    }

    fn noise_offset(&mut self) -> [f64; 3] {
        let r = self.config.repeatability_mm.max(0.0);
        // Rejection sampling in the unit ball, bounded; the fallback (no offset) is astronomically rare.
        for _ in 0..32 {
            let v: [f64; 3] = [
                self.noise.random_range(-1.0..=1.0),
                self.noise.random_range(-1.0..=1.0),
                self.noise.random_range(-1.0..=1.0),
            ];
            if v.iter().map(|c| c * c).sum::<f64>() <= 1.0 {
                return v.map(|c| c * r);
            }
        }
        [0.0; 3]
    }

    fn start_next(&mut self, t: Duration) {
        let Some(front) = self.queue.front().copied() else {
            return;
        };
        if front.start_not_before > t {
            return;
        }
        self.queue.pop_front();
        let offset = self.noise_offset();
        let mut to = front.cmd.target;
        to.x_mm = (f64::from(to.x_mm) + offset[0]) as f32;
        to.y_mm = (f64::from(to.y_mm) + offset[1]) as f32;
        to.z_mm = (f64::from(to.z_mm) + offset[2]) as f32;
        let from = self.pose;
        let speed = f64::from(front.cmd.speed_mm_s).min(self.config.speed_limit_mm_s);
        let profile = Trapezoid::new(from.distance_mm(&to), speed, self.config.accel_mm_s2);
        let settle = match front.cmd.termination {
            Termination::Fine => Duration::from_millis(self.config.fine_settle_ms),
            Termination::Cnt(_) => Duration::ZERO,
        };
        self.active = Some(Active {
            cmd: front.cmd,
            from,
            to,
            profile,
            start: t,
            settle,
            index: front.index,
        });
    }

    fn publish_state(&mut self) {
        let status = self.status();
        self.emit(Port::State, &Frame::topic(Body::Status(status)));
        let state = CartState {
            seq: self.state_seq,
            pose: self.pose,
            in_motion: self.active.is_some(),
            done_seq: self.done_seq,
        };
        self.state_seq = self.state_seq.wrapping_add(1);
        self.emit(Port::State, &Frame::topic(Body::CartState(state)));
    }

    /// Run the model up to `now`: ITP ticks, state publication, heartbeats, PC watchdog, fault
    /// knobs, delayed replies. Calls with an earlier `now` than before are no-ops.
    pub fn advance(&mut self, now: Duration) {
        if now < self.now {
            return;
        }
        let itp = Duration::from_millis(self.config.itp_period_ms.max(1));
        let state_period = Duration::from_millis(self.config.state_period_ms.max(1));
        let hb_period = Duration::from_millis(self.config.heartbeat_period_ms.max(1));
        let mut ticks = 0_u64;
        while self.next_itp <= now && ticks < TICKS_PER_ADVANCE_MAX {
            let t = self.next_itp;
            self.now = t;
            self.release_delayed(t);
            self.motion_tick(t);
            if let Some(at_ms) = self.knobs.drop_connection_at_ms
                && !self.connection_dropped
                && t >= Duration::from_millis(at_ms)
                && self.connected.iter().any(|c| *c)
            {
                self.connection_dropped = true;
                for port in [Port::Motion, Port::State] {
                    if self
                        .connected
                        .get(port_index(port))
                        .copied()
                        .unwrap_or(false)
                    {
                        self.push_output(Output::Close { port });
                        self.disconnect(t, port);
                    }
                }
            }
            if t >= self.next_state {
                self.next_state += state_period;
                let stopped = self
                    .knobs
                    .state_stop_at_ms
                    .is_some_and(|at| t >= Duration::from_millis(at));
                if !stopped {
                    self.publish_state();
                }
            }
            if t >= self.next_heartbeat {
                self.next_heartbeat += hb_period;
                if self.connected.first().copied().unwrap_or(false) {
                    let hb = Heartbeat {
                        seq: self.heartbeat_seq,
                        time_ms: u32::try_from(t.as_millis() % (1 << 32)).unwrap_or(0),
                    };
                    self.heartbeat_seq = self.heartbeat_seq.wrapping_add(1);
                    self.emit(Port::Motion, &Frame::topic(Body::Heartbeat(hb)));
                }
            }
            if let Some(rx) = self.last_pc_rx
                && t.saturating_sub(rx) > Duration::from_millis(self.config.peer_timeout_ms)
                && !self.karel_latched
            {
                tracing::warn!("PC heartbeat lost: motion aborted, server latched");
                self.karel_latched = true;
                self.abort_motion(0);
            }
            self.next_itp += itp;
            ticks += 1;
        }
        self.now = now;
        self.release_delayed(now);
    }

    fn release_delayed(&mut self, t: Duration) {
        // Bounded by the queue length.
        while let Some((due, _, _)) = self.delayed.front() {
            if *due > t {
                break;
            }
            if let Some((_, port, bytes)) = self.delayed.pop_front() {
                self.push_bytes(port, bytes);
            }
        }
    }

    /// Next output to perform.
    pub fn poll_transmit(&mut self) -> Option<Output> {
        self.outputs.pop_front()
    }

    /// The next time [`RobotModel::advance`] has work (the next ITP tick or a delayed reply).
    pub fn next_deadline(&self) -> Duration {
        let mut next = self.next_itp;
        if let Some((due, _, _)) = self.delayed.front() {
            next = next.min(*due);
        }
        next
    }
}
