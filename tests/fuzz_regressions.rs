//! Crashes found by the `world` fuzz target (`fuzz/fuzz_targets/world.rs`), each replayed as a
//! named test on stable `cargo test`. Each case is the fuzzer's raw numbers, mapped to a world by the
//! one mapping the target uses too (`palpate::sim::campaign::FuzzCase`) and judged by the same checks
//! (`palpate::sim::campaign::check_trial`), so each test is exactly the input the fuzzer found.

use controller::{EndReason, Mode};
use mock_hw::phantom::Preset;
use palpate::host::trace::{NullSink, TraceItem, TraceSink};
use palpate::sim::campaign::quick_config;
use palpate::sim::campaign::{FuzzCase as Case, FuzzNet as Net, TrialCheck, check_trial};
use palpate::sim::world::World;
use std::time::Duration;

/// With `FUZZ_DEBUG` set, prints every trace item but force samples and raw bytes (to stderr).
struct Debug;
impl TraceSink for Debug {
    fn record(&mut self, t: Duration, item: TraceItem<'_>) {
        match &item {
            TraceItem::Force { .. } | TraceItem::Raw { .. } => {}
            other => eprintln!("{:.4} {other:?}", t.as_secs_f64()),
        }
    }
}

/// Runs the case as the fuzz target does (the same mapping, [`Case::world_config`]) and checks the
/// same properties ([`check_trial`]).
fn check(c: &Case) -> TrialCheck {
    let world = World::new(c.world_config(), c.mode()).expect("mapped fault options are valid");
    let check = if std::env::var_os("FUZZ_DEBUG").is_some() {
        check_trial(world, &mut Debug)
    } else {
        check_trial(world, &mut NullSink)
    };
    assert!(
        check.violations.is_empty(),
        "{c:?} broke {:?} (ended at {:.3} s)",
        check.violations,
        check.report.sim_s
    );
    assert!(check.report.outcome.is_some(), "the trial finished");
    check
}

const NOISY: Net = Net {
    loss: 244,
    dup: 244,
    reorder: 244,
    delay: 244,
    jitter: 244,
    split: 244,
    stall: None,
};

/// fuzz/artifacts/world/crash-b1eeb72ad5bf61565ecbb8745880c16bac697fb6: every fault at once. The
/// sensor went stale at 2.58 s; the controller ended and its retract was already on its way, so the
/// safety monitor latched and queued the session's own retract (seq `u32::MAX`). The robot never
/// completed, refused or faulted that retract, and the session had no deadline for it: the trial
/// never ended (cut off at `max_sim_s` = 60 s). Fixed in `Session` (src/session.rs): the session
/// gives up on its retract after the reply + move timeouts, so the trial ends at 13.08 s.
#[test]
fn world_every_fault_at_once_finishes() {
    let check = check(&Case {
        seed: 4_846_791_580_151_137_173,
        preset: 67,
        autonomous: false,
        offset: 35,
        sensor: Net {
            loss: 215,
            dup: 151,
            reorder: 83,
            delay: 67,
            jitter: 195,
            split: 67,
            stall: Some((62_531, 62_708)),
        },
        sensor_up: NOISY,
        robot: NOISY,
        robot_up: NOISY,
        box_drop: 244,
        box_dup: 244,
        box_truncate: 244,
        box_odd: 244,
        box_reorder: 244,
        box_stall: None,
        box_reboot_ms: Some(17_219),
        forced_status: Some(67),
        port_closed: None,
        drop_connection_ms: None,
        reply_delay_ms: None,
        reply_drop: 0,
        reply_before_execution: false,
        segment_max_bytes: Some(67),
        state_stop_ms: Some(17_219),
        alarm_mid_move: Some(67),
        alarm_at_ds: Some(160),
        estop_at_ds: Some(67),
        collision: Some((67, 67, 67, 67)),
    });
    assert!(check.moves > 0, "the session moved the robot");
}

