//! The stateful phantom: viscoelastic (Prony series) history with unilateral contact, and the
//! tangential stick/slip spring. Update laws: `docs/physics.md` §4 and §5.

use super::config::MovingContact;
use super::config::{PhantomConfig, PhantomConfigError, PhantomGeometry};
use super::contact::{ContactLaw, ElasticContact};
use super::prony::{N, StepCoefficients, relax_point};
use super::strip::Strip;

/// Finite lateral coordinates are clamped to ±this many mm before use.
const POSITION_LIMIT_MM: f64 = 1e9;

fn limit_position(v_mm: f64) -> f64 {
    if v_mm.is_finite() {
        v_mm.clamp(-POSITION_LIMIT_MM, POSITION_LIMIT_MM)
    } else {
        f64::NAN
    }
}

/// Where the indenter tip is, in the phantom frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ProbePosition {
    /// Lateral position of the sphere's lowest point, mm.
    pub x_mm: f64,
    /// Lateral position of the sphere's lowest point, mm.
    pub y_mm: f64,
    /// Penetration of the sphere's lowest point below the undeformed surface, mm;
    /// `<= 0` means not touching. Use [`PhantomGeometry::depth_mm`] to get it from a tip height.
    pub depth_mm: f64,
}

/// Force of the tissue on the indenter, phantom frame (z up).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactWrench {
    /// Tangential force along x, N (opposes the lateral motion that loaded the contact).
    pub fx_n: f64,
    /// Tangential force along y, N.
    pub fy_n: f64,
    /// Compressive normal force pushing the probe up (+z), N, always >= 0.
    pub fz_n: f64,
}

/// A silicone phantom under a rigid spherical indenter: call [`Phantom::step`] once per sensor
/// sample with the sample time and the probe position.
///
/// Time `t_s` is seconds since a caller-chosen epoch and should be non-decreasing. A time that
/// is not later than the previous one (or is not finite) advances nothing: the force is
/// re-evaluated at the new position with the material history frozen.
#[derive(Debug, Clone)]
pub struct Phantom {
    config: PhantomConfig,
    law: ContactLaw,
    /// Arms in use: the relaxing ones, first in `fraction` and `tau_s`.
    arms: usize,
    /// f_k: the fraction each arm relaxes.
    fraction: [f64; N],
    /// τ_k, s.
    tau_s: [f64; N],
    /// 1 − Σ f_k.
    g_inf: f64,
    mu: f64,
    coeffs: StepCoefficients,
    last_t_s: Option<f64>,
    /// Maxwell-arm internal variables, N (the relaxed parts of the elastic force history).
    internal_n: [f64; N],
    /// Effective elastic input at the end of the last step, N.
    input_n: f64,
    last_xy_mm: Option<(f64, f64)>,
    /// Tangential spring deflection, mm.
    shear_mm: (f64, f64),
    /// The strip of material points under the moving contact, when the config asks for it.
    strip: Option<Strip>,
    wrench: ContactWrench,
    /// The last elastic evaluation and the bit patterns of the (x, y, depth) it was made at: the
    /// law is a pure function of the position, and a robot moves its tool at its interpolation
    /// rate (every 8 ms on an R-J3iB) while the sensor samples at up to 7 kHz.
    elastic_memo: Option<([u64; 3], ElasticContact)>,
}

impl Phantom {
    /// A phantom at rest (undeformed, no contact).
    ///
    /// # Errors
    /// Any field of `config` outside its range (see [`PhantomConfig::validate`]).
    pub fn new(config: PhantomConfig) -> Result<Self, PhantomConfigError> {
        config.validate()?;
        let law = ContactLaw::new(&config)?;
        let mut arms = 0;
        let mut fraction = [0.0; N];
        let mut tau_s = [1.0; N];
        for term in config.viscoelastic.terms {
            if term.fraction > 0.0 {
                fraction[arms] = term.fraction;
                tau_s[arms] = term.time_s;
                arms += 1;
            }
        }
        Ok(Self {
            law,
            arms,
            fraction,
            tau_s,
            g_inf: 1.0 - fraction.iter().sum::<f64>(),
            mu: config.friction.coefficient,
            coeffs: StepCoefficients::new(0.0, &fraction, &tau_s, arms),
            last_t_s: None,
            internal_n: [0.0; N],
            input_n: 0.0,
            last_xy_mm: None,
            shear_mm: (0.0, 0.0),
            strip: (config.moving_contact == MovingContact::LocalHistory).then(Strip::default),
            wrench: ContactWrench::default(),
            elastic_memo: None,
            config,
        })
    }

    /// The configuration this phantom was built from.
    #[must_use]
    pub fn config(&self) -> &PhantomConfig {
        &self.config
    }

    /// Where the undeformed surface is (pure description).
    #[must_use]
    pub fn geometry(&self) -> PhantomGeometry {
        self.config.geometry()
    }

    /// Height of the undeformed surface above the base plane (phantom frame), mm.
    #[must_use]
    pub fn surface_z_mm(&self) -> f64 {
        self.config.surface_z_mm()
    }

    /// Back to rest: undeformed, no history, no contact.
    pub fn reset(&mut self) {
        self.last_t_s = None;
        self.internal_n = [0.0; N];
        self.input_n = 0.0;
        self.last_xy_mm = None;
        self.shear_mm = (0.0, 0.0);
        if let Some(strip) = &mut self.strip {
            *strip = Strip::default();
        }
        self.wrench = ContactWrench::default();
    }

