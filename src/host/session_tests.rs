//! The session's tests: tare, frames, safety monitor and controller, driven by a small bench.

use super::*;
use controller::EndReason;

/// How the bench's robot answers the session's requests.
#[derive(Debug, Clone, Copy, Default)]
struct RobotBehaviour {
    /// Acknowledge every move as it arrives, as the R-J3iB's motion server does.
    accept: bool,
    /// A move takes its distance over its speed (at least 20 ms), not a flat 20 ms.
    timed: bool,
    /// Moves are accepted (if `accept`) but never completed.
    never_complete: bool,
    /// Refuse every move of this kind at once.
    refuse: Option<MoveKind>,
    /// The answer to the session's own retract.
    safety_retract: Answer,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
enum Answer {
    #[default]
    Complete,
    Refuse,
    Ignore,
}

/// A move in flight: where from, where to, when it started and ends.
#[derive(Debug, Clone, Copy)]
struct InFlight {
    seq: u32,
    from_mm: [f64; 3],
    target_mm: [f64; 3],
    start: Duration,
    done_at: Option<Duration>,
}

/// A minimal driver: a robot that completes every move 20 ms after it is sent (or as its
/// [`RobotBehaviour`] says), a tissue surface at z = 0 with F = k·d^1.5 along the normal, a
/// sensor at 1 kHz with a constant bias.
struct Bench {
    session: Session,
    now: Duration,
    position_mm: [f64; 3],
    wpr: Wpr,
    in_flight: Option<InFlight>,
    /// Moves accepted behind the one in flight, executed in order (as the robot's motion
    /// queue does): (seq, target, speed, whether it will complete).
    queued: VecDeque<(u32, [f64; 3], f64, bool)>,
    /// The moves the robot completed, in order.
    completed: Vec<u32>,
    bias: Wrench,
    robot: RobotBehaviour,
    /// From this time on the sensor sends nothing.
    sensor_silent_from: Option<Duration>,
    /// Call `on_timeout` every millisecond, not only at the deadline (a driver may wake early).
    wake_every_ms: bool,
    requests: Vec<(Duration, RobotRequest)>,
    events: Vec<SessionEvent>,
    iterations: usize,
    outcome: Option<SessionOutcome>,
    finished_at: Option<Duration>,
}

const K_N_PER_MM15: f64 = 0.02;

impl Bench {
    fn new(config: SessionConfig, mode: Mode, wpr: Wpr) -> Self {
        let bias = Wrench {
            force_n: [0.3, -0.2, 1.1],
            torque_nm: [0.001, 0.0, -0.002],
        };
        Self {
            session: Session::new(config, mode, Duration::ZERO).unwrap(),
            now: Duration::ZERO,
            position_mm: [0.0, 0.0, 30.0],
            wpr,
            in_flight: None,
            queued: VecDeque::new(),
            completed: Vec::new(),
            bias,
            robot: RobotBehaviour::default(),
            sensor_silent_from: None,
            wake_every_ms: false,
            requests: Vec::new(),
            events: Vec::new(),
            iterations: 0,
            outcome: None,
            finished_at: None,
        }
    }

    fn drain(&mut self) {
        while let Some(out) = self.session.poll() {
            match out {
                SessionOutput::Robot(request) => {
                    self.requests.push((self.now, request.clone()));
                    self.robot_request(request);
                }
                SessionOutput::Event(e) => {
                    if matches!(e, SessionEvent::Controller(Event::Iteration(_))) {
                        self.iterations += 1;
                    }
                    self.events.push(e);
                }
                SessionOutput::Finished(o) => {
                    self.outcome = Some(o);
                    self.finished_at = Some(self.now);
                }
            }
        }
    }

    fn robot_request(&mut self, request: RobotRequest) {
        let RobotRequest::Move {
            seq,
            target_mm,
            speed_mm_s,
            kind,
            ..
        } = request
        else {
            // A stop: the robot halts where it is and drops what it had queued.
            self.position_mm = self.position_now();
            self.in_flight = None;
            self.queued.clear();
            return;
        };
        let answer = if seq == SAFETY_RETRACT_SEQ {
            self.robot.safety_retract
        } else if self.robot.refuse == Some(kind) {
            Answer::Refuse
        } else {
            Answer::Complete
        };
        if answer == Answer::Refuse {
            self.session
                .on_move_rejected(self.now, seq, "refused by the bench".into());
            return;
        }
        if self.robot.accept {
            self.session.on_move_accepted(self.now, seq);
        }
        let completes = answer == Answer::Complete && !self.robot.never_complete;
        self.queued
            .push_back((seq, target_mm, speed_mm_s, completes));
        self.start_next();
    }

