//! A pure PC-link + robot pair in virtual time (no sockets, no tokio): the two state machines joined
//! by two fixed-delay byte pipes and stepped to the earliest deadline. For deterministic tests and
//! for a virtual-time world that drives the link itself.

use std::collections::VecDeque;
use std::time::Duration;

use adapters::fanuc::link::{Event, Link, LinkConfig, Port};
use adapters::fanuc::wire::{Decoder, Frame};

use crate::robot::faults::FaultKnobs;
use crate::robot::model::{Output, RobotConfig, RobotModel};

/// Most steps one [`Pair::run_until`] call takes (each step handles at least one deadline).
const STEPS_MAX: usize = 1_000_000;

/// The link and the robot, wired together. Fields are public so tests can poke either side.
#[derive(Debug, Clone)]
pub struct Pair {
    /// Current virtual time.
    pub now: Duration,
    /// The PC side.
    pub link: Link,
    /// The robot side.
    pub robot: RobotModel,
    /// One-way delay of each pipe.
    pub one_way: Duration,
    /// Every link event with its time.
    pub events: Vec<(Duration, Event)>,
    /// Every frame the link sent, with its time.
    pub sent: Vec<(Duration, Frame)>,
    /// Drop everything the robot sends (a dead robot).
    pub robot_mute: bool,
    /// Drop everything the PC sends (a dead PC).
    pub pc_mute: bool,
    to_robot: VecDeque<(Duration, Vec<u8>)>,
    to_pc: VecDeque<(Duration, Port, Vec<u8>)>,
    sent_decoder: Decoder,
}

impl Pair {
    /// A connected pair at time zero.
    pub fn new(
        robot_config: RobotConfig,
        knobs: FaultKnobs,
        link_config: LinkConfig,
        one_way: Duration,
    ) -> Self {
        let now = Duration::ZERO;
        let mut robot = RobotModel::new(robot_config, knobs, now);
        robot.connect(now, Port::Motion);
        robot.connect(now, Port::State);
        Self {
            now,
            link: Link::new(link_config, now),
            robot,
            one_way,
            events: Vec::new(),
            sent: Vec::new(),
            robot_mute: false,
            pc_mute: false,
            to_robot: VecDeque::new(),
            to_pc: VecDeque::new(),
            sent_decoder: Decoder::new(),
        }
    }

    /// Move pending outputs of both sides into the pipes and collect link events.
    pub fn drain(&mut self) {
        while let Some(bytes) = self.link.poll_transmit() {
            self.sent_decoder.feed(&bytes);
            while let Some(Ok(frame)) = self.sent_decoder.poll() {
                self.sent.push((self.now, frame));
            }
            if !self.pc_mute {
                self.to_robot.push_back((self.now + self.one_way, bytes));
            }
        }
        while let Some(out) = self.robot.poll_transmit() {
            match out {
                Output::Send { port, bytes } if !self.robot_mute => {
                    self.to_pc.push_back((self.now + self.one_way, port, bytes));
                }
                Output::Send { .. } => {}
                Output::Close { port } => self.link.handle_disconnect(self.now, port),
            }
        }
        while let Some(e) = self.link.poll_event() {
            self.events.push((self.now, e));
        }
    }

    /// Run both sides until `until` (absolute virtual time).
    pub fn run_until(&mut self, until: Duration) {
        self.drain();
        for _ in 0..STEPS_MAX {
            let robot_next = self.robot.next_deadline();
            let mut next = self
                .link
                .poll_timeout()
                .map_or(robot_next, |t| t.min(robot_next));
            if let Some((t, _)) = self.to_robot.front() {
                next = next.min(*t);
            }
            if let Some((t, _, _)) = self.to_pc.front() {
                next = next.min(*t);
            }
            let next = next.max(self.now);
            if next > until {
                break;
            }
            self.now = next;
            while self.to_robot.front().is_some_and(|(t, _)| *t <= self.now) {
                if let Some((_, bytes)) = self.to_robot.pop_front() {
                    self.robot.handle_bytes(self.now, Port::Motion, &bytes);
                }
            }
            while self.to_pc.front().is_some_and(|(t, _, _)| *t <= self.now) {
                if let Some((_, port, bytes)) = self.to_pc.pop_front() {
                    self.link.handle_bytes(self.now, port, &bytes);
                }
            }
            self.robot.advance(self.now);
            if self.link.poll_timeout().is_some_and(|t| self.now >= t) {
                self.link.handle_timeout(self.now);
            }
            self.drain();
        }
        self.now = self.now.max(until);
        self.robot.advance(self.now);
        self.drain();
    }

    /// Run both sides for `d`.
    pub fn run_for(&mut self, d: Duration) {
        self.run_until(self.now + d);
    }

    /// Time of the first [`Event::MoveDone`] for `seq`.
    pub fn done_at(&self, seq: i32) -> Option<Duration> {
        self.events
            .iter()
            .find(|(_, e)| matches!(e, Event::MoveDone { seq: s, .. } if *s == seq))
            .map(|(t, _)| *t)
    }
}
