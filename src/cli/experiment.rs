//! `palpate experiment`: the command-line face of [`crate::analysis::experiment`].

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use super::exit;
use crate::analysis::experiment::{self, ExperimentError, ExperimentOptions, ExperimentReport};

/// `palpate experiment`'s arguments.
pub(super) struct ExperimentArgs {
    pub(super) config: Option<PathBuf>,
    pub(super) trials: u32,
    pub(super) locations: String,
    pub(super) seed: u64,
    pub(super) out: PathBuf,
    pub(super) threads: Option<usize>,
    pub(super) window_s: Option<f64>,
    pub(super) max_trial_s: Option<f64>,
    pub(super) settle_ms: Option<f64>,
}

#[derive(Debug, Serialize)]
struct ExperimentJson<'a> {
    command: &'static str,
    seed: u64,
    trials: u32,
    locations: Vec<&'static str>,
    runner: &'a str,
    files: Vec<&'a Path>,
    wall_s: f64,
    threads: usize,
    simulated_s: f64,
    exit_code: i32,
}

fn usage_error(e: &ExperimentError) -> bool {
    matches!(
        e,
        ExperimentError::Trials { .. }
            | ExperimentError::NoLocations
            | ExperimentError::DuplicateLocation { .. }
            | ExperimentError::LocationName { .. }
            | ExperimentError::PhantomOverride
            | ExperimentError::Cell { .. }
    )
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.digits$}"))
}

/// The console summary: one row per location.
fn table(report: &ExperimentReport) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<10} {:>12} {:>14} {:>16} {:>14} {:>8}",
        "location", "static kPa", "window mean", "window var kPa2", "diff kPa", "windows"
    );
    for l in &report.locations {
        let s = &l.summary;
        let _ = writeln!(
            out,
            "{:<10} {:>12.2} {:>14} {:>16} {:>14} {:>5}/{}",
            l.location.name(),
            l.threshold_kpa,
            fmt_opt(s.mean_kpa.mean, 2),
            fmt_opt(s.variance_kpa2.mean, 3),
            fmt_opt(s.difference_to_static_kpa.mean, 2),
            s.trials_with_window,
            s.trials
        );
    }
    let p = |t: &[experiment::PairTest]| {
        t.iter()
            .filter_map(|t| t.p_two_sided)
            .fold(None, |m: Option<f64>, p| Some(m.map_or(p, |m| m.min(p))))
    };
    let _ = writeln!(
        out,
        "rank-sum tests: {} pairs; smallest p: variance {}, magnitude {}",
        report.tests.variance.len(),
        fmt_opt(p(&report.tests.variance), 5),
        fmt_opt(p(&report.tests.magnitude), 5)
    );
    out
}

pub(super) fn experiment(args: &ExperimentArgs, json: bool) -> i32 {
    let locations = match experiment::parse_locations(&args.locations) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("palpate {e}");
            return exit::USAGE;
        }
    };
    let mut options = ExperimentOptions {
        trials: args.trials,
        locations,
        seed: args.seed,
        threads: args.threads,
        ..ExperimentOptions::default()
    };
    let cell = match &args.config {
        Some(path) => match super::common::load_config(path) {
            Ok(c) => Some(c),
            Err(code) => return code,
        },
        None => None,
    };
    let mut cell = cell;
    let c = match cell.as_mut() {
        Some(cell) => &mut cell.session.controller,
        None => &mut options.world.session.controller,
    };
    if let Some(s) = args.window_s {
        c.autonomous.post_threshold_window_s = s;
    }
    if let Some(s) = args.max_trial_s {
        c.limits.max_trial_s = s;
    }
    if let Some(ms) = args.settle_ms {
        c.static_indentation.settle_ms = ms;
    }
    if let Err(e) = c.validate() {
        eprintln!("palpate experiment: {e}");
        return exit::USAGE;
    }
    let cell_runner = match cell {
        Some(cell) => match experiment::CellTrialRunner::new(cell, &options.locations, &args.out) {
            Ok(r) => Some(r),
            Err(e) => {
                eprintln!("palpate {e}");
                return exit::USAGE;
            }
        },
        None => None,
    };
    let total = u64::from(options.trials) * options.locations.len() as u64 * 2;
    let bar = (!json && std::io::stderr().is_terminal()).then(|| {
        let bar = indicatif::ProgressBar::new(total);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} trials {msg} [{elapsed_precise}]",
        ) {
            bar.set_style(style);
        }
        bar
    });
    let progress = |p: experiment::Progress| {
        if let Some(b) = &bar {
            b.set_length(u64::from(p.total));
            b.set_position(u64::from(p.done));
            b.set_message(format!("{} {} #{}", p.location, p.mode.name(), p.trial));
        }
    };
    let started = Instant::now();
    let result = match &cell_runner {
        Some(runner) => {
            let r = experiment::run_with(&options, runner, &progress);
            runner.close();
            r
        }
        None => experiment::run(&options, &progress),
    };
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let report = match result {
        Ok(r) => r,
        Err(e) => {
            eprintln!("palpate {e}");
            return if usage_error(&e) {
                exit::USAGE
            } else if matches!(e, ExperimentError::NoStaticStiffness { .. }) {
                exit::NO_RESULT
            } else if matches!(e, ExperimentError::Interrupted { .. }) {
                exit::INTERRUPTED
            } else if matches!(e, ExperimentError::Runner { .. }) {
                exit::DEVICE
            } else {
                exit::ERROR
            };
        }
    };
    let wall_s = started.elapsed().as_secs_f64();
    let files = match experiment::write_outputs(&report, &args.out) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("palpate {e}");
            return exit::ERROR;
        }
    };
    let paths: Vec<&Path> = vec![
        &files.report_md,
        &files.report_json,
        &files.fig6,
        &files.fig7a,
        &files.fig7b,
        &files.fig8,
    ];
    if json {
        let summary = ExperimentJson {
            command: "experiment",
            seed: report.seed,
            trials: report.trials,
            locations: report.locations.iter().map(|l| l.location.name()).collect(),
            runner: &report.runner,
            files: paths,
            wall_s,
            threads: report.timing.threads,
            simulated_s: report.timing.simulated_s,
            exit_code: exit::OK,
        };
        match serde_json::to_string_pretty(&summary) {
            Ok(text) => println!("{text}"),
            Err(e) => eprintln!("palpate experiment: json: {e}"),
        }
    } else {
        println!(
            "palpate experiment: seed {}, {} trials per location and mode, {} ({} threads, {:.1} s wall, {:.0} s {})",
            report.seed,
            report.trials,
            report.runner,
            report.timing.threads,
            wall_s,
            report.timing.simulated_s,
            if report.runner == "world" {
                "simulated"
            } else {
                "of trials in real time"
            }
        );
        print!("{}", table(&report));
        println!("report: {}", files.report_md.display());
        for p in &paths[1..] {
            println!("        {}", p.display());
        }
    }
    let _ = std::io::stdout().flush();
    exit::OK
}
