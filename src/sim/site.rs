//! Where on the phantom the probe palpates: the offset of the palpated point from the nodule's
//! axis, fixed or drawn per trial from the trial's seed, and its direction relative to the
//! lateral sinusoid (`docs/physics.md` §3.3).
//!
//! Pure: the draw is a function of the seed only.

use controller::LateralAxis;
use mock_hw::seed::SplitMix64;
use serde::{Deserialize, Serialize};

/// How the palpated point is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SiteRule {
    /// Every trial palpates at `offset_mm` from the nodule axis, in the direction
    /// `direction_deg` from the sinusoid's axis.
    Fixed,
    /// Each trial palpates at a point drawn uniformly over the disc of radius `offset_mm`
    /// around the nodule axis (the default).
    #[default]
    UniformDisc,
}

/// The site rule of every trial (`phantom.site`); the static and the autonomous trials of a
/// location use the same rule, each with its own draw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SitePlacement {
    /// `fixed` or `uniform-disc`.
    pub rule: SiteRule,
    /// `fixed`: the offset of the palpated point from the nodule axis; `uniform-disc`: the
    /// radius of the disc it is drawn from. Millimetres, in [0, 50].
    pub offset_mm: f64,
    /// `fixed`: the direction of the offset, degrees from the lateral sinusoid's axis
    /// (0: along the sinusoid, 90: across it). Not used by `uniform-disc`, whose direction is
    /// drawn uniformly.
    pub direction_deg: f64,
}

impl SitePlacement {
    /// The default: a point drawn uniformly within 1 mm of the nodule axis. The palpated area
    /// of a location is read as the strip the probe's own ±1 mm sinusoid sweeps; placing the
    /// site anywhere within one sinusoid amplitude of the nodule's centre keeps that centre
    /// inside the strip [harness choice, `docs/physics.md` §3.3].
    pub const DEFAULT: Self = Self {
        rule: SiteRule::UniformDisc,
        offset_mm: 1.0,
        direction_deg: 0.0,
    };

    /// Every trial exactly on the nodule axis.
    pub const ON_AXIS: Self = Self {
        rule: SiteRule::Fixed,
        offset_mm: 0.0,
        direction_deg: 0.0,
    };

    /// Checks the fields.
    ///
    /// # Errors
    /// [`SiteError`] naming the field.
    pub fn validate(&self) -> Result<(), SiteError> {
        if !(0.0..=SITE_OFFSET_MAX_MM).contains(&self.offset_mm) {
            return Err(SiteError {
                field: "phantom.site.offset_mm",
                value: self.offset_mm,
                min: 0.0,
                max: SITE_OFFSET_MAX_MM,
            });
        }
        if !(-360.0..=360.0).contains(&self.direction_deg) {
            return Err(SiteError {
                field: "phantom.site.direction_deg",
                value: self.direction_deg,
                min: -360.0,
                max: 360.0,
            });
        }
        Ok(())
    }

    /// The palpated point's offset from the nodule axis in the phantom frame, millimetres
    /// `[x, y]`, for a trial seeded `seed` whose sinusoid runs along `axis`.
    #[must_use]
    pub fn offset_xy_mm(&self, seed: u64, axis: LateralAxis) -> [f64; 2] {
        let (radius_mm, angle_rad) = match self.rule {
            SiteRule::Fixed => (self.offset_mm, self.direction_deg.to_radians()),
            SiteRule::UniformDisc => {
                let mut rng = SplitMix64::new(seed);
                // Uniform over the disc: the radius goes as the square root of a uniform draw.
                let r = self.offset_mm * rng.next_unit().sqrt();
                (r, core::f64::consts::TAU * rng.next_unit())
            }
        };
        let along = radius_mm * angle_rad.cos();
        let across = radius_mm * angle_rad.sin();
        match axis {
            LateralAxis::X => [along, across],
            LateralAxis::Y => [-across, along],
        }
    }
}

impl Default for SitePlacement {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The largest site offset, mm (beyond it the probe leaves every nodule of the presets).
pub const SITE_OFFSET_MAX_MM: f64 = 50.0;

/// A site field outside its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} = {value} is outside [{min}, {max}]")]
pub struct SiteError {
    /// The key.
    pub field: &'static str,
    /// The rejected value.
    pub value: f64,
    /// Smallest allowed value.
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fixed_site_points_along_the_sinusoid_at_zero_degrees() {
        let s = SitePlacement {
            rule: SiteRule::Fixed,
            offset_mm: 3.0,
            direction_deg: 0.0,
        };
        let [x, y] = s.offset_xy_mm(7, LateralAxis::X);
        assert!((x - 3.0).abs() < 1e-12 && y.abs() < 1e-12);
        let [x, y] = s.offset_xy_mm(7, LateralAxis::Y);
        assert!(x.abs() < 1e-12 && (y - 3.0).abs() < 1e-12);
        let across = SitePlacement {
            direction_deg: 90.0,
            ..s
        };
        let [x, y] = across.offset_xy_mm(7, LateralAxis::X);
        assert!(x.abs() < 1e-12 && (y - 3.0).abs() < 1e-12);
    }

    #[test]
    fn the_disc_draw_is_seeded_inside_the_disc_and_uniform_in_area() {
        let s = SitePlacement {
            offset_mm: 2.0,
            ..SitePlacement::DEFAULT
        };
        assert_eq!(
            s.offset_xy_mm(11, LateralAxis::X),
            s.offset_xy_mm(11, LateralAxis::X)
        );
        assert_ne!(
            s.offset_xy_mm(11, LateralAxis::X),
            s.offset_xy_mm(12, LateralAxis::X)
        );
        let n: i64 = 20_000;
        let mut inner = 0;
        let mut mean = [0.0; 2];
        for seed in 0..n.unsigned_abs() {
            let [x, y] = s.offset_xy_mm(seed, LateralAxis::X);
            let r = x.hypot(y);
            assert!(r <= 2.0 + 1e-12);
            if r < 2.0 / 2.0_f64.sqrt() {
                inner += 1;
            }
            mean[0] += x / n as f64;
            mean[1] += y / n as f64;
        }
        // Half the area lies within r/√2: binomial sd √(n/4) = 71.
        assert!((inner - n / 2_i64).abs() < 400, "{inner}");
        assert!(mean[0].abs() < 0.05 && mean[1].abs() < 0.05, "{mean:?}");
    }

    #[test]
    fn out_of_range_fields_are_named() {
        let bad = SitePlacement {
            offset_mm: -1.0,
            ..SitePlacement::DEFAULT
        };
        assert_eq!(bad.validate().unwrap_err().field, "phantom.site.offset_mm");
        let bad = SitePlacement {
            direction_deg: f64::NAN,
            ..SitePlacement::DEFAULT
        };
        assert_eq!(
            bad.validate().unwrap_err().field,
            "phantom.site.direction_deg"
        );
        assert!(SitePlacement::DEFAULT.validate().is_ok());
    }
}
