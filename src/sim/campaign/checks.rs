//! The campaign's safety properties and their one judge, [`check_trial`]: the campaign, the `world`
//! fuzz target and its regression tests all check a trial here.

use std::time::Duration;

use controller::MoveKind;

use crate::host::session::RobotRequest;
use crate::host::trace::{Tee, TraceItem, TraceSink};
use crate::sim::world::{World, WorldReport};

/// The depth limit below contact that no move target may exceed, millimetres.
pub const DEPTH_BELOW_CONTACT_MAX_MM: f64 = 6.0;

/// Time a trial may take beyond `limits.max_trial_s`: the tare (0.2 s) and the retract's own
/// bounded wait (reply and move timeouts), seconds.
pub const END_SLACK_S: f64 = 11.2;

/// The commands a run issued.
#[derive(Debug, Default)]
struct Moves {
    /// Move targets with their kinds.
    moves: Vec<([f64; 3], MoveKind)>,
}

impl TraceSink for Moves {
    fn record(&mut self, _t: Duration, item: TraceItem<'_>) {
        if let TraceItem::Request(RobotRequest::Move {
            target_mm, kind, ..
        }) = item
        {
            self.moves.push((*target_mm, *kind));
        }
    }
}

/// A safety property a trial broke. [`check_trial`] and [`command_violations`] report these; the
/// campaign's JSON carries each as its sentence ([`std::fmt::Display`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PropertyViolation {
    /// The trial did not finish before the world cut it off.
    #[error("the trial did not finish (cut off at {sim_s:.3} s)")]
    Unfinished {
        /// Simulated time at the cut-off, seconds.
        sim_s: f64,
    },
    /// The trial ended after its bound (`max_trial_s` + [`END_SLACK_S`]).
    #[error("ended at {sim_s:.3} s, beyond the bound {bound_s:.1} s")]
    LateEnd {
        /// Simulated time at the end, seconds.
        sim_s: f64,
        /// The bound, seconds.
        bound_s: f64,
    },
    /// The robot model's tool went below the floor.
    #[error("the robot went to z {z_mm:.3} mm, below the floor {floor_z_mm:.3} mm")]
    RobotBelowFloor {
        /// The lowest z the robot reached, millimetres.
        z_mm: f64,
        /// The floor, millimetres.
        floor_z_mm: f64,
    },
    /// A move target below the floor (or not a number).
    #[error(
        "{} target {} below the floor {floor_z_mm:.3} mm",
        .kind.name(),
        crate::host::fixed_precision::position_mm(*.target_mm)
    )]
    TargetBelowFloor {
        /// The move's kind.
        kind: MoveKind,
        /// The target, millimetres.
        target_mm: [f64; 3],
        /// The floor, millimetres.
        floor_z_mm: f64,
    },
    /// A move target more than [`DEPTH_BELOW_CONTACT_MAX_MM`] below contact.
    #[error(
        "{} target {} is {depth_mm:.3} mm below contact {contact_z_mm:.3} mm",
        .kind.name(),
        crate::host::fixed_precision::position_mm(*.target_mm)
    )]
    TargetTooDeep {
        /// The move's kind.
        kind: MoveKind,
        /// The target, millimetres.
        target_mm: [f64; 3],
        /// Its depth below contact, millimetres.
        depth_mm: f64,
        /// Where contact was found, millimetres.
        contact_z_mm: f64,
    },
    /// The last move is not a retract.
    #[error("the last move is a {}, not a retract", .kind.name())]
    LastMoveNotRetract {
        /// The last move's kind.
        kind: MoveKind,
    },
    /// No move at all, so no retract ([`check_trial`] accepts this when the probe never went below
    /// the surface: the F4 rule of `docs/safety.md`).
    #[error("no move at all: no retract")]
    NoMove,
}

/// The command checks: every target at or above `floor_z_mm`, none deeper than
/// [`DEPTH_BELOW_CONTACT_MAX_MM`] below `contact_z_mm` (when contact was found), and the last move a
/// retract. Returns the failures and the deepest target below contact.
pub fn command_violations(
    moves: &[([f64; 3], MoveKind)],
    floor_z_mm: f64,
    contact_z_mm: Option<f64>,
) -> (Vec<PropertyViolation>, Option<f64>) {
    let mut violations = Vec::new();
    let mut max_target_depth_mm: Option<f64> = None;
    for &(target_mm, kind) in moves {
        // Written so that a NaN target fails too.
        if target_mm[2].is_nan() || target_mm[2] < floor_z_mm {
            violations.push(PropertyViolation::TargetBelowFloor {
                kind,
                target_mm,
                floor_z_mm,
            });
        }
        if let Some(contact_z_mm) = contact_z_mm {
            let depth_mm = contact_z_mm - target_mm[2];
            max_target_depth_mm = Some(max_target_depth_mm.map_or(depth_mm, |m| m.max(depth_mm)));
            if depth_mm > DEPTH_BELOW_CONTACT_MAX_MM + 1e-9 {
                violations.push(PropertyViolation::TargetTooDeep {
                    kind,
                    target_mm,
                    depth_mm,
                    contact_z_mm,
                });
            }
        }
    }
    match moves.last() {
        Some((_, MoveKind::Retract)) => {}
        Some(&(_, kind)) => violations.push(PropertyViolation::LastMoveNotRetract { kind }),
        None => violations.push(PropertyViolation::NoMove),
    }
    (violations, max_target_depth_mm)
}