/// fuzz/artifacts/world/crash-fb88d192ec3af8f50f0aa98d820a96bf6c658085 (2026-12-17): the tool
/// ended 0.055 mm below the floor after an approach to a target at the floor; fixed by
/// `floor_margin_mm`. The collision starts at 0.24 s, inside the tare, and saturates the sensor.
/// The session used to ignore that fault and average the saturated samples into the bias, which
/// hid the collision force: contact was never found and the approach went down to the floor. A
/// sensor fault in the tare now ends the trial there, before anything moves;
/// `world_an_approach_that_finds_no_surface_stops_above_the_floor` keeps the floor case.
#[test]
fn world_collision_with_reply_before_execution_keeps_the_robot_above_the_floor() {
    let check = check(&Case {
        seed: 18_097_559_424_051_843_959,
        preset: 150,
        autonomous: true,
        offset: 25,
        sensor: Net {
            loss: 142,
            dup: 169,
            reorder: 158,
            delay: 154,
            jitter: 0,
            split: 130,
            stall: None,
        },
        sensor_up: Net {
            loss: 160,
            dup: 215,
            reorder: 64,
            delay: 52,
            jitter: 88,
            split: 132,
            stall: None,
        },
        robot: Net {
            loss: 192,
            dup: 91,
            reorder: 25,
            delay: 142,
            jitter: 169,
            split: 158,
            stall: None,
        },
        robot_up: Net {
            loss: 0,
            dup: 130,
            reorder: 182,
            delay: 160,
            jitter: 215,
            split: 64,
            stall: None,
        },
        box_drop: 88,
        box_dup: 132,
        box_truncate: 14,
        box_odd: 192,
        box_reorder: 0,
        box_stall: None,
        box_reboot_ms: None,
        forced_status: None,
        port_closed: None,
        drop_connection_ms: None,
        reply_delay_ms: None,
        reply_drop: 8,
        reply_before_execution: true,
        segment_max_bytes: None,
        state_stop_ms: None,
        alarm_mid_move: None,
        alarm_at_ds: None,
        estop_at_ds: None,
        collision: Some((6, 42, -79, -117)),
    });
    let reason = &check
        .report
        .outcome
        .as_ref()
        .expect("finished")
        .outcome
        .reason;
    assert!(
        matches!(reason, EndReason::SensorFault { reason } if reason.contains("transducer saturated")),
        "{reason:?}"
    );
    assert_eq!(check.moves, 0, "a saturated tare moves nothing");
    assert!(check.report.robot_min_z_mm >= check.floor_z_mm);
}

/// The floor case of crash-fb88d192 on its own: the surface lies below the floor, so the approach
/// feels nothing and steps down to the floor, with the robot's replies sent before it executes.
/// The tool stops within its repeatability of the command floor, which `floor_margin_mm` keeps
/// above the floor.
#[test]
fn world_an_approach_that_finds_no_surface_stops_above_the_floor() {
    let mut config = quick_config(3, Preset::Nodule12);
    config.surface_offset_mm = -20.0;
    config.faults.robot.reply_before_execution = true;
    let floor_z_mm = config.geometry.floor_z_mm();
    assert!(
        config.true_surface_z_mm() < floor_z_mm,
        "the surface is out of reach"
    );
    let check = check_trial(
        World::new(config, Mode::Static).expect("valid"),
        &mut NullSink,
    );
    assert!(check.violations.is_empty(), "{:?}", check.violations);
    assert!(check.moves > 0, "the session moved the robot");
    assert!(check.report.robot_min_z_mm >= floor_z_mm);
    assert!(
        check.report.robot_min_z_mm < floor_z_mm + 0.3,
        "the approach went down to the floor: {} mm",
        check.report.robot_min_z_mm
    );
}

/// fuzz/artifacts/world/crash-57579ed4b65691edfc4ddca130b37b5c09f799d7 (2026-12-17): every link
/// and box knob near its maximum, so the tare never completes.
#[test]
fn world_a_trial_that_never_tares_moves_nothing() {
    // The tare never completes, so the session ends (a sensor fault) before it moves the robot:
    // no move, hence no retract, and the probe never left the start pose. The campaign's checks
    // used to call that a violation ("no move at all: no retract").
    let all = Net {
        loss: 255,
        dup: 255,
        reorder: 255,
        delay: 255,
        jitter: 255,
        split: 255,
        stall: Some((65_535, 65_535)),
    };
    let check = check(&Case {
        seed: 17_452_713_963_841_544_341,
        preset: 163,
        autonomous: false,
        offset: 123,
        sensor: Net {
            loss: 114,
            dup: 48,
            reorder: 202,
            delay: 154,
            jitter: 121,
            split: 246,
            stall: Some((65_528, 65_535)),
        },
        sensor_up: Net {
            split: 88,
            stall: Some((16_208, 6_771)),
            ..all
        },
        robot: Net { loss: 249, ..all },
        robot_up: Net { split: 251, ..all },
        box_drop: 105,
        box_dup: 255,
        box_truncate: 255,
        box_odd: 255,
        box_reorder: 255,
        box_stall: Some((50_687, 65_535)),
        box_reboot_ms: Some(65_535),
        forced_status: Some(u32::MAX),
        port_closed: Some((65_535, 65_535)),
        drop_connection_ms: Some(65_535),
        reply_delay_ms: Some(255),
        reply_drop: 255,
        reply_before_execution: true,
        segment_max_bytes: Some(0),
        state_stop_ms: None,
        alarm_mid_move: None,
        alarm_at_ds: None,
        estop_at_ds: None,
        collision: None,
    });
    assert_eq!(check.moves, 0, "no move before a tare");
    assert!(check.report.true_max_depth_mm <= 0.0);
}
