//! The static-indentation protocol run through the phantom and the transducer for every preset
//! and material: approach to 5 mm, settle, average the tared reading, invert with Hertz. Checks the
//! ranking `none` < small nodules < large nodules and prints the tables quoted in
//! `docs/physics.md` §7.

use palpate_mock_hw::phantom::{
    Load, Material, Phantom, Preset, ProbePosition, SLS_RELAXATION_FRACTION, SLS_RELAXATION_TIME_S,
    SampleClock, Transducer, TransducerConfig, Viscoelastic,
};

/// Hertz inversion used by the paper (ν = 0.5, R = radius): E = 3F(1−ν²)/(4√R d^{3/2}), kPa.
fn hertz_modulus_kpa(force_n: f64, radius_mm: f64, depth_mm: f64, nu: f64) -> f64 {
    // N/mm² → kPa is ×1000.
    1e3 * 3.0 * force_n * (1.0 - nu * nu) / (4.0 * radius_mm.sqrt() * depth_mm.powf(1.5))
}

const RATE_HZ: f64 = 1000.0;
const DEPTH_MM: f64 = 5.0;
const APPROACH_MM_PER_S: f64 = 5.0;

/// Static protocol of one preset: the mean tared Fz, N, of the 0.1 s window ending at each of
/// `settle_s` after the ramp (in increasing order). Invert with [`hertz_modulus_kpa`].
fn static_protocol(preset: Preset, material: Material, settle_s: &[f64], seed: u64) -> Vec<f64> {
    let mut phantom = Phantom::new(preset.phantom(material)).expect("preset is valid");
    let mut sensor = Transducer::new(TransducerConfig::NANO17_SI_12_0_12, seed);
    let mut clock = SampleClock::new(0.0, RATE_HZ).expect("valid rate");
    let (x_mm, y_mm) = preset.site_xy_mm();
    // Tare in free air (what the Net F/T bias command does): 100 samples out of contact.
    let mut tare = 0.0;
    for _ in 0..100 {
        let t = clock.next().unwrap_or_default();
        let w = phantom.step(
            t,
            ProbePosition {
                x_mm,
                y_mm,
                depth_mm: -1.0,
            },
        );
        tare += sensor
            .sample(t, &Load::from_contact(w, [0.0, 0.0, -20.0]))
            .force_n[2];
    }
    tare /= 100.0;
    let ramp_start = clock.peek_s();
    let ramp_s = DEPTH_MM / APPROACH_MM_PER_S;
    let mut results = Vec::new();
    let mut window = Vec::new();
    let mut targets: Vec<f64> = settle_s.to_vec();
    targets.sort_by(f64::total_cmp);
    let mut next_target = targets.into_iter().peekable();
    while let Some(&settle) = next_target.peek() {
        let t = clock.next().unwrap_or_default();
        let depth_mm = (APPROACH_MM_PER_S * (t - ramp_start)).clamp(0.0, DEPTH_MM);
        let w = phantom.step(
            t,
            ProbePosition {
                x_mm,
                y_mm,
                depth_mm,
            },
        );
        let reading = sensor.sample(t, &Load::from_contact(w, [0.0, 0.0, -20.0]));
        assert!(!reading.saturated(), "{preset}: saturated at t = {t}");
        let held_s = t - ramp_start - ramp_s;
        // Measure: mean of the 100 samples (0.1 s) ending at the settle time.
        if held_s > settle - 0.1 {
            window.push(reading.force_n[2] - tare);
        }
        if held_s >= settle {
            let mean = window.iter().sum::<f64>() / window.len().max(1) as f64;
            results.push(mean);
            window.clear();
            next_target.next();
        }
    }
    results
}

