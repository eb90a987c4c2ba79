//! The device side of the glue: turning session requests into Fanuc link calls, and Fanuc and Net F/T
//! link events into session inputs. Written once; the virtual-time world and the real-time runner both
//! drive the same pure link state machines through it.

use std::collections::VecDeque;
use std::time::Duration;

use adapters::fanuc::link::{
    Event as FanucEvent, Fault as FanucFault, Link as FanucLink, MoveError,
};
use adapters::fanuc::wire::{Pose, Termination};
use adapters::netft::link::{Event as NetftEvent, Fault as NetftFault, Order};
use serde::ser::{Serialize, SerializeStructVariant, Serializer};

use crate::host::frames::{Wpr, Wrench, position_of};
use crate::host::session::{RobotRequest, Session};

/// Most link-seq ↔ controller-seq pairs remembered (moves are issued one or two at a time).
const SEQ_MAP_MAX: usize = 64;
/// Most requests held while the link arms or waits for status.
const QUEUED_MAX: usize = 8;
/// Most notes held between drains.
const NOTES_MAX: usize = 1024;

/// Something the glue noticed that is not a session input (for the recording and diagnostics).
///
/// Typed; it serialises as `{"<kind>": {"what": "<text>"}}` (the event's `Debug` text), which is
/// what recordings and trace hashes hold.
#[derive(Debug, Clone, PartialEq)]
pub enum GlueNote {
    /// A Net F/T condition that does not end the trial (a malformed datagram, a stall of the
    /// device counter, an unexpected restart, a latched threshold).
    SensorWarning {
        /// The link's fault.
        fault: NetftFault,
    },
    /// A Net F/T event worth recording that is not a fault (streaming began, a fault cleared, the
    /// link's tare).
    SensorInfo {
        /// The link's event.
        event: NetftEvent,
    },
    /// A Fanuc link event that does not end the trial.
    RobotInfo {
        /// What happened.
        event: RobotInfo,
    },
    /// A new robot state was forwarded to the session.
    RobotState {
        /// Tool position, user frame, millimetres.
        position_mm: [f64; 3],
        /// Tool orientation.
        wpr: Wpr,
        /// Whether the robot reports motion.
        in_motion: bool,
    },
}

/// A Fanuc link event the bridge records without passing it to the session.
#[derive(Debug, Clone, PartialEq)]
pub enum RobotInfo {
    /// The robot accepted RESET: the link is armed.
    Armed,
    /// Another link event (a PING reply, dropped events).
    Link(FanucEvent),
}

impl RobotInfo {
    fn text(&self) -> String {
        match self {
            Self::Armed => "armed".into(),
            Self::Link(event) => format!("{event:?}"),
        }
    }
}

impl Serialize for GlueNote {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let what = |serializer: S, index: u32, kind: &'static str, text: String| {
            let mut v = serializer.serialize_struct_variant("GlueNote", index, kind, 1)?;
            v.serialize_field("what", &text)?;
            v.end()
        };
        match self {
            Self::SensorWarning { fault } => {
                what(serializer, 0, "sensor_warning", format!("{fault:?}"))
            }
            Self::SensorInfo { event } => what(serializer, 1, "sensor_info", format!("{event:?}")),
            Self::RobotInfo { event } => what(serializer, 2, "robot_info", event.text()),
            Self::RobotState {
                position_mm,
                wpr,
                in_motion,
            } => {
                let mut v = serializer.serialize_struct_variant("GlueNote", 3, "robot_state", 3)?;
                v.serialize_field("position_mm", position_mm)?;
                v.serialize_field("wpr", wpr)?;
                v.serialize_field("in_motion", in_motion)?;
                v.end()
            }
        }
    }
}

/// The Fanuc half of the glue. See the module docs.
#[derive(Debug, Default)]
pub struct FanucBridge {
    seq_map: VecDeque<(i32, u32)>,
    queued: VecDeque<RobotRequest>,
    last_state_seq: Option<i32>,
    notes: VecDeque<GlueNote>,
    /// A re-arm (RESET) is in flight after our own stop.
    rearming: bool,
}

pub(crate) fn pose_of(target_mm: [f64; 3], wpr: Wpr) -> Pose {
    // The wire carries f32: 0.25 mm steps survive exactly near the workspace's few-hundred-mm values
    // to within 3e-5 mm.
    Pose::new(
        target_mm[0] as f32,
        target_mm[1] as f32,
        target_mm[2] as f32,
        wpr.w_deg as f32,
        wpr.p_deg as f32,
        wpr.r_deg as f32,
    )
}

