//! Stiffness from a spherical indentation (Hertz contact), in kPa.
//!
//! Rigid sphere of radius R pressed a depth d into an elastic half-space (Johnson 1985):
//! `F = (4/3)·E/(1−ν²)·√R·d^{3/2}`, hence `E = 3F(1−ν²) / (4·√R·d^{3/2})` ([`hertz_modulus_kpa`]).
//! The paper writes `E = 3f(1+ν) / (8·d·√(r·d))` ([`paper_eq2_kpa`]); the two agree only at ν = 0.5
//! (both coefficients are 0.5625), so changing ν without changing the formula silently changes the model.
//!
//! Units: force in N, lengths in mm, result in kPa. With lengths in mm, `F / (√R·d^{3/2})` is in N/mm² = MPa,
//! so the kPa value is that quotient times 1000.
//!
//! Validity: Hertz needs d ≪ R. At the paper's 5 mm static indentation with R = 4 mm the contact radius
//! √(R·d) ≈ 4.5 mm exceeds R, so the value is a model-based stiffness index, not a true modulus.

use serde::{Deserialize, Serialize};

/// MPa (N/mm²) to kPa.
const KPA_PER_MPA: f64 = 1000.0;

/// Which closed form turns (force, depth) into a stiffness.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum StiffnessFormula {
    /// `E = 3F(1−ν²) / (4·√R·d^{3/2})`, plain Hertz inversion (default).
    #[default]
    Hertz,
    /// The paper's Eq. 2, `E = 3f(1+ν) / (8·d·√(r·d))`; equal to Hertz at ν = 0.5 only.
    PaperEq2,
}

impl StiffnessFormula {
    /// Evaluate this formula; see [`hertz_modulus_kpa`] for the domain.
    pub fn modulus_kpa(
        self,
        force_n: f64,
        depth_mm: f64,
        radius_mm: f64,
        poisson: f64,
    ) -> Option<f64> {
        match self {
            Self::Hertz => hertz_modulus_kpa(force_n, depth_mm, radius_mm, poisson),
            Self::PaperEq2 => paper_eq2_kpa(force_n, depth_mm, radius_mm, poisson),
        }
    }
}

fn domain_ok(force_n: f64, depth_mm: f64, radius_mm: f64, poisson: f64) -> bool {
    force_n.is_finite()
        && depth_mm.is_finite()
        && depth_mm > 0.0
        && radius_mm.is_finite()
        && radius_mm > 0.0
        && poisson.is_finite()
        && (0.0..=0.5).contains(&poisson)
}

/// Hertz inversion `E = 3F(1−ν²) / (4·√R·d^{3/2})` in kPa.
///
/// `None` unless every input is finite, `depth_mm > 0`, `radius_mm > 0` and `0 ≤ poisson ≤ 0.5`.
/// A zero or negative force gives a zero or negative value (no contact); callers decide whether to keep it.
pub fn hertz_modulus_kpa(force_n: f64, depth_mm: f64, radius_mm: f64, poisson: f64) -> Option<f64> {
    if !domain_ok(force_n, depth_mm, radius_mm, poisson) {
        return None;
    }
    let e_mpa =
        3.0 * force_n * (1.0 - poisson * poisson) / (4.0 * radius_mm.sqrt() * depth_mm.powf(1.5));
    Some(e_mpa * KPA_PER_MPA)
}

/// The paper's Eq. 2, `E = 3f(1+ν) / (8·d·√(r·d))` in kPa; same domain as [`hertz_modulus_kpa`].
pub fn paper_eq2_kpa(force_n: f64, depth_mm: f64, radius_mm: f64, poisson: f64) -> Option<f64> {
    if !domain_ok(force_n, depth_mm, radius_mm, poisson) {
        return None;
    }
    let e_mpa = 3.0 * force_n * (1.0 + poisson) / (8.0 * depth_mm * (radius_mm * depth_mm).sqrt());
    Some(e_mpa * KPA_PER_MPA)
}

