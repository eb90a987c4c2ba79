//! Unit tests of the phantom contact law against closed forms and the reference tables.

use palpate_mock_hw::phantom::{
    BaseCondition, ContactWrench, DEFAULT_BACKGROUND_MODULUS_KPA,
    ECOFLEX_00_10_THINNER_37_5_MODULUS_KPA, ECOFLEX_00_30_MODULUS_KPA, Inclusion, Material,
    Phantom, PhantomConfig, PhantomConfigError, Preset, ProbePosition, SLS_RELAXATION_FRACTION,
    SLS_RELAXATION_TIME_S, Viscoelastic,
};

/// These tests pin the closed-form surrogate law (`contact = "surrogate"`, `docs/physics.md`
/// §2.2–§3); the finite-element law is held to its tables in `phantom_fe.rs`.
fn surrogate_phantom(config: PhantomConfig) -> Result<Phantom, PhantomConfigError> {
    Phantom::new(config.surrogate())
}

/// The relaxing material (the nherzig SLS), for the tests of the hereditary law.
fn tissue() -> PhantomConfig {
    Material::Tissue.phantom_config()
}

fn at(depth_mm: f64) -> ProbePosition {
    ProbePosition {
        x_mm: 0.0,
        y_mm: 0.0,
        depth_mm,
    }
}

/// Pure Hertz: half-space, no deep transition, purely elastic, no inclusion.
fn hertz_config(modulus_kpa: f64) -> PhantomConfig {
    let mut c = PhantomConfig::default().elastic();
    c.block.modulus_kpa = modulus_kpa;
    c.block.base = BaseCondition::HalfSpace;
    c.block.deep_crossover_radii = f64::INFINITY;
    c
}

fn hertz_n(modulus_kpa: f64, radius_mm: f64, depth_mm: f64, nu: f64) -> f64 {
    4.0 / 3.0 * modulus_kpa * 1e-3 / (1.0 - nu * nu) * radius_mm.sqrt() * depth_mm.powf(1.5)
}

fn close(actual: f64, expected: f64, rel: f64) -> bool {
    (actual - expected).abs() <= rel * expected.abs()
}

#[test]
fn hertz_table_values_in_purely_elastic_mode() {
    // palpation.md §3.1 (R = 4 mm, ν = 0.5), values rounded to 3 significant figures there.
    let table = [
        (
            20.0,
            [(1.0, 0.071), (2.5, 0.281), (5.0, 0.795), (6.0, 1.045)],
        ),
        (97.0, [(1.0, 0.345), (2.5, 1.36), (5.0, 3.86), (6.0, 5.07)]),
        (
            5.4,
            [(1.0, 0.019), (2.5, 0.076), (5.0, 0.215), (6.0, 0.282)],
        ),
    ];
    for (e_kpa, rows) in table {
        let mut p = surrogate_phantom(hertz_config(e_kpa)).expect("valid");
        for (d, expected) in rows {
            let f = p.step(0.0, at(d)).fz_n;
            // 1 % or half a unit of the table's last digit.
            let ok = (f - expected).abs() <= (0.01 * expected).max(0.0005);
            assert!(
                ok,
                "E = {e_kpa} kPa, d = {d} mm: {f} N vs table {expected} N"
            );
            p.reset();
        }
    }
    // Hertz at ν = 0.5 in closed form, E = 20 kPa, R = 4 mm, d = 1 mm:
    // 16/9·E·√R·d^{3/2} = 16/9 · 0.02 N/mm² · 2 mm^{1/2} · 1 mm^{3/2} = 0.0711 N.
    let p = surrogate_phantom(hertz_config(20.0)).expect("valid");
    assert!(close(
        p.elastic_force_n(at(1.0)),
        16.0 / 9.0 * 0.02 * 2.0,
        1e-12
    ));
}

