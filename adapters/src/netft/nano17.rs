//! The ATI Nano17's published resolution per calibration (pure), for judging a reading's noise.
//!
//! Source: ATI Industrial Automation, *Nano17* transducer specifications (resolution with the
//! Net F/T system): SI-12-0.12 1/320 N and 1/64 N·mm; SI-25-0.25 1/160 N and 1/32 N·mm; SI-50-0.5
//! 1/80 N and 1/16 N·mm.

/// A Nano17 calibration's resolution.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Resolution {
    /// The calibration's part name (`SI-12-0.12`).
    pub calibration: &'static str,
    /// Force resolution, N.
    pub force_n: f64,
    /// Torque resolution, N·m.
    pub torque_nm: f64,
    /// The box did not say which calibration it has (or named one this table lacks):
    /// SI-12-0.12 is assumed.
    pub assumed: bool,
}

/// The published calibrations: part, force N, torque N·m.
const CALIBRATIONS: [(&str, f64, f64); 3] = [
    ("SI-12-0.12", 1.0 / 320.0, 1.0 / 64_000.0),
    ("SI-25-0.25", 1.0 / 160.0, 1.0 / 32_000.0),
    ("SI-50-0.5", 1.0 / 80.0, 1.0 / 16_000.0),
];

/// The resolution of the calibration `part` (the box's `calpn`, case and surrounding spaces
/// ignored); SI-12-0.12, marked assumed, when `part` is unknown or missing.
#[must_use]
pub fn resolution(part: Option<&str>) -> Resolution {
    let found = part.and_then(|p| {
        CALIBRATIONS
            .iter()
            .find(|(name, _, _)| p.trim().eq_ignore_ascii_case(name))
    });
    let (calibration, force_n, torque_nm) = found.copied().unwrap_or(CALIBRATIONS[0]);
    Resolution {
        calibration,
        force_n,
        torque_nm,
        assumed: found.is_none(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_resolution_follows_the_calibration_and_says_when_it_is_assumed() {
        let r = resolution(Some("SI-25-0.25"));
        assert_eq!(r.calibration, "SI-25-0.25");
        assert!((r.force_n - 1.0 / 160.0).abs() < 1e-15);
        assert!((r.torque_nm - 1.0 / 32_000.0).abs() < 1e-15);
        assert!(!r.assumed);
        let r = resolution(Some(" si-50-0.5 "));
        assert_eq!(r.calibration, "SI-50-0.5");
        assert!(!r.assumed);
        let r = resolution(None);
        assert_eq!(r.calibration, "SI-12-0.12");
        assert!(r.assumed);
        assert!(resolution(Some("FT-unknown")).assumed);
    }
}
