//! The controller's safety and protocol properties over any valid config, any timing and any force readings
//! (negative, huge, NaN, ±inf, late, missing): depth limit and floor, exact ±step and lateral range, bounded
//! termination with a retract, exactly `order` (= 2) seeding steps before the loop.

mod common;

use common::{SampleFault, World, cases, check_trace, run};
use palpate_controller::{
    ArFeedback, Config, DepthReference, Event, LateralAxis, LateralRange, Mode, Output,
    SurfaceSource,
};
use proptest::prelude::*;

fn fault() -> impl Strategy<Value = SampleFault> {
    prop_oneof![
        40 => Just(SampleFault::None),
        1 => Just(SampleFault::Nan),
        1 => Just(SampleFault::PosInf),
        1 => Just(SampleFault::NegInf),
        1 => Just(SampleFault::Huge),
        3 => (0.0..2.0f64).prop_map(SampleFault::Negative),
        4 => Just(SampleFault::Drop),
        3 => (1u64..400).prop_map(SampleFault::Late),
        6 => (-0.3..0.3f64).prop_map(SampleFault::Offset),
    ]
}

prop_compose! {
    fn world()(
        surface_z_mm in -5.0..5.0f64,
        e_kpa in 3.0..160.0f64,
        move_delays_ms in prop::collection::vec(1u64..300, 1..6),
        ack in any::<bool>(),
        sensor_period_ms in 1u64..25,
        sensor_latency_ms in 0u64..20,
        faulty in any::<bool>(),
        faults in prop::collection::vec(fault(), 1..40),
    ) -> World {
        // F = k·d^1.5 with k = (4/3)·E/(1−ν²)·√R, R = 4 mm, ν = 0.5, E in N/mm².
        let k = 4.0 / 3.0 * (e_kpa / 1000.0) / 0.75 * 2.0;
        World {
            surface_z_mm,
            k_n_per_mm15: k,
            move_delays_ms,
            ack,
            sensor_period_ms,
            sensor_latency_ms,
            faults: if faulty { faults } else { Vec::new() },
            max_steps: 2_000_000,
        }
    }
}

prop_compose! {
    fn config(surface_hint: f64)(
        gap in 0.0..4.0f64,
        approach_step in 0.05..1.0f64,
        extra_approach in -1.0..6.0f64,
        depth_limit in 0.6..6.0f64,
        floor_below_contact in 0.3..9.0f64,
        step in 0.05..0.3f64,
        min_depth in 0.0..0.3f64,
        tolerance in 0.0..0.05f64,
        iteration_ms in 20.0..200.0f64,
        freq in 0.0..5.0f64,
        range in 0.0..4.0f64,
        amplitude in any::<bool>(),
        axis_y in any::<bool>(),
        window_s in 0.1..3.0f64,
        max_trial_s in 0.3..6.0f64,
        threshold_n in 0.005..0.1f64,
        force_limit in 0.3..5.0f64,
        stale_ms in 15.0..200.0f64,
        reply_ms in 20.0..1000.0f64,
        c in 0.0..0.05f64,
        noise in 0.0..0.02f64,
        seed in any::<u64>(),
        predicted in any::<bool>(),
        holding in any::<bool>(),
        min_contact in 0.0..1.0f64,
    ) -> Config {
        let mut cfg = Config::default();
        let start_z = surface_hint + gap;
        cfg.geometry.start_mm = [1.0, -2.0, start_z];
        cfg.geometry.z_floor_mm = surface_hint - floor_below_contact;
        cfg.geometry.lateral_axis = if axis_y { LateralAxis::Y } else { LateralAxis::X };
        cfg.contact.approach_step_mm = approach_step;
        cfg.contact.max_approach_mm = (gap + extra_approach).max(0.05);
        cfg.contact.threshold_n = threshold_n;
        cfg.limits.depth_limit_mm = depth_limit;
        cfg.limits.force_limit_n = force_limit.max(threshold_n * 2.0);
        cfg.limits.max_trial_s = max_trial_s;
        cfg.limits.sensor_stale_ms = stale_ms;
        cfg.limits.robot_reply_timeout_ms = reply_ms;
        cfg.limits.move_timeout_ms = reply_ms * 2.0;
        cfg.autonomous.step_mm = step;
        cfg.autonomous.min_depth_mm = min_depth.min(depth_limit - step - 0.01).max(0.0);
        cfg.autonomous.tolerance_n = tolerance;
        cfg.autonomous.iteration_ms = iteration_ms;
        cfg.autonomous.lateral_frequency_hz = freq;
        cfg.autonomous.lateral_range_mm = range;
        cfg.autonomous.lateral_range = if amplitude { LateralRange::Amplitude } else { LateralRange::PeakToPeak };
        cfg.autonomous.post_threshold_window_s = window_s;
        cfg.autonomous.ar_feedback = if predicted { ArFeedback::Predicted } else { ArFeedback::Measured };
        cfg.autonomous.lateral_while_holding = holding;
        cfg.ar.c = c;
        cfg.ar.noise_sigma_n = noise;
        cfg.ar.seed = seed;
        cfg.ar.sample_period_ms = iteration_ms;
        cfg.static_indentation.depth_mm = depth_limit.min(5.0);
        cfg.static_indentation.step_mm = step;
        cfg.static_indentation.settle_ms = iteration_ms;
        cfg.static_indentation.measure_ms = iteration_ms;
        cfg.stiffness.min_contact_depth_mm = min_contact;
        cfg
    }
}

