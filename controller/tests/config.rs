//! Config defaults are the paper's values, every validation error names its field and range, serde refuses
//! unknown fields, and `Controller::new` refuses what `validate` refuses.

use palpate_controller::{ArSign, Config, ConfigError, Controller, LateralRange, Mode, Timestamp};

fn field_of(e: &ConfigError) -> String {
    match e {
        ConfigError::OutOfRange { field, .. } | ConfigError::Relation { field, .. } => {
            (*field).to_string()
        }
        ConfigError::ArShape(_) | ConfigError::UnstableAr { .. } => "ar.a".to_string(),
        other => format!("{other:?}"),
    }
}

#[test]
fn defaults_are_the_papers_values_and_valid() {
    let c = Config::default();
    assert_eq!(c.validate(), Ok(()));
    assert_eq!(c.ar.a, vec![1.0, -1.706, 0.721]);
    assert_eq!(c.ar.sign, ArSign::Matlab);
    assert_eq!(c.ar.c.to_bits(), 0.0f64.to_bits());
    assert_eq!(c.autonomous.step_mm.to_bits(), 0.25f64.to_bits());
    assert_eq!(c.autonomous.tolerance_n.to_bits(), 0.01f64.to_bits());
    assert_eq!(c.autonomous.iteration_ms.to_bits(), 120.0f64.to_bits());
    assert_eq!(
        c.autonomous.lateral_frequency_hz.to_bits(),
        1.8f64.to_bits()
    );
    assert_eq!(c.autonomous.lateral_range_mm.to_bits(), 2.0f64.to_bits());
    assert_eq!(c.autonomous.lateral_range, LateralRange::PeakToPeak);
    assert_eq!(
        c.autonomous.lateral_amplitude_mm().to_bits(),
        1.0f64.to_bits()
    );
    assert_eq!(
        c.autonomous.post_threshold_window_s.to_bits(),
        30.0f64.to_bits()
    );
    assert_eq!(c.limits.depth_limit_mm.to_bits(), 6.0f64.to_bits());
    assert_eq!(c.limits.force_limit_n.to_bits(), 5.0f64.to_bits());
    assert_eq!(c.contact.threshold_n.to_bits(), 0.02f64.to_bits());
    assert_eq!(c.static_indentation.depth_mm.to_bits(), 5.0f64.to_bits());
    assert_eq!(c.stiffness.indenter_radius_mm.to_bits(), 4.0f64.to_bits());
    assert_eq!(c.stiffness.poisson.to_bits(), 0.5f64.to_bits());
}

