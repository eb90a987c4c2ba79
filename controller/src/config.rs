//! Configuration: every parameter of the trial, with the paper's values (or a documented harness choice) as the
//! default. `docs/controller.md` lists each field with its source.
//!
//! Frame: the robot user frame, millimetres, z up. The start pose is above the surface and the probe descends in
//! −z; `depth_mm = contact_z_mm − z_mm`. All durations are `f64` milliseconds or seconds so that a negative or NaN
//! value is a validation error naming the field rather than a parse error.

use serde::{Deserialize, Serialize};

use crate::ar::{ArError, ArModel, ArSign, MAX_ORDER, Roots};
use crate::stiffness::StiffnessFormula;

/// The hard ceiling for `limits.depth_limit_mm`, the paper's 6 mm: `validate` rejects a depth limit above it.
pub const DEPTH_LIMIT_MAX_MM: f64 = 6.0;

/// The whole trial configuration.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Where the probe starts and which way it oscillates.
    pub geometry: Geometry,
    /// Surface detection.
    pub contact: Contact,
    /// The static-indentation baseline.
    pub static_indentation: StaticIndentation,
    /// The autonomous (AR-modulated) loop.
    pub autonomous: Autonomous,
    /// The auto-regressive force model.
    pub ar: Ar,
    /// Stiffness estimation.
    pub stiffness: Stiffness,
    /// The contact-point fit that locates the surface.
    pub surface_fit: SurfaceFit,
    /// Safety limits and watchdogs.
    pub limits: Limits,
    /// Commanded speeds.
    pub speeds: Speeds,
}

/// Lateral oscillation axis in the user frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LateralAxis {
    /// Along x (default).
    #[default]
    X,
    /// Along y.
    Y,
}

impl LateralAxis {
    /// Index into `[x, y, z]`.
    pub const fn index(self) -> usize {
        match self {
            Self::X => 0,
            Self::Y => 1,
        }
    }
}

/// How `autonomous.lateral_range_mm` is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LateralRange {
    /// The range is peak-to-peak: offset = (range/2)·sin(2πft), ±1 mm for 2 mm (default).
    #[default]
    PeakToPeak,
    /// The range is the amplitude: offset = range·sin(2πft), ±2 mm for 2 mm.
    Amplitude,
}

/// What is pushed into the AR history at the end of each iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArFeedback {
    /// The force measured at the end of the iteration (default; the "reactive" reading).
    #[default]
    Measured,
    /// The model's own prediction (a free-running AR series; with c = 0 it decays toward 0).
    Predicted,
}

/// Start pose and frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Geometry {
    /// Start pose `[x, y, z]` in mm, above the surface. Harness choice: `[0, 0, 10]`.
    pub start_mm: [f64; 3],
    /// Absolute floor: no commanded z below this, in any phase. Harness choice: −10 mm.
    pub z_floor_mm: f64,
    /// Lateral oscillation axis. Default x.
    pub lateral_axis: LateralAxis,
    /// Clearance added above the last commanded z when retracting (the retract goes to
    /// `max(start z, last z + this)`, straight up). Harness choice: 10 mm.
    pub retract_height_mm: f64,
}

impl Default for Geometry {
    fn default() -> Self {
        Self {
            start_mm: [0.0, 0.0, 10.0],
            z_floor_mm: -10.0,
            lateral_axis: LateralAxis::X,
            retract_height_mm: 10.0,
        }
    }
}

/// Surface detection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Contact {
    /// Contact when a fresh force sample exceeds this (N). The paper gives 0.02 N.
    pub threshold_n: f64,
    /// Approach step (mm). Harness choice: 0.1 mm (contact overshoot ≤ one step).
    pub approach_step_mm: f64,
    /// Give up (ContactNotFound) after this much descent below the start pose (mm). Harness choice: 30 mm.
    pub max_approach_mm: f64,
}

impl Default for Contact {
    fn default() -> Self {
        Self {
            threshold_n: 0.02,
            approach_step_mm: 0.1,
            max_approach_mm: 30.0,
        }
    }
}