#[test]
fn default_background_is_soft_ecoflex_and_00_30_is_a_linear_alternative() {
    let cfg = PhantomConfig::default();
    assert!(close(
        cfg.block.modulus_kpa,
        ECOFLEX_00_10_THINNER_37_5_MODULUS_KPA,
        0.0
    ));
    assert!(close(DEFAULT_BACKGROUND_MODULUS_KPA, 19.37, 0.0));
    assert!(close(ECOFLEX_00_30_MODULUS_KPA, 97.26, 0.0));
    // Selecting Ecoflex 00-30 scales every force (normal, lateral, relaxed) by the modulus
    // ratio: the law is linear in E.
    let ratio = ECOFLEX_00_30_MODULUS_KPA / ECOFLEX_00_10_THINNER_37_5_MODULUS_KPA;
    for preset in Preset::ALL {
        // The relaxing material, so that the relaxed part scales too.
        let soft_c = preset.phantom(Material::Tissue);
        let mut stiff_c = soft_c.clone();
        stiff_c.block.modulus_kpa = ECOFLEX_00_30_MODULUS_KPA;
        let mut soft = surrogate_phantom(soft_c).expect("valid");
        let mut hard = surrogate_phantom(stiff_c).expect("valid");
        for i in 0..=200 {
            let t = f64::from(i) * 1e-3;
            let probe = ProbePosition {
                x_mm: 0.3 * (40.0 * t).sin(),
                y_mm: 0.0,
                depth_mm: 30.0 * t,
            };
            let (a, b) = (soft.step(t, probe), hard.step(t, probe));
            assert!(
                close(b.fz_n, ratio * a.fz_n, 1e-9),
                "{preset} t = {t}: {a:?} {b:?}"
            );
            assert!(
                close(b.fx_n, ratio * a.fx_n, 1e-9),
                "{preset} t = {t}: {a:?} {b:?}"
            );
        }
    }
}

#[test]
fn default_law_reduces_to_hertz_at_small_depth() {
    // With the deep transition, the bonded 40 mm base and the SLS on, a step response at a
    // depth ≪ R is Hertz with the instantaneous modulus.
    let cfg = PhantomConfig::default();
    let (e, r, nu) = (
        cfg.block.modulus_kpa,
        cfg.indenter.radius_mm,
        cfg.block.poisson_ratio,
    );
    let mut p = surrogate_phantom(cfg).expect("valid");
    let mut excess = Vec::new();
    for d in [1e-4, 1e-2] {
        let f = p.step(0.0, at(d)).fz_n;
        let h = hertz_n(e, r, d, nu);
        assert!(close(f, h, 0.01), "d = {d}: {f} vs Hertz {h}");
        excess.push(f / h - 1.0);
        assert!(f > h, "corrections only stiffen: {f} vs {h}");
        p.reset();
    }
    // The corrections vanish like √d (base term χ ∝ √d): 100× shallower → ≈ 10× smaller.
    let ratio = excess[1] / excess[0];
    assert!((9.0..11.0).contains(&ratio), "{excess:?}");
}

#[test]
fn deep_branch_exponent_goes_from_three_halves_to_two() {
    let mut c = hertz_config(50.0);
    c.block.deep_crossover_radii = 1.0;
    c.block.thickness_mm = 1e4;
    let p = surrogate_phantom(c).expect("valid");
    let exponent = |d: f64| {
        let h = 1e-4 * d;
        ((p.elastic_force_n(at(d + h))).ln() - (p.elastic_force_n(at(d - h))).ln())
            / ((d + h).ln() - (d - h).ln())
    };
    let small = exponent(1e-3);
    let at_r = exponent(4.0);
    let deep = exponent(4000.0);
    assert!((small - 1.5).abs() < 1e-3, "{small}");
    // At d = λR the local exponent is 1.5 + 0.5·½ = 1.75.
    assert!((at_r - 1.75).abs() < 1e-3, "{at_r}");
    assert!((deep - 2.0).abs() < 1e-3, "{deep}");
    // Parabolic asymptote F = β·E·d² with β = 4/(3(1−ν²))/√λ = 16/9 at λ = 1.
    let d = 4000.0;
    let beta = p.elastic_force_n(at(d)) / (50e-3 * d * d);
    assert!(close(beta, 16.0 / 9.0, 2e-3), "{beta}");
}

#[test]
fn base_condition_orders_bonded_unbonded_half_space() {
    let mut forces = Vec::new();
    for base in [
        BaseCondition::Bonded,
        BaseCondition::Unbonded,
        BaseCondition::HalfSpace,
    ] {
        let mut c = PhantomConfig::default().elastic();
        c.block.thickness_mm = 20.0;
        c.block.base = base;
        forces.push(
            surrogate_phantom(c)
                .expect("valid")
                .elastic_force_n(at(5.0)),
        );
    }
    assert!(forces[0] > forces[1] && forces[1] > forces[2], "{forces:?}");
    // Dimitriadis bonded polynomial at χ = √(4·5)/20.
    let chi = 20f64.sqrt() / 20.0;
    let ratio = forces[0] / forces[2];
    let expected =
        1.0 + 1.133 * chi + 1.283 * chi.powi(2) + 0.769 * chi.powi(3) + 0.0975 * chi.powi(4);
    assert!(close(ratio, expected, 1e-9), "{ratio} vs {expected}");
}

