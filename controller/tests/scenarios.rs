//! Scenario tests: each ending with its own reason, the run-loop contract, and the behaviour of the literal
//! algorithm (steps per iteration depend on robot timing; predicted-force feedback keeps the probe shallow).

mod common;

use common::{SampleFault, World, run};
use palpate_controller::{
    ArFeedback, Command, Config, Controller, EndReason, Event, Input, Mode, MoveKind, Output,
    Timestamp, Warning,
};

fn cfg() -> Config {
    let mut c = Config::default();
    c.geometry.start_mm = [0.0, 0.0, 1.0];
    c.contact.approach_step_mm = 0.25;
    c.limits.max_trial_s = 8.0;
    c.autonomous.post_threshold_window_s = 2.0;
    c
}

fn e_to_k(e_kpa: f64) -> f64 {
    4.0 / 3.0 * (e_kpa / 1000.0) / 0.75 * 2.0
}

fn reason(trace: &common::Trace) -> EndReason {
    match trace.outcome() {
        Some(o) => o.reason,
        None => panic!("no outcome; violations {:?}", trace.violations),
    }
}

const AUTO: Mode = Mode::Autonomous {
    threshold_kpa: 1e6,
    surface_z_mm: None,
};

#[test]
fn force_limit_ends_at_once() {
    let w = World {
        k_n_per_mm15: e_to_k(3000.0),
        ..World::default()
    };
    let mut c = cfg();
    c.ar.c = 0.1;
    let t = run(c.clone(), AUTO, &w);
    assert!(
        matches!(reason(&t), EndReason::ForceLimit { force_n } if force_n > 5.0),
        "{:?}",
        reason(&t)
    );
    assert!(common::check_trace(&c, AUTO, &t).is_ok());
}

#[test]
fn stale_sensor_ends() {
    let w = World {
        sensor_period_ms: 250,
        ..World::default()
    };
    let t = run(cfg(), AUTO, &w);
    assert!(
        matches!(reason(&t), EndReason::SensorStale { .. }),
        "{:?}",
        reason(&t)
    );
}

#[test]
fn non_finite_force_is_a_sensor_fault_and_never_reaches_the_model() {
    for bad in [SampleFault::Nan, SampleFault::PosInf, SampleFault::NegInf] {
        let mut faults = vec![SampleFault::None; 400];
        faults.push(bad);
        let w = World {
            faults,
            ..World::default()
        };
        let t = run(cfg(), AUTO, &w);
        assert!(
            matches!(reason(&t), EndReason::SensorFault { .. }),
            "{bad:?}: {:?}",
            reason(&t)
        );
        for (_, e) in t.events() {
            if let Event::Iteration(r) = e {
                assert!(r.force_n.is_finite() && r.predicted_force_n.is_finite());
                assert!(r.stiffness_kpa.is_none_or(f64::is_finite));
            }
        }
    }
}

#[test]
fn contact_not_found_and_floor() {
    let w = World {
        surface_z_mm: -50.0,
        ..World::default()
    };
    let mut c = cfg();
    c.geometry.z_floor_mm = -100.0;
    c.contact.max_approach_mm = 5.0;
    let t = run(c.clone(), AUTO, &w);
    assert!(
        matches!(reason(&t), EndReason::ContactNotFound { travelled_mm } if (travelled_mm - 5.0).abs() < 1e-9)
    );
    c.geometry.z_floor_mm = -2.0;
    c.contact.max_approach_mm = 30.0;
    let t = run(c, AUTO, &w);
    assert!(
        matches!(reason(&t), EndReason::FloorReached { z_mm } if z_mm < -2.0),
        "{:?}",
        reason(&t)
    );
    assert!(t.moves().iter().all(|(_, p, _)| p[2] >= -2.0));
}

fn drain(c: &mut Controller) -> Vec<Output> {
    core::iter::from_fn(|| c.poll()).collect()
}