/// Each case: a mutation, the field the error must name, and a fragment of the allowed range in the message.
#[allow(
    clippy::type_complexity,
    reason = "a table of closures is the clearest form here"
)]
fn cases() -> Vec<(&'static str, Box<dyn Fn(&mut Config)>, &'static str)> {
    vec![
        (
            "depth limit above 6 mm",
            Box::new(|c: &mut Config| c.limits.depth_limit_mm = 6.5),
            "limits.depth_limit_mm",
        ),
        (
            "zero depth limit",
            Box::new(|c: &mut Config| c.limits.depth_limit_mm = 0.0),
            "limits.depth_limit_mm",
        ),
        (
            "zero step",
            Box::new(|c: &mut Config| c.autonomous.step_mm = 0.0),
            "autonomous.step_mm",
        ),
        (
            "negative period",
            Box::new(|c: &mut Config| c.autonomous.iteration_ms = -120.0),
            "autonomous.iteration_ms",
        ),
        (
            "NaN tolerance",
            Box::new(|c: &mut Config| c.autonomous.tolerance_n = f64::NAN),
            "autonomous.tolerance_n",
        ),
        (
            "negative frequency",
            Box::new(|c: &mut Config| c.autonomous.lateral_frequency_hz = -1.0),
            "autonomous.lateral_frequency_hz",
        ),
        (
            "negative range",
            Box::new(|c: &mut Config| c.autonomous.lateral_range_mm = -2.0),
            "autonomous.lateral_range_mm",
        ),
        (
            "zero window",
            Box::new(|c: &mut Config| c.autonomous.post_threshold_window_s = 0.0),
            "autonomous.post_threshold_window_s",
        ),
        (
            "min depth beyond limit",
            Box::new(|c: &mut Config| c.autonomous.min_depth_mm = 7.0),
            "autonomous.min_depth_mm",
        ),
        (
            "min depth leaves no room",
            Box::new(|c: &mut Config| c.autonomous.min_depth_mm = 5.9),
            "autonomous.step_mm",
        ),
        (
            "infinite start",
            Box::new(|c: &mut Config| c.geometry.start_mm[2] = f64::INFINITY),
            "geometry.start_mm[2]",
        ),
        (
            "floor above start",
            Box::new(|c: &mut Config| c.geometry.z_floor_mm = 20.0),
            "geometry.z_floor_mm",
        ),
        (
            "zero retract height",
            Box::new(|c: &mut Config| c.geometry.retract_height_mm = 0.0),
            "geometry.retract_height_mm",
        ),
        (
            "zero contact threshold",
            Box::new(|c: &mut Config| c.contact.threshold_n = 0.0),
            "contact.threshold_n",
        ),
        (
            "threshold above force limit",
            Box::new(|c: &mut Config| c.contact.threshold_n = 6.0),
            "contact.threshold_n",
        ),
        (
            "zero approach step",
            Box::new(|c: &mut Config| c.contact.approach_step_mm = 0.0),
            "contact.approach_step_mm",
        ),
        (
            "negative approach distance",
            Box::new(|c: &mut Config| c.contact.max_approach_mm = -1.0),
            "contact.max_approach_mm",
        ),
        (
            "static deeper than limit",
            Box::new(|c: &mut Config| {
                c.limits.depth_limit_mm = 4.0;
            }),
            "static_indentation.depth_mm",
        ),
        (
            "static depth above 6",
            Box::new(|c: &mut Config| c.static_indentation.depth_mm = 6.1),
            "static_indentation.depth_mm",
        ),
        (
            "zero static step",
            Box::new(|c: &mut Config| c.static_indentation.step_mm = 0.0),
            "static_indentation.step_mm",
        ),
        (
            "negative settle",
            Box::new(|c: &mut Config| c.static_indentation.settle_ms = -1.0),
            "static_indentation.settle_ms",
        ),
        (
            "zero measure",
            Box::new(|c: &mut Config| c.static_indentation.measure_ms = 0.0),
            "static_indentation.measure_ms",
        ),
        (
            "zero force limit",
            Box::new(|c: &mut Config| c.limits.force_limit_n = 0.0),
            "limits.force_limit_n",
        ),
        (
            "zero max trial",
            Box::new(|c: &mut Config| c.limits.max_trial_s = 0.0),
            "limits.max_trial_s",
        ),
        (
            "zero staleness",
            Box::new(|c: &mut Config| c.limits.sensor_stale_ms = 0.0),
            "limits.sensor_stale_ms",
        ),
        (
            "zero reply timeout",
            Box::new(|c: &mut Config| c.limits.robot_reply_timeout_ms = 0.0),
            "limits.robot_reply_timeout_ms",
        ),
        (
            "zero move timeout",
            Box::new(|c: &mut Config| c.limits.move_timeout_ms = 0.0),
            "limits.move_timeout_ms",
        ),
        (
            "zero position tolerance",
            Box::new(|c: &mut Config| c.limits.position_tolerance_mm = 0.0),
            "limits.position_tolerance_mm",
        ),
        (
            "NaN c",
            Box::new(|c: &mut Config| c.ar.c = f64::NAN),
            "ar.c",
        ),
        (
            "negative noise",
            Box::new(|c: &mut Config| c.ar.noise_sigma_n = -0.1),
            "ar.noise_sigma_n",
        ),
        (
            "zero AR period",
            Box::new(|c: &mut Config| c.ar.sample_period_ms = 0.0),
            "ar.sample_period_ms",
        ),
        (
            "empty A-polynomial",
            Box::new(|c: &mut Config| c.ar.a = vec![1.0]),
            "ar.a",
        ),
        (
            "leading coefficient",
            Box::new(|c: &mut Config| c.ar.a = vec![2.0, -1.706, 0.721]),
            "ar.a",
        ),
        (
            "opposite sign unstable",
            Box::new(|c: &mut Config| c.ar.sign = ArSign::Opposite),
            "ar.a",
        ),
        (
            "zero radius",
            Box::new(|c: &mut Config| c.stiffness.indenter_radius_mm = 0.0),
            "stiffness.indenter_radius_mm",
        ),
        (
            "poisson above 0.5",
            Box::new(|c: &mut Config| c.stiffness.poisson = 0.6),
            "stiffness.poisson",
        ),
        (
            "negative min contact depth",
            Box::new(|c: &mut Config| c.stiffness.min_contact_depth_mm = -0.1),
            "stiffness.min_contact_depth_mm",
        ),
        (
            "zero travel speed",
            Box::new(|c: &mut Config| c.speeds.travel_mm_s = 0.0),
            "speeds.travel_mm_s",
        ),
        (
            "huge approach speed",
            Box::new(|c: &mut Config| c.speeds.approach_mm_s = 1e6),
            "speeds.approach_mm_s",
        ),
        (
            "NaN step speed",
            Box::new(|c: &mut Config| c.speeds.step_mm_s = f64::NAN),
            "speeds.step_mm_s",
        ),
        (
            "negative retract speed",
            Box::new(|c: &mut Config| c.speeds.retract_mm_s = -5.0),
            "speeds.retract_mm_s",
        ),
    ]
}