/// Ramp at `speed` to `depth`, then hold; returns (t, fz) samples at `rate_hz`.
fn ramp_hold(
    p: &mut Phantom,
    depth: f64,
    speed: f64,
    hold_s: f64,
    rate_hz: f64,
) -> Vec<(f64, f64)> {
    let ramp_s = depth / speed;
    let n = ((ramp_s + hold_s) * rate_hz).ceil() as usize;
    (0..=n)
        .map(|i| {
            let t = i as f64 / rate_hz;
            (t, p.step(t, at((speed * t).min(depth))).fz_n)
        })
        .collect()
}

#[test]
fn held_indentation_relaxes_by_the_sls_fraction_with_tau() {
    let mut p = surrogate_phantom(tissue()).expect("valid");
    let trace = ramp_hold(&mut p, 5.0, 500.0, 40.0, 1000.0); // 10 ms ramp ≈ a step
    let peak = trace.iter().map(|s| s.1).fold(0.0, f64::max);
    let last = trace.last().map_or(0.0, |s| s.1);
    let elastic = p.elastic_force_n(at(5.0));
    // A 10 ms ramp loses ≈ g·Δ/(2τ) ≈ 0.06 % before the peak.
    assert!(close(peak, elastic, 2e-3), "{peak} vs {elastic}");
    let relaxed = 1.0 - last / peak;
    assert!(
        close(relaxed, SLS_RELAXATION_FRACTION, 0.01),
        "relaxed {relaxed}"
    );
    assert!((0.47..0.49).contains(&relaxed));
    // One τ after the ramp, 1/e of the relaxing part remains.
    let t_tau = 0.01 + SLS_RELAXATION_TIME_S;
    let f_tau = trace.iter().find(|s| s.0 >= t_tau).map_or(0.0, |s| s.1);
    let remaining = (f_tau - last) / (peak - last);
    assert!(close(remaining, (-1f64).exp(), 0.01), "{remaining}");
    // Monotone decay during the hold.
    let hold: Vec<f64> = trace.iter().filter(|s| s.0 > 0.011).map(|s| s.1).collect();
    assert!(hold.windows(2).all(|w| w[1] <= w[0]));
}

#[test]
fn fast_loading_reads_stiffer_than_slow_loading() {
    let mut fast = surrogate_phantom(tissue()).expect("valid");
    let mut slow = surrogate_phantom(tissue()).expect("valid");
    let f_fast = ramp_hold(&mut fast, 5.0, 50.0, 0.0, 1000.0)
        .last()
        .map_or(0.0, |s| s.1);
    let f_slow = ramp_hold(&mut slow, 5.0, 0.25, 0.0, 1000.0)
        .last()
        .map_or(0.0, |s| s.1);
    assert!(f_fast > 1.3 * f_slow, "fast {f_fast} N vs slow {f_slow} N");
    // Bounds: the slow ramp (20 s ≈ 5τ) is above the relaxed force, the fast one below elastic.
    let elastic = fast.elastic_force_n(at(5.0));
    assert!(f_fast < elastic && f_slow > (1.0 - SLS_RELAXATION_FRACTION) * elastic);
}

#[test]
fn constant_speed_ramp_matches_lee_radok_quadrature() {
    // Hertz, half-space: F(t) = k ∫ ψ(t−s) d/ds[d(s)^{3/2}] ds with d = v·s, ψ = (1−g) + g e^{−t/τ}.
    let mut c = hertz_config(97.26);
    c.viscoelastic = Viscoelastic::TISSUE;
    let (g, tau) = (SLS_RELAXATION_FRACTION, SLS_RELAXATION_TIME_S);
    let v = 1.0; // mm/s, 5 s ramp
    let mut p = surrogate_phantom(c).expect("valid");
    let trace = ramp_hold(&mut p, 5.0, v, 0.0, 100.0); // coarse 10 ms steps
    let t_end = 5.0;
    let n = 200_000;
    let k = 4.0 / 3.0 * 97.26e-3 / 0.75 * 2.0; // 4E/(3(1−ν²))·√R
    let mut integral = 0.0;
    for i in 0..n {
        let s = (i as f64 + 0.5) * t_end / n as f64;
        let rate = 1.5 * v.powf(1.5) * s.sqrt();
        integral += ((1.0 - g) + g * (-(t_end - s) / tau).exp()) * rate * t_end / n as f64;
    }
    let exact = k * integral;
    let model = trace.last().map_or(0.0, |s| s.1);
    assert!(
        close(model, exact, 1e-4),
        "model {model} vs quadrature {exact}"
    );
}

