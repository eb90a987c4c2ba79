//! Inputs found by the `controller` fuzz target (`fuzz/fuzz_targets/controller.rs`), replayed as
//! named tests.
//!
//! fuzz/artifacts/controller/crash-80b7d2612ba905558740bdfbc3003d0572a5e1a8 was a driver that
//! overslept its deadlines by a minute: the trial "finished" at 66 s against a bound of 15.75 s. The
//! controller cannot act before it is called, so that is the driver's fault, not the controller's
//! (the target now delivers every deadline first, as the run-loop contract asks, and checks the time
//! bound only then). What the controller must still do for such a driver — end at its first call
//! after the deadline, safely, with a retract, and never emit after `Finished` — is pinned here.

use palpate_controller::{
    Command, Config, Controller, EndReason, Event, Input, Mode, MoveKind, Output, Timestamp,
};

fn drain(c: &mut Controller) -> Vec<Output> {
    std::iter::from_fn(|| c.poll()).collect()
}

#[test]
fn a_driver_that_oversleeps_gets_a_deadline_ending_and_a_retract_at_its_first_call() {
    let mut cfg = Config::default();
    cfg.limits.max_trial_s = 1.0;
    let start_z = cfg.geometry.start_mm[2];
    let mut c = Controller::new(
        cfg,
        Mode::Autonomous {
            threshold_kpa: 45.0,
            surface_z_mm: None,
        },
        Timestamp::from_ms(0),
    )
    .expect("valid config");
    let first = drain(&mut c);
    let Some(Output::Command(Command::MoveTo { seq, .. })) = first
        .iter()
        .find(|o| matches!(o, Output::Command(Command::MoveTo { .. })))
        .cloned()
    else {
        panic!("no first move: {first:?}");
    };
    // The driver sleeps 66 s, far past every deadline, then reports the first move done.
    let late = Timestamp::from_ms(66_000);
    c.handle(late, Input::MoveDone { seq });
    let out = drain(&mut c);
    let ending = out.iter().find_map(|o| match o {
        Output::Event(Event::Ending { t, reason }) => Some((*t, reason.clone())),
        _ => None,
    });
    let (t, reason) = ending.unwrap_or_else(|| panic!("no ending: {out:?}"));
    assert_eq!(
        t, late,
        "the ending is at the first call after the deadline"
    );
    assert!(
        matches!(
            reason,
            EndReason::SensorStale { .. } | EndReason::MaxDuration | EndReason::RobotTimeout { .. }
        ),
        "{reason:?}"
    );
    let retract = out.iter().find_map(|o| match o {
        Output::Command(Command::MoveTo {
            seq,
            target_mm,
            kind: MoveKind::Retract,
            ..
        }) => Some((*seq, *target_mm)),
        _ => None,
    });
    let (retract_seq, target_mm) = retract.unwrap_or_else(|| panic!("no retract: {out:?}"));
    assert!(
        target_mm[2] >= start_z,
        "the retract goes up: {target_mm:?}"
    );
    c.handle(
        Timestamp::from_ms(66_100),
        Input::MoveDone { seq: retract_seq },
    );
    let out = drain(&mut c);
    assert!(matches!(out.last(), Some(Output::Finished(_))), "{out:?}");
    // Nothing after Finished, whatever comes in.
    c.handle(
        Timestamp::from_ms(70_000),
        Input::Force {
            sample_time: Timestamp::from_ms(70_000),
            fz_n: f64::NAN,
        },
    );
    c.handle_timeout(Timestamp::from_ms(80_000));
    assert!(c.poll().is_none());
    assert!(c.poll_timeout().is_none());
}