#[test]
fn each_config_error_names_its_field() {
    for (name, mutate, field) in cases() {
        let mut c = Config::default();
        mutate(&mut c);
        let Err(err) = c.validate() else {
            panic!("{name}: accepted")
        };
        assert_eq!(field_of(&err), field, "{name}: {err}");
        let msg = err.to_string();
        assert!(
            msg.contains(field),
            "{name}: message {msg:?} does not name {field}"
        );
        match &err {
            ConfigError::OutOfRange { allowed, .. } => {
                assert!(msg.contains(allowed), "{name}: {msg}")
            }
            ConfigError::UnstableAr { roots } => {
                assert!(roots.0.iter().any(|r| r.modulus() >= 1.0), "{name}: {msg}");
                assert!(msg.contains("2.05"), "{name}: roots not printed: {msg}");
            }
            _ => {}
        }
        assert!(
            Controller::new(c.clone(), Mode::Static, Timestamp::ZERO).is_err(),
            "{name}: Controller::new accepted an invalid config"
        );
    }
}

#[test]
fn unstable_ar_is_allowed_when_asked() {
    let mut c = Config::default();
    c.ar.sign = ArSign::Opposite;
    c.ar.allow_unstable = true;
    assert_eq!(c.validate(), Ok(()));
}

#[test]
fn mode_threshold_is_checked() {
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        match Controller::new(
            Config::default(),
            Mode::Autonomous {
                threshold_kpa: bad,
                surface_z_mm: None,
            },
            Timestamp::ZERO,
        ) {
            Err(ConfigError::OutOfRange { field, .. }) => assert_eq!(field, "mode.threshold_kpa"),
            other => panic!("threshold {bad}: {other:?}"),
        }
    }
    assert!(
        Controller::new(
            Config::default(),
            Mode::Autonomous {
                threshold_kpa: 20.0,
                surface_z_mm: None,
            },
            Timestamp::ZERO
        )
        .is_ok()
    );
}

#[test]
fn resampling_keeps_the_steady_state() {
    let mut c = Config::default();
    c.ar.c = 0.015;
    c.ar.sample_period_ms = 60.0;
    let m = match c.ar_model() {
        Ok(m) => m,
        Err(e) => panic!("{e}"),
    };
    // Poles squared (120 ms / 60 ms = 2), steady state 0.015/0.015 = 1 N kept.
    let roots = m.roots();
    assert!(
        roots
            .iter()
            .any(|r| (r.re - 0.9338f64.powi(2)).abs() < 1e-3),
        "{roots:?}"
    );
    let level = m.c() * m.dc_gain().unwrap_or(f64::NAN);
    assert!((level - 1.0).abs() < 1e-9, "{level}");
}

#[test]
fn serde_round_trip_and_unknown_fields() {
    let c = Config::default();
    let text = toml::to_string(&c).unwrap_or_else(|e| panic!("{e}"));
    assert!(text.contains("depth_limit_mm = 6.0"), "{text}");
    assert!(text.contains("lateral_range = \"peak_to_peak\""), "{text}");
    let back: Config = toml::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back, c);
    // Missing sections and fields take the defaults.
    let partial: Config =
        toml::from_str("[limits]\ndepth_limit_mm = 4.0\n").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(partial.limits.depth_limit_mm.to_bits(), 4.0f64.to_bits());
    assert_eq!(partial.autonomous, Config::default().autonomous);
    // Unknown fields are refused at every level.
    for bad in [
        "depth_limit = 6.0\n",
        "[limits]\ndepth_limt_mm = 6.0\n",
        "[ar]\nsign = \"backwards\"\n",
    ] {
        assert!(toml::from_str::<Config>(bad).is_err(), "accepted {bad:?}");
    }
}

