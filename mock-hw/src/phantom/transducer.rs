//! The ATI Nano17 transducer: what the strain gauges report for a load, before the Net F/T box
//! turns it into counts and status bits. Seeded, time given by the caller (`docs/physics.md` §6).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::model::ContactWrench;

/// A 6-axis load: forces in N, torques in N·mm, in the sensor frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Load {
    /// Fx, Fy, Fz, N.
    pub force_n: [f64; 3],
    /// Tx, Ty, Tz, N·mm.
    pub torque_nmm: [f64; 3],
}

impl Load {
    /// A pure force applied at `point_mm` (sensor frame, from the sensing origin): torque r × F.
    #[must_use]
    pub fn force_at(force_n: [f64; 3], point_mm: [f64; 3]) -> Self {
        let [fx, fy, fz] = force_n;
        let [rx, ry, rz] = point_mm;
        Self {
            force_n,
            torque_nmm: [ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx],
        }
    }

    /// The tissue's force on the probe, for a sensor whose axes are parallel to the phantom frame
    /// with the sphere's lowest point at `tip_mm` from the sensing origin.
    #[must_use]
    pub fn from_contact(wrench: ContactWrench, tip_mm: [f64; 3]) -> Self {
        Self::force_at([wrench.fx_n, wrench.fy_n, wrench.fz_n], tip_mm)
    }
}

/// Full-scale ranges of one calibration (symmetric, ± value).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorRange {
    /// Fx, Fy, Fz full scale, N.
    pub force_n: [f64; 3],
    /// Tx, Ty, Tz full scale, N·mm.
    pub torque_nmm: [f64; 3],
}

impl SensorRange {
    /// Nano17 SI-12-0.12: ±12 N (x, y), ±17 N (z), ±120 N·mm.
    pub const NANO17_SI_12_0_12: Self = Self {
        force_n: [12.0, 12.0, 17.0],
        torque_nmm: [120.0, 120.0, 120.0],
    };
}

/// Transducer constants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TransducerConfig {
    /// Calibration ranges; readings clip there and flag saturation.
    pub range: SensorRange,
    /// Standard deviation of the white force noise per sample and axis, N.
    pub force_noise_n: f64,
    /// Standard deviation of the white torque noise per sample and axis, N·mm.
    pub torque_noise_nmm: f64,
    /// Constant offset added to every reading (gauge zero offset, before any software bias).
    pub bias: Load,
    /// Linear drift of the offset, per second of caller time (forces N/s, torques N·mm/s).
    pub drift_per_s: Load,
}

impl TransducerConfig {
    /// Nano17 SI-12-0.12 with noise at its rated resolution (1/320 N, 1/64 N·mm), a small
    /// gauge offset and no drift.
    pub const NANO17_SI_12_0_12: Self = Self {
        range: SensorRange::NANO17_SI_12_0_12,
        force_noise_n: 1.0 / 320.0,
        torque_noise_nmm: 1.0 / 64.0,
        bias: Load {
            force_n: [0.12, -0.08, 0.25],
            torque_nmm: [1.5, -0.9, 0.3],
        },
        drift_per_s: Load {
            force_n: [0.0; 3],
            torque_nmm: [0.0; 3],
        },
    };

    /// The same sensor without noise, offset or drift (exact readings, saturation only).
    #[must_use]
    pub const fn ideal(self) -> Self {
        Self {
            force_noise_n: 0.0,
            torque_noise_nmm: 0.0,
            bias: Load {
                force_n: [0.0; 3],
                torque_nmm: [0.0; 3],
            },
            drift_per_s: Load {
                force_n: [0.0; 3],
                torque_nmm: [0.0; 3],
            },
            ..self
        }
    }
}

impl Default for TransducerConfig {
    fn default() -> Self {
        Self::NANO17_SI_12_0_12
    }
}

/// One sample as the gauges report it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// Sample time, s since the caller's epoch.
    pub t_s: f64,
    /// Fx, Fy, Fz, N (clipped to the range).
    pub force_n: [f64; 3],
    /// Tx, Ty, Tz, N·mm (clipped to the range).
    pub torque_nmm: [f64; 3],
    /// Per axis (Fx, Fy, Fz, Tx, Ty, Tz): the value was at or beyond full scale, or not finite.
    pub saturated_axes: [bool; 6],
}