/// Static indentation (the baseline that yields the stiffness threshold).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StaticIndentation {
    /// Final depth (mm). Paper: 5 mm.
    pub depth_mm: f64,
    /// Step toward it (mm); the last step is shortened to land exactly on `depth_mm`. Harness choice: 0.25 mm.
    pub step_mm: f64,
    /// Hold before measuring (ms). Harness choice: 1000 ms.
    pub settle_ms: f64,
    /// Average the force samples taken during this window after settling (ms). Harness choice: 200 ms.
    pub measure_ms: f64,
}

impl Default for StaticIndentation {
    fn default() -> Self {
        Self {
            depth_mm: 5.0,
            step_mm: 0.25,
            settle_ms: 1000.0,
            measure_ms: 200.0,
        }
    }
}

/// The autonomous loop (paper Fig. 5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Autonomous {
    /// Normal step (mm); also the seeding step. Paper: 0.25 mm.
    pub step_mm: f64,
    /// Stop stepping within an iteration once |F − F*| ≤ this (N). Paper: 0.01 N (unreachable by 0.25 mm steps on
    /// most tissue: expect limit cycling).
    pub tolerance_n: f64,
    /// Iteration budget (ms). Paper: 120 ms.
    pub iteration_ms: f64,
    /// Lateral frequency (Hz). Paper: 1.8 Hz.
    pub lateral_frequency_hz: f64,
    /// Lateral range (mm), read per `lateral_range`. Paper: 2 mm.
    pub lateral_range_mm: f64,
    /// Peak-to-peak (default) or amplitude.
    pub lateral_range: LateralRange,
    /// Run this long after stiffness first reaches the threshold (s). Paper: 30 s.
    pub post_threshold_window_s: f64,
    /// Never step shallower than this depth (mm); such a step is refused. Harness choice: 0 (the contact point).
    pub min_depth_mm: f64,
    /// After the tolerance is met, keep following the lateral sinusoid with pure lateral moves until the iteration
    /// ends. Harness choice: true.
    pub lateral_while_holding: bool,
    /// What the AR model is fed at the end of every iteration. Default: measured force.
    pub ar_feedback: ArFeedback,
}

impl Default for Autonomous {
    fn default() -> Self {
        Self {
            step_mm: 0.25,
            tolerance_n: 0.01,
            iteration_ms: 120.0,
            lateral_frequency_hz: 1.8,
            lateral_range_mm: 2.0,
            lateral_range: LateralRange::PeakToPeak,
            post_threshold_window_s: 30.0,
            min_depth_mm: 0.0,
            lateral_while_holding: true,
            ar_feedback: ArFeedback::Measured,
        }
    }
}

impl Autonomous {
    /// Lateral amplitude (mm) after applying [`LateralRange`].
    pub fn lateral_amplitude_mm(&self) -> f64 {
        match self.lateral_range {
            LateralRange::PeakToPeak => self.lateral_range_mm / 2.0,
            LateralRange::Amplitude => self.lateral_range_mm,
        }
    }
}

/// The AR force model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ar {
    /// A-polynomial `[1, a1, …, an]`. Paper: `[1, −1.706, 0.721]`. The order n is also the number of seeding steps.
    pub a: Vec<f64>,
    /// Constant c (N). Paper: present, value not given; default 0.
    pub c: f64,
    /// White-noise σ (N). Default 0.
    pub noise_sigma_n: f64,
    /// Seed of the ChaCha8 noise generator.
    pub seed: u64,
    /// Sign convention. Default MATLAB.
    pub sign: ArSign,
    /// Accept roots with |z| ≥ 1.
    pub allow_unstable: bool,
    /// The period the coefficients were identified at (ms). If it differs from `autonomous.iteration_ms`, the poles
    /// are re-discretised (`z^(Δt_new/Δt_old)`) and c rescaled to keep the steady state. Default 120 ms (as used).
    pub sample_period_ms: f64,
}

impl Default for Ar {
    fn default() -> Self {
        Self {
            a: vec![1.0, -1.706, 0.721],
            c: 0.0,
            noise_sigma_n: 0.0,
            seed: 0,
            sign: ArSign::Matlab,
            allow_unstable: false,
            sample_period_ms: 120.0,
        }
    }
}

