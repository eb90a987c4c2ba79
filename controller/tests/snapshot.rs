//! An insta snapshot of the full event trace of one autonomous trial and one static trial against a tissue
//! written here (F = k·d^1.5 with k for E = 20 kPa, R = 4 mm, ν = 0.5) and a robot that completes every move
//! 30 ms after it is commanded; the sensor samples at 1 kHz. Floats are rounded to 4 decimals
//! at every depth.

mod common;

use common::{World, run};
use insta::internals::Content;
use palpate_controller::{Config, Mode, Output};
use serde::Serialize;

/// Round every float at any depth to 4 decimals (insta's `rounded_redaction` stops at the first matching node).
fn round_deep(value: Content) -> Content {
    let r = |v: Vec<Content>| v.into_iter().map(round_deep).collect::<Vec<_>>();
    let rf = |v: Vec<(&'static str, Content)>| {
        v.into_iter()
            .map(|(k, c)| (k, round_deep(c)))
            .collect::<Vec<_>>()
    };
    match value {
        Content::F64(f) => Content::F64((f * 1e4).round() / 1e4 + 0.0),
        Content::F32(f) => Content::F64((f64::from(f) * 1e4).round() / 1e4 + 0.0),
        Content::Some(b) => Content::Some(Box::new(round_deep(*b))),
        Content::NewtypeStruct(n, b) => Content::NewtypeStruct(n, Box::new(round_deep(*b))),
        Content::NewtypeVariant(n, i, v, b) => {
            Content::NewtypeVariant(n, i, v, Box::new(round_deep(*b)))
        }
        Content::Seq(v) => Content::Seq(r(v)),
        Content::Tuple(v) => Content::Tuple(r(v)),
        Content::TupleStruct(n, v) => Content::TupleStruct(n, r(v)),
        Content::TupleVariant(n, i, vn, v) => Content::TupleVariant(n, i, vn, r(v)),
        Content::Map(v) => Content::Map(v.into_iter().map(|(k, c)| (k, round_deep(c))).collect()),
        Content::Struct(n, v) => Content::Struct(n, rf(v)),
        Content::StructVariant(n, i, vn, v) => Content::StructVariant(n, i, vn, rf(v)),
        other => other,
    }
}

#[derive(Serialize)]
struct Entry {
    t_ms: f64,
    output: Output,
}

fn world() -> World {
    World {
        surface_z_mm: 0.0,
        // (4/3)·E/(1−ν²)·√R with E = 0.02 N/mm², ν = 0.5, R = 4 mm.
        k_n_per_mm15: 4.0 / 3.0 * 0.02 / 0.75 * 2.0,
        move_delays_ms: vec![30],
        ack: true,
        sensor_period_ms: 1,
        sensor_latency_ms: 0,
        faults: Vec::new(),
        max_steps: 1_000_000,
    }
}

fn config() -> Config {
    let mut cfg = Config::default();
    cfg.geometry.start_mm = [0.0, 0.0, 1.0];
    cfg.contact.approach_step_mm = 0.25;
    cfg.autonomous.post_threshold_window_s = 1.0;
    cfg.limits.max_trial_s = 10.0;
    cfg.static_indentation.settle_ms = 200.0;
    cfg.static_indentation.measure_ms = 50.0;
    cfg
}

fn entries(trace: &common::Trace) -> Vec<Entry> {
    trace
        .outputs
        .iter()
        .map(|(t, o)| Entry {
            t_ms: t.as_ms_f64(),
            output: o.clone(),
        })
        .collect()
}

#[test]
fn autonomous_trial_trace() {
    let cfg = config();
    let mode = Mode::Autonomous {
        threshold_kpa: 20.0,
        surface_z_mm: None,
    };
    let trace = run(cfg.clone(), mode, &world());
    assert!(trace.violations.is_empty(), "{:?}", trace.violations);
    assert!(common::check_trace(&cfg, mode, &trace).is_ok());
    // Same inputs, same outputs.
    let again = run(cfg, mode, &world());
    assert_eq!(
        format!("{:?}", trace.outputs),
        format!("{:?}", again.outputs)
    );
    insta::with_settings!({ sort_maps => true }, {
        insta::assert_yaml_snapshot!(entries(&trace), { "[]" => insta::dynamic_redaction(|v, _| round_deep(v)) });
    });
}

#[test]
fn static_trial_trace() {
    let cfg = config();
    let trace = run(cfg.clone(), Mode::Static, &world());
    assert!(trace.violations.is_empty(), "{:?}", trace.violations);
    assert!(common::check_trace(&cfg, Mode::Static, &trace).is_ok());
    insta::with_settings!({ sort_maps => true }, {
        insta::assert_yaml_snapshot!(entries(&trace), { "[]" => insta::dynamic_redaction(|v, _| round_deep(v)) });
    });
}