#[test]
fn robot_rejection_and_timeout_end_with_a_retract() {
    let mut c = match Controller::new(cfg(), AUTO, Timestamp::ZERO) {
        Ok(c) => c,
        Err(e) => panic!("{e}"),
    };
    let first = drain(&mut c);
    assert!(matches!(
        first.last(),
        Some(Output::Command(Command::MoveTo {
            seq: 1,
            kind: MoveKind::ToStart,
            ..
        }))
    ));
    c.handle(
        Timestamp::from_ms(5),
        Input::MoveRejected {
            seq: 1,
            reason: "not armed".into(),
        },
    );
    let out = drain(&mut c);
    assert!(out.iter().any(|o| matches!(
        o,
        Output::Event(Event::Ending {
            reason: EndReason::RobotRejected { seq: 1, .. },
            ..
        })
    )));
    let retract = out.iter().find_map(|o| match o {
        Output::Command(Command::MoveTo {
            seq,
            kind: MoveKind::Retract,
            target_mm,
            ..
        }) => Some((*seq, *target_mm)),
        _ => None,
    });
    let Some((seq, target)) = retract else {
        panic!("no retract in {out:?}")
    };
    assert!(target[2] >= 1.0);
    c.handle(Timestamp::from_ms(50), Input::MoveDone { seq });
    let out = drain(&mut c);
    assert!(
        matches!(out.last(), Some(Output::Finished(o)) if matches!(o.reason, EndReason::RobotRejected { .. }) && o.summary.retract_confirmed)
    );
    assert_eq!(c.poll_timeout(), None);
    // After Finished nothing moves.
    c.handle(
        Timestamp::from_ms(60),
        Input::Force {
            sample_time: Timestamp::from_ms(60),
            fz_n: 9.0,
        },
    );
    assert!(drain(&mut c).is_empty());

    // A robot that never answers: the reply timeout ends the trial; the unanswered retract finishes it.
    let mut c = match Controller::new(cfg(), AUTO, Timestamp::ZERO) {
        Ok(c) => c,
        Err(e) => panic!("{e}"),
    };
    drain(&mut c);
    let mut reasons = Vec::new();
    for i in 0..100u64 {
        // The sensor keeps streaming every 50 ms; the robot says nothing.
        let t = Timestamp::from_ms(i * 50);
        c.handle(
            t,
            Input::Force {
                sample_time: t,
                fz_n: 0.0,
            },
        );
        c.handle_timeout(t);
        for o in drain(&mut c) {
            if let Output::Finished(o) = o {
                reasons.push(o.reason.clone());
                assert!(!o.summary.retract_confirmed);
            }
        }
    }
    assert!(
        matches!(reasons.as_slice(), [EndReason::RobotTimeout { seq: 1 }]),
        "{reasons:?}"
    );
}

#[test]
fn early_timeout_is_a_no_op() {
    let mut c = match Controller::new(cfg(), AUTO, Timestamp::ZERO) {
        Ok(c) => c,
        Err(e) => panic!("{e}"),
    };
    drain(&mut c);
    let deadline = c.poll_timeout();
    let Some(d) = deadline else {
        panic!("no deadline")
    };
    c.handle_timeout(Timestamp::from_nanos(d.as_nanos() - 1));
    c.handle_timeout(Timestamp::from_nanos(d.as_nanos() - 1));
    assert!(drain(&mut c).is_empty());
    assert_eq!(c.poll_timeout(), deadline);
    assert_eq!(c.phase(), palpate_controller::Phase::MovingToStart);
}

#[test]
fn robot_state_beyond_the_floor_ends_the_trial() {
    let mut c = match Controller::new(cfg(), AUTO, Timestamp::ZERO) {
        Ok(c) => c,
        Err(e) => panic!("{e}"),
    };
    drain(&mut c);
    c.handle(
        Timestamp::from_ms(1),
        Input::RobotState {
            position_mm: [0.0, 0.0, -11.0],
            in_motion: true,
        },
    );
    let out = drain(&mut c);
    assert!(out.iter().any(|o| matches!(
        o,
        Output::Event(Event::Ending {
            reason: EndReason::DepthLimit { .. },
            ..
        })
    )));
    assert!(
        out.iter()
            .any(|o| matches!(o, Output::Command(Command::Stop)))
    );
}

/// Run the literal loop (c = 0, no noise) on 20 kPa tissue with a given robot delay; return (mean steps per
/// iteration, max depth, iterations).
fn literal(delay_ms: u64, feedback: ArFeedback, noise_sigma_n: f64) -> (f64, f64, u32) {
    let w = World {
        k_n_per_mm15: e_to_k(20.0),
        move_delays_ms: vec![delay_ms],
        ..World::default()
    };
    let mut c = cfg();
    c.autonomous.ar_feedback = feedback;
    c.ar.noise_sigma_n = noise_sigma_n;
    c.ar.seed = 1;
    c.limits.max_trial_s = 20.0;
    let t = run(c.clone(), AUTO, &w);
    assert!(common::check_trace(&c, AUTO, &t).is_ok());
    let o = t.outcome().unwrap_or_else(|| panic!("no outcome"));
    assert_eq!(o.reason, EndReason::MaxDuration);
    (
        o.summary.steps_per_iteration.mean,
        o.summary.max_depth_mm,
        o.summary.iterations,
    )
}

