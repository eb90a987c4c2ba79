//! Crashes found by the `world` fuzz target (`fuzz/fuzz_targets/world.rs`), each replayed as a
//! named test on stable `cargo test`. The fault options are rebuilt with the target's own mapping
//! from its raw numbers, so each test is exactly the input the fuzzer found.

mod common;

use common::{Commands, quick_config};
use controller::{Mode, MoveKind};
use mock_hw::netft::Window;
use mock_hw::phantom::Preset;
use mock_hw::robot::AlarmMidMove;
use palpate::session::RobotRequest;
use palpate::world::netem::{NetemConfig, StallWindow};
use palpate::world::{FaultOptions, World};
use std::time::Duration;

/// One link of the target's `Case` (raw fuzzer numbers).
#[derive(Debug, Clone, Copy)]
struct Net {
    loss: u8,
    dup: u8,
    reorder: u8,
    delay: u8,
    jitter: u8,
    split: u8,
    stall: Option<(u16, u16)>,
}

/// The target's `Case` (raw fuzzer numbers).
#[derive(Debug, Clone, Copy)]
struct Case {
    seed: u64,
    preset: u8,
    autonomous: bool,
    offset: i8,
    sensor: Net,
    sensor_up: Net,
    robot: Net,
    robot_up: Net,
    box_drop: u8,
    box_dup: u8,
    box_truncate: u8,
    box_odd: u8,
    box_reorder: u8,
    box_stall: Option<(u16, u16)>,
    box_reboot_ms: Option<u16>,
    forced_status: Option<u32>,
    port_closed: Option<(u16, u16)>,
    drop_connection_ms: Option<u16>,
    reply_delay_ms: Option<u8>,
    reply_drop: u8,
    reply_before_execution: bool,
    segment_max_bytes: Option<u8>,
    state_stop_ms: Option<u16>,
    alarm_mid_move: Option<u8>,
    alarm_at_ds: Option<u8>,
    estop_at_ds: Option<u8>,
    collision: Option<(u8, i8, i8, i8)>,
}

fn p(v: u8, max: f64) -> f64 {
    f64::from(v) / 255.0 * max
}

fn window(w: Option<(u16, u16)>, scale_ms: u64) -> Option<Window> {
    w.map(|(s, d)| Window {
        start: Duration::from_millis(u64::from(s) % 10_000),
        duration: Duration::from_millis(u64::from(d) % scale_ms),
    })
}

fn netem(n: &Net, stream: bool) -> NetemConfig {
    NetemConfig {
        loss_probability: if stream { 0.0 } else { p(n.loss, 0.5) },
        duplicate_probability: if stream { 0.0 } else { p(n.dup, 0.1) },
        reorder_probability: if stream { 0.0 } else { p(n.reorder, 0.1) },
        delay_ms: p(n.delay, 5.0),
        jitter_ms: p(n.jitter, 5.0),
        split_probability: if stream { p(n.split, 0.5) } else { 0.0 },
        stalls: n
            .stall
            .map(|(s, d)| StallWindow {
                start_ms: f64::from(s % 10_000),
                duration_ms: f64::from(d % 800),
            })
            .into_iter()
            .collect(),
        ..NetemConfig::default()
    }
}

/// With `FUZZ_DEBUG` set, prints every trace item but force samples and raw bytes (to stderr).
struct Debug<'a>(&'a mut Commands);
impl palpate::trace::TraceSink for Debug<'_> {
    fn record(&mut self, t: Duration, item: palpate::trace::TraceItem<'_>) {
        use palpate::trace::TraceItem as T;
        match &item {
            T::Force { .. } | T::Raw { .. } => {}
            other => eprintln!("{:.4} {other:?}", t.as_secs_f64()),
        }
        self.0.record(t, item);
    }
}