    /// Whether the last step ended in contact (normal force > 0).
    #[must_use]
    pub fn in_contact(&self) -> bool {
        self.wrench.fz_n > 0.0
    }

    /// The wrench returned by the last step.
    #[must_use]
    pub fn last_wrench(&self) -> ContactWrench {
        self.wrench
    }

    /// Instantaneous (unrelaxed) elastic normal force at `probe`, N: the response of a
    /// phantom at rest to a step indentation. Pure; no state is touched.
    #[must_use]
    pub fn elastic_force_n(&self, probe: ProbePosition) -> f64 {
        self.law
            .evaluate(probe.x_mm, probe.y_mm, probe.depth_mm)
            .force_n
    }

    /// Fully relaxed normal force at `probe` after an indefinitely long hold, N (pure).
    #[must_use]
    pub fn relaxed_force_n(&self, probe: ProbePosition) -> f64 {
        self.g_inf * self.elastic_force_n(probe)
    }

    /// Advances the material to time `t_s` with the probe at `probe` and returns the force of
    /// the tissue on the indenter. O(1) per call (plus one term per inclusion); no allocation.
    pub fn step(&mut self, t_s: f64, probe: ProbePosition) -> ContactWrench {
        let dt_s = match self.last_t_s {
            Some(t0) if t_s.is_finite() && t_s > t0 => t_s - t0,
            _ => 0.0,
        };
        if t_s.is_finite() && self.last_t_s.is_none_or(|t0| t_s > t0) {
            self.last_t_s = Some(t_s);
        }
        // Far-away finite positions behave like ±1e9 mm, which keeps every difference below
        // finite; a non-finite coordinate stays NaN and means no contact.
        let probe = ProbePosition {
            x_mm: limit_position(probe.x_mm),
            y_mm: limit_position(probe.y_mm),
            depth_mm: probe.depth_mm,
        };
        let key = [
            probe.x_mm.to_bits(),
            probe.y_mm.to_bits(),
            probe.depth_mm.to_bits(),
        ];
        // Compared word by word: the key was just stored as three words, and a wider load of it
        // would wait for those stores to retire.
        let contact = match self.elastic_memo {
            Some(([x, y, d], contact)) if x == key[0] && y == key[1] && d == key[2] => contact,
            _ => {
                let contact = self.law.evaluate(probe.x_mm, probe.y_mm, probe.depth_mm);
                self.elastic_memo = Some((key, contact));
                contact
            }
        };
        let fz_n = self.normal_force(dt_s, contact.force_n, probe.x_mm, contact.contact_radius_mm);
        let (fx_n, fy_n) = self.tangential(probe, &contact, fz_n);
        self.wrench = ContactWrench { fx_n, fy_n, fz_n };
        self.wrench
    }

    /// Generalised Maxwell model in force space with unilateral contact (`docs/physics.md` §4):
    /// the whole contact as one material point, or the strip of points under the moving
    /// contact (§4.4).
    #[inline]
    fn normal_force(&mut self, dt_s: f64, elastic_n: f64, x_mm: f64, radius_mm: f64) -> f64 {
        if self.arms == 0 {
            self.input_n = elastic_n;
            return elastic_n;
        }
        let scale = self.coeffs.dt_s.max(1e-300);
        if (dt_s - self.coeffs.dt_s).abs() > 1e-9 * scale {
            self.coeffs = StepCoefficients::new(dt_s, &self.fraction, &self.tau_s, self.arms);
        }
        if let Some(strip) = &mut self.strip {
            return strip.step(
                &self.coeffs,
                &self.fraction,
                self.arms,
                elastic_n,
                x_mm,
                radius_mm,
            );
        }
        relax_point(
            &self.coeffs,
            &self.fraction,
            self.arms,
            &mut self.internal_n,
            &mut self.input_n,
            elastic_n,
        )
    }

    /// Mindlin shear spring limited by Coulomb friction (`docs/physics.md` §5).
    #[inline]
    fn tangential(
        &mut self,
        probe: ProbePosition,
        contact: &ElasticContact,
        fz_n: f64,
    ) -> (f64, f64) {
        let finite_xy = probe.x_mm.is_finite() && probe.y_mm.is_finite();
        let previous = self.last_xy_mm;
        if finite_xy {
            self.last_xy_mm = Some((probe.x_mm, probe.y_mm));
        }
        if fz_n <= 0.0 || !finite_xy {
            self.shear_mm = (0.0, 0.0);
            return (0.0, 0.0);
        }
        if let Some((x0, y0)) = previous {
            self.shear_mm.0 += probe.x_mm - x0;
            self.shear_mm.1 += probe.y_mm - y0;
        }
        let k = self.law.shear_stiffness_n_per_mm(contact);
        let mut fx = -k * self.shear_mm.0;
        let mut fy = -k * self.shear_mm.1;
        let limit = self.mu * fz_n;
        // Forces here are far from overflow: the plain root is exact enough and much cheaper.
        let magnitude = (fx * fx + fy * fy).sqrt();
        if magnitude > limit {
            // Slip: the stuck point follows so that the force sits on the friction cone.
            let s = if magnitude > 0.0 {
                limit / magnitude
            } else {
                0.0
            };
            fx *= s;
            fy *= s;
            self.shear_mm.0 *= s;
            self.shear_mm.1 *= s;
        }
        (fx, fy)
    }
}