#[test]
fn sample_rate_does_not_change_the_force() {
    let run = |rate: f64| {
        let mut p = surrogate_phantom(Preset::Nodule6.phantom(Material::Tissue)).expect("valid");
        let n = (3.0 * rate) as usize;
        let mut last = ContactWrench::default();
        for i in 0..=n {
            let t = i as f64 / rate;
            let d = 3.0 + 2.0 * (std::f64::consts::TAU * 0.5 * t).sin();
            let x = (std::f64::consts::TAU * 1.8 * t).sin();
            last = p.step(
                t,
                ProbePosition {
                    x_mm: x,
                    y_mm: 0.0,
                    depth_mm: d,
                },
            );
        }
        last
    };
    let a = run(1000.0);
    let b = run(7000.0);
    assert!(close(a.fz_n, b.fz_n, 2e-3), "{a:?} vs {b:?}");
    assert!((a.fx_n - b.fx_n).abs() < 5e-3, "{a:?} vs {b:?}");
}

#[test]
fn retraction_loses_contact_and_the_dent_recovers() {
    let mut p = surrogate_phantom(tissue()).expect("valid");
    let rate = 1000.0;
    let mut t = 0.0;
    let mut forces = Vec::new();
    let mut push = |p: &mut Phantom, t: f64, d: f64| forces.push(p.step(t, at(d)).fz_n);
    // 5 mm for 10 s, then retract to 3 mm in 10 ms and hold there.
    for i in 0..=10_000 {
        t = i as f64 / rate;
        push(&mut p, t, (t * 500.0).min(5.0));
    }
    let loaded = p.last_wrench().fz_n;
    for i in 1..=10 {
        push(&mut p, t + i as f64 / rate, 5.0 - 0.2 * i as f64);
    }
    t += 0.01;
    assert!(
        !p.in_contact(),
        "fast retraction leaves the probe in front of the dent: {:?}",
        p.last_wrench()
    );
    // Held at 3 mm the surface creeps back and touches the probe again.
    let mut regained = None;
    for i in 1..=20_000 {
        let ti = t + i as f64 / rate;
        push(&mut p, ti, 3.0);
        if regained.is_none() && p.in_contact() {
            regained = Some(ti - t);
        }
    }
    assert!(forces.iter().all(|&f| f >= 0.0 && f.is_finite()));
    let regained = regained.expect("contact comes back");
    println!("contact regained {regained} s after the retraction");
    assert!(
        regained > 0.1 && regained < 15.0,
        "regained after {regained} s"
    );
    let end = p.last_wrench().fz_n;
    // Eventually approaching the relaxed force at 3 mm from below, far below the loaded force.
    let relaxed3 = p.relaxed_force_n(at(3.0));
    assert!(
        end > 0.0 && end <= relaxed3 * 1.0001 && end < loaded,
        "{end} vs relaxed {relaxed3}"
    );
}

#[test]
fn slow_retraction_keeps_contact() {
    let mut p = surrogate_phantom(tissue()).expect("valid");
    // Quasi-static (0.01 mm/s after a long hold): the force follows the relaxed curve.
    let mut t = 0.0;
    while t < 30.0 {
        p.step(t, at(4.0));
        t += 0.01;
    }
    let mut d = 4.0;
    while d > 3.0 {
        d -= 0.0001;
        t += 0.01;
        let w = p.step(t, at(d));
        assert!(w.fz_n > 0.0, "lost contact at {d} mm");
    }
}