/// The seeding steps go `order · step` below contact before the loop can check anything: a config whose
/// seeding alone would pass the depth limit is refused, naming the step.
#[test]
fn seeding_deeper_than_the_depth_limit_is_refused() {
    let mut c = Config::default();
    c.limits.depth_limit_mm = 0.4;
    c.static_indentation.depth_mm = 0.4;
    c.autonomous.step_mm = 0.25;
    assert_eq!(c.ar.a.len() - 1, 2);
    match c.validate() {
        Err(ConfigError::Relation { field, .. }) => assert_eq!(field, "autonomous.step_mm"),
        other => panic!("2 × 0.25 mm seeding against a 0.4 mm limit: {other:?}"),
    }
}

/// The depth relations are inclusive: seeding to exactly the depth limit, and a minimum depth exactly one step
/// above the limit, are valid.
#[test]
fn seeding_to_exactly_the_depth_limit_is_valid() {
    let mut c = Config::default();
    c.limits.depth_limit_mm = 0.5;
    c.static_indentation.depth_mm = 0.5;
    c.autonomous.step_mm = 0.25;
    assert_eq!(c.validate(), Ok(()));
    let mut c = Config::default();
    c.autonomous.min_depth_mm = 5.75;
    assert_eq!(c.validate(), Ok(()));
    c.autonomous.step_mm = 3.0;
    c.autonomous.min_depth_mm = 0.0;
    c.static_indentation.depth_mm = 5.0;
    assert_eq!(c.validate(), Ok(()));
}

/// Re-discretisation does not depend on the sign convention the coefficients are written in: the literal-sum
/// form of the paper's model, resampled, is the same recursion as the MATLAB form resampled.
#[test]
fn resampling_is_the_same_under_either_sign_convention() {
    let mut matlab = Config::default();
    matlab.ar.c = 0.015;
    matlab.ar.sample_period_ms = 60.0;
    let mut opposite = matlab.clone();
    opposite.ar.sign = ArSign::Opposite;
    opposite.ar.a = vec![1.0, 1.706, -0.721];
    let (m, o) = match (matlab.ar_model(), opposite.ar_model()) {
        (Ok(m), Ok(o)) => (m, o),
        other => panic!("{other:?}"),
    };
    assert_eq!(m.phi().len(), 2);
    for (x, y) in m.phi().iter().zip(o.phi()) {
        assert!((x - y).abs() < 1e-12, "{:?} vs {:?}", m.phi(), o.phi());
    }
    // Poles squared: phi = (z1² + z2², −z1²·z2²) for z ≈ 0.934, 0.772.
    assert!((m.phi()[0] - (1.706f64.powi(2) - 2.0 * 0.721)).abs() < 1e-9);
    assert!((m.phi()[1] + 0.721f64.powi(2)).abs() < 1e-9);
    assert!((m.c() - o.c()).abs() < 1e-15);
    // The opposite form keeps its own sign in the polynomial.
    assert!(o.a_poly()[1] > 0.0 && m.a_poly()[1] < 0.0);
}

/// With the AR period equal to the iteration period the configured model is used as written; a period half as
/// long squares the poles and rescales c to keep the steady state (the level 66.7 · c).
#[test]
fn the_ar_model_is_resampled_only_when_the_periods_differ() {
    let mut c = Config::default();
    c.ar.c = 0.01;
    let same = c.ar_model().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(same.a_poly(), &[1.0, -1.706, 0.721]);
    assert_eq!(same.c().to_bits(), 0.01f64.to_bits());
    c.autonomous.iteration_ms = 240.0;
    let slower = c.ar_model().unwrap_or_else(|e| panic!("{e}"));
    let level = |m: &palpate_controller::ArModel| m.c() * m.dc_gain().unwrap_or(f64::NAN);
    assert!((level(&slower) - level(&same)).abs() < 1e-9);
    assert!((slower.phi()[1] + 0.721f64.powi(2)).abs() < 1e-9);
}

/// `ar_model` is public and may be called without `validate`: a period that is zero, negative or
/// not finite is an error naming its field, never a model built from a meaningless ratio.
#[test]
fn the_ar_model_refuses_a_period_that_gives_no_resampling_ratio() {
    for (iteration_ms, sample_period_ms, field) in [
        (120.0, 0.0, "ar.sample_period_ms"),
        (120.0, f64::NAN, "ar.sample_period_ms"),
        (120.0, -120.0, "ar.sample_period_ms"),
        (f64::INFINITY, 120.0, "autonomous.iteration_ms"),
        (0.0, 120.0, "autonomous.iteration_ms"),
    ] {
        let mut c = Config::default();
        c.autonomous.iteration_ms = iteration_ms;
        c.ar.sample_period_ms = sample_period_ms;
        match c.ar_model() {
            Err(ConfigError::OutOfRange { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{iteration_ms} / {sample_period_ms}: {other:?}"),
        }
    }
}
