//! Property tests of the phantom physics and the transducer (>= 1000 cases each, more if
//! `PROPTEST_CASES` asks for more).

use palpate_mock_hw::phantom::{
    BaseCondition, Inclusion, Load, Material, Phantom, PhantomConfig, Preset, ProbePosition,
    PronyTerm, SensorRange, Transducer, TransducerConfig, Viscoelastic,
};
use proptest::prelude::*;

/// These tests pin the closed-form surrogate law (`contact = "surrogate"`, `docs/physics.md`
/// §2.2–§3); the finite-element law is held to its tables in `phantom_fe.rs`.
fn surrogate_phantom(
    config: PhantomConfig,
) -> Result<Phantom, palpate_mock_hw::phantom::PhantomConfigError> {
    Phantom::new(config.surrogate())
}

fn config() -> ProptestConfig {
    let env = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    ProptestConfig::with_cases(env.max(1000))
}

fn preset() -> impl Strategy<Value = Preset> {
    prop::sample::select(Preset::ALL.to_vec())
}

fn base() -> impl Strategy<Value = BaseCondition> {
    prop::sample::select(vec![
        BaseCondition::Bonded,
        BaseCondition::Unbonded,
        BaseCondition::HalfSpace,
    ])
}

/// A valid phantom with varied material, geometry and one inclusion (or none).
fn any_config() -> impl Strategy<Value = PhantomConfig> {
    (
        (
            1.0..500.0f64,
            0.3..=0.5f64,
            base(),
            prop_oneof![0.5..20.0f64, Just(f64::INFINITY)],
        ),
        (1.0..10.0f64, 0.0..0.9f64, 0.1..20.0f64, 0.0..2.0f64),
        // Up to two more arms: their share of the relaxing fraction and their time over the
        // first arm's (a weight of 0 leaves the slot unused).
        (
            prop_oneof![Just(0.0), 0.0..2.0f64],
            prop_oneof![Just(0.0), 0.0..2.0f64],
            0.01..100.0f64,
            0.01..100.0f64,
        ),
        prop::option::of((
            1.0..20.0f64,
            0.0..15.0f64,
            -10.0..10.0f64,
            -10.0..10.0f64,
            1.0..20.0f64,
        )),
    )
        .prop_map(
            |((e, nu, base, lambda), (r, g, tau, mu), (w2, w3, r2, r3), inc)| {
                let mut c = PhantomConfig::default();
                c.block.modulus_kpa = e;
                c.block.poisson_ratio = nu;
                c.block.base = base;
                c.block.deep_crossover_radii = lambda;
                c.indenter.radius_mm = r;
                let total = 1.0 + w2 + w3;
                c.viscoelastic = Viscoelastic::single(g / total, tau);
                c.viscoelastic.terms[1] = PronyTerm {
                    fraction: g * w2 / total,
                    time_s: tau * r2,
                };
                c.viscoelastic.terms[2] = PronyTerm {
                    fraction: g * w3 / total,
                    time_s: tau * r3,
                };
                c.friction.coefficient = mu;
                if let Some((diameter_mm, top_depth_mm, x_mm, y_mm, modulus_ratio)) = inc {
                    c.inclusions.push(Inclusion {
                        diameter_mm,
                        top_depth_mm,
                        x_mm,
                        y_mm,
                        modulus_ratio,
                    });
                }
                c
            },
        )
}

/// Any finite f64, with a bias towards the physically interesting range.
fn finite() -> impl Strategy<Value = f64> {
    use proptest::num::f64 as pf;
    prop_oneof![
        3 => -20.0..20.0f64,
        1 => pf::POSITIVE | pf::NEGATIVE | pf::NORMAL | pf::SUBNORMAL | pf::ZERO,
    ]
}

fn probe_at(x_mm: f64, y_mm: f64, depth_mm: f64) -> ProbePosition {
    ProbePosition {
        x_mm,
        y_mm,
        depth_mm,
    }
}

