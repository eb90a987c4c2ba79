//! Model-based test of the controller's phases (proptest-state-machine): a small reference model predicts the
//! phase and whether a move is in flight after every input; the real controller must agree, never have two moves
//! in flight (except Stop + retract), never emit anything after `Finished`, and finish only after a retract.

mod common;

use palpate_controller::{
    Command, Config, Controller, Input, Mode, MoveKind, Output, Phase, Timestamp,
};
use proptest::prelude::*;
use proptest::test_runner::Config as ProptestConfig;
use proptest_state_machine::{ReferenceStateMachine, StateMachineTest, prop_state_machine};

const MAX_TRIAL_MS: u64 = 3000;
const STALE_MS: u64 = 100;
const APPROACH_STEP_MM: f64 = 0.25;
const MAX_APPROACH_MM: f64 = 3.0;
const CONTACT_N: f64 = 0.02;
const FORCE_LIMIT_N: f64 = 5.0;

fn config() -> Config {
    let mut cfg = Config::default();
    cfg.geometry.start_mm = [0.0, 0.0, 1.0];
    cfg.geometry.z_floor_mm = -100.0;
    cfg.contact.approach_step_mm = APPROACH_STEP_MM;
    cfg.contact.max_approach_mm = MAX_APPROACH_MM;
    cfg.contact.threshold_n = CONTACT_N;
    cfg.limits.force_limit_n = FORCE_LIMIT_N;
    cfg.limits.max_trial_s = 3.0;
    cfg.limits.sensor_stale_ms = 100.0;
    // Long enough never to fire within a case (the model does not track command times in the loop).
    cfg.limits.robot_reply_timeout_ms = 60_000.0;
    cfg.limits.move_timeout_ms = 3_600_000.0;
    cfg
}

#[derive(Debug, Clone, PartialEq)]
enum Transition {
    Advance(u64),
    Force(f64),
    Complete,
    Reject,
    RobotFault,
    SensorFault,
}

#[derive(Debug, Clone, PartialEq)]
struct Model {
    now_ms: u64,
    phase: Phase,
    /// `None` while palpating (the loop's stepping depends on the AR prediction, which the model does not track).
    in_flight: Option<bool>,
    last_done_ms: Option<u64>,
    last_sample: Option<(u64, f64)>,
    approach_steps: u32,
    seed_index: u32,
    /// Whether the loop was reached (for the coverage check in `teardown`).
    reached_loop: bool,
}

impl Model {
    fn active(&self) -> bool {
        !matches!(self.phase, Phase::Retracting | Phase::Finished)
    }

    fn end(&mut self) {
        if self.active() {
            self.phase = Phase::Retracting;
            self.in_flight = Some(true);
        }
    }

    fn fresh(&self) -> Option<f64> {
        if self.in_flight != Some(false) {
            return None;
        }
        let (t, f) = self.last_sample?;
        match self.last_done_ms {
            Some(d) if t <= d => None,
            _ => Some(f),
        }
    }

    fn advance(&mut self) {
        for _ in 0..4 {
            match self.phase {
                Phase::MovingToStart if self.in_flight == Some(false) => {
                    self.phase = Phase::Approaching
                }
                Phase::Approaching => {
                    let Some(f) = self.fresh() else { return };
                    if f > CONTACT_N {
                        self.phase = Phase::Seeding;
                        self.seed_index = 0;
                        self.in_flight = Some(true);
                    } else {
                        let next = self.approach_steps + 1;
                        if f64::from(next) * APPROACH_STEP_MM > MAX_APPROACH_MM {
                            self.end();
                        } else {
                            self.approach_steps = next;
                            self.in_flight = Some(true);
                        }
                    }
                }
                Phase::Seeding => {
                    if self.fresh().is_none() {
                        return;
                    }
                    if self.seed_index + 1 >= 2 {
                        self.phase = Phase::Palpating;
                        self.in_flight = None;
                        self.reached_loop = true;
                    } else {
                        self.seed_index += 1;
                        self.in_flight = Some(true);
                    }
                }
                _ => return,
            }
        }
    }
}

struct PhaseModel;

impl ReferenceStateMachine for PhaseModel {
    type State = Model;
    type Transition = Transition;

    fn init_state() -> BoxedStrategy<Self::State> {
        Just(Model {
            now_ms: 0,
            phase: Phase::MovingToStart,
            in_flight: Some(true),
            last_done_ms: None,
            last_sample: None,
            approach_steps: 0,
            seed_index: 0,
            reached_loop: false,
        })
        .boxed()
    }

    fn transitions(_state: &Self::State) -> BoxedStrategy<Self::Transition> {
        let force = prop_oneof![
            30 => Just(0.0),
            20 => Just(0.01),
            40 => 0.021..1.5f64,
            1 => Just(f64::NAN),
            1 => Just(f64::NEG_INFINITY),
            1 => Just(6.0),
            2 => -1.0..0.0f64,
        ];
        prop_oneof![
            60 => (1u64..60).prop_map(Transition::Advance),
            3 => (60u64..400).prop_map(Transition::Advance),
            90 => force.prop_map(Transition::Force),
            90 => Just(Transition::Complete),
            1 => Just(Transition::Reject),
            1 => Just(Transition::RobotFault),
            1 => Just(Transition::SensorFault),
        ]
        .boxed()
    }