#[test]
fn steps_per_iteration_depend_on_robot_timing() {
    // Noise-free literal loop: the reactive prediction 1.706·F − 0.721·F ≈ 0.985·F is within 0.01 N of a steady
    // F below 0.67 N, so with a robot that finishes a step inside one iteration the probe parks after a few
    // iterations. A robot slower than the iteration (130 ms > 120 ms) never lets the force settle at an iteration
    // end, and the probe limit-cycles with about one step per iteration.
    let mut parked = Vec::new();
    for delay in [10, 50, 130] {
        let r = literal(delay, ArFeedback::Measured, 0.0);
        eprintln!("sigma 0: robot delay {delay} ms: {r:?} (mean steps, max depth mm, iterations)");
        parked.push(r.0);
    }
    assert!(parked[0] < 0.2 && parked[1] < 0.2, "{parked:?}");
    assert!(parked[2] > 0.5 && parked[2] <= 1.0, "{parked:?}");
    // With innovation noise σ = 0.02 N the target keeps moving and the steps fill the budget.
    let fast = literal(10, ArFeedback::Measured, 0.02);
    let medium = literal(50, ArFeedback::Measured, 0.02);
    let slow = literal(130, ArFeedback::Measured, 0.02);
    eprintln!("sigma 0.02: robot delay 10 ms: {fast:?}; 50 ms: {medium:?}; 130 ms: {slow:?}");
    assert!(
        fast.0 > medium.0 && medium.0 > slow.0,
        "{fast:?} {medium:?} {slow:?}"
    );
    assert!(slow.0 <= 1.0, "{slow:?}");
}

#[test]
fn predicted_feedback_decays_and_keeps_the_probe_shallow() {
    let (_, measured_depth, _) = literal(30, ArFeedback::Measured, 0.0);
    let (_, predicted_depth, _) = literal(30, ArFeedback::Predicted, 0.0);
    eprintln!(
        "max depth: measured feedback {measured_depth} mm, predicted feedback {predicted_depth} mm"
    );
    // With c = 0 the free-running AR target decays toward 0 N, so the probe climbs back to the minimum depth.
    let w = World {
        k_n_per_mm15: e_to_k(20.0),
        move_delays_ms: vec![30],
        ..World::default()
    };
    let mut c = cfg();
    c.autonomous.ar_feedback = ArFeedback::Predicted;
    c.limits.max_trial_s = 20.0;
    let t = run(c, AUTO, &w);
    let last = t.events().into_iter().rev().find_map(|(_, e)| match e {
        Event::Iteration(r) => Some(r),
        _ => None,
    });
    let Some(last) = last else {
        panic!("no iterations")
    };
    assert!(last.predicted_force_n.abs() < 0.01, "{last:?}");
    assert!(last.depth_mm <= 0.25 + 1e-9, "{last:?}");
}

#[test]
fn depth_limit_holds_and_is_reported() {
    // Soft tissue and a large constant: the AR target (66.7·c ≈ 3.3 N) is never reachable within 6 mm.
    let w = World {
        k_n_per_mm15: e_to_k(5.0),
        move_delays_ms: vec![10],
        ..World::default()
    };
    let mut c = cfg();
    c.ar.c = 0.05;
    c.limits.max_trial_s = 10.0;
    let t = run(c.clone(), AUTO, &w);
    assert!(common::check_trace(&c, AUTO, &t).is_ok());
    let o = t.outcome().unwrap_or_else(|| panic!("no outcome"));
    // The limit is measured from the higher of the detected contact and the surface estimate (on
    // this soft tissue the estimate is about 1 mm above the contact): the probe goes to within one
    // step of 6 mm below it, never beyond.
    let contact_z = o
        .summary
        .contact_z_mm
        .unwrap_or_else(|| panic!("no contact"));
    let reference = o
        .summary
        .surface
        .map_or(contact_z, |s| s.z_mm.max(contact_z));
    let deepest = reference - contact_z + o.summary.max_depth_mm;
    assert!(
        deepest <= 6.0 + 1e-9 && deepest > 6.0 - c.autonomous.step_mm,
        "{deepest} below the reference (max depth {} below contact)",
        o.summary.max_depth_mm
    );
    assert!(o.summary.limited_steps > 0);
    assert!(t.events().iter().any(|(_, e)| matches!(
        e,
        Event::Warning {
            warning: Warning::DepthLimitHeld { .. },
            ..
        }
    )));
}

#[test]
fn threshold_window_and_summary() {
    let w = World {
        k_n_per_mm15: e_to_k(20.0),
        move_delays_ms: vec![30],
        ..World::default()
    };
    let c = cfg();
    let mode = Mode::Autonomous {
        threshold_kpa: 20.0,
        surface_z_mm: None,
    };
    let t = run(c.clone(), mode, &w);
    assert!(common::check_trace(&c, mode, &t).is_ok());
    let o = t.outcome().unwrap_or_else(|| panic!("no outcome"));
    assert_eq!(o.reason, EndReason::Completed);
    let th = o
        .summary
        .threshold_reached_at
        .unwrap_or_else(|| panic!("threshold not reached"));
    assert!(
        (o.summary.duration_s - th.as_secs_f64() - 2.0).abs() < 0.2,
        "{:?}",
        o.summary
    );
    assert!(o.summary.window_samples >= 15);
    assert!(o.summary.stiffness_mean_kpa.is_some_and(|e| e > 20.0));
}