impl FanucBridge {
    /// A bridge; call [`FanucBridge::start`] before the first request.
    pub fn new() -> Self {
        Self::default()
    }

    /// Arms the link (sends RESET). Moves wait until the robot answers.
    pub fn start(&mut self, now: Duration, link: &mut FanucLink) {
        let _ = link.arm(now);
    }

    /// Whether requests wait for the link (the next [`FanucBridge::pump`] retries them).
    pub fn has_queued(&self) -> bool {
        !self.queued.is_empty()
    }

    /// Notes gathered so far (robot states and informational events). Drain after every
    /// [`FanucBridge::pump`]; at most a bounded number are kept.
    pub fn poll_note(&mut self) -> Option<GlueNote> {
        self.notes.pop_front()
    }

    /// Whether [`FanucBridge::poll_note`] has something.
    #[inline]
    pub fn has_notes(&self) -> bool {
        !self.notes.is_empty()
    }

    fn armed_note(&mut self) {
        self.rearming = false;
        self.note(GlueNote::RobotInfo {
            event: RobotInfo::Armed,
        });
    }

    fn note(&mut self, note: GlueNote) {
        if self.notes.len() < NOTES_MAX {
            self.notes.push_back(note);
        }
    }

    fn controller_seq(&self, link_seq: i32) -> Option<u32> {
        self.seq_map
            .iter()
            .find(|(l, _)| *l == link_seq)
            .map(|(_, c)| *c)
    }

    /// Carries out one session request.
    pub fn request(
        &mut self,
        now: Duration,
        link: &mut FanucLink,
        session: &mut Session,
        request: RobotRequest,
    ) {
        match request {
            RobotRequest::Stop => {
                // The link latches StopRequested; the next move re-arms it first. A second stop
                // while the first is still being re-armed would race two RESETs: skip it, the link
                // is already stopped. (A stop on a link latched for any reason does nothing: the
                // latch sent its own stop.)
                self.queued.clear();
                if !self.rearming {
                    link.stop(now);
                }
            }
            RobotRequest::Move { .. } => {
                if self.queued.is_empty() {
                    self.try_send(now, link, session, request);
                } else if self.queued.len() < QUEUED_MAX {
                    self.queued.push_back(request);
                }
            }
        }
    }

    /// Tries to send a move now; queues it when the link is not ready yet.
    fn try_send(
        &mut self,
        now: Duration,
        link: &mut FanucLink,
        session: &mut Session,
        request: RobotRequest,
    ) -> bool {
        let RobotRequest::Move {
            seq,
            target_mm,
            wpr,
            speed_mm_s,
            ..
        } = request
        else {
            return true;
        };
        match link.send_move(
            now,
            pose_of(target_mm, wpr),
            speed_mm_s as f32,
            Termination::Fine,
        ) {
            Ok(link_seq) => {
                if self.seq_map.len() >= SEQ_MAP_MAX {
                    self.seq_map.pop_front();
                }
                self.seq_map.push_back((link_seq, seq));
                true
            }
            Err(MoveError::Latched(FanucFault::StopRequested)) | Err(MoveError::NotArmed) => {
                if link.arm(now).is_ok() {
                    self.rearming = true;
                }
                self.queue_front(request);
                false
            }
            Err(MoveError::StatusStale { .. } | MoveError::Busy { .. } | MoveError::NoPose) => {
                self.queue_front(request);
                false
            }
            Err(MoveError::Envelope(e)) => {
                session.on_move_rejected(now, seq, format!("adapter envelope: {e}"));
                true
            }
            Err(e) => {
                session.on_robot_fault(now, format!("robot link: {e}"));
                true
            }
        }
    }

    /// Puts a request that could not be sent back at the front. It was just taken from the front or
    /// the queue was empty, so the queue stays within its bound (`truncate` keeps it so anyway).
    fn queue_front(&mut self, request: RobotRequest) {
        self.queued.push_front(request);
        self.queued.truncate(QUEUED_MAX);
    }