/// Stiffness estimation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Stiffness {
    /// Indenter radius R (mm). 4 mm = the 8 mm sphere read as a diameter (the paper's text says "radius").
    pub indenter_radius_mm: f64,
    /// Poisson ratio ν. Paper: 0.5.
    pub poisson: f64,
    /// No stiffness below this depth (mm) or for a non-positive force. Harness choice: 0.25 mm (one step).
    pub min_contact_depth_mm: f64,
    /// Hertz inversion (default) or the paper's Eq. 2 (identical at ν = 0.5).
    pub formula: StiffnessFormula,
    /// Where the indentation depth of the inversion is measured from. Harness choice: the fitted
    /// surface (`docs/controller.md` §4).
    pub depth_reference: DepthReference,
}

/// The zero of the depth that the stiffness inversion divides by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthReference {
    /// The surface estimated by the contact-point fit (`surface_fit`), or the detected contact when
    /// the trial has no estimate (default).
    #[default]
    Fitted,
    /// The detected contact: the approach target at which the force first exceeded
    /// `contact.threshold_n` (the literal reading; it lies below the surface).
    Detected,
}

/// The contact-point fit: `F = k·(z0 − z)^n` to the rest points near the detected contact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SurfaceFit {
    /// The exponent n, fixed. 1.5: Hertz, the law the stiffness inversion assumes.
    pub exponent: f64,
    /// Only points with at least this force are fitted (N). Harness choice: 0.01 N, ≈ 3 standard
    /// deviations of the Nano17's 1/320 N resolution-level noise.
    pub noise_floor_n: f64,
    /// Only points at most this far below the detected contact are fitted (mm). Harness choice: 1 mm,
    /// where a finite block still follows the d^{3/2} law closely (deeper, its thickness and large
    /// strains stiffen the curve, and a fixed-exponent fit would place the surface too low), and far
    /// above the paper's nodules (their tops are 5 mm deep).
    pub fit_depth_mm: f64,
    /// The surface is searched at most this far above the detected contact (mm), and points up to
    /// this height are fitted. Harness choice: 2 mm (0.02 N needs ≈ 1 mm of indentation on the
    /// softest silicone of the reference table, 5.4 kPa).
    pub max_offset_mm: f64,
    /// Fewest usable points for a fit (at least 3: two unknowns and a residual). Harness choice: 4.
    pub min_points: u32,
}

impl Default for SurfaceFit {
    fn default() -> Self {
        Self {
            exponent: 1.5,
            noise_floor_n: 0.01,
            fit_depth_mm: 1.0,
            max_offset_mm: 2.0,
            min_points: 4,
        }
    }
}

impl Default for Stiffness {
    fn default() -> Self {
        Self {
            indenter_radius_mm: 4.0,
            poisson: 0.5,
            min_contact_depth_mm: 0.25,
            formula: StiffnessFormula::Hertz,
            depth_reference: DepthReference::Fitted,
        }
    }
}

/// Safety limits and watchdogs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// Maximum depth below the contact point (mm), at most [`DEPTH_LIMIT_MAX_MM`]. Paper: 6 mm.
    pub depth_limit_mm: f64,
    /// A force sample above this ends the trial at once (N). Harness choice: 5 N.
    pub force_limit_n: f64,
    /// Maximum trial duration from `Controller::new` (s). Harness choice: 120 s.
    pub max_trial_s: f64,
    /// End if no accepted force sample is newer than this (ms). Harness choice: 100 ms (≈ 100 Net F/T samples).
    pub sensor_stale_ms: f64,
    /// A command must be accepted (or done) within this (ms). Harness choice: 500 ms.
    pub robot_reply_timeout_ms: f64,
    /// A command must be done within this (ms). Harness choice: 10 000 ms.
    pub move_timeout_ms: f64,
    /// A reported robot position more than this beyond the depth limit or floor ends the trial (mm). 0.5 mm.
    pub position_tolerance_mm: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            depth_limit_mm: DEPTH_LIMIT_MAX_MM,
            force_limit_n: 5.0,
            max_trial_s: 120.0,
            sensor_stale_ms: 100.0,
            robot_reply_timeout_ms: 500.0,
            move_timeout_ms: 10_000.0,
            position_tolerance_mm: 0.5,
        }
    }
}

/// Commanded speeds (mm/s). Harness choices; the paper gives none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Speeds {
    /// To the start pose. 10 mm/s.
    pub travel_mm_s: f64,
    /// Approach steps. 2 mm/s.
    pub approach_mm_s: f64,
    /// Static, seeding, normal and lateral steps. 25 mm/s (above the 11.3 mm/s peak lateral speed).
    pub step_mm_s: f64,
    /// Retract. 10 mm/s.
    pub retract_mm_s: f64,
}