fn nodule_config(diameter_mm: f64, top_depth_mm: f64, modulus_ratio: f64) -> PhantomConfig {
    let mut c = PhantomConfig::default();
    c.inclusions.push(Inclusion {
        diameter_mm,
        top_depth_mm,
        x_mm: 0.0,
        y_mm: 0.0,
        modulus_ratio,
    });
    c
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn force_is_nonnegative_finite_and_inside_the_friction_cone(
        cfg in any_config(),
        steps in prop::collection::vec((prop_oneof![0.0..0.01f64, finite()], finite(), finite(), finite()), 1..40),
    ) {
        let mu = cfg.friction.coefficient;
        let mut p = surrogate_phantom(cfg).expect("strategy builds valid configs");
        let mut t = 0.0;
        for (dt, x, y, d) in steps {
            t += dt;
            let w = p.step(t, probe_at(x, y, d));
            prop_assert!(w.fz_n >= 0.0 && w.fz_n.is_finite(), "{w:?}");
            prop_assert!(w.fx_n.is_finite() && w.fy_n.is_finite(), "{w:?}");
            // 1e-12 N absolute: far below the sensor's 1/320 N; at subnormal contact forces the
            // shear spring's rounding can exceed μ·fz (a 9e-174 N shear with μ = 0 was found).
            prop_assert!(w.fx_n.hypot(w.fy_n) <= mu * w.fz_n * (1.0 + 1e-9) + 1e-12, "{w:?}");
        }
    }

    #[test]
    fn deeper_gives_more_force_at_equal_history(
        cfg in any_config(),
        x in -20.0..20.0f64, y in -20.0..20.0f64,
        d1 in 0.0..30.0f64, extra in 1e-6..10.0f64,
    ) {
        let d2 = d1 + extra;
        let mut a = surrogate_phantom(cfg.clone()).expect("valid");
        let mut b = surrogate_phantom(cfg).expect("valid");
        // Step response from rest (same history), and the relaxed (quasi-static) law.
        let fa = a.step(0.0, probe_at(x, y, d1)).fz_n;
        let fb = b.step(0.0, probe_at(x, y, d2)).fz_n;
        prop_assert!(fb > fa, "F({d1}) = {fa} >= F({d2}) = {fb}");
        prop_assert!(b.relaxed_force_n(probe_at(x, y, d2)) > a.relaxed_force_n(probe_at(x, y, d1)));
    }

    #[test]
    fn bigger_nodule_reads_stiffer(
        d1 in 1.0..14.0f64, grow in 0.01..6.0f64, top in 0.0..10.0f64, k in 1.5..20.0f64,
        depth in 0.1..8.0f64, x in -6.0..6.0f64, y in -6.0..6.0f64,
    ) {
        let small = surrogate_phantom(nodule_config(d1, top, k)).expect("valid");
        let big = surrogate_phantom(nodule_config(d1 + grow, top, k)).expect("valid");
        let probe = probe_at(x, y, depth);
        let (fs, fb) = (small.elastic_force_n(probe), big.elastic_force_n(probe));
        prop_assert!(fb >= fs, "d = {d1}: {fs} vs d = {}: {fb}", d1 + grow);
        // Strictly stiffer while the probe is over the smaller nodule (far away both vanish).
        if x.hypot(y) <= 0.5 * d1 {
            prop_assert!(fb > fs, "d = {d1}: {fs} vs d = {}: {fb}", d1 + grow);
        }
    }

    #[test]
    fn shallower_nodule_reads_stiffer(
        diameter in 1.0..15.0f64, top in 0.0..10.0f64, deeper in 0.01..10.0f64, k in 1.5..20.0f64,
        depth in 0.1..8.0f64, x in -6.0..6.0f64,
    ) {
        let shallow = surrogate_phantom(nodule_config(diameter, top, k)).expect("valid");
        let deep = surrogate_phantom(nodule_config(diameter, top + deeper, k)).expect("valid");
        let probe = probe_at(x, 0.0, depth);
        let (fs, fd) = (shallow.elastic_force_n(probe), deep.elastic_force_n(probe));
        prop_assert!(fs >= fd, "{fs} vs {fd}");
        if x.abs() <= 0.5 * diameter {
            prop_assert!(fs > fd, "{fs} vs {fd}");
        }
    }

    #[test]
    fn stiffer_nodule_reads_stiffer_and_any_nodule_beats_none(
        diameter in 1.0..15.0f64, top in 0.0..10.0f64, k in 1.01..20.0f64, more in 0.01..10.0f64,
        depth in 0.1..8.0f64, x in -6.0..6.0f64,
    ) {
        let soft = surrogate_phantom(nodule_config(diameter, top, k)).expect("valid");
        let hard = surrogate_phantom(nodule_config(diameter, top, k + more)).expect("valid");
        let plain = surrogate_phantom(PhantomConfig::default()).expect("valid");
        let probe = probe_at(x, 0.0, depth);
        let (fp, fs, fh) = (plain.elastic_force_n(probe), soft.elastic_force_n(probe), hard.elastic_force_n(probe));
        prop_assert!(fh >= fs && fs >= fp, "{fp} {fs} {fh}");
        if x.abs() <= 0.5 * diameter {
            prop_assert!(fh > fs && fs > fp, "{fp} {fs} {fh}");
        }
    }

    #[test]
    fn nodule_effect_falls_with_lateral_offset(
        p in prop::sample::select(Preset::ALL[1..].to_vec()),
        depth in 0.1..8.0f64, r1 in 0.0..20.0f64, further in 0.01..10.0f64,
        angle in 0.0..std::f64::consts::TAU,
    ) {
        let ph = surrogate_phantom(p.phantom_config()).expect("valid");
        let (c, s) = (angle.cos(), angle.sin());
        let r2 = r1 + further;
        let f1 = ph.elastic_force_n(probe_at(r1 * c, r1 * s, depth));
        let f2 = ph.elastic_force_n(probe_at(r2 * c, r2 * s, depth));
        prop_assert!(f1 >= f2, "{p}: F(ρ = {r1}) = {f1} < F(ρ = {r2}) = {f2}");
    }

    #[test]
    fn force_is_continuous_in_position(
        cfg in any_config(), x in -20.0..20.0f64, y in -20.0..20.0f64, d in -1.0..30.0f64,
        dx in -1e-6..1e-6f64, dy in -1e-6..1e-6f64, dd in -1e-6..1e-6f64,
    ) {
        let p = surrogate_phantom(cfg).expect("valid");
        let f0 = p.elastic_force_n(probe_at(x, y, d));
        let f1 = p.elastic_force_n(probe_at(x + dx, y + dy, d + dd));
        // Slope bound: the stiffest branch is bottoming out on the base at 1000 N/mm.
        prop_assert!((f1 - f0).abs() <= 2e-3, "{f0} -> {f1}");
    }

    #[test]
    fn force_is_continuous_in_time(
        cfg in any_config(),
        history in prop::collection::vec((0.0..0.5f64, -5.0..5.0f64, -2.0..10.0f64), 1..30),
        dt in 0.0..1e-4f64,
    ) {
        // Σ f_k/τ_k: how fast the relaxing arms can move the force.
        let rate_per_s: f64 = cfg.viscoelastic.terms.iter().map(|a| a.fraction / a.time_s).sum();
        let mut p = surrogate_phantom(cfg).expect("valid");
        let mut t = 0.0;
        let mut max_elastic: f64 = 0.0;
        let mut last = probe_at(0.0, 0.0, 0.0);
        for (step, x, d) in history {
            t += step;
            last = probe_at(x, 0.0, d);
            max_elastic = max_elastic.max(p.elastic_force_n(last));
            p.step(t, last);
        }
        let f0 = p.last_wrench().fz_n;
        let f1 = p.step(t + dt, last).fz_n;
        // |dF/dt| <= Σ f_k/τ_k·max(P_e) at a fixed position.
        prop_assert!((f1 - f0).abs() <= rate_per_s * max_elastic * dt * 1.01 + 1e-12, "{f0} -> {f1}");
    }

    #[test]
    fn held_indentation_relaxes_monotonically(
        p in preset(), depth in 0.5..8.0f64, speed in 0.5..100.0f64, x in -3.0..3.0f64,
        material in prop::sample::select(vec![Material::Tissue, Material::Silicone]),
    ) {
        // The relaxing materials: one arm (tissue) and three (silicone).
        let mut ph = surrogate_phantom(p.phantom(material)).expect("valid");
        let ramp_s = depth / speed;
        let rate = 100.0;
        let mut prev = f64::INFINITY;
        let mut peak: f64 = 0.0;
        let n = ((ramp_s + 30.0) * rate) as usize;
        for i in 0..=n {
            let t = i as f64 / rate;
            let f = ph.step(t, probe_at(x, 0.0, (speed * t).min(depth))).fz_n;
            peak = peak.max(f);
            if t > ramp_s + 1.0 / rate {
                prop_assert!(f <= prev, "{p}: rose from {prev} to {f} at t = {t}");
            }
            prev = f;
        }
        let relaxed = ph.relaxed_force_n(probe_at(x, 0.0, depth));
        prop_assert!(prev >= relaxed && prev <= relaxed * 1.01, "{prev} vs relaxed {relaxed}");
        // Half of what the material can relax is gone (the peak has already lost some of it
        // during a slow ramp, so slow ramps are exempt).
        let g = material.viscoelastic().relaxation_fraction();
        prop_assert!(
            prev < (1.0 - 0.5 * g) * peak || speed * 3.0 < depth,
            "no relaxation: {prev} vs {peak}"
        );
    }

    #[test]
    fn faster_ramp_reads_stiffer(
        p in preset(), depth in 0.5..8.0f64, v1 in 0.1..50.0f64, ratio in 1.1..20.0f64,
    ) {
        let end_force = |speed: f64| {
            let mut ph = surrogate_phantom(p.phantom(Material::Tissue)).expect("valid");
            let ramp_s = depth / speed;
            let n = 200usize;
            let mut f = 0.0;
            for i in 0..=n {
                let t = ramp_s * i as f64 / n as f64;
                f = ph.step(t, probe_at(0.0, 0.0, (speed * t).min(depth))).fz_n;
            }
            f
        };
        let (slow, fast) = (end_force(v1), end_force(v1 * ratio));
        prop_assert!(fast > slow, "{p}: {slow} at {v1} mm/s vs {fast} at {} mm/s", v1 * ratio);
    }

    #[test]
    fn sensor_saturates_exactly_beyond_full_scale(
        f in prop::array::uniform3(-30.0..30.0f64), m in prop::array::uniform3(-200.0..200.0f64),
        seed in any::<u64>(),
    ) {
        let mut s = Transducer::new(TransducerConfig::NANO17_SI_12_0_12.ideal(), seed);
        let r = s.sample(0.0, &Load { force_n: f, torque_nmm: m });
        let range = SensorRange::NANO17_SI_12_0_12;
        let values = f.iter().chain(m.iter());
        let fulls = range.force_n.iter().chain(range.torque_nmm.iter());
        let read = r.force_n.iter().chain(r.torque_nmm.iter());
        for (((v, full), out), sat) in values.zip(fulls).zip(read).zip(r.saturated_axes) {
            prop_assert_eq!(sat, v.abs() >= *full);
            prop_assert!((out - v.clamp(-*full, *full)).abs() < 1e-12);
        }
        prop_assert_eq!(r.saturated(), r.saturated_axes.iter().any(|&s| s));
    }

    #[test]
    fn sensor_noise_is_reproducible_from_the_seed(seed in any::<u64>(), fz in -5.0..5.0f64) {
        let cfg = TransducerConfig::NANO17_SI_12_0_12;
        let load = Load { force_n: [0.0, 0.0, fz], torque_nmm: [0.0; 3] };
        let mut a = Transducer::new(cfg, seed);
        let mut b = Transducer::new(cfg, seed);
        let mut c = Transducer::new(cfg, seed.wrapping_add(1));
        let ra: Vec<_> = (0..8).map(|i| a.sample(f64::from(i), &load)).collect();
        let rb: Vec<_> = (0..8).map(|i| b.sample(f64::from(i), &load)).collect();
        let rc: Vec<_> = (0..8).map(|i| c.sample(f64::from(i), &load)).collect();
        prop_assert_eq!(&ra, &rb);
        prop_assert_ne!(&ra, &rc);
    }
}
