//! The experiment protocol: determinism across thread counts, the pinned `report.json` field
//! names, the figures, the handling of trials without a window, and the statistics.

use std::collections::BTreeMap;

use mock_hw::phantom::Preset;
use palpate::analysis::experiment::{
    self, ExperimentError, ExperimentOptions, Series, TrialMode, TrialResult, TrialRunner,
    TrialSpec, TrialStatus, Window,
};
use palpate::analysis::stats::ranksum::rank_sum_exact;
use palpate::sim::world::WorldConfig;
use serde_json::Value;

/// The paper's protocol with shortened waits (as `tests/common/mod.rs`'s `quick_config`): the
/// probe starts 2 mm above the surface, the static settle is 300 ms and the window 3 s.
fn quick_world() -> WorldConfig {
    let mut config = WorldConfig::default();
    config.geometry.approach_height_mm = 2.0;
    let c = &mut config.session.controller;
    c.static_indentation.settle_ms = 300.0;
    c.static_indentation.measure_ms = 100.0;
    c.autonomous.post_threshold_window_s = 3.0;
    c.limits.max_trial_s = 20.0;
    config.max_sim_s = 60.0;
    config
}

fn small(seed: u64, threads: Option<usize>) -> ExperimentOptions {
    ExperimentOptions {
        trials: 2,
        locations: vec![Preset::None, Preset::Nodule15],
        seed,
        world: quick_world(),
        threads,
    }
}