impl Default for Speeds {
    fn default() -> Self {
        Self {
            travel_mm_s: 10.0,
            approach_mm_s: 2.0,
            step_mm_s: 25.0,
            retract_mm_s: 10.0,
        }
    }
}

/// Highest speed the config accepts (mm/s).
pub const SPEED_MAX_MM_S: f64 = 250.0;

/// A configuration error naming the field and what it allows.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// A numeric field is NaN, infinite or outside its range.
    #[error("{field} = {value} is outside the allowed range {allowed}")]
    OutOfRange {
        /// Dotted field path, e.g. `limits.depth_limit_mm`.
        field: &'static str,
        /// The value found.
        value: f64,
        /// The allowed range, human readable.
        allowed: &'static str,
    },
    /// Two fields contradict each other.
    #[error("{field} = {value} must be {relation} {other} = {other_value}")]
    Relation {
        /// The field reported.
        field: &'static str,
        /// Its value.
        value: f64,
        /// e.g. "below", "at most".
        relation: &'static str,
        /// The field it is compared with.
        other: &'static str,
        /// That field's value.
        other_value: f64,
    },
    /// The AR polynomial has the wrong shape.
    #[error("ar.a: {0}")]
    ArShape(ArError),
    /// The AR model is unstable and `ar.allow_unstable` is false.
    #[error(
        "ar.a is unstable under ar.sign: roots {roots} (every |z| must be < 1, or set ar.allow_unstable)"
    )]
    UnstableAr {
        /// Every root.
        roots: Roots,
    },
}

fn finite_in(
    field: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    lo_open: bool,
    allowed: &'static str,
) -> Result<(), ConfigError> {
    let lo_ok = if lo_open { value > lo } else { value >= lo };
    if value.is_finite() && lo_ok && value <= hi {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            field,
            value,
            allowed,
        })
    }
}

fn positive(
    field: &'static str,
    value: f64,
    hi: f64,
    allowed: &'static str,
) -> Result<(), ConfigError> {
    finite_in(field, value, 0.0, hi, true, allowed)
}

impl Config {
    /// Check every field; the first violation is returned.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let g = &self.geometry;
        for (field, v) in [
            ("geometry.start_mm[0]", g.start_mm[0]),
            ("geometry.start_mm[1]", g.start_mm[1]),
            ("geometry.start_mm[2]", g.start_mm[2]),
        ] {
            finite_in(field, v, -10_000.0, 10_000.0, false, "[-10000, 10000] mm")?;
        }
        finite_in(
            "geometry.z_floor_mm",
            g.z_floor_mm,
            -10_000.0,
            10_000.0,
            false,
            "[-10000, 10000] mm",
        )?;
        if g.z_floor_mm >= g.start_mm[2] {
            return Err(ConfigError::Relation {
                field: "geometry.z_floor_mm",
                value: g.z_floor_mm,
                relation: "below",
                other: "geometry.start_mm[2]",
                other_value: g.start_mm[2],
            });
        }
        positive(
            "geometry.retract_height_mm",
            g.retract_height_mm,
            1000.0,
            "(0, 1000] mm",
        )?;

        let c = &self.contact;
        positive("contact.threshold_n", c.threshold_n, 10.0, "(0, 10] N")?;
        positive(
            "contact.approach_step_mm",
            c.approach_step_mm,
            5.0,
            "(0, 5] mm",
        )?;
        positive(
            "contact.max_approach_mm",
            c.max_approach_mm,
            1000.0,
            "(0, 1000] mm",
        )?;

