//! The controller's inputs and outputs: plain data, `Clone + PartialEq + serde`.

use serde::{Deserialize, Serialize};

use crate::surface::{SurfaceEstimate, SurfaceFitFailure};
use crate::time::Timestamp;

/// What the trial does after contact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Static indentation to `static_indentation.depth_mm`; its stiffness becomes the threshold of later runs.
    Static,
    /// The autonomous AR-modulated loop; `threshold_kpa` comes from a previous static run.
    Autonomous {
        /// Stiffness that starts the post-threshold window (kPa).
        threshold_kpa: f64,
        /// The surface z a previous static run at the same site estimated (user frame, mm), carried
        /// like the threshold. `None`: the trial fits its own approach and seeding points.
        #[serde(default)]
        surface_z_mm: Option<f64>,
    },
}

impl Mode {
    /// Its short, stable name: the snake_case tag it serialises with (`static`, `autonomous`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Static => "static",
            Self::Autonomous { .. } => "autonomous",
        }
    }

    /// The autonomous trial that follows a static one at the same site: the static stiffness as its
    /// threshold, the static surface estimate carried. `None` if the static trial gave no stiffness.
    #[must_use]
    pub fn after_static(summary: &Summary) -> Option<Self> {
        Some(Self::Autonomous {
            threshold_kpa: summary.threshold_kpa?,
            surface_z_mm: summary.surface.as_deref().map(|s| s.z_mm),
        })
    }
}

/// Everything the outside world tells the controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Input {
    /// One force sample. `fz_n` is the normal force in the surface frame, compressive positive; `sample_time` is
    /// when it was measured (on the same clock as `now`). NaN/±inf end the trial with a sensor fault.
    Force {
        /// Measurement time.
        sample_time: Timestamp,
        /// Normal force (N), compressive positive.
        fz_n: f64,
    },
    /// Robot position feedback (user frame, mm). Used as a second safety check on depth and floor.
    RobotState {
        /// Tool position `[x, y, z]` in mm.
        position_mm: [f64; 3],
        /// Whether the robot reports motion.
        in_motion: bool,
    },
    /// The robot accepted command `seq`.
    MoveAccepted {
        /// Sequence number of the command.
        seq: u32,
    },
    /// The robot refused command `seq`.
    MoveRejected {
        /// Sequence number of the command.
        seq: u32,
        /// The robot's reason, verbatim.
        reason: String,
    },
    /// The robot reached the target of command `seq`.
    MoveDone {
        /// Sequence number of the command.
        seq: u32,
    },
    /// The robot reports a fault (E-stop, servo off, alarm, link lost).
    RobotFault {
        /// Description.
        reason: String,
    },
    /// The sensor reports a fault (saturation, link lost, bad status word).
    SensorFault {
        /// Description.
        reason: String,
    },
    /// Nothing new: a deadline may have passed (same as [`crate::Controller::handle_timeout`]).
    Timeout,
}

/// What a move is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum MoveKind {
    /// To the start pose.
    ToStart,
    /// One approach step toward the surface.
    Approach,
    /// One static-indentation step.
    StaticStep,
    /// One of the seeding steps that initialise the AR model.
    Seed,
    /// One normal step of exactly ±`autonomous.step_mm` (with the lateral position at command time).
    Step,
    /// A pure lateral move (normal position unchanged) while holding after the tolerance was met.
    Lateral,
    /// Straight up, away from the tissue.
    Retract,
}

impl MoveKind {
    /// Its short, stable name: the snake_case tag it serialises with (`to_start`, `approach`,
    /// `static_step`, `seed`, `step`, `lateral`, `retract`).
    pub fn name(self) -> &'static str {
        match self {
            Self::ToStart => "to_start",
            Self::Approach => "approach",
            Self::StaticStep => "static_step",
            Self::Seed => "seed",
            Self::Step => "step",
            Self::Lateral => "lateral",
            Self::Retract => "retract",
        }
    }
}

/// A robot command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Command {
    /// Move the tool to `target_mm` (user frame) at `speed_mm_s`. The robot answers with `MoveAccepted` (optional),
    /// then `MoveDone` or `MoveRejected`, quoting `seq`.
    MoveTo {
        /// Sequence number, starting at 1, +1 per command.
        seq: u32,
        /// Target `[x, y, z]` in mm.
        target_mm: [f64; 3],
        /// Speed in mm/s.
        speed_mm_s: f64,
        /// Purpose.
        kind: MoveKind,
    },
    /// Abort the move in flight; always followed by the retract `MoveTo` that supersedes it.
    Stop,
}