    /// Starts the next queued move from where the robot rests, unless one is in flight.
    fn start_next(&mut self) {
        if self.in_flight.is_some() {
            return;
        }
        let Some((seq, target_mm, speed_mm_s, completes)) = self.queued.pop_front() else {
            return;
        };
        let from_mm = self.position_mm;
        let distance_mm = (0..3)
            .map(|i| (target_mm[i] - from_mm[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let travel = if self.robot.timed && speed_mm_s > 0.0 {
            Duration::from_secs_f64(distance_mm / speed_mm_s).max(Duration::from_millis(20))
        } else {
            Duration::from_millis(20)
        };
        let done_at = completes.then(|| self.now + travel);
        self.in_flight = Some(InFlight {
            seq,
            from_mm,
            target_mm,
            start: self.now,
            done_at,
        });
    }

    /// Where the tool is now: along the straight line of the move in flight.
    fn position_now(&self) -> [f64; 3] {
        let Some(m) = self.in_flight else {
            return self.position_mm;
        };
        let Some(done_at) = m.done_at else {
            return m.from_mm;
        };
        let total = (done_at - m.start).as_secs_f64();
        let part = ((self.now - m.start).as_secs_f64() / total).clamp(0.0, 1.0);
        std::array::from_fn(|i| m.from_mm[i] + (m.target_mm[i] - m.from_mm[i]) * part)
    }

    fn run(&mut self, until_s: f64) {
        self.run_until(until_s, |_| false);
    }

    /// Runs in 1 ms steps until the trial ends, the bench's clock reaches `until_s` or `stop`
    /// holds.
    fn run_until(&mut self, until_s: f64, stop: impl Fn(&Self) -> bool) {
        let mounting = self.session.config().mounting;
        let end = Duration::from_secs_f64(until_s);
        while self.now < end && self.outcome.is_none() && !stop(self) {
            self.now += Duration::from_millis(1);
            if let Some(m) = self.in_flight
                && m.done_at.is_some_and(|at| self.now >= at)
            {
                self.position_mm = m.target_mm;
                self.in_flight = None;
                self.completed.push(m.seq);
                self.session
                    .on_robot_state(self.now, m.target_mm, self.wpr, false);
                self.session.on_move_done(self.now, m.seq);
                self.drain();
                self.start_next();
            }
            if self.now.as_millis().is_multiple_of(24) {
                // The robot publishes its state at about 41 Hz, as the R-J3iB server does.
                let position = self.position_now();
                self.session
                    .on_robot_state(self.now, position, self.wpr, self.in_flight.is_some());
                self.drain();
            }
            if self.sensor_silent_from.is_none_or(|t| self.now < t) {
                let depth_mm = (-self.position_now()[2]).max(0.0);
                let normal_n = K_N_PER_MM15 * depth_mm.powf(1.5);
                let mut w = mounting.to_sensor([0.0, 0.0, normal_n], self.wpr);
                for i in 0..3 {
                    w.force_n[i] += self.bias.force_n[i];
                    w.torque_nm[i] += self.bias.torque_nm[i];
                }
                self.session.on_force(self.now, self.now, w);
                self.drain();
            }
            if self.wake_every_ms || self.session.poll_timeout().is_some_and(|t| t <= self.now) {
                self.session.on_timeout(self.now);
                self.drain();
            }
        }
    }

    /// The robot requests from `from` on, without their times.
    fn requests_from(&self, from: usize) -> Vec<&RobotRequest> {
        self.requests[from..].iter().map(|(_, r)| r).collect()
    }

    /// When the safety monitor latched, if it did.
    fn latched_at(&self) -> Option<Duration> {
        self.events.iter().find_map(|e| match e {
            SessionEvent::SafetyViolation { t_s, .. } => Some(Duration::from_secs_f64(*t_s)),
            _ => None,
        })
    }

    /// When the controller began its ending, and why.
    fn ending(&self) -> Option<(Duration, EndReason)> {
        self.events.iter().find_map(|e| match e {
            SessionEvent::Controller(Event::Ending { t, reason }) => {
                Some((duration(*t), reason.clone()))
            }
            _ => None,
        })
    }
}

#[test]
fn a_static_trial_runs_through_tare_frames_and_monitor_on_a_tilted_tool() {
    let tilted = Wpr {
        w_deg: 180.0,
        p_deg: 15.0,
        r_deg: 30.0,
    };
    let config = SessionConfig {
        tool_wpr: tilted,
        ..SessionConfig::default()
    };
    let mut bench = Bench::new(config, Mode::Static, tilted);
    bench.run(60.0);
    let outcome = bench.outcome.clone().expect("finished");
    assert_eq!(
        outcome.outcome.reason,
        EndReason::StaticComplete,
        "{outcome:?}"
    );
    assert_eq!(outcome.safety_violation, None);
    let tared = bench.events.iter().find_map(|e| match e {
        SessionEvent::Tared { bias, .. } => Some(*bias),
        _ => None,
    });
    let tared = tared.expect("tared");
    // The bias is the mean of the tare window, force and torque, and stays in use.
    assert!((tared.force_n[2] - 1.1).abs() < 1e-9, "{tared:?}");
    assert!((tared.torque_nm[2] + 0.002).abs() < 1e-12, "{tared:?}");
    assert_eq!(bench.session.bias(), tared);
    assert!(bench.session.controller().is_some(), "the controller ran");
    assert_eq!(bench.session.config().tool_wpr, tilted);
    // The static stiffness must come from the true normal force: the bias and the tilt removed.
    let static_force = bench.events.iter().find_map(|e| match e {
        SessionEvent::Controller(Event::StaticResult {
            force_n, depth_mm, ..
        }) => Some((*force_n, *depth_mm)),
        _ => None,
    });
    let (force_n, depth_mm) = static_force.expect("static result");
    // The depth is measured from the fitted surface; the bench's surface is at z = 0.
    let surface_z = outcome
        .outcome
        .summary
        .surface
        .as_ref()
        .expect("surface")
        .z_mm;
    let true_depth = depth_mm - surface_z;
    let expected = K_N_PER_MM15 * true_depth.powf(1.5);
    assert!(
        (force_n - expected).abs() < 1e-6,
        "measured {force_n} N, true {expected} N"
    );
}

#[test]
fn a_safety_limit_tighter_than_the_controller_stops_retracts_and_latches() {
    let mut config = SessionConfig::default();
    config.safety.depth_limit_mm = 3.0; // the controller wants 5 mm
    let mut bench = Bench::new(
        config,
        Mode::Static,
        Wpr {
            w_deg: 180.0,
            p_deg: 0.0,
            r_deg: 0.0,
        },
    );
    bench.run(60.0);
    let outcome = bench.outcome.clone().expect("finished");
    assert!(
        matches!(outcome.safety_violation, Some(Violation::TooDeep { .. })),
        "{:?}",
        outcome.safety_violation
    );
    assert!(
        matches!(outcome.outcome.reason, EndReason::RobotFault { .. }),
        "{:?}",
        outcome.outcome.reason
    );
    // Nothing deeper than 3 mm below the monitor's surface estimate was ever sent.
    let surface = bench
        .session
        .monitor()
        .surface_z_mm()
        .expect("surface felt");
    for (_, r) in &bench.requests {
        if let RobotRequest::Move { target_mm, .. } = r {
            assert!(
                surface - target_mm[2] <= 3.0 + 1e-9,
                "{target_mm:?} vs surface {surface}"
            );
        }
    }
    // A stop, then the session's own retract, and the probe ends up at the retract height.
    let stop = bench
        .requests
        .iter()
        .position(|(_, r)| *r == RobotRequest::Stop)
        .expect("a stop");
    assert!(matches!(
        bench.requests[stop + 1].1,
        RobotRequest::Move {
            seq: SAFETY_RETRACT_SEQ,
            ..
        }
    ));
    assert!((bench.position_mm[2] - bench.session.config().safety.retract_z_mm).abs() < 1e-9);
}

const DOWN: Wpr = Wpr {
    w_deg: 180.0,
    p_deg: 0.0,
    r_deg: 0.0,
};

/// A bench whose safety monitor allows 3 mm where the static indentation goes to 5 mm: the
/// monitor latches during the indentation.
fn tight_bench() -> Bench {
    let mut config = SessionConfig::default();
    config.safety.depth_limit_mm = 3.0;
    Bench::new(config, Mode::Static, DOWN)
}

#[test]
fn acknowledgements_reach_the_controller_so_its_watchdogs_tell_a_silent_robot_from_a_slow_one() {
    // A robot that never answers ends the trial on the controller's reply watchdog; one that
    // accepts each move and then never completes it, on the move timeout. Both come from the
    // moves the session forwards, so a lost acknowledgement shows as the wrong watchdog.
    let limits = controller::Limits::default();
    for accept in [false, true] {
        let mut bench = Bench::new(SessionConfig::default(), Mode::Static, DOWN);
        bench.robot.accept = accept;
        bench.robot.never_complete = true;
        bench.run(60.0);
        let (first_move_at, first) = bench.requests.first().cloned().expect("a first move");
        let RobotRequest::Move { seq, kind, .. } = first else {
            panic!("{first:?}")
        };
        assert_eq!(kind, MoveKind::ToStart);
        let (ended_at, reason) = bench.ending().expect("an ending");
        assert_eq!(reason, EndReason::RobotTimeout { seq }, "accept = {accept}");
        let waited_ms = (ended_at - first_move_at).as_secs_f64() * 1000.0;
        let expected_ms = if accept {
            limits.move_timeout_ms
        } else {
            limits.robot_reply_timeout_ms
        };
        assert!(
            (waited_ms - expected_ms).abs() <= 1.0,
            "accept = {accept}: ended {waited_ms} ms after the move, expected {expected_ms} ms"
        );
    }
}

#[test]
fn a_move_the_robot_refuses_ends_the_trial_with_its_reason_at_once() {
    let mut bench = Bench::new(SessionConfig::default(), Mode::Static, DOWN);
    bench.robot.refuse = Some(MoveKind::ToStart);
    bench.run(60.0);
    let (refused_at, first) = bench.requests.first().cloned().expect("a first move");
    let RobotRequest::Move { seq, .. } = first else {
        panic!("{first:?}")
    };
    let (ended_at, reason) = bench.ending().expect("an ending");
    assert_eq!(
        reason,
        EndReason::RobotRejected {
            seq,
            reason: "refused by the bench".into()
        }
    );
    assert_eq!(
        ended_at, refused_at,
        "the refusal ends the trial when it comes"
    );
    let outcome = bench.outcome.expect("finished");
    assert!(
        outcome.outcome.summary.retract_confirmed,
        "the retract was done"
    );
    assert_eq!(outcome.safety_violation, None);
}

#[test]
fn the_sessions_own_retract_is_awaited_until_the_robot_answers_or_its_time_is_up() {
    // After a latch the trial ends when the robot completes or refuses the session's retract;
    // a robot that does neither is given up on after the controller's reply and move timeouts.
    // The outcome reports a confirmed retract only when the robot completed it.
    let limits = controller::Limits::default();
    let give_up_ms = limits.robot_reply_timeout_ms + limits.move_timeout_ms;
    let cases = [
        (Answer::Complete, false),
        (Answer::Refuse, false),
        (Answer::Ignore, false),
        (Answer::Ignore, true),
    ];
    for (answer, wake_every_ms) in cases {
        let mut bench = tight_bench();
        bench.robot.safety_retract = answer;
        bench.wake_every_ms = wake_every_ms;
        bench.robot.timed = true;
        bench.robot.accept = true;
        bench.run(60.0);
        let latched_at = bench.latched_at().expect("the monitor latched");
        let outcome = bench.outcome.clone().expect("finished");
        let finished_at = bench.finished_at.expect("finished");
        assert!(
            matches!(outcome.safety_violation, Some(Violation::TooDeep { .. })),
            "{answer:?}: {:?}",
            outcome.safety_violation
        );
        let after_ms = (finished_at - latched_at).as_secs_f64() * 1000.0;
        match answer {
            Answer::Complete => {
                // Up from the indentation to the retract height at the retract speed.
                let speed = SessionConfig::default().controller.speeds.retract_mm_s;
                assert!(after_ms >= 20.0 / speed * 1000.0, "{after_ms} ms");
                assert!(after_ms < give_up_ms, "{after_ms} ms");
                let retract_z = bench.session.config().safety.retract_z_mm;
                assert!((bench.position_mm[2] - retract_z).abs() < 1e-9);
            }
            Answer::Refuse => assert!(after_ms <= 1.0, "{after_ms} ms"),
            Answer::Ignore => assert!(
                (after_ms - give_up_ms).abs() <= 1.0,
                "waking every ms: {wake_every_ms}: given up {after_ms} ms after the latch, \
                 expected {give_up_ms} ms"
            ),
        }
        assert_eq!(
            outcome.outcome.summary.retract_confirmed,
            answer == Answer::Complete,
            "{answer:?}"
        );
    }
}

#[test]
fn a_stop_the_controller_commands_reaches_the_robot_before_its_retract() {
    // A sensor fault during the indentation: the controller stops the move in flight and then
    // retracts; both reach the robot, in that order.
    let mut bench = Bench::new(SessionConfig::default(), Mode::Static, DOWN);
    bench.robot.timed = true;
    bench.robot.accept = true;
    bench.run_until(60.0, |b| {
        b.in_flight.is_some()
            && b.requests.last().is_some_and(|(_, r)| {
                matches!(
                    r,
                    RobotRequest::Move {
                        kind: MoveKind::StaticStep,
                        ..
                    }
                )
            })
    });
    assert!(bench.outcome.is_none(), "still indenting");
    let before = bench.requests.len();
    bench
        .session
        .on_sensor_fault(bench.now, "net f/t: Saturation".into());
    bench.drain();
    let after = bench.requests_from(before);
    assert!(
        matches!(
            after.as_slice(),
            [
                RobotRequest::Stop,
                RobotRequest::Move {
                    kind: MoveKind::Retract,
                    ..
                }
            ]
        ),
        "{after:?}"
    );
    bench.run(60.0);
    let outcome = bench.outcome.expect("finished");
    assert!(matches!(
        outcome.outcome.reason,
        EndReason::SensorFault { .. }
    ));
    assert!(outcome.outcome.summary.retract_confirmed);
    assert_eq!(outcome.safety_violation, None);
}

#[test]
fn a_violation_during_the_controllers_retract_lets_that_retract_go_on() {
    // The sensor falls silent during the indentation. The controller's own staleness bound is
    // the shorter here: it ends and retracts first. The monitor latches during that retract;
    // stopping the robot then would halt it in the tissue, so the session only queues its own
    // retract behind the controller's.
    let mut config = SessionConfig::default();
    config.safety.sensor_stale_ms = 3.0 * config.controller.limits.sensor_stale_ms;
    let mut bench = Bench::new(config, Mode::Static, DOWN);
    bench.robot.timed = true;
    bench.robot.accept = true;
    bench.run_until(60.0, |b| {
        b.requests.last().is_some_and(|(_, r)| {
            matches!(
                r,
                RobotRequest::Move {
                    kind: MoveKind::StaticStep,
                    ..
                }
            )
        })
    });
    bench.sensor_silent_from = Some(bench.now);
    bench.run(60.0);
    let outcome = bench.outcome.clone().expect("finished");
    assert!(
        matches!(outcome.outcome.reason, EndReason::SensorStale { .. }),
        "{:?}",
        outcome.outcome.reason
    );
    assert!(
        matches!(
            outcome.safety_violation,
            Some(Violation::SensorStale { .. })
        ),
        "{:?}",
        outcome.safety_violation
    );
    let retract = bench
        .requests
        .iter()
        .position(|(_, r)| {
            matches!(r, RobotRequest::Move { kind: MoveKind::Retract, seq, .. } if *seq != SAFETY_RETRACT_SEQ)
        })
        .expect("the controller's retract");
    let latched_at = bench.latched_at().expect("latched");
    assert!(
        bench.requests[retract].0 < latched_at,
        "the controller retracted first"
    );
    let after = bench.requests_from(retract + 1);
    assert!(
        matches!(
            after.as_slice(),
            [RobotRequest::Move {
                seq: SAFETY_RETRACT_SEQ,
                ..
            }]
        ),
        "no stop after the controller's retract: {after:?}"
    );
    // The robot finished the controller's retract, then the monitor's, and the outcome says
    // the retract was confirmed.
    let RobotRequest::Move { seq, .. } = bench.requests[retract].1 else {
        unreachable!()
    };
    assert_eq!(
        bench.completed[bench.completed.len() - 2..],
        [seq, SAFETY_RETRACT_SEQ]
    );
    let retract_z = bench.session.config().safety.retract_z_mm;
    assert!((bench.position_mm[2] - retract_z).abs() < 1e-9);
    assert!(outcome.outcome.summary.retract_confirmed);
}

/// An autonomous trial on the bench's tissue, with a threshold it reaches and a short
/// post-threshold window.
fn autonomous_bench() -> Bench {
    let mut config = SessionConfig::default();
    config.controller.autonomous.post_threshold_window_s = 2.0;
    let mode = Mode::Autonomous {
        threshold_kpa: 1.0,
        surface_z_mm: None,
    };
    let mut bench = Bench::new(config, mode, DOWN);
    bench.robot.timed = true;
    bench.robot.accept = true;
    bench
}

#[test]
fn a_completed_palpation_ends_without_a_violation_though_its_retract_outlasts_the_iteration_budget()
{
    // The loop's end stops the monitor's overrun watch: the retract after the last iteration
    // takes seconds, far beyond the gap allowed between iterations.
    let mut bench = autonomous_bench();
    bench.run(120.0);
    let outcome = bench.outcome.clone().expect("finished");
    assert_eq!(outcome.outcome.reason, EndReason::Completed, "{outcome:?}");
    assert_eq!(outcome.safety_violation, None);
    assert!(outcome.outcome.summary.retract_confirmed);
    assert!(bench.iterations > 10, "{} iterations", bench.iterations);
    let (ended_at, _) = bench.ending().expect("an ending");
    let gap_ms = (bench.finished_at.expect("finished") - ended_at).as_secs_f64() * 1000.0;
    assert!(
        gap_ms > 2.0 * bench.session.config().safety.iteration_gap_ms_max,
        "the retract took {gap_ms} ms"
    );
}

#[test]
fn iterations_longer_than_the_monitor_allows_are_stopped_at_the_first_overrun() {
    // The monitor is configured apart from the controller: a controller set to 500 ms
    // iterations, against the monitor's 360 ms, is stopped once the first gap after an
    // iteration passes 360 ms, and the trial ends with a retract.
    let mut bench = autonomous_bench();
    let mut config = bench.session.config().clone();
    config.controller.autonomous.iteration_ms = 500.0;
    bench.session = Session::new(config, bench.session.mode, Duration::ZERO).unwrap();
    bench.run(120.0);
    let outcome = bench.outcome.clone().expect("finished");
    let Some(Violation::IterationOverrun { gap_ms, limit_ms }) = outcome.safety_violation else {
        panic!("{outcome:?}")
    };
    assert!(gap_ms > limit_ms && gap_ms < limit_ms + 2.0, "{gap_ms} ms");
    assert_eq!(bench.iterations, 1, "stopped after the first iteration");
    let (ended_at, reason) = bench.ending().expect("an ending");
    assert!(matches!(reason, EndReason::RobotFault { .. }), "{reason:?}");
    assert_eq!(Some(ended_at), bench.latched_at());
    assert!(outcome.outcome.summary.retract_confirmed);
}

#[test]
fn a_driver_that_does_not_drain_loses_events_past_the_bound_but_no_request_or_ending() {
    let mut session = Session::new(SessionConfig::default(), Mode::Static, Duration::ZERO).unwrap();
    let event = || {
        SessionOutput::Event(SessionEvent::SafetyViolation {
            t_s: 0.0,
            violation: Violation::SensorFault,
        })
    };
    for _ in 0..OUTPUT_QUEUE_MAX + 10 {
        session.push(event());
    }
    session.push(SessionOutput::Robot(RobotRequest::Stop));
    session.push(event());
    let finished = SessionOutput::Finished(SessionOutcome {
        outcome: Outcome {
            reason: EndReason::StaticComplete,
            summary: controller::Summary::default(),
        },
        safety_violation: None,
        monitor_max_depth_mm: 0.0,
    });
    session.push(finished.clone());
    let outputs: Vec<SessionOutput> = std::iter::from_fn(|| session.poll()).collect();
    let events = outputs
        .iter()
        .filter(|o| matches!(o, SessionOutput::Event(_)))
        .count();
    assert_eq!(events, OUTPUT_QUEUE_MAX, "events are kept up to the bound");
    assert_eq!(outputs.len(), OUTPUT_QUEUE_MAX + 2);
    assert_eq!(
        outputs[OUTPUT_QUEUE_MAX],
        SessionOutput::Robot(RobotRequest::Stop)
    );
    assert_eq!(outputs[OUTPUT_QUEUE_MAX + 1], finished);
}

#[test]
fn the_tare_closes_on_time_when_samples_stop_and_early_wakeups_do_not_close_it() {
    // Samples for the first 100 ms of a 200 ms window, then none: the window still closes 200 ms
    // after the first sample, with the samples it got. Wake-ups before a deadline (a driver may
    // wake early) change nothing.
    let mut session = Session::new(SessionConfig::default(), Mode::Static, Duration::ZERO).unwrap();
    for t_ms in 1..=100 {
        assert!(feed_sample(&mut session, t_ms, 0.4).is_empty(), "{t_ms} ms");
    }
    let window_end = Duration::from_millis(201);
    assert_eq!(session.poll_timeout(), Some(window_end));
    for t_ms in 101..201 {
        session.on_timeout(Duration::from_millis(t_ms));
        assert!(session.poll().is_none(), "{t_ms} ms: still taring");
        assert!(session.controller().is_none(), "{t_ms} ms");
    }
    session.on_timeout(window_end);
    let tared = std::iter::from_fn(|| session.poll()).find_map(|o| match o {
        SessionOutput::Event(SessionEvent::Tared { t_s, bias, samples }) => {
            Some((t_s, bias, samples))
        }
        _ => None,
    });
    let (t_s, bias, samples) = tared.expect("tared at the window's end");
    assert_eq!((t_s, samples), (0.201, 100));
    assert!((bias.force_n[2] - 0.4).abs() < 1e-12, "{bias:?}");
    assert!(session.controller().is_some(), "the controller runs");
    // A sample the tare took has no normal force; the next one, tared, has.
    let w = Wrench {
        force_n: [0.0, 0.0, 0.4],
        torque_nm: [0.0; 3],
    };
    let mut taring = Session::new(SessionConfig::default(), Mode::Static, Duration::ZERO).unwrap();
    assert_eq!(taring.on_force(Duration::ZERO, Duration::ZERO, w), None);
    let after = window_end + Duration::from_millis(1);
    let normal_n = session
        .on_force(after, after, w)
        .expect("tared: a normal force");
    assert!(
        normal_n.abs() < 1e-9,
        "0.4 N minus its own bias: {normal_n}"
    );

    // A sensor that never streams: the session gives up 2 s after the window would have closed,
    // not before, and ends as a sensor fault before anything moved.
    let mut session = Session::new(SessionConfig::default(), Mode::Static, Duration::ZERO).unwrap();
    let give_up = Duration::from_millis(200) + TARE_SENSOR_WAIT;
    assert_eq!(session.poll_timeout(), Some(give_up));
    for t_ms in (0..give_up.as_millis() as u64).step_by(7) {
        session.on_timeout(Duration::from_millis(t_ms));
        assert!(session.poll().is_none(), "{t_ms} ms");
    }
    session.on_timeout(give_up);
    let outputs: Vec<SessionOutput> = std::iter::from_fn(|| session.poll()).collect();
    assert!(
        matches!(
            outputs.as_slice(),
            [SessionOutput::Finished(SessionOutcome {
                outcome: Outcome {
                    reason: EndReason::SensorFault { .. },
                    ..
                },
                ..
            })]
        ),
        "{outputs:?}"
    );
}

/// A wrench of `fz_n` along the sensor's z, at `t_ms`, fed to `session`; returns its outputs.
fn feed_sample(session: &mut Session, t_ms: u64, fz_n: f64) -> Vec<SessionOutput> {
    let now = Duration::from_millis(t_ms);
    let w = Wrench {
        force_n: [0.0, 0.0, fz_n],
        torque_nm: [0.0; 3],
    };
    session.on_force(now, now, w);
    if session.poll_timeout().is_some_and(|t| t <= now) {
        session.on_timeout(now);
    }
    std::iter::from_fn(|| session.poll()).collect()
}

#[test]
fn a_config_is_checked_for_its_mode_without_a_session() {
    let config = SessionConfig::default();
    assert_eq!(config.validate(Mode::Static), Ok(()));
    let bad_threshold = Mode::Autonomous {
        threshold_kpa: -1.0,
        surface_z_mm: None,
    };
    assert!(matches!(
        config.validate(bad_threshold),
        Err(SessionError::Controller(_))
    ));
    let long_tare = SessionConfig {
        tare_ms: 20_000.0,
        ..SessionConfig::default()
    };
    assert_eq!(
        long_tare.validate(Mode::Static),
        Err(SessionError::TareWindow { value: 20_000.0 })
    );
    // `Session::new` refuses exactly what `validate` refuses.
    assert!(Session::new(long_tare, Mode::Static, Duration::ZERO).is_err());
    assert!(Session::new(config, bad_threshold, Duration::ZERO).is_err());
}

#[test]
fn a_fault_during_the_tare_ends_the_trial_before_anything_moves() {
    // An operator interrupt (a robot fault), a robot link fault and a sensor fault, each 50 ms
    // into the 200 ms tare: the session ends at once, with that reason, without a single robot
    // request, and stays ended while samples keep coming.
    type Inject = fn(&mut Session, Duration);
    let cases: [(&str, Inject); 3] = [
        ("interrupt", |s, now| {
            s.on_robot_fault(now, "operator interrupt".into())
        }),
        ("link", |s, now| {
            s.on_robot_fault(now, "robot link: lost".into())
        }),
        ("sensor", |s, now| {
            s.on_sensor_fault(now, "net f/t: Saturation".into())
        }),
    ];
    for (name, inject) in cases {
        let mut session =
            Session::new(SessionConfig::default(), Mode::Static, Duration::ZERO).unwrap();
        let mut outputs = Vec::new();
        for t_ms in 1..50 {
            outputs.extend(feed_sample(&mut session, t_ms, 0.1));
        }
        assert!(session.controller().is_none(), "{name}: still taring");
        inject(&mut session, Duration::from_millis(50));
        outputs.extend(std::iter::from_fn(|| session.poll()));
        for t_ms in 51..2000 {
            outputs.extend(feed_sample(&mut session, t_ms, 0.1));
        }
        assert!(session.is_finished(), "{name}");
        assert_eq!(
            session.poll_timeout(),
            None,
            "{name}: no deadline after the end"
        );
        assert!(
            session.controller().is_none(),
            "{name}: the controller never ran"
        );
        assert!(
            !outputs.iter().any(|o| matches!(o, SessionOutput::Robot(_))),
            "{name}: a robot request after a fault in the tare: {outputs:?}"
        );
        let finished: Vec<&SessionOutcome> = outputs
            .iter()
            .filter_map(|o| match o {
                SessionOutput::Finished(f) => Some(f),
                _ => None,
            })
            .collect();
        assert_eq!(finished.len(), 1, "{name}: {outputs:?}");
        let reason = &finished[0].outcome.reason;
        let ok = match name {
            "sensor" => {
                matches!(reason, EndReason::SensorFault { reason } if reason.contains("Saturation"))
            }
            "interrupt" => {
                matches!(reason, EndReason::RobotFault { reason } if reason == "operator interrupt")
            }
            _ => matches!(reason, EndReason::RobotFault { reason } if reason.contains("lost")),
        };
        assert!(ok, "{name}: {reason:?}");
        assert_eq!(finished[0].safety_violation, None);
    }
}

#[test]
fn bad_session_config_is_refused_with_the_field() {
    let config = SessionConfig {
        tare_ms: -1.0,
        ..SessionConfig::default()
    };
    assert_eq!(
        Session::new(config, Mode::Static, Duration::ZERO).unwrap_err(),
        SessionError::TareWindow { value: -1.0 }
    );
    let mut config = SessionConfig::default();
    config.safety.force_limit_n = 0.0;
    assert!(matches!(
        Session::new(config, Mode::Static, Duration::ZERO),
        Err(SessionError::Safety(SafetyLimitsError {
            field: "force_limit_n",
            ..
        }))
    ));
}