impl Reading {
    /// Any axis saturated (the Net F/T box sets its saturation status bit from this).
    #[must_use]
    pub fn saturated(&self) -> bool {
        self.saturated_axes.iter().any(|&s| s)
    }
}

/// Fixed-rate sample times `start_s + n / rate_hz` without accumulated rounding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleClock {
    start_s: f64,
    period_s: f64,
    next_index: u64,
}

impl SampleClock {
    /// A clock ticking at `rate_hz` from `start_s`; a rate that is not finite and positive
    /// gives `None`.
    #[must_use]
    pub fn new(start_s: f64, rate_hz: f64) -> Option<Self> {
        (rate_hz.is_finite() && rate_hz > 0.0 && start_s.is_finite()).then(|| Self {
            start_s,
            period_s: 1.0 / rate_hz,
            next_index: 0,
        })
    }

    /// Sample period, s.
    #[must_use]
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Time of the next sample without consuming it.
    #[must_use]
    pub fn peek_s(&self) -> f64 {
        // u64 → f64 is exact up to 2^53 samples (> 40 000 years at 7 kHz).
        #[allow(clippy::cast_precision_loss, reason = "exact below 2^53 samples")]
        let n = self.next_index as f64;
        self.start_s + n * self.period_s
    }
}

impl Iterator for SampleClock {
    type Item = f64;

    fn next(&mut self) -> Option<f64> {
        let t = self.peek_s();
        self.next_index = self.next_index.saturating_add(1);
        Some(t)
    }
}

/// The Nano17 model: `sample(t, load)` adds the offset, drift and seeded white noise, then clips
/// to the calibration range.
#[derive(Debug, Clone)]
pub struct Transducer {
    config: TransducerConfig,
    rng: ChaCha8Rng,
    spare_normal: Option<f64>,
}

impl Transducer {
    /// A transducer whose noise sequence is fixed by `seed`.
    #[must_use]
    pub fn new(config: TransducerConfig, seed: u64) -> Self {
        Self {
            config,
            rng: ChaCha8Rng::seed_from_u64(seed),
            spare_normal: None,
        }
    }

    /// The constants in use.
    #[must_use]
    pub fn config(&self) -> &TransducerConfig {
        &self.config
    }

    /// Standard normal deviate (Box–Muller, both outputs used).
    fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        // u1 in (0, 1] keeps ln finite.
        let u1 = 1.0 - self.rng.random::<f64>();
        let u2: f64 = self.rng.random();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (core::f64::consts::TAU * u2).sin_cos();
        self.spare_normal = Some(r * s);
        r * c
    }

    /// The reading for `load` at time `t_s` (s since the caller's epoch; used for drift only).
    /// Exactly 6 normal deviates are drawn per call, so the noise sequence does not depend on
    /// the load. A non-finite load component reads as saturated at +full scale.
    pub fn sample(&mut self, t_s: f64, load: &Load) -> Reading {
        let cfg = self.config;
        let t_drift = if t_s.is_finite() { t_s } else { 0.0 };
        let mut saturated_axes = [false; 6];
        let mut out = [0.0; 6];
        for axis in 0..6 {
            let (value, bias, drift, noise, range) = if axis < 3 {
                (
                    load.force_n[axis],
                    cfg.bias.force_n[axis],
                    cfg.drift_per_s.force_n[axis],
                    cfg.force_noise_n,
                    cfg.range.force_n[axis],
                )
            } else {
                let k = axis - 3;
                (
                    load.torque_nmm[k],
                    cfg.bias.torque_nmm[k],
                    cfg.drift_per_s.torque_nmm[k],
                    cfg.torque_noise_nmm,
                    cfg.range.torque_nmm[k],
                )
            };
            let z = self.normal();
            let v = value + bias + drift * t_drift + noise * z;
            let (clipped, sat) = if v.is_finite() {
                (v.clamp(-range, range), v.abs() >= range)
            } else {
                (if v < 0.0 { -range } else { range }, true)
            };
            out[axis] = clipped;
            saturated_axes[axis] = sat;
        }
        Reading {
            t_s,
            force_n: [out[0], out[1], out[2]],
            torque_nmm: [out[3], out[4], out[5]],
            saturated_axes,
        }
    }
}