    /// Forwards every pending link event and any new robot state to the session, then retries the
    /// queued requests. Call after every `handle_bytes` / `handle_timeout` of the link.
    pub fn pump(&mut self, now: Duration, link: &mut FanucLink, session: &mut Session) {
        if let Some((_, state)) = link.latest_state()
            && self.last_state_seq != Some(state.seq)
        {
            self.last_state_seq = Some(state.seq);
            let (position_mm, wpr) = position_of(&state.pose);
            session.on_robot_state(now, position_mm, wpr, state.in_motion);
            self.note(GlueNote::RobotState {
                position_mm,
                wpr,
                in_motion: state.in_motion,
            });
        }
        while let Some(event) = link.poll_event() {
            match event {
                FanucEvent::Armed => self.armed_note(),
                FanucEvent::MoveAccepted { seq } => {
                    if let Some(c) = self.controller_seq(seq) {
                        session.on_move_accepted(now, c);
                    }
                }
                FanucEvent::MoveDone { seq, pose } => {
                    if let Some(pose) = pose.filter(Pose::is_finite) {
                        let (position_mm, wpr) = position_of(&pose);
                        session.on_robot_state(now, position_mm, wpr, false);
                    }
                    if let Some(c) = self.controller_seq(seq) {
                        session.on_move_done(now, c);
                    }
                }
                FanucEvent::Latched(FanucFault::StopRequested) => {}
                FanucEvent::Latched(FanucFault::MoveRejected {
                    seq,
                    reason,
                    alarm_code,
                }) => {
                    let why = format!("robot rejected move: {reason} (alarm {alarm_code})");
                    match self.controller_seq(seq) {
                        Some(c) => session.on_move_rejected(now, c, why),
                        None => session.on_robot_fault(now, why),
                    }
                }
                FanucEvent::Latched(FanucFault::Envelope(_)) => {
                    // Already answered as a rejection by `try_send`.
                }
                FanucEvent::Latched(fault) => {
                    session.on_robot_fault(now, format!("robot link: {fault}"))
                }
                FanucEvent::ArmRefused { alarm_code } => {
                    self.rearming = false;
                    self.queued.clear();
                    session
                        .on_robot_fault(now, format!("robot refused re-arm (alarm {alarm_code})"));
                }
                other => self.note(GlueNote::RobotInfo {
                    event: RobotInfo::Link(other),
                }),
            }
        }
        while let Some(request) = self.queued.pop_front() {
            if !self.try_send(now, link, session, request) {
                break;
            }
        }
    }
}

