//! The Cartesian safety envelope (pure): an absolute box, a depth floor and a maximum step length.
//!
//! The same check runs three times, independently: in the PC link before every outgoing move
//! ([`crate::fanuc::link::Link::send_move`]), in the robot emulator (`mock-hw`), and in the KAREL server
//! on the robot (`adapters/karel/palp_srv.kl`). It rejects, never clamps.

use crate::fanuc::wire::{Pose, RejectReason};
use thiserror::Error;

/// The envelope, in the fixed UFRAME/UTOOL, mm.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Envelope {
    /// Box minimum X in mm.
    pub x_min_mm: f64,
    /// Box maximum X in mm.
    pub x_max_mm: f64,
    /// Box minimum Y in mm.
    pub y_min_mm: f64,
    /// Box maximum Y in mm.
    pub y_max_mm: f64,
    /// Box minimum Z in mm.
    pub z_min_box_mm: f64,
    /// Box maximum Z in mm.
    pub z_max_mm: f64,
    /// Depth floor: no target below this Z in mm (usually above `z_min_box_mm`).
    pub z_floor_mm: f64,
    /// Maximum straight-line distance from the previous target in mm.
    pub step_max_mm: f64,
    /// Maximum commanded linear speed in mm/s.
    pub speed_max_mm_s: f64,
}

impl Default for Envelope {
    /// A 200 × 200 × 150 mm box above the phantom plate (Z = 0 at the plate top), floor 6 mm below
    /// the nominal tissue surface at Z = 40 mm, 2 mm steps, 25 mm/s.
    fn default() -> Self {
        Self {
            x_min_mm: 300.0,
            x_max_mm: 500.0,
            y_min_mm: -100.0,
            y_max_mm: 100.0,
            z_min_box_mm: 0.0,
            z_max_mm: 150.0,
            z_floor_mm: 34.0,
            step_max_mm: 2.0,
            speed_max_mm_s: 25.0,
        }
    }
}

/// Why a target violates the envelope.
#[derive(Debug, Clone, Copy, PartialEq, Error, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub enum EnvelopeError {
    /// A coordinate, speed or orientation is NaN or infinite.
    #[error("{field} is not a finite number")]
    NonFinite {
        /// The field.
        #[serde(with = "crate::fanuc::names")]
        field: crate::fanuc::names::Name,
    },
    /// Outside the absolute box.
    #[error(
        "target {axis} {value_mm:.3} mm is outside the box {axis} {min_mm:.3} .. {max_mm:.3} mm"
    )]
    OutsideBox {
        /// `x`, `y` or `z`.
        #[serde(with = "crate::fanuc::names")]
        axis: crate::fanuc::names::Name,
        /// The target value.
        value_mm: f64,
        /// Box minimum.
        min_mm: f64,
        /// Box maximum.
        max_mm: f64,
    },
    /// Below the depth floor.
    #[error("target z {z_mm:.3} mm is below the floor z {floor_mm:.3} mm")]
    BelowFloor {
        /// Target Z.
        z_mm: f64,
        /// Floor.
        floor_mm: f64,
    },
    /// Step from the previous target too long.
    #[error("a step of {step_mm:.3} mm is over the step limit {max_mm:.3} mm")]
    StepTooLong {
        /// Step length.
        step_mm: f64,
        /// Maximum.
        max_mm: f64,
    },
    /// Speed not in (0, max].
    #[error("speed {speed_mm_s:.3} mm/s is not in (0, {max_mm_s:.3}] mm/s")]
    Speed {
        /// Requested speed.
        speed_mm_s: f64,
        /// Maximum.
        max_mm_s: f64,
    },
}

impl EnvelopeError {
    /// The CART_MOVE_REPLY reason code a robot-side check reports for this violation.
    pub fn reject_reason(&self) -> RejectReason {
        match self {
            Self::NonFinite { .. } => RejectReason::InvalidValue,
            Self::OutsideBox { .. } => RejectReason::OutsideBox,
            Self::BelowFloor { .. } => RejectReason::BelowFloor,
            Self::StepTooLong { .. } => RejectReason::StepTooLong,
            Self::Speed { .. } => RejectReason::SpeedOutOfRange,
        }
    }
}

impl Envelope {
    /// Check a move to `target` at `speed_mm_s` from `previous` (the last commanded target, or the
    /// current pose when none). Order: finite, speed, box, floor, step.
    ///
    /// # Errors
    /// The first violated rule.
    pub fn check(
        &self,
        previous: &Pose,
        target: &Pose,
        speed_mm_s: f32,
    ) -> Result<(), EnvelopeError> {
        let values = [
            ("x_mm", target.x_mm),
            ("y_mm", target.y_mm),
            ("z_mm", target.z_mm),
            ("w_deg", target.w_deg),
            ("p_deg", target.p_deg),
            ("r_deg", target.r_deg),
            ("speed_mm_s", speed_mm_s),
        ];
        if let Some((field, _)) = values.iter().find(|(_, v)| !v.is_finite()) {
            return Err(EnvelopeError::NonFinite { field });
        }
        if !previous.is_finite() {
            return Err(EnvelopeError::NonFinite { field: "previous" });
        }
        let speed = f64::from(speed_mm_s);
        if speed <= 0.0 || speed > self.speed_max_mm_s {
            return Err(EnvelopeError::Speed {
                speed_mm_s: speed,
                max_mm_s: self.speed_max_mm_s,
            });
        }
        let axes = [
            ("x", f64::from(target.x_mm), self.x_min_mm, self.x_max_mm),
            ("y", f64::from(target.y_mm), self.y_min_mm, self.y_max_mm),
            (
                "z",
                f64::from(target.z_mm),
                self.z_min_box_mm,
                self.z_max_mm,
            ),
        ];
        for (axis, value_mm, min_mm, max_mm) in axes {
            if !(min_mm..=max_mm).contains(&value_mm) {
                return Err(EnvelopeError::OutsideBox {
                    axis,
                    value_mm,
                    min_mm,
                    max_mm,
                });
            }
        }
        let z_mm = f64::from(target.z_mm);
        if z_mm < self.z_floor_mm {
            return Err(EnvelopeError::BelowFloor {
                z_mm,
                floor_mm: self.z_floor_mm,
            });
        }
        let step_mm = previous.distance_mm(target);
        if step_mm > self.step_max_mm {
            return Err(EnvelopeError::StepTooLong {
                step_mm,
                max_mm: self.step_max_mm,
            });
        }
        Ok(())
    }

    /// True when the position of `pose` lies inside the box and not below the floor (no step or
    /// speed rule).
    pub fn contains(&self, pose: &Pose) -> bool {
        let (x, y, z) = (
            f64::from(pose.x_mm),
            f64::from(pose.y_mm),
            f64::from(pose.z_mm),
        );
        (self.x_min_mm..=self.x_max_mm).contains(&x)
            && (self.y_min_mm..=self.y_max_mm).contains(&y)
            && (self.z_min_box_mm..=self.z_max_mm).contains(&z)
            && z >= self.z_floor_mm
    }
}
