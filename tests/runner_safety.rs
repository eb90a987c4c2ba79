//! The safety monitor against a test-only command source: a scripted source that finds the surface
//! and then asks for a target 7 mm below it. The monitor blocks it, latches, blocks everything after
//! it except its own straight-up retract, and never lets the deep target through.

use std::time::Duration;

use palpate::host::safety::{SafetyMonitor, Verdict, Violation};
use palpate::rt::cellconfig::CellConfig;

/// A command source that is not the controller: approach in 0.5 mm steps, then jump to 7 mm deep.
struct ScriptedSource {
    surface_z_mm: f64,
    start_z_mm: f64,
    step: u32,
}

impl ScriptedSource {
    fn next(&mut self) -> [f64; 3] {
        self.step += 1;
        let z = self.start_z_mm - 0.5 * f64::from(self.step);
        if z > self.surface_z_mm - 2.0 {
            [400.0, 0.0, z]
        } else {
            [400.0, 0.0, self.surface_z_mm - 7.0]
        }
    }
}

#[test]
fn a_7_mm_command_is_blocked_and_the_monitor_latches() {
    let cell = CellConfig::default();
    let limits = cell.session.safety.clone();
    let surface = cell.geometry.site_mm[2];
    let mut monitor = SafetyMonitor::new(limits.clone()).expect("valid limits");
    let mut now = Duration::ZERO;
    monitor.arm(now);
    let mut source = ScriptedSource {
        surface_z_mm: surface,
        start_z_mm: cell.geometry.start_mm()[2],
        step: 0,
    };
    let mut position = cell.geometry.start_mm();
    let mut sent = Vec::new();
    let mut blocked = None;
    for _ in 0..100 {
        now += Duration::from_millis(20);
        // The robot reports where it is; the sensor reports a Hertz-like force below the surface.
        monitor.observe_robot(now, position);
        let depth = (surface - position[2]).max(0.0);
        assert!(monitor.observe_force(now, 0.5 * depth).is_none());
        let target = source.next();
        match monitor.check_move(now, target) {
            Verdict::Allow => {
                sent.push(target);
                position = target;
            }
            Verdict::Block {
                violation,
                retract_mm,
            } => {
                blocked = Some((target, violation, retract_mm));
                break;
            }
        }
    }
    let (target, violation, retract) = blocked.expect("the 7 mm command was blocked");
    assert!((surface - target[2] - 7.0).abs() < 1e-9, "{target:?}");
    match &violation {
        Violation::TooDeep {
            depth_mm, limit_mm, ..
        } => {
            assert!(*depth_mm > *limit_mm, "{violation}");
            assert!((*limit_mm - 6.0).abs() < 1e-9);
        }
        other => panic!("expected TooDeep, got {other}"),
    }
    assert_eq!(
        monitor.latched(),
        Some(&violation),
        "latched with its cause"
    );
    // Nothing deeper than the limit ever got through.
    let surface_est = monitor.surface_z_mm().expect("surface estimated");
    for t in &sent {
        assert!(surface_est - t[2] <= limits.depth_limit_mm + 1e-9, "{t:?}");
    }
    // Latched: a harmless move is blocked too; only the straight-up retract passes.
    now += Duration::from_millis(20);
    let harmless = [400.0, 0.0, position[2] + 0.25];
    assert!(matches!(
        monitor.check_move(now, harmless),
        Verdict::Block { .. }
    ));
    assert_eq!(retract[2], limits.retract_z_mm);
    assert_eq!([retract[0], retract[1]], [position[0], position[1]]);
    assert_eq!(monitor.check_move(now, retract), Verdict::Allow);
    assert!(
        monitor.latched().is_some(),
        "still latched after the retract"
    );
}