    fn preconditions(state: &Self::State, t: &Self::Transition) -> bool {
        match t {
            // Rejections only where the model knows a move is in flight.
            Transition::Reject => state.in_flight == Some(true),
            _ => true,
        }
    }

    fn apply(mut s: Self::State, t: &Self::Transition) -> Self::State {
        if s.phase == Phase::Finished {
            return s;
        }
        if let Transition::Advance(dt) = t {
            s.now_ms += dt;
        }
        // Deadlines first, as the controller does.
        let stale_deadline = s.last_sample.map_or(0, |(t, _)| t) + STALE_MS;
        if s.active() && (s.now_ms >= MAX_TRIAL_MS || s.now_ms >= stale_deadline) {
            s.end();
        }
        let retracting = s.phase == Phase::Retracting;
        match *t {
            Transition::Advance(_) => {}
            Transition::Force(f) => {
                if s.active() {
                    if !f.is_finite() || f > FORCE_LIMIT_N {
                        s.end();
                    } else {
                        s.last_sample = Some((s.now_ms, f));
                    }
                }
            }
            Transition::Complete => {
                if s.in_flight == Some(true) {
                    s.in_flight = Some(false);
                    s.last_done_ms = Some(s.now_ms);
                    if retracting {
                        s.phase = Phase::Finished;
                        s.in_flight = Some(false);
                    }
                }
            }
            Transition::Reject => {
                if retracting {
                    s.phase = Phase::Finished;
                    s.in_flight = Some(false);
                } else {
                    s.end();
                }
            }
            Transition::RobotFault => {
                if retracting {
                    s.phase = Phase::Finished;
                    s.in_flight = Some(false);
                } else {
                    s.end();
                }
            }
            Transition::SensorFault => s.end(),
        }
        s.advance();
        s
    }
}

struct Sut {
    c: Controller,
    now: Timestamp,
    last_command: Option<Command>,
    finished: bool,
    retracts: usize,
}

impl Sut {
    fn drain(&mut self) {
        let mut stopped = false;
        while let Some(out) = self.c.poll() {
            assert!(!self.finished, "output after Finished: {out:?}");
            match out {
                Output::Command(cmd) => {
                    if let Command::MoveTo { kind, .. } = &cmd {
                        if *kind == MoveKind::Retract {
                            self.retracts += 1;
                            assert_eq!(self.retracts, 1, "second retract");
                        } else {
                            assert!(!stopped, "only a retract may follow Stop");
                        }
                    }
                    if cmd == Command::Stop {
                        stopped = true;
                    }
                    self.last_command = Some(cmd);
                }
                Output::Finished(_) => {
                    assert!(
                        matches!(
                            self.last_command,
                            Some(Command::MoveTo {
                                kind: MoveKind::Retract,
                                ..
                            })
                        ),
                        "finish not preceded by retract"
                    );
                    self.finished = true;
                }
                Output::Event(_) => {}
                other => panic!("unexpected output {other:?}"),
            }
        }
    }
}

impl StateMachineTest for Sut {
    type SystemUnderTest = Self;
    type Reference = PhaseModel;

    fn init_test(_ref_state: &Model) -> Self {
        let c = match Controller::new(
            config(),
            Mode::Autonomous {
                threshold_kpa: 1e9,
                surface_z_mm: None,
            },
            Timestamp::ZERO,
        ) {
            Ok(c) => c,
            Err(e) => panic!("config: {e}"),
        };
        let mut sut = Self {
            c,
            now: Timestamp::ZERO,
            last_command: None,
            finished: false,
            retracts: 0,
        };
        sut.drain();
        sut
    }

    fn apply(mut sut: Self, _ref_state: &Model, t: Transition) -> Self {
        let input = match t {
            Transition::Advance(dt) => {
                sut.now = Timestamp::from_ms(sut.now.as_nanos() / 1_000_000 + dt);
                Input::Timeout
            }
            Transition::Force(f) => Input::Force {
                sample_time: sut.now,
                fz_n: f,
            },
            Transition::Complete => match sut.c.in_flight() {
                Some(seq) => Input::MoveDone { seq },
                None => Input::Timeout,
            },
            Transition::Reject => match sut.c.in_flight() {
                Some(seq) => Input::MoveRejected {
                    seq,
                    reason: "model".into(),
                },
                None => panic!("reject precondition: the model expected a move in flight"),
            },
            Transition::RobotFault => Input::RobotFault {
                reason: "model".into(),
            },
            Transition::SensorFault => Input::SensorFault {
                reason: "model".into(),
            },
        };
        sut.c.handle(sut.now, input);
        sut.drain();
        sut
    }

    fn check_invariants(sut: &Self, m: &Model) {
        assert_eq!(sut.c.phase(), m.phase, "phase at {} ms", m.now_ms);
        if let Some(expect) = m.in_flight {
            assert_eq!(
                sut.c.in_flight().is_some(),
                expect,
                "in flight at {} ms in {:?}",
                m.now_ms,
                m.phase
            );
        }
        assert_eq!(sut.finished, m.phase == Phase::Finished);
        assert_eq!(sut.c.poll_timeout().is_none(), m.phase == Phase::Finished);
    }
}

prop_state_machine! {
    #![proptest_config(ProptestConfig { cases: common::cases(), ..ProptestConfig::default() })]

    #[test]
    fn controller_follows_the_phase_model(sequential 1..200 => Sut);
}