fn run(options: &ExperimentOptions) -> experiment::ExperimentReport {
    experiment::run(options, &|_| {}).expect("the small experiment runs")
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("palpate-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn same_seed_same_report_whatever_the_thread_count() {
    let one = run(&small(7, Some(1))).to_json().unwrap();
    let three = run(&small(7, Some(3))).to_json().unwrap();
    assert_eq!(one, three, "the report must not depend on the thread count");
    let again = run(&small(7, None)).to_json().unwrap();
    assert_eq!(one, again);
    let other = run(&small(8, Some(2))).to_json().unwrap();
    assert_ne!(one, other, "another seed gives other trials");
}

#[test]
fn progress_counts_every_trial_once() {
    let seen = std::sync::Mutex::new(Vec::new());
    let report = experiment::run(&small(3, Some(2)), &|p| {
        seen.lock()
            .unwrap()
            .push((p.done, p.total, p.location, p.mode, p.trial));
    })
    .unwrap();
    let mut seen = seen.into_inner().unwrap();
    assert_eq!(seen.len(), 8, "2 locations × 2 trials × 2 modes");
    assert!(seen.iter().all(|s| s.1 == 8));
    seen.sort_by_key(|s| s.0);
    assert_eq!(
        seen.iter().map(|s| s.0).collect::<Vec<_>>(),
        (1..=8).collect::<Vec<_>>()
    );
    // Every static trial is reported before any autonomous one (the threshold needs them).
    let first_autonomous = seen
        .iter()
        .position(|s| s.3 == TrialMode::Autonomous)
        .unwrap();
    assert_eq!(first_autonomous, 4);
    assert_eq!(report.timing.threads, 2);
}

/// The set of key paths of a JSON value, with the types found at each (arrays merged over their
/// elements): it pins the field names, not the simulated numbers.
fn key_paths(
    value: &Value,
    path: &str,
    out: &mut BTreeMap<String, std::collections::BTreeSet<&'static str>>,
) {
    let ty = match value {
        Value::Null => "null",
        Value::Bool(_) => "bool",
        Value::Number(_) => "number",
        Value::String(_) => "string",
        Value::Array(_) => "array",
        Value::Object(_) => "object",
    };
    out.entry(path.to_owned()).or_default().insert(ty);
    match value {
        Value::Array(items) => {
            for item in items {
                key_paths(item, &format!("{path}[]"), out);
            }
        }
        Value::Object(map) if path != ".config" => {
            for (k, v) in map {
                key_paths(v, &format!("{path}.{k}"), out);
            }
        }
        _ => {}
    }
}

#[test]
fn report_json_field_names_are_pinned() {
    let report = run(&small(11, Some(2)));
    let json: Value = serde_json::from_str(&report.to_json().unwrap()).unwrap();
    let mut paths = BTreeMap::new();
    key_paths(&json, "", &mut paths);
    let text: String = paths
        .iter()
        .map(|(k, v)| {
            // A nullable field is pinned by its non-null type, so that whether a simulated trial
            // reached its threshold does not change the snapshot.
            let types: Vec<&str> = v
                .iter()
                .copied()
                .filter(|t| *t != "null" || v.len() == 1)
                .collect();
            format!("{k}: {}\n", types.join("|"))
        })
        .collect();
    insta::assert_snapshot!("report_json_key_paths", text);
    // And a few values that do not depend on the simulation.
    assert_eq!(json["format"], "palpate-experiment/1");
    assert_eq!(json["seed"], 11);
    assert_eq!(json["runner"], "world");
    assert_eq!(json["locations"][0]["location"], "none");
    assert_eq!(json["locations"][1]["location"], "nodule-15");
    assert_eq!(json["locations"][1]["nodule_diameter_mm"], 15.0);
    assert_eq!(
        json["config"]["session"]["controller"]["autonomous"]["post_threshold_window_s"], 3.0,
        "the full base config is in the report"
    );
}

#[test]
fn thresholds_are_the_mean_of_the_static_trials_and_the_tests_match_the_trials() {
    let report = run(&small(5, Some(2)));
    for l in &report.locations {
        let values: Vec<f64> = l.static_stiffness_kpa.iter().flatten().copied().collect();
        assert_eq!(
            values.len(),
            2,
            "{}: both static trials measured",
            l.location
        );
        let mean = values.iter().sum::<f64>() / 2.0;
        assert!((l.threshold_kpa - mean).abs() < 1e-12);
        for t in &l.autonomous_trials {
            assert_eq!(t.threshold_kpa, Some(l.threshold_kpa));
            match t.status {
                TrialStatus::Completed => {
                    let w = t.window.expect("a completed trial has a window");
                    let d = t.difference_to_static_kpa.unwrap();
                    assert!((d - (w.mean_kpa - l.threshold_kpa)).abs() < 1e-12);
                }
                _ => {
                    assert_eq!(t.window, None, "no window without the threshold");
                    assert_eq!(t.difference_to_static_kpa, None);
                }
            }
        }
    }
    let (a, b) = (&report.locations[0], &report.locations[1]);
    let var = |l: &experiment::LocationReport| -> Vec<f64> {
        l.autonomous_trials
            .iter()
            .filter_map(|t| t.window.and_then(|w| w.variance_kpa2))
            .collect()
    };
    let test = &report.tests.variance[0];
    assert_eq!((test.a, test.b), (Preset::None, Preset::Nodule15));
    assert_eq!(test.n_a + test.missing_a, 2);
    assert_eq!(test.n_b + test.missing_b, 2);
    let expected = rank_sum_exact(&var(a), &var(b)).ok().map(|r| r.p_two_sided);
    assert_eq!(test.p_two_sided, expected);
    assert_eq!(report.tests.magnitude.len(), 1, "one pair");
}

#[test]
fn figures_and_report_are_written_with_every_location_label() {
    let report = run(&small(2, Some(2)));
    let dir = temp_dir("experiment-figures");
    let files = experiment::write_outputs(&report, &dir).unwrap();
    for path in [&files.fig6, &files.fig7a, &files.fig7b, &files.fig8] {
        let svg = std::fs::read_to_string(path).unwrap();
        assert!(svg.starts_with("<svg"), "{}", path.display());
        assert!(svg.trim_end().ends_with("</svg>"), "{}", path.display());
        for l in ["none", "nodule-15"] {
            assert!(svg.contains(l), "{} lacks the label {l}", path.display());
        }
    }
    let fig6 = std::fs::read_to_string(&files.fig6).unwrap();
    assert_eq!(
        fig6.matches("<svg").count(),
        3,
        "one document, one panel per location"
    );
    assert!(
        fig6.contains("static "),
        "the static stiffness line is labelled"
    );
    assert!(fig6.contains("stroke-dasharray") || fig6.matches("<polyline").count() > 2);
    let md = std::fs::read_to_string(&files.report_md).unwrap();
    for needle in [
        "| none |",
        "| nodule-15 |",
        "fig6.svg",
        "fig8.svg",
        "0.00794",
    ] {
        assert!(md.contains(needle), "report.md lacks {needle}");
    }
    let json = std::fs::read_to_string(&files.report_json).unwrap();
    assert_eq!(json, report.to_json().unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn locations_parse_from_the_cli_list() {
    assert_eq!(
        experiment::parse_locations("none,3,6,9,12,15").unwrap(),
        Preset::ALL.to_vec()
    );
    assert_eq!(
        experiment::parse_locations(" nodule-12 , none").unwrap(),
        vec![Preset::Nodule12, Preset::None]
    );
    assert!(matches!(
        experiment::parse_locations("3,4"),
        Err(ExperimentError::LocationName { value }) if value == "4"
    ));
    assert!(matches!(
        experiment::parse_locations("3,nodule-3"),
        Err(ExperimentError::DuplicateLocation {
            location: Preset::Nodule3
        })
    ));
    assert!(matches!(
        experiment::parse_locations(" , "),
        Err(ExperimentError::NoLocations)
    ));
}

#[test]
fn bad_options_are_typed_errors() {
    let mut o = small(1, Some(1));
    o.trials = 0;
    assert!(matches!(
        experiment::run(&o, &|_| {}),
        Err(ExperimentError::Trials { trials: 0, .. })
    ));
    let mut o = small(1, Some(1));
    o.locations = vec![Preset::None, Preset::None];
    assert!(matches!(
        experiment::run(&o, &|_| {}),
        Err(ExperimentError::DuplicateLocation { .. })
    ));
    let mut o = small(1, Some(1));
    o.world.phantom = Some(Preset::Nodule3.phantom_config());
    assert!(matches!(
        experiment::run(&o, &|_| {}),
        Err(ExperimentError::PhantomOverride)
    ));
}

#[test]
fn trial_seeds_depend_on_location_trial_and_mode_only() {
    let mut seen = std::collections::HashSet::new();
    for l in Preset::ALL {
        for trial in 0..5 {
            for mode in [TrialMode::Static, TrialMode::Autonomous] {
                assert!(seen.insert(experiment::trial_seed(1, l, trial, mode)));
            }
        }
    }
    assert_eq!(
        experiment::trial_seed(9, Preset::Nodule6, 2, TrialMode::Static),
        experiment::trial_seed(9, Preset::Nodule6, 2, TrialMode::Static)
    );
    assert_ne!(
        experiment::trial_seed(9, Preset::Nodule6, 2, TrialMode::Static),
        experiment::trial_seed(10, Preset::Nodule6, 2, TrialMode::Static)
    );
}

/// A scripted runner: fixed numbers, one trial per location that never reaches its threshold.
/// It shows the trait is enough to plug in another runner, and how missing windows are handled.
struct Scripted;

impl TrialRunner for Scripted {
    fn run_trial(&self, spec: &TrialSpec) -> Result<TrialResult, ExperimentError> {
        let size = spec.location.nodule_diameter_mm().unwrap_or(0.0);
        let k = f64::from(spec.trial);
        let (status, window) = match spec.mode {
            TrialMode::Static => (TrialStatus::StaticComplete, None),
            TrialMode::Autonomous if spec.trial == 0 => (TrialStatus::ThresholdNotReached, None),
            TrialMode::Autonomous => (
                TrialStatus::Completed,
                Some(Window {
                    mean_kpa: 20.0 + 2.0 * size + k,
                    variance_kpa2: Some(1.0 + size * 10.0 + k),
                    samples: 250,
                }),
            ),
        };
        Ok(TrialResult {
            trial: spec.trial,
            mode: spec.mode,
            seed: spec.seed,
            status,
            end_reason: Some(
                if window.is_some() {
                    "completed"
                } else {
                    "max_duration"
                }
                .into(),
            ),
            static_stiffness_kpa: (spec.mode == TrialMode::Static).then_some(20.0 + size + 0.5 * k),
            threshold_kpa: spec.threshold_kpa,
            threshold_reached_at_s: window.map(|_| 1.0),
            threshold_iteration: window.map(|_| 8),
            window,
            difference_to_static_kpa: None,
            relative_to_static: None,
            all_iterations: None,
            iterations: 10,
            mean_steps_per_iteration: 1.0,
            max_depth_mm: 1.0,
            surface_z_mm: None,
            surface_source: None,
            surface_residual_n: None,
            detected_contact_z_mm: None,
            surface_error_mm: None,
            site_offset_mm: None,
            duration_s: 1.0,
            trace_hash: None,
            series: Series {
                t_s: vec![0.0, 0.12],
                stiffness_kpa: vec![Some(20.0 + size), None],
                depth_mm: vec![0.5, 0.75],
                force_n: vec![0.1, 0.12],
            },
            cell: None,
        })
    }

    fn concurrent(&self) -> bool {
        false
    }

    fn name(&self) -> &str {
        "scripted"
    }

    fn config_json(&self) -> Value {
        serde_json::json!({"scripted": true})
    }
}

#[test]
fn trials_without_a_window_are_counted_not_dropped_or_invented() {
    let options = ExperimentOptions {
        trials: 6,
        locations: vec![Preset::None, Preset::Nodule15],
        threads: Some(4),
        ..ExperimentOptions::default()
    };
    let report = experiment::run_with(&options, &Scripted, &|_| {}).unwrap();
    assert_eq!(
        report.timing.threads, 1,
        "a sequential runner gets one thread"
    );
    assert_eq!(report.runner, "scripted");
    let none = &report.locations[0];
    // Static 20, 20.5, … 22.5: threshold 21.25.
    assert!((none.threshold_kpa - 21.25).abs() < 1e-12);
    assert_eq!(none.summary.trials_with_window, 5);
    assert_eq!(none.summary.trials_threshold_not_reached, 1);
    assert_eq!(none.autonomous_trials[0].window, None);
    assert_eq!(none.autonomous_trials[0].difference_to_static_kpa, None);
    // Trials 1..5 have means 21..25: the mean difference is 23 − 21.25.
    let d = none.summary.difference_to_static_kpa.mean.unwrap();
    assert!((d - 1.75).abs() < 1e-12, "{d}");
    // The threshold iteration counts only the trials that reached it; the explored depth all.
    let it = none.summary.threshold_iteration;
    assert_eq!(
        (it.n, it.median, it.min, it.max),
        (5, Some(8.0), Some(8.0), Some(8.0))
    );
    let depth = none.summary.explored_depth_mm;
    assert_eq!((depth.n, depth.median), (6, Some(1.0)));
    for test in report.tests.variance.iter().chain(&report.tests.magnitude) {
        assert_eq!(
            (test.n_a, test.n_b, test.missing_a, test.missing_b),
            (5, 5, 1, 1)
        );
        // Complete separation 5 vs 5: the minimum p.
        let p = test.p_two_sided.unwrap();
        assert!((p - 2.0 / 252.0).abs() < 1e-12, "{p}");
        assert!((test.p_min.unwrap() - 2.0 / 252.0).abs() < 1e-12);
    }
    let dir = temp_dir("experiment-scripted");
    let files = experiment::write_outputs(&report, &dir).unwrap();
    let md = std::fs::read_to_string(&files.report_md).unwrap();
    assert!(md.contains("max_duration"), "the missing window is shown");
    assert!(md.contains("0.00794 *"));
    let _ = std::fs::remove_dir_all(&dir);
}