#[test]
fn lateral_force_sticks_then_slips() {
    let mut p = surrogate_phantom(PhantomConfig::default().elastic()).expect("valid");
    let f0 = p.step(0.0, at(5.0));
    assert!(f0.fx_n.abs() < 1e-12 && f0.fy_n.abs() < 1e-12);
    // Stick: a 0.1 mm move gives −k_t·0.1 with k_t = 8·G·a/(2−ν), G = E/3 at ν = 0.5.
    let w = p.step(
        0.001,
        ProbePosition {
            x_mm: 0.1,
            y_mm: 0.0,
            depth_mm: 5.0,
        },
    );
    // E in N/mm² from the default block (whatever grade is the default), G = E/3, a = √(R·d).
    let e_n_per_mm2 = p.config().block.modulus_kpa * 1e-3;
    let k_t = 8.0 * (e_n_per_mm2 / 3.0) * 20f64.sqrt() / 1.5;
    assert!(close(-w.fx_n, k_t * 0.1, 1e-9), "{w:?} vs k_t {k_t}");
    assert!(w.fy_n.abs() < 1e-12);
    // Slip: a large move saturates at μ·Fz, opposing the motion.
    let w = p.step(
        0.002,
        ProbePosition {
            x_mm: 0.1,
            y_mm: 10.0,
            depth_mm: 5.0,
        },
    );
    let mag = w.fx_n.hypot(w.fy_n);
    assert!(close(mag, 0.6 * w.fz_n, 1e-9), "{w:?}");
    assert!(w.fy_n < 0.0);
    // Reversing by a little unloads the spring (stick again, force falls below the cone).
    let back_mm = -0.5 * w.fy_n / k_t;
    let w2 = p.step(
        0.003,
        ProbePosition {
            x_mm: 0.1,
            y_mm: 10.0 - back_mm,
            depth_mm: 5.0,
        },
    );
    assert!(close(w2.fy_n, 0.5 * w.fy_n, 1e-9), "{w2:?}");
    assert!(close(w2.fx_n, w.fx_n, 1e-9), "{w2:?}");
    // Losing contact drops the tangential force.
    let w3 = p.step(
        0.004,
        ProbePosition {
            x_mm: 0.1,
            y_mm: 9.0,
            depth_mm: -0.1,
        },
    );
    assert_eq!(w3, ContactWrench::default());
}

#[test]
fn lateral_oscillation_over_a_small_nodule_modulates_the_normal_force() {
    // ±1 mm at 1.8 Hz around the nodule centre, elastic so that only geometry matters.
    let modulation = |preset: Preset| {
        let p = surrogate_phantom(preset.phantom_config().elastic()).expect("valid");
        let f_centre = p.elastic_force_n(at(5.0));
        let f_edge = p.elastic_force_n(ProbePosition {
            x_mm: 1.0,
            y_mm: 0.0,
            depth_mm: 5.0,
        });
        (f_centre - f_edge) / f_centre
    };
    let none = modulation(Preset::None);
    let small = modulation(Preset::Nodule3);
    let large = modulation(Preset::Nodule15);
    assert!(none.abs() < 1e-12, "{none}");
    assert!(small > 0.0 && large > 0.0);
    assert!(small > 2.0 * large, "small {small} vs large {large}");
}

#[test]
fn nodule_effect_fades_with_lateral_offset() {
    let p = surrogate_phantom(Preset::Nodule9.phantom_config()).expect("valid");
    let plain = surrogate_phantom(Preset::None.phantom_config()).expect("valid");
    let f = |x: f64| {
        p.elastic_force_n(ProbePosition {
            x_mm: x,
            y_mm: 0.0,
            depth_mm: 5.0,
        })
    };
    let base = plain.elastic_force_n(at(5.0));
    let mut prev = f(0.0);
    assert!(prev > 1.5 * base);
    for i in 1..=60 {
        let v = f(0.5 * f64::from(i));
        assert!(v <= prev, "not monotone at {} mm", 0.5 * f64::from(i));
        prev = v;
    }
    assert!(
        close(prev, base, 1e-9),
        "30 mm away reads plain silicone: {prev} vs {base}"
    );
}

#[test]
fn time_that_does_not_advance_freezes_history() {
    let mut p = surrogate_phantom(tissue()).expect("valid");
    p.step(0.0, at(5.0));
    let a = p.step(5.0, at(5.0)).fz_n;
    for t in [4.0, 5.0, f64::NAN, f64::NEG_INFINITY] {
        assert!(close(p.step(t, at(5.0)).fz_n, a, 1e-12), "t = {t}");
    }
    assert!(p.step(6.0, at(5.0)).fz_n < a);
}

#[test]
fn non_finite_positions_mean_no_contact() {
    let mut p = surrogate_phantom(Preset::Nodule3.phantom_config()).expect("valid");
    for probe in [
        ProbePosition {
            x_mm: f64::NAN,
            y_mm: 0.0,
            depth_mm: 3.0,
        },
        ProbePosition {
            x_mm: 0.0,
            y_mm: f64::INFINITY,
            depth_mm: 3.0,
        },
        ProbePosition {
            x_mm: 0.0,
            y_mm: 0.0,
            depth_mm: f64::NAN,
        },
        ProbePosition {
            x_mm: 0.0,
            y_mm: 0.0,
            depth_mm: f64::NEG_INFINITY,
        },
    ] {
        assert_eq!(p.step(0.0, probe), ContactWrench::default(), "{probe:?}");
    }
    let w = p.step(
        0.0,
        ProbePosition {
            x_mm: 0.0,
            y_mm: 0.0,
            depth_mm: f64::INFINITY,
        },
    );
    assert!(w.fz_n.is_finite() && w.fz_n > 1e3, "bottomed out: {w:?}");
}