/// A carried surface estimate: none, or anywhere from 3 mm below to 3 mm above the true surface
/// (inside and outside the band the controller accepts).
fn carried(surface_z_mm: f64) -> impl Strategy<Value = Option<f64>> {
    prop_oneof![
        1 => Just(None),
        2 => (-3.0..3.0f64).prop_map(move |offset| Some(surface_z_mm + offset)),
    ]
}

fn scenario() -> impl Strategy<Value = (Config, Mode, World)> {
    (world(), 1.0..150.0f64, any::<bool>(), any::<bool>()).prop_flat_map(
        |(w, threshold_kpa, is_static, detected)| {
            let mode = (carried(w.surface_z_mm)).prop_map(move |surface_z_mm| {
                if is_static {
                    Mode::Static
                } else {
                    Mode::Autonomous {
                        threshold_kpa,
                        surface_z_mm,
                    }
                }
            });
            let cfg = config(w.surface_z_mm).prop_map(move |mut cfg| {
                if detected {
                    cfg.stiffness.depth_reference = DepthReference::Detected;
                }
                cfg
            });
            (cfg, mode, Just(w))
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    /// Properties 1–4 on every generated trial.
    #[test]
    fn every_trial_is_safe_and_terminates((cfg, mode, w) in scenario()) {
        prop_assume!(cfg.validate().is_ok());
        let trace = run(cfg.clone(), mode, &w);
        if let Err(e) = check_trace(&cfg, mode, &trace) {
            let tail: Vec<_> = trace.outputs.iter().rev().take(12).rev().collect();
            return Err(TestCaseError::fail(format!("{e}\ntrace tail: {tail:#?}")));
        }
    }

    /// Fault-free trials against soft tissue reach the loop: the properties are not vacuous.
    #[test]
    fn clean_trials_reach_the_loop((cfg, _mode, mut w) in scenario()) {
        prop_assume!(cfg.validate().is_ok());
        w.faults.clear();
        w.k_n_per_mm15 = 0.05;
        w.sensor_latency_ms = 0;
        w.sensor_period_ms = w.sensor_period_ms.min(5);
        w.move_delays_ms = vec![5];
        let mut cfg = cfg;
        cfg.contact.max_approach_mm = cfg.geometry.start_mm[2] - w.surface_z_mm + 3.0;
        cfg.contact.threshold_n = 0.005;
        cfg.limits.force_limit_n = 5.0;
        cfg.limits.sensor_stale_ms = 100.0;
        cfg.limits.robot_reply_timeout_ms = 500.0;
        cfg.limits.max_trial_s = 5.0;
        cfg.geometry.z_floor_mm = w.surface_z_mm - 8.0;
        prop_assume!(cfg.validate().is_ok());
        let mode = Mode::Autonomous { threshold_kpa: 1e6, surface_z_mm: None };
        let trace = run(cfg.clone(), mode, &w);
        prop_assert!(check_trace(&cfg, mode, &trace).is_ok(), "{:?}", check_trace(&cfg, mode, &trace));
        let outcome = trace.outcome();
        prop_assert!(
            matches!(outcome.as_ref().map(|o| &o.reason), Some(palpate_controller::EndReason::MaxDuration)),
            "{outcome:?}"
        );
        prop_assert!(outcome.is_some_and(|o| o.summary.iterations > 0));
    }

    /// On clean Hertzian data the contact-point fit finds the true surface, and the static
    /// stiffness divides by the depth below it.
    #[test]
    fn clean_static_trials_fit_the_true_surface((cfg, _mode, mut w) in scenario()) {
        w.faults.clear();
        w.sensor_latency_ms = 0;
        let mut cfg = cfg;
        cfg.stiffness.depth_reference = DepthReference::Fitted;
        prop_assume!(cfg.validate().is_ok());
        let trace = run(cfg.clone(), Mode::Static, &w);
        prop_assert!(check_trace(&cfg, Mode::Static, &trace).is_ok(), "{:?}", check_trace(&cfg, Mode::Static, &trace));
        let estimate = trace.outputs.iter().find_map(|(_, o)| match o {
            Output::Event(Event::SurfaceEstimated { estimate, .. }) => Some(*estimate),
            _ => None,
        });
        let completed = trace.outcome().is_some_and(|o| o.reason == palpate_controller::EndReason::StaticComplete);
        if let (Some(e), true) = (estimate, completed) {
            prop_assert_eq!(e.source, SurfaceSource::Fitted);
            prop_assert!((e.z_mm - w.surface_z_mm).abs() < 0.01, "fit {} vs true {}", e.z_mm, w.surface_z_mm);
            prop_assert!(e.z_mm >= e.detected_z_mm - cfg.contact.approach_step_mm - 1e-9);
        }
    }
}
