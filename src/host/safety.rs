//! The safety monitor: an independent check between the controller and the robot adapter.
//!
//! It is written without reference to the controller's internals and trusts none of its
//! bookkeeping. It watches the same inputs the controller sees (force samples, robot state) and every
//! command the controller emits, and it enforces on its own:
//!
//! - **depth**: no target below the absolute floor `z_floor_mm`, and none deeper than `depth_limit_mm`
//!   below the surface as the monitor itself estimates it (the highest z at which it saw the force
//!   cross `contact_force_n`);
//! - **envelope**: every target inside the Cartesian box, and no step longer than `step_mm_max`;
//! - **force**: no measured normal force above `force_limit_n`;
//! - **sensor staleness**: no gap between force samples longer than `sensor_stale_ms` while armed;
//! - **robot status freshness**: no gap between robot states longer than `robot_stale_ms` while armed;
//! - **iteration overrun**: once the autonomous loop runs, no gap between iteration records longer than
//!   `iteration_gap_ms_max` (the controller's 120 ms budget, overrun).
//!
//! Any violation **latches**: every later command is blocked until [`SafetyMonitor::rearm`], and the
//! caller is told to stop motion and retract (straight up, to `retract_z_mm`, the one move the monitor
//! lets through once latched). Pure: time is an input.

use std::time::Duration;

use serde::{Deserialize, Serialize};

/// Limits of the safety monitor. Defaults follow the controller's defaults but are configured apart.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetyLimits {
    /// Deepest allowed penetration below the estimated surface, millimetres (hard maximum 6).
    pub depth_limit_mm: f64,
    /// Absolute floor in the user frame, millimetres.
    pub z_floor_mm: f64,
    /// Cartesian envelope, lower corner (x, y, z), millimetres.
    pub box_min_mm: [f64; 3],
    /// Cartesian envelope, upper corner (x, y, z), millimetres.
    pub box_max_mm: [f64; 3],
    /// Longest allowed single move, millimetres.
    pub step_mm_max: f64,
    /// Force at which the monitor considers the probe in contact, newtons.
    pub contact_force_n: f64,
    /// Largest allowed normal force, newtons.
    pub force_limit_n: f64,
    /// Longest allowed gap between force samples while armed, milliseconds.
    pub sensor_stale_ms: f64,
    /// Longest allowed gap between robot states while armed, milliseconds.
    pub robot_stale_ms: f64,
    /// Longest allowed gap between autonomous iteration records, milliseconds (3 × the 120 ms budget).
    pub iteration_gap_ms_max: f64,
    /// Height the retract goes to after a violation, millimetres (user frame).
    pub retract_z_mm: f64,
}

impl Default for SafetyLimits {
    fn default() -> Self {
        Self {
            depth_limit_mm: 6.0,
            z_floor_mm: -10.0,
            box_min_mm: [-100.0, -100.0, -10.0],
            box_max_mm: [100.0, 100.0, 100.0],
            step_mm_max: 50.0,
            contact_force_n: 0.05,
            force_limit_n: 5.0,
            sensor_stale_ms: 50.0,
            robot_stale_ms: 250.0,
            iteration_gap_ms_max: 360.0,
            retract_z_mm: 20.0,
        }
    }
}

/// A field of [`SafetyLimits`] outside its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("safety: `{field}` = {value} is outside the allowed range {allowed}")]
pub struct SafetyLimitsError {
    /// The offending field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// The allowed range.
    pub allowed: &'static str,
}

impl SafetyLimits {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), SafetyLimitsError> {
        let range = |field, value: f64, lo: f64, hi: f64, allowed| {
            if value.is_finite() && (lo..=hi).contains(&value) {
                Ok(())
            } else {
                Err(SafetyLimitsError {
                    field,
                    value,
                    allowed,
                })
            }
        };
        range("depth_limit_mm", self.depth_limit_mm, 0.0, 6.0, "0 to 6 mm")?;
        range(
            "z_floor_mm",
            self.z_floor_mm,
            -1e4,
            1e4,
            "-10000 to 10000 mm",
        )?;
        range(
            "step_mm_max",
            self.step_mm_max,
            0.01,
            100.0,
            "0.01 to 100 mm",
        )?;
        range(
            "contact_force_n",
            self.contact_force_n,
            0.001,
            5.0,
            "0.001 to 5 N",
        )?;
        range(
            "force_limit_n",
            self.force_limit_n,
            0.01,
            50.0,
            "0.01 to 50 N",
        )?;
        range(
            "sensor_stale_ms",
            self.sensor_stale_ms,
            0.1,
            10_000.0,
            "0.1 to 10000 ms",
        )?;
        range(
            "robot_stale_ms",
            self.robot_stale_ms,
            1.0,
            10_000.0,
            "1 to 10000 ms",
        )?;
        range(
            "iteration_gap_ms_max",
            self.iteration_gap_ms_max,
            1.0,
            600_000.0,
            "1 to 600000 ms",
        )?;
        range(
            "retract_z_mm",
            self.retract_z_mm,
            -1e4,
            1e4,
            "-10000 to 10000 mm",
        )?;
        const AXES: [&str; 3] = [
            "box_min_mm/box_max_mm x",
            "box_min_mm/box_max_mm y",
            "box_min_mm/box_max_mm z",
        ];
        for (axis, field) in AXES.iter().enumerate() {
            let (lo, hi) = (self.box_min_mm[axis], self.box_max_mm[axis]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(SafetyLimitsError {
                    field,
                    value: hi - lo,
                    allowed: "min < max, both finite",
                });
            }
        }
        if self.retract_z_mm <= self.z_floor_mm || self.retract_z_mm > self.box_max_mm[2] {
            return Err(SafetyLimitsError {
                field: "retract_z_mm",
                value: self.retract_z_mm,
                allowed: "above z_floor_mm and inside the box",
            });
        }
        Ok(())
    }
}

