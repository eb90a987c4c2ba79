//! Unit tests of the Nano17 transducer model.

use palpate_mock_hw::phantom::{
    ContactWrench, Load, SampleClock, SensorRange, Transducer, TransducerConfig,
};

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

#[test]
fn noise_has_the_rated_resolution_and_the_mean_is_load_plus_bias() {
    let cfg = TransducerConfig::NANO17_SI_12_0_12;
    let mut s = Transducer::new(cfg, 42);
    let load = Load {
        force_n: [1.0, -2.0, 3.0],
        torque_nmm: [10.0, 0.0, -5.0],
    };
    let n = 40_000;
    let readings: Vec<_> = (0..n)
        .map(|i| s.sample(f64::from(i) / 1000.0, &load))
        .collect();
    for axis in 0..3 {
        let v: Vec<f64> = readings.iter().map(|r| r.force_n[axis]).collect();
        let (mean, std) = mean_std(&v);
        let expected = load.force_n[axis] + cfg.bias.force_n[axis];
        // Standard error of the mean: σ/√n ≈ 1.6e-5 N.
        assert!(
            (mean - expected).abs() < 1e-4,
            "axis {axis}: mean {mean} vs {expected}"
        );
        assert!(
            (std / (1.0 / 320.0) - 1.0).abs() < 0.03,
            "axis {axis}: σ = {std}"
        );
        let t: Vec<f64> = readings.iter().map(|r| r.torque_nmm[axis]).collect();
        let (tmean, tstd) = mean_std(&t);
        assert!((tmean - load.torque_nmm[axis] - cfg.bias.torque_nmm[axis]).abs() < 5e-4);
        assert!(
            (tstd / (1.0 / 64.0) - 1.0).abs() < 0.03,
            "axis {axis}: σ = {tstd}"
        );
    }
    // White: lag-1 autocorrelation of Fz near zero.
    let fz: Vec<f64> = readings.iter().map(|r| r.force_n[2]).collect();
    let (m, sd) = mean_std(&fz);
    let lag1 =
        fz.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum::<f64>() / ((n - 1) as f64 * sd * sd);
    assert!(lag1.abs() < 0.03, "lag-1 autocorrelation {lag1}");
    assert!(readings.iter().all(|r| !r.saturated()));
}

#[test]
fn saturation_clips_and_flags_each_axis() {
    let mut s = Transducer::new(TransducerConfig::NANO17_SI_12_0_12.ideal(), 1);
    let r = s.sample(
        0.0,
        &Load {
            force_n: [0.0, -12.5, 20.0],
            torque_nmm: [0.0, 0.0, 119.0],
        },
    );
    assert_eq!(r.saturated_axes, [false, true, true, false, false, false]);
    assert!(r.saturated());
    assert!((r.force_n[1] + 12.0).abs() < 1e-12 && (r.force_n[2] - 17.0).abs() < 1e-12);
    assert!((r.torque_nmm[2] - 119.0).abs() < 1e-12);
    // Non-finite loads read as saturated at full scale, never NaN.
    let r = s.sample(
        0.0,
        &Load {
            force_n: [f64::NAN, f64::NEG_INFINITY, 0.0],
            torque_nmm: [0.0; 3],
        },
    );
    assert_eq!(r.saturated_axes[..3], [true, true, false]);
    assert!((r.force_n[0] - 12.0).abs() < 1e-12 && (r.force_n[1] + 12.0).abs() < 1e-12);
    // The bias counts towards saturation (as on the real gauges).
    let mut cfg = TransducerConfig::NANO17_SI_12_0_12.ideal();
    cfg.bias.force_n[2] = 1.0;
    let mut s = Transducer::new(cfg, 1);
    assert!(
        s.sample(
            0.0,
            &Load {
                force_n: [0.0, 0.0, 16.5],
                torque_nmm: [0.0; 3]
            }
        )
        .saturated()
    );
    assert_eq!(SensorRange::NANO17_SI_12_0_12.force_n, [12.0, 12.0, 17.0]);
}

#[test]
fn drift_is_linear_in_caller_time() {
    let mut cfg = TransducerConfig::NANO17_SI_12_0_12.ideal();
    cfg.drift_per_s.force_n[2] = 0.001;
    let mut s = Transducer::new(cfg, 3);
    let zero = Load::default();
    assert!((s.sample(0.0, &zero).force_n[2]).abs() < 1e-12);
    assert!((s.sample(100.0, &zero).force_n[2] - 0.1).abs() < 1e-12);
    // A non-finite time does not poison the reading.
    assert!(s.sample(f64::NAN, &zero).force_n[2].is_finite());
}

#[test]
fn sample_clock_has_no_accumulated_rounding() {
    let mut c = SampleClock::new(2.0, 7000.0).expect("valid");
    let t: Vec<f64> = c.by_ref().take(7001).collect();
    assert!((t[0] - 2.0).abs() < 1e-15);
    assert!((t[7000] - 3.0).abs() < 1e-12, "{}", t[7000]);
    assert!(t.windows(2).all(|w| w[1] > w[0]));
    assert!((c.period_s() - 1.0 / 7000.0).abs() < 1e-18);
    assert!((c.peek_s() - (2.0 + 7001.0 / 7000.0)).abs() < 1e-12);
    assert!(SampleClock::new(0.0, 0.0).is_none());
    assert!(SampleClock::new(0.0, f64::NAN).is_none());
    assert!(SampleClock::new(f64::INFINITY, 1000.0).is_none());
}

#[test]
fn contact_force_at_the_tip_makes_the_lever_torque() {
    // Tip 20 mm below the sensing origin: a lateral 1 N force gives 20 N·mm about the other axis.
    let l = Load::from_contact(
        ContactWrench {
            fx_n: 1.0,
            fy_n: 0.0,
            fz_n: 3.0,
        },
        [0.0, 0.0, -20.0],
    );
    assert_eq!(l.force_n, [1.0, 0.0, 3.0]);
    // τ = r × F = (0, 0, −20) × (1, 0, 3) = (0·3 − (−20)·0, (−20)·1 − 0·3, 0) = (0, −20, 0).
    assert!((l.torque_nmm[0]).abs() < 1e-12);
    assert!((l.torque_nmm[1] + 20.0).abs() < 1e-12);
    assert!((l.torque_nmm[2]).abs() < 1e-12);
}