/// Controller phases, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Moving to the start pose.
    MovingToStart,
    /// Stepping down until contact.
    Approaching,
    /// Static: stepping to the static depth.
    StaticIndenting,
    /// Static: holding before measuring.
    StaticSettling,
    /// Static: averaging force samples.
    StaticMeasuring,
    /// Autonomous: the seeding steps.
    Seeding,
    /// Autonomous: the iteration loop.
    Palpating,
    /// Retracting after an ending.
    Retracting,
    /// Done; nothing moves any more.
    Finished,
}

impl std::fmt::Display for Phase {
    /// The phase in words (`moving to the start pose`, `palpating`, …).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::MovingToStart => "moving to the start pose",
            Self::Approaching => "approaching",
            Self::StaticIndenting => "indenting",
            Self::StaticSettling => "settling",
            Self::StaticMeasuring => "measuring",
            Self::Seeding => "seeding",
            Self::Palpating => "palpating",
            Self::Retracting => "retracting",
            Self::Finished => "finished",
        })
    }
}

/// One autonomous iteration, reported when its budget ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationRecord {
    /// 0-based iteration index.
    pub iteration: u32,
    /// End of the iteration (its deadline).
    pub t: Timestamp,
    /// Depth of the last completed move (mm below the detected contact).
    pub depth_mm: f64,
    /// The depth the stiffness inversion used: below `stiffness.depth_reference` (mm).
    pub indentation_mm: f64,
    /// Lateral offset of the last completed move (mm).
    pub lateral_mm: f64,
    /// Latest accepted force sample (N).
    pub force_n: f64,
    /// The AR target F* of this iteration (N).
    pub predicted_force_n: f64,
    /// Stiffness at the end of the iteration; `None` below the minimum contact depth or without positive force.
    pub stiffness_kpa: Option<f64>,
    /// Normal steps commanded in this iteration.
    pub steps_in_iteration: u32,
    /// Pure lateral moves commanded in this iteration.
    pub lateral_moves: u32,
    /// Whether |F − F*| ≤ tolerance was met.
    pub reached_tolerance: bool,
    /// Whether a step was refused by the depth limit, the floor or the minimum depth.
    pub limited: bool,
}

/// Non-fatal conditions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Warning {
    /// A step deeper than the depth limit or below the floor was refused (never commanded).
    DepthLimitHeld {
        /// Iteration.
        iteration: u32,
        /// The depth the step would have reached (mm).
        requested_depth_mm: f64,
    },
    /// A step shallower than `autonomous.min_depth_mm` was refused.
    MinDepthHeld {
        /// Iteration.
        iteration: u32,
        /// The depth the step would have reached (mm).
        requested_depth_mm: f64,
    },
    /// The caller was late: whole iterations passed without a `handle` call and were skipped.
    IterationsSkipped {
        /// How many.
        count: u64,
    },
    /// The contact-point fit gave no estimate; depth is measured from the detected contact.
    SurfaceFitFailed {
        /// Why.
        failure: SurfaceFitFailure,
    },
    /// A carried surface estimate lies farther than `surface_fit.max_offset_mm` from this trial's
    /// detected contact (the phantom moved, or another site): it is not used.
    CarriedSurfaceRejected {
        /// The carried z (mm).
        surface_z_mm: f64,
        /// This trial's detected contact (mm).
        detected_z_mm: f64,
    },
}

/// Why the trial ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum EndReason {
    /// Autonomous: the post-threshold window elapsed.
    Completed,
    /// Static: measured.
    StaticComplete,
    /// `limits.max_trial_s` elapsed (autonomous: threshold never reached, or window longer than the trial).
    MaxDuration,
    /// A force sample exceeded `limits.force_limit_n`.
    ForceLimit {
        /// The sample (N).
        force_n: f64,
    },
    /// No accepted force sample within `limits.sensor_stale_ms`.
    SensorStale {
        /// Age of the newest accepted sample when the bound expired (ms); `None` if none ever arrived.
        age_ms: Option<f64>,
    },
    /// A non-finite force or a reported sensor fault.
    SensorFault {
        /// Description.
        reason: String,
    },
    /// The robot rejected a command.
    RobotRejected {
        /// The command.
        seq: u32,
        /// The robot's reason.
        reason: String,
    },
    /// The robot reported a fault or a non-finite position.
    RobotFault {
        /// Description.
        reason: String,
    },
    /// The robot did not accept or complete a command in time.
    RobotTimeout {
        /// The command.
        seq: u32,
    },
    /// No contact within `contact.max_approach_mm`.
    ContactNotFound {
        /// Descent below the start pose when giving up (mm).
        travelled_mm: f64,
    },
    /// The next approach or static step would go below `geometry.z_floor_mm`.
    FloorReached {
        /// The refused target z (mm).
        z_mm: f64,
    },
    /// The robot reported a position beyond the depth limit or the floor (by more than the tolerance).
    DepthLimit {
        /// Reported z (mm).
        z_mm: f64,
    },
}