/// What the monitor found wrong. The first one latches.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[non_exhaustive]
pub enum Violation {
    /// A target below the absolute floor.
    #[error("target z {z_mm:.3} mm is below the floor {floor_mm:.3} mm")]
    BelowFloor {
        /// Commanded z.
        z_mm: f64,
        /// The floor.
        floor_mm: f64,
    },
    /// A target deeper than the depth limit below the estimated surface.
    #[error(
        "target depth {depth_mm:.3} mm exceeds the limit {limit_mm:.3} mm (surface at z {surface_z_mm:.3} mm)"
    )]
    TooDeep {
        /// Commanded depth below the estimated surface.
        depth_mm: f64,
        /// The limit.
        limit_mm: f64,
        /// The monitor's surface estimate.
        surface_z_mm: f64,
    },
    /// A target outside the Cartesian box.
    #[error("target {} is outside the safety monitor's box", crate::host::fixed_precision::position_mm(*.target_mm))]
    OutsideEnvelope {
        /// The target.
        target_mm: [f64; 3],
    },
    /// A single move longer than allowed.
    #[error("step of {step_mm:.3} mm exceeds {limit_mm:.3} mm")]
    StepTooLong {
        /// Length of the move.
        step_mm: f64,
        /// The limit.
        limit_mm: f64,
    },
    /// A target that is not a finite number.
    #[error("target ({}, {}, {}) mm is not finite", .target_mm[0], .target_mm[1], .target_mm[2])]
    NonFiniteTarget {
        /// The target.
        target_mm: [f64; 3],
    },
    /// A normal force above the limit.
    #[error("force {force_n:.3} N exceeds the limit {limit_n:.3} N")]
    ForceLimit {
        /// Measured force.
        force_n: f64,
        /// The limit.
        limit_n: f64,
    },
    /// No force sample for too long.
    #[error("sensor stale: no sample for {gap_ms:.1} ms (limit {limit_ms:.1} ms)")]
    SensorStale {
        /// Time since the last sample.
        gap_ms: f64,
        /// The limit.
        limit_ms: f64,
    },
    /// No robot state for too long.
    #[error("robot status stale: none for {gap_ms:.1} ms (limit {limit_ms:.1} ms)")]
    RobotStale {
        /// Time since the last state.
        gap_ms: f64,
        /// The limit.
        limit_ms: f64,
    },
    /// The controller went quiet mid-trial.
    #[error("iteration overrun: no iteration for {gap_ms:.1} ms (limit {limit_ms:.1} ms)")]
    IterationOverrun {
        /// Time since the last iteration.
        gap_ms: f64,
        /// The limit.
        limit_ms: f64,
    },
    /// A non-finite force sample.
    #[error("sensor fault: non-finite force")]
    SensorFault,
}

/// The monitor's answer to a command.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Send it.
    Allow,
    /// Do not send it; stop motion and retract to the given target. The fault is latched.
    Block {
        /// Why.
        violation: Violation,
        /// The retract target the caller should command instead.
        retract_mm: [f64; 3],
    },
}

/// The independent safety monitor. See the module docs.
#[derive(Debug, Clone)]
pub struct SafetyMonitor {
    limits: SafetyLimits,
    armed_at: Option<Duration>,
    last_force_at: Option<Duration>,
    last_robot_at: Option<Duration>,
    last_command_at: Option<Duration>,
    last_iteration_at: Option<Duration>,
    position_mm: Option<[f64; 3]>,
    last_target_mm: Option<[f64; 3]>,
    surface_z_mm: Option<f64>,
    moving: bool,
    latched: Option<Violation>,
    max_depth_mm: f64,
    /// The staleness limits as durations (plus the 1 µs margin of [`SafetyMonitor::poll_timeout`]),
    /// computed once: sensor, robot, iteration.
    after: [Duration; 3],
    /// The robot's and (while moving) the iteration's part of [`SafetyMonitor::poll_timeout`],
    /// while armed: refreshed when they change, so that a force sample, which moves only the
    /// sensor's part, costs one sum and one comparison.
    others_deadline: Option<Duration>,
}

/// `limit_ms` as a duration past which a gap is a violation (1 µs past the limit).
fn limit_after(limit_ms: f64) -> Duration {
    Duration::from_secs_f64(limit_ms / 1000.0) + Duration::from_micros(1)
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1000.0
}

impl SafetyMonitor {
    /// A monitor with these limits, not yet armed.
    pub fn new(limits: SafetyLimits) -> Result<Self, SafetyLimitsError> {
        limits.validate()?;
        let after = [
            limit_after(limits.sensor_stale_ms),
            limit_after(limits.robot_stale_ms),
            limit_after(limits.iteration_gap_ms_max),
        ];
        Ok(Self {
            after,
            limits,
            armed_at: None,
            last_force_at: None,
            last_robot_at: None,
            last_command_at: None,
            last_iteration_at: None,
            position_mm: None,
            last_target_mm: None,
            surface_z_mm: None,
            moving: false,
            latched: None,
            max_depth_mm: 0.0,
            others_deadline: None,
        })
    }