/// Static E of one preset at each settle time, kPa, and the tared forces it came from, N.
fn static_modulus_kpa(
    preset: Preset,
    material: Material,
    settle_s: &[f64],
    seed: u64,
) -> (Vec<f64>, Vec<f64>) {
    let config = preset.phantom(material);
    let (radius_mm, nu) = (config.indenter.radius_mm, config.block.poisson_ratio);
    let forces_n = static_protocol(preset, material, settle_s, seed);
    let e = forces_n
        .iter()
        .map(|&f| hertz_modulus_kpa(f, radius_mm, DEPTH_MM, nu))
        .collect();
    (e, forces_n)
}

/// σ of a 100-sample mean minus a 100-sample tare, N.
fn window_sigma_n() -> f64 {
    TransducerConfig::NANO17_SI_12_0_12.force_noise_n * (2.0f64 / 100.0).sqrt()
}

#[test]
fn static_stiffness_ranks_none_small_large() {
    let settle = [0.1, 2.0, 30.0];
    for material in Material::ALL {
        println!("material {material}");
        println!(
            "| preset | E after ramp (kPa) | E after 2 s (kPa) | E after 30 s (kPa) | F after ramp (N) | F after 2 s (N) | F after 30 s (N) |"
        );
        println!("|---|---|---|---|---|---|---|");
        let mut previous: Option<(Vec<f64>, Vec<f64>)> = None;
        for (i, preset) in Preset::ALL.into_iter().enumerate() {
            let (e, f) = static_modulus_kpa(preset, material, &settle, 7 + i as u64);
            assert_eq!(e.len(), settle.len());
            println!(
                "| {preset} | {:.1} | {:.1} | {:.1} | {:.3} | {:.3} | {:.3} |",
                e[0], e[1], e[2], f[0], f[1], f[2]
            );
            if material.viscoelastic().relaxes() {
                // Relaxation: every later measurement reads lower.
                assert!(e[0] > e[1] && e[1] > e[2], "{preset}: no relaxation {e:?}");
            } else {
                // No relaxation: the readings differ by the sensor noise only.
                for k in 1..settle.len() {
                    assert!(
                        (f[k] - f[0]).abs() < 6.0 * window_sigma_n(),
                        "{material} {preset}: {f:?}"
                    );
                }
            }
            if let Some((p, pf)) = &previous {
                // Each nodule reads stiffer than the preset before it, by more than three standard
                // deviations of the difference of two tared 100-sample means (the 3 mm nodule adds
                // under 1 % to plain silicone's force: about five of them).
                for k in 0..settle.len() {
                    assert!(
                        e[k] > p[k] && f[k] - pf[k] > 3.0 * 2.0_f64.sqrt() * window_sigma_n(),
                        "{material} {preset} not stiffer than the previous preset: {e:?} vs {p:?}"
                    );
                }
            }
            previous = Some((e, f));
        }
    }
}

#[test]
fn plain_block_static_reading_matches_the_pure_relaxed_force() {
    // The 30 s reading of `none` is within noise of the pure fully relaxed force (30 s ≈ 8τ of
    // the tissue material; the silicone does not relax).
    for material in Material::ALL {
        let (e, _) = static_modulus_kpa(Preset::None, material, &[30.0], 99);
        let phantom = Phantom::new(Preset::None.phantom(material)).expect("valid");
        let relaxed = phantom.relaxed_force_n(ProbePosition {
            x_mm: 0.0,
            y_mm: 0.0,
            depth_mm: DEPTH_MM,
        });
        let e_relaxed = hertz_modulus_kpa(relaxed, 4.0, DEPTH_MM, 0.5);
        let rel = (e[0] - e_relaxed) / e_relaxed;
        // At most Σ f_k·e^{-30/τ_k} of the force is still relaxing after 30 s: relative to the
        // relaxed force (1 − Σ f)·P_e that is (ψ(30 s) − ψ(∞))/ψ(∞), ≈ 3.3e-4 (tissue, one arm)
        // and ≈ 6.5e-3 (silicone, whose slowest arm is 10 s).
        let v = material.viscoelastic();
        if material == Material::Tissue {
            assert_eq!(
                v,
                Viscoelastic::single(SLS_RELAXATION_FRACTION, SLS_RELAXATION_TIME_S)
            );
        }
        let g_inf = 1.0 - v.relaxation_fraction();
        let excess_max = (v.relaxation_function(30.0) - g_inf) / g_inf;
        // Noise, relative to the force.
        let sigma_rel = window_sigma_n() / relaxed;
        assert!(
            rel > -4.0 * sigma_rel && rel < excess_max + 4.0 * sigma_rel,
            "{material}: static {} vs relaxed {e_relaxed} kPa (rel {rel}, σ {sigma_rel}, excess ≤ {excess_max})",
            e[0]
        );
    }
}