/// Forwards one Net F/T link event to the session. Returns the normal force when the event was an
/// in-order sample the session took (the event itself is the sample to record), and any note.
pub fn netft_event(
    now: Duration,
    session: &mut Session,
    event: &NetftEvent,
) -> (Option<f64>, Option<GlueNote>) {
    match event {
        NetftEvent::Sample(sample) => {
            if sample.order != Order::InOrder {
                // A late record is counted by the link; the controller only takes news.
                return (None, None);
            }
            let w = sample.wrench;
            let wrench = Wrench {
                force_n: [w[0], w[1], w[2]],
                torque_nm: [w[3], w[4], w[5]],
            };
            (
                Some(session.on_force(now, sample.received_at, wrench)),
                None,
            )
        }
        NetftEvent::Fault(fault) => match fault {
            NetftFault::Saturation { .. }
            | NetftFault::DeviceError { .. }
            | NetftFault::Stale { .. }
            | NetftFault::Disconnected { .. }
            | NetftFault::Reboot { .. } => {
                session.on_sensor_fault(
                    now,
                    format!("net f/t: {}", super::words::netft_fault(fault)),
                );
                (None, None)
            }
            other => (None, Some(GlueNote::SensorWarning { fault: *other })),
        },
        other => (
            None,
            Some(GlueNote::SensorInfo {
                event: other.clone(),
            }),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use adapters::fanuc::link::{LinkConfig, Port};
    use adapters::fanuc::wire::{Body, Decoder};
    use controller::{Mode, MoveKind};
    use mock_hw::robot::{FaultKnobs, Output as RobotOutput, RobotConfig, RobotModel};

    use crate::host::geometry::CellGeometry;
    use crate::host::session::SessionConfig;

    /// The bridge between a Fanuc link and the robot emulator, on an ideal network, with a
    /// session that only listens (it never gets a force sample, so its controller never runs).
    struct Cell {
        now: Duration,
        robot: RobotModel,
        link: FanucLink,
        bridge: FanucBridge,
        session: Session,
        decoder: Decoder,
        start_mm: [f64; 3],
        /// STOP_TRAJECTORY and RESET frames the link sent.
        stops_sent: usize,
        resets_sent: usize,
        armed_notes: usize,
    }

    impl Cell {
        fn new() -> Self {
            let now = Duration::ZERO;
            let geometry = CellGeometry::default();
            let start_mm = geometry.start_mm();
            let wpr = SessionConfig::default().tool_wpr;
            let mut robot = RobotModel::new(
                RobotConfig {
                    envelope: geometry.envelope(),
                    home: pose_of(start_mm, wpr),
                    ..RobotConfig::default()
                },
                FaultKnobs::default(),
                now,
            );
            robot.connect(now, Port::Motion);
            robot.connect(now, Port::State);
            let link = FanucLink::new(
                LinkConfig {
                    envelope: geometry.envelope(),
                    ..LinkConfig::default()
                },
                now,
            );
            Self {
                now,
                robot,
                link,
                bridge: FanucBridge::new(),
                session: Session::new(SessionConfig::default(), Mode::Static, now).unwrap(),
                decoder: Decoder::new(),
                start_mm,
                stops_sent: 0,
                resets_sent: 0,
                armed_notes: 0,
            }
        }

        /// One millisecond: the robot and the link exchange bytes, the bridge pumps (its notes
        /// are left in it).
        fn step(&mut self) {
            self.now += Duration::from_millis(1);
            let now = self.now;
            self.robot.advance(now);
            while let Some(out) = self.robot.poll_transmit() {
                match out {
                    RobotOutput::Send { port, bytes } => {
                        self.link.handle_bytes(now, port, &bytes);
                    }
                    RobotOutput::Close { port } => self.link.handle_disconnect(now, port),
                }
            }
            if self.link.poll_timeout().is_some_and(|t| t <= now) {
                self.link.handle_timeout(now);
            }
            self.bridge.pump(now, &mut self.link, &mut self.session);
            self.transmit();
        }

        /// Runs `ms` milliseconds, draining the bridge's notes after each.
        fn run(&mut self, ms: u64) {
            for _ in 0..ms {
                self.step();
                while let Some(note) = self.bridge.poll_note() {
                    if note
                        == (GlueNote::RobotInfo {
                            event: RobotInfo::Armed,
                        })
                    {
                        self.armed_notes += 1;
                    }
                }
            }
        }

        fn transmit(&mut self) {
            while let Some(bytes) = self.link.poll_transmit() {
                self.decoder.feed(&bytes);
                while let Some(Ok(frame)) = self.decoder.poll() {
                    match frame.body {
                        Body::JointTrajPt(_) => self.stops_sent += 1,
                        Body::Reset(_) => self.resets_sent += 1,
                        _ => {}
                    }
                }
                self.robot.handle_bytes(self.now, Port::Motion, &bytes);
            }
        }

        fn request(&mut self, request: RobotRequest) {
            self.bridge
                .request(self.now, &mut self.link, &mut self.session, request);
            self.transmit();
        }

        /// A move `down_mm` below the start pose.
        fn move_down(&mut self, seq: u32, down_mm: f64) {
            let [x, y, z] = self.start_mm;
            self.request(RobotRequest::Move {
                seq,
                target_mm: [x, y, z - down_mm],
                wpr: SessionConfig::default().tool_wpr,
                speed_mm_s: 10.0,
                kind: MoveKind::Approach,
            });
        }

        fn z_mm(&self) -> f64 {
            f64::from(self.robot.tool_position().z_mm)
        }
    }

    #[test]
    fn the_bridge_arms_at_the_start_and_notes_it() {
        let mut cell = Cell::new();
        cell.bridge.start(cell.now, &mut cell.link);
        cell.transmit();
        assert_eq!(cell.resets_sent, 1, "RESET goes out at the start");
        cell.run(500);
        assert_eq!(cell.armed_notes, 1);
        assert!(cell.link.is_armed());
        // Notes wait in the bridge until drained, and `has_notes` says whether one does.
        assert!(!cell.bridge.has_notes(), "drained");
        for _ in 0..100 {
            cell.step();
            if cell.bridge.has_notes() {
                break;
            }
        }
        assert!(cell.bridge.has_notes(), "robot states arrive as notes");
        assert!(cell.bridge.poll_note().is_some());
        while cell.bridge.poll_note().is_some() {}
        assert!(!cell.bridge.has_notes());
    }

    #[test]
    fn a_stop_clears_waiting_moves_and_a_second_stop_during_the_re_arm_is_not_sent() {
        let mut cell = Cell::new();
        cell.bridge.start(cell.now, &mut cell.link);
        cell.run(500);
        cell.request(RobotRequest::Stop);
        assert_eq!(cell.stops_sent, 1);
        assert_eq!(cell.link.latched(), Some(&FanucFault::StopRequested));
        // A move after the stop re-arms the link first and waits for it.
        cell.move_down(1, 1.0);
        assert!(cell.bridge.has_queued());
        assert_eq!(cell.resets_sent, 2);
        // A stop while that RESET is under way drops the waiting move and sends nothing: a second
        // stop would race a second RESET.
        cell.request(RobotRequest::Stop);
        assert!(!cell.bridge.has_queued());
        assert_eq!(cell.stops_sent, 1);
        cell.run(500);
        assert_eq!(cell.armed_notes, 2);
        assert_eq!(cell.link.latched(), None);
        assert_eq!(
            cell.robot.moves_accepted(),
            0,
            "the dropped move never went out"
        );
        // Once armed, a stop is sent again.
        cell.request(RobotRequest::Stop);
        assert_eq!(cell.stops_sent, 2);
    }

    #[test]
    fn moves_wait_for_the_link_in_order_and_at_most_eight_are_held() {
        let mut cell = Cell::new();
        // Not armed yet: the first move arms the link and waits; the next ones queue behind it,
        // up to the bound.
        for seq in 1..=10 {
            cell.move_down(seq, 0.1 * f64::from(seq));
        }
        assert_eq!(
            cell.bridge.queued.len(),
            QUEUED_MAX,
            "the bound holds at once"
        );
        let mut reached = Vec::new();
        for _ in 0..200 {
            cell.run(50);
            let z = cell.z_mm();
            if reached.last() != Some(&z) && !cell.robot.in_motion() {
                reached.push(z);
            }
        }
        assert!(!cell.bridge.has_queued());
        assert_eq!(
            cell.robot.moves_completed(),
            u64::try_from(QUEUED_MAX).unwrap()
        );
        // Each move went out once, in the order asked, and the probe ended at the eighth target.
        let expected_end = cell.start_mm[2] - 0.1 * QUEUED_MAX as f64;
        assert!(
            (cell.z_mm() - expected_end).abs() < 0.1,
            "{} mm",
            cell.z_mm()
        );
        assert!(
            reached.windows(2).all(|w| w[1] < w[0]),
            "the targets were reached in order: {reached:?}"
        );
    }

    #[test]
    fn each_move_in_flight_keeps_its_controller_seq() {
        let mut cell = Cell::new();
        cell.bridge.start(cell.now, &mut cell.link);
        cell.run(500);
        // Two moves at once (the link allows two in flight): each completion must reach the
        // session under the controller's own seq.
        cell.move_down(101, 1.0);
        cell.move_down(102, 2.0);
        assert!(!cell.bridge.has_queued(), "both went out");
        cell.run(2000);
        assert_eq!(cell.robot.moves_completed(), 2);
        let last = cell.robot.done_seq();
        assert_eq!(cell.bridge.controller_seq(last), Some(102));
        assert_eq!(cell.bridge.controller_seq(last - 1), Some(101));
    }

    #[test]
    fn the_notes_between_drains_are_bounded() {
        let mut cell = Cell::new();
        // 60 s of robot states (about 41 Hz) pumped without draining the notes.
        for _ in 0..60_000 {
            cell.step();
        }
        let notes = std::iter::from_fn(|| cell.bridge.poll_note()).count();
        assert_eq!(notes, NOTES_MAX);
    }

    #[test]
    fn a_note_is_recorded_as_its_kind_and_text() {
        let note = |n: GlueNote| serde_json::to_value(&n).unwrap();
        assert_eq!(
            note(GlueNote::RobotInfo {
                event: RobotInfo::Armed
            }),
            serde_json::json!({"robot_info": {"what": "armed"}})
        );
        assert_eq!(
            note(GlueNote::RobotInfo {
                event: RobotInfo::Link(FanucEvent::Armed)
            }),
            serde_json::json!({"robot_info": {"what": "Armed"}})
        );
        assert_eq!(
            note(GlueNote::SensorWarning {
                fault: NetftFault::Malformed { len_bytes: 10 }
            }),
            serde_json::json!({"sensor_warning": {"what": "Malformed { len_bytes: 10 }"}})
        );
    }
}