    /// The staleness deadline of a watch whose last event was at `last` (never before arming).
    #[inline]
    fn after(armed_at: Duration, last: Option<Duration>, limit: Duration) -> Duration {
        last.unwrap_or(armed_at).max(armed_at) + limit
    }

    /// Recomputes `others_deadline` (after any change to the arming, the robot's or the
    /// iteration's time, or the overrun watch).
    fn refresh_others(&mut self) {
        self.others_deadline = self.armed_at.map(|armed_at| {
            let robot = Self::after(armed_at, self.last_robot_at, self.after[1]);
            if self.moving {
                robot.min(Self::after(armed_at, self.last_iteration_at, self.after[2]))
            } else {
                robot
            }
        });
    }

    /// The limits in force.
    pub fn limits(&self) -> &SafetyLimits {
        &self.limits
    }

    /// Starts watching staleness from `now` (call when a trial starts moving the robot).
    pub fn arm(&mut self, now: Duration) {
        self.armed_at = Some(now);
        self.refresh_others();
    }

    /// An autonomous iteration ended at `now`: from the first one on, the overrun watch runs.
    pub fn observe_iteration(&mut self, now: Duration) {
        self.last_iteration_at = Some(now);
        self.moving = self.armed_at.is_some() && self.latched.is_none();
        self.refresh_others();
    }

    /// The autonomous loop ended (the trial is ending): stop the overrun watch, keep the rest.
    pub fn end_iterations(&mut self) {
        self.moving = false;
        self.refresh_others();
    }

    /// Stops the staleness and overrun watch (a trial finished normally).
    pub fn disarm(&mut self) {
        self.armed_at = None;
        self.moving = false;
        self.refresh_others();
    }

    /// Clears a latched fault; the monitor is disarmed afterwards.
    pub fn rearm(&mut self) {
        self.latched = None;
        self.disarm();
    }

    /// The latched violation, if any.
    pub fn latched(&self) -> Option<&Violation> {
        self.latched.as_ref()
    }

    /// The monitor's own surface estimate, user-frame z in millimetres.
    pub fn surface_z_mm(&self) -> Option<f64> {
        self.surface_z_mm
    }

    /// The deepest penetration below the estimated surface seen in robot states, millimetres.
    pub fn max_depth_mm(&self) -> f64 {
        self.max_depth_mm
    }

    fn latch(&mut self, violation: Violation) -> Violation {
        if self.latched.is_none() {
            self.latched = Some(violation.clone());
        }
        self.moving = false;
        self.refresh_others();
        violation
    }

    /// The straight-up retract target from the last known position.
    pub fn retract_target_mm(&self) -> [f64; 3] {
        let [x, y, _] = self.position_mm.or(self.last_target_mm).unwrap_or([
            0.0,
            0.0,
            self.limits.retract_z_mm,
        ]);
        let clamp = |v: f64, axis: usize| {
            v.clamp(self.limits.box_min_mm[axis], self.limits.box_max_mm[axis])
        };
        [clamp(x, 0), clamp(y, 1), self.limits.retract_z_mm]
    }

    /// A normal-force sample (compressive positive, newtons) at `now`. Returns the violation it
    /// latched, if this sample latched one (not again while already latched).
    pub fn observe_force(&mut self, now: Duration, normal_force_n: f64) -> Option<Violation> {
        self.last_force_at = Some(now);
        let already_latched = self.latched.is_some();
        let violation = self.force_violation(normal_force_n)?;
        // Report a violation once, when it latches; later ones are already being handled.
        (!already_latched).then_some(violation)
    }

    fn force_violation(&mut self, normal_force_n: f64) -> Option<Violation> {
        if !normal_force_n.is_finite() {
            return Some(self.latch(Violation::SensorFault));
        }
        if let (true, Some([_, _, z])) = (
            normal_force_n >= self.limits.contact_force_n,
            self.position_mm,
        ) {
            // The surface is at or above any z where contact was felt.
            self.surface_z_mm = Some(self.surface_z_mm.map_or(z, |s: f64| s.max(z)));
        }
        if normal_force_n > self.limits.force_limit_n {
            return Some(self.latch(Violation::ForceLimit {
                force_n: normal_force_n,
                limit_n: self.limits.force_limit_n,
            }));
        }
        None
    }

    /// A robot state (tool position in the user frame, millimetres) at `now`.
    pub fn observe_robot(&mut self, now: Duration, position_mm: [f64; 3]) -> Option<Violation> {
        self.last_robot_at = Some(now);
        self.refresh_others();
        if position_mm.iter().all(|v| v.is_finite()) {
            self.position_mm = Some(position_mm);
            if let Some(surface) = self.surface_z_mm {
                self.max_depth_mm = self.max_depth_mm.max(surface - position_mm[2]);
            }
        }
        None
    }