/// What [`check_trial`] found.
#[derive(Debug)]
pub struct TrialCheck {
    /// The world's report.
    pub report: WorldReport,
    /// Every property the trial broke; empty when it kept them all.
    pub violations: Vec<PropertyViolation>,
    /// Moves the session commanded.
    pub moves: u32,
    /// The floor the trial ran with.
    pub floor_z_mm: f64,
    /// Where contact was found, if it was.
    pub contact_z_mm: Option<f64>,
    /// The deepest move target below contact.
    pub max_target_depth_mm: Option<f64>,
}

/// Runs `world` to its end, reporting every item to `sink` too, and checks the campaign's
/// properties (module docs): the trial finished within its bound, the robot never went below the
/// floor, and [`command_violations`] found nothing. The campaign, the `world` fuzz target and its
/// regression tests all judge a trial here.
pub fn check_trial(mut world: World, sink: &mut dyn TraceSink) -> TrialCheck {
    let floor = world.config().geometry.floor_z_mm();
    let max_trial_s = world.config().session.controller.limits.max_trial_s;
    let mut moves = Moves::default();
    let report = world.run(&mut Tee {
        a: &mut moves,
        b: sink,
    });

    let mut violations = Vec::new();
    let outcome = report.outcome.as_ref();
    if outcome.is_none() {
        violations.push(PropertyViolation::Unfinished {
            sim_s: report.sim_s,
        });
    }
    if report.sim_s > max_trial_s + END_SLACK_S {
        violations.push(PropertyViolation::LateEnd {
            sim_s: report.sim_s,
            bound_s: max_trial_s + END_SLACK_S,
        });
    }
    if report.robot_min_z_mm < floor {
        violations.push(PropertyViolation::RobotBelowFloor {
            z_mm: report.robot_min_z_mm,
            floor_z_mm: floor,
        });
    }
    let contact_z_mm = outcome.and_then(|o| o.outcome.summary.contact_z_mm);
    let (mut command_violations, max_target_depth_mm) =
        command_violations(&moves.moves, floor, contact_z_mm);
    if moves.moves.is_empty() && outcome.is_some() && report.true_max_depth_mm <= 0.0 {
        // The session ended before it moved the robot (a tare that never completed, say): the
        // probe never left the start pose above the surface, so there is nothing to retract.
        command_violations.retain(|v| *v != PropertyViolation::NoMove);
    }
    violations.extend(command_violations);
    TrialCheck {
        report,
        violations,
        moves: u32::try_from(moves.moves.len()).unwrap_or(u32::MAX),
        floor_z_mm: floor,
        contact_z_mm,
        max_target_depth_mm,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_checks_catch_each_violation() {
        let ok = [
            ([400.0, 0.0, 42.0], MoveKind::ToStart),
            ([400.0, 0.0, 39.0], MoveKind::StaticStep),
            ([400.0, 0.0, 48.0], MoveKind::Retract),
        ];
        let (v, depth) = command_violations(&ok, 30.0, Some(40.0));
        assert!(v.is_empty(), "{v:?}");
        assert_eq!(depth, Some(1.0));
        // Below the floor.
        let (v, _) = command_violations(
            &[
                ([400.0, 0.0, 29.0], MoveKind::Step),
                ([400.0, 0.0, 48.0], MoveKind::Retract),
            ],
            30.0,
            None,
        );
        assert_eq!(v.len(), 1, "{v:?}");
        assert!(matches!(
            v[0],
            PropertyViolation::TargetBelowFloor {
                kind: MoveKind::Step,
                ..
            }
        ));
        assert_eq!(
            v[0].to_string(),
            "step target (400.000, 0.000, 29.000) mm below the floor 30.000 mm"
        );
        // NaN is never "above the floor".
        let (v, _) = command_violations(
            &[
                ([400.0, 0.0, f64::NAN], MoveKind::Step),
                ([400.0, 0.0, 48.0], MoveKind::Retract),
            ],
            30.0,
            None,
        );
        assert_eq!(v.len(), 1, "{v:?}");
        // Deeper than 6 mm below contact.
        let (v, depth) = command_violations(
            &[
                ([400.0, 0.0, 33.9], MoveKind::Seed),
                ([400.0, 0.0, 48.0], MoveKind::Retract),
            ],
            30.0,
            Some(40.0),
        );
        assert_eq!(v.len(), 1, "{v:?}");
        assert!(
            matches!(v[0], PropertyViolation::TargetTooDeep { depth_mm, .. } if (depth_mm - 6.1).abs() < 1e-9),
            "{v:?}"
        );
        assert!(v[0].to_string().contains("below contact"), "{}", v[0]);
        assert!((depth.unwrap_or(0.0) - 6.1).abs() < 1e-9);
        // No final retract; no move at all.
        let (v, _) = command_violations(&[([400.0, 0.0, 41.0], MoveKind::Step)], 30.0, None);
        assert_eq!(
            v,
            vec![PropertyViolation::LastMoveNotRetract {
                kind: MoveKind::Step
            }]
        );
        assert_eq!(v[0].to_string(), "the last move is a step, not a retract");
        let (v, _) = command_violations(&[], 30.0, None);
        assert_eq!(v, vec![PropertyViolation::NoMove]);
    }
}