#[test]
fn config_errors_name_the_field() {
    let mut c = PhantomConfig::default();
    c.block.modulus_kpa = f64::NAN;
    let err = surrogate_phantom(c).expect_err("NaN modulus");
    assert!(
        matches!(&err, PhantomConfigError::OutOfRange { field, .. } if field == "block.modulus_kpa")
    );
    assert!(err.to_string().contains("block.modulus_kpa"));

    let mut c = Preset::Nodule15.phantom_config();
    c.inclusions[0].modulus_ratio = 0.5;
    let err = surrogate_phantom(c).expect_err("soft nodule");
    assert!(
        err.to_string().contains("inclusions[0].modulus_ratio"),
        "{err}"
    );

    let mut c = Preset::Nodule15.phantom_config();
    c.block.thickness_mm = 18.0;
    assert!(matches!(
        surrogate_phantom(c),
        Err(PhantomConfigError::InclusionBelowBase { index: 0, .. })
    ));

    let c = PhantomConfig {
        inclusions: vec![Preset::Nodule3.phantom_config().inclusions[0]; 9],
        ..PhantomConfig::default()
    };
    assert!(matches!(
        surrogate_phantom(c),
        Err(PhantomConfigError::TooManyInclusions { count: 9, max: 8 })
    ));

    let c = PhantomConfig {
        viscoelastic: Viscoelastic::single(1.0, 1.0),
        ..PhantomConfig::default()
    };
    assert!(surrogate_phantom(c).is_err());
    // Arms each in range but relaxing more than 99 % together.
    let mut c = PhantomConfig::default();
    c.viscoelastic.terms[0].fraction = 0.5;
    c.viscoelastic.terms[1].fraction = 0.5;
    assert!(matches!(
        surrogate_phantom(c),
        Err(PhantomConfigError::OutOfRange { ref field, .. }) if field == "viscoelastic.relaxation_fraction"
    ));
    let mut c = PhantomConfig::default();
    c.viscoelastic.terms[2].time_s = 0.0;
    assert!(matches!(
        surrogate_phantom(c),
        Err(PhantomConfigError::OutOfRange { ref field, .. }) if field == "viscoelastic.terms[2].time_s"
    ));
}

#[test]
fn presets_parse_display_and_reject_unknown_names() {
    for p in Preset::ALL {
        let s = p.to_string();
        assert_eq!(s.parse::<Preset>(), Ok(p));
        assert_eq!(s.to_uppercase().parse::<Preset>(), Ok(p));
        assert_eq!(
            p.phantom_config()
                .inclusions
                .first()
                .map(|i: &Inclusion| i.diameter_mm),
            p.nodule_diameter_mm()
        );
    }
    assert_eq!(" nodule-12 ".parse::<Preset>(), Ok(Preset::Nodule12));
    let err = "nodule-7".parse::<Preset>().expect_err("no 7 mm nodule");
    assert_eq!(err.value, "nodule-7");
    assert!(err.to_string().contains("\"nodule-7\""), "{err}");
    assert!(err.to_string().contains("nodule-15"), "{err}");
    assert!("".parse::<Preset>().is_err());
    let names: Vec<String> = Preset::ALL.iter().map(ToString::to_string).collect();
    assert_eq!(
        names,
        [
            "none",
            "nodule-3",
            "nodule-6",
            "nodule-9",
            "nodule-12",
            "nodule-15"
        ]
    );
}

#[test]
fn geometry_places_the_surface_on_top_of_the_block() {
    let p = surrogate_phantom(PhantomConfig::default()).expect("valid");
    let g = p.geometry();
    assert!(close(g.surface_z_mm, p.config().block.thickness_mm, 0.0));
    assert!(close(p.surface_z_mm(), g.surface_z_mm, 0.0));
    assert!(close(g.depth_mm(g.surface_z_mm - 2.5), 2.5, 1e-12));
    assert!(g.depth_mm(g.surface_z_mm + 1.0) < 0.0);
}