        let l = &self.limits;
        positive(
            "limits.depth_limit_mm",
            l.depth_limit_mm,
            DEPTH_LIMIT_MAX_MM,
            "(0, 6] mm",
        )?;
        positive("limits.force_limit_n", l.force_limit_n, 100.0, "(0, 100] N")?;
        positive(
            "limits.max_trial_s",
            l.max_trial_s,
            86_400.0,
            "(0, 86400] s",
        )?;
        positive(
            "limits.sensor_stale_ms",
            l.sensor_stale_ms,
            60_000.0,
            "(0, 60000] ms",
        )?;
        positive(
            "limits.robot_reply_timeout_ms",
            l.robot_reply_timeout_ms,
            60_000.0,
            "(0, 60000] ms",
        )?;
        positive(
            "limits.move_timeout_ms",
            l.move_timeout_ms,
            3_600_000.0,
            "(0, 3600000] ms",
        )?;
        positive(
            "limits.position_tolerance_mm",
            l.position_tolerance_mm,
            10.0,
            "(0, 10] mm",
        )?;
        if c.threshold_n >= l.force_limit_n {
            return Err(ConfigError::Relation {
                field: "contact.threshold_n",
                value: c.threshold_n,
                relation: "below",
                other: "limits.force_limit_n",
                other_value: l.force_limit_n,
            });
        }

        let s = &self.static_indentation;
        positive(
            "static_indentation.depth_mm",
            s.depth_mm,
            DEPTH_LIMIT_MAX_MM,
            "(0, 6] mm",
        )?;
        if s.depth_mm > l.depth_limit_mm {
            return Err(ConfigError::Relation {
                field: "static_indentation.depth_mm",
                value: s.depth_mm,
                relation: "at most",
                other: "limits.depth_limit_mm",
                other_value: l.depth_limit_mm,
            });
        }
        positive(
            "static_indentation.step_mm",
            s.step_mm,
            DEPTH_LIMIT_MAX_MM,
            "(0, 6] mm",
        )?;
        finite_in(
            "static_indentation.settle_ms",
            s.settle_ms,
            0.0,
            600_000.0,
            false,
            "[0, 600000] ms",
        )?;
        positive(
            "static_indentation.measure_ms",
            s.measure_ms,
            600_000.0,
            "(0, 600000] ms",
        )?;

        let a = &self.autonomous;
        positive(
            "autonomous.step_mm",
            a.step_mm,
            DEPTH_LIMIT_MAX_MM,
            "(0, 6] mm",
        )?;
        finite_in(
            "autonomous.tolerance_n",
            a.tolerance_n,
            0.0,
            10.0,
            false,
            "[0, 10] N",
        )?;
        positive(
            "autonomous.iteration_ms",
            a.iteration_ms,
            60_000.0,
            "(0, 60000] ms",
        )?;
        finite_in(
            "autonomous.lateral_frequency_hz",
            a.lateral_frequency_hz,
            0.0,
            50.0,
            false,
            "[0, 50] Hz",
        )?;
        finite_in(
            "autonomous.lateral_range_mm",
            a.lateral_range_mm,
            0.0,
            50.0,
            false,
            "[0, 50] mm",
        )?;
        positive(
            "autonomous.post_threshold_window_s",
            a.post_threshold_window_s,
            86_400.0,
            "(0, 86400] s",
        )?;
        finite_in(
            "autonomous.min_depth_mm",
            a.min_depth_mm,
            0.0,
            DEPTH_LIMIT_MAX_MM,
            false,
            "[0, 6] mm",
        )?;

        let ar = &self.ar;
        let order = ar.a.len().saturating_sub(1);
        if !(1..=MAX_ORDER).contains(&order) {
            return Err(ConfigError::ArShape(ArError::Order {
                order,
                max: MAX_ORDER,
            }));
        }
        #[allow(clippy::cast_precision_loss, reason = "order ≤ 8")]
        let seeded_depth = a.step_mm * order as f64;
        if a.min_depth_mm + a.step_mm > l.depth_limit_mm || seeded_depth > l.depth_limit_mm {
            return Err(ConfigError::Relation {
                field: "autonomous.step_mm",
                value: a.step_mm,
                relation: "small enough that min_depth_mm + step and order·step stay within",
                other: "limits.depth_limit_mm",
                other_value: l.depth_limit_mm,
            });
        }
        finite_in("ar.c", ar.c, -100.0, 100.0, false, "[-100, 100] N")?;
        finite_in(
            "ar.noise_sigma_n",
            ar.noise_sigma_n,
            0.0,
            10.0,
            false,
            "[0, 10] N",
        )?;
        // `ar_model` checks `ar.sample_period_ms` (and the iteration period) itself.
        self.ar_model().map(|_| ())?;