/// Runs the case as the fuzz target does and checks the same properties.
fn check(c: &Case) {
    let preset = Preset::ALL[usize::from(c.preset) % Preset::ALL.len()];
    let mut config = quick_config(c.seed, preset);
    config.surface_offset_mm = f64::from(c.offset) / 128.0;
    let mut f = FaultOptions {
        sensor_link: netem(&c.sensor, false),
        sensor_link_up: netem(&c.sensor_up, false),
        robot_link: netem(&c.robot, true),
        robot_link_up: netem(&c.robot_up, true),
        ..FaultOptions::default()
    };
    f.netft.drop_probability = p(c.box_drop, 0.3);
    f.netft.duplicate_probability = p(c.box_dup, 0.05);
    f.netft.truncate_probability = p(c.box_truncate, 0.02);
    f.netft.odd_length_probability = p(c.box_odd, 0.02);
    f.netft.reorder_probability = p(c.box_reorder, 0.05);
    f.netft.stall = window(c.box_stall, 400);
    f.netft.reboot_at = c
        .box_reboot_ms
        .map(|ms| Duration::from_millis(u64::from(ms) % 10_000));
    if let Some(bits) = c.forced_status {
        f.netft.forced_status = bits;
        f.netft.forced_status_window = Some(Window {
            start: Duration::from_secs(3),
            duration: Duration::from_millis(50),
        });
    }
    f.netft.port_closed = window(c.port_closed, 400);
    f.robot.drop_connection_at_ms = c.drop_connection_ms.map(|ms| u64::from(ms) % 10_000);
    f.robot.reply_delay_ms = c.reply_delay_ms.map_or(0, u64::from);
    f.robot.reply_drop_probability = p(c.reply_drop, 0.2);
    f.robot.reply_before_execution = c.reply_before_execution;
    f.robot.segment_max_bytes = c.segment_max_bytes.map(|b| 1 + usize::from(b % 16));
    f.robot.state_stop_at_ms = c.state_stop_ms.map(|ms| u64::from(ms) % 10_000);
    f.robot.alarm_mid_move = c.alarm_mid_move.map(|i| AlarmMidMove {
        move_index: u64::from(i % 80),
        alarm_code: 11_050,
    });
    f.robot_alarm_at_s = c.alarm_at_ds.map(|t| (f64::from(t) / 25.0, 15_017));
    f.estop_at_s = c.estop_at_ds.map(|t| f64::from(t) / 25.0);
    f.extra_force_at_s = c.collision.map(|(t, x, y, z)| {
        (
            f64::from(t) / 25.0,
            [f64::from(x) / 4.0, f64::from(y) / 4.0, f64::from(z) / 4.0],
        )
    });
    config.faults = f;

    let floor = config.geometry.floor_z_mm();
    let max_trial_s = config.session.controller.limits.max_trial_s;
    let depth_limit = config.session.controller.limits.depth_limit_mm;
    let mode = if c.autonomous {
        Mode::Autonomous {
            threshold_kpa: 45.0,
        }
    } else {
        Mode::Static
    };
    let mut world = World::new(config, mode).expect("clamped fault options are valid");
    let mut commands = Commands::default();
    let report = if std::env::var_os("FUZZ_DEBUG").is_some() {
        let mut sink = Debug(&mut commands);
        world.run(&mut sink)
    } else {
        world.run(&mut commands)
    };

    let outcome = report
        .outcome
        .as_ref()
        .unwrap_or_else(|| panic!("the trial did not finish (sim {} s)", report.sim_s));
    assert!(
        report.sim_s <= 0.2 + max_trial_s + 11.0,
        "ended at {} s",
        report.sim_s
    );
    assert!(
        report.robot_min_z_mm >= floor,
        "robot at {} below the floor {floor}",
        report.robot_min_z_mm
    );
    let contact_z = outcome.outcome.summary.contact_z_mm;
    let mut last_kind = None;
    for (_, request) in &commands.moves {
        if let RobotRequest::Move {
            target_mm, kind, ..
        } = request
        {
            assert!(
                target_mm[2] >= floor,
                "{kind:?} to {target_mm:?} below the floor"
            );
            if let (Some(cz), MoveKind::Step | MoveKind::Seed) = (contact_z, kind) {
                assert!(
                    cz - target_mm[2] <= depth_limit + 1e-9,
                    "{target_mm:?} below {cz}"
                );
            }
            last_kind = Some(*kind);
        }
    }
    assert_eq!(
        last_kind,
        Some(MoveKind::Retract),
        "the last move is a retract"
    );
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
    check(&Case {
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
}