impl EndReason {
    /// Its short, stable name: the snake_case tag it serialises with (`completed`,
    /// `static_complete`, `force_limit`, …).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Completed => "completed",
            Self::StaticComplete => "static_complete",
            Self::MaxDuration => "max_duration",
            Self::ForceLimit { .. } => "force_limit",
            Self::SensorStale { .. } => "sensor_stale",
            Self::SensorFault { .. } => "sensor_fault",
            Self::RobotRejected { .. } => "robot_rejected",
            Self::RobotFault { .. } => "robot_fault",
            Self::RobotTimeout { .. } => "robot_timeout",
            Self::ContactNotFound { .. } => "contact_not_found",
            Self::FloorReached { .. } => "floor_reached",
            Self::DepthLimit { .. } => "depth_limit",
        }
    }

    /// The ending in words, with units (for people; [`EndReason::name`] is for machines).
    pub fn describe(&self) -> String {
        match self {
            Self::Completed => "completed: the post-threshold window elapsed".into(),
            Self::StaticComplete => "static indentation measured".into(),
            Self::MaxDuration => "maximum trial duration reached (threshold not met)".into(),
            Self::ForceLimit { force_n } => {
                format!("force limit: a sample of {force_n:.3} N exceeded the limit")
            }
            Self::SensorStale { age_ms: Some(age) } => {
                format!("sensor stale: the newest sample was {age:.1} ms old")
            }
            Self::SensorStale { age_ms: None } => "sensor stale: no sample ever arrived".into(),
            Self::SensorFault { reason } => format!("sensor fault: {reason}"),
            Self::RobotRejected { seq, reason } => {
                format!("the robot rejected move {seq}: {reason}")
            }
            Self::RobotFault { reason } => format!("robot fault: {reason}"),
            Self::RobotTimeout { seq } => {
                format!("the robot did not accept or complete move {seq} in time")
            }
            Self::ContactNotFound { travelled_mm } => {
                format!("no contact found after {travelled_mm:.2} mm of approach")
            }
            Self::FloorReached { z_mm } => {
                format!("the next step would go below the floor (z = {z_mm:.3} mm)")
            }
            Self::DepthLimit { z_mm } => {
                format!("the robot reported z = {z_mm:.3} mm, beyond the depth limit or the floor")
            }
        }
    }
}

/// Events for logs, traces and tests.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Event {
    /// The phase changed.
    PhaseChanged {
        /// When.
        t: Timestamp,
        /// The new phase.
        phase: Phase,
    },
    /// The surface was found: depth 0 is this z.
    ContactFound {
        /// When.
        t: Timestamp,
        /// Contact z (mm): the approach target at which the force first exceeded the threshold.
        z_mm: f64,
        /// That force (N).
        force_n: f64,
        /// Descent from the start pose (mm).
        travelled_mm: f64,
    },
    /// A seeding force was recorded and pushed into the AR history.
    Seed {
        /// When.
        t: Timestamp,
        /// 0-based.
        index: u32,
        /// Depth (mm).
        depth_mm: f64,
        /// Force (N).
        force_n: f64,
    },
    /// An autonomous iteration ended.
    Iteration(IterationRecord),
    /// Stiffness first reached the threshold; the post-threshold window starts.
    ThresholdReached {
        /// When (the end of the iteration).
        t: Timestamp,
        /// Iteration.
        iteration: u32,
        /// Its stiffness (kPa).
        stiffness_kpa: f64,
        /// The threshold (kPa).
        threshold_kpa: f64,
    },
    /// The surface estimate this trial measures stiffness depth from (and whose height, if above the
    /// detected contact, the depth limit is measured from).
    SurfaceEstimated {
        /// When.
        t: Timestamp,
        /// The estimate.
        estimate: SurfaceEstimate,
    },
    /// The static measurement.
    StaticResult {
        /// When.
        t: Timestamp,
        /// Depth (mm).
        depth_mm: f64,
        /// Mean force over the measuring window (N).
        force_n: f64,
        /// Stiffness (kPa), the threshold for autonomous runs.
        stiffness_kpa: Option<f64>,
        /// Samples averaged.
        samples: u32,
    },
    /// The trial is ending; the retract follows.
    Ending {
        /// When.
        t: Timestamp,
        /// Why.
        reason: EndReason,
    },
    /// Something worth knowing that does not end the trial.
    Warning {
        /// When.
        t: Timestamp,
        /// What.
        warning: Warning,
    },
}