/// Peak true contact force Fz, N, of a ramp at `speed_mm_per_s` to `depth_mm` at 1 kHz, held for
/// `hold_s` (no sensor: the force the tissue puts on the probe).
fn peak_force_n(
    preset: Preset,
    material: Material,
    depth_mm: f64,
    speed_mm_per_s: f64,
    hold_s: f64,
) -> f64 {
    let mut phantom = Phantom::new(preset.phantom(material)).expect("preset is valid");
    let (x_mm, y_mm) = preset.site_xy_mm();
    let mut clock = SampleClock::new(0.0, RATE_HZ).expect("valid rate");
    let end_s = depth_mm / speed_mm_per_s + hold_s;
    let mut peak: f64 = 0.0;
    // Bounded: the clock advances 1 ms per sample.
    for _ in 0..=((end_s * RATE_HZ).ceil() as usize) {
        let t = clock.next().unwrap_or_default();
        let depth = (speed_mm_per_s * t).min(depth_mm);
        peak = peak.max(
            phantom
                .step(
                    t,
                    ProbePosition {
                        x_mm,
                        y_mm,
                        depth_mm: depth,
                    },
                )
                .fz_n,
        );
    }
    peak
}

/// Force limit the controller enforces on phantoms, N (palpation.md §6).
const CONTROLLER_FORCE_LIMIT_N: f64 = 5.0;

#[test]
fn default_phantom_keeps_the_paper_protocol_inside_the_force_limit() {
    // Static 5 mm indentation at the protocol's 5 mm/s, and a fast (500 mm/s, 12 ms ≈ a step)
    // push to the 6 mm hard depth limit, in every material.
    let fz_full_scale_n = TransducerConfig::NANO17_SI_12_0_12.range.force_n[2];
    for material in Material::ALL {
        println!("material {material}");
        println!("| preset | static 5 mm peak (N) | fast 6 mm peak (N) |");
        println!("|---|---|---|");
        let mut previous: Option<(f64, f64)> = None;
        for preset in Preset::ALL {
            let static_n = peak_force_n(preset, material, DEPTH_MM, APPROACH_MM_PER_S, 1.0);
            let fast_n = peak_force_n(preset, material, 6.0, 500.0, 0.1);
            println!("| {preset} | {static_n:.3} | {fast_n:.3} |");
            let p = Phantom::new(preset.phantom(material)).expect("valid");
            let probe = |depth_mm| ProbePosition {
                x_mm: 0.0,
                y_mm: 0.0,
                depth_mm,
            };
            let (elastic_5, relaxed_5) = (
                p.elastic_force_n(probe(DEPTH_MM)),
                p.relaxed_force_n(probe(DEPTH_MM)),
            );
            if material.viscoelastic().relaxes() {
                // The 1 s approach relaxes part of the force: between relaxed and instantaneous.
                assert!(
                    static_n < elastic_5 && static_n > relaxed_5,
                    "{material} {preset}: {static_n} N"
                );
            } else {
                // Nothing relaxes: the peak is the step response at 5 mm.
                assert!(
                    (static_n - elastic_5).abs() <= 1e-12 * elastic_5,
                    "{material} {preset}: {static_n} vs {elastic_5}"
                );
            }
            // A 12 ms push is nearly a step: at most the instantaneous response, and no lower
            // than a step held for the push's 12 ms, ψ(12 ms) of it (0.98 for the silicone,
            // whose fastest arm is 0.1 s; 0.9985 for the tissue).
            let step_n = p.elastic_force_n(probe(6.0));
            let floor = material.viscoelastic().relaxation_function(6.0 / 500.0);
            assert!(
                fast_n <= step_n * (1.0 + 1e-12) && fast_n > floor * step_n * (1.0 - 1e-9),
                "{material} {preset}: {fast_n} vs {step_n} (ψ = {floor})"
            );
            // The soft background keeps every preset under the controller's limit and far
            // inside the Nano17 Fz range, even in the worst case.
            assert!(
                fast_n < CONTROLLER_FORCE_LIMIT_N && fast_n < fz_full_scale_n,
                "{material} {preset}: fast push {fast_n} N"
            );
            if let Some((s, f)) = previous {
                assert!(
                    static_n > s && fast_n > f,
                    "{material} {preset}: not above the previous preset"
                );
            }
            previous = Some((static_n, fast_n));
        }
    }
}

