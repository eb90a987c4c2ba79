//! The AR force model through its public API: the innovation noise has the configured spread and is
//! reproducible from the seed, σ = 0 draws nothing, and re-discretisation maps every pole z to z^ratio.

use palpate_controller::ar::{ArModel, ArSign, polynomial_roots, resample_a_poly};
use palpate_controller::{ArError, Config, Controller, Mode, Timestamp};

const PAPER: [f64; 3] = [1.0, -1.706, 0.721];

fn model(sigma: f64, seed: u64) -> ArModel {
    ArModel::new(&PAPER, 0.0, sigma, seed, ArSign::Matlab, false).unwrap_or_else(|e| panic!("{e}"))
}

/// The prediction is the noise-free mean plus N(0, σ²) noise: over 20 000 draws the innovations have mean
/// ≈ 0 and standard deviation ≈ σ (within 3 %), whatever σ is.
#[test]
fn the_innovation_noise_has_the_configured_spread() {
    for sigma in [0.02, 0.5, 3.0] {
        let mut m = model(sigma, 11);
        m.push(0.3).unwrap_or(());
        m.push(0.4).unwrap_or(());
        let mean = m.predict_mean();
        let n = 20_000;
        let draws: Vec<f64> = (0..n).map(|_| m.predict() - mean).collect();
        let avg = draws.iter().sum::<f64>() / f64::from(n);
        let sd = (draws.iter().map(|d| (d - avg).powi(2)).sum::<f64>() / f64::from(n - 1)).sqrt();
        assert!(
            avg.abs() < 4.0 * sigma / f64::from(n).sqrt(),
            "σ {sigma}: mean {avg}"
        );
        assert!((sd / sigma - 1.0).abs() < 0.03, "σ {sigma}: sd {sd}");
        // Roughly normal: about 68 % within one σ, about 95 % within two.
        let within =
            |k: f64| draws.iter().filter(|d| d.abs() <= k * sigma).count() as f64 / f64::from(n);
        assert!((within(1.0) - 0.683).abs() < 0.02, "σ {sigma}");
        assert!((within(2.0) - 0.954).abs() < 0.01, "σ {sigma}");
    }
}

/// Noise is reproducible from the seed and differs between seeds.
#[test]
fn the_noise_is_reproducible_from_the_seed() {
    let draws = |seed| {
        let mut m = model(0.1, seed);
        (0..5).map(|_| m.predict()).collect::<Vec<_>>()
    };
    assert_eq!(draws(3), draws(3));
    assert_ne!(draws(3), draws(4));
}

/// With σ = 0 a prediction draws nothing: the generator does not advance, so the model is unchanged by it.
#[test]
fn a_noise_free_model_draws_nothing() {
    let mut m = model(0.0, 5);
    m.push(0.2).unwrap_or(());
    let before = m.clone();
    let x = m.predict();
    assert_eq!(m, before);
    assert_eq!(x.to_bits(), m.predict_mean().to_bits());
}

/// A controller whose config asks for noise gets it in its targets; the same config gives the same targets.
#[test]
fn the_controller_builds_its_model_from_the_config() {
    let mut c = Config::default();
    c.ar.noise_sigma_n = 0.05;
    c.ar.seed = 9;
    let build = || {
        Controller::new(c.clone(), Mode::Static, Timestamp::ZERO).unwrap_or_else(|e| panic!("{e}"))
    };
    let mut a = build().ar().clone();
    let mut b = build().ar().clone();
    let (xa, xb) = (a.predict(), b.predict());
    assert_eq!(xa.to_bits(), xb.to_bits());
    assert!(xa != 0.0);
}

fn has_root(poly: &[f64], want: (f64, f64)) -> bool {
    polynomial_roots(poly)
        .iter()
        .any(|r| (r.re - want.0).abs() < 1e-9 && (r.im - want.1).abs() < 1e-9)
}

/// Resampling by an integer ratio is defined for a negative real pole (z² of −0.5 is 0.25); by a fractional one
/// it is refused.
#[test]
fn a_negative_real_pole_resamples_only_by_an_integer_ratio() {
    let a = resample_a_poly(&[1.0, 0.5], 2.0).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(a.len(), 2);
    assert!(
        (a[0] - 1.0).abs() < 1e-12 && (a[1] + 0.25).abs() < 1e-12,
        "{a:?}"
    );
    let a = resample_a_poly(&[1.0, 0.5], 3.0).unwrap_or_else(|e| panic!("{e}"));
    assert!((a[1] - 0.125).abs() < 1e-12, "{a:?}");
    assert!(matches!(
        resample_a_poly(&[1.0, 0.5], 1.5),
        Err(ArError::CannotResample { .. })
    ));
}

/// A complex pair (−0.5 ± 0.5i) resamples by any ratio: each pole moves to its principal power.
#[test]
fn a_complex_pole_pair_resamples_to_its_power() {
    // z² + z + 0.5 = (z − (−0.5 + 0.5i))(z − (−0.5 − 0.5i)).
    let a = resample_a_poly(&[1.0, 1.0, 0.5], 0.5).unwrap_or_else(|e| panic!("{e}"));
    let z = nalgebra::Complex::new(-0.5f64, 0.5).powf(0.5);
    assert!(
        has_root(&a, (z.re, z.im)) && has_root(&a, (z.re, -z.im)),
        "{a:?}"
    );
    // Squaring: (−0.5 ± 0.5i)² = ∓0.5i, so the polynomial is z² + 0.25.
    let a = resample_a_poly(&[1.0, 1.0, 0.5], 2.0).unwrap_or_else(|e| panic!("{e}"));
    assert!(a[1].abs() < 1e-12 && (a[2] - 0.25).abs() < 1e-12, "{a:?}");
}

/// A pole at zero stays at zero (0^ratio = 0), and the others move as usual.
#[test]
fn a_zero_pole_stays_at_zero() {
    let a = resample_a_poly(&[1.0, -0.5, 0.0], 0.5).unwrap_or_else(|e| panic!("{e}"));
    assert!(a.iter().all(|v| v.is_finite()), "{a:?}");
    assert!(
        has_root(&a, (0.0, 0.0)) && has_root(&a, (0.5f64.sqrt(), 0.0)),
        "{a:?}"
    );
}

/// A resampling ratio must be finite and positive.
#[test]
fn a_non_positive_or_non_finite_ratio_is_refused() {
    for ratio in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(
            matches!(
                resample_a_poly(&PAPER, ratio),
                Err(ArError::NonFinite { .. })
            ),
            "ratio {ratio}"
        );
    }
}