    /// Checks a command before it goes to the robot adapter.
    pub fn check_move(&mut self, now: Duration, target_mm: [f64; 3]) -> Verdict {
        let retract = self.retract_target_mm();
        let block = |this: &mut Self, violation: Violation| Verdict::Block {
            violation: this.latch(violation),
            retract_mm: retract,
        };
        if !target_mm.iter().all(|v| v.is_finite()) {
            return block(self, Violation::NonFiniteTarget { target_mm });
        }
        if let Some(violation) = self.latched.clone() {
            // Once latched, only the monitor's own retract (straight up) passes.
            let is_retract = (target_mm[2] - self.limits.retract_z_mm).abs() < 1e-9
                && self
                    .position_mm
                    .is_none_or(|p| (p[0] - target_mm[0]).hypot(p[1] - target_mm[1]) < 1e-6);
            return if is_retract {
                Verdict::Allow
            } else {
                Verdict::Block {
                    violation,
                    retract_mm: retract,
                }
            };
        }
        if let Some(v) = self.check_staleness(now) {
            return block(self, v);
        }
        if target_mm[2] < self.limits.z_floor_mm {
            return block(
                self,
                Violation::BelowFloor {
                    z_mm: target_mm[2],
                    floor_mm: self.limits.z_floor_mm,
                },
            );
        }
        let inside = (0..3).all(|a| {
            target_mm[a] >= self.limits.box_min_mm[a] && target_mm[a] <= self.limits.box_max_mm[a]
        });
        if !inside {
            return block(self, Violation::OutsideEnvelope { target_mm });
        }
        if let Some(surface) = self.surface_z_mm {
            let depth_mm = surface - target_mm[2];
            if depth_mm > self.limits.depth_limit_mm + 1e-9 {
                return block(
                    self,
                    Violation::TooDeep {
                        depth_mm,
                        limit_mm: self.limits.depth_limit_mm,
                        surface_z_mm: surface,
                    },
                );
            }
        }
        if let Some(from) = self.position_mm.or(self.last_target_mm) {
            let step_mm = ((0..3)
                .map(|a| (target_mm[a] - from[a]).powi(2))
                .sum::<f64>())
            .sqrt();
            if step_mm > self.limits.step_mm_max {
                return block(
                    self,
                    Violation::StepTooLong {
                        step_mm,
                        limit_mm: self.limits.step_mm_max,
                    },
                );
            }
        }
        self.last_command_at = Some(now);
        self.last_target_mm = Some(target_mm);
        Verdict::Allow
    }

    fn check_staleness(&self, now: Duration) -> Option<Violation> {
        let armed_at = self.armed_at?;
        let gap =
            |last: Option<Duration>| ms(now.saturating_sub(last.unwrap_or(armed_at).max(armed_at)));
        let sensor_gap = gap(self.last_force_at);
        if sensor_gap > self.limits.sensor_stale_ms {
            return Some(Violation::SensorStale {
                gap_ms: sensor_gap,
                limit_ms: self.limits.sensor_stale_ms,
            });
        }
        let robot_gap = gap(self.last_robot_at);
        if robot_gap > self.limits.robot_stale_ms {
            return Some(Violation::RobotStale {
                gap_ms: robot_gap,
                limit_ms: self.limits.robot_stale_ms,
            });
        }
        if self.moving {
            let iteration_gap = gap(self.last_iteration_at);
            if iteration_gap > self.limits.iteration_gap_ms_max {
                return Some(Violation::IterationOverrun {
                    gap_ms: iteration_gap,
                    limit_ms: self.limits.iteration_gap_ms_max,
                });
            }
        }
        None
    }

    /// Call at every deadline (and whenever convenient): latches a staleness or overrun violation.
    pub fn tick(&mut self, now: Duration) -> Option<Violation> {
        if self.latched.is_some() {
            return None;
        }
        let violation = self.check_staleness(now)?;
        Some(self.latch(violation))
    }

    /// The next time [`SafetyMonitor::tick`] could find something.
    pub fn poll_timeout(&self) -> Option<Duration> {
        let armed_at = self.armed_at?;
        if self.latched.is_some() {
            return None;
        }
        let sensor = Self::after(armed_at, self.last_force_at, self.after[0]);
        let next = self.others_deadline.map_or(sensor, |o| sensor.min(o));
        debug_assert_eq!(
            Some(next),
            self.poll_timeout_uncached(),
            "stale others_deadline"
        );
        Some(next)
    }