#[test]
fn apparent_modulus_against_depth_ranks_by_nodule_size() {
    // Instantaneous apparent modulus (Hertz inversion of the step response) against depth.
    let depths = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
    let plain = Phantom::new(Preset::None.phantom_config()).expect("valid");
    let e_at = |p: &Phantom, d: f64| {
        hertz_modulus_kpa(
            p.elastic_force_n(ProbePosition {
                x_mm: 0.0,
                y_mm: 0.0,
                depth_mm: d,
            }),
            4.0,
            d,
            0.5,
        )
    };
    println!(
        "| preset | {} |",
        depths.map(|d| format!("{d} mm")).join(" | ")
    );
    println!("|---|{}", "---|".repeat(depths.len()));
    let mut previous: Option<Vec<f64>> = None;
    for preset in Preset::ALL {
        let p = Phantom::new(preset.phantom_config()).expect("valid");
        let e: Vec<f64> = depths.iter().map(|&d| e_at(&p, d)).collect();
        // The apparent modulus ranks by nodule size at every depth.
        if let Some(prev) = &previous {
            assert!(
                e.iter().zip(prev).all(|(a, b)| a > b),
                "{preset}: {e:?} vs {prev:?}"
            );
        }
        previous = Some(e.clone());
        println!(
            "| {preset} | {} |",
            e.iter()
                .map(|v| format!("{v:.1}"))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let contrast: Vec<f64> = depths
            .iter()
            .zip(&e)
            .map(|(&d, v)| v / e_at(&plain, d))
            .collect();
        if preset == Preset::None {
            assert!(contrast.iter().all(|c| (c - 1.0).abs() < 1e-12));
        } else {
            println!("contrast {preset}: {contrast:.3?}");
            // Every nodule reads stiffer than plain silicone at every depth; how much is the
            // finite-element reference's (`phantom_fe.rs` holds the law to it).
            assert!(contrast.iter().all(|&c| c > 1.0), "{preset}: {contrast:?}");
        }
    }
}

/// The preset configurations and their step-response forces, frozen: a change to any default
/// constant or to the contact law shows up as a snapshot diff to review.
#[test]
fn preset_snapshot() {
    #[derive(serde::Serialize)]
    struct Row {
        preset: Preset,
        config: palpate_mock_hw::phantom::PhantomConfig,
        /// Elastic step-response force at 1..6 mm on the site, N, rounded to µN.
        elastic_force_n: Vec<f64>,
    }
    let rows: Vec<Row> = Preset::ALL
        .into_iter()
        .map(|preset| {
            let p = Phantom::new(preset.phantom_config()).expect("valid");
            let elastic_force_n = (1..=6)
                .map(|d| {
                    let probe = ProbePosition {
                        x_mm: 0.0,
                        y_mm: 0.0,
                        depth_mm: f64::from(d),
                    };
                    (p.elastic_force_n(probe) * 1e6).round() / 1e6
                })
                .collect();
            Row {
                preset,
                config: preset.phantom_config(),
                elastic_force_n,
            }
        })
        .collect();
    insta::assert_yaml_snapshot!(rows);
}