/// Forward Hertz: the force (N) a rigid sphere needs to indent a half-space of modulus `e_kpa` by `depth_mm`.
///
/// Zero for a non-positive depth (unilateral contact); `None` on non-finite input or a bad radius/ν.
pub fn hertz_force_n(e_kpa: f64, depth_mm: f64, radius_mm: f64, poisson: f64) -> Option<f64> {
    if !e_kpa.is_finite() || !depth_mm.is_finite() {
        return None;
    }
    if !domain_ok(1.0, 1.0, radius_mm, poisson) {
        return None;
    }
    if depth_mm <= 0.0 {
        return Some(0.0);
    }
    let e_mpa = e_kpa / KPA_PER_MPA;
    Some(4.0 / 3.0 * e_mpa / (1.0 - poisson * poisson) * radius_mm.sqrt() * depth_mm.powf(1.5))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-12)
    }

    #[test]
    fn hertz_matches_reference_table() {
        // Hertz (Johnson 1985): E = 20 kPa, R = 4 mm, ν = 0.5 gives 0.795 N at 5 mm and 0.071 N at 1 mm.
        let f5 = hertz_force_n(20.0, 5.0, 4.0, 0.5).unwrap_or(f64::NAN);
        let f1 = hertz_force_n(20.0, 1.0, 4.0, 0.5).unwrap_or(f64::NAN);
        assert!(close(f5, 0.795, 0.002), "{f5}");
        assert!(close(f1, 0.0711, 0.002), "{f1}");
        let e = hertz_modulus_kpa(f5, 5.0, 4.0, 0.5).unwrap_or(f64::NAN);
        assert!(close(e, 20.0, 1e-12), "{e}");
        // 97 kPa at 6 mm: 5.07 N.
        let f = hertz_force_n(97.0, 6.0, 4.0, 0.5).unwrap_or(f64::NAN);
        assert!(close(f, 5.07, 0.002), "{f}");
    }

    #[test]
    fn eq2_equals_hertz_at_half_and_differs_elsewhere() {
        for &(f, d, r) in &[(0.3, 2.0, 4.0), (1.7, 5.0, 4.0), (0.02, 0.25, 8.0)] {
            let h = hertz_modulus_kpa(f, d, r, 0.5).unwrap_or(f64::NAN);
            let p = paper_eq2_kpa(f, d, r, 0.5).unwrap_or(f64::NAN);
            assert!(close(h, p, 1e-12), "{h} vs {p}");
            for nu in [0.0, 0.3, 0.45, 0.49] {
                let h = hertz_modulus_kpa(f, d, r, nu).unwrap_or(f64::NAN);
                let p = paper_eq2_kpa(f, d, r, nu).unwrap_or(f64::NAN);
                // Coefficients 3(1-ν²)/4 vs 3(1+ν)/8: ratio 2(1-ν).
                assert!(close(h / p, 2.0 * (1.0 - nu), 1e-12), "nu={nu}: {h} vs {p}");
                assert!((h - p).abs() > 1e-6 * h.abs(), "nu={nu} should differ");
            }
        }
    }

    #[test]
    fn diameter_instead_of_radius_lowers_by_sqrt2() {
        let r4 = hertz_modulus_kpa(0.8, 5.0, 4.0, 0.5).unwrap_or(f64::NAN);
        let r8 = hertz_modulus_kpa(0.8, 5.0, 8.0, 0.5).unwrap_or(f64::NAN);
        assert!(close(r4 / r8, 2f64.sqrt(), 1e-12));
    }

    #[test]
    fn domain_is_checked() {
        assert_eq!(hertz_modulus_kpa(f64::NAN, 1.0, 4.0, 0.5), None);
        assert_eq!(hertz_modulus_kpa(1.0, 0.0, 4.0, 0.5), None);
        assert_eq!(hertz_modulus_kpa(1.0, -1.0, 4.0, 0.5), None);
        assert_eq!(hertz_modulus_kpa(1.0, 1.0, 0.0, 0.5), None);
        assert_eq!(hertz_modulus_kpa(1.0, 1.0, 4.0, 0.6), None);
        assert_eq!(paper_eq2_kpa(f64::INFINITY, 1.0, 4.0, 0.5), None);
        assert_eq!(hertz_force_n(20.0, -1.0, 4.0, 0.5), Some(0.0));
        assert_eq!(
            StiffnessFormula::PaperEq2.modulus_kpa(1.0, 1.0, 4.0, 0.5),
            paper_eq2_kpa(1.0, 1.0, 4.0, 0.5)
        );
    }
}