    /// [`SafetyMonitor::poll_timeout`] from the times themselves (the cache's check in debug
    /// builds).
    fn poll_timeout_uncached(&self) -> Option<Duration> {
        let armed_at = self.armed_at?;
        if self.latched.is_some() {
            return None;
        }
        let [sensor, robot, iteration] = self.after;
        let mut next = Self::after(armed_at, self.last_force_at, sensor).min(Self::after(
            armed_at,
            self.last_robot_at,
            robot,
        ));
        if self.moving {
            next = next.min(Self::after(armed_at, self.last_iteration_at, iteration));
        }
        Some(next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn t(ms: u64) -> Duration {
        Duration::from_millis(ms)
    }

    fn monitor() -> SafetyMonitor {
        SafetyMonitor::new(SafetyLimits::default()).unwrap()
    }

    /// A monitor that has felt the surface at z = 0.
    fn touching() -> SafetyMonitor {
        let mut m = monitor();
        m.observe_robot(t(0), [0.0, 0.0, 0.0]);
        assert_eq!(m.observe_force(t(0), 0.1), None);
        assert_eq!(m.surface_z_mm(), Some(0.0));
        m
    }

    #[test]
    fn a_seven_millimetre_target_is_blocked_and_latches() {
        let mut m = touching();
        assert_eq!(m.check_move(t(1), [0.0, 0.0, -5.75]), Verdict::Allow);
        let verdict = m.check_move(t(2), [0.0, 0.0, -7.0]);
        let Verdict::Block {
            violation,
            retract_mm,
        } = verdict
        else {
            panic!("7 mm must be blocked: {verdict:?}")
        };
        assert!(
            matches!(violation, Violation::TooDeep { depth_mm, .. } if (depth_mm - 7.0).abs() < 1e-12)
        );
        assert_eq!(retract_mm, [0.0, 0.0, 20.0]);
        // Latched: even a harmless move is refused, the retract passes.
        assert!(matches!(
            m.check_move(t(3), [0.0, 0.0, -1.0]),
            Verdict::Block { .. }
        ));
        assert_eq!(m.check_move(t(4), retract_mm), Verdict::Allow);
        assert!(matches!(m.latched(), Some(Violation::TooDeep { .. })));
        m.rearm();
        assert_eq!(m.check_move(t(5), [0.0, 0.0, -1.0]), Verdict::Allow);
    }

    #[test]
    fn floor_box_step_and_nan_are_each_enforced() {
        let mut m = monitor();
        assert!(matches!(
            m.check_move(t(0), [0.0, 0.0, -11.0]),
            Verdict::Block {
                violation: Violation::BelowFloor { .. },
                ..
            }
        ));
        let mut m = monitor();
        assert!(matches!(
            m.check_move(t(0), [150.0, 0.0, 10.0]),
            Verdict::Block {
                violation: Violation::OutsideEnvelope { .. },
                ..
            }
        ));
        let mut m = monitor();
        m.observe_robot(t(0), [0.0, 0.0, 10.0]);
        assert!(matches!(
            m.check_move(t(0), [0.0, 51.0, 10.0]),
            Verdict::Block {
                violation: Violation::StepTooLong { .. },
                ..
            }
        ));
        let mut m = monitor();
        assert!(matches!(
            m.check_move(t(0), [f64::NAN, 0.0, 10.0]),
            Verdict::Block {
                violation: Violation::NonFiniteTarget { .. },
                ..
            }
        ));
    }

    #[test]
    fn force_limit_and_sensor_fault_latch() {
        let mut m = touching();
        assert!(matches!(
            m.observe_force(t(1), 5.5),
            Some(Violation::ForceLimit { .. })
        ));
        assert!(m.latched().is_some());
        let mut m = monitor();
        assert_eq!(
            m.observe_force(t(1), f64::INFINITY),
            Some(Violation::SensorFault)
        );
    }

    #[test]
    fn staleness_and_overrun_are_found_at_the_deadline_it_announces() {
        let mut m = touching();
        m.arm(t(100));
        m.observe_robot(t(100), [0.0, 0.0, 0.0]);
        let deadline = m.poll_timeout().unwrap();
        assert_eq!(m.tick(deadline - Duration::from_micros(2)), None);
        assert!(
            matches!(m.tick(deadline), Some(Violation::SensorStale { .. })),
            "at {deadline:?}"
        );

        // A gap of exactly the limit is still fresh: stale means longer than the limit.
        let mut m = touching();
        let limit = Duration::from_secs_f64(m.limits().sensor_stale_ms / 1000.0);
        m.arm(t(100));
        m.observe_robot(t(100) + limit, [0.0, 0.0, 0.0]);
        assert_eq!(m.tick(t(100) + limit), None);
        assert!(matches!(
            m.tick(t(100) + limit + Duration::from_micros(1)),
            Some(Violation::SensorStale { .. })
        ));

        let mut m = touching();
        m.arm(t(0));
        for k in 1..=30 {
            m.observe_force(t(k * 10), 0.1);
        }
        assert!(matches!(m.tick(t(300)), Some(Violation::RobotStale { .. })));

        let mut m = touching();
        let limits = m.limits().clone();
        m.arm(t(0));
        let mut now = 0;
        while now < 2_000 {
            now += 10;
            m.observe_force(t(now), 0.1);
            m.observe_robot(t(now), [0.0, 0.0, 0.0]);
            // Iterations every 120 ms until 600 ms, then the loop stalls.
            if now % 120 == 0 && now <= 600 {
                m.observe_iteration(t(now));
            }
            if let Some(v) = m.tick(t(now)) {
                assert!(matches!(v, Violation::IterationOverrun { .. }), "{v:?}");
                assert!(now as f64 > 600.0 + limits.iteration_gap_ms_max);
                assert!((now as f64) < 600.0 + limits.iteration_gap_ms_max + 20.0);
                return;
            }
        }
        panic!("no overrun detected");
    }

    #[test]
    fn validation_names_the_field() {
        let bad = SafetyLimits {
            depth_limit_mm: 7.0,
            ..SafetyLimits::default()
        };
        assert_eq!(SafetyMonitor::new(bad).unwrap_err().field, "depth_limit_mm");
        let bad = SafetyLimits {
            box_min_mm: [0.0, 0.0, 200.0],
            ..SafetyLimits::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "box_min_mm/box_max_mm z");
    }

    fn blocked(verdict: &Verdict) -> Option<&Violation> {
        match verdict {
            Verdict::Block { violation, .. } => Some(violation),
            Verdict::Allow => None,
        }
    }

    /// Every limit of a move is inclusive: a target on the floor, on a face of the box, at the
    /// depth limit or one step length away passes; a hair beyond each is blocked with the rule
    /// it broke.
    #[test]
    fn each_move_limit_is_inclusive_and_a_hair_beyond_it_blocks() {
        let l = SafetyLimits::default();
        let allow = |target: [f64; 3]| {
            let mut m = monitor();
            m.check_move(t(0), target) == Verdict::Allow
        };
        assert!(allow([0.0, 0.0, l.z_floor_mm]));
        assert!(matches!(
            blocked(&monitor().check_move(t(0), [0.0, 0.0, l.z_floor_mm - 1e-6])),
            Some(Violation::BelowFloor { .. })
        ));
        for axis in 0..3 {
            for (bound, beyond) in [(l.box_min_mm[axis], -1e-6), (l.box_max_mm[axis], 1e-6)] {
                let mut target = [0.0, 0.0, 10.0];
                target[axis] = bound;
                if axis == 2 && bound < l.z_floor_mm {
                    continue;
                }
                assert!(allow(target), "axis {axis} at {bound}");
                target[axis] = bound + beyond;
                let verdict = monitor().check_move(t(0), target);
                assert!(
                    matches!(
                        blocked(&verdict),
                        Some(Violation::OutsideEnvelope { .. } | Violation::BelowFloor { .. })
                    ),
                    "axis {axis} beyond {bound}: {verdict:?}"
                );
            }
        }
        // Depth from the felt surface at z = 0: the limit itself passes.
        let mut m = touching();
        assert_eq!(
            m.check_move(t(1), [0.0, 0.0, -l.depth_limit_mm]),
            Verdict::Allow
        );
        let mut m = touching();
        assert!(matches!(
            blocked(&m.check_move(t(1), [0.0, 0.0, -l.depth_limit_mm - 1e-6])),
            Some(Violation::TooDeep { surface_z_mm, .. }) if *surface_z_mm == 0.0
        ));
        // A step exactly the longest allowed, from the reported position, then from the last
        // target when no position is known.
        let mut m = monitor();
        m.observe_robot(t(0), [0.0, 0.0, 10.0]);
        assert_eq!(
            m.check_move(t(1), [l.step_mm_max, 0.0, 10.0]),
            Verdict::Allow
        );
        // The step is the straight-line length: 30 along y and 40 along z is exactly 50 mm.
        let mut m = monitor();
        m.observe_robot(t(0), [0.0, 0.0, 10.0]);
        assert_eq!(m.check_move(t(1), [0.0, 30.0, 50.0]), Verdict::Allow);
        let mut m = monitor();
        m.observe_robot(t(0), [0.0, 0.0, 10.0]);
        let expected = 30.0f64.hypot(40.1);
        assert!(matches!(
            blocked(&m.check_move(t(1), [0.0, 30.0, 50.1])),
            Some(Violation::StepTooLong { step_mm, .. }) if (*step_mm - expected).abs() < 1e-12
        ));
        let mut m = monitor();
        assert_eq!(m.check_move(t(0), [0.0, 0.0, 10.0]), Verdict::Allow);
        assert_eq!(m.check_move(t(1), [0.0, 40.0, 10.0]), Verdict::Allow);
        assert!(matches!(
            blocked(&m.check_move(t(2), [0.0, 40.0 + l.step_mm_max + 0.01, 10.0])),
            Some(Violation::StepTooLong { .. })
        ));
    }

    /// The surface is the highest z at which the probe felt contact; the depth limit and the
    /// reported deepest penetration are measured from it.
    #[test]
    fn the_surface_is_the_highest_contact_and_depth_is_measured_from_it() {
        let l = SafetyLimits::default();
        let mut m = monitor();
        // Below the contact force, or with no position yet: no surface.
        m.observe_force(t(0), l.contact_force_n);
        assert_eq!(m.surface_z_mm(), None);
        m.observe_robot(t(0), [0.0, 0.0, 3.0]);
        m.observe_force(t(1), l.contact_force_n * 0.99);
        assert_eq!(m.surface_z_mm(), None);
        m.observe_force(t(2), l.contact_force_n);
        assert_eq!(m.surface_z_mm(), Some(3.0));
        // A deeper contact does not lower it; a higher one raises it.
        m.observe_robot(t(3), [0.0, 0.0, 1.0]);
        m.observe_force(t(3), 1.0);
        assert_eq!(m.surface_z_mm(), Some(3.0));
        m.observe_robot(t(4), [0.0, 0.0, 4.0]);
        m.observe_force(t(4), 1.0);
        assert_eq!(m.surface_z_mm(), Some(4.0));
        // The deepest penetration seen in robot states, from the surface.
        m.observe_robot(t(5), [0.0, 0.0, 1.5]);
        m.observe_robot(t(6), [0.0, 0.0, 2.5]);
        assert!(
            (m.max_depth_mm() - 2.5).abs() < 1e-12,
            "{}",
            m.max_depth_mm()
        );
        // A non-finite position is ignored.
        m.observe_robot(t(7), [0.0, f64::NAN, -50.0]);
        assert!((m.max_depth_mm() - 2.5).abs() < 1e-12);
        assert_eq!(m.retract_target_mm(), [0.0, 0.0, l.retract_z_mm]);
        assert_eq!(
            m.check_move(t(8), [0.0, 0.0, 4.0 - l.depth_limit_mm]),
            Verdict::Allow
        );
        assert!(matches!(
            blocked(&m.check_move(t(9), [0.0, 0.0, 4.0 - l.depth_limit_mm - 0.01])),
            Some(Violation::TooDeep { .. })
        ));
    }

    /// A force at the limit is allowed, above it latches, and the violation is reported once.
    #[test]
    fn the_force_limit_is_inclusive_and_reported_once() {
        let l = SafetyLimits::default();
        let mut m = touching();
        assert_eq!(m.observe_force(t(1), l.force_limit_n), None);
        assert!(m.latched().is_none());
        let over = l.force_limit_n + 0.01;
        assert_eq!(
            m.observe_force(t(2), over),
            Some(Violation::ForceLimit {
                force_n: over,
                limit_n: l.force_limit_n
            })
        );
        assert_eq!(m.observe_force(t(3), over + 1.0), None, "already latched");
        assert_eq!(m.observe_force(t(4), f64::NAN), None, "already latched");
        assert!(matches!(m.latched(), Some(Violation::ForceLimit { .. })));
    }

    /// Once latched only the monitor's own retract passes: straight up from where the robot is,
    /// to the retract height, clamped into the box; any other target is blocked with the
    /// latched violation.
    #[test]
    fn latched_only_the_straight_up_retract_passes() {
        let l = SafetyLimits::default();
        let mut m = monitor();
        assert_eq!(m.retract_target_mm(), [0.0, 0.0, l.retract_z_mm]);
        assert_eq!(m.check_move(t(0), [30.0, -20.0, 10.0]), Verdict::Allow);
        assert_eq!(
            m.retract_target_mm(),
            [30.0, -20.0, l.retract_z_mm],
            "from the last target while no position is known"
        );
        m.observe_robot(t(1), [31.0, -21.0, 9.0]);
        assert_eq!(m.retract_target_mm(), [31.0, -21.0, l.retract_z_mm]);
        m.observe_force(t(2), l.force_limit_n * 2.0);
        let latched = m.latched().cloned().expect("latched");
        for target in [
            [31.0, -21.0, 9.0],
            [31.0, -21.0, l.retract_z_mm + 1.0],
            [31.0 + 1e-3, -21.0, l.retract_z_mm],
            [31.0, -21.0 - 1e-3, l.retract_z_mm],
        ] {
            assert_eq!(
                blocked(&m.check_move(t(3), target)),
                Some(&latched),
                "{target:?}"
            );
        }
        assert_eq!(
            m.check_move(t(4), [31.0, -21.0, l.retract_z_mm]),
            Verdict::Allow
        );
        // Out of the box: the retract is clamped to its faces.
        let mut m = monitor();
        m.observe_robot(t(0), [250.0, -300.0, 9.0]);
        assert_eq!(
            m.retract_target_mm(),
            [l.box_max_mm[0], l.box_min_mm[1], l.retract_z_mm]
        );
    }

    /// Staleness counts from the later of arming and the last sample, exactly at the limit is
    /// not yet stale; the watch stops when disarmed, and a latched monitor announces and finds
    /// nothing more.
    #[test]
    fn staleness_counts_from_arming_and_stops_when_disarmed_or_latched() {
        let l = SafetyLimits::default();
        let sensor_ms = l.sensor_stale_ms as u64;
        let mut m = monitor();
        assert_eq!(m.poll_timeout(), None, "not armed");
        assert_eq!(m.tick(t(10_000)), None);
        // Samples long before arming count from the arming.
        m.observe_force(t(0), 0.0);
        m.observe_robot(t(0), [0.0, 0.0, 10.0]);
        m.arm(t(1000));
        m.observe_robot(t(1000 + sensor_ms), [0.0, 0.0, 10.0]);
        assert_eq!(m.tick(t(1000 + sensor_ms)), None, "exactly the limit");
        assert_eq!(
            m.check_move(t(1000 + sensor_ms), [0.0, 0.0, 10.0]),
            Verdict::Allow
        );
        assert!(matches!(
            blocked(&m.check_move(t(1001 + sensor_ms), [0.0, 0.0, 10.0])),
            Some(Violation::SensorStale { gap_ms, .. }) if (*gap_ms - (sensor_ms + 1) as f64).abs() < 1e-9
        ));
        assert_eq!(m.poll_timeout(), None, "latched");
        assert_eq!(m.tick(t(5000)), None, "latched");
        // Disarmed: no watch.
        let mut m = monitor();
        m.arm(t(0));
        m.disarm();
        assert_eq!(m.poll_timeout(), None);
        assert_eq!(m.tick(t(10_000)), None);
        assert_eq!(m.check_move(t(10_000), [0.0, 0.0, 10.0]), Verdict::Allow);
        // The robot's own limit, with fresh forces.
        let mut m = monitor();
        m.arm(t(0));
        let robot_ms = l.robot_stale_ms as u64;
        for k in 0..=robot_ms / 10 {
            m.observe_force(t(k * 10), 0.0);
        }
        assert_eq!(
            m.tick(t(robot_ms)),
            None,
            "a robot gap of exactly the limit"
        );
        m.observe_force(t(robot_ms + 1), 0.0);
        assert!(matches!(
            m.tick(t(robot_ms + 1)),
            Some(Violation::RobotStale { .. })
        ));
    }

    /// The overrun watch runs from the first iteration of an armed, unlatched monitor until the
    /// loop ends; its deadline is announced only while it runs.
    #[test]
    fn the_overrun_watch_runs_between_the_first_iteration_and_the_end_of_the_loop() {
        let l = SafetyLimits::default();
        let gap = l.iteration_gap_ms_max as u64;
        let alive = |m: &mut SafetyMonitor, now: u64| {
            m.observe_force(t(now), 0.0);
            m.observe_robot(t(now), [0.0, 0.0, 10.0]);
        };
        // Fresh samples every 10 ms from `from` to `to`, and no violation at any of them.
        let quiet = |m: &mut SafetyMonitor, from: u64, to: u64| {
            for now in (from..=to).step_by(10) {
                alive(m, now);
                assert_eq!(m.tick(t(now)), None, "{now}");
            }
        };
        // Iterations before arming start nothing.
        let mut m = monitor();
        m.observe_iteration(t(0));
        m.arm(t(10));
        quiet(&mut m, 10, 10 + 2 * gap);
        // Armed: the first iteration starts it, the end of the loop stops it.
        let mut m = monitor();
        m.arm(t(0));
        alive(&mut m, 0);
        m.observe_iteration(t(0));
        let with_watch = m.poll_timeout().expect("armed");
        m.end_iterations();
        let without = m.poll_timeout().expect("armed");
        assert!(with_watch <= without);
        quiet(&mut m, 0, 2 * gap);
        // A latched monitor does not restart it.
        let mut m = monitor();
        m.arm(t(0));
        alive(&mut m, 0);
        m.observe_force(t(0), f64::NAN);
        m.observe_iteration(t(1));
        m.rearm();
        m.arm(t(2));
        quiet(&mut m, 2, 2 + 2 * gap);
        // Exactly the gap after the last iteration is not yet an overrun.
        let mut m = monitor();
        m.arm(t(0));
        alive(&mut m, 0);
        m.observe_iteration(t(0));
        quiet(&mut m, 10, gap);
        alive(&mut m, gap + 1);
        assert!(matches!(
            m.tick(t(gap + 1)),
            Some(Violation::IterationOverrun { .. })
        ));
    }

    /// The monitor keeps the limits it was built with.
    #[test]
    fn the_monitor_reports_its_own_limits() {
        let limits = SafetyLimits {
            depth_limit_mm: 4.0,
            force_limit_n: 3.0,
            ..SafetyLimits::default()
        };
        let m = SafetyMonitor::new(limits.clone()).expect("valid");
        assert_eq!(m.limits(), &limits);
    }

    /// The box needs a positive extent on every axis (the error gives max − min), and the
    /// retract height must lie above the floor and inside the box.
    #[test]
    fn the_box_and_the_retract_height_are_checked_together() {
        let base = SafetyLimits::default();
        for axis in 0..3 {
            let mut flat = base.clone();
            flat.box_max_mm[axis] = flat.box_min_mm[axis];
            let err = flat.validate().expect_err("a flat box");
            assert!(err.field.ends_with(["x", "y", "z"][axis]), "{err}");
            assert_eq!(err.value, 0.0);
            let mut inverted = base.clone();
            inverted.box_min_mm[axis] = inverted.box_max_mm[axis] + 30.0;
            assert_eq!(inverted.validate().map_err(|e| e.value), Err(-30.0));
        }
        for (retract_z_mm, ok) in [
            (base.z_floor_mm, false),
            (base.z_floor_mm + 0.1, true),
            (base.box_max_mm[2], true),
            (base.box_max_mm[2] + 0.1, false),
        ] {
            let limits = SafetyLimits {
                retract_z_mm,
                ..base.clone()
            };
            assert_eq!(
                limits.validate().map_err(|e| e.field),
                if ok { Ok(()) } else { Err("retract_z_mm") },
                "{retract_z_mm}"
            );
        }
    }

    /// Each limit is checked against its own range, and the error names it.
    #[test]
    fn each_limit_has_its_range() {
        let base = SafetyLimits::default();
        assert_eq!(base.validate(), Ok(()));
        let cases: Vec<(SafetyLimits, &str)> = vec![
            (
                SafetyLimits {
                    depth_limit_mm: -0.1,
                    ..base
                },
                "depth_limit_mm",
            ),
            (
                SafetyLimits {
                    z_floor_mm: f64::NAN,
                    ..base
                },
                "z_floor_mm",
            ),
            (
                SafetyLimits {
                    step_mm_max: 0.0,
                    ..base
                },
                "step_mm_max",
            ),
            (
                SafetyLimits {
                    contact_force_n: 6.0,
                    ..base
                },
                "contact_force_n",
            ),
            (
                SafetyLimits {
                    force_limit_n: 51.0,
                    ..base
                },
                "force_limit_n",
            ),
            (
                SafetyLimits {
                    sensor_stale_ms: 0.0,
                    ..base
                },
                "sensor_stale_ms",
            ),
            (
                SafetyLimits {
                    robot_stale_ms: 0.5,
                    ..base
                },
                "robot_stale_ms",
            ),
        ];
        for (limits, field) in cases {
            assert_eq!(limits.validate().map_err(|e| e.field), Err(field));
        }
        // Every bound itself is allowed.
        for limits in [
            SafetyLimits {
                depth_limit_mm: 6.0,
                step_mm_max: 0.01,
                contact_force_n: 0.001,
                ..base
            },
            SafetyLimits {
                depth_limit_mm: 0.0,
                step_mm_max: 100.0,
                force_limit_n: 50.0,
                ..base
            },
            SafetyLimits {
                sensor_stale_ms: 0.1,
                robot_stale_ms: 1.0,
                ..base
            },
            SafetyLimits {
                sensor_stale_ms: 10_000.0,
                robot_stale_ms: 10_000.0,
                ..base
            },
        ] {
            assert_eq!(limits.validate(), Ok(()), "{limits:?}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(1000))]
        /// Whatever the command stream, nothing allowed is deeper than the limit or below the floor.
        #[test]
        fn nothing_allowed_is_too_deep(
            surface in -5.0..5.0_f64,
            targets in prop::collection::vec((-20.0..20.0_f64, -20.0..20.0_f64, -20.0..30.0_f64), 1..50),
        ) {
            let mut m = monitor();
            m.observe_robot(t(0), [0.0, 0.0, surface]);
            m.observe_force(t(0), 0.2);
            for (i, (x, y, z)) in targets.into_iter().enumerate() {
                let now = t(i as u64);
                if m.check_move(now, [x, y, z]) == Verdict::Allow {
                    prop_assert!(z >= m.limits().z_floor_mm);
                    prop_assert!(surface - z <= m.limits().depth_limit_mm + 1e-9);
                    m.observe_robot(now, [x, y, z]);
                }
            }
        }
    }
}
