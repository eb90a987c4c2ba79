//! On an elastic, homogeneous phantom the modulus does not depend on depth. Measured from the
//! fitted surface, the static stiffness is flat over the depths where the phantom follows Hertz, and
//! the surface estimate is within 0.1 mm of the truth; measured from the detected contact (which lies
//! below the surface) it is not flat.

use palpate::analysis::depth::{elastic_homogeneous, stiffness_against_depth};
use palpate::sim::world::WorldConfig;

/// Static depths asked for (below the fitted surface), millimetres.
const DEPTHS_MM: [f64; 7] = [0.75, 1.0, 1.25, 1.5, 2.0, 3.0, 5.0];

/// True indentations up to which the default phantom follows Hertz up to a factor that stays within
/// ±10 % of its mean: its law is the finite-element reference (`docs/physics.md` §2.2–2.3), whose
/// force over Hertz's falls from 0.98 at 0.25 mm to 0.95 at 2.6 mm (large strain, bonded 40 mm
/// layer, R = 4 mm).
const HERTZ_RANGE_MM: f64 = 2.6;

#[test]
fn stiffness_from_the_fitted_surface_is_flat_and_the_surface_is_found() {
    let mut base = WorldConfig {
        seed: 11,
        phantom: Some(elastic_homogeneous()),
        ..WorldConfig::default()
    };
    base.session.controller.static_indentation.settle_ms = 100.0;
    let points = stiffness_against_depth(&base, &DEPTHS_MM).expect("world");
    for p in &points {
        println!("{p:?}");
    }
    assert_eq!(points.len(), DEPTHS_MM.len(), "{points:#?}");
    for p in &points {
        let error = p.surface_error_mm.expect("an estimate");
        assert!(error.abs() <= 0.1, "surface error {error} mm: {p:?}");
    }
    let in_range: Vec<_> = points
        .iter()
        .filter(|p| p.true_depth_mm <= HERTZ_RANGE_MM)
        .collect();
    assert!(in_range.len() >= 4, "{points:#?}");
    let fitted: Vec<f64> = in_range.iter().map(|p| p.fitted_kpa.expect("E")).collect();
    let mean = fitted.iter().sum::<f64>() / fitted.len() as f64;
    for (p, e) in in_range.iter().zip(&fitted) {
        assert!(
            (e / mean - 1.0).abs() <= 0.10,
            "{e:.2} kPa at {:.2} mm is not within ±10 % of {mean:.2}",
            p.true_depth_mm
        );
        // And it reads the material: the modulus, times the reference's 0.95–0.99 of Hertz and
        // the robot's ±0.08 mm repeatability (±12 % in the index at 1 mm).
        let ratio = e / elastic_homogeneous().block.modulus_kpa;
        assert!(
            (0.83..=1.12).contains(&ratio),
            "E/E_true = {ratio:.3} at {p:?}"
        );
    }
    // The detected contact reads the same forces at too small a depth: far from flat.
    let detected: Vec<f64> = in_range
        .iter()
        .map(|p| p.detected_kpa.expect("E"))
        .collect();
    let (lo, hi) = detected
        .iter()
        .fold((f64::INFINITY, 0.0_f64), |(lo, hi), &e| {
            (lo.min(e), hi.max(e))
        });
    assert!(hi / lo > 1.3, "detected reference {detected:?}");
}
