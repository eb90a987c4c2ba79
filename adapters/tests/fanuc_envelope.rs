//! The Cartesian envelope on its own: every face of the box and the floor are inclusive limits,
//! a target on a limit is allowed and one beyond it is refused, and `contains` states the same
//! position rules as `check`.

use palpate_adapters::fanuc::{Envelope, EnvelopeError, Pose};

fn at(x_mm: f32, y_mm: f32, z_mm: f32) -> Pose {
    Pose::new(x_mm, y_mm, z_mm, 180.0, 0.0, 0.0)
}

/// A move of zero length at a valid speed: only the position rules can refuse it.
fn position_check(envelope: &Envelope, target: &Pose) -> Result<(), EnvelopeError> {
    envelope.check(target, target, 10.0)
}

#[test]
fn a_target_on_the_floor_is_allowed_and_one_below_it_is_refused() {
    // The approach may end exactly on the floor (the layers' command floor is a target they all
    // allow), so the floor itself must pass every layer's check.
    let envelope = Envelope::default();
    let floor = envelope.z_floor_mm as f32;
    let above = at(400.0, 0.0, floor + 1.0);
    assert_eq!(envelope.check(&above, &at(400.0, 0.0, floor), 10.0), Ok(()));
    assert!(envelope.contains(&at(400.0, 0.0, floor)));
    let below = at(400.0, 0.0, floor - 0.01);
    assert!(matches!(
        envelope.check(&above, &below, 10.0),
        Err(EnvelopeError::BelowFloor { z_mm, floor_mm }) if z_mm < floor_mm
    ));
    assert!(!envelope.contains(&below));
}

#[test]
fn contains_is_the_box_and_the_floor_of_check() {
    let e = Envelope::default();
    let (x0, x1) = (e.x_min_mm as f32, e.x_max_mm as f32);
    let (y0, y1) = (e.y_min_mm as f32, e.y_max_mm as f32);
    let (floor, z1) = (e.z_floor_mm as f32, e.z_max_mm as f32);
    let (xm, ym, zm) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0, (floor + z1) / 2.0);
    let d = 0.01;
    // (pose, inside?): the centre, every face exactly, and just beyond every face, one axis at a
    // time, so that a rule that ignored one axis would let that pose through.
    let cases = [
        (at(xm, ym, zm), true),
        (at(x0, ym, zm), true),
        (at(x1, ym, zm), true),
        (at(xm, y0, zm), true),
        (at(xm, y1, zm), true),
        (at(xm, ym, floor), true),
        (at(xm, ym, z1), true),
        (at(x0 - d, ym, zm), false),
        (at(x1 + d, ym, zm), false),
        (at(xm, y0 - d, zm), false),
        (at(xm, y1 + d, zm), false),
        (at(xm, ym, z1 + d), false),
        // Inside the box (which reaches down to z = 0) but below the floor.
        (at(xm, ym, floor - d), false),
        (at(xm, ym, 1.0), false),
    ];
    for (pose, inside) in cases {
        assert_eq!(e.contains(&pose), inside, "{pose:?}");
        assert_eq!(position_check(&e, &pose).is_ok(), inside, "{pose:?}");
    }
}

#[test]
fn each_refusal_names_the_rule_it_broke() {
    let e = Envelope::default();
    let start = at(400.0, 0.0, 50.0);
    let outside_y = at(400.0, 150.0, 50.0);
    assert!(matches!(
        position_check(&e, &outside_y),
        Err(EnvelopeError::OutsideBox { axis: "y", .. })
    ));
    // A step exactly at the maximum is allowed, a longer one is not.
    let max = e.step_max_mm as f32;
    assert_eq!(e.check(&start, &at(400.0 + max, 0.0, 50.0), 10.0), Ok(()));
    assert!(matches!(
        e.check(&start, &at(400.0 + max + 0.01, 0.0, 50.0), 10.0),
        Err(EnvelopeError::StepTooLong { .. })
    ));
    // The speed must lie in (0, max].
    let max_speed = e.speed_max_mm_s as f32;
    assert_eq!(e.check(&start, &start, max_speed), Ok(()));
    for speed in [0.0, -1.0, max_speed + 0.1] {
        assert!(
            matches!(
                e.check(&start, &start, speed),
                Err(EnvelopeError::Speed { .. })
            ),
            "{speed}"
        );
    }
    assert!(matches!(
        e.check(&start, &at(f32::NAN, 0.0, 50.0), 10.0),
        Err(EnvelopeError::NonFinite { field: "x_mm" })
    ));
}