/// Distribution of normal steps per iteration.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct StepStats {
    /// Fewest steps in one iteration.
    pub min: u32,
    /// Most steps in one iteration.
    pub max: u32,
    /// Mean.
    pub mean: f64,
    /// `histogram[k]` = iterations with k steps; the last bucket collects 15 or more.
    pub histogram: Vec<u32>,
}

/// Figures of a finished trial.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Summary {
    /// Autonomous: the threshold passed in; static: the measured stiffness.
    pub threshold_kpa: Option<f64>,
    /// When the threshold was first reached.
    pub threshold_reached_at: Option<Timestamp>,
    /// Mean stiffness over the post-threshold window (from the threshold iteration on, inclusive).
    pub stiffness_mean_kpa: Option<f64>,
    /// Sample variance (n − 1) over the same window; `None` below 2 samples.
    pub stiffness_variance_kpa2: Option<f64>,
    /// Stiffness values in the window.
    pub window_samples: u32,
    /// From `Controller::new` to the end (s).
    pub duration_s: f64,
    /// Deepest commanded depth below contact (mm).
    pub max_depth_mm: f64,
    /// Contact z, if found.
    pub contact_z_mm: Option<f64>,
    /// The surface estimate, if the trial made or was given one (boxed: it is rare and large next
    /// to the other outputs).
    pub surface: Option<Box<SurfaceEstimate>>,
    /// Force samples accepted.
    pub force_samples: u64,
    /// Force samples ignored (older than the newest, from the future, or older than the staleness bound).
    pub ignored_samples: u64,
    /// Autonomous iterations completed.
    pub iterations: u32,
    /// Normal steps per iteration.
    pub steps_per_iteration: StepStats,
    /// Iterations in which |F − F*| ≤ tolerance was met.
    pub tolerance_reached_iterations: u32,
    /// Steps refused by the depth limit, floor or minimum depth.
    pub limited_steps: u32,
    /// Whether the robot confirmed the retract.
    pub retract_confirmed: bool,
    /// Events dropped because the output queue was full (the caller did not drain `poll`).
    pub dropped_events: u64,
}

/// The final output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// Why it ended.
    pub reason: EndReason,
    /// Figures.
    pub summary: Summary,
}

/// Everything `poll` yields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Output {
    /// Send this to the robot.
    Command(Command),
    /// Log this.
    Event(Event),
    /// The trial is over; nothing follows.
    Finished(Outcome),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct Tagged {
        kind: MoveKind,
    }

    #[test]
    fn every_move_kind_is_named_as_it_serialises() {
        let kinds = [
            MoveKind::ToStart,
            MoveKind::Approach,
            MoveKind::StaticStep,
            MoveKind::Seed,
            MoveKind::Step,
            MoveKind::Lateral,
            MoveKind::Retract,
        ];
        for kind in kinds {
            let text = toml::to_string(&Tagged { kind }).expect("toml");
            assert_eq!(text.trim(), format!("kind = \"{}\"", kind.name()));
        }
        assert_eq!(MoveKind::ToStart.name(), "to_start");
    }

    #[test]
    fn modes_are_named_by_their_tag() {
        assert_eq!(Mode::Static.name(), "static");
        let autonomous = Mode::Autonomous {
            threshold_kpa: 40.0,
            surface_z_mm: None,
        };
        assert_eq!(autonomous.name(), "autonomous");
        let text = toml::to_string(&autonomous).expect("toml");
        assert!(text.contains("[autonomous]"), "{text}");
    }
}