        let st = &self.stiffness;
        positive(
            "stiffness.indenter_radius_mm",
            st.indenter_radius_mm,
            1000.0,
            "(0, 1000] mm",
        )?;
        finite_in("stiffness.poisson", st.poisson, 0.0, 0.5, false, "[0, 0.5]")?;
        finite_in(
            "stiffness.min_contact_depth_mm",
            st.min_contact_depth_mm,
            0.0,
            DEPTH_LIMIT_MAX_MM,
            false,
            "[0, 6] mm",
        )?;

        let sf = &self.surface_fit;
        finite_in(
            "surface_fit.exponent",
            sf.exponent,
            1.0,
            3.0,
            false,
            "[1, 3]",
        )?;
        finite_in(
            "surface_fit.noise_floor_n",
            sf.noise_floor_n,
            0.0,
            10.0,
            true,
            "(0, 10] N",
        )?;
        positive(
            "surface_fit.fit_depth_mm",
            sf.fit_depth_mm,
            DEPTH_LIMIT_MAX_MM,
            "(0, 6] mm",
        )?;
        positive(
            "surface_fit.max_offset_mm",
            sf.max_offset_mm,
            10.0,
            "(0, 10] mm",
        )?;
        if !(3..=10_000).contains(&sf.min_points) {
            return Err(ConfigError::OutOfRange {
                field: "surface_fit.min_points",
                value: f64::from(sf.min_points),
                allowed: "3 to 10000",
            });
        }

        let sp = &self.speeds;
        positive(
            "speeds.travel_mm_s",
            sp.travel_mm_s,
            SPEED_MAX_MM_S,
            "(0, 250] mm/s",
        )?;
        positive(
            "speeds.approach_mm_s",
            sp.approach_mm_s,
            SPEED_MAX_MM_S,
            "(0, 250] mm/s",
        )?;
        positive(
            "speeds.step_mm_s",
            sp.step_mm_s,
            SPEED_MAX_MM_S,
            "(0, 250] mm/s",
        )?;
        positive(
            "speeds.retract_mm_s",
            sp.retract_mm_s,
            SPEED_MAX_MM_S,
            "(0, 250] mm/s",
        )?;
        Ok(())
    }

    /// The AR model this config describes, re-discretised to `autonomous.iteration_ms` if `ar.sample_period_ms`
    /// differs (poles `z^(Δt_new/Δt_old)`, c rescaled to keep the steady-state level).
    pub fn ar_model(&self) -> Result<ArModel, ConfigError> {
        let ar = &self.ar;
        // Both periods are checked here too: this is public and may be called without `validate`.
        positive(
            "autonomous.iteration_ms",
            self.autonomous.iteration_ms,
            60_000.0,
            "(0, 60000] ms",
        )?;
        positive(
            "ar.sample_period_ms",
            ar.sample_period_ms,
            60_000.0,
            "(0, 60000] ms",
        )?;
        let ratio = self.autonomous.iteration_ms / ar.sample_period_ms;
        let (a_poly, c) = if (ratio - 1.0).abs() < 1e-12 {
            (ar.a.clone(), ar.c)
        } else {
            // Re-discretisation works on the MATLAB-sign polynomial; for the opposite sign flip a_i first.
            let matlab: Vec<f64> = match ar.sign {
                ArSign::Matlab => ar.a.clone(),
                ArSign::Opposite => {
                    ar.a.iter()
                        .enumerate()
                        .map(|(i, v)| if i == 0 { *v } else { -v })
                        .collect()
                }
            };
            let resampled =
                crate::ar::resample_a_poly(&matlab, ratio).map_err(ConfigError::ArShape)?;
            let old_gain: f64 = matlab.iter().sum();
            let new_gain: f64 = resampled.iter().sum();
            let c = if old_gain.abs() > 1e-12 {
                ar.c * new_gain / old_gain
            } else {
                ar.c
            };
            let back: Vec<f64> = match ar.sign {
                ArSign::Matlab => resampled,
                ArSign::Opposite => resampled
                    .iter()
                    .enumerate()
                    .map(|(i, v)| if i == 0 { *v } else { -v })
                    .collect(),
            };
            (back, c)
        };
        ArModel::new(
            &a_poly,
            c,
            ar.noise_sigma_n,
            ar.seed,
            ar.sign,
            ar.allow_unstable,
        )
        .map_err(|e| match e {
            ArError::Unstable { roots } => ConfigError::UnstableAr { roots },
            other => ConfigError::ArShape(other),
        })
    }
}
